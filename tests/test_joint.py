"""Joint residual covariance of shape, speed and duration, and joint draws (issue 16, item 1)."""

import json

import numpy as np
import pandas as pd
import pytest
import statsmodels.api as sm

from orientreg.joint import joint_residual_cov
from orientreg.model import BezierRegression
from orientreg.predictor import TrajectoryModel
from orientreg.residuals import SlerpResiduals
from orientreg.timing import DurationModel, SpeedProfileModel


@pytest.fixture(scope="module")
def data():
    """Trials whose shape, speed and duration residuals are correlated by construction."""
    rng = np.random.default_rng(5)
    n = 300
    g = np.array(["a", "b", "c"])[rng.integers(0, 3, n)]
    common = rng.normal(size=n)
    t = np.linspace(0, 1, 20)
    amp = 0.2 + 0.05 * (g == "b") + 0.03 * common + rng.normal(0, 0.02, n)
    Z = np.sin(np.pi * t)[None, :, None] * np.stack([amp, 0.5 * amp, -amp], axis=1)[:, None, :]
    Z = Z + np.sin(2 * np.pi * t)[None, :, None] * rng.normal(0, 0.02, (n, 1, 3))
    trials = pd.DataFrame({
        "g": g, "x": rng.normal(size=n),
        "beta_a": np.exp(0.7 - 0.2 * common + rng.normal(0, 0.1, n)),
        "beta_b": np.exp(0.8 + 0.1 * common + rng.normal(0, 0.1, n)),
        "duration": np.exp(0.1 * common + rng.normal(0, 0.1, n)),
    })
    return SlerpResiduals(Z, t=t, trials=trials)


def test_joint_cov_equals_stacked_ols_residuals(data):
    # shape ~ C(g) (degree 3), speed ~ x, duration ~ C(g) + x: different designs
    shape = BezierRegression.from_formula("~ C(g)", data, degree=3).fit()
    speed = SpeedProfileModel.from_formula("~ x", data).fit()
    dur = DurationModel.from_formula("~ C(g) + x", data).fit()
    cov = joint_residual_cov(shape, speed, dur)
    # oracle: statsmodels OLS per response column, residuals stacked, df per model
    tr = data.trials
    Xs = sm.add_constant(pd.get_dummies(tr["g"], drop_first=True, dtype=float))
    Xd = Xs.assign(x=tr["x"])
    Xv = sm.add_constant(tr[["x"]])
    P = shape.model.endog.to_numpy()
    cols = [sm.OLS(P[:, j], Xs).fit() for j in range(P.shape[1])]
    cols += [sm.OLS(np.log(tr[c]), Xv).fit() for c in ("beta_a", "beta_b")]
    cols += [sm.OLS(np.log(tr["duration"]), Xd).fit()]
    E = np.column_stack([np.asarray(f.resid) for f in cols])
    df = np.array([f.df_resid for f in cols])
    expected = E.T @ E / np.sqrt(np.outer(df, df))
    np.testing.assert_allclose(cov.to_numpy(), expected, rtol=1e-10, atol=1e-14)
    # diagonal blocks: each model's own residual covariance
    np.testing.assert_allclose(cov.iloc[:6, :6], shape.cov_resid, rtol=1e-10)
    np.testing.assert_allclose(cov.iloc[6:8, 6:8], speed.cov_resid, rtol=1e-10)
    assert cov.iloc[8, 8] == pytest.approx(dur.sigma2, rel=1e-10)
    assert cov.columns[-1] == "log(duration)"


