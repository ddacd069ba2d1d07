"""Rerun recordings of runs (``--rerun FILE.rrd``, ``plot RUN_DIR --rerun FILE.rrd``), read back
with Rerun's own reader: the entity paths, one row per recorded tick, and the values."""

import collections
from pathlib import Path

import numpy as np
import pytest

rr = pytest.importorskip("rerun", reason="rerun-sdk is not installed (it is in quatgimbal[viz] and [test])")
from rerun.chunk import RrdReader  # noqa: E402

from quatgimbal import config, quaternion as quat  # noqa: E402
from quatgimbal.cli import main  # noqa: E402
from quatgimbal.cli.paths import project_path  # noqa: E402
from quatgimbal.cli.plot import read_run  # noqa: E402
from quatgimbal.control.record import read_summary  # noqa: E402
from quatgimbal.kinematics import Chain  # noqa: E402
from quatgimbal.sim.model import load_model, payload_orientation, set_joint_angles  # noqa: E402
from quatgimbal.viz import rerun_log as RL  # noqa: E402
from quatgimbal.viz.geometry import GimbalGeometry  # noqa: E402

BODIES = ("base", "yaw_link", "roll_link", "pitch_link", "payload")
JOINTS = ("yaw", "roll", "pitch")
SHORT_MOVE = ["move", "--euler", "25", "-10", "5", "--duration", "0.3", "--rate", "100"]


def read_rrd(path: Path):
    """(rows per temporal entity, static entity paths, chunks) of an .rrd file."""
    rows, static, chunks = collections.Counter(), set(), []
    for chunk in RrdReader(path).stream():
        if chunk.is_static:
            static.add(chunk.entity_path)
        else:
            rows[chunk.entity_path] += chunk.num_rows
            chunks.append(chunk)
    return rows, static, chunks


def column(chunks, entity: str, component: str) -> np.ndarray:
    """One component of ``entity`` as rows, sorted by the ``time`` timeline (s)."""
    times, values = [], []
    for chunk in chunks:
        if chunk.entity_path != entity:
            continue
        batch = chunk.to_record_batch()
        names = batch.schema.names
        times += [t.total_seconds() for t in batch.column(names.index(RL.TIMELINE)).to_pylist()]
        values += [row[0] for row in batch.column(names.index(component)).to_pylist()]
    order = np.argsort(times, kind="stable")
    return np.asarray(times)[order], np.asarray(values, dtype=float)[order]


def expected_entities(live: bool) -> set[str]:
    series = RL.JOINT_SERIES if live else ("command", "measured", "error")
    return ({RL.joint_entity(j, s) for j in JOINTS for s in series}
            | {f"{RL.MODEL}/{b}" for b in BODIES}
            | {RL.ROOT, RL.FRAME_TARGET, RL.FRAME_MEASURED, RL.LOOK_AT, RL.ORIENTATION_ERROR, RL.MODE})


def test_a_run_with_rerun_has_every_entity_with_one_row_per_tick(tmp_path, capsys):
    out, rrd = tmp_path / "run", tmp_path / "move.rrd"
    assert main(SHORT_MOVE + ["--out", str(out), "--rerun", str(rrd)]) == 0
    assert f"rerun: {rrd}" in capsys.readouterr().out
    ticks = read_summary(out)["ticks"]
    assert ticks == len(read_run(out)["t"]) > 30
    rows, static, chunks = read_rrd(rrd)
    assert set(rows) == expected_entities(live=True)
    assert set(rows.values()) == {ticks}
    # the model's geoms are static children of their bodies
    assert {p for p in static if p.startswith(f"{RL.MODEL}/payload/")} >= {f"{RL.MODEL}/payload/camera_body"}
    assert {RL.FRAME_BASE, "/"} <= static


