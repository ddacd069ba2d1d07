"""The SDK-facing bus layer: one serial port, Protocol 2.0 transactions through dynamixel-sdk.

Everything here goes through ``dynamixel_sdk``'s own ``PortHandler`` and
``Protocol2PacketHandler`` (unpatched). Where the SDK's group helpers throw information
away, this module calls the packet handler's lower-level functions itself:

- ``GroupSyncRead.rxPacket`` drops every servo's ERR byte (so the Alert bit of a latched
  hardware error would go unseen) and stops at the first servo that fails. ``block_read``
  sends the same Sync Read / Fast Sync Read instruction (``syncReadTx``) and parses the
  replies itself with ``rxPacket``, keeping each servo's ERR byte, accepting replies in any
  order and re-asking only the servos that did not answer.
- A Fast Sync Read reply is one packet whose parts (``ERR ID data CRC``) each end with the
  running CRC from the packet start: the parts before a break are verified and kept.

Failures are classified and counted in :class:`BusStats`: a missing reply (timeout), a
reply with a bad CRC, a reply shorter than its LEN (length error), a servo that reports
it received a corrupted instruction (ERR number 3). All are retried ``retries`` times;
then the caller gets ``ServoTimeout`` (no answer) or ``BackendError`` (garbled answers),
naming the joint, the ID, the port and the baud. A port that disappears (unplugged
adapter, closed pseudo-terminal) raises ``BackendError`` at once and marks the bus lost.

``dynamixel_sdk.port_handler.LATENCY_TIMER`` is a module global the SDK reads at call
time for every timeout (bytes x time per byte + 2 x LATENCY_TIMER + 2 ms); the bus sets it
to its latency timer before each transaction, so two buses in one process each get theirs.
"""

from __future__ import annotations

import os
import termios
import time
import warnings

from ..errors import BackendError, ServoTimeout
from ..servo.units import from_le, le_bytes
from .adapter import adapter_latency_ms, latency_advice
from .health import ERROR_HINTS, ERROR_NAMES, BusStats, ServoHealth

# Protocol 2.0 status-packet offsets (the SDK's) and ERR-byte meaning.
_ID, _LEN_L, _LEN_H, _INST, _ERR = 4, 5, 6, 7, 8
ALERT_BIT = 0x80
_ERR_CRC = 3
#: Failure kinds of one attempt, as the messages name them.
_FAILURE_TEXT = {"crc": "replies with a bad CRC", "length": "truncated replies (length errors)",
                 "instruction crc": "the servo received corrupted instructions (CRC error)"}


class Reply:
    """A servo's answer to a read: ``error`` is its ERR byte, ``data`` the bytes read."""

    __slots__ = ("error", "data")

    def __init__(self, error: int, data: bytes):
        self.error, self.data = error, data

    @property
    def alert(self) -> bool:
        return bool(self.error & ALERT_BIT)


