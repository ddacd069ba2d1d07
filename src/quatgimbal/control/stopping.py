"""How the control loop stops: the torque policy, signals, and a fault's traceback.

SIGTERM and SIGHUP become :class:`Terminated` (handled like Ctrl-C); while the policy is
applied further signals are held off, so a second Ctrl-C cannot cut it short; errors met
while stopping are returned, never swallowed.
"""

from __future__ import annotations

import signal
import threading
import traceback
from pathlib import Path


class Terminated(BaseException):
    """SIGTERM or SIGHUP arrived: stop like Ctrl-C (``stopped_by: "terminated"``)."""


def apply_policy(gimbal, policy: str, faulted: Exception | None = None) -> list[str]:
    """Apply a torque policy: "torque_off" releases every servo; "hold" keeps them holding
    the present pose; "hold_others" (after a fault) holds the healthy servos and releases
    the faulted ones where the backend can tell them apart (else it holds all). Returns
    the errors met on the way (for summary.json and the CLI)."""
    errors = []
    try:
        if policy == "torque_off":
            gimbal.torque(False)
        elif faulted is not None:
            gimbal.hold_healthy()
        else:
            gimbal.command(gimbal.read().positions)
    except Exception as exc:  # recorded and reported, never swallowed
        errors.append(f"{policy}: {type(exc).__name__}: {exc}")
    return errors


class signals_as_exceptions:
    """While the loop runs in the main thread, the first stop request ends it: Ctrl-C raises
    KeyboardInterrupt, SIGTERM and SIGHUP raise :class:`Terminated`. From that moment every
    further signal is only noted, so a second Ctrl-C arriving while the first one is handled
    (before the torque policy's own deferral starts) cannot cut the stopping short. Elsewhere
    (another thread) nothing changes."""

    SIGNALS = tuple(s for s in (getattr(signal, "SIGTERM", None), getattr(signal, "SIGHUP", None)) if s is not None)
    ALL = (signal.SIGINT,) + SIGNALS

    def __enter__(self):
        self.saved = {}
        if threading.current_thread() is threading.main_thread():
            for sig in self.ALL:
                self.saved[sig] = signal.signal(sig, _first_stop_request)
        return self

    def __exit__(self, *exc):
        for sig, handler in self.saved.items():
            signal.signal(sig, handler)
        return False


def _first_stop_request(signum, frame):
    for sig in signals_as_exceptions.ALL:
        signal.signal(sig, _noted)
    if signum == signal.SIGINT:
        raise KeyboardInterrupt
    raise Terminated(signal.Signals(signum).name)


def _noted(signum, frame) -> None:
    """A stop request after the first: the run is stopping already."""


class signals_deferred:
    """While stopping, Ctrl-C / SIGTERM / SIGHUP are noted, not raised, so a second Ctrl-C
    cannot cut the torque policy short."""

    def __enter__(self):
        self.saved = {}
        if threading.current_thread() is threading.main_thread():
            for sig in signals_as_exceptions.ALL:
                self.saved[sig] = signal.signal(sig, lambda *_: None)
        return self

    def __exit__(self, *exc):
        for sig, handler in self.saved.items():
            signal.signal(sig, handler)
        return False


def save_traceback(exc: BaseException, out) -> Path | None:
    """Write the traceback of ``exc`` to ``out/traceback.txt`` (the working directory
    without a record); the path, or None when it cannot be written."""
    folder = out if out is not None else Path.cwd()
    path = folder / "traceback.txt"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        path.write_text("".join(traceback.format_exception(type(exc), exc, exc.__traceback__)))
    except OSError:
        return None
    return path
