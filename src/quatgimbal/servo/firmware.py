"""The servo firmware's position control as plain Python: register settings, the PWM law
as SI torque gains, and the trapezoidal profile.

Positions in ticks, velocities ticks/s, accelerations ticks/s² (register units only at
the boundary), torques N·m, times s. See :mod:`quatgimbal.servo.model` for one servo.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .specs import (ACCELERATION_UNIT, CONTROL_PERIOD, PWM_FULL_SCALE, TICKS_PER_RAD, VELOCITY_UNIT,
                    ServoSpec)

_VEL_UNIT_TICKS = VELOCITY_UNIT * TICKS_PER_RAD  # ticks/s per 0.229 rev/min
_ACC_UNIT_TICKS = ACCELERATION_UNIT * TICKS_PER_RAD  # ticks/s² per 214.577 rev/min²
_INF = math.inf



@dataclass(frozen=True)
class ServoSettings:
    """Control-table values that shape a position move (raw register units).

    Profile Velocity (112): 0.229 rev/min, or ms of the whole move when ``time_based``
    (Drive Mode bit 2); Profile Acceleration (108): 214.577 rev/min², or ms of the
    acceleration phase when time-based. 0 means "no limit" for both (PV 0: step).
    ``kp_divisor`` is 128 by the e-manual (one study measured 256 on an XL330);
    ``pwm_limit`` is the PWM Limit (36), 885 = 100 %.
    """

    p_gain: int = 800
    i_gain: int = 0
    d_gain: int = 0
    feedforward_1st_gain: int = 0
    feedforward_2nd_gain: int = 0
    profile_velocity: int = 0
    profile_acceleration: int = 0
    time_based: bool = False
    kp_divisor: float = 128.0
    pwm_limit: int = PWM_FULL_SCALE

    @classmethod
    def from_config(cls, servo) -> "ServoSettings":
        """From a ``quatgimbal.config.ServoConfig``."""
        return cls(p_gain=servo.p_gain, i_gain=servo.i_gain, d_gain=servo.d_gain,
                   feedforward_1st_gain=servo.feedforward_1st_gain,
                   feedforward_2nd_gain=servo.feedforward_2nd_gain,
                   profile_velocity=servo.profile_velocity,
                   profile_acceleration=servo.profile_acceleration,
                   kp_divisor=servo.kp_divisor)


@dataclass(frozen=True)
class ServoGains:
    """The firmware's PWM law as torques at the output shaft (SI, servo frame).

    ``kp`` N·m/rad, ``ki`` N·m/(rad·s), ``kd`` N·m·s/rad (on the error rate), ``kff1``
    N·m per rad/s of profile velocity, ``kff2`` N·m per rad/s² of profile acceleration,
    ``torque_limit`` N·m (the PWM Limit as torque at stall).
    """

    kp: float
    ki: float
    kd: float
    kff1: float
    kff2: float
    torque_limit: float


def servo_gains(spec: ServoSpec, settings: ServoSettings) -> ServoGains:
    """Register gains -> SI torque gains.

    One PWM unit is ``stall_torque / 885`` N·m at zero speed (the motor is voltage driven:
    ``tau = (K/R)(duty·V − K·ω)``; the ``K²/R·ω`` part is :attr:`ServoSpec.back_emf_damping`,
    modelled separately). The error is in ticks, so ``kp = stall·(P/divisor)·(4096/2π)/885``
    (18.9 N·m/rad for an XM430 at P 800). D acts on the error change per control period
    and I on the error summed once per period (1 ms). FF1 multiplies the Velocity
    Trajectory in its register unit (0.229 rev/min) and FF2 the profile acceleration in
    Profile Acceleration units: ROBOTIS does not publish these scalings (the "β" of the
    e-manual), so the FF mapping is this project's assumption, to identify on hardware.
    """
    per_pwm = spec.stall_torque / PWM_FULL_SCALE
    return ServoGains(
        kp=per_pwm * settings.p_gain / settings.kp_divisor * TICKS_PER_RAD,
        ki=per_pwm * settings.i_gain / 65536.0 * TICKS_PER_RAD / CONTROL_PERIOD,
        kd=per_pwm * settings.d_gain / 16.0 * TICKS_PER_RAD * CONTROL_PERIOD,
        kff1=per_pwm * settings.feedforward_1st_gain / 4.0 / VELOCITY_UNIT,
        kff2=per_pwm * settings.feedforward_2nd_gain / 4.0 / ACCELERATION_UNIT,
        torque_limit=per_pwm * min(settings.pwm_limit, PWM_FULL_SCALE),
    )


def p_gain_for_kp(spec: ServoSpec, kp: float, kp_divisor: float = 128.0) -> float:
    """The (real-valued) Position P gain that gives ``kp`` N·m/rad: inverse of the kp map."""
    return kp * PWM_FULL_SCALE * kp_divisor / (spec.stall_torque * TICKS_PER_RAD)


def feedforward_1st_for_back_emf(spec: ServoSpec) -> float:
    """The FF1 gain whose torque cancels the back-EMF loss along the profile
    (``kff1 = K²/R``): ``4·885 / no_load_speed`` with the speed in 0.229 rev/min units."""
    return 4.0 * PWM_FULL_SCALE * VELOCITY_UNIT / spec.no_load_speed


# --------------------------------------------------------------------------- profile


class Profile:
    """A planned move: piecewise-constant acceleration from ``t0``, then rest at ``goal``.

    ``segments`` is a tuple of ``(t_start, p, v, a)`` (s, ticks, ticks/s, ticks/s²) in
    time order; after ``t_end`` the profile rests at ``goal``. ``kind`` is "step",
    "rectangular", "triangular", "trapezoidal" or "rest" (as the Moving Status item).
    """

    __slots__ = ("t0", "segments", "t_end", "goal", "kind")

    def __init__(self, t0: float, segments: tuple, t_end: float, goal: float, kind: str):
        self.t0, self.segments, self.t_end, self.goal, self.kind = t0, segments, t_end, goal, kind

    def at(self, t: float) -> tuple[float, float, float]:
        """(position ticks, velocity ticks/s, acceleration ticks/s²) at time ``t``."""
        segments = self.segments
        if t >= self.t_end or not segments:
            return self.goal, 0.0, 0.0
        for segment in reversed(segments):  # at most four
            if t >= segment[0]:
                break
        ts, p, v, a = segment
        dt = t - ts
        return p + dt * (v + 0.5 * a * dt), v + a * dt, a


def _sign(x: float) -> float:
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


def plan_profile(t0: float, p0: float, v0: float, goal: float, vmax: float, amax: float) -> Profile:
    """The firmware's position profile from (``p0`` ticks, ``v0`` ticks/s) at ``t0`` to rest
    at ``goal``, with speed limit ``vmax`` ticks/s and acceleration limit ``amax`` ticks/s²
    (``math.inf`` = no limit: ``vmax`` inf is the step, ``amax`` inf the rectangular profile).

    The initial velocity is kept (Velocity Override): moving away from the goal, or too
    fast to stop before it, the profile first brakes to rest, then moves back.
    Otherwise it accelerates (or slows to ``vmax``), cruises, and decelerates to arrive.
    """
    if vmax == _INF:
        return Profile(t0, (), t0, goal, "step")
    if amax == _INF:
        d = goal - p0
        if d == 0.0:
            return Profile(t0, (), t0, goal, "rest")
        return Profile(t0, ((t0, p0, _sign(d) * vmax, 0.0),), t0 + abs(d) / vmax, goal, "rectangular")
    segments = []
    t, p, v = t0, p0, v0
    d = goal - p
    stop = v * abs(v) / (2.0 * amax)  # signed distance to come to rest
    if v != 0.0 and (_sign(v) != _sign(d) or abs(stop) > abs(d)):
        a = -_sign(v) * amax
        segments.append((t, p, v, a))
        t, p, v = t + abs(v) / amax, p + stop, 0.0
        d = goal - p
    if d == 0.0:
        kind = "rest" if not segments else "triangular"
        return Profile(t0, tuple(segments), t, goal, kind)
    s = _sign(d)
    dist, u0 = abs(d), abs(v)
    if u0 > vmax:  # slow down to vmax, cruise, stop
        vc = vmax
        kind = "trapezoidal"
    else:
        vpeak = math.sqrt((2.0 * amax * dist + u0 * u0) / 2.0)
        vc, kind = (vpeak, "triangular") if vpeak <= vmax else (vmax, "trapezoidal")
    t1 = abs(vc - u0) / amax
    d1 = (vc * vc - u0 * u0) / (2.0 * amax) if vc >= u0 else (u0 * u0 - vc * vc) / (2.0 * amax)
    d3 = vc * vc / (2.0 * amax)
    cruise = max(0.0, (dist - d1 - d3) / vc) if kind == "trapezoidal" else 0.0
    if t1 > 0.0:
        segments.append((t, p, s * u0, s * _sign(vc - u0) * amax))
        t, p = t + t1, p + s * d1
    if cruise > 0.0:
        segments.append((t, p, s * vc, 0.0))
        t, p = t + cruise, p + s * vc * cruise
    t3 = vc / amax
    segments.append((t, p, s * vc, -s * amax))
    return Profile(t0, tuple(segments), t + t3, goal, kind)


def profile_limits(settings: ServoSettings, distance_ticks: float) -> tuple[float, float]:
    """(vmax ticks/s, amax ticks/s²) the firmware uses for a move of ``distance_ticks``.

    Velocity-based: PV · 0.229 rev/min and PA · 214.577 rev/min² (0 = unlimited).
    Time-based: the move takes PV ms with PA ms (at most PV/2) to accelerate, i.e. a
    cruise speed of ``distance / (PV − PA)`` and an acceleration of cruise / PA.
    """
    pv, pa = settings.profile_velocity, settings.profile_acceleration
    if pv == 0:
        return _INF, _INF
    if not settings.time_based:
        return pv * _VEL_UNIT_TICKS, (pa * _ACC_UNIT_TICKS if pa else _INF)
    total = pv / 1000.0
    accel = min(pa, pv // 2) / 1000.0
    vmax = max(abs(distance_ticks), 1e-9) / (total - accel)
    return vmax, (vmax / accel if accel > 0.0 else _INF)
