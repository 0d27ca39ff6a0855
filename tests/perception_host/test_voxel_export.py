"""map/voxels: the occupied non-ground voxels of the voxel map, capped to the nearest, on the wire."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

import messages as m
from runtime.inproc import InProcessRuntime
from runtime.node import Context, Node
from perception_host.config import PerceptionConfig
from perception_host.mapper import Mapper
from perception_host.perception_node import PerceptionHostParams, PerceptionNode
from perception_host.voxel_export import check_int16_shape, nearest_occupied_voxels
from synthetic_world import camera_pose, intrinsics, render_depth

MAP = {"extent_m": 10.0, "centre_xy_m": [3.0, 0.0], "recentre_margin_m": 0.0, "outlier_method": "none"}
BOX = ((3.0, -1.0, 0.0), (3.5, 0.0, 0.8))
SLAB = ((2.0, 0.5, 1.0), (3.0, 1.5, 1.1))
POSE = camera_pose((0.0, 0.0, 1.2), 0.0, math.radians(15.0))


class DepthSource(Node):
    """robot_host stand-in: the same synthetic depth frame of a box and a slab at 5 Hz."""

    host = "robot_host"

    def setup(self, ctx: Context) -> None:
        fx, fy, cx, cy = intrinsics()
        frame = m.DepthFrame(depth_m=render_depth(POSE, [BOX, SLAB]).astype(np.float32), fx_px=fx, fy_px=fy,
                             cx_px=cx, cy_px=cy, T_world_camera=POSE, min_range_m=0.3, max_range_m=6.0)
        pub = ctx.publisher("sensors/depth")
        ctx.periodic("depth", 5.0, lambda now_s: pub.put(frame))


def _expected_voxels(voxel_map) -> set[tuple[int, int, int]]:
    """Occupied voxels whose surface is at least the ground threshold above the flat ground, (ix, iy, iz)."""
    occupied = voxel_map.occupied()
    surface = voxel_map.surface_z_m()
    iy, ix, iz = np.nonzero(occupied & (surface >= voxel_map.config.ground_threshold_m))
    return set(zip(ix.tolist(), iy.tolist(), iz.tolist()))


def _run(params: PerceptionHostParams, until_s: float = 4.1):
    """Run the node on the depth source; return it, the runtime and per map/voxels message the
    decoded envelope, the voxel map's expected voxels and all of them ranked by distance (uncapped),
    both taken at the moment the message was published."""
    node = PerceptionNode(params)
    rt = InProcessRuntime([node, DepthSource()])  # at t = 0 the node ticks before the first frame
    sent = []

    def tap(name, data):
        if name == "map/voxels":
            ranked = nearest_occupied_voxels(node.mapper.voxel_map, POSE[:3, 3], m.MAX_VOXELS)
            sent.append((m.decode(data, m.MapVoxels), _expected_voxels(node.mapper.voxel_map), ranked))

    rt.taps.append(tap)
    rt.run(until_s)
    return node, rt, sent


def _in_box(centres, box, margin_m):
    lo, hi = np.asarray(box[0]) - margin_m, np.asarray(box[1]) + margin_m
    return np.all((centres >= lo) & (centres <= hi), axis=1)


def test_node_publishes_the_voxels_of_its_voxel_map_at_the_voxel_rate():
    node, rt, sent = _run(PerceptionHostParams(mapper=MAP))
    stamps = [env.header.stamp_s for env, *_ in sent]
    assert stamps == pytest.approx([2.0, 4.0])  # 0.5 Hz; none at t = 0 before the first frame
    env, expected, _ = sent[-1]
    assert env.header.source == "perception_host"
    assert env.body.depth_stamp_s == pytest.approx(3.8)  # the newest frame integrated by then
    got = {tuple(int(v) for v in row) for row in env.body.index_xyz}
    assert len(expected) > 50 and got == expected and env.body.occupied_count == len(expected)
    assert len(got) == len(env.body.index_xyz)  # no voxel twice
    centres = env.body.centres_m()
    on_objects = _in_box(centres, BOX, 0.1) | _in_box(centres, SLAB, 0.1)
    assert on_objects.all(), centres[~on_objects]  # every voxel lies on the box or the slab
    assert _in_box(centres, BOX, 0.1).sum() > 10 and _in_box(centres, SLAB, 0.1).sum() > 10
    assert np.allclose(env.body.nearest_to_m, POSE[:3, 3])
    x0, y0 = node.mapper.voxel_map.origin_xy_m
    assert np.allclose(env.body.origin_m, [x0, y0, -1.0]) and env.body.voxel_size_m == pytest.approx(0.1)


def test_cap_keeps_the_nearest_voxels_nearest_first():
    _, _, sent = _run(PerceptionHostParams(voxel_max_count=40, mapper=MAP), until_s=2.1)
    env, _, everything = sent[-1]
    body = env.body
    assert len(body.index_xyz) == 40 and body.occupied_count == len(everything.index_xyz) > 40
    distance = np.linalg.norm(body.centres_m() - POSE[:3, 3], axis=1)
    rest = np.linalg.norm(everything.centres_m()[40:] - POSE[:3, 3], axis=1)
    assert np.all(np.diff(distance) >= 0) and distance.max() <= rest.min()
    assert np.array_equal(body.index_xyz, everything.index_xyz[:40])


def test_voxels_can_be_turned_off_and_parameters_are_checked():
    _, rt, sent = _run(PerceptionHostParams(voxel_rate_hz=0.0, mapper=MAP), until_s=2.1)
    assert sent == [] and any(e.topic == "map/grid" for e in rt.log)
    for bad in ({"voxel_rate_hz": -1.0}, {"voxel_rate_hz": float("nan")}, {"voxel_max_count": 0},
                {"voxel_max_count": m.MAX_VOXELS + 1}, {"voxel_max_count": 10.5}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            PerceptionHostParams(**bad)
    check_int16_shape(SimpleNamespace(shape=(32768, 10, 40)))  # indices 0..32767 fit
    with pytest.raises(ValueError, match="int16"):
        check_int16_shape(SimpleNamespace(shape=(10, 32769, 40)))


def test_mapper_voxels_before_any_frame_is_an_error_and_ground_is_left_out():
    mapper = Mapper(PerceptionConfig(**{**MAP, "centre_xy_m": (3.0, 0.0)}))
    with pytest.raises(ValueError, match="no frame"):
        mapper.voxels(10)
    mapper.integrate(render_depth(POSE, []), *intrinsics(), POSE, stamp_s=0.0)
    mapper.integrate(render_depth(POSE, []), *intrinsics(), POSE, stamp_s=0.5)
    assert mapper.voxel_map.occupied().sum() > 100  # the floor is occupied ...
    voxels = mapper.voxels(10)
    assert voxels.occupied_count == 0 and voxels.index_xyz.shape == (0, 3)  # ... and it is ground
