"""``hcnav export-ros2``: a short in-process recording converted to rosbag2 MCAP and read back with
rosbags (its own MCAP reader, its typestore built from the file's ros2msg schemas)."""

import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader

import messages as m
from hcnav.cli import main as cli_main
from hcnav.export_ros2 import export
from hcnav.record import McapRecorder
from ros2_gateway.mapping import ROUTES, ros_topics
from ros2_gateway.msgdefs import TYPES
from runtime.inproc import InProcessRuntime
from runtime.node import Node

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
from scene_nodes import Follower, Mapper, MovingRobot, Planner  # noqa: E402


class ClockSource(Node):
    """The sim clock topic, as robot_host publishes it under ``--clock sim`` (MovingRobot has that
    host name here)."""

    host = "ros2_gateway"

    def setup(self, ctx) -> None:
        pub = ctx.publisher("clock")
        ctx.periodic("clock", 20.0, lambda now_s: pub.put(m.Clock(sim_time_s=now_s, real_time_factor=1.0)))


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("ros2") / "run.mcap"
    runtime = InProcessRuntime([MovingRobot(), Mapper(), Follower(), Planner(), ClockSource()], start_s=100.0)
    with McapRecorder(path, json_max_hz={}) as recorder:
        recorder.attach(runtime)
        runtime.run(102.0)
        recorder.on_message("state/odom", b"\x93not an hcnav message")  # recorded as on the wire
    runtime.close()
    return path, runtime


def test_export_reads_back_with_rosbags(recording, tmp_path):
    path, runtime = recording
    out = tmp_path / "ros2.mcap"
    summary = export(path, out)
    recorded = Counter(e.topic for e in runtime.log)
    assert summary.malformed == {"state/odom": 1}
    assert set(summary.skipped) == {"state/robot", "nav/reactive_plan", "events", "health"}

    expected = Counter()
    for route in ROUTES:
        expected["/" + route.topic] += recorded[route.source]
    with AnyReader([out]) as reader:
        # topics and types are the mapping table's
        types = {c.topic: c.msgtype for c in reader.connections}
        assert types == {"/" + name: type_name for name, type_name in ros_topics().items()}
        got = Counter()
        first = {}
        for conn, log_ns, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)  # every message decodable
            got[conn.topic] += 1
            first.setdefault(conn.topic, (log_ns, msg))
    assert got == expected and all(got.values())
    assert summary.written == got

    # field by field against the recorded hcnav messages (the first of each)
    first_of = {}
    for entry in runtime.log:
        first_of.setdefault(entry.topic, entry)
    log_ns, odom = first["/odom"]
    assert log_ns == round(first_of["state/odom"].t_s * 1e9)
    assert odom.pose.pose.position.x == pytest.approx(0.5 * first_of["state/odom"].t_s)
    assert odom.header.stamp.sec == 100
    _, grid = first["/map"]
    assert (grid.info.width, grid.info.height, grid.info.resolution) == (8, 6, 0.5)
    assert list(grid.data[:8]) == [100] * 8 and grid.data[8] == 0  # row 0 obstacles, then free
    _, gm = first["/grid_map"]
    assert gm.layers == ["admissible_height", "cell_class"]
    assert np.isinf(gm.data[0].data).sum() == 6 * 8 - 6  # nothing overhead except the 2 x 3 ceiling
    _, image = first["/depth/image"]
    assert (image.height, image.width, image.encoding) == (24, 32, "32FC1")
    _, clock = first["/clock"]
    assert clock.clock.sec == 100
    _, height = first["/walking_height"]
    assert height.point.z == pytest.approx(1.3)


def test_rosbag2_channel_metadata(recording, tmp_path):
    path, _ = recording
    out = tmp_path / "ros2.mcap"
    export(path, out)
    with Reader(out) as reader:  # rosbags' rosbag2 reader: profile ros2, ros2msg schemas, QoS
        conns = {c.topic: c for c in reader.connections}
        assert conns["/depth/image"].ext.offered_qos_profiles[0].reliability.name == "BEST_EFFORT"
        assert conns["/odom"].ext.offered_qos_profiles[0].reliability.name == "RELIABLE"
        assert conns["/odom"].msgdef.data == TYPES.schema_text("nav_msgs/msg/Odometry")
    from mcap.reader import make_reader

    with open(out, "rb") as stream:
        summary = make_reader(stream).get_summary()
    for channel in summary.channels.values():
        schema = summary.schemas[channel.schema_id]
        assert channel.metadata["topic_type_hash"] == TYPES.type_hash(schema.name)
        assert (schema.encoding, channel.message_encoding) == ("ros2msg", "cdr")


def test_cli_export_with_namespace(recording, tmp_path, capsys):
    path, _ = recording
    out = tmp_path / "ns.mcap"
    assert cli_main(["export-ros2", str(path), str(out), "--namespace", "/cassie", "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "/cassie/odom" in text and "left out (malformed): state/odom 1" in text
    with AnyReader([out]) as reader:
        assert {c.topic for c in reader.connections} == {"/cassie/" + t for t in ros_topics()}
    assert cli_main(["export-ros2", str(tmp_path / "missing.mcap"), str(tmp_path / "x.mcap")]) == 2
    assert cli_main(["export-ros2", str(path), str(path)]) == 2


def test_the_documented_table_is_the_mapping():
    """docs/ros2.md's mapping table lists exactly ROUTES (and the goal topic), type for type."""
    from ros2_gateway.mapping import GOAL_TOPIC, GOAL_TYPE

    doc = (Path(__file__).resolve().parents[2] / "docs" / "ros2.md").read_text()
    rows = set()
    for line in doc.splitlines():
        cells = [c.strip().strip("`") for c in line.strip().strip("|").split("|")]
        if len(cells) == 5 and cells[2].split("`")[0].strip().count("/") == 2:
            rows.add((cells[0].split("`")[0].strip(), cells[1], cells[2].split("`")[0].strip(" ,")))
    expected = {(r.source, r.topic, r.type_name) for r in ROUTES} | {("nav/goal", GOAL_TOPIC, GOAL_TYPE)}
    assert rows == expected
