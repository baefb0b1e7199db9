"""Where in the movement: time-resolved tests on tangent curves.

The control-point MANOVA of :class:`~orientreg.model.BezierRegression` says
*whether* a term matters; this module says *where* in relative time it does,
in the spirit of statistical parametric mapping of 1-D curves (Pataky 2013,
2016), with formulas, covariates and repeated measures.

- :func:`curve_test`: at every grid point ``u_k`` the multivariate
  (3-component) test of one formula term in the linear model of the tangent
  curves ``Z(u_k)`` on the design, and inference on the whole curve from the
  permutation distribution of the maximum over time (Nichols & Holmes 2002),
  permuting the reduced model's residuals (Freedman & Lane 1983), and whole
  people, whole person x condition cells within people (split-plot) or
  trials within cells when ``groups`` is given;
- :func:`curve_posthoc`: pairwise comparisons of the levels of a factor, with
  the family-wise error controlled by the maximum over pairs and time in the
  same permutations;
- the parametric counterpart from the control points, exact pointwise Wald
  statistics of a contrast at every ``t`` and simultaneous bands over all
  ``t`` and coordinates, is :mod:`orientreg.contrast`
  (:func:`~orientreg.contrast.contrast_curve`,
  :class:`~orientreg.contrast.ContrastCurve`; also importable from here).

Notes
-----
**The pointwise statistic.**  At grid point ``k`` let ``E_k`` be the 3 x 3
residual SSCP of the full model and ``H_k`` the hypothesis SSCP of the term
(reduced minus full residual SSCP).  The statistic is the Wald statistic of
the term with the residual covariance ``S_k = E_k / df_resid``::

    W_k = df_resid * trace(H_k E_k^{-1})

that is ``df_resid`` times the Hotelling-Lawley trace of the MANOVA.  For a
term with one design column (a two-level factor, a covariate) it is exactly
the (two-sample) Hotelling T2; in general it is the Wald statistic of all the
term's coefficients.  Points where every curve takes the same value (the
pinned ends ``u_0`` and ``u_{n-1}`` of slerp residuals) have no residual
variance: their statistic is 0 and they take no part in the inference.

**Permutations** (the max statistic of Nichols & Holmes 2002).  With
``groups=None`` the residuals ``R_0`` of the reduced model (the formula
without the term) are permuted over trials and added back to the reduced
fit (Freedman & Lane 1983).  A term that varies between people
(``groups="subject"`` and constant within each person) is tested by
permuting the people: each person's values of the term's design columns go
to another person, the other terms staying in place (the term's person
labels are exchanged; with no other terms and equal numbers of trials per
person this is the exchange of whole people's curves).

A term that varies within people is tested at the level of its *cells*
(split-plot): the person x condition cells whose trials share a cell
effect.  They are given as the second item of a nested ``groups`` list
(``["subject", "subject:task"]``, as in the mixed model), or, with
``groups="subject"`` alone, found from the term's levels within each person
(the distinct values of the columns the term uses: ``subject x pod`` for
``C(pod)``).  When the term is constant within every cell and some cell
holds replicates, the whole test runs on the cell means (the design and the
curves averaged over each cell's trials, one unit per cell; the term's
coefficients are then those of the unweighted cell means) and ``R_0`` is
permuted between the cells of each person (Freedman-Lane at the cell
level), so a cell's replicates stay together and the cell-level variation
enters the permutation distribution.  Permuting trials within people
instead would split the replicates of a cell and, with person x condition
variation, reject far too often (50-73% at 5% in the simulation of issue
24).  Without replicates (every cell one trial) the trials are permuted
within people; a term that varies within the given cells (a replicate
factor) is tested by permuting trials within the cells.  The observed
labelling counts as one of the ``n_perm + 1`` labellings.

Every permutation reuses one decomposition of the design: the term's
statistics need only ``Q' P R_0`` for an orthonormal basis ``Q`` of the
design, so a block of permutations is one matrix product of permuted ``Q``
with the residuals (or, for person-level permutations, products of person
sums), never a refit.

**Clusters** are the maximal runs of grid points whose statistic exceeds the
critical value; their ends are placed where the linearly interpolated
statistic crosses it.  A cluster's p-value comes from the permutation
distribution of the largest *cluster mass* (the integral over relative time
of the statistic minus the threshold over each run above the same
threshold).

References
----------
Freedman, D. & Lane, D. (1983). A nonstochastic interpretation of reported
significance levels. J. Bus. Econ. Stat. 1, 292-298.
Nichols, T. E. & Holmes, A. P. (2002). Nonparametric permutation tests for
functional neuroimaging. Hum. Brain Mapp. 15, 1-25.
Pataky, T. C., Robinson, M. A. & Vanrenterghem, J. (2013). Vector field
statistical analysis of kinematic and force trajectories. J. Biomech. 46,
2394-2401.
"""

import math

import numpy as np
import pandas as pd
import patsy

from orientreg import compat
from orientreg._design import check_design, formula_design, formula_variables, term_codes
from orientreg._display import SummaryDisplay
from orientreg._gaps import runs
from orientreg._groups import grouping, row_codes
from orientreg._validation import first_ids, integer, probability, work
# the contrast curves were first here: old imports keep working
from orientreg.contrast import ContrastCurve, contrast_curve, results_contrast_curve  # noqa: F401
from orientreg.plotting import plot_curve_posthoc, plot_curve_test
from orientreg.residuals import SlerpResiduals

__all__ = [
    "curve_test",
    "curve_posthoc",
    "CurveTestResults",
    "PairwiseCurveTestResults",
]

#: Floats per block of permuted arrays (about 64 MB of float64).
_BLOCK_FLOATS = 8_000_000
#: Trial indices per block of trial permutations (the (b, n) permutation,
#: its inverse and, within people, the sort keys: about 400 MB at 100k trials).
_BLOCK_INDICES = 16_000_000
#: Floats of one chunk of the permuted products (about 1 MB, to stay in cache).
_CACHE_FLOATS = 131_072


