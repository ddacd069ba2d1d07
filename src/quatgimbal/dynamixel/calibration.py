"""Calibration of a Dynamixel gimbal: each joint's zero offset and direction, measured.

Behind ``quatgimbal calibrate``. With the torque off the user holds the gimbal at its
home pose (camera level, looking along the base's x): each servo's Present Position
becomes its joint's ``zero_offset_ticks``. Then the user turns every joint a little in its
positive direction (right-hand rule about the joint axis) and the sign of the change
becomes its ``direction``. The result goes into a calibration file next to the config
(:func:`quatgimbal.config.calibration_path`), which the config loader applies; the
user's config is never rewritten.

Before reading, every servo is put in the state the backend runs it in (Drive Mode 0,
Homing Offset 0, Operating Mode 3), so the ticks read here are the ticks a run uses.
A calibration whose limits do not fit within one turn of Position Control Mode is refused
with what to change. Register addresses come from :mod:`.control_table`. The figures
``quatgimbal check`` needs from the servos (supply voltage, effort in N·m) are at the end.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import BackendError, ConfigError
from ..servo import RAD_PER_TICK, TICKS_PER_TURN
from ..servo import units
from .bus import Bus
from .control_table import DRIVE_MODE, FIRMWARE_VERSION, HOMING_OFFSET, MODEL_INFORMATION, MODEL_NUMBERS, \
    OPERATING_MODE, POSITION_MODE, PRESENT_INPUT_VOLTAGE, PRESENT_POSITION, TORQUE_ENABLE, model_name, model_spec

if TYPE_CHECKING:
    from ..config import GimbalConfig

#: A joint must be turned at least this far (ticks, ~2 deg) for its direction to count.
MIN_TURN_TICKS = 23


@dataclass(frozen=True)
class JointCalibration:
    """One joint's measured zero (raw ticks at 0 rad) and direction, with its servo's identity."""

    joint: str
    servo_id: int
    model: str
    firmware: int
    model_information: int
    zero_offset_ticks: int
    direction: int


@dataclass(frozen=True)
class Calibration:
    """A whole gimbal's calibration, as written to its calibration file."""

    config: Path
    date: str
    joints: tuple[JointCalibration, ...]


class CalibrationBus:
    """The configured servos, released for calibration (torque off, raw-tick state).

    Entering it (``with CalibrationBus(cfg, port) as bus:``) pings each servo (model check),
    reads its identity (``identity``: {joint: (firmware, Model Information)}), switches its
    torque off and sets Drive Mode 0, Homing Offset 0 and Operating Mode 3 where they
    differ; ``changes`` says what was set. The torque stays off on leaving (the user holds
    the gimbal).
    """

    def __init__(self, cfg: "GimbalConfig", port: str | None = None):
        if cfg.backend.kind != "dynamixel":
            raise ConfigError(f"{cfg.path}: backend.kind is {cfg.backend.kind!r}; calibration needs a Dynamixel config")
        backend = cfg.backend
        self.cfg = cfg
        self.bus = Bus(port or backend.port, backend.baud, latency_timer_ms=backend.latency_timer_ms,
                       retries=backend.retries, labels={j.servo.id: j.name for j in cfg.joints})
        self.identity: dict[str, tuple[int, int]] = {}
        self.changes: list[str] = []

    def __enter__(self) -> "CalibrationBus":
        self.bus.open()
        try:
            for index, joint in enumerate(self.cfg.joints):
                self._release(index, joint)
        except BaseException:
            self.bus.close()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.bus.close()

    def _release(self, index: int, joint) -> None:
        bus, servo_id = self.bus, joint.servo.id
        number = bus.ping(servo_id)
        if number != MODEL_NUMBERS[joint.servo.model]:
            raise BackendError(f"{bus.label(servo_id)}: {self.cfg.path} (joints[{index}].servo.model) expects an "
                               f"{joint.servo.model}, but the servo {bus.where()} is an {model_name(number)}: fix "
                               f"the config, or run `quatgimbal setup` to give each servo its joint's ID")
        firmware = bus.read_int(servo_id, FIRMWARE_VERSION, 1, "a read of Firmware Version (6)")
        information = bus.read_int(servo_id, MODEL_INFORMATION, 4, "a read of Model Information (2)")
        self.identity[joint.name] = (firmware, information)
        bus.write(servo_id, TORQUE_ENABLE, 1, 0, "Torque Enable = 0")
        for address, size, value, name in ((DRIVE_MODE, 1, 0, "Drive Mode (10)"),
                                           (HOMING_OFFSET, 4, 0, "Homing Offset (20)"),
                                           (OPERATING_MODE, 1, POSITION_MODE, "Operating Mode (11)")):
            found = bus.read_int(servo_id, address, size, f"a read of {name}", is_signed=True)
            if found != value:
                bus.write(servo_id, address, size, value, f"{name} = {value}")
                self.changes.append(f"{joint.name}: {name} was {found}, set to {value} (as a run sets it)")

    def present_ticks(self) -> dict[str, int]:
        """{joint: Present Position (raw ticks, within one turn)}."""
        return {j.name: self.bus.read_int(j.servo.id, PRESENT_POSITION, 4, "a read of Present Position (132)",
                                          is_signed=True) % TICKS_PER_TURN
                for j in self.cfg.joints}


