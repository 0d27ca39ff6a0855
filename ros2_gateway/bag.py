"""rosbag2-compatible MCAP: what ``ros2 bag play`` and ``ros2 bag info`` read.

Profile ``ros2``; one schema per type, encoding ``ros2msg``, the text of
:meth:`ros2_gateway.msgdefs.Registry.schema_text`; one channel per topic, message encoding ``cdr``,
with the metadata rosbag2 (Jazzy) writes: ``offered_qos_profiles`` (YAML, rosbag2's v9 form) and
``topic_type_hash`` (RIHS01). Message log and publish times are nanoseconds.
"""

from __future__ import annotations

from pathlib import Path
from typing import BinaryIO

from mcap.writer import Writer

from ros2_gateway.msgdefs import TYPES, Registry

INFINITE = "{sec: 9223372036, nsec: 854775807}"  # rmw's "infinite" duration as rosbag2 writes it


def qos_yaml(reliability: str = "reliable", depth: int = 1) -> str:
    """One offered QoS profile, as rosbag2 stores it in ``offered_qos_profiles``."""
    if reliability not in ("reliable", "best_effort"):
        raise ValueError(f"reliability {reliability!r}")
    return (f"- history: keep_last\n  depth: {depth}\n  reliability: {reliability}\n  durability: volatile\n"
            f"  deadline: {INFINITE}\n  lifespan: {INFINITE}\n  liveliness: automatic\n"
            f"  liveliness_lease_duration: {INFINITE}\n  avoid_ros_namespace_conventions: false\n")


class Ros2BagWriter:
    """Write CDR messages of ROS 2 topics to a rosbag2 MCAP file; ``close()`` finishes it."""

    def __init__(self, path: str | Path, library: str = "hcnav ros2_gateway", registry: Registry = TYPES) -> None:
        self.path = Path(path)
        self._registry = registry
        self._file: BinaryIO = open(self.path, "wb")
        self._writer = Writer(self._file)
        self._writer.start(profile="ros2", library=library)
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, tuple[int, str]] = {}
        self._seq: dict[str, int] = {}
        self.counts: dict[str, int] = {}
        self.closed = False

    def _channel(self, topic: str, type_name: str, reliability: str) -> int:
        known = self._channels.get(topic)
        if known is not None:
            if known[1] != type_name:
                raise ValueError(f"topic {topic} already has type {known[1]}, not {type_name}")
            return known[0]
        schema_id = self._schemas.get(type_name)
        if schema_id is None:
            schema_id = self._writer.register_schema(type_name, "ros2msg",
                                                     self._registry.schema_text(type_name).encode())
            self._schemas[type_name] = schema_id
        channel_id = self._writer.register_channel(topic, "cdr", schema_id, {
            "offered_qos_profiles": qos_yaml(reliability),
            "topic_type_hash": self._registry.type_hash(type_name)})
        self._channels[topic] = (channel_id, type_name)
        return channel_id

    def write(self, topic: str, type_name: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None,
              reliability: str = "reliable") -> None:
        if not topic.startswith("/"):
            raise ValueError(f"topic {topic!r}: rosbag2 topics are fully qualified (/name)")
        channel_id = self._channel(topic, type_name, reliability)
        seq = self._seq.get(topic, 0)
        self._seq[topic] = seq + 1
        self._writer.add_message(channel_id, max(0, log_time_ns), data,
                                 max(0, log_time_ns if publish_time_ns is None else publish_time_ns), seq)
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        try:
            self._writer.finish()
        finally:
            self._file.close()

    def __enter__(self) -> "Ros2BagWriter":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
