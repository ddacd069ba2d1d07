"""The USB-serial adapter under a bus: its latency timer, which caps every reply's wait
(Linux: FTDI adapters such as the U2D2 expose it in sysfs), and what to tell the user."""

from __future__ import annotations

import os
from pathlib import Path


USB_SERIAL_SYSFS = Path("/sys/bus/usb-serial/devices")


def adapter_latency_ms(port_name: str, sysfs_root: Path = USB_SERIAL_SYSFS) -> tuple[int, Path] | None:
    """(latency timer in ms, its sysfs file) of a USB-serial (FTDI) port, or None.

    The port may be a symlink (``/dev/serial/by-id/...``); both its own name and its
    target's name are looked up under ``sysfs_root``.
    """
    for name in dict.fromkeys((Path(port_name).name, Path(os.path.realpath(port_name)).name)):
        if not name.startswith("ttyUSB"):
            continue
        sysfs = Path(sysfs_root) / name / "latency_timer"
        try:
            return int(sysfs.read_text().strip()), sysfs
        except (OSError, ValueError):
            continue
    return None


def latency_advice(port_name: str, adapter_ms: int, configured_ms: int, sysfs: Path) -> str:
    """What to tell the user when the adapter's latency timer is above the configured one."""
    return (f"{port_name}: the USB adapter's latency timer is {adapter_ms} ms (configured latency_timer_ms = "
            f"{configured_ms}): every reply can wait {adapter_ms} ms, which caps the loop rate. Set it to 1 ms "
            f"now with\n"
            f"    echo 1 | sudo tee {sysfs}\n"
            f"and for good with a udev rule (/etc/udev/rules.d/99-dynamixel.rules):\n"
            f'    ACTION=="add", SUBSYSTEM=="usb-serial", DRIVER=="ftdi_sio", ATTR{{latency_timer}}="1"\n'
            f"Until then the bus waits {adapter_ms} ms for replies.")
