"""The Dynamixel backend against the byte-level emulator, through the real dynamixel-sdk.

Nothing is patched: the SDK opens the emulator's pseudo-terminal like a U2D2, and the
assertions look at what the user sees (messages) and at the emulated servos' control
tables. Wire timing is off except where timing is the point.
"""

from __future__ import annotations

import math
import time
import warnings
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quatgimbal import config
from quatgimbal.emulator import EmulatedServo, Emulator
from quatgimbal.servo import units
from quatgimbal.dynamixel.backend import DynamixelGimbal
from quatgimbal.errors import BackendError, ReachabilityError
from quatgimbal.backends import open_gimbal

TEST_LATENCY_TIMER_MS = 50
TEST_WATCHDOG_MS = 1000
SERVO_OPTIONS = ("firmware_version", "initial_position_ticks", "model_number")
CONFIGS = Path(__file__).resolve().parents[1] / "configs"
XM430 = "dxl-3axis-xm430.toml"
XL430 = "dxl-pan-tilt-xl430.toml"


def dxl_config(name: str = XM430, *, safety: dict | None = None, joints: dict | None = None, **backend):
    """A shipped Dynamixel config with backend / safety fields replaced.

    ``joints`` maps a joint index to ServoConfig fields to replace. The latency timer
    defaults to 50 ms (~100 ms reply timeout) instead of 1 ms: the emulator is a thread in
    this process competing with the SDK's busy-polling for the GIL and a core, and on a
    loaded 2-core machine its replies were measured up to 50 ms late. The bus watchdog
    defaults to 1 s to match (a lost reply must not trip it).
    """
    backend.setdefault("latency_timer_ms", TEST_LATENCY_TIMER_MS)
    backend.setdefault("bus_watchdog_ms", TEST_WATCHDOG_MS)
    cfg = config.load(CONFIGS / name)
    new_joints = list(cfg.joints)
    for index, servo_fields in (joints or {}).items():
        joint = new_joints[index]
        new_joints[index] = replace(joint, servo=replace(joint.servo, **servo_fields))
    return replace(cfg, backend=replace(cfg.backend, **backend), safety=replace(cfg.safety, **(safety or {})),
                   joints=tuple(new_joints))


@contextmanager
def emulated(cfg, *, wire_timing: bool = False, servos: dict | None = None, **options):
    """An emulator holding the servos ``cfg`` names (IDs, model, baud).

    ``servos`` maps an ID to EmulatedServo options (e.g. another ``model``) for that one.
    """
    special = servos or {}
    now = time.monotonic()
    bus_servos = [EmulatedServo(**{"model": j.servo.model, **special.get(j.servo.id, {})}, servo_id=j.servo.id,
                                baud=cfg.backend.baud, now=now,
                                **{k: v for k, v in options.items() if k in SERVO_OPTIONS})
                  for j in cfg.joints]
    emulator_options = {k: v for k, v in options.items() if k not in SERVO_OPTIONS}
    with Emulator(servos=bus_servos, wire_timing=wire_timing, **emulator_options) as emu:
        yield emu


@contextmanager
def opened(cfg, **emulator_options):
    """(emulator, gimbal) with the gimbal opened on the emulator's port; closed after."""
    with emulated(cfg, **emulator_options) as emu:
        gimbal = DynamixelGimbal(cfg, port=emu.port_path)
        try:
            yield emu, gimbal
        finally:
            gimbal.close()


def servo_values(emu, servo_id: int, *names: str) -> dict[str, int]:
    return {name: emu.read_value(servo_id, name) for name in names}


def wait_for(predicate, timeout: float = 2.0) -> bool:
    """Poll ``predicate`` until true: the emulator handles packets without replies
    (Sync Write) in its own thread, a moment after the host sent them."""
    import time

    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.002)
    return True


def run_for(gimbal, seconds: float, target, rate_hz: float = 200.0):
    """Command ``target`` every tick for ``seconds``; returns the last state."""
    t = gimbal.now()
    end = t + seconds
    while t < end:
        gimbal.wait_until(t)
        gimbal.read()  # a control loop's read before each command (the bus traffic of one tick)
        gimbal.command(target)
        t += 1.0 / rate_hz
    return gimbal.read()


