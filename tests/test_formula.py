"""The formula layer: variables, designs of new rows, quoted names."""

import ast

import numpy as np
import pandas as pd
import patsy
import pytest

from orientreg.formula import (
    check_rows,
    design_for,
    design_matrix_from_spec,
    design_spec,
    design_variables,
    formula_variables,
    quote_name,
)

NASTY = ["plain", "two words", 'say "hi"', "back\\slash", "it's", "a + b", "new\nline",
         "tab\there", "ünï", "\\\"", ")", "Q(\"x\")", ""]


@pytest.mark.parametrize("name", NASTY)
def test_quote_name_round_trips(name):
    q = quote_name(name)
    assert q.startswith('Q("') and q.endswith('")')
    assert ast.literal_eval(q[2:-1]) == name
    frame = pd.DataFrame({name: [1.0, 2.0, 4.0], "other": [0.0, 0.0, 0.0]})
    X = patsy.dmatrix("~ 0 + " + q, frame, return_type="dataframe")
    np.testing.assert_array_equal(X.to_numpy()[:, 0], [1.0, 2.0, 4.0])
    assert formula_variables([q], frame.columns) == [name]


def test_quote_name_rejects_non_strings():
    with pytest.raises(ValueError, match="string"):
        quote_name(3)


def test_formula_variables_one_parser():
    codes = ["C(task, Treatment('t1'))", "np.log(height)", "center(age)", 'Q("my col")']
    assert formula_variables(codes) == ["age", "height", "my col", "task"]
    # with the table's columns: the names that are columns (attributes and keywords are not)
    assert formula_variables(["np.log(log)", "C(g, levels=lv)"], ["log", "g", "levels"]) == ["g", "log"]
    assert formula_variables(["id"]) == ["id"]  # a builtin's name as a column


def test_design_variables_levels_only_for_plain_columns():
    tab = pd.DataFrame({"g": ["a", "b", "a", "c"], "x": [1.0, 2.0, 3.0, 5.0]})
    info = patsy.dmatrix("~ C(g) + x + C(g == 'a')", tab).design_info
    variables, levels, numeric = design_variables(info, tab.columns)
    assert variables == ["g", "x"]
    assert levels == {"g": ["a", "b", "c"]}  # not the True/False of g == 'a'
    assert numeric == ["x"]
    X, index = design_for(tab.iloc[[3, 0]], info, info.column_names, "f", tab.columns)
    np.testing.assert_array_equal(X, np.asarray(patsy.dmatrix(info, tab.iloc[[3, 0]])))
    assert index.tolist() == [3, 0]


@pytest.mark.parametrize("change, message", [
    (lambda f: f.drop(columns="x"), r"lacks the column\(s\) \['x'\] used by the formula '~ C\(g\) \+ x'"),
    (lambda f: f.assign(x=[np.inf]), r"column 'x' of exog has missing or infinite values in rows \['r'\]"),
    (lambda f: f.assign(g=[None]), r"column 'g' of exog has missing or infinite values in rows \['r'\]"),
    (lambda f: f.assign(x=["tall"]), r"column 'x' of exog must be numeric, as in the fit"),
    (lambda f: f.assign(g=["z"]), r"column 'g' of exog has levels never seen in the fit: \['z'\]"),
    (lambda f: f.to_numpy(), r"exog must be a pandas DataFrame"),
])
def test_new_rows_same_messages_fitted_and_from_spec(change, message):
    tab = pd.DataFrame({"g": ["a", "b", "a"], "x": [1.0, 2.0, 3.0]})
    info = patsy.dmatrix("~ C(g) + x", tab).design_info
    new = change(pd.DataFrame({"g": ["b"], "x": [1.5]}, index=["r"]))
    spec = design_spec(info, "~ C(g) + x")
    with pytest.raises(ValueError, match=message):
        design_for(new, info, info.column_names, "~ C(g) + x", tab.columns)
    with pytest.raises(ValueError, match=message):
        design_matrix_from_spec(spec, new)


