"""GIMBAL_DEVICE_SET_ATTITUDE targets as controller modes.

The manager streams its target (PX4 and ArduPilot at 20–100 Hz), so the device keeps one
mode object per kind of target and updates it in place from the controller's own thread
(the tick observer); only a change of kind is a mode switch:

=========================================  ==============================================
SET_ATTITUDE                               controller mode
=========================================  ==============================================
RETRACT                                    ``retract`` (stowed pose, then the exit policy)
NEUTRAL                                    ``home`` (``[safety] neutral_deg``)
quaternion, ROLL_LOCK + PITCH_LOCK         :class:`AttitudeMode`, world frame: the target in
                                           the earth frame, or in the vehicle's heading
                                           frame (it turns with the vehicle's heading)
quaternion, no locks, yaw in vehicle       :class:`AttitudeMode`, base frame (body-frame hold)
quaternion, mixed locks                    :class:`AttitudeMode`, world frame, ZYX angles
                                           (each unlocked one relative to the vehicle)
rates (quaternion NaN)                     :class:`StreamedRateMode` (``rate``): rates of the
                                           camera's ZYX angles, dead man after 1 s
=========================================  ==============================================
"""

from __future__ import annotations

import numpy as np

from .. import quaternion as Q
from ..control.modes.base import Mode, Target, Tick
from ..control.modes.world import RateMode
from .session import RATE_TIMEOUT_S
from .target import Target as MavTarget
from .target import desired_in_world

ZERO3 = np.zeros(3)


class AttitudeMode(Mode):
    """Hold the camera at a SET_ATTITUDE quaternion target (see the module doc).

    ``target`` may be replaced between ticks (:meth:`retarget`); a world-frame target that
    follows the vehicle's heading also follows its yaw rate, so the setpoint filter tracks
    a turning vehicle without lag.
    """

    def __init__(self, target: MavTarget):
        super().__init__()
        self.target = target
        self.frame = frame_of(target)
        self.name = mode_name(target)

    def retarget(self, target: MavTarget) -> bool:
        """Take a new target; False when it needs another frame (then make a new mode)."""
        if frame_of(target) != self.frame:
            return False
        self.target = target
        self.name = mode_name(target)
        return True

    def update(self, tick: Tick) -> Target:
        t = self.target
        if self.frame == "base":
            return Target(q=t.q, omega=ZERO3, frame="base")
        base_q = tick.base_q
        q = desired_in_world(t, base_q)
        omega = ZERO3
        if not t.yaw_earth and tick.base_gyro is not None:  # turns with the vehicle's heading
            omega = np.array([0.0, 0.0, float(Q.rotate(base_q, tick.base_gyro)[2])])
        return Target(q=q, omega=omega, frame="world")

    def describe(self) -> dict:
        t = self.target
        return {"mode": self.name, "frame": self.frame, "flags": t.flags, "yaw_frame": "earth" if t.yaw_earth
                else "vehicle", "roll_lock": t.roll_lock, "pitch_lock": t.pitch_lock}


def mode_name(target: MavTarget) -> str:
    """The issue's mode this target amounts to: "lock" (held in the earth frame), "follow"
    (roll and pitch to the horizon, heading with the vehicle), "fpv" (fixed to the vehicle)."""
    if frame_of(target) == "base":
        return "fpv"
    return "lock" if target.yaw_earth and target.roll_lock and target.pitch_lock else "follow"


def frame_of(target: MavTarget) -> str:
    """"base" for a body-frame target (no locks, yaw relative to the vehicle), else "world"."""
    if not target.roll_lock and not target.pitch_lock and not target.yaw_earth:
        return "base"
    return "world"


class StreamedRateMode(RateMode):
    """The ``rate`` mode fed by a stream of SET_ATTITUDE rate commands: each message
    renews the rates and the dead-man timer (:meth:`feed`) instead of switching modes."""

    def __init__(self, rates_rpy, frame: str):
        super().__init__(zyx_rates(rates_rpy), timeout_s=RATE_TIMEOUT_S, frame=frame)
        self._fed_at = None

    def start(self, tick: Tick, previous) -> None:
        super().start(tick, previous)
        if self._fed_at is not None:
            self.t_input = self._fed_at

    def feed(self, rates_rpy, elapsed: float) -> None:
        """New (roll, pitch, yaw) rates (rad/s) at controller time ``elapsed`` (s)."""
        self.rates = zyx_rates(rates_rpy)
        self._fed_at = elapsed
        if self.t_input is not None:
            self.t_input = elapsed


def zyx_rates(rates_rpy) -> tuple[float, float, float]:
    """(roll, pitch, yaw) → the rate mode's (yaw, pitch, roll) order."""
    roll, pitch, yaw = (float(r) for r in rates_rpy)
    return (yaw, pitch, roll)
