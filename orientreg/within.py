"""Within-curve deviations in compact form: leading principal components and their variances.

A fitted Bezier regression leaves, for every training trial, a *within-curve
deviation* ``D_l(u) = Z_l(u) - C(u; P_l)``: its residual curve minus its own
least-squares Bezier fit (zero at both ends).  ``BezierRegressionResults``
adds a bootstrapped one to every simulated curve.  A saved model cannot carry
all of them (100k trials of 50 x 3 numbers), so it carries their **leading
principal components**: the mean deviation ``m(u)``, the ``K`` leading
eigen-curves ``phi_j(u)`` of their covariance and the variances ``lambda_j``
of the scores, with ``K`` the fewest components that explain 99% of the
deviations' total variance (at most 20).  A new deviation is drawn as

.. math:: D(u) = m(u) + \\sum_{j \\le K} \\sqrt{\\lambda_j} z_j \\phi_j(u),
          \\qquad z_j \\sim N(0, 1),

a Gaussian with the deviations' mean and (truncated) covariance; the
bootstrap keeps their real, non-Gaussian shape, so the two agree in mean and
covariance, not in every detail.  The size is ``(K + 1) n_points 3 + K``
numbers whatever the number of trials (at most 3,080 numbers for 50 points,
about 60 kB of JSON; the same at 1088 and at 100k trials).
"""

import numpy as np

from orientreg._ragged import interp_curves

__all__ = ["WithinComponents", "within_components", "interp_curves"]


class WithinComponents:
    """Mean, leading components and score variances of within-curve deviations.

    Attributes
    ----------
    t : ndarray, shape (n_points,)
    mean : ndarray, shape (n_points, 3)
    components : ndarray, shape (K, n_points, 3)
        Orthonormal (as flattened vectors).
    variances : ndarray, shape (K,)
    explained : float
        Fraction of the deviations' total variance the components carry.

    Examples
    --------
    >>> t = np.linspace(0, 1, 11)
    >>> D = np.sin(2 * np.pi * t)[None, :, None] * np.random.default_rng(0).normal(0, 0.01, (200, 1, 3))
    >>> wc = within_components(D, t)
    >>> wc.components.shape[0], round(wc.explained, 3)
    (3, 1.0)
    >>> wc.draw(5, np.random.default_rng(1)).shape
    (5, 11, 3)
    """

    def __init__(self, t, mean, components, variances, explained=1.0):
        self.t = np.asarray(t, dtype=float)
        self.mean = np.asarray(mean, dtype=float)
        self.components = np.asarray(components, dtype=float).reshape(-1, self.t.size, 3)
        self.variances = np.asarray(variances, dtype=float).reshape(-1)
        self.explained = float(explained)
        if self.mean.shape != (self.t.size, 3) or self.components.shape[0] != self.variances.size:
            raise ValueError(
                f"within components: mean must be ({self.t.size}, 3) and one variance per "
                f"component; got {self.mean.shape}, {self.components.shape}, {self.variances.shape}"
            )
        if not (np.all(np.isfinite(self.components)) and np.all(np.isfinite(self.mean))
                and np.all(np.isfinite(self.variances)) and np.all(self.variances >= 0)):
            raise ValueError("within components must be finite, with non-negative variances")

    def draw(self, n, rng):
        """``n`` deviations on the grid ``t``: (n, n_points, 3)."""
        z = rng.standard_normal((n, self.variances.size)) * np.sqrt(self.variances)
        return self.mean + np.einsum("nj,jkc->nkc", z, self.components)

    def on_grid(self, t):
        """The same components linearly interpolated onto another grid ``t`` (zero ends kept)."""
        t = np.asarray(t, dtype=float)
        if t.shape == self.t.shape and np.array_equal(t, self.t):
            return self
        return WithinComponents(t, interp_curves(self.mean[None], self.t, t)[0],
                                interp_curves(self.components, self.t, t), self.variances,
                                self.explained)

    def to_dict(self):
        """Plain lists for the JSON file."""
        return {"t": self.t.tolist(), "mean": self.mean.tolist(),
                "components": self.components.tolist(), "variances": self.variances.tolist(),
                "explained": self.explained}

    @classmethod
    def from_dict(cls, d):
        """Read :meth:`to_dict`'s output (validated)."""
        if not isinstance(d, dict) or not {"t", "mean", "components", "variances"} <= set(d):
            raise ValueError("within must be a dict with keys t, mean, components, variances")
        return cls(d["t"], d["mean"], d["components"], d["variances"], d.get("explained", 1.0))


def within_components(within, t, explained=0.99, max_components=20):
    """Leading principal components of within-curve deviations.

    Parameters
    ----------
    within : array_like, shape (n_trials, n_points, 3)
        The deviations (``BezierRegressionResults._within``).
    t : array_like, shape (n_points,)
    explained : float, default 0.99
        Keep the fewest components whose variances add up to this fraction.
    max_components : int, default 20

    Returns
    -------
    WithinComponents
    """
    D = np.asarray(within, dtype=float)
    n, k, _ = D.shape
    mean = D.mean(axis=0)
    X = (D - mean).reshape(n, -1)
    if n < 2 or not np.any(X):
        return WithinComponents(t, mean, np.zeros((0, k, 3)), np.zeros(0), 1.0)
    _, s, Vt = np.linalg.svd(X, full_matrices=False)
    var = s ** 2 / (n - 1)
    frac = np.cumsum(var) / var.sum()
    K = int(min(max_components, np.searchsorted(frac, explained - 1e-12) + 1, len(var)))
    return WithinComponents(t, mean, Vt[:K].reshape(K, k, 3), var[:K], float(frac[K - 1]))
