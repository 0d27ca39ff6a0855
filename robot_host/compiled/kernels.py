"""The compiled 2 kHz path: estimator + walking controller in one numba call, and the simulated motor drivers.

The Python modules (``estimator.py``, ``controller.py``, ``gait.py``, ``hlip.py``,
``leg_kinematics.py``, ``backend.py``) are the reference; this file is the same arithmetic, operation
for operation and in the same order, written as scalar code on preallocated float64 arrays so that
numba compiles it to machine code.  ``tests/robot_host/test_compiled_controller.py`` replays a
recorded walk through both and requires the same torques to 1e-9 N m.

Why the arithmetic is written twice instead of one function serving both (the pairs a duplicate
finder lists, e.g. ``_inverse_kinematics`` and the stance Jacobian in ``estimate`` against
``leg_kinematics``): the reference must run where numba does not (``robot_host.compiled`` imports
no numba; ``HCNAV_2KHZ=python`` is the way round a numba that cannot load), so it cannot call the
njit functions here; and the kernels cannot call plain Python functions, while compiling the
reference's functions into these kernels would make the cached machine code depend on another
file, which numba's ``cache=True`` does not track (its cache is invalidated when the compiled
function's own file changes, not when a function it calls from another file does): an edit of the
reference would leave stale kernels.  The copy here is also what the 1e-9 test checks the reference
against, so it is kept as an independent writing of the same operations, with the reference named
in each function's docstring.

One tick is one call: ``tick(stamp, quat, gyro, accel, q, dq, tau_meas, est_state, ctl_state,
params, region, est, td, tau)`` reads the six sensor arrays of a ``SensorReading``, updates the estimator
and controller states in place, writes the estimate into ``est`` (layout ``E_*``), the touchdown
fields into ``td`` (``T_*``, on a stance change) and the torques into ``tau``; it returns whether
the stance leg changed.  The ``KernelState`` class owns those arrays and translates them to and
from the Python objects (``EstimatedState``, ``TouchdownRecord`` fields, targets).

Compilation: ``cache=True`` writes the machine code next to this file (``__pycache__``, or
``NUMBA_CACHE_DIR``); the first import after a change of this file compiles for ~10 s, later
processes load the cache in well under a second.  Parallel processes that compile at once each
write a complete cache file (numba writes and renames), so concurrent test runs are safe.

Array layouts (all float64; None in the reference is NaN here, a flag is 0.0/1.0):

| array | index names | meaning |
|---|---|---|
| ``est_state`` | ``ES_*`` | velocity filter (world), its validity, last stamp, last stance, ground gradient |
| ``ctl_state`` | ``CS_*`` | phase clock, stance leg, steps, rate-limited targets, yaw target, swing start, step u, previous swing IK, velocity sums and bias, H-LIP cache, command |
| ``params`` | ``P_*`` | geometry, controller and estimator constants (``make_params``) |
| ``region`` | (K, 4) | the rate limiter's half-spaces n . p + d <= 0 (``WalkingController.feasible_region``); K = 0: none |
| ``est`` | ``E_*`` | the ``EstimatedState`` of the tick (rotation row-major, per-leg feet, stance Jacobian) |
| ``td`` | ``T_*`` | touchdown: leg length, leg angle, abduction, foot (heading frame), step-mean vx, vy, q_z |
"""

from __future__ import annotations

import math
from operator import itemgetter

import numpy as np

try:
    import numba
except ImportError as exc:  # pragma: no cover - exercised only where numba is missing
    raise ImportError(
        "robot_host.compiled.kernels needs numba (pip install 'numba>=0.60,<1'); to run the Python reference "
        "instead set HCNAV_2KHZ=python or pass implementation='python'") from exc

from robot_host import biped_constants as bc

GRAVITY_MPS2 = 9.81
REGION_TOL = 1e-9   # gait.REGION_TOL
_TWO_PI = 2.0 * math.pi

# -- estimator state ------------------------------------------------------------------------------
ES_VEL = 0            # 3: velocity estimate, world axes
ES_HAS_VEL = 3
ES_LAST_STAMP = 4     # NaN before the first update
ES_LAST_STANCE = 5    # -1 before the first update
ES_SLOPE = 6          # 2: ground gradient, world axes
ES_SIZE = 8

# -- controller state -----------------------------------------------------------------------------
CS_STEP_START = 0     # NaN before the first tick
CS_LAST_STAMP = 1
CS_STANCE = 2
CS_STEPS = 3
CS_VX = 4
CS_VY = 5
CS_YAW_RATE = 6
CS_Z_TARGET = 7
CS_Z_RATE = 8
CS_YAW_TARGET = 9     # NaN until the first estimate
CS_SWING_START = 10   # 2
CS_HAS_SWING = 12
CS_STEP_U = 13        # 2
CS_Q_PREV = 15        # 4
CS_HAS_Q_PREV = 19
CS_VEL_SUM = 20       # 2
CS_VEL_COUNT = 22
CS_VEL_BIAS = 23      # 2
CS_HLIP_LAM = 25      # NaN until set
CS_HLIP_COEF = 26     # 5: c1, c2, c3, c4, k2
CS_CMD = 31           # 4: vx, vy, q_z, yaw_rate of the current command
CS_SIZE = 35

