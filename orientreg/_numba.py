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
    jit = numba.njit(nogil=True, cache=True)
    return {"residual_grid": jit(_residual_grid), "log_scale": jit(_log_scale),
            "max_sq_dist": jit(_max_sq_dist)}


# --------------------------------------------------------------------------
# the residual kernel (steps 4-7): see orientreg._pipeline.tangent_block


def tangent_block(Q, o, q0, u, half, alphas, n_points, outs):
    """:func:`orientreg._pipeline.tangent_block` compiled: the same curves to the bit.

    ``Q`` (4, F) the block's frames by component (contiguous), ``o`` its
    offsets, ``q0``, ``u`` (4, B) each trial's first frame and the unit
    quaternion orthogonal to it in the plane of its end, ``half`` (B,) half
    the slerp's angle (all from :func:`orientreg._pipeline.endpoints`).
    """
    k = _kernels()
    lengths = np.diff(o)
    ends = np.ascontiguousarray(np.concatenate([q0, u]).T)  # (B, 8)
    halves = np.repeat(half, lengths)
    B = len(lengths)
    g = np.empty((B, n_points, 3))
    s = np.empty((B, n_points))
    w = np.empty((B, n_points))
    for alpha, out in zip(alphas, outs):
        t = np.multiply(alpha, halves)
        np.tan(t, out=t)  # numpy's vectorised tan: the argument of the half-angle formulas
        k["residual_grid"](Q, o, ends, t, n_points, g, s, w)
        angle = np.arctan2(s, w, out=w)  # numpy's vectorised arctan2, as the numpy engine
        if out.ndim == 3:
            k["log_scale"](g, s, angle, out)
        else:  # the largest rotation angle at the interior grid points
            np.maximum.reduce(angle[:, 1:-1], axis=1, out=out)
            out *= 2.0


