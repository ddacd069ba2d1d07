"""Gimbal config files: every shipped one loads; every mistake names the file and key path."""

import math
import os
import re
import tomllib
from pathlib import Path

import pytest

from quatgimbal import config
from quatgimbal.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = sorted((ROOT / "configs").glob("*.toml"))
DXL3 = ROOT / "configs/dxl-3axis-xm430.toml"


def test_the_shipped_configs_are_all_here():
    assert {p.stem for p in CONFIGS} >= {"sim-3axis", "sim-pan-tilt", "dxl-3axis-xm430", "dxl-pan-tilt-xl430"}


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.stem)
def test_shipped_config_loads(path, tmp_path):
    data = tomllib.loads(path.read_text())
    backend = data["backend"]
    if backend["kind"] == "sim" and not (path.parent / backend["model"]).is_file():
        # the MJCF scene is written separately; check everything else with a stand-in
        stand_in = tmp_path / "scene.xml"
        stand_in.write_text("<mujoco/>\n")
        backend["model"] = str(stand_in)
        cfg = config.parse(data, path)
    else:
        cfg = config.load(path)
    assert cfg.name == path.stem
    assert len(cfg.joints) in (2, 3)
    for joint in cfg.joints:
        assert math.isclose(math.hypot(*joint.axis), 1.0)
        lo, hi = joint.limits
        assert -2 * math.pi <= lo < hi <= 2 * math.pi  # radians, not degrees
        assert 0 < joint.max_rate < 20 and 0 < joint.max_accel < 200
    assert cfg.backend.kind in ("sim", "dynamixel")
    if cfg.backend.kind == "sim":
        assert cfg.backend.model.is_file()


def test_units_are_converted_to_radians():
    cfg = config.load(DXL3)
    raw = tomllib.loads(DXL3.read_text())
    for joint, table in zip(cfg.joints, raw["joints"]):
        assert joint.name == table["name"] and joint.axis == tuple(map(float, table["axis"]))
        assert joint.limits == pytest.approx(tuple(math.radians(x) for x in table["limits_deg"]))
        assert joint.max_rate == pytest.approx(math.radians(table["max_rate_dps"]))
        assert joint.max_accel == pytest.approx(math.radians(table["max_accel_dps2"]))
        assert joint.servo.id == table["servo"]["id"]  # register units stay as written
        assert joint.servo.p_gain == table["servo"].get("p_gain", config.DEFAULT_P_GAIN[joint.servo.model])
    assert cfg.safety.approach_rate == pytest.approx(math.radians(raw["safety"]["approach_rate_dps"]))
    assert cfg.payload.mass == pytest.approx(raw["payload"]["mass_kg"])


def edited(tmp_path, old: str, new: str, source: Path = DXL3, count: int = 1) -> Path:
    """A copy of ``source`` with the ``count``-th occurrence of ``old`` replaced by ``new``."""
    text = source.read_text()
    starts = [m.start() for m in re.finditer(re.escape(old), text)]
    assert len(starts) >= count, f"{old!r} not in {source.name}"
    at = starts[count - 1]
    path = tmp_path / "broken.toml"
    path.write_text(text[:at] + new + text[at + len(old):])
    return path


def assert_config_error(path: Path, key: str, expect: str):
    with pytest.raises(ConfigError) as info:
        config.load(path)
    message = str(info.value)
    assert message.startswith(f"{path}: {key}: "), message
    assert re.search(expect, message), message


def test_missing_key(tmp_path):
    path = edited(tmp_path, "max_rate_dps = 180\n", "", count=2)
    assert_config_error(path, "joints[1].max_rate_dps", "missing required key")


def test_unknown_key(tmp_path):
    path = edited(tmp_path, 'name = "roll"', 'name = "roll"\nspeed = 3')
    assert_config_error(path, "joints[1]", r"unknown key 'speed' \(known keys here: .*max_rate_dps")


def test_wrong_type(tmp_path):
    path = edited(tmp_path, "limits_deg = [-95, 95]", 'limits_deg = "95"')
    assert_config_error(path, "joints[1].limits_deg", "expected a list, got str '95'")


def test_non_unit_axis(tmp_path):
    path = edited(tmp_path, "axis = [1, 0, 0]", "axis = [2, 0, 0]")
    assert_config_error(path, "joints[1].axis", r"expected a unit vector .* norm 2; normalize it")