def test_joint_draws_sample_covariance(data):
    tm = TrajectoryModel.from_formulas(data, shape="~ C(g)", speed="~ x", duration="~ x")
    Sigma = tm._joint
    exog = pd.DataFrame({"g": ["b"], "x": [0.3]})
    draws = tm.simulate_joint(exog, n_sims=20000, seed=1).to_numpy()
    S = np.cov(draws.T)
    # Monte Carlo sd of a sample covariance entry: sqrt((s_ii s_jj + s_ij^2) / n); 4.5 sd
    # over 15 entries (a 1-in-10^4 chance of failing per entry for a correct draw)
    sd = np.sqrt((np.outer(np.diag(Sigma), np.diag(Sigma)) + Sigma ** 2) / 20000)
    assert np.all(np.abs(S - Sigma) < 4.5 * sd)
    mean = np.concatenate([tm._shape.linear(exog), tm._speed.linear(exog),
                           tm._duration.linear(exog)], axis=1)[0]
    assert np.all(np.abs(draws.mean(axis=0) - mean) < 4.5 * np.sqrt(np.diag(Sigma) / 20000))
    # the correlation built into the data is there (speed log a against duration: negative)
    r = Sigma[3, 5] / np.sqrt(Sigma[3, 3] * Sigma[5, 5])
    assert r < -0.3


def test_joint_is_default_and_independent_is_one_flag(data):
    tm = TrajectoryModel.from_formulas(data, shape="~ C(g)")
    assert tm._joint is not None
    ind = TrajectoryModel.from_formulas(data, shape="~ C(g)", joint=False)
    assert ind._joint is None
    exog = pd.DataFrame({"g": ["a"]})
    d_ind = ind.simulate_joint(exog, 20000, seed=2).to_numpy()
    off = np.cov(d_ind.T)[:3, 3:]
    assert np.all(np.abs(off) < 5 * np.sqrt(np.outer(np.diag(tm._joint)[:3], np.diag(tm._joint)[3:]) / 20000))
    # simulate and simulate_joint draw the same numbers (same generator, same order)
    q0 = [0, 0, 0, 1.0]
    sims = tm.simulate(exog, q0, q0, n_sims=3, seed=7)
    j = tm.simulate_joint(exog, n_sims=3, seed=7)
    n_frames = sims.groupby("sim").size().to_numpy()
    expected = np.maximum(np.round(np.exp(j["log(duration)"].to_numpy()) * tm.fs).astype(int) + 1, 2)
    np.testing.assert_array_equal(n_frames, expected)


def test_file_round_trip_versions(data, tmp_path):
    tm = TrajectoryModel.from_formulas(data, shape="~ C(g)", speed="~ x", duration="~ x")
    path = tmp_path / "m.json"
    tm.save(path)
    spec = json.loads(path.read_text())
    assert spec["format_version"] == 2 and spec["joint_cov"]["blocks"] == ["shape", "speed", "duration"]
    loaded = TrajectoryModel.load(path)
    exog = pd.DataFrame({"g": ["c", "a"], "x": [0.1, -1.0]})
    pd.testing.assert_frame_equal(loaded.simulate_joint(exog, 50, seed=3), tm.simulate_joint(exog, 50, seed=3),
                                  rtol=1e-12)
    # a version-1 file (no joint covariance) still loads and draws independently
    old = {k: v for k, v in spec.items() if k not in ("joint_cov", "within")}
    old["format_version"] = 1
    v1 = TrajectoryModel.from_dict(old)
    assert v1._joint is None and v1._within is None and v1.to_dict()["format_version"] == 1
    pd.testing.assert_frame_equal(v1.predict(exog, [0, 0, 0, 1.0], [0, 0, 0.6, 0.8]),
                                  tm.predict(exog, [0, 0, 0, 1.0], [0, 0, 0.6, 0.8]))
    ind = TrajectoryModel.from_formulas(data, shape="~ C(g)", speed="~ x", duration="~ x", joint=False)
    assert "joint_cov" not in ind.to_dict()
    bad = dict(spec, joint_cov={"cov": [[1.0]]})
    with pytest.raises(ValueError, match=r"joint_cov(\.cov)? must"):
        TrajectoryModel.from_dict(bad)


