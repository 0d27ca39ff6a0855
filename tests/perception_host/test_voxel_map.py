"""Voxel map: hits, observed-free space, clearing by free evidence, recentring."""

import numpy as np

from perception_host.config import PerceptionConfig
from perception_host.depth_cloud import DepthCloud
from perception_host.voxel_map import VoxelMap

CFG = PerceptionConfig(extent_m=10.0, centre_xy_m=(0.0, 0.0), recentre_margin_m=2.0)


def cloud(points, origin=(0.0, 0.0, 1.0), no_return=()):
    return DepthCloud(origin_world_m=np.array(origin, dtype=float),
                      points_world_m=np.array(points, dtype=float).reshape(-1, 3),
                      no_return_dirs_world=np.array(no_return, dtype=float).reshape(-1, 3))


def voxel(vmap, x, y, z):
    x0, y0 = vmap.origin_xy_m
    s = vmap.config.voxel_size_m
    return (int(np.floor((y - y0) / s)), int(np.floor((x - x0) / s)),
            int(np.floor((z - vmap.config.z_min_m) / s)))


def test_hits_occupy_and_rays_observe_free_space():
    vmap = VoxelMap(CFG)
    target = (3.05, 0.05, 1.05)
    for _ in range(2):
        vmap.integrate(cloud([target], origin=(0.05, 0.05, 1.05)))
    occupied, observed = vmap.occupied(), vmap.observed()
    assert occupied[voxel(vmap, *target)]
    assert occupied.sum() == 1
    for x in (0.55, 1.55, 2.55):  # on the ray, before the stop margin
        assert observed[voxel(vmap, x, 0.05, 1.05)] and not occupied[voxel(vmap, x, 0.05, 1.05)]
    assert not observed[voxel(vmap, 3.55, 0.05, 1.05)]  # behind the return
    assert np.isclose(vmap.surface_z_m()[voxel(vmap, *target)], 1.05)


def test_no_return_rays_carve_to_max_range():
    vmap = VoxelMap(CFG)
    vmap.integrate(cloud([], origin=(0.05, 0.05, 1.05), no_return=[(1.0, 0.0, 0.0)]))
    observed = vmap.observed()
    assert observed[voxel(vmap, 4.95, 0.05, 1.05)]
    assert observed.sum() == 50  # the ray stays inside the map (x < 5 m) for its 6 m


def test_voxel_seen_free_often_enough_is_cleared():
    vmap = VoxelMap(CFG)
    spot = (2.05, 0.05, 1.05)
    for _ in range(4):
        vmap.integrate(cloud([spot], origin=(0.05, 0.05, 1.05)))
    assert vmap.occupied()[voxel(vmap, *spot)]
    behind = (4.05, 0.05, 1.05)  # the object moved away: rays now pass through the spot
    cleared_after = None
    for frame in range(80):
        vmap.integrate(cloud([behind], origin=(0.05, 0.05, 1.05)))
        if not vmap.occupied()[voxel(vmap, *spot)]:
            cleared_after = frame + 1
            break
    # occupied while hits >= occupied_ratio * (hits + misses): 4 hits need more than 36 misses
    assert cleared_after == 37
    assert vmap.occupied()[voxel(vmap, *behind)]


def test_old_evidence_fades_at_the_count_cap():
    vmap = VoxelMap(PerceptionConfig(extent_m=10.0, centre_xy_m=(0.0, 0.0), count_cap=20))
    spot = (2.05, 0.05, 1.05)
    for _ in range(30):
        vmap.integrate(cloud([spot], origin=(0.05, 0.05, 1.05)))
    assert vmap.hit_counts()[voxel(vmap, *spot)] <= 20
    cleared_after = None
    for frame in range(200):
        vmap.integrate(cloud([(4.05, 0.05, 1.05)], origin=(0.05, 0.05, 1.05)))
        if not vmap.occupied()[voxel(vmap, *spot)]:
            cleared_after = frame + 1
            break
    assert cleared_after is not None and cleared_after < 60  # without the cap: 270 misses


