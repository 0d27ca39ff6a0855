"""The compiled frame update of the voxel map (free-space bits, once-per-frame misses, hit
bookkeeping, halving at the count cap) leaves the same arrays, bit for bit, as plain numpy."""

import numpy as np
import pytest

from perception_host import voxel_map as vm
from perception_host.config import PerceptionConfig
from perception_host.depth_cloud import DepthCloud
from perception_host.terrain import terrain_height_m

ARRAYS = ("_hits", "_misses", "_observed", "_free_bins", "_height_sum_m", "_up_height_sum_m",
          "_up_hits", "_xy_sum_m")


class NumpyVoxelMap(vm.VoxelMap):
    """The frame update written with numpy's unbuffered ufuncs (np.unique, np.minimum.at,
    np.bincount, np.bitwise_or.at): the reference."""

    def integrate(self, cloud: DepthCloud) -> None:
        cfg = self.config
        origin = cloud.origin_world_m
        if self._origin_xy_m is None:
            self._origin_xy_m = self._origin_for_centre((origin[0], origin[1]))
        points = cloud.points_world_m
        offsets = points - origin
        ranges_m = np.linalg.norm(offsets, axis=1)
        valid = ranges_m > 1e-6
        points, offsets, ranges_m = points[valid], offsets[valid], ranges_m[valid]
        dirs = offsets / ranges_m[:, None]
        hit_lin = self._linear_index(points + cfg.hit_push_m * dirs)
        inside = hit_lin >= 0
        hit_lin_in = hit_lin[inside]
        hit_z = points[inside, 2] - terrain_height_m(cfg.terrain_profile, points[inside, 0])
        hit_xy = points[inside, :2] - np.asarray(self._origin_xy_m)

        lin, layer = self._samples(origin, dirs, ranges_m, cloud.no_return_dirs_world)
        flat_hits, flat_misses = self._hits.reshape(-1), self._misses.reshape(-1)
        np.bitwise_or.at(self._free_bins.reshape(-1), lin, (1 << layer).astype(np.uint8))
        crossed = np.unique(lin)
        flat_misses[crossed] += 1
        self._observed.reshape(-1)[crossed] = True
        full = [crossed[flat_misses[crossed] + flat_hits[crossed] > cfg.count_cap]]
        if hit_lin_in.size:
            voxels, inverse = np.unique(hit_lin_in, return_inverse=True)
            low = np.full(voxels.size, np.inf)
            np.minimum.at(low, inverse, hit_z)
            self._height_sum_m.reshape(-1)[voxels] += low.astype(np.float32)
            x_hit = points[inside, 0]
            slope = (terrain_height_m(cfg.terrain_profile, x_hit + 0.01)
                     - terrain_height_m(cfg.terrain_profile, x_hit - 0.01)) / 0.02
            rising = dirs[inside, 2] - slope * dirs[inside, 0] > vm.RISING_DIR_Z
            if rising.any():
                up, up_inverse = np.unique(hit_lin_in[rising], return_inverse=True)
                up_low = np.full(up.size, np.inf)
                np.minimum.at(up_low, up_inverse, hit_z[rising])
                self._up_height_sum_m.reshape(-1)[up] += up_low.astype(np.float32)
                self._up_hits.reshape(-1)[up] += 1
            count = np.bincount(inverse)
            for axis in (0, 1):
                mean = np.bincount(inverse, weights=hit_xy[:, axis]) / count
                self._xy_sum_m.reshape(-1, 2)[voxels, axis] += mean.astype(np.float32)
            flat_hits[voxels] += 1
            full.append(voxels[flat_hits[voxels] + flat_misses[voxels] > cfg.count_cap])
        full = np.unique(np.concatenate(full))
        for name in ARRAYS[:2] + ARRAYS[4:]:
            array = getattr(self, name)
            array.reshape(-1, *array.shape[3:])[full] *= 0.5
        self._observed.reshape(-1)[hit_lin_in] = True
        self.frames += 1

    def _samples(self, origin, hit_dirs, hit_ranges_m, no_return_dirs):
        """All free-ray samples (flat index, layer) via the compiled march of `_carve_free`."""
        captured = {}
        carve = vm._carve

        def capture(lin, layer, *rest):
            captured["lin"], captured["layer"] = lin.copy(), layer.astype(np.int64)
            return np.zeros(0, dtype=np.int64)

        vm._carve = capture
        try:
            self._carve_free(origin, hit_dirs, hit_ranges_m, no_return_dirs)
        finally:
            vm._carve = carve
        return captured.get("lin", np.zeros(0, np.int64)), captured.get("layer", np.zeros(0, np.int64))


@pytest.mark.parametrize("seed", range(4))
def test_compiled_frame_update_equals_numpy(seed):
    rng = np.random.default_rng(seed)
    config = PerceptionConfig(extent_m=4.0, centre_xy_m=(0.0, 0.0), recentre_margin_m=0.0,
                              count_cap=12, max_free_rays=300,
                              terrain_profile=((-2.0, 0.0), (0.0, 0.1), (2.0, -0.2)))
    ours, reference = vm.VoxelMap(config), NumpyVoxelMap(config)
    wall = np.column_stack([np.full(400, 1.2), rng.uniform(-1, 1, 400), rng.uniform(0, 1.6, 400)])
    for frame in range(30):  # the same few voxels every frame: the count cap is passed
        origin = np.array([-0.8, 0.1 * np.sin(frame), 0.6 + 0.02 * frame])
        points = wall[rng.choice(len(wall), 250)] + rng.normal(scale=0.02, size=(250, 3))
        points[:20] = rng.uniform(-2.5, 2.5, size=(20, 3))  # some outside the map
        points[20:60, 2] = origin[2] + 0.4  # rising rays
        no_return = rng.normal(size=(40, 3))
        no_return /= np.linalg.norm(no_return, axis=1, keepdims=True)
        cloud = DepthCloud(origin_world_m=origin, points_world_m=points,
                           no_return_dirs_world=no_return)
        ours.integrate(cloud)
        reference.integrate(cloud)
    halved = np.mod(reference._misses, 1) != 0  # counts halved at the cap
    assert halved.any() and (reference._hits > 0).any()
    assert reference._up_hits.max() > 0
    for name in ARRAYS:
        a, b = getattr(ours, name), getattr(reference, name)
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes(), name
    assert np.all(ours._group_of == -1)


def test_rotated_unique_equals_np_unique():
    rng = np.random.default_rng(0)
    for _ in range(500):
        n, m = int(rng.integers(1, 9000)), int(rng.integers(1, 5000))
        pick = np.linspace(0, n - 1, m).round().astype(np.int64)
        shift = int(rng.integers(0, 10**6))
        assert np.array_equal(vm._rotated_unique(pick, shift, n), np.unique((pick + shift) % n))