def _rng(seed):
    return seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)


# ---------------------------------------------------------------- the design
def _row_codes(frame):
    """Integer codes of the distinct rows of a DataFrame (sorted), their number and labels."""
    codes, levels = row_codes(frame)
    return codes, len(levels), _row_labels(frame, codes)


def _row_labels(frame, codes):
    """``"a:b"`` labels of the levels ``0..G-1`` of ``codes``, from their first rows."""
    first = np.unique(codes, return_index=True)[1]
    return frame.iloc[first].astype(str).agg(":".join, axis=1).to_numpy()


def _cell_means(codes, n_cells, A):
    """Means of the rows of ``A`` (n, k) over the cells ``codes``, and the cell sizes."""
    order = np.argsort(codes, kind="stable")
    cnt = np.bincount(codes, minlength=n_cells)
    starts = np.concatenate([[0], np.cumsum(cnt)[:-1]])
    return np.add.reduceat(A[order], starts, axis=0) / cnt[:, None], cnt


def _orth(X, rtol=1e-10):
    """Orthonormal basis of the column space of ``X`` (n, p), by SVD."""
    if X.shape[1] == 0:
        return np.zeros((X.shape[0], 0))
    U, s, _ = np.linalg.svd(X, full_matrices=False)
    return U[:, s > rtol * max(s.max(initial=0.0), 1e-300)]


def _log_perms(block_codes):
    """log of the number of permutations within blocks (ties ignored)."""
    sizes = np.bincount(block_codes)
    return float(sum(math.lgamma(s + 1) for s in sizes))


