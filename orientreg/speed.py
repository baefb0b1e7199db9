"""Speed profiles: the fraction of the total rotation reached at each relative time.

A trial's speed profile ``alpha`` rises from 0 at its first frame to 1 at its
last; Faraway & Choe (2009, section 3.3, step 3) model it with a Beta
distribution function, ``alpha(t) ~ BetaCDF(t; a, b)``, so that the angular
speed is proportional to a Beta density.

Every function here works on **ragged** storage: the frames of all trials one
after another, trial ``k`` in rows ``offsets[k]:offsets[k+1]``, and runs as a
few segment operations over all trials at once (no Python loop over trials
or frames).  Frame ``i`` of a trial of ``N`` frames sits at relative time
``t_i = i / (N - 1)``.
"""

import numpy as np
from scipy import special, stats

__all__ = [
    "BetaSpeedProfile",
    "relative_time",
    "speed_profile",
    "fit_beta",
    "average_profile",
]

#: A trial whose total rotation (radians) is at most this is treated as not
#: rotating: its speed profile is its relative time.
MIN_ROTATION = 1e-12


def _check_offsets(offsets, n_frames, min_frames=2):
    """Validate ragged offsets; return them as an intp array."""
    off = np.asarray(offsets)
    if off.ndim != 1 or off.size < 1 or not np.issubdtype(off.dtype, np.integer):
        raise ValueError("offsets must be a one-dimensional integer array (n_trials + 1,)")
    off = off.astype(np.intp)
    if off[0] != 0 or off[-1] != n_frames:
        raise ValueError(
            f"offsets must start at 0 and end at the number of frames ({n_frames}); "
            f"got {off[0]} .. {off[-1]}"
        )
    lengths = np.diff(off)
    short = np.flatnonzero(lengths < min_frames)
    if short.size:
        raise ValueError(
            f"trials at positions {short[:10].tolist()} have fewer than {min_frames} frames"
        )
    return off


def relative_time(offsets):
    """Relative time ``i / (N - 1)`` of every frame of ragged trials.

    Parameters
    ----------
    offsets : array_like of int, shape (n_trials + 1,)
        Trial ``k`` holds frames ``offsets[k]:offsets[k+1]`` (at least 2).

    Returns
    -------
    ndarray, shape (n_frames,)
        0 at each trial's first frame, 1 at its last.

    Examples
    --------
    >>> relative_time([0, 3, 5])
    array([0. , 0.5, 1. , 0. , 1. ])
    """
    off = np.asarray(offsets)
    off = _check_offsets(off, int(off[-1]) if off.size else 0)
    lengths = np.diff(off)
    idx = np.arange(off[-1]) - np.repeat(off[:-1], lengths)
    return idx / np.repeat(lengths - 1, lengths)


def _segment_cumsum(x, off):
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


def _step_angles(q, off):
    """Quarter rotation angle between successive frames (0 at trial starts).

    ``atan2(|q_i - q_{i-1}|, |q_i + q_{i-1}|)`` after aligning signs: one
    quarter of the angle ``4 atan2(...)`` of :func:`orientreg.quaternion.angle`,
    exact to rounding for small steps.
    """
    p, c = q[:-1], q[1:]
    d = np.einsum("ij,ij->i", p, c)
    p = p * np.where(d < 0, -1.0, 1.0)[:, None]
    dm, dp = c - p, c + p
    s = np.arctan2(
        np.sqrt(np.einsum("ij,ij->i", dm, dm)), np.sqrt(np.einsum("ij,ij->i", dp, dp))
    )
    steps = np.concatenate([[0.0], s])
    steps[off[:-1]] = 0.0
    return steps


