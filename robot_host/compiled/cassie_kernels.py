"""Cassie's 2 kHz path compiled: leg kinematics, estimator and walking torques in numba.

The Python modules are the reference (``robot_host/cassie_kinematics.py`` on MuJoCo's functions,
``cassie_estimator.py``, ``cassie_controller.py`` with ``gait.py`` and ``hlip.py``); this file is the
same arithmetic on preallocated float64 arrays:

- ``legs``: what ``CassieKinematics.update`` asks of MuJoCo every tick (``mj_kinematics``,
  ``mj_comPos``, ``mj_rne`` and two ``mj_jac`` on a private copy posed by the encoders), from the
  model's own arrays (``TreeArrays``) by the same definitions:
  - body frames in tree order: x_b = x_parent + R_parent p_b, q_b = q_parent q_body, then each joint
    of the body turns the frame about its anchor (hinge: the axis by q - qpos0; ball: its
    quaternion; free: the pose itself), as ``mj_kinematics`` does;
  - the robot's centre of mass from each body's mass at its inertial frame (``mj_comPos``);
  - a hinge's Jacobian column at a point p: a x (p - o) (translation) and a (rotation), a the
    joint's world axis and o its anchor (``mj_jac``);
  - a hinge's gravity torque at rest: -sum over the bodies b it carries of m_b g . (a x (c_b - o))
    (``mj_rne`` at zero velocity and acceleration: the bias force);
- ``estimate``: ``CassieEstimator.update`` around ``legs`` (layout ``E_*``, state ``ES_*``);
- ``walk_torques``: the controller's LIP velocity observer, stance and swing torques with the H-LIP
  step (state ``CS_*``, constants ``CP_*``). The phase clock, the command side (the gate's rate
  limiter) and the touchdown records stay Python (``CassieController.tick``): a few scalar
  operations, and the objects other modules read.

The simulated motor drivers are the biped's ``kernels.motor_drivers`` (``CassieBackend``).
``tests/robot_host/test_cassie_kernels.py`` checks the kinematics against MuJoCo on random poses (to
1e-12), the estimator's state and the controller's torques on a walk against the reference (to
1e-9) and the drivers. As in ``kernels.py``, functions that exist there or in the reference
(``_orbit``, ``_clamp``, ``_remainder``) are written again here: numba's cache follows the compiled
function's own file only, so a kernel calling into another file could run stale machine code after
an edit of that file.

Output layout of ``legs`` (one row per leg, float64):

| columns | name | meaning (pelvis frame) |
|---|---|---|
| 0:3 | ``O_FOOT`` | foot contact point (the middle of the toe and heel sites) |
| 3:6 | ``O_FOOT_VEL`` | its velocity from the seven leg joints' rates |
| 6:21 | ``O_JAC`` | 3 x 5 stiff-spring Jacobian over roll, yaw, pitch, knee, foot (row-major) |
| 21:36 | ``O_JAC_ROT`` | the foot's angular-velocity Jacobian over the same motors |
| 36:39 | ``O_SOLE`` | unit heel-to-toe vector |
| 39:42 | ``O_TURN`` | foot joint axis x sole |
| 42:47 | ``O_GRAVITY`` | gravity torques over the five motors' joints (knee column less the tarsus) |
| 47:56 | ``O_HIP_AXES`` | hip roll, yaw and pitch axes (rows) |
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

try:
    import numba
except ImportError as exc:  # pragma: no cover - exercised only where numba is missing
    raise ImportError(
        "robot_host.compiled.cassie_kernels needs numba (pip install 'numba>=0.60,<1'); to run the "
        "Python reference instead set HCNAV_2KHZ=python or pass implementation='python'") from exc

O_FOOT, O_FOOT_VEL, O_JAC, O_JAC_ROT, O_SOLE, O_TURN, O_GRAVITY, O_HIP_AXES = 0, 3, 6, 21, 36, 39, 42, 47
O_SIZE = 56
N_CHAIN = 7          # hip roll, hip yaw, hip pitch, knee, shin, tarsus, foot (the chain's hinges)

JNT_FREE, JNT_BALL, JNT_SLIDE, JNT_HINGE = 0, 1, 2, 3

_jit = numba.njit(cache=True, error_model="numpy", fastmath=False)


@dataclass(frozen=True)
class TreeArrays:
    """The model arrays the kernel reads (copies: the kernel never touches the MjModel)."""

    parent: np.ndarray        # (nbody,) int64
    body_pos: np.ndarray      # (nbody, 3)
    body_quat: np.ndarray     # (nbody, 4) w x y z
    body_ipos: np.ndarray     # (nbody, 3)
    body_mass: np.ndarray     # (nbody,)
    jnt_adr: np.ndarray       # (nbody,) int64: first joint of the body
    jnt_num: np.ndarray       # (nbody,) int64
    jnt_type: np.ndarray      # (njnt,) int64
    jnt_qadr: np.ndarray      # (njnt,) int64
    jnt_pos: np.ndarray       # (njnt, 3)
    jnt_axis: np.ndarray      # (njnt, 3)
    qpos0: np.ndarray         # (nq,)
    carried: np.ndarray       # (2, N_CHAIN, nbody) 1.0 where the chain joint carries the body
    chain_jnt: np.ndarray     # (2, N_CHAIN) int64: the chain's joints per leg
    site_body: np.ndarray     # (2, 2) int64: [leg, toe/heel] body
    site_pos: np.ndarray      # (2, 2, 3): [leg, toe/heel] position in its body
    foot_jnt: np.ndarray      # (2,) int64: the foot joint (its axis for ``O_TURN``)
    hip_jnt: np.ndarray       # (2, 3) int64: hip roll, yaw, pitch joints


def tree_arrays(model, chain_joint_ids, toe_site_ids, heel_site_ids, foot_joint_ids, hip_joint_ids) -> TreeArrays:
    """``TreeArrays`` of a MuJoCo model; the ids per leg as ``CassieKinematics`` looks them up."""
    nbody = model.nbody
    if model.nbody > 1 and np.any(model.body_parentid[1:] >= np.arange(1, nbody)):
        raise ValueError("the body tree must list every parent before its children")
    for j in range(model.njnt):
        if int(model.jnt_type[j]) == JNT_SLIDE:
            raise ValueError("cassie_kernels: slide joints are not supported")
    carried = np.zeros((2, N_CHAIN, nbody))
    parent = np.asarray(model.body_parentid, dtype=np.int64)
    for leg in range(2):
        for k, j in enumerate(chain_joint_ids[leg]):
            root = int(model.jnt_bodyid[j])
            for b in range(nbody):
                a = b
                while a != 0 and a != root:
                    a = int(parent[a])
                if a == root:
                    carried[leg, k, b] = 1.0
    sb = np.array([[model.site_bodyid[toe_site_ids[leg]], model.site_bodyid[heel_site_ids[leg]]]
                   for leg in range(2)], dtype=np.int64)
    sp = np.array([[model.site_pos[toe_site_ids[leg]], model.site_pos[heel_site_ids[leg]]] for leg in range(2)])
    return TreeArrays(
        parent=parent, body_pos=np.array(model.body_pos, dtype=np.float64),
        body_quat=np.array(model.body_quat, dtype=np.float64), body_ipos=np.array(model.body_ipos, dtype=np.float64),
        body_mass=np.array(model.body_mass, dtype=np.float64),
        jnt_adr=np.asarray(model.body_jntadr, dtype=np.int64), jnt_num=np.asarray(model.body_jntnum, dtype=np.int64),
        jnt_type=np.asarray(model.jnt_type, dtype=np.int64), jnt_qadr=np.asarray(model.jnt_qposadr, dtype=np.int64),
        jnt_pos=np.array(model.jnt_pos, dtype=np.float64), jnt_axis=np.array(model.jnt_axis, dtype=np.float64),
        qpos0=np.array(model.qpos0, dtype=np.float64), carried=carried,
        chain_jnt=np.asarray(chain_joint_ids, dtype=np.int64), site_body=sb, site_pos=sp,
        foot_jnt=np.asarray(foot_joint_ids, dtype=np.int64), hip_jnt=np.asarray(hip_joint_ids, dtype=np.int64))


@_jit
def _quat_mul(a0, a1, a2, a3, b0, b1, b2, b3):
    return (a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
            a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
            a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
            a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0)


@_jit
def _quat_to_mat(q0, q1, q2, q3, out):
    """Row-major 3 x 3 of a unit quaternion (w, x, y, z) into ``out`` (9,)."""
    q00, q01, q02, q03 = q0 * q0, q0 * q1, q0 * q2, q0 * q3
    q11, q12, q13 = q1 * q1, q1 * q2, q1 * q3
    q22, q23, q33 = q2 * q2, q2 * q3, q3 * q3
    out[0] = q00 + q11 - q22 - q33
    out[4] = q00 - q11 + q22 - q33
    out[8] = q00 - q11 - q22 + q33
    out[1] = 2.0 * (q12 - q03)
    out[2] = 2.0 * (q13 + q02)
    out[3] = 2.0 * (q12 + q03)
    out[5] = 2.0 * (q23 - q01)
    out[6] = 2.0 * (q13 - q02)
    out[7] = 2.0 * (q23 + q01)


@_jit
def _rot(m, v0, v1, v2):
    return (m[0] * v0 + m[1] * v1 + m[2] * v2,
            m[3] * v0 + m[4] * v1 + m[5] * v2,
            m[6] * v0 + m[7] * v1 + m[8] * v2)


@_jit
def forward(qpos, parent, body_pos, body_quat, body_ipos, jnt_adr, jnt_num, jnt_type, jnt_qadr, jnt_pos,
            jnt_axis, qpos0, xpos, xquat, xmat, xipos, xanchor, xaxis):
    """Every body's frame (``xpos``, ``xquat``, ``xmat`` row-major (nbody, 9)) and inertial point,
    every joint's world anchor and axis, for joint positions ``qpos`` (``mj_kinematics``)."""
    nbody = parent.shape[0]
    xpos[0, :] = 0.0
    xquat[0, 0] = 1.0
    xquat[0, 1:] = 0.0
    _quat_to_mat(1.0, 0.0, 0.0, 0.0, xmat[0])
    xipos[0, :] = 0.0
    for b in range(1, nbody):
        p = parent[b]
        r = _rot(xmat[p], body_pos[b, 0], body_pos[b, 1], body_pos[b, 2])
        px, py, pz = xpos[p, 0] + r[0], xpos[p, 1] + r[1], xpos[p, 2] + r[2]
        q0, q1, q2, q3 = _quat_mul(xquat[p, 0], xquat[p, 1], xquat[p, 2], xquat[p, 3],
                                   body_quat[b, 0], body_quat[b, 1], body_quat[b, 2], body_quat[b, 3])
        m = xmat[b]
        for j in range(jnt_adr[b], jnt_adr[b] + jnt_num[b]):
            a = jnt_qadr[j]
            if jnt_type[j] == JNT_FREE:
                px, py, pz = qpos[a], qpos[a + 1], qpos[a + 2]
                n = math.sqrt(qpos[a + 3] ** 2 + qpos[a + 4] ** 2 + qpos[a + 5] ** 2 + qpos[a + 6] ** 2)
                q0, q1, q2, q3 = qpos[a + 3] / n, qpos[a + 4] / n, qpos[a + 5] / n, qpos[a + 6] / n
                xanchor[j, 0], xanchor[j, 1], xanchor[j, 2] = px, py, pz
                xaxis[j, 0], xaxis[j, 1], xaxis[j, 2] = 0.0, 0.0, 1.0
                continue
            _quat_to_mat(q0, q1, q2, q3, m)
            jp = _rot(m, jnt_pos[j, 0], jnt_pos[j, 1], jnt_pos[j, 2])
            ax, ay, az = px + jp[0], py + jp[1], pz + jp[2]
            xanchor[j, 0], xanchor[j, 1], xanchor[j, 2] = ax, ay, az
            w = _rot(m, jnt_axis[j, 0], jnt_axis[j, 1], jnt_axis[j, 2])
            xaxis[j, 0], xaxis[j, 1], xaxis[j, 2] = w[0], w[1], w[2]
            if jnt_type[j] == JNT_HINGE:
                half = 0.5 * (qpos[a] - qpos0[a])
                s = math.sin(half)
                l0, l1, l2, l3 = math.cos(half), jnt_axis[j, 0] * s, jnt_axis[j, 1] * s, jnt_axis[j, 2] * s
            else:  # ball
                n = math.sqrt(qpos[a] ** 2 + qpos[a + 1] ** 2 + qpos[a + 2] ** 2 + qpos[a + 3] ** 2)
                l0, l1, l2, l3 = qpos[a] / n, qpos[a + 1] / n, qpos[a + 2] / n, qpos[a + 3] / n
            q0, q1, q2, q3 = _quat_mul(q0, q1, q2, q3, l0, l1, l2, l3)
            _quat_to_mat(q0, q1, q2, q3, m)
            jp = _rot(m, jnt_pos[j, 0], jnt_pos[j, 1], jnt_pos[j, 2])
            px, py, pz = ax - jp[0], ay - jp[1], az - jp[2]
        n = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
        q0, q1, q2, q3 = q0 / n, q1 / n, q2 / n, q3 / n
        xquat[b, 0], xquat[b, 1], xquat[b, 2], xquat[b, 3] = q0, q1, q2, q3
        _quat_to_mat(q0, q1, q2, q3, m)
        xpos[b, 0], xpos[b, 1], xpos[b, 2] = px, py, pz
        r = _rot(m, body_ipos[b, 0], body_ipos[b, 1], body_ipos[b, 2])
        xipos[b, 0], xipos[b, 1], xipos[b, 2] = px + r[0], py + r[1], pz + r[2]


