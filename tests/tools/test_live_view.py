"""The viewers: view state, Foxglove scene over WebSocket and to MCAP, PNG snapshot, hcnav view."""

import json
import socket
import subprocess
import sys

import numpy as np
import pytest
from mcap.reader import make_reader

import messages as m
from hcnav.foxglove_scene import FoxgloveScene
from runtime.inproc import InProcessRuntime
from hcnav.live_view import export_scene, live_main
from hcnav.record import McapRecorder
from hcnav.view_snapshot import render_snapshot, state_at
from hcnav.view_state import (CLASS_RGBA, ViewState, class_rgba, height_rgba, rotation_wxyz, voxel_rgba)
from messages import yaw_of
from messages.samples import sample_messages
from proto_read import fields, vector
from scene_nodes import Follower, Mapper, MovingRobot, Planner
from ws_client import WsClient

SCENE_TOPICS = {"/map/class", "/map/admissible_height", "/scene/map", "/scene/voxels", "/scene/robot",
                "/scene/plans", "/tf", "/camera/depth", "/plot/speed_height"}


class VoxelMapper(Mapper):
    """The grid stand-in, plus map/voxels at 1 Hz: a wall 1 m tall that grows by one column of 10 voxels per message."""

    def setup(self, ctx):
        super().setup(ctx)
        pub, self.voxels_sent = ctx.publisher("map/voxels"), 0

        def put_voxels(now_s):
            self.voxels_sent += 1
            iy, iz = np.meshgrid(np.arange(5 + self.voxels_sent), np.arange(10), indexing="ij")
            index = np.column_stack([np.full(iy.size, 30), iy.ravel(), iz.ravel()]).astype(np.int16)
            pub.put(m.MapVoxels(origin_m=np.array([-1.0, -1.5, 0.0]), voxel_size_m=0.1, index_xyz=index,
                                nearest_to_m=np.array([0.5 * now_s, 0.0, 1.0]), occupied_count=len(index),
                                depth_stamp_s=now_s))

        ctx.periodic("voxels", 1.0, put_voxels)


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("view") / "scene.mcap"
    runtime = InProcessRuntime([MovingRobot(), VoxelMapper(), Follower(), Planner()])
    with McapRecorder(path) as recorder:
        runtime.taps.append(recorder.on_message)
        runtime.run(2.0)
    runtime.close()
    return path, runtime


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_map_colours_follow_class_and_admissible_height():
    classes = np.array([[0, 1], [2, 3]], dtype=np.uint8)
    assert np.array_equal(class_rgba(classes), CLASS_RGBA[classes])
    rgba = height_rgba(np.array([[np.inf, 0.3], [1.5, 5.0]], dtype=np.float32))
    assert rgba[0, 0, 3] == 0  # nothing overhead: transparent
    assert rgba[0, 1, 0] > 200 and rgba[0, 1, 2] < 60  # at the low end: red
    assert rgba[1, 0, 2] > 150 and rgba[1, 0, 0] < 100  # at the high end: blue
    assert np.array_equal(rgba[1, 1], rgba[1, 0])  # clipped above the range
    with pytest.raises(ValueError, match="empty"):
        height_rgba(np.zeros((1, 1)), lo_m=1.0, hi_m=1.0)


def test_rotation_helpers_match_known_rotations():
    half = np.sqrt(0.5)
    assert yaw_of(np.array([half, 0.0, 0.0, half])) == pytest.approx(np.pi / 2)
    rz90 = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    assert np.allclose(rotation_wxyz(rz90), [half, 0.0, 0.0, half])
    optical = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])  # camera z forward = world x
    w, x, y, z = rotation_wxyz(optical)
    rebuilt = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    assert np.allclose(rebuilt, optical)
    assert np.allclose(np.abs(rotation_wxyz(np.diag([1.0, -1.0, -1.0]))), [0.0, 1.0, 0.0, 0.0])  # 180 deg about x


def test_view_state_keeps_trail_series_and_latest(recording):
    path, runtime = recording
    state, t_s = state_at(path)
    assert t_s == pytest.approx(2.0)
    trail = state.trail()
    last_odom = state.latest["state/odom"]
    assert trail[0, 0] == pytest.approx(0.0) and np.linalg.norm(trail[-1] - last_odom.position_m) < 0.02
    assert last_odom.position_m[0] == pytest.approx(0.5 * state.stamps["state/odom"])
    assert np.all(np.linalg.norm(np.diff(trail, axis=0), axis=1) >= 0.02 - 1e-12)
    n_cmd = sum(e.topic == "control/cmd" for e in runtime.log)
    assert len(state.series["planned_speed_mps"].t_s) == n_cmd
    _, h_min = state.series["h_min_m"].arrays()
    assert np.all(h_min == 1.05)
    assert [e[3] for e in state.events] == ["second grid"]
    assert len(state.grid_cells(m.CellClass.OBSTACLE)) == 8  # the first row of the 6 x 8 grid
    early, t_early = state_at(path, at_s=0.6)
    assert t_early <= 0.6 and len(early.trail()) < len(trail)


