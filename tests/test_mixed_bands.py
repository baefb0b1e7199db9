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
    Z = res.simulate_curves(exog, 20000, seed=0, within=False, cov_uncertainty=False)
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


def _dense_blup(res, person, cell, covs):
    """u + v given the person's trials, C V^-1 (y - X B_hat), by dense matrices."""
    mod = res.model
    tr = mod.data.trials
    Su, Sv, Se = covs
    rows = np.flatnonzero((tr["subject"] == person).to_numpy())
    cells = (tr["subject"] + ":" + tr["task"]).to_numpy()[rows]
    n = len(rows)
    V = np.kron(np.ones((n, n)), Su) + np.kron(cells[:, None] == cells[None, :], Sv) + np.kron(np.eye(n), Se)
    C = np.kron(np.ones((1, n)), Su) + np.kron((cells == cell)[None, :].astype(float), Sv)
    r = mod.endog.to_numpy()[rows] - mod.exog.to_numpy()[rows] @ res.params.to_numpy()
    return C @ np.linalg.solve(V, r.ravel())


def test_covariance_uncertainty_is_the_dense_delta_method(dense_information):
    """Known people: C + 2 J I^-1 J' and the Wishart-matched df, by dense matrices and a plain
    loop of central differences; new people: exact derivatives (the sum of the covariances)."""
    sr = _example_data()
    keep = (sr.trials["subject"].isin(["S0", "S1", "S2"])
            & ~((sr.trials["subject"] == "S0") & (sr.trials["task"] == "T2"))).to_numpy()
    sr = orr.SlerpResiduals(sr.tangent[keep], t=sr.t, trials=sr.trials[keep].reset_index(drop=True))
    res = MixedBezierRegression.from_formula("~ C(task)", sr, groups=["subject", "subject:task"]).fit()
    mod, p = res.model, 3
    covs = [res.cov_re["subject"].to_numpy(), res.cov_re["subject:task"].to_numpy(),
            res.cov_resid.to_numpy()]
    Finv = np.linalg.pinv(dense_information(mod, covs), hermitian=True)
    ii, jj = np.tril_indices(p)
    d = np.sqrt(np.diag(covs[2]))

    def wishart_df(C, D):
        Ci = np.linalg.inv(C)
        T = np.array([[np.trace(Ci @ Da @ Ci @ Db) for Db in D] for Da in D])
        return p * (p + 1) / np.sum(Finv * T)

    for task, cell in (("T1", "S0:T1"), ("T2", None)):  # own cell, new cell
        exog = pd.DataFrame({"task": [task], "subject": ["S0"]})
        X, _, _, cov, top, cell_rows = res._band_rows(exog, "known")
        got_cov, got_nu = res._cov_uncertainty(X, top, cell_rows, cov, True)
        D, J = [], []
        for lev in range(3):
            for a in range(len(ii)):
                h = 1e-5 * d[ii[a]] * d[jj[a]]
                E = np.zeros((p, p))
                E[ii[a], jj[a]] = E[jj[a], ii[a]] = 1.0
                plus, minus = list(covs), list(covs)
                plus[lev] = covs[lev] + h * E
                minus[lev] = covs[lev] - h * E
                res_p, res_m = (_Covs(res, c) for c in (plus, minus))
                D.append((plus[2] + _dense_pev(res_p, exog, "S0", cell)
                          - minus[2] - _dense_pev(res_m, exog, "S0", cell)) / (2 * h))
                J.append((_dense_blup(res, "S0", cell, plus) - _dense_blup(res, "S0", cell, minus)) / (2 * h))
        J = np.array(J).T
        want = cov[0] + 2 * J @ Finv @ J.T
        np.testing.assert_allclose(got_cov[0], want, rtol=1e-7, atol=1e-7 * np.abs(want).max())
        assert np.linalg.eigvalsh(got_cov[0] - cov[0]).min() > 0
        np.testing.assert_allclose(got_nu[0], wishart_df(want, D), rtol=1e-6)
    exog = pd.DataFrame({"task": ["T1"]})
    X, _, _, _, top, cell_rows = res._band_rows(exog, "new")
    C = res.prediction_cov(exog)
    got_cov, got_nu = res._cov_uncertainty(X, top, cell_rows, C, True)
    np.testing.assert_array_equal(got_cov, C)
    E = []
    for a in range(len(ii)):
        Ea = np.zeros((p, p))
        Ea[ii[a], jj[a]] = Ea[jj[a], ii[a]] = 1.0
        E.append(Ea)
    np.testing.assert_allclose(got_nu[0], wishart_df(C[0], E * 3), rtol=1e-10)


class _Covs:
    """A results stand-in with other covariances, for ``_dense_pev``."""

    def __init__(self, res, covs):
        self.model, self._cov = res.model, res._cov
        self.cov_re = {"subject": pd.DataFrame(covs[0]), "subject:task": pd.DataFrame(covs[1])}
        self.cov_resid = pd.DataFrame(covs[2])


def test_covariance_uncertainty_widens_the_bands_and_can_be_left_out(res):
    exog = pd.DataFrame({"task": ["T1", "T0"], "subject": ["S1", "S2"]})
    kw = dict(kind="simultaneous", n_sims=4000, seed=2, within=False)
    for people in ("new", "known"):
        with_t = res.prediction_band(exog, people=people, **kw)
        plug = res.prediction_band(exog, people=people, cov_uncertainty=False, **kw)
        np.testing.assert_allclose(with_t.mean, plug.mean, rtol=1e-12, atol=1e-15)
        assert np.all((with_t.upper - with_t.lower)[:, 1:-1] > (plug.upper - plug.lower)[:, 1:-1])