@_jit
def legs(qpos, vel7, gravity, parent, body_pos, body_quat, body_ipos, body_mass, jnt_adr, jnt_num, jnt_type,
         jnt_qadr, jnt_pos, jnt_axis, qpos0, carried, chain_jnt, site_body, site_pos, foot_jnt, hip_jnt,
         xpos, xquat, xmat, xipos, xanchor, xaxis, out, com):
    """Both legs' kinematics (the module's table) for ``qpos`` and the chains' joint rates ``vel7``
    (2, 7); ``gravity`` (3,) in the pelvis frame, or NaN in its first entry for zero gravity
    torques. Writes ``out`` (2, O_SIZE) and ``com`` (3,), the robot's centre of mass."""
    forward(qpos, parent, body_pos, body_quat, body_ipos, jnt_adr, jnt_num, jnt_type, jnt_qadr, jnt_pos,
            jnt_axis, qpos0, xpos, xquat, xmat, xipos, xanchor, xaxis)
    nbody = parent.shape[0]
    total = 0.0
    cx = cy = cz = 0.0
    for b in range(1, nbody):
        mb = body_mass[b]
        total += mb
        cx += mb * xipos[b, 0]
        cy += mb * xipos[b, 1]
        cz += mb * xipos[b, 2]
    com[0], com[1], com[2] = cx / total, cy / total, cz / total
    with_gravity = not math.isnan(gravity[0])
    cols = np.empty((3, N_CHAIN))
    rcols = np.empty((3, N_CHAIN))
    g7 = np.zeros(N_CHAIN)
    for leg in range(2):
        o = out[leg]
        tb, hb = site_body[leg, 0], site_body[leg, 1]
        t = _rot(xmat[tb], site_pos[leg, 0, 0], site_pos[leg, 0, 1], site_pos[leg, 0, 2])
        h = _rot(xmat[hb], site_pos[leg, 1, 0], site_pos[leg, 1, 1], site_pos[leg, 1, 2])
        tx, ty, tz = xpos[tb, 0] + t[0], xpos[tb, 1] + t[1], xpos[tb, 2] + t[2]
        hx, hy, hz = xpos[hb, 0] + h[0], xpos[hb, 1] + h[1], xpos[hb, 2] + h[2]
        px, py, pz = 0.5 * (tx + hx), 0.5 * (ty + hy), 0.5 * (tz + hz)
        o[O_FOOT], o[O_FOOT + 1], o[O_FOOT + 2] = px, py, pz
        for k in range(N_CHAIN):
            j = chain_jnt[leg, k]
            a0, a1, a2 = xaxis[j, 0], xaxis[j, 1], xaxis[j, 2]
            dx, dy, dz = px - xanchor[j, 0], py - xanchor[j, 1], pz - xanchor[j, 2]
            cols[0, k] = a1 * dz - a2 * dy
            cols[1, k] = a2 * dx - a0 * dz
            cols[2, k] = a0 * dy - a1 * dx
            rcols[0, k], rcols[1, k], rcols[2, k] = a0, a1, a2
            g = 0.0
            if with_gravity:
                for b in range(1, nbody):
                    if carried[leg, k, b] != 0.0:
                        ex, ey, ez = xipos[b, 0] - xanchor[j, 0], xipos[b, 1] - xanchor[j, 1], xipos[b, 2] - xanchor[j, 2]
                        g -= body_mass[b] * (gravity[0] * (a1 * ez - a2 * ey) + gravity[1] * (a2 * ex - a0 * ez)
                                             + gravity[2] * (a0 * ey - a1 * ex))
            g7[k] = g
        for r in range(3):
            v = 0.0
            for k in range(N_CHAIN):
                v += cols[r, k] * vel7[leg, k]
            o[O_FOOT_VEL + r] = v
            for c in range(5):
                k = (0, 1, 2, 3, 6)[c]
                o[O_JAC + 5 * r + c] = cols[r, k]
                o[O_JAC_ROT + 5 * r + c] = rcols[r, k]
            o[O_JAC + 5 * r + 3] -= cols[r, 5]
            o[O_JAC_ROT + 5 * r + 3] -= rcols[r, 5]
        sx, sy, sz = tx - hx, ty - hy, tz - hz
        n = math.sqrt(sx * sx + sy * sy + sz * sz)
        sx, sy, sz = sx / n, sy / n, sz / n
        o[O_SOLE], o[O_SOLE + 1], o[O_SOLE + 2] = sx, sy, sz
        fj = foot_jnt[leg]
        f0, f1, f2 = xaxis[fj, 0], xaxis[fj, 1], xaxis[fj, 2]
        o[O_TURN], o[O_TURN + 1], o[O_TURN + 2] = f1 * sz - f2 * sy, f2 * sx - f0 * sz, f0 * sy - f1 * sx
        o[O_GRAVITY], o[O_GRAVITY + 1], o[O_GRAVITY + 2] = g7[0], g7[1], g7[2]
        o[O_GRAVITY + 3], o[O_GRAVITY + 4] = g7[3] - g7[5], g7[6]
        for i in range(3):
            hj = hip_jnt[leg, i]
            o[O_HIP_AXES + 3 * i], o[O_HIP_AXES + 3 * i + 1], o[O_HIP_AXES + 3 * i + 2] = \
                xaxis[hj, 0], xaxis[hj, 1], xaxis[hj, 2]


