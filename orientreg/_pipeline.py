"""The residual pipeline's block kernels: speed profiles, grids, tangent curves.

Private: :mod:`orientreg.residuals` (``residual_curves``),
:class:`orientreg.trajectory.TrajectorySet` and :mod:`orientreg.dask` run
these on validated ragged storage (concatenated frames ``q`` (n_frames, 4)
and ``offsets``), block by block of trials (:data:`BLOCK_FRAMES`).
"""

import numpy as np

from orientreg._ragged import blocks, grid_index, interp_ragged
from orientreg.speed import relative_time, speed_profile


#: Trials are processed in blocks of about this many frames: the same
#: vectorised code, with temporaries that stay in cache (a block's
#: component arrays are 128 kB) and memory that does not grow with the set.
BLOCK_FRAMES = 1 << 14


def speed_profiles(q, off, chunk_size=None):
    """Empirical speed profiles of validated trials in any signs, block by block.

    :func:`orientreg.speed.speed_profile` aligns the signs of each pair of
    successive frames before measuring the step, which is what making the
    trajectory continuous first (step 2) does for that pair: no continuous
    copy of ``q`` is needed.
    """
    alpha = np.empty(q.shape[0])
    for k0, k1 in blocks(off, BLOCK_FRAMES, chunk_size):  # blocks of thousands of trials
        sl = slice(off[k0], off[k1])
        # C order whatever the set's layout (a view of a frame's columns,
        # from_frame(copy=False)): the same sums in the same order, to the bit
        alpha[sl] = speed_profile(np.ascontiguousarray(q[sl]), off[k0:k1 + 1] - off[k0])
    return alpha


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
    what does not depend on the speed (the components, the endpoints, the
    grid positions) is computed once.  For each speed: slerp weights
    ``sin((1 - alpha) phi) / sin(phi)`` and ``sin(alpha phi) / sin(phi)``
    (``phi`` half the angle between the sign-aligned endpoints; equal
    endpoints give ``S = q_0``), ``S = w1 q_0 + w2 q_{N-1}``, ``r = S^* q``;
    at each grid point the two neighbouring frames of ``r`` are sign-aligned
    (what making ``r`` continuous does for them), interpolated linearly and
    mapped by the log map, which needs no renormalisation (it does not see
    the norm) and no sign (it does not see that either).  The same values as
    :func:`slerp_at_speed`, :func:`slerp_residual`, :func:`resample` and
    :func:`tangent_map` in turn, to rounding.  Writes the curves of
    ``alphas[k]`` into ``outs[k]`` (B, n_points, 3).
    """
    Q = np.ascontiguousarray(q.T)  # (4, F): contiguous components
    lengths = np.diff(o)
    q0 = Q[:, o[:-1]]
    q1 = Q[:, o[1:] - 1]
    q1 = q1 * np.where((q0 * q1).sum(axis=0) < 0, -1.0, 1.0)
    phi = 2.0 * np.arctan2(np.sqrt(((q0 - q1) ** 2).sum(axis=0)),
                           np.sqrt(((q0 + q1) ** 2).sum(axis=0)))
    # sin(x phi) / sin(phi) keeps full precision down to tiny phi (below the
    # floor it is the linear weight x); equal endpoints give the constant path
    still = phi == 0
    phi = np.maximum(phi, 1e-150)
    inv = np.repeat(1.0 / np.sin(phi), lengths)
    phi = np.repeat(phi, lengths)
    still = np.repeat(still, lengths) if still.any() else None
    q0 = [np.repeat(c, lengths) for c in q0]
    q1 = [np.repeat(c, lengths) for c in q1]
    lo, f = grid_index(o, n_points)
    grid = (lo, lo + 1, f, 1.0 - f, -f)  # shared by the speeds
    for alpha, out in zip(alphas, outs):
        w2 = alpha * phi
        w1 = phi - w2
        np.sin(w1, out=w1)
        np.sin(w2, out=w2)
        w1 *= inv
        w2 *= inv
        if still is not None:
            w1[still] = 1.0
            w2[still] = 0.0
        S = [fma(w1, a, w2, b) for a, b in zip(q0, q1)]
        log_on_grid(conj_mul(S, Q, tmp=w1), grid, out)  # w1 is free: scratch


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


def log_on_grid(r, grid, out):
    """Frames ``r`` (components) interpolated onto the grid and log-mapped into ``out``.

    ``grid`` is ``(lo, hi, f, 1 - f, -f)``: the neighbouring frames of every
    grid point and the fraction of the way from ``lo`` to ``hi``.

    The two frames are sign-aligned first; the log map is that of
    :func:`orientreg.quaternion.logmap` (``w >= 0`` representative), and the
    first and last grid points are pinned to the origin.
    """
    lo, hi, f, f0, nf = grid
    a = [c[lo] for c in r]
    b = [c[hi] for c in r]
    tmp = np.empty_like(f)
    dot = chain([(1, a[0], b[0]), (1, a[1], b[1]), (1, a[2], b[2]), (1, a[3], b[3])], tmp)
    fs = np.where(dot < 0, nf, f)
    gx, gy, gz, gw = (fma(f0, x, fs, y) for x, y in zip(a, b))
    s = chain([(1, gx, gx), (1, gy, gy), (1, gz, gz)], tmp)
    np.sqrt(s, out=s)
    sg = np.where(gw < 0, -1.0, 1.0)
    wa = gw * sg
    with np.errstate(divide="ignore", invalid="ignore"):
        factor = np.arctan2(s, wa)
        factor /= s
        factor *= 2.0
    small = np.flatnonzero(s < 1e-6 * wa)  # near the identity (the pinned ends at least)
    if small.size:
        ws = wa.ravel()[small]
        x2 = (s.ravel()[small] / ws) ** 2
        factor.ravel()[small] = 2.0 / ws * (1.0 - x2 / 3.0)
    factor *= sg
    if not np.all(gw):  # w = 0 exactly (half turns): first non-zero of x, y, z positive
        first = np.where(gx != 0, gx, np.where(gy != 0, gy, gz))
        factor = np.where((gw == 0) & (first < 0), -factor, factor)
    np.multiply(gx, factor, out=out[..., 0])
    np.multiply(gy, factor, out=out[..., 1])
    np.multiply(gz, factor, out=out[..., 2])
    out[:, 0] = 0.0
    out[:, -1] = 0.0


def tangent_curves(q, off, speeds, n_points, chunk_size=None):
    """Steps 4-7 for validated trials in any signs, block by block, at several speeds.

    ``speeds`` is a list of ``(alpha, profile)`` pairs, one of each None:
    ``alpha`` (n_frames,) places the slerp frame by frame; ``profile``
    (n_points,) is a speed profile on the grid (the average profile),
    interpolated to each block's frames as the block is processed.  Every
    speed is done in the same pass over the frames.  Returns the list of
    curves (n_trials, n_points, 3), one per speed.
    """
    n_trials = off.size - 1
    outs = [np.empty((n_trials, n_points, 3)) for _ in speeds]
    grid = np.linspace(0.0, 1.0, n_points)
    for k0, k1 in blocks(off, BLOCK_FRAMES, chunk_size):  # blocks of thousands of trials
        sl = slice(off[k0], off[k1])
        o = off[k0:k1 + 1] - off[k0]
        t = None
        alphas = []
        for alpha, profile in speeds:
            if alpha is None:
                t = relative_time(o) if t is None else t
                alphas.append(np.interp(t, grid, profile))
            else:
                alphas.append(alpha[sl])
        tangent_block(q[sl], o, alphas, n_points, [out[k0:k1] for out in outs])
    return outs
