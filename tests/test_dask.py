"""orientreg.dask against the in-memory analysis: the same numbers, to 1e-10.

Oracles: ``orr.error_table`` and ``BezierRegression(...).fit()`` on the same
trials in memory (themselves checked against statsmodels and plain loops in
test_diagnostics.py and test_regression.py).
"""

import contextlib
import warnings

import numpy as np
import pandas as pd
import pytest

dask = pytest.importorskip("dask")
dd = pytest.importorskip("dask.dataframe")
distributed = pytest.importorskip("distributed")
pytest.importorskip("pyarrow")

import orientreg as orr  # noqa: E402
from orientreg import dask as odk  # noqa: E402

TOL = 1e-10
FORMULA = "~ C(task) + height"


@pytest.fixture(scope="module")
def data():
    d = orr.datasets.grasp.load()
    trials = d["trials"]
    keep = trials["subject"].isin(trials["subject"].unique()[:3])
    trials = trials[keep].reset_index(drop=True)
    frame = d["trajectories"]
    frame = frame[frame["trial"].isin(trials["trial"])].reset_index(drop=True)
    return frame, trials


@pytest.fixture(scope="module")
def memory(data):
    frame, trials = data
    ts = orr.TrajectorySet.from_frame(frame, trials=trials)
    sr = ts.slerp_residuals()
    return {
        "ts": ts,
        "table": orr.error_table(ts),
        "cv": orr.error_table(ts, cv="subject"),
        "fit": orr.BezierRegression.from_formula(FORMULA, sr, degree=3).fit(),
    }


@pytest.fixture(scope="module")
def shuffled(data):
    """Rows shuffled, so that every trial spans several of the 5 partitions."""
    frame, trials = data
    rows = frame.sample(frac=1.0, random_state=0).reset_index(drop=True)
    return dd.from_pandas(rows, npartitions=5, sort=False), trials


#: distributed's monitoring, slowed: an idle two-worker cluster with the defaults (20 ms
#: ticks, the statistical profiler on) burns ~5% of a core per worker and ~8% in the client;
#: with these ~1% and ~3% (measured).  Nothing the tests compute depends on them.
QUIET = {"distributed.worker.profile.enabled": False, "distributed.admin.tick.interval": "1s",
         "distributed.admin.system-monitor.interval": "1s"}


@pytest.fixture(scope="module")
def cluster():
    with dask.config.set(QUIET), distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster:
        yield cluster


@pytest.fixture
def client(cluster):
    """A client for one test only: while a client exists, dask 2024.12 warns on every
    named scheduler (the synchronous tests after it would fail under filterwarnings;
    2026.11 does not)."""
    with distributed.Client(cluster) as c:
        yield c


@pytest.fixture
def synchronous():
    with dask.config.set(scheduler="synchronous"):
        yield


def assert_tables_equal(a, b):
    assert isinstance(a, orr.ErrorTable)
    for x, y in ((a.frame, b.frame), (a.cv_frame, b.cv_frame)):
        assert x.index.equals(y.index) and x.columns.equals(y.columns)
        u, v = x.to_numpy(dtype=float), y.to_numpy(dtype=float)
        np.testing.assert_array_equal(np.isnan(u), np.isnan(v))
        np.testing.assert_allclose(u, v, rtol=0, atol=TOL, equal_nan=True)
    assert a.counts.equals(b.counts)
    assert a.cv == b.cv
    assert a.notes == b.notes


