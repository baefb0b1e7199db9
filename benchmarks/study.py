"""Synthetic studies for the benchmarks, and a plain per-trial reference analysis.

Two things live here, both written *outside* orientreg on purpose:

``make_study(n_trials, seed)``
    A study of random smooth reaching trajectories in the long layout:
    ``q(t) = slerp(q0, q1, BetaCDF(t; a, b)) * expmap(r(t))`` with a smooth
    residual ``r`` (a quartic Bezier curve with task, subject and trial
    effects plus a little frame noise), 40-60 frames per trial, subjects x
    tasks x 2 replicates (push / pull pairs), random quaternion signs.  Built
    with scipy's ``Rotation`` in blocks of trials, so that generating 100k
    trials needs little more memory than the frame it returns.

``loop_analysis(frame, trials, ...)``
    What a user would write with scipy and pandas: a loop over the trials
    (``Rotation``, ``Slerp``, ``np.interp``, ``as_rotvec``, one ``lstsq``
    per trial and degree), pandas ``groupby`` for the table, and a refit
    loop over the held-out subjects for the cross-validation.  It is the
    baseline of the speed ratio and an independent check of the numbers.
"""

import time

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation, Slerp
from scipy.special import betainc, comb

FS = 50.0  # frames per second of the synthetic capture


