"""The MAVLink gimbal device end to end: a manager played with pymavlink over loopback UDP
against the device on the paced simulator (MAVSDK gimbal_device_tester's sequence), rate
commands, RETRACT / NEUTRAL / another component, and faults on the Dynamixel backend
over the emulator. Every check is on what the manager receives and, in simulation, on
the simulator's truth. Generous timeouts: the wall clock only bounds waits, each target
gets the 2 s the tester gives it."""

from __future__ import annotations

import math
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import pytest

pytest.importorskip("pymavlink")

from mavlink_manager import (MANAGER_SYSID, PITCH_LOCK, ROLL_LOCK, YAW_LOCK, assert_attitude,  # noqa: E402
                             free_udp_port, manager_on, xyzw_euler)

from quatgimbal import config  # noqa: E402
from quatgimbal.backends import open_gimbal  # noqa: E402
from quatgimbal.mavlink.device import GimbalDevice  # noqa: E402
from quatgimbal.mavlink.enums import DeviceFlags, ErrorFlags  # noqa: E402
from quatgimbal.mavlink.link import Link  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
LOCKS = ROLL_LOCK | PITCH_LOCK
SETTLE = 2.0  # s the tester gives each target


def sim_config(tmp_path, name="sim-3axis.toml", safety_extra="", replace=()):
    """A shipped sim config with extra [safety] keys (e.g. a stowed pose) and text replaced."""
    text = (ROOT / "configs" / name).read_text()
    for old, new in replace:
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    text = text.replace('model = "../sim/', f'model = "{ROOT}/sim/')
    for line in safety_extra.splitlines():   # replaces a key the shipped config may have
        key = line.split("=")[0].strip()
        text = "\n".join(x for x in text.splitlines() if x.split("=")[0].strip() != key) + "\n"
    text = text.replace("[safety]\n", "[safety]\n" + safety_extra, 1)
    path = tmp_path / name
    path.write_text(text)
    return config.load(path)


@contextmanager
def serving(gimbal, cfg, out=None, **options):
    """The device on a fresh loopback port in a thread; yields (device, port)."""
    port = free_udp_port()
    link = Link(f"udpin:127.0.0.1:{port}", 1, 154)
    device = GimbalDevice(gimbal, cfg, link, rate_hz=100, out=out, **options)
    errors = []

    def run():
        try:
            device.run(120.0)
        except BaseException as exc:  # noqa: BLE001 - reported by the test
            errors.append(exc)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    try:
        yield device, port
    finally:
        device.stop()
        thread.join(30)
        link.close()
    assert not errors, errors
    assert not thread.is_alive()


def discover(mgr):
    """Discovery as the tester does it: heartbeat, then the information request, acked."""
    hb = mgr.wait_for("HEARTBEAT", timeout=30.0, predicate=lambda msg: msg.type == 26)
    assert hb is not None, "no gimbal heartbeat"
    assert (hb.get_srcComponent(), hb.autopilot) == (154, 8)
    # until it hears the autopilot's heartbeat the device is system 1; then it adopts ours
    adopted = mgr.wait_for("HEARTBEAT", timeout=5.0, predicate=lambda msg: msg.get_srcSystem() == MANAGER_SYSID)
    assert adopted is not None, "the device adopts the autopilot's system id"
    sysid = MANAGER_SYSID
    mgr.request(sysid, 154, 283)
    ack = mgr.wait_for("COMMAND_ACK", predicate=lambda msg: msg.command == 512)
    info = mgr.wait_for("GIMBAL_DEVICE_INFORMATION")
    assert ack is not None and ack.result == 0 and (ack.target_system, ack.target_component) == (MANAGER_SYSID, 1)
    assert info is not None
    return info


def truth_euler(device):
    return xyzw_euler(device.latest().truth_q)


