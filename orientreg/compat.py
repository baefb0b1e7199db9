"""The one place where orientreg touches statsmodels.

Every statsmodels name the package uses is imported here, so that a change
upstream (a renamed class, a moved helper, a new warning) is fixed in one
file.  Only public statsmodels 0.15 names are used today:

* :class:`statsmodels.multivariate.multivariate_ols.MultivariateLS` fits the
  multivariate regression of the control points; its results give the
  coefficients, standard errors, residual covariance and the MANOVA tests
  (:class:`~statsmodels.multivariate.multivariate_ols.MultivariateTestResults`).
* :class:`statsmodels.regression.linear_model.OLS` fits each response column
  of the spherical-coordinate model (:mod:`orientreg.spherical`).
* :class:`statsmodels.iolib.summary.Summary`, ``summary_params`` and
  ``table_extend`` and :class:`statsmodels.iolib.table.SimpleTable` build the
  summary tables (:class:`Summary`: statsmodels' class, its LaTeX set table by
  table).
* :func:`statsmodels.stats.sandwich_covariance.cov_cluster` (given the
  scores and the bread as a ``(jac, hessian_inv)`` tuple, which it accepts)
  and :func:`statsmodels.tools.grouputils.combine_indices` give the
  heteroscedasticity- and cluster-robust covariances of the stacked
  coefficients (:func:`robust_cov_vec`);
  :class:`statsmodels.stats.contrast.WaldTestResults` holds the Wald tests of
  terms; :class:`statsmodels.tools.sm_exceptions.ValueWarning` warns of a
  rank-deficient constraint covariance, as statsmodels does.

If a statsmodels internal (a private name) ever becomes necessary, import it
here and nowhere else.  One is used: :func:`multivariate_ls_from_moments`
sets the ``_fittedmod`` tuple ``(params, df_resid, inv_cov, sscpr)`` of a
``MultivariateLSResults`` (what statsmodels' own ``fit`` stores and its
``mv_test`` reads).
"""

import numpy as np
import pandas as pd
from scipy import stats
from statsmodels.iolib import summary2
from statsmodels.iolib.summary import Summary as _StatsmodelsSummary
from statsmodels.iolib.summary import summary_params, table_extend
from statsmodels.iolib.table import SimpleTable
from statsmodels.tools.sm_exceptions import ConvergenceWarning
from statsmodels.regression.linear_model import OLS
from statsmodels.multivariate.multivariate_ols import (
    MultivariateLS,
    MultivariateLSResults,
    MultivariateLSResultsWrapper,
    MultivariateTestResults,
)
from statsmodels.stats.contrast import WaldTestResults
from statsmodels.stats.sandwich_covariance import cov_cluster
from statsmodels.tools.grouputils import combine_indices
from statsmodels.tools.sm_exceptions import ValueWarning

__all__ = [
    "MultivariateLS",
    "MultivariateTestResults",
    "OLS",
    "ConvergenceWarning",
    "Summary",
    "SimpleTable",
    "fit_multivariate_ls",
    "multivariate_ls_from_moments",
    "term_hypotheses",
    "coefficient_table",
    "summary_header",
    "summary2_header",
    "WaldTestResults",
    "ValueWarning",
    "ROBUST_COV_TYPES",
    "robust_cov_vec",
    "htz_test",
]


class Summary(_StatsmodelsSummary):
    """statsmodels' :class:`~statsmodels.iolib.summary.Summary`, its LaTeX set table by table.

    The summary every orientreg ``summary()`` returns.  Text and HTML are
    statsmodels' own; :meth:`as_latex` writes each table by its own
    ``SimpleTable.as_latex_tabular``, as statsmodels' ``Summary.as_latex``
    recommends: statsmodels merges the tables into the first one, which
    raises a ``ValueError`` when a later table has rows with fewer cells than
    the first table's (the mixed model's variance components after the
    four-cell header).

    Examples
    --------
    >>> smry = Summary()
    >>> smry.tables += [SimpleTable([["1", "2", "3"]]), SimpleTable([["4"]])]
    >>> smry.as_latex().count("begin{tabular}")  # statsmodels: ValueError
    2
    """

    def as_latex(self):
        """The tables as LaTeX, one ``tabular`` each (booktabs), then the notes.

        Returns
        -------
        str
        """
        latex = "\n\n".join(t.as_latex_tabular() for t in self.tables)
        if self.extra_txt is not None:
            latex = latex + "\n\n" + self.extra_txt.replace("\n", " \\newline\n ")
        return latex


