"""``hcnav worlds``: random scenario files across world classes, each solvable on the ground truth.

    hcnav worlds --seed S --count N --out DIR [--classes rooms,corridor,...] [--max-length M]

World i (0-based) is of class ``classes[i % len(classes)]`` and is drawn from its own generator
``numpy.random.default_rng([seed, i])``, so a seed gives the same files byte for byte and the first
worlds of a larger count are the same as those of a smaller one. A draw is written only when it
passes the ground-truth check (``hcnav.world_check.check_world``: the 0.70 m planning disc fits from
start to goal with admissible height >= 0.70 m, and no route needs a passage narrower than 0.90 m)
and every opening it made measures at least 0.90 m between the true footprints; otherwise the
layout is drawn again (up to ``MAX_ATTEMPTS``). Each world ``NNN_<class>.toml`` gets a sidecar
``NNN_<class>.truth.json``: class, seed, the ground-truth shortest path and its length, the time
limit, every opening with its measured width. Classes, parameters and the files: docs/worlds.md.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hcnav.cli import fail
from hcnav.world_check import MIN_ADMISSIBLE_M, MIN_OPENING_M, Unsolvable, check_world, opening_width, polygon_distance
from simworld.scenario import ScenarioError
from simworld.worlds import SENSOR_STACK_M, _rect, parse_scenario, scenario_solids

__all__ = ["CLASSES", "generate", "generate_world", "time_limit_s", "world_toml", "main"]

CLASSES = ("rooms", "corridor", "tunnel", "low_ceiling", "gaps", "slope")
MAX_ATTEMPTS = 50
WALL_HEIGHT_M = 2.3
OPENING_RANGE_M = (MIN_OPENING_M + 0.01, 1.3)   # drawn clear width of doors, arches and gaps
LOW_ADMISSIBLE_RANGE_M = (MIN_ADMISSIBLE_M, 0.95)  # drawn admissible height of low lintels, slabs, arches
SCATTER_CLEARANCE_M = 1.0   # a scattered box keeps this far from every other ground solid (or overlaps a wall)
KEEP_OUT_M = 1.0            # ... and from the start, the goal and every opening's centre
TIME_BASE_S = 40.0
TIME_PER_M_S = 1.0 / 0.15   # time limit = 40 s + ground-truth path length / 0.15 m/s


def time_limit_s(shortest_path_m: float) -> float:
    """The time allowed for a world, scaled by its ground-truth shortest path."""
    return round(TIME_BASE_S + TIME_PER_M_S * shortest_path_m, 1)


# ---------------------------------------------------------------------------------------- layout

@dataclass
class _Layout:
    """A world being drawn: TOML-shaped tables plus the openings made on purpose."""

    cls: str
    rng: np.random.Generator
    max_length_m: float
    boxes: list = field(default_factory=list)
    walls: list = field(default_factory=list)
    overhangs: list = field(default_factory=list)
    doors: list = field(default_factory=list)
    openings: list = field(default_factory=list)   # {"kind", "name", "side_a", "side_b", ...}
    profile: list | None = None
    goal: tuple[float, float] = (0.0, 0.0)
    x_range: tuple[float, float] = (0.0, 0.0)
    y_range: tuple[float, float] = (0.0, 0.0)
    notes: list = field(default_factory=list)

    def u(self, lo: float, hi: float) -> float:
        return float(self.rng.uniform(lo, max(lo, hi)))

    def chance(self, p: float) -> bool:
        return bool(self.rng.random() < p)

    def wall(self, name, a, b, thickness=0.15, height=WALL_HEIGHT_M):
        self.walls.append({"name": name, "start_m": list(a), "end_m": list(b), "thickness_m": thickness,
                           "height_m": height})
        return f"world/wall/{name}"

    def box(self, name, center, size, yaw_deg=0.0):
        self.boxes.append({"name": name, "center_m": list(center), "size_m": list(size), "yaw_deg": yaw_deg})
        return f"world/box/{name}"

    def enclosure(self, x0, x1, y0, y1, t=0.15):
        self.wall("back", (x0, y0), (x0, y1), t)
        self.wall("front", (x1, y0), (x1, y1), t)
        self.wall("right", (x0, y0), (x1, y0), t)
        self.wall("left", (x0, y1), (x1, y1), t)
        self.x_range, self.y_range = (x0 - 0.5, x1 + 0.5), (y0 - 0.5, y1 + 0.5)

    def tables(self) -> dict:
        out = {"boxes": self.boxes, "walls": self.walls, "overhangs": self.overhangs, "doors": self.doors}
        return {k: v for k, v in out.items() if v}

    def ground_footprints(self) -> list[tuple[str, str, tuple]]:
        """(name, kind, footprint) of the ground obstacles placed so far."""
        scenario = parse_scenario(_document(self, "draft", 0.0, {}), "<draft>") if self.boxes or self.walls or self.doors or self.overhangs else None
        if scenario is None:
            return []
        return [(s.name, s.kind, s.footprint_xy_m) for s in scenario_solids(scenario) if s.role == "ground_obstacle"]


def _corners(center, length, width, yaw_rad):
    return list(_rect(center, length, width, yaw_rad))


def _point_polygon(poly, xy) -> float:
    from hcnav.run.metrics import _polygon_distance

    return float(_polygon_distance(np.asarray(poly, dtype=float), np.asarray([xy], dtype=float))[0])


def _scatter(lay: _Layout, n: int, x_lo: float, x_hi: float, y_lo: float, y_hi: float, prefix: str,
             keep_out: list[tuple[float, float]]) -> None:
    """Up to ``n`` rotated boxes in the region, each at least SCATTER_CLEARANCE_M from every other
    ground solid (or overlapping an outer wall) and KEEP_OUT_M from the start, goal and openings."""
    for k in range(n):
        placed = lay.ground_footprints()
        for _ in range(40):
            size = (lay.u(0.3, 0.9), lay.u(0.3, 0.9), lay.u(0.4, 1.2))
            yaw = lay.u(0.0, 180.0)
            center = (lay.u(x_lo, x_hi), lay.u(y_lo, y_hi))
            poly = _corners(center, size[0], size[1], math.radians(yaw))
            if any(_point_polygon(poly, p) < KEEP_OUT_M for p in keep_out):
                continue
            ok = True
            lo, hi = np.min(poly, axis=0), np.max(poly, axis=0)
            for name, kind, other in placed:
                o_lo, o_hi = np.min(other, axis=0), np.max(other, axis=0)
                if np.max(np.maximum(o_lo - hi, lo - o_hi)) >= SCATTER_CLEARANCE_M:
                    continue  # bounding boxes this far apart: the footprints are too
                d = polygon_distance(poly, other)
                outer = name.split("/")[-1] in ("back", "front", "left", "right")
                if not (d >= SCATTER_CLEARANCE_M or (d == 0.0 and outer)):
                    ok = False
                    break
            if ok:
                lay.box(f"{prefix}{k}", center, size, yaw)
                break


def _band(lay: _Layout, w_lo: float, w_hi: float, margin: float = 0.8) -> tuple[float, float]:
    """A y band of random width containing the start (y = 0) at least ``margin`` from its edges."""
    width = lay.u(w_lo, w_hi)
    y0 = -lay.u(margin, width - margin)
    return y0, y0 + width


def _goal(lay: _Layout, x: float, y0: float, y1: float, margin: float = 0.8) -> tuple[float, float]:
    lay.goal = (x, lay.u(y0 + margin, y1 - margin))
    return lay.goal


# ---------------------------------------------------------------------------------------- classes

def _door(lay: _Layout, name: str, x_wall: float, y0: float, y1: float, t: float) -> dict:
    """A doorway in a partition wall along y at ``x_wall``: 0.9-1.3 m clear at a random place, with
    or without an opened leaf, sometimes under a low lintel or next to a low hanging slab."""
    clear = lay.u(*OPENING_RANGE_M)
    leaf = lay.chance(0.65)
    width = clear + (0.02 if leaf else 0.0)   # an opened leaf (90-115 deg) stands <= 0.02 m into the opening
    frame, depth = 0.1, t + 0.05
    half = width / 2 + frame
    yc = lay.u(y0 + t / 2 + 0.35 + half, y1 - t / 2 - 0.35 - half)
    low_lintel = lay.chance(0.3)
    height = lay.u(*LOW_ADMISSIBLE_RANGE_M) + SENSOR_STACK_M if low_lintel else 2.0
    open_deg = lay.u(90.0, 115.0) * (1 if lay.chance(0.5) else -1)
    hinge = "negative" if lay.chance(0.5) else "positive"
    door = {"name": name, "center_m": [x_wall, yc], "yaw_deg": 90.0, "width_m": width, "height_m": height,
            "depth_m": depth, "frame_width_m": frame, "top_m": WALL_HEIGHT_M, "hinge": hinge,
            "open_deg": open_deg if leaf else 90.0, "leaf": leaf}
    lay.doors.append(door)
    lo = lay.wall(f"{name}_wall_a", (x_wall, y0), (x_wall, yc - half - t / 2), t)
    hi = lay.wall(f"{name}_wall_b", (x_wall, yc + half + t / 2), (x_wall, y1), t)
    base = f"world/door/{name}"
    side_neg, side_pos = [f"{base}/jamb_negative", lo], [f"{base}/jamb_positive", hi]
    if leaf:
        (side_neg if hinge == "negative" else side_pos).append(f"{base}/leaf")
    opening = {"kind": "door", "name": name, "side_a": side_neg, "side_b": side_pos, "center_m": [x_wall, yc],
               "leaf": leaf, "admissible_m": height - SENSOR_STACK_M if low_lintel else None}
    # door yaw 90 deg: local +y is world -x, so a positive opening angle swings the leaf back (-x)
    leaf_side = (-1 if open_deg > 0 else 1) if leaf else 0
    if not low_lintel and lay.chance(0.35):
        side = -leaf_side if leaf_side else (1 if lay.chance(0.5) else -1)
        d = lay.u(0.6, 1.6)
        w = lay.u(1.4, 2.4)
        clearance = lay.u(*LOW_ADMISSIBLE_RANGE_M) + SENSOR_STACK_M
        cx = x_wall + side * (depth / 2 + 0.02 + d / 2)
        cy = min(max(yc + lay.u(-0.3, 0.3), y0 + w / 2), y1 - w / 2)
        lay.overhangs.append({"name": f"{name}_slab", "center_m": [cx, cy], "size_m": [d, w],
                              "clearance_m": clearance, "thickness_m": 0.2})
        opening["slab_admissible_m"] = clearance - SENSOR_STACK_M
    lay.openings.append(opening)
    return opening


def _rooms(lay: _Layout) -> None:
    n = 2 if lay.max_length_m < 11.0 else int(lay.rng.integers(2, 4))
    y0, y1 = _band(lay, 3.5, 6.0, 1.0)
    x0 = -lay.u(0.8, 1.2)
    lengths = [lay.u(3.5, min(5.5, (lay.max_length_m + 1.0) / n)) for _ in range(n)]
    xs = list(x0 + np.cumsum(lengths))
    t = lay.u(0.1, 0.2)
    lay.enclosure(x0, xs[-1], y0, y1)
    lay.goal = (lay.u(xs[-2] + 1.2, xs[-1] - 0.9), lay.u(y0 + 0.9, y1 - 0.9))
    doors = [_door(lay, f"door{k}", xs[k], y0, y1, t) for k in range(n - 1)]
    keep = [(0.0, 0.0), lay.goal] + [tuple(d["center_m"]) for d in doors]
    lo = x0
    for k, hi in enumerate(xs):
        _scatter(lay, int(lay.rng.integers(1, 4)), lo + 0.5, hi - 0.5, y0 + 0.3, y1 - 0.3, f"room{k}_box", keep)
        lo = hi
    lay.notes.append(f"{n} rooms, doors " + ", ".join(
        f"{o['name']} {'leaf' if o['leaf'] else 'no leaf'}" + (f" lintel adm {o['admissible_m']:.2f}" if o['admissible_m'] else "")
        + (f" slab adm {o['slab_admissible_m']:.2f}" if 'slab_admissible_m' in o else "") for o in doors))


def _arch(lay: _Layout, name: str, x: float, y0: float, y1: float, length: float, low: bool | None = None) -> dict:
    """An arch (slab on two posts) across a corridor at ``x``, partition walls closing the rest."""
    clear = lay.u(*OPENING_RANGE_M)
    post = lay.u(0.15, 0.25)
    t = 0.15
    half = clear / 2 + post
    yc = lay.u(y0 + t / 2 + half, y1 - t / 2 - half)
    low = lay.chance(0.6) if low is None else low
    clearance = (lay.u(*LOW_ADMISSIBLE_RANGE_M) if low else lay.u(1.0, 1.5)) + SENSOR_STACK_M
    lay.overhangs.append({"name": name, "center_m": [x, yc], "size_m": [length, clear], "clearance_m": clearance,
                          "thickness_m": 0.1, "posts": True, "post_thickness_m": post})
    if yc - half - t / 2 > y0:
        lay.wall(f"{name}_right", (x, y0), (x, yc - half + t / 2), t)
    if yc + half + t / 2 < y1:
        lay.wall(f"{name}_left", (x, yc + half - t / 2), (x, y1), t)
    base = f"world/overhang/{name}"
    o = {"kind": "arch", "name": name, "side_a": [f"{base}/post_right"], "side_b": [f"{base}/post_left"],
         "center_m": [x, yc], "length_m": length, "admissible_m": clearance - SENSOR_STACK_M}
    lay.openings.append(o)
    return o


def _hall(lay: _Layout, width_m: tuple[float, float], margin_m: float, goal_margin_m: float, draw_length):
    """The walled rectangle of a straight class: (y0, y1, drawn, goal). ``draw_length()`` draws the
    layout along x and returns a tuple starting with the goal's x."""
    y0, y1 = _band(lay, *width_m, margin_m)
    x0 = -lay.u(0.8, 1.2)
    drawn = draw_length()
    goal = _goal(lay, drawn[0], y0, y1, goal_margin_m)
    lay.enclosure(x0, drawn[0] + lay.u(0.8, 1.2), y0, y1)
    return y0, y1, drawn, goal


