"""Helpers of the gateway's Zenoh tests: plain loopback sessions, a sample collector, the daemon."""

import json
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import zenoh

from tests.waiting import wait_for  # noqa: F401  (the gateway tests import it from here)

REPO = Path(__file__).resolve().parents[2]


def plain_session(listen: list[str], connect: list[str]) -> zenoh.Session:
    conf = {"mode": "peer", "listen": {"endpoints": listen}, "connect": {"endpoints": connect},
            "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}}}
    return zenoh.open(zenoh.Config.from_json5(json.dumps(conf)))


class Collector:
    """Every sample of a subscription: key -> [(payload, attachment, kind)]."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.samples: dict[str, list] = {}

    def __call__(self, sample: zenoh.Sample) -> None:
        att = sample.attachment
        with self.lock:
            self.samples.setdefault(str(sample.key_expr), []).append(
                (sample.payload.to_bytes(), None if att is None else att.to_bytes(), sample.kind))

    def keys(self) -> set[str]:
        with self.lock:
            return set(self.samples)

    def get(self, key: str) -> list:
        with self.lock:
            return list(self.samples.get(key, []))


def start_gateway(config: Path, *args: str, env: dict | None = None) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "ros2_gateway", "--config", str(config), *args], cwd=REPO,
                            env=dict(os.environ, PYTHONPATH=str(REPO), **(env or {})),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)


def stop(proc: subprocess.Popen) -> int:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    return proc.returncode


def pose_stamped_cdr(store, frame: str = "odom", x: float = 3.0, y: float = -1.0,
                     q: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)) -> bytes:
    """A geometry_msgs/PoseStamped (orientation x, y, z, w) as rosbags encodes it."""
    t = store.types
    msg = t["geometry_msgs/msg/PoseStamped"](
        header=t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=5, nanosec=0), frame_id=frame),
        pose=t["geometry_msgs/msg/Pose"](
            position=t["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
            orientation=t["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3])))
    return store.serialize_cdr(msg, "geometry_msgs/msg/PoseStamped").tobytes()
