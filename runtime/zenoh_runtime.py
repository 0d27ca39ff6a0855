"""The Zenoh runtime: one process per host, one Zenoh session per process.

Zenoh callbacks never run node code: they copy the payload into the node's inbox (for latest-only
topics only the newest pending sample is kept) and return. The node's own thread takes inputs from
the inbox between periodic ticks, so node code is single-threaded and the network never blocks it.
Every sample carries the publisher's wall-clock send time as an 8-byte attachment, from which
receivers measure publish-to-receive latency whatever clock the stamps use.
"""

from __future__ import annotations

import json
import logging
import os
import queue
import struct
import threading
import traceback
import time
from collections import deque
from typing import Any

import zenoh

import messages as m
from runtime.clock import Clock, SimClock, WallClock
from runtime.config import HostConfig
from runtime.node import Context, Node, Publisher, _Subscription
from runtime.params import ParamService, answer_query, param_key
from runtime.trace import TRACE_ENV, Tracer

_RELIABILITY = {"reliable": zenoh.Reliability.RELIABLE, "best_effort": zenoh.Reliability.BEST_EFFORT}
_PRIORITY = {"real_time": zenoh.Priority.REAL_TIME, "interactive_high": zenoh.Priority.INTERACTIVE_HIGH,
             "interactive_low": zenoh.Priority.INTERACTIVE_LOW, "data_high": zenoh.Priority.DATA_HIGH,
             "data": zenoh.Priority.DATA, "data_low": zenoh.Priority.DATA_LOW,
             "background": zenoh.Priority.BACKGROUND}
_CONGESTION = {"drop": zenoh.CongestionControl.DROP, "block": zenoh.CongestionControl.BLOCK}
_SENT = struct.Struct("<d")


def open_session(zenoh_config: dict) -> zenoh.Session:
    """Open a session from a config dict; loopback-safe defaults fill what the dict leaves out."""
    conf = zenoh.Config.from_json5(json.dumps(zenoh_config))
    return zenoh.open(conf)


def declare_publisher(session: zenoh.Session, topic: m.Topic, key: str) -> zenoh.Publisher:
    return session.declare_publisher(
        key, congestion_control=_CONGESTION[topic.congestion], priority=_PRIORITY[topic.priority],
        express=topic.express, reliability=_RELIABILITY[topic.reliability])


def sent_time(sample: zenoh.Sample) -> float | None:
    """The publisher's wall-clock send time carried in the attachment, if any."""
    att = sample.attachment
    if att is None:
        return None
    raw = att.to_bytes()
    return _SENT.unpack(raw)[0] if len(raw) == _SENT.size else None


def put(publisher: zenoh.Publisher, data: bytes) -> None:
    publisher.put(data, attachment=_SENT.pack(time.time()))


class LatencyLog:
    """Publish-to-receive latencies per topic (seconds), bounded."""

    def __init__(self, size: int = 2000) -> None:
        self.samples: dict[str, deque[float]] = {}
        self._size = size

    def add(self, topic: str, latency_s: float) -> None:
        self.samples.setdefault(topic, deque(maxlen=self._size)).append(latency_s)


class _Worker:
    """One daemon thread running submitted callables in order (``ZenohContext.offload``)."""

    def __init__(self, name: str) -> None:
        self._jobs: queue.Queue = queue.Queue()
        self._thread = threading.Thread(target=self._run, name=f"offload-{name}", daemon=True)
        self._thread.start()

    def submit(self, fn) -> None:
        self._jobs.put(fn)

    def _run(self) -> None:
        while True:
            self._jobs.get()()


