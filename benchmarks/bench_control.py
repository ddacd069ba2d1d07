"""The live controller's speed: the simulator (real-time factor, cost per stage of a tick)
and the Dynamixel bus (a live mode against the emulator at 1 Mbps, 3 servos).

- ``follow`` mode on ``sim-3axis`` at 500 Hz with the record, the base rolling, pitching and
  yawing (the lock/look_at criterion's sines): simulated seconds per wall second, median of
  5 runs of 10 s; beside it the same without the record, with the base still, and the
  planned playback of the demo trajectory through the same loop (``loop.run``);
- the cost of each stage of a tick (physics, base motion, read, base IMU, the mode, inverse
  kinematics and joint rates, the setpoint filter, command, record), measured by timing
  each call inside real runs;
- on the emulator (its own process, wire timing on, 1 Mbps, 3 × XM430): the ``rate`` mode
  (base frame) and ``look_at`` (base frame) asked for at the bus limit; the loop rate they
  keep (ticks / wall time) against the bus limit from the packet bytes (``bench_bus``).

Run: ``cd benchmarks && ../.venv/bin/python bench_control.py``.
"""

from __future__ import annotations

import math
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(ROOT / "src"))

from _results import machine, write_section  # noqa: E402

from quatgimbal import config  # noqa: E402

SIM = ROOT / "configs" / "sim-3axis.toml"
DXL = ROOT / "configs" / "dxl-3axis-xm430.toml"
RATE = 500.0
SECONDS = 10.0
RUNS = 5
SINES = [("roll", 10.0, 0.5), ("pitch", 5.0, 1.0), ("yaw", 20.0, 0.2)]


def sines():
    from quatgimbal.control.base_motion import ScriptedBaseMotion, Waveform

    return ScriptedBaseMotion([Waveform(axis, "sine", math.radians(a), (f, f)) for axis, a, f in SINES])


def fresh(folder: Path) -> Path:
    """A record folder no earlier run has used (a record folder holds one run)."""
    fresh.count = getattr(fresh, "count", 0) + 1
    return folder.with_name(f"{folder.name}-{fresh.count}")


def follow_run(cfg, out, motion, stages=None) -> float:
    """Wall time (s) of SECONDS of follow mode at RATE."""
    out = None if out is None else fresh(out)
    from quatgimbal.control.controller import Controller
    from quatgimbal.control.modes import FollowMode
    from quatgimbal.sim.backend import SimGimbal

    with SimGimbal(cfg) as gimbal:
        target = gimbal if stages is None else stages.wrap_gimbal(gimbal)
        controller = Controller(target, cfg, RATE, out=out, base_motion=motion, mode=FollowMode(tau_s=1.0))
        if stages is not None:
            stages.wrap_controller(controller)
        t0, c0 = time.perf_counter(), time.process_time()
        result = controller.run_for(SECONDS)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    assert result.stopped_by == "end" and result.ticks == int(SECONDS * RATE) + 1, result
    return wall, cpu


def playback_run(cfg, joint_traj, chain, out) -> tuple[float, float]:
    from quatgimbal.control.loop import run
    from quatgimbal.sim.backend import SimGimbal

    out = fresh(out)
    with SimGimbal(cfg) as gimbal:
        t0, c0 = time.perf_counter(), time.process_time()
        result = run(joint_traj, gimbal, chain, RATE, out=out, config=cfg)
        return time.perf_counter() - t0, time.process_time() - c0, result.duration + 0.25


