"""Tests for orientreg.bands and the prediction_band methods (pointwise and simultaneous)."""

import math
from fractions import Fraction

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation

from orientreg import bands, bezier
from orientreg.model import BezierRegression
from orientreg.predictor import TrajectoryModel
from orientreg.residuals import SlerpResiduals


def truth_curves(n, groups, rng, n_points=30, degree=3):
    """Curves from a known truth: Gaussian control points per group + smooth deviations."""
    t = np.linspace(0, 1, n_points)
    B = bezier.design_matrix(t, degree)
    k = degree - 1
    means = {"a": np.full(3 * k, 0.2), "b": np.linspace(-0.1, 0.3, 3 * k), "c": np.zeros(3 * k)}
    A = np.random.default_rng(123).normal(size=(3 * k, 3 * k)) * 0.03  # fixed truth
    cov = A @ A.T + 0.001 * np.eye(3 * k)
    g = np.asarray(groups)
    mu = np.stack([means[x] for x in g])
    P = mu + rng.multivariate_normal(np.zeros(3 * k), cov, size=n)
    Z = np.einsum("nk,ikc->inc", B, P.reshape(n, k, 3))
    # within-curve deviation: high-frequency sines, zero at both ends, made orthogonal
    # to the basis on the grid (the model's assumption: deviations independent of the
    # control points)
    S = np.stack([np.sin(5 * np.pi * t), np.sin(7 * np.pi * t)], axis=1)
    S -= B @ np.linalg.lstsq(B[1:-1], S[1:-1], rcond=None)[0]
    coef = rng.normal(0, 1, (n, 2, 3)) * np.array([0.01, 0.005])[None, :, None]
    return Z + np.einsum("nj,ijc->inc", S, coef)


@pytest.fixture(scope="module")
def fitted():
    rng = np.random.default_rng(11)
    g = np.array(["a", "b", "c"] * 200)
    Z = truth_curves(len(g), g, rng)
    sr = SlerpResiduals(Z, trials=pd.DataFrame({"g": g}))
    return BezierRegression.from_formula("~ C(g)", sr, degree=3).fit()


def rank_up(n, level):
    """ceil((n + 1) level) in exact rationals of the nominal level (the oracle of the rank rule)."""
    return math.ceil((n + 1) * Fraction(level))


def rank_low(n, level):
    return math.floor((n + 1) * (1 - Fraction(level)) / 2)


def test_pointwise_band_is_the_order_statistics_loop():
    rng = np.random.default_rng(0)
    draws = rng.normal(size=(400, 2, 7, 3)) * np.linspace(0, 1, 7)[None, None, :, None]
    mean = np.zeros((2, 7, 3))
    t = np.linspace(0, 1, 7)
    band = bands.band_from_draws(mean, draws, t, level=0.9, kind="pointwise")
    lo_rank = rank_low(400, "0.9")  # 20: a new draw is inside with probability 381/401
    for i in range(2):
        for k in range(7):
            for c in range(3):
                x = sorted(draws[:, i, k, c])
                assert band.lower[i, k, c] == x[lo_rank - 1]
                assert band.upper[i, k, c] == x[400 - lo_rank]


