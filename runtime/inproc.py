"""The in-process runtime: several nodes in one process, in lockstep on a simulated clock.

Time jumps from one periodic deadline to the next, as fast as the CPU allows. Messages go through
the real codec and are delivered in publish order before time advances, so a run is deterministic:
the same nodes with the same seeds give the same message log. This is what tests and offline
sweeps drive; the Zenoh runtime runs the same nodes one process per host.

The message log (``log``, one ``LogEntry`` per message published: time, topic, source, sequence,
size, sha1 of the bytes) is a ring buffer of the newest ``log_max_entries`` (default
``LOG_MAX_ENTRIES``: 4.3 minutes of simulated time of the three hosts at their topic rates, ~390
messages/s, ~31 MB at ~310 bytes an entry): tests compare and count it; a long run that does not
read it (``hcnav run --inproc``, ``benchmarks/soak.py``) passes ``keep_log=False``. Unbounded, it
grew by ~7 MB per simulated minute.

Order at equal simulated times. Periodic tasks run in the order of their :class:`StepKey`: due time,
then the time the task was scheduled (the task that has waited longest, i.e. the slower one, goes
first), then the host's registration order, then the task's creation order within its host. The
messages a task publishes are delivered (with everything their handlers publish) before the next
task runs. ``step`` is the key of the task that ran last; a recorder attached to the runtime writes
it next to every message, so a replay can put recorded messages between a node's ticks exactly where
they were (``hcnav.replay.replay_into``).

Latency-faithful mode (``compute_delay=ComputeDelay(...)``). Lockstep alone makes every computation
free: a 150 ms solve costs no simulated time. With a :class:`ComputeDelay`, a periodic task or a
subscription's handlers that have a budget b there (a fixed number of seconds per run, or with
``measured=True`` the wall time the run really took) keep their host busy from t to t + b, as one
thread does on the robot's computer:

- what the run publishes reaches the wire at t + b, stamped t + b (the publish and its step record
  carry the release, see below);
- while its host is busy nothing else of that host runs: messages for it wait in an inbox (for a
  latest-only topic only the newest, as over Zenoh) and are handled when it is free, then the ticks
  it missed run, late; a task whose budget exceeds its period runs at the slower rate, its skipped
  deadlines counted as overruns (``Periodic.finish``);
- a task's tick that publishes nothing is free with fixed budgets (it returned early: no goal yet,
  nothing observed yet); handlers always cost their budget;
- the end of a run is a step of its own in the tick order, ``StepKey(t + b, t, host, rank)`` (rank
  of the task, or -1 - the index of the topic among the host's subscriptions for handlers), so a
  run with fixed budgets is as deterministic as one without, and its recording replays exactly
  into a runtime with the same ``ComputeDelay``.

Tasks and handlers without a budget cost nothing, as before; ``compute_delay=None`` is the plain
lockstep runtime.
"""

from __future__ import annotations

import hashlib
import heapq
import math
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Mapping, NamedTuple

import messages as m
from runtime.clock import ManualClock
from runtime.node import Context, Node, Publisher, _Subscription
from runtime.params import ParamService
from runtime.rate import Periodic
from runtime.trace import DEFAULT_MAX_EVENTS, Tracer


class StepKey(NamedTuple):
    """Where a periodic tick sits in a run; ticks run in increasing key order."""

    due_s: float
    scheduled_s: float  # simulated time at which the tick was scheduled (the task's previous tick)
    host_rank: int  # registration order of the host in the runtime
    task_rank: int  # creation order of the task within its host (its health task is 0)


BEFORE_FIRST_STEP = -1  # host_rank/task_rank of ``step`` before any task has run


LOG_MAX_ENTRIES = 100_000  # the message log's ring buffer (~390 messages per simulated second)


@dataclass(frozen=True)
class LogEntry:
    t_s: float
    topic: str
    source: str
    seq: int
    size: int
    digest: str  # sha1 of the wire bytes


