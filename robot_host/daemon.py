"""The robot_host daemon: the simulated robot, or the bridge to a robot's UDP interface, on the bus.

    python -m robot_host [--config FILE] [--scenario NAME|FILE] [--clock sim --rtf R]
                         [--robot sim|biped|cassie|udp:HOST:PORT|cassie-udp:HOST:PORT] [--udp-port N]
                         [--cameras HOST:PORT] [--link-timeout-ms MS]

``--robot``: the backend (``robot_host.robots``): ``sim`` (default) simulates the config's
``params.robot``; ``biped`` or ``cassie`` simulates that robot; ``udp:HOST:PORT`` bridges to a
robot behind the biped's UDP packets, ``cassie-udp:HOST:PORT`` to Cassie (or
``python -m robot_host.cassie_udp_sim``) behind its own, this end listening on ``--udp-port``
(default: any free port for udp:, Cassie's controller port 25001 for cassie-udp:). With a UDP
backend, ``--cameras HOST:PORT`` reads the depth and tracking cameras from a UDP simulator's camera
link (``udp_sim --cameras PORT``, ``robot_host.sim_cameras``) and publishes them.

On the wall clock the 2 kHz loop runs in real time. With ``--clock sim`` this host owns the
simulation clock, publishes it on ``clock`` and runs at ``--rtf`` times real time (0 = as fast as
possible); the other hosts follow it.
"""

from __future__ import annotations

import argparse
import dataclasses

from runtime.config import HostConfig
from runtime.daemon import daemon_main
from robot_host.bridge_node import RobotBridgeNode
from robot_host.robot_node import RobotHostParams, RobotSimNode
from robot_host.robots import ROBOTS, UDP_PREFIXES, check_backend
from robot_host.udp_bridge import UdpBridgeConfig


def _arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", default=None, help="world: a scenario file or shipped name (default: params or flat)")
    parser.add_argument("--rtf", type=float, default=None, help="real-time factor on the sim clock (0 = as fast as possible)")
    parser.add_argument("--robot", default="sim",
                        help="backend: sim (MuJoCo in this process, the config's robot, default), biped or cassie "
                             "(that robot simulated), udp:HOST:PORT (a robot's low-level UDP interface), "
                             "cassie-udp:HOST:PORT (Cassie's)")
    parser.add_argument("--udp-port", type=int, default=None,
                        help="with udp: or cassie-udp:, this end's UDP port (default any for udp:, 25001 for cassie-udp:)")
    parser.add_argument("--link-timeout-ms", type=float, default=None, metavar="MS",
                        help="with udp: or cassie-udp:, silence of the robot after which the bridge damps the motors "
                             "(default 10 ms; a lockstep simulator on a loaded machine may need more)")
    parser.add_argument("--cameras", default=None, metavar="HOST:PORT",
                        help="with udp: or cassie-udp:, the UDP simulator's camera link (its --cameras port): "
                             "depth, odometry, its clock and ground-truth events, published by this host")


def make_node(config: HostConfig, args: argparse.Namespace) -> RobotSimNode | RobotBridgeNode:
    check_backend(args.robot)
    params = RobotHostParams.from_dict(dict(config.params))
    if args.robot.startswith(UDP_PREFIXES):
        timeout_ms = getattr(args, "link_timeout_ms", None)
        link = UdpBridgeConfig() if timeout_ms is None else UdpBridgeConfig(link_timeout_s=timeout_ms / 1e3)
        return RobotBridgeNode(args.robot, gate=params.gate, link=link, local_port=args.udp_port,
                               control_priority=params.control_priority, cameras=getattr(args, "cameras", None))
    if args.udp_port is not None:
        raise ValueError("--udp-port needs --robot udp:HOST:PORT or cassie-udp:HOST:PORT")
    if getattr(args, "link_timeout_ms", None) is not None:
        raise ValueError("--link-timeout-ms needs --robot udp:HOST:PORT or cassie-udp:HOST:PORT")
    if getattr(args, "cameras", None) is not None:
        raise ValueError("--cameras needs --robot udp:HOST:PORT or cassie-udp:HOST:PORT (a simulated robot has its own)")
    if args.robot in ROBOTS:
        params = dataclasses.replace(params, robot=args.robot)
    if args.scenario is not None:
        params = dataclasses.replace(params, scenario=args.scenario)
    if args.rtf is not None:
        params = dataclasses.replace(params, real_time_factor=args.rtf)
    return RobotSimNode(params, threaded=True)


def main(argv: list[str] | None = None) -> int:
    return daemon_main("robot_host", make_node, argv, _arguments)
