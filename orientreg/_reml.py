"""The (RE)ML engine of the multivariate mixed models: statistics, criterion, optimiser.

Private: :class:`~orientreg.mixed.MixedBezierRegression` (in memory and on the
dask path) and :func:`orientreg.joint.joint_person_covs` run it.  The model of
a p-vector response ``y`` of trial ``j`` in cell ``c`` of group ``i`` is
``y_icj = B' x_icj + u_i + v_ic + e_icj`` with unstructured ``p x p``
covariances ``Sigma_u``, ``Sigma_v`` (none with one grouping term) and
``Sigma_e`` (see :mod:`orientreg.mixed`).  As statsmodels'
``mixed_linear_model`` separates ``MixedLMParams`` and the ``loglike``,
``score`` and ``hessian`` methods from the fit loop, this module holds

- :class:`Stats`, the sufficient statistics of the nested design (from the
  per-trial responses or from per-cell sums);
- :func:`criterion`, the (RE)ML log-likelihood profiled over ``B`` and its
  gradient in the covariances; :func:`information`, the expected information
  of the covariances;
- :class:`CovParams`, the covariance parameters as lower Cholesky factors and
  their packed vector ``theta``;
- :func:`moment_start`, the moment starting values, and :func:`fit`, the
  optimiser (EM, Fisher scoring with a trust region and step halving, BFGS),
  which only calls the functions above.
"""

import warnings

import numpy as np
from scipy import linalg, optimize, sparse

from orientreg import compat

LOG2PI = np.log(2.0 * np.pi)


def indicator(codes, n):
    """Sparse (n, len(codes)) indicator: row g sums the entries with code g."""
    m = len(codes)
    return sparse.csr_matrix((np.ones(m), (codes, np.arange(m))), shape=(n, m))


def sum_by(ind, values):
    """Sums of ``values`` (m, ...) over the groups of an indicator (n, m)."""
    shape = values.shape
    out = ind @ values.reshape(shape[0], -1)
    return np.asarray(out).reshape((ind.shape[0],) + shape[1:])


def tril_index(p):
    return np.tril_indices(p)


def chol_inverse(L):
    """Inverse of ``A = L L'`` from its lower Cholesky factor (LAPACK potri)."""
    inv, info = linalg.lapack.dpotri(L, lower=1)
    if info != 0:
        raise np.linalg.LinAlgError("potri failed")
    inv = np.tril(inv)
    return inv + np.tril(inv, -1).T


def chol_logdet(A):
    """Cholesky factor(s) and log-determinant(s) of SPD matrices (..., p, p)."""
    L = np.linalg.cholesky(A)
    return L, 2.0 * np.log(np.diagonal(L, axis1=-2, axis2=-1)).sum(axis=-1)


