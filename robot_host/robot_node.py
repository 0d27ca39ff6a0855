"""The robot host node: the simulated robot's 2 kHz loop on the wire.

``RobotHostParams.robot`` picks the simulated robot (``sim.ROBOTS``: "biped", the default, or
"cassie"); ``ClosedLoopSim`` builds its model, backend, estimator and controller, the command gate
sits in front of either, and the cameras ride on the model's ``robot/depth_camera`` site and the
pelvis (the biped's sensor head, Cassie's pelvis bracket).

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

import math
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import messages as m
from closed_loop_data import robot_data_dir
from runtime.clock import ManualClock, SimClock
from runtime.node import Context, Node
from simworld import worlds
from simworld.cameras import DepthCameraConfig, TrackingCameraConfig
from robot_host.command_gate import CommandGate, GateConfig
from robot_host.sim_cameras import SimCameras, monitor_event
from robot_host.robot_io import (CommandPath, gated_command, report_latency, report_loop_periods, report_watchdog,
                                 state_message)
from robot_host.sim import ROBOTS, ClosedLoopSim
from runtime.config import from_dict_strict
from runtime.realtime import request_realtime
from runtime.stats import RecentSamples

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
    # the world and the start pose: a scenario file (TOML) or the name of one in scenarios/
    # (e.g. "height_constrained"); None = flat ground (worlds.flat_scenario)
    scenario: str | None = None
    robot: str = ROBOTS[0]  # the simulated robot: "biped" or "cassie" (robots.ROBOTS)
    real_time_factor: float = 1.0  # on the sim clock: 0 = as fast as possible
    state_rate_hz: float = 100.0  # state/robot (estimator and controller state), Hz; (0, 2000]
    odom_rate_hz: float = 30.0  # state/odom: one tracking camera sample each, Hz; (0, 2000]
    depth_rate_hz: float = 30.0  # sensors/depth: one depth frame rendered each, Hz; (0, 2000]
    # clock (the simulation time), Hz; (0, 2000]. Published only by the threaded loop (the daemon)
    # on the sim clock, which this host then owns and advances
    clock_rate_hz: float = 200.0
    # the depth camera (sensors/depth) on the model's robot/depth_camera site; keys not given: defaults
    depth_camera: dict = field(default_factory=dict)
    tracking_camera: dict = field(default_factory=dict)  # the tracking camera (state/odom); keys not given: defaults
    # the command gate in front of the controller; keys not given: defaults
    gate: dict = field(default_factory=dict)
    start_offset: tuple = (0.0, 0.0, 0.0)  # perturbation of the scenario's start: dx m, dy m, dyaw deg
    # The 2 kHz thread shares the interpreter with the node thread (publishing, cameras): woken
    # from its sleep it waits for the GIL, which a thread running Python code hands over only
    # every switch interval (Python's default 5 ms, ten periods). The threaded loop sets the
    # process's interval to this (0 = leave Python's default).
    gil_switch_interval_s: float = 0.0002
    # The paced 2 kHz thread asks the kernel for SCHED_FIFO at this priority (1-99; 0 = normal
    # scheduling): woken from its sleep it then runs at once instead of after whatever other
    # process holds the core (the planner's solves, the perception host). Needs root or
    # CAP_SYS_NICE (or an rtprio limit); refused, the thread says so once and runs at normal
    # priority. Never asked for an unpaced loop (real_time_factor 0), which would not sleep.
    control_priority: int = 50
    # The node thread (publishing, cameras, commands in) holds the GIL the 2 kHz thread needs. At
    # normal scheduling another process (a solve, a depth frame) can preempt it while it holds it,
    # and the 2 kHz thread, woken under SCHED_FIFO, then waits out that process's slice for the
    # GIL. With a paced loop under SCHED_FIFO the node thread runs under SCHED_FIFO too, at this
    # priority (0 = normal scheduling; at most control_priority - 1), so only the 2 kHz thread
    # preempts it; it sleeps between its tasks. On by default since the reactive planner solves
    # with the PIQP SQP (planning_host ``solver``): over Zenoh at --rtf 1.0 the misses fell to at
    # most 0.05 % of ticks, and with IPOPT the planner's solves, preempted at each of the node
    # thread's wakeups, ran 2-3 times slower (commands at 9.3-9.9 Hz in 11 of 15 acceptance runs);
    # with the SQP's 3 times faster solves the commands keep 10 Hz (docs/compiled_2khz.md).
    node_priority: int = 10
    # On the sim clock the threaded loop holds the simulation at its start until every host named
    # here is up (its liveliness token seen), at most ``start_wait_s`` (then it starts anyway and
    # says which were missing). ``hcnav run`` names the perception and planning hosts and the
    # operator: the planning host builds a planner pair per slope before it is up (3-4 s), and the
    # robot stood that long on a clock that was already running (docs/run.md).
    start_after_hosts: tuple = ()
    # the longest hold for start_after_hosts, s: past it the simulation starts without them
    start_wait_s: float = 60.0

    def __post_init__(self) -> None:
        hosts = self.start_after_hosts
        if isinstance(hosts, str) or not all(isinstance(h, str) and h for h in hosts):
            raise ValueError(f"start_after_hosts must be a list of host names, got {hosts!r}")
        object.__setattr__(self, "start_after_hosts", tuple(hosts))
        if not (math.isfinite(self.start_wait_s) and self.start_wait_s > 0):
            raise ValueError(f"start_wait_s must be positive, got {self.start_wait_s!r}")
        if self.robot not in ROBOTS:
            raise ValueError(f"robot must be one of {ROBOTS}, got {self.robot!r}")
        if len(self.start_offset) != 3 or not all(math.isfinite(v) for v in self.start_offset):
            raise ValueError(f"start_offset must be three finite numbers (dx m, dy m, dyaw deg), got {self.start_offset!r}")
        if not (math.isfinite(self.real_time_factor) and self.real_time_factor >= 0):
            raise ValueError(f"real_time_factor must be >= 0, got {self.real_time_factor!r}")
        if not (math.isfinite(self.gil_switch_interval_s)
                and (self.gil_switch_interval_s == 0.0 or 1e-5 <= self.gil_switch_interval_s <= 0.1)):
            raise ValueError(f"gil_switch_interval_s must be 0 or in [1e-5, 0.1] s, got {self.gil_switch_interval_s!r}")
        for name in ("control_priority", "node_priority"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= 99:
                raise ValueError(f"{name} must be an integer in [0, 99] (0 = normal scheduling), got {v!r}")
        for name in ("state_rate_hz", "odom_rate_hz", "depth_rate_hz", "clock_rate_hz"):
            rate = getattr(self, name)
            if not (math.isfinite(rate) and 0 < rate <= 2000):
                raise ValueError(f"{name} must be in (0, 2000] Hz, got {rate!r}")

    @staticmethod
    def from_dict(raw: dict) -> "RobotHostParams":
        return from_dict_strict(RobotHostParams, raw, "robot_host params")


class RobotSimNode(Node):
    """The simulated robot (``params.robot``): MuJoCo model, controller, command gate, cameras, monitors."""

    host = "robot_host"
    live_params = frozenset()  # rates, cameras, gate and world are all built at start-up
    param_sections = {"depth_camera": DepthCameraConfig, "tracking_camera": TrackingCameraConfig, "gate": GateConfig}

    def __init__(self, params: RobotHostParams = RobotHostParams(), threaded: bool = False) -> None:
        self.params = params
        self.threaded = threaded
        self.clock_source = True  # on the sim clock this node is the clock
        self.scenario = resolve_scenario(params.scenario)
        self.scenario = worlds.with_start_offset(self.scenario, params.start_offset)
        self.sim = ClosedLoopSim(self.scenario, robot=params.robot)
        self.model, self.data = self.sim.model, self.sim.data
        h0 = self.sim.controller.command.qz_m
        # the gate projects onto the simulated robot's own X_cfeas unless the gate section names a set
        gate = {"feasible_set": str(robot_data_dir(params.robot)), **params.gate}
        self.commands = CommandPath(CommandGate(GateConfig.from_dict(gate), h0), h0)
        self.gate = self.commands.gate
        self.sim.set_command_source(self._command_for)
        self.cameras = SimCameras(self.model, DepthCameraConfig(**params.depth_camera),
                                  TrackingCameraConfig(**params.tracking_camera))
        self._lock = threading.Lock()
        self._events_seen = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.deadline_misses = 0
        self.realtime_priority = 0  # the SCHED_FIFO priority the control thread was granted
        self.node_priority_granted = 0  # the SCHED_FIFO priority the node thread was granted
        self.loop_periods_s = RecentSamples(4000)  # wall time between control steps (threaded loop)
        self._events_calls = 0
        self._hosts_up: set[str] = set()
        self._hosts_ready = threading.Event()  # every host of start_after_hosts is up
        self.start_hold_s = 0.0  # wall time the threaded loop held the simulation at its start

    # -- set-up ---------------------------------------------------------------------------------
    def setup(self, ctx: Context) -> None:
        self.ctx = ctx
        p = self.params
        self.pub_state = ctx.publisher("state/robot")
        self.pub_odom = ctx.publisher("state/odom")
        self.pub_depth = ctx.publisher("sensors/depth")
        self.pub_clock = ctx.publisher("clock")
        ctx.subscribe("control/cmd", self.commands.offer)
        if ctx.tracer is not None:  # the command's last hop: applied at the 2 kHz tick
            self.commands.on_applied = lambda seq, now_s: ctx.trace_mark("applied", topic="control/cmd", seq=seq)
        ctx.periodic("state", p.state_rate_hz, self._publish_state)
        ctx.periodic("odom", p.odom_rate_hz, self._publish_odom)
        ctx.periodic("depth", p.depth_rate_hz, self._publish_depth)
        ctx.periodic("events", 50.0, self._publish_events)
        if isinstance(ctx.clock, ManualClock):
            self.threaded = False
        if self.threaded and isinstance(ctx.clock, SimClock) and p.start_after_hosts:
            ctx.on_hosts(self._on_host)
        else:
            self._hosts_ready.set()
        if self.threaded:
            if isinstance(ctx.clock, SimClock):
                ctx.periodic("clock", p.clock_rate_hz, self._publish_clock)
            if p.gil_switch_interval_s > 0.0:
                sys.setswitchinterval(p.gil_switch_interval_s)
            paced = not isinstance(ctx.clock, SimClock) or p.real_time_factor > 0
            # setup runs on the node thread; it stays below the 2 kHz thread
            node_priority = min(p.node_priority, p.control_priority - 1)
            if paced and node_priority > 0:
                self.node_priority_granted = request_realtime(node_priority)
            self._thread = threading.Thread(target=self._control_thread, name="control-2kHz", daemon=True)
            self._thread.start()
        else:
            ctx.periodic("control", 1.0 / self.model.opt.timestep, lambda now: self._control_step(now))

    def _on_host(self, host: str, alive: bool) -> None:
        (self._hosts_up.add if alive else self._hosts_up.discard)(host)
        if self._hosts_up.issuperset(self.params.start_after_hosts):
            self._hosts_ready.set()

    def _hold_start(self) -> None:
        """Wait (control thread) until the hosts of ``start_after_hosts`` are up, or
        ``start_wait_s``, or a stop; the simulation and its clock stay at their start meanwhile."""
        if self._hosts_ready.is_set():
            return
        p, log = self.params, self.ctx.log
        log.info("robot_host: holding the simulation at its start until %s are up (at most %.0f s)",
                 ", ".join(p.start_after_hosts), p.start_wait_s)
        t0 = time.perf_counter()
        while not (self._stop.is_set() or self._hosts_ready.wait(0.05)):
            if time.perf_counter() - t0 >= p.start_wait_s:
                missing = sorted(set(p.start_after_hosts) - self._hosts_up)
                log.warning("robot_host: %s not up after %.0f s: starting the simulation without them",
                            ", ".join(missing), p.start_wait_s)
                break
        self.start_hold_s = time.perf_counter() - t0
        if not self._stop.is_set():
            log.info("robot_host: simulation started after %.2f s", self.start_hold_s)

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)

    @property
    def applied_cmd(self) -> np.ndarray:
        return self.commands.applied

    # -- the 2 kHz step ---------------------------------------------------------------------------
    def _command_for(self, reading) -> m.WalkCommand | None:
        """The simulator's command source: every tick through the command gate; a fallen robot keeps
        its last command."""
        command = gated_command(self.commands, self.sim.controller, float(self.data.time), self.ctx.clock.now())
        return None if self.sim.monitor.fallen else command

    def _control_step(self, now_s: float) -> None:
        with self._lock:  # the node thread copies the state for the cameras under this lock
            self.sim.step(1)

    def _control_thread(self) -> None:
        """Pace the 2 kHz step to the wall clock (times ``real_time_factor`` on the sim clock).

        The thread sleeps while it is ahead and never spins, so the node thread (publishing,
        cameras) and the other hosts keep their CPU; a step that starts more than one period
        late counts as a deadline miss, and a loop that falls behind catches up by not sleeping.
        """
        ctx, dt = self.ctx, self.model.opt.timestep
        sim_clock = ctx.clock if isinstance(ctx.clock, SimClock) else None
        rtf = self.params.real_time_factor
        paced = sim_clock is None or rtf > 0
        scale = 1.0 if sim_clock is None else rtf
        if paced and self.params.control_priority > 0:
            self.realtime_priority = request_realtime(self.params.control_priority)
        self._hold_start()
        # the clock's achieved pace counts from here (after the hold); wall0, sim0 re-anchor
        self._wall_start, self._sim_start = time.perf_counter(), float(self.data.time)
        wall0, sim0 = self._wall_start, self._sim_start
        last = wall0
        while not self._stop.is_set():
            sim_t = float(self.data.time)
            if paced:
                slack = wall0 + (sim_t - sim0) / scale - time.perf_counter()
                if slack > 0.002:
                    time.sleep(slack - 0.001)
                elif slack < -dt:
                    self.deadline_misses += 1
                    if slack < -0.25:  # far behind (machine overloaded): re-anchor, do not sprint
                        wall0, sim0 = time.perf_counter(), sim_t
            now = time.perf_counter()
            self.loop_periods_s.add(now - last)
            last = now
            self._control_step(sim_t if sim_clock is not None else ctx.clock.now())
            if sim_clock is not None:
                wall = now - self._wall_start
                sim_clock.advance(float(self.data.time), (float(self.data.time) - self._sim_start) / wall if wall > 0 else 0.0)

    # -- outputs (node thread) --------------------------------------------------------------------
    def _publish_state(self, now_s: float) -> None:
        self.pub_state.put(state_message(self.sim.controller, self.sim.monitor.fallen, self.commands,
                                         self.scenario.start.yaw_rad))

    def _publish_odom(self, now_s: float) -> None:
        self.pub_odom.put(self.cameras.odometry(self.cameras.snapshot(self.data, self._lock)))

    def _publish_depth(self, now_s: float) -> None:
        self.pub_depth.put(self.cameras.depth(self.cameras.snapshot(self.data, self._lock)))

    def _publish_clock(self, now_s: float) -> None:
        clock = self.ctx.clock
        self.pub_clock.put(m.Clock(sim_time_s=clock.now(), real_time_factor=min(getattr(clock, "real_time_factor", 0.0), 1e6)))

    def _publish_events(self, now_s: float) -> None:
        report_latency(self.ctx, self.commands)
        counters = self.ctx.stats.counters
        counters["deadline_misses"] = self.deadline_misses
        counters["control_priority"] = self.realtime_priority
        counters["node_priority"] = self.node_priority_granted
        counters["control_ticks"] = int(round(float(self.data.time) / self.model.opt.timestep))  # one mj step each
        counters["start_hold_ms"] = int(round(1000.0 * self.start_hold_s))
        self._events_calls += 1
        if len(self.loop_periods_s) and self._events_calls % 5 == 0:  # 10 Hz
            report_loop_periods(counters, self.loop_periods_s)
            counters["loop_ticks"] = self.loop_periods_s.count
        events = self.sim.monitor.events
        while self._events_seen < len(events):
            self.ctx.publisher("events").put(monitor_event(events[self._events_seen]))
            self._events_seen += 1
        report_watchdog(self.ctx, self.commands)
