"""What a Rerun recording costs a run: the demo trajectory on the simulated 3-axis gimbal
(200 Hz control, with its record) without and with ``--rerun FILE.rrd``'s live logging
(``RerunLog.observer_for``, rows sent in columns every ``FLUSH_PERIOD_S`` of gimbal time), and writing
the same recording from the finished record (``plot RUN_DIR --rerun``).

Median of 5 runs, interleaved; µs of wall time per control tick, the .rrd's size.

Run: ``cd benchmarks && ../.venv/bin/python bench_rerun.py`` (writes RESULTS.md, section "rerun").
"""

from __future__ import annotations

import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
os.environ.setdefault("MUJOCO_GL", "egl")

from _results import machine, write_section  # noqa: E402

from quatgimbal import config  # noqa: E402
from quatgimbal.cli.plot import read_run  # noqa: E402
from quatgimbal.config import load_trajectory  # noqa: E402
from quatgimbal.control.loop import run  # noqa: E402
from quatgimbal.kinematics import Chain  # noqa: E402
from quatgimbal.sim.backend import SimGimbal  # noqa: E402
from quatgimbal.viz.geometry import geometry_for  # noqa: E402
from quatgimbal.viz.rerun_log import FLUSH_PERIOD_S, RerunLog, open_stream  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RUNS = 5
RATE_HZ = 200.0


def one_run(cfg, chain, trajectory, folder: Path, rrd: Path | None) -> tuple[float, int]:
    """Wall seconds of one run (with the recording's close), and its ticks."""
    start = time.perf_counter()
    log = None
    observers = []
    with SimGimbal(cfg) as gimbal:
        if rrd is not None:
            rec, _ = open_stream(file=rrd)
            log = RerunLog(rec, chain, geometry_for(cfg))
            observers = [log.observer_for(gimbal)]
        result = run(trajectory, gimbal, chain, RATE_HZ, out=folder, config=cfg, observers=observers)
    if log is not None:
        log.log_record_targets(read_run(folder))
        log.close()
    return time.perf_counter() - start, result.ticks


def from_record(cfg, chain, folder: Path, rrd: Path) -> float:
    start = time.perf_counter()
    rec, _ = open_stream(file=rrd)
    log = RerunLog(rec, chain, geometry_for(cfg))
    log.log_record(read_run(folder))
    log.close()
    return time.perf_counter() - start


def main() -> None:
    cfg = config.load(ROOT / "configs" / "sim-3axis.toml")
    chain = Chain.from_config(cfg)
    trajectory = load_trajectory(ROOT / "configs" / "trajectories" / "demo.toml", chain=chain)
    plain, live, offline = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        one_run(cfg, chain, trajectory, tmp / "warm", tmp / "warm.rrd")  # imports, first chunks
        for i in range(RUNS):
            seconds, ticks = one_run(cfg, chain, trajectory, tmp / f"plain{i}", None)
            plain.append(seconds / ticks)
            seconds, ticks = one_run(cfg, chain, trajectory, tmp / f"live{i}", tmp / f"live{i}.rrd")
            live.append(seconds / ticks)
            offline.append(from_record(cfg, chain, tmp / f"plain{i}", tmp / f"offline{i}.rrd") / ticks)
        size = (tmp / "live0.rrd").stat().st_size
    us = {name: statistics.median(v) * 1e6 for name, v in (("plain", plain), ("live", live), ("offline", offline))}
    lines = ["## Rerun recordings (`quatgimbal.viz.rerun_log`)", "",
             f"Machine: {machine()}. Demo trajectory, sim-3axis, {RATE_HZ:.0f} Hz control with its record, "
             f"{ticks} ticks; median of {RUNS} runs; rows sent every {FLUSH_PERIOD_S:g} s of gimbal time.", "",
             "| run | µs per tick | real-time factor |", "|---|---:|---:|",
             f"| without Rerun | {us['plain']:.0f} | {1e6 / RATE_HZ / us['plain']:.0f}× |",
             f"| with `--rerun FILE.rrd` (live logging) | {us['live']:.0f} | {1e6 / RATE_HZ / us['live']:.0f}× |",
             f"| the recording from the finished record (`plot --rerun`) | {us['offline']:.0f} | |", "",
             f"Live logging adds {us['live'] - us['plain']:.0f} µs a tick "
             f"({(us['live'] - us['plain']) / (1e6 / RATE_HZ) * 100:.1f} % of a {1e3 / RATE_HZ:.0f} ms tick on "
             f"real servos); the .rrd holds {size / 1e6:.2f} MB ({size / ticks / 1e3:.2f} kB a tick)."]
    write_section("rerun", "\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
