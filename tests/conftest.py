"""Fixtures shared by several test modules."""

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def wheelchair_c3d():
    """Path of the wheelchair recording shipped in ``orientreg.datasets.wheelchair``."""
    from orientreg.datasets import wheelchair

    return Path(wheelchair.path())
