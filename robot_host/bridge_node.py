"""The robot host node on a real robot's low-level UDP interface (or ``robot_host.udp_sim``).

``target`` ``udp:HOST:PORT``: the biped's packets (``udp_packets``) and ``WalkingController``;
``cassie-udp:HOST:PORT``: Cassie's ``cassie_out_t`` / ``cassie_user_in_t`` (``cassie_udp``, the
robot or ``robot_host.cassie_udp_sim`` at HOST:PORT, this end on ``local_port``, 25001 by default)
and ``CassieController``, its estimator reading the unpacked ``cassie_out_t``.

The 2 kHz loop is paced by the robot: each tick waits for its sensor packet, runs the estimator
and controller and answers with a motor packet (``robot_host.udp_bridge``). Commands arrive as a
latest value through the same command gate as in simulation; ``state/robot`` is published from the
controller's estimate at 100 Hz and link events (damping, restored) as ``events``. The loop's
thread runs under SCHED_FIFO at ``control_priority`` once the link is up (it blocks on the robot's
packets, so it never holds its core; ``runtime/realtime.py``).

Odometry and depth frames are not on the UDP link: on a real robot they come from the tracking and
depth camera drivers. ``cameras`` ``HOST:PORT`` names the UDP simulator's camera link
(``robot_host.sim_cameras``, ``udp_sim --cameras PORT``): the bridge reads it in its own thread and
the node thread publishes what it carries on ``state/odom``, ``sensors/depth`` and ``events`` (the
simulator's ground-truth falls and collisions). On the simulation clock the link's ``Clock``
samples advance this host's clock, which it publishes on ``clock`` (this host is then the clock, as
the simulating robot host is), and the messages keep the simulator's stamps; on the wall clock they
are stamped when the bridge publishes them, as a driver without hardware timestamps would. Without
``cameras`` the perception and planning hosts get no input from this host and the planner stops
the robot (stale input).
"""

from __future__ import annotations

import threading
import time
from collections import deque

import messages as m
from runtime.clock import SimClock
from runtime.node import Context, Node
from robot_host.closed_loop import ControlLoop
from closed_loop_data import robot_data_dir
from robot_host.command_gate import CommandGate, GateConfig
from robot_host.robot_io import (CommandPath, gated_command, report_latency, report_loop_periods, report_watchdog,
                                 state_message)
from robot_host.robots import UDP_ROBOTS, parse_address
from robot_host.sim import build_controller
from robot_host.sim_cameras import CameraLinkClient
from robot_host.udp_bridge import LinkEvent, LinkTimeout, UdpBridgeBackend, UdpBridgeConfig, parse_target
from robot_host.udp_sim import make_wire
from runtime.realtime import request_realtime
from runtime.stats import RecentSamples



