"""Figures for orientation trajectories, slerp residuals and their models.

Every function returns the :class:`matplotlib.figure.Figure` it drew on, so
that a notebook shows it and a script can ``savefig`` it.  matplotlib is an
optional dependency (the ``plot`` extra, ``pip install "orientreg[plot]"``),
imported only when a function here is called.

The functions take plain arrays as well as the package's containers:

- :func:`plot_residuals`: slerp-residual curves in the tangent space, seen
  along the three coordinate axes on a common scale (Faraway & Choe 2009,
  Figs. 5 and 6);
- :func:`plot_control_points`: Bezier control points in the same three views,
  coloured by a factor, with each level's mean curve;
- :func:`plot_speed_profiles`: speed profiles ``alpha(t)`` and angular speeds
  with their Beta fits;
- :func:`plot_prediction`: a predicted trajectory with the bands of simulated
  ones: rotation from the start and angle from the slerp over relative time;
- :func:`plot_band`: a :class:`~orientreg.bands.PredictionBand` (pointwise or
  simultaneous) per tangent coordinate over relative time, optionally with
  curves to compare and the orientation cone;
- :func:`animate`: one or several trajectories as rotating body frames, one
  animation frame per time step, written as GIF (Pillow) or MP4 (ffmpeg).
- :func:`plot_curve_test`, :func:`plot_curve_posthoc`, :func:`plot_contrast_curve`:
  what the ``plot`` methods of :mod:`orientreg.curvetest` and
  :mod:`orientreg.contrast` draw;
- :func:`import_pyplot` and :func:`create_axes`: the one import of matplotlib
  (an ImportError naming the extra) and the axes of a plot method's
  ``ax=None`` argument, which the plot methods of other modules use too.

Tangent coordinates are rotation vectors in radians (see
:mod:`orientreg.quaternion`), so the axes of the three views read directly as
radians of rotation about the arm frame's x, y and z axes.
"""

import numpy as np
import pandas as pd

from orientreg import quaternion as oq
from orientreg.bezier import bernstein, fit_bezier
from orientreg.speed import BetaSpeedProfile

__all__ = [
    "plot_residuals",
    "plot_control_points",
    "plot_speed_profiles",
    "plot_prediction",
    "plot_band",
    "animate",
    "plot_curve_test",
    "plot_curve_posthoc",
    "plot_contrast_curve",
    "create_axes",
    "import_pyplot",
]

#: The three orthogonal views: (horizontal, vertical) coordinate and title.
VIEWS = ((0, 1, "view along z"), (0, 2, "view along y"), (1, 2, "view along x"))
_AXIS = "xyz"


def import_pyplot():
    """matplotlib.pyplot, or an ImportError that says how to install it.

    The one import of matplotlib in orientreg: the figures of every module
    (the plot methods of :mod:`orientreg.curvetest`, :mod:`orientreg.contrast`
    and the report's figures) start here.

    Returns
    -------
    module
        ``matplotlib.pyplot``.

    Raises
    ------
    ImportError
        If matplotlib is not installed, naming the ``plot`` extra.

    Examples
    --------
    >>> import_pyplot().__name__  # needs matplotlib
    'matplotlib.pyplot'
    """
    try:
        import matplotlib.pyplot as plt
    except ImportError as err:
        raise ImportError(
            "orientreg.plotting needs matplotlib, which is not installed; "
            'install the plot extra: pip install "orientreg[plot]"'
        ) from err
    return plt


def create_axes(ax, n, figsize):
    """``n`` axes side by side: new ones on a new figure, or the caller's.

    As statsmodels' ``graphics.utils.create_mpl_ax``: the plot methods take
    ``ax=None`` (a new figure) or the axes to draw on.

    Parameters
    ----------
    ax : matplotlib.axes.Axes, sequence of Axes, or None
        The caller's ``n`` axes, or None for a new figure of ``n`` axes in a
        row.
    n : int
        The number of axes wanted.
    figsize : tuple of float
        Size (inches) of a new figure.

    Returns
    -------
    fig : matplotlib.figure.Figure
    axes : list of matplotlib.axes.Axes

    Raises
    ------
    ValueError
        If ``ax`` does not hold ``n`` axes.

    Examples
    --------
    >>> fig, axes = create_axes(None, 3, (9, 3))  # needs matplotlib
    >>> len(axes), axes[0].figure is fig
    (3, True)
    >>> import_pyplot().close(fig)
    """
    plt = import_pyplot()
    if ax is None:
        fig = plt.figure(figsize=figsize, layout="constrained")
        return fig, list(np.atleast_1d(fig.subplots(1, n)))
    axes = list(np.ravel(ax)) if np.iterable(ax) else [ax]
    if len(axes) != n:
        raise ValueError(f"ax must be a sequence of {n} matplotlib Axes; got {len(axes)}")
    return axes[0].figure, axes


def _curves_to_plot(data, name="residuals"):
    """Tangent curves (n, m, 3), grid (m,) and trials table (or None) of ``data``."""
    if hasattr(data, "tangent"):
        tangent = np.asarray(data.tangent, dtype=float)
        return tangent, np.asarray(data.t, dtype=float), getattr(data, "trials", None)
    tangent = np.asarray(data, dtype=float)
    if tangent.ndim == 2:
        tangent = tangent[None]
    if tangent.ndim != 3 or tangent.shape[-1] != 3:
        raise ValueError(
            f"{name} must be a SlerpResiduals or an array of shape (n_trials, n_points, 3); "
            f"got shape {tangent.shape}"
        )
    if not np.all(np.isfinite(tangent)):
        raise ValueError(f"{name} contains NaN or infinite values")
    return tangent, np.linspace(0.0, 1.0, tangent.shape[1]), None


