"""A complete, timed trajectory predictor, and its plain JSON file.

:class:`TrajectoryModel` bundles the three fitted models a digital human
model (DHM) needs: the regression of the Bezier control points of the slerp
residual (shape), the speed-profile model (timing within the motion) and the
duration model (clock time).  ``predict(exog, start, end)`` returns a long
DataFrame ``trial, time, qx, qy, qz, qw``; ``simulate`` draws motions that
vary in shape, speed and duration as the fitted residual variation says.

``save(path)`` writes everything the prediction needs to a plain JSON file
(format ``orientreg-trajectory-model`` version 1, specified in
``docs/timing.rst``): designs as explicit column recipes (no patsy needed to
rebuild them), coefficients, residual covariances.  ``load(path)`` returns a
TrajectoryModel that predicts from the file's content alone.

Prediction for one covariate row ``x`` (Faraway & Choe 2009, section 3,
with the timing models of :mod:`orientreg.timing`)::

    P      = x_shape' B_shape               -> interior control points (d-1, 3)
    (a, b) = inverse scale(x_speed' B_speed) -> Beta speed profile
    T      = exp(x_dur' beta_dur)           -> duration, seconds (median)
    N      = round(T * fs) + 1 frames, time_i = i / fs, t_i = i / (N - 1)
    q_i    = slerp(start, end, I_{t_i}(a, b)) * expmap(sum_m P_m B_m^d(t_i))
"""

import json

import numpy as np
import pandas as pd

from orientreg import _synthesis as synth
from orientreg import bezier
from orientreg import quaternion as oq
from orientreg import bands as _bands
from orientreg._model_schema import check_model_document, parse_model_json
from orientreg._ragged import interp_curves, layout
from orientreg._validation import first_ids, integer, work
from orientreg._version import __version__
from orientreg._base import PredictionChecks
from orientreg._checking import checked
from orientreg._groups import nested_columns, term_columns
from orientreg.extrapolation import training_summary
from orientreg._design import (as_rows, check_rows, design_for, design_matrix_from_spec, design_spec,
                               design_variables)
from orientreg.joint import joint_person_covs, joint_residual_cov
from orientreg.model import BezierRegression
from orientreg._synthesis import SPEED_SCALES, check_speed_scale, speed_from_linear
from orientreg.timing import DurationModel, SpeedProfileModel
from orientreg.within import WithinComponents, within_components

__all__ = ["TrajectoryModel", "design_spec", "design_matrix_from_spec", "FORMAT", "FORMAT_VERSION"]

FORMAT = "orientreg-trajectory-model"
FORMAT_VERSION = 1
MAX_FILE_BYTES = 256 * 2**20  # a model file is kilobytes; refuse to parse more than this
#: Versions :meth:`TrajectoryModel.from_dict` reads: 2 adds ``within`` and ``joint_cov``
#: (written only when the model has them, so files without them stay version 1).
_READABLE_VERSIONS = (1, 2)

_CONVENTIONS = {
    "quaternion": "[x, y, z, w], scalar last; product as scipy Rotation R1 * R2",
    "expmap": "rotation vector v -> [v/|v| sin(|v|/2), cos(|v|/2)]",
    "slerp": "shortest path: flip end if start . end < 0",
    "relative_time": "frame i of N frames at t_i = i / (N - 1); clock time i / fs",
    "control_points": "row-major P1_x, P1_y, P1_z, P2_x, ...; P_0 = P_d = 0",
    "design": "column value = product over its factors (numerical: the column's value; "
    "categorical: contrast[index of the value in levels])",
}


# Designs as plain column recipes (design_spec, design_matrix_from_spec) live in
# orientreg.formula, with the checks of new rows shared by every model.


# --------------------------------------------------------------------------
# Components: one interface (linear predictor and residual covariance) for
# fitted results and for the file's content, so both paths share the maths.
# --------------------------------------------------------------------------
class _Linear:
    """``x' B`` from a design spec, with the residual covariance."""

    def __init__(self, spec, coef, cov):
        self.spec = spec
        self.coef = np.asarray(coef, dtype=float).reshape(len(spec["columns"]), -1)
        self.cov = np.atleast_2d(np.asarray(cov, dtype=float))

    def linear(self, exog):
        return design_matrix_from_spec(self.spec, exog) @ self.coef


class _FittedLinear:
    """Linear predictor of fitted results through their own (patsy) predict."""

    def __init__(self, predict, cov, design_info, formula):
        self._predict = predict
        self.cov = np.atleast_2d(np.asarray(cov, dtype=float))
        self._checks = design_variables(design_info) + (formula or design_info.describe(),)

    def linear(self, exog):
        exog = check_rows(exog, *self._checks)
        return np.asarray(self._predict(exog), dtype=float).reshape(len(exog), -1)


def _shape_design_info(results):
    for owner in (results, getattr(results, "model", None)):
        if owner is None:
            continue
        for name in ("design_info",):
            if getattr(owner, name, None) is not None:
                return getattr(owner, name)
        data = getattr(owner, "data", None)
        if getattr(data, "design_info", None) is not None:
            return data.design_info
        exog = getattr(owner, "exog", None)
        if getattr(exog, "design_info", None) is not None:
            return exog.design_info
    raise ValueError("the shape results carry no patsy design_info; fit them with from_formula")


def _shape_formula(results):
    for owner in (results, getattr(results, "model", None)):
        f = getattr(owner, "formula", None)
        if isinstance(f, str):
            return f
    return None


