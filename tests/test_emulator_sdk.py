"""The real dynamixel_sdk against the emulator's pseudo-terminal, for each emulated model.

No patching: the SDK opens ``emulator.port_path`` with pyserial exactly as it opens a USB
adapter. The emulator runs in a child process (``EmulatorProcess``): the SDK busy-polls the
port while it waits, and an emulator thread in this interpreter would wake late. Wire timing
is off in most tests (answers at once). The SDK's latency timer is 30 ms: its timeouts then
stay clear of scheduling stalls on a loaded 2-core machine (the SDK's own formula does not
cover the Return Delay Time either); ``test_wire_timing_*`` runs with timing on.
"""

from __future__ import annotations

import time

import pytest
from dynamixel_sdk import (
    COMM_RX_TIMEOUT,
    COMM_SUCCESS,
    GroupBulkRead,
    GroupBulkWrite,
    GroupSyncRead,
    GroupSyncWrite,
    PacketHandler,
    PortHandler,
    port_handler,
)

from quatgimbal.dynamixel import MODEL_NAMES, model_spec
from quatgimbal.emulator import EmulatorProcess
from quatgimbal.emulator.servo import IN_POSITION_TICKS
from quatgimbal.servo import SERVO_SPECS, TICKS_PER_RAD, ServoSettings, servo_gains

ADDR_TORQUE, ADDR_LED, ADDR_SRL, ADDR_HES = 64, 65, 68, 70
ADDR_GOAL, ADDR_PRESENT, ADDR_MOVING = 116, 132, 122
ADDR_PROFILE_ACC, ADDR_PROFILE_VEL = 108, 112
MODEL_NUMBERS = {"XM430-W350": 1020, "XL430-W250": 1060, "XL330-M288": 1200}


@pytest.fixture(autouse=True)
def fast_sdk_timeouts():
    saved = port_handler.LATENCY_TIMER
    port_handler.LATENCY_TIMER = 50  # generous: a 2-core CI machine can stall the emulator process for tens of ms
    yield
    port_handler.LATENCY_TIMER = saved


class Link:
    """An emulator plus an SDK port opened on it."""

    def __init__(self, ids=(1, 2), model="XM430-W350", baud=57600, **options):
        options.setdefault("wire_timing", False)
        self.model = model
        self.emulator = EmulatorProcess(ids, model, baud=baud, **options)
        self.port = PortHandler(self.emulator.port_path)
        assert self.port.openPort()
        assert self.port.setBaudRate(baud)
        self.ph = PacketHandler(2.0)

    def close(self):
        self.port.closePort()
        self.emulator.stop()

    def ok(self, result):
        """Assert an SDK call's (…, comm, error) result succeeded; return its value."""
        *value, comm, error = result if isinstance(result, tuple) else (result, 0)
        assert comm == COMM_SUCCESS, self.ph.getTxRxResult(comm)
        assert error == 0, self.ph.getRxPacketError(error)
        return value[0] if value else None


@pytest.fixture(params=MODEL_NAMES)
def link(request):
    lk = Link(model=request.param)
    yield lk
    lk.close()


@pytest.fixture
def xm():
    lk = Link(model="XM430-W350")
    yield lk
    lk.close()


def test_ping_reports_model_number(link):
    model = link.model
    assert link.ok(link.ph.ping(link.port, 1)) == MODEL_NUMBERS[model]
    assert link.ok(link.ph.ping(link.port, 2)) == MODEL_NUMBERS[model]
    _, comm, _ = link.ph.ping(link.port, 3)
    assert comm == COMM_RX_TIMEOUT


