"""What an emulated servo drives: the ``Plant`` protocol and two plants.

A plant works in *actual* motor ticks (4096 a revolution, before Homing Offset and the
Drive Mode reverse bit, which the servo applies) and on the emulator's clock (seconds).
The servo tells it what the firmware would: torque on/off, gains, a new position goal with
its Profile Velocity / Acceleration, a velocity goal, a stop (bus watchdog), a reset of the
multi-turn count (reboot, Clear). The plant answers :meth:`Plant.present`.

- :class:`ServoModelPlant` (the default) wraps the project's servo model
  (:class:`quatgimbal.servo.model.ServoModel`): the firmware profile and PID sampled at
  1 kHz on the quantized position, driving a rigid shaft with back-EMF damping.
- :class:`IdealProfilePlant` is a clearly simple stand-in: the firmware's profile followed
  by a first-order lag whose time constant comes from the Position P gain
  (tau = 1 / (no-load speed · P · 0.0057548), ~45 ms for an XM430 at P 800), and speed
  saturation at the no-load speed. Cheap and exactly predictable, for tests.

The MuJoCo twin is a third kind, wired by the simulator side.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, runtime_checkable

from ..servo import TICKS_PER_RAD
from ..dynamixel.control_table import ACCELERATION_UNIT_REV_S2, PWM_FULL_SCALE, TICKS_PER_REV, VELOCITY_UNIT_RAD_S

if TYPE_CHECKING:
    from ..dynamixel.control_table import ModelSpec

#: kp (N·m/rad) per unit of stall torque and Position P gain: (1/128)·(4096/2π)/885.
KP_PER_STALL_AND_P = (1.0 / 128.0) * TICKS_PER_RAD / PWM_FULL_SCALE

PROFILE_NONE = 0x00
PROFILE_RECTANGULAR = 0x10
PROFILE_TRIANGULAR = 0x20
PROFILE_TRAPEZOIDAL = 0x30


@dataclass(frozen=True)
class PlantState:
    """One reading of a plant, in actual motor ticks (not offset, not reversed).

    ``current_a`` is the motor current in A, ``pwm`` the duty in Goal PWM units (±885).
    The trajectory fields are the profile generator's output (Velocity/Position Trajectory
    items); plants without one report the measured values there.
    """

    position_ticks: float
    velocity_rad_s: float = 0.0
    current_a: float = 0.0
    pwm: float = 0.0
    trajectory_position_ticks: float | None = None
    trajectory_velocity_rad_s: float | None = None
    profile_ongoing: bool = False
    profile_type: int = PROFILE_NONE


@runtime_checkable
class Plant(Protocol):
    """The interface an emulated servo drives. All times ``t`` are emulator-clock seconds."""

    def reset(self, position_ticks: float, t: float) -> None:
        """Put the shaft at ``position_ticks`` (a reboot or Clear drops the turn count)."""

    def set_torque(self, enabled: bool, t: float) -> None:
        """Torque on: hold and follow goals; off: free-running."""

    def set_gains(self, position_p: int, position_i: int, position_d: int,
                  feedforward_1st: int, feedforward_2nd: int) -> None:
        """Control-table gain values (raw units)."""

    def set_goal(self, goal_ticks: float, profile_velocity: int, profile_acceleration: int, *,
                 time_based: bool, t: float) -> None:
        """New Goal Position (actual ticks) with the control table's profile values."""

    def set_velocity_goal(self, goal_velocity: int, profile_acceleration: int, *, t: float) -> None:
        """New Goal Velocity (0.229 rev/min units, actual direction) in velocity mode."""

    def stop(self, t: float) -> None:
        """Stop where the shaft is, profiles as zero (bus watchdog expiry)."""

    def advance_to(self, t: float) -> None:
        """Run the plant up to time ``t`` (never called with a decreasing ``t``)."""

    def present(self) -> PlantState:
        """The plant's state at the last ``advance_to``."""


