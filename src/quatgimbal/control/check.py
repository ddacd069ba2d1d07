"""``quatgimbal check``: a slow ±10° motion of each joint, compared with the simulator.

:func:`check_plan` moves each joint in turn from home to +A, to -A and back (min-jerk,
holding a moment at each end; the others hold home), starting from the present pose.
:func:`drive` plays it on any :class:`~quatgimbal.gimbal.Gimbal` through ``read`` and
``command`` at a fixed rate; :func:`replay` sends the same commands at the same times to
the simulator, the prediction.
:func:`compare` measures per joint, on the gimbal and on the prediction:

- lag (s): the time shift that best fits the joint's response to its target;
- overshoot (deg): how far the joint passes each end position during the holds;
- steady error (deg): the mean distance from the target late in each hold;
- the static load (N·m) at each hold, fitted as ``load(q) = at_home + slope * q``: gravity
  on an unbalanced payload. A joint mounted the other way round than its ``direction``
  says sees the load at home with the opposite sign (angle and torque both flip); a wrong
  zero shifts the load by ``slope * error``. An axis without gravity load (yaw on a level
  base) cannot tell either and says so.

and turns the differences into findings: what looks wrong and what to check. Angles in
rad inside, degrees in the findings; times in s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..gimbal import Gimbal
from ..trajectory.timing import min_jerk

AMPLITUDE = math.radians(10.0)
MOVE_S = 1.0
SWING_S = 1.6
HOLD_S = 0.5
#: The approach to home runs at this rate (rad/s) or slower.
APPROACH_RATE = math.radians(20.0)
RATE_HZ = 50.0
#: Lag grid searched (s) and its step.
LAG_RANGE = (-0.1, 0.4)
LAG_STEP = 0.005
#: Thresholds of the findings.
LAG_MARGIN_S = 0.04
OVERSHOOT_MARGIN = math.radians(0.5)
STEADY_MARGIN = math.radians(0.3)
ZERO_TOLERANCE = math.radians(3.0)
LOW_VOLTAGE_FRACTION = 0.9


@dataclass(frozen=True)
class Segment:
    """Joint ``joint`` goes from ``start`` to ``end`` (rad) over [t0, t1] s (min-jerk);
    ``joint`` None moves every joint (the approach to home)."""

    t0: float
    t1: float
    start: tuple[float, ...]
    end: tuple[float, ...]
    joint: int | None
    hold: bool = False


@dataclass(frozen=True)
class CheckPlan:
    """The check motion: segments back to back, joint angles in rad."""

    segments: tuple[Segment, ...]

    @property
    def duration(self) -> float:
        return self.segments[-1].t1

    def at(self, t: float) -> np.ndarray:
        for seg in self.segments:
            if t <= seg.t1:
                break
        span = seg.t1 - seg.t0
        s = 1.0 if span <= 0 else float(_UNIT_SHAPE.scalar(min(max((t - seg.t0) / span, 0.0), 1.0))[0])
        start, end = np.asarray(seg.start), np.asarray(seg.end)
        return start + (end - start) * s


_UNIT_SHAPE = min_jerk(1.0).profile(1.0)


def check_plan(start: np.ndarray, amplitude: float = AMPLITUDE) -> CheckPlan:
    """From the present pose ``start`` (rad) to home, then each joint to +A, -A and home."""
    n = len(start)
    home = (0.0,) * n
    segments = []
    approach = max(1.0, float(np.max(np.abs(start))) / APPROACH_RATE * 1.875)  # min-jerk peak = 1.875 x mean
    t = 0.0
    segments.append(Segment(t, t + approach, tuple(map(float, start)), home, None))
    t += approach
    segments.append(Segment(t, t + HOLD_S, home, home, None, hold=True))
    t += HOLD_S
    for k in range(n):
        plus, minus = list(home), list(home)
        plus[k], minus[k] = amplitude, -amplitude
        for a, b, span in ((home, tuple(plus), MOVE_S), (tuple(plus), tuple(minus), SWING_S),
                           (tuple(minus), home, MOVE_S)):
            segments.append(Segment(t, t + span, a, b, k))
            t += span
            segments.append(Segment(t, t + HOLD_S, b, b, k, hold=True))
            t += HOLD_S
    return CheckPlan(tuple(segments))


@dataclass
class Response:
    """What :func:`drive` saw, one row per tick: read times (s from the start), the plan's
    targets then, positions (rad) and load (N·m); and when each command was sent (s) with
    its joint angles (rad), so :func:`replay` can give the simulator the same stream."""

    t: np.ndarray
    target: np.ndarray
    positions: np.ndarray
    load: np.ndarray
    command_t: np.ndarray
    commands: np.ndarray


def drive(gimbal: Gimbal, plan: CheckPlan, torque_per_effort: np.ndarray, rate_hz: float = RATE_HZ) -> Response:
    """Play ``plan`` on ``gimbal`` (read, then command, each tick); ``torque_per_effort``
    converts the gimbal's effort to N·m per joint."""
    ticks = int(math.floor(plan.duration * rate_hz)) + 1
    return _run(gimbal, plan, torque_per_effort, [i / rate_hz for i in range(ticks)],
                [plan.at((i + 1) / rate_hz) for i in range(ticks)])