class Bus:
    """One opened serial port speaking Protocol 2.0 through dynamixel-sdk.

    ``labels`` maps servo IDs to joint names for messages ("pitch (ID 3)"). ``retries``
    is how many times a transaction is repeated after the first failed attempt.
    """

    def __init__(self, port: str, baud: int, *, latency_timer_ms: int = 1, retries: int = 3,
                 labels: dict[int, str] | None = None):
        self.port_name = port
        self.baud = baud
        self.latency_timer_ms = latency_timer_ms
        self.retries = retries
        self.labels = dict(labels or {})
        self.stats = BusStats()
        #: {servo ID: ServoHealth} of every servo a transaction addressed
        self.health: dict[int, ServoHealth] = {}
        self.lost: str | None = None
        self._sdk = _import_sdk()
        self._port = None
        self._ph = None

    # ------------------------------------------------------------------ open / close

    def open(self) -> "Bus":
        """Open the port at the bus's baud; raises BackendError naming what to check."""
        sdk = self._sdk
        path = self.port_name
        if not os.path.exists(path):
            raise BackendError(
                f"serial port {path} does not exist: is the USB adapter (U2D2) plugged in and is this its "
                f"name? (ls /dev/ttyUSB* /dev/serial/by-id/; give another with --port)")
        self._check_adapter_latency()
        port = sdk.PortHandler(path)
        if port.getCFlagBaud(self.baud) <= 0:
            raise BackendError(f"{path}: dynamixel-sdk cannot open a port at {self.baud} baud; use one of "
                               f"57600, 115200, 1000000, 2000000, 3000000, 4000000 (and set the servos to match)")
        try:
            port.baudrate = self.baud
            port.openPort()
        except Exception as exc:  # pyserial raises SerialException / OSError / ValueError
            hint = ("add yourself to the 'dialout' group (sudo usermod -aG dialout $USER, then log in again)"
                    if isinstance(exc, PermissionError) or "ermission" in str(exc) else
                    "check that no other program (Dynamixel Wizard, another run) holds the port")
            raise BackendError(f"cannot open serial port {path} at {self.baud} baud: {exc}; {hint}") from None
        self._port = port
        self._ph = sdk.PacketHandler(2.0)
        return self

    def close(self) -> None:
        """Close the port (idempotent; a lost port is just forgotten)."""
        port, self._port = self._port, None
        if port is not None and port.is_open:
            try:
                port.closePort()
            except Exception:  # the device may be gone already
                pass

    def _check_adapter_latency(self) -> None:
        """Warn when the USB adapter's latency timer is above ours, and wait that long.

        The adapter holds received bytes up to its latency timer (16 ms by default), so the
        SDK's timeouts must cover it: the larger of the two is used.
        """
        found = adapter_latency_ms(self.port_name)
        if found is None:
            return
        adapter_ms, sysfs = found
        if adapter_ms > self.latency_timer_ms:
            warnings.warn(latency_advice(self.port_name, adapter_ms, self.latency_timer_ms, sysfs),
                          UserWarning, stacklevel=3)
            self.latency_timer_ms = adapter_ms

    # ------------------------------------------------------------------ naming

    def label(self, servo_id: int) -> str:
        """"pitch (ID 3)" for a labelled servo, "ID 3" otherwise."""
        name = self.labels.get(servo_id)
        return f"{name} (ID {servo_id})" if name else f"ID {servo_id}"

    def where(self) -> str:
        return f"on {self.port_name} at {self.baud} baud"

    def _no_answer(self, ids) -> ServoTimeout:
        who = " and ".join(self.label(i) for i in sorted(ids))
        exc = ServoTimeout(
            f"{who} did not answer {self.where()} after {self.retries} retries: check power, cable, ID and "
            f"baud (`quatgimbal scan --port {self.port_name}` lists what answers)")
        exc.servo_ids = tuple(sorted(ids))
        return exc

    def _garbled(self, ids, kinds) -> BackendError:
        who = " and ".join(self.label(i) for i in sorted(ids))
        what = " and ".join(_FAILURE_TEXT[k] for k in sorted(set(kinds)))
        return BackendError(
            f"{who}: {what} in all {self.retries + 1} attempts {self.where()}: check the cable and "
            f"connectors, keep the bus short, or lower the baud rate")

    # ------------------------------------------------------------------ SDK calls

    def _begin(self):
        """The SDK objects for one transaction (raises if the port is gone)."""
        if self.lost:
            raise BackendError(self.lost)
        if self._port is None:
            raise BackendError(f"the bus {self.where()} is closed")
        port = self._port
        if port.is_using:
            # A transaction was cut short (Ctrl-C while the SDK waited for a reply): one bus is
            # one thread, so nothing else uses the port. Without this every later packet,
            # the shutdown writes included, is refused with COMM_PORT_BUSY.
            port.is_using = False
            self._call(port.clearPort)  # the interrupted reply's bytes are not this one's
            self.stats.interrupted += 1
        self._sdk.port_handler.LATENCY_TIMER = self.latency_timer_ms
        self.stats.transactions += 1
        return port, self._ph

    def _port_lost(self, exc: BaseException) -> BackendError:
        self.lost = (f"lost serial port {self.port_name} ({exc}): the adapter was unplugged or the port closed; "
                     f"the servos keep their last goal (and stop when their bus watchdog expires). Reconnect and "
                     f"start again")
        self.close()
        return BackendError(self.lost)

    def _call(self, fn, *args):
        """Run one SDK call, turning a vanished port into BackendError."""
        try:
            return fn(*args)
        except (OSError, termios.error, self._sdk.serial_exception) as exc:
            raise self._port_lost(exc) from None
        except TypeError as exc:  # pyserial on a closed fd: "'NoneType' object ..."
            if self._port is not None and not self._port.ser.is_open:
                raise self._port_lost(exc) from None
            raise

    def _classify(self, result: int, packet, truncated: str = "length") -> str:
        """Count a failed receive; returns "timeout", "crc" or "length".

        A complete packet that failed is a CRC error; a partial one a length error (or,
        for a Fast Sync Read chain that broke off, ``truncated="timeout"``: a servo did
        not add its part).
        """
        kind = "timeout"
        if result == self._sdk.COMM_RX_CORRUPT and packet:
            complete = len(packet) >= 7 and len(packet) >= (packet[_LEN_L] | (packet[_LEN_H] << 8)) + 7
            kind = "crc" if complete else truncated
        if kind == "crc":
            self.stats.crc_errors += 1
        elif kind == "length":
            self.stats.length_errors += 1
        else:
            self.stats.timeouts += 1
        return kind

    def _check_error(self, servo_id: int, error: int, what: str) -> bool:
        """Raise for an ERR number (except CRC); True when the servo saw a corrupted instruction."""
        number = error & 0x7F
        if number == 0:
            return False
        if number == _ERR_CRC:
            self.stats.instruction_crc_errors += 1
            return True
        name = ERROR_NAMES.get(number, f"error number {number}")
        hint = ERROR_HINTS.get(number, "")
        raise BackendError(f"{self.label(servo_id)} refused {what}: {name}" + (f" ({hint})" if hint else ""))

    def _attempts(self):
        """Yield attempt numbers 0..retries, counting each retry."""
        for attempt in range(self.retries + 1):
            if attempt:
                self.stats.retries += 1
            yield attempt

    def _receive_one(self, port, ph, servo_id: int, params: int):
        """Receive the status packet of ``servo_id`` with ``params`` parameter bytes.

        Packets of other servos are skipped, and so are this servo's packets of the wrong
        length: a late reply to an earlier instruction (a ping's model number taken for a
        read's value) that arrived after its timeout. An error status is always taken.
        """
        while True:
            packet, result = self._call(ph.rxPacket, port, False)
            if result != self._sdk.COMM_SUCCESS:
                return packet, result
            if packet[_ID] != servo_id:
                continue
            if (packet[_LEN_L] | (packet[_LEN_H] << 8)) - 4 == params or packet[_ERR] & 0x7F:
                return packet, result
            self.stats.stale_replies += 1

    def _transact(self, servo_id: int, txpacket: list[int], what: str, timeout_bytes: int,
                  params: int = 0) -> list[int]:
        """Send an instruction to one servo and return its status packet (with retries);
        ``params`` is the number of parameter bytes the status must carry."""
        sdk = self._sdk
        failure = "timeout"
        health = self.health.setdefault(servo_id, ServoHealth())
        for attempt in self._attempts():
            port, ph = self._begin()
            sent = time.perf_counter()
            result = self._call(ph.txPacket, port, list(txpacket))
            if result != sdk.COMM_SUCCESS:
                port.is_using = False
                raise BackendError(f"{self.port_name}: could not send {what} to {self.label(servo_id)}: "
                                   f"{ph.getTxRxResult(result)}")
            port.setPacketTimeout(timeout_bytes)
            packet, result = self._receive_one(port, ph, servo_id, params)
            if result != sdk.COMM_SUCCESS:
                failure = self._classify(result, packet)
                health.note(attempt, failure, 0.0)
                continue
            if self._check_error(servo_id, packet[_ERR], what):
                failure = "instruction crc"
                health.note(attempt, failure, 0.0)
                continue
            health.note(attempt, "ok", time.perf_counter() - sent)
            return packet
        if failure == "timeout":
            raise self._no_answer([servo_id])
        raise self._garbled([servo_id], [failure])

    @staticmethod
    def _instruction(servo_id: int, instruction: int, params=()) -> list[int]:
        length = len(params) + 3
        return [0, 0, 0, 0, servo_id, length & 0xFF, length >> 8, instruction, *params, 0, 0]

    # ------------------------------------------------------------------ transactions

    def ping(self, servo_id: int) -> int:
        """Ping one servo; returns its model number. Raises ServoTimeout after the retries."""
        packet = self._transact(servo_id, self._instruction(servo_id, self._sdk.INST_PING), "a ping", 14, params=3)
        return packet[_ERR + 1] | (packet[_ERR + 2] << 8)

    def ping_once(self, servo_id: int) -> int | None:
        """One ping without retries or counting a failure as an error; model number or None."""
        port, ph = self._begin()
        model, result, _ = self._call(ph.ping, port, servo_id)
        return model if result == self._sdk.COMM_SUCCESS else None

    def broadcast_ping(self) -> dict[int, tuple[int, int]]:
        """Every servo that answers a broadcast ping: {id: (model number, firmware)}."""
        port, ph = self._begin()
        found, result = self._call(ph.broadcastPing, port)
        return {servo_id: (model, firmware) for servo_id, (model, firmware) in found.items()}

    def read(self, servo_id: int, address: int, size: int, what: str | None = None) -> Reply:
        """Read ``size`` bytes at ``address`` of one servo (with retries)."""
        what = what or f"a read of {size} bytes at address {address}"
        params = (address & 0xFF, address >> 8, size & 0xFF, size >> 8)
        packet = self._transact(servo_id, self._instruction(servo_id, self._sdk.INST_READ, params), what,
                                size + 11, params=size)
        data = bytes(packet[_ERR + 1:_ERR + 1 + size])
        if len(data) != size:
            raise BackendError(f"{self.label(servo_id)} answered {what} with {len(data)} bytes instead of {size}")
        return Reply(packet[_ERR], data)

    def read_int(self, servo_id: int, address: int, size: int, what: str | None = None,
                 is_signed: bool = False) -> int:
        return from_le(self.read(servo_id, address, size, what).data, 0, size, is_signed)

    def write(self, servo_id: int, address: int, size: int, value: int, what: str | None = None) -> int:
        """Write ``value`` (``size`` bytes, two's complement if negative) and check the status.

        Returns the status ERR byte (the Alert bit may be set); an error number raises.
        """
        return self.write_bytes(servo_id, address, le_bytes(value, size), what)

    def write_bytes(self, servo_id: int, address: int, data: list[int], what: str | None = None) -> int:
        """Write the bytes ``data`` at ``address`` in one Write instruction (see :meth:`write`)."""
        what = what or f"a write at address {address}"
        params = (address & 0xFF, address >> 8, *data)
        packet = self._transact(servo_id, self._instruction(servo_id, self._sdk.INST_WRITE, params), what, 11)
        return packet[_ERR]

    def write_no_reply(self, servo_id: int, address: int, size: int, value: int) -> None:
        """Write without waiting for a status (for Status Return Level or a broadcast)."""
        port, ph = self._begin()
        result = self._call(ph.writeTxOnly, port, servo_id, address, size, le_bytes(value, size))
        if result != self._sdk.COMM_SUCCESS:
            raise BackendError(f"{self.port_name}: could not send a write: {ph.getTxRxResult(result)}")

    def sync_write(self, address: int, size: int, values: dict[int, int]) -> None:
        """One Sync Write of ``size`` bytes at ``address``: {id: value}. No reply to wait for."""
        param = []
        for servo_id, value in values.items():
            param.append(servo_id)
            param += le_bytes(value, size)
        port, ph = self._begin()
        self.stats.sync_writes += 1
        result = self._call(ph.syncWriteTxOnly, port, address, size, param, len(param))
        if result != self._sdk.COMM_SUCCESS:
            port.is_using = False
            raise BackendError(f"{self.port_name}: could not send a Sync Write: {ph.getTxRxResult(result)}")

    def reboot(self, servo_id: int) -> None:
        """Send Reboot (0x08) and wait for its status (the only way to clear Hardware Error Status)."""
        self._transact(servo_id, self._instruction(servo_id, self._sdk.INST_REBOOT), "a reboot", 11)

    def factory_reset(self, servo_id: int, option: int) -> None:
        """Send Factory Reset (0x06) with ``option`` (0xFF all, 0x01 all but ID, 0x02 all but ID
        and baud) and wait for its status; the servo then restarts."""
        self._transact(servo_id, self._instruction(servo_id, self._sdk.INST_FACTORY_RESET, [option]),
                       f"a factory reset (option 0x{option:02X})", 11)

    def exchange_raw(self, servo_id: int, instruction: int, params=(), reply_bytes: int = 14) -> bytes:
        """Send one instruction and return every byte that arrives until the SDK's packet
        timeout for ``reply_bytes`` (no parsing, no retry): for telling one answer from two
        servos answering at once (see ``bringup.count_answers``)."""
        port, ph = self._begin()
        result = self._call(ph.txPacket, port, self._instruction(servo_id, instruction, list(params)))
        if result != self._sdk.COMM_SUCCESS:
            port.is_using = False
            raise BackendError(f"{self.port_name}: could not send an instruction to ID {servo_id}: "
                               f"{ph.getTxRxResult(result)}")
        port.setPacketTimeout(reply_bytes)
        data = bytearray()
        while True:
            chunk = self._call(port.readPort, 4096)
            data += chunk
            if not chunk and port.isPacketTimeout():
                break
        port.is_using = False
        return bytes(data)

    def block_read(self, ids: list[int], address: int, size: int, fast: bool) -> dict[int, Reply]:
        """One Sync Read (or Fast Sync Read) of the same block from every servo in ``ids``.

        Servos that do not answer (or whose reply is garbled) are asked again, up to
        ``retries`` times, in one instruction for all of them. Returns {id: Reply}.

        A Fast Sync Read chain stops at the first servo that does not answer, hiding the
        ones after it; so the last retry of a fast read is a plain Sync Read, in which each
        servo answers on its own and a timeout names exactly the silent ones.
        """
        replies: dict[int, Reply] = {}
        pending = list(ids)
        failures: dict[int, str] = {}
        for attempt in self._attempts():
            last_retry = attempt > 0 and attempt == self.retries
            read = self._fast_read_once if fast and not last_retry else self._sync_read_once
            sent = time.perf_counter()
            got, failures = read(pending, address, size)
            latency = time.perf_counter() - sent
            for servo_id in pending:
                outcome = "ok" if servo_id in got else failures.get(servo_id, "timeout")
                self.health.setdefault(servo_id, ServoHealth()).note(attempt, outcome, latency)
            replies.update(got)
            pending = [i for i in pending if i not in replies]
            if not pending:
                return replies
        silent = [i for i in pending if failures.get(i, "timeout") == "timeout"]
        if silent:
            raise self._no_answer(silent)
        raise self._garbled(pending, [failures[i] for i in pending])

    def probe_fast_read(self, ids: list[int], address: int, size: int) -> bool:
        """True if every servo in ``ids`` answers a Fast Sync Read (tried retries + 1 times)."""
        for _ in self._attempts():
            got, _ = self._fast_read_once(list(ids), address, size)
            if len(got) == len(ids):
                return True
        return False

    def _send_sync_read(self, ids, address, size, fast: bool):
        """Send a (Fast) Sync Read; returns (port, packet handler) with the port in use."""
        port, ph = self._begin()
        if fast:
            self.stats.fast_sync_reads += 1
        else:
            self.stats.sync_reads += 1
        result = self._call(ph.syncReadTx, port, address, size, list(ids), len(ids), fast)
        if result != self._sdk.COMM_SUCCESS:
            port.is_using = False
            raise BackendError(f"{self.port_name}: could not send a {'Fast ' if fast else ''}Sync Read: "
                               f"{ph.getTxRxResult(result)}")
        return port, ph

    def _sync_read_once(self, ids, address, size):
        sdk = self._sdk
        port, ph = self._send_sync_read(ids, address, size, fast=False)
        got: dict[int, Reply] = {}
        failures: dict[int, str] = {}
        wanted = set(ids)
        complete = 0  # status packets received whole, good or not: one per servo
        while complete < len(wanted) and wanted - set(got):
            packet, result = self._call(ph.rxPacket, port, False)
            if result != sdk.COMM_SUCCESS:
                kind = self._classify(result, packet)
                missing = wanted - set(got)
                if kind != "timeout" and packet and len(packet) > _ID and packet[_ID] in missing:
                    failures[packet[_ID]] = kind
                if kind == "crc":
                    complete += 1
                    continue  # a complete packet: the next servo's reply may follow
                break
            servo_id = packet[_ID]
            params = (packet[_LEN_L] | (packet[_LEN_H] << 8)) - 4
            if servo_id not in wanted or servo_id in got or (params != size and not packet[_ERR] & 0x7F):
                self.stats.stale_replies += 1  # a late reply to an earlier instruction
                continue
            complete += 1
            if self._check_error(servo_id, packet[_ERR], f"a Sync Read of address {address}"):
                failures[servo_id] = "instruction crc"
                continue
            got[servo_id] = Reply(packet[_ERR], bytes(packet[_ERR + 1:_ERR + 1 + size]))
        port.is_using = False
        return got, failures

    def _fast_read_once(self, ids, address, size):
        sdk = self._sdk
        port, ph = self._send_sync_read(ids, address, size, fast=True)
        expected_length = 1 + len(ids) * (size + 4)  # INST + parts; the last part's CRC ends the packet
        while True:
            packet, result = self._call(ph.rxPacket, port, True)
            if result != sdk.COMM_SUCCESS or (packet[_LEN_L] | (packet[_LEN_H] << 8)) == expected_length:
                break
            self.stats.stale_replies += 1  # a whole packet, but not the answer to this instruction
        got: dict[int, Reply] = {}
        failures: dict[int, str] = {}
        if result != sdk.COMM_SUCCESS:
            failures = dict.fromkeys(ids, self._classify(result, packet, truncated="timeout"))
        # Parts: ERR ID data CRC, each CRC the running CRC from the packet start. A whole
        # packet's CRC was checked by the SDK; a broken or garbled one is checked part by
        # part, so the parts before the break are kept.
        verified = result == sdk.COMM_SUCCESS
        wanted = set(ids)
        start = _ERR
        part = size + 4
        if packet and len(packet) > _INST and packet[_ID] == sdk.BROADCAST_ID and packet[_INST] == 0x55:
            crc = 0
            checked = 0
            while start + part <= len(packet):
                end = start + 2 + size
                if not verified:
                    crc = ph.updateCRC(crc, packet[checked:end], end - checked)  # running CRC, continued
                    checked = end
                    if crc != packet[end] | (packet[end + 1] << 8):
                        break
                    crc = ph.updateCRC(crc, packet[end:end + 2], 2)
                    checked = end + 2
                error, servo_id = packet[start], packet[start + 1]
                if servo_id in wanted:
                    if self._check_error(servo_id, error, f"a Fast Sync Read of address {address}"):
                        failures[servo_id] = "instruction crc"
                    else:
                        got[servo_id] = Reply(error, bytes(packet[start + 2:end]))
                start += part
        for servo_id in got:
            failures.pop(servo_id, None)
        return got, failures


class _Sdk:
    """The dynamixel_sdk names the bus uses, imported once on first open."""

    def __init__(self):
        import dynamixel_sdk
        import serial
        from dynamixel_sdk import port_handler, robotis_def

        self.port_handler = port_handler
        self.PortHandler = dynamixel_sdk.PortHandler
        self.PacketHandler = dynamixel_sdk.PacketHandler
        self.serial_exception = serial.SerialException
        for name in ("COMM_SUCCESS", "COMM_RX_TIMEOUT", "COMM_RX_CORRUPT", "BROADCAST_ID", "INST_PING",
                     "INST_READ", "INST_WRITE", "INST_REBOOT", "INST_FACTORY_RESET"):
            setattr(self, name, getattr(robotis_def, name))


_SDK: _Sdk | None = None


def _import_sdk() -> _Sdk:
    global _SDK
    if _SDK is None:
        _SDK = _Sdk()
    return _SDK
