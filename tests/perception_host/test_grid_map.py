"""2.5D grid from synthetic depth sweeps: obstacles, overhangs, unexplored space, slopes."""

import math
from pathlib import Path

import numpy as np
import pytest

from messages import CellClass
from messages.grid import GridMapData, OutsideMap
from perception_host.config import PerceptionConfig
from perception_host.grid_map import classify
from perception_host.mapper import Mapper
from synthetic_world import camera_pose, intrinsics, render_depth

TILT_RAD = math.radians(15.0)
SLOPE_PROFILE = ((1.0, 0.0), (5.0, 4.0 * math.tan(math.radians(10.0))))


def sweep(boxes, xs, profile=((0.0, 0.0),), y_m=0.0, camera_height_m=1.2, noise_std_m=0.0,
          **config):
    cfg = PerceptionConfig(**{"extent_m": 10.0, "centre_xy_m": (3.0, 0.0),
                              "recentre_margin_m": 0.0, **config})
    mapper = Mapper(cfg)
    fx, fy, cx, cy = intrinsics()
    rng = np.random.default_rng(7)
    ground = np.interp(xs, [p[0] for p in profile], [p[1] for p in profile])
    for i, (x, z_g) in enumerate(zip(xs, ground)):
        pose = camera_pose((x, y_m, z_g + camera_height_m), 0.0, TILT_RAD)
        depth = render_depth(pose, boxes, profile, noise_std_m=noise_std_m, rng=rng)
        mapper.integrate(depth, fx, fy, cx, cy, pose, stamp_s=i / 30.0)
    return mapper.grid()


def cells_inside(grid: GridMapData, x_lo, x_hi, y_lo, y_hi):
    """(rows, cols) of the cells lying entirely inside the rectangle."""
    r = grid.resolution_m
    x0, y0 = grid.origin_xy_m
    cols = np.arange(int(math.ceil((x_lo - x0) / r - 1e-9)), int(math.floor((x_hi - x0) / r + 1e-9)))
    rows = np.arange(int(math.ceil((y_lo - y0) / r - 1e-9)), int(math.floor((y_hi - y0) / r + 1e-9)))
    return np.ix_(rows, cols)


def test_classify_thresholds_and_precedence():
    cfg = PerceptionConfig()
    heights = np.array([[0.68, 0.7, 0.99, 1.0, np.inf, 0.3, 0.8, 0.692, 0.689]], dtype=np.float32)
    explored = np.array([[True, True, True, True, True, False, False, True, True]])
    # 0.692: within the 1 cm measurement tolerance of the 0.7 m threshold, still passable
    assert classify(heights, explored, cfg).tolist() == [[3, 2, 2, 1, 1, 3, 0, 2, 3]]


def test_box_yields_obstacle_cells_and_the_floor_is_free():
    grid = sweep([((3.0, -1.0, 0.0), (3.5, 0.0, 0.8))], np.arange(-0.5, 1.5, 0.1))
    box = grid.cell_class[cells_inside(grid, 3.0, 3.5, -1.0, 0.0)]
    assert box.size == 50 and np.all(box == CellClass.OBSTACLE)  # 0.1 m cells
    floor = grid.cell_class[cells_inside(grid, 1.0, 2.5, -1.0, 1.0)]
    assert np.all(floor == CellClass.FREE)


def test_slab_at_one_metre_is_height_constrained_at_0_75():
    # camera of a crouched robot (pelvis 0.65 m + 0.25 m sensor stack), below the slab
    grid = sweep([((3.5, -0.5, 1.0), (4.5, 0.5, 1.1))], np.arange(-0.5, 3.0, 0.1),
                 camera_height_m=0.9)
    under = cells_inside(grid, 3.5, 4.5, -0.5, 0.5)
    assert np.all(grid.cell_class[under] == CellClass.HEIGHT_CONSTRAINED)
    assert np.all(np.abs(grid.admissible_height_m[under] - 0.75) <= 0.03), \
        grid.admissible_height_m[under]
    beside = grid.cell_class[cells_inside(grid, 2.0, 3.5, -1.0, 1.0)]
    assert np.all(beside == CellClass.FREE)


def test_high_ceiling_cells_are_free_with_finite_height():
    grid = sweep([((3.5, -0.5, 1.4), (4.5, 0.5, 1.5))], np.arange(-0.5, 1.5, 0.1))
    under = cells_inside(grid, 3.5, 4.5, -0.5, 0.5)
    # free where explored (the far end, 3 m away, is partly unexplored at 0.1 m), never lower
    classes, heights = grid.cell_class[under], grid.admissible_height_m[under]
    assert np.all(np.isin(classes, (CellClass.FREE, CellClass.UNEXPLORED)))
    assert np.mean(classes == CellClass.FREE) >= 0.7
    # the camera below sees most of the underside (0.1 m cells); what it sees is measured
    explored = classes != CellClass.UNEXPLORED
    assert np.isfinite(heights).mean() >= 0.6
    assert np.all(np.abs(heights[explored & np.isfinite(heights)] - 1.15) <= 0.06)
    # an unexplored cell reports what the free space seen there allows, never more than the truth
    assert np.all(heights[~explored & np.isfinite(heights)] <= 1.15 + 0.06)