def replay(gimbal: Gimbal, plan: CheckPlan, measured: Response, torque_per_effort: np.ndarray) -> Response:
    """The commands of ``measured`` sent again at the same times (the simulator as the
    prediction: a late tick on the real bus is late for the prediction too)."""
    return _run(gimbal, plan, torque_per_effort, list(measured.t), list(measured.commands),
                list(measured.command_t))


def _run(gimbal: Gimbal, plan: CheckPlan, torque_per_effort, read_times, commands, command_times=None) -> Response:
    t0 = gimbal.now()
    rows: list[list] = [[], [], [], [], [], []]
    for i, (read_at, command) in enumerate(zip(read_times, commands)):
        gimbal.wait_until(t0 + read_at)
        state = gimbal.read()
        t = state.t - t0
        if command_times is not None:
            gimbal.wait_until(t0 + command_times[i])
        sent = gimbal.now() - t0
        gimbal.command(np.asarray(command, dtype=float))
        for row, value in zip(rows, (t, plan.at(t), state.positions,
                                     np.asarray(state.effort, dtype=float) * torque_per_effort, sent, command)):
            row.append(value)
    return Response(*(np.asarray(row, dtype=float) for row in rows))


@dataclass(frozen=True)
class JointCheck:
    """One joint's figures (gimbal, prediction) and findings (empty: looks right)."""

    joint: str
    lag_s: tuple[float, float]
    overshoot: tuple[float, float]
    steady_error: tuple[float, float]
    load_at_home: tuple[float, float]
    load_slope: tuple[float, float]
    voltage: float | None
    findings: tuple[str, ...] = field(default_factory=tuple)

    @property
    def ok(self) -> bool:
        return not self.findings


def compare(plan: CheckPlan, measured: Response, predicted: Response, joint_names, *,
            load_resolution: np.ndarray, voltages=None, nominal_voltages=None) -> list[JointCheck]:
    """Per joint: the figures of :class:`JointCheck` and what looks wrong.

    ``load_resolution`` (N·m per joint) is the smallest load step the servo reports: a
    load difference counts only above three of them. ``voltages`` / ``nominal_voltages``
    (V per joint) flag a weak supply.
    """
    checks = []
    for k, name in enumerate(joint_names):
        mine = [s for s in plan.segments if s.joint == k]
        figures = [_figures(measured, mine, k), _figures(predicted, mine, k)]
        lag, overshoot, steady, at_home, slope = (tuple(f[i] for f in figures) for i in range(5))
        voltage = None if voltages is None else voltages[k]
        findings = _findings(lag, overshoot, steady, at_home, slope, 3.0 * float(load_resolution[k]),
                             voltage, None if nominal_voltages is None else nominal_voltages[k])
        checks.append(JointCheck(name, lag, overshoot, steady, at_home, slope, voltage, tuple(findings)))
    return checks


