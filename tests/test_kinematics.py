"""Kinematics: forward/inverse round trips, nearest-solution continuity, gimbal lock,
pointing, rates, and reachability (hypothesis, seeded; scipy as an oracle)."""

import math
import tomllib
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quatgimbal import config
from quatgimbal import quaternion as Q
from quatgimbal.errors import ReachabilityError, SingularityError
from quatgimbal.kinematics import Chain, ClampReport

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = sorted((ROOT / "configs").glob("*.toml"))
NAMES3 = [p.stem for p in CONFIGS if "3axis" in p.stem]
NAMES2 = [p.stem for p in CONFIGS if "pan-tilt" in p.stem]
SETTINGS = settings(derandomize=True, max_examples=25, deadline=None)
DEG = math.pi / 180.0
ZXY = [[0, 0, 1], [1, 0, 0], [0, 1, 0]]
TOL = 1e-9  # rad, orientation round trips


def unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


@pytest.fixture(scope="module")
def shipped(tmp_path_factory):
    """Every shipped config's chain. A sim config whose MJCF scene is not there yet is
    parsed with a placeholder scene (kinematics reads only joints and payload)."""
    placeholder = tmp_path_factory.mktemp("mjcf") / "scene.xml"
    placeholder.write_text("<mujoco/>\n")
    chains = {}
    for path in CONFIGS:
        data = tomllib.loads(path.read_text())
        backend = data["backend"]
        if backend["kind"] == "sim" and not (path.parent / backend["model"]).is_file():
            backend["model"] = str(placeholder)
        chains[path.stem] = Chain.from_config(config.parse(data, path))
    return chains


def random_angles(chain, rng, count, margin=0.0):
    lo, hi = chain.limits[:, 0] + margin, chain.limits[:, 1] - margin
    lo, hi = np.maximum(lo, -math.pi), np.minimum(hi, math.pi)
    return lo + (hi - lo) * rng.random((count, chain.n))


def assert_same_orientation(p, q, atol=TOL):
    assert np.max(Q.angle_between(p, q)) < atol


axis_sets = st.integers(0, 2**32 - 1).map(lambda seed: np.random.default_rng(seed))


def random_chain(rng, n=3, limits=None, payload=True):
    """Random unit axes, consecutive ones at least ~6° from parallel, random payload rotation."""
    while True:
        axes = unit(rng.normal(size=(n, 3)))
        if all(np.linalg.norm(np.cross(axes[i], axes[i + 1])) > 0.1 for i in range(n - 1)):
            break
    rotation = unit(rng.normal(size=4)) if payload else (0, 0, 0, 1)
    forward = unit(rng.normal(size=3))
    if n == 2:  # the forward axis must not be parallel to the tilt axis
        while np.linalg.norm(np.cross(Q.rotate(rotation, forward), axes[1])) < 0.1:
            forward = unit(rng.normal(size=3))
    return Chain(axes, limits=limits, payload_rotation=rotation, forward=forward)


# ------------------------------------------------------------------- the chain itself


def test_from_config_carries_names_limits_and_rates(shipped):
    chain = shipped["sim-3axis"]
    assert chain.n == 3 and chain.names == ("yaw", "roll", "pitch")
    np.testing.assert_allclose(chain.axes, ZXY)
    np.testing.assert_allclose(chain.limits, np.radians([[-175, 175], [-95, 95], [-120, 120]]))
    np.testing.assert_allclose(chain.max_rates, np.radians([180] * 3))
    np.testing.assert_allclose(chain.max_accels, np.radians([1200] * 3))
    assert shipped["sim-pan-tilt"].n == 2 and shipped["sim-pan-tilt"].names == ("pan", "tilt")


def test_forward_is_the_product_of_the_joint_rotations():
    rotation = unit([0.1, -0.2, 0.3, 0.9])
    chain = Chain(ZXY, payload_rotation=rotation)
    angles = np.array([0.4, -0.3, 1.1])
    expected = Q.multiply(Q.multiply(Q.multiply(Q.from_axis_angle([0, 0, 1], 0.4), Q.from_axis_angle([1, 0, 0], -0.3)),
                                     Q.from_axis_angle([0, 1, 0], 1.1)), rotation)
    assert_same_orientation(chain.forward(angles), expected, 1e-15)
    batch = np.stack([angles, -angles]).reshape(2, 1, 3)
    assert chain.forward(batch).shape == (2, 1, 4)
    assert_same_orientation(chain.forward(batch)[0, 0], expected, 1e-15)