def test_the_recorded_frames_and_series_are_the_records(tmp_path):
    out, rrd = tmp_path / "run", tmp_path / "move.rrd"
    assert main(SHORT_MOVE + ["--out", str(out), "--rerun", str(rrd)]) == 0
    cols = read_run(out)
    _, _, chunks = read_rrd(rrd)
    t, target = column(chunks, RL.FRAME_TARGET, "Transform3D:quaternion")
    np.testing.assert_allclose(t, cols["t"], atol=1e-6)
    # Rerun's quaternions are x, y, z, w: the record's order
    record_target = np.column_stack([cols[f"target_{c}"] for c in ("qx", "qy", "qz", "qw")])
    np.testing.assert_allclose(np.abs(np.sum(target * record_target, axis=1)), 1.0, atol=1e-6)
    _, measured = column(chunks, RL.FRAME_MEASURED, "Transform3D:quaternion")
    record_measured = np.column_stack([cols[f"meas_{c}"] for c in ("qx", "qy", "qz", "qw")])
    np.testing.assert_allclose(np.abs(np.sum(measured * record_measured, axis=1)), 1.0, atol=1e-6)
    _, yaw = column(chunks, RL.joint_entity("yaw", "measured"), "Scalars:scalars")
    np.testing.assert_allclose(yaw, np.degrees(cols["meas_yaw_rad"]), atol=1e-9)
    _, error = column(chunks, RL.ORIENTATION_ERROR, "Scalars:scalars")
    np.testing.assert_allclose(error, cols["error_deg"], atol=1e-9)
    # live, the mode is the controller's, tick by tick
    _, modes = column_text(chunks, RL.MODE)
    assert list(modes) == list(cols["mode"])


def test_plot_rerun_writes_a_recording_of_an_existing_record(tmp_path, capsys):
    out, rrd = tmp_path / "run", tmp_path / "again.rrd"
    assert main(SHORT_MOVE + ["--out", str(out)]) == 0
    assert main(["plot", str(out), "--rerun", str(rrd)]) == 0
    ticks = read_summary(out)["ticks"]
    assert f"rerun: {rrd} ({ticks} ticks" in capsys.readouterr().out
    rows, _, chunks = read_rrd(rrd)
    assert set(rows) == expected_entities(live=False)  # a record has no effort, temperature, status
    assert set(rows.values()) == {ticks}
    _, modes = column_text(chunks, RL.MODE)
    assert list(modes) == list(read_run(out)["mode"]) and modes[-1] == "trajectory"


def column_text(chunks, entity: str):
    texts = []
    for chunk in chunks:
        if chunk.entity_path == entity:
            batch = chunk.to_record_batch()
            texts += [row[0] for row in batch.column(batch.schema.names.index("TextLog:text")).to_pylist()]
    return len(texts), texts


