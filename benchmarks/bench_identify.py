"""Grounded servo models: demo tracking per shipped sim config, and ``quatgimbal identify``
end to end on the emulator (the 3-axis XM430 gimbal's twin: the 2-minute goal).

Rows:

- the demo trajectory (``configs/trajectories/demo.toml``) through ``control.loop.run`` at
  200 Hz on every shipped sim config with its shipped (tuned) gains, and with factory gains
  (P and D of the servo model's defaults, no profile or feedforward): RMS error while moving;
- ``quatgimbal identify`` against ``quatgimbal emulate --config configs/dxl-3axis-xm430.toml``
  (a separate process, the real dynamixel-sdk; both with a busy machine's bus settings):
  wall time of the whole command (goal: under 2 minutes), and the recovered parameters next
  to the twin's (its defaults).

Run: ``cd benchmarks && ../.venv/bin/python bench_identify.py`` (writes RESULTS.md, section "identify").
"""

from __future__ import annotations

import copy
import os
import subprocess
import sys
import tempfile
import threading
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


#: The emulator and the host on a busy shared machine: a longer latency timer, more retries
#: and no bus watchdog (as the emulator identify test runs them).
BUSY_MACHINE = (("latency_timer_ms = 1 ", "latency_timer_ms = 10 "), ("retries = 3 ", "retries = 10 "),
                ("bus_watchdog_ms = 100 ", "bus_watchdog_ms = 0 "))


def _host_config(folder: Path) -> Path:
    """``configs/dxl-3axis-xm430.toml`` in ``folder`` with the BUSY_MACHINE bus settings."""
    text = (ROOT / "configs/dxl-3axis-xm430.toml").read_text().replace('"../sim/', f'"{ROOT}/sim/')
    for old, new in BUSY_MACHINE:
        if old not in text:
            raise SystemExit(f"configs/dxl-3axis-xm430.toml: no {old.strip()!r} to relax for a busy machine")
        text = text.replace(old, new)
    path = folder / "dxl-3axis-xm430.toml"
    path.write_text(text)
    return path


def _start_emulator(config_path: Path, log_path: Path) -> tuple[subprocess.Popen, str]:
    """``quatgimbal emulate --config`` in its own process (as tests/test_end_to_end.py starts
    it: the port from its first line); its output goes on to ``log_path``."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    log = open(log_path, "w")
    proc = subprocess.Popen([sys.executable, "-m", "quatgimbal.cli", "emulate", "--config", str(config_path)],
                            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    line = proc.stdout.readline()
    if not line.startswith("port: "):
        proc.kill()
        raise SystemExit(f"the emulator did not start: {line!r} {proc.stdout.read()[:2000]}")
    log.write(line)

    def drain():  # the rest to the log file: a pipe nobody reads could fill and block the emulator
        with log:
            for text in proc.stdout:
                log.write(text)
                log.flush()

    threading.Thread(target=drain, daemon=True).start()
    return proc, line.split(":", 1)[1].strip()


def _wait_for_servos(port: str, n: int, model: str, timeout: float = 60.0) -> None:
    """Until ``n`` servos of ``model`` answer a scan at 1 Mbit/s (the twin may start late)."""
    deadline = time.monotonic() + timeout
    while True:
        scan = subprocess.run([sys.executable, "-m", "quatgimbal.cli", "scan", "--port", port, "--baud", "1000000"],
                              cwd=ROOT, capture_output=True, text=True)
        if scan.returncode == 0 and scan.stdout.count(model) >= n:
            return
        if time.monotonic() > deadline:
            raise SystemExit(f"the emulated servos did not answer a scan within {timeout:.0f} s: "
                             f"{(scan.stdout + scan.stderr).strip()[-500:]}")
        time.sleep(0.5)


def _stop(proc: subprocess.Popen) -> None:
    proc.terminate()
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(5)


def identify_rows() -> list[str]:
    cfg = config.load(ROOT / "configs/dxl-3axis-xm430.toml")
    model = cfg.joints[0].servo.model
    spec = config.SERVO_SPECS[model]
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        host = _host_config(Path(tmp))
        emu, port = _start_emulator(host, Path(tmp) / "emulate.log")
        try:
            _wait_for_servos(port, len(cfg.joints), model)
            start = time.perf_counter()
            done = subprocess.run([sys.executable, "-m", "quatgimbal.cli", "identify", "--config", str(host),
                                   "--port", port, "--out", f"{tmp}/id"], cwd=ROOT, capture_output=True, text=True)
            wall = time.perf_counter() - start
        finally:
            _stop(emu)
        if done.returncode != 0:
            emulator_log = (Path(tmp) / "emulate.log").read_text().strip()[-1000:]
            raise SystemExit(f"identify failed: {done.stderr.strip()[-1000:]} (emulator: {emulator_log})")
        got = tomllib.loads((Path(tmp) / "id/servo-params.toml").read_text())
    summary = next((line.strip() for line in done.stdout.splitlines() if line.startswith("identify:")), "")
    goal = "met" if wall < 120.0 else "NOT met"
    rows = [f"`quatgimbal identify` of `dxl-3axis-xm430` on its emulated twin (3 joints, the twin at the "
            f"{model} defaults, load average {load:.1f} at the start): **{wall:.0f} s** wall time, whole "
            f"command ({summary}); goal < 120 s: {goal}.", "",
            f"| joint | armature (twin {spec.armature:g}) | Coulomb (twin {spec.frictionloss:.4g}) | viscous "
            f"(twin {spec.viscous_friction:.4g}) | kp_divisor (twin {cfg.joints[0].servo.kp_divisor:g}) "
            f"| latency | RMS before → after |", "|---|---:|---:|---:|---:|---:|---:|"]
    for joint in cfg.joint_names:
        t = got[joint]
        rows.append(f"| {joint} | {t['armature_kgm2']:.4f} | {t['friction_coulomb_nm']:.4f} | "
                    f"{t['friction_viscous_nms']:.4f} | {t['kp_divisor']:.1f} | {t['fit']['latency_s'] * 1000:.1f} ms | "
                    f"{t['fit']['rms_before_deg']:.3f}° → {t['fit']['rms_after_deg']:.3f}° |")
    total = spec.back_emf_damping + spec.viscous_friction
    off = max(abs(got[j]["friction_viscous_nms"] - spec.viscous_friction) for j in cfg.joint_names)
    rows += ["", f"The {model}'s back-EMF damping ({spec.back_emf_damping:.3f} N·m·s/rad) is "
             f"{spec.back_emf_damping / spec.viscous_friction:.0f}× its viscous friction: the fit pins the total "
             f"damping, and the viscous error here ({off:.4f} N·m·s/rad at most) is {100 * off / total:.1f} % of it."]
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
