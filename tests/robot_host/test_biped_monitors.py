"""Fall and collision detection, and the estimator against simulator ground truth."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np

from robot_host import biped_constants as bc
from simworld import worlds
from robot_host.biped_model import build_biped_spec, standing_qpos
from messages import WalkCommand
from robot_host.monitors import SafetyMonitor
from robot_host.sim import ClosedLoopSim

OVERHANG = Path(__file__).resolve().parents[2] / "scenarios" / "test" / "overhang.toml"


def test_fall_is_detected_when_the_motors_are_switched_off():
    sim = ClosedLoopSim()
    sim.set_command(WalkCommand(0.0, 0.0, 1.0, 0.0))
    standing = sim.run(2.0)
    assert not standing.fell
    sim.motors_off()
    s = sim.run(5.0)
    assert s.fell
    assert 2.0 < s.fall_time_s < 4.0
    falls = [e for e in s.events if e.kind == "fall"]
    assert len(falls) == 1 and falls[0].stamp_s == s.fall_time_s
    assert falls[0].reason in ("pelvis_low", "tilt", "body_on_ground")


def test_collision_with_an_overhang_is_detected_walking_tall():
    sim = ClosedLoopSim(worlds.load_scenario(OVERHANG))
    sim.set_command(WalkCommand(0.5, 0.0, 1.0, 0.0))
    s = sim.run(8.0)
    hits = [e for e in s.events if e.kind == "collision"]
    assert hits, s.events
    assert any(bc.SENSOR_HEAD_GEOM in e.geoms and any(g.startswith("world/") for g in e.geoms)
               for e in hits)
    # slab front edge at x = 1.5 m; the head front is 0.06 m ahead of the pelvis
    assert 2.0 < hits[0].stamp_s < 5.0


def test_no_collision_when_crouched_under_the_overhang():
    sim = ClosedLoopSim(worlds.load_scenario(OVERHANG))
    sim.set_command(WalkCommand(0.5, 0.0, 0.7, 0.0))
    s = sim.run(10.0)
    assert not s.fell and not s.events
    assert sim.data.xpos[sim.model.body(bc.PELVIS_BODY).id][0] > 3.0   # walked through


def test_estimator_tracks_ground_truth_while_walking():
    sim = ClosedLoopSim()
    sim.set_command(WalkCommand(0.5, 0.1, 0.9, math.radians(10.0)))
    sim.run(3.0)
    errors = []
    for _ in range(200):
        sim.step(10)
        est = sim.controller.last_state
        d = sim.data
        pid = sim.model.body(bc.PELVIS_BODY).id
        yaw = math.atan2(d.xmat[pid][3], d.xmat[pid][0])
        c, s = math.cos(yaw), math.sin(yaw)
        v_true = (c * d.qvel[0] + s * d.qvel[1], -s * d.qvel[0] + c * d.qvel[1])
        errors.append((est.vel_mps[0] - v_true[0], est.vel_mps[1] - v_true[1],
                       est.q_z_m - d.xpos[pid][2],
                       math.remainder(est.yaw_rad - yaw, 2 * math.pi)))
    err = np.abs(np.array(errors))
    assert err[:, 0].mean() < 0.06 and err[:, 1].mean() < 0.06
    assert err[:, 2].max() < 0.015
    assert err[:, 3].max() < 2e-3        # IMU orientation, one 0.5 ms sample old


def test_monitor_reports_a_shin_on_the_ground_as_a_fall():
    spec = build_biped_spec()
    worlds.add_world(spec, worlds.flat_scenario())
    model = spec.compile()
    data = mujoco.MjData(model)
    data.qpos[:] = standing_qpos(model, 1.0)
    data.qpos[2] = 0.6               # upright pelvis above 0.4 m, shins sunk into the ground
    mujoco.mj_forward(model, data)
    monitor = SafetyMonitor(model)
    events = monitor.check(data)
    assert monitor.fallen
    assert [e.reason for e in events] == ["body_on_ground"]
    assert events[0].geoms[0].startswith("robot/") and events[0].geoms[0] not in bc.FOOT_GEOMS
    assert events[0].geoms[1] == "ground"
    assert monitor.check(data) == []             # reported once