# -- the estimator (``robot_host/cassie_estimator.py``'s ``CassieEstimator.update``) ------------------
# state: velocity (world, 3), has-velocity flag, last stamp (NaN before the first update), ground gradient (2),
# the previous update's stance leg + 1 (0: none yet)
ES_VEL, ES_HAS_VEL, ES_LAST_STAMP, ES_SLOPE, ES_PREV_STANCE, ES_SIZE = 0, 3, 4, 5, 7, 8
# params: velocity and slope time constants, slope load, max slope, foot radius, shin spring, gravity,
# the gain of the feet's height difference at a support switch
EP_TAU_V, EP_TAU_S, EP_SLOPE_LOAD, EP_MAX_SLOPE, EP_FOOT_RADIUS, EP_SHIN_K, EP_GRAVITY, EP_K_SWITCH, EP_SIZE = range(9)
# the estimate (heading frame unless said)
(E_ROT, E_ROLL, E_PITCH, E_YAW, E_YAW_RATE, E_PELVIS, E_COM, E_VEL, E_QZ, E_QZ_RATE, E_FEET, E_LOADS,
 E_SLOPE, E_SIZE) = (0, 9, 10, 11, 12, 13, 16, 19, 22, 23, 24, 30, 32, 34)
BOTH = 2


@_jit
def _heading(c, s, v0, v1, v2, out, i):
    out[i], out[i + 1], out[i + 2] = c * v0 + s * v1, -s * v0 + c * v1, v2