# -- parameters -----------------------------------------------------------------------------------
P_A = 0
P_RHO = 1
P_HIPS = 2            # 6: left xyz, right xyz (pelvis frame)
P_MASS = 8            # supported mass
P_LIMITS = 9          # 8
P_SWING_KP = 17       # 4
P_SWING_KD = 21       # 4
P_PERIOD = 25         # step time
P_CONTROL_DT = 26
P_INITIAL_PHASE = 27
P_COM_BELOW = 28
P_STEP_WIDTH = 29
P_MIN_WIDTH = 30
P_MAX_STEP = 31
P_SWING_HEIGHT = 32
P_LANDING_DEPTH = 33
P_LAND_PHASE = 34
P_FREEZE_PHASE = 35
P_VEL_KI = 36
P_BIAS_LIMIT = 37
P_ACCEL = 38
P_YAW_ACCEL = 39
P_HEIGHT_RATE = 40
P_YAW_ERR_LIMIT = 41
P_HEIGHT_KP = 42
P_HEIGHT_KD = 43
P_TORSO_KP = 44
P_TORSO_KD = 45
P_TORSO_PITCH = 46
P_YAW_KP = 47
P_YAW_KD = 48
P_TAU_V = 49
P_SLOPE_GAIN = 50
P_MAX_SLOPE = 51
P_SIZE = 52

# -- estimate -------------------------------------------------------------------------------------
E_STAMP = 0
E_ROT = 1             # 9
E_ROLL = 10
E_PITCH = 11
E_YAW = 12
E_GYRO = 13           # 3
E_YAW_RATE = 16
E_STANCE = 17
E_PELVIS_REL = 18     # 3
E_VEL = 21            # 3
E_QZ = 24
E_QZ_RATE = 25
E_SLOPE = 26          # 2, heading frame
E_FEET = 28           # 6: left xyz, right xyz (heading frame)
E_JAC = 34            # 12: stance-leg Jacobian columns roll, yaw, pitch, knee (pelvis frame)
E_LOAD = 46           # 2
E_Q = 48              # 8: joint angles of the reading
E_DQ = 56             # 8: joint rates of the reading
E_SEQ = 64            # estimates written so far (tells a reader on another thread which tick it has)
E_SIZE = 65

# -- touchdown ------------------------------------------------------------------------------------
T_LENGTH = 0
T_ANGLE = 1
T_ABDUCTION = 2
T_FOOT = 3            # 3
T_VX = 6
T_VY = 7
T_QZ = 8
T_SIZE = 9

# No ``nogil``: a kernel holds the GIL while it runs, so a thread reading ``est`` between two
# Python statements (the node thread publishing the state) sees one whole tick, never half of one.
_jit = numba.njit(cache=True, error_model="numpy")

# The entry points are compiled for these types only, when this module is imported (from the
# cache after the first time): inputs read-only and any layout (the views of a SensorReading, rows
# of a recording), state and outputs our own contiguous arrays.
_f8, _i8, _b1 = numba.types.float64, numba.types.int64, numba.types.boolean
_IN = numba.types.Array(_f8, 1, "A", readonly=True)
_OUT = numba.types.Array(_f8, 1, "C")
_ESTIMATE_SIG = numba.types.void(_f8, _IN, _IN, _IN, _IN, _IN, _IN, _i8, _OUT, _IN, _OUT)
_REGION = numba.types.Array(_f8, 2, "A", readonly=True)
_TICK_SIG = _b1(_f8, _IN, _IN, _IN, _IN, _IN, _IN, _OUT, _OUT, _IN, _REGION, _OUT, _OUT, _OUT)
_MOTOR_SIG = _b1(_IN, _IN, _IN, _IN, _IN, numba.types.Array(_f8, 1, "A"))


# -- small scalar helpers (same expressions as the reference) ------------------------------------
@_jit
def _remainder(x, y):
    """IEEE remainder x - n y, n the integer nearest x / y (ties to even): math.remainder."""
    absx, absy = abs(x), abs(y)
    m = np.fmod(absx, absy)
    c = absy - m
    if m < c:
        r = m
    elif m > c:
        r = -c
    else:
        r = m - 2.0 * np.fmod(0.5 * (absx - m), absy)
    return math.copysign(1.0, x) * r


@_jit
def _clamp(value, bound):
    return bound if value > bound else (-bound if value < -bound else value)


@_jit
def _smooth(s):
    s = 0.0 if s < 0.0 else (1.0 if s > 1.0 else s)
    return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)


@_jit
def _orbit_pre_impact(u_a, u_b, lam, t_step):
    c, s = math.cosh(lam * t_step), math.sinh(lam * t_step)
    a11, a12, a21, a22 = c, s / lam, lam * s, c
    b11 = a11 * a11 + a12 * a21
    b12 = a11 * a12 + a12 * a22
    b21 = a21 * a11 + a22 * a21
    b22 = a21 * a12 + a22 * a22
    rhs0 = -(b11 * u_a + a11 * u_b)
    rhs1 = -(b21 * u_a + a21 * u_b)
    m11, m12, m21, m22 = 1.0 - b11, -b12, -b21, 1.0 - b22
    det = m11 * m22 - m12 * m21
    return (m22 * rhs0 - m12 * rhs1) / det, (-m21 * rhs0 + m11 * rhs1) / det


