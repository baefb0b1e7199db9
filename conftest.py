"""Test-session set-up shared by tests/ and the doctests in orientreg/.

Its presence at the top of the checkout puts the checkout first on
``sys.path``, so that the tests and the doctests import the same copy of
orientreg: the source tree being tested.
"""

import numpy as np
import pytest


def _example_results():
    """A small fitted model for the examples: 30 trials, ``~ C(g)``, degree 2."""
    import pandas as pd

    from orientreg.model import BezierRegression
    from orientreg.residuals import SlerpResiduals

    rng = np.random.default_rng(1)
    t = np.linspace(0.0, 1.0, 20)
    Z = np.sin(np.pi * t)[None, :, None] * rng.normal(0.2, 0.05, (30, 1, 3))
    Z = Z + 0.01 * np.sin(3 * np.pi * t)[None, :, None] * rng.normal(size=(30, 1, 3))
    trials = pd.DataFrame({"g": ["a", "b", "c"] * 10})
    return BezierRegression.from_formula("~ C(g)", SlerpResiduals(Z, trials=trials)).fit()


def _example_contrast():
    """A contrast curve for the curve-test examples: two groups of 20 trials."""
    import pandas as pd

    from orientreg.curvetest import results_contrast_curve
    from orientreg.model import BezierRegression
    from orientreg.residuals import SlerpResiduals

    rng = np.random.default_rng(0)
    t = np.linspace(0, 1, 11)
    Z = rng.normal(scale=0.1, size=(40, 11, 3)) * np.sin(np.pi * t)[None, :, None]
    Z[20:, :, 0] += 0.5 * np.sin(np.pi * t)
    sr = SlerpResiduals(Z, trials=pd.DataFrame({"g": np.repeat(["a", "b"], 20)}))
    res = BezierRegression.from_formula("~ C(g)", sr).fit()
    return results_contrast_curve(res, {"C(g)": ["a", "b"]})


@pytest.fixture
def example_results():
    """The doctests' small fitted model (30 trials, ``~ C(g)``, degree 2), for tests."""
    return _example_results()


@pytest.fixture(autouse=True)
def _doctest_namespace(doctest_namespace):
    doctest_namespace["np"] = np
    doctest_namespace["_example_results"] = _example_results  # the results' docstrings
    doctest_namespace["_example_contrast"] = _example_contrast  # curvetest's


#: Optional modules some doctests need -> what in an example's source shows that it does:
#: the plot extra, and the C3D extra (reading the wheelchair recording; ``io.read_c3d``'s own
#: example refuses a non-C3D file before it needs ezc3d, so it runs without).
_OPTIONAL_IN_EXAMPLES = {
    "matplotlib": ("matplotlib",),
    "ezc3d": ("read_c3d_cycles(", "wheelchair.load("),
}


def pytest_runtest_setup(item):
    """Skip a doctest whose examples need an optional module that is missing.

    As ``tests/test_plotting.py`` does with ``pytest.importorskip``; the
    modules and their signs are ``_OPTIONAL_IN_EXAMPLES``.
    """
    dtest = getattr(item, "dtest", None)  # set on doctest items only
    if dtest is None:
        return
    for module, signs in _OPTIONAL_IN_EXAMPLES.items():
        if any(sign in ex.source for ex in dtest.examples for sign in signs):
            pytest.importorskip(module)


try:  # orientreg.dask needs the optional extra; without it its doctests are skipped
    import dask.dataframe  # noqa: F401
    import distributed  # noqa: F401
except ImportError:
    collect_ignore = ["orientreg/dask.py"]
