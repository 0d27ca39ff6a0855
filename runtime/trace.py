"""Message hops of one host, for latency profiling (``hcnav run --trace``, ``hcnav up --trace``).

A :class:`Tracer` attached to a node's context (``Context.enable_tracing``) records, in a bounded
buffer, every hop a message makes through that host:

| kind | when | fields |
|---|---|---|
| ``pub`` | a message reaches the wire | topic, seq, stamp |
| ``recv`` | a message is accepted by the host (after decoding and the stale check) | topic, source, seq |
| ``handler`` | a span: the subscription's handlers running on that message | topic, source, seq |
| ``task`` | a span: one tick of a periodic task | task name |
| ``mark`` | an instant a node reports itself (the robot host: a command applied at its 2 kHz tick) | name, args |

Time is the tracer's clock: the simulated clock in-process (spans then last the compute budget of
the latency-faithful mode, ``runtime.inproc.ComputeDelay``), the wall clock (UNIX seconds) over
Zenoh, so the hosts of one machine share a time base. Without a tracer nothing is recorded and the
hooks cost one attribute test. Periodic tasks faster than ``max_task_rate_hz`` (the robot's 2 kHz
control step) get no spans; their publishes are still recorded.

:func:`chrome_trace` turns the hops of several hosts into the Chrome/Perfetto "traceEvents" JSON
(``chrome://tracing``, ``ui.perfetto.dev``): one process per host, one thread per task or
subscription, complete events ("X") for spans, instant events ("i") for hops and marks, and flow
arrows ("s"/"f") from each publish to its receives.
"""

from __future__ import annotations

import json
import time
from collections import deque
from pathlib import Path
from typing import Callable, Iterable

DEFAULT_MAX_EVENTS = 500_000
TRACE_ENV = "HCNAV_TRACE"  # a daemon with this set writes its host's hops to this folder on exit


class Tracer:
    """Bounded record of one host's hops (see the module docstring). Thread-safe appends."""

    def __init__(self, host: str, now: Callable[[], float] = time.time, max_events: int = DEFAULT_MAX_EVENTS,
                 max_task_rate_hz: float = 500.0) -> None:
        if max_events < 1:
            raise ValueError(f"max_events must be positive, got {max_events}")
        self.host = host
        self.now = now
        self.max_task_rate_hz = max_task_rate_hz
        # (kind, t0_s, t1_s, track, name, args)
        self.events: deque[tuple] = deque(maxlen=max_events)
        self.recorded = 0  # including those the bounded buffer has since let go

    def _add(self, event: tuple) -> None:
        self.events.append(event)
        self.recorded += 1

    def publish(self, topic: str, seq: int, stamp_s: float, track: str) -> None:
        t = self.now()
        self._add(("pub", t, t, track, topic, {"seq": seq, "stamp_s": stamp_s}))

    def receive(self, topic: str, source: str, seq: int) -> float:
        t = self.now()
        self._add(("recv", t, t, f"rx {topic}", topic, {"source": source, "seq": seq}))
        return t

    def span(self, kind: str, track: str, name: str, t0_s: float, t1_s: float, args: dict) -> None:
        self._add((kind, t0_s, max(t0_s, t1_s), track, name, args))

    def mark(self, name: str, args: dict, track: str = "marks") -> None:
        t = self.now()
        self._add(("mark", t, t, track, name, args))

    def traces_task(self, rate_hz: float) -> bool:
        return rate_hz <= self.max_task_rate_hz

    def dump(self) -> dict:
        """The hops as plain JSON-ready data (what a daemon writes on exit, ``load_hops`` reads)."""
        return {"host": self.host, "recorded": self.recorded, "kept": len(self.events),
                "events": [list(e) for e in list(self.events)]}

    def write(self, folder: str | Path) -> Path:
        path = Path(folder) / f"{self.host}.hops.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.dump()))
        return path


def load_hops(paths: Iterable[str | Path]) -> dict[str, list[tuple]]:
    """Hops written by ``Tracer.write``, per host."""
    out: dict[str, list[tuple]] = {}
    for path in paths:
        raw = json.loads(Path(path).read_text())
        if not isinstance(raw, dict) or "host" not in raw or not isinstance(raw.get("events"), list):
            raise ValueError(f"{path}: not a hops file written by runtime.trace.Tracer")
        out.setdefault(raw["host"], []).extend(tuple(e) for e in raw["events"])
    return out


def _us(t_s: float, t0_s: float) -> float:
    return round((t_s - t0_s) * 1e6, 3)


def chrome_trace(hops: dict[str, list[tuple]], clock: str, meta: dict | None = None) -> dict:
    """Chrome/Perfetto trace JSON of the hops of several hosts (``{host: [event, ...]}``).

    Timestamps are microseconds from the earliest hop (``otherData.t0_s`` holds it in seconds of
    ``clock``, "sim" or "wall"). Flow ids link a publish to every receive of the same (source,
    topic, seq)."""
    t0 = min((e[1] for events in hops.values() for e in events), default=0.0)
    out: list[dict] = []
    flows: dict[tuple[str, str, int], int] = {}
    for host in sorted(hops):
        for kind, _, _, _, name, args in hops[host]:
            if kind == "pub":
                flows.setdefault((host, name, int(args["seq"])), len(flows) + 1)
    for pid, host in enumerate(sorted(hops), start=1):
        out.append({"ph": "M", "name": "process_name", "pid": pid, "tid": 0, "args": {"name": host}})
        tids: dict[str, int] = {}
        for kind, t0_s, t1_s, track, name, args in sorted(hops[host], key=lambda e: (e[1], -e[2])):
            if track not in tids:
                tids[track] = len(tids) + 1
                out.append({"ph": "M", "name": "thread_name", "pid": pid, "tid": tids[track], "args": {"name": track}})
            tid, ts = tids[track], _us(t0_s, t0)
            if kind in ("task", "handler"):
                out.append({"ph": "X", "cat": kind, "name": name, "pid": pid, "tid": tid, "ts": ts,
                            "dur": round(max(0.0, (t1_s - t0_s) * 1e6), 3), "args": args})
            elif kind == "pub":
                flow = flows[(host, name, int(args["seq"]))]
                out.append({"ph": "i", "s": "t", "cat": "publish", "name": f"pub {name}", "pid": pid, "tid": tid,
                            "ts": ts, "args": {"topic": name, **args}})
                out.append({"ph": "s", "cat": "msg", "name": name, "id": flow, "pid": pid, "tid": tid, "ts": ts})
            elif kind == "recv":
                out.append({"ph": "i", "s": "t", "cat": "receive", "name": f"recv {name}", "pid": pid, "tid": tid,
                            "ts": ts, "args": {"topic": name, **args}})
                flow = flows.get((args["source"], name, int(args["seq"])))
                if flow is not None:
                    out.append({"ph": "f", "bp": "e", "cat": "msg", "name": name, "id": flow, "pid": pid,
                                "tid": tid, "ts": ts})
            elif kind == "mark":
                out.append({"ph": "i", "s": "t", "cat": "mark", "name": name, "pid": pid, "tid": tid, "ts": ts,
                            "args": args})
            else:
                raise ValueError(f"unknown hop kind {kind!r}")
    return {"traceEvents": out, "displayTimeUnit": "ms",
            "otherData": {"clock": clock, "t0_s": t0, **(meta or {})}}
