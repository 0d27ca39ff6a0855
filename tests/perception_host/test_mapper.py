"""Mapper pipeline: stamps, timing, bad frames, grid JSON round trip, the `hcnav map` tool."""

import json
import math

import numpy as np
import pytest

from hcnav import map_tool
from messages import CellClass
from perception_host.config import PerceptionConfig
from perception_host.grid_json import grid_from_json_dict, grid_to_json_dict
from perception_host.mapper import Mapper
from synthetic_world import camera_pose, intrinsics, render_depth


def small_mapper():
    return Mapper(PerceptionConfig(extent_m=10.0, centre_xy_m=(3.0, 0.0), recentre_margin_m=0.0))


def test_grid_before_any_frame_is_unexplored():
    grid = small_mapper().grid()
    assert grid.shape == (100, 100) and grid.origin_xy_m == (-2.0, -5.0)
    assert np.all(grid.cell_class == CellClass.UNEXPLORED)
    assert np.all(np.isinf(grid.admissible_height_m)) and grid.stamp_s == 0.0


def test_grid_carries_the_newest_stamp_and_timing_is_kept():
    mapper = small_mapper()
    pose = camera_pose((0.0, 0.0, 1.2), 0.0, math.radians(15.0))
    depth = render_depth(pose, [((3.0, -1.0, 0.0), (3.5, 0.0, 0.8))])
    before = depth.copy()
    for stamp_s in (1.0, 1.5, 2.0):
        mapper.integrate(depth, *intrinsics(), pose, stamp_s=stamp_s)
    assert np.array_equal(depth, before)
    grid = mapper.grid()
    assert grid.stamp_s == 2.0 and np.any(grid.cell_class == CellClass.OBSTACLE)
    timing = mapper.timing()
    assert timing.frames == 3 and timing.grids == 1
    assert 0 < timing.integrate_p50_ms <= timing.integrate_max_ms
    assert timing.grid_last_ms > 0


def test_bad_frame_raises_and_leaves_the_map_unchanged():
    mapper = small_mapper()
    pose = camera_pose((0.0, 0.0, 1.2), 0.0, math.radians(15.0))
    mapper.integrate(render_depth(pose, []), *intrinsics(), pose, stamp_s=0.0)
    hits = mapper.voxel_map.hit_counts()
    with pytest.raises(ValueError, match="finite"):
        mapper.integrate(np.full((60, 106), np.nan, dtype=np.float32), *intrinsics(), pose, 1.0)
    with pytest.raises(ValueError, match="stamp_s"):
        mapper.integrate(render_depth(pose, []), *intrinsics(), pose, stamp_s=float("nan"))
    assert np.array_equal(mapper.voxel_map.hit_counts(), hits) and mapper.frames == 1


def test_grid_json_round_trip():
    mapper = small_mapper()
    pose = camera_pose((0.0, 0.0, 1.2), 0.0, math.radians(15.0))
    depth = render_depth(pose, [((3.0, -1.0, 0.0), (3.5, 0.0, 0.8)),
                                ((2.0, 0.5, 1.0), (3.0, 1.5, 1.1))])
    for i in range(3):
        mapper.integrate(depth, *intrinsics(), pose, stamp_s=float(i))
    grid = mapper.grid()
    doc = json.loads(json.dumps(grid_to_json_dict(grid, {"world": "test"})))
    back = grid_from_json_dict(doc)
    assert back.origin_xy_m == grid.origin_xy_m and back.stamp_s == grid.stamp_s
    assert np.array_equal(back.cell_class, grid.cell_class)
    finite = np.isfinite(grid.admissible_height_m)
    assert np.array_equal(np.isfinite(back.admissible_height_m), finite)
    assert np.allclose(back.admissible_height_m[finite], grid.admissible_height_m[finite], atol=1e-4)
    assert doc["meta"] == {"world": "test"}
    with pytest.raises(ValueError, match="format"):
        grid_from_json_dict({**doc, "version": 2})
    with pytest.raises(ValueError, match="rows x cols"):
        grid_from_json_dict({**doc, "rows": 3})


def test_map_tool_writes_json_and_png(tmp_path, capsys):
    code = map_tool.main(["height_constrained", "--path", "2.0,0.0", "3.0,0.0", "--out",
                          str(tmp_path), "--spacing", "0.25"])
    assert code == 0
    doc = json.loads((tmp_path / "height_constrained_grid.json").read_text())
    grid = grid_from_json_dict(doc)
    assert doc["meta"]["path_xy_m"] == [[2.0, 0.0], [3.0, 0.0]] and doc["meta"]["frames"] == 5
    assert np.any(grid.cell_class == CellClass.HEIGHT_CONSTRAINED)  # the arch ahead
    png = (tmp_path / "height_constrained_grid.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    assert "frame 5/5" in capsys.readouterr().out


def test_map_tool_rejects_unknown_worlds_and_short_paths(tmp_path, capsys):
    assert map_tool.main(["no_such_world", "--out", str(tmp_path)]) == 2
    assert "no scenario" in capsys.readouterr().err
    assert map_tool.main(["maze_2d", "--path", "1,1", "--out", str(tmp_path)]) == 2
    with pytest.raises(SystemExit):
        map_tool.main(["maze_2d", "--path", "1;1", "2,2"])
