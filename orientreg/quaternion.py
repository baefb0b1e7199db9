"""Unit quaternions for orientations, vectorised over any leading shape.

Every array of quaternions has shape ``(..., 4)`` and stores the scalar
**last**, ``[x, y, z, w]``: the paper's ``[v, w]`` and the default of
:class:`scipy.spatial.transform.Rotation`.  Tangent vectors at the identity are
**rotation vectors** (angle times unit axis, in radians), shape ``(..., 3)``.

Functions here are pure: arrays in, new arrays out, inputs never modified.
They broadcast their arguments against each other like numpy ufuncs.

Notes
-----
Faraway & Choe (2009, section 3.2) write the product as

.. math:: q_1 * q_2 = [v_1 \\times v_2 + w_1 v_2 + w_2 v_1,\\; w_1 w_2 - v_1 \\cdot v_2],

which equals scipy's composition ``R1 * R2`` (apply ``R2`` first).  The paper
prints the log map as ``v / sinc(theta/2)``, which returns *half* the rotation
vector; here :func:`logmap` is the exact inverse of :func:`expmap`, so
``logmap(expmap(v)) == v`` for ``|v| <= pi`` and every tangent-space distance is
in radians of rotation.

Small angles are computed without ``arccos`` of a dot product, which loses half
the significant digits near the identity: angles use
``4 atan2(|q1 - q2|, |q1 + q2|)`` after aligning signs, and the slerp weights
use ``sinc`` so that they stay exact as the endpoints approach each other.
"""

import numpy as np
from scipy.spatial.transform import Rotation

from orientreg._quat import aligned, as_quat, half_angle, slerp_aligned, unit
from orientreg._ragged import check_offsets

__all__ = [
    "qmul",
    "qconj",
    "qinv",
    "qdot",
    "normalize",
    "expmap",
    "logmap",
    "slerp",
    "angle",
    "make_continuous",
    "rotate",
    "from_matrix",
    "as_matrix",
    "identity",
    "to_rotations",
]


def _vec(v, name="v"):
    v = np.asarray(v, dtype=float)
    if v.ndim == 0 or v.shape[-1] != 3:
        raise ValueError(f"{name} must have shape (..., 3); got shape {v.shape}")
    return v


def identity(shape=()):
    """Identity quaternions ``[0, 0, 0, 1]`` of the given leading shape.

    Parameters
    ----------
    shape : int or tuple of int, default ()
        Leading shape; the result has shape ``shape + (4,)``.

    Returns
    -------
    ndarray

    Examples
    --------
    >>> identity(2)
    array([[0., 0., 0., 1.],
           [0., 0., 0., 1.]])
    """
    shape = (shape,) if np.ndim(shape) == 0 else tuple(shape)
    out = np.zeros(shape + (4,))
    out[..., 3] = 1.0
    return out


def qmul(p, q):
    """Hamilton product ``p * q``, broadcast over leading axes.

    Parameters
    ----------
    p, q : array_like, shape (..., 4)
        Quaternions, scalar last.

    Returns
    -------
    ndarray, shape (..., 4)
        ``[v_p x v_q + w_p v_q + w_q v_p, w_p w_q - v_p . v_q]``; as a rotation,
        ``q`` is applied first (scipy's ``Rotation(p) * Rotation(q)``).

    Examples
    --------
    >>> i = [1.0, 0.0, 0.0, 0.0]
    >>> j = [0.0, 1.0, 0.0, 0.0]
    >>> qmul(i, j)  # i * j = k
    array([0., 0., 1., 0.])
    """
    p = as_quat(p, "p")
    q = as_quat(q, "q")
    pv, pw = p[..., :3], p[..., 3:]
    qv, qw = q[..., :3], q[..., 3:]
    vec = np.cross(pv, qv) + pw * qv + qw * pv
    sca = pw * qw - np.sum(pv * qv, axis=-1, keepdims=True)
    return np.concatenate([vec, sca], axis=-1)


