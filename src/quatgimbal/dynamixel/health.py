"""What a bus reports about itself and its servos: status-packet error names and hints,
Hardware Error Status names, and the counters of a bus (:class:`BusStats`) and of each servo
(:class:`ServoHealth`)."""

from __future__ import annotations

from dataclasses import asdict, dataclass


ERROR_NAMES = {1: "Result Fail", 2: "Instruction error", 3: "CRC error", 4: "Data Range error",
               5: "Data Length error", 6: "Data Limit error", 7: "Access error"}
ERROR_HINTS = {1: "the servo could not process the instruction",
               2: "the servo does not know this instruction (firmware too old?)",
               4: "the value is outside the item's range",
               5: "the data length does not match the item",
               6: "the value is outside the configured limit",
               7: "EEPROM items need torque off; read-only items cannot be written"}

#: Hardware Error Status (70) bits -> the short names used in messages and JointState.status.
HARDWARE_ERRORS = ((0x01, "input voltage"), (0x04, "overheating"), (0x08, "motor encoder"),
                   (0x10, "electrical shock"), (0x20, "overload"))


def hardware_error_names(status: int) -> list[str]:
    """Hardware Error Status (70) -> names of the set bits, e.g. ["overload"]."""
    names = [name for bit, name in HARDWARE_ERRORS if status & bit]
    unknown = status & ~sum(bit for bit, _ in HARDWARE_ERRORS) & 0xFF
    if unknown:
        names.append(f"hardware error 0x{unknown:02x}")
    return names


@dataclass
class BusStats:
    """Counters of one bus since it was opened (every retry counts its cause;
    ``interrupted``: transactions cut short, e.g. by Ctrl-C, whose port state was reset)."""

    transactions: int = 0
    retries: int = 0
    timeouts: int = 0
    crc_errors: int = 0
    length_errors: int = 0
    instruction_crc_errors: int = 0
    stale_replies: int = 0
    fast_sync_reads: int = 0
    sync_reads: int = 0
    sync_writes: int = 0
    interrupted: int = 0

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass
class ServoHealth:
    """One servo's bus health since the bus opened: ``transactions`` it was asked in,
    ``retries`` (attempts after a failed one), ``timeouts`` (no reply), ``crc_errors`` (its
    reply, or the instruction it heard, corrupted or cut short), ``worst_latency_ms`` (the
    longest time from sending an instruction to its reply, retries not included)."""

    transactions: int = 0
    retries: int = 0
    timeouts: int = 0
    crc_errors: int = 0
    worst_latency_ms: float = 0.0

    def note(self, attempt: int, outcome: str, latency_s: float) -> None:
        """One attempt's ``outcome`` for this servo: "ok", "timeout" or a garbled kind."""
        if attempt == 0:
            self.transactions += 1
        else:
            self.retries += 1
        if outcome == "ok":
            self.worst_latency_ms = max(self.worst_latency_ms, latency_s * 1000.0)
        elif outcome == "timeout":
            self.timeouts += 1
        else:
            self.crc_errors += 1
