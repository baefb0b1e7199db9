"""Benchmark: the Table 1 analysis on dask beside the in-memory path.

A synthetic study (``study.make_study``: 40-60 frames per trial, replicate
pairs) is written to a parquet directory, one file per ``--per-part`` trials
(the partitions hold whole trials, as one file per recording session would),
with the trial table beside it.  Then, each in its own process:

* ``memory``: ``pd.read_parquet`` of the directory, ``TrajectorySet.from_frame``,
  ``orr.error_table(ts, cv="subject")``;
* ``synchronous``: ``orientreg.dask.read_parquet`` then
  ``DaskTrajectorySet.error_table(cv="subject")`` on dask's synchronous
  scheduler (one thread, the least memory);
* ``cluster-1``, ``cluster-2``: the same on ``distributed.LocalCluster`` with 1
  and 2 worker processes of one thread each (``--malloc-trim``: the workers'
  ``MALLOC_TRIM_THRESHOLD_``, 128 MiB by default instead of distributed's
  65536, which doubles the time of the passes).

Printed: wall time (opening the set included), peak resident memory of the
process (synchronous, memory) or of each worker (``VmHWM``), the time
per partition of each pass (median over partitions, from dask's task stream
or a local-scheduler callback), and the largest difference between the dask
table and the in-memory one.  Run from the repository root::

    python benchmarks/bench_dask.py --trials 100000
    python benchmarks/bench_dask.py --trials 1000000 --modes synchronous cluster-2 memory
"""

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.environ.get("ORIENTREG_ROOT", os.path.dirname(HERE))
sys.path.insert(0, ROOT)
sys.path.insert(0, HERE)

MODES = ("memory", "synchronous", "cluster-1", "cluster-2")


def write_study(n, path, per_part, seed=0):
    from study import make_study

    frame, trials = make_study(n, seed=seed)
    os.makedirs(os.path.join(path, "frames"), exist_ok=True)
    ids = frame["trial"].to_numpy()
    cuts = np.searchsorted(ids, np.arange(0, ids.max() + per_part, per_part))
    cuts = np.unique(np.r_[cuts, len(ids)])
    for i, (a, b) in enumerate(zip(cuts[:-1], cuts[1:])):
        frame.iloc[a:b].to_parquet(os.path.join(path, "frames", f"part{i:05d}.parquet"),
                                   index=False)
    trials.to_parquet(os.path.join(path, "trials.parquet"), index=False)
    return len(frame), len(cuts) - 1, int(frame.memory_usage(deep=True).sum())


def _peak():
    """Peak resident memory of this process since it started (``VmHWM``), in bytes.

    ``ru_maxrss`` is kept across ``execve``: a child started by the parent,
    which has just generated and written the study, would report the
    parent's peak.
    """
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def _per_task(durations):
    """Median seconds per task, by the function's name."""
    out = {}
    for name, ds in durations.items():
        out[name] = {"median": float(np.median(ds)), "n": len(ds), "sum": float(np.sum(ds))}
    return out


