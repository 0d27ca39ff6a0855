"""vSLIP reduced-order model (paper §IV, docs/design.md §4) in CasADi and numpy.

State, input, foothold::

    x = [q_x, q_y, q_z, q_phi, dq_x, dq_y, dq_z, dq_phi]      (world frame, m, rad, m/s, rad/s)
    u = [u_x, u_y, u_z, u_phi]                                 (virtual accelerations, m/s^2, rad/s^2)
    f = [x_f, y_f, 0]                                          (foothold, fixed during a step, m)

Dynamics (eq. 1-3)::

    ddq_x   = gamma (q_x - x_f) + u_x
    ddq_y   = gamma (q_y - y_f) + u_y
    ddq_z   = gamma q_z - g + u_z
    ddq_phi = u_phi
    gamma   = K(l) / m (l0 / l - 1),   l = ||[q_x, q_y, q_z] - [x_f, y_f, 0]||
    K(l)    = b0 + b1 l + b2 l^2 + b4 l^4

Foot placement at the end of each step (eq. 5-6): with the gait parameter in the heading frame
``p = [R(phi)^T [dq_x, dq_y], q_z]`` and ``[q_LL, q_LA, q_1] = A p + b``::

    [x_f', y_f'] = [q_x, q_y] + R(phi) q_LL cos(q_LA) [cos(q_1), sin(q_1)]

| symbol | meaning                              | unit  |
|--------|--------------------------------------|-------|
| m      | total mass                           | kg    |
| l0     | uncompressed leg length              | m     |
| K(l)   | leg stiffness                        | N/m   |
| g      | gravity                              | m/s^2 |
| A, b   | foot-placement heuristic (eq. 6)     | m, rad|

The CasADi functions (:func:`casadi_functions`) feed the trajectory optimizer; the numpy
versions and :func:`rk4_rollout` are an independent implementation used to validate plans.
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np

from closed_loop_data import ClosedLoopData

__all__ = ["GRAVITY_MPS2", "NX", "NU", "VslipModel", "casadi_functions", "rk4_rollout"]

GRAVITY_MPS2 = 9.81
NX = 8
NU = 4


@dataclasses.dataclass(frozen=True)
class VslipModel:
    """vSLIP parameters and foot-placement heuristic, taken from closed-loop data."""

    m_kg: float
    l0_m: float
    K_coeffs: np.ndarray  # [b0, b1, b2, b4]
    A: np.ndarray
    b: np.ndarray
    g_mps2: float = GRAVITY_MPS2

    @classmethod
    def from_data(cls, data: ClosedLoopData) -> VslipModel:
        return cls(data.m_kg, data.l0_m, np.array(data.K_coeffs), np.array(data.A), np.array(data.b))

    # ---- numpy (validation) ---------------------------------------------------------------
    def stiffness(self, l_m):
        k = self.K_coeffs
        return k[0] + k[1] * l_m + k[2] * l_m ** 2 + k[3] * l_m ** 4

    def leg_length(self, x: np.ndarray, foot_xy: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        f = np.asarray(foot_xy, dtype=np.float64)
        return np.sqrt((x[..., 0] - f[..., 0]) ** 2 + (x[..., 1] - f[..., 1]) ** 2 + x[..., 2] ** 2)

    def rhs(self, x: np.ndarray, u: np.ndarray, foot_xy: np.ndarray) -> np.ndarray:
        """dx/dt for one state (8,), input (4,), foothold (2,)."""
        x = np.asarray(x, dtype=np.float64)
        u = np.asarray(u, dtype=np.float64)
        f = np.asarray(foot_xy, dtype=np.float64)
        l_m = float(self.leg_length(x, f))
        gamma = self.stiffness(l_m) / self.m_kg * (self.l0_m / l_m - 1.0)
        acc = np.array([gamma * (x[0] - f[0]) + u[0], gamma * (x[1] - f[1]) + u[1],
                        gamma * x[2] - self.g_mps2 + u[2], u[3]])
        return np.concatenate([x[4:8], acc])

    def gait_parameter(self, x: np.ndarray) -> np.ndarray:
        """p = [vx, vy, qz]: heading-frame planar velocity and walking height, rows of x (..., 8)."""
        x = np.asarray(x, dtype=np.float64)
        c, s = np.cos(x[..., 3]), np.sin(x[..., 3])
        vx = c * x[..., 4] + s * x[..., 5]
        vy = -s * x[..., 4] + c * x[..., 5]
        return np.stack([vx, vy, x[..., 2]], axis=-1)

    def next_foothold(self, x: np.ndarray) -> np.ndarray:
        """Foothold (2,) of the step that starts at state ``x`` (eq. 5-6)."""
        x = np.asarray(x, dtype=np.float64)
        q_ll, q_la, q_1 = self.A @ self.gait_parameter(x) + self.b
        d = q_ll * np.cos(q_la)
        off_h = np.array([d * np.cos(q_1), d * np.sin(q_1)])
        c, s = np.cos(x[3]), np.sin(x[3])
        return x[:2] + np.array([c * off_h[0] - s * off_h[1], s * off_h[0] + c * off_h[1]])


def casadi_functions(model: VslipModel) -> dict[str, ca.Function]:
    """SX CasADi functions: ``rhs(x, u, f) -> dx``, ``foothold(x) -> f``, ``gait(x) -> p``,
    ``leg_sq(x, f) -> l^2``."""
    x = ca.SX.sym("x", NX)
    u = ca.SX.sym("u", NU)
    f = ca.SX.sym("f", 2)
    k = model.K_coeffs
    l_sq = (x[0] - f[0]) ** 2 + (x[1] - f[1]) ** 2 + x[2] ** 2
    l_m = ca.sqrt(l_sq)
    stiff = k[0] + k[1] * l_m + k[2] * l_sq + k[3] * l_sq ** 2
    gamma = stiff / model.m_kg * (model.l0_m / l_m - 1.0)
    acc = ca.vertcat(gamma * (x[0] - f[0]) + u[0], gamma * (x[1] - f[1]) + u[1],
                     gamma * x[2] - model.g_mps2 + u[2], u[3])
    rhs = ca.Function("vslip_rhs", [x, u, f], [ca.vertcat(x[4:8], acc)])
    c, s = ca.cos(x[3]), ca.sin(x[3])
    p = ca.vertcat(c * x[4] + s * x[5], -s * x[4] + c * x[5], x[2])
    gait = ca.Function("gait_parameter", [x], [p])
    leg = ca.mtimes(ca.DM(model.A), p) + ca.DM(model.b)
    d = leg[0] * ca.cos(leg[1])
    oh = ca.vertcat(d * ca.cos(leg[2]), d * ca.sin(leg[2]))
    foot = x[0:2] + ca.vertcat(c * oh[0] - s * oh[1], s * oh[0] + c * oh[1])
    return {"rhs": rhs, "foothold": ca.Function("next_foothold", [x], [foot]), "gait": gait,
            "leg_sq": ca.Function("leg_length_sq", [x, f], [l_sq])}


def rk4_rollout(model: VslipModel, x0: np.ndarray, u_nodes: np.ndarray, dt_s: float, nodes_per_step: int,
                foothold0_xy: np.ndarray, substeps: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """Integrate vSLIP with RK4 from ``x0`` under inputs linear between nodes (N+1, 4).

    The foothold is ``foothold0_xy`` on the first step and switches to :meth:`VslipModel.next_foothold`
    of the state at every ``nodes_per_step``-th node. Returns states (N+1, 8) and the foothold in
    force on the interval starting at each node (N+1, 2).
    """
    u_nodes = np.asarray(u_nodes, dtype=np.float64)
    n = u_nodes.shape[0] - 1
    xs = np.zeros((n + 1, NX))
    feet = np.zeros((n + 1, 2))
    xs[0] = np.asarray(x0, dtype=np.float64)
    foot = np.asarray(foothold0_xy, dtype=np.float64).copy()
    h = dt_s / substeps
    for i in range(n):
        if i > 0 and i % nodes_per_step == 0:
            foot = model.next_foothold(xs[i])
        feet[i] = foot
        x = xs[i].copy()
        for j in range(substeps):
            def u_at(tau: float) -> np.ndarray:
                return u_nodes[i] + (u_nodes[i + 1] - u_nodes[i]) * tau
            t0 = j / substeps
            k1 = model.rhs(x, u_at(t0), foot)
            k2 = model.rhs(x + 0.5 * h * k1, u_at(t0 + 0.5 / substeps), foot)
            k3 = model.rhs(x + 0.5 * h * k2, u_at(t0 + 0.5 / substeps), foot)
            k4 = model.rhs(x + h * k3, u_at(t0 + 1.0 / substeps), foot)
            x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        xs[i + 1] = x
    feet[n] = model.next_foothold(xs[n]) if n % nodes_per_step == 0 else foot
    return xs, feet
