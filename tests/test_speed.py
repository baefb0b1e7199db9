"""Tests for orientreg.speed: ragged speed profiles, Beta fits, average profile."""

import warnings

import numpy as np
import pytest
from scipy import optimize, stats
from scipy.spatial.transform import Rotation
from scipy.special import betainc

from orientreg import quaternion as oq
from orientreg import speed


def ragged_random(lengths, seed=0, scale=0.1):
    rng = np.random.default_rng(seed)
    parts = []
    for n in lengths:
        R = Rotation.random(random_state=rng.integers(1 << 30))
        steps = Rotation.from_rotvec(rng.normal(size=(n - 1, 3)) * scale)
        Rs = [R]
        for s in steps:
            Rs.append(Rs[-1] * s)
        parts.append(Rotation.concatenate(Rs).as_quat())
    off = np.concatenate([[0], np.cumsum(lengths)])
    return np.concatenate(parts), off


def test_relative_time():
    np.testing.assert_array_equal(speed.relative_time([0, 4, 6]),
                                  [0, 1 / 3, 2 / 3, 1, 0, 1])


def test_speed_profile_matches_scipy_loop():
    lengths = [5, 17, 3, 40]
    q, off = ragged_random(lengths)
    q = q * np.random.default_rng(1).choice([-1, 1], size=(len(q), 1))  # sign flips
    alpha = speed.speed_profile(q, off)
    for k in range(len(lengths)):
        R = Rotation.from_quat(q[off[k]:off[k + 1]])
        c = np.concatenate([[0], np.cumsum((R[:-1].inv() * R[1:]).magnitude())])
        np.testing.assert_allclose(alpha[off[k]:off[k + 1]], c / c[-1], rtol=1e-12, atol=1e-14)
        assert alpha[off[k]] == 0.0 and alpha[off[k + 1] - 1] == 1.0


def test_speed_profile_tiny_steps_exact():
    # steps of 1e-8 and 3e-8 rad: arccos of the dot product would give 0 or garbage
    v = np.array([0.0, 1e-8, 2e-8, 5e-8])
    q = oq.expmap(np.outer(v, [1.0, 0, 0]))
    np.testing.assert_allclose(speed.speed_profile(q, [0, 4]), v / v[-1], rtol=1e-7)


def test_speed_profile_non_rotating_is_relative_time():
    q = np.tile([0.0, 0.0, 0.0, 1.0], (6, 1))
    np.testing.assert_array_equal(speed.speed_profile(q, [0, 2, 6]), [0, 1, 0, 1 / 3, 2 / 3, 1])


def test_average_profile_matches_loop():
    q, off = ragged_random([5, 17, 3, 40], seed=2)
    alpha = speed.speed_profile(q, off)
    u = np.linspace(0, 1, 11)
    expected = np.mean([np.interp(u, np.linspace(0, 1, off[k + 1] - off[k]),
                                  alpha[off[k]:off[k + 1]]) for k in range(4)], axis=0)
    np.testing.assert_allclose(speed.average_profile(alpha, off, 11), expected, atol=1e-15)


@pytest.mark.parametrize("n", [30, 50])
def test_fit_beta_recovers_noiseless(n):
    A, B = np.meshgrid([1.0, 1.5, 2.0, 3.0, 5.0, 8.0], [1.0, 1.5, 2.5, 4.0, 6.0])
    A, B = A.ravel(), B.ravel()
    t = np.linspace(0, 1, n)
    alpha = betainc(A[:, None], B[:, None], t).ravel()
    off = np.arange(len(A) + 1) * n
    a, b = speed.fit_beta(alpha, off)
    np.testing.assert_allclose(a, A, rtol=0.02)
    np.testing.assert_allclose(b, B, rtol=0.02)
    assert np.all(a > 0) and np.all(b > 0)


def test_bad_offsets():
    with pytest.raises(ValueError, match="offsets"):
        speed.speed_profile(np.tile([0, 0, 0, 1.0], (3, 1)), [0, 2])
    with pytest.raises(ValueError, match="fewer than 2 frames"):
        speed.speed_profile(np.tile([0, 0, 0, 1.0], (3, 1)), [0, 2, 3])


