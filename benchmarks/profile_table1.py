"""Profile the Table 1 analysis: where the time goes, by function.

Runs ``from_frame`` and ``error_table(ts, cv="subject")`` once to warm up,
then once under :mod:`cProfile` (or :mod:`pyinstrument` with
``--pyinstrument``, which shows the call tree), and prints the functions by
own time and by cumulative time.  From the repository root::

    python benchmarks/profile_table1.py --trials 100000
    python benchmarks/profile_table1.py --trials 1088 --repeat 20 --pyinstrument
    python benchmarks/profile_table1.py --trials 1088 --repeat 50 --stages
    python benchmarks/profile_table1.py --trials 1088 --repeat 200 --no-profile
    python benchmarks/profile_table1.py --trials 1088 --repeat 200 --timers
    python benchmarks/profile_table1.py --trials 1088 --repeat 200 --timers --engine numba

``--stages`` prints the time per run of each stage of the pipeline instead
(:data:`STAGES`: the cumulative cProfile time of the functions that make it,
less the stages nested in it), with its share of the whole.  cProfile's own
overhead inflates the figures (about a third at 1088 trials); the shares are
what to read.  ``--timers`` gives the same stages' CPU times from timers
around the stages' functions only (a few calls per run: no profiler
overhead).

``ORIENTREG_ROOT=/path/to/checkout`` profiles another checkout (to compare
branches).
"""

import argparse
import cProfile
import os
import pstats
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.environ.get("ORIENTREG_ROOT", os.path.dirname(HERE))
sys.path.insert(0, ROOT)
sys.path.insert(0, HERE)


#: The stages of one run: (name, functions (file, function name) whose cumulative
#: time makes it, what is taken out: stages nested inside it, or (file, function)
#: of a function it calls, the time of those calls).
STAGES = [
    ("from_frame (sort, checks, trial table)", [("trajectory.py", "from_frame")], []),
    ("speed profiles (steps 2-3)", [("_pipeline.py", "speed_profiles")], []),
    ("speed profiles on the grid, average", [("_pipeline.py", "grid_profiles")], []),
    ("residual kernel, both speeds (steps 4-7)", [("_pipeline.py", "tangent_curves")], []),
    ("residual sets: trial tables", [("trajectory.py", "_residual_sets")],
     ["speed profiles (steps 2-3)", "speed profiles on the grid, average",
      "residual kernel, both speeds (steps 4-7)"]),
    ("table plan: grouping codes, folds", [("_errors.py", "__init__@Table1Plan")], []),
    ("Bezier fits d = 2, 3, 4", [("bezier.py", "fit_degrees")], []),
    ("group sums", [("_errors.py", "group_sum")], []),
    ("predictions (group means, CV)", [("_errors.py", "predict")], []),
    ("distance pass (every prediction)", [("_errors.py", "distances")], []),
    ("replicate pairs (gather)", [("_errors.py", "within_distances")],
     [("_errors.py", "distances")]),  # the distances it asks for are in the distance pass
    ("medians", [("_errors.py", "set_distances")], []),
    ("result frames (distances, tables)", [("diagnostics.py", "_rule_kwargs"),
                                           ("_errors.py", "tables")], []),
]


def _stage_table(stats, n_runs, total):
    """ms per run of every stage of :data:`STAGES` from cProfile's ``stats``."""
    cum = {}
    for (path, line, func), (_, _, _, ct, _) in stats.stats.items():
        cum.setdefault((os.path.basename(path), func), []).append((line, ct))

    def ct_of(file, func):
        if "@" in func:  # __init__ of a class: the definition after the class's line
            func, cls = func.split("@")
            src = open(os.path.join(ROOT, "orientreg", file)).read().splitlines()
            at = next(i for i, l in enumerate(src, 1) if l.startswith(f"class {cls}"))
            hits = [c for ln, c in cum.get((file, func), []) if ln > at]
            return min(hits, key=lambda c: 0) if hits else 0.0
        return sum(c for _, c in cum.get((file, func), []))

    def called_from(callee, caller):
        return sum(ct for (path, _, func), (_, _, _, _, callers) in stats.stats.items()
                   if (os.path.basename(path), func) == callee
                   for (cpath, _, cfunc), (_, _, _, ct) in callers.items()
                   if (os.path.basename(cpath), cfunc) == caller)

    own = {}
    for name, funcs, nested in STAGES:
        own[name] = sum(ct_of(f, g) for f, g in funcs) - sum(
            own[k] if isinstance(k, str) else sum(called_from(k, fg) for fg in funcs)
            for k in nested)
    lines = [f"{'stage':45s} {'ms/run':>8s} {'share':>6s}"]
    for name, _, _ in STAGES:
        lines.append(f"{name:45s} {1e3 * own[name] / n_runs:8.2f} {own[name] / total:6.1%}")
    rest = total - sum(own.values())
    lines.append(f"{'other (Python, pandas glue)':45s} {1e3 * rest / n_runs:8.2f} {rest / total:6.1%}")
    lines.append(f"{'whole run (under cProfile)':45s} {1e3 * total / n_runs:8.2f}")
    return "\n".join(lines)


