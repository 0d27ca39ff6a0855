"""An SQP whose every QP is convex, solved by PIQP (a sparse proximal interior-point QP solver).

The planners' NLP (:mod:`planning_host.trajopt`) has a convex quadratic cost and nonlinear
constraints: the vSLIP collocation defects, the leg length, X_cfeas, the obstacles' l4 rows. Each
iteration linearizes the constraints at the iterate and keeps the cost's own Hessian H, which is
constant and positive semi-definite (a generalized Gauss-Newton model), so the QP

    min_d  1/2 d' H d + grad_f' d
    s.t.   J_e d = b_e - g_e,   lbg_i - g_i <= J_i d <= ubg_i - g_i,   lbx - x <= d <= ubx - x

is convex. PIQP solves it in 15-20 sparse LDL' factorizations whatever its active set (an
active-set QP solver started far from the active set took hundreds of iterations on these
problems, docs/planners.md), and keeps the symbolic factorization across the iterations of a solve.

Globalization: an l1 merit f + nu ||violation||_1 with Armijo backtracking, nu just above the
QP's largest multiplier of the iteration; a full step the merit refuses is first retried with a
second-order correction (the constraints' curvature along the step, measured at its end, moved
into the QP: near a solution the full step of an SQP can raise the l1 merit, the Maratos effect).
A solve stops at a KKT point: the constraints hold to ``tol_pr`` and the QP's step is at most
``tol_step``. The model leaves out the constraints' curvature, so convergence is linear, not
quadratic; from a warm start it takes 3-5 iterations (docs/planners.md, measured).

Every stopping rule is an iteration count or a tolerance, so a solve's result does not depend on
the machine's speed or load. Multipliers are returned in CasADi's sign convention (positive at an
upper bound), so a failed solve's guess can go on to IPOPT.
"""

from __future__ import annotations

import dataclasses
import math

import casadi as ca
import numpy as np
import piqp
import scipy.sparse as sp

__all__ = ["ConvexSqp", "SqpResult"]


ARMIJO = 1e-4  # sufficient decrease of the merit, as a share of its slope bound
MIN_STEP_SHARE = 1e-3  # backtracking gives up below this step share
QP_EPS = 1e-7  # PIQP's absolute tolerance (residuals and duality gap)


def _nz(m: ca.SX) -> ca.SX:
    """A sparse matrix's structural nonzeros, column-major (its CCS order), as a dense vector."""
    return ca.vertcat(*m.nonzeros()) if m.nnz() else ca.SX(0, 1)


@dataclasses.dataclass(frozen=True)
class SqpResult:
    x: np.ndarray
    f: float
    lam_x: np.ndarray  # CasADi's sign convention: positive at an upper bound
    lam_g: np.ndarray
    iterations: int
    qp_iterations: int
    success: bool
    status: str  # "converged", "max_iter", "line search" or "qp <PIQP status>"