def test_parallel_axes(tmp_path):
    path = edited(tmp_path, "axis = [1, 0, 0]", "axis = [0, 0, -1]")
    assert_config_error(path, "joints[1].axis", r"parallel to joints\[0\]\.axis")


def test_min_above_max(tmp_path):
    path = edited(tmp_path, "limits_deg = [-95, 95]", "limits_deg = [95, -95]")
    assert_config_error(path, "joints[1].limits_deg", r"min < max, got \[95.0, -95.0\]")


def test_duplicate_servo_id(tmp_path):
    path = edited(tmp_path, "id = 3", "id = 1")
    assert_config_error(path, "joints[2].servo.id", r"duplicate servo ID 1 \(also joints\[0\]\.servo\.id\)")


def test_bad_enum_value(tmp_path):
    path = edited(tmp_path, 'on_exit = "hold"', 'on_exit = "explode"')
    assert_config_error(path, "safety.on_exit", r"expected one of 'hold', 'torque_off', got 'explode'")


def test_bad_servo_model(tmp_path):
    path = edited(tmp_path, 'model = "XM430-W350"', 'model = "AX-12"', count=3)
    assert_config_error(path, "joints[2].servo.model", "expected one of 'XM430-W350'")


def test_bad_toml(tmp_path):
    path = edited(tmp_path, "retries = 3", "retries = = 3")
    with pytest.raises(ConfigError, match=rf"^{re.escape(str(path))}: not valid TOML: .*line \d+"):
        config.load(path)


def test_missing_file(tmp_path):
    path = tmp_path / "nowhere.toml"
    with pytest.raises(ConfigError, match=rf"^{re.escape(str(path))}: no such config file"):
        config.load(path)


def test_missing_sim_model_names_the_resolved_path(tmp_path):
    path = edited(tmp_path, 'model = "gimbal3_xm430"', 'model = "missing.xml"',
                  source=ROOT / "configs/sim-3axis.toml")
    assert_config_error(path, "backend.model", re.escape(str(tmp_path / "missing.xml")) + " does not exist")


def test_a_model_is_a_shipped_name_or_a_path_relative_to_the_config(tmp_path):
    scene = ROOT / "sim" / "gimbal3_xm430" / "scene.xml"
    shipped = config.load(ROOT / "configs/sim-3axis.toml")  # names its model: a copy anywhere works
    assert shipped.backend.model == scene.resolve()
    copied = tmp_path / "elsewhere" / "mine.toml"
    copied.parent.mkdir()
    copied.write_text((ROOT / "configs/dxl-3axis-xm430.toml").read_text())
    assert config.load(copied).backend.twin_model == scene.resolve()
    relative = edited(tmp_path, 'model = "gimbal3_xm430"', f'model = "{os.path.relpath(scene, tmp_path)}"',
                      source=ROOT / "configs/sim-3axis.toml")
    assert config.load(relative).backend.model == scene.resolve()
    unknown = edited(tmp_path, 'model = "gimbal3_xm430"', 'model = "gimbal9"', source=ROOT / "configs/sim-3axis.toml")
    from quatgimbal import shipped

    listed = re.escape(", ".join(shipped.models()))
    assert {"gimbal3_xm430", "pan_tilt_xl430", "pan_tilt_xl330"} <= set(shipped.models())
    assert_config_error(unknown, "backend.model", rf"no shipped model 'gimbal9' \(shipped: {listed}\)")


def test_pan_tilt_forward_axis_along_the_tilt_axis(tmp_path):
    path = edited(tmp_path, "forward = [1, 0, 0]", "forward = [0, 1, 0]", source=ROOT / "configs/dxl-pan-tilt-xl430.toml")
    assert_config_error(path, "payload.forward", r"parallel to joints\[1\]\.axis \[0\.0, 1\.0, 0\.0\]")
    # the same forward axis is fine once the payload rotation turns it off the tilt axis
    path = edited(tmp_path, "forward = [1, 0, 0]", "rotation_xyzw = [0.7071067811865476, 0, 0, 0.7071067811865476]\n"
                  "forward = [0, 1, 0]", source=ROOT / "configs/dxl-pan-tilt-xl430.toml")
    assert config.load(path).payload.forward == (0.0, 1.0, 0.0)


# ----------------------------------------------------------------------------- servo plant keys


