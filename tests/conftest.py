"""Fixtures shared by several test modules."""

from pathlib import Path

import pytest

# run in a throwaway numpy < 2 environment with spm1d (GPL), never by the suite
collect_ignore = ["results/spm1d_oracle.py"]


@pytest.fixture(scope="session")
def wheelchair_c3d():
    """Path of the wheelchair recording shipped in ``orientreg.datasets.wheelchair``."""
    from orientreg.datasets import wheelchair

    return Path(wheelchair.path())


@pytest.fixture(scope="session")
def opensim_run():
    """``run(script, *args)``: a Python script run with OpenSim in a child process, its last
    stdout line parsed as JSON.  A child, because OpenSim's SWIG wrappers and ezc3d's clash
    in one interpreter (ezc3d's writer fails after ``import opensim``).  Skips when OpenSim
    (an optional test dependency: ``pip install opensim``) is not installed."""
    import importlib.util
    import json
    import subprocess
    import sys

    if importlib.util.find_spec("opensim") is None:
        pytest.skip("OpenSim is not installed (pip install opensim)")

    def run(script, *args):
        proc = subprocess.run([sys.executable, "-c", script, *map(str, args)],
                              capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, proc.stderr[-2000:]
        return json.loads(proc.stdout.strip().splitlines()[-1])

    return run


@pytest.fixture
def dense_information():
    """The expected ML information of a mixed model's covariances, by dense matrices:
    ``0.5 tr(V^-1 dV_a V^-1 dV_b)`` over the lower-triangle elements of each level's
    covariance (``covs``: one per grouping term, then the residual), from the
    ``N p x N p`` covariance of all trials (the oracle of ``orientreg._reml.information``)."""
    import numpy as np

    def information(mod, covs):
        N, p = mod.nobs, mod.k_endog
        Z = [(c[:, None] == np.arange(n)).astype(float) for c, n in zip(mod.group_codes, mod.n_groups)]
        mats = [z @ z.T for z in Z] + [np.eye(N)]
        V = sum(np.kron(M, S) for M, S in zip(mats, covs))
        Vi = np.linalg.inv(V)
        dV = []
        for M in mats:
            for a, b in zip(*np.tril_indices(p)):
                E = np.zeros((p, p))
                E[a, b] = E[b, a] = 1.0
                dV.append(Vi @ np.kron(M, E))
        return np.array([[0.5 * np.sum(A * B.T) for B in dV] for A in dV])

    return information