# --------------------------------------------------------------------------- open / configure


def expected_limit_ticks(joint) -> tuple[int, int]:
    """(Min, Max Position Limit) for a joint, by hand: degrees -> ticks, rounded inwards."""
    s = joint.servo
    ends = sorted(s.zero_offset_ticks + s.direction * math.degrees(a) / 360.0 * 4096 for a in joint.limits)
    return math.ceil(ends[0] - 1e-9), math.floor(ends[1] + 1e-9)


def check_configured(emu, cfg) -> None:
    """Every servo's control table holds what the config asks for, torque on, goal = present."""
    for joint in cfg.joints:
        s = joint.servo
        values = servo_values(emu, s.id, "Return Delay Time", "Drive Mode", "Operating Mode", "Homing Offset",
                              "Torque Enable", "Min Position Limit", "Max Position Limit", "Position P Gain",
                              "Position I Gain", "Position D Gain", "Feedforward 1st Gain", "Feedforward 2nd Gain",
                              "Profile Velocity", "Profile Acceleration", "Bus Watchdog", "Goal Position",
                              "Present Position")
        assert values["Return Delay Time"] == 0
        assert (values["Drive Mode"], values["Operating Mode"], values["Homing Offset"]) == (0, 3, 0)
        assert values["Torque Enable"] == 1
        assert (values["Min Position Limit"], values["Max Position Limit"]) == expected_limit_ticks(joint)
        assert (values["Position P Gain"], values["Position I Gain"], values["Position D Gain"]) == (
            s.p_gain, s.i_gain, s.d_gain)
        assert (values["Feedforward 1st Gain"], values["Feedforward 2nd Gain"]) == (
            s.feedforward_1st_gain, s.feedforward_2nd_gain)
        assert (values["Profile Velocity"], values["Profile Acceleration"]) == (
            s.profile_velocity, s.profile_acceleration)
        assert values["Bus Watchdog"] == 0  # armed by the first command, not at open
        assert values["Goal Position"] == values["Present Position"]


def test_opens_and_configures_three_xm430():
    cfg = dxl_config(XM430)
    with opened(cfg) as (emu, gimbal):
        assert gimbal.joint_names == ("yaw", "roll", "pitch")
        assert gimbal.read_method == "fast_sync_read"
        assert gimbal.firmware == {"yaw": 48, "roll": 48, "pitch": 48}
        check_configured(emu, cfg)
        # the emulator's defaults differ from the config's, so the writes really happened
        assert emu.read_value(1, "Position P Gain") != 800
        state = gimbal.read()
        np.testing.assert_allclose(state.positions, 0.0, atol=1e-12)
        assert state.status == ("ok", "ok", "ok")
        assert np.all(state.temperature == 30.0)


def test_opens_and_configures_xl430_pan_tilt():
    cfg = dxl_config(XL430)
    with opened(cfg) as (emu, gimbal):
        assert gimbal.joint_names == ("pan", "tilt")
        check_configured(emu, cfg)
        state = run_for(gimbal, 0.5, np.radians([40.0, -25.0]))
        np.testing.assert_allclose(np.degrees(state.positions), [40.0, -25.0], atol=0.5)


def test_open_sets_goal_to_present_so_nothing_jumps():
    cfg = dxl_config(XM430)
    with opened(cfg, initial_position_ticks=2300.0) as (emu, gimbal):
        for servo_id in (1, 2, 3):
            assert servo_values(emu, servo_id, "Goal Position", "Torque Enable") == {
                "Goal Position": 2300, "Torque Enable": 1}
        expected = units.ticks_to_radians(2300, 2048, 1)
        np.testing.assert_allclose(gimbal.read().positions, expected, atol=1e-12)


