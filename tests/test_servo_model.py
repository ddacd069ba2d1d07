"""The Dynamixel servo model: gain mapping, firmware profile, quantization, plant mode."""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quatgimbal.servo import (
    ACCELERATION_UNIT, RAD_PER_TICK, SERVO_SPECS, TICKS_PER_RAD, VELOCITY_UNIT, ServoModel,
    ServoSettings, feedforward_1st_for_back_emf, p_gain_for_kp, plan_profile, profile_limits,
    quantize_present, servo_gains, to_goal_ticks)

VEL = VELOCITY_UNIT * TICKS_PER_RAD  # ticks/s per Profile Velocity unit
ACC = ACCELERATION_UNIT * TICKS_PER_RAD  # ticks/s² per Profile Acceleration unit


# ----------------------------------------------------------------------------- gains


@pytest.mark.parametrize("model, p_gain, kp, kp_digit, damping", [
    ("XM430-W350", 800, 18.9, 0.1, 0.851),
    ("XL430-W250", 640, 5.16, 0.01, 0.235),
    ("XL330-M288", 400, 1.20, 0.01, 0.048),
])
def test_kp_and_damping_match_the_reference_table(model, p_gain, kp, kp_digit, damping):
    spec = SERVO_SPECS[model]
    gains = servo_gains(spec, ServoSettings(p_gain=p_gain))
    assert abs(gains.kp - kp) <= kp_digit / 2  # as printed in servo-model.md
    assert abs(spec.back_emf_damping - damping) <= 0.0005
    assert gains.torque_limit == pytest.approx(spec.stall_torque)


def test_kp_is_stall_times_p_times_0_0057548_and_scales_with_the_divisor():
    spec = SERVO_SPECS["XM430-W350"]
    assert servo_gains(spec, ServoSettings(p_gain=1000)).kp == pytest.approx(4.1 * 1000 * 0.0057548, rel=1e-5)
    halved = servo_gains(spec, ServoSettings(p_gain=1000, kp_divisor=256.0)).kp
    assert halved == pytest.approx(4.1 * 1000 * 0.0057548 / 2, rel=1e-5)
    assert p_gain_for_kp(spec, 18.875596) == pytest.approx(800.0, rel=1e-6)


def test_feedforward_1st_gain_that_cancels_back_emf():
    spec = SERVO_SPECS["XM430-W350"]
    ff1 = feedforward_1st_for_back_emf(spec)
    assert ff1 == pytest.approx(17.62, abs=0.01)
    gains = servo_gains(spec, ServoSettings(feedforward_1st_gain=ff1))
    assert gains.kff1 == pytest.approx(spec.back_emf_damping, rel=1e-12)


def test_pwm_limit_lowers_the_torque_limit():
    spec = SERVO_SPECS["XL430-W250"]
    assert servo_gains(spec, ServoSettings(pwm_limit=442)).torque_limit == pytest.approx(1.4 * 442 / 885)


# ----------------------------------------------------------------------------- profile


def test_trapezoid_matches_the_closed_form():
    pv, pa, distance = 100, 20, 2000.0
    vmax, amax = pv * VEL, pa * ACC
    prof = plan_profile(1.0, 0.0, 0.0, distance, vmax, amax)
    t1 = vmax / amax
    assert t1 == pytest.approx(0.064 * pv / pa, rel=1e-3)  # e-manual: t1 = 64·PV/PA ms
    assert prof.kind == "trapezoidal"
    assert prof.t_end == pytest.approx(1.0 + t1 + distance / vmax, rel=1e-12)
    p, v, a = prof.at(1.0 + t1 / 2)
    assert (p, v, a) == pytest.approx((0.5 * amax * (t1 / 2) ** 2, amax * t1 / 2, amax), rel=1e-12)
    mid = 1.0 + t1 + 0.5 * (distance / vmax - t1)
    p, v, a = prof.at(mid)
    assert p == pytest.approx(distance / 2, rel=1e-12) and v == pytest.approx(vmax) and a == 0.0
    p, v, a = prof.at(prof.t_end - t1 / 2)
    assert p == pytest.approx(distance - 0.5 * amax * (t1 / 2) ** 2, rel=1e-12)
    assert prof.at(prof.t_end) == (distance, 0.0, 0.0)
    assert prof.at(prof.t_end + 5.0) == (distance, 0.0, 0.0)


