"""Scenario files: loading, strict validation, MuJoCo compilation, slope geometry, routes."""

from __future__ import annotations

import copy
import dataclasses
import math
import tomllib
from pathlib import Path

import mujoco
import numpy as np
import pytest

from simworld.worlds import (ScenarioError, flat_scenario, load_scenario, parse_scenario, scenario_solids,
                             terrain_height, terrain_profile)
from simworld.worlds import world_model

REPO = Path(__file__).resolve().parents[2]
PAPER_SCENARIOS = ("sim_validation", "maze_2d", "height_constrained", "multiple_arches",
                   "obstructed_door", "slopes")
ALL_FILES = sorted((REPO / "scenarios").glob("**/*.toml"))
ROUTE_CLEARANCE_M = 0.5


def geom_names(model) -> list[str]:
    return [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, i) for i in range(model.ngeom)]


def base_table() -> dict:
    return {
        "name": "t", "route_m": [[0.0, 0.0], [5.0, 0.0]], "goal": {"x_m": 5.0, "y_m": 0.0},
        "map": {"x_range_m": [-1.0, 6.0], "y_range_m": [-3.0, 3.0]},
        "boxes": [{"name": "a", "center_m": [3.0, 2.0], "size_m": [0.5, 0.5, 1.0]},
                  {"name": "b", "center_m": [3.0, -2.0], "size_m": [0.5, 1.0, 1.0]}],
        "overhangs": [{"name": "arch", "center_m": [2.0, 0.0], "size_m": [1.0, 1.5],
                       "clearance_m": 1.0, "posts": True}],
    }


def test_paper_scenarios_are_shipped():
    names = {p.stem for p in (REPO / "scenarios").glob("*.toml")}
    assert set(PAPER_SCENARIOS) <= names
    assert (REPO / "scenarios/test/overhang.toml") in ALL_FILES


@pytest.mark.parametrize("path", ALL_FILES, ids=lambda p: p.stem)
def test_every_scenario_loads_and_compiles(path):
    scenario = load_scenario(path)
    model, _ = world_model(scenario)
    names = geom_names(model)
    assert all(n == "ground" or n.startswith(("ground/", "world/")) for n in names)
    assert set(model.geom_group) == {0}
    solids = scenario_solids(scenario)
    assert {s.name for s in solids} <= set(names)
    assert len(names) == len(solids) + sum(n.startswith("ground") for n in names)
    assert model.nlight == 1
    # docs/design.md §2: the world origin is the start, on flat ground
    assert (scenario.start.x_m, scenario.start.y_m) == (0.0, 0.0)
    assert terrain_height(scenario, 0.0) == 0.0
    assert terrain_height(scenario, -0.5) == terrain_height(scenario, 0.5) == 0.0


@pytest.mark.parametrize("name", PAPER_SCENARIOS)
def test_route_runs_start_to_goal_clear_of_ground_obstacles(name):
    scenario = load_scenario(REPO / "scenarios" / f"{name}.toml")
    route = np.asarray(scenario.route_m)
    assert np.allclose(route[0], [scenario.start.x_m, scenario.start.y_m])
    assert np.allclose(route[-1], scenario.goal_xy_m)
    samples = np.concatenate([a + np.linspace(0, 1, 200)[:, None] * (b - a)
                              for a, b in zip(route[:-1], route[1:])])
    for solid in scenario_solids(scenario):
        if solid.role != "ground_obstacle":
            continue
        assert _distance_to_polygon(samples, solid.footprint_xy_m).min() >= ROUTE_CLEARANCE_M - 1e-9, \
            solid.name


def _distance_to_polygon(points: np.ndarray, poly) -> np.ndarray:
    """Distance from points outside a convex polygon to it (0 inside is not needed here)."""
    out = np.full(len(points), np.inf)
    poly = np.asarray(poly)
    for a, b in zip(poly, np.roll(poly, -1, axis=0)):
        ab = b - a
        t = np.clip((points - a) @ ab / (ab @ ab), 0.0, 1.0)
        out = np.minimum(out, np.linalg.norm(points - (a + t[:, None] * ab), axis=1))
    return out