@_jit
def _hlip_set_height(cs, z0, t_step):
    lam = math.sqrt(GRAVITY_MPS2 / z0)
    if lam == cs[CS_HLIP_LAM]:
        return
    cs[CS_HLIP_LAM] = lam
    c1, c3 = _orbit_pre_impact(1.0, 0.0, lam, t_step)
    c2, c4 = _orbit_pre_impact(0.0, 1.0, lam, t_step)
    cs[CS_HLIP_COEF] = c1
    cs[CS_HLIP_COEF + 1] = c2
    cs[CS_HLIP_COEF + 2] = c3
    cs[CS_HLIP_COEF + 3] = c4
    cs[CS_HLIP_COEF + 4] = 0.0 + 1.0 / (math.tanh(lam * t_step) * lam)


@_jit
def _hlip_step(cs, x, v, t_left, u_a, u_b):
    lam = cs[CS_HLIP_LAM]
    ch, sh = math.cosh(lam * t_left), math.sinh(lam * t_left)
    x_pre = x * ch + v * sh / lam
    v_pre = x * lam * sh + v * ch
    c1, c2, c3, c4, k2 = (cs[CS_HLIP_COEF], cs[CS_HLIP_COEF + 1], cs[CS_HLIP_COEF + 2],
                          cs[CS_HLIP_COEF + 3], cs[CS_HLIP_COEF + 4])
    return (u_a + (x_pre - c1 * u_a - c2 * u_b)
            + k2 * (v_pre - c3 * u_a - c4 * u_b))


@_jit
def _inverse_kinematics(px, py, pz, psi, a):
    """leg_kinematics.inverse_kinematics (min length 0.3 m), written again for numba: see the
    module docstring for why the kernels do not call the reference."""
    length = math.sqrt(px * px + py * py + pz * pz)
    max_length = 2.0 * a * 0.999
    length = 0.3 if length < 0.3 else (max_length if length > max_length else length)
    kappa = 2.0 * math.acos(length / (2.0 * a))
    s_phi = -px / (length * math.cos(psi))
    s_phi = -0.999 if s_phi < -0.999 else (0.999 if s_phi > 0.999 else s_phi)
    phi = math.asin(s_phi)
    wy = -length * s_phi * math.sin(psi)
    wz = -length * math.cos(phi)
    r = math.atan2(pz, py) - math.atan2(wz, wy)
    r = (r + math.pi) % (2.0 * math.pi) - math.pi
    return (r, psi, phi - 0.5 * kappa, kappa)


