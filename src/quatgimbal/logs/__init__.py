"""Read recorded orientations (drones, phones, IMU boards, ROS robots) for replay.

``read_log(path, format=None, **options)`` returns an ``OrientationLog`` (times from 0 s,
unit quaternions scalar last, in the log's own frame); ``prepare(log, ...)`` maps the
frame to the gimbal base convention, tares and resamples it onto the control rate.

Formats (``format=`` forces one; otherwise detected from the content and extension) and
their own options:

- ``runcsv``: quatgimbal's ``run.csv``; ``which``;
- ``csv``: CSV/TSV/whitespace tables; ``columns``, ``time_unit``, ``angle_unit``,
  ``euler_seq``, ``delimiter``;
- ``jsonl``: JSON Lines (``.jsonl``, ``.ndjson``); as ``csv`` without ``delimiter``;
- ``ximu3``: x-IMU3 ``Quaternion.csv`` / ``EulerAngles.csv`` exports;
- ``sensorlogger``: the Sensor Logger app's ``Orientation.csv``;
- ``ulog``: PX4 ``.ulg`` (pyulog); ``topic``, ``instance``, ``field``;
- ``dataflash``: ArduPilot ``.bin`` (pymavlink); ``message``, ``core``;
- ``rosbag1`` / ``rosbag2``: ROS ``.bag``; ROS 2 bag folder, ``.mcap``, ``.db3``
  (rosbags); ``topic``, ``time_source``.

Options for every format: ``on_bad`` (``"error"`` or ``"drop"``), ``norm_tol`` (how far
from 1 a quaternion's norm may be), ``frame`` (declare or override the log's frame).
The binary formats need the optional extra ``pip install 'quatgimbal[logs]'``.
"""

from __future__ import annotations

import importlib
import inspect
from dataclasses import replace
from pathlib import Path

from ..errors import ConfigError, LogFormatError
from .frames import FrameMap, canonical_frame, frame_map, parse_frame, to_gimbal_base
from .model import OrientationLog
from .prepare import DEFAULT_MAX_GAP_S, GAP_POLICIES, Prepared, prepare

__all__ = ["OrientationLog", "read_log", "detect_format", "FORMATS", "prepare", "Prepared", "DEFAULT_MAX_GAP_S",
           "GAP_POLICIES",
           "to_gimbal_base", "frame_map", "parse_frame", "canonical_frame", "FrameMap"]

#: format name -> (module, function)
FORMATS = {
    "runcsv": ("runcsv", "read"),
    "csv": ("table", "read"),
    "jsonl": ("table", "read_jsonl"),
    "ximu3": ("ximu3", "read"),
    "sensorlogger": ("sensorlogger", "read"),
    "ulog": ("ulog", "read"),
    "dataflash": ("dataflash", "read"),
    "rosbag1": ("rosbag", "read"),
    "rosbag2": ("rosbag", "read"),
}
MAGIC = (
    (b"ULog\x01\x12\x35", "ulog"),
    (b"#ROSBAG V2.0", "rosbag1"),
    (b"\x89MCAP", "rosbag2"),
    (b"SQLite format 3\x00", "rosbag2"),
    (b"\xa3\x95", "dataflash"),
)
BINARY_EXTENSIONS = {".ulg": "ulog", ".bin": "dataflash", ".bag": "rosbag1", ".mcap": "rosbag2", ".db3": "rosbag2"}
JSONL_EXTENSIONS = (".jsonl", ".ndjson")


def _reader(fmt: str):
    module, func = FORMATS[fmt]
    return getattr(importlib.import_module(f"{__name__}.{module}"), func)


def detect_format(path) -> str:
    """The format name of ``path`` from its first bytes, extension and (text) header."""
    path = Path(path)
    if path.is_dir():
        if (path / "metadata.yaml").is_file():
            return "rosbag2"
        raise LogFormatError(f"{path}: a folder but not a ROS 2 bag (no metadata.yaml)")
    if not path.is_file():
        raise LogFormatError(f"{path}: no such file")
    with open(path, "rb") as f:
        head = f.read(64)
    by_content = next((fmt for magic, fmt in MAGIC if head.startswith(magic)), None)
    by_extension = BINARY_EXTENSIONS.get(path.suffix.lower())
    if by_content is not None:
        if by_extension is not None and by_extension != by_content:
            raise LogFormatError(f"{path}: the extension says {by_extension} but the content is {by_content}; "
                                 "pass format= to choose")
        return by_content
    if by_extension is not None:
        raise LogFormatError(f"{path}: does not start like a {by_extension} log (first bytes {head[:8]!r}); "
                             "the file may be damaged, or pass format=")
    return _detect_text(path, head)


def _detect_text(path: Path, head: bytes) -> str:
    from .runcsv import is_run_csv
    from .sensorlogger import is_sensor_logger
    from .table import header_names
    from .ximu3 import is_ximu3

    try:
        head.decode("utf-8")
        binary = b"\x00" in head
    except UnicodeDecodeError as exc:
        binary = exc.start < len(head) - 3  # else only a multi-byte character cut at the end
    if binary:
        raise LogFormatError(f"{path}: not a known log format (binary content, first bytes {head[:8]!r}); "
                             "pass format=")
    if path.suffix.lower() in JSONL_EXTENSIONS or head.lstrip().startswith(b"{"):
        return "jsonl"
    names = header_names(path)
    stripped = [n.strip().strip('"') for n in names or []]
    if is_run_csv(stripped):
        return "runcsv"
    if is_sensor_logger(stripped):
        return "sensorlogger"
    if is_ximu3(stripped):
        return "ximu3"
    return "csv"


def read_log(path, format: str | None = None, *, frame: str | None = None, **options) -> OrientationLog:
    """Read an orientation log (see the module doc for formats and options).

    ``frame`` declares the log's frame (required before replaying a ``csv``/``jsonl`` log,
    whose frame is ``"unknown"``) or overrides a reader's; the reader's own choice stays in
    ``meta["frame_native"]``. Raises ``LogFormatError`` for unreadable input (naming the
    file and the line or message index), ``MissingDependency`` without the optional
    libraries, ``ConfigError`` for an option the format does not take.
    """
    path = Path(path)
    if format is None:
        format = detect_format(path)
    elif format not in FORMATS:
        raise ConfigError(f"format: expected one of {', '.join(FORMATS)}, got {format!r}")
    reader = _reader(format)
    accepted = [p for p in inspect.signature(reader).parameters if p != "path"]
    unknown = sorted(set(options) - set(accepted))
    if unknown:
        raise ConfigError(f"{path}: option(s) {', '.join(unknown)} do not apply to {format} logs; "
                          f"{format} accepts: {', '.join(accepted + ['frame'])}")
    if frame is not None:
        frame = canonical_frame(frame)
    log = reader(path, **options)
    if frame is not None and frame != log.frame:
        log = replace(log, frame=frame, meta={**log.meta, "frame_native": log.frame})
    return log
