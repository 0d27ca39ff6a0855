"""``hcnav walk``: run the simulated closed loop at a fixed command (or a schedule) and report.

    python -m robot_host.walk --vx 0.5 --vy 0 --height 1.0 [--yaw-rate 10] [--duration 30]
                              [--world scenarios/test/overhang.toml] [--json out.json]
                              [--schedule schedule.json] [--robot biped|cassie]

The summary (mean tracked velocity in the heading frame and mean walking height over the last
20 s, steps taken, whether and when the robot fell, collision events) is printed and, with
``--json``, written as JSON.  The schedule file is a JSON list of
``{"t_s", "vx_mps", "vy_mps", "q_z_m", "yaw_rate_degps"}`` entries; it replaces the fixed command.
``--robot`` picks the simulated robot (``sim.ROBOTS``: the knee biped, the default, or Cassie,
which starts standing at the command's height, or the schedule's first height).
Exit status: 0 if the robot did not fall, 1 if it fell, 2 on bad input.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from simworld import worlds
from messages import WalkCommand
from robot_host.cassie_controller import CassieControllerConfig
from robot_host.sim import ROBOTS, ClosedLoopSim, CommandSchedule, WalkSummary


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="hcnav walk", description=__doc__.split("\n")[0])
    p.add_argument("--vx", type=float, default=0.0, help="sagittal velocity, m/s")
    p.add_argument("--vy", type=float, default=0.0, help="lateral velocity, m/s (left +)")
    p.add_argument("--height", type=float, default=1.0, help="walking height q_z, m")
    p.add_argument("--yaw-rate", type=float, default=0.0, help="turning rate, deg/s (left +)")
    p.add_argument("--duration", type=float, default=30.0, help="simulated seconds")
    p.add_argument("--world", type=Path, default=None, help="scenario TOML (default: flat)")
    p.add_argument("--json", type=Path, default=None, help="write the summary here")
    p.add_argument("--schedule", type=Path, default=None, help="JSON command schedule")
    p.add_argument("--robot", choices=ROBOTS, default=ROBOTS[0], help="simulated robot")
    return p


def format_summary(s: WalkSummary) -> str:
    lines = [
        f"command          vx {s.command[0]:+.2f} m/s  vy {s.command[1]:+.2f} m/s  "
        f"q_z {s.command[2]:.2f} m  yaw rate {math.degrees(s.command[3]):+.1f} deg/s",
        f"simulated        {s.duration_s:.1f} s (averages from {s.average_from_s:.1f} s)",
        f"mean velocity    vx {s.mean_vx_mps:+.3f} m/s  vy {s.mean_vy_mps:+.3f} m/s  "
        f"yaw rate {math.degrees(s.mean_yaw_rate_radps):+.1f} deg/s",
        f"mean height      {s.mean_height_m:.3f} m",
        f"steps            {s.steps}",
        f"fell             {'yes, at %.2f s' % s.fall_time_s if s.fell else 'no'}",
    ]
    for e in s.events:
        lines.append(f"event            {e.stamp_s:7.3f} s  {e.kind:9s} {e.reason:14s} "
                     f"{' / '.join(e.geoms)}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        scenario = worlds.load_scenario(args.world) if args.world else None
        if not (args.duration > 0 and math.isfinite(args.duration)):
            raise ValueError(f"--duration must be > 0, got {args.duration!r}")
        schedule = CommandSchedule.from_json(args.schedule) if args.schedule is not None else None
        command = WalkCommand(args.vx, args.vy, args.height, math.radians(args.yaw_rate))
        if args.robot == "cassie":
            start = (schedule.entries[0][1] if schedule is not None else command).qz_m
            sim = ClosedLoopSim(scenario, robot="cassie",
                                cassie_config=CassieControllerConfig(initial_height_m=start))
        else:
            sim = ClosedLoopSim(scenario)
        if schedule is not None:
            sim.set_schedule(schedule)
        else:
            sim.set_command(command)
    except (ValueError, OSError) as exc:
        print(f"hcnav walk: {exc}", file=sys.stderr)
        return 2
    summary = sim.run(args.duration)
    print(format_summary(summary))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(summary.to_dict(), indent=2) + "\n")
    return 1 if summary.fell else 0


if __name__ == "__main__":
    sys.exit(main())
