"""Validation of saved :class:`~orientreg.predictor.TrajectoryModel` documents.

A model file is data from anywhere, never code: before anything is built
from it, the whole document is checked against the format of
``docs/timing.rst`` (types, shapes, finiteness, covariances symmetric
positive semidefinite, version), and every refusal is a ``ValueError``
naming the key path (``shape.coefficients[2][1]``).

The format is written down once, declaratively, in :data:`MODEL_SPEC` (a
small rule language below); a new field is one more entry.  Sizes are
symbols (``"k"``: the section's design columns, ``"p"``: its response
width) that each section fixes before its matrices are checked.
"""

import math

import numpy as np

from orientreg._synthesis import SPEED_SCALES

MAX_DEGREE = 20
MAX_FS = 1e6  # frames per second
MAX_LEVELS = 100_000
MAX_COLUMNS = 10_000
MAX_GRID = 1_000_000
#: The within-curve section (orientreg.within): at most this many components (the
#: format's limit: ``within_components(max_components=20)``) on at most this many
#: grid points (the command line's bound on n_points), values within MAX_CURVE rad.
MAX_WITHIN_COMPONENTS = 20
MAX_WITHIN_POINTS = 10_000
MAX_CURVE = 1e6


def _fail(path, msg):
    raise ValueError(f"model file: {path or 'the document'} {msg}")


def _kind(value):
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, (int, float)):
        return f"the number {value!r}"
    if isinstance(value, str):
        return f"the string {value[:40]!r}"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    if isinstance(value, dict):
        return "an object"
    return type(value).__name__


def _is_number(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool)


# ------------------------------------------------------------------ rules
# Each rule is a callable ``rule(value, path, dims)`` that raises or returns.
def const(expected):
    def rule(value, path, dims):
        if type(value) is not type(expected) or value != expected:
            _fail(path, f"must be {expected!r}; got {_kind(value)}")
    return rule


def one_of(values):
    """One of a few integers (booleans excluded)."""
    def rule(value, path, dims):
        if not isinstance(value, int) or isinstance(value, bool) or value not in values:
            _fail(path, f"must be one of {sorted(values)}; got {_kind(value)}")
    return rule


def string(choices=None):
    def rule(value, path, dims):
        if not isinstance(value, str):
            _fail(path, f"must be a string; got {_kind(value)}")
        if choices is not None and value not in choices:
            _fail(path, f"must be one of {sorted(choices)}; got {value!r}")
    return rule


def integer(lo, hi):
    def rule(value, path, dims):
        if not isinstance(value, int) or isinstance(value, bool):
            _fail(path, f"must be an integer; got {_kind(value)}")
        if not lo <= value <= hi:
            _fail(path, f"must be from {lo} to {hi}; got {value}")
    return rule


def number(lo=-math.inf, hi=math.inf, lo_open=False):
    def rule(value, path, dims):
        if not _is_number(value) or not math.isfinite(value):
            _fail(path, f"must be a finite number; got {_kind(value)}")
        if value < lo or (lo_open and value == lo) or value > hi:
            low = f"> {lo:g}" if lo_open else f">= {lo:g}"
            _fail(path, f"must be {low} and <= {hi:g}; got {value!r}")
    return rule


def _size(dim, dims):
    return dims[dim] if isinstance(dim, str) else dim


def _numbers(value, path, shape, dims):
    """A nested list of finite numbers of ``shape`` (sizes or symbols); ndarray."""
    want = tuple(_size(d, dims) for d in shape)

    def walk(v, p, depth):
        if depth == len(want):
            if not _is_number(v) or not math.isfinite(v):
                _fail(p, f"must be a finite number; got {_kind(v)}")
            return
        if not isinstance(v, list):
            _fail(p, f"must be a list of {want[depth]}; got {_kind(v)}")
        if want[depth] is not None and len(v) != want[depth]:
            _fail(p, f"must have {want[depth]} entries (shape {want}); got {len(v)}")
        for i, x in enumerate(v):
            walk(x, f"{p}[{i}]", depth + 1)

    walk(value, path, 0)
    return np.array(value, dtype=float)


