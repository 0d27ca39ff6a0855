"""Probe nodes: synthetic traffic at a declared rate and a recorder of what arrives.

Used by the transport tests and the bus benchmark to measure rates and latency between processes
without any host logic in the way. Samples come from ``messages.samples``.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from runtime.node import Context, Node
from messages.samples import sample_messages


class ProbePublisher(Node):
    """Publishes the sample message of each topic at its rate (topic name -> Hz)."""

    def __init__(self, host: str, topics_hz: dict[str, float], depth_shape: tuple = (120, 212)) -> None:
        self.host = host
        self.topics_hz = topics_hz
        self.depth_shape = depth_shape

    def setup(self, ctx: Context) -> None:
        samples = sample_messages(depth_shape=tuple(self.depth_shape))
        for name, rate in self.topics_hz.items():
            pub = ctx.publisher(name)
            msg = samples[pub.topic.message.SCHEMA]
            ctx.periodic(f"probe/{name}", rate, lambda now, pub=pub, msg=msg: pub.put(msg))


class ProbeRecorder(Node):
    """Records wall-clock arrival times per topic and host liveliness; writes JSON on close."""

    def __init__(self, host: str, topics: list[str], out_path: str) -> None:
        self.host = host
        self.topics = topics
        self.out_path = out_path

    def setup(self, ctx: Context) -> None:
        self._ctx = ctx
        self.arrivals: dict[str, list[float]] = {name: [] for name in self.topics}
        for name in self.topics:
            ctx.subscribe(name, lambda msg, head, name=name: self.arrivals[name].append(time.time()))
        self.hosts_seen: list[tuple[float, str, bool]] = []
        ctx.on_hosts(lambda host, alive: self.hosts_seen.append((time.time(), host, alive)))

    def close(self) -> None:
        latency = getattr(self._ctx, "latency", None)
        report = {
            "arrivals": self.arrivals,
            "hosts_seen": self.hosts_seen,
            "counters": self._ctx.stats.counters,
            "latency_s": {k: list(v) for k, v in latency.samples.items()} if latency else {},
        }
        Path(self.out_path).write_text(json.dumps(report))


def observed_rate_hz(arrivals: list[float], skip_s: float = 0.5) -> float:
    """Rate over the arrivals after the first ``skip_s`` seconds (discovery settles)."""
    if len(arrivals) < 3:
        return 0.0
    t0 = arrivals[0] + skip_s
    kept = [t for t in arrivals if t >= t0]
    if len(kept) < 2:
        return 0.0
    return (len(kept) - 1) / (kept[-1] - kept[0])