def test_simultaneous_band_is_the_leave_one_out_studentised_max_loop():
    rng = np.random.default_rng(1)
    t = np.linspace(0, 1, 6)
    scale = np.sin(np.pi * t)  # zero at both ends
    draws = rng.normal(size=(500, 2, 6, 3)) * scale[None, None, :, None] + 0.01
    mean = np.full((2, 6, 3), 0.01)
    band = bands.band_from_draws(mean, draws, t, level=0.8, kind="simultaneous")
    k80 = rank_up(500, "0.8")
    for i in range(2):
        d = draws[:, i] - mean[i]
        sd = np.sqrt((d ** 2).mean(axis=0))
        stats = []
        for s in range(500):  # each draw against the root mean square of the others
            others = np.delete(d, s, axis=0)
            sd_o = np.sqrt((others ** 2).mean(axis=0))
            stats.append(max(abs(d[s, k, c]) / sd_o[k, c] for k in range(1, 5) for c in range(3)))
        crit = sorted(stats)[k80 - 1]
        assert band.critical[i] == pytest.approx(crit, rel=1e-12)
        np.testing.assert_allclose(band.upper[i], mean[i] + crit * sd, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(band.lower[i], mean[i] - crit * sd, rtol=1e-12, atol=1e-15)
    # a draw's in-sample statistic is at most its leave-one-out one: at least the rank's
    # share of the calibration draws is inside, and not much more
    inside = np.mean([band.contains(draws[:, i], row=np.full(500, i)).mean() for i in range(2)])
    assert k80 / 500 <= inside <= k80 / 500 + 0.01


def test_cones_match_rotation_angle_loop():
    rng = np.random.default_rng(2)
    t = np.linspace(0, 1, 5)
    mean = rng.normal(0, 0.3, (1, 5, 3))
    draws = mean[None] + rng.normal(0, 0.1, (300, 1, 5, 3))
    band = bands.band_from_draws(mean, draws, t, level=0.9, kind="pointwise", cones=True)
    for k in range(5):
        ang = [(Rotation.from_rotvec(mean[0, k]).inv() * Rotation.from_rotvec(draws[s, 0, k])).magnitude()
               for s in range(300)]
        assert band.cone[0, k] == pytest.approx(sorted(ang)[rank_up(300, "0.9") - 1], rel=1e-9)
        size = sorted(np.linalg.norm(draws[:, 0, k], axis=-1))
        assert band.reach[0, k] == size[rank_up(300, "0.9") - 1]
    sim = bands.band_from_draws(mean, draws, t, level=0.9, kind="simultaneous", cones=True)
    assert np.all(sim.cone[0, 1:-1] >= band.cone[0, 1:-1] * 0.999)


@pytest.mark.parametrize("level", ["0.5", "0.8", "0.9", "0.95", "0.975", "0.99", "0.999"])
def test_fewest_draws_is_the_first_n_with_the_ranks_inside(level):
    pw = next(n for n in range(1, 5000) if rank_low(n, level) >= 1)
    sim = next(n for n in range(2, 5000) if rank_up(n, level) <= n)
    assert bands.fewest_draws(float(level)) == pw
    assert bands.fewest_draws(float(level), "simultaneous") == sim
    t = np.linspace(0, 1, 4)
    for kind, need in (("pointwise", pw), ("simultaneous", sim)):
        draws = np.random.default_rng(0).normal(size=(need, 1, 4, 3))
        bands.band_from_draws(np.zeros((1, 4, 3)), draws, t, level=float(level), kind=kind)
        with pytest.raises(ValueError, match=f"{need - 1} simulated curves cannot calibrate a level "
                                             f"{float(level):g} band: a {kind} band needs at least {need}"):
            bands.band_from_draws(np.zeros((1, 4, 3)), draws[1:], t, level=float(level), kind=kind)


@pytest.mark.parametrize("kind", ["pointwise", "simultaneous"])
def test_band_from_the_fewest_draws_holds_its_level(kind):
    # Known truth: Gaussian curves (21 points x 3 coordinates).  Over 300 calibrations
    # from the fewest draws (39 / 19), the share of 40 new curves inside is the level:
    # Monte Carlo sd about 0.004; interpolated quantiles with in-sample sds gave
    # 0.90 pointwise from 39 draws and 0.56 simultaneous from 19.
    rng = np.random.default_rng(7)
    t = np.linspace(0, 1, 21)
    shape = (np.sin(np.pi * t) + 0.2)[None, None, :, None]
    n = bands.fewest_draws(0.95, kind)
    hit = []
    for _ in range(300):
        band = bands.band_from_draws(np.zeros((1, 21, 3)), shape * rng.normal(size=(n, 1, 21, 3)),
                                     t, level=0.95, kind=kind)
        fresh = shape[0] * rng.normal(size=(40, 21, 3))
        if kind == "pointwise":
            hit.append(((fresh >= band.lower[0]) & (fresh <= band.upper[0])).mean())
        else:
            hit.append(band.contains(fresh).mean())
    assert np.mean(hit) == pytest.approx(0.95, abs=0.015)


def test_draw_curves_same_control_points_as_simulate(fitted):
    exog = pd.DataFrame({"g": ["a", "c"]})
    _, cp = fitted.simulate(exog, [0, 0, 0, 1.0], [0, 0, 0.6, 0.8], n_sims=7, seed=5,
                            n_frames=5, return_control_points=True)
    t = fitted.model.data.t
    basis = fitted.model.basis_matrix(t)
    mean = fitted.predict(exog).reshape(2, -1)
    Z = bands.draw_curves(mean, fitted.cov_resid.to_numpy(), basis, 7, seed=5)
    np.testing.assert_allclose(Z, np.einsum("nk,smkc->smnc", basis, cp), rtol=1e-12, atol=1e-14)


def test_draw_curves_covariance_monte_carlo(fitted):
    cov = fitted.cov_resid.to_numpy()
    basis = np.zeros((3, 2))
    basis[1] = [1.0, 0.0]  # the curve at t_1 is the first control point
    Z = bands.draw_curves(np.zeros((1, 6)), cov, basis, 20000, seed=3)
    S = np.cov(Z[:, 0, 1].T)
    # Monte Carlo sd of a sample covariance: sqrt((s_ii s_jj + s_ij^2) / n); allow 4 sd
    sd = np.sqrt((np.outer(np.diag(cov[:3, :3]), np.diag(cov[:3, :3])) + cov[:3, :3] ** 2) / 20000)
    assert np.all(np.abs(S - cov[:3, :3]) < 4 * sd)


def test_draw_curves_multivariate_t_rows(fitted):
    from scipy import stats

    cov = fitted.cov_resid.to_numpy()
    basis = np.zeros((3, 2))
    basis[1] = [1.0, 0.0]
    mean = np.zeros((2, 6))
    Z = bands.draw_curves(mean, cov, basis, 20000, seed=3, df=[4.0, np.inf])
    G = bands.draw_curves(mean, cov, basis, 20000, seed=3)
    np.testing.assert_array_equal(Z[:, 1], G[:, 1])  # df inf: the same normals
    # row 0: t with 4 df, scale sqrt(cov_00); a plain quadratic form is 3 F(3, 4)
    x = Z[:, 0, 1, 0] / np.sqrt(cov[0, 0])
    assert stats.kstest(x, stats.t(4).cdf).pvalue > 1e-3
    q = np.einsum("sa,ab,sb->s", Z[:, 0, 1], np.linalg.inv(cov[:3, :3]), Z[:, 0, 1]) / 3
    assert stats.kstest(q, stats.f(3, 4).cdf).pvalue > 1e-3
    with pytest.raises(ValueError, match="df must be positive"):
        bands.draw_curves(mean, cov, basis, 5, df=[0.0, 1.0])


def test_simultaneous_band_whole_curve_coverage_on_the_models_own_truth(fitted):
    # 2000 new curves from the generating truth (800, 800, 400 per group); the band is
    # calibrated on n_sims = 4000 draws.  Monte Carlo sd of the coverage estimate
    # is sqrt(.95 .05 / 2000) = 0.49 points, that of the band's own calibration
    # about the same: the 1.5-point tolerance is about 2.2 combined sd (fixed seeds).
    rng = np.random.default_rng(99)
    g = np.array(["a", "b", "c", "a", "b"] * 400)
    new = truth_curves(len(g), g, rng)
    exog = pd.DataFrame({"g": ["a", "b", "c"]})
    row = pd.Series({"a": 0, "b": 1, "c": 2})[g].to_numpy()
    sim = fitted.prediction_band(exog, level=0.95, kind="simultaneous", n_sims=4000, seed=1)
    cover = sim.contains(new, row=row).mean()
    assert abs(cover - 0.95) < 0.015, cover
    pw = fitted.prediction_band(exog, level=0.95, kind="pointwise", n_sims=4000, seed=1)
    inside = pw.contains(new, row=row, pointwise=True)[:, 1:-1]
    assert abs(inside.mean() - 0.95) < 0.01  # averaged over 28 x 3 points: smaller MC error
    assert pw.contains(new, row=row).mean() < 0.8  # a pointwise band is no whole-curve band


def test_trajectory_model_band_equals_results_band_without_within(fitted):
    sr = fitted.model.data
    rng = np.random.default_rng(0)
    n = len(sr.trials)
    trials = sr.trials.assign(duration=rng.uniform(0.8, 1.2, n), beta_a=rng.uniform(1.5, 2.5, n),
                              beta_b=rng.uniform(1.5, 2.5, n))
    sr2 = SlerpResiduals(sr.tangent, trials=trials)
    tm = TrajectoryModel.from_formulas(sr2, shape="~ C(g)", degree=3)
    exog = pd.DataFrame({"g": ["b", "a"]}, index=["x", "y"])
    b1 = tm.prediction_band(exog, kind="simultaneous", n_sims=300, seed=4, n_points=30, cones=True,
                            within=False)
    b2 = tm.shape.prediction_band(exog, kind="simultaneous", n_sims=300, seed=4, within=False,
                                  parameter_uncertainty=False, cones=True)
    for name in ("t", "mean", "lower", "upper", "cone"):
        np.testing.assert_allclose(getattr(b1, name), getattr(b2, name), rtol=1e-10, atol=1e-13)
    assert list(b1.index) == ["x", "y"]
    assert b1.to_frame().shape == (60, 10)


def test_bad_input(fitted):
    exog = pd.DataFrame({"g": ["a"]})
    with pytest.raises(ValueError, match="kind"):
        fitted.prediction_band(exog, kind="whole")
    with pytest.raises(ValueError, match="level"):
        fitted.prediction_band(exog, level=95)
    with pytest.raises(ValueError, match="n_sims"):
        fitted.prediction_band(exog, n_sims=0)
    band = fitted.prediction_band(exog, n_sims=50, seed=0)
    with pytest.raises(ValueError, match="curves must have shape"):
        band.contains(np.zeros((3, 7, 3)))


def test_saved_model_bands_match_in_memory_bands(fitted, tmp_path):
    # the file carries the within-curve deviations as principal components (Gaussian
    # scores); the truth's deviations are Gaussian, so the saved model's band must
    # equal the in-memory bootstrap band up to Monte Carlo error.  With 8000 draws the
    # sd of a 2.5% / 97.5% quantile is about 0.03 sd of the curve (2 % of the band's
    # half-width); the tolerance, 6 % of the half-width at every point, is 3 such sd.
    sr = fitted.model.data
    rng = np.random.default_rng(0)
    n = len(sr.trials)
    trials = sr.trials.assign(duration=rng.uniform(0.8, 1.2, n), beta_a=rng.uniform(1.5, 2.5, n),
                              beta_b=rng.uniform(1.5, 2.5, n))
    tm = TrajectoryModel.from_formulas(SlerpResiduals(sr.tangent, trials=trials), shape="~ C(g)",
                                       degree=3)
    path = tmp_path / "m.json"
    tm.save(path)
    assert path.stat().st_size < 200_000
    loaded = TrajectoryModel.load(path)
    exog = pd.DataFrame({"g": ["a", "c"]})
    kw = dict(level=0.95, n_sims=8000, seed=2)
    for kind in ("pointwise", "simultaneous"):
        mem = tm.shape.prediction_band(exog, kind=kind, parameter_uncertainty=False, **kw)
        disk = loaded.prediction_band(exog, kind=kind, n_points=30, **kw)
        half = (mem.upper - mem.lower)[:, 1:-1] / 2
        for lim in ("lower", "upper"):
            diff = np.abs(getattr(disk, lim) - getattr(mem, lim))[:, 1:-1]
            assert np.all(diff < 0.06 * half), (kind, lim, float((diff / half).max()))
    pw = loaded.prediction_band(exog, kind="pointwise", n_points=30, **kw)
    without = loaded.prediction_band(exog, kind="pointwise", n_points=30, within=False, **kw)
    assert np.mean((without.upper - without.lower)[:, 1:-1] < (pw.upper - pw.lower)[:, 1:-1]) > 0.9


def test_bootstrap_residual_curves_loop(fitted):
    # oracle: least squares by numpy on the design, whole residual curves, the same picks
    exog = pd.DataFrame({"g": ["b", "c"]})
    Z = fitted.simulate_curves(exog, 6, seed=8, parameter_uncertainty=False, residuals="bootstrap")
    data = fitted.model.data
    X = fitted.model.exog.to_numpy()
    basis = fitted.model.basis_matrix(data.t)
    Y = fitted.model.endog.to_numpy()
    B = np.linalg.lstsq(X, Y, rcond=None)[0]
    pick = np.random.default_rng(8).integers(len(Y), size=(6, 2))
    x_new = np.array([[1.0, 1.0, 0.0], [1.0, 0.0, 1.0]])  # Intercept, C(g)[T.b], C(g)[T.c]
    for s in range(6):
        for i in range(2):
            j = pick[s, i]
            fit_j = basis @ (X[j] @ B).reshape(-1, 3)
            resid = data.tangent[j] - fit_j
            resid[[0, -1]] = 0.0
            expected = basis @ (x_new[i] @ B).reshape(-1, 3) + resid
            np.testing.assert_allclose(Z[s, i], expected, rtol=1e-9, atol=1e-12)
    with pytest.raises(ValueError, match="residuals must be"):
        fitted.simulate_curves(exog, 2, residuals="normal")
    band = fitted.prediction_band(exog, n_sims=200, seed=0, residuals="bootstrap", kind="simultaneous")
    assert band.upper.shape == (2, 30, 3)