def qconj(q):
    """Conjugate ``[-v, w]``.

    Parameters
    ----------
    q : array_like, shape (..., 4)

    Returns
    -------
    ndarray, shape (..., 4)

    Examples
    --------
    >>> qconj([0.1, 0.2, 0.3, 0.9])
    array([-0.1, -0.2, -0.3,  0.9])
    """
    q = as_quat(q)
    out = -q
    out[..., 3] = q[..., 3]
    return out


def qinv(q):
    """Inverse ``q* / |q|^2``; equal to :func:`qconj` for unit quaternions.

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Non-zero quaternions.

    Returns
    -------
    ndarray, shape (..., 4)

    Raises
    ------
    ValueError
        If any quaternion has zero norm.

    Examples
    --------
    >>> q = [0.0, 0.0, 2.0, 0.0]
    >>> qmul(q, qinv(q))
    array([0., 0., 0., 1.])
    """
    q = as_quat(q)
    n2 = np.sum(q * q, axis=-1, keepdims=True)
    if np.any(n2 == 0):
        raise ValueError("cannot invert a zero-norm quaternion")
    return qconj(q) / n2


def qdot(p, q):
    """Four-dimensional dot product of quaternions, broadcast over leading axes.

    ``qdot(p, q) = w_p w_q + v_p . v_q`` for ``p = [v_p, w_p]``: the cosine of
    half the rotation angle between unit quaternions, up to sign.

    Parameters
    ----------
    p, q : array_like, shape (..., 4)

    Returns
    -------
    ndarray, shape (...)

    Examples
    --------
    >>> float(qdot([0, 0, 0, 1], [0, 0, 0.6, 0.8]))
    0.8
    """
    p = as_quat(p, "p")
    q = as_quat(q, "q")
    out = np.sum(p * q, axis=-1)
    return out[()] if out.ndim == 0 else out


def normalize(q):
    """Scale quaternions to unit norm.

    Parameters
    ----------
    q : array_like, shape (..., 4)

    Returns
    -------
    ndarray, shape (..., 4)

    Raises
    ------
    ValueError
        If any quaternion has zero norm or a non-finite component.

    Examples
    --------
    >>> normalize([0.0, 0.0, 3.0, 4.0])
    array([0. , 0. , 0.6, 0.8])
    """
    q = as_quat(q)
    if not np.all(np.isfinite(q)):
        raise ValueError("quaternions contain NaN or infinite values")
    if not np.all(np.any(q != 0, axis=-1)):
        raise ValueError("cannot normalise a zero-norm quaternion")
    return unit(q)


def _half_sinc(x):
    """``sin(x / 2) / x``, exact at and near zero."""
    return 0.5 * np.sinc(x / (2.0 * np.pi))


def expmap(v):
    """Exponential map from rotation vectors to unit quaternions.

    Parameters
    ----------
    v : array_like, shape (..., 3)
        Rotation vectors (angle ``|v|`` in radians times the unit axis).

    Returns
    -------
    ndarray, shape (..., 4)
        ``[v/|v| sin(|v|/2), cos(|v|/2)]``, and the identity for ``v = 0``.

    Notes
    -----
    ``sin(|v|/2)/|v|`` is evaluated through :func:`numpy.sinc`, so the map is
    exact and smooth at the identity.

    Examples
    --------
    >>> expmap([0.0, 0.0, np.pi / 3])  # 60 degrees about z
    array([0.       , 0.       , 0.5      , 0.8660254])
    """
    v = _vec(v)
    theta = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.concatenate([v * _half_sinc(theta), np.cos(theta / 2.0)], axis=-1)


def _canonical_sign(q):
    """+1 or -1 per quaternion, making the first non-zero of (w, x, y, z) positive."""
    sign = np.sign(q[..., 3])
    for k in range(3):  # three components, not a loop over data
        sign = np.where(sign == 0, np.sign(q[..., k]), sign)
    return np.where(sign == 0, 1.0, sign)