def test_unseen_cells_are_unexplored():
    wall = ((3.0, -3.0, 0.0), (3.2, 3.0, 2.0))
    grid = sweep([wall], np.arange(-0.5, 1.0, 0.1))
    behind = grid.cell_class[cells_inside(grid, 3.5, 8.0, -2.0, 2.0)]
    assert np.all(behind == CellClass.UNEXPLORED)
    behind_camera = grid.cell_class[cells_inside(grid, -2.0, -1.0, -1.0, 1.0)]
    assert np.all(behind_camera == CellClass.UNEXPLORED)
    assert np.all(np.isinf(grid.admissible_height_m[cells_inside(grid, 3.5, 8.0, -2.0, 2.0)]))


def test_slope_is_ground_with_the_terrain_profile():
    xs = np.arange(-0.5, 3.0, 0.1)
    grid = sweep([], xs, profile=SLOPE_PROFILE, terrain_profile=SLOPE_PROFILE)
    seen = grid.cell_class != CellClass.UNEXPLORED
    slope_cells = cells_inside(grid, 1.0, 5.0, -1.0, 1.0)
    assert np.all(grid.cell_class[slope_cells] == CellClass.FREE)
    assert seen.sum() > 60 and not np.any(grid.cell_class == CellClass.OBSTACLE)


def test_slope_without_the_profile_looks_like_an_obstacle():
    xs = np.arange(-0.5, 3.0, 0.1)
    grid = sweep([], xs, profile=SLOPE_PROFILE)
    assert np.any(grid.cell_class[cells_inside(grid, 2.5, 5.0, -1.0, 1.0)] == CellClass.OBSTACLE)


def test_arch_on_a_slope_keeps_its_height_above_the_local_ground():
    x_lo, x_hi = 3.0, 4.0
    z_lo = float(np.interp(x_lo, *zip(*SLOPE_PROFILE)))
    slab = ((x_lo, -0.5, z_lo + 1.0 + (x_hi - x_lo) * math.tan(math.radians(10.0))),
            (x_hi, 0.5, z_lo + 1.3 + (x_hi - x_lo) * math.tan(math.radians(10.0))))
    grid = sweep([slab], np.arange(-0.5, 1.5, 0.1), profile=SLOPE_PROFILE,
                 terrain_profile=SLOPE_PROFILE)
    under = cells_inside(grid, x_lo, x_hi, -0.5, 0.5)
    assert np.all(grid.cell_class[under] != CellClass.OBSTACLE)
    assert not np.any(grid.cell_class == CellClass.OBSTACLE)


def test_noise_adds_no_spurious_obstacles_on_open_floor():
    # box edges off the cell boundaries: it touches exactly the cells x 3.1-3.4, y -0.9 to -0.1
    box = ((3.12, -0.88, 0.0), (3.38, -0.12, 0.8))
    grid = sweep([box], np.arange(-0.5, 1.5, 0.1), noise_std_m=0.01)  # D435-like: 1 cm at 2 m
    touched = np.zeros(grid.shape, dtype=bool)
    touched[cells_inside(grid, 3.1, 3.4, -0.9, -0.1)] = True
    free = grid.cell_class == CellClass.FREE
    obstacle = grid.cell_class == CellClass.OBSTACLE
    assert free.sum() > 60
    assert np.all(obstacle[touched])
    assert np.sum(obstacle & ~touched) <= 0.01 * free.sum()


def test_grid_data_validates_shapes_and_values():
    good = dict(origin_xy_m=(0.0, 0.0), resolution_m=0.5,
                admissible_height_m=np.full((2, 3), np.inf, dtype=np.float32),
                cell_class=np.zeros((2, 3), dtype=np.uint8), stamp_s=0.0)
    grid = GridMapData(**good)
    assert grid.cell_of((1.2, 0.7)) == (1, 2)
    with pytest.raises(OutsideMap):
        grid.cell_of((-0.1, 0.0))
    assert tuple(grid.cell_center((1, 2))) == (1.25, 0.75)
    with pytest.raises(ValueError, match="cell_class"):
        GridMapData(**{**good, "cell_class": np.zeros((3, 2), dtype=np.uint8)})
    with pytest.raises(ValueError, match="finite or"):
        GridMapData(**{**good, "admissible_height_m": np.full((2, 3), np.nan, dtype=np.float32)})
    with pytest.raises(ValueError, match="resolution_m"):
        GridMapData(**{**good, "resolution_m": 0.0})


