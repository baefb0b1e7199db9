"""Tests of orientreg.formula: user-supplied names as formula text."""

import ast
import keyword

import numpy as np
import pandas as pd
import patsy
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from orientreg.formula import quote_name
from orientreg.model import _formula_design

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
    text = quote_name(name)
    if text == name:  # bare: a plain ASCII identifier, nothing to run
        assert name.isidentifier() and name.isascii() and not keyword.iskeyword(name)
    else:
        call = ast.parse(text, mode="eval").body
        assert isinstance(call, ast.Call) and call.func.id == "Q" and len(call.args) == 1
        assert ast.literal_eval(call.args[0]) == name
    if name not in {"C", "Q", "I"}:  # those hide patsy's own functions
        np.testing.assert_array_equal(_reads_back(name), [1.0, 2.0, 4.0])


def test_quote_name_refuses_non_names():
    for bad in (None, 3, b"subject", ""):
        with pytest.raises(ValueError, match="column name"):
            quote_name(bad)


@pytest.mark.parametrize("formula", ["~ C(subject id)", "~ class", "~ 1st", "~ C(a b) + x"])
def test_invalid_python_in_a_formula_explains_quoting(formula):
    frame = pd.DataFrame({"subject id": ["a", "b"], "class": [1.0, 2.0], "x": [1.0, 3.0]})
    with pytest.raises(ValueError, match=r'not valid.*Q\("subject id"\)'):
        _formula_design(formula, frame)


def test_dashed_name_in_a_formula_hints_at_quoting():
    frame = pd.DataFrame({"subject-id": ["a", "b"]})
    with pytest.raises(ValueError, match=r"refers to 'subject'.*Q\("):
        _formula_design("~ C(subject-id)", frame)
    X = _formula_design(f"~ C({quote_name('subject-id')})", frame)
    assert X.shape == (2, 2)