# -- estimator ------------------------------------------------------------------------------------
@numba.njit(_ESTIMATE_SIG, cache=True, error_model="numpy")
def estimate(stamp, quat, gyro, accel, q, dq, tau_meas, stance_leg, es, p, e):
    """StateEstimator.update: the estimate of this reading into ``e``, filter state ``es`` updated."""
    qw, qx, qy, qz = quat[0], quat[1], quat[2], quat[3]
    norm = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    w, x, y, z = qw / norm, qx / norm, qy / norm, qz / norm
    r0 = 1 - 2 * (y * y + z * z)
    r1 = 2 * (x * y - w * z)
    r2 = 2 * (x * z + w * y)
    r3 = 2 * (x * y + w * z)
    r4 = 1 - 2 * (x * x + z * z)
    r5 = 2 * (y * z - w * x)
    r6 = 2 * (x * z - w * y)
    r7 = 2 * (y * z + w * x)
    r8 = 1 - 2 * (x * x + y * y)
    roll = math.atan2(r7, r8)
    pitch = -math.asin(-1.0 if r6 < -1.0 else (1.0 if r6 > 1.0 else r6))
    yaw = math.atan2(r3, r0)
    cy, sy = math.cos(yaw), math.sin(yaw)
    wx, wy, wz = gyro[0], gyro[1], gyro[2]
    a = p[P_A]
    srx = sry = srz = 0.0      # stance foot, world axes
    svx = svy = svz = 0.0      # pelvis velocity from the stance leg, world axes
    lwx = lwy = lwz = rwx = rwy = rwz = 0.0   # feet, world axes
    for leg in range(2):
        o = 4 * leg
        rr, psi, theta, kappa = q[o], q[o + 1], q[o + 2], q[o + 3]
        h = P_HIPS + 3 * leg
        if leg == stance_leg:
            # leg_kinematics.foot_jacobian written out into e (the module docstring says why the
            # reference and this kernel do not share one function)
            cp, sp = math.cos(psi), math.sin(psi)
            cr, sr = math.cos(rr), math.sin(rr)
            s_th, c_th = math.sin(theta), math.cos(theta)
            s_tk, c_tk = math.sin(theta + kappa), math.cos(theta + kappa)
            vx = -a * (s_th + s_tk)
            vz = -a * (c_th + c_tk)
            plx, ply, plz = cp * vx, cr * sp * vx - sr * vz, sr * sp * vx + cr * vz
            ux, uz = -a * s_tk, -a * c_tk
            shx, shy, shz = cp * ux, cr * sp * ux - sr * uz, sr * sp * ux + cr * uz
            ax, ay, az = -sp, cr * cp, sr * cp
            yx, yy, yz = 0.0, -sr, cr
            j = E_JAC
            e[j + 0] = 0.0
            e[j + 1] = -plz
            e[j + 2] = ply
            e[j + 3] = yy * plz - yz * ply
            e[j + 4] = yz * plx - yx * plz
            e[j + 5] = yx * ply - yy * plx
            e[j + 6] = ay * plz - az * ply
            e[j + 7] = az * plx - ax * plz
            e[j + 8] = ax * ply - ay * plx
            e[j + 9] = ay * shz - az * shy
            e[j + 10] = az * shx - ax * shz
            e[j + 11] = ax * shy - ay * shx
        else:
            vx = -a * (math.sin(theta) + math.sin(theta + kappa))
            vz = -a * (math.cos(theta) + math.cos(theta + kappa))
            cp, sp = math.cos(psi), math.sin(psi)
            cr, sr = math.cos(rr), math.sin(rr)
            wxl, wyl = cp * vx, sp * vx
            plx, ply, plz = wxl, cr * wyl - sr * vz, sr * wyl + cr * vz
        px, py, pz = plx + p[h], ply + p[h + 1], plz + p[h + 2]
        pwx = r0 * px + r1 * py + r2 * pz
        pwy = r3 * px + r4 * py + r5 * pz
        pwz = r6 * px + r7 * py + r8 * pz
        f = E_FEET + 3 * leg
        e[f] = cy * pwx + sy * pwy
        e[f + 1] = -sy * pwx + cy * pwy
        e[f + 2] = pwz
        if leg == bc.LEFT:
            lwx, lwy, lwz = pwx, pwy, pwz
        else:
            rwx, rwy, rwz = pwx, pwy, pwz
        e[E_LOAD + leg] = -tau_meas[o + 3] / (a * max(math.sin(0.5 * kappa), 0.05))
        if leg == stance_leg:
            j = E_JAC
            d0, d1, d2, d3 = dq[o], dq[o + 1], dq[o + 2], dq[o + 3]
            jd0 = e[j] * d0 + e[j + 3] * d1 + e[j + 6] * d2 + e[j + 9] * d3
            jd1 = e[j + 1] * d0 + e[j + 4] * d1 + e[j + 7] * d2 + e[j + 10] * d3
            jd2 = e[j + 2] * d0 + e[j + 5] * d1 + e[j + 8] * d2 + e[j + 11] * d3
            rvx = wy * pz - wz * py + jd0
            rvy = wz * px - wx * pz + jd1
            rvz = wx * py - wy * px + jd2
            vwx = r0 * rvx + r1 * rvy + r2 * rvz
            vwy = r3 * rvx + r4 * rvy + r5 * rvz
            vwz = r6 * rvx + r7 * rvy + r8 * rvz
            srx, sry, srz = pwx, pwy, pwz
            svx, svy, svz = -vwx, -vwy, -vwz

    last = es[ES_LAST_STAMP]
    dt = 0.0 if math.isnan(last) else stamp - last
    es[ES_LAST_STAMP] = stamp
    if es[ES_HAS_VEL] == 0.0 or dt <= 0.0:
        es[ES_VEL], es[ES_VEL + 1], es[ES_VEL + 2] = svx, svy, svz
        es[ES_HAS_VEL] = 1.0
    else:
        a0, a1, a2 = accel[0], accel[1], accel[2]
        acx = r0 * a0 + r1 * a1 + r2 * a2
        acy = r3 * a0 + r4 * a1 + r5 * a2
        acz = r6 * a0 + r7 * a1 + r8 * a2
        k = min(1.0, dt / p[P_TAU_V])
        px_ = es[ES_VEL] + acx * dt
        py_ = es[ES_VEL + 1] + acy * dt
        pz_ = es[ES_VEL + 2] + (acz - GRAVITY_MPS2) * dt
        es[ES_VEL] = px_ + k * (svx - px_)
        es[ES_VEL + 1] = py_ + k * (svy - py_)
        es[ES_VEL + 2] = pz_ + k * (svz - pz_)
    last_stance = int(es[ES_LAST_STANCE])
    if last_stance >= 0 and stance_leg != last_stance:
        if stance_leg == bc.LEFT:
            dx, dy, dz = lwx - rwx, lwy - rwy, lwz - rwz
        else:
            dx, dy, dz = rwx - lwx, rwy - lwy, rwz - lwz
        n2 = dx * dx + dy * dy
        if not n2 < 0.01:
            gx, gy = es[ES_SLOPE], es[ES_SLOPE + 1]
            err = dz - (gx * dx + gy * dy)
            gx += p[P_SLOPE_GAIN] * err * dx / n2
            gy += p[P_SLOPE_GAIN] * err * dy / n2
            gnorm = math.hypot(gx, gy)
            if gnorm > p[P_MAX_SLOPE]:
                gx, gy = gx * p[P_MAX_SLOPE] / gnorm, gy * p[P_MAX_SLOPE] / gnorm
            es[ES_SLOPE], es[ES_SLOPE + 1] = gx, gy
    es[ES_LAST_STANCE] = stance_leg
    v0, v1, v2 = es[ES_VEL], es[ES_VEL + 1], es[ES_VEL + 2]
    gx, gy = es[ES_SLOPE], es[ES_SLOPE + 1]
    e[E_STAMP] = stamp
    e[E_ROT], e[E_ROT + 1], e[E_ROT + 2] = r0, r1, r2
    e[E_ROT + 3], e[E_ROT + 4], e[E_ROT + 5] = r3, r4, r5
    e[E_ROT + 6], e[E_ROT + 7], e[E_ROT + 8] = r6, r7, r8
    e[E_ROLL], e[E_PITCH], e[E_YAW] = roll, pitch, yaw
    e[E_GYRO], e[E_GYRO + 1], e[E_GYRO + 2] = wx, wy, wz
    e[E_YAW_RATE] = r6 * wx + r7 * wy + r8 * wz
    e[E_STANCE] = stance_leg
    e[E_PELVIS_REL] = -(cy * srx + sy * sry)
    e[E_PELVIS_REL + 1] = -(-sy * srx + cy * sry)
    e[E_PELVIS_REL + 2] = -srz
    e[E_VEL] = cy * v0 + sy * v1
    e[E_VEL + 1] = -sy * v0 + cy * v1
    e[E_VEL + 2] = v2
    e[E_QZ] = -srz + p[P_RHO] + gx * srx + gy * sry
    e[E_QZ_RATE] = v2 - gx * v0 - gy * v1
    e[E_SLOPE] = cy * gx + sy * gy
    e[E_SLOPE + 1] = -sy * gx + cy * gy
    for i in range(8):
        e[E_Q + i] = q[i]
        e[E_DQ + i] = dq[i]
    e[E_SEQ] += 1.0