@_jit
def _slope_step(es, ep, dx, dy, dz, k):
    """One normalised-LMS step of the ground gradient ``es[ES_SLOPE:]`` on a rise (dx, dy, dz) along the
    ground, world axes: g += k (dz / |d_xy| - g . u) u, u = d_xy / |d_xy|, |g| at most the max slope
    (``CassieEstimator._slope_step``)."""
    run = math.hypot(dx, dy)
    ux, uy = dx / run, dy / run
    gx, gy = es[ES_SLOPE], es[ES_SLOPE + 1]
    err = dz / run - (gx * ux + gy * uy)
    gx, gy = gx + k * err * ux, gy + k * err * uy
    norm = math.hypot(gx, gy)
    if norm > ep[EP_MAX_SLOPE]:
        gx, gy = gx * ep[EP_MAX_SLOPE] / norm, gy * ep[EP_MAX_SLOPE] / norm
    es[ES_SLOPE], es[ES_SLOPE + 1] = gx, gy


@_jit
def estimate(stamp, quat, gyro, accel, jp, jv, stance, es, ep, qpos, qadr, chain_idx, parent, body_pos,
             body_quat, body_ipos, body_mass, jnt_adr, jnt_num, jnt_type, jnt_qadr, jnt_pos, jnt_axis, qpos0,
             carried, chain_jnt, site_body, site_pos, foot_jnt, hip_jnt, xpos, xquat, xmat, xipos, xanchor,
             xaxis, out, com, e):
    """One estimator update (the module's ``E_*`` layout into ``e``, the legs into ``out``, the CoM
    relative to the pelvis into ``com``); ``quat`` already of unit length; ``stance`` 0, 1 or
    ``BOTH``; ``es`` the estimator state, updated in place."""
    w, x, y, z = quat[0], quat[1], quat[2], quat[3]
    r = e[E_ROT:E_ROT + 9]
    r[0], r[1], r[2] = 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)
    r[3], r[4], r[5] = 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)
    r[6], r[7], r[8] = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
    e[E_ROLL] = math.atan2(r[7], r[8])
    e[E_PITCH] = -math.asin(min(1.0, max(-1.0, r[6])))
    yaw = math.atan2(r[3], r[0])
    e[E_YAW] = yaw
    g = ep[EP_GRAVITY]
    grav = np.empty(3)
    grav[0], grav[1], grav[2] = r[6] * -g, r[7] * -g, r[8] * -g
    vel7 = np.empty((2, N_CHAIN))
    for leg in range(2):
        for k in range(N_CHAIN):
            qpos[qadr[leg, k]] = jp[chain_idx[leg, k]]
            vel7[leg, k] = jv[chain_idx[leg, k]]
    legs(qpos, vel7, grav, parent, body_pos, body_quat, body_ipos, body_mass, jnt_adr, jnt_num, jnt_type,
         jnt_qadr, jnt_pos, jnt_axis, qpos0, carried, chain_jnt, site_body, site_pos, foot_jnt, hip_jnt,
         xpos, xquat, xmat, xipos, xanchor, xaxis, out, com)
    if stance == BOTH:
        p0 = (out[0, O_FOOT] + out[1, O_FOOT]) / 2.0
        p1 = (out[0, O_FOOT + 1] + out[1, O_FOOT + 1]) / 2.0
        p2 = (out[0, O_FOOT + 2] + out[1, O_FOOT + 2]) / 2.0
        d0 = (out[0, O_FOOT_VEL] + out[1, O_FOOT_VEL]) / 2.0
        d1 = (out[0, O_FOOT_VEL + 1] + out[1, O_FOOT_VEL + 1]) / 2.0
        d2 = (out[0, O_FOOT_VEL + 2] + out[1, O_FOOT_VEL + 2]) / 2.0
    else:
        p0, p1, p2 = out[stance, O_FOOT], out[stance, O_FOOT + 1], out[stance, O_FOOT + 2]
        d0, d1, d2 = out[stance, O_FOOT_VEL], out[stance, O_FOOT_VEL + 1], out[stance, O_FOOT_VEL + 2]
    rw = _rot(r, p0, p1, p2)
    rw0, rw1, rw2 = -rw[0], -rw[1], -rw[2]
    w0, w1, w2 = gyro[0], gyro[1], gyro[2]
    vk = _rot(r, w1 * p2 - w2 * p1 + d0, w2 * p0 - w0 * p2 + d1, w0 * p1 - w1 * p0 + d2)
    vk0, vk1, vk2 = -vk[0], -vk[1], -vk[2]
    last = es[ES_LAST_STAMP]
    dt = 0.0 if math.isnan(last) else stamp - last
    es[ES_LAST_STAMP] = stamp
    if es[ES_HAS_VEL] == 0.0 or dt <= 0.0:
        es[ES_VEL], es[ES_VEL + 1], es[ES_VEL + 2] = vk0, vk1, vk2
        es[ES_HAS_VEL] = 1.0
    else:
        a = _rot(r, accel[0], accel[1], accel[2])
        q0 = es[ES_VEL] + a[0] * dt
        q1 = es[ES_VEL + 1] + a[1] * dt
        q2 = es[ES_VEL + 2] + (a[2] - g) * dt
        k = min(1.0, dt / ep[EP_TAU_V])
        es[ES_VEL], es[ES_VEL + 1], es[ES_VEL + 2] = q0 + k * (vk0 - q0), q1 + k * (vk1 - q1), q2 + k * (vk2 - q2)
    for leg in range(2):
        e[E_LOADS + leg] = -ep[EP_SHIN_K] * jp[10 + 3 * leg]
    if stance != BOTH and e[E_LOADS + stance] >= ep[EP_SLOPE_LOAD] and dt > 0.0:
        sw = _rot(r, out[stance, O_SOLE], out[stance, O_SOLE + 1], out[stance, O_SOLE + 2])
        run = math.hypot(sw[0], sw[1])
        if run >= 0.5:
            _slope_step(es, ep, sw[0], sw[1], sw[2], min(1.0, dt / ep[EP_TAU_S]))
    prev = es[ES_PREV_STANCE] - 1.0
    if stance != BOTH and prev >= 0.0 and prev != stance and prev != BOTH:
        # a support switch: both feet down, their height difference along the line between them
        fn = _rot(r, out[stance, O_FOOT], out[stance, O_FOOT + 1], out[stance, O_FOOT + 2])
        fo = _rot(r, out[1 - stance, O_FOOT], out[1 - stance, O_FOOT + 1], out[1 - stance, O_FOOT + 2])
        dx, dy, dz = fn[0] - fo[0], fn[1] - fo[1], fn[2] - fo[2]
        if math.hypot(dx, dy) >= 0.1:
            _slope_step(es, ep, dx, dy, dz, ep[EP_K_SWITCH])
    es[ES_PREV_STANCE] = stance + 1.0
    c, s = math.cos(yaw), math.sin(yaw)
    for leg in range(2):
        f = _rot(r, out[leg, O_FOOT], out[leg, O_FOOT + 1], out[leg, O_FOOT + 2])
        _heading(c, s, f[0], f[1], f[2], e, E_FEET + 3 * leg)
    _heading(c, s, es[ES_VEL], es[ES_VEL + 1], es[ES_VEL + 2], e, E_VEL)
    _heading(c, s, rw0, rw1, rw2, e, E_PELVIS)
    cw = _rot(r, com[0], com[1], com[2])
    _heading(c, s, cw[0], cw[1], cw[2], e, E_COM)
    e[E_YAW_RATE] = r[6] * w0 + r[7] * w1 + r[8] * w2
    e[E_QZ] = rw2 + ep[EP_FOOT_RADIUS]
    e[E_QZ_RATE] = e[E_VEL + 2]
    e[E_SLOPE] = c * es[ES_SLOPE] + s * es[ES_SLOPE + 1]
    e[E_SLOPE + 1] = -s * es[ES_SLOPE] + c * es[ES_SLOPE + 1]


