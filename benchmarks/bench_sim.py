"""Simulator speed: raw MuJoCo stepping next to SimGimbal's, per shipped sim config.

Rows (median of 7 runs, both models in one process, runs interleaved):

- raw ``mj_step`` on the configured model (the peer), and ``mj_step2`` + ``mj_step1`` (the
  order SimGimbal steps in, so that sensors match the state when it is read);
- ``SimGimbal.wait_until`` per physics step, idle (profiles at rest: bulk C stepping) and
  busy (a profile in motion: the servo set points are updated in Python every step);
- ``read()`` and ``command()`` per call;
- the backend side of a 500 Hz control loop (wait_until 2 ms + read + command, no
  controller) as a real-time factor;
- one rendered frame (payload camera | outside view, 320x240 each), where EGL exists.

- the closed loop on the demo trajectory (``bench_closed_loop_demo``): real-time factor and
  tracking error at 200 and 500 Hz control, tuned vs factory servo settings, and the wall
  time of ``quatgimbal demo``.

Run: ``cd benchmarks && ../.venv/bin/python bench_sim.py`` (writes RESULTS.md, section "sim").
"""

from __future__ import annotations

import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
os.environ.setdefault("MUJOCO_GL", "egl")

from _results import cleared, machine, write_section  # noqa: E402

import quatgimbal.sim  # noqa: E402,F401
from quatgimbal import config  # noqa: E402
from quatgimbal.errors import BackendError  # noqa: E402
from quatgimbal.sim.backend import SimGimbal  # noqa: E402

RUNS = 7
STEPS = 4000
CALLS = 4000
CONFIGS = sorted((Path(__file__).resolve().parents[1] / "configs").glob("sim-*.toml"))


def _per_call(fn, calls: int) -> float:
    start = time.perf_counter()
    fn(calls)
    return (time.perf_counter() - start) / calls


def _raw_step(g: SimGimbal):
    import mujoco

    m, d = g.model, g.data

    def run(n):
        for _ in range(n):
            mujoco.mj_step(m, d)
    return run


def _split_step(g: SimGimbal):
    import mujoco

    m, d = g.model, g.data

    def run(n):
        for _ in range(n):
            mujoco.mj_step2(m, d)
            mujoco.mj_step1(m, d)
    return run


def _idle_wait(g: SimGimbal):
    def run(n):
        g.wait_until(g.now() + n * 0.001)
    return run


