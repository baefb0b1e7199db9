"""The paper's whole analysis as one report: ``orientreg report``.

:func:`run_report` takes trajectories in the long layout (one row per frame;
trial-level columns constant within a trial), or by default the embedded
synthetic grasp study (:mod:`orientreg.datasets.grasp`), and runs the
analysis of Faraway & Choe (2009, section 4):

1. slerp residuals at the empirical speed (and at the average speed for the
   "Slerp - Average" row);
2. the Table 1 error table, in sample and cross-validated (leave one subject
   out by default), beside each other;
3. MANOVA tests of the subject and task terms on the degree-2 control points
   (the additive model ``~ C(subject) + C(task)``, each term adjusted for the
   other);
4. a multivariate mixed model at ``d = 2`` (groups subject and subject x
   task): the variance decomposition of the control point, and Wald tests
   of the person-level covariates (sex, age, height, weight, those present)
   with degrees of freedom at the level of the people;
5. the paper's preferred model, the null model at ``d = 2``, with its single
   control point read as a rotation: at mid-time the predicted trajectory is
   the slerp turned by ``expmap(P1 / 2)``, a tilt of ``|P1| / 2`` radians about
   the axis ``P1 / |P1|`` of the arm frame.

The :class:`Report` renders as text, Markdown, LaTeX (a fragment to paste into
a document; its tables use booktabs) or a standalone HTML page, and draws the
paper's figures with :mod:`orientreg.plotting`.
"""

import copy
import io
import keyword
import os
import warnings

import numpy as np
import pandas as pd

from orientreg import cycles, plotting
from orientreg import io as orio
from orientreg import quaternion as oq
from orientreg._display import Display
from orientreg._errors import cv_list
from orientreg._progress import progress as _progress
from orientreg._ragged import QUAT_COLUMNS
from orientreg._render import FORMATS, Table, format_or_blank, render
from orientreg._validation import first_ids
from orientreg.datasets import grasp
from orientreg.diagnostics import error_table
from orientreg._design import quote_name
from orientreg.mixed import MixedBezierRegression
from orientreg.model import BezierRegression
from orientreg.trajectory import TrajectorySet

__all__ = ["Report", "run_report", "read_trajectories", "read_c3d_cycles", "read_sto_cycles",
           "tilt", "FORMATS"]

QUAT = QUAT_COLUMNS  # the long table's quaternion columns
ARM_AXES = (
    "arm frame: x along the forearm (elbow to wrist), z normal to the plane of "
    "shoulder, elbow and wrist, y = cross(z, x) in that plane"
)
CV_LABELS = {"subject": "leave one subject out", "task": "leave one task out"}
UNITS = ("rad", "deg")


# --------------------------------------------------------------------------- input
def read_trajectories(path, trial="trial", time="time", quat=QUAT, subject="subject",
                      task="task"):
    """Read a long-layout CSV of trajectories and check the columns the report needs.

    Parameters
    ----------
    path : str or path-like
        CSV file, one row per frame; columns for the trial id, the time, the
        four quaternion components (scalar last) and trial-level covariates
        (constant within a trial) such as subject and task.
    trial, time, subject, task : str
        Column names.
    quat : sequence of 4 str
        Quaternion columns ``x, y, z, w``.

    Returns
    -------
    pandas.DataFrame

    Raises
    ------
    ValueError
        The file cannot be read as CSV, or a named column is missing.

    Examples
    --------
    >>> import io
    >>> csv = io.StringIO("trial,time,qx,qy,qz,qw,subject,task\\n1,0.0,0,0,0,1,s1,t1\\n")
    >>> read_trajectories(csv).shape
    (1, 8)
    """
    name = getattr(path, "name", path) if not hasattr(path, "read") else "the input"
    frame = _read_csv(path, [trial, subject, task])
    need = [trial, time, *quat, subject, task]
    if len(frame) == 0:
        raise ValueError(f"{name} has a header but no rows: no trials to analyse")
    missing = [c for c in need if c not in frame.columns]
    if missing:
        have = ", ".join(map(str, frame.columns[:20]))
        raise ValueError(
            f"{name} has no column {', '.join(map(repr, missing))} "
            f"(columns: {have}); name them with --trial/--time/--quat/--subject/--task"
        )
    return frame


def _read_csv(path, labels):
    """A CSV file with the ``labels`` columns read as text; one-line errors naming the file."""
    name = getattr(path, "name", path) if not hasattr(path, "read") else "the input"
    labels = list(dict.fromkeys(str(c) for c in labels))
    try:
        return _read_labelled_csv(path, labels)
    except FileNotFoundError:
        raise ValueError(f"cannot read {name}: no such file") from None
    except IsADirectoryError:
        raise ValueError(f"cannot read {name}: it is a directory") from None
    except PermissionError:
        raise ValueError(f"cannot read {name}: permission denied") from None
    except pd.errors.EmptyDataError:
        raise ValueError(f"cannot read {name}: the file is empty") from None
    except (pd.errors.ParserError, UnicodeDecodeError) as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise ValueError(f"cannot read {name} as CSV: {first}") from None


def _read_labelled_csv(path, labels):
    """``pd.read_csv`` with the label columns read as text, verbatim.

    pandas guesses missing values from text (``NA``, ``None``, ``null``,
    ``nan``, ...), which are real subject or task names; label columns are
    read as strings with only an empty cell missing.  Other columns are read
    as usual.  Trial ids that are all plain integers (``12``, not ``012``)
    stay integers, so they sort as numbers.
    """
    if hasattr(path, "read"):  # read once, parse twice
        text = path.read()
        src = (lambda: io.BytesIO(text)) if isinstance(text, bytes) else (lambda: io.StringIO(text))
    else:
        src = lambda: path  # noqa: E731
    frame = pd.read_csv(src())
    present = [c for c in labels if c in frame.columns]
    if present and len(frame):
        raw = pd.read_csv(src(), usecols=present, dtype=str, keep_default_na=False,
                          na_values={c: [""] for c in present})
        for c in present:
            col = raw[c]
            plain = col.str.fullmatch(r"0|-?[1-9][0-9]{0,17}")  # one spelling per integer
            if c == labels[0] and col.notna().all() and plain.all():
                col = col.astype(np.int64)
            frame[c] = col.to_numpy()
    return frame


#: The cut options of the recording readers (:func:`read_c3d_cycles`, :func:`read_sto_cycles`).
CUT_OPTIONS = ("cut", "prominence", "min_period", "max_period", "reference")
_TUNE = "--cut, --prominence, --min-period, --max-period or --reference, or give --events"


