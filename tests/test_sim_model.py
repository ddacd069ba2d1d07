"""The MuJoCo gimbal models: config applied at load time, kinematics, stability."""

import copy
import math
from pathlib import Path

import numpy as np
import pytest

import quatgimbal.sim  # noqa: F401  (first: picks MUJOCO_GL=egl without a display, before mujoco loads)
import mujoco  # noqa: E402
from quatgimbal import config
from quatgimbal import quaternion as quat
from quatgimbal.errors import ConfigError
from quatgimbal.kinematics import Chain
from quatgimbal.servo import ServoSettings, servo_gains
from quatgimbal.sim.model import (
    BASE_JOINTS, PAYLOAD_CAMERA, load_model, payload_orientation, set_joint_angles, xyzw_from_mujoco)

CONFIGS = sorted((Path(__file__).parents[1] / "configs").glob("sim-*.toml"))


def _variant(path: Path, edit) -> config.GimbalConfig:
    """A shipped config with its TOML data edited (same file location for the model path)."""
    cfg = config.load(path)
    data = copy.deepcopy(cfg.source)
    edit(data)
    return config.parse(data, cfg.path)


def _tilted_3axis(data):
    # unusual but valid: a tilted middle axis and a rotated camera mount
    s = math.sqrt(0.5)
    data["joints"][1]["axis"] = [s, 0.0, s]
    data["payload"]["rotation_xyzw"] = [0.0, 0.0, math.sin(0.3), math.cos(0.3)]
    data["payload"]["forward"] = [0.0, 1.0, 0.0]


def _random_angles(cfg, rng, n):
    lo = np.array([j.limits[0] for j in cfg.joints])
    hi = np.array([j.limits[1] for j in cfg.joints])
    return lo + (hi - lo) * rng.random((n, len(cfg.joints)))


CASES = [pytest.param(lambda p=p: config.load(p), id=p.stem) for p in CONFIGS] + [
    pytest.param(lambda: _variant(CONFIGS[0], _tilted_3axis), id="sim-3axis-tilted-axis-rotated-payload")]


def test_both_shipped_sim_configs_are_covered():
    assert {p.stem for p in CONFIGS} >= {"sim-3axis", "sim-pan-tilt"}


@pytest.mark.parametrize("make_cfg", CASES)
def test_framequat_equals_forward_kinematics(make_cfg):
    cfg = make_cfg()
    gm = load_model(cfg)
    data = mujoco.MjData(gm.model)
    chain = Chain.from_config(cfg)
    rng = np.random.default_rng(7)
    for angles in _random_angles(cfg, rng, 200):
        set_joint_angles(gm, data, angles)
        q_sim = payload_orientation(gm, data)
        q_kin = chain.forward(angles)
        assert min(np.abs(q_sim - q_kin).max(), np.abs(q_sim + q_kin).max()) < 1e-9, angles
        assert quat.angle_between(payload_orientation(gm, data, in_base=True), q_kin) < 1e-9


@pytest.mark.parametrize("make_cfg", CASES)
def test_payload_camera_looks_along_the_forward_axis(make_cfg):
    cfg = make_cfg()
    gm = load_model(cfg)
    data = mujoco.MjData(gm.model)
    chain = Chain.from_config(cfg)
    cam = mujoco.mj_name2id(gm.model, mujoco.mjtObj.mjOBJ_CAMERA, PAYLOAD_CAMERA)
    for angles in _random_angles(cfg, np.random.default_rng(3), 20):
        set_joint_angles(gm, data, angles)
        view = -data.cam_xmat[cam].reshape(3, 3)[:, 2]  # a MuJoCo camera looks along its −z
        expected = quat.rotate(chain.forward(angles), np.array(cfg.payload.forward))
        np.testing.assert_allclose(view, expected, atol=1e-12)


