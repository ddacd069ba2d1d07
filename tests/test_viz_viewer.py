"""``--viewer``: refused with one clear line where no display exists or the config drives real
servos; the target frame it draws, on a real MuJoCo scene."""

import mujoco
import numpy as np
import pytest

from quatgimbal import config, quaternion as quat
from quatgimbal.cli import main
from quatgimbal.cli.paths import project_path
from quatgimbal.sim.model import load_model
from quatgimbal.viz.viewer import draw_frame

SHORT_MOVE = ["move", "--euler", "10", "0", "0", "--duration", "0.2", "--rate", "100"]


@pytest.fixture
def no_display(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)


@pytest.mark.parametrize("argv", [SHORT_MOVE, ["demo", "--no-video"],
                                  ["run", "configs/trajectories/euler.toml"]])
def test_viewer_without_a_display_is_one_line_and_no_run(argv, tmp_path, capsys, no_display):
    out = tmp_path / "run"
    assert main(argv + ["--out", str(out), "--viewer"]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("quatgimbal: error: --viewer: no display here")
    assert not (out / "run.csv").exists()


def test_viewer_on_real_servos_is_refused(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(SHORT_MOVE + ["--config", "configs/dxl-3axis-xm430.toml", "--out", str(out), "--viewer"])
    assert code == 2
    err = capsys.readouterr().err
    assert "--viewer shows the MuJoCo simulation" in err and "--rerun-spawn" in err
    assert not out.exists()


def test_the_target_frame_is_three_arrows_along_the_frames_axes():
    gm = load_model(config.load(project_path("configs/sim-3axis.toml")))
    scene = mujoco.MjvScene(gm.model, maxgeom=10)
    rotation = quat.to_matrix(quat.from_euler("ZYX", [0.4, -0.3, 0.2]))
    origin = np.array([0.1, -0.2, 1.0])
    assert draw_frame(scene, origin, rotation, length=0.1) == 3
    for axis in range(3):
        geom = scene.geoms[axis]
        assert geom.type == mujoco.mjtGeom.mjGEOM_ARROW
        np.testing.assert_allclose(geom.pos, origin, atol=1e-6)
        # a connector's z axis runs from its start to its end
        np.testing.assert_allclose(geom.mat.reshape(3, 3)[:, 2], rotation[:, axis], atol=1e-5)
        assert geom.size[2] == pytest.approx(0.1, rel=1e-5)


def test_draw_frame_refuses_a_full_scene():
    gm = load_model(config.load(project_path("configs/sim-3axis.toml")))
    with pytest.raises(ValueError, match="holds 2 geoms"):
        draw_frame(mujoco.MjvScene(gm.model, maxgeom=2), np.zeros(3), np.eye(3))


def test_a_viewer_run_is_paced_to_real_time(tmp_path, capsys):
    from quatgimbal.viz.viewer import has_display

    if not has_display():
        pytest.skip("no display here (DISPLAY / WAYLAND_DISPLAY unset): MuJoCo's viewer cannot open")
    out = tmp_path / "run"
    code = main(SHORT_MOVE + ["--out", str(out), "--viewer"])
    captured = capsys.readouterr()
    if code == 2 and "cannot open the MuJoCo viewer" in captured.err:
        pytest.skip(f"a display is set but the viewer cannot open on it: {captured.err.strip()}")
    assert code == 0, captured.err
    from quatgimbal.control.record import read_summary

    summary = read_summary(out)
    # paced: never faster than the gimbal's clock (a slow machine only makes it slower)
    assert summary["wall_time_s"] >= summary["ticks"] / 100.0 * 0.9