def logmap(q):
    """Logarithm map from quaternions to rotation vectors (inverse of :func:`expmap`).

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Non-zero quaternions; the norm is ignored (a zero quaternion is a
        ValueError, not a NaN).

    Returns
    -------
    ndarray, shape (..., 3)
        Rotation vectors with angle in ``[0, pi]``.  ``q`` and ``-q`` give the
        same vector (the representative with ``w >= 0`` is used; at exactly
        ``w = 0`` the first non-zero vector component is made positive).

    Notes
    -----
    The angle is ``theta = 2 atan2(|v|, w)``, accurate at every angle; the
    factor ``theta / |v|`` uses its series ``(2/w)(1 - |v|^2 / (3 w^2))`` when
    ``|v| < 1e-6 w``.  The paper's printed ``v / sinc(theta/2)`` is half this
    vector.

    Examples
    --------
    >>> v = np.array([0.3, -0.2, 0.1])
    >>> np.allclose(logmap(expmap(v)), v)
    True
    >>> logmap([0.0, 0.0, -1.0, 0.0])  # half a turn; sign canonical
    array([0.        , 0.        , 3.14159265])
    """
    q = as_quat(q)
    q = q * _canonical_sign(q)[..., None]
    v, w = q[..., :3], q[..., 3]
    s = np.linalg.norm(v, axis=-1)
    if np.any((s == 0) & (w == 0)):
        raise ValueError("cannot take the log map of a zero-norm quaternion")
    small = s < 1e-6 * w
    with np.errstate(divide="ignore", invalid="ignore"):
        x2 = np.where(small, (s / np.where(small, w, 1.0)) ** 2, 0.0)
        factor = np.where(
            small,
            2.0 / np.where(small, w, 1.0) * (1.0 - x2 / 3.0),
            2.0 * np.arctan2(s, w) / np.where(small, 1.0, s),
        )
    return v * factor[..., None]


def angle(p, q=None):
    """Rotation angle between orientations, in radians in ``[0, pi]``.

    Parameters
    ----------
    p : array_like, shape (..., 4)
        Unit quaternions.
    q : array_like, shape (..., 4), optional
        Unit quaternions; default the identity, giving each rotation's own angle.

    Returns
    -------
    ndarray, shape (...)
        ``2 arccos |p . q|``, computed as ``4 atan2(|p - q|, |p + q|)`` after
        flipping ``q`` to the hemisphere of ``p``; exact to rounding for
        small angles.

    Examples
    --------
    >>> float(angle(expmap([1e-8, 0.0, 0.0])))
    1e-08
    >>> float(angle([0, 0, 0, 1], [0, 0, 1, 0]))  # a half turn
    3.141592653589793
    """
    p = as_quat(p, "p")
    q = identity() if q is None else as_quat(q, "q")
    p, q = np.broadcast_arrays(p, q)
    out = 2.0 * half_angle(p, aligned(p, q))[..., 0]
    return out[()] if out.ndim == 0 else out


