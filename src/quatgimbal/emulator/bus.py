"""The emulated bus: instruction packets in, status packets out, for a set of servos.

:class:`EmulatedBus` dispatches each instruction to the :class:`~.servo.EmulatedServo` it
addresses (unicast, broadcast, Sync/Bulk/Fast reads, Status Return Level, which servos
hear the current baud rate). It is pure: feed it bytes, get the replies with their return
delays (:class:`Reply`); the conformance tests use it directly, and :class:`~.server.Emulator`
puts it on a pseudo-terminal.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from ..dynamixel.protocol import (
    BROADCAST_ID,
    MAX_LENGTH_FIELD,
    CorruptPacket,
    ErrorNumber,
    Instruction,
    InstructionPacket,
    PacketParser,
    build_fast_status,
    build_status,
)
from .collision import collide
from .servo import EmulatedServo

__all__ = ["EmulatedBus", "ManualClock", "Reply"]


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
        self.stats = {"packets": 0, "crc_errors": 0, "ignored_baud": 0, "replies": 0, "collisions": 0}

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
        hearing = [s for s in self.servos if s.connected and s.id not in self.silenced and not s.booting(now)]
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
        replies = self._collide_same_ids(self._dispatch(packet, targets, now))
        self.stats["replies"] += len(replies)
        return replies

    def _collide_same_ids(self, replies: list[Reply]) -> list[Reply]:
        """Servos sharing an ID answer at the same moment: one garbled transmission (see
        :mod:`.collision`) instead of two clean status packets."""
        groups: dict[int, list[Reply]] = {}
        for reply in replies:
            groups.setdefault(reply.servo_id, []).append(reply)
        if all(len(group) == 1 for group in groups.values()):
            return replies
        merged = []
        for servo_id, group in groups.items():
            if len(group) > 1:
                self.stats["collisions"] += 1
                merged.append(Reply(collide([r.data for r in group]), group[0].return_delay_s, servo_id))
            else:
                merged.append(group[0])
        return merged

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
