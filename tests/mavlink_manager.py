"""A gimbal manager (autopilot side) played with pymavlink over loopback UDP, for the
MAVLink device tests. It follows MAVSDK's gimbal_device_tester: system id 33, component 1,
AUTOPILOT_STATE_FOR_GIMBAL_DEVICE and GIMBAL_DEVICE_SET_ATTITUDE streamed at 20 Hz."""

from __future__ import annotations

import math
import os
import socket
import time
import warnings
from contextlib import contextmanager

import numpy as np

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

NAN = math.nan
m = mavutil.mavlink
ROLL_LOCK, PITCH_LOCK, YAW_LOCK = 4, 8, 16
MANAGER_SYSID = 33


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def euler_q(roll_deg=0.0, pitch_deg=0.0, yaw_deg=0.0):
    """MAVLink (w, x, y, z) of FRD/NED Euler angles in degrees (mavlink_euler_to_quaternion)."""
    x, y, z, w = Rotation.from_euler("ZYX", [yaw_deg, pitch_deg, roll_deg], degrees=True).as_quat()
    return [w, x, y, z]


def q_euler(q_wxyz):
    """(roll, pitch, yaw) in degrees of a MAVLink (w, x, y, z), MAVLink signs."""
    w, x, y, z = q_wxyz
    with warnings.catch_warnings():  # at ±90° pitch (the tester skips yaw there too)
        warnings.simplefilter("ignore", UserWarning)
        yaw, pitch, roll = Rotation.from_quat([x, y, z, w]).as_euler("ZYX", degrees=True)
    return roll, pitch, yaw


def xyzw_euler(q_xyzw):
    """(roll, pitch, yaw) in degrees, MAVLink signs, of a quatgimbal (x, y, z, w) orientation
    (world x North, y West, z up): the simulator's truth as a MAVLink user reads it."""
    x, y, z, w = q_xyzw
    return q_euler([w, x, -y, -z])


class Manager:
    """The manager's side of the link: heartbeats at 1 Hz, then :meth:`pump` streams the
    vehicle attitude and the present set-attitude at 20 Hz while collecting everything."""

    def __init__(self, port: int, sysid: int = MANAGER_SYSID):
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=sysid, source_component=1,
                                               dialect="common")
        self.received: dict[str, list] = {}
        self.vehicle = (0.0, 0.0, 0.0)           # roll, pitch, yaw in degrees
        self.setpoint = None                      # (flags, q, rates, target_component)
        self.send_vehicle = True
        self._next_hb = self._next_stream = 0.0

    def clear(self, kind: str) -> None:
        self.received.pop(kind, None)

    def last(self, kind: str):
        items = self.received.get(kind)
        return items[-1][1] if items else None

    def since(self, kind: str, t0: float) -> list:
        return [msg for t, msg in self.received.get(kind, []) if t >= t0]

    def pump(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while True:
            now = time.monotonic()
            if now >= end:
                return
            if now >= self._next_hb:
                self.conn.mav.heartbeat_send(m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_PX4, 0, 0, m.MAV_STATE_ACTIVE)
                self._next_hb = now + 1.0
            if now >= self._next_stream:
                if self.send_vehicle:
                    self.conn.mav.autopilot_state_for_gimbal_device_send(
                        0, 0, int(now * 1e6), euler_q(*self.vehicle), 0, 0.0, 0.0, 0.0, 0, NAN,
                        m.ESTIMATOR_ATTITUDE, m.MAV_LANDED_STATE_IN_AIR, angular_velocity_z=NAN)
                if self.setpoint is not None:
                    flags, q, rates, component = self.setpoint
                    self.conn.mav.gimbal_device_set_attitude_send(0, component, flags, q, *rates)
                self._next_stream = now + 0.05
            msg = self.conn.recv_match(blocking=True, timeout=0.005)
            while msg is not None:
                self.received.setdefault(msg.get_type(), []).append((time.monotonic(), msg))
                msg = self.conn.recv_match(blocking=False)

    def wait_for(self, kind: str, timeout: float = 10.0, predicate=lambda msg: True):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for _, msg in self.received.get(kind, []):
                if predicate(msg):
                    return msg
            self.pump(0.05)
        return None

    def angle(self, flags: int, roll=0.0, pitch=0.0, yaw=0.0, component: int = 0) -> None:
        self.setpoint = (flags, euler_q(roll, pitch, yaw), (NAN, NAN, NAN), component)

    def rates(self, roll=NAN, pitch=NAN, yaw=NAN, flags: int = ROLL_LOCK | PITCH_LOCK, component: int = 0) -> None:
        self.setpoint = (flags, [NAN] * 4, tuple(math.radians(r) for r in (roll, pitch, yaw)), component)

    def request(self, target_system: int, target_component: int, message_id: int) -> None:
        self.conn.mav.command_long_send(target_system, target_component, m.MAV_CMD_REQUEST_MESSAGE, 0,
                                        message_id, 0, 0, 0, 0, 0, 0)

    def status_euler(self):
        return q_euler(self.last("GIMBAL_DEVICE_ATTITUDE_STATUS").q)

    def close(self) -> None:
        self.conn.close()


@contextmanager
def manager_on(port: int):
    mgr = Manager(port)
    try:
        yield mgr
    finally:
        mgr.close()


def angle_diff(a: float, b: float) -> float:
    return abs(math.remainder(a - b, 360.0))


def assert_attitude(actual, expected, tol=2.0, what=""):
    """(roll, pitch, yaw) within ``tol`` degrees; yaw ignored near ±90° pitch (as the tester)."""
    roll, pitch, yaw = actual
    er, ep, ey = expected
    assert angle_diff(pitch, ep) <= tol, f"{what}: pitch {pitch:.2f}° instead of {ep}°"
    if abs(ep) < 80:
        assert angle_diff(yaw, ey) <= tol, f"{what}: yaw {yaw:.2f}° instead of {ey}°"
        assert angle_diff(roll, er) <= tol, f"{what}: roll {roll:.2f}° instead of {er}°"


def wall_now() -> float:
    return time.monotonic()


__all__ = ["Manager", "manager_on", "free_udp_port", "euler_q", "q_euler", "xyzw_euler", "assert_attitude",
           "ROLL_LOCK", "PITCH_LOCK", "YAW_LOCK", "NAN", "MANAGER_SYSID", "np", "wall_now"]
