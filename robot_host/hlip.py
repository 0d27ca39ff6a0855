"""H-LIP stepping stabilization (Xiong & Ames, T-RO 2022) (docs/design.md §3).

Horizontal CoM position x relative to the stance foot and its velocity v follow the linear
inverted pendulum ddx = lambda^2 x during a step, lambda = sqrt(g / z0).  With single support
T_SSP and (instant) double support T_DSP = 0, the pre-impact state X = [x, v] maps step to step as

    X_{k+1} = A (X_k - B u_k),   A = [[cosh(lambda T), sinh(lambda T) / lambda],
                                      [lambda sinh(lambda T), cosh(lambda T)]],   B = [1, 0]'

where u_k is the step (new stance foot minus old stance foot).  A period-2 orbit with
alternating nominal steps (u_a, u_b) has pre-impact states

    X*_a = -(I - A^2)^{-1} (A^2 B u_a + A B u_b)

(period-1 is u_a = u_b = u* = v_d T).  The stepping controller is

    u = u*_a + K (X - X*_a),   K = [1, T_DSP + coth(lambda T_SSP) / lambda]   (deadbeat),

applied with X predicted at impact from the current state by the closed-form LIP solution
x(t) = x cosh(lambda t) + v / lambda sinh(lambda t),
v(t) = x lambda sinh(lambda t) + v cosh(lambda t).

| symbol | meaning | unit |
|---|---|---|
| z0 | LIP (CoM) height | m |
| lambda | sqrt(g / z0) | 1/s |
| T | step time T_SSP (here 0.4) | s |
| v_d | desired mean velocity along the axis | m/s |
| w | nominal lateral foot separation of the period-2 orbit | m |
"""

from __future__ import annotations

import math

GRAVITY_MPS2 = 9.81


def lip_lambda(z0_m: float) -> float:
    if not z0_m > 0:
        raise ValueError(f"LIP height must be positive, got {z0_m!r}")
    return math.sqrt(GRAVITY_MPS2 / z0_m)


def lip_predict(x_m: float, v_mps: float, lam: float, t_s: float) -> tuple[float, float]:
    """State of the LIP after t_s seconds from (x, v)."""
    c, s = math.cosh(lam * t_s), math.sinh(lam * t_s)
    return x_m * c + v_mps * s / lam, x_m * lam * s + v_mps * c


def orbit_pre_impact(u_a_m: float, u_b_m: float, lam: float,
                     t_step_s: float) -> tuple[float, float]:
    """Pre-impact state X*_a of the period-2 orbit stepping u_a then u_b (period-1 if equal)."""
    c, s = math.cosh(lam * t_step_s), math.sinh(lam * t_step_s)
    a11, a12, a21, a22 = c, s / lam, lam * s, c
    # A^2
    b11 = a11 * a11 + a12 * a21
    b12 = a11 * a12 + a12 * a22
    b21 = a21 * a11 + a22 * a21
    b22 = a21 * a12 + a22 * a22
    rhs0 = -(b11 * u_a_m + a11 * u_b_m)
    rhs1 = -(b21 * u_a_m + a21 * u_b_m)
    m11, m12, m21, m22 = 1.0 - b11, -b12, -b21, 1.0 - b22
    det = m11 * m22 - m12 * m21
    return (m22 * rhs0 - m12 * rhs1) / det, (-m21 * rhs0 + m11 * rhs1) / det


def deadbeat_gain(lam: float, t_step_s: float, t_dsp_s: float = 0.0) -> tuple[float, float]:
    return 1.0, t_dsp_s + 1.0 / (math.tanh(lam * t_step_s) * lam)


def hlip_step(x_pre_m: float, v_pre_mps: float, u_a_m: float, u_b_m: float,
              lam: float, t_step_s: float) -> float:
    """Step length u = u*_a + K (X - X*_a) for the pre-impact state (x_pre, v_pre)."""
    xs, vs = orbit_pre_impact(u_a_m, u_b_m, lam, t_step_s)
    k1, k2 = deadbeat_gain(lam, t_step_s)
    return u_a_m + k1 * (x_pre_m - xs) + k2 * (v_pre_mps - vs)


def nominal_steps(v_des_mps: float, t_step_s: float, width_m: float,
                  swing_sign: float) -> tuple[float, float]:
    """(u_a, u_b): this step and the next along one axis.

    Sagittal: width 0 and u_a = u_b = v_d T.  Lateral: the swing foot (side sign +1 left, -1
    right) lands ``width_m`` to its own side of the mean:
    u_a = v_d T + sign w, u_b = v_d T - sign w.
    """
    u = v_des_mps * t_step_s
    return u + swing_sign * width_m, u - swing_sign * width_m


class HlipStepper:
    """Cached H-LIP step law for the 2 kHz loop.

    X*_a is linear in (u_a, u_b): X*_a = [c1 u_a + c2 u_b, c3 u_a + c4 u_b]; the coefficients,
    the deadbeat gain and cosh/sinh for the prediction are recomputed only when lambda changes.

    ``compiled/kernels.py`` writes ``orbit_pre_impact`` and this stepper again for numba
    (``_orbit_pre_impact``, ``_hlip_set_height``, ``_hlip_step``), on purpose: this is the
    reference it is tested against, and it runs without numba (the kernels' module docstring).
    """

    def __init__(self, t_step_s: float) -> None:
        if not t_step_s > 0:
            raise ValueError(f"step time must be positive, got {t_step_s!r}")
        self.t_step_s = t_step_s
        self._lam = None
        self._coef = (0.0, 0.0, 0.0, 0.0, 0.0)

    def set_height(self, z0_m: float) -> None:
        lam = lip_lambda(z0_m)
        if lam == self._lam:
            return
        self._lam = lam
        c1, c3 = orbit_pre_impact(1.0, 0.0, lam, self.t_step_s)
        c2, c4 = orbit_pre_impact(0.0, 1.0, lam, self.t_step_s)
        self._coef = (c1, c2, c3, c4, deadbeat_gain(lam, self.t_step_s)[1])

    @property
    def lam(self) -> float:
        if self._lam is None:
            raise ValueError("HlipStepper.set_height must be called first")
        return self._lam

    def step(self, x_m: float, v_mps: float, t_left_s: float, u_a_m: float, u_b_m: float) -> float:
        """Step u for the current state (x, v) with t_left_s until impact."""
        lam = self.lam
        ch, sh = math.cosh(lam * t_left_s), math.sinh(lam * t_left_s)
        x_pre = x_m * ch + v_mps * sh / lam
        v_pre = x_m * lam * sh + v_mps * ch
        c1, c2, c3, c4, k2 = self._coef
        return (u_a_m + (x_pre - c1 * u_a_m - c2 * u_b_m)
                + k2 * (v_pre - c3 * u_a_m - c4 * u_b_m))
