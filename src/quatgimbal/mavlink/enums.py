"""The MAVLink common.xml numbers the gimbal device uses, without importing pymavlink.

Values are those of MAVLink's ``common.xml`` (``tests/test_mavlink_protocol.py`` checks
every one against pymavlink's generated dialect).
"""

from __future__ import annotations

from enum import IntEnum, IntFlag

MAV_TYPE_GIMBAL = 26
MAV_TYPE_GCS = 6
MAV_AUTOPILOT_INVALID = 8
MAV_STATE_ACTIVE = 4
MAV_COMP_ID_GIMBAL = 154
#: MAV_COMP_ID_GIMBAL, GIMBAL2 .. GIMBAL6: the component ids a gimbal device may use.
GIMBAL_COMPONENT_IDS = (154, 171, 172, 173, 174, 175)

MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_REQUEST_MESSAGE = 512


class MessageId(IntEnum):
    """Message ids (``MAVLINK_MSG_ID_*``)."""

    HEARTBEAT = 0
    COMMAND_LONG = 76
    COMMAND_ACK = 77
    GIMBAL_DEVICE_INFORMATION = 283
    GIMBAL_DEVICE_SET_ATTITUDE = 284
    GIMBAL_DEVICE_ATTITUDE_STATUS = 285
    AUTOPILOT_STATE_FOR_GIMBAL_DEVICE = 286


class MavResult(IntEnum):
    """``MAV_RESULT``: the result in a COMMAND_ACK."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4


class DeviceFlags(IntFlag):
    """``GIMBAL_DEVICE_FLAGS``: what SET_ATTITUDE asks for and what the status reports."""

    RETRACT = 1
    NEUTRAL = 2
    ROLL_LOCK = 4
    PITCH_LOCK = 8
    YAW_LOCK = 16
    YAW_IN_VEHICLE_FRAME = 32
    YAW_IN_EARTH_FRAME = 64
    ACCEPTS_YAW_IN_EARTH_FRAME = 128
    RC_EXCLUSIVE = 256
    RC_MIXED = 512


class CapFlags(IntFlag):
    """``GIMBAL_DEVICE_CAP_FLAGS``: what GIMBAL_DEVICE_INFORMATION says the device can do."""

    HAS_RETRACT = 1
    HAS_NEUTRAL = 2
    HAS_ROLL_AXIS = 4
    HAS_ROLL_FOLLOW = 8
    HAS_ROLL_LOCK = 16
    HAS_PITCH_AXIS = 32
    HAS_PITCH_FOLLOW = 64
    HAS_PITCH_LOCK = 128
    HAS_YAW_AXIS = 256
    HAS_YAW_FOLLOW = 512
    HAS_YAW_LOCK = 1024
    SUPPORTS_INFINITE_YAW = 2048
    SUPPORTS_YAW_IN_EARTH_FRAME = 4096
    HAS_RC_INPUTS = 8192


class ErrorFlags(IntFlag):
    """``GIMBAL_DEVICE_ERROR_FLAGS``: the status message's ``failure_flags``."""

    AT_ROLL_LIMIT = 1
    AT_PITCH_LIMIT = 2
    AT_YAW_LIMIT = 4
    ENCODER_ERROR = 8
    POWER_ERROR = 16
    MOTOR_ERROR = 32
    SOFTWARE_ERROR = 64
    COMMS_ERROR = 128
    CALIBRATION_RUNNING = 256
    NO_MANAGER = 512


#: ESTIMATOR_STATUS_FLAGS bit that says the autopilot's attitude estimate is valid.
ESTIMATOR_ATTITUDE = 1
