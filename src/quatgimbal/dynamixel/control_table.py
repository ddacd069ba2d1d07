"""Control tables of the X-series servos, as data: the one home of register addresses and model names.

Addresses, sizes, access, initial values and ranges are the ROBOTIS e-manual's control
tables for XM430-W350, XL430-W250 and XL330-M288 (Protocol 2.0 firmware). An item's
``low``/``high`` is its own value range: a write outside it gets a Data Range Error (4).
``limit`` names the items that bound a goal value (e.g. Goal Position between Min and Max
Position Limit in Position Control Mode): a write outside them gets a Data Limit Error (6),
the e-manual's "outside of the Limit value". EEPROM items are writable only with torque off
(else Access Error 7), read-only items never (Access Error 7).

Units (per model, e-manual): position 4096 ticks per revolution; velocity 0.229 rev/min;
profile acceleration 214.577 rev/min² (velocity-based profile) or ms (time-based); current
2.69 mA (XM430) or 1 mA (XL330) per unit; XL430 reports Present Load in 0.1 % instead.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from functools import cached_property

from ..errors import ConfigError
from ..servo import ACCELERATION_UNIT, PWM_FULL_SCALE, SERVO_SPECS
from ..servo import TICKS_PER_TURN as TICKS_PER_REV  # noqa: F401 (the emulator's name for it)
#: Present/Goal Velocity unit: 0.229 rev/min in rad/s.
from ..servo import VELOCITY_UNIT as VELOCITY_UNIT_RAD_S  # noqa: F401 (the emulator's name for it)

EEPROM = "EEPROM"
RAM = "RAM"
READ = "R"
READ_WRITE = "RW"

#: Register addresses (X series, Protocol 2.0), for the host side; the emulator reads the
#: whole tables below. Where items are read or written as a block, the first item's
#: address names the block (the comment says what follows).
MODEL_NUMBER = 0
MODEL_INFORMATION = 2  # 4 bytes: the servo's serial data where the firmware fills it
FIRMWARE_VERSION = 6
ID = 7
BAUD_RATE = 8
RETURN_DELAY_TIME = 9
DRIVE_MODE = 10
OPERATING_MODE = 11
HOMING_OFFSET = 20
MAX_POSITION_LIMIT = 48  # followed by Min Position Limit at 52
MIN_POSITION_LIMIT = 52
TORQUE_ENABLE = 64
STATUS_RETURN_LEVEL = 68
HARDWARE_ERROR_STATUS = 70
POSITION_GAINS = 80  # Position D, I, P Gain (2 bytes each)
FEEDFORWARD_GAINS = 88  # Feedforward 2nd, 1st Gain (2 bytes each)
BUS_WATCHDOG = 98
PROFILE = 108  # Profile Acceleration, Profile Velocity (4 bytes each)
GOAL_POSITION = 116
PRESENT_CURRENT = 126  # Present Load on the XL430
PRESENT_VELOCITY = 128
PRESENT_POSITION = 132
PRESENT_INPUT_VOLTAGE = 144  # 0.1 V
PRESENT_TEMPERATURE = 146

#: Model numbers of common Protocol 2.0 servos (e-manual control tables), for messages and
#: scans. ``MODEL_NAMES`` (below) are the models with a full control table here.
KNOWN_MODELS = {
    1000: "XH430-W210", 1010: "XH430-W350", 1020: "XM430-W350", 1030: "XM430-W210",
    1060: "XL430-W250", 1070: "XC430-W150", 1080: "XC430-W240", 1090: "2XL430-W250",
    1120: "XM540-W270", 1130: "XM540-W150", 1190: "XL330-M077", 1200: "XL330-M288",
}
MODEL_NUMBERS = {name: number for number, name in KNOWN_MODELS.items()}


def model_name(number: int) -> str:
    """The model name of a model number, or "model N" if unknown."""
    return KNOWN_MODELS.get(number, f"model {number}")


#: Baud Rate (8) codes of the X series; XL330 stops at 6.
BAUD_RATES = {0: 9600, 1: 57600, 2: 115200, 3: 1_000_000, 4: 2_000_000, 5: 3_000_000, 6: 4_000_000, 7: 4_500_000}

#: Operating Mode (11) values.
CURRENT_MODE = 0
VELOCITY_MODE = 1
POSITION_MODE = 3
EXTENDED_POSITION_MODE = 4
CURRENT_BASED_POSITION_MODE = 5
PWM_MODE = 16
POSITION_MODES = frozenset({POSITION_MODE, EXTENDED_POSITION_MODE, CURRENT_BASED_POSITION_MODE})

#: Hardware Error Status (70) / Shutdown (63) bits.
HW_INPUT_VOLTAGE = 0x01
HW_OVERHEATING = 0x04
HW_MOTOR_ENCODER = 0x08
HW_ELECTRICAL_SHOCK = 0x10
HW_OVERLOAD = 0x20
HARDWARE_ERROR_BITS = {
    "input_voltage": HW_INPUT_VOLTAGE,
    "voltage": HW_INPUT_VOLTAGE,
    "overheating": HW_OVERHEATING,
    "encoder": HW_MOTOR_ENCODER,
    "motor_encoder": HW_MOTOR_ENCODER,
    "electrical_shock": HW_ELECTRICAL_SHOCK,
    "overload": HW_OVERLOAD,
}

#: Profile Acceleration unit (velocity-based profile): 214.577 rev/min² in rev/s².
ACCELERATION_UNIT_REV_S2 = ACCELERATION_UNIT / (2.0 * math.pi)
EXTENDED_POSITION_RANGE = 1_048_575


@dataclass(frozen=True)
class ControlItem:
    """One control-table item. ``default`` None means "set by the servo" (present values)."""

    address: int
    size: int
    name: str
    access: str
    area: str
    default: int | None = 0
    low: int | None = None
    high: int | None = None
    signed: bool = False
    allowed: frozenset[int] | None = None
    #: (low item, high item) bounding this goal; a leading "-" negates the item's value.
    limit: tuple[str, str] | None = None
    #: Operating modes in which ``limit`` applies (None: every mode).
    limit_modes: frozenset[int] | None = None
    #: A goal value: read-only while the Bus Watchdog has expired.
    goal: bool = False

    @property
    def end(self) -> int:
        return self.address + self.size

    @property
    def writable(self) -> bool:
        return self.access == READ_WRITE


@dataclass(frozen=True)
class IndirectBlock:
    """Indirect Address ``first_number``.. at ``address_start`` (2 bytes each) mapping
    Indirect Data at ``data_start`` (1 byte each)."""

    first_number: int
    count: int
    address_start: int
    data_start: int


@dataclass(frozen=True)
class ModelSpec:
    """Everything model-specific the emulator needs: control table plus motor figures."""

    name: str
    model_number: int
    firmware_version: int
    items: tuple[ControlItem, ...]
    indirect_blocks: tuple[IndirectBlock, ...]
    #: Lowest firmware that answers Fast Sync Read / Fast Bulk Read.
    fast_read_min_firmware: int
    max_baud_code: int
    #: Present Current unit in A, or None when the model reports Present Load (0.1 %).
    current_unit_a: float | None
    stall_current_a: float
    ambient_temperature_c: int = 30

    # Datasheet figures: one table for the whole project, quatgimbal.servo.SERVO_SPECS.
    @property
    def stall_torque_nm(self) -> float:
        return SERVO_SPECS[self.name].stall_torque

    @property
    def no_load_speed_rad_s(self) -> float:
        return SERVO_SPECS[self.name].no_load_speed

    @property
    def nominal_voltage_v(self) -> float:
        return SERVO_SPECS[self.name].voltage

    @cached_property
    def table_size(self) -> int:
        return max(item.end for item in self.items)

    @cached_property
    def by_name(self) -> dict[str, ControlItem]:
        return {item.name: item for item in self.items}

    @cached_property
    def byte_owner(self) -> tuple[ControlItem | None, ...]:
        """For every address, the item that byte belongs to (None for reserved gaps)."""
        owners: list[ControlItem | None] = [None] * self.table_size
        for item in self.items:
            for addr in range(item.address, item.end):
                if owners[addr] is not None:
                    raise AssertionError(f"{self.name}: {item.name} overlaps {owners[addr].name}")
                owners[addr] = item
        return tuple(owners)

    @cached_property
    def indirect_map(self) -> dict[int, int]:
        """Indirect Data address -> address of its Indirect Address item."""
        mapping = {}
        for block in self.indirect_blocks:
            for k in range(block.count):
                mapping[block.data_start + k] = block.address_start + 2 * k
        return mapping

    @property
    def supports_fast_read(self) -> bool:
        return self.firmware_version >= self.fast_read_min_firmware

    @property
    def has_current(self) -> bool:
        return self.current_unit_a is not None

    def item(self, name: str) -> ControlItem:
        try:
            return self.by_name[name]
        except KeyError:
            raise KeyError(f"{self.name} has no control-table item {name!r}") from None

    def baud_rate(self, code: int) -> int:
        return BAUD_RATES[code]

    def baud_code(self, baud: int) -> int:
        for code, value in BAUD_RATES.items():
            if value == baud and code <= self.max_baud_code:
                return code
        valid = ", ".join(str(BAUD_RATES[c]) for c in range(self.max_baud_code + 1))
        raise ConfigError(f"{self.name} cannot run at {baud} baud: use one of {valid}")

    def with_identity(self, model_number: int | None = None, firmware_version: int | None = None) -> ModelSpec:
        """The same table reporting another model number / firmware (e.g. the e-manual's
        XM430-W210 examples: model 1030, firmware 38)."""
        changes = {}
        if model_number is not None:
            changes["model_number"] = model_number
        if firmware_version is not None:
            changes["firmware_version"] = firmware_version
        return dataclasses.replace(self, **changes)


def _indirect_items(blocks: tuple[IndirectBlock, ...], table_end: int) -> list[ControlItem]:
    items = []
    for block in blocks:
        for k in range(block.count):
            n = block.first_number + k
            items.append(ControlItem(block.address_start + 2 * k, 2, f"Indirect Address {n}", READ_WRITE, RAM,
                                     default=block.data_start + k, low=64, high=table_end - 1))
            items.append(ControlItem(block.data_start + k, 1, f"Indirect Data {n}", READ_WRITE, RAM,
                                     default=0, low=0, high=255))
    return items


def _x_series_items(
    *,
    model_number: int,
    max_baud_code: int,
    operating_modes: frozenset[int],
    temperature_limit: int,
    voltage_range: tuple[int, int],
    current_limit: int | None,
    velocity_limit: tuple[int, int],
    shutdown: int,
    gains: dict[str, int],
    protocol_range: tuple[int, int],
    indirect_blocks: tuple[IndirectBlock, ...],
    pwm_slope: bool,
) -> tuple[ControlItem, ...]:
    """The X-series layout; the arguments are where the three models differ."""
    r, rw = READ, READ_WRITE
    vmin, vmax = voltage_range
    items = [
        ControlItem(0, 2, "Model Number", r, EEPROM, default=model_number),
        ControlItem(2, 4, "Model Information", r, EEPROM, default=0),
        ControlItem(6, 1, "Firmware Version", r, EEPROM, default=None),
        ControlItem(7, 1, "ID", rw, EEPROM, default=1, low=0, high=252),
        ControlItem(8, 1, "Baud Rate", rw, EEPROM, default=1, low=0, high=max_baud_code),
        ControlItem(9, 1, "Return Delay Time", rw, EEPROM, default=250, low=0, high=254),
        ControlItem(10, 1, "Drive Mode", rw, EEPROM, default=0, low=0, high=13),
        ControlItem(11, 1, "Operating Mode", rw, EEPROM, default=POSITION_MODE, allowed=operating_modes),
        ControlItem(12, 1, "Secondary ID", rw, EEPROM, default=255, low=0, high=255),
        # Protocol 1.0 is not emulated: only 2 is accepted (see README).
        ControlItem(13, 1, "Protocol Type", rw, EEPROM, default=2, low=protocol_range[0], high=protocol_range[1]),
        ControlItem(20, 4, "Homing Offset", rw, EEPROM, default=0, low=-1_044_479, high=1_044_479, signed=True),
        ControlItem(24, 4, "Moving Threshold", rw, EEPROM, default=10, low=0, high=1023),
        ControlItem(31, 1, "Temperature Limit", rw, EEPROM, default=temperature_limit, low=0, high=100),
        ControlItem(32, 2, "Max Voltage Limit", rw, EEPROM, default=vmax, low=vmin, high=vmax),
        ControlItem(34, 2, "Min Voltage Limit", rw, EEPROM, default=vmin, low=vmin, high=vmax),
        ControlItem(36, 2, "PWM Limit", rw, EEPROM, default=PWM_FULL_SCALE, low=0, high=PWM_FULL_SCALE),
    ]
    if current_limit is not None:
        items.append(ControlItem(38, 2, "Current Limit", rw, EEPROM, default=current_limit, low=0, high=current_limit))
    items += [
        ControlItem(44, 4, "Velocity Limit", rw, EEPROM, default=velocity_limit[0], low=0, high=velocity_limit[1]),
        ControlItem(48, 4, "Max Position Limit", rw, EEPROM, default=4095, low=0, high=4095),
        ControlItem(52, 4, "Min Position Limit", rw, EEPROM, default=0, low=0, high=4095),
        ControlItem(60, 1, "Startup Configuration", rw, EEPROM, default=0, low=0, high=3),
    ]
    if pwm_slope:
        items.append(ControlItem(62, 1, "PWM Slope", rw, EEPROM, default=140, low=1, high=255))
    items += [
        ControlItem(63, 1, "Shutdown", rw, EEPROM, default=shutdown, low=0, high=255),
        ControlItem(64, 1, "Torque Enable", rw, RAM, default=0, low=0, high=1),
        ControlItem(65, 1, "LED", rw, RAM, default=0, low=0, high=1),
        ControlItem(68, 1, "Status Return Level", rw, RAM, default=2, low=0, high=2),
        ControlItem(69, 1, "Registered Instruction", r, RAM, default=0),
        ControlItem(70, 1, "Hardware Error Status", r, RAM, default=0),
        ControlItem(76, 2, "Velocity I Gain", rw, RAM, default=gains["vel_i"], low=0, high=16383),
        ControlItem(78, 2, "Velocity P Gain", rw, RAM, default=gains["vel_p"], low=0, high=16383),
        ControlItem(80, 2, "Position D Gain", rw, RAM, default=gains["pos_d"], low=0, high=16383),
        ControlItem(82, 2, "Position I Gain", rw, RAM, default=gains["pos_i"], low=0, high=16383),
        ControlItem(84, 2, "Position P Gain", rw, RAM, default=gains["pos_p"], low=0, high=16383),
        ControlItem(88, 2, "Feedforward 2nd Gain", rw, RAM, default=0, low=0, high=16383),
        ControlItem(90, 2, "Feedforward 1st Gain", rw, RAM, default=0, low=0, high=16383),
        # Range 0..127 and the expired state -1 (0xFF) set by the servo itself.
        ControlItem(98, 1, "Bus Watchdog", rw, RAM, default=0, low=0, high=127, signed=True),
        ControlItem(100, 2, "Goal PWM", rw, RAM, default=PWM_FULL_SCALE, low=-PWM_FULL_SCALE, high=PWM_FULL_SCALE,
                    signed=True, limit=("-PWM Limit", "PWM Limit"), goal=True),
    ]
    if current_limit is not None:
        items.append(ControlItem(102, 2, "Goal Current", rw, RAM, default=current_limit, low=-current_limit,
                                 high=current_limit, signed=True, limit=("-Current Limit", "Current Limit"), goal=True))
    items += [
        ControlItem(104, 4, "Goal Velocity", rw, RAM, default=0, low=-velocity_limit[1], high=velocity_limit[1],
                    signed=True, limit=("-Velocity Limit", "Velocity Limit"), goal=True),
        ControlItem(108, 4, "Profile Acceleration", rw, RAM, default=0, low=0, high=32767),
        ControlItem(112, 4, "Profile Velocity", rw, RAM, default=0, low=0, high=32767),
        ControlItem(116, 4, "Goal Position", rw, RAM, default=None, low=-EXTENDED_POSITION_RANGE,
                    high=EXTENDED_POSITION_RANGE, signed=True, limit=("Min Position Limit", "Max Position Limit"),
                    limit_modes=frozenset({POSITION_MODE}), goal=True),
        ControlItem(120, 2, "Realtime Tick", r, RAM, default=None),
        ControlItem(122, 1, "Moving", r, RAM, default=0),
        ControlItem(123, 1, "Moving Status", r, RAM, default=0),
        ControlItem(124, 2, "Present PWM", r, RAM, default=None, signed=True),
        ControlItem(126, 2, "Present Current" if current_limit is not None else "Present Load", r, RAM,
                    default=None, signed=True),
        ControlItem(128, 4, "Present Velocity", r, RAM, default=None, signed=True),
        ControlItem(132, 4, "Present Position", r, RAM, default=None, signed=True),
        ControlItem(136, 4, "Velocity Trajectory", r, RAM, default=None, signed=True),
        ControlItem(140, 4, "Position Trajectory", r, RAM, default=None, signed=True),
        ControlItem(144, 2, "Present Input Voltage", r, RAM, default=None),
        ControlItem(146, 1, "Present Temperature", r, RAM, default=None),
        ControlItem(147, 1, "Backup Ready", r, RAM, default=0),
    ]
    table_end = max(b.data_start + b.count for b in indirect_blocks)
    items += _indirect_items(indirect_blocks, table_end)
    return tuple(sorted(items, key=lambda item: item.address))


_X430_INDIRECT = (IndirectBlock(1, 28, 168, 224), IndirectBlock(29, 28, 578, 634))
_XL330_INDIRECT = (IndirectBlock(1, 20, 168, 208),)


def _position_gains(model: str) -> dict:
    """Factory Position D/I/P gains, from the project's datasheet table."""
    spec = SERVO_SPECS[model]
    return {"pos_d": spec.default_d_gain, "pos_i": 0, "pos_p": spec.default_p_gain}