def _busy_wait(g: SimGimbal):
    far = np.full(len(g.joint_names), 1.0)

    def run(n):
        for k in range(n // 100):  # a new far goal every 0.1 s keeps the profiles moving
            g.command(far if k % 2 else -far)
            g.wait_until(g.now() + 0.1)
    return run


def _read(g: SimGimbal):
    def run(n):
        for _ in range(n):
            g.read()
    return run


def _command(g: SimGimbal):
    goal = np.full(len(g.joint_names), 0.1)

    def run(n):
        for _ in range(n):
            g.command(goal)
    return run


def _loop_500hz(g: SimGimbal):
    amp = np.radians([40.0, 25.0, 30.0][:len(g.joint_names)])
    omega = np.radians(90.0) / amp

    def run(n):
        t0 = g.now()
        for k in range(n):
            t = t0 + k * 0.002
            g.wait_until(t)
            g.read()
            g.command(amp * np.sin(omega * t))
    return run


CASES = [  # (label, factory, calls per run, physics steps per call)
    ("raw mj_step (peer)", _raw_step, STEPS, 1),
    ("mj_step2 + mj_step1", _split_step, STEPS, 1),
    ("wait_until, idle, per step", _idle_wait, STEPS, 1),
    ("wait_until, profile moving, per step", _busy_wait, STEPS, 1),
    ("read()", _read, CALLS, 0),
    ("command()", _command, CALLS, 0),
    ("500 Hz loop iteration (2 steps + read + command)", _loop_500hz, 1000, 2),
]


def _render_ms(cfg) -> float | None:
    try:
        with SimGimbal(cfg) as g:
            g.render_frame()
            times = []
            for _ in range(RUNS):
                start = time.perf_counter()
                g.render_frame()
                times.append(time.perf_counter() - start)
            return statistics.median(times) * 1e3
    except BackendError:
        return None


def _factory_gains(cfg):
    """``cfg`` with every servo at its factory Position Control settings (the default P
    gain, no feedforward, no profile): what a servo does out of the box."""
    import dataclasses

    from quatgimbal.config import DEFAULT_D_GAIN, DEFAULT_P_GAIN

    joints = tuple(dataclasses.replace(j, servo=dataclasses.replace(
        j.servo, p_gain=DEFAULT_P_GAIN[j.servo.model], d_gain=DEFAULT_D_GAIN[j.servo.model], i_gain=0,
        feedforward_1st_gain=0, feedforward_2nd_gain=0, profile_velocity=0, profile_acceleration=0))
        for j in cfg.joints)
    return dataclasses.replace(cfg, joints=joints)


def _closed_loop(cfg, chain, joint_traj, rate: float, lead: int, out: Path):
    from quatgimbal.control.loop import run

    walls, result = [], None
    for _ in range(3):
        with SimGimbal(cfg) as g:
            t0 = time.perf_counter()
            result = run(joint_traj, g, chain, rate, out=cleared(out), config=cfg)  # the sample one tick ahead
            walls.append(time.perf_counter() - t0)
    return statistics.median(walls), result


def _demo_wall_time(*args) -> float:
    import subprocess

    root = Path(__file__).resolve().parents[1]
    exe = root / ".venv" / "bin" / "quatgimbal"
    walls = []
    for _ in range(3):
        t0 = time.perf_counter()
        subprocess.run([str(exe), "demo", "--out", "/tmp/quatgimbal-bench-demo", "--force", *args], cwd=root, check=True,
                       stdout=subprocess.DEVNULL)
        walls.append(time.perf_counter() - t0)
    return statistics.median(walls)


def bench_closed_loop_demo():
    """The closed loop (tick plan, read, command, forward kinematics, record flushed every
    tick) on the demo trajectory: real-time factor and tracking, tuned vs factory gains."""
    import tempfile

    from quatgimbal.kinematics import Chain
    from quatgimbal.trajectory import joint_trajectory
    from quatgimbal.config import load_trajectory

    root = Path(__file__).resolve().parents[1]
    cfg = config.load(root / "configs/sim-3axis.toml")
    chain = Chain.from_config(cfg)
    traj = load_trajectory(root / "configs/trajectories/demo.toml", chain=chain)
    rows = ["Demo trajectory (`configs/trajectories/demo.toml`) on `sim-3axis`, physics 1 kHz, "
            "median of 3 closed-loop runs each; error over the tracked part (t >= 0).", "",
            "| control | servo settings | command lead | real time × | RMS moving | max | settled | peak joint rate |",
            "|---|---|---:|---:|---:|---:|---:|---:|"]
    with tempfile.TemporaryDirectory() as tmp:
        for rate in (200.0, 500.0):
            joint_traj = joint_trajectory(traj, chain, rate)
            peak = np.degrees(np.abs(joint_traj.rates).max())
            for label, variant in (("tuned (P 4000, FF1, profile)", cfg), ("factory (P 800, no FF)", _factory_gains(cfg))):
                for lead in (1,):  # the controller always commands the next tick's sample
                    wall, r = _closed_loop(variant, chain, joint_traj, rate, lead, Path(tmp) / "run")
                    e = r.error
                    rows.append(f"| {rate:.0f} Hz | {label} | {lead} tick | {r.duration / wall:.0f}× | "
                                f"{e['rms_moving_deg']:.3f}° | {e['max_deg']:.3f}° | {e['final_deg']:.3f}° | "
                                f"{peak:.0f}°/s |")
        for rate in (200.0, 500.0):
            joint_traj = joint_trajectory(traj, chain, rate)
            wall, r = _closed_loop(cfg, chain, joint_traj, rate, 1, None)
            rows.append(f"| {rate:.0f} Hz | tuned, **no record** (what writing run.csv costs) | 1 tick | "
                        f"{r.duration / wall:.0f}× | | | | |")
    rows += ["", "The record is written and flushed to the operating system every tick (a killed run keeps "
             "every tick): on this VM that write system call is about 10 µs of a 500 Hz tick's ~50 µs."]
    rows += ["", f"`quatgimbal demo` from a warm `.venv` (whole process, median of 3): "
             f"{_demo_wall_time():.1f} s with the video, {_demo_wall_time('--no-video'):.1f} s without."]
    return "\n".join(rows)


def main() -> None:
    cfgs = {p.stem: config.load(p) for p in CONFIGS}
    gimbals = {name: {label: SimGimbal(cfg) for label, *_ in CASES} for name, cfg in cfgs.items()}
    samples = {(name, label): [] for name in cfgs for label, *_ in CASES}
    for _ in range(RUNS):
        for label, factory, calls, _steps in CASES:
            for name in cfgs:
                g = gimbals[name][label]
                samples[(name, label)].append(_per_call(factory(g), calls))
    lines = ["## Simulator (`quatgimbal.sim`)", "",
             f"Machine: {machine()}. Median of {RUNS} runs; µs per call; physics step 1 ms.", "",
             "| operation | " + " | ".join(cfgs) + " |", "|---|" + "---:|" * len(cfgs)]
    raw = {name: statistics.median(samples[(name, CASES[0][0])]) for name in cfgs}
    for label, _factory, _calls, steps in CASES:
        cells = []
        for name in cfgs:
            us = statistics.median(samples[(name, label)]) * 1e6
            cell = f"{us:.2f} µs"
            if steps == 1 and label != CASES[0][0]:
                cell += f" ({us / (raw[name] * 1e6):.2f}× raw)"
            if steps == 2:
                cell += f" = {0.002 / (us * 1e-6):.0f}× real time"
            cells.append(cell)
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    renders = {name: _render_ms(cfg) for name, cfg in cfgs.items()}
    lines.append("| one rendered frame (2 views, 320x240 each) | " + " | ".join(
        f"{ms:.1f} ms" if ms is not None else "no EGL" for ms in renders.values()) + " |")
    for per_config in gimbals.values():
        for g in per_config.values():
            g.close()
    lines += ["", "### Closed-loop demo on the simulator", "", bench_closed_loop_demo()]
    write_section("sim", "\n".join(lines))


if __name__ == "__main__":
    main()
