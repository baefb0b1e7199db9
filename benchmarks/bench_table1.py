"""Benchmark: the whole Table 1 analysis, vectorised orientreg against a per-trial loop.

The analysis timed is what a user runs on a study: read the long frame
(``TrajectorySet.from_frame``), slerp residuals at the empirical and the
average speed, Bezier fits of degrees 2, 3 and 4, and the Table 1 error
table with leave-one-subject-out cross-validation::

    ts = orr.TrajectorySet.from_frame(frame, trials=trials)
    tab = orr.error_table(ts, cv="subject")

Beside it runs ``study.loop_analysis``: the same analysis written the way a
user would with scipy (``Rotation``, ``Slerp``, ``np.interp``,
``as_rotvec``, one ``lstsq`` per trial), pandas ``groupby`` for the table
and a refit loop over the held-out subjects.  Its table must equal
orientreg's (the maximum difference is printed).

Every size runs in its own process, so the peak memory of one size is not
inherited by the next.  Run from the repository root::

    python benchmarks/bench_table1.py --trials 1088 10000 100000

Sizes above ``--loop-max`` trials (default 10000) run the loop's per-trial
stage on the first ``--loop-max`` trials and extrapolate it linearly; the
loop's table stage (groupby and the per-subject refit loop, which is not
linear in the trials) always runs at full size, on orientreg's curves.
"""

import argparse
import gc
import json
import os
import resource
import subprocess
import sys
import time
import tracemalloc

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
# the orientreg checkout measured: this repository, or $ORIENTREG_ROOT (to compare branches)
ROOT = os.environ.get("ORIENTREG_ROOT", os.path.dirname(HERE))
sys.path.insert(0, ROOT)
sys.path.insert(0, HERE)


def _vectorised(frame, trials, cv, chunk_size=None, copy=True, n_jobs=1, engine="numpy"):
    from orientreg.diagnostics import error_table
    from orientreg.trajectory import TrajectorySet

    o0, f0 = os.times(), resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    c0, t0 = time.process_time(), time.perf_counter()
    ts = TrajectorySet.from_frame(frame, trials=trials, copy=copy)
    t1 = time.perf_counter()
    kw = {"n_jobs": n_jobs, "engine": engine}
    if chunk_size is not None:
        kw["chunk_size"] = chunk_size
    tab = error_table(ts, cv=cv, **kw)
    c2, t2 = time.process_time(), time.perf_counter()
    o2, f2 = os.times(), resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    return tab, {"from_frame": t1 - t0, "error_table": t2 - t1, "total": t2 - t0,
                 "cpu": c2 - c0, "user": o2.user - o0.user, "system": o2.system - o0.system,
                 "faults": f2 - f0}