# -- the walking torques (``robot_host/cassie_controller.py``: ``_observe_lip_velocity``,
# ``_stance_torques``, ``_swing_torques`` with ``gait.GaitController._swing_curve`` / ``_hlip_steps``
# and ``hlip.HlipStepper``); the phase clock, the command side and the touchdown records stay Python
# controller state (kernel-owned: CS_Z_INT .. CS_STEP_U; written by the Python side every tick or at a switch: the rest)
(CS_Z_INT, CS_LIP_VEL, CS_HAS_LIP, CS_SWING_PREV, CS_HAS_PREV, CS_YAW_HOLD, CS_HAS_HOLD, CS_STEP_U,
 CS_SWING_START, CS_VEL_BIAS, CS_VX, CS_VY, CS_Z_TARGET, CS_Z_RATE, CS_YAW_RATE, CS_YAW_TARGET,
 CS_TURN_GAIN, CS_SIZE) = (0, 1, 3, 4, 7, 8, 9, 10, 12, 14, 16, 17, 18, 19, 20, 21, 22, 23)
# the six targets lie in a row: the controller writes them with one slice assignment per tick
assert (CS_VX, CS_VY, CS_Z_TARGET, CS_Z_RATE, CS_YAW_RATE, CS_YAW_TARGET) == tuple(range(CS_VX, CS_VX + 6))
# controller constants (``CassieControllerConfig`` and the robot's mass)
CONTROLLER_PARAMS = (
    "mass_kg", "gravity", "control_period_s", "step_time_s", "step_width_m", "min_step_width_m",
    "narrow_step_m", "max_step_m", "swing_height_m", "landing_depth_m", "swing_land_phase",
    "plan_freeze_phase", "velocity_observer_time_constant_s", "lateral_step_gain", "yaw_error_limit_rad",
    "height_kp", "height_kd", "height_ki", "torso_kp", "torso_kd", "torso_pitch_rad", "yaw_kp", "yaw_kd",
    "yaw_load_min_n_m", "yaw_load_full_n_m", "swing_kp", "swing_kd", "swing_yaw_kp", "swing_yaw_kd",
    "foot_kp", "foot_kd")