def matrix(rows, cols):
    def rule(value, path, dims):
        _numbers(value, path, (rows, cols), dims)
    return rule


def vector(n=None, lo=-math.inf, hi=math.inf):
    def rule(value, path, dims):
        v = _numbers(value, path, (n,), dims)
        bad = np.flatnonzero((v < lo) | (v > hi))
        if bad.size:
            _fail(f"{path}[{bad[0]}]", f"must be from {lo:g} to {hi:g}; got {v[bad[0]]!r}")
    return rule


def covariance(n):
    """An ``n x n`` symmetric positive semidefinite matrix (zero variance allowed)."""
    def rule(value, path, dims):
        m = _numbers(value, path, (n, n), dims)
        if m.size == 0:
            return
        scale = max(float(np.max(np.abs(m))), np.finfo(float).tiny)
        if np.max(np.abs(m - m.T)) > 1e-8 * scale:
            _fail(path, "must be a symmetric matrix (a covariance)")
        low = float(np.min(np.linalg.eigvalsh((m + m.T) / 2)))
        if low < -1e-8 * scale:
            _fail(path, f"must be positive semidefinite (a covariance); its smallest "
                        f"eigenvalue is {low:.3g}")
    return rule


def nullable(rule_):
    def rule(value, path, dims):
        if value is not None:
            rule_(value, path, dims)
    return rule


def strings(n=None):
    def rule(value, path, dims):
        if not isinstance(value, list) or not all(isinstance(s, str) for s in value):
            _fail(path, f"must be a list of strings; got {_kind(value)}")
        if n is not None and len(value) != _size(n, dims):
            _fail(path, f"must have {_size(n, dims)} entries; got {len(value)}")
    return rule


def anything(value, path, dims):
    """Informative entries: any JSON value (nesting bounded by the reader)."""


def obj(fields, optional=(), dims_from=None):
    """An object with ``fields`` {key: rule} (``optional`` keys may be absent).

    ``dims_from(value, path, dims)`` returns the section's sizes, checked
    first so that later rules can refer to them.  Unknown keys are kept and
    not interpreted (later format additions).
    """
    def rule(value, path, dims):
        if not isinstance(value, dict):
            _fail(path, f"must be an object; got {_kind(value)}")
        missing = [k for k in fields if k not in value and k not in optional]
        if missing:
            _fail(path, f"lacks the key(s) {missing}")
        dims = dict(dims)
        if dims_from is not None:
            dims.update(dims_from(value, path, dims))
        for key, sub in fields.items():
            if key in value:
                sub(value[key], f"{path}.{key}" if path else key, dims)
    return rule


# ------------------------------------------------------------------ designs
_LEVEL = (str, int, float, bool)


def design(value, path, dims):
    """A design object; fixes ``k``, its column count (see ``docs/timing.rst``)."""
    obj({"formula": string(), "column_names": strings(), "factors": anything,
         "columns": anything}, optional=("formula",))(value, path, dims)
    names = value["column_names"]
    if not 1 <= len(names) <= MAX_COLUMNS:
        _fail(f"{path}.column_names", f"must name 1 to {MAX_COLUMNS} columns; got {len(names)}")
    factors = value["factors"]
    if not isinstance(factors, dict):
        _fail(f"{path}.factors", f"must be an object; got {_kind(factors)}")
    n_levels = {}
    for code, f in factors.items():
        fp = f"{path}.factors[{code!r}]"
        obj({"kind": string({"numerical", "categorical"}), "variable": string()})(f, fp, dims)
        if f["kind"] == "categorical":
            levels = f.get("levels")
            if not isinstance(levels, list) or not 1 <= len(levels) <= MAX_LEVELS:
                _fail(f"{fp}.levels", f"must be a list of 1 to {MAX_LEVELS} levels; got "
                                      f"{_kind(levels)}")
            for i, lev in enumerate(levels):
                if not isinstance(lev, _LEVEL) or (isinstance(lev, float)
                                                   and not math.isfinite(lev)):
                    _fail(f"{fp}.levels[{i}]", f"must be a string or a finite number; got "
                                               f"{_kind(lev)}")
            if len({(type(x), x) for x in levels}) != len(levels):
                _fail(f"{fp}.levels", "lists a level twice")
            n_levels[code] = len(levels)
    columns = value["columns"]
    if not isinstance(columns, list) or len(columns) != len(names):
        _fail(f"{path}.columns", f"must be a list of {len(names)} columns (one per column "
                                 f"name); got {_kind(columns)}")
    for j, col in enumerate(columns):
        cp = f"{path}.columns[{j}]"
        obj({"name": const(names[j]), "factors": anything}, optional=("name",))(col, cp, dims)
        items = col["factors"]
        if not isinstance(items, list):
            _fail(f"{cp}.factors", f"must be a list; got {_kind(items)}")
        for i, item in enumerate(items):
            ip = f"{cp}.factors[{i}]"
            obj({"factor": string(set(factors))})(item, ip, dims)
            code = item["factor"]
            if code in n_levels:
                if "contrast" not in item:
                    _fail(ip, f"lacks the key ['contrast'] of categorical factor {code!r}")
                vector(n_levels[code])(item["contrast"], f"{ip}.contrast", dims)
            elif "contrast" in item:
                _fail(f"{ip}.contrast", f"is given for the numerical factor {code!r}")
    return len(names)


