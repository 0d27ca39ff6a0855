"""Transcription of the planners' problem (:mod:`planning_host.ocp`) for IPOPT, an SQP or fatrop.

The problem is built once per planner as a parametric CasADi SX NLP (SX graphs: the same as
``expand: True`` on an MX build) and re-solved with new parameters:
``[x_init (8), foothold_init (2), x_final (8), obstacles (n_obs_max x [x, y, r]),
ceiling of nodes 1..N (N), knee heading of nodes 1..N (N)]``; the ceilings follow
``OcpConfig.node_ceilings``, the knee headings are the guess's yaws (see ``parameters``).
Per node i >= 1 it carries lambda_i (S; none with ``cfeas_form = "facets"``), delta_cfeas_i,
delta_obs_i (n_obs_max); delta_final belongs to node N. Two layouts of the same problem:

``compact`` (IPOPT's and the SQP's): variables x_i, u_i and the node's multipliers/slacks; the
foothold of step s is an expression, the heuristic foothold of the state at the step's first node.

``stagewise`` (what fatrop's ``structure_detection: auto`` needs). Trapezoidal collocation is
implicit in x_{i+1}, which fatrop's gap-closing form ``s_{k+1} = F(s_k, c_k)`` does not allow,
so each stage k carries

    states   s_k = [x_k (8), f_k (2), u_k (4)]            f_k: foothold of interval k
    controls c_k = [z_k (8), w_k (4), lambda, delta_cfeas, delta_obs of node k+1 (, delta_final)]

with z_k, w_k the candidates for x_{k+1}, u_{k+1}:

    gap closing   x_{k+1} = z_k,  f_{k+1} = foothold(z_k) if node k+1 starts a step else f_k,
                  u_{k+1} = w_k
    path          z_k - x_k - dt/2 (f(x_k, u_k, f_k) + f(z_k, w_k, f_k)) = 0     (trapezoid)
                  and node k+1's constraints written on z_k

Every slack belongs to the stage of the node it relaxes, and each stage's variables and
constraints are declared in order. fatrop accepts this structure; it converges on problems
without X_cfeas, but on the full problem (X_cfeas + obstacles) it keeps regularizing its
Riccati recursion and stalls (docs/planners.md), so IPOPT stays the default.

Solvers (``SolverOptions.solver``):

- ``ipopt``: IPOPT with MUMPS; a warm start (a guess with multipliers) uses a second IPOPT
  instance with ``warm_start_init_point`` and a small initial barrier.
- ``sqp``: CasADi ``sqpmethod`` with the exact Hessian and the QP solver ``qpsol`` (qrqp by
  default: OSQP refused the indefinite Hessians, its ``regularize`` convexification made the SQP
  crawl). It runs only on warm starts; a cold start, and any SQP solve that fails (iteration
  caps ``sqp_max_iter`` and ``qp_max_iter``), go to IPOPT from the same guess, and the solution
  says which solved it (``"sqp"``, ``"sqp+ipopt"``, ``"ipopt"``). Only IPOPT's failure raises.
  ``hessian = "cost"`` replaces the Lagrangian's Hessian by the cost's (constant and convex: the cost
  is a sum of squares), so every QP is convex and OSQP, qpOASES or HPIPM accept it; the SQP's
  fixed point is still a KKT point of the NLP. HPIPM needs the stagewise layout, on which the SQP
  pins x_0 and f_0 by their bounds (set per solve) instead of an equality row, so that CasADi's
  structure detection sees stage 0 as a stage. A QP solver that raises (OSQP on an indefinite
  Hessian) counts as a failed SQP solve: IPOPT retries. ``qpsol = "piqp"`` (with the cost's
  Hessian) runs :class:`planning_host.convex_sqp.ConvexSqp` instead of CasADi's sqpmethod: the
  same SQP, its QPs given to PIQP without CasADi's conic layer (the fastest reactive solver
  measured, docs/planners.md); it stops on ``sqp_step_tol`` and hands its failures to IPOPT too.
- ``fatrop`` on the stagewise layout.
- ``ipopt_options``: further IPOPT options, (name, value) pairs (benchmarked: ``mu_strategy``
  ``adaptive``, ``nlp_scaling_method`` ``none``).

Every stopping criterion is an iteration count or a tolerance (OSQP's time-based rho adaption is
switched off), so the same problem gives the same solution on any machine at any load; only
``max_wall_time_s`` (off by default) would break that. ``compiled`` replaces CasADi's virtual
machine by C code generated from the solver's NLP functions and compiled with gcc, cached by the
code's hash (:func:`compiled_dependencies`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np
from scipy.spatial import ConvexHull

from closed_loop_data import ClosedLoopData
from planning_host.convex_sqp import ConvexSqp
from planning_host.ocp import OcpConfig, OcpProblem
from planning_host.vslip import NU, NX, VslipModel, casadi_functions

__all__ = ["Guess", "HOST_SOLVERS", "QP_SOLVERS", "SOLVERS", "Solution", "SolverFailed", "SolverOptions", "TrajectoryOptimizer",
           "cache_dir", "compiled_dependencies"]

_NO_CEILING_M = 10.0


class SolverFailed(RuntimeError):
    """The NLP solver did not converge (infeasible, iteration or time limit, numerical failure)."""


SOLVERS = ("ipopt", "sqp", "fatrop")
QP_SOLVERS = ("osqp", "qrqp", "hpipm", "daqp", "qpoases", "proxqp", "piqp")


@dataclasses.dataclass(frozen=True)
class SolverOptions:
    solver: str = "ipopt"  # "ipopt" (as the paper), "sqp" (CasADi sqpmethod) or "fatrop"
    max_iter: int = 300
    tol: float = 1e-5  # IPOPT's overall (scaled) optimality tolerance; the SQP's dual tolerance
    constr_viol_tol: float = 1e-6  # absolute tolerance on every constraint (collocation defects)
    max_wall_time_s: float | None = None  # IPOPT only; makes the result depend on the machine's speed
    print_level: int = 0
    layout: str = "auto"  # "compact", "stagewise" (fatrop needs it) or "auto" (by solver)
    warm_multipliers: bool = True  # warm starts also reuse the previous multipliers
    qpsol: str = "qrqp"  # the SQP's QP solver
    sqp_max_iter: int = 15  # the SQP's iteration cap (it starts near the solution; IPOPT retries)
    qp_max_iter: int = 1000  # the QP solver's iteration cap (qrqp; 100 failed a quarter of the warm solves)
    piqp_max_iter: int = 100  # PIQP's iteration cap (it takes 15-20; one that has not converged in 100 will not)
    # the PIQP SQP stops once its step is at most this (and the constraints hold). It converges
    # linearly (rate about 0.4-0.5 near the solution, the constraints' curvature left out), so
    # the last decades cost an iteration each: at 1e-3 its plans stay within 2.6e-3 of IPOPT's,
    # as at 1e-4, in 3.6 iterations instead of 4.0 (docs/planners.md, "Fourth round")
    sqp_step_tol: float = 1e-3
    # > 0: a QP of the PIQP SQP that PIQP cannot solve (its cap, or infeasible) is solved again
    # with every linearized constraint relaxed by slacks at this l1 cost (always feasible; the
    # step then lowers the linearized l1 merit). On the local planner's warm starts from the
    # shifted previous plan 19 of 109 first or second QPs were nearly infeasible (docs/planners.md)
    sqp_elastic_rho: float = 0.0
    convexify: str = "none"  # the SQP's Hessian convexification (sqpmethod convexify_strategy)
    compiled: bool = False  # the NLP's functions as C compiled by gcc (cached, see compiled_dependencies)
    hessian: str = "exact"  # the SQP's Hessian: "exact" (of the Lagrangian) or "cost" (the cost's, constant, convex)
    ipopt_options: tuple = ()  # extra IPOPT options, (name, value) pairs (e.g. (("mu_strategy", "adaptive"),))
    fatrop_options: tuple = ()  # extra fatrop options, (name, value) pairs (e.g. (("tol", 1e-4),))

    def __post_init__(self) -> None:
        if self.layout not in ("auto", "compact", "stagewise"):
            raise ValueError(f"layout must be 'auto', 'compact' or 'stagewise', got {self.layout!r}")
        if self.solver not in SOLVERS:
            raise ValueError(f"solver must be one of {', '.join(SOLVERS)}, got {self.solver!r}")
        if self.solver == "fatrop" and self.layout == "compact":
            raise ValueError("fatrop needs the stagewise layout")
        if self.qpsol not in QP_SOLVERS:
            raise ValueError(f"qpsol must be one of {', '.join(QP_SOLVERS)}, got {self.qpsol!r}")
        for name in ("ipopt_options", "fatrop_options"):
            v = getattr(self, name)
            if not (isinstance(v, tuple) and all(isinstance(o, tuple) and len(o) == 2 and isinstance(o[0], str)
                                                 for o in v)):
                raise ValueError(f"{name} must be (name, value) pairs, got {v!r}")
        if self.hessian not in ("exact", "cost"):
            raise ValueError(f"hessian must be 'exact' or 'cost', got {self.hessian!r}")
        if self.convexify not in ("none", "regularize", "eigen-clip", "eigen-reflect"):
            raise ValueError(f"convexify must be none, regularize, eigen-clip or eigen-reflect, got {self.convexify!r}")
        if self.qpsol == "piqp" and self.hessian != "cost":
            raise ValueError("qpsol 'piqp' needs convex QPs: hessian must be 'cost'")
        if self.qpsol == "piqp" and self.layout == "stagewise":
            raise ValueError("qpsol 'piqp' runs on the compact layout")
        if not self.sqp_step_tol > 0.0:
            raise ValueError(f"sqp_step_tol must be positive, got {self.sqp_step_tol!r}")
        if not (math.isfinite(self.sqp_elastic_rho) and self.sqp_elastic_rho >= 0.0):
            raise ValueError(f"sqp_elastic_rho must be >= 0 (0: off), got {self.sqp_elastic_rho!r}")
        for name in ("max_iter", "sqp_max_iter", "qp_max_iter", "piqp_max_iter"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be a positive integer, got {v!r}")
        if not (self.tol > 0.0 and self.constr_viol_tol > 0.0):
            raise ValueError(f"tol and constr_viol_tol must be positive, got {self.tol!r}, {self.constr_viol_tol!r}")
        if self.max_wall_time_s is not None and not (self.max_wall_time_s > 0.0):
            raise ValueError(f"max_wall_time_s must be positive, got {self.max_wall_time_s!r}")


# The planning host's ``solver`` parameter: name -> (the local planner's, the reactive planner's
# options). The SQPs start from a previous solution, so they serve the reactive planner's warm
# starts; on the local problem (N = 36, cold) neither the CasADi SQP nor the PIQP one beat IPOPT.
HOST_SOLVERS = {
    "ipopt": (SolverOptions(), SolverOptions()),
    "sqp": (SolverOptions(), SolverOptions(solver="sqp")),
    "sqp_piqp": (SolverOptions(), SolverOptions(solver="sqp", qpsol="piqp", hessian="cost")),
    "fatrop": (SolverOptions(solver="fatrop"), SolverOptions(solver="fatrop")),
}


def cache_dir() -> Path:
    """Where compiled NLP functions are kept: ``$HCNAV_CASADI_CACHE`` or ``~/.cache/hcnav/casadi``."""
    env = os.environ.get("HCNAV_CASADI_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "hcnav" / "casadi"


def compiled_dependencies(solver: ca.Function) -> str:
    """The shared library of ``solver``'s NLP functions (objective, constraints and the
    derivatives this solver uses), generated as C by CasADi and compiled once with gcc.

    The library is named by the SHA-256 of its C source (which holds the problem's constants:
    X_cfeas, the model, the weights), so a changed problem compiles anew and an unchanged one
    loads in milliseconds. Raises RuntimeError when gcc is missing or fails."""
    directory = cache_dir()
    directory.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=directory) as tmp:
        cwd = os.getcwd()
        os.chdir(tmp)  # generate_dependencies writes to a bare file name in the working directory
        try:
            solver.generate_dependencies("trajopt_nlp.c")
        finally:
            os.chdir(cwd)
        source = Path(tmp, "trajopt_nlp.c").read_bytes()
        library = directory / f"trajopt_{hashlib.sha256(source).hexdigest()[:20]}.so"
        if not library.exists():
            compiler = shutil.which(os.environ.get("CC", "gcc"))
            if compiler is None:
                raise RuntimeError("compiled planner functions need gcc (or $CC) on the PATH")
            built = Path(tmp, "trajopt_nlp.so")
            proc = subprocess.run([compiler, "-O1", "-fPIC", "-shared", str(Path(tmp, "trajopt_nlp.c")),
                                   "-o", str(built), "-lm"], capture_output=True, text=True)
            if proc.returncode != 0:
                raise RuntimeError(f"gcc failed on the planner's generated code: {proc.stderr[-2000:]}")
            os.replace(built, library)  # atomic: a concurrent build of the same source is harmless
    return str(library)


@dataclasses.dataclass(frozen=True)
class Solution:
    """A solved trajectory; times ``t_s`` are relative to node 0."""

    t_s: np.ndarray
    x: np.ndarray            # (N+1, 8)
    u: np.ndarray            # (N+1, 4)
    foothold_xy: np.ndarray  # (N+1, 2): foothold of the interval starting at each node
    lam: np.ndarray          # (N+1, S) X_cfeas weights (row 0 unused: node 0 is fixed); (N+1, 0) if off
    delta_cfeas: np.ndarray  # (N+1,)
    delta_obs: np.ndarray    # (N+1, n_obs_max)
    delta_final: np.ndarray  # (8,)
    cost: float
    iterations: int
    solve_time_s: float
    solver: str
    flat: np.ndarray         # the NLP's primal vector, for warm starts
    lam_x: np.ndarray        # its bound multipliers
    lam_g: np.ndarray        # its constraint multipliers


@dataclasses.dataclass(frozen=True)
class Guess:
    """An initial point for the solver: primal vector and, for warm starts, multipliers."""

    flat: np.ndarray
    lam_x: np.ndarray | None = None
    lam_g: np.ndarray | None = None


class TrajectoryOptimizer:
    """One planner's NLP, built once, solved many times."""

    def __init__(self, config: OcpConfig, data: ClosedLoopData, options: SolverOptions = SolverOptions()) -> None:
        self.config = config
        self.options = options
        self.model = VslipModel.from_data(data)
        self.p_cfeas = np.array(data.p_cfeas)
        self.yaw_rate_range_radps = np.array(data.yaw_rate_range_radps)
        self.layout = options.layout if options.layout != "auto" else (
            "stagewise" if options.solver == "fatrop" else "compact")
        self._fn = casadi_functions(self.model)
        self._build()

    # ---- construction ---------------------------------------------------------------------
    def _build(self) -> None:
        cfg, w = self.config, self.config.weights
        n, dt, n_obs = cfg.n_intervals, cfg.dt_s, cfg.n_obs_max
        facets = cfg.use_cfeas and cfg.cfeas_form == "facets"
        n_v = self.p_cfeas.shape[0] if cfg.use_cfeas and not facets else 0
        hull = ConvexHull(self.p_cfeas).equations if facets else None  # rows [n (3), c], unit n
        rhs, foothold, gait, leg_sq = (self._fn[k] for k in ("rhs", "foothold", "gait", "leg_sq"))
        l0_sq = self.model.l0_m ** 2
        par = ca.SX.sym("p", NX + 2 + NX + 4 * n_obs + 2 * n)
        x_init, f_init, x_final = par[0:8], par[8:10], par[10:18]
        obs = ca.reshape(par[18:18 + 4 * n_obs], 4, n_obs).T if n_obs else None  # rows [x, y, r, g]
        ceiling = par[18 + 4 * n_obs:18 + 4 * n_obs + n]
        knee_heading = par[18 + 4 * n_obs + n:18 + 4 * n_obs + 2 * n]
        xl, xu = np.array(cfg.x_lower), np.array(cfg.x_upper)
        xl[7] = max(xl[7], self.yaw_rate_range_radps[0])
        xu[7] = min(xu[7], self.yaw_rate_range_radps[1])
        ul, uu = np.array(cfg.u_lower), np.array(cfg.u_upper)
        stagewise = self.layout == "stagewise"
        # the SQP on the stagewise layout pins x_0 and f_0 by their bounds (set per solve), not by an
        # equality row: HPIPM's structure detection then sees stage 0 as a stage
        pin_by_bounds = self._pin_by_bounds = stagewise and self.options.solver == "sqp"

        syms, lbx, ubx = [], [], []
        g, lbg, ubg = [], [], []
        self._idx: dict[str, list[np.ndarray]] = {k: [] for k in ("x", "u", "f", "z", "w", "lam", "dc", "do", "df")}
        count = [0]

        def var(kind: str, size: int, lo, hi) -> ca.SX:
            sym = ca.SX.sym(f"{kind}{len(self._idx[kind])}", size)
            syms.append(sym)
            lbx.extend(np.broadcast_to(lo, (size,)).tolist())
            ubx.extend(np.broadcast_to(hi, (size,)).tolist())
            self._idx[kind].append(np.arange(count[0], count[0] + size))
            count[0] += size
            return sym

        def con(expr: ca.SX, lo: float, hi: float) -> None:
            g.append(expr)
            lbg.extend([lo] * expr.numel())
            ubg.extend([hi] * expr.numel())

        def node_vars(k: int):
            """Per-node variables of node k >= 1 (X_cfeas weights and slacks)."""
            lam = var("lam", n_v, 0.0, np.inf) if n_v else None
            dc = var("dc", 1, 0.0, np.inf) if cfg.use_cfeas else None
            d_o = var("do", n_obs, 0.0, np.inf) if n_obs else None
            df = var("df", NX, -np.inf, np.inf) if k == n else None
            return lam, dc, d_o, df

        def node_constraints(k: int, x_n, foot, lam, dc, d_o, df):
            """Constraints and slack cost of node k >= 1 with state x_n (foothold of its interval)."""
            c = 0
            con(leg_sq(x_n, foot) - l0_sq, -np.inf, 0.0)
            if facets:
                # every facet's distance (m or m/s) at most delta_cfeas
                con(ca.mtimes(ca.DM(hull[:, :3]), gait(x_n)) + ca.DM(hull[:, 3]) - dc, -np.inf, 0.0)
                c += w.D_cfeas * dc ** 2 + w.d_cfeas * dc
            elif cfg.use_cfeas:
                con(gait(x_n) - ca.mtimes(ca.DM(self.p_cfeas.T), lam), 0.0, 0.0)
                # |sum lambda - 1| <= delta_cfeas: the set scaled about the origin, up or down,
                # so a node outside it on any side (below its lowest height too) has a slack
                con(ca.sum1(lam) - 1.0 - dc, -np.inf, 0.0)
                con(ca.sum1(lam) - 1.0 + dc, 0.0, np.inf)
                c += w.D_cfeas * dc ** 2 + w.d_cfeas * dc + w.lam_reg * ca.sumsqr(lam)
            if n_obs and cfg.knee_radius_m > 0.0:
                # ahead along the node's heading in the guess (a parameter: the node's own yaw
                # variable in the constraint made the local solves 2-6 times slower), linear in q_z
                ahead = cfg.knee_ahead_m(x_n[2])
                heading = knee_heading[k - 1]
                knee_x, knee_y = x_n[0] + ahead * ca.cos(heading), x_n[1] + ahead * ca.sin(heading)
            for j in range(n_obs):
                r_j = obs[j, 2] + obs[j, 3] * (k * dt)  # the radius at node k's time
                rx = (x_n[0] - obs[j, 0]) / r_j
                ry = (x_n[1] - obs[j, 1]) / r_j
                con(rx ** 4 + ry ** 4 - 1.0 + d_o[j], 0.0, np.inf)
                if cfg.knee_radius_m > 0.0:  # the knees' point, same slack
                    r_k = r_j - cfg.r_robot_m + cfg.knee_radius_m
                    kx, ky = (knee_x - obs[j, 0]) / r_k, (knee_y - obs[j, 1]) / r_k
                    con(kx ** 4 + ky ** 4 - 1.0 + d_o[j], 0.0, np.inf)
                c += w.D_obs * d_o[j] ** 2 + w.d_obs * d_o[j]
            if cfg.height_constraint:
                con(x_n[2] - ceiling[k - 1], -np.inf, 0.0)
            if df is not None:
                con(x_n - x_final - df, 0.0, 0.0)
                c += ca.dot(ca.DM(w.D_final), df ** 2)
            return c

        def running_cost(k: int, x_k, u_k, x_n, u_n):
            # i = 0 .. N-1 (see ocp.py: the first interval is smoothed too); R also weights u_N
            dx = x_n - x_k
            c = (ca.dot(ca.DM(w.Q_diag), x_k ** 2) + ca.dot(ca.DM(w.R_diag), u_k ** 2)
                 + ca.dot(ca.DM(w.dQ_diag), dx ** 2))
            return c + ca.dot(ca.DM(w.R_diag), u_n ** 2) if k == n - 1 else c

        def trapezoid(x_k, u_k, x_n, u_n, foot):
            return x_n - x_k - 0.5 * dt * (rhs(x_k, u_k, foot) + rhs(x_n, u_n, foot))

        cost = 0
        if stagewise:
            # node 0's state bounds are left open: x_0 is pinned to x_init
            x_k = var("x", NX, -np.inf, np.inf)
            f_k = var("f", 2, -np.inf, np.inf)
            u_k = var("u", NU, ul, uu)
            if not pin_by_bounds:
                con(ca.vertcat(x_k - x_init, f_k - f_init), 0.0, 0.0)
            for k in range(n):
                z = var("z", NX, xl, xu)
                wu = var("w", NU, ul, uu)
                extra = node_vars(k + 1)
                x_n = var("x", NX, -np.inf, np.inf)
                f_n = var("f", 2, -np.inf, np.inf)
                u_n = var("u", NU, ul, uu)
                con(x_n - z, 0.0, 0.0)  # gap closing, explicit in the next stage's states
                con(f_n - (foothold(z) if cfg.step_start(k + 1) else f_k), 0.0, 0.0)
                con(u_n - wu, 0.0, 0.0)
                con(trapezoid(x_k, u_k, z, wu, f_k), 0.0, 0.0)
                if k >= 1 and cfg.step_start(k):
                    con(leg_sq(x_k, f_k) - l0_sq, -np.inf, 0.0)
                cost += node_constraints(k + 1, z, f_k, *extra) + running_cost(k, x_k, u_k, z, wu)
                x_k, u_k, f_k = x_n, u_n, f_n
        else:
            x_k = var("x", NX, -np.inf, np.inf)
            u_k = var("u", NU, ul, uu)
            con(x_k - x_init, 0.0, 0.0)
            foot = f_init
            for k in range(n):
                if k >= 1 and cfg.step_start(k):
                    foot = foothold(x_k)
                    con(leg_sq(x_k, foot) - l0_sq, -np.inf, 0.0)
                x_n = var("x", NX, xl, xu)
                u_n = var("u", NU, ul, uu)
                extra = node_vars(k + 1)
                con(trapezoid(x_k, u_k, x_n, u_n, foot), 0.0, 0.0)
                cost += node_constraints(k + 1, x_n, foot, *extra) + running_cost(k, x_k, u_k, x_n, u_n)
                x_k, u_k = x_n, u_n

        nlp = {"x": ca.vertcat(*syms), "p": par, "f": cost, "g": ca.vertcat(*g)}
        self._lbx, self._ubx = np.array(lbx), np.array(ubx)
        self._lbg, self._ubg = np.array(lbg), np.array(ubg)
        self._n_v = n_v
        opt = self.options
        self._solver_warm = None
        self._sqp = None
        ipopt = {"print_level": opt.print_level, "sb": "yes", "max_iter": opt.max_iter, "tol": opt.tol,
                 "constr_viol_tol": opt.constr_viol_tol, **dict(opt.ipopt_options)}
        if opt.max_wall_time_s is not None:
            ipopt["max_wall_time"] = opt.max_wall_time_s
        if opt.solver in ("ipopt", "sqp"):
            # the SQP starts from the previous solution; a cold start (nothing to start from) and
            # a failed SQP solve go to IPOPT, which converges from anywhere
            self._solver = self._nlpsol("ipopt", nlp, {"print_time": False, "ipopt": ipopt})
            if opt.warm_multipliers:
                # a warm start sits near the solution: start with a small barrier, keep the point
                warm = dict(ipopt, warm_start_init_point="yes", mu_init=1e-3, warm_start_bound_push=1e-6,
                            warm_start_mult_bound_push=1e-6, warm_start_slack_bound_push=1e-6)
                self._solver_warm = self._nlpsol("ipopt", nlp, {"print_time": False, "ipopt": warm})
            if opt.solver == "sqp" and opt.qpsol == "piqp":
                self._sqp = ConvexSqp(nlp, self._lbg, self._ubg, max_iter=opt.sqp_max_iter, tol_pr=opt.constr_viol_tol,
                                      tol_step=opt.sqp_step_tol, qp_max_iter=opt.piqp_max_iter,
                                      elastic_rho=opt.sqp_elastic_rho)
            elif opt.solver == "sqp":
                sqp_opts = self._sqp_options()
                if opt.hessian == "cost":
                    # the cost is a convex quadratic: its Hessian (constant) is a convex model of the
                    # Lagrangian's, so every QP is convex (OSQP and HPIPM need that); the SQP's fixed
                    # point is still a KKT point of the NLP, reached in more (cheaper) iterations
                    x_sym = nlp["x"]
                    lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", nlp["g"].numel())
                    hess = ca.hessian(cost, x_sym)[0]
                    sqp_opts["hess_lag"] = ca.Function("nlp_hess_l", [x_sym, par, lam_f, lam_g], [lam_f * hess],
                                                       ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])
                self._sqp = self._nlpsol("sqpmethod", nlp, sqp_opts)
        else:
            opts = {"print_time": False, "structure_detection": "auto", "equality": (self._lbg == self._ubg).tolist(),
                    "fatrop": {"print_level": opt.print_level, "max_iter": opt.max_iter,
                               "tol": min(opt.tol, opt.constr_viol_tol), **dict(opt.fatrop_options)}}
            self._solver = self._nlpsol("fatrop", nlp, opts)

    def _sqp_options(self) -> dict:
        opt = self.options
        qp: dict = {"error_on_fail": False}
        if opt.qpsol == "osqp":
            # adaptive_rho_interval 0 (OSQP's default) times the factorization to decide when to
            # adapt rho: the iterates would depend on wall time. A fixed interval keeps them exact.
            qp["osqp"] = {"verbose": False, "eps_abs": 1e-7, "eps_rel": 1e-7, "max_iter": 4000, "polish": True,
                          "adaptive_rho_interval": 25, "check_termination": 5}
        elif opt.qpsol == "qrqp":
            # an iteration cap, not a time limit: a QP whose active set will not settle fails the
            # SQP (IPOPT retries) after the same work on every machine
            qp.update(print_iter=False, print_header=False, print_info=False, max_iter=opt.qp_max_iter)
        elif opt.qpsol == "qpoases":
            qp.update(printLevel="none", sparse=True, enableEqualities=True)
        elif opt.qpsol == "hpipm":
            qp["hpipm"] = {"iter_max": 100, "mode": "robust", "warm_start": 1}
        return {"print_time": False, "qpsol": opt.qpsol, "qpsol_options": qp, "max_iter": opt.sqp_max_iter,
                "tol_pr": opt.constr_viol_tol, "tol_du": opt.tol, "min_step_size": 1e-12,
                "convexify_strategy": opt.convexify, "print_header": False, "print_iteration": opt.print_level > 0,
                "print_status": opt.print_level > 0, "error_on_fail": False}

    def _nlpsol(self, plugin: str, nlp: dict, opts: dict) -> ca.Function:
        """``nlpsol`` on the SX problem, or, with ``compiled``, on its functions as C built by gcc."""
        solver = ca.nlpsol("trajopt", plugin, nlp, opts)
        if not self.options.compiled:
            return solver
        return ca.nlpsol("trajopt", plugin, compiled_dependencies(solver), opts)

    # ---- parameters and guesses -----------------------------------------------------------
    def parameters(self, problem: OcpProblem, guess: Guess) -> np.ndarray:
        """The NLP's parameter vector; the knees' point of node k lies along the guess's yaw at
        node k (a turning plan's knees turn with it, a node behind in the turn by one solve)."""
        cfg = self.config
        ceiling = cfg.node_ceilings(problem.ceiling_m, float(problem.x_init[2]), _NO_CEILING_M)
        knee_heading = [guess.flat[self._idx["x"][k][3]] for k in range(1, cfg.n_intervals + 1)]
        return np.concatenate([problem.x_init, problem.foothold_init_xy, problem.x_final,
                               problem.obstacle_table(cfg).ravel(), ceiling, knee_heading])

    def _pack(self, xs: np.ndarray, us: np.ndarray, lam: np.ndarray, dc: np.ndarray, d_o: np.ndarray,
              x_final: np.ndarray, foot0: np.ndarray) -> np.ndarray:
        cfg = self.config
        n = cfg.n_intervals
        flat = np.zeros(self._lbx.shape[0])
        feet = np.zeros((n + 1, 2))
        feet[0] = foot0
        for k in range(1, n + 1):
            feet[k] = self.model.next_foothold(xs[k]) if cfg.step_start(k) else feet[k - 1]
        idx = self._idx
        for k in range(n + 1):
            flat[idx["x"][k]] = xs[k]
            flat[idx["u"][k]] = us[k]
            if idx["f"]:
                flat[idx["f"][k]] = feet[k]
        for k in range(n):
            if idx["z"]:
                flat[idx["z"][k]] = xs[k + 1]
                flat[idx["w"][k]] = us[k + 1]
            if idx["lam"]:
                flat[idx["lam"][k]] = lam[k + 1]
            if idx["dc"]:
                flat[idx["dc"][k]] = dc[k + 1]
            if cfg.n_obs_max:
                flat[idx["do"][k]] = d_o[k + 1]
        flat[idx["df"][0]] = xs[n] - x_final
        return flat

    def cold_guess(self, problem: OcpProblem) -> Guess:
        """The paper's initial guess: states linear from x_init to x_final, zero inputs."""
        n = self.config.n_intervals
        s = np.linspace(0.0, 1.0, n + 1)[:, None]
        xs = (1.0 - s) * problem.x_init + s * problem.x_final
        lam = np.full((n + 1, self._n_v), 1.0 / max(self._n_v, 1))
        return Guess(self._pack(xs, np.zeros((n + 1, NU)), lam, np.zeros(n + 1),
                                np.zeros((n + 1, self.config.n_obs_max)), problem.x_final, problem.foothold_init_xy))

    def warm_guess(self, problem: OcpProblem, previous: Solution, shift_s: float) -> Guess:
        """The previous solution advanced by ``shift_s`` (held at its end), node 0 set to x_init;
        the previous multipliers as they are (their stages do not shift by whole nodes)."""
        n = self.config.n_intervals
        t = np.clip(previous.t_s[0] + shift_s + np.arange(n + 1) * self.config.dt_s, previous.t_s[0], previous.t_s[-1])

        def interp(a: np.ndarray) -> np.ndarray:
            return np.stack([np.interp(t, previous.t_s, a[:, j]) for j in range(a.shape[1])], axis=1) \
                if a.shape[1] else np.zeros((n + 1, 0))

        xs = interp(previous.x)
        xs[0] = problem.x_init
        near = np.clip(np.searchsorted(previous.t_s, t), 0, previous.t_s.shape[0] - 1)
        flat = self._pack(xs, interp(previous.u), previous.lam[near], previous.delta_cfeas[near],
                          previous.delta_obs[near], problem.x_final, problem.foothold_init_xy)
        return Guess(flat, previous.lam_x, previous.lam_g)

    # ---- solving ---------------------------------------------------------------------------
    def solve(self, problem: OcpProblem, guess: Guess | None = None) -> Solution:
        """Solve for ``problem`` from ``guess`` (default: the cold guess); raises :class:`SolverFailed`."""
        guess = self.cold_guess(problem) if guess is None else guess
        lbx, ubx = self._lbx, self._ubx
        if self._pin_by_bounds:
            lbx, ubx = lbx.copy(), ubx.copy()
            pinned = np.concatenate([problem.x_init, problem.foothold_init_xy])
            index = np.concatenate([self._idx["x"][0], self._idx["f"][0]])
            lbx[index] = ubx[index] = pinned
        args = {"x0": guess.flat, "p": self.parameters(problem, guess), "lbx": lbx, "ubx": ubx,
                "lbg": self._lbg, "ubg": self._ubg}
        t0 = time.perf_counter()
        out, stats, name, iterations = None, {}, self.options.solver, 0
        if isinstance(self._sqp, ConvexSqp) and guess.lam_g is not None:
            res = self._sqp.solve(guess.flat, args["p"], lbx, ubx)
            out = {"x": res.x, "f": res.f, "lam_x": res.lam_x, "lam_g": res.lam_g}
            stats, iterations = {"success": res.success, "return_status": res.status}, res.iterations
            if not (res.success and np.all(np.isfinite(res.x))):
                out, name = None, "sqp+ipopt"  # retried by IPOPT from the same guess
        elif self._sqp is not None and guess.lam_g is not None:
            try:
                out = self._sqp(**args, lam_x0=guess.lam_x, lam_g0=guess.lam_g)
                stats = self._sqp.stats()
            except RuntimeError:  # a QP solver that refuses the QP (OSQP: KKT matrix not quasi-definite)
                out, stats = None, {}
            iterations = int(stats.get("iter_count", 0))
            if out is None or not (stats.get("success", False) and np.all(np.isfinite(np.array(out["x"])))):
                out, name = None, "sqp+ipopt"  # retried by IPOPT from the same guess
        if out is None:
            solver = self._solver
            if guess.lam_g is not None and self._solver_warm is not None:
                solver = self._solver_warm
                args.update(lam_x0=guess.lam_x, lam_g0=guess.lam_g)
            elif self._sqp is not None:
                name = "ipopt"  # a cold start: nothing for the SQP to start from
            out = solver(**args)
            stats = solver.stats()
            iterations += int(stats.get("iter_count", 0))
        elapsed = time.perf_counter() - t0
        flat = np.array(out["x"]).ravel()
        if not stats.get("success", False) or not np.all(np.isfinite(flat)):
            raise SolverFailed(f"{name}: {stats.get('return_status', 'unknown')} after "
                               f"{iterations} iterations, {elapsed * 1e3:.1f} ms")
        sol = self._unpack(flat, problem.foothold_init_xy, float(out["f"]), iterations, elapsed)
        return dataclasses.replace(sol, solver=name, lam_x=np.array(out["lam_x"]).ravel(),
                                   lam_g=np.array(out["lam_g"]).ravel())

    def _unpack(self, flat: np.ndarray, foot0: np.ndarray, cost: float, iterations: int,
                elapsed: float) -> Solution:
        cfg = self.config
        n = cfg.n_intervals
        idx = self._idx
        lam = np.zeros((n + 1, self._n_v))
        dc = np.zeros(n + 1)
        d_o = np.zeros((n + 1, cfg.n_obs_max))
        for k in range(n):
            if idx["lam"]:
                lam[k + 1] = flat[idx["lam"][k]]
            if idx["dc"]:
                dc[k + 1] = flat[idx["dc"][k]][0]
            if cfg.n_obs_max:
                d_o[k + 1] = flat[idx["do"][k]]
        xs = np.stack([flat[i] for i in idx["x"]])
        if idx["f"]:
            feet = np.stack([flat[i] for i in idx["f"]])
        else:  # compact layout: footholds are functions of the states, recompute them
            feet = np.zeros((n + 1, 2))
            feet[0] = foot0
            for k in range(1, n + 1):
                feet[k] = self.model.next_foothold(xs[k]) if cfg.step_start(k) else feet[k - 1]
        return Solution(
            t_s=np.arange(n + 1) * cfg.dt_s,
            x=xs, u=np.stack([flat[i] for i in idx["u"]]),
            foothold_xy=feet, lam=lam, delta_cfeas=dc, delta_obs=d_o,
            delta_final=flat[idx["df"][0]].copy(), cost=cost, iterations=iterations, solve_time_s=elapsed,
            solver=self.options.solver, flat=flat, lam_x=np.zeros(0), lam_g=np.zeros(0))
