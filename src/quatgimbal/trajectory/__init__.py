"""Orientation trajectories for the gimbal: timing laws, moves, waypoint paths,
retargeting, joint-space time scaling and trajectory files.

Every trajectory has ``duration`` (s) and ``at(t) -> (q, omega, alpha)``: orientation
(..., 4) scalar last (x, y, z, w), angular velocity and acceleration (..., 3) in the BASE
frame (rad/s, rad/s²), vectorized over an array of times (one number takes a pure-Python
fast path), plus ``sample(rate_hz) -> (t, q, omega, alpha)``. Outside [0, duration] the
end orientation is held at rest (ω = α = 0).

* timing laws on the arc angle: :func:`linear`, :func:`min_jerk`, :func:`trapezoid`,
  :func:`scurve` (module :mod:`.timing`);
* :class:`Move` — rest-to-rest along the slerp great arc;
* :class:`Waypoints` — a C2 spline through waypoints, or stop-at-each-waypoint moves;
* :func:`retarget` — continue smoothly from a moving orientation to a new target;
* :class:`Sequence` — trajectories one after another (continuity checked);
* :func:`joint_trajectory` — joint commands for a chain, slowed down locally where a joint
  limit needs it (:class:`JointTrajectory`, :class:`TimeScaling`);
* :class:`SampledOrientation` — piecewise slerp through samples (a log at the control
  rate); :func:`sampled_joint_trajectory` — joint samples played as given (module
  :mod:`.sampled`);
* :func:`parse_trajectory` — trajectory files (``configs/trajectories/``) from their parsed
  tables; :func:`quatgimbal.config.load_trajectory` reads one.

Importing this package imports numpy only; Ruckig is loaded when an s-curve or a
retarget is computed.
"""

from .base import Trajectory
from .files import parse_trajectory
from .joint import JerkStep, JointTrajectory, SlowRegion, TimeScaling, joint_trajectory
from .move import Move
from .retarget import Retarget, retarget
from .sampled import SampledOrientation, sampled_joint_trajectory
from .sequence import Sequence
from .spline import Waypoints
from .timing import (MIN_JERK_PEAK_RATIO, Profile, TimingLaw, linear, min_jerk, min_jerk_duration, scurve,
                     trapezoid)

__all__ = [
    "Trajectory", "Profile", "TimingLaw", "linear", "min_jerk", "min_jerk_duration", "MIN_JERK_PEAK_RATIO",
    "trapezoid", "scurve", "Move",
    "Waypoints", "Sequence", "Retarget", "retarget", "JointTrajectory", "TimeScaling", "SlowRegion", "JerkStep",
    "joint_trajectory", "parse_trajectory", "SampledOrientation", "sampled_joint_trajectory",
]
