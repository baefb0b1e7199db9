"""The residual pipeline's block kernels: speed profiles, grids, tangent curves.

Private: :mod:`orientreg.residuals` (``residual_curves``),
:class:`orientreg.trajectory.TrajectorySet` and :mod:`orientreg.dask` run
these on validated ragged storage (concatenated frames ``q`` (n_frames, 4)
and ``offsets``), block by block of trials (:data:`BLOCK_FRAMES`).
"""

import numpy as np

from orientreg import _numba
from orientreg._ragged import blocks, grid_index, interp_ragged


#: Trials are processed in blocks of about this many frames: the same
#: vectorised code, with temporaries that stay in cache (a block's
#: component arrays are 128 kB) and memory that does not grow with the set.
BLOCK_FRAMES = 1 << 14

#: Blocks of :func:`tangent_curves` with ``engine="numba"``: the compiled loops
#: keep one trial's frames in cache whatever the block, so larger blocks only
#: save the per-block numpy calls (the curves do not depend on the blocks).
NUMBA_BLOCK_FRAMES = 1 << 17


#: A trial whose total rotation (radians) is at most this is treated as not
#: rotating: its speed profile is its relative time (the default of
#: :func:`orientreg.speed.speed_profile`).
MIN_ROTATION = 1e-12


def speed_profiles(q, off, chunk_size=None):
    """Empirical speed profiles of validated trials in any signs, block by block.

    :func:`profile_block` (:func:`orientreg.speed.speed_profile` without
    its checks: the set's arrays are checked once) aligns the signs of each
    pair of successive frames before measuring the step, which is what
    making the trajectory continuous first (step 2) does for that pair: no
    continuous copy of ``q`` is needed.
    """
    alpha = np.empty(q.shape[0])
    for k0, k1 in blocks(off, BLOCK_FRAMES, chunk_size):  # blocks of thousands of trials
        sl = slice(off[k0], off[k1])
        # any layout (a view of a frame's columns, from_frame(copy=False)):
        # the steps are elementwise sums by component, the same to the bit
        alpha[sl] = profile_block(q[sl], off[k0:k1 + 1] - off[k0], MIN_ROTATION)
    return alpha


def profile_block(q, off, min_rotation):
    """:func:`orientreg.speed.speed_profile` of checked quaternions ``q`` and offsets ``off``.

    Steps (:func:`step_angles`), their cumulative sums restarting at each
    trial (:func:`segment_cumsum`), divided by each trial's total; a trial
    whose total is at most ``min_rotation`` gets its relative time.
    """
    lengths = np.diff(off)
    local = segment_cumsum(step_angles(q, off), off)
    total = local[off[1:] - 1]
    still = total <= min_rotation
    if np.any(still):
        with np.errstate(invalid="ignore", divide="ignore"):
            alpha = local / np.repeat(np.where(still, 1.0, total), lengths)
        rel = (np.arange(off[-1]) - np.repeat(off[:-1], lengths)) / np.repeat(lengths - 1, lengths)
        alpha = np.where(np.repeat(still, lengths), rel, alpha)
    else:
        alpha = local / np.repeat(total, lengths)
    alpha[off[1:] - 1] = 1.0
    return alpha


def segment_cumsum(x, off):
    """Cumulative sum of ``x`` restarting at every trial, without cross-trial rounding.

    The running sum is reset at each trial start by subtracting the previous
    trial's total, so rounding error scales with the trial's own sum, not with
    the sum over all earlier trials.
    """
    starts = off[:-1]
    lengths = np.diff(off)
    totals = np.add.reduceat(x, starts) if x.size else np.zeros(0)
    y = x.copy()
    y[starts[1:]] -= totals[:-1]
    c = np.cumsum(y)
    return c - np.repeat(c[starts], lengths)


