"""The optional compiled engine (``engine="numba"``): the residual kernel and the distance pass.

Private.  :func:`orientreg._pipeline.tangent_block` (steps 4-7 of the
residual pipeline) and :func:`orientreg._errors.distances` (the distance
pass of Table 1) hand their work here when asked for ``engine="numba"``;
the public entry points that reach them (:func:`orientreg.error_table`,
:meth:`orientreg.TrajectorySet.slerp_residuals`) take the ``engine``
argument and check it with :func:`check_engine`.

numba is an optional dependency (``pip install "orientreg[numba]"``),
imported on the first use of the engine, never by importing orientreg.
The kernels are plain Python functions below, compiled by
``numba.njit(nogil=True, cache=True)`` on first use: they release the GIL
(the chunk driver's threads run them side by side) and their machine code is
cached beside this file, so the compile time (a few seconds) is paid once
per install, not once per process.

The numpy engine makes one pass over memory per element operation (about
170 a frame in the residual kernel, 18 a trial, grid point and prediction in
the distance pass); here each trial's frames and grid points are handled in
one loop, with the values in registers.  The transcendental functions
(``tan`` of the slerp's half-angles, ``arctan2`` of the log map) stay numpy's,
whose vectorised float64 versions are several times faster than the scalar
libm calls compiled code makes: the compiled loops write their arguments,
numpy evaluates them in one pass, the compiled loops go on.  The arithmetic
is the numpy engine's, operation for operation and in the same order, so the
residual curves are the same to the last bit; the distances differ from the
numpy engine's by rounding only (the matrix product of a Bezier curve's
control points is summed in another order than BLAS sums it).
"""

import functools
import math

import numpy as np


#: The names ``engine=`` accepts: the numpy code (the default) or the compiled one.
ENGINES = ("numpy", "numba")

INSTALL = 'pip install "orientreg[numba]"'


def check_engine(engine):
    """``engine`` checked: ``"numpy"`` or ``"numba"`` (numba then importable), else an error.

    Raises
    ------
    ValueError
        ``engine`` is not one of :data:`ENGINES`.
    ImportError
        ``engine="numba"`` and numba cannot be imported (the message names
        the install command).
    """
    if not isinstance(engine, str) or engine not in ENGINES:
        raise ValueError(f"engine must be 'numpy' or 'numba'; got {engine!r}")
    if engine == "numba":
        _kernels()
    return engine


@functools.lru_cache(maxsize=None)
def _kernels():
    """The compiled kernels (compiled, or loaded from numba's cache, on first call)."""
    try:
        import numba
    except ImportError as err:
        raise ImportError(f"engine='numba' needs the optional dependency numba ({err}); "
                          f"install it with: {INSTALL}  (or use engine='numpy')") from None
    nt = numba.types

    def arr(ndim, layout="C", dtype=nt.float64, out=False):  # inputs are read-only types:
        return nt.Array(dtype, ndim, layout, readonly=not out)  # writable arrays pass too

    def jit(fn, *args):  # one compiled version per kernel, made (or loaded) now
        return numba.njit(nt.void(*args), nogil=True, cache=True)(fn)

    index = arr(1, dtype=nt.intp)
    # the kernels call _points_curve compiled: numba reads a module global when it
    # compiles the function that names it, so the compiled helper is bound first
    global _points_curve
    _points_curve = jit(_points_curve, arr(2), arr(2), arr(2, out=True))
    return {
        "residual_grid": jit(_residual_grid, arr(2, "A"), index, arr(2), arr(2), nt.intp,
                             arr(4, out=True), arr(3, out=True), arr(3, out=True)),
        "log_scale": jit(_log_scale, arr(3), arr(2), arr(2), arr(3, out=True)),
        "profile_arguments": jit(_profile_arguments, index, arr(1), arr(1), arr(1), arr(1),
                                 arr(1, out=True)),
        "curves_sq_dist": jit(_curves_sq_dist, arr(3), arr(2, dtype=nt.intp), arr(3),
                              arr(2, out=True)),
        "points_curves": jit(_points_curves, arr(3), arr(2), arr(3, out=True)),
        "points_sq_dist": jit(_points_sq_dist, arr(3), arr(3), arr(2), arr(1, out=True)),
    }


# --------------------------------------------------------------------------
# the residual kernel (steps 4-7): see orientreg._pipeline.tangent_block


#: Trials per pass of the compiled loops within a block: their temporaries
#: (about 4 kB a trial and speed) stay in the second-level cache between the
#: compiled loops and numpy's ``arctan2``.
TRIALS = 128


