"""Joint trajectories: limits respected, time scaling local to gimbal lock, no jumps."""

import math
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

from quatgimbal import config
from quatgimbal import quaternion as Q
from quatgimbal.errors import ReachabilityError
from quatgimbal.kinematics import Chain
from quatgimbal.trajectory import JointTrajectory, Move, Waypoints, joint_trajectory, min_jerk
from quatgimbal.config import load_trajectory

ROOT = Path(__file__).resolve().parents[1]
DEG = math.pi / 180.0
RATE_HZ = 200.0


@pytest.fixture(scope="module")
def chain3():
    return Chain.from_config(config.load(ROOT / "configs/sim-3axis.toml"))


def lock_pass(chain, roll_deg):
    """A smooth path whose middle waypoint has roll ``roll_deg`` (lock at 90°) on the
    yaw-roll-pitch gimbal, timed well inside the joint limits away from the lock."""
    angles = np.radians([[0, 0, 0], [40, 45, 10], [80, roll_deg, -10], [120, 40, 20], [150, 0, 0]])
    return Waypoints(chain.forward(angles), max_rate=90 * DEG, max_accel=360 * DEG)


@pytest.fixture(scope="module")
def near_lock(chain3):
    path = lock_pass(chain3, 88.0)
    return path, joint_trajectory(path, chain3, RATE_HZ)


def test_every_joint_limit_is_respected(chain3, near_lock):
    _, jt = near_lock
    lo, hi = chain3.limits[:, 0], chain3.limits[:, 1]
    assert np.all(jt.angles >= lo) and np.all(jt.angles <= hi)
    assert np.all(np.abs(jt.rates) <= chain3.max_rates)
    assert np.all(np.abs(jt.accels) <= chain3.max_accels)
    # the samples themselves, differentiated, agree (what the servo actually gets)
    dt = 1.0 / RATE_HZ
    fd_rate = np.diff(jt.angles, axis=0) / dt
    fd_accel = np.diff(jt.angles, 2, axis=0) / dt**2
    assert np.all(np.abs(fd_rate) <= chain3.max_rates * 1.005)
    assert np.all(np.abs(fd_accel) <= chain3.max_accels * 1.02)
    # and the limits were what slowed it down: the yaw or pitch runs close to one
    assert np.max(np.abs(jt.rates[:, [0, 2]]) / chain3.max_rates[[0, 2]]) > 0.9 or \
        np.max(np.abs(jt.accels[:, [0, 2]]) / chain3.max_accels[[0, 2]]) > 0.9


def test_samples_reach_their_targets(chain3, near_lock):
    path, jt = near_lock
    assert np.max(Q.angle_between(chain3.forward(jt.angles), jt.q_target)) < 1e-9
    assert np.max(Q.angle_between(path.at(jt.tau)[0], jt.q_target)) < 1e-12
    assert Q.angle_between(jt.q_target[-1], path.qs[-1]) < 1e-9
    assert jt.t[1] - jt.t[0] == pytest.approx(1.0 / RATE_HZ) and jt.t[-1] >= jt.duration


def test_time_scaling_is_local_to_the_lock(near_lock):
    path, jt = near_lock
    report = jt.report
    assert jt.duration > path.duration + 0.05
    assert report.original_duration == pytest.approx(path.duration)
    assert report.duration == pytest.approx(jt.duration)
    assert np.all(jt.tau_rate <= 1.0 + 1e-12)
    slow = jt.tau_rate < 1.0 - 1e-6
    assert slow.any()
    roll = np.degrees(jt.angles[:, 1])
    assert roll[slow].min() > 75.0, "slowed down away from the lock"
    # elsewhere the original timing is kept exactly: τ(t) = t before the slow stretch
    first = int(np.argmax(slow))
    assert np.allclose(jt.tau[:first], jt.t[:first], atol=1e-9)
    assert len(report.regions) == 1
    region = report.regions[0]
    assert region.joint in ("yaw", "pitch") and region.limit in ("rate", "accel")
    lock_time = path.times[2]
    assert region.start < lock_time < region.end
    assert region.end - region.start < 0.3 * path.duration
    assert region.new_end - region.new_start > region.end - region.start
    assert "yaw" in str(report) or "pitch" in str(report)
    assert asdict(report)["regions"][0]["joint"] == region.joint  # JSON-able for the run record


