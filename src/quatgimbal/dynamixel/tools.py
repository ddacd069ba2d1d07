"""Bus tools behind ``quatgimbal scan`` and ``quatgimbal reboot`` (and a calibration read).

- :func:`scan` broadcast-pings a port at each baud rate and lists every servo that
  answers (ID, model, firmware, baud); :func:`format_scan` prints it as a table.
- :func:`reboot_faulted` reads Hardware Error Status of every servo a config names and
  reboots only those with a latched error (or all of them), then checks the error is gone;
  :func:`format_reboot` prints the outcome.
- :func:`present_ticks` reads the raw Present Position of every configured servo, for
  calibrating ``zero_offset_ticks`` (optionally switching the torque off first).

These functions return plain data and never print; the CLI formats.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from ..errors import BackendError, ServoTimeout
from .bus import Bus
from .health import hardware_error_names
from .control_table import HARDWARE_ERROR_STATUS, PRESENT_POSITION, TORQUE_ENABLE, model_name

if TYPE_CHECKING:
    from ..config import GimbalConfig

#: Baud rates :func:`scan` tries by default, most likely first (dynamixel-sdk's
#: PortHandler cannot open 4.5 Mbps).
SCAN_BAUDS = (57600, 1_000_000, 2_000_000, 3_000_000, 4_000_000, 115200, 9600)
#: How long a rebooted servo may take to answer again.
REBOOT_TIMEOUT_S = 3.0


@dataclass(frozen=True)
class FoundServo:
    """One servo that answered a broadcast ping."""

    id: int
    model_name: str
    model_number: int
    firmware: int
    baud: int


def scan(port: str, bauds=None, on_baud=None) -> list[FoundServo]:
    """Broadcast-ping ``port`` at every baud in ``bauds`` (default :data:`SCAN_BAUDS`).

    Returns the servos found, sorted by baud then ID. Each baud takes about 0.8 s (the
    SDK waits for all 253 possible IDs); ``on_baud(baud)`` is called before each (the CLI
    says which it tries). Raises BackendError if the port cannot be opened.
    """
    found: list[FoundServo] = []
    for baud in bauds or SCAN_BAUDS:
        if on_baud is not None:
            on_baud(baud)
        bus = Bus(port, baud, retries=0).open()
        try:
            for servo_id, (number, firmware) in sorted(bus.broadcast_ping().items()):
                found.append(FoundServo(servo_id, model_name(number), number, firmware, baud))
        finally:
            bus.close()
    return found


def format_scan(results: list[FoundServo], port: str | None = None, bauds=None) -> str:
    """A table of :func:`scan` results, or what to check when nothing answered."""
    if not results:
        tried = ", ".join(str(b) for b in (bauds or SCAN_BAUDS))
        where = f" on {port}" if port else ""
        return (f"no servo answered{where} at {tried} baud: check the servos' power supply (the LED blinks "
                f"once at power-up), the cable and the adapter (U2D2 TTL vs RS-485 connector)")
    lines = [f"{'ID':>3}  {'model':<12} {'number':>6}  {'firmware':>8}  {'baud':>8}"]
    for s in results:
        lines.append(f"{s.id:>3}  {s.model_name:<12} {s.model_number:>6}  {s.firmware:>8}  {s.baud:>8}")
    bauds_found = sorted({s.baud for s in results})
    if len(bauds_found) > 1:
        lines.append(f"note: servos answer at different baud rates ({', '.join(map(str, bauds_found))}); "
                     f"one bus needs one rate")
    return "\n".join(lines)


@dataclass(frozen=True)
class RebootResult:
    """What :func:`reboot_faulted` found and did for one configured servo.

    ``errors`` are the latched hardware errors before the reboot (empty: none);
    ``answered`` False if the servo did not answer at all; ``cleared`` whether Hardware
    Error Status read 0 after the reboot (None if not rebooted).
    """

    joint: str
    id: int
    errors: tuple[str, ...]
    answered: bool
    rebooted: bool = False
    cleared: bool | None = None
    remaining: tuple[str, ...] = ()


@dataclass(frozen=True)
class RebootReport:
    """Every configured servo's :class:`RebootResult`, in joint order."""

    port: str
    baud: int
    results: tuple[RebootResult, ...] = field(default_factory=tuple)

    @property
    def rebooted(self) -> list[str]:
        return [r.joint for r in self.results if r.rebooted]

    @property
    def ok(self) -> bool:
        """True if every servo answered and none has an error left."""
        return all(r.answered and not r.remaining and r.cleared is not False for r in self.results)