def _free_length(lay: _Layout, min_length_m: float) -> tuple[float]:
    return (lay.u(min(min_length_m, lay.max_length_m), lay.max_length_m),)


def _stretch(lay: _Layout, min_depth_m: float) -> tuple[float, float, float]:
    """(length, x_in, depth): a feature ``depth`` long from ``x_in``, then a run-out to the goal."""
    x_in = lay.u(1.5, 2.5)
    run_out = lay.u(1.5, 3.0)
    depth = lay.u(min_depth_m, min(8.5, lay.max_length_m - x_in - run_out))
    return x_in + depth + run_out, x_in, depth


def _corridor(lay: _Layout) -> None:
    y0, y1, (length,), goal = _hall(lay, (1.8, 3.0), 0.7, 0.7, lambda: _free_length(lay, 9.0))
    n = 1 if length < 7.0 else int(lay.rng.integers(1, 3))
    slots = np.linspace(1.8, length - 1.5, n + 1)
    arches = [_arch(lay, f"arch{k}", lay.u(slots[k] + 0.8, slots[k + 1] - 0.8), y0, y1, lay.u(0.4, 1.5))
              for k in range(n)]
    _scatter(lay, int(lay.rng.integers(1, 4)), 0.8, length - 0.5, y0, y1, "box",
             [(0.0, 0.0), goal] + [tuple(a["center_m"]) for a in arches])
    lay.notes.append(f"corridor {length:.1f} m x {y1 - y0:.2f} m, " + ", ".join(
        f"{a['name']} adm {a['admissible_m']:.2f}" for a in arches))


