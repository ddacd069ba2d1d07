"""A Dynamixel bus on a pseudo-terminal: the real ``dynamixel_sdk`` talks to it unchanged.

Two layers:

- :class:`EmulatedBus` turns instruction packets into status packets for a set of
  :class:`~.servo.EmulatedServo` (addressing, broadcast, Sync/Bulk/Fast reads,
  Status Return Level, which servos hear the current baud rate). It is pure: feed it bytes,
  get the replies with their return delays. Conformance tests use it directly.
- :class:`Emulator` puts a bus on the master side of a pty (``port_path`` is the slave,
  e.g. ``/dev/pts/5``; ``link`` adds a stable symlink), reads bytes in a background thread
  (``start``/``stop`` or ``with``) or in the foreground (``serve_forever`` for the CLI),
  emulates wire timing (10 bits a byte at the bus baud rate, plus each servo's Return
  Delay Time) and injects faults (dropped or corrupted replies, a silent servo, latched
  hardware errors, extra latency, a closed port), all from a seeded RNG.

The bus baud rate is the one the host set on the pty (``termios``), so a program that
opens the port at the wrong rate gets no answer, as on a real bus; pass ``bus_baud`` to
fix it instead.
"""

from __future__ import annotations

import array
import fcntl
import os
import random
import select
import sys
import termios
import threading
import time
import tty
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

from ..errors import BackendError, ConfigError
from ..dynamixel.control_table import HARDWARE_ERROR_BITS, ModelSpec, model_spec
from .servo import EmulatedServo, IdealProfilePlant, Plant
from ..dynamixel.protocol import (
    BROADCAST_ID,
    CorruptPacket,
    ErrorNumber,
    Instruction,
    MAX_LENGTH_FIELD,
    InstructionPacket,
    PacketParser,
    build_fast_status,
    build_status,
    transfer_time_s,
)

__all__ = ["EmulatedBus", "Emulator", "FaultOptions", "ManualClock", "Reply", "parse_fault_spec", "run_emulator"]

#: Sleep with ``time.sleep`` until this long before a deadline, then busy-wait.
_BUSY_WAIT_S = 200e-6
_POLL_S = 0.002
_IDLE_UPDATE_S = 0.010


@dataclass(frozen=True)
class Reply:
    """Bytes one servo (or a fast-read chain) puts on the bus, after ``return_delay_s``."""

    data: bytes
    return_delay_s: float
    servo_id: int


class ManualClock:
    """A settable clock for tests: ``clock()`` returns ``t``; ``advance(dt)`` moves it."""

    def __init__(self, t: float = 0.0):
        self.t = t

    def __call__(self) -> float:
        return self.t

    def advance(self, dt: float) -> float:
        self.t += dt
        return self.t


