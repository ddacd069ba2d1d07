"""One emulated X-series servo: control-table memory and what each instruction does to it.

The servo is a state machine driven by the bus (:mod:`.emulator`): every method takes the
emulator-clock time ``now`` (s) and returns Protocol 2.0 error numbers
(:class:`~.protocol.ErrorNumber`); the bus builds the status packets. Rules, from the
ROBOTIS e-manual (control tables, Protocol 2.0):

- a write is checked whole before any byte is stored: reserved address -> Access Error (7),
  read-only item or EEPROM item while Torque Enable is 1 -> Access Error (7), a write that
  covers an item only partly -> Data Length Error (5), a value outside the item's range ->
  Data Range Error (4), a goal outside its limit items (e.g. Goal Position outside Min/Max
  Position Limit in Position Control Mode) -> Data Limit Error (6), a goal while the Bus
  Watchdog has expired -> Data Range Error (4);
- Indirect Data n reads and writes the byte Indirect Address n points to;
- Present Position = Actual Position + Homing Offset, with the Drive Mode reverse bit
  inverting actual direction (the offset's sign is not reversed);
- Hardware Error Status bits latch until Reboot; an error in the Shutdown mask turns the
  torque off and keeps it off; the Alert bit (0x80) is in every status while any is set;
- the Bus Watchdog (1..127 x 20 ms) runs only with torque on; on expiry the servo stops,
  the item reads -1 (0xFF) and goal writes are refused until 0 is written.

The motion comes from a :class:`~.plant.Plant` (``ServoModelPlant`` by default).
"""

from __future__ import annotations

import enum

from ..dynamixel.control_table import (
    BAUD_RATES,
    EEPROM,
    POSITION_MODE,
    POSITION_MODES,
    PWM_FULL_SCALE,
    TICKS_PER_REV,
    VELOCITY_MODE,
    VELOCITY_UNIT_RAD_S,
    ControlItem,
    ModelSpec,
    model_spec,
)
from ..errors import ConfigError
from .plant import IdealProfilePlant, Plant, PlantState, ServoModelPlant
from ..dynamixel.protocol import ALERT_BIT, MAX_LENGTH_FIELD, ErrorNumber, Instruction

__all__ = ["EmulatedServo", "IdealProfilePlant", "Plant", "PlantState", "ServoModelPlant", "StatusLevel"]

CLEAR_MULTI_TURN_PARAMS = bytes((0x01, 0x44, 0x58, 0x4C, 0x22))
FACTORY_RESET_ALL = 0xFF
FACTORY_RESET_KEEP_ID = 0x01
FACTORY_RESET_KEEP_ID_AND_BAUD = 0x02
#: Longest data a status packet carries (LEN counts INST, ERR and the CRC too).
MAX_READ_LENGTH = MAX_LENGTH_FIELD - 4
WATCHDOG_UNIT_S = 0.020
WATCHDOG_EXPIRED = -1
#: |Goal Position - Present Position| (ticks) under which Moving Status reports In-Position.
IN_POSITION_TICKS = 4
_GAIN_ITEMS = ("Position P Gain", "Position I Gain", "Position D Gain", "Feedforward 1st Gain", "Feedforward 2nd Gain")
_DRIVE_REVERSE = 0x01
_DRIVE_TIME_BASED = 0x04
_DRIVE_TORQUE_ON_BY_GOAL = 0x08
_STARTUP_TORQUE_ON = 0x01


READ_INSTRUCTIONS = frozenset({Instruction.READ, Instruction.SYNC_READ, Instruction.FAST_SYNC_READ,
                               Instruction.BULK_READ, Instruction.FAST_BULK_READ})


class StatusLevel(enum.IntEnum):
    """Status Return Level (68) values."""

    PING_ONLY = 0
    PING_AND_READ = 1
    ALL = 2


