"""Fits of the reduced-order model to the closed loop (paper §IV, eq. 3 and eq. 5-6).

Foot placement (eq. 6): [q_LL, q_LA, q_1]' = A p + b with p = [vx, vy, q_z] at the end of a step
and A = [[a11, 0, a13], [a21, 0, a23], [0, a32, a33]]. Leg coordinates of a touchdown, from the
pelvis point P to the new foot contact F in the heading frame (convention of
``docs/closed_loop_data.md``): q_LL = |F - P|, q_LA = elevation of the P -> F ray below the
horizontal (pi/2: foot straight below), q_1 = azimuth of its horizontal part (+ left). The
single-leg model cannot alternate left and right steps, so the alternating part of the lateral
offset (+w for a left foot, -w for a right one, fitted) is removed before the angles are taken.

vSLIP leg force (eq. 3): in stance the model accelerates as ddq = gamma (q - f) - g e_z (+ u),
gamma = K(l)/m (l0/l - 1). With u = 0 on the nominal gait, the radial specific force
a_r = (ddq + g e_z) . (q - f) / l equals gamma l, so m a_r = K(l) (l0 - l), linear in the
coefficients of K(l) = b0 + b1 l + b2 l^2 + b4 l^4 for a chosen l0 (above every stance length).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

GRAVITY_MPS2 = 9.81
A_PATTERN = np.array([[1, 0, 1], [1, 0, 1], [0, 1, 1]], dtype=bool)


@dataclass(frozen=True)
class FootPlacementFit:
    A: np.ndarray
    b: np.ndarray
    r2: tuple[float, float, float]
    half_width_m: float
    samples: int


def leg_coordinates(touchdowns: np.ndarray, half_width_m: float) -> np.ndarray:
    """Rows [vx, vy, qz, dx, dy, dz, leg] -> rows [q_LL, q_LA, q_1] (alternation removed)."""
    dx, dy, dz, leg = touchdowns[:, 3], touchdowns[:, 4], touchdowns[:, 5], touchdowns[:, 6]
    side = np.where(leg == 0, 1.0, -1.0)  # left foot +, right foot -
    dy_sym = dy - side * half_width_m
    horiz = np.hypot(dx, dy_sym)
    return np.column_stack([np.sqrt(dx ** 2 + dy_sym ** 2 + dz ** 2), np.arctan2(-dz, horiz),
                            np.arctan2(dy_sym, dx)])


def _r2(y: np.ndarray, y_hat: np.ndarray) -> float:
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    return 1.0 - float(np.sum((y - y_hat) ** 2)) / ss_tot if ss_tot > 0 else 1.0


def fit_foot_placement(touchdowns: np.ndarray) -> FootPlacementFit:
    if len(touchdowns) < 12:
        raise ValueError(f"foot-placement fit needs at least 12 touchdowns, got {len(touchdowns)}")
    p = touchdowns[:, :3]
    side = np.where(touchdowns[:, 6] == 0, 1.0, -1.0)
    # lateral offset = a vy + c + side w: the alternating half width w by least squares
    design = np.column_stack([p[:, 1], np.ones(len(p)), side])
    coef, *_ = np.linalg.lstsq(design, touchdowns[:, 4], rcond=None)
    half_width = float(coef[2])
    y = leg_coordinates(touchdowns, half_width)
    A = np.zeros((3, 3))
    b = np.zeros(3)
    r2 = []
    for row in range(3):
        cols = np.flatnonzero(A_PATTERN[row])
        X = np.column_stack([p[:, cols], np.ones(len(p))])
        sol, *_ = np.linalg.lstsq(X, y[:, row], rcond=None)
        A[row, cols] = sol[:-1]
        b[row] = sol[-1]
        r2.append(_r2(y[:, row], X @ sol))
    return FootPlacementFit(A=A, b=b, r2=tuple(r2), half_width_m=half_width, samples=len(p))


@dataclass(frozen=True)
class VslipFit:
    m_kg: float
    l0_m: float
    K_coeffs: tuple[float, float, float, float]  # b0, b1, b2, b4
    rms_force_n: float
    samples: int

    def K(self, l_m: np.ndarray) -> np.ndarray:
        b0, b1, b2, b4 = self.K_coeffs
        return b0 + b1 * l_m + b2 * l_m ** 2 + b4 * l_m ** 4


def stance_accelerations(stance: np.ndarray, max_gap_s: float = 0.0075) -> np.ndarray:
    """Rows [l, a_r] from consecutive same-leg stance samples [t, P(3), F(3), leg]."""
    rows = []
    for i in range(1, len(stance) - 1):
        t0, t1, t2 = stance[i - 1, 0], stance[i, 0], stance[i + 1, 0]
        same = stance[i - 1, 7] == stance[i, 7] == stance[i + 1, 7]
        same_foot = np.allclose(stance[i - 1, 4:7], stance[i + 1, 4:7], atol=0.01)
        if not (same and same_foot and t1 - t0 < max_gap_s and t2 - t1 < max_gap_s):
            continue
        h0, h1 = t1 - t0, t2 - t1
        p0, p1, p2 = stance[i - 1, 1:4], stance[i, 1:4], stance[i + 1, 1:4]
        acc = 2.0 * ((p2 - p1) / h1 - (p1 - p0) / h0) / (h0 + h1)
        leg = p1 - stance[i, 4:7]
        length = float(np.linalg.norm(leg))
        a_r = float(np.dot(acc + np.array([0.0, 0.0, GRAVITY_MPS2]), leg) / length)
        rows.append((length, a_r))
    return np.array(rows)


def fit_vslip(stance: np.ndarray, m_kg: float, l0_min_m: float = 0.0, l0_margin_m: float = 0.05) -> VslipFit:
    """Least-squares K(l) for l0 = max(longest stance leg, ``l0_min_m``) + margin."""
    data = stance_accelerations(stance)
    if len(data) < 50:
        raise ValueError(f"vSLIP fit needs at least 50 stance samples, got {len(data)}")
    length, a_r = data[:, 0], data[:, 1]
    l0 = float(max(length.max(), l0_min_m) + l0_margin_m)
    force = m_kg * a_r
    lever = l0 - length
    X = np.column_stack([lever, lever * length, lever * length ** 2, lever * length ** 4])
    coef, *_ = np.linalg.lstsq(X, force, rcond=None)
    # The data cover the gait's stance lengths only; K(l) must stay positive on [0.5 l0, l0] (the
    # planner's range). Where it does not, pseudo-observations outside the data hold K at its
    # value at the nearest data edge, with growing weight until it is positive everywhere.
    basis = lambda ls: np.column_stack([np.ones_like(ls), ls, ls ** 2, ls ** 4])  # noqa: E731
    check = np.linspace(0.5 * l0, l0, 101)
    outside = check[(check < length.min()) | (check > length.max())]
    weight = 1.0
    while np.any(basis(check) @ coef <= 0.0) and outside.size and weight < 1e7:
        k_const = max(float(np.median(force / np.maximum(lever, 1e-3))), 1.0)
        edge = np.where(outside < length.min(), length.min(), length.max())
        k_edge = np.maximum(basis(edge) @ coef, k_const)
        Xa = np.vstack([X, weight * basis(outside)])
        coef, *_ = np.linalg.lstsq(Xa, np.concatenate([force, weight * k_edge]), rcond=None)
        weight *= 10.0
    rms = float(np.sqrt(np.mean((X @ coef - force) ** 2)))
    return VslipFit(m_kg=m_kg, l0_m=l0, K_coeffs=tuple(float(c) for c in coef), rms_force_n=rms,
                    samples=len(data))


def foothold(state: np.ndarray, fit: FootPlacementFit) -> np.ndarray:
    """Next foothold [x_f, y_f] from the state [q_x, q_y, q_z, q_phi, dq_x, dq_y, ...] (eq. 5)."""
    phi = state[3]
    c, s = math.cos(phi), math.sin(phi)
    v_head = (c * state[4] + s * state[5], -s * state[4] + c * state[5])
    q_ll, q_la, q_1 = fit.A @ np.array([v_head[0], v_head[1], state[2]]) + fit.b
    reach = q_ll * math.cos(q_la)
    local = np.array([reach * math.cos(q_1), reach * math.sin(q_1)])
    return state[:2] + np.array([c * local[0] - s * local[1], s * local[0] + c * local[1]])


def rollout(x0: np.ndarray, foot0: np.ndarray, vslip: VslipFit, feet: FootPlacementFit,
            duration_s: float, step_s: float = 0.4, dt_s: float = 0.001, t_in_step0_s: float = 0.0,
            ground_slope: float = 0.0) -> np.ndarray:
    """vSLIP with u = 0 from x0 (8 states), footholds from the heuristics at step ends.

    Returns rows [t, q_x, q_y, q_z]. (RK4 on the stance dynamics, yaw held.) ``foot0`` is the first
    foothold [x, y] on flat ground at z = 0, or [x, y, z] on the ground; the ground rises by
    ``ground_slope`` (dz/dx, world x) from it, each later foothold lies on it, and the foot-placement
    heuristics take the height above the ground under the pelvis as their q_z.
    """
    x = np.array(x0, dtype=float)
    foot0 = np.asarray(foot0, dtype=float)
    f = np.array([foot0[0], foot0[1], foot0[2] if foot0.shape[0] > 2 else 0.0])
    x_ref, z_ref = float(f[0]), float(f[2])

    def ground(x_m: float) -> float:
        return z_ref + ground_slope * (x_m - x_ref)

    def deriv(state: np.ndarray) -> np.ndarray:
        q = state[:3]
        leg = q - f
        length = float(np.linalg.norm(leg))
        gamma = float(vslip.K(np.array(length))) / vslip.m_kg * (vslip.l0_m / length - 1.0)
        acc = gamma * leg - np.array([0.0, 0.0, GRAVITY_MPS2])
        return np.concatenate([state[4:7], [state[7]], acc, [0.0]])

    out = [(0.0, *x[:3])]
    t, t_step = 0.0, t_in_step0_s
    while t < duration_s - 1e-12:
        k1 = deriv(x)
        k2 = deriv(x + 0.5 * dt_s * k1)
        k3 = deriv(x + 0.5 * dt_s * k2)
        k4 = deriv(x + dt_s * k3)
        x = x + dt_s / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        t += dt_s
        t_step += dt_s
        if t_step >= step_s - 1e-12:
            t_step -= step_s
            above = x.copy()
            above[2] = x[2] - ground(float(x[0]))
            f[:2] = foothold(above, feet)
            f[2] = ground(float(f[0]))
        out.append((t, *x[:3]))
    return np.array(out)
