"""Cassie's leg kinematics from its own encoders, in the pelvis frame (docs/cassie.md).

A private copy of the Cassie model (``cassie_model.build_cassie_spec``, never stepped) is posed
from the sensors only: the pelvis at the origin with identity orientation, each leg's hip roll,
hip yaw, hip pitch and knee from the motor encoders, shin, tarsus and foot from the joint
encoders. MuJoCo's forward kinematics of that pose gives each foot's contact point (the middle
of the toe-heel capsule axis) relative to the pelvis with the measured spring deflection included,
and its Jacobians.

The controller commands the four leg motors through a *stiff-spring* Jacobian: the shin spring
is held at its measured deflection and the achilles four-bar keeps the tarsus at
q_tarsus = c - q_knee (measured on the model: d q_tarsus / d q_knee = -0.99 over the knee range
-1.0..-1.8 rad), so the knee motor's column is J_knee - J_tarsus. A force F on the foot (pelvis
frame) then needs the motor-joint torques tau = J_m' F, and the gravity torques of the leg map the
same way (G_m = T' G, T the motor-to-joint velocity map).

| symbol | meaning | unit |
|---|---|---|
| p | foot contact point relative to the pelvis origin, pelvis frame | m |
| J | d p / d q over (hip roll, hip yaw, hip pitch, knee, shin, tarsus, foot) | m/rad |
| J_m | 3 x 5 stiff-spring Jacobian over the motors (hip roll, hip yaw, hip pitch, knee, foot) | m/rad |
| s | unit heel-to-toe vector of the sole, pelvis frame | - |

This MuJoCo path is the reference; ``robot_host/compiled/cassie_kernels.py`` computes the same
quantities from the model's arrays in one numba call and runs by default (``implementation``
"compiled" or "python", default from $HCNAV_2KHZ, as for the biped's 2 kHz path, docs/compiled_2khz.md).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import mujoco
import numpy as np

from robot_host import cassie_constants as cc
from robot_host import cassie_model as cm
from robot_host.compiled import CompiledPathUnavailable, resolve_implementation

FOOT_RADIUS_M = 0.02           # the foot capsule's radius: the contact point is this above the ground
N_ENCODERS = 6                 # shin, tarsus, foot per leg
N_READING_JOINTS = cc.NU + N_ENCODERS   # joint_pos_rad: 10 motors, then the 6 joint encoders
ENCODER_OFFSET = cc.NU
# chain kinds whose Jacobian columns the controller uses, in this order
CHAIN_KINDS = ("hip_roll", "hip_yaw", "hip_pitch", "knee", "shin", "tarsus")


@dataclass(frozen=True, slots=True)
class LegState:
    """One leg's kinematics at one tick (pelvis frame)."""

    foot_m: np.ndarray          # (3,) contact point
    foot_vel_mps: np.ndarray    # (3,) its velocity relative to the pelvis (measured joint rates)
    jac_motor: np.ndarray       # (3, 5) stiff-spring Jacobian over roll, yaw, pitch, knee, foot
    jac_rot_motor: np.ndarray   # (3, 5) the foot's angular velocity over the same motors
    sole_dir: np.ndarray        # (3,) unit heel-to-toe vector
    sole_turn: np.ndarray       # (3,) d sole_dir / d q_foot (foot joint axis x sole_dir)
    gravity_motor_nm: np.ndarray  # (5,) joint-side torques holding the leg against gravity
    hip_axes: np.ndarray        # (3, 3) hip roll, yaw and pitch joint axes (rows), pelvis frame
    com_m: np.ndarray           # (3,) the whole robot's centre of mass (same in both legs' states)


def reading_leg_angles(joint_pos: np.ndarray, side: int) -> tuple[float, ...]:
    """(roll, yaw, pitch, knee, foot motor, shin, tarsus, foot joint) of one leg from a reading's
    ``joint_pos_rad`` (16: the 10 motors in ``cassie_user_in_t`` order, then the 6 encoders)."""
    m = joint_pos[5 * side:5 * side + 5]
    e = joint_pos[ENCODER_OFFSET + 3 * side:ENCODER_OFFSET + 3 * side + 3]
    return (*m.tolist(), *e.tolist())


