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
  summary tables.

If a statsmodels internal (a private name) ever becomes necessary, import it
here and nowhere else.
"""

import numpy as np
import pandas as pd  # noqa: F401  (the doctests use it)
from statsmodels.iolib.summary import Summary, summary_params, table_extend
from statsmodels.iolib.table import SimpleTable
from statsmodels.tools.sm_exceptions import ConvergenceWarning
from statsmodels.regression.linear_model import OLS
from statsmodels.multivariate.multivariate_ols import (
    MultivariateLS,
    MultivariateTestResults,
)

__all__ = [
    "MultivariateLS",
    "MultivariateTestResults",
    "OLS",
    "ConvergenceWarning",
    "Summary",
    "SimpleTable",
    "fit_multivariate_ls",
    "term_hypotheses",
    "coefficient_table",
]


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
