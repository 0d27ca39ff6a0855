"""Local and reactive planners, initial condition, walking command and fallback (paper §V-B, docs/design.md §5).

| | local planner | reactive planner |
|---|---|---|
| steps, T, N | 6, 3 s, 36 | 1, 0.5 s, 6 |
| ceiling q_z <= h_min - s_h on nodes N/2..N | yes | no |
| target x_final | [local goal x, y, q_z = 1.0 (or the ceiling), heading to the goal, 0, 0, 0, 0] | the local plan's state 0.3 m ahead of the robot along it (position, height, heading and velocity) |
| rate | 1 Hz | 10 Hz |

- Initial condition (§V-B-3, both planners): measured x, y and yaw; q_z and every velocity from
  the last reactive plan at the current time (feed-forward; measured velocities are noisy).
- Command (§V-B-2): from reactive node 1, c = [vx, vy, q_z, yaw rate] with (vx, vy) the planned
  world velocity rotated into node 1's heading frame, R(phi_1)^T [dq_x, dq_y].
- Fallback: when a solve fails, :func:`fallback_plan` follows the tail of the last valid plan while
  ramping its planar and yaw velocities linearly to zero over ``stop_time_s``; because the scaled
  gait parameter is a convex combination of the planned one and standing in place at the same
  height, it stays in X_cfeas whenever standing at that height is in X_cfeas.

Both planners own a :class:`planning_host.trajopt.TrajectoryOptimizer` built once. The reactive
planner warm starts from its previous solution (primal advanced to the new time, multipliers
reused) by default; the local planner starts cold (the paper's linear interpolation) by default;
``plan(..., warm=...)`` overrides either.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

import messages as m

from closed_loop_data import ClosedLoopData
from planning_host.local_map import LocalMap, l4_distance
from planning_host.ocp import OcpConfig, OcpProblem, local_ocp_config, reactive_ocp_config
from planning_host.trajopt import Solution, SolverFailed, SolverOptions, TrajectoryOptimizer
from planning_host.vslip import NX, VslipModel

__all__ = ["LocalPlanner", "LocalPlannerConfig", "Plan", "ReactivePlanner", "ReactivePlannerConfig",
           "SolverFailed", "command_from_plan", "fallback_plan", "initial_condition", "reactive_target",
           "wrap_angle"]

# An obstacle's inflated radius stays WAY_TOLERANCE_M under the room the global path leaves, and
# at least WAY_FLOOR r_robot (2^-1/4: the l4 norm of a diagonal step of Euclidean length 1)
WAY_TOLERANCE_M = 0.02
WAY_FLOOR = 2.0 ** -0.25
INSIDE_FLOOR_M = 0.05  # the least inflated radius the robot-inside rule shrinks an obstacle to
# and the fastest its radius grows back along the plan (its full radius by the plan's end if slower)
INSIDE_RECOVERY_MPS = 0.1


def wrap_angle(angle_rad: float) -> float:
    """The angle in [-pi, pi)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


@dataclasses.dataclass(frozen=True)
class Plan:
    """A planned trajectory with absolute times ``t_s`` (node 0 at ``stamp_s``)."""

    stamp_s: float
    t_s: np.ndarray
    states: np.ndarray          # (N+1, 8) world frame
    inputs: np.ndarray          # (N+1, 4)
    footholds_xy_m: np.ndarray  # (N+1, 2)
    target: np.ndarray          # (8,) x_final
    h_min_m: float
    solve_time_s: float
    iterations: int
    solver: str
    status: str = "ok"          # "ok" or "fallback"
    max_slack_cfeas: float = 0.0
    max_slack_obs: float = 0.0

    def state_at(self, time_s: float) -> np.ndarray:
        """State linearly interpolated at ``time_s`` (held at the ends)."""
        return np.array([np.interp(time_s, self.t_s, self.states[:, j]) for j in range(NX)])


def initial_condition(measured_xy_m: np.ndarray, measured_yaw_rad: float, last_reactive: Plan | None,
                      stamp_s: float, walking_height_m: float = 1.0) -> np.ndarray:
    """x_init: measured x, y, yaw; the rest from ``last_reactive`` at ``stamp_s`` (standing still
    at ``walking_height_m`` when there is no previous reactive plan)."""
    xy = np.asarray(measured_xy_m, dtype=np.float64).reshape(2)
    if not (np.all(np.isfinite(xy)) and math.isfinite(measured_yaw_rad) and math.isfinite(stamp_s)):
        raise ValueError(f"measured pose {xy.tolist()}, {measured_yaw_rad!r} and stamp {stamp_s!r} must be finite")
    if last_reactive is None:
        return np.array([xy[0], xy[1], walking_height_m, measured_yaw_rad, 0.0, 0.0, 0.0, 0.0])
    s = last_reactive.state_at(stamp_s)
    return np.array([xy[0], xy[1], s[2], measured_yaw_rad, s[4], s[5], s[6], s[7]])