def fit_multivariate_ls(endog, exog):
    """Fit statsmodels' :class:`MultivariateLS` to labelled arrays.

    Parameters
    ----------
    endog : pandas.DataFrame, shape (nobs, k_endog)
        Responses, ``k_endog >= 2``.
    exog : pandas.DataFrame, shape (nobs, k_exog)
        Full-rank design.

    Returns
    -------
    statsmodels results (``MultivariateLSResultsWrapper``)
        ``params`` (k_exog, k_endog), ``bse``, ``tvalues``, ``pvalues``,
        ``conf_int()``, ``cov_params()``, ``cov_resid``, ``df_resid`` and
        ``mv_test(hypotheses)``.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> X = pd.DataFrame({"Intercept": np.ones(8), "x": np.arange(8.0)})
    >>> Y = pd.DataFrame(rng.normal(size=(8, 2)), columns=["a", "b"])
    >>> res = fit_multivariate_ls(Y, X)
    >>> np.asarray(res.params).shape
    (2, 2)
    """
    return MultivariateLS(endog, exog).fit(method="svd")


def multivariate_ls_from_moments(xtx, xty, yty, nobs, exog, endog_names, tolerance=1e-8):
    """statsmodels' :class:`MultivariateLS` results from sufficient statistics.

    What :func:`fit_multivariate_ls` returns, for data that are never in one
    place: the fit tuple ``(params, df_resid, inv_cov, sscpr)`` that
    ``MultivariateLS.fit(method="svd")`` computes from the data is computed
    from ``X'X`` (eigendecomposition: ``X'X = V S^2 V'``, the ``V`` and ``S``
    of statsmodels' SVD of ``X``), ``X'Y``, ``Y'Y`` and ``n``, with
    statsmodels' formulas (``params = (X'X)^{-1} X'Y``, ``sscpr = Y'Y - B'(X'X)B``,
    ``cov_params = sscpr (x) (X'X)^{-1} / df_resid``) and the same singularity
    check; ``bse``, ``tvalues``, ``pvalues``, ``conf_int()``, ``cov_params()``
    and ``mv_test()`` are then statsmodels' own code on that tuple.

    Parameters
    ----------
    xtx : ndarray, shape (k_exog, k_exog)
    xty : ndarray, shape (k_exog, k_endog)
    yty : ndarray, shape (k_endog, k_endog)
    nobs : int
    exog : pandas.DataFrame, shape (nobs, k_exog)
        The design (it is small: the trial table's), for statsmodels' model:
        the names and the detection of a constant (``k_constant``).  The
        model's ``endog`` is a placeholder of zeros: ``fittedvalues`` and
        ``resid`` of the result are meaningless.
    endog_names : list of str

    Returns
    -------
    statsmodels results (``MultivariateLSResultsWrapper``)

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> X = pd.DataFrame({"Intercept": np.ones(8), "x": np.arange(8.0)})
    >>> Y = pd.DataFrame(rng.normal(size=(8, 2)), columns=["a", "b"])
    >>> Xa, Ya = X.to_numpy(), Y.to_numpy()
    >>> mom = multivariate_ls_from_moments(Xa.T @ Xa, Xa.T @ Ya, Ya.T @ Ya, 8, X, ["a", "b"])
    >>> bool(np.allclose(mom.bse, fit_multivariate_ls(Y, X).bse, rtol=1e-12, atol=0))
    True
    """
    xtx = np.asarray(xtx, dtype=float)
    xty = np.asarray(xty, dtype=float)
    yty = np.asarray(yty, dtype=float)
    nobs = int(nobs)
    w, V = np.linalg.eigh(xtx)
    if (np.sqrt(np.clip(w, 0.0, None)) > tolerance).sum() < len(w):
        raise ValueError("Covariance of x singular!")
    inv_cov = (V / w) @ V.T
    params = inv_cov @ xty
    sscpr = yty - params.T @ xtx @ params
    sscpr = 0.5 * (sscpr + sscpr.T)
    df_resid = nobs - xtx.shape[0]
    endog = pd.DataFrame(np.zeros((nobs, len(endog_names))), index=exog.index,
                         columns=list(endog_names))
    model = MultivariateLS(endog, exog)
    model.df_resid = df_resid
    res = MultivariateLSResults(model, params, normalized_cov_params=np.kron(sscpr, inv_cov) / df_resid,
                                scale=1, use_t=True)
    res._fittedmod = (params, df_resid, inv_cov, sscpr)
    res.cov_resid = sscpr / df_resid
    return MultivariateLSResultsWrapper(res)


