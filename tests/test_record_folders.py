"""Runs never clobber each other: default record folders are unique (created exclusively), a
folder being written is locked, and --out refuses a folder holding a record unless --force."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from quatgimbal.cli import main
from quatgimbal.control.record import RunRecord, prepare_folder, unique_folder
from quatgimbal.errors import RecordError

ROOT = Path(__file__).resolve().parents[1]
Q = (0.0, 0.0, 0.0, 1.0)


def test_a_folder_being_written_is_locked_and_an_old_record_is_never_overwritten(tmp_path):
    first = RunRecord(tmp_path / "r", ("a",), with_truth=False)
    first.write(0.0, Q, (0.0,), (0.0,), Q, 0.0)
    with pytest.raises(RecordError, match=r"r: another run is writing its record in this folder now"):
        RunRecord(tmp_path / "r", ("a",), with_truth=False)
    with pytest.raises(RecordError, match="another run is writing"):
        prepare_folder(tmp_path / "r", force=True)  # not even --force removes a live record
    first.close({})
    with pytest.raises(RecordError, match=r"holds the record of an earlier run \(run.csv\); pass --force"):
        RunRecord(tmp_path / "r", ("a",), with_truth=False)
    assert len((tmp_path / "r" / "run.csv").read_text().splitlines()) == 2  # untouched


def test_force_removes_the_old_record_plot_and_video(tmp_path):
    folder = tmp_path / "r"
    folder.mkdir()
    for name in ("run.csv", "summary.json", "plot.png", "video.mp4", "notes.txt"):
        (folder / name).write_text("old")
    with pytest.raises(RecordError, match=r"\(run.csv, summary.json, plot.png, video.mp4\); pass --force"):
        prepare_folder(folder)
    prepare_folder(folder, force=True)
    assert sorted(p.name for p in folder.iterdir()) == ["notes.txt"]


def test_unique_folders_are_created_exclusively(tmp_path):
    folders = [unique_folder(tmp_path / "runs", "move-20260101-000000") for _ in range(3)]
    assert [f.name for f in folders] == ["move-20260101-000000", "move-20260101-000000-2", "move-20260101-000000-3"]
    assert all(f.is_dir() for f in folders)


def test_two_moves_in_a_row_keep_both_records(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    for _ in range(2):
        assert main(["move", "--euler", "5", "0", "0"]) == 0
    runs = sorted((tmp_path / "runs").iterdir())
    assert len(runs) == 2 and all((r / "summary.json").exists() for r in runs)
    out = tmp_path / "runs" / "mine"
    assert main(["move", "--euler", "5", "0", "0", "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["move", "--euler", "5", "0", "0", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"quatgimbal: error: {out}: holds the record of an earlier run") and "--force" in err
    (out / "plot.png").write_text("an old plot")
    assert main(["move", "--euler", "5", "0", "0", "--out", str(out), "--force"]) == 0
    assert not (out / "plot.png").exists()


def test_two_runs_in_parallel_on_one_folder_one_refused(tmp_path):
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    out = tmp_path / "shared"
    command = [sys.executable, "-m", "quatgimbal.cli", "run", "demo", "--realtime", "--out", str(out)]
    procs = [subprocess.Popen(command, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True) for _ in range(2)]
    results = [(p.wait(timeout=600), p.stderr.read()) for p in procs]
    codes = sorted(code for code, _ in results)
    assert codes == [0, 2], results
    (refused,) = [err for code, err in results if code == 2]
    assert refused.count("\n") == 1 and f"{out}:" in refused and "Traceback" not in refused
    rows = (out / "run.csv").read_text().splitlines()
    assert len({len(r.split(",")) for r in rows}) == 1  # one writer: no interleaved rows


def test_a_base_replay_run_twice_with_force_replaces_both_its_records(tmp_path, capsys):
    """replay --mode base writes two records (the stabilized run in --out, the unstabilized
    one in --out/unstabilized): a second run is refused for both, and --force replaces both."""
    log = ROOT / "tests" / "fixtures" / "logs" / "table_wxyz.csv"
    argv = ["replay", str(log), "--frame", "FLU->ENU", "--mode", "base", "--config", "sim-pan-tilt",
            "--out", str(tmp_path / "base")]
    assert main(argv) == 0
    first = (tmp_path / "base" / "unstabilized" / "run.csv").stat().st_mtime_ns
    capsys.readouterr()
    assert main(argv) == 2 and "pass --force" in capsys.readouterr().err
    assert main([*argv, "--force"]) == 0, capsys.readouterr().err
    assert (tmp_path / "base" / "unstabilized" / "run.csv").stat().st_mtime_ns != first
    assert (tmp_path / "base" / "summary.json").exists()
