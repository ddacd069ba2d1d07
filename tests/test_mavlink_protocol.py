"""The MAVLink gimbal device's pure protocol part: numbers, frames, information, targets,
failure flags and the session state machine (messages built with pymavlink's own dialect)."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quatgimbal import config
from quatgimbal import quaternion as Q
from quatgimbal.mavlink import enums, frames, health, info
from quatgimbal.mavlink.session import Session, attitude_status
from quatgimbal.mavlink.target import ProtocolError, addressed_to, desired_in_world, parse_set_attitude

os.environ["MAVLINK20"] = "1"
common = pytest.importorskip("pymavlink.dialects.v20.common")
Rotation = pytest.importorskip("scipy.spatial.transform").Rotation

ROOT = Path(__file__).resolve().parents[1]
NAN = math.nan
angles = st.floats(-math.pi, math.pi, allow_nan=False)


def mav_euler_q(roll_deg, pitch_deg, yaw_deg):
    """MAVLink's (w, x, y, z) of FRD/NED Euler angles (as mavlink_euler_to_quaternion)."""
    x, y, z, w = Rotation.from_euler("ZYX", [yaw_deg, pitch_deg, roll_deg], degrees=True).as_quat()
    return [w, x, y, z]


def message(build, src_system=1, src_component=1):
    """A real pymavlink message object, encoded and parsed back."""
    class Sink:
        data = b""

        def write(self, b):
            Sink.data += b

    tx = common.MAVLink(Sink(), srcSystem=src_system, srcComponent=src_component)
    tx.send(build(tx))
    (msg,) = common.MAVLink(None).parse_buffer(Sink.data)
    return msg


# ---------------------------------------------------------------- numbers
def test_enum_values_match_common_xml():
    for ours, prefix in [(enums.DeviceFlags, "GIMBAL_DEVICE_FLAGS_"), (enums.CapFlags, "GIMBAL_DEVICE_CAP_FLAGS_"),
                         (enums.ErrorFlags, "GIMBAL_DEVICE_ERROR_FLAGS_"), (enums.MavResult, "MAV_RESULT_")]:
        for member in ours:
            assert getattr(common, prefix + member.name) == member.value, member
    for member in enums.MessageId:
        assert getattr(common, "MAVLINK_MSG_ID_" + member.name) == member.value
    assert common.MAV_TYPE_GIMBAL == enums.MAV_TYPE_GIMBAL == 26
    assert common.MAV_AUTOPILOT_INVALID == enums.MAV_AUTOPILOT_INVALID
    assert common.MAV_CMD_REQUEST_MESSAGE == enums.MAV_CMD_REQUEST_MESSAGE == 512
    assert common.MAV_CMD_SET_MESSAGE_INTERVAL == enums.MAV_CMD_SET_MESSAGE_INTERVAL
    assert enums.GIMBAL_COMPONENT_IDS == (common.MAV_COMP_ID_GIMBAL, common.MAV_COMP_ID_GIMBAL2,
                                          common.MAV_COMP_ID_GIMBAL3, common.MAV_COMP_ID_GIMBAL4,
                                          common.MAV_COMP_ID_GIMBAL5, common.MAV_COMP_ID_GIMBAL6)
    assert common.ESTIMATOR_ATTITUDE == enums.ESTIMATOR_ATTITUDE


# ---------------------------------------------------------------- frames
@settings(max_examples=200, deadline=None)
@given(angles, st.floats(-1.5, 1.5), angles)
def test_mavlink_euler_angles_map_to_quatgimbal_signs(yaw, pitch, roll):
    """MAVLink roll right / pitch up / yaw right = quatgimbal roll / −pitch / −yaw (ZYX)."""
    w, x, y, z = mav_euler_q(math.degrees(roll), math.degrees(pitch), math.degrees(yaw))
    q = frames.from_mavlink_q([w, x, y, z])
    expected = Q.from_euler("ZYX", [-yaw, -pitch, roll])
    assert Q.angle_between(q, expected) < 1e-9


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda v: np.linalg.norm(v) > 0.1),
       st.lists(st.floats(-10, 10), min_size=3, max_size=3))
