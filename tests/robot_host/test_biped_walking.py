"""Closed-loop walking on flat ground: 30 s at each command of issue 3 without falling, tracking
the mean velocity within 0.1 m/s and the height within 0.03 m over the last 20 s."""

from __future__ import annotations

import math

import pytest

from robot_host import biped_constants as bc
from simworld import worlds
from messages import WalkCommand
from robot_host.sim import ClosedLoopSim, CommandSchedule

COMMANDS = [
    (0.0, 0.0, 1.0, 0.0),      # stepping in place
    (0.5, 0.0, 1.0, 0.0),
    (1.0, 0.0, 0.95, 0.0),
    (-0.4, 0.0, 0.85, 0.0),
    (0.0, 0.3, 0.85, 0.0),
    (0.3, 0.0, 0.7, 0.0),
    (0.0, 0.0, 1.0, 20.0),     # turning, deg/s
]


@pytest.mark.parametrize("vx, vy, q_z, yaw_rate_degps", COMMANDS)
def test_walks_30_s_and_tracks_the_command(walk_at, vx, vy, q_z, yaw_rate_degps):
    s = walk_at(vx, vy, q_z, yaw_rate_degps, duration_s=30.0)
    assert not s.fell, s.events
    assert s.duration_s == pytest.approx(30.0)
    assert s.steps == 75                      # fixed 0.4 s steps
    assert abs(s.mean_vx_mps - vx) <= 0.1
    assert abs(s.mean_vy_mps - vy) <= 0.1
    assert abs(s.mean_height_m - q_z) <= 0.03
    assert abs(math.degrees(s.mean_yaw_rate_radps) - yaw_rate_degps) <= 3.0
    assert not s.events


def test_crouches_from_1_0_to_0_7_while_walking():
    sim = ClosedLoopSim()
    sim.set_schedule(CommandSchedule((
        (0.0, WalkCommand(0.3, 0.0, 1.0, 0.0)),
        (5.0, WalkCommand(0.3, 0.0, 0.7, 0.0)),
    )))
    early = sim.run(5.0, average_from_s=3.0)
    assert not early.fell and abs(early.mean_height_m - 1.0) <= 0.03
    late = sim.run(15.0, average_from_s=12.0)
    assert not late.fell, late.events
    assert abs(late.mean_height_m - 0.7) <= 0.03
    assert abs(late.mean_vx_mps - 0.3) <= 0.1


def test_touchdown_records_for_foot_placement_fits():
    sim = ClosedLoopSim()
    sim.set_command(WalkCommand(0.6, 0.0, 0.9, 0.0))
    sim.run(8.0)
    records = sim.controller.touchdowns
    assert len(records) == sim.controller.steps_taken == 20
    late = records[-6:]
    assert {r.stance_leg for r in late} == {0, 1}
    for r in late:
        assert 0.6 < r.leg_length_m < 1.0
        assert r.leg_angle_rad > 0.05                   # walking forward: foot lands ahead
        assert abs(r.vx_mps - 0.6) < 0.15
        assert abs(r.q_z_m - 0.9) < 0.04
        assert math.copysign(1.0, r.abduction_rad) == (1.0 if r.stance_leg == 0 else -1.0)


def test_touchdown_history_is_bounded_and_steps_count_every_record():
    from robot_host import gait
    from robot_host.controller import WalkingController

    ctl = WalkingController(implementation="python")
    n = 2 * gait.TOUCHDOWN_HISTORY + 10
    for i in range(n):    # one record per step, as the controllers make them (integers stand in)
        ctl.steps_taken += 1
        ctl._keep_touchdown(i)
    kept = len(ctl.touchdowns)
    assert gait.TOUCHDOWN_HISTORY <= kept <= 2 * gait.TOUCHDOWN_HISTORY
    assert ctl.touchdowns == list(range(n - kept, n))           # the newest, in order
    assert ctl.touchdowns_since(n - 3) == [n - 3, n - 2, n - 1]
    assert ctl.touchdowns_since(n) == [] and ctl.touchdowns_since(0) == ctl.touchdowns
    with pytest.raises(ValueError, match="ahead"):
        ctl.touchdowns_since(n + 1)


def test_command_changes_are_smooth_and_keep_the_robot_up():
    sim = ClosedLoopSim()
    sim.set_schedule(CommandSchedule((
        (0.0, WalkCommand(0.6, 0.0, 0.9, 0.0)),
        (3.0, WalkCommand(0.0, 0.3, 0.9, 0.0)),
        (6.0, WalkCommand(-0.4, 0.0, 0.85, math.radians(20.0))),
        (9.0, WalkCommand(0.8, 0.0, 1.0, math.radians(-15.0))),
        (12.0, WalkCommand(0.2, 0.0, 0.65, 0.0)),
    )))
    cfg = sim.controller.config
    previous = sim.controller.targets
    dt = 0.01
    for _ in range(int(18.0 / dt)):
        sim.step(int(dt / cfg.control_period_s))
        targets = sim.controller.targets
        assert abs(targets[0] - previous[0]) <= cfg.accel_limit_mps2 * dt + 1e-9
        assert abs(targets[1] - previous[1]) <= cfg.accel_limit_mps2 * dt + 1e-9
        assert abs(targets[2] - previous[2]) <= cfg.height_rate_limit_mps * dt + 1e-9
        assert abs(targets[3] - previous[3]) <= cfg.yaw_accel_limit_radps2 * dt + 1e-9
        previous = targets
    assert not sim.monitor.fallen, sim.monitor.events
    end = sim.run(2.0, average_from_s=18.0)
    assert not end.fell
    assert abs(end.mean_height_m - 0.65) <= 0.03
    assert abs(end.mean_vx_mps - 0.2) <= 0.1


def test_walks_up_and_down_10_degree_slopes():
    rise = 4.0 * math.tan(math.radians(10.0))
    scenario = worlds.Scenario(
        name="slopes_only",
        ground=worlds.Ground("profile", ((1.5, 0.0), (5.5, rise), (7.5, rise), (11.5, 0.0))),
        map_extent=worlds.MapExtent((-1.5, 15.0), (-2.5, 2.5)))
    sim = ClosedLoopSim(scenario)
    sim.set_command(WalkCommand(0.6, 0.0, 0.85, 0.0))
    s = sim.run(22.0, average_from_s=2.0)
    assert not s.fell, s.events
    assert sim.data.xpos[sim.model.body(bc.PELVIS_BODY).id][0] > 11.5    # past the decline
    assert abs(s.mean_height_m - 0.85) <= 0.03
    assert abs(s.mean_vx_mps - 0.6) <= 0.1


def test_crouched_walking_is_slower(walk_at):
    """1.0 m/s is feasible at 0.95 m (tested above) but not at 0.7 m: crouched, the hip is
    already flexed and cannot swing the foot far enough forward."""
    s = walk_at(1.0, 0.0, 0.7, duration_s=30.0)
    assert s.fell
    assert s.fall_time_s < 15.0


def test_tracks_a_command_that_changes_at_10_hz_like_the_planner():
    sim = ClosedLoopSim()
    vx_true = []
    for k in range(250):                      # 25 s, a new command every 0.1 s
        t = 0.1 * k
        sim.set_command(WalkCommand(0.4 + 0.2 * math.sin(2 * math.pi * t / 6.0),
                                    0.1 * math.sin(2 * math.pi * t / 8.0), 0.9, 0.0))
        sim.step(200)
        if t >= 5.0:
            vx_true.append(float(sim.data.qvel[0]))
    assert not sim.monitor.fallen
    assert abs(sum(vx_true) / len(vx_true) - 0.4) <= 0.05