def step_angles(q, off):
    """Rotation angle between successive frames (0 at trial starts).

    :func:`orientreg.quaternion.angle`, ``4 atan2(|q_i - q_{i-1}|,
    |q_i + q_{i-1}|)`` after aligning signs: exact to rounding for small steps.
    Aligning the signs makes ``|q_i - q_{i-1}|`` the smaller of the two norms,
    so the step is computed from the smaller and the larger without forming
    an aligned copy (faster than :func:`~orientreg.quaternion.angle` on whole
    blocks; figures in ``docs/benchmarks.rst``).
    """
    # |c - p| and |c + p|: after aligning the sign of p with c (c . p >= 0),
    # the first is the smaller one, so no aligned copy is needed.  By
    # components (4, F): elementwise operations on contiguous rows, several
    # times faster than a reduction over rows of 4 (and the same numbers
    # whatever the layout of ``q``)
    Q = q.T if q.strides[0] == q.itemsize else np.ascontiguousarray(q.T)  # contiguous rows
    c, p = Q[:, 1:], Q[:, :-1]
    d = c - p
    np.square(d, out=d)
    dm = d[0] + d[1]
    dm += d[2]
    dm += d[3]
    np.add(c, p, out=d)
    np.square(d, out=d)
    dp = d[0] + d[1]
    dp += d[2]
    dp += d[3]
    steps = np.empty(q.shape[0])
    steps[0] = 0.0
    np.arctan2(np.sqrt(np.minimum(dm, dp)), np.sqrt(np.maximum(dm, dp)), out=steps[1:])
    steps *= 4.0
    steps[off[:-1]] = 0.0
    return steps




def grid_profiles(alpha, off, n_points, chunk_size=None):
    """Per-frame values (speed profiles) resampled onto the grid, block by block.

    :func:`orientreg._ragged.interp_ragged` on one block of trials at a time,
    into one ``(n_trials, n_points)`` result: the same numbers, with a
    block's temporaries instead of whole-set ones (which, at 100k trials,
    cost a first touch of fresh memory on every run).
    """
    out = np.empty((off.size - 1, n_points))
    for k0, k1 in blocks(off, BLOCK_FRAMES, chunk_size):
        sl = slice(off[k0], off[k1])
        out[k0:k1] = interp_ragged(alpha[sl], off[k0:k1 + 1] - off[k0], n_points)
    return out


def tangent_block(q, o, alphas, n_points, outs):
    """Steps 4-7 for one block of trials: ``q`` (F, 4) in any signs -> (B, n_points, 3).

    One pass over the block's frames, component by component, for every
    speed in ``alphas`` (per-frame speed profiles of the block) at once:
    what does not depend on the speed is computed once.  The slerp from
    ``q_0`` to the sign-aligned ``q_{N-1}`` (``phi`` the angle between them,
    half the rotation) is ``S = cos(alpha phi) q_0 + sin(alpha phi) u``, with
    ``u`` the unit quaternion orthogonal to ``q_0`` in their plane, so
    ``r = S^* q = cos(alpha phi) A + sin(alpha phi) M`` with ``A = q_0^* q``
    and ``M = u^* q`` made once for all speeds (equal endpoints: ``u = 0``,
    ``r = A``).  At each grid point the two neighbouring frames of ``r`` are
    sign-aligned (what making ``r`` continuous does for them), interpolated
    linearly and mapped by the log map, which needs no renormalisation (it
    does not see the norm) and no sign (it does not see that either).  The
    same values as :func:`slerp_at_speed`, :func:`slerp_residual`,
    :func:`resample` and :func:`tangent_map` in turn, to rounding.  Writes
    the curves of ``alphas[k]`` into ``outs[k]`` (B, n_points, 3).
    """
    Q = np.ascontiguousarray(q.T)  # (4, F): contiguous components
    q0, u, phi = endpoints(q, o)
    lengths = np.diff(o)
    tmp = np.empty(Q.shape[1])
    A = conj_mul([np.repeat(x, lengths) for x in q0], Q, tmp)
    M = conj_mul([np.repeat(x, lengths) for x in u], Q, tmp)
    half = np.repeat(0.5 * phi, lengths)
    lo, f = grid_index(o, n_points)
    grid = (lo, lo + 1, f, 1.0 - f)  # shared by the speeds
    sn = np.empty_like(half)
    cs = np.empty_like(half)
    for alpha, out in zip(alphas, outs):
        _cos_sin(alpha, half, cs, sn)
        r = [fma(cs, a, sn, m) for a, m in zip(A, M)]
        (log_on_grid if out.ndim == 3 else max_angle_on_grid)(r, grid, out)