class ZenohContext(Context):
    def __init__(self, session: zenoh.Session, host: str, robot: str, clock: Clock,
                 health_rate_hz: float | None = 1.0) -> None:
        self._session = session
        # queue.Queue, not SimpleQueue: CPython 3.11's SimpleQueue.get(timeout=...) blocks for good
        # when a signal handler that runs inside it (SIGTERM's, on this the main thread) outlasts
        # the timeout, and a host with nothing arriving then never saw its stop.
        self._inbox: queue.Queue[tuple[str, Any]] = queue.Queue()
        self._pending_latest: dict[str, bytes] = {}
        self._lock = threading.Lock()
        self._zpubs: dict[str, zenoh.Publisher] = {}
        self._zsubs: list[Any] = []
        self.latency = LatencyLog()
        self._offloading: set[str] = set()  # names of offloaded work under way
        self._workers: dict[str, _Worker] = {}
        super().__init__(host, robot, clock, health_rate_hz)

    # transport hooks
    def _declare_publisher(self, pub: Publisher) -> None:
        self._zpubs[pub.topic.name] = declare_publisher(self._session, pub.topic, pub.key)

    def _declare_subscriber(self, sub: _Subscription) -> None:
        name, latest_only = sub.topic.name, sub.topic.latest_only

        def on_sample(sample: zenoh.Sample) -> None:  # zenoh thread: copy and return
            data = sample.payload.to_bytes()
            sent = sent_time(sample)
            if sent is not None:
                self.latency.add(name, time.time() - sent)
            if latest_only:
                with self._lock:
                    fresh = name not in self._pending_latest
                    self._pending_latest[name] = data
                if fresh:
                    self._inbox.put(("latest", name))
            else:
                self._inbox.put(("sample", (name, data)))

        self._zsubs.append(self._session.declare_subscriber(sub.key, on_sample))

    def _send(self, pub: Publisher, data: bytes) -> None:
        put(self._zpubs[pub.topic.name], data)

    def declare_liveliness(self) -> None:
        self._zsubs.append(self._session.liveliness().declare_token(m.alive_key(self.robot, self.host)))

        def on_token(sample: zenoh.Sample) -> None:
            host = str(sample.key_expr).rsplit("/", 1)[-1]
            self._inbox.put(("host", (host, sample.kind == zenoh.SampleKind.PUT)))

        self._zsubs.append(self._session.liveliness().declare_subscriber(
            m.alive_key(self.robot, "*"), on_token, history=True))

    def follow_sim_clock(self, clock: SimClock) -> None:
        """Advance ``clock`` from the ``clock`` topic (cheap, done in the zenoh thread)."""
        key = m.topic("clock").key(self.robot)

        def on_clock(sample: zenoh.Sample) -> None:
            try:
                env = m.decode(sample.payload.to_bytes(), m.Clock)
            except m.DecodeError:
                self.stats.count("dropped_malformed/clock")
                return
            clock.advance(env.body.sim_time_s, env.body.real_time_factor)

        self._zsubs.append(self._session.declare_subscriber(key, on_clock))

    def call_soon(self, fn) -> None:
        """Run ``fn()`` on the node's thread between two periodic tasks (from any thread)."""
        self._inbox.put(("call", fn))

    def offload(self, name: str, work, done) -> bool:
        """``Context.offload`` on a worker thread of that name (started on first use, kept): a
        CasADi solve releases the GIL, so the node thread's other tasks run while it solves."""
        with self._lock:
            if name in self._offloading:
                return False
            self._offloading.add(name)
            worker = self._workers.get(name)
            if worker is None:
                worker = self._workers[name] = _Worker(name)
        worker.submit(lambda: self._offloaded(name, work, done))
        return True

    def _offloaded(self, name: str, work, done) -> None:  # on the worker thread
        try:
            result, failure = work(), None
        except Exception:
            result, failure = None, traceback.format_exc()
        self.call_soon(lambda: self._offload_finish(name, done, result, failure))

    def _offload_finish(self, name: str, done, result, failure: str | None) -> None:  # on the node thread
        # under way until its result is taken in: a cycle between the solve's end and this call
        # would otherwise prepare the next solve on the state before this result
        with self._lock:
            self._offloading.discard(name)
        self._finish_offload(name, done, result, failure)

    def offloading(self, name: str) -> bool:
        with self._lock:
            return name in self._offloading

    def declare_params(self, node: Node) -> None:
        """Answer parameter queries (``runtime.params``) on the node's thread."""
        service = ParamService.for_node(node, self)
        if service is not None:
            self._zsubs.append(self._session.declare_queryable(
                param_key(self.robot, self.host), lambda query: self.call_soon(lambda: answer_query(query, service))))

    # the node thread
    def process_inbox(self, timeout_s: float) -> None:
        try:
            kind, item = self._inbox.get(timeout=max(0.0, timeout_s))
        except queue.Empty:
            return
        for _ in range(1000):  # bounded so periodic tasks are never starved
            if kind == "latest":
                with self._lock:
                    data = self._pending_latest.pop(item, None)
                if data is not None:
                    self._deliver(item, data)
            elif kind == "sample":
                self._deliver(*item)
            elif kind == "host":
                self._host_change(*item)
            elif kind == "call":
                item()
            try:
                kind, item = self._inbox.get_nowait()
            except queue.Empty:
                return

    def undeclare_all(self) -> None:
        for entity in self._zsubs + list(self._zpubs.values()):
            try:
                entity.undeclare()
            except Exception:
                pass
        self._zsubs.clear()
        self._zpubs.clear()