def term_hypotheses(term_slices, k_exog):
    """One hypothesis ``L B = 0`` per formula term, as statsmodels builds them.

    Parameters
    ----------
    term_slices : mapping of str to slice
        Design columns of each term (patsy's ``DesignInfo.term_name_slices``),
        or of each column when there is no formula.
    k_exog : int
        Number of design columns.

    Returns
    -------
    list of [name, L, None]
        ``L`` selects the term's rows of the coefficient matrix; the format of
        :meth:`MultivariateLSResults.mv_test`'s ``hypotheses``.

    Examples
    --------
    >>> [h[0] for h in term_hypotheses({"Intercept": slice(0, 1), "x": slice(1, 3)}, 3)]
    ['Intercept', 'x']
    """
    eye = np.eye(k_exog)
    return [[str(name), eye[sl, :], None] for name, sl in term_slices.items()]


def summary_header(smry, title, left, right=(), date=False):
    """Append the header table of a summary: two columns of ``label: value``.

    The one header of every orientreg summary (the regression, mixed and
    spherical results, the curve tests, the contrast curves), laid out as
    statsmodels' ``Summary.add_table_2cols`` (its ``summary_top``): the
    shorter column is padded with blank rows.

    Parameters
    ----------
    smry : statsmodels.iolib.summary.Summary
        The summary the table is appended to.
    title : str
    left, right : sequence of (str, str)
        The rows of each column, labels ending with ``":"``.
    date : bool, default False
        Close the left column with the ``Date:`` and ``Time:`` of now.

    Returns
    -------
    SimpleTable
        The table appended.

    Examples
    --------
    >>> smry = Summary()
    >>> tab = summary_header(smry, "A Results", [("Model:", "A"), ("Method:", "B")],
    ...                      [("No. Observations:", "12")])
    >>> print(tab)
                                      A Results
    ==============================================================================
    Model:                              A   No. Observations:                   12
    Method:                             B
    ==============================================================================
    """
    gleft = [(k, [str(v)]) for k, v in left] + ([("Date:", None), ("Time:", None)] if date else [])
    gright = [(k, [str(v)]) for k, v in right]
    smry.add_table_2cols(None, gleft=gleft, gright=gright, yname="", xname=[],
                         title=title)
    return smry.tables[-1]


def summary2_header(base, title, left, right=()):
    """A statsmodels ``summary2.Summary`` with a header first, in ``base``'s layout.

    What :func:`summary_header` is for the summaries statsmodels builds with
    ``summary2`` (``MultivariateTestResults.summary``, the MANOVA): the same
    rows, ``left`` and ``right`` side by side, then ``base``'s tables.

    Parameters
    ----------
    base : statsmodels.iolib.summary2.Summary
    title : str
    left, right : sequence of (str, str)

    Returns
    -------
    statsmodels.iolib.summary2.Summary
        A new summary; ``base`` is not changed.

    Examples
    --------
    >>> base = summary2.Summary()
    >>> base.add_dict({"a": "1"})
    >>> s = summary2_header(base, "T", [("Model:", "M"), ("Method:", "K")], [("No.:", "3")])
    >>> print(s.as_text())
           T
    ================
    Model:  M No.: 3
    Method: K
    ----------------
    a      1
    ================
    <BLANKLINE>
    """
    n = max(len(left), len(right))
    pad = [("", "")]
    rows = [[a, str(b), c, str(d)] for (a, b), (c, d) in
            zip(list(left) + pad * (n - len(left)), list(right) + pad * (n - len(right)))]
    out = summary2.Summary()
    out.add_title(title)
    out.add_array(np.array(rows, dtype=object), align="l")
    out.tables += base.tables
    out.settings += base.settings
    out.extra_txt = list(base.extra_txt)
    return out