@pytest.mark.parametrize("edge_spill_factor, spill_expected", [(0.75, False), (0.0, True)])
def test_noisy_face_on_a_cell_edge_does_not_spill_into_the_free_cell(edge_spill_factor,
                                                                     spill_expected):
    box = ((3.0, -0.9, 0.0), (3.4, -0.1, 0.8))  # front face exactly on the x = 3.0 cell edge
    grid = sweep([box], np.arange(-0.5, 1.5, 0.1), noise_std_m=0.01,
                 edge_spill_factor=edge_spill_factor)
    assert np.all(grid.cell_class[cells_inside(grid, 3.0, 3.4, -0.9, -0.1)] == CellClass.OBSTACLE)
    front = grid.cell_class[cells_inside(grid, 2.9, 3.0, -0.9, -0.1)]  # the column before the face
    assert np.any(front == CellClass.OBSTACLE) == spill_expected


def test_surface_seen_only_from_above_is_an_obstacle_until_the_space_below_is_seen():
    from perception_host.depth_cloud import DepthCloud
    from perception_host.grid_map import build_grid
    from perception_host.voxel_map import VoxelMap

    cfg = PerceptionConfig(extent_m=10.0, centre_xy_m=(3.0, 0.0), recentre_margin_m=0.0)
    vmap = VoxelMap(cfg)
    xs, ys = np.meshgrid(np.arange(2.02, 2.5, 0.04), np.arange(0.02, 0.5, 0.04))
    top = np.stack([xs.ravel(), ys.ravel(), np.full(xs.size, 1.0)], axis=1)
    none = np.zeros((0, 3))
    for _ in range(3):  # looked at from above only
        vmap.integrate(DepthCloud(np.array([0.25, 0.25, 2.5]), top, none))
    cell = build_grid(vmap, 0.0).cell_of((2.25, 0.25))
    assert build_grid(vmap, 0.0).cell_class[cell] == CellClass.OBSTACLE

    zs, ys2 = np.meshgrid(np.arange(0.05, 1.0, 0.02), np.arange(-0.2, 0.7, 0.02))
    wall = np.stack([np.full(zs.size, 4.0), ys2.ravel(), zs.ravel()], axis=1)

    def pass_under(heights_m):  # rays pass under the surface to a wall behind
        for height_m in heights_m:
            for y_m in (0.05, 0.25, 0.45):
                for _ in range(2):
                    vmap.integrate(DepthCloud(np.array([0.25, y_m, height_m]), wall, none))
        return build_grid(vmap, 0.0)

    patch = (slice(cell[0] - 2, cell[0] + 3), slice(cell[1] - 2, cell[1] + 3))  # the 0.5 m patch
    # free space seen up to about 0.95 m only (within 5 cm of the surface only where rays rise
    # toward the wall near the patch's far edge): no column reports more than the surface, and a
    # column not seen from below takes the nearest underside seen from below of the same patch
    grid = pass_under((0.3, 0.5, 0.7, 0.9))
    assert np.all(grid.admissible_height_m[patch] <= 0.75 + 0.005)
    assert np.all(grid.cell_class[patch] != CellClass.FREE)
    grid = pass_under((0.98,))  # free space seen up to within 2 cm of it
    assert np.all(grid.admissible_height_m[patch] <= 0.75 + 0.005)
    for _ in range(2):  # and the surface hit by rising rays: the underside, seen from below
        vmap.integrate(DepthCloud(np.array([1.0, 0.25, 0.6]), top, none))
    grid = build_grid(vmap, 0.0)
    assert np.all(grid.cell_class[patch] == CellClass.HEIGHT_CONSTRAINED)
    assert np.all(np.abs(grid.admissible_height_m[patch] - 0.75) < 0.02)


@pytest.mark.parametrize("opening_y_m", [(0.25, 1.15), (0.3, 1.2)])  # edges inside / on voxels
def test_wall_has_no_holes_and_a_doorway_keeps_its_width(opening_y_m):
    # a 0.1 m wall across the view at x = 3.0-3.1 m with a 0.9 m opening, seen with noise from
    # up to 3.5 m, obliquely toward its ends: on 0.1 m cells the wall must stay closed and the
    # opening open
    lo, hi = opening_y_m
    wall = [((3.0, -3.0, 0.0), (3.1, lo, 2.0)), ((3.0, hi, 0.0), (3.1, 3.0, 2.0))]
    grid = sweep(wall, np.arange(-0.5, 2.0, 0.1), noise_std_m=0.01)
    column = grid.cell_class[cells_inside(grid, 3.0, 3.1, -2.0, 2.5)][:, 0]
    y = grid.origin_xy_m[1] + (np.arange(grid.shape[0]) + 0.5) * grid.resolution_m
    y = y[(y > -2.0) & (y < 2.5)]
    solid = (y < lo - 0.1) | (y > hi + 0.1)
    assert np.all(column[solid] == CellClass.OBSTACLE), y[solid & (column != CellClass.OBSTACLE)]
    opening = (y > lo + 0.1) & (y < hi - 0.1)
    assert np.all(column[opening] == CellClass.FREE), column[opening]
    # the free run through the wall is the opening, to within a voxel on each side
    passable = column != CellClass.OBSTACLE
    assert 0.9 - 0.2 - 1e-9 <= passable.sum() * grid.resolution_m <= 0.9 + 1e-9


