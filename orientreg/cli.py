"""The ``orientreg`` command line.

``orientreg report`` runs the whole Table 1 analysis of Faraway & Choe (2009)
(on the embedded synthetic grasp study unless ``--data`` names a CSV file)
and prints the error table, the MANOVA tests and the preferred model; see
:mod:`orientreg.report`.  A bad file or column ends the command with a
one-line message on stderr and exit code 2.
"""

import argparse
import os
import sys
import warnings

from orientreg._ragged import QUAT_COLUMNS
from orientreg._version import __version__
from orientreg.formula import text_formula
from orientreg.io import GapWarning

EPILOG = """\
examples:
  orientreg report                                 # the synthetic grasp study
  orientreg report --format latex --out table1.tex
  orientreg report --data reaches.csv --trial id --quat q1 q2 q3 q0 --figures figs/
  orientreg report --format html --figures --out report.html   # one self-contained page
  orientreg report --c3d propulsion.c3d --parent ForearmR1 ForearmR2 ForearmR3 \
                   --child GloveR1 GloveR2 GloveR3              # cycles of a C3D recording
  orientreg report --c3d gait.c3d --parent r_thigh --child r_shank   # ROTATION segments
  orientreg report --sto imu_orientations.sto --parent pelvis_imu --child femur_r_imu \
                   --events swings.csv                           # trials: start,end rows
"""


MAX_POINTS = 10_000  # the paper uses 50; beyond this the curves are memory, not detail
MAX_DEGREE = 20


def _bounded_int(lo, hi):
    """An argparse type: an integer in ``[lo, hi]``, or a usage error saying so."""
    def parse(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"must be from {lo} to {hi}; got {value}")
        return value

    parse.__name__ = "integer"
    return parse


