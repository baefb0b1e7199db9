"""Tests for orientreg.bezier against closed forms, scipy and plain loops."""

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import BPoly, BSpline
from scipy.special import comb

from orientreg import bezier
from orientreg.bezier import (
    BezierCurves,
    bernstein,
    design_matrix,
    eval_bezier,
    eval_curves,
    fit_bezier,
    fit_curves,
    knots,
    n_control_points,
)
from orientreg.residuals import SlerpResiduals

RNG = np.random.default_rng(20090101)
T50 = np.linspace(0.0, 1.0, 50)


# ---------------------------------------------------------------- oracles
def bernstein_comb(t, d):
    """B_m^d(t) = C(d, m) t^m (1-t)^(d-m), one column at a time."""
    t = np.asarray(t, float)
    return np.column_stack([comb(d, m, exact=True) * t**m * (1 - t) ** (d - m)
                            for m in range(d + 1)])


def bspline_oracle(t, degree, n_knots):
    """Each clamped B-spline basis function as a scipy BSpline with a unit coefficient."""
    inner = [j / (n_knots + 1) for j in range(1, n_knots + 1)]
    kv = np.array([0.0] * (degree + 1) + inner + [1.0] * (degree + 1))
    nb = len(kv) - degree - 1
    cols = [BSpline(kv, np.eye(nb)[j], degree, extrapolate=False)(t) for j in range(nb)]
    B = np.column_stack(cols)
    # scipy's half-open intervals leave t = 1 undefined; the clamped value is e_last
    B[np.asarray(t) == 1.0] = np.eye(nb)[-1]
    return B[:, 1:-1]


def lstsq_loop(Z, X):
    """Per curve and coordinate, the plain least-squares fit on interior points."""
    out = np.empty((Z.shape[0], X.shape[1], 3))
    for i in range(Z.shape[0]):
        for c in range(3):
            out[i, :, c] = np.linalg.lstsq(X[1:-1], Z[i, 1:-1, c], rcond=None)[0]
    return out


# ---------------------------------------------------------------- bernstein
@pytest.mark.parametrize("d", range(1, 9))
def test_bernstein_partition_of_unity_and_comb_form(d):
    t = np.linspace(0, 1, 37)
    B = bernstein(t, d)
    np.testing.assert_allclose(B.sum(axis=1), 1.0, atol=1e-14)
    np.testing.assert_allclose(B, bernstein_comb(t, d), atol=1e-14)


@pytest.mark.parametrize("d", range(1, 7))
def test_bernstein_matches_scipy_bpoly(d):
    t = np.linspace(0, 1, 23)
    for m in range(d + 1):
        c = np.zeros((d + 1, 1))
        c[m] = 1.0
        np.testing.assert_allclose(bernstein(t, d)[:, m], BPoly(c, [0, 1])(t), atol=1e-14)


def test_bezier_d2_midpoint_is_half_control_point():
    P = RNG.normal(size=(4, 1, 3))
    C = eval_bezier(P, [0.0, 0.5, 1.0])
    np.testing.assert_allclose(C[:, 1], P[:, 0] / 2, atol=1e-15)
    np.testing.assert_array_equal(C[:, [0, 2]], 0.0)
    # the whole d = 2 curve is 2 t (1 - t) P1 (a segment out and back)
    np.testing.assert_allclose(eval_bezier(P, T50), 2 * (T50 * (1 - T50))[:, None] * P, atol=1e-15)


def test_eval_bezier_matches_bpoly_with_zero_end_points():
    P = RNG.normal(size=(3, 3))  # d = 4
    c = np.vstack([np.zeros(3), P, np.zeros(3)])
    np.testing.assert_allclose(eval_bezier(P, T50), BPoly(c[:, None, :], [0, 1])(T50),
                               atol=1e-14)


# ---------------------------------------------------------------- fits
@pytest.mark.parametrize("d", range(1, 7))
def test_fit_bezier_recovers_control_points_exactly(d):
    P = RNG.normal(size=(7, d - 1, 3))
    Z = eval_bezier(P, T50)
    assert Z.shape == (7, 50, 3)
    np.testing.assert_allclose(fit_bezier(Z, d), P, atol=1e-10, rtol=0)
    np.testing.assert_allclose(Z[:, [0, -1]], 0.0, atol=0)