class Stats:
    """Sufficient statistics of the nested design (built once per model)."""

    def __init__(self, Y, X, top, cell, n_top, n_cell):
        ind = indicator(cell, n_cell)
        n_c, xbar, Xw = self.within_design(X, cell, n_cell)
        ybar = sum_by(ind, Y) / n_c[:, None]
        Yw = Y - ybar[cell]
        self._set(X, top, cell, n_top, n_cell, n_c, xbar, Xw, ybar, Xw.T @ Yw, Yw.T @ Yw)

    @classmethod
    def from_cell_sums(cls, X, top, cell, n_top, n_cell, ysum, Wxy, Wyy):
        """The statistics from per-cell sums of ``Y`` (n_cell, p) and the within-cell
        cross products ``Wxy = Xw' Y`` (``Xw`` of :meth:`within_design`) and
        ``Wyy = sum_c (Y_c - ybar_c)' (Y_c - ybar_c)``: no per-trial responses."""
        self = cls.__new__(cls)
        n_c, xbar, Xw = cls.within_design(X, cell, n_cell)
        ybar = np.asarray(ysum, dtype=float) / n_c[:, None]
        self._set(X, top, cell, n_top, n_cell, n_c, xbar, Xw, ybar, np.asarray(Wxy, dtype=float),
                  np.asarray(Wyy, dtype=float))
        return self

    @staticmethod
    def within_design(X, cell, n_cell):
        """Cell sizes, cell means of ``X`` and its within-cell deviations ``Xw``."""
        ind = indicator(cell, n_cell)
        n_c = np.bincount(cell, minlength=n_cell).astype(float)
        xbar = sum_by(ind, X) / n_c[:, None]
        return n_c, xbar, X - xbar[cell]

    def _set(self, X, top, cell, n_top, n_cell, n_c, xbar, Xw, ybar, Wxy, Wyy):
        N, k = X.shape
        p = ybar.shape[1]
        self.N, self.p, self.k = N, p, k
        self.n_top, self.n_cell = n_top, n_cell
        self.n_c = n_c
        self.ybar, self.xbar = ybar, xbar
        self.Wxx, self.Wxy, self.Wyy = Xw.T @ Xw, Wxy, Wyy
        self.df_within = N - n_cell
        self.sum_log_n = float(np.log(n_c).sum())
        # the group of every cell
        top_of_cell = np.zeros(n_cell, dtype=np.intp)
        top_of_cell[cell] = top
        self.top_of_cell = top_of_cell
        sizes, size_of_cell = np.unique(n_c, return_inverse=True)
        self.sizes = sizes
        self.size_of_cell = size_of_cell
        nS = len(sizes)
        self.count = np.bincount(size_of_cell, minlength=nS).astype(float)
        order = np.argsort(size_of_cell, kind="stable")
        bounds = np.concatenate([[0], np.cumsum(self.count.astype(np.intp))])
        blocks = [order[bounds[j]:bounds[j + 1]] for j in range(nS)]  # a loop over cell sizes
        self.Qxx = np.stack([xbar[b].T @ xbar[b] for b in blocks])
        self.Qxy = np.stack([xbar[b].T @ ybar[b] for b in blocks])
        self.Qyy = np.stack([ybar[b].T @ ybar[b] for b in blocks])
        # per (group, cell size): number of cells, sums of cell means
        tind = indicator(top_of_cell, n_top)
        onehot = np.zeros((n_cell, nS))
        onehot[np.arange(n_cell), size_of_cell] = 1.0
        self.m_is = sum_by(tind, onehot)  # (m, nS)
        self.x_is = sum_by(tind, onehot[:, :, None] * xbar[:, None, :])  # (m, nS, k)
        self.y_is = sum_by(tind, onehot[:, :, None] * ybar[:, None, :])  # (m, nS, p)


