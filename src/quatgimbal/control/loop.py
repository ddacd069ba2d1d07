"""The control loop: play a trajectory on a gimbal and record the run.

Each tick reads the joints, takes the target at the gimbal's own time, solves inverse
kinematics nearest the last command, commands it and records a row. The loop starts with
a smooth joint-space move from the present pose to the trajectory's start (never a jump),
counts missed deadlines, and however it stops (end, Ctrl-C, a servo fault) it applies the
config's torque policy and closes the record.

The loop sees only the ``Gimbal`` interface: the same code runs on the simulator (as fast
as possible) and on real servos (in real time), because the backend owns the clock.
"""

from __future__ import annotations

import math
import platform
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from .. import quaternion as quat
from ..errors import QuatgimbalError
from ..trajectory.timing import min_jerk_duration
from .record import RunRecord

MISSED_FRACTION = 0.5  # a tick that starts later than half a period is a missed deadline


@dataclass
class RunResult:
    """What a finished (or stopped) run reports; also written to ``summary.json``."""

    folder: Path | None
    ticks: int
    missed_ticks: int
    duration: float
    stopped_by: str  # "end", "interrupt" or "error: <message>"
    error: dict = field(default_factory=dict)
    time_scaling: dict = field(default_factory=dict)
    wall_time: float = 0.0

    @property
    def ok(self) -> bool:
        return self.stopped_by == "end"


def approach_plan(start, goal, rate: float):
    """A minimum-jerk joint-space move from ``start`` to ``goal`` (rad) whose peak joint
    speed is ``rate`` (rad/s). Returns (duration, f) with f(t) -> (angles, rates)."""
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    delta = goal - start
    duration = min_jerk_duration(float(np.max(np.abs(delta))), rate)

    def at(t: float):
        if duration <= 0.0 or t >= duration:
            return goal, np.zeros_like(goal)
        s = max(t, 0.0) / duration
        shape = s**3 * (10 - 15 * s + 6 * s * s)
        speed = 30 * s * s * (1 - s) ** 2 / duration
        return start + delta * shape, delta * speed

    return duration, at


class TrackingError:
    """Orientation error in degrees: full rotation angle on 3-axis gimbals, the angle
    between the forward axes on 2-axis gimbals (which cannot make the twist)."""

    def __init__(self, chain):
        self.pointing_only = chain.n == 2
        self.forward = np.asarray(chain.forward_axis, float)

    def __call__(self, target_q, meas_q) -> float:
        if self.pointing_only:
            a = quat.rotate(target_q, self.forward)
            b = quat.rotate(meas_q, self.forward)
            return math.degrees(math.atan2(np.linalg.norm(np.cross(a, b)), float(np.dot(a, b))))
        return math.degrees(quat.angle_between(target_q, meas_q))