# ---------------------------------------------------------------- person levels (groups=)
@pytest.fixture(scope="module")
def people():
    """Balanced people x tasks x replicates, with person and cell effects in shape, speed and duration."""
    rng = np.random.default_rng(11)
    n_s, n_t, n_r = 20, 3, 4
    subj = np.repeat(np.arange(n_s), n_t * n_r)
    task = np.tile(np.repeat(np.arange(n_t), n_r), n_s)
    cell = subj * n_t + task
    n = len(subj)
    u = rng.normal(size=(n_s, 3)) @ np.array([[0.08, 0.0, 0.0], [0.04, 0.2, 0.0], [-0.02, 0.06, 0.2]])
    v = rng.normal(size=(n_s * n_t, 3)) * [0.04, 0.1, 0.1]
    e = rng.normal(size=(n, 3)) * [0.02, 0.08, 0.06]
    t = np.linspace(0, 1, 20)
    amp = 0.2 + 0.05 * (task == 1) + u[subj, 0] + v[cell, 0] + e[:, 0]
    Z = np.sin(np.pi * t)[None, :, None] * np.stack([amp, 0.5 * amp, -amp], axis=1)[:, None, :]
    own = rng.normal(0, 0.06, (n_s, 3))[subj] + rng.normal(0, 0.04, (n_s * n_t, 3))[cell]
    Z = Z + np.sin(np.pi * t)[None, :, None] * (own + rng.normal(0, 0.02, (n, 3)))[:, None, :]
    trials = pd.DataFrame({
        "subject": [f"S{i}" for i in subj], "task": [f"T{k}" for k in task],
        "beta_a": np.exp(0.7 + u[subj, 1] + v[cell, 1] + e[:, 1]),
        "beta_b": np.exp(0.8 + rng.normal(0, 0.2, n_s)[subj] + rng.normal(0, 0.1, n_s * n_t)[cell]
                         + rng.normal(0, 0.1, n)),
        "duration": np.exp(u[subj, 2] + v[cell, 2] + e[:, 2]),
    })
    return SlerpResiduals(Z, t=t, trials=trials)


GROUPS = ["subject", "subject:task"]


@pytest.fixture(scope="module")
def tm_people(people):
    return TrajectoryModel.from_formulas(people, shape="~ C(task)", speed="~ C(task)",
                                         duration="~ C(task)", groups=GROUPS)


def _mc_bound(S, n, z=5.0):
    """z Monte Carlo standard errors of the sample covariance of n normal draws with covariance S."""
    d = np.diag(S)
    return z * np.sqrt((np.outer(d, d) + S ** 2) / n)


def test_saved_person_levels_simulate_as_in_memory(tm_people, tmp_path):
    path = tmp_path / "m.json"
    tm_people.save(path)
    spec = json.loads(path.read_text())
    assert spec["format_version"] == 2 and list(spec["person_covs"]) == GROUPS
    loaded = TrajectoryModel.load(path)
    new = pd.DataFrame({"subject": ["new"] * 3, "task": ["T0", "T1", "T0"]})
    # the file's model draws the same numbers as the in-memory one
    pd.testing.assert_frame_equal(loaded.simulate_joint(new, 50, seed=4), tm_people.simulate_joint(new, 50, seed=4),
                                  rtol=1e-12)
    levels = {g: np.array(spec["person_covs"][g]) for g in GROUPS}
    total = np.array(spec["joint_cov"]["cov"]) + levels["subject"] + levels["subject:task"]
    n = 20000
    d = loaded.simulate_joint(new, n, seed=5).to_numpy().reshape(n, 3, -1)
    k = d.shape[-1]
    # a new person's trial: covariance the sum of the stored levels (tolerance 5 Monte Carlo s.e. per entry)
    assert np.all(np.abs(np.cov(d[:, 0].T) - total) < _mc_bound(total, n))
    # two trials of one new person share the person level; two replicates of one cell also the cell level
    cross = lambda a, b: (d[:, a] - d[:, a].mean(0)).T @ (d[:, b] - d[:, b].mean(0)) / (n - 1)  # noqa: E731
    bound = 5 * np.sqrt(np.outer(np.diag(total), np.diag(total)) / n)
    assert np.all(np.abs(cross(0, 1) - levels["subject"]) < bound)
    assert np.all(np.abs(cross(0, 2) - levels["subject"] - levels["subject:task"]) < bound)
    # without the person columns every row is its own new person
    alone = loaded.simulate_joint(pd.DataFrame({"task": ["T0", "T0"]}), n, seed=6).to_numpy().reshape(n, 2, k)
    assert np.all(np.abs(np.cov(alone[:, 1].T) - total) < _mc_bound(total, n))
    assert np.all(np.abs((alone[:, 0] - alone[:, 0].mean(0)).T @ (alone[:, 1] - alone[:, 1].mean(0)) / (n - 1))
                  < bound)