@dataclass(frozen=True)
class ComputeDelay:
    """Compute budgets of the latency-faithful mode (module docstring), in seconds per run.

    ``tasks`` maps (host, periodic task name) and ``handlers`` (host, topic) to a budget; with
    ``measured`` those same tasks and handlers cost the wall time each run took instead (not
    deterministic)."""

    tasks: Mapping[tuple[str, str], float] = field(default_factory=dict)
    handlers: Mapping[tuple[str, str], float] = field(default_factory=dict)
    measured: bool = False

    def __post_init__(self) -> None:
        for table in (self.tasks, self.handlers):
            for key, budget in table.items():
                if not (isinstance(key, tuple) and len(key) == 2 and all(isinstance(k, str) for k in key)):
                    raise ValueError(f"compute budget key {key!r}: expected (host, name)")
                if isinstance(budget, bool) or not isinstance(budget, (int, float)) or not (
                        math.isfinite(budget) and 0.0 <= budget <= 60.0):
                    raise ValueError(f"compute budget {key[0]}/{key[1]}: expected seconds in [0, 60], got {budget!r}")

    @staticmethod
    def from_specs(specs: Iterable[str], measured: bool = False,
                   base: "ComputeDelay | None" = None) -> "ComputeDelay":
        """Budgets from ``HOST/TASK=SECONDS`` or ``HOST/TOPIC=SECONDS`` texts over ``base``."""
        tasks = dict(base.tasks) if base else {}
        handlers = dict(base.handlers) if base else {}
        for spec in specs:
            name, sep, value = spec.partition("=")
            host, slash, what = name.strip().partition("/")
            try:
                budget = float(value)
            except ValueError:
                budget = math.nan
            if not (sep and slash and host and what) or not math.isfinite(budget):
                raise ValueError(f"compute budget {spec!r}: expected HOST/TASK=SECONDS or HOST/TOPIC=SECONDS")
            (handlers if what in m.TOPICS else tasks)[(host, what)] = budget
        return ComputeDelay(tasks, handlers, measured)

    def budget(self, host: str, kind: str, name: str) -> float | None:
        table = self.tasks if kind == "task" else self.handlers
        budget = table.get((host, name))
        return budget if budget is not None and budget > 0.0 else None

    def describe(self) -> dict:
        """JSON-ready form (result.json, recording metadata)."""
        return {"measured": self.measured,
                "tasks_s": {f"{h}/{n}": b for (h, n), b in sorted(self.tasks.items())},
                "handlers_s": {f"{h}/{n}": b for (h, n), b in sorted(self.handlers.items())}}


@dataclass
class _Job:
    """A budgeted run in progress: its outputs wait in ``outbox`` until ``end_s``."""

    kind: str
    name: str
    rank: int
    start_s: float
    budget_s: float | None  # None: measured
    wall0: float
    outbox: list = field(default_factory=list)  # (publisher, bytes, seq)
    end_s: float = math.inf

    def now_s(self) -> float:
        """Simulated time in the run: its start plus the budget (or the wall time spent so far)."""
        return self.start_s + (self.budget_s if self.budget_s is not None else time.perf_counter() - self.wall0)


class InProcContext(Context):
    def __init__(self, runtime: "InProcessRuntime", host: str) -> None:
        self._runtime = runtime
        self.rank = runtime._next_rank
        runtime._next_rank += 1
        self._job: _Job | None = None  # the budgeted run executing now
        self._busy: _Job | None = None  # the budgeted run whose outputs are not out yet
        self._inbox: list[list] = []  # [topic, data, faults] arrived while busy
        self._waiting: list[Periodic] = []  # ticks due while busy
        self._running: Periodic | None = None
        super().__init__(host, runtime.robot, runtime.clock, runtime.health_rate_hz)
        if runtime.trace:
            self.enable_tracing(Tracer(host, self._trace_now, runtime.trace_max_events))

    def _declare_publisher(self, pub: Publisher) -> None:
        pass

    def _declare_subscriber(self, sub: _Subscription) -> None:
        self._runtime._subscribers.setdefault(sub.topic.name, []).append(self)

    def _send(self, pub: Publisher, data: bytes) -> None:
        if self._job is not None:
            self._job.outbox.append((pub, data, pub.seq - 1))
        else:
            self._runtime._publish(pub, data)

    def periodic(self, name: str, rate_hz: float, callback: Callable[[float], None]) -> Periodic:
        task = super().periodic(name, rate_hz, callback)
        self._runtime._schedule(self, task, len(self.periodics) - 1)
        return task

    # -- the latency-faithful mode -------------------------------------------------------------
    def _stamp_s(self) -> float:
        job = self._job
        return self.clock.now() if job is None else job.now_s()

    def _trace_now(self) -> float:
        """The trace's clock: the simulated time, in a budgeted run its end (its start for a tick
        that has published nothing, which stays free)."""
        job = self._job
        if job is None or (job.kind == "task" and job.budget_s is not None and not job.outbox):
            return self.clock.now()
        return job.now_s()

    def _run_periodic(self, task: Periodic) -> None:
        self._running = task
        try:
            super()._run_periodic(task)
        finally:
            self._running = None

    def _job_begin(self, kind: str, name: str) -> Any:
        delay = self._runtime.compute_delay
        if delay is None or self._job is not None:
            return None
        budget = delay.budget(self.host, kind, name)
        if budget is None:
            return None
        if kind == "task":
            rank = self.periodics.index(self._running) if self._running is not None else 0
        else:
            rank = -1 - sorted(self._subs).index(name)
        self._job = _Job(kind, name, rank, self.clock.now(), None if delay.measured else budget, time.perf_counter())
        return self._job

    def _job_end(self, job: Any) -> float:
        if job is None:
            return self.clock.now()
        self._job = None
        if job.kind == "task" and job.budget_s is not None and not job.outbox:
            return self.clock.now()  # a tick that published nothing returned early: free
        job.end_s = job.now_s()
        self._busy = job
        self._runtime._hold(self, job)
        return job.end_s

    def _deliver(self, topic_name: str, data: bytes, faults: bool = True) -> None:
        if self._busy is None:
            super()._deliver(topic_name, data, faults)
            return
        sub = self._subs.get(topic_name)
        if sub is None:
            return
        if sub.topic.latest_only:
            for entry in self._inbox:
                if entry[0] == topic_name:
                    entry[1], entry[2] = data, faults
                    return
        self._inbox.append([topic_name, data, faults])

    def _free(self) -> list[Periodic]:
        """The busy run is over: handle what arrived meanwhile (until a handler makes the host busy
        again); returns the ticks to run now (none while busy again)."""
        self._busy = None
        while self._inbox and self._busy is None:
            topic_name, data, faults = self._inbox.pop(0)
            super()._deliver(topic_name, data, faults)
        if self._busy is not None:
            return []
        waiting, self._waiting = self._waiting, []
        return waiting