# ---------------------------------------------------------------------- criterion
def criterion(st, Lu, Lv, Le, reml, grad=True, keep=False):
    """(RE)ML log-likelihood, profiled over B, and its gradient in the covariances.

    Parameters
    ----------
    st : Stats
    Lu, Lv, Le : ndarray (p, p)
        Lower Cholesky-type factors of the group, cell and residual
        covariances (``Lv`` None for one grouping term).
    reml : bool
    grad : bool
        Also return the matrix gradients ``dl/dSigma`` (symmetric, p x p).
    keep : bool
        Also return the intermediate quantities the results need.

    Returns
    -------
    llf, grads (tuple of three or None), extra (dict or None)
    """
    p, k, N = st.p, st.k, st.N
    I = np.eye(p)
    Su = Lu @ Lu.T
    Sv = np.zeros((p, p)) if Lv is None else Lv @ Lv.T
    Se = Le @ Le.T
    try:
        cSe, ldSe = chol_logdet(Se)
        D = Sv[None] + Se[None] / st.sizes[:, None, None]
        _, ldD = chol_logdet(D)
    except np.linalg.LinAlgError:  # a singular residual covariance: outside the space
        return -np.inf, None, None
    Seinv = linalg.cho_solve((cSe, True), I)
    Dinv = np.linalg.inv(D)
    Dinv = 0.5 * (Dinv + np.swapaxes(Dinv, 1, 2))
    # group level: S_i, T_i, yq_i
    nS = len(st.sizes)
    S = (st.m_is @ Dinv.reshape(nS, -1)).reshape(-1, p, p)
    # T_i = sum_s D_s^-1 kron x_is', (m, p, p k), columns (b, l)
    T = np.einsum("sab,isl->iabl", Dinv, st.x_is).reshape(-1, p, p * k)
    yq = np.einsum("sab,isb->ia", Dinv, st.y_is)
    M = I + Lu.T @ S @ Lu
    cM, ldM = chol_logdet(M)
    Minv = np.linalg.inv(M)
    G = Lu @ Minv @ Lu.T  # Sigma_u (I + S Sigma_u)^-1
    cMinv = np.linalg.inv(cM)  # C^-1, so that G = (Lu C^-T)(Lu C^-T)'
    R = (cMinv @ Lu.T) @ T  # C^-1 Lu' T_i  (m, p, pk)
    ry = (cMinv @ (Lu.T @ yq[:, :, None]))[:, :, 0]
    # fixed-effects information and score, coordinate-major (a, k)
    A = np.kron(Seinv, st.Wxx) + np.einsum("sab,skl->akbl", Dinv, st.Qxx).reshape(p * k, p * k)
    Rs = R.reshape(-1, p * k)
    A -= Rs.T @ Rs
    A = 0.5 * (A + A.T)
    b = (st.Wxy @ Seinv).T.ravel() + np.einsum("skb,sba->ak", st.Qxy, Dinv).ravel() - Rs.T @ ry.ravel()
    yVy = (np.sum(Seinv * st.Wyy) + np.einsum("sab,sab->", Dinv, st.Qyy) - np.sum(ry**2))
    try:
        cA = linalg.cho_factor(A, lower=True)
    except linalg.LinAlgError:
        return -np.inf, None, None
    beta = linalg.cho_solve(cA, b)
    ldA = 2.0 * np.log(np.diag(cA[0])).sum()
    quad = yVy - b @ beta
    ldV = st.df_within * ldSe + p * st.sum_log_n + st.count @ ldD + ldM.sum()
    if reml:
        llf = -0.5 * ((N * p - k * p) * LOG2PI + ldV + ldA + quad)
    else:
        llf = -0.5 * (N * p * LOG2PI + ldV + quad)
    if not grad and not keep:
        return llf, None, None
    B = beta.reshape(p, k).T  # (k, p)
    Rp = st.y_is - st.x_is @ B  # (m, nS, p) sums of cell residual means
    q = np.einsum("sab,isb->ia", Dinv, Rp)
    h = np.einsum("iab,ib->ia", G, q)
    a = q - np.einsum("iab,ib->ia", S, h)
    SG = np.einsum("iab,ibc->iac", S, G)
    Gu = 0.5 * (a.T @ a - (S - np.einsum("iab,ibc->iac", SG, S)).sum(axis=0))
    rr = (st.Qyy - np.einsum("kb,ska->sba", B, st.Qxy) - np.einsum("ska,kb->sab", st.Qxy, B)
          + np.einsum("ka,skl,lb->sab", B, st.Qxx, B))
    cross = np.einsum("isa,ib->sab", Rp, h)
    hh = np.einsum("is,ia,ib->sab", st.m_is, h, h)
    inner = rr - cross - np.swapaxes(cross, 1, 2) + hh
    mG = (st.m_is.T @ G.reshape(len(G), -1)).reshape(nS, p, p)
    inner -= st.count[:, None, None] * D - mG  # a a' - M_cc summed, before D^-1 . D^-1
    W = st.Wyy - B.T @ st.Wxy - st.Wxy.T @ B + B.T @ st.Wxx @ B
    inner_e = W - st.df_within * Se
    Ainv = None
    if reml:
        Ainv = chol_inverse(cA[0])
        A4 = Ainv.reshape(p, k, p, k)
        Yt = (T.reshape(-1, p * k) @ Ainv).reshape(T.shape)  # rows of (A^-1 T_i')'
        P_i = np.einsum("iac,ibc->iab", T, Yt)
        ISG = I[None] - SG
        Gu += 0.5 * (ISG @ P_i @ np.swapaxes(ISG, 1, 2)).sum(axis=0)
        EAE = np.einsum("akbl,skl->sab", A4, st.Qxx)
        Y4 = Yt.reshape(st.n_top, p, p, k)  # [i, b', a, k]
        EY = np.einsum("isk,ibak->isab", st.x_is, Y4)  # E(x_is) A^-1 T_i'
        cross2 = np.einsum("isab,ibc->sac", EY, G)
        GPG = (st.m_is.T @ (G @ P_i @ G).reshape(len(G), -1)).reshape(nS, p, p)
        inner += EAE - cross2 - np.swapaxes(cross2, 1, 2) + GPG
        inner_e = inner_e + np.einsum("akbl,kl->ab", A4, st.Wxx)
    gs = 0.5 * Dinv @ inner @ Dinv
    Gv = gs.sum(axis=0)
    Ge = 0.5 * Seinv @ inner_e @ Seinv + (gs / st.sizes[:, None, None]).sum(axis=0)
    sym = lambda X: 0.5 * (X + X.T)  # noqa: E731
    grads = (sym(Gu), sym(Gv), sym(Ge))
    extra = None
    if keep:
        if Ainv is None:
            Ainv = chol_inverse(cA[0])
        extra = dict(B=B, Ainv=0.5 * (Ainv + Ainv.T), a=a, G=G, q=q, Dinv=Dinv, Su=Su, Sv=Sv, Se=Se)
    return llf, grads, extra


