"""``hcnav export-ros2 IN.mcap OUT.mcap``: an hcnav recording as a rosbag2 MCAP file.

Reads the recording's exact wire messages (the ``msgpack/<key>`` channels, in log-time order; see
``hcnav.record``), maps each one with ``ros2_gateway.mapping`` (the gateway's table, so the file
carries the topics a live ROS 2 machine sees) and writes ROS 2 CDR with ``ros2msg`` schemas
(``ros2_gateway.bag``). Log times are kept; publish times are the messages' header stamps. hcnav
topics without a ROS 2 mapping (state/robot, nav/reactive_plan, map/voxels, events, health) are
counted and left out; a message that does not decode is counted as malformed and left out.
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from mcap.reader import make_reader

from hcnav.cli import fail
import messages as m
from hcnav.record import RAW_PREFIX
from hcnav.replay import _UNREADABLE, RecordingError, read_recording
from ros2_gateway import cdr
from ros2_gateway import rmw_zenoh as rz
from ros2_gateway.bag import Ros2BagWriter
from ros2_gateway.mapping import SOURCES, Frames, MappingError, to_ros


@dataclass
class ExportSummary:
    read: int = 0
    written: Counter = field(default_factory=Counter)  # ROS 2 topic -> messages
    skipped: Counter = field(default_factory=Counter)  # hcnav topic without a mapping -> messages
    malformed: Counter = field(default_factory=Counter)  # hcnav topic -> messages that did not map


def recorded_count(path: str | Path) -> int:
    """How many wire messages the recording holds (from its summary; 0 if it has none)."""
    try:
        with open(path, "rb") as stream:
            summary = make_reader(stream).get_summary()
    except _UNREADABLE as exc:
        raise RecordingError(f"{path}: not a readable MCAP recording ({exc})") from None
    if summary is None or summary.statistics is None:
        return 0
    counts = summary.statistics.channel_message_counts
    return sum(counts.get(cid, 0) for cid, ch in summary.channels.items()
               if ch.topic.startswith(RAW_PREFIX) and ch.message_encoding == "msgpack")


def export(in_path: str | Path, out_path: str | Path, namespace: str = "/", frames: Frames = Frames(),
           progress: Callable[[int], None] | None = None) -> ExportSummary:
    """Convert ``in_path`` to ``out_path``; ``progress(n)`` after every message read."""
    if Path(in_path).resolve() == Path(out_path).resolve():
        raise ValueError("the output would overwrite the recording")
    ns = rz.namespace(namespace)
    summary = ExportSummary()
    records = read_recording(in_path)
    with Ros2BagWriter(out_path, library="hcnav export-ros2") as bag:
        for t_s, topic_name, _key, data in records:
            summary.read += 1
            if progress is not None:
                progress(1)
            if topic_name not in SOURCES:
                summary.skipped[topic_name] += 1
                continue
            try:
                env = m.decode(data, m.topic(topic_name).message)
                outputs = [(rz.fully_qualified(ns, topic), type_name, cdr.serialize(type_name, value))
                           for topic, type_name, value in to_ros(topic_name, env.body, env.header.stamp_s, frames)]
            except (m.DecodeError, MappingError, cdr.CdrError):
                summary.malformed[topic_name] += 1
                continue
            log_ns = int(round(t_s * 1e9))
            publish_ns = int(round(max(0.0, env.header.stamp_s) * 1e9))
            reliability = m.topic(topic_name).reliability
            for topic, type_name, payload in outputs:
                bag.write(topic, type_name, payload, log_ns, publish_ns, reliability)
                summary.written[topic] += 1
    return summary


def export_main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="hcnav export-ros2",
                                description="convert an hcnav MCAP recording to a rosbag2 MCAP (ROS 2 CDR)")
    p.add_argument("input", help="recording written by hcnav record or hcnav run (messages.mcap)")
    p.add_argument("output", help="rosbag2 MCAP file to write (ros2 bag play OUT.mcap)")
    p.add_argument("--namespace", default="/", help="ROS 2 namespace of the topics (default /)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    args = p.parse_args(argv)
    try:
        total = recorded_count(args.input)
        from tqdm import tqdm

        with tqdm(total=total, desc="export-ros2", unit="msg", file=sys.stderr, dynamic_ncols=True,
                  disable=args.quiet) as bar:
            summary = export(args.input, args.output, args.namespace, progress=bar.update)
    except (ValueError, OSError) as exc:
        return fail("export-ros2", exc, 2)
    written = sum(summary.written.values())
    print(f"wrote {args.output}: {written} ROS 2 messages from {summary.read} recorded")
    for topic, n in sorted(summary.written.items()):
        print(f"  {topic:<20} {n}")
    if summary.skipped:
        print("left out (no ROS 2 mapping): " + ", ".join(f"{t} {n}" for t, n in sorted(summary.skipped.items())))
    if summary.malformed:
        print("left out (malformed): " + ", ".join(f"{t} {n}" for t, n in sorted(summary.malformed.items())))
    return 0 if written else 1
