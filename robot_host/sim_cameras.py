"""The simulated robot's camera drivers, and the link that carries them out of a UDP simulator.

``SimCameras``: the depth camera (``sensors/depth``, on the model's ``robot/depth_camera`` site)
and the tracking camera (``state/odom``, the pelvis) of a simulated robot, rendered from a copy of
its state. The robot host's simulator (``RobotSimNode``) publishes them itself.

A real robot's cameras are not on its low-level UDP link: their drivers run on the robot's
computer beside the controller. Behind the UDP simulators (``python -m robot_host.udp_sim`` /
``cassie_udp_sim --cameras PORT``) the simulated cameras stand in for those drivers:
``CameraLinkServer`` renders them from the simulator's own state and streams them over a loopback
TCP link to the robot host's bridge (``python -m robot_host --robot cassie-udp:H:P --cameras
H:PORT``), whose ``CameraLinkClient`` hands them to the bus. The link carries, on the simulation
clock (MuJoCo's ``data.time``):

| message | rate | bridge publishes on |
|---|---|---|
| ``Odometry`` (the tracking camera) | ``odom_rate_hz`` (30 Hz) | ``state/odom`` |
| ``DepthFrame`` (the depth camera) | ``depth_rate_hz`` (30 Hz) | ``sensors/depth`` |
| ``Clock`` (the simulation time, the measured real-time factor) | ``clock_rate_hz`` (200 Hz) | ``clock``, and advances its simulation clock |
| ``Event`` (the simulator's ground-truth monitor: a fall, a collision) | when it happens | ``events`` |

Framing: each frame is a 4-byte big-endian length, then one hcnav message as ``messages.encode``
packs it (header and body; the header's stamp is the simulation time the sample was taken). A
frame over ``MAX_FRAME_BYTES`` or one that does not decode ends the connection (counted
``rejected``); the client connects again. One client at a time: a second connection waits until
the first closes. Streams start when a client connects (nothing is queued before) and a sample
that comes due while the previous one is still being sent is skipped, not queued: the link never
falls behind the simulation.
"""

from __future__ import annotations

import math
import socket
import struct
import threading
import time
from collections import deque
from dataclasses import dataclass, field

import mujoco
import numpy as np

import messages as m
from robot_host import biped_constants as bc
from robot_host.robots import parse_address
from runtime.config import from_dict_strict
from simworld.cameras import DepthCamera, DepthCameraConfig, TrackingCamera, TrackingCameraConfig, pose_from_site

MAX_FRAME_BYTES = 4 << 20
_LEN = struct.Struct(">I")
_SOURCE = "sim_cameras"
TOPIC_OF = {"hcnav.Odometry": "state/odom", "hcnav.DepthFrame": "sensors/depth",
            "hcnav.Clock": "clock", "hcnav.Event": "events"}


class SimCameras:
    """The depth and tracking cameras of one simulated robot, rendered from a copy of its state."""

    def __init__(self, model: mujoco.MjModel, depth: DepthCameraConfig = DepthCameraConfig(),
                 tracking: TrackingCameraConfig = TrackingCameraConfig()) -> None:
        self.model = model
        self.depth_cam = DepthCamera(model, depth)
        self.tracker = TrackingCamera(model, tracking)
        self._data = mujoco.MjData(model)

    def snapshot(self, data: mujoco.MjData, lock: threading.Lock) -> mujoco.MjData:
        """A copy of ``data``'s state (taken under ``lock``) with the kinematics and body velocities
        the cameras read."""
        copy = self._data
        with lock:
            copy.qpos[:] = data.qpos
            copy.qvel[:] = data.qvel
            copy.time = data.time
        mujoco.mj_kinematics(self.model, copy)
        mujoco.mj_comPos(self.model, copy)  # cdof, needed by mj_comVel
        mujoco.mj_comVel(self.model, copy)  # cvel: the odometry's velocities
        return copy

    def odometry(self, snapshot: mujoco.MjData) -> m.Odometry:
        return self.tracker.measure(snapshot, float(snapshot.time))

    def depth(self, snapshot: mujoco.MjData) -> m.DepthFrame:
        true_pose = pose_from_site(self.model, snapshot, bc.DEPTH_CAMERA_SITE)
        # rays from where the camera is; the frame reports the pose in the (drifting) odometry frame
        return self.depth_cam.render(snapshot, true_pose, T_world_camera_reported=self.tracker.to_odom_frame(true_pose))