def pump_sim(mgr, device, seconds: float, wall_timeout: float = 60.0, then_status: bool = True) -> None:
    """Stream until the simulator's clock has advanced ``seconds`` (paced, it keeps up with
    the wall clock on an idle machine; on a busy one the test waits for it, not for time)."""
    start = device.latest().t
    end = time.monotonic() + wall_timeout
    while device.latest().t - start < seconds:
        assert time.monotonic() < end, "the simulation stalled"
        mgr.pump(0.02)
    if then_status:
        mgr.pump(0.15)  # the status of that moment arrives (10 Hz)


def check(mgr, device, expected, what, tol=2.0):
    """After SETTLE s of streaming: the status and the simulator's truth at ``expected``."""
    pump_sim(mgr, device, SETTLE)
    assert_attitude(mgr.status_euler(), expected[0], tol, f"{what} (status)")
    assert_attitude(truth_euler(device), expected[1], tol, f"{what} (truth)")


def test_gimbal_device_tester_sequence_on_the_simulator(tmp_path):
    cfg = sim_config(tmp_path)
    with open_gimbal(cfg, realtime=True) as gimbal, serving(gimbal, cfg, out=tmp_path / "run") as (device, port), \
            manager_on(port) as mgr:
        info = discover(mgr)
        limits = [math.degrees(getattr(info, k)) for k in ("roll_min", "roll_max", "pitch_min", "pitch_max",
                                                              "yaw_min", "yaw_max")]
        assert limits == pytest.approx([-95, 95, -120, 120, -175, 175], abs=1e-3)
        assert info.vendor_name == "quatgimbal" and info.model_name == cfg.name

        # status at >= 5 Hz, broadcast, from our component
        t0 = time.monotonic()
        mgr.angle(LOCKS)
        mgr.pump(2.0)
        statuses = mgr.since("GIMBAL_DEVICE_ATTITUDE_STATUS", t0)
        assert len(statuses) >= 10
        assert all((s.target_system, s.target_component) == (0, 0) for s in statuses)

        # pitch, follow mode (roll and pitch locked, yaw in the vehicle frame)
        for pitch in (0, -45, -90, 20):
            mgr.angle(LOCKS, pitch=pitch)
            check(mgr, device, ((0, pitch, 0), (0, pitch, 0)), f"pitch {pitch}")
        flags = DeviceFlags(mgr.last("GIMBAL_DEVICE_ATTITUDE_STATUS").flags)
        assert DeviceFlags.YAW_IN_VEHICLE_FRAME in flags and DeviceFlags.ROLL_LOCK in flags
        for yaw in (30, -30):
            mgr.angle(LOCKS, yaw=yaw)
            check(mgr, device, ((0, 0, yaw), (0, 0, yaw)), f"yaw {yaw} (vehicle frame)")

        # follow with the vehicle yawed: the status (vehicle frame) keeps the target, the camera turns with it
        mgr.vehicle = (0.0, 0.0, 20.0)
        mgr.angle(LOCKS, yaw=30)
        check(mgr, device, ((0, 0, 30), (0, 0, 50)), "follow, vehicle yaw 20")
        mgr.vehicle = (5.0, -8.0, -25.0)
        mgr.angle(LOCKS, pitch=-30, yaw=10)
        check(mgr, device, ((0, -30, 10), (0, -30, -15)), "follow, vehicle rolled and pitched")

        # lock: yaw relative to North, the vehicle turns underneath
        mgr.vehicle = (0.0, 0.0, -30.0)
        mgr.angle(LOCKS | YAW_LOCK, yaw=60)
        check(mgr, device, ((0, 0, 60), (0, 0, 60)), "lock yaw 60, vehicle yaw -30")
        st = mgr.last("GIMBAL_DEVICE_ATTITUDE_STATUS")
        assert DeviceFlags.YAW_IN_EARTH_FRAME in DeviceFlags(st.flags)
        assert math.degrees(st.delta_yaw) == pytest.approx(-30, abs=1)
        mgr.vehicle = (10.0, 5.0, 15.0)
        check(mgr, device, ((0, 0, 60), (0, 0, 60)), "lock yaw 60, vehicle moved")
        assert mgr.last("GIMBAL_DEVICE_ATTITUDE_STATUS").failure_flags == 0
    summary = (tmp_path / "run" / "mavlink.json").read_text()
    assert '"manager"' in summary and '"system": 33' in summary
    assert (tmp_path / "run" / "run.csv").exists()


