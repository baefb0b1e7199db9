"""Benchmark parts of the analysis: its stages, the table's cross-validation, the block size.

Measurements recorded on the docs' benchmarks page, each size in its own
process (as ``bench_table1.py``)::

    python benchmarks/bench_parts.py stages --trials 1088
    python benchmarks/bench_parts.py cv --trials 10000 100000
    python benchmarks/bench_parts.py chunks --trials 100000

``stages``: wall-clock milliseconds of the stages of one run, timed
separately (median of ``--repeat`` runs, each after ``gc.collect()``):
``from_frame``, the speed profiles, the residuals at both speeds (one pass,
as ``error_table`` makes them) and the table.

``cv``: CPU seconds of the table alone, ``error_table(residuals, cv=...)`` on
the empirical residual curves of the benchmark study (so without the
"Slerp - Average" row), for ``cv`` None, "subject", "task" and 10 folds, and
with an extra formula row ``~ C(task)``.  Best of ``--repeat`` runs.

``chunks``: ``ts.slerp_residuals(speed="average", chunk_size=...)`` for
several block sizes: CPU seconds (best of ``--repeat``) and the working
memory, the ``tracemalloc`` peak of the call minus the size of its result.
"""

import argparse
import gc
import json
import os
import subprocess
import sys
import time
import tracemalloc

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.environ.get("ORIENTREG_ROOT", os.path.dirname(HERE))
sys.path.insert(0, ROOT)
sys.path.insert(0, HERE)

CV = [("no CV", None, None), ("leave one subject out", "subject", None),
      ("leave one task out", "task", None), ("10-fold", 10, None),
      ("+ formula, no CV", None, "~ C(task)"),
      ("+ formula, leave one subject out", "subject", "~ C(task)")]
CHUNKS = [64, 256, None, 4096, 20000]


def _cpu(fn, repeat):
    best = float("inf")
    for _ in range(repeat):
        gc.collect()
        c0 = time.process_time()
        fn()
        best = min(best, time.process_time() - c0)
    return best


def child(part, n, repeat):
    import orientreg  # noqa: F401  (imported before the data, as a user's script)
    from orientreg.diagnostics import error_table
    from orientreg.trajectory import TrajectorySet
    from study import make_study

    frame, trials = make_study(n)
    ts = None if part == "stages" else TrajectorySet.from_frame(frame, trials=trials)
    out = {"trials": n, "part": part, "rows": []}
    if part == "stages":
        from orientreg.diagnostics import _paper_table

        times = {k: [] for k in ("from_frame", "speed profiles", "residuals, both speeds",
                                 "table")}
        for _ in range(repeat):
            gc.collect()
            t0 = time.perf_counter()
            s = TrajectorySet.from_frame(frame, trials=trials)
            t1 = time.perf_counter()
            s.speed_profiles()
            t2 = time.perf_counter()
            emp, avg = s._residual_sets(("empirical", "average"))  # as error_table does
            t3 = time.perf_counter()
            _paper_table(emp, avg, "subject", "task", (2, 3, 4), None, "subject", 0)
            t4 = time.perf_counter()
            for k, v in zip(times, (t1 - t0, t2 - t1, t3 - t2, t4 - t3)):
                times[k].append(v)
            del s, emp, avg
        out["rows"] = [{"name": k, "ms": 1e3 * sorted(v)[len(v) // 2]} for k, v in times.items()]
    elif part == "cv":
        emp = ts.slerp_residuals(speed="empirical")
        emp.trials  # the Beta columns, once: formulas may use them
        for name, cv, formula in CV:
            models = None if formula is None else {"Task formula": formula}
            sec = _cpu(lambda: error_table(emp, cv=cv, models=models), repeat)
            out["rows"].append({"name": name, "cpu": sec})
    else:
        ts.slerp_residuals(speed="empirical")  # the speed profiles, cached
        for chunk in CHUNKS:
            sec = _cpu(lambda: ts.slerp_residuals(speed="average", chunk_size=chunk), repeat)
            gc.collect()
            tracemalloc.start()
            sr = ts.slerp_residuals(speed="average", chunk_size=chunk)
            peak = tracemalloc.get_traced_memory()[1]
            tracemalloc.stop()
            result = sr.tangent.nbytes + sr.alpha.nbytes
            del sr
            out["rows"].append({"name": "default" if chunk is None else str(chunk),
                                "cpu": sec, "working": peak - result})
    print(json.dumps(out))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("part", choices=["stages", "cv", "chunks"])
    p.add_argument("--trials", type=int, nargs="+", default=[10000, 100000])
    p.add_argument("--repeat", type=int, default=None,
                   help="timed runs (best kept; the median for stages); default 3, 21 for stages")
    p.add_argument("--child", type=int, help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.child is not None:
        child(a.part, a.child, a.repeat)
        return
    for n in a.trials:
        repeat = a.repeat or (21 if a.part == "stages" else 3)
        cmd = [sys.executable, os.path.abspath(__file__), a.part, "--child", str(n),
               "--repeat", str(repeat)]
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode:
            sys.stderr.write(res.stderr)
            raise SystemExit(f"size {n} failed")
        r = json.loads(res.stdout.strip().splitlines()[-1])
        print(f"\n{n} trials ({a.part})")
        for row in r["rows"]:
            if "ms" in row:
                print(f"  {row['name']:34s} {row['ms']:7.2f} ms")
                continue
            mem = f"  working memory {row['working'] / 2**20:7.1f} MB" if "working" in row else ""
            print(f"  {row['name']:34s} cpu {row['cpu']:7.3f} s{mem}")


if __name__ == "__main__":
    main()
