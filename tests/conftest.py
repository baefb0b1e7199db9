"""Fixtures shared by several test modules."""

import os
from pathlib import Path

import pytest

WHEELCHAIR = "wheelchair_propulsion/kinematics_racing_propulsion.c3d"


@pytest.fixture(scope="session")
def wheelchair_c3d():
    """Path of the shared wheelchair recording, or skip with the reason.

    Looked up in ``$ORIENTREG_REALDATA``, else in a ``shared/realdata`` folder
    beside this checkout or beside any folder above it.
    """
    env = os.environ.get("ORIENTREG_REALDATA")
    roots = [Path(env)] if env else []
    roots += [p / "shared" / "realdata" for p in Path(__file__).resolve().parents]
    for root in roots:
        if (root / WHEELCHAIR).is_file():
            return root / WHEELCHAIR
    pytest.skip(
        f"shared recording {WHEELCHAIR} not found (set ORIENTREG_REALDATA to the realdata "
        "directory, or place it at ../shared/realdata beside the checkout)"
    )
