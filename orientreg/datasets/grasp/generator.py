"""Generator of the synthetic grasp study (the design of Faraway & Choe, 2009, section 2).

Everything is drawn from one :class:`numpy.random.Generator` seeded by
``seed`` and computed on ragged arrays: all trials' frames are concatenated and
every step is a vectorised operation over them (loops run only over the
handful of factor levels and of terms in a sum).

The generating model, for trial ``j`` of subject ``i`` at task ``k``, on its
``N_j`` frames at relative times ``t = 0, 1/(N_j - 1), ..., 1``::

    q_j(t) = slerp(q0_j, q1_j, s) * expmap(rho_j(s)),  s = alpha_j(t) = BetaCDF(t; a_j, b_j)

    rho_j(s) = 2 s (1 - s) P_tilt + sin(2 pi s) P_lag   common downward tilt
             + T_k(s)      task: fixed block, pod, thumb main effects
                           (block > pod > thumb) + random interactions
             + S_i(s)      subject (small; orthogonal to anthropometry)
             + U_ik(s)     subject x task (personal style per task)
             + E_j(s)      replicate noise, rougher than the rest

Each random curve is a sine series ``sum_m c_m sin(m pi s)`` on the trial's
own clock ``s = alpha(t)`` (zero at both ends) with independent normal coefficients whose standard deviation per mode
``m`` is listed in :data:`DEFAULT_PARAMS`: the spectrum sets the smoothness of
the component, and so the Bezier approximation errors.  The markers put the
hand on a two-segment arm whose wrist follows a minimum-jerk path from the
thigh to the block; the trial's frames are exactly those kept by the 5%
trimming rule of CONTRACTS.md (``trim_reach``).  The data card
``datasets_synthetic/grasp/README.md`` has the calibration against the paper's
Table 1.
"""

import numpy as np
import pandas as pd
from scipy import special

from orientreg import quaternion as oq
from orientreg.frames import arm_frame

__all__ = ["generate", "DEFAULT_SEED", "DEFAULT_PARAMS", "FS", "PODS", "BLOCKS", "THUMBS", "TASKS"]

FS = 25.0
DEFAULT_SEED = 20090101
PODS = ("low", "mid", "high")
BLOCKS = ("centre", "left", "right", "top", "bottom")
THUMBS = ("top", "left", "right", "bottom")
# Thumb sides performed at each pod.  Thumb-bottom (the hand turned over, fingers
# on top) is left out everywhere: it needs the forearm pronated far past palm
# down.  Thumb-right (supination) is asked only at the neck-level pod: at seat
# height and above the head it needs the elbow lifted across the body.
PERFORMED_THUMBS = {"low": ("top", "left"), "mid": ("top", "left", "right"), "high": ("top", "left")}
TASKS = tuple(
    (pod, block, thumb)
    for pod in PODS
    for block in BLOCKS
    for thumb in THUMBS
    if thumb in PERFORMED_THUMBS[pod]
)
N_SUBJECTS = 20
N_TRIALS = 1088
N_PAIRS = 414
THRESHOLD = 0.05

