"""Tests of orientreg.predictor: the bundle, its JSON file and an outside re-implementation.

The oracle re-implements the prediction from the JSON file alone with numpy
and scipy (scipy.special.comb/betainc, scipy.spatial.transform.Slerp and
Rotation), in a plain per-trajectory loop.
"""

import json

import numpy as np
import pandas as pd
import patsy
import pytest
from scipy import special
from scipy.spatial.transform import Rotation, Slerp

from orientreg.bezier import eval_bezier, fit_bezier
from orientreg.predictor import FORMAT, TrajectoryModel, design_matrix_from_spec, design_spec
from orientreg.residuals import SlerpResiduals
from orientreg.timing import DurationModel, SpeedProfileModel

try:  # the real regression, once model.py has landed
    from orientreg.model import BezierRegression
except ImportError:  # pragma: no cover - depends on the merge order
    BezierRegression = None

DEGREE = 3
FORMULA = "~ C(task) + agec"


def make_data(n=80, seed=0):
    rng = np.random.default_rng(seed)
    trials = pd.DataFrame(
        {
            "task": rng.choice(["t1", "t2", "t3"], n),
            "agec": rng.normal(0, 1, n),
            "sex": rng.choice(["f", "m"], n),
        },
        index=pd.Index([f"r{k}" for k in range(n)], name="trial"),
    )
    X = patsy.dmatrix(FORMULA, trials)
    B = rng.normal(0, 0.2, (X.shape[1], 3 * (DEGREE - 1)))
    P = (X @ B + rng.normal(0, 0.05, (n, B.shape[1]))).reshape(n, DEGREE - 1, 3)
    tangent = eval_bezier(P, 50) + rng.normal(0, 0.01, (n, 50, 3))
    tangent[:, [0, -1]] = 0.0
    eta = X @ np.array([[0.8, 0.6], [0.2, -0.1], [-0.2, 0.1], [0.05, 0.0]])
    trials["beta_a"] = np.exp(eta[:, 0] + rng.normal(0, 0.2, n))
    trials["beta_b"] = np.exp(eta[:, 1] + rng.normal(0, 0.2, n))
    trials["duration"] = np.exp(X @ np.array([0.1, 0.2, -0.2, 0.05]) + rng.normal(0, 0.15, n))
    return SlerpResiduals(tangent, trials=trials)


class _StandInResults:
    """Minimal BezierRegressionResults (used only while model.py is absent)."""

    def __init__(self, sr, formula, degree):
        import statsmodels.api as sm

        X = patsy.dmatrix(formula, sr.trials, return_type="dataframe")
        Y = fit_bezier(sr.tangent, degree).reshape(len(sr), -1)
        cols = [f"P{k}_{c}" for k in range(1, degree) for c in "xyz"]
        fit = sm.OLS(Y, X.to_numpy()).fit()
        self.design_info = X.design_info
        self.formula = formula
        self.degree = degree
        self.params = pd.DataFrame(fit.params, index=X.columns, columns=cols)
        resid = Y - X.to_numpy() @ fit.params
        cov = resid.T @ resid / (len(Y) - X.shape[1])
        self.cov_resid = pd.DataFrame(cov, index=cols, columns=cols)

    def predict(self, exog):
        (X,) = patsy.build_design_matrices([self.design_info], exog)
        return (np.asarray(X) @ self.params.to_numpy()).reshape(len(exog), -1, 3)


@pytest.fixture(scope="module")
def data():
    return make_data()


@pytest.fixture(scope="module")
def fitted(data):
    if BezierRegression is not None:
        shape = BezierRegression.from_formula(FORMULA, data=data, degree=DEGREE).fit()
    else:
        shape = _StandInResults(data, FORMULA, DEGREE)
    speed = SpeedProfileModel.from_formula("~ C(task) + agec", data).fit()
    duration = DurationModel.from_formula("~ C(task) + agec", data).fit()
    return shape, speed, duration


