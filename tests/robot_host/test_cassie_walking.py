"""Cassie under its own 2 kHz controller: kinematics from the encoders, the backend, the estimator
against MuJoCo's truth, standing at both ends of the height range, walking (docs/cassie.md)."""

from __future__ import annotations

import json
import math

import mujoco
import numpy as np
import pytest

from messages import WalkCommand
from robot_host import cassie_constants as cc
from robot_host.cassie_backend import CassieBackend, standing_qpos
from robot_host.cassie_controller import CassieControllerConfig
from robot_host.cassie_kinematics import FOOT_RADIUS_M
from robot_host.cassie_schedules import truth_feet_rel_pelvis, truth_heading_velocity, walk_flipping_sideways
from robot_host.sim import ClosedLoopSim, CommandSchedule
from robot_host.walk import main as walk_main

MM = 1e-3


def _sim(height_m: float = 1.0, mode: str = "walk") -> ClosedLoopSim:
    return ClosedLoopSim(robot="cassie",
                         cassie_config=CassieControllerConfig(mode=mode, initial_height_m=height_m))


@pytest.mark.parametrize("height_m", [1.0, 0.8, 0.65])
def test_standing_pose_has_flat_feet_on_the_ground_and_closed_rods(height_m):
    spec_model = _sim(height_m).model
    data = mujoco.MjData(spec_model)
    data.qpos[:] = standing_qpos(height_m, yaw_rad=0.3, xy_m=(1.0, -2.0))
    mujoco.mj_forward(spec_model, data)
    assert data.qpos[2] == pytest.approx(height_m)
    for site in cc.TOE_SITES + cc.HEEL_SITES:
        assert data.site(site).xpos[2] == pytest.approx(FOOT_RADIUS_M, abs=0.1 * MM)
    rods = data.efc_pos[data.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY]
    assert np.abs(rods).max() < 2 * MM


def test_standing_pose_refuses_heights_outside_the_legs_range():
    for bad in (0.3, 1.2, float("nan")):
        with pytest.raises(ValueError, match="standing height"):
            standing_qpos(bad)


def test_kinematics_from_encoders_match_the_simulated_feet_while_walking():
    """Spring-deflected kinematics of the posed model = MuJoCo's feet, to well under 1 mm."""
    sim = _sim()
    sim.set_command(WalkCommand(0.4, 0.0, 1.0, 0.0))
    worst = 0.0
    for _ in range(10):
        sim.step(200)
        reading = sim.backend.read_sensors()
        legs = sim.controller.estimator.kinematics.update(reading.joint_pos_rad, reading.joint_vel_radps)
        # the reading describes the state before the last step: compare after re-evaluating it
        for leg, truth in zip(legs, truth_feet_rel_pelvis(sim)):
            worst = max(worst, float(np.abs(leg.foot_m - truth).max()))
    # sensors lag the state by one 0.5 ms step: feet move at most ~2 m/s relative to the pelvis
    assert worst < 1.5 * MM
    assert not sim.monitor.fallen


def test_backend_reading_layout_and_motor_drivers():
    sim = _sim(mode="stand")
    sim.step(1000)           # on its feet (placed touching the ground, it starts in free fall)
    accel = []
    for _ in range(1000):
        sim.step(1)
        accel.append(sim.backend.read_sensors().accel_mps2)
    assert np.mean(accel, axis=0) == pytest.approx([0.0, 0.0, 9.81], abs=0.1)   # at rest on average
    mujoco.mj_forward(sim.model, sim.data)   # sensors of the present state, not the step's start
    b: CassieBackend = sim.backend
    r = b.read_sensors()
    assert r.joint_pos_rad.shape == (16,) and r.joint_vel_radps.shape == (16,)
    assert r.motor_torque_nm.shape == (10,) and r.imu_quat_wxyz.shape == (4,)
    d = sim.data
    knee = sim.model.joint(cc.LEG_JOINTS["left"][cc.LEG_JOINT_KINDS.index("knee")]).id
    assert r.joint_pos_rad[cc.KNEE] == pytest.approx(d.qpos[sim.model.jnt_qposadr[knee]], abs=1e-12)
    b.write_torques(np.full(10, 100.0))
    assert np.allclose(d.ctrl, sim.model.actuator_ctrlrange[:, 1])   # clipped at the motor limits
    # motoring at 80 % of the no-load speed: the DC-motor line leaves 2 * 0.2 of the peak
    vadr = sim.model.jnt_dofadr[knee]
    d.qvel[vadr] = 0.8 * b.no_load_radps[cc.KNEE] / b.gear[cc.KNEE]
    b.write_torques(np.full(10, 100.0))
    assert d.ctrl[cc.KNEE] == pytest.approx(0.4 * b.peak_nm[cc.KNEE])
    for bad in (np.zeros(8), np.array([math.nan] * 10)):
        with pytest.raises(ValueError, match="10 finite"):
            b.write_torques(bad)