def test_rate_commands_move_and_stop_when_the_stream_stops(tmp_path):
    cfg = sim_config(tmp_path)
    with open_gimbal(cfg, realtime=True) as gimbal, serving(gimbal, cfg) as (device, port), manager_on(port) as mgr:
        discover(mgr)
        mgr.angle(LOCKS)
        pump_sim(mgr, device, 1.5)
        start = mgr.status_euler()[1]
        mgr.rates(pitch=-20.0)                 # pitch down 20°/s for 2 s, then rates 0 (MAVSDK's stop_rate)
        pump_sim(mgr, device, 2.0, then_status=False)
        mgr.rates(roll=0.0, pitch=0.0, yaw=0.0)
        pump_sim(mgr, device, 1.0)
        moved = mgr.status_euler()[1] - start
        assert moved == pytest.approx(-40.0, abs=2.0)
        assert truth_euler(device)[1] - start == pytest.approx(-40.0, abs=2.0)

        # the stream stops: after the 1 s dead man and the deceleration the gimbal stands still
        start = mgr.status_euler()[1]
        mgr.rates(pitch=20.0)
        pump_sim(mgr, device, 1.0, then_status=False)
        mgr.setpoint = None
        pump_sim(mgr, device, 1.5)
        stopped = mgr.status_euler()[1]
        pump_sim(mgr, device, 1.0)
        assert abs(mgr.status_euler()[1] - stopped) < 0.2
        assert stopped - start == pytest.approx(40.0, abs=3.0)   # 1 s streamed + 1 s dead man at 20°/s


def test_retract_neutral_and_other_components(tmp_path):
    cfg = sim_config(tmp_path, safety_extra="stowed_deg = [0, 0, 90]\n")
    with open_gimbal(cfg, realtime=True) as gimbal, serving(gimbal, cfg, out=tmp_path / "run") as (device, port), \
            manager_on(port) as mgr:
        discover(mgr)
        mgr.angle(LOCKS, pitch=-45)
        check(mgr, device, ((0, -45, 0), (0, -45, 0)), "pitch -45")
        mgr.angle(LOCKS, pitch=10, component=171)      # meant for a second gimbal: ignored
        check(mgr, device, ((0, -45, 0), (0, -45, 0)), "ignored another component's target")
        mgr.setpoint = (DeviceFlags.NEUTRAL | LOCKS, [math.nan] * 4, (math.nan,) * 3, 154)
        check(mgr, device, ((0, 0, 0), (0, 0, 0)), "neutral")
        assert DeviceFlags.NEUTRAL in DeviceFlags(mgr.last("GIMBAL_DEVICE_ATTITUDE_STATUS").flags)
        mgr.setpoint = (DeviceFlags.RETRACT, [math.nan] * 4, (0.0, 0.0, 0.0), 0)   # as ArduPilot sends it
        end = time.monotonic() + 30.0
        while device.state != "retracted":            # the run ends at the stowed pose
            assert time.monotonic() < end, "never retracted"
            mgr.pump(0.05)
        assert device.latest().positions == pytest.approx([0, 0, math.pi / 2], abs=math.radians(1))
        t0 = time.monotonic()
        mgr.pump(1.0)
        st = mgr.since("GIMBAL_DEVICE_ATTITUDE_STATUS", t0)
        assert len(st) >= 5 and DeviceFlags.RETRACT in DeviceFlags(st[-1].flags)
        mgr.angle(LOCKS, pitch=-20)                    # a new target resumes from the stowed pose
        mgr.pump(1.0)
        check(mgr, device, ((0, -20, 0), (0, -20, 0)), "resumed")
    assert (tmp_path / "run" / "after-retract-1" / "run.csv").exists()


