"""The simulated cameras' link out of a UDP simulator (robot_host.sim_cameras): what it streams,
on which clock, and what the robot host's end does with a link that misbehaves."""

import socket
import struct
import threading
import time

import mujoco
import numpy as np
import pytest

import messages as m
from robot_host import biped_constants as bc
from robot_host.robot_node import resolve_scenario
from robot_host.sim import ClosedLoopSim
from robot_host.robots import parse_address
from robot_host.sim_cameras import CameraLinkClient, CameraLinkConfig, CameraLinkServer
from simworld.cameras import pose_from_site
from tests.waiting import wait_for


def _wait(predicate, timeout_s=10.0):
    return wait_for(predicate, timeout_s, poll_s=0.01)


def test_the_camera_link_streams_the_simulators_cameras_clock_and_falls_on_its_time():
    sim = ClosedLoopSim(resolve_scenario("scenarios/test/corridor.toml"), robot="biped")
    model, data, lock = sim.model, sim.data, threading.Lock()
    server = CameraLinkServer(model, data, lock, sim.monitor,
                              CameraLinkConfig(odom_rate_hz=50.0, depth_rate_hz=10.0, clock_rate_hz=100.0))
    received = []
    client = CameraLinkClient(server.address, lambda topic, env: received.append((topic, env)))
    server.start()
    client.start()
    try:
        assert _wait(lambda: server.counters["clients"] == 1)
        # the robot without torques: it collapses, and the ground-truth monitor sees the fall
        qpos = {}   # physics step -> the state after it
        for k in range(1, 2001):
            with lock:
                data.ctrl[:] = 0.0
                mujoco.mj_step(model, data)
            qpos[k] = data.qpos.copy()
            if k % 4 == 0:
                sim.monitor.check(data)
            if k % 10 == 0:   # paced by the clock samples that arrived: the link keeps up on a loaded machine too
                _wait(lambda: any(t == "clock" and env.header.stamp_s >= data.time - 0.0099
                                  for t, env in received[-4:]), timeout_s=0.2)
        assert sim.monitor.fallen
        assert _wait(lambda: any(t == "events" for t, _ in received))
        time.sleep(0.3)
    finally:
        client.close()
        server.close()
    by_topic = {t: [env for tt, env in received if tt == t] for t in ("clock", "state/odom", "sensors/depth", "events")}
    dt = model.opt.timestep
    # on the simulation clock: stamps rise, the samples come at their rates (one per period, the
    # late ones skipped and counted, never queued)
    for topic, rate in (("clock", 100.0), ("state/odom", 50.0), ("sensors/depth", 10.0)):
        stamps = np.array([env.header.stamp_s for env in by_topic[topic]])
        assert np.all(np.diff(stamps) > 0), topic
        assert np.all(np.diff(np.floor(stamps * rate + 1e-6)) >= 1), topic   # never two in one period
        assert len(stamps) >= 0.8 * rate, (topic, len(stamps), server.counters)   # 1 s of simulation
    clock = [env.body.sim_time_s for env in by_topic["clock"]]
    assert clock == [env.header.stamp_s for env in by_topic["clock"]]
    # each sample is the simulator's state at its stamp (no noise configured): the pelvis, the camera
    truth = mujoco.MjData(model)
    for env in by_topic["state/odom"] + by_topic["sensors/depth"]:
        step = round(env.header.stamp_s / dt)
        if step == 0:
            continue
        truth.qpos[:] = qpos[step]
        mujoco.mj_kinematics(model, truth)
        pos, cam = truth.xpos[model.body(bc.PELVIS_BODY).id], pose_from_site(model, truth, bc.DEPTH_CAMERA_SITE)
        if env.header.schema == "hcnav.Odometry":
            np.testing.assert_allclose(env.body.position_m, pos, atol=1e-9)
        else:
            np.testing.assert_allclose(env.body.T_world_camera, cam, atol=1e-9)
            assert env.body.depth_m.shape == (120, 212) and np.isfinite(env.body.depth_m).all()
    # standing at first, the camera sees the ground and the corridor's walls
    assert (by_topic["sensors/depth"][0].body.depth_m > 0).mean() > 0.5
    falls = [env.body for env in by_topic["events"]]
    assert falls[0].kind is m.EventKind.FALL and falls[0].severity is m.Severity.ERROR
    assert falls[0].event_time_s == pytest.approx(sim.monitor.events[0].stamp_s)
    assert client.counters["rejected"] == 0 and client.counters["connects"] == 1


class _BadServer:
    """A TCP server that sends each client ``payload`` and closes."""

    def __init__(self, payload: bytes) -> None:
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(4)
        self.sock.settimeout(0.2)
        self.payload, self.served = payload, 0
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        while not self.stop.is_set():
            try:
                conn, _ = self.sock.accept()
            except OSError:
                continue
            with conn:
                conn.sendall(self.payload)
                self.served += 1
                time.sleep(0.05)

    def close(self):
        self.stop.set()
        self.thread.join(2)
        self.sock.close()