@pytest.fixture(scope="module")
def bundle(fitted):
    return TrajectoryModel(*fitted)


@pytest.fixture(scope="module")
def ends():
    rng = np.random.default_rng(7)
    start = Rotation.from_rotvec(rng.normal(0, 0.8, (5, 3))).as_quat()
    end = Rotation.from_rotvec(rng.normal(0, 0.8, (5, 3))).as_quat()
    return start, end


@pytest.fixture(scope="module")
def new_rows():
    return pd.DataFrame(
        {"task": ["t1", "t2", "t3", "t2", "t1"], "agec": [0.0, 1.5, -1.0, 0.3, 2.0]},
        index=pd.Index(["n0", "n1", "n2", "n3", "n4"], name="trial"),
    )


def _oracle(spec, exog, start, end, fs):
    """The prediction re-implemented from the JSON file alone, one trajectory at a time."""

    def design(d, row):
        x = []
        for col in d["columns"]:
            v = 1.0
            for f in col["factors"]:
                fac = d["factors"][f["factor"]]
                val = row[fac["variable"]]
                v *= val if fac["kind"] == "numerical" else f["contrast"][fac["levels"].index(val)]
            x.append(v)
        return np.array(x)

    out = []
    for k, (_, row) in enumerate(exog.iterrows()):
        sh, sp, du = spec["shape"], spec["speed"], spec["duration"]
        d = sh["degree"]
        P = (design(sh["design"], row) @ np.array(sh["coefficients"])).reshape(d - 1, 3)
        eta = design(sp["design"], row) @ np.array(sp["coefficients"])
        if sp["scale"] == "log":
            a, b = np.exp(eta)
        else:  # mean_concentration: mu = 1 / (1 + exp(-eta_1)), kappa = exp(eta_2)
            assert sp["scale"] == "mean_concentration"
            mu, kappa = 1.0 / (1.0 + np.exp(-eta[0])), np.exp(eta[1])
            a, b = mu * kappa, (1.0 - mu) * kappa
        T = np.exp(design(du["design"], row) @ np.array(du["coefficients"]))
        N = int(round(T * fs)) + 1
        t = np.arange(N) / (N - 1)
        j = np.arange(d + 1)
        B = special.comb(d, j) * t[:, None] ** j * (1 - t[:, None]) ** (d - j)
        Z = B[:, 1:-1] @ P
        s = Slerp([0.0, 1.0], Rotation.from_quat([start[k], end[k]]))(special.betainc(a, b, t))
        out.append(((s * Rotation.from_rotvec(Z)).as_quat(), np.arange(N) / fs))
    return out


def _sign_aligned(q, ref):
    return q * np.sign(np.sum(q * ref, axis=-1, keepdims=True))


# ----------------------------------------------------------------- prediction
def test_predict_long_frame(bundle, fitted, new_rows, ends):
    start, end = ends
    frame = bundle.predict(new_rows, start, end)
    assert list(frame.columns) == ["trial", "time", "qx", "qy", "qz", "qw"]
    _, _, duration = fitted
    counts = frame.groupby("trial", sort=False).size()
    expect = np.rint(duration.predict(new_rows) * 25.0).astype(int) + 1
    np.testing.assert_array_equal(counts.loc[new_rows.index], expect)
    q = frame[["qx", "qy", "qz", "qw"]].to_numpy()
    first = frame.groupby("trial", sort=False).head(1).index
    last = frame.groupby("trial", sort=False).tail(1).index
    np.testing.assert_allclose(_sign_aligned(q[first], start), start, atol=1e-12)
    np.testing.assert_allclose(_sign_aligned(q[last], end), end, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)