def chol_jacobian(L):
    """d vech(L L') / d vech(L), lower triangles row-major as ``tril_index``."""
    p = L.shape[0]
    i, j = tril_index(p)
    I = np.eye(p)
    Jf = np.einsum("ac,bd->abcd", I, L) + np.einsum("bc,ad->abcd", I, L)
    return Jf[i, j][:, i, j]


def chol_curvature(Gm):
    """Second derivative of ``tr(Gm L L')`` in vech(L): ``2 Gm_ab`` within a column."""
    p = Gm.shape[0]
    i, j = tril_index(p)
    Cf = 2.0 * np.einsum("ab,cd->acbd", Gm, np.eye(p))
    return Cf[i, j][:, i, j]


def duplication(p):
    """(p*p, p(p+1)/2) matrix: column j is vec(E_j) (row-major) of the j-th lower-triangle element."""
    i, j = tril_index(p)
    Dp = np.zeros((p * p, len(i)))
    Dp[i * p + j, np.arange(len(i))] = 1.0
    Dp[j * p + i, np.arange(len(i))] = 1.0
    return Dp


def information(st, Su, Sv, Se):
    """Expected (ML) information of the covariances, in their lower-triangle elements.

    ``0.5 tr(V^-1 dV/ds_a V^-1 dV/ds_b)`` for the elements ``s_a`` of the
    lower triangles of ``Sigma_u``, ``Sigma_v`` (if any) and ``Sigma_e``, in
    that order, from the same per-(group, cell size) blocks as the criterion:
    the scaled cell means of group ``i`` have inverse covariance blocks
    ``X_cc' = delta_cc' A_c - A_c G_i A_c'`` (``A_c = D_c^-1``), the
    within-cell deviations ``Sigma_e^-1``; every element is a sum of traces
    ``tr(P E Q F)`` of ``p x p`` blocks.
    """
    p = st.p
    nS = len(st.sizes)
    D = Se[None] / st.sizes[:, None, None]
    if Sv is not None:
        D = D + Sv[None]
    A = np.linalg.inv(D)
    A = 0.5 * (A + np.swapaxes(A, 1, 2))  # (nS, p, p)
    m = st.m_is  # (n, nS)
    S = (m @ A.reshape(nS, -1)).reshape(-1, p, p)
    G = np.linalg.solve(np.eye(p)[None] + Su[None] @ S, np.broadcast_to(Su, S.shape))
    G = 0.5 * (G + np.swapaxes(G, 1, 2))  # Su (I + S Su)^-1
    GS = G @ S
    K = S - S @ GS  # sum of the blocks
    J = np.einsum("sab,ibc->isac", A, np.eye(p)[None] - GS)  # row sums A_s (I - G S)
    AG = np.einsum("sab,ibc->isac", A, G)
    H = np.einsum("isab,tbc->istac", AG, A)  # A_s G A_t  (n, nS, nS, p, p)
    Hd = H[:, np.arange(nS), np.arange(nS)]  # (n, nS, p, p)
    levels = [("u", None)] + ([("v", np.ones(nS))] if Sv is not None else []) + \
        [("e", 1.0 / st.sizes)]

    def tpq(P, Q, w):
        # sum_n w_n tr(P_n E Q_n F) as a (p^2, p^2) matrix: M[(a,b),(c,i)] = P_ia Q_bc
        Pt = np.swapaxes(P.reshape(-1, p, p), 1, 2).reshape(-1, p * p)  # (n, (a, i))
        Mx = (Pt * np.ravel(w)[:, None]).T @ Q.reshape(-1, p * p)  # ((a, i), (b, c))
        return Mx.reshape(p, p, p, p).transpose(0, 2, 3, 1).reshape(p * p, p * p)

    Dp = duplication(p)
    blocks = {}
    for ia, (la, wa) in enumerate(levels):
        for ib, (lb, wb) in enumerate(levels):
            if ib < ia:
                continue
            if la == "u" and lb == "u":
                M = tpq(K, K, np.ones(len(K)))
            elif la == "u":
                M = tpq(J, np.swapaxes(J, -1, -2), (m * wb[None]).ravel())
            else:
                wab = wa * wb
                cnt = st.count * wab
                M = tpq(A, A, cnt)
                w2 = (m * wab[None]).ravel()
                M -= tpq(np.broadcast_to(A, Hd.shape), Hd, w2) + tpq(Hd, np.broadcast_to(A, Hd.shape), w2)
                w3 = (m[:, :, None] * m[:, None, :] * wb[None, :, None] * wa[None, None, :]).ravel()
                M += tpq(H, np.swapaxes(H, 1, 2), w3)
                if la == "e" and lb == "e" and st.df_within > 0:
                    Si = np.linalg.inv(Se)
                    M += st.df_within * np.einsum("ia,bc->abci", Si, Si).reshape(p * p, p * p)
            blocks[ia, ib] = 0.5 * Dp.T @ M @ Dp
    nl = len(levels)
    q = Dp.shape[1]
    F = np.zeros((nl * q, nl * q))
    for (ia, ib), Bk in blocks.items():
        F[ia * q:(ia + 1) * q, ib * q:(ib + 1) * q] = Bk
        F[ib * q:(ib + 1) * q, ia * q:(ia + 1) * q] = Bk.T
    return 0.5 * (F + F.T)