def test_a_target_beyond_a_limit_is_limited_and_reported(tmp_path):
    """Pitch +20° (up) on a gimbal that looks at most 10° up: held at the limit, AT_PITCH_LIMIT."""
    cfg = sim_config(tmp_path, replace=[("limits_deg = [-120, 120]", "limits_deg = [-10, 120]")])
    with open_gimbal(cfg, realtime=True) as gimbal, serving(gimbal, cfg) as (device, port), manager_on(port) as mgr:
        info = discover(mgr)
        assert math.degrees(info.pitch_max) == pytest.approx(10.0, abs=1e-4)
        mgr.angle(LOCKS, pitch=20)
        check(mgr, device, ((0, 10, 0), (0, 10, 0)), "pitch +20 limited to +10")
        flags = ErrorFlags(mgr.last("GIMBAL_DEVICE_ATTITUDE_STATUS").failure_flags)
        assert flags == ErrorFlags.AT_PITCH_LIMIT
        mgr.angle(LOCKS, pitch=-30)
        check(mgr, device, ((0, -30, 0), (0, -30, 0)), "back inside")
        assert mgr.last("GIMBAL_DEVICE_ATTITUDE_STATUS").failure_flags == 0


def test_the_device_uses_the_autopilot_attitude(tmp_path):
    """A fixed simulated base, an autopilot that says the vehicle rolls 10° right: holding
    the camera level in the world, the gimbal rolls it 10° left of the (level) base."""
    cfg = sim_config(tmp_path)
    with open_gimbal(cfg, realtime=True) as gimbal, serving(gimbal, cfg, drive_base=False) as (device, port), \
            manager_on(port) as mgr:
        discover(mgr)
        mgr.vehicle = (10.0, 0.0, 0.0)
        mgr.angle(LOCKS | YAW_LOCK)
        check(mgr, device, ((0, 0, 0), (-10, 0, 0)), "level in the world on a base said to roll 10°")
        assert device.vehicle.source == "autopilot"
        mgr.send_vehicle = False                       # the autopilot falls silent: back to the simulator's IMU
        mgr.pump(1.5)
        pump_sim(mgr, device, 1.0)
        assert device.vehicle.source == "backend"
        pump_sim(mgr, device, 1.5)
        assert_attitude(truth_euler(device), (0, 0, 0), 2.0, "level again")


# ---------------------------------------------------------------- Dynamixel over the emulator
def dxl_emulated(tmp_path):
    from test_dxl_backend import XM430, dxl_config

    return dxl_config(XM430, safety={"on_fault": "hold_others"})


@pytest.mark.parametrize("fault", ["overload", "silent"])
def test_servo_faults_reach_the_failure_flags(tmp_path, fault):
    from test_dxl_backend import emulated

    from quatgimbal.dynamixel.backend import DynamixelGimbal

    cfg = dxl_emulated(tmp_path)
    with emulated(cfg) as emu:
        gimbal = DynamixelGimbal(cfg, port=emu.port_path)
        with gimbal, serving(gimbal, cfg, out=tmp_path / "run") as (device, port), manager_on(port) as mgr:
            discover(mgr)
            mgr.angle(LOCKS, pitch=-20)
            mgr.pump(2.0)
            assert mgr.last("GIMBAL_DEVICE_ATTITUDE_STATUS").failure_flags & ErrorFlags.MOTOR_ERROR == 0
            t_fault = time.monotonic()
            if fault == "overload":
                emu.inject_hardware_error(3, "overload")
                flag, within = ErrorFlags.MOTOR_ERROR, 0.5
            else:
                emu.silence(3)
                flag, within = ErrorFlags.COMMS_ERROR, 1.5
            flagged = mgr.wait_for("GIMBAL_DEVICE_ATTITUDE_STATUS", timeout=5.0,
                                   predicate=lambda msg: msg.failure_flags & flag)
            assert flagged is not None, f"{flag.name} never set"
            arrival = next(t for t, msg in mgr.received["GIMBAL_DEVICE_ATTITUDE_STATUS"] if msg is flagged)
            assert arrival - t_fault <= within
            t1 = time.monotonic()
            mgr.pump(1.0)
            later = mgr.since("GIMBAL_DEVICE_ATTITUDE_STATUS", t1)
            assert len(later) >= 5 and all(msg.failure_flags & flag for msg in later)
            assert device.state == "faulted"
    summary = (tmp_path / "run" / "summary.json").read_text()
    assert "error:" in summary