def _labels(by, trials, n):
    """Per-curve labels from a column name of ``trials`` or an array of length ``n``."""
    if by is None:
        return None
    if isinstance(by, str):
        if trials is None or by not in trials.columns:
            have = [] if trials is None else list(trials.columns)
            raise ValueError(f"by={by!r} is not a column of the trials table; columns: {have}")
        labels = trials[by].to_numpy()
    else:
        labels = np.asarray(by)
    if labels.shape != (n,):
        raise ValueError(f"by must give one label per curve ({n}); got shape {labels.shape}")
    return labels


def _palette(n):
    plt = import_pyplot()
    cmap = plt.get_cmap("tab10" if n <= 10 else "tab20" if n <= 20 else "turbo")
    if n <= 20:
        return [cmap(i) for i in range(n)]
    return [cmap(x) for x in np.linspace(0.05, 0.95, n)]


def _levels(labels):
    """Levels of ``labels`` in sorted order (order of appearance if unsortable)."""
    cat = pd.Categorical(labels)
    return list(cat.categories), cat.codes


def _equiscale(axes, points, origin=True):
    """Same limits, centred on the origin, and equal aspect on every view."""
    lim = float(np.max(np.abs(points))) if points.size else 0.0
    lim = 1.08 * lim if lim > 0 else 1.0
    for ax, (i, j, title) in zip(axes, VIEWS):
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel(f"{_AXIS[i]} (rad)")
        ax.set_ylabel(f"{_AXIS[j]} (rad)")
        ax.set_title(title)
        if origin:
            ax.axhline(0.0, color="0.8", lw=0.6, zorder=0)
            ax.axvline(0.0, color="0.8", lw=0.6, zorder=0)
    return lim


def _legend(axes, handles, title):
    if handles and len(handles) <= 12:
        axes[-1].legend(handles=handles, title=title, fontsize="small", loc="best",
                        framealpha=0.8)


def plot_residuals(residuals, by=None, ax=None, color=None, alpha=0.7, linewidth=1.0,
                   title=None, figsize=(12.0, 4.4)):
    """Slerp-residual curves in three orthogonal, equiscaled views.

    Each curve is drawn projected on the coordinate planes x-y, x-z and y-z of
    the tangent space (looking along z, y and x); all three views share one
    scale, centred on the origin where every curve starts and ends.

    Parameters
    ----------
    residuals : SlerpResiduals or array_like, shape (n_trials, n_points, 3)
        Tangent curves (rotation vectors, radians).
    by : str or array_like, optional
        Colour the curves by a column of ``residuals.trials`` or by one label
        per curve; a legend is drawn for up to 12 levels.
    ax : sequence of 3 matplotlib Axes, optional
        Where to draw; default a new figure.
    color : color, optional
        The colour of every curve when ``by`` is not given.
    alpha, linewidth : float
        Line transparency and width.
    title : str, optional
        Figure title; default the number of curves and their largest
        distance from the origin.
    figsize : tuple
        Size of a new figure, inches.

    Returns
    -------
    matplotlib.figure.Figure

    Notes
    -----
    Faraway & Choe (2009), Figs. 5 and 6: "Three orthogonal equiscaled axis
    views are shown."  Random deviations from the slerp would scatter the
    curves in every direction; a common shape shows as curves leaving and
    returning to the origin in a similar direction.

    Examples
    --------
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> from orientreg.bezier import eval_bezier
    >>> Z = eval_bezier(np.array([[[0.3, -0.2, 0.1]], [[0.25, -0.1, 0.2]]]), 50)
    >>> fig = plot_residuals(Z)
    >>> [a.get_title() for a in fig.axes]
    ['view along z', 'view along y', 'view along x']
    """
    tangent, _, trials = _curves_to_plot(residuals)
    labels = _labels(by, trials, tangent.shape[0])
    fig, axes = create_axes(ax, 3, figsize)
    from matplotlib.collections import LineCollection
    from matplotlib.lines import Line2D

    handles = []
    if labels is None:
        colors = [color or "C0"] * tangent.shape[0]
    else:
        levels, codes = _levels(labels)
        pal = _palette(len(levels))
        colors = [pal[c] for c in codes]
        handles = [Line2D([], [], color=pal[k], label=str(lev)) for k, lev in enumerate(levels)]
    for a, (i, j, _) in zip(axes, VIEWS):
        a.add_collection(LineCollection(tangent[:, :, [i, j]], colors=colors,
                                        linewidths=linewidth, alpha=alpha))
        a.plot([0.0], [0.0], "k.", ms=4)
    _equiscale(axes, tangent)
    _legend(axes, handles, by if isinstance(by, str) else None)
    if title is None:
        rmax = float(np.max(np.linalg.norm(tangent, axis=-1))) if tangent.size else 0.0
        title = (f"{tangent.shape[0]} slerp residual curves; largest distance from the "
                 f"origin {rmax:.2f} rad")
    fig.suptitle(title)
    return fig


def _control_points(points, degree):
    """Control points (n, k, 3), trials (or None), basis evaluator and label of ``points``."""
    if hasattr(points, "control_points"):  # BezierCurves, any basis
        basis = getattr(points, "basis", "bezier")
        label = f"{basis}, degree {getattr(points, 'degree', '?')}"
        return (np.asarray(points.control_points, dtype=float), getattr(points, "trials", None),
                points.design_matrix, label)
    bez = lambda t: bernstein(t, degree)[:, 1:-1]  # noqa: E731
    if hasattr(points, "tangent"):  # SlerpResiduals: fit at ``degree``
        return fit_bezier(points.tangent, degree, points.t), points.trials, bez, f"degree {degree}"
    P = np.asarray(points, dtype=float)
    if P.ndim == 2 and P.shape[-1] == 3:
        P = P[:, None, :]
    if P.ndim != 3 or P.shape[-1] != 3 or P.shape[1] < 1:
        raise ValueError(
            "points must be BezierCurves, a SlerpResiduals, or an array of shape "
            f"(n_trials, d - 1, 3) with d >= 2; got shape {P.shape}"
        )
    if not np.all(np.isfinite(P)):
        raise ValueError("points contains NaN or infinite values")
    d = P.shape[1] + 1
    return P, None, (lambda t: bernstein(t, d)[:, 1:-1]), f"degree {d}"


