"""One test per bus fault, injected by the emulator, seen through the real dynamixel-sdk.

Each asserts what the user sees (the message), what the backend counted, and the state
the servos are left in (torque, held position) under the configured policy.
"""

from __future__ import annotations

import re
import time

import numpy as np
import pytest

from quatgimbal.dynamixel.backend import DynamixelGimbal
from quatgimbal.dynamixel.bus import Bus
from quatgimbal.errors import BackendError, ServoFault, ServoTimeout
from test_dxl_backend import XM430, dxl_config, emulated, opened, run_for, wait_for

TARGET = np.radians([20.0, -10.0, 15.0])


def torques(emu, ids=(1, 2, 3)) -> list[int]:
    return [emu.read_value(i, "Torque Enable") for i in ids]


@pytest.mark.parametrize("fast_read", ["on", "off"])
def test_dropped_replies_are_retried_counted_and_the_run_goes_on(fast_read):
    cfg = dxl_config(XM430, fast_read=fast_read, retries=5)
    with opened(cfg, seed=3) as (emu, gimbal):
        emu.drop_replies(0.1)
        state = run_for(gimbal, 0.2, TARGET)
        stats = gimbal.bus_stats
        assert emu.stats["replies_dropped"] >= 3
        # a read that lost replies (one or several) times out once and is retried once; on a
        # loaded machine a reply that came too late is a timeout too, so no upper bound here
        assert stats.timeouts > 0
        assert stats.retries == stats.timeouts
        np.testing.assert_allclose(state.positions, TARGET, atol=np.radians(0.5))
        assert state.status == ("ok", "ok", "ok")


@pytest.mark.parametrize("fast_read", ["on", "off"])
def test_corrupted_replies_count_as_crc_errors_and_are_retried(fast_read):
    cfg = dxl_config(XM430, fast_read=fast_read, retries=5)
    with opened(cfg, seed=5) as (emu, gimbal):
        emu.corrupt_replies(0.2)
        state = run_for(gimbal, 0.3, TARGET)
        stats = gimbal.bus_stats
        assert emu.stats["replies_corrupted"] >= 5
        assert stats.crc_errors >= 5 and stats.retries >= 5
        np.testing.assert_allclose(state.positions, TARGET, atol=np.radians(0.5))
        assert np.all(np.isfinite(state.velocities))


def test_corruption_on_every_reply_ends_with_a_clear_message():
    cfg = dxl_config(XM430, retries=2)
    with opened(cfg) as (emu, gimbal):
        emu.corrupt_replies(1.0)
        with pytest.raises(BackendError, match=r"replies with a bad CRC in all 3 attempts on /dev/pts/\d+ at "
                                               r"1000000 baud: check the cable"):
            gimbal.read()


@pytest.mark.parametrize("fast_read", ["on", "off"])
def test_silenced_servo_times_out_naming_joint_id_port_and_baud(fast_read):
    cfg = dxl_config(XM430, fast_read=fast_read, safety={"on_fault": "torque_off"})
    with opened(cfg) as (emu, gimbal):
        gimbal.command(TARGET)
        gimbal.read()
        emu.silence(3)
        with pytest.raises(ServoTimeout) as info:
            gimbal.read()
        assert str(info.value) == (
            f"pitch (ID 3) did not answer on {emu.port_path} at 1000000 baud after 3 retries: check power, cable, "
            f"ID and baud (`quatgimbal scan --port {emu.port_path}` lists what answers)")
        assert gimbal.silent == {3}
        gimbal.torque(False)  # what the loop does under on_fault = "torque_off"
        assert wait_for(lambda: torques(emu, (1, 2)) == [0, 0])


def test_silenced_middle_servo_in_a_fast_read_chain_is_named_alone():
    """The Fast Sync Read chain breaks at roll; pitch answers the final plain Sync Read."""
    cfg = dxl_config(XM430, fast_read="on")
    with opened(cfg) as (emu, gimbal):
        emu.silence(2)
        with pytest.raises(ServoTimeout, match=r"^roll \(ID 2\) did not answer on "):
            gimbal.read()
        assert gimbal.silent == {2}


