"""Reading TOML tables with error messages that name the file and key path.

Pure Python, no I/O: the config loader (:mod:`quatgimbal.config`) and the trajectory file
parser (:mod:`quatgimbal.trajectory.files`) both read their tables through :class:`Table`,
so an error always reads ``<file>: <key.path>: <what was expected>, got <what came>``.
"""

from __future__ import annotations

import datetime

import math
from pathlib import Path
from typing import Any

from .errors import ConfigError


class Table:
    """A TOML table being read: remembers the file and key path for error messages and
    which keys were used, so unknown keys can be reported."""

    def __init__(self, path: Path, key: str, data: Any):
        self.path, self.key = path, key
        if not isinstance(data, dict):
            self.fail(f"expected a table, got {_describe(data)}")
        self.data = data
        self.used: set[str] = set()

    def where(self, name: str | None = None) -> str:
        if name is None:
            return self.key or "(top level)"
        return f"{self.key}.{name}" if self.key else name

    def fail(self, message: str, name: str | None = None):
        raise ConfigError(f"{self.path}: {self.where(name)}: {message}")

    def get(self, name: str, kind, default=..., check=None):
        self.used.add(name)
        if name not in self.data:
            if default is ...:
                self.fail(f"missing required key (expected {_kind_name(kind)})", name)
            return default
        value = self.data[name]
        if not _is_kind(value, kind):
            self.fail(f"expected {_kind_name(kind)}, got {_describe(value)}", name)
        if check is not None:
            problem = check(value)
            if problem:
                self.fail(problem, name)
        return value

    def vector(self, name: str, length: int, default=...):
        value = self.get(name, list, default)
        if value is default and default is not ...:
            return default
        if len(value) != length or not all(_is_kind(x, float) for x in value):
            self.fail(f"expected a list of {length} numbers, got {value!r}", name)
        return tuple(float(x) for x in value)

    def table(self, name: str, required: bool = True) -> "Table | None":
        self.used.add(name)
        if name not in self.data:
            if required:
                self.fail("missing required table", name)
            return None
        return Table(self.path, self.where(name), self.data[name])

    def finish(self) -> None:
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            known = ", ".join(sorted(self.used))
            self.fail(f"unknown key {unknown[0]!r} (known keys here: {known})")


def _is_kind(value, kind) -> bool:
    if kind is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if kind is int:
        return isinstance(value, int) and not isinstance(value, bool)
    return isinstance(value, kind)


def _kind_name(kind) -> str:
    return {float: "a number", int: "an integer", str: "a string", bool: "true or false",
            list: "a list", dict: "a table",
            datetime.datetime: "a date and time such as 2026-12-18T04:00:00Z"}.get(kind, str(kind))


def _describe(value) -> str:
    return f"{type(value).__name__} {value!r}"


def one_of(*choices):
    return lambda v: None if v in choices else f"expected one of {', '.join(map(repr, choices))}, got {v!r}"


def in_range(lo, hi):
    return lambda v: None if lo <= v <= hi else f"expected a value in [{lo}, {hi}], got {v!r}"


def positive(v):
    return None if v > 0 else f"expected a positive number, got {v!r}"


def non_negative(v):
    return None if v >= 0 else f"expected a number >= 0, got {v!r}"


def unit_vector(table: Table, name: str, value: tuple[float, ...]) -> tuple[float, ...]:
    n = math.sqrt(sum(x * x for x in value))
    if abs(n - 1.0) > 1e-6:
        table.fail(f"expected a unit vector (norm 1 within 1e-6), got {list(value)} with norm {n:.6g}; "
                   f"normalize it", name)
    return tuple(x / n for x in value)