def _tunnel(lay: _Layout) -> None:
    y0, y1, (length, x_in, depth), goal = _hall(lay, (2.4, 4.0), 0.8, 0.8, lambda: _stretch(lay, 3.0))
    a = _arch(lay, "tunnel", x_in + depth / 2, y0, y1, depth, low=lay.chance(0.7))
    # _arch closed the corridor at the tunnel's middle; close it at the mouth and the exit instead
    lay.walls = [w for w in lay.walls if not w["name"].startswith("tunnel_")]
    yc, half = a["center_m"][1], lay.overhangs[-1]["size_m"][1] / 2 + lay.overhangs[-1]["post_thickness_m"]
    for end, x in (("in", x_in + 0.075), ("out", x_in + depth - 0.075)):
        if yc - half > y0:
            lay.wall(f"tunnel_{end}_right", (x, y0), (x, yc - half + 0.075))
        if yc + half < y1:
            lay.wall(f"tunnel_{end}_left", (x, yc + half - 0.075), (x, y1))
    _scatter(lay, int(lay.rng.integers(0, 3)), 0.8, length - 0.5, y0, y1, "box",
             [(0.0, 0.0), goal, (x_in, yc), (x_in + depth, yc)])
    lay.notes.append(f"tunnel {depth:.1f} m long, {lay.overhangs[-1]['size_m'][1]:.2f} m wide, adm {a['admissible_m']:.2f}")


