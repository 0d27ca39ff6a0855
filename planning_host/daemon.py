"""The planning_host daemon shell: joins the bus; the planners attach here."""

from __future__ import annotations

from hcnav.config import HostConfig
from hcnav.daemon import daemon_main
from hcnav.node import Context, Node


class PlanningHostNode(Node):
    host = "planning_host"

    def __init__(self, config: HostConfig, args: object = None) -> None:
        self.config = config

    def setup(self, ctx: Context) -> None:
        ctx.log.info("planning_host up: liveliness and health only (planners not attached)")


def main(argv: list[str] | None = None) -> int:
    return daemon_main("planning_host", PlanningHostNode, argv)