def test_commands_converge_and_arm_the_watchdog():
    cfg = dxl_config(XM430)
    target = np.radians([30.0, -20.0, 45.0])
    with opened(cfg) as (emu, gimbal):
        state = run_for(gimbal, 0.5, target)
        np.testing.assert_allclose(state.positions, target, atol=math.radians(0.3))
        for joint, angle in zip(cfg.joints, target):
            goal = emu.read_value(joint.servo.id, "Goal Position")
            assert goal == units.radians_to_ticks(angle, 2048, 1)
        # 1000 ms = 50 x 20 ms, armed by the first command
        assert [emu.read_value(i, "Bus Watchdog") for i in (1, 2, 3)] == [50, 50, 50]
        assert gimbal.bus_stats.sync_writes > 50


def test_direction_and_zero_offset_stay_in_software():
    cfg = dxl_config(XM430, joints={2: {"zero_offset_ticks": 2500, "direction": -1}})
    with opened(cfg, initial_position_ticks=2500.0) as (emu, gimbal):
        assert emu.read_value(3, "Drive Mode") == 0  # no reverse bit: raw ticks on the wire
        lo, hi = units.limits_to_ticks(cfg.joints[2].limits, 2500, -1)
        assert (lo, hi) == (1135, 3865)  # 2500 -+ 1365.3 ticks for +-120 deg
        assert servo_values(emu, 3, "Min Position Limit", "Max Position Limit") == {
            "Min Position Limit": lo, "Max Position Limit": hi}
        assert gimbal.read().positions[2] == pytest.approx(0.0, abs=1e-12)
        gimbal.command(np.radians([0.0, 0.0, 10.0]))
        gimbal.read()  # a round trip: the Sync Write before it has been handled
        assert emu.read_value(3, "Goal Position") == 2500 - round(10 / 360 * 4096)


def test_command_outside_limits_raises_and_sends_nothing():
    cfg = dxl_config(XM430)
    with opened(cfg) as (emu, gimbal):
        with pytest.raises(ReachabilityError, match=r"pitch: command 121\.000 deg is outside its limits "
                                                    r"\[-120\.0, 120\.0\] deg"):
            gimbal.command(np.radians([0.0, 0.0, 121.0]))
        gimbal.read()
        assert [emu.read_value(i, "Goal Position") for i in (1, 2, 3)] == [2048, 2048, 2048]
        gimbal.command(np.radians([0.0, 0.0, 120.0]))  # exactly at the limit is fine
        gimbal.read()
        assert emu.read_value(3, "Goal Position") == expected_limit_ticks(cfg.joints[2])[1]


def test_model_mismatch_names_joint_id_and_both_models():
    cfg = dxl_config(XM430)
    with emulated(cfg, servos={1: {"model": "XL430-W250"}}) as emu:
        with pytest.raises(BackendError) as info:
            DynamixelGimbal(cfg, port=emu.port_path)
    message = str(info.value)
    assert message.startswith("yaw (ID 1): the config")
    assert "expects XM430-W350 (model number 1020)" in message
    assert "XL430-W250 (model number 1060)" in message


def test_missing_port_is_an_error_never_a_simulation():
    cfg = dxl_config(XM430)
    with pytest.raises(BackendError, match=r"serial port /dev/ttyUSB_quatgimbal_absent does not exist: is the "
                                           r"USB adapter \(U2D2\) plugged in"):
        open_gimbal(cfg, port="/dev/ttyUSB_quatgimbal_absent")


def test_joint_outside_its_limits_at_open_is_refused():
    cfg = dxl_config(XM430)
    with emulated(cfg, servos={2: {"initial_position_ticks": 3500.0}}) as emu:
        with pytest.raises(BackendError, match=r"roll \(ID 2\) is at 127\.6 deg \(Present Position 3500 ticks\), "
                                               r"outside its limits \[-95\.0, 95\.0\] deg"):
            DynamixelGimbal(cfg, port=emu.port_path)


def test_limits_that_do_not_fit_one_turn_are_a_config_error():
    cfg = dxl_config(XM430, joints={0: {"zero_offset_ticks": 100}})
    with pytest.raises(BackendError, match=r"joints\[0\]: limits_deg \[-175\.0, 175\.0\] with zero_offset_ticks "
                                           r"100 and direction 1 need ticks -1891\.\.2091"):
        DynamixelGimbal(cfg, port="/dev/null")


