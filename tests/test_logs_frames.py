"""Frame mappings to the gimbal base convention (x forward, y left, z up), by hand cases
and properties."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quatgimbal import quaternion as quat
from quatgimbal.errors import ConfigError
from quatgimbal.logs.frames import frame_map, native_world, parse_frame, product_matrix, to_gimbal_base

X, Y, Z = np.eye(3)


def ned(yaw=0.0, pitch=0.0, roll=0.0):
    """A NED attitude from aerospace Euler angles in degrees."""
    return quat.from_euler("ZYX", [yaw, pitch, roll], degrees=True)


def axis_in_world(q, axis):
    return quat.rotate(q, axis)


def heading_deg(q):
    f = axis_in_world(q, X)
    return math.degrees(math.atan2(f[1], f[0]))


def test_ned_yaw_east_becomes_a_right_turn_about_z_up():
    q = to_gimbal_base(ned(yaw=90), "FRD->NED")
    np.testing.assert_allclose(axis_in_world(q, X), [0, -1, 0], atol=1e-12)  # east = -y in NWU
    np.testing.assert_allclose(quat.to_euler(q, "ZYX", degrees=True), [-90, 0, 0], atol=1e-9)


def test_ned_pitch_up_stays_nose_up_and_right_wing_down_stays_down():
    nose = axis_in_world(to_gimbal_base(ned(pitch=10), "FRD->NED"), X)
    assert nose[2] == pytest.approx(math.sin(math.radians(10)))
    left_wing = axis_in_world(to_gimbal_base(ned(roll=20), "FRD->NED"), Y)
    assert left_wing[2] == pytest.approx(math.sin(math.radians(20)))  # right wing down = left up


def test_level_north_is_identity_and_world_is_nwu():
    fmap = frame_map("FRD->NED")
    assert fmap.target_world == "NWU"
    np.testing.assert_allclose(quat.canonical(fmap.apply(quat.identity())), [0, 0, 0, 1], atol=1e-15)


def test_enu_is_kept_natively_or_rotated_to_nwu_on_request():
    yaw_enu = quat.from_euler("ZYX", [30, 0, 0], degrees=True)  # 30° north of east
    assert native_world("ENU") == "ENU"
    assert heading_deg(to_gimbal_base(yaw_enu, "FLU->ENU")) == pytest.approx(30)
    # in NWU, east is -90°: 30° north of east = -60° from north
    assert heading_deg(to_gimbal_base(yaw_enu, "FLU->ENU", world="NWU")) == pytest.approx(-60)
    # and NED yaw 60° east of north agrees with the ENU source in the common NWU world
    assert heading_deg(to_gimbal_base(ned(yaw=60), "FRD->NED", world="NWU")) == pytest.approx(-60)


def test_phone_frame_forward_is_the_top_edge():
    # identity in RFU->NWU: device x (right) = north, y (top) = west, z = up
    q = to_gimbal_base(quat.identity(), "RFU->NWU")
    np.testing.assert_allclose(axis_in_world(q, X), [0, 1, 0], atol=1e-12)  # forward = top = west
    np.testing.assert_allclose(axis_in_world(q, Z), [0, 0, 1], atol=1e-12)


def test_gimbal_base_frame_is_unchanged_and_mount_is_removed_on_the_right():
    q = quat.normalize(np.array([0.1, -0.2, 0.3, 0.9]))
    np.testing.assert_allclose(to_gimbal_base(q, "gimbal-base"), q)
    upside_down = np.array([1.0, 0.0, 0.0, 0.0])  # sensor mounted 180° about x
    sensor = quat.multiply(q, upside_down)
    np.testing.assert_allclose(quat.canonical(to_gimbal_base(sensor, "gimbal-base", mount=upside_down)),
                               quat.canonical(q), atol=1e-12)


@pytest.mark.parametrize("frame, message", [
    ("FRD", "BODY->WORLD"),
    ("FRX->NED", "three of"),
    ("FLD->NED", "left-handed"),
    ("FRD->NEU", "left-handed"),
    ("FFD->NED", "repeats an axis"),
])
def test_malformed_frames_are_refused(frame, message):
    with pytest.raises(ConfigError, match=message):
        parse_frame(frame)


def test_unknown_frame_cannot_be_mapped_and_target_world_must_be_z_up():
    with pytest.raises(ConfigError, match="declare the log's frame"):
        frame_map("unknown")
    with pytest.raises(ConfigError, match="z-up"):
        frame_map("FRD->NED", world="NED")


quaternions = st.lists(st.floats(-1, 1, allow_nan=False), min_size=4, max_size=4).filter(
    lambda v: sum(x * x for x in v) > 0.01).map(lambda v: quat.normalize(np.array(v)))
frames = st.sampled_from(["FRD->NED", "FLU->ENU", "RFU->NWU", "FLU->NWU", "BRU->SEU"])


@settings(derandomize=True, max_examples=60, deadline=None)
@given(quaternions, frames)
def test_mapping_is_the_axis_permutation_of_the_matrices(q, frame):
    fmap = frame_map(frame, world="NWU")
    mw, mb = quat.to_matrix(fmap.world), quat.to_matrix(fmap.body)
    expected = mw @ quat.to_matrix(q) @ mb.T
    np.testing.assert_allclose(quat.to_matrix(fmap.apply(q)), expected, atol=1e-12)
    # the body rotation sends each body letter's axis to its FLU direction
    body = parse_frame(frame)[0]
    flu = {"F": X, "B": -X, "L": Y, "R": -Y, "U": Z, "D": -Z}
    for k, letter in enumerate(body):
        np.testing.assert_allclose(mb[:, k], flu[letter], atol=1e-12)


@settings(derandomize=True, max_examples=60, deadline=None)
@given(quaternions, quaternions, frames)
def test_mapping_preserves_relative_rotation_angles(p, q, frame):
    a = quat.angle_between(p, q)
    b = quat.angle_between(to_gimbal_base(p, frame), to_gimbal_base(q, frame))
    assert b == pytest.approx(a, abs=1e-9)


@settings(derandomize=True, max_examples=60, deadline=None)
@given(quaternions, quaternions, quaternions)
def test_product_matrix_is_the_two_sided_product(left, q, right):
    np.testing.assert_allclose(q @ product_matrix(left, right).T,
                               quat.multiply(quat.multiply(left, q), right), atol=1e-12)


def test_the_shell_safe_spelling_is_the_same_frame(tmp_path, capsys):
    from quatgimbal.cli import main
    from quatgimbal.logs.frames import canonical_frame

    assert parse_frame("FRD:NED") == parse_frame("FRD->NED") == ("FRD", "NED")
    assert canonical_frame("flu:enu") == "FLU->ENU" and canonical_frame("gimbal-base") == "gimbal-base"
    np.testing.assert_allclose(frame_map("FRD:NED").matrix(), frame_map("FRD->NED").matrix())
    with pytest.raises(ConfigError, match=r"'BODY->WORLD' \(or BODY:WORLD\)"):
        parse_frame("FRD:NED:X")
    log = Path(__file__).parent / "fixtures" / "logs" / "table_euler.tsv"
    assert main(["replay", str(log), "--frame", "FLU:ENU", "--out", str(tmp_path / "r")]) == 0
    assert "frame FLU->ENU -> gimbal base" in capsys.readouterr().out
