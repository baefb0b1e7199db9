"""Tests for orientreg.coverage.prediction_coverage: folds, counting, the fast path."""

import numpy as np
import pandas as pd
import pytest

import orientreg as orr
from orientreg.bands import PredictionBand
from orientreg.model import BezierRegression
from orientreg.residuals import SlerpResiduals


def small_data(seed=0, n_sub=5, per=12):
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, 15)
    subject = np.repeat(np.arange(n_sub), per)
    task = np.tile(["a", "b", "c"], n_sub * per // 3)
    person = rng.normal(0, 0.04, (n_sub, 1, 3))[subject]
    amp = 0.2 + 0.1 * (task == "b")[:, None, None] + person + rng.normal(0, 0.02, (len(task), 1, 3))
    Z = np.sin(np.pi * t)[None, :, None] * amp
    Z = Z + 0.01 * np.sin(3 * np.pi * t)[None, :, None] * rng.normal(size=(len(task), 1, 3))
    return SlerpResiduals(Z, trials=pd.DataFrame({"subject": subject, "task": task}))


class _FixedBandResults:
    """Results whose band is the training mean curve +- a fixed width (no randomness)."""

    def __init__(self, train, width):
        self.train, self.width = train, width

    def prediction_band(self, exog, level, kind, n_sims, seed):
        m = len(exog)
        mean = np.broadcast_to(self.train.tangent.mean(axis=0), (m,) + self.train.tangent.shape[1:])
        w = self.width * level
        return PredictionBand(self.train.t, mean, mean - w, mean + w, level, kind)


def test_counts_match_a_plain_loop_and_folds_leave_one_subject_out():
    sr = small_data()
    seen = []

    def fit(train):
        seen.append(sorted(set(train.trials["subject"])))
        return _FixedBandResults(train, 0.08)

    cov = orr.prediction_coverage(fit, sr, cv="subject", level=(0.5, 0.9), kind="pointwise", n_sims=10)
    assert seen == [[s for s in range(5) if s != f] for f in range(5)]
    for level in (0.5, 0.9):
        pw, whole = [], []
        for f in range(5):  # the oracle: a plain loop over held-out trials
            train = sr.select((sr.trials["subject"] != f).to_numpy())
            mean = train.tangent.mean(axis=0)
            for i in np.flatnonzero(sr.trials["subject"].to_numpy() == f):
                inside = np.abs(sr.tangent[i, 1:-1] - mean[1:-1]) <= 0.08 * level + 1e-12
                pw.append(inside.mean())
                whole.append(inside.all())
        row = cov.frame.loc[("pointwise", level)]
        assert row["pointwise"] == pytest.approx(np.mean(pw), abs=1e-12)
        assert row["whole curve"] == pytest.approx(np.mean(whole), abs=1e-12)
        per_fold = np.array(whole).reshape(5, 12).mean(axis=1)
        assert row["whole curve, fold min"] == pytest.approx(per_fold.min())
        assert row["whole curve, fold max"] == pytest.approx(per_fold.max())
    text = cov.summary().as_text()
    assert "leave one subject out" in text and "pointwise 0.9" in text


class _NoFastPath:
    """The same results without simulate_curves: coverage calls prediction_band."""

    def __init__(self, res):
        self._res = res
        self.model = res.model

    def prediction_band(self, *args, **kwargs):
        return self._res.prediction_band(*args, **kwargs)


def test_fast_path_equals_one_band_per_kind_and_level():
    sr = small_data(1)
    kw = dict(cv="task", level=(0.8, 0.95), kind=("pointwise", "simultaneous"), n_sims=300, seed=3)
    fast = orr.prediction_coverage("~ C(subject)", sr, **kw)
    slow = orr.prediction_coverage(
        lambda train: _NoFastPath(BezierRegression.from_formula("~ C(subject)", train).fit()), sr, **kw)
    pd.testing.assert_frame_equal(fast.frame, slow.frame, rtol=0, atol=0)
    res = BezierRegression.from_formula("~ C(subject)", sr).fit()
    again = orr.prediction_coverage(res, sr, **kw)  # a fitted model refits with its formula
    pd.testing.assert_frame_equal(fast.frame, again.frame)


def test_bad_input():
    sr = small_data()
    with pytest.raises(ValueError, match="no such column"):
        orr.prediction_coverage("~ 1", sr, cv="person")
    with pytest.raises(ValueError, match="at least two folds"):
        orr.prediction_coverage("~ 1", sr, cv=np.zeros(len(sr)))
    with pytest.raises(ValueError, match="kind"):
        orr.prediction_coverage("~ 1", sr, kind="whole")
    with pytest.raises(ValueError, match="model_or_formula"):
        orr.prediction_coverage(3, sr)