def _wrap_stages(acc):
    """Time every stage of :data:`STAGES` with CPU-time wrappers, without a profiler.

    Each function of a stage is replaced (in its module or class, and in
    every orientreg module that imported it) by a wrapper adding its CPU
    time, less that of the wrapped calls inside it, to ``acc[stage]``: the
    stages' own times, as ``--stages`` reads them from cProfile, but with
    the overhead of a few calls per run instead of one per function call.
    """
    import functools
    import importlib
    import inspect

    stack = []

    def timed(f, name):
        @functools.wraps(f)
        def w(*args, **kw):
            c0 = time.process_time()
            stack.append(0.0)
            try:
                return f(*args, **kw)
            finally:
                dt = time.process_time() - c0
                acc[name] = acc.get(name, 0.0) + dt - stack.pop()
                if stack:
                    stack[-1] += dt
        return w

    mods = {m: importlib.import_module(f"orientreg.{m}") for m in
            ("trajectory", "_pipeline", "_errors", "bezier", "diagnostics", "residuals")}
    for name, funcs, _ in STAGES:
        for file, func in funcs:
            mod = mods[file[:-3]]
            func, _, cls = func.partition("@")
            owners = [getattr(mod, cls)] if cls else (
                [mod] if func in vars(mod) else
                [c for _, c in inspect.getmembers(mod, inspect.isclass)
                 if c.__module__ == mod.__name__ and func in vars(c)])
            for owner in owners:
                raw = vars(owner)[func]
                if isinstance(raw, classmethod):
                    setattr(owner, func, classmethod(timed(raw.__func__, name)))
                    continue
                w = timed(raw, name)
                setattr(owner, func, w)
                for m in mods.values():  # the modules that imported it by name
                    if m is not owner and getattr(m, func, None) is raw:
                        setattr(m, func, w)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--trials", type=int, default=100000)
    p.add_argument("--repeat", type=int, default=1, help="profiled runs (default 1)")
    p.add_argument("--cv", default="subject")
    p.add_argument("--top", type=int, default=25)
    p.add_argument("--pyinstrument", action="store_true", help="call tree with pyinstrument")
    p.add_argument("--stages", action="store_true", help="time per stage (see STAGES)")
    p.add_argument("--timers", action="store_true",
                   help="CPU time per stage (as --stages) from timers around the stages' "
                        "functions instead of cProfile: no profiler overhead")
    p.add_argument("--engine", default="numpy", choices=["numpy", "numba"],
                   help="error_table(engine=): the numpy code or the compiled engine")
    p.add_argument("--no-profile", action="store_true",
                   help="only run --repeat times (for a whole-process timer) and print the "
                        "median CPU time of a run")
    a = p.parse_args(argv)
    acc = {}
    if a.timers:  # before the names are imported below
        _wrap_stages(acc)
    import orientreg.diagnostics as diagnostics
    import orientreg.trajectory as trajectory
    from study import make_study

    frame, trials = make_study(a.trials)

    def run():
        ts = trajectory.TrajectorySet.from_frame(frame, trials=trials)
        return diagnostics.error_table(ts, cv=a.cv, engine=a.engine)

    run()
    c0, t0 = time.process_time(), time.perf_counter()
    run()
    print(f"engine {a.engine}; {a.trials} trials, {len(frame)} frames: one run {time.perf_counter() - t0:.3f} s "
          f"(cpu {time.process_time() - c0:.3f} s), load average {os.getloadavg()[0]:.2f}")
    if a.timers:
        acc.clear()
        c0 = time.process_time()
        for _ in range(a.repeat):
            run()
        total = time.process_time() - c0
        lines = [f"{'stage':45s} {'ms/run':>8s} {'share':>6s}"]
        for name, _, _ in STAGES:
            v = acc.get(name, 0.0)
            lines.append(f"{name:45s} {1e3 * v / a.repeat:8.2f} {v / total:6.1%}")
        rest = total - sum(acc.values())
        lines.append(f"{'other (Python, pandas glue)':45s} {1e3 * rest / a.repeat:8.2f} "
                     f"{rest / total:6.1%}")
        lines.append(f"{'whole run (CPU, timers only)':45s} {1e3 * total / a.repeat:8.2f}")
        print("\n".join(lines))
        return
    if a.no_profile:
        cpu = []
        for _ in range(a.repeat):
            c0 = time.process_time()
            run()
            cpu.append(time.process_time() - c0)
        print(f"{a.repeat} runs: median CPU {1e3 * sorted(cpu)[len(cpu) // 2]:.1f} ms per run")
        return
    if a.pyinstrument:
        from pyinstrument import Profiler

        prof = Profiler(interval=0.0005)
        prof.start()
        for _ in range(a.repeat):
            run()
        prof.stop()
        print(prof.output_text(unicode=False, color=False))
        return
    # CPU time: on a shared machine the wall clock counts the waits for a core
    prof = cProfile.Profile(time.process_time)
    prof.enable()
    for _ in range(a.repeat):
        run()
    prof.disable()
    st = pstats.Stats(prof)
    if a.stages:
        total = sum(ct for (_, _, f), (_, _, _, ct, _) in st.stats.items() if f == "run")
        print(_stage_table(st, a.repeat, total))
        return
    st.sort_stats("tottime").print_stats(a.top)
    st.sort_stats("cumulative").print_stats(a.top)


if __name__ == "__main__":
    main()