DEFAULT_PARAMS = {
    # residual curves: standard deviations (radians) of the sine-series
    # coefficients of modes m = 1, 2, ..., n_terms, each coordinate independent
    "n_terms": 5,
    "tilt": (0.063, 0.545, 0.145),  # P_tilt: palm flexion, about the hand's y axis
    "tilt_asymmetry": (0.046, -0.010, 0.013),  # times sin(2 pi t): a slight lag
    "tilt_subject_sd": 0.0,
    # main task effects: fixed mode-1 coefficients per level (block > pod > thumb)
    "block": {
        "centre": (0.0, 0.0, 0.0),
        "left": (0.015, 0.0, 0.080),
        "right": (-0.015, 0.0, -0.080),
        "top": (0.0, -0.065, 0.020),
        "bottom": (0.0, 0.065, -0.020),
    },
    "pod": {"low": (0.0, 0.035, 0.015), "mid": (0.0, 0.0, 0.0), "high": (0.0, -0.035, -0.015)},
    "thumb": {"top": (0.0, 0.0, 0.0), "left": (0.02, 0.0, 0.01), "right": (-0.02, 0.0, -0.01), "bottom": (0.0, 0.0, 0.0)},
    "interaction": (0.026, 0.003),  # each of block:pod, block:thumb, pod:thumb, block:pod:thumb
    "subject": (0.075, 0.006),
    "subject_task": (0.125, 0.012, 0.006, 0.003),
    "replicate": (0.113, 0.016, 0.022, 0.019, 0.009),
    # speed profile BetaCDF(t; a, b): log a, log b = base + subject + task + trial
    "beta_a": 1.7,
    "beta_b": 1.9,
    "beta_subject_sd": 0.15,
    "beta_task_sd": 0.10,
    "beta_trial_sd": 0.15,
    # end-point orientations (rotation vectors in the arm frame, radians)
    "q0": (-1.3, 0.15, -0.25),
    "q0_subject_sd": 0.10,
    "q0_trial_sd": 0.04,
    "q1_subject_task_sd": 0.10,
    "q1_trial_sd": 0.05,
    # duration (s): log d = log base + pod + block + age + subject + trial
    "duration": 1.40,
    "duration_age": 0.004,  # per year above 45
    "duration_subject_sd": 0.10,
    "duration_trial_sd": 0.08,
}

# end orientation by task: roll about the forearm (thumb side), wrist flexion /
# deviation to face the block, extra extension at the high pod (radians)
_THUMB_ROLL = {"top": 0.0, "left": -1.35, "right": 1.15, "bottom": -2.5}
_BLOCK_TILT = {
    "centre": (0.0, 0.0),
    "left": (0.0, 0.45),
    "right": (0.0, -0.45),
    "top": (-0.40, 0.0),
    "bottom": (0.40, 0.0),
}
_POD_TILT = {"low": (0.35, 0.0, 0.25), "mid": (0.0, 0.0, 0.0), "high": (-0.30, 0.0, -0.35)}
# wrist targets relative to the shoulder: elevation (rad) by pod, offsets by block
_POD_ELEVATION = {"low": -0.55, "mid": 0.05, "high": 0.62}
_BLOCK_OFFSET = {
    "centre": (0.0, 0.0),
    "left": (0.22, 0.0),
    "right": (-0.22, 0.0),
    "top": (0.0, 0.16),
    "bottom": (0.0, -0.16),
}
_POD_DURATION = {"low": 0.02, "mid": -0.06, "high": 0.08}
_BLOCK_DURATION = {"centre": -0.04, "left": 0.03, "right": 0.0, "top": 0.02, "bottom": 0.0}


def _sine_curves(coef, t):
    """Sine series ``sum_m coef[:, m - 1, :] sin(m pi t)``: coef (n, M, 3), t (n,) -> (n, 3)."""
    m = np.arange(1, coef.shape[-2] + 1)
    basis = np.sin(np.pi * t[:, None] * m)  # (n, M)
    return np.einsum("nm,nmc->nc", basis, coef)


def _spectrum(spec, n_terms):
    """Per-mode standard deviations, zero-padded to ``n_terms``."""
    spec = np.atleast_1d(np.asarray(spec, dtype=float))
    out = np.zeros(n_terms)
    out[: min(len(spec), n_terms)] = spec[:n_terms]
    return out


def _coef(rng, n, spec, n_terms):
    """Random sine-series coefficients (n, n_terms, 3) with per-mode sds ``spec``."""
    sd = _spectrum(spec, n_terms)
    return rng.standard_normal((n, n_terms, 3)) * sd[:, None]


