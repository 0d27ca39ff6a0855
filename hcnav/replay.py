"""Replay an MCAP recording: back onto Zenoh (``hcnav replay``) or into an in-process runtime.

Replay reads only the ``msgpack/<key>`` channels written by ``hcnav.record``: the exact wire bytes,
with their original keys, stamps and sequence numbers, in log-time order. Timing follows the log
times: over Zenoh, message i goes out at ``start + (t_i - t_0) / rate`` of the wall clock; in-process,
the runtime is advanced to each message's time and the bytes are injected (``InProcessRuntime.inject``),
so a node downstream of the recorded topics sees what it saw live. A recording of an in-process run
(``McapRecorder.attach``) also says which tick each message came from; replayed into an in-process
runtime, each message is then delivered between the same two ticks of the receiving node as live,
also when a tick and a message share a simulated time, and a deterministic node reproduces its
outputs byte for byte.

``hcnav replay`` leaves ``control/cmd`` out unless ``--topics`` names it: recorded walking commands
would fight the planner under test, and must not reach a real robot by accident.

Receivers drop a message whose (stamp, seq) is not newer than the newest seen from its source, so
replay into fresh hosts (or hosts that have not seen those sources since the recorded stamps).
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import struct
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import msgpack
from mcap.exceptions import McapError
from mcap.reader import make_reader

from hcnav.cli import fail
import messages as m
from runtime.inproc import InProcessRuntime, StepKey
from hcnav.record import RAW_PREFIX, STEP_PREFIX, parse_topics


log = logging.getLogger("hcnav.replay")
NOT_REPLAYED_BY_DEFAULT = ("control/cmd",)  # old walking commands must never reach a robot unasked
_UNREADABLE = (McapError, EOFError, struct.error)  # what the mcap reader raises on a broken file


class RecordingError(ValueError):
    """The file is not a readable hcnav MCAP recording."""


@dataclass(frozen=True)
class Recorded:
    t_s: float  # log time
    topic_name: str
    key: str
    data: bytes


def _raw_channels(reader, topics: set[str] | None, prefix: str = RAW_PREFIX) -> list[str]:
    summary = reader.get_summary()
    if summary is None:
        raise RecordingError("recording has no summary (was it finished? a recorder must close it)")
    return sorted(ch.topic for ch in summary.channels.values()
                  if ch.message_encoding == "msgpack" and ch.topic.startswith(prefix)
                  and "hcnav_topic" in ch.metadata
                  and (topics is None or ch.metadata["hcnav_topic"] in topics))


def read_recording(path: str | Path, topics: list[str] | None = None) -> Iterator[tuple[float, str, str, bytes]]:
    """Yield ``(t_s, topic_name, key, bytes)`` of the recorded wire messages in log-time order."""
    wanted = None if topics is None else set(topics)
    for name in wanted or ():
        m.topic(name)
    try:
        with open(path, "rb") as stream:
            reader = make_reader(stream)
            channels = _raw_channels(reader, wanted)
            if not channels:
                return
            for _, channel, message in reader.iter_messages(topics=channels, log_time_order=True):
                meta = channel.metadata
                yield message.log_time * 1e-9, meta["hcnav_topic"], meta["key"], message.data
    except _UNREADABLE as exc:
        raise RecordingError(f"{path}: not a readable MCAP recording ({exc})") from None


def recording_info(path: str | Path, name: str = "hcnav") -> dict[str, str]:
    """A metadata record of a recording: ``hcnav`` (robot, log_time convention) or ``hcnav.inproc``
    (host ranks of an attached recording); {} if absent."""
    try:
        with open(path, "rb") as stream:
            for record in make_reader(stream).iter_metadata():
                if record.name == name:
                    return dict(record.metadata)
    except _UNREADABLE as exc:
        raise RecordingError(f"{path}: not a readable MCAP recording ({exc})") from None
    return {}


@dataclass(frozen=True)
class Stepped:
    clock_s: float  # simulated time of the publish, when the receivers got it
    step: StepKey  # the tick it came from (or the last tick before it, for a publish between ticks)
    topic_name: str
    data: bytes


def read_steps(path: str | Path, topics: list[str] | None = None) -> list[Stepped] | None:
    """The recorded messages with their ticks, in run order; None unless every message has its step
    record (a recording of an in-process run written with ``McapRecorder.attach``)."""
    wanted = None if topics is None else set(topics)
    rows: list[Stepped] = []
    try:
        with open(path, "rb") as stream:
            reader = make_reader(stream)
            raw = _raw_channels(reader, wanted)
            steps = _raw_channels(reader, wanted, STEP_PREFIX)
            if len(steps) != len(raw):
                return None
            last: dict[str, tuple[str, bytes]] = {}  # key -> its raw message waiting for its step
            for _, channel, message in reader.iter_messages(topics=raw + steps, log_time_order=False):
                key = channel.metadata["key"]
                if channel.topic.startswith(RAW_PREFIX):
                    if key in last:
                        return None
                    last[key] = (channel.metadata["hcnav_topic"], message.data)
                    continue
                if key not in last:
                    return None
                clock_s, *step = msgpack.unpackb(message.data)
                name, data = last.pop(key)
                rows.append(Stepped(float(clock_s), StepKey(*step), name, data))
    except _UNREADABLE as exc:
        raise RecordingError(f"{path}: not a readable MCAP recording ({exc})") from None
    if last:
        return None
    order = sorted(range(len(rows)), key=lambda i: (rows[i].step, i))  # already in run order
    return [rows[i] for i in order]


def _stamp_s(data: bytes) -> float | None:
    """The header stamp of wire bytes, exactly as published (None if the bytes do not say)."""
    try:
        stamp = msgpack.unpackb(data, raw=False)["h"][2]
    except Exception:  # malformed bytes were recorded too; they keep their log time
        return None
    return float(stamp) if isinstance(stamp, (int, float)) and not isinstance(stamp, bool) else None


def replay_into(runtime: InProcessRuntime, path: str | Path, topics: list[str] | None = None,
                start_s: float | None = None) -> int:
    """Inject the recording into ``runtime`` at the recorded times; returns the messages injected.

    ``start_s=None`` keeps the recorded times: for a recording whose log time is the stamp (an
    in-process run) each message is injected at its exact header stamp, so nodes downstream stamp
    their outputs as they did live. Otherwise the first message is placed at ``start_s`` and the
    others follow at their log-time offsets.

    A recording of an in-process run made with ``McapRecorder.attach`` and replayed at its own times
    is exact: the runtime's hosts get the ranks they had in the recorded run
    (``InProcessRuntime.rank_hosts``), every message is injected right after the recorded tick it
    came from (``InProcessRuntime.run_through``), and the runtime's own ticks run in the order they
    had live, also those at the very time of a message. Otherwise the runtime's periodic tasks due at
    or before a message's time run before it is injected, so a node may see a message that shared a
    tick's time a tick later than it did live; message-driven nodes reproduce exactly either way.
    """
    stepped = read_steps(path, topics) if start_s is None else None
    recorded_delay = recording_info(path, "hcnav.compute_delay").get("json")
    if recorded_delay is not None:
        mine = None if runtime.compute_delay is None else runtime.compute_delay.describe()
        if json.loads(recorded_delay) != mine:
            log.warning("%s was recorded with compute delays %s, this runtime has %s: the replayed hosts "
                        "will not reproduce the recorded outputs (give the runtime the same ComputeDelay)",
                        path, recorded_delay, json.dumps(mine))
    if stepped:
        runtime.rank_hosts({host: int(rank) for host, rank in recording_info(path, "hcnav.inproc").items()})
        for rec in stepped:
            runtime.run_through(rec.step, rec.clock_s)
            runtime.inject(rec.topic_name, rec.data)
        return len(stepped)
    exact = start_s is None and recording_info(path).get("log_time") == "stamp"
    shift = None
    count = 0
    for t_s, name, _key, data in read_recording(path, topics):
        if shift is None:
            shift = 0.0 if start_s is None else start_s - t_s
        when = _stamp_s(data) if exact else None
        runtime.run(t_s + shift if when is None else when)
        runtime.inject(name, data)
        count += 1
    return count


def replay_topics(text: str | None) -> list[str]:
    """Topics ``hcnav replay --topics TEXT`` publishes: those named, else all but control/cmd."""
    named = parse_topics(text)
    if named is not None:
        return named
    return [name for name in m.TOPICS if name not in NOT_REPLAYED_BY_DEFAULT]


def replay_main(argv: list[str]) -> int:
    """``hcnav replay FILE.mcap [--rate R] [--topics a,b] [--port-base N]``."""
    from hcnav.operator_tools import operator_session, wait_for_peers
    from runtime.zenoh_runtime import declare_publisher, put

    p = argparse.ArgumentParser(prog="hcnav replay", description="publish an MCAP recording onto Zenoh")
    p.add_argument("file", help="recording written by hcnav record")
    p.add_argument("--rate", type=float, default=1.0, help="time scale: 2 = twice as fast (default 1)")
    p.add_argument("--topics", default=None,
                   help="comma-separated topic names (default: all but control/cmd; name it to replay it)")
    p.add_argument("--port-base", type=int, default=None, help="loopback layout starting at this port")
    p.add_argument("--config", default=None, help="operator Zenoh config (JSON5)")
    args = p.parse_args(argv)
    try:
        topics = replay_topics(args.topics)
        if not args.rate > 0:
            raise ValueError(f"--rate must be positive, got {args.rate}")
        records = [Recorded(*r) for r in read_recording(args.file, topics)]
    except (ValueError, OSError) as exc:
        return fail("replay", exc, 2)
    if not records:
        return fail("replay", f"no recorded messages in {args.file}", 1)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    session = operator_session(args.port_base, args.config)
    sent = 0
    try:
        pubs = {}
        for rec in records:
            if rec.key not in pubs:
                pubs[rec.key] = declare_publisher(session, m.topic(rec.topic_name), rec.key)
        if not wait_for_peers(session):
            return fail("replay", "no hcnav host reachable; nothing sent", 1)
        time.sleep(0.3)  # let subscriptions propagate after the link comes up
        span_s = (records[-1].t_s - records[0].t_s) / args.rate
        print(f"replaying {len(records)} messages on {len(pubs)} keys over {span_s:.1f} s", flush=True)
        t0, wall0 = records[0].t_s, time.monotonic()
        for rec in records:
            wait_s = wall0 + (rec.t_s - t0) / args.rate - time.monotonic()
            if wait_s > 0 and stop.wait(wait_s):
                break
            if stop.is_set():
                break
            put(pubs[rec.key], rec.data)
            sent += 1
        time.sleep(0.2)  # let the last samples leave before the session closes
        for pub in pubs.values():
            pub.undeclare()
    finally:
        session.close()
    print(f"sent {sent} of {len(records)} messages")
    return 0 if sent == len(records) else 1


if __name__ == "__main__":
    sys.exit(replay_main(sys.argv[1:]))