def coefficient_table(params, bse, tvalues, pvalues, conf_int, xnames, ynames, alpha):
    """The stacked coefficient table of a multivariate regression.

    Parameters
    ----------
    params, bse, tvalues, pvalues : ndarray, shape (k_exog, k_endog)
    conf_int : ndarray, shape (k_endog, k_exog, 2)
    xnames, ynames : list of str
    alpha : float

    Returns
    -------
    SimpleTable
        One block per response column, as statsmodels' ``MultivariateLS``
        summary lays it out.

    Examples
    --------
    >>> p = np.ones((1, 2))
    >>> tab = coefficient_table(p, p, p, p / 2, np.ones((2, 1, 2)), ["c"], ["a", "b"], 0.05)
    >>> "coef" in str(tab)
    True
    """
    tables = []
    for j, yname in enumerate(ynames):
        tab = summary_params(
            (None, params[:, j], bse[:, j], tvalues[:, j], pvalues[:, j], conf_int[j]),
            yname=yname,
            xname=list(xnames),
            alpha=alpha,
            use_t=True,
        )
        tab.title = yname
        tables.append(tab)
    return table_extend(tables, keep_headers=True)


#: ``cov_type`` values of :func:`robust_cov_vec` (statsmodels' names).
ROBUST_COV_TYPES = ("HC0", "HC1", "HC2", "HC3", "cluster", "cluster-crv3", "cluster-cr2")


def robust_cov_vec(exog, resid, cov_type, groups=None, use_correction=True):
    """Sandwich covariance of the stacked coefficients of a multivariate OLS fit.

    The coefficients ``B`` (k_exog, k_endog) are stacked response major,
    ``vec(B)[j * k_exog + i] = B[i, j]`` (the order of
    ``MultivariateLS.cov_params``).  Trial ``n`` contributes the score
    ``x_n (x) u_n`` (its design row times each residual), the bread is
    ``I (x) (X'X)^{-1}``, and statsmodels' ``cov_cluster`` forms the sandwich;
    so every ``k_exog x k_exog`` diagonal block is exactly what statsmodels'
    ``OLS(y_j, X).fit(cov_type=..., cov_kwds=...)`` gives for response ``j``,
    and the off-diagonal blocks are the cross-response covariances that a
    joint (multivariate) Wald test needs.

    Parameters
    ----------
    exog : ndarray, shape (nobs, k_exog)
    resid : ndarray, shape (nobs, k_endog)
    cov_type : {"HC0", "HC1", "HC2", "HC3", "cluster", "cluster-crv3"}
    groups : list of 1 or 2 ndarray, shape (nobs,), optional
        Integer group codes; one array (one-way) or two (two-way clustering,
        ``V_0 + V_1 - V_01`` with ``V_01`` clustered by the intersection,
        Cameron, Gelbach and Miller 2011).  Only for the cluster types;
        ``"cluster-crv3"`` (the leave-one-cluster-out jackknife, MacKinnon,
        Nielsen and Webb 2023, statsmodels' ``crv_type="cluster-crv3"``
        centred at the estimate, which statsmodels implements for one
        response only) is one-way, computed here for all responses at once.
    use_correction : bool, default True
        statsmodels' small-sample factors: ``HC1`` ``n / (n - k)``; cluster
        ``G / (G - 1) (n - 1) / (n - k)`` for each of the one or three
        clusterings, with ``k = k_exog`` (the per-response count, as the
        per-column OLS has).

    Returns
    -------
    cov : ndarray, shape (k_exog k_endog, k_exog k_endog)
    n_groups : tuple of int
        Clusters per grouping (empty for ``HC*``).

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> X = np.c_[np.ones(12), rng.normal(size=12)]
    >>> U = rng.normal(size=(12, 2))
    >>> g = np.repeat(np.arange(4), 3)
    >>> cov, n_groups = robust_cov_vec(X, U, "cluster", [g])
    >>> cov.shape, n_groups
    ((4, 4), (4,))
    """
    X = np.asarray(exog, dtype=float)
    U = np.asarray(resid, dtype=float)
    n, k = X.shape
    p = U.shape[1]
    xtx_inv = np.linalg.inv(X.T @ X)
    if cov_type in ("HC2", "HC3"):
        h = np.einsum("ij,jk,ik->i", X, xtx_inv, X)
        U = U / (np.sqrt(1.0 - h) if cov_type == "HC2" else (1.0 - h))[:, None]
    jac = (U[:, :, None] * X[:, None, :]).reshape(n, p * k)
    bread = np.kron(np.eye(p), xtx_inv)

    def one_way(codes):
        cov = cov_cluster((jac, bread), codes, use_correction=False)
        if use_correction:
            g = len(np.unique(codes))
            cov = cov * (g / (g - 1.0) * (n - 1.0) / (n - k))
        return cov

    if cov_type == "cluster-crv3":
        if groups is None or len(groups) != 1:
            raise ValueError("cov_type='cluster-crv3' needs exactly one group array")
        return _crv3_vec(X, U, np.asarray(groups[0]), use_correction)
    if cov_type == "cluster-cr2":
        if groups is None or len(groups) != 1:
            raise ValueError("cov_type='cluster-cr2' needs exactly one group array")
        return _cr2_vec(X, U, np.asarray(groups[0]))
    if cov_type != "cluster":
        if groups is not None:
            raise ValueError(f"cov_type={cov_type!r} takes no groups")
        cov = cov_cluster((jac, bread), np.arange(n), use_correction=False)
        if cov_type == "HC1" and use_correction:
            cov = cov * (n / (n - k))
        return cov, ()
    if groups is None or len(groups) not in (1, 2):
        raise ValueError("cov_type='cluster' needs one or two group arrays")
    codes = [np.unique(np.asarray(g), return_inverse=True)[1].ravel() for g in groups]
    n_groups = tuple(int(c.max()) + 1 for c in codes)
    if len(codes) == 1:
        return one_way(codes[0]), n_groups
    both = combine_indices(tuple(codes))[0]
    return one_way(codes[0]) + one_way(codes[1]) - one_way(both), n_groups