def command_from_plan(plan: Plan) -> m.WalkCommand:
    """The walking command from node 1 of ``plan`` (planar velocity in node 1's heading frame), as
    the one command type of hcnav (``messages.WalkCommand``; the node adds the stamps)."""
    x1 = plan.states[1]
    c, s = math.cos(x1[3]), math.sin(x1[3])
    return m.WalkCommand(vx_mps=float(c * x1[4] + s * x1[5]), vy_mps=float(-s * x1[4] + c * x1[5]),
                   qz_m=float(x1[2]), yaw_rate_radps=float(x1[7]))


def reactive_target(local_plan: Plan, robot_xy_m: np.ndarray, lookahead_m: float = 0.3) -> np.ndarray:
    """The local plan's state ``lookahead_m`` ahead of the robot's projection onto the plan's path."""
    pos = local_plan.states[:, :2]
    robot = np.asarray(robot_xy_m, dtype=np.float64).reshape(2)
    seg = np.diff(pos, axis=0)
    len2 = np.einsum("ij,ij->i", seg, seg)
    t = np.clip(np.einsum("ij,ij->i", robot - pos[:-1], seg) / np.where(len2 > 0, len2, 1.0), 0.0, 1.0)
    d2 = np.sum((pos[:-1] + t[:, None] * seg - robot) ** 2, axis=1)
    k = int(np.argmin(d2))
    arc = np.concatenate([[0.0], np.cumsum(np.sqrt(len2))])
    s_target = arc[k] + t[k] * math.sqrt(len2[k]) + lookahead_m
    if s_target >= arc[-1]:
        return local_plan.states[-1].copy()
    j = min(max(int(np.searchsorted(arc, s_target, side="right")) - 1, 0), pos.shape[0] - 2)
    frac = 0.0 if arc[j + 1] <= arc[j] else (s_target - arc[j]) / (arc[j + 1] - arc[j])
    return local_plan.states[j] + frac * (local_plan.states[j + 1] - local_plan.states[j])


def fallback_plan(last_valid: Plan, stamp_s: float, stop_time_s: float = 1.0) -> Plan:
    """Decelerate to a stop along the tail of ``last_valid`` from ``stamp_s`` (see module docstring)."""
    if not (math.isfinite(stop_time_s) and stop_time_s > 0.0):
        raise ValueError(f"stop_time_s must be positive, got {stop_time_s!r}")
    dt = float(last_valid.t_s[1] - last_valid.t_s[0])
    n = last_valid.t_s.shape[0] - 1
    t = stamp_s + dt * np.arange(n + 1)
    tail = np.stack([last_valid.state_at(ti) for ti in t])
    ramp = np.clip(1.0 - (t - stamp_s) / stop_time_s, 0.0, 1.0)
    states = tail.copy()
    states[:, 4] = tail[:, 4] * ramp
    states[:, 5] = tail[:, 5] * ramp
    states[:, 6] = 0.0
    states[:, 7] = tail[:, 7] * ramp
    for i in range(1, n + 1):  # integrate the slowed velocities so the positions stay consistent
        states[i, [0, 1, 3]] = states[i - 1, [0, 1, 3]] + 0.5 * dt * (states[i - 1, [4, 5, 7]] + states[i, [4, 5, 7]])
    return dataclasses.replace(last_valid, stamp_s=stamp_s, t_s=t, states=states,
                               inputs=np.zeros_like(last_valid.inputs), target=states[-1].copy(),
                               solve_time_s=0.0, iterations=0, status="fallback")


def _plan_from(solution: Solution, stamp_s: float, target: np.ndarray, h_min_m: float) -> Plan:
    return Plan(stamp_s=stamp_s, t_s=stamp_s + solution.t_s, states=solution.x, inputs=solution.u,
                footholds_xy_m=solution.foothold_xy, target=target, h_min_m=h_min_m,
                solve_time_s=solution.solve_time_s, iterations=solution.iterations, solver=solution.solver,
                max_slack_cfeas=float(solution.delta_cfeas.max(initial=0.0)),
                max_slack_obs=float(solution.delta_obs.max(initial=0.0)))