def test_fit_beta_edge_profiles_positive_no_warnings():
    # (filterwarnings=error makes any RuntimeWarning fail this test)
    profiles = [
        np.array([0.0, 0.5, 1.0]),  # 3 frames, uniform
        np.array([0.0, 1.0, 1.0, 1.0, 1.0]),  # all rotation in the first step
        np.array([0.0, 0.0, 0.0, 0.0, 1.0]),  # all in the last step
        np.linspace(0, 1, 9),  # uniform speed: Beta(1, 1)
        np.array([0.0, 0.0, 0.5, 0.5, 1.0, 1.0]),  # stop and go
        betainc(0.3, 25.0, np.linspace(0, 1, 12)),  # extreme shape
    ]
    alpha = np.concatenate(profiles)
    off = np.concatenate([[0], np.cumsum([len(p) for p in profiles])])
    a, b = speed.fit_beta(alpha, off)
    assert np.all(np.isfinite(a)) and np.all(np.isfinite(b))
    assert np.all(a > 0) and np.all(b > 0)
    np.testing.assert_allclose([a[3], b[3]], [1.0, 1.0], rtol=1e-5)


def test_fit_beta_noisy_is_close_and_vectorised_equals_single():
    rng = np.random.default_rng(7)
    A, B = rng.uniform(1.5, 4, 40), rng.uniform(1.5, 4, 40)
    lengths = rng.integers(25, 60, 40)
    parts = []
    for a, b, n in zip(A, B, lengths):
        f = betainc(a, b, np.linspace(0, 1, n)) + rng.normal(size=n) * 0.002
        f = np.maximum.accumulate(f)
        parts.append((f - f[0]) / (f[-1] - f[0]))
    off = np.concatenate([[0], np.cumsum(lengths)])
    a, b = speed.fit_beta(np.concatenate(parts), off)
    assert np.median(np.abs(a / A - 1)) < 0.05
    k = 17  # one trial alone gives the same fit
    a1, b1 = speed.fit_beta(parts[k], [0, lengths[k]])
    np.testing.assert_allclose([a1[0], b1[0]], [a[k], b[k]], rtol=1e-12)


def test_fit_beta_bad_input():
    with pytest.raises(ValueError, match="NaN or infinite values in trials at positions \\[1\\]"):
        speed.fit_beta(np.array([0, 0.5, 1, 0, np.nan, 1]), [0, 3, 6])
    with pytest.raises(ValueError, match="decreases within trials at positions \\[0\\]"):
        speed.fit_beta(np.array([0, 0.6, 0.5, 1]), [0, 4])


def test_beta_speed_profile_object():
    prof = speed.BetaSpeedProfile(2.5, 3.5)
    t = np.linspace(0, 1, 7)
    np.testing.assert_allclose(prof.alpha(t), betainc(2.5, 3.5, t))
    from scipy.special import beta as beta_fn
    closed = t ** 1.5 * (1 - t) ** 2.5 / beta_fn(2.5, 3.5)  # the Beta density, written out
    np.testing.assert_allclose(prof.density(t), closed, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(prof.alpha([-0.5, 1.5]), [0.0, 1.0])  # clipped
    with pytest.raises(ValueError, match="positive"):
        speed.BetaSpeedProfile(0.0, 1.0)


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 2**30), st.lists(st.integers(2, 30), min_size=1, max_size=5))
def test_speed_profile_invariances(seed, lengths):
    q, off = ragged_random(lengths, seed=seed % 10000, scale=0.3)
    rng = np.random.default_rng(seed)
    alpha = speed.speed_profile(q, off)
    assert np.all(np.diff(alpha)[np.diff(alpha) < 0] <= -0.5)  # only drops between trials
    assert np.all((alpha >= 0) & (alpha <= 1))
    G = Rotation.random(random_state=seed % 1000).as_quat()
    flips = rng.choice([-1.0, 1.0], size=(len(q), 1))
    for other in (oq.qmul(G, q), oq.qmul(q, G), q * flips):
        np.testing.assert_allclose(speed.speed_profile(other, off), alpha, atol=1e-10)


# ---- short and degenerate trials (issue 16, item 6) --------------------------

def _beta_cdf_error(a, b, alpha, off):
    """Oracle: largest |BetaCDF(t_i) - alpha_i| per trial, a plain loop over scipy.stats.beta."""
    out = []
    for k in range(len(off) - 1):
        y = alpha[off[k]:off[k + 1]]
        t = np.linspace(0, 1, len(y))
        out.append(np.max(np.abs(stats.beta.cdf(t, a[k], b[k]) - y)))
    return np.array(out)


def _lsq_oracle(y):
    """Oracle: scipy.optimize.least_squares of the CDF over (log a, log b), several starts."""
    t = np.linspace(0, 1, len(y))
    best = None
    for start in [(0.0, 0.0), (1.0, 1.0), (2.5, 2.5), (0.0, 2.0), (2.0, 0.0), (3.0, 1.5), (1.5, 3.0)]:
        r = optimize.least_squares(lambda p: stats.beta.cdf(t, np.exp(p[0]), np.exp(p[1])) - y,
                                   start, bounds=([np.log(1e-3)] * 2, [np.log(5e3)] * 2),
                                   xtol=1e-14, ftol=1e-14, gtol=1e-14)
        if best is None or r.cost < best.cost:
            best = r
    return 2 * best.cost