def assert_fits_equal(r, m):
    for name in ("params", "bse", "tvalues", "pvalues"):
        x, y = getattr(r, name), getattr(m, name)
        assert list(x.index) == list(y.index) and list(x.columns) == list(y.columns)
        np.testing.assert_allclose(x.to_numpy(), y.to_numpy(), rtol=0, atol=TOL, err_msg=name)
    np.testing.assert_allclose(r.cov_resid.to_numpy(), m.cov_resid.to_numpy(), rtol=0, atol=TOL)
    np.testing.assert_allclose(r.rsquared.to_numpy(), m.rsquared.to_numpy(), rtol=0, atol=TOL)
    np.testing.assert_allclose(r.speed_profile.to_numpy(), m.speed_profile.to_numpy(),
                               rtol=0, atol=TOL)
    assert (r.nobs, r.df_resid, r.df_model) == (m.nobs, m.df_resid, m.df_model)
    a, b = r.conf_int(0.1), m.conf_int(0.1)
    assert a.index.equals(b.index) and a.columns.equals(b.columns)
    np.testing.assert_allclose(a.to_numpy(), b.to_numpy(), rtol=0, atol=TOL)
    assert isinstance(r, orr.BezierRegressionResults)
    a, b = r.cov_params(), m.cov_params()
    assert a.index.equals(b.index) and a.columns.equals(b.columns)
    np.testing.assert_allclose(a.to_numpy(), b.to_numpy(), rtol=0, atol=TOL)
    assert r.k_constant == m.k_constant
    for typ in (None, 2):
        mv_r, mv_m = r.mv_test(typ=typ), m.mv_test(typ=typ)
        assert list(mv_r.results) == list(mv_m.results)
        for term in mv_m.results:
            x, y = mv_r[term]["stat"], mv_m[term]["stat"]
            assert x.index.equals(y.index) and x.columns.equals(y.columns)
            np.testing.assert_allclose(x.to_numpy(dtype=float), y.to_numpy(dtype=float),
                                       rtol=1e-10, atol=TOL, err_msg=term)
    a, b = r.wald_test_terms().table, m.wald_test_terms().table
    assert a.index.equals(b.index)
    np.testing.assert_allclose(a.to_numpy(dtype=float), b.to_numpy(dtype=float),
                               rtol=1e-10, atol=TOL)
    # the summary: every table but the first's Date/Time lines, as text
    sr, sm = r.summary(), m.summary()
    assert len(sr.tables) == len(sm.tables)
    drop = lambda t: [ln for ln in str(t).splitlines() if "Date:" not in ln and "Time:" not in ln]  # noqa: E731
    for x, y in zip(sr.tables, sm.tables):
        assert drop(x) == drop(y)
    assert sr.extra_txt == sm.extra_txt
    np.testing.assert_allclose(r._curve_error_figures(), m._curve_error_figures(),
                               rtol=0, atol=TOL)


def test_aligned_partitions_are_kept(data, memory, synchronous):
    frame, trials = data
    ddf = dd.from_pandas(frame.set_index("trial"), npartitions=4, sort=True)
    dts = odk.from_dask_dataframe(ddf, trials=trials)
    assert not dts.repartitioned and dts.frame.npartitions == 4
    assert_tables_equal(dts.error_table(cv="subject"), memory["cv"])


def test_one_trial_and_empty_partitions(data, memory, synchronous):
    frame, trials = data
    first = frame["trial"] == frame["trial"].iloc[0]
    # its replicate partner lies in the third partition: a pair split across partitions
    cell = trials.set_index("trial").loc[frame["trial"].iloc[0], ["subject", "task"]]
    assert (trials[["subject", "task"]] == cell.to_numpy()).all(axis=1).sum() == 2
    pieces = [frame[first], frame.iloc[:0], frame[~first].iloc[::-1]]
    ddf = dd.from_delayed([dask.delayed(p) for p in pieces], meta=frame.iloc[:0])
    dts = odk.from_dask_dataframe(ddf, trials=trials)
    assert not dts.repartitioned
    assert [len(p) for p in dts._pos] == [1, 0, len(trials) - 1]
    assert_tables_equal(dts.error_table(), memory["table"])
    assert_fits_equal(dts.fit(FORMULA, degree=3), memory["fit"])