def test_frame_conversion_is_the_turn_about_x(q_list, v):
    """Rotating an FRD vector in MAVLink's frame = rotating its FLU image in ours; round trips."""
    q_mav = np.array(q_list) / np.linalg.norm(q_list)
    flip = np.array([1.0, -1.0, -1.0])
    w, x, y, z = q_mav
    v_frd_rotated = Rotation.from_quat([x, y, z, w]).apply(v)
    ours = frames.from_mavlink_q(q_mav)
    assert np.allclose(Q.rotate(ours, flip * np.array(v)), flip * v_frd_rotated, atol=1e-9)
    assert np.allclose(frames.to_mavlink_q(ours), q_mav)
    assert np.allclose(frames.from_mavlink_rates(frames.to_mavlink_rates(v)), v)


@settings(max_examples=100, deadline=None)
@given(angles, angles)
def test_vehicle_frame_removes_only_the_heading(psi, yaw):
    q_world = Q.from_euler("ZYX", [yaw, 0.3, -0.2])
    q_vehicle = frames.to_vehicle_frame(q_world, psi)
    assert Q.angle_between(frames.from_vehicle_frame(q_vehicle, psi), q_world) < 1e-9
    assert abs(math.remainder(frames.heading(q_vehicle) - (yaw - psi), 2 * math.pi)) < 1e-9
    assert abs(math.remainder(frames.heading(Q.from_euler("ZYX", [psi, 0.4, 0.1])) - psi, 2 * math.pi)) < 1e-9


# ---------------------------------------------------------------- information
def test_information_from_the_3axis_config():
    cfg = config.load(ROOT / "configs/sim-3axis.toml")
    roles = info.axis_roles(cfg)
    assert {r: v.joint for r, v in roles.items()} == {"yaw": 0, "roll": 1, "pitch": 2}
    i = info.device_information(cfg)
    d = {k: math.degrees(getattr(i, k)) for k in ("roll_min", "roll_max", "pitch_min", "pitch_max", "yaw_min",
                                                   "yaw_max")}
    # config: yaw [-175, 175] (+ left), roll [-95, 95], pitch [-120, 120] (+ down)
    assert d == pytest.approx({"roll_min": -95, "roll_max": 95, "pitch_min": -120, "pitch_max": 120,
                               "yaw_min": -175, "yaw_max": 175})
    caps = enums.CapFlags(i.cap_flags)
    for name in ("HAS_RETRACT", "HAS_NEUTRAL", "HAS_ROLL_AXIS", "HAS_ROLL_LOCK", "HAS_PITCH_AXIS", "HAS_PITCH_FOLLOW",
                 "HAS_YAW_AXIS", "HAS_YAW_LOCK", "HAS_YAW_FOLLOW", "SUPPORTS_YAW_IN_EARTH_FRAME"):
        assert enums.CapFlags[name] in caps
    assert enums.CapFlags.HAS_RC_INPUTS not in caps and enums.CapFlags.SUPPORTS_INFINITE_YAW not in caps
    assert i.vendor_name == b"quatgimbal" and i.model_name == cfg.name.encode()


def test_information_of_a_pan_tilt_has_nan_roll_and_signed_pitch(tmp_path):
    text = (ROOT / "configs/sim-pan-tilt.toml").read_text()
    cfg = config.load(ROOT / "configs/sim-pan-tilt.toml")
    i = info.device_information(cfg)
    assert math.isnan(i.roll_min) and math.isnan(i.roll_max)
    assert enums.CapFlags.HAS_ROLL_AXIS not in enums.CapFlags(i.cap_flags)
    tilt = next(j for j in cfg.joints if abs(j.axis[1]) > 0.99)
    lo, hi = tilt.limits
    assert (i.pitch_min, i.pitch_max) == pytest.approx((-hi, -lo))  # + down in the config, + up in MAVLink
    assert "limits_deg" in text