def run(trajectory, gimbal, chain, rate_hz: float = 200.0, *, out: str | Path | None = None,
        config=None, approach_rate: float | None = None, on_exit: str | None = None,
        on_fault: str | None = None, settle: float = 0.25, lead_ticks: int = 1,
        observers: Sequence[Callable] = (), progress: Callable[[float, float], None] | None = None,
        extra_summary: dict | None = None) -> RunResult:
    """Play ``trajectory`` (an orientation trajectory or a JointTrajectory) on ``gimbal``.

    ``rate_hz`` is the control rate. The orientation trajectory is first turned into a
    time-scaled joint trajectory (``trajectory.joint_trajectory``), which solves inverse
    kinematics at every tick nearest the previous command and slows the path down where a
    joint limit needs it, so the loop itself only looks up the tick's sample. The command
    sent at a tick is the sample ``lead_ticks`` ahead: the servo reaches it during the
    tick, which halves the tracking error of a sample-and-hold command (0 disables).
    ``settle`` seconds of hold at the end measure the settled error. A tick that starts
    more than half a period late counts as missed; a loop more than a whole period behind
    skips to the current tick (the target is always the one at the gimbal's time).
    ``observers`` are called each tick as ``f(t, state, cmd)`` (e.g. a video recorder).
    ``out`` is the record folder (None: no record). ``on_exit`` / ``on_fault`` override
    ``config.safety``: "hold" or "torque_off" / "hold_others" or "torque_off".
    """
    safety = config.safety if config is not None else None
    approach_rate = approach_rate or (safety.approach_rate if safety else math.radians(60))
    on_exit = on_exit or (safety.on_exit if safety else "hold")
    on_fault = on_fault or (safety.on_fault if safety else "torque_off")

    state = gimbal.read()
    start_angles = np.asarray(state.positions, float)
    joint_traj = _joint_trajectory(trajectory, chain, rate_hz, start_angles)
    plan = TickPlan(joint_traj, chain, rate_hz, start_angles, approach_rate, settle)
    error_of = TrackingError(chain)
    period = 1.0 / rate_hz
    record = None
    if out is not None:
        record = RunRecord(Path(out), tuple(chain.names), with_truth=gimbal.has_truth)

    ticks = missed = 0
    stopped_by = "end"
    wall_start = time.perf_counter()
    total = joint_traj.duration + settle
    last = plan.count - 1
    try:
        gimbal.torque(True)
        start = gimbal.now()
        i = 0
        while i <= last:
            tick_time = start + i * period
            gimbal.wait_until(tick_time)
            late = gimbal.now() - tick_time
            if late > MISSED_FRACTION * period:
                missed += 1
                if late > period:  # skip the ticks whose time has passed
                    skipped = min(int(late / period), last - i)
                    missed += skipped
                    i += skipped
            state = gimbal.read()
            t = plan.t[i]
            j = min(i + lead_ticks, last)
            cmd = plan.cmd[j]
            gimbal.command(cmd, plan.rates[j])
            meas = state.positions
            meas_q = chain.forward(meas)
            target_q = plan.target[i]
            if record is not None:
                record.write(t, target_q, cmd, meas, meas_q, error_of(target_q, meas_q),
                             state.truth_q, moving=plan.moving[i])
            for observer in observers:
                observer(t, state, cmd)
            ticks += 1
            if progress is not None:
                progress(t, total)
            i += 1
    except KeyboardInterrupt:
        stopped_by = "interrupt"
        _stop(gimbal, on_exit)
        raise
    except QuatgimbalError as exc:
        stopped_by = f"error: {exc}"
        _stop(gimbal, on_fault, faulted=exc)
        raise
    else:
        _stop(gimbal, on_exit)
    finally:
        result = RunResult(folder=Path(out) if out is not None else None, ticks=ticks,
                           missed_ticks=missed, duration=joint_traj.duration, stopped_by=stopped_by,
                           time_scaling=_jsonable_report(joint_traj.report),
                           wall_time=time.perf_counter() - wall_start)
        if record is not None:
            record.close(run_summary(result, config, rate_hz, _with_bus_health(extra_summary, gimbal)))
            result.error = record.stats.as_dict()
    return result


def _with_bus_health(extra: dict | None, gimbal) -> dict | None:
    """``extra`` plus ``"bus"``: the gimbal's per-servo bus health, where it has a bus."""
    health = getattr(gimbal, "bus_health", lambda: None)()
    return {**(extra or {}), "bus": health} if health else extra


def _joint_trajectory(trajectory, chain, rate_hz: float, start_angles):
    from ..trajectory import JointTrajectory, joint_trajectory

    if isinstance(trajectory, JointTrajectory):
        return trajectory
    return joint_trajectory(trajectory, chain, rate_hz, near=start_angles)