def test_read_and_write_1_2_4_bytes(link):
    ph, port = link.ph, link.port
    link.ok(ph.write1ByteTxRx(port, 1, ADDR_LED, 1))
    assert link.ok(ph.read1ByteTxRx(port, 1, ADDR_LED)) == 1
    link.ok(ph.write2ByteTxRx(port, 1, 84, 1234))  # Position P Gain
    assert link.ok(ph.read2ByteTxRx(port, 1, 84)) == 1234
    link.ok(ph.write4ByteTxRx(port, 1, ADDR_PROFILE_VEL, 77))
    assert link.ok(ph.read4ByteTxRx(port, 1, ADDR_PROFILE_VEL)) == 77
    assert link.ok(ph.read4ByteTxRx(port, 2, ADDR_PRESENT)) == 2048
    assert link.ok(ph.read1ByteTxRx(port, 1, 6)) == model_spec(link.model).firmware_version


def test_group_sync_write_and_sync_read(link):
    ph, port = link.ph, link.port
    for servo_id in (1, 2):
        link.ok(ph.write1ByteTxRx(port, servo_id, ADDR_TORQUE, 1))
    writer = GroupSyncWrite(port, ph, ADDR_GOAL, 4)
    writer.addParam(1, list((1500).to_bytes(4, "little")))
    writer.addParam(2, list((2500).to_bytes(4, "little")))
    assert writer.txPacket() == COMM_SUCCESS
    reader = GroupSyncRead(port, ph, ADDR_GOAL, 4)
    reader.addParam(1)
    reader.addParam(2)
    assert reader.txRxPacket() == COMM_SUCCESS
    assert (reader.getData(1, ADDR_GOAL, 4), reader.getData(2, ADDR_GOAL, 4)) == (1500, 2500)
    assert reader.fastSyncRead() == COMM_SUCCESS
    assert (reader.getData(1, ADDR_GOAL, 4), reader.getData(2, ADDR_GOAL, 4)) == (1500, 2500)


def test_group_bulk_write_and_bulk_read(link):
    ph, port = link.ph, link.port
    writer = GroupBulkWrite(port, ph)
    writer.addParam(1, ADDR_LED, 1, [1])
    writer.addParam(2, ADDR_PROFILE_VEL, 4, list((321).to_bytes(4, "little")))
    assert writer.txPacket() == COMM_SUCCESS
    reader = GroupBulkRead(port, ph)
    reader.addParam(1, ADDR_LED, 1)
    reader.addParam(2, ADDR_PROFILE_VEL, 4)
    assert reader.txRxPacket() == COMM_SUCCESS
    assert (reader.getData(1, ADDR_LED, 1), reader.getData(2, ADDR_PROFILE_VEL, 4)) == (1, 321)
    reader.clearParam()
    reader.addParam(1, ADDR_PRESENT, 4)
    reader.addParam(2, ADDR_LED, 1)
    assert reader.fastBulkRead() == COMM_SUCCESS
    assert (reader.getData(1, ADDR_PRESENT, 4), reader.getData(2, ADDR_LED, 1)) == (2048, 0)


def test_eeprom_write_with_torque_on_is_an_access_error(link):
    ph, port = link.ph, link.port
    link.ok(ph.write1ByteTxRx(port, 1, 11, 4))  # Operating Mode, torque off: fine
    link.ok(ph.write1ByteTxRx(port, 1, ADDR_TORQUE, 1))
    comm, error = ph.write1ByteTxRx(port, 1, 11, 3)
    assert (comm, error) == (COMM_SUCCESS, 7)
    assert link.ok(ph.read1ByteTxRx(port, 1, 11)) == 4