def test_short_move_is_triangular():
    amax = 50 * ACC
    prof = plan_profile(0.0, 100.0, 0.0, 60.0, 200 * VEL, amax)  # 40 ticks backwards
    assert prof.kind == "triangular"
    t_peak = math.sqrt(40.0 / amax)
    p, v, _ = prof.at(t_peak)
    assert v == pytest.approx(-math.sqrt(40.0 * amax), rel=1e-12)
    assert p == pytest.approx(80.0, rel=1e-12)
    assert prof.t_end == pytest.approx(2 * t_peak, rel=1e-12)


def test_profile_velocity_zero_steps_to_the_goal():
    servo = ServoModel("XM430-W350", ServoSettings(profile_velocity=0, profile_acceleration=30), position_ticks=2048)
    servo.set_goal(3000, 0.5)
    assert servo.profile_at(0.5) == (3000.0, 0.0, 0.0)
    assert servo.profile.kind == "step"


def test_profile_acceleration_zero_is_rectangular():
    servo = ServoModel("XM430-W350", ServoSettings(profile_velocity=50, profile_acceleration=0), position_ticks=0)
    servo.set_goal(1000, 0.0)
    assert servo.profile.kind == "rectangular"
    assert servo.profile_at(1e-6)[1] == pytest.approx(50 * VEL)
    assert servo.profile.t_end == pytest.approx(1000 / (50 * VEL))
    assert servo.velocity_trajectory(0.1) == 50


def test_time_based_profile_arrives_on_time():
    settings_ = ServoSettings(profile_velocity=1000, profile_acceleration=200, time_based=True)
    servo = ServoModel("XL430-W250", settings_, position_ticks=1000)
    servo.set_goal(3000, 2.0)
    assert servo.profile.t_end == pytest.approx(3.0, abs=1e-12)
    assert servo.profile_at(2.5)[1] == pytest.approx(2000 / 0.8)
    assert servo.profile_at(2.2)[2] == 0.0  # acceleration phase over after 200 ms
    clipped = ServoSettings(profile_velocity=1000, profile_acceleration=900, time_based=True)
    vmax, amax = profile_limits(clipped, 2000)
    assert vmax / amax == pytest.approx(0.5)  # acceleration time limited to PV / 2


@settings(derandomize=True, max_examples=300, deadline=None)
@given(p0=st.floats(-5000, 5000), v0=st.floats(-3000, 3000), goal=st.integers(-5000, 5000),
       pv=st.integers(1, 400), pa=st.integers(1, 30000))
def test_profile_invariants(p0, v0, goal, pv, pa):
    vmax, amax = pv * VEL, pa * ACC
    prof = plan_profile(0.0, p0, v0, float(goal), vmax, amax)
    assert prof.at(0.0)[:2] == pytest.approx((p0, v0), abs=1e-9)  # velocity override: continuous start
    segments = list(prof.segments)
    for (t_a, p_a, v_a, a_a), (t_b, p_b, v_b, _) in zip(segments, segments[1:]):
        dt = t_b - t_a
        assert dt >= -1e-12
        assert p_a + v_a * dt + 0.5 * a_a * dt * dt == pytest.approx(p_b, abs=1e-6 * (1 + abs(p_b)))
        assert v_a + a_a * dt == pytest.approx(v_b, abs=1e-6 * (1 + abs(v_b)))
    for _, _, v, a in segments:
        assert abs(a) <= amax * (1 + 1e-12)
        assert abs(v) <= max(vmax, abs(v0)) * (1 + 1e-9)
    if segments:
        t_l, p_l, v_l, a_l = segments[-1]
        dt = prof.t_end - t_l
        assert v_l + a_l * dt == pytest.approx(0.0, abs=1e-6 * (1 + abs(v_l)))
        assert p_l + v_l * dt + 0.5 * a_l * dt * dt == pytest.approx(goal, abs=1e-6 * (1 + abs(goal)))
    assert prof.at(prof.t_end) == (float(goal), 0.0, 0.0)