def monitor_event(ev) -> m.Event:
    """The bus's ``Event`` for a ground-truth monitor's fall or collision (``simworld`` monitor)."""
    kind = m.EventKind.FALL if ev.kind == "fall" else m.EventKind.COLLISION
    return m.Event(kind, m.Severity.ERROR, f"{ev.kind}: {ev.reason}"[:1024], float(ev.stamp_s), tuple(ev.geoms))


def _rate(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and 0 < value <= 2000):
        raise ValueError(f"camera link {name} must be in (0, 2000] Hz, got {value!r}")


@dataclass(frozen=True)
class CameraLinkConfig:
    bind_host: str = "127.0.0.1"
    port: int = 0  # 0: any free port (CameraLinkServer.address)
    odom_rate_hz: float = 30.0
    depth_rate_hz: float = 30.0
    clock_rate_hz: float = 200.0
    depth_camera: dict = field(default_factory=dict)  # DepthCameraConfig keys; not given: defaults
    tracking_camera: dict = field(default_factory=dict)  # TrackingCameraConfig keys

    def __post_init__(self) -> None:
        for name in ("odom_rate_hz", "depth_rate_hz", "clock_rate_hz"):
            _rate(name, getattr(self, name))
        if not (isinstance(self.port, int) and 0 <= self.port <= 65535):
            raise ValueError(f"camera link port must be in [0, 65535], got {self.port!r}")
        for name, cls in (("depth_camera", DepthCameraConfig), ("tracking_camera", TrackingCameraConfig)):
            from_dict_strict(cls, getattr(self, name), f"camera link {name}")   # ValueError naming the key

    @staticmethod
    def from_dict(raw: dict) -> "CameraLinkConfig":
        return from_dict_strict(CameraLinkConfig, raw, "camera link")


