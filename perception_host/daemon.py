"""The perception_host daemon: depth frames -> voxel map -> 2.5D grid, over Zenoh.

    python -m perception_host [--config FILE] [--terrain X,Z X,Z ...]
"""

from __future__ import annotations

import argparse
import dataclasses

from runtime.config import HostConfig
from runtime.daemon import daemon_main
from perception_host.perception_node import PerceptionHostParams, PerceptionNode


def _arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--terrain", nargs="*", default=None, metavar="X,Z",
                        help="known terrain profile along world x (for ground removal on slopes)")


def make_node(config: HostConfig, args: argparse.Namespace) -> PerceptionNode:
    params = PerceptionHostParams.from_dict(dict(config.params))
    if args.terrain:
        try:
            profile = [[float(v) for v in item.split(",")] for item in args.terrain]
        except ValueError:
            raise ValueError(f"--terrain wants X,Z pairs, got {args.terrain!r}") from None
        params = dataclasses.replace(params, mapper={**params.mapper, "terrain_profile": profile})
    return PerceptionNode(params)


def main(argv: list[str] | None = None) -> int:
    return daemon_main("perception_host", make_node, argv, _arguments)
