"""Seeded sideways commands that change sign every half second, and Cassie walked under them
(docs/cassie.md, "Measured"): the test (``tests/robot_host/test_cassie_walking.py``) and the
benchmark (``benchmarks/bench_cassie_walk.py --flips``) both use these.

The planner corrects Cassie's lateral sway with sideways commands that change sign in quick
succession (the corridor run: vy -0.16, +0.24, -0.45 m/s within about a second).
``flipping_sideways_schedule`` makes such a sequence from a seed: in place for the first second,
then |vy| uniform in [0.1, ``max_vy_mps``] with alternating sign, each held 0.4 to 0.6 s, the
height stepping through ``heights_m`` in equal parts of the run. ``walk_flipping_sideways`` walks
Cassie through it from standing at 1.0 m and measures, from MuJoCo's truth every 10 ms:

| figure | meaning | unit |
|---|---|---|
| drift | the pelvis' y minus the integral of the commanded vy (yaw stays near 0) | m |
| sway | the largest peak-to-peak of the drift within 1 s | m |
| max_abs_vy | the largest heading-frame lateral velocity | m/s |
| max_separation | the largest lateral separation of the feet (pelvis frame) at a touchdown | m |
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from messages import WalkCommand
from robot_host import cassie_constants as cc
from robot_host.cassie_controller import CassieControllerConfig
from robot_host.sim import ClosedLoopSim, CommandSchedule

FLIP_HEIGHTS_M = (1.0, 0.65, 0.85, 0.7, 0.95)
SAMPLE_TICKS = 20          # 10 ms at 2 kHz


def flipping_sideways_schedule(seed: int, seconds: float = 20.0, max_vy_mps: float = 0.3,
                               vx_mps: float = 0.0,
                               heights_m: tuple[float, ...] = FLIP_HEIGHTS_M) -> CommandSchedule:
    rng = np.random.default_rng(seed)
    sign = 1.0 if rng.random() < 0.5 else -1.0
    entries, t = [], 0.0
    while t < seconds:
        height = heights_m[min(int(t / (seconds / len(heights_m))), len(heights_m) - 1)]
        moving = t >= 1.0
        vy = sign * rng.uniform(0.1, max_vy_mps) if moving else 0.0
        entries.append((t, WalkCommand(vx_mps if moving else 0.0, float(vy), height, 0.0)))
        sign = -sign
        t += float(rng.uniform(0.4, 0.6))
    return CommandSchedule(tuple(entries))


def truth_feet_rel_pelvis(sim: ClosedLoopSim) -> list[np.ndarray]:
    """MuJoCo's foot contact points (middle of toe and heel) relative to the pelvis, pelvis frame."""
    d = sim.data
    rot = d.xmat[sim._pelvis_id].reshape(3, 3)
    out = []
    for toe, heel in zip(cc.TOE_SITES, cc.HEEL_SITES):
        p = 0.5 * (d.site(toe).xpos + d.site(heel).xpos)
        out.append(rot.T @ (p - d.xpos[sim._pelvis_id]))
    return out


def truth_heading_velocity(sim: ClosedLoopSim) -> np.ndarray:
    """MuJoCo's pelvis velocity in the heading frame (x forward, y left, z up)."""
    d = sim.data
    xmat = d.xmat[sim._pelvis_id]
    yaw = math.atan2(xmat[3], xmat[0])
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array((c * d.qvel[0] + s * d.qvel[1], -s * d.qvel[0] + c * d.qvel[1], d.qvel[2]))


@dataclass(frozen=True)
class FlipWalk:
    seconds: float
    fell: bool
    fall_time_s: float | None
    sway_m: float
    max_abs_drift_m: float
    max_abs_vy_mps: float
    max_separation_m: float
    touchdowns: int


def walk_flipping_sideways(seed: int, seconds: float = 20.0, max_vy_mps: float = 0.3,
                           vx_mps: float = 0.0,
                           config: CassieControllerConfig = CassieControllerConfig()) -> FlipWalk:
    """Cassie from standing at ``config.initial_height_m`` through ``flipping_sideways_schedule``;
    stops at a fall (the figures then describe the walk up to it)."""
    schedule = flipping_sideways_schedule(seed, seconds, max_vy_mps, vx_mps)
    sim = ClosedLoopSim(robot="cassie", cassie_config=config)
    sim.set_schedule(schedule)
    rows, separations, steps = [], [], sim.controller.steps_taken
    while sim.data.time < seconds - 1e-9 and not sim.monitor.fallen:
        sim.step(SAMPLE_TICKS)
        rows.append((sim.data.qpos[1], truth_heading_velocity(sim)[1],
                     schedule.command_at(sim.data.time).vy_mps))
        if sim.controller.steps_taken != steps:    # a touchdown in the last 10 ms
            steps = sim.controller.steps_taken
            left, right = truth_feet_rel_pelvis(sim)
            separations.append(abs(float(left[1] - right[1])))
    a = np.array(rows)
    dt = SAMPLE_TICKS * sim.model.opt.timestep
    drift = a[:, 0] - np.cumsum(a[:, 2]) * dt
    window = round(1.0 / dt)
    sway = max((float(np.ptp(drift[i:i + window])) for i in range(0, max(len(drift) - window, 1), 10)),
               default=0.0)
    return FlipWalk(seconds=float(sim.data.time), fell=sim.monitor.fallen,
                    fall_time_s=sim.monitor.fall_time_s, sway_m=sway,
                    max_abs_drift_m=float(np.abs(drift).max()), max_abs_vy_mps=float(np.abs(a[:, 1]).max()),
                    max_separation_m=max(separations, default=0.0), touchdowns=len(separations))