@pytest.mark.parametrize("d", [2, 3, 5])
def test_fit_bezier_equals_per_curve_lstsq_loop(d):
    Z = RNG.normal(size=(6, 30, 3))
    t = np.linspace(0, 1, 30)
    X = bernstein_comb(t, d)[:, 1:-1]
    np.testing.assert_allclose(fit_bezier(Z, d), lstsq_loop(Z, X), atol=1e-12)


def test_fit_curves_any_layout_and_leading_shape():
    # one matrix product over all curves: strided input, extra leading axes,
    # a single curve and no curves give the per-curve least-squares fits
    Z = RNG.normal(size=(3, 30, 4, 3)).transpose(0, 2, 1, 3)  # (3, 4, 30, 3), not contiguous
    X = bernstein_comb(np.linspace(0, 1, 30), 3)[:, 1:-1]
    got = fit_curves(Z, 3)
    assert got.shape == (3, 4, 2, 3)
    np.testing.assert_allclose(got.reshape(12, 2, 3), lstsq_loop(Z.reshape(12, 30, 3), X),
                               atol=1e-12)
    np.testing.assert_allclose(fit_curves(Z[1, 2], 3), got[1, 2], atol=1e-15)
    assert fit_curves(np.zeros((0, 30, 3)), 3).shape == (0, 2, 3)


def test_fit_ignores_end_points_and_custom_grid():
    t = np.sort(np.r_[0.0, RNG.uniform(size=20), 1.0])
    P = RNG.normal(size=(2, 2, 3))
    Z = eval_bezier(P, t)
    Z[:, 0] = 5.0  # end points are not used
    Z[:, -1] = -3.0
    np.testing.assert_allclose(fit_bezier(Z, 3, t=t), P, atol=1e-10)


def test_fit_does_not_mutate_input():
    Z = RNG.normal(size=(3, 10, 3))
    Z0 = Z.copy()
    fit_curves(Z, 3, basis="bspline", n_knots=2)
    np.testing.assert_array_equal(Z, Z0)


# ---------------------------------------------------------------- B-spline
@pytest.mark.parametrize("degree, n_knots", [(1, 1), (1, 4), (2, 1), (3, 0), (3, 1), (3, 3), (4, 2)])
def test_bspline_design_against_scipy_bspline(degree, n_knots):
    t = np.r_[np.linspace(0, 1, 41), 0.123, 0.999]
    X = design_matrix(t, degree, "bspline", n_knots=n_knots)
    assert X.shape == (len(t), n_knots + degree - 1) == (len(t), n_control_points(degree, "bspline", n_knots))
    np.testing.assert_allclose(X, bspline_oracle(t, degree, n_knots), atol=1e-14)
    np.testing.assert_array_equal(X[[0, 40]], 0.0)  # ends fixed at zero


@pytest.mark.parametrize("degree", range(1, 6))
def test_bspline_without_knots_is_bezier(degree):
    np.testing.assert_allclose(design_matrix(T50, degree, "bspline", n_knots=0),
                               design_matrix(T50, degree), atol=1e-14)


def test_bspline_linear_is_hat_functions():
    # degree 1, knots at 1/3, 2/3: hats centred on the knots
    t = np.linspace(0, 1, 31)
    X = design_matrix(t, 1, "bspline", n_knots=2)
    hat = lambda c: np.clip(1 - np.abs(t - c) * 3, 0, None)
    np.testing.assert_allclose(X, np.column_stack([hat(1 / 3), hat(2 / 3)]), atol=1e-14)


def test_knots_vector():
    np.testing.assert_allclose(knots(3, 2), [0, 0, 0, 0, 1 / 3, 2 / 3, 1, 1, 1, 1])
    assert bezier.DEFAULT_N_KNOTS == 1
    np.testing.assert_array_equal(knots(2), [0, 0, 0, 0.5, 1, 1, 1])