def test_far_from_lock_nothing_is_slowed(chain3):
    path = lock_pass(chain3, 60.0)
    jt = joint_trajectory(path, chain3, RATE_HZ)
    assert not jt.report and jt.duration == pytest.approx(path.duration)
    assert np.all(jt.tau_rate == 1.0)


def test_interpolation_for_another_control_rate(near_lock):
    _, jt = near_lock
    angles, rates = jt.at(jt.t[:50])
    assert np.allclose(angles, jt.angles[:50]) and np.allclose(rates, jt.rates[:50])
    mid = 0.5 * (jt.t[100] + jt.t[101])
    a_mid, _ = jt.at(mid)
    assert np.all(np.minimum(jt.angles[100], jt.angles[101]) - 1e-3 <= a_mid)
    assert np.allclose(jt.at(np.array([mid]))[0][0], a_mid)
    assert np.allclose(jt.at(-1.0)[0], jt.angles[0]) and np.allclose(jt.at(1e3)[1], 0.0)
    assert Q.angle_between(jt.target_at(float(jt.t[300])), jt.q_target[300]) < 1e-12


def test_a_forced_branch_switch_raises_instead_of_jumping(chain3):
    # at roll 89° the yaw swing near the lock runs past the ±175° yaw limit
    with pytest.raises(ReachabilityError, match="yaw"):
        joint_trajectory(lock_pass(chain3, 89.0), chain3, RATE_HZ)


def test_an_orientation_out_of_reach_names_the_joint_and_time(chain3):
    q0 = chain3.forward(np.zeros(3))
    q1 = chain3.forward(np.radians([0.0, 0.0, 119.0]))
    beyond = Q.multiply(q1, Q.from_axis_angle(np.array([0.0, 1.0, 0.0]), 5 * DEG))  # pitch 124°
    with pytest.raises(ReachabilityError, match=r"t = .* s.*pitch"):
        joint_trajectory(Move(q0, beyond, min_jerk(1.0)), chain3, RATE_HZ, near=np.zeros(3))


def test_pan_tilt_follows_a_look_at_file():
    chain = Chain.from_config(config.load(ROOT / "configs/sim-pan-tilt.toml"))
    traj = load_trajectory(ROOT / "configs/trajectories/look_at.toml", chain=chain)
    jt = joint_trajectory(traj, chain, 100.0)
    assert isinstance(jt, JointTrajectory) and jt.names == ("pan", "tilt")
    assert np.all(np.abs(jt.rates) <= chain.max_rates)
    aim = chain.forward_direction(jt.angles)
    wanted = Q.rotate(jt.q_target, chain.forward_axis)
    assert np.max(np.linalg.norm(aim - wanted, axis=1)) < 1e-9


def _sharp_corner():
    """A sampled path that reverses its yaw rate abruptly at 1 s (and ends moving)."""
    from quatgimbal.trajectory.sampled import SampledOrientation

    t = np.linspace(0.0, 2.0, 401)
    yaw = np.where(t < 1.0, t, 2.0 - t) * 1.5
    return SampledOrientation(t, Q.from_euler("ZYX", np.stack([yaw, 0.2 * t, 0.0 * t], axis=1)))


