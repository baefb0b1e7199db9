"""prediction_band / simulate_curves of the mixed model (issue 16: bands for new people)."""

import numpy as np
import pandas as pd
import pytest

import orientreg as orr
from orientreg.mixed import MixedBezierRegression, _example_data


@pytest.fixture(scope="module")
def res():
    sr = _example_data()
    return MixedBezierRegression.from_formula("~ C(task)", sr, groups=["subject", "subject:task"]).fit()


def test_new_person_draws_have_the_prediction_covariance(res):
    exog = pd.DataFrame({"task": ["T1"], "subject": ["nobody"]})
    Z = res.simulate_curves(exog, 20000, seed=0, within=False)
    basis = res.model.basis_matrix(res.model.data.t)
    k = 5  # one interior grid point
    C = res.prediction_cov(exog)[0]  # (p, p): person + cell + trial + x'Var(B)x
    kc = res.model.n_control
    C4 = C.reshape(kc, 3, kc, 3)
    expected = np.einsum("m,l,malb->ab", basis[k], basis[k], C4)
    S = np.cov(Z[:, 0, k].T)
    sd = np.sqrt((np.outer(np.diag(expected), np.diag(expected)) + expected ** 2) / 20000)
    assert np.all(np.abs(S - expected) < 4.5 * sd)
    mean = res.model.evaluate(res.predict(exog))[0, k]
    assert np.all(np.abs(Z[:, 0, k].mean(axis=0) - mean) < 4.5 * np.sqrt(np.diag(expected) / 20000))


def test_known_people_band_is_centred_on_the_blups_and_narrower(res):
    tr = res.model.data.trials
    exog = tr.iloc[:3][["task", "subject"]]
    known = res.prediction_band(exog, people="known", n_sims=500, seed=1)
    new = res.prediction_band(exog, people="new", n_sims=500, seed=1)
    np.testing.assert_allclose(known.mean, res.model.evaluate(res.predict(exog, kind="conditional")),
                               rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(new.mean, res.model.evaluate(res.predict(exog)), rtol=1e-12, atol=1e-15)
    width = lambda b: (b.upper - b.lower)[:, 1:-1].mean()  # noqa: E731
    assert width(known) < width(new)
    with pytest.raises(ValueError, match="people must be"):
        res.prediction_band(exog, people="everyone")
    with pytest.raises(ValueError, match="never saw"):
        res.prediction_band(exog.assign(subject="nobody"), people="known")


def test_prediction_coverage_takes_a_mixed_fit(res):
    sr = res.model.data

    def fit(train):
        return MixedBezierRegression.from_formula("~ C(task)", train, groups="subject").fit()

    cov = orr.prediction_coverage(fit, sr, cv="subject", level=0.9, kind="simultaneous", n_sims=200)
    assert cov.frame.shape == (1, 5)
    assert 0 <= cov.frame["whole curve"].iloc[0] <= 1


def _dense_pev(res, exog_row, person, cell):
    """Henderson's prediction error covariance of x B_hat + u_hat + v_hat by dense
    matrices over the person's trials (a plain construction, no cell-mean algebra)."""
    mod = res.model
    tr = mod.data.trials
    p, k = mod.k_endog, mod.k_exog
    covs = [c.to_numpy() for c in res.cov_re.values()]
    Su, Sv = covs[0], (covs[1] if len(covs) == 2 else np.zeros_like(covs[0]))
    Se = res.cov_resid.to_numpy()
    rows = np.flatnonzero((tr["subject"] == person).to_numpy())
    cells = (tr["subject"] + ":" + tr["task"]).to_numpy()[rows]
    n = len(rows)
    V = np.kron(np.ones((n, n)), Su) + np.kron(cells[:, None] == cells[None, :], Sv) + np.kron(np.eye(n), Se)
    C = np.kron(np.ones((1, n)), Su)  # Cov(w, y_i), rows of w
    if cell is not None:
        C = C + np.kron((cells == cell)[None, :].astype(float), Sv)
    Vw = Su + Sv  # own or new cell: Var(u + v)
    X = mod.exog.to_numpy()[rows]
    Xs = np.einsum("tj,ab->tabj", X, np.eye(p)).reshape(n * p, p * k)  # rows (t, a), cols (b, j)
    x, _ = mod._design_for(exog_row)
    F = np.kron(np.eye(p), x) - C @ np.linalg.solve(V, Xs)
    return Vw - C @ np.linalg.solve(V, C.T) + F @ res._cov @ F.T


@pytest.mark.parametrize("groups", [["subject", "subject:task"], "subject"])
def test_known_person_covariance_is_hendersons(groups):
    sr = _example_data()
    tr = sr.trials
    keep = ~((tr.subject == tr.subject.iloc[0]) & (tr.task == "T2")).to_numpy()  # a new cell
    sr = orr.SlerpResiduals(sr.tangent[keep], t=sr.t, trials=tr[keep].reset_index(drop=True))
    res = MixedBezierRegression.from_formula("~ C(task)", sr, groups=groups).fit()
    first = sr.trials.iloc[0]
    two = isinstance(groups, list)
    exogs = [(pd.DataFrame({"task": [first.task], "subject": [first.subject]}),
              f"{first.subject}:{first.task}" if two else None),
             (pd.DataFrame({"task": ["T2"], "subject": [first.subject]}), None)]
    for exog, cell in exogs:
        _, _, _, cov = res._band_parts(exog, "known")
        want = res.cov_resid.to_numpy() + _dense_pev(res, exog, first.subject, cell)
        np.testing.assert_allclose(cov[0], want, rtol=1e-9, atol=1e-14)
        # without the fixed effects' error: Var(u + v | y) alone, smaller
        _, _, _, cov0 = res._band_parts(exog, "known", parameter_uncertainty=False)
        assert np.all(np.linalg.eigvalsh(cov[0] - cov0[0]) > -1e-12)