def test_person_levels_equal_direct_mixed_fit(people, tm_people):
    from orientreg.mixed import MixedBezierRegression

    direct = MixedBezierRegression.from_formula("~ C(task)", people, groups=GROUPS).fit()
    # shape only: the same REML fit as MixedBezierRegression on the control points
    only = TrajectoryModel.from_formulas(people, shape="~ C(task)", speed=None, duration=None, groups=GROUPS)
    for g, (term, _, cov) in zip(GROUPS, only._person):
        assert term == g
        np.testing.assert_allclose(cov, direct.cov_re[g].to_numpy(), rtol=0, atol=1e-12)
    np.testing.assert_allclose(only._joint, direct.cov_resid.to_numpy(), rtol=0, atol=1e-12)
    # the joint fit's control-point block: balanced design, interior optimum (every level's
    # covariance positive definite), so REML's sub-block equals the sub-model's estimate,
    # to the optimiser's tolerance (1e-6 of the largest entry; they agree to ~1e-7)
    for g, (_, _, cov) in zip(GROUPS, tm_people._person):
        ref = direct.cov_re[g].to_numpy()
        np.testing.assert_allclose(cov[:3, :3], ref, rtol=0, atol=1e-6 * np.abs(ref).max())
    ref = direct.cov_resid.to_numpy()
    np.testing.assert_allclose(tm_people._joint[:3, :3], ref, rtol=0, atol=1e-6 * np.abs(ref).max())


def test_person_levels_equal_balanced_anova_closed_form(tm_people):
    """Balanced nested design, interior optimum: REML = the ANOVA (mean-square) estimators, all 6 x 6."""
    from orientreg.joint import _stacked_response

    Y, _ = _stacked_response(tm_people.shape, tm_people.speed, tm_people.duration)
    n_s, n_t, n_r = 20, 3, 4  # the fixture's layout: subject-major, then task, then replicate
    Yr = Y.reshape(n_s, n_t, n_r, -1)
    cell = Yr.mean(axis=2)
    subj, task, grand = cell.mean(axis=1), cell.mean(axis=0), cell.mean(axis=(0, 1))
    E = Yr - cell[:, :, None]
    ms_e = np.einsum("stra,strb->ab", E, E) / (n_s * n_t * (n_r - 1))
    D = cell - subj[:, None] - task[None] + grand  # cell means after the subject and task (fixed) means
    ms_c = n_r * np.einsum("sta,stb->ab", D, D) / ((n_s - 1) * (n_t - 1))
    ms_s = n_t * n_r * (subj - grand).T @ (subj - grand) / (n_s - 1)
    expected = {"subject": (ms_s - ms_c) / (n_t * n_r), "subject:task": (ms_c - ms_e) / n_r}
    for term, _, cov in tm_people._person:
        assert np.linalg.eigvalsh(expected[term]).min() > 0  # interior: the closed form applies
        np.testing.assert_allclose(cov, expected[term], rtol=0, atol=1e-6 * np.abs(expected[term]).max())
    np.testing.assert_allclose(tm_people._joint, ms_e, rtol=0, atol=1e-10 * np.abs(ms_e).max())