def read_c3d_cycles(path, parent, child, max_gap=5, events=None, subject="subject",
                    task="task", **cut):
    """A C3D recording as report trials: one trial per cycle, or per event.

    The child's orientation in the parent's frame, from three markers each
    (two rigid clusters, :func:`orientreg.cycles.cluster_orientation`) or
    from one name each: two segments of the file's ``ROTATION`` group
    (Theia3D, Visual3D; :func:`orientreg.io.joint_orientation`).  Trials
    are its cycles (:func:`orientreg.cycles.segment_cycles`), or the rows of
    ``events`` (:func:`orientreg.cycles.cut_events`).

    Parameters
    ----------
    path : str
        C3D file (needs the ``c3d`` extra).
    parent, child : str or sequence of 3 str
        Marker labels of the two rigid clusters (e.g. forearm and hand), or
        one ``ROTATION`` segment name each (e.g. ``"pelvis"``, ``"l_thigh"``).
    max_gap : int, default 5
        Longest gap, in frames, filled by slerp.
    events : str, path-like or pandas.DataFrame, optional
        Explicit trials instead of automatic cycles: a CSV file or table,
        one row per trial, columns ``start``, ``end`` (seconds on the
        recording's clock) and optional trial-level columns (``subject``,
        ``task``, ...).
    subject, task : str
        Names of the subject and task columns of the result.
    **cut
        ``cut``, ``prominence``, ``min_period``, ``max_period``,
        ``reference``: the cut rule of
        :func:`~orientreg.cycles.segment_cycles` (cycles longer than
        ``max_period`` seconds are dropped).

    Returns
    -------
    frame : pandas.DataFrame
        Long layout for :func:`run_report`: ``trial, time, qx, qy, qz, qw``,
        the trial table's columns, ``subject`` (unless the events give it: a
        pair of consecutive trials, ``"1"`` for trials 1-2, ..., the
        replicates of the within-subject figure) and ``task`` (unless the
        events give it: one level, the child's name).  ``frame.attrs``
        holds ``description`` (sentences for the report: the joint, the
        rate, the trials found and dropped and why, the grouping) and
        ``notes`` (warnings met while reading), which :func:`run_report`
        prints.
    source : str
        A description for the report's header.

    Examples
    --------
    >>> from orientreg.datasets import wheelchair
    >>> frame, source = read_c3d_cycles(wheelchair.path(), *wheelchair.CLUSTERS["R"])
    >>> frame["trial"].nunique(), frame["subject"].nunique()
    (17, 9)
    >>> print(frame.attrs["description"][0])  # doctest: +ELLIPSIS
    Relative orientation: the child GloveR1, GloveR2, GloveR3 (marker cluster) in the frame of ...
    """
    _check_cut(cut)
    parent, child = _names(parent, "--parent"), _names(child, "--child")
    if len(parent) != len(child) or len(parent) not in (1, 3):
        raise ValueError("--parent and --child name three markers each (a rigid cluster) or one "
                         "ROTATION segment each")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        if len(parent) == 3:
            markers = orio.read_c3d(path, markers=parent + child)
            rec = cycles.cluster_orientation(markers, parent, child, max_gap=max_gap)
            rate = markers.attrs.get("rate")
            what = "marker cluster"
        else:
            try:
                _, rot = orio.read_c3d(path, markers=[], rotations=True)
            except ValueError as err:
                raise ValueError(f"{path}: {_one_line(err)} (one name each for --parent and "
                                 "--child reads the ROTATION group; three names each are "
                                 "markers)") from None
            rec = _filled(orio.joint_orientation(rot, parent[0], child[0]), max_gap)
            rate = rot.attrs.get("rate")
            what = "ROTATION segment"
    notes = [_warning_note(w) for w in caught]
    return _recording_trials(rec, path, parent, child, what, rate, events, subject, task, cut,
                             notes)


def read_sto_cycles(path, parent, child, max_gap=5, events=None, subject="subject",
                    task="task", **cut):
    """An OpenSim quaternion ``.sto`` file as report trials: one per cycle, or per event.

    The ``child`` body's orientation in the ``parent`` body's frame
    (:func:`orientreg.io.read_sto`, :func:`orientreg.io.joint_orientation`),
    cut as :func:`read_c3d_cycles` cuts.

    Parameters
    ----------
    path : str
        A ``DataType=Quaternion`` storage file (OpenSense orientations).
    parent, child : str
        Column labels of the file (e.g. ``"pelvis_imu"``, ``"femur_r_imu"``).
    max_gap, events, subject, task, **cut
        As :func:`read_c3d_cycles`.

    Returns
    -------
    frame : pandas.DataFrame
    source : str
        As :func:`read_c3d_cycles`.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> from orientreg import io, quaternion as oq
    >>> t = np.arange(0, 6, 0.02)
    >>> hip = oq.expmap(np.outer(0.4 * np.sin(2 * np.pi * t), [0.0, 0.0, 1.0]))
    >>> table = pd.concat([
    ...     pd.DataFrame({"time": t, "body": "pelvis_imu", "qx": 0.0, "qy": 0.0, "qz": 0.0, "qw": 1.0}),
    ...     pd.DataFrame(hip, columns=["qx", "qy", "qz", "qw"]).assign(time=t, body="femur_r_imu")])
    >>> path = io.write_sto(pathlib.Path(tempfile.mkdtemp()) / "hip.sto",
    ...                     table.sort_values("time", kind="stable"), rate=50)
    >>> frame, source = read_sto_cycles(path, "pelvis_imu", "femur_r_imu")
    >>> frame["trial"].nunique()
    5
    >>> print(frame.attrs["description"][0])
    Relative orientation: the child femur_r_imu (body) in the frame of the parent pelvis_imu (q_parent^-1 q_child), 50 Hz.
    """
    _check_cut(cut)
    parent, child = _names(parent, "--parent"), _names(child, "--child")
    if len(parent) != 1 or len(child) != 1:
        raise ValueError("--sto needs one body name each for --parent and --child")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        table = orio.read_sto(path)
        rec = _filled(orio.joint_orientation(table, parent[0], child[0]), max_gap)
    notes = [_warning_note(w) for w in caught]
    return _recording_trials(rec, path, parent, child, "body", table.attrs.get("rate"), events,
                             subject, task, cut, notes)


def _names(names, option):
    if isinstance(names, str):
        return [names]
    names = [str(m) for m in names]
    if not names:
        raise ValueError(f"{option} needs a name")
    return names


def _check_cut(cut):
    unknown = sorted(set(cut) - set(CUT_OPTIONS))
    if unknown:
        raise ValueError(f"unknown cut options {unknown}; the options are {list(CUT_OPTIONS)}")


def _filled(rec, max_gap):
    """Short gaps of a joint's orientation filled by slerp (up to ``max_gap`` frames)."""
    q = rec[list(QUAT)].to_numpy(dtype=float)
    if np.isnan(q).any():
        filled, _ = orio.fill_gaps(q, max_gap=max_gap, method="slerp",
                                 time=rec["time"].to_numpy(dtype=float))
        rec = rec.copy()
        rec[list(QUAT)] = filled
    return rec


def _read_events(events, subject, task):
    if isinstance(events, pd.DataFrame):
        ev = events.copy()
        name = "the events table"
    else:
        ev = _read_csv(events, ["trial", subject, task])
        name = str(events)
    missing = [c for c in ("start", "end") if c not in ev.columns]
    if missing:
        raise ValueError(f"{name} has no column {', '.join(map(repr, missing))} (columns: "
                         f"{', '.join(map(str, ev.columns[:20]))}); an events file has one row "
                         "per trial with columns start,end in seconds and optional trial-level "
                         "columns (subject, task, ...)")
    if len(ev) == 0:
        raise ValueError(f"{name} has a header but no rows: no trials to analyse")
    return ev, name