def speed_profile(quat, offsets, min_rotation=MIN_ROTATION):
    """Speed profile ``alpha`` of every trial: the fraction of its rotation done so far.

    Parameters
    ----------
    quat : array_like, shape (n_frames, 4)
        Unit quaternions of all trials, concatenated (signs need not be
        continuous: each step uses ``|q_i . q_{i-1}|``).
    offsets : array_like of int, shape (n_trials + 1,)
        Trial ``k`` holds rows ``offsets[k]:offsets[k+1]`` (at least 2 frames).
    min_rotation : float, default 1e-12
        A trial whose total rotation (radians) is at most this does not rotate;
        its profile is its relative time ``i / (N - 1)``.

    Returns
    -------
    ndarray, shape (n_frames,)
        ``alpha_0 = 0``, ``alpha_i = sum_{j <= i} s_j / sum_j s_j``, so the last
        frame of every trial has exactly 1; non-decreasing.

    Notes
    -----
    Faraway & Choe (2009), section 3.3, step 3, with steps
    ``s_i = arccos |q_i . q_{i-1}|``.  Each step is computed as
    ``atan2(|q_i - q_{i-1}|, |q_i + q_{i-1}|)`` after aligning signs, which
    is proportional to the same angle (the constant cancels in ``alpha``) but
    keeps full precision for small steps, where ``arccos`` loses half the
    digits.  The cumulative sums restart at each trial (a segmented cumsum).

    Examples
    --------
    >>> from orientreg import quaternion as oq
    >>> q = oq.expmap([[0, 0, 0.0], [0, 0, 0.1], [0, 0, 0.4], [0, 0, 0.5]])
    >>> speed_profile(q, [0, 4])
    array([0. , 0.2, 0.8, 1. ])
    """
    q = np.asarray(quat, dtype=float)
    if q.ndim != 2 or q.shape[1] != 4:
        raise ValueError(f"quat must have shape (n_frames, 4); got {q.shape}")
    off = _check_offsets(offsets, q.shape[0])
    lengths = np.diff(off)
    steps = _step_angles(q, off)
    local = _segment_cumsum(steps, off)
    total = local[off[1:] - 1]
    still = 4.0 * total <= min_rotation
    with np.errstate(invalid="ignore", divide="ignore"):
        alpha = local / np.repeat(np.where(still, 1.0, total), lengths)
    if np.any(still):
        rel = relative_time(off)
        alpha = np.where(np.repeat(still, lengths), rel, alpha)
    alpha[off[1:] - 1] = 1.0
    return alpha


