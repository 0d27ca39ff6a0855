"""The robot_host daemon shell.

For now the robot host joins the bus with its liveliness token and health report; the 2 kHz
controller loop and the simulator/bridge backends attach here (issue: robot_host daemon).
"""

from __future__ import annotations

from hcnav.config import HostConfig
from hcnav.daemon import daemon_main
from hcnav.node import Context, Node


class RobotHostNode(Node):
    host = "robot_host"

    def __init__(self, config: HostConfig) -> None:
        self.config = config

    def setup(self, ctx: Context) -> None:
        ctx.log.info("robot_host up: liveliness and health only (no backend attached)")


def main(argv: list[str] | None = None) -> int:
    return daemon_main("robot_host", RobotHostNode, argv)
