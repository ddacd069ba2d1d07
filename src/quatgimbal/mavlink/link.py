"""The MAVLink connection, through pymavlink (the optional extra ``quatgimbal[mavlink]``).

pymavlink is imported only when a link is opened. Gimbal Protocol v2 messages have ids
above 255, so the link speaks MAVLink 2 with the ``common`` dialect (pymavlink reads the
``MAVLINK20`` environment variable when it loads a dialect, so it is set here first).
"""

from __future__ import annotations

import importlib
import os

from ..errors import BackendError, MissingDependency
from .enums import MAV_AUTOPILOT_INVALID, MAV_STATE_ACTIVE, MAV_TYPE_GIMBAL

INSTALL_HINT = "pip install 'quatgimbal[mavlink]'"


class LinkError(BackendError):
    """The MAVLink connection failed (the port vanished, the socket broke)."""


def load_mavutil():
    """Import ``pymavlink.mavutil`` for MAVLink 2, or raise ``MissingDependency``."""
    os.environ["MAVLINK20"] = "1"
    try:
        return importlib.import_module("pymavlink.mavutil")
    except ImportError as exc:
        raise MissingDependency(f"the MAVLink gimbal device needs the optional package 'pymavlink' ({exc}); "
                                f"install it with: {INSTALL_HINT}") from exc


class Link:
    """One MAVLink connection (a pymavlink connection string) sending as one component.

    ``url``: ``udpin:0.0.0.0:14600`` (listen; replies go to whoever spoke last),
    ``udpout:127.0.0.1:14600``, ``tcp:HOST:PORT``, or a serial device with ``,BAUD``
    (``/dev/ttyUSB0,921600``). ``system_id`` may change later (:attr:`system_id`).
    """

    def __init__(self, url: str, system_id: int, component_id: int):
        mavutil = load_mavutil()
        device, baud = url, 115200
        if "," in url and not url.startswith(("udp", "tcp")):
            device, _, b = url.rpartition(",")
            try:
                baud = int(b)
            except ValueError:
                raise BackendError(f"--url {url!r}: the baud rate after ',' must be a number, got {b!r}") from None
        try:
            self._conn = mavutil.mavlink_connection(device, baud=baud, source_system=system_id,
                                                    source_component=component_id, dialect="common",
                                                    autoreconnect=False)
        except Exception as exc:  # pymavlink raises OSError, SerialException, ValueError, ...
            raise BackendError(f"cannot open MAVLink connection {url!r}: {type(exc).__name__}: {exc}") from exc
        self.url = url
        self.component_id = component_id
        self.mav = self._conn.mav
        self.sent = 0
        self.received = 0

    @property
    def system_id(self) -> int:
        return self.mav.srcSystem

    @system_id.setter
    def system_id(self, value: int) -> None:
        self.mav.srcSystem = int(value)

    def receive(self, limit: int = 200) -> list:
        """Every message waiting now (at most ``limit``), without blocking; bad packets skipped."""
        out = []
        for _ in range(limit):
            try:
                msg = self._conn.recv_match(blocking=False)
            except Exception as exc:  # pyserial and sockets raise their own kinds
                raise LinkError(f"MAVLink link {self.url!r} failed: {type(exc).__name__}: {exc}") from exc
            if msg is None:
                break
            if msg.get_type() == "BAD_DATA":
                continue
            out.append(msg)
        self.received += len(out)
        return out

    def wait(self, timeout: float) -> None:
        """Block until data arrives or ``timeout`` (s) passes (for a paced loop)."""
        try:
            self._conn.select(timeout)
        except (OSError, ValueError):
            pass

    def _send(self, method: str, *args, **kwargs) -> None:
        try:
            getattr(self.mav, method)(*args, **kwargs)
        except OSError as exc:
            # udpin with no peer yet, or a peer that went away: the next packet finds it again
            if getattr(exc, "errno", None) not in (None, 111, 113, 101):
                raise LinkError(f"MAVLink link {self.url!r} failed: {exc}") from exc
            return
        self.sent += 1

    def heartbeat(self) -> None:
        self._send("heartbeat_send", MAV_TYPE_GIMBAL, MAV_AUTOPILOT_INVALID, 0, 0, MAV_STATE_ACTIVE)

    def command_ack(self, command: int, result: int, target_system: int, target_component: int) -> None:
        self._send("command_ack_send", command, result, 0, 0, target_system, target_component)

    def information(self, info, time_boot_ms: int) -> None:
        self._send("gimbal_device_information_send", time_boot_ms, info.vendor_name, info.model_name,
                   info.custom_name, info.firmware_version, info.hardware_version, info.uid, info.cap_flags,
                   info.custom_cap_flags, info.roll_min, info.roll_max, info.pitch_min, info.pitch_max,
                   info.yaw_min, info.yaw_max, gimbal_device_id=info.gimbal_device_id, cap_flags2=info.cap_flags)

    def attitude_status(self, status, time_boot_ms: int) -> None:
        self._send("gimbal_device_attitude_status_send", 0, 0, time_boot_ms, status.flags, status.q_wxyz,
                   *status.angular_velocity, status.failure_flags, delta_yaw=status.delta_yaw,
                   delta_yaw_velocity=status.delta_yaw_velocity, gimbal_device_id=0)

    def close(self) -> None:
        try:
            self._conn.close()
        except OSError:
            pass
