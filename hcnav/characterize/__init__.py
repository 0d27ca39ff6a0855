"""``hcnav characterize``: measure the closed loop the planners plan for (docs/design.md §3-4, paper §III-C, §IV).

Runs trials of the simulated biped (``robot_host.sim.ClosedLoopSim``) in-process, in parallel,
cached and seeded, and writes the closed-loop data files the planners load
(``closed_loop_data/data/closed_loop_<slope>.json``) plus the raw trial outcomes and plots.
"""