def _unexplained(c, subjects):
    """Remove from per-subject coefficients what sex, age, height, weight explain.

    Least-squares projection of the ``(n_subjects, ...)`` array onto the
    orthogonal complement of ``[1, sex, age, height, weight]`` across subjects,
    rescaled to keep the variance: personal effects exist, anthropometry
    predicts none of them.
    """
    X = np.column_stack(
        [
            np.ones(len(subjects)),
            (subjects["sex"] == "M").to_numpy(float),
            subjects["age"].to_numpy(float),
            subjects["height"].to_numpy(float),
            subjects["weight"].to_numpy(float),
        ]
    )
    flat = c.reshape(len(c), -1)
    beta, *_ = np.linalg.lstsq(X, flat, rcond=None)
    resid = (flat - X @ beta) * np.sqrt(len(c) / (len(c) - X.shape[1]))
    return resid.reshape(c.shape)


def _subjects(rng):
    n = N_SUBJECTS
    half = n // 2
    sex = np.array(["F"] * half + ["M"] * half)
    # ages spread over 20-70 within each sex; heights from short to tall
    age = np.concatenate([rng.permutation(np.linspace(21, 69, half)) for _ in range(2)])
    age = np.round(age + rng.uniform(-1.5, 1.5, n)).astype(int)
    zq = special.ndtri((np.arange(half) + 0.5) / half)  # normal quantiles
    h_f = 1.625 + 0.070 * rng.permutation(zq)
    h_m = 1.765 + 0.075 * rng.permutation(zq)
    height = np.round(np.concatenate([h_f, h_m]) + rng.normal(0, 0.01, n), 3)
    bmi = rng.normal(25.0, 3.2, n).clip(19.0, 33.0)
    weight = np.round(bmi * height**2, 1)
    frame = pd.DataFrame(
        {
            "subject": [f"S{i + 1:02d}" for i in range(n)],
            "sex": sex,
            "age": age,
            "height": height,
            "weight": weight,
            "upper_arm": np.round(0.186 * height * np.exp(rng.normal(0, 0.025, n)), 4),
            "forearm": np.round(0.146 * height * np.exp(rng.normal(0, 0.025, n)), 4),
        }
    )
    order = rng.permutation(n)  # subjects numbered in arrival order, sexes mixed
    frame = frame.iloc[order].reset_index(drop=True)
    frame["subject"] = [f"S{i + 1:02d}" for i in range(n)]
    return frame


def _design(rng, subjects):
    """Trials: all (subject, task) cells, two replicates each, minus losses.

    Of the 20 x 35 = 700 cells, 26 are missing entirely (mostly high-pod tasks
    for the shortest subjects, not asked by design) and 260 lost one replicate
    (data-collection errors), leaving 414 pairs and 260 singles: 1088 trials.
    """
    n_s, n_t = len(subjects), len(TASKS)
    n_cells = n_s * n_t
    n_missing = n_cells - N_PAIRS - (N_TRIALS - 2 * N_PAIRS)
    n_single = N_TRIALS - 2 * N_PAIRS
    s_idx = np.repeat(np.arange(n_s), n_t)
    k_idx = np.tile(np.arange(n_t), n_s)
    pod = np.array([TASKS[k][0] for k in range(n_t)])[k_idx]
    rank_h = subjects["height"].rank().to_numpy()[s_idx]  # 1 = shortest
    weight = np.where(pod == "high", 1.0 + 3.0 * (rank_h <= 5), 0.25)
    missing = rng.choice(n_cells, n_missing, replace=False, p=weight / weight.sum())
    status = np.full(n_cells, 2)
    status[missing] = 0
    single = rng.choice(np.flatnonzero(status == 2), n_single, replace=False)
    status[single] = 1
    # each cell's two reaches: action order random; a single keeps one of them
    first_push = rng.random(n_cells) < 0.5
    lost = rng.integers(0, 2, n_cells)  # which replicate of a single was lost
    cell = np.repeat(np.arange(n_cells), 2)
    rep = np.tile([1, 2], n_cells)
    keep = np.repeat(status, 2) == 2
    keep |= (np.repeat(status, 2) == 1) & (rep - 1 != lost[cell])
    cell, rep = cell[keep], rep[keep]
    push = (rep == 1) == first_push[cell]
    return cell, s_idx[cell], k_idx[cell], rep, np.where(push, "push", "pull")