class EmulatedBus:
    """Protocol 2.0 dispatch for servos sharing one bus.

    ``crc_error_reply``: a servo addressed by a packet whose CRC is wrong answers with a
    CRC Error (3) status, as the e-manual's error table describes (only when its Status
    Return Level is 2, or 1 and the damaged packet looks like a read, since the packet's
    instruction byte cannot be trusted). False: such packets are ignored silently.
    """

    def __init__(self, servos: Sequence[EmulatedServo], *, clock: Callable[[], float] = time.monotonic,
                 crc_error_reply: bool = True):
        self.servos = list(servos)
        self.clock = clock
        self.crc_error_reply = crc_error_reply
        self.silenced: set[int] = set()
        self.parser = PacketParser()
        self.stats = {"packets": 0, "crc_errors": 0, "ignored_baud": 0, "replies": 0}

    # -- public -------------------------------------------------------------------------
    def servo(self, servo_id: int) -> EmulatedServo:
        """The servo that currently has ID ``servo_id``."""
        for servo in self.servos:
            if servo.id == servo_id:
                return servo
        raise KeyError(f"no emulated servo has ID {servo_id} (IDs now: {sorted(s.id for s in self.servos)})")

    def feed(self, data: bytes, baud: int, now: float | None = None,
             wall_time: float | None = None) -> list[tuple[InstructionPacket | CorruptPacket, list[Reply]]]:
        """Parse ``data`` and handle every complete packet; returns (packet, replies) pairs."""
        results = []
        for packet in self.parser.feed(data, wall_time):
            t = self.clock() if now is None else now
            results.append((packet, self.handle(packet, baud, t)))
        return results

    def process(self, data: bytes, baud: int | None = None, now: float | None = None) -> bytes:
        """Feed ``data`` and return every reply byte, concatenated (no timing, no faults)."""
        baud = self.servos[0].baud if baud is None else baud
        return b"".join(r.data for _, replies in self.feed(data, baud, now) for r in replies)

    def handle(self, packet: InstructionPacket | CorruptPacket, baud: int, now: float) -> list[Reply]:
        """Execute one packet at emulator time ``now`` on the servos that hear ``baud``."""
        hearing = [s for s in self.servos if s.id not in self.silenced and not s.booting(now)]
        deaf_to_baud = [s for s in hearing if s.baud != baud]
        if deaf_to_baud:
            self.stats["ignored_baud"] += 1
        listening = [s for s in hearing if s.baud == baud]
        if isinstance(packet, CorruptPacket):
            self.stats["crc_errors"] += 1
            return self._crc_error_replies(packet, listening, now)
        if packet.instruction == Instruction.STATUS:
            return []
        self.stats["packets"] += 1
        for servo in listening:
            servo.update(now)
        if packet.packet_id == BROADCAST_ID:
            targets = listening
        else:
            targets = [s for s in listening if packet.packet_id in (s.id, s.secondary_id)]
        for servo in targets:
            servo.note_instruction(now)
        replies = self._dispatch(packet, targets, now)
        self.stats["replies"] += len(replies)
        return replies

    # -- dispatch -----------------------------------------------------------------------
    def _dispatch(self, packet: InstructionPacket, targets: list[EmulatedServo], now: float) -> list[Reply]:
        inst = packet.instruction
        if packet.packet_id == BROADCAST_ID:
            handler = _BROADCAST_HANDLERS.get(inst)
            if handler is None:
                return []
            return handler(self, packet.params, targets, now)
        replies = []
        for servo in targets:
            answer_id = servo.id  # an ID change takes effect for the next packet
            primary = packet.packet_id == answer_id
            answers = servo.answers(inst)  # the Status Return Level in force on arrival
            handler = _UNICAST_HANDLERS.get(inst)
            if handler is None:
                error, params = ErrorNumber.INSTRUCTION, b""
            else:
                error, params = handler(self, servo, packet.params, now)
            if primary and answers:
                replies.append(Reply(build_status(answer_id, servo.error_byte(error), params),
                                     servo.return_delay_s, answer_id))
            self._after_reply(servo, inst, packet.params, now)
        return replies

    def _after_reply(self, servo: EmulatedServo, inst: int, params: bytes, now: float) -> None:
        """Instructions whose effect follows their status packet (reboot, factory reset)."""
        if inst == Instruction.REBOOT:
            servo.reboot(now)
        elif inst == Instruction.FACTORY_RESET and len(params) == 1 and not servo.check_factory_reset(params[0]):
            servo.factory_reset(params[0], now)

    def _crc_error_replies(self, packet: CorruptPacket, listening: list[EmulatedServo], now: float) -> list[Reply]:
        if not self.crc_error_reply or packet.packet_id == BROADCAST_ID:
            return []
        replies = []
        for servo in listening:
            if servo.id == packet.packet_id and servo.answers(packet.instruction):
                servo.update(now)
                replies.append(Reply(build_status(servo.id, servo.error_byte(ErrorNumber.CRC)),
                                     servo.return_delay_s, servo.id))
        return replies

    # -- unicast instructions: (error number, status parameters) -------------------------
    def _ping(self, servo: EmulatedServo, params: bytes, now: float):
        return ErrorNumber.NONE, servo.ping_params()

    def _read(self, servo: EmulatedServo, params: bytes, now: float):
        if len(params) != 4:
            return ErrorNumber.DATA_LENGTH, b""
        address, length = _u16(params, 0), _u16(params, 2)
        return servo.read(address, length, now)

    def _write(self, servo: EmulatedServo, params: bytes, now: float):
        if len(params) < 3:
            return ErrorNumber.DATA_LENGTH, b""
        return servo.write(_u16(params, 0), params[2:], now), b""

    def _reg_write(self, servo: EmulatedServo, params: bytes, now: float):
        if len(params) < 3:
            return ErrorNumber.DATA_LENGTH, b""
        return servo.reg_write(_u16(params, 0), params[2:], now), b""

    def _action(self, servo: EmulatedServo, params: bytes, now: float):
        return servo.action(now), b""

    def _factory_reset(self, servo: EmulatedServo, params: bytes, now: float):
        if len(params) != 1:
            return ErrorNumber.DATA_LENGTH, b""
        return servo.check_factory_reset(params[0]), b""

    def _reboot(self, servo: EmulatedServo, params: bytes, now: float):
        return ErrorNumber.NONE, b""

    def _clear(self, servo: EmulatedServo, params: bytes, now: float):
        return servo.clear(params, now), b""

    # -- broadcast instructions -----------------------------------------------------------
    def _broadcast_ping(self, params: bytes, targets: list[EmulatedServo], now: float) -> list[Reply]:
        # every servo answers, in ID order (each waits for the lower IDs' status packets)
        return [Reply(build_status(s.id, s.error_byte(0), s.ping_params()), s.return_delay_s, s.id)
                for s in sorted(targets, key=lambda s: s.id)]

    def _broadcast_factory_reset(self, params: bytes, targets: list[EmulatedServo], now: float) -> list[Reply]:
        # "Reset all" to the broadcast ID is not carried out (X series firmware 42 and later)
        if len(params) == 1 and params[0] != 0xFF:
            for servo in targets:
                if not servo.check_factory_reset(params[0]):
                    servo.factory_reset(params[0], now)
        return []

    def _broadcast_reboot(self, params: bytes, targets: list[EmulatedServo], now: float) -> list[Reply]:
        for servo in targets:
            servo.reboot(now)
        return []

    def _sync_read(self, params: bytes, targets: list[EmulatedServo], now: float, fast: bool = False) -> list[Reply]:
        if len(params) < 5:
            return []
        address, length = _u16(params, 0), _u16(params, 2)
        requests = [(servo_id, address, length) for servo_id in params[4:]]
        return self._multi_read(requests, targets, now, fast)

    def _fast_sync_read(self, params: bytes, targets: list[EmulatedServo], now: float) -> list[Reply]:
        return self._sync_read(params, targets, now, fast=True)

    def _bulk_read(self, params: bytes, targets: list[EmulatedServo], now: float, fast: bool = False) -> list[Reply]:
        if not params or len(params) % 5:
            return []
        requests = [(params[i], _u16(params, i + 1), _u16(params, i + 3)) for i in range(0, len(params), 5)]
        return self._multi_read(requests, targets, now, fast)

    def _fast_bulk_read(self, params: bytes, targets: list[EmulatedServo], now: float) -> list[Reply]:
        return self._bulk_read(params, targets, now, fast=True)

    def _multi_read(self, requests: list[tuple[int, int, int]], targets: list[EmulatedServo], now: float,
                    fast: bool) -> list[Reply]:
        by_id = {s.id: s for s in targets}
        inst = Instruction.FAST_SYNC_READ if fast else Instruction.SYNC_READ
        if not fast:
            replies = []
            for servo_id, address, length in requests:
                servo = by_id.get(servo_id)
                if servo is None or not servo.answers(inst):
                    continue
                error, data = servo.read(address, length, now)
                replies.append(Reply(build_status(servo_id, servo.error_byte(error), data),
                                     servo.return_delay_s, servo_id))
            return replies
        announced = sum(length + 4 for _, _, length in requests)
        if announced + 1 > MAX_LENGTH_FIELD:
            return []  # does not fit one status packet: no servo starts the chain
        parts = []
        first_delay = 0.0
        for servo_id, address, length in requests:
            servo = by_id.get(servo_id)
            if servo is None or not servo.answers(inst) or not servo.spec.supports_fast_read:
                break  # the chain stops at the first servo that does not answer
            error, data = servo.read(address, length, now)
            if len(data) != length:
                data = bytes(length)
            if not parts:
                first_delay = servo.return_delay_s
            parts.append((servo.error_byte(error), servo_id, data))
        if not parts:
            return []
        packet = build_fast_status(parts, announced)
        return [Reply(packet, first_delay, parts[0][1])]

    def _sync_write(self, params: bytes, targets: list[EmulatedServo], now: float) -> list[Reply]:
        if len(params) < 4:
            return []
        address, length = _u16(params, 0), _u16(params, 2)
        body = params[4:]
        if length == 0 or len(body) % (length + 1):
            return []
        by_id = {s.id: s for s in targets}
        for i in range(0, len(body), length + 1):
            servo = by_id.get(body[i])
            if servo is not None:
                servo.write(address, body[i + 1:i + 1 + length], now)
        return []

    def _bulk_write(self, params: bytes, targets: list[EmulatedServo], now: float) -> list[Reply]:
        chunks = []
        i = 0
        while i < len(params):
            if i + 5 > len(params):
                return []
            length = _u16(params, i + 3)
            if i + 5 + length > len(params):
                return []
            chunks.append((params[i], _u16(params, i + 1), params[i + 5:i + 5 + length]))
            i += 5 + length
        by_id = {s.id: s for s in targets}
        for servo_id, address, data in chunks:
            servo = by_id.get(servo_id)
            if servo is not None:
                servo.write(address, data, now)
        return []