# -- controller -----------------------------------------------------------------------------------
@_jit
def _to_leg_frame(e, vhx, vhy, vhz):
    cy, sy = math.cos(e[E_YAW]), math.sin(e[E_YAW])
    w0 = cy * vhx - sy * vhy
    w1 = sy * vhx + cy * vhy
    w2 = vhz
    r = E_ROT
    return (e[r] * w0 + e[r + 3] * w1 + e[r + 6] * w2,
            e[r + 1] * w0 + e[r + 4] * w1 + e[r + 7] * w2,
            e[r + 2] * w0 + e[r + 5] * w1 + e[r + 8] * w2)


@_jit
def _record_touchdown(cs, p, e, leg, td):
    """WalkingController._record_touchdown: the record's fields into td; bias and sums updated."""
    h = P_HIPS + 3 * leg
    r = E_ROT
    vx, vy, vz = p[h], p[h + 1], p[h + 2]
    w0 = e[r] * vx + e[r + 1] * vy + e[r + 2] * vz
    w1 = e[r + 3] * vx + e[r + 4] * vy + e[r + 5] * vz
    w2 = e[r + 6] * vx + e[r + 7] * vy + e[r + 8] * vz
    cy, sy = math.cos(e[E_YAW]), math.sin(e[E_YAW])
    hx, hy, hz = cy * w0 + sy * w1, -sy * w0 + cy * w1, w2
    f = E_FEET + 3 * leg
    dx, dy, dz = e[f] - hx, e[f + 1] - hy, e[f + 2] - hz
    n = max(cs[CS_VEL_COUNT], 1.0)
    for i in range(2):
        target = cs[CS_VX + i]
        err = target - cs[CS_VEL_SUM + i] / n
        bias = cs[CS_VEL_BIAS + i] + p[P_VEL_KI] * err
        lim = p[P_BIAS_LIMIT]
        cs[CS_VEL_BIAS + i] = min(max(bias, -lim), lim)
    td[T_LENGTH] = math.sqrt(dx * dx + dy * dy + dz * dz)
    td[T_ANGLE] = math.atan2(dx, -dz)
    td[T_ABDUCTION] = math.atan2(dy, -dz)
    td[T_FOOT], td[T_FOOT + 1], td[T_FOOT + 2] = e[f], e[f + 1], e[f + 2]
    td[T_VX] = cs[CS_VEL_SUM] / n
    td[T_VY] = cs[CS_VEL_SUM + 1] / n
    td[T_QZ] = e[E_QZ]
    cs[CS_VEL_SUM] = 0.0
    cs[CS_VEL_SUM + 1] = 0.0
    cs[CS_VEL_COUNT] = 0.0


@_jit
def _segment_step_scale(d0, d1, d2, s0, s1, s2):
    """gait.segment_step_scale for three components."""
    scale = 1.0
    if abs(d0) > s0:
        scale = min(scale, s0 / abs(d0))
    if abs(d1) > s1:
        scale = min(scale, s1 / abs(d1))
    if abs(d2) > s2:
        scale = min(scale, s2 / abs(d2))
    return scale


@_jit
def _in_region(region, a, b, c):
    """WalkingController._in_region: p = (a, b, c) inside every half-space n . p + d <= tol."""
    for i in range(region.shape[0]):
        if region[i, 0] * a + region[i, 1] * b + region[i, 2] * c + region[i, 3] > REGION_TOL:
            return False
    return True


