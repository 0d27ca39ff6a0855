"""The backend seam: sensor snapshots, simulated motor limits, and a controller fed by hand."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from robot_host import biped_constants as bc
from simworld import worlds
from robot_host.backend import MujocoBackend, SensorReading
from robot_host.biped_model import DEFAULT_GEOMETRY, build_biped_spec, standing_qpos
from robot_host.controller import WalkingController


@pytest.fixture
def backend() -> MujocoBackend:
    spec = build_biped_spec()
    worlds.add_world(spec, worlds.flat_scenario())
    model = spec.compile()
    data = mujoco.MjData(model)
    data.qpos[:] = standing_qpos(model, 1.0)
    mujoco.mj_forward(model, data)
    return MujocoBackend(model, data)


def test_reading_is_a_read_only_snapshot(backend):
    reading = backend.read_sensors()
    before = reading.joint_pos_rad.copy()
    backend.data.qpos[bc.QPOS_JOINTS] += 0.1
    mujoco.mj_forward(backend.model, backend.data)
    assert np.array_equal(reading.joint_pos_rad, before)
    assert np.allclose(backend.read_sensors().joint_pos_rad, before + 0.1)
    with pytest.raises(ValueError):
        reading.joint_pos_rad[0] = 1.0
    assert reading.imu_quat_wxyz == pytest.approx([1, 0, 0, 0])


def test_motor_line_caps_torque_while_motoring_but_not_braking(backend):
    knee = bc.LEG_SLICES[bc.LEFT].start + bc.KNEE
    dof = bc.QVEL_JOINTS.start + knee
    omega0 = DEFAULT_GEOMETRY.pitch_knee_no_load_speed_radps
    backend.data.qvel[dof] = 0.75 * omega0
    tau = np.zeros(bc.N_JOINTS)
    tau[knee] = 195.0
    backend.write_torques(tau)
    assert backend.data.ctrl[knee] == pytest.approx(2 * 195.0 * 0.25)    # motoring: 97.5 N m
    tau[knee] = -195.0
    backend.write_torques(tau)
    assert backend.data.ctrl[knee] == pytest.approx(-195.0)               # braking: full peak
    tau[knee] = 500.0
    backend.data.qvel[dof] = 0.0
    backend.write_torques(tau)
    assert backend.data.ctrl[knee] == pytest.approx(195.0)                # peak limit
    with pytest.raises(ValueError, match="finite"):
        backend.write_torques(np.full(bc.N_JOINTS, np.nan))


def test_controller_on_a_hand_made_standing_reading_holds_the_weight():
    knee = 2.0 * math.acos((1.0 - 0.06 - 0.02) / 1.1)
    joints = np.tile([0.0, 0.0, -0.5 * knee, knee], 2)
    reading = SensorReading(stamp_s=0.0, imu_quat_wxyz=np.array([1.0, 0, 0, 0]),
                            gyro_radps=np.zeros(3), accel_mps2=np.array([0, 0, 9.81]),
                            joint_pos_rad=joints, joint_vel_radps=np.zeros(8),
                            motor_torque_nm=np.zeros(8))
    controller = WalkingController()
    tau = controller.tick(reading)
    assert tau.shape == (bc.N_JOINTS,) and np.all(np.isfinite(tau))
    stance = controller.stance_leg
    g = DEFAULT_GEOMETRY
    leg_mass = 2 * g.hip_link_mass_kg + g.thigh_mass_kg + g.shin_mass_kg
    supported = g.total_mass_kg - leg_mass                        # stance leg carries the rest
    expected = -supported * 9.81 * 0.55 * math.sin(0.5 * knee)     # tau = -F a sin(kappa/2)
    assert tau[bc.LEG_SLICES[stance].start + bc.KNEE] == pytest.approx(expected, rel=0.1)
    assert controller.last_state.q_z_m == pytest.approx(1.0, abs=1e-9)
