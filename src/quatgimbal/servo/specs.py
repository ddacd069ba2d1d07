"""Datasheet figures and register units of the Dynamixel X-series servos.

The one home of these numbers: the config loader, the control tables, the unit conversions,
the servo model and the MuJoCo twin all take them from here. Sources: the e-manual and
``../shared/reference/servo-model.md`` (relative to the project root).

Units: positions in ticks (4096 a turn, ``RAD_PER_TICK`` rad each); velocity register unit
``VELOCITY_UNIT`` = 0.229 rev/min and acceleration unit ``ACCELERATION_UNIT`` = 214.577
rev/min², both given here in rad/s and rad/s²; torques in N·m; times in s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

TICKS_PER_TURN = 4096
RAD_PER_TICK = 2.0 * math.pi / TICKS_PER_TURN
TICKS_PER_RAD = TICKS_PER_TURN / (2.0 * math.pi)
#: Present/Goal/Profile Velocity unit, 0.229 rev/min, in rad/s.
VELOCITY_UNIT = 0.229 * 2.0 * math.pi / 60.0
#: Profile Acceleration unit (velocity-based profile), 214.577 rev/min², in rad/s².
ACCELERATION_UNIT = 214.577 * 2.0 * math.pi / 3600.0
#: PWM register value of 100 % duty (the default PWM Limit).
PWM_FULL_SCALE = 885
#: Firmware control period (s): the PID and profile sample time assumed for D, I and FF.
CONTROL_PERIOD = 0.001




@dataclass(frozen=True)
class ServoSpec:
    """Datasheet figures of one servo model at its rated voltage.

    ``stall_torque`` N·m, ``no_load_speed`` rad/s, ``voltage`` V, ``mass`` kg,
    ``case_size`` (width, height, depth) m. ``armature`` (kg·m², reflected rotor inertia),
    ``frictionloss`` (N·m, Coulomb) and ``viscous_friction`` (N·m·s/rad, gearbox, on top of
    the back-EMF) are not published: placeholders to identify on a real servo.
    """

    model: str
    voltage: float
    stall_torque: float
    no_load_speed: float
    mass: float
    case_size: tuple[float, float, float]
    armature: float
    frictionloss: float = 0.0
    viscous_friction: float = 0.0
    default_p_gain: int = 800
    default_d_gain: int = 0

    @property
    def back_emf_damping(self) -> float:
        """K²/R in N·m·s/rad: the torque lost per rad/s, ``stall_torque / no_load_speed``."""
        return self.stall_torque / self.no_load_speed


def _rpm(rev_per_min: float) -> float:
    return rev_per_min * 2.0 * math.pi / 60.0


#: Datasheet figures (servo-model.md table; armature values are placeholders).
SERVO_SPECS: dict[str, ServoSpec] = {
    "XM430-W350": ServoSpec("XM430-W350", voltage=12.0, stall_torque=4.1, no_load_speed=_rpm(46.0),
                            mass=0.082, case_size=(0.0285, 0.0465, 0.034), armature=0.03,
                            default_p_gain=800, default_d_gain=0),
    "XL430-W250": ServoSpec("XL430-W250", voltage=11.1, stall_torque=1.4, no_load_speed=_rpm(57.0),
                            mass=0.057, case_size=(0.0285, 0.0465, 0.034), armature=0.008,
                            default_p_gain=640, default_d_gain=4000),
    "XL330-M288": ServoSpec("XL330-M288", voltage=5.0, stall_torque=0.52, no_load_speed=_rpm(103.0),
                            mass=0.018, case_size=(0.020, 0.034, 0.026), armature=0.0018,
                            default_p_gain=400, default_d_gain=0),
}
