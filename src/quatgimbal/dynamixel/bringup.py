"""Servo bring-up on a bus: list the servos, give one an ID and a baud rate, factory-reset it.

Behind ``quatgimbal servo list|set-id|set-baud|factory-reset`` (and :mod:`.setup`, the
guided ``quatgimbal setup``).
Every change follows one pattern: find the servo (the bauds tried in order), refuse when
more than one servo answers at its ID (factory-new servos are all ID 1 at 57600, so two
connected at once collide) or when the new ID is taken, switch its torque off (ID, Baud
Rate and the reset are EEPROM matters), write, and verify by ping at the new ID and baud.

Telling one answer from two: two servos with the same ID answer the same ping at once.
:func:`count_answers` sends a Ping and keeps every byte until the reply timeout: nothing
is no servo; exactly one valid status packet is one servo; two valid packets (servos with
different Return Delay Times) or bytes that do not parse (two transmissions on one wire)
in every attempt is more than one. Noise would not garble three pings in a row. The
reply timeout is generous (:data:`LATENCY_TIMER_MS`): a late reply to one ping arriving
during the next would look like a second servo.

Register addresses come from :mod:`.control_table`. These functions never print: they
report through ``say`` callbacks and return data; the CLI formats.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from contextlib import contextmanager
from dataclasses import dataclass

from ..errors import BackendError, ConfigError, ServoTimeout
from .bus import Bus
from .health import hardware_error_names
from .control_table import BAUD_RATE as BAUD_ADDRESS
from .control_table import HARDWARE_ERROR_STATUS, OPERATING_MODE, PRESENT_INPUT_VOLTAGE, PRESENT_TEMPERATURE, \
    TORQUE_ENABLE, model_name, model_spec
from .control_table import ID as ID_ADDRESS
from .control_table import MODEL_NAMES as EMULATED_MODELS
from .protocol import BROADCAST_ID, STATUS_INSTRUCTION, Instruction, InstructionPacket, PacketParser
from .tools import SCAN_BAUDS

#: The X series' factory identity.
FACTORY_ID = 1
FACTORY_BAUD = 57600
#: Pings per :func:`count_answers`; a collision garbles every one of them.
ANSWER_ATTEMPTS = 3
#: Factory Reset (0x06) options.
RESET_ALL, RESET_KEEP_ID, RESET_KEEP_ID_AND_BAUD = 0xFF, 0x01, 0x02
#: How long a servo may take to answer again after a factory reset.
RESTART_TIMEOUT_S = 3.0
#: A broadcast ping waits for this many status packets' worth of bytes (the SDK's own wait).
_BROADCAST_WAIT_BYTES = 253 * 14
_PING_REPLY_BYTES = 14
#: The SDK's latency timer for bring-up: replies may take ~100 ms (nothing here is time-critical).
LATENCY_TIMER_MS = 50


MODE_NAMES = {0: "current", 1: "velocity", 3: "position", 4: "extended position", 5: "current-based position",
              16: "PWM"}


@dataclass(frozen=True)
class Answers:
    """What answered a ping at one ID: ``count`` 0, 1 or 2 (2 means "more than one");
    ``model_number``/``firmware`` when exactly one answered."""

    count: int
    model_number: int | None = None
    firmware: int | None = None
    garbled: bool = False


@dataclass(frozen=True)
class ServoInfo:
    """One row of ``servo list``. Unread items (a model whose table is unknown) are None."""

    id: int
    model_name: str
    model_number: int
    firmware: int
    baud: int
    operating_mode: int | None = None
    torque: bool | None = None
    hardware_errors: tuple[str, ...] | None = None
    voltage_v: float | None = None
    temperature_c: int | None = None

    @property
    def mode_name(self) -> str:
        if self.operating_mode is None:
            return "?"
        return MODE_NAMES.get(self.operating_mode, f"mode {self.operating_mode}")


# --------------------------------------------------------------------------- finding servos


def open_bus(port: str, baud: int, latency_timer_ms: int = LATENCY_TIMER_MS) -> Bus:
    """A bus without retries (bring-up decides itself what a missing answer means)."""
    return Bus(port, baud, latency_timer_ms=latency_timer_ms, retries=0).open()


@contextmanager
def bus_at(port: str, baud: int):
    """:func:`open_bus` as a context: closed when the block ends."""
    bus = open_bus(port, baud)
    try:
        yield bus
    finally:
        bus.close()


def count_answers(bus: Bus, servo_id: int) -> Answers:
    """How many servos answer a ping at ``servo_id`` (see the module docstring)."""
    for _ in range(ANSWER_ATTEMPTS):
        pings, garbled = _ping_replies(bus.exchange_raw(servo_id, Instruction.PING, reply_bytes=_PING_REPLY_BYTES))
        pings = [p for p in pings if p[0] == servo_id]
        if len(pings) > 1:
            return Answers(2)
        if len(pings) == 1 and not garbled:
            return Answers(1, pings[0][1], pings[0][2])
        if not pings and not garbled:
            return Answers(0)
    return Answers(2, garbled=True)


def answers_at(port: str, baud: int, servo_id: int) -> Answers:
    """:func:`count_answers` on ``port`` at ``baud``."""
    with bus_at(port, baud) as bus:
        return count_answers(bus, servo_id)


def broadcast_ids(bus: Bus) -> tuple[dict[int, tuple[int, int]], bool]:
    """({id: (model number, firmware)}, garbled) from one broadcast ping; ``garbled`` when
    bytes arrived that are not status packets (servos sharing an ID answered together)."""
    pings, garbled = _ping_replies(bus.exchange_raw(BROADCAST_ID, Instruction.PING,
                                                    reply_bytes=_BROADCAST_WAIT_BYTES))
    return {servo_id: (number, firmware) for servo_id, number, firmware in pings}, garbled


def _ping_replies(data: bytes) -> tuple[list[tuple[int, int, int]], bool]:
    """([(id, model number, firmware), ...], garbled) of the ping status packets in ``data``;
    ``garbled`` if any byte is not part of a valid status packet."""
    packets = PacketParser().feed(data, now=0.0)
    valid = [p for p in packets if isinstance(p, InstructionPacket) and p.instruction == STATUS_INSTRUCTION
             and len(p.params) == 4]
    garbled = sum(len(p.raw) for p in valid) != len(data)
    return [(p.packet_id, p.params[1] | (p.params[2] << 8), p.params[3]) for p in valid], garbled


def list_servos(port: str, bauds: Iterable[int] | None = None,
                on_baud: Callable[[int], None] | None = None) -> tuple[list[ServoInfo], list[int]]:
    """Every servo on ``port`` at each of ``bauds`` (default: the standard rates), with its
    mode, torque, hardware error, voltage and temperature. Returns (servos, garbled bauds):
    bauds at which answers collided (servos sharing an ID). ``on_baud(baud)`` is called
    before each baud is tried."""
    servos: list[ServoInfo] = []
    garbled_bauds = []
    for baud in bauds or SCAN_BAUDS:
        if on_baud is not None:
            on_baud(baud)
        with bus_at(port, baud) as bus:
            found, garbled = broadcast_ids(bus)
            if garbled:
                garbled_bauds.append(baud)
            for servo_id, (number, firmware) in sorted(found.items()):
                servos.append(_details(bus, servo_id, number, firmware, baud))
    return servos, garbled_bauds


def _details(bus: Bus, servo_id: int, number: int, firmware: int, baud: int) -> ServoInfo:
    base = ServoInfo(servo_id, model_name(number), number, firmware, baud)
    if model_name(number) not in EMULATED_MODELS:
        return base  # an unknown table: list what the ping said
    bus.retries = 1
    try:
        mode = bus.read_int(servo_id, OPERATING_MODE, 1, "a read of Operating Mode (11)")
        torque = bus.read_int(servo_id, TORQUE_ENABLE, 1, "a read of Torque Enable (64)")
        error = bus.read_int(servo_id, HARDWARE_ERROR_STATUS, 1, "a read of Hardware Error Status (70)")
        voltage = bus.read_int(servo_id, PRESENT_INPUT_VOLTAGE, 2, "a read of Present Input Voltage (144)")
        temperature = bus.read_int(servo_id, PRESENT_TEMPERATURE, 1, "a read of Present Temperature (146)")
    except ServoTimeout:
        return base
    finally:
        bus.retries = 0
    return ServoInfo(servo_id, base.model_name, number, firmware, baud, mode, bool(torque),
                     tuple(hardware_error_names(error)), voltage / 10.0, temperature)


def find_servo(port: str, servo_id: int, baud: int | None = None,
               on_baud: Callable[[int], None] | None = None) -> tuple[int, Answers]:
    """(baud, answers) of the one servo at ``servo_id``: at ``baud``, or the first standard
    rate where it answers. Raises BackendError if none or more than one answers."""
    bauds = [baud] if baud else list(SCAN_BAUDS)
    for rate in bauds:
        if on_baud is not None:
            on_baud(rate)
        with bus_at(port, rate) as bus:
            answers = count_answers(bus, servo_id)
        if answers.count > 1:
            raise BackendError(collision_message(port, servo_id, rate))
        if answers.count == 1:
            return rate, answers
    tried = ", ".join(map(str, bauds))
    raise BackendError(f"no servo answered at ID {servo_id} on {port} at {tried} baud: check power and cable, "
                       f"or list what answers with `quatgimbal servo list --port {port}`")


def collision_message(port: str, servo_id: int, baud: int) -> str:
    return (f"more than one servo answers at ID {servo_id} on {port} at {baud} baud (their replies collide; "
            f"factory-new servos are all ID 1 at 57600): connect only one of them, give it its own ID, then "
            f"connect the next")


# --------------------------------------------------------------------------- changing one servo


@dataclass(frozen=True)
class Change:
    """The outcome of a change: the servo's identity before and after."""

    model_name: str
    old_id: int
    old_baud: int
    new_id: int
    new_baud: int


