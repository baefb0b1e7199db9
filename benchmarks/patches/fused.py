"""Draft of fused, blocked kernels for pipeline steps 2-7 (to move into residuals.py).

Component-major arithmetic: a block of trials is copied once to a (4, F)
array, every step then works on contiguous one-dimensional component arrays
that stay in cache (no ``np.cross``, no ``(..., 4)`` strided slices, no
per-step fresh whole-set arrays).
"""

import numpy as np

# frames per block: (4, F) doubles of 32k frames are 1 MB
BLOCK_FRAMES = 1 << 15


def blocks(off, max_frames=BLOCK_FRAMES):
    """Consecutive trial ranges ``(k0, k1)`` of at most ``max_frames`` frames (>= 1 trial)."""
    n_trials = off.size - 1
    cuts = np.searchsorted(off, np.arange(max_frames, off[-1], max_frames), side="right") - 1
    edges = np.unique(np.concatenate([[0], cuts, [n_trials]]))
    return list(zip(edges[:-1].tolist(), edges[1:].tolist()))


def speed_block(q, o, min_rotation=1e-12):
    """Step 3 for one block of trials (any quaternion signs): speed profile alpha (F,).

    Each step is ``atan2(|q_i - s q_{i-1}|, |q_i + s q_{i-1}|)`` with ``s`` the
    sign of ``q_i . q_{i-1}``: the step of the sign-continuous sequence (step 2),
    without forming it, since ``|c + p| >= |c - p|`` exactly when ``c . p >= 0``.
    """
    starts = o[:-1]
    lengths = np.diff(o)
    c, p = q[1:], q[:-1]
    dm = c - p
    dp = c + p
    dm = np.einsum("ij,ij->i", dm, dm)
    dp = np.einsum("ij,ij->i", dp, dp)
    steps = np.empty(q.shape[0])
    steps[0] = 0.0
    np.arctan2(np.sqrt(np.minimum(dm, dp)), np.sqrt(np.maximum(dm, dp)), out=steps[1:])
    steps[starts] = 0.0
    # segmented cumsum, reset by the previous trial's total (rounding stays per trial)
    totals = np.add.reduceat(steps, starts)
    steps[starts[1:]] -= totals[:-1]
    cs = np.cumsum(steps)
    alpha = cs - np.repeat(cs[starts], lengths)
    total = alpha[o[1:] - 1]
    still = 4.0 * total <= min_rotation
    alpha /= np.repeat(np.where(still, 1.0, total), lengths)
    if still.any():
        alpha = np.where(np.repeat(still, lengths), relative_time(o), alpha)
    alpha[o[1:] - 1] = 1.0
    return alpha


def relative_time(o):
    lengths = np.diff(o)
    i = np.arange(o[-1]) - np.repeat(o[:-1], lengths)
    return i / np.repeat(lengths - 1.0, lengths)


def grid_index(o, n_points):
    """Lower frame (global in the block) and fraction of every grid point, (B, m)."""
    lengths = np.diff(o)
    k = np.arange(n_points)
    num = k[None, :] * (lengths[:, None] - 1)
    j = np.minimum(num // (n_points - 1), lengths[:, None] - 2)
    f = (num - j * (n_points - 1)) / (n_points - 1)
    return o[:-1, None] + j, f


def tangent_block(q, o, alpha, n_points, lo=None, f=None):
    """Steps 4-7 for one block of trials, q (F, 4) in any signs: curves (B, m, 3).

    Sign-continuity (step 2) is implicit: the residual of ``-q_i`` is ``-r_i``,
    the two frames interpolated at each grid point are sign-aligned first
    (which is what making ``r`` continuous does for them), and the log map
    does not see the sign.
    """
    Q = np.ascontiguousarray(q.T)
    starts, ends = o[:-1], o[1:] - 1
    lengths = np.diff(o)
    q0 = Q[:, starts]
    q1 = Q[:, ends]
    dot = (q0 * q1).sum(axis=0)
    q1 = q1 * np.where(dot < 0, -1.0, 1.0)
    phi = 2.0 * np.arctan2(np.sqrt(((q0 - q1) ** 2).sum(0)), np.sqrt(((q0 + q1) ** 2).sum(0)))
    # sin(x phi) / sin(phi) is exact down to tiny phi; phi = 0 becomes linear weights
    phi = np.maximum(phi, 1e-150)
    inv = np.repeat(1.0 / np.sin(phi), lengths)
    phf = np.repeat(phi, lengths)
    w2 = alpha * phf
    w1 = phf - w2
    np.sin(w1, out=w1)
    np.sin(w2, out=w2)
    w1 *= inv
    w2 *= inv
    # S = w1 q0 + w2 q1 (unit to rounding), r = conj(S) * q
    sx, sy, sz, sw = (w1 * np.repeat(q0[c], lengths) + w2 * np.repeat(q1[c], lengths)
                      for c in range(4))
    qx, qy, qz, qw = Q
    rx = sz * qy - sy * qz + sw * qx - qw * sx
    ry = sx * qz - sz * qx + sw * qy - qw * sy
    rz = sy * qx - sx * qy + sw * qz - qw * sz
    rw = sw * qw + sx * qx + sy * qy + sz * qz
    # step 6: linear interpolation between the neighbouring frames of each grid
    # point; the pair is sign-aligned (the same as making r continuous first)
    if lo is None:
        lo, f = grid_index(o, n_points)
    hi = lo + 1
    a = [rx[lo], ry[lo], rz[lo], rw[lo]]
    b = [rx[hi], ry[hi], rz[hi], rw[hi]]
    dd = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]
    fs = np.where(dd < 0, -f, f)
    g = [x + (fs * y - f * x) for x, y in zip(a, b)]  # (1 - f) x + f y, sign-aligned
    # step 7: logmap (scale invariant, so no renormalisation is needed)
    gx, gy, gz, gw = g
    s = np.sqrt(gx * gx + gy * gy + gz * gz)
    sg = np.where(gw < 0, -1.0, 1.0)
    wa = gw * sg
    small = s < 1e-6 * wa
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(small, s / np.where(small, wa, 1.0), 0.0)
        factor = np.where(small, 2.0 / np.where(small, wa, 1.0) * (1.0 - ratio * ratio / 3.0),
                          2.0 * np.arctan2(s, wa) / np.where(small, 1.0, s))
    factor *= sg
    if not np.all(gw):  # w = 0 exactly (half turns): the log map's canonical sign
        half = gw == 0
        first = np.where(gx != 0, gx, np.where(gy != 0, gy, gz))
        factor = np.where(half & (first < 0), -factor, factor)
    out = np.empty(lo.shape + (3,))
    out[..., 0] = gx * factor
    out[..., 1] = gy * factor
    out[..., 2] = gz * factor
    out[:, 0] = 0.0
    out[:, -1] = 0.0
    return out


def interp_grid(values, lo, f):
    """Linear interpolation of per-frame values at (lo, f) grid positions."""
    a = values[lo]
    return a + f * (values[lo + 1] - a)
