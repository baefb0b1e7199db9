"""Benchmark: the Table 1 analysis on dask beside the in-memory path.

A synthetic study (``study.iter_study``: 40-60 frames per trial by default,
``--frames`` to change it, replicate pairs) is written to a parquet
directory block by block, one file per ``--per-part`` trials (the partitions
hold whole trials, as one file per recording session would; the study is
never whole in memory), with the trial's subject, task and replicate as
columns of the frames, and the trial table beside it.  Then, each in its own
process:

* ``memory``: the frame columns of the files (``_read_frame``),
  ``TrajectorySet.from_frame`` with the trial table, ``orr.error_table(ts,
  cv="subject")``; ``chunked``: the same with ``from_frame(copy=False)`` and
  ``chunk_size=--chunk-size`` (``auto`` by default), ``n_jobs=--n-jobs`` (the
  streamed table: less memory).  Both read the files one by one into one
  block of memory (the frame once in memory);
* ``synchronous``: ``orientreg.dask.read_parquet`` of the directory with no
  trial table (the covariates are lifted from the frames on the workers, so
  that no per-trial array is on the client), then
  ``DaskTrajectorySet.error_table(cv="subject")`` on dask's synchronous
  scheduler (one thread, the least memory);
* ``cluster-1``, ``cluster-2``, ``cluster-4``: the same on
  ``distributed.LocalCluster`` with 1, 2 and 4 worker processes of one
  thread each.  distributed starts its workers with
  ``MALLOC_TRIM_THRESHOLD_=65536``; setting that variable at all turns off
  glibc's dynamic mmap threshold, so that every numpy temporary over 128 KiB
  is mapped, page-faulted in and unmapped again on every partition: about
  twice the CPU time of the same tasks in one process (measured:
  ``docs/benchmarks.rst``).  By default the workers here run with glibc's
  own thresholds (the variable removed from
  ``distributed.nanny.pre-spawn-environ``); ``--malloc-trim`` and
  ``--malloc-mmap`` set ``MALLOC_TRIM_THRESHOLD_`` and
  ``MALLOC_MMAP_THRESHOLD_`` instead (``--malloc-trim 65536``:
  distributed's default).

``--files K`` runs on the first K files only (a subset of the trials);
``--dir`` with ``--reuse`` keeps the files and reuses them.

Printed: wall and CPU time (opening the set included; the CPU time of the
process, and of every worker for a cluster), peak resident memory of the
process or of the client and of each worker (``VmHWM``), the time per
partition of each pass (median wall over partitions, from dask's task
stream or a local-scheduler callback) and the CPU time of all its tasks
(the thread's CPU time: distributed's fine performance metrics, or
``time.thread_time`` around each task), and the largest difference between
each table and the first mode's.  Run from the repository root::

    python benchmarks/bench_dask.py --trials 100000
    python benchmarks/bench_dask.py --trials 1000000 --modes synchronous cluster-2 memory
    python benchmarks/bench_dask.py --trials 10000000 --frames 10 14 --dir /tmp/big --reuse \
        --modes cluster-2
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

MODES = ("memory", "chunked", "synchronous", "cluster-1", "cluster-2", "cluster-4")
FRAME_COLUMNS = ["trial", "time", "qx", "qy", "qz", "qw"]


def write_study(n, path, per_part, seed=0, frames=(40, 60), start=0):
    """Write the study file by file; returns (frames, files, bytes as pandas frames).

    ``start`` (a multiple of ``per_part``): write the files of the trials from
    there on only, and no trial table (another process writes the rest).
    """
    import pandas as pd
    from study import iter_study

    os.makedirs(os.path.join(path, "frames"), exist_ok=True)
    n_frames = nbytes = 0
    tables = []
    blocks = iter_study(n, seed=seed, block=per_part, frames=frames, start=start)
    for i, (frame, trials) in enumerate(blocks, start=start // per_part):
        nbytes += int(frame.memory_usage(deep=True).sum())
        n_frames += len(frame)
        # covariates as integer codes (compact on the workers), constant within trials
        trials = trials.assign(subject=trials["subject"].cat.codes.astype(np.int32),
                               task=trials["task"].cat.codes.astype(np.int32),
                               replicate=(trials["replicate"] == "pull").astype(np.int32))
        rows = np.repeat(np.arange(len(trials)), np.bincount(frame["trial"] - trials["trial"].iloc[0]))
        for c in ("subject", "task", "replicate"):
            frame[c] = trials[c].to_numpy()[rows]
        frame.to_parquet(os.path.join(path, "frames", f"part{i:05d}.parquet"), index=False)
        tables.append(trials)
    if not start:
        pd.concat(tables, ignore_index=True).to_parquet(os.path.join(path, "trials.parquet"),
                                                        index=False)
    return n_frames, len(tables), nbytes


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


def _cpu():
    """CPU seconds (user and system) of this process so far."""
    t = os.times()
    return t.user + t.system


def _read_frame(files):
    """The frames of ``files`` as one pandas frame, read file by file into one
    float block (time, quaternions) and the trial column: the frame once in
    memory (``pd.read_parquet`` of all the files holds pyarrow's copy and
    pandas' at once), a view for ``from_frame(copy=False)``."""
    import pandas as pd
    import pyarrow.parquet as pq

    sizes = [pq.ParquetFile(f).metadata.num_rows for f in files]
    floats = np.empty((sum(sizes), 5))
    trial = np.empty(sum(sizes), dtype=np.int64)
    at = 0
    for f, m in zip(files, sizes):
        part = pd.read_parquet(f, columns=FRAME_COLUMNS)
        trial[at:at + m] = part["trial"].to_numpy()
        floats[at:at + m] = part[FRAME_COLUMNS[1:]].to_numpy()
        at += m
    frame = pd.DataFrame(floats, columns=FRAME_COLUMNS[1:], copy=False)
    frame.insert(0, "trial", trial)
    return frame


def _worker_memory(dask_worker):
    """Resident memory of a worker process now and the bytes of the data it holds."""
    import psutil

    return psutil.Process().memory_info().rss, dask_worker.state.nbytes


class _Sampler:
    """Samples every worker's resident and managed memory (bytes of the keys it
    holds: persisted partitions, results waiting) every ``every`` seconds, in a
    thread of the client; keeps, per worker, the sample of largest resident memory."""

    def __init__(self, client, every=2.0):
        import threading

        self.client, self.every, self.top, self.error = client, every, {}, None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        while not self._stop.wait(self.every):
            try:
                now = self.client.run(_worker_memory)
            except Exception as err:  # the cluster closing
                self.error = repr(err)
                return
            for w, (rss, managed) in now.items():
                if rss > self.top.get(w, (0, 0))[0]:
                    self.top[w] = (rss, managed)

    def stop(self):
        self._stop.set()
        self._thread.join()
        return [self.top[w] for w in sorted(self.top)]


def _worker_task_cpu(dask_worker):
    """Thread CPU seconds of the tasks run by a worker so far, by task prefix."""
    return {k[-3]: v for k, v in dask_worker.digests_total.items()
            if isinstance(k, tuple) and k[0] == "execute" and k[-2:] == ("thread-cpu", "seconds")}


def child(mode, path, cv, malloc_trim, malloc_mmap, n_files, chunk_size, n_jobs=1):
    import pandas as pd

    files = sorted(os.listdir(os.path.join(path, "frames")))
    files = [os.path.join(path, "frames", f) for f in files[:n_files or None]]
    out = {"mode": mode, "load": os.getloadavg()[0]}
    if mode in ("memory", "chunked"):
        import orientreg as orr

        t0, c0 = time.perf_counter(), _cpu()
        frame = _read_frame(files)
        trials = pd.read_parquet(os.path.join(path, "trials.parquet"))
        first, last = frame["trial"].iloc[0], frame["trial"].iloc[-1]  # files hold id ranges
        trials = trials[(trials["trial"] >= first) & (trials["trial"] <= last)]
        if mode == "chunked":  # the set a view of the frame (kept alive by the set)
            ts = orr.TrajectorySet.from_frame(frame, trials=trials, copy=False)
            out["after_set"] = _peak()
            chunk = chunk_size if chunk_size == "auto" else int(chunk_size)
            tab = orr.error_table(ts, cv=cv, chunk_size=chunk, n_jobs=n_jobs)
        else:
            ts = orr.TrajectorySet.from_frame(frame, trials=trials)
            del frame
            tab = orr.error_table(ts, cv=cv)
        out["wall"], out["cpu"] = time.perf_counter() - t0, _cpu() - c0
        out["peak"] = [_peak()]
        out["trials"] = len(ts)
    else:
        import dask
        from dask.callbacks import Callback
        from dask.utils import key_split

        from orientreg import dask as odk

        durations, task_cpu = {}, {}
        if mode == "synchronous":
            class Timer(Callback):
                def _pretask(self, key, dsk, state):
                    self.t = time.perf_counter(), time.thread_time()

                def _posttask(self, key, result, dsk, state, worker_id):
                    name = key_split(key)
                    durations.setdefault(name, []).append(time.perf_counter() - self.t[0])
                    task_cpu[name] = task_cpu.get(name, 0.0) + time.thread_time() - self.t[1]

            with dask.config.set(scheduler="synchronous"), Timer():
                t0, c0 = time.perf_counter(), _cpu()
                dts = odk.read_parquet(files)  # covariates lifted from the frames
                tab = dts.error_table(cv=cv)
                out["wall"], out["cpu"] = time.perf_counter() - t0, _cpu() - c0
            out["peak"] = [_peak()]
        else:
            import distributed

            workers = int(mode.split("-")[1])
            # distributed starts workers with MALLOC_TRIM_THRESHOLD_=65536, which makes
            # glibc hand every freed block back to the system: numpy's large temporaries
            # are then page-faulted in again on every block (twice the time of a pass)
            environ = dict(dask.config.get("distributed.nanny.pre-spawn-environ"))
            environ.pop("MALLOC_TRIM_THRESHOLD_", None)  # 0: glibc's own (dynamic) thresholds
            if malloc_trim:
                environ["MALLOC_TRIM_THRESHOLD_"] = malloc_trim
            if malloc_mmap:  # the trim threshold alone turns off the dynamic mmap threshold
                environ["MALLOC_MMAP_THRESHOLD_"] = malloc_mmap
            trim = {"distributed.nanny.pre-spawn-environ": environ}
            with dask.config.set(trim), distributed.LocalCluster(n_workers=workers, threads_per_worker=1,
                                          processes=True, dashboard_address=None,
                                          memory_limit="4GB") as cluster, \
                    distributed.Client(cluster) as client:
                w0 = client.run(_cpu)
                sampler = _Sampler(client)
                with distributed.get_task_stream(client) as stream:
                    t0, c0 = time.perf_counter(), _cpu()
                    dts = odk.read_parquet(files)  # covariates lifted from the frames
                    tab = dts.error_table(cv=cv)
                    out["wall"], out["client_cpu"] = time.perf_counter() - t0, _cpu() - c0
                out["sampled"] = sampler.stop()
                w1 = client.run(_cpu)
                out["cpu"] = out["client_cpu"] + sum(w1[k] - w0[k] for k in w1)
                out["worker_cpu"] = [w1[k] - w0[k] for k in sorted(w1)]
                for per in client.run(_worker_task_cpu).values():
                    for name, v in per.items():
                        task_cpu[name] = task_cpu.get(name, 0.0) + v
                for task in stream.data:
                    for ss in task["startstops"]:
                        if ss["action"] == "compute":
                            durations.setdefault(key_split(task["key"]), []).append(
                                ss["stop"] - ss["start"])
                out["peak"] = sorted(client.run(_peak).values())
                out["client_peak"] = _peak()
                out["client_trials_gathered"] = dts._trials is not None
        out["partitions"] = dts.frame.npartitions
        out["trials"] = dts.n_trials
        keep = ("scan", "pass", "add", "select", "fine", "merge", "local", "read")
        out["tasks"] = _per_task({k: v for k, v in durations.items()
                                  if k.lstrip("_").startswith(keep)})
        for name, t in out["tasks"].items():
            t["cpu"] = task_cpu.get(name, float("nan"))
    out["table"] = tab.in_sample.to_numpy().tolist()
    out["cv_table"] = tab.cv_frame.to_numpy().tolist()
    print(json.dumps(out))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--trials", type=int, nargs="+", default=[100000])
    p.add_argument("--per-part", type=int, default=20000, help="trials per parquet file")
    p.add_argument("--frames", type=int, nargs=2, default=(40, 60), metavar=("LO", "HI"),
                   help="frames per trial, uniform between LO and HI (default 40 60)")
    p.add_argument("--files", type=int, default=0,
                   help="use the first FILES parquet files only (default: all)")
    p.add_argument("--chunk-size", default="auto",
                   help="trials per chunk of the 'chunked' in-memory mode, or auto (default)")
    p.add_argument("--n-jobs", type=int, default=1,
                   help="threads of the 'chunked' in-memory mode (error_table's n_jobs)")
    p.add_argument("--modes", nargs="+", default=["memory", "synchronous", "cluster-1",
                                                   "cluster-2"], choices=MODES)
    p.add_argument("--cv", default="subject")
    p.add_argument("--malloc-trim", type=int, default=0,
                   help="MALLOC_TRIM_THRESHOLD_ of the cluster's workers (default 0: not set, "
                        "glibc's dynamic thresholds; distributed's own default is 65536)")
    p.add_argument("--malloc-mmap", type=int, default=0,
                   help="MALLOC_MMAP_THRESHOLD_ of the cluster's workers (default 0: not set)")
    p.add_argument("--dir", help="where to write the parquet data (default: a temporary "
                                 "directory, removed afterwards)")
    p.add_argument("--reuse", action="store_true",
                   help="with --dir: reuse the files written there by an earlier run")
    p.add_argument("--json", help="write the results to this file")
    p.add_argument("--child", nargs=2, help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    cv = None if a.cv == "none" else a.cv
    if a.child:
        child(a.child[0], a.child[1], cv, a.malloc_trim, a.malloc_mmap, a.files, a.chunk_size,
              a.n_jobs)
        return
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} "
          "(shared machine: figures are indicative)")
    results = []
    for n in a.trials:
        base = a.dir or tempfile.mkdtemp(prefix="orientreg-bench-dask-")
        path = os.path.join(base, f"study{n}-{a.frames[0]}-{a.frames[1]}")
        if a.reuse and os.path.exists(os.path.join(path, "trials.parquet")):
            print(f"\n{n} trials: reusing {path}")
        else:
            t0 = time.perf_counter()
            n_frames, n_files, nbytes = write_study(n, path, a.per_part, frames=a.frames)
            print(f"\n{n} trials, {n_frames} frames ({nbytes / 2**20:.0f} MB in memory), "
                  f"{n_files} parquet files; written in {time.perf_counter() - t0:.1f} s")
        runs = {}
        for mode in a.modes:
            res = subprocess.run([sys.executable, os.path.abspath(__file__), "--cv", a.cv,
                                  "--malloc-trim", str(a.malloc_trim),
                                  "--malloc-mmap", str(a.malloc_mmap), "--files", str(a.files),
                                  "--chunk-size", str(a.chunk_size), "--n-jobs", str(a.n_jobs),
                                  "--child", mode, path],
                                 capture_output=True, text=True)
            if res.returncode:
                sys.stderr.write(res.stderr[-3000:])
                print(f"  {mode:12s} failed")
                continue
            r = json.loads(res.stdout.strip().splitlines()[-1])
            runs[mode] = r
            peaks = ", ".join(f"{x / 2**20:.0f}" for x in r["peak"])
            line = (f"  {mode:12s} {r['trials']} trials {r['wall']:8.2f} s wall, {r['cpu']:8.2f} s "
                    f"CPU (load {r['load']:.1f})   peak MB per process/worker: {peaks}")
            if "client_peak" in r:
                line += f" (client {r['client_peak'] / 2**20:.0f})"
            if "after_set" in r:
                line += f" (after the frame and the set: {r['after_set'] / 2**20:.0f})"
            if "sampled" in r:
                line += ("; largest sampled RSS (managed) MB "
                         + ", ".join(f"{a / 2**20:.0f} ({b / 2**20:.0f})" for a, b in r["sampled"]))
            if "worker_cpu" in r:
                line += (f"; CPU client {r['client_cpu']:.2f} s, workers "
                         + ", ".join(f"{x:.2f}" for x in r["worker_cpu"]) + " s")
            first = next(iter(runs))
            if mode != first:
                ref = np.r_[np.ravel(runs[first]["table"]), np.ravel(runs[first]["cv_table"])]
                got = np.r_[np.ravel(r["table"]), np.ravel(r["cv_table"])]
                rel = np.abs(ref - got) / np.maximum(np.abs(ref), 1e-300)
                line += (f"   x{r['wall'] / runs[first]['wall']:.2f} of {first}; max |diff| "
                         f"{np.nanmax(np.abs(ref - got)):.1e} (relative {np.nanmax(rel):.1e})")
            print(line, flush=True)
            for name, t in r.get("tasks", {}).items():
                print(f"      {name:28s} {t['n']:4d} tasks, median {t['median']:.3f} s, "
                      f"sum {t['sum']:.2f} s, CPU {t['cpu']:.2f} s")
        results.append({"trials": n, "frames": a.frames, "runs": runs})
        if not a.dir:
            shutil.rmtree(base, ignore_errors=True)
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(results, fh, indent=1)


if __name__ == "__main__":
    main()
