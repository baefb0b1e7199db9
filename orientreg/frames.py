"""Local frames from marker positions, relative orientations and reach trimming.

Step 1 of the pipeline of Faraway & Choe (2009, section 3.3): the hand's
orientation is expressed relative to a frame fixed in the arm, built from the
shoulder, elbow and wrist markers (section 4), and the frames recorded before
and after the reach are trimmed by the wrist's distance to its start and end
positions.  Segment frames from rigid three-marker clusters (as in C3D
recordings) use the same construction.

Positions have shape ``(..., 3)``, rotation matrices ``(..., 3, 3)`` with the
frame's axes as **columns** (so ``R @ v_local = v_global``), quaternions
``(..., 4)`` scalar last.  Functions are vectorised over all leading axes.
"""

import numpy as np

from orientreg import quaternion as oq
from orientreg._ragged import check_offsets

__all__ = [
    "cluster_frame",
    "arm_frame",
    "relative_orientation",
    "hand_in_arm",
    "trim_reach",
]


def _points(x, name):
    x = np.asarray(x, dtype=float)
    if x.ndim == 0 or x.shape[-1] != 3:
        raise ValueError(f"{name} positions must have shape (..., 3); got {x.shape}")
    return x


def _trial_name(ids, k):
    """Trial id ``ids[k]`` (a plain Python value, so it prints as ``1``, not
    ``np.int64(1)``), or the position ``k`` without ids."""
    if ids is None:
        return k
    name = ids[k]
    return name.item() if isinstance(name, np.generic) else name


def _where(flat_idx, shape, offsets, ids):
    """Describe a flat frame index as 'trial T, frame F' (or an array index)."""
    if offsets is not None and len(shape) == 1:
        off = np.asarray(offsets)
        k = int(np.searchsorted(off, flat_idx, side="right") - 1)
        return f"trial {_trial_name(ids, k)!r}, frame {int(flat_idx - off[k])}"
    if len(shape) == 1:
        return f"index {int(flat_idx)}"
    return f"index {tuple(int(i) for i in np.unravel_index(flat_idx, shape))}"


def _unit_or_raise(v, what, shape, offsets, ids, scale, tol):
    n = np.sqrt(np.einsum("...i,...i->...", v, v))
    bad = ~(n > tol * scale)
    if np.any(bad):
        i = int(np.flatnonzero(bad.ravel())[0])
        count = int(bad.sum())
        raise ValueError(
            f"degenerate frame: {what} at {_where(i, shape, offsets, ids)}"
            + (f" (and {count - 1} more frames)" if count > 1 else "")
        )
    return v / n[..., None]


def cluster_frame(m1, m2, m3, offsets=None, ids=None, tol=1e-9):
    """Orthonormal frame from three markers of a rigid cluster.

    Parameters
    ----------
    m1, m2, m3 : array_like, shape (..., 3)
        Marker positions, broadcast against each other.
    offsets : array_like of int, optional
        For ragged storage (leading shape ``(n_frames,)``): trial ``k`` holds
        frames ``offsets[k]:offsets[k+1]``; used only to name the trial and
        frame of a degenerate configuration.
    ids : sequence, optional
        Trial ids for those messages (default: trial positions).
    tol : float, default 1e-9
        Relative tolerance for coincident or collinear markers.

    Returns
    -------
    ndarray, shape (..., 3, 3)
        Rotation matrices whose columns are the axes:

        - ``x = unit(m2 - m1)``
        - ``z = unit(cross(x, m3 - m1))``, normal to the markers' plane
        - ``y = cross(z, x)``, in the plane, towards ``m3``

        so ``R = [x y z]`` is right-handed (``det R = 1``).

    Raises
    ------
    ValueError
        Coincident markers or three collinear markers (``|m2 - m1|`` or
        ``|cross(x, m3 - m1)|`` at most ``tol`` times the cluster size), naming
        the first such trial and frame.

    Examples
    --------
    >>> cluster_frame([0, 0, 0], [2.0, 0, 0], [1.0, 1, 0])
    array([[1., 0., 0.],
           [0., 1., 0.],
           [0., 0., 1.]])
    """
    return _cluster_frame(m1, m2, m3, offsets, ids, tol, ("m1", "m2", "m3"))


