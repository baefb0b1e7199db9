"""Test-session set-up shared by tests/ and the doctests in orientreg/.

Its presence at the top of the checkout puts the checkout first on
``sys.path``, so that the tests and the doctests import the same copy of
orientreg: the source tree being tested.
"""

import numpy as np
import pytest


@pytest.fixture(autouse=True)
def _doctest_namespace(doctest_namespace):
    doctest_namespace["np"] = np


try:  # orientreg.dask needs the optional extra; without it its doctests are skipped
    import dask.dataframe  # noqa: F401
    import distributed  # noqa: F401
except ImportError:
    collect_ignore = ["orientreg/dask.py"]
