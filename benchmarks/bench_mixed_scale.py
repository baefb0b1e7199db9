"""The mixed model at a million trials, beside statsmodels MixedLM on one coordinate.

Issue 27, item 5.  A synthetic study of ``--people`` people x ``--tasks``
tasks with two replicates in a share of the (person, task) cells (the
rest one), control points with person, person x task and replicate
variation of the grasp study's size (``bench_mixed.simulate_study``), d = 2
(p = 3), formula ``~ C(task) + height``, groups ``["subject",
"subject:task"]``, REML.  Each fit runs in its own process, which reports
its wall and CPU time and its peak resident memory (``VmHWM``, the whole
process: Python, the simulated residual curves and the model); the
simulation is not timed.

``MixedLM`` (statsmodels) fits one coordinate (``P1_x``) with the same
random structure (``groups="subject"``, ``re_formula="1"``, the cells as a
variance component ``"0 + C(task)"``) at the sizes of ``--mixedlm-people``,
in increasing order, each under a time limit (``--limit``, default 600 s);
the sizes after the first one over the limit are skipped.  From the
repository root::

    nice -n 10 python benchmarks/bench_mixed_scale.py                # 1M trials, then MixedLM
    python benchmarks/bench_mixed_scale.py --people 200 --mixedlm-people 20 50   # a quick check

BLAS runs single-threaded, as in ``bench_mixed.py``.
"""

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.environ.get("ORIENTREG_ROOT", os.path.dirname(HERE)))
sys.path.insert(0, HERE)

from bench_dask import _peak  # noqa: E402  (VmHWM, bytes)

FORMULA = "~ C(task) + height"


def _study(people, tasks, seed):
    import numpy as np

    from bench_mixed import grasp_covs, simulate_study

    rng = np.random.default_rng(seed)
    # two replicates in 43% of the cells, one in the rest (as bench_mixed's 100k study)
    return simulate_study(people, tasks, 2, rng, grasp_covs(rng), single=0.57)


def child(which, people, tasks, seed):
    import orientreg as orr

    data = _study(people, tasks, seed)
    before = _peak()
    out = {"which": which, "people": people, "tasks": tasks, "trials": len(data.tangent),
           "peak_after_simulation": before}
    t0, c0 = time.perf_counter(), time.process_time()
    mod = orr.MixedBezierRegression.from_formula(FORMULA, data, groups=["subject", "subject:task"],
                                                 degree=2)
    out["build"], out["build_cpu"] = time.perf_counter() - t0, time.process_time() - c0
    out["cells"] = int(mod.n_groups[1])
    if which == "orientreg":
        t0, c0 = time.perf_counter(), time.process_time()
        res = mod.fit()
        out["fit"], out["fit_cpu"] = time.perf_counter() - t0, time.process_time() - c0
        out["converged"] = bool(res.converged)
        out["iterations"] = [int(res.fit_info["score_iter"]), int(res.fit_info["n_iter"])]
    else:
        import statsmodels.formula.api as smf

        df = mod.data.trials.copy()
        df["_y"] = mod.endog["P1_x"].to_numpy()
        del mod, data
        t0, c0 = time.perf_counter(), time.process_time()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = smf.mixedlm("_y " + FORMULA, df, groups="subject", re_formula="1",
                            vc_formula={"cell": "0 + C(task)"}).fit(reml=True)
        out["fit"], out["fit_cpu"] = time.perf_counter() - t0, time.process_time() - c0
        out["converged"] = bool(r.converged)
    out["peak"] = _peak()
    print(json.dumps(out))


def _run(which, people, tasks, seed, limit=None):
    cmd = [sys.executable, os.path.abspath(__file__), "--child", which, "--people", str(people),
           "--tasks", str(tasks), "--seed", str(seed)]
    t0 = time.perf_counter()
    try:
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=limit)
    except subprocess.TimeoutExpired:
        return {"which": which, "people": people, "timeout": limit}
    if res.returncode:
        sys.stderr.write(res.stderr)
        raise SystemExit(f"{which} at {people} people failed")
    out = json.loads(res.stdout.strip().splitlines()[-1])
    out["process_wall"] = time.perf_counter() - t0
    return out


def _line(r):
    if "timeout" in r:
        return f"  {r['which']:9s} {r['people']:6d} people: over the {r['timeout']:.0f} s limit (stopped)"
    extra = (f", {r['iterations'][0]} Newton + {r['iterations'][1]} BFGS iterations"
             if "iterations" in r else "")
    return (f"  {r['which']:9s} {r['people']:6d} people, {r['trials']:8d} trials, {r['cells']:7d} cells: "
            f"model {r['build']:6.1f} s (CPU {r['build_cpu']:.1f}), fit {r['fit']:7.1f} s "
            f"(CPU {r['fit_cpu']:.1f}); converged {r['converged']}{extra}; peak RSS "
            f"{r['peak'] / 2**20:.0f} MB (after simulating {r['peak_after_simulation'] / 2**20:.0f} MB)")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--people", type=int, default=20000)
    p.add_argument("--tasks", type=int, default=35)
    p.add_argument("--mixedlm-people", type=int, nargs="*", default=[2000, 5000, 10000, 20000],
                   help="sizes (people) for MixedLM on one coordinate, increasing")
    p.add_argument("--limit", type=float, default=600.0, help="seconds per MixedLM fit")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--json", help="write the results to this file")
    p.add_argument("--child", help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.child:
        child(a.child, a.people, a.tasks, a.seed)
        return
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}; "
          f"d = 2, {FORMULA!r}, groups ['subject', 'subject:task'], REML, BLAS single-threaded")
    results = [_run("orientreg", a.people, a.tasks, a.seed)]
    print(_line(results[-1]), flush=True)
    for people in a.mixedlm_people:
        results.append(_run("MixedLM", people, a.tasks, a.seed, a.limit))
        print(_line(results[-1]) + f"  [load {os.getloadavg()[0]:.1f}]", flush=True)
        if "timeout" in results[-1]:
            break
    if a.json:
        with open(a.json, "w") as fh:
            json.dump({"load": os.getloadavg(), "results": results}, fh, indent=1)


if __name__ == "__main__":
    main()