def test_information_encodes_with_pymavlink():
    cfg = config.load(ROOT / "configs/sim-pan-tilt.toml")
    i = info.device_information(cfg)
    msg = message(lambda t: t.gimbal_device_information_encode(
        5, i.vendor_name, i.model_name, i.custom_name, i.firmware_version, 0, 0, i.cap_flags, 0, i.roll_min,
        i.roll_max, i.pitch_min, i.pitch_max, i.yaw_min, i.yaw_max, gimbal_device_id=0, cap_flags2=i.cap_flags))
    assert msg.model_name == cfg.name and math.isnan(msg.roll_min) and msg.cap_flags == i.cap_flags
    assert msg.pitch_min == pytest.approx(i.pitch_min, abs=1e-6)


def test_version_encoding():
    assert info.encode_version("1.2.3") == 1 | 2 << 8 | 3 << 16
    assert info.encode_version("0.1.0.dev4") == 1 << 8


# ---------------------------------------------------------------- targets
def test_retract_and_neutral_take_precedence():
    q = mav_euler_q(0, -45, 0)
    assert parse_set_attitude(1 | 2 | 4 | 8, q, [0, 0, 0]).kind == "retract"
    assert parse_set_attitude(2 | 4 | 8 | 64, q, [NAN] * 3).kind == "neutral"
    # ArduPilot's retract: q NaN, rates 0
    assert parse_set_attitude(1, [NAN] * 4, [0, 0, 0]).kind == "retract"


def test_yaw_frame_rules():
    q = mav_euler_q(0, 0, 30)
    assert parse_set_attitude(4 | 8, q, [NAN] * 3).yaw_earth is False                 # MAVSDK follow
    assert parse_set_attitude(4 | 8 | 16, q, [NAN] * 3).yaw_earth is True             # YAW_LOCK (PX4)
    assert parse_set_attitude(4 | 8 | 16 | 32, q, [NAN] * 3).yaw_earth is False       # explicit frame wins
    assert parse_set_attitude(64, q, [NAN] * 3).yaw_earth is True
    assert parse_set_attitude(0, q, [NAN] * 3).yaw_earth is False                      # ArduPilot body frame
    with pytest.raises(ProtocolError, match="YAW_IN_VEHICLE_FRAME and YAW_IN_EARTH_FRAME"):
        parse_set_attitude(32 | 64, q, [NAN] * 3)


def test_attitude_and_rate_targets_in_quatgimbal_conventions():
    t = parse_set_attitude(4 | 8, mav_euler_q(0, -45, 30), [NAN] * 3)
    assert t.kind == "attitude" and t.roll_lock and t.pitch_lock
    assert Q.to_euler(t.q, "ZYX", degrees=True) == pytest.approx([-30, 45, 0])
    r = parse_set_attitude(4 | 8, [NAN] * 4, [NAN, math.radians(-20), math.radians(10)])
    assert r.kind == "rates"
    assert np.degrees(r.rates) == pytest.approx([0, 20, -10])   # pitch down 20°/s, yaw right 10°/s
    assert parse_set_attitude(4 | 8, [NAN] * 4, [NAN] * 3).kind == "none"
    with pytest.raises(ProtocolError, match="not a rotation"):
        parse_set_attitude(4 | 8, [0, 0, 0, 0], [NAN] * 3)