def test_servo_plant_defaults_come_from_the_spec():
    cfg = config.load(DXL3)
    spec = config.SERVO_SPECS["XM430-W350"]
    servo = cfg.joints[0].servo
    assert (servo.supply_voltage, servo.armature_kgm2, servo.friction_coulomb_nm, servo.friction_viscous_nms,
            servo.friction_stribeck_nm, servo.kp_divisor) == (spec.voltage, spec.armature, spec.frictionloss,
                                                              spec.viscous_friction, 0.0, 128.0)
    assert servo.params is None


def test_servo_plant_keys_and_supply_voltage(tmp_path):
    path = edited(tmp_path, 'model = "XM430-W350"', 'model = "XM430-W350"\nsupply_voltage = 6.0\n'
                  'armature_kgm2 = 0.05\nfriction_coulomb_nm = 0.2\nkp_divisor = 256')
    servo = config.load(path).joints[0].servo
    assert (servo.armature_kgm2, servo.friction_coulomb_nm, servo.kp_divisor) == (0.05, 0.2, 256.0)
    # no motor constants for the XM430: stall torque and no-load speed scale with V
    assert servo.spec.stall_torque == pytest.approx(4.1 / 2)
    assert servo.spec.back_emf_damping == pytest.approx(config.SERVO_SPECS["XM430-W350"].back_emf_damping)


def test_xl330_defaults_are_the_published_fit():
    spec = config.SERVO_SPECS["XL330-M288"]
    at5 = spec.at_voltage(5.0)
    assert at5.stall_torque == pytest.approx(0.3867 * 5.0 / 4.017)  # kt·V/R
    assert at5.no_load_speed == pytest.approx(5.0 / 0.3867)  # V/kt
    assert at5.back_emf_damping == pytest.approx(0.3867 ** 2 / 4.017)  # kt²/R
    assert spec.default_kp_divisor == 256.0


def test_servo_params_file_is_included_per_joint(tmp_path):
    (tmp_path / "servo-params.toml").write_text(
        '[roll]\narmature_kgm2 = 0.07\nfriction_viscous_nms = 0.02\n[roll.fit]\nrms_after_deg = 0.1\n')
    path = edited(tmp_path, 'name = "roll"', 'name = "roll"')
    path.write_text(path.read_text().replace('model = "XM430-W350"\nid = 2',
                                             'model = "XM430-W350"\nid = 2\nparams = "servo-params.toml"'))
    cfg = config.load(path)
    roll = cfg.joints[1].servo
    assert (roll.armature_kgm2, roll.friction_viscous_nms) == (0.07, 0.02)
    assert roll.params == (tmp_path / "servo-params.toml").resolve()
    assert cfg.joints[0].servo.armature_kgm2 == config.SERVO_SPECS["XM430-W350"].armature


def test_servo_params_errors(tmp_path):
    path = edited(tmp_path, 'model = "XM430-W350"', 'model = "XM430-W350"\nparams = "nope.toml"')
    with pytest.raises(ConfigError, match="nope.toml: no such servo parameter file"):
        config.load(path)
    (tmp_path / "p.toml").write_text('[pitch]\narmature_kgm2 = 0.07\n')
    path = edited(tmp_path, 'model = "XM430-W350"', 'model = "XM430-W350"\nparams = "p.toml"')
    with pytest.raises(ConfigError, match=r"p.toml: no table \[yaw\] for joint 'yaw'"):
        config.load(path)
    (tmp_path / "p.toml").write_text('[yaw]\narmature_kgm2 = 0.07\n')
    path = edited(tmp_path, 'model = "XM430-W350"', 'model = "XM430-W350"\nparams = "p.toml"\narmature_kgm2 = 0.1')
    assert_config_error(path, "joints[0].servo.armature_kgm2", r"0.1 here but 0.07 in .*p.toml \[yaw\]")
    path = edited(tmp_path, 'model = "XM430-W350"', 'model = "XM430-W350"\nparams = "p.toml"\narmature_kgm2 = 0.07')
    assert config.load(path).joints[0].servo.armature_kgm2 == 0.07  # the same value twice is fine
    (tmp_path / "p.toml").write_text('[yaw]\nfriction_coulomb_nm = -1\n')
    path = edited(tmp_path, 'model = "XM430-W350"', 'model = "XM430-W350"\nparams = "p.toml"')
    with pytest.raises(ConfigError, match=r"p.toml: yaw.friction_coulomb_nm: expected a number >= 0"):
        config.load(path)