@pytest.mark.parametrize("degree, n_knots", [(1, 3), (2, 1), (3, 2), (3, 5), (5, 3)])
def test_bspline_recovers_coefficients(degree, n_knots):
    k = n_knots + degree - 1
    P = RNG.normal(size=(5, k, 3))
    Z = eval_curves(P, T50, degree=degree, basis="bspline", n_knots=n_knots)
    np.testing.assert_allclose(fit_curves(Z, degree, basis="bspline", n_knots=n_knots), P,
                               atol=1e-10, rtol=0)
    # the curve is a spline combination evaluated independently by scipy
    kv = knots(degree, n_knots)
    c = np.concatenate([np.zeros((1, 3)), P[0], np.zeros((1, 3))])
    np.testing.assert_allclose(Z[0, :-1], BSpline(kv, c, degree)(T50[:-1]), atol=1e-13)


def test_bspline_fit_equals_lstsq_loop():
    Z = RNG.normal(size=(4, 25, 3))
    t = np.linspace(0, 1, 25)
    X = bspline_oracle(t, 3, 2)
    np.testing.assert_allclose(fit_curves(Z, 3, basis="bspline", n_knots=2), lstsq_loop(Z, X),
                               atol=1e-12)


def test_eval_curves_infers_degree_and_knots():
    P = RNG.normal(size=(2, 4, 3))
    ref = eval_curves(P, T50, degree=3, basis="bspline", n_knots=2)
    np.testing.assert_array_equal(eval_curves(P, T50, basis="bspline", n_knots=2), ref)
    np.testing.assert_array_equal(eval_curves(P, T50, degree=3, basis="bspline"), ref)
    with pytest.raises(ValueError, match="control points"):
        eval_curves(P, T50, degree=2, basis="bspline", n_knots=2)
    with pytest.raises(ValueError, match="interior control points"):
        eval_curves(P, T50, degree=3)  # Bezier degree 3 has 2


# ---------------------------------------------------------------- broadcasting
@settings(max_examples=50, deadline=None)
@given(lead=st.lists(st.integers(1, 3), min_size=0, max_size=2),
       n=st.integers(8, 30), degree=st.integers(1, 4),
       basis=st.sampled_from(["bezier", "bspline"]))
def test_shapes_broadcast(lead, n, degree, basis):
    lead = tuple(lead)
    n_knots = 1 if basis == "bspline" else None
    k = n_control_points(degree, basis, n_knots)
    rng = np.random.default_rng(n * 10 + degree)
    Z = rng.normal(size=lead + (n, 3))
    P = fit_curves(Z, degree, basis=basis, n_knots=n_knots)
    assert P.shape == lead + (k, 3)
    C = eval_curves(P, n, degree=degree, basis=basis, n_knots=n_knots)
    assert C.shape == lead + (n, 3)
    # stacked fit equals fitting each curve alone
    flat = Z.reshape(-1, n, 3)
    one = np.stack([fit_curves(z, degree, basis=basis, n_knots=n_knots) for z in flat])
    np.testing.assert_allclose(P.reshape((len(flat), k, 3)), one, atol=1e-12)
    # the fitted curve is the projection: refit is idempotent
    np.testing.assert_allclose(fit_curves(C, degree, basis=basis, n_knots=n_knots), P, atol=1e-10)


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize("bad", [0, -1, 2.0, True, None])
def test_bad_degree(bad):
    with pytest.raises(ValueError, match="degree"):
        fit_bezier(np.zeros((2, 10, 3)), bad)
    with pytest.raises(ValueError, match="degree"):
        design_matrix(T50, bad, "bspline")


def _nan_trial():
    Z = np.zeros((3, 10, 3))
    Z[1, 4, 2] = np.nan
    return fit_bezier(Z, 2)