def floor_eig(S, floor):
    """``S`` (symmetrised) with its eigenvalues raised to at least ``floor``."""
    w, V = np.linalg.eigh(0.5 * (S + S.T))
    return (V * np.maximum(w, floor)) @ V.T


def psd_factor(S, what):
    """A lower factor L with L L' = S for a positive semi-definite S."""
    S = 0.5 * (S + S.T)
    try:
        return np.linalg.cholesky(S)
    except np.linalg.LinAlgError:
        pass
    w, V = np.linalg.eigh(S)
    if what is not None and w.min() < -1e-10 * max(1.0, abs(w).max()):
        raise ValueError(f"{what} is not positive semi-definite (eigenvalue {w.min():.3g})")
    w = np.clip(w, 0.0, None)
    # a QR of the symmetric square root gives a triangular factor
    Rt = np.linalg.qr((V * np.sqrt(w)).T, mode="r")
    L = Rt.T
    return L * np.where(np.diag(L) < 0, -1.0, 1.0)[None, :]


class CovParams:
    """The covariance parameters: lower factors ``L`` with ``Sigma = L L'``.

    Parameters
    ----------
    Lu, Lv, Le : ndarray (p, p)
        Factors of the group, cell (None for one grouping term) and residual
        covariances.

    Notes
    -----
    The packed vector ``theta`` (:meth:`theta`, :meth:`from_theta`) holds the
    lower triangles, row-major as :func:`tril_index`, of ``Lu``, ``Lv`` (if
    any) and ``Le`` in that order: the coordinates of the optimiser.
    """

    def __init__(self, Lu, Lv, Le):
        self.Lu, self.Lv, self.Le = Lu, Lv, Le

    @property
    def factors(self):
        """``(Lu, Lv, Le)``."""
        return self.Lu, self.Lv, self.Le

    def present(self):
        """The factors that are not None, in the order of ``theta``."""
        return [L for L in self.factors if L is not None]

    def theta(self):
        """The packed lower triangles."""
        i, j = tril_index(self.Le.shape[0])
        return np.concatenate([L[i, j] for L in self.present()])

    @classmethod
    def from_theta(cls, theta, p):
        """The factors of a packed vector (two blocks: no ``Lv``)."""
        i, j = tril_index(p)
        n = len(i)
        out = []
        for r in range(len(theta) // n):
            L = np.zeros((p, p))
            L[i, j] = theta[r * n:(r + 1) * n]
            out.append(L)
        if len(out) == 2:
            return cls(out[0], None, out[1])
        return cls(*out)

    @classmethod
    def from_covs(cls, cov_re, cov_resid, what):
        """Factors of one or two positive semi-definite random-effect covariances
        (``what``: their names in a message, one per covariance) and a positive
        definite residual one."""
        Ls = [psd_factor(np.asarray(c, dtype=float), w) for c, w in zip(cov_re, what)]
        Le = np.linalg.cholesky(np.asarray(cov_resid, dtype=float))
        return cls(Ls[0], Ls[1] if len(Ls) == 2 else None, Le)


def check_trial_level(S, st, endog_names, what):
    """ValueError unless the trial-level covariance ``S`` is non-singular.

    Singular relative to itself (smallest eigenvalue at most ``1e-10`` times
    the largest) *and* absolutely: at most ``1e-14`` times the responses'
    mean square (a residual standard deviation below 1e-7 of their size is
    rounding, not variation: identical or constant curves).  Used on the
    moment start and on the fitted residual covariance.
    """
    ref = float(np.sum(st.n_c @ (st.ybar ** 2)) + np.trace(st.Wyy)) / (st.N * st.p)
    w = np.linalg.eigvalsh(S) if np.all(np.isfinite(S)) else np.array([np.nan])
    if not w.min() > max(1e-10 * w.max(), 1e-14 * ref):  # NaN too
        raise ValueError(
            f"{what}: smallest eigenvalue {w.min():.3g} against the responses' mean square "
            f"{ref:.3g}; the {st.p} response columns"
            f"{'' if endog_names is None else ' ' + str(list(endog_names))} do not vary within cells "
            "in some direction (identical or constant curves, exactly fitted curves, or more "
            "control points than the curves' variation supports); use a lower degree or "
            "fewer knots, or check the data"
        )


def ols_from_stats(st, X):
    """OLS coefficients and the covariance of their residuals (as ``np.cov``, plus
    ``1e-12 I``) from the sufficient statistics: within-cell residual moments
    plus the cell means' spread about the grand mean."""
    XtY = st.Wxy + (st.xbar * st.n_c[:, None]).T @ st.ybar
    XtX = X.T @ X
    try:
        beta = linalg.cho_solve(linalg.cho_factor(XtX), XtY)
    except linalg.LinAlgError:
        beta, *_ = np.linalg.lstsq(XtX, XtY, rcond=None)
    W = st.Wyy - st.Wxy.T @ beta - beta.T @ st.Wxy + beta.T @ st.Wxx @ beta
    e = st.ybar - st.xbar @ beta  # cell means of the residuals
    d = e - (st.n_c @ e) / st.N
    tot = (W + (d * st.n_c[:, None]).T @ d) / (st.N - 1)
    return beta, 0.5 * (tot + tot.T) + 1e-12 * np.eye(st.p)


def moment_start(st, X, Y, n_terms, endog_names):
    """Moment (ANOVA-type) starting values from the OLS residuals.

    Parameters
    ----------
    st : Stats
    X : ndarray (n, k)
        The design.
    Y : ndarray (n, p) or None
        The per-trial responses; None: OLS from the statistics
        (:func:`ols_from_stats`).
    n_terms : {1, 2}
        Number of grouping terms.
    endog_names : list of str
        The response columns, for the message of a singular residual covariance.

    Returns
    -------
    CovParams
    """
    if Y is not None:
        try:  # normal equations (the start only needs to be close); lstsq if singular
            beta = linalg.cho_solve(linalg.cho_factor(X.T @ X), X.T @ Y)
        except linalg.LinAlgError:
            beta, *_ = np.linalg.lstsq(X, Y, rcond=None)
        E = Y - X @ beta
        p = E.shape[1]
        tot = np.cov(E.T) + 1e-12 * np.eye(p)
    else:
        beta, tot = ols_from_stats(st, X)
        p = st.p
    if st.df_within > 0:
        Xw_res = st.Wyy - st.Wxy.T @ beta - beta.T @ st.Wxy + beta.T @ st.Wxx @ beta
        Se = Xw_res / max(st.df_within, 1)
    else:
        Se = tot / 2
    Se = 0.5 * (Se + Se.T)
    # without within-cell df, Se is half the OLS residual covariance (less its 1e-12 I)
    check_trial_level(Se if st.df_within > 0 else Se - 0.5e-12 * np.eye(p), st, endog_names,
                      "the residual (trial-level) covariance of the control points is singular")
    # ANOVA-type moments of the OLS residuals: cell means about their
    # group's mean, group means about the grand mean
    floor = 1e-3 * np.trace(tot) / p
    cell_mean = st.ybar - st.xbar @ beta  # (C, p)
    top = st.top_of_cell
    n_cells = np.bincount(top, minlength=st.n_top).astype(float)
    inv_n = float(np.mean(1.0 / st.n_c))
    if n_terms == 2:
        g_mean = np.zeros((st.n_top, p))
        np.add.at(g_mean, top, cell_mean)
        g_mean /= n_cells[:, None]
        dv = cell_mean - g_mean[top]
        Sv = dv.T @ dv / max(st.n_cell - st.n_top, 1) - inv_n * Se
        Sv = floor_eig(Sv, floor)
        within_top = Sv + inv_n * Se
        du = g_mean - g_mean.mean(axis=0)
        Su = du.T @ du / (st.n_top - 1) - float(np.mean(1.0 / n_cells)) * within_top
        Ls = [np.linalg.cholesky(floor_eig(Su, floor)), np.linalg.cholesky(Sv)]
    else:
        du = cell_mean - cell_mean.mean(axis=0)  # cells are trials here
        g_mean = np.zeros((st.n_top, p))
        np.add.at(g_mean, top, cell_mean)
        n_top = np.bincount(top, minlength=st.n_top).astype(float)
        g_mean /= n_top[:, None]
        dw = cell_mean - g_mean[top]
        Se = dw.T @ dw / max(st.N - st.n_top, 1)
        Se = floor_eig(Se, floor)
        du = g_mean - g_mean.mean(axis=0)
        Su = du.T @ du / (st.n_top - 1) - float(np.mean(1.0 / n_top)) * Se
        Ls = [np.linalg.cholesky(floor_eig(Su, floor))]
    Le = np.linalg.cholesky(Se)
    return CovParams(Ls[0], (Ls[1] if n_terms == 2 else None), Le)


def pack(mats):
    """The lower triangles (row-major, :func:`tril_index`) of the matrices not None, joined."""
    mats = [M for M in mats if M is not None]
    i, j = tril_index(mats[0].shape[0])
    return np.concatenate([M[i, j] for M in mats])


def fit(st, start, reml=True, maxiter=2000, em_iter=0, gtol=1e-6, tol_grad=1e-4, disp=False,
        score_iter=50):
    """Maximise the (RE)ML criterion over the covariance factors.

    Parameters
    ----------
    st : Stats
    start : CovParams
        Starting factors (e.g. :func:`moment_start`).
    reml, maxiter, em_iter, gtol, tol_grad, disp, score_iter
        As :meth:`orientreg.mixed.MixedBezierRegression.fit`, whose Notes
        describe the iterations and the convergence figure.

    Returns
    -------
    llf : float
    extra : dict
        The estimates and intermediate quantities of :func:`criterion` with
        ``keep=True`` at the optimum: ``B`` (k, p), ``Ainv`` (the inverse GLS
        information, coordinate-major), ``Su``, ``Sv``, ``Se``, and ``a``,
        ``G``, ``q``, ``Dinv`` for the BLUPs.
    info : dict
        ``converged``, ``em_iter``, ``score_iter``, ``n_iter`` (BFGS),
        ``gradient`` (the convergence figure), ``message``.

    Warns
    -----
    statsmodels ConvergenceWarning
        When the convergence figure is above ``tol_grad sqrt(n_trials)``.
    """
    p = st.p
    Lu, Lv, Le = start.factors
    n_units = [st.n_top, st.n_cell, st.N]
    last = -np.inf
    n_em = 0
    for it in range(int(em_iter)):
        llf, (Gu, Gv, Ge), _ = criterion(st, Lu, Lv, Le, reml)
        n_em += 1
        new = []
        for L, Gm, n in zip((Lu, Lv, Le), (Gu, Gv, Ge), n_units):
            if L is None:
                new.append(None)
                continue
            S = L @ L.T
            S = S + (2.0 / n) * S @ Gm @ S
            new.append(psd_factor(0.5 * (S + S.T), None))
        Lu, Lv, Le = new
        if abs(llf - last) <= 1e-10 * max(1.0, abs(llf)):
            break
        last = llf

    last_grads = [None]
    last_keep = [None, None, None]  # theta, llf, extra of the last evaluation (REML)

    def f(theta):
        Lu_, Lv_, Le_ = CovParams.from_theta(theta, p).factors
        llf, g, ex = criterion(st, Lu_, Lv_, Le_, reml, keep=reml)
        last_grads[0] = g
        last_keep[:] = [theta.copy(), llf, ex]
        if not np.isfinite(llf):
            return np.inf, np.zeros_like(theta)
        grads = [2.0 * Gm @ L for Gm, L in zip(g, (Lu_, Lv_, Le_)) if L is not None]
        return -llf, -pack(grads)

    i_row = tril_index(p)[0]
    tol_crit = tol_grad * np.sqrt(st.N)
    scale = np.concatenate([np.sqrt(np.maximum(np.diag(L @ L.T), 1e-300))[i_row]
                            for L in (Lu, Lv, Le) if L is not None])

    def crit_of(theta, g):
        return float(np.max(np.abs(g) * np.maximum(np.abs(theta), 1e-3 * scale)))

    # Newton-type steps on the Cholesky factors theta: the exact (RE)ML
    # gradient; as Hessian the expected ML information of the covariances
    # (information) carried to theta by the Jacobian of Sigma = L L',
    # plus the exact second-order term of that map (2 dl/dSigma per
    # column of L, which makes singular components converge fast), with
    # eigenvalues made positive; step halving ensures ascent
    budget = int(maxiter)
    Ls = [Lu, Lv, Le]
    theta = pack(Ls)
    fval, g = f(theta)
    grads = last_grads[0]
    crit = crit_of(theta, g)
    n_score = 0
    tol_newton = 1e-2 * tol_crit  # a margin: Newton steps are cheap near the optimum
    while n_score < min(int(score_iter), budget) and np.isfinite(fval) and crit > tol_newton:
        Sig = [None if L is None else L @ L.T for L in Ls]
        try:
            Fi = information(st, Sig[0], Sig[1], Sig[2])
        except np.linalg.LinAlgError:
            break
        Jb = linalg.block_diag(*[chol_jacobian(L) for L in Ls if L is not None])
        Cb = linalg.block_diag(*[chol_curvature(Gm) for Gm, L in zip(grads, Ls)
                                 if L is not None])
        H = Jb.T @ Fi @ Jb - Cb
        w, U = np.linalg.eigh(H)
        w = np.maximum(np.abs(w), 1e-10 * np.abs(w).max())
        step = U @ ((U.T @ -g) / w)
        big = np.max(np.abs(step) / scale)  # a trust region: half a start sd per step
        if big > 0.5:
            step = step * (0.5 / big)
        alpha, accepted = 1.0, False
        for _ in range(20):
            th_new = theta + alpha * step
            fv_new, g_new = f(th_new)
            grads_new = last_grads[0]
            if np.isfinite(fv_new) and fv_new <= fval + 1e-12 * max(1.0, abs(fval)):
                accepted = True
                break
            alpha *= 0.5
        if not accepted:
            break
        n_score += 1
        small = fval - fv_new <= 1e-13 * max(1.0, abs(fval))
        theta, fval, g, grads = th_new, fv_new, g_new, grads_new
        Ls = list(CovParams.from_theta(theta, p).factors)
        crit = crit_of(theta, g)
        if small and crit <= tol_crit:
            break

    # BFGS on Cholesky factors scaled by the start's standard deviations,
    # where scoring has not met the criterion (boundary, iteration budget)
    def fs(z):
        val, g = f(z * scale)
        return val, g * scale

    z = theta / scale
    n_iter, msg = 0, "Fisher scoring converged"
    budget -= n_score
    for _ in range(3 if crit > tol_crit and budget > 0 else 0):  # restarts reset the Hessian
        opt = optimize.minimize(fs, z, jac=True, method="BFGS",
                                options=dict(maxiter=budget, gtol=gtol, disp=disp))
        z, n_iter, msg = opt.x, n_iter + int(opt.nit), str(opt.message)
        theta = z * scale
        fval, g = f(theta)
        crit = crit_of(theta, g)
        if crit <= tol_crit:
            break
    llf = -fval
    Le = CovParams.from_theta(theta, p).factors[2]
    check_trial_level(Le @ Le.T, st, None, "the fitted residual (trial-level) covariance is "
                      "singular (on the boundary: no variation between trials of a cell)")
    converged = bool(np.isfinite(llf) and crit <= tol_crit)
    if not converged:
        warnings.warn(
            f"MixedBezierRegression did not converge: largest scaled gradient {crit:.3g} "
            f"> {tol_crit:.3g} after {n_em} EM, {n_score} Fisher scoring and {n_iter} BFGS "
            f"iterations ({msg}); the estimates may be inaccurate",
            compat.ConvergenceWarning, stacklevel=3,
        )
    if last_keep[2] is not None and np.array_equal(last_keep[0], theta):
        llf, extra = last_keep[1], last_keep[2]
    else:
        Lu, Lv, Le = CovParams.from_theta(theta, p).factors
        llf, _, extra = criterion(st, Lu, Lv, Le, reml, grad=False, keep=True)
    info = dict(converged=converged, em_iter=n_em, score_iter=n_score, n_iter=n_iter,
                gradient=crit, message=msg)
    return float(llf), extra, info