def test_json_file_reimplemented_in_numpy(bundle, new_rows, ends, tmp_path):
    start, end = ends
    path = tmp_path / "model.json"
    bundle.save(path)
    spec = json.loads(path.read_text())
    assert spec["format"] == FORMAT
    frame = bundle.predict(new_rows, start, end, fs=30.0)
    for label, (q_ref, time_ref) in zip(new_rows.index, _oracle(spec, new_rows, start, end, 30.0)):
        got = frame[frame["trial"] == label]
        np.testing.assert_allclose(got["time"], time_ref, rtol=0, atol=1e-12)
        q = got[["qx", "qy", "qz", "qw"]].to_numpy()
        np.testing.assert_allclose(_sign_aligned(q, q_ref), q_ref, rtol=0, atol=1e-10)


def test_json_file_mean_concentration_scale_reimplemented(fitted, data, new_rows, ends, tmp_path):
    start, end = ends
    shape, _, duration = fitted
    speed = SpeedProfileModel.from_formula("~ C(task) + agec", data,
                                           scale="mean_concentration").fit()
    tm = TrajectoryModel(shape, speed, duration)
    tm.save(tmp_path / "mc.json")
    spec = json.loads((tmp_path / "mc.json").read_text())
    assert spec["speed"]["response"] == ["logit_mean", "log_concentration"]
    frame = TrajectoryModel.load(tmp_path / "mc.json").predict(new_rows, start, end)
    for label, (q_ref, _) in zip(new_rows.index, _oracle(spec, new_rows, start, end, spec["fs"])):
        q = frame.loc[frame["trial"] == label, ["qx", "qy", "qz", "qw"]].to_numpy()
        np.testing.assert_allclose(_sign_aligned(q, q_ref), q_ref, rtol=0, atol=1e-10)


def test_save_load_predicts_identically(bundle, new_rows, ends, tmp_path):
    start, end = ends
    path = tmp_path / "m.json"
    bundle.save(path)
    loaded = TrajectoryModel.load(path)
    pd.testing.assert_frame_equal(
        loaded.predict(new_rows, start, end), bundle.predict(new_rows, start, end), rtol=0, atol=1e-15
    )
    pd.testing.assert_frame_equal(
        loaded.simulate(new_rows, start, end, n_sims=3, seed=4),
        bundle.simulate(new_rows, start, end, n_sims=3, seed=4),
        rtol=1e-14,
        atol=1e-14,
    )
    for kind in ("mean", "smearing"):
        pd.testing.assert_frame_equal(
            loaded.predict(new_rows, start, end, kind=kind),
            bundle.predict(new_rows, start, end, kind=kind),
        )
    # a second save of the loaded model writes the same file
    path2 = tmp_path / "m2.json"
    loaded.save(path2)
    assert json.loads(path2.read_text()) == json.loads(path.read_text())


needs_model = pytest.mark.skipif(BezierRegression is None, reason="orientreg.model not merged yet")


@needs_model
def test_predict_equals_regression_predict_trajectory(bundle, fitted, new_rows, ends):
    shape, speed, duration = fitted
    start, end = ends
    ts = shape.predict_trajectory(
        new_rows, start, end, speed_model=speed, duration_model=duration, fs=25.0
    )
    frame = bundle.predict(new_rows, start, end)
    np.testing.assert_array_equal(ts.offsets, np.concatenate([[0], np.cumsum(ts.n_frames)]))
    np.testing.assert_allclose(frame["time"], ts.time, rtol=0, atol=1e-12)
    np.testing.assert_allclose(frame[["qx", "qy", "qz", "qw"]], ts.quat, rtol=0, atol=1e-12)
    # no speed model: both use the training data's average profile
    q = shape.predict_trajectory(new_rows, start, end, n_frames=30)
    got = TrajectoryModel(shape).predict(new_rows, start, end, n_frames=30)
    np.testing.assert_allclose(got[["qx", "qy", "qz", "qw"]].to_numpy().reshape(5, 30, 4), q, atol=1e-12)