def test_desired_orientation_in_the_world():
    base = Q.from_euler("ZYX", [0.5, 0.1, -0.2])
    locked_vehicle = parse_set_attitude(4 | 8, mav_euler_q(0, -30, 20), [NAN] * 3)
    yaw, pitch, roll = Q.to_euler(desired_in_world(locked_vehicle, base), "ZYX")
    assert (yaw, pitch, roll) == pytest.approx([0.5 - math.radians(20), math.radians(30), 0])
    locked_earth = parse_set_attitude(4 | 8 | 16, mav_euler_q(0, -30, 20), [NAN] * 3)
    assert Q.angle_between(desired_in_world(locked_earth, base), locked_earth.q) < 1e-12
    body = parse_set_attitude(0, mav_euler_q(0, -30, 20), [NAN] * 3)
    assert Q.angle_between(desired_in_world(body, base), Q.multiply(base, body.q)) < 1e-12
    pitch_only = parse_set_attitude(8, mav_euler_q(0, -30, 0), [NAN] * 3)
    y, p, r = Q.to_euler(desired_in_world(pitch_only, base), "ZYX")
    assert (y, p, r) == pytest.approx([0.5, math.radians(30), -0.2])


def test_addressing():
    assert addressed_to(0, 0, 1, 154) and addressed_to(1, 154, 1, 154) and addressed_to(1, 0, 1, 154)
    assert not addressed_to(1, 171, 1, 154) and not addressed_to(2, 154, 1, 154)


# ---------------------------------------------------------------- failure flags
def test_failure_flags():
    cfg = config.load(ROOT / "configs/sim-3axis.toml")
    roles = info.axis_roles(cfg)
    limits = [j.limits for j in cfg.joints]
    at = health.limit_flags([0.0, 0.0, limits[2][1] - 1e-4], limits, roles)
    assert at == enums.ErrorFlags.AT_PITCH_LIMIT
    assert health.limit_flags([limits[0][0], 0.0, 0.0], limits, roles) == enums.ErrorFlags.AT_YAW_LIMIT
    assert health.limit_flags([0.0, 0.0, 0.0], limits, roles) == 0
    E = enums.ErrorFlags
    assert health.failure_flags(servo_errors=["overload"]) == E.MOTOR_ERROR
    assert health.failure_flags(servo_errors=["electrical shock", "input voltage"]) == E.MOTOR_ERROR | E.POWER_ERROR
    assert health.failure_flags(servo_errors=health.status_error_names(["ok", "motor encoder"])) == E.ENCODER_ERROR
    assert health.failure_flags(silent=True, manager_heard=False) == E.COMMS_ERROR | E.NO_MANAGER
    assert health.failure_flags(servo_errors=health.status_error_names(["ok", "torque_off"])) == 0


# ---------------------------------------------------------------- session
def heartbeat(t, autopilot=common.MAV_AUTOPILOT_PX4, mav_type=common.MAV_TYPE_QUADROTOR):
    return t.heartbeat_encode(mav_type, autopilot, 0, 0, common.MAV_STATE_ACTIVE)


def test_session_adopts_the_autopilot_system_id_and_finds_the_manager():
    s = Session(component_id=154)
    s.handle(message(lambda t: heartbeat(t, mav_type=common.MAV_TYPE_GCS, autopilot=common.MAV_AUTOPILOT_INVALID),
                     src_system=255, src_component=190), 0.0)
    assert s.system_id == 1 and not s.manager_heard(0.0)
    s.handle(message(heartbeat, src_system=33), 0.5)
    assert s.system_id == 33 and s.manager == (33, 1) and s.manager_heard(3.4) and not s.manager_heard(3.6)
    assert any("system id 33 adopted" in e for e in s.events) and any("manager found" in e for e in s.events)
    fixed = Session(component_id=154, system_id=7, fixed_system_id=True)
    fixed.handle(message(heartbeat, src_system=33), 0.0)
    assert fixed.system_id == 7