_UNICAST_HANDLERS = {
    Instruction.PING: EmulatedBus._ping,
    Instruction.READ: EmulatedBus._read,
    Instruction.WRITE: EmulatedBus._write,
    Instruction.REG_WRITE: EmulatedBus._reg_write,
    Instruction.ACTION: EmulatedBus._action,
    Instruction.FACTORY_RESET: EmulatedBus._factory_reset,
    Instruction.REBOOT: EmulatedBus._reboot,
    Instruction.CLEAR: EmulatedBus._clear,
}


def _broadcast_of(unicast: Callable) -> Callable:
    def run(bus: EmulatedBus, params: bytes, targets: list[EmulatedServo], now: float) -> list[Reply]:
        for servo in targets:
            unicast(bus, servo, params, now)
        return []
    return run


_BROADCAST_HANDLERS = {
    Instruction.PING: EmulatedBus._broadcast_ping,
    Instruction.WRITE: _broadcast_of(EmulatedBus._write),
    Instruction.REG_WRITE: _broadcast_of(EmulatedBus._reg_write),
    Instruction.ACTION: _broadcast_of(EmulatedBus._action),
    Instruction.CLEAR: _broadcast_of(EmulatedBus._clear),
    Instruction.FACTORY_RESET: EmulatedBus._broadcast_factory_reset,
    Instruction.REBOOT: EmulatedBus._broadcast_reboot,
    Instruction.SYNC_READ: EmulatedBus._sync_read,
    Instruction.FAST_SYNC_READ: EmulatedBus._fast_sync_read,
    Instruction.SYNC_WRITE: EmulatedBus._sync_write,
    Instruction.BULK_READ: EmulatedBus._bulk_read,
    Instruction.FAST_BULK_READ: EmulatedBus._fast_bulk_read,
    Instruction.BULK_WRITE: EmulatedBus._bulk_write,
}