def test_position_moves_toward_the_goal_over_time(link):
    ph, port = link.ph, link.port
    link.ok(ph.write4ByteTxRx(port, 1, ADDR_PROFILE_VEL, 100))
    link.ok(ph.write4ByteTxRx(port, 1, ADDR_PROFILE_ACC, 50))
    link.ok(ph.write1ByteTxRx(port, 1, ADDR_TORQUE, 1))
    link.ok(ph.write4ByteTxRx(port, 1, ADDR_GOAL, 2548))
    samples = []
    for _ in range(4):
        time.sleep(0.05)
        samples.append(link.ok(ph.read4ByteTxRx(port, 1, ADDR_PRESENT)))
    assert link.ok(ph.read1ByteTxRx(port, 1, ADDR_MOVING)) == 1
    # static friction may hold the shaft for the first few ms of the profile
    assert samples == sorted(samples) and 2048 <= samples[0] < samples[-1] < 2548
    # P-only control stops within Coulomb friction's dead band of the goal: frictionloss / kp
    spec = SERVO_SPECS[link.model]
    kp = servo_gains(spec, ServoSettings(p_gain=spec.default_p_gain, d_gain=spec.default_d_gain)).kp
    dead_band = spec.frictionloss / kp * TICKS_PER_RAD
    deadline = time.monotonic() + 3.0
    while abs(link.ok(ph.read4ByteTxRx(port, 1, ADDR_PRESENT)) - 2548) > dead_band + 1:
        assert time.monotonic() < deadline, "servo never reached its goal"
        time.sleep(0.02)
    if dead_band + 1 <= IN_POSITION_TICKS:
        assert link.ok(ph.read1ByteTxRx(port, 1, 123)) & 0x01  # Moving Status: in position


def test_goal_outside_position_limits_is_a_data_limit_error(xm):
    ph, port = xm.ph, xm.port
    xm.ok(ph.write4ByteTxRx(port, 1, 48, 3000))  # Max Position Limit
    assert ph.write4ByteTxRx(port, 1, ADDR_GOAL, 3500) == (COMM_SUCCESS, 6)
    assert ph.write1ByteTxRx(port, 1, 7, 253) == (COMM_SUCCESS, 4)  # ID out of range
    assert ph.write2ByteTxRx(port, 1, ADDR_GOAL, 100) == (COMM_SUCCESS, 5)  # half an item
    assert ph.write1ByteTxRx(port, 1, ADDR_PRESENT, 0) == (COMM_SUCCESS, 7)  # read-only


def test_reg_write_then_action(xm):
    ph, port = xm.ph, xm.port
    assert ph.regWriteTxRx(port, 1, ADDR_LED, 1, [1]) == (COMM_SUCCESS, 0)
    assert xm.ok(ph.read1ByteTxRx(port, 1, 69)) == 1
    assert xm.ok(ph.read1ByteTxRx(port, 1, ADDR_LED)) == 0
    assert ph.action(port, 0xFE) == COMM_SUCCESS  # broadcast: no status
    assert xm.ok(ph.read1ByteTxRx(port, 1, ADDR_LED)) == 1
    assert xm.ok(ph.read1ByteTxRx(port, 1, 69)) == 0


def test_reboot_and_factory_reset(xm):
    ph, port = xm.ph, xm.port
    xm.ok(ph.write1ByteTxRx(port, 1, ADDR_LED, 1))
    xm.ok(ph.write1ByteTxRx(port, 1, 9, 10))  # Return Delay Time (EEPROM)
    xm.ok(ph.reboot(port, 1))
    assert xm.ok(ph.read1ByteTxRx(port, 1, ADDR_LED)) == 0  # RAM back to initial values
    assert xm.ok(ph.read1ByteTxRx(port, 1, 9)) == 10  # EEPROM kept
    xm.ok(ph.write1ByteTxRx(port, 2, 7, 9))  # ID 2 -> 9
    xm.ok(ph.factoryReset(port, 9, 0x01))  # all but ID
    assert xm.ok(ph.read1ByteTxRx(port, 9, 9)) == 250
    xm.ok(ph.factoryReset(port, 1, 0xFF))
    assert xm.ok(ph.read1ByteTxRx(port, 1, 9)) == 250


def test_clear_multi_turn_in_extended_position_mode():
    xm = Link(ids=(1,), initial_position_ticks=4096 * 2 + 100)  # two turns and 100 ticks
    try:
        ph, port = xm.ph, xm.port
        xm.ok(ph.write1ByteTxRx(port, 1, 11, 4))  # Extended Position Control Mode
        xm.ok(ph.write1ByteTxRx(port, 1, ADDR_TORQUE, 1))
        assert xm.ok(ph.read4ByteTxRx(port, 1, ADDR_PRESENT)) == 4096 * 2 + 100
        xm.ok(ph.clearMultiTurn(port, 1))
        assert xm.ok(ph.read4ByteTxRx(port, 1, ADDR_PRESENT)) == 100
        assert xm.ok(ph.read4ByteTxRx(port, 1, ADDR_GOAL)) == 100
    finally:
        xm.close()


