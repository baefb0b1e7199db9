"""The optional compiled engine (``orientreg._numba``, ``engine="numba"``).

The oracle is the numpy engine (itself tested against the per-trial loop,
scipy and plain loops elsewhere) and, for the distances, a plain loop: the
residual curves must be the numpy engine's to the bit (the same operations
in the same order), the distances to rounding.  The engine's own errors are
tested without numba; everything else skips when numba is not installed.
"""

import sys

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings, strategies as st
from scipy.spatial.transform import Rotation

import orientreg as orr
from orientreg import _errors, _numba, _pipeline
from orientreg.bezier import bernstein
from orientreg.trajectory import TrajectorySet


def test_unknown_engine_is_refused():
    ts = TrajectorySet(np.tile([0.0, 0, 0, 1], (3, 1)), [0.0, 1, 2], [0, 3])
    with pytest.raises(ValueError, match="engine must be 'numpy' or 'numba'; got 'cython'"):
        ts.slerp_residuals(engine="cython")
    with pytest.raises(ValueError, match="engine must be"):
        orr.error_table(ts.slerp_residuals(), engine=None)


def test_missing_numba_names_the_install_command(monkeypatch):
    monkeypatch.setitem(sys.modules, "numba", None)  # import numba raises ImportError
    _numba._kernels.cache_clear()
    try:
        with pytest.raises(ImportError, match=r'pip install "orientreg\[numba\]"'):
            _numba.check_engine("numba")
        assert _numba.check_engine("numpy") == "numpy"  # the default needs nothing
    finally:
        _numba._kernels.cache_clear()


def _rotvecs(rng, n, scale):
    axis = rng.normal(size=(n, 3))
    return axis / np.linalg.norm(axis, axis=1, keepdims=True) * scale * rng.uniform(0, 1, (n, 1))


def _ragged_set(seed, lengths, scale, n_points_check=None):
    """Trials of the given lengths: smooth rotations of size ``scale`` plus noise, random signs."""
    rng = np.random.default_rng(seed)
    q = []
    for k in lengths:
        path = np.outer(np.linspace(0, 1, k), _rotvecs(rng, 1, scale)[0])
        q.append(Rotation.from_rotvec(path + _rotvecs(rng, k, 0.1 * scale)).as_quat())
    q = np.concatenate(q) * rng.choice([-1.0, 1.0], (sum(lengths), 1))
    off = np.r_[0, np.cumsum(lengths)]
    return TrajectorySet(q, np.concatenate([np.arange(k) * 0.01 for k in lengths]), off)


def _special_set():
    """Half turns (w = 0 on grid points, both signs of the first non-zero), a trial that
    does not rotate, a trial whose ends are half a turn apart, near-identity steps."""
    half_x, half_my = [1.0, 0, 0, 0], [0, -1.0, 0, 0]
    ident = [0, 0, 0, 1.0]
    trials = [[ident, half_x, ident], [ident, half_my, ident], [ident] * 4,
              Rotation.from_rotvec(np.outer(np.linspace(0, np.pi, 7), [0, 0, 1.0])).as_quat(),
              Rotation.from_rotvec(np.outer(np.linspace(0, 1e-9, 5), [1.0, 2, 0])).as_quat(),
              Rotation.from_rotvec(np.outer([0, 1e-12, 3e-12, 1e-12, 0], [0, 1.0, 0])).as_quat()]
    q = np.concatenate([np.asarray(t, dtype=float) for t in trials])
    lengths = [len(t) for t in trials]
    return TrajectorySet(q, np.concatenate([np.arange(k) * 0.1 for k in lengths]),
                         np.r_[0, np.cumsum(lengths)])


def _both_engines(ts, n_points, speeds=("empirical", "average")):
    pytest.importorskip("numba")
    a = ts._residual_sets(speeds, n_points, beta=False, max_norm=(1,))
    b = ts._residual_sets(speeds, n_points, beta=False, max_norm=(1,), engine="numba")
    return a, b


@pytest.mark.parametrize("n_points", [3, 5, 50])
def test_kernel_half_turns_and_near_identity_to_the_bit(n_points):
    ts = _special_set()
    (emp, d_avg), (emp_nb, d_avg_nb) = _both_engines(ts, n_points)
    assert np.array_equal(emp.tangent, emp_nb.tangent)
    assert np.array_equal(d_avg, d_avg_nb)
    if n_points == 5:  # the half turns sit on grid point 2: |log| = pi, x or y positive
        np.testing.assert_allclose(emp_nb.tangent[0, 2], [np.pi, 0, 0], atol=1e-15)
        np.testing.assert_allclose(emp_nb.tangent[1, 2], [0, np.pi, 0], atol=1e-15)
    assert not np.any(emp_nb.tangent[2])  # no rotation: a zero residual


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1),
       lengths=st.lists(st.integers(3, 40), min_size=1, max_size=12),
       scale=st.sampled_from([1e-8, 0.3, 2.0, 3.1]),
       n_points=st.sampled_from([3, 7, 50]))