def plot_control_points(points, by=None, degree=2, ax=None, curves=True, alpha=0.5,
                        title=None, figsize=(12.0, 4.4)):
    """Bezier control points by factor level, in three equiscaled views.

    Parameters
    ----------
    points : BezierCurves, SlerpResiduals or array_like, shape (n_trials, d - 1, 3)
        Interior control points ``P_1 .. P_{d-1}`` per trial (an array is
        read as Bezier control points); a
        :class:`~orientreg.bezier.BezierCurves` of either basis brings its
        own basis and trial table; a
        :class:`~orientreg.residuals.SlerpResiduals` is first fitted with a
        Bezier curve of ``degree``.
    by : str or array_like, optional
        A column of the trials table, or one label per trial; each level gets
        a colour, its mean control points (large markers with a black edge)
        and, with ``curves=True``, the Bezier curve through them.
    degree : int, default 2
        Degree used when ``points`` is a SlerpResiduals.
    ax : sequence of 3 matplotlib Axes, optional
        Where to draw; default a new figure.
    curves : bool, default True
        Draw each level's mean curve ``sum_m mean(P_m) B_m^d(t)``.
    alpha : float
        Transparency of the per-trial points.
    title : str, optional
        Figure title.
    figsize : tuple
        Size of a new figure, inches.

    Returns
    -------
    matplotlib.figure.Figure

    Notes
    -----
    Control point ``P_m`` is drawn with the ``m``-th marker of ``o s ^ D v``.
    For ``d = 2`` the single point ``P_1`` is twice the curve's value at
    ``t = 1/2``: the residual moves towards it and back along a straight line.

    Examples
    --------
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> P = np.array([[[0.3, -0.2, 0.1]], [[0.2, -0.1, 0.2]], [[-0.1, 0.1, 0.0]]])
    >>> fig = plot_control_points(P, by=["a", "a", "b"])
    >>> len(fig.axes)
    3
    """
    P, trials, basis, label = _control_points(points, degree)
    n, k, _ = P.shape
    labels = _labels(by, trials, n)
    if labels is None:
        levels, codes, pal = ["all"], np.zeros(n, dtype=int), ["C0"]
    else:
        levels, codes = _levels(labels)
        pal = _palette(len(levels))
    fig, axes = create_axes(ax, 3, figsize)
    from matplotlib.lines import Line2D

    markers = "os^Dv"
    t = np.linspace(0.0, 1.0, 50)
    means = np.stack([P[codes == c].mean(axis=0) for c in range(len(levels))])
    mean_curves = np.einsum("tm,lmc->ltc", basis(t), means)
    colors = np.array([pal[c] for c in codes], dtype=object)
    for a, (i, j, _) in zip(axes, VIEWS):
        for m in range(k):
            a.scatter(P[:, m, i], P[:, m, j], s=9, c=list(colors), alpha=alpha,
                      marker=markers[m % len(markers)], linewidths=0)
            a.scatter(means[:, m, i], means[:, m, j], s=60, c=pal, marker=markers[m % len(markers)],
                      edgecolors="k", linewidths=0.8, zorder=3)
        if curves:
            for c in range(len(levels)):
                a.plot(mean_curves[c, :, i], mean_curves[c, :, j], color=pal[c], lw=1.5, zorder=2)
        a.plot([0.0], [0.0], "k.", ms=4)
    _equiscale(axes, np.concatenate([P.reshape(-1, 3), mean_curves.reshape(-1, 3)]))
    handles = [Line2D([], [], color=pal[c], marker="o", ls="-", label=str(lev))
               for c, lev in enumerate(levels)] if by is not None else []
    _legend(axes, handles, by if isinstance(by, str) else None)
    if title is None:
        title = f"Control points ({label}), {n} trials"
        if by is not None:
            title += f", by {by}" if isinstance(by, str) else f", {len(levels)} levels"
    fig.suptitle(title)
    return fig


def _beta_params(beta, trials, n):
    """(a, b) arrays of length n from ``beta`` or the trials' beta_a/beta_b, or None."""
    if beta is None:
        if trials is not None and {"beta_a", "beta_b"} <= set(trials.columns):
            return trials["beta_a"].to_numpy(float), trials["beta_b"].to_numpy(float)
        return None
    if isinstance(beta, pd.DataFrame):
        cols = [c for c in (("a", "b"), ("beta_a", "beta_b")) if set(c) <= set(beta.columns)]
        if not cols:
            raise ValueError("beta DataFrame needs columns a, b (or beta_a, beta_b)")
        a, b = (beta[c].to_numpy(float) for c in cols[0])
    elif hasattr(beta, "a") and hasattr(beta, "b"):  # one BetaSpeedProfile
        a, b = np.full(n, beta.a), np.full(n, beta.b)
    elif isinstance(beta, (list, tuple)) and beta and hasattr(beta[0], "a"):
        a = np.array([p.a for p in beta], dtype=float)
        b = np.array([p.b for p in beta], dtype=float)
    else:
        a, b = (np.asarray(x, dtype=float) for x in beta)
        a, b = (np.full(n, x) if x.ndim == 0 else x for x in (a, b))
    if a.shape != (n,) or b.shape != (n,):
        raise ValueError(f"beta must give one (a, b) per profile ({n}); got {a.shape}")
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b)) and np.all(a > 0) and np.all(b > 0)):
        raise ValueError("Beta parameters must be finite and positive")
    return a, b


