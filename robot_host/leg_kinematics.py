"""Analytic kinematics of one biped leg (hip roll, hip yaw, hip pitch, knee; equal segments a).

All three hip axes meet at the hip centre h (pelvis frame), so with joint angles
(r, psi, theta, kappa) the foot centre relative to the hip, in the pelvis frame, is

    v = -l (sin phi, 0, cos phi),   phi = theta + kappa / 2,   l = 2 a cos(kappa / 2)
    p = R_x(r) R_z(psi) v

| symbol | meaning | unit |
|---|---|---|
| r, psi, theta, kappa | hip roll, hip yaw, hip pitch, knee (``biped_constants`` signs) | rad |
| l (q_LL) | virtual leg length, hip centre to foot centre | m |
| phi (q_LA) | virtual leg pitch angle in the leg's sagittal plane; positive = foot behind | rad |
| a | thigh = shin length | m |

The Jacobian columns are axis_i x (foot - joint_i) (rotation axes of the chain, pelvis frame).
Everything here is scalar ``math`` on tuples: it runs inside the 2 kHz loop, where small numpy
arrays cost more than the arithmetic.

``robot_host/compiled/kernels.py`` repeats ``foot_jacobian`` (inside ``estimate``) and
``inverse_kinematics`` (``_inverse_kinematics``) operation for operation, on purpose: this module is
the reference the compiled path is tested against to 1e-9 N m, it must run without numba (the
``HCNAV_2KHZ=python`` path), and numba's cache would not notice an edit here if the kernels compiled
these functions from this file (the kernels' module docstring). A change here goes into the kernels
too, and ``tests/robot_host/test_compiled_controller.py`` fails until it does.
"""

from __future__ import annotations

import math

Vec3 = tuple[float, float, float]


def foot_position(q: tuple[float, float, float, float], a: float) -> Vec3:
    """Foot centre relative to the hip centre, pelvis frame (m)."""
    r, psi, theta, kappa = q
    vx = -a * (math.sin(theta) + math.sin(theta + kappa))
    vz = -a * (math.cos(theta) + math.cos(theta + kappa))
    cp, sp = math.cos(psi), math.sin(psi)
    cr, sr = math.cos(r), math.sin(r)
    wx, wy = cp * vx, sp * vx
    return (wx, cr * wy - sr * vz, sr * wy + cr * vz)


def foot_jacobian(q: tuple[float, float, float, float], a: float) -> tuple[Vec3, Vec3, Vec3, Vec3]:
    """(foot position, columns d foot / d q_i for i = roll, yaw, pitch, knee), pelvis frame."""
    r, psi, theta, kappa = q
    cp, sp = math.cos(psi), math.sin(psi)
    cr, sr = math.cos(r), math.sin(r)
    s_th, c_th = math.sin(theta), math.cos(theta)
    s_tk, c_tk = math.sin(theta + kappa), math.cos(theta + kappa)
    vx = -a * (s_th + s_tk)
    vz = -a * (c_th + c_tk)
    px, py, pz = cp * vx, cr * sp * vx - sr * vz, sr * sp * vx + cr * vz
    # shin vector (knee to foot) in the pelvis frame
    ux, uz = -a * s_tk, -a * c_tk
    shx, shy, shz = cp * ux, cr * sp * ux - sr * uz, sr * sp * ux + cr * uz
    # pitch axis R_x(r) R_z(psi) e_y and yaw axis R_x(r) e_z
    ax, ay, az = -sp, cr * cp, sr * cp
    yx, yy, yz = 0.0, -sr, cr
    d_roll = (0.0, -pz, py)
    d_yaw = (yy * pz - yz * py, yz * px - yx * pz, yx * py - yy * px)
    d_pitch = (ay * pz - az * py, az * px - ax * pz, ax * py - ay * px)
    d_knee = (ay * shz - az * shy, az * shx - ax * shz, ax * shy - ay * shx)
    return (px, py, pz), (d_roll, d_yaw, d_pitch, d_knee)


def inverse_kinematics(p: Vec3, psi: float, a: float,
                       min_length_m: float = 0.3) -> tuple[float, float, float, float]:
    """Joint angles (roll, yaw, pitch, knee) putting the foot at p (relative to hip, pelvis frame)
    with hip yaw ``psi``.  The leg length is clamped to [min_length_m, 0.999 * 2a]."""
    px, py, pz = p
    length = math.sqrt(px * px + py * py + pz * pz)
    max_length = 2.0 * a * 0.999
    length = min_length_m if length < min_length_m else (max_length if length > max_length
                                                          else length)
    kappa = 2.0 * math.acos(length / (2.0 * a))
    s_phi = -px / (length * math.cos(psi))
    s_phi = -0.999 if s_phi < -0.999 else (0.999 if s_phi > 0.999 else s_phi)
    phi = math.asin(s_phi)
    wy = -length * s_phi * math.sin(psi)
    wz = -length * math.cos(phi)
    r = math.atan2(pz, py) - math.atan2(wz, wy)
    r = (r + math.pi) % (2.0 * math.pi) - math.pi
    return (r, psi, phi - 0.5 * kappa, kappa)


def virtual_leg(q: tuple[float, float, float, float], a: float) -> tuple[float, float]:
    """(virtual leg length l = 2 a cos(kappa/2) in m, leg pitch phi = theta + kappa/2 in rad)."""
    return 2.0 * a * math.cos(0.5 * q[3]), q[2] + 0.5 * q[3]
