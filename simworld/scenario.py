"""The scenario data model (frozen dataclasses) and strict parsing of a decoded TOML table
(the schema of ``docs/scenario_format.md``). ``worlds.py`` loads files and turns scenarios into
MuJoCo geometry.

Every error is a :class:`ScenarioError` whose message starts with the source and the field path,
e.g. ``scenarios/maze_2d.toml: boxes[2].size_m[1]: must be > 0, got -0.5``. Unknown keys, wrong
types, non-finite numbers and non-positive sizes are errors. Placement checks that need geometry
(start inside an obstacle, overhangs on slopes) live in ``worlds.py``.
"""

from __future__ import annotations

import math
import dataclasses
from dataclasses import dataclass
from typing import Any

__all__ = ["ScenarioError", "Ground", "StartPose", "Box", "Wall", "Overhang", "Door", "MapExtent",
           "Scenario", "parse_scenario_dict"]


class ScenarioError(ValueError):
    """An invalid scenario; the message names the offending field path."""


def _numbers(value: Any):
    if isinstance(value, (tuple, list)):
        for v in value:
            yield from _numbers(v)
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        yield float(value)


def _validate(obj: Any, positive: tuple[str, ...] = ()) -> None:
    """Direct construction gets the same basic checks as parsing: finite numbers, positive sizes."""
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        for v in _numbers(value):
            if not math.isfinite(v):
                raise ScenarioError(f"{type(obj).__name__}.{f.name}: must be finite, got {value!r}")
            if f.name in positive and v <= 0.0:
                raise ScenarioError(f"{type(obj).__name__}.{f.name}: must be > 0, got {value!r}")


@dataclass(frozen=True)
class Ground:
    """``kind`` is ``"flat"`` (z = 0) or ``"profile"`` (piecewise linear ``profile_m`` along x)."""

    kind: str = "flat"
    profile_m: tuple[tuple[float, float], ...] = ((0.0, 0.0),)

    def __post_init__(self):
        _validate(self)


@dataclass(frozen=True)
class StartPose:
    x_m: float = 0.0
    y_m: float = 0.0
    yaw_rad: float = 0.0

    def __post_init__(self):
        _validate(self)


@dataclass(frozen=True)
class Box:
    """Ground obstacle: footprint ``size_m[:2]`` centred at ``center_m``, ``size_m[2]`` tall."""

    name: str
    center_m: tuple[float, float]
    size_m: tuple[float, float, float]
    yaw_rad: float = 0.0

    def __post_init__(self):
        _validate(self, ("size_m",))


@dataclass(frozen=True)
class Wall:
    """Straight wall from ``start_m`` to ``end_m`` (xy), ``height_m`` above the ground."""

    name: str
    start_m: tuple[float, float]
    end_m: tuple[float, float]
    thickness_m: float = 0.1
    height_m: float = 2.0

    def __post_init__(self):
        _validate(self, ("thickness_m", "height_m"))


@dataclass(frozen=True)
class Overhang:
    """Slab whose underside is ``clearance_m`` above the ground over the ``size_m`` footprint
    (length along local x, width along local y). With ``posts`` it is an arch: two posts of
    ``post_thickness_m`` stand just outside the width, under the slab, which spans them."""

    name: str
    center_m: tuple[float, float]
    size_m: tuple[float, float]
    clearance_m: float
    thickness_m: float = 0.1
    yaw_rad: float = 0.0
    posts: bool = False
    post_thickness_m: float = 0.1

    def __post_init__(self):
        _validate(self, ("size_m", "clearance_m", "thickness_m", "post_thickness_m"))


@dataclass(frozen=True)
class Door:
    """Door frame centred at ``center_m`` in a wall running along local x (``yaw_rad``): a clear
    opening ``width_m`` x ``height_m``, jambs ``frame_width_m`` wide and ``depth_m`` deep, a lintel
    up to ``top_m``, and a leaf hinged on the ``hinge`` jamb (``"negative"``/``"positive"`` local x),
    opened by ``open_rad`` (positive swings to local +y); ``leaf=False`` leaves an empty frame."""

    name: str
    center_m: tuple[float, float]
    yaw_rad: float
    width_m: float = 0.9
    height_m: float = 2.0
    depth_m: float = 0.15
    frame_width_m: float = 0.1
    top_m: float = 2.3
    hinge: str = "negative"
    open_rad: float = math.pi / 2
    leaf_thickness_m: float = 0.04
    leaf: bool = True

    def __post_init__(self):
        _validate(self, ("width_m", "height_m", "depth_m", "frame_width_m", "top_m", "leaf_thickness_m"))