def test_check_rows_accepts_a_series_and_a_dict():
    row = pd.Series({"g": "a", "x": 1.0})
    assert check_rows(row, ["g", "x"], {"g": ["a"]}, ["x"])["x"].dtype.kind == "f"
    assert len(check_rows({"g": "a", "x": 1.0}, ["g", "x"])) == 1


# ------------------------------------------------- hostile and careless names (issue 20)
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from orientreg.formula import formula_design, quote_name  # noqa: E402

# names patsy cannot read bare: spaces, punctuation, quotes, backslashes,
# keywords, leading digits, control characters, non-ASCII, code
AWKWARD = ["subject id", "Subject-ID", "class", "None", "1st", "a.b", 'say "hi"', "it's",
           "both ' and \"", "back\\slash", "trailing\\", "tab\there", "new\nline", "émigré",
           "ﬁle", "x)", "__import__('os').getcwd()", "Q(\"x\")", "#comment", "a~b", "a+b"]


def _reads_back(name):
    """The column that ``quote_name(name)`` selects, through patsy itself."""
    frame = pd.DataFrame({name: [1.0, 2.0, 4.0], "other": [7.0, 8.0, 9.0]})
    X = patsy.dmatrix(f"~ 0 + {quote_name(name)}", frame, return_type="dataframe")
    return X.to_numpy()[:, 0]


@pytest.mark.parametrize("name", AWKWARD)
def test_quoted_name_selects_exactly_that_column(name):
    np.testing.assert_array_equal(_reads_back(name), [1.0, 2.0, 4.0])


@settings(max_examples=200, deadline=None)
@given(st.text(min_size=1, max_size=30).filter(lambda s: s != "other" and "\x00" not in s))
def test_quoted_name_is_a_literal_of_the_name(name):
    call = ast.parse(quote_name(name), mode="eval").body
    assert isinstance(call, ast.Call) and call.func.id == "Q" and len(call.args) == 1
    assert ast.literal_eval(call.args[0]) == name
    if name not in {"C", "Q", "I"}:  # those hide patsy's own functions
        np.testing.assert_array_equal(_reads_back(name), [1.0, 2.0, 4.0])


def test_quote_name_refuses_non_names():
    for bad in (None, 3, b"subject"):
        with pytest.raises(ValueError, match="column name"):
            quote_name(bad)


@pytest.mark.parametrize("formula", ["~ C(subject id)", "~ class", "~ 1st", "~ C(a b) + x"])
def test_invalid_python_in_a_formula_explains_quoting(formula):
    frame = pd.DataFrame({"subject id": ["a", "b"], "class": [1.0, 2.0], "x": [1.0, 3.0]})
    with pytest.raises(ValueError, match=r'not valid.*Q\("subject id"\)'):
        formula_design(formula, frame)


def test_dashed_name_in_a_formula_hints_at_quoting():
    frame = pd.DataFrame({"subject-id": ["a", "b"]})
    with pytest.raises(ValueError, match=r"refers to 'subject'.*Q\("):
        formula_design("~ C(subject-id)", frame)
    X = formula_design(f"~ C({quote_name('subject-id')})", frame)
    assert X.shape == (2, 2)


def test_text_labels_spelled_like_missing_values_are_labels():
    """patsy reads a categorical "nan" as NaN (float("nan")): here it stays a label."""
    from orientreg.formula import formula_design

    X = formula_design("~ C(task)", pd.DataFrame({"task": ["nan", "null", "nan", "NaN"]}))
    assert X.columns.tolist() == ["Intercept", "C(task)[T.nan]", "C(task)[T.null]"]
    assert X.to_numpy().tolist() == [[1, 1, 0], [1, 0, 1], [1, 1, 0], [1, 0, 0]]
    with pytest.raises(ValueError, match="missing values"):
        formula_design("~ C(task)", pd.DataFrame({"task": ["a", None, "b"]}))
