"""Where the CLI finds project files and puts records."""

from __future__ import annotations

import time
from pathlib import Path

from .. import shipped


def project_path(relative: str) -> Path:
    """A path given relative to the project: taken from the current directory when it
    exists there, else from the shipped files (``configs/...``, ``sim/...``)."""
    path = Path(relative)
    if path.is_absolute() or path.exists():
        return path
    packaged = shipped.root() / relative
    return packaged if packaged.exists() else path


def config_path(text: str) -> Path:
    """``--config``: a config file, or a shipped config by name (``sim-3axis``)."""
    return shipped.config_path(text)


def trajectory_path(text: str) -> Path:
    """A trajectory file, or a shipped trajectory by name (``demo``)."""
    return shipped.trajectory_path(text)


def default_out(command: str) -> Path:
    """The default record folder of a command: ``runs/<command>-<timestamp>``."""
    return Path("runs") / f"{command}-{time.strftime('%Y%m%d-%H%M%S')}"