def test_paper_dimensions():
    hc = load_scenario(REPO / "scenarios/height_constrained.toml")
    (arch,) = hc.overhangs
    assert arch.clearance_m - 0.25 == pytest.approx(0.75)
    assert arch.size_m == (1.5, 1.0)
    assert math.dist(hc.goal_xy_m, (hc.start.x_m, hc.start.y_m)) == pytest.approx(8.0)
    arches = load_scenario(REPO / "scenarios/multiple_arches.toml")
    assert sorted(o.clearance_m - 0.25 for o in arches.overhangs) == pytest.approx([0.75, 0.85])
    assert arches.boxes[0].size_m[:2] == (0.5, 0.5)
    maze = load_scenario(REPO / "scenarios/maze_2d.toml")
    assert [b.size_m[:2] for b in maze.boxes] == [(0.5, 1.0)] * 3
    slopes = load_scenario(REPO / "scenarios/slopes.toml")
    profile = np.asarray(terrain_profile(slopes))
    slopes_deg = np.degrees(np.arctan(np.diff(profile[:, 1]) / np.diff(profile[:, 0])))
    assert slopes_deg == pytest.approx([10.0, 0.0, -10.0], abs=1e-3)
    assert np.diff(profile[:, 0]) == pytest.approx([4.0, 2.0, 4.0])
    assert slopes.goal_xy_m[0] == pytest.approx(13.5)
    assert len(slopes.overhangs) == 2 and len(slopes.boxes) == 1


def test_flat_scenario_is_empty_flat_world():
    scenario = flat_scenario()
    model, _ = world_model(scenario)
    assert geom_names(model) == ["ground"]
    assert terrain_profile(scenario) == [[0.0, 0.0]]
    assert terrain_height(scenario, 3.0, -2.0) == 0.0


def _ray_down(model, data, x, y) -> tuple[float, str]:
    geomid = np.zeros(1, dtype=np.int32)
    dist = mujoco.mj_ray(model, data, np.array([x, y, 10.0]), np.array([0.0, 0.0, -1.0]),
                         np.array([1, 0, 0, 0, 0, 0], np.uint8), 1, -1, geomid)
    return 10.0 - dist, mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, int(geomid[0]))


def test_slope_ground_surface_matches_terrain_height():
    scenario = load_scenario(REPO / "scenarios/slopes.toml")
    ground_only = dataclasses.replace(scenario, boxes=(), walls=(), overhangs=(), doors=())
    model, data = world_model(ground_only)
    for x in np.linspace(-20.0, 30.0, 201):
        for y in (-15.0, 0.3, 7.0):
            z, name = _ray_down(model, data, x, y)
            assert name.startswith("ground/segment_"), (x, name)
            assert z == pytest.approx(terrain_height(scenario, x, y), abs=1e-6), x


def test_slab_on_slope_keeps_constant_clearance():
    scenario = load_scenario(REPO / "scenarios/slopes.toml")
    model, data = world_model(scenario)
    geomid = np.zeros(1, dtype=np.int32)
    for arch in scenario.overhangs:
        for dx in (-0.45, 0.0, 0.45):
            x = arch.center_m[0] + dx
            ground = terrain_height(scenario, x)
            dist = mujoco.mj_ray(model, data, np.array([x, 0.0, ground + 0.01]),
                                 np.array([0.0, 0.0, 1.0]), None, 1, -1, geomid)
            assert dist + 0.01 == pytest.approx(arch.clearance_m, abs=1e-6)


def test_arch_underside_at_clearance_on_flat_ground():
    scenario = load_scenario(REPO / "scenarios/test/overhang.toml")
    model, data = world_model(scenario)
    geomid = np.zeros(1, dtype=np.int32)
    dist = mujoco.mj_ray(model, data, np.array([2.0, 0.0, 0.5]), np.array([0.0, 0.0, 1.0]),
                         None, 1, -1, geomid)
    assert dist + 0.5 == pytest.approx(1.0)
    assert mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, int(geomid[0])) == \
        "world/overhang/slab"