def test_map_follows_the_camera_and_keeps_what_stays_inside():
    vmap = VoxelMap(CFG)
    spot = (2.05, 0.05, 0.55)
    for _ in range(2):
        vmap.integrate(cloud([spot], origin=(0.05, 0.05, 1.05)))
    assert vmap.origin_xy_m == (-5.0, -5.0)
    assert np.allclose(vmap.surface_xy_m()[voxel(vmap, *spot)], [2.05 + 5.0, 0.05 + 5.0],
                       atol=1e-5)
    vmap.integrate(cloud([], origin=(3.6, 0.0, 1.0)))  # within 2 m of the +x edge
    assert vmap.recentres == 1 and vmap.origin_xy_m == (-1.4, -5.0)  # whole 0.1 m cells
    assert vmap.occupied()[voxel(vmap, *spot)]
    assert np.allclose(vmap.surface_xy_m()[voxel(vmap, *spot)], [2.05 + 1.4, 0.05 + 5.0],
                       atol=1e-5)
    assert vmap.occupied().sum() == 1
    vmap.integrate(cloud([], origin=(40.0, 0.0, 1.0)))
    assert vmap.recentres == 2 and not vmap.occupied().any()


def test_points_outside_the_z_band_are_ignored():
    vmap = VoxelMap(CFG)
    vmap.integrate(cloud([(1.0, 0.0, 3.5), (1.0, 0.0, -1.5)], origin=(0.0, 0.0, 1.0)))
    vmap.integrate(cloud([(1.0, 0.0, 3.5), (1.0, 0.0, -1.5)], origin=(0.0, 0.0, 1.0)))
    assert not vmap.occupied().any()


def test_free_space_is_kept_in_layers_of_an_eighth_of_a_voxel():
    vmap = VoxelMap(CFG)
    vmap.integrate(cloud([(3.05, 0.05, 1.03)], origin=(0.05, 0.05, 1.03)))  # level ray
    bins = vmap.free_bins()
    layer = int((1.03 - 1.0) / (vmap.config.voxel_size_m / 8))  # 1.025 to 1.0375 m: layer 2
    for x in (0.55, 1.55, 2.55):
        assert bins[voxel(vmap, x, 0.05, 1.03)] == 1 << layer
    assert bins[voxel(vmap, 3.05, 0.05, 1.03)] == 0  # the return's own voxel is not carved
    assert np.count_nonzero(bins) == np.count_nonzero(vmap.observed()) - 1
    bins[:] = 0
    assert np.count_nonzero(vmap.free_bins())  # a copy


def _rescued_candidate(hit_x_offset_m: float):
    """A return hit by a ray rising against a 10 deg decline in 3 frames, the same voxel crossed
    by a no-return ray in 40 more: its hit ratio is below the occupancy rule, and only its
    rising hits can make it an underside. The return lies ``hit_x_offset_m`` past a voxel face."""
    cfg = PerceptionConfig(extent_m=10.0, centre_xy_m=(0.0, 0.0), recentre_margin_m=2.0,
                           terrain_profile=((0.0, 0.7), (4.0, 0.0)))
    vmap = VoxelMap(cfg)
    vmap.integrate(cloud([], origin=(0.05, 0.05, 1.5)))
    s = cfg.voxel_size_m
    face_x = vmap.origin_xy_m[0] + round((2.0 - vmap.origin_xy_m[0]) / s) * s
    y = vmap.origin_xy_m[1] + (round((0.05 - vmap.origin_xy_m[1]) / s - 0.5) + 0.5) * s
    origin = (0.05, y, 1.5)
    hit = np.array([face_x + hit_x_offset_m, y, 1.45])
    through = hit + np.array([0.05 - hit_x_offset_m, 0.0, 0.0]) - origin
    through /= np.linalg.norm(through)
    for _ in range(3):
        vmap.integrate(cloud([hit], origin=origin))
    for _ in range(40):
        vmap.integrate(cloud([], origin=origin, no_return=[through]))
    index = np.ravel_multi_index(voxel(vmap, face_x + 0.05, y, 1.45), vmap.shape)
    assert index not in vmap.occupied_indices()                     # the hit ratio rule refuses it
    assert vmap.rising_hit_counts().reshape(-1)[index] >= cfg.min_hit_frames
    return index, vmap


def test_a_rarely_hit_return_on_a_voxel_face_is_no_underside():
    """Returns on a voxel's face plane (a post's vertical edge exactly on a voxel boundary, seen
    past its end from up a decline, where rays that descend less steeply than the ground rise
    against the terrain) are no underside: the column past the post's end held a 0.99 m
    ceiling the world does not have. The same returns inside the voxel still are."""
    index, vmap = _rescued_candidate(0.0)
    assert index not in vmap.underside_indices()
    index, vmap = _rescued_candidate(0.05)
    assert index in vmap.underside_indices()