class _Design:
    """The full design, the term's columns, the reduced fit and the grouping.

    The units of the test are the trials, or the person x condition cells (on
    cell means) for a within-person term whose cells hold replicates.
    """

    def __init__(self, data, formula, term, groups):
        if not isinstance(data, SlerpResiduals):
            raise ValueError(f"data must be a SlerpResiduals; got {type(data).__name__}")
        trials = data.trials
        Xdf = formula_design(formula, trials, "data.trials", patsy.EvalEnvironment.capture(2))
        info = Xdf.design_info
        slices = info.term_name_slices
        if term not in slices:
            raise ValueError(
                f"term {term!r} is not a term of formula {formula!r}; its terms are "
                f"{list(slices)}"
            )
        sl = slices[term]
        X = Xdf.to_numpy(dtype=float)
        names = list(Xdf.columns)
        if sl.stop - sl.start == 0 or np.ptp(X[:, sl], axis=0).max() == 0:
            raise ValueError(
                f"term {term!r} has one level (or does not vary) in data.trials: there "
                "is nothing to test"
            )
        check_design(X, names, trials.index)
        self.formula, self.term = formula, term
        self.names = names
        self.term_names = names[sl]
        cols = np.arange(X.shape[1])
        keep = (cols < sl.start) | (cols >= sl.stop)
        self.X1_trials = X[:, sl]
        self.nobs = X.shape[0]
        self.q = sl.stop - sl.start
        self._term_obj = info.terms[list(slices).index(term)]
        self.level = "trial"
        self.groups = groups
        self.group_codes = None
        self.block_codes = None
        self.cells = None
        if groups is not None:
            self._grouping(trials, groups)
        Y = data.tangent
        n_tr, m = Y.shape[:2]
        # points where all curves coincide (the pinned ends) carry no test
        active = np.ptp(Y, axis=0).max(axis=1) > 0
        if not active.any():
            raise ValueError("every curve is the same at every relative time (constant curves, "
                             "e.g. all zero): there is no variation to test")
        self.t = np.asarray(data.t, dtype=float)
        self.active = active
        Ya = np.ascontiguousarray(Y[:, active]).reshape(n_tr, -1)
        unit = "trials"
        if self.level == "cell":
            # the split-plot test: cell means of the design and the curves
            XY, _ = _cell_means(self.cell_codes, self.n_cells, np.concatenate([X, Ya], axis=1))
            X, Ya = XY[:, :X.shape[1]], XY[:, X.shape[1]:]
            unit = "cells"
        X0, X1 = X[:, keep], X[:, sl]
        self.X, self.X0, self.X1 = X, X0, X1
        n = X.shape[0]
        Q0 = _orth(X0) if self.level == "cell" else (np.linalg.qr(X0)[0] if X0.shape[1]
                                                     else np.zeros((n, 0)))
        X1r = X1 - Q0 @ (Q0.T @ X1)
        Q1, T = np.linalg.qr(X1r)
        if self.level == "cell":
            d = np.abs(np.diag(T))
            if d.min() <= 1e-10 * max(d.max(), 1e-300):
                raise ValueError(
                    f"on the means of the {self.n_cells} cells ({self.cells}) term {term!r} is "
                    "aliased with the other terms of the formula: nothing is left to test"
                )
        p = Q0.shape[1] + self.q
        self.n, self.p = n, p
        self.df_resid = n - p
        if self.df_resid < 3:
            raise ValueError(f"{n} {unit} for {p} design columns leave {self.df_resid} "
                             "residual degrees of freedom; at least 3 are needed")
        self.Q0 = Q0
        self.R0 = Ya - Q0 @ (Q0.T @ Ya)  # reduced-model residuals (n, 3 m_a)
        self.Q1, self.T = Q1, T  # X1r = Q1 T
        ma = int(active.sum())
        self.m, self.ma = m, ma
        R = self.R0.reshape(n, ma, 3)
        self.E0 = np.einsum("nki,nkj->kij", R, R)  # reduced residual SSCP per point
        A = (Q1.T @ self.R0).reshape(self.q, ma, 3)
        E = self.E0 - np.einsum("qki,qkj->kij", A, A)
        ev = np.linalg.eigvalsh(E)
        flat = ev[:, 0] <= 1e-12 * np.maximum(ev[:, -1], 1e-300)
        if flat.any():
            times = self.t[active][flat][:5].round(4).tolist()
            raise ValueError(
                f"the residuals of formula {formula!r} do not vary in all three coordinates at "
                f"relative times {times}: the 3 x 3 residual covariance is singular there"
            )

    def _term_cells(self, trials, top):
        """Cells of a within-person term found from its levels within each person."""
        cols = formula_variables(term_codes([self._term_obj]), columns=trials.columns)
        if cols:
            frame = trials[cols].copy()
        else:  # no column found (a constant-free expression): the term's design rows
            frame = pd.DataFrame(self.X1_trials)
        frame.insert(0, "__top__", top)
        codes, n, _ = _row_codes(frame)
        return codes, n, " x ".join([self.groups_list[0]] + (cols or [f"the rows of {self.term}"]))

    def _grouping(self, trials, groups):
        grp = grouping(trials, groups)
        glist = self.groups_list = grp.terms
        codes, G = grp.codes[0], grp.n_groups[0]
        uniq = _row_labels(trials[grp.columns[0]], codes)
        cell_codes = None
        if len(glist) == 2:
            cell_codes, n_cells = grp.codes[1], grp.n_groups[1]
        X1 = self.X1_trials
        lo = np.full((G, self.q), np.inf)
        hi = np.full((G, self.q), -np.inf)
        np.minimum.at(lo, codes, X1)
        np.maximum.at(hi, codes, X1)
        tol = 1e-12 * max(1.0, np.abs(X1).max())
        varies = (hi - lo).max(axis=1) > tol
        sizes = np.bincount(codes, minlength=G)
        self.group_codes, self.group_labels, self.n_groups = codes, uniq, G
        top = glist[0]
        if not varies.any():
            values = lo
            if len(np.unique(values, axis=0)) < 2:
                raise ValueError(f"term {self.term!r} takes one value over all {top!r}")
            if math.factorial(min(G, 20)) < 20:
                raise ValueError(
                    f"term {self.term!r} varies between {top!r} (it is constant within each), "
                    f"so people are permuted, but {G} groups allow only {math.factorial(G)} "
                    "permutations"
                )
            self.level = "between"
            self.values = values
            self.sizes = sizes
            return
        multi = sizes >= 2
        # a within-person term that some people have at one level only (missing
        # data) is fine; a term constant within most people is a grouping error
        if (~varies & multi).any() and varies.sum() < 0.5 * multi.sum():
            const = first_ids(uniq[~varies & multi])
            var = first_ids(uniq[varies])
            raise ValueError(
                f"groups={groups!r} is inconsistent with term {self.term!r}: the term varies "
                f"within some groups ({var}) but is constant within others ({const}), "
                "so it is neither a person-level term (permute people) nor a within-person "
                "term (permute within people: it must vary within at least half of the groups); "
                "check the grouping column, or test without groups"
            )
        if cell_codes is None:
            cell_codes, n_cells, how = self._term_cells(trials, codes)
            how = f"{how} (found from the term's levels within each {top})"
        else:
            how = f"{glist[1]} (given)"
        # does the term vary within the cells?  then trials are exchanged within cells
        lo = np.full((n_cells, self.q), np.inf)
        hi = np.full((n_cells, self.q), -np.inf)
        np.minimum.at(lo, cell_codes, X1)
        np.maximum.at(hi, cell_codes, X1)
        in_cell = (hi - lo).max(axis=1) > tol
        cell_sizes = np.bincount(cell_codes, minlength=n_cells)
        if in_cell.any():
            if (~in_cell & (cell_sizes >= 2)).any() and in_cell.sum() < 0.5 * (cell_sizes >= 2).sum():
                raise ValueError(
                    f"groups={groups!r} is inconsistent with term {self.term!r}: the term varies "
                    f"within some cells of {glist[1]!r} but is constant within most others"
                )
            self.level = "within"
            self.block_codes = cell_codes
            self.block_name = glist[1]
        elif cell_sizes.max() < 2:  # no replicates: the cells are the trials
            self.level = "within"
            self.block_codes = codes
            self.block_name = top
        else:
            self.level = "cell"
            self.cell_codes, self.n_cells = cell_codes, n_cells
            top_of = np.zeros(n_cells, dtype=np.intp)
            top_of[cell_codes] = codes
            self.block_codes = top_of
            self.block_name = top
            self.cells = how
            self.cell_sizes = cell_sizes
        if _log_perms(self.block_codes) < math.log(20):
            raise ValueError(
                f"term {self.term!r} varies within {self.block_name!r}, but the "
                f"{'cells' if self.level == 'cell' else 'trials'} allow fewer than 20 "
                f"permutations within {self.block_name!r}"
            )


def _check_args(n_perm, alpha):
    alpha = probability(alpha, "alpha")
    n_perm = integer(n_perm, "n_perm", 1)
    if n_perm < 1.0 / alpha:
        raise ValueError(
            f"n_perm={n_perm} < 1/alpha = {1 / alpha:g}: too few permutations to reach "
            f"p-values as small as alpha={alpha}"
        )
    return n_perm, alpha


# ------------------------------------------------------- batched statistics
def _wald(A, E, df):
    """``df * sum_q a_q' E^{-1} a_q`` per point: A (..., q, m, 3), E (..., m, 3, 3)."""
    At = np.moveaxis(A, -3, -1)  # (..., m, 3, q)
    sol = np.linalg.solve(E, At)
    return df * np.einsum("...kiq,...kiq->...k", At, sol)