def _figures(response: Response, segments, k: int):
    """(lag s, overshoot rad, steady error rad, load at home N·m, load slope N·m/rad)."""
    t, q, target = response.t, response.positions[:, k], response.target[:, k]
    moves = [s for s in segments if not s.hold]
    holds = [s for s in segments if s.hold]
    moving = np.zeros(len(t), dtype=bool)
    for s in moves:
        moving |= (t >= s.t0) & (t <= s.t1 + HOLD_S)
    lags = np.arange(LAG_RANGE[0], LAG_RANGE[1] + LAG_STEP / 2, LAG_STEP)
    cost = [np.mean((q[moving] - np.interp(t[moving] - lag, t, target)) ** 2) for lag in lags]
    lag = float(lags[int(np.argmin(cost))])
    overshoot, steady, angles, loads = 0.0, [], [], []
    for hold, move in zip(holds, moves):
        inside = (t >= hold.t0) & (t <= hold.t1)
        late = (t >= (hold.t0 + hold.t1) / 2) & (t <= hold.t1)
        if not inside.any() or not late.any():
            continue
        goal = hold.end[k]
        sign = math.copysign(1.0, move.end[k] - move.start[k])
        overshoot = max(overshoot, float(np.max(sign * (q[inside] - goal))))
        steady.append(float(np.mean(np.abs(q[late] - goal))))
        angles.append(goal)
        loads.append(float(np.mean(response.load[late, k])))
    slope, at_home = np.polyfit(angles, loads, 1) if len(set(angles)) > 1 else (0.0, float(np.mean(loads)))
    return lag, overshoot, float(np.mean(steady)) if steady else math.nan, float(at_home), float(slope)


def _findings(lag, overshoot, steady, at_home, slope, threshold, voltage, nominal) -> list[str]:
    (lag_m, lag_p), (over_m, over_p), (steady_m, steady_p) = lag, overshoot, steady
    (home_m, home_p), (slope_m, slope_p) = at_home, slope
    findings = []
    if voltage is not None and nominal and voltage < LOW_VOLTAGE_FRACTION * nominal:
        findings.append(f"weak supply: {voltage:.1f} V, the servo is rated for {nominal:.1f} V: check the power "
                        f"supply, its current rating and the cable")
    flipped = abs(home_p) > threshold and home_m * home_p < 0 and abs(home_m + home_p) < abs(home_m - home_p) / 2
    if flipped:
        findings.append(f"direction looks flipped: the load at home is {home_m:+.3f} N·m, the simulator predicts "
                        f"{home_p:+.3f} N·m (gravity pulls the other way): check direction (run "
                        f"`quatgimbal calibrate` again)")
    elif abs(slope_p) * AMPLITUDE > threshold and abs(home_m - home_p) > threshold:
        offset = (home_m - home_p) / slope_p
        if abs(offset) > ZERO_TOLERANCE:
            findings.append(f"zero looks off by about {math.degrees(offset):+.0f} deg (the load at home is "
                            f"{home_m:+.3f} N·m, the simulator predicts {home_p:+.3f} N·m): check the home pose "
                            f"and run `quatgimbal calibrate` again")
    elif abs(home_p) <= threshold and abs(slope_p) * AMPLITUDE <= threshold:
        if abs(home_m) > threshold or abs(slope_m) * AMPLITUDE > threshold:
            findings.append(f"a load the simulator does not predict ({home_m:+.3f} N·m at home): check the "
                            f"payload's mass and imbalance in the config, and for friction or a cable pulling")
    if lag_m - lag_p > max(LAG_MARGIN_S, lag_p):
        findings.append(f"responds late: lag {lag_m * 1000:.0f} ms, the simulator predicts {lag_p * 1000:.0f} ms: "
                        f"check the gains written to the servo (p_gain, profile) against the config, friction "
                        f"and the supply voltage")
    if over_m - over_p > OVERSHOOT_MARGIN:
        findings.append(f"overshoots {math.degrees(over_m):.1f} deg, the simulator predicts "
                        f"{math.degrees(over_p):.1f} deg: a gain far from the config (p_gain, d_gain) or a "
                        f"payload heavier than configured")
    if steady_m - steady_p > STEADY_MARGIN:
        findings.append(f"steady error {math.degrees(steady_m):.2f} deg, the simulator predicts "
                        f"{math.degrees(steady_p):.2f} deg: a weak P gain (p_gain), friction, or a load beyond "
                        f"the servo")
    return findings


def gravity_note(check: JointCheck, threshold: float) -> str | None:
    """What to say when the joint carries no gravity load to check its direction and zero by."""
    home_p, slope_p = check.load_at_home[1], check.load_slope[1]
    if abs(home_p) <= threshold and abs(slope_p) * AMPLITUDE <= threshold:
        return ("no gravity load on this axis: its direction and zero cannot be checked from the servo; watch the "
                "camera: each joint turned positive first (right-hand rule about its axis)")
    return None