def _low_ceiling(lay: _Layout) -> None:
    y0, y1, (length, x_in, depth), goal = _hall(lay, (1.6, 3.0), 0.7, 0.7, lambda: _stretch(lay, 2.0))
    adm = lay.u(*LOW_ADMISSIBLE_RANGE_M)
    lay.overhangs.append({"name": "ceiling", "center_m": [x_in + depth / 2, (y0 + y1) / 2],
                          "size_m": [depth, y1 - y0], "clearance_m": adm + SENSOR_STACK_M, "thickness_m": 0.15})
    _scatter(lay, int(lay.rng.integers(0, 3)), 0.8, length - 0.5, y0, y1, "box", [(0.0, 0.0), goal])
    lay.notes.append(f"low ceiling {depth:.1f} m deep over the full {y1 - y0:.2f} m width, adm {adm:.2f}")


def _place_along(prev, make, gap: float) -> tuple[float, list]:
    """The y at which a new footprint ``make(y)``, moved up from overlapping ``prev`` (at prev's
    centre height), is ``gap`` from it: bisection, as the distance between two convex sets grows
    monotonically once they separate. Returns (y, footprint)."""
    lo = float(np.mean([p[1] for p in prev]))
    hi = lo + 10.0
    for _ in range(50):
        mid = (lo + hi) / 2
        if polygon_distance(prev, make(mid)) < gap:
            lo = mid
        else:
            hi = mid
    return hi, make(hi)


