"""The planning host's parameters (``params`` of ``deploy/planning_host.json5``; ``hcnav run --planner k=v``).

One frozen dataclass, validated on construction; unknown keys are an error (``from_dict``).
The navigator core (``planning_host/navigator.py``) reads every field; the node reads only the
rates. Each field's comment says why it has its value.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from closed_loop_data import DATA_DIR, robot_data_dir
from planning_host.trajopt import HOST_SOLVERS
from runtime.config import from_dict_strict

__all__ = ["PlanningHostParams"]


@dataclass(frozen=True)
class PlanningHostParams:
    data_dir: str = str(DATA_DIR)
    # The slope whose closed-loop data the planner starts with. With ``slope_switching`` it also
    # loads every other slope's data in ``data_dir`` and plans on the flattest set at least as
    # steep as the robot's measured ground slope (``state/robot`` ground_slope_deg) less the
    # estimate's 3 deg error, switching once the measurement is ``slope_hysteresis_deg`` past the
    # boundary (closed_loop_data.choose_slope).
    slope_deg: float = 0.0
    slope_switching: bool = True
    slope_hysteresis_deg: float = 2.0
    # sqp_piqp (the default) or sqp: the reactive planner's warm starts by an SQP, its cold starts
    # and retries and the local planner by IPOPT (sqp_piqp: convex QPs by PIQP, 3 times faster
    # than IPOPT on the reactive problem, which keeps the commands at 10 Hz beside the local solve
    # on 2 cores); ipopt for both planners; fatrop (docs/planners.md)
    solver: str = "sqp_piqp"
    use_feasible_set: bool = True  # False: plan without X_cfeas (the paper's ablation)
    goal_tolerance_m: float = 0.5  # the goal counts as reached within this distance
    stale_odom_s: float = 0.2  # odometry older than this stops the robot (stale_input)
    stale_map_s: float = 3.0  # a map older than this stops the robot (stale_input)
    global_rate_hz: float = 1.0  # A*, local map and local plan (paper: 1 Hz)
    reactive_rate_hz: float = 10.0  # reactive plan and command (paper: 10 Hz)
    local_goal_ahead_m: float = 1.0  # the local goal's distance ahead along the path (paper: 1 m)
    # r_robot in the obstacle constraint, and the radius A* inflates obstacles by (the planning
    # diameter is 2 r_robot = 0.7 m). The paper's 0.5 m (Cassie with its sensor stack) leaves no
    # room between 0.5 m obstacle cells in a 1.5 m passage; this biped is 0.3 m across at the
    # hips with its feet at +-0.12 m, so 0.35 m keeps its swinging feet clear with margin.
    r_robot_m: float = 0.35
    # The crouched biped's knees reach up to 0.47 m ahead of its pelvis: the planners keep every
    # obstacle this far (+ s_obs) from the knee point as well (OcpConfig.knee_*; 0 = off). The
    # point is on the centre line, the knees 0.10 m to either side of it (the hips' offset) with
    # the thighs' 0.035 m radius (0.135 m in all, s_obs on top); 0.08 left a turning robot's
    # left thigh on a stanchion (obstructed_door_stanchion_a, seeds 0 and 1).
    knee_radius_m: float = 0.13
    # Crouched near an obstacle, the command's planar speed is held to ``caution_speed_mps``
    # (0 = off): the crouched biped carries on 0.15-0.5 m after its commands slow or turn and its
    # knees reach 0.5 m ahead. Near: the nearest local obstacle's square within
    # ``caution_distance_m`` of the pelvis's inflated disc or of the knee point; crouched: the
    # command's height below ``caution_below_m``.
    caution_speed_mps: float = 0.15
    caution_distance_m: float = 0.3
    caution_below_m: float = 0.8
    # A* prefers cells at least this far from obstacles (a cost, not a bound), so its path keeps
    # to the middle of a doorway or corridor instead of hugging the inflated wall (the local
    # planner wants r_robot + s_obs = 0.35 m from an obstacle's edge).
    astar_clearance_m: float = 0.6
    # A step into an unexplored cell costs (1 + this) times its length: a way round through
    # unknown space (behind a building's unseen wall, say) must be clearly shorter than a known way
    # through an arch or a doorway to be taken (0 = the paper's cost).
    astar_unexplored_step_cost: float = 1.0
    # Steps into cells within 0.3 m of the previous global path cost (1 - this) times their
    # length: the path keeps its side of an obstacle as the map grows instead of flipping to the
    # other side, which a biped that cannot walk backward fast answers with a loop (0 = off).
    path_hysteresis: float = 0.2
    # A way blocked only farther ahead than this (m), by what the map shows there, is walked on
    # toward the block when the new path is more than ``detour_jump_m`` longer: obstacles seen
    # near the edge of the depth range (a tunnel's far exit at 6 m, its posts widened by depth
    # noise) turned the robot round to look for a way outside the building. Within this distance
    # the map decides (0 = off).
    far_block_m: float = 4.0
    detour_jump_m: float = 3.0
    # Look before stepping: when the way to the local goal crosses unexplored cells (beyond the
    # robot's own footprint), the local goal is cut back to the last explored point and, with
    # nothing left to walk, the robot turns in place toward the unexplored cells to see them;
    # after ``look_cycles`` global cycles of looking at the same place it walks on anyway (the
    # camera cannot see the ground right before its feet).
    look_before_stepping: bool = True
    look_cycles: int = 3
    # a look cycle counts only with the robot's heading this close to the place looked at (the
    # depth camera's half field of view is 43.5 deg): it turns at 20 deg/s at most
    look_facing_deg: float = 30.0
    # Unexplored cells that report a height (an overhang whose underside was not seen from below,
    # or space seen free only up to some height) count toward the local map's h_min at that height,
    # but no lower than this admissible height (the lowest walking height + s_h): the robot walks
    # under them crouched, its camera low enough to see an underside from below.
    look_crouch_admissible_m: float = 0.7
    # s_h, the ceiling margin below h_min: 0.05 m leaves room for the reactive planner, which
    # bounds the height only once under the ceiling (the paper's has no ceiling constraint), to
    # wander up a little on its way under an arch.
    s_h_m: float = 0.05
    # the obstacle margin s_obs of the planners (OcpConfig.s_obs_m), on top of r_robot and the
    # obstacle cell's half side. With 0.05 m a 0.9 m opening (0.8 m of whole free cells when its
    # edges fall inside cells) leaves the centre line no room (a 0.92 m tunnel is not passed); 0
    # passes it but brought the crouched robot nearer a door leaf (a fall): docs/planners.md.
    s_obs_m: float = 0.05
    # The depth camera looks forward: walking backward fast goes into space the map has not seen
    # (an unobserved wall is no obstacle to the planner). X_cfeas is cut to vx >= -max_backward_mps.
    max_backward_mps: float = 0.2
    # ...and walking sideways goes there too: in obstructed_door the robot side-stepped toward a
    # local goal behind its shoulder and met a wall it had never seen. X_cfeas is also cut to the
    # directions the camera sees, |vy| <= tan(view_half_angle_deg) vx + view_lateral_allowance_mps
    # (the depth camera's half field of view is 43.5 deg); 0 turns the cut off. Turning is free.
    view_half_angle_deg: float = 40.0
    view_lateral_allowance_mps: float = 0.15  # sideways speed allowed at standstill (see view_half_angle_deg)
    # Initial condition (paper §V-B-3): "feedforward" = the paper's (velocities from the last reactive
    # output); "measured" = planar and yaw velocities from the odometry; "zero" = every plan starts
    # at rest in velocity (position, yaw and height as measured), so the planner's command is the
    # velocity it wants, not a correction of what it sees. The feed-forward scheme assumes the
    # controller tracks the planned velocity closely; this biped's controller settles in ~2 s after
    # a command step, the planner never learns the lag, and in height_constrained the robot drifted
    # ~0.3 m off its plans into an obstacle. "zero" is what every validated scenario run used; the
    # pelvis sways about +-0.3 m/s from foot to foot, which "measured" feeds straight into the plan.
    initial_velocity: str = "zero"
    # The planners start from the pelvis position with the gait's sideways sway fitted out over
    # this window (navigator.SwayFilter; 0 = the raw position). Cassie's sway (steps 0.27-0.6 m
    # apart) fed by the planners' sideways corrections took its hips 0.13 m and more off its plans
    # onto posts and jambs (docs/cassie.md); ROBOT_BODIES sets two of its steps.
    pose_sway_window_s: float = 0.0
    # The local map: the paper's 1.2 m x 2.75 m box ahead, plus ``local_map_rear_m`` behind the
    # robot, so the cells it stands on (under an arch the camera no longer sees) stay in h_min.
    local_map_rear_m: float = 0.5
    # Unexplored cells that report no height within this distance of an obstacle cell count as
    # obstacles for A*: a wall seen only in part (a thin wall at a grazing angle leaves cells
    # unexplored) is probably wall there too. One fine cell: 0.25 m closed the unseen inside of a
    # 1.0 m arch between its posts. A real opening still unexplored is looked at from next to it.
    unexplored_wall_growth_m: float = 0.1
    # Latency compensation (planning_host/latency.py): each planner plans from the state predicted
    # for when its command will act, the odometry's stamp + its age + the lead below (its solve
    # budget plus transport, the budgets of the latency-faithful in-process runs, docs/run.md).
    latency_compensation: bool = True
    # The local planner's lead, s: its compute budget (0.16 s) plus 2 ms of transport.
    local_lead_s: float = 0.162
    # The reactive planner's lead, s: its compute budget (0.02 s) plus 2 ms of transport.
    reactive_lead_s: float = 0.022
    # Fine grids give many obstacle cells: the local map keeps one cell per
    # ``obstacle_spacing_m`` along an obstacle's boundary (the inflated squares still overlap, the
    # clearance lost between two kept cells is about 1 cm) and at most ``max_local_obstacles``.
    obstacle_spacing_m: float = 0.2
    max_local_obstacles: int = 48
    # Going to look: a stall is ``stall_window_s`` without getting ``stall_progress_m`` nearer
    # the goal (along the remaining path); then the navigator replans, and at the
    # ``stall_limit``-th stall within 1 m of the same place it gives that place up (another
    # route or frontier).
    stall_window_s: float = 10.0
    stall_progress_m: float = 0.3
    stall_limit: int = 2
    # The goal is declared unreachable after ``unreachable_cycles`` global cycles in a row with
    # no path to it and no frontier left to explore (bounded time, an event says so).
    unreachable_cycles: int = 3
    # With no path to the goal the robot walks to at most this many frontiers before it stops
    # looking (each walk shows what lies between; the bound keeps "unreachable" in bounded time).
    frontier_limit: int = 8

    def __post_init__(self) -> None:
        for name in ("goal_tolerance_m", "stale_odom_s", "stale_map_s", "global_rate_hz", "reactive_rate_hz",
                     "local_goal_ahead_m", "r_robot_m", "s_h_m", "max_backward_mps",
                     "view_lateral_allowance_mps", "slope_hysteresis_deg", "obstacle_spacing_m",
                     "stall_window_s", "stall_progress_m"):
            v = getattr(self, name)
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"planning_host params: {name} must be positive, got {v!r}")
        for name in ("astar_clearance_m", "unexplored_wall_growth_m", "astar_unexplored_step_cost",
                     "look_crouch_admissible_m", "knee_radius_m", "s_obs_m", "caution_speed_mps", "caution_distance_m",
                     "far_block_m", "detour_jump_m", "pose_sway_window_s",
                     "caution_below_m"):
            v = getattr(self, name)
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"planning_host params: {name} must be >= 0, got {v!r}")
        for name in ("max_local_obstacles", "stall_limit", "unreachable_cycles", "frontier_limit", "look_cycles"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"planning_host params: {name} must be an integer >= 1, got {v!r}")
        for name in ("local_lead_s", "reactive_lead_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and 0.0 <= v <= 2.0):
                raise ValueError(f"planning_host params: {name} must be in [0, 2] s, got {v!r}")
        if not (isinstance(self.path_hysteresis, (int, float)) and not isinstance(self.path_hysteresis, bool)
                and 0.0 <= self.path_hysteresis < 1.0):
            raise ValueError(f"planning_host params: path_hysteresis must be in [0, 1), got {self.path_hysteresis!r}")
        if not isinstance(self.look_before_stepping, bool):
            raise ValueError(f"planning_host params: look_before_stepping must be true or false, "
                             f"got {self.look_before_stepping!r}")
        if not isinstance(self.latency_compensation, bool):
            raise ValueError(f"planning_host params: latency_compensation must be true or false, "
                             f"got {self.latency_compensation!r}")
        if not isinstance(self.slope_switching, bool):
            raise ValueError(f"planning_host params: slope_switching must be true or false, got {self.slope_switching!r}")
        if not (isinstance(self.view_half_angle_deg, (int, float)) and 0.0 <= self.view_half_angle_deg < 90.0):
            raise ValueError(f"planning_host params: view_half_angle_deg must be in [0, 90), "
                             f"got {self.view_half_angle_deg!r}")
        if self.initial_velocity not in ("feedforward", "measured", "zero"):
            raise ValueError(f"planning_host params: initial_velocity must be feedforward, measured or zero, "
                             f"got {self.initial_velocity!r}")
        if self.solver not in HOST_SOLVERS:
            raise ValueError(f"planning_host params: solver must be one of {', '.join(HOST_SOLVERS)}, "
                             f"got {self.solver!r}")

    @staticmethod
    def from_dict(raw: dict) -> "PlanningHostParams":
        return from_dict_strict(PlanningHostParams, raw, "planning_host params")


# The planning host parameters that describe the robot's body, per simulated robot (the rest of
# PlanningHostParams is the robot's closed-loop data and the planners' choices). The biped's are
# the defaults above. Cassie has no knee ahead of it: its legs stay under the hips when it crouches
# (the front-most part of its collision model is the pelvis, 0.18 m ahead of the pelvis origin,
# at every height from 0.65 to 1.0 m; its hips reach 0.27 m to the side), so the knee point is
# off; with the biped's knee point 0.47 m ahead of the crouched pelvis, the planners kept clear a
# place Cassie's body never is, and height_constrained (seed 0) ended on an arch post. Its pelvis
# sways more than the biped's (steps 0.27-0.6 m apart against 0.2 m), so its plans start from the
# pelvis position with the sway filtered out over two of its 0.35 s steps (pose_sway_window_s).
ROBOT_BODIES: dict[str, dict] = {
    "biped": {},
    "cassie": {"knee_radius_m": 0.0, "pose_sway_window_s": 0.7},
}

# The solver of each robot whose planners do not use PlanningHostParams.solver. Cassie keeps
# IPOPT for both planners: with the PIQP SQP on its reactive warm starts, its paper runs on seeds
# 0-2 arrived in 13 of 18 (height_constrained 0 of 3, obstructed_door seed 0: a hip or a tarsus on
# an arch post or a door jamb, the class of its other failures) against 17 of 18 with IPOPT
# (docs/planners.md, "Sixth round"); the margins Cassie's width and sway leave at the posts are
# thinner than the two solvers' plans differ (2.6e-3 m or m/s).
ROBOT_SOLVERS: dict[str, str] = {"cassie": "ipopt"}


def for_robot(params: PlanningHostParams, robot: str) -> PlanningHostParams:
    """``params`` with ``robot``'s body (ROBOT_BODIES), its solver (ROBOT_SOLVERS) where
    ``solver`` is still the default, and its own closed-loop data (closed_loop_data.robot_data_dir)
    where ``data_dir`` is still the default folder."""
    if robot not in ROBOT_BODIES:
        raise ValueError(f"planning_host: no body for robot {robot!r} (known: {', '.join(ROBOT_BODIES)})")
    own = {"data_dir": str(robot_data_dir(robot))} if params.data_dir == str(DATA_DIR) else {}
    if robot in ROBOT_SOLVERS and params.solver == PlanningHostParams.solver:
        own["solver"] = ROBOT_SOLVERS[robot]
    return dataclasses.replace(params, **ROBOT_BODIES[robot], **own)
