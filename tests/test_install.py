"""quatgimbal installed from a built wheel (not editable) works from any folder: the wheel
carries the configs, trajectories and MuJoCo models (``quatgimbal.shipped``)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: what a source distribution holds; the copy keeps the build out of the checkout
SOURCE = ("pyproject.toml", "setup.py", "MANIFEST.in", "README.md", "src", "configs", "sim")


def run(*command, cwd, env=None, timeout=600) -> subprocess.CompletedProcess:
    # the installed wheel must be what runs: no PYTHONPATH from the caller's shell
    env = {k: v for k, v in (os.environ if env is None else env).items() if k != "PYTHONPATH"}
    done = subprocess.run([str(c) for c in command], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout)
    assert done.returncode == 0, f"{command}: {done.stdout}\n{done.stderr}"
    return done


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Path:
    """A fresh venv holding only the wheel built from this checkout (its dependencies are
    this test environment's, through a .pth: the test needs no network). Returns its bin/."""
    base = tmp_path_factory.mktemp("install")
    source = base / "source"
    source.mkdir()
    for name in SOURCE:
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, source / name, ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
        else:
            shutil.copy2(ROOT / name, source / name)
    run(sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--no-build-isolation", "-w", base / "wheels",
        source, cwd=base)
    (wheel,) = (base / "wheels").glob("quatgimbal-*.whl")
    venv = base / "venv"
    run(sys.executable, "-m", "venv", "--without-pip", venv, cwd=base)
    python = venv / "bin" / "python"
    run(sys.executable, "-m", "pip", "--python", python, "install", "--quiet", "--no-deps", "--no-index", wheel,
        cwd=base)
    site = run(python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])", cwd=base).stdout.strip()
    ours = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    Path(site, "test-dependencies.pth").write_text("\n".join(sorted(ours)) + "\n")
    return venv / "bin"


def test_the_wheel_is_imported_not_the_checkout(installed, tmp_path):
    where = run(installed / "python", "-c", "import quatgimbal, quatgimbal.shipped as s; "
                                            "print(quatgimbal.__file__); print(s.root())", cwd=tmp_path).stdout
    package, root = where.splitlines()
    assert Path(package).is_relative_to(installed.parent) and Path(root).is_relative_to(installed.parent)


def test_demo_runs_from_a_folder_outside_the_checkout(installed, tmp_path):
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    done = run(installed / "quatgimbal", "demo", "--no-video", "--out", "demo", cwd=tmp_path, env=env)
    assert "error RMS" in done.stdout
    assert (tmp_path / "demo" / "run.csv").stat().st_size > 10_000 and (tmp_path / "demo" / "plot.png").exists()


def test_a_copied_config_works_elsewhere(installed, tmp_path):
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    listing = run(installed / "quatgimbal", "configs", cwd=tmp_path).stdout
    assert "sim-3axis" in listing and "demo" in listing and "gimbal3_xm430" in listing
    run(installed / "quatgimbal", "configs", "copy", "sim-pan-tilt", "mine.toml", cwd=tmp_path)
    run(installed / "quatgimbal", "configs", "copy", "euler", "scan.toml", cwd=tmp_path)
    done = run(installed / "quatgimbal", "run", "scan.toml", "--config", "mine.toml", "--out", "r", cwd=tmp_path,
               env=env)
    assert "error RMS" in done.stdout and (tmp_path / "r" / "summary.json").exists()
