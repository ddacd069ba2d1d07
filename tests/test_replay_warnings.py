"""A replay that looks wrong says so: Euler angle columns whose implied ranges or rates look
like the other unit (naming --angle-unit), and a log that starts far from level (naming
--mount and --tare full). Warnings go to stderr and summary.json; the replay still runs."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from quatgimbal.cli import main

ROOT = Path(__file__).resolve().parents[1]


def euler_csv(path: Path, amplitudes, offset=(0.0, 0.0, 0.0)) -> Path:
    """3 s at 100 Hz of gentle roll, pitch, yaw sines with these amplitudes (and offsets)."""
    rows = ["t,roll,pitch,yaw"]
    for i in range(300):
        values = [o + a * math.sin(0.01 * (k + 1) * i) for k, (a, o) in enumerate(zip(amplitudes, offset))]
        rows.append(f"{0.01 * i:.2f}," + ",".join(f"{v:.5f}" for v in values))
    path.write_text("\n".join(rows) + "\n")
    return path


def replay(capsys, log, out, *options):
    capsys.readouterr()
    code = main(["replay", str(log), "--frame", "FLU:ENU", "--out", str(out), *options])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    return captured.err, json.loads((out / "summary.json").read_text())


@pytest.mark.parametrize("amplitudes, unit, other", [((10, 5, 30), "rad", "deg"), ((0.2, 0.1, 0.5), "deg", "rad")])
def test_angles_that_look_like_the_other_unit_warn(capsys, tmp_path, amplitudes, unit, other):
    log = euler_csv(tmp_path / "angles.csv", amplitudes)
    err, summary = replay(capsys, log, tmp_path / "wrong", "--angle-unit", unit, "--mode", "base")
    assert err.startswith("quatgimbal: warning: the angle columns, read as ")
    assert f"pass --angle-unit {other}" in err
    assert summary["replay"]["log"]["meta"]["warnings"]
    err, summary = replay(capsys, log, tmp_path / "right", "--angle-unit", other, "--mode", "base")
    assert "--angle-unit" not in err and summary["replay"]["log"]["meta"]["warnings"] == []


def test_a_log_that_starts_far_from_level_names_mount_and_tare(capsys, tmp_path):
    log = euler_csv(tmp_path / "side.csv", (2, 1, 5), offset=(90, 0, 0))  # the IMU on its side
    err, summary = replay(capsys, log, tmp_path / "side", "--angle-unit", "deg", "--mode", "base")
    assert "quatgimbal: warning: the log starts 90° from level" in err
    assert "--mount X Y Z W" in err and "--tare full" in err
    assert summary["replay"]["prepare"]["initial_tilt_deg"] == pytest.approx(90.0, abs=0.5)
    err, _ = replay(capsys, log, tmp_path / "tared", "--angle-unit", "deg", "--mode", "base", "--tare", "full")
    assert "from level" not in err