def _check_id(servo_id: int, what: str) -> None:
    if not 0 <= servo_id <= 252:
        raise ConfigError(f"{what} {servo_id}: a servo ID is 0..252 (253-255 are not IDs in Protocol 2.0)")


def _spec_of(number: int, servo_id: int):
    name = model_name(number)
    if name not in EMULATED_MODELS:
        raise BackendError(f"ID {servo_id} is an {name}: quatgimbal knows the control tables of "
                           f"{', '.join(EMULATED_MODELS)} only; use Dynamixel Wizard for this one")
    return model_spec(name)


def set_id(port: str, servo_id: int, new_id: int, baud: int | None = None,
           on_baud: Callable[[int], None] | None = None) -> Change:
    """Give the one servo at ``servo_id`` the ID ``new_id`` (torque off first), verified by ping."""
    _check_id(servo_id, "--id")
    _check_id(new_id, "--new-id")
    rate, answers = find_servo(port, servo_id, baud, on_baud)
    spec = _spec_of(answers.model_number, servo_id)
    with bus_at(port, rate) as bus:
        if new_id != servo_id:
            taken = count_answers(bus, new_id)
            if taken.count:
                who = f"an {model_name(taken.model_number)}" if taken.count == 1 else "more than one servo"
                raise BackendError(f"ID {new_id} is taken on {port} at {rate} baud ({who} answers there): pick "
                                   f"another --new-id (`quatgimbal servo list --port {port}` shows the IDs in use)")
        _write_eeprom(bus, servo_id, ID_ADDRESS, 1, new_id, f"ID (7) = {new_id}")
        _verify(bus, new_id, answers.model_number, f"after its ID was set to {new_id}")
        if new_id != servo_id and count_answers(bus, servo_id).count:
            raise BackendError(f"a servo still answers at the old ID {servo_id} on {port} at {rate} baud after the "
                               f"change to {new_id}: was a second servo connected? Check with `quatgimbal servo list`")
    return Change(spec.name, servo_id, rate, new_id, rate)


