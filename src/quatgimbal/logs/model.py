"""``OrientationLog``, the one thing every reader returns, and the checks they share.

A reader collects raw times and quaternions, then calls ``build_log``, which checks every
sample (finite numbers, non-zero and near-unit quaternion, time not going backwards),
either raises ``LogFormatError`` naming the file and the line or message index of the
first bad sample (``on_bad="error"``, the default) or drops the bad samples and counts
them by reason (``on_bad="drop"``), normalizes the quaternions and makes the time start
at zero. It never reorders components or frames.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from ..errors import ConfigError, LogFormatError

ON_BAD = ("error", "drop")
#: a quaternion whose norm is further than this from 1 is reported as "non_unit"
DEFAULT_NORM_TOL = 0.05
#: squared norms below this are a "zero quaternion"
ZERO_NORM2 = 1e-12

#: the reason codes counted in ``meta["drop_reasons"]`` (readers may add their own, e.g.
#: ``orientation_unavailable`` for ROS IMUs without an orientation estimate)
REASON_TEXT = {
    "unparsable": "unparsable row",
    "not_finite": "NaN or infinite value",
    "zero_quaternion": "zero quaternion (cannot represent a rotation)",
    "non_unit": "quaternion far from unit length",
    "time_backwards": "time goes backwards",
}


@dataclass(frozen=True)
class OrientationLog:
    """Orientations read from one log, untouched apart from normalization.

    - ``t``: float64 (N,), seconds from the first kept sample, non-decreasing;
    - ``q``: float64 (N, 4), unit quaternions, scalar last (x, y, z, w), in the log's own
      frame (no frame mapping here; see ``quatgimbal.logs.frames``);
    - ``frame``: ``"BODY->WORLD"`` axis letters (``"FRD->NED"``, ``"FLU->ENU"``,
      ``"RFU->NWU"``...), ``"gimbal-base"`` or ``"unknown"``;
    - ``source``: the path read; ``format``: the reader's name (``"ulog"``, ``"csv"``...);
    - ``meta``: what the reader knows of the source: ``time_origin_s`` (the absolute time
      of ``t == 0`` in the source's clock), topic/message, original component order,
      ``drop_reasons`` and reader-specific facts (estimator resets, AHRS trim...);
    - ``dropped``: how many samples ``on_bad="drop"`` removed.

    The arrays are read-only.
    """

    t: np.ndarray
    q: np.ndarray
    frame: str
    source: str
    format: str
    meta: dict = field(default_factory=dict)
    dropped: int = 0
    #: the line number / message index of each sample in the source (None: the index),
    #: named in messages with ``label`` (``"line "``, ``"'vehicle_attitude' message #"``)
    numbers: np.ndarray | None = None
    label: str = "sample #"

    def __post_init__(self):
        t = np.asarray(self.t, dtype=np.float64)
        q = np.asarray(self.q, dtype=np.float64)
        if t.ndim != 1 or q.shape != (t.shape[0], 4):
            raise ValueError(f"OrientationLog: expected t (N,) and q (N, 4), got {t.shape} and {q.shape}")
        for name, arr in (("t", t), ("q", q)):
            view = arr.view()
            view.flags.writeable = False
            object.__setattr__(self, name, view)

    def where(self, i: int) -> str:
        """Sample ``i``'s place in the source: ``"line 17"``, ``"'ATT' message #3"``."""
        return f"{self.label}{int(self.numbers[i]) if self.numbers is not None else int(i)}"

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def duration(self) -> float:
        """Seconds from the first to the last sample."""
        return float(self.t[-1]) if len(self) else 0.0


def check_on_bad(on_bad: str) -> str:
    if on_bad not in ON_BAD:
        raise ConfigError(f"on_bad: expected one of {', '.join(ON_BAD)}, got {on_bad!r}")
    return on_bad


class Where:
    """Names the place of sample ``i`` in messages: ``"line 17"``, ``"ATT message #3"``.

    ``numbers`` maps sample index -> line number / message index (default: the index).
    """

    def __init__(self, source, label: str = "sample #", numbers=None):
        self.source = str(source)
        self.label = label
        self.numbers = numbers

    def __call__(self, i: int) -> str:
        n = int(self.numbers[i]) if self.numbers is not None else int(i)
        return f"{self.label}{n}"

    def error(self, i: int, problem: str) -> LogFormatError:
        return LogFormatError(f"{self.source}: {self(i)}: {problem}; fix or remove it, "
                              "or pass on_bad='drop' to skip bad samples")


def build_log(
    t_raw,
    q,
    *,
    where: Where,
    fmt: str,
    frame: str,
    meta: Mapping | None = None,
    time_scale: float = 1.0,
    on_bad: str = "error",
    norm_tol: float = DEFAULT_NORM_TOL,
    flags: Mapping[str, tuple[np.ndarray, str]] | None = None,
    pre_dropped: Mapping[str, int] | None = None,
) -> OrientationLog:
    """Check, clean and package samples into an ``OrientationLog``.

    ``t_raw`` (N,) are times in the source's ticks (int64 or float; ``time_scale`` seconds
    per tick: 1e-6 for µs); integer ticks are differenced before scaling so absolute epoch
    nanoseconds keep full resolution. ``q`` (N, 4) is scalar last and any norm.
    ``flags`` adds reader-specific bad-sample masks: reason -> (mask, message).
    ``pre_dropped`` counts samples the reader already dropped (e.g. unparsable rows).
    """
    check_on_bad(on_bad)
    t_raw = np.asarray(t_raw)
    q = np.asarray(q, dtype=np.float64).reshape(-1, 4)
    n = q.shape[0]
    t_float = t_raw.astype(np.float64)
    norm2 = np.einsum("ij,ij->i", q, q)

    masks: dict[str, np.ndarray] = {}
    messages: dict[str, str] = {}
    finite = np.isfinite(t_float) & np.isfinite(q).all(axis=1)
    masks["not_finite"] = ~finite
    with np.errstate(invalid="ignore"):
        masks["zero_quaternion"] = finite & (norm2 < ZERO_NORM2)
        norm = np.sqrt(norm2)
        masks["non_unit"] = finite & ~masks["zero_quaternion"] & (np.abs(norm - 1.0) > norm_tol)
    for reason, (mask, message) in (flags or {}).items():
        masks[reason] = np.asarray(mask, dtype=bool)
        messages[reason] = message
    bad = np.zeros(n, dtype=bool)
    for mask in masks.values():
        bad |= mask
    # Time order is judged among the otherwise good samples only.
    masks["time_backwards"] = _backwards(t_raw, ~bad)
    bad |= masks["time_backwards"]

    if bad.any() and on_bad == "error":
        i = int(np.argmax(bad))
        reason = next(r for r, m in masks.items() if m[i])
        raise where.error(i, _describe(reason, i, t_raw, q, norm2, messages, time_scale, ~bad))

    keep = ~bad
    counts = Counter(dict(pre_dropped or {}))
    for reason, mask in masks.items():
        k = int(np.count_nonzero(mask & bad))
        if k:
            counts[reason] += k
            bad &= ~mask  # count each dropped sample under its first reason only
    if not keep.any():
        raise LogFormatError(f"{where.source}: no valid samples ({_summary(counts) or 'the log is empty'})")

    t_keep = t_raw[keep]
    origin = t_keep[0]
    t = (t_keep - origin).astype(np.float64) * time_scale
    q_keep = q[keep] / norm[keep, None]
    info = dict(meta or {})
    info["time_origin_s"] = float(origin) * time_scale
    info["samples"] = int(t.shape[0])
    info["drop_reasons"] = dict(counts)
    numbers = np.flatnonzero(keep) if where.numbers is None else np.asarray(where.numbers)[keep]
    return OrientationLog(t=t, q=q_keep, frame=frame, source=where.source, format=fmt,
                          meta=info, dropped=int(sum(counts.values())), numbers=numbers, label=where.label)


def _backwards(t_raw: np.ndarray, good: np.ndarray) -> np.ndarray:
    """Good samples earlier than the latest good sample before them."""
    out = np.zeros(t_raw.shape[0], dtype=bool)
    idx = np.flatnonzero(good)
    if idx.size < 2:
        return out
    tg = t_raw[idx]
    latest_before = np.maximum.accumulate(tg)[:-1]
    out[idx[1:]] = tg[1:] < latest_before
    return out


def _describe(reason, i, t_raw, q, norm2, messages, time_scale, good) -> str:
    if reason in messages:
        return messages[reason]
    if reason == "time_backwards":
        earlier = t_raw[:i][good[:i]]
        return (f"time goes backwards ({float(t_raw[i]) * time_scale:.9g} s after "
                f"{float(earlier.max()) * time_scale:.9g} s earlier in the log)")
    if reason == "non_unit":
        return (f"quaternion {q[i].tolist()} has norm {np.sqrt(norm2[i]):.6g}, not near 1: are the "
                "columns/components in the right order? (pass norm_tol= to accept it)")
    values = q[i].tolist()
    if reason == "not_finite":
        return f"NaN or infinite value (t={float(t_raw[i])!r}, q={values})"
    return f"{REASON_TEXT[reason]}: q={values}"


def _summary(counts: Mapping[str, int]) -> str:
    return ", ".join(f"{k} dropped: {v}" for k, v in counts.items() if v)
