"""The perception_host daemon shell: joins the bus; the mapping pipeline attaches here."""

from __future__ import annotations

from hcnav.config import HostConfig
from hcnav.daemon import daemon_main
from hcnav.node import Context, Node


class PerceptionHostNode(Node):
    host = "perception_host"

    def __init__(self, config: HostConfig, args: object = None) -> None:
        self.config = config

    def setup(self, ctx: Context) -> None:
        ctx.log.info("perception_host up: liveliness and health only (mapper not attached)")


def main(argv: list[str] | None = None) -> int:
    return daemon_main("perception_host", PerceptionHostNode, argv)
