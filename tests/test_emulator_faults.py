"""Fault injection, each seen through the real SDK: timeouts, CRC errors, the Alert bit,
latency and a vanished port; plus the in-process (thread) emulator and its settable clock."""

from __future__ import annotations

import termios
import time

import pytest
import serial
from dynamixel_sdk import (
    COMM_RX_CORRUPT,
    COMM_RX_TIMEOUT,
    COMM_SUCCESS,
    GroupSyncRead,
    PacketHandler,
    PortHandler,
    port_handler,
)

from quatgimbal.dynamixel import model_spec
from quatgimbal.emulator import (
    EmulatedBus,
    EmulatedServo,
    Emulator,
    EmulatorProcess,
    FaultOptions,
    IdealProfilePlant,
    ManualClock,
    parse_fault_spec,
)
from quatgimbal.dynamixel.protocol import build_instruction, parse_status_stream
from quatgimbal.errors import ConfigError

ADDR_TORQUE, ADDR_HES, ADDR_PRESENT = 64, 70, 132
#: What pyserial raises once the other end of the pty is gone.
PORT_GONE = (serial.SerialException, termios.error, OSError)


@pytest.fixture(autouse=True)
def sdk_latency_timer():
    saved = port_handler.LATENCY_TIMER
    port_handler.LATENCY_TIMER = 50
    yield
    port_handler.LATENCY_TIMER = saved


@pytest.fixture
def bus():
    emulator = EmulatorProcess((1, 2), wire_timing=False, seed=3)
    port = PortHandler(emulator.port_path)
    assert port.openPort() and port.setBaudRate(57600)
    yield emulator, port, PacketHandler(2.0)
    close_quietly(port)
    emulator.stop()


def test_dropped_replies_time_out(bus):
    emulator, port, ph = bus
    emulator.drop_replies(1.0)
    assert ph.ping(port, 1)[1] == COMM_RX_TIMEOUT
    emulator.drop_replies(0.5)
    results = [ph.ping(port, 1)[1] for _ in range(40)]
    assert 5 < results.count(COMM_RX_TIMEOUT) < 35 and COMM_SUCCESS in results
    assert 5 < emulator.counters()["replies_dropped"] <= 1 + results.count(COMM_RX_TIMEOUT)
    emulator.drop_replies(0.0)
    assert ph.ping(port, 1)[1] == COMM_SUCCESS


def test_corrupted_replies_fail_the_crc_check(bus):
    emulator, port, ph = bus
    emulator.corrupt_replies(1.0)
    for _ in range(10):
        assert ph.read4ByteTxRx(port, 1, ADDR_PRESENT)[1] == COMM_RX_CORRUPT
    assert emulator.counters()["replies_corrupted"] == 10
    emulator.corrupt_replies(0.0)
    assert ph.read4ByteTxRx(port, 1, ADDR_PRESENT) == (2048, COMM_SUCCESS, 0)


def test_silenced_servo_neither_answers_nor_executes(bus):
    emulator, port, ph = bus
    emulator.silence(2)
    assert ph.ping(port, 2)[1] == COMM_RX_TIMEOUT
    assert ph.ping(port, 1)[1] == COMM_SUCCESS
    reader = GroupSyncRead(port, ph, ADDR_PRESENT, 4)
    reader.addParam(1)
    reader.addParam(2)
    assert reader.txRxPacket() == COMM_RX_TIMEOUT
    assert reader.isAvailable(1, ADDR_PRESENT, 4) is False
    ph.write1ByteTxOnly(port, 2, 65, 1)  # LED on, sent to a disconnected servo
    time.sleep(0.05)  # let the emulator process see those bytes before the servo is back
    emulator.unsilence(2)
    assert ph.read1ByteTxRx(port, 2, 65) == (0, COMM_SUCCESS, 0)
    assert reader.txRxPacket() == COMM_SUCCESS


def test_hardware_error_sets_the_alert_bit_and_only_reboot_clears_it(bus):
    emulator, port, ph = bus
    assert ph.write1ByteTxRx(port, 1, ADDR_TORQUE, 1) == (COMM_SUCCESS, 0)
    emulator.inject_hardware_error(1, "overload")
    value, comm, error = ph.read1ByteTxRx(port, 1, ADDR_HES)
    assert (value, comm, error) == (0x20, COMM_SUCCESS, 0x80)
    assert ph.read1ByteTxRx(port, 1, ADDR_TORQUE) == (0, COMM_SUCCESS, 0x80)  # forced off
    assert ph.write1ByteTxRx(port, 1, ADDR_TORQUE, 1) == (COMM_SUCCESS, 0x80)
    assert ph.read1ByteTxRx(port, 1, ADDR_TORQUE)[0] == 0  # stays off while latched
    assert ph.read1ByteTxRx(port, 2, ADDR_HES) == (0, COMM_SUCCESS, 0)  # the other servo is fine
    assert ph.reboot(port, 1) == (COMM_SUCCESS, 0x80)  # the status is sent before the restart
    assert ph.read1ByteTxRx(port, 1, ADDR_HES) == (0, COMM_SUCCESS, 0)


def test_hardware_error_latches_at_the_given_time(bus):
    emulator, port, ph = bus
    emulator.inject_hardware_error(2, "overheating", after=0.15)
    assert ph.read1ByteTxRx(port, 2, ADDR_HES) == (0, COMM_SUCCESS, 0)
    time.sleep(0.2)
    assert ph.read1ByteTxRx(port, 2, ADDR_HES) == (0x04, COMM_SUCCESS, 0x80)