def _xm430_w350() -> ModelSpec:
    modes = frozenset({0, 1, 3, 4, 5, 16})
    items = _x_series_items(
        model_number=1020, max_baud_code=7, operating_modes=modes, temperature_limit=80,
        voltage_range=(95, 160), current_limit=1193, velocity_limit=(200, 1023), shutdown=52,
        gains={"vel_i": 1920, "vel_p": 100, **_position_gains("XM430-W350")},
        protocol_range=(2, 2), indirect_blocks=_X430_INDIRECT, pwm_slope=False)
    return ModelSpec("XM430-W350", 1020, 48, items, _X430_INDIRECT, fast_read_min_firmware=45, max_baud_code=7,
                     current_unit_a=0.00269, stall_current_a=2.3)


def _xl430_w250() -> ModelSpec:
    modes = frozenset({1, 3, 4, 16})
    items = _x_series_items(
        model_number=1060, max_baud_code=7, operating_modes=modes, temperature_limit=72,
        voltage_range=(60, 140), current_limit=None, velocity_limit=(265, 1023), shutdown=52,
        gains={"vel_i": 1000, "vel_p": 100, **_position_gains("XL430-W250")},
        protocol_range=(2, 2), indirect_blocks=_X430_INDIRECT, pwm_slope=False)
    return ModelSpec("XL430-W250", 1060, 48, items, _X430_INDIRECT, fast_read_min_firmware=45, max_baud_code=7,
                     current_unit_a=None, stall_current_a=1.4)