def plot_speed_profiles(profiles, t=None, beta=None, ax=None, average=True, alpha=0.35,
                        title=None, figsize=(10.0, 4.2)):
    """Speed profiles with their Beta fits: cumulative profile and angular speed.

    Parameters
    ----------
    profiles : SlerpResiduals or array_like, shape (n_trials, n_points)
        Speed profiles ``alpha`` (fraction of the trial's rotation done) on a
        common relative-time grid; a SlerpResiduals contributes its
        ``alpha``, its grid ``t`` and, unless ``beta`` is given, the fitted
        ``beta_a`` and ``beta_b`` of its trials table.
    t : array_like, shape (n_points,), optional
        The grid; default ``k / (n_points - 1)``.
    beta : optional
        Beta fits to draw beside the profiles: ``(a, b)`` (scalars or arrays
        of length n_trials), a DataFrame with columns ``a, b``, a
        :class:`~orientreg.speed.BetaSpeedProfile` or a list of them.
    ax : sequence of 2 matplotlib Axes, optional
        Where to draw; default a new figure.
    average : bool, default True
        Draw the average profile (mean of the ``alpha`` curves) in black.
    alpha : float
        Transparency of the per-trial lines.
    title : str, optional
        Figure title.
    figsize : tuple
        Size of a new figure, inches.

    Returns
    -------
    matplotlib.figure.Figure
        Left: ``alpha(t)`` (grey) and the Beta CDFs ``I_t(a, b)`` (dashed).
        Right: the angular speed relative to the trial's mean speed,
        ``d alpha / dt`` by finite differences (grey), and the Beta densities.

    Examples
    --------
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> from scipy.stats import beta
    >>> t = np.linspace(0, 1, 50)
    >>> A = beta.cdf(t, [[2.0], [2.5]], [[2.2], [3.0]])
    >>> fig = plot_speed_profiles(A, beta=([2.0, 2.5], [2.2, 3.0]))
    >>> len(fig.axes)
    2
    """
    trials = None
    if hasattr(profiles, "tangent"):
        if profiles.alpha is None:
            raise ValueError("this SlerpResiduals carries no speed profiles (alpha is None)")
        trials, t = profiles.trials, profiles.t if t is None else t
        profiles = profiles.alpha
    A = np.asarray(profiles, dtype=float)
    if A.ndim == 1:
        A = A[None]
    if A.ndim != 2 or A.shape[1] < 3:
        raise ValueError(f"profiles must have shape (n_trials, n_points >= 3); got {A.shape}")
    if not np.all(np.isfinite(A)):
        raise ValueError("profiles contains NaN or infinite values")
    n, m = A.shape
    t = np.linspace(0.0, 1.0, m) if t is None else np.asarray(t, dtype=float)
    if t.shape != (m,):
        raise ValueError(f"t must have shape ({m},); got {t.shape}")
    ab = _beta_params(beta, trials, n)
    fig, (a0, a1) = create_axes(ax, 2, figsize)
    from matplotlib.collections import LineCollection
    from matplotlib.lines import Line2D

    speed = np.gradient(A, t, axis=1)
    seg = lambda Y: np.stack([np.broadcast_to(t, Y.shape), Y], axis=-1)  # noqa: E731
    a0.add_collection(LineCollection(seg(A), colors="0.45", linewidths=0.8, alpha=alpha))
    a1.add_collection(LineCollection(seg(speed), colors="0.45", linewidths=0.8, alpha=alpha))
    handles = [Line2D([], [], color="0.45", label="observed")]
    top = float(np.max(speed)) if speed.size else 1.0
    if ab is not None:
        a, b = ab
        tf = np.linspace(0.0, 1.0, 201)
        fits = [BetaSpeedProfile(ai, bi) for ai, bi in zip(a, b)]
        cdf = np.array([p.alpha(tf) for p in fits])
        with np.errstate(divide="ignore", invalid="ignore"):
            pdf = np.array([p.density(tf) for p in fits])
        pdf = np.where(np.isfinite(pdf), pdf, np.nan)
        a0.add_collection(LineCollection(np.stack([np.broadcast_to(tf, cdf.shape), cdf], -1),
                                         colors="C1", linewidths=0.8, alpha=alpha, linestyles="--"))
        a1.add_collection(LineCollection(np.stack([np.broadcast_to(tf, pdf.shape), pdf], -1),
                                         colors="C1", linewidths=0.8, alpha=alpha, linestyles="--"))
        handles.append(Line2D([], [], color="C1", ls="--", label="Beta fit"))
        top = max(top, float(np.nanmax(pdf[:, 5:-5])) if pdf.size else top)
    if average:
        mean = A.mean(axis=0)
        a0.plot(t, mean, color="k", lw=2.0)
        a1.plot(t, np.gradient(mean, t), color="k", lw=2.0)
        handles.append(Line2D([], [], color="k", lw=2.0, label="average profile"))
    a0.set(xlim=(0, 1), ylim=(-0.02, 1.02), xlabel="relative time t",
           ylabel="alpha(t): fraction of rotation", title="speed profile")
    a1.set(xlim=(0, 1), ylim=(0.0, 1.05 * top), xlabel="relative time t",
           ylabel="angular speed / mean speed", title="angular speed")
    a0.legend(handles=handles, loc="upper left", fontsize="small")
    fig.suptitle(title or f"Speed profiles of {n} trials")
    return fig


