"""Tests of orientreg.quaternion against scipy.spatial.transform and closed forms."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation, Slerp

from orientreg import quaternion as oq

RNG = np.random.default_rng(20090101)
finite = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)


def random_quats(n, rng=RNG):
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def same_rotation(p, q, atol=1e-12):
    """p and q represent the same rotations (equal up to sign)."""
    d = np.abs(np.sum(p * q, axis=-1))
    return np.allclose(d, 1.0, atol=atol, rtol=0)


unit_quat = arrays(float, 4, elements=finite).filter(lambda v: np.linalg.norm(v) > 0.1).map(
    lambda v: v / np.linalg.norm(v)
)
small_vec = arrays(float, 3, elements=st.floats(-3.0, 3.0)).filter(
    lambda v: np.linalg.norm(v) < np.pi - 1e-6
)


# ----------------------------------------------------------------------------- products
def test_qmul_matches_scipy_composition():
    p, q = random_quats(200), random_quats(200)
    expected = (Rotation.from_quat(p) * Rotation.from_quat(q)).as_quat()
    assert same_rotation(oq.qmul(p, q), expected)


def test_qmul_paper_formula_closed_form():
    p = np.array([0.1, -0.3, 0.5, 0.7])
    q = np.array([-0.4, 0.2, 0.6, -0.1])
    v1, w1, v2, w2 = p[:3], p[3], q[:3], q[3]
    expected = np.r_[np.cross(v1, v2) + w1 * v2 + w2 * v1, w1 * w2 - v1 @ v2]
    np.testing.assert_allclose(oq.qmul(p, q), expected, rtol=0, atol=1e-15)


def test_qmul_broadcasts():
    p = random_quats(5)[:, None, :]
    q = random_quats(7)[None, :, :]
    out = oq.qmul(p, q)
    assert out.shape == (5, 7, 4)
    np.testing.assert_allclose(out[3, 4], oq.qmul(p[3, 0], q[0, 4]), atol=1e-15)


def test_conj_inv_and_normalize():
    q = random_quats(50) * RNG.uniform(0.5, 3.0, size=(50, 1))
    prod = oq.qmul(q, oq.qinv(q))
    np.testing.assert_allclose(prod, np.tile([0, 0, 0, 1.0], (50, 1)), atol=1e-14)
    n = oq.normalize(q)
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-15)
    assert same_rotation(n, Rotation.from_quat(q).as_quat())
    np.testing.assert_array_equal(oq.qconj(q)[:, :3], -q[:, :3])


def test_inputs_not_modified():
    q = random_quats(10)
    keep = q.copy()
    for f in (oq.qconj, oq.qinv, oq.normalize, oq.logmap, oq.make_continuous):
        f(q)
    oq.slerp(q, q[::-1], 0.3)
    oq.angle(q, q[::-1])
    np.testing.assert_array_equal(q, keep)


@pytest.mark.parametrize("func", [oq.normalize, oq.qinv, oq.logmap])
def test_zero_norm_is_an_error(func):
    with pytest.raises(ValueError, match="zero-norm"):
        func(np.array([[0, 0, 0, 1.0], [0, 0, 0, 0]]))


def test_bad_shapes_are_errors():
    with pytest.raises(ValueError, match=r"\(\.\.\., 4\)"):
        oq.qmul(np.zeros(3), np.zeros(4))
    with pytest.raises(ValueError, match=r"\(\.\.\., 3\)"):
        oq.expmap(np.zeros(4))
    with pytest.raises(ValueError, match="NaN"):
        oq.normalize([np.nan, 0, 0, 1])


# ----------------------------------------------------------------------------- exp / log
def test_expmap_matches_scipy_from_rotvec():
    v = RNG.normal(size=(300, 3)) * RNG.uniform(0, 1, size=(300, 1))
    assert same_rotation(oq.expmap(v), Rotation.from_rotvec(v).as_quat(), atol=1e-14)
    # w = cos(|v|/2) >= 0 for |v| <= pi, so the quaternions agree exactly
    np.testing.assert_allclose(oq.expmap(v), Rotation.from_rotvec(v).as_quat(), atol=1e-15)


def test_logmap_matches_scipy_as_rotvec():
    q = random_quats(300)
    np.testing.assert_allclose(oq.logmap(q), Rotation.from_quat(q).as_rotvec(), atol=1e-13)


def test_logmap_is_exact_inverse_not_the_papers_half_vector():
    v = np.array([0.0, 0.6, 0.0])
    np.testing.assert_allclose(oq.logmap(oq.expmap(v)), v, rtol=1e-15)
    # the paper's printed formula v_q / sinc(theta/2) gives half of it
    q = oq.expmap(v)
    theta = 0.6
    paper = q[:3] / (np.sin(theta / 2) / (theta / 2))
    np.testing.assert_allclose(paper, v / 2, rtol=1e-14)


@pytest.mark.parametrize("scale", [1e-15, 1e-12, 1e-9, 1e-7, 1e-5, 1e-3])
def test_exp_log_accurate_near_identity(scale):
    v = RNG.normal(size=(50, 3)) * scale
    back = oq.logmap(oq.expmap(v))
    np.testing.assert_allclose(back, v, rtol=1e-12, atol=0)
    # the angle of expmap(v) is |v| to 1e-12 relative
    np.testing.assert_allclose(oq.angle(oq.expmap(v)), np.linalg.norm(v, axis=-1), rtol=1e-12)


def test_logmap_near_pi_and_sign_invariance():
    axis = np.array([1.0, 2.0, -2.0]) / 3.0
    for ang in [np.pi - 1e-9, np.pi - 1e-4, np.pi]:
        q = oq.expmap(axis * ang)
        back = oq.logmap(q)
        np.testing.assert_allclose(np.linalg.norm(back), ang, rtol=1e-14)
        np.testing.assert_allclose(oq.logmap(-q), back, atol=1e-15)
    # exactly a half turn: q and -q give one vector
    q = np.array([0.0, 0.6, -0.8, 0.0])
    np.testing.assert_array_equal(oq.logmap(q), oq.logmap(-q))
    np.testing.assert_allclose(np.linalg.norm(oq.logmap(q)), np.pi, rtol=1e-15)


def test_logmap_ignores_norm():
    q = random_quats(20)
    np.testing.assert_allclose(oq.logmap(3.7 * q), oq.logmap(q), atol=1e-14)


@settings(max_examples=100, deadline=None)
@given(small_vec)
def test_property_exp_log_round_trip(v):
    np.testing.assert_allclose(oq.logmap(oq.expmap(v)), v, atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(unit_quat)
def test_property_log_exp_round_trip_up_to_sign(q):
    assert same_rotation(oq.expmap(oq.logmap(q)), q)
    np.testing.assert_allclose(oq.logmap(q), oq.logmap(-q), atol=1e-12)


# ----------------------------------------------------------------------------- group laws
@settings(max_examples=60, deadline=None)
@given(unit_quat, unit_quat, unit_quat)
def test_property_group_laws(p, q, r):
    np.testing.assert_allclose(oq.qmul(oq.qmul(p, q), r), oq.qmul(p, oq.qmul(q, r)), atol=1e-14)
    np.testing.assert_allclose(oq.qmul(p, oq.identity()), p, atol=1e-15)
    np.testing.assert_allclose(oq.qmul(oq.qconj(p), p), oq.identity(), atol=1e-14)
    # conjugate of a product reverses the order
    np.testing.assert_allclose(
        oq.qconj(oq.qmul(p, q)), oq.qmul(oq.qconj(q), oq.qconj(p)), atol=1e-14
    )
    # the product of unit quaternions is unit
    np.testing.assert_allclose(np.linalg.norm(oq.qmul(p, q)), 1.0, atol=1e-14)


@settings(max_examples=60, deadline=None)
@given(unit_quat, arrays(float, 3, elements=finite))
def test_property_rotate_matches_scipy(q, x):
    np.testing.assert_allclose(oq.rotate(q, x), Rotation.from_quat(q).apply(x), atol=1e-14)


# ----------------------------------------------------------------------------- angle
def test_angle_matches_scipy_magnitude():
    p, q = random_quats(300), random_quats(300)
    expected = (Rotation.from_quat(p).inv() * Rotation.from_quat(q)).magnitude()
    np.testing.assert_allclose(oq.angle(p, q), expected, atol=1e-13)
    np.testing.assert_allclose(oq.angle(p), Rotation.from_quat(p).magnitude(), atol=1e-13)


@pytest.mark.parametrize("step", [1e-7, 1e-8])
def test_angle_accurate_for_tiny_steps(step):
    q0 = random_quats(20)
    axis = RNG.normal(size=(20, 3))
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    q1 = oq.qmul(q0, oq.expmap(axis * step))
    # q1 itself carries rounding of 1e-16 per component: about 1e-8 of the step
    np.testing.assert_allclose(oq.angle(q0, q1), step, rtol=1e-6)
    # the arccos form fails here: DESIGN.md's reason for the atan2 form
    naive = 2 * np.arccos(np.clip(np.abs(np.sum(q0 * q1, axis=-1)), 0, 1))
    assert np.max(np.abs(naive / step - 1)) > 1e-3


def test_angle_sign_invariant_and_half_turn():
    p, q = random_quats(50), random_quats(50)
    np.testing.assert_allclose(oq.angle(p, -q), oq.angle(p, q), atol=1e-14)
    half = oq.expmap([np.pi, 0.0, 0.0])
    np.testing.assert_allclose(oq.angle(half), np.pi, rtol=1e-15)


# ----------------------------------------------------------------------------- slerp
def test_slerp_matches_scipy_slerp():
    q0, q1 = random_quats(40), random_quats(40)
    alpha = np.linspace(0, 1, 11)
    out = oq.slerp(q0[:, None], q1[:, None], alpha[None, :])
    assert out.shape == (40, 11, 4)
    for k in range(0, 40, 7):  # a plain loop over a few pairs is the oracle
        ref = Slerp([0, 1], Rotation.from_quat([q0[k], q1[k]]))(alpha).as_quat()
        assert same_rotation(out[k], ref, atol=1e-12)


def test_slerp_endpoints_exact():
    q0, q1 = random_quats(100), random_quats(100)
    np.testing.assert_allclose(oq.slerp(q0, q1, 0.0), q0, atol=1e-15)
    assert same_rotation(oq.slerp(q0, q1, 1.0), q1, atol=1e-15)


def test_slerp_equal_and_antipodal_endpoints_are_constant():
    q = random_quats(10)
    alpha = np.linspace(0, 1, 7)[:, None]
    for other in (q, -q):
        out = oq.slerp(q, other, alpha)
        assert np.all(np.isfinite(out))
        np.testing.assert_allclose(out, np.broadcast_to(q, out.shape), atol=1e-15)


def test_slerp_nearly_equal_endpoints_exact():
    q0 = random_quats(10)
    v = RNG.normal(size=(10, 3)) * 1e-9
    q1 = oq.qmul(q0, oq.expmap(v))
    out = oq.slerp(q0, q1, 0.3)
    expected = oq.qmul(q0, oq.expmap(0.3 * v))
    np.testing.assert_allclose(out, expected, atol=1e-15)


def test_slerp_takes_the_short_way():
    q0 = oq.identity()
    q1 = -oq.expmap([0.0, 0.0, 2.0])  # same rotation, other hemisphere
    mid = oq.slerp(q0, q1, 0.5)
    np.testing.assert_allclose(oq.angle(mid), 1.0, rtol=1e-14)


@settings(max_examples=60, deadline=None)
@given(unit_quat, unit_quat, st.floats(0.0, 1.0), st.floats(0.0, 1.0))
def test_property_slerp_constant_speed(p, q, a, b):
    total = oq.angle(p, q)
    np.testing.assert_allclose(
        oq.angle(oq.slerp(p, q, a), oq.slerp(p, q, b)), abs(a - b) * total, atol=1e-12
    )


# ----------------------------------------------------------------------------- continuity
def test_make_continuous_against_sequential_loop():
    q = oq.slerp(random_quats(1)[0], random_quats(1)[0], np.linspace(0, 1, 30))
    signs = RNG.choice([-1.0, 1.0], size=(30, 1))
    flipped = q * signs
    out = oq.make_continuous(flipped)
    expected = flipped.copy()  # the paper's sequential rule as a loop
    for i in range(1, len(expected)):
        if expected[i] @ expected[i - 1] < 0:
            expected[i] = -expected[i]
    np.testing.assert_array_equal(out, expected)
    assert np.all(np.sum(out[1:] * out[:-1], axis=-1) >= 0)


def test_make_continuous_axis_and_ragged_offsets():
    q = oq.slerp(random_quats(4)[:, None], random_quats(4)[:, None], np.linspace(0, 1, 9)[None, :])
    flipped = q * RNG.choice([-1.0, 1.0], size=(4, 9, 1))
    dense = oq.make_continuous(flipped)  # frames on axis -2
    on_axis0 = oq.make_continuous(np.moveaxis(flipped, 1, 0), axis=0)
    np.testing.assert_array_equal(np.moveaxis(on_axis0, 0, 1), dense)
    ragged = oq.make_continuous(flipped.reshape(-1, 4), offsets=np.arange(0, 37, 9))
    np.testing.assert_array_equal(ragged.reshape(4, 9, 4), dense)
    # first frame of every trial is kept as given
    np.testing.assert_array_equal(ragged.reshape(4, 9, 4)[:, 0], flipped[:, 0])


@settings(max_examples=50, deadline=None)
@given(arrays(float, (12, 4), elements=finite).filter(lambda a: np.all(np.linalg.norm(a, axis=1) > 0.1)))
def test_property_make_continuous_idempotent(q):
    once = oq.make_continuous(q)
    np.testing.assert_array_equal(oq.make_continuous(once), once)
    np.testing.assert_array_equal(np.abs(once), np.abs(q))


# ----------------------------------------------------------------------------- matrices
def test_matrix_round_trip_against_scipy():
    q = random_quats(100).reshape(10, 10, 4)
    m = oq.as_matrix(q)
    assert m.shape == (10, 10, 3, 3)
    np.testing.assert_allclose(
        m.reshape(-1, 3, 3), Rotation.from_quat(q.reshape(-1, 4)).as_matrix(), atol=1e-15
    )
    assert same_rotation(oq.from_matrix(m), q)


def test_from_matrix_bad_input():
    with pytest.raises(ValueError, match=r"\(\.\.\., 3, 3\)"):
        oq.from_matrix(np.eye(4))
    with pytest.raises(ValueError, match="NaN"):
        oq.from_matrix(np.full((3, 3), np.nan))


@pytest.mark.parametrize("off", [[0, 3, 7], [0, 3, 5], [1, 3, 6], [0, 4, 3, 6], [0.0, 3, 6]])
def test_make_continuous_bad_offsets(off):
    with pytest.raises(ValueError, match=r"offsets must"):
        oq.make_continuous(oq.identity(6), offsets=off)


# ------------------------------------------------- huge and tiny norms (no overflow)
def _oracle_unit(q):
    """q / |q| in 60-digit decimal arithmetic (exact squares: no overflow or underflow)."""
    from decimal import Decimal, localcontext

    with localcontext() as ctx:
        ctx.prec = 60
        ctx.Emax, ctx.Emin = 10**6, -10**6
        d = [Decimal(float(x)) for x in q]
        n = sum(x * x for x in d).sqrt()
        return np.array([float(x / n) for x in d])


@settings(max_examples=300, deadline=None)
@given(unit_quat, st.integers(-320, 307), st.floats(1.0, 9.99))
def test_normalize_any_magnitude_matches_decimal_oracle(u, exp10, mant):
    q = u * (mant * 10.0**exp10) if exp10 > -300 else u * mant * 1e-300 * 10.0**(exp10 + 300)
    if not np.all(np.isfinite(q)) or not np.any(q != 0):
        return
    got = oq.normalize(q)
    np.testing.assert_allclose(got, _oracle_unit(q), rtol=0, atol=4e-16)
    assert abs(np.linalg.norm(got) - 1.0) < 4e-16


def test_normalize_huge_and_tiny_rows_among_ordinary_ones():
    q = np.array([[0.0, 0, 3e200, 4e200], [1e-200, 0, 0, 0], [0, 0, 3, 4], [5e-324, 0, 0, 5e-324]])
    want = [[0, 0, 0.6, 0.8], [1, 0, 0, 0], [0, 0, 0.6, 0.8], [2**-0.5, 0, 0, 2**-0.5]]
    np.testing.assert_allclose(oq.normalize(q), want, rtol=0, atol=2.3e-16)  # 1 ulp
    # ordinary rows: bit for bit the plain formula
    assert np.array_equal(oq.normalize(q)[2], q[2] / np.linalg.norm(q[2]))


@pytest.mark.parametrize("bad", [[0.0, 0, 0, 0], [np.nan, 0, 0, 1], [np.inf, 0, 0, 1],
                                 [1e308, 1e308, 1e308, -np.inf]])
def test_normalize_refuses_what_cannot_be_a_rotation(bad):
    with pytest.raises(ValueError, match="zero-norm|NaN or infinite"):
        oq.normalize(np.array([[0.0, 0, 0, 1], bad]))