def test_fast_read_auto_falls_back_on_old_firmware_and_on_refuses():
    cfg = dxl_config(XM430)
    with opened(cfg, firmware_version=44) as (emu, gimbal):
        assert gimbal.read_method == "sync_read"
        state = run_for(gimbal, 0.2, np.radians([10.0, 0.0, -10.0]))
        np.testing.assert_allclose(np.degrees(state.positions), [10.0, 0.0, -10.0], atol=0.5)
    cfg_on = dxl_config(XM430, fast_read="on")
    with emulated(cfg_on, firmware_version=44) as emu:
        with pytest.raises(BackendError, match=r'fast_read = "on" .* do not answer Fast Sync Read \(firmware: '
                                               r'yaw 44, roll 44, pitch 44'):
            DynamixelGimbal(cfg_on, port=emu.port_path)


def test_fast_read_off_uses_sync_read():
    cfg = dxl_config(XM430, fast_read="off")
    with opened(cfg) as (emu, gimbal):
        gimbal.read()
        assert gimbal.read_method == "sync_read"
        assert gimbal.bus_stats.fast_sync_reads == 0 and gimbal.bus_stats.sync_reads >= 2


def test_sdk_latency_timer_follows_the_config():
    from dynamixel_sdk import port_handler

    cfg = dxl_config(XM430, latency_timer_ms=30)
    with opened(cfg) as (emu, gimbal):
        port_handler.LATENCY_TIMER = 16  # the SDK's default, as another program might leave it
        gimbal.read()
        assert port_handler.LATENCY_TIMER == 30


def test_status_return_level_and_homing_offset_are_restored_with_a_warning():
    cfg = dxl_config(XM430)
    with emulated(cfg) as emu:
        servo = emu.servo(2)
        servo.memory[68] = 1  # reads answer, writes do not
        servo.memory[20:24] = (100).to_bytes(4, "little")
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            gimbal = DynamixelGimbal(cfg, port=emu.port_path)
        gimbal.close()
        messages = [str(w.message) for w in caught]
        assert any(m.startswith("roll (ID 2): Status Return Level was 1; set to 2") for m in messages)
        assert any(m.startswith("roll (ID 2): Homing Offset (20) was 100, set to 0") for m in messages)
        assert servo_values(emu, 2, "Status Return Level", "Homing Offset") == {
            "Status Return Level": 2, "Homing Offset": 0}


def test_close_applies_on_exit_policy():
    with opened(dxl_config(XM430, safety={"on_exit": "torque_off"})) as (emu, gimbal):
        gimbal.command(np.radians([5.0, 5.0, 5.0]))
        gimbal.close()
        assert wait_for(lambda: [emu.read_value(i, "Torque Enable") for i in (1, 2, 3)] == [0, 0, 0])
    cfg = dxl_config(XM430, safety={"on_exit": "hold"})
    with opened(cfg) as (emu, gimbal):
        gimbal.command(np.radians([5.0, 5.0, 5.0]))
        gimbal.read()
        assert [emu.read_value(i, "Bus Watchdog") for i in (1, 2, 3)] == [50, 50, 50]
        gimbal.close()
        gimbal.close()  # idempotent
        # holding survives the program: the watchdog is switched off
        assert wait_for(lambda: [emu.read_value(i, "Bus Watchdog") for i in (1, 2, 3)] == [0, 0, 0])
        assert [emu.read_value(i, "Torque Enable") for i in (1, 2, 3)] == [1, 1, 1]


def _at_rest(emu, servo_id: int):
    """A predicate: the servo's Present Position has not changed over the last 0.1 s."""
    import time

    seen = []

    def still() -> bool:
        seen.append((time.monotonic(), emu.read_value(servo_id, "Present Position")))
        recent = [p for t, p in seen if t >= seen[-1][0] - 0.1]
        return seen[-1][0] - seen[0][0] >= 0.1 and len(set(recent)) == 1

    return still