def endpoints(q, o):
    """The slerp of every trial of a block: ``q_0``, ``u`` (4, B) and ``phi`` (B,).

    ``q_0`` each trial's first frame, ``u`` the unit quaternion orthogonal
    to ``q_0`` in the plane of the sign-aligned last frame (0 when the two
    are equal), ``phi`` the angle between them (half the rotation).
    """
    # (4, B) C arrays: the sums over the components below add them in order
    q0 = np.ascontiguousarray(q[o[:-1]].T)
    q1 = np.ascontiguousarray(q[o[1:] - 1].T)
    c = (q0 * q1).sum(axis=0)
    q1 = q1 * np.where(c < 0, -1.0, 1.0)
    phi = 2.0 * np.arctan2(np.sqrt(((q0 - q1) ** 2).sum(axis=0)),
                           np.sqrt(((q0 + q1) ** 2).sum(axis=0)))
    u = q1 - np.abs(c) * q0  # Gram-Schmidt: |u| = sin(phi) to rounding
    norm = np.sqrt((u * u).sum(axis=0))
    u /= np.where(norm > 0, norm, 1.0)
    return q0, u, phi


def _cos_sin(alpha, half, cs, sn):
    """``cos(alpha phi)`` into ``cs`` and ``sin(alpha phi)`` into ``sn``; ``half`` is ``phi / 2``.

    By the tangent half-angle formulas, with ``t = tan(alpha phi / 2)``:
    ``sin = 2 t / (1 + t^2)``, ``cos = (1 - t^2) / (1 + t^2)``.  numpy's
    float64 ``tan`` is vectorised and several times faster than its ``sin``
    and ``cos`` (which call libm element by element); here ``0 <= alpha phi
    / 2 <= pi / 4``, where the two are within a few ulps of ``sin`` and
    ``cos`` (two seen; tested at four).
    """
    t = np.multiply(alpha, half, out=sn)
    np.tan(t, out=t)
    t2 = np.multiply(t, t, out=cs)
    d = t2 + 1.0
    np.subtract(1.0, t2, out=cs)
    cs /= d
    t += t
    t /= d


def fma(a, b, c, d):
    """``a * b + c * d``."""
    out = a * b
    out += c * d
    return out


def chain(terms, tmp):
    """``t0 +- t1 +- ...`` for ``terms`` = [(sign, x, y), ...] of products ``x * y``."""
    (_, x, y), *rest = terms
    out = x * y
    for sign, x, y in rest:
        np.multiply(x, y, out=tmp)
        if sign > 0:
            out += tmp
        else:
            out -= tmp
    return out


def conj_mul(S, Q, tmp):
    """``conj(S) * q`` by components (lists or arrays of x, y, z, w); ``tmp`` is scratch."""
    sx, sy, sz, sw = S
    qx, qy, qz, qw = Q
    return (chain([(1, sz, qy), (-1, sy, qz), (1, sw, qx), (-1, qw, sx)], tmp),  # x
            chain([(1, sx, qz), (-1, sz, qx), (1, sw, qy), (-1, qw, sy)], tmp),  # y
            chain([(1, sy, qx), (-1, sx, qy), (1, sw, qz), (-1, qw, sz)], tmp),  # z
            chain([(1, sw, qw), (1, sx, qx), (1, sy, qy), (1, sz, qz)], tmp))  # w


def on_grid(r, grid):
    """Frames ``r`` (components) interpolated onto the grid: ``(x, y, z, w)`` and ``|(x, y, z)|``.

    ``grid`` is ``(lo, hi, f, 1 - f)``: the neighbouring frames of every
    grid point and the fraction of the way from ``lo`` to ``hi``.  The two
    frames are sign-aligned first (what making ``r`` continuous does for
    them); the result is not renormalised (the log map does not see the norm).
    """
    lo, hi, f, f0 = grid
    a = [c[lo] for c in r]
    b = [c[hi] for c in r]
    tmp = np.empty_like(f)
    dot = chain([(1, a[0], b[0]), (1, a[1], b[1]), (1, a[2], b[2]), (1, a[3], b[3])], tmp)
    fs = np.copysign(f, dot, out=dot)  # -f where the neighbours' signs differ
    for x, y in zip(a, b):  # in place: a and b are fresh gathers
        x *= f0
        y *= fs
        x += y
    gx, gy, gz, _ = a
    s = chain([(1, gx, gx), (1, gy, gy), (1, gz, gz)], tmp)
    return a, np.sqrt(s, out=s)


