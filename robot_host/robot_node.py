"""The robot host node: the simulated biped's 2 kHz loop on the wire.

Inputs: ``control/cmd`` (latest value). Outputs: ``state/robot`` (100 Hz), ``state/odom`` (30 Hz,
tracking camera), ``sensors/depth`` (30 Hz, depth camera), ``events`` (falls, collisions, watchdog)
and, on the simulation clock, ``clock`` (200 Hz).

Two ways to run the same loop:
- in-process runtime: the 2 kHz control step is a periodic task of the node (lockstep, exact);
- Zenoh runtime: the control step runs in its own thread, paced by the wall clock (real time,
  deadline misses counted) or by the requested real-time factor on the simulation clock (which this
  node then owns and advances). Commands reach that thread as a latest value; everything it
  produces is handed to the node thread, which publishes it: network I/O never blocks the loop.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

import messages as m
from hcnav.clock import ManualClock, SimClock
from hcnav.node import Context, Node
from robot_host import biped_constants as bc
from robot_host import worlds
from robot_host.cameras import DepthCamera, DepthCameraConfig, TrackingCamera, TrackingCameraConfig, pose_from_site
from robot_host.command_gate import CommandGate, GateConfig
from robot_host.controller_config import WalkCommand
from robot_host.sim import ClosedLoopSim

SCENARIO_DIR = Path(__file__).resolve().parent.parent / "scenarios"


def resolve_scenario(name_or_path: str | None) -> worlds.Scenario:
    """A scenario by file path or by name of a shipped file (``height_constrained``); None = flat."""
    if not name_or_path:
        return worlds.flat_scenario()
    path = Path(name_or_path)
    if not path.exists():
        path = SCENARIO_DIR / f"{name_or_path}.toml"
    if not path.exists():
        shipped = sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))
        raise ValueError(f"no scenario {name_or_path!r} (a file, or one of {shipped})")
    return worlds.load_scenario(path)


@dataclass(frozen=True)
class RobotHostParams:
    scenario: str | None = None
    real_time_factor: float = 1.0  # on the sim clock: 0 = as fast as possible
    state_rate_hz: float = 100.0
    odom_rate_hz: float = 30.0
    depth_rate_hz: float = 30.0
    clock_rate_hz: float = 200.0
    depth_camera: dict = field(default_factory=dict)
    tracking_camera: dict = field(default_factory=dict)
    gate: dict = field(default_factory=dict)
    start_offset: tuple = (0.0, 0.0, 0.0)  # perturbation of the scenario's start: dx m, dy m, dyaw deg

    def __post_init__(self) -> None:
        if len(self.start_offset) != 3 or not all(math.isfinite(v) for v in self.start_offset):
            raise ValueError(f"start_offset must be three finite numbers (dx m, dy m, dyaw deg), got {self.start_offset!r}")
        if not (math.isfinite(self.real_time_factor) and self.real_time_factor >= 0):
            raise ValueError(f"real_time_factor must be >= 0, got {self.real_time_factor!r}")
        for name in ("state_rate_hz", "odom_rate_hz", "depth_rate_hz", "clock_rate_hz"):
            rate = getattr(self, name)
            if not (math.isfinite(rate) and 0 < rate <= 2000):
                raise ValueError(f"{name} must be in (0, 2000] Hz, got {rate!r}")

    @staticmethod
    def from_dict(raw: dict) -> "RobotHostParams":
        known = set(RobotHostParams.__dataclass_fields__)
        unknown = set(raw) - known
        if unknown:
            raise ValueError(f"robot_host params: unknown key {sorted(unknown)[0]!r} (known: {sorted(known)})")
        return RobotHostParams(**raw)


class RobotSimNode(Node):
    """The simulated robot: MuJoCo biped, controller, command gate, cameras, monitors."""

    host = "robot_host"

    def __init__(self, params: RobotHostParams = RobotHostParams(), threaded: bool = False) -> None:
        self.params = params
        self.threaded = threaded
        self.clock_source = True  # on the sim clock this node is the clock
        self.scenario = resolve_scenario(params.scenario)
        if any(params.start_offset):
            dx, dy, dyaw = (float(v) for v in params.start_offset)
            st = self.scenario.start
            self.scenario = dataclasses.replace(self.scenario, start=dataclasses.replace(
                st, x_m=st.x_m + dx, y_m=st.y_m + dy, yaw_rad=st.yaw_rad + math.radians(dyaw)))
        self.sim = ClosedLoopSim(self.scenario)
        self.model, self.data = self.sim.model, self.sim.data
        self.gate = CommandGate(GateConfig.from_dict(params.gate), self.sim.controller.command.q_z_m)
        self.depth_cam = DepthCamera(self.model, DepthCameraConfig(**params.depth_camera))
        self.tracker = TrackingCamera(self.model, TrackingCameraConfig(**params.tracking_camera))
        self._render_data = mujoco.MjData(self.model)
        self._lock = threading.Lock()
        self._pending_cmd: tuple[np.ndarray, float | None, float] | None = None
        self._watchdog_tripped = False
        self._events_seen = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.deadline_misses = 0
        self.loop_periods_s: list[float] = []
        self.applied_cmd = np.array([0.0, 0.0, self.sim.controller.command.q_z_m, 0.0])
        self.cmd_depth_stamp_s: float | None = None
        self.cmd_latency_s: list[float] = []  # command stamp -> first control tick using it

    # -- set-up ---------------------------------------------------------------------------------
    def setup(self, ctx: Context) -> None:
        self.ctx = ctx
        p = self.params
        self.pub_state = ctx.publisher("state/robot")
        self.pub_odom = ctx.publisher("state/odom")
        self.pub_depth = ctx.publisher("sensors/depth")
        self.pub_clock = ctx.publisher("clock")
        ctx.subscribe("control/cmd", self._on_cmd)
        ctx.periodic("state", p.state_rate_hz, self._publish_state)
        ctx.periodic("odom", p.odom_rate_hz, self._publish_odom)
        ctx.periodic("depth", p.depth_rate_hz, self._publish_depth)
        ctx.periodic("events", 50.0, self._publish_events)
        if isinstance(ctx.clock, ManualClock):
            self.threaded = False
        if self.threaded:
            if isinstance(ctx.clock, SimClock):
                ctx.periodic("clock", p.clock_rate_hz, self._publish_clock)
            self._thread = threading.Thread(target=self._control_thread, name="control-2kHz", daemon=True)
            self._thread.start()
        else:
            ctx.periodic("control", 1.0 / self.model.opt.timestep, lambda now: self._control_step(now))

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)

    # -- inputs ---------------------------------------------------------------------------------
    def _on_cmd(self, msg: m.WalkCommand, head: m.Header) -> None:
        with self._lock:
            self._pending_cmd = (msg.as_array(), msg.depth_stamp_s, head.stamp_s)

    # -- the 2 kHz step ---------------------------------------------------------------------------
    def _control_step(self, now_s: float) -> None:
        with self._lock:
            pending, self._pending_cmd = self._pending_cmd, None
        t = float(self.data.time)
        if pending is not None:
            command, depth_stamp, cmd_stamp = pending
            if self.gate.offer(command, t):
                self.cmd_depth_stamp_s = depth_stamp
                self.cmd_latency_s.append(max(0.0, now_s - cmd_stamp))
        est = self.sim.controller.last_state
        height = est.q_z_m if est is not None else self.applied_cmd[2]
        out, tripped = self.gate.output(t, height)
        if tripped:
            self._watchdog_tripped = True
        self.applied_cmd = out
        controller = self.sim.controller
        if not self.sim.monitor.fallen:
            controller.set_command(WalkCommand(float(out[0]), float(out[1]), float(out[2]), float(out[3])))
        self.sim.step(1)

    def _control_thread(self) -> None:
        ctx, dt = self.ctx, self.model.opt.timestep
        sim_clock = ctx.clock if isinstance(ctx.clock, SimClock) else None
        rtf = self.params.real_time_factor
        wall0 = time.perf_counter()
        sim0 = float(self.data.time)
        last = wall0
        while not self._stop.is_set():
            sim_t = float(self.data.time)
            if sim_clock is None or rtf > 0:
                scale = 1.0 if sim_clock is None else rtf
                target = wall0 + (sim_t - sim0) / scale
                while (slack := target - time.perf_counter()) > 0 and not self._stop.is_set():
                    if slack > 0.0012:
                        time.sleep(slack - 0.001)
                if -slack > dt:
                    self.deadline_misses += 1
            now = time.perf_counter()
            if len(self.loop_periods_s) < 200_000:
                self.loop_periods_s.append(now - last)
            last = now
            self._control_step(sim_t if sim_clock is not None else ctx.clock.now())
            if sim_clock is not None:
                wall = time.perf_counter() - wall0
                sim_clock.advance(float(self.data.time), (float(self.data.time) - sim0) / wall if wall > 0 else 0.0)

    # -- outputs (node thread) --------------------------------------------------------------------
    def _snapshot(self) -> mujoco.MjData:
        with self._lock:
            self._render_data.qpos[:] = self.data.qpos
            self._render_data.qvel[:] = self.data.qvel
            self._render_data.time = self.data.time
        mujoco.mj_kinematics(self.model, self._render_data)
        mujoco.mj_comVel(self.model, self._render_data)
        return self._render_data

    def _publish_state(self, now_s: float) -> None:
        controller = self.sim.controller
        est = controller.last_state
        yaw = float(est.yaw_rad) if est is not None else self.scenario.start.yaw_rad
        vel = np.zeros(2)
        height = float(self.applied_cmd[2])
        yaw_rate = 0.0
        if est is not None:
            vel = np.array([float(est.vel_mps[0]), float(est.vel_mps[1])])
            height = float(est.q_z_m)
            yaw_rate = float(est.yaw_rate_radps)
        fallen = self.sim.monitor.fallen
        if fallen:
            mode = m.ControllerMode.FALLEN
        elif self.gate.watchdog_active:
            mode = m.ControllerMode.STOPPING
        else:
            mode = m.ControllerMode.WALKING
        self.pub_state.put(m.RobotState(
            walking_height_m=min(max(height, 0.0), 3.0), vel_heading_mps=np.clip(vel, -50, 50),
            yaw_rad=yaw, yaw_rate_radps=yaw_rate, gait_phase=min(max(controller.phase, 0.0), 1.0),
            stance_leg=m.StanceLeg.LEFT if controller.stance_leg == bc.LEFT else m.StanceLeg.RIGHT,
            mode=mode, fallen=fallen, last_cmd=self.applied_cmd.copy()))

    def _publish_odom(self, now_s: float) -> None:
        data = self._snapshot()
        self.pub_odom.put(self.tracker.measure(data, float(data.time)))

    def _publish_depth(self, now_s: float) -> None:
        data = self._snapshot()
        true_pose = pose_from_site(self.model, data, bc.DEPTH_CAMERA_SITE)
        # rays from where the camera is; the frame reports the pose in the (drifting) odometry frame
        self.pub_depth.put(self.depth_cam.render(data, true_pose,
                                                 T_world_camera_reported=self.tracker.to_odom_frame(true_pose)))

    def _publish_clock(self, now_s: float) -> None:
        clock = self.ctx.clock
        self.pub_clock.put(m.Clock(sim_time_s=clock.now(), real_time_factor=min(getattr(clock, "real_time_factor", 0.0), 1e6)))

    def _publish_events(self, now_s: float) -> None:
        events = self.sim.monitor.events
        while self._events_seen < len(events):
            ev = events[self._events_seen]
            self._events_seen += 1
            kind = m.EventKind.FALL if ev.kind == "fall" else m.EventKind.COLLISION
            self.ctx.event(kind, m.Severity.ERROR, f"{ev.kind}: {ev.reason}", tuple(ev.geoms), ev.stamp_s)
        if self._watchdog_tripped:
            self._watchdog_tripped = False
            self.ctx.event(m.EventKind.WATCHDOG, m.Severity.WARNING,
                           f"no valid command for {self.gate.config.watchdog_s} s: stepping in place at current height")