@pytest.mark.parametrize("new_goal", [4000, 2100, 0])  # extend, stop short (overshoot), reverse
def test_new_goal_mid_motion_keeps_velocity_continuous(new_goal):
    settings_ = ServoSettings(profile_velocity=150, profile_acceleration=40)
    servo = ServoModel("XM430-W350", settings_, position_ticks=0)
    servo.set_goal(3000, 0.0)
    t = 0.6
    before = servo.profile_at(t)
    servo.set_goal(new_goal, t)
    after = servo.profile_at(t)
    assert after[0] == pytest.approx(before[0], abs=1e-9) and after[1] == pytest.approx(before[1], abs=1e-9)
    previous, dt = servo.profile_at(t)[1], 1e-4
    step_limit = 40 * ACC * dt * (1 + 1e-9)
    for k in range(1, 40000):
        v = servo.profile_at(t + k * dt)[1]
        assert abs(v - previous) <= step_limit
        previous = v
    assert servo.profile_at(t + 4.0) == (float(new_goal), 0.0, 0.0)


# ----------------------------------------------------------------------------- ticks, latency


def test_quantization_to_ticks():
    assert RAD_PER_TICK == pytest.approx(math.radians(0.087890625))
    assert quantize_present(100.49 * RAD_PER_TICK) == 100
    assert quantize_present(100.51 * RAD_PER_TICK) == 101
    assert quantize_present(-3.6 * RAD_PER_TICK) == -4
    assert to_goal_ticks(math.pi) == 2048
    servo = ServoModel("XM430-W350")
    with pytest.raises(TypeError):
        servo.set_goal(2048.5, 0.0)
    servo.set_goal(np.int64(2100), 0.0)
    assert servo.goal_ticks == 2100


def test_bus_latency_delays_goals_in_order():
    servo = ServoModel("XM430-W350", ServoSettings(), latency=0.004, position_ticks=2048)
    servo.set_goal(2100, 0.010)
    servo.set_goal(2200, 0.012)
    assert servo.next_goal_time() == pytest.approx(0.014)
    assert servo.profile_at(0.0139)[0] == 2048.0
    assert servo.profile_at(0.0145)[0] == 2100.0
    assert servo.profile_at(0.016)[0] == 2200.0
    assert servo.next_goal_time() == math.inf


@pytest.mark.parametrize("pv, pa, time_based", [(0, 0, False), (200, 0, False), (200, 8000, False),
                                                 (300, 100, True), (300, 0, True)])
def test_the_same_goal_at_rest_plans_what_plan_profile_plans(pv, pa, time_based):
    settings_ = ServoSettings(p_gain=4000, profile_velocity=pv, profile_acceleration=pa, time_based=time_based)
    servo = ServoModel("XM430-W350", settings_, position_ticks=2048)
    servo.set_goal(2100, 0.0)
    t = servo.profile.t_end + 0.25
    servo.set_goal(2100, t)  # at rest on this goal already: no planning
    vmax, amax = profile_limits(settings_, 0.0)
    planned = plan_profile(t, 2100.0, 0.0, 2100.0, vmax, amax)
    got = servo.profile
    assert (got.t0, got.segments, got.t_end, got.goal, got.kind) == \
        (planned.t0, planned.segments, planned.t_end, planned.goal, planned.kind)


