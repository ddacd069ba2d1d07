"""Grounded servo models: demo tracking per shipped sim config, and ``quatgimbal identify``
end to end on the emulator (the 3-axis XM430 gimbal's twin: the 2-minute goal).

Rows:

- the demo trajectory (``configs/trajectories/demo.toml``) through ``control.loop.run`` at
  200 Hz on every shipped sim config with its shipped (tuned) gains, and with factory gains
  (P and D of the servo model's defaults, no profile or feedforward): RMS error while moving;
- ``quatgimbal identify`` against ``quatgimbal emulate --config configs/dxl-3axis-xm430.toml``
  (a separate process, the real dynamixel-sdk): wall time of the whole command, and the
  recovered parameters next to the twin's (its defaults).

Run: ``cd benchmarks && ../.venv/bin/python bench_identify.py`` (writes RESULTS.md, section "identify").
"""

from __future__ import annotations

import copy
import os
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
os.environ.setdefault("MUJOCO_GL", "egl")

from _results import machine, write_section  # noqa: E402

from quatgimbal import config  # noqa: E402
from quatgimbal.backends import open_gimbal  # noqa: E402
from quatgimbal.config import load_trajectory  # noqa: E402
from quatgimbal.control.loop import run  # noqa: E402
from quatgimbal.kinematics import Chain  # noqa: E402
from quatgimbal.trajectory import joint_trajectory  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SIM_CONFIGS = sorted((ROOT / "configs").glob("sim-*.toml"))


def _factory(cfg):
    data = copy.deepcopy(cfg.source)
    for joint in data["joints"]:
        spec = config.SERVO_SPECS[joint["servo"]["model"]]
        joint["servo"].update(p_gain=spec.default_p_gain, d_gain=spec.default_d_gain, feedforward_1st_gain=0,
                              profile_velocity=0, profile_acceleration=0)
    return config.parse(data, cfg.path)


def demo_rows() -> list[str]:
    rows = ["| config | servo | shipped gains (P, D, FF1) | RMS moving, shipped | RMS moving, factory gains |",
            "|---|---|---|---:|---:|"]
    for path in SIM_CONFIGS:
        cfg = config.load(path)
        chain = Chain.from_config(cfg)
        jt = joint_trajectory(load_trajectory(ROOT / "configs/trajectories/demo.toml", chain=chain), chain, 200.0)
        figures = []
        for variant in (cfg, _factory(cfg)):
            with tempfile.TemporaryDirectory() as tmp, open_gimbal(variant) as g:
                figures.append(run(jt, g, chain, 200.0, out=Path(tmp) / "run", config=variant).error["rms_moving_deg"])
        s = cfg.joints[0].servo
        rows.append(f"| `{path.name}` | {s.model} @ {s.supply_voltage:g} V | {s.p_gain}, {s.d_gain}, "
                    f"{s.feedforward_1st_gain} | {figures[0]:.3f}° | {figures[1]:.3f}° |")
    return rows


def identify_rows() -> list[str]:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    exe = [sys.executable, "-m", "quatgimbal.cli"]
    with tempfile.TemporaryDirectory() as tmp:
        host = Path(tmp) / "host.toml"
        # a busy shared machine: no bus watchdog, a longer latency timer, more retries
        host.write_text((ROOT / "configs/dxl-3axis-xm430.toml").read_text()
                        .replace('"../sim/', f'"{ROOT}/sim/').replace("bus_watchdog_ms = 100", "bus_watchdog_ms = 0")
                        .replace("latency_timer_ms = 1 ", "latency_timer_ms = 10 ").replace("retries = 3", "retries = 10"))
        log = open(Path(tmp) / "emulate.log", "w+")  # a file, not a pipe nobody drains
        emu = subprocess.Popen(exe + ["emulate", "--config", str(host)], cwd=ROOT, env=env, stdout=log,
                               stderr=subprocess.STDOUT, text=True)
        try:
            for _ in range(120):
                text = (Path(tmp) / "emulate.log").read_text()
                if "port:" in text:
                    break
                time.sleep(0.25)
            port = text.split("port:", 1)[1].split()[0]
            for _ in range(60):  # until the three servos answer
                scan = subprocess.run(exe + ["scan", "--port", port, "--baud", "1000000"], cwd=ROOT, env=env,
                                      capture_output=True, text=True)
                if scan.returncode == 0 and scan.stdout.count("XM430-W350") >= 3:
                    break
                time.sleep(0.5)
            start = time.perf_counter()
            done = subprocess.run(exe + ["identify", "--config", str(host), "--port", port, "--out", f"{tmp}/id"],
                                  cwd=ROOT, env=env, capture_output=True, text=True)
            if done.returncode != 0:
                raise SystemExit(f"identify failed: {done.stderr.strip()}")
            wall = time.perf_counter() - start
        finally:
            emu.terminate()
            emu.wait(10)
            log.close()
        got = tomllib.loads((Path(tmp) / "id/servo-params.toml").read_text())
    cfg = config.load(ROOT / "configs/dxl-3axis-xm430.toml")
    summary = [line.strip() for line in done.stdout.splitlines() if line.startswith("identify:")]
    rows = [f"`quatgimbal identify` of `dxl-3axis-xm430` on its emulated twin (3 joints): **{wall:.0f} s** "
            f"wall time, whole command ({summary[0] if summary else ''}); goal < 120 s.", "",
            "| joint | armature (twin 0.03) | Coulomb (twin 0.0904) | viscous (twin 0.0117) | kp_divisor (twin 128) "
            "| latency | RMS before → after |", "|---|---:|---:|---:|---:|---:|---:|"]
    for joint in cfg.joint_names:
        t = got[joint]
        rows.append(f"| {joint} | {t['armature_kgm2']:.4f} | {t['friction_coulomb_nm']:.4f} | "
                    f"{t['friction_viscous_nms']:.4f} | {t['kp_divisor']:.1f} | {t['fit']['latency_s'] * 1000:.1f} ms | "
                    f"{t['fit']['rms_before_deg']:.3f}° → {t['fit']['rms_after_deg']:.3f}° |")
    return rows


def main() -> None:
    lines = [f"Machine: {machine()}.", "", "### Demo tracking on the grounded servo models (200 Hz, lead 1 tick)", ""]
    lines += demo_rows()
    lines += ["", "### identify on the emulator", ""]
    try:
        lines += identify_rows()
    except SystemExit as exc:  # reported, not hidden: the figure is then missing here
        lines += [f"Not measured in this run: {exc}"]
    write_section("identify", "\n".join(lines))


if __name__ == "__main__":
    main()