# ---------------------------------------------------------------- the command
def test_quatgimbal_mavlink_command_serves_until_sigterm(tmp_path):
    import csv
    import os
    import signal
    import subprocess
    import sys

    cfg = sim_config(tmp_path)
    port = free_udp_port()
    out = tmp_path / "run"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "quatgimbal", "mavlink", "--config", str(cfg.path), "--url",
                             f"udpin:127.0.0.1:{port}", "--out", str(out)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)
    try:
        with manager_on(port) as mgr:
            discover(mgr)
            mgr.angle(LOCKS, pitch=-45)
            mgr.pump(SETTLE)
            assert_attitude(mgr.status_euler(), (0, -45, 0), 2.0, "status")
            mgr.pump(0.5)
        proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 143, stderr
    assert "mavlink: manager found: system 33 component 1" in stdout
    assert "mavlink: mode: follow" in stdout
    summary = (out / "summary.json").read_text()
    assert '"stopped_by": "terminated"' in summary
    with open(out / "run.csv") as f:
        last = list(csv.DictReader(f))[-1]
    truth = [float(last[f"truth_q{c}"]) for c in "xyzw"]
    assert_attitude(xyzw_euler(truth), (0, -45, 0), 2.0, "the simulator's truth at the end")
    assert '"stopped_by": "terminated"' in (out / "mavlink.json").read_text()


@pytest.mark.parametrize("args, message", [
    (["--component-id", "99"], "--component-id 99: a gimbal device uses 154"),
    (["--system-id", "300"], "--system-id 300: expected 1..255"),
])
def test_quatgimbal_mavlink_rejects_bad_ids(args, message, capsys):
    from quatgimbal.cli import main

    assert main(["mavlink", "--url", "udpin:127.0.0.1:0", *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("quatgimbal: error: ") and message in err


def test_bare_servos_hold_the_horizon_with_the_autopilot_attitude(tmp_path):
    """Dynamixel servos know only their joints: with the autopilot's attitude (vehicle
    rolled 10° right, pitched 5° up) a level, North-locked camera needs the roll joint at
    −10° and the pitch joint 5° down, and the status reports the camera level."""
    from test_dxl_backend import emulated

    from quatgimbal.dynamixel.backend import DynamixelGimbal

    cfg = dxl_emulated(tmp_path)
    with emulated(cfg) as emu:
        gimbal = DynamixelGimbal(cfg, port=emu.port_path)
        with gimbal, serving(gimbal, cfg) as (device, port), manager_on(port) as mgr:
            discover(mgr)
            mgr.vehicle = (10.0, 5.0, 0.0)
            mgr.angle(LOCKS | YAW_LOCK)
            mgr.pump(3.0)
            yaw, roll, pitch = (math.degrees(a) for a in device.latest().positions)
            assert (yaw, roll, pitch) == pytest.approx((0.0, -10.0, 5.0), abs=1.0)
            assert_attitude(mgr.status_euler(), (0, 0, 0), 1.0, "status, earth frame")
            assert device.vehicle.source == "autopilot"
