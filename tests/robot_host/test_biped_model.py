"""The biped model: mass, names, geometry groups, sensor head, sites, no ground in the spec."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from robot_host import biped_constants as bc
from robot_host.biped_model import BipedGeometry, build_biped_spec, standing_qpos
from robot_host.leg_kinematics import foot_jacobian, inverse_kinematics, virtual_leg


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return build_biped_spec().compile()


def test_mass_and_timestep(model):
    total = mujoco.mj_getTotalmass(model)
    assert 30.0 <= total <= 32.5
    pelvis = model.body(bc.PELVIS_BODY).mass[0] + model.body(bc.SENSOR_HEAD_BODY).mass[0]
    assert pelvis > 0.7 * total
    assert model.opt.timestep == pytest.approx(0.0005)
    assert math.isclose(total, BipedGeometry().total_mass_kg)


def test_spec_has_no_ground_and_robot_geoms_are_named_and_grouped(model):
    names = [model.geom(i).name for i in range(model.ngeom)]
    assert all(n.startswith("robot/") for n in names)
    assert all(model.geom_group[i] == bc.ROBOT_GEOM_GROUP for i in range(model.ngeom))
    for n in (bc.SENSOR_HEAD_GEOM, *bc.FOOT_GEOMS):
        assert n in names


def test_joints_actuators_sensors_follow_constants(model):
    assert model.nq == 7 + bc.N_JOINTS and model.nu == bc.N_JOINTS
    for i, name in enumerate(bc.JOINT_NAMES):
        assert model.jnt_qposadr[model.joint(name).id] == bc.QPOS_JOINTS.start + i
    limits = np.abs(model.actuator_ctrlrange[:, 1])
    knee = limits[[model.actuator(n).id for n in bc.ACTUATOR_NAMES if "knee" in n]]
    assert np.allclose(knee, 195.0)
    assert np.all((limits >= 100.0) & (limits <= 200.0))
    for name in (bc.SENSOR_IMU_QUAT, bc.SENSOR_IMU_GYRO, bc.SENSOR_IMU_ACCEL,
                 *bc.SENSOR_JOINT_POS, *bc.SENSOR_JOINT_VEL):
        model.sensor(name)  # raises KeyError if missing


def test_standing_pose_feet_on_ground_and_head_on_top(model):
    data = mujoco.MjData(model)
    data.qpos[:] = standing_qpos(model, 1.0)
    mujoco.mj_forward(model, data)
    for site in bc.FOOT_SITES:
        assert data.site(site).xpos[2] == pytest.approx(0.02, abs=1e-9)
    knee = data.qpos[bc.QPOS_JOINTS][bc.KNEE]
    assert math.radians(40) < knee < math.radians(90)   # bent at 1.0 m, not singular
    head = model.geom(bc.SENSOR_HEAD_GEOM)
    top = data.geom(bc.SENSOR_HEAD_GEOM).xpos[2] + head.size[2]
    assert top == pytest.approx(1.25, abs=1e-6)


def test_depth_camera_site_is_an_optical_frame_tilted_down(model):
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    mat = data.site(bc.DEPTH_CAMERA_SITE).xmat.reshape(3, 3)
    x_axis, y_axis, z_axis = mat[:, 0], mat[:, 1], mat[:, 2]
    assert np.allclose(x_axis, [0, -1, 0], atol=1e-9)           # image x = robot right
    assert y_axis[2] < 0                                         # image y points down
    tilt = math.degrees(-math.asin(z_axis[2]))
    assert tilt == pytest.approx(math.degrees(bc.DEPTH_CAMERA_TILT_RAD), abs=1e-6)
    assert 15 <= tilt <= 45 and z_axis[0] > 0                    # looks forward and down
    model.site(bc.TRACKING_CAMERA_SITE)


def test_leg_kinematics_match_mujoco(model):
    data = mujoco.MjData(model)
    rng = np.random.default_rng(3)
    for leg in (bc.LEFT, bc.RIGHT):
        for _ in range(5):
            q = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.4, 0.4),
                          rng.uniform(-1.2, 0.5), rng.uniform(0.3, 2.2)])
            data.qpos[:] = model.qpos0
            joints = data.qpos[bc.QPOS_JOINTS].copy()
            joints[bc.LEG_SLICES[leg]] = q
            data.qpos[bc.QPOS_JOINTS] = joints
            mujoco.mj_forward(model, data)
            hip = np.array(BipedGeometry().hip_offset_m(1.0 if leg == bc.LEFT else -1.0))
            foot = data.site(bc.FOOT_SITES[leg]).xpos - data.xpos[model.body(bc.PELVIS_BODY).id]
            p, cols = foot_jacobian(tuple(q), 0.55)
            assert np.allclose(np.array(p) + hip, foot, atol=1e-9)
            jac = np.zeros((3, model.nv))
            mujoco.mj_jacSite(model, data, jac, None, model.site(bc.FOOT_SITES[leg]).id)
            start = bc.QVEL_JOINTS.start + 4 * leg
            assert np.allclose(np.array(cols).T, jac[:, start:start + 4], atol=1e-9)
            assert np.allclose(inverse_kinematics(p, q[1], 0.55), q, atol=1e-9)
            length, angle = virtual_leg(tuple(q), 0.55)
            assert length == pytest.approx(np.linalg.norm(p), abs=1e-9)


def test_bad_geometry_and_height_are_rejected(model):
    with pytest.raises(ValueError, match="segment_length_m"):
        BipedGeometry(segment_length_m=-1.0)
    with pytest.raises(ValueError, match="1.5"):
        standing_qpos(model, 1.5)
