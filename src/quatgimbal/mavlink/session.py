"""The device side of Gimbal Protocol v2 as a state machine, without sockets or servos.

:class:`Session` takes decoded MAVLink messages (pymavlink message objects, read only by
attribute) with the time they arrived and answers with :class:`Reply` tuples for the link
to send; it keeps what the device knows: its system id (adopted from the autopilot unless
fixed), the manager, the latest target, the vehicle's attitude and the status rate.
:func:`attitude_status` builds the status message from a measured camera orientation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .. import quaternion as Q
from .enums import (ESTIMATOR_ATTITUDE, MAV_AUTOPILOT_INVALID, MAV_CMD_REQUEST_MESSAGE,
                    MAV_CMD_SET_MESSAGE_INTERVAL, MAV_TYPE_GCS, MAV_TYPE_GIMBAL, MavResult, MessageId)
from .frames import finite, from_mavlink_q, heading, to_mavlink_q, to_mavlink_rates, to_vehicle_frame
from .target import ProtocolError, Target, addressed_to, parse_set_attitude, status_flags

DEFAULT_STATUS_RATE_HZ = 10.0
MANAGER_TIMEOUT_S = 3.0    # no manager heard for this long → NO_MANAGER
ATTITUDE_TIMEOUT_S = 1.0   # an autopilot attitude older than this is not used
RATE_TIMEOUT_S = 1.0       # rate commands older than this stop the motion


@dataclass(frozen=True)
class Reply:
    """Something to send: ``kind`` "ack" (command, result, target system, target component),
    "information", "status" or "heartbeat"."""

    kind: str
    args: tuple = ()


@dataclass(frozen=True)
class VehicleAttitude:
    """The autopilot's attitude at arrival time ``t`` (s): ``q`` (x, y, z, w) of the vehicle
    in the world (x North, y West, z up), ``yaw_rate`` (rad/s, quatgimbal sign) or NaN."""

    t: float
    q: np.ndarray
    yaw_rate: float


@dataclass
class Session:
    """What the device knows, updated by :meth:`handle`.

    ``system_id``: the id it sends with; unless ``fixed_system_id``, it adopts the system
    id of the first autopilot heartbeat. ``events`` collects one-line notes (manager found,
    system id adopted, rejected message) for the caller to print or record.
    """

    component_id: int
    system_id: int = 1
    fixed_system_id: bool = False
    status_interval: float | None = 1.0 / DEFAULT_STATUS_RATE_HZ
    adopted: bool = False
    manager: tuple[int, int] | None = None
    manager_t: float = -math.inf
    target: Target | None = None
    target_t: float = -math.inf
    vehicle: VehicleAttitude | None = None
    ignored: int = 0
    events: list[str] = field(default_factory=list)

    # ------------------------------------------------------------------ queries
    def manager_heard(self, now: float) -> bool:
        return now - self.manager_t <= MANAGER_TIMEOUT_S

    def vehicle_attitude(self, now: float) -> VehicleAttitude | None:
        """The autopilot's attitude if it is fresh, else None."""
        if self.vehicle is not None and now - self.vehicle.t <= ATTITUDE_TIMEOUT_S:
            return self.vehicle
        return None

    def rates_expired(self, now: float) -> bool:
        """True when the latest command is a rate command older than the rate timeout."""
        return self.target is not None and self.target.kind == "rates" and now - self.target_t > RATE_TIMEOUT_S

    # ------------------------------------------------------------------ messages
    def handle(self, msg, now: float) -> list[Reply]:
        """Process one message that arrived at ``now`` (s); returns what to send back."""
        kind = msg.get_type()
        handler = getattr(self, "_on_" + kind.lower(), None)
        return handler(msg, now) if handler else []

    def _heard_manager(self, msg, now: float) -> None:
        who = (msg.get_srcSystem(), msg.get_srcComponent())
        if self.manager != who:
            self.events.append(f"manager found: system {who[0]} component {who[1]}")
        elif not self.manager_heard(now):
            self.events.append(f"manager back: system {who[0]} component {who[1]}")
        self.manager, self.manager_t = who, now

    def _on_heartbeat(self, msg, now: float) -> list[Reply]:
        if msg.autopilot == MAV_AUTOPILOT_INVALID or msg.type in (MAV_TYPE_GCS, MAV_TYPE_GIMBAL):
            return []
        if not self.fixed_system_id and not self.adopted:
            self.adopted = True
            if msg.get_srcSystem() != self.system_id:
                self.events.append(f"system id {msg.get_srcSystem()} adopted from the autopilot's heartbeat")
            self.system_id = msg.get_srcSystem()
        self._heard_manager(msg, now)
        return []

    def _addressed(self, msg) -> bool:
        if addressed_to(msg.target_system, msg.target_component, self.system_id, self.component_id):
            return True
        self.ignored += 1
        return False

    def _on_command_long(self, msg, now: float) -> list[Reply]:
        if not self._addressed(msg):
            return []
        direct = msg.target_component == self.component_id
        requester = (msg.get_srcSystem(), msg.get_srcComponent())

        def ack(result):
            return Reply("ack", (msg.command, int(result), *requester))

        if msg.command == MAV_CMD_REQUEST_MESSAGE:
            wanted = {MessageId.GIMBAL_DEVICE_INFORMATION: "information",
                      MessageId.GIMBAL_DEVICE_ATTITUDE_STATUS: "status",
                      MessageId.HEARTBEAT: "heartbeat"}.get(int(msg.param1))
            if wanted is None:
                return [ack(MavResult.DENIED)] if direct else []
            return [ack(MavResult.ACCEPTED), Reply(wanted)]
        if msg.command == MAV_CMD_SET_MESSAGE_INTERVAL:
            if int(msg.param1) != MessageId.GIMBAL_DEVICE_ATTITUDE_STATUS:
                return [ack(MavResult.DENIED)] if direct else []
            return [ack(self._set_status_interval(msg.param2))]
        return [ack(MavResult.UNSUPPORTED)] if direct else []

    def _set_status_interval(self, interval_us: float) -> MavResult:
        if interval_us == -1:
            self.status_interval = None
        elif interval_us == 0:
            self.status_interval = 1.0 / DEFAULT_STATUS_RATE_HZ
        elif interval_us >= 1000:
            self.status_interval = interval_us * 1e-6
        else:
            return MavResult.DENIED
        rate = "off" if self.status_interval is None else f"{1.0 / self.status_interval:.3g} Hz"
        self.events.append(f"status rate {rate}")
        return MavResult.ACCEPTED

    def _on_gimbal_device_set_attitude(self, msg, now: float) -> list[Reply]:
        if not self._addressed(msg):
            return []
        self._heard_manager(msg, now)
        try:
            target = parse_set_attitude(msg.flags, msg.q, (msg.angular_velocity_x, msg.angular_velocity_y,
                                                           msg.angular_velocity_z))
        except ProtocolError as exc:
            self.events.append(str(exc))
            return []
        if target.kind != "none":
            self.target, self.target_t = target, now
        return []

    def _on_autopilot_state_for_gimbal_device(self, msg, now: float) -> list[Reply]:
        if not self._addressed(msg):
            return []
        if msg.estimator_status and not msg.estimator_status & ESTIMATOR_ATTITUDE:
            return []
        if not finite(msg.q) or not 0.5 < float(np.linalg.norm(msg.q)) < 2.0:
            return []
        yaw_rate = getattr(msg, "angular_velocity_z", 0.0)
        yaw_rate = -float(yaw_rate) if yaw_rate and math.isfinite(yaw_rate) else math.nan
        if self.vehicle is None:
            self.events.append("vehicle attitude received: earth-frame modes available")
        self.vehicle = VehicleAttitude(now, Q.normalize(from_mavlink_q(msg.q)), yaw_rate)
        return []


