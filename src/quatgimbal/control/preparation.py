"""A mode's slow preparation beside the running control loop (see :class:`Preparation`)."""

from __future__ import annotations

import sys
import threading

import numpy as np

from .modes.base import Mode


class Preparation:
    """A mode's :meth:`~.modes.base.Mode.prepare` running in a thread beside the loop (a
    wall-clock gimbal holds its last goal while the loop does anything slow; the previous
    mode keeps commanding meanwhile). Python switches threads every 5 ms by default: while
    the plan runs the interval is lowered to 0.5 ms, so the loop's ticks wait less for it."""

    SWITCH_INTERVAL = 0.0005
    # preparations may overlap (a newer command replaces a plan still running): the first
    # one lowers the interval, the last one to end restores it
    _running = 0
    _saved_interval = 0.005
    _guard = threading.Lock()

    def __init__(self, mode: Mode, controller, start):
        self.mode, self._error = mode, None
        self._thread = threading.Thread(target=self._run, args=(controller, np.array(start, float)),
                                        name=f"prepare {mode.name}", daemon=True)
        with Preparation._guard:
            if Preparation._running == 0:
                Preparation._saved_interval = sys.getswitchinterval()
                sys.setswitchinterval(min(Preparation._saved_interval, self.SWITCH_INTERVAL))
            Preparation._running += 1
        self._thread.start()

    def _run(self, controller, start) -> None:
        try:
            self.mode.prepare(controller, start)
        except BaseException as exc:  # handed to the loop, which raises it as a fault
            self._error = exc
        finally:
            with Preparation._guard:
                Preparation._running -= 1
                if Preparation._running == 0:
                    sys.setswitchinterval(Preparation._saved_interval)

    @property
    def finished(self) -> bool:
        return not self._thread.is_alive()

    def result(self) -> Mode:
        """The prepared mode; raises what its preparation raised."""
        self._thread.join()
        if self._error is not None:
            raise self._error
        return self.mode