def _u16(data: bytes, offset: int) -> int:
    return data[offset] | (data[offset + 1] << 8)


# ---------------------------------------------------------------------------------------
# faults


@dataclass
class FaultOptions:
    """Faults an :class:`Emulator` starts with (the CLI's ``--drop`` etc. fill this in).

    ``hardware_errors`` is ``[(servo_id, kind, after_s), ...]`` with ``kind`` one of
    ``overload``, ``overheating``, ``input_voltage`` (or ``voltage``), ``electrical_shock``,
    ``encoder`` and ``after_s`` seconds after the emulator is created
    (:func:`parse_fault_spec` reads the CLI's ``ID:KIND@T``). ``close_after_s`` closes the
    port that long after the emulator starts serving.
    """

    drop_fraction: float = 0.0
    corrupt_fraction: float = 0.0
    latency_s: float = 0.0
    silenced_ids: tuple[int, ...] = ()
    hardware_errors: tuple[tuple[int, str, float], ...] = ()
    close_after_s: float | None = None

    def __post_init__(self) -> None:
        for name in ("drop_fraction", "corrupt_fraction"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ConfigError(f"fault option {name} = {value}: must be a fraction between 0 and 1")
        if self.latency_s < 0:
            raise ConfigError(f"fault option latency_s = {self.latency_s}: must be >= 0 seconds")
        if self.close_after_s is not None and self.close_after_s < 0:
            raise ConfigError(f"fault option close_after_s = {self.close_after_s}: must be >= 0 seconds")
        for _, kind, _ in self.hardware_errors:
            hardware_error_bits(kind)


def parse_fault_spec(spec: str) -> tuple[int, str, float]:
    """``"3:overload@5"`` -> ``(3, "overload", 5.0)``: servo 3 latches an overload 5 s in."""
    try:
        id_part, rest = spec.split(":", 1)
        kind, _, at = rest.partition("@")
        result = (int(id_part), kind.strip(), float(at) if at else 0.0)
    except ValueError:
        raise ConfigError(f"hardware fault {spec!r}: write ID:KIND@SECONDS, e.g. 3:overload@5") from None
    hardware_error_bits(result[1])
    return result


def hardware_error_bits(kind: str | int) -> int:
    """Hardware Error Status bits for a fault name (or the bits themselves)."""
    if isinstance(kind, int):
        return kind
    try:
        return HARDWARE_ERROR_BITS[kind.strip().lower().replace(" ", "_").replace("-", "_")]
    except KeyError:
        names = ", ".join(sorted(HARDWARE_ERROR_BITS))
        raise ConfigError(f"unknown hardware error {kind!r}: use one of {names}") from None


# ---------------------------------------------------------------------------------------
# the pty transport


class Emulator:
    """Emulated servos on a pseudo-terminal.

    ``Emulator(ids=[1, 2], model="XM430-W350")`` makes free servos (each driven by its own
    stand-in plant); pass ``servos=[EmulatedServo(...), ...]`` for mixed models or custom
    plants, or ``plant_factory(spec, servo_id, now) -> Plant`` to give each its plant.
    ``baud`` is the servos' configured Baud Rate (factory default 57600). ``bus_baud``
    None follows the baud rate the host set on the port; an int fixes it.
    Each servo's plant is the project's servo model (``ServoModelPlant``) unless
    ``plant_factory`` says otherwise; ``plant_lag_s`` picks the simple stand-in
    ``IdealProfilePlant`` with that lag time constant (0: the shaft follows the profile
    exactly). ``wire_timing`` False answers at once (fast tests). ``clock`` is the servos' time base
    (default ``time.monotonic``; a :class:`ManualClock` for deterministic tests).
    ``spin_s``: after each packet the serving thread polls without blocking for this long.
    A host in the same process that busy-polls the port (the SDK does) holds the GIL, and a
    thread woken from a blocking ``select`` can then wait milliseconds for it; a polling
    thread gets it at the next forced switch. 0 always blocks (right for a separate
    process, as ``quatgimbal emulate``).
    """

    def __init__(self, ids: Iterable[int] = (1,), model: str | ModelSpec = "XM430-W350", *,
                 servos: Sequence[EmulatedServo] | None = None,
                 plant_factory: Callable[[ModelSpec, int, float], Plant] | None = None,
                 baud: int = 57600, bus_baud: int | None = None, link: str | os.PathLike | None = None,
                 wire_timing: bool = True, clock: Callable[[], float] = time.monotonic, seed: int = 0,
                 faults: FaultOptions | None = None, crc_error_reply: bool = True,
                 firmware_version: int | None = None, model_number: int | None = None,
                 initial_position_ticks: float = 2048.0, plant_lag_s: float | None = None,
                 boot_time_s: float = 0.0, spin_s: float = 0.05):
        self.clock = clock
        now = clock()
        if servos is None:
            spec = model_spec(model)
            ids = list(ids)
            if len(set(ids)) != len(ids) or not ids:
                raise ConfigError(f"emulator IDs {ids}: give one or more distinct IDs (0..252)")
            def make_plant(servo_id: int) -> Plant | None:
                if plant_factory is not None:
                    return plant_factory(spec, servo_id, now)
                if plant_lag_s is not None:
                    return IdealProfilePlant(spec, initial_position_ticks, now, lag_time_constant_s=plant_lag_s)
                return None  # the servo's default: the project's servo model

            servos = [
                EmulatedServo(spec, servo_id, baud=baud, firmware_version=firmware_version,
                              model_number=model_number, initial_position_ticks=initial_position_ticks,
                              now=now, boot_time_s=boot_time_s, plant=make_plant(servo_id))
                for servo_id in ids
            ]
        self.bus = EmulatedBus(servos, clock=clock, crc_error_reply=crc_error_reply)
        self.bus_baud = bus_baud
        self.wire_timing = wire_timing
        self._rng = random.Random(seed)
        self._drop_fraction = 0.0
        self._corrupt_fraction = 0.0
        self._latency_s = 0.0
        self._spin_s = spin_s
        self._last_idle_update = 0.0
        self._close_after_s: float | None = None
        self._close_timer: threading.Timer | None = None
        self.stats = {"replies_sent": 0, "replies_dropped": 0, "replies_corrupted": 0, "bytes_in": 0}
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._closed = False
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        os.set_blocking(self._master, False)
        self.port_path = os.ttyname(self._slave)
        self.link = None if link is None else os.fspath(link)
        if self.link is not None:
            _make_link(self.port_path, self.link)
        if faults is not None:
            self.apply_faults(faults)

    # -- servos ---------------------------------------------------------------------------
    @property
    def servos(self) -> list[EmulatedServo]:
        return self.bus.servos

    def servo(self, servo_id: int) -> EmulatedServo:
        """The servo that now has ID ``servo_id`` (see :meth:`EmulatedBus.servo`)."""
        return self.bus.servo(servo_id)

    def read_value(self, servo_id: int, name: str) -> int:
        """Control-table item ``name`` of servo ``servo_id``, brought up to now."""
        with self._lock:
            return self.servo(servo_id).read_value(name, self.clock())

    def counters(self) -> dict[str, int]:
        """Transport and bus counters: packets, crc_errors, replies_sent, replies_dropped, ..."""
        with self._lock:
            return {**self.stats, **self.bus.stats}

    # -- faults ---------------------------------------------------------------------------
    def apply_faults(self, faults: FaultOptions) -> None:
        self.drop_replies(faults.drop_fraction)
        self.corrupt_replies(faults.corrupt_fraction)
        self.add_latency(faults.latency_s)
        for servo_id in faults.silenced_ids:
            self.silence(servo_id)
        for servo_id, kind, after_s in faults.hardware_errors:
            self.inject_hardware_error(servo_id, kind, after=after_s)
        self._close_after_s = faults.close_after_s

    def drop_replies(self, fraction: float) -> None:
        """Lose this fraction of status packets (seeded RNG): the host sees a timeout."""
        _check_fraction("drop fraction", fraction)
        self._drop_fraction = fraction

    def corrupt_replies(self, fraction: float) -> None:
        """Flip one bit after the instruction byte in this fraction of status packets: the
        host sees a CRC mismatch (``COMM_RX_CORRUPT``)."""
        _check_fraction("corrupt fraction", fraction)
        self._corrupt_fraction = fraction

    def add_latency(self, seconds: float) -> None:
        """Extra delay before every status packet (on top of the emulated wire timing)."""
        if seconds < 0:
            raise ConfigError(f"latency {seconds} s: must be >= 0")
        self._latency_s = seconds

    def silence(self, servo_id: int) -> None:
        """Disconnect servo ``servo_id``: it neither executes nor answers anything."""
        with self._lock:
            self.bus.silenced.add(servo_id)

    def unsilence(self, servo_id: int) -> None:
        with self._lock:
            self.bus.silenced.discard(servo_id)

    def inject_hardware_error(self, servo_id: int, kind: str | int = "overload", *, at: float | None = None,
                              after: float | None = None) -> None:
        """Latch a hardware error on ``servo_id`` at clock time ``at`` or ``after`` seconds
        from now (default: now). ``kind``: overload, overheating, input_voltage,
        electrical_shock, encoder, or the raw Hardware Error Status bits."""
        bits = hardware_error_bits(kind)
        with self._lock:
            when = at if at is not None else self.clock() + (after or 0.0)
            self.servo(servo_id).schedule_hardware_error(bits, when)

    def close_port(self) -> None:
        """Close the pty master, as an unplugged adapter: the host's next I/O fails."""
        self._stop.set()
        with self._lock:
            if not self._closed:
                os.close(self._master)
                self._closed = True

    # -- running --------------------------------------------------------------------------
    def start(self) -> Emulator:
        """Serve in a background daemon thread; returns self."""
        if self._thread is not None:
            return self
        if self._closed:
            raise BackendError(f"emulator port {self.port_path} was closed; create a new Emulator")
        self._stop.clear()
        self._arm_close_timer()
        self._thread = threading.Thread(target=self._serve, name=f"dxl-emulator {self.port_path}", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop serving and release the pty (and the symlink)."""
        self._stop.set()
        if self._close_timer is not None:
            self._close_timer.cancel()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        self._thread = None
        with self._lock:
            if not self._closed:
                os.close(self._master)
                self._closed = True
            if self._slave is not None:
                os.close(self._slave)
                self._slave = None
        if self.link is not None and os.path.islink(self.link):
            os.unlink(self.link)

    def __enter__(self) -> Emulator:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def serve_forever(self, print_fn: Callable[[str], None] | None = None) -> None:
        """Serve in the foreground until Ctrl-C (for ``quatgimbal emulate``).

        Prints (flushed, so a pipe sees it at once) ``port: /dev/pts/N``, then ``link: ...``
        if there is one, then the servos; ``print_fn`` replaces ``print``.
        """
        print_fn = print_fn or _print_flushed
        print_fn(f"port: {self.port_path}")
        if self.link is not None:
            print_fn(f"link: {self.link}")
        ids = ", ".join(f"{s.id} ({s.spec.name}, {s.baud} baud)" for s in self.servos)
        print_fn(f"servos: {ids}")
        self._arm_close_timer()
        try:
            self._serve()
        except KeyboardInterrupt:
            pass
        finally:
            self.stop()

    def _arm_close_timer(self) -> None:
        if self._close_after_s is not None and self._close_timer is None:
            self._close_timer = threading.Timer(self._close_after_s, self.close_port)
            self._close_timer.daemon = True
            self._close_timer.start()

    def set_bus_baud(self, baud: int | None) -> None:
        """Fix the bus baud rate (None: follow the host's setting on the pty again)."""
        self.bus_baud = baud

    @property
    def current_baud(self) -> int:
        """The baud rate the bus runs at now (fixed, or the host's setting on the pty)."""
        if self.bus_baud is not None:
            return self.bus_baud
        baud = _tty_baud(self._slave) if self._slave is not None else None
        return baud if baud is not None else self.servos[0].baud

    def _serve(self) -> None:
        last_activity = -float("inf")
        while not self._stop.is_set():
            spinning = time.perf_counter() - last_activity < self._spin_s
            try:
                ready, _, _ = select.select([self._master], [], [], 0.0 if spinning else _POLL_S)
            except (OSError, ValueError):
                return
            if not ready:
                self._keep_servos_current()
                continue
            try:
                data = os.read(self._master, 4096)
            except BlockingIOError:
                continue
            except OSError:
                return
            received = time.perf_counter()
            last_activity = received
            self._handle_bytes(data, received)

    def _keep_servos_current(self) -> None:
        """Run the plants while the bus is idle, so the next packet finds them up to date
        instead of integrating a long idle stretch while the host waits."""
        now = time.perf_counter()
        if now - self._last_idle_update < _IDLE_UPDATE_S:
            return
        self._last_idle_update = now
        with self._lock:
            t = self.clock()
            for servo in self.bus.servos:
                servo.update(t)

    def _handle_bytes(self, data: bytes, received: float) -> None:
        with self._lock:
            self.stats["bytes_in"] += len(data)
            baud = self.current_baud
            results = self.bus.feed(data, baud, now=None, wall_time=received)
            schedule = []
            line_free = received
            for packet, replies in results:
                t = line_free + self._wire_time(len(packet.raw), baud)
                for reply in replies:
                    t += self._latency_s + self._wire_time(len(reply.data), baud, reply.return_delay_s)
                    schedule.append((t, self._apply_reply_faults(reply.data)))
                line_free = t
        for when, payload in schedule:
            if payload is None:
                continue
            _sleep_until(when, busy_s=float("inf") if self._spin_s else _BUSY_WAIT_S)
            self._write(payload)

    def _wire_time(self, n_bytes: int, baud: int, return_delay_s: float = 0.0) -> float:
        if not self.wire_timing:
            return 0.0
        return return_delay_s + transfer_time_s(n_bytes, baud)

    def _apply_reply_faults(self, data: bytes) -> bytes | None:
        if self._drop_fraction and self._rng.random() < self._drop_fraction:
            self.stats["replies_dropped"] += 1
            return None
        if self._corrupt_fraction and self._rng.random() < self._corrupt_fraction:
            self.stats["replies_corrupted"] += 1
            corrupted = bytearray(data)
            index = self._rng.randrange(8, len(corrupted))  # after the instruction byte
            corrupted[index] ^= 1 << self._rng.randrange(8)
            return bytes(corrupted)
        return data

    def _write(self, payload: bytes) -> None:
        if self._closed:
            return
        try:
            os.write(self._master, payload)
            self.stats["replies_sent"] += 1
        except (BlockingIOError, OSError):
            self.stats["replies_dropped"] += 1  # host not reading: the bytes are lost


def _print_flushed(line: str) -> None:
    print(line, flush=True)


def _check_fraction(name: str, fraction: float) -> None:
    if not 0.0 <= fraction <= 1.0:
        raise ConfigError(f"{name} {fraction}: must be between 0 and 1")


def _sleep_until(deadline: float, busy_s: float = _BUSY_WAIT_S) -> None:
    """Sleep until ``deadline`` (perf_counter s): coarse sleep, then busy-wait the last
    ``busy_s`` (in-process hosts: all of it, see ``Emulator.spin_s``)."""
    remaining = deadline - time.perf_counter()
    if remaining > busy_s:
        time.sleep(remaining - busy_s)
    while time.perf_counter() < deadline:
        pass


def _make_link(target: str, link: str) -> None:
    if os.path.islink(link):
        os.unlink(link)
    elif os.path.exists(link):
        raise ConfigError(f"emulator link {link} exists and is not a symlink: remove it or pick another path")
    os.symlink(target, link)


# termios2 (Linux): what pyserial sets for any baud rate, standard or not.
_TCGETS2 = 0x802C542A
_BOTHER = 0o010000
_CBAUD = 0o010017
_STANDARD_BAUDS = {getattr(termios, f"B{b}"): b for b in
                   (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600, 1000000,
                    1152000, 1500000, 2000000, 2500000, 3000000, 3500000, 4000000)
                   if hasattr(termios, f"B{b}")}


def _tty_baud(fd: int) -> int | None:
    """The output baud rate set on tty ``fd``, or None if it cannot be read."""
    if sys.platform.startswith("linux"):
        buf = array.array("I", [0] * 11)
        try:
            fcntl.ioctl(fd, _TCGETS2, buf, True)
            cflag, ospeed = buf[2], buf[10]
            if cflag & _CBAUD == _BOTHER:
                return int(ospeed)
            if cflag & _CBAUD in _STANDARD_BAUDS:
                return _STANDARD_BAUDS[cflag & _CBAUD]
        except OSError:
            pass
    try:
        speed = termios.tcgetattr(fd)[5]
    except termios.error:
        return None
    return _STANDARD_BAUDS.get(speed)


def run_emulator(ids: Iterable[int] = (1,), model: str = "XM430-W350", *, baud: int = 57600,
                 link: str | None = None, wire_timing: bool = True, seed: int = 0,
                 faults: FaultOptions | None = None, print_fn: Callable[[str], None] | None = None,
                 **emulator_options) -> None:
    """Blocking entry point for ``quatgimbal emulate``: serve until Ctrl-C.

    Prints ``port: /dev/pts/N`` (and ``link: PATH``) first, so scripts can pick the port up.
    """
    emulator = Emulator(ids, model, baud=baud, link=link, wire_timing=wire_timing, seed=seed,
                        faults=faults, spin_s=0.0, **emulator_options)
    emulator.serve_forever(print_fn)
