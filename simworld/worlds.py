"""Scenario files: the worlds the biped walks in, and their MuJoCo geometry.

A scenario is a TOML file (format in ``docs/scenario_format.md``) describing flat or sloped ground,
ground obstacles (boxes, walls), overhangs (a slab at a clearance above the ground; with posts it is
the arch of the paper), doors (frame, lintel and an opened leaf), the start pose, the goal, a time
limit, a mapping route and map extent hints. It is parsed into frozen dataclasses with strict
validation: any problem raises :class:`ScenarioError` whose message names the field path
(``boxes[2].size_m``).

Every obstacle is reduced to oriented boxes (:class:`Solid`) by :func:`scenario_solids`; the same
solids become MuJoCo geoms (:func:`add_world`) and the ground truth map (``world_truth.py``), so the
two cannot disagree.

Frames and conventions (docs/design.md §2, docs/ARCHITECTURE.md): world z up, origin at the start on flat
ground; terrain is a piecewise-linear height profile along world x ``[[x0, z0], [x1, z1], ...]``,
flat beyond its ends; heights of obstacles are measured above the local ground. Admissible height
of a place = (lowest overhanging surface above the ground) - 0.25 m (§VI-B remark), so an arch of
admissible height 0.75 m has its slab bottom at ``clearance_m = 1.0``.

MuJoCo names: ground geoms ``ground`` (flat plane) or ``ground/segment_<i>`` (tilted boxes whose top
face is the profile), obstacles ``world/<kind>/<name>[/<part>]``; all in geom group 0.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from simworld.scenario import (Box, Door, Ground, MapExtent, Overhang, Scenario, ScenarioError,
                                 StartPose, Wall, parse_scenario_dict)

__all__ = [
    "ScenarioError", "Ground", "StartPose", "Box", "Wall", "Overhang", "Door", "MapExtent",
    "Scenario", "Solid", "load_scenario", "parse_scenario", "flat_scenario", "terrain_height",
    "terrain_profile", "scenario_solids", "add_world", "SENSOR_STACK_M",
]

SENSOR_STACK_M = 0.25
"""Height of the sensor stack above the pelvis: admissible height = clearance - 0.25 m (§VI-B)."""

GROUND_FRICTION = (1.0, 0.005, 0.0001)
OBSTACLE_FRICTION = (0.8, 0.005, 0.0001)
GROUND_THICKNESS_M = 0.5
GROUND_MARGIN_M = 30.0
_RGBA = {
    "ground": (0.55, 0.55, 0.5, 1.0), "box": (0.7, 0.5, 0.3, 1.0), "wall": (0.8, 0.8, 0.78, 1.0),
    "overhang": (0.3, 0.45, 0.7, 1.0), "door": (0.55, 0.35, 0.2, 1.0),
}


@dataclass(frozen=True)
class Solid:
    """One oriented box of the world. ``role`` is ``"ground_obstacle"`` (stands on the ground) or
    ``"overhang"`` (underside ``clearance_m`` above the ground everywhere over ``footprint_xy_m``).
    ``footprint_xy_m`` are the four corners (counter-clockwise) of its horizontal projection."""

    name: str
    kind: str
    role: str
    center_m: tuple[float, float, float]
    half_size_m: tuple[float, float, float]
    quat_wxyz: tuple[float, float, float, float]
    footprint_xy_m: tuple[tuple[float, float], ...]
    clearance_m: float = 0.0


# ---------------------------------------------------------------------------------------- loading

def parse_scenario(data: dict, source: str = "<dict>") -> Scenario:
    """Validate a decoded TOML table and build the :class:`Scenario` (raises ScenarioError)."""
    scenario = parse_scenario_dict(data, source)
    _check_placement(scenario, source)
    return scenario


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario TOML file."""
    import tomllib

    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError as exc:
        raise ScenarioError(f"{path}: file not found") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from exc
    return parse_scenario(data, source=str(path))


def flat_scenario(name: str = "flat") -> Scenario:
    """An empty flat world: start at the origin facing +x, goal 10 m ahead."""
    return Scenario(name=name, description="empty flat ground", goal_xy_m=(10.0, 0.0),
                    route_m=((0.0, 0.0), (10.0, 0.0)),
                    map_extent=MapExtent((-5.0, 15.0), (-10.0, 10.0)))


def with_start_offset(scenario: Scenario, offset) -> Scenario:
    """``scenario`` with its start pose moved by ``offset`` = (dx m, dy m, dyaw deg); ValueError if
    the offset is not three finite numbers."""
    if len(offset) != 3 or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in offset):
        raise ValueError(f"start offset must be three finite numbers (dx m, dy m, dyaw deg), got {offset!r}")
    dx, dy, dyaw = (float(v) for v in offset)
    if not (dx or dy or dyaw):
        return scenario
    st = scenario.start
    return dataclasses.replace(scenario, start=dataclasses.replace(
        st, x_m=st.x_m + dx, y_m=st.y_m + dy, yaw_rad=st.yaw_rad + math.radians(dyaw)))