def _design_k(value, path, dims):
    if "design" not in value:
        return {}
    return {"k": design(value["design"], f"{path}.design", dims)}


def _shape_dims(value, path, dims):
    integer(1, MAX_DEGREE)(value.get("degree"), f"{path}.degree", dims)
    return {**_design_k(value, path, dims), "p": 3 * (value["degree"] - 1)}


def _fixed(p):
    def dims_from(value, path, dims):
        return {**_design_k(value, path, dims), "p": p, "2k": None}
    return dims_from


def _speed_dims(value, path, dims):
    out = _fixed(2)(value, path, dims)
    if "k" in out:
        out["2k"] = 2 * out["k"]
    return out


def _profile(value, path, dims):
    obj({"t": vector(None, 0.0, 1.0), "alpha": vector(None, 0.0, 1.0)})(value, path, dims)
    t, alpha = value["t"], value["alpha"]
    if not 2 <= len(t) <= MAX_GRID or len(alpha) != len(t):
        _fail(path, f"must hold t and alpha of the same length, 2 to {MAX_GRID}; got "
                    f"{len(t)} and {len(alpha)}")


def _within(value, path, dims):
    """The within-curve deviations' principal components (:mod:`orientreg.within`).

    A grid ``0 = t_0 < ... < t_{n-1} = 1`` of 3 to MAX_WITHIN_POINTS points,
    at most MAX_WITHIN_COMPONENTS orthonormal components, a mean and score
    variances within MAX_CURVE rad: a tampered section (a one-point or
    repeated-end grid, values of 1e300, 100 000 components) is refused here,
    not drawn as NaN quaternions or bands of 1e150 rad.
    """
    obj({"t": vector(None, 0.0, 1.0), "mean": anything, "components": anything,
         "variances": vector(None, 0.0, MAX_CURVE ** 2), "explained": number(0.0, 1.0)},
        optional=("explained",))(value, path, dims)
    t = np.array(value["t"], dtype=float)
    if not 3 <= t.size <= MAX_WITHIN_POINTS:
        _fail(f"{path}.t", f"must have 3 to {MAX_WITHIN_POINTS} points; got {t.size}")
    if t[0] != 0.0 or t[-1] != 1.0 or np.any(np.diff(t) <= 0):
        _fail(f"{path}.t", "must increase strictly from 0 to 1 (the relative-time grid)")
    n_comp = len(value["variances"])
    if n_comp > MAX_WITHIN_COMPONENTS:
        _fail(f"{path}.variances", f"must hold at most {MAX_WITHIN_COMPONENTS} components; "
                                   f"got {n_comp}")
    if not isinstance(value["components"], list) or len(value["components"]) != n_comp:
        _fail(f"{path}.components", f"must be a list of {n_comp} components (one per "
                                    f"variance); got {_kind(value['components'])}")
    size = {"n": t.size}
    mean = _numbers(value["mean"], f"{path}.mean", ("n", 3), size)
    comps = _numbers(value["components"], f"{path}.components", (n_comp, "n", 3), size)
    if np.abs(mean).max() > MAX_CURVE:
        _fail(f"{path}.mean", f"must lie within {MAX_CURVE:g} rad")
    flat = comps.reshape(n_comp, 3 * t.size)  # -1 cannot be inferred with no component
    if n_comp and (np.abs(flat).max() > 1.0 + 1e-6  # entries of unit vectors; no overflow
                   or np.abs(flat @ flat.T - np.eye(n_comp)).max() > 1e-6):
        _fail(f"{path}.components", "must be orthonormal (principal components)")


