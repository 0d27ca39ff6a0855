"""The robot's control loop on any ``Backend``: one tick = read the sensors, pick the command,
``controller.tick`` (the controller owns its ``StateEstimator``), write the torques,
``backend.step()``.

``ControlLoop`` is the one loop every robot-host path runs: the simulator (``ClosedLoopSim``,
and through it the characterization and the simulated robot node), the UDP bridge to a robot
(``RobotBridgeNode``) and ``run_controller`` (a fixed-length run on any backend, e.g. the UDP
bridge to ``udp_sim``). What differs between them is only where the command comes from
(``command_for(reading)``: a schedule, the command gate, nothing) and what the caller watches
(``on_written(reading, tau_nm)``, after the torques are written and before the step). On a backend
that drives the timing (the UDP bridge) each tick lasts one sensor packet.

Ground truth is not this loop's business: ``run_controller`` lists the controller's touchdowns
with the tick at which each happened, and callers that need truth watch through ``on_tick``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from messages import WalkCommand
from robot_host import biped_constants as bc
from robot_host.backend import Backend, SensorReading
from robot_host.controller import TouchdownRecord, WalkingController

# reading -> the command for this tick, or None to keep the controller's present one
CommandSource = Callable[[SensorReading], WalkCommand | None]


class ControlLoop:
    """One robot's control loop: call ``tick()`` once per control period."""

    def __init__(self, backend: Backend, controller: WalkingController,
                 command_for: CommandSource | None = None) -> None:
        self.backend = backend
        self.controller = controller
        self.command_for = command_for
        self.motors_on = True  # False: every torque written is zero (motor power cut)
        self._zero_tau = np.zeros(getattr(controller, "n_motors", bc.N_JOINTS))

    def tick(self, on_written: Callable[[SensorReading, np.ndarray], None] | None = None) -> SensorReading:
        """One control period; returns the sensor reading it acted on."""
        backend, controller = self.backend, self.controller
        reading = backend.read_sensors()
        if self.command_for is not None:
            command = self.command_for(reading)
            if command is not None and command is not controller.command:
                controller.set_command(command)
        tau = controller.tick(reading)
        backend.write_torques(tau if self.motors_on else self._zero_tau)
        if on_written is not None:
            on_written(reading, tau)
        backend.step()
        return reading


@dataclass(frozen=True)
class LoopResult:
    ticks: int
    robot_time_s: float             # last reading's stamp minus the first one's
    wall_time_s: float
    steps_taken: int                # controller.steps_taken at the end
    touchdowns: tuple[TouchdownRecord, ...]   # those recorded during this run (the controller's newest)
    touchdown_ticks: tuple[int, ...]          # tick index of each, same order


def run_controller(backend: Backend, controller: WalkingController,
                   command_fn: Callable[[float], WalkCommand], duration_s: float,
                   on_tick: Callable[[int, SensorReading, np.ndarray], None] | None = None,
                   ) -> LoopResult:
    """Run ``controller`` on ``backend`` for ``duration_s`` of control periods; the command comes
    from ``command_fn(t_s)``, ``t_s`` the robot time since the run's first reading (a
    ``CommandSchedule.command_at`` fits)."""
    if not (isinstance(duration_s, (int, float)) and math.isfinite(duration_s) and duration_s > 0):
        raise ValueError(f"duration_s must be > 0, got {duration_s!r}")
    n_ticks = round(duration_s / controller.config.control_period_s)
    if n_ticks < 1:
        raise ValueError(f"duration_s {duration_s!r} is shorter than one control period")
    first_step = controller.steps_taken
    td_ticks: list[int] = []
    t0_s = backend.read_sensors().stamp_s
    loop = ControlLoop(backend, controller, lambda reading: command_fn(reading.stamp_s - t0_s))
    wall0_s = time.perf_counter()
    reading = None
    for tick in range(n_ticks):
        steps_before = controller.steps_taken
        watch = None if on_tick is None else (lambda r, tau, tick=tick: on_tick(tick, r, tau))
        reading = loop.tick(watch)
        if controller.steps_taken != steps_before:
            td_ticks.append(tick)
    return LoopResult(ticks=n_ticks, robot_time_s=float(reading.stamp_s - t0_s),
                      wall_time_s=time.perf_counter() - wall0_s,
                      steps_taken=controller.steps_taken,
                      touchdowns=tuple(controller.touchdowns_since(first_step)),
                      touchdown_ticks=tuple(td_ticks))
