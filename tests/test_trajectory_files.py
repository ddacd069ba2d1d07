"""Trajectory files: the shipped examples load; every mistake names the file and key."""

import math
import re
from pathlib import Path

import numpy as np
import pytest

from quatgimbal import config
from quatgimbal import quaternion as Q
from quatgimbal.errors import ConfigError
from quatgimbal.kinematics import Chain
from quatgimbal.trajectory import Move, Sequence, Waypoints
from quatgimbal.config import load_trajectory

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "configs/trajectories").glob("*.toml"))


@pytest.fixture(scope="module")
def chain3():
    return Chain.from_config(config.load(ROOT / "configs/sim-3axis.toml"))


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
def test_examples_load_with_and_without_a_chain(path, chain3):
    for chain in (None, chain3):
        traj = load_trajectory(path, chain=chain)
        assert isinstance(traj, Sequence) and traj.duration > 0 and traj.name
        t = np.linspace(0, traj.duration, 2001)
        q = traj.at(t)[0]
        assert np.max(np.abs(np.linalg.norm(q, axis=1) - 1)) < 1e-12
        assert np.max(np.linalg.norm(np.diff(q, axis=0), axis=1)) < 0.05  # continuous


def test_demo_has_the_showcase_segments(chain3):
    traj = load_trajectory(ROOT / "configs/trajectories/demo.toml", chain=chain3)
    kinds = [type(s) for s in traj.segments]
    assert kinds == [Move, Move, Waypoints]
    assert math.degrees(traj.segments[0].angle) > 120  # the long slerp
    # the look-at points the camera at the point, roll level
    look = traj.segments[1].q1
    forward = Q.rotate(look, np.array([1.0, 0.0, 0.0]))
    assert np.allclose(forward, np.array([2.0, 1.5, 0.6]) / np.linalg.norm([2.0, 1.5, 0.6]), atol=1e-9)
    angles = chain3.inverse(look)
    assert abs(angles[1]) < 1e-9
    # the waypoint pass goes near gimbal lock: roll 80° on the yaw-roll-pitch gimbal
    rolls = np.degrees(chain3.inverse(traj.segments[2].qs, near=np.zeros(3))[:, 1])
    assert 79.0 < rolls.max() < 90.0


def test_pose_forms_agree(tmp_path):
    q = Q.from_euler("ZYX", np.array([30.0, -20.0, 10.0]), degrees=True)
    x, y, z, w = q.tolist()
    text = f"""
[start]
euler_deg = [30, -20, 10]
sequence = "ZYX"
[[moves]]
quat_wxyz = [{w!r}, {-x!r}, {-y!r}, {-z!r}]   # the inverse rotation, scalar first
duration_s = 1.0
[[moves]]
quat_xyzw = [{x!r}, {y!r}, {z!r}, {w!r}]
timing = "trapezoid"
max_rate_dps = 90
max_accel_dps2 = 180
[[moves]]
look_at = [0, 1, 0]
timing = "scurve"
max_rate_dps = 90
max_accel_dps2 = 180
max_jerk_dps3 = 2000
"""
    path = tmp_path / "forms.toml"
    path.write_text(text)
    traj = load_trajectory(path)
    a, b, c = traj.segments
    assert Q.angle_between(a.q0, q) < 1e-12
    assert Q.angle_between(a.q1, Q.conjugate(q)) < 1e-12
    assert Q.angle_between(b.q1, q) < 1e-12
    assert b.timing.kind == "trapezoid" and b.timing.max_rate == pytest.approx(math.radians(90))
    assert c.timing.kind == "scurve"
    assert np.allclose(Q.rotate(c.q1, np.array([1.0, 0.0, 0.0])), [0.0, 1.0, 0.0], atol=1e-12)


def test_waypoint_path_starts_where_the_moves_end(tmp_path):
    path = tmp_path / "chain.toml"
    path.write_text("""
[start]
euler_deg = [0, 0, 0]
sequence = "ZYX"
[[moves]]
euler_deg = [40, 0, 0]
sequence = "ZYX"
duration_s = 1.0
[[waypoints]]
euler_deg = [40, 0, 0]       # the same as the move's end: not repeated
sequence = "ZYX"
t_s = 0
[[waypoints]]
euler_deg = [80, 10, 0]
sequence = "ZYX"
t_s = 2
""")
    traj = load_trajectory(path)
    spline = traj.segments[1]
    assert len(spline.qs) == 2 and spline.duration == 2.0
    assert traj.duration == pytest.approx(3.0)