@needs_model
def test_simulate_equals_regression_simulate(bundle, fitted, new_rows, ends):
    shape, speed, duration = fitted
    start, end = ends
    ts = shape.simulate(
        new_rows, start, end, n_sims=4, seed=3, speed_model=speed, duration_model=duration, within=False
    )
    sims = bundle.simulate(new_rows, start, end, n_sims=4, seed=3, within=False)
    sim_of_frame = np.repeat(ts.trials["sim"].to_numpy(), ts.n_frames)
    np.testing.assert_array_equal(sims["sim"].to_numpy(), sim_of_frame)
    np.testing.assert_allclose(sims["time"], ts.time, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sims[["qx", "qy", "qz", "qw"]], ts.quat, rtol=0, atol=1e-12)


def test_training_rows_use_fitted_control_points(bundle, fitted, data):
    shape, speed, _ = fitted
    rows = data.trials.iloc[:4]
    q0 = np.tile([0.0, 0.0, 0.0, 1.0], (4, 1))
    frame = bundle.predict(rows, q0, q0, n_frames=50)
    # identity endpoints: the trajectory is expmap of the Bezier curve itself
    q = frame[["qx", "qy", "qz", "qw"]].to_numpy().reshape(4, 50, 4)
    P = shape.fittedvalues[:4] if BezierRegression is not None else shape.predict(rows)
    Z = eval_bezier(P, 50)
    rv = Rotation.from_quat(q.reshape(-1, 4)).as_rotvec().reshape(4, 50, 3)
    np.testing.assert_allclose(rv, Z, atol=1e-12)


def test_simulate_varies_timing(bundle, new_rows, ends):
    start, end = ends
    sims = bundle.simulate(new_rows, start, end, n_sims=40, seed=np.random.default_rng(1))
    assert list(sims.columns) == ["sim", "trial", "time", "qx", "qy", "qz", "qw"]
    counts = sims.groupby(["sim", "trial"]).size().unstack()
    assert counts.shape == (40, 5)
    assert counts.std().min() > 0  # durations vary between simulations
    pd.testing.assert_frame_equal(sims, bundle.simulate(new_rows, start, end, n_sims=40, seed=1))


def test_average_profile_and_fixed_frames(fitted, new_rows, ends, tmp_path):
    shape, _, _ = fitted
    start, end = ends
    avg = special.betainc(2.0, 3.0, np.linspace(0, 1, 50))
    tm = TrajectoryModel(shape, average_profile=avg)
    frame = tm.predict(new_rows, start, end, n_frames=20)
    assert frame.groupby("trial").size().eq(20).all()
    tm.save(tmp_path / "avg.json")
    loaded = TrajectoryModel.load(tmp_path / "avg.json")
    pd.testing.assert_frame_equal(loaded.predict(new_rows, start, end, n_frames=20), frame)
    with pytest.raises(ValueError, match="n_frames"):
        tm.predict(new_rows, start, end)


# -------------------------------------------------------------------- designs
@pytest.mark.parametrize(
    "formula",
    [
        "~ C(task, Sum) * agec + sex",
        "~ 0 + C(task):sex",
        "~ sex:agec + C(task, Treatment('t2'))",
        "~ 1",
    ],
)
def test_design_spec_rebuilds_patsy(data, formula):
    X = patsy.dmatrix(formula, data.trials)
    spec = json.loads(json.dumps(design_spec(X.design_info, formula)))
    assert spec["column_names"] == X.design_info.column_names
    new = data.trials.iloc[::7]
    (ref,) = patsy.build_design_matrices([X.design_info], new)
    np.testing.assert_array_equal(design_matrix_from_spec(spec, new), np.asarray(ref))


def test_design_spec_rejects_transforms(data):
    X = patsy.dmatrix("~ np.exp(agec)", data.trials)
    with pytest.raises(ValueError, match=r"np.exp\(agec\)"):
        design_spec(X.design_info)


