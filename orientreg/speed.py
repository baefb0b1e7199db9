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

import warnings

import numpy as np
from scipy import special, stats

from orientreg import _quat
from orientreg._pipeline import MIN_ROTATION, profile_block  # noqa: F401 (MIN_ROTATION: re-exported)
from orientreg._ragged import check_offsets, interp_ragged, offsets_from_counts, take
from orientreg._validation import check_n_points, first_ids

__all__ = [
    "BetaFitWarning",
    "BetaSpeedProfile",
    "relative_time",
    "speed_profile",
    "fit_beta",
    "average_profile",
]


#: Largest difference, at any frame, between a trial's speed profile and the
#: Beta CDF fitted by moment matching, above which :func:`fit_beta` refits that
#: trial by least squares on the CDF (the synthetic grasp study stays below
#: 0.13 everywhere).
MAX_CDF_ERROR = 0.15


class BetaFitWarning(UserWarning):
    """The moment-matched Beta fit of some trials was poor and was replaced.

    :func:`fit_beta` emits it naming the trials (by position) whose moment fit
    missed the speed profile by more than ``max_cdf_error`` at some frame and
    whose least-squares fit of the CDF was within that threshold and at most
    half as far off.

    Examples
    --------
    >>> issubclass(BetaFitWarning, UserWarning)
    True
    """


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
    off = check_offsets(off, int(off[-1]) if off.size else 0)
    lengths = np.diff(off)
    idx = np.arange(off[-1]) - np.repeat(off[:-1], lengths)
    return idx / np.repeat(lengths - 1, lengths)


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
    ``s_i = arccos |q_i . q_{i-1}|`` (half the rotation angle; the factor
    cancels in ``alpha``).  Each step is the rotation angle of
    :func:`orientreg.quaternion.angle`, ``4 atan2(|q_i - q_{i-1}|,
    |q_i + q_{i-1}|)`` after aligning signs, which keeps full precision for
    small steps, where ``arccos`` loses half the digits.  The cumulative sums
    restart at each trial (a segmented cumsum).

    Examples
    --------
    >>> from orientreg import quaternion as oq
    >>> q = oq.expmap([[0, 0, 0.0], [0, 0, 0.1], [0, 0, 0.4], [0, 0, 0.5]])
    >>> speed_profile(q, [0, 4])
    array([0. , 0.2, 0.8, 1. ])
    """
    q = _quat.as_quat(quat, "quat", ragged=True)
    off = check_offsets(offsets, q.shape[0])
    return profile_block(q, off, min_rotation)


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
    off = check_offsets(offsets, alpha.shape[0])
    n_points = check_n_points(n_points)
    if off.size < 2:
        raise ValueError("average_profile needs at least one trial")
    return interp_ragged(alpha, off, n_points).mean(axis=0)


def _moments(alpha, rel, off):
    """Mean and variance of the speed distribution over relative time.

    The increments ``alpha_i - alpha_{i-1}`` are the probability mass of the
    interval between frames ``i-1`` and ``i``, placed at its midpoint.
    """
    w = np.diff(alpha)
    m = rel[1:] + rel[:-1]
    m *= 0.5
    w[off[1:-1] - 1] = 0.0  # differences that straddle two trials
    wm = w * m
    mu = np.add.reduceat(wm, off[:-1])
    wm *= m
    m2 = np.add.reduceat(wm, off[:-1])
    return mu, m2 - mu * mu


def _beta_from_moments(mu, var, eps=1e-9):
    """Beta shapes with the given mean and variance, clipped to valid values."""
    mu = np.clip(mu, eps, 1.0 - eps)
    var = np.clip(var, 1e-12 * mu * (1.0 - mu), mu * (1.0 - mu) * (1.0 - eps))
    c = mu * (1.0 - mu) / var - 1.0
    return mu * c, (1.0 - mu) * c


def _clip_shapes(a, b, lo, hi):
    """Clip the concentration ``a + b`` to ``[2 lo, hi]`` keeping the mean ``a / (a + b)``.

    The mean is then kept inside ``[lo / s, 1 - lo / s]`` so that ``a, b >= lo``;
    clipping ``a`` and ``b`` separately would move the mean (a profile with all
    its rotation in the last interval became a symmetric Beta(1e4, 1e4)).
    """
    s = np.clip(a + b, 2.0 * lo, hi)
    mu = np.clip(a / (a + b), lo / s, 1.0 - lo / s)
    return mu * s, (1.0 - mu) * s


def _cdf_error(a, b, alpha, rel, off):
    """Largest absolute difference, per trial, between ``alpha`` and ``I_t(a, b)``."""
    n = np.diff(off)
    err = np.abs(special.betainc(np.repeat(a, n), np.repeat(b, n), rel) - alpha)
    return np.maximum.reduceat(err, off[:-1])


def _fit_beta_lsq(alpha, rel, off, a0, b0, lo, hi, n_iter=60, step=1e-5):
    """Least squares of the Beta CDF on the frames, vectorised over trials.

    Minimises ``sum_i (I_{t_i}(a, b) - alpha_i)^2`` per trial over
    ``(log a, log b)`` by Levenberg-Marquardt with a central-difference
    Jacobian (scipy gives no derivative of ``betainc`` in its shape
    parameters), a fixed number of vectorised steps, from two starts (the
    given ``(a0, b0)`` and ``(1, 1)``); the better end point is returned, with
    ``a, b >= lo`` and ``a + b <= hi``.
    """
    n_tr = off.size - 1
    n = np.diff(off)
    # two starts, stacked as 2 n_tr problems sharing the data
    big_off = np.concatenate([off[:-1], off[:-1] + off[-1], [2 * off[-1]]]).astype(np.intp)
    big_n = np.concatenate([n, n])
    t = np.concatenate([rel, rel])
    y = np.concatenate([alpha, alpha])
    la = np.log(np.concatenate([a0, np.ones(n_tr)]))
    lb = np.log(np.concatenate([b0, np.ones(n_tr)]))

    def cdf(la_, lb_):
        return special.betainc(np.repeat(np.exp(la_), big_n), np.repeat(np.exp(lb_), big_n), t)

    def sse(r):
        return np.add.reduceat(r * r, big_off[:-1])

    def project(la_, lb_):
        a_, b_ = _clip_shapes(np.exp(la_), np.exp(lb_), lo, hi)
        return np.log(a_), np.log(b_)

    la, lb = project(la, lb)
    r = cdf(la, lb) - y
    f = sse(r)
    lam = np.full(la.shape, 1e-3)
    for _ in range(int(n_iter)):
        ja = (cdf(la + step, lb) - cdf(la - step, lb)) / (2 * step)
        jb = (cdf(la, lb + step) - cdf(la, lb - step)) / (2 * step)
        s_aa = np.add.reduceat(ja * ja, big_off[:-1])
        s_ab = np.add.reduceat(ja * jb, big_off[:-1])
        s_bb = np.add.reduceat(jb * jb, big_off[:-1])
        g_a = np.add.reduceat(ja * r, big_off[:-1])
        g_b = np.add.reduceat(jb * r, big_off[:-1])
        m_aa = s_aa * (1.0 + lam) + 1e-12
        m_bb = s_bb * (1.0 + lam) + 1e-12
        det = m_aa * m_bb - s_ab * s_ab
        da = -(m_bb * g_a - s_ab * g_b) / det
        db = -(m_aa * g_b - s_ab * g_a) / det
        # a step of more than a factor e in a shape is cut back to it
        big = np.maximum(1.0, np.maximum(np.abs(da), np.abs(db)))
        la_new, lb_new = project(la + da / big, lb + db / big)
        r_new = cdf(la_new, lb_new) - y
        f_new = sse(r_new)
        ok = np.isfinite(f_new) & (f_new < f)
        la, lb = np.where(ok, la_new, la), np.where(ok, lb_new, lb)
        r = np.where(np.repeat(ok, big_n), r_new, r)
        f = np.where(ok, f_new, f)
        lam = np.where(ok, lam / 3.0, lam * 4.0)
    first = f[:n_tr] <= f[n_tr:]
    a = np.exp(np.where(first, la[:n_tr], la[n_tr:]))
    b = np.exp(np.where(first, lb[:n_tr], lb[n_tr:]))
    return a, b


#: Frames at each end of a trial where the discretised Beta moments are
#: computed exactly; trials shorter than ``_EXACT_BELOW`` frames are done
#: exactly throughout.
_END_FRAMES = 4
_EXACT_BELOW = 20


def _disc_moments_exact(a, b, n_frames):
    """Moments of the frame-discretised Beta(a, b) (mass at interval midpoints)."""
    off = offsets_from_counts(n_frames)
    rel = relative_time(off)
    cdf = special.betainc(np.repeat(a, n_frames), np.repeat(b, n_frames), rel)
    cdf[off[1:] - 1] = 1.0
    return _moments(cdf, rel, off)


def _disc_moments_ends(a, b, n_frames, k=_END_FRAMES):
    """The same moments from the ``k`` end intervals and an Euler-Maclaurin interior.

    Exact Beta-CDF values on the first and last ``k`` intervals (the tail
    through ``I_x(b, a)`` for precision near 1), the continuous partial
    moments ``E[T; T <= x0]``, ``E[T^2; T <= x0]`` (and their tail
    counterparts) from ``I_x(a + 1, b)`` and ``I_x(a + 2, b)``, and on the
    interior ``[x0, x1]``, where the density is smooth, the midpoint-rule
    bias to order ``h^4``:
    ``mean: -h^2/12 [f] + h^4/720 [f'']``,
    ``second moment: h^2/12 mass - h^2/6 [t f] + h^4/120 [f'] + h^4/360 [t f'']``
    with ``[g] = g(x1) - g(x0)``.  Error below 1e-4 of the standard deviation
    for 20 frames or more.
    """
    h = 1.0 / (n_frames - 1.0)
    j = np.arange(1, k + 1)
    x = j[None, :] * h[:, None]  # distances from either end, (n, k)
    A, B = a[:, None], b[:, None]
    head = special.betainc(A, B, x)  # P(T <= j h)
    tail = special.betainc(B, A, x)  # P(T > 1 - j h)
    mid = (j - 0.5)[None, :] * h[:, None]
    dh = np.diff(head, axis=1, prepend=0.0)
    dt = np.diff(tail, axis=1, prepend=0.0)
    s = a + b
    mu_c = a / s
    m2_c = mu_c * (a + 1.0) / (s + 1.0)
    x0 = k * h
    x1 = 1.0 - x0
    g1_head = mu_c * special.betainc(a + 1.0, b, x0)
    g2_head = m2_c * special.betainc(a + 2.0, b, x0)
    g1_tail = mu_c * special.betainc(b, a + 1.0, x0)
    g2_tail = m2_c * special.betainc(b, a + 2.0, x0)
    d1 = (dh * mid).sum(1) - g1_head + (dt * (1.0 - mid)).sum(1) - g1_tail
    d2 = (dh * mid * mid).sum(1) - g2_head + (dt * (1.0 - mid) ** 2).sum(1) - g2_tail
    mass = 1.0 - head[:, -1] - tail[:, -1]
    lb = special.betaln(a, b)

    def derivs(t):
        f = np.exp((a - 1.0) * np.log(t) + (b - 1.0) * np.log1p(-t) - lb)
        u = (a - 1.0) / t - (b - 1.0) / (1.0 - t)
        f1 = f * u
        f2 = f * (u * u - (a - 1.0) / (t * t) - (b - 1.0) / (1.0 - t) ** 2)
        return f, f1, f2

    f_0, f1_0, f2_0 = derivs(x0)
    f_1, f1_1, f2_1 = derivs(x1)
    h2, h4 = h * h, h ** 4
    d1 += -h2 / 12.0 * (f_1 - f_0) + h4 / 720.0 * (f2_1 - f2_0)
    d2 += (h2 / 12.0 * mass - h2 / 6.0 * (x1 * f_1 - x0 * f_0)
           + h4 / 120.0 * (f1_1 - f1_0) + h4 / 360.0 * (x1 * f2_1 - x0 * f2_0))
    mu_d = mu_c + d1
    return mu_d, m2_c + d2 - mu_d * mu_d


def _disc_moments(a, b, n_frames):
    """Mean and variance of Beta(a, b) discretised on each trial's frames."""
    short = n_frames < _EXACT_BELOW
    if not short.any():
        return _disc_moments_ends(a, b, n_frames)
    if short.all():
        return _disc_moments_exact(a, b, n_frames)
    mu, var = np.empty_like(a), np.empty_like(a)
    mu[short], var[short] = _disc_moments_exact(a[short], b[short], n_frames[short])
    long_ = ~short
    mu[long_], var[long_] = _disc_moments_ends(a[long_], b[long_], n_frames[long_])
    return mu, var


def fit_beta(alpha, offsets, n_iter=20, tol=1e-6, bounds=(1e-3, 1e4), max_cdf_error=MAX_CDF_ERROR):
    """Per-trial Beta fit of the speed profile, ``alpha(t) ~ BetaCDF(t; a, b)``.

    Parameters
    ----------
    alpha : array_like, shape (n_frames,)
        Ragged speed profiles, non-decreasing from 0 at each trial's first
        frame to 1 at its last (as from :func:`speed_profile`); frame ``i``
        of ``N`` at relative time ``i / (N - 1)``.
    offsets : array_like of int, shape (n_trials + 1,)
    n_iter : int, default 20
        At most this many discretisation-correction steps (see Notes), each
        one vectorised Beta-CDF evaluation over the frames of the trials not
        yet converged: the work is bounded in advance.
    tol : float, default 1e-6
        A trial stops once a step changes ``log a`` and ``log b`` by less
        (its remaining error is then of that order or smaller).
    bounds : (float, float), default (1e-3, 1e4)
        ``(low, high)``: the fitted ``a`` and ``b`` are at least ``low`` and
        their sum, the concentration, at most ``high``.  The concentration is
        what is clipped, keeping the mean ``a / (a + b)`` (clipping ``a`` and
        ``b`` separately would move it).
    max_cdf_error : float or None, default 0.15
        A trial whose moment fit differs from its profile by more than this at
        some frame (``max_i |I_{t_i}(a, b) - alpha_i|``) is refitted by least
        squares on the CDF; the refit is kept where its error is within the
        threshold and at most half the moment fit's, with a
        :class:`BetaFitWarning` naming those trials (a profile that no Beta
        CDF follows well keeps its moment fit, which matches its mean and
        variance).  ``None`` skips the check.

    Returns
    -------
    a, b : ndarray, shape (n_trials,)
        Positive shape parameters.

    Notes
    -----
    The estimator is **moment matching on the increments**: the increment
    ``alpha_i - alpha_{i-1}`` is the fraction of the trial's rotation done
    between frames ``i-1`` and ``i``, so the increments form a distribution
    of the rotation over relative time, and ``(a, b)`` is chosen so that the
    Beta distribution has the same mean and variance,
    ``a = mu c, b = (1 - mu) c, c = mu (1 - mu) / var - 1``.

    Why this estimator: it has a closed form that needs only segment sums, so
    it runs vectorised over all trials with bounded work, cannot fail to
    converge, emits no warnings and always gives ``a, b > 0`` (the variance of
    a distribution on ``(0, 1)`` is below ``mu (1 - mu)``); and the matched
    Beta reproduces the two features of a profile that matter for timing a
    prediction: *when* the rotation happens (the mean) and how concentrated
    it is (the variance).  A least-squares fit of the CDF would need an
    iterative optimiser per trial with no such guarantees.

    Placing each increment at its interval's midpoint biases the moments by
    the frame spacing ``h = 1 / (N - 1)``.  The starting value uses
    Sheppard's correction (``var - h^2 / 12``); the correction steps then
    remove the bias: they move ``(a, b)`` until the *same discretisation* of
    the fitted Beta CDF, on the trial's own frames, has the observed moments
    (``mu <- mu_obs + mu(a, b) - mu_disc(a, b)``,
    ``var <- var_obs var(a, b) / var_disc(a, b)``, a fixed-point iteration
    that converges linearly, fast when the frames resolve the profile;
    typically two or three steps).  The discretised moments are computed
    exactly from Beta CDFs on the 4 intervals at each end, where a density
    with ``a < 2`` or ``b < 2`` is not smooth, and by the Euler-Maclaurin
    expansion of the midpoint rule to order ``h^4`` in between (trials of
    fewer than 20 frames: exactly, from every frame), so a step costs about
    12 incomplete-beta evaluations per trial whatever its length.

    **Short and degenerate trials.**  With few frames the moment iteration
    can converge to a fit that misses the profile (a noiseless Beta(18, 18)
    on 4 frames came out as Beta(2.29, 2.29), 0.23 off at ``t = 1/3``); such
    trials (CDF error above ``max_cdf_error``) are refitted by
    Levenberg-Marquardt on ``sum_i (I_{t_i}(a, b) - alpha_i)^2`` over
    ``(log a, log b)``, vectorised over those trials (60 steps, two starts).
    The default threshold, 0.15, is above the largest moment-fit error of the
    synthetic grasp study (0.125; median 0.04), so realistic profiles keep
    the moment fit.

    On noiseless Beta profiles the fit recovers ``(a, b)`` to about 1e-5
    (relative) for shapes in ``[0.5, 20]`` with 30 frames or more; with very
    few frames, extreme shapes (most of the rotation inside the first
    interval) are not resolved by the data and the fit is only indicative.
    On noisy profiles the iteration stays within ``bounds`` and stops after
    ``n_iter`` steps at the latest.

    Examples
    --------
    >>> from scipy.special import betainc
    >>> t = np.linspace(0, 1, 40)
    >>> alpha = np.concatenate([betainc(2.0, 3.0, t), betainc(1.5, 1.5, t)])
    >>> a, b = fit_beta(alpha, [0, 40, 80])
    >>> np.round(a, 6), np.round(b, 6)
    (array([2. , 1.5]), array([3. , 1.5]))
    """
    alpha = np.asarray(alpha, dtype=float)
    if alpha.ndim != 1:
        raise ValueError(f"alpha must have shape (n_frames,); got {alpha.shape}")
    off = check_offsets(offsets, alpha.shape[0])
    if not np.all(np.isfinite(alpha)):
        bad = np.unique(np.searchsorted(off, np.flatnonzero(~np.isfinite(alpha)), side="right") - 1)
        raise ValueError(f"alpha has NaN or infinite values in trials at positions {first_ids(bad)}")
    d = np.diff(alpha)
    d[off[1:-1] - 1] = 0.0  # differences across two trials
    if np.any(d < -1e-12):
        bad = np.unique(np.searchsorted(off, np.flatnonzero(d < -1e-12), side="right") - 1)
        raise ValueError(f"alpha decreases within trials at positions {first_ids(bad)}")
    lo, hi = float(bounds[0]), float(bounds[1])
    if not 0 < lo < hi:
        raise ValueError(f"bounds must satisfy 0 < low < high; got {bounds}")
    rel = relative_time(off)
    mu_obs, var_obs = _moments(alpha, rel, off)
    h = 1.0 / (np.diff(off) - 1.0)
    a, b = _beta_from_moments(mu_obs, var_obs - h * h / 12.0)  # Sheppard's correction
    a, b = _clip_shapes(a, b, lo, hi)
    lengths = np.diff(off)
    active = np.arange(off.size - 1)
    with np.errstate(over="ignore", under="ignore", divide="ignore", invalid="ignore"):
        for _ in range(int(n_iter)):  # a fixed bound of vectorised steps
            if active.size == 0:
                break
            aa, bb = a[active], b[active]
            mu_d, var_d = _disc_moments(aa, bb, lengths[active])
            s = aa + bb
            mu_c, var_c = aa / s, aa * bb / (s * s * (s + 1.0))
            ratio = np.where(var_d > 0, var_c / var_d, 1.0)
            a_new, b_new = _beta_from_moments(
                mu_obs[active] + mu_c - mu_d, var_obs[active] * ratio
            )
            a_new, b_new = _clip_shapes(a_new, b_new, lo, hi)
            change = np.maximum(np.abs(np.log(a_new / aa)), np.abs(np.log(b_new / bb)))
            good = np.isfinite(a_new) & np.isfinite(b_new)
            a[active] = np.where(good, a_new, aa)
            b[active] = np.where(good, b_new, bb)
            active = active[good & (change > tol)]
        if max_cdf_error is not None and a.size:
            a, b = _refit_poor(a, b, alpha, rel, off, lo, hi, float(max_cdf_error))
    return a, b


def _refit_poor(a, b, alpha, rel, off, lo, hi, max_cdf_error):
    """Replace moment fits whose CDF error exceeds the threshold by the least-squares fit."""
    err = _cdf_error(a, b, alpha, rel, off)
    poor = np.flatnonzero(err > max_cdf_error)
    if poor.size == 0:
        return a, b
    sub_off, rows = take(off, poor)
    a2, b2 = _fit_beta_lsq(alpha[rows], rel[rows], sub_off, a[poor], b[poor], lo, hi)
    err2 = _cdf_error(a2, b2, alpha[rows], rel[rows], sub_off)
    # kept where a Beta CDF follows the profile (within the threshold) and does so
    # clearly better than the moment fit (half its error or less): a profile that
    # is no Beta shape keeps the moment fit, which matches its mean and variance
    better = (err2 <= max_cdf_error) & (err2 <= 0.5 * err[poor])
    if not better.any():
        return a, b
    a, b = a.copy(), b.copy()
    fixed = poor[better]
    a[fixed], b[fixed] = a2[better], b2[better]
    shown = fixed[:10].tolist()
    more = f" and {fixed.size - 10} more" if fixed.size > 10 else ""
    warnings.warn(
        f"fit_beta: the moment fit missed the speed profile by more than "
        f"{max_cdf_error:g} (largest CDF difference at a frame) in trials at "
        f"positions {shown}{more}; refitted by least squares on the CDF "
        f"(largest difference now {np.round(err2[better][:10], 3).tolist()})",
        BetaFitWarning,
        stacklevel=3,
    )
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
        """Fraction of the rotation done at relative time ``t`` (the Beta CDF).

        Parameters
        ----------
        t : array_like
            Relative times; values outside ``[0, 1]`` are clipped to it.

        Returns
        -------
        ndarray
            ``I_t(a, b)``, rising from 0 at ``t = 0`` to 1 at ``t = 1``.

        Examples
        --------
        >>> BetaSpeedProfile(1.0, 1.0).alpha([0.25, 0.5])  # uniform speed
        array([0.25, 0.5 ])
        """
        t = np.clip(np.asarray(t, dtype=float), 0.0, 1.0)
        return special.betainc(self.a, self.b, t)

    def density(self, t):
        """Angular speed at ``t`` relative to the mean speed (the Beta density).

        Parameters
        ----------
        t : array_like
            Relative times in ``[0, 1]`` (the density is 0 outside).

        Returns
        -------
        ndarray
            ``t^(a-1) (1-t)^(b-1) / B(a, b)``; it integrates to 1 over ``[0, 1]``.

        Examples
        --------
        >>> BetaSpeedProfile(2.0, 1.0).density([0.0, 0.5, 1.0])
        array([0., 1., 2.])
        """
        return stats.beta.pdf(np.asarray(t, dtype=float), self.a, self.b)

    def __repr__(self):
        return f"BetaSpeedProfile(a={self.a:.4g}, b={self.b:.4g})"
