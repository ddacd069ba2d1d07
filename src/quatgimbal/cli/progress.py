"""A small progress bar on stderr for runs longer than a few seconds (no dependency)."""

from __future__ import annotations

import sys
import time


class ProgressBar:
    """Call with (done, total) in seconds of gimbal time; draws at most 10 times a second.

    Shown only when the run is at least ``min_total`` seconds long and stderr is a
    terminal (or ``force`` is set), so logs and tests stay clean.
    """

    def __init__(self, label: str, min_total: float = 3.0, stream=None, force: bool = False, width: int = 30):
        self.label, self.min_total, self.width = label, min_total, width
        self.stream = stream or sys.stderr
        self.enabled = force or self.stream.isatty()
        self._last = 0.0
        self._drawn = False

    def __call__(self, done: float, total: float) -> None:
        if not self.enabled or total < self.min_total:
            return
        now = time.monotonic()
        if now - self._last < 0.1 and done < total:
            return
        self._last = now
        frac = min(max(done / total, 0.0), 1.0) if total > 0 else 1.0
        filled = int(round(frac * self.width))
        bar = "#" * filled + "-" * (self.width - filled)
        self.stream.write(f"\r{self.label} [{bar}] {frac * 100:5.1f}%  {max(done, 0):6.1f}/{total:.1f} s")
        self.stream.flush()
        self._drawn = True

    def close(self) -> None:
        if self._drawn:
            self.stream.write("\n")
            self.stream.flush()
            self._drawn = False