# ------------------------------------------------------------------ bad input
def _doc_with(bundle, key, field, value):
    bad = bundle.to_dict()
    if key is None:
        bad[field] = value
    else:
        bad[key][field] = value
    return bad


@pytest.mark.parametrize("call, match", [
    pytest.param(lambda b, rows, s, e: b.predict(rows.assign(task="t7"), s, e),
                 r"'task'.*\['t7'\]", id="unseen-level"),
    pytest.param(lambda b, rows, s, e: b.predict(rows.drop(columns="agec"), s, e),
                 "agec", id="missing-column"),
    pytest.param(lambda b, rows, s, e: b.predict(rows, s[:2], e), "start", id="short-start"),
    pytest.param(lambda b, rows, s, e: b.predict(rows, s, e, fs=0), "fs", id="fs-0"),
    pytest.param(lambda b, rows, s, e: TrajectoryModel.from_dict(b.to_dict()).predict(
        rows.assign(task="t7"), s, e), r"'task'.*\['t7'\]", id="loaded-unseen-level"),
    pytest.param(lambda b, rows, s, e: TrajectoryModel.from_dict(
        _doc_with(b, None, "format_version", 99)), "version", id="format-version-99"),
    # "logit" would otherwise be read as mean_concentration
    pytest.param(lambda b, rows, s, e: TrajectoryModel.from_dict(
        _doc_with(b, "speed", "scale", "logit")), "scale must be one of", id="speed-scale"),
    pytest.param(lambda b, rows, s, e: TrajectoryModel(
        _StandInResults(make_data(n=20), FORMULA, DEGREE)),
                 "speed model or an average_profile", id="no-speed-model"),
    pytest.param(lambda b, rows, s, e: b.predict(rows, s, e, fs=0.1), "fewer than 3 frames",
                 id="too-few-frames"),
    pytest.param(lambda b, rows, s, e: b.predict(rows, s, e, kind="mode"), "kind",
                 id="bad-kind"),
])
def test_bad_input(bundle, new_rows, ends, call, match):
    start, end = ends
    with pytest.raises(ValueError, match=match):
        call(bundle, new_rows, start, end)


def test_inputs_not_mutated(bundle, new_rows, ends):
    start, end = ends
    s0, e0, r0 = start.copy(), end.copy(), new_rows.copy()
    bundle.predict(new_rows, start, end)
    bundle.simulate(new_rows, start, end, n_sims=2, seed=0)
    np.testing.assert_array_equal(start, s0)
    np.testing.assert_array_equal(end, e0)
    pd.testing.assert_frame_equal(new_rows, r0)


@needs_model
def test_from_formulas(data, bundle, new_rows, ends):
    start, end = ends
    tm = TrajectoryModel.from_formulas(
        data, shape=FORMULA, speed=FORMULA, duration=FORMULA, degree=DEGREE
    )
    pd.testing.assert_frame_equal(tm.predict(new_rows, start, end), bundle.predict(new_rows, start, end))
    avg = TrajectoryModel.from_formulas(data, shape="~ 1", speed=None, duration=None)
    assert avg.to_dict()["speed"] is None and avg.to_dict()["average_profile"] is not None
    assert avg.predict(new_rows, start, end, n_frames=10).shape == (50, 6)


def test_simulate_old_rng_keyword_warns_and_agrees(bundle, new_rows, ends):
    start, end = ends
    ref = bundle.simulate(new_rows, start, end, n_sims=2, seed=5)
    with pytest.warns(DeprecationWarning, match="rng= is deprecated"):
        old = bundle.simulate(new_rows, start, end, n_sims=2, rng=5)
    pd.testing.assert_frame_equal(old, ref)


# ---------------------------------------------------------------- tampered model files
def _leaves(doc, path=()):
    """Every (path, value) of a JSON document, containers included."""
    yield path, doc
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _leaves(v, path + (k,))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from _leaves(v, path + (i,))


