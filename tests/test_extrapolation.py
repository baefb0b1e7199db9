"""Tests of orientreg.extrapolation: how far new rows lie from the training data,
the warnings of every prediction entry point, the saved model's training section,
and the tangent-space distortion check of predictions."""

import json
import math
import warnings
from fractions import Fraction

import numpy as np
import pandas as pd
import pytest
import statsmodels.api as sm

import orientreg as orr
from orientreg import extrapolation as ex
from orientreg.diagnostics import tangent_distortion
from orientreg.mixed import MixedBezierRegression
from orientreg.residuals import SlerpResiduals

START, END = [0, 0, 0, 1.0], [0, 0.0, 0.6, 0.8]


def _data(n_people=12, reps=4, seed=0, size=0.2):
    """People with a height and a weight (correlated), two factors with one empty cell."""
    rng = np.random.default_rng(seed)
    person = np.repeat(np.arange(n_people), reps)
    height = rng.normal(1.7, 0.08, n_people)[person]
    weight = (70 + 150 * (height - 1.7) + rng.normal(0, 1.0, n_people)[person])
    g = np.tile(["a", "b"], len(person) // 2)
    k = np.where(np.arange(len(person)) % 4 < 2, "u", "v")
    k = np.where((g == "b") & (k == "v"), "u", k)  # cell (b, v) never observed
    t = np.linspace(0, 1, 15)
    P = rng.normal(size, 0.05, (len(person), 1, 3)) + 0.3 * (height - 1.7)[:, None, None]
    Z = np.sin(np.pi * t)[None, :, None] * P
    trials = pd.DataFrame({"subject": [f"S{i}" for i in person], "height": height,
                           "weight": weight, "g": g, "k": k,
                           "duration": rng.uniform(0.9, 1.1, len(person)),
                           "beta_a": rng.uniform(1.8, 2.2, len(person)),
                           "beta_b": rng.uniform(1.8, 2.2, len(person))})
    return SlerpResiduals(Z, t=t, trials=trials)


FORMULA = "~ height + weight + C(g) + C(k)"


@pytest.fixture(scope="module")
def sr():
    return _data()


@pytest.fixture(scope="module")
def res(sr):
    return orr.BezierRegression.from_formula(FORMULA, sr).fit()


def _rows(sr, **change):
    base = sr.trials.iloc[[0]].copy()
    base.index = ["new"]
    for key, value in change.items():
        base[key] = value
    return base


def test_leverage_against_statsmodels_hat_matrix(res, sr):
    X = res.model.exog.to_numpy()
    y = res.model.endog.to_numpy()[:, 0]
    ols = sm.OLS(y, X).fit()
    hat = ols.get_influence().hat_matrix_diag
    e = res.extrapolation(sr.trials)
    np.testing.assert_allclose(e.leverage["shape"].to_numpy(), hat, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(e.max_leverage["shape"], hat.max(), rtol=1e-10)
    assert not e.extrapolated.any()
    # a new row: x'(X'X)^-1 x = Var(mean prediction) / sigma^2
    new = _rows(sr, height=1.95, weight=110.0)
    x = res.model._design_for(new)[0]
    se = ols.get_prediction(x).se_mean
    np.testing.assert_allclose(res.extrapolation(new).leverage["shape"], se**2 / ols.scale,
                               rtol=1e-10)


def test_rows_inside_the_data_do_not_warn(res, sr):
    inside = sr.trials.iloc[:5]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res.predict(inside)
        res.predict_trajectory(inside, START, END, n_frames=5)
    assert not res.extrapolation(inside).extrapolated.any()
    assert (res.extrapolation(inside).reason == "").all()


def test_covariate_three_sds_beyond_the_range_warns(res, sr):
    h = sr.trials["height"]
    tall = h.max() + 3 * h.std()
    new = _rows(sr, height=tall, weight=sr.trials["weight"].iloc[0])
    e = res.extrapolation(new)
    assert e.position.loc["new", "height"] == pytest.approx(3.0, rel=1e-12)
    frame = e.to_frame()
    assert frame.loc["new", "height: sds beyond range"] == pytest.approx(3.0, rel=1e-12)
    with pytest.warns(ex.ExtrapolationWarning, match=r"row 'new':.*height = .* is 3 training "
                                                     r"sds above the range"):
        res.predict(new)
    short = _rows(sr, height=h.min() - 0.5 * h.std())
    assert res.extrapolation(short).position.loc["new", "height"] == pytest.approx(-0.5)


def test_leverage_beyond_the_largest_training_leverage_warns(res, sr):
    # tall but light: each covariate inside its range, the combination far from the data
    t = sr.trials
    new = _rows(sr, height=t["height"].quantile(0.9), weight=t["weight"].quantile(0.1))
    e = res.extrapolation(new)
    assert (e.position.loc["new"] == 0).all()
    assert e.leverage.loc["new", "shape"] > e.max_leverage["shape"]
    assert e.reason["new"].startswith("leverage ")
    assert "range" not in e.reason["new"] and "cell" not in e.reason["new"]
    with pytest.warns(ex.ExtrapolationWarning, match="leverage .* > largest training leverage"):
        res.predict_trajectory(new, START, END)


def test_unobserved_cell_warns(res, sr):
    new = _rows(sr, g="b", k="v")
    e = res.extrapolation(new)
    assert not e.cell_observed["new"]
    assert "cell g=b, k=v never observed" in e.reason["new"]
    with pytest.warns(ex.ExtrapolationWarning, match="cell g=b, k=v never observed"):
        res.simulate(new, START, END, n_sims=2, seed=0, n_frames=5)


def test_silenced_by_keyword_and_by_the_warnings_filter(res, sr):
    new = _rows(sr, g="b", k="v")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res.predict(new, check_extrapolation=False)
        res.prediction_band(new, n_sims=50, seed=0, check_extrapolation=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.simplefilter("ignore", ex.ExtrapolationWarning)
        res.predict(new)
    assert "check_extrapolation" in str(__import__("inspect").signature(res.predict))
    for method in (res.predict, res.prediction_band, orr.TrajectoryModel.simulate):
        assert method.__doc__.count("check_extrapolation : bool, default True") == 1


def _one_warning(call):
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        call()
    ours = [w for w in got if issubclass(w.category, ex.ExtrapolationWarning)]
    assert len(ours) == 1, [str(w.message) for w in got]
    assert ours[0].filename == __file__  # points at the caller
    return str(ours[0].message)


@pytest.mark.parametrize("call", [
    lambda r, x: r.predict(x),
    lambda r, x: r.predict_trajectory(x, START, END, n_frames=5),
    lambda r, x: r.simulate(x, START, END, n_sims=2, seed=0, n_frames=5),
    lambda r, x: r.prediction_bands(x, START, END, n_sims=20, seed=0, n_frames=5),
    lambda r, x: r.simulate_curves(x, 3, seed=0),
    lambda r, x: r.prediction_band(x, n_sims=40, seed=0),
])
def test_every_fixed_effects_entry_point_warns_once(res, sr, call):
    msg = _one_warning(lambda: call(res, _rows(sr, g="b", k="v")))
    assert "1 of 1 rows" in msg


def test_mixed_and_spherical_results_warn(sr):
    new = _rows(sr, height=2.3)
    mixed = MixedBezierRegression.from_formula("~ height", sr, groups="subject").fit()
    for call in (lambda: mixed.predict(new), lambda: mixed.predict_trajectory(new, START, END),
                 lambda: mixed.simulate(new, START, END, n_sims=2, seed=0, n_frames=5),
                 lambda: mixed.simulate_curves(new, 3, seed=0),
                 lambda: mixed.prediction_band(new, n_sims=40, seed=0)):
        assert "height = 2.3" in _one_warning(call)
    # the mixed results' leverage is the fixed design's (OLS hat matrix)
    X = mixed.model.exog.to_numpy()
    hat = sm.OLS(np.zeros(len(X)), X).fit().get_influence().hat_matrix_diag
    np.testing.assert_allclose(mixed.extrapolation(sr.trials).leverage["shape"], hat, rtol=1e-10)
    sph = orr.SphericalBezierRegression.from_formula("~ height + C(g) + C(k)", sr).fit()
    for call in (lambda: sph.predict(new), lambda: sph.predict_radius(new),
                 lambda: sph.predict_direction(new)):
        assert "height = 2.3" in _one_warning(call)
    assert not sph.extrapolation(sr.trials).extrapolated.any()


@pytest.fixture(scope="module")
def tm(sr):
    return orr.TrajectoryModel.from_formulas(sr, shape="~ height + C(g) + C(k)",
                                             duration="~ weight")


def test_trajectory_model_entry_points_and_saved_model(tm, sr, tmp_path):
    new = pd.concat([_rows(sr), _rows(sr, g="b", k="v").rename(index={"new": "cell"}),
                     _rows(sr, weight=200.0).rename(index={"new": "heavy"})])
    calls = [lambda m: m.predict(new, START, END),
             lambda m: m.simulate(new, START, END, n_sims=2, seed=0),
             lambda m: m.simulate_joint(new, n_sims=2, seed=0),
             lambda m: m.prediction_band(new, n_sims=40, seed=0)]
    path = tmp_path / "model.json"
    tm.save(path)
    loaded = orr.TrajectoryModel.load(path)
    for call in calls:
        a, b = _one_warning(lambda: call(tm)), _one_warning(lambda: call(loaded))
        assert a == b and "2 of 3 rows" in a
        assert "leverage (duration model)" in a and "weight = 200" in a
    fa, fb = tm.extrapolation(new).to_frame(), loaded.extrapolation(new).to_frame()
    pd.testing.assert_frame_equal(fa, fb, check_exact=True)
    assert fa["extrapolated"].tolist() == [False, True, True]
    doc = json.loads(path.read_text())
    assert set(doc["training"]) == {"shape", "speed", "duration"}


def test_model_file_training_section_is_validated(tm):
    doc = tm.to_dict()
    bad = json.loads(json.dumps(doc))
    bad["training"]["shape"]["max_leverage"] = 2.0
    with pytest.raises(ValueError, match=r"training\.shape\.max_leverage must be"):
        orr.TrajectoryModel.from_dict(bad)
    bad = json.loads(json.dumps(doc))
    bad["training"]["shape"]["xtx_inv"] = [[1.0]]
    with pytest.raises(ValueError, match=r"training\.shape\.xtx_inv"):
        orr.TrajectoryModel.from_dict(bad)
    bad = json.loads(json.dumps(doc))
    bad["training"]["shape"]["cells"]["observed"][0] = ["a"]
    with pytest.raises(ValueError, match=r"training\.shape\.cells\.observed\[0\] must be a list of 2"):
        orr.TrajectoryModel.from_dict(bad)
    bad = json.loads(json.dumps(doc))
    bad["training"]["shape"]["numeric"]["height"]["min"] = 9.0
    with pytest.raises(ValueError, match=r"numeric\['height'\] has min"):
        orr.TrajectoryModel.from_dict(bad)
    # a file without the section still loads and predicts; the check says it cannot run
    old = json.loads(json.dumps(doc))
    del old["training"]
    plain = orr.TrajectoryModel.from_dict(old)
    with pytest.raises(ValueError, match="no summary of its training data"):
        plain.extrapolation(pd.DataFrame({"height": [1.7], "weight": [70.0], "g": ["a"],
                                          "k": ["u"]}))


def test_distortion_radius_inverts_tangent_distortion():
    r = ex.distortion_radius()
    assert float(tangent_distortion(r)) == pytest.approx(ex.DISTORTION_TOLERANCE, rel=1e-9)
    # the frozen default is the root finding's answer
    assert ex.distortion_radius(ex.DISTORTION_TOLERANCE * (1 + 1e-15)) == pytest.approx(r, rel=1e-9)
    r2 = ex.distortion_radius(np.radians(2.0))
    assert r2 > r and float(tangent_distortion(r2)) == pytest.approx(np.radians(2.0), rel=1e-9)
    with pytest.raises(ValueError, match="tolerance"):
        ex.distortion_radius(-1.0)


def test_large_predicted_residuals_warn_of_distortion():
    big = _data(size=1.2)  # curves reaching ~1.2 rad, beyond the ~0.8 rad radius
    res = orr.BezierRegression.from_formula("~ 1", big).fit()
    row = pd.DataFrame(index=["r"])
    with pytest.warns(ex.DistortionWarning, match=r"predicted residual curves of rows 'r'"):
        res.predict(row)
    with pytest.warns(ex.DistortionWarning):
        res.prediction_band(row, n_sims=50, seed=0, check_extrapolation=True)
    small = orr.BezierRegression.from_formula("~ 1", _data()).fit()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        small.predict(row)


def test_band_widest_point_against_a_loop(res, sr):
    from orientreg.bands import band_from_draws

    rows = sr.trials.iloc[:3]
    draws = res.simulate_curves(rows, 300, seed=1)
    mean = res.model.evaluate(res.predict(rows))
    band = band_from_draws(mean, draws, sr.t, level=0.9, cones=True)
    w = band.widest()
    for i in range(3):
        width = [np.linalg.norm(band.upper[i, k] - band.lower[i, k]) for k in range(len(band.t))]
        k = int(np.argmax(width))
        sizes = sorted(np.linalg.norm(draws[s, i, k]) for s in range(300))
        assert w["t"].iloc[i] == band.t[k]
        assert w["width"].iloc[i] == pytest.approx(width[k], rel=1e-12)
        assert w["angle"].iloc[i] == pytest.approx(sizes[math.ceil(301 * Fraction("0.9")) - 1], rel=1e-12)
        assert w["cone"].iloc[i] == band.cone[i, k]
    # a band from limits alone: the farthest corner
    from orientreg.bands import PredictionBand

    hand = PredictionBand(band.t, band.mean, band.lower, band.upper, 0.9, "pointwise")
    far = np.maximum(np.abs(band.lower), np.abs(band.upper))
    k = hand.widest()["t"].map(lambda t: int(np.flatnonzero(band.t == t)[0])).to_numpy()
    np.testing.assert_allclose(hand.widest()["angle"],
                               np.linalg.norm(far[np.arange(3), k], axis=-1), rtol=1e-12)


def _leaves(doc, path=()):
    yield path, doc
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _leaves(v, path + (k,))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from _leaves(v, path + (i,))


@pytest.mark.slow  # deselected in .ci/run's extra configurations (pyproject)
def test_tampered_training_sections_refused_or_checked(tm, sr):
    """Every entry of the training section replaced by bad values (or deleted): the
    document is refused naming the key path, or loads and its check runs."""
    good = tm.to_dict()
    rows = sr.trials.iloc[:3]
    bad_values = [float("nan"), float("inf"), None, "1", [], {}, True, 1e300, -1.0]
    cases = [(p, b, d) for p, _ in _leaves(good["training"], ("training",)) if len(p) > 1
             for b, d in [(None, True)] + [(b, False) for b in bad_values]]
    rng = np.random.default_rng(3)
    refused = 0
    for i in rng.choice(len(cases), size=min(300, len(cases)), replace=False):
        path, bad, delete = cases[i]
        doc = json.loads(json.dumps(good))
        node = doc
        for k in path[:-1]:
            node = node[k]
        if delete:
            del node[path[-1]]
        else:
            node[path[-1]] = bad
        try:
            loaded = orr.TrajectoryModel.from_dict(doc)
        except ValueError as err:
            assert str(err).startswith("model file: "), str(err)
            refused += 1
            continue
        frame = loaded.extrapolation(rows).to_frame()
        assert len(frame) == 3
    assert refused > 0.8 * min(300, len(cases))


def test_predicted_and_simulated_trajectories_export_to_bvh_and_sto(tm, sr, tmp_path):
    """A predicted trajectory (TrajectoryModel.predict's long table) written through
    orr.io.write_bvh (minimal chain, one joint per trial) and write_sto reads back."""
    from orientreg import quaternion as oq

    frame = tm.predict(sr.trials.iloc[:2], START, END, n_frames=21)
    cols = ["qx", "qy", "qz", "qw"]
    bvh = orr.io.read_bvh(orr.io.write_bvh(tmp_path / "pred.bvh", frame, body="trial"))
    sto = orr.io.read_sto(orr.io.write_sto(tmp_path / "pred.sto", frame))
    for trial, want in frame.groupby("trial"):
        got = bvh[bvh["body"] == str(trial)]
        assert len(got) == 21
        assert oq.angle(got[cols].to_numpy(), want[cols].to_numpy()).max() < 1e-12
        got = sto[sto["body"] == str(trial)]
        assert oq.angle(got[cols].to_numpy(), want[cols].to_numpy()).max() < 1e-12
    sims = tm.simulate(sr.trials.iloc[:1], START, END, n_sims=3, seed=0, n_frames=11)
    sims["body"] = "sim" + sims["sim"].astype(str)
    back = orr.io.read_bvh(orr.io.write_bvh(tmp_path / "sims.bvh", sims.drop(columns="trial")))
    assert sorted(set(back["body"]) - {"root"}) == ["sim0", "sim1", "sim2"]
