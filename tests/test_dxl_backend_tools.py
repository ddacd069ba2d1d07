"""scan / reboot / calibration read against the emulator, through the real dynamixel-sdk."""

from __future__ import annotations

import re
import time

import pytest

from quatgimbal.emulator import EmulatedServo, Emulator
from quatgimbal.dynamixel.backend import DynamixelGimbal
from quatgimbal.dynamixel.tools import (
    FoundServo,
    format_reboot,
    format_scan,
    present_ticks,
    reboot_faulted,
    scan,
)
from quatgimbal.errors import BackendError
from test_dxl_backend import XL430, XM430, dxl_config, emulated


def test_scan_lists_every_servo_at_its_baud():
    now = time.monotonic()
    servos = [EmulatedServo("XM430-W350", 1, baud=1_000_000, now=now),
              EmulatedServo("XM430-W350", 2, baud=1_000_000, now=now),
              EmulatedServo("XL430-W250", 7, baud=57600, now=now)]
    with Emulator(servos=servos, wire_timing=False) as emu:
        found = scan(emu.port_path, bauds=[57600, 1_000_000])
    assert found == [FoundServo(7, "XL430-W250", 1060, 48, 57600),
                     FoundServo(1, "XM430-W350", 1020, 48, 1_000_000),
                     FoundServo(2, "XM430-W350", 1020, 48, 1_000_000)]
    table = format_scan(found).splitlines()
    assert table[0].split() == ["ID", "model", "number", "firmware", "baud"]
    assert table[1].split() == ["7", "XL430-W250", "1060", "48", "57600"]
    assert table[-1].startswith("note: servos answer at different baud rates (57600, 1000000)")


def test_scan_of_a_silent_bus_says_what_to_check():
    with Emulator(ids=[1], baud=1_000_000, wire_timing=False) as emu:
        emu.silence(1)
        found = scan(emu.port_path, bauds=[1_000_000])
    assert found == []
    message = format_scan(found, port="/dev/ttyUSB0", bauds=[1_000_000])
    assert message.startswith("no servo answered on /dev/ttyUSB0 at 1000000 baud: check the servos' power supply")


def test_scan_refuses_a_missing_port():
    with pytest.raises(BackendError, match="serial port /dev/ttyUSB_quatgimbal_absent does not exist"):
        scan("/dev/ttyUSB_quatgimbal_absent", bauds=[57600])


def test_reboot_clears_only_the_servos_with_a_latched_error():
    cfg = dxl_config(XM430)
    with emulated(cfg) as emu:
        emu.inject_hardware_error(3, "overload")
        emu.inject_hardware_error(1, "overheating")
        report = reboot_faulted(cfg, port=emu.port_path)
        assert report.rebooted == ["yaw", "pitch"]
        assert report.ok
        assert [emu.read_value(i, "Hardware Error Status") for i in (1, 2, 3)] == [0, 0, 0]
    text = format_reboot(report).splitlines()
    assert text[0] == "yaw (ID 1): overheating -> rebooted, cleared"
    assert text[1] == "roll (ID 2): no hardware error, not rebooted"
    assert text[2] == "pitch (ID 3): overload -> rebooted, cleared"
    assert text[3].startswith("rebooted servos start with the torque off")


def test_reboot_all_and_a_missing_servo():
    cfg = dxl_config(XL430)
    with emulated(cfg) as emu:
        emu.silence(2)
        report = reboot_faulted(cfg, port=emu.port_path, all=True)
    assert report.rebooted == ["pan"]
    assert not report.ok
    assert format_reboot(report).splitlines()[1] == (
        f"tilt (ID 2): did not answer on {emu.port_path} at 1000000 baud (check power, cable, ID)")


def test_present_ticks_for_calibration_releases_the_torque_on_request():
    cfg = dxl_config(XM430)
    with emulated(cfg, initial_position_ticks=2100.0) as emu:
        DynamixelGimbal(cfg, port=emu.port_path).close()  # on_exit "hold": torque stays on
        assert [emu.read_value(i, "Torque Enable") for i in (1, 2, 3)] == [1, 1, 1]
        ticks = present_ticks(cfg, port=emu.port_path, release=True)
        assert ticks == {"yaw": 2100, "roll": 2100, "pitch": 2100}
        assert [emu.read_value(i, "Torque Enable") for i in (1, 2, 3)] == [0, 0, 0]


def test_scan_command_says_which_baud_it_tries_and_errors_with_the_prefix(capsys):
    from quatgimbal.cli import main

    with Emulator(ids=[1], baud=1_000_000, wire_timing=False) as emu:
        emu.silence(1)
        code = main(["scan", "--port", emu.port_path, "--baud", "57600", "--baud", "1000000"])
        captured = capsys.readouterr()
        assert code == 1 and captured.out == ""
        assert captured.err.splitlines() == [
            f"scan: {emu.port_path} at 57600 baud ...", f"scan: {emu.port_path} at 1000000 baud ...",
            f"quatgimbal: error: no servo answered on {emu.port_path} at 57600, 1000000 baud: check the servos' "
            f"power supply (the LED blinks once at power-up), the cable and the adapter (U2D2 TTL vs RS-485 "
            f"connector)"]
        emu.unsilence(1)
        assert main(["scan", "--port", emu.port_path, "--baud", "1000000"]) == 0
        assert "  1  XM430-W350" in capsys.readouterr().out


def write_config(cfg, tmp_path):
    """``cfg``'s TOML with the test's backend settings, as a file for the CLI."""
    text = cfg.path.read_text()
    for key in ("latency_timer_ms", "bus_watchdog_ms"):
        text = re.sub(rf"{key} = \d+", f"{key} = {getattr(cfg.backend, key)}", text)
    path = tmp_path / cfg.path.name
    path.write_text(text)
    return path


def test_reboot_command_exits_non_zero_when_a_servo_is_silent_or_still_faulted(tmp_path, capsys):
    from quatgimbal.cli import main

    cfg = dxl_config(XM430)
    path = write_config(cfg, tmp_path)
    with emulated(cfg) as emu:
        emu.silence(2)
        assert main(["reboot", "--config", str(path), "--port", emu.port_path]) == 1
        err = capsys.readouterr().err
        assert err.strip() == "quatgimbal: error: reboot incomplete (did not answer: roll (ID 2))"
        emu.unsilence(2)
        emu.inject_hardware_error(3, "overload")
        assert main(["reboot", "--config", str(path), "--port", emu.port_path]) == 0
        assert "pitch (ID 3): overload -> rebooted, cleared" in capsys.readouterr().out