def _set(doc, path, value, delete=False):
    """A fresh copy of ``doc`` (a document, or its JSON text) with ``path`` set or deleted."""
    doc = json.loads(doc if isinstance(doc, str) else json.dumps(doc))
    node = doc
    for k in path[:-1]:
        node = node[k]
    if delete:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return doc


_BAD_VALUES = [float("nan"), float("inf"), None, "1", [], {}, True, 1e300, -1.0]


@pytest.mark.slow  # deselected in .ci/run's extra configurations (pyproject)
def test_tampered_documents_refused_or_predict_finitely(bundle, new_rows, ends):
    """Every key of a saved model, replaced by every kind of bad value or deleted.

    Each tampered document is either refused with a ValueError, or loads and
    predicts unit quaternions (informative keys such as ``formula`` or
    ``conventions`` change nothing the prediction reads).
    """
    start, end = ends
    good = bundle.to_dict()
    want = TrajectoryModel.from_dict(good).predict(new_rows, start, end)
    rng = np.random.default_rng(16)
    cases = []
    for path, value in _leaves(good):
        if not path or path[0] == "training":  # tampered in tests/test_extrapolation.py
            continue
        cases.append((path, None, True))
        for bad in _BAD_VALUES:
            if bad != value or type(bad) is not type(value):
                cases.append((path, bad, False))
    picked = [cases[i] for i in rng.choice(len(cases), size=min(600, len(cases)), replace=False)]
    refused = 0
    text = json.dumps(good)  # each case a fresh copy, parsed from the one text
    for path, bad, delete in picked:
        doc = _set(text, path, bad, delete)
        try:
            tm = TrajectoryModel.from_dict(doc)
        except ValueError as err:
            refused += 1
            msg = str(err)
            assert msg.startswith("model file: "), msg
            continue
        try:  # a tampered design may put the rows beyond the data: that warning is not the point
            got = tm.predict(new_rows, start, end, check_extrapolation=False)
        except ValueError:
            continue  # e.g. a tampered level: the row is refused at predict
        q = got[["qx", "qy", "qz", "qw"]].to_numpy()
        assert np.all(np.isfinite(q)), path
        np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
        if path[0] in ("orientreg_version", "conventions") or path[-1] in ("formula", "response"):
            pd.testing.assert_frame_equal(got, want)
    assert refused > len(picked) // 2


@pytest.mark.parametrize("path, value, where", [
    (("shape", "coefficients", 0, 1), float("nan"), r"shape\.coefficients\[0\]\[1\] must be a finite"),
    (("shape", "coefficients", 2), [0.0], r"shape\.coefficients\[2\] must have 6 entries"),
    (("shape", "degree"), 4, r"shape\.(response|coefficients\[0\]) must have 9 entries"),
    (("shape", "cov_resid", 0, 1), 5.0, r"shape\.cov_resid must be a symmetric"),
    (("speed", "cov_resid"), [[1.0, 0.0], [0.0, -1.0]], r"speed\.cov_resid must be positive semidef"),
    (("speed", "coefficients", 0, 0), "0.7", r"speed\.coefficients\[0\]\[0\] must be a finite number; got the string"),
    (("duration", "sigma2"), None, r"duration\.sigma2 must be a finite number; got null"),
    (("duration", "coefficients"), [0.0], r"duration\.coefficients must have 4 entries"),
    (("fs",), 1e12, r"fs must be > 0 and <= 1e\+06"),
    (("format_version",), True, r"format_version must be one of \[1, 2\]; got a boolean"),
    (("format_version",), 3, r"format_version must be one of \[1, 2\]"),
    (("shape", "design", "columns", 1, "factors", 0, "contrast"), [0.0, 1.0],
     r"shape\.design\.columns\[1\]\.factors\[0\]\.contrast must have 3 entries"),
    (("shape", "design", "columns", 1, "factors", 0, "factor"), "C(job)",
     r"shape\.design\.columns\[1\]\.factors\[0\]\.factor must be one of"),
])
def test_tampered_document_names_the_key_path(bundle, path, value, where):
    with pytest.raises(ValueError, match=where):
        TrajectoryModel.from_dict(_set(bundle.to_dict(), path, value))