def _speed_scales():

    return set(SPEED_SCALES)


def _person_covs(value, path, dims):
    """Grouping term -> covariance of the joint vector at that level (one or two terms)."""
    if not isinstance(value, dict) or not 1 <= len(value) <= 2:
        _fail(path, f"must be an object of one or two grouping terms; got {_kind(value)}"
                    + (f" with {len(value)} keys" if isinstance(value, dict) else ""))
    for term, cov in value.items():
        where = f"{path}.{term}"
        if not all(c.strip() for c in term.split(":")):
            _fail(where, "must name a column or an 'a:b' interaction")
        covariance("joint")(cov, where, dims)


def _training_part(value, path, dims):
    """One part's training summary (:func:`orientreg.extrapolation.training_summary`)."""
    obj({"xtx_inv": covariance("k"), "max_leverage": number(0.0, 1.0 + 1e-9),
         "numeric": anything, "cells": anything}, optional=("cells",))(value, path, dims)
    numeric = value["numeric"]
    if not isinstance(numeric, dict):
        _fail(f"{path}.numeric", f"must be an object; got {_kind(numeric)}")
    for name, r in numeric.items():
        rp = f"{path}.numeric[{name!r}]"
        obj({"min": number(), "max": number(), "sd": number(0.0)})(r, rp, dims)
        if r["min"] > r["max"]:
            _fail(rp, f"has min {r['min']!r} above max {r['max']!r}")
    cells = value.get("cells")
    if cells is None:
        return
    obj({"variables": strings(), "observed": anything})(cells, f"{path}.cells", dims)
    n = len(cells["variables"])
    observed = cells["observed"]
    if not isinstance(observed, list) or not 1 <= len(observed) <= MAX_LEVELS:
        _fail(f"{path}.cells.observed", f"must be a list of 1 to {MAX_LEVELS} cells; got "
                                        f"{_kind(observed)}")
    for i, cell in enumerate(observed):
        cp = f"{path}.cells.observed[{i}]"
        if not isinstance(cell, list) or len(cell) != n:
            _fail(cp, f"must be a list of {n} levels (one per variable); got {_kind(cell)}")
        for j, lev in enumerate(cell):
            if not isinstance(lev, _LEVEL) or (isinstance(lev, float) and not math.isfinite(lev)):
                _fail(f"{cp}[{j}]", f"must be a string or a finite number; got {_kind(lev)}")


def _training(value, path, doc):
    """The ``training`` section: per part present in the document, its summary."""
    if not isinstance(value, dict):
        _fail(path, f"must be an object; got {_kind(value)}")
    for name, part in value.items():
        section = doc.get(name) if name in ("shape", "speed", "duration") else None
        if not isinstance(section, dict):
            _fail(f"{path}.{name}", "describes no model section of the file (shape, speed, "
                                    "duration)")
        k = len(section["design"]["column_names"])
        _training_part(part, f"{path}.{name}", {"k": k})