class IdealProfilePlant:
    """Stand-in plant: firmware-like profile, first-order lag, no-load speed limit.

    Integrates in steps of at most ``max_step_s``. ``lag_time_constant_s`` overrides the
    time constant derived from the Position P gain (0 means the shaft follows the profile
    exactly).
    """

    def __init__(self, spec: ModelSpec, position_ticks: float = 2048.0, t: float = 0.0, *,
                 lag_time_constant_s: float | None = None, max_step_s: float = 0.001):
        self._spec = spec
        self._max_speed = spec.no_load_speed_rad_s * TICKS_PER_RAD  # ticks/s
        self._lag_override = lag_time_constant_s
        self._max_step = max_step_s
        self._position_p = spec.item("Position P Gain").default or 0
        self._torque = False
        self._t = t
        self.reset(position_ticks, t)

    # -- Plant protocol -------------------------------------------------------------
    def reset(self, position_ticks: float, t: float) -> None:
        self._t = max(self._t, t)
        self._pos = float(position_ticks)
        self._vel = 0.0
        self._traj_pos = self._pos
        self._traj_vel = 0.0
        self._goal = self._pos
        self._goal_velocity: float | None = None
        self._vmax = math.inf
        self._amax = math.inf
        self._profile_type = PROFILE_NONE
        self._pwm = 0.0

    def set_torque(self, enabled: bool, t: float) -> None:
        self.advance_to(t)
        self._torque = enabled
        self._traj_pos, self._traj_vel = self._pos, 0.0
        self._goal, self._goal_velocity = self._pos, None

    def set_gains(self, position_p: int, position_i: int, position_d: int,
                  feedforward_1st: int, feedforward_2nd: int) -> None:
        self._position_p = position_p

    def set_goal(self, goal_ticks: float, profile_velocity: int, profile_acceleration: int, *,
                 time_based: bool, t: float) -> None:
        self.advance_to(t)
        self._goal = float(goal_ticks)
        self._goal_velocity = None
        distance = abs(self._goal - self._traj_pos)
        if profile_velocity == 0:
            self._vmax, self._amax, self._profile_type = math.inf, math.inf, PROFILE_NONE
            return
        if time_based:
            total_s = profile_velocity / 1000.0
            accel_s = min(profile_acceleration, profile_velocity // 2) / 1000.0
            cruise = distance / max(total_s - accel_s, 1e-6)
            self._vmax = max(cruise, 1e-9)
            self._amax = math.inf if accel_s == 0 else self._vmax / accel_s
        else:
            self._vmax = profile_velocity * VELOCITY_UNIT_RAD_S * TICKS_PER_RAD
            self._amax = (math.inf if profile_acceleration == 0
                          else profile_acceleration * ACCELERATION_UNIT_REV_S2 * TICKS_PER_REV)
        if math.isinf(self._amax):
            self._profile_type = PROFILE_RECTANGULAR
        elif distance < self._vmax * self._vmax / self._amax:
            self._profile_type = PROFILE_TRIANGULAR
        else:
            self._profile_type = PROFILE_TRAPEZOIDAL

    def set_velocity_goal(self, goal_velocity: int, profile_acceleration: int, *, t: float) -> None:
        self.advance_to(t)
        self._goal_velocity = goal_velocity * VELOCITY_UNIT_RAD_S * TICKS_PER_RAD
        self._amax = (math.inf if profile_acceleration == 0
                      else profile_acceleration * ACCELERATION_UNIT_REV_S2 * TICKS_PER_REV)
        self._profile_type = PROFILE_NONE if profile_acceleration == 0 else PROFILE_TRAPEZOIDAL

    def stop(self, t: float) -> None:
        self.advance_to(t)
        self._goal, self._goal_velocity = self._pos, None
        self._traj_pos, self._traj_vel = self._pos, 0.0
        self._vmax, self._amax, self._profile_type = math.inf, math.inf, PROFILE_NONE

    def advance_to(self, t: float) -> None:
        while self._t < t:
            dt = min(self._max_step, t - self._t)
            self._step(dt)
            self._t += dt

    def present(self) -> PlantState:
        return PlantState(
            position_ticks=self._pos,
            velocity_rad_s=self._vel / TICKS_PER_RAD,
            current_a=self._pwm / PWM_FULL_SCALE * self._spec.stall_current_a,
            pwm=self._pwm,
            trajectory_position_ticks=self._traj_pos,
            trajectory_velocity_rad_s=self._traj_vel / TICKS_PER_RAD,
            profile_ongoing=self._profile_ongoing(),
            profile_type=self._profile_type,
        )

    # -- internals ------------------------------------------------------------------
    def _profile_ongoing(self) -> bool:
        if not self._torque:
            return False
        if self._goal_velocity is not None:
            return self._traj_vel != self._goal_velocity
        return self._traj_pos != self._goal or self._traj_vel != 0.0

    def _lag_time_constant(self) -> float:
        if self._lag_override is not None:
            return self._lag_override
        if self._position_p <= 0:
            return math.inf
        return 1.0 / (self._spec.no_load_speed_rad_s * self._position_p * KP_PER_STALL_AND_P)

    def _step(self, dt: float) -> None:
        if not self._torque:
            self._vel, self._pwm = 0.0, 0.0
            self._traj_pos, self._traj_vel = self._pos, 0.0
            return
        self._step_trajectory(dt)
        tau = self._lag_time_constant()
        error = self._traj_pos - self._pos
        if tau == 0:
            step = error
        elif math.isfinite(tau):
            step = error * (1.0 - math.exp(-dt / tau))
        else:
            step = 0.0
        limit = self._max_speed * dt
        step = max(-limit, min(limit, step))
        self._pos += step
        self._vel = step / dt
        duty = self._position_p / 128.0 * (self._traj_pos - self._pos)
        self._pwm = max(-PWM_FULL_SCALE, min(PWM_FULL_SCALE, duty))

    def _step_trajectory(self, dt: float) -> None:
        if self._goal_velocity is not None:
            self._traj_vel = _approach(self._traj_vel, self._goal_velocity, self._amax * dt)
            self._traj_pos += self._traj_vel * dt
            return
        error = self._goal - self._traj_pos
        if math.isinf(self._vmax):
            self._traj_pos, self._traj_vel = self._goal, 0.0
            return
        if abs(error) <= 1e-9 and abs(self._traj_vel) <= self._amax * dt:
            self._traj_pos, self._traj_vel = self._goal, 0.0
            return
        braking = math.sqrt(2.0 * self._amax * abs(error)) if math.isfinite(self._amax) else math.inf
        desired = math.copysign(min(self._vmax, braking), error)
        self._traj_vel = _approach(self._traj_vel, desired, self._amax * dt)
        move = self._traj_vel * dt
        if abs(move) >= abs(error) and math.copysign(1.0, move) == math.copysign(1.0, error):
            self._traj_pos, self._traj_vel = self._goal, 0.0
        else:
            self._traj_pos += move


def _approach(value: float, target: float, max_change: float) -> float:
    if abs(target - value) <= max_change:
        return target
    return value + math.copysign(max_change, target - value)


#: Velocity Control Mode in a position model: a profile toward a goal this far away
VELOCITY_MODE_FAR_TICKS = TICKS_PER_REV * 4096


def velocity_mode_goal(here_ticks: float, goal_velocity: int) -> float:
    """The far goal (ticks) that emulates Velocity Control Mode from ``here_ticks``: a
    profile at ``|goal_velocity|`` toward it that never ends (a mechanical stop may end
    the motion)."""
    return here_ticks + math.copysign(VELOCITY_MODE_FAR_TICKS, goal_velocity)


class ServoModelPlant:
    """The project's :class:`~quatgimbal.servo.model.ServoModel` as a plant.

    Position modes only in the model; velocity mode is emulated as a profile towards a goal
    4096 turns away at ``|Goal Velocity|``. ``servo_model_options`` go to ``ServoModel``
    (e.g. ``load_inertia``, ``load_torque``, ``plant_step``).
    """

    def __init__(self, spec: ModelSpec, position_ticks: float = 2048.0, t: float = 0.0, **servo_model_options):
        from ..servo import ServoModel, ServoSettings, with_profile  # noqa: PLC0415 (optional piece)

        self._with_profile = with_profile
        self._spec = spec
        p_gain = spec.item("Position P Gain").default or 0
        d_gain = spec.item("Position D Gain").default or 0
        self.model = ServoModel(spec.name, ServoSettings(p_gain=p_gain, d_gain=d_gain),
                                position_ticks=position_ticks, t=t, **servo_model_options)
        self.model.enable_torque(False, t)
        self._profile_type = PROFILE_NONE

    def reset(self, position_ticks: float, t: float) -> None:
        torque = self.model.torque_enabled
        self.model.reset(position_ticks, max(t, self.model.time))
        self.model.torque_enabled = torque
        self._profile_type = PROFILE_NONE

    def set_torque(self, enabled: bool, t: float) -> None:
        self.model.advance_to(t)
        self.model.enable_torque(enabled, t)

    def set_gains(self, position_p: int, position_i: int, position_d: int,
                  feedforward_1st: int, feedforward_2nd: int) -> None:
        settings = dataclasses.replace(self.model.settings, p_gain=position_p, i_gain=position_i,
                                       d_gain=position_d, feedforward_1st_gain=feedforward_1st,
                                       feedforward_2nd_gain=feedforward_2nd)
        self.model.set_settings(settings)

    def set_goal(self, goal_ticks: float, profile_velocity: int, profile_acceleration: int, *,
                 time_based: bool, t: float) -> None:
        self.model.advance_to(t)
        self.model.set_settings(self._with_profile(self.model.settings, profile_velocity, profile_acceleration,
                                                   time_based))
        self.model.set_goal(int(round(goal_ticks)), t)
        self._profile_type = _PROFILE_KINDS.get(self.model.profile.kind, PROFILE_NONE)

    def set_velocity_goal(self, goal_velocity: int, profile_acceleration: int, *, t: float) -> None:
        if goal_velocity == 0:
            self.stop(t)
            return
        self.set_goal(velocity_mode_goal(self.model.profile_at(t)[0], goal_velocity), abs(goal_velocity),
                      profile_acceleration, time_based=False, t=t)

    def stop(self, t: float) -> None:
        self.model.advance_to(t)
        self.model.set_settings(self._with_profile(self.model.settings, 0, 0, False))
        self.model.set_goal(self.model.present_position(), t)
        self._profile_type = PROFILE_NONE

    def advance_to(self, t: float) -> None:
        self.model.advance_to(t)

    def present(self) -> PlantState:
        model = self.model
        t = model.time
        position, velocity, _ = model.profile_at(t)
        ongoing = model.torque_enabled and t < model.profile_end(t)
        torque_fraction = model.motor_torque / model.spec.stall_torque
        return PlantState(
            position_ticks=model.shaft * TICKS_PER_RAD,
            velocity_rad_s=model.shaft_velocity,
            current_a=torque_fraction * self._spec.stall_current_a,
            pwm=model.pwm,
            trajectory_position_ticks=position,
            trajectory_velocity_rad_s=velocity / TICKS_PER_RAD,
            profile_ongoing=ongoing,
            profile_type=self._profile_type,
        )


_PROFILE_KINDS = {"rectangular": PROFILE_RECTANGULAR, "triangular": PROFILE_TRIANGULAR,
                  "trapezoidal": PROFILE_TRAPEZOIDAL}