def turned_by(zero: int, present: int) -> int:
    """Ticks from ``zero`` to ``present``, the short way round (-2048..2047)."""
    return (present - zero + TICKS_PER_TURN // 2) % TICKS_PER_TURN - TICKS_PER_TURN // 2


def directions_from_turn(zeros: dict[str, int], turned: dict[str, int]) -> dict[str, int]:
    """Each joint's direction: the sign of its turn from home (every joint must have
    been turned at least :data:`MIN_TURN_TICKS`, else ConfigError naming it)."""
    directions = {}
    short = []
    for joint, zero in zeros.items():
        delta = turned_by(zero, turned[joint])
        if abs(delta) < MIN_TURN_TICKS:
            short.append(f"{joint} moved {delta} ticks ({math.degrees(delta * RAD_PER_TICK):.1f} deg)")
        directions[joint] = 1 if delta > 0 else -1
    if short:
        raise ConfigError(f"to tell the direction, turn every joint at least "
                          f"{math.degrees(MIN_TURN_TICKS * RAD_PER_TICK):.0f} deg in its positive direction; "
                          f"{', '.join(short)}: run calibrate again")
    return directions


def check_fits_one_turn(cfg: "GimbalConfig", zeros: dict[str, int], directions: dict[str, int]) -> None:
    """Refuse a calibration with which a joint's limits leave the 0..4095 ticks of
    Position Control Mode, saying which limits would fit or how far to re-mount the horn."""
    problems = []
    first, last = units.POSITION_MODE_TICKS
    for index, joint in enumerate(cfg.joints):
        zero, direction = zeros[joint.name], directions[joint.name]
        lo, hi = units.limits_to_ticks(joint.limits, zero, direction)
        if first <= lo and hi <= last:
            continue
        below, above = (zero - first) * RAD_PER_TICK, (last - zero) * RAD_PER_TICK
        fit_lo, fit_hi = (-below, above) if direction > 0 else (-above, below)
        fit_lo, fit_hi = max(fit_lo, joint.limits[0]), min(fit_hi, joint.limits[1])
        problems.append(
            f"{joint.name}: limits_deg [{math.degrees(joint.limits[0]):.1f}, {math.degrees(joint.limits[1]):.1f}] "
            f"with the measured zero {zero} ticks (direction {direction}) need ticks {lo}..{hi}, outside "
            f"{first}..{last}: narrow joints[{index}].limits_deg to within "
            f"[{math.ceil(math.degrees(fit_lo) * 10) / 10:.1f}, {math.floor(math.degrees(fit_hi) * 10) / 10:.1f}], "
            f"or re-mount the horn so home is nearer 2048 ticks (now "
            f"{math.degrees((zero - 2048) * RAD_PER_TICK):+.1f} deg from it)")
    if problems:
        raise ConfigError(f"{cfg.path}: the calibration does not fit one turn (Position Control Mode): "
                          + "; ".join(problems))


def make_calibration(cfg: "GimbalConfig", identity: dict[str, tuple[int, int]], zeros: dict[str, int],
                     directions: dict[str, int]) -> Calibration:
    """A checked :class:`Calibration` (see :func:`check_fits_one_turn`), dated now (UTC)."""
    check_fits_one_turn(cfg, zeros, directions)
    joints = tuple(JointCalibration(j.name, j.servo.id, j.servo.model, identity[j.name][0], identity[j.name][1],
                                    zeros[j.name], directions[j.name]) for j in cfg.joints)
    return Calibration(cfg.path, time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), joints)


def calibration_toml(calibration: Calibration) -> str:
    """The calibration file's text (TOML)."""
    lines = ["# Written by `quatgimbal calibrate`: the measured zero_offset_ticks and direction of",
             f"# {calibration.config.name}, which the config loader applies over the config's own values.",
             "# The config itself is not changed; delete this file to use its values again.",
             f"calibrated = {calibration.date}",
             f'config = "{calibration.config.name}"']
    for j in calibration.joints:
        lines += ["", f"[joints.{j.joint}]",
                  f"servo_id = {j.servo_id}",
                  f'model = "{j.model}"',
                  f"firmware = {j.firmware}",
                  f"model_information = {j.model_information}  # Model Information (2): serial data where filled",
                  f"zero_offset_ticks = {j.zero_offset_ticks}  # Present Position at home "
                  f"({math.degrees((j.zero_offset_ticks - 2048) * RAD_PER_TICK):+.1f} deg from 2048)",
                  f"direction = {j.direction}"]
    return "\n".join(lines) + "\n"


def write_calibration(calibration: Calibration, path: Path) -> Path:
    """Write the calibration file atomically (a temporary file renamed over ``path``)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        tmp.write_text(calibration_toml(calibration))
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise ConfigError(f"{path}: cannot write the calibration file: {exc.strerror}") from None
    return path


# --------------------------------------------------------------------------- figures for check


def supply_voltages(cfg: "GimbalConfig", port: str | None = None) -> list[float]:
    """Present Input Voltage (V) of every configured servo, in joint order."""
    backend = cfg.backend
    bus = Bus(port or backend.port, backend.baud, latency_timer_ms=backend.latency_timer_ms,
              retries=backend.retries, labels={j.servo.id: j.name for j in cfg.joints}).open()
    try:
        return [bus.read_int(j.servo.id, PRESENT_INPUT_VOLTAGE, 2, "a read of Present Input Voltage (144)") / 10.0
                for j in cfg.joints]
    finally:
        bus.close()


def torque_per_effort(model: str) -> float:
    """N·m per unit of the Dynamixel backend's ``effort`` for ``model``: its current (A) or
    load fraction, scaled by the datasheet's stall torque (and stall current)."""
    from .backend import MODELS

    spec = model_spec(model)
    if MODELS[model].effort_kind == "current_A":
        return spec.stall_torque_nm / spec.stall_current_a
    return spec.stall_torque_nm


def effort_resolution(model: str) -> float:
    """One step of the backend's ``effort`` for ``model``, in its own unit (A or fraction)."""
    from .backend import MODELS

    return MODELS[model].effort_unit