def run_due_tasks(ctx: ZenohContext, clock: Clock) -> None:
    """Run the node's due periodic tasks, earliest first, each after the messages that arrived
    while the one before it ran: a planning host whose 1 Hz cycle took 0.3 s ran its 10 Hz cycle
    right after it on odometry 0.3 s old, called it stale and stopped the robot once a second."""
    for task in sorted(ctx.periodics, key=lambda p: p.next_s):
        if task.due(clock.now()):
            ctx.process_inbox(0.0)
            ctx._run_periodic(task)


def make_clock(config: HostConfig) -> Clock:
    return SimClock() if config.clock == "sim" else WallClock()


SESSION_CLOSE_S = 1.0  # how long a stopping host waits for its session's close


def close_session(session: zenoh.Session, timeout_s: float) -> bool:
    """``session.close()`` on a daemon thread, waited for at most ``timeout_s``; True if it ended.

    By then everything the host declared is undeclared, so what is left is the transport's
    teardown; it now and then waits for seconds on a link whose peer is gone, which must not hold
    up a stop that was asked for."""
    closer = threading.Thread(target=session.close, name="session-close", daemon=True)
    closer.start()
    closer.join(timeout_s)
    return not closer.is_alive()


def run_node(node: Node, config: HostConfig, stop: threading.Event,
             ready: threading.Event | None = None, trace_dir: str | None = None) -> ZenohContext:
    """Run ``node`` on a fresh session until ``stop`` is set; undeclare and close on the way out.

    With ``trace_dir`` (default: the ``HCNAV_TRACE`` environment variable) the host's message hops
    are traced on the wall clock and written to ``<trace_dir>/<host>.hops.json`` when it stops."""
    session = open_session(config.zenoh)
    clock = make_clock(config)
    ctx = ZenohContext(session, config.host, config.robot, clock)
    trace_dir = trace_dir if trace_dir is not None else os.environ.get(TRACE_ENV) or None
    if trace_dir:
        ctx.enable_tracing(Tracer(config.host, time.time))
    try:
        if isinstance(clock, SimClock) and not getattr(node, "clock_source", False):
            ctx.follow_sim_clock(clock)
        from runtime.faults import ReceiverFaults

        ctx.install_faults(ReceiverFaults.from_env())
        node.setup(ctx)
        ctx.declare_params(node)
        ctx.declare_liveliness()
        if ready is not None:
            ready.set()
        while not stop.is_set():
            now = clock.now()
            run_due_tasks(ctx, clock)
            next_s = min((p.next_s for p in ctx.periodics), default=now + 0.05)
            wait = next_s - clock.now()
            if clock.is_simulated:
                wait = min(wait, 0.005)  # sim time moves under us; poll the clock
            ctx.process_inbox(min(wait, 0.05))
    finally:
        log = logging.getLogger(f"hcnav.{config.host}")
        t0 = time.monotonic()
        try:
            node.close()
        finally:
            t1 = time.monotonic()
            ctx.undeclare_all()
            t2 = time.monotonic()
            if not close_session(session, SESSION_CLOSE_S):
                log.warning("the Zenoh session did not close within %.1f s (a link to a peer that is "
                            "gone or never came): left to the process exit", SESSION_CLOSE_S)
            log.debug("shutdown: node closed in %.3f s, undeclared in %.3f s, session closed in %.3f s",
                      t1 - t0, t2 - t1, time.monotonic() - t2)
            if ctx.tracer is not None:
                ctx.tracer.write(trace_dir)
    return ctx
