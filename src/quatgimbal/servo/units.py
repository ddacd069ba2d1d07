"""Joint units <-> Dynamixel register units, one named function per conversion.

A joint angle (rad) maps to a raw servo position (ticks, what Dynamixel Wizard shows as
Present Position) through the joint's servo config:

    ticks = zero_offset_ticks + direction * angle * TICKS_PER_RAD

``zero_offset_ticks`` is the Present Position at 0 rad and ``direction`` (+1 / -1) says
whether a positive joint angle increases the tick count. Both live in software: the servo
keeps its Drive Mode "normal" (reverse bit 0) and Homing Offset 0, so the ticks the
backend sends and reads are the servo's raw ticks, the same numbers a user sees when
calibrating with any other tool.

Velocities: 0.229 rev/min per unit (X series). Register values arrive unsigned; the
``signed_*`` helpers turn them into two's-complement integers.
"""

from __future__ import annotations

import math

from .specs import RAD_PER_TICK, TICKS_PER_RAD
from .specs import TICKS_PER_TURN as TICKS_PER_REV
#: Present Velocity unit, 0.229 rev/min, in rad/s (0.02398 rad/s).
from .specs import VELOCITY_UNIT as RAD_S_PER_VELOCITY_UNIT
#: Position Control Mode (Operating Mode 3) accepts goals in this range of ticks.
POSITION_MODE_TICKS = (0, TICKS_PER_REV - 1)


def radians_to_ticks(angle: float, zero_offset_ticks: int, direction: int) -> int:
    """Joint angle (rad) -> raw servo position (ticks), rounded to the nearest tick."""
    return int(round(zero_offset_ticks + direction * angle * TICKS_PER_RAD))


def ticks_to_radians(ticks: float, zero_offset_ticks: int, direction: int) -> float:
    """Raw servo position (ticks) -> joint angle (rad)."""
    return direction * (ticks - zero_offset_ticks) * RAD_PER_TICK


def velocity_units_to_rad_s(units: int, direction: int) -> float:
    """Present Velocity (signed, 0.229 rev/min units) -> joint rate (rad/s)."""
    return direction * units * RAD_S_PER_VELOCITY_UNIT


def rad_s_to_velocity_units(rate: float) -> int:
    """A speed magnitude (rad/s) -> velocity units (0.229 rev/min), rounded."""
    return int(round(abs(rate) / RAD_S_PER_VELOCITY_UNIT))


def limits_to_ticks(limits: tuple[float, float], zero_offset_ticks: int, direction: int) -> tuple[int, int]:
    """Joint limits (rad, min < max) -> (Min, Max Position Limit) in ticks.

    Rounded inwards, so the servo's own limit is never beyond the software limit.
    """
    a = zero_offset_ticks + direction * limits[0] * TICKS_PER_RAD
    b = zero_offset_ticks + direction * limits[1] * TICKS_PER_RAD
    lo, hi = min(a, b), max(a, b)
    return int(math.ceil(lo - 1e-9)), int(math.floor(hi + 1e-9))


def signed(value: int, size: int) -> int:
    """An unsigned register value of ``size`` bytes read as two's complement."""
    bits = 8 * size
    value &= (1 << bits) - 1
    return value - (1 << bits) if value >= 1 << (bits - 1) else value


def to_register(value: int, size: int) -> int:
    """A signed integer as the unsigned ``size``-byte register value that encodes it."""
    return value & ((1 << (8 * size)) - 1)


def le_bytes(value: int, size: int) -> list[int]:
    """Little-endian bytes of ``value`` (two's complement if negative), as the SDK wants."""
    return list(to_register(value, size).to_bytes(size, "little"))


def from_le(data, offset: int, size: int, is_signed: bool = True) -> int:
    """The little-endian integer of ``size`` bytes at ``offset`` in ``data``."""
    value = int.from_bytes(bytes(data[offset:offset + size]), "little")
    return signed(value, size) if is_signed else value