def test_trial_table_mismatch_as_in_memory(data, synchronous):
    frame, trials = data
    ddf = dd.from_pandas(frame, npartitions=3, sort=False)
    extra = pd.concat([trials, trials.iloc[:1].assign(trial=10**6)])
    with pytest.raises(ValueError, match=r"trials with no frames: \[1000000\]") as err:
        odk.from_dask_dataframe(ddf, trials=extra)
    with pytest.raises(ValueError) as mem:
        orr.TrajectorySet.from_frame(frame, trials=extra)
    assert str(err.value) == str(mem.value)
    lost = trials["trial"].iloc[2]
    with pytest.raises(ValueError, match=rf"trials missing from the trials table: \[{lost}\]"):
        odk.from_dask_dataframe(ddf, trials=trials[trials["trial"] != lost])
    with pytest.raises(ValueError, match=r"missing columns \['qw'\]"):
        odk.from_dask_dataframe(ddf.drop(columns="qw"), trials=trials)
    dts = odk.from_dask_dataframe(ddf, trials=trials)
    with pytest.raises(ValueError, match="column 'person' not in the trial table"):
        dts.error_table(subject="person")
    with pytest.raises(ValueError, match="n_points"):
        dts.error_table(n_points=2)
    with pytest.raises(ValueError, match="degree"):
        dts.fit("~ 1", degree=1)
    with pytest.raises(ValueError, match="nosuch"):
        dts.fit("~ nosuch")


def test_parquet_directory_lifts_the_trial_table(data, memory, tmp_path, synchronous):
    frame, trials = data
    long = frame.merge(trials[["trial", "subject", "task", "height"]], on="trial")
    rows = long.sample(frac=1.0, random_state=1)
    for i in range(3):
        rows.iloc[i::3].to_parquet(tmp_path / f"part{i}.parquet", index=False)
    dts = odk.read_parquet(str(tmp_path))
    ts = orr.TrajectorySet.from_frame(pd.read_parquet(tmp_path))  # the same dtypes
    # dask reads strings as pyarrow strings with pd.NA, pandas with NaN: values only
    pd.testing.assert_frame_equal(dts.trials, ts.trials, check_dtype=False)
    assert_tables_equal(dts.error_table(degrees=(2, 3)), orr.error_table(ts, degrees=(2, 3)))


