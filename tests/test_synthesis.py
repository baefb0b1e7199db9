"""The shared synthesis steps, against plain loops and closed forms."""

import numpy as np
import pytest
from scipy import special

from orientreg import _synthesis as synth
from orientreg import quaternion as oq
from orientreg._ragged import layout


def test_layout_against_a_loop():
    n = [3, 2, 5]
    row, i, t, off = layout(n)
    want_row = [r for r, k in enumerate(n) for _ in range(k)]
    want_t = [j / (k - 1) for k in n for j in range(k)]
    np.testing.assert_array_equal(row, want_row)
    np.testing.assert_array_equal(t, want_t)
    np.testing.assert_array_equal(i, [j for k in n for j in range(k)])
    np.testing.assert_array_equal(off, [0, 3, 5, 10])


def test_frames_from_durations():
    np.testing.assert_array_equal(synth.frames_from_durations([[1.02], [0.3]], 25.0, "d"), [[27], [9]])
    with pytest.raises(ValueError, match="fewer than 3 frames"):
        synth.frames_from_durations([0.01], 25.0, "d")
    with pytest.raises(ValueError, match="non-positive"):
        synth.frames_from_durations([np.inf], 25.0, "d")
    with pytest.raises(ValueError, match=r"shape \(2,\)"):
        synth.frames_from_durations([1.0], 25.0, "d", (2,))


def test_mvn_draw_is_the_eigen_factor_of_the_covariance():
    cov = np.array([[2.0, 0.5], [0.5, 1.0]])
    mean = np.array([[1.0, -1.0], [0.0, 3.0]])
    got = synth.mvn_draw(mean, cov, 3, np.random.default_rng(4), scale=[1.0, 2.0])
    z = np.random.default_rng(4).standard_normal((3, 2, 2))
    w, V = np.linalg.eigh(cov)
    L = V @ np.diag(np.sqrt(w))
    np.testing.assert_allclose(got, mean + np.array([1.0, 2.0])[:, None] * (z @ L.T), rtol=0, atol=1e-14)
    np.testing.assert_allclose(L @ L.T, cov, atol=1e-14)


def test_compose_is_slerp_times_expmap():
    rng = np.random.default_rng(0)
    q0 = oq.normalize(rng.normal(size=(2, 4)))
    q1 = oq.normalize(rng.normal(size=(2, 4)))
    P = rng.normal(scale=0.1, size=(2, 1, 3))
    row, _, t, _ = layout([4, 3])
    fn = synth.beta_alpha([2.0, 3.0], [2.0, 1.5])
    alpha = synth.clip_alpha(fn, row, t)
    q = synth.compose(q0, q1, alpha, (2 * t * (1 - t))[:, None], P, row)
    for f in range(len(row)):
        r = row[f]
        a = special.betainc([2.0, 3.0][r], [2.0, 1.5][r], t[f])
        want = oq.qmul(oq.slerp(q0[r], q1[r], a), oq.expmap(2 * t[f] * (1 - t[f]) * P[r, 0]))
        np.testing.assert_allclose(q[f], want, atol=1e-14)


def test_seed_forms():
    g = np.random.default_rng(1)
    assert synth.rng_from(g) is g
    a = synth.rng_from(np.random.SeedSequence(3)).standard_normal()
    assert a == np.random.default_rng(3).standard_normal()
    with pytest.warns(DeprecationWarning):
        assert synth.rng_from(None, 3).standard_normal() == a