@pytest.mark.parametrize("path", CONFIGS, ids=[p.stem for p in CONFIGS])
def test_config_values_are_written_into_the_model(path):
    cfg = _variant(path, lambda d: d["payload"].update(imbalance_mm=[3.0, -2.0, 5.0], mass_kg=0.5))
    gm = load_model(cfg)
    m = gm.model
    for jc, j in zip(cfg.joints, gm.joints):
        spec = jc.servo.spec  # at the config's supply voltage
        gains = servo_gains(spec, ServoSettings.from_config(jc.servo))
        np.testing.assert_array_equal(m.jnt_axis[j.joint_id], jc.axis)
        np.testing.assert_array_equal(m.jnt_range[j.joint_id], jc.limits)
        assert m.actuator_gainprm[j.actuator_id, 0] == gains.kp == -m.actuator_biasprm[j.actuator_id, 1]
        assert -m.actuator_biasprm[j.actuator_id, 2] == gains.kd
        np.testing.assert_allclose(m.actuator_forcerange[j.actuator_id], (-spec.stall_torque, spec.stall_torque))
        assert m.dof_damping[j.dof_adr] == pytest.approx(spec.back_emf_damping + spec.viscous_friction)
        assert m.dof_armature[j.dof_adr] == spec.armature == jc.servo.armature_kgm2
        assert m.dof_frictionloss[j.dof_adr] == spec.frictionloss == jc.servo.friction_coulomb_nm
        if jc.servo.model == "XL330-M288":  # the published M1 motor: stall kt·V/R, back-EMF kt²/R
            assert m.actuator_forcerange[j.actuator_id, 1] == pytest.approx(0.3867 * 5.0 / 4.017)
            assert m.dof_damping[j.dof_adr] == pytest.approx(0.3867 ** 2 / 4.017 + 0.003662)
    np.testing.assert_allclose(m.body_ipos[gm.payload_body], [0.003, -0.002, 0.005])
    assert m.body_mass[gm.payload_body] == 0.5
    assert m.opt.timestep == cfg.backend.timestep


def test_config_joint_names_must_match_the_model():
    def rename(data):
        data["joints"][0]["name"] = "azimuth"
    with pytest.raises(ConfigError, match="no joint named 'azimuth'.*yaw, roll, pitch"):
        load_model(_variant(CONFIGS[0], rename))


def test_a_config_for_another_model_is_refused():
    pan_tilt = config.load(Path(CONFIGS[0]).with_name("sim-pan-tilt.toml"))
    three_axis = config.load(Path(CONFIGS[0]).with_name("sim-3axis.toml"))
    data = copy.deepcopy(pan_tilt.source)
    data["backend"]["model"] = three_axis.source["backend"]["model"]
    with pytest.raises(ConfigError, match="no joint named 'pan'"):
        load_model(config.parse(data, pan_tilt.path))


def test_wxyz_helper_reorders():
    np.testing.assert_array_equal(xyzw_from_mujoco([0.5, 0.1, 0.2, 0.3]), [0.1, 0.2, 0.3, 0.5])


@pytest.mark.parametrize("path", CONFIGS, ids=[p.stem for p in CONFIGS])
def test_random_commands_raise_no_mujoco_warning(path):
    from quatgimbal.sim.backend import SimGimbal

    cfg = config.load(path)
    rng = np.random.default_rng(11)
    with SimGimbal(cfg) as gimbal:
        t = 0.0
        for i in range(40):  # 4 s: random goals anywhere in range, some base shaking
            gimbal.command(_random_angles(cfg, rng, 1)[0])
            if i % 4 == 0:
                gimbal.set_base_orientation(quat.from_rotvec(rng.normal(0, 0.3, 3)), omega=rng.normal(0, 1.0, 3))
            if i == 20:
                gimbal.torque(False)
            if i == 25:
                gimbal.torque(True)
            t += 0.1
            gimbal.wait_until(t)
        data = gimbal.data
        warnings = {mujoco.mjtWarning(i).name: data.warning[i].number for i in range(len(data.warning))}
        assert all(n == 0 for n in warnings.values()), warnings
        assert np.all(np.isfinite(data.qpos))
        assert set(BASE_JOINTS) <= {gimbal.model.joint(i).name for i in range(gimbal.model.njnt)}
