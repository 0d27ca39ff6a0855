"""The gateway's settings: the ``params`` section of ``deploy/*/ros2_gateway.json5``.

The hcnav side of the gateway is the host config's ``zenoh`` section, like every host's (TLS and the
ACL in the secure layouts). The ROS 2 side is a second, separate Zenoh session, ``ros2_zenoh``: it
reaches the ROS 2 machines' rmw_zenoh router (``ros2 run rmw_zenoh_cpp rmw_zenohd``) and nothing of
hcnav, so no ROS 2 node can reach an hcnav key; what crosses is what this gateway maps.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field, fields

from ros2_gateway import rmw_zenoh as rz
from ros2_gateway.mapping import SOURCES, Frames
from runtime.config import zenoh_with_endpoints


def _default_ros2_zenoh() -> dict:
    return {"mode": "peer", "listen": {"endpoints": ["tcp/127.0.0.1:7450"]}, "connect": {"endpoints": []},
            "scouting": {"multicast": {"enabled": False}}}


@dataclass(frozen=True)
class GatewayParams:
    domain_id: int = 0  # ROS_DOMAIN_ID of the ROS 2 side
    namespace: str = "/"  # ROS 2 namespace of the node and of its relative topic names
    node_name: str = "hcnav_gateway"  # the ROS 2 node's name (letters, digits and _), as ros2 node list shows it
    # tf frame ids of the ROS 2 messages (mapping.Frames): world, base (the pelvis), heading, camera;
    # goals must come in the world frame
    frames: Frames = Frames()
    forward: tuple[str, ...] = SOURCES  # the hcnav topics published to ROS 2
    accept_goals: bool = True  # forward geometry_msgs/PoseStamped on goal_pose to nav/goal
    goal_rate_hz: float = 20.0  # how often received goals are handed to hcnav
    ros2_zenoh: dict = field(default_factory=_default_ros2_zenoh)  # the ROS 2 side's Zenoh session

    def __post_init__(self) -> None:
        if not isinstance(self.domain_id, int) or not 0 <= self.domain_id <= 232:
            raise ValueError(f"domain_id {self.domain_id!r}: an integer in 0..232 (ROS_DOMAIN_ID)")
        object.__setattr__(self, "namespace", rz.namespace(self.namespace))
        rz.node_name(self.node_name)
        unknown = [t for t in self.forward if t not in SOURCES]
        if unknown:
            raise ValueError(f"forward: {unknown[0]!r} has no ROS 2 mapping (mapped: {list(SOURCES)})")
        if not isinstance(self.accept_goals, bool):
            raise ValueError(f"accept_goals {self.accept_goals!r}: true or false")
        if not self.goal_rate_hz > 0:
            raise ValueError(f"goal_rate_hz {self.goal_rate_hz!r} must be positive")
        if not isinstance(self.ros2_zenoh, dict):
            raise ValueError("ros2_zenoh: a Zenoh config object")

    @staticmethod
    def from_dict(raw: dict) -> "GatewayParams":
        if not isinstance(raw, dict):
            raise ValueError(f"params: expected an object, got {type(raw).__name__}")
        known = {f.name for f in fields(GatewayParams)}
        unknown = set(raw) - known
        if unknown:
            raise ValueError(f"params: unknown key {sorted(unknown)[0]!r} (known: {sorted(known)})")
        values = dict(raw)
        if "frames" in values:
            frames = values["frames"]
            if not isinstance(frames, dict):
                raise ValueError("params.frames: expected an object")
            bad = set(frames) - {f.name for f in fields(Frames)}
            if bad:
                raise ValueError(f"params.frames: unknown key {sorted(bad)[0]!r}")
            values["frames"] = Frames(**frames)
        if "forward" in values:
            values["forward"] = tuple(values["forward"])
        return GatewayParams(**values)

    def with_ros2_endpoints(self, listen: list[str] | None, connect: list[str] | None) -> "GatewayParams":
        return dataclasses.replace(self, ros2_zenoh=zenoh_with_endpoints(self.ros2_zenoh, listen, connect))
