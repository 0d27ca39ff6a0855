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

What this path does not provide: odometry and depth frames. On a real robot those come from the
tracking and depth camera drivers; ``robot_host.udp_sim`` simulates neither, so with this backend
the perception and planning hosts have no input and the planner stops the robot (stale input).
"""

from __future__ import annotations

import threading
from collections import deque

import messages as m
from runtime.node import Context, Node
from robot_host.closed_loop import ControlLoop
from closed_loop_data import robot_data_dir
from robot_host.command_gate import CommandGate, GateConfig
from robot_host.robot_io import CommandPath, gated_command, report_latency, report_watchdog, state_message
from robot_host.robots import UDP_ROBOTS
from robot_host.sim import build_controller
from robot_host.udp_bridge import LinkEvent, LinkTimeout, UdpBridgeBackend, UdpBridgeConfig, parse_target
from robot_host.udp_sim import make_wire
from runtime.realtime import request_realtime



class RobotBridgeNode(Node):
    host = "robot_host"

    def __init__(self, target: str, gate: dict | None = None, state_rate_hz: float = 100.0,
                 link: UdpBridgeConfig = UdpBridgeConfig(), local_port: int | None = None,
                 control_priority: int = 0) -> None:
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
        self._thread = threading.Thread(target=self._loop, name="control-udp", daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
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
        while not self._stop.is_set():
            loop.tick()

    def _publish_state(self, now_s: float) -> None:
        if self.controller.last_state is None:
            return  # no sensor packet yet: nothing true to report
        damping = self.backend is not None and self.backend.damping
        self.pub_state.put(state_message(self.controller, False, self.commands, damping=damping))

    def _publish_events(self, now_s: float) -> None:
        report_latency(self.ctx, self.commands)
        self.ctx.stats.counters["control_priority"] = self.realtime_priority
        if self.backend is not None:
            for name, value in self.backend.counters.as_dict().items():
                self.ctx.stats.counters[f"udp/{name}"] = value
        while self._events:
            ev = self._events.popleft()
            kind = m.EventKind.DAMPING if ev.kind in ("link_lost", "robot_damping") else m.EventKind.INFO
            severity = m.Severity.ERROR if kind is m.EventKind.DAMPING else m.Severity.INFO
            self.ctx.event(kind, severity, f"udp link: {ev.kind}: {ev.detail}")
        report_watchdog(self.ctx, self.commands)
