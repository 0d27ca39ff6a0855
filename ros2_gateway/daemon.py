"""The ROS 2 gateway daemon: an optional fourth host that makes hcnav visible to ROS 2 (rmw_zenoh).

    python -m ros2_gateway [--config FILE] [--listen EP,...] [--connect EP,...]
                           [--ros2-listen EP,...] [--ros2-connect EP,...] [--domain-id N] [--no-goals]

``--listen``/``--connect`` set the hcnav side's endpoints (as for every host), ``--ros2-listen``/
``--ros2-connect`` the ROS 2 side's (the rmw_zenoh router to reach, e.g. ``tcp/10.10.0.60:7447``).
See docs/ros2.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import json

import zenoh

from ros2_gateway.node import Ros2GatewayNode
from ros2_gateway.params import GatewayParams
from runtime.config import HostConfig
from runtime.daemon import _endpoints, daemon_main


def _arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--ros2-listen", help="comma-separated Zenoh endpoints of the ROS 2 side to listen on")
    parser.add_argument("--ros2-connect", help="comma-separated Zenoh endpoints of the ROS 2 side to connect to "
                                               "(the rmw_zenoh router)")
    parser.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID (overrides the config)")
    parser.add_argument("--no-goals", action="store_true", help="do not accept goals from ROS 2")


def make_node(config: HostConfig, args: argparse.Namespace) -> Ros2GatewayNode:
    params = GatewayParams.from_dict(dict(config.params))
    params = params.with_ros2_endpoints(_endpoints(args.ros2_listen), _endpoints(args.ros2_connect))
    if args.domain_id is not None:
        params = dataclasses.replace(params, domain_id=args.domain_id)
    if args.no_goals:
        params = dataclasses.replace(params, accept_goals=False)
    try:
        zenoh.Config.from_json5(json.dumps(params.ros2_zenoh))
    except Exception as exc:  # zenoh reports a bad config as its own error type
        raise ValueError(f"params.ros2_zenoh is not a valid Zenoh config: {exc}") from None
    return Ros2GatewayNode(params)


def main(argv: list[str] | None = None) -> int:
    return daemon_main("ros2_gateway", make_node, argv, _arguments)