def _cluster_slices(groups):
    codes = np.unique(groups, return_inverse=True)[1].ravel()
    G = int(codes.max()) + 1
    order = np.argsort(codes, kind="stable")
    bounds = np.searchsorted(codes[order], np.arange(G + 1))
    return [order[bounds[g]:bounds[g + 1]] for g in range(G)]


def _cr2_adjustments(X, groups):
    """Per cluster: the rows, ``A_g = (I - H_gg)^{-1/2}`` (Bell and McCaffrey 2002),
    and ``(X'X)^{-1}``."""
    xtx_inv = np.linalg.inv(X.T @ X)
    out = []
    for rows in _cluster_slices(groups):
        Xg = X[rows]
        w, V = np.linalg.eigh(np.eye(len(rows)) - Xg @ xtx_inv @ Xg.T)
        if w.min() <= 1e-10:
            raise ValueError(
                "cov_type='cluster-cr2': a cluster's leverage I - H_gg is singular (a design "
                "column nonzero only in that cluster, such as a person's own indicator); "
                "CR2 needs every coefficient estimable without each cluster"
            )
        out.append((rows, (V / np.sqrt(w)) @ V.T))
    return out, xtx_inv


def _cr2_vec(X, U, groups):
    """CR2 of vec(B) (response major): the cluster sandwich with the residuals of
    cluster ``g`` replaced by ``A_g U_g``, no further small-sample factor (as
    clubSandwich's ``vcovCR(type = "CR2")`` for OLS, working model I)."""
    n, k = X.shape
    p = U.shape[1]
    adj, xtx_inv = _cr2_adjustments(X, groups)
    S = np.empty((len(adj), p * k))
    for g, (rows, A) in enumerate(adj):
        S[g] = (X[rows].T @ (A @ U[rows])).T.ravel()  # vec(X_g' A_g U_g), response major
    bread = np.kron(np.eye(p), xtx_inv)
    return bread @ (S.T @ S) @ bread, (len(adj),)