def _design(n_trials):
    """Subjects, tasks and replicates for ``n_trials`` (replicate pairs)."""
    n_tasks = 34 if n_trials < 5000 else 50
    n_subjects = -(-n_trials // (2 * n_tasks))
    s, j, r = np.meshgrid(np.arange(n_subjects), np.arange(n_tasks), np.arange(2),
                          indexing="ij")
    return s.ravel()[:n_trials], j.ravel()[:n_trials], r.ravel()[:n_trials], n_subjects, n_tasks


def _bern4(t):
    """Interior quartic Bernstein polynomials B_1..B_3 at t, shape (len(t), 3)."""
    return np.stack([comb(4, m) * t ** m * (1 - t) ** (4 - m) for m in (1, 2, 3)], axis=-1)


def make_study(n_trials, seed=0, block=20000, frames=(40, 60)):
    """A synthetic study: long frame and trial table.

    Parameters
    ----------
    n_trials : int
    seed : int
    block : int
        Trials generated per block (bounds the generator's memory).
    frames : (int, int)
        Smallest and largest number of frames of a trial (uniform).

    Returns
    -------
    frame : pandas.DataFrame
        Long layout, one row per frame: ``trial, time, qx, qy, qz, qw``,
        sorted by trial then time.
    trials : pandas.DataFrame
        One row per trial: ``trial, subject, task, replicate``.
    """
    cols, tables, at = None, [], 0
    for f, t in iter_study(n_trials, seed, block, frames):
        if cols is None:
            # the frame's float columns (time, qx, qy, qz, qw) filled in place: one
            # float block, no copy when the frame is made (nor, with
            # from_frame(copy=False), when the set is)
            cols = np.empty((5, f.attrs["n_total"]))
            trial = np.empty(f.attrs["n_total"], dtype=np.int64)
        cols[:, at:at + len(f)] = f[["time", "qx", "qy", "qz", "qw"]].to_numpy().T
        trial[at:at + len(f)] = f["trial"].to_numpy()
        at += len(f)
        tables.append(t)
    frame = pd.DataFrame(cols.T, columns=["time", "qx", "qy", "qz", "qw"], copy=False)
    frame.insert(0, "trial", trial)
    return frame, pd.concat(tables, ignore_index=True)


def iter_study(n_trials, seed=0, block=20000, frames=(40, 60), start=0):
    """The study of :func:`make_study` block by block: ``(frame, trials)`` of
    ``block`` consecutive trials at a time (the same numbers: one generator,
    drawn in the same order), so that a study larger than memory can be
    written file by file.  ``start``: the blocks of the trials before it are
    skipped (their random numbers drawn, not used), so that several
    processes can write one study."""
    rng = np.random.default_rng(seed)
    s, j, rep, n_subj, n_task = _design(n_trials)
    # task effects: start/end rotation vectors, residual control points
    task_q0 = rng.normal(0, 0.6, (n_task, 3))
    task_turn = rng.normal(0, 0.7, (n_task, 3))
    task_P = rng.normal(0, 0.3, (n_task, 3, 3))
    subj_P = rng.normal(0, 0.12, (n_subj, 3, 3))
    subj_ab = rng.normal(0, 0.25, (n_subj, 2))
    n_frames = rng.integers(frames[0], frames[1] + 1, n_trials)
    offsets = np.concatenate([[0], np.cumsum(n_frames)])
    subjects = pd.Categorical([f"S{x:04d}" for x in range(n_subj)])
    tasks = pd.Categorical([f"T{x:02d}" for x in range(n_task)])
    for a in range(0, n_trials, block):  # blocks of trials, not trials
        b = min(a + block, n_trials)
        k = b - a
        jj, ss = j[a:b], s[a:b]
        n = n_frames[a:b]
        if b <= start:  # the same draws, in the same order, unused
            m = int(n.sum())
            for shape in ((k, 3), (k, 3), (k, 2), (k, 3, 3), (m, 3)):
                rng.normal(0, 1, shape)
            rng.choice([-1.0, 1.0], size=(m, 1), p=[0.2, 0.8])
            continue
        rows = np.repeat(np.arange(k), n)
        lo = offsets[a]
        i = np.arange(offsets[b] - lo) - np.repeat(offsets[a:b] - lo, n)
        t = i / np.repeat(n - 1, n)
        r0 = task_q0[jj] + rng.normal(0, 0.1, (k, 3))
        turn = task_turn[jj] + rng.normal(0, 0.1, (k, 3))
        R0 = Rotation.from_rotvec(r0)
        ab = np.exp(np.log([2.0, 2.5]) + subj_ab[ss] + rng.normal(0, 0.15, (k, 2)))
        alpha = betainc(ab[rows, 0], ab[rows, 1], t)
        P = task_P[jj] + subj_P[ss] + rng.normal(0, 0.1, (k, 3, 3))
        resid = np.einsum("fm,fmc->fc", _bern4(t), P[rows])
        resid += rng.normal(0, 0.002, resid.shape)
        R = (R0[rows] * Rotation.from_rotvec(alpha[:, None] * turn[rows])
             * Rotation.from_rotvec(resid))
        q = R.as_quat()
        q *= rng.choice([-1.0, 1.0], size=(len(q), 1), p=[0.2, 0.8])  # arbitrary signs
        ids = np.arange(a, b)
        frame = pd.DataFrame({"trial": np.repeat(ids, n), "time": i / FS,
                              "qx": q[:, 0], "qy": q[:, 1], "qz": q[:, 2], "qw": q[:, 3]})
        frame.attrs["n_total"] = int(offsets[-1])
        trials = pd.DataFrame({
            "trial": ids,
            "subject": subjects[ss],
            "task": tasks[jj],
            "replicate": np.where(rep[a:b] == 0, "push", "pull"),
        })
        yield frame, trials


# --------------------------------------------------------------------------
# the per-trial reference


def _bernstein(u, d):
    return np.stack([comb(d, m) * u ** m * (1 - u) ** (d - m) for m in range(d + 1)], axis=-1)


def _continuous(q):
    d = np.sum(q[1:] * q[:-1], axis=1)
    sign = np.concatenate([[1.0], np.cumprod(np.where(d < 0, -1.0, 1.0))])
    return q * sign[:, None]


def _trial_residual(R, t, alpha, u):
    """Tangent residual curve of one trial at speed ``alpha``, on the grid ``u``."""
    S = Slerp([0.0, 1.0], R[[0, -1]])(alpha)
    rq = _continuous((S.inv() * R).as_quat())
    g = np.column_stack([np.interp(u, t, rq[:, c]) for c in range(4)])
    Z = Rotation.from_quat(g).as_rotvec()  # from_quat renormalises
    Z[0] = Z[-1] = 0.0
    return Z


def _dist(a, b):
    return float(np.sqrt(((a - b) ** 2).sum(-1)).max())


def loop_residuals(frame, n_points=50, quat=("qx", "qy", "qz", "qw")):
    """Empirical- and average-speed residual curves, one trial at a time.

    Returns ids, Z_emp, Z_avg (n, n_points, 3).
    """
    frame = frame.sort_values(["trial", "time"])
    ids, starts = np.unique(frame["trial"].to_numpy(), return_index=True)
    bounds = np.append(starts, len(frame))
    Q = frame[list(quat)].to_numpy()
    u = np.linspace(0.0, 1.0, n_points)
    per_trial = []
    for k in range(len(ids)):  # the per-trial loop
        q = _continuous(Q[bounds[k]:bounds[k + 1]])
        N = len(q)
        t = np.linspace(0.0, 1.0, N)
        R = Rotation.from_quat(q)
        steps = (R[:-1].inv() * R[1:]).magnitude()
        total = steps.sum()
        alpha = np.concatenate([[0.0], np.cumsum(steps)]) / total if total > 1e-12 else t.copy()
        alpha[-1] = 1.0
        per_trial.append((R, t, alpha))
    Z_emp = np.stack([_trial_residual(R, t, a, u) for R, t, a in per_trial])
    avg = np.mean([np.interp(u, t, a) for _, t, a in per_trial], axis=0)
    Z_avg = np.stack([_trial_residual(R, t, np.interp(t, u, avg), u) for R, t, _ in per_trial])
    return ids, Z_emp, Z_avg


def loop_table(ids, Z_emp, Z_avg, trials, degrees=(2, 3, 4), cv="subject"):
    """Table 1 from the curves: per-trial lstsq, pandas groupby, refit loop for CV."""
    n, m, _ = Z_emp.shape
    u = np.linspace(0.0, 1.0, m)
    tr = trials.set_index("trial").loc[ids]
    sub, task = tr["subject"].to_numpy(), tr["task"].to_numpy()
    rows = {}
    # replicate pairs
    flat = pd.DataFrame(Z_emp.reshape(n, -1))
    cell = flat.groupby([sub, task], observed=True)
    size = pd.Series(sub).groupby([sub, task], observed=True).transform("size").to_numpy()
    cmean = cell.transform("mean").to_numpy().reshape(n, m, 3)
    first = ~pd.DataFrame({"s": sub, "j": task}).duplicated().to_numpy()
    within = [_dist(Z_emp[i], cmean[i]) for i in range(n) if size[i] == 2 and first[i]]
    rows["Within Subject"] = {"Error": np.median(within)}
    tmean = flat.groupby(task, observed=True).transform("mean").to_numpy().reshape(n, m, 3)
    d_between = pd.Series([_dist(Z_emp[i], tmean[i]) for i in range(n)])
    rows["Between Subject"] = {"Error": d_between.groupby(task, observed=True).median().median()}
    rows["Slerp - Empirical"] = {"Error": np.median([_dist(z, 0.0) for z in Z_emp])}
    rows["Slerp - Average"] = {"Error": np.median([_dist(z, 0.0) for z in Z_avg])}
    B = {d: _bernstein(u, d)[:, 1:-1] for d in degrees}
    P = {d: np.stack([np.linalg.lstsq(B[d][1:-1], Z_emp[i, 1:-1], rcond=None)[0]
                      for i in range(n)]) for d in degrees}  # one lstsq per trial
    rows["Approximation"] = {f"d = {d}": np.median([_dist(Z_emp[i], B[d] @ P[d][i])
                                                    for i in range(n)]) for d in degrees}
    cp = {d: pd.DataFrame(P[d].reshape(n, -1)) for d in degrees}

    def pred_err(d, pred):  # pred: (n, 3(d-1)) control points per trial
        return np.median([_dist(Z_emp[i], B[d] @ pred[i].reshape(d - 1, 3)) for i in range(n)])

    rows["Null"] = {f"d = {d}": pred_err(d, np.tile(cp[d].mean().to_numpy(), (n, 1)))
                    for d in degrees}
    mean_curve = Z_emp.mean(axis=0)
    rows["Null Average"] = {"Error": np.median([_dist(z, mean_curve) for z in Z_emp])}
    for name, g in (("Subject Predictor", sub), ("Task Predictor", task)):
        rows[name] = {f"d = {d}": pred_err(d, cp[d].groupby(g, observed=True)
                                           .transform("mean").to_numpy()) for d in degrees}
    table = pd.DataFrame(rows).T.reindex(columns=["Error"] + [f"d = {d}" for d in degrees])
    cvt = pd.DataFrame(np.nan, index=table.index, columns=table.columns)
    if cv == "subject":  # leave one subject out: refit on the others, predict the subject
        pred = {d: np.full((n, 3 * (d - 1)), np.nan) for d in degrees}
        pred_null = {d: np.empty((n, 3 * (d - 1))) for d in degrees}
        pred_curve = np.empty_like(Z_emp)
        for s in pd.unique(sub):  # the refit loop over folds
            out = sub == s
            keep = ~out
            pred_curve[out] = Z_emp[keep].mean(axis=0)
            for d in degrees:
                train = cp[d][keep]
                pred_null[d][out] = train.mean().to_numpy()
                tm = train.groupby(task[keep], observed=True).mean()
                pred[d][out] = tm.reindex(task[out]).to_numpy()
        cvt.loc["Null Average", "Error"] = np.median(
            [_dist(Z_emp[i], pred_curve[i]) for i in range(n)])
        for d in degrees:
            cvt.loc["Null", f"d = {d}"] = pred_err(d, pred_null[d])
            cvt.loc["Task Predictor", f"d = {d}"] = pred_err(d, pred[d])
    return table.astype(float), cvt


def loop_analysis(frame, trials, n_points=50, degrees=(2, 3, 4), cv="subject"):
    """The whole reference analysis; returns (table, cv_table, seconds by stage)."""
    t0 = time.perf_counter()
    ids, Z_emp, Z_avg = loop_residuals(frame, n_points)
    t1 = time.perf_counter()
    table, cvt = loop_table(ids, Z_emp, Z_avg, trials, degrees, cv)
    t2 = time.perf_counter()
    return table, cvt, {"residuals": t1 - t0, "table": t2 - t1}
