"""hcnav worlds: determinism, every class, every world solvable with openings >= planning diameter + 0.2 m."""

import json
import math

import numpy as np
import pytest

from hcnav.world_check import MIN_ADMISSIBLE_M, MIN_OPENING_M, PLANNING_DIAMETER_M, check_world, opening_width
from hcnav.worlds_gen import CLASSES, generate, time_limit_s
from simworld.worlds import SENSOR_STACK_M, load_scenario, scenario_solids

SEED = 7
COUNT = 2 * len(CLASSES)


@pytest.fixture(scope="module")
def world_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("worlds")
    generate(SEED, COUNT, out, log=lambda *_: None)
    return out


def _worlds(folder):
    for path in sorted(folder.glob("*.toml")):
        yield path, load_scenario(path), json.loads(path.with_suffix(".truth.json").read_text())


def test_same_seed_gives_the_same_bytes_and_another_seed_other_worlds(world_dir, tmp_path):
    again = tmp_path / "again"
    generate(SEED, COUNT, again, log=lambda *_: None)
    names = sorted(p.name for p in world_dir.iterdir())
    assert names == sorted(p.name for p in again.iterdir())
    assert len(names) == 2 * COUNT  # a scenario and its truth sidecar per world
    for name in names:
        assert (world_dir / name).read_bytes() == (again / name).read_bytes(), name
    other = tmp_path / "other"
    generate(SEED + 1, 2, other, log=lambda *_: None)
    assert (other / "000_rooms.toml").read_bytes() != (world_dir / "000_rooms.toml").read_bytes()


def test_every_class_is_produced_with_its_feature(world_dir):
    seen = {}
    for _, scenario, truth in _worlds(world_dir):
        seen.setdefault(truth["class"], []).append(scenario)
    assert set(seen) == set(CLASSES)
    for s in seen["rooms"]:
        assert s.doors and all(d.yaw_rad == pytest.approx(math.pi / 2) for d in s.doors)
    for s in seen["corridor"]:
        assert any(o.posts for o in s.overhangs)
    for s in seen["tunnel"]:
        assert max(o.size_m[0] for o in s.overhangs if o.posts) >= 3.0
    for s in seen["low_ceiling"]:
        slab = next(o for o in s.overhangs if not o.posts)
        assert 2.0 <= slab.size_m[0] <= 8.5
        assert MIN_ADMISSIBLE_M <= slab.clearance_m - SENSOR_STACK_M <= 0.95
    for s in seen["gaps"]:
        assert any(abs(math.sin(2 * b.yaw_rad)) > 0.05 for b in s.boxes)  # rotated, not axis-aligned
    for s in seen["slope"]:
        prof = np.asarray(s.ground.profile_m)
        slopes = np.degrees(np.arctan(np.diff(prof[:, 1]) / np.diff(prof[:, 0])))
        assert np.abs(slopes).max() >= 5.0 - 1e-6 and np.abs(slopes).max() <= 10.0 + 1e-6


def test_leaves_lintels_and_slabs_all_occur_over_a_larger_set(tmp_path):
    generate(3, 8, tmp_path, classes=("rooms",), log=lambda *_: None)
    doors = [d for _, s, _ in _worlds(tmp_path) for d in s.doors]
    assert any(d.leaf for d in doors) and any(not d.leaf for d in doors)
    assert any(d.height_m - SENSOR_STACK_M < 1.0 for d in doors)  # a low lintel
    slabs = [o for _, s, _ in _worlds(tmp_path) for o in s.overhangs]
    assert slabs and all(o.clearance_m - SENSOR_STACK_M >= MIN_ADMISSIBLE_M for o in slabs)


def test_every_world_loads_and_is_solvable_as_recorded(world_dir):
    for path, scenario, truth in _worlds(world_dir):
        result = check_world(scenario)
        assert result.shortest_path_m == pytest.approx(truth["shortest_path_m"], abs=1e-3), path.name
        straight = math.dist((scenario.start.x_m, scenario.start.y_m), scenario.goal_xy_m)
        assert straight - 1e-6 <= result.shortest_path_m <= result.shortest_path_8conn_m + 1e-6
        assert scenario.time_limit_s == pytest.approx(time_limit_s(truth["shortest_path_m"]))
        assert truth["planning_diameter_m"] == pytest.approx(PLANNING_DIAMETER_M)


def test_openings_are_at_least_0_2_m_wider_than_the_planning_diameter(world_dir):
    count = 0
    for path, scenario, truth in _worlds(world_dir):
        for o in truth["openings"]:
            width = opening_width(scenario, o["side_a"], o["side_b"])
            assert width == pytest.approx(o["width_m"], abs=1e-3)
            assert width >= PLANNING_DIAMETER_M + 0.2, f"{path.name}: {o['name']} {width:.3f} m"
            if o["kind"] in ("door", "arch"):
                assert width <= 1.3 + 1e-6
            count += 1
    assert count >= len(CLASSES)


def test_doorways_and_gaps_are_not_on_a_half_metre_grid(world_dir):
    edges = []
    for _, scenario, truth in _worlds(world_dir):
        solids = {s.name: s for s in scenario_solids(scenario)}
        for o in truth["openings"]:
            if o["kind"] in ("door", "gap"):
                edges += [p[1] for n in o["side_b"] for p in solids[n].footprint_xy_m]
    frac = np.mod(np.asarray(edges), 0.5)
    assert len(frac) > 8 and np.std(frac) > 0.08  # spread over the cell, not stuck at one offset


def test_an_unsolvable_draw_is_redrawn_and_a_world_that_never_passes_fails_clearly(monkeypatch):
    import hcnav.worlds_gen as wg
    from hcnav.world_check import Unsolvable

    first = wg.generate_world(SEED, 0, "corridor")
    assert first.truth["draw"] == 1
    calls = []
    real = wg.check_world

    def fail_first(scenario):
        calls.append(scenario.name)
        if len(calls) == 1:
            raise Unsolvable("goal not reachable: (test)")
        return real(scenario)

    monkeypatch.setattr(wg, "check_world", fail_first)
    second = wg.generate_world(SEED, 0, "corridor")
    assert second.truth["draw"] == 2 and second.toml != first.toml
    assert "draw 2" in second.toml.splitlines()[0]

    def never(scenario):
        raise Unsolvable("goal not reachable: (always)")

    monkeypatch.setattr(wg, "check_world", never)
    with pytest.raises(RuntimeError, match=r"world 0 \(corridor, seed 7\): no solvable draw in 50 attempts.*always"):
        wg.generate_world(SEED, 0, "corridor")