def _cluster_frame(m1, m2, m3, offsets, ids, tol, names):
    """:func:`cluster_frame`, its messages naming the markers ``names``."""
    m1, m2, m3 = np.broadcast_arrays(_points(m1, "m1"), _points(m2, "m2"), _points(m3, "m3"))
    if not (np.all(np.isfinite(m1)) and np.all(np.isfinite(m2)) and np.all(np.isfinite(m3))):
        bad = ~(np.isfinite(m1) & np.isfinite(m2) & np.isfinite(m3)).all(axis=-1)
        i = int(np.flatnonzero(bad.ravel())[0])
        raise ValueError(f"marker positions are NaN or infinite at "
                         f"{_where(i, bad.shape, offsets, ids)}")
    shape = m1.shape[:-1]
    a, c = m2 - m1, m3 - m1
    scale = np.maximum(np.abs(a).max(axis=-1), np.abs(c).max(axis=-1))
    scale = np.where(scale > 0, scale, 1.0)
    n1, n2, n3 = names
    x = _unit_or_raise(a, f"coincident markers {n1} and {n2}", shape, offsets, ids,
                       np.where(np.abs(a).max(axis=-1) > 0, scale, 1.0), tol)
    z = _unit_or_raise(np.cross(x, c), f"collinear (or coincident) markers {n1}, {n2}, {n3}",
                       shape, offsets, ids, scale, tol)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=-1)


def arm_frame(shoulder, elbow, wrist, offsets=None, ids=None, tol=1e-9):
    """The local arm frame from shoulder, elbow and wrist positions.

    Parameters
    ----------
    shoulder, elbow, wrist : array_like, shape (..., 3)
        Marker positions ``S``, ``E``, ``W``.
    offsets, ids, tol
        As for :func:`cluster_frame` (naming degenerate trials and frames).

    Returns
    -------
    ndarray, shape (..., 3, 3)
        ``R_arm = [x y z]`` (axes as columns) with

        - ``x = unit(W - E)``, the forearm axis from elbow to wrist,
        - ``z = unit(cross(x, S - E))``, normal to the plane of the arm,
        - ``y = cross(z, x)``, in the arm plane, towards the shoulder side.

        This is :func:`cluster_frame` with ``m1 = E, m2 = W, m3 = S``.

    Raises
    ------
    ValueError
        A straight arm (``S``, ``E``, ``W`` collinear) or coincident markers,
        naming the trial and frame.

    Examples
    --------
    >>> R = arm_frame([0.0, 0.3, 0], [0.0, 0, 0], [0.25, 0, 0])
    >>> R[:, 0], R[:, 2]  # forearm along +x, arm plane normal +z
    (array([1., 0., 0.]), array([0., 0., 1.]))
    """
    return _cluster_frame(elbow, wrist, shoulder, offsets, ids, tol, ("elbow", "wrist", "shoulder"))


def relative_orientation(R_parent, R_child):
    """Orientation of a child segment in its parent's frame, as quaternions.

    Parameters
    ----------
    R_parent, R_child : array_like, shape (..., 3, 3)
        Global rotation matrices (axes as columns), broadcast together.

    Returns
    -------
    ndarray, shape (..., 4)
        ``R_parent^T R_child`` as unit quaternions (scalar last), through
        :func:`orientreg.quaternion.from_matrix`.  Signs are whatever the
        conversion gives; continuity along frames is restored later by
        :func:`orientreg.quaternion.make_continuous`.

    Examples
    --------
    >>> from orientreg import quaternion as oq
    >>> Rp = oq.as_matrix(oq.expmap([0, 0, 0.5]))
    >>> Rc = oq.as_matrix(oq.expmap([0, 0, 0.8]))
    >>> np.round(oq.logmap(relative_orientation(Rp, Rc)), 12)
    array([0. , 0. , 0.3])
    """
    Rp = np.asarray(R_parent, dtype=float)
    Rc = np.asarray(R_child, dtype=float)
    for name, R in (("R_parent", Rp), ("R_child", Rc)):
        if R.ndim < 2 or R.shape[-2:] != (3, 3):
            raise ValueError(f"{name} must have shape (..., 3, 3); got {R.shape}")
    return oq.from_matrix(np.matmul(np.swapaxes(Rp, -1, -2), Rc))


