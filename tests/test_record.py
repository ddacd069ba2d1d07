"""The run record: header, a row per tick flushed as it goes, summary on close."""

import json
import math

import numpy as np
import pytest

from quatgimbal.errors import LogFormatError
from quatgimbal.cli.plot import read_run
from quatgimbal.control.record import RunRecord, columns


def test_columns_follow_the_documented_order():
    cols = columns(("yaw", "pitch"), with_truth=True)
    assert cols[:5] == ["t", "target_qx", "target_qy", "target_qz", "target_qw"]
    assert cols[5:9] == ["cmd_yaw_rad", "cmd_pitch_rad", "meas_yaw_rad", "meas_pitch_rad"]
    assert cols[9:14] == ["meas_qx", "meas_qy", "meas_qz", "meas_qw", "error_deg"]
    assert cols[14:18] == ["truth_qx", "truth_qy", "truth_qz", "truth_qw"]
    assert cols[18:] == ["base_qx", "base_qy", "base_qz", "base_qw", "mode"]
    assert "truth_qx" not in columns(("yaw",), with_truth=False)
    assert columns(("yaw",), with_truth=False, with_source_t=True)[-1] == "source_t"


def test_the_mode_column_is_text_and_reads_back(tmp_path):
    rec = RunRecord(tmp_path / "r", ("a",), with_truth=False, with_source_t=True)
    q = (0.0, 0.0, 0.0, 1.0)
    rec.write(0.0, q, (0.1,), (0.1,), q, 0.5, base_q=(0.0, 0.0, 0.6, 0.8), mode="follow", source_t=12.5)
    rec.write(0.01, q, (0.1,), (0.1,), q, 0.5, mode="lock", source_t=12.51)
    rec.close({"stopped_by": "end"})
    cols = read_run(tmp_path / "r")
    assert list(cols["mode"]) == ["follow", "lock"]
    assert cols["base_qz"][0] == 0.6 and cols["base_qw"][1] == 1.0
    np.testing.assert_allclose(cols["source_t"], [12.5, 12.51])


def test_every_row_is_on_disk_before_close(tmp_path):
    rec = RunRecord(tmp_path / "r", ("a", "b"), with_truth=False)
    q = (0.0, 0.0, 0.0, 1.0)
    for k in range(3):
        rec.write(0.01 * k, q, (0.1, 0.2), (0.1, 0.2), q, 0.5)
    # Read while the record is still open: a killed process leaves exactly this.
    lines = (tmp_path / "r" / "run.csv").read_text().splitlines()
    assert len(lines) == 4
    assert lines[2].split(",")[0] == "0.01"
    rec.close({"stopped_by": "end"})
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert summary["ticks_recorded"] == 3
    assert summary["error"]["rms_deg"] == pytest.approx(0.5)
    assert summary["stopped_by"] == "end"


def test_error_statistics_skip_the_approach(tmp_path):
    rec = RunRecord(tmp_path, ("a",), with_truth=False)
    q = (0.0, 0.0, 0.0, 1.0)
    rec.write(-0.1, q, (0,), (0,), q, 9.0)          # approach: not counted
    rec.write(0.0, q, (0,), (0,), q, 3.0, moving=True)
    rec.write(0.1, q, (0,), (0,), q, 4.0, moving=False)
    stats = rec.stats.as_dict()
    rec.close({})
    assert stats["max_deg"] == 4.0 and stats["final_deg"] == 4.0
    assert stats["rms_moving_deg"] == pytest.approx(3.0)
    assert stats["rms_deg"] == pytest.approx(math.sqrt(12.5))
    cols = read_run(tmp_path)
    np.testing.assert_allclose(cols["t"], [-0.1, 0.0, 0.1])


def test_read_run_names_a_folder_without_a_record(tmp_path):
    with pytest.raises(LogFormatError, match="no run.csv"):
        read_run(tmp_path)
