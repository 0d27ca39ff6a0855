"""The controller loop on any ``Backend``: the same code drives the in-process simulator and the
UDP bridge to a robot (or to ``udp_sim``).

One tick, as in ``ClosedLoopSim.step``: read the sensors, update the command, ``controller.tick``
(the controller owns its ``StateEstimator``), write the torques, ``backend.step()``.  The command
comes from ``command_fn(t_s)`` with ``t_s`` the robot time since the first reading of the run (a
``CommandSchedule.command_at`` fits).  The loop runs ``duration_s / control_period_s`` ticks; on a
backend that drives the timing (the UDP bridge) each tick lasts one sensor packet.

Ground truth is not this loop's business: ``on_tick(tick, reading, tau_nm)`` lets a caller
watch, and the result lists the controller's touchdowns with the tick at which each happened.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from robot_host.backend import Backend, SensorReading
from robot_host.controller import TouchdownRecord, WalkingController
from robot_host.controller_config import WalkCommand


@dataclass(frozen=True)
class LoopResult:
    ticks: int
    robot_time_s: float             # last reading's stamp minus the first one's
    wall_time_s: float
    steps_taken: int                # controller.steps_taken at the end
    touchdowns: tuple[TouchdownRecord, ...]   # those recorded during this run
    touchdown_ticks: tuple[int, ...]          # tick index of each, same order


def run_controller(backend: Backend, controller: WalkingController,
                   command_fn: Callable[[float], WalkCommand], duration_s: float,
                   on_tick: Callable[[int, SensorReading, np.ndarray], None] | None = None,
                   ) -> LoopResult:
    """Run ``controller`` on ``backend`` for ``duration_s`` of control periods."""
    if not (isinstance(duration_s, (int, float)) and math.isfinite(duration_s) and duration_s > 0):
        raise ValueError(f"duration_s must be > 0, got {duration_s!r}")
    n_ticks = round(duration_s / controller.config.control_period_s)
    if n_ticks < 1:
        raise ValueError(f"duration_s {duration_s!r} is shorter than one control period")
    first_touchdown = len(controller.touchdowns)
    td_ticks: list[int] = []
    t0_s = backend.read_sensors().stamp_s
    wall0_s = time.perf_counter()
    reading = None
    for tick in range(n_ticks):
        reading = backend.read_sensors()
        cmd = command_fn(reading.stamp_s - t0_s)
        if cmd is not controller.command:
            controller.set_command(cmd)
        steps_before = controller.steps_taken
        tau = controller.tick(reading)
        if controller.steps_taken != steps_before:
            td_ticks.append(tick)
        backend.write_torques(tau)
        if on_tick is not None:
            on_tick(tick, reading, tau)
        backend.step()
    return LoopResult(ticks=n_ticks, robot_time_s=float(reading.stamp_s - t0_s),
                      wall_time_s=time.perf_counter() - wall0_s,
                      steps_taken=controller.steps_taken,
                      touchdowns=tuple(controller.touchdowns[first_touchdown:]),
                      touchdown_ticks=tuple(td_ticks))