def test_scene_reaches_a_foxglove_websocket_client():
    import foxglove

    server = foxglove.start_server(port=0)
    scene = FoxgloveScene()
    client = WsClient(server.port)
    try:
        assert client.status.startswith("HTTP/1.1 101")
        samples = sample_messages()
        advertised, counts = {}, {}
        for i in range(20):
            for name in ("state/odom", "map/grid", "map/voxels", "nav/local_plan", "sensors/depth"):
                env = m.decode(m.encode(samples[m.topic(name).message.SCHEMA], stamp_s=1.0 + 0.1 * i, seq=i,
                                        source="robot_host"))
                scene.on_message(name, m.topic(name).key(), env)
            more_adv, more = client.watch(0.1)
            advertised.update(more_adv)
            for topic, n in more.items():
                counts[topic] = counts.get(topic, 0) + n
    finally:
        client.close()
        server.stop()
    assert SCENE_TOPICS | {"hcnav/cassie/state/odom", "hcnav/cassie/map/grid"} <= set(advertised)
    assert advertised["/map/class"]["schemaName"] == "foxglove.Grid"
    assert advertised["hcnav/cassie/map/grid"]["schemaName"] == "hcnav.MapGrid"
    assert advertised["/scene/voxels"]["schemaName"] == "foxglove.SceneUpdate"
    for topic in ("/map/class", "/scene/map", "/scene/voxels", "/scene/robot", "/scene/plans", "/camera/depth",
                  "hcnav/cassie/state/odom"):
        assert counts.get(topic, 0) >= 5, (topic, counts)


def test_scene_export_writes_foxglove_schemas_for_every_recorded_message(recording, tmp_path):
    path, runtime = recording
    out = tmp_path / "scene.mcap"
    assert export_scene(path, out) == len(runtime.log)
    with open(out, "rb") as stream:
        summary = make_reader(stream).get_summary()
    counts = {ch.topic: summary.statistics.channel_message_counts.get(cid, 0)
              for cid, ch in summary.channels.items()}
    schemas = {ch.topic: summary.schemas[ch.schema_id].name for ch in summary.channels.values()}
    n_grids = sum(e.topic == "map/grid" for e in runtime.log)
    assert counts["/map/class"] == counts["/scene/map"] == counts["hcnav/cassie/map/grid"] == n_grids
    assert schemas["/map/class"] == "foxglove.Grid" and schemas["/scene/robot"] == "foxglove.SceneUpdate"
    assert schemas["/camera/depth"] == "foxglove.RawImage" and schemas["/tf"] == "foxglove.FrameTransform"
    assert counts["/scene/plans"] == 3 * sum(e.topic == "nav/local_plan" for e in runtime.log)
    assert 0 < counts["/scene/robot"] <= counts["hcnav/cassie/state/odom"]
    n_voxels = sum(e.topic == "map/voxels" for e in runtime.log)
    assert n_voxels == 3 and counts["/scene/voxels"] == counts["hcnav/cassie/map/voxels"] == n_voxels


def test_scene_draws_every_voxel_as_a_cube_coloured_by_height(recording, tmp_path):
    path, _ = recording
    out = tmp_path / "scene.mcap"
    export_scene(path, out)
    with open(out, "rb") as stream:
        updates = [msg.data for _, ch, msg in make_reader(stream).iter_messages(topics=["/scene/voxels"])]
    last = state_at(path)[0].latest["map/voxels"]
    (entity_bytes,) = fields(updates[-1])[2]  # SceneUpdate.entities: one entity
    entity = fields(entity_bytes)
    assert entity[3] == [b"voxels"] and entity[2] == [b"world"]  # id, frame_id
    cubes = [fields(c) for c in entity[8]]  # SceneEntity.cubes
    assert len(cubes) == len(last.index_xyz) == 8 * 10  # third message: 5 + 3 rows of 10 voxels
    centres = np.array([vector(fields(c[1][0])[1][0]) for c in cubes])  # pose.position
    assert np.allclose(centres, last.centres_m())
    assert all(np.allclose(vector(c[2][0]), [0.1, 0.1, 0.1]) for c in cubes)  # size = voxel edge
    colours = np.array([vector(c[3][0], (1, 2, 3, 4)) for c in cubes])
    assert np.allclose(colours, voxel_rgba(centres[:, 2]) / 255.0)
    low, high = np.argmin(centres[:, 2]), np.argmax(centres[:, 2])
    assert centres[high, 2] - centres[low, 2] == pytest.approx(0.9)
    assert colours[low, 1] < 0.05 and colours[high, 1] - colours[low, 1] > 0.4  # dark purple low, teal at 0.95 m