def test_duration_level_equals_statsmodels_mixedlm(people):
    """One grouping term: the log-duration diagonal of the joint fit against statsmodels MixedLM (REML)."""
    tm = TrajectoryModel.from_formulas(people, shape="~ C(task)", speed="~ C(task)", duration="~ C(task)",
                                       groups="subject")
    tr = people.trials.assign(logd=np.log(people.trials["duration"]))
    ref = sm.MixedLM.from_formula("logd ~ C(task)", tr, groups=tr["subject"]).fit(reml=True)
    # balanced, interior: the univariate REML of log duration equals the joint fit's diagonal;
    # tolerance the optimisers' (statsmodels stops at ~1e-5 relative here)
    np.testing.assert_allclose(tm._person[0][2][-1, -1], ref.cov_re.iloc[0, 0], rtol=1e-4)
    np.testing.assert_allclose(tm._joint[-1, -1], ref.scale, rtol=1e-4)


def test_person_band_is_for_a_new_persons_trial(tm_people):
    from orientreg import bezier

    band = tm_people.prediction_band(pd.DataFrame({"task": ["T1"]}), level=0.95, n_sims=20000, seed=0,
                                     n_points=21, within=False)
    b = bezier.design_matrix(np.array([0.5]), tm_people.degree)[0, 0]  # one control point at degree 2
    sd = b * np.sqrt(np.diag(tm_people._total_cov())[:3])
    half = (band.upper - band.lower)[0, 10] / 2
    np.testing.assert_allclose(half, 1.959964 * sd, rtol=0.03)  # quantiles of 20000 draws: ~1.5% s.e.


def test_person_covs_bad_entries_and_old_files(tm_people):
    spec = tm_people.to_dict()
    plain = {k: v for k, v in spec.items() if k != "person_covs"}  # a version-2 file of before
    old = TrajectoryModel.from_dict(plain)
    assert old._person is None and "person_covs" not in old.to_dict()
    k = len(spec["joint_cov"]["cov"])
    asym = np.eye(k)
    asym[0, 1] = 0.5
    cases = {
        r"person_covs\.subject must be a symmetric": {"subject": asym.tolist()},
        r"person_covs\.subject:task must be positive semidefinite": {"subject": np.eye(k).tolist(),
                                                                    "subject:task": (-np.eye(k)).tolist()},
        r"person_covs\.subject ": {"subject": np.eye(k - 1).tolist()},
        r"person_covs must be an object": [np.eye(k).tolist()],
    }
    for msg, value in cases.items():
        with pytest.raises(ValueError, match=msg):
            TrajectoryModel.from_dict(dict(spec, person_covs=value))
    with pytest.raises(ValueError, match="person_covs needs joint_cov"):
        TrajectoryModel.from_dict({k_: v for k_, v in spec.items() if k_ != "joint_cov"})
    with pytest.raises(ValueError, match="person_covs needs format_version 2"):
        TrajectoryModel.from_dict(dict(plain, format_version=1, person_covs=spec["person_covs"],
                                       joint_cov=None, within=None))


def test_person_rows_need_their_person(tm_people):
    assert repr(tm_people).endswith("people=subject+subject:task>")
    with pytest.raises(ValueError, match=r"\['subject'\] \(a person level\) have missing values in rows \[1\]"):
        tm_people.simulate_joint(pd.DataFrame({"subject": ["a", None], "task": ["T0", "T1"]}), 2, seed=0)


def test_groups_needs_one_design_and_joint(people):
    with pytest.raises(ValueError, match="one fixed-effects design"):
        TrajectoryModel.from_formulas(people, shape="~ C(task)", speed="~ 1", groups=GROUPS)
    with pytest.raises(ValueError, match="needs joint=True"):
        TrajectoryModel.from_formulas(people, shape="~ C(task)", speed="~ C(task)", duration="~ C(task)",
                                      groups=GROUPS, joint=False)