def _open_config_bus(cfg: "GimbalConfig", port: str | None) -> Bus:
    backend = cfg.backend
    if backend.kind != "dynamixel":
        raise BackendError(f"{cfg.path}: backend.kind is {backend.kind!r}; this needs a Dynamixel config")
    labels = {j.servo.id: j.name for j in cfg.joints}
    return Bus(port or backend.port, backend.baud, latency_timer_ms=backend.latency_timer_ms,
               retries=backend.retries, labels=labels).open()


def reboot_faulted(cfg: "GimbalConfig", port: str | None = None, all: bool = False) -> RebootReport:  # noqa: A002
    """Reboot the configured servos that latched a hardware error (every one if ``all``).

    Reboot is the only way to clear Hardware Error Status; it also resets the RAM
    (torque off, gains, watchdog), which the next open configures again.
    """
    bus = _open_config_bus(cfg, port)
    results = []
    try:
        for joint in cfg.joints:
            servo_id = joint.servo.id
            try:
                status = bus.read_int(servo_id, HARDWARE_ERROR_STATUS, 1, "a read of Hardware Error Status (70)")
            except ServoTimeout:
                results.append(RebootResult(joint.name, servo_id, (), answered=False))
                continue
            errors = tuple(hardware_error_names(status))
            if not (errors or all):
                results.append(RebootResult(joint.name, servo_id, errors, answered=True))
                continue
            bus.reboot(servo_id)
            _wait_until_back(bus, servo_id)
            after = bus.read_int(servo_id, HARDWARE_ERROR_STATUS, 1, "a read of Hardware Error Status (70)")
            remaining = tuple(hardware_error_names(after))
            results.append(RebootResult(joint.name, servo_id, errors, answered=True, rebooted=True,
                                        cleared=not remaining, remaining=remaining))
    finally:
        bus.close()
    return RebootReport(bus.port_name, bus.baud, tuple(results))


def _wait_until_back(bus: Bus, servo_id: int) -> None:
    deadline = time.monotonic() + REBOOT_TIMEOUT_S
    while time.monotonic() < deadline:
        if bus.ping_once(servo_id) is not None:
            return
        time.sleep(0.02)
    raise BackendError(f"{bus.label(servo_id)} did not answer within {REBOOT_TIMEOUT_S:.0f} s after its reboot "
                       f"{bus.where()}: check its power supply")


def format_reboot(report: RebootReport) -> str:
    """One line per configured servo: what was latched and what the reboot did."""
    lines = []
    for r in report.results:
        who = f"{r.joint} (ID {r.id})"
        if not r.answered:
            lines.append(f"{who}: did not answer on {report.port} at {report.baud} baud (check power, cable, ID)")
        elif not r.rebooted:
            lines.append(f"{who}: no hardware error, not rebooted")
        else:
            before = ", ".join(r.errors) or "no error"
            after = "cleared" if r.cleared else f"still latched: {', '.join(r.remaining)} (the cause persists)"
            lines.append(f"{who}: {before} -> rebooted, {after}")
    if report.rebooted:
        lines.append("rebooted servos start with the torque off; the next run configures them again")
    return "\n".join(lines)


def present_ticks(cfg: "GimbalConfig", port: str | None = None, release: bool = False) -> dict[str, int]:
    """{joint: raw Present Position (ticks)} of every configured servo, for calibration.

    With ``release`` the torque is switched off first, so the joints can be turned by
    hand. Put each joint at its 0 rad pose and copy the value into ``zero_offset_ticks``.
    """
    from ..servo.units import from_le

    bus = _open_config_bus(cfg, port)
    try:
        ticks = {}
        for joint in cfg.joints:
            servo_id = joint.servo.id
            if release:
                bus.write(servo_id, TORQUE_ENABLE, 1, 0, "Torque Enable = 0")
            reply = bus.read(servo_id, PRESENT_POSITION, 4, "a read of Present Position (132)")
            ticks[joint.name] = from_le(reply.data, 0, 4)
        return ticks
    finally:
        bus.close()