class TickPlan:
    """Every tick of a run, computed before the first one so the loop only looks up rows.

    Three parts on one uniform grid of ``1 / rate_hz``: the approach (a minimum-jerk
    joint move from the present pose to the trajectory's first sample, at negative
    trajectory times), the trajectory's own samples, and ``settle`` seconds of hold.
    Rows are Python lists and numpy rows: ``t``, ``target`` (x, y, z, w), ``cmd`` and
    ``rates`` (rad, rad/s), ``moving``.
    """

    def __init__(self, joint_traj, chain, rate_hz: float, start_angles, approach_rate: float, settle: float):
        period = 1.0 / rate_hz
        approach_time, approach = approach_plan(start_angles, joint_traj.angles[0], approach_rate)
        n_approach = int(math.ceil(approach_time / period - 1e-9))
        n_track = int(math.floor(joint_traj.duration / period + 1e-9)) + 1
        n_settle = int(math.ceil(settle / period - 1e-9))
        t = (np.arange(-n_approach, n_track + n_settle) * period)
        pre = [approach(tk + n_approach * period) for tk in t[:n_approach]]
        track_t = np.minimum(t[n_approach:], joint_traj.duration)
        if _on_grid(joint_traj, period, n_track):
            angles = joint_traj.angles[:n_track]
            rates = joint_traj.rates[:n_track]
            target = joint_traj.q_target[:n_track]
        else:
            angles, rates = joint_traj.at(track_t[:n_track])
            target = joint_traj.target_at(track_t[:n_track])
        hold_angles = np.repeat(angles[-1:], n_settle, axis=0)
        self.count = len(t)
        self.t = t.tolist()
        self.cmd = [np.asarray(a, float) for a, _ in pre] + list(angles) + list(hold_angles)
        self.rates = ([np.asarray(r, float) for _, r in pre] + list(rates)
                      + [np.zeros(chain.n)] * n_settle)
        pre_target = chain.forward(np.array([a for a, _ in pre])) if pre else np.empty((0, 4))
        self.target = list(pre_target) + list(target) + [target[-1]] * n_settle
        self.moving = [True] * (n_approach + n_track) + [False] * n_settle


def _on_grid(joint_traj, period: float, n: int) -> bool:
    """True when the joint trajectory's samples are the loop's ticks."""
    t = joint_traj.t
    return len(t) >= n and np.allclose(t[:n], np.arange(n) * period, atol=1e-9)


def _stop(gimbal, policy: str, faulted: Exception | None = None) -> None:
    """Apply a torque policy: "torque_off" releases every servo; "hold" keeps them holding
    the present pose; "hold_others" (after a fault) holds the healthy servos and releases
    the faulted ones, where the backend can tell them apart (else it holds all). A backend
    that is already gone is left alone: its own close() reports what it could do."""
    try:
        if policy == "torque_off":
            gimbal.torque(False)
        elif faulted is not None:
            gimbal.hold_healthy()
        else:
            gimbal.command(gimbal.read().positions)
    except QuatgimbalError:
        pass


def _jsonable_report(report) -> dict:
    if report is None:
        return {}
    if isinstance(report, dict):
        return report
    if hasattr(report, "__dataclass_fields__"):
        from dataclasses import asdict

        return asdict(report)
    return {"report": str(report)}


def run_summary(result: RunResult, config, rate_hz: float, extra: dict | None) -> dict:
    """The summary.json content of a run (the record adds the error statistics)."""
    import numpy

    versions = {"quatgimbal": _version(), "python": platform.python_version(),
                "numpy": numpy.__version__}
    mujoco = sys.modules.get("mujoco")
    if mujoco is not None:
        versions["mujoco"] = mujoco.__version__
    summary = {
        "stopped_by": result.stopped_by,
        "ticks": result.ticks,
        "missed_ticks": result.missed_ticks,
        "rate_hz": rate_hz,
        "duration_s": result.duration,
        "wall_time_s": result.wall_time,
        "time_scaling": result.time_scaling,
        "versions": versions,
    }
    if config is not None:
        summary["config"] = {"path": str(config.path), "name": config.name, "content": config.source}
    if extra:
        summary.update(extra)
    return summary


def _version() -> str:
    from .. import __version__

    return __version__
