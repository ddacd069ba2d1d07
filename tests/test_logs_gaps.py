"""Gaps in a log are found and named; a gap beyond --max-gap is an error, or held / cut out
and reported; a replay whose size grows with a bad time span is refused before it allocates.
The CLI cases run in a child process with a 4 GB address-space limit: before these checks,
one bad timestamp asked numpy for 7-8 GiB (or the kernel's OOM killer ended the process)."""

from __future__ import annotations

import json
import math
import os
import resource
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from quatgimbal import quaternion as quat
from quatgimbal.errors import LogFormatError
from quatgimbal.logs import OrientationLog, prepare
from quatgimbal.trajectory import Move, joint_trajectory, min_jerk
from shared_logs import real

ROOT = Path(__file__).resolve().parents[1]
MEMORY_LIMIT = 4 << 30


def bad_timestamp_csv(path: Path) -> Path:
    """200 rows at 10 ms, then one row at t = 1e7 s (line 202)."""
    rows = ["t,qw,qx,qy,qz"]
    for i in range(200):
        half = 0.1 * math.sin(0.05 * i)
        rows.append(f"{0.01 * i:.2f},{math.cos(half):.9f},0,0,{math.sin(half):.9f}")
    rows.append("10000000,1,0,0,0")
    path.write_text("\n".join(rows) + "\n")
    return path


def limit_memory():
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))


def replay_limited(tmp_path, log, *options):
    """``quatgimbal replay`` in a child process under MEMORY_LIMIT; (exit code, stdout, stderr)."""
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    done = subprocess.run([sys.executable, "-m", "quatgimbal.cli", "replay", str(log), "--out", str(tmp_path / "r"),
                           *options], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600,
                          preexec_fn=limit_memory)
    return done.returncode, done.stdout, done.stderr


def test_a_bad_timestamp_is_a_gap_named_by_its_line(tmp_path):
    log = bad_timestamp_csv(tmp_path / "bad.csv")
    code, _, err = replay_limited(tmp_path, log, "--frame", "FLU->ENU")
    assert code == 2 and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert f"{log}: line 202: a gap of 1e+07 s in the log after t = 1.99 s, longer than --max-gap 1 s" in err
    assert "--gaps cut" in err and "--gaps hold" in err
    assert not (tmp_path / "r" / "run.csv").exists()


def test_holding_across_a_huge_gap_is_refused_before_it_allocates(tmp_path):
    log = bad_timestamp_csv(tmp_path / "bad.csv")
    code, _, err = replay_limited(tmp_path, log, "--frame", "FLU->ENU", "--gaps", "hold")
    assert code == 2 and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert "needs 1e+09 samples, more than the bound of 1,000,000" in err and "--offset and --window" in err


def test_a_cut_gap_replays_the_rest_and_is_reported(tmp_path):
    log = bad_timestamp_csv(tmp_path / "bad.csv")
    code, out, err = replay_limited(tmp_path, log, "--frame", "FLU->ENU", "--gaps", "cut")
    assert code == 0, err
    assert "gap at line 202: 1e+07 s after 1.99 s, cut out (longer than --max-gap 1 s)" in out
    report = json.loads((tmp_path / "r" / "summary.json").read_text())["replay"]["prepare"]
    assert report["duration_s"] == pytest.approx(2.0, abs=0.011)
    assert [g["at"] for g in report["long_gaps"]] == ["line 202"] and report["long_gap_policy"] == "cut"


def test_a_corrupted_ulog_timestamp_with_drop_bad_is_one_clear_line(tmp_path):
    """A few bytes of one attitude timestamp corrupted: --drop-bad then drops every later
    sample as "time goes backwards", leaving a gap of 64 days."""
    from pyulog import ULog

    source = real("px4_cubeorange_small.ulg")
    stamps = ULog(str(source), ["vehicle_attitude"]).get_dataset("vehicle_attitude").data["timestamp"]
    good = struct.pack("<Q", int(stamps[len(stamps) * 2 // 3]))
    bad = bytearray(good)
    bad[5] = 0x05  # the timestamp jumps by about 5.5e6 s
    corrupted = tmp_path / "corrupted.ulg"
    corrupted.write_bytes(source.read_bytes().replace(good, bytes(bad)))
    code, _, err = replay_limited(tmp_path, corrupted, "--drop-bad")
    assert code == 2 and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert "'vehicle_attitude' message #" in err and "a gap of 5.49756e+06 s" in err


def log_at(t) -> OrientationLog:
    t = np.asarray(t, float)
    q = quat.from_axis_angle(np.array([0.0, 0.0, 1.0]), 0.1 * np.arange(len(t)))
    return OrientationLog(t=t, q=q, frame="gimbal-base", source="log.csv", format="csv",
                          numbers=np.arange(len(t)) + 2, label="line ")


def test_prepare_names_cuts_and_holds_gaps():
    t = [0.0, 0.1, 0.2, 3.2, 3.3, 9.3, 9.4]
    with pytest.raises(LogFormatError, match=r"^log.csv: line 5: a gap of 3 s in the log after t = 0.2 s "
                                             r"\(and 1 more\), longer than max_gap = 1 s"):
        prepare(log_at(t), rate_hz=10.0)
    cut = prepare(log_at(t), rate_hz=10.0, gaps="cut")
    assert cut.report["duration_s"] == pytest.approx(0.6)  # two gaps of 3 s and 6 s cut to 0.1 s
    assert [g["at"] for g in cut.report["long_gaps"]] == ["line 5", "line 7"]
    np.testing.assert_allclose(quat.angle_between(cut.q[3], log_at(t).q[3]), 0.0, atol=1e-12)
    held = prepare(log_at(t), rate_hz=10.0, gaps="hold")
    assert held.report["duration_s"] == pytest.approx(9.4)
    assert prepare(log_at(t), rate_hz=10.0, max_gap_s=10.0).report["long_gaps"] == []


def test_prepare_refuses_a_plan_beyond_the_bound():
    with pytest.raises(LogFormatError, match=r"needs 1e\+06 samples, more than the bound of 1,000"):
        prepare(log_at([0.0, 1e4]), rate_hz=100.0, max_gap_s=math.inf, gaps="hold", max_samples=1000)


def test_joint_trajectory_refuses_a_plan_beyond_the_bound():
    from quatgimbal import config
    from quatgimbal.kinematics import Chain

    chain = Chain.from_config(config.load(ROOT / "configs" / "sim-3axis.toml"))
    move = Move(quat.identity(), quat.from_axis_angle(np.array([0.0, 0.0, 1.0]), 0.5), min_jerk(1e7))
    with pytest.raises(ValueError, match=r"a trajectory of 1e\+07 s planned at 1000 Hz needs 1e\+10 samples"):
        joint_trajectory(move, chain, 200.0)
