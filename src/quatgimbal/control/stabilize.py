"""Base mode: the log moves the simulated gimbal's base, the gimbal keeps the camera steady.

``quatgimbal replay LOG --mode base`` puts the gimbal on the logged vehicle. Each control
tick (:func:`run_base`):

1. **the vehicle**: ``SimGimbal.set_base_orientation(q, ω)`` drives the base with the log's
   attitude ``q`` (world) and rate ``ω`` (base frame, as a gyro on the base reads) from the
   replay path (the same smooth path as payload mode). Before t = 0 the base turns
   smoothly from rest (identity) to the log's first attitude while the gimbal already
   stabilizes, so nothing jumps;
2. **the IMU**: the controller sees only what a real gimbal sees: ``base_imu()`` —
   orientation ``q_b`` (base in world) and gyro ``ω_b`` (rad/s, base frame) — and the
   joint encoders;
3. **the desired camera orientation** in the world, ``q_d`` with rate ``ω_d``
   (:class:`Desired`): ``level`` keeps roll and pitch at zero and follows the base's
   heading (yaw of its x axis) through a critically damped filter with time constant
   ``HEADING_TAU``, so heading changes are followed smoothly; ``lock`` holds the level
   orientation of t = 0 in all three axes;
4. **the joints**: the camera in the base frame ``q_rel = q_b* ⊗ q_d``, solved with
   inverse kinematics nearest the last command (``--limits clip``: clamped to the joint
   limits; ``error``: ReachabilityError), and its rate relative to the base
   ``ω_rel = R_bᵀ ω_d − ω_b`` (base frame) turned into joint rates
   ``chain.joint_rates(angles, ω_rel)``: the velocity feed-forward. Position servos take
   only a goal, so the feed-forward is also applied as a lead: the goal is
   ``angles + rates · lead`` (``lead`` = ``LEAD_TICKS`` control periods: the goal acts
   from the next tick on), kept within the angle limits, each joint's step held to its
   rate limit.

The same base motion is also run with the joints held at zero (``hold=True``), the
unstabilized case, and the camera's deviation from its desired world orientation is
compared (:func:`deviation_deg`: the tilt of the camera's z axis from the desired one —
roll and pitch — for ``level``; the full rotation angle for ``lock``; a 2-axis gimbal,
which cannot roll about its viewing axis, is judged on pointing: the elevation of its
viewing axis for ``level``, the angle between viewing axes for ``lock``), measured on the
simulator's true camera orientation: RMS over t >= 0, and the ratio
``20·log10(rms_stabilized / rms_unstabilized)`` dB (negative = attenuated).

The record (``run.csv``) in base mode: ``target_q*`` is the desired camera orientation in
the WORLD frame; ``meas_q*`` is the camera's world orientation as the controller
estimates it (base IMU ⊗ forward kinematics of the measured joints); ``truth_q*`` is the
camera's true world orientation (simulator); ``error_deg`` is :func:`deviation_deg` of
the truth from the target (the metric is named in ``summary.json``); joint columns as usual.
The unstabilized run is recorded in ``unstabilized/`` inside the record folder.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import quaternion as quat
from ..errors import BackendError, ConfigError, QuatgimbalError, ReachabilityError
from .replay import MAX_JUMP, limit_step

#: s: time constant of the heading follow in ``level`` mode (critically damped)
HEADING_TAU = 0.3
#: s: shortest smooth move of the base from rest to the log's first attitude
MIN_APPROACH = 0.5
#: control periods the joint target is predicted ahead (covers the goal reaching the
#: servo one tick later and the servo's own lag; chosen from the measurements on the PX4
#: and Jackal logs in tests/test_stabilize.py)
LEAD_TICKS = 1.0
STABILIZE_MODES = ("level", "lock")


def heading(q) -> float:
    """Heading (rad) of the body x axis of ``q`` (x, y, z, w) about the world's z, from x,
    counterclockwise."""
    x, y, z, w = (float(c) for c in q)
    return math.atan2(2.0 * (x * y + w * z), 1.0 - 2.0 * (y * y + z * z))


def _axis(q, v) -> tuple[float, float, float]:
    """``rotate(q, v)`` in plain floats."""
    x, y, z, w = (float(c) for c in q)
    vx, vy, vz = v
    tx, ty, tz = 2.0 * (y * vz - z * vy), 2.0 * (z * vx - x * vz), 2.0 * (x * vy - y * vx)
    return vx + w * tx + y * tz - z * ty, vy + w * ty + z * tx - x * tz, vz + w * tz + x * ty - y * tx


def _angle(a, b) -> float:
    (ax, ay, az), (bx, by, bz) = a, b
    cross = math.sqrt((ay * bz - az * by) ** 2 + (az * bx - ax * bz) ** 2 + (ax * by - ay * bx) ** 2)
    return math.degrees(math.atan2(cross, ax * bx + ay * by + az * bz))


def deviation_deg(q_camera, q_desired, stabilize: str, forward=None) -> float:
    """How far (degrees) the camera is from its desired world orientation.

    3-axis gimbals (``forward=None``): for ``level`` the angle between the two z axes
    (roll and pitch, not heading), for ``lock`` the full rotation angle. 2-axis gimbals
    cannot roll about their forward (viewing) axis ``forward`` (payload coordinates), so
    their deviation is about pointing: for ``level`` the difference in elevation of the
    forward axes, for ``lock`` the angle between them.
    """
    if forward is not None:
        a, b = _axis(q_camera, forward), _axis(q_desired, forward)
        if stabilize == "level":
            return abs(math.degrees(math.asin(max(-1.0, min(1.0, a[2])))
                                    - math.asin(max(-1.0, min(1.0, b[2])))))
        return _angle(a, b)
    if stabilize == "level":
        return _angle(_axis(q_camera, (0.0, 0.0, 1.0)), _axis(q_desired, (0.0, 0.0, 1.0)))
    return math.degrees(float(quat.angle_between(q_camera, q_desired)))


def metric_name(stabilize: str, pointing: bool = False) -> str:
    """What :func:`deviation_deg` measures, in words."""
    if pointing:
        return "elevation of the camera axis (pitch)" if stabilize == "level" else "pointing angle"
    return "tilt of the camera z axis (roll/pitch)" if stabilize == "level" else "full rotation angle"


class Desired:
    """The desired camera orientation in the world and its world-frame rate (rad/s).

    ``update(q_base, t, dt)`` each tick: the heading of ``q_base`` followed by a critically
    damped second-order filter (natural frequency 1 / ``tau``), zero roll and pitch; in
    ``lock`` mode the orientation reached at t = 0 is then held.
    """

    def __init__(self, stabilize: str = "level", tau: float = HEADING_TAU):
        if stabilize not in STABILIZE_MODES:
            raise ValueError(f"stabilize: expected level or lock, got {stabilize!r}")
        self.stabilize, self.wn = stabilize, 1.0 / tau
        self.psi = self.rate = None
        self.locked = None

    def update(self, q_base, t: float, dt: float):
        if self.locked is not None:
            return self.locked, np.zeros(3)
        psi = heading(q_base)
        if self.psi is None:
            self.psi, self.rate = psi, 0.0
        else:
            error = math.remainder(psi - self.psi, 2.0 * math.pi)
            self.rate += (self.wn * self.wn * error - 2.0 * self.wn * self.rate) * dt
            self.psi += self.rate * dt
        q = np.array([0.0, 0.0, math.sin(0.5 * self.psi), math.cos(0.5 * self.psi)])
        if self.stabilize == "lock" and t >= 0.0:
            self.locked = q
            return q, np.zeros(3)
        return q, np.array([0.0, 0.0, self.rate])


@dataclass
class BaseRun:
    """One base-mode run: deviation of the true camera orientation from the desired one
    (degrees, over t >= 0), ticks, how many ticks were clamped to the joint angle limits
    or held to the rate limits, wall time (s), how it stopped, the record folder."""

    rms_deg: float
    max_deg: float
    samples: int
    ticks: int
    missed_ticks: int
    clamped_ticks: int
    rate_limited_ticks: int
    duration: float
    wall_time: float
    stopped_by: str
    folder: Path | None


def approach_move(base_path, approach_rate: float):
    """The base's smooth move from rest (identity) to the path's first attitude."""
    from ..trajectory import Move, min_jerk, min_jerk_duration

    q0 = base_path.at(0.0)[0]
    angle = float(quat.angle_between(quat.identity(), q0))
    return Move(quat.identity(), q0, min_jerk(max(MIN_APPROACH, min_jerk_duration(angle, approach_rate))))


def run_base(gimbal, chain, base_path, rate_hz: float = 200.0, *, stabilize: str = "level", hold: bool = False,
             policy: str = "clip", lead: float | None = None, out=None, config=None, progress=None,
             observers=(), extra_summary=None) -> BaseRun:
    """Drive ``gimbal``'s base along ``base_path`` (a trajectory of the vehicle's attitude
    in the world) and stabilize the camera (see the module doc); ``hold=True`` keeps the
    joints at zero instead (the unstabilized case). ``lead`` (s) defaults to
    ``LEAD_TICKS / rate_hz``. ``out``: record folder (None: no record); ``extra_summary``:
    a dict merged into its summary.json, or a function of the finished :class:`BaseRun`
    returning one."""
    from .loop import MISSED_FRACTION, RunResult, run_summary
    from .record import RunRecord

    if policy not in ("clip", "error"):
        raise ConfigError(f"--limits {policy}: base mode cannot slow down or scale the vehicle's motion; "
                          f"use --limits clip or --limits error")
    period = 1.0 / rate_hz
    lead = LEAD_TICKS * period if lead is None else float(lead)
    approach_rate = config.safety.approach_rate if config is not None else math.radians(60.0)
    approach = approach_move(base_path, approach_rate)
    desired = Desired(stabilize)
    joint_command = _JointCommand(chain, period, lead, policy)
    forward = tuple(chain.forward_axis.tolist()) if chain.n == 2 else None
    record = RunRecord(Path(out), tuple(chain.names), with_truth=True) if out is not None else None
    zeros = np.zeros(chain.n)
    sum_sq = max_dev = 0.0
    count = ticks = missed = clamped = limited = 0
    stopped_by = "end"
    wall_start = time.perf_counter()
    t0 = gimbal.now() + approach.duration
    tick = gimbal.now()
    end = t0 + base_path.duration
    last = np.asarray(gimbal.read().positions, dtype=float)
    try:
        gimbal.torque(True)
        while tick <= end + 1e-9:
            t = tick - t0
            q_v, w_v, _ = approach.at(t + approach.duration) if t < 0.0 else base_path.at(t)
            gimbal.wait_until(tick)
            if gimbal.now() - tick > MISSED_FRACTION * period:
                missed += 1
            gimbal.set_base_orientation(q_v, quat.rotate(quat.conjugate(q_v), w_v))
            state = gimbal.read()
            imu = gimbal.base_imu()
            q_d, w_d = desired.update(imu.q, t, period)
            if hold:
                cmd, rates = zeros, zeros
            else:
                try:
                    cmd, rates, was_clamped, was_limited = joint_command(imu, q_d, w_d, last)
                except ReachabilityError as exc:
                    raise ReachabilityError(f"--limits error: at t = {t:.3f} s the camera cannot be held "
                                            f"{stabilize}: {exc.args[0].split('. Command')[0]}; use --limits clip "
                                            f"to clamp the joints at their limits") from None
                clamped += was_clamped
                limited += was_limited
            gimbal.command(cmd, rates)
            last = cmd
            truth = state.truth_q
            dev = deviation_deg(truth, q_d, stabilize, forward)
            if record is not None:
                meas_q = quat.multiply(imu.q, chain.forward(state.positions))
                record.write(t, q_d, cmd, state.positions, meas_q, dev, truth, moving=0.0 <= t <= base_path.duration)
            if t >= 0.0:
                sum_sq += dev * dev
                max_dev = max(max_dev, dev)
                count += 1
            for observer in observers:
                observer(t, state, cmd)
            ticks += 1
            if progress is not None:
                progress(t, base_path.duration)
            tick += period
    except KeyboardInterrupt:
        stopped_by = "interrupt"
        raise
    except QuatgimbalError as exc:
        stopped_by = f"error: {exc}"
        raise
    finally:
        _hold(gimbal)
        run = BaseRun(rms_deg=math.sqrt(sum_sq / count) if count else math.nan, max_deg=max_dev, samples=count,
                      ticks=ticks, missed_ticks=missed, clamped_ticks=clamped, rate_limited_ticks=limited,
                      duration=base_path.duration, wall_time=time.perf_counter() - wall_start,
                      stopped_by=stopped_by, folder=Path(out) if out is not None else None)
        if record is not None:
            result = RunResult(folder=run.folder, ticks=ticks, missed_ticks=missed, duration=run.duration,
                               stopped_by=stopped_by, wall_time=run.wall_time)
            summary = run_summary(result, config, rate_hz, None)
            deviation = _deviation_dict(run, stabilize, forward is not None)
            summary["base_mode"] = {"stabilize": "off (joints held at zero)" if hold else stabilize,
                                    "lead_s": lead, "deviation": deviation,
                                    "clamped_ticks": clamped, "rate_limited_ticks": limited,
                                    "columns": COLUMNS_NOTE}
            summary.update((extra_summary(run) if callable(extra_summary) else extra_summary) or {})
            record.close(summary)
    return run


COLUMNS_NOTE = ("base mode: target_q = desired camera orientation (world); meas_q = base IMU x forward kinematics "
                "of the measured joints (world); truth_q = true camera orientation (world, simulator); "
                "error_deg = deviation of truth from target, as base_mode.deviation.metric says")


def _deviation_dict(run: BaseRun, stabilize: str, pointing: bool) -> dict:
    return {"metric": metric_name(stabilize, pointing), "rms_deg": run.rms_deg, "max_deg": run.max_deg,
            "samples": run.samples}


class _JointCommand:
    """Step 4 of the module doc: joint goals and rates holding the camera at ``q_d`` on a
    base read by the IMU, nearest the last goal, within the limits."""

    def __init__(self, chain, period: float, lead: float, policy: str):
        self.chain, self.lead, self.clamp, self.max_jump = chain, lead, policy == "clip", MAX_JUMP
        self.lo, self.hi = chain.limits[:, 0].copy(), chain.limits[:, 1].copy()
        self.vmax = np.asarray(chain.max_rates, dtype=float)
        self.step = self.vmax * period

    def __call__(self, imu, q_d, w_d, last):
        """(goal angles, rates, clamped?, rate-limited?)."""
        chain = self.chain
        base_inv = quat.conjugate(imu.q)
        q_rel = quat.multiply(base_inv, q_d)
        w_rel = quat.rotate(base_inv, w_d) - imu.gyro
        if self.clamp:
            angles, report = chain.inverse(q_rel, near=last, policy="clamp", max_jump=self.max_jump)
            clamped = bool(report)
        else:
            angles = chain.inverse(q_rel, near=last, max_jump=self.max_jump)
            clamped = False
        rates = np.minimum(np.maximum(chain.joint_rates(angles, w_rel, least_squares=True), -self.vmax), self.vmax)
        goal = np.minimum(np.maximum(angles + rates * self.lead, self.lo), self.hi)
        goal, limited = limit_step(last, goal, self.step)
        return goal, rates, clamped, bool(limited.any())


def _hold(gimbal) -> None:
    """Hold the present pose (the gimbal's close() applies the config's exit policy)."""
    try:
        gimbal.command(gimbal.read().positions)
    except (BackendError, QuatgimbalError):
        pass


def attenuation_db(rms_stabilized: float, rms_unstabilized: float) -> float:
    """``20·log10(rms_stabilized / rms_unstabilized)`` (NaN when the base does not move)."""
    if not rms_unstabilized > 0.0 or not math.isfinite(rms_stabilized):
        return math.nan
    return 20.0 * math.log10(max(rms_stabilized, 1e-12) / rms_unstabilized)


def comparison(unstab: BaseRun, stab: BaseRun, stabilize: str, pointing: bool) -> dict:
    return {"stabilize": stabilize, "metric": metric_name(stabilize, pointing),
            "unstabilized_rms_deg": unstab.rms_deg, "unstabilized_max_deg": unstab.max_deg,
            "stabilized_rms_deg": stab.rms_deg, "stabilized_max_deg": stab.max_deg,
            "ratio_db": attenuation_db(stab.rms_deg, unstab.rms_deg),
            "clamped_ticks": stab.clamped_ticks, "rate_limited_ticks": stab.rate_limited_ticks, "ticks": stab.ticks}