def build_parser():
    """The argument parser of the ``orientreg`` command.

    Returns
    -------
    argparse.ArgumentParser

    Examples
    --------
    >>> args = build_parser().parse_args(["report", "--format", "latex"])
    >>> args.command, args.format, args.degrees
    ('report', 'latex', [2, 3, 4])
    """
    parser = argparse.ArgumentParser(
        prog="orientreg",
        description=(
            "Statistical modelling of orientation trajectories (Faraway & Choe, 2009):\n"
            "slerp residuals, Bezier control points and their regression on subject\n"
            "and task factors."
        ),
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"orientreg {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    rep = sub.add_parser(
        "report",
        help="run the paper's Table 1 analysis and print the tables",
        description=(
            "Run the paper's whole analysis: the Table 1 error table (in sample and "
            "cross-validated), MANOVA tests of the subject and task terms, and the "
            "preferred model, chosen from the data by a stated rule (the simplest of the "
            "null and task models at each degree within one standard error of the lowest "
            "cross-validated error), its control point read as a tilt. "
            "Without --data it uses the embedded synthetic grasp study."
        ),
    )
    src = rep.add_argument_group("data")
    src.add_argument("--data", metavar="FILE.csv",
                     help="trajectories in the long layout, one row per frame; trial-level "
                          "columns (subject, task, ...) constant within a trial")
    src.add_argument("--c3d", metavar="FILE.c3d",
                     help="instead of --data: a C3D recording, one trial per cycle (or per "
                          "--events row) of the orientation of the --child in the --parent: "
                          "three markers each (rigid clusters) or one ROTATION segment each; "
                          "needs orientreg[c3d]")
    src.add_argument("--sto", metavar="FILE.sto",
                     help="instead of --data: an OpenSim quaternion .sto file (OpenSense "
                          "orientations), the --child body in the --parent body's frame, one "
                          "trial per cycle (or per --events row)")
    src.add_argument("--parent", nargs="+", metavar="NAME",
                     help="with --c3d or --sto: the parent body (a .sto column, a ROTATION "
                          "segment) or three parent-cluster markers")
    src.add_argument("--child", nargs="+", metavar="NAME",
                     help="with --c3d or --sto: the child body, segment or three markers")
    cut = rep.add_argument_group(
        "trials from a recording (--c3d, --sto)",
        "Cycles are cut automatically at the extremes of the angle from a reference "
        "orientation (orientreg.cycles.segment_cycles), or given by --events.")
    cut.add_argument("--cut", choices=["minima", "maxima", "both"], default=None,
                     help="cycle boundaries at the angle's minima (default), maxima, or both "
                          "(half cycles)")
    cut.add_argument("--prominence", type=float, metavar="RAD",
                     help="minimum prominence of a cut, radians (default: half the angle's "
                          "5-95%% range)")
    cut.add_argument("--min-period", type=float, metavar="S",
                     help="minimum cycle duration, seconds (default: none)")
    cut.add_argument("--max-period", type=float, metavar="S",
                     help="drop cycles longer than S seconds (default: none)")
    cut.add_argument("--reference", choices=["extreme", "first"], default=None,
                     help="reference orientation of the angle: the extreme one (default) or the "
                          "first frame's")
    cut.add_argument("--events", metavar="FILE.csv",
                     help="explicit trials instead of cutting: one row per trial, columns "
                          "start,end (seconds on the recording's clock) and optional "
                          "trial-level columns (subject, task, ...)")
    src.add_argument("--scheduler", metavar="NAME",
                     help="for parquet --data (a .parquet file or a directory; needs "
                          "orientreg[dask]): synchronous, processes, or a scheduler address")
    src.add_argument("--trial", default="trial",
                     help="trial id column (default: trial); the trial, subject and task "
                          "columns are labels, read as text exactly as written (NA, None "
                          "or null are names, not missing values; only an empty cell is "
                          "missing); trial ids that are all integers sort as numbers")
    src.add_argument("--time", default="time", help="time column, in seconds (default: time)")
    src.add_argument("--quat", nargs=4, default=list(QUAT_COLUMNS),
                     metavar=("X", "Y", "Z", "W"),
                     help="quaternion columns, scalar last (default: qx qy qz qw)")
    src.add_argument("--subject", default="subject", help="subject column (default: subject)")
    src.add_argument("--task", default="task", help="task column (default: task)")
    ana = rep.add_argument_group("analysis")
    ana.add_argument("--degrees", nargs="+", type=_bounded_int(1, MAX_DEGREE), default=[2, 3, 4],
                     metavar="D",
                     help=f"Bezier degrees of the error table, 1 to {MAX_DEGREE} (default: 2 3 4)")
    ana.add_argument("--n-points", type=_bounded_int(3, MAX_POINTS), default=50, metavar="N",
                     help=f"grid points of the residual curves, 3 to {MAX_POINTS} (default: 50)")
    ana.add_argument("--cv", nargs="*", default=["subject"], metavar="SCHEME",
                     help="cross-validation beside the in-sample figures: subject, task, "
                          "another trial column, or a number of folds; none for in-sample "
                          "only (default: subject)")
    ana.add_argument("--predicted-speed", choices=["average", "model"], default=None,
                     help="add end-to-end rows: each model prediction placed at a predicted "
                          "speed profile (the average one, or a speed model's), labelled")
    ana.add_argument("--speed-model", default=None, metavar="FORMULA",
                     help="speed-model formula for --predicted-speed model (default: ~ 1); "
                          "its terms may only be columns, C(column), Q(\"name\") and "
                          "np.log, np.exp, np.sqrt, center or standardize of a column")
    ana.add_argument("--units", choices=["rad", "deg"], default="rad",
                     help="units of the error figures: radians (default, as the paper) or degrees")
    out = rep.add_argument_group("output")
    out.add_argument("--format", choices=["text", "markdown", "latex", "html"], default="text",
                     help="output format (default: text)")
    out.add_argument("--out", metavar="FILE", help="write the report to FILE instead of stdout")
    out.add_argument("--figures", metavar="DIR", nargs="?", const="",
                     help="also draw the figures: as PNG files in DIR; with --format html they "
                          "are also embedded in the page (base64 PNG), so that --format html "
                          "--figures without DIR writes one self-contained file")
    out.add_argument("--frame-note", metavar="TEXT",
                     help="what the axes of the quaternions' frame are (e.g. \"pelvis frame: x "
                          "forward, y up, z right\"), printed with the tilt reading; by default "
                          "only the embedded grasp study names its (arm) frame")
    out.add_argument("--quiet", action="store_true",
                     help="no progress messages or notes on stderr (the notes stay in the "
                          "report's Notes section)")
    return parser


def _fail(message):
    text = " ".join(str(message).split())
    notes = _notes(_WARNINGS[-1]) if _WARNINGS else []
    if notes:
        text += f" (after the warning{'s' if len(notes) > 1 else ''}: {'; '.join(notes)})"
    print(f"orientreg report: error: {text}", file=sys.stderr)
    return 2