def tangent_block(q, q0, u, phi, o, speeds, grid, n_points, outs):
    """:func:`orientreg._pipeline.tangent_block` compiled: the same curves to the bit.

    ``q`` (F, 4) the block's frames (any layout), ``q0``, ``u``
    (4, B) each trial's first frame and the unit quaternion orthogonal to it
    in the plane of its end, ``phi`` (B,) the angle between the ends (half
    the rotation), all from :func:`orientreg._pipeline.endpoints`; ``o`` the
    block's offsets; ``speeds`` the ``(alpha, profile)`` pairs of
    :func:`orientreg._pipeline.tangent_curves` (a profile on ``grid`` is
    interpolated to the frames as :func:`numpy.interp` does, in the loop).
    Writes the curves (or, for an ``outs[k]`` of one dimension, the largest
    norms) into ``outs``.
    """
    k = _kernels()
    half = 0.5 * phi
    Q = q.T  # (4, F), any layout: a view (the set's components are contiguous)
    ends = np.ascontiguousarray(np.concatenate([q0, u]).T)  # (B, 8): q_0 and u of each trial
    T = np.empty((len(speeds), q.shape[0]))  # the argument of the half-angle formulas
    for j, (alpha, profile) in enumerate(speeds):
        if alpha is None:
            slopes = (profile[1:] - profile[:-1]) / (grid[1:] - grid[:-1])  # as numpy.interp's
            k["profile_arguments"](o, half, grid, np.ascontiguousarray(profile, dtype=float),
                                   slopes, T[j])
        else:
            np.multiply(alpha, np.repeat(half, np.diff(o)), out=T[j])
    np.tan(T, out=T)  # numpy's vectorised tan: tan(alpha phi / 2), as the numpy engine
    S, B = len(speeds), len(o) - 1
    nb = min(B, TRIALS)
    g = np.empty((S, nb, n_points, 3))
    s = np.empty((S, nb, n_points))
    w = np.empty((S, nb, n_points))
    for b0 in range(0, B, TRIALS):
        b1 = min(b0 + TRIALS, B)
        m = b1 - b0
        k["residual_grid"](Q, o[b0:b1 + 1], ends[b0:b1], T, n_points, g, s, w)
        angle = np.arctan2(s[:, :m], w[:, :m], out=w[:, :m])  # numpy's, as the numpy engine
        for j, out in enumerate(outs):
            if out.ndim == 3:
                k["log_scale"](g[j, :m], s[j, :m], angle[j], out[b0:b1])
            else:  # the largest rotation angle at the interior grid points
                np.maximum.reduce(angle[j, :, 1:-1], axis=1, out=out[b0:b1])
                out[b0:b1] *= 2.0


def _profile_arguments(o, half, grid, profile, slopes, out):
    """``out[f] = alpha(t_f) half_i``: the profile on ``grid`` at every frame's relative time.

    ``alpha(t)`` is :func:`numpy.interp`'s (the same operations: the slope
    of the grid interval holding ``t``, a grid point's own value, the last
    value at ``t = 1``); ``t_f = f / (N - 1)`` for frame ``f`` of a trial of
    ``N`` frames, as :func:`orientreg._pipeline.tangent_curves` makes it.
    """
    n = grid.shape[0]
    for i in range(o.shape[0] - 1):
        N = o[i + 1] - o[i]
        j = 0
        for f in range(N):
            t = f / (N - 1.0)
            while j < n - 1 and grid[j + 1] <= t:
                j += 1
            if j == n - 1 or grid[j] == t:
                a = profile[j]
            else:
                a = slopes[j] * (t - grid[j]) + profile[j]
            out[o[i] + f] = a * half[i]