def _check_rotations(R, name, offsets, ids, tol):
    """Raise ValueError at the first matrix that is not a rotation (to ``tol``)."""
    dev = np.abs(np.matmul(np.swapaxes(R, -1, -2), R) - np.eye(3)).max(axis=(-2, -1))
    bad = ~(dev <= tol) | ~(np.linalg.det(R) > 0)
    if np.any(bad):
        i = int(np.flatnonzero(bad.ravel())[0])
        count = int(bad.sum())
        raise ValueError(
            f"{name} is not a rotation matrix (columns not orthonormal to {tol:g}, "
            f"or determinant not +1) at {_where(i, bad.shape, offsets, ids)}"
            + (f" (and {count - 1} more frames)" if count > 1 else "")
        )


def hand_in_arm(shoulder, elbow, wrist, hand, offsets=None, ids=None, tol=1e-9,
                orth_tol=1e-3):
    """The hand's orientation relative to the arm frame (pipeline step 1).

    Parameters
    ----------
    shoulder, elbow, wrist : array_like, shape (..., 3)
        Marker positions.
    hand : array_like, shape (..., 3, 3) or (..., 4)
        The hand's global orientation, as rotation matrices or as quaternions
        (scalar last).
    offsets, ids, tol
        As for :func:`arm_frame`.
    orth_tol : float, default 1e-3
        Hand matrices may deviate from orthonormal by this much (largest
        entry of ``R^T R - I``); they are then orthonormalised by scipy.
        Hand quaternions are normalised.

    Returns
    -------
    ndarray, shape (..., 4)
        ``R_arm^T R_hand`` as unit quaternions.

    Raises
    ------
    ValueError
        A degenerate arm frame (see :func:`arm_frame`); NaN or infinite hand
        values, a zero-norm hand quaternion, or a hand matrix that is not a
        rotation (not orthonormal to ``orth_tol``, or a reflection), naming
        the trial and frame.

    Examples
    --------
    >>> q = hand_in_arm([0.0, 0.3, 0], [0.0, 0, 0], [0.25, 0, 0], [0.0, 0, 0, 1])
    >>> q  # arm frame = global frame here
    array([0., 0., 0., 1.])
    """
    hand = np.asarray(hand, dtype=float)
    lead = hand.shape[:-1] if hand.shape[-1:] == (4,) else hand.shape[:-2]
    bad = ~np.isfinite(hand).reshape(lead + (-1,)).all(axis=-1)
    if np.any(bad):
        raise ValueError(f"hand orientation is NaN or infinite at "
                         f"{_where(int(np.flatnonzero(bad.ravel())[0]), bad.shape, offsets, ids)}")
    if hand.shape[-1:] == (4,):
        zero = ~np.any(hand != 0, axis=-1)  # tiny or huge norms are rescaled, not refused
        if np.any(zero):
            raise ValueError(f"zero-norm hand quaternion at "
                             f"{_where(int(np.flatnonzero(zero.ravel())[0]), zero.shape, offsets, ids)}")
        hand = oq.as_matrix(hand)
    elif hand.ndim < 2 or hand.shape[-2:] != (3, 3):
        raise ValueError(f"hand must have shape (..., 3, 3) or (..., 4); got {hand.shape}")
    else:
        _check_rotations(hand, "hand", offsets, ids, float(orth_tol))
    return relative_orientation(arm_frame(shoulder, elbow, wrist, offsets, ids, tol), hand)


