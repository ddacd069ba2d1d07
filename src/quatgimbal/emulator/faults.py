"""Faults an emulator can inject: dropped, corrupted or late replies, silent servos,
latched hardware errors, a port that closes."""

from __future__ import annotations

from dataclasses import dataclass

from ..dynamixel.control_table import HARDWARE_ERROR_BITS
from ..errors import ConfigError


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