@dataclass(frozen=True)
class Status:
    """The fields of GIMBAL_DEVICE_ATTITUDE_STATUS (MAVLink conventions)."""

    flags: int
    q_wxyz: list
    angular_velocity: tuple
    failure_flags: int
    delta_yaw: float
    delta_yaw_velocity: float


def attitude_status(q_world_camera, q_world_base, target: Target | None, earth_known: bool,
                    failure: int, omega_world=None, base_yaw_rate: float = math.nan) -> Status:
    """The status for the camera at ``q_world_camera`` (x, y, z, w) on a vehicle at
    ``q_world_base``: in the earth frame when the target's yaw is earth-referenced (and the
    vehicle's attitude known), else in the vehicle (heading) frame; ``delta_yaw`` is the
    vehicle's heading (MAVLink sign) when known. ``omega_world`` (rad/s, world axes) is the
    camera's angular velocity, NaN if unknown."""
    flags = status_flags(target, earth_known)
    psi = heading(q_world_base)
    earth = target is not None and target.yaw_earth and earth_known
    q_report = q_world_camera if earth else to_vehicle_frame(q_world_camera, psi)
    if omega_world is None:
        omega = (math.nan, math.nan, math.nan)
    else:
        w = np.asarray(omega_world, dtype=float)
        if not earth:
            w = Q.rotate(Q.conjugate(np.array([0.0, 0.0, math.sin(psi / 2), math.cos(psi / 2)])), w)
        omega = tuple(to_mavlink_rates(w))
    return Status(flags=flags, q_wxyz=to_mavlink_q(Q.canonical(q_report)), angular_velocity=omega,
                  failure_flags=int(failure), delta_yaw=-psi if earth_known else math.nan,
                  delta_yaw_velocity=-base_yaw_rate if earth_known else math.nan)
