"""The simulated closed loop: biped + world + backend + estimator + controller + monitors at 2 kHz.

``ClosedLoopSim`` builds the MuJoCo model (``build_biped_spec`` + ``worlds.add_world``), starts the
robot standing at the scenario's start pose, at mid-step of its first stance, and runs the
controller every physics step (``closed_loop.ControlLoop``, the loop the UDP bridge runs too).
The controller sees only ``SensorReading`` from the backend; ground truth is used only by the
monitors and by the summary (what a motion-capture system would measure on a real robot).

Summary figures (``WalkSummary``) are averaged over the window [average_from_s, end] (up to the
fall, if the robot fell):
mean velocity in the heading frame (ground truth pelvis velocity rotated by the pelvis yaw),
mean walking height (pelvis height above the terrain), steps taken, whether and when it fell.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from messages import WalkCommand
from robot_host import biped_constants as bc
from robot_host.backend import MujocoBackend
from robot_host.biped_model import DEFAULT_GEOMETRY, BipedGeometry, build_biped_spec, standing_qpos
from robot_host.cassie_backend import CassieBackend
from robot_host.cassie_backend import standing_qpos as cassie_standing_qpos
from robot_host.cassie_controller import CassieController, CassieControllerConfig
from robot_host.cassie_model import build_cassie_spec
from robot_host.closed_loop import CommandSource, ControlLoop
from robot_host.controller import WalkingController, check_command
from robot_host.controller_config import ControllerConfig
from robot_host.hlip import lip_lambda
from robot_host.monitors import MonitorEvent, SafetyMonitor
from robot_host.robots import ROBOTS
from simworld import worlds


@dataclass(frozen=True)
class CommandSchedule:
    """Piecewise-constant commands: ``entries[i] = (start_s, command)``, sorted by start."""

    entries: tuple[tuple[float, WalkCommand], ...]

    def __post_init__(self) -> None:
        if not self.entries:
            raise ValueError("CommandSchedule needs at least one entry")
        times = [t for t, _ in self.entries]
        if any(not math.isfinite(t) or t < 0 for t in times) or times != sorted(times):
            raise ValueError(f"CommandSchedule start times must be finite, >= 0 and sorted, "
                             f"got {times!r}")
        for _, command in self.entries:
            check_command(command)

    def command_at(self, t_s: float) -> WalkCommand:
        current = self.entries[0][1]
        for start, cmd in self.entries:
            if start <= t_s:
                current = cmd
        return current

    @staticmethod
    def from_json(path: str | Path) -> "CommandSchedule":
        """JSON list of {"t_s", "vx_mps", "vy_mps", "q_z_m", "yaw_rate_degps" (optional)}."""
        data = json.loads(Path(path).read_text())
        if not isinstance(data, list):
            raise ValueError(f"{path}: schedule must be a JSON list, got {type(data).__name__}")
        entries = []
        allowed = {"t_s", "vx_mps", "vy_mps", "q_z_m", "yaw_rate_degps"}
        for i, item in enumerate(data):
            if not isinstance(item, dict):
                raise ValueError(f"{path}: schedule[{i}] must be an object, got {item!r}")
            unknown = set(item) - allowed
            if unknown:
                raise ValueError(f"{path}: schedule[{i}] has unknown keys {sorted(unknown)}")
            try:
                cmd = check_command(WalkCommand(float(item["vx_mps"]), float(item.get("vy_mps", 0.0)),
                                                float(item["q_z_m"]),
                                                math.radians(float(item.get("yaw_rate_degps", 0.0)))))
                entries.append((float(item["t_s"]), cmd))
            except (KeyError, TypeError, ValueError) as exc:
                raise ValueError(f"{path}: schedule[{i}]: {exc}") from exc
        return CommandSchedule(tuple(entries))


@dataclass(frozen=True)
class WalkSummary:
    duration_s: float
    average_from_s: float
    mean_vx_mps: float
    mean_vy_mps: float
    mean_yaw_rate_radps: float
    mean_height_m: float
    steps: int
    fell: bool
    fall_time_s: float | None
    events: tuple[MonitorEvent, ...] = field(default=())
    command: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["events"] = [asdict(e) for e in self.events]
        return d



def build_controller(robot: str, geometry: BipedGeometry = DEFAULT_GEOMETRY,
                     controller_config: ControllerConfig = ControllerConfig(),
                     cassie_config: CassieControllerConfig = CassieControllerConfig()):
    """The 2 kHz controller (with its estimator) of ``robot`` (``ROBOTS``): the one place a robot
    name picks it, for the simulator and the UDP bridges alike."""
    if robot not in ROBOTS:
        raise ValueError(f"robot must be one of {ROBOTS}, got {robot!r}")
    if robot == "biped":
        return WalkingController(geometry, controller_config)
    return CassieController(cassie_config)


class ClosedLoopSim:
    """One robot in one world; call ``set_command`` / ``set_schedule`` then ``run``.

    ``robot``: "biped" (the 15-DoF knee biped, ``biped_model``, ``WalkingController``) or
    "cassie" (``cassie_model``, ``CassieBackend``, ``CassieController`` with ``cassie_config``)."""

    def __init__(self, scenario: worlds.Scenario | None = None,
                 geometry: BipedGeometry = DEFAULT_GEOMETRY,
                 controller_config: ControllerConfig = ControllerConfig(),
                 monitor_every_steps: int = 4, robot: str = ROBOTS[0],
                 cassie_config: CassieControllerConfig = CassieControllerConfig()) -> None:
        if monitor_every_steps < 1:
            raise ValueError(f"monitor_every_steps must be >= 1, got {monitor_every_steps!r}")
        if robot not in ROBOTS:
            raise ValueError(f"robot must be one of {ROBOTS}, got {robot!r}")
        self.robot = robot
        self.scenario = scenario if scenario is not None else worlds.flat_scenario()
        spec = build_biped_spec(geometry) if robot == "biped" else build_cassie_spec()
        worlds.add_world(spec, self.scenario)
        self.model = spec.compile()
        period = (controller_config if robot == "biped" else cassie_config).control_period_s
        if abs(self.model.opt.timestep - period) > 1e-12:
            raise ValueError(f"control period {period!r} s must equal "
                             f"the physics timestep {self.model.opt.timestep!r} s")
        self.data = mujoco.MjData(self.model)
        self.geometry = geometry
        self.monitor = SafetyMonitor(self.model, ground_height_fn=self._ground_height)
        self._monitor_every = monitor_every_steps
        self._pelvis_id = self.model.body(bc.PELVIS_BODY).id
        self.controller = build_controller(robot, geometry, controller_config, cassie_config)
        if robot == "biped":
            self._place_robot(controller_config)
        else:
            self._place_cassie(cassie_config)
        self.loop = ControlLoop(self.backend, self.controller)
        self._acc = np.zeros(5)   # vx, vy, yaw rate, height, samples
        self._averaging = False
        self._acc_from_s = 0.0
        self.steps_run = 0

    def _ground_height(self, x: float, y: float) -> float:
        if self.scenario.ground.kind == "flat":
            return 0.0
        return float(worlds.terrain_height(self.scenario, x, y))

    def _place_robot(self, cfg: ControllerConfig) -> None:
        start = self.scenario.start
        height = cfg.initial_height_m
        lam = lip_lambda(height - cfg.com_below_pelvis_m)
        # mid-stance of the lateral period-2 orbit: pelvis shifted toward the stance (left) foot
        shift = 0.5 * cfg.step_width_m * (1.0 - 1.0 / math.cosh(0.5 * lam * cfg.step_time_s))
        ground = self._ground_height(start.x_m, start.y_m)
        self.data.qpos[:] = standing_qpos(self.model, height, self.geometry, start.yaw_rad,
                                          (start.x_m, start.y_m), ground, lateral_shift_m=shift)
        self.data.qvel[:] = 0.0
        mujoco.mj_forward(self.model, self.data)
        self.backend = MujocoBackend(self.model, self.data, self.geometry)

    def _place_cassie(self, cfg: CassieControllerConfig) -> None:
        start = self.scenario.start
        ground = self._ground_height(start.x_m, start.y_m)
        self.data.qpos[:] = cassie_standing_qpos(cfg.initial_height_m, start.yaw_rad,
                                                 (start.x_m, start.y_m), ground)
        self.data.qvel[:] = 0.0
        mujoco.mj_forward(self.model, self.data)
        self.backend = CassieBackend(self.model, self.data)

    # -- commands --------------------------------------------------------------------------------
    def set_command(self, command: WalkCommand) -> None:
        self.loop.command_for = None
        self.controller.set_command(command)

    def set_schedule(self, schedule: CommandSchedule) -> None:
        self.controller.set_command(schedule.command_at(self.data.time))
        self.loop.command_for = lambda reading: schedule.command_at(self.data.time)

    def set_command_source(self, command_for: CommandSource) -> None:
        """Take each tick's command from ``command_for(reading)`` (None keeps the present one)."""
        self.loop.command_for = command_for

    def motors_off(self) -> None:
        """Cut motor power: from now on every torque is zero."""
        self.loop.motors_on = False

    # -- stepping --------------------------------------------------------------------------------
    def step(self, n_steps: int = 1) -> None:
        loop, data = self.loop, self.data
        every = self._monitor_every
        for _ in range(n_steps):
            loop.tick()
            self.steps_run += 1
            if self.steps_run % every == 0:
                self.monitor.check(data)
                if not self.monitor.fallen:   # averages describe walking, not falling
                    self._accumulate()

    def _accumulate(self) -> None:
        d, pid = self.data, self._pelvis_id
        xmat = d.xmat[pid]
        yaw = math.atan2(xmat[3], xmat[0])
        vx, vy = float(d.qvel[0]), float(d.qvel[1])
        c, s = math.cos(yaw), math.sin(yaw)
        pos = d.xpos[pid]
        height = float(pos[2]) - self._ground_height(float(pos[0]), float(pos[1]))
        yaw_rate = float(xmat[6] * d.qvel[3] + xmat[7] * d.qvel[4] + xmat[8] * d.qvel[5])
        self._acc += (c * vx + s * vy, -s * vx + c * vy, yaw_rate, height, 1.0)

    def run(self, duration_s: float, average_from_s: float | None = None,
            stop_on_fall: bool = True) -> WalkSummary:
        """Run ``duration_s`` more seconds; average over the last 20 s (or from average_from_s)."""
        if not (duration_s > 0 and math.isfinite(duration_s)):
            raise ValueError(f"duration_s must be > 0, got {duration_s!r}")
        t_end = self.data.time + duration_s
        avg_from = max(0.0, t_end - 20.0) if average_from_s is None else average_from_s
        chunk = 200
        self._averaging = False
        while self.data.time < t_end - 1e-9:
            if self.data.time >= avg_from - 1e-9 and not self._averaging:
                self._acc[:] = 0.0
                self._acc_from_s = float(self.data.time)
                self._averaging = True
            n = min(chunk, int(round((t_end - self.data.time) / self.model.opt.timestep)))
            if not self._averaging:
                to_window = (avg_from - self.data.time) / self.model.opt.timestep
                n = min(n, max(1, int(round(to_window))))
            self.step(max(n, 1))
            if stop_on_fall and self.monitor.fallen:
                break
        return self.summary()

    def summary(self) -> WalkSummary:
        """Averages since the last window start (the whole run if it ended before the window)."""
        n = max(self._acc[4], 1.0)
        mon = self.monitor
        return WalkSummary(
            duration_s=float(self.data.time), average_from_s=self._acc_from_s,
            mean_vx_mps=float(self._acc[0] / n), mean_vy_mps=float(self._acc[1] / n),
            mean_yaw_rate_radps=float(self._acc[2] / n), mean_height_m=float(self._acc[3] / n),
            steps=self.controller.steps_taken, fell=mon.fallen, fall_time_s=mon.fall_time_s,
            events=tuple(mon.events), command=tuple(float(v) for v in self.controller.command.as_array()))