def test_clear_is_refused_while_moving(xm):
    ph, port = xm.ph, xm.port
    xm.ok(ph.write1ByteTxRx(port, 1, 11, 4))
    xm.ok(ph.write4ByteTxRx(port, 1, ADDR_PROFILE_VEL, 20))
    xm.ok(ph.write1ByteTxRx(port, 1, ADDR_TORQUE, 1))
    xm.ok(ph.write4ByteTxRx(port, 1, ADDR_GOAL, 20000))
    assert ph.clearMultiTurn(port, 1) == (COMM_SUCCESS, 1)  # Result Fail


def test_homing_offset_and_reverse_drive_mode(xm):
    ph, port = xm.ph, xm.port
    xm.ok(ph.write4ByteTxRx(port, 1, 20, 100))  # Homing Offset
    assert xm.ok(ph.read4ByteTxRx(port, 1, ADDR_PRESENT)) == 2148
    xm.ok(ph.write1ByteTxRx(port, 1, 10, 1))  # Drive Mode: reverse
    present = xm.ok(ph.read4ByteTxRx(port, 1, ADDR_PRESENT))
    assert present - (1 << 32) == -2048 + 100  # signed 32-bit on the wire


def test_indirect_address_maps_reads_and_writes(link):
    ph, port = link.ph, link.port
    for k in range(4):  # Indirect Address 1..4 -> Present Position bytes
        link.ok(ph.write2ByteTxRx(port, 1, 168 + 2 * k, ADDR_PRESENT + k))
    link.ok(ph.write2ByteTxRx(port, 1, 168 + 8, ADDR_LED))  # Indirect Address 5 -> LED
    data_start = 224 if link.model != "XL330-M288" else 208
    assert link.ok(ph.read4ByteTxRx(port, 1, data_start)) == 2048
    link.ok(ph.write1ByteTxRx(port, 1, data_start + 4, 1))
    assert link.ok(ph.read1ByteTxRx(port, 1, ADDR_LED)) == 1
    assert ph.write2ByteTxRx(port, 1, 168, 10) == (COMM_SUCCESS, 4)  # EEPROM target: range
    assert ph.write1ByteTxRx(port, 1, 168, 10) == (COMM_SUCCESS, 5)  # half of an address


def test_bus_watchdog_stops_the_servo_and_locks_goals(xm):
    ph, port = xm.ph, xm.port
    xm.ok(ph.write1ByteTxRx(port, 1, ADDR_TORQUE, 1))
    xm.ok(ph.write1ByteTxRx(port, 1, 98, 3))  # 60 ms
    time.sleep(0.12)
    assert xm.ok(ph.read1ByteTxRx(port, 1, 98)) == 0xFF
    assert ph.write4ByteTxRx(port, 1, ADDR_GOAL, 2100) == (COMM_SUCCESS, 4)
    xm.ok(ph.write1ByteTxRx(port, 1, 98, 0))
    xm.ok(ph.write4ByteTxRx(port, 1, ADDR_GOAL, 2100))


def test_bus_watchdog_needs_torque(xm):
    ph, port = xm.ph, xm.port
    xm.ok(ph.write1ByteTxRx(port, 1, 98, 1))  # 20 ms, torque off
    time.sleep(0.05)
    assert xm.ok(ph.read1ByteTxRx(port, 1, 98)) == 1


def test_id_change_takes_effect_for_the_next_packet(xm):
    ph, port = xm.ph, xm.port
    assert ph.write1ByteTxRx(port, 1, 7, 5) == (COMM_SUCCESS, 0)  # answered by the old ID
    assert xm.ok(ph.ping(port, 5)) == 1020
    assert ph.ping(port, 1)[1] == COMM_RX_TIMEOUT