def test_silenced_servo_with_hold_others_keeps_the_rest_holding():
    cfg = dxl_config(XM430, safety={"on_fault": "hold_others", "on_exit": "torque_off"})
    with opened(cfg) as (emu, gimbal):
        run_for(gimbal, 0.3, TARGET)
        emu.silence(3)
        with pytest.raises(ServoTimeout, match=r"^pitch \(ID 3\)"):
            gimbal.read()
        gimbal.close()  # on_fault wins over on_exit after a fault
        assert wait_for(lambda: [emu.read_value(i, "Bus Watchdog") for i in (1, 2)] == [0, 0])
        assert torques(emu, (1, 2)) == [1, 1]
        for servo_id in (1, 2):
            goal, present = (emu.read_value(servo_id, n) for n in ("Goal Position", "Present Position"))
            assert abs(goal - present) <= 2


def _run_until_fault(gimbal, seconds: float = 2.0):
    end = gimbal.now() + seconds
    t = gimbal.now()
    while t < end:
        gimbal.wait_until(t)
        gimbal.read()
        gimbal.command(TARGET)
        t += 0.005
    raise AssertionError("no ServoFault was raised")


def test_latched_overload_raises_servo_fault_and_torque_off_policy_releases_all():
    cfg = dxl_config(XM430, safety={"on_fault": "torque_off"})
    with opened(cfg) as (emu, gimbal):
        emu.inject_hardware_error(3, "overload", after=0.1)
        with pytest.raises(ServoFault) as info:
            _run_until_fault(gimbal)
        message = str(info.value)
        assert message.startswith("pitch (ID 3): overload (latched, Hardware Error Status 0x20; torque off)")
        assert "quatgimbal reboot --config" in message
        assert info.value.state.status == ("ok", "ok", "overload")
        assert gimbal.faulted == {3: ["overload"]}
        assert emu.read_value(3, "Torque Enable") == 0  # the servo's own shutdown
        gimbal.torque(False)  # what the loop does under on_fault = "torque_off"
        assert wait_for(lambda: torques(emu) == [0, 0, 0])


def test_latched_overload_with_hold_others_keeps_the_healthy_servos_holding():
    cfg = dxl_config(XM430, safety={"on_fault": "hold_others"})
    with opened(cfg) as (emu, gimbal):
        emu.inject_hardware_error(2, "overheating", after=0.15)
        with pytest.raises(ServoFault, match=r"^roll \(ID 2\): overheating"):
            _run_until_fault(gimbal)
        assert gimbal.hold_healthy() == ["yaw", "pitch"]
        seen = gimbal.last_state.extra["ticks"]  # what hold_healthy read: the new goals
        held = {1: int(seen[0]), 3: int(seen[2])}
        assert wait_for(lambda: {i: emu.read_value(i, "Goal Position") for i in (1, 3)} == held)
        assert [emu.read_value(i, "Bus Watchdog") for i in (1, 3)] == [0, 0]
        assert torques(emu) == [1, 0, 1]
        time.sleep(0.2)
        for servo_id, goal in held.items():  # still holding where they were
            assert emu.read_value(servo_id, "Goal Position") == goal
            assert abs(emu.read_value(servo_id, "Present Position") - goal) <= 3


def test_error_latched_before_the_run_refuses_to_open():
    cfg = dxl_config(XM430)
    with emulated(cfg) as emu:
        emu.servo(1).memory[64] = 1  # torque on, as a previous run left it
        emu.inject_hardware_error(1, "input_voltage")  # not in the default Shutdown mask
        with pytest.raises(ServoFault, match=r"^yaw \(ID 1\): input voltage \(latched before this run, Hardware "
                                             r"Error Status 0x01; torque still on\)"):
            DynamixelGimbal(cfg, port=emu.port_path)


def test_added_latency_within_the_timeout_only_slows_the_loop():
    cfg = dxl_config(XM430)  # reply timeout ~100 ms
    with opened(cfg, wire_timing=True) as (emu, gimbal):  # the emulator delays replies only with wire timing
        emu.add_latency(0.012)
        start = time.perf_counter()
        for _ in range(10):
            gimbal.command(TARGET)
            gimbal.read()
        period = (time.perf_counter() - start) / 10
        assert period >= 0.012  # every read waited for the late reply
        assert gimbal.bus_stats.timeouts == 0