@pytest.mark.parametrize("height_m", [1.0, 0.65])
def test_stands_balanced_at_both_heights(height_m):
    sim = _sim(height_m, mode="stand")
    sim.set_command(WalkCommand(0.0, 0.0, height_m, 0.0))
    start = sim.data.qpos[:2].copy()
    summary = sim.run(3.0, average_from_s=1.0)
    assert not summary.fell
    assert abs(summary.mean_height_m - height_m) < 5 * MM
    assert np.abs(sim.data.qpos[:2] - start).max() < 0.03
    assert sim.controller.steps_taken == 0
    tilt = math.degrees(2 * math.acos(min(1.0, abs(sim.data.qpos[3]))))
    assert tilt < 2.0


def test_steps_in_place_and_estimates_height_and_velocity_from_its_sensors():
    sim = _sim()
    sim.set_command(WalkCommand(0.0, 0.0, 1.0, 0.0))
    z_err, v_err = [], []
    for _ in range(300):          # 3 s
        sim.step(20)
        est = sim.controller.last_state
        z_err.append(est.q_z_m - sim.data.qpos[2])
        v_err.append(est.vel_mps[:2] - truth_heading_velocity(sim)[:2])
    assert not sim.monitor.fallen and sim.controller.steps_taken >= 8
    z_err, v_err = np.abs(z_err), np.abs(np.array(v_err))
    assert z_err.mean() < 3 * MM and z_err.max() < 3 * 10 * MM
    assert v_err.mean() < 0.07 and np.percentile(v_err, 95) < 0.2
    assert np.abs(sim.data.qpos[:2]).max() < 0.3     # stays near its start


def test_walks_forward_at_half_a_metre_per_second():
    sim = _sim()
    sim.set_command(WalkCommand(0.5, 0.0, 1.0, 0.0))
    summary = sim.run(6.0, average_from_s=3.0)
    assert not summary.fell
    assert abs(summary.mean_vx_mps - 0.5) < 0.1 and abs(summary.mean_vy_mps) < 0.1
    assert abs(summary.mean_height_m - 1.0) < 0.02


def _turning_lateral_velocity(lead_s: float, yaw_rate_radps: float) -> float:
    """Mean heading-frame vy (MuJoCo's truth) over the last 2.1 s of 4 s turning at vx 0.35 m/s."""
    sim = ClosedLoopSim(robot="cassie", cassie_config=CassieControllerConfig(initial_height_m=0.95,
                                                                             lateral_turn_lead_s=lead_s))
    sim.set_schedule(CommandSchedule(((0.0, WalkCommand(0.0, 0.0, 0.95, 0.0)),
                                      (1.0, WalkCommand(0.35, 0.0, 0.87, 0.0)),
                                      (3.0, WalkCommand(0.35, 0.0, 0.87, yaw_rate_radps)))))
    sim.step(round(4.9 / 0.0005))
    vy = []
    for _ in range(210):    # 2.1 s = 6 steps, one sample each 10 ms
        sim.step(20)
        vy.append(truth_heading_velocity(sim)[1])
    assert not sim.summary().fell
    return float(np.mean(vy))


@pytest.mark.parametrize("yaw_rate_radps", [0.25, -0.25])
def test_cassie_turning_keeps_its_lateral_velocity(yaw_rate_radps):
    """Walking at 0.35 m/s while turning, the lateral orbit's lead keeps the heading-frame vy near 0;
    without it the robot drifts outward of the turn (docs/cassie.md, "Turning")."""
    led = _turning_lateral_velocity(CassieControllerConfig().lateral_turn_lead_s, yaw_rate_radps)
    trailing = _turning_lateral_velocity(0.0, yaw_rate_radps)
    assert abs(led) < 0.04, led
    assert -trailing * math.copysign(1.0, yaw_rate_radps) > 0.08, trailing   # outward without the lead


def test_cassie_controller_config_is_validated():
    with pytest.raises(ValueError, match="mode"):
        CassieControllerConfig(mode="run")
    with pytest.raises(ValueError, match="whole number"):
        CassieControllerConfig(step_time_s=0.3333)
    with pytest.raises(ValueError, match="robot"):
        ClosedLoopSim(robot="atlas")