def htz_test(exog, groups, constraints, theta, cov):
    """Approximate Hotelling T2 test with CR2 covariance (Pustejovsky and Tipton 2018, "HTZ").

    For the OLS fit of a multivariate response on ``exog`` with one-way
    clusters, the hypothesis ``R vec(B) = 0`` (``vec`` response major, ``q``
    rows) is tested by ``Q = theta' (R V R')^{-1} theta`` with ``V`` the CR2
    covariance; ``(R V R')`` is approximated by a Wishart of ``eta`` degrees
    of freedom matched to the variances of its entries under the working
    model (independent, homoscedastic errors), and ``F = Q (eta - q + 1) /
    (eta q)`` is referred to ``F(q, eta - q + 1)``, as clubSandwich's
    ``Wald_test(..., test = "HTZ")``.

    Parameters
    ----------
    exog : ndarray, shape (n, k)
    groups : ndarray, shape (n,)
    constraints : ndarray, shape (q, p k)
    theta : ndarray, shape (q,)
        ``R vec(B)``.
    cov : ndarray, shape (p k, p k)
        The CR2 covariance of ``vec(B)``.

    Returns
    -------
    F, df_denom, pvalue, Q : float

    Notes
    -----
    With ``M = (X'X)^{-1}``, ``C_g = R (I_p kron M X_g' A_g (I - H)_{g.})`` maps
    the errors to cluster ``g``'s term, and ``C_g C_h' = R (I_p kron S_gh) R'``
    with ``S_gh = delta_gh M X_g' A_g^2 X_g M - M U_g M U_h M``,
    ``U_g = X_g' A_g X_g``.  With ``Omega_0 = sum_g C_g C_g'``,
    ``eta = q (q + 1) / sum_{g,h} [tr((Omega_0^-1 C_g C_h')^2) + tr(Omega_0^-1 C_g C_h')^2]``.
    """
    X = np.asarray(exog, dtype=float)
    R = np.atleast_2d(np.asarray(constraints, dtype=float))
    q = R.shape[0]
    k = X.shape[1]
    p = R.shape[1] // k
    adj, M = _cr2_adjustments(X, groups)
    G = len(adj)
    E = np.empty((G, k, k))
    Y = np.empty((G, k, k))
    for g, (rows, A) in enumerate(adj):
        Xg = X[rows]
        E[g] = M @ Xg.T @ A @ A @ Xg @ M
        Y[g] = M @ (Xg.T @ A @ Xg)
    Ra = R.reshape(q, p, k)  # R's block for response a: Ra[:, a]
    Lm = np.linalg.cholesky(M)
    first = np.einsum("sak,gkl,tal->gst", Ra, E, Ra)  # R (I kron E_g) R'
    Rg = np.einsum("sak,gkl,lm->gsam", Ra, Y, Lm).reshape(G, q, p * k)  # R (I kron Y_g L)
    Q = -np.einsum("gsm,htm->ghst", Rg, Rg)
    Q[np.arange(G), np.arange(G)] += first
    omega0 = Q[np.arange(G), np.arange(G)].sum(axis=0)
    Oi = np.linalg.inv(omega0)
    B = np.einsum("st,ghtu->ghsu", Oi, Q)  # Omega_0^-1 C_g C_h'
    denom = np.einsum("ghst,ghts->", B, B) + (np.einsum("ghss->gh", B) ** 2).sum()
    eta = q * (q + 1) / denom
    C = R @ cov @ R.T
    Qstat = float(theta @ np.linalg.solve(C, theta))
    d2 = eta - q + 1
    F = Qstat * d2 / (eta * q)
    pv = float(stats.f.sf(F, q, d2)) if d2 > 0 else float("nan")
    return float(F), float(d2), pv, Qstat


def _crv3_vec(X, U, groups, use_correction):
    """CRV3 of vec(B): ``(G - 1) / G sum_g (b_(g) - b)(b_(g) - b)'`` over the
    leave-one-cluster-out estimates ``b_(g)`` (one loop over clusters, slices
    of the trials sorted by cluster)."""
    n, k = X.shape
    codes = np.unique(groups, return_inverse=True)[1].ravel()
    G = int(codes.max()) + 1
    if G < 2:
        raise ValueError("cov_type='cluster-crv3' needs at least 2 clusters")
    xtx = X.T @ X
    order = np.argsort(codes, kind="stable")
    bounds = np.searchsorted(codes[order], np.arange(G + 1))
    D = np.empty((G, U.shape[1] * k))
    for g in range(G):
        rows = order[bounds[g]:bounds[g + 1]]
        Xg = X[rows]
        A = xtx - Xg.T @ Xg
        if np.linalg.matrix_rank(A) < k:
            raise ValueError(
                f"cov_type='cluster-crv3': leaving out cluster {g} (in order of the sorted "
                "labels) makes the design rank deficient (a column constant within or "
                "only present in that cluster)"
            )
        # b_(g) - b = -(X'X - Xg'Xg)^{-1} Xg' Ug, since X'U = 0
        D[g] = -np.linalg.solve(A, Xg.T @ U[rows]).T.ravel()
    cov = D.T @ D
    if use_correction:
        cov = cov * ((G - 1.0) / G)
    return cov, (G,)