def _xl330_m288() -> ModelSpec:
    modes = frozenset({0, 1, 3, 4, 5, 16})
    items = _x_series_items(
        model_number=1200, max_baud_code=6, operating_modes=modes, temperature_limit=70,
        voltage_range=(31, 70), current_limit=1750, velocity_limit=(445, 2047), shutdown=53,
        gains={"vel_i": 1600, "vel_p": 180, **_position_gains("XL330-M288")},
        protocol_range=(2, 2), indirect_blocks=_XL330_INDIRECT, pwm_slope=True)
    return ModelSpec("XL330-M288", 1200, 46, items, _XL330_INDIRECT, fast_read_min_firmware=46, max_baud_code=6,
                     current_unit_a=0.001, stall_current_a=1.47)


_FACTORIES = {"XM430-W350": _xm430_w350, "XL430-W250": _xl430_w250, "XL330-M288": _xl330_m288}
MODEL_NAMES = tuple(_FACTORIES)
_CACHE: dict[str, ModelSpec] = {}


def model_spec(name: str | ModelSpec) -> ModelSpec:
    """The :class:`ModelSpec` of ``name`` (case-insensitive), or ``name`` itself if a spec."""
    if isinstance(name, ModelSpec):
        return name
    key = name.strip().upper()
    if key not in _FACTORIES:
        raise ConfigError(f"unknown Dynamixel model {name!r}: the emulator knows {', '.join(MODEL_NAMES)}")
    if key not in _CACHE:
        _CACHE[key] = _FACTORIES[key]()
    return _CACHE[key]