def slerp(q1, q2, alpha):
    """Spherical linear interpolation along the shortest path.

    Parameters
    ----------
    q1, q2 : array_like, shape (..., 4)
        Unit quaternions: the start and end orientations.
    alpha : array_like, shape (...)
        Fractions along the path (0 gives ``q1``, 1 gives ``q2``); broadcast
        against the leading shape of ``q1`` and ``q2``.

    Returns
    -------
    ndarray, shape (..., 4)
        ``sin((1-alpha) phi)/sin(phi) q1 + sin(alpha phi)/sin(phi) q2`` with
        ``cos(phi) = q1 . q2`` after ``q2`` is flipped so that ``q1 . q2 >= 0``.

    Notes
    -----
    The weights are written as ``alpha sinc(alpha phi) / sinc(phi)`` so that
    they are exact for nearly equal endpoints and reduce to linear
    interpolation (then renormalised) at ``phi = 0``: equal or antipodal
    endpoints give the constant path, never NaN.  This is the paper's
    formula (section 3.2) with ``theta/2 = phi``.

    Examples
    --------
    >>> q0 = [0.0, 0.0, 0.0, 1.0]
    >>> q1 = expmap([0.0, 0.0, np.pi / 2])
    >>> np.allclose(slerp(q0, q1, 0.5), expmap([0.0, 0.0, np.pi / 4]))
    True
    >>> slerp(q0, np.negative(q0), [0.0, 0.5, 1.0])
    array([[0., 0., 0., 1.],
           [0., 0., 0., 1.],
           [0., 0., 0., 1.]])
    """
    q1 = as_quat(q1, "q1")
    q2 = aligned(q1, as_quat(q2, "q2"))
    return slerp_aligned(q1, q2, half_angle(q1, q2), alpha)


def make_continuous(q, axis=-2, offsets=None):
    """Remove sign flips along a trajectory (``q`` and ``-q`` are one orientation).

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Quaternions, with frames along ``axis``.
    axis : int, default -2
        The frames axis (not the last, component, axis).
    offsets : array_like of int, optional
        For ragged storage: ``q`` has shape ``(n_frames, 4)`` and holds
        several trials one after another, trial ``k`` in rows
        ``offsets[k]:offsets[k+1]`` (``offsets[0] == 0``,
        ``offsets[-1] == n_frames``).  Continuity then restarts at every
        trial, whose first frame is kept as given.  ``axis`` must be 0 or -2.

    Returns
    -------
    ndarray
        A new array where ``q_i`` is replaced by ``-q_i`` whenever its dot
        product with the (already processed) ``q_{i-1}`` is negative; the first
        frame is unchanged.

    Notes
    -----
    The paper's sequential rule (section 3.3, step 2) is vectorised: frame
    ``i`` is flipped when the running product of the signs of the successive
    dot products ``q_j . q_{j-1}``, ``j <= i``, is negative.

    Examples
    --------
    >>> q = np.array([[0, 0, 0, 1.0], [0, 0, -0.1, -0.995], [0, 0, 0.2, 0.98]])
    >>> make_continuous(q)[:, 3]
    array([1.   , 0.995, 0.98 ])
    """
    q = as_quat(q)
    if q.ndim < 2:
        raise ValueError("make_continuous needs a frames axis: q of shape (..., n_frames, 4)")
    ax = axis % q.ndim
    if ax == q.ndim - 1:
        raise ValueError("axis must be a frames axis, not the component axis -1")
    q = np.moveaxis(q, ax, 0)
    n = q.shape[0]
    if n == 0:
        return np.moveaxis(q.copy(), 0, ax)
    d = np.sum(q[1:] * q[:-1], axis=-1)
    step = np.concatenate([np.ones((1,) + d.shape[1:]), np.where(d < 0, -1.0, 1.0)])
    if offsets is not None:
        if q.ndim != 2:
            raise ValueError("offsets need ragged storage: q of shape (n_frames, 4)")
        offsets = check_offsets(offsets, n, min_frames=0)
        starts = offsets[:-1][offsets[:-1] < n]
        step[starts] = 1.0
        sign = np.cumprod(step)
        # restart the running product at each trial: divide by its value there
        first = np.minimum(offsets[:-1], n - 1)
        sign = sign * np.repeat(sign[first], np.diff(offsets))
    else:
        sign = np.cumprod(step, axis=0)
    return np.moveaxis(q * sign[..., None], 0, ax)