@_jit
def _update_targets(cs, p, e, region, dt):
    """GaitController._follow_command (gait.py): each of vx, vy, q_z at its own rate unless that step
    leaves ``region`` (rows [n_vx, n_vy, n_qz, d]; none: no check), then along the straight
    segment to the command; the yaw rate on its own; the yaw target."""
    cmd = CS_CMD
    vx, vy, z = cs[CS_VX], cs[CS_VY], cs[CS_Z_TARGET]
    cvx, cvy, cz = cs[cmd], cs[cmd + 1], cs[cmd + 2]
    dv, dz_max = p[P_ACCEL] * dt, p[P_HEIGHT_RATE] * dt
    step_z = _clamp(cz - z, dz_max)
    nvx, nvy, nz = vx + _clamp(cvx - vx, dv), vy + _clamp(cvy - vy, dv), z + step_z
    if (region.shape[0] > 0 and not (nvx == cvx and nvy == cvy and nz == cz)
            and not (nvx == vx and nvy == vy and nz == z) and not _in_region(region, nvx, nvy, nz)):
        scale = _segment_step_scale(cvx - vx, cvy - vy, cz - z, dv, dv, dz_max)
        if scale >= 1.0:
            nvx, nvy, nz = cvx, cvy, cz
        else:
            nvx, nvy, nz = vx + scale * (cvx - vx), vy + scale * (cvy - vy), z + scale * (cz - z)
        step_z = nz - z
    cs[CS_VX], cs[CS_VY], cs[CS_Z_TARGET] = nvx, nvy, nz
    cs[CS_Z_RATE] = step_z / dt if dt > 0 else 0.0
    cs[CS_YAW_RATE] += _clamp(cs[cmd + 3] - cs[CS_YAW_RATE], p[P_YAW_ACCEL] * dt)
    yaw = e[E_YAW]
    err = _remainder(cs[CS_YAW_TARGET] + cs[CS_YAW_RATE] * dt - yaw, _TWO_PI)
    cs[CS_YAW_TARGET] = yaw + _clamp(err, p[P_YAW_ERR_LIMIT])


@_jit
def _stance_torques(cs, p, e, leg, tau):
    x, y, z = e[E_PELVIS_REL], e[E_PELVIS_REL + 1], e[E_PELVIS_REL + 2]
    fz = (p[P_MASS] * GRAVITY_MPS2
          + p[P_HEIGHT_KP] * (cs[CS_Z_TARGET] - e[E_QZ])
          + p[P_HEIGHT_KD] * (cs[CS_Z_RATE] - e[E_QZ_RATE]))
    fz = max(fz, 0.0)
    zc = max(z - p[P_COM_BELOW], 0.2)
    f0, f1, f2 = _to_leg_frame(e, fz * x / zc, fz * y / zc, fz)
    o = leg * 4
    for j in range(4):
        c = E_JAC + 3 * j
        tau[o + j] = -(e[c] * f0 + e[c + 1] * f1 + e[c + 2] * f2)
    wx, wy = e[E_GYRO], e[E_GYRO + 1]
    tau[o + bc.HIP_ROLL] += p[P_TORSO_KP] * e[E_ROLL] + p[P_TORSO_KD] * wx
    tau[o + bc.HIP_PITCH] += (p[P_TORSO_KP] * (e[E_PITCH] - p[P_TORSO_PITCH])
                              + p[P_TORSO_KD] * wy)
    yaw_err = _remainder(e[E_YAW] - cs[CS_YAW_TARGET], _TWO_PI)
    tau[o + bc.HIP_YAW] += (p[P_YAW_KP] * yaw_err
                            + p[P_YAW_KD] * (e[E_YAW_RATE] - cs[CS_YAW_RATE]))


@_jit
def _plan_step(cs, p, e, swing, t_left):
    """WalkingController._plan_step and GaitController._hlip_steps: the H-LIP step into CS_STEP_U."""
    _hlip_set_height(cs, max(cs[CS_Z_TARGET] - p[P_COM_BELOW], 0.3), p[P_PERIOD])
    x, y = e[E_PELVIS_REL], e[E_PELVIS_REL + 1]
    vx, vy = e[E_VEL], e[E_VEL + 1]
    period = p[P_PERIOD]
    u = (cs[CS_VX] + cs[CS_VEL_BIAS]) * period
    ux = _hlip_step(cs, x, vx, t_left, u, u)
    sign = 1.0 if swing == bc.LEFT else -1.0
    v_lat = cs[CS_VY] + cs[CS_VEL_BIAS + 1]
    width = max(p[P_STEP_WIDTH], abs(v_lat) * period + p[P_MIN_WIDTH])
    u_lat = v_lat * period
    uy = _hlip_step(cs, y, vy, t_left, u_lat + sign * width, u_lat - sign * width)
    max_step, min_width = p[P_MAX_STEP], p[P_MIN_WIDTH]
    ux = min(max(ux, -max_step), max_step)
    if sign > 0:
        uy = min(max(uy, min_width), max_step)
    else:
        uy = max(min(uy, -min_width), -max_step)
    cs[CS_STEP_U] = ux
    cs[CS_STEP_U + 1] = uy


