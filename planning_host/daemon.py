"""The planning_host daemon: A*, local and reactive vSLIP planners, over Zenoh.

    python -m planning_host [--config FILE] [--no-feasible-set] [--solver ipopt|sqp_piqp|sqp|fatrop]
                          [--robot biped|cassie]
"""

from __future__ import annotations

import argparse
import dataclasses

from runtime.config import HostConfig
from runtime.daemon import daemon_main
from planning_host.params import PlanningHostParams, for_robot
from planning_host.planning_node import PlanningNode
from planning_host.trajopt import HOST_SOLVERS


def _arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--no-feasible-set", action="store_true", help="drop the X_cfeas constraint (ablation)")
    parser.add_argument("--solver", choices=list(HOST_SOLVERS), default=None,
                        help="the planners' solvers (default: the config's, else the robot's, else sqp_piqp; docs/planners.md)")
    parser.add_argument("--slope-deg", type=float, default=None, help="which closed-loop data set to load")
    parser.add_argument("--robot", default=None,
                        help="plan for this robot's body and solver (biped or cassie: planning_host.params.ROBOT_BODIES, ROBOT_SOLVERS; "
                             "default: the config's parameters)")


def make_node(config: HostConfig, args: argparse.Namespace) -> PlanningNode:
    params = PlanningHostParams.from_dict(dict(config.params))
    if args.robot is not None:  # the robot's body and solver, then this command line's choices
        params = for_robot(params, args.robot)
    if args.no_feasible_set:
        params = dataclasses.replace(params, use_feasible_set=False)
    if args.solver is not None:
        params = dataclasses.replace(params, solver=args.solver)
    if args.slope_deg is not None:
        params = dataclasses.replace(params, slope_deg=args.slope_deg)
    return PlanningNode(params)


def main(argv: list[str] | None = None) -> int:
    return daemon_main("planning_host", make_node, argv, _arguments)
