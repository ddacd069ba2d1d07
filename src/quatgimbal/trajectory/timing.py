"""1-DOF timing laws: how the arc parameter ``s(t)`` goes from 0 to a distance θ.

A timing law is a recipe; ``law.profile(theta)`` turns it into a :class:`Profile`, the
function ``s(t)`` for that distance (radians of arc, seconds), rest to rest:
``s(0) = 0``, ``s(T) = θ``, ``ṡ(0) = ṡ(T) = 0`` except for :func:`linear`.

* :func:`linear` ``(duration)`` — constant speed θ/T; the speed jumps at both ends (for
  constant-rate scans and comparisons with plain slerp, not for driving servos from rest).
* :func:`min_jerk` ``(duration)`` — the quintic ``θ (10u³ − 15u⁴ + 6u⁵)``, u = t/T: zero
  velocity and acceleration at both ends, peak speed 1.875 θ/T, peak acceleration
  5.7735 θ/T².
* :func:`trapezoid` ``(max_rate, max_accel)`` — time-optimal for those limits: accelerate
  at ``max_accel``, cruise at ``max_rate``, decelerate; a triangle when θ is too short to
  reach ``max_rate``. Duration ``θ/v + v/a`` if ``θ >= v²/a``, else ``2 √(θ/a)``.
* :func:`scurve` ``(max_rate, max_accel, max_jerk)`` — time-optimal jerk-limited (seven
  phases of constant jerk), computed once with Ruckig and then evaluated here in
  closed form.

Every profile is piecewise polynomial, so evaluating it is a table lookup plus Horner's
rule: vectorized over any array of times, with a pure-Python path for one time. Times
outside ``[0, T]`` hold the end position with zero velocity and acceleration (at rest).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from ..errors import MissingDependency

__all__ = ["Profile", "TimingLaw", "linear", "min_jerk", "trapezoid", "scurve"]

#: phases of a Ruckig profile shorter than this (s) are rounding artefacts and dropped
MIN_PHASE = 1e-12


class Profile:
    """A piecewise polynomial ``s(t)`` on ``[0, duration]``, at rest at its end values outside.

    ``breaks`` (m+1,) are the piece boundaries (``breaks[0] == 0``), ``coefficients``
    (m, k) the ascending-power coefficients of each piece in the local time
    ``t − breaks[i]``. Units: whatever ``s`` measures (rad here) and seconds.
    """

    __slots__ = ("breaks", "coefficients", "duration", "_t0", "_t1", "_columns", "_breaks_py",
                 "_c_py", "_d1_py", "_d2_py", "_s_end")

    def __init__(self, breaks, coefficients, end_value: float | None = None):
        breaks = np.asarray(breaks, dtype=float)
        c = np.asarray(coefficients, dtype=float)
        if breaks.ndim != 1 or c.ndim != 2 or len(breaks) != len(c) + 1 or len(c) == 0:
            raise ValueError(f"Profile: need m+1 breaks for m coefficient rows, got {breaks.shape} "
                             f"and {c.shape}")
        if np.any(np.diff(breaks) < 0.0):
            raise ValueError(f"Profile: breaks must not decrease, got {breaks.tolist()}")
        self.breaks, self.coefficients = breaks, c
        self.duration = float(breaks[-1] - breaks[0])
        self._t0, self._t1 = float(breaks[0]), float(breaks[-1])
        # Coefficient columns of s, ṡ, s̈, s⃛ (contiguous, one array per power) for np.take.
        self._columns = []
        rows = c
        for _ in range(4):
            self._columns.append(np.ascontiguousarray(rows.T))
            degree = rows.shape[1] - 1
            rows = rows[:, 1:] * np.arange(1, degree + 1) if degree else np.zeros((len(rows), 1))
        # Plain-float copies for the one-time path: inner breaks (bisect gives the piece
        # index directly) and the coefficient rows of s, ṡ and s̈.
        self._breaks_py = breaks[1:-1].tolist()
        self._c_py = c.tolist()
        self._d1_py = [[k * row[k] for k in range(1, len(row))] or [0.0] for row in self._c_py]
        self._d2_py = [[k * row[k] for k in range(1, len(row))] or [0.0] for row in self._d1_py]
        # s at and after the end: exactly the target distance when the builder knows it
        self._s_end = _horner_py(self._c_py[-1], self._t1 - float(breaks[-2])) if end_value is None \
            else float(end_value)

    # ------------------------------------------------------------------ evaluation

    def _locate(self, t: np.ndarray):
        """Piece index and local time of each (flat) time, clamped to [t0, t1]."""
        tc = np.clip(t, self._t0, self._t1)
        if len(self._c_py) == 1:
            return None, tc - self._t0
        i = np.searchsorted(self.breaks[1:-1], tc, side="right")
        return i, tc - np.take(self.breaks, i)

    def _derivatives(self, t: np.ndarray, orders: int):
        """[s, ṡ, s̈, ...][:orders] at flat times ``t`` (inside values; the caller masks outside)."""
        i, u = self._locate(t)
        return [_horner(self._columns[order], i, u) for order in range(orders)]

    def __call__(self, t):
        """``(s, ṡ, s̈)`` at times ``t`` (any shape; arrays of the same shape)."""
        t = np.asarray(t, dtype=float)
        shape, t = t.shape, t.reshape(-1)
        s, v, a = self._derivatives(t, 3)
        s[t >= self._t1] = self._s_end
        outside = (t < self._t0) | (t > self._t1)
        if outside.any():
            v[outside] = 0.0
            a[outside] = 0.0
        return s.reshape(shape), v.reshape(shape), a.reshape(shape)

    def jerk(self, t) -> np.ndarray:
        """``s⃛`` at times ``t`` (zero outside [0, T])."""
        t = np.asarray(t, dtype=float)
        shape, t = t.shape, t.reshape(-1)
        jerk = self._derivatives(t, 4)[3]
        inside = (t >= self._t0) & (t <= self._t1)
        return np.where(inside, jerk, 0.0).reshape(shape)

    def scalar(self, t: float) -> tuple[float, float, float]:
        """``(s, ṡ, s̈)`` at one time ``t`` (a Python float), in pure Python."""
        if t < self._t0:
            return _horner_py(self._c_py[0], 0.0), 0.0, 0.0
        if t > self._t1:
            return self._s_end, 0.0, 0.0
        i = bisect.bisect_right(self._breaks_py, t)
        u = t - (self._t0 if i == 0 else self._breaks_py[i - 1])
        s = self._s_end if t == self._t1 else _horner_py(self._c_py[i], u)
        return s, _horner_py(self._d1_py[i], u), _horner_py(self._d2_py[i], u)

    @property
    def end(self) -> tuple[float, float, float]:
        """``(s, ṡ, s̈)`` at the end time (velocity and acceleration as the limits from inside)."""
        u = self._t1 - float(self.breaks[-2])
        return self._s_end, _horner_py(self._d1_py[-1], u), _horner_py(self._d2_py[-1], u)


def _horner(cols: np.ndarray, i, u: np.ndarray) -> np.ndarray:
    """Σ_k cols[k, i] u^k per sample (``i`` None: piece 0), by Horner's rule.

    ``cols`` holds one contiguous array per power: gathering a column at a time with
    ``np.take`` is several times faster than fancy-indexing whole rows.
    """
    degree = cols.shape[0] - 1
    if i is None:
        acc = np.full_like(u, cols[degree, 0])
        for k in range(degree - 1, -1, -1):
            acc *= u
            acc += cols[k, 0]
        return acc
    acc = np.take(cols[degree], i)
    for k in range(degree - 1, -1, -1):
        acc *= u
        acc += np.take(cols[k], i)
    return acc


def _horner_py(row, u):
    out = row[-1]
    for k in range(len(row) - 2, -1, -1):
        out = out * u + row[k]
    return out


def constant_jerk_profile(durations, p0, v0, a0, jerks) -> Profile:
    """A profile of consecutive constant-jerk phases from the state (p0, v0, a0).

    ``durations`` and ``jerks`` (one per phase); phases shorter than ``MIN_PHASE`` (Ruckig
    reports rounding-size ones) are dropped. The state at each phase start is integrated
    here (closed form), not taken from outside.
    """
    breaks, rows = [0.0], []
    p, v, a = float(p0), float(v0), float(a0)
    for dt, j in zip(durations, jerks):
        if dt <= MIN_PHASE:
            continue
        rows.append((p, v, a / 2.0, j / 6.0))
        p, v, a = (p + dt * (v + dt * (a / 2.0 + dt * j / 6.0)), v + dt * (a + dt * j / 2.0), a + dt * j)
        breaks.append(breaks[-1] + dt)
    if not rows:
        rows.append((p, v, a / 2.0, 0.0))
        breaks.append(0.0)
    return Profile(breaks, rows)


# ------------------------------------------------------------------------ timing laws


@dataclass(frozen=True)
class TimingLaw:
    """A timing-law recipe; ``profile(theta)`` gives the rest-to-rest profile for distance θ (rad).

    ``kind`` is "linear", "min_jerk", "trapezoid" or "scurve"; ``duration`` (s) for the
    first two, the limits (rad/s, rad/s², rad/s³) for the last two.
    """

    kind: str
    duration: float | None = None
    max_rate: float | None = None
    max_accel: float | None = None
    max_jerk: float | None = None

    def profile(self, theta: float) -> Profile:
        theta = float(theta)
        if not (theta >= 0.0 and math.isfinite(theta)):
            raise ValueError(f"{self.kind}: distance must be finite and >= 0, got {theta!r}")
        return _BUILDERS[self.kind](self, theta)

    def with_duration(self, duration: float) -> "TimingLaw":
        """The same kind of law with a new duration (duration-based laws only)."""
        if self.kind not in ("linear", "min_jerk"):
            raise ValueError(f"{self.kind} timing is set by its limits, not by a duration")
        return _duration_law(self.kind, duration)


def _check_positive(name: str, value) -> float:
    value = float(value)
    if not (value > 0.0 and math.isfinite(value)):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return value


def _duration_law(kind: str, duration) -> TimingLaw:
    duration = float(duration)
    if not (duration >= 0.0 and math.isfinite(duration)):
        raise ValueError(f"{kind}: duration must be finite and >= 0 s, got {duration!r}")
    return TimingLaw(kind, duration=duration)


def linear(duration: float) -> TimingLaw:
    """Constant speed over ``duration`` seconds (velocity steps at the ends)."""
    return _duration_law("linear", duration)


def min_jerk(duration: float) -> TimingLaw:
    """Quintic minimum-jerk law over ``duration`` seconds (rest to rest, zero end accelerations)."""
    return _duration_law("min_jerk", duration)


#: peak speed of the minimum-jerk profile over its mean speed: max of 30u²(1-u)² = 15/8
MIN_JERK_PEAK_RATIO = 15.0 / 8.0


def min_jerk_duration(distance: float, peak_rate: float) -> float:
    """The duration (s) of a minimum-jerk move over ``distance`` (rad) whose peak speed is
    ``peak_rate`` (rad/s); 0 for a rate of 0 or less (no limit: an instant move)."""
    return abs(distance) * MIN_JERK_PEAK_RATIO / peak_rate if peak_rate > 0.0 else 0.0


def trapezoid(max_rate: float, max_accel: float) -> TimingLaw:
    """Time-optimal law for |ṡ| <= ``max_rate`` (rad/s) and |s̈| <= ``max_accel`` (rad/s²)."""
    return TimingLaw("trapezoid", max_rate=_check_positive("max_rate", max_rate),
                     max_accel=_check_positive("max_accel", max_accel))


def scurve(max_rate: float, max_accel: float, max_jerk: float) -> TimingLaw:
    """Time-optimal jerk-limited law (rad/s, rad/s², rad/s³), computed with Ruckig."""
    return TimingLaw("scurve", max_rate=_check_positive("max_rate", max_rate),
                     max_accel=_check_positive("max_accel", max_accel),
                     max_jerk=_check_positive("max_jerk", max_jerk))


def _hold(theta: float, duration: float) -> Profile:
    return Profile([0.0, duration], [[theta, 0.0]], end_value=theta)


def _linear(law: TimingLaw, theta: float) -> Profile:
    T = law.duration
    if T == 0.0:
        if theta != 0.0:
            raise ValueError(f"linear: cannot cover {theta:.6g} rad in zero time; give a positive duration")
        return _hold(0.0, 0.0)
    return Profile([0.0, T], [[0.0, theta / T]], end_value=theta)


def _min_jerk(law: TimingLaw, theta: float) -> Profile:
    T = law.duration
    if T == 0.0:
        if theta != 0.0:
            raise ValueError(f"min_jerk: cannot cover {theta:.6g} rad in zero time; give a positive duration")
        return _hold(0.0, 0.0)
    return Profile([0.0, T], [[0.0, 0.0, 0.0, 10.0 * theta / T**3, -15.0 * theta / T**4, 6.0 * theta / T**5]],
                   end_value=theta)


def _trapezoid(law: TimingLaw, theta: float) -> Profile:
    v, a = law.max_rate, law.max_accel
    if theta == 0.0:
        return _hold(0.0, 0.0)
    if theta >= v * v / a:
        ta, tc = v / a, theta / v - v / a
    else:
        ta, tc = math.sqrt(theta / a), 0.0
    vp = a * ta
    pa = 0.5 * a * ta * ta
    breaks = [0.0, ta, ta + tc, 2.0 * ta + tc]
    rows = [[0.0, 0.0, 0.5 * a], [pa, vp, 0.0], [pa + vp * tc, vp, -0.5 * a]]
    if tc == 0.0:
        breaks, rows = [0.0, ta, 2.0 * ta], [rows[0], rows[2]]
    return Profile(breaks, rows, end_value=theta)


def _scurve(law: TimingLaw, theta: float) -> Profile:
    if theta == 0.0:
        return _hold(0.0, 0.0)
    return ruckig_profiles([0.0], [0.0], [0.0], [theta], [law.max_rate], [law.max_accel], [law.max_jerk])[0]


_BUILDERS = {"linear": _linear, "min_jerk": _min_jerk, "trapezoid": _trapezoid, "scurve": _scurve}


# ---------------------------------------------------------------------------- Ruckig


def ruckig_profiles(p0, v0, a0, target, max_rate, max_accel, max_jerk) -> list[Profile]:
    """Time-synchronized time-optimal profiles from (p0, v0, a0) to rest at ``target``.

    One :class:`Profile` per degree of freedom (lists of equal length; units are the
    caller's, e.g. rad, rad/s, rad/s², rad/s³). ``max_jerk`` may be ``inf`` for an
    acceleration-limited (second-order) profile. Ruckig computes the phases once; its
    pre-trajectory "brake" phases (when the initial state exceeds a limit) are included.
    """
    try:
        from ruckig import InputParameter, Result, Ruckig, Trajectory
    except ImportError:  # pragma: no cover - ruckig is a core dependency
        raise MissingDependency("the scurve timing law and retarget() need Ruckig: pip install ruckig") from None
    n = len(p0)
    inp = InputParameter(n)
    inp.current_position, inp.current_velocity, inp.current_acceleration = list(p0), list(v0), list(a0)
    inp.target_position, inp.target_velocity, inp.target_acceleration = list(target), [0.0] * n, [0.0] * n
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = list(max_rate), list(max_accel), list(max_jerk)
    trajectory = Trajectory(n)
    result = Ruckig(n).calculate(inp, trajectory)
    if result not in (Result.Working, Result.Finished):
        raise ValueError(f"Ruckig could not compute a profile ({result}) from {list(p0)} to {list(target)} "
                         f"with limits {list(max_rate)}, {list(max_accel)}, {list(max_jerk)}")
    profiles = []
    for dof, pr in enumerate(trajectory.profiles[0]):
        if pr.accel.duration > 0.0:
            raise ValueError("Ruckig returned a post-profile for a target at rest; this is a bug")
        brake_t = [t for t in pr.brake.t] if pr.brake.duration > 0.0 else []
        brake_j = [j for j in pr.brake.j] if pr.brake.duration > 0.0 else []
        durations = brake_t + list(pr.t)
        if math.isinf(max_jerk[dof]):
            # Second-order profile: constant acceleration per phase, stored in a[k].
            accels = list(pr.brake.a)[:len(brake_t)] + list(pr.a[:7])
            profiles.append(_constant_accel_profile(durations, p0[dof], v0[dof], accels))
        else:
            profiles.append(constant_jerk_profile(durations, p0[dof], v0[dof], a0[dof], brake_j + list(pr.j)))
    # Integrating in closed form accumulates ~1e-16 relative error; end exactly on target.
    exact = []
    for prof, goal in zip(profiles, target):
        c = prof.coefficients.copy()
        c[-1, 0] += goal - prof.end[0]  # end[0] is the polynomial's value: no end_value given
        exact.append(Profile(prof.breaks, c, end_value=goal))
    return exact


def _constant_accel_profile(durations, p0, v0, accels) -> Profile:
    breaks, rows = [0.0], []
    p, v = float(p0), float(v0)
    for dt, a in zip(durations, accels):
        if dt <= MIN_PHASE:
            continue
        rows.append((p, v, a / 2.0))
        p, v = p + dt * (v + dt * a / 2.0), v + dt * a
        breaks.append(breaks[-1] + dt)
    if not rows:
        rows.append((p, v, 0.0))
        breaks.append(0.0)
    return Profile(breaks, rows)