class ConvexSqp:
    """The SQP on ``nlp`` (a CasADi SX problem: ``x``, ``p``, ``f``, ``g``) with constraint bounds
    ``lbg``, ``ubg`` (rows with ``lbg == ubg`` are equalities); variable bounds come per solve."""

    def __init__(self, nlp: dict, lbg: np.ndarray, ubg: np.ndarray, *, max_iter: int = 15, tol_pr: float = 1e-6,
                 tol_step: float = 1e-4, qp_max_iter: int = 100, elastic_rho: float = 0.0) -> None:
        if max_iter < 1 or qp_max_iter < 1 or not (tol_pr > 0.0 and tol_step > 0.0):
            raise ValueError("max_iter and qp_max_iter must be positive integers, tol_pr and tol_step positive")
        if not (math.isfinite(elastic_rho) and elastic_rho >= 0.0):
            raise ValueError(f"elastic_rho must be >= 0 (0: off), got {elastic_rho!r}")
        x, p, f, g = nlp["x"], nlp["p"], nlp["f"], nlp["g"]
        self.max_iter, self.tol_pr, self.tol_step, self.qp_max_iter = max_iter, tol_pr, tol_step, qp_max_iter
        self.elastic_rho = elastic_rho
        self.lbg, self.ubg = np.asarray(lbg, dtype=np.float64), np.asarray(ubg, dtype=np.float64)
        self.eq = np.flatnonzero(self.lbg == self.ubg)
        self.ineq = np.flatnonzero(self.lbg != self.ubg)
        g_e, g_i = g[self.eq.tolist()], g[self.ineq.tolist()]
        self.n, self.n_p = x.numel(), p.numel()
        je, ji = ca.jacobian(g_e, x), ca.jacobian(g_i, x)
        hess = ca.triu(ca.hessian(f, x)[0])
        if ca.depends_on(hess, ca.vertcat(x, p)):
            raise ValueError("ConvexSqp needs a quadratic cost: its Hessian depends on x or p")
        # The matrices on their structural patterns (structural zeros kept, so that PIQP's
        # in-place updates see one pattern); their values land in the matrices' own data arrays.
        self._je, self._ji, self._hess = (self._matrix(m.sparsity()) for m in (je, ji, hess))
        self._x, self._p = np.zeros(self.n), np.zeros(self.n_p)
        self._f, self._gf = np.zeros(1), np.zeros(self.n)
        self._ge, self._gi = np.zeros(self.eq.size), np.zeros(self.ineq.size)
        self._xt, self._ft, self._gt = np.zeros(self.n), np.zeros(1), np.zeros(self.lbg.size)
        # one call per iteration (cost, gradient, constraints, Jacobians), one per merit trial,
        # evaluated through CasADi's buffers into these arrays (no conversion per call)
        self._eval = self._buffered(ca.Function("sqp_eval", [x, p], [f, ca.gradient(f, x), g_e, g_i, _nz(je), _nz(ji)]),
                                    [self._x, self._p], [self._f, self._gf, self._ge, self._gi, self._je.data,
                                                         self._ji.data])
        self._merit_eval = self._buffered(ca.Function("sqp_merit", [x, p], [f, g]), [self._xt, self._p],
                                          [self._ft, self._gt])
        hess_eval = self._buffered(ca.Function("sqp_hess", [x, p], [_nz(hess)]), [self._x, self._p],
                                   [self._hess.data])
        hess_eval[1]()  # constant (checked above)

    @staticmethod
    def _matrix(sparsity: ca.Sparsity) -> sp.csc_matrix:
        colind, row = sparsity.get_ccs()
        return sp.csc_matrix((np.zeros(sparsity.nnz()), np.array(row, dtype=np.int32),
                              np.array(colind, dtype=np.int32)), shape=sparsity.shape)

    @staticmethod
    def _buffered(fn: ca.Function, args: list[np.ndarray], results: list[np.ndarray]):
        buf, evaluate = fn.buffer()
        for i, a in enumerate(args):
            buf.set_arg(i, memoryview(a))
        for i, r in enumerate(results):
            buf.set_res(i, memoryview(r))
        return buf, evaluate  # the buffer object keeps the memory views alive

    def _violation(self, g: np.ndarray) -> float:
        """l1 norm of the constraints' violation (the bounds hold: iterates are clipped to them)."""
        return float((np.maximum(self.lbg - g, 0.0) + np.maximum(g - self.ubg, 0.0)).sum())

    def _qp(self, solver: piqp.SparseSolver, setup: bool, hess, gf, Je, b, Ji, h_l, h_u, x_l, x_u):
        """One QP: (step, multipliers of the equalities, inequalities and bounds), or None."""
        if setup:
            solver.setup(hess, gf, Je, b, Ji, h_l, h_u, x_l, x_u)
        else:
            solver.update(c=gf, A=Je, b=b, G=Ji, h_l=h_l, h_u=h_u, x_l=x_l, x_u=x_u)
        status = solver.solve()
        res = solver.result
        self._qp_iters += int(res.info.iter)
        if status != piqp.PIQP_SOLVED:
            self._qp_status = status.name if hasattr(status, "name") else str(status)
            if self.elastic_rho > 0.0:
                return self._elastic_qp(hess, gf, Je, b, Ji, h_l, h_u, x_l, x_u)
            return None
        return (np.array(res.x), np.array(res.y), np.array(res.z_u) - np.array(res.z_l),
                np.array(res.z_bu) - np.array(res.z_bl))

    def _new_solver(self) -> piqp.SparseSolver:
        """A PIQP solver with the SQP's tolerance and iteration cap."""
        solver = piqp.SparseSolver()
        st = solver.settings
        st.eps_abs, st.eps_rel, st.max_iter, st.verbose = QP_EPS, 0.0, self.qp_max_iter, False
        return solver

    def _elastic_qp(self, hess, gf, Je, b, Ji, h_l, h_u, x_l, x_u):
        """The QP with every linearized constraint relaxed by slacks of l1 cost ``elastic_rho``
        (always feasible): Je d - e+ + e- = b, Ji d - s_u <= h_u, Ji d + s_l >= h_l, slacks >= 0."""
        n, me, mi = hess.shape[0], Je.shape[0], Ji.shape[0]
        ns = 2 * me + 2 * mi
        eye_e, eye_i = sp.identity(me, format="csc"), sp.identity(mi, format="csc")
        z = sp.csc_matrix
        H = sp.block_diag((hess, z((ns, ns))), format="csc")
        c = np.concatenate([gf, np.full(ns, self.elastic_rho)])
        A = sp.hstack([Je, -eye_e, eye_e, z((me, 2 * mi))], format="csc")
        G = sp.vstack([sp.hstack([Ji, z((mi, 2 * me)), -eye_i, z((mi, mi))]),
                       sp.hstack([Ji, z((mi, 2 * me)), z((mi, mi)), eye_i])], format="csc")
        inf = np.full(mi, np.inf)
        solver = self._new_solver()
        solver.setup(H, c, A, b, G, np.concatenate([-inf, h_l]), np.concatenate([h_u, inf]),
                     np.concatenate([x_l, np.zeros(ns)]), np.concatenate([x_u, np.full(ns, np.inf)]))
        status = solver.solve()
        res = solver.result
        self._qp_iters += int(res.info.iter)
        if status != piqp.PIQP_SOLVED:
            self._qp_status = "elastic " + (status.name if hasattr(status, "name") else str(status))
            return None
        zu, zl = np.array(res.z_u), np.array(res.z_l)
        return (np.array(res.x)[:n], np.array(res.y), zu[:mi] - zl[mi:],
                np.array(res.z_bu)[:n] - np.array(res.z_bl)[:n])

    def solve(self, x0: np.ndarray, p: np.ndarray, lbx: np.ndarray, ubx: np.ndarray) -> SqpResult:
        eq, ineq = self.eq, self.ineq
        lbg_e, lbg_i, ubg_i = self.lbg[eq], self.lbg[ineq], self.ubg[ineq]
        self._p[:] = p
        x = np.clip(np.asarray(x0, dtype=np.float64), lbx, ubx)
        lam_g, lam_x = np.zeros(self.lbg.size), np.zeros(self.n)
        self._qp_iters, self._qp_status = 0, ""
        # a fresh QP solver each solve: PIQP carries state from one solve to the next (its
        # solutions moved by up to 3e-4 when one solver served a sequence), and a solve's result
        # should depend on its problem and guess alone; the symbolic set-up costs about 0.2 ms
        solver = self._new_solver()
        # the first QP's Ruiz scaling serves the solve's later QPs (the same sparsity, nearby
        # values): 5 % less per PIQP iteration, the same iterations
        solver.settings.preconditioner_reuse_on_update = True
        hess, Je, Ji = self._hess, self._je, self._ji
        status, it, f = "max_iter", 0, math.nan
        nu = 1.0
        g = np.empty(self.lbg.size)

        def merit(xt: np.ndarray) -> tuple[float, float, np.ndarray]:
            self._xt[:] = xt
            self._merit_eval[1]()
            return float(self._ft[0]) + nu * self._violation(self._gt), float(self._ft[0]), self._gt.copy()

        for it in range(1, self.max_iter + 1):
            self._x[:] = x
            self._eval[1]()
            f, gf, ge, gi = float(self._f[0]), self._gf, self._ge, self._gi
            x_l, x_u = lbx - x, ubx - x  # infinite bounds stay infinite (PIQP takes them)
            qp = self._qp(solver, it == 1, hess, gf, Je, lbg_e - ge, Ji, lbg_i - gi, ubg_i - gi, x_l, x_u)
            if qp is None:
                status = f"qp {self._qp_status}"
                break
            d, y_e, y_i, y_x = qp
            g[eq], g[ineq] = ge, gi
            viol = self._violation(g)
            if viol <= self.tol_pr and float(np.abs(d).max()) <= self.tol_step:
                lam_g[eq], lam_g[ineq], lam_x = y_e, y_i, y_x
                return SqpResult(x, f, lam_x, lam_g, it, self._qp_iters, True, "converged")
            # just above this iteration's largest multiplier (a penalty kept at the largest ever
            # seen, from a far start, made the merit refuse the full steps near the solution)
            nu = 1.0 + 1.1 * max(np.abs(y_e).max(initial=0.0), np.abs(y_i).max(initial=0.0))
            phi0 = f + nu * viol
            slope = min(float(gf @ d) - nu * viol, 0.0)  # a bound on the merit's slope along d
            alpha = 1.0
            phi, ft, gt = merit(np.clip(x + d, lbx, ubx))
            if phi > phi0 + ARMIJO * slope:
                accepted = False
                c_e, c_i = gt[eq] - ge - Je @ d, gt[ineq] - gi - Ji @ d  # second-order correction
                soc = self._qp(solver, False, hess, gf, Je, lbg_e - ge - c_e, Ji, lbg_i - gi - c_i,
                               ubg_i - gi - c_i, x_l, x_u)
                if soc is not None:
                    phi_s, ft_s, gt_s = merit(np.clip(x + soc[0], lbx, ubx))
                    if phi_s <= phi0 + ARMIJO * slope:
                        (d, y_e, y_i, y_x), (phi, ft, gt), accepted = soc, (phi_s, ft_s, gt_s), True
                while not accepted and alpha > MIN_STEP_SHARE:
                    alpha *= 0.5
                    phi, ft, gt = merit(np.clip(x + alpha * d, lbx, ubx))
                    accepted = phi <= phi0 + ARMIJO * alpha * slope
                if not accepted:
                    status = "line search"
                    break
            x, f = np.clip(x + alpha * d, lbx, ubx), ft
            # the QP's multipliers are the NLP's estimate at a full step, blended on a shorter one
            lam_g[eq] = (1.0 - alpha) * lam_g[eq] + alpha * y_e
            lam_g[ineq] = (1.0 - alpha) * lam_g[ineq] + alpha * y_i
            lam_x = (1.0 - alpha) * lam_x + alpha * y_x
            if self._violation(gt) <= self.tol_pr and alpha * float(np.abs(d).max()) <= self.tol_step:
                return SqpResult(x, f, lam_x, lam_g, it, self._qp_iters, True, "converged")
        return SqpResult(x, f, lam_x, lam_g, it, self._qp_iters, False, status)
