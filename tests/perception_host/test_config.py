"""PerceptionConfig validation and dict loading."""

import dataclasses

import pytest

from perception_host.config import PerceptionConfig


def test_defaults_follow_the_paper():
    cfg = PerceptionConfig()
    assert (cfg.voxel_size_m, cfg.cell_size_m, cfg.extent_m) == (0.1, 0.1, 20.0)
    assert (cfg.min_depth_m, cfg.max_depth_m) == (0.3, 6.0)
    assert (cfg.obstacle_below_m, cfg.free_from_m, cfg.sensor_stack_m) == (0.7, 1.0, 0.25)
    assert cfg.voxels_per_cell == 1 and cfg.cells_per_side == 200 and cfg.voxel_levels == 40
    paper = PerceptionConfig(cell_size_m=0.5)  # the paper's grid, still available
    assert paper.voxels_per_cell == 5 and paper.cells_per_side == 40


def test_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        PerceptionConfig().voxel_size_m = 0.2


def test_from_dict_round_trips_and_converts_lists():
    cfg = PerceptionConfig.from_dict({"extent_m": 10.0, "terrain_profile": [[0, 0], [4, 0.7]],
                                      "centre_xy_m": [3, 0]})
    assert cfg.extent_m == 10.0
    assert cfg.terrain_profile == ((0.0, 0.0), (4.0, 0.7))
    assert cfg.centre_xy_m == (3.0, 0.0)


def test_from_dict_rejects_unknown_keys():
    with pytest.raises(ValueError, match="voxel_size"):
        PerceptionConfig.from_dict({"voxel_size": 0.1})


@pytest.mark.parametrize("kwargs, fragment", [
    ({"voxel_size_m": 0.0}, "voxel_size_m"),
    ({"cell_size_m": 0.45}, "whole number of voxels"),
    ({"extent_m": 20.25}, "whole number of cells"),
    ({"cell_size_m": 0.5, "extent_m": 20.2}, "whole number of cells"),
    ({"gap_fill_m": -0.1}, "gap_fill_m"),
    ({"overhang_min_m": float("nan")}, "overhang_min_m"),
    ({"z_max_m": 3.05}, "z band"),
    ({"min_depth_m": 7.0}, "min_depth_m"),
    ({"outlier_method": "median"}, "outlier_method"),
    ({"outlier_neighbors": 0}, "outlier_neighbors"),
    ({"occupied_ratio": 0.0}, "occupied_ratio"),
    ({"count_cap": 3}, "count_cap"),
    ({"obstacle_below_m": 1.2}, "obstacle_below_m"),
    ({"explored_fraction": 0.0}, "explored_fraction"),
    ({"recentre_margin_m": 10.0}, "recentre_margin_m"),
    ({"terrain_profile": ((0.0, 0.0), (0.0, 1.0))}, "increase"),
    ({"terrain_profile": ()}, "at least one"),
    ({"terrain_profile": ((0.0, float("nan")),)}, "non-finite"),
    ({"centre_xy_m": (1.0, float("inf"))}, "centre_xy_m"),
])
def test_bad_values_raise_with_the_value(kwargs, fragment):
    with pytest.raises(ValueError, match=fragment):
        PerceptionConfig(**kwargs)