def test_forward_floats_is_forward_in_plain_floats():
    """The control loop's single pose: the same bits as forward(), a tuple of floats."""
    chain = Chain(ZXY, payload_rotation=unit([0.1, -0.2, 0.3, 0.9]))
    for angles in (np.array([0.4, -0.3, 1.1]), np.array([0, 1, 2]), [0.4, -0.3, 1.1]):
        q = chain.forward_floats(angles)
        assert type(q) is tuple and all(type(c) is float for c in q)
        assert q == tuple(chain.forward(angles).tolist())
    with pytest.raises(ValueError, match="finite"):
        chain.forward_floats(np.array([0.0, np.nan, 0.0]))


def test_forward_matches_scipy_intrinsic_zxy():
    Rotation = pytest.importorskip("scipy.spatial.transform").Rotation
    angles = np.random.default_rng(1).uniform(-3, 3, (500, 3))
    expected = Rotation.from_euler("ZXY", angles).as_quat()
    assert_same_orientation(Chain(ZXY).forward(angles), expected, 1e-13)


def test_bad_chains_are_rejected():
    with pytest.raises(ValueError, match="parallel"):
        Chain([[0, 0, 1], [0, 0, -1], [0, 1, 0]])
    with pytest.raises(ValueError, match="unit"):
        Chain([[0, 0, 2], [1, 0, 0], [0, 1, 0]])
    with pytest.raises(ValueError, match="shape"):
        Chain([[0, 0, 1]])
    with pytest.raises(ValueError, match="min < max"):
        Chain(ZXY, limits=[[1, -1], [0, 1], [0, 1]])
    with pytest.raises(ValueError, match="cannot aim"):
        Chain([[0, 0, 1], [0, 1, 0]], forward=(0, 1, 0))