def _residual_grid(Q, o, ends, T, n_points, g, s, w):
    """Residuals of every frame at every speed, on the grid: ``g`` (S, B, n, 3), ``s``, ``w`` (S, B, n).

    Per trial: ``A = q_0^* q`` and ``M = u^* q`` at every frame, then for
    each speed (row of ``T``: ``tan(a phi / 2)`` of every frame) ``r = cos(a
    phi) A + sin(a phi) M`` (the cosine and sine by the half-angle formulas),
    and at every grid point the two neighbouring frames of ``r``
    sign-aligned and interpolated.  ``g`` gets the vector part times the
    sign that makes ``w >= 0`` (the first non-zero of x, y, z positive when
    ``w = 0``), ``s`` its norm, ``w`` the absolute scalar part: the log map
    is then ``2 arctan2(s, w) / s`` times ``g`` (:func:`_log_scale`).  Every
    operation is the numpy engine's, in its order.
    """
    n_trials = o.shape[0] - 1
    n1 = n_points - 1
    longest = 0
    for i in range(n_trials):
        longest = max(longest, o[i + 1] - o[i])
    A = np.empty((8, longest))  # A then M, by component
    frac = np.empty(n1)  # the fractions rem / n1 of grid_index, made once
    for rem in range(n1):
        frac[rem] = rem / n1
    r = np.empty((4, longest))
    for i in range(n_trials):
        a0 = o[i]
        N = o[i + 1] - a0
        sx, sy, sz, sw = ends[i, 0], ends[i, 1], ends[i, 2], ends[i, 3]
        ux, uy, uz, uw = ends[i, 4], ends[i, 5], ends[i, 6], ends[i, 7]
        for f in range(N):
            qx, qy, qz, qw = Q[0, a0 + f], Q[1, a0 + f], Q[2, a0 + f], Q[3, a0 + f]
            # conj(S) * q for S = q_0 and S = u, as _pipeline.conj_mul's chains
            for h in range(2):
                px, py, pz, pw = (sx, sy, sz, sw) if h == 0 else (ux, uy, uz, uw)
                x = pz * qy
                x -= py * qz
                x += pw * qx
                x -= qw * px
                y = px * qz
                y -= pz * qx
                y += pw * qy
                y -= qw * py
                z = py * qx
                z -= px * qy
                z += pw * qz
                z -= qw * pz
                v = pw * qw
                v += px * qx
                v += py * qy
                v += pz * qz
                A[4 * h, f] = x
                A[4 * h + 1, f] = y
                A[4 * h + 2, f] = z
                A[4 * h + 3, f] = v
        for j in range(T.shape[0]):
            for f in range(N):
                tt = T[j, a0 + f]  # _pipeline._cos_sin
                t2 = tt * tt
                d = t2 + 1.0
                cs = (1.0 - t2) / d
                sn = (tt + tt) / d
                for c in range(4):
                    r[c, f] = cs * A[c, f] + sn * A[4 + c, f]
            lo, rem = 0, 0  # grid point k: frame position k (N - 1) / n1 = lo + rem / n1
            for k in range(n_points):  # _ragged.grid_index, then _pipeline.on_grid
                if lo > N - 2:  # the last grid point: the last frame, from the one before
                    lo, fk = N - 2, 1.0
                else:
                    fk = frac[rem]
                f0 = 1.0 - fk
                dot = r[0, lo] * r[0, lo + 1]
                dot += r[1, lo] * r[1, lo + 1]
                dot += r[2, lo] * r[2, lo + 1]
                dot += r[3, lo] * r[3, lo + 1]
                fs = math.copysign(fk, dot)
                gx = r[0, lo] * f0 + r[0, lo + 1] * fs
                gy = r[1, lo] * f0 + r[1, lo + 1] * fs
                gz = r[2, lo] * f0 + r[2, lo + 1] * fs
                gw = r[3, lo] * f0 + r[3, lo + 1] * fs
                ss = gx * gx
                ss += gy * gy
                ss += gz * gz
                if gw != 0.0:
                    sign = math.copysign(1.0, gw)
                else:  # half turns: the first non-zero of x, y, z positive
                    first = gx if gx != 0.0 else (gy if gy != 0.0 else gz)
                    sign = -1.0 if first < 0.0 else 1.0
                g[j, i, k, 0] = gx * sign
                g[j, i, k, 1] = gy * sign
                g[j, i, k, 2] = gz * sign
                s[j, i, k] = math.sqrt(ss)
                w[j, i, k] = abs(gw)
                rem += N - 1
                while rem >= n1:
                    rem -= n1
                    lo += 1


def _log_scale(g, s, angle, out):
    """``out = g * 2 angle / max(s, 1e-300)``, the ends pinned to 0: the log map's last step."""
    n_trials, n_points = s.shape
    for i in range(n_trials):
        for c in range(3):
            out[i, 0, c] = 0.0
            out[i, n_points - 1, c] = 0.0
        for k in range(1, n_points - 1):
            factor = angle[i, k] / max(s[i, k], 1e-300)
            factor *= 2.0
            out[i, k, 0] = g[i, k, 0] * factor
            out[i, k, 1] = g[i, k, 1] * factor
            out[i, k, 2] = g[i, k, 2] * factor


# --------------------------------------------------------------------------
# the distance pass: see orientreg._errors.distances


