"""Tests for orientreg.residuals: slerp at a speed, residuals, resampling, tangent map."""

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation, Slerp

from orientreg import quaternion as oq
from orientreg import _pipeline
from orientreg import residuals as res
from orientreg import speed


def test_slerp_at_speed_matches_scipy():
    rng = np.random.default_rng(0)
    lengths = [4, 9, 3]
    off = np.concatenate([[0], np.cumsum(lengths)])
    q = Rotation.random(off[-1], random_state=1).as_quat()
    alpha = rng.uniform(size=off[-1])
    S = res.slerp_at_speed(q, off, alpha)
    for k in range(3):
        sl = Slerp([0, 1], Rotation.from_quat(q[[off[k], off[k + 1] - 1]]))
        expected = sl(alpha[off[k]:off[k + 1]])
        got = Rotation.from_quat(S[off[k]:off[k + 1]])
        np.testing.assert_allclose((expected.inv() * got).magnitude(), 0.0, atol=1e-12)
    np.testing.assert_allclose(S, oq.slerp(np.repeat(q[off[:-1]], lengths, 0),
                                           np.repeat(q[off[1:] - 1], lengths, 0), alpha),
                               atol=1e-15)


def test_slerp_residual_is_rotation_from_slerp_to_data():
    R = Rotation.random(5, random_state=2)
    S = Rotation.random(5, random_state=3)
    r = res.slerp_residual(R.as_quat(), S.as_quat())
    np.testing.assert_allclose(np.abs(np.sum(r * (S.inv() * R).as_quat(), axis=1)), 1.0,
                               atol=1e-14)


def test_resample_linear_then_renormalise():
    rng = np.random.default_rng(4)
    lengths = [7, 12]
    off = np.concatenate([[0], np.cumsum(lengths)])
    r = oq.expmap(rng.normal(size=(off[-1], 3)) * 0.2)
    g = res.resample(r, off, 9)
    u = np.linspace(0, 1, 9)
    for k in range(2):
        seg = r[off[k]:off[k + 1]]
        t = np.linspace(0, 1, lengths[k])
        lin = np.column_stack([np.interp(u, t, seg[:, j]) for j in range(4)])
        np.testing.assert_allclose(g[k], lin / np.linalg.norm(lin, axis=1, keepdims=True),
                                   atol=1e-15)


def test_tangent_map_pins_ends():
    r = oq.expmap([[1e-17, 0, 0], [0.2, 0.1, 0], [0, 0, -1e-17]])
    Z = res.tangent_map(r)
    np.testing.assert_array_equal(Z[[0, -1]], 0.0)
    np.testing.assert_allclose(Z[1], [0.2, 0.1, 0.0], atol=1e-15)


def test_residual_curves_uniform_turn_is_zero():
    q = oq.expmap(np.outer(np.linspace(0, 1.2, 30), [0.3, -0.2, 0.9]))
    np.testing.assert_allclose(res.residual_curves(q, [0, 30]), 0.0, atol=1e-14)


def test_slerp_residuals_select():
    sr = res.SlerpResiduals(np.arange(4 * 3 * 3, dtype=float).reshape(4, 3, 3),
                            alpha=np.tile([0, 0.5, 1.0], (4, 1)))
    sub = sr.select([False, True, True, False])
    np.testing.assert_array_equal(sub.tangent, sr.tangent[1:3])
    assert sub.trials.index.tolist() == [1, 2]
    assert sub.alpha.shape == (2, 3)
    assert sr[[3, 0]].trials.index.tolist() == [3, 0]
    with pytest.raises(ValueError, match="one entry per trial"):
        sr.select([True, False])
    with pytest.raises(ValueError, match=r"trial ids repeated in the selection: \[2\]"):
        sr[[2, 0, 2]]
    with pytest.raises(ValueError, match=r"must be unique; repeated: \['a'\]"):
        res.SlerpResiduals(np.zeros((2, 3, 3)), trials=pd.DataFrame(index=["a", "a"]))


# ------------------------------------------------------------ geometry (hypothesis)
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


