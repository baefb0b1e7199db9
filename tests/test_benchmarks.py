"""The benchmark scripts run, and the per-trial loop they time agrees with orientreg.

Tiny sizes only: the scripts are measurements (``benchmarks/README.md``), the
test keeps them working and uses the benchmark's loop (``study.loop_analysis``:
scipy Rotation and Slerp, np.interp and lstsq per trial, pandas groupby and a
refit per held-out subject) as one more outside oracle of the whole table.
"""

import os
import subprocess
import sys

import numpy as np
import pytest

BENCH = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "benchmarks")


@pytest.fixture(scope="module")
def study():
    sys.path.insert(0, BENCH)
    try:
        import study
    finally:
        sys.path.remove(BENCH)
    return study


@pytest.mark.parametrize("cv", [None, "subject"])
def test_loop_table_equals_error_table(study, cv):
    from orientreg.diagnostics import error_table
    from orientreg.trajectory import TrajectorySet

    frame, trials = study.make_study(150, seed=3)
    table, cv_table, _ = study.loop_analysis(frame, trials, cv=cv)
    tab = error_table(TrajectorySet.from_frame(frame, trials=trials), cv=cv)
    np.testing.assert_allclose(tab.in_sample.to_numpy(), table.to_numpy(), rtol=0, atol=1e-12)
    if cv is not None:
        np.testing.assert_allclose(tab.cv_frame.to_numpy(), cv_table.to_numpy(),
                                   rtol=0, atol=1e-12)
    # the streamed table (chunks of trials on two threads, the set a view of the frame)
    lean = error_table(TrajectorySet.from_frame(frame, trials=trials, copy=False), cv=cv,
                       chunk_size=40, n_jobs=2)
    np.testing.assert_allclose(lean.frame.to_numpy(), tab.frame.to_numpy(), rtol=0, atol=1e-12)
    np.testing.assert_allclose(lean.in_sample.to_numpy(), table.to_numpy(), rtol=0, atol=1e-12)


def _run(*args):
    res = subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    return res.stdout


def test_bench_table1_runs():
    out = _run(os.path.join(BENCH, "bench_table1.py"), "--trials", "120", "--repeat", "1",
               "--loop-repeat", "1")
    assert "ratio" in out and "page faults" in out
    diff = float(out.split("max |difference|")[1].split()[0])
    assert diff < 1e-12


def test_bench_dask_runs(tmp_path):
    pytest.importorskip("dask")
    pytest.importorskip("pyarrow")
    # one mode (each runs in a process of its own); tests/test_dask.py checks the numbers
    out = _run(os.path.join(BENCH, "bench_dask.py"), "--trials", "300", "--per-part", "100",
               "--frames", "8", "12", "--modes", "synchronous", "--dir", str(tmp_path))
    assert "300 trials" in out and "pass_distances" in out


def test_bench_parts_run():
    out = _run(os.path.join(BENCH, "bench_parts.py"), "stages", "--trials", "120",
               "--repeat", "1")
    assert "residuals, both speeds" in out and " ms" in out
    out = _run(os.path.join(BENCH, "bench_parts.py"), "cv", "--trials", "120", "--repeat", "1")
    assert "leave one subject out" in out and "+ formula" in out
    out = _run(os.path.join(BENCH, "bench_parts.py"), "chunks", "--trials", "120",
               "--repeat", "1")
    assert "working memory" in out and "default" in out


def test_bench_mixed_runs():
    out = _run(os.path.join(BENCH, "bench_mixed.py"), "--n", "2", "--skip-timings")
    assert "wald_test_terms" in out and "mv_test" in out


def test_bench_mixed_scale_runs():
    # the orientreg fit only (MixedLM runs the same child code path)
    out = _run(os.path.join(BENCH, "bench_mixed_scale.py"), "--people", "30", "--tasks", "4",
               "--mixedlm-people")
    assert "orientreg" in out and "converged True" in out and "peak RSS" in out


def test_bench_joint_people_runs():
    out = _run(os.path.join(BENCH, "bench_joint_people.py"), "--n", "2")
    assert "coverage of a new person" in out


def test_bench_clustered_runs():
    out = _run(os.path.join(BENCH, "bench_clustered.py"), "--n", "2")
    assert "mv_test (trials independent)" in out and "subject means (20 obs)" in out


def test_bench_curvetest_runs():
    out = _run(os.path.join(BENCH, "bench_curvetest.py"), "null", "detect", "split", "coverage",
               "--n", "3", "--n-perm", "20")
    assert "groups='subject'" in out and "clusters cover 0.75" in out and "band='max-t'" in out
    assert "subject (cells from pod)" in out and "localisation" in out
