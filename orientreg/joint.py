"""Joint residual covariance of shape, speed and duration: one covariance for all three.

The shape regression (interior control points), the speed-profile model
(``log a, log b`` or the mean/concentration scale) and the duration model
(``log duration``) are fitted on the same trials.  Their residuals are
correlated (on the synthetic grasp study ``P1_y`` with ``log a`` about -0.3),
and drawing them independently loses that.  :func:`joint_residual_cov` stacks
the three models' residuals trial by trial into one matrix ``E`` (n, p + 3)
and estimates one covariance

.. math:: \\Sigma_{ij} = E_i^\\top E_j / \\sqrt{\\nu_i \\nu_j},

with ``nu`` the residual degrees of freedom of the model each column belongs
to.  Its diagonal blocks are exactly the models' own residual covariances
(``cov_resid``, ``cov_resid`` of the speed model, ``sigma2``), so each model's
marginal distribution is unchanged; it is positive semi-definite (a scaled
Gram matrix).  With the same design for all three models this is the
residual covariance of one multivariate regression of all ``p + 3``
responses; with different designs it is the usual estimate of a seemingly
unrelated regression's residual covariance from per-equation least squares.

With random person effects (:func:`joint_person_covs`) the same stacked
per-trial vector ``(control points, speed parameters, log duration)`` is
fitted as one multivariate mixed model (the REML machinery of
:class:`orientreg.mixed.MixedBezierRegression` on that response), giving one
covariance per grouping term (person, person-by-task cell) and one of the
trial level; a new person's trial varies by their sum.
"""

import numpy as np
import pandas as pd

from orientreg.mixed import MixedBezierRegression
from orientreg.results import BezierRegressionResults
from orientreg.timing import DurationResults, SpeedProfileResults

__all__ = ["joint_residual_cov", "joint_person_covs"]


def _check_models(shape, speed, duration):
    """The one check of the three arguments: each a fitted results of its kind (the
    argument order is shape, speed, duration; a swap is named, not an AttributeError)."""
    for name, res, cls in (("shape", shape, BezierRegressionResults),
                           ("speed", speed, SpeedProfileResults),
                           ("duration", duration, DurationResults)):
        if (res is not None or name == "shape") and not isinstance(res, cls):
            raise ValueError(
                f"{name} must be a fitted {cls.__name__} (the arguments are shape, speed, "
                f"duration, in that order); got {type(res).__name__}"
            )


def _block(res, kind):
    """Residual matrix (n, k), column names, residual df and trial index of one model."""
    if kind == "shape":
        r = np.asarray(res.resid, dtype=float)
        E = r.reshape(r.shape[0], -1)
        names = [str(c) for c in res.params.columns]
        index = res.model.data.trials.index
    elif kind == "speed":
        E = res.resid.to_numpy(dtype=float)
        names = [str(c) for c in res.resid.columns]
        index = res.resid.index
    else:
        E = res.resid.to_numpy(dtype=float)[:, None]
        names = ["log(duration)"]
        index = res.resid.index
    return E, names, float(res.df_resid), index


def joint_residual_cov(shape, speed=None, duration=None):
    """One residual covariance of the control points, the speed parameters and log duration.

    Parameters
    ----------
    shape : BezierRegressionResults
    speed : SpeedProfileResults, optional
    duration : DurationResults, optional
        Fitted on the same trials, in the same order.

    Returns
    -------
    pandas.DataFrame, shape (p + 2 + 1, p + 2 + 1)
        Rows and columns ``P1_x, ..., log_a, log_b, log(duration)`` (the
        blocks of the models given).

    Examples
    --------
    >>> from orientreg.model import BezierRegression
    >>> from orientreg.residuals import SlerpResiduals
    >>> from orientreg.timing import DurationModel, SpeedProfileModel
    >>> rng = np.random.default_rng(0)
    >>> t = np.linspace(0, 1, 20)
    >>> amp = rng.normal(0.2, 0.05, (40, 1, 3))
    >>> trials = pd.DataFrame({"duration": np.exp(amp[:, 0, 0]), "beta_a": 2 + amp[:, 0, 1],
    ...                        "beta_b": rng.uniform(2, 3, 40)})
    >>> sr = SlerpResiduals(np.sin(np.pi * t)[None, :, None] * amp, trials=trials)
    >>> shape = BezierRegression.from_formula("~ 1", sr).fit()
    >>> cov = joint_residual_cov(shape, SpeedProfileModel.from_formula("~ 1", sr).fit(),
    ...                          DurationModel.from_formula("~ 1", sr).fit())
    >>> cov.shape
    (6, 6)
    >>> bool(np.allclose(cov.iloc[:3, :3], shape.cov_resid))
    True
    """
    _check_models(shape, speed, duration)
    blocks = [_block(shape, "shape")]
    if speed is not None:
        blocks.append(_block(speed, "speed"))
    if duration is not None:
        blocks.append(_block(duration, "duration"))
    n = blocks[0][0].shape[0]
    index = blocks[0][3]
    for E, names, _, idx in blocks[1:]:
        if E.shape[0] != n or not np.array_equal(np.asarray(idx), np.asarray(index)):
            raise ValueError(
                f"the models were not fitted on the same trials in the same order "
                f"({names[0]}...: {E.shape[0]} trials, shape model: {n})"
            )
    E = np.concatenate([b[0] for b in blocks], axis=1)
    scale = np.concatenate([np.full(b[0].shape[1], 1.0 / np.sqrt(b[2])) for b in blocks])
    S = (E.T @ E) * np.outer(scale, scale)
    names = [x for b in blocks for x in b[1]]
    return pd.DataFrame(S, index=names, columns=names)


