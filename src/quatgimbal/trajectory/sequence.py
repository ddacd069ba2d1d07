"""Trajectories played one after another."""

from __future__ import annotations

import bisect
import math

import numpy as np

from .. import quaternion as quat
from .base import Trajectory

__all__ = ["Sequence"]

#: Largest orientation gap (rad) and angular-velocity jump (rad/s) accepted at a joint.
JOIN_ANGLE_TOL = 1e-9
JOIN_RATE_TOL = 1e-8


class Sequence(Trajectory):
    """Concatenate trajectories in time: segment k runs from ``starts[k]`` for its duration.

    Each segment must start where the previous one ends, in orientation (within
    ``JOIN_ANGLE_TOL`` rad) and angular velocity (within ``JOIN_RATE_TOL`` rad/s);
    otherwise a ``ValueError`` names the segment and the size of the gap. The angular
    acceleration may step at a joint (e.g. from a trapezoid's braking phase to rest).
    Quaternion signs are aligned so the output is continuous as a 4-vector, not only as a
    rotation. At a joint time the later segment is used.

    ``segments``, ``starts`` (s), ``duration``; ``name``, ``description`` and ``path``
    are set by :func:`quatgimbal.config.load_trajectory` (empty / None otherwise).
    """

    name: str = ""
    description: str = ""
    path = None

    def __init__(self, segments):
        segments = list(segments)
        if not segments or not all(isinstance(s, Trajectory) for s in segments):
            raise ValueError("Sequence: expected a non-empty list of trajectories")
        signs = [1.0]
        for k in range(1, len(segments)):
            q_end, w_end, _ = segments[k - 1].end
            q_start, w_start, _ = segments[k].start
            gap = float(quat.angle_between(q_end, q_start))
            if gap > JOIN_ANGLE_TOL:
                raise ValueError(f"Sequence: segment {k} starts {math.degrees(gap):.6g} deg away from where "
                                 f"segment {k - 1} ends; start each segment at the previous end")
            jump = float(np.linalg.norm(w_end - w_start))
            if jump > JOIN_RATE_TOL:
                raise ValueError(f"Sequence: the angular velocity jumps by {math.degrees(jump):.6g} deg/s from "
                                 f"segment {k - 1} to segment {k}; join segments at equal velocity (e.g. at rest)")
            same_side = float(np.dot(signs[-1] * q_end, q_start)) >= 0.0
            signs.append(1.0 if same_side else -1.0)
        self.segments = segments
        self.starts = np.concatenate(([0.0], np.cumsum([s.duration for s in segments])))[:-1]
        self.duration = float(sum(s.duration for s in segments))
        self._signs = signs
        self._inner_starts = self.starts[1:].tolist()

    def _at_array(self, t):
        k = np.searchsorted(self.starts[1:], t, side="right")
        q, w, a = np.empty((len(t), 4)), np.empty((len(t), 3)), np.empty((len(t), 3))
        last = len(self.segments) - 1
        for index in np.unique(k):
            sel = k == index
            seg_t = t[sel] - self.starts[index]
            if index < last:  # interior segments never hold: clamp rounding past their end
                seg_t = np.minimum(seg_t, self.segments[index].duration)
            q[sel], w[sel], a[sel] = self.segments[index]._at_array(seg_t)
            if self._signs[index] < 0.0:
                q[sel] *= -1.0
        return q, w, a

    def _at_scalar(self, t):
        k = bisect.bisect_right(self._inner_starts, t)
        local = t - (0.0 if k == 0 else self._inner_starts[k - 1])
        if k < len(self.segments) - 1:
            local = min(local, self.segments[k].duration)
        q, w, a = self.segments[k]._at_scalar(local)
        return (-q if self._signs[k] < 0.0 else q), w, a

    def __repr__(self) -> str:
        return f"Sequence({len(self.segments)} segments, {self.duration:.4f} s)"
