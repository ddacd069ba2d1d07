"""What a Dynamixel X-series servo is and does, as plain Python (no MuJoCo, no I/O).

* :mod:`.specs` — datasheet figures (``SERVO_SPECS``) and the register units;
* :mod:`.units` — ticks <-> radians with a joint's zero offset and direction, register bytes;
* :mod:`.firmware` — register settings (:class:`ServoSettings`), the PWM law as SI gains
  (:func:`servo_gains`) and the firmware's profile (:func:`plan_profile`);
* :mod:`.model` — one servo in Position Control Mode (:class:`ServoModel`).

The MuJoCo twin (``quatgimbal.sim``), the Dynamixel backend and the emulator all build on it.
"""

from .firmware import (Profile, ServoGains, ServoSettings, feedforward_1st_for_back_emf, p_gain_for_kp,
                       plan_profile, profile_limits, servo_gains)
from .model import ServoModel, quantize_present, to_goal_ticks, with_profile
from .specs import (ACCELERATION_UNIT, CONTROL_PERIOD, PWM_FULL_SCALE, RAD_PER_TICK, SERVO_SPECS, TICKS_PER_RAD,
                    TICKS_PER_TURN, VELOCITY_UNIT, ServoSpec)

__all__ = [
    "ACCELERATION_UNIT", "CONTROL_PERIOD", "PWM_FULL_SCALE", "RAD_PER_TICK", "SERVO_SPECS", "TICKS_PER_RAD",
    "TICKS_PER_TURN", "VELOCITY_UNIT", "Profile", "ServoGains", "ServoModel", "ServoSettings", "ServoSpec",
    "feedforward_1st_for_back_emf", "p_gain_for_kp", "plan_profile", "profile_limits", "quantize_present",
    "servo_gains", "to_goal_ticks", "with_profile",
]