#: The TrajectoryModel document (format version 1), rule by key.
MODEL_SPEC = obj(
    {
        "format": const("orientreg-trajectory-model"),
        "format_version": one_of({1, 2}),
        "orientreg_version": string(),
        "conventions": anything,
        "fs": number(0.0, MAX_FS, lo_open=True),
        "shape": obj(
            {"degree": integer(1, MAX_DEGREE), "basis": string({"bezier"}),
             "response": strings("p"), "design": anything,  # checked by dims_from
             "coefficients": matrix("k", "p"), "cov_resid": covariance("p")},
            optional=("response",), dims_from=_shape_dims,
        ),
        "speed": nullable(obj(
            {"scale": lambda v, p, d: string(_speed_scales())(v, p, d),
             "response": strings(2), "design": anything,  # checked by dims_from
             "coefficients": matrix("k", 2), "cov_resid": covariance(2),
             "cov_params": covariance("2k")},
            optional=("response", "cov_params"), dims_from=_speed_dims,
        )),
        "average_profile": nullable(_profile),
        "duration": nullable(obj(
            {"response": const("log(duration)"), "design": anything,  # checked by dims_from
             "coefficients": vector("k"), "sigma2": number(0.0),
             "smearing_factor": number(0.0, lo_open=True), "cov_params": covariance("k")},
            optional=("response", "cov_params"), dims_from=_fixed(1),
        )),
        # version 2 (only when the model has them)
        "within": nullable(_within),
        "joint_cov": nullable(obj({"blocks": strings(), "cov": covariance("joint")},
                                  optional=("blocks",))),
        "person_covs": nullable(_person_covs),
    },
    optional=("orientreg_version", "conventions", "speed", "average_profile", "duration",
              "within", "joint_cov", "person_covs"),
    dims_from=lambda doc, p, d: {"joint": _joint_size(doc)},
)


def _joint_size(doc):
    shape = doc.get("shape")
    degree = shape.get("degree") if isinstance(shape, dict) else None
    if not isinstance(degree, int) or isinstance(degree, bool):
        return None  # the shape section's own rules say what is wrong
    return 3 * (degree - 1) + 2 * (doc.get("speed") is not None) + (doc.get("duration") is not None)


def check_model_document(doc):
    """ValueError naming the key path unless ``doc`` is a valid model document.

    Parameters
    ----------
    doc : object
        Parsed JSON (or a dict from ``to_dict``).

    Examples
    --------
    >>> check_model_document([])
    Traceback (most recent call last):
    ...
    ValueError: model file: the document must be an object; got a list of 0
    >>> check_model_document({"format": "orientreg-trajectory-model", "format_version": 3})
    Traceback (most recent call last):
    ...
    ValueError: model file: format_version must be one of [1, 2]; got the number 3
    >>> check_model_document({"format": "orientreg-trajectory-model", "format_version": 1})
    Traceback (most recent call last):
    ...
    ValueError: model file: the document lacks the key(s) ['fs', 'shape']
    """
    if not isinstance(doc, dict):
        _fail("", f"must be an object; got {_kind(doc)}")
    if "format" in doc:  # the format and version before anything they govern
        const("orientreg-trajectory-model")(doc["format"], "format", {})
    if "format_version" in doc:
        one_of({1, 2})(doc["format_version"], "format_version", {})
        for key in ("within", "joint_cov", "person_covs"):
            if doc.get(key) is not None and doc["format_version"] != 2:
                _fail(key, "needs format_version 2")
    MODEL_SPEC(doc, "", {})
    if doc.get("training") is not None:  # after the sections whose designs it refers to
        _training(doc["training"], "training", doc)
    if doc.get("person_covs") is not None and doc.get("joint_cov") is None:
        _fail("person_covs", "needs joint_cov (the trial level of the joint vector)")
    if doc.get("speed") is None and doc.get("average_profile") is None:
        _fail("", "has neither a speed model nor an average_profile")


def _reject_constant(name):
    raise ValueError(f"model file: {name} is not a number a model file may hold")


def parse_model_json(text):
    """``json.loads`` for model files: no NaN or Infinity, nesting bounded.

    Examples
    --------
    >>> parse_model_json('{"fs": NaN}')
    Traceback (most recent call last):
    ...
    ValueError: model file: NaN is not a number a model file may hold
    """
    import json

    try:
        return json.loads(text, parse_constant=_reject_constant)
    except RecursionError:
        raise ValueError("model file: nested too deeply to be a model document") from None
    except json.JSONDecodeError as err:
        raise ValueError(f"model file: not valid JSON ({err})") from None