def test_fit_beta_all_rotation_in_last_step_keeps_mean():
    # was a = b = 1e4 (centred at t = 0.5, CDF error 1.0): a and b clipped separately
    a, b = speed.fit_beta(np.array([0, 0, 0, 1.0]), [0, 4])
    assert a[0] + b[0] == pytest.approx(1e4, rel=1e-12)  # the concentration is clipped
    assert a[0] / (a[0] + b[0]) == pytest.approx(5 / 6, rel=1e-12)  # mean of the increments
    assert _beta_cdf_error(a, b, np.array([0, 0, 0, 1.0]), [0, 4])[0] < 1e-10


def test_fit_beta_short_noiseless_falls_back_with_warning():
    # was (2.29, 2.29) without warning: the moment iteration converged to a poor fit
    alpha = np.concatenate([np.linspace(0, 1, 6), betainc(18.0, 18.0, np.linspace(0, 1, 4))])
    with pytest.warns(speed.BetaFitWarning, match=r"positions \[1\]"):
        a, b = speed.fit_beta(alpha, [0, 6, 10])
    np.testing.assert_allclose([a[1], b[1]], [18.0, 18.0], rtol=1e-5)
    np.testing.assert_allclose([a[0], b[0]], [1.0, 1.0], rtol=1e-6)  # untouched
    a0, b0 = speed.fit_beta(alpha, [0, 6, 10], max_cdf_error=None)  # the old moment fit
    assert _beta_cdf_error(a0, b0, alpha, [0, 6, 10])[1] > 0.2


@pytest.mark.parametrize("n", [3, 4, 5])
def test_fit_beta_short_trials_grid(n):
    shapes = [0.5, 1.0, 2.0, 5.0, 10.0, 20.0]
    A, B = np.meshgrid(shapes, shapes)
    A, B = A.ravel(), B.ravel()
    t = np.linspace(0, 1, n)
    alpha = stats.beta.cdf(t[None, :], A[:, None], B[:, None]).ravel()
    off = np.arange(len(A) + 1) * n
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", speed.BetaFitWarning)
        a, b = speed.fit_beta(alpha, off)
    assert np.all(a >= 1e-3) and np.all(b >= 1e-3) and np.all(a + b <= 1e4 * (1 + 1e-12))
    err = _beta_cdf_error(a, b, alpha, off)
    # a Beta CDF through the frames exists (the truth), so every fit is within the threshold
    assert np.all(err <= speed.MAX_CDF_ERROR)
    refit = set()
    for w in caught:
        refit |= set(int(k) for k in str(w.message).split("positions [")[1].split("]")[0].split(", "))
    m0 = speed.fit_beta(alpha, off, max_cdf_error=None)
    err0 = _beta_cdf_error(*m0, alpha, off)
    assert refit == set(np.flatnonzero(err0 > speed.MAX_CDF_ERROR).tolist())
    for k in refit:  # a refitted trial reaches the least-squares optimum
        y = alpha[off[k]:off[k + 1]]
        sse = np.sum((stats.beta.cdf(t, a[k], b[k]) - y) ** 2)
        assert sse <= _lsq_oracle(y) + 1e-10


def test_fit_beta_lsq_fallback_matches_scipy_on_noisy_short_trials():
    rng = np.random.default_rng(3)
    parts = []
    for _ in range(12):  # 4 frames, peaked profiles: where the moment iteration can fail
        n = 4
        y = stats.beta.cdf(np.linspace(0, 1, n), rng.uniform(14, 24), rng.uniform(14, 24))
        y = np.clip(y + rng.normal(size=n) * 0.005, 0, 1)
        y = np.maximum.accumulate(y)
        parts.append((y - y[0]) / (y[-1] - y[0]))
    alpha = np.concatenate(parts)
    off = np.concatenate([[0], np.cumsum([len(p) for p in parts])])
    m0 = speed.fit_beta(alpha, off, max_cdf_error=None)
    poor = np.flatnonzero(_beta_cdf_error(*m0, alpha, off) > speed.MAX_CDF_ERROR)
    assert poor.size > 0
    with pytest.warns(speed.BetaFitWarning):
        a, b = speed.fit_beta(alpha, off)
    for k in poor:
        y = parts[k]
        t = np.linspace(0, 1, len(y))
        sse = np.sum((stats.beta.cdf(t, a[k], b[k]) - y) ** 2)
        assert sse <= _lsq_oracle(y) * (1 + 1e-6) + 1e-12
    keep = np.setdiff1d(np.arange(len(parts)), poor)
    np.testing.assert_array_equal(a[keep], m0[0][keep])