# ---------------------------------------------------------------------------------------- terrain

def terrain_profile(scenario: Scenario) -> list[list[float]]:
    """Ground height profile along world x as ``[[x, z], ...]`` (flat beyond the ends)."""
    return [[float(x), float(z)] for x, z in scenario.ground.profile_m]


def terrain_height(scenario: Scenario, x_m, y_m=0.0):
    """Ground height (m) at world (x, y); accepts scalars or arrays (y does not matter)."""
    profile = np.asarray(scenario.ground.profile_m, dtype=float)
    z = np.interp(np.asarray(x_m, dtype=float), profile[:, 0], profile[:, 1])
    z = z + 0.0 * np.asarray(y_m, dtype=float)
    return float(z) if np.ndim(z) == 0 else z


def _segment_slope(scenario: Scenario, x_lo: float, x_hi: float) -> float | None:
    """Slope dz/dx if [x_lo, x_hi] lies within one linear piece of the profile, else None."""
    profile = np.asarray(scenario.ground.profile_m, dtype=float)
    xs = profile[:, 0]
    inner = xs[(xs > x_lo + 1e-9) & (xs < x_hi - 1e-9)]
    if inner.size:
        return None
    z_lo, z_hi = terrain_height(scenario, x_lo), terrain_height(scenario, x_hi)
    return (z_hi - z_lo) / (x_hi - x_lo)


# ---------------------------------------------------------------------------------------- solids

def _quat_yaw_pitch(yaw_rad: float, pitch_rad: float = 0.0) -> tuple[float, float, float, float]:
    """Quaternion of R = R_y(pitch) R_z(yaw) (yaw first in the body, then tilt about world y)."""
    qy = np.array([math.cos(pitch_rad / 2), 0.0, math.sin(pitch_rad / 2), 0.0])
    qz = np.array([math.cos(yaw_rad / 2), 0.0, 0.0, math.sin(yaw_rad / 2)])
    w1, x1, y1, z1 = qy
    w2, x2, y2, z2 = qz
    q = (w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
         w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2)
    return tuple(float(v) for v in q)