def test_voltage_error_outside_the_shutdown_mask_keeps_torque(bus):
    emulator, port, ph = bus
    assert ph.write1ByteTxRx(port, 1, ADDR_TORQUE, 1) == (COMM_SUCCESS, 0)
    emulator.inject_hardware_error(1, "input_voltage")  # Shutdown 52 does not include bit 0
    assert ph.read1ByteTxRx(port, 1, ADDR_TORQUE) == (1, COMM_SUCCESS, 0x80)


def test_added_latency_delays_every_reply(bus):
    emulator, port, ph = bus
    emulator.add_latency(0.02)
    t0 = time.perf_counter()
    assert ph.ping(port, 1)[1] == COMM_SUCCESS
    assert time.perf_counter() - t0 >= 0.02


def test_closed_port_fails_the_host(bus):
    emulator, port, ph = bus
    emulator.close_port()
    with pytest.raises(PORT_GONE):
        for _ in range(3):  # the first write may still land in the kernel buffer
            ph.ping(port, 1)
            port.readPort(1)


def close_quietly(port: PortHandler) -> None:
    """Close the SDK port even if the emulator already closed its end (EIO on a pty)."""
    try:
        port.closePort()
    except PORT_GONE:
        pass


def test_fault_options_as_the_cli_passes_them():
    faults = FaultOptions(silenced_ids=(2,), hardware_errors=(parse_fault_spec("1:encoder@0"),),
                          close_after_s=0.5)
    emulator = EmulatorProcess((1, 2), wire_timing=False, faults=faults)
    port = PortHandler(emulator.port_path)
    try:
        assert port.openPort() and port.setBaudRate(57600)
        ph = PacketHandler(2.0)
        assert ph.read1ByteTxRx(port, 1, ADDR_HES) == (0x08, COMM_SUCCESS, 0x80)
        assert ph.ping(port, 2)[1] == COMM_RX_TIMEOUT
        time.sleep(0.6)
        with pytest.raises(PORT_GONE):
            for _ in range(3):
                ph.ping(port, 1)
                port.readPort(1)
    finally:
        close_quietly(port)
        emulator.stop()


@pytest.mark.parametrize("bad", ["1overload@2", "x:overload@1", "1:melting@1", "1:overload@soon"])
def test_bad_fault_specs_name_the_problem(bad):
    with pytest.raises(ConfigError, match="ID:KIND@SECONDS|unknown hardware error"):
        parse_fault_spec(bad)


def test_fault_fractions_are_checked():
    with pytest.raises(ConfigError, match="between 0 and 1"):
        FaultOptions(drop_fraction=1.5)


# -- the in-process emulator -------------------------------------------------------------


def test_thread_emulator_serves_the_sdk_in_the_same_process(tmp_path):
    # an in-process thread can wake late (milliseconds) while the SDK spins on the GIL
    port_handler.LATENCY_TIMER = 50
    link = tmp_path / "ttyDXL"
    with Emulator((1, 2), link=link) as emulator:
        assert link.is_symlink() and str(link.resolve()) == emulator.port_path
        port = PortHandler(str(link))
        assert port.openPort() and port.setBaudRate(57600)
        ph = PacketHandler(2.0)
        try:
            assert ph.ping(port, 1) == (1020, COMM_SUCCESS, 0)
            assert ph.write1ByteTxRx(port, 2, ADDR_TORQUE, 1) == (COMM_SUCCESS, 0)
            assert emulator.servo(2).torque_enabled
            emulator.inject_hardware_error(2, "electrical_shock")
            assert ph.read1ByteTxRx(port, 2, ADDR_HES) == (0x10, COMM_SUCCESS, 0x80)
            assert emulator.read_value(2, "Torque Enable") == 0
        finally:
            port.closePort()
    assert not link.exists()


def test_watchdog_on_a_manual_clock():
    clock = ManualClock(0.0)
    bus = EmulatedBus([EmulatedServo("XM430-W350", 1, now=0.0)], clock=clock)

    def send(instruction: int, params: bytes = b"") -> int:
        (status,) = parse_status_stream(bus.process(build_instruction(1, instruction, params)))
        return status.error

    assert send(0x03, bytes((ADDR_TORQUE, 0, 1))) == 0
    assert send(0x03, bytes((98, 0, 5))) == 0  # 100 ms
    clock.advance(0.099)
    assert bus.servo(1).read_value("Bus Watchdog", clock()) == 5
    clock.advance(0.002)
    assert bus.servo(1).read_value("Bus Watchdog", clock()) == -1
    assert send(0x03, bytes((116, 0)) + (2100).to_bytes(4, "little")) == 4
    assert send(0x03, bytes((98, 0, 0))) == 0
    assert send(0x03, bytes((116, 0)) + (2100).to_bytes(4, "little")) == 0


def test_time_based_profile_reaches_the_goal_at_the_set_time():
    clock = ManualClock(0.0)
    exact = IdealProfilePlant(model_spec("XM430-W350"), 2048.0, 0.0, lag_time_constant_s=0.0)
    servo = EmulatedServo("XM430-W350", 1, now=0.0, plant=exact)
    bus = EmulatedBus([servo], clock=clock)
    for address, value, size in ((10, 4, 1), (ADDR_TORQUE, 1, 1), (112, 500, 4), (108, 100, 4), (116, 3048, 4)):
        bus.process(build_instruction(1, 0x03, bytes((address, 0)) + value.to_bytes(size, "little")))
    halfway = servo.read_value("Position Trajectory", 0.25)
    assert 2048 + 400 < halfway < 2048 + 600  # symmetric trapezoid: half the way at half time
    assert servo.read_value("Position Trajectory", 0.47) < 3040  # still braking
    assert servo.read_value("Present Position", 0.52) == 3048
