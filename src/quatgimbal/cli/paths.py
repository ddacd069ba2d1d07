"""Where the CLI finds project files and puts records."""

from __future__ import annotations

import time
from pathlib import Path

#: the checkout this package runs from (src/quatgimbal/cli/paths.py -> the project root)
_CHECKOUT = Path(__file__).resolve().parents[3]


def project_path(relative: str) -> Path:
    """A path given relative to the project: taken from the current directory when it
    exists there, else from the quatgimbal checkout this package was installed from."""
    path = Path(relative)
    if path.is_absolute() or path.exists():
        return path
    checkout = _CHECKOUT / relative
    return checkout if checkout.exists() else path


def default_out(command: str) -> Path:
    """The default record folder of a command: ``runs/<command>-<timestamp>``."""
    return Path("runs") / f"{command}-{time.strftime('%Y%m%d-%H%M%S')}"