class InProcessRuntime:
    def __init__(self, nodes: Iterable[Node], robot: str = "cassie", start_s: float = 0.0,
                 health_rate_hz: float | None = 1.0, keep_log: bool = True,
                 compute_delay: ComputeDelay | None = None, trace: bool = False,
                 trace_max_events: int = DEFAULT_MAX_EVENTS, log_max_entries: int = LOG_MAX_ENTRIES) -> None:
        if not (isinstance(log_max_entries, int) and log_max_entries >= 1):
            raise ValueError(f"log_max_entries must be an integer >= 1, got {log_max_entries!r}")
        self.robot = robot
        self.compute_delay = compute_delay
        self.trace = trace  # record every host's hops (runtime.trace) on the simulated clock
        self.trace_max_events = trace_max_events
        self.clock = ManualClock(start_s)
        self.health_rate_hz = health_rate_hz
        self.keep_log = keep_log
        self.log: deque[LogEntry] = deque(maxlen=log_max_entries)  # the newest messages, oldest first
        self.taps: list[Callable[[str, bytes], None]] = []  # observers of every message
        self._subscribers: dict[str, list[InProcContext]] = {}
        self._timers: list[tuple[StepKey, int, InProcContext, Periodic | _Job]] = []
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

    def _schedule(self, ctx: InProcContext, task: Periodic | _Job, rank: int, due_s: float | None = None,
                  scheduled_s: float | None = None) -> None:
        self._order += 1
        key = StepKey(task.next_s if due_s is None else due_s,
                      self.clock.now() if scheduled_s is None else scheduled_s, ctx.rank, rank)
        heapq.heappush(self._timers, (key, self._order, ctx, task))

    def _hold(self, ctx: InProcContext, job: _Job) -> None:
        """A budgeted run ended in simulated time at ``job.end_s``: its release is a step."""
        self._schedule(ctx, job, job.rank, job.end_s, job.start_s)

    @property
    def tracers(self) -> dict[str, Tracer]:
        return {host: ctx.tracer for host, ctx in self.contexts.items() if ctx.tracer is not None}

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

    def _publish(self, pub: Publisher, data: bytes, seq: int | None = None) -> None:
        name = pub.topic.name
        if self.keep_log:
            self.log.append(LogEntry(self.clock.now(), name, pub._ctx.host, pub.seq - 1 if seq is None else seq, len(data),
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
            if isinstance(task, _Job):
                self._release(key, ctx, task)
            elif ctx._busy is not None:  # its host is computing: the tick runs when it is free
                ctx._waiting.append(task)
                continue
            else:
                self.step = key
                self.clock.set(max(key.due_s, self.clock.now()))
                ctx._run_periodic(task)
                self._drain()
                if ctx._busy is not None:
                    ctx._waiting.append(task)
                else:
                    self._schedule(ctx, task, key.task_rank)
            if stop_when is not None and stop_when():
                return self.clock.now()
            if wall_timeout_s is not None and time.monotonic() - started > wall_timeout_s:
                raise TimeoutError(f"in-process run exceeded {wall_timeout_s} s of wall time")
        self.clock.set(max(until_s, self.clock.now()))
        return self.clock.now()

    def _release(self, key: StepKey, ctx: InProcContext, job: _Job) -> None:
        """The end of a budgeted run: its outputs go out, the host handles what waited for it."""
        self.step = key
        self.clock.set(max(key.due_s, self.clock.now()))
        for pub, data, seq in job.outbox:
            self._publish(pub, data, seq)
        self._drain()
        now = self.clock.now()
        for task in ctx._free():
            self._schedule(ctx, task, ctx.periodics.index(task), max(task.next_s, now), now)
        self._drain()

    def close(self) -> None:
        for node in self.nodes:
            node.close()
