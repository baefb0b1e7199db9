"""The mixed-model analysis of docs/mixed.rst on the synthetic grasp study.

Run from the repository root (a few seconds; two mixed fits at d = 2 and one
fixed-effects fit)::

    python docs/examples/mixed_grasp.py
"""

import numpy as np
import pandas as pd

import orientreg as orr
from orientreg.trajectory import TrajectorySet

pd.set_option("display.width", 100)

data = orr.datasets.grasp.load()
ts = TrajectorySet.from_frame(data.trajectories, trials=data.trials)
sr = ts.slerp_residuals(n_points=50)
groups = ["subject", "subject:task"]

# 1. variance decomposition of the task model
task = orr.MixedBezierRegression.from_formula("~ C(task)", sr, groups=groups, degree=2).fit()
vc = task.variance_components
print("Variance components of ~ C(task) (REML): sd by level, and share")
print(pd.concat({"sd": np.sqrt(vc["variance"]), "share": vc["share"]}, axis=1).round(3))

# 2. the paper's question: body size, age and sex, each adjusted for the others
formula = "~ C(task) + sex + age + height + weight"
full = orr.MixedBezierRegression.from_formula(formula, sr, groups=groups, degree=2).fit()
wald = full.wald_test_terms().table
print(f"\nMixed-model Wald tests of {formula}")
print(wald[["statistic", "df_constraint", "df_denom", "pvalue", "level"]].round(4))

# 3. the same question asked of the fixed-effects model (trials independent)
fixed = orr.BezierRegression.from_formula(formula, sr, degree=2).fit()
mv = fixed.mv_test()
rows = {t: mv[t]["stat"].loc["Wilks' lambda", ["F Value", "Num DF", "Den DF", "Pr > F"]]
        for t in ("sex", "age", "height", "weight")}
print("\nFixed-effects mv_test (Wilks) of the same terms")
print(pd.DataFrame(rows).T.astype(float).round(4))
print("\nbse of height: fixed effects", fixed.bse.loc["height"].round(4).tolist(),
      " mixed", full.bse.loc["height"].round(4).tolist())