def test_the_papers_half_metre_cells_map_a_box_and_a_slab():
    # the 0.5 m grid (five voxels a side) takes the same rules: it raised an IndexError in the
    # head-band check, which spread the cells' heights to the voxel columns twice
    boxes = [((3.0, -1.0, 0.0), (3.5, 0.0, 0.8)), ((4.0, 0.5, 1.0), (5.0, 1.5, 1.1))]
    grid = sweep(boxes, np.arange(-0.5, 2.5, 0.1), camera_height_m=0.9, cell_size_m=0.5)
    assert grid.resolution_m == 0.5
    assert np.all(grid.cell_class[cells_inside(grid, 3.0, 3.5, -1.0, 0.0)] == CellClass.OBSTACLE)
    assert np.all(grid.cell_class[cells_inside(grid, 1.0, 2.5, -1.0, 0.0)] == CellClass.FREE)
    under = cells_inside(grid, 4.0, 4.5, 0.5, 1.5)  # the slab's near half (its far corner is off the view)
    assert np.all(grid.cell_class[under] == CellClass.HEIGHT_CONSTRAINED)
    assert np.all(np.abs(grid.admissible_height_m[under] - 0.75) <= 0.03), grid.admissible_height_m[under]



def test_an_arch_seen_past_its_wall_is_not_closed_by_its_slab():
    # 18 depth frames (float16, 212 x 120, 1.2 s) of the simulated biped walking crouched down a
    # -6 deg slope, 3.5-4.5 m from an arch (generated world 071_slope: slab underside 1.18 m above
    # the ground, opening y -0.60..0.50 m, x 7.82..9.05 m, a wall from the opening's left post at
    # x = 8.44 m). The camera, 0.1 m below the underside, sees it past the wall's end at grazing
    # rays while the space under it stays hidden. Those columns used to become solid from the
    # ground up (the top of a box seen from above) and closed half the opening: the robot turned
    # back for a way round through unexplored space. The underside is now unexplored at worst,
    # and the wall stays an obstacle.
    data = np.load(Path(__file__).parent / "fixtures" / "arch_on_slope_frames.npz")
    profile = ((1.848, 0.0), (5.253, -0.339), (6.774, -0.339), (9.874, -0.697))
    mapper = Mapper(PerceptionConfig(terrain_profile=profile, centre_xy_m=(4.5, 2.0)))
    fx, fy, cx, cy = (float(v) for v in data["K"])
    for i, (depth, pose) in enumerate(zip(data["depth"], data["T"])):
        mapper.integrate(depth.astype(np.float32), fx, fy, cx, cy, pose, stamp_s=i / 15.0)
    grid = mapper.grid()
    under = grid.cell_class[cells_inside(grid, 7.8, 9.1, -0.5, 0.5)]
    assert not np.any(under == CellClass.OBSTACLE), under
    wall = grid.cell_class[cells_inside(grid, 8.3, 8.5, 0.6, 1.0)]
    assert np.all(np.any(wall == CellClass.OBSTACLE, axis=1)), wall



def test_an_overhangs_stand_in_underside_lies_near_the_columns_own_surface():
    # the stand-in for a column not seen from below is the lowest underside of its overhang that
    # lies at most STANDIN_BELOW_M below the column's surface: a 2 m lintel column of an overhang
    # that also holds a door jamb's face at 0.92 m keeps 2.0 m (that face used to stand in for the
    # whole lintel and closed the door, 024_rooms), a slab's top 0.1 m above its underside takes it
    from perception_host.grid_map import STANDIN_BELOW_M, _lowest_within

    ref_labels = np.array([1, 1, 1, 2])
    ref_heights = np.array([0.92, 2.0, 2.05, 0.80])
    labels = np.array([1, 1, 2, 2, 3])
    surfaces = np.array([2.1, 1.0, 0.9, 1.5, 1.0])
    got = _lowest_within(ref_labels, ref_heights, labels, surfaces - STANDIN_BELOW_M)
    np.testing.assert_array_equal(got, [2.0, 0.92, 0.80, np.inf, np.inf])
