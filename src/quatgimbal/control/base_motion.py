"""Motions of the simulator's base (the vehicle): scripted per-axis waveforms, or a log.

A base motion has ``at(elapsed) -> (q, omega)``: the base attitude in the world
(x, y, z, w) and its angular velocity in the BASE frame (rad/s, as a gyro on the base
reads), what ``SimGimbal.set_base_orientation`` takes.

:class:`ScriptedBaseMotion` sums waveforms per ZYX angle of the base (yaw about z up,
pitch about y, roll about x): ``step`` (to ``amplitude`` at ``start_s``, smoothed over
``rise_s`` by a min-jerk ramp so the stiff base hinges can follow), ``sine``
(``amplitude · sin(2π f (t − start))``) and ``chirp`` (a sine whose frequency sweeps
linearly from f0 to f1 over ``duration_s``). Each waveform is zero before ``start_s`` and
(with ``duration_s``) after its end (a step then holds).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


from .. import quaternion as quat
from .fastmath import qconj, qrot
from .modes.base import from_zyx, zyx_omega

AXES = ("yaw", "pitch", "roll")
KINDS = ("step", "sine", "chirp")


@dataclass(frozen=True)
class Waveform:
    """One term of a scripted base motion (angles rad, frequencies Hz, times s)."""

    axis: str
    kind: str
    amplitude: float
    freq: tuple[float, float] = (0.0, 0.0)
    start: float = 0.0
    duration: float | None = None
    rise: float = 0.1

    def at(self, t: float) -> tuple[float, float]:
        """(angle rad, rate rad/s) at ``t`` s."""
        s = t - self.start
        if s < 0.0:
            return 0.0, 0.0
        if self.kind == "step":
            if self.rise <= 0.0 or s >= self.rise:
                return self.amplitude, 0.0
            u = s / self.rise
            return (self.amplitude * u ** 3 * (10 - 15 * u + 6 * u * u),
                    self.amplitude * 30 * u * u * (1 - u) ** 2 / self.rise)
        if self.duration is not None and s > self.duration:
            return 0.0, 0.0
        if self.kind == "sine":
            w = 2.0 * math.pi * self.freq[0]
            return self.amplitude * math.sin(w * s), self.amplitude * w * math.cos(w * s)
        f0, f1 = self.freq
        span = self.duration if self.duration else 1.0
        k = (f1 - f0) / span
        phase = 2.0 * math.pi * (f0 * s + 0.5 * k * s * s)
        return self.amplitude * math.sin(phase), self.amplitude * math.cos(phase) * 2.0 * math.pi * (f0 + k * s)


class ScriptedBaseMotion:
    """The sum of ``waveforms`` per ZYX angle of the base."""

    def __init__(self, waveforms):
        self.waveforms = tuple(waveforms)
        index = {axis: i for i, axis in enumerate(AXES)}
        self._terms = tuple((index[w.axis], w.at) for w in self.waveforms)  # (angle index, waveform)

    def angles(self, t: float):
        """(yaw, pitch, roll) and their rates (rad, rad/s) at ``t``."""
        angles, rates = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
        for i, at in self._terms:
            a, r = at(t)
            angles[i] += a
            rates[i] += r
        return angles, rates

    def at(self, t: float):
        (yaw, pitch, roll), rates = self.angles(t)
        q = from_zyx(yaw, pitch, roll)
        return q, qrot(qconj(q), zyx_omega(yaw, pitch, rates))

    def describe(self) -> list[dict]:
        return [{"axis": w.axis, "kind": w.kind, "amplitude_deg": math.degrees(w.amplitude),
                 "freq_hz": list(w.freq) if w.kind == "chirp" else w.freq[0], "start_s": w.start,
                 "duration_s": w.duration} for w in self.waveforms]


class PathBaseMotion:
    """The base along an orientation trajectory (a log's smooth replay path: ``at(t) ->
    (q, omega_world, alpha)``), after a smooth turn of ``lead_in`` s from rest (identity)
    to its first attitude; ``elapsed`` = ``lead_in`` is the path's t = 0."""

    def __init__(self, path, lead_in: float):
        from ..trajectory import Move, min_jerk

        self.path, self.lead_in = path, float(lead_in)
        self._approach = Move(quat.identity(), path.at(0.0)[0], min_jerk(max(self.lead_in, 1e-6)))
        self.duration = self.lead_in + path.duration

    def at(self, elapsed: float):
        t = elapsed - self.lead_in
        q, w, _ = self._approach.at(elapsed) if t < 0.0 else self.path.at(t)
        return q, quat.rotate(quat.conjugate(q), w)


def lead_in_for(path, approach_rate: float, shortest: float = 0.5) -> float:
    """s: the smooth start of a logged base motion (its first attitude reached from rest
    at about ``approach_rate`` rad/s)."""
    angle = float(quat.angle_between(quat.identity(), path.at(0.0)[0]))
    return max(shortest, angle * 15.0 / 8.0 / approach_rate)