def test_torque_on_again_starts_from_the_present_pose():
    cfg = dxl_config(XM430)
    with opened(cfg) as (emu, gimbal):
        gimbal.command(np.radians([20.0, 0.0, 0.0]))
        gimbal.torque(False)
        gimbal.read()
        assert emu.read_value(1, "Torque Enable") == 0
        # the released shaft coasts (however long a loaded machine takes): torque on at rest,
        # so what the goal is compared with does not depend on the machine's speed
        assert wait_for(_at_rest(emu, 1), timeout=10.0)
        gimbal.torque(True)
        gimbal.read()
        present = emu.read_value(1, "Present Position")
        values = servo_values(emu, 1, "Torque Enable", "Goal Position")
        assert values["Torque Enable"] == 1
        assert abs(values["Goal Position"] - present) <= 2  # the goal is the pose at torque-on


def test_torque_on_refuses_a_joint_turned_outside_its_limits():
    cfg = dxl_config(XM430)
    with opened(cfg) as (emu, gimbal):
        gimbal.torque(False)
        gimbal.read()
        servo = emu.servo(2)
        servo.plant.reset(3500.0, time.monotonic())  # turned by hand past roll's +95 deg
        with pytest.raises(BackendError, match=r"^roll \(ID 2\) is at 127\.6 deg"):
            gimbal.torque(True)
        assert emu.read_value(2, "Torque Enable") == 0


# --------------------------------------------------------------------------- units


@settings(derandomize=True, max_examples=200)
@given(angle=st.floats(-math.pi, math.pi), zero=st.integers(0, 4095), direction=st.sampled_from([1, -1]))
def test_radians_ticks_round_trip_within_half_a_tick(angle, zero, direction):
    ticks = units.radians_to_ticks(angle, zero, direction)
    back = units.ticks_to_radians(ticks, zero, direction)
    assert abs(back - angle) <= 0.5 * units.RAD_PER_TICK + 1e-12
    assert units.radians_to_ticks(back, zero, direction) == ticks


@settings(derandomize=True, max_examples=200)
@given(lo=st.floats(-3.0, 0.0), span=st.floats(0.01, 3.0), zero=st.integers(1000, 3000),
       direction=st.sampled_from([1, -1]))
def test_servo_limits_are_rounded_inside_the_joint_limits(lo, span, zero, direction):
    limits = (lo, lo + span)
    tick_lo, tick_hi = units.limits_to_ticks(limits, zero, direction)
    angles = sorted(units.ticks_to_radians(t, zero, direction) for t in (tick_lo, tick_hi))
    assert limits[0] - 1e-9 <= angles[0] and angles[1] <= limits[1] + 1e-9
    assert tick_hi - tick_lo >= int(span * units.TICKS_PER_RAD) - 1


def test_register_helpers():
    assert units.signed(0xFFFF, 2) == -1 and units.signed(0x7FFF, 2) == 32767
    assert units.le_bytes(-2, 4) == [0xFE, 0xFF, 0xFF, 0xFF]
    assert units.from_le(bytes([0xFE, 0xFF, 0xFF, 0xFF]), 0, 4) == -2
    assert units.velocity_units_to_rad_s(100, -1) == pytest.approx(-100 * 0.229 * 2 * math.pi / 60)
    assert units.rad_s_to_velocity_units(math.radians(360) * 0.229 / 60 * 100) == 100


def test_adapter_latency_timer_is_read_and_explained(tmp_path):
    from quatgimbal.dynamixel.adapter import adapter_latency_ms, latency_advice

    sysfs = tmp_path / "usb-serial"
    (sysfs / "ttyUSB3").mkdir(parents=True)
    (sysfs / "ttyUSB3" / "latency_timer").write_text("16\n")
    by_id = tmp_path / "usb-FTDI_FT232R_USB_UART-if00-port0"
    by_id.symlink_to(tmp_path / "ttyUSB3")  # like /dev/serial/by-id/... -> ../../ttyUSB3
    assert adapter_latency_ms(str(by_id), sysfs) == (16, sysfs / "ttyUSB3" / "latency_timer")
    assert adapter_latency_ms("/dev/pts/4", sysfs) is None
    advice = latency_advice("/dev/ttyUSB3", 16, 1, sysfs / "ttyUSB3" / "latency_timer")
    assert f"echo 1 | sudo tee {sysfs}/ttyUSB3/latency_timer" in advice
    assert 'ATTR{latency_timer}="1"' in advice
