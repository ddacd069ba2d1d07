"""Trajectory sampling speed: quatgimbal.trajectory vs scipy's Slerp and RotationSpline.

Side by side on the same input, median of 7 runs:
* 1e6 samples of a move (linear timing, so the path and timing equal scipy's Slerp);
* 1e6 samples of a 20-waypoint spline (end="chord", the same spline as RotationSpline);
* one ``at(t)`` call with a scalar t.
quatgimbal returns orientation, angular velocity and acceleration in one call; for the
spline scipy needs three calls for the same. Agreement is checked on the same samples.

Run: ``cd benchmarks && ../.venv/bin/python bench_trajectory.py``.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _results import machine, write_section  # noqa: E402
from scipy.spatial.transform import Rotation, RotationSpline, Slerp  # noqa: E402

from quatgimbal import config  # noqa: E402
from quatgimbal import quaternion as Q  # noqa: E402
from quatgimbal.kinematics import Chain  # noqa: E402
from quatgimbal.trajectory import Move, Waypoints, joint_trajectory, linear, scurve  # noqa: E402
from quatgimbal.config import load_trajectory  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
N = 1_000_000
RUNS = 7


def median_time(fn, runs=RUNS, number=1) -> float:
    """Median over ``runs`` of the time of one call (s), each run averaging ``number`` calls."""
    samples = []
    for _ in range(runs):
        start = time.perf_counter()
        for _ in range(number):
            fn()
        samples.append((time.perf_counter() - start) / number)
    return statistics.median(samples)


def fmt(seconds: float) -> str:
    if seconds >= 1e-3:
        return f"{seconds * 1e3:.1f} ms"
    return f"{seconds * 1e6:.2f} µs"


def main() -> None:
    rng = np.random.default_rng(0)
    q0, q1 = Q.normalize(rng.normal(size=(2, 4)))
    move = Move(q0, q1, linear(4.0))
    slerp = Slerp([0.0, 4.0], Rotation.from_quat(np.stack([q0, q1])))
    t_move = np.linspace(0.0, 4.0, N)

    qs = Q.from_euler("ZYX", np.cumsum(rng.uniform(-40, 40, (20, 3)), axis=0), degrees=True)
    times = np.concatenate(([0.0], np.cumsum(rng.uniform(0.5, 1.5, 19))))
    spline = Waypoints(qs, times, end="chord")
    rspline = RotationSpline(times, Rotation.from_quat(qs))
    t_spline = np.linspace(0.0, times[-1], N)

    # agreement on the same samples
    move_err = float(np.max(Q.angle_between(move.at(t_move)[0], slerp(t_move).as_quat())))
    q, w, a = spline.at(t_spline)
    ref_q = rspline(t_spline).as_quat()
    spline_err = float(np.max(Q.angle_between(q, ref_q)))
    rate_err = float(np.max(np.abs(w - Q.rotate(ref_q, rspline(t_spline, 1)))))

    rows = []
    ours = median_time(lambda: move.at(t_move))
    theirs = median_time(lambda: slerp(t_move))
    rows.append(("move, 1e6 samples (q, ω, α vs q)", ours, "scipy Slerp", theirs))
    ours = median_time(lambda: spline.at(t_spline))
    theirs = median_time(lambda: (rspline(t_spline), rspline(t_spline, 1), rspline(t_spline, 2)))
    rows.append(("20-waypoint spline, 1e6 samples (q, ω, α)", ours, "scipy RotationSpline ×3", theirs))
    ours = median_time(lambda: move.at(1.234), number=20000)
    theirs = median_time(lambda: slerp(1.234), number=2000)
    rows.append(("move, one `at(t)`", ours, "scipy Slerp", theirs))
    ours = median_time(lambda: spline.at(7.89), number=20000)
    theirs = median_time(lambda: (rspline(7.89), rspline(7.89, 1), rspline(7.89, 2)), number=1000)
    rows.append(("spline, one `at(t)`", ours, "scipy RotationSpline ×3", theirs))
    jerk_move = Move(q0, q1, scurve(1.5, 6.0, 60.0))
    ours = median_time(lambda: jerk_move.at(0.777), number=20000)
    rows.append(("s-curve move, one `at(t)`", ours, "", None))

    chain = Chain.from_config(config.load(ROOT / "configs/sim-3axis.toml"))
    demo = load_trajectory(ROOT / "configs/trajectories/demo.toml", chain=chain)
    plan = median_time(lambda: joint_trajectory(demo, chain, 200.0), runs=3)
    rows.append((f"joint_trajectory of demo.toml ({demo.duration:.1f} s, 200 Hz)", plan, "", None))

    lines = [
        "## bench_trajectory",
        "",
        f"Machine: {machine()}. Median of {RUNS} runs.",
        "",
        "| case | quatgimbal | peer | peer time | speed-up |",
        "|---|---:|---|---:|---:|",
    ]
    for name, ours, peer, theirs in rows:
        ratio = f"{theirs / ours:.1f}×" if theirs else ""
        lines.append(f"| {name} | {fmt(ours)} | {peer} | {fmt(theirs) if theirs else ''} | {ratio} |")
    lines += [
        "",
        f"Agreement: move vs Slerp max angle {move_err:.1e} rad; spline vs RotationSpline max angle "
        f"{spline_err:.1e} rad, max |Δω| {rate_err:.1e} rad/s (scipy's body-frame rates rotated to the "
        f"base frame).",
    ]
    write_section("bench_trajectory", "\n".join(lines))


if __name__ == "__main__":
    main()
