"""The emulator's digital twin: emulated servos whose shafts are the MuJoCo gimbal's joints.

``quatgimbal emulate --config configs/dxl-3axis-xm430.toml`` serves one emulated servo per
configured joint; each servo's plant is that joint of one shared MuJoCo model (the config's
``backend.twin_model``), stepped on the emulator's clock. So a host that drives the
emulated bus (``quatgimbal run --config ... --port /dev/pts/N``, or any Dynamixel program)
moves the same physics the simulator backend does: payload mass, imbalance, gravity and the
servo model (profile, P gain, feedforward, tick quantization) included.

Raw servo ticks are the physical mounting: joint angle = direction · (ticks − zero offset)
· 2π / 4096, with the config's zero offset and direction (what a real gimbal's horns and
brackets fix). The twin's physics starts with the config's gains; the backend writes the same
values; a host that writes others (e.g. ``quatgimbal identify``) changes the twin's servo like
a real one, and is reported in ``TwinGimbal.gain_writes``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from ..errors import ConfigError
from .plant import TICKS_PER_RAD, PlantState, velocity_mode_goal


def twin_sim_config(cfg):
    """The sim config of a Dynamixel config's twin: same joints, payload and safety, the
    MuJoCo model ``backend.twin_model``."""
    from ..config import BackendConfig

    if cfg.backend.kind != "dynamixel":
        raise ConfigError(f"{cfg.path}: backend.kind: the twin emulates a Dynamixel config, got "
                          f"{cfg.backend.kind!r}")
    model = cfg.backend.twin_model
    if model is None:
        raise ConfigError(f"{cfg.path}: backend.twin_model: missing; name the MuJoCo scene of this gimbal "
                          f"(e.g. \"../sim/gimbal3_xm430/scene.xml\") or emulate free servos with --ids")
    if not Path(model).is_file():
        raise ConfigError(f"{cfg.path}: backend.twin_model: MJCF file {model} does not exist (the path is "
                          f"relative to the config file)")
    return dataclasses.replace(cfg, backend=BackendConfig(kind="sim", model=Path(model)))


class TwinGimbal:
    """One MuJoCo gimbal shared by the emulated servos; sim time = emulator time − origin."""

    def __init__(self, cfg):
        from ..sim.backend import SimGimbal

        self.config = cfg
        self.sim = SimGimbal(twin_sim_config(cfg))
        self.index_of = {j.servo.id: i for i, j in enumerate(cfg.joints)}
        self.origin: float | None = None
        self.gain_writes: dict[int, tuple] = {}

    def advance_to(self, t: float) -> None:
        if self.origin is None:
            self.origin = t
        sim_t = t - self.origin
        if sim_t > self.sim.now():
            self.sim.wait_until(sim_t)

    def plant_factory(self, spec, servo_id: int, now: float) -> "TwinPlant":
        if servo_id not in self.index_of:
            raise ConfigError(f"{self.config.path}: no joint has servo ID {servo_id}")
        self.advance_to(now)
        return TwinPlant(self, self.index_of[servo_id], spec)


class TwinPlant:
    """The emulator ``Plant`` of one joint of a :class:`TwinGimbal`."""

    def __init__(self, twin: TwinGimbal, index: int, spec):
        self.twin, self.index, self.spec = twin, index, spec
        self.servo = twin.sim.servos[index]
        self._profile_type = 0
        twin.sim.servo_torque(index, False)  # a servo powers up with Torque Enable = 0: the joint is free

    def reset(self, position_ticks: float, t: float) -> None:
        """A reboot or Clear: the shaft stays where it physically is; the goal follows it."""
        self.advance_to(t)
        self.twin.sim.servo_goal(self.index, round(self.twin.sim.servo_present(self.index)[0]))

    def set_torque(self, enabled: bool, t: float) -> None:
        self.advance_to(t)
        self.twin.sim.servo_torque(self.index, enabled)

    def set_gains(self, position_p: int, position_i: int, position_d: int,
                  feedforward_1st: int, feedforward_2nd: int) -> None:
        written = (position_p, position_i, position_d, feedforward_1st, feedforward_2nd)
        s = self.servo.settings
        if written != (s.p_gain, s.i_gain, s.d_gain, s.feedforward_1st_gain, s.feedforward_2nd_gain):
            self.twin.gain_writes[self.index] = written
            self.twin.sim.set_servo_settings(self.index, dataclasses.replace(
                s, p_gain=position_p, i_gain=position_i, d_gain=position_d,
                feedforward_1st_gain=feedforward_1st, feedforward_2nd_gain=feedforward_2nd))

    def set_goal(self, goal_ticks: float, profile_velocity: int, profile_acceleration: int, *,
                 time_based: bool, t: float) -> None:
        from ..servo import with_profile

        self.advance_to(t)
        settings = with_profile(self.servo.settings, profile_velocity, profile_acceleration, time_based)
        self.twin.sim.servo_goal(self.index, round(goal_ticks), settings)

    def set_velocity_goal(self, goal_velocity: int, profile_acceleration: int, *, t: float) -> None:
        """Velocity Control Mode as the servo model has it (``velocity_mode_goal``): the joint
        turns at ``|goal_velocity|`` until Goal Velocity 0 or its stop in the MuJoCo model."""
        if goal_velocity == 0:
            self.stop(t)
            return
        self.advance_to(t)
        here = self.servo.profile_at(self.twin.sim.now())[0]
        self.set_goal(velocity_mode_goal(here, goal_velocity), abs(goal_velocity), profile_acceleration,
                      time_based=False, t=t)

    def stop(self, t: float) -> None:
        self.reset(0.0, t)

    def turn_by_hand(self, ticks: float, t: float) -> None:
        """A hand turns this joint (torque off) by ``ticks`` of its servo."""
        self.advance_to(t)
        direction = self.twin.config.joints[self.index].servo.direction
        self.twin.sim.turn_joint_by_hand(self.index, ticks / (direction * TICKS_PER_RAD))

    def advance_to(self, t: float) -> None:
        self.twin.advance_to(t)

    def present(self) -> PlantState:
        ticks, velocity, torque = self.twin.sim.servo_present(self.index)
        t = self.twin.sim.now()
        traj_pos, traj_vel, _ = self.servo.profile_at(t)
        spec = self.spec
        return PlantState(
            position_ticks=ticks, velocity_rad_s=velocity,
            current_a=torque / spec.stall_torque_nm * spec.stall_current_a,
            trajectory_position_ticks=traj_pos, trajectory_velocity_rad_s=traj_vel / TICKS_PER_RAD,
            profile_ongoing=t < self.servo.profile_end(t), profile_type=self._profile_type)


def twin_emulator_options(cfg):
    """``(ids, model, options)`` for ``run_emulator`` / ``Emulator``: the config's servos
    with the MuJoCo twin as their plants."""
    models = {j.servo.model for j in cfg.joints}
    if len(models) != 1:
        raise ConfigError(f"{cfg.path}: joints[*].servo.model: the twin emulates one servo model per bus, "
                          f"got {sorted(models)}")
    twin = TwinGimbal(cfg)
    ids = [j.servo.id for j in cfg.joints]
    return ids, models.pop(), {"plant_factory": twin.plant_factory}