def _recording_trials(rec, path, parent, child, what, rate, events, subject, task, cut, notes):
    """Trials of one joint's recording (cycles or events), described for the report."""
    joint = (f"Relative orientation: the child {', '.join(child)} ({what}) in the frame of the "
             f"parent {', '.join(parent)} (q_parent^-1 q_child)"
             + (f", {float(rate):g} Hz." if rate else ", rate not stated."))
    lines = [joint]
    cut = {k: v for k, v in cut.items() if v is not None}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        if events is not None:
            if cut:
                raise ValueError(f"--events gives the trials: the cut options "
                                 f"({', '.join('--' + k.replace('_', '-') for k in cut)}) do "
                                 "not apply")
            ev, ev_name = _read_events(events, subject, task)
            try:
                frame, trials = cycles.cut_events(rec, ev)
            except ValueError as err:
                raise ValueError(f"{ev_name}: {_one_line(err)}") from None
            frame = frame.join(trials, on="trial", rsuffix="_event")
            lines.append(f"Trials: the {len(trials)} rows of the events file {ev_name} (no "
                         "automatic cutting).")
            n_trials = len(trials)
            kinds = "trials"
        else:
            rule = ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in cut.items()) or "the defaults"
            try:
                ts = cycles.segment_cycles(rec, **cut)
            except ValueError as err:
                raise ValueError(f"{path}: {_one_line(err).split(': check')[0]}; change the cut "
                                 f"rule ({_TUNE})") from None
            trials = ts.trials
            frame = ts.to_frame()
            dropped = []
            n_long = sum(int(str(w.message).split()[0]) for w in caught
                         if "longer than max_period" in str(w.message))
            if n_long:
                dropped.append(f"{n_long} too long (over --max-period {cut['max_period']:g} s)")
            gaps = [w for w in caught if type(w.message).__name__ == "GapWarning"]
            if gaps:
                dropped.append(f"those spanning {len(gaps)} unfilled gap(s) longer than "
                               "the gap filling (see the notes)")
            lines.append(f"Trials: cycles cut at the {cut.get('cut', 'minima')} of the angle from "
                         f"the {cut.get('reference', 'extreme')} orientation ({rule}): "
                         f"{len(trials) + n_long} complete cycle(s) found (the incomplete movement at "
                         "the ends left out)"
                         + (f"; dropped: {'; '.join(dropped)}" if dropped else "; none dropped")
                         + f"; {len(trials)} kept.")
            n_trials = len(trials)
            kinds = "cycle(s)"
    notes = notes + [_warning_note(w) for w in caught]
    if n_trials < 2:
        raise ValueError(f"{path}: {n_trials} {kinds} kept; the report needs at least two: "
                         + (f"change the cut rule ({_TUNE})" if events is None
                            else "give more rows in the events file"))
    order = pd.Index(pd.unique(frame["trial"]))
    number = order.get_indexer(frame["trial"]) + 1
    if subject not in frame.columns:
        frame[subject] = ((number + 1) // 2).astype(str)
        lines.append(f"No {subject} is known: {subject} = a pair of consecutive trials (1 = "
                     "trials 1-2, ...), the replicates of the within-subject figure.")
    if task not in frame.columns:
        frame[task] = child[0]
        lines.append(f"No {task} is known: one {task}, {child[0]}.")
    frame = frame.reset_index(drop=True)
    frame.attrs = {"description": lines, "notes": notes}
    source = (f"{path}: {', '.join(child)} in {', '.join(parent)}, one trial per "
              f"{'event' if events is not None else 'cycle'} ({n_trials} "
              f"{'trials' if events is not None else 'cycles'})")
    return frame, source


# ------------------------------------------------------------------------ analysis
def run_report(frame=None, trials=None, trial="trial", time="time", quat=QUAT,
               subject="subject", task="task", degrees=(2, 3, 4), n_points=50,
               cv=("subject",), source=None, progress=False, predicted_speed=None,
               speed_model="~ 1", mixed=True, models=None, units="rad", frame_note=None,
               description=None, notes=()):
    """Run the paper's Table 1 analysis and collect everything the report shows.

    Parameters
    ----------
    frame : pandas.DataFrame, optional
        Trajectories in the long layout (one row per frame).  Default: the
        embedded synthetic grasp study, ``orientreg.datasets.grasp.load()``.
    trials : pandas.DataFrame, optional
        Trial table for ``frame`` (see
        :meth:`TrajectorySet.from_frame <orientreg.trajectory.TrajectorySet.from_frame>`);
        default: the columns of ``frame`` constant within every trial.
    trial, time, subject, task : str
        Column names.
    quat : sequence of 4 str
        Quaternion columns, scalar last.
    degrees : sequence of int, default (2, 3, 4)
        Bezier degrees of the error table and of the preferred-model rule.
        The MANOVA tests and the mixed model use ``d = 2``.
    n_points : int, default 50
        Grid of the residual curves.
    cv : sequence of {"subject", "task", int}, default ("subject",)
        Cross-validation schemes whose out-of-sample figures go beside the
        in-sample ones; empty for none.  A scheme that cannot run on these
        data (fewer than two held-out units) is left out with a note.
    source : str, optional
        Description of the data for the report's header.
    progress : bool, default False
        Report each step on stderr.
    predicted_speed : {None, "average", "model"}, optional
        Add the end-to-end rows of :func:`~orientreg.diagnostics.error_table`
        (each model prediction placed at a predicted speed profile, labelled
        ``[average speed]`` or ``[model speed <formula>]``) beside the paper's.
    speed_model : str, default "~ 1"
        Speed-model formula for ``predicted_speed="model"``.
    mixed : bool, default True
        Add the mixed-model section (two fits of
        :class:`~orientreg.mixed.MixedBezierRegression` at ``d = 2``, groups
        subject and subject x task): the variance decomposition of the task
        model (null model with one task) and the Wald tests of whichever of
        ``sex, age, height, weight`` the trial table has, each adjusted for
        the task and the others, with subject-level degrees of freedom.
    models : dict, optional
        Further model rows ``{name: formula}`` for the error table and the
        preferred-model rule (see :func:`~orientreg.diagnostics.error_table`).
    units : {"rad", "deg"}, default "rad"
        Units of the error figures shown (the paper's are radians).
    frame_note : str, optional
        What the axes of the quaternions' frame are, printed with the tilt
        reading.  Default: the arm frame for the embedded grasp study, none
        otherwise.
    description : sequence of str, optional
        Sentences describing the data; default ``frame.attrs["description"]``
        (which :func:`read_c3d_cycles` and :func:`read_sto_cycles` fill, with
        ``frame.attrs["notes"]``, added to the notes).
    notes : sequence of str, optional
        Notes gathered before the analysis (e.g. while reading the file).

    Returns
    -------
    Report

    Notes
    -----
    The preferred model is chosen by a stated rule
    (:func:`orientreg.diagnostics.preferred_model`): among the null model
    ``~ 1``, the task model ``~ C(task)`` (when there are several tasks) and
    ``models``, at every degree, the simplest row within one standard error
    of the row with the lowest cross-validated error (first scheme of
    ``cv``; in sample when none ran, said so).  Warnings raised by the
    analysis are collected as the report's notes.

    Examples
    --------
    >>> rep = run_report()  # doctest: +SKIP
    >>> print(rep.render("text"))  # doctest: +SKIP
    """
    if units not in UNITS:
        raise ValueError(f"units must be one of {', '.join(UNITS)}; got {units!r}")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rep = _run(frame, trials, trial, time, quat, subject, task, degrees, n_points, cv,
                   source, progress, predicted_speed, speed_model, mixed, models, notes)
    rep.units = units
    attrs = getattr(frame, "attrs", None) or {}
    rep.description = [str(x) for x in (description or attrs.get("description", ()))]
    for n in attrs.get("notes", ()):
        rep._add_note(n)
    if frame_note is not None:
        rep.frame_note = str(frame_note)
    for w in caught:
        rep._add_note(_warning_note(w))
    return rep


def _warning_note(w):
    """A caught warning as one line: its message and, if not a plain UserWarning, its kind."""
    kind = type(w.message).__name__ if not isinstance(w.message, type) else w.message.__name__
    text = _one_line(w.message)
    return text if kind == "UserWarning" else f"{text} ({kind})"


def _cv_problem(trials, c, subject, task):
    """Why scheme ``c`` cannot run on these trials (fewer than two held-out units), or None."""
    if isinstance(c, int):
        return None if 2 <= c <= len(trials) else f"{len(trials)} trials cannot make {c} folds"
    col = {"subject": subject, "task": task}.get(c, c)
    if col not in trials.columns:
        return None  # error_table names the missing column
    k = int(trials[col].nunique())
    return None if k >= 2 else f"column {col!r} has {k} level(s), at least two are needed"


def _run(frame, trials, trial, time, quat, subject, task, degrees, n_points, cv, source,
         progress, predicted_speed, speed_model, mixed, models, notes):
    say = _progress(progress, "report")
    embedded = frame is None
    if embedded:

        say("loading the embedded synthetic grasp study")
        data = grasp.load()
        frame, trials = data.trajectories, data.trials
        trial, time, quat, subject, task = "trial", "time", QUAT, "subject", "task"
        source = source or (
            "embedded synthetic grasp study (orientreg.datasets.grasp), "
            "the design of Faraway & Choe (2009)"
        )
    notes = list(notes)
    say(f"reading {len(frame)} frames")
    ts = TrajectorySet.from_frame(frame, trial=trial, time=time, quat=tuple(quat), trials=trials)
    for col in (subject, task):
        if col not in ts.trials.columns:
            if col not in frame.columns:
                raise ValueError(f"no column {col!r} in the trials or the frames")
            varies = frame.groupby(trial, sort=False)[col].nunique(dropna=False) > 1
            raise ValueError(
                f"column {col!r} is not constant within every trial (trials "
                f"{first_ids(varies.index[varies.to_numpy()])}), so it cannot identify "
                "the trial's subject or task"
            )
    degrees = tuple(int(d) for d in degrees)
    say(f"{len(ts)} trials: slerp residuals on {n_points} points")
    sr = ts.slerp_residuals(n_points=n_points, speed="empirical")

    say("error table (in sample)")
    speed_kw = {} if predicted_speed is None else {"predicted_speed": predicted_speed,
                                                   "speed_model": speed_model}
    models = dict(models or {})
    table = error_table(ts, subject=subject, task=task, degrees=degrees, n_points=n_points,
                        models=models, **speed_kw)
    cv_tables = {}
    for c in cv_list(cv):
        why = _cv_problem(ts.trials, c, subject, task)
        if why is not None:
            notes.append(f"{_cv_label(c)} cannot run: {why} (held-out units); the figures "
                         "without it are in sample only (choose another scheme with --cv)")
            continue
        say(f"error table ({_cv_label(c)})")
        cv_tables[c] = error_table(ts, subject=subject, task=task, degrees=degrees,
                                   n_points=n_points, models=models, cv=c, **speed_kw)

    say("MANOVA of the subject and task terms (d = 2)")
    # names are quoted in the formula patsy sees (patsy evaluates formula text
    # as Python); the report shows them as written
    quoted = {f"C({_formula_name(str(c))})": f"C({c})" for c in (subject, task)}
    manova_formula = "~ " + " + ".join(quoted.values())
    manova, manova_error = {}, None
    try:
        res = BezierRegression.from_formula("~ " + " + ".join(quoted), data=sr, degree=2).fit()
        mv = res.mv_test(skip_intercept_test=True)
        manova = {quoted.get(term, term): mv[term]["stat"].copy() for term in mv.results}
    except ValueError as err:
        manova_error = _one_line(err)

    say("preferred model: the one-standard-error rule")
    rule_table = next(iter(cv_tables.values()), table)
    one_task = ts.trials[task].nunique() < 2
    rows = ["Null"] + ([] if one_task else ["Task Predictor"]) + list(models)
    choice = rule_table.preferred_model(rows=rows)
    fit_formula = {"Null": "~ 1", "Task Predictor": f"~ C({_formula_name(str(task))})"}
    preferred = BezierRegression.from_formula(
        fit_formula.get(choice.row, choice.formula), data=sr, degree=choice.degree).fit()
    null = (preferred if (choice.row, choice.degree) == ("Null", 2)
            else BezierRegression.from_formula("~ 1", data=sr, degree=2).fit())
    mixed_out = None
    if mixed:
        say("mixed model (d = 2): variance components and Wald tests")
        mixed_out = _mixed_section(sr, subject, task)
    say("done")
    rep = Report(
        table=table, cv_tables=cv_tables, manova=manova, manova_formula=manova_formula,
        manova_error=manova_error, null=null, residuals=sr, trajectories=ts,
        subject=subject, task=task, degrees=degrees, n_points=n_points,
        source=source or "user data", mixed=mixed_out, choice=choice, preferred=preferred,
        embedded=embedded,
    )
    for n in (mixed_out or {}).get("notes", ()):
        rep._add_note(f"mixed model {n}")
    if one_task:
        rep._add_note(f"one {task} only: the task model is not a candidate of the rule")
    for n in notes:
        rep._add_note(n)
    return rep


def _formula_name(name):
    """A column name as formula text: bare if a plain identifier, else ``Q("...")``.

    A bare ASCII identifier can only be looked up (data columns come first),
    so the report keeps the familiar ``C(subject)``; anything else is quoted.
    """

    if name.isascii() and name.isidentifier() and not keyword.iskeyword(name):
        return name
    return quote_name(name)


#: Person-level covariates the report tests with the mixed model, when the trial table has them.
MIXED_COVARIATES = ("sex", "age", "height", "weight")


def _mixed_section(sr, subject, task):
    """Two mixed fits at d = 2: the task model's variance components, and the covariates' tests.

    Returns a dict: ``groups``, ``formula`` (task model), ``components``
    (DataFrame of variances and shares), ``test_formula``, ``tests`` (the
    Wald table, rows labelled by column name) and ``notes``; ``error`` if
    the model cannot be fitted to these data.
    """
    trials = sr.trials
    one_task = trials[task].nunique() < 2
    fixed = "~ 1" if one_task else f"~ C({quote_name(task)})"
    labels = {} if one_task else {f"C({quote_name(task)})": f"C({task})"}
    covs = [c for c in MIXED_COVARIATES if c in trials.columns]
    labels.update({quote_name(c): c for c in covs})
    out = {"formula": "~ 1" if one_task else f"~ C({task})", "notes": [], "covariates": covs}

    def fit(formula, groups):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            res = MixedBezierRegression.from_formula(formula, sr, groups=groups, degree=2).fit()
        for w in caught:
            note = f"{formula}: {type(w.message).__name__}: {_one_line(w.message)}"
            if note not in out["notes"]:
                out["notes"].append(note)
        return res

    errors = []
    for groups in ([subject, f"{subject}:{task}"], [subject]):
        try:
            res = fit(fixed, groups)
            break
        except (ValueError, NotImplementedError, np.linalg.LinAlgError) as err:
            errors.append(_one_line(err))
    else:
        out["error"] = "; ".join(errors)
        return out
    out["groups"] = groups
    out["components"] = res.variance_components
    out["boundary"] = [g for g, b in res.boundary.items() if b]
    if covs:
        formula = " + ".join([fixed] + [quote_name(c) for c in covs])
        out["test_formula"] = " + ".join([out["formula"]] + covs)
        try:
            tab = fit(formula, groups).wald_test_terms().table
            out["tests"] = tab.rename(index=lambda t: labels.get(t, t))
        except (ValueError, np.linalg.LinAlgError) as err:
            out["tests_error"] = _one_line(err)
    return out


def _cv_label(c):
    if isinstance(c, int):
        return f"{c}-fold CV"
    return CV_LABELS.get(c, f"leave one {c} out")


def _one_line(err):
    text = " ".join(str(err).split())
    return text or type(err).__name__


def tilt(P1):
    """The degree-2 control point read as a rotation at mid-time.

    Parameters
    ----------
    P1 : array_like, shape (3,)
        The control point (a rotation vector, radians).

    Returns
    -------
    angle : float
        ``|P1| / 2``, radians: how far the mid-time orientation is turned from
        the slerp.
    axis : ndarray, shape (3,)
        ``P1 / |P1|`` (zeros when ``P1 = 0``).

    Examples
    --------
    >>> angle, axis = tilt([0.0, -0.4, 0.3])
    >>> round(angle, 12), axis.tolist()
    (0.25, [0.0, -0.8, 0.6])
    """
    P1 = np.asarray(P1, dtype=float)
    r = float(np.linalg.norm(P1))
    return r / 2.0, (P1 / r if r > 0 else np.zeros(3))


class Report(Display):
    """Everything ``orientreg report`` prints, and the figures it can draw.

    Made by :func:`run_report`; attributes hold the computed objects, so a
    notebook can use them directly.

    Attributes
    ----------
    table : ErrorTable
        The in-sample Table 1.
    cv_tables : dict
        ``{scheme: ErrorTable}`` cross-validated by each scheme.
    manova : dict
        ``{term: DataFrame}`` of MANOVA statistics (Wilks, Pillai,
        Hotelling-Lawley, Roy) for the subject and task terms.
    mixed : dict or None
        The mixed-model section (see :func:`run_report`): ``groups``,
        ``formula``, ``components`` (variance components DataFrame),
        ``test_formula``, ``tests`` (Wald table, rows labelled by column),
        ``notes``; ``error`` when the model cannot be fitted.
    choice : orientreg.diagnostics.ModelChoice
        The preferred model by the one-standard-error rule, with the
        candidates' errors and standard errors.
    preferred : BezierRegressionResults
        The preferred model, fitted.
    null : BezierRegressionResults
        The null model ``~ 1`` at degree 2 (the paper's choice).
    residuals : SlerpResiduals
        Empirical-speed slerp residuals.
    trajectories : TrajectorySet
    P1, tilt_angle, tilt_axis
        The null model's control point and its reading as a rotation.
    notes : list of str
        Notes gathered during the analysis (warnings, schemes that could not
        run), printed in the Notes section and, by the CLI, on stderr.
    units : {"rad", "deg"}
        Units of the error figures shown.
    description, frame_note
        Sentences describing the data and the axes of its frame (None: not
        described).

    Examples
    --------
    Three subjects of the synthetic study, in sample only:

    >>> from orientreg.datasets import grasp
    >>> data = grasp.load()
    >>> trials = data.trials[data.trials["subject"].isin(["S01", "S02", "S03"])]
    >>> frame = data.trajectories[data.trajectories["trial"].isin(trials["trial"])]
    >>> rep = run_report(frame, trials, degrees=(2,), n_points=20, cv=())
    >>> rep.error_frame().loc["Null", ("in sample", "d = 2")]
    '0.290'
    >>> rep.choice.line, rep.choice.criterion
    ('Preferred model: ~ C(task) at d = 2', 'in sample')
    >>> rep.render("markdown").splitlines()[0]
    '# orientreg report: orientation trajectories (Faraway & Choe, 2009)'
    >>> round(rep.tilt_angle, 3)  # |P1| / 2, radians
    0.246
    """

    def __init__(self, table, cv_tables, manova, manova_formula, manova_error, null,
                 residuals, trajectories, subject, task, degrees, n_points, source,
                 mixed=None, choice=None, preferred=None, embedded=False):
        if choice is None:
            choice = (next(iter(cv_tables.values()), table)).preferred_model(
                rows=["Null", "Task Predictor"])
        self.choice = choice
        self.preferred = null if preferred is None else preferred
        self.embedded = bool(embedded)
        self.notes, self.units, self.description = [], "rad", []
        self.frame_note = ARM_AXES if embedded else None
        self.table = table
        self.cv_tables = dict(cv_tables)
        self.manova = dict(manova)
        self.manova_formula = manova_formula
        self.manova_error = manova_error
        self.null = null
        self.residuals = residuals
        self.trajectories = trajectories
        self.subject = subject
        self.task = task
        self.degrees = tuple(degrees)
        self.n_points = n_points
        self.source = source
        self.mixed = mixed
        self.P1 = np.asarray(null.params.iloc[0].to_numpy(dtype=float)[:3])
        self.tilt_angle, self.tilt_axis = tilt(self.P1)

    # -- pieces ---------------------------------------------------------------
    def error_frame(self):
        """Table 1 with the cross-validated figures beside the in-sample ones.

        Returns
        -------
        pandas.DataFrame
            Columns ``("in sample", "Error")``, ``("in sample", "d = 2")``, ...
            then the same for each cross-validation scheme, in the report's
            :attr:`units` (radians, or degrees); empty strings where a cell
            does not apply, ``"n/a"`` where a model row cannot be predicted
            out of sample.
        """
        scale, spec = (1.0, "{:.3f}") if self.units == "rad" else (180.0 / np.pi, "{:.2f}")
        fmt = lambda x: format_or_blank(x * scale, spec)  # noqa: E731
        frame = self.table.in_sample
        model_rows = self.table.model_rows
        parts = {"in sample": frame.map(fmt)}
        for c, tab in self.cv_tables.items():
            cvf = tab.cv_frame
            txt = cvf.map(fmt)
            has = np.isfinite(frame.to_numpy(dtype=float))
            miss = ~np.isfinite(cvf.to_numpy(dtype=float))
            na = has & miss & frame.index.isin(model_rows)[:, None]
            txt = txt.mask(na, "n/a")
            parts[_cv_label(c)] = txt
        return pd.concat(parts, axis=1)

    @property
    def _unit_word(self):
        return "radians" if self.units == "rad" else "degrees"

    def _error_tables(self):
        ef = self.error_frame()
        tables = []
        groups = list(dict.fromkeys(ef.columns.get_level_values(0)))
        # in sample beside the first CV scheme, further schemes in their own tables
        first = groups[:2]
        sub = ef.loc[:, ef.columns.get_level_values(0).isin(first)]
        sub.columns = [c if g == "in sample" else f"{c} CV" for g, c in sub.columns]
        title = (f"Table 1: median of maximum prediction errors ({self._unit_word})"
                 + (f"; CV = {first[1]}" if len(first) > 1 else ""))
        tables.append(Table(sub, title, "Model"))
        for g in groups[2:]:
            s = ef[g]
            s = s[(s != "").any(axis=1)]  # the model rows
            tables.append(Table(s, f"Table 1, out of sample: {g}", "Model"))
        return tables

    def _legends(self):
        """One sentence per Table 1 row: what is predicted from what, in or out of sample."""
        u = self._unit_word
        sub, task = self.subject, self.task
        cv = " and ".join(_cv_label(c) for c in self.cv_tables)
        out_of = (f" In the CV columns ({cv}) each held-out trial is predicted from the other "
                  "folds only." if cv else "")
        legend = {
            "Within Subject": f"each trial of a ({sub}, {task}) cell holding exactly two trials "
                              "against the mean curve of that pair (in sample; replicate "
                              "variation).",
            "Between Subject": f"each trial against the mean residual curve of its {task}, the "
                               f"median taken within each {task} and then over the {task}s (in "
                               "sample).",
            "Slerp - Empirical": "each trial against the slerp of its own end orientations at its "
                                 "own speed profile (the residual curve's distance from zero).",
            "Slerp - Average": "each trial against the slerp of its end orientations placed at the "
                               "average speed profile of all trials.",
            "Approximation": "each residual curve against its own least-squares Bezier fit of "
                             "degree d (a fit, not a prediction: in sample).",
            "Null": "each trial predicted by the Bezier control points averaged over all trials "
                    "(the model ~ 1) at degree d.",
            "Null Average": "each trial predicted by the mean residual curve of all trials.",
            "Subject Predictor": f"each trial predicted by the control points averaged over its "
                                 f"{sub}'s trials (~ C({sub})): cannot be predicted for a held-out "
                                 f"{sub}.",
            "Task Predictor": f"each trial predicted by the control points averaged over its "
                              f"{task}'s trials (~ C({task})).",
        }
        lines = [f"Each figure is the median over trials of the maximum over time of the "
                 f"tangent-space distance between a trial's residual curve and its prediction, "
                 f"in {u} of rotation.{out_of}"]
        for row in self.table.in_sample.index:
            text = legend.get(row)
            if text is None and row in self.table.formulas:
                text = (f"each trial predicted by the least-squares fit of {row}'s formula "
                        f"{self.table.formulas[row]} to the control points at degree d.")
            if text is not None:
                lines.append(f"{row}: {text}")
        return lines

    def _monotone_notes(self):
        """Notes on rows whose figures rise with the degree, and why that can happen."""
        out = []
        cols = [c for c in self.table.in_sample.columns if str(c).startswith("d = ")]
        if len(cols) < 2:
            return out

        def rising(frame):
            v = frame[cols].to_numpy(dtype=float)
            up = np.nanmax(np.where(np.isfinite(v[:, 1:]) & np.isfinite(v[:, :-1]),
                                    v[:, 1:] - v[:, :-1], -np.inf), axis=1) > 0
            return [r for r, flag in zip(frame.index, up) if flag]

        ins = rising(self.table.in_sample)
        if ins:
            out.append(f"{', '.join(ins)}: the in-sample figure rises with the degree somewhere. "
                       "A higher degree lowers each curve's least-squares (RMS) error, not its "
                       "maximum over time, and the table takes a median over curves of those "
                       "maxima, so it need not fall.")
        for c, tab in self.cv_tables.items():
            r = rising(tab.cv_frame.loc[tab.model_rows])
            if r:
                out.append(f"{', '.join(r)}: the {_cv_label(c)} figure rises with the degree "
                           "somewhere: out of sample, more control points add estimation noise "
                           "to the prediction as well as shape.")
        return out

    def _manova_tables(self):
        out = []
        for term, df in self.manova.items():
            f = pd.DataFrame({
                "Value": df["Value"].map(lambda x: f"{float(x):.4f}"),
                "Num DF": df["Num DF"].map(lambda x: f"{float(x):.0f}"),
                "Den DF": df["Den DF"].map(lambda x: f"{float(x):.1f}"),
                "F Value": df["F Value"].map(lambda x: f"{float(x):.3f}"),
                "Pr > F": df["Pr > F"].map(lambda x: f"{float(x):.4g}"),
            }, index=df.index)
            out.append(Table(f, f"MANOVA, term {term}", "Statistic"))
        return out

    def _mixed_blocks(self):
        """The mixed-model section: variance decomposition and Wald tests."""
        m = self.mixed
        if m is None:
            return []
        blocks = [("h2", "Mixed model (d = 2): variance decomposition and person-level tests")]
        if "error" in m:
            return blocks + [("p", f"Mixed model not available: {m['error']}")]
        groups = m["groups"]
        level = {groups[0]: groups[0]}
        if len(groups) == 2:
            level[groups[1]] = f"{self.subject} x {self.task}"
        level["residual"] = "replicate (residual)"
        comp = m["components"]
        sd = np.sqrt(comp["variance"])
        share = comp["share"]
        frame = pd.DataFrame({level[c]: [f"{sd.loc[i, c]:.3f} ({share.loc[i, c]:.0%})"
                                         for i in sd.index] for c in sd.columns}, index=sd.index)
        blocks.append(("p", f"MixedBezierRegression {m['formula']}, groups {', '.join(groups)}, "
                            "REML: standard deviation of each coordinate of the control point at "
                            "each level (share of its variance)."))
        blocks.append(("table", Table(frame, "Variance components: sd (share)", "Coordinate")))
        if m.get("boundary"):
            blocks.append(("p", "Singular covariance (on the boundary): "
                                + ", ".join(m["boundary"]) + "."))
        if "tests" in m:
            t = m["tests"]
            t = t.loc[[r for r in t.index if r != "Intercept"]]
            f = pd.DataFrame({
                "F": t["statistic"].map(lambda x: format_or_blank(float(x))),
                "Num DF": t["df_constraint"].map(lambda x: f"{float(x):.0f}"),
                "Den DF": t["df_denom"].map(lambda x: f"{float(x):g}"),
                "Pr > F": t["pvalue"].map(lambda x: format_or_blank(float(x), "{:.4g}")),
                "level": t["level"].astype(str),
                "method": (t["method"] if "method" in t else pd.Series("GLS", index=t.index)).astype(str),
            }, index=t.index)
            blocks.append(("p", f"Wald tests of {m['test_formula']} (same groups): each term "
                                "adjusted for the others; F with containment degrees of freedom "
                                "of the level the term varies at, so a person-level covariate has "
                                "about n_subjects - k denominator df, not n_trials - k."))
            blocks.append(("table", Table(f, "Mixed-model Wald tests of terms", "Term")))
            other = f.index[f["method"] != "GLS"].tolist()
            if other:
                blocks.append(("p", f"method: {', '.join(map(str, other))} tested by "
                                    f"{f.loc[other[0], 'method']}, the Hotelling regression of "
                                    f"the person means on the person-level columns: the "
                                    f"{self.subject} covariance is on the boundary, and the GLS "
                                    "test would inherit its truncation (conservative)."))
            if t["pvalue"].isna().any():
                blocks.append(("p", "A blank p-value: too few units at the term's level for "
                                    "the F approximation (Den DF <= 0)."))
        elif "tests_error" in m:
            blocks.append(("p", f"Wald tests not available: {m['tests_error']}"))
        else:
            blocks.append(("p", "No person-level covariates (" + ", ".join(MIXED_COVARIATES)
                                + ") in the trial table: no Wald tests."))
        return blocks

    def _counts_line(self):
        c = self.table.counts
        parts = [f"{v} {k}" for k, v in c.items()] if len(c) else [f"{len(self.residuals)} trials"]
        return ", ".join(parts)

    def tilts(self):
        """The tilt reading of the preferred model's control point, or None.

        At ``d = 2`` the single control point ``P1`` turns the slerp at
        mid-time by ``expmap(P1 / 2)``: a tilt of ``|P1| / 2`` about
        ``P1 / |P1|``.  One row for the null model, one per task for the task
        model; None for any other preferred model (its control point varies
        with covariates) or degree (several control points).

        Returns
        -------
        pandas.DataFrame or None
            Columns ``x, y, z`` (P1, radians), ``angle`` (radians) and
            ``ax, ay, az`` (the unit axis).
        """
        ch = self.choice
        if ch.degree != 2 or ch.row not in ("Null", "Task Predictor"):
            return None
        if ch.row == "Null":
            P = self.preferred.params.iloc[:1].to_numpy(dtype=float)[:, :3]
            index = pd.Index(["all trials"])
        else:
            levels = sorted(self.residuals.trials[self.task].unique(), key=str)
            exog = pd.DataFrame({self.task: levels})
            P = self.preferred.predict(exog)[:, 0, :]
            index = pd.Index([str(x) for x in levels], name=self.task)
        r = np.linalg.norm(P, axis=1)
        axis = np.divide(P, r[:, None], out=np.zeros_like(P), where=r[:, None] > 0)
        return pd.DataFrame(np.column_stack([P, r / 2, axis]), index=index,
                            columns=["x", "y", "z", "angle", "ax", "ay", "az"])

    def _tilt_blocks(self):
        ch = self.choice
        tab = self.tilts()
        frame = []  # the frame's axes are described with the data
        if tab is None:
            why = ("several control points (d > 2)" if ch.degree != 2 else
                   "a control point that varies with the model's covariates")
            return [("p", f"Tilt reading: not printed; it reads the single control point of the "
                          f"null or task model at d = 2, and {ch.formula} at d = {ch.degree} "
                          f"has {why}.")]
        if len(tab) == 1:
            row = tab.iloc[0]
            P1 = ", ".join(f"{x:+.3f}" for x in row[["x", "y", "z"]])
            ax = np.asarray(row[["ax", "ay", "az"]], dtype=float)
            axs = ", ".join(f"{x:+.3f}" for x in ax)
            return [
                ("p", f"Control point P1 = ({P1}) rad (x, y, z)."),
                ("p", f"At mid-time the predicted trajectory is the slerp turned by expmap(P1/2): "
                      f"a tilt of {row['angle']:.3f} rad ({np.degrees(row['angle']):.1f} degrees) "
                      f"about the axis ({axs}){_main_axis(ax)}."),
            ] + frame
        f = pd.DataFrame({
            "P1 (x, y, z), rad": [", ".join(f"{x:+.3f}" for x in r) for r in
                                  tab[["x", "y", "z"]].to_numpy()],
            "tilt, rad": [f"{a:.3f}" for a in tab["angle"]],
            "tilt, deg": [f"{np.degrees(a):.1f}" for a in tab["angle"]],
            "axis": [", ".join(f"{x:+.3f}" for x in r) + _main_axis(r)
                     for r in tab[["ax", "ay", "az"]].to_numpy()],
        }, index=tab.index)
        return [("p", f"Per {self.task}: the task model's control point P1; at mid-time the "
                      "predicted trajectory is the slerp turned by expmap(P1/2), a tilt of "
                      "|P1|/2 about P1/|P1|."),
                ("table", Table(f, f"Tilt at mid-time by {self.task}", self.task))] + frame

    def _preferred_blocks(self):
        ch = self.choice
        blocks = [("h2", "Preferred model"), ("p", ch.line), ("p", ch.rule)]
        sc, spec = (1.0, "{:.3f}") if self.units == "rad" else (180.0 / np.pi, "{:.2f}")
        fmt = lambda x: spec.format(x * sc)  # noqa: E731

        def name(r):
            return f"{r['formula']} at d = {int(r['degree'])}"

        b = ch.best
        line = f"Best row: {name(b)}, {fmt(b['error'])} {self.units}"
        if ch.runner_up is not None:
            r = ch.runner_up
            line += (f"; runner-up: {name(r)}, {fmt(r['error'])} {self.units}; difference "
                     f"{fmt(ch.diff)} {self.units} (standard error {fmt(ch.se)}).")
        else:
            line += "; the only candidate."
        blocks.append(("p", line))
        if (ch.formula, ch.degree) != (b["formula"], int(b["degree"])):
            c = ch.candidates
            se = c.loc[c["row"].eq(ch.row) & c["degree"].eq(ch.degree), "se"].iloc[0]
            blocks.append(("p", f"{ch.formula} at d = {ch.degree} is within one standard error "
                                f"of the best ({fmt(ch.error - b['error'])} {self.units} above it, "
                                f"standard error {fmt(se)}) and simpler, so the rule takes it."))
        if ch.criterion == "in sample":
            blocks.append(("p", "Chosen on the in-sample figures: no cross-validation ran, so the "
                                "figures favour the larger model (see the notes; --cv)."))
        if self.embedded:
            blocks.append(("p", "The paper (Faraway & Choe 2009, section 4) preferred the null "
                                "model at d = 2, for its simplicity and its stable extrapolation "
                                "to tasks outside the design; on these data the rule picks "
                                f"{ch.formula} at d = {ch.degree}."))
        blocks.append(("summary", _relabel_summary(self.preferred.summary(), self._labels())))
        blocks.extend(self._tilt_blocks())
        return blocks

    def _labels(self):
        """Quoted column names as patsy sees them -> as written (``Q("a b")`` -> ``a b``)."""
        out = {}
        for c in (self.subject, self.task):
            q = _formula_name(str(c))
            if q != str(c):
                out[q] = str(c)
        return out

    def _add_note(self, note):
        note = " ".join(str(note).split())
        if note and note not in self.notes:
            self.notes.append(note)

    # -- rendering -------------------------------------------------------------
    def render(self, fmt="text", figures=()):
        """The report as a string.

        Parameters
        ----------
        fmt : {"text", "markdown", "latex", "html"}
            Text for a terminal; Markdown; a LaTeX fragment to paste into a
            document (tables need ``\\usepackage{booktabs}``, figures
            ``graphicx``); a standalone HTML page.
        figures : sequence of str, optional
            Image files (as :meth:`figures` returns them, relative to where the
            report will be read) to show in a last section: listed in text,
            embedded in the other formats; or, for ``"html"`` only, the
            ``(data URI, name)`` pairs of :meth:`embedded_figures`, which make
            the page self-contained (readable offline, one file).

        Returns
        -------
        str
        """
        if fmt not in FORMATS:
            raise ValueError(f"format must be one of {', '.join(FORMATS)}; got {fmt!r}")
        if fmt != "html" and any(isinstance(f, tuple) for f in figures):
            raise ValueError("embedded (data URI) figures need the html format")
        blocks = [("h1", "orientreg report: orientation trajectories (Faraway & Choe, 2009)")]
        blocks.append(("p", f"Data: {self.source}. {self._counts_line()}; "
                            f"{self.n_points} grid points; slerp at the empirical speed."))
        blocks.extend(("p", line) for line in self.description)
        blocks.append(("p", f"Axes of the {self.frame_note}." if self.frame_note else
                            "Axes (x, y, z): those of the frame the input quaternions are "
                            "expressed in (not described; --frame-note describes them)."))
        blocks.append(("h2", "Table 1: prediction errors"))
        blocks.extend(("table", t) for t in self._error_tables())
        blocks.extend(("p", line) for line in self._legends())
        notes = list(dict.fromkeys(
            list(self.table.notes) + [n for t in self.cv_tables.values() for n in t.notes]))
        for n in notes + self._monotone_notes():
            blocks.append(("p", f"Note: {n}"))
        blocks.append(("h2", f"MANOVA: {self.manova_formula}, degree-2 control points"))
        if self.manova_error:
            blocks.append(("p", f"MANOVA not available: {self.manova_error}"))
        blocks.extend(("table", t) for t in self._manova_tables())
        blocks.extend(self._mixed_blocks())
        blocks.extend(self._preferred_blocks())
        if self.notes:
            blocks.append(("h2", "Notes"))
            blocks.extend(("p", f"note: {n}") for n in self.notes)
        if figures:
            blocks.append(("h2", "Figures"))
            blocks.extend(("figure", f if isinstance(f, tuple) else str(f)) for f in figures)
        return render(blocks, fmt)

    def _text(self):
        return self.render("text")

    def _html(self):
        return self.render("html").split("<body>", 1)[-1].split("</body>", 1)[0]

    # -- figures ---------------------------------------------------------------
    def figures(self, outdir, dpi=110):
        """Draw the report's figures into ``outdir`` as PNG files.

        Returns
        -------
        list of str
            The files written: residual curves of the most-repeated task
            (the paper's Fig. 5) and of one subject's trials to one pod
            (Fig. 6), speed profiles with their Beta fits, degree-2 control
            points by block, and the preferred model's prediction for that
            task with its simulation bands (see :attr:`FIGURES`).
        """

        plt = plotting.import_pyplot()  # the ImportError naming the plot extra, before any work
        os.makedirs(outdir, exist_ok=True)
        written = []

        def save(fig, name):
            path = os.path.join(outdir, name)
            fig.savefig(path, dpi=dpi)
            plt.close(fig)
            written.append(path)

        for name, fig in self.figure_set():
            save(fig, name)
        return written

    def embedded_figures(self, dpi=110):
        """The report's figures as ``data:`` URIs, for a self-contained HTML page.

        Returns
        -------
        list of (str, str)
            ``(src, name)``: a base64 PNG ``data:image/png;base64,...`` URI and
            the file name :meth:`figures` would use; pass the list as
            ``render("html", figures=...)``.
        """
        import base64
        import io as _bytes


        plt = plotting.import_pyplot()
        out = []
        for name, fig in self.figure_set():
            buf = _bytes.BytesIO()
            fig.savefig(buf, format="png", dpi=dpi)
            plt.close(fig)
            out.append(("data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii"),
                        name))
        return out

    #: The report's figures: file stem and the method drawing it.
    FIGURES = (
        ("fig5_residuals_task", "figure_residuals_task"),
        ("fig6_residuals_subject", "figure_residuals_subject"),
        ("speed_profiles", "figure_speed_profiles"),
        ("control_points", "figure_control_points"),
        ("prediction_preferred", "figure_prediction"),
    )

    def figure_set(self):
        """Yield ``(file name, Figure)`` for each figure of the report."""
        for stem, method in self.FIGURES:
            fig = getattr(self, method)()
            if fig is not None:
                yield f"{stem}.png", fig

    def _task_mask(self):
        trials = self.residuals.trials
        task0 = trials[self.task].value_counts(sort=True).index[0]
        return (trials[self.task] == task0).to_numpy(), task0

    def figure_residuals_task(self):
        """Residual curves of every trial of the most-repeated task (the paper's Fig. 5)."""

        sel, task0 = self._task_mask()
        return plotting.plot_residuals(
            self.residuals.tangent[sel],
            title=f"Slerp residuals of the {int(sel.sum())} trials of {self.task} {task0}")

    def figure_residuals_subject(self):
        """Residual curves of one subject's trials to one pod (the paper's Fig. 6).

        The subject with most trials; with a ``pod`` column, its most-visited
        pod, else all its trials.
        """

        trials = self.residuals.trials
        subj0 = trials[self.subject].value_counts(sort=True).index[0]
        sel = (trials[self.subject] == subj0).to_numpy().copy()
        what = f"{self.subject} {subj0}"
        if "pod" in trials.columns:
            pod0 = trials.loc[sel, "pod"].value_counts(sort=True).index[0]
            sel = sel & (trials["pod"] == pod0).to_numpy()
            what += f", pod {pod0}"
        return plotting.plot_residuals(
            self.residuals.tangent[sel],
            title=f"Slerp residuals of the {int(sel.sum())} trials of {what}")

    def figure_speed_profiles(self, n=60):
        """Speed profiles of ``n`` trials spread over the data, with their Beta fits."""

        sr, trials = self.residuals, self.residuals.trials
        if sr.alpha is None:
            return None
        k = min(len(sr), n)
        idx = np.unique(np.linspace(0, len(sr) - 1, k).astype(int))
        beta = None
        if {"beta_a", "beta_b"} <= set(trials.columns):
            beta = (trials["beta_a"].to_numpy(float)[idx], trials["beta_b"].to_numpy(float)[idx])
        return plotting.plot_speed_profiles(
            sr.alpha[idx], t=sr.t, beta=beta,
            title=f"Speed profiles of {len(idx)} of {len(sr)} trials")

    def figure_control_points(self, by=None):
        """Degree-2 control points by ``by`` (default ``block`` if present, else the task)."""

        trials = self.residuals.trials
        by = by or ("block" if "block" in trials.columns else self.task)
        return plotting.plot_control_points(self.residuals, by=by, degree=2)

    def figure_prediction(self, n_sims=200, seed=0):
        """The preferred model's prediction for the endpoints of the most-repeated task.

        Start and end are the mean start and end orientations of that task's
        trials; the bands come from ``n_sims`` simulations, and the task's
        observed trials are drawn for comparison.
        """

        sel, task0 = self._task_mask()
        ts = self.trajectories
        off = np.asarray(ts.offsets)
        idx = np.flatnonzero(sel)
        q = np.asarray(ts.quat)
        obs = [oq.make_continuous(q[off[k]:off[k + 1]]) for k in idx]
        start = _mean_quat(np.stack([o[0] for o in obs]))
        end = _mean_quat(np.stack([o[-1] for o in obs]))
        exog = self.residuals.trials.iloc[idx[:1]]
        res, ch = self.preferred, self.choice
        mean = res.predict_trajectory(exog, start, end, n_frames=50)[0]
        sims = res.simulate(exog, start, end, n_sims=n_sims, seed=seed, n_frames=50)[:, 0]
        return plotting.plot_prediction(
            mean, sims, observed=obs,
            title=f"Preferred model {ch.formula} (d = {ch.degree}), endpoints of {self.task} "
                  f"{task0}: prediction, {n_sims} simulations, {len(obs)} observed trials")


def _relabel_summary(smry, labels):
    """A copy of a statsmodels Summary with each text ``old`` of ``labels`` shown as ``new``."""
    if not labels:
        return smry
    out = copy.deepcopy(smry)

    def sub(text):
        for old, new in labels.items():
            text = text.replace(old, new)
        return text

    for table in out.tables:
        if hasattr(table, "title") and isinstance(table.title, str):
            table.title = sub(table.title)
        for row in table:
            for cell in row:
                if isinstance(cell.data, str):
                    cell.data = sub(cell.data)
    return out


def _main_axis(axis):
    k = int(np.argmax(np.abs(axis)))
    v = axis[k]
    if not np.isfinite(v) or v == 0:
        return ""
    return f", mainly about {'+' if v > 0 else '-'}{'xyz'[k]}"


def _mean_quat(q):
    """Chordal mean of sign-aligned unit quaternions (n, 4)."""
    q = np.where((q @ q[0])[:, None] < 0, -q, q)
    m = q.sum(axis=0)
    return m / np.linalg.norm(m)
