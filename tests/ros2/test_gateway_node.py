"""The gateway node under the in-process runtime (its ROS 2 side a Zenoh session with no links):
goal handling on the node's thread, and bad settings refused before anything starts."""

import argparse
import dataclasses

import pytest

import messages as m
from ros2_gateway.daemon import make_node
from ros2_gateway.node import Ros2GatewayNode
from ros2_gateway.params import GatewayParams
from runtime.config import HostConfig
from runtime.inproc import InProcessRuntime
from runtime.node import Node
from tests.ros2.gateway_helpers import pose_stamped_cdr

ISOLATED = {"mode": "peer", "listen": {"endpoints": []}, "connect": {"endpoints": []},
            "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}}}


class Planner(Node):
    host = "planning_host"

    def __init__(self) -> None:
        self.goals: list[m.Goal] = []
        self.events: list[m.Event] = []

    def setup(self, ctx) -> None:
        ctx.subscribe("nav/goal", lambda msg, head: self.goals.append(msg))
        ctx.subscribe("events", lambda msg, head: self.events.append(msg))


def test_only_the_newest_valid_goal_of_a_burst_is_forwarded_and_refusals_are_rate_limited(store):
    gateway, planner = Ros2GatewayNode(GatewayParams(ros2_zenoh=ISOLATED)), Planner()
    runtime = InProcessRuntime([gateway, planner])
    try:
        for x in (1.0, 2.0, 3.0):  # a burst within one 50 ms goal tick
            gateway._goals.put_nowait(pose_stamped_cdr(store, "odom", x, 0.0))
        for _ in range(3):
            gateway._goals.put_nowait(pose_stamped_cdr(store, "map", 9.0, 0.0))
        gateway._goals.put_nowait(b"\x00\x01\x00\x00\x01")  # truncated CDR
        runtime.run(0.5)
        assert [g.x_m for g in planner.goals] == [3.0]
        rejections = [e for e in planner.events if e.kind is m.EventKind.GOAL_REJECTED]
        assert len(rejections) == 1 and "frame 'map'" in rejections[0].detail
        counters = runtime.contexts["ros2_gateway"].stats.counters
        assert counters["ros2_goals_rejected"] == 4 and counters["ros2_goals_forwarded"] == 1
    finally:
        runtime.close()


def test_hcnav_messages_go_out_on_every_mapped_topic():
    from messages.samples import sample_messages

    gateway = Ros2GatewayNode(GatewayParams(ros2_zenoh=ISOLATED, namespace="/cassie"))
    runtime = InProcessRuntime([gateway])
    try:
        samples = sample_messages()
        for topic, schema in (("state/odom", "hcnav.Odometry"), ("control/cmd", "hcnav.WalkCommand")):
            gateway.publish(topic, samples[schema], 12.0)
        counters = runtime.contexts["ros2_gateway"].stats.counters
        assert {k: v for k, v in counters.items() if k.startswith("ros2_tx")} == {
            "ros2_tx/cassie/odom": 1, "ros2_tx/cassie/tf": 1, "ros2_tx/cassie/walking_cmd": 1,
            "ros2_tx/cassie/walking_height": 1}
        gateway.publish("state/odom", samples["hcnav.Odometry"], 3e9)  # beyond int32 seconds
        assert counters["ros2_unmapped/state/odom"] == 1
    finally:
        runtime.close()


def _args(**kw):
    base = dict(ros2_listen=None, ros2_connect=None, domain_id=None, no_goals=False)
    return argparse.Namespace(**{**base, **kw})


def test_make_node_applies_options_and_refuses_a_bad_ros2_zenoh_config():
    config = HostConfig("ros2_gateway", params={"ros2_zenoh": ISOLATED})
    node = make_node(config, _args(ros2_connect="tcp/127.0.0.1:9", domain_id=4, no_goals=True))
    assert node.params.ros2_zenoh["connect"]["endpoints"] == ["tcp/127.0.0.1:9"]
    assert (node.params.domain_id, node.params.accept_goals) == (4, False)
    bad = dataclasses.replace(config, params={"ros2_zenoh": {"mode": "peer", "lisen": {}}})
    with pytest.raises(ValueError, match="ros2_zenoh"):
        make_node(bad, _args())
