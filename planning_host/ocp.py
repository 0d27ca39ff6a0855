"""The trajectory-optimization problem of the local and reactive planners (paper §V-A, docs/design.md §5).

Formulation only; :mod:`planning_host.trajopt` transcribes it for a solver. On N+1 nodes,
dt = T / N, with x_i, u_i of :mod:`planning_host.vslip`::

    min  sum_{i=0}^{N-1} x_i' Q x_i + u_i' R u_i + (x_{i+1} - x_i)' dQ (x_{i+1} - x_i)
         + u_N' R u_N + delta' D delta + d' delta_{>=0}
    s.t. x_{i+1} = x_i + dt/2 (f(x_i, u_i, f_s) + f(x_{i+1}, u_{i+1}, f_s))   trapezoidal, step s
         f_{s+1} = foothold(x at the end of step s)                        eq. 5-6, every step
         l(x_i, f_s) <= l0                                                 leg length
         x_l <= x_i <= x_u,  u_l <= u_i <= u_u                             state and input bounds
                                   (dq_phi also within the data's yaw-rate range)
         p_i = [R(phi_i)' [dq_x, dq_y], q_z]_i = sum_j lambda_ij p_cfeas_j
         |sum_j lambda_ij - 1| <= delta_cfeas_i,  lambda_ij, delta_cfeas_i >= 0   x_i in X_cfeas
         ((q_x,i - x_o)/r_i)^4 + ((q_y,i - y_o)/r_i)^4 >= 1 - delta_obs_io,  delta_obs >= 0
                                   r_i = r_obs + r_robot + s_obs + g_o t_i, every local obstacle o
                                   (g_o = 0 but for a robot already inside the square)
         q_z,i <= h_min - s_h   for i in [N/2, N]                           local planner
         q_z,i <= max(h_min - s_h, q_z,0)  for i in [1, N/2)  once already under the ceiling
         x_0 = x_init,  x_N = x_final + delta_final

| symbol           | meaning                                              | unit     |
|------------------|------------------------------------------------------|----------|
| T, N, dt         | horizon, number of intervals, node spacing           | s, -, s  |
| Q, dQ, R         | state, smoothing and input weights (diagonal)        | -        |
| D, d             | quadratic and linear slack weights                   | -        |
| p_cfeas_j        | vertices of X_cfeas [vx, vy, qz]                      | m/s, m   |
| r_obs            | half side of an obstacle cell (l4 norm: a square)    | m        |
| r_robot, s_obs   | robot footprint radius (0.5 m), obstacle margin      | m        |
| h_min, s_h       | minimum admissible height of the local map, margin   | m        |

Choices fixed here (the paper leaves them open):
- Steps are ``nodes_per_step`` intervals long, so T = n_steps x step_duration_s exactly (the
  paper's table: 6 steps x 6 nodes over 3 s, i.e. 0.5 s per planned step). Node 0 starts a step;
  its foothold ``foothold_init_xy`` is the heuristic foothold of x_init unless the caller knows
  the real stance foot.
- Node 0 is fixed to x_init, so the per-node constraints (leg length, X_cfeas, obstacles,
  ceiling, bounds) act on nodes 1..N; they cannot change node 0.
- The running cost sums i = 0 .. N-1 (and R also weights u_N). The paper writes i = 1 .. N-1,
  which leaves the jump from x_init to x_1 (the node that becomes the command) and u_0, u_N
  unweighted; in practice that made the first command jump.
- Q weights velocities only. The slack cost adds an exact linear penalty d' delta on the
  non-negative slacks (delta_cfeas, delta_obs) to the paper's quadratic delta' D delta, so a
  constraint that can be met is met exactly rather than violated by a small slack.
- delta_obs has one entry per node and obstacle (the paper writes one per obstacle). Besides
  suiting fatrop's stage structure, on the benchmark problems the per-obstacle form took more
  IPOPT iterations (mean 26 vs 24, worst 85 vs 38 for the local planner).
- The ceiling holds from node 1 when the robot is already under it (q_z of x_init at most
  h_min - s_h + ``UNDER_CEILING_TOL_M``), bounded by the higher of the ceiling and q_z of x_init
  (a node can always stay where it is). The paper bounds nodes N/2..N only, so a plan made under
  a slab rose in its first half; the command was capped to the ceiling anyway, but the plan's
  velocities and the knees' reach were those of a robot 0.1-0.2 m higher (a door jamb met by the
  crouched robot's knee). The reactive planner carries this part only (``ceiling_ahead`` False):
  the paper gives it no ceiling at all.
- The X_cfeas slack scales the set about the origin both ways (the paper's sum = 1 + delta, delta
  >= 0, only enlarges it): a node below the set's lowest height, as after a change of closed-loop
  data under a crouched robot (Cassie's -10 deg set begins at 0.80 m, its flat one at 0.65 m), is
  reachable by the slack, so the plan is made and climbs back into the set instead of the problem
  being infeasible.
- Inactive obstacle slots (the problem has a fixed maximum number) are parked
  ``PARK_DISTANCE_M`` from the start, where no 3 s plan can reach.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from messages import limits
from planning_host.vslip import NU, NX

__all__ = ["OcpConfig", "OcpProblem", "OcpWeights", "PARK_DISTANCE_M", "local_ocp_config", "reactive_ocp_config"]

PARK_DISTANCE_M = 25.0
UNDER_CEILING_TOL_M = 0.02  # a start this far above the ceiling is under it (docstring)
_INF = math.inf


def _vec(name: str, values, n: int, nonneg: bool = False) -> tuple[float, ...]:
    vals = tuple(float(v) for v in values)
    if len(vals) != n or any(math.isnan(v) for v in vals):
        raise ValueError(f"{name} must be {n} numbers, got {values!r}")
    if nonneg and any(v < 0.0 or not math.isfinite(v) for v in vals):
        raise ValueError(f"{name} must be finite and non-negative, got {values!r}")
    return vals


@dataclasses.dataclass(frozen=True)
class OcpWeights:
    """Diagonal cost weights; defaults tuned on the benchmark problems (docs/planners.md)."""

    Q_diag: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 5.0, 1.0)
    dQ_diag: tuple[float, ...] = (0.0, 0.0, 10.0, 1.0, 20.0, 20.0, 20.0, 5.0)
    R_diag: tuple[float, ...] = (1e-3, 1e-3, 1e-3, 1e-2)
    D_final: tuple[float, ...] = (1e3, 1e3, 1e3, 1e2, 1e2, 1e2, 1e2, 1e2)
    D_cfeas: float = 1e4
    d_cfeas: float = 1e3
    D_obs: float = 1e4
    d_obs: float = 1e3
    lam_reg: float = 1e-3  # tiny curvature on lambda: it is not unique (S weights, 4 equations)

    def __post_init__(self) -> None:
        for name, n in (("Q_diag", NX), ("dQ_diag", NX), ("R_diag", NU), ("D_final", NX)):
            object.__setattr__(self, name, _vec(name, getattr(self, name), n, nonneg=True))
        for name in ("D_cfeas", "d_cfeas", "D_obs", "d_obs", "lam_reg"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name} must be finite and non-negative, got {v!r}")
        if any(q != 0.0 for q in self.Q_diag[:4]):
            raise ValueError(f"Q must be zero on positions (paper §V-A), got {self.Q_diag!r}")


@dataclasses.dataclass(frozen=True)
class OcpConfig:
    """Shape, constraints and weights of one planner's problem."""

    n_steps: int
    nodes_per_step: int
    step_duration_s: float
    height_constraint: bool
    # the ceiling on nodes N/2..N whatever the start (the local planner; the reactive one bounds
    # the height only once the robot is under the ceiling)
    ceiling_ahead: bool = True
    use_cfeas: bool = True  # False drops x in X_cfeas (the paper's ablation)
    # how x in X_cfeas is written: "vertices" (the paper's convex weights lambda over the vertices)
    # or "facets" (the hull's half-spaces, n . p + c <= delta_cfeas; no lambda)
    cfeas_form: str = "vertices"
    n_obs_max: int = 8
    r_robot_m: float = 0.5
    s_obs_m: float = 0.05
    s_h_m: float = 0.03
    # The crouched biped's knees reach ahead of the pelvis (thigh and shin 0.55 m: 0.30 m ahead at
    # q_z = 1.0 m, 0.45 m at 0.7 m), past r_robot. Each obstacle is also kept from a knee point
    # knee_ahead_m(q_z) = knee_ahead_nominal_m + knee_ahead_per_m (1.0 - q_z) ahead along the heading
    # of the node in the solver's guess (the previous plan's, a parameter; the node's own yaw
    # variable made the solves much slower)
    # by knee_radius_m + s_obs (its own slack); knee_radius_m = 0 turns it off.
    knee_radius_m: float = 0.0
    knee_ahead_nominal_m: float = 0.30
    knee_ahead_per_m: float = 0.55
    # q_z: never below the command box's lowest height (the gate would raise the robot back to it),
    # up to the controller's highest (a measured start above the box stays a feasible node 0); the
    # yaw rate inside the box's turning rate, which the gate clips to (planned faster, the robot
    # turned slower than its plan: 40 % of a generated tunnel world's commands were clipped)
    x_lower: tuple[float, ...] = (-_INF, -_INF, limits.BOX_Q_Z_M.lo, -_INF, -1.5, -1.5, -1.0,
                                  limits.BOX_YAW_RATE_RADPS.lo)
    x_upper: tuple[float, ...] = (_INF, _INF, limits.CONTROLLER_Q_Z_M.hi, _INF, 1.5, 1.5, 1.0,
                                  limits.BOX_YAW_RATE_RADPS.hi)
    u_lower: tuple[float, ...] = (-100.0, -100.0, -100.0, -20.0)
    u_upper: tuple[float, ...] = (100.0, 100.0, 100.0, 20.0)
    weights: OcpWeights = OcpWeights()

    def __post_init__(self) -> None:
        for name in ("n_steps", "nodes_per_step", "n_obs_max"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < (0 if name == "n_obs_max" else 1):
                raise ValueError(f"{name} must be a positive integer, got {v!r}")
        if not (math.isfinite(self.step_duration_s) and self.step_duration_s > 0.0):
            raise ValueError(f"step_duration_s must be positive, got {self.step_duration_s!r}")
        if self.n_intervals % 2:
            raise ValueError(f"N = {self.n_intervals} must be even (ceiling on nodes N/2..N)")
        for name in ("r_robot_m", "s_obs_m", "s_h_m", "knee_radius_m", "knee_ahead_nominal_m", "knee_ahead_per_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name} must be non-negative, got {v!r}")
        for lo_name, hi_name, n in (("x_lower", "x_upper", NX), ("u_lower", "u_upper", NU)):
            lo = _vec(lo_name, getattr(self, lo_name), n)
            hi = _vec(hi_name, getattr(self, hi_name), n)
            if any(a >= b for a, b in zip(lo, hi)):
                raise ValueError(f"{lo_name} must be below {hi_name}, got {lo!r} and {hi!r}")
            object.__setattr__(self, lo_name, lo)
            object.__setattr__(self, hi_name, hi)
        if self.cfeas_form not in ("vertices", "facets"):
            raise ValueError(f"cfeas_form must be 'vertices' or 'facets', got {self.cfeas_form!r}")
        if not isinstance(self.weights, OcpWeights):
            raise ValueError(f"weights must be OcpWeights, got {type(self.weights).__name__}")

    @property
    def n_intervals(self) -> int:
        """N."""
        return self.n_steps * self.nodes_per_step

    @property
    def horizon_s(self) -> float:
        """T."""
        return self.n_steps * self.step_duration_s

    @property
    def dt_s(self) -> float:
        return self.step_duration_s / self.nodes_per_step

    def step_start(self, node: int) -> bool:
        """Whether a new step (and foothold) starts at ``node``."""
        return node % self.nodes_per_step == 0

    def ceiling_nodes(self) -> range:
        """Nodes under the ceiling constraint whatever the start: N/2 .. N (none without
        ``ceiling_ahead``)."""
        return range(self.n_intervals // 2 if self.ceiling_ahead else self.n_intervals + 1, self.n_intervals + 1)

    def knee_ahead_m(self, qz_m):
        """How far ahead of the pelvis the knees' point lies at walking height ``qz_m`` (a number
        or a CasADi expression)."""
        return self.knee_ahead_nominal_m + self.knee_ahead_per_m * (1.0 - qz_m)

    def node_ceilings(self, ceiling_m: float | None, qz_init_m: float, none_m: float) -> np.ndarray:
        """The bound on q_z of nodes 1..N (``none_m``: no bound): the ceiling on
        :meth:`ceiling_nodes`, and on every node once the start is under it (at most
        ``UNDER_CEILING_TOL_M`` above), there no lower than the start's own height."""
        out = np.full(self.n_intervals, none_m)
        if ceiling_m is None or not self.height_constraint:
            return out
        if qz_init_m <= ceiling_m + UNDER_CEILING_TOL_M:
            out[:] = max(ceiling_m, qz_init_m)
        for k in self.ceiling_nodes():
            out[k - 1] = ceiling_m
        return out


def local_ocp_config(**overrides) -> OcpConfig:
    """Local planner (paper Table II): 6 steps, 3 s, N = 36, ceiling constraint on."""
    return OcpConfig(**{"n_steps": 6, "nodes_per_step": 6, "step_duration_s": 0.5,
                        "height_constraint": True, **overrides})


def reactive_ocp_config(**overrides) -> OcpConfig:
    """Reactive planner (paper Table II): 1 step, 0.5 s, N = 6; the ceiling only once under it
    (the paper's has none)."""
    return OcpConfig(**{"n_steps": 1, "nodes_per_step": 6, "step_duration_s": 0.5,
                        "height_constraint": True, "ceiling_ahead": False, **overrides})


@dataclasses.dataclass(frozen=True)
class OcpProblem:
    """The data of one solve.

    ``obstacles_xy_m`` (M x 2) with their half sides ``r_obs_m`` (M,); M <= n_obs_max. A half
    side may be negative (a margin given up in a tight passage: ``_Planner._obstacles``) as long
    as the inflated radius r_obs + r_robot + s_obs stays positive (``obstacle_table``).
    ``ceiling_m`` = h_min - s_h, or None for no ceiling (nothing overhead). ``r_growth_mps``
    (M,), default 0: each obstacle's inflated radius grows by this much per second along the
    plan, r(t_i) = r + g t_i (a robot that drifted inside an obstacle's square is planned back out
    at a bounded speed: ``_Planner._obstacles``).
    """

    x_init: np.ndarray
    foothold_init_xy: np.ndarray
    x_final: np.ndarray
    obstacles_xy_m: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 2)))
    r_obs_m: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    ceiling_m: float | None = None
    r_growth_mps: np.ndarray | None = None

    def __post_init__(self) -> None:
        for name, shape in (("x_init", (NX,)), ("foothold_init_xy", (2,)), ("x_final", (NX,))):
            arr = np.array(getattr(self, name), dtype=np.float64)
            if arr.shape != shape or not np.all(np.isfinite(arr)):
                raise ValueError(f"{name} must be {shape} finite, got {getattr(self, name)!r}")
            object.__setattr__(self, name, arr)
        obs = np.array(self.obstacles_xy_m, dtype=np.float64).reshape(-1, 2)
        r = np.array(self.r_obs_m, dtype=np.float64).reshape(-1)
        if r.shape[0] != obs.shape[0] or not (np.all(np.isfinite(obs)) and np.all(np.isfinite(r))):
            raise ValueError(f"obstacles ({obs.shape}) and r_obs_m ({r.shape}) must match and be finite")
        object.__setattr__(self, "obstacles_xy_m", obs)
        object.__setattr__(self, "r_obs_m", r)
        g = np.zeros(r.shape[0]) if self.r_growth_mps is None else np.array(self.r_growth_mps, dtype=np.float64).reshape(-1)
        if g.shape != r.shape or not np.all(np.isfinite(g)) or np.any(g < 0.0):
            raise ValueError(f"r_growth_mps must be {r.shape[0]} finite non-negative numbers, got {self.r_growth_mps!r}")
        object.__setattr__(self, "r_growth_mps", g)
        if self.ceiling_m is not None and not math.isfinite(self.ceiling_m):
            raise ValueError(f"ceiling_m must be finite or None, got {self.ceiling_m!r}")

    def obstacle_table(self, config: OcpConfig) -> np.ndarray:
        """(n_obs_max, 4) rows [x, y, r, g] with r = r_obs + r_robot + s_obs and g the radius's
        growth (m/s); free slots parked."""
        if self.obstacles_xy_m.shape[0] > config.n_obs_max:
            raise ValueError(f"{self.obstacles_xy_m.shape[0]} obstacles exceed n_obs_max {config.n_obs_max}")
        table = np.zeros((config.n_obs_max, 4))
        r_extra = config.r_robot_m + config.s_obs_m
        table[:, 2] = r_extra + 0.25
        to_goal = self.x_final[:2] - self.x_init[:2]
        n = np.hypot(*to_goal)
        away = -to_goal / n if n > 1e-6 else np.array([-1.0, 0.0])
        table[:, :2] = self.x_init[:2] + PARK_DISTANCE_M * away
        m = self.obstacles_xy_m.shape[0]
        table[:m, :2] = self.obstacles_xy_m
        table[:m, 2] = self.r_obs_m + r_extra
        table[:m, 3] = self.r_growth_mps
        if m and float(table[:m, 2].min()) <= 0.0:
            raise ValueError(f"an obstacle's inflated radius r_obs + r_robot + s_obs is {table[:m, 2].min():.3f} m; "
                             f"it must be positive")
        return table