(CP_MASS, CP_G, CP_DT, CP_T, CP_WIDTH, CP_MIN_WIDTH, CP_NARROW, CP_MAX_STEP, CP_SWING_H, CP_LAND_DEPTH,
 CP_LAND_PHASE, CP_FREEZE, CP_TAU_OBS, CP_LAT_GAIN, CP_YAW_ERR, CP_HKP, CP_HKD, CP_HKI, CP_TKP, CP_TKD,
 CP_TPITCH, CP_YKP, CP_YKD, CP_YLOAD_MIN, CP_YLOAD_FULL, CP_SKP, CP_SKD, CP_SYKP, CP_SYKD, CP_FKP,
 CP_FKD) = range(31)
CP_SIZE = 31
LIP_GRAVITY = 9.81   # hlip.GRAVITY_MPS2


def controller_params(config, mass_kg: float, gravity: float) -> np.ndarray:
    """``CONTROLLER_PARAMS`` of a ``CassieControllerConfig``."""
    values = {"mass_kg": mass_kg, "gravity": gravity}
    return np.array([values[n] if n in values else float(getattr(config, n)) for n in CONTROLLER_PARAMS])


@_jit
def _clamp(value, bound):
    return bound if value > bound else (-bound if value < -bound else value)


@_jit
def _smooth(s):
    s = 0.0 if s < 0.0 else (1.0 if s > 1.0 else s)
    return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)


@_jit
def _remainder(x, y):
    """IEEE remainder of x / y (``math.remainder``): x - n y, n the integer nearest x / y, ties to even."""
    q = x / y
    n = math.floor(q + 0.5)
    if n - q == 0.5 and n % 2.0 != 0.0:
        n -= 1.0
    return x - n * y


@_jit
def _orbit(u_a, u_b, lam, t):
    c, s = math.cosh(lam * t), math.sinh(lam * t)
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
def _hlip(lam, t_step, x, v, t_left, u_a, u_b):
    c1, c3 = _orbit(1.0, 0.0, lam, t_step)
    c2, c4 = _orbit(0.0, 1.0, lam, t_step)
    k2 = 1.0 / (math.tanh(lam * t_step) * lam)
    ch, sh = math.cosh(lam * t_left), math.sinh(lam * t_left)
    x_pre = x * ch + v * sh / lam
    v_pre = x * lam * sh + v * ch
    return u_a + (x_pre - c1 * u_a - c2 * u_b) + k2 * (v_pre - c3 * u_a - c4 * u_b)