class _Planner:
    def __init__(self, data: ClosedLoopData, ocp: OcpConfig, options: SolverOptions, warm_start: bool) -> None:
        self.data = data
        self.ocp = ocp
        self.model = VslipModel.from_data(data)
        self.optimizer = TrajectoryOptimizer(ocp, data, options)
        self.warm_start = warm_start
        self._last: tuple[float, Solution] | None = None
        self.last_problem: OcpProblem | None = None  # the problem of the last solve (benchmarks record it)
        qz_lo = float(data.p_cfeas[:, 2].min()) if ocp.use_cfeas else -math.inf
        self.lowest_qz_m = max(qz_lo, ocp.x_lower[2])

    def reset(self) -> None:
        """Forget the previous solution (next solve starts cold)."""
        self._last = None

    def _obstacles(self, local_map: LocalMap, robot_xy_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The ``n_obs_max`` local obstacles nearest the robot (a plan stays within ~1.5 m of it).

        An obstacle is never inflated over the room the global path leaves beside it
        (``LocalMap.way_room_m``) less ``WAY_TOLERANCE_M``: where A* found a way between two walls
        with less room than r_obs + r_robot + s_obs, the margins s_obs and r_obs are given up there
        (down to ``WAY_FLOOR`` r_robot, the l4 distance A*'s Euclidean r_robot leaves along a
        diagonal), so the way stays feasible; elsewhere nothing changes.

        When the robot already stands inside an obstacle's inflated square (tracking error), that
        obstacle's radius starts at the robot's present l4 distance (at least ``INSIDE_FLOOR_M``)
        and grows back along the plan at ``INSIDE_RECOVERY_MPS`` (or slower, to reach the full
        radius at the plan's end): the plan is not forced to leap out, and it walks back out
        instead of holding the depth the robot drifted to. (Bounded at r_robot + s_obs before, a
        robot swayed 0.37 m from a tunnel's wall cell was asked for 0.40 m at node 1: the solve took
        the slack and commanded 1.1 m/s, and the robot swerved into the far wall. Held at the
        present depth for the whole plan, each cycle's drift was kept by the next: Cassie in a
        doorway went from 0.05 to 0.1 m inside the jamb's square in a few cycles, and its hip
        touched the jamb.) Returns the obstacles, their half sides and the radii's growth (m/s).
        """
        all_obs = local_map.obstacles_xy_m
        order = np.argsort(np.linalg.norm(all_obs - robot_xy_m, axis=1), kind="stable")
        obs = all_obs[order[: self.ocp.n_obs_max]]
        r_obs = np.full(obs.shape[0], local_map.r_obs_m)
        growth = np.zeros(obs.shape[0])
        if obs.shape[0]:
            extra = self.ocp.r_robot_m + self.ocp.s_obs_m
            if local_map.way_room_m is not None:
                cap = np.asarray(local_map.way_room_m)[order[: self.ocp.n_obs_max]] - WAY_TOLERANCE_M - extra
                r_obs = np.minimum(r_obs, np.maximum(cap, WAY_FLOOR * self.ocp.r_robot_m - extra))
            d4 = l4_distance(obs, np.asarray(robot_xy_m, dtype=np.float64).reshape(1, 2))
            inside = np.minimum(r_obs, np.maximum(d4 - extra, INSIDE_FLOOR_M - extra))
            growth = np.minimum((r_obs - inside) / self.ocp.horizon_s, INSIDE_RECOVERY_MPS)
            r_obs = inside
        return obs, r_obs, growth

    def _ceiling(self, local_map: LocalMap, tolerance_m: float) -> float | None:
        """h_min - s_h of a height-constrained local map (None otherwise); a ceiling within
        ``tolerance_m`` below the lowest walking height is that height; lower raises
        :class:`SolverFailed` at once."""
        ceiling = local_map.h_min_m - self.ocp.s_h_m if local_map.height_constrained else None
        if ceiling is not None and self.lowest_qz_m - tolerance_m - 1e-6 <= ceiling < self.lowest_qz_m:
            # h_min s_h above the lowest height within the map's measurement tolerance (and float32
            # rounding, ~6e-8 at 0.7 m): the robot walks at its lowest height, the s_h margin less
            # at most that tolerance
            ceiling = self.lowest_qz_m
        if ceiling is not None and ceiling < self.lowest_qz_m:
            raise SolverFailed(f"ceiling {ceiling:.3f} m (h_min {local_map.h_min_m:.3f} m - s_h) is below the "
                               f"lowest feasible walking height {self.lowest_qz_m:.3f} m")
        return ceiling

    def _solve(self, problem: OcpProblem, stamp_s: float, target: np.ndarray, h_min_m: float,
               warm: bool | None) -> Plan:
        use_warm = self.warm_start if warm is None else warm
        self.last_problem = problem
        guess = None
        if use_warm and self._last is not None and 0.0 <= stamp_s - self._last[0] < self.ocp.horizon_s:
            guess = self.optimizer.warm_guess(problem, self._last[1], stamp_s - self._last[0])
        solution = self.optimizer.solve(problem, guess)
        self._last = (stamp_s, solution)
        return _plan_from(solution, stamp_s, target, h_min_m)


# LocalPlannerConfig.ceiling_tolerance_m's default, and the reactive planner's: one of the map's
# 1.25 cm free layers (a slab's underside is measured up to a layer low: 0.838 m under a 0.85 m
# arch, where Cassie's -10 deg set begins at 0.80 m and s_h is 0.05 m) and float32 rounding
CEILING_TOLERANCE_M = 0.0135


@dataclasses.dataclass(frozen=True)
class LocalPlannerConfig:
    ocp: OcpConfig = dataclasses.field(default_factory=local_ocp_config)
    nominal_qz_m: float = 1.0
    # cold by default: a new local goal and local map each second make the previous plan a poor
    # guess (on the benchmark problems warm starts saved few iterations and had worse tails)
    warm_start: bool = False
    # a ceiling this little below the lowest walking height + s_h is that height: the map measures
    # admissible heights in 1.25 cm layers and calls a cell height-constrained down to 0.69 m (the
    # perception host's class_tolerance_m) so that a ceiling at exactly 0.70 m stays passable
    ceiling_tolerance_m: float = CEILING_TOLERANCE_M

    def __post_init__(self) -> None:
        if not self.ocp.height_constraint:
            raise ValueError("the local planner's problem must carry the ceiling constraint")
        if not (0.0 < self.nominal_qz_m < 2.0):
            raise ValueError(f"nominal_qz_m must be in (0, 2) m, got {self.nominal_qz_m!r}")


class LocalPlanner(_Planner):
    """6-step, 3 s plan to the local goal (1 Hz)."""

    def __init__(self, data: ClosedLoopData, config: LocalPlannerConfig = LocalPlannerConfig(),
                 options: SolverOptions = SolverOptions()) -> None:
        super().__init__(data, config.ocp, options, config.warm_start)
        self.config = config

    def plan(self, x_init: np.ndarray, local_goal_xy_m: np.ndarray, local_map: LocalMap, stamp_s: float,
             warm: bool | None = None, heading_rad: float | None = None) -> Plan:
        """Plan from ``x_init`` to ``local_goal_xy_m``, arriving with heading ``heading_rad``
        (default: facing the goal); raises :class:`SolverFailed`."""
        x0 = np.asarray(x_init, dtype=np.float64)
        goal = np.asarray(local_goal_xy_m, dtype=np.float64).reshape(2)
        ceiling = self._ceiling(local_map, self.config.ceiling_tolerance_m)
        qz_t = self.config.nominal_qz_m if ceiling is None else min(self.config.nominal_qz_m, ceiling)
        to_goal = goal - x0[:2]
        if heading_rad is not None and math.isfinite(heading_rad):
            heading = float(heading_rad)
        else:
            heading = math.atan2(to_goal[1], to_goal[0]) if np.hypot(*to_goal) > 0.1 else x0[3]
        phi_t = x0[3] + wrap_angle(heading - x0[3])
        target = np.array([goal[0], goal[1], qz_t, phi_t, 0.0, 0.0, 0.0, 0.0])
        obs, r_obs, growth = self._obstacles(local_map, x0[:2])
        problem = OcpProblem(x0, self.model.next_foothold(x0), target, obs, r_obs, ceiling, growth)
        return self._solve(problem, stamp_s, target, local_map.h_min_m, warm)


@dataclasses.dataclass(frozen=True)
class ReactivePlannerConfig:
    ocp: OcpConfig = dataclasses.field(default_factory=lambda: reactive_ocp_config(n_obs_max=6))
    lookahead_m: float = 0.3
    warm_start: bool = True

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lookahead_m) and self.lookahead_m > 0.0):
            raise ValueError(f"lookahead_m must be positive, got {self.lookahead_m!r}")


class ReactivePlanner(_Planner):
    """1-step, 0.5 s plan toward the local plan (10 Hz); its node 1 is the walking command."""

    def __init__(self, data: ClosedLoopData, config: ReactivePlannerConfig = ReactivePlannerConfig(),
                 options: SolverOptions = SolverOptions()) -> None:
        super().__init__(data, config.ocp, options, config.warm_start)
        self.config = config

    def plan(self, x_init: np.ndarray, local_plan: Plan, local_map: LocalMap, stamp_s: float,
             warm: bool | None = None) -> Plan:
        """Plan from ``x_init`` toward ``local_plan``; raises :class:`SolverFailed`."""
        x0 = np.asarray(x_init, dtype=np.float64)
        target = reactive_target(local_plan, x0[:2], self.config.lookahead_m)
        target[3] = x0[3] + wrap_angle(target[3] - x0[3])
        obs, r_obs, growth = self._obstacles(local_map, x0[:2])
        # the local map's ceiling: bounds the plan's height once the robot is under it (OcpConfig)
        ceiling = self._ceiling(local_map, CEILING_TOLERANCE_M) if self.ocp.height_constraint else None
        problem = OcpProblem(x0, self.model.next_foothold(x0), target, obs, r_obs, ceiling, growth)
        return self._solve(problem, stamp_s, target, local_map.h_min_m, warm)
