"""The unchecked quaternion kernels under :mod:`orientreg.quaternion`.

Private: the public functions of :mod:`orientreg.quaternion` validate their
input and call these; the pipeline (:mod:`orientreg.residuals`,
:mod:`orientreg.speed`, :mod:`orientreg.trajectory`), which has validated its
ragged storage once, calls them directly.  Quaternions are ``[x, y, z, w]``,
the scalar last, on the last axis.
"""

import numpy as np


def as_quat(q, name="q", ragged=False):
    """Return ``q`` as a float array whose last axis has length 4.

    With ``ragged=True`` it must be the ragged storage ``(n_frames, 4)``.
    """
    q = np.asarray(q, dtype=float)
    if ragged and (q.ndim != 2 or q.shape[1] != 4):
        raise ValueError(f"{name} must have shape (n_frames, 4); got {q.shape}")
    if q.ndim == 0 or q.shape[-1] != 4:
        raise ValueError(
            f"{name} must have shape (..., 4) with the scalar last [x, y, z, w]; "
            f"got shape {q.shape}"
        )
    return q


def unit(q):
    """``q / |q|`` for finite non-zero quaternions (..., 4), without overflow.

    The squared norm overflows above about 1e154 and underflows below about
    1e-154; those rows are first scaled by their largest ``|component|``
    (exact up to rounding), the others divided directly (bit for bit the
    plain formula).
    """
    q = np.asarray(q, dtype=float)
    n2 = np.einsum("...i,...i->...", q, q)[..., None]
    tiny = np.finfo(float).tiny / np.finfo(float).eps  # below: the squares lose digits
    ok = np.isfinite(n2) & (n2 > tiny)
    if ok.all():
        return q / np.sqrt(n2)
    out = np.empty_like(q)
    rows = ok[..., 0]
    out[rows] = q[rows] / np.sqrt(n2[rows])
    s = q[~rows]
    s = s / np.max(np.abs(s), axis=-1, keepdims=True)
    out[~rows] = s / np.sqrt(np.einsum("...i,...i->...", s, s))[..., None]
    return out


def aligned(p, q):
    """``q`` with its sign flipped where ``p . q < 0``."""
    d = np.sum(p * q, axis=-1, keepdims=True)
    return np.where(d < 0, -q, q)


def half_angle(q1, q2):
    """``phi = 2 atan2(|q1 - q2|, |q1 + q2|)``, half the rotation angle, shape (..., 1).

    ``q2`` must already be sign-aligned with ``q1`` (``q1 . q2 >= 0``).
    """
    return 2.0 * np.arctan2(
        np.linalg.norm(q1 - q2, axis=-1, keepdims=True),
        np.linalg.norm(q1 + q2, axis=-1, keepdims=True),
    )


def slerp_aligned(q1, q2, phi, alpha):
    """The slerp formula for aligned endpoints with half angle ``phi`` (..., 1).

    Shared by :func:`orientreg.quaternion.slerp` and :func:`orientreg.residuals.slerp_at_speed`
    (which computes ``phi`` once per trial and repeats it over the frames).
    """
    alpha = np.asarray(alpha, dtype=float)[..., None]
    base = np.sinc(phi / np.pi)
    w1 = (1.0 - alpha) * np.sinc((1.0 - alpha) * phi / np.pi) / base
    w2 = alpha * np.sinc(alpha * phi / np.pi) / base
    out = w1 * q1 + w2 * q2
    return out / np.linalg.norm(out, axis=-1, keepdims=True)