@pytest.mark.parametrize("call, match", [
    pytest.param(lambda: fit_bezier(np.zeros((2, 2, 3)), 2), "at least 3 grid points",
                 id="two-grid-points"),
    pytest.param(_nan_trial, r"NaN.*\(1,\)", id="nan-trial"),
    pytest.param(lambda: fit_bezier(np.zeros((3, 10, 2)), 2), "shape", id="two-components"),
    pytest.param(lambda: design_matrix(T50, 2, "fourier"), "basis", id="unknown-basis"),
    pytest.param(lambda: design_matrix(T50, 2, "bezier", n_knots=2), "n_knots",
                 id="bezier-with-knots"),
    pytest.param(lambda: design_matrix(T50, 2, "bspline", n_knots=-1), "n_knots",
                 id="negative-knots"),
    pytest.param(lambda: design_matrix([0.0, 1.5], 2), r"\[0, 1\]", id="t-outside-0-1"),
    pytest.param(lambda: eval_bezier([[np.nan, 0, 0]], T50), "NaN", id="nan-control-point"),
    # 3 control points, 2 interior points
    pytest.param(lambda: fit_bezier(np.zeros((1, 4, 3)), 4), "cannot be determined",
                 id="underdetermined-bezier"),
    pytest.param(lambda: fit_curves(np.zeros((1, 5, 3)), 1, basis="bspline", n_knots=8),
                 "cannot be determined", id="underdetermined-bspline"),
])
def test_bad_inputs(call, match):
    with pytest.raises(ValueError, match=match):
        call()


# ---------------------------------------------------------------- container
def make_residuals(n=6, m=40, degree=3, basis="bezier", n_knots=None, noise=0.0):
    rng = np.random.default_rng(7)
    k = n_control_points(degree, basis, n_knots)
    P = rng.normal(scale=0.3, size=(n, k, 3))
    t = np.linspace(0, 1, m)
    Z = eval_curves(P, t, degree=degree, basis=basis, n_knots=n_knots)
    Z[:, 1:-1] += noise * rng.normal(size=Z[:, 1:-1].shape)
    trials = pd.DataFrame({"subject": list("aabbcc")[:n], "height": np.linspace(1.6, 1.9, n)},
                          index=pd.Index([f"r{i}" for i in range(n)], name="trial"))
    return P, SlerpResiduals(Z, trials=trials)


@pytest.mark.parametrize("basis, n_knots", [("bezier", None), ("bspline", 2)])
def test_curves_fit_evaluate_roundtrip(basis, n_knots):
    P, sr = make_residuals(degree=3, basis=basis, n_knots=n_knots)
    curves = BezierCurves.fit(sr, 3, basis=basis, n_knots=n_knots)
    np.testing.assert_allclose(curves.control_points, P, atol=1e-10)
    assert curves.residuals is sr and curves.basis == basis and curves.degree == 3
    np.testing.assert_allclose(curves.evaluate(), sr.tangent, atol=1e-12)
    assert curves.evaluate(7).shape == (6, 7, 3)
    np.testing.assert_allclose(curves.residual_distance().to_numpy(), 0.0, atol=1e-10)
    assert list(curves.residual_distance().index) == list(sr.trials.index)


def test_residual_distance_equals_loop():
    _, sr = make_residuals(noise=0.05)
    curves = BezierCurves.fit(sr, 2)
    Z = sr.tangent
    expected = [max(np.linalg.norm(Z[i, j] - curves.control_points[i, 0] * 2 * T * (1 - T))
                    for j, T in enumerate(sr.t)) for i in range(len(Z))]
    np.testing.assert_allclose(curves.residual_distance().to_numpy(), expected, atol=1e-14)
    np.testing.assert_allclose(curves.residual_distance(sr.tangent), expected, atol=1e-14)


def test_to_frame_columns_and_from_frame_inverse():
    P, sr = make_residuals(degree=3, basis="bspline", n_knots=1)
    curves = BezierCurves.fit(sr, 3, basis="bspline", n_knots=1)
    f = curves.to_frame()
    assert list(f.columns) == ["P1_x", "P1_y", "P1_z", "P2_x", "P2_y", "P2_z",
                               "P3_x", "P3_y", "P3_z"]
    assert f.index.equals(sr.trials.index)
    np.testing.assert_array_equal(f.loc["r2", "P2_y"], curves.control_points[2, 1, 1])
    back = BezierCurves.from_frame(f)
    assert (back.basis, back.degree, back.n_knots) == ("bspline", 3, 1)
    np.testing.assert_array_equal(back.control_points, curves.control_points)
    np.testing.assert_array_equal(back.t, curves.t)
    g = curves.to_frame(trials=True)
    assert list(g.columns[-2:]) == ["subject", "height"]
    back = BezierCurves.from_frame(g)
    pd.testing.assert_frame_equal(back.trials, sr.trials)


