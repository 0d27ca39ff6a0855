"""One characterization trial: the closed loop at a fixed command, on flat or sloped ground.

A trial is feasible when the robot walks ``duration_s`` without falling (paper §III-C: 30 s).
After a settling time ``settle_s`` the trial measures the tracked velocity (heading frame) and
walking height, and, when ``collect`` is set, fit samples from ground truth:

- touchdowns: at each touchdown, the gait parameter p = [vx, vy, q_z] at the end of the step that
  just ended (pelvis velocity in the heading frame and walking height) and the new stance foot's
  contact point relative to the pelvis, heading frame (for the foot-placement fit, eq. 5-6);
- stance samples: pelvis position and the stance foot contact point every ``sample_every_s``
  (for the vSLIP leg-force fit, eq. 3).

The reduced-order "CoM" point is the pelvis origin, whose height is the walking height q_z that
the commands, the feasible set and the ceiling constraint speak of.

``TrialSpec.robot`` picks the simulated robot (``robot_host.robots.ROBOTS``: the knee biped or
Cassie). A foot's contact point is, on the biped, the sphere foot's centre less its radius; on
Cassie the middle of the foot capsule (between its toe and heel ends) less the capsule's radius.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

TRIAL_CODE_VERSION = 1  # bump when the trial procedure changes: cached outcomes become stale
# The closed loop itself, per robot: a cached outcome is valid only for the code that produced it.
CLOSED_LOOP_SOURCES = tuple(f"robot_host/{name}" for name in (
    "biped_model.py", "biped_constants.py", "backend.py", "estimator.py", "hlip.py", "controller.py",
    "controller_config.py", "leg_kinematics.py", "closed_loop.py", "sim.py", "monitors.py",
    "compiled/kernels.py")) + ("simworld/worlds.py", "simworld/scenario.py")
CASSIE_CLOSED_LOOP_SOURCES = tuple(f"robot_host/{name}" for name in (
    "cassie_model.py", "cassie_constants.py", "cassie_backend.py", "cassie_kinematics.py", "cassie_estimator.py",
    "cassie_controller.py", "gait.py", "hlip.py", "closed_loop.py", "sim.py", "monitors.py",
    "compiled/cassie_kernels.py", "compiled/kernels.py")) + (
    "simworld/worlds.py", "simworld/scenario.py")
ROBOT_SOURCES = {"biped": CLOSED_LOOP_SOURCES, "cassie": CASSIE_CLOSED_LOOP_SOURCES}


@lru_cache(maxsize=4)
def closed_loop_fingerprint(robot: str = "biped") -> str:
    """Hash of the sources that define ``robot``'s simulated closed loop (each named by its file
    name, so a file moved between packages keeps the fingerprint)."""
    if robot not in ROBOT_SOURCES:
        raise ValueError(f"no closed loop for robot {robot!r} (known: {', '.join(ROBOT_SOURCES)})")
    root = Path(__file__).resolve().parents[2]
    digest = hashlib.sha1()
    for rel in ROBOT_SOURCES[robot]:
        path = root / rel
        digest.update(path.name.encode())
        digest.update(path.read_bytes() if path.exists() else b"<missing>")
    return digest.hexdigest()[:12]


@dataclass(frozen=True)
class TrialSpec:
    slope_deg: float
    vx_mps: float
    vy_mps: float
    q_z_m: float
    yaw_rate_radps: float = 0.0
    duration_s: float = 30.0
    collect: bool = False  # gather fit samples
    settle_s: float = 4.0
    sample_every_s: float = 0.005
    max_stance_samples: int = 1500
    robot: str = "biped"  # robot_host.robots.ROBOTS

    def key(self) -> str:
        fields = asdict(self)
        if self.robot == "biped":  # the biped's keys from before the field existed stay valid
            del fields["robot"]
        text = json.dumps({**fields, "v": TRIAL_CODE_VERSION, "loop": closed_loop_fingerprint(self.robot)},
                          sort_keys=True)
        return hashlib.sha1(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class TrialResult:
    spec: TrialSpec
    fell: bool
    fall_time_s: float | None
    mean_vx_mps: float
    mean_vy_mps: float
    mean_height_m: float
    steps: int
    touchdowns: list  # [[vx, vy, q_z, dx, dy, dz, leg], ...] heading frame, foot - pelvis
    stance: list  # [[t, px, py, pz, fx, fy, fz, leg], ...] world frame

    def to_json(self) -> dict:
        d = asdict(self)
        d["spec"] = asdict(self.spec)
        return d

    @staticmethod
    def from_json(raw: dict) -> "TrialResult":
        return TrialResult(**{**raw, "spec": TrialSpec(**raw["spec"])})


def _contact_points(sim):
    """(pelvis body id, ``contact(leg)`` -> the leg's foot contact point, world frame)."""
    model, data = sim.model, sim.data
    if sim.robot == "biped":
        from robot_host import biped_constants as bc

        feet = [model.site(name).id for name in bc.FOOT_SITES]
        radius = sim.geometry.foot_radius_m

        def contact(leg: int) -> np.ndarray:
            p = data.site_xpos[feet[leg]].copy()
            p[2] -= radius
            return p

        return model.body(bc.PELVIS_BODY).id, contact
    from robot_host import cassie_constants as cc

    toes = [model.site(n).id for n in cc.TOE_SITES]
    heels = [model.site(n).id for n in cc.HEEL_SITES]
    radii = [float(model.geom(n).size[0]) for n in cc.FOOT_GEOMS]

    def contact(leg: int) -> np.ndarray:
        p = 0.5 * (data.site_xpos[toes[leg]] + data.site_xpos[heels[leg]])
        p[2] -= radii[leg]
        return p

    return model.body(cc.PELVIS_BODY).id, contact


def slope_scenario(slope_deg: float):
    """An unbounded plane tilted about y by ``slope_deg`` (+: uphill toward +x), start at x = 0."""
    from simworld import worlds

    if abs(slope_deg) < 1e-9:
        return worlds.flat_scenario("characterization_flat")
    rise = math.tan(math.radians(slope_deg))
    return worlds.parse_scenario({
        "name": f"characterization_slope_{slope_deg:+.0f}",
        "ground": {"kind": "profile", "profile_m": [[-60.0, -60.0 * rise], [60.0, 60.0 * rise]]},
        "start": {"x_m": 0.0, "y_m": 0.0, "yaw_deg": 0.0},
        "goal": {"x_m": 10.0, "y_m": 0.0},
        "route_m": [[0.0, 0.0], [10.0, 0.0]],
        "time_limit_s": 60.0,
        "map": {"x_range_m": [-30.0, 30.0], "y_range_m": [-30.0, 30.0]},
    }, source="<characterization>")


def run_trial(spec: TrialSpec) -> TrialResult:
    from messages import WalkCommand
    from robot_host.sim import ClosedLoopSim

    sim = ClosedLoopSim(slope_scenario(spec.slope_deg), robot=spec.robot)
    sim.set_command(WalkCommand(spec.vx_mps, spec.vy_mps, spec.q_z_m, spec.yaw_rate_radps))
    model, data = sim.model, sim.data
    pelvis, contact = _contact_points(sim)
    dt = model.opt.timestep
    every = max(1, int(round(spec.sample_every_s / dt)))
    n_total = int(round(spec.duration_s / dt))
    settle = int(round(spec.settle_s / dt))
    touchdowns: list = []
    stance: list = []
    seen = sim.controller.steps_taken   # one touchdown record per step
    prev_p = data.xpos[pelvis].copy()
    acc = np.zeros(4)  # sums of vx dt, vy dt, height dt, dt (heading frame, after settling)
    done = 0
    while done < n_total and not sim.monitor.fallen:
        if done < settle:
            chunk = min(200, settle - done)
        else:
            chunk = min(every if spec.collect else 200, n_total - done)
        sim.step(chunk)
        done += chunk
        p = data.xpos[pelvis].copy()
        if done <= settle:
            prev_p = p
            seen = sim.controller.steps_taken
            continue
        span = chunk * dt
        vel = (p - prev_p) / span
        prev_p = p
        xmat = data.xmat[pelvis]
        yaw = math.atan2(xmat[3], xmat[0])
        c, s = math.cos(yaw), math.sin(yaw)
        height = float(p[2]) - sim._ground_height(float(p[0]), float(p[1]))
        v_head = (c * vel[0] + s * vel[1], -s * vel[0] + c * vel[1])
        acc += (v_head[0] * span, v_head[1] * span, height * span, span)
        if not spec.collect:
            continue
        leg = sim.controller.stance_leg
        foot = contact(leg)
        if len(stance) < spec.max_stance_samples:
            stance.append([float(data.time), *map(float, p), *map(float, foot), leg])
        if sim.controller.steps_taken > seen:
            seen = sim.controller.steps_taken
            d = foot - p
            touchdowns.append([float(v_head[0]), float(v_head[1]), height,
                               float(c * d[0] + s * d[1]), float(-s * d[0] + c * d[1]), float(d[2]), leg])
    mon = sim.monitor
    n = max(acc[3], 1e-9)
    return TrialResult(spec=spec, fell=mon.fallen, fall_time_s=mon.fall_time_s,
                       mean_vx_mps=float(acc[0] / n), mean_vy_mps=float(acc[1] / n),
                       mean_height_m=float(acc[2] / n), steps=sim.controller.steps_taken,
                       touchdowns=touchdowns, stance=stance)