def _shape_degree(results):
    for owner in (results, getattr(results, "model", None)):
        d = getattr(owner, "degree", None)
        if d is not None:
            return int(d)
    return int(np.asarray(results.params).shape[1] // 3 + 1)


def _shape_basis(results):
    for owner in (results, getattr(results, "model", None)):
        b = getattr(owner, "basis", None)
        if isinstance(b, str):
            return b
    return "bezier"


# --------------------------------------------------------------------------
# The bundle
# --------------------------------------------------------------------------
class TrajectoryModel(PredictionChecks):
    """Shape, speed and duration models bundled into one timed predictor.

    Parameters
    ----------
    shape : BezierRegressionResults
        Fitted regression of the interior control points (``predict(exog)``
        -> (m, d-1, 3), ``cov_resid``, ``params``, patsy design info).
    speed : SpeedProfileResults, optional
        Fitted speed-profile model; without it the motion follows
        ``average_profile``.
    duration : DurationResults, optional
        Fitted duration model; without it ``predict`` needs ``n_frames``.
    average_profile : array_like or pandas.Series, shape (n_points,), optional
        The average speed profile ``alpha`` on the grid ``k / (n_points - 1)``
        (or on the Series' index); default the shape results'
        ``speed_profile`` (the training data's average).  Used when
        ``speed`` is None and written to the file.
    fs : float, default 25.0
        Default sampling rate (frames per second).
    joint_cov : array_like (k, k), optional
        One residual covariance of the control points, the speed parameters
        and log duration (:mod:`orientreg.joint`); draws are then joint.
    person_covs : dict of str to array_like (k, k), optional
        Person-level covariances of that joint vector by grouping term
        (``{"subject": ..., "subject:task": ...}``, as
        ``from_formulas(groups=...)`` fits them); needs ``joint_cov``, then the
        trial level.  Simulations are for new people (see :meth:`simulate`).

    Examples
    --------
    Usually built from fitted models,
    ``TrajectoryModel(shape_results, speed_results, duration_results)``; here
    from a hand-written file content (intercept-only designs):

    >>> import patsy
    >>> one = design_spec(patsy.dmatrix("~ 1", pd.DataFrame(index=[0])).design_info)
    >>> spec = {"format": FORMAT, "format_version": 1, "fs": 25.0,
    ...         "shape": {"degree": 2, "basis": "bezier", "design": one,
    ...                   "coefficients": [[0.0, -0.3, 0.0]], "cov_resid": np.eye(3).tolist()},
    ...         "speed": {"scale": "log", "design": one, "coefficients": [[0.7, 0.7]],
    ...                   "cov_resid": [[0.01, 0.0], [0.0, 0.01]]},
    ...         "average_profile": None,
    ...         "duration": {"design": one, "coefficients": [0.0], "sigma2": 0.02,
    ...                      "smearing_factor": 1.01}}
    >>> tm = TrajectoryModel.from_dict(spec)
    >>> frame = tm.predict(pd.DataFrame(index=["new"]), [0, 0, 0, 1], oq.expmap([0, 0, 1.0]))
    >>> len(frame), float(frame["time"].iloc[-1])  # 1 s at 25 Hz
    (26, 1.0)
    >>> frame.columns.tolist()
    ['trial', 'time', 'qx', 'qy', 'qz', 'qw']
    >>> frame[["qx", "qy", "qz", "qw"]].iloc[-1].round(6).tolist()  # ends at the end orientation
    [0.0, 0.0, 0.479426, 0.877583]
    """

    def __init__(self, shape, speed=None, duration=None, average_profile=None, fs=25.0,
                 joint_cov=None, person_covs=None):
        if average_profile is None:
            average_profile = getattr(shape, "speed_profile", None)
        self._set_parts(
            results=(shape, speed, duration),
            fs=fs,
            average=(average_profile, None),
            degree=None if shape is None else _shape_degree(shape),
            basis=None if shape is None else _shape_basis(shape),
            shape_linear=None if shape is None else _FittedLinear(
                shape.predict, shape.cov_resid, _shape_design_info(shape), _shape_formula(shape)
            ),
            speed_linear=None if speed is None else _FittedLinear(
                lambda x: speed.predict(x, which="linear"),
                speed.cov_resid,
                speed.design_info,
                speed.formula,
            ),
            speed_scale=None if speed is None else speed.scale,
            duration_linear=None if duration is None else _FittedLinear(
                duration._linear, [[duration.sigma2]], duration.design_info, duration.formula
            ),
            duration_factors=None if duration is None else {
                "mean": float(np.exp(duration.sigma2 / 2)),
                "smearing": duration.smearing_factor,
            },
        )
        self._joint = None
        if joint_cov is not None:
            self._set_joint(joint_cov)
        self._person = None
        if person_covs is not None:
            self._set_person(person_covs)
        self._training = _training_of(shape, speed, duration)
        self._within = None
        if getattr(shape, "_within", None) is not None:

            self._within = within_components(shape._within, shape.model.data.t)

    @classmethod
    def _from_parts(cls, **parts):
        """A predictor from its parts alone (no fitted results): :meth:`from_dict`'s path.

        Keyword arguments as :meth:`_set_parts` takes them; ``__init__``
        converts fitted results into the same parts, so both construct
        through one method.
        """
        self = cls.__new__(cls)
        self._set_parts(**parts)
        return self

    def _set_parts(self, *, results=(None, None, None), fs, average, degree, basis, shape_linear,
                   speed_linear, speed_scale, duration_linear, duration_factors, spec=None):
        """Keep the parts a prediction needs; the one place they are assigned and checked.

        ``average`` is ``(profile, grid)`` (grid None: the profile's own or
        an even one); the ``*_linear`` parts predict the linear predictor of
        new rows (``_FittedLinear`` from fitted results, ``_Linear`` from a
        file); ``spec`` is the document of :meth:`from_dict` (else None).
        """
        self.shape, self.speed, self.duration = results
        self.fs = self._fs(fs)
        self._set_average(*average)
        if speed_linear is None and self.average_profile is None:
            raise ValueError("give a speed model or an average_profile")
        self._spec = spec
        self.degree, self.basis = degree, basis
        if basis is not None and basis != "bezier":
            raise ValueError(f"only the 'bezier' basis is supported; got {basis!r}")
        self._shape, self._speed, self._duration = shape_linear, speed_linear, duration_linear
        self.speed_scale = speed_scale
        self._duration_factors = duration_factors

    def _joint_sizes(self):
        """Sizes of the blocks (shape, speed, duration) a joint covariance has."""
        return [self._shape.cov.shape[0]] + [b.cov.shape[0] for b in (self._speed, self._duration)
                                             if b is not None]

    def _set_joint(self, cov):
        """Validate and keep one joint residual covariance (see :mod:`orientreg.joint`)."""
        cov = np.array(cov, dtype=float)
        k = sum(self._joint_sizes())
        if cov.shape != (k, k) or not np.all(np.isfinite(cov)) or not np.allclose(cov, cov.T):
            raise ValueError(f"joint_cov must be a finite symmetric ({k}, {k}) matrix (shape, speed "
                             f"and duration blocks); got shape {cov.shape}")
        if np.linalg.eigvalsh(cov).min() < -1e-10 * max(1.0, np.abs(cov).max()):
            raise ValueError("joint_cov is not positive semi-definite")
        self._joint = cov


    def _set_person(self, covs, path="person_covs"):
        """Validate and keep the person-level covariances of the joint vector, by grouping term.

        ``covs``: dict grouping term (``"subject"``, ``"subject:task"``, nested in the
        first) -> (k, k) covariance of the joint vector's random effect at that level;
        the trial level is the joint covariance, which they need.
        """
        if self._joint is None:
            raise ValueError(f"{path} needs joint_cov (the trial level of the joint vector)")
        if not isinstance(covs, dict) or not 1 <= len(covs) <= 2:
            raise ValueError(f"{path} must be a dict of one or two grouping terms -> covariance")
        k = sum(self._joint_sizes())
        out, first = [], None
        for term, cov in covs.items():
            where = f"{path}.{term}"
            try:
                cols = term_columns(term)
            except ValueError as err:
                raise ValueError(f"{where}: {err}") from None
            if first is not None and not set(first) <= set(cols):
                raise ValueError(f"{where}: the second grouping term must contain the first's "
                                 f"column(s) {first} (nested terms)")
            first = first or cols
            try:
                c = np.array(cov, dtype=float)
            except (TypeError, ValueError):
                raise ValueError(f"{where} must be a ({k}, {k}) matrix of numbers") from None
            if c.shape != (k, k) or not np.all(np.isfinite(c)):
                raise ValueError(f"{where} must be a finite ({k}, {k}) matrix; got shape {c.shape}")
            scale = max(float(np.abs(c).max()), np.finfo(float).tiny)
            if np.abs(c - c.T).max() > 1e-8 * scale:
                raise ValueError(f"{where} must be symmetric (a covariance)")
            if np.linalg.eigvalsh((c + c.T) / 2).min() < -1e-8 * scale:
                raise ValueError(f"{where} must be positive semi-definite (a covariance)")
            out.append((str(term), cols, (c + c.T) / 2))
        self._person = out

    def _total_cov(self):
        """Covariance of a new person's trial: the joint (trial-level) one plus the person levels."""
        return self._joint + sum(c for _, _, c in self._person)

    def _set_average(self, profile, t=None):
        self.average_profile = self.average_profile_t = None
        if profile is None:
            return
        if isinstance(profile, pd.Series) and t is None:
            t = profile.index.to_numpy(dtype=float)
        avg = np.array(profile, dtype=float)
        if avg.ndim != 1 or avg.size < 2 or not np.all(np.isfinite(avg)):
            raise ValueError("average_profile must be a finite 1-d array of at least 2 values")
        if np.any(np.diff(avg) < 0) or avg[0] != 0.0 or avg[-1] != 1.0:
            raise ValueError("average_profile must rise monotonically from 0 to 1")
        t = np.linspace(0.0, 1.0, avg.size) if t is None else np.array(t, dtype=float)
        if t.shape != avg.shape or t[0] != 0.0 or t[-1] != 1.0 or np.any(np.diff(t) <= 0):
            raise ValueError("the average profile's grid must increase from 0 to 1")
        self.average_profile, self.average_profile_t = avg, t

    @classmethod
    def from_formulas(cls, data, shape="~ 1", speed="~ 1", duration="~ 1", degree=2,
                      scale="log", fs=25.0, joint=True, groups=None):
        """Fit the three models on one set of slerp residuals and bundle them.

        Parameters
        ----------
        data : SlerpResiduals
            From ``TrajectorySet.slerp_residuals``: its trial table has
            ``duration``, ``beta_a``, ``beta_b`` and the covariates.
        shape, speed, duration : str or None
            Right-hand sides of the control-point regression
            (``BezierRegression``), the speed-profile model and the duration
            model.  ``speed=None``: the training data's average profile;
            ``duration=None``: fixed frame counts at prediction.
        degree : int, default 2
        scale : {"log", "mean_concentration"}
            Scale of the speed model.
        fs : float, default 25.0
        joint : bool, default True
            Keep one residual covariance of the control points, the speed
            parameters and log duration (:func:`orientreg.joint.joint_residual_cov`),
            so that :meth:`simulate` draws them jointly, with their
            correlation; ``False`` draws the three independently (each with
            its own model's covariance, as before).
        groups : str or list of str, optional
            Grouping terms of the trial table (``["subject"]`` or
            ``["subject", "subject:task"]``, as
            :class:`~orientreg.mixed.MixedBezierRegression` takes them): fit
            the joint vector as one multivariate mixed model
            (:func:`orientreg.joint.joint_person_covs`, REML), keeping one
            covariance per grouping term (``person_covs``) and the trial-level
            one as the joint covariance; a new person's trial then varies by
            their sum, and rows of one person share that person's draw
            (:meth:`simulate`).  Needs ``joint=True`` and one formula for
            the three models.  The means stay the three models' least-squares
            predictions.

        Returns
        -------
        TrajectoryModel

        Examples
        --------
        >>> from orientreg.residuals import SlerpResiduals
        >>> rng = np.random.default_rng(0)
        >>> t = np.linspace(0, 1, 20)
        >>> Z = np.sin(np.pi * t)[None, :, None] * rng.normal(0.2, 0.05, (12, 1, 3))
        >>> trials = pd.DataFrame({"g": ["a", "b"] * 6, "duration": rng.uniform(1, 2, 12),
        ...                        "beta_a": rng.uniform(2, 3, 12),
        ...                        "beta_b": rng.uniform(2, 3, 12)})
        >>> tm = TrajectoryModel.from_formulas(SlerpResiduals(Z, trials=trials), shape="~ g")
        >>> tm
        <TrajectoryModel: degree=2, speed=model, duration=model>
        """
        shape_res = BezierRegression.from_formula(shape, data, degree=degree).fit()
        speed_res = (None if speed is None
                     else SpeedProfileModel.from_formula(speed, data, scale).fit())
        dur_res = (None if duration is None
                   else DurationModel.from_formula(duration, data).fit())
        joint_cov = person_covs = None
        if groups is not None:
            if not joint:
                raise ValueError("groups= fits the joint vector as a mixed model: it needs joint=True")

            fit = joint_person_covs(shape_res, speed_res, dur_res, groups=groups)
            joint_cov = fit["cov_resid"].to_numpy()
            person_covs = {g: c.to_numpy() for g, c in fit["cov_re"].items()}
        elif joint:

            joint_cov = joint_residual_cov(shape_res, speed_res, dur_res)
        return cls(shape_res, speed_res, dur_res, fs=fs, joint_cov=joint_cov, person_covs=person_covs)

    @staticmethod
    def _fs(fs):
        fs = float(fs)
        if not (np.isfinite(fs) and fs > 0):
            raise ValueError(f"fs must be a positive sampling rate; got {fs}")
        return fs

    # ------------------------------------------------------------ prediction
    #: Bounds on the work one ``predict`` or ``simulate`` call may ask for
    #: (a model file could otherwise ask for terabytes): trajectories per
    #: call, frames per trajectory, frames in all.  Raise them on the
    #: instance or the class if a use needs more.
    max_trajectories = 1_000_000
    max_frames_per_trajectory = 1_000_000
    max_frames = 20_000_000

    #: Largest absolute control-point coordinate (radians) a prediction may hold: fits to
    #: rotation curves (tangent vectors of norm <= pi) stay far below it.
    max_control_point = 1e6

    def _check_finite(self, what, values):
        if values is None:
            return values
        bounded = what in ("shape", "within-curve deviation")
        limit = self.max_control_point if bounded else np.inf
        ok = np.abs(values) <= limit  # False for NaN and inf
        bad = ~ok.reshape(len(values), -1).all(axis=1)
        if bad.any():
            size = f"finite and within {limit:g} rad" if bounded else "finite"
            raise ValueError(
                f"the {what} model's prediction is not {size} for trajectories at positions "
                f"{first_ids(np.flatnonzero(bad))}: check its coefficients and the covariates"
            )
        return values

    def _check_count(self, m):
        if m > self.max_trajectories:
            raise ValueError(
                f"{m} trajectories in one call exceed max_trajectories={self.max_trajectories}; "
                "predict in batches or raise TrajectoryModel.max_trajectories"
            )

    def _frame_counts(self, log_duration, n_frames, fs, m):
        if n_frames is not None:
            n = np.broadcast_to(np.asarray(n_frames), (m,))
            if n.dtype.kind not in "iu" and not (n.dtype.kind == "f" and np.all(n == np.rint(n))):
                raise ValueError(f"n_frames must be whole numbers; got {n_frames!r}")
            if np.any(n < 2):
                raise ValueError("n_frames must be at least 2")
            frames = n.astype(float)
        else:
            if log_duration is None:
                raise ValueError("without a duration model, give n_frames")
            with np.errstate(over="ignore", invalid="ignore"):
                durations = np.exp(log_duration)
                frames = np.rint(durations * fs) + 1
        big = np.flatnonzero(~(frames <= self.max_frames_per_trajectory))  # NaN too
        if big.size:
            raise ValueError(
                f"trajectories at positions {first_ids(big)} would have "
                f"{frames[big[0]]:.3g} frames (duration x fs = {fs:g} Hz), more than "
                f"max_frames_per_trajectory={self.max_frames_per_trajectory}; check the "
                "duration model and fs, or give n_frames"
            )
        if frames.sum() > self.max_frames:
            raise ValueError(
                f"the call asks for {frames.sum():.3g} frames in all, more than "
                f"max_frames={self.max_frames}; predict in batches"
            )
        if n_frames is not None:
            return frames.astype(np.intp)
        return synth.frames_from_durations(durations, fs, "the duration model")

    def _beta(self, eta_speed):
        """The Beta parameters (a, b) of the speed model, refused unless finite and positive."""
        with np.errstate(over="ignore", under="ignore"):
            a, b = speed_from_linear(eta_speed, self.speed_scale)
        bad = ~((a > 0) & (b > 0) & np.isfinite(a) & np.isfinite(b))
        if bad.any():
            raise ValueError(
                f"the speed model gives no valid Beta profile (a, b finite and positive) for "
                f"trajectories at positions {first_ids(np.flatnonzero(bad))}: check its "
                "coefficients and the covariates"
            )
        return a, b

    def _compose(self, P, eta_speed, n_frames, start, end, fs, dev=None):
        """Ragged trajectories: time, quat (n_total, 4), rows (the synthesis of _synthesis).

        ``dev``: optional within-curve deviations (R, n_grid, 3) on the grid of
        ``self._within``, added to each trajectory's curve (linear in relative
        time, as ``BezierRegressionResults._deviation``).
        """
        rows, i, t, _ = layout(n_frames)
        if eta_speed is None:
            fn = synth.profile_alpha(self.average_profile_t, self.average_profile)
        else:
            fn = synth.beta_alpha(*self._beta(eta_speed))
        basis = bezier.design_matrix(t, self.degree)
        deviation = None
        if dev is not None:
            deviation = interp_curves(dev, self._within.t, t, rows=rows)
        q = synth.compose(start, end, synth.clip_alpha(fn, rows, t), basis,
                          P.reshape(len(P), -1, 3), rows, deviation)
        return i / fs, q, rows

    def _duration_linear(self, exog, kind):
        if kind not in ("median", "mean", "smearing"):
            raise ValueError(f"kind must be 'median', 'mean' or 'smearing'; got {kind!r}")
        if self._duration is None:
            return None
        with np.errstate(over="ignore", invalid="ignore"):
            eta = self._duration.linear(exog)[:, 0]
        if kind == "median":
            return eta
        return eta + np.log(self._duration_factors[kind])

    @checked
    def predict(self, exog, start, end, fs=None, n_frames=None, kind="median"):
        """Predicted trajectories as a long DataFrame.

        Parameters
        ----------
        exog : pandas.DataFrame
            ``m`` rows of covariates (all columns any of the models uses);
            the index labels the trajectories.
        start, end : array_like, shape (4,) or (m, 4)
            Start and end orientations (quaternions ``[x, y, z, w]``).
        fs : float, optional
            Sampling rate; default the model's ``fs``.
        n_frames : int or array_like (m,), optional
            Fixed frame counts instead of ``round(duration * fs) + 1``.
        kind : {"median", "mean", "smearing"}
            Which predicted duration (see ``DurationResults.predict``).

        Returns
        -------
        pandas.DataFrame
            Columns ``trial, time, qx, qy, qz, qw``; ``time = i / fs``
            seconds from the start.

        Examples
        --------
        >>> from orientreg.residuals import SlerpResiduals
        >>> t = np.linspace(0, 1, 20)
        >>> Z = np.sin(np.pi * t)[None, :, None] * np.full((4, 1, 3), 0.2)
        >>> trials = pd.DataFrame({"duration": [0.9, 1.0, 1.1, 1.0],
        ...                        "beta_a": [2.0, 2.1, 1.9, 2.0], "beta_b": [2.0, 1.9, 2.1, 2.0]})
        >>> tm = TrajectoryModel.from_formulas(SlerpResiduals(Z, trials=trials))
        >>> frame = tm.predict(pd.DataFrame(index=["new"]), [0, 0, 0, 1], [0, 0, 0.6, 0.8])
        >>> len(frame), float(frame["time"].iloc[-1])  # median duration 1 s at 25 Hz
        (26, 1.0)
        >>> frame[["qx", "qy", "qz", "qw"]].iloc[-1].round(6).tolist()  # ends at the end orientation
        [0.0, 0.0, 0.6, 0.8]
        """
        fs = self.fs if fs is None else self._fs(fs)
        exog = as_rows(exog)
        m = len(exog)
        self._check_count(m)
        start = synth.unit_quaternions(start, m, "start")
        end = synth.unit_quaternions(end, m, "end")
        with np.errstate(over="ignore", invalid="ignore"):
            P = self._check_finite("shape", self._shape.linear(exog))
            eta_s = self._check_finite(
                "speed", None if self._speed is None else self._speed.linear(exog))
        n = self._frame_counts(self._duration_linear(exog, kind), n_frames, fs, m)
        time, q, rows = self._compose(P, eta_s, n, start, end, fs)
        return _frame(exog.index[rows], time, q)

    @checked
    def simulate(self, exog, start, end, n_sims=1, seed=None, fs=None, n_frames=None, within=True, *,
                 rng=None):
        """Simulated trajectories varying in shape, speed and duration.

        Each simulation draws, per row, control points ``P + e_P``, the speed
        model's linear predictor plus its residual and ``log`` duration plus
        its residual.  With a joint covariance (the default of
        :meth:`from_formulas`, see :mod:`orientreg.joint`) the three residuals
        are one draw ``N(0, joint_cov)``, so their correlation is kept;
        otherwise each is drawn from its own model's covariance, in that
        order from one generator.  With person-level covariances
        (``groups=`` of :meth:`from_formulas`) every row is a trial of a new
        person: after the joint draw, each level adds a random effect
        ``N(0, person_covs[term])`` shared by the rows with the same value(s)
        of the term's column(s) in ``exog`` (a row on its own without those
        columns), so a lone trial varies by the sum of the levels.  Coefficient
        uncertainty is not included (the timing results' own ``simulate``
        offers it); with the average profile the timing does not vary.

        Within-curve variation: when the model carries within-curve
        deviations (:mod:`orientreg.within`: a bundle of in-memory results,
        or a version-2 file), each simulated curve also gets a deviation
        drawn from their leading principal components, after the other draws.

        Parameters
        ----------
        exog, start, end, fs, n_frames
            As in :meth:`predict`.
        n_sims : int
        seed : None, int, numpy.random.SeedSequence or numpy.random.Generator
            As :func:`numpy.random.default_rng`; ``rng=`` is its deprecated name.
        within : bool, default True
            Add the within-curve deviations (if the model has them).

        Returns
        -------
        pandas.DataFrame
            Columns ``sim, trial, time, qx, qy, qz, qw``.

        Examples
        --------
        >>> from orientreg.residuals import SlerpResiduals
        >>> t = np.linspace(0, 1, 20)
        >>> Z = np.sin(np.pi * t)[None, :, None] * np.full((4, 1, 3), 0.2)
        >>> trials = pd.DataFrame({"duration": [0.9, 1.0, 1.1, 1.0],
        ...                        "beta_a": [2.0, 2.1, 1.9, 2.0], "beta_b": [2.0, 1.9, 2.1, 2.0]})
        >>> tm = TrajectoryModel.from_formulas(SlerpResiduals(Z, trials=trials))
        >>> sims = tm.simulate(pd.DataFrame(index=["new"]), [0, 0, 0, 1], [0, 0, 0.6, 0.8],
        ...                    n_sims=3, seed=0)
        >>> sims.columns.tolist()
        ['sim', 'trial', 'time', 'qx', 'qy', 'qz', 'qw']
        >>> sims["sim"].nunique()
        3
        """
        n_sims = integer(n_sims, "n_sims", 1)
        rng = synth.rng_from(seed, rng, "TrajectoryModel.simulate")
        fs = self.fs if fs is None else self._fs(fs)
        exog = as_rows(exog)
        m = len(exog)
        self._check_count(n_sims * m)
        start = synth.unit_quaternions(start, m, "start")
        end = synth.unit_quaternions(end, m, "end")
        with np.errstate(over="ignore", invalid="ignore"):
            P, eta_s, log_d = self._draw_vectors(exog, n_sims, rng)
        self._check_finite("shape", P)
        self._check_finite("speed", eta_s)
        if n_frames is not None:
            n_frames = np.tile(np.broadcast_to(np.asarray(n_frames), (m,)), n_sims)
        n = self._frame_counts(log_d, n_frames, fs, n_sims * m)
        dev = None
        if within and self._within is not None:
            dev = self._check_finite("within-curve deviation", self._within.draw(n_sims * m, rng))
        start, end = np.tile(start, (n_sims, 1)), np.tile(end, (n_sims, 1))
        time, q, rows = self._compose(P, eta_s, n, start, end, fs, dev)
        out = _frame(np.tile(exog.index, n_sims)[rows], time, q)
        out.insert(0, "sim", rows // m)
        return out

    def _draw_vectors(self, exog, n_sims, rng):
        """Control points, speed linear predictor and log duration of ``n_sims`` draws per row.

        From the joint covariance when the model has one (one draw of the whole
        vector), else block by block (shape, speed, duration) from one generator.
        """
        m = len(exog)
        if self._joint is not None:
            parts = [self._shape.linear(exog)] + [b.linear(exog) for b in (self._speed, self._duration)
                                                   if b is not None]
            draws = synth.mvn_draw(np.concatenate(parts, axis=1), self._joint, n_sims, rng)
            if self._person is not None:
                draws = draws + self._person_effects(exog, n_sims, rng)
            draws = draws.reshape(-1, draws.shape[-1])  # virtual row s * m + i
            split = np.split(draws, np.cumsum(self._joint_sizes())[:-1], axis=1)
            P = split[0]
            eta_s = split[1] if self._speed is not None else None
            log_d = split[-1][:, 0] if self._duration is not None else None
            return P, eta_s, log_d
        P = synth.mvn_draw(self._shape.linear(exog), self._shape.cov, n_sims, rng).reshape(n_sims * m, -1)
        eta_s = None
        if self._speed is not None:
            eta_s = synth.mvn_draw(self._speed.linear(exog), self._speed.cov, n_sims, rng).reshape(-1, 2)
        log_d = None
        if self._duration is not None:
            log_d = synth.mvn_draw(
                self._duration.linear(exog), self._duration.cov, n_sims, rng
            ).reshape(-1)
        return P, eta_s, log_d

    def _person_effects(self, exog, n_sims, rng):
        """Random effects (n_sims, m, k) of new people (and cells) for the rows of ``exog``.

        Rows with the same value(s) of a level's column(s) share that level's draw
        (``new_people=True`` of :meth:`MixedBezierRegressionResults.simulate`); without
        those columns every row is its own person (and cell).
        """
        columns = nested_columns([cols for _, cols, _ in self._person])
        return sum(synth.person_draws(exog, list(zip(columns, [c for _, _, c in self._person])), n_sims, rng))

    @checked
    def simulate_joint(self, exog, n_sims=1, seed=None):
        """Draws of the joint vector (control points, speed parameters, log duration) per row.

        Parameters
        ----------
        exog : pandas.DataFrame
            ``m`` rows of covariates.
        n_sims : int
        seed : int, SeedSequence or Generator, optional

        Returns
        -------
        pandas.DataFrame
            ``n_sims * m`` rows (index ``(sim, row)``), columns ``P1_x, ...``,
            then the speed model's linear-predictor columns and
            ``log(duration)`` for the models present: the same numbers
            :meth:`simulate` draws (with the joint covariance when the model
            has one, else each block independently).

        Examples
        --------
        >>> from orientreg.residuals import SlerpResiduals
        >>> rng = np.random.default_rng(0)
        >>> t = np.linspace(0, 1, 20)
        >>> Z = np.sin(np.pi * t)[None, :, None] * rng.normal(0.2, 0.05, (30, 1, 3))
        >>> trials = pd.DataFrame({"duration": rng.uniform(0.9, 1.1, 30),
        ...                        "beta_a": rng.uniform(1.8, 2.2, 30), "beta_b": 2.0})
        >>> tm = TrajectoryModel.from_formulas(SlerpResiduals(Z, trials=trials))
        >>> tm.simulate_joint(pd.DataFrame(index=["new"]), n_sims=2, seed=0).shape
        (2, 6)
        """
        n_sims = integer(n_sims, "n_sims", 1)
        rng = np.random.default_rng(seed)
        exog = as_rows(exog)
        m = len(exog)
        P, eta_s, log_d = self._draw_vectors(exog, n_sims, rng)
        cols = [f"P{k}_{c}" for k in range(1, P.shape[1] // 3 + 1) for c in "xyz"]
        blocks = [P]
        if eta_s is not None:
            names = SPEED_SCALES[self.speed_scale] if self.speed_scale in SPEED_SCALES else ("s1", "s2")
            cols += [str(c) for c in names]
            blocks.append(eta_s)
        if log_d is not None:
            cols.append("log(duration)")
            blocks.append(log_d[:, None])
        index = pd.MultiIndex.from_arrays([np.repeat(np.arange(n_sims), m), np.tile(exog.index, n_sims)],
                                          names=["sim", exog.index.name or "row"])
        return pd.DataFrame(np.concatenate(blocks, axis=1), index=index, columns=cols)

    @checked
    def prediction_band(self, exog, level=0.95, kind="pointwise", n_sims=2000, seed=None,
                        n_points=50, cones=False, within=True):
        """Band for the slerp-residual curve of a new trial (see :mod:`orientreg.bands`).

        Parameters
        ----------
        exog : pandas.DataFrame
            ``m`` rows of covariates.
        level : float, default 0.95
        kind : {"pointwise", "simultaneous"}, default "pointwise"
        n_sims : int, default 2000
        seed : int, SeedSequence or Generator, optional
        n_points : int, default 50
            Grid ``k / (n_points - 1)`` of relative time.
        cones : bool, default False
            Also the orientation cones.
        within : bool, default True
            Add within-curve deviations drawn from their principal components
            (:mod:`orientreg.within`), when the model has them.

        Returns
        -------
        orientreg.bands.PredictionBand

        Notes
        -----
        The curves are drawn as :meth:`simulate` draws the shape: control
        points ``N(P, cov_resid)`` of the shape model (with person levels,
        ``groups=`` of :meth:`from_formulas`: the shape block of the trial-level
        plus person-level covariances, a new person's trial), without coefficient
        uncertainty, plus (``within``) a Gaussian within-curve deviation with
        the training deviations' mean and leading covariance; the in-memory
        results' ``prediction_band(parameter_uncertainty=False)`` bootstraps
        the deviations themselves.

        Examples
        --------
        >>> from orientreg.residuals import SlerpResiduals
        >>> rng = np.random.default_rng(0)
        >>> t = np.linspace(0, 1, 20)
        >>> Z = np.sin(np.pi * t)[None, :, None] * rng.normal(0.2, 0.05, (30, 1, 3))
        >>> trials = pd.DataFrame({"duration": rng.uniform(0.9, 1.1, 30),
        ...                        "beta_a": rng.uniform(1.8, 2.2, 30), "beta_b": 2.0})
        >>> tm = TrajectoryModel.from_formulas(SlerpResiduals(Z, trials=trials))
        >>> band = tm.prediction_band(pd.DataFrame(index=["new"]), kind="simultaneous", seed=0)
        >>> band.upper.shape
        (1, 50, 3)
        """
        exog = as_rows(exog)
        n_points = integer(n_points, "n_points", 3)
        n_sims = integer(n_sims, "n_sims", 1)
        work([n_sims, len(exog), n_points, 3], "n_sims x rows x n_points x 3 simulated values",
             "lower n_sims or n_points, or ask for fewer rows at a time")
        t = np.linspace(0.0, 1.0, n_points)
        basis = bezier.design_matrix(t, self.degree)
        P = self._shape.linear(exog)
        dev = self._within.on_grid(t) if (within and self._within is not None) else None
        cov = self._shape.cov
        if self._person is not None:  # a new person's trial: all levels
            cov = self._total_cov()[:cov.shape[0], :cov.shape[0]]
        draws = _bands.draw_curves(P, cov, basis, n_sims, seed=seed, within=dev)
        mean = np.einsum("nk,mkc->mnc", basis, P.reshape(len(P), -1, 3))
        return _bands.band_from_draws(mean, draws, t, level=level, kind=kind, cones=cones,
                                      index=exog.index)

    # ------------------------------------------------------------ extrapolation
    def _part_designs(self):
        """Per part (shape, speed, duration present): its design as a plain recipe, or None.

        From the file (a loaded model) or from the fitted results' designs
        (:func:`orientreg.formula.design_spec`), so that both build the
        design of new rows by the same arithmetic
        (:func:`orientreg.formula.design_matrix_from_spec`) and give identical
        leverages.
        """
        cached = self.__dict__.get("_designs")
        if cached is None:
            if self._spec is not None:
                cached = {name: self._spec[name]["design"] for name in ("shape", "speed", "duration")
                          if self._spec.get(name) is not None}
            else:
                cached = {}
                for name, res in (("shape", self.shape), ("speed", self.speed),
                                  ("duration", self.duration)):
                    if res is None:
                        continue
                    info = _shape_design_info(res) if name == "shape" else res.design_info
                    form = _shape_formula(res) if name == "shape" else res.formula
                    try:
                        cached[name] = design_spec(info, form)
                    except ValueError:  # a transformed covariate: patsy builds the rows
                        cached[name] = ("patsy", info, form)
            self.__dict__["_designs"] = cached
        return cached

    def _extrapolation_parts(self, exog):
        if not self._training:
            return None
        rows = as_rows(exog)
        parts = []
        for name, design in self._part_designs().items():
            if name not in self._training:
                continue
            if isinstance(design, tuple):
                X = design_for(rows, design[1], list(design[1].column_names), design[2])[0]
            else:
                X = design_matrix_from_spec(design, rows)
            parts.append((name, self._training[name], X, rows))
        return rows.index, parts

    def _predicted_curves(self, exog):
        P = self._shape.linear(as_rows(exog))
        basis = bezier.design_matrix(np.linspace(0.0, 1.0, 50), self.degree)
        return np.einsum("nk,mkc->mnc", basis, P.reshape(len(P), -1, 3))

    def extrapolation(self, exog):
        """How far new covariate rows lie from the training data of each part.

        Parameters
        ----------
        exog : pandas.DataFrame
            New rows (all columns any of the models uses).

        Returns
        -------
        orientreg.extrapolation.Extrapolation
            Leverages per part (``shape``, ``speed``, ``duration``) against
            their largest training leverage, numeric covariates against their
            training ranges, cells of factor levels; identical for a model
            and the same model saved and loaded (the file's ``training``
            section).

        Raises
        ------
        ValueError
            A model read from a file without a ``training`` section.

        Examples
        --------
        >>> from orientreg.residuals import SlerpResiduals
        >>> t = np.linspace(0, 1, 20)
        >>> Z = np.sin(np.pi * t)[None, :, None] * np.full((4, 1, 3), 0.2)
        >>> trials = pd.DataFrame({"duration": [0.9, 1.0, 1.1, 1.0], "h": [1.6, 1.7, 1.8, 1.7],
        ...                        "beta_a": [2.0, 2.1, 1.9, 2.0], "beta_b": [2.0, 1.9, 2.1, 2.0]})
        >>> tm = TrajectoryModel.from_formulas(SlerpResiduals(Z, trials=trials), duration="~ h")
        >>> tm.extrapolation(pd.DataFrame({"h": [1.7, 2.4]})).extrapolated.tolist()
        [False, True]
        """
        return super().extrapolation(exog)

    # ------------------------------------------------------------ the file
    def to_dict(self):
        """The model as a plain, JSON-ready dict (see ``docs/timing.rst``).

        Returns
        -------
        dict
            Keys ``format, format_version, orientreg_version, conventions, fs,
            shape, speed, average_profile, duration``; lists and numbers only.

        Examples
        --------
        >>> from orientreg.residuals import SlerpResiduals
        >>> t = np.linspace(0, 1, 20)
        >>> Z = np.sin(np.pi * t)[None, :, None] * np.full((4, 1, 3), 0.2)
        >>> trials = pd.DataFrame({"duration": [0.9, 1.0, 1.1, 1.0],
        ...                        "beta_a": [2.0, 2.1, 1.9, 2.0], "beta_b": [2.0, 1.9, 2.1, 2.0]})
        >>> tm = TrajectoryModel.from_formulas(SlerpResiduals(Z, trials=trials))
        >>> spec = tm.to_dict()
        >>> spec["format"], spec["shape"]["response"], spec["speed"]["scale"]
        ('orientreg-trajectory-model', ['P1_x', 'P1_y', 'P1_z'], 'log')
        """
        if self._spec is not None:
            return json.loads(json.dumps(self._spec))
        shape = self.shape
        cols = [str(c) for c in getattr(shape.params, "columns", [])] or [
            f"P{k}_{c}" for k in range(1, self.degree) for c in "xyz"
        ]
        out = {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "orientreg_version": __version__,
            "conventions": dict(_CONVENTIONS),
            "fs": self.fs,
            "shape": {
                "degree": self.degree,
                "basis": self.basis,
                "response": cols,
                "design": design_spec(_shape_design_info(shape), _shape_formula(shape)),
                "coefficients": np.asarray(shape.params, dtype=float).tolist(),
                "cov_resid": np.asarray(shape.cov_resid, dtype=float).tolist(),
            },
            "speed": None,
            "average_profile": (
                None
                if self.average_profile is None
                else {"t": self.average_profile_t.tolist(), "alpha": self.average_profile.tolist()}
            ),
            "duration": None,
        }
        if self.speed is not None:
            sp = self.speed
            out["speed"] = {
                "scale": sp.scale,
                "response": list(SPEED_SCALES[sp.scale]),
                "design": design_spec(sp.design_info, sp.formula),
                "coefficients": sp.params.to_numpy().tolist(),
                "cov_resid": sp.cov_resid.to_numpy().tolist(),
                "cov_params": sp.cov_params.to_numpy().tolist(),
            }
        if self.duration is not None:
            du = self.duration
            out["duration"] = {
                "response": "log(duration)",
                "design": design_spec(du.design_info, du.formula),
                "coefficients": du.params.to_numpy().tolist(),
                "sigma2": du.sigma2,
                "smearing_factor": du.smearing_factor,
                "cov_params": du.cov_params.to_numpy().tolist(),
            }
        if self._training:
            out["training"] = json.loads(json.dumps(self._training))
        _joint_to_dict(self, out)
        return out

    def save(self, path):
        """Write the model to a JSON file at ``path`` (format in ``docs/timing.rst``).

        Parameters
        ----------
        path : str or path-like

        Examples
        --------
        >>> from orientreg.residuals import SlerpResiduals
        >>> t = np.linspace(0, 1, 20)
        >>> Z = np.sin(np.pi * t)[None, :, None] * np.full((4, 1, 3), 0.2)
        >>> trials = pd.DataFrame({"duration": [0.9, 1.0, 1.1, 1.0],
        ...                        "beta_a": [2.0, 2.1, 1.9, 2.0], "beta_b": [2.0, 1.9, 2.1, 2.0]})
        >>> tm = TrajectoryModel.from_formulas(SlerpResiduals(Z, trials=trials))
        >>> import os, tempfile
        >>> path = os.path.join(tempfile.mkdtemp(), "model.json")
        >>> tm.save(path)
        >>> new = pd.DataFrame(index=["new"])
        >>> TrajectoryModel.load(path).predict(new, [0, 0, 0, 1], [0, 0, 0.6, 0.8]).equals(
        ...     tm.predict(new, [0, 0, 0, 1], [0, 0, 0.6, 0.8]))
        True
        """
        with open(path, "w", encoding="utf-8") as fh:
            json.dump(self.to_dict(), fh, indent=1, allow_nan=False)
            fh.write("\n")

    @classmethod
    def from_dict(cls, spec):
        """Rebuild a predictor from :meth:`to_dict` output (no fitted results).

        Parameters
        ----------
        spec : dict
            The file's content (format in ``docs/timing.rst``).

        Returns
        -------
        TrajectoryModel
            Predicts and simulates from ``spec`` alone; ``shape``, ``speed``
            and ``duration`` (the fitted results) are None.

        Raises
        ------
        ValueError
            Anything that is not the documented format, named by its key
            path: another format or version, missing keys, wrong types,
            non-finite numbers, sizes that do not match the design and the
            degree, covariances that are not symmetric positive
            semidefinite, a basis other than ``"bezier"``, an unknown speed
            scale, neither a speed model nor an average profile (see
            :mod:`orientreg._model_schema`).

        Examples
        --------
        >>> from orientreg.residuals import SlerpResiduals
        >>> t = np.linspace(0, 1, 20)
        >>> Z = np.sin(np.pi * t)[None, :, None] * np.full((4, 1, 3), 0.2)
        >>> trials = pd.DataFrame({"duration": [0.9, 1.0, 1.1, 1.0],
        ...                        "beta_a": [2.0, 2.1, 1.9, 2.0], "beta_b": [2.0, 1.9, 2.1, 2.0]})
        >>> tm = TrajectoryModel.from_formulas(SlerpResiduals(Z, trials=trials))
        >>> TrajectoryModel.from_dict(tm.to_dict())
        <TrajectoryModel: degree=2, speed=model, duration=model>
        """
        check_model_document(spec)  # the whole document, before anything is built
        try:
            copy = json.loads(json.dumps(spec, allow_nan=False))
        except (RecursionError, ValueError, TypeError) as err:
            raise ValueError(f"model file: its extra entries are not plain JSON ({err})") from None
        sh, sp, du = spec["shape"], spec.get("speed"), spec.get("duration")
        avg = spec.get("average_profile")
        self = cls._from_parts(
            spec=copy,
            fs=spec["fs"],
            average=(None, None) if avg is None else (avg["alpha"], avg["t"]),
            degree=int(sh["degree"]),
            basis=sh["basis"],
            shape_linear=_Linear(sh["design"], sh["coefficients"], sh["cov_resid"]),
            speed_linear=None if sp is None else _Linear(sp["design"], sp["coefficients"],
                                                         sp["cov_resid"]),
            speed_scale=None if sp is None else check_speed_scale(sp["scale"]),
            duration_linear=None if du is None else _Linear(du["design"], du["coefficients"],
                                                            [[du["sigma2"]]]),
            duration_factors=None if du is None else {
                "mean": float(np.exp(du["sigma2"] / 2)),
                "smearing": float(du["smearing_factor"]),
            },
        )
        self._training = copy.get("training") or {}
        _joint_from_dict(self, spec)
        return self

    @classmethod
    def load(cls, path):
        """Read a model saved by :meth:`save`; it predicts from the file alone.

        Parameters
        ----------
        path : str or path-like

        Returns
        -------
        TrajectoryModel
            As :meth:`from_dict` of the file's content.

        Examples
        --------
        See :meth:`save`.
        """
        with open(path, "rb") as fh:
            raw = fh.read(MAX_FILE_BYTES + 1)
        if len(raw) > MAX_FILE_BYTES:
            raise ValueError(f"{path!r} is larger than {MAX_FILE_BYTES} bytes: not a model file")
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as err:
            raise ValueError(f"{path!r} is not UTF-8 text: {err}") from None
        try:
            return cls.from_dict(parse_model_json(text))
        except ValueError as err:
            raise ValueError(f"{path!r}: {err}") from None

    def __repr__(self):
        parts = [f"degree={self.degree}", "speed=" + ("model" if self._speed else "average")]
        parts.append("duration=" + ("model" if self._duration else "none"))
        if getattr(self, "_person", None) is not None:
            parts.append("people=" + "+".join(term for term, _, _ in self._person))
        return f"<TrajectoryModel: {', '.join(parts)}>"


def _training_of(shape, speed, duration):
    """Per part, what the extrapolation check needs of its training data (plain dicts)."""
    out = {}
    for name, res in (("shape", shape), ("speed", speed), ("duration", duration)):
        mod = getattr(res, "model", None)
        exog = getattr(mod, "exog", None)
        if exog is None:
            continue
        trials = getattr(mod, "trials", None)
        if not isinstance(trials, pd.DataFrame):
            trials = getattr(getattr(mod, "data", None), "trials", None)
        info = _shape_design_info(res) if name == "shape" else res.design_info
        out[name] = training_summary(np.asarray(exog, dtype=float), trials, info,
                                     [str(c) for c in getattr(exog, "columns", [])] or None)
    return out


def _joint_to_dict(model, out):
    """Add the version-2 parts to a file dict: within-curve components and joint covariance."""
    if getattr(model, "_within", None) is not None:
        out["format_version"] = 2
        out["within"] = model._within.to_dict()
    if getattr(model, "_joint", None) is None:
        return
    out["format_version"] = 2
    out["joint_cov"] = {
        "blocks": ["shape"] + [name for name, b in (("speed", model._speed), ("duration", model._duration))
                               if b is not None],
        "cov": np.asarray(model._joint, dtype=float).tolist(),
    }
    if getattr(model, "_person", None) is not None:
        out["person_covs"] = {term: cov.tolist() for term, _, cov in model._person}


def _joint_from_dict(model, spec):
    """Read ``within``, ``joint_cov`` and ``person_covs`` of a version-2 file (a version-1 file has none)."""

    model._joint = model._within = model._person = None
    wd = spec.get("within")
    if wd is not None:
        if spec.get("format_version") != 2:
            raise ValueError("within needs format_version 2")
        model._within = WithinComponents.from_dict(wd)
    jc = spec.get("joint_cov")
    if jc is None:
        return
    if spec.get("format_version") != 2:
        raise ValueError("joint_cov needs format_version 2")
    if not isinstance(jc, dict) or "cov" not in jc:
        raise ValueError("joint_cov must be a dict with key 'cov'")
    model._set_joint(jc["cov"])
    if spec.get("person_covs") is not None:
        model._set_person(spec["person_covs"])


def _frame(labels, time, q):
    return pd.DataFrame(
        {"trial": labels, "time": time, "qx": q[:, 0], "qy": q[:, 1], "qz": q[:, 2], "qw": q[:, 3]}
    )