@pytest.mark.parametrize("payload, reason", [
    (struct.pack(">I", 1 << 30), "more than"),                       # a length past the limit
    (struct.pack(">I", 5) + b"\xc1\x00\x00\x00\x00", "does not decode"),  # not msgpack
    (struct.pack(">I", 3) + b"abc", "does not decode"),               # not an hcnav message
])
def test_a_misbehaving_camera_link_is_counted_and_the_client_reconnects(payload, reason):
    server = _BadServer(payload)
    received = []
    client = CameraLinkClient(server.sock.getsockname(), lambda t, e: received.append(t), retry_s=0.05)
    client.start()
    try:
        assert _wait(lambda: client.counters["connects"] >= 2)
    finally:
        client.close()
        server.close()
    assert received == []
    assert client.counters["rejected"] >= 1
    assert reason in client.last_error


def test_a_message_of_another_stream_is_rejected():
    payload = m.encode(m.Goal(x_m=1.0, y_m=2.0), stamp_s=0.0, seq=0, source="x")
    server = _BadServer(struct.pack(">I", len(payload)) + payload)
    client = CameraLinkClient(server.sock.getsockname(), lambda t, e: None, retry_s=0.05)
    client.start()
    try:
        assert _wait(lambda: client.counters["rejected"] >= 1)
    finally:
        client.close()
        server.close()
    assert "hcnav.Goal" in client.last_error


def test_camera_link_settings_and_addresses_are_checked():
    with pytest.raises(ValueError, match="depth_rate_hz"):
        CameraLinkConfig(depth_rate_hz=0.0)
    with pytest.raises(ValueError, match="unknown"):
        CameraLinkConfig.from_dict({"depth_rate": 10})
    with pytest.raises(ValueError, match="depth_camera: unknown key 'bogus'"):
        CameraLinkConfig(depth_camera={"bogus": 1})
    with pytest.raises(ValueError, match="HOST:PORT"):
        parse_address("localhost")
    with pytest.raises(ValueError, match="HOST:PORT"):
        parse_address("localhost:99999")
    assert parse_address("127.0.0.1:7000") == ("127.0.0.1", 7000)


class _Monitor:
    def __init__(self):
        self.events = []


def _stepped_world():
    sim = ClosedLoopSim(resolve_scenario("scenarios/test/corridor.toml"), robot="biped")
    return sim.model, sim.data, threading.Lock()


def test_a_sample_that_cannot_be_sent_is_counted_and_the_stream_goes_on():
    from types import SimpleNamespace

    model, data, lock = _stepped_world()
    monitor = _Monitor()
    server = CameraLinkServer(model, data, lock, monitor, CameraLinkConfig(depth_rate_hz=5.0))
    received = []
    client = CameraLinkClient(server.address, lambda t, e: received.append(t))
    server.start()
    client.start()
    try:
        assert _wait(lambda: "clock" in received), server.counters
        # an event the bus cannot carry (more than 64 geometry names): counted, not fatal
        monitor.events.append(SimpleNamespace(kind="collision", reason="contact", stamp_s=0.0,
                                              geoms=tuple(f"g{i}" for i in range(100))))
        assert _wait(lambda: server.counters["errors"] == 1), (server.counters, server.last_error)
        n = len(received)
        for k in range(200):
            with lock:
                mujoco.mj_step(model, data)
            if k % 10 == 0:
                time.sleep(0.002)   # the link's thread samples along the way
        assert _wait(lambda: len(received) > n + 5), (server.counters, received[-3:])   # the stream went on
    finally:
        client.close()
        server.close()
    assert "EncodeError" in server.last_error and "events" not in received


def test_a_client_that_stops_reading_holds_up_neither_the_simulation_nor_the_link():
    model, data, lock = _stepped_world()
    server = CameraLinkServer(model, data, lock, _Monitor(), CameraLinkConfig())
    server.start()
    sock = socket.create_connection(server.address)   # connects, never reads
    try:
        assert _wait(lambda: server.counters["clients"] == 1)
        t0 = time.monotonic()
        for k in range(20000):   # 10 s of simulation with the link's thread taking its samples
            with lock:
                mujoco.mj_step(model, data)
            if k % 20 == 0:
                time.sleep(0.0005)
        stepping_s = time.monotonic() - t0
        frames = server.counters["frames"]
        # the samples the socket's buffers could take, then skipped: 10 s of 30 Hz depth frames
        # (300, 100 kB each) did not pile up behind the simulation
        assert server.counters["skipped"] > 200, server.counters
        assert server.counters["bytes"] < 3_000_000, server.counters
    finally:
        sock.close()
        server.close()
    assert frames > 0 and stepping_s < 30.0