def _trials(seed, lengths):
    rng = np.random.default_rng(seed)
    parts = []
    for n in lengths:
        t = np.linspace(0, 1, n)
        v = np.outer(t, rng.normal(size=3)) + np.sin(np.pi * t)[:, None] * rng.normal(size=3) * 0.3
        parts.append(oq.qmul(oq.normalize(rng.normal(size=4)), oq.expmap(v)))
    return np.concatenate(parts), np.concatenate([[0], np.cumsum(lengths)])


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**30), st.lists(st.integers(3, 40), min_size=1, max_size=4),
       st.integers(3, 60))
def test_residual_left_invariant_right_equivariant(seed, lengths, n_points):
    q, off = _trials(seed, lengths)
    G = Rotation.random(random_state=seed % 1000)
    Z = res.residual_curves(q, off, n_points=n_points)
    # the same motion seen in a rotated global frame: r unchanged
    ZL = res.residual_curves(oq.qmul(G.as_quat(), q), off, n_points=n_points)
    np.testing.assert_allclose(ZL, Z, atol=1e-9)
    # a rotated body frame: r conjugated, tangent vectors rotated by G^-1
    ZR = res.residual_curves(oq.qmul(q, G.as_quat()), off, n_points=n_points)
    np.testing.assert_allclose(ZR, G.inv().apply(Z.reshape(-1, 3)).reshape(Z.shape), atol=1e-9)
    np.testing.assert_array_equal(Z[:, [0, -1]], 0.0)


def _chained(q, off, alpha, n_points):
    """Steps 4-7 by the public step functions, whole set at once."""
    qc = oq.make_continuous(q, offsets=off)
    r = res.slerp_residual(qc, res.slerp_at_speed(qc, off, alpha))
    r = oq.make_continuous(r, offsets=off)
    return res.tangent_map(res.resample(r, off, n_points))


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**30), st.lists(st.integers(3, 40), min_size=1, max_size=6),
       st.integers(3, 60), st.sampled_from([None, 1, 2, 5]))
def test_blocked_kernel_equals_step_functions(seed, lengths, n_points, chunk_size):
    q, off = _trials(seed, lengths)
    rng = np.random.default_rng(seed)
    q = q * rng.choice([-1.0, 1.0], size=(len(q), 1))  # arbitrary signs
    q[off[0]:off[1]] = q[off[0]]  # a trial that does not rotate
    alpha = _pipeline.speed_profiles(q, off, chunk_size)
    np.testing.assert_allclose(alpha, speed.speed_profile(oq.make_continuous(q, offsets=off), off),
                               atol=1e-14)
    # a speed profile given on the grid, interpolated block by block
    prof = np.linspace(0.0, 1.0, n_points) ** 2
    frames = np.interp(speed.relative_time(off), np.linspace(0.0, 1.0, n_points), prof)
    Z, Zp = _pipeline.tangent_curves(q, off, [(alpha, None), (None, prof)], n_points,
                                chunk_size=chunk_size)
    np.testing.assert_allclose(Z, _chained(q, off, alpha, n_points), atol=1e-13)
    np.testing.assert_array_equal(Z[0], 0.0)
    np.testing.assert_allclose(Zp, _chained(q, off, frames, n_points), atol=1e-13)
    # both speeds in one pass: the same numbers as one pass each
    (Z1,) = _pipeline.tangent_curves(q, off, [(alpha, None)], n_points, chunk_size=chunk_size)
    (Zp1,) = _pipeline.tangent_curves(q, off, [(None, prof)], n_points, chunk_size=chunk_size)
    np.testing.assert_array_equal(Z, Z1)
    np.testing.assert_array_equal(Zp, Zp1)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**30), st.lists(st.integers(3, 40), min_size=1, max_size=6),
       st.integers(3, 60), st.sampled_from([None, 1, 3]))
