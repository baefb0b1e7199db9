"""Tests of orientreg.plotting: figures, their axes and scales, and the missing-extra message."""

import sys

import pytest

matplotlib = pytest.importorskip("matplotlib")  # the plot extra
matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from scipy import stats  # noqa: E402
from scipy.spatial.transform import Rotation, Slerp  # noqa: E402

from orientreg import plotting  # noqa: E402
from orientreg.residuals import SlerpResiduals  # noqa: E402


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def _curves(n=12, m=50, seed=0):
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, m)
    P = np.array([0.3, -0.5, 0.2]) + 0.1 * rng.standard_normal((n, 3))
    u = t[None, :, None]
    Z = 4 * u * (1 - u) * P[:, None, :] / 2  # degree 2: halfway to P at t = 1/2
    return Z, P


def _sr(n=12):
    Z, _ = _curves(n)
    t = np.linspace(0.0, 1.0, Z.shape[1])
    a = np.linspace(1.8, 3.0, n)
    b = np.linspace(3.0, 1.8, n)
    trials = pd.DataFrame(
        {"task": np.repeat(["t1", "t2", "t3"], n // 3), "beta_a": a, "beta_b": b},
        index=pd.Index(np.arange(n) + 100, name="trial"),
    )
    return SlerpResiduals(Z, trials=trials, speed="empirical",
                          alpha=stats.beta.cdf(t, a[:, None], b[:, None]))


def _equiscaled(fig):
    axes = fig.axes[:3]
    lims = [ax.get_xlim() for ax in axes] + [ax.get_ylim() for ax in axes]
    assert all(np.allclose(lim, lims[0], rtol=0, atol=1e-12) for lim in lims)
    assert np.isclose(lims[0][0], -lims[0][1])  # centred on the origin
    assert all(ax.get_aspect() == 1.0 for ax in axes)
    return lims[0][1]


def test_residuals_three_equiscaled_views_from_array():
    Z, _ = _curves()
    fig = plotting.plot_residuals(Z)
    assert isinstance(fig, matplotlib.figure.Figure)
    assert [ax.get_title() for ax in fig.axes] == ["view along z", "view along y", "view along x"]
    assert [(ax.get_xlabel()[0], ax.get_ylabel()[0]) for ax in fig.axes] == [
        ("x", "y"), ("x", "z"), ("y", "z")]
    lim = _equiscaled(fig)
    assert np.max(np.abs(Z)) <= lim < 1.2 * np.max(np.abs(Z))
    # the drawn segments are the curves' projections (view along x shows y, z)
    seg = fig.axes[2].collections[0].get_segments()
    assert len(seg) == Z.shape[0]
    np.testing.assert_allclose(seg[3], Z[3][:, [1, 2]], atol=1e-12)


def test_residuals_from_slerp_residuals_by_column_has_legend():
    fig = plotting.plot_residuals(_sr(), by="task")
    _equiscaled(fig)
    legend = fig.axes[-1].get_legend()
    assert [t.get_text() for t in legend.get_texts()] == ["t1", "t2", "t3"]
    colors = fig.axes[0].collections[0].get_colors()
    assert len({tuple(c) for c in np.round(colors, 6)}) == 3


def test_residuals_draw_on_given_axes_and_check_input():
    fig, axes = plt.subplots(1, 3)
    assert plotting.plot_residuals(_curves()[0], ax=axes) is fig
    with pytest.raises(ValueError, match="sequence of 3"):
        plotting.plot_residuals(_curves()[0], ax=axes[:2])
    with pytest.raises(ValueError, match="shape"):
        plotting.plot_residuals(np.zeros((3, 5, 2)))
    with pytest.raises(ValueError, match="'nope' is not a column"):
        plotting.plot_residuals(_sr(), by="nope")
    bad = _curves()[0]
    bad[0, 3, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        plotting.plot_residuals(bad)


def test_control_points_level_means_and_curves():
    Z, P = _curves()
    labels = np.repeat(["a", "b"], 6)
    fig = plotting.plot_control_points(P[:, None, :], by=labels)
    _equiscaled(fig)
    ax = fig.axes[0]  # view along z: x, y
    means = ax.collections[1].get_offsets()  # second scatter: the level means
    expect = np.array([P[:6, :2].mean(0), P[6:, :2].mean(0)])
    np.testing.assert_allclose(means, expect, atol=1e-12)
    # the mean curve of a level peaks at half its mean control point (degree 2)
    line = ax.get_lines()[0].get_xydata()
    np.testing.assert_allclose(line[25], expect[0] * 4 * (25 / 49) * (24 / 49) / 2, atol=1e-12)


def test_control_points_from_slerp_residuals_fits_the_degree():
    sr = _sr()
    fig = plotting.plot_control_points(sr, by="task", degree=3)
    assert "degree 3" in fig.texts[0].get_text()  # suptitle
    # two control points -> two per-trial scatters and two mean scatters per view
    assert len(fig.axes[1].collections) == 4


def test_control_points_of_bspline_curves_use_their_basis():
    from orientreg.bezier import BezierCurves

    sr = _sr()
    curves = BezierCurves.fit(sr, degree=3, basis="bspline", n_knots=2)
    fig = plotting.plot_control_points(curves, by="task")
    assert "bspline" in fig.texts[0].get_text()
    mean = curves.control_points[sr.trials["task"].to_numpy() == "t1"].mean(axis=0)
    t = np.linspace(0.0, 1.0, 50)
    expect = BezierCurves(mean[None], degree=3, t=t, basis="bspline", n_knots=2).evaluate()[0]
    line = fig.axes[2].get_lines()[0].get_xydata()  # view along x: y, z
    np.testing.assert_allclose(line, expect[:, [1, 2]], atol=1e-12)


def test_speed_profiles_with_beta_fits():
    sr = _sr()
    fig = plotting.plot_speed_profiles(sr)
    a0, a1 = fig.axes
    assert len(a0.collections) == 2  # observed + Beta fit
    fits = a0.collections[1].get_segments()
    x, y = fits[4][:, 0], fits[4][:, 1]
    a, b = sr.trials.beta_a.iloc[4], sr.trials.beta_b.iloc[4]
    np.testing.assert_allclose(y, stats.beta.cdf(x, a, b), atol=1e-12)
    np.testing.assert_allclose(a0.get_lines()[0].get_ydata(), sr.alpha.mean(0), atol=1e-12)
    assert a1.get_ylabel().startswith("angular speed")
    # explicit profiles, one BetaSpeedProfile for all, and the checks
    from orientreg.speed import BetaSpeedProfile

    fig = plotting.plot_speed_profiles(sr.alpha, beta=BetaSpeedProfile(2.0, 2.0))
    assert len(fig.axes[0].collections[1].get_segments()) == sr.n_trials
    with pytest.raises(ValueError, match="one \\(a, b\\)"):
        plotting.plot_speed_profiles(sr.alpha, beta=([1.0, 2.0], [1.0, 2.0]))
    with pytest.raises(ValueError, match="no speed profiles"):
        plotting.plot_speed_profiles(SlerpResiduals(np.zeros((2, 5, 3))))


def _trajectory(n, c, start, end, rng=None):
    """slerp(start, end, u) * exp(4u(1-u) c) on n frames, with scipy."""
    u = np.linspace(0.0, 1.0, n)
    path = Slerp([0.0, 1.0], Rotation.from_quat([start, end]))(u)
    res = Rotation.from_rotvec(4 * u[:, None] * (1 - u[:, None]) * np.asarray(c))
    return (path * res).as_quat()


def test_prediction_angle_from_slerp_matches_scipy():
    start = Rotation.from_rotvec([0.1, 0.0, 0.0]).as_quat()
    end = Rotation.from_rotvec([0.4, 0.9, -0.2]).as_quat()
    c = np.array([0.0, 0.0, 0.25])
    mean = _trajectory(51, c, start, end)
    rng = np.random.default_rng(1)
    sims = [_trajectory(int(rng.integers(30, 60)), c + 0.05 * rng.standard_normal(3), start, end)
            for _ in range(40)]
    fig = plotting.plot_prediction(mean, sims, observed=sims[:3], levels=(0.5, 0.9), n_grid=51)
    a0, a1 = fig.axes
    pred0 = a0.get_lines()[-1].get_ydata()
    # rotation from the start, by scipy
    oracle = (Rotation.from_quat(mean[:1]).inv() * Rotation.from_quat(mean)).magnitude()
    np.testing.assert_allclose(pred0, oracle, atol=1e-10)
    pred1 = a1.get_lines()[-1].get_ydata()
    assert pred1[0] == pytest.approx(0.0, abs=1e-12) and pred1[-1] == pytest.approx(0.0, abs=1e-10)
    # near the middle the deviation is close to |c| (speed profile nearly uniform)
    assert pred1[25] == pytest.approx(np.linalg.norm(c), rel=0.1)
    assert len(a1.collections) == 2  # two bands
    labels = [t.get_text() for t in a1.get_legend().get_texts()]
    assert labels == ["90% of 40 simulations", "50% of 40 simulations", "3 observed", "prediction"]


def test_prediction_checks_input():
    with pytest.raises(ValueError, match="one trajectory"):
        plotting.plot_prediction(np.tile([0, 0, 0, 1.0], (2, 5, 1)))
    with pytest.raises(ValueError, match="levels"):
        plotting.plot_prediction(np.tile([0, 0, 0, 1.0], (5, 1)), levels=(1.5,))
    with pytest.raises(ValueError, match=r"simulations\[0\]"):
        plotting.plot_prediction(np.tile([0, 0, 0, 1.0], (5, 1)), simulations=[np.zeros((5, 3))])


def test_missing_matplotlib_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    monkeypatch.setitem(sys.modules, "matplotlib.pyplot", None)
    with pytest.raises(ImportError, match=r'pip install "orientreg\[plot\]"'):
        plotting.plot_residuals(_curves()[0])


def test_inputs_not_modified():
    sr = _sr()
    before = (sr.tangent.copy(), sr.trials.copy(), sr.alpha.copy())
    plotting.plot_residuals(sr, by="task")
    plotting.plot_control_points(sr, by="task")
    plotting.plot_speed_profiles(sr)
    np.testing.assert_array_equal(sr.tangent, before[0])
    pd.testing.assert_frame_equal(sr.trials, before[1])
    np.testing.assert_array_equal(sr.alpha, before[2])


def test_plot_band_pointwise_and_simultaneous():
    from orientreg.bands import band_from_draws

    t = np.linspace(0, 1, 11)
    draws = np.sin(np.pi * t)[None, None, :, None] * np.random.default_rng(0).normal(0, 0.1, (200, 2, 1, 3))
    for kind in ("pointwise", "simultaneous"):
        band = band_from_draws(np.zeros((2, 11, 3)), draws, t, kind=kind)
        fig = plotting.plot_band(band, row=1, curves=draws[:5, 1])
        assert [a.get_title() for a in fig.axes] == ["x", "y", "z"]
        assert kind in fig._suptitle.get_text()
        poly = fig.axes[0].collections[0].get_paths()[0].vertices
        assert np.isclose(poly[:, 1].max(), band.upper[1, :, 0].max())
    with pytest.raises(ValueError, match="no cones"):
        plotting.plot_band(band, cone=True)


def test_animate_gif_has_one_frame_per_time_step(tmp_path):
    from PIL import Image

    from orientreg import quaternion as oq

    rng = np.random.default_rng(0)
    # 7 steps, and 5 and 3 below: distinct counts, each frame drawn in 3-D (the cost)
    v = np.linspace(0, 1, 7)[:, None] * np.array([0.4, -0.2, 1.2])
    mean = oq.expmap(v)
    draws = oq.expmap(v[None] + rng.normal(0, 0.05, (3, 1, 3)) * np.sin(np.pi * v[:, :1] / 1.2))
    path = tmp_path / "band.gif"
    plotting.animate([mean] + list(draws), path, fps=20, labels=["mean", "a", "b", "c"])
    with Image.open(path) as gif:
        assert gif.n_frames == 7
        gif.seek(6)
        assert gif.size[0] > 100
    # a long table (TrajectoryModel.predict) and ragged lengths: the longest sets the count
    frame = pd.DataFrame({"trial": np.repeat(["a", "b"], [5, 3]), "time": np.r_[np.arange(5), np.arange(3)] / 4})
    q = np.concatenate([mean[:5], mean[:3]])
    frame[["qx", "qy", "qz", "qw"]] = q
    plotting.animate(frame, tmp_path / "long.gif")
    with Image.open(tmp_path / "long.gif") as gif:
        assert gif.n_frames == 5
    with pytest.raises(ValueError, match=r"\.gif or \.mp4"):
        plotting.animate(mean, tmp_path / "x.avi")
