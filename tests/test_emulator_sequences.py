"""Random *valid* instruction sequences (IDs, addresses, lengths, values, modes, reboots,
resets) against the emulated servos whose shafts are the MuJoCo twin: every packet gets a
valid status packet (or, by the firmware's rules, none), nothing raises, and every servo
still answers a ping afterwards. And the case seen in the field: velocity mode + torque on
through the real SDK against ``quatgimbal emulate --config``."""

from __future__ import annotations

import random
from pathlib import Path

import pytest

from quatgimbal import config
from quatgimbal.dynamixel.control_table import model_spec
from quatgimbal.dynamixel.protocol import Instruction, build_instruction, parse_status_stream
from quatgimbal.emulator import EmulatedBus, EmulatedServo, ManualClock
from quatgimbal.emulator.twin import TwinGimbal
from test_emulator_fuzz import assert_valid_reply

ROOT = Path(__file__).resolve().parents[1]
TWIN_CONFIG = ROOT / "configs" / "dxl-3axis-xm430.toml"
#: the items a host writes most; the rest of the table is hit at random too
FAVOURITES = ("Operating Mode", "Torque Enable", "Goal Velocity", "Goal Position", "Goal Current", "Goal PWM",
              "Profile Velocity", "Profile Acceleration", "Drive Mode", "Homing Offset", "Position P Gain",
              "Position I Gain", "Position D Gain", "Velocity P Gain", "Velocity I Gain", "Feedforward 1st Gain",
              "Feedforward 2nd Gain", "Velocity Limit", "Min Position Limit", "Max Position Limit",
              "Current Limit", "PWM Limit", "Bus Watchdog", "Status Return Level", "Shutdown", "Moving Threshold")
PAUSES_S = (0.0, 0.001, 0.005, 0.02, 0.2)


def twin_bus() -> tuple[EmulatedBus, object, int]:
    """The emulated bus of the shipped 3-axis config, its plants the MuJoCo twin."""
    cfg = config.load(TWIN_CONFIG)
    twin = TwinGimbal(cfg)
    spec = model_spec(cfg.joints[0].servo.model)
    servos = [EmulatedServo(spec, j.servo.id, now=0.0, baud=cfg.backend.baud,
                            plant=twin.plant_factory(spec, j.servo.id, 0.0)) for j in cfg.joints]
    return EmulatedBus(servos, clock=ManualClock(0.0)), spec, cfg.backend.baud


def item_value(rng: random.Random, item) -> int:
    """Mostly a value the item accepts, sometimes any value of its size."""
    if item.allowed is not None and rng.random() < 0.8:
        return rng.choice(sorted(item.allowed))
    if item.low is not None and rng.random() < 0.8:
        return rng.randint(item.low, item.high)
    bits = 8 * item.size
    return rng.randrange(-(1 << (bits - 1)), 1 << (bits - 1)) if item.signed else rng.randrange(1 << bits)


def item_bytes(rng: random.Random, item) -> bytes:
    return (item_value(rng, item) & ((1 << 8 * item.size) - 1)).to_bytes(item.size, "little")


def random_item(rng: random.Random, spec):
    """A favourite item mostly, any other sometimes; never ID (see ``id_write``): two servos
    given one ID collide on the bus, which is the host's mistake, not the emulator's."""
    names = [n for n in FAVOURITES if n in spec.by_name]
    if rng.random() < 0.85:
        return spec.by_name[rng.choice(names)]
    return rng.choice([item for item in spec.items if item.name != "ID"])


def id_write(rng: random.Random, spec, ids: list[int]) -> bytes:
    """WRITE parameters giving a servo a new ID that no other servo has."""
    item = spec.by_name["ID"]
    new_id = rng.choice([i for i in range(253) if i not in ids])
    return u16(item.address) + bytes((new_id,))


def u16(value: int) -> bytes:
    return value.to_bytes(2, "little")