def _interp_ragged(values, off, n_points):
    """Linear interpolation of ragged per-frame values onto the grid ``k/(n-1)``.

    ``values`` has shape (n_frames, ...); the result (n_trials, n_points, ...).
    Grid positions are computed in integer arithmetic, so a grid point that
    falls on a frame takes that frame's value exactly.
    """
    values = np.asarray(values, dtype=float)
    lengths = np.diff(off)
    k = np.arange(n_points)
    num = k[None, :] * (lengths[:, None] - 1)  # grid position times (n_points - 1)
    j = np.minimum(num // (n_points - 1), lengths[:, None] - 2)
    f = (num - j * (n_points - 1)) / (n_points - 1)
    gi = off[:-1, None] + j
    lo, hi = values[gi], values[gi + 1]
    f = f.reshape(f.shape + (1,) * (values.ndim - 1))
    return lo + f * (hi - lo) if values.ndim == 1 else (1.0 - f) * lo + f * hi


def _check_n_points(n_points):
    if isinstance(n_points, bool) or not isinstance(n_points, (int, np.integer)) or n_points < 3:
        raise ValueError(f"n_points must be an integer >= 3; got {n_points!r}")
    return int(n_points)


def average_profile(alpha, offsets, n_points=50):
    """Mean speed profile over trials on the grid ``u_k = k / (n_points - 1)``.

    Parameters
    ----------
    alpha : array_like, shape (n_frames,)
        Ragged speed profiles (see :func:`speed_profile`).
    offsets : array_like of int, shape (n_trials + 1,)
    n_points : int, default 50

    Returns
    -------
    ndarray, shape (n_points,)
        The average over trials of each profile linearly interpolated in
        relative time; 0 at ``u = 0`` and 1 at ``u = 1``.

    Examples
    --------
    >>> average_profile([0.0, 0.2, 1.0, 0.0, 1.0], [0, 3, 5], n_points=3)
    array([0. , 0.35, 1. ])
    """
    alpha = np.asarray(alpha, dtype=float)
    off = _check_offsets(offsets, alpha.shape[0])
    n_points = _check_n_points(n_points)
    if off.size < 2:
        raise ValueError("average_profile needs at least one trial")
    return _interp_ragged(alpha, off, n_points).mean(axis=0)


def _moments(alpha, rel, off):
    """Mean and variance of the speed distribution over relative time.

    The increments ``alpha_i - alpha_{i-1}`` are the probability mass of the
    interval between frames ``i-1`` and ``i``, placed at its midpoint.
    """
    d_alpha = np.diff(alpha)
    mid = 0.5 * (rel[1:] + rel[:-1])
    starts = off[:-1]
    # drop the differences that straddle two trials (index off[k] - 1)
    keep = np.ones(d_alpha.shape[0], dtype=bool)
    keep[starts[1:] - 1] = False
    seg = np.concatenate([[0], np.cumsum(np.diff(off) - 1)])
    w, m = d_alpha[keep], mid[keep]
    mu = np.add.reduceat(w * m, seg[:-1])
    m2 = np.add.reduceat(w * m * m, seg[:-1])
    return mu, m2 - mu * mu


def _beta_from_moments(mu, var, eps=1e-9):
    """Beta shapes with the given mean and variance, clipped to valid values."""
    mu = np.clip(mu, eps, 1.0 - eps)
    var = np.clip(var, 1e-12, mu * (1.0 - mu) * (1.0 - eps))
    c = mu * (1.0 - mu) / var - 1.0
    return mu * c, (1.0 - mu) * c


def fit_beta(alpha, offsets, n_iter=8, bounds=(1e-3, 1e4)):
    """Per-trial Beta fit of the speed profile, ``alpha(t) ~ BetaCDF(t; a, b)``.

    Parameters
    ----------
    alpha : array_like, shape (n_frames,)
        Ragged speed profiles (0 at each trial's first frame, 1 at its last).
    offsets : array_like of int, shape (n_trials + 1,)
    n_iter : int, default 8
        Number of discretisation-correction steps (see Notes); the work is
        ``n_iter`` vectorised Beta-CDF evaluations over all frames, fixed in
        advance.
    bounds : (float, float), default (1e-3, 1e4)
        The fitted ``a`` and ``b`` are clipped to this range.

    Returns
    -------
    a, b : ndarray, shape (n_trials,)
        Positive shape parameters.

    Notes
    -----
    The estimator is **moment matching on the increments**: the increments
    ``alpha_i - alpha_{i-1}`` are the fraction of the rotation done between
    frames ``i-1`` and ``i``, i.e. a speed distribution over relative time,
    and ``(a, b)`` is chosen so that the Beta distribution has the same mean
    and variance.  Why: it is closed form and needs only segment sums, so it
    is vectorised over all trials with bounded work, never fails to converge,
    emits no warnings and always gives ``a, b > 0``; the matched Beta
    reproduces the two features of a profile that matter for timing a
    prediction (when the rotation happens, and how concentrated it is).

    Mass placed at interval midpoints biases the moments by the frame
    spacing; ``n_iter`` fixed-point steps remove that bias: the Beta
    parameters are moved until the *same discretisation* of the fitted Beta
    CDF (evaluated at the trial's own frames) has the observed moments.  On
    a noiseless Beta profile this recovers ``(a, b)`` to ~1e-6 for shapes
    in ``[0.5, 20]`` with 30 or more frames.

    Examples
    --------
    >>> from scipy.special import betainc
    >>> t = np.linspace(0, 1, 40)
    >>> alpha = np.concatenate([betainc(2.0, 3.0, t), betainc(1.5, 1.5, t)])
    >>> a, b = fit_beta(alpha, [0, 40, 80])
    >>> np.round(a, 4), np.round(b, 4)
    (array([2. , 1.5]), array([3. , 1.5]))
    """
    alpha = np.asarray(alpha, dtype=float)
    if alpha.ndim != 1:
        raise ValueError(f"alpha must have shape (n_frames,); got {alpha.shape}")
    if not np.all(np.isfinite(alpha)):
        raise ValueError("alpha contains NaN or infinite values")
    off = _check_offsets(offsets, alpha.shape[0])
    lo, hi = bounds
    rel = relative_time(off)
    lengths = np.diff(off)
    mu_obs, var_obs = _moments(alpha, rel, off)
    a, b = _beta_from_moments(mu_obs, var_obs)
    a, b = np.clip(a, lo, hi), np.clip(b, lo, hi)
    for _ in range(int(n_iter)):  # fixed number of vectorised steps
        cdf = special.betainc(np.repeat(a, lengths), np.repeat(b, lengths), rel)
        cdf[off[1:] - 1] = 1.0
        mu_d, var_d = _moments(cdf, rel, off)
        s = a + b
        mu_c, var_c = a / s, a * b / (s * s * (s + 1.0))
        a, b = _beta_from_moments(mu_obs + mu_c - mu_d, var_obs * var_c / var_d)
        a, b = np.clip(a, lo, hi), np.clip(b, lo, hi)
    return a, b


class BetaSpeedProfile:
    """A Beta speed profile ``alpha(t) = I_t(a, b)`` on relative time ``[0, 1]``.

    Parameters
    ----------
    a, b : float
        Positive shape parameters of the Beta distribution.

    Examples
    --------
    >>> prof = BetaSpeedProfile(2.0, 2.0)
    >>> prof.alpha([0.0, 0.5, 1.0])
    array([0. , 0.5, 1. ])
    >>> float(prof.density(0.5))  # peak speed, in units of the mean speed
    1.5
    """

    def __init__(self, a, b):
        a = float(a)
        b = float(b)
        if not (np.isfinite(a) and np.isfinite(b) and a > 0 and b > 0):
            raise ValueError(f"Beta parameters must be finite and positive; got a={a}, b={b}")
        self.a = a
        self.b = b

    def alpha(self, t):
        """Fraction of the rotation done at relative time ``t`` (the Beta CDF)."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, 1.0)
        return special.betainc(self.a, self.b, t)

    def density(self, t):
        """Angular speed at ``t`` relative to the mean speed (the Beta density)."""
        return stats.beta.pdf(np.asarray(t, dtype=float), self.a, self.b)

    def __repr__(self):
        return f"BetaSpeedProfile(a={self.a:.4g}, b={self.b:.4g})"