class Stages:
    """Accumulates the time spent in each stage of the tick (wrapping the real calls)."""

    NAMES = ("physics (wait_until: 2 steps)", "base motion (set_base_orientation)", "read", "base IMU",
             "mode (follow: update)", "inverse kinematics + joint rates", "setpoint filter (track)", "command",
             "record (write + flush)")

    def __init__(self):
        self.total = dict.fromkeys(self.NAMES, 0.0)

    def timed(self, name, fn):
        total = self.total

        def wrapper(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                total[name] += time.perf_counter() - t0

        return wrapper

    def wrap_gimbal(self, gimbal):
        for attr, name in (("wait_until", self.NAMES[0]), ("set_base_orientation", self.NAMES[1]),
                           ("read", self.NAMES[2]), ("base_imu", self.NAMES[3]), ("command", self.NAMES[7])):
            setattr(gimbal, attr, self.timed(name, getattr(gimbal, attr)))
        return gimbal

    def wrap_controller(self, controller):
        controller.solve = self.timed(self.NAMES[5], controller.solve)
        controller.filter.track = self.timed(self.NAMES[6], controller.filter.track)
        mode = controller._pending[0]
        mode.update = self.timed(self.NAMES[4], mode.update)
        from quatgimbal.control import record

        if not hasattr(record.RunRecord, "_bench_write"):
            record.RunRecord._bench_write = record.RunRecord.write
        stages = self

        def write(rec, *args, **kwargs):
            t0 = time.perf_counter()
            try:
                return record.RunRecord._bench_write(rec, *args, **kwargs)
            finally:
                stages.total[stages.NAMES[8]] += time.perf_counter() - t0

        record.RunRecord.write = write

    @staticmethod
    def unwrap():
        """RunRecord.write untimed again."""
        from quatgimbal.control import record

        record.RunRecord.write = record.RunRecord._bench_write


def bench_simulator() -> str:
    from quatgimbal.config import load_trajectory
    from quatgimbal.kinematics import Chain
    from quatgimbal.trajectory import joint_trajectory

    import os

    load = os.getloadavg()[0]
    cfg = config.load(SIM)
    chain = Chain.from_config(cfg)
    demo = joint_trajectory(load_trajectory(ROOT / "configs/trajectories/demo.toml", chain=chain), chain, RATE)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        follow_run(cfg, tmp / "warm", sines())  # warm-up: imports, model compile
        cases = [("follow, base moving, with the record", lambda: follow_run(cfg, tmp / "a", sines())),
                 ("follow, base moving, no record", lambda: follow_run(cfg, None, sines())),
                 ("follow, base still, with the record", lambda: follow_run(cfg, tmp / "c", None))]
        for label, fn in cases:
            times = [fn() for _ in range(RUNS)]
            rows.append((label, SECONDS, statistics.median(w for w, _ in times), statistics.median(c for _, c in times)))
        playback = [playback_run(cfg, demo, chain, tmp / "p") for _ in range(RUNS)]
        rows.append(("planned playback of demo.toml (trajectory mode), with the record", playback[0][2],
                     statistics.median(w for w, _, _ in playback), statistics.median(c for _, c, _ in playback)))
        stages = Stages()
        timed_wall, _ = follow_run(cfg, tmp / "s", sines(), stages)
        stages.unwrap()  # the floors below write records of their own
        physics_us, physics_record_us = floor_per_tick(cfg, tmp / "floor")
        gimbal_us = gimbal_floor_per_tick(cfg, tmp / "gimbal-floor")
    ticks = int(SECONDS * RATE) + 1
    lines = [f"Machine: {machine()}, load average {load:.1f} at the start (a shared machine: the wall-clock "
             f"figures fall with the load; the CPU time of the process is what the loop itself costs). "
             f"`sim-3axis`, {RATE:.0f} Hz control, 1 kHz physics, {SECONDS:.0f} s of gimbal time per run, median "
             f"of {RUNS} runs; base motion = roll 10° at 0.5 Hz + pitch 5° at 1 Hz + yaw 20° at 0.2 Hz.", "",
             "| case | gimbal time | wall time | real time × (wall) | CPU time | real time × (CPU) | µs CPU per tick |",
             "|---|---:|---:|---:|---:|---:|---:|"]
    for label, sim_s, wall, cpu in rows:
        lines.append(f"| {label} | {sim_s:.2f} s | {wall:.3f} s | {sim_s / wall:.1f}× | {cpu:.3f} s | "
                     f"{sim_s / cpu:.1f}× | {cpu / (sim_s * RATE) * 1e6:.1f} |")
    lines += ["", f"Cost per stage of a tick (follow, base moving, with the record; one run with every stage "
                  f"timed, {timed_wall:.3f} s wall with the timing itself):", "",
              "| stage | µs per tick | share |", "|---|---:|---:|"]
    timed_total = sum(stages.total.values())
    for name, total in stages.total.items():
        lines.append(f"| {name} | {total / ticks * 1e6:.1f} | {100 * total / timed_wall:.0f} % |")
    rest = timed_wall - timed_total
    lines.append(f"| the rest (loop, commands, the tick's data, orientations for the record) | "
                 f"{rest / ticks * 1e6:.1f} | {100 * rest / timed_wall:.0f} % |")
    budget = 1e6 / (RATE * 60.0)
    lines += ["", f"The floor under any controller in this process (best of 5 runs of {SECONDS:.0f} s; the goal, "
                  f"60x real time at {RATE:.0f} Hz, is {budget:.1f} µs per tick):", "",
              "| what the tick does | µs per tick | real time × at most |", "|---|---:|---:|",
              f"| MuJoCo physics alone (2 steps per tick, one call) | {physics_us:.1f} | {1e6 / (RATE * physics_us):.0f}× |",
              f"| physics + the record's write of one full row (format + flush) | {physics_record_us:.1f} | "
              f"{1e6 / (RATE * physics_record_us):.0f}× |",
              f"| left for read, base IMU, mode, IK, setpoint filter and command at 60× | "
              f"{budget - physics_record_us:.1f} | |",
              f"| the simulated gimbal alone + the record (a follow run's commands and base motion replayed: "
              f"base motion, 2 physics steps with the servos' firmware model, read, base IMU, command, row) | "
              f"{gimbal_us:.1f} | {1e6 / (RATE * gimbal_us):.0f}× |"]
    _, sim_s, wall, cpu = rows[0]
    met = "met" if sim_s / wall >= 60 else "not met"
    lines += ["", f"Goal: follow mode at 500 Hz with the record >= 60x real time: {met} here ({sim_s / wall:.1f}x wall, "
                  f"{sim_s / cpu:.1f}x of the process's CPU time, at load {load:.1f})."]
    return "\n".join(lines)


def floor_per_tick(cfg, folder: Path) -> tuple[float, float]:
    """µs per tick that no controller can go below, best of 5 runs of SECONDS at RATE:
    MuJoCo's physics alone (the SimGimbal's own model and data, 2 steps per tick in one
    call, nothing else), and that plus the record's own ``write`` of a full row (one
    CSV line of numbers with all their digits, formatted and flushed)."""
    import mujoco

    from quatgimbal.control.record import RunRecord
    from quatgimbal.sim.backend import SimGimbal

    import numpy as np

    ticks = int(SECONDS * RATE)
    # rows of a real run's kind: numbers with all their digits (0.1 formats faster than 0.1234567891)
    rng = np.random.default_rng(0)
    rows = [(tuple(q), c, m, tuple(q), e) for q, c, m, e in
            zip(rng.normal(size=(64, 4)).tolist(), rng.normal(size=(64, 3)).tolist(), rng.normal(size=(64, 3)),
                rng.uniform(0.0, 0.5, 64).tolist())]
    with SimGimbal(cfg) as gimbal:
        m, d = gimbal.model, gimbal.data
        steps = int(round(1.0 / (RATE * m.opt.timestep)))

        def physics():
            for _ in range(ticks):
                mujoco.mj_step(m, d, steps)

        def physics_and_record():
            record = RunRecord(fresh(folder), tuple(cfg.joint_names), with_truth=True)
            for k in range(ticks):
                mujoco.mj_step(m, d, steps)
                q, cmd, meas, meas_q, error = rows[k % 64]
                record.write(k / RATE, q, cmd, meas, meas_q, error, q, base_q=q, mode="follow")
            record.close({})

        best = []
        for fn in (physics, physics_and_record):
            walls = []
            for _ in range(5):
                t0 = time.perf_counter()
                fn()
                walls.append(time.perf_counter() - t0)
            best.append(min(walls) / ticks * 1e6)
    return best[0], best[1]


def gimbal_floor_per_tick(cfg, folder: Path) -> float:
    """µs per tick of the simulated gimbal alone with the record, best of 5 runs: the calls a
    follow tick makes of ``SimGimbal`` (base motion, wait_until, read, base IMU, command)
    with the commands and base motion of a real follow run replayed from lists, and the
    record's row: all a tick costs that is not the controller's own work."""
    from quatgimbal.control.record import RunRecord
    from quatgimbal.sim.backend import SimGimbal

    from quatgimbal.control.controller import Controller
    from quatgimbal.control.modes import FollowMode

    ticks_seen = []
    motion = sines()
    with SimGimbal(cfg) as gimbal:
        Controller(gimbal, cfg, RATE, base_motion=motion, mode=FollowMode(tau_s=1.0),
                   observers=[ticks_seen.append]).run_for(SECONDS)
    error = 0.0123456789  # a number with all its digits, as a real error is
    plan = [(d.elapsed, motion.at(d.elapsed), d.command.tolist(), d.command_rates.tolist(), tuple(d.target_q.tolist()),
             error) for d in ticks_seen]
    walls = []
    for _ in range(5):
        with SimGimbal(cfg) as gimbal:
            record = RunRecord(fresh(folder), tuple(cfg.joint_names), with_truth=True)
            gimbal.torque(True)
            t0 = time.perf_counter()
            for elapsed, (q_base, w_base), cmd, rates, target_q, error in plan:
                gimbal.set_base_orientation(q_base, w_base)
                gimbal.wait_until(elapsed)
                state = gimbal.read()
                imu = gimbal.base_imu()
                gimbal.command(cmd, rates)
                record.write(elapsed, target_q, cmd, state.positions, target_q, error, state.truth_q, base_q=imu.q,
                             mode="follow")
            walls.append(time.perf_counter() - t0)
            record.close({})
    return min(walls) / len(plan) * 1e6


def bench_bus() -> str:
    from dataclasses import replace

    from bench_bus import EmulatorProcess, bus_limit_hz, periods_ours

    from quatgimbal.control.controller import Controller
    from quatgimbal.control.modes import LookAtMode, RateMode
    from quatgimbal.dynamixel.backend import FEEDBACK_SIZE, DynamixelGimbal

    import os

    baud = 1_000_000
    load = os.getloadavg()[0]
    rows = []
    for fast in (True, False):
        limit = bus_limit_hz(3, FEEDBACK_SIZE, fast, baud)
        emulator = EmulatorProcess(baud, wire_timing=True)
        try:
            cfg = config.load(DXL)
            # a watchdog of 1 s: between two controllers on a busy machine the bus may rest over 100 ms
            cfg = replace(cfg, backend=replace(cfg.backend, baud=baud, fast_read="on" if fast else "off", retries=20,
                                               bus_watchdog_ms=1000))
            gimbal = DynamixelGimbal(cfg, port=emulator.port)
            try:
                periods_ours(gimbal, 50)  # warm-up
                alone = 1.0 / statistics.median([float(periods_ours(gimbal, 400).mean()) for _ in range(3)])
                for label, make in (("rate (base frame, 20°/s yaw)",
                                     lambda: RateMode((math.radians(20.0), 0.0, 0.0), timeout_s=10.0, frame="base")),
                                    ("look_at (base frame)", lambda: LookAtMode([3.0, 1.0, -1.0], frame="base"))):
                    rates = []
                    for _ in range(3):
                        controller = Controller(gimbal, cfg, limit, mode=make())
                        t0 = time.perf_counter()
                        result = controller.run_for(2.0)
                        rates.append(result.ticks / (time.perf_counter() - t0))
                    rate = statistics.median(rates)
                    rows.append((label, "Fast Sync Read" if fast else "Sync Read", limit, rate, alone))
            finally:
                gimbal.close()
        finally:
            emulator.close()
    lines = [f"Machine: {machine()}, load average {load:.1f} at the start. Emulator in its own process with wire "
             f"timing on, 1 Mbps, 3 × XM430; the controller asked for the bus limit; loop rate = ticks / wall time "
             f"over 2 s, median of 3. Backend alone = `command` + `read` back to back (bench_bus's loop), measured "
             f"just before on the same emulator.", "",
             "| mode | read | bus limit | loop rate kept | of the limit | backend alone | controller / backend |",
             "|---|---|---:|---:|---:|---:|---:|"]
    for label, read, limit, rate, alone in rows:
        lines.append(f"| {label} | {read} | {limit:.0f} Hz | {rate:.0f} Hz | {100 * rate / limit:.0f} % | "
                     f"{alone:.0f} Hz | {rate / alone:.2f} |")
    best = max(rate / limit for _, _, limit, rate, _ in rows)
    met = "met" if best >= 0.6 else "not met"
    lines += ["", f"Goal: a live mode keeps >= 60% of the bus limit at 1 Mbps: {met} here (best {100 * best:.0f} %, "
                  f"at load {load:.1f}); the column controller / backend is the controller's own share."]
    return "\n".join(lines)


def main() -> None:
    markdown = ["## Live controller (`quatgimbal.control.controller`)", "", "### Simulator", "", bench_simulator(),
                "", "### Dynamixel bus (emulator)", "", bench_bus()]
    write_section("bench_control", "\n".join(markdown))


if __name__ == "__main__":
    main()