class CassieKinematics:
    """Leg kinematics of the Cassie model posed from encoder readings; call ``update`` per tick.

    ``implementation``: "compiled" (``robot_host.compiled.cassie_kernels``, the default) or
    "python" (MuJoCo's functions on the posed copy); None reads $HCNAV_2KHZ."""

    def __init__(self, implementation: str | None = None) -> None:
        spec = cm.build_cassie_spec()
        self.model = m = spec.compile()
        self.data = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, self.data, m.key("home").id)
        self.data.qpos[cc.QPOS_PELVIS_POS] = 0.0
        self.data.qpos[cc.QPOS_PELVIS_QUAT] = (1.0, 0.0, 0.0, 0.0)
        self._gravity = np.array(m.opt.gravity)
        self._qadr = [[cc.qpos_index(side, k) for k in (*CHAIN_KINDS, "foot")] for side in cc.LEG_SIDES]
        self._vadr = [[cc.qvel_index(side, k) for k in (*CHAIN_KINDS, "foot")] for side in cc.LEG_SIDES]
        self._foot_body = [m.body(cc.leg_body(side, "foot")).id for side in cc.LEG_SIDES]
        self._toe = [m.site(n).id for n in cc.TOE_SITES]
        self._heel = [m.site(n).id for n in cc.HEEL_SITES]
        self._hip_jnt = [[m.joint(f"{cc.PREFIX}{side}_{k}").id for k in ("hip_roll", "hip_yaw", "hip_pitch")]
                         for side in cc.LEG_SIDES]
        self._foot_jnt = [m.joint(f"{cc.PREFIX}{side}_foot").id for side in cc.LEG_SIDES]
        self._pelvis = m.body(cc.PELVIS_BODY).id
        self._jacp = np.zeros((3, m.nv))
        self._jacr = np.zeros((3, m.nv))
        self.implementation = resolve_implementation(implementation)
        self._kernel = None
        if self.implementation == "compiled":
            self._setup_kernel()

    def _setup_kernel(self) -> None:
        try:
            from robot_host.compiled import cassie_kernels as ck
        except ImportError as exc:
            raise CompiledPathUnavailable(
                f"Cassie's compiled kinematics need robot_host.compiled.cassie_kernels, which failed to load "
                f"({exc}); install numba or run the Python reference with HCNAV_2KHZ=python") from exc
        m = self.model
        chain = [[m.joint(f"{cc.PREFIX}{side}_{k}").id for k in (*CHAIN_KINDS, "foot")] for side in cc.LEG_SIDES]
        t = ck.tree_arrays(m, chain, self._toe, self._heel, self._foot_jnt, self._hip_jnt)
        self._kernel = ck
        # the kernels' tree arguments, in TreeArrays' field order (their signatures follow it)
        self._tree = tuple(getattr(t, f.name) for f in dataclasses.fields(t))
        self._qpos = np.array(self.data.qpos, dtype=np.float64)
        self._qadr_flat = np.array(self._qadr, dtype=np.int64)          # (2, 7)
        self._scratch = (np.zeros((m.nbody, 3)), np.zeros((m.nbody, 4)), np.zeros((m.nbody, 9)),
                         np.zeros((m.nbody, 3)), np.zeros((m.njnt, 3)), np.zeros((m.njnt, 3)))
        self._no_gravity = np.array((math.nan, 0.0, 0.0))
        # joint_pos / joint_vel (16) -> the chain's (roll, yaw, pitch, knee, shin, tarsus, foot joint)
        self._reading_chain = np.array([[5 * s, 5 * s + 1, 5 * s + 2, 5 * s + 3, ENCODER_OFFSET + 3 * s,
                                         ENCODER_OFFSET + 3 * s + 1, ENCODER_OFFSET + 3 * s + 2]
                                        for s in (cc.LEFT, cc.RIGHT)], dtype=np.int64)
        # numba compiles (or loads from its cache) a kernel at its first call: make that call here,
        # not in the first control tick (a bridge's link timed out into damping during it)
        self._update_compiled(np.zeros(N_READING_JOINTS), np.zeros(N_READING_JOINTS), np.array((0.0, 0.0, -9.81)))

    def update(self, joint_pos: np.ndarray, joint_vel: np.ndarray,
               gravity_pelvis_mps2: np.ndarray | None = None) -> tuple[LegState, LegState]:
        """Both legs' kinematics for a reading's joint angles and rates (16 each, see
        ``reading_leg_angles``); ``gravity_pelvis_mps2`` (pelvis frame, e.g. R' [0, 0, -9.81])
        for the gravity torques, None for zero gravity torques."""
        if self._kernel is not None:
            return self._update_compiled(joint_pos, joint_vel, gravity_pelvis_mps2)
        m, d = self.model, self.data
        for side in (cc.LEFT, cc.RIGHT):
            roll, yaw, pitch, knee, _, shin, tarsus, foot = reading_leg_angles(joint_pos, side)
            for adr, q in zip(self._qadr[side], (roll, yaw, pitch, knee, shin, tarsus, foot)):
                d.qpos[adr] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        grav = None
        if gravity_pelvis_mps2 is not None:
            d.qvel[:] = 0.0
            m.opt.gravity[:] = gravity_pelvis_mps2
            mujoco.mj_rne(m, d, 0, d.qfrc_inverse)   # qfrc = M*0 + bias(gravity only)
            grav = d.qfrc_inverse
        out = []
        com = d.subtree_com[self._pelvis].copy()
        for side in (cc.LEFT, cc.RIGHT):
            toe, heel = d.site_xpos[self._toe[side]], d.site_xpos[self._heel[side]]
            p = 0.5 * (toe + heel)
            mujoco.mj_jac(m, d, self._jacp, self._jacr, p, self._foot_body[side])
            cols = self._jacp[:, self._vadr[side]]
            vel7 = np.array(reading_leg_angles(joint_vel, side))[[0, 1, 2, 3, 5, 6, 7]]
            foot_vel = cols @ vel7
            jm = cols[:, (0, 1, 2, 3, 6)]
            jm[:, 3] -= cols[:, 5]
            rcols = self._jacr[:, self._vadr[side]]
            jr = rcols[:, (0, 1, 2, 3, 6)]
            jr[:, 3] -= rcols[:, 5]
            sole = toe - heel
            sole = sole / math.sqrt(float(sole @ sole))
            turn = np.cross(d.xaxis[self._foot_jnt[side]], sole)
            if grav is not None:
                g = grav[self._vadr[side]]
                g_m = np.array((g[0], g[1], g[2], g[3] - g[5], g[6]))
            else:
                g_m = np.zeros(5)
            axes = np.array([d.xaxis[j] for j in self._hip_jnt[side]])
            out.append(LegState(p.copy(), foot_vel, jm, jr, sole, turn, g_m, axes, com))
        return out[0], out[1]

    def _update_compiled(self, joint_pos, joint_vel, gravity_pelvis_mps2) -> tuple[LegState, LegState]:
        jp = np.ascontiguousarray(joint_pos, dtype=np.float64)
        jv = np.ascontiguousarray(joint_vel, dtype=np.float64)
        qpos = self._qpos
        qpos[self._qadr_flat] = jp[self._reading_chain]
        vel7 = jv[self._reading_chain]
        grav = (self._no_gravity if gravity_pelvis_mps2 is None
                else np.ascontiguousarray(gravity_pelvis_mps2, dtype=np.float64))
        out = np.empty((2, self._kernel.O_SIZE))
        com = np.empty(3)
        self._kernel.legs(qpos, vel7, grav, *self._tree, *self._scratch, out, com)
        return self.leg_states(out, com)

    def leg_states(self, out: np.ndarray, com: np.ndarray) -> tuple[LegState, LegState]:
        """The two ``LegState`` of a compiled kernel's output rows (views of ``out``: pass fresh
        arrays per tick)."""
        ck = self._kernel
        states = []
        for leg in (0, 1):
            o = out[leg]
            states.append(LegState(
                o[ck.O_FOOT:ck.O_FOOT + 3], o[ck.O_FOOT_VEL:ck.O_FOOT_VEL + 3],
                o[ck.O_JAC:ck.O_JAC + 15].reshape(3, 5), o[ck.O_JAC_ROT:ck.O_JAC_ROT + 15].reshape(3, 5),
                o[ck.O_SOLE:ck.O_SOLE + 3], o[ck.O_TURN:ck.O_TURN + 3], o[ck.O_GRAVITY:ck.O_GRAVITY + 5],
                o[ck.O_HIP_AXES:ck.O_HIP_AXES + 9].reshape(3, 3), com))
        return states[0], states[1]