@_jit
def _swing_torques(cs, p, e, q, dq, leg, t_in_step, tau):
    """WalkingController._swing_torques with GaitController._swing_curve (the swing foot's point)."""
    period = p[P_PERIOD]
    s = t_in_step / period
    if s < p[P_FREEZE_PHASE]:
        _plan_step(cs, p, e, leg, period - t_in_step)
    blend = _smooth(s / p[P_LAND_PHASE])
    x0, y0 = cs[CS_SWING_START], cs[CS_SWING_START + 1]
    fx = x0 + (cs[CS_STEP_U] - x0) * blend
    fy = y0 + (cs[CS_STEP_U + 1] - y0) * blend
    s_c = min(s, 1.0)
    lift = p[P_SWING_HEIGHT] * 16.0 * s_c * s_c * (1 - s_c) * (1 - s_c)
    lift -= p[P_LANDING_DEPTH] * s_c * s_c * s_c
    x, y = e[E_PELVIS_REL], e[E_PELVIS_REL + 1]
    gx, gy = e[E_SLOPE], e[E_SLOPE + 1]
    stance_z = e[E_FEET + 3 * (1 - leg) + 2]
    p0, p1, p2 = _to_leg_frame(e, fx - x, fy - y, stance_z + gx * fx + gy * fy + lift)
    h = P_HIPS + 3 * leg
    yaw_joint = 0.5 * cs[CS_YAW_RATE] * period * _smooth(s)
    q_des = _inverse_kinematics(p0 - p[h], p1 - p[h + 1], p2 - p[h + 2], yaw_joint, p[P_A])
    has_prev = cs[CS_HAS_Q_PREV] != 0.0
    o = leg * 4
    inv_dt = 1.0 / p[P_CONTROL_DT]
    for j in range(4):
        qd = q_des[j]
        qp = cs[CS_Q_PREV + j] if has_prev else qd
        tau[o + j] = (p[P_SWING_KP + j] * (qd - q[o + j])
                      + p[P_SWING_KD + j] * ((qd - qp) * inv_dt - dq[o + j]))
        cs[CS_Q_PREV + j] = qd
    cs[CS_HAS_Q_PREV] = 1.0


@numba.njit(_TICK_SIG, cache=True, error_model="numpy")
def tick(stamp, quat, gyro, accel, q, dq, tau_meas, es, cs, p, region, e, td, tau):
    """WalkingController.tick on one reading (the phase clock of GaitController._advance_clock);
    returns True when the stance leg changed."""
    period = p[P_PERIOD]
    if math.isnan(cs[CS_STEP_START]):
        cs[CS_STEP_START] = stamp - p[P_INITIAL_PHASE] * period
        cs[CS_LAST_STAMP] = stamp
    dt = max(stamp - cs[CS_LAST_STAMP], 0.0)
    cs[CS_LAST_STAMP] = stamp
    switched = stamp - cs[CS_STEP_START] >= period
    if switched:
        cs[CS_STANCE] = 1.0 - cs[CS_STANCE]
        cs[CS_STEP_START] += period * math.floor((stamp - cs[CS_STEP_START]) / period)
        cs[CS_STEPS] += 1.0
    stance = int(cs[CS_STANCE])
    swing = 1 - stance
    estimate(stamp, quat, gyro, accel, q, dq, tau_meas, stance, es, p, e)
    if switched:
        _record_touchdown(cs, p, e, stance, td)
    if cs[CS_HAS_SWING] == 0.0 or switched:
        fs, fw = E_FEET + 3 * stance, E_FEET + 3 * swing
        cs[CS_SWING_START] = e[fw] - e[fs]
        cs[CS_SWING_START + 1] = e[fw + 1] - e[fs + 1]
        cs[CS_HAS_SWING] = 1.0
        cs[CS_HAS_Q_PREV] = 0.0
    if math.isnan(cs[CS_YAW_TARGET]):
        cs[CS_YAW_TARGET] = e[E_YAW]
    cs[CS_VEL_SUM] += e[E_VEL]
    cs[CS_VEL_SUM + 1] += e[E_VEL + 1]
    cs[CS_VEL_COUNT] += 1.0
    _update_targets(cs, p, e, region, dt)
    t_in_step = stamp - cs[CS_STEP_START]
    _stance_torques(cs, p, e, stance, tau)
    _swing_torques(cs, p, e, q, dq, swing, t_in_step, tau)
    for j in range(8):
        lim = p[P_LIMITS + j]
        t = tau[j]
        tau[j] = lim if t > lim else (-lim if t < -lim else t)
    return switched


# -- simulated motor drivers ----------------------------------------------------------------------
@numba.njit(_MOTOR_SIG, cache=True, error_model="numpy")
def motor_drivers(tau, qvel, peak, stall, inv_no_load, ctrl):
    """MujocoBackend.write_torques: each torque saturated at the motor's peak and, while motoring
    (torque and joint velocity of the same sign), on the DC-motor line stall (1 - |w| / w0);
    written into ``ctrl``.  False (and nothing written) if a torque is not finite."""
    total = 0.0
    for j in range(tau.shape[0]):
        total += tau[j]
    if not math.isfinite(total):
        return False
    for j in range(tau.shape[0]):
        t, w, lim = tau[j], qvel[j], peak[j]
        if t * w > 0.0:
            line = stall[j] * (1.0 - (w if w > 0.0 else -w) * inv_no_load[j])
            if line < lim:
                lim = line if line > 0.0 else 0.0
        ctrl[j] = lim if t > lim else (-lim if t < -lim else t)
    return True