def rotate(q, x):
    """Rotate vectors by unit quaternions: ``q * [x, 0] * q*``.

    Parameters
    ----------
    q : array_like, shape (..., 4)
    x : array_like, shape (..., 3)

    Returns
    -------
    ndarray, shape (..., 3)

    Examples
    --------
    >>> np.round(rotate(expmap([0, 0, np.pi / 2]), [1.0, 0.0, 0.0]), 12)
    array([0., 1., 0.])
    """
    q = as_quat(q)
    x = _vec(x, "x")
    xq = np.concatenate([x, np.zeros(x.shape[:-1] + (1,))], axis=-1)
    return qmul(qmul(q, xq), qconj(q))[..., :3]


def from_matrix(m):
    """Unit quaternions from rotation matrices, through scipy.

    Parameters
    ----------
    m : array_like, shape (..., 3, 3)
        Rotation matrices (orthonormalised by scipy if slightly off).

    Returns
    -------
    ndarray, shape (..., 4)

    Examples
    --------
    >>> from_matrix(np.eye(3))
    array([0., 0., 0., 1.])
    """
    m = np.asarray(m, dtype=float)
    if m.ndim < 2 or m.shape[-2:] != (3, 3):
        raise ValueError(f"rotation matrices must have shape (..., 3, 3); got {m.shape}")
    if not np.all(np.isfinite(m)):
        raise ValueError("rotation matrices contain NaN or infinite values")
    lead = m.shape[:-2]
    q = Rotation.from_matrix(m.reshape(-1, 3, 3)).as_quat()
    return q.reshape(lead + (4,))


def to_rotations(q):
    """scipy :class:`~scipy.spatial.transform.Rotation` stacks from quaternion arrays.

    For the arrays the models return, e.g. ``predict_trajectory`` (an ndarray
    ``(m, n_frames, 4)``) and ``simulate`` (``(n_sims, m, n_frames, 4)``).

    Parameters
    ----------
    q : array_like, shape (4,), (n, 4) or (..., n, 4)
        Quaternions, scalar last (scipy's ``as_quat()`` order); normalised by
        scipy.

    Returns
    -------
    Rotation or list
        A single Rotation for shape (4,), a stack of ``n`` for (n, 4); for
        more axes, nested lists (one level per leading axis) of stacks, e.g.
        ``to_rotations(q)[i]`` is trajectory ``i`` of a ``(m, n, 4)`` array.

    Examples
    --------
    >>> q = np.stack([expmap([[0, 0, 0.0], [0, 0, 0.5]]), expmap([[0, 0, 0.0], [0.2, 0, 0]])])
    >>> R = to_rotations(q)
    >>> len(R), len(R[1]), bool(np.allclose(R[1].as_rotvec()[1], [0.2, 0, 0]))
    (2, 2, True)
    """
    q = np.asarray(q, dtype=float)
    if q.ndim < 1 or q.shape[-1] != 4:
        raise ValueError(f"quaternions must have shape (..., 4); got {q.shape}")
    if not np.all(np.isfinite(q)):
        raise ValueError("quaternions contain NaN or infinite values")
    if q.ndim <= 2:
        return Rotation.from_quat(q)
    flat = Rotation.from_quat(q.reshape(-1, 4))
    n = q.shape[-2]
    stacks = [flat[i * n:(i + 1) * n] for i in range(int(np.prod(q.shape[:-2])))]
    for size in reversed(q.shape[1:-2]):
        stacks = [stacks[i:i + size] for i in range(0, len(stacks), size)]
    return stacks


def as_matrix(q):
    """Rotation matrices from quaternions, through scipy.

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Non-zero quaternions (normalised by scipy).

    Returns
    -------
    ndarray, shape (..., 3, 3)

    Examples
    --------
    >>> np.round(as_matrix(expmap([0, 0, np.pi / 2])), 12)
    array([[ 0., -1.,  0.],
           [ 1.,  0.,  0.],
           [ 0.,  0.,  1.]])
    """
    q = normalize(q)
    lead = q.shape[:-1]
    return Rotation.from_quat(q.reshape(-1, 4)).as_matrix().reshape(lead + (3, 3))