def _stacked_response(shape, speed=None, duration=None):
    """Per-trial responses (n, p + 2 + 1) of the models given, their names, and the design."""
    mod = shape.model
    X = np.asarray(mod.exog, dtype=float)
    index = mod.data.trials.index
    blocks = [np.asarray(mod.endog, dtype=float)]
    names = [str(c) for c in mod.endog_names]
    for what, res in (("speed", speed), ("duration", duration)):
        if res is None:
            continue
        m = res.model
        Xo = np.asarray(m.exog, dtype=float)
        if Xo.shape != X.shape or not np.array_equal(Xo, X):
            raise ValueError(
                f"a joint mixed model needs one fixed-effects design for shape, speed and "
                f"duration; the {what} formula {res.formula!r} gives another design than the "
                f"shape formula {getattr(mod, 'formula', None)!r}: give the same formula"
            )
        if not np.array_equal(np.asarray(m.endog.index), np.asarray(index)):
            raise ValueError(f"the {what} model was not fitted on the shape model's trials in order")
        Y = np.asarray(m.endog, dtype=float)
        blocks.append(Y.reshape(len(Y), -1))
        names += ([str(c) for c in m.endog.columns] if Y.ndim == 2 else ["log(duration)"])
    return np.concatenate(blocks, axis=1), names


def _joint_estimates(model, extra, llf, reml, info):
    """The estimates of the joint mixed model as :func:`joint_person_covs` returns them."""
    names = model.endog_names
    covs = [extra["Su"]] + ([extra["Sv"]] if len(model.groups) == 2 else [])
    frame = lambda c: pd.DataFrame(c, index=names, columns=names)  # noqa: E731
    return {"cov_re": {g: frame(c) for g, c in zip(model.groups, covs)},
            "cov_resid": frame(extra["Se"]), "llf": llf, "converged": info["converged"],
            "params": pd.DataFrame(extra["B"], index=model.exog_names, columns=names)}


def joint_person_covs(shape, speed=None, duration=None, groups=("subject",), reml=True):
    """Person-level and trial-level covariances of the joint vector: one multivariate mixed model.

    Parameters
    ----------
    shape : BezierRegressionResults
    speed : SpeedProfileResults, optional
    duration : DurationResults, optional
        Fitted on the same trials, in the same order, with the same design
        (one formula for all three).
    groups : str or list of str
        One or two nested grouping terms of the trial table, as
        :class:`~orientreg.mixed.MixedBezierRegression` takes them, e.g.
        ``["subject", "subject:task"]``.
    reml : bool, default True

    Returns
    -------
    dict
        ``cov_re`` (dict grouping term -> DataFrame (q, q)), ``cov_resid``
        (the trial level, DataFrame (q, q)), ``params`` (GLS fixed effects),
        ``llf``, ``converged``; rows and columns ``P1_x, ..., log_a, log_b,
        log(duration)`` for the models given.

    Notes
    -----
    The response of trial ``j`` is the vector ``y_j`` of its fitted control
    points, its speed parameters on the speed model's scale and its log
    duration (the per-trial responses of the three models);
    ``y_j = B' x_j + u_i + v_ic + e_j`` with unstructured covariances
    (:mod:`orientreg.mixed`), fitted by the same (RE)ML code as
    :class:`~orientreg.mixed.MixedBezierRegression`.  With ``speed`` and
    ``duration`` None this is that model's fit of the control points.

    Examples
    --------
    >>> from orientreg.mixed import _example_data
    >>> from orientreg.model import BezierRegression
    >>> from orientreg.timing import DurationModel
    >>> sr = _example_data()
    >>> rng = np.random.default_rng(1)
    >>> sr.trials["duration"] = np.exp(rng.normal(0, 0.1, len(sr.trials)))
    >>> out = joint_person_covs(BezierRegression.from_formula("~ C(task)", sr).fit(),
    ...                         duration=DurationModel.from_formula("~ C(task)", sr).fit())
    >>> out["cov_re"]["subject"].shape
    (4, 4)
    """
    _check_models(shape, speed, duration)
    Y, names = _stacked_response(shape, speed, duration)
    endog = pd.DataFrame(Y, index=shape.model.endog.index, columns=names)
    mod = MixedBezierRegression.from_response(shape.model, groups, endog, _joint_estimates)
    return mod.fit(reml=reml)
