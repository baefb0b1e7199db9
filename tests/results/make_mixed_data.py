"""Write ``mixed_data.csv``: the synthetic study behind the frozen R oracles.

Trials nested in 10 people and in person x condition cells (2 x 3 within-person
conditions ``A`` and ``B``, two replicates, a few trials dropped), a person-level
covariate ``height`` and the three degree-2 control-point coordinates
``P1_x, P1_y, P1_z`` (person, cell and trial effects with unstructured
covariances).  ``nlme_oracle.R`` and ``clubsandwich_oracle.R`` read it; the tests
rebuild exact degree-2 curves from the control points (``tests/test_oracles.py``).

Run from this folder: ``python make_mixed_data.py`` (numpy and pandas only).
"""

import numpy as np
import pandas as pd


def main():
    rng = np.random.default_rng(20261221)
    n_subj, p = 10, 3
    s, a, b, r = (x.ravel() for x in np.meshgrid(np.arange(n_subj), np.arange(2), np.arange(3),
                                                 np.arange(2), indexing="ij"))
    keep = rng.random(len(s)) >= 0.12
    s, a, b, r = s[keep], a[keep], b[keep], r[keep]
    cell = s * 6 + a * 3 + b

    def cov(scale):
        L = rng.normal(size=(p, p))
        return scale**2 * (L @ L.T / p + 0.5 * np.eye(p))

    Su, Sv, Se = cov(0.05), cov(0.04), cov(0.03)
    h = rng.normal(1.7, 0.1, n_subj)
    Y = (0.2 + 0.04 * a[:, None] + np.array([0.0, 0.02, -0.03])[b][:, None]
         + 0.03 * (a * (b == 2))[:, None] + 0.3 * (h[s] - 1.7)[:, None]
         + rng.multivariate_normal(np.zeros(p), Su, n_subj)[s]
         + rng.multivariate_normal(np.zeros(p), Sv, n_subj * 6)[cell]
         + rng.multivariate_normal(np.zeros(p), Se, len(s)))
    df = pd.DataFrame({"trial": np.arange(1, len(s) + 1), "subject": [f"S{i:02d}" for i in s],
                       "A": np.array(["a1", "a2"])[a], "B": np.array(["b1", "b2", "b3"])[b],
                       "cell": [f"S{i:02d}-{j}" for i, j in zip(s, a * 3 + b)],
                       "height": np.round(h[s], 4)})
    for j, c in enumerate("xyz"):
        df[f"P1_{c}"] = np.round(Y[:, j], 8)
    df.to_csv("mixed_data.csv", index=False)


if __name__ == "__main__":
    main()