def distances(Z, specs):
    """``max_k |Z_ik - V_ik|`` for every trial ``i`` of ``Z`` (n, n_points, 3) and every
    prediction of ``specs``: a list of (n,) arrays.

    ``specs`` holds ``(values, rows, basis)`` per prediction: trial ``i`` is
    predicted by ``values[rows[i]]``, curves (G, n_points, 3) when ``basis``
    is None, else interior control points (G, k, 3) whose curve is ``basis
    @ values[rows[i]]`` (``basis`` (n_points, k)).  With fewer groups than
    trials, every group's curve is made once (:func:`_points_curves`) and
    the predictions' curves are put side by side, for one compiled loop
    over them (:func:`_curves_sq_dist`); else (one value per trial),
    each trial's curve is made in the loop that measures it
    (:func:`_points_sq_dist`).  A curve is the same number either way, so
    the distances do not depend on how the trials are split.
    """
    k = _kernels()
    Z = np.ascontiguousarray(Z, dtype=float)
    n, m = Z.shape[:2]
    D = np.empty((len(specs), n))
    shared, own = [], []
    for j, (values, rows, basis) in enumerate(specs):
        rows = np.asarray(rows, dtype=np.intp)
        values = np.asarray(values, dtype=float)
        if basis is not None:
            basis = np.ascontiguousarray(np.asarray(basis, dtype=float).T)  # (k, n_points)
        if len(values) >= n:  # as many values as trials (or more): the trials' own
            values, rows = values[rows], np.arange(n)
            if basis is not None:
                own.append((j, np.ascontiguousarray(values), basis))
                continue
        shared.append((j, values, rows, basis))
    if shared:
        sizes = np.cumsum([0] + [len(v) for _, v, _, _ in shared])
        V = np.empty((sizes[-1], m, 3))  # the shared predictions' curves, side by side
        R = np.empty((len(shared), n), dtype=np.intp)
        for p, (_, values, rows, basis) in enumerate(shared):
            if basis is None:
                V[sizes[p]:sizes[p + 1]] = values
            else:
                k["points_curves"](np.ascontiguousarray(values), basis, V[sizes[p]:sizes[p + 1]])
            np.add(rows, sizes[p], out=R[p])
        out = np.empty((len(shared), n))
        k["curves_sq_dist"](Z, R, V, out)
        D[[j for j, _, _, _ in shared]] = out
    for j, values, basis in own:
        k["points_sq_dist"](Z, values, basis, D[j])
    return list(np.sqrt(D, out=D))


def _curves_sq_dist(Z, R, V, D):
    """``D[p, i] = max_k |Z_ik - V[R[p, i], k]|^2`` for every trial ``i`` and prediction ``p``."""
    n, m = Z.shape[0], Z.shape[1]
    for p in range(R.shape[0]):  # a prediction's curves stay in cache
        for i in range(n):
            r = R[p, i]
            best = 0.0
            for k in range(m):
                ex = Z[i, k, 0] - V[r, k, 0]
                ey = Z[i, k, 1] - V[r, k, 1]
                ez = Z[i, k, 2] - V[r, k, 2]
                d = ex * ex + ey * ey
                d += ez * ez
                best = max(best, d)
            D[p, i] = best


def _points_sq_dist(Z, P, basis_t, out):
    """``out[i] = max_k |Z_ik - C_ik|^2``, ``C_i`` the curve of trial ``i``'s control points ``P[i]``."""
    n, m = Z.shape[0], Z.shape[1]
    c = np.empty((3, m))
    for i in range(n):
        _points_curve(P[i], basis_t, c)
        best = 0.0
        for k in range(m):
            ex = Z[i, k, 0] - c[0, k]
            ey = Z[i, k, 1] - c[1, k]
            ez = Z[i, k, 2] - c[2, k]
            d = ex * ex + ey * ey
            d += ez * ez
            best = max(best, d)
        out[i] = best


def _points_curves(values, basis_t, curves):
    """The curves of control points (G, k, 3) into ``curves`` (G, n_points, 3)."""
    m = basis_t.shape[1]
    c = np.empty((3, m))
    for g in range(values.shape[0]):
        _points_curve(values[g], basis_t, c)
        for k in range(m):
            curves[g, k, 0] = c[0, k]
            curves[g, k, 1] = c[1, k]
            curves[g, k, 2] = c[2, k]


def _points_curve(P, basis_t, c):
    """The curve ``basis_t.T @ P`` of control points ``P`` (k, 3) into ``c`` (3, n_points).

    By coordinate, one control point at a time (vector operations over the
    grid), the terms added in the order of the control points.  Called by
    :func:`_points_curves` and :func:`_points_sq_dist`, compiled (see
    :func:`_kernels`).
    """
    kk, m = basis_t.shape
    for j in range(kk):
        p0, p1, p2 = P[j, 0], P[j, 1], P[j, 2]
        if j == 0:
            for k in range(m):
                b = basis_t[0, k]
                c[0, k] = b * p0
                c[1, k] = b * p1
                c[2, k] = b * p2
        else:
            for k in range(m):
                b = basis_t[j, k]
                c[0, k] += b * p0
                c[1, k] += b * p1
                c[2, k] += b * p2