def _barrier(lay: _Layout, name: str, xb: float, y0: float, y1: float) -> list[dict]:
    """A row of rotated boxes across the hall at ``xb`` leaving 1-2 gaps of 0.9-1.3 m at random
    places; the rest of the row is closed (boxes overlap each other and the side walls)."""
    n_gaps = int(lay.rng.integers(1, 3))
    n_boxes = n_gaps + int(lay.rng.integers(1, 3))
    joints = ["gap"] * n_gaps + ["closed"] * (n_boxes - n_gaps)
    lay.rng.shuffle(joints)
    joints = list(joints) + ["end"]
    prev_name, prev_poly = "world/wall/right", _corners((xb, y0), 20.0, 0.15, 0.0)  # near part of the wall
    openings = []
    for k, joint in enumerate(joints):
        if joint == "end":
            break
        size = (lay.u(0.7, 1.6), lay.u(0.3, 0.6), lay.u(0.6, 1.2))
        yaw = 90.0 + lay.u(-30.0, 30.0)
        cx = xb + lay.u(-0.15, 0.15)

        def make(y, size=size, yaw=yaw, cx=cx):
            return _corners((cx, y), size[0], size[1], math.radians(yaw))
        if joint == "gap":
            gap = lay.u(*OPENING_RANGE_M)
            y, poly = _place_along(prev_poly, make, gap)
        else:
            y, poly = _place_along(prev_poly, make, 1e-3)
            y -= 0.15
            poly = make(y)
        box = lay.box(f"{name}_{k}", (cx, y), size, yaw)
        if joint == "gap":
            openings.append({"kind": "gap", "name": f"{name}_gap{len(openings)}", "side_a": [prev_name],
                             "side_b": [box], "center_m": [xb, y - size[0] / 2 - gap / 2]})
        prev_name, prev_poly = box, poly
    # close the rest of the row up to the far wall with a wall stub, or leave a last gap
    top = max(p[1] for p in prev_poly)
    rest = y1 - top
    gap = lay.u(*OPENING_RANGE_M)
    if rest > gap + 0.3:
        stub_len = rest - gap
        y_end = y1 - stub_len
        stub = lay.wall(f"{name}_stub", (xb, y1), (xb, y_end + 0.075), 0.15, 1.2)
        openings.append({"kind": "gap", "name": f"{name}_gap{len(openings)}", "side_a": [prev_name],
                         "side_b": [stub], "center_m": [xb, top + gap / 2]})
    elif rest > 0.0:   # down to the last box's centre: the stub surely overlaps it
        lay.wall(f"{name}_stub", (xb, y1), (xb, float(np.mean([p[1] for p in prev_poly]))), 0.15, 1.2)
    lay.openings.extend(openings)
    return openings