def _parquet_layout(frame, layout, where):
    """Parquet files of ``frame`` (sorted by trial) with trials across files (issue 28)."""
    n = len(frame)
    third = frame["trial"].drop_duplicates().iloc[len(frame["trial"].unique()) // 2]
    rows = frame.index[frame["trial"] == third]
    if layout == "cut mid-trial":
        cut = int(rows[len(rows) // 2])
        files = [frame.iloc[:cut], frame.iloc[cut:]]
    elif layout == "alternating rows":
        files = [frame.iloc[0::2], frame.iloc[1::2]]
    else:  # a trial begun in the first file, continued in the third
        half = rows[len(rows) // 2:]
        rest = frame.drop(index=half)
        files = [rest.iloc[: len(rest) // 2], rest.iloc[len(rest) // 2:], frame.loc[half]]
    assert sum(len(f) for f in files) == n
    for i, f in enumerate(files):
        f.to_parquet(where / f"part{i}.parquet", index=False)
    return str(where)


@pytest.mark.parametrize("layout", ["cut mid-trial", "alternating rows", "continued in a third"])
def test_parquet_trials_across_files(layout, data, memory, tmp_path, synchronous):
    """Issue 28: set_index left these partitions unshuffled; a hash shuffle groups them."""
    frame, trials = data
    frame = frame.sort_values(["trial", "time"]).reset_index(drop=True)
    dts = odk.read_parquet(_parquet_layout(frame, layout, tmp_path), trials=trials)
    assert dts.repartitioned and dts.trials.index.equals(memory["ts"].trials.index)
    assert_fits_equal(dts.fit(FORMULA, degree=3), memory["fit"])


def test_trial_ids_of_two_types_across_files(data, tmp_path, synchronous):
    frame, _ = data
    ids = frame["trial"].unique()
    a = frame[frame["trial"].isin(ids[:3])]
    b = frame[frame["trial"].isin(ids[3:6])].astype({"trial": str})
    a.to_parquet(tmp_path / "a.parquet", index=False)
    b.to_parquet(tmp_path / "b.parquet", index=False)
    with pytest.raises(ValueError, match=r"column 'trial' holds trial ids of several types "
                                         r".*give every file one type"):
        odk.read_parquet(str(tmp_path))


def test_lazy_residuals_and_prediction(data, memory, synchronous):
    frame, trials = data
    dts = odk.from_dask_dataframe(dd.from_pandas(frame, npartitions=3, sort=False),
                                  trials=trials)
    for speed in ("empirical", "average"):
        lazy = dts.slerp_residuals(n_points=20, speed=speed)
        assert isinstance(lazy, dd.DataFrame)
        got = lazy.compute().sort_index()  # partition order after a shuffle
        sr = memory["ts"].slerp_residuals(n_points=20, speed=speed)
        assert got.index.equals(sr.trials.index)
        np.testing.assert_allclose(got.iloc[:, 2:].to_numpy().reshape(-1, 20, 3), sr.tangent,
                                   rtol=0, atol=TOL)
        np.testing.assert_array_equal(got["n_frames"], sr.trials["n_frames"])
    res = dts.fit(FORMULA, degree=3)
    new = trials.iloc[::7]
    want = memory["fit"].predict(new)
    np.testing.assert_allclose(res.predict(new), want, rtol=0, atol=TOL)
    lazy = res.predict(dd.from_pandas(new, npartitions=2))
    np.testing.assert_allclose(lazy.compute(), want, rtol=0, atol=TOL)
    mem = memory["fit"]
    start, end = [0, 0, 0, 1.0], [0, 0.6, 0, 0.8]
    np.testing.assert_allclose(res.predict_trajectory(new, start, end, n_frames=11),
                               mem.predict_trajectory(new, start, end, n_frames=11),
                               rtol=0, atol=TOL)
    np.testing.assert_allclose(res.simulate(new, start, end, 3, seed=2, within=False),
                               mem.simulate(new, start, end, 3, seed=2, within=False),
                               rtol=0, atol=TOL)
    levels = sorted(trials["task"].unique())[:2]
    a, b = res.contrast_curve({"C(task)": levels}), mem.contrast_curve({"C(task)": levels})
    np.testing.assert_allclose(a.effect, b.effect, rtol=0, atol=TOL)
    np.testing.assert_allclose(a.simultaneous_upper, b.simultaneous_upper, rtol=0, atol=TOL)
    # another basis: the B-spline fit equals the in-memory one too
    sr = memory["ts"].slerp_residuals()
    got = dts.fit(FORMULA, degree=3, basis="bspline", n_knots=2)
    want = orr.BezierRegression.from_formula(FORMULA, sr, degree=3, basis="bspline",
                                             n_knots=2).fit()
    for name in ("params", "bse", "pvalues"):
        np.testing.assert_allclose(getattr(got, name), getattr(want, name), rtol=0, atol=TOL)
    np.testing.assert_allclose(got.mv_test()["C(task)"]["stat"].to_numpy(dtype=float),
                               want.mv_test()["C(task)"]["stat"].to_numpy(dtype=float),
                               rtol=1e-10, atol=TOL)
    # what needs per-trial curves says so
    for what, call in (("fittedvalues", lambda: res.fittedvalues),
                       ("fittedvalues", lambda: res.predict()),
                       ("resid", lambda: res.get_robustcov_results("HC1")),
                       ("residual curves", lambda: res.curve_errors()),
                       ("within-curve bootstrap", lambda: res.simulate(new, start, end, 2))):
        with pytest.raises(ValueError, match=f"{what}.*does not keep"):
            call()


def test_cli_report_on_parquet(data, memory, tmp_path, capsys):
    from orientreg import cli

    frame, trials = data
    long = frame.merge(trials[["trial", "subject", "task"]], on="trial")
    long.to_parquet(tmp_path / "frames.parquet", index=False)
    code = cli.main(["report", "--data", str(tmp_path / "frames.parquet"), "--scheduler",
                     "synchronous", "--cv", "subject", "--quiet"])
    out = capsys.readouterr().out
    assert code == 0
    assert memory["table"].summary().as_text() in out
    assert memory["cv"].summary().as_text() in out
    assert cli.main(["report", "--data", "x.csv", "--scheduler", "synchronous"]) == 2
    assert "--scheduler needs parquet" in capsys.readouterr().err



MIXED = "~ C(task) + height"


def assert_mixed_equal(r, m, tol):
    assert isinstance(r, orr.MixedBezierRegressionResults)
    for name in ("params", "bse", "tvalues", "cov_resid"):
        x, y = getattr(r, name), getattr(m, name)
        assert x.index.equals(y.index) and x.columns.equals(y.columns)
        np.testing.assert_allclose(x.to_numpy(), y.to_numpy(), rtol=tol, atol=tol, err_msg=name)
    assert list(r.cov_re) == list(m.cov_re)
    for g in m.cov_re:
        np.testing.assert_allclose(r.cov_re[g], m.cov_re[g], rtol=tol, atol=tol, err_msg=g)
        np.testing.assert_allclose(r.random_effects[g], m.random_effects[g], rtol=tol, atol=tol)
    assert r.llf == pytest.approx(m.llf, rel=1e-12, abs=tol)
    a, b = r.wald_test_terms().table, m.wald_test_terms().table
    assert a.index.equals(b.index) and a.columns.equals(b.columns)
    assert (a["level"] == b["level"]).all() and (a["method"] == b["method"]).all()
    num = [c for c in a.columns if c not in ("level", "method")]
    np.testing.assert_allclose(a[num].to_numpy(float), b[num].to_numpy(float), rtol=tol, atol=tol)
    np.testing.assert_allclose(r.speed_profile, m.speed_profile, rtol=0, atol=TOL)
    np.testing.assert_allclose(r.fittedvalues, m.fittedvalues, rtol=tol, atol=tol)
    assert r.method == m.method and r.converged and m.converged
    assert r.boundary == m.boundary and r.nobs == m.nobs


@pytest.mark.parametrize("groups", [["subject", "subject:task"], "subject"])
def test_fit_mixed_equals_memory(groups, data, memory, synchronous):
    """Shuffled rows, trials and cells spanning partitions: the same sufficient statistics,
    starting values and (RE)ML criterion to rounding; the ML estimates to 1e-8 (the
    REML ones, on this 3-subject fit at the boundary, to the optimiser's tolerance)."""
    from orientreg.mixed import MixedBezierRegression

    frame, trials = data
    rows = frame.sample(frac=1.0, random_state=0).reset_index(drop=True)
    dts = odk.from_dask_dataframe(dd.from_pandas(rows, npartitions=5, sort=False), trials=trials)
    mem = MixedBezierRegression.from_formula(MIXED, memory["ts"].slerp_residuals(), groups=groups)
    res = dts.fit_mixed(MIXED, groups=groups, reml=False)
    _, cell, _, n_cell = mem._cells()
    part = np.empty(len(trials), dtype=int)
    for i, pos in enumerate(dts._pos):
        part[pos] = i
    if n_cell < len(trials):  # cells span partitions: their sums are joined by key
        assert (pd.Series(part).groupby(cell).nunique() > 1).any()
    a, b = res.model._stats, mem._stats
    for name in ("n_c", "ybar", "xbar", "Wxx", "Wxy", "Wyy", "Qxx", "Qxy", "Qyy", "y_is", "x_is",
                 "m_is", "sizes"):
        x, y = getattr(a, name), getattr(b, name)
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-13 * max(np.abs(y).max(), 1.0), err_msg=name)
    for x, y in zip(res.model._start(), mem._start()):
        if y is not None:
            np.testing.assert_allclose(x, y, rtol=0, atol=1e-13)
    covs = [c.to_numpy() for c in res.cov_re.values()]
    for reml in (True, False):
        assert res.model.loglike(covs, res.cov_resid, reml=reml) == pytest.approx(
            mem.loglike(covs, res.cov_resid, reml=reml), rel=1e-13)
    want = mem.fit(reml=False)
    assert_mixed_equal(res, want, 1e-8)
    new = trials.iloc[::9]
    for kind in ("marginal", "conditional"):
        np.testing.assert_allclose(res.predict(new, kind=kind), want.predict(new, kind=kind),
                                   rtol=0, atol=1e-8)
    np.testing.assert_allclose(res.prediction_cov(new), want.prediction_cov(new), rtol=0, atol=1e-8)
    assert "Wald tests of terms" in res.summary().as_text()
    start, end = [0, 0, 0, 1.0], [0, 0.6, 0, 0.8]
    # not compared draw by draw: simulate factors the covariances by eigh, whose
    # eigenvectors' signs need not follow a perturbation of 1e-16
    assert res.simulate(new, start, end, 2, seed=1, within=False).shape == (2, len(new), 50, 4)
    for what, call in (("resid", lambda: res.resid),
                       ("curve_errors", lambda: res.curve_errors()),
                       ("curve_errors", lambda: res.error()),
                       ("within-curve bootstrap", lambda: res.simulate(new, start, end, 2)),
                       ("within-curve bootstrap", lambda: res.prediction_band(new, n_sims=10))):
        with pytest.raises(ValueError, match=f"{what}.*fit_mixed does not keep"):
            call()
    with pytest.raises(ValueError, match="names column.*'person'"):
        dts.fit_mixed(MIXED, groups=["person"])
    if n_cell < len(trials):  # REML, default stopping rule: equal to the optimiser's tolerance
        reml, want = dts.fit_mixed(MIXED, groups=groups), mem.fit()
        assert_mixed_equal(reml, want, 1e-5)


@pytest.mark.parametrize("bins,gather", [(4096, 65536), (4, 0), (16, 5)])
def test_exact_medians_equal_numpy(bins, gather, synchronous, monkeypatch):
    # the selection (count and range, histograms, the middle bins' values) against
    # numpy.median, exactly; small bins and gather limits force several levels
    monkeypatch.setattr(odk, "_MEDIAN_BINS", bins)
    monkeypatch.setattr(odk, "_MEDIAN_GATHER", gather)
    rng = np.random.default_rng(bins)
    kinds = [lambda m: rng.standard_normal((m, 2)),  # continuous
             lambda m: rng.integers(0, 4, (m, 2)).astype(float),  # heavy ties
             lambda m: np.exp(5 * rng.standard_normal((m, 2)))]  # a long tail
    for draw in kinds:
        sizes = [0, 1, 57, 200, 31]  # an empty partition too
        vals = [draw(m) for m in sizes]
        codes = [rng.integers(-1, 5, m) for m in sizes]  # -1: in no series; group 4 may be empty
        codes[2][:] = np.where(codes[2] == 4, 3, codes[2])
        blocks = [dask.delayed(v) for v in vals]
        req = [[(0, c, 0), (1, np.zeros(len(c), dtype=np.intp), 5)] for c in codes]
        med, cnt = odk._exact_medians(blocks, req, 6)
        V, C = np.concatenate(vals), np.concatenate(codes)
        want = [np.median(V[C == g, 0]) if (C == g).any() else np.nan for g in range(5)]
        np.testing.assert_array_equal(med, want + [np.median(V[:, 1])])
        np.testing.assert_array_equal(cnt, [np.sum(C == g) for g in range(5)] + [len(V)])


def _split_layout(frame, trials, layout):
    """Partitions cutting through subjects and (subject, task) cells; covariates in the frame."""
    long = frame.merge(trials[["trial", "subject", "task"]], on="trial")
    ids = np.sort(trials["trial"].to_numpy())
    if layout == "interleaved":  # overlapping id ranges: every cell spans partitions
        groups = [ids[i::3] for i in range(3)]
    else:  # disjoint id ranges cut inside subjects, and an empty partition
        groups = [ids[:41], ids[41:42], ids[:0], ids[42:97], ids[97:]]
    pieces = [long[long["trial"].isin(g)] for g in groups]
    return long, dd.from_delayed([dask.delayed(p) for p in pieces], meta=long.iloc[:0])


@pytest.mark.parametrize("layout", ["interleaved", "blocks"])
def test_table_keeps_every_per_trial_array_on_the_workers(layout, data, monkeypatch, synchronous):
    """The trial table, positions, codes and distances never reach the client.

    Opening with the covariates in the frame and running every kind of table
    must not build the trial table or the positions on the client (both
    properties fail here); the tables equal the in-memory ones, with
    subjects, replicate pairs and (group, fold) cells split across partitions.
    """
    frame, trials = data
    long, ddf = _split_layout(frame, trials, layout)
    ts = orr.TrajectorySet.from_frame(long)

    def fail(self):
        raise AssertionError("a per-trial array was built on the client")

    monkeypatch.setattr(odk.DaskTrajectorySet, "trials", property(fail))
    monkeypatch.setattr(odk.DaskTrajectorySet, "_pos", property(fail))
    dts = odk.from_dask_dataframe(ddf)
    assert not dts.repartitioned and dts._trials is None
    for cv in ("subject", "task", 4):  # each gives the in-sample table too
        assert_tables_equal(dts.error_table(cv=cv, degrees=(2, 3)),
                            orr.error_table(ts, cv=cv, degrees=(2, 3)))
    assert dts._trials is None


def test_table_labels_missing_on_a_worker(data, synchronous):
    frame, trials = data
    long, ddf = _split_layout(frame, trials.assign(subject=trials["subject"].where(
        trials["trial"] != trials["trial"].max())), "blocks")
    dts = odk.from_dask_dataframe(ddf)
    with pytest.raises(ValueError, match=rf"subject is missing for trials \[{trials['trial'].max()}\]"):
        dts.error_table()
    with pytest.raises(ValueError, match="column 'person' not in the trial table"):
        dts.error_table(subject="person")
    with pytest.raises(ValueError, match="k-fold cross-validation needs 2 <= k"):
        dts.error_table(task="subject", cv=10**6)


def test_scan_of_sorted_rows_lifts_as_groupby():
    # the sorted-rows lift (no hash, no sort) against the groupby one it replaces:
    # a column varying inside one trial only, missing values (equal to one
    # another within a trial), strings with NA, a categorical, text trial ids
    frame = pd.DataFrame({
        "trial": ["a", "a", "a", "b", "b", "c", "d", "d"], "time": np.arange(8.0),
        "qx": 0.0, "qy": 0.0, "qz": 0.0, "qw": 1.0,
        "const": [1, 1, 1, 2, 2, 3, 4, 4],
        "varies": [1.0, 1.0, 1.0, 2.0, 2.5, 3.0, 4.0, 4.0],
        "nan": [np.nan, np.nan, np.nan, 1.0, 1.0, np.nan, 2.0, 2.0],
        "half_nan": [np.nan, 1.0, 1.0, 1.0, 1.0, 1.0, 2.0, 2.0],
        "text": pd.array(["x", "x", "x", pd.NA, pd.NA, "y", "z", "z"], dtype="string"),
        "cat": pd.Categorical(["u", "u", "u", "v", "v", "u", "w", "w"]),
    })
    lift = ("time", ("qx", "qy", "qz", "qw"))
    for part in (frame, frame.iloc[:0], frame.assign(trial=frame["trial"].map(ord))):
        ids, table = odk._scan(part, "trial", lift)
        shuffled = part.iloc[::-1]  # not sorted: the groupby path
        want_ids, want = odk._scan(shuffled, "trial", lift)
        pd.testing.assert_index_equal(ids, want_ids)
        if not len(part):
            assert table is None and want is None
            continue
        assert list(table.columns) == ["const", "nan", "text", "cat"]
        pd.testing.assert_frame_equal(table, want)


# ------------------------------------------------ on the LocalCluster (last, together)
# The module-scoped cluster starts at the first of these and stops at the end of the
# module: here, its two worker processes (and their idle ticks) live only while these run.

def test_cluster_table_and_fit(client, shuffled, memory):
    """Processes, trials spanning partitions, rows shuffled: every cell and estimate."""
    ddf, trials = shuffled
    dts = odk.from_dask_dataframe(ddf, trials=trials)
    assert dts.repartitioned
    assert dts.trials.index.equals(memory["ts"].trials.index)
    # cv="subject" gives the in-sample table too (.frame); cv=None runs in the tests above
    assert_tables_equal(dts.error_table(cv="subject"), memory["cv"])
    assert_fits_equal(dts.fit(FORMULA, degree=3), memory["fit"])
    want = orr.MixedBezierRegression.from_formula(MIXED, memory["ts"].slerp_residuals(),
                                                  groups=["subject", "subject:task"]).fit(reml=False)
    assert_mixed_equal(dts.fit_mixed(MIXED, reml=False), want, 1e-8)


def test_parquet_trial_across_files_on_a_cluster(client, data, memory, tmp_path):
    frame, trials = data
    frame = frame.sort_values(["trial", "time"]).reset_index(drop=True)
    dts = odk.read_parquet(_parquet_layout(frame, "cut mid-trial", tmp_path), trials=trials)
    assert dts.repartitioned
    assert_tables_equal(dts.error_table(degrees=(2, 3)),
                        orr.error_table(memory["ts"], degrees=(2, 3)))


@contextlib.contextmanager
def synchronous_beside(client):
    """The synchronous scheduler while ``client`` is active: the point of the test
    below, on which dask 2024.12 warns (2026.11 does not)."""
    with dask.config.set(scheduler="synchronous"), warnings.catch_warnings():
        warnings.filterwarnings("ignore", "Running on a single-machine scheduler when a "
                                "distributed client is active", UserWarning)
        yield


def test_simulate_reproducible_across_schedulers(data, memory, client):
    frame, trials = data
    with synchronous_beside(client):  # the shuffle is planned for this scheduler
        dts = odk.from_dask_dataframe(dd.from_pandas(frame, npartitions=3, sort=False),
                                      trials=trials)
        res = dts.fit(FORMULA, degree=2)
    new = dd.from_pandas(trials.iloc[:40], npartitions=4)
    on_cluster = res.simulate_control_points(new, n_sims=30, seed=5).compute()
    with synchronous_beside(client):
        local = res.simulate_control_points(new, n_sims=30, seed=5).compute()
    np.testing.assert_array_equal(on_cluster, local)
    # partition i draws from the i-th spawned stream: a plain loop as the oracle
    mean = res.predict(trials.iloc[:40]).reshape(40, -1)
    w, V = np.linalg.eigh(res.cov_resid.to_numpy())
    L = V * np.sqrt(np.clip(w, 0.0, None))
    ss = np.random.SeedSequence(5).spawn(4)
    start = 0
    for i, part in enumerate(new.to_delayed()):
        m = len(part.compute())
        z = np.random.default_rng(ss[i]).standard_normal((m, 30, 3))
        want = mean[start:start + m, None, :] + z @ L.T
        np.testing.assert_allclose(on_cluster[start:start + m].reshape(m, 30, 3), want,
                                   rtol=0, atol=1e-14)
        start += m
    draws = res.simulate_control_points(trials.iloc[:1], n_sims=4000, seed=0).reshape(4000, 3)
    scale = np.abs(res.cov_resid.to_numpy()).max()
    np.testing.assert_allclose(np.cov(draws.T), res.cov_resid, atol=0.1 * scale)
