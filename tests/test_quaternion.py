"""Algebraic and geometric properties of quatgimbal.quaternion (hypothesis, seeded)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from quatgimbal import quaternion as Q

SETTINGS = settings(derandomize=True, max_examples=60, deadline=None)
I, J, K, ONE = np.eye(4)

finite = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)
quats = arrays(np.float64, 4, elements=finite).filter(lambda q: np.linalg.norm(q) > 0.1)
vectors = arrays(np.float64, 3, elements=finite).filter(lambda v: np.linalg.norm(v) > 0.1)


def unit(x):
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def pure(v):
    """The pure quaternion (v, 0)."""
    return np.append(v, 0.0)


def assert_same_rotation(p, q, atol=1e-12):
    p, q = unit(np.asarray(p)), unit(np.asarray(q))
    sign = np.where(np.sum(p * q, axis=-1) < 0, -1.0, 1.0)[..., None]
    np.testing.assert_allclose(p, sign * q, atol=atol)


# ------------------------------------------------------------------------ algebra


def test_hamilton_units():
    np.testing.assert_array_equal(Q.multiply(I, J), K)
    np.testing.assert_array_equal(Q.multiply(J, K), I)
    np.testing.assert_array_equal(Q.multiply(K, I), J)
    np.testing.assert_array_equal(Q.multiply(J, I), -K)
    np.testing.assert_array_equal(Q.multiply(Q.multiply(I, J), K), -ONE)
    for unit_q in (I, J, K):
        np.testing.assert_array_equal(Q.multiply(unit_q, unit_q), -ONE)


def test_product_matches_paper_formula():
    rng = np.random.default_rng(1)
    p, q = rng.normal(size=(2, 4))
    v, s, v2, s2 = p[:3], p[3], q[:3], q[3]
    expected = np.append(np.cross(v, v2) + s * v2 + s2 * v, s * s2 - v @ v2)
    np.testing.assert_allclose(Q.multiply(p, q), expected, atol=1e-15)
    np.testing.assert_allclose(Q.multiply(p[None], q[None])[0], expected, atol=1e-15)


@SETTINGS
@given(quats, quats, quats)
def test_associative(p, q, r):
    np.testing.assert_allclose(Q.multiply(Q.multiply(p, q), r), Q.multiply(p, Q.multiply(q, r)), atol=1e-14)


def test_not_commutative():
    assert not np.allclose(Q.multiply(I, J), Q.multiply(J, I))
    rng = np.random.default_rng(2)
    p, q = rng.normal(size=(2, 50, 4))
    differs = ~np.isclose(Q.multiply(p, q), Q.multiply(q, p)).all(axis=-1)
    assert differs.all()


@SETTINGS
@given(quats, quats)
def test_norm_is_multiplicative(p, q):
    assert math.isclose(Q.norm(Q.multiply(p, q)), Q.norm(p) * Q.norm(q), rel_tol=1e-14)


@SETTINGS
@given(quats)
def test_conjugate_and_inverse(q):
    np.testing.assert_allclose(Q.conjugate(q), [-q[0], -q[1], -q[2], q[3]])
    np.testing.assert_allclose(Q.multiply(q, Q.inverse(q)), ONE, atol=1e-14)
    np.testing.assert_allclose(Q.multiply(Q.inverse(q), q), ONE, atol=1e-14)
    np.testing.assert_allclose(Q.norm(Q.normalize(q)), 1.0, rtol=1e-15)


def test_batch_matches_single_and_broadcasts():
    rng = np.random.default_rng(3)
    p = rng.normal(size=(5, 4))
    q = rng.normal(size=(3, 1, 4))
    out = Q.multiply(p, q)
    assert out.shape == (3, 5, 4)
    for a in range(3):
        for b in range(5):
            np.testing.assert_allclose(out[a, b], Q.multiply(p[b], q[a, 0]), atol=1e-15)
    v = rng.normal(size=(5, 3))
    assert Q.rotate(q, v).shape == (3, 5, 3)
    np.testing.assert_allclose(Q.rotate(q, v)[2, 4], Q.rotate(q[2, 0], v[4]), atol=1e-14)
    for fn in (Q.conjugate, Q.inverse, Q.normalize, Q.canonical, Q.exp, Q.log, Q.to_rotvec):
        np.testing.assert_allclose(fn(p)[1], fn(p[1]), atol=1e-15, err_msg=fn.__name__)
    np.testing.assert_allclose(Q.norm(p)[1], Q.norm(p[1]))
    np.testing.assert_allclose(Q.to_matrix(p)[1], Q.to_matrix(p[1]), atol=1e-15)


def test_identity_and_component_order():
    np.testing.assert_array_equal(Q.identity(), [0, 0, 0, 1])
    assert Q.identity((2, 3)).shape == (2, 3, 4)
    assert Q.identity(5).shape == (5, 4)
    wxyz = np.array([1.0, 2.0, 3.0, 4.0])
    np.testing.assert_array_equal(Q.from_wxyz(wxyz), [2, 3, 4, 1])
    np.testing.assert_array_equal(Q.to_wxyz(Q.from_wxyz(wxyz)), wxyz)
    np.testing.assert_array_equal(Q.from_wxyz(np.stack([wxyz] * 2))[1], [2, 3, 4, 1])
    np.testing.assert_array_equal(Q.to_wxyz([[2, 3, 4, 1]]), [wxyz])


def test_lists_and_ints_are_accepted():
    np.testing.assert_array_equal(Q.multiply([1, 0, 0, 0], [0, 1, 0, 0]), [0, 0, 1, 0])
    np.testing.assert_allclose(Q.rotate([0, 0, 1, 1], [1, 0, 0]), [0, 1, 0], atol=1e-15)


# ----------------------------------------------------------------------- rotation


@SETTINGS
@given(quats, vectors)
def test_rotate_preserves_length_and_matches_matrix(q, v):
    r = Q.rotate(q, v)
    assert math.isclose(np.linalg.norm(r), np.linalg.norm(v), rel_tol=1e-14)
    np.testing.assert_allclose(Q.to_matrix(q) @ v, r, atol=1e-14)
    # the definition: vector part of q (v, 0) q*, for the unit quaternion of q
    u = unit(q)
    np.testing.assert_allclose(Q.multiply(Q.multiply(u, pure(v)), Q.conjugate(u))[:3], r, atol=1e-14)
    np.testing.assert_allclose(Q.rotate(q[None], v[None])[0], r, atol=1e-14)


@SETTINGS
@given(quats, quats, vectors)
def test_composition_order(p, q, v):
    np.testing.assert_allclose(Q.rotate(Q.multiply(p, q), v), Q.rotate(p, Q.rotate(q, v)), atol=1e-13)


def test_active_right_handed_rotation():
    quarter_z = Q.from_axis_angle([0.0, 0.0, 1.0], math.pi / 2)
    np.testing.assert_allclose(Q.rotate(quarter_z, [1.0, 0.0, 0.0]), [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(Q.to_matrix(quarter_z), [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15)


@SETTINGS
@given(vectors, vectors)
def test_paper_theorem(a, b):
    """q = (v0×v1, v0·v1) turns v0 into v2 = 2(v0·v1)v1 − v0, and q = v1 v0* = v2 v1*."""
    v0, v1 = unit(a), unit(b)
    v2 = 2.0 * (v0 @ v1) * v1 - v0
    q = np.append(np.cross(v0, v1), v0 @ v1)
    np.testing.assert_allclose(Q.rotate(q, v0), v2, atol=1e-13)
    np.testing.assert_allclose(Q.multiply(pure(v1), Q.conjugate(pure(v0))), q, atol=1e-15)
    np.testing.assert_allclose(Q.multiply(pure(v2), Q.conjugate(pure(v1))), q, atol=1e-14)


@SETTINGS
@given(vectors, vectors)
def test_from_two_vectors_shortest_arc(a, b):
    q = Q.from_two_vectors(a, b)
    assert math.isclose(Q.norm(q), 1.0, rel_tol=1e-15)
    np.testing.assert_allclose(Q.rotate(q, unit(a)), unit(b), atol=1e-7)
    axis, angle = Q.to_axis_angle(q)
    assert math.isclose(angle, math.acos(np.clip(unit(a) @ unit(b), -1, 1)), abs_tol=1e-7)
    if angle > 1e-6:
        assert abs(axis @ unit(a)) < 1e-7 and abs(axis @ unit(b)) < 1e-7
    np.testing.assert_allclose(Q.from_two_vectors(a[None], b[None])[0], q, atol=1e-15)


def test_from_two_vectors_parallel_and_antiparallel():
    np.testing.assert_allclose(Q.from_two_vectors([2.0, 0, 0], [5.0, 0, 0]), [0, 0, 0, 1])
    np.testing.assert_allclose(Q.from_two_vectors([1.0, 0, 0], [-1.0, 0, 0]), [0, 0, 1, 0])  # about +z
    np.testing.assert_allclose(Q.from_two_vectors([0, 0, 3.0], [0, 0, -1.0]), [0, 1, 0, 0])  # about +y
    a = np.array([[1.0, 2.0, 3.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.0]])
    q = Q.from_two_vectors(a, -a)
    np.testing.assert_allclose(q[:, 3], 0.0, atol=1e-15)
    np.testing.assert_allclose(Q.rotate(q, a), -a, atol=1e-14)
    np.testing.assert_allclose(np.einsum("ij,ij->i", q[:, :3], a), 0.0, atol=1e-15)
    np.testing.assert_allclose(Q.from_two_vectors(a[0], -a[0]), q[0])
    nearly = -a[0] + np.array([0.0, 1e-12, 0.0])
    np.testing.assert_allclose(Q.rotate(Q.from_two_vectors(a[0], nearly), unit(a[0])), unit(nearly), atol=1e-7)


# ---------------------------------------------------------------- axis-angle, exp/log


@SETTINGS
@given(quats)
def test_axis_angle_round_trip(q):
    axis, angle = Q.to_axis_angle(q)
    assert 0.0 <= angle <= math.pi
    assert math.isclose(np.linalg.norm(axis), 1.0, rel_tol=1e-15)
    assert_same_rotation(Q.from_axis_angle(axis, angle), q)
    assert_same_rotation(Q.from_rotvec(Q.to_rotvec(q)), q)
    assert np.linalg.norm(Q.to_rotvec(q)) <= math.pi + 1e-15
    np.testing.assert_allclose(Q.exp(Q.log(q)), q, atol=1e-14)


def test_axis_angle_conventions():
    axis, angle = Q.to_axis_angle(Q.identity())
    np.testing.assert_array_equal(axis, [1, 0, 0])
    assert angle == 0.0
    axis, angle = Q.to_axis_angle(Q.identity((2,)))
    np.testing.assert_array_equal(axis, [[1, 0, 0]] * 2)
    # 270° about +z is the shortest 90° about −z
    axis, angle = Q.to_axis_angle(Q.from_axis_angle([0, 0, 2.0], 1.5 * math.pi))
    np.testing.assert_allclose(axis, [0, 0, -1], atol=1e-15)
    assert math.isclose(angle, math.pi / 2)
    q = Q.from_axis_angle(np.array([[0.0, 0, 1], [1.0, 0, 0]]), np.array([0.5, 0.25]))
    np.testing.assert_allclose(q[1], [math.sin(0.125), 0, 0, math.cos(0.125)])


def test_exp_log_conventions_and_small_angles():
    np.testing.assert_array_equal(Q.exp(np.zeros(4)), [0, 0, 0, 1])
    np.testing.assert_array_equal(Q.log(Q.identity()), [0, 0, 0, 0])
    np.testing.assert_allclose(Q.log([0.0, 0, 0, -1]), [math.pi, 0, 0, 0])
    np.testing.assert_allclose(Q.log([[0.0, 0, 0, -1]]), [[math.pi, 0, 0, 0]])
    theta, n = 0.7, unit(np.array([1.0, -2.0, 0.5]))
    q = Q.from_axis_angle(n, theta)
    np.testing.assert_allclose(Q.log(q), np.append(0.5 * theta * n, 0.0), atol=1e-16)
    np.testing.assert_allclose(Q.log(2.0 * q)[3], math.log(2.0))
    np.testing.assert_allclose(Q.exp([0.0, 0, 0, 1.0]), [0, 0, 0, math.e])
    for eps in (1e-9, 1e-20, 1e-300):
        v = np.array([eps, 0.0, 0.0, 0.0])
        for got in (Q.exp(v), Q.exp(v[None])[0]):
            np.testing.assert_allclose(got, [eps, 0, 0, 1], rtol=1e-15)
        for got in (Q.to_rotvec([eps, 0, 0, 1.0]), Q.to_rotvec([[eps, 0, 0, 1.0]])[0]):
            np.testing.assert_allclose(got, [2 * eps, 0, 0], rtol=1e-15)
        for got in (Q.from_rotvec([eps, 0, 0]), Q.from_rotvec([[eps, 0, 0]])[0]):
            np.testing.assert_allclose(got, [eps / 2, 0, 0, 1], rtol=1e-15)
    np.testing.assert_array_equal(Q.from_rotvec(np.zeros((2, 3))), Q.identity(2))


# ------------------------------------------------------------------------ matrices


def test_from_matrix_round_trip_including_half_turns():
    rng = np.random.default_rng(4)
    q = unit(rng.normal(size=(2000, 4)))
    near_pi = unit(np.concatenate([unit(rng.normal(size=(500, 3))), 1e-9 * rng.normal(size=(500, 1))], axis=1))
    axes_pi = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, 1.0, 0], [1.0, 1.0, 0, 0], [0, 1.0, -1.0, 0]])
    for batch in (q, near_pi, unit(axes_pi), Q.identity(3)):
        assert_same_rotation(Q.from_matrix(Q.to_matrix(batch)), batch, atol=1e-14)
        np.testing.assert_allclose(Q.from_matrix(Q.to_matrix(batch[0])), Q.from_matrix(Q.to_matrix(batch))[0], atol=1e-15)
    single = Q.from_matrix(Q.to_matrix(q[7]))
    assert_same_rotation(single, q[7], atol=1e-14)
    assert Q.from_matrix(np.eye(3).reshape(1, 1, 3, 3)).shape == (1, 1, 4)


def test_from_matrix_tolerance():
    m = Q.to_matrix(Q.normalize([0.1, 0.2, 0.3, 0.9]))
    assert_same_rotation(Q.from_matrix(m * (1 + 1e-7)), [0.1, 0.2, 0.3, 0.9], atol=1e-6)
    with pytest.raises(ValueError, match=r"matrix: not a rotation matrix .*within 1e-06"):
        Q.from_matrix(m * (1 + 1e-5))
    Q.from_matrix(m * (1 + 1e-5), atol=1e-4)


# ------------------------------------------------------------------------- slerp


def test_slerp_endpoints_unit_norm_and_shortest_path():
    rng = np.random.default_rng(5)
    q0, q1 = unit(rng.normal(size=(2, 200, 4)))
    np.testing.assert_allclose(Q.slerp(q0, q1, 0.0), q0, atol=1e-15)
    np.testing.assert_allclose(Q.slerp(q0, q1, 1.0), q1 * np.sign(np.sum(q0 * q1, axis=-1))[:, None], atol=1e-15)
    t = rng.uniform(-0.5, 1.5, size=200)
    out = Q.slerp(q0, q1, t)
    np.testing.assert_allclose(np.linalg.norm(out, axis=-1), 1.0, atol=1e-15)
    total = Q.angle_between(q0, q1)
    assert (total <= math.pi).all()
    wrapped = np.abs((np.abs(t) * total + math.pi) % (2 * math.pi) - math.pi)
    np.testing.assert_allclose(Q.angle_between(q0, out), wrapped, atol=1e-12)
    np.testing.assert_allclose(Q.slerp(q0, -q1, t), out, atol=1e-15)  # double cover
    np.testing.assert_allclose(Q.slerp(q0[3], q1[3], t[3]), out[3], atol=1e-15)


def test_slerp_constant_angular_speed():
    q0 = Q.from_euler("xyz", [0.3, -1.0, 2.0])
    q1 = Q.from_euler("xyz", [-2.0, 0.4, 0.1])
    t = np.linspace(0.0, 1.0, 101)
    path = Q.slerp(q0, q1, t)
    steps = Q.angle_between(path[:-1], path[1:])
    np.testing.assert_allclose(steps, steps.mean(), rtol=1e-9)
    assert math.isclose(steps.sum(), Q.angle_between(q0, q1), rel_tol=1e-12)
    # one rotation axis all along: the relative rotations share the axis of q0* q1
    rel = Q.multiply(Q.conjugate(q0), path[1:])
    axis, _ = Q.to_axis_angle(rel)
    np.testing.assert_allclose(axis, np.broadcast_to(axis[-1], axis.shape), atol=1e-12)


def test_slerp_near_equal_and_opposite_ends():
    q0 = Q.from_axis_angle([0, 0, 1.0], 0.3)
    for delta in (0.0, 1e-17, 1e-9):
        q1 = Q.from_axis_angle([0, 0, 1.0], 0.3 + delta)
        for q_end in (q1, -q1):
            for t in (0.25, np.array([0.25, 2.0])):
                out = Q.slerp(q0, q_end, t)
                expected = Q.from_axis_angle([0, 0, 1.0], 0.3 + np.asarray(t) * delta)
                np.testing.assert_allclose(out, expected, atol=1e-15)
                assert np.isfinite(out).all()


def test_slerp_broadcasting_shapes():
    q0, q1 = Q.identity(), Q.from_axis_angle([1.0, 0, 0], 1.0)
    assert Q.slerp(q0, q1, 0.5).shape == (4,)
    assert Q.slerp(q0, q1, np.linspace(0, 1, 7)).shape == (7, 4)
    assert Q.slerp(np.stack([q0] * 3), np.stack([q1] * 3), 0.5).shape == (3, 4)
    assert Q.slerp(np.stack([q0] * 3), q1, np.zeros((2, 1))).shape == (2, 3, 4)
    np.testing.assert_allclose(Q.slerp(q0, q1, np.array([2.0]))[0], Q.from_axis_angle([1.0, 0, 0], 2.0), atol=1e-15)


# ----------------------------------------------------------- angles, sign handling


@SETTINGS
@given(quats, quats)
def test_angle_between(p, q):
    angle = Q.angle_between(p, q)
    assert 0.0 <= angle <= math.pi
    assert math.isclose(angle, Q.angle_between(-p, 3.0 * q), abs_tol=1e-14)
    assert math.isclose(angle, Q.to_axis_angle(Q.multiply(Q.conjugate(p), q))[1], abs_tol=1e-7)
    assert math.isclose(Q.angle_between(p[None], q[None])[0], angle, abs_tol=1e-15)
    assert Q.angle_between(q, 2.0 * q) == pytest.approx(0.0, abs=1e-7)


def test_canonical_rules():
    np.testing.assert_array_equal(Q.canonical([1.0, 2, 3, -4]), [-1, -2, -3, 4])
    np.testing.assert_array_equal(Q.canonical([-1.0, 2, 3, 0]), [1, -2, -3, 0])
    np.testing.assert_array_equal(Q.canonical([0.0, -2, 3, 0]), [0, 2, -3, 0])
    np.testing.assert_array_equal(Q.canonical([0.0, 0, -3, 0]), [0, 0, 3, 0])
    batch = np.array([[1.0, 2, 3, -4], [-1.0, 2, 3, 0], [0.0, -2, 3, 0], [0.0, 0, -3, 0], [1.0, 0, 0, 0]])
    np.testing.assert_array_equal(Q.canonical(batch), [Q.canonical(b) for b in batch])


def test_make_continuous():
    rng = np.random.default_rng(6)
    smooth = Q.slerp(Q.identity(), Q.from_axis_angle([0, 1.0, 0], 3.0), np.linspace(0, 1, 50))
    signs = rng.choice([-1.0, 1.0], size=(50, 1))
    signs[0] = 1.0
    np.testing.assert_allclose(Q.make_continuous(smooth * signs), smooth)
    fixed = Q.make_continuous(smooth * signs)
    assert (np.sum(fixed[1:] * fixed[:-1], axis=-1) > 0).all()
    stacked = np.stack([smooth * signs, -smooth * signs], axis=1)  # (50, 2, 4), sequence on axis 0
    out = Q.make_continuous(stacked)
    np.testing.assert_allclose(out[:, 0], smooth)
    np.testing.assert_allclose(out[:, 1], -smooth)
    np.testing.assert_allclose(Q.make_continuous(np.swapaxes(stacked, 0, 1), axis=1), np.swapaxes(out, 0, 1))
    np.testing.assert_allclose(Q.make_continuous(np.swapaxes(stacked, 0, 1), axis=-2), np.swapaxes(out, 0, 1))


# ------------------------------------------------------------------------- errors

BAD_SHAPES = [
    (Q.multiply, (np.zeros(3), Q.identity()), r"^p: expected shape \(\.\.\., 4\), got \(3,\)$"),
    (Q.multiply, (Q.identity(), np.zeros((2, 5))), r"^q: expected shape \(\.\.\., 4\), got \(2, 5\)$"),
    (Q.conjugate, (np.float64(1.0),), r"^q: expected shape \(\.\.\., 4\), got \(\)$"),
    (Q.rotate, (Q.identity(), np.zeros(4)), r"^v: expected shape \(\.\.\., 3\), got \(4,\)$"),
    (Q.from_two_vectors, ([1.0, 0], [1.0, 0, 0]), r"^a: expected shape \(\.\.\., 3\), got \(2,\)$"),
    (Q.from_rotvec, (np.zeros(4),), r"^rotvec: expected shape \(\.\.\., 3\), got \(4,\)$"),
    (Q.from_matrix, (np.eye(4),), r"^matrix: expected shape \(\.\.\., 3, 3\), got \(4, 4\)$"),
    (Q.from_euler, ("XYZ", [0.1, 0.2]), r"^angles: expected shape \(\.\.\., 3\) \(three Euler angles\), got \(2,\)$"),
    (Q.from_wxyz, (np.zeros(3),), r"^q: expected shape \(\.\.\., 4\) \(w, x, y, z\), got \(3,\)$"),
    (Q.slerp, (Q.identity(), np.zeros(3), 0.5), r"^q1: expected shape \(\.\.\., 4\), got \(3,\)$"),
    (Q.multiply, (["a", "b", "c", "d"], Q.identity()), r"^p: expected real numbers"),
    (Q.norm, (np.array([1j, 0, 0, 1]),), r"^q: expected real numbers, got an array of dtype complex128$"),
]


@pytest.mark.parametrize(("fn", "args", "match"), BAD_SHAPES, ids=[f"{c[0].__name__}-{i}" for i, c in enumerate(BAD_SHAPES)])
def test_shape_errors(fn, args, match):
    with pytest.raises(ValueError, match=match):
        fn(*args)


ROTATION_FUNCTIONS = [
    Q.inverse, Q.normalize, Q.to_axis_angle, Q.to_rotvec, Q.log, Q.to_matrix, Q.canonical,
    lambda q: Q.rotate(q, np.ones(q.shape[:-1] + (3,))),
    lambda q: Q.to_euler(q, "XYZ"),
    lambda q1: Q.slerp(Q.identity(), q1, 0.5),  # its argument is called q1
    lambda q: Q.angle_between(Q.identity(), q),
]
ALGEBRA_FUNCTIONS = [Q.conjugate, Q.norm, Q.exp, Q.to_wxyz, Q.from_wxyz, lambda q: Q.multiply(Q.identity(), q)]


@pytest.mark.parametrize("fn", ROTATION_FUNCTIONS + ALGEBRA_FUNCTIONS)
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_errors_name_the_index(fn, bad):
    single = np.array([0.0, bad, 0.0, 1.0])
    with pytest.raises(ValueError, match=r"^q1?: NaN or inf is not allowed, got \[0\.0, (nan|inf|-inf), 0\.0, 1\.0\]$"):
        fn(single)
    batch = np.tile(Q.identity(), (4, 2, 1))
    batch[2, 1, 3] = bad
    with pytest.raises(ValueError, match=r"^q1?\[2, 1\]: NaN or inf is not allowed"):
        fn(batch)


@pytest.mark.parametrize("fn", ROTATION_FUNCTIONS)
def test_zero_norm_errors_name_the_index(fn):
    with pytest.raises(ValueError, match=r"^q1?: zero-norm quaternion cannot represent a rotation$"):
        fn(np.zeros(4))
    batch = np.tile(Q.identity(), (5, 1))
    batch[2] = 0.0
    with pytest.raises(ValueError, match=r"^q1?\[2\]: zero-norm quaternion cannot represent a rotation$"):
        fn(batch)


def test_other_argument_errors():
    with pytest.raises(ValueError, match=r"^p\[1\]: zero-norm"):
        Q.angle_between(np.array([[0, 0, 0, 1.0], [0, 0, 0, 0]]), Q.identity())
    with pytest.raises(ValueError, match=r"^q0: zero-norm"):
        Q.slerp(np.zeros(4), Q.identity(), 0.5)
    with pytest.raises(ValueError, match=r"^t\[1\]: NaN or inf is not allowed, got nan$"):
        Q.slerp(Q.identity(), Q.identity(), [0.0, np.nan])
    with pytest.raises(ValueError, match=r"^t: NaN or inf is not allowed, got inf$"):
        Q.slerp(Q.identity(), Q.identity(), np.inf)
    with pytest.raises(ValueError, match=r"^v\[1\]: NaN or inf"):
        Q.rotate(Q.identity(), [[0, 0, 1.0], [0, np.nan, 0]])
    with pytest.raises(ValueError, match=r"^b: zero-length vector has no direction$"):
        Q.from_two_vectors([1.0, 0, 0], [0.0, 0, 0])
    with pytest.raises(ValueError, match=r"^a\[1\]: zero-length vector has no direction$"):
        Q.from_two_vectors([[1.0, 0, 0], [0.0, 0, 0]], [0.0, 0, 1])
    with pytest.raises(ValueError, match=r"^axis: zero-length vector has no direction$"):
        Q.from_axis_angle([0.0, 0, 0], 1.0)
    with pytest.raises(ValueError, match=r"^angle: NaN or inf is not allowed, got nan$"):
        Q.from_axis_angle([1.0, 0, 0], math.nan)
    with pytest.raises(ValueError, match=r"^rotvec\[0\]: NaN or inf"):
        Q.from_rotvec([[np.inf, 0, 0]])
    with pytest.raises(ValueError, match=r"^angles: NaN or inf"):
        Q.from_euler("xyz", [0.0, np.nan, 0.0])
    with pytest.raises(ValueError, match=r"^q\[0\]: norm overflows float64"):
        Q.normalize([[1e200, 0, 0, 1e200]])
    with pytest.raises(ValueError, match=r"^q: zero-norm"):
        Q.normalize([1e-160, 0, 0, 0])


def test_exp_overflow_is_an_error():
    np.testing.assert_allclose(Q.exp([1e200, 0, 0, 0.0])[3], math.cos(1e200))
    with pytest.raises(ValueError, match=r"^q: exp overflows float64, scalar part 800 > 709\.78$"):
        Q.exp([0.0, 0, 0, 800.0])
    with pytest.raises(ValueError, match=r"^q\[1\]: exp overflows"):
        Q.exp([[0.0, 0, 0, 1.0], [0.0, 0, 0, 710.0]])


def test_matrix_errors():
    with pytest.raises(ValueError, match=r"^matrix: not a rotation matrix .*det = -1"):
        Q.from_matrix(np.diag([1.0, 1.0, -1.0]))
    stack = np.stack([np.eye(3), np.eye(3), 2 * np.eye(3)])
    with pytest.raises(ValueError, match=r"^matrix\[2\]: not a rotation matrix .*max \|MᵀM − I\| = 3"):
        Q.from_matrix(stack)
    stack[1, 0, 1] = np.nan
    with pytest.raises(ValueError, match=r"^matrix\[1\]: NaN or inf is not allowed"):
        Q.from_matrix(stack)


def test_make_continuous_errors():
    with pytest.raises(ValueError, match=r"^qs: expected a sequence of shape \(n, \.\.\., 4\), got \(4,\)$"):
        Q.make_continuous(Q.identity())
    with pytest.raises(ValueError, match=r"^axis: expected a leading axis of qs \(shape \(3, 4\)\), got 1$"):
        Q.make_continuous(Q.identity(3), axis=1)
    with pytest.raises(ValueError, match=r"^axis: .*got -1$"):
        Q.make_continuous(Q.identity(3), axis=-1)
    with pytest.raises(ValueError, match=r"^qs\[1\]: zero-norm"):
        Q.make_continuous(np.array([[0, 0, 0, 1.0], [0, 0, 0, 0]]))


@pytest.mark.parametrize("seq", ["XYX1", "xYz", "XXY", "", "abc", "XY", 3])
def test_invalid_euler_sequence(seq):
    with pytest.raises(ValueError, match=rf"^seq: expected one of XYZ, .* got {seq!r}$"):
        Q.from_euler(seq, [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"^seq: "):
        Q.to_euler(Q.identity(), seq)


def test_to_euler_floats_is_to_euler_as_plain_floats():
    """The hot-path form gives the same bits as ``to_euler`` and raises the same errors."""
    rng = np.random.default_rng(7)
    for q in rng.normal(size=(50, 4)):
        for seq in ("ZYX", "zxz", "ZXY"):
            got = Q.to_euler_floats(tuple(q.tolist()), seq)
            assert type(got) is tuple and all(type(a) is float for a in got)
            assert [a.hex() for a in got] == [a.hex() for a in Q.to_euler(q, seq).tolist()]
    with pytest.raises(ValueError):
        Q.to_euler_floats((0.0, 0.0, 0.0, 0.0), "ZYX")