def _trajectories(q, name):
    """A list of (n_frames_i, 4) arrays from an array, a list, or a TrajectorySet."""
    if q is None:
        return []
    if hasattr(q, "offsets") and hasattr(q, "quat"):  # TrajectorySet (ragged)
        quat = np.asarray(q.quat, dtype=float)
        off = np.asarray(q.offsets)
        return [quat[off[k]:off[k + 1]] for k in range(len(off) - 1)]
    if isinstance(q, (list, tuple)):
        out = [np.asarray(x, dtype=float) for x in q]
    else:
        arr = np.asarray(q, dtype=float)
        if arr.ndim == 2:
            arr = arr[None]
        if arr.ndim != 3:
            raise ValueError(f"{name} must have shape (n, n_frames, 4); got {arr.shape}")
        out = list(arr)
    for k, x in enumerate(out):
        if x.ndim != 2 or x.shape[1] != 4 or x.shape[0] < 2:
            raise ValueError(f"{name}[{k}] must have shape (n_frames >= 2, 4); got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise ValueError(f"{name}[{k}] contains NaN or infinite values")
    return out


def _slerp_deviation(q, grid):
    """Rotation from the start and angle from the empirical-speed slerp, on ``grid``.

    The slerp is placed at the trajectory's own speed profile (the paper's
    empirical slerp), so the angle is the size of its slerp residual.
    """
    q = oq.make_continuous(oq.normalize(q))
    n = q.shape[0]
    steps = oq.angle(q[1:], q[:-1])
    total = steps.sum()
    rel = np.linspace(0.0, 1.0, n)
    alpha = np.concatenate([[0.0], np.cumsum(steps) / total]) if total > 0 else rel
    s = oq.slerp(q[0], q[-1], alpha)
    start = oq.angle(q, q[0])
    dev = oq.angle(s, q)
    return np.interp(grid, rel, start), np.interp(grid, rel, dev)


def plot_prediction(mean, simulations=None, observed=None, levels=(0.5, 0.9), n_grid=101,
                    ax=None, title=None, figsize=(10.0, 4.2)):
    """A predicted trajectory with the bands of its simulations, over relative time.

    Two panels: the rotation angle from the start orientation, which shows
    the timing; and the angle between each trajectory and the slerp between
    its endpoints placed at its own speed profile (the size of its slerp
    residual), which shows the path's deviation from the geodesic.

    Parameters
    ----------
    mean : array_like, shape (n_frames, 4)
        The predicted trajectory (unit quaternions, scalar last), e.g. one row
        of ``results.predict_trajectory(...)``.
    simulations : array_like (n_sims, n_frames, 4), list of arrays, or TrajectorySet, optional
        Simulated trajectories (e.g. ``results.simulate(...)`` for the same
        covariates and endpoints); they may differ in length, since all are
        compared on relative time.
    observed : same types as ``simulations``, optional
        Observed trajectories to draw as thin lines for comparison.
    levels : sequence of float, default (0.5, 0.9)
        Central probability of each band: ``0.9`` shades the 5% to 95%
        pointwise quantiles of the simulations.
    n_grid : int, default 101
        Points of the relative-time grid the curves are compared on.
    ax : sequence of 2 matplotlib Axes, optional
        Where to draw; default a new figure.
    title : str, optional
        Figure title.
    figsize : tuple
        Size of a new figure, inches.

    Returns
    -------
    matplotlib.figure.Figure

    Notes
    -----
    The angle from the slerp is ``angle(slerp(q_0, q_N, alpha_i), q_i)`` with
    ``alpha`` each trajectory's own speed profile; it is 0 at both ends.  For
    a Bezier model of degree 2 with control point ``P_1`` the predicted curve
    peaks near ``|P_1| / 2`` at ``t = 1/2``.  Simulated curves scatter around
    the mean control point in every direction, so their deviations from the
    slerp are larger than the mean prediction's: the prediction may run along
    the lower edge of the bands, as it should.

    Examples
    --------
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> from orientreg import quaternion as oq
    >>> t = np.linspace(0, 1, 40)
    >>> q = oq.qmul(oq.slerp([0, 0, 0, 1.0], oq.expmap([0, 0, 1.0]), t),
    ...             oq.expmap(np.outer(4 * t * (1 - t), [0.2, 0.0, 0.0])))
    >>> fig = plot_prediction(q, simulations=np.stack([q, q]))
    >>> len(fig.axes)
    2
    """
    mean = _trajectories(mean, "mean")
    if len(mean) != 1:
        raise ValueError(f"mean must be one trajectory, shape (n_frames, 4); got {len(mean)}")
    sims = _trajectories(simulations, "simulations")
    obs = _trajectories(observed, "observed")
    levels = [float(x) for x in np.atleast_1d(levels)]
    if any(not 0.0 < x < 1.0 for x in levels):
        raise ValueError(f"levels must lie strictly between 0 and 1; got {levels}")
    grid = np.linspace(0.0, 1.0, int(n_grid))
    fig, axes = create_axes(ax, 2, figsize)
    m_start, m_dev = _slerp_deviation(mean[0], grid)
    curves = {"sim": [_slerp_deviation(x, grid) for x in sims],
              "obs": [_slerp_deviation(x, grid) for x in obs]}
    for p, a in enumerate(axes):
        for k, lev in enumerate(sorted(levels, reverse=True)):
            if sims:
                S = np.stack([c[p] for c in curves["sim"]])
                lo, hi = np.quantile(S, [(1 - lev) / 2, (1 + lev) / 2], axis=0)
                a.fill_between(grid, lo, hi, color="C0", alpha=0.15 + 0.2 * k, lw=0,
                               label=f"{lev:.0%} of {len(sims)} simulations")
        for c in curves["obs"]:
            a.plot(grid, c[p], color="0.5", lw=0.7, alpha=0.6)
        if obs:
            a.plot([], [], color="0.5", lw=0.7, label=f"{len(obs)} observed")
        a.plot(grid, (m_start, m_dev)[p], color="k", lw=2.0, label="prediction")
        a.set_xlim(0.0, 1.0)
        a.set_ylim(bottom=0.0)
        a.set_xlabel("relative time t")
    axes[0].set(ylabel="angle (rad)", title="rotation from the start")
    axes[1].set(ylabel="angle (rad)", title="angle from the slerp")
    axes[1].legend(loc="upper right", fontsize="small")
    fig.suptitle(title or "Predicted orientation trajectory")
    return fig


def plot_band(band, row=0, curves=None, ax=None, cone=None, color="C0", alpha=0.25,
              title=None, figsize=(12.0, 3.6)):
    """A prediction band (pointwise or simultaneous) per coordinate over relative time.

    Parameters
    ----------
    band : orientreg.bands.PredictionBand
        From ``prediction_band`` of the results or of a ``TrajectoryModel``.
    row : int, default 0
        Which of the band's rows (position) to draw.
    curves : array_like, shape (N, n_points, 3), optional
        Curves to draw over the band (e.g. held-out trials), in grey.
    ax : sequence of matplotlib Axes, optional
        Three axes (x, y, z), or four with the cone; default a new figure.
    cone : bool, optional
        Add a fourth panel with the orientation cone (default: when the band
        has one).
    color : color, default "C0"
    alpha : float, default 0.25
        Transparency of the band.
    title : str, optional
        Default: the band's kind, level and row label.
    figsize : tuple

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> from orientreg.bands import band_from_draws
    >>> t = np.linspace(0, 1, 21)
    >>> draws = np.sin(np.pi * t)[None, None, :, None] * np.random.default_rng(0).normal(
    ...     0, 0.1, (500, 1, 1, 3))
    >>> band = band_from_draws(np.zeros((1, 21, 3)), draws, t, kind="simultaneous", cones=True)
    >>> fig = plot_band(band)
    >>> [a.get_title() for a in fig.axes]
    ['x', 'y', 'z', 'cone']
    """
    with_cone = band.cone is not None if cone is None else bool(cone)
    if with_cone and band.cone is None:
        raise ValueError("the band has no cones: compute it with cones=True")
    n_ax = 4 if with_cone else 3
    fig, axes = create_axes(ax, n_ax, figsize)
    t = band.t
    if curves is not None:
        curves = np.asarray(curves, dtype=float)
        if curves.ndim != 3 or curves.shape[1:] != (t.size, 3):
            raise ValueError(f"curves must have shape (N, {t.size}, 3); got {curves.shape}")
    for c in range(3):
        a = axes[c]
        a.fill_between(t, band.lower[row, :, c], band.upper[row, :, c], color=color, alpha=alpha,
                       lw=0, label=f"{band.level:g} {band.kind}")
        a.plot(t, band.mean[row, :, c], color=color, lw=1.5, label="mean")
        if curves is not None:
            a.plot(t, curves[:, :, c].T, color="0.4", lw=0.6, alpha=0.6)
        a.set_title(_AXIS[c])
        a.set_xlabel("relative time")
    axes[0].set_ylabel("tangent coordinate (rad)")
    if with_cone:
        a = axes[3]
        a.fill_between(t, 0.0, band.cone[row], color=color, alpha=alpha, lw=0)
        a.plot(t, band.cone[row], color=color, lw=1.5)
        a.set_title("cone")
        a.set_xlabel("relative time")
        a.set_ylabel("angle from the mean (rad)")
    axes[0].legend(loc="best", fontsize="small")
    if title is None:
        title = f"{band.level:g} {band.kind} prediction band, row {band.index[row]!r}"
    fig.suptitle(title)
    return fig


def _long_frame_trajectories(frame):
    """``(n_frames, 4)`` arrays of a long DataFrame (``trial``, optional ``sim``, ``qx..qw``)."""
    cols = ["qx", "qy", "qz", "qw"]
    missing = [c for c in cols + ["trial"] if c not in frame.columns]
    if missing:
        raise ValueError(f"trajectories: the DataFrame lacks the column(s) {missing} (a long "
                         "table trial, time, qx, qy, qz, qw, as TrajectoryModel.predict returns)")
    keys = ["sim", "trial"] if "sim" in frame.columns else ["trial"]
    groups = frame.groupby(keys, sort=False)[cols]
    return [g.to_numpy(dtype=float) for _, g in groups]


def animate(trajectories, path, fps=25.0, labels=None, axis_length=1.0, trace=True,
            figsize=(5, 5), dpi=80, title=None):
    """Animate orientation trajectories as rotating body frames and write the file.

    Each trajectory is drawn as the three axes of a body frame (x red, y
    green, z blue) rotated by its orientation ``R(q_i)`` at the origin of a
    3-D plot; the first trajectory is drawn bold (say the prediction), the
    others thin and transparent (say draws from its band).  One animation
    frame per time step, labelled with the step and its time.

    Parameters
    ----------
    trajectories : array_like (n_frames, 4) or (m, n_frames, 4), list of arrays, TrajectorySet or DataFrame
        Quaternions ``[x, y, z, w]``.  A DataFrame is a long table with
        ``trial`` (and ``sim``) and ``qx, qy, qz, qw``, as
        :meth:`~orientreg.predictor.TrajectoryModel.predict` and ``simulate``
        return.  Trajectories of different lengths hold their last
        orientation once they end.
    path : str or path-like
        ``.gif`` (written with Pillow) or ``.mp4`` (needs ffmpeg on the PATH).
    fps : float, default 25.0
        Frames per second of the animation (the trajectories' sampling rate
        plays them in real time).
    labels : list of str, optional
        Legend entries per trajectory (default: none; an empty string: no
        entry for that trajectory).
    axis_length : float, default 1.0
    trace : bool, default True
        Draw the path of the tip of the first trajectory's x axis so far.
    figsize, dpi
        Of the figure.
    title : str, optional

    Returns
    -------
    matplotlib.animation.FuncAnimation
        After saving; its figure is closed.

    Raises
    ------
    ValueError
        Another file suffix, MP4 without ffmpeg, bad quaternion arrays.

    Examples
    --------
    >>> import os, tempfile
    >>> from PIL import Image
    >>> q = oq.expmap(np.linspace(0, 1, 6)[:, None] * np.array([0.0, 0.0, 1.5]))
    >>> path = os.path.join(tempfile.mkdtemp(), "turn.gif")
    >>> _ = animate(q, path, fps=10)
    >>> with Image.open(path) as gif:
    ...     gif.n_frames
    6
    """
    plt = import_pyplot()
    from matplotlib import animation

    path = str(path)
    suffix = path.rsplit(".", 1)[-1].lower() if "." in path else ""
    if suffix not in ("gif", "mp4"):
        raise ValueError(f"path must end in .gif or .mp4; got {path!r}")
    if suffix == "mp4" and not animation.writers.is_available("ffmpeg"):
        raise ValueError("writing .mp4 needs ffmpeg, which is not on the PATH; write a .gif")
    fps = float(fps)
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number; got {fps!r}")
    if isinstance(trajectories, pd.DataFrame):
        trajs = _long_frame_trajectories(trajectories)
    else:
        trajs = _trajectories(trajectories, "trajectories")
    if not trajs:
        raise ValueError("trajectories holds no trajectory")
    for k, x in enumerate(trajs):
        if not np.all(np.isfinite(x)) or x.ndim != 2 or x.shape[1] != 4 or len(x) < 2:
            raise ValueError(f"trajectories[{k}] must be finite of shape (n_frames >= 2, 4)")
    if labels is not None and len(labels) != len(trajs):
        raise ValueError(f"labels must give one label per trajectory ({len(trajs)}); got {len(labels)}")
    n = max(len(x) for x in trajs)
    # body axes of every trajectory at every step: (m, n, 3 axes, 3 coordinates)
    axes_xyz = np.empty((len(trajs), n, 3, 3))
    for k, x in enumerate(trajs):
        full = np.concatenate([x, np.repeat(x[-1:], n - len(x), axis=0)])
        mats = oq.as_matrix(oq.normalize(full))  # columns: the body axes
        axes_xyz[k] = axis_length * np.swapaxes(mats, 1, 2)

    fig = plt.figure(figsize=figsize, dpi=dpi)
    ax = fig.add_subplot(projection="3d")
    lim = 1.05 * axis_length
    ax.set(xlim=(-lim, lim), ylim=(-lim, lim), zlim=(-lim, lim), xlabel="x", ylabel="y",
           zlabel="z")
    ax.set_box_aspect((1, 1, 1))
    if title:
        ax.set_title(title)
    colours = ("tab:red", "tab:green", "tab:blue")
    lines = []
    for k in range(len(trajs)):
        bold = k == 0
        row = []
        for a in range(3):
            (ln,) = ax.plot([0, 0], [0, 0], [0, 0], color=colours[a], lw=3.0 if bold else 1.0,
                            alpha=1.0 if bold else 0.35,
                            label=(labels[k] if labels is not None and labels[k] and a == 0
                                   else None))
            row.append(ln)
        lines.append(row)
    (tip,) = ax.plot([], [], [], color="0.3", lw=1.0) if trace else (None,)
    stamp = ax.text2D(0.02, 0.95, "", transform=ax.transAxes)
    if labels is not None:
        ax.legend(loc="upper right", fontsize="small")

    def draw(i):
        for k, row in enumerate(lines):
            for a, ln in enumerate(row):
                end = axes_xyz[k, i, a]
                ln.set_data_3d([0, end[0]], [0, end[1]], [0, end[2]])
        if tip is not None:
            pts = axes_xyz[0, : i + 1, 0]
            tip.set_data_3d(pts[:, 0], pts[:, 1], pts[:, 2])
        stamp.set_text(f"step {i + 1}/{n}, t = {i / fps:.2f} s")
        return [ln for row in lines for ln in row] + [stamp]

    anim = animation.FuncAnimation(fig, draw, frames=n, interval=1000.0 / fps, blit=False)
    writer = (animation.PillowWriter(fps=fps) if suffix == "gif"
              else animation.FFMpegWriter(fps=fps))
    try:
        anim.save(path, writer=writer, dpi=dpi)
    finally:
        plt.close(fig)
    return anim


# ------------------------------------------------------------ tests on curves
def _statistic_panel(ax, t, stats_, labels, crit, clusters, ylabel):
    """One panel: each statistic over time, its clusters above ``crit`` shaded."""
    for i, (s, lab) in enumerate(zip(stats_, labels)):
        ax.plot(t, s, color="k" if len(stats_) == 1 else f"C{i}", label=lab)
        for row in clusters[i].itertuples():
            sel = (t >= row.start) & (t <= row.end)
            tt = np.r_[row.start, t[sel], row.end]
            ss = np.r_[crit, s[sel], crit]
            ax.fill_between(tt, crit, ss, color="0.6" if len(stats_) == 1 else f"C{i}", alpha=0.5)
    ax.axhline(crit, color="r", ls="--", lw=1, label=f"critical {crit:.3g}")
    ax.set_xlabel("relative time")
    ax.set_ylabel(ylabel)
    ax.set_xlim(t[0], t[-1])
    ax.legend(fontsize="small")


def plot_curve_test(res, ax=None, figsize=(10, 3.6), effect=True):
    """A curve test: the statistic with its threshold and clusters shaded, and the effects.

    What :meth:`CurveTestResults.plot <orientreg.curvetest.CurveTestResults.plot>` draws.

    Parameters
    ----------
    res : orientreg.curvetest.CurveTestResults
    ax : matplotlib Axes or sequence of two, optional
        One Axes when ``effect`` is False.
    figsize : tuple, default (10, 3.6)
    effect : bool, default True
        Draw the effect curves beside the statistic.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> from orientreg.curvetest import curve_test
    >>> from orientreg.residuals import SlerpResiduals
    >>> t = np.linspace(0, 1, 11)
    >>> Z = np.random.default_rng(0).normal(size=(20, 11, 3)) * np.sin(np.pi * t)[None, :, None]
    >>> Z[10:, :, 0] += 3 * np.sin(np.pi * t)
    >>> sr = SlerpResiduals(Z, trials=pd.DataFrame({"g": np.repeat(["a", "b"], 10)}))
    >>> fig = plot_curve_test(curve_test(sr, "~ C(g)", "C(g)", n_perm=99, seed=0))
    >>> [a.get_title() for a in fig.axes]
    ['', 'effect of C(g)']
    """
    fig, axes = create_axes(ax, 2 if effect else 1, figsize)
    _statistic_panel(axes[0], res.t, res.statistic[None], [res.term], res.critical,
                     [res.clusters], "Hotelling T$^2$" if res.q == 1 else "Wald statistic")
    if not effect:
        return fig
    a2 = axes[1]
    for j, name in enumerate(res.effect_names):
        for c, col in enumerate("xyz"):
            a2.plot(res.t, res.effect[:, j, c], color=f"C{c}",
                    ls=["-", "--", ":", "-."][j % 4],
                    label=f"{col}" + (f" {name}" if res.q > 1 else ""))
    for row in res.clusters.itertuples():
        a2.axvspan(row.start, row.end, color="0.85", zorder=0)
    a2.axhline(0, color="k", lw=0.5)
    a2.set_xlabel("relative time")
    a2.set_ylabel("effect (rad)")
    a2.set_title(f"effect of {res.term}")
    a2.legend(fontsize="small")
    return fig


def plot_curve_posthoc(res, ax=None, figsize=(10, 3.6)):
    """Pairwise curve tests: each pair's statistic, the shared threshold, the effect sizes.

    What :meth:`PairwiseCurveTestResults.plot
    <orientreg.curvetest.PairwiseCurveTestResults.plot>` draws.

    Parameters
    ----------
    res : orientreg.curvetest.PairwiseCurveTestResults
    ax : sequence of two matplotlib Axes, optional
    figsize : tuple, default (10, 3.6)

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> from orientreg.curvetest import curve_posthoc
    >>> from orientreg.residuals import SlerpResiduals
    >>> t = np.linspace(0, 1, 11)
    >>> Z = np.random.default_rng(0).normal(size=(30, 11, 3)) * np.sin(np.pi * t)[None, :, None]
    >>> Z[20:, :, 0] += 3 * np.sin(np.pi * t)
    >>> sr = SlerpResiduals(Z, trials=pd.DataFrame({"g": np.repeat(["a", "b", "c"], 10)}))
    >>> fig = plot_curve_posthoc(curve_posthoc(sr, "~ C(g)", "C(g)", n_perm=99, seed=0))
    >>> [a.get_title() for a in fig.axes]
    ['', 'effect sizes']
    """
    fig, (a1, a2) = create_axes(ax, 2, figsize)
    labels = [f"{r.level_b} - {r.level_a}" for r in res.pairs.itertuples()]
    per_pair = [res.clusters[(res.clusters.level_a == r.level_a)
                              & (res.clusters.level_b == r.level_b)]
                for r in res.pairs.itertuples()]
    _statistic_panel(a1, res.t, res.statistic, labels, res.critical, per_pair, "Hotelling T$^2$")
    for i, lab in enumerate(labels):
        a2.plot(res.t, res.effect_size[i], color=f"C{i}", label=lab)
    a2.set_xlabel("relative time")
    a2.set_ylabel("Mahalanobis D")
    a2.set_title("effect sizes")
    a2.legend(fontsize="small")
    return fig


def plot_contrast_curve(cc, ax=None, figsize=(10, 3.2)):
    """A contrast curve with pointwise and simultaneous bands, one panel per coordinate.

    What :meth:`ContrastCurve.plot <orientreg.contrast.ContrastCurve.plot>` draws.

    Parameters
    ----------
    cc : orientreg.contrast.ContrastCurve
    ax : sequence of three matplotlib Axes, optional
    figsize : tuple, default (10, 3.2)

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> fig = plot_contrast_curve(_example_contrast())
    >>> [a.get_title() for a in fig.axes]
    ['x (rad)', 'y (rad)', 'z (rad)']
    """
    fig, axes = create_axes(ax, 3, figsize)
    for c, a in enumerate(axes):
        for j, name in enumerate(cc.names):
            col = f"C{j}"
            a.fill_between(cc.t, cc.simultaneous_lower[:, j, c],
                           cc.simultaneous_upper[:, j, c], color=col, alpha=0.15)
            a.fill_between(cc.t, cc.pointwise_lower[:, j, c],
                           cc.pointwise_upper[:, j, c], color=col, alpha=0.3)
            a.plot(cc.t, cc.effect[:, j, c], color=col, label=name)
        for s, e in cc.intervals[["start", "end"]].to_numpy():
            a.axvspan(s, e, color="0.9", zorder=0)
        a.axhline(0, color="k", lw=0.5)
        a.set_xlabel("relative time")
        a.set_title(f"{'xyz'[c]} (rad)")
    axes[0].legend(fontsize="small")
    return fig
