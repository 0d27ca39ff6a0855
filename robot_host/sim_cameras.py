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
the first closes. Samples start when a client connects, events from the simulation's start. The
server's socket is non-blocking with a small send buffer: a sample that comes due while earlier
frames are still waiting for the socket is skipped and counted, not queued, so a stalled client is
at most that buffer behind (docs/cameras.md, "Behind a UDP simulator").
"""

from __future__ import annotations

import logging
import math
import select
import socket
import struct
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field

import mujoco
import numpy as np

import messages as m
from messages.codec import MAX_MESSAGE_BYTES
from robot_host import biped_constants as bc
from robot_host.robots import parse_address
from runtime.config import from_dict_strict
from simworld.cameras import DepthCamera, DepthCameraConfig, TrackingCamera, TrackingCameraConfig, pose_from_site

MAX_FRAME_BYTES = MAX_MESSAGE_BYTES   # the largest message the bus takes
# The server socket's send buffer: about two depth frames of the default size, so a client that
# stalls holds up at most that much behind the simulation (the kernel doubles the value).
SEND_BUFFER_BYTES = 128 * 1024
_LEN = struct.Struct(">I")
_SOURCE = "sim_cameras"
_log = logging.getLogger("hcnav.camera_link")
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


# MuJoCo's time adds its step up and drifts off the decimal grid (0.68999999999998 for 0.69): a
# time this close to a grid point is on it
_GRID_EPS_S = 1e-9


def _next_on_grid(t_s: float, period_s: float) -> float:
    """The first point of the grid k * period after the period ``t_s`` falls in."""
    return (math.floor(t_s / period_s + 1e-6) + 1) * period_s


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
        self.counters = {"clients": 0, "frames": 0, "bytes": 0, "skipped": 0, "send_errors": 0, "errors": 0}
        self.last_error: str | None = None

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
            conn.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, SEND_BUFFER_BYTES)
            conn.setblocking(False)
            try:
                self._stream(conn)
            except OSError:
                self.counters["send_errors"] += 1   # the client went away: wait for the next
            except Exception as exc:  # a bug must not end the link for good: count it, serve on
                self._error(exc)
            finally:
                conn.close()

    def _error(self, exc: Exception) -> None:
        self.counters["errors"] += 1
        self.last_error = f"{type(exc).__name__}: {exc}"
        if self.counters["errors"] <= 5:
            print(f"camera link: {self.last_error}", file=sys.stderr, flush=True)

    def _frame(self, msg, stamp_s: float) -> bytes:
        payload = m.encode(msg, stamp_s=stamp_s, seq=self._seq, source=_SOURCE)
        self._seq += 1
        self.counters["frames"] += 1
        self.counters["bytes"] += len(payload) + _LEN.size
        return _LEN.pack(len(payload)) + payload

    def _sample(self, name: str, snap: mujoco.MjData, wall0: float, sim0: float):
        t = float(snap.time)
        if name == "clock":
            wall = time.monotonic() - wall0
            rtf = (t - sim0) / wall if wall > 0 else 0.0
            return m.Clock(sim_time_s=t, real_time_factor=min(max(rtf, 0.0), 1e6))
        return self.cameras.odometry(snap) if name == "odom" else self.cameras.depth(snap)

    def _stream(self, conn: socket.socket) -> None:
        """Stream to ``conn`` (non-blocking) until it fails or ``close()``. ``pending`` holds the
        frames the socket has not taken yet: while it is not empty no sample is taken (one that
        comes due is skipped and counted), so at most the socket's small buffer lies between a
        sample and the client. Events (ground truth) are never skipped."""
        cfg = self.config
        periods = {"clock": 1.0 / cfg.clock_rate_hz, "odom": 1.0 / cfg.odom_rate_hz, "depth": 1.0 / cfg.depth_rate_hz}
        due = dict.fromkeys(periods, -math.inf)
        wall0, sim0 = time.monotonic(), float(self.data.time)
        pending = bytearray()

        def flush() -> None:
            if pending:
                try:
                    sent = conn.send(pending)
                except BlockingIOError:
                    return
                del pending[:sent]

        while not self._stop.is_set():
            while self._events_sent < len(self.monitor.events):   # ground truth first: it ends a run
                ev = self.monitor.events[self._events_sent]
                try:
                    pending += self._frame(monitor_event(ev), float(ev.stamp_s))
                except Exception as exc:  # a malformed event is reported, not fatal
                    self._error(exc)
                self._events_sent += 1
            sim_t = float(self.data.time)
            ready = [name for name in periods if sim_t >= due[name] - _GRID_EPS_S]
            if ready and pending:   # the link is still sending: these samples are skipped
                for name in ready:
                    self.counters["skipped"] += 1
                    due[name] = _next_on_grid(sim_t, periods[name])
                ready = []
            if ready:
                snap = self.cameras.snapshot(self.data, self.lock)
                t = float(snap.time)
                for name in ready:   # clock, odometry, then the depth frame (the slow one)
                    if due[name] > -math.inf and t >= due[name] + periods[name]:
                        self.counters["skipped"] += int((t - due[name]) / periods[name])
                    due[name] = _next_on_grid(t, periods[name])
                    try:
                        pending += self._frame(self._sample(name, snap, wall0, sim0), t)
                    except Exception as exc:  # this sample is lost, the stream goes on
                        self._error(exc)
                    flush()
            flush()
            if pending:
                select.select([], [conn], [], 0.002)
            elif not ready:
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
        self.counters = {"connects": 0, "connect_failures": 0, "frames": 0, "rejected": 0, "disconnects": 0}
        self.last_error: str | None = None
        self.errors: deque[str] = deque(maxlen=20)   # for the owner to report (events)
        self._next_connect_report_s = 0.0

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
        _log.warning("%s", text)

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                sock = socket.create_connection(self.address, timeout=1.0)
            except OSError as exc:
                # no simulator there (yet): said at the first failure and every 10 s after, since
                # on the simulation clock nothing else of the host runs until the link is up
                self.counters["connect_failures"] += 1
                if time.monotonic() >= self._next_connect_report_s:
                    self._next_connect_report_s = time.monotonic() + 10.0
                    self._error(f"camera link {self.address[0]}:{self.address[1]}: cannot connect ({exc}); "
                                f"retrying every {self.retry_s:g} s")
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
            try:
                self.on_message(topic, env)
            except Exception as exc:  # the owner's bug: counted and said, the link goes on
                self.counters["rejected"] += 1
                self._error(f"camera link: handling a {env.header.schema} failed: {type(exc).__name__}: {exc}")
