"""Fixtures shared by several test modules."""

from pathlib import Path

import pytest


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