def test_session_answers_the_information_request_only_when_addressed():
    s = Session(component_id=154, system_id=33, fixed_system_id=True)

    def request(target_system, target_component, msg_id=283):
        return message(lambda t: t.command_long_encode(target_system, target_component, 512, 0, msg_id, 0, 0, 0, 0,
                                                       0, 0), src_system=33, src_component=1)

    replies = s.handle(request(33, 154), 0.0)
    assert [r.kind for r in replies] == ["ack", "information"]
    assert replies[0].args == (512, 0, 33, 1)
    assert [r.kind for r in s.handle(request(0, 0), 0.0)] == ["ack", "information"]        # PX4: broadcast
    assert s.handle(request(33, 171), 0.0) == [] and s.ignored == 1                        # another gimbal
    assert s.handle(request(33, 154, msg_id=33), 0.0)[0].args[1] == common.MAV_RESULT_DENIED
    assert s.handle(request(0, 0, msg_id=33), 0.0) == []                                   # broadcast: not ours
    unsupported = message(lambda t: t.command_long_encode(33, 154, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    assert s.handle(unsupported, 0.0)[0].args[1] == common.MAV_RESULT_UNSUPPORTED


def test_session_status_interval_is_settable():
    s = Session(component_id=154)
    interval = message(lambda t: t.command_long_encode(1, 154, 511, 0, 285, 50_000, 0, 0, 0, 0, 0))
    assert s.handle(interval, 0.0)[0].args[1] == common.MAV_RESULT_ACCEPTED
    assert s.status_interval == pytest.approx(0.05)
    default = message(lambda t: t.command_long_encode(1, 154, 511, 0, 285, 0, 0, 0, 0, 0, 0))
    s.handle(default, 0.0)
    assert s.status_interval == pytest.approx(0.1)


def test_session_targets_obey_addressing_and_time_out():
    s = Session(component_id=154, system_id=1, fixed_system_id=True)

    def set_att(target_component, flags=12, q=None, rates=(NAN, NAN, NAN)):
        q = q or [NAN] * 4
        return message(lambda t: t.gimbal_device_set_attitude_encode(1, target_component, flags, q, *rates))

    s.handle(set_att(171, q=mav_euler_q(0, -45, 0)), 0.0)
    assert s.target is None and s.ignored == 1 and not s.manager_heard(0.0)
    s.handle(set_att(154, q=mav_euler_q(0, -45, 0)), 0.0)
    assert s.target.kind == "attitude" and s.manager_heard(0.0)
    s.handle(set_att(0, rates=(0, math.radians(-20), 0)), 1.0)
    assert s.target.kind == "rates" and not s.rates_expired(1.9) and s.rates_expired(2.1)
    s.handle(set_att(154, flags=32 | 64, q=mav_euler_q(0, 0, 0)), 2.0)
    assert s.target.kind == "rates" and "not allow" in s.events[-1]


def test_session_takes_the_vehicle_attitude():
    s = Session(component_id=154)
    ap = message(lambda t: t.autopilot_state_for_gimbal_device_encode(
        0, 0, 0, mav_euler_q(10, 0, 30), 0, 0, 0, 0, 0, NAN, common.ESTIMATOR_ATTITUDE, 4, angular_velocity_z=0.2))
    s.handle(ap, 5.0)
    v = s.vehicle_attitude(5.5)
    assert Q.to_euler(v.q, "ZYX", degrees=True) == pytest.approx([-30, 0, 10], abs=1e-5)  # float32 on the wire
    assert v.yaw_rate == pytest.approx(-0.2, abs=1e-6)
    assert s.vehicle_attitude(6.1) is None


def test_status_frames_and_flags():
    base = Q.from_euler("ZYX", [math.radians(40), 0, 0])
    camera = Q.from_euler("ZYX", [math.radians(40 - 30), math.radians(45), 0])   # 30° right, 45° down, in world
    follow = parse_set_attitude(4 | 8, mav_euler_q(0, -45, 30), [NAN] * 3)
    st_v = attitude_status(camera, base, follow, True, 0)
    w, x, y, z = st_v.q_wxyz
    yaw, pitch, roll = Rotation.from_quat([x, y, z, w]).as_euler("ZYX", degrees=True)
    assert (yaw, pitch, roll) == pytest.approx([30, -45, 0], abs=1e-9)       # vehicle frame, MAVLink signs
    F = enums.DeviceFlags
    assert F(st_v.flags) == F.ROLL_LOCK | F.PITCH_LOCK | F.YAW_IN_VEHICLE_FRAME | F.ACCEPTS_YAW_IN_EARTH_FRAME
    assert st_v.delta_yaw == pytest.approx(-math.radians(40))
    lock = parse_set_attitude(4 | 8 | 16, mav_euler_q(0, -45, -10), [NAN] * 3)
    st_e = attitude_status(camera, base, lock, True, 0)
    w, x, y, z = st_e.q_wxyz
    assert Rotation.from_quat([x, y, z, w]).as_euler("ZYX", degrees=True)[0] == pytest.approx(-10)
    assert F.YAW_IN_EARTH_FRAME in F(st_e.flags) and F.YAW_LOCK in F(st_e.flags)
    bare = attitude_status(camera, Q.identity(), lock, False, 512)
    assert F(bare.flags) & F.YAW_IN_VEHICLE_FRAME and math.isnan(bare.delta_yaw) and bare.failure_flags == 512


@settings(max_examples=150, deadline=None)
@given(angles, st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), angles, st.floats(-1.3, 1.3), st.booleans())
def test_a_reached_target_is_what_the_status_reports(base_yaw, base_pitch, base_roll, yaw, pitch, earth):
    """Camera at desired_in_world(target) → the status quaternion is the target's (same frame)."""
    base = Q.from_euler("ZYX", [base_yaw, base_pitch, base_roll])
    q_mav = mav_euler_q(0.0, math.degrees(pitch), math.degrees(yaw))
    flags = 4 | 8 | (16 if earth else 0)
    target = parse_set_attitude(flags, q_mav, [NAN] * 3)
    camera = desired_in_world(target, base)
    status = attitude_status(camera, base, target, True, 0)
    assert Q.angle_between(frames.from_mavlink_q(status.q_wxyz), frames.from_mavlink_q(q_mav)) < 1e-9
    F = enums.DeviceFlags
    assert (F.YAW_IN_EARTH_FRAME in F(status.flags)) == earth
    # and the earth-frame view of a vehicle-frame status: q_earth = q_delta_yaw ⊗ q_vehicle
    if not earth:
        delta = frames.heading_rotation(-status.delta_yaw)
        assert Q.angle_between(Q.multiply(delta, frames.from_mavlink_q(status.q_wxyz)), camera) < 1e-9


def test_vehicle_attitude_source_rates_and_fallbacks():
    from quatgimbal.gimbal import BaseImu
    from quatgimbal.mavlink.vehicle import VehicleAttitudeSource

    now = [0.0]
    imu = BaseImu(t=0.0, q=Q.from_euler("ZYX", [0.1, 0, 0]), gyro=np.zeros(3), accel=np.array([0, 0, 9.8]))
    source = VehicleAttitudeSource(backend_imu=lambda: imu, clock=lambda: now[0])
    q, gyro = source()
    assert source.source == "backend" and Q.angle_between(q, imu.q) < 1e-12
    for k in range(6):                      # the vehicle yaws at 0.5 rad/s, 20 Hz messages
        now[0] = 0.05 * k
        source.update(Q.from_euler("ZYX", [0.5 * now[0], 0, 0]), now[0])
    q, gyro = source()
    assert source.source == "autopilot"
    assert gyro == pytest.approx([0, 0, 0.5], abs=0.02)
    now[0] += 0.1                           # between messages: carried on at the rate
    q, _ = source()
    assert Q.to_euler(q, "ZYX")[0] == pytest.approx(0.5 * now[0], abs=5e-3)  # the rate estimate is smoothed
    now[0] += 2.0                           # the autopilot fell silent
    source()
    assert source.source == "backend"
    bare = VehicleAttitudeSource(clock=lambda: now[0])
    q, gyro = bare()
    assert bare.source == "level" and np.allclose(q, [0, 0, 0, 1]) and not gyro.any()