def log_on_grid(r, grid, out):
    """Frames ``r`` (components) interpolated onto the grid (:func:`on_grid`), log-mapped into ``out``.

    The log map is that of :func:`orientreg.quaternion.logmap` (``w >= 0``
    representative), and the first and last grid points are pinned to the
    origin.
    """
    (gx, gy, gz, gw), s = on_grid(r, grid)
    wa = np.abs(gw)
    # 2 atan2(s, |w|) / s, the log map's factor (w >= 0 representative); at
    # s = 0 (the pinned ends, trials that do not rotate) the vector part is
    # zero, so any finite factor gives the zero vector: dividing by
    # max(s, tiny) instead of s gives 0 there, without a branch or a warning
    factor = np.arctan2(s, wa, out=wa)
    np.maximum(s, 1e-300, out=s)
    factor /= s
    factor *= 2.0
    if not np.all(gw):  # w = 0 exactly (half turns): first non-zero of x, y, z positive
        first = np.where(gx != 0, gx, np.where(gy != 0, gy, gz))
        gw = np.where(gw == 0, np.where(first < 0, -1.0, 1.0), gw)
    np.copysign(factor, gw, out=factor)  # the sign that makes w >= 0
    np.multiply(gx, factor, out=out[..., 0])
    np.multiply(gy, factor, out=out[..., 1])
    np.multiply(gz, factor, out=out[..., 2])
    out[:, 0] = 0.0
    out[:, -1] = 0.0


def max_angle_on_grid(r, grid, out):
    """``max_k |log(r(u_k))|`` of every trial into ``out`` (B,): the distance of its curve to 0.

    The norm of :func:`log_on_grid`'s curve without the curve: the rotation
    angle ``2 atan2(|(x, y, z)|, |w|)`` at every interior grid point (the
    ends are pinned to the origin), largest per trial.
    """
    (_, _, _, gw), s = on_grid(r, grid)
    angle = np.arctan2(s, np.abs(gw), out=s).reshape(out.shape[0], -1)
    np.maximum.reduce(angle[:, 1:-1], axis=1, out=out)
    out *= 2.0


def tangent_curves(q, off, speeds, n_points, chunk_size=None, max_norm=(), engine="numpy"):
    """Steps 4-7 for validated trials in any signs, block by block, at several speeds.

    ``speeds`` is a list of ``(alpha, profile)`` pairs, one of each None:
    ``alpha`` (n_frames,) places the slerp frame by frame; ``profile``
    (n_points,) is a speed profile on the grid (the average profile),
    interpolated to each block's frames as the block is processed.  Every
    speed is done in the same pass over the frames.  Returns the list of
    curves (n_trials, n_points, 3), one per speed; for the speeds whose
    positions are in ``max_norm``, each curve's largest norm instead
    (n_trials,): its distance to the zero curve (the slerp's error), without
    the curves.  ``engine="numba"`` (checked by the caller): each block by
    :func:`orientreg._numba.tangent_block`, the same operations compiled
    (frame by frame, the average profile interpolated in the loop), the same
    curves to the bit.
    """
    n_trials = off.size - 1
    outs = [np.empty(n_trials) if k in max_norm else np.empty((n_trials, n_points, 3))
            for k in range(len(speeds))]
    grid = np.linspace(0.0, 1.0, n_points)
    size = NUMBA_BLOCK_FRAMES if engine == "numba" else BLOCK_FRAMES
    for k0, k1 in blocks(off, size, chunk_size):  # blocks of thousands of trials
        sl = slice(off[k0], off[k1])
        o = off[k0:k1 + 1] - off[k0]
        if engine == "numba":
            _numba.tangent_block(q[sl], *endpoints(q[sl], o), o,
                                 [(a if a is None else a[sl], p) for a, p in speeds],
                                 grid, n_points, [out[k0:k1] for out in outs])
            continue
        t = None
        alphas = []
        for alpha, profile in speeds:
            if alpha is None:
                if t is None:  # relative time of every frame (o is checked)
                    lengths = np.diff(o)
                    t = np.arange(o[-1], dtype=float) - np.repeat(o[:-1], lengths)
                    t /= np.repeat(lengths - 1.0, lengths)
                alphas.append(np.interp(t, grid, profile))
            else:
                alphas.append(alpha[sl])
        tangent_block(q[sl], o, alphas, n_points, [out[k0:k1] for out in outs])
    return outs
