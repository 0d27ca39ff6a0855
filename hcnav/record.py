"""Record hcnav traffic to MCAP: ``hcnav record`` and the in-process tap.

One recording holds, per Zenoh key (one key per topic; ``health`` has one per host):

| MCAP channel topic | message_encoding | schema | content |
|---|---|---|---|
| ``<key>`` e.g. ``hcnav/cassie/map/grid`` | ``json`` | ``jsonschema`` named after the message (``hcnav.MapGrid``) | display copy, see ``hcnav.mcap_schema`` |
| ``msgpack/<key>`` | ``msgpack`` | none (self-describing) | the exact wire bytes, what replay publishes |
| ``inproc_step/<key>`` | ``msgpack`` | none | in-process runs only (``attach``): for each wire message, ``[clock_s, due_s, scheduled_s, host_rank, task_rank]``, the simulated time it was published and the ``StepKey`` of the tick it came from |

Channel metadata names the topic (``hcnav_topic``), the Zenoh key (``key``) and the message schema.
A file metadata record ``hcnav`` holds the robot id and the log-time convention; an attached
recording adds ``hcnav.inproc`` with each host's rank in the runtime (``InProcessRuntime.host_ranks``).
The step records let a replay interleave recorded messages with a node's periodic ticks exactly as the
runtime did (``hcnav.replay.replay_into``).

Log time (what viewers and replay order by):
- ``"stamp"`` (in-process runs): the message's publish stamp, the simulated clock; deterministic.
- ``"receive"`` (``hcnav record`` over Zenoh): the recorder's wall-clock receive time, because stamps
  may be simulation time or come from hosts whose clocks differ.
Publish time is always the header stamp; sequence is the header seq (mod 2^32). Negative stamps are
written as time 0. Bytes that do not decode are still written to the msgpack channel (the recording
shows what was on the wire) and counted in ``malformed``; they get no JSON copy.

JSON copies of a topic may be rate-limited (``json_max_hz``; by default depth frames at 2 Hz, since a
depth frame costs ~20 ms to print as JSON); the msgpack channel keeps every message.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Callable

import msgpack
import zenoh
from mcap.writer import Writer

import messages as m
from hcnav.mcap_schema import json_schema_bytes, message_json_bytes

LOG_TIME_MODES = ("stamp", "receive")
DEFAULT_JSON_MAX_HZ = {"sensors/depth": 2.0}
RAW_PREFIX = "msgpack/"
STEP_PREFIX = "inproc_step/"
PROFILE = "hcnav"


def _ns(seconds: float) -> int:
    return max(0, int(round(seconds * 1e9)))


class McapRecorder:
    """Writes hcnav messages to an MCAP file. Use ``on_message`` as an ``InProcessRuntime`` tap.

    ``topics``: topic names to keep (None = all). Call ``close()`` (or use ``with``) to finish the
    file; an unfinished MCAP has no summary and most readers refuse it.
    """

    def __init__(self, path: str | Path, *, robot: str = "cassie", log_time: str = "stamp",
                 topics: list[str] | None = None, json_max_hz: dict[str, float] | None = None,
                 wall_clock: Callable[[], float] = time.time) -> None:
        if log_time not in LOG_TIME_MODES:
            raise ValueError(f"log_time {log_time!r} is not one of {LOG_TIME_MODES}")
        for name in topics or ():
            m.topic(name)  # raises KeyError naming the unknown topic
        limits = DEFAULT_JSON_MAX_HZ if json_max_hz is None else json_max_hz
        for name, hz in limits.items():
            if not hz > 0:
                raise ValueError(f"json_max_hz[{name!r}] must be positive, got {hz}")
        self.path = Path(path)
        self.robot = robot
        self.log_time = log_time
        self.topics = None if topics is None else set(topics)
        self.json_max_hz = dict(limits)
        self._wall_clock = wall_clock
        self._lock = threading.Lock()
        self._file = open(self.path, "wb")
        self._writer = Writer(self._file)
        self._writer.start(profile=PROFILE, library="hcnav.record")
        self._writer.add_metadata("hcnav", {"robot": robot, "log_time": log_time,
                                            "json_max_hz": repr(self.json_max_hz)})
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, tuple[int, int]] = {}  # key -> (json channel, msgpack channel)
        self._last_json_s: dict[str, float] = {}
        self._last_log_ns = 0
        self.counts: dict[str, int] = {}
        self.malformed = 0
        self.closed = False
        self._runtime = None  # an attached InProcessRuntime: step records are written

    def attach(self, runtime) -> None:
        """Record every message of an ``InProcessRuntime``, with the tick each one came from."""
        if self._runtime is not None:
            raise ValueError("recorder is already attached to a runtime")
        self._runtime = runtime
        runtime.taps.append(self.on_message)

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """A file metadata record (``hcnav.compute_delay``: the in-process run's compute budgets)."""
        with self._lock:
            if not self.closed:
                self._writer.add_metadata(name, data)

    # --- writing --------------------------------------------------------------------------
    def on_message(self, topic_name: str, data: bytes, key: str | None = None,
                   receive_s: float | None = None) -> None:
        """Record one message of ``topic_name``; ``key`` defaults to the topic's key for this robot."""
        if self.topics is not None and topic_name not in self.topics:
            return
        topic = m.topic(topic_name)
        try:
            env = m.decode(data, topic.message)
        except m.DecodeError:
            env = None
        if key is None:
            host = env.header.source if env is not None and "{host}" in topic.key_template else "unknown"
            key = topic.key(self.robot, host=host)
        with self._lock:
            if self.closed:
                return
            self._write(topic, key, data, env, receive_s)

    def _write(self, topic: m.Topic, key: str, data: bytes, env: m.Envelope | None,
               receive_s: float | None) -> None:
        json_id, raw_id, step_id = self._channel_ids(topic, key)
        if self.log_time == "receive":
            log_ns = _ns(self._wall_clock() if receive_s is None else receive_s)
        elif env is not None:
            log_ns = _ns(env.header.stamp_s)
        else:
            log_ns = self._last_log_ns
        self._last_log_ns = max(self._last_log_ns, log_ns)
        publish_ns = log_ns if env is None else _ns(env.header.stamp_s)
        seq = 0 if env is None else env.header.seq & 0xFFFFFFFF
        self._writer.add_message(raw_id, log_ns, bytes(data), publish_ns, seq)
        if self._runtime is not None:
            step = self._runtime.step
            self._writer.add_message(step_id, log_ns, msgpack.packb([self._runtime.clock.now(), *step]),
                                     publish_ns, seq)
        if env is None:
            self.malformed += 1
            return
        if self._json_due(topic.name, key, log_ns * 1e-9):
            self._writer.add_message(json_id, log_ns, message_json_bytes(env), publish_ns, seq)
        self.counts[key] = self.counts.get(key, 0) + 1

    def _json_due(self, topic_name: str, key: str, t_s: float) -> bool:
        hz = self.json_max_hz.get(topic_name)
        if hz is None:
            return True
        last = self._last_json_s.get(key)
        if last is not None and t_s - last < 1.0 / hz:
            return False
        self._last_json_s[key] = t_s
        return True

    def _channel_ids(self, topic: m.Topic, key: str) -> tuple[int, int, int | None]:
        ids = self._channels.get(key)
        if ids is not None:
            return ids
        cls = topic.message
        schema_id = self._schemas.get(cls.SCHEMA)
        if schema_id is None:
            schema_id = self._writer.register_schema(cls.SCHEMA, "jsonschema", json_schema_bytes(cls))
            self._schemas[cls.SCHEMA] = schema_id
        meta = {"hcnav_topic": topic.name, "key": key, "schema": cls.SCHEMA, "version": str(cls.VERSION)}
        json_id = self._writer.register_channel(key, "json", schema_id, {**meta, "copy": "display"})
        raw_id = self._writer.register_channel(RAW_PREFIX + key, "msgpack", 0, {**meta, "copy": "exact"})
        step_id = None
        if self._runtime is not None:
            step_id = self._writer.register_channel(STEP_PREFIX + key, "msgpack", 0, {**meta, "copy": "step"})
        self._channels[key] = (json_id, raw_id, step_id)
        return self._channels[key]

    def close(self) -> None:
        with self._lock:
            if self.closed:
                return
            self.closed = True
            try:
                if self._runtime is not None:
                    self._writer.add_metadata("hcnav.inproc", {
                        host: str(rank) for host, rank in self._runtime.host_ranks.items()})
                self._writer.finish()
            finally:
                self._file.close()

    def __enter__(self) -> "McapRecorder":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# --- hcnav record over Zenoh ---------------------------------------------------------------
class KeyResolver:
    """Zenoh key -> topic name, from the topic table (cached; None for keys outside it)."""

    def __init__(self, robot: str) -> None:
        self._patterns = [(zenoh.KeyExpr(t.key_template.format(robot=robot, host="*")), t.name)
                          for t in m.TOPICS.values()]
        self._cache: dict[str, str | None] = {}

    def __call__(self, key: str) -> str | None:
        if key not in self._cache:
            expr = zenoh.KeyExpr(key)
            self._cache[key] = next((name for pattern, name in self._patterns
                                     if pattern.intersects(expr)), None)
        return self._cache[key]


def parse_topics(text: str | None) -> list[str] | None:
    if not text:
        return None
    names = [name.strip() for name in text.split(",") if name.strip()]
    for name in names:
        if name not in m.TOPICS:
            raise ValueError(f"unknown topic {name!r}; known: {', '.join(sorted(m.TOPICS))}")
    return names


def record_main(argv: list[str]) -> int:
    """``hcnav record [--out FILE.mcap] [--topics a,b] [--duration S] [--port-base N]``."""
    from hcnav.operator_tools import operator_session, wait_for_peers

    p = argparse.ArgumentParser(prog="hcnav record", description="record hcnav topics to MCAP")
    p.add_argument("--out", default=None, help="output file (default hcnav-YYYYmmdd-HHMMSS.mcap)")
    p.add_argument("--topics", default=None, help="comma-separated topic names (default: all)")
    p.add_argument("--duration", type=float, default=None, help="stop after S seconds (default: Ctrl-C)")
    p.add_argument("--depth-json-hz", type=float, default=2.0,
                   help="rate of JSON display copies of depth frames (msgpack keeps all; default 2)")
    p.add_argument("--robot-id", default="cassie")
    p.add_argument("--port-base", type=int, default=None, help="loopback layout starting at this port")
    p.add_argument("--config", default=None, help="operator Zenoh config (JSON5)")
    args = p.parse_args(argv)
    try:
        topics = parse_topics(args.topics)
        if args.duration is not None and not args.duration > 0:
            raise ValueError(f"--duration must be positive, got {args.duration}")
    except ValueError as exc:
        p.error(str(exc))
    out = args.out or time.strftime("hcnav-%Y%m%d-%H%M%S.mcap")
    recorder = McapRecorder(out, robot=args.robot_id, log_time="receive", topics=topics,
                            json_max_hz={"sensors/depth": args.depth_json_hz})
    resolve = KeyResolver(args.robot_id)
    stop = threading.Event()
    skipped = [0]

    def on_sample(sample: zenoh.Sample) -> None:
        now = time.time()
        key = str(sample.key_expr)
        name = resolve(key)
        if name is None:
            skipped[0] += 1
            return
        recorder.on_message(name, sample.payload.to_bytes(), key=key, receive_s=now)

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    session = operator_session(args.port_base, args.config)
    try:
        sub = session.declare_subscriber(f"hcnav/{args.robot_id}/**", on_sample)
        peers = wait_for_peers(session)
        hint = "" if peers else "; none yet: is a host running, is --port-base right?"
        print(f"recording hcnav/{args.robot_id}/** to {out} ({peers} peer(s){hint})", flush=True)
        stop.wait(args.duration)
        sub.undeclare()
    finally:
        session.close()
        recorder.close()
    total = sum(recorder.counts.values())
    print(f"wrote {total} messages on {len(recorder.counts)} keys to {out}"
          f" ({recorder.malformed} malformed, {skipped[0]} outside the topic table)")
    for key in sorted(recorder.counts):
        print(f"  {key:44} {recorder.counts[key]:8d}")
    return 0


if __name__ == "__main__":
    sys.exit(record_main(sys.argv[1:]))
