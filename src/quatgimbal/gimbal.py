"""The one interface both backends implement (the factory is :mod:`quatgimbal.backends`).

A backend owns the clock: ``now()`` is the gimbal's time in seconds (wall time on real
servos, simulated time in MuJoCo) and ``wait_until(t)`` blocks until then (in simulation it
steps the physics to ``t``, as fast as possible or paced for a viewer). So the same control
loop runs in real time on hardware and faster than real time in simulation.

Joint order is the config's order, outer to inner; angles in radians, rates in rad/s.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
import numpy as np

from .errors import BackendError


@dataclass(frozen=True)
class JointState:
    """One reading of every joint, taken at gimbal time ``t`` (s).

    ``positions`` (rad) and ``velocities`` (rad/s) have one entry per joint. ``effort`` is
    the joint torque in N·m (sim) or the servo current / load as the servo reports it,
    ``temperature`` in °C (NaN where unknown), ``status`` one short string per joint
    ("ok", "overload", ...). ``truth_q`` is the payload orientation (x, y, z, w) from the
    simulator's sensor, or None on real hardware.
    """

    t: float
    positions: np.ndarray
    velocities: np.ndarray
    effort: np.ndarray
    temperature: np.ndarray
    status: tuple[str, ...]
    truth_q: np.ndarray | None = None
    extra: dict = field(default_factory=dict)


@dataclass(frozen=True)
class BaseImu:
    """The base's IMU at time ``t`` (s): orientation ``q`` (x, y, z, w, base in world),
    ``gyro`` (rad/s, base frame) and ``accel`` (m/s², specific force, base frame)."""

    t: float
    q: np.ndarray
    gyro: np.ndarray
    accel: np.ndarray


class Gimbal(ABC):
    """A gimbal the control loop can drive: simulated or real, the loop cannot tell.

    Every method a caller uses is declared here. Capabilities that only some backends have
    come with a default that says so: ``has_truth`` (the simulator knows the payload's true
    orientation), ``base_imu()`` (None: no base attitude is known), ``set_base_orientation``
    (only a simulated base can be moved), ``hold_healthy()`` (after a fault: hold what still
    works; by default everything holds).
    """

    joint_names: tuple[str, ...]
    limits: np.ndarray  # shape (n, 2): min, max in rad
    #: True when ``read().truth_q`` carries the payload's true orientation (simulator)
    has_truth: bool = False

    @property
    def wall_clock(self) -> bool:
        """True when the gimbal's time runs on by itself (real servos; a simulator paced to
        real time): whatever the loop spends between two ticks the servos spend holding
        their last goal. False for a simulator that waits for the loop."""
        return True

    @abstractmethod
    def read(self) -> JointState:
        """Measure every joint now."""

    @abstractmethod
    def command(self, positions, velocities=None) -> None:
        """Set goal positions (rad); optional velocities (rad/s) feed forward where supported.

        Positions outside the joint limits raise ``ReachabilityError``: the backend never
        clamps on its own.
        """

    @abstractmethod
    def torque(self, on: bool) -> None:
        """Switch every servo's torque on or off."""

    @abstractmethod
    def now(self) -> float:
        """The gimbal's clock in seconds."""

    @abstractmethod
    def wait_until(self, t: float) -> None:
        """Return when ``now() >= t`` (steps the physics in simulation)."""

    @abstractmethod
    def close(self) -> None:
        """Apply the config's exit torque policy and release the backend. Idempotent."""

    def __enter__(self) -> "Gimbal":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def base_imu(self) -> BaseImu | None:
        """The base attitude and rates where the backend knows them (the simulator's base
        IMU); None on bare servos, which know only their joints."""
        return None

    def set_base_orientation(self, q, omega=None) -> None:
        """Move the base (vehicle) to ``q`` (x, y, z, w, base in world) turning at ``omega``
        (rad/s, base frame). Only a simulated base can be moved."""
        raise BackendError(f"{type(self).__name__}: this backend cannot move its base; base motion needs the "
                           f"simulator (a config with backend.kind = 'sim')")

    def bus_health(self) -> dict | None:
        """Per-servo bus counters (transactions, retries, timeouts, CRC errors, worst reply
        latency) where there is a bus; None for the simulator. A record keeps it."""
        return None

    def hold_healthy(self) -> list[str]:
        """After a fault: keep the servos that still work holding, release the faulted ones.
        Returns the joints that hold. A backend that cannot tell them apart holds all."""
        self.command(self.read().positions)
        return list(self.joint_names)
