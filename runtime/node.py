"""Nodes and their context: the one API a host's code uses for I/O, under either runtime.

A :class:`Node` declares in ``setup(ctx)`` what it publishes, what it subscribes to and which
periodic tasks it runs. The :class:`Context` behind it is either the Zenoh runtime (one process
per host) or the in-process runtime (several nodes in lockstep on a simulated clock); node code
cannot tell which. Handlers and periodic tasks of one node never run concurrently.

Delivery rules shared by both runtimes (implemented here, once):
- bytes are decoded strictly against the topic's message type; a malformed message is dropped,
  counted under ``dropped_malformed/<topic>`` and logged, never raised into the host;
- per (topic, source), a message older than the newest seen (by stamp, then sequence number) is a
  duplicate or out of order: dropped and counted under ``dropped_stale/<topic>``;
- an exception in a handler or periodic task is logged and counted, and the host keeps running.
"""

from __future__ import annotations

import heapq
import itertools
import logging
import time
import traceback
from dataclasses import dataclass
from typing import Any, Callable

import messages as m
from runtime.clock import Clock
from runtime.rate import Periodic

Handler = Callable[[Any, m.Header], None]


class Node:
    """A host's behaviour. Subclasses set ``host`` and implement ``setup``."""

    host = "node"

    def setup(self, ctx: "Context") -> None:
        raise NotImplementedError

    def close(self) -> None:
        """Release resources; called once when the runtime stops."""


@dataclass
class Latest:
    """The newest valid message of a subscription, with its header and arrival time."""

    msg: Any = None
    header: m.Header | None = None
    received_s: float | None = None
    count: int = 0

    def get(self) -> Any:
        return self.msg

    def age_s(self, now_s: float) -> float:
        """Seconds since arrival (inf when nothing has arrived)."""
        return float("inf") if self.received_s is None else now_s - self.received_s


class Publisher:
    def __init__(self, ctx: "Context", topic: m.Topic, key: str) -> None:
        self._ctx = ctx
        self.topic = topic
        self.key = key
        self.seq = 0

    def put(self, msg: Any, stamp_s: float | None = None) -> None:
        ctx = self._ctx
        stamp = ctx._stamp_s() if stamp_s is None else stamp_s
        data = m.encode(msg, stamp_s=stamp, seq=self.seq, source=ctx.host)
        self.seq += 1
        ctx.stats.count(f"tx/{self.topic.name}")
        ctx._send(self, data)
        if ctx.tracer is not None:
            ctx.tracer.publish(self.topic.name, self.seq - 1, stamp, ctx._track)


class Stats:
    """Counters and simple observed-rate bookkeeping of one host."""

    def __init__(self) -> None:
        self.counters: dict[str, int] = {}

    def count(self, name: str, n: int = 1) -> None:
        self.counters[name] = self.counters.get(name, 0) + n


@dataclass
class _Subscription:
    topic: m.Topic
    key: str
    latest: Latest
    handlers: list[Handler]


