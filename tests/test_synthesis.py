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


def test_mvn_draw_one_covariance_per_row_against_a_loop():
    rng = np.random.default_rng(7)
    A = rng.normal(size=(3, 4, 4))
    cov = A @ np.swapaxes(A, 1, 2)
    cov[2] = np.diag([1.0, 0.0, 2.0, 0.0])  # semi-definite rows too
    mean = rng.normal(size=(3, 4))
    got = synth.mvn_draw(mean, cov, 5, np.random.default_rng(3), scale=[1.0, 0.5, 2.0])
    z = np.random.default_rng(3).standard_normal((5, 3, 4))
    for i, s in enumerate([1.0, 0.5, 2.0]):
        w, V = np.linalg.eigh(cov[i])
        L = V @ np.diag(np.sqrt(np.clip(w, 0.0, None)))
        np.testing.assert_allclose(got[:, i], mean[i] + s * (z[:, i] @ L.T), rtol=0, atol=1e-13)
    with pytest.raises(ValueError, match=r"one covariance per row needs mean \(m, k\)"):
        synth.mvn_draw(np.zeros((2, 4)), cov, 5, rng)


def test_person_draws_share_one_draw_per_person_and_cell():
    """The new-person rule of the mixed results and of the saved model: the draws of a
    plain loop, one per person (cell), shared by its rows; rows without the columns are
    people of their own; a missing person is an error, not a person."""
    import pandas as pd

    S1, S2 = np.array([[2.0, 0.3], [0.3, 1.0]]), np.array([[0.5, 0.0], [0.0, 0.2]])
    ex = pd.DataFrame({"s": ["p", "p", "q", "p"], "t": ["a", "b", "a", "a"]})
    u, v = synth.person_draws(ex, [(["s"], S1), (["s", "t"], S2)], 6, np.random.default_rng(9))
    rng = np.random.default_rng(9)
    want = []
    for S, unit, n_u in ((S1, [0, 0, 1, 0], 2), (S2, [0, 1, 2, 0], 3)):
        w, V = np.linalg.eigh(S)
        want.append((rng.standard_normal((6, n_u, 2)) @ (V * np.sqrt(w)).T)[:, unit])
    np.testing.assert_allclose(u, want[0], rtol=0, atol=1e-14)
    np.testing.assert_allclose(v, want[1], rtol=0, atol=1e-14)
    assert np.array_equal(v[:, 0], v[:, 3]) and not np.array_equal(v[:, 0], v[:, 1])
    (alone,) = synth.person_draws(ex[["t"]], [(["s"], S1)], 6, np.random.default_rng(9))
    assert len({tuple(alone[0, i]) for i in range(4)}) == 4
    with pytest.raises(ValueError, match=r"exog columns \['s', 't'\] \(a person level\) have missing "
                                         r"values in rows \[2\]"):
        synth.person_draws(ex.assign(t=["a", "b", None, "a"]), [(["s"], S1), (["s", "t"], S2)], 2, rng)


def test_person_draws_moments():
    """Closed form: Var = S1 + S2 within a cell, S1 across a person's cells, 0 across people."""
    import pandas as pd

    S1, S2 = np.array([[2.0, 0.3], [0.3, 1.0]]), np.array([[0.5, 0.1], [0.1, 0.2]])
    ex = pd.DataFrame({"s": ["p", "p", "q"], "t": ["a", "b", "a"]})
    n = 40000
    u, v = synth.person_draws(ex, [(["s"], S1), (["s", "t"], S2)], n, np.random.default_rng(1))
    d = u + v
    tot = S1 + S2
    bound = 5 * np.sqrt(np.outer(np.diag(tot), np.diag(tot)) + tot ** 2) / np.sqrt(n)
    cross = lambda a, b: d[:, a].T @ d[:, b] / n  # noqa: E731  (mean zero, known)
    assert np.all(np.abs(cross(0, 0) - tot) < bound)
    assert np.all(np.abs(cross(0, 1) - S1) < bound)
    assert np.all(np.abs(cross(0, 2)) < bound)


def test_interp_curves_against_np_interp():
    """The one grid interpolation (within components, within-curve deviations of the
    results and of the saved model) against numpy.interp, component by component."""
    from orientreg._ragged import interp_curves

    rng = np.random.default_rng(2)
    grid = np.sort(np.concatenate([[0.0, 1.0], rng.uniform(size=6)]))
    curves = rng.normal(size=(4, len(grid), 3))
    t = np.concatenate([[0.0, 1.0], grid[3:5], rng.uniform(size=9)])
    got = interp_curves(curves, grid, t)
    rows = rng.integers(4, size=len(t))
    one = interp_curves(curves, grid, t, rows=rows)
    for r in range(4):
        for c in range(3):
            want = np.interp(t, grid, curves[r, :, c])
            np.testing.assert_allclose(got[r, :, c], want, rtol=0, atol=1e-15)
            np.testing.assert_allclose(one[rows == r, c], want[rows == r], rtol=0, atol=1e-15)