def _residual_grid(Q, o, ends, t, n_points, g, s, w):
    """Residuals of every frame, interpolated onto the grid: ``g`` (B, n, 3), ``s``, ``w`` (B, n).

    Per trial: ``r = cos(a phi) A + sin(a phi) M`` at every frame (``A = q_0^*
    q``, ``M = u^* q``, the cosine and sine by the half-angle formulas from
    ``t = tan(a phi / 2)``), then at every grid point the two neighbouring
    frames sign-aligned and interpolated.  ``g`` gets the vector part times
    the sign that makes ``w >= 0`` (the first non-zero of x, y, z positive
    when ``w = 0``), ``s`` its norm, ``w`` the absolute scalar part: the log
    map is then ``2 arctan2(s, w) / s`` times ``g`` (:func:`_log_scale`).
    Every operation is the numpy engine's, in its order.
    """
    n_trials = o.shape[0] - 1
    n1 = n_points - 1
    longest = 0
    for i in range(n_trials):
        longest = max(longest, o[i + 1] - o[i])
    r = np.empty((longest, 4))
    for i in range(n_trials):
        a0 = o[i]
        N = o[i + 1] - a0
        sx, sy, sz, sw = ends[i, 0], ends[i, 1], ends[i, 2], ends[i, 3]
        ux, uy, uz, uw = ends[i, 4], ends[i, 5], ends[i, 6], ends[i, 7]
        for f in range(N):
            fr = a0 + f
            qx, qy, qz, qw = Q[0, fr], Q[1, fr], Q[2, fr], Q[3, fr]
            # conj(S) * q for S = q_0 and S = u, as _pipeline.conj_mul's chains
            Ax = sz * qy
            Ax -= sy * qz
            Ax += sw * qx
            Ax -= qw * sx
            Ay = sx * qz
            Ay -= sz * qx
            Ay += sw * qy
            Ay -= qw * sy
            Az = sy * qx
            Az -= sx * qy
            Az += sw * qz
            Az -= qw * sz
            Aw = sw * qw
            Aw += sx * qx
            Aw += sy * qy
            Aw += sz * qz
            Mx = uz * qy
            Mx -= uy * qz
            Mx += uw * qx
            Mx -= qw * ux
            My = ux * qz
            My -= uz * qx
            My += uw * qy
            My -= qw * uy
            Mz = uy * qx
            Mz -= ux * qy
            Mz += uw * qz
            Mz -= qw * uz
            Mw = uw * qw
            Mw += ux * qx
            Mw += uy * qy
            Mw += uz * qz
            tt = t[fr]  # _pipeline._cos_sin
            t2 = tt * tt
            d = t2 + 1.0
            cs = (1.0 - t2) / d
            sn = (tt + tt) / d
            r[f, 0] = cs * Ax + sn * Mx
            r[f, 1] = cs * Ay + sn * My
            r[f, 2] = cs * Az + sn * Mz
            r[f, 3] = cs * Aw + sn * Mw
        for k in range(n_points):  # _ragged.grid_index, then _pipeline.on_grid
            num = k * (N - 1)
            j = min(num // n1, N - 2)
            fk = (num - j * n1) / n1
            f0 = 1.0 - fk
            dot = r[j, 0] * r[j + 1, 0]
            dot += r[j, 1] * r[j + 1, 1]
            dot += r[j, 2] * r[j + 1, 2]
            dot += r[j, 3] * r[j + 1, 3]
            fs = math.copysign(fk, dot)
            gx = r[j, 0] * f0 + r[j + 1, 0] * fs
            gy = r[j, 1] * f0 + r[j + 1, 1] * fs
            gz = r[j, 2] * f0 + r[j + 1, 2] * fs
            gw = r[j, 3] * f0 + r[j + 1, 3] * fs
            ss = gx * gx
            ss += gy * gy
            ss += gz * gz
            if gw != 0.0:
                sign = math.copysign(1.0, gw)
            else:  # half turns: the first non-zero of x, y, z positive
                first = gx if gx != 0.0 else (gy if gy != 0.0 else gz)
                sign = -1.0 if first < 0.0 else 1.0
            g[i, k, 0] = gx * sign
            g[i, k, 1] = gy * sign
            g[i, k, 2] = gz * sign
            s[i, k] = math.sqrt(ss)
            w[i, k] = abs(gw)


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


def distance(Z, rows, values, basis=None):
    """``max_k |Z_ik - V_ik|`` for every trial ``i`` of ``Z`` (n, n_points, 3), shape (n,).

    Trial ``i`` is predicted by ``values[rows[i]]``: curves (G, n_points, 3)
    when ``basis`` is None, else interior control points (G, k, 3) whose
    curve is ``basis @ values[rows[i]]`` (``basis`` (n_points, k)).
    """
    k = _kernels()
    Z = np.ascontiguousarray(Z, dtype=float)
    values = np.ascontiguousarray(values, dtype=float)
    rows = np.ascontiguousarray(rows, dtype=np.intp)
    if basis is None:
        basis, kk = np.zeros((Z.shape[1], 1)), 0
    else:
        basis, kk = np.ascontiguousarray(basis, dtype=float), basis.shape[1]
    out = np.empty(len(Z))
    k["max_sq_dist"](Z, rows, values, basis, kk, out)
    return np.sqrt(out, out=out)


def _max_sq_dist(Z, rows, values, basis, kk, out):
    """``out[i] = max_k |Z_ik - V_ik|^2`` (see :func:`distance`; ``kk = 0``: curves)."""
    n, m = Z.shape[0], Z.shape[1]
    cur = np.empty((m, 3))
    for i in range(n):
        r = rows[i]
        if kk == 0:
            for k in range(m):
                cur[k, 0] = values[r, k, 0]
                cur[k, 1] = values[r, k, 1]
                cur[k, 2] = values[r, k, 2]
        else:
            for k in range(m):
                for c in range(3):
                    v = basis[k, 0] * values[r, 0, c]
                    for j in range(1, kk):
                        v += basis[k, j] * values[r, j, c]
                    cur[k, c] = v
        best = 0.0
        for k in range(m):
            ex = Z[i, k, 0] - cur[k, 0]
            ey = Z[i, k, 1] - cur[k, 1]
            ez = Z[i, k, 2] - cur[k, 2]
            d = ex * ex + ey * ey
            d += ez * ez
            best = max(best, d)
        out[i] = best
