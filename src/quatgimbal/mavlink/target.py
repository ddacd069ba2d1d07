"""GIMBAL_DEVICE_SET_ATTITUDE → what the manager wants, in quatgimbal's conventions.

Rules (MAVLink common.xml, GIMBAL_DEVICE_FLAGS):

* RETRACT takes precedence over everything, NEUTRAL over everything but RETRACT.
* A quaternion with all four components finite is an orientation target; otherwise the
  angular velocities (NaN = 0 for that axis, all NaN = nothing) are a rate command.
* ROLL_LOCK / PITCH_LOCK: that angle is relative to the horizon, else to the vehicle.
* Yaw frame: YAW_IN_EARTH_FRAME → earth (North), YAW_IN_VEHICLE_FRAME → vehicle heading;
  neither → earth if YAW_LOCK else vehicle (the back-compatible rule PX4 and ArduPilot
  rely on). Both set is not allowed and is rejected.

Orientations are quatgimbal quaternions ``(x, y, z, w)`` (see :mod:`.frames`); rates are
``(roll, pitch, yaw)`` in rad/s as rates of the camera's ZYX angles with quatgimbal's signs
(positive pitch looks down, positive yaw turns left).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import quaternion as Q
from ..errors import QuatgimbalError
from .enums import DeviceFlags
from .frames import finite, from_mavlink_q, from_mavlink_rates, from_vehicle_frame, heading


class ProtocolError(QuatgimbalError, ValueError):
    """A MAVLink message asks for something the protocol does not allow."""


@dataclass(frozen=True)
class Target:
    """One SET_ATTITUDE, decoded.

    ``kind``: "retract", "neutral", "attitude", "rates" or "none" (nothing to do).
    ``q``: the orientation (attitude), in the earth frame when ``yaw_earth`` else in the
    vehicle (heading) frame; roll/pitch that are not locked are relative to the vehicle.
    ``rates``: (roll, pitch, yaw) rad/s (rates). ``flags``: the message's flags.
    """

    kind: str
    flags: int
    roll_lock: bool
    pitch_lock: bool
    yaw_earth: bool
    q: np.ndarray | None = None
    rates: np.ndarray | None = None

    @property
    def needs_earth(self) -> bool:
        """True when following it needs the vehicle's attitude (a horizon or North reference)."""
        if self.kind not in ("attitude", "rates"):
            return False
        return self.yaw_earth or self.roll_lock or self.pitch_lock


def yaw_in_earth(flags: int) -> bool:
    """The yaw frame the flags choose (True: earth; False: vehicle); raises on both set."""
    f = DeviceFlags(flags & 0x3FF)
    vehicle, earth = DeviceFlags.YAW_IN_VEHICLE_FRAME in f, DeviceFlags.YAW_IN_EARTH_FRAME in f
    if vehicle and earth:
        raise ProtocolError(f"SET_ATTITUDE flags 0x{flags:x} set both YAW_IN_VEHICLE_FRAME and "
                            "YAW_IN_EARTH_FRAME, which the protocol does not allow: ignored")
    if earth or vehicle:
        return earth
    return DeviceFlags.YAW_LOCK in f


def parse_set_attitude(flags: int, q_wxyz, angular_velocity) -> Target:
    """Decode one GIMBAL_DEVICE_SET_ATTITUDE (``q`` as sent, w first; rates x, y, z rad/s)."""
    f = DeviceFlags(flags & 0x3FF)
    common = dict(flags=int(flags), roll_lock=DeviceFlags.ROLL_LOCK in f,
                  pitch_lock=DeviceFlags.PITCH_LOCK in f, yaw_earth=False)
    if DeviceFlags.RETRACT in f:
        return Target("retract", **common)
    if DeviceFlags.NEUTRAL in f:
        return Target("neutral", **common)
    common["yaw_earth"] = yaw_in_earth(flags)
    if finite(q_wxyz):
        q = from_mavlink_q(q_wxyz)
        if not np.linalg.norm(q) > 0.5:
            raise ProtocolError(f"SET_ATTITUDE quaternion {list(q_wxyz)} is not a rotation (norm "
                                f"{np.linalg.norm(q):.3g}): ignored")
        return Target("attitude", q=Q.normalize(q), **common)
    rates = [float(r) for r in angular_velocity]
    if all(math.isnan(r) for r in rates):
        return Target("none", **common)
    clean = [0.0 if math.isnan(r) else r for r in rates]
    if not finite(clean):
        raise ProtocolError(f"SET_ATTITUDE angular velocity {rates} is not finite: ignored")
    return Target("rates", rates=from_mavlink_rates(clean), **common)


def addressed_to(target_system: int, target_component: int, system_id: int, component_id: int) -> bool:
    """True for a message meant for this device: its ids or 0 (broadcast) in each field."""
    return target_system in (0, system_id) and target_component in (0, component_id)


def desired_in_world(target: Target, q_world_base) -> np.ndarray:
    """The camera orientation in the world that an attitude target asks for now.

    ``q_world_base`` is the vehicle's attitude (identity on a fixed or unknown base). Both
    roll and pitch locked: the target is the camera in the earth or heading frame. Neither
    locked with yaw in the vehicle frame: the target is in the vehicle's body frame. Mixed
    locks combine ZYX angles (each unlocked angle added to the vehicle's).
    """
    q_base = np.asarray(q_world_base, dtype=float)
    psi = heading(q_base)
    if target.roll_lock and target.pitch_lock:
        return target.q.copy() if target.yaw_earth else from_vehicle_frame(target.q, psi)
    if not target.roll_lock and not target.pitch_lock and not target.yaw_earth:
        return Q.multiply(q_base, target.q)
    yaw, pitch, roll = Q.to_euler(target.q, "ZYX")
    base_yaw, base_pitch, base_roll = Q.to_euler(q_base, "ZYX")
    return Q.from_euler("ZYX", [
        yaw if target.yaw_earth else base_yaw + yaw,
        pitch if target.pitch_lock else base_pitch + pitch,
        roll if target.roll_lock else base_roll + roll,
    ])


def status_flags(target: Target | None, earth_known: bool) -> int:
    """The status message's flags: the locks of the present command, the yaw frame it
    uses (always one of YAW_IN_VEHICLE_FRAME / YAW_IN_EARTH_FRAME, as new implementations
    must), RETRACT / NEUTRAL while in those, ACCEPTS_YAW_IN_EARTH_FRAME while the vehicle's
    attitude is known."""
    flags = DeviceFlags(0)
    if target is not None:
        if target.kind == "retract":
            flags |= DeviceFlags.RETRACT
        elif target.kind == "neutral":
            flags |= DeviceFlags.NEUTRAL
        if target.roll_lock:
            flags |= DeviceFlags.ROLL_LOCK
        if target.pitch_lock:
            flags |= DeviceFlags.PITCH_LOCK
    if target is not None and target.yaw_earth and earth_known:
        flags |= DeviceFlags.YAW_LOCK | DeviceFlags.YAW_IN_EARTH_FRAME
    else:
        flags |= DeviceFlags.YAW_IN_VEHICLE_FRAME
    if earth_known:
        flags |= DeviceFlags.ACCEPTS_YAW_IN_EARTH_FRAME
    return int(flags)