@dataclass(frozen=True)
class MapExtent:
    x_range_m: tuple[float, float]
    y_range_m: tuple[float, float]

    def __post_init__(self):
        _validate(self)


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str = ""
    ground: Ground = Ground()
    boxes: tuple[Box, ...] = ()
    walls: tuple[Wall, ...] = ()
    overhangs: tuple[Overhang, ...] = ()
    doors: tuple[Door, ...] = ()
    start: StartPose = StartPose()
    goal_xy_m: tuple[float, float] = (0.0, 0.0)
    time_limit_s: float = 120.0
    route_m: tuple[tuple[float, float], ...] = ((0.0, 0.0),)
    map_extent: MapExtent = MapExtent((-10.0, 10.0), (-10.0, 10.0))

    def __post_init__(self):
        _validate(self, ("time_limit_s",))


class _Fields:
    """Reads one TOML table, tracking the field path and refusing unknown keys."""

    def __init__(self, data: Any, path: str, source: str):
        self.source, self.path = source, path
        if not isinstance(data, dict):
            self.fail(path, f"must be a table, got {type(data).__name__}")
        self.data = data

    def fail(self, path: str, msg: str):
        raise ScenarioError(f"{self.source}: {path or '<root>'}: {msg}")

    def sub(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def check_keys(self, allowed: set[str]) -> None:
        for key in self.data:
            if key not in allowed:
                self.fail(self.sub(key), f"unknown key (allowed: {', '.join(sorted(allowed))})")

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, required: bool):
        if key not in self.data:
            if required:
                self.fail(self.sub(key), "missing required key")
            return None
        return self.data[key]

    def number(self, value: Any, path: str, lo: float | None = None, positive: bool = False,
               lo_inclusive: bool = True) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(path, f"must be a number, got {type(value).__name__} {value!r}")
        value = float(value)
        if not math.isfinite(value):
            self.fail(path, f"must be finite, got {value}")
        if positive and value <= 0.0:
            self.fail(path, f"must be > 0, got {value:g}")
        if lo is not None and (value < lo if lo_inclusive else value <= lo):
            self.fail(path, f"must be {'>=' if lo_inclusive else '>'} {lo:g}, got {value:g}")
        return value

    def float(self, key: str, default: float | None = None, **kw) -> float:
        value = self.raw(key, required=default is None)
        return default if value is None else self.number(value, self.sub(key), **kw)

    def string(self, key: str, default: str | None = None, choices: tuple[str, ...] = ()) -> str:
        value = self.raw(key, required=default is None)
        if value is None:
            return default
        if not isinstance(value, str):
            self.fail(self.sub(key), f"must be a string, got {type(value).__name__} {value!r}")
        if choices and value not in choices:
            self.fail(self.sub(key), f"must be one of {', '.join(choices)}, got {value!r}")
        return value

    def boolean(self, key: str, default: bool) -> bool:
        value = self.raw(key, required=False)
        if value is None:
            return default
        if not isinstance(value, bool):
            self.fail(self.sub(key), f"must be true or false, got {value!r}")
        return value

    def vector(self, value: Any, path: str, n: int, positive: bool = False) -> tuple[float, ...]:
        if not isinstance(value, list) or len(value) != n:
            self.fail(path, f"must be an array of {n} numbers, got {value!r}")
        return tuple(self.number(v, f"{path}[{i}]", positive=positive) for i, v in enumerate(value))

    def vec(self, key: str, n: int, positive: bool = False, default=None) -> tuple[float, ...]:
        value = self.raw(key, required=default is None)
        return default if value is None else self.vector(value, self.sub(key), n, positive)

    def points(self, key: str, min_count: int) -> tuple[tuple[float, float], ...]:
        value = self.raw(key, required=True)
        if not isinstance(value, list) or len(value) < min_count:
            self.fail(self.sub(key), f"must be an array of at least {min_count} [x, y] pairs")
        return tuple(self.vector(p, f"{self.sub(key)}[{i}]", 2) for i, p in enumerate(value))

    def tables(self, key: str) -> list["_Fields"]:
        value = self.raw(key, required=False)
        if value is None:
            return []
        if not isinstance(value, list):
            self.fail(self.sub(key), f"must be an array of tables ([[{key}]]), got {value!r}")
        return [_Fields(v, f"{self.sub(key)}[{i}]", self.source) for i, v in enumerate(value)]

    def table(self, key: str) -> "_Fields | None":
        value = self.raw(key, required=False)
        return None if value is None else _Fields(value, self.sub(key), self.source)


def _angle_rad(f: _Fields, key: str = "yaw_deg", default: float = 0.0) -> float:
    return math.radians(f.float(key, default))