def _rect(center_xy, length_m: float, width_m: float, yaw_rad: float):
    """Corners (counter-clockwise) of a yawed rectangle."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    out = []
    for u, v in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
        dx, dy = u * length_m / 2, v * width_m / 2
        out.append((center_xy[0] + c * dx - s * dy, center_xy[1] + s * dx + c * dy))
    return tuple(out)


def _standing(scenario, name, kind, center_xy, length_m, width_m, height_m, yaw_rad) -> Solid:
    """A box standing on the ground: bottom at the lowest ground under it (minus 1 cm so it is
    embedded), top ``height_m`` above the highest ground under it."""
    corners = _rect(center_xy, length_m, width_m, yaw_rad)
    ground_z = [terrain_height(scenario, x) for x, _ in corners]
    z_bottom, z_top = min(ground_z) - 0.01, max(ground_z) + height_m
    return Solid(name, kind, "ground_obstacle",
                 (float(center_xy[0]), float(center_xy[1]), (z_bottom + z_top) / 2),
                 (length_m / 2, width_m / 2, (z_top - z_bottom) / 2), _quat_yaw_pitch(yaw_rad),
                 corners)


def _slab(scenario, name, kind, center_xy, length_m, width_m, thickness_m, clearance_m,
          yaw_rad) -> Solid:
    """A slab whose underside is ``clearance_m`` above the ground over its whole footprint; on a
    slope (yaw 0 only, checked at parse time) it is tilted parallel to the ground."""
    corners = _rect(center_xy, length_m, width_m, yaw_rad)
    xs = [x for x, _ in corners]
    slope = _segment_slope(scenario, min(xs), max(xs)) or 0.0
    pitch = -math.atan(slope)
    cos_p = math.cos(pitch)
    z_under = terrain_height(scenario, center_xy[0]) + clearance_m
    normal = np.array([-slope, 0.0, 1.0]) / math.hypot(slope, 1.0)
    center = np.array([center_xy[0], center_xy[1], z_under]) + normal * thickness_m / 2
    half = (length_m / 2 / cos_p, width_m / 2, thickness_m / 2)
    return Solid(name, kind, "overhang", tuple(float(v) for v in center), half,
                 _quat_yaw_pitch(yaw_rad, pitch), corners, clearance_m)


def _local_to_world(center_xy, yaw_rad, u_m, v_m):
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return (center_xy[0] + c * u_m - s * v_m, center_xy[1] + s * u_m + c * v_m)


def scenario_solids(scenario: Scenario) -> tuple[Solid, ...]:
    """All obstacles of the scenario as oriented boxes (the single source of world geometry)."""
    out: list[Solid] = []
    for b in scenario.boxes:
        out.append(_standing(scenario, f"world/box/{b.name}", "box", b.center_m, b.size_m[0],
                             b.size_m[1], b.size_m[2], b.yaw_rad))
    for w in scenario.walls:
        dx, dy = w.end_m[0] - w.start_m[0], w.end_m[1] - w.start_m[1]
        center = ((w.start_m[0] + w.end_m[0]) / 2, (w.start_m[1] + w.end_m[1]) / 2)
        out.append(_standing(scenario, f"world/wall/{w.name}", "wall", center,
                             math.hypot(dx, dy) + w.thickness_m, w.thickness_m, w.height_m,
                             math.atan2(dy, dx)))
    for o in scenario.overhangs:
        base = f"world/overhang/{o.name}"
        span = o.size_m[1] + (2 * o.post_thickness_m if o.posts else 0.0)
        out.append(_slab(scenario, base + ("/slab" if o.posts else ""), "overhang", o.center_m,
                         o.size_m[0], span, o.thickness_m, o.clearance_m, o.yaw_rad))
        if o.posts:
            for side, sign in (("post_left", 1.0), ("post_right", -1.0)):
                c = _local_to_world(o.center_m, o.yaw_rad, 0.0,
                                    sign * (o.size_m[1] + o.post_thickness_m) / 2)
                out.append(_standing(scenario, f"{base}/{side}", "overhang", c, o.size_m[0],
                                     o.post_thickness_m, o.clearance_m, o.yaw_rad))
    for d in scenario.doors:
        out.extend(_door_solids(scenario, d))
    return tuple(out)


def _door_solids(scenario: Scenario, d: Door) -> list[Solid]:
    base = f"world/door/{d.name}"
    out = []
    for side, sign in (("jamb_negative", -1.0), ("jamb_positive", 1.0)):
        c = _local_to_world(d.center_m, d.yaw_rad, sign * (d.width_m + d.frame_width_m) / 2, 0.0)
        out.append(_standing(scenario, f"{base}/{side}", "door", c, d.frame_width_m, d.depth_m,
                             d.top_m, d.yaw_rad))
    out.append(_slab(scenario, f"{base}/lintel", "door", d.center_m, d.width_m, d.depth_m,
                     d.top_m - d.height_m, d.height_m, d.yaw_rad))
    if not d.leaf:
        return out
    # the closed leaf runs from the hinge toward the other jamb; opening turns it about the hinge
    h = -1.0 if d.hinge == "negative" else 1.0
    dir_u, dir_v = -h * math.cos(d.open_rad), math.sin(d.open_rad)
    leaf_len = d.width_m - 0.02
    c = _local_to_world(d.center_m, d.yaw_rad, h * d.width_m / 2 + dir_u * leaf_len / 2,
                        dir_v * leaf_len / 2)
    out.append(_standing(scenario, f"{base}/leaf", "door", c, leaf_len, d.leaf_thickness_m,
                         d.height_m - 0.02, d.yaw_rad + math.atan2(dir_v, dir_u)))
    return out


# ---------------------------------------------------------------------------------------- mujoco

def _ground_segments(scenario: Scenario) -> list[tuple[float, float, float, float]]:
    """Profile pieces (x0, z0, x1, z1), extended flat by GROUND_MARGIN_M beyond the map."""
    prof = [tuple(p) for p in scenario.ground.profile_m]
    x_lo = min(scenario.map_extent.x_range_m[0], prof[0][0]) - GROUND_MARGIN_M
    x_hi = max(scenario.map_extent.x_range_m[1], prof[-1][0]) + GROUND_MARGIN_M
    pts = [(x_lo, prof[0][1])] + prof + [(x_hi, prof[-1][1])]
    return [(a[0], a[1], b[0], b[1]) for a, b in zip(pts[:-1], pts[1:]) if b[0] > a[0]]


def add_world(spec: mujoco.MjSpec, scenario: Scenario) -> None:
    """Add the scenario's ground, obstacles and a light to ``spec.worldbody`` (geom group 0)."""
    body = spec.worldbody
    ext = scenario.map_extent
    y_mid = (ext.y_range_m[0] + ext.y_range_m[1]) / 2
    y_half = (ext.y_range_m[1] - ext.y_range_m[0]) / 2 + GROUND_MARGIN_M
    if scenario.ground.kind == "flat":
        x_mid = (ext.x_range_m[0] + ext.x_range_m[1]) / 2
        x_half = (ext.x_range_m[1] - ext.x_range_m[0]) / 2 + GROUND_MARGIN_M
        body.add_geom(name="ground", type=mujoco.mjtGeom.mjGEOM_PLANE, pos=[x_mid, y_mid, 0.0],
                      size=[x_half, y_half, 0.1], friction=list(GROUND_FRICTION), group=0,
                      rgba=list(_RGBA["ground"]))
    else:
        for i, (x0, z0, x1, z1) in enumerate(_ground_segments(scenario)):
            length = math.hypot(x1 - x0, z1 - z0)
            slope = (z1 - z0) / (x1 - x0)
            normal = np.array([-slope, 0.0, 1.0]) / math.hypot(slope, 1.0)
            top_mid = np.array([(x0 + x1) / 2, y_mid, (z0 + z1) / 2])
            center = top_mid - normal * GROUND_THICKNESS_M / 2
            body.add_geom(name=f"ground/segment_{i}", type=mujoco.mjtGeom.mjGEOM_BOX,
                          pos=center.tolist(), quat=list(_quat_yaw_pitch(0.0, -math.atan(slope))),
                          size=[length / 2, y_half, GROUND_THICKNESS_M / 2],
                          friction=list(GROUND_FRICTION), group=0, rgba=list(_RGBA["ground"]))
    for solid in scenario_solids(scenario):
        body.add_geom(name=solid.name, type=mujoco.mjtGeom.mjGEOM_BOX, pos=list(solid.center_m),
                      quat=list(solid.quat_wxyz), size=list(solid.half_size_m), group=0,
                      friction=list(OBSTACLE_FRICTION), rgba=list(_RGBA[solid.kind]))
    body.add_light(name="world/light", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
                   pos=[0.0, 0.0, 10.0], dir=[0.3, 0.2, -1.0], castshadow=False)