def test_a_sharp_corner_is_replanned_within_the_limits():
    """Without jerk limits the time-optimal timing is bang-bang: the samples at the full
    limits overshoot at the corner by finite differences, so planning retries with a
    lower margin, says so, and hands over a trajectory inside every limit."""
    chain = Chain.from_config(config.load(ROOT / "configs/sim-3axis.toml"))
    chain.max_jerks = np.full(chain.n, np.inf)
    jt = joint_trajectory(_sharp_corner(), chain, 200.0)
    assert jt.report.margin < 0.98
    assert np.all(np.abs(jt.rates) <= chain.max_rates * (1 + 1e-6))
    assert np.all(np.abs(jt.accels) <= chain.max_accels * (1 + 1e-6))


def _too_fast_yaw():
    """A min-jerk yaw turn of 150° in 1 s: peak rate 281°/s against the limit of 180°/s,
    acceleration and jerk of its own within the limits (866°/s², 9000°/s³)."""
    return Move(Q.identity(), Q.from_axis_angle([0.0, 0.0, 1.0], math.radians(150.0)), min_jerk(1.0))


def test_a_slowdown_keeps_the_jerk_limits():
    """The time-optimal warp alone switches the path acceleration at once where it slows
    the turn down (many times the jerk limit); with the config's jerk limits the slowdown
    is smoothed: every sample within the rate, acceleration and jerk limits, nothing
    reported, the turn a little longer than time-optimal."""
    rate = 200.0
    chain = Chain.from_config(config.load(ROOT / "configs/sim-3axis.toml"))
    unlimited = Chain.from_config(config.load(ROOT / "configs/sim-3axis.toml"))
    unlimited.max_jerks = np.full(unlimited.n, np.inf)
    smooth, bang = (joint_trajectory(_too_fast_yaw(), c, rate) for c in (chain, unlimited))
    for jt in (smooth, bang):
        assert jt.report.regions and jt.report.regions[0].limit == "rate"
        assert np.all(np.abs(jt.rates) <= chain.max_rates * (1 + 1e-6))
        assert np.all(np.abs(jt.accels) <= chain.max_accels * (1 + 1e-6))
    jerk = np.abs(np.diff(smooth.angles, n=3, axis=0)) * rate ** 3
    bang_jerk = np.abs(np.diff(bang.angles, n=3, axis=0)) * rate ** 3
    assert np.all(jerk <= chain.max_jerks * 1.05), np.degrees(jerk.max(axis=0))
    assert not smooth.report.jerk_steps
    assert bang_jerk.max() > 3 * chain.max_jerks.max()
    assert bang.duration < smooth.duration < 1.2 * bang.duration


def test_a_timing_s_own_acceleration_step_is_reported():
    """A sampled path that reverses abruptly and ends moving: what no time scaling can
    smooth is named in the report (joint, time, peak, limit), not hidden."""
    chain = Chain.from_config(config.load(ROOT / "configs/sim-3axis.toml"))
    jt = joint_trajectory(_sharp_corner(), chain, 200.0)
    steps = {step.joint: step for step in jt.report.jerk_steps}
    assert "yaw" in steps and steps["yaw"].peak > steps["yaw"].limit == pytest.approx(chain.max_jerks[0])
    assert "the timing's own jerk exceeds the 'yaw' limit" in str(jt.report)
    assert asdict(jt.report)["jerk_steps"][0]["joint"] in steps


def test_the_demo_is_within_the_jerk_limits_where_it_is_slowed():
    """The demo trajectory's slowdown (the yaw rate limit near 6 s) at the demo's 200 Hz:
    every sample within the jerk limits; without the smoothing it peaked at 5.7x."""
    chain = Chain.from_config(config.load(ROOT / "configs/sim-3axis.toml"))
    traj = load_trajectory(ROOT / "configs/trajectories/demo.toml", chain=chain)
    jt = joint_trajectory(traj, chain, 200.0)
    assert jt.report.regions
    jerk = np.abs(np.diff(jt.angles, n=3, axis=0)) * 200.0 ** 3
    assert np.all(jerk <= chain.max_jerks * 1.05), np.degrees(jerk.max(axis=0))
    assert not jt.report.jerk_steps
