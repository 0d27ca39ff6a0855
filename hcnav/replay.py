"""Replay an MCAP recording: back onto Zenoh (``hcnav replay``) or into an in-process runtime.

Replay reads only the ``msgpack/<key>`` channels written by ``hcnav.record``: the exact wire bytes,
with their original keys, stamps and sequence numbers, in log-time order. Timing follows the log
times: over Zenoh, message i goes out at ``start + (t_i - t_0) / rate`` of the wall clock; in-process,
the runtime is advanced to each message's time and the bytes are injected (``InProcessRuntime.inject``),
so a node downstream of the recorded topics sees what it saw live.

``hcnav replay`` leaves ``control/cmd`` out unless ``--topics`` names it: recorded walking commands
would fight the planner under test, and must not reach a real robot by accident.

Receivers drop a message whose (stamp, seq) is not newer than the newest seen from its source, so
replay into fresh hosts (or hosts that have not seen those sources since the recorded stamps).
"""

from __future__ import annotations

import argparse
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

import messages as m
from hcnav.inproc import InProcessRuntime
from hcnav.record import RAW_PREFIX, parse_topics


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


def _raw_channels(reader, topics: set[str] | None) -> list[str]:
    summary = reader.get_summary()
    if summary is None:
        raise RecordingError("recording has no summary (was it finished? a recorder must close it)")
    return sorted(ch.topic for ch in summary.channels.values()
                  if ch.message_encoding == "msgpack" and ch.topic.startswith(RAW_PREFIX)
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


def recording_info(path: str | Path) -> dict[str, str]:
    """The ``hcnav`` metadata record of a recording (robot, log_time convention); {} if absent."""
    try:
        with open(path, "rb") as stream:
            for record in make_reader(stream).iter_metadata():
                if record.name == "hcnav":
                    return dict(record.metadata)
    except _UNREADABLE as exc:
        raise RecordingError(f"{path}: not a readable MCAP recording ({exc})") from None
    return {}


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

    Periodic tasks of the runtime due at or before a message's time run before it is injected. Live,
    a tick and a message at exactly the same simulated time ran in the heap order of that run, which
    replay cannot know; a node whose ticks coincide exactly with recorded stamps (all tasks start at
    the same time, for instance) may therefore see one message a tick later than it did live.
    Message-driven nodes reproduce exactly.
    """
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
    from hcnav.zenoh_runtime import declare_publisher, put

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
        print(f"hcnav replay: {exc}", file=sys.stderr)
        return 2
    if not records:
        print(f"hcnav replay: no recorded messages in {args.file}", file=sys.stderr)
        return 1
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
            print("hcnav replay: no hcnav host reachable; nothing sent", file=sys.stderr)
            return 1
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