@pytest.mark.parametrize("call, match", [
    pytest.param(lambda: BezierCurves(np.zeros((2, 3))), "shape", id="two-dimensional"),
    pytest.param(lambda: BezierCurves(np.array([[[0, 0, 0]], [[np.nan, 0, 0]]])),
                 r"positions \[1\]", id="nan-control-point"),
    pytest.param(lambda: BezierCurves(np.zeros((2, 2, 3)), degree=2), "interior control points",
                 id="degree-mismatch"),
    pytest.param(lambda: BezierCurves(np.zeros((2, 2, 3)), basis="bspline"), "degree",
                 id="bspline-without-degree"),
    pytest.param(lambda: BezierCurves(np.zeros((2, 1, 3)), trials=pd.DataFrame(index=[1])),
                 "rows", id="trial-rows"),
    pytest.param(lambda: BezierCurves.from_frame(pd.DataFrame(
        {"P1_x": [0.0], "P1_y": [0.0], "P2_x": [1.0], "P2_y": [0], "P2_z": [0]})),
                 "missing.*P1_z", id="missing-column"),
    pytest.param(lambda: BezierCurves.fit(np.zeros((2, 10, 3)), 2), "SlerpResiduals",
                 id="fit-needs-slerp-residuals"),
    pytest.param(lambda: BezierCurves(np.zeros((1, 1, 3))).residual_distance(), "not fitted",
                 id="not-fitted"),
])
def test_container_validation(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_container_does_not_mutate():
    P = np.ones((2, 1, 3))
    trials = pd.DataFrame({"a": [1, 2]})
    c = BezierCurves(P, trials=trials)
    c.control_points[:] = 0
    c.trials["a"] = 0
    assert P.sum() == 6 and trials["a"].tolist() == [1, 2]


@settings(max_examples=50, deadline=None)
@given(degree=st.integers(1, 5), n_knots=st.integers(0, 6),
       t=st.lists(st.floats(0, 1), min_size=1, max_size=20))
def test_bspline_design_hypothesis(degree, n_knots, t):
    t = np.array(t)
    X = design_matrix(t, degree, "bspline", n_knots=n_knots)
    np.testing.assert_allclose(X, bspline_oracle(t, degree, n_knots), atol=1e-13)
    assert np.all(X >= -1e-15) and np.all(X.sum(axis=1) <= 1 + 1e-13)
    # the two dropped end functions: (1 - t)^d near 0 before the first knot, t^d near 1
    first = np.clip(1 - t * (n_knots + 1), 0, None) ** degree
    last = np.clip(1 - (1 - t) * (n_knots + 1), 0, None) ** degree
    np.testing.assert_allclose(X.sum(axis=1) + first + last, 1.0, atol=1e-12)


def test_to_frame_with_trials_refuses_clashing_columns():
    c = BezierCurves(np.zeros((2, 1, 3)), trials=pd.DataFrame({"P1_x": [1, 2], "g": ["a", "b"]}))
    with pytest.raises(ValueError, match=r"\['P1_x'\] named like control points"):
        c.to_frame(trials=True)
    assert list(c.to_frame().columns) == ["P1_x", "P1_y", "P1_z"]


def test_fit_degrees_equals_fit_curves_per_degree():
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 1.0, 17)
    Z = rng.normal(size=(5, 17, 3))
    Z[:, 0] = Z[:, -1] = 0.0
    P = bezier.fit_degrees(Z, t, [2, 3, 4])
    for d in (2, 3, 4):
        np.testing.assert_allclose(P[d], bezier.fit_curves(Z, d, t=t), rtol=0, atol=1e-12)