def parse_scenario_dict(data: Any, source: str) -> Scenario:
    """Build a :class:`Scenario` from a decoded TOML table (placement checks: ``worlds.py``)."""
    root = _Fields(data, "", source)
    root.check_keys({"name", "description", "time_limit_s", "ground", "start", "goal", "route_m",
                     "map", "boxes", "walls", "overhangs", "doors"})
    name = root.string("name")
    if not name:
        root.fail("name", "must not be empty")
    ground = Ground()
    g = root.table("ground")
    if g is not None:
        g.check_keys({"kind", "profile_m"})
        kind = g.string("kind", "flat", choices=("flat", "profile"))
        if kind == "profile":
            profile = g.points("profile_m", 2)
            for i in range(1, len(profile)):
                if profile[i][0] <= profile[i - 1][0]:
                    g.fail(f"{g.sub('profile_m')}[{i}][0]",
                           f"x must increase, got {profile[i][0]:g} after {profile[i - 1][0]:g}")
            ground = Ground("profile", profile)
        elif g.has("profile_m"):
            g.fail(g.sub("profile_m"), "only allowed with kind = \"profile\"")
    s = root.table("start") or _Fields({}, "start", source)
    s.check_keys({"x_m", "y_m", "yaw_deg"})
    start = StartPose(s.float("x_m", 0.0), s.float("y_m", 0.0), _angle_rad(s))
    gl = root.table("goal")
    if gl is None:
        root.fail("goal", "missing required table")
    gl.check_keys({"x_m", "y_m"})
    goal = (gl.float("x_m"), gl.float("y_m"))

    boxes = []
    for b in root.tables("boxes"):
        b.check_keys({"name", "center_m", "size_m", "yaw_deg"})
        boxes.append(Box(b.string("name"), b.vec("center_m", 2),
                                b.vec("size_m", 3, positive=True), _angle_rad(b)))
    walls = []
    for w in root.tables("walls"):
        w.check_keys({"name", "start_m", "end_m", "thickness_m", "height_m"})
        wall = Wall(w.string("name"), w.vec("start_m", 2), w.vec("end_m", 2),
                           w.float("thickness_m", 0.1, positive=True),
                           w.float("height_m", 2.0, positive=True))
        if math.dist(wall.start_m, wall.end_m) <= 0.0:
            w.fail(w.sub("end_m"), "must differ from start_m")
        walls.append(wall)
    overhangs = []
    for o in root.tables("overhangs"):
        o.check_keys({"name", "center_m", "size_m", "clearance_m", "thickness_m", "yaw_deg",
                      "posts", "post_thickness_m"})
        overhangs.append(Overhang(
            o.string("name"), o.vec("center_m", 2), o.vec("size_m", 2, positive=True),
            o.float("clearance_m", positive=True), o.float("thickness_m", 0.1, positive=True),
            _angle_rad(o), o.boolean("posts", False),
            o.float("post_thickness_m", 0.1, positive=True)))
    doors = []
    for d in root.tables("doors"):
        d.check_keys({"name", "center_m", "yaw_deg", "width_m", "height_m", "depth_m",
                      "frame_width_m", "top_m", "hinge", "open_deg", "leaf_thickness_m", "leaf"})
        door = Door(
            d.string("name"), d.vec("center_m", 2), _angle_rad(d), d.float("width_m", 0.9, positive=True),
            d.float("height_m", 2.0, positive=True), d.float("depth_m", 0.15, positive=True),
            d.float("frame_width_m", 0.1, positive=True), d.float("top_m", 2.3, positive=True),
            d.string("hinge", "negative", choices=("negative", "positive")),
            _angle_rad(d, "open_deg", 90.0), d.float("leaf_thickness_m", 0.04, positive=True),
            d.boolean("leaf", True))
        if door.top_m <= door.height_m:
            d.fail(d.sub("top_m"), f"must exceed height_m ({door.height_m:g}), got {door.top_m:g}")
        if abs(door.open_rad) > math.pi:
            d.fail(d.sub("open_deg"), f"must be within [-180, 180], got {math.degrees(door.open_rad):g}")
        doors.append(door)

    route = root.points("route_m", 1)
    m = root.table("map")
    if m is None:
        root.fail("map", "missing required table")
    m.check_keys({"x_range_m", "y_range_m"})
    extent = MapExtent(m.vec("x_range_m", 2), m.vec("y_range_m", 2))
    for key, rng in (("x_range_m", extent.x_range_m), ("y_range_m", extent.y_range_m)):
        if rng[1] <= rng[0]:
            m.fail(m.sub(key), f"must be [min, max] with max > min, got {list(rng)}")
    return Scenario(
        name=name, description=root.string("description", ""), ground=ground,
        boxes=tuple(boxes), walls=tuple(walls), overhangs=tuple(overhangs), doors=tuple(doors),
        start=start, goal_xy_m=goal,
        time_limit_s=root.float("time_limit_s", 120.0, positive=True), route_m=route,
        map_extent=extent)
