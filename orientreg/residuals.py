"""Slerp residuals: each trial's deviation from the slerp between its endpoints.

Holds the vectorised pipeline steps 4-7 of Faraway & Choe (2009, section 3.3)
and the :class:`SlerpResiduals` container that carries their result.
"""

import numpy as np
import pandas as pd

__all__ = ["SlerpResiduals"]


class SlerpResiduals:
    """Slerp-residual curves in the tangent space, one per trial, on a common grid.

    Parameters
    ----------
    tangent : array_like, shape (n_trials, n_points, 3)
        Rotation vectors of the residual ``logmap(r(u_k))``; the first and
        last points are the origin.
    t : array_like, shape (n_points,), optional
        Relative-time grid; default ``k / (n_points - 1)``.
    trials : pandas.DataFrame, optional
        One row per trial, in the order of ``tangent``; its index holds the
        trial ids.  Default: a range index and no columns.
    speed : str, default "given"
        How the slerp was timed (``"empirical"``, ``"average"``, ``"beta"``,
        ``"given"``).
    alpha : array_like, shape (n_trials, n_points), optional
        Each trial's speed profile resampled onto ``t``.

    Attributes
    ----------
    tangent, t, trials, speed, alpha
    n_trials, n_points : int

    Examples
    --------
    >>> sr = SlerpResiduals(np.zeros((2, 5, 3)))
    >>> sr.n_trials, sr.n_points
    (2, 5)
    """

    def __init__(self, tangent, t=None, trials=None, speed="given", alpha=None):
        tangent = np.array(tangent, dtype=float)
        if tangent.ndim != 3 or tangent.shape[2] != 3:
            raise ValueError(
                f"tangent must have shape (n_trials, n_points, 3); got {tangent.shape}"
            )
        n, m, _ = tangent.shape
        if m < 3:
            raise ValueError(f"n_points must be at least 3; got {m}")
        if not np.all(np.isfinite(tangent)):
            bad = np.flatnonzero(~np.isfinite(tangent).all(axis=(1, 2)))
            raise ValueError(f"tangent curves of trials at positions {bad[:10].tolist()} are not finite")
        t = np.linspace(0.0, 1.0, m) if t is None else np.array(t, dtype=float)
        if t.shape != (m,):
            raise ValueError(f"t must have shape ({m},); got {t.shape}")
        if trials is None:
            trials = pd.DataFrame(index=pd.RangeIndex(n, name="trial"))
        elif not isinstance(trials, pd.DataFrame):
            raise ValueError("trials must be a pandas DataFrame with one row per trial")
        if len(trials) != n:
            raise ValueError(f"trials has {len(trials)} rows for {n} curves")
        if alpha is not None:
            alpha = np.array(alpha, dtype=float)
            if alpha.shape != (n, m):
                raise ValueError(f"alpha must have shape ({n}, {m}); got {alpha.shape}")
        self.tangent = tangent
        self.t = t
        self.trials = trials.copy()
        self.speed = speed
        self.alpha = alpha

    @property
    def n_trials(self):
        return self.tangent.shape[0]

    @property
    def n_points(self):
        return self.tangent.shape[1]

    def __len__(self):
        return self.n_trials

    def __repr__(self):
        return (
            f"<SlerpResiduals: {self.n_trials} trials x {self.n_points} points, "
            f"speed={self.speed!r}>"
        )
