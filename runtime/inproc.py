"""The in-process runtime: several nodes in one process, in lockstep on a simulated clock.

Time jumps from one periodic deadline to the next, as fast as the CPU allows. Messages go through
the real codec and are delivered in publish order before time advances, so a run is deterministic:
the same nodes with the same seeds give the same message log. This is what tests and offline
sweeps drive; the Zenoh runtime runs the same nodes one process per host.

Order at equal simulated times. Periodic tasks run in the order of their :class:`StepKey`: due time,
then the time the task was scheduled (the task that has waited longest, i.e. the slower one, goes
first), then the host's registration order, then the task's creation order within its host. The
messages a task publishes are delivered (with everything their handlers publish) before the next
task runs. ``step`` is the key of the task that ran last; a recorder attached to the runtime writes
it next to every message, so a replay can put recorded messages between a node's ticks exactly where
they were (``hcnav.replay.replay_into``).
"""

from __future__ import annotations

import hashlib
import heapq
import math
import time
from collections import deque
from dataclasses import dataclass
from typing import Callable, Iterable, NamedTuple

from runtime.clock import ManualClock
from runtime.node import Context, Node, Publisher, _Subscription
from runtime.params import ParamService
from runtime.rate import Periodic


class StepKey(NamedTuple):
    """Where a periodic tick sits in a run; ticks run in increasing key order."""

    due_s: float
    scheduled_s: float  # simulated time at which the tick was scheduled (the task's previous tick)
    host_rank: int  # registration order of the host in the runtime
    task_rank: int  # creation order of the task within its host (its health task is 0)


BEFORE_FIRST_STEP = -1  # host_rank/task_rank of ``step`` before any task has run


@dataclass(frozen=True)
class LogEntry:
    t_s: float
    topic: str
    source: str
    seq: int
    size: int
    digest: str  # sha1 of the wire bytes


class InProcContext(Context):
    def __init__(self, runtime: "InProcessRuntime", host: str) -> None:
        self._runtime = runtime
        self.rank = runtime._next_rank
        runtime._next_rank += 1
        super().__init__(host, runtime.robot, runtime.clock, runtime.health_rate_hz)

    def _declare_publisher(self, pub: Publisher) -> None:
        pass

    def _declare_subscriber(self, sub: _Subscription) -> None:
        self._runtime._subscribers.setdefault(sub.topic.name, []).append(self)

    def _send(self, pub: Publisher, data: bytes) -> None:
        self._runtime._publish(pub, data)

    def periodic(self, name: str, rate_hz: float, callback: Callable[[float], None]) -> Periodic:
        task = super().periodic(name, rate_hz, callback)
        self._runtime._schedule(self, task, len(self.periodics) - 1)
        return task


