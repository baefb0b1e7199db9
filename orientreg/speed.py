"""Speed profiles: the fraction of the total rotation reached at each relative time.

A trial's speed profile ``alpha`` rises from 0 at its first frame to 1 at its
last; Faraway & Choe (2009, section 3.3, step 3) model it with a Beta
distribution function, ``alpha(t) ~ BetaCDF(t; a, b)``, so that the angular
speed is proportional to a Beta density.
"""

import numpy as np
from scipy import special, stats

__all__ = ["BetaSpeedProfile"]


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