def test_bad_inputs_name_the_argument():
    chain = Chain(ZXY)
    with pytest.raises(ValueError, match=r"q: expected shape \(\.\.\., 4\)"):
        chain.inverse([1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"q\[1\]: expected a nonzero quaternion"):
        chain.inverse([[0, 0, 0, 1.0], [0, 0, 0, 0]])
    with pytest.raises(ValueError, match=r"q\[0\]: expected finite"):
        chain.inverse([[np.nan, 0, 0, 1.0]])
    with pytest.raises(ValueError, match="policy"):
        chain.inverse([0, 0, 0, 1.0], policy="wrap")
    with pytest.raises(ValueError, match="near"):
        chain.inverse(np.tile([0, 0, 0, 1.0], (3, 1)), near=np.zeros((2, 3)))


# ------------------------------------------------------------------- 3-axis inverse


def test_yaw_30_pitch_minus_20_by_hand(shipped):
    chain = shipped["sim-3axis"]
    q = Q.from_euler("ZYX", [30, -20, 0], degrees=True)
    by_hand = Q.multiply(Q.from_axis_angle([0, 0, 1], 30 * DEG), Q.from_axis_angle([0, 1, 0], -20 * DEG))
    assert_same_orientation(q, by_hand, 1e-15)
    for target in (q, by_hand, q[None]):
        np.testing.assert_allclose(np.reshape(chain.inverse(target), 3), [30 * DEG, 0.0, -20 * DEG], atol=1e-12)


@pytest.mark.parametrize("name", NAMES3)
@SETTINGS
@given(rng=axis_sets)
def test_inverse_round_trip_on_shipped_chains(shipped, name, rng):
    chain = shipped[name]
    q = chain.forward(random_angles(chain, rng, 200))
    angles = chain.inverse(q)
    assert_same_orientation(chain.forward(angles), q)
    assert np.all((angles >= chain.limits[:, 0]) & (angles <= chain.limits[:, 1]))
    for k in range(5):  # the single-call fast path gives the batch answer, for an array, a tuple or a list
        for single in (q[k], tuple(q[k].tolist()), q[k].tolist(), tuple(q[k])):  # the last: numpy scalars
            np.testing.assert_allclose(chain.inverse(single), angles[k], atol=1e-12)
            got, report = chain.inverse(single, near=angles[k], policy="clamp", max_jump=0.1)
            np.testing.assert_allclose(got, angles[k], atol=1e-12)
            assert not report


def test_a_single_orientation_as_a_tuple_takes_the_fast_path(shipped):
    """The control loop's plain-Python math gives tuples: they must not fall to the batch
    path (which costs over ten times as much per call)."""
    chain = shipped["sim-3axis"]
    q = tuple(chain.forward(np.array([0.3, 0.1, -0.2])).tolist())
    assert chain._fast_inverse(q, None, None) is not None
    assert chain._fast_inverse(list(q), None, None) is not None
    assert chain._fast_inverse(tuple(np.array(q)), None, None) is not None  # numpy float64 items
    assert chain._fast_inverse((1, 0, 0, 0), None, None) is None  # not floats: the batch path validates


@SETTINGS
@given(rng=axis_sets)
def test_inverse_round_trip_for_random_axes(rng):
    chain = random_chain(rng)
    q = chain.forward(rng.uniform(-math.pi, math.pi, (300, 3)))
    assert_same_orientation(chain.forward(chain.inverse(q)), q)
    near = rng.uniform(-4, 4, (300, 3))
    assert_same_orientation(chain.forward(chain.inverse(q, near=near)), q)
    for k in range(5):
        np.testing.assert_allclose(chain.inverse(q[k], near=near[k]), chain.inverse(q[k:k + 1], near=near[k])[0],
                                   atol=1e-12)


@SETTINGS
@given(rng=axis_sets)
def test_every_solution_satisfies_forward(rng):
    chain = random_chain(rng)
    q = chain.forward(rng.uniform(-math.pi, math.pi, (300, 3)))
    sols = chain.solutions(q)
    assert sols.shape == (300, 2, 3)
    assert np.all((sols >= -math.pi) & (sols < math.pi))
    for b in range(2):
        assert_same_orientation(chain.forward(sols[:, b]), q)
    shifted = sols[:, 0] + 2 * math.pi * rng.integers(-2, 3, (300, 3))  # 2π copies too
    assert_same_orientation(chain.forward(shifted), q)


@SETTINGS
@given(rng=axis_sets)
def test_random_orientations_are_solved_or_outside_the_workspace(rng):
    """Axis sets that cannot reach every orientation say so; the rest round-trip."""
    chain = random_chain(rng)
    q = unit(rng.normal(size=(300, 4)))
    angles, report = chain.inverse(q, policy="clamp")
    assert not report.names  # no limits
    inside = np.array([True] * len(q))
    try:
        chain.solutions(q)
    except ReachabilityError as exc:
        assert "workspace" in str(exc)
        inside = np.array([_reachable(chain, qq) for qq in q])
        assert report.outside_workspace == np.count_nonzero(~inside) > 0
    assert_same_orientation(chain.forward(angles[inside]), q[inside])


def _reachable(chain, q):
    try:
        chain.solutions(q)
        return True
    except ReachabilityError:
        return False


def test_nearest_solution_and_its_2pi_copies():
    chain = Chain(ZXY, limits=np.radians([[-400, 400], [-95, 95], [-180, 180]]))
    q = chain.forward([170 * DEG, 10 * DEG, 0.0])
    np.testing.assert_allclose(chain.inverse(q), [170 * DEG, 10 * DEG, 0.0], atol=1e-12)
    # near −190° the 2π copy −190° is taken (530° would be outside the limits)
    np.testing.assert_allclose(chain.inverse(q, near=[-190 * DEG, 0, 0]), [-190 * DEG, 10 * DEG, 0.0], atol=1e-12)
    # the other branch (yaw − 180°, roll 170°) is outside the roll limits: never chosen
    flipped = chain.inverse(q, near=[-10 * DEG, 170 * DEG, 180 * DEG])
    assert abs(flipped[1] - 10 * DEG) < 1e-12


def test_scipy_as_euler_zxy_is_the_solution_where_unique():
    Rotation = pytest.importorskip("scipy.spatial.transform").Rotation
    q = Rotation.random(5000, random_state=7).as_quat()
    # roll limited to ±90°: one solution inside, the one scipy returns
    chain = Chain(ZXY, limits=[[-math.pi, math.pi], [-math.pi / 2, math.pi / 2], [-math.pi, math.pi]])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # scipy warns at gimbal lock
        expected = Rotation.from_quat(q).as_euler("ZXY")
    unique = np.abs(np.cos(expected[:, 1])) > 1e-6
    got = chain.inverse(q[unique])
    diff = (got - expected[unique] + math.pi) % (2 * math.pi) - math.pi
    assert np.abs(diff).max() < 1e-9
    # without limits scipy's answer is one of the two solutions
    sols = Chain(ZXY).solutions(q[unique])
    diff = (sols - expected[unique][:, None] + math.pi) % (2 * math.pi) - math.pi
    assert np.abs(diff).max(axis=-1).min(axis=-1).max() < 1e-9


# ------------------------------------------------------------------- continuity and lock


def smooth_path(chain, rng, count=300):
    """A smooth random orientation path around a random pose and its largest step (rad)."""
    start = chain.forward(random_angles(chain, rng, 1, margin=0.3)[0])
    t = np.linspace(0.0, 1.0, count)[:, None]
    amp, freq, phase = 0.6 * rng.normal(size=(3, 3)), rng.uniform(0.2, 1.5, (1, 3)), rng.uniform(0, 6.3, (1, 3))
    rotvec = sum(amp[k] * np.sin(2 * math.pi * freq[0, k] * t + phase[0, k]) for k in range(3))
    q = Q.multiply(start, Q.from_rotvec(rotvec - rotvec[0]))
    return q, float(np.max(Q.angle_between(q[1:], q[:-1])))


def follow(chain, qs, near, max_jump=0.5):
    """Solve a path sample by sample, each nearest the previous solution; stops at the
    first ReachabilityError and returns (angles so far, the error or None)."""
    out = []
    for q in qs:
        try:
            near = chain.inverse(q, near=near, max_jump=max_jump)
        except ReachabilityError as exc:
            return np.array(out), exc
        out.append(near)
    return np.array(out), None


@pytest.mark.parametrize("kind", ["shipped", "random"])
@SETTINGS
@given(rng=axis_sets)
def test_nearest_rule_is_continuous_along_smooth_paths(shipped, kind, rng):
    chain = shipped["sim-3axis"] if kind == "shipped" else random_chain(rng, limits=np.radians([[-175, 175]] * 3))
    qs, step = smooth_path(chain, rng)
    angles, error = follow(chain, qs, chain.inverse(qs[0]))
    if error is not None:  # a limit forces a jump or an end: said clearly, never silently
        message = str(error)
        k = len(angles)
        _, report = chain.inverse(qs[k], near=angles[-1] if k else None, max_jump=0.5, policy="clamp")
        assert isinstance(report, ClampReport) and report
        if "workspace" in message:  # random axes may not reach every orientation
            assert report.outside_workspace == 1
        else:
            assert "limits are" in message and any(repr(name) in message for name in report.names)
            assert max(report.count) == 1
    if len(angles) < 2:
        return
    assert_same_orientation(chain.forward(angles), qs[:len(angles)])
    jumps = np.abs(np.diff(angles, axis=0)).max(axis=1)
    dist = chain.singularity_distance(angles)
    away = np.minimum(dist[1:], dist[:-1]) > 0.05
    # joint speed <= |J⁻¹| |ω| and |J⁻¹| <= 3 / |det J| for unit-column Jacobians
    assert np.all(jumps[away] <= 4.0 * step / np.minimum(dist[1:], dist[:-1])[away] + 1e-9)


def test_a_jump_forced_by_a_limit_is_reported_not_taken():
    """Roll past its 95° limit: the other branch (yaw and pitch flipped by 180°) is inside
    the limits, but reaching it is a jump."""
    chain = Chain(ZXY, limits=np.radians([[-180, 180], [-95, 95], [-180, 180]]), names=["yaw", "roll", "pitch"])
    q = chain.forward(np.radians([20, 96, 10]))
    near = np.radians([20, 94.9, 10])
    flipped = chain.inverse(q, near=near)  # without max_jump: the nearest solution inside
    assert abs(flipped[1] - 84 * DEG) < 1e-9 and abs(flipped[0] - (20 - 180) * DEG) < 1e-9
    with pytest.raises(ReachabilityError, match=r"to stay continuous, joint 'roll' needs 96\.00° but its limits "
                                                r"are \[-95\.00°, 95\.00°\]; the nearest solution inside the "
                                                r"limits is a jump of more than max_jump = 11\.46°"):
        chain.inverse(q, near=near, max_jump=0.2)
    clamped, report = chain.inverse(q, near=near, max_jump=0.2, policy="clamp")
    np.testing.assert_allclose(clamped, np.radians([20, 95, 10]), atol=1e-12)
    assert report.names == ("roll",) and report.count == (1,)
    assert report.needed[0] == pytest.approx(96 * DEG) and report.limit[0] == pytest.approx(95 * DEG)


@pytest.mark.parametrize("varying", [False, True])
def test_continuous_through_exact_gimbal_lock(shipped, varying):
    """Roll through exactly 90° (Z-X-Y lock): at the lock the yaw is kept from near and the
    pitch takes the rest; the path stays continuous on both sides."""
    chain = shipped["sim-3axis"]
    roll = np.radians(np.linspace(85, 95, 41))
    assert np.any(roll == math.pi / 2)
    yaw = 0.5 + (np.linspace(0, 0.05, 41) if varying else 0.0)
    pitch = 0.2 - (np.linspace(0, 0.04, 41) if varying else 0.0)
    truth = np.stack(np.broadcast_arrays(yaw, roll, pitch), axis=-1)
    qs = chain.forward(truth)
    angles, error = follow(chain, qs, truth[0])
    assert error is None
    assert_same_orientation(chain.forward(angles), qs, 1e-9)
    lock = int(np.flatnonzero(roll == math.pi / 2)[0])
    assert chain.singularity_distance(angles[lock]) < 1e-12
    assert angles[lock, 0] == angles[lock - 1, 0]  # outer angle kept from near
    assert np.abs(np.diff(angles, axis=0)).max() < 3 * np.radians(10 / 40)
    if not varying:
        np.testing.assert_allclose(angles, truth, atol=1e-7)


def test_at_lock_outer_angle_comes_from_near():
    chain = Chain(ZXY)
    q = chain.forward([0.5, math.pi / 2, 0.2])  # only yaw + pitch = 0.7 matters
    for near_yaw in (-1.0, 0.0, 0.3, 2.0):
        angles = chain.inverse(q, near=[near_yaw, 1.5, 0.0])
        assert angles[0] == near_yaw
        assert angles[0] + angles[2] == pytest.approx(0.7, abs=1e-12)
        assert_same_orientation(chain.forward(angles), q)
    sols = chain.solutions(q, near=[0.3, 0, 0])
    np.testing.assert_allclose(sols[0], sols[1], atol=1e-7)
    assert sols[0, 0] == 0.3


@SETTINGS
@given(rng=axis_sets)
def test_near_lock_the_round_trip_stays_exact(rng):
    chain = Chain(ZXY)
    base = rng.uniform(-3, 3, (200, 3))
    base[:, 1] = math.pi / 2 + rng.choice([-1, 1], 200) * 10.0 ** rng.uniform(-14, -3, 200)
    q = chain.forward(base)
    near = base + rng.normal(scale=0.1, size=base.shape)
    assert_same_orientation(chain.forward(chain.inverse(q, near=near)), q, 1e-9)


# ------------------------------------------------------------------- singularities, rates


def test_singularity_distance():
    zxy, pan_tilt = Chain(ZXY), Chain([[0, 0, 1], [0, 1, 0]])
    roll = np.linspace(-3, 3, 13)
    angles = np.stack([np.full(13, 0.4), roll, np.full(13, -0.7)], axis=-1)
    np.testing.assert_allclose(zxy.singularity_distance(angles), np.abs(np.cos(roll)), atol=1e-15)
    np.testing.assert_allclose(np.abs(np.linalg.det(zxy.jacobian(angles))), np.abs(np.cos(roll)), atol=1e-14)
    tilt = np.stack([np.full(13, 0.4), roll], axis=-1)
    np.testing.assert_allclose(pan_tilt.singularity_distance(tilt), np.abs(np.cos(roll)), atol=1e-15)
    # 2-axis: the sine of the angle between pan axis and pointing direction
    f = pan_tilt.forward_direction(tilt)
    np.testing.assert_allclose(pan_tilt.singularity_distance(tilt), np.linalg.norm(np.cross(f, [0, 0, 1]), axis=-1),
                               atol=1e-15)


def test_jacobian_columns_are_the_axes_in_the_base_frame():
    chain = Chain(ZXY)
    jac = chain.jacobian([math.pi / 2, 0.0, 0.3])  # columns z, Rz(90°) x = y, Rz(90°) y = −x
    np.testing.assert_allclose(jac, [[0, 0, -1], [0, 1, 0], [1, 0, 0]], atol=1e-15)
    assert chain.jacobian(np.zeros((4, 2, 3))).shape == (4, 2, 3, 3)


@pytest.mark.parametrize("n", [2, 3])
@SETTINGS
@given(rng=axis_sets)
def test_angular_velocity_is_the_derivative_of_forward(n, rng):
    chain = random_chain(rng, n=n)
    angles, rates, h = rng.uniform(-3, 3, n), rng.normal(size=n), 1e-6
    dq = (chain.forward(angles + h * rates) - chain.forward(angles - h * rates)) / (2 * h)
    omega = 2.0 * Q.multiply(dq, Q.conjugate(chain.forward(angles)))[:3]  # base frame
    np.testing.assert_allclose(chain.angular_velocity(angles, rates), omega, atol=1e-7)


@pytest.mark.parametrize("n", [2, 3])
@SETTINGS
@given(rng=axis_sets)
def test_joint_rates_invert_angular_velocity_away_from_singularities(n, rng):
    chain = random_chain(rng, n=n)
    angles, rates = rng.uniform(-3, 3, (200, n)), rng.normal(size=(200, n))
    angles = angles[chain.singularity_distance(angles) > 0.05]
    rates = rates[: len(angles)]
    omega = chain.angular_velocity(angles, rates)
    np.testing.assert_allclose(chain.joint_rates(angles, omega), rates, atol=1e-9 / 0.05 ** 2)
    np.testing.assert_allclose(chain.joint_rates(angles, omega, least_squares=True, damping=0.01), rates,
                               atol=1e-9 / 0.05 ** 2)


@SETTINGS
@given(rng=axis_sets)
def test_two_axis_single_pose_rates_equal_the_batch_svd_answer(rng):
    """One pose takes a plain-Python path (normal equations) where the damping cannot act;
    it must give the batch (SVD) answer, near gimbal lock included (there it hands over)."""
    chain = random_chain(rng, n=2)
    angles = rng.uniform(-3, 3, (60, 2))
    angles[:10, 1] = math.pi / 2 + rng.normal(scale=0.02, size=10)  # near lock for a pan-tilt's axes
    omega = rng.normal(size=(60, 3))
    for damping in (0.05, 0.2):
        batch = chain.joint_rates(angles, omega, least_squares=True, damping=damping)
        for k in range(len(angles)):
            single = chain.joint_rates(angles[k], omega[k], least_squares=True, damping=damping)
            np.testing.assert_allclose(single, batch[k], rtol=1e-9, atol=1e-9 * (1 + np.abs(batch[k]).max()))


def test_pan_tilt_rates_follow_the_forward_axis_and_drop_the_twist():
    chain = Chain([[0, 0, 1], [0, 1, 0]])
    angles = np.array([0.3, -0.4])
    f = chain.forward_direction(angles)
    omega = np.array([0.2, -0.5, 0.9])
    rates = chain.joint_rates(angles, omega)
    made = chain.angular_velocity(angles, rates)
    np.testing.assert_allclose(np.cross(made, f), np.cross(omega, f), atol=1e-14)  # same forward-axis motion
    np.testing.assert_allclose(chain.joint_rates(angles, omega + 3.0 * f), rates, atol=1e-14)  # twist ignored


def test_joint_rates_at_lock_raise_or_damp():
    chain = Chain(ZXY, names=["yaw", "roll", "pitch"])
    lock = [0.2, math.pi / 2, 0.1]
    with pytest.raises(SingularityError, match=r"yaw 11\.46°, roll 90\.00°.*'yaw'.*'pitch'.*least_squares=True"):
        chain.joint_rates(lock, [0.0, 0.0, 1.0])
    with pytest.raises(SingularityError, match="pointing direction"):
        Chain([[0, 0, 1], [0, 1, 0]]).joint_rates([0.0, math.pi / 2], [1.0, 0, 0])
    omega = np.array([0.3, 1.0, 0.5])
    damped = chain.joint_rates(lock, omega, least_squares=True, damping=0.05)
    assert np.all(np.isfinite(damped)) and np.linalg.norm(damped) <= np.linalg.norm(omega) / 0.05
    reachable = chain.angular_velocity(lock, [0.0, 0.7, 0.0])  # pure roll is still possible
    np.testing.assert_allclose(chain.joint_rates(lock, reachable, least_squares=True), [0, 0.7, 0], atol=1e-12)
    # continuous as the pose approaches the lock
    near = [0.2, math.pi / 2 - 1e-7, 0.1]
    np.testing.assert_allclose(chain.joint_rates(near, omega, least_squares=True), damped, atol=1e-4)


# ------------------------------------------------------------------- pointing


@pytest.mark.parametrize("name", NAMES2)
@SETTINGS
@given(rng=axis_sets)
def test_pan_tilt_points_at_reachable_directions(shipped, name, rng):
    chain = shipped[name]
    d = chain.forward_direction(random_angles(chain, rng, 300)) * rng.uniform(0.1, 10, (300, 1))
    angles = chain.point(d)
    assert np.max(chain.pointing_error(d, angles)) < TOL
    np.testing.assert_allclose(chain.point(d[0]), angles[0], atol=1e-12)


@SETTINGS
@given(rng=axis_sets)
def test_two_axis_inverse_aims_and_reports_the_twist(rng):
    chain = random_chain(rng, n=2)
    angles = rng.uniform(-3, 3, (300, 2))
    twist = rng.uniform(-1, 1, 300)
    q = Q.multiply(chain.forward(angles), Q.from_axis_angle(chain.forward_axis, twist))
    solved = chain.inverse(q)
    assert np.max(chain.pointing_error(chain.forward_direction(angles), solved)) < TOL
    residual = chain.residual(q, solved)
    same = np.abs((solved - angles + math.pi) % (2 * math.pi) - math.pi).max(axis=1) < 1e-9
    assert same.any()
    np.testing.assert_allclose(residual[same] @ chain.forward_axis, twist[same], atol=1e-9)
    np.testing.assert_allclose(np.cross(residual, chain.forward_axis), 0.0, atol=1e-9)
    assert_same_orientation(Q.multiply(chain.forward(solved), Q.from_rotvec(residual)), q)
    for b, sol in enumerate(np.moveaxis(chain.solutions(q), 1, 0)):
        assert np.max(chain.pointing_error(chain.forward_direction(angles), sol)) < TOL, b


def test_pan_tilt_by_hand_and_through_its_lock():
    chain = Chain([[0, 0, 1], [0, 1, 0]], limits=np.radians([[-175, 175], [-120, 120]]))
    np.testing.assert_allclose(chain.point(np.array([1.0, 1.0, -math.sqrt(2)])), [45 * DEG, 45 * DEG], atol=1e-12)
    # straight down, along the pan axis: pan kept from near, tilt 90°
    np.testing.assert_allclose(chain.point(np.array([0, 0, -1.0]), near=[0.7, 80 * DEG]), [0.7, 90 * DEG], atol=1e-12)
    # a path over the nadir: pan stays, tilt goes past 90°
    path = np.stack([np.linspace(0.05, -0.05, 21), np.zeros(21), -np.ones(21)], axis=-1)
    path[10, 0] = 0.0
    near, out = [0.0, 85 * DEG], []
    for d in path:
        near = chain.point(d, near=near, max_jump=0.5)
        out.append(near)
    out = np.array(out)
    np.testing.assert_array_equal(out[:, 0], 0.0)
    np.testing.assert_allclose(out[:, 1], math.pi / 2 + np.arctan2(-path[:, 0], 1.0), atol=1e-12)
    # with tilt limited to ±90° the far side needs pan ±180°: out of reach, said so
    limited = Chain([[0, 0, 1], [0, 1, 0]], limits=np.radians([[-175, 175], [-90, 90]]))
    with pytest.raises(ReachabilityError, match="limits are"):
        limited.point(path[-1], near=[0.0, 90 * DEG], max_jump=0.5)


def test_three_axis_point_keeps_roll_level_and_is_exact(shipped):
    chain = shipped["sim-3axis"]
    np.testing.assert_allclose(chain.point(np.array([0.0, 1.0, 1.0])), [90 * DEG, 0.0, -45 * DEG], atol=1e-12)
    rng = np.random.default_rng(3)
    d = chain.forward_direction(random_angles(chain, rng, 300, margin=0.2))
    angles, report = chain.point(d, policy="clamp")
    ok = ~report.mask.any(axis=-1)
    assert ok.mean() > 0.9
    assert np.max(chain.pointing_error(d[ok], angles[ok])) < TOL
    # near a pose, the solution is the nearby one (roll held)
    near = np.array([0.3, 0.4, -0.2])
    target = chain.forward_direction(near + [0.01, 0.0, 0.02])
    assert np.abs(chain.point(target, near=near) - near).max() < 0.03


# ------------------------------------------------------------------- reachability


def test_out_of_reach_names_joint_angle_and_limit(shipped):
    chain = shipped["sim-3axis"]
    q = chain.forward(np.radians([0.0, 0.0, 150.0]))  # pitch 150° (or roll/yaw flipped)
    with pytest.raises(ReachabilityError, match=r"orientation out of reach: joint 'pitch' needs 150\.00° but its "
                                                r"limits are \[-120\.00°, 120\.00°\].*policy='clamp'"):
        chain.inverse(q)
    angles, report = chain.inverse(q, policy="clamp")
    np.testing.assert_allclose(angles, [0, 0, 120 * DEG], atol=1e-12)
    assert report.names == ("pitch",) and report.count == (1,) and report.samples == 1
    assert report.needed == pytest.approx((150 * DEG,)) and report.limit == pytest.approx((120 * DEG,))
    assert "joint 'pitch' clamped in 1 of 1 samples (needed 150.00°, limit 120.00°)" == str(report)
    # reachable: an empty report, nothing changed
    angles, report = chain.inverse(chain.forward([0.1, 0.2, 0.3]), policy="clamp")
    assert not report and str(report) == "nothing clamped" and not report.mask.any()
    np.testing.assert_allclose(angles, [0.1, 0.2, 0.3], atol=1e-12)


def test_batch_reachability_counts_per_joint(shipped):
    chain = shipped["sim-3axis"]
    angles = np.zeros((10, 3))
    angles[2, 2] = 150 * DEG
    angles[5, 2] = -130 * DEG
    angles[7, 1] = 100 * DEG  # its flip (roll 80°) needs pitch 180°
    q = chain.forward(angles)
    with pytest.raises(ReachabilityError, match=r"sample 2 of 10 \(3 out of reach\): .*'pitch' needs 150\.00°"):
        chain.inverse(q)
    clamped, report = chain.inverse(q.reshape(2, 5, 4), policy="clamp")
    assert clamped.shape == (2, 5, 3) and report.mask.shape == (2, 5, 3)
    assert report.samples == 10 and report.names == ("roll", "pitch") and report.count == (1, 2)
    assert report.needed[1] == pytest.approx(150 * DEG) and report.limit[1] == pytest.approx(120 * DEG)
    assert np.array_equal(np.flatnonzero(report.mask.reshape(10, 3).any(axis=1)), [2, 5, 7])
    assert np.all(np.abs(clamped.reshape(10, 3)) <= chain.limits[:, 1])


def test_enforce_limits():
    chain = Chain(ZXY, limits=np.radians([[-10, 10]] * 3), names=["a", "b", "c"])
    ok = np.radians([[1, 2, 3], [-10, 10, 0]])
    np.testing.assert_array_equal(chain.enforce_limits(ok), ok)
    with pytest.raises(ReachabilityError, match=r"sample 1 of 2 .*joint 'c' needs 11\.00°"):
        chain.enforce_limits(np.radians([[1, 2, 3], [0, 0, 11]]))
    clamped, report = chain.enforce_limits(np.radians([[1, 2, 3], [0, 0, 11]]), policy="clamp")
    np.testing.assert_allclose(clamped[1], np.radians([0, 0, 10]))
    assert report.names == ("c",) and report.count == (1,)


def test_pointing_out_of_reach(shipped):
    chain = shipped["sim-pan-tilt"]
    behind_up = np.array([-1.0, 0.001, 1.0])  # needs pan ±180° or tilt beyond 90°
    with pytest.raises(ReachabilityError, match="direction out of reach: joint 'pan' needs"):
        chain.point(behind_up)
    angles, report = chain.point(behind_up, policy="clamp")
    assert report.names and report.count[0] == 1


def test_large_batches_keep_sample_numbers_and_per_sample_near(shipped):
    chain = shipped["sim-3axis"]
    rng = np.random.default_rng(2)
    count = 40_000  # several internal chunks
    angles = random_angles(chain, rng, count, margin=0.05)
    q = chain.forward(angles)
    near = angles + rng.normal(scale=0.01, size=angles.shape)
    np.testing.assert_allclose(chain.inverse(q, near=near), angles, atol=1e-9)
    q[33_333] = chain.forward([0.0, 0.0, 150 * DEG])
    with pytest.raises(ReachabilityError, match=r"sample 33333 of 40000 \(1 out of reach\): .*'pitch' needs 150"):
        chain.inverse(q, near=near)
    q[20_001] = 0.0
    with pytest.raises(ValueError, match=r"q\[20001\]: expected a nonzero quaternion"):
        chain.inverse(q)


@SETTINGS
@given(rng=axis_sets)
def test_three_axis_point_for_random_axes(rng):
    chain = random_chain(rng)
    angles = rng.uniform(-3, 3, (200, 3))
    d = chain.forward_direction(angles)
    solved = chain.point(d, near=angles + rng.normal(scale=0.05, size=angles.shape))
    assert np.max(chain.pointing_error(d, solved)) < TOL
