"""What GIMBAL_DEVICE_INFORMATION says about a configured gimbal.

Joint limits become MAVLink's hardware angle limits (rad): a joint about the base's z axis
is the yaw axis, about y the pitch axis, about x the roll axis (axes at zero angles, within
about 2.6°); MAVLink's pitch and yaw are positive up and right, quatgimbal's down and
left, so those limits change sign and swap. An axis the gimbal lacks is NaN, as are the
limits of a joint whose axis is none of the three.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import metadata

import numpy as np

from .enums import CapFlags

#: MAVLink sign of a positive rotation about each base axis: roll right = +x; pitch up and
#: yaw right are rotations about −y and −z of the FLU base.
ROLE_AXES = {"roll": (0, 1.0), "pitch": (1, -1.0), "yaw": (2, -1.0)}
ALIGNED = 0.999  # |cos| of the angle between a joint axis and a base axis to count as that axis
NAME_BYTES = 32  # char[32] fields; MAVLink strings need not be NUL-terminated when full


@dataclass(frozen=True)
class AxisRole:
    """The joint that turns the camera about one MAVLink axis.

    ``joint`` is its index in the config's order, ``sign`` maps a joint angle to the
    MAVLink angle (``mavlink = sign * joint``).
    """

    joint: int
    sign: float


def axis_roles(cfg) -> dict[str, AxisRole]:
    """Which joint is the roll, pitch and yaw axis (only those the gimbal has)."""
    roles = {}
    for index, joint in enumerate(cfg.joints):
        axis = np.asarray(joint.axis, dtype=float)
        for role, (component, mavlink_sign) in ROLE_AXES.items():
            cos = axis[component] / np.linalg.norm(axis)
            if abs(cos) >= ALIGNED and role not in roles:
                roles[role] = AxisRole(index, mavlink_sign * math.copysign(1.0, cos))
    return roles


def mavlink_limits(cfg, roles=None) -> dict[str, tuple[float, float]]:
    """``{"roll": (min, max), "pitch": ..., "yaw": ...}`` in rad, MAVLink signs, NaN where absent."""
    roles = axis_roles(cfg) if roles is None else roles
    limits = {}
    for role in ROLE_AXES:
        if role in roles:
            r = roles[role]
            lo, hi = cfg.joints[r.joint].limits
            a, b = sorted((r.sign * lo, r.sign * hi))
            limits[role] = (a, b)
        else:
            limits[role] = (math.nan, math.nan)
    return limits


def max_rates(cfg, roles=None) -> dict[str, float]:
    """The config's maximum rate (rad/s) of each axis the gimbal has (not a message field:
    GIMBAL_DEVICE_INFORMATION has none; the device reports them on its first line)."""
    roles = axis_roles(cfg) if roles is None else roles
    return {role: cfg.joints[r.joint].max_rate for role, r in roles.items()}


def cap_flags(roles) -> CapFlags:
    """What the device can do: retract and neutral always; per axis it has, the axis,
    follow (relative to the vehicle) and lock (relative to the horizon / North); yaw in
    the earth frame (with the autopilot's attitude); no RC inputs, no infinite yaw."""
    flags = CapFlags.HAS_RETRACT | CapFlags.HAS_NEUTRAL
    per_axis = {
        "roll": CapFlags.HAS_ROLL_AXIS | CapFlags.HAS_ROLL_FOLLOW | CapFlags.HAS_ROLL_LOCK,
        "pitch": CapFlags.HAS_PITCH_AXIS | CapFlags.HAS_PITCH_FOLLOW | CapFlags.HAS_PITCH_LOCK,
        "yaw": CapFlags.HAS_YAW_AXIS | CapFlags.HAS_YAW_FOLLOW | CapFlags.HAS_YAW_LOCK
        | CapFlags.SUPPORTS_YAW_IN_EARTH_FRAME,
    }
    for role, bits in per_axis.items():
        if role in roles:
            flags |= bits
    return flags


def encode_version(text: str) -> int:
    """"1.2.3" → MAVLink's ``(Dev & 0xff) << 24 | (Patch & 0xff) << 16 | (Minor & 0xff) << 8 | (Major & 0xff)``
    (Dev 0; parts that are not numbers count as 0)."""
    parts = [int(p) if p.isdigit() else 0 for p in text.split(".")[:3]] + [0, 0, 0]
    major, minor, patch = parts[:3]
    return (patch & 0xFF) << 16 | (minor & 0xFF) << 8 | (major & 0xFF)


def _name(text: str) -> bytes:
    return text.encode("utf-8")[:NAME_BYTES]


@dataclass(frozen=True)
class DeviceInformation:
    """The fields of GIMBAL_DEVICE_INFORMATION (names as in common.xml; angles in rad)."""

    vendor_name: bytes
    model_name: bytes
    custom_name: bytes
    firmware_version: int
    hardware_version: int
    uid: int
    cap_flags: int
    custom_cap_flags: int
    roll_min: float
    roll_max: float
    pitch_min: float
    pitch_max: float
    yaw_min: float
    yaw_max: float
    gimbal_device_id: int = 0  # 0: the device has its own component id


def device_information(cfg) -> DeviceInformation:
    """The information message for ``cfg``: vendor "quatgimbal", model = the config's
    name, custom name = its backend kind, firmware = quatgimbal's version."""
    roles = axis_roles(cfg)
    lim = mavlink_limits(cfg, roles)
    try:
        version = metadata.version("quatgimbal")
    except metadata.PackageNotFoundError:
        version = "0.0.0"
    return DeviceInformation(
        vendor_name=_name("quatgimbal"), model_name=_name(cfg.name), custom_name=_name(cfg.backend.kind),
        firmware_version=encode_version(version), hardware_version=0, uid=0,
        cap_flags=int(cap_flags(roles)), custom_cap_flags=0,
        roll_min=lim["roll"][0], roll_max=lim["roll"][1],
        pitch_min=lim["pitch"][0], pitch_max=lim["pitch"][1],
        yaw_min=lim["yaw"][0], yaw_max=lim["yaw"][1])