def write(tmp_path, text, name="bad.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


START = '[start]\neuler_deg = [0, 0, 0]\nsequence = "ZYX"\n'
WP = '[[waypoints]]\neuler_deg = [{a}, 0, 0]\nsequence = "ZYX"\n'


@pytest.mark.parametrize("text, key, message", [
    (START + '[[moves]]\neuler_deg = [10, 0]\nsequence = "ZYX"\nduration_s = 1\n',
     "moves[0].euler_deg", "list of 3 numbers"),
    (START + '[[moves]]\neuler_deg = [10, 0, 0]\nsequence = "ZQX"\nduration_s = 1\n',
     "moves[0].sequence", "ZQX"),
    (START + '[[moves]]\neuler_deg = [10, 0, 0]\nduration_s = 1\n', "moves[0].sequence", "missing"),
    (START + '[[moves]]\nquat_xyzw = [0, 0, 0, 2]\nduration_s = 1\n', "moves[0].quat_xyzw", "unit"),
    (START + '[[moves]]\nlook_at = [0, 0, 0]\nduration_s = 1\n', "moves[0].look_at", "nonzero"),
    (START + '[[moves]]\nlook_at = [1, 0, 0]\nquat_xyzw = [0, 0, 0, 1]\nduration_s = 1\n',
     "moves[0]", "exactly one of"),
    (START + '[[moves]]\nlook_at = [1, 0, 0]\ntiming = "cubic"\nduration_s = 1\n', "moves[0].timing", "cubic"),
    (START + '[[moves]]\nlook_at = [1, 0, 0]\ntiming = "scurve"\nmax_rate_dps = 10\nmax_accel_dps2 = 10\n',
     "moves[0].max_jerk_dps3", "needs"),
    (START + '[[moves]]\nlook_at = [1, 0, 0]\ntiming = "trapezoid"\nmax_rate_dps = 10\n'
     'max_accel_dps2 = 10\nduration_s = 2\n', "moves[0].duration_s", "does not use"),
    (START + '[[moves]]\nlook_at = [1, 0, 0]\nduration_s = -1\n', "moves[0].duration_s", "positive"),
    (START + '[[moves]]\nlook_at = [1, 0, 0]\nduration_s = 1\nspeed = 3\n', "moves[0]", "unknown key 'speed'"),
    ('[[moves]]\nlook_at = [1, 0, 0]\nduration_s = 1\n', "moves[0]", "start pose"),
    (START + "[path]\nmax_rate_dps = 10\nmax_accel_dps2 = 10\n" + WP.format(a=10) + WP.format(a=20)
     + 'euler_deg = [1, 2, 3]\n', "", "not valid TOML"),
    (START + WP.format(a=10) + "t_s = 1\n" + WP.format(a=20) + "t_s = 1\n", "waypoints[1].t_s", "increase"),
    (START + WP.format(a=10) + "t_s = 1\n" + WP.format(a=20), "waypoints[1].t_s", "every waypoint"),
    (WP.format(a=10) + "t_s = 1\n" + WP.format(a=20) + "t_s = 2\n", "waypoints[0].t_s", "t_s = 0"),
    (START + WP.format(a=10) + WP.format(a=20), "path.max_rate_dps", "needs max_rate_dps"),
    (START + "[path]\nmode = \"zigzag\"\n" + WP.format(a=10), "path.mode", "zigzag"),
    (START + "[path]\nmax_rate_dps = 10\nmax_accel_dps2 = 10\nmax_jerk_dps3 = 100\n" + WP.format(a=10),
     "path.max_jerk_dps3", "stop"),
    (START + "[path]\nmax_rate_dps = 10\n" + WP.format(a=10) + "t_s = 1\n", "path.max_rate_dps", "t_s"),
    (WP.format(a=10), "waypoints", "at least two"),
    (START, "(top level)", "no segments"),
    ('nmae = "typo"\n' + START + WP.format(a=10) + "t_s = 1\n", "(top level)", "unknown key 'nmae'"),
])
def test_bad_files_name_the_file_and_key(tmp_path, text, key, message):
    path = write(tmp_path, text)
    pattern = re.escape(str(path)) + r".*" + re.escape(key) + r".*" + message
    with pytest.raises(ConfigError, match=pattern):
        load_trajectory(path)


def test_missing_file_and_unreachable_look_at(tmp_path, chain3):
    with pytest.raises(ConfigError, match="no such trajectory file"):
        load_trajectory(tmp_path / "nope.toml")
    pan_tilt = Chain.from_config(config.load(ROOT / "configs/sim-pan-tilt.toml"))
    path = write(tmp_path, '[start]\nlook_at = [-1, 0, 0]\n' + WP.format(a=10) + "t_s = 1\n", "back.toml")
    with pytest.raises(ConfigError, match=re.escape(str(path)) + r".*start\.look_at.*cannot point"):
        load_trajectory(path, chain=pan_tilt)  # straight back needs pan 180°, the limit is 175°


def test_a_run_beyond_the_limits_names_the_file_the_waypoints_and_what_they_ask_for(tmp_path, capsys):
    from quatgimbal.cli import main

    text = (ROOT / "configs" / "trajectories" / "euler.toml").read_text()
    path = tmp_path / "wide.toml"
    path.write_text(text.replace("euler_deg = [90, -30, 10]", "euler_deg = [190, -30, 10]"))
    assert main(["run", str(path), "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"quatgimbal: error: {path}: between waypoints[1] (euler_deg = [45, -15, 0]) at 1.5 s and "
                          f"waypoints[2] (euler_deg = [190, -30, 10]) at 3 s: ")
    assert "joint 'yaw' needs 175.66° but its limits are [-175.00°, 175.00°]" in err
    assert "policy=" not in err and "limits_deg in the config" in err


def test_an_unreachable_waypoint_fails_at_its_table(tmp_path):
    from quatgimbal.kinematics import Chain

    chain = Chain.from_config(config.load(ROOT / "configs" / "sim-3axis.toml"))
    path = tmp_path / "t.toml"
    path.write_text('[[waypoints]]\nquat_xyzw = [0, 0, 0, 1]\n[[waypoints]]\neuler_deg = [178, 0, 0]\n'
                    'sequence = "ZYX"\n[path]\nmax_rate_dps = 90\nmax_accel_dps2 = 360\n')
    with pytest.raises(ConfigError, match=r"t.toml: waypoints\[1\]\.euler_deg: euler_deg = \[178, 0, 0\] is out of "
                                          r"reach: .*joint 'yaw' needs 178"):
        config.load_trajectory(path, chain=chain)