def random_packet(rng: random.Random, spec, ids: list[int]) -> bytes:
    """One well-formed instruction packet of any kind, to a present ID (or broadcast)."""
    some = rng.sample(ids, rng.randint(1, len(ids)))
    target = rng.choice(ids) if rng.random() < 0.95 else rng.randrange(253)
    kind = rng.random()
    if kind < 0.01:
        return build_instruction(rng.choice(ids), Instruction.WRITE, id_write(rng, spec, ids))
    if kind < 0.45:
        item = random_item(rng, spec)
        inst = Instruction.WRITE if rng.random() < 0.9 else Instruction.REG_WRITE
        return build_instruction(target, inst, u16(item.address) + item_bytes(rng, item))
    if kind < 0.55:
        item = rng.choice(spec.items)
        length = rng.choice([item.size, 1, 4, 10])
        return build_instruction(rng.choice([target, 0xFE]), Instruction.READ, u16(item.address) + u16(length))
    if kind < 0.65:
        item = random_item(rng, spec)
        body = b"".join(bytes((i,)) + item_bytes(rng, item) for i in some)
        return build_instruction(0xFE, Instruction.SYNC_WRITE, u16(item.address) + u16(item.size) + body)
    if kind < 0.72:
        item = rng.choice(spec.items)
        inst = rng.choice([Instruction.SYNC_READ, Instruction.FAST_SYNC_READ])
        return build_instruction(0xFE, inst, u16(item.address) + u16(item.size) + bytes(some))
    if kind < 0.78:
        body = b""
        for i in some:
            item = rng.choice(spec.items)
            body += bytes((i,)) + u16(item.address) + u16(item.size)
        return build_instruction(0xFE, rng.choice([Instruction.BULK_READ, Instruction.FAST_BULK_READ]), body)
    if kind < 0.83:
        body = b""
        for i in some:
            item = random_item(rng, spec)
            body += bytes((i,)) + u16(item.address) + u16(item.size) + item_bytes(rng, item)
        return build_instruction(0xFE, Instruction.BULK_WRITE, body)
    if kind < 0.87:
        return build_instruction(rng.choice([target, 0xFE]), Instruction.PING)
    if kind < 0.90:
        return build_instruction(rng.choice([target, 0xFE]), Instruction.ACTION)
    if kind < 0.93:
        return build_instruction(target, Instruction.REBOOT)
    if kind < 0.95:  # a reset of everything but the ID (0xFF would give two servos ID 1)
        return build_instruction(target, Instruction.FACTORY_RESET, bytes((rng.choice([0x00, 0x01, 0x02]),)))
    if kind < 0.97:
        return build_instruction(target, Instruction.CLEAR, bytes((0x01, 0x44, 0x58, 0x4C, 0x22)))
    return build_instruction(target, Instruction.CONTROL_TABLE_BACKUP, bytes((0x01, 0x43, 0x54, 0x52, 0x4C)))


@pytest.mark.parametrize("seed", range(6))
def test_random_valid_sequences_on_the_twin_never_break_the_emulator(seed):
    rng = random.Random(seed)
    bus, spec, _ = twin_bus()
    for _ in range(2500):
        # the host follows the servos' IDs and baud rates as the packets change them
        ids = sorted({s.id for s in bus.servos})
        baud = rng.choice([s.baud for s in bus.servos])
        bus.clock.advance(rng.choice(PAUSES_S))
        for _packet, replies in bus.feed(random_packet(rng, spec, ids), baud):
            for reply in replies:
                assert_valid_reply(reply.data)
    bus.clock.advance(5.0)  # past any reboot
    for baud in {s.baud for s in bus.servos}:  # IDs may now be shared: a broadcast ping per baud
        statuses = parse_status_stream(bus.process(build_instruction(0xFE, Instruction.PING), baud))
        assert sorted(p.packet_id for p in statuses) == sorted(s.id for s in bus.servos if s.baud == baud)
        assert all(p.error & 0x7F == 0 for p in statuses)


def test_velocity_mode_on_the_twin_turns_the_joint_at_the_goal_velocity():
    bus, spec, baud = twin_bus()
    yaw = bus.servos[0]

    def write(address: int, value: int, size: int) -> None:
        data = (value & ((1 << 8 * size) - 1)).to_bytes(size, "little")
        (status,) = parse_status_stream(bus.process(build_instruction(yaw.id, Instruction.WRITE,
                                                                      u16(address) + data), baud))
        assert status.error == 0

    write(spec.by_name["Operating Mode"].address, 1, 1)
    write(spec.by_name["Torque Enable"].address, 1, 1)
    write(spec.by_name["Goal Velocity"].address, 50, 4)  # 50 x 0.229 rev/min = 68.7 deg/s
    start = yaw.read_value("Present Position", bus.clock())
    bus.clock.advance(1.0)
    moved = yaw.read_value("Present Position", bus.clock()) - start
    assert moved == pytest.approx(50 * 0.229 / 60 * 4096, rel=0.1)  # ~1 s at the goal velocity
    write(spec.by_name["Goal Velocity"].address, 0, 4)
    bus.clock.advance(0.5)
    here = yaw.read_value("Present Position", bus.clock())
    bus.clock.advance(0.5)
    assert abs(yaw.read_value("Present Position", bus.clock()) - here) <= 2  # stopped


def test_emulate_config_keeps_serving_after_velocity_mode_and_torque_on():
    """The field case, through the real SDK and ``quatgimbal emulate --config``."""
    import dynamixel_sdk.port_handler
    from dynamixel_sdk import COMM_SUCCESS, PacketHandler, PortHandler

    from test_end_to_end import start_emulator, stop

    proc, port = start_emulator("--config", "configs/dxl-3axis-xm430.toml")
    try:
        dynamixel_sdk.port_handler.LATENCY_TIMER = 50  # a loaded machine schedules the emulator late
        handler, packets = PortHandler(port), PacketHandler(2.0)
        assert handler.openPort() and handler.setBaudRate(1_000_000)
        try:
            assert packets.write1ByteTxRx(handler, 1, 11, 1)[:2] == (COMM_SUCCESS, 0)  # velocity mode
            assert packets.write1ByteTxRx(handler, 1, 64, 1)[:2] == (COMM_SUCCESS, 0)  # torque on
            assert packets.write4ByteTxRx(handler, 1, 104, 40)[:2] == (COMM_SUCCESS, 0)  # Goal Velocity
            model, result, error = packets.ping(handler, 1)
            assert (result, error, model) == (COMM_SUCCESS, 0, 1020)
            assert proc.poll() is None
        finally:
            handler.closePort()
    finally:
        stop(proc)