def _gaps(lay: _Layout) -> None:
    y0, y1, (length,), goal = _hall(lay, (4.0, 7.0), 1.0, 0.9, lambda: _free_length(lay, 8.0))
    n = 1 if length < 8.0 else int(lay.rng.integers(1, 3))
    slots = np.linspace(2.0, length - 1.8, n + 1)
    gaps = []
    for k in range(n):
        gaps += _barrier(lay, f"row{k}", lay.u(slots[k] + 0.6, slots[k + 1] - 0.6), y0, y1)
    _scatter(lay, int(lay.rng.integers(1, 4)), 0.8, length - 0.5, y0 + 0.3, y1 - 0.3, "box",
             [(0.0, 0.0), goal] + [tuple(g["center_m"]) for g in gaps])
    lay.notes.append(f"{n} rows of rotated boxes, {len(gaps)} gaps")


def _slope(lay: _Layout) -> None:
    y0, y1 = _band(lay, 2.5, 4.0, 0.8)
    x0 = -lay.u(0.8, 1.2)
    x1 = lay.u(1.0, 2.0)
    up = 1 if lay.chance(0.5) else -1
    deg1 = up * lay.u(5.0, 10.0)
    len1 = lay.u(3.0, 5.0)
    plateau = lay.u(1.5, 3.0)
    pts = [[x1, 0.0], [x1 + len1, len1 * math.tan(math.radians(deg1))]]
    pts.append([pts[-1][0] + plateau, pts[-1][1]])
    pieces = [(x1, x1 + len1)]
    budget = lay.max_length_m - pts[-1][0] - 1.5
    if budget >= 3.0 and lay.chance(0.6):
        deg2 = (-up if lay.chance(0.7) else up) * lay.u(5.0, 10.0)
        len2 = lay.u(3.0, min(5.0, budget))
        pts.append([pts[-1][0] + len2, pts[-1][1] + len2 * math.tan(math.radians(deg2))])
        pieces.append((pts[-2][0], pts[-1][0]))
    lay.profile = pts
    length = pts[-1][0] + lay.u(1.5, 2.5)
    goal = _goal(lay, length, y0, y1)
    lay.enclosure(x0, length + lay.u(0.8, 1.2), y0, y1)
    features = []
    for k, (a, b) in enumerate(pieces):
        size = lay.u(0.6, min(1.5, b - a - 1.0))
        x = lay.u(a + 0.3 + size / 2, b - 0.3 - size / 2)
        if lay.chance(0.5):
            o = _arch(lay, f"slope{k}_arch", x, y0, y1, size)
            features.append(f"arch adm {o['admissible_m']:.2f}")
            keep = tuple(o["center_m"])
        else:
            adm = lay.u(*LOW_ADMISSIBLE_RANGE_M)
            w = lay.u(1.2, y1 - y0)
            lay.overhangs.append({"name": f"slope{k}_slab", "center_m": [x, lay.u(y0 + w / 2, y1 - w / 2)],
                                  "size_m": [size, w], "clearance_m": adm + SENSOR_STACK_M, "thickness_m": 0.15})
            features.append(f"slab adm {adm:.2f}")
            keep = (x, (y0 + y1) / 2)
    _scatter(lay, 1, pts[1][0] + 0.2, pts[2][0] - 0.2, y0 + 0.3, y1 - 0.3, "plateau_box", [(0.0, 0.0), goal, keep])
    lay.notes.append(f"slopes {', '.join(f'{math.degrees(math.atan((q[1] - p[1]) / (q[0] - p[0]))):+.1f} deg' for p, q in zip(pts[:-1], pts[1:]) if q[1] != p[1])}; "
                     + ", ".join(features))


