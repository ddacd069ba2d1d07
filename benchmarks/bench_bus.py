"""Dynamixel bus loop rate: Sync Write + block read for 3 servos against the emulator.

The emulator runs in its own process (like servos on a real bus, it does not share the
host's interpreter) with wire timing on: every byte costs 10 bits at the baud rate and
replies follow the Return Delay Time (0 after the backend configured the servos). For
1 Mbps and 4 Mbps, with Fast Sync Read and with Sync Read, it measures:

- ours: ``DynamixelGimbal.command`` + ``read`` back to back (one Sync Write of Goal
  Position, one read of the 13-byte indirect feedback block);
- peer: the bare dynamixel-sdk loop a user would write, ``GroupSyncWrite`` of Goal
  Position + ``GroupSyncRead`` (``txRxPacket`` / ``fastSyncRead``) of 126..135 (10 bytes);
- the bus limit from the packet bytes (instruction + status packets, 10 bits a byte)
  and the return delay;
- the same loops with wire timing off, which leaves the host (SDK, our code, the pty)
  and the emulator's processing: where the time that is not wire goes.

Loop rate = 1 / mean period; p50/p99 of the period; median of 7 runs, ours and the
peer alternating on one emulator.
Run: ``cd benchmarks && ../.venv/bin/python bench_bus.py``.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(ROOT / "src"))

from _results import machine, write_section  # noqa: E402

from quatgimbal import config  # noqa: E402
from quatgimbal.dynamixel.backend import FEEDBACK_SIZE, DynamixelGimbal  # noqa: E402

RUNS = 7
LOOPS = 400
IDS = (1, 2, 3)
BAUDS = (1_000_000, 4_000_000)
GOAL_POSITION, PRESENT_BLOCK, PRESENT_SIZE = 116, 126, 10
GOAL = 60.0


# ------------------------------------------------------------------ bus arithmetic


def loop_bytes(n: int, block: int, fast: bool) -> int:
    """Bytes on the wire for one Sync Write (4 bytes each) + one block read of n servos."""
    sync_write = 10 + 4 + n * (1 + 4)  # header..INST, addr+len, (ID + data) per servo, CRC
    read_instruction = 10 + 4 + n  # addr+len, one ID per servo
    if fast:
        status = 8 + n * (block + 4)  # one packet: header..INST, then ERR ID data CRC per servo
    else:
        status = n * (11 + block)  # one status packet per servo
    return sync_write + read_instruction + status


def bus_limit_hz(n: int, block: int, fast: bool, baud: int, return_delay_s: float = 0.0) -> float:
    replies = 1 if fast else n
    return 1.0 / (loop_bytes(n, block, fast) * 10.0 / baud + replies * return_delay_s)


# ------------------------------------------------------------------ emulator process


class EmulatorProcess:
    """`run_emulator` in a child process; ``port`` is its pseudo-terminal."""

    def __init__(self, baud: int, wire_timing: bool):
        code = ("from quatgimbal.emulator import run_emulator; "
                f"run_emulator({list(IDS)}, 'XM430-W350', baud={baud}, wire_timing={wire_timing}, "
                "print_fn=lambda s: print(s, flush=True))")
        env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
        self.proc = subprocess.Popen([sys.executable, "-u", "-c", code], stdout=subprocess.PIPE, text=True, env=env)
        line = self.proc.stdout.readline().strip()
        if not line.startswith("port: "):
            self.close()
            raise RuntimeError(f"emulator did not start: {line!r}")
        self.port = line.split(" ", 1)[1]

    def close(self) -> None:
        self.proc.terminate()
        self.proc.wait(timeout=5)


# ------------------------------------------------------------------ the two loops


def targets(n_loops: int) -> np.ndarray:
    """Goals sweeping a few degrees, so every Sync Write carries new values."""
    t = np.arange(n_loops) / 500.0
    return np.radians(5.0) * np.sin(2 * np.pi * np.outer(t, [1.0, 1.3, 1.7]))


def periods_ours(gimbal, n_loops: int) -> np.ndarray:
    goals = targets(n_loops)
    stamps = np.empty(n_loops + 1)
    stamps[0] = time.perf_counter()
    for i in range(n_loops):
        gimbal.command(goals[i])
        gimbal.read()
        stamps[i + 1] = time.perf_counter()
    return np.diff(stamps)


class BareSdkLoop:
    """The plain dynamixel-sdk way: GroupSyncWrite + GroupSyncRead of 126..135."""

    def __init__(self, port_name: str, baud: int, fast: bool):
        from dynamixel_sdk import COMM_SUCCESS, GroupSyncRead, GroupSyncWrite, PacketHandler, PortHandler

        self.ok = COMM_SUCCESS
        self.port = PortHandler(port_name)
        self.port.openPort()
        self.port.setBaudRate(baud)
        self.ph = PacketHandler(2.0)
        self.writer = GroupSyncWrite(self.port, self.ph, GOAL_POSITION, 4)
        self.reader = GroupSyncRead(self.port, self.ph, PRESENT_BLOCK, PRESENT_SIZE)
        for servo_id in IDS:
            self.writer.addParam(servo_id, [0, 8, 0, 0])
            self.reader.addParam(servo_id)
        self.read = self.reader.fastSyncRead if fast else self.reader.txRxPacket

    def periods(self, n_loops: int) -> tuple[np.ndarray, int]:
        goals = (2048 + targets(n_loops) * 4096 / (2 * np.pi)).astype(int)
        failures = 0
        stamps = np.empty(n_loops + 1)
        stamps[0] = time.perf_counter()
        for i in range(n_loops):
            for k, servo_id in enumerate(IDS):
                self.writer.changeParam(servo_id, list(int(goals[i, k]).to_bytes(4, "little")))
            self.writer.txPacket()
            if self.read() != self.ok:
                failures += 1
            stamps[i + 1] = time.perf_counter()
        return np.diff(stamps), failures

    def close(self) -> None:
        self.port.closePort()


def summarize(runs: list[np.ndarray]) -> dict:
    """Median over runs of the rate (1/mean period), p50 and p99 period."""
    return {
        "rate": statistics.median(1.0 / float(np.mean(p)) for p in runs),
        "p50": statistics.median(float(np.percentile(p, 50)) for p in runs),
        "p99": statistics.median(float(np.percentile(p, 99)) for p in runs),
    }


def measure(baud: int, fast: bool, wire_timing: bool, cfg) -> tuple[dict, dict, dict]:
    """(ours, bare SDK, bus stats of ours) for one baud / read method / wire timing.

    Both loops share one emulator process and run alternately (7 runs each), so a change
    in the machine's load hits both alike.
    """
    emulator = EmulatorProcess(baud, wire_timing)
    try:
        # retries: a benchmark run on a busy machine must not end on one late reply; they are counted
        cfg = replace(cfg, backend=replace(cfg.backend, baud=baud, fast_read="on" if fast else "off", retries=20))
        gimbal = DynamixelGimbal(cfg, port=emulator.port)  # configures RDT 0, limits, ...
        bare_loop = BareSdkLoop(emulator.port, baud, fast)
        try:
            periods_ours(gimbal, 50)  # warm-up
            bare_loop.periods(50)
            ours_runs, bare_runs, failures = [], [], 0
            for _ in range(RUNS):
                ours_runs.append(periods_ours(gimbal, LOOPS))
                periods, failed = bare_loop.periods(LOOPS)
                bare_runs.append(periods)
                failures += failed
            stats = gimbal.bus_stats.as_dict()
        finally:
            bare_loop.close()
            gimbal.close()
        bare = summarize(bare_runs)
        bare["failures"] = failures
        return summarize(ours_runs), bare, stats
    finally:
        emulator.close()


def emulator_processing_s(fast: bool) -> float:
    """Median time the emulator's Python takes to handle one loop's two packets (no I/O)."""
    from quatgimbal.emulator import EmulatedServo
    from quatgimbal.emulator.bus import EmulatedBus
    from quatgimbal.dynamixel.protocol import Instruction, build_instruction

    bus = EmulatedBus([EmulatedServo("XM430-W350", i, baud=1_000_000, now=time.monotonic()) for i in IDS])
    write = build_instruction(0xFE, Instruction.SYNC_WRITE, bytes([GOAL_POSITION, 0, 4, 0]) + b"".join(
        bytes([i]) + (2048).to_bytes(4, "little") for i in IDS))
    inst = Instruction.FAST_SYNC_READ if fast else Instruction.SYNC_READ
    read = build_instruction(0xFE, inst, bytes([224, 0, FEEDBACK_SIZE, 0, *IDS]))
    times = []
    for _ in range(RUNS):
        start = time.perf_counter()
        for _ in range(LOOPS):
            bus.process(write)
            bus.process(read)
        times.append((time.perf_counter() - start) / LOOPS)
    return statistics.median(times)


def main() -> None:
    cfg = config.load(ROOT / "configs" / "dxl-3axis-xm430.toml")
    load = os.getloadavg()[0]
    n = len(IDS)
    rows = []
    for baud in BAUDS:
        for fast in (True, False):
            ours, bare, stats = measure(baud, fast, True, cfg)
            ours_off, bare_off, _ = measure(baud, fast, False, cfg)
            limit_ours = bus_limit_hz(n, FEEDBACK_SIZE, fast, baud)
            limit_bare = bus_limit_hz(n, PRESENT_SIZE, fast, baud)
            emulator = emulator_processing_s(fast)
            rows.append((baud, fast, ours, bare, ours_off, bare_off, limit_ours, limit_bare, stats, emulator))
            print(f"{baud} {'fast' if fast else 'sync'}: ours {ours['rate']:.0f} Hz "
                  f"({ours['rate'] / limit_ours:.0%} of {limit_ours:.0f}), bare {bare['rate']:.0f} Hz", flush=True)
    write_section("bench_bus", report(rows, n, load))


def report(rows, n: int, load: float) -> str:
    ms = 1e3
    lines = [
        "## Dynamixel bus loop (`DynamixelGimbal` on the emulator)",
        "",
        f"Machine: {machine()}, load average {load:.1f} at the start. {n} XM430-W350 emulated in a separate process with wire timing "
        f"(10 bits a byte, Return Delay Time 0); one loop = Sync Write of Goal Position + one block read. "
        f"Median of {RUNS} runs of {LOOPS} loops. Bus limit = 1 / (loop bytes x 10 / baud).",
        "",
        "Ours reads the 13-byte indirect block (current, velocity, position, temperature, hardware error, "
        "watchdog) with the ERR byte of every servo kept; the peer is the bare SDK loop "
        "(`GroupSyncWrite` + `GroupSyncRead` of 126..135, 10 bytes, ERR bytes dropped).",
        "",
        "| baud | read | loop bytes (ours) | bus limit (ours) | ours: rate | p50 / p99 period | % of limit | "
        "bare SDK: rate | % of its limit | ours / bare |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for baud, fast, ours, bare, _, _, limit_ours, limit_bare, _, _ in rows:
        lines.append(
            f"| {baud / 1e6:g} M | {'Fast Sync Read' if fast else 'Sync Read'} | "
            f"{loop_bytes(n, FEEDBACK_SIZE, fast)} | {limit_ours:,.0f} Hz | {ours['rate']:,.0f} Hz | "
            f"{ours['p50'] * ms:.2f} / {ours['p99'] * ms:.2f} ms | {ours['rate'] / limit_ours:.0%} | "
            f"{bare['rate']:,.0f} Hz | {bare['rate'] / limit_bare:.0%} | {ours['rate'] / bare['rate']:.2f} |")
    lines += [
        "",
        "**Where the time goes** (one loop of ours, mean period). Software = the same loop with wire "
        "timing off: host (dynamixel-sdk, our layer, the pty) plus the emulator's Python, which is timed "
        "alone without I/O. Wire = loop bytes x 10 / baud; the emulator charges it to its replies, so its "
        "own Python work overlaps the wire time and the Sync Write (no reply) is not delayed: period ~ "
        "software + what the wire adds.",
        "",
        "| baud | read | period | software (wire off) | of which emulator | of which host | wire (bytes) | "
        "wire adds (period - software) | wire off: bare SDK | timeouts (retried) |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for baud, fast, ours, bare, ours_off, bare_off, limit_ours, _, stats, emulator in rows:
        period = 1.0 / ours["rate"]
        software = 1.0 / ours_off["rate"]
        wire = 1.0 / limit_ours

        def part(x):
            return f"{x * ms:.3f} ms ({x / period:.0%})"

        lines.append(
            f"| {baud / 1e6:g} M | {'fast' if fast else 'sync'} | {period * ms:.3f} ms | {part(software)} | "
            f"{part(emulator)} | {part(max(software - emulator, 0.0))} | {part(wire)} | "
            f"{part(period - software)} | {1 / bare_off['rate'] * ms:.3f} ms | {stats['timeouts']} |")
    one_m_fast = next(r for r in rows if r[0] == 1_000_000 and r[1])
    share = one_m_fast[2]["rate"] / one_m_fast[6]
    failures = sum(r[3]["failures"] for r in rows)
    lines += [
        "",
        f"Goal >= 60% of the bus limit at 1 Mbps (Fast Sync Read): {'met' if share >= 0.6 else 'NOT met'} "
        f"({share:.0%}).",
        "",
        "- Wire: the bytes themselves; Fast Sync Read saves the per-servo status header (one packet instead "
        f"of {n}), which matters more at 4 Mbps where the fixed host cost dominates.",
        "- Software: dynamixel-sdk builds packets and CRCs in Python and busy-polls the port "
        "(`timeout=0`), our layer converts units and checks every ERR byte; the emulator parses and answers "
        "in Python too (real servos answer in microseconds), so on hardware this share is smaller.",
        "- Latency timer: a pseudo-terminal has none. On a U2D2 the FTDI chip holds received bytes up to its "
        "latency timer before the USB transfer: at 1 ms add up to ~1 ms per read (cap ~500 Hz), at the "
        "16 ms default up to 16 ms (cap ~60 Hz). The backend warns when the timer is above 1 ms.",
        f"- Bare SDK reads fail silently on a lost reply (`getData` returns 0): {failures} failed reads "
        "over all rows here; ours retries and counts them (`bus_stats`).",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    main()
