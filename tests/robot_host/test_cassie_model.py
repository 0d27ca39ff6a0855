"""The Cassie model: the published model's figures, the index names, standing on the ground."""

from __future__ import annotations

import json
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from robot_host import cassie_constants as cc
from robot_host import cassie_model as cm

REFERENCE = json.loads((Path(__file__).parent / "fixtures" / "cassie_reference.json").read_text())
MM = 1e-3


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return cm.build_cassie_spec().compile()


def _forward(model, qpos) -> mujoco.MjData:
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_forward(model, data)
    return data


def _composite_inertia(model, data) -> tuple[np.ndarray, np.ndarray]:
    """COM and the whole robot's inertia tensor about it (world frame)."""
    com = data.subtree_com[1].copy()
    inertia = np.zeros((3, 3))
    for b in range(1, model.nbody):
        rot = data.ximat[b].reshape(3, 3)
        r = data.xipos[b] - com
        inertia += rot @ np.diag(model.body_inertia[b]) @ rot.T
        inertia += model.body_mass[b] * (r @ r * np.eye(3) - np.outer(r, r))
    return com, inertia


def test_sizes_and_mass_match_the_reference(model):
    assert (model.nq, model.nv, model.nu, model.neq) == (35, 32, 10, 4)
    assert (model.nq, model.nv, model.nu, model.neq) == (
        REFERENCE["nq"], REFERENCE["nv"], REFERENCE["nu"], REFERENCE["neq"])
    assert model.body_mass.sum() == pytest.approx(REFERENCE["total_mass_kg"], abs=1e-9)
    assert cm.total_mass_kg() == pytest.approx(33.312, abs=1e-9)
    np.testing.assert_allclose(model.actuator_gear[:, 0], REFERENCE["actuator_gear"])
    np.testing.assert_allclose(model.actuator_ctrlrange, REFERENCE["actuator_ctrlrange"])
    assert model.opt.timestep == 0.0005


@pytest.mark.parametrize("config", sorted(REFERENCE["configs"]))
def test_poses_inertia_and_dynamics_match_the_reference(model, config):
    ref = REFERENCE["configs"][config]
    data = _forward(model, ref["qpos"])
    for body, figures in ref["bodies"].items():
        b = model.body(body).id
        assert np.abs(data.xpos[b] - figures["xpos"]).max() < MM, body
        assert np.abs(data.xipos[b] - figures["xipos"]).max() < MM, body
        dq = min(np.abs(data.xquat[b] - figures["xquat"]).max(),
                 np.abs(data.xquat[b] + figures["xquat"]).max())
        assert dq < 1e-6, body
    com, inertia = _composite_inertia(model, data)
    assert np.abs(com - ref["com"]).max() < MM
    np.testing.assert_allclose(inertia, ref["inertia_about_com"], atol=1e-6)
    mass_matrix = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, mass_matrix)
    np.testing.assert_allclose(np.diag(mass_matrix), ref["mass_matrix_diag"], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(data.qfrc_passive, ref["qfrc_passive"], atol=1e-6)


def test_feet_and_pelvis_positions_cover_every_config():
    for ref in REFERENCE["configs"].values():
        assert {cc.PELVIS_BODY, cc.leg_body("left", "foot"), cc.leg_body("right", "foot")} <= set(
            ref["bodies"])


def test_home_pose_closes_the_rods(model):
    data = _forward(model, cm.HOME_QPOS)
    residual = np.abs(data.efc_pos[data.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY]).max()
    assert residual == pytest.approx(REFERENCE["configs"]["home"]["connect_residual_m"], abs=1e-9)
    assert residual < 2 * MM


def test_right_leg_is_the_mirror_of_the_left(model):
    data = _forward(model, cm.HOME_QPOS)   # the published home pose is left/right symmetric
    for link in cc.LEG_LINKS:
        left = data.xpos[model.body(cc.leg_body("left", link)).id]
        right = data.xpos[model.body(cc.leg_body("right", link)).id]
        assert np.abs(left * (1, -1, 1) - right).max() < MM, link


def test_constants_name_the_model(model):
    assert model.njnt == 1 + 2 * len(cc.LEG_JOINT_KINDS)
    for side in cc.LEG_SIDES:
        for kind in cc.LEG_JOINT_KINDS:
            j = model.joint(f"robot/{side}_{kind}").id
            assert model.jnt_qposadr[j] == cc.qpos_index(side, kind), (side, kind)
            assert model.jnt_dofadr[j] == cc.qvel_index(side, kind), (side, kind)
    assert tuple(model.actuator(i).name for i in range(model.nu)) == cc.ACTUATOR_NAMES
    for i, joint in enumerate(cc.MOTOR_JOINTS):
        assert model.actuator_trnid[i, 0] == model.joint(joint).id
    assert tuple(model.equality(i).name for i in range(model.neq)) == cc.EQUALITY_NAMES
    for kind in cc.SPRING_KINDS:
        j = model.joint(f"robot/left_{kind}").id
        assert model.jnt_stiffness[j] == {"shin": 1500.0, "heel_spring": 1250.0}[kind]
    assert model.sensor(cc.SENSOR_IMU_QUAT).dim[0] == 4
    assert all(model.sensor(n).dim[0] == 1 for n in cc.SENSOR_MOTOR_POS + cc.SENSOR_JOINT_VEL)
    assert cc.QPOS_LEG[1].stop == cc.NQ and cc.QVEL_LEG[1].stop == cc.NV
    with pytest.raises(ValueError, match="unknown Cassie leg body"):
        cc.leg_body("middle", "knee")


def test_no_meshes_and_primitive_collision_only(model):
    assert model.nmesh == 0
    kinds = {int(t) for t in model.geom_type}
    assert kinds <= {int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_ELLIPSOID)}