def test_document_structure_errors(bundle):
    good = bundle.to_dict()
    with pytest.raises(ValueError, match=r"lacks the key\(s\) \['fs'\]"):
        TrajectoryModel.from_dict(_set(good, ("fs",), None, delete=True))
    with pytest.raises(ValueError, match="must be an object; got a list"):
        TrajectoryModel.from_dict([good])
    deep = json.loads(json.dumps(good))
    node = deep["conventions"]
    for _ in range(5000):  # informative entries may not smuggle a RecursionError in
        node["x"] = {}
        node = node["x"]
    try:  # copied, or refused as not plain JSON: never a RecursionError
        TrajectoryModel.from_dict(deep)
    except ValueError as err:
        assert "not plain JSON" in str(err)


@pytest.mark.parametrize("text, what", [
    pytest.param("[]", "must be an object", id="list"),
    pytest.param("[" * 100_000 + "]" * 100_000, "nested", id="deeply-nested"),
    pytest.param('{"fs": Infinity}', "Infinity is not a number", id="infinity"),
    pytest.param("{not json", "not valid JSON", id="not-json"),
    pytest.param(None, "fs must be a finite", id="fs-overflow"),
    pytest.param(b"\xff\xfe{}", "not UTF-8", id="not-utf8"),
])
def test_document_file_errors(bundle, tmp_path, text, what):
    path = tmp_path / "m.json"
    if text is None:
        text = json.dumps(bundle.to_dict()).replace('"fs": 25.0', '"fs": 1e999')
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    with pytest.raises(ValueError, match=what):
        TrajectoryModel.load(path)


def _overlong(bundle, shift):
    doc = bundle.to_dict()
    doc["duration"]["coefficients"][0] += shift  # exp(40) seconds; + 1e6: exp overflows to inf
    return TrajectoryModel.from_dict(doc)


def _small(bundle):
    small = TrajectoryModel.from_dict(bundle.to_dict())
    small.max_frames = 1000  # 5 x 500 frames
    return small


@pytest.mark.parametrize("call, match", [
    pytest.param(lambda b, rows, s, e: _overlong(b, 40.0).predict(rows, s, e),
                 "max_frames_per_trajectory", id="long-duration-predict"),
    pytest.param(lambda b, rows, s, e: _overlong(b, 40.0).simulate(rows, s, e, n_sims=2, seed=0),
                 "max_frames_per_trajectory", id="long-duration-simulate"),
    pytest.param(lambda b, rows, s, e: _overlong(b, 40.0 + 1e6).predict(rows, s, e),
                 "max_frames_per_trajectory", id="infinite-duration"),
    pytest.param(lambda b, rows, s, e: b.predict(rows, s, e, n_frames=10**9),
                 "max_frames_per_trajectory", id="n_frames-1e9"),
    pytest.param(lambda b, rows, s, e: _small(b).predict(rows, s, e, n_frames=500),
                 "max_frames=1000; predict in batches", id="max_frames"),
    pytest.param(lambda b, rows, s, e: b.simulate(rows, s, e, n_sims=10**6, seed=0),
                 "max_trajectories", id="max_trajectories"),
    pytest.param(lambda b, rows, s, e: b.predict(rows, s, e, n_frames=10.5),
                 "whole numbers", id="fractional-n_frames"),
])
def test_prediction_work_is_bounded(bundle, new_rows, ends, call, match):
    start, end = ends
    with pytest.raises(ValueError, match=match):
        call(bundle, new_rows, start, end)


def test_prediction_within_the_bound_runs(bundle, new_rows, ends):
    start, end = ends
    assert len(_small(bundle).predict(new_rows, start, end, n_frames=200)) == 1000