class EmulatedServo:
    """The control table and instruction semantics of one servo.

    ``model`` is a model name (``"XM430-W350"``, ``"XL430-W250"``, ``"XL330-M288"``) or a
    :class:`ModelSpec`; ``model_number`` / ``firmware_version`` override what it reports
    (the e-manual's examples use model 1030, firmware 38). ``baud`` sets Baud Rate (8) to
    that rate's code (the factory default is 57600). ``plant`` defaults to a
    :class:`ServoModelPlant` (the project's servo model) at ``initial_position_ticks``
    (actual ticks, turn count included).
    ``boot_time_s`` is how long the servo stays deaf after Reboot / Factory Reset.
    """

    def __init__(self, model: str | ModelSpec = "XM430-W350", servo_id: int = 1, *,
                 plant: Plant | None = None, model_number: int | None = None,
                 firmware_version: int | None = None, baud: int | None = None,
                 initial_position_ticks: float = 2048.0, now: float = 0.0,
                 input_voltage_v: float | None = None, temperature_c: int | None = None,
                 boot_time_s: float = 0.0):
        if not 0 <= servo_id <= 252:
            raise ConfigError(f"servo ID {servo_id} is outside 0..252 (253-255 are not IDs in Protocol 2.0)")
        self.spec = model_spec(model).with_identity(model_number, firmware_version)
        self.plant: Plant = plant if plant is not None else ServoModelPlant(self.spec, initial_position_ticks, now)
        self.input_voltage_v = self.spec.nominal_voltage_v if input_voltage_v is None else input_voltage_v
        self.temperature_c = self.spec.ambient_temperature_c if temperature_c is None else temperature_c
        self.boot_time_s = boot_time_s
        #: False while the servo is unplugged from the bus (it hears nothing, see Emulator.connect).
        self.connected = True
        self.memory = bytearray(self.spec.table_size)
        self._load_defaults(keep=())
        self._store(self.spec.item("ID"), servo_id)
        if baud is not None:
            self._store(self.spec.item("Baud Rate"), self.spec.baud_code(baud))
        self._registered: tuple[int, bytes] | None = None
        self._last_instruction = now
        self._boot_until = now
        self._tick_origin = now
        self._pending_faults: list[tuple[float, int]] = []
        self._now = now
        self._plant_reset(initial_position_ticks, now)
        self._apply_gains()
        self._refresh_present(now)
        self._store(self.spec.item("Goal Position"), self.value("Present Position"))

    # -- identity seen by the bus ---------------------------------------------------
    @property
    def id(self) -> int:
        return self.memory[7]

    @property
    def secondary_id(self) -> int | None:
        value = self.memory[12]
        return value if value <= 252 else None

    @property
    def baud(self) -> int:
        return BAUD_RATES[self.memory[8]]

    @property
    def return_delay_s(self) -> float:
        return self.memory[9] * 2e-6

    @property
    def status_return_level(self) -> int:
        return self.memory[68]

    @property
    def torque_enabled(self) -> bool:
        return self.memory[64] == 1

    @property
    def hardware_error_status(self) -> int:
        return self.memory[70]

    def booting(self, now: float) -> bool:
        return now < self._boot_until

    def answers(self, instruction: int) -> bool:
        """Whether the Status Return Level lets the status of ``instruction`` out."""
        level = self.status_return_level
        if instruction == Instruction.PING:
            return True
        if instruction in READ_INSTRUCTIONS:
            return level >= StatusLevel.PING_AND_READ
        return level >= StatusLevel.ALL

    def error_byte(self, error: int) -> int:
        """``error`` with the Alert bit set while Hardware Error Status is not 0."""
        return error | (ALERT_BIT if self.memory[70] else 0)

    # -- reading values (tests, tools) ------------------------------------------------
    def value(self, name: str) -> int:
        """The current value of item ``name`` (signed items decoded), without refreshing."""
        return self._load(self.spec.item(name))

    def read_value(self, name: str, now: float) -> int:
        """Item ``name`` after bringing the servo up to ``now``."""
        self.update(now)
        return self.value(name)

    # -- time ---------------------------------------------------------------------------
    def update(self, now: float) -> None:
        """Run the servo up to ``now``: latch due faults, the watchdog, present values."""
        if now < self._now:
            now = self._now
        for when, kind in self._due_events(now):
            self.plant.advance_to(when)
            if kind == "watchdog":
                self.plant.stop(when)
                self._store(self.spec.item("Bus Watchdog"), WATCHDOG_EXPIRED)
            else:
                self._latch(kind, when)
        self.plant.advance_to(now)
        self._now = now
        self._refresh_present(now)

    def note_instruction(self, now: float) -> None:
        """An instruction packet reached this servo: feeds the bus watchdog."""
        self._last_instruction = now

    def schedule_hardware_error(self, bits: int, at: float) -> None:
        """Latch Hardware Error Status ``bits`` at emulator time ``at``."""
        self._pending_faults.append((at, bits))
        self._pending_faults.sort()

    def _due_events(self, now: float) -> list[tuple[float, int | str]]:
        events: list[tuple[float, int | str]] = []
        while self._pending_faults and self._pending_faults[0][0] <= now:
            events.append(self._pending_faults.pop(0))
        watchdog = self.value("Bus Watchdog")
        if watchdog > 0 and self.torque_enabled:
            expiry = self._last_instruction + watchdog * WATCHDOG_UNIT_S
            if expiry <= now:
                events.append((max(expiry, self._now), "watchdog"))
        events.sort(key=lambda e: e[0])
        return events

    def _latch(self, bits: int, when: float) -> None:
        self.memory[70] |= bits
        if bits & self.memory[63] and self.torque_enabled:
            self.memory[64] = 0
            self.plant.set_torque(False, when)

    # -- instructions ---------------------------------------------------------------
    def ping_params(self) -> bytes:
        model = self.spec.model_number
        return bytes((model & 0xFF, model >> 8, self.spec.firmware_version))

    def read(self, address: int, length: int, now: float) -> tuple[int, bytes]:
        """(error number, data) for a Read of ``length`` bytes at ``address``.

        Reserved gaps read as 0. A read past the end of the table gets an Access Error with
        zero data of the asked length (so the SDK, which indexes the data, does not crash),
        or no data if that would not fit in a status packet.
        """
        if length == 0:
            return ErrorNumber.DATA_LENGTH, b""
        if address + length > self.spec.table_size:
            return ErrorNumber.ACCESS, bytes(length) if length <= MAX_READ_LENGTH else b""
        self.update(now)
        indirect = self.spec.indirect_map
        data = bytearray(length)
        for k in range(length):
            addr = address + k
            if addr in indirect:
                addr = self._indirect_target(addr)
            data[k] = self.memory[addr]
        return ErrorNumber.NONE, bytes(data)

    def write(self, address: int, data: bytes, now: float) -> int:
        """Write ``data`` at ``address`` (indirect data resolved); returns the error number."""
        self.update(now)
        error, changes = self._check_write(address, data)
        if error:
            return error
        for item, value in changes:
            self._apply(item, value, now)
        return ErrorNumber.NONE

    def reg_write(self, address: int, data: bytes, now: float) -> int:
        """Check and register a write for the next Action (Registered Instruction = 1)."""
        self.update(now)
        error, _ = self._check_write(address, data)
        if error:
            return error
        self._registered = (address, bytes(data))
        self.memory[69] = 1
        return ErrorNumber.NONE

    def action(self, now: float) -> int:
        """Execute the registered write; Instruction Error (2) if nothing is registered."""
        if self._registered is None:
            return ErrorNumber.INSTRUCTION
        address, data = self._registered
        self._registered = None
        self.memory[69] = 0
        return self.write(address, data, now)

    def clear(self, params: bytes, now: float) -> int:
        """Clear (0x10) option 1: drop the multi-turn count; Result Fail while moving."""
        self.update(now)
        if params != CLEAR_MULTI_TURN_PARAMS:
            return ErrorNumber.DATA_RANGE
        if self.memory[122]:
            return ErrorNumber.RESULT_FAIL
        actual = self.plant.present().position_ticks
        self._plant_reset(actual % TICKS_PER_REV, now)
        self._refresh_present(now)
        self._store(self.spec.item("Goal Position"), self.value("Present Position"))
        return ErrorNumber.NONE

    def check_factory_reset(self, option: int) -> int:
        if option not in (FACTORY_RESET_ALL, FACTORY_RESET_KEEP_ID, FACTORY_RESET_KEEP_ID_AND_BAUD):
            return ErrorNumber.DATA_RANGE
        return ErrorNumber.NONE

    def factory_reset(self, option: int, now: float) -> None:
        """Reset the control table (0xFF all, 0x01 all but ID, 0x02 all but ID and baud)."""
        keep = {FACTORY_RESET_ALL: (), FACTORY_RESET_KEEP_ID: ("ID",),
                FACTORY_RESET_KEEP_ID_AND_BAUD: ("ID", "Baud Rate")}[option]
        self._load_defaults(keep=keep)
        self.reboot(now)

    def reboot(self, now: float) -> None:
        """Restart: RAM to initial values (EEPROM kept), errors cleared, one-turn position."""
        self.update(now)
        actual = self.plant.present().position_ticks
        for item in self.spec.items:
            if item.area != EEPROM and item.default is not None:
                self._store(item, item.default)
        self._registered = None
        self._tick_origin = now
        self._boot_until = now + self.boot_time_s
        self._last_instruction = now
        self.plant.set_torque(False, now)
        self._plant_reset(actual % TICKS_PER_REV, now)
        self._apply_gains()
        self._refresh_present(now)
        self._store(self.spec.item("Goal Position"), self.value("Present Position"))
        if self.memory[60] & _STARTUP_TORQUE_ON:
            self._apply(self.spec.item("Torque Enable"), 1, now)

    def turn_by_hand(self, ticks: float, now: float) -> None:
        """A hand turns the free shaft by ``ticks`` actual ticks (as the servo counts them
        before Homing Offset and the reverse bit); refused while the torque holds it."""
        self.update(now)
        if self.torque_enabled:
            raise ConfigError(f"servo ID {self.id} holds its position (Torque Enable = 1): a hand cannot turn it; "
                              f"switch the torque off first")
        turn = getattr(self.plant, "turn_by_hand", None)
        if turn is not None:
            turn(ticks, now)
        else:
            self._plant_reset(self.plant.present().position_ticks + ticks, now)
        self._refresh_present(now)

    # -- write checking ---------------------------------------------------------------
    def _check_write(self, address: int, data: bytes) -> tuple[int, list[tuple[ControlItem, int]]]:
        if not data:
            return ErrorNumber.DATA_LENGTH, []
        if address + len(data) > self.spec.table_size:
            return ErrorNumber.ACCESS, []
        indirect = self.spec.indirect_map
        written = dict(zip(range(address, address + len(data)), data))
        targets: dict[int, int] = {}
        for addr, byte in written.items():
            # Indirect Address items themselves are plain storage; only data is redirected.
            if addr in indirect:
                addr = self._indirect_target(addr, pending=written)
            targets[addr] = byte
        owners = self.spec.byte_owner
        items: dict[int, ControlItem] = {}
        for addr in targets:
            item = owners[addr]
            if item is None:
                return ErrorNumber.ACCESS, []
            items[item.address] = item
        changes: list[tuple[ControlItem, int]] = []
        for item in sorted(items.values(), key=lambda i: i.address):
            if not item.writable or (item.area == EEPROM and self.torque_enabled):
                return ErrorNumber.ACCESS, []
            if any(addr not in targets for addr in range(item.address, item.end)):
                return ErrorNumber.DATA_LENGTH, []
            raw = bytes(targets[a] for a in range(item.address, item.end))
            value = int.from_bytes(raw, "little", signed=item.signed)
            error = self._check_value(item, value)
            if error:
                return error, []
            changes.append((item, value))
        return ErrorNumber.NONE, changes

    def _check_value(self, item: ControlItem, value: int) -> int:
        if item.allowed is not None and value not in item.allowed:
            return ErrorNumber.DATA_RANGE
        if item.low is not None and not item.low <= value <= item.high:
            return ErrorNumber.DATA_RANGE
        if item.goal and self.value("Bus Watchdog") == WATCHDOG_EXPIRED:
            return ErrorNumber.DATA_RANGE
        if item.limit is not None and (item.limit_modes is None or self.memory[11] in item.limit_modes):
            low, high = (self._limit_value(name) for name in item.limit)
            if not low <= value <= high:
                return ErrorNumber.DATA_LIMIT
        return ErrorNumber.NONE

    def _limit_value(self, name: str) -> int:
        if name.startswith("-"):
            return -self.value(name[1:])
        return self.value(name)

    def _indirect_target(self, data_address: int, pending: dict[int, int] | None = None) -> int:
        """Address Indirect Data at ``data_address`` maps to (``pending``: bytes being written
        in the same packet, so a packet that sets an Indirect Address uses the new value)."""
        address_item = self.spec.indirect_map[data_address]
        if pending and address_item in pending and address_item + 1 in pending:
            return pending[address_item] | (pending[address_item + 1] << 8)
        return self.memory[address_item] | (self.memory[address_item + 1] << 8)

    # -- applying writes ----------------------------------------------------------------
    def _apply(self, item: ControlItem, value: int, now: float) -> None:
        name = item.name
        if name == "Torque Enable":
            self._set_torque(bool(value), now)
            return
        if name == "Goal Position" and not self.torque_enabled and self.memory[10] & _DRIVE_TORQUE_ON_BY_GOAL:
            self._set_torque(True, now)
        self._store(item, value)
        if name == "Goal Position":
            self._command_position(now)
        elif name == "Goal Velocity":
            self._command_velocity(now)
        elif name in _GAIN_ITEMS:
            self._apply_gains()
        elif name == "Operating Mode" and value == POSITION_MODE:
            self._wrap_to_one_turn(now)
        self._refresh_present(now)

    def _set_torque(self, enabled: bool, now: float) -> None:
        if enabled == self.torque_enabled:
            return
        if enabled and self.memory[70] & self.memory[63]:
            return  # a latched shutdown error keeps the torque off until Reboot
        self.memory[64] = int(enabled)
        self.plant.set_torque(enabled, now)
        if enabled:
            if self.memory[11] == POSITION_MODE:
                self._wrap_to_one_turn(now)
            self._refresh_present(now)
            self._store(self.spec.item("Goal Position"), self.value("Present Position"))
            if self.memory[11] == VELOCITY_MODE:
                self._command_velocity(now)

    def _command_position(self, now: float) -> None:
        if not self.torque_enabled or self.memory[11] not in POSITION_MODES:
            return
        goal = self.value("Goal Position")
        actual_goal = self._direction() * (goal - self.value("Homing Offset"))
        self.plant.set_goal(actual_goal, self.value("Profile Velocity"), self.value("Profile Acceleration"),
                            time_based=bool(self.memory[10] & _DRIVE_TIME_BASED), t=now)

    def _command_velocity(self, now: float) -> None:
        if not self.torque_enabled or self.memory[11] != VELOCITY_MODE:
            return
        self.plant.set_velocity_goal(self._direction() * self.value("Goal Velocity"),
                                     self.value("Profile Acceleration"), t=now)

    def _wrap_to_one_turn(self, now: float) -> None:
        actual = self.plant.present().position_ticks
        if not 0 <= actual < TICKS_PER_REV:
            self._plant_reset(actual % TICKS_PER_REV, now)

    def _plant_reset(self, actual_ticks: float, now: float) -> None:
        self.plant.reset(actual_ticks, now)

    def _apply_gains(self) -> None:
        self.plant.set_gains(*(self.value(name) for name in _GAIN_ITEMS))

    def _direction(self) -> int:
        return -1 if self.memory[10] & _DRIVE_REVERSE else 1

    # -- present values -------------------------------------------------------------------
    def _refresh_present(self, now: float) -> None:
        state = self.plant.present()
        sign = self._direction()
        offset = self.value("Homing Offset")
        present_position = round(sign * state.position_ticks) + offset
        velocity = round(sign * state.velocity_rad_s / VELOCITY_UNIT_RAD_S)
        trajectory_position = state.position_ticks if state.trajectory_position_ticks is None \
            else state.trajectory_position_ticks
        trajectory_velocity = state.velocity_rad_s if state.trajectory_velocity_rad_s is None \
            else state.trajectory_velocity_rad_s
        spec = self.spec
        self._store(spec.item("Present Position"), present_position)
        self._store(spec.item("Present Velocity"), velocity)
        self._store(spec.item("Present PWM"), round(sign * state.pwm))
        if spec.has_current:
            self._store(spec.item("Present Current"), round(sign * state.current_a / spec.current_unit_a))
        else:
            self._store(spec.item("Present Load"), round(sign * state.pwm / PWM_FULL_SCALE * 1000))
        self._store(spec.item("Position Trajectory"), round(sign * trajectory_position) + offset)
        self._store(spec.item("Velocity Trajectory"), round(sign * trajectory_velocity / VELOCITY_UNIT_RAD_S))
        self._store(spec.item("Present Input Voltage"), round(self.input_voltage_v * 10))
        self._store(spec.item("Present Temperature"), int(self.temperature_c))
        self._store(spec.item("Realtime Tick"), int((now - self._tick_origin) * 1000) % 32768)
        moving = state.profile_ongoing or abs(velocity) > self.value("Moving Threshold")
        self.memory[122] = int(moving)
        status = state.profile_type if state.profile_ongoing else 0
        if state.profile_ongoing:
            status |= 0x02
        if self.torque_enabled and self.memory[11] in POSITION_MODES and not state.profile_ongoing \
                and abs(self.value("Goal Position") - present_position) <= IN_POSITION_TICKS:
            status |= 0x01
        self.memory[123] = status

    # -- raw memory -------------------------------------------------------------------------
    def _load_defaults(self, keep: tuple[str, ...]) -> None:
        kept = {name: self.value(name) for name in keep}
        for item in self.spec.items:
            if item.default is not None:
                self._store(item, item.default)
        self._store(self.spec.item("Firmware Version"), self.spec.firmware_version)
        for name, value in kept.items():
            self._store(self.spec.item(name), value)

    def _store(self, item: ControlItem, value: int) -> None:
        if item.signed:
            value &= (1 << (8 * item.size)) - 1
        self.memory[item.address:item.end] = int(value).to_bytes(item.size, "little")

    def _load(self, item: ControlItem) -> int:
        return int.from_bytes(self.memory[item.address:item.end], "little", signed=item.signed)

    def __repr__(self) -> str:
        return f"EmulatedServo({self.spec.name}, id={self.id}, baud={self.baud})"