def test_bad_timestep_is_refused():
    with pytest.raises(ValueError, match="timestep_s"):
        cm.build_cassie_spec(timestep_s=math.nan)


def _on_ground() -> tuple[mujoco.MjModel, mujoco.MjData]:
    spec = cm.build_cassie_spec()
    spec.worldbody.add_geom(name="ground", type=mujoco.mjtGeom.mjGEOM_PLANE, size=(5, 5, 0.1))
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
    return model, data


def _foot_contacts(model, data) -> set[str]:
    ground = model.geom("ground").id
    names = set()
    for c in data.contact[:data.ncon]:
        if ground in (c.geom1, c.geom2):
            other = c.geom2 if c.geom1 == ground else c.geom1
            names.add(model.geom(other).name)
    return names


def _springs_deg(data) -> np.ndarray:
    return np.degrees([data.qpos[cc.qpos_index(side, kind)]
                       for side in cc.LEG_SIDES for kind in cc.SPRING_KINDS])


def _rod_residual_m(data) -> float:
    return float(np.abs(data.efc_pos[data.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY]).max())


def test_stands_passively_for_a_moment():
    """No torque for 0.1 s: weight on both feet, springs compress, the rods stay closed."""
    model, data = _on_ground()
    assert _foot_contacts(model, data) == set(cc.FOOT_GEOMS)
    z0 = data.qpos[2]
    for _ in range(200):
        mujoco.mj_step(model, data)
        assert _rod_residual_m(data) < 2 * MM
        assert np.all(np.abs(_springs_deg(data)) < 20.0)
    assert np.all(np.isfinite(data.qpos)) and not any(w.number for w in data.warning)
    assert _foot_contacts(model, data) == set(cc.FOOT_GEOMS)
    assert np.all(_springs_deg(data) < -0.1)          # both springs loaded by the weight
    assert 0.0 < z0 - data.qpos[2] < 0.08              # sagging, not yet collapsed


def test_holding_the_motors_keeps_it_standing_on_its_springs():
    """A joint hold of the home angles for 0.5 s: the springs carry the weight, the rods hold."""
    model, data = _on_ground()
    q_home = data.qpos.copy()
    qadr = [model.jnt_qposadr[model.joint(j).id] for j in cc.MOTOR_JOINTS]
    vadr = [model.jnt_dofadr[model.joint(j).id] for j in cc.MOTOR_JOINTS]
    gear = model.actuator_gear[:, 0]
    shin = []
    for k in range(1000):
        data.ctrl[:] = (2000.0 * (q_home[qadr] - data.qpos[qadr]) - 20.0 * data.qvel[vadr]) / gear
        mujoco.mj_step(model, data)
        assert abs(data.qpos[2] - q_home[2]) < 0.08
        assert _rod_residual_m(data) < 5 * MM
        if k >= 100:
            assert _foot_contacts(model, data) == set(cc.FOOT_GEOMS)
            shin.append(_springs_deg(data)[[0, 2]])
    tilt_deg = math.degrees(2 * math.acos(min(1.0, abs(data.qpos[3]))))
    assert tilt_deg < 10.0
    shin = np.array(shin)
    assert np.all(shin < -0.5) and np.all(shin > -10.0)   # compressed, within its +-20 deg
    assert not any(w.number for w in data.warning)


def test_loads_into_a_simworld_world():
    from simworld import worlds

    spec = cm.build_cassie_spec()
    worlds.add_world(spec, worlds.flat_scenario())
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    for _ in range(200):
        mujoco.mj_step(model, data)
    assert _foot_contacts(model, data) == set(cc.FOOT_GEOMS)
    assert data.qpos[2] > 0.9