def test_kernel_equals_numpy_engine(seed, lengths, scale, n_points):
    # ragged sets of different lengths, any signs, rotations from near-identity to
    # nearly half a turn: the residual curves at the empirical speed and the
    # slerp's error at the average speed are the numpy engine's to the bit
    ts = _ragged_set(seed, lengths, scale)
    (emp, d_avg), (emp_nb, d_avg_nb) = _both_engines(ts, n_points)
    assert np.array_equal(emp.tangent, emp_nb.tangent)
    assert np.array_equal(d_avg, d_avg_nb)


def test_slerp_residuals_and_blocks(monkeypatch):
    # the public entry point, at every speed, over several blocks of frames
    pytest.importorskip("numba")
    monkeypatch.setattr(_pipeline, "BLOCK_FRAMES", 64)
    ts = _ragged_set(3, [5, 30, 12, 3, 40, 17, 8], 1.0)
    for speed in ("empirical", "average", "beta"):
        a = ts.slerp_residuals(n_points=20, speed=speed, beta=False)
        b = ts.slerp_residuals(n_points=20, speed=speed, beta=False, engine="numba")
        assert np.array_equal(a.tangent, b.tangent)


@pytest.mark.parametrize("start", [0, 37])
def test_distances_equal_plain_loop(start):
    # every kind of prediction the table measures, against a plain loop and
    # the numpy engine
    pytest.importorskip("numba")
    rng = np.random.default_rng(start)
    n, m, G = 300, 11, 7
    t = np.linspace(0.0, 1.0, m)
    Z = rng.normal(size=(n, m, 3))
    idx = rng.integers(0, G, start + n)
    one = np.zeros(start + n, np.intp)
    preds = [_errors.Prediction(rng.normal(size=(start + n, 2, 3))),
             _errors.Prediction(rng.normal(size=(G, 3, 3)), idx),
             _errors.Prediction(rng.normal(size=(1, 1, 3)), one),
             _errors.Prediction(rng.normal(size=(1, 3, 3)), one),
             _errors.Prediction(rng.normal(size=(G, m, 3)), idx, curves=True),
             _errors.Prediction(rng.normal(size=(1, m, 3)), one, curves=True),
             _errors.origin(np.empty((start + n, m, 3)))]
    got = _errors.distances(Z, t, preds, start, engine="numba")
    ref = _errors.distances(Z, t, preds, start)
    for p, d, r in zip(preds, got, ref):
        np.testing.assert_allclose(d, r, rtol=1e-14, atol=0)
        for i in range(n):
            v = p.values[i + start if p.index is None else p.index[i + start]]
            curve = v if p.curves else bernstein(t, len(v) + 1)[:, 1:-1] @ v
            want = np.linalg.norm(Z[i] - curve, axis=1).max()
            assert abs(d[i] - want) <= 1e-14 * want


def _scattered_set(n, n_subjects, seed):
    rng = np.random.default_rng(seed)
    ts = _ragged_set(seed, rng.integers(8, 15, n).tolist(), 1.0)
    trials = pd.DataFrame({"subject": np.repeat(np.arange(1, n_subjects + 1), n // n_subjects),
                           "task": rng.permutation(np.repeat(np.arange(n // 2), 2)) % 5})
    return TrajectorySet(ts.quat, ts.time, ts.offsets, trials=trials)


@pytest.mark.parametrize("cv", [None, "subject"])
def test_table1_with_both_engines(cv, monkeypatch):
    # the whole Table 1 (both speeds, every row, the per-trial distances): the
    # numpy engine's to rounding; by chunks on two threads (chunks start inside
    # the residual pass's blocks), the compiled engine's whole-set table to the bit
    pytest.importorskip("numba")
    monkeypatch.setattr(_pipeline, "BLOCK_FRAMES", 64)
    monkeypatch.setattr(_errors, "CHUNK", 4)
    ref = orr.error_table(_scattered_set(48, 4, seed=2), cv=cv)
    tab = orr.error_table(_scattered_set(48, 4, seed=2), cv=cv, engine="numba")
    frames = ["frame", "distances"] + (["cv_distances"] if cv is not None else [])
    for name in frames:
        pd.testing.assert_frame_equal(getattr(tab, name), getattr(ref, name), check_exact=False,
                                      rtol=0, atol=1e-14)
    assert tab.notes == ref.notes
    for chunk, n_jobs in ((20, 2), (7, 1)):
        streamed = orr.error_table(_scattered_set(48, 4, seed=2), cv=cv, engine="numba",
                                   chunk_size=chunk, n_jobs=n_jobs)
        for name in frames:
            pd.testing.assert_frame_equal(getattr(streamed, name), getattr(tab, name),
                                          check_exact=True)