def test_kernel_max_norm_equals_norm_of_curves(seed, lengths, n_points, chunk_size):
    q, off = _trials(seed, lengths)
    q = q * np.random.default_rng(seed).choice([-1.0, 1.0], size=(len(q), 1))
    q[off[0]:off[1]] = q[off[0]]  # a trial that does not rotate
    alpha = _pipeline.speed_profiles(q, off)
    prof = np.linspace(0.0, 1.0, n_points) ** 2
    frames = np.interp(speed.relative_time(off), np.linspace(0.0, 1.0, n_points), prof)
    Z, dp = _pipeline.tangent_curves(q, off, [(alpha, None), (None, prof)], n_points,
                                     chunk_size=chunk_size, max_norm=(1,))
    assert dp.shape == (len(lengths),) and dp[0] == 0.0
    # the distance of the curve at the given speed to 0, from the step functions
    want = np.linalg.norm(_chained(q, off, frames, n_points), axis=2).max(axis=1)
    np.testing.assert_allclose(dp, want, atol=1e-13, rtol=0)
    # the curves at the other speed are those of a pass without it
    (Z1,) = _pipeline.tangent_curves(q, off, [(alpha, None)], n_points, chunk_size=chunk_size)
    np.testing.assert_array_equal(Z, Z1)


def test_kernel_cos_sin_by_half_angle_tangent_match_numpy():
    # the kernel's slerp weights come from tan(alpha phi / 2); phi <= pi / 2
    rng = np.random.default_rng(0)
    phi = np.r_[rng.uniform(0, np.pi / 2, 20000), 0.0, 1e-300, 1e-8, np.pi / 2, np.pi / 2]
    alpha = np.r_[rng.uniform(0, 1, 20000), 0.5, 1.0, 1.0, 1.0, 0.5]
    cs, sn = np.empty_like(phi), np.empty_like(phi)
    _pipeline._cos_sin(alpha, 0.5 * phi, cs, sn)
    x = alpha * phi
    # numpy's vectorised tan is within a few ulps (2 seen here): four ulps at most
    np.testing.assert_allclose(sn, np.sin(x), rtol=8.9e-16, atol=0)
    np.testing.assert_allclose(cs, np.cos(x), rtol=0, atol=4.5e-16)  # a weight of unit norm
    assert sn[-5] == 0.0 and cs[-5] == 1.0  # equal endpoints: r = q_0^* q exactly


def test_blocked_kernel_half_turn_takes_canonical_sign():
    # the residual at the middle frame is a half turn, w = 0 exactly
    q = np.array([[0, 0, 0, 1.0], [0, -1.0, 0, 0], [0, 0, 0, 1.0]])
    (Z,) = _pipeline.tangent_curves(q, np.array([0, 3]), [(np.array([0.0, 0.5, 1.0]), None)], 3)
    np.testing.assert_array_equal(Z[0], oq.logmap(q))
    np.testing.assert_allclose(Z[0, 1], [0, np.pi, 0], atol=0)
    (d,) = _pipeline.tangent_curves(q, np.array([0, 3]), [(np.array([0.0, 0.5, 1.0]), None)], 3,
                                    max_norm=(0,))
    np.testing.assert_allclose(d, [np.pi], rtol=1e-15)


def test_slerp_residuals_copy_flag():
    Z = np.zeros((2, 5, 3))
    a = np.zeros((2, 5))
    kept = res.SlerpResiduals(Z, alpha=a, copy=False)
    assert kept.tangent is Z and kept.alpha is a
    copied = res.SlerpResiduals(Z, alpha=a)
    assert not np.shares_memory(copied.tangent, Z) and not np.shares_memory(copied.alpha, a)


def test_to_spm1d_groups_and_copies():
    rng = np.random.default_rng(0)
    Z = rng.normal(size=(6, 7, 3))
    Z[:, 0] = Z[:, -1] = 0.0
    sr = res.SlerpResiduals(Z, trials=pd.DataFrame({"g": ["b", "a", "b", "a", "a", "b"]}))
    out = sr.to_spm1d(by="g")
    assert list(out) == ["a", "b"]
    np.testing.assert_array_equal(out["a"], Z[[1, 3, 4]])
    np.testing.assert_array_equal(sr.to_spm1d(by="g", drop_ends=True)["b"], Z[[0, 2, 5], 1:-1])
    out["a"][:] = 9.0
    assert not (sr.tangent == 9.0).any()
    with pytest.raises(ValueError, match="by='h' is not a column"):
        sr.to_spm1d(by="h")