# -- the Python side ------------------------------------------------------------------------------
def make_params(geometry, estimator_config, config=None) -> np.ndarray:
    """``params`` from a BipedGeometry, EstimatorConfig and ControllerConfig (the estimator alone
    needs no ControllerConfig: its entries stay 0)."""
    p = np.zeros(P_SIZE)
    p[P_A] = geometry.segment_length_m
    p[P_RHO] = geometry.foot_radius_m
    p[P_HIPS:P_HIPS + 3] = geometry.hip_offset_m(1.0)
    p[P_HIPS + 3:P_HIPS + 6] = geometry.hip_offset_m(-1.0)
    p[P_TAU_V] = estimator_config.velocity_time_constant_s
    p[P_SLOPE_GAIN] = estimator_config.slope_gain
    p[P_MAX_SLOPE] = estimator_config.max_slope
    if config is None:
        return p
    leg_mass = 2 * geometry.hip_link_mass_kg + geometry.thigh_mass_kg + geometry.shin_mass_kg
    p[P_MASS] = geometry.total_mass_kg - leg_mass
    p[P_LIMITS:P_LIMITS + 8] = geometry.torque_limits_nm * 2
    p[P_SWING_KP:P_SWING_KP + 4] = config.swing_kp
    p[P_SWING_KD:P_SWING_KD + 4] = config.swing_kd
    c = config
    for index, value in ((P_PERIOD, c.step_time_s), (P_CONTROL_DT, c.control_period_s),
                         (P_INITIAL_PHASE, c.initial_phase), (P_COM_BELOW, c.com_below_pelvis_m),
                         (P_STEP_WIDTH, c.step_width_m), (P_MIN_WIDTH, c.min_step_width_m),
                         (P_MAX_STEP, c.max_step_m), (P_SWING_HEIGHT, c.swing_height_m),
                         (P_LANDING_DEPTH, c.landing_depth_m), (P_LAND_PHASE, c.swing_land_phase),
                         (P_FREEZE_PHASE, c.plan_freeze_phase), (P_VEL_KI, c.velocity_ki),
                         (P_BIAS_LIMIT, c.velocity_bias_limit_mps), (P_ACCEL, c.accel_limit_mps2),
                         (P_YAW_ACCEL, c.yaw_accel_limit_radps2),
                         (P_HEIGHT_RATE, c.height_rate_limit_mps),
                         (P_YAW_ERR_LIMIT, c.yaw_error_limit_rad), (P_HEIGHT_KP, c.height_kp),
                         (P_HEIGHT_KD, c.height_kd), (P_TORSO_KP, c.torso_kp),
                         (P_TORSO_KD, c.torso_kd), (P_TORSO_PITCH, c.torso_pitch_rad),
                         (P_YAW_KP, c.yaw_kp), (P_YAW_KD, c.yaw_kd)):
        p[index] = value
    return p


def reset_estimator_state(es: np.ndarray) -> None:
    es[:] = 0.0
    es[ES_LAST_STAMP] = math.nan
    es[ES_LAST_STANCE] = -1.0


def reset_controller_state(cs: np.ndarray, initial_height_m: float, stance_leg: int) -> None:
    cs[:] = 0.0
    cs[CS_STEP_START] = math.nan
    cs[CS_LAST_STAMP] = math.nan
    cs[CS_STANCE] = stance_leg
    cs[CS_Z_TARGET] = initial_height_m
    cs[CS_YAW_TARGET] = math.nan
    cs[CS_HLIP_LAM] = math.nan
    cs[CS_CMD + 2] = initial_height_m


def _getter(start: int, n: int):
    return itemgetter(*range(start, start + n))   # a tuple of v[start:start + n] in one C call


_ROT, _GYRO = _getter(E_ROT, 9), _getter(E_GYRO, 3)
_PELVIS_REL, _VEL, _SLOPE, _LOAD = (_getter(E_PELVIS_REL, 3), _getter(E_VEL, 3), _getter(E_SLOPE, 2),
                                    _getter(E_LOAD, 2))
_FEET = (_getter(E_FEET, 3), _getter(E_FEET + 3, 3))
_Q, _DQ = (_getter(E_Q, 4), _getter(E_Q + 4, 4)), (_getter(E_DQ, 4), _getter(E_DQ + 4, 4))
_JAC = tuple(_getter(E_JAC + 3 * i, 3) for i in range(4))


_J0, _J1, _J2, _J3 = _JAC
_TUPLE_NEW = tuple.__new__


def estimated_state(e: np.ndarray):
    """The ``EstimatedState`` held in ``e`` (one ``tolist``: a consistent copy even while the
    control thread runs; built positionally, in the field order of ``EstimatedState``)."""
    from robot_host.estimator import EstimatedState

    v = e.tolist()
    stance = int(v[E_STANCE])
    cols = (_J0(v), _J1(v), _J2(v), _J3(v))
    return _TUPLE_NEW(EstimatedState, (
        v[E_STAMP], _ROT(v), v[E_ROLL], v[E_PITCH], v[E_YAW], _GYRO(v), v[E_YAW_RATE], stance,
        _PELVIS_REL(v), _VEL(v), v[E_QZ], v[E_QZ_RATE], _SLOPE(v), (_FEET[0](v), _FEET[1](v)),
        (_Q[0](v), _Q[1](v)), (_DQ[0](v), _DQ[1](v)), (cols, None) if stance == bc.LEFT else (None, cols),
        _LOAD(v)))
