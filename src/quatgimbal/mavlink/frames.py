"""MAVLink's frames and quaternion order at the boundary, by named helpers only.

MAVLink gives attitudes in its own conventions: body frame FRD (x forward, y right, z
down), earth frame NED (x North, y East, z down), quaternions scalar first ``(w, x, y, z)``,
angles positive for roll right, pitch up and yaw right. quatgimbal's are FLU for the base
(x forward, y left, z up), a z-up world, quaternions scalar last ``(x, y, z, w)``, positive
pitch looking down and positive yaw turning left. Both FRD→FLU and NED→NWU (x North, y
West, z up) are the 180° turn about x, so a rotation converts by conjugating with it:
MAVLink ``(w, x, y, z)`` is quatgimbal's ``(x, −y, −z, w)``, angular rates ``(x, y, z)``
are ``(x, −y, −z)``. quatgimbal's "world" for a vehicle is therefore x North, y West, z up.

The *vehicle frame* of the gimbal protocol is the earth frame turned by the vehicle's
heading (not the body frame): roll and pitch stay relative to the horizon.
"""

from __future__ import annotations

import math

import numpy as np

from .. import quaternion as Q
from ..quaternion._plain import heading  # noqa: F401 (the ZYX yaw of an orientation in the z-up world)


def from_mavlink_q(wxyz) -> np.ndarray:
    """A MAVLink quaternion ``(w, x, y, z)`` in FRD/NED → quatgimbal ``(x, y, z, w)`` in FLU/NWU."""
    w, x, y, z = (float(c) for c in wxyz)
    return np.array([x, -y, -z, w])


def to_mavlink_q(xyzw) -> list[float]:
    """A quatgimbal quaternion ``(x, y, z, w)`` in FLU/NWU → MAVLink ``[w, x, y, z]`` in FRD/NED."""
    x, y, z, w = (float(c) for c in xyzw)
    return [w, x, -y, -z]


def from_mavlink_rates(xyz) -> np.ndarray:
    """MAVLink angular rates (x roll right, y pitch up, z yaw right; rad/s) → quatgimbal
    (about x forward, y left, z up; rad/s)."""
    x, y, z = (float(c) for c in xyz)
    return np.array([x, -y, -z])


def to_mavlink_rates(xyz) -> list[float]:
    """quatgimbal angular rates (rad/s, FLU/NWU axes) → MAVLink's (FRD/NED axes)."""
    x, y, z = (float(c) for c in xyz)
    return [x, -y, -z]


def heading_rotation(yaw: float) -> np.ndarray:
    """The turn by ``yaw`` (rad) about the world's z (up) axis."""
    return np.array([0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)])


def to_vehicle_frame(q_world, vehicle_heading: float) -> np.ndarray:
    """An orientation in the world → the same in the vehicle (heading) frame."""
    return Q.multiply(heading_rotation(-vehicle_heading), q_world)


def from_vehicle_frame(q_vehicle, vehicle_heading: float) -> np.ndarray:
    """An orientation in the vehicle (heading) frame → the same in the world."""
    return Q.multiply(heading_rotation(vehicle_heading), q_vehicle)


def finite(values) -> bool:
    """True when every value is a finite number (MAVLink marks "ignore" with NaN)."""
    return all(math.isfinite(float(v)) for v in values)