def _contrast_wald(A, T, E, C, df):
    """Wald statistics of contrasts ``C`` (r, q) of the term's coefficients.

    ``coef = T^{-1} A``; the contrast ``c' coef = w' A`` with ``w = T^{-T} c``
    and variance factor ``|w|^2``.  Returns (..., r, m).
    """
    Tt = np.swapaxes(T, -1, -2)
    # C.T broadcast to a stack of matrices: numpy < 2 reads a b of one
    # dimension less than a as a stack of vectors
    W = np.linalg.solve(Tt, np.broadcast_to(C.T, Tt.shape[:-2] + C.T.shape))  # (..., q, r)
    W = W / np.linalg.norm(W, axis=-2, keepdims=True)
    a = np.einsum("...qr,...qki->...rki", W, A)  # (..., r, m, 3)
    sol = np.linalg.solve(E[..., None, :, :, :], a[..., None])[..., 0]
    return df * np.einsum("...rki,...rki->...rk", a, sol)


def _observed(des):
    A = (des.Q1.T @ des.R0).reshape(des.q, des.ma, 3)
    E = des.E0 - np.einsum("qki,qkj->kij", A, A)
    return A, des.T, E


def _perm_setup(des):
    """Arrays shared by every block of permutations, and the block size."""
    n, q = des.n, des.q
    if des.level == "between":
        codes, G = des.group_codes, des.n_groups
        SR = np.zeros((G, des.R0.shape[1]))
        np.add.at(SR, codes, des.R0)
        SQ = np.zeros((G, des.Q0.shape[1]))
        np.add.at(SQ, codes, des.Q0)
        B = _BLOCK_FLOATS // max(1, G * (SR.shape[1] + q))
        return {"SR": SR, "SQ": SQ, "B": max(1, B)}
    # Freedman-Lane: Y* = fit0 + P R0.  Columns of Q0 constant within the
    # permutation blocks give Q0' P R0 = 0 and are dropped.
    codes = des.block_codes if des.level in ("within", "cell") else np.zeros(n, dtype=np.intp)
    Q0 = des.Q0
    if Q0.shape[1]:
        G = codes.max() + 1
        cnt = np.bincount(codes, minlength=G)
        s = np.zeros((G, Q0.shape[1]))
        np.add.at(s, codes, Q0)
        dev = Q0 - (s / cnt[:, None])[codes]
        Q0 = Q0[:, np.abs(dev).max(axis=0) > 1e-12]
    Q = np.concatenate([Q0, des.Q1], axis=1)
    order = np.argsort(codes, kind="stable")
    p = Q.shape[1]
    # a block of b permutations holds a few (b, n) index arrays; the product
    # Q' P R0 runs over chunks of J trials, so that the chunk of R0, the
    # gathered rows of Q for the whole block and the (p b, 3 m_a) sums stay in
    # cache while R0 is read once per block
    B = max(1, _BLOCK_INDICES // n)
    J = int(np.clip(_CACHE_FLOATS // max(1, p * B + des.R0.shape[1]), 64, n))
    return {"Q": Q, "QT": np.ascontiguousarray(Q.T), "order": order,
            "sorted_codes": codes[order], "B": B, "J": J}


def _draw(des, setup, b, rng):
    """``b`` random permutations: of people (b, G) for a person-level term,
    else of trials (b, n), within groups for a within-person term, as
    ``pi`` with ``Y*_i = fit0_i + R0_{pi(i)}``."""
    if des.level == "between":
        return np.argsort(rng.random((b, des.n_groups)), axis=1)
    n = des.n
    if des.level == "trial":
        return rng.permuted(np.broadcast_to(np.arange(n), (b, n)), axis=1)
    order = setup["order"]
    # sorting code + uniform key keeps each group's positions in place
    idx = np.argsort(setup["sorted_codes"] + rng.random((b, n)), axis=1)
    # within each group the positions order[idx] rearrange order at random
    pi = np.empty((b, n), dtype=np.intp)
    pi[:, order] = order[idx]
    return pi


def _block_stats(des, setup, perm):
    """``(A, T, E)`` for a block of permutations ``perm`` (see :func:`_draw`).

    ``A`` (B, q, m_a, 3) = Q1*' Y*, ``T`` (B, q, q) with X1r* = Q1* T,
    ``E`` (B, m_a, 3, 3) the full-model residual SSCP.
    """
    q, ma = des.q, des.ma
    b = len(perm)
    if des.level == "between":
        # person g takes the term's values of person perm[g]; X0 stays
        SR, SQ = setup["SR"], setup["SQ"]
        Vs = des.values[perm]  # (b, G, q)
        XR = np.einsum("bgq,gc->bqc", Vs, SR)  # X1*' R0
        XX = np.einsum("g,bgq,bgr->bqr", des.sizes.astype(float), Vs, Vs)
        QX = np.einsum("gp,bgq->bpq", SQ, Vs)
        gram = XX - np.einsum("bpq,bpr->bqr", QX, QX)  # X1*' M0 X1*
        ok = np.linalg.eigvalsh(gram)[:, 0] > 1e-10 * np.trace(gram, axis1=1, axis2=2)
        gram[~ok] = np.eye(q)  # a permutation aliasing the term: statistic 0
        T = np.swapaxes(np.linalg.cholesky(gram), 1, 2)  # gram = T' T
        A = np.linalg.solve(np.swapaxes(T, 1, 2), XR).reshape(b, q, ma, 3)
        A[~ok] = 0.0
        E = des.E0 - np.einsum("bqki,bqkj->bkij", A, A)
        return A, T, E
    QT, J, n = setup["QT"], setup["J"], des.n
    p = QT.shape[0]
    pinv = np.empty(perm.shape, dtype=np.int32 if n < 2**31 else np.intp)
    pinv[np.arange(b)[:, None], perm] = np.arange(n, dtype=pinv.dtype)[None, :]
    # Q' P R0 = sum_i Q_i R0_{pi(i)} = sum_j Q_{pinv(j)} R0_j, summed over
    # chunks of J trials j: a gather of Q's rows (Q is small and stays in
    # cache) and one matrix product per chunk
    C = np.zeros((p * b, des.R0.shape[1]))
    for j0 in range(0, n, J):
        G = QT[:, pinv[:, j0:j0 + J]].reshape(p * b, -1)
        C += G @ des.R0[j0:j0 + J]
    C = np.swapaxes(C.reshape(p, b, ma, 3), 0, 1)
    E = des.E0 - np.einsum("bpki,bpkj->bkij", C, C)
    return C[:, p - q:], np.broadcast_to(des.T, (b, q, q)), E


def _perm_blocks(des, n_perm, rng):
    """Yield ``(A, T, E)`` for blocks of random permutations."""
    setup = _perm_setup(des)
    done = 0
    while done < n_perm:
        b = min(setup["B"], n_perm - done)
        yield _block_stats(des, setup, _draw(des, setup, b, rng))
        done += b


# ----------------------------------------------------------------- clusters
def _max_mass(stat, u, dt):
    """The largest cluster mass of each row of ``stat`` (B, m) above ``u``."""
    excess = np.where(stat > u, (stat - u) * dt, 0.0)
    above = excess > 0
    B, m = stat.shape
    starts = above & ~np.concatenate([np.zeros((B, 1), bool), above[:, :-1]], axis=1)
    lab = np.cumsum(starts, axis=1) + np.arange(B)[:, None] * (m + 1)
    mass = np.bincount(lab[above], weights=excess[above], minlength=B * (m + 1))
    return mass.reshape(B, m + 1).max(axis=1)


def _clusters(stat, t, u, dt, null_mass):
    """DataFrame of the clusters of ``stat`` (m,) above ``u``."""
    (s_idx,), (e_idx,) = runs(stat > u)
    rows = []
    for s, e in zip(s_idx, e_idx - 1):
        start = t[s]
        if s > 0:  # interpolate the up-crossing
            start = t[s - 1] + (u - stat[s - 1]) / (stat[s] - stat[s - 1]) * (t[s] - t[s - 1])
        end = t[e]
        if e < len(t) - 1:
            end = t[e] + (stat[e] - u) / (stat[e] - stat[e + 1]) * (t[e + 1] - t[e])
        mass = float(np.sum((stat[s:e + 1] - u) * dt[s:e + 1]))
        p = (1 + np.sum(null_mass >= mass - 1e-12 * abs(mass))) / (len(null_mass) + 1)
        rows.append((float(start), float(end), mass, float(stat[s:e + 1].max()), float(p)))
    return pd.DataFrame(rows, columns=["start", "end", "mass", "max", "pvalue"])


def _weights(t):
    """Trapezoid weights of the grid (relative time per point)."""
    dt = np.zeros_like(t)
    dt[1:] += np.diff(t) / 2
    dt[:-1] += np.diff(t) / 2
    return dt


def _critical(null_max, obs_max, alpha):
    """Critical value at ``alpha`` and global p-value from the max distribution
    (the observed labelling included)."""
    allmax = np.concatenate([[obs_max], null_max])
    N = len(allmax)
    desc = np.sort(allmax)[::-1]
    crit = float(desc[int(math.floor(alpha * N))])
    p = float(np.sum(allmax >= obs_max - 1e-12 * abs(obs_max)) / N)
    return crit, p


def _full(des, x, fill=0.0):
    """Values on the active points (..., m_a) put on the whole grid (..., m)."""
    out = np.full(x.shape[:-1] + (des.m,), fill, dtype=float)
    out[..., des.active] = x
    return out


# ------------------------------------------------------------- the results
def _stack(frames):
    """Row-wise concatenation that keeps the columns when every frame is empty
    (pandas >= 2.1 warns when empty frames take part in the result's dtypes)."""
    full = [f for f in frames if len(f)]
    return pd.concat(full, ignore_index=True) if full else frames[0].iloc[:0].reset_index(drop=True)


class CurveTestResults(SummaryDisplay):
    """Result of :func:`curve_test`.

    Attributes
    ----------
    t : ndarray, shape (n_points,)
        Relative-time grid.
    statistic : ndarray, shape (n_points,)
        Pointwise Wald statistic ``df_resid * trace(H E^-1)`` (Hotelling T2
        for a one-column term); 0 at points without residual variance.
    critical : float
        The ``1 - alpha`` quantile of the permutation distribution of the
        maximum of the statistic over time: points above it are significant
        with family-wise error ``alpha`` over the curve.
    pvalue : float
        Global p-value: the share of the ``n_perm + 1`` labellings whose
        maximum over time reaches the observed maximum.
    clusters : pandas.DataFrame
        Runs above ``critical``: ``start``, ``end`` (relative time), ``mass``,
        ``max`` and ``pvalue`` (permutation distribution of the largest
        cluster mass above ``critical``).
    effect : ndarray, shape (n_points, q, 3)
        The term's coefficients at every point (for a two-level factor, the
        difference of the level's mean curve from the reference level's,
        adjusted for the other terms); ``effect_names`` names the ``q``.
    effect_size : ndarray, shape (n_points, q)
        Mahalanobis length ``D(t) = sqrt(b' S^-1 b)`` of each coefficient
        curve in the residual covariance ``S = E / df_resid`` (for two groups:
        the Mahalanobis distance between their mean curves).
    null_max : ndarray, shape (n_perm,)
        Maxima over time of the permuted statistics.
    level : {"trial", "between", "within", "cell"}
        What was permuted: trials, people (the term's person labels),
        trials within people (or within cells), or cell means within people
        (split-plot).
    cells : str or None
        For ``level == "cell"``: how the cells were defined (given, or found
        from the term's levels within each person).
    n_units : int
        Units of the test: trials, or cells for ``level == "cell"``
        (``df_resid`` counts these units).
    """

    def __init__(self, **kw):
        self.__dict__.update(kw)

    def __repr__(self):
        return (f"<CurveTestResults: {self.term} in {self.formula}, max statistic "
                f"{self.statistic.max():.3g}, p = {self.pvalue:.4g}, {len(self.clusters)} cluster(s)>")

    def summary(self, title=None):
        """The test as a statsmodels :class:`~statsmodels.iolib.summary.Summary`.

        Returns
        -------
        statsmodels.iolib.summary.Summary
            A table of the test (statistic, permutations, threshold, global
            p-value) and one of the clusters.

        Examples
        --------
        >>> res = _example_test()
        >>> "Clusters" in res.summary().as_text()
        True
        """
        smry = compat.Summary()
        left = [("Formula:", self.formula), ("Term:", self.term),
                ("Method:", "permutation, max over time"),
                ("Statistic:", "Wald, df_resid * tr(H E^-1)" if self.q > 1 else "Hotelling T2"),
                ("Permuted:", _permuted_text(self))]
        right = [("Trials:", self.nobs)]
        if self.level == "cell":
            right.append(("Cells (units):", self.n_units))
        right += [("df_resid:", self.df_resid), ("Permutations:", self.n_perm),
                  ("alpha:", f"{self.alpha:g}"), ("Critical value:", f"{self.critical:.4g}"),
                  ("Max statistic:", f"{self.statistic.max():.4g}"),
                  ("Global p-value:", f"{self.pvalue:.4g}")]
        compat.summary_header(smry, title or "Time-resolved test on tangent curves", left, right)
        cl = self.clusters
        cells = [[f"{r.start:.3f}", f"{r.end:.3f}", f"{r.mass:.4g}", f"{r.max:.4g}", f"{r.pvalue:.4g}"]
                 for r in cl.itertuples()] or [["", "", "", "", ""]]
        smry.tables.append(compat.SimpleTable(
            cells, headers=["start", "end", "mass", "max", "p (mass)"],
            stubs=[str(i + 1) for i in range(len(cl))] or ["none"], title="Clusters"))
        smry.add_extra_txt([
            "Cluster p-values: permutation distribution of the largest cluster mass "
            "(integral of the statistic above the critical value).",
            f"Level of variation: {_LEVEL_TEXT[self.level]}",
        ] + _cells_text(self))
        return smry

    def plot(self, ax=None, figsize=(10, 3.6), effect=True):
        """The statistic with its threshold and clusters shaded, and the effect curves.

        Parameters
        ----------
        ax, figsize, effect
            As for :func:`orientreg.plotting.plot_curve_test`, which draws it.

        Returns
        -------
        matplotlib.figure.Figure
        """
        return plot_curve_test(self, ax=ax, figsize=figsize, effect=effect)


_LEVEL_TEXT = {
    "trial": "trials treated as exchangeable (no grouping given)",
    "between": "whole groups exchanged: the test respects between-group variation",
    "within": "trials exchanged within groups: between-group variation held fixed",
    "cell": ("cells exchanged within groups, replicates kept together (split-plot): "
             "between-group variation held fixed, cell-level variation respected"),
}


def _group_text(groups):
    if groups is None or isinstance(groups, str):
        return str(groups)
    return " / ".join(map(str, groups))


def _permuted_text(res):
    g = _group_text(res.groups)
    top = g.split(" / ")[0]
    block = getattr(res, "block", None) or top
    return {"trial": "trials (Freedman-Lane)",
            "between": f"{top} (the term's labels)",
            "within": f"trials within {block} (Freedman-Lane)",
            "cell": f"cell means within {top} (Freedman-Lane)"}[res.level]


def _cells_text(res):
    if res.level != "cell":
        return []
    return [f"Cells: {res.cells}; {res.n_units} cells; the term is constant within each, so "
            "the test is on the cell means and permutations exchange whole cells within "
            f"{_group_text(res.groups).split(' / ')[0]} (split-plot)."]


def _example_test():
    rng = np.random.default_rng(0)
    t = np.linspace(0, 1, 11)
    g = np.repeat(["a", "b"], 10)
    Z = rng.normal(size=(20, 11, 3)) * np.sin(np.pi * t)[None, :, None]
    Z[10:, :, 0] += 3 * np.sin(np.pi * t)
    sr = SlerpResiduals(Z, trials=pd.DataFrame({"g": g}))
    return curve_test(sr, "~ C(g)", "C(g)", n_perm=99, seed=0)


def curve_test(data, formula, term, groups=None, n_perm=1000, seed=None, alpha=0.05):
    """Where in relative time does a formula term affect the tangent curves?

    Parameters
    ----------
    data : SlerpResiduals
        Tangent curves on a common grid, with the trial table.
    formula : str
        One-sided patsy formula over ``data.trials``, e.g.
        ``"~ C(pod) + height"``.
    term : str
        The term to test, named as patsy names it (``"C(pod)"``, ``"height"``).
    groups : str or list of str, optional
        Column of ``data.trials`` identifying people (``"subject"``), or a
        nested list of two grouping terms, columns or ``a:b`` interactions,
        as in :class:`~orientreg.mixed.MixedBezierRegression`
        (``["subject", "subject:task"]``: people and the person x task
        cells).  A term constant within each person is tested by permuting
        people.  A term that varies within people is tested by permuting
        whole cells within people on the cell means (split-plot), the cells
        given by the second term or, with one term, found from the term's
        levels within each person; without replicated cells, by permuting
        trials within people (see the module notes).  The summary says which.
        Default: trials are exchangeable (wrong for a person-level term when
        trials of one person are correlated: too many false positives).
    n_perm : int, default 1000
        Number of random permutations; at least ``1 / alpha``.
    seed : int, SeedSequence or Generator, optional
    alpha : float, default 0.05
        Family-wise error rate of the threshold ``critical``.

    Returns
    -------
    CurveTestResults

    Raises
    ------
    ValueError
        ``term`` not in the formula, a term with one level, ``groups``
        missing or inconsistent with the term's level, ``n_perm < 1/alpha``,
        and the formula errors of :class:`~orientreg.model.BezierRegression`.

    Notes
    -----
    See the module notes (:mod:`orientreg.curvetest`) for the statistic, the
    permutation scheme and the clusters.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> t = np.linspace(0, 1, 11)
    >>> Z = rng.normal(size=(20, 11, 3)) * np.sin(np.pi * t)[None, :, None]
    >>> Z[10:, :, 0] += 3 * np.sin(np.pi * t)          # group b differs in x
    >>> sr = SlerpResiduals(Z, trials=pd.DataFrame({"g": np.repeat(["a", "b"], 10)}))
    >>> res = curve_test(sr, "~ C(g)", "C(g)", n_perm=199, seed=0)
    >>> bool(res.pvalue < 0.05), res.statistic.shape
    (True, (11,))
    """
    n_perm, alpha = _check_args(n_perm, alpha)
    des = _Design(data, formula, term, groups)
    work([n_perm, des.m], "n_perm x n_points permutation statistics", "lower n_perm")
    rng = _rng(seed)
    A, T, E = _observed(des)
    stat_a = _wald(A, E, des.df_resid)
    null_max = np.empty(n_perm)
    stats_perm = []
    i = 0
    for Ab, Tb, Eb in _perm_blocks(des, n_perm, rng):
        s = _wald(Ab, Eb, des.df_resid)
        null_max[i:i + len(s)] = s.max(axis=1)
        stats_perm.append(s)
        i += len(s)
    stats_perm = np.concatenate(stats_perm)
    crit, p = _critical(null_max, stat_a.max(), alpha)
    t = des.t
    dt = _weights(t)
    statistic = _full(des, stat_a)
    null_mass = _max_mass(_full(des, stats_perm), crit, dt)
    clusters = _clusters(statistic, t, crit, dt, null_mass)
    coef = np.linalg.solve(T, A.reshape(des.q, -1)).reshape(des.q, des.ma, 3)
    S = E / des.df_resid
    d2 = np.einsum("qki,qki->kq", coef, np.linalg.solve(S[None], coef[..., None])[..., 0])
    effect = np.zeros((des.m, des.q, 3))
    effect[des.active] = np.moveaxis(coef, 0, 1)
    effect_size = np.zeros((des.m, des.q))
    effect_size[des.active] = np.sqrt(d2)
    return CurveTestResults(
        t=t, statistic=statistic, critical=crit, pvalue=p, clusters=clusters,
        effect=effect, effect_names=des.term_names, effect_size=effect_size,
        null_max=null_max, level=des.level, groups=groups, formula=formula, term=term,
        n_perm=int(n_perm), alpha=float(alpha), nobs=des.nobs, df_resid=des.df_resid, q=des.q,
        cells=des.cells, n_units=des.n, block=getattr(des, "block_name", None),
    )


# ------------------------------------------------------------------ post hoc
class PairwiseCurveTestResults(SummaryDisplay):
    """Result of :func:`curve_posthoc`.

    Attributes
    ----------
    t : ndarray, shape (n_points,)
    pairs : pandas.DataFrame
        One row per pair of levels: ``level_a``, ``level_b``, ``max``
        (largest statistic over time), ``pvalue`` (family-wise adjusted over
        pairs and time), ``n_clusters``.
    statistic : ndarray, shape (n_pairs, n_points)
        Pointwise Hotelling T2 of ``level_b - level_a`` in the full model.
    effect : ndarray, shape (n_pairs, n_points, 3)
        Estimated difference curves ``level_b - level_a``.
    effect_size : ndarray, shape (n_pairs, n_points)
        Mahalanobis length of the difference in the residual covariance.
    critical : float
        The ``1 - alpha`` quantile of the maximum over pairs and time.
    clusters : pandas.DataFrame
        ``level_a``, ``level_b``, ``start``, ``end``, ``mass``, ``max``,
        ``pvalue`` (distribution of the largest cluster mass over pairs).
    """

    def __init__(self, **kw):
        self.__dict__.update(kw)

    def __repr__(self):
        return f"<PairwiseCurveTestResults: {self.term}, {len(self.pairs)} pairs>"

    def summary(self, title=None):
        """The pairs and their clusters as a statsmodels ``Summary``.

        Examples
        --------
        >>> ph = _example_posthoc()
        >>> "family-wise" in ph.summary().as_text()
        True
        """
        smry = compat.Summary()
        compat.summary_header(
            smry, title or f"Pairwise curve tests of {self.term}",
            [("Formula:", self.formula), ("Term:", self.term),
             ("Method:", "permutation, max over pairs and time"),
             ("Permuted:", _permuted_text(self))],
            [("Pairs:", len(self.pairs)), ("Permutations:", self.n_perm),
             ("alpha:", f"{self.alpha:g}"), ("Critical value:", f"{self.critical:.4g}")])
        cells = [[str(r.level_a), str(r.level_b), f"{r.max:.4g}", f"{r.pvalue:.4g}", str(r.n_clusters)]
                 for r in self.pairs.itertuples()]
        smry.tables.append(compat.SimpleTable(
            cells, headers=["level a", "level b", "max T2", "p (FWE)", "clusters"],
            title="Pairs"))
        cl = self.clusters
        cells = [[str(r.level_a), str(r.level_b), f"{r.start:.3f}", f"{r.end:.3f}", f"{r.pvalue:.4g}"]
                 for r in cl.itertuples()] or [["", "", "", "", ""]]
        smry.tables.append(compat.SimpleTable(
            cells, headers=["level a", "level b", "start", "end", "p (mass)"], title="Clusters"))
        smry.add_extra_txt([
            "Correction: the family-wise error over all pairs and all times is controlled by the "
            "permutation distribution of the maximum over pairs and time (single-step max-T, "
            "permutations under the null of no effect of the term).",
            f"Level of variation: {_LEVEL_TEXT[self.level]}",
        ] + _cells_text(self))
        return smry

    def plot(self, ax=None, figsize=(10, 3.6)):
        """Each pair's statistic with the shared threshold, and the difference curves.

        Returns
        -------
        matplotlib.figure.Figure
        """
        return plot_curve_posthoc(self, ax=ax, figsize=figsize)


def _term_levels(des, trials):
    """Labels and term-column rows of the levels of a one-factor term."""
    desc = patsy.ModelDesc.from_formula(des.formula)
    terms = [tm for tm in desc.rhs_termlist if tm.name() == des.term]
    cols = formula_variables(term_codes([terms[0]]), columns=trials.columns)
    if len(cols) != 1 or len(terms[0].factors) != 1:
        raise ValueError(
            f"post hoc comparisons need a term of one factor such as 'C(pod)'; "
            f"{des.term!r} uses the columns {cols}"
        )
    codes, labels = pd.factorize(trials[cols[0]], sort=True)
    if len(labels) < 2:
        raise ValueError(f"term {des.term!r} has one level: nothing to compare")
    first = np.array([np.flatnonzero(codes == j)[0] for j in range(len(labels))])
    rows = des.X1_trials[first]
    if np.abs(des.X1_trials - rows[codes]).max() > 1e-12:
        raise ValueError(f"term {des.term!r} is not a factor of column {cols[0]!r}")
    return list(labels), rows


def _example_posthoc():
    rng = np.random.default_rng(0)
    t = np.linspace(0, 1, 11)
    Z = rng.normal(size=(30, 11, 3)) * np.sin(np.pi * t)[None, :, None]
    Z[20:, :, 0] += 3 * np.sin(np.pi * t)
    sr = SlerpResiduals(Z, trials=pd.DataFrame({"g": np.repeat(["a", "b", "c"], 10)}))
    return curve_posthoc(sr, "~ C(g)", "C(g)", n_perm=99, seed=0)


def curve_posthoc(data, formula, term, groups=None, n_perm=1000, seed=None, alpha=0.05):
    """Pairwise curve tests between the levels of a factor, family-wise corrected.

    Every pair of levels ``(a, b)`` gets the pointwise Hotelling T2 of the
    difference ``b - a`` of their coefficient curves in the full model
    ``formula``.  The family-wise error over all pairs *and* all times is
    controlled by one permutation distribution: that of the maximum over
    pairs and time, from the same permutations as :func:`curve_test` (under
    the null of no effect of ``term``; single-step max-T of Westfall & Young
    and Nichols & Holmes).  A pair's adjusted p-value is the share of
    labellings whose maximum over pairs and time reaches the pair's observed
    maximum.

    Parameters
    ----------
    data, formula, term, groups, n_perm, seed, alpha
        As in :func:`curve_test`; ``term`` must be one factor (``"C(pod)"``).

    Returns
    -------
    PairwiseCurveTestResults

    Examples
    --------
    >>> ph = _example_posthoc()
    >>> ph.pairs[["level_a", "level_b"]].values.tolist()
    [['a', 'b'], ['a', 'c'], ['b', 'c']]
    >>> bool(ph.pairs.pvalue.iloc[0] > 0.05), bool(ph.pairs.pvalue.iloc[1] < 0.05)
    (True, True)
    """
    n_perm, alpha = _check_args(n_perm, alpha)
    des = _Design(data, formula, term, groups)
    labels, rows = _term_levels(des, data.trials)
    pairs = [(i, j) for i in range(len(labels)) for j in range(i + 1, len(labels))]
    work([n_perm, len(pairs), des.m], "n_perm x pairs x n_points permutation statistics",
         "lower n_perm")
    C = np.array([rows[j] - rows[i] for i, j in pairs])  # (r, q)
    rng = _rng(seed)
    A, T, E = _observed(des)
    df = des.df_resid
    obs = _contrast_wald(A, T, E, C, df)  # (r, m_a)
    null_max = np.empty(n_perm)
    perm_stats = []
    i = 0
    for Ab, Tb, Eb in _perm_blocks(des, n_perm, rng):
        s = _contrast_wald(Ab, Tb, Eb, C, df)  # (b, r, m_a)
        null_max[i:i + len(s)] = s.max(axis=(1, 2))
        perm_stats.append(s)
        i += len(s)
    perm_stats = np.concatenate(perm_stats)
    crit, _ = _critical(null_max, obs.max(), alpha)
    allmax = np.concatenate([[obs.max()], null_max])
    t, dt = des.t, _weights(des.t)
    statistic = _full(des, obs)
    pm = _full(des, perm_stats)
    null_mass = _max_mass(pm.reshape(-1, des.m), crit, dt).reshape(n_perm, -1).max(axis=1)
    coef = np.linalg.solve(T, A.reshape(des.q, -1)).reshape(des.q, des.ma, 3)
    diff = np.einsum("rq,qki->rki", C, coef)
    S = E / df
    d2 = np.einsum("rki,rki->rk", diff, np.linalg.solve(S[None], diff[..., None])[..., 0])
    effect = np.zeros((len(pairs), des.m, 3))
    effect[:, des.active] = diff
    effect_size = _full(des, np.sqrt(d2))
    table, clusters = [], []
    for r, (a, b) in enumerate(pairs):
        cl = _clusters(statistic[r], t, crit, dt, null_mass)
        cl.insert(0, "level_b", labels[b])
        cl.insert(0, "level_a", labels[a])
        clusters.append(cl)
        mx = obs[r].max()
        p = float(np.sum(allmax >= mx - 1e-12 * abs(mx)) / len(allmax))
        table.append((labels[a], labels[b], float(mx), p, len(cl)))
    return PairwiseCurveTestResults(
        t=t, pairs=pd.DataFrame(table, columns=["level_a", "level_b", "max", "pvalue", "n_clusters"]),
        statistic=statistic, effect=effect, effect_size=effect_size, critical=crit,
        clusters=_stack(clusters), null_max=null_max, level=des.level,
        groups=groups, formula=formula, term=term, n_perm=int(n_perm), alpha=float(alpha),
        cells=des.cells, n_units=des.n, block=getattr(des, "block_name", None),
    )