def child(mode, path, cv, malloc_trim):
    import pandas as pd

    trials = pd.read_parquet(os.path.join(path, "trials.parquet"))
    frames = os.path.join(path, "frames")
    out = {"mode": mode}
    if mode == "memory":
        import orientreg as orr

        t0 = time.perf_counter()
        frame = pd.read_parquet(frames)
        ts = orr.TrajectorySet.from_frame(frame, trials=trials)
        tab = orr.error_table(ts, cv=cv)
        out["wall"] = time.perf_counter() - t0
        out["peak"] = [_peak()]
    else:
        import dask
        from dask.callbacks import Callback
        from dask.utils import key_split

        from orientreg import dask as odk

        durations = {}
        if mode == "synchronous":
            class Timer(Callback):
                def _pretask(self, key, dsk, state):
                    self.t = time.perf_counter()

                def _posttask(self, key, result, dsk, state, worker_id):
                    durations.setdefault(key_split(key), []).append(
                        time.perf_counter() - self.t)

            with dask.config.set(scheduler="synchronous"), Timer():
                t0 = time.perf_counter()
                dts = odk.read_parquet(frames, trials=trials)
                tab = dts.error_table(cv=cv)
                out["wall"] = time.perf_counter() - t0
            out["peak"] = [_peak()]
        else:
            import distributed

            workers = int(mode.split("-")[1])
            # distributed starts workers with MALLOC_TRIM_THRESHOLD_=65536, which makes
            # glibc hand every freed block back to the system: numpy's large temporaries
            # are then page-faulted in again on every block (twice the time of a pass)
            trim = {"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": malloc_trim}
            with dask.config.set(trim), distributed.LocalCluster(n_workers=workers, threads_per_worker=1,
                                          processes=True, dashboard_address=None,
                                          memory_limit="3GB") as cluster, \
                    distributed.Client(cluster) as client:
                with distributed.get_task_stream(client) as stream:
                    t0 = time.perf_counter()
                    dts = odk.read_parquet(frames, trials=trials)
                    tab = dts.error_table(cv=cv)
                    out["wall"] = time.perf_counter() - t0
                for task in stream.data:
                    for ss in task["startstops"]:
                        if ss["action"] == "compute":
                            durations.setdefault(key_split(task["key"]), []).append(
                                ss["stop"] - ss["start"])
                out["peak"] = sorted(client.run(_peak).values())
                out["client_peak"] = _peak()
        out["partitions"] = dts.frame.npartitions
        out["tasks"] = _per_task({k: v for k, v in durations.items()
                                  if k.lstrip("_").startswith(("scan", "pass", "add"))})
    out["table"] = tab.in_sample.to_numpy().tolist()
    out["cv_table"] = tab.cv_frame.to_numpy().tolist()
    print(json.dumps(out))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--trials", type=int, nargs="+", default=[100000])
    p.add_argument("--per-part", type=int, default=20000, help="trials per parquet file")
    p.add_argument("--modes", nargs="+", default=list(MODES), choices=MODES)
    p.add_argument("--cv", default="subject")
    p.add_argument("--malloc-trim", type=int, default=2**27,
                   help="MALLOC_TRIM_THRESHOLD_ of the cluster's workers (default 128 MiB; "
                        "distributed's own default is 65536)")
    p.add_argument("--dir", help="where to write the parquet data (default: a temporary "
                                 "directory, removed afterwards)")
    p.add_argument("--json", help="write the results to this file")
    p.add_argument("--child", nargs=2, help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    cv = None if a.cv == "none" else a.cv
    if a.child:
        child(a.child[0], a.child[1], cv, a.malloc_trim)
        return
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} "
          "(shared machine: figures are indicative)")
    results = []
    for n in a.trials:
        base = a.dir or tempfile.mkdtemp(prefix="orientreg-bench-dask-")
        path = os.path.join(base, f"study{n}")
        t0 = time.perf_counter()
        n_frames, n_files, nbytes = write_study(n, path, a.per_part)
        print(f"\n{n} trials, {n_frames} frames ({nbytes / 2**20:.0f} MB in memory), "
              f"{n_files} parquet files; written in {time.perf_counter() - t0:.1f} s")
        runs = {}
        for mode in a.modes:
            res = subprocess.run([sys.executable, os.path.abspath(__file__), "--cv", a.cv,
                                  "--malloc-trim", str(a.malloc_trim), "--child", mode, path],
                                 capture_output=True, text=True)
            if res.returncode:
                sys.stderr.write(res.stderr[-3000:])
                print(f"  {mode:12s} failed")
                continue
            r = json.loads(res.stdout.strip().splitlines()[-1])
            runs[mode] = r
            peaks = ", ".join(f"{x / 2**20:.0f}" for x in r["peak"])
            line = f"  {mode:12s} {r['wall']:8.2f} s   peak MB per process/worker: {peaks}"
            if "client_peak" in r:
                line += f" (client {r['client_peak'] / 2**20:.0f})"
            if "memory" in runs and mode != "memory":
                ref = np.r_[np.ravel(runs["memory"]["table"]), np.ravel(runs["memory"]["cv_table"])]
                got = np.r_[np.ravel(r["table"]), np.ravel(r["cv_table"])]
                line += (f"   x{r['wall'] / runs['memory']['wall']:.2f} of memory; "
                         f"max |diff| {np.nanmax(np.abs(ref - got)):.1e}")
            print(line)
            for name, t in r.get("tasks", {}).items():
                print(f"      {name:28s} {t['n']:4d} tasks, median {t['median']:.3f} s, "
                      f"sum {t['sum']:.2f} s")
        results.append({"trials": n, "frames": n_frames, "files": n_files, "runs": runs})
        if not a.dir:
            shutil.rmtree(base, ignore_errors=True)
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(results, fh, indent=1)


if __name__ == "__main__":
    main()
