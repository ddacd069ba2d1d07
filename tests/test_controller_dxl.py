"""The live controller on the Dynamixel backend: the real dynamixel-sdk against the
byte-level emulator (three XM430 on a pseudo-terminal). Bare servos know no base
attitude: base-frame modes run, world-frame modes are refused with a clear message.
Real time on a loaded machine: the assertions count ticks and compare poses, not speed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quatgimbal.control.controller import Controller
from quatgimbal.control.modes import FollowMode, HomeMode, LookAtMode, RateMode, RetractMode, TrajectoryMode, move_plan
from quatgimbal.control.modes.base import from_zyx
from quatgimbal.errors import ConfigError, ServoFault
from test_dxl_backend import XM430, dxl_config, opened, wait_for

RATE = 50.0  # Hz: comfortably within what the emulator thread answers on a busy machine


def torques(emu, ids=(1, 2, 3)) -> list[int]:
    return [emu.read_value(i, "Torque Enable") for i in ids]


def test_base_frame_modes_run_on_servos_and_world_modes_are_refused(tmp_path):
    cfg = dxl_config(XM430, safety={"stowed": (0.0, 0.0, math.radians(30.0))})
    ticks = []
    with opened(cfg) as (emu, gimbal):
        controller = Controller(gimbal, cfg, RATE, out=tmp_path / "run", observers=[ticks.append])
        with pytest.raises(ConfigError, match=r"mode 'follow' .*needs the base attitude.*dynamixel.*"
                                              r"rate and look_at with frame = \"base\""):
            controller.set_mode(FollowMode())
        controller.schedule(0.0, TrajectoryMode(move_plan(from_zyx(math.radians(30.0), 0.0, 0.0))))
        controller.schedule(1.5, RateMode((math.radians(-20.0), 0.0, 0.0), timeout_s=1.0, frame="base"))
        controller.schedule(3.0, LookAtMode([3.0, 0.0, -3.0], frame="base"))
        controller.schedule(4.5, HomeMode())
        controller.schedule(5.5, RetractMode())
        result = controller.run_for(12.0)
    assert result.stopped_by == "retracted"
    t = np.array([d.elapsed for d in ticks])
    yaw = np.degrees([d.command[0] for d in ticks])
    pitch = np.degrees([d.command[2] for d in ticks])
    at = lambda when: int(np.searchsorted(t, when))  # noqa: E731
    assert yaw[at(1.45)] == pytest.approx(30.0, abs=0.5)          # the move, from where the servos were
    assert yaw[at(2.95)] == pytest.approx(10.0, abs=2.0)          # then 20°/s back for 1 s
    assert pitch[at(4.45)] == pytest.approx(45.0, abs=1.0)        # look 45° down at the point
    assert abs(yaw[at(5.45)]) < 0.5                               # home
    np.testing.assert_allclose(np.degrees(ticks[-1].command), [0.0, 0.0, 30.0], atol=1e-6)  # stowed
    # the servos followed (the emulator's shafts, read back by the SDK)
    measured = np.degrees(ticks[-1].state.positions)
    np.testing.assert_allclose(measured, [0.0, 0.0, 30.0], atol=1.0)
    assert [m["mode"] for m in result.modes] == ["trajectory", "rate", "look_at", "home", "retract"]


def test_a_servo_fault_in_a_live_mode_applies_the_fault_policy(tmp_path):
    cfg = dxl_config(XM430, safety={"on_fault": "torque_off"})
    with opened(cfg) as (emu, gimbal):
        def overload(data, seen=[]):  # noqa: B006 (a tick counter)
            seen.append(data.t)
            if len(seen) == 25:
                emu.inject_hardware_error(3, "overload")

        controller = Controller(gimbal, cfg, RATE, mode=RateMode((0.0, math.radians(10.0), 0.0), frame="base",
                                                                  timeout_s=5.0),
                                out=tmp_path / "run", observers=[overload])
        with pytest.raises(ServoFault, match=r"pitch \(ID 3\): overload"):
            controller.run_for(5.0)
        assert wait_for(lambda: torques(emu) == [0, 0, 0])
    assert controller.result.stopped_by.startswith("error: ServoFault: pitch (ID 3): overload")
    assert controller.result.ticks >= 25


def test_a_switch_to_a_planned_move_is_planned_beside_the_loop(tmp_path):
    """On real servos time runs on while the loop plans: a trajectory mode's planning
    (tens of ms for a joint trajectory) is done beside the loop while the previous mode
    keeps commanding, so the servos never wait for the plan holding a stale goal, and the
    move then starts from where the gimbal is."""
    cfg = dxl_config(XM430)
    ticks = []
    with opened(cfg) as (emu, gimbal):
        assert gimbal.wall_clock
        controller = Controller(gimbal, cfg, RATE, out=tmp_path / "run", observers=[ticks.append])
        controller.schedule(0.0, RateMode((math.radians(30.0), 0.0, 0.0), timeout_s=5.0, frame="base"))
        controller.schedule(1.0, TrajectoryMode(move_plan(from_zyx(math.radians(-10.0), math.radians(20.0), 0.0))))
        result = controller.run_for(4.0)
    assert result.stopped_by == "end"
    elapsed = np.array([d.elapsed for d in ticks])
    modes = [d.mode for d in ticks]
    first_due = int(np.searchsorted(elapsed, 1.0 - 1e-9))
    assert modes[first_due] == "rate"  # the tick the move was due at still ran the stick
    started = [m["elapsed_s"] for m in result.modes if m["mode"] == "trajectory"]
    assert len(started) == 1 and started[0] > elapsed[first_due]
    # no step in the commands beyond what the rate limit allows over the time that passed
    cmd = np.array([d.command for d in ticks])
    limit = np.array([j.max_rate for j in cfg.joints])
    steps = np.abs(np.diff(cmd, axis=0)) / np.diff(elapsed)[:, None]
    assert np.all(steps <= limit * 1.05 + 1e-9), np.degrees(steps.max(axis=0))
    # and the move arrived
    np.testing.assert_allclose(np.degrees(ticks[-1].command), [-10.0, 0.0, 20.0], atol=0.1)


def test_a_late_loop_skips_ticks_but_never_a_trajectory_s_last_one(tmp_path):
    """A stall of the loop (here an observer sleeping 0.3 s three ticks before the end)
    makes the next tick late by many periods: the loop skips the ticks whose time has
    passed, but not past the trajectory's last sample, so the run still ends on it."""
    import time

    cfg = dxl_config(XM430)
    ticks, stalled = [], []
    with opened(cfg) as (emu, gimbal):
        def stall(data):
            ticks.append(data)
            end = controller.mode.end_elapsed
            if not stalled and end is not None and data.elapsed >= end - 3.0 / RATE - 1e-9:
                stalled.append(data.elapsed)
                time.sleep(0.3)

        mode = TrajectoryMode(move_plan(from_zyx(math.radians(20.0), 0.0, 0.0), duration=1.0))
        controller = Controller(gimbal, cfg, RATE, mode=mode, observers=[stall])
        result = controller.run_until(lambda c: c.mode.done, timeout=10.0)
    assert stalled and result.missed_ticks >= 2
    assert ticks[-1].elapsed == pytest.approx(mode.end_elapsed, abs=1e-9)
    assert ticks[-1].elapsed - ticks[-2].elapsed == pytest.approx(3.0 / RATE, abs=1e-9)  # two skipped, not more
    np.testing.assert_allclose(np.degrees(ticks[-1].command), [20.0, 0.0, 0.0], atol=1e-6)
