"""Modes that go to a joint pose: home (the neutral pose) and retract (the stowed pose,
then the run ends with the exit torque policy). Both move all joints together (a
straight line in joint space) within the limits, at most at ``[safety] approach_rate_dps``."""

from __future__ import annotations

import math

import numpy as np

from .base import Mode, Target, Tick


class PoseMode(Mode):
    """Go to ``joints`` (rad) and hold there; ``done`` once it is reached."""

    name = "hold"

    def __init__(self, joints=None):
        super().__init__()
        self.joints = None if joints is None else np.asarray(joints, float)

    def pose(self, tick: Tick) -> np.ndarray:
        return self.joints

    def start(self, tick: Tick, previous) -> None:
        self.joints = np.asarray(self.pose(tick), float)

    def update(self, tick: Tick) -> Target:
        self.done = tick.controller.filter_finished and _close(tick.setpoint, self.joints, 1e-9)
        return Target(joints=self.joints, rates=None, synchronize=True, max_rate=tick.controller.approach_rate,
                      status="done" if self.done else "moving", moving=not self.done)

    def describe(self) -> dict:
        out = {"mode": self.name}
        if self.joints is not None:
            out["joints_deg"] = [math.degrees(a) for a in self.joints]
        return out


def _close(setpoint, pose, atol: float, rtol: float = 1e-5) -> bool:
    """``np.allclose(setpoint, pose, rtol, atol)`` of finite angles (rad) in plain floats:
    every joint within ``atol + rtol·|pose|``."""
    for s, p in zip(np.asarray(setpoint, float).tolist(), np.asarray(pose, float).tolist()):
        if not abs(s - p) <= atol + rtol * abs(p):
            return False
    return True


class HomeMode(PoseMode):
    """Back to ``[safety] neutral_deg`` (default all zero)."""

    name = "home"

    def pose(self, tick: Tick):
        return tick.controller.neutral


class RetractMode(PoseMode):
    """To ``[safety] stowed_deg``; when it is reached the run ends (exit torque policy)."""

    name = "retract"
    ends_run = True

    def pose(self, tick: Tick):
        return tick.controller.stowed