class Context:
    """What a node sees of its runtime. Subclasses provide transport (``_send``, ``_declare_*``)."""

    def __init__(self, host: str, robot: str, clock: Clock, health_rate_hz: float | None = 1.0) -> None:
        self.host = host
        self.robot = robot
        self.clock = clock
        self.log = logging.getLogger(f"hcnav.{host}")
        self.stats = Stats()
        self.periodics: list[Periodic] = []
        self.alive_hosts: set[str] = set()
        self._subs: dict[str, _Subscription] = {}
        self._newest: dict[tuple[str, str], tuple[float, int]] = {}
        self._host_handlers: list[Callable[[str, bool], None]] = []
        self._publishers: dict[str, Publisher] = {}
        self._start_wall_s = time.monotonic()
        self._start_clock_s = clock.now()
        self._last_error_log_s: dict[str, float] = {}
        self._health_pub: Publisher | None = None
        self.faults = None  # runtime.faults.ReceiverFaults, for fault-injection runs
        self._delayed: list[tuple[float, int, str, bytes]] = []
        self._delay_seq = itertools.count()
        self.tracer = None  # runtime.trace.Tracer while hops are traced (enable_tracing)
        self._track = "node"  # the task or subscription running now (the trace's thread)
        if health_rate_hz:
            self._health_pub = self.publisher("health")
            self.periodic("health", health_rate_hz, self._publish_health)

    # --- the node-facing API -------------------------------------------------------------
    def publisher(self, topic_name: str) -> Publisher:
        if topic_name in self._publishers:
            return self._publishers[topic_name]
        topic = m.topic(topic_name)
        key = topic.key(self.robot, host=self.host)
        pub = Publisher(self, topic, key)
        self._declare_publisher(pub)
        self._publishers[topic_name] = pub
        return pub

    def subscribe(self, topic_name: str, handler: Handler | None = None, host: str = "*") -> Latest:
        """Subscribe; ``handler(msg, header)`` runs on the node's thread. Returns the latest slot."""
        if topic_name in self._subs:
            sub = self._subs[topic_name]
        else:
            topic = m.topic(topic_name)
            sub = _Subscription(topic, topic.key(self.robot, host=host), Latest(), [])
            self._subs[topic_name] = sub
            self._declare_subscriber(sub)
        if handler is not None:
            sub.handlers.append(handler)
        return sub.latest

    @property
    def subscribed_topics(self) -> list[str]:
        """The topics this host subscribes to: what a replay into it injects."""
        return sorted(self._subs)

    def periodic(self, name: str, rate_hz: float, callback: Callable[[float], None]) -> Periodic:
        task = Periodic(name, rate_hz, callback)
        task.start(self.clock.now())
        self.periodics.append(task)
        return task

    def on_hosts(self, handler: Callable[[str, bool], None]) -> None:
        """``handler(host, alive)`` on every liveliness change of another host."""
        self._host_handlers.append(handler)

    def offload(self, name: str, work: Callable[[], Any], done: Callable[[Any], None]) -> bool:
        """Run ``work()`` off the node's thread and then ``done(result)`` on it; False (and nothing
        runs) while the previous ``work`` of that name is still under way.

        Here, in one call: the in-process runtime stays lockstep and deterministic, and its compute
        budgets charge the whole task to the host as one thread would (a pessimistic model of a
        host that runs ``work`` beside its other tasks). The Zenoh runtime runs ``work`` on a worker
        thread of that name (``ZenohContext.offload``), so a long solve does not hold up the node's
        other periodic tasks; ``work`` must touch only what nothing else on the node thread
        changes meanwhile, and an exception it raises is logged and counted
        (``task_errors/<name>``), ``done`` then not called."""
        try:
            result, failure = work(), None
        except Exception:
            result, failure = None, traceback.format_exc()
        self._finish_offload(name, done, result, failure)
        return True

    def _finish_offload(self, name: str, done: Callable[[Any], None], result: Any, failure: str | None) -> None:
        """On the node thread: ``done(result)``, or the failure (a traceback) of ``work`` logged and
        counted; a ``done`` that raises is logged and counted too (``task_errors/<name>``)."""
        if failure is not None:
            self.stats.count(f"task_errors/{name}")
            self._log_limited(f"offload/{name}", "offloaded work %s failed:\n%s", name, failure)
            return
        try:
            done(result)
        except Exception:
            self.stats.count(f"task_errors/{name}")
            self._log_limited(f"offload/{name}", "offloaded work %s: its result failed", name, exc_info=True)

    def offloading(self, name: str) -> bool:
        """Whether offloaded work of that name is under way (never here: it runs in the call)."""
        return False

    def event(self, kind: m.EventKind, severity: m.Severity, detail: str,
              geoms: tuple[str, ...] = (), event_time_s: float | None = None) -> None:
        when = self.clock.now() if event_time_s is None else event_time_s
        self.publisher("events").put(m.Event(kind, severity, detail[:1024], when, tuple(geoms)))

    def enable_tracing(self, tracer) -> None:
        """Record this host's message hops into ``tracer`` (``runtime.trace.Tracer``) from now on."""
        self.tracer = tracer

    def trace_mark(self, name: str, **args: Any) -> None:
        """An instant of the node's own (e.g. a command applied) in the trace; free when not tracing."""
        if self.tracer is not None:
            self.tracer.mark(name, args)

    # --- shared delivery path ------------------------------------------------------------
    def install_faults(self, faults) -> None:
        """Drop or delay arriving messages (``runtime.faults.ReceiverFaults``) from now on."""
        self.faults = faults
        if faults is not None and faults.delay:
            self.periodic("fault_delay", 200.0, self._release_delayed)

    def _release_delayed(self, now_s: float) -> None:
        while self._delayed and self._delayed[0][0] <= now_s:
            _, _, topic_name, data = heapq.heappop(self._delayed)
            self._deliver(topic_name, data, faults=False)

    def _deliver(self, topic_name: str, data: bytes, faults: bool = True) -> None:
        sub = self._subs.get(topic_name)
        if sub is None:
            return
        if faults and self.faults is not None:
            if self.faults.dropped(topic_name):
                self.stats.count(f"dropped_fault/{topic_name}")
                return
            delay = self.faults.delay.get(topic_name, 0.0)
            if delay > 0.0:
                heapq.heappush(self._delayed, (self.clock.now() + delay, next(self._delay_seq), topic_name, data))
                self.stats.count("delayed")
                return
        try:
            env = m.decode(data, sub.topic.message)
        except m.DecodeError as exc:
            self.stats.count(f"dropped_malformed/{topic_name}")
            self._log_limited(f"malformed/{topic_name}", "dropped malformed %s message: %s", topic_name, exc)
            return
        head = env.header
        order = (head.stamp_s, head.seq)
        newest = self._newest.get((topic_name, head.source))
        if newest is not None and order <= newest:
            self.stats.count(f"dropped_stale/{topic_name}")
            return
        self._newest[(topic_name, head.source)] = order
        self.stats.count(f"rx/{topic_name}")
        latest = sub.latest
        latest.msg, latest.header, latest.received_s = env.body, head, self.clock.now()
        latest.count += 1
        tracer = self.tracer
        if tracer is not None:
            t0 = tracer.receive(topic_name, head.source, head.seq)
        if not sub.handlers:
            return
        outer, self._track = self._track, f"rx {topic_name}"
        job = self._job_begin("handler", topic_name)
        for handler in sub.handlers:
            try:
                handler(env.body, head)
            except Exception:  # a handler bug must not take the host down
                self.stats.count(f"handler_errors/{topic_name}")
                self._log_limited(f"handler/{topic_name}", "handler for %s failed", topic_name,
                                  exc_info=True)
        if tracer is not None:
            tracer.span("handler", self._track, topic_name, t0, tracer.now(),
                        {"topic": topic_name, "source": head.source, "seq": head.seq})
        self._job_end(job)
        self._track = outer

    def _host_change(self, host: str, alive: bool) -> None:
        if host == self.host:
            return
        was = host in self.alive_hosts
        if alive == was:
            return
        (self.alive_hosts.add if alive else self.alive_hosts.discard)(host)
        self.log.info("host %s %s", host, "alive" if alive else "gone")
        for handler in self._host_handlers:
            try:
                handler(host, alive)
            except Exception:
                self.stats.count("handler_errors/liveliness")
                self._log_limited("handler/liveliness", "liveliness handler failed", exc_info=True)

    def _run_periodic(self, task: Periodic) -> None:
        tracer = self.tracer if self.tracer is not None and self.tracer.traces_task(task.rate_hz) else None
        if tracer is not None:
            t0 = tracer.now()
        outer, self._track = self._track, task.name
        job = self._job_begin("task", task.name)
        started = time.perf_counter()
        try:
            task.callback(self.clock.now())
        except Exception:
            self.stats.count(f"task_errors/{task.name}")
            self._log_limited(f"task/{task.name}", "periodic task %s failed", task.name, exc_info=True)
        task.busy_s += time.perf_counter() - started
        if tracer is not None:
            tracer.span("task", task.name, task.name, t0, tracer.now(), {"tick": task.ticks})
        task.finish(self._job_end(job))
        self._track = outer

    # --- compute time (the in-process runtime's latency-faithful mode overrides these) ------
    def _stamp_s(self) -> float:
        """The stamp of a message published now."""
        return self.clock.now()

    def _job_begin(self, kind: str, name: str) -> Any:
        """A task tick (``kind`` "task") or a subscription's handlers ("handler") start."""
        return None

    def _job_end(self, job: Any) -> float:
        """...and end; returns the time the host is done with it."""
        return self.clock.now()

    def _publish_health(self, now_s: float) -> None:
        assert self._health_pub is not None
        if self.clock.is_simulated:
            uptime = self.clock.now() - self._start_clock_s
        else:
            uptime = time.monotonic() - self._start_wall_s
        self._health_pub.put(m.Health(
            host=self.host, uptime_s=max(0.0, uptime),
            rates_hz={p.name: p.rate_hz for p in self.periodics},
            overruns={p.name: p.overruns for p in self.periodics},
            counters=dict(self.stats.counters)))

    def _log_limited(self, key: str, fmt: str, *args: Any, exc_info: bool = False) -> None:
        now = time.monotonic()
        if now - self._last_error_log_s.get(key, -1e9) >= 5.0:
            self._last_error_log_s[key] = now
            self.log.warning(fmt, *args, exc_info=exc_info)

    # --- transport hooks -----------------------------------------------------------------
    def _declare_publisher(self, pub: Publisher) -> None:
        raise NotImplementedError

    def _declare_subscriber(self, sub: _Subscription) -> None:
        raise NotImplementedError

    def _send(self, pub: Publisher, data: bytes) -> None:
        raise NotImplementedError