def test_voxel_colours_follow_height():
    rgba = voxel_rgba(np.array([-1.0, 0.0, 1.0, 2.0, 5.0]))
    assert np.array_equal(rgba[0], rgba[1]) and np.array_equal(rgba[3], rgba[4])  # clipped
    assert rgba[1, 2] > rgba[1, 1] and rgba[3, 0] > 200 and rgba[3, 1] > 200  # purple low, yellow high
    assert np.all(rgba[:, 3] == 230)
    with pytest.raises(ValueError, match="empty"):
        voxel_rgba(np.zeros(1), lo_m=1.0, hi_m=0.5)


def test_snapshot_png_shows_the_grid_classes(recording, tmp_path):
    import matplotlib.image

    path, _ = recording
    png = tmp_path / "view.png"
    assert render_snapshot(path, png) == pytest.approx(2.0)
    img = (matplotlib.image.imread(png)[..., :3] * 255).round()
    assert img.shape[0] > 600 and img.shape[1] > 1000
    for cls in (m.CellClass.FREE, m.CellClass.HEIGHT_CONSTRAINED, m.CellClass.OBSTACLE):
        r, g, b, a = CLASS_RGBA[cls] / 255.0
        blended = 255 * (a * np.array([r, g, b]) + (1 - a))  # drawn over white
        near = np.all(np.abs(img - blended) <= 3, axis=-1)
        assert near.sum() > 500, f"class {cls.name} colour missing from the snapshot"


def test_layout_names_only_channels_the_scene_serves(tmp_path):
    out = tmp_path / "layout.json"
    assert live_main(["--layout", str(out)]) == 0
    layout = json.loads(out.read_text())
    three_d, right = (item["content"] for item in layout["content"]["items"])
    named = set(three_d["config"]["topics"])
    panels = [item["content"] for item in right["items"]]
    named |= {path["value"].split(".")[0] for p in panels if p["panelType"] == "Plot" for path in p["config"]["paths"]}
    named |= {p["config"]["imageMode"]["imageTopic"] for p in panels if p["panelType"] == "Image"}
    assert named <= SCENE_TOPICS and {"/map/class", "/plot/speed_height", "/camera/depth"} <= named
    fields = {path["value"].split(".")[1] for p in panels if p["panelType"] == "Plot" for path in p["config"]["paths"]}
    assert fields == set(ViewState.SERIES)


def test_view_arguments_are_checked(tmp_path, capsys):
    with pytest.raises(SystemExit):
        live_main(["--png", str(tmp_path / "x.png")])
    with pytest.raises(SystemExit):
        live_main(["--snapshot", str(tmp_path / "x.mcap")])
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"nope")
    assert live_main(["--snapshot", str(junk), "--png", str(tmp_path / "y.png")]) == 2
    assert "junk.mcap" in capsys.readouterr().err


@pytest.mark.serial
def test_hcnav_view_serves_a_running_robot_over_zenoh(port_base):
    from runtime.config import loopback_config
    from runtime.probe import ProbePublisher
    from runtime.spawn import spawn_node, stop_process

    ws_port = _free_port()
    robot = spawn_node(ProbePublisher("robot_host", {"state/odom": 30.0, "map/grid": 2.0}),
                       loopback_config("robot_host", port_base))
    view = subprocess.Popen([sys.executable, "-m", "hcnav.live_view", "--port-base", str(port_base),
                             "--port", str(ws_port), "--duration", "8"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = view.stdout.readline()
        assert f"ws://127.0.0.1:{ws_port}" in line, line + view.stderr.read()
        client = WsClient(ws_port)
        advertised, counts = client.watch(3.0)
        client.close()
    finally:
        assert stop_process(robot) == 0
        out, err = view.communicate(timeout=20)
    assert view.returncode == 0, err
    assert {"/map/class", "/scene/robot", "hcnav/cassie/state/odom"} <= set(advertised)
    assert counts.get("hcnav/cassie/state/odom", 0) >= 30, (sorted(counts.items()), sorted(advertised))  # >= 1 s of 30 Hz odometry
    assert counts.get("/map/class", 0) >= 2, counts
    assert "showed" in out