@_jit
def _to_pelvis(r, c, s, h0, h1, h2):
    """rot' R(yaw) h: a heading-frame vector in the pelvis frame."""
    w0, w1, w2 = c * h0 - s * h1, s * h0 + c * h1, h2
    return (r[0] * w0 + r[3] * w1 + r[6] * w2, r[1] * w0 + r[4] * w1 + r[7] * w2,
            r[2] * w0 + r[5] * w1 + r[8] * w2)


@_jit
def _foot_flat(e, out, jv, leg, kp, kd, tau):
    r = e[E_ROT:E_ROT + 9]
    yaw = e[E_YAW]
    c, s = math.cos(yaw), math.sin(yaw)
    d = _rot(r, out[leg, O_SOLE], out[leg, O_SOLE + 1], out[leg, O_SOLE + 2])
    d0, d1 = c * d[0] + s * d[1], -s * d[0] + c * d[1]
    sz = d[2] - (e[E_SLOPE] * d0 + e[E_SLOPE + 1] * d1)
    gain = r[6] * out[leg, O_TURN] + r[7] * out[leg, O_TURN + 1] + r[8] * out[leg, O_TURN + 2]
    if abs(gain) < 0.2:
        return
    tau[5 * leg + 4] += kp * (-sz / gain) - kd * jv[10 + 3 * leg + 2]


