"""orientreg: statistical modelling of orientation trajectories.

The method of Faraway & Choe (2009), *Modelling orientation trajectories*,
Statistical Modelling 9(1), 51-68: orientations as unit quaternions, the
deviation of each trial from the slerp between its endpoints (the *slerp
residual*) in the tangent space, low-degree Bezier curves fitted to it, and a
multivariate regression of the control points on subject and task factors.
"""

from orientreg._version import __version__
from orientreg import quaternion

__all__ = ["__version__", "quaternion"]
