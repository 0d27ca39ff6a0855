"""Simulated Cassie behind its low-level UDP packets (``cassie_out_t`` / ``cassie_user_in_t`` with
the 2-byte sequence header; ``cassie_udp``, docs/cassie.md), so a controller talks to it as to
the robot.

    python -m robot_host.cassie_udp_sim [--port 25000] [--peer 127.0.0.1:25001] [--bind HOST]
                                        [--world FILE] [--lockstep | --realtime (default)]
                                        [--duration S] [--motor-timeout-ms 20] [--drop-sensor P]
                                        [--seed N] [--stats-json FILE] [--truth-log FILE.npz]
                                        [--start-offset DX,DY,DYAW] [--cameras PORT [--camera-params JSON]]

The same simulator as ``robot_host.udp_sim`` (``UdpRobotSim``: modes, counters, motor timeout,
statistics, truth log) with Cassie's model, backend and packets: it listens on ``--port`` (25000,
Cassie's robot port) and sends ``cassie_out_t`` to the controller at ``--peer`` (port 25001 by
default) from the start, without a hello. Realtime: sensor packets every 0.5 ms, physics from
the first valid ``cassie_user_in_t`` on. Lockstep: one physics step per answered packet; an
unanswered packet is sent again after 5 ms (a lost datagram either way). On a motor timeout the
motors damp, tau = -K_d qdot (K_d ``cassie_udp.DAMPING_KD``).
"""

from __future__ import annotations

import sys

from robot_host import cassie_packets as cp
from robot_host.udp_sim import build_parser, main as sim_main


def main(argv: list[str] | None = None) -> int:
    parser = build_parser("python -m robot_host.cassie_udp_sim", __doc__.split("\n")[0],
                          port=cp.ROBOT_PORT, peer=f"127.0.0.1:{cp.CONTROLLER_PORT}")
    return sim_main(argv, robot="cassie", parser=parser)


if __name__ == "__main__":
    sys.exit(main())
