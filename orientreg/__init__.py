"""orientreg: statistical modelling of orientation trajectories.

The method of Faraway & Choe (2009), *Modelling orientation trajectories*,
Statistical Modelling 9(1), 51-68: orientations as unit quaternions, the
deviation of each trial from the slerp between its endpoints (the *slerp
residual*) in the tangent space, low-degree Bezier curves fitted to it, and a
multivariate regression of the control points on subject and task factors.

Examples
--------
>>> import orientreg as orr
>>> float(orr.quaternion.angle(orr.quaternion.expmap([0.0, 0.0, 0.5])))
0.5
"""

from orientreg._version import __version__
from orientreg import quaternion, frames, speed, residuals, trajectory, bezier, spherical, diagnostics
from orientreg import formula, timing, predictor, datasets, io, cycles, plotting, report
from orientreg import bands
from orientreg.bands import PredictionBand
from orientreg import coverage, joint, within
from orientreg.coverage import CoverageResults, prediction_coverage
from orientreg import contrast, curvetest
from orientreg import mixed
from orientreg.speed import BetaSpeedProfile
from orientreg.residuals import SlerpResiduals
from orientreg.trajectory import TrajectorySet
from orientreg.bezier import BezierCurves
from orientreg.model import BezierRegression
from orientreg.results import BezierRegressionResults, MarginalityWarning
from orientreg.diagnostics import ErrorTable, compare_models, error_table
from orientreg.timing import DurationModel, SpeedProfileModel
from orientreg.predictor import TrajectoryModel
from orientreg.io import read_c3d
from orientreg.formula import quote_name
from orientreg.cycles import cluster_orientation, segment_cycles
from orientreg.spherical import SphericalBezierRegression, SphericalBezierRegressionResults
from orientreg.curvetest import curve_test, curve_posthoc, CurveTestResults
from orientreg.mixed import MixedBezierRegression, MixedBezierRegressionResults
from orientreg.mixed import MixedSpec
from orientreg import extrapolation
from orientreg.extrapolation import DistortionWarning, ExtrapolationWarning

__all__ = [
    "__version__",
    "quaternion",
    "frames",
    "speed",
    "residuals",
    "trajectory",
    "bezier",
    "spherical",
    "diagnostics",
    "formula",
    "timing",
    "predictor",
    "datasets",
    "io",
    "cycles",
    "plotting",
    "report",
    "mixed",
    "bands",
    "PredictionBand",
    "coverage",
    "joint",
    "within",
    "CoverageResults",
    "prediction_coverage",
    "BetaSpeedProfile",
    "SlerpResiduals",
    "TrajectorySet",
    "BezierCurves",
    "BezierRegression",
    "BezierRegressionResults",
    "MarginalityWarning",
    "extrapolation",
    "ExtrapolationWarning",
    "DistortionWarning",
    "SphericalBezierRegression",
    "SphericalBezierRegressionResults",
    "MixedBezierRegression",
    "MixedBezierRegressionResults",
    "MixedSpec",
    "ErrorTable",
    "error_table",
    "compare_models",
    "SpeedProfileModel",
    "DurationModel",
    "TrajectoryModel",
    "read_c3d",
    "quote_name",
    "cluster_orientation",
    "segment_cycles",
    "curvetest",
    "contrast",
    "curve_test",
    "curve_posthoc",
    "CurveTestResults",
]