def set_baud(port: str, servo_id: int, new_baud: int, baud: int | None = None,
             on_baud: Callable[[int], None] | None = None) -> Change:
    """Set the Baud Rate of the one servo at ``servo_id`` to ``new_baud``, verified by ping at it."""
    _check_id(servo_id, "--id")
    rate, answers = find_servo(port, servo_id, baud, on_baud)
    spec = _spec_of(answers.model_number, servo_id)
    code = spec.baud_code(new_baud)  # ConfigError naming the valid rates
    if new_baud != rate and answers_at(port, new_baud, servo_id).count:
        raise BackendError(f"ID {servo_id} is already taken at {new_baud} baud on {port}: give this servo "
                           f"another ID first (`quatgimbal servo set-id`), then change its baud")
    with bus_at(port, rate) as bus:
        _write_eeprom(bus, servo_id, BAUD_ADDRESS, 1, code, f"Baud Rate (8) = {code} ({new_baud} baud)")
    with bus_at(port, new_baud) as bus:
        _verify(bus, servo_id, answers.model_number, f"at {new_baud} baud after the change")
    return Change(spec.name, servo_id, rate, servo_id, new_baud)


def factory_reset(port: str, servo_id: int, option: int = RESET_ALL, baud: int | None = None,
                  on_baud: Callable[[int], None] | None = None) -> Change:
    """Factory-reset the one servo at ``servo_id`` (``option``: :data:`RESET_ALL` makes it
    ID 1 at 57600, :data:`RESET_KEEP_ID` keeps the ID, :data:`RESET_KEEP_ID_AND_BAUD` both)
    and verify it answers where the option says it will."""
    _check_id(servo_id, "--id")
    if option not in (RESET_ALL, RESET_KEEP_ID, RESET_KEEP_ID_AND_BAUD):
        raise ConfigError(f"factory reset option 0x{option:02X}: use 0xFF (all), 0x01 (keep ID) or 0x02 "
                          f"(keep ID and baud)")
    rate, answers = find_servo(port, servo_id, baud, on_baud)
    spec = _spec_of(answers.model_number, servo_id)
    new_id = servo_id if option in (RESET_KEEP_ID, RESET_KEEP_ID_AND_BAUD) else FACTORY_ID
    new_baud = rate if option == RESET_KEEP_ID_AND_BAUD else FACTORY_BAUD
    if (new_id, new_baud) != (servo_id, rate) and answers_at(port, new_baud, new_id).count:
        raise BackendError(f"after the reset this servo would be ID {new_id} at {new_baud} baud, where another "
                           f"servo already answers on {port}: disconnect that one first, or use --keep-id-baud")
    with bus_at(port, rate) as bus:
        bus.write(servo_id, TORQUE_ENABLE, 1, 0, "Torque Enable = 0")
        bus.retries = 1
        bus.factory_reset(servo_id, option)
    with bus_at(port, new_baud) as bus:
        _wait_for(bus, new_id, answers.model_number, RESTART_TIMEOUT_S,
                  f"after its factory reset (it should be ID {new_id} at {new_baud} baud)")
    return Change(spec.name, servo_id, rate, new_id, new_baud)


def _write_eeprom(bus: Bus, servo_id: int, address: int, size: int, value: int, what: str) -> None:
    bus.retries = 1
    try:
        bus.write(servo_id, TORQUE_ENABLE, 1, 0, "Torque Enable = 0 (EEPROM is writable only with torque off)")
        bus.write(servo_id, address, size, value, what)
    finally:
        bus.retries = 0


def _verify(bus: Bus, servo_id: int, model_number: int, when: str) -> None:
    _wait_for(bus, servo_id, model_number, 0.5, when)


def _wait_for(bus: Bus, servo_id: int, model_number: int, timeout_s: float, when: str) -> None:
    """Poll ``servo_id`` until exactly that model answers, else raise naming ``when``."""
    deadline = time.monotonic() + timeout_s
    while True:
        answers = count_answers(bus, servo_id)
        if answers.count == 1 and answers.model_number == model_number:
            return
        if answers.count > 1:
            raise BackendError(collision_message(bus.port_name, servo_id, bus.baud))
        if time.monotonic() > deadline:
            raise BackendError(f"the servo did not answer at ID {servo_id} {bus.where()} {when}: list what answers "
                               f"with `quatgimbal servo list --port {bus.port_name}`")
        time.sleep(0.05)