_BUILDERS = {"rooms": _rooms, "corridor": _corridor, "tunnel": _tunnel, "low_ceiling": _low_ceiling,
             "gaps": _gaps, "slope": _slope}


# ---------------------------------------------------------------------------------------- output

def _document(lay: _Layout, name: str, limit_s: float, extra: dict) -> dict:
    doc = {"name": name, "description": f"generated {lay.cls}: " + "; ".join(lay.notes),
           "time_limit_s": limit_s if limit_s > 0 else 120.0, "route_m": [[0.0, 0.0], list(lay.goal)]}
    if lay.profile:
        doc["ground"] = {"kind": "profile", "profile_m": lay.profile}
    doc["start"] = {"x_m": 0.0, "y_m": 0.0, "yaw_deg": 0.0}
    doc["goal"] = {"x_m": lay.goal[0], "y_m": lay.goal[1]}
    doc["map"] = {"x_range_m": list(lay.x_range), "y_range_m": list(lay.y_range)}
    doc.update(lay.tables())
    doc.update(extra)
    return _rounded(doc)


def _rounded(value):
    if isinstance(value, float):
        return round(value, 3) + 0.0
    if isinstance(value, dict):
        return {k: _rounded(v) for k, v in value.items() if v is not None}
    if isinstance(value, list):
        return [_rounded(v) for v in value]
    return value


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return f"{v:.3f}".rstrip("0").rstrip(".") if isinstance(v, float) and v != int(v) else f"{float(v):.1f}"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"no TOML for {v!r}")


def world_toml(doc: dict, header: list[str]) -> str:
    """The scenario document as TOML text (fixed key order, millimetre precision)."""
    lines = [f"# {h}" for h in header]
    for key, value in doc.items():
        if not isinstance(value, (dict, list)) or (isinstance(value, list) and not (value and isinstance(value[0], dict))):
            lines.append(f"{key} = {_toml_value(value)}")
    for key, value in doc.items():
        if isinstance(value, dict):
            lines += ["", f"[{key}]"] + [f"{k} = {_toml_value(v)}" for k, v in value.items()]
    for key, value in doc.items():
        if isinstance(value, list) and value and isinstance(value[0], dict):
            for item in value:
                lines += ["", f"[[{key}]]"] + [f"{k} = {_toml_value(v)}" for k, v in item.items()]
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class GeneratedWorld:
    name: str
    cls: str
    toml: str
    truth: dict