def test_walk_cli_runs_cassie(tmp_path, capsys):
    out = tmp_path / "walk.json"
    assert walk_main(["--robot", "cassie", "--vx", "0.3", "--height", "0.9", "--duration", "3",
                      "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["fell"] is False and data["steps"] >= 7
    assert abs(data["mean_height_m"] - 0.9) < 0.03


SEQUENCE = [  # the scripted 20 s sequence of docs/cassie.md
    {"t_s": 0, "vx_mps": 0.0, "q_z_m": 1.0},
    {"t_s": 2, "vx_mps": 0.5, "q_z_m": 1.0},
    {"t_s": 6, "vx_mps": 0.0, "vy_mps": 0.2, "q_z_m": 1.0},
    {"t_s": 10, "vx_mps": 0.0, "q_z_m": 1.0, "yaw_rate_degps": math.degrees(0.3)},
    {"t_s": 13, "vx_mps": 0.3, "q_z_m": 0.65},
    {"t_s": 17, "vx_mps": 0.3, "q_z_m": 0.9},
]


@pytest.mark.slow
def test_scripted_twenty_second_sequence(tmp_path):
    path = tmp_path / "seq.json"
    path.write_text(json.dumps(SEQUENCE))
    sim = _sim()
    sim.set_schedule(CommandSchedule.from_json(path))
    rows = []
    while sim.data.time < 20.0 - 1e-9:
        sim.step(20)
        assert not sim.monitor.fallen, sim.monitor.events
        v = truth_heading_velocity(sim)
        rows.append((sim.data.time, v[0], v[1], sim.data.qvel[5], sim.data.qpos[2]))
    a = np.array(rows)

    def window(t0, t1):
        return a[(a[:, 0] > t0) & (a[:, 0] <= t1)].mean(axis=0)

    forward, lateral, turning = window(3.5, 6), window(7.5, 10), window(11.5, 13)
    crouched, risen = window(16, 17), window(19, 20)
    assert abs(forward[1] - 0.5) < 0.1
    assert abs(lateral[2] - 0.2) < 0.1
    assert abs(turning[3] - 0.3) < 0.06
    assert crouched[4] < 0.72 and abs(crouched[1] - 0.3) < 0.15
    assert abs(risen[4] - 0.9) < 0.03



@pytest.mark.parametrize("seed", [1, 2])
def test_lateral_stepping_follows_sideways_commands_that_change_sign_every_half_second(seed):
    """The planner's lateral corrections (docs/cassie.md): |vy| 0.1 to 0.3 m/s changing sign every
    0.4 to 0.6 s for 20 s, the height from 1.0 down to 0.65 and back (``cassie_schedules``)."""
    walk = walk_flipping_sideways(seed)
    assert not walk.fell, walk
    assert walk.sway_m < 0.5 and walk.max_abs_drift_m < 1.0, walk
    # the lateral orbit stays bounded: its velocity, and the feet's separation at touchdowns
    # short of the reach limit (max_step_m 0.6)
    assert walk.max_abs_vy_mps < 1.0, walk
    assert walk.touchdowns >= 50 and walk.max_separation_m < 0.55, walk


def test_walks_crouched_up_and_down_10_degree_slopes_and_estimates_them():
    """At 0.72 m (the slopes scenario's arch height) over a 4 m incline, a 2 m plateau and a 4 m
    decline of 10 degrees: the stance sole's slope estimate (docs/cassie.md) follows the ground,
    and the swing foot and sole follow the estimate; on flat-ground targets Cassie fell on the
    incline at x = 2.1 m."""
    from simworld import worlds
    rise = 4.0 * math.tan(math.radians(10.0))
    scenario = worlds.Scenario(
        name="slopes_only",
        ground=worlds.Ground("profile", ((1.5, 0.0), (5.5, rise), (7.5, rise), (11.5, 0.0))),
        map_extent=worlds.MapExtent((-1.5, 15.0), (-2.5, 2.5)))
    sim = ClosedLoopSim(scenario, robot="cassie")
    sim.set_command(WalkCommand(0.35, 0.0, 0.72, 0.0))
    flat, incline, decline = [], [], []
    for _ in range(int(26.0 / 0.05)):
        sim.step(100)
        assert not sim.monitor.fallen, sim.monitor.events
        x, slope = float(sim.data.qpos[0]), sim.controller.last_state.ground_slope[0]
        (flat if x < 1.3 else incline if 2.5 < x < 5.0 else decline if x > 8.5 else []).append(slope)
    tan10 = math.tan(math.radians(10.0))
    assert flat and incline and decline, (len(flat), len(incline), len(decline))   # got past x = 8.5
    assert max(abs(s) for s in flat) < 0.02
    assert abs(np.mean(incline) - tan10) < 0.02 and min(incline) > tan10 - 0.05
    assert abs(np.mean(decline) + tan10) < 0.03


def test_cassie_estimator_config_is_validated():
    from robot_host.cassie_estimator import CassieEstimatorConfig
    for bad in ({"slope_time_constant_s": 0.0}, {"slope_load_n_m": -1.0}, {"max_slope": 1.0},
                {"velocity_time_constant_s": math.nan}, {"switch_slope_gain": 1.5}, {"switch_slope_gain": -0.1}):
        with pytest.raises(ValueError):
            CassieEstimatorConfig(**bad)


def _in_place_crouched(config: CassieControllerConfig, height_m: float = 0.8, seconds: float = 6.0):
    """Stepping in place at ``height_m``: the pelvis' drift (m/s, world) and the new stance foot's
    lowest point above the ground over the first fifth of its steps (m, MuJoCo's truth)."""
    sim = ClosedLoopSim(None, robot="cassie", cassie_config=config)
    m, d = sim.model, sim.data
    pelvis, toes = m.body("robot/pelvis").id, [m.site(n).id for n in cc.TOE_SITES]
    sim.set_command(WalkCommand(0.0, 0.0, height_m, 0.0))
    sim.run(4.0)
    start, t0, lift = d.xpos[pelvis].copy(), float(d.time), []
    for k in range(int(seconds / 0.0005)):
        sim.step(1)
        if k % 4 == 0 and sim.controller.phase < 0.2:
            lift.append(float(d.site_xpos[toes[sim.controller.stance_leg]][2]) - FOOT_RADIUS_M)
    assert not sim.monitor.fallen
    return (d.xpos[pelvis] - start)[:2] / (float(d.time) - t0), float(np.mean(lift))


@pytest.mark.parametrize("landing_depth_m", [0.03, 0.01])
def test_crouched_cassie_lands_its_steps_on_time_and_stays_in_place(landing_depth_m):
    # the step switches on the clock: the swing foot must be down by then, or the estimator takes
    # the pelvis velocity from a foot in the air and the robot drifts (docs/cassie.md, "Landing");
    # with the swing damping on the motors' side of the springs the foot is down at 1 cm too (it
    # was 1.4 cm up with a sideways drift when the damping rang the leg)
    drift, lift = _in_place_crouched(CassieControllerConfig(landing_depth_m=landing_depth_m))
    assert lift < 0.008 and np.all(np.abs(drift) < 0.02), (lift, drift)


def test_crouched_swing_leg_does_not_ring_and_the_lateral_velocity_estimate_holds():
    """Walking at 0.65 m and 0.3 m/s: the swing leg's shin spring stays quiet and the estimator's
    lateral velocity has no bias that flips with the stance side. With the swing PD damping the
    measured foot velocity (springs included) the crouched swing leg rang at about 19 Hz (shin
    spring +-140 N m), the new stance foot still moved at 0.8 m/s at the switch, and the lateral
    velocity estimate was off by -+0.08 m/s per stance side, RMS 0.17 m/s (docs/cassie.md,
    "Swing damping")."""
    sim = ClosedLoopSim(robot="cassie", cassie_config=CassieControllerConfig())
    sim.set_schedule(CommandSchedule(((0.0, WalkCommand(0.0, 0.0, 1.0, 0.0)),
                                      (1.0, WalkCommand(0.3, 0.0, 0.65, 0.0)))))
    sim.step(round(5.0 / 0.0005))
    controller = sim.controller
    errors, swing_loads = {cc.LEFT: [], cc.RIGHT: []}, []
    for _ in range(round(3.5 / 0.0005)):    # ten steps
        sim.step(1)
        est = controller.last_state
        errors[controller.stance_leg].append(float(est.vel_mps[1] - truth_heading_velocity(sim)[1]))
        if 0.2 < controller.phase < 0.8:
            swing_loads.append(est.leg_load_n_m[1 - controller.stance_leg])
    assert not sim.summary().fell
    assert np.max(np.abs(swing_loads)) < 60.0, np.max(np.abs(swing_loads))
    for side, err in errors.items():
        assert abs(np.mean(err)) < 0.03, (side, np.mean(err))
    assert math.sqrt(np.mean(np.square(errors[cc.LEFT] + errors[cc.RIGHT]))) < 0.06


def test_a_cross_slope_left_from_earlier_headings_fades_at_the_support_switches():
    """A line sole shows the slope along the foot only; the feet's height difference at each support
    switch measures it across them. Without that, a cross slope learnt walking diagonally up an
    incline stayed on the flat plateau after it (0.087 on the slopes scenario: docs/cassie.md)."""
    sim = ClosedLoopSim(robot="cassie", cassie_config=CassieControllerConfig(initial_height_m=0.8))
    sim.set_command(WalkCommand(0.2, 0.0, 0.8, 0.0))
    sim.run(1.0)
    estimator = sim.controller.estimator
    if estimator._kernel is not None:   # the estimator's state, world axes: left of the walk is +y
        estimator._es[estimator._kernel.ES_SLOPE + 1] = 0.087
    else:
        estimator._slope = (estimator._slope[0], 0.087)
    sim.run(2.5)
    assert not sim.summary().fell
    assert np.all(np.abs(sim.controller.last_state.ground_slope) < 0.02), sim.controller.last_state.ground_slope