class CameraLinkServer:
    """The simulated cameras of a simulator that steps ``data`` in another thread (under ``lock``),
    streamed to one TCP client at a time; ``monitor`` (a ground-truth monitor with ``events``)
    supplies the falls and collisions. ``start()`` runs it in a thread, ``close()`` ends it."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, lock: threading.Lock, monitor,
                 config: CameraLinkConfig = CameraLinkConfig()) -> None:
        self.config = config
        self.data, self.lock, self.monitor = data, lock, monitor
        self.cameras = SimCameras(model, DepthCameraConfig(**config.depth_camera),
                                  TrackingCameraConfig(**config.tracking_camera))
        self._listen = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._listen.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._listen.bind((config.bind_host, config.port))
        self._listen.listen(1)
        self._listen.settimeout(0.2)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._seq = 0
        self._events_sent = 0
        self.counters = {"clients": 0, "frames": 0, "bytes": 0, "skipped": 0, "send_errors": 0}

    @property
    def address(self) -> tuple[str, int]:
        return self._listen.getsockname()[:2]

    def start(self) -> None:
        self._thread = threading.Thread(target=self._serve, name="camera-link", daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
        self._listen.close()

    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self._listen.accept()
            except (TimeoutError, socket.timeout):
                continue
            except OSError:
                return
            self.counters["clients"] += 1
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            try:
                self._stream(conn)
            except OSError:
                self.counters["send_errors"] += 1
            finally:
                conn.close()

    def _frame(self, msg, stamp_s: float) -> bytes:
        payload = m.encode(msg, stamp_s=stamp_s, seq=self._seq, source=_SOURCE)
        self._seq += 1
        return _LEN.pack(len(payload)) + payload

    def _stream(self, conn: socket.socket) -> None:
        cfg = self.config
        periods = {"clock": 1.0 / cfg.clock_rate_hz, "odom": 1.0 / cfg.odom_rate_hz, "depth": 1.0 / cfg.depth_rate_hz}
        due = dict.fromkeys(periods, -math.inf)
        wall0, sim0 = time.monotonic(), float(self.data.time)
        while not self._stop.is_set():
            sim_t = float(self.data.time)
            frames = []
            while self._events_sent < len(self.monitor.events):   # ground truth first: it ends a run
                ev = self.monitor.events[self._events_sent]
                self._events_sent += 1
                frames.append(self._frame(monitor_event(ev), float(ev.stamp_s)))
            ready = [name for name in periods if sim_t >= due[name]]
            if ready:
                snap = self.cameras.snapshot(self.data, self.lock)
                t = float(snap.time)
                for name in ready:
                    if due[name] > -math.inf and t >= due[name] + periods[name]:
                        self.counters["skipped"] += int((t - due[name]) / periods[name])
                    due[name] = (math.floor(t / periods[name]) + 1) * periods[name]   # on the period's grid
                    if name == "clock":
                        wall = time.monotonic() - wall0
                        rtf = (t - sim0) / wall if wall > 0 else 0.0
                        msg = m.Clock(sim_time_s=t, real_time_factor=min(max(rtf, 0.0), 1e6))
                    elif name == "odom":
                        msg = self.cameras.odometry(snap)
                    else:
                        msg = self.cameras.depth(snap)
                    frames.append(self._frame(msg, t))
            for buf in frames:
                conn.sendall(buf)
                self.counters["frames"] += 1
                self.counters["bytes"] += len(buf)
            if not frames:
                time.sleep(0.0005)


class CameraLinkClient:
    """The robot host's end of the camera link: connects to ``address`` (and again after a loss),
    reads the frames and calls ``on_message(topic, envelope)`` for each (``TOPIC_OF``) from its own
    thread. A bad frame ends the connection and is counted; nothing raises out of the thread."""

    def __init__(self, address: tuple[str, int], on_message, retry_s: float = 0.2) -> None:
        self.address = address
        self.on_message = on_message
        self.retry_s = retry_s
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._sock: socket.socket | None = None
        self.counters = {"connects": 0, "frames": 0, "rejected": 0, "disconnects": 0}
        self.last_error: str | None = None
        self.errors: deque[str] = deque(maxlen=20)

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="camera-link-client", daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        sock = self._sock
        if sock is not None:
            try:
                sock.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
        if self._thread is not None:
            self._thread.join(2.0)

    def _error(self, text: str) -> None:
        self.last_error = text
        self.errors.append(text)

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                sock = socket.create_connection(self.address, timeout=1.0)
            except OSError:
                self._stop.wait(self.retry_s)
                continue
            sock.settimeout(None)
            self._sock = sock
            self.counters["connects"] += 1
            try:
                self._read(sock)
            except (OSError, ConnectionError) as exc:
                if not self._stop.is_set():
                    self._error(f"camera link {self.address}: {exc}")
            finally:
                self._sock = None
                sock.close()
                self.counters["disconnects"] += 1

    def _read_exact(self, sock: socket.socket, n: int) -> bytes:
        buf = bytearray()
        while len(buf) < n:
            chunk = sock.recv(n - len(buf))
            if not chunk:
                raise ConnectionError("closed by the simulator")
            buf += chunk
        return bytes(buf)

    def _read(self, sock: socket.socket) -> None:
        while not self._stop.is_set():
            (size,) = _LEN.unpack(self._read_exact(sock, _LEN.size))
            if size > MAX_FRAME_BYTES:
                self.counters["rejected"] += 1
                self._error(f"camera link: a frame of {size} bytes (more than {MAX_FRAME_BYTES}); reconnecting")
                return
            payload = self._read_exact(sock, size)
            try:
                env = m.decode(payload)
            except m.DecodeError as exc:
                self.counters["rejected"] += 1
                self._error(f"camera link: a frame that does not decode ({exc}); reconnecting")
                return
            topic = TOPIC_OF.get(env.header.schema)
            if topic is None:
                self.counters["rejected"] += 1
                self._error(f"camera link: an unexpected message {env.header.schema!r}; reconnecting")
                return
            self.counters["frames"] += 1
            self.on_message(topic, env)