@_jit
def walk_torques(e, out, gyro, jp, jv, stance, t_in_step, dt, cs, cp, tau):
    """The joint-side torques of one walking tick into ``tau`` (10, zeroed here), before the motor
    limits: the LIP velocity observer, the stance leg's and the swing leg's torques (``e``, ``out``
    the tick's estimate and legs, ``gyro`` the IMU's rates, ``jp``/``jv`` the reading's joints)."""
    tau[:] = 0.0
    r = e[E_ROT:E_ROT + 9]
    yaw = e[E_YAW]
    c, s = math.cos(yaw), math.sin(yaw)
    cx = e[E_PELVIS] + e[E_COM]
    cy = e[E_PELVIS + 1] + e[E_COM + 1]
    cz = e[E_PELVIS + 2] + e[E_COM + 2]
    # LIP velocity observer
    if cs[CS_HAS_LIP] == 0.0:
        cs[CS_LIP_VEL], cs[CS_LIP_VEL + 1] = e[E_VEL], e[E_VEL + 1]
        cs[CS_HAS_LIP] = 1.0
    lam2 = cp[CP_G] / max(cz, 0.3)
    cs[CS_LIP_VEL] += lam2 * cx * dt
    cs[CS_LIP_VEL + 1] += lam2 * cy * dt
    k = min(1.0, dt / cp[CP_TAU_OBS])
    cs[CS_LIP_VEL] += k * (e[E_VEL] - cs[CS_LIP_VEL])
    cs[CS_LIP_VEL + 1] += k * (e[E_VEL + 1] - cs[CS_LIP_VEL + 1])
    # stance leg: the ground force through the CoM, the heading servo, the pelvis levelling, the foot
    err = cs[CS_Z_TARGET] - e[E_QZ]
    cs[CS_Z_INT] = _clamp(cs[CS_Z_INT] + err * dt, 0.05)
    fz = (cp[CP_MASS] * cp[CP_G] + cp[CP_HKP] * err + cp[CP_HKI] * cs[CS_Z_INT]
          + cp[CP_HKD] * (cs[CS_Z_RATE] - e[E_QZ_RATE]))
    fz = max(fz, 0.0)
    zc = max(cz, 0.3)
    f = _to_pelvis(r, c, s, fz * cx / zc, fz * cy / zc, fz)
    o = 5 * stance
    ls = out[stance]
    for m in range(5):
        tau[o + m] = -(ls[O_JAC + m] * f[0] + ls[O_JAC + 5 + m] * f[1] + ls[O_JAC + 10 + m] * f[2])
    yerr = _remainder(yaw - cs[CS_YAW_TARGET], 2.0 * math.pi)
    moment = -(cp[CP_YKP] * yerr + cp[CP_YKD] * (e[E_YAW_RATE] - cs[CS_YAW_RATE]))
    servo = -moment / ls[O_HIP_AXES + 5]
    yaw_t = servo
    if cs[CS_HAS_HOLD] != 0.0:
        span = cp[CP_YLOAD_FULL] - cp[CP_YLOAD_MIN]
        w = min(1.0, max(0.0, (e[E_LOADS + stance] - cp[CP_YLOAD_MIN]) / span))
        if w < 1.0:
            j = o + 1
            hold = cp[CP_SYKP] * (cs[CS_YAW_HOLD] - jp[j]) - cp[CP_SYKD] * jv[j]
            yaw_t = w * servo + (1.0 - w) * hold
    tau[o + 1] += yaw_t
    gyro0, gyro1 = gyro[0], gyro[1]
    m_roll = -(cp[CP_TKP] * e[E_ROLL] + cp[CP_TKD] * gyro0)
    m_pitch = -(cp[CP_TKP] * (e[E_PITCH] - cp[CP_TPITCH]) + cp[CP_TKD] * gyro1)
    # axes rows: roll (x, y), pitch (x, y); solve [[ar0, ap0], [ar1, ap1]] t = -moment
    ar0, ar1 = ls[O_HIP_AXES], ls[O_HIP_AXES + 1]
    ap0, ap1 = ls[O_HIP_AXES + 6], ls[O_HIP_AXES + 7]
    b0, b1 = -m_roll, -m_pitch
    det = ar0 * ap1 - ap0 * ar1
    tau[o] += (b0 * ap1 - ap0 * b1) / det
    tau[o + 2] += (ar0 * b1 - b0 * ar1) / det
    _foot_flat(e, out, jv, stance, 0.3 * cp[CP_FKP], cp[CP_FKD], tau)
    # swing leg: the H-LIP step, the swing curve pulled in task space, the foot's heading
    leg = 1 - stance
    period = cp[CP_T]
    sph = t_in_step / period
    if sph < cp[CP_FREEZE]:
        t_left = period - t_in_step
        lam = math.sqrt(LIP_GRAVITY / max(cz, 0.3))
        vx, vy = cs[CS_LIP_VEL], cs[CS_LIP_VEL + 1]
        u = (cs[CS_VX] + cs[CS_VEL_BIAS]) * period
        ux = _hlip(lam, period, cx, vx, t_left, u, u)
        sign = 1.0 if leg == 0 else -1.0
        v_lat = cs[CS_VY] + (cs[CS_VEL_BIAS + 1] + cs[CS_TURN_GAIN] * cs[CS_YAW_RATE])
        width = max(cp[CP_WIDTH], abs(v_lat) * period + cp[CP_NARROW])
        ua, ub = v_lat * period + sign * width, v_lat * period - sign * width
        uy = _hlip(lam, period, cy, vy, t_left, ua, ub)
        if cp[CP_LAT_GAIN] != 1.0:
            uy = ua + cp[CP_LAT_GAIN] * (uy - ua)
        ux = min(max(ux, -cp[CP_MAX_STEP]), cp[CP_MAX_STEP])
        if sign > 0:
            uy = min(max(uy, cp[CP_MIN_WIDTH]), cp[CP_MAX_STEP])
        else:
            uy = max(min(uy, -cp[CP_MIN_WIDTH]), -cp[CP_MAX_STEP])
        cs[CS_STEP_U], cs[CS_STEP_U + 1] = ux, uy
    blend = _smooth(sph / cp[CP_LAND_PHASE])
    x0, y0 = cs[CS_SWING_START], cs[CS_SWING_START + 1]
    fx = x0 + (cs[CS_STEP_U] - x0) * blend
    fy = y0 + (cs[CS_STEP_U + 1] - y0) * blend
    s_c = min(sph, 1.0)
    lift = cp[CP_SWING_H] * 16.0 * s_c * s_c * (1 - s_c) * (1 - s_c)
    lift -= cp[CP_LAND_DEPTH] * s_c * s_c * s_c
    sf = E_FEET + 3 * stance
    gx, gy = e[E_SLOPE], e[E_SLOPE + 1]
    tgt = _to_pelvis(r, c, s, e[sf] + fx, e[sf + 1] + fy, e[sf + 2] + gx * fx + gy * fy + lift)
    if cs[CS_HAS_PREV] != 0.0:
        vt0 = (tgt[0] - cs[CS_SWING_PREV]) / cp[CP_DT]
        vt1 = (tgt[1] - cs[CS_SWING_PREV + 1]) / cp[CP_DT]
        vt2 = (tgt[2] - cs[CS_SWING_PREV + 2]) / cp[CP_DT]
    else:
        vt0 = vt1 = vt2 = 0.0
    cs[CS_SWING_PREV], cs[CS_SWING_PREV + 1], cs[CS_SWING_PREV + 2] = tgt[0], tgt[1], tgt[2]
    cs[CS_HAS_PREV] = 1.0
    lw = out[leg]
    o = 5 * leg
    # the damping's foot velocity: the stiff-spring Jacobian times the leg's motor rates
    mv0 = mv1 = mv2 = 0.0
    for m in range(5):
        mv0 += lw[O_JAC + m] * jv[o + m]
        mv1 += lw[O_JAC + 5 + m] * jv[o + m]
        mv2 += lw[O_JAC + 10 + m] * jv[o + m]
    f0 = cp[CP_SKP] * (tgt[0] - lw[O_FOOT]) + cp[CP_SKD] * (vt0 - mv0)
    f1 = cp[CP_SKP] * (tgt[1] - lw[O_FOOT + 1]) + cp[CP_SKD] * (vt1 - mv1)
    f2 = cp[CP_SKP] * (tgt[2] - lw[O_FOOT + 2]) + cp[CP_SKD] * (vt2 - mv2)
    for m in range(4):
        tau[o + m] += (lw[O_JAC + m] * f0 + lw[O_JAC + 5 + m] * f1 + lw[O_JAC + 10 + m] * f2
                       + lw[O_GRAVITY + m])
    off = _clamp(_remainder(cs[CS_YAW_TARGET] - yaw, 2.0 * math.pi), cp[CP_YAW_ERR])
    yaw_joint = (off + 0.5 * cs[CS_YAW_RATE] * period * _smooth(sph)) / lw[O_HIP_AXES + 5]
    tau[o + 1] = (cp[CP_SYKP] * (yaw_joint - jp[o + 1]) - cp[CP_SYKD] * jv[o + 1] + lw[O_GRAVITY + 1])
    tau[o + 4] += lw[O_GRAVITY + 4]
    _foot_flat(e, out, jv, leg, cp[CP_FKP], cp[CP_FKD], tau)