def test_added_latency_beyond_the_reply_timeout_is_a_servo_timeout():
    cfg = dxl_config(XM430)
    with emulated(cfg, wire_timing=True) as emu:
        # the bus layer alone, at the shipped 1 ms latency timer: ~4 ms reply timeout
        bus = Bus(emu.port_path, 1_000_000, latency_timer_ms=1, retries=1, labels={1: "yaw"}).open()
        try:
            emu.add_latency(0.05)
            with pytest.raises(ServoTimeout, match=rf"^yaw \(ID 1\) did not answer on {re.escape(emu.port_path)} "
                                                   r"at 1000000 baud after 1 retries"):
                bus.ping(1)
            assert bus.stats.timeouts == 2 and bus.stats.retries == 1
        finally:
            bus.close()


def test_closed_port_ends_the_run_with_a_clear_backend_error():
    cfg = dxl_config(XM430)
    with opened(cfg) as (emu, gimbal):
        gimbal.read()
        emu.close_port()
        with pytest.raises(BackendError) as info:
            for _ in range(3):  # the first write may still go out; the read cannot
                gimbal.command(TARGET)
                gimbal.read()
        message = str(info.value)
        assert re.match(rf"lost serial port {re.escape(emu.port_path)} \(.*\): the adapter was unplugged or the port "
                        r"closed", message)
        with pytest.raises(BackendError, match="lost serial port"):
            gimbal.read()
        gimbal.close()  # nothing left to send: closes quietly


def test_expired_bus_watchdog_is_reported_not_ignored():
    cfg = dxl_config(XM430, bus_watchdog_ms=200, latency_timer_ms=20)
    with opened(cfg) as (emu, gimbal):
        gimbal.command(TARGET)
        gimbal.read()
        time.sleep(0.3)  # a stalled loop: no packet for 300 ms
        with pytest.raises(BackendError, match=r"yaw \(ID 1\), roll \(ID 2\), pitch \(ID 3\): bus watchdog expired "
                                               r"\(no packet for more than 200 ms\)"):
            gimbal.read()
        gimbal.close()  # on_exit hold: clears the watchdog so the servos hold and take goals again
        assert wait_for(lambda: [emu.read_value(i, "Bus Watchdog") for i in (1, 2, 3)] == [0, 0, 0])


def test_fault_during_a_loop_run_is_recorded_and_the_policy_applied(tmp_path):
    """The whole chain: control loop, backend, SDK, emulator; pitch overloads mid-run."""
    import json

    from quatgimbal import trajectory as tr
    from quatgimbal.kinematics import Chain
    from quatgimbal.control.loop import run

    cfg = dxl_config(XM430, safety={"on_fault": "torque_off"})
    chain = Chain.from_config(cfg)
    q0, q1 = chain.forward(np.zeros(3)), chain.forward(TARGET)
    with opened(cfg) as (emu, gimbal):
        def overload_at_tick_20(t, state, cmd, ticks=[]):  # noqa: B006 (a tick counter)
            ticks.append(t)
            if len(ticks) == 20:
                emu.inject_hardware_error(3, "overload")

        with pytest.raises(ServoFault, match=r"^pitch \(ID 3\): overload"):
            run(tr.Move(q0, q1, tr.min_jerk(1.0)), gimbal, chain, 100.0, config=cfg, out=tmp_path / "run",
                observers=[overload_at_tick_20])
        assert wait_for(lambda: torques(emu) == [0, 0, 0])
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["stopped_by"].startswith("error: ServoFault: pitch (ID 3): overload")
    assert summary["ticks"] == 20  # the read of tick 21 saw the Alert


def test_shutdown_writes_after_a_ctrl_c_inside_an_sdk_transaction():
    """Ctrl-C lands while the SDK waits for a reply (here: a silent servo's timeout); the
    port handler is left "in use", and the close's torque-off must still go out."""
    import signal

    cfg = dxl_config(XM430, safety={"on_exit": "torque_off"})
    with opened(cfg) as (emu, gimbal):
        gimbal.torque(True)
        assert torques(emu) == [1, 1, 1]
        emu.silence(2)

        def ctrl_c(signum, frame):
            raise KeyboardInterrupt

        previous = signal.signal(signal.SIGALRM, ctrl_c)
        try:
            signal.setitimer(signal.ITIMER_REAL, 0.03)  # the read waits ~100 ms for servo 2
            with pytest.raises(KeyboardInterrupt):
                for _ in range(100):
                    gimbal.read()
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, previous)
        emu.unsilence(2)
        gimbal.close()
        assert wait_for(lambda: torques(emu) == [0, 0, 0])
        assert gimbal.bus_stats.interrupted == 1
