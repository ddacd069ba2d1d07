"""The status message's ``failure_flags`` from what the backend knows.

* AT_ROLL/PITCH/YAW_LIMIT: that axis's joint is within ``LIMIT_MARGIN`` of a limit.
* A servo's Hardware Error Status (its status string in ``JointState.status`` or the
  errors of a ``ServoFault``): overload, electrical shock and overheating → MOTOR_ERROR,
  input voltage → POWER_ERROR, motor encoder → ENCODER_ERROR; an Alert without a known
  bit → MOTOR_ERROR.
* A servo that stopped answering → COMMS_ERROR.
* No gimbal manager heard → NO_MANAGER.
"""

from __future__ import annotations

import math

from .enums import ErrorFlags

LIMIT_MARGIN = math.radians(0.5)  # rad: closer than this to a limit counts as "at" it

ROLE_LIMIT_FLAGS = {"roll": ErrorFlags.AT_ROLL_LIMIT, "pitch": ErrorFlags.AT_PITCH_LIMIT,
                    "yaw": ErrorFlags.AT_YAW_LIMIT}
#: Dynamixel hardware error names (as the backend reports them) → failure flag.
SERVO_ERROR_FLAGS = {
    "overload": ErrorFlags.MOTOR_ERROR,
    "electrical shock": ErrorFlags.MOTOR_ERROR,
    "electrical_shock": ErrorFlags.MOTOR_ERROR,
    "overheating": ErrorFlags.MOTOR_ERROR,
    "input voltage": ErrorFlags.POWER_ERROR,
    "input_voltage": ErrorFlags.POWER_ERROR,
    "voltage": ErrorFlags.POWER_ERROR,
    "motor encoder": ErrorFlags.ENCODER_ERROR,
    "encoder": ErrorFlags.ENCODER_ERROR,
}
#: Status strings that are not faults.
HEALTHY_STATUS = {"ok", "torque_off", ""}


def limit_flags(positions, limits, roles, margin: float = LIMIT_MARGIN) -> ErrorFlags:
    """AT_*_LIMIT for each axis whose joint angle (rad) is within ``margin`` of its limits."""
    flags = ErrorFlags(0)
    for role, r in roles.items():
        angle = float(positions[r.joint])
        lo, hi = limits[r.joint]
        if math.isfinite(angle) and (angle <= lo + margin or angle >= hi - margin):
            flags |= ROLE_LIMIT_FLAGS[role]
    return flags


def servo_error_flags(error_names) -> ErrorFlags:
    """Flags for the hardware error names of one or more servos (e.g. ``["overload"]``)."""
    flags = ErrorFlags(0)
    for name in error_names:
        name = name.strip()
        if name in HEALTHY_STATUS or name == "watchdog":
            continue
        flags |= SERVO_ERROR_FLAGS.get(name, ErrorFlags.MOTOR_ERROR)
    return flags


def status_error_names(status) -> list[str]:
    """Split ``JointState.status`` strings ("input voltage, overload") into error names."""
    names = []
    for s in status:
        names.extend(part.strip() for part in str(s).split(","))
    return [n for n in names if n not in HEALTHY_STATUS]


def failure_flags(*, at_limit: ErrorFlags = ErrorFlags(0), servo_errors=(), silent: bool = False,
                  software_error: bool = False, manager_heard: bool = True) -> int:
    """Combine the sources into the ``failure_flags`` field."""
    flags = ErrorFlags(at_limit) | servo_error_flags(servo_errors)
    if silent:
        flags |= ErrorFlags.COMMS_ERROR
    if software_error:
        flags |= ErrorFlags.SOFTWARE_ERROR
    if not manager_heard:
        flags |= ErrorFlags.NO_MANAGER
    return int(flags)