def child(n, repeat, loop_max, cv, seed, chunk_size, import_late=False, loop_repeat=1,
          copy=True, n_jobs=1, engine="numpy"):
    if not import_late:  # as a user's script: import the package, then load the data
        import orientreg.diagnostics  # noqa: F401
        import orientreg.trajectory  # noqa: F401
    from bench_dask import _peak  # VmHWM
    from study import loop_analysis, loop_residuals, loop_table, make_study

    frame, trials = make_study(n, seed=seed)
    rss_study = _peak()
    n_frames = len(frame)
    frame_bytes = int(frame.memory_usage(deep=True).sum())
    gc.collect()
    out = {"trials": n, "frames": n_frames, "frame_bytes": frame_bytes, "engine": engine}
    if engine != "numpy":  # the compiled kernels loaded (from numba's cache) before timing
        from orientreg._numba import check_engine
        check_engine(engine)
    runs = []
    for _ in range(repeat):
        tab, sec = _vectorised(frame, trials, cv, chunk_size, copy, n_jobs, engine)
        runs.append(sec)
        del tab
        gc.collect()
    best = dict(min(runs, key=lambda r: r["total"]))  # the fastest run (wall clock)
    best["cpu"] = min(r["cpu"] for r in runs)  # and the least CPU time of any run
    best["user"] = min(r["user"] for r in runs)
    best["system"] = min(r["system"] for r in runs)
    best["faults"] = min(r["faults"] for r in runs)
    out["vectorised"] = best
    out["vectorised_all"] = [r["total"] for r in runs]
    # peak memory of one more run, above the frame already in memory
    tracemalloc.start()
    tab, _ = _vectorised(frame, trials, cv, chunk_size, copy, n_jobs, engine)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    if engine != "numpy":  # the same table by the numpy engine: the largest difference
        ref, _ = _vectorised(frame, trials, cv, chunk_size, copy, n_jobs)
        pairs = [(getattr(tab, k), getattr(ref, k)) for k in
                 ("in_sample", "cv_frame", "distances", "cv_distances")
                 if getattr(ref, k) is not None]
        out["max_abs_diff_numpy"] = max(float(np.nanmax(np.abs(a.to_numpy() - b.to_numpy())))
                                        for a, b in pairs)
        del ref
    out["traced_peak"] = int(peak)
    out["peak_with_frame"] = int(peak) + frame_bytes
    out["bytes_per_frame"] = (int(peak) + frame_bytes) / n_frames
    # the loop
    if loop_max == 0:
        out["loop"] = None
    elif n <= loop_max:
        loops = []
        for _ in range(loop_repeat):  # best of loop_repeat runs, as for orientreg
            c0 = time.process_time()
            table, cvt, st = loop_analysis(frame, trials, cv=cv)
            loops.append({**st, "total": st["residuals"] + st["table"], "extrapolated": False,
                          "cpu": time.process_time() - c0, "runs": loop_repeat})
            gc.collect()
        out["loop"] = min(loops, key=lambda r: r["total"])
        out["loop"]["cpu"] = min(r["cpu"] for r in loops)
        a = np.r_[table.to_numpy().ravel(), cvt.to_numpy().ravel()]
        b = np.r_[tab.in_sample.to_numpy().ravel(), tab.cv_frame.to_numpy().ravel()]
        same_nan = bool(np.array_equal(np.isnan(a), np.isnan(b)))
        out["max_abs_diff"] = float(np.nanmax(np.abs(a - b))) if same_nan else float("inf")
    else:
        from orientreg.trajectory import TrajectorySet

        sub = frame[frame["trial"].to_numpy() < loop_max]  # the first loop_max trials
        c0, t0 = time.process_time(), time.perf_counter()
        loop_residuals(sub)
        t_res = (time.perf_counter() - t0) * n / loop_max
        c_res = (time.process_time() - c0) * n / loop_max
        ts = TrajectorySet.from_frame(frame, trials=trials)
        emp = ts.slerp_residuals(speed="empirical")
        avg = ts.slerp_residuals(speed="average")
        del ts
        ids = np.asarray(emp.trials.index)
        c0, t0 = time.process_time(), time.perf_counter()
        loop_table(ids, emp.tangent, avg.tangent, trials, cv=cv)
        t_tab = time.perf_counter() - t0
        c_tab = time.process_time() - c0
        out["loop"] = {"residuals": t_res, "table": t_tab, "total": t_res + t_tab,
                       "cpu": c_res + c_tab, "extrapolated": True, "subsample": loop_max}
        out["max_abs_diff"] = None
    if out["loop"] is not None:
        out["ratio"] = out["loop"]["total"] / best["total"]
        out["ratio_cpu"] = out["loop"]["cpu"] / best["cpu"]
    out["maxrss"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    out["rss_study"] = rss_study
    print(json.dumps(out))


def _fmt_bytes(b):
    return f"{b / 2**20:8.0f} MB"


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--trials", type=int, nargs="+", default=[1088, 10000, 100000])
    p.add_argument("--repeat", type=int, default=None,
                   help="timed runs per size (best kept); default 7 up to 2000 trials, "
                        "3 up to 200000, else 1")
    p.add_argument("--loop-max", type=int, default=10000,
                   help="largest size at which the loop runs in full (default 10000); "
                        "0 skips the loop")
    p.add_argument("--cv", default="subject", help="error_table cv (default 'subject')")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--chunk-size", type=lambda v: v if v == "auto" else int(v), default=None,
                   help="pass chunk_size= to error_table (trials per block, or 'auto')")
    p.add_argument("--n-jobs", type=int, default=1,
                   help="pass n_jobs= to error_table (threads over the chunks of a chunked "
                        "table: --chunk-size, or the default above WHOLE_SET_BYTES)")
    p.add_argument("--engine", default="numpy", choices=["numpy", "numba"],
                   help="pass engine= to error_table: the numpy code (default) or the "
                        "optional compiled engine (numba)")
    p.add_argument("--no-copy", action="store_true",
                   help="from_frame(copy=False): the set keeps views of the frame's columns")
    p.add_argument("--loop-repeat", type=int, default=None,
                   help="timed runs of the loop where it runs in full (best kept); "
                        "default 3 up to 2000 trials, else 1")
    p.add_argument("--import-late", action="store_true",
                   help="import orientreg after generating the study (at the first timed "
                        "run) instead of before it; see the benchmarks page")
    p.add_argument("--json", help="write the results to this file")
    p.add_argument("--child", type=int, help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    cv = None if a.cv == "none" else (int(a.cv) if a.cv.isdigit() else a.cv)
    if a.child is not None:
        rep = a.repeat or (7 if a.child <= 2000 else 3 if a.child <= 200000 else 1)
        loop_rep = a.loop_repeat or (3 if a.child <= 2000 else 1)
        child(a.child, rep, a.loop_max, cv, a.seed, a.chunk_size, a.import_late, loop_rep,
              not a.no_copy, a.n_jobs, a.engine)
        return
    results = []
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}; "
          f"numpy {np.__version__}")
    for n in a.trials:
        cmd = [sys.executable, os.path.abspath(__file__), "--child", str(n), "--loop-max",
               str(a.loop_max), "--cv", str(a.cv), "--seed", str(a.seed)]
        if a.repeat:
            cmd += ["--repeat", str(a.repeat)]
        if a.chunk_size:
            cmd += ["--chunk-size", str(a.chunk_size)]
        cmd += ["--n-jobs", str(a.n_jobs), "--engine", a.engine]
        if a.import_late:
            cmd += ["--import-late"]
        if a.no_copy:
            cmd += ["--no-copy"]
        if a.loop_repeat:
            cmd += ["--loop-repeat", str(a.loop_repeat)]
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode:
            sys.stderr.write(res.stderr)
            raise SystemExit(f"size {n} failed")
        r = json.loads(res.stdout.strip().splitlines()[-1])
        results.append(r)
        v, lp = r["vectorised"], r["loop"]
        print(f"\n{r['trials']} trials, {r['frames']} frames, engine {r['engine']} (long frame {_fmt_bytes(r['frame_bytes'])})")
        print(f"  orientreg  {v['total']:8.3f} s  cpu {v['cpu']:7.3f} s  (from_frame {v['from_frame']:.3f} s, "
              f"error_table {v['error_table']:.3f} s; runs {', '.join(f'{x:.3f}' for x in r['vectorised_all'])}; "
              f"cpu user {v['user']:.2f} s, system {v['system']:.2f} s; page faults {v['faults']})")
        if lp is not None:
            ext = (f" (per-trial stage extrapolated from {lp['subsample']} trials)"
                   if lp["extrapolated"] else f" (best of {lp['runs']})")
            print(f"  loop       {lp['total']:8.3f} s  cpu {lp['cpu']:7.3f} s  (per-trial stage "
                  f"{lp['residuals']:.3f} s, table + CV refits {lp['table']:.3f} s){ext}")
            print(f"  ratio      {r['ratio']:8.1f} x  cpu {r['ratio_cpu']:7.1f} x")
        print(f"  peak       {_fmt_bytes(r['peak_with_frame'])} = frame + traced "
              f"{_fmt_bytes(r['traced_peak']).strip()} ({r['bytes_per_frame']:.0f} bytes/frame); "
              f"process max RSS {_fmt_bytes(r['maxrss']).strip()} (after making the study "
              f"{_fmt_bytes(r['rss_study']).strip()})")
        if r.get("max_abs_diff_numpy") is not None:
            print(f"  engine {r['engine']} vs numpy (tables and per-trial distances): "
                  f"max |difference| {r['max_abs_diff_numpy']:.2e}")
        if r.get("max_abs_diff") is not None:
            print(f"  loop vs orientreg table: max |difference| {r['max_abs_diff']:.2e}")
    if len(results) > 1:
        base = results[0]
        for r in results[1:]:
            print(f"\nscaling {base['trials']} -> {r['trials']} trials "
                  f"({r['trials'] / base['trials']:.1f}x): time "
                  f"{r['vectorised']['total'] / base['vectorised']['total']:.1f}x (cpu "
                  f"{r['vectorised']['cpu'] / base['vectorised']['cpu']:.1f}x)")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump({"load": os.getloadavg(), "results": results}, fh, indent=1)


if __name__ == "__main__":
    main()