def _is_parquet(data):
    return data is not None and (str(data).lower().endswith((".parquet", ".pq"))
                                 or os.path.isdir(data))


def _report_dask(args, cv):
    """``report --data`` on parquet: the Table 1 on dask (orientreg.dask.report_tables)."""
    try:
        from orientreg import dask as odk

        text = odk.report_tables(args.data, args.trial, args.time, args.quat, args.subject,
                                 args.task, args.degrees, args.n_points, cv, args.format,
                                 args.scheduler)
        if args.out:
            with open(args.out, "w", encoding="utf-8") as fh:
                fh.write(text)
        else:
            sys.stdout.write(text)
    except ImportError as err:
        return _fail(err)
    except OSError as err:
        return _fail(f"cannot read {args.data} or write the report: {err.strerror or err}")
    except (ValueError, KeyError) as err:
        return _fail(err)
    return 0


#: Files that --data cannot read, and the option that reads them.
_OTHER_INPUTS = {".sto": "--sto FILE.sto --parent BODY --child BODY",
                 ".c3d": "--c3d FILE.c3d --parent ... --child ..."}
_CUT_FLAGS = ("cut", "prominence", "min_period", "max_period", "reference")


def _recording(args):
    return [o for o in ("c3d", "sto") if getattr(args, o) is not None]


def _on_dask(args):
    """True where the report runs on dask (parquet --data, or --scheduler)."""
    return args.data is not None and (args.scheduler is not None or _is_parquet(args.data))


def _flags(names):
    return ", ".join("--" + o.replace("_", "-") for o in names)


def _recording_options(args):
    return [o for o in ("parent", "child", "events") + _CUT_FLAGS if getattr(args, o) is not None]


def _positive(value):
    return value is None or (value > 0 and value < float("inf"))


#: The one table of option rules: ``(broken, message)``, functions of the parsed
#: arguments, checked in this order (a rule may assume the ones above it hold).
#: The first broken rule is the error, in one line naming the option.
_OPTION_RULES = [
    (lambda a: a.data is not None and os.path.splitext(str(a.data))[1].lower() in _OTHER_INPUTS,
     lambda a: f"--data reads a CSV file in the long layout; for {a.data} use "
               f"{_OTHER_INPUTS[os.path.splitext(str(a.data))[1].lower()]}"),
    (lambda a: a.speed_model is not None and a.predicted_speed != "model",
     lambda a: "--speed-model is used with --predicted-speed model only"),
    (lambda a: a.scheduler is not None and _recording(a),
     lambda a: "--scheduler is for parquet --data; --c3d and --sto are read in memory"),
    (lambda a: a.predicted_speed is not None and not _recording(a)
     and (a.scheduler is not None or _is_parquet(a.data)),
     lambda a: "--predicted-speed needs the in-memory path (CSV --data, --c3d or --sto); the "
               "parquet path on dask reports the error table and MANOVA tests only"),
    (lambda a: len(_recording(a)) > 1,
     lambda a: "give one recording: --c3d or --sto, not both"),
    (lambda a: _recording(a) and a.data is not None,
     lambda a: f"--{_recording(a)[0]} replaces --data: give one of them"),
    (lambda a: _recording_options(a) and not _recording(a),
     lambda a: f"{_flags(_recording_options(a))} apply to a recording: give --c3d or --sto"),
    (lambda a: _recording(a) and not (a.parent and a.child),
     lambda a: f"--{_recording(a)[0]} needs --parent and --child "
               + ("(one body name each (columns of the file))" if a.sto is not None else
                  "(three markers each, or one ROTATION segment each)")),
    *[(lambda a, o=o: not _positive(getattr(a, o)),
       lambda a, o=o: f"{_flags([o])} must be a positive number; got {getattr(a, o)}")
      for o in ("prominence", "min_period", "max_period")],
    (lambda a: a.scheduler is not None and not _is_parquet(a.data),
     lambda a: "--scheduler needs parquet --data (a file or a directory); got "
               + ("no --data" if a.data is None else str(a.data))),
    (lambda a: a.figures is not None and _on_dask(a),
     lambda a: "--figures needs the in-memory path (a CSV --data, --c3d or --sto)"),
    (lambda a: a.figures == "" and a.format != "html",
     lambda a: "--figures without DIR embeds the figures in --format html only; give a "
               "directory for the PNG files"),
]