def _minjerk(s):
    return s**3 * (10.0 - 15.0 * s + 6.0 * s * s)


def _inv_minjerk(h):
    lo, hi = np.zeros_like(h), np.ones_like(h)
    for _ in range(60):  # bisection iterations, vectorised over trials
        mid = 0.5 * (lo + hi)
        below = _minjerk(mid) < h
        lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
    return 0.5 * (lo + hi)


def _normalized(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def generate(seed=DEFAULT_SEED, params=None):
    """Generate the synthetic grasp study.

    Parameters
    ----------
    seed : int, default DEFAULT_SEED
        Seed of :func:`numpy.random.default_rng`; the same seed gives the same
        study, bit for bit, on the same platform.
    params : dict, optional
        Overrides of :data:`DEFAULT_PARAMS`.

    Returns
    -------
    dict
        ``trajectories``, ``trials``, ``subjects``, ``markers`` (DataFrames) and
        ``truth`` (dict of generating parameters and DataFrames).

    Examples
    --------
    >>> study = generate()
    >>> len(study["trials"]), study["trials"]["subject"].nunique()
    (1088, 20)
    """
    p = dict(DEFAULT_PARAMS)
    if params:
        unknown = set(params) - set(p)
        if unknown:
            raise ValueError(f"unknown generator parameters: {sorted(unknown)}")
        p.update(params)
    rng = np.random.default_rng(seed)
    nt = int(p["n_terms"])
    subjects = _subjects(rng)
    n_s, n_k = len(subjects), len(TASKS)
    cell, si, ki, rep, action = _design(rng, subjects)
    n = len(cell)
    pod_k = np.array([t[0] for t in TASKS])
    block_k = np.array([t[1] for t in TASKS])
    thumb_k = np.array([t[2] for t in TASKS])

    # ---- durations and frame counts
    age = subjects["age"].to_numpy(float)
    log_d = (
        np.log(p["duration"])
        + np.vectorize(_POD_DURATION.get)(pod_k)[ki]
        + np.vectorize(_BLOCK_DURATION.get)(block_k)[ki]
        + p["duration_age"] * (age[si] - 45.0)
        + rng.normal(0, p["duration_subject_sd"], n_s)[si]
        + rng.normal(0, p["duration_trial_sd"], n)
    )
    n_frames = np.clip(np.round(np.exp(log_d) * FS).astype(int), 22, 52) + 1
    offsets = np.concatenate([[0], np.cumsum(n_frames)])
    tid = np.repeat(np.arange(n), n_frames)
    t = (np.arange(offsets[-1]) - offsets[tid]) / (n_frames[tid] - 1.0)

    # ---- speed profiles
    la = (
        np.log(p["beta_a"])
        + rng.normal(0, p["beta_subject_sd"], n_s)[si]
        + rng.normal(0, p["beta_task_sd"], n_k)[ki]
        + rng.normal(0, p["beta_trial_sd"], n)
    )
    lb = (
        np.log(p["beta_b"])
        + rng.normal(0, p["beta_subject_sd"], n_s)[si]
        + rng.normal(0, p["beta_task_sd"], n_k)[ki]
        + rng.normal(0, p["beta_trial_sd"], n)
    )
    beta_a, beta_b = np.exp(la), np.exp(lb)
    alpha = special.betainc(beta_a[tid], beta_b[tid], t)

    # ---- end orientations (rotation vectors in the arm frame)
    v0_task = np.asarray(p["q0"], float)
    v0 = (
        v0_task
        + rng.normal(0, p["q0_subject_sd"], (n_s, 3))[si]
        + rng.normal(0, p["q0_trial_sd"], (n, 3))
    )
    v1_k = np.zeros((n_k, 3))
    for lev, roll in _THUMB_ROLL.items():
        v1_k[thumb_k == lev, 0] += roll
    for lev, (fy, fz) in _BLOCK_TILT.items():
        v1_k[block_k == lev, 1] += fy
        v1_k[block_k == lev, 2] += fz
    for lev, vec in _POD_TILT.items():
        v1_k[pod_k == lev] += vec
    v1 = (
        v1_k[ki]
        + rng.normal(0, p["q1_subject_task_sd"], (n_s * n_k, 3))[si * n_k + ki]
        + rng.normal(0, p["q1_trial_sd"], (n, 3))
    )
    q0, q1 = oq.expmap(v0), oq.expmap(v1)

    # ---- residual curves: coefficients per trial (n, nt, 3)
    coef = np.zeros((n, nt, 3))
    terms = {}
    for name, levels in (("block", block_k), ("pod", pod_k), ("thumb", thumb_k)):
        effect = np.array([p[name][lev] for lev in levels], dtype=float)  # (n_tasks, 3)
        coef[:, 0, :] += effect[ki]
        terms[name] = effect
    for name, levels in (
        ("block:pod", np.char.add(block_k, pod_k)),
        ("block:thumb", np.char.add(block_k, thumb_k)),
        ("pod:thumb", np.char.add(pod_k, thumb_k)),
        ("block:pod:thumb", np.arange(n_k).astype(str)),
    ):
        labels, inv = np.unique(levels, return_inverse=True)
        c = _coef(rng, len(labels), p["interaction"], nt)
        coef += c[inv][ki]
        terms[name] = c
    c_subj = _unexplained(_coef(rng, n_s, p["subject"], nt), subjects)
    c_st = _coef(rng, n_s * n_k, p["subject_task"], nt)
    c_rep = _coef(rng, n, p["replicate"], nt)
    coef += c_subj[si] + c_st[si * n_k + ki] + c_rep
    tilt = np.asarray(p["tilt"], float) + rng.normal(0, p["tilt_subject_sd"], (n_s, 3))[si]
    # the residual runs on the trial's own clock alpha(t), like the slerp: the
    # whole motion starts and ends at rest, so the measured speed profile is
    # bell-shaped as in real reaches (on relative time t the residual would keep
    # the hand turning at the ends and flatten the profile to about Beta(1, 1))
    rho = (
        _sine_curves(coef[tid], alpha)
        + (2.0 * alpha * (1.0 - alpha))[:, None] * tilt[tid]
        + np.sin(2.0 * np.pi * alpha)[:, None] * np.asarray(p["tilt_asymmetry"], float)
    )

    quat = oq.qmul(oq.slerp(q0[tid], q1[tid], alpha), oq.expmap(rho))
    quat = oq.normalize(quat)
    quat = np.where(np.sum(quat * q0[tid], axis=-1, keepdims=True) < 0, -quat, quat)

    # ---- markers
    markers, reach = _markers(rng, subjects, si, ki, pod_k, block_k, n_frames, quat, q0, q1, tid)

    sub = subjects.iloc[si].reset_index(drop=True)
    trial_ids = np.arange(1, n + 1)
    trials = pd.DataFrame(
        {
            "trial": trial_ids,
            "subject": sub["subject"],
            "task": [f"{pod_k[k]}-{block_k[k]}-{thumb_k[k]}" for k in ki],
            "pod": pod_k[ki],
            "block": block_k[ki],
            "thumb": thumb_k[ki],
            "action": action,
            "replicate": rep,
            "duration": np.round((n_frames - 1) / FS, 2),
            "sex": sub["sex"],
            "age": sub["age"],
            "height": sub["height"],
            "weight": sub["weight"],
        }
    )
    time = (np.arange(offsets[-1]) - offsets[tid]) / FS
    trajectories = pd.DataFrame(
        {
            "trial": trial_ids[tid],
            "time": time,
            "qx": quat[:, 0],
            "qy": quat[:, 1],
            "qz": quat[:, 2],
            "qw": quat[:, 3],
        }
    )
    markers.insert(0, "trial", trial_ids[markers.pop("_tid").to_numpy()])
    truth_trials = pd.DataFrame(
        {
            "trial": trial_ids,
            "n_frames": n_frames,
            "beta_a": beta_a,
            "beta_b": beta_b,
            **{f"q0_{c}": q0[:, i] for i, c in enumerate("xyzw")},
            **{f"q1_{c}": q1[:, i] for i, c in enumerate("xyzw")},
            "reach_start": reach[0],
            "reach_end": reach[1],
        }
    )
    truth = {
        "seed": seed,
        "params": p,
        "tasks": pd.DataFrame(TASKS, columns=["pod", "block", "thumb"]),
        "trials": truth_trials,
        "coef": coef,
        "task_terms": terms,
        "subject_coef": c_subj,
        "subject_task_coef": c_st,
        "replicate_coef": c_rep,
        "tilt": tilt,
    }
    return {
        "trajectories": trajectories,
        "trials": trials,
        "subjects": subjects[["subject", "sex", "age", "height", "weight", "upper_arm", "forearm"]],
        "markers": markers,
        "truth": truth,
    }


def _markers(rng, subjects, si, ki, pod_k, block_k, n_frames, quat, q0, q1, tid):
    """Shoulder, elbow, wrist and hand rotation for every captured frame.

    The wrist follows a minimum-jerk path (with a small forward bow) from the
    thigh to the block over the movement time ``T``; the frame grid is placed
    so that the 5% distance thresholds of the trimming rule fall half a frame
    before frame 1 and after frame ``N - 2`` of the trial.  Before the reach the
    hand rests (then starts to move inside the 5% ball) holding its start
    orientation relative to the arm; after it, it settles and rests holding the
    end orientation.
    """
    n = len(si)
    h = subjects["height"].to_numpy(float)
    lu = subjects["upper_arm"].to_numpy(float)[si]
    lf = subjects["forearm"].to_numpy(float)[si]
    reach_len = lu + lf
    shoulder = np.stack([np.zeros_like(h), -0.115 * h, 0.45 + 0.34 * h], axis=-1)[si]
    # wrist start on the right thigh, end in front of the block
    d0 = _normalized(np.array([0.55, -0.05, -0.83]))
    w0 = shoulder + 0.80 * reach_len[:, None] * d0
    el = np.vectorize(_POD_ELEVATION.get)(pod_k)[ki]
    az = np.array([_BLOCK_OFFSET[b][0] for b in block_k])[ki] + rng.normal(0, 0.03, n)
    el = el + np.array([_BLOCK_OFFSET[b][1] for b in block_k])[ki] + rng.normal(0, 0.03, n)
    d1 = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=-1)
    w1 = shoulder + (0.84 + rng.normal(0, 0.015, n))[:, None] * reach_len[:, None] * d1
    D = np.linalg.norm(w1 - w0, axis=-1)
    e_dir = (w1 - w0) / D[:, None]
    forward = np.array([1.0, 0.0, 0.0])  # the path bows away from the body
    bow = _normalized(forward - (e_dir @ forward)[:, None] * e_dir)
    beta = rng.uniform(0.05, 0.12, n)  # bow height / D

    def bump(hh, b):
        return b * (4.0 * hh * (1.0 - hh)) ** 2

    # distance-from-start crossing at threshold: solve H^2 + bump^2 = thr^2
    lo, hi = np.zeros(n), np.full(n, THRESHOLD)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        inside = mid**2 + bump(mid, beta) ** 2 < THRESHOLD**2
        lo, hi = np.where(inside, mid, lo), np.where(inside, hi, mid)
    s_a = _inv_minjerk(0.5 * (lo + hi))  # movement-time fraction of the crossing
    dt = 1.0 / FS
    T = (n_frames - 2) * dt / (1.0 - 2.0 * s_a)  # crossings half a frame inside
    n_pre = rng.integers(5, 13, n)  # rest frames before the movement onset
    n_post = rng.integers(5, 13, n)
    # movement-time of trial frame 0 and the onset frames before it
    t_first = s_a * T - 0.5 * dt
    n_onset = np.floor(t_first / dt).astype(int) + 1  # frames at times t_first - j dt >= 0
    t_last = t_first + (n_frames - 1) * dt
    n_settle = np.floor((T - t_last) / dt).astype(int) + 1
    n_before = n_pre + n_onset
    n_total = n_before + n_frames + n_settle + n_post
    offs = np.concatenate([[0], np.cumsum(n_total)])
    mid_ = np.repeat(np.arange(n), n_total)
    j = np.arange(offs[-1]) - offs[mid_] - n_before[mid_]  # trial frame index
    tau = t_first[mid_] + j * dt  # movement time of each frame
    s = np.clip(tau / T[mid_], 0.0, 1.0)
    H = _minjerk(s)
    W = w0[mid_] + (D[mid_] * H)[:, None] * e_dir[mid_] + (D[mid_] * bump(H, beta[mid_]))[:, None] * bow[mid_]
    lean_dir = _normalized(d1 * np.array([1.0, 1.0, 0.0]) + np.array([0.3, 0.0, 0.0]))
    lean = rng.uniform(0.02, 0.06, n) * (1.0 + (pod_k[ki] != "mid"))
    S = shoulder[mid_] + (lean[mid_] * H)[:, None] * lean_dir[mid_]
    # elbow on the circle of points at |E - S| = lu, |W - E| = lf
    a_vec = W - S
    dist = np.linalg.norm(a_vec, axis=-1)
    a_hat = a_vec / dist[:, None]
    lu_f, lf_f = lu[mid_], lf[mid_]
    along = (lu_f**2 - lf_f**2 + dist**2) / (2.0 * dist)
    radius = np.sqrt(lu_f**2 - along**2)
    down = np.array([0.0, 0.0, -1.0])
    e1 = _normalized(down - (a_hat @ down)[:, None] * a_hat)
    e2 = np.cross(a_hat, e1)
    phi0 = rng.normal(-0.35, 0.08, n)  # swivel: elbow out to the right
    phi1 = phi0 + rng.normal(-0.25, 0.1, n) - 0.3 * (pod_k[ki] == "high")
    phi = phi0[mid_] + (phi1 - phi0)[mid_] * H
    E = S + along[:, None] * a_hat + radius[:, None] * (np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2)
    R_arm = arm_frame(S, E, W)  # the pipeline's own construction (CONTRACTS.md)
    # relative orientation: start, the trial's frames, end
    n_tr = n_frames[mid_]
    jj = np.clip(j, 0, n_tr - 1)
    offsets = np.concatenate([[0], np.cumsum(n_frames)])
    q = quat[offsets[mid_] + jj]
    q = np.where((j < 0)[:, None], q0[mid_], q)
    q = np.where((j >= n_tr)[:, None], q1[mid_], q)
    R_hand = R_arm @ oq.as_matrix(q)
    frame = np.arange(offs[-1]) - offs[mid_]
    cols = {"_tid": mid_, "frame": frame, "time": frame / FS}
    for name, X in (("shoulder", S), ("elbow", E), ("wrist", W)):
        for c in range(3):
            cols[f"{name}_{'xyz'[c]}"] = X[:, c]
    for r in range(3):
        for c in range(3):
            cols[f"hand_r{r + 1}{c + 1}"] = R_hand[:, r, c]
    reach = (n_before, n_before + n_frames - 1)
    return pd.DataFrame(cols), reach