def world_model(scenario: Scenario) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """The scenario's world alone (``add_world``, no robot) compiled, with its data after one
    ``mj_forward`` (geometry poses set, ready for ray casts)."""
    spec = mujoco.MjSpec()
    add_world(spec, scenario)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


# ---------------------------------------------------------------------------------------- checks

def _inside(poly, x: float, y: float, margin_m: float = 0.0) -> bool:
    """True if (x, y) is inside the convex polygon grown by ``margin_m``."""
    n = len(poly)
    for i in range(n):
        (x0, y0), (x1, y1) = poly[i], poly[(i + 1) % n]
        ex, ey = x1 - x0, y1 - y0
        # outward normal of a counter-clockwise polygon edge is (ey, -ex)
        if (ey * (x - x0) - ex * (y - y0)) / math.hypot(ex, ey) > margin_m:
            return False
    return True


START_CLEARANCE_M = 0.2
"""Start and goal must be this far from any ground obstacle (the paper's footprint radius)."""


def _check_placement(scenario: Scenario, source: str) -> None:
    names = set()
    for group in ("boxes", "walls", "overhangs", "doors"):
        for i, item in enumerate(getattr(scenario, group)):
            if (group, item.name) in names:
                raise ScenarioError(f"{source}: {group}[{i}].name: duplicate name {item.name!r}")
            names.add((group, item.name))
    for i, o in enumerate(scenario.overhangs):
        corners = _rect(o.center_m, o.size_m[0], o.size_m[1], o.yaw_rad)
        xs = [x for x, _ in corners]
        slope = _segment_slope(scenario, min(xs), max(xs))
        if slope is None:
            raise ScenarioError(f"{source}: overhangs[{i}].center_m: footprint spans a slope "
                                f"breakpoint; place it within one linear piece of the ground")
        if abs(slope) > 1e-9 and abs(math.sin(o.yaw_rad)) > 1e-9:
            raise ScenarioError(f"{source}: overhangs[{i}].yaw_deg: must be 0 or 180 on a slope, "
                                f"got {math.degrees(o.yaw_rad):g}")
    solids = [s for s in scenario_solids(scenario) if s.role == "ground_obstacle"]
    for field, (x, y) in (("start", (scenario.start.x_m, scenario.start.y_m)),
                          ("goal", scenario.goal_xy_m)):
        for s in solids:
            if _inside(s.footprint_xy_m, x, y, START_CLEARANCE_M):
                raise ScenarioError(f"{source}: {field}: ({x:g}, {y:g}) is inside or within "
                                    f"{START_CLEARANCE_M} m of obstacle {s.name}")
    for k, (x, y) in enumerate(scenario.route_m):
        for s in solids:
            if _inside(s.footprint_xy_m, x, y, 0.0):
                raise ScenarioError(f"{source}: route_m[{k}]: ({x:g}, {y:g}) is inside {s.name}")