def test_plot_rerun_of_a_folder_without_a_record_says_so(tmp_path, capsys):
    assert main(["plot", str(tmp_path), "--rerun", str(tmp_path / "x.rrd")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("quatgimbal: error: ") and "summary.json" in err and "--config" in err


def test_the_rerun_flags_exclude_each_other(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(SHORT_MOVE + ["--rerun", str(tmp_path / "a.rrd"), "--rerun-serve"])
    assert exc.value.code == 2
    assert "not allowed with" in capsys.readouterr().err


def test_rerun_spawn_without_a_display_refuses_the_run(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    out = tmp_path / "run"
    assert main(SHORT_MOVE + ["--out", str(out), "--rerun-spawn"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--rerun-spawn" in err[0] and "no display" in err[0]
    assert not out.exists()


def test_serve_gives_a_uri_to_connect_to():
    rec, uri = RL.open_stream(serve=True, name="serve test")
    try:
        assert uri.startswith("rerun+http://")
    finally:
        rec.disconnect()


def test_the_model_poses_are_mujocos_payload_orientation():
    cfg = config.load(project_path("configs/sim-3axis.toml"))
    gm = load_model(cfg)
    geometry = GimbalGeometry(gm)
    assert geometry.body_names == BODIES
    assert {g.kind for g in geometry.geoms} == {"box", "cylinder"}
    rng = np.random.default_rng(3)
    angles = rng.uniform(-1.0, 1.0, size=(5, 3))
    trans, rots = geometry.poses(angles)
    data = __import__("mujoco").MjData(gm.model)
    chain = Chain.from_config(cfg)
    for k, a in enumerate(angles):
        set_joint_angles(gm, data, a)
        truth = payload_orientation(gm, data, in_base=True)
        assert abs(abs(float(np.dot(rots[k, -1], truth))) - 1.0) < 1e-9
        assert float(quat.angle_between(rots[k, -1], chain.forward(a))) < 1e-6
    np.testing.assert_allclose(trans[:, -1], 0.0, atol=1e-9)  # the axes meet at the camera


def test_base_mode_replay_logs_the_moving_base_and_the_target_in_its_frame(tmp_path):
    log = Path(__file__).parent / "fixtures" / "logs" / "table_wxyz.csv"
    out, rrd = tmp_path / "base", tmp_path / "base.rrd"
    assert main(["replay", str(log), "--frame", "FLU->ENU", "--mode", "base", "--rate", "100",
                 "--out", str(out), "--rerun", str(rrd)]) == 0
    ticks = read_summary(out)["ticks"]  # the stabilized run
    rows, _, chunks = read_rrd(rrd)
    assert set(rows) == expected_entities(live=True) and set(rows.values()) == {ticks}
    _, base_q = column(chunks, RL.ROOT, "Transform3D:quaternion")
    _, target = column(chunks, RL.FRAME_TARGET, "Transform3D:quaternion")
    cols = read_run(out)
    world_target = np.column_stack([cols[f"target_{c}"] for c in ("qx", "qy", "qz", "qw")])
    assert float(np.max(quat.angle_between(base_q, quat.identity()))) > 0.1  # the base turned
    # the base frame (the simulator's base IMU) carries the target back to the record's world one
    assert float(np.max(quat.angle_between(quat.multiply(base_q, target), world_target))) < 1e-3


def test_live_logging_on_emulated_servos_has_their_temperature_and_status(tmp_path):
    from test_dxl_backend import dxl_config, opened

    from quatgimbal import trajectory as tr
    from quatgimbal.control.loop import run
    from quatgimbal.viz.geometry import geometry_for

    cfg = dxl_config()
    chain = Chain.from_config(cfg)
    q1 = quat.from_euler("ZYX", [10.0, 5.0, 0.0], degrees=True)
    rrd = tmp_path / "dxl.rrd"
    rec, _ = RL.open_stream(file=rrd)
    log = RL.RerunLog(rec, chain, geometry_for(cfg))  # the model of backend.twin_model
    with opened(cfg) as (_, gimbal):
        result = run(tr.Move(quat.identity(), q1, tr.min_jerk(0.2)), gimbal, chain, 50.0,
                     observers=[log.observer_for(gimbal)], settle=0.1)
    log.close()
    rows, _, chunks = read_rrd(rrd)
    series = {RL.joint_entity(j, s) for j in JOINTS for s in RL.JOINT_SERIES}
    assert series | {f"{RL.MODEL}/{b}" for b in BODIES} <= set(rows)
    assert RL.ROOT not in rows  # bare servos know no base attitude
    assert {rows[path] for path in series} == {result.ticks}
    _, temperature = column(chunks, RL.joint_entity("yaw", "temperature"), "Scalars:scalars")
    assert np.all(np.isfinite(temperature)) and np.all((temperature > 0) & (temperature < 80))
    _, statuses = column_text(chunks, RL.joint_entity("pitch", "status"))
    assert set(statuses) == {"ok"}


def test_a_failed_live_stream_is_reported_and_never_stops_the_run():
    import socket

    from quatgimbal.gimbal import JointState

    with socket.socket() as s:  # a port nothing listens on: the viewer is gone
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    rec = rr.RecordingStream(RL.APPLICATION_ID)
    rec.connect_grpc(f"rerun+http://127.0.0.1:{port}/proxy")
    cfg = config.load(project_path("configs/sim-3axis.toml"))
    log = RL.RerunLog(rec, Chain.from_config(cfg))
    state = JointState(t=0.0, positions=np.zeros(3), velocities=np.zeros(3), effort=np.zeros(3),
                       temperature=np.zeros(3), status=("ok",) * 3)
    for i in range(100):
        log.tick(i * 0.01, state, np.zeros(3))
    log.close()  # no exception
    assert log.ticks == 100
    assert log.failure is not None and str(port) in log.failure


@pytest.mark.parametrize("kind, size, component", [
    ("box", [0.01, 0.02, 0.03], "Boxes3D:half_sizes"),
    ("cylinder", [0.01, 0.02, 0.0], "Cylinders3D:lengths"),
    ("capsule", [0.01, 0.02, 0.0], "Capsules3D:lengths"),
    ("sphere", [0.01, 0.0, 0.0], "Ellipsoids3D:half_sizes"),
    ("ellipsoid", [0.01, 0.02, 0.03], "Ellipsoids3D:half_sizes"),
    ("mesh", [0.0, 0.0, 0.0], "Mesh3D:vertex_positions"),
])
def test_every_geom_kind_is_drawn(kind, size, component, tmp_path):
    from quatgimbal.viz.geometry import GeomShape

    tetra = np.array([[0, 0, 0], [0.02, 0, 0], [0, 0.02, 0], [0, 0, 0.02]], float)
    geom = GeomShape(body="payload", name=f"a_{kind}", kind=kind, size=np.array(size), pos=np.zeros(3),
                     quat=quat.identity(), rgba=np.array([0.2, 0.4, 0.6, 1.0]),
                     vertices=tetra if kind == "mesh" else None,
                     faces=np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]], np.uint32) if kind == "mesh" else None)
    rrd = tmp_path / f"{kind}.rrd"
    rec, _ = RL.open_stream(file=rrd)
    rec.log(f"{RL.MODEL}/payload/{geom.name}", RL._shape(rr, geom), static=True)
    rec.disconnect()
    schema = RrdReader(rrd).store().schema()
    assert schema.column_for(f"{RL.MODEL}/payload/{geom.name}", component) is not None


def test_targets_passed_live_are_logged_once(tmp_path):
    from quatgimbal.gimbal import JointState

    cfg = config.load(project_path("configs/sim-3axis.toml"))
    chain = Chain.from_config(cfg)
    rrd = tmp_path / "live.rrd"
    rec, _ = RL.open_stream(file=rrd)
    log = RL.RerunLog(rec, chain)
    for i in range(30):
        angles = np.array([0.01 * i, 0.0, 0.0])
        state = JointState(t=0.01 * i, positions=angles, velocities=np.zeros(3), effort=np.zeros(3),
                           temperature=np.full(3, np.nan), status=("ok",) * 3)
        log.tick(0.01 * i, state, angles, target_q=chain.forward(angles), error_deg=0.0, mode="track")
    log.close()
    assert log.targets_live and log.failure is None
    rows, _, _ = read_rrd(rrd)
    assert rows[RL.FRAME_TARGET] == rows[RL.ORIENTATION_ERROR] == rows[RL.LOOK_AT] == 30
    assert RL.ROOT not in rows and not any(p.startswith(RL.MODEL) for p in rows)  # no geometry, no base


def test_a_recording_opens_with_its_layout(tmp_path):
    rrd = tmp_path / "layout.rrd"
    rec, _ = RL.open_stream(file=rrd)
    RL.RerunLog(rec, Chain.from_config(config.load(project_path("configs/sim-3axis.toml")))).close()
    reader = RrdReader(rrd)
    assert len(reader.recordings()) == 1 and len(reader.blueprints()) == 1