class RobotBridgeNode(Node):
    host = "robot_host"

    def __init__(self, target: str, gate: dict | None = None, state_rate_hz: float = 100.0,
                 link: UdpBridgeConfig = UdpBridgeConfig(), local_port: int | None = None,
                 control_priority: int = 0, cameras: str | None = None) -> None:
        kind = target.partition(":")[0]
        if kind not in UDP_ROBOTS:
            raise ValueError(f"robot address must look like udp:HOST:PORT or cassie-udp:HOST:PORT, got {target!r}")
        self.robot = UDP_ROBOTS[kind]
        self.robot_addr = parse_target(target, kind)
        self.wire = make_wire(self.robot)
        self.local_port = self.wire.default_local_port if local_port is None else local_port
        if self.robot_addr[0] in ("127.0.0.1", "localhost") and link.local_host == "0.0.0.0":
            link = UdpBridgeConfig(link.link_timeout_s, link.control_period_s, link.late_after_s, "127.0.0.1")
        self.link_config = link
        self.controller = build_controller(self.robot)
        h0 = self.controller.command.qz_m
        # the robot's own X_cfeas unless the gate section names a set
        gate = {"feasible_set": str(robot_data_dir(self.robot)), **(gate or {})}
        self.commands = CommandPath(CommandGate(GateConfig.from_dict(gate), h0), h0)
        self.state_rate_hz = state_rate_hz
        self._events: deque[LinkEvent] = deque(maxlen=1000)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.backend: UdpBridgeBackend | None = None
        self.error: str | None = None
        self.control_priority = control_priority
        self.realtime_priority = 0  # the SCHED_FIFO priority the loop's thread was granted
        self.control_ticks = 0
        self.loop_periods_s = RecentSamples(4000)  # wall time between control ticks
        self._events_calls = 0
        self.camera_address = parse_address(cameras) if cameras is not None else None
        self.clock_source = self.camera_address is not None   # on the sim clock: advanced from the link
        self.camera_link: CameraLinkClient | None = None
        self._camera_msgs: deque = deque(maxlen=256)   # samples (topic, envelope, wall time received)
        self._camera_events: deque = deque()           # ground truth: never dropped
        self.camera_msgs_dropped = 0

    def setup(self, ctx: Context) -> None:
        self.ctx = ctx
        self.pub_state = ctx.publisher("state/robot")
        ctx.subscribe("control/cmd", self.commands.offer)
        if ctx.tracer is not None:  # the command's last hop: applied by the control loop
            self.commands.on_applied = lambda seq, now_s: ctx.trace_mark("applied", topic="control/cmd", seq=seq)
        ctx.periodic("state", self.state_rate_hz, self._publish_state)
        ctx.periodic("events", 50.0, self._publish_events)
        self.backend = UdpBridgeBackend(self.robot_addr, self.local_port, self.link_config,
                                        on_event=self._events.append, wire=self.wire)
        if self.camera_address is not None:
            self._sim_clock = ctx.clock if isinstance(ctx.clock, SimClock) else None
            self._publishers = {topic: ctx.publisher(topic) for topic in ("state/odom", "sensors/depth", "events", "clock")}
            ctx.periodic("cameras", 200.0, self._forward_cameras)
            self.camera_link = CameraLinkClient(self.camera_address, self._on_camera)
            self.camera_link.start()
        self._thread = threading.Thread(target=self._loop, name="control-udp", daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        if self.camera_link is not None:
            self.camera_link.close()
        if self._thread is not None:
            self._thread.join(2.0)
        if self.backend is not None:
            self.backend.close()

    def _loop(self) -> None:
        backend = self.backend
        try:
            backend.connect(timeout_s=5.0)
        except LinkTimeout as exc:
            self.error = f"no robot at {self.robot_addr}: {exc}"
            self._events.append(LinkEvent("link_lost", 0.0, self.error))
            return
        if self.control_priority > 0:
            self.realtime_priority = request_realtime(self.control_priority)
        loop = ControlLoop(backend, self.controller,
                           lambda r: gated_command(self.commands, self.controller, r.stamp_s, self.ctx.clock.now()))
        last = time.perf_counter()
        while not self._stop.is_set():
            loop.tick()
            now = time.perf_counter()
            self.loop_periods_s.add(now - last)   # paced by the robot's packets
            last = now
            self.control_ticks += 1

    def _on_camera(self, topic: str, env) -> None:
        """The camera link's thread: advance the sim clock, queue the rest for the node thread."""
        if topic == "clock" and self._sim_clock is not None:
            self._sim_clock.advance(env.body.sim_time_s, env.body.real_time_factor)
        if topic == "events":
            self._camera_events.append((topic, env, time.time()))
            return
        if len(self._camera_msgs) == self._camera_msgs.maxlen:
            self.camera_msgs_dropped += 1
        self._camera_msgs.append((topic, env, time.time()))

    def _forward_cameras(self, now_s: float) -> None:
        """Publish what the link brought: on the sim clock with the simulator's stamps, on the wall
        clock stamped when it arrived (as a driver without hardware timestamps stamps a frame)."""
        on_sim_clock = self._sim_clock is not None
        for queue in (self._camera_events, self._camera_msgs):
            while queue:
                topic, env, received_s = queue.popleft()
                if topic == "clock" and not on_sim_clock:
                    continue   # the wall clock is nobody's to publish
                self._publishers[topic].put(env.body, stamp_s=env.header.stamp_s if on_sim_clock else received_s)

    def _publish_state(self, now_s: float) -> None:
        if self.controller.last_state is None:
            return  # no sensor packet yet: nothing true to report
        damping = self.backend is not None and self.backend.damping
        self.pub_state.put(state_message(self.controller, False, self.commands, damping=damping))

    def _publish_events(self, now_s: float) -> None:
        report_latency(self.ctx, self.commands)
        self.ctx.stats.counters["control_priority"] = self.realtime_priority
        self.ctx.stats.counters["control_ticks"] = self.control_ticks
        self._events_calls += 1
        if self._events_calls % 5 == 0:  # 10 Hz
            report_loop_periods(self.ctx.stats.counters, self.loop_periods_s)
        if self.camera_link is not None:
            for name, value in self.camera_link.counters.items():
                self.ctx.stats.counters[f"cameras/{name}"] = value
            self.ctx.stats.counters["cameras/dropped"] = self.camera_msgs_dropped
            while self.camera_link.errors:
                self.ctx.event(m.EventKind.INFO, m.Severity.WARNING, self.camera_link.errors.popleft())
        if self.backend is not None:
            for name, value in self.backend.counters.as_dict().items():
                self.ctx.stats.counters[f"udp/{name}"] = value
        while self._events:
            ev = self._events.popleft()
            kind = m.EventKind.DAMPING if ev.kind in ("link_lost", "robot_damping") else m.EventKind.INFO
            severity = m.Severity.ERROR if kind is m.EventKind.DAMPING else m.Severity.INFO
            self.ctx.event(kind, severity, f"udp link: {ev.kind}: {ev.detail}")
        report_watchdog(self.ctx, self.commands)
