"""Random, damaged and truncated byte streams never crash the emulator, never draw an answer
that is not a valid status packet, and leave the bus working (a valid ping still answers)."""

from __future__ import annotations

import random
import time

import pytest
from dynamixel_sdk import COMM_SUCCESS, PacketHandler, PortHandler, port_handler
from hypothesis import given, settings
from hypothesis import strategies as st

from quatgimbal.emulator import EmulatedBus, EmulatedServo, EmulatorProcess, ManualClock
from quatgimbal.dynamixel.protocol import (
    BROADCAST_ID,
    InstructionPacket,
    PacketParser,
    build_instruction,
    crc16,
    parse_status_stream,
)

INSTRUCTIONS = [0x01, 0x02, 0x03, 0x04, 0x05, 0x06, 0x08, 0x10, 0x20, 0x55, 0x82, 0x83, 0x8A, 0x92, 0x93, 0x9A, 0x77]
# addresses worth hitting: the table's items, indirect blocks, gaps, beyond the end
ADDRESSES = [0, 6, 7, 8, 9, 10, 11, 13, 20, 48, 63, 64, 65, 66, 68, 70, 84, 98, 100, 102, 104, 108, 112,
             116, 120, 126, 132, 146, 150, 168, 224, 578, 634, 661, 662, 700, 0xFFFF]


def assert_valid_reply(data: bytes) -> None:
    """One reply: a complete CRC-valid status packet, or a fast-read chain (ID 0xFE) that is
    complete and CRC-valid or cut short after its header (a servo in the chain is missing)."""
    assert data[:4] == b"\xff\xff\xfd\x00", data.hex(" ")
    length = data[5] | (data[6] << 8)
    if data[4] == BROADCAST_ID:
        assert data[7] == 0x55 and len(data) <= 7 + length, data.hex(" ")
        if len(data) == 7 + length:
            assert crc16(data[:-2]) == data[-2] | (data[-1] << 8), data.hex(" ")
        return
    (status,) = parse_status_stream(data)
    assert status.packet_id <= 252


def random_params(rng: random.Random) -> bytes:
    kind = rng.random()
    if kind < 0.5:  # an address, then a length or data
        address = rng.choice(ADDRESSES)
        tail = bytes(rng.randrange(256) for _ in range(rng.choice([0, 1, 2, 4, rng.randrange(12)])))
        return address.to_bytes(2, "little") + tail
    if kind < 0.7:  # a plausible sync/bulk parameter list
        address = rng.choice(ADDRESSES)
        ids = bytes(rng.choice([1, 2, 3, 0xFE]) for _ in range(rng.randrange(4)))
        return address.to_bytes(2, "little") + bytes((rng.choice([1, 2, 4, 10]), 0)) + ids
    return bytes(rng.randrange(256) for _ in range(rng.randrange(30)))


def random_chunk(rng: random.Random, intact: bool = True) -> bytes:
    """Noise, a truncated or bit-flipped instruction packet, or (``intact``) a whole one."""
    kind = rng.random() * (1.0 if intact else 0.6)
    if kind < 0.25:
        return bytes(rng.randrange(256) for _ in range(rng.randrange(1, 40)))
    packet = build_instruction(rng.choice([1, 2, 3, 0xFE, rng.randrange(256)]), rng.choice(INSTRUCTIONS),
                               random_params(rng))
    if kind < 0.45:
        return packet[:rng.randrange(1, len(packet))]  # truncated
    if kind < 0.6:
        damaged = bytearray(packet)
        damaged[rng.randrange(len(damaged))] ^= 1 << rng.randrange(8)
        return bytes(damaged)
    return packet


@pytest.mark.parametrize("seed", [20240611, 1, 2, 3])
def test_bus_survives_thousands_of_random_chunks(seed):
    rng = random.Random(seed)
    clock = ManualClock(0.0)
    servos = [EmulatedServo("XM430-W350", 1, now=0.0), EmulatedServo("XL330-M288", 2, now=0.0)]
    bus = EmulatedBus(servos, clock=clock)
    replies_seen = 0
    for _ in range(4000):
        chunk = random_chunk(rng)
        t = clock.advance(rng.choice([0.0, 0.0005, 0.002, 0.02]))
        baud = rng.choice([s.baud for s in servos] + [57600])
        collisions = bus.stats["collisions"]
        results = bus.feed(chunk, baud, now=t, wall_time=t)
        # a random write may give both servos one ID: their answers then collide (garbled on purpose)
        garbled = bus.stats["collisions"] - collisions
        for _, replies in results:
            for reply in replies:
                if garbled and reply.servo_id in (s.id for s in servos):
                    continue
                assert_valid_reply(reply.data)
                replies_seen += 1
    assert replies_seen > 100  # the stream really exercised the dispatcher
    t = clock.advance(1.0)  # a stalled partial packet is abandoned
    for servo in servos:
        for reply_packets in bus.feed(build_instruction(servo.id, 0x01), servo.baud, now=t, wall_time=t):
            _, replies = reply_packets
            answered = [parse_status_stream(r.data)[0].packet_id for r in replies]
            assert servo.id in answered


@settings(derandomize=True, max_examples=400)
@given(st.lists(st.binary(max_size=64), max_size=8))
def test_parser_returns_only_crc_valid_instructions(chunks):
    parser = PacketParser()
    for chunk in chunks:
        for packet in parser.feed(chunk, now=0.0):
            if isinstance(packet, InstructionPacket):
                assert crc16(packet.raw[:-2]) == packet.raw[-2] | (packet.raw[-1] << 8)


def test_sdk_ping_works_after_garbage_on_the_port():
    saved = port_handler.LATENCY_TIMER
    port_handler.LATENCY_TIMER = 50
    emulator = EmulatorProcess((1, 2), wire_timing=False)
    port = PortHandler(emulator.port_path)
    try:
        assert port.openPort() and port.setBaudRate(57600)
        ph = PacketHandler(2.0)
        rng = random.Random(5)
        for _ in range(300):  # noise only: nothing that may renumber the servos
            port.writePort(random_chunk(rng, intact=False))
        time.sleep(0.05)
        echoed = bytes(port.readPort(65536))
        # whatever came back is whole status packets (e.g. CRC errors, replies to the valid ones)
        i = 0
        while i < len(echoed):
            length = echoed[i + 5] | (echoed[i + 6] << 8)
            assert_valid_reply(echoed[i:i + 7 + length])
            i += 7 + length
        assert echoed  # damaged packets to IDs 1 and 2 drew CRC Error statuses
        assert ph.ping(port, 1) == (1020, COMM_SUCCESS, 0)
        assert ph.ping(port, 2) == (1020, COMM_SUCCESS, 0)
        assert emulator.counters()["crc_errors"] > 10
    finally:
        port.closePort()
        emulator.stop()
        port_handler.LATENCY_TIMER = saved