def generate_world(seed: int, index: int, cls: str, max_length_m: float = 14.0) -> GeneratedWorld:
    """World ``index`` of ``seed``: drawn until it passes the ground-truth check (module docstring)."""
    if cls not in _BUILDERS:
        raise ValueError(f"unknown world class {cls!r} (one of {', '.join(CLASSES)})")
    rng = np.random.default_rng([seed, index])
    name = f"{index:03d}_{cls}"
    reasons = []
    for attempt in range(MAX_ATTEMPTS):
        lay = _Layout(cls, rng, max_length_m)
        try:
            _BUILDERS[cls](lay)
            draft = _document(lay, name, 0.0, {})
            scenario = parse_scenario(tomllib.loads(world_toml(draft, [])), name)
            truth = check_world(scenario)
            openings = []
            for o in lay.openings:
                width = opening_width(scenario, o["side_a"], o["side_b"])
                if width < MIN_OPENING_M:
                    raise Unsolvable(f"opening {o['name']} is {width:.3f} m wide, under {MIN_OPENING_M:.2f} m")
                openings.append(_rounded({**o, "width_m": width}))
        except (Unsolvable, ScenarioError) as exc:
            reasons.append(str(exc))
            continue
        limit = time_limit_s(truth.shortest_path_m)
        doc = _document(lay, name, limit, {})
        header = [f"Generated by `hcnav worlds --seed {seed}` (world {index}, class {cls}, draw {attempt + 1}).",
                  f"Solvable on the ground truth: planning disc {truth.diameter_m:.2f} m, admissible height >= "
                  f"{truth.min_admissible_m:.2f} m; shortest path {truth.shortest_path_m:.2f} m (any-angle, "
                  f"{truth.resolution_m:g} m grid). Details: {name}.truth.json, docs/worlds.md."]
        text = world_toml(doc, header)
        sidecar = {"world": f"{name}.toml", "class": cls, "seed": seed, "index": index, "draw": attempt + 1,
                   "shortest_path_m": round(truth.shortest_path_m, 3),
                   "shortest_path_8conn_m": round(truth.shortest_path_8conn_m, 3),
                   "path_xy_m": [list(p) for p in truth.path_xy_m], "time_limit_s": limit,
                   "planning_diameter_m": truth.diameter_m, "min_admissible_m": round(truth.min_admissible_m, 3),
                   "min_opening_m": round(MIN_OPENING_M, 3), "resolution_m": truth.resolution_m,
                   "openings": openings, "description": doc["description"]}
        return GeneratedWorld(name, cls, text, sidecar)
    raise RuntimeError(f"world {index} ({cls}, seed {seed}): no solvable draw in {MAX_ATTEMPTS} attempts; "
                       f"last reasons: {reasons[-3:]}")


def generate(seed: int, count: int, out: Path, classes=CLASSES, max_length_m: float = 14.0,
             log=print) -> list[GeneratedWorld]:
    out.mkdir(parents=True, exist_ok=True)
    worlds = []
    for i in range(count):
        w = generate_world(seed, i, classes[i % len(classes)], max_length_m)
        (out / f"{w.name}.toml").write_text(w.toml)
        (out / f"{w.name}.truth.json").write_text(json.dumps(w.truth, indent=1) + "\n")
        log(f"{w.name}: shortest path {w.truth['shortest_path_m']:.2f} m, {len(w.truth['openings'])} openings, "
            f"draw {w.truth['draw']}; {w.truth['description']}")
        worlds.append(w)
    return worlds


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="hcnav worlds", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seed", type=int, required=True)
    parser.add_argument("--count", type=int, required=True)
    parser.add_argument("--out", required=True, help="folder for the scenario files")
    parser.add_argument("--classes", default=",".join(CLASSES), help=f"comma-separated, from {', '.join(CLASSES)}")
    parser.add_argument("--max-length", type=float, default=14.0,
                        help="longest start-to-goal distance along x in metres (default 14; at least 5)")
    args = parser.parse_args(argv)
    classes = tuple(c for c in args.classes.split(",") if c)
    bad = [c for c in classes if c not in CLASSES]
    if bad or not classes:
        parser.error(f"--classes: unknown {', '.join(bad) or '(none given)'}; choose from {', '.join(CLASSES)}")
    if args.count < 1:
        parser.error(f"--count must be >= 1, got {args.count}")
    if not (math.isfinite(args.max_length) and args.max_length >= 5.0):
        parser.error(f"--max-length must be >= 5 m, got {args.max_length}")
    try:
        generate(args.seed, args.count, Path(args.out), classes, args.max_length)
    except RuntimeError as exc:
        return fail("worlds", exc, 1)
    print(f"wrote {args.count} worlds to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