def trim_reach(wrist, offsets, threshold=0.05, ids=None):
    """Trim each trial to the reach, by the wrist's distance to its start and end.

    Parameters
    ----------
    wrist : array_like, shape (n_frames, 3)
        Wrist positions of all trials, concatenated.
    offsets : array_like of int, shape (n_trials + 1,)
        Trial ``k`` holds frames ``offsets[k]:offsets[k+1]``.
    threshold : float, default 0.05
        Fraction of the trial's wrist displacement ``D``, in ``(0, 0.5)``.
    ids : sequence, optional
        Trial ids for error messages.

    Returns
    -------
    keep : ndarray of bool, shape (n_frames,)
        The frames of the reaches.
    new_offsets : ndarray of int, shape (n_trials + 1,)
        Offsets of the trimmed trials (``quat[keep]`` etc. are then ragged
        with these offsets).

    Notes
    -----
    Per trial, ``D = |W_last - W_first|``, ``d0_i = |W_i - W_first|`` and
    ``d1_i = |W_i - W_last|``.  The reach runs from frame
    ``start = (first i with d0_i > threshold D) - 1`` (the last frame still
    near the start) to frame ``end = first i >= start with
    d1_i <= threshold D`` (the first frame near the target), inclusive.
    Every trimmed trial keeps at least 2 frames.

    Raises
    ------
    ValueError
        A trial whose wrist ends where it started (``D = 0``), or a bad
        threshold.

    Examples
    --------
    >>> w = np.array([[0, 0, 0], [0, 0, 0], [0.01, 0, 0], [0.5, 0, 0],
    ...               [0.99, 0, 0], [1.0, 0, 0], [1.0, 0, 0.001]])
    >>> keep, off = trim_reach(w, [0, 7], threshold=0.05)
    >>> keep.astype(int), off
    (array([0, 0, 1, 1, 1, 0, 0]), array([0, 3]))
    """
    w = _points(wrist, "wrist")
    if w.ndim != 2:
        raise ValueError(f"wrist must have shape (n_frames, 3); got {w.shape}")
    if not np.all(np.isfinite(w)):
        raise ValueError("wrist positions contain NaN or infinite values")
    threshold = float(threshold)
    if not 0.0 < threshold < 0.5:
        raise ValueError(f"threshold must lie in (0, 0.5); got {threshold}")
    off = check_offsets(offsets, w.shape[0], min_frames=2)
    n = np.diff(off)
    first = np.repeat(w[off[:-1]], n, axis=0)
    last = np.repeat(w[off[1:] - 1], n, axis=0)
    D = np.sqrt(np.einsum("ij,ij->i", w[off[1:] - 1] - w[off[:-1]], w[off[1:] - 1] - w[off[:-1]]))
    if np.any(D == 0):
        k = int(np.flatnonzero(D == 0)[0])
        raise ValueError(f"trial {_trial_name(ids, k)!r}: the wrist ends where it started; "
                         "cannot trim the reach")
    lim = np.repeat(threshold * D, n)
    d0 = np.sqrt(np.einsum("ij,ij->i", w - first, w - first))
    d1 = np.sqrt(np.einsum("ij,ij->i", w - last, w - last))
    idx = np.arange(w.shape[0])
    big = w.shape[0]
    start = np.minimum.reduceat(np.where(d0 > lim, idx, big), off[:-1]) - 1
    start_f = np.repeat(start, n)
    end = np.minimum.reduceat(np.where((d1 <= lim) & (idx >= start_f), idx, big), off[:-1])
    keep = (idx >= start_f) & (idx <= np.repeat(end, n))
    new_off = np.concatenate([[0], np.cumsum(end - start + 1)]).astype(np.intp)
    return keep, new_off
