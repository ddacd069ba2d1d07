"""Servo bring-up from the command line (servo list / set-id / set-baud / factory-reset,
setup) against factory-state emulated servos, through the real dynamixel-sdk.

The emulator runs in a child process (``EmulatorProcess``), as a U2D2 with servos would:
factory-new XM430-W350s all answer as ID 1 at 57600 baud; two of them on the bus at once
answer together, which garbles the wire (``emulator.collision``).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from quatgimbal.cli import main
from quatgimbal.dynamixel.protocol import build_instruction, build_status, parse_status_stream
from quatgimbal.emulator import EmulatedBus, EmulatedServo, EmulatorProcess, ManualClock
from quatgimbal.emulator.collision import collide, uart_bits, uart_decode
from quatgimbal.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]
CONFIG = str(ROOT / "configs/dxl-3axis-xm430.toml")
PING_STATUS = build_status(1, 0, bytes((0xFC, 0x03, 48)))  # XM430-W350 (1020), firmware 48


@pytest.fixture
def servos():
    """``servos(ids, **options)`` -> a started EmulatorProcess (stopped after the test)."""
    started = []

    def make(ids, **options):
        options.setdefault("wire_timing", False)
        emulator = EmulatorProcess(tuple(ids), "XM430-W350", **options)
        started.append(emulator)
        return emulator

    yield make
    for emulator in started:
        emulator.stop()


def identities(emulator) -> list[tuple[int, int]]:
    return [(s["id"], s["baud"]) for s in emulator.servo_table()]


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("quatgimbal: error: "), err
    return lines[0]


# ------------------------------------------------------------------ the collision model


@given(st.binary(min_size=1, max_size=40))
def test_a_uart_reads_back_what_one_servo_sends(data):
    assert uart_decode(uart_bits(data)) == data
    assert collide([data]) == data


def test_two_servos_answering_at_once_garble_the_status_packet():
    assert parse_status_stream(PING_STATUS)[0].packet_id == 1
    garbled = collide([PING_STATUS, PING_STATUS])
    assert garbled != PING_STATUS
    with pytest.raises(ValueError):
        parse_status_stream(garbled)


def test_servos_sharing_an_id_collide_on_the_bus_and_an_unplugged_one_hears_nothing():
    servos = [EmulatedServo("XM430-W350", 1, now=0.0), EmulatedServo("XM430-W350", 1, now=0.0)]
    bus = EmulatedBus(servos, clock=ManualClock(0.0))
    ping = build_instruction(1, 0x01)
    garbled = bus.process(ping, 57600, now=0.0)
    assert bus.stats["collisions"] == 1
    with pytest.raises(ValueError):
        parse_status_stream(garbled)
    servos[1].connected = False
    assert bus.process(ping, 57600, now=0.1) == PING_STATUS
    # a write to the shared ID reaches both; the one unplugged keeps its old ID
    bus.process(build_instruction(1, 0x03, bytes((7, 0, 5))), 57600, now=0.2)
    assert [s.id for s in servos] == [5, 1]


def test_a_hand_turns_a_free_shaft_but_not_one_holding_torque():
    servo = EmulatedServo("XM430-W350", 1, now=0.0)
    before = servo.read_value("Present Position", 0.0)
    servo.turn_by_hand(50, 0.1)
    assert servo.read_value("Present Position", 0.1) == before + 50
    servo.write(10, b"\x01", 0.2)  # Drive Mode reverse: the servo counts the other way
    turned = servo.read_value("Present Position", 0.2)
    servo.turn_by_hand(50, 0.3)
    assert servo.read_value("Present Position", 0.3) == turned - 50
    servo.write(64, b"\x01", 0.4)
    with pytest.raises(ConfigError, match="holds its position"):
        servo.turn_by_hand(50, 0.5)


# ------------------------------------------------------------------ setup


def test_three_factory_servos_are_brought_up_one_at_a_time(servos, capsys):
    emulator = servos([1, 1, 1], connect="one_at_a_time")
    assert [s["connected"] for s in emulator.servo_table()] == [True, False, False]
    assert main(["setup", "--config", CONFIG, "--port", emulator.port_path, "--yes", "--wait", "30"]) == 0
    out = capsys.readouterr().out
    assert identities(emulator) == [(1, 1_000_000), (2, 1_000_000), (3, 1_000_000)]
    assert all(s["connected"] for s in emulator.servo_table())
    assert "yaw: ID 1 at 57600 baud -> ID 1 at 1000000 baud, verified by ping" in out
    assert "roll: ID 1 at 57600 baud -> ID 2 at 1000000 baud, verified by ping" in out
    assert "pitch: ID 1 at 57600 baud -> ID 3 at 1000000 baud, verified by ping" in out
    # a second run finds every servo set up and changes nothing
    assert main(["setup", "--config", CONFIG, "--port", emulator.port_path, "--yes", "--wait", "5"]) == 0
    assert "roll: its XM430-W350 already answers at ID 2, 1000000 baud" in capsys.readouterr().out
    assert main(["servo", "list", "--port", emulator.port_path, "--baud", "1000000"]) == 0
    rows = [line.split() for line in capsys.readouterr().out.splitlines() if line.split()[:1] in (["1"], ["2"], ["3"])]
    assert [r[:4] for r in rows] == [[str(i), "XM430-W350", "48", "1000000"] for i in (1, 2, 3)]


def test_setup_refuses_two_factory_servos_connected_at_once(servos, capsys):
    emulator = servos([1, 1])
    assert main(["setup", "--config", CONFIG, "--port", emulator.port_path, "--yes", "--wait", "5"]) == 2
    line = one_error_line(capsys)
    assert "collide" in line and "connect only the servo for yaw" in line
    assert identities(emulator) == [(1, 57600), (1, 57600)]  # nothing written


def test_setup_refuses_a_servo_of_another_model(capsys):
    emulator = EmulatorProcess((1,), "XL430-W250", wire_timing=False)
    try:
        assert main(["setup", "--config", CONFIG, "--port", emulator.port_path, "--yes", "--wait", "5"]) == 2
        line = one_error_line(capsys)
        assert "is an XL430-W250" in line and "joints[0].servo.model" in line
        assert identities(emulator) == [(1, 57600)]
    finally:
        emulator.stop()


# ------------------------------------------------------------------ servo commands


def test_servo_list_says_which_baud_it_tries_and_shows_each_servo(servos, capsys):
    emulator = servos([1])
    assert main(["servo", "list", "--port", emulator.port_path, "--baud", "1000000", "--baud", "57600"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "trying 1000000 baud ..." and out[1] == "trying 57600 baud ..."
    assert out[2].split() == ["ID", "model", "firmware", "baud", "mode", "torque", "hardware", "error", "voltage",
                              "temp"]
    assert out[3].split() == ["1", "XM430-W350", "48", "57600", "position", "off", "none", "12.0", "V", "30", "C"]


def test_servo_list_of_colliding_servos_says_so(servos, capsys):
    emulator = servos([1, 1])
    assert main(["servo", "list", "--port", emulator.port_path, "--baud", "57600"]) == 2
    line = one_error_line(capsys)
    assert "at 57600 baud" in line and "answers collide" in line


def test_set_id_refuses_when_two_servos_answer_at_the_old_id(servos, capsys):
    emulator = servos([1, 1])
    assert main(["servo", "set-id", "--port", emulator.port_path, "--id", "1", "--new-id", "3"]) == 2
    line = one_error_line(capsys)
    assert "more than one servo answers at ID 1" in line and "57600 baud" in line
    assert identities(emulator) == [(1, 57600), (1, 57600)]


def test_set_id_refuses_a_taken_id(servos, capsys):
    emulator = servos([1, 2])
    assert main(["servo", "set-id", "--port", emulator.port_path, "--id", "1", "--new-id", "2",
                 "--from-baud", "57600"]) == 2
    assert "ID 2 is taken" in one_error_line(capsys)
    assert identities(emulator) == [(1, 57600), (2, 57600)]


def test_set_id_and_set_baud_write_with_torque_off_and_verify(servos, capsys):
    from quatgimbal.dynamixel.bus import Bus

    emulator = servos([1])
    bus = Bus(emulator.port_path, 57600, latency_timer_ms=50).open()
    bus.write(1, 64, 1, 1)  # torque on: an EEPROM write now would be refused (Access error)
    bus.close()
    assert emulator.servo_table()[0]["torque"] is True
    assert main(["servo", "set-id", "--port", emulator.port_path, "--id", "1", "--new-id", "3"]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == (
        "XM430-W350: ID 1 at 57600 baud -> ID 3 at 57600 baud, verified by ping")
    assert main(["servo", "set-baud", "--port", emulator.port_path, "--id", "3", "--baud", "1000000"]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == (
        "XM430-W350: ID 3 at 57600 baud -> ID 3 at 1000000 baud, verified by ping")
    assert identities(emulator) == [(3, 1_000_000)]
    assert emulator.servo_table()[0]["torque"] is False
    # it answers only at its new baud now
    assert main(["servo", "list", "--port", emulator.port_path, "--baud", "57600"]) == 2
    assert "no servo answered" in one_error_line(capsys)


def test_set_baud_refuses_a_rate_the_model_cannot_run(servos, capsys):
    emulator = servos([1])
    assert main(["servo", "set-baud", "--port", emulator.port_path, "--id", "1", "--baud", "250000",
                 "--from-baud", "57600"]) == 2
    assert "cannot run at 250000 baud" in one_error_line(capsys)
    assert identities(emulator) == [(1, 57600)]


def test_factory_reset_keeps_id_and_baud_on_request(servos, capsys):
    emulator = servos([3], baud=1_000_000)
    port = emulator.port_path
    assert main(["servo", "factory-reset", "--port", port, "--id", "3", "--keep-id-baud", "--yes"]) == 0
    assert identities(emulator) == [(3, 1_000_000)]
    assert main(["servo", "factory-reset", "--port", port, "--id", "3", "--yes", "--from-baud", "1000000"]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == (
        "XM430-W350: factory reset (0xFF); it answers at ID 1, 57600 baud")
    assert identities(emulator) == [(1, 57600)]


def test_a_missing_servo_is_one_line(servos, capsys):
    emulator = servos([1])
    assert main(["servo", "set-id", "--port", emulator.port_path, "--id", "7", "--new-id", "8",
                 "--from-baud", "57600"]) == 2
    assert "no servo answered at ID 7" in one_error_line(capsys)


class User:
    """A user at the keyboard (``sys.stdin`` for ``input``): before answering the k-th
    prompt, plugs in servo number k, as ``setup`` asks."""

    def __init__(self, emulator):
        self.emulator, self.prompts = emulator, 0

    def readline(self) -> str:
        if self.prompts:
            self.emulator.connect(self.prompts)
        self.prompts += 1
        return "\n"


def test_setup_waits_for_the_user_to_connect_each_servo(servos, capsys, monkeypatch):
    emulator = servos([1, 1, 1])
    emulator.disconnect(1)
    emulator.disconnect(2)
    user = User(emulator)
    monkeypatch.setattr("sys.stdin", user)
    assert main(["setup", "--config", CONFIG, "--port", emulator.port_path, "--wait", "10"]) == 0
    assert user.prompts == 3
    assert identities(emulator) == [(1, 1_000_000), (2, 1_000_000), (3, 1_000_000)]
    out = capsys.readouterr().out
    assert out.count("connect the servo for") == 3 and "press Enter" in out


def test_emulate_command_serves_factory_servos_one_at_a_time(capsys):
    from test_end_to_end import start_emulator, stop

    proc, port = start_emulator("--ids", "1,1,1", "--model", "XM430-W350", "--one-at-a-time")
    try:
        assert main(["setup", "--config", CONFIG, "--port", port, "--yes", "--wait", "30"]) == 0
        assert main(["servo", "list", "--port", port, "--baud", "1000000"]) == 0
        out = capsys.readouterr().out
        assert [line.split()[0] for line in out.splitlines() if "XM430-W350" in line.split()[1:2]] == ["1", "2", "3"]
    finally:
        stop(proc)