def test_drive_target_at_rest_is_the_goal_and_any_i_term():
    servo = ServoModel("XM430-W350", ServoSettings(p_gain=4000, i_gain=200), position_ticks=2048)
    assert servo.drive_target(1.0) == 2048 * RAD_PER_TICK
    servo.accumulate_error(5.0, 0.001)  # 5 ticks for one 1 ms control period: Σe = 5
    g = servo.gains
    expected = 2048 * RAD_PER_TICK + g.ki * 5.0 * 0.001 * RAD_PER_TICK / g.kp
    assert servo.drive_target(1.0) == pytest.approx(expected, rel=1e-12)


def test_drive_target_folds_feedforward_into_the_set_point():
    spec = SERVO_SPECS["XM430-W350"]
    settings_ = ServoSettings(p_gain=4000, feedforward_1st_gain=18, feedforward_2nd_gain=5,
                              profile_velocity=100, profile_acceleration=20)
    servo = ServoModel(spec, settings_, position_ticks=0)
    assert servo.drive_target(0.0) == 0.0
    servo.set_goal(4000, 0.0)
    g = servo.gains
    for t in (0.1, 1.0):  # accelerating, cruising
        p, v, a = servo.profile_at(t)
        expected = p * RAD_PER_TICK + (g.kff1 * v + g.kff2 * a) * RAD_PER_TICK / g.kp
        assert servo.drive_target(t) == pytest.approx(expected, rel=1e-12)
    assert servo.drive_target(100.0) == 4000 * RAD_PER_TICK


# ----------------------------------------------------------------------------- plant mode


def test_plant_settles_within_the_friction_dead_band_of_the_goal():
    servo = ServoModel("XM430-W350", ServoSettings(p_gain=800, profile_velocity=100, profile_acceleration=50),
                       position_ticks=2048, load_inertia=0.002)
    servo.set_goal(2400, 0.0)
    servo.advance_to(1.5)
    # P-only control stops where P·error no longer beats Coulomb friction: frictionloss / kp
    dead_band = servo.spec.frictionloss / servo.gains.kp * TICKS_PER_RAD
    assert dead_band > 1.0
    assert abs(servo.present_position() - 2400) <= dead_band + 1
    assert abs(servo.present_velocity()) <= 1


def test_p_only_lag_is_back_emf_over_kp_and_ff1_removes_it():
    spec = dataclasses.replace(SERVO_SPECS["XM430-W350"], frictionloss=0.0, viscous_friction=0.0)
    speed_units = 50  # 1.2 rad/s
    lags = []
    for ff1 in (0.0, feedforward_1st_for_back_emf(spec)):
        settings_ = ServoSettings(p_gain=800, feedforward_1st_gain=ff1, profile_velocity=speed_units)
        servo = ServoModel(spec, settings_, position_ticks=0)
        servo.set_goal(100000, 0.0)
        servo.advance_to(2.0)
        lags.append((servo.profile_at(2.0)[0] - servo.shaft * TICKS_PER_RAD) * RAD_PER_TICK)
    expected = speed_units * VELOCITY_UNIT * spec.back_emf_damping / servo_gains(spec, ServoSettings(p_gain=800)).kp
    assert lags[0] == pytest.approx(expected, rel=0.03)  # ~3.1° at 1.2 rad/s, τ ≈ 45 ms
    assert abs(lags[1]) < math.radians(0.1)


def test_torque_off_releases_the_shaft():
    spec = dataclasses.replace(SERVO_SPECS["XL430-W250"], frictionloss=0.0, viscous_friction=0.0)
    servo = ServoModel(spec, ServoSettings(), position_ticks=0, load_torque=0.05)
    servo.advance_to(0.2)
    assert abs(servo.present_position() - 0.05 / servo.gains.kp * TICKS_PER_RAD) <= 1  # held: error τ/kp
    servo.enable_torque(False, 0.2)
    servo.advance_to(0.3)
    assert servo.pwm == 0.0
    assert servo.shaft_velocity == pytest.approx(0.05 / spec.armature * 0.1, rel=0.05)  # free: τ/J · t
    servo.enable_torque(True, 0.3)
    assert servo.goal_ticks == servo.present_position()  # holds where it is