def test_door_leaf_opens_to_the_requested_side():
    scenario = load_scenario(REPO / "scenarios/obstructed_door.toml")
    leaf = next(s for s in scenario_solids(scenario) if s.name.endswith("/leaf"))
    corners = np.asarray(leaf.footprint_xy_m)
    # hinged on the +x jamb (x = 8.6 m), opened 90 degrees into the corridor (+y)
    assert corners[:, 0].mean() == pytest.approx(8.6, abs=0.03)
    assert corners[:, 1].min() == pytest.approx(2.0, abs=0.05)
    assert corners[:, 1].max() == pytest.approx(3.2, abs=0.05)


@pytest.mark.parametrize("mutate, field", [
    (lambda t: t.update(colour="red"), "colour"),
    (lambda t: t["boxes"][1].update(mass_kg=3.0), "boxes[1].mass_kg"),
    (lambda t: t["boxes"][1].update(size_m=[0.5, "wide", 1.0]), "boxes[1].size_m[1]"),
    (lambda t: t["boxes"][0].update(size_m=[0.5, -0.5, 1.0]), "boxes[0].size_m[1]"),
    (lambda t: t["boxes"][0].update(size_m=[0.5, 0.5]), "boxes[0].size_m"),
    (lambda t: t["overhangs"][0].update(clearance_m=float("nan")), "overhangs[0].clearance_m"),
    (lambda t: t["overhangs"][0].update(posts="yes"), "overhangs[0].posts"),
    (lambda t: t["goal"].update(x_m=True), "goal.x_m"),
    (lambda t: t.pop("goal"), "goal"),
    (lambda t: t["map"].update(x_range_m=[3.0, 1.0]), "map.x_range_m"),
    (lambda t: t.update(ground={"kind": "hilly"}), "ground.kind"),
    (lambda t: t.update(ground={"kind": "profile", "profile_m": [[1.0, 0.0], [1.0, 1.0]]}),
     "ground.profile_m[1][0]"),
    (lambda t: t.update(start={"x_m": 3.0, "y_m": 2.0}), "start"),
    (lambda t: t.update(start={"x_m": 3.0, "y_m": 1.65}), "start"),
    (lambda t: t.update(route_m=[[0.0, 0.0], [3.0, -2.0]]), "route_m[1]"),
    (lambda t: t["boxes"][1].update(name="a"), "boxes[1].name"),
    (lambda t: t.update(time_limit_s=-5.0), "time_limit_s"),
])
def test_invalid_scenario_names_the_field(mutate, field):
    table = copy.deepcopy(base_table())
    parse_scenario(copy.deepcopy(table))  # the base is valid
    mutate(table)
    with pytest.raises(ScenarioError) as err:
        parse_scenario(table, source="bad.toml")
    assert f"bad.toml: {field}:" in str(err.value)


def test_invalid_file_names_file_and_field(tmp_path):
    text = (REPO / "scenarios/maze_2d.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("size_m = [0.5, 1.0, 1.0]", "size_m = [0.5, nan, 1.0]", 1))
    with pytest.raises(ScenarioError, match=r"bad.toml: boxes\[0\].size_m\[1\]: must be finite"):
        load_scenario(bad)
    bad.write_text("name = [")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(bad)
    with pytest.raises(ScenarioError, match="file not found"):
        load_scenario(tmp_path / "missing.toml")


def test_overhang_across_slope_breakpoint_is_rejected():
    table = base_table()
    table["ground"] = {"kind": "profile", "profile_m": [[1.8, 0.0], [5.0, 0.5]]}
    with pytest.raises(ScenarioError, match=r"overhangs\[0\].center_m"):
        parse_scenario(table)


def test_round_trip_of_a_shipped_file_through_tomllib_is_equal():
    path = REPO / "scenarios/obstructed_door.toml"
    assert parse_scenario(tomllib.loads(path.read_text()), source=str(path)) == load_scenario(path)


def test_direct_construction_is_checked_too():
    from simworld.worlds import Box, Overhang, Scenario

    with pytest.raises(ScenarioError, match=r"Box.size_m: must be > 0"):
        Box("b", (1.0, 0.0), (0.5, -0.5, 1.0))
    with pytest.raises(ScenarioError, match=r"Overhang.clearance_m: must be finite"):
        Overhang("o", (1.0, 0.0), (1.0, 1.0), float("nan"))
    with pytest.raises(ScenarioError, match=r"Scenario.time_limit_s"):
        Scenario("s", time_limit_s=0.0)