class InProcessRuntime:
    def __init__(self, nodes: Iterable[Node], robot: str = "cassie", start_s: float = 0.0,
                 health_rate_hz: float | None = 1.0, keep_log: bool = True) -> None:
        self.robot = robot
        self.clock = ManualClock(start_s)
        self.health_rate_hz = health_rate_hz
        self.keep_log = keep_log
        self.log: list[LogEntry] = []
        self.taps: list[Callable[[str, bytes], None]] = []  # observers of every message
        self._subscribers: dict[str, list[InProcContext]] = {}
        self._timers: list[tuple[StepKey, int, InProcContext, Periodic]] = []
        self._order = 0  # makes heap entries distinct when two keys are equal
        self._next_rank = 0
        self.step = StepKey(start_s, -math.inf, BEFORE_FIRST_STEP, BEFORE_FIRST_STEP)
        self._pending: deque[tuple[str, bytes]] = deque()
        self.nodes = list(nodes)
        self.contexts: dict[str, InProcContext] = {}
        for node in self.nodes:
            if node.host in self.contexts:
                raise ValueError(f"two nodes share the host name {node.host!r}")
            ctx = InProcContext(self, node.host)
            self.contexts[node.host] = ctx
            node.setup(ctx)
        for ctx in self.contexts.values():
            for host in self.contexts:
                ctx._host_change(host, True)
        self._drain()

    def _schedule(self, ctx: InProcContext, task: Periodic, task_rank: int) -> None:
        self._order += 1
        key = StepKey(task.next_s, self.clock.now(), ctx.rank, task_rank)
        heapq.heappush(self._timers, (key, self._order, ctx, task))

    @property
    def host_ranks(self) -> dict[str, int]:
        """Registration rank of each running host (the third element of a ``StepKey``)."""
        return {host: ctx.rank for host, ctx in self.contexts.items()}

    def rank_hosts(self, ranks: dict[str, int]) -> None:
        """Give hosts the ranks they had in another run (replay of its recording); others keep theirs."""
        for host, rank in ranks.items():
            if host in self.contexts:
                self.contexts[host].rank = rank
        self._timers = [(key._replace(host_rank=ctx.rank), order, ctx, task)
                        for key, order, ctx, task in self._timers]
        heapq.heapify(self._timers)

    def _publish(self, pub: Publisher, data: bytes) -> None:
        name = pub.topic.name
        if self.keep_log:
            self.log.append(LogEntry(self.clock.now(), name, pub._ctx.host, pub.seq - 1, len(data),
                                     hashlib.sha1(data).hexdigest()))
        for tap in self.taps:
            tap(name, data)
        self._pending.append((name, data))

    def _drain(self) -> None:
        while self._pending:
            name, data = self._pending.popleft()
            for ctx in self._subscribers.get(name, ()):
                ctx._deliver(name, data)

    def inject(self, topic_name: str, data: bytes) -> None:
        """Deliver raw bytes on a topic now, as if a peer had published them (tests, replay)."""
        self._pending.append((topic_name, data))
        self._drain()

    def add(self, node: Node) -> None:
        """Start a node mid-run (a restarted host); its peers see it come up."""
        if node.host in self.contexts:
            raise ValueError(f"host {node.host!r} is already running")
        ctx = InProcContext(self, node.host)
        self.contexts[node.host] = ctx
        self.nodes.append(node)
        node.setup(ctx)
        for other in self.contexts.values():
            for host in self.contexts:
                other._host_change(host, True)
        self._drain()

    def param(self, host: str, request: dict) -> dict:
        """A parameter request to a running host (``runtime.params``), answered between ticks as the
        Zenoh runtime does: ``{"op": "get"|"dump"|"set", "key": ..., "value": ...}`` -> reply."""
        node = next((n for n in self.nodes if n.host == host and host in self.contexts), None)
        service = None if node is None else ParamService.for_node(node, self.contexts[host])
        if service is None:
            return {"ok": False, "host": host, "error": f"no host {host!r} with parameters is running "
                    f"(running: {sorted(self.contexts)})"}
        reply = service.handle(request)
        self._drain()
        return reply

    def kill(self, host: str) -> None:
        """Remove a host mid-run (fault tests): its tasks stop, its peers see it go."""
        ctx = self.contexts.pop(host)
        self._timers = [t for t in self._timers if t[2] is not ctx]
        heapq.heapify(self._timers)
        for subs in self._subscribers.values():
            if ctx in subs:
                subs.remove(ctx)
        for other in self.contexts.values():
            other._host_change(host, False)
        self._drain()

    def run(self, until_s: float, stop_when: Callable[[], bool] | None = None,
            wall_timeout_s: float | None = None) -> float:
        """Advance to ``until_s`` (or until ``stop_when()``); returns the simulated time reached."""
        return self._run(lambda key: key.due_s <= until_s, until_s, stop_when, wall_timeout_s)

    def run_through(self, step: StepKey, now_s: float) -> float:
        """Run every tick whose key is not after ``step``, then set the clock to ``now_s`` (replay)."""
        return self._run(lambda key: key <= step, now_s)

    def _run(self, runs: Callable[[StepKey], bool], until_s: float,
             stop_when: Callable[[], bool] | None = None, wall_timeout_s: float | None = None) -> float:
        started = time.monotonic()
        while self._timers and runs(self._timers[0][0]):
            key, _, ctx, task = heapq.heappop(self._timers)
            if ctx.host not in self.contexts:
                continue
            self.step = key
            self.clock.set(max(key.due_s, self.clock.now()))
            ctx._run_periodic(task)
            self._drain()
            self._schedule(ctx, task, key.task_rank)
            if stop_when is not None and stop_when():
                return self.clock.now()
            if wall_timeout_s is not None and time.monotonic() - started > wall_timeout_s:
                raise TimeoutError(f"in-process run exceeded {wall_timeout_s} s of wall time")
        self.clock.set(max(until_s, self.clock.now()))
        return self.clock.now()

    def close(self) -> None:
        for node in self.nodes:
            node.close()