def _check_options(args):
    """ValueError naming the first option that breaks a rule of :data:`_OPTION_RULES`.

    The one check of option combinations (an option that the others would make
    ignored, or that needs another), then the --speed-model text, parsed
    without being evaluated.
    """
    for broken, message in _OPTION_RULES:
        if broken(args):
            raise ValueError(message(args))
    if args.speed_model is not None:
        text_formula(args.speed_model, "--speed-model")


def _report(args):
    from orientreg import report

    cv = [c for c in args.cv if c.lower() != "none"]
    try:
        _check_options(args)
    except ValueError as err:
        return _fail(err)
    if _on_dask(args):  # large data: on dask
        return _report_dask(args, cv)
    try:
        frame = None
        source = args.data
        if args.c3d is not None or args.sto is not None:
            read = report.read_c3d_cycles if args.c3d is not None else report.read_sto_cycles
            cut = {o: getattr(args, o) for o in _CUT_FLAGS if getattr(args, o) is not None}
            frame, source = read(args.c3d or args.sto, args.parent, args.child,
                                 events=args.events, subject=args.subject, task=args.task, **cut)
        elif args.data is not None:
            frame = report.read_trajectories(args.data, trial=args.trial, time=args.time,
                                             quat=args.quat, subject=args.subject, task=args.task)
        rep = report.run_report(
            frame, trial=args.trial, time=args.time, quat=args.quat, subject=args.subject,
            task=args.task, degrees=args.degrees, n_points=args.n_points, cv=cv,
            source=source, progress=not args.quiet,
            predicted_speed=args.predicted_speed, speed_model=args.speed_model or "~ 1",
            units=args.units, frame_note=args.frame_note,
        )
        paths = []
        if args.figures:
            paths = rep.figures(args.figures)
        base = os.path.dirname(os.path.abspath(args.out)) if args.out else os.getcwd()
        shown = [os.path.relpath(p, base) for p in paths]
        if args.figures is not None and args.format == "html":
            shown = rep.embedded_figures()
        text = rep.render(args.format, figures=shown)
    except ImportError as err:
        return _fail(err)
    except OSError as err:  # writing the figures
        where = f" to {args.figures}" if args.figures else ""
        return _fail(f"cannot write figures{where}: {err.strerror or err}")
    except (ValueError, KeyError) as err:
        return _fail(err)
    if args.out:
        try:
            with open(args.out, "w", encoding="utf-8") as fh:
                fh.write(text)
        except OSError as err:
            return _fail(f"cannot write {args.out}: {err.strerror or err}")
    else:
        sys.stdout.write(text)
    if not args.quiet:
        for note in rep.notes:
            print(f"note: {note}", file=sys.stderr)
    if paths and not args.quiet:
        print(f"orientreg: wrote {len(paths)} figures to {args.figures}", file=sys.stderr)
    return 0


def main(argv=None):
    """Entry point of the ``orientreg`` console script; returns the exit code.

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name; default ``sys.argv[1:]``.

    Returns
    -------
    int
        0 on success, 2 for a usage error or a bad input file or column.

    Examples
    --------
    >>> main(["--version"])  # doctest: +SKIP
    orientreg 0.1.0
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    if args.command == "report":
        return _with_warnings(_report, args)
    return 2  # pragma: no cover - argparse rejects unknown commands


def _with_warnings(command, args):
    """Run ``command(args)`` with the package's warnings as one-line messages.

    A warning (a GapWarning about a recording's gaps, say) is not printed raw
    while the command runs: an error's line names the warnings met before it,
    as the likely cause (gaps drop cycles, and too few cycles stop the
    report); after a success each is one ``warning:`` line on stderr.
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", GapWarning)  # each gap, told once, in its line
        _WARNINGS.append(caught)
        try:
            code = command(args)
        finally:
            _WARNINGS.pop()
    for note in _notes(caught):
        print(f"orientreg report: warning: {note}", file=sys.stderr)
    return code


_WARNINGS = []  # the warnings caught by the command running (a stack: main may nest)


def _notes(caught):
    """The distinct messages of ``caught`` (emptied), one line each."""
    notes = list(dict.fromkeys(" ".join(str(w.message).split()) for w in caught))
    del caught[:]
    return notes


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