def test_baud_change_answers_only_at_the_new_baud(xm):
    ph, port = xm.ph, xm.port
    assert ph.write1ByteTxRx(port, 1, 8, 3) == (COMM_SUCCESS, 0)  # 1 Mbps, answered at 57600
    assert ph.ping(port, 1)[1] == COMM_RX_TIMEOUT
    assert xm.ok(ph.ping(port, 2)) == 1020  # still at 57600
    assert port.setBaudRate(1_000_000)
    assert xm.ok(ph.ping(port, 1)) == 1020
    assert ph.ping(port, 2)[1] == COMM_RX_TIMEOUT


def test_status_return_level(xm):
    ph, port = xm.ph, xm.port
    xm.ok(ph.write1ByteTxRx(port, 1, ADDR_SRL, 1))  # this packet is still answered
    assert ph.write1ByteTxRx(port, 1, ADDR_LED, 1)[0] == COMM_RX_TIMEOUT  # but executed
    assert xm.ok(ph.read1ByteTxRx(port, 1, ADDR_LED)) == 1
    assert ph.write1ByteTxRx(port, 1, ADDR_SRL, 0)[0] == COMM_RX_TIMEOUT
    assert ph.read1ByteTxRx(port, 1, ADDR_LED)[1] == COMM_RX_TIMEOUT
    assert xm.ok(ph.ping(port, 1)) == 1020  # ping always answers


def test_xl430_has_present_load_and_no_goal_current():
    lk = Link(model="XL430-W250")
    try:
        spec = model_spec("XL430-W250")
        assert "Present Load" in spec.by_name and "Goal Current" not in spec.by_name
        assert lk.ph.write2ByteTxRx(lk.port, 1, 102, 10) == (COMM_SUCCESS, 7)  # reserved address
        assert lk.ph.write1ByteTxRx(lk.port, 1, 11, 0) == (COMM_SUCCESS, 4)  # no current mode
    finally:
        lk.close()


def test_broadcast_ping_finds_every_servo():
    lk = Link(ids=(3, 1, 7), baud=1_000_000)
    try:
        found, comm = lk.ph.broadcastPing(lk.port)
        assert comm == COMM_SUCCESS
        assert found == {1: [1020, 48], 3: [1020, 48], 7: [1020, 48]}
    finally:
        lk.close()


def test_wire_timing_of_a_read_at_57600():
    lk = Link(ids=(1,), wire_timing=True)
    try:
        lk.ok(lk.ph.read4ByteTxRx(lk.port, 1, ADDR_PRESENT))
        times = []
        for _ in range(5):
            t0 = time.perf_counter()
            lk.ok(lk.ph.read4ByteTxRx(lk.port, 1, ADDR_PRESENT))
            times.append(time.perf_counter() - t0)
        # 14 instruction bytes + 500 us Return Delay Time + 15 status bytes, 10 bits a byte
        expected = (14 + 15) * 10 / 57600 + 500e-6
        assert min(times) >= expected * 0.97
        assert sorted(times)[2] < expected * 4  # loose: a loaded machine adds scheduling delay;
        # 9600 baud (the wrong rate) would already take 30 ms
    finally:
        lk.close()


def read_times(lk: Link, n: int = 20) -> list[float]:
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        lk.ok(lk.ph.read4ByteTxRx(lk.port, 1, ADDR_PRESENT))
        times.append(time.perf_counter() - t0)
    return sorted(times)


def test_wire_timing_scales_with_return_delay_time():
    lk = Link(ids=(1,), baud=1_000_000, wire_timing=True)
    try:
        wire = (14 + 15) * 10 / 1_000_000
        lk.ok(lk.ph.write1ByteTxRx(lk.port, 1, 9, 0))
        fast = read_times(lk)
        lk.ok(lk.ph.write1ByteTxRx(lk.port, 1, 9, 250))  # 500 us
        slow = read_times(lk)
        assert fast[0] >= wire * 0.97
        assert slow[0] >= (wire + 500e-6) * 0.97
        assert slow[10] > fast[10]
    finally:
        lk.close()
