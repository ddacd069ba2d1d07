"""The autopilot's attitude (AUTOPILOT_STATE_FOR_GIMBAL_DEVICE) as the gimbal's base attitude.

:class:`VehicleAttitudeSource` is what the controller asks every tick for the base
attitude ``(q, gyro)``: the autopilot's when a fresh one arrived, else the backend's own
(the simulator's base IMU), else a level, North-facing base (identity; bare servos before
the autopilot speaks: world-frame holds are then relative to the base). The autopilot
sends only a yaw rate, so the base's angular velocity is estimated from successive
attitudes (it feeds the controller's rate feed-forward).

In simulation, :meth:`at` also serves as the controller's ``base_motion``: the simulated
base then plays the vehicle the autopilot flies, so the simulator's base and the attitude
the device receives agree by construction.
"""

from __future__ import annotations

import math
import time

import numpy as np

from .. import quaternion as Q
from .session import ATTITUDE_TIMEOUT_S

IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])
ZERO3 = np.zeros(3)
MAX_EXTRAPOLATION_S = 0.2  # the simulated base is carried on at the last rate at most this long


class VehicleAttitudeSource:
    """Latest vehicle attitude, its angular velocity, and which source the controller used.

    ``backend_imu``: the backend's ``base_imu`` (or None). ``clock``: wall time in s
    (the autopilot's messages arrive in wall time; a paced simulation keeps up with it).
    """

    def __init__(self, backend_imu=None, clock=time.monotonic):
        self.backend_imu = backend_imu
        self.clock = clock
        self.q = None          # x, y, z, w: vehicle in the world
        self.t = -math.inf     # arrival (clock s)
        self.omega_world = ZERO3.copy()  # rad/s, world axes
        self.source = "none"   # "autopilot" | "backend" | "level" (what the last tick used)

    def update(self, q, t: float, yaw_rate: float = math.nan) -> None:
        """A new autopilot attitude ``q`` (x, y, z, w) that arrived at ``t`` (clock s);
        ``yaw_rate``: the autopilot's world z rate (rad/s, + left) or NaN."""
        q = Q.normalize(np.asarray(q, dtype=float))
        if self.q is not None and 1e-3 < t - self.t < ATTITUDE_TIMEOUT_S:
            step = Q.multiply(q, Q.conjugate(self.q))
            omega = Q.to_rotvec(Q.canonical(step)) / (t - self.t)
            self.omega_world = 0.5 * self.omega_world + 0.5 * omega
        if math.isfinite(yaw_rate):
            self.omega_world[2] = yaw_rate
        self.q, self.t = q, t

    def fresh(self, now: float | None = None) -> bool:
        now = self.clock() if now is None else now
        return self.q is not None and now - self.t <= ATTITUDE_TIMEOUT_S

    def __call__(self):
        """``(q, gyro)``: the base in the world and its rate (rad/s, base frame)."""
        now = self.clock()
        if self.fresh(now):
            self.source = "autopilot"
            q = self._extrapolated(now)
            return q, Q.rotate(Q.conjugate(q), self.omega_world)
        if self.backend_imu is not None:
            imu = self.backend_imu()
            if imu is not None:
                self.source = "backend"
                return imu.q, imu.gyro
        self.source = "level"
        return IDENTITY.copy(), ZERO3.copy()

    def _extrapolated(self, now: float) -> np.ndarray:
        dt = min(max(now - self.t, 0.0), MAX_EXTRAPOLATION_S)
        return Q.normalize(Q.multiply(Q.from_rotvec(self.omega_world * dt), self.q))

    def at(self, elapsed: float):
        """The controller's ``base_motion`` for a simulated base that follows the autopilot:
        ``(q, omega)`` now (omega in the base frame); holds still until an attitude arrives."""
        q, gyro = self()
        if self.source != "autopilot":
            return (self.q if self.q is not None else IDENTITY.copy()), ZERO3.copy()
        return q, gyro
