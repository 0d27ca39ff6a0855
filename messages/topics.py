"""The topic table of docs/design.md §1, as data: the one place that names keys, rates and QoS.

``key_template`` holds ``{robot}`` (and ``{host}`` for per-host keys). Rates are defaults in Hz
(None = on demand). QoS values are plain strings so this module imports no transport; the bus maps
them onto Zenoh's enums.
"""

from __future__ import annotations

from dataclasses import dataclass

from messages import types as t

RELIABILITIES = ("reliable", "best_effort")
PRIORITIES = ("real_time", "interactive_high", "interactive_low", "data_high", "data", "data_low",
              "background")
CONGESTIONS = ("drop", "block")
HOSTS = ("robot_host", "perception_host", "planning_host", "operator", "ros2_gateway")


@dataclass(frozen=True)
class Topic:
    name: str
    key_template: str
    message: type
    rate_hz: float | None
    publisher: str
    reliability: str = "reliable"
    priority: str = "data"
    congestion: str = "drop"
    express: bool = False
    latest_only: bool = False  # subscribers keep only the newest sample

    def __post_init__(self) -> None:
        if self.reliability not in RELIABILITIES:
            raise ValueError(f"{self.name}: reliability {self.reliability!r} not in {RELIABILITIES}")
        if self.priority not in PRIORITIES:
            raise ValueError(f"{self.name}: priority {self.priority!r} not in {PRIORITIES}")
        if self.congestion not in CONGESTIONS:
            raise ValueError(f"{self.name}: congestion {self.congestion!r} not in {CONGESTIONS}")
        if self.rate_hz is not None and not self.rate_hz > 0:
            raise ValueError(f"{self.name}: rate_hz must be positive, got {self.rate_hz}")
        if self.publisher not in HOSTS + ("any",):
            raise ValueError(f"{self.name}: publisher {self.publisher!r} not a known host")

    def key(self, robot: str = "cassie", host: str | None = None) -> str:
        if "{host}" in self.key_template:
            if host is None:
                raise ValueError(f"topic {self.name} needs a host name")
            return self.key_template.format(robot=robot, host=host)
        return self.key_template.format(robot=robot)


_TABLE = (
    Topic("sensors/depth", "hcnav/{robot}/sensors/depth", t.DepthFrame, 30.0, "robot_host",
          reliability="best_effort", priority="data_high", congestion="drop", latest_only=True),
    Topic("state/odom", "hcnav/{robot}/state/odom", t.Odometry, 30.0, "robot_host",
          priority="interactive_high", congestion="drop", express=True, latest_only=True),
    Topic("state/robot", "hcnav/{robot}/state/robot", t.RobotState, 100.0, "robot_host",
          priority="interactive_high", congestion="drop", express=True, latest_only=True),
    Topic("map/grid", "hcnav/{robot}/map/grid", t.MapGrid, 5.0, "perception_host",
          priority="data", congestion="drop", latest_only=True),
    Topic("map/voxels", "hcnav/{robot}/map/voxels", t.MapVoxels, 0.5, "perception_host",
          priority="data_low", congestion="drop", latest_only=True),
    Topic("nav/goal", "hcnav/{robot}/nav/goal", t.Goal, None, "operator",
          priority="interactive_low", congestion="block"),
    Topic("nav/global_path", "hcnav/{robot}/nav/global_path", t.GlobalPath, 1.0, "planning_host",
          priority="data", latest_only=True),
    Topic("nav/local_plan", "hcnav/{robot}/nav/local_plan", t.LocalPlan, 1.0, "planning_host",
          priority="data", latest_only=True),
    Topic("nav/reactive_plan", "hcnav/{robot}/nav/reactive_plan", t.ReactivePlan, 10.0,
          "planning_host", priority="data", latest_only=True),
    Topic("control/cmd", "hcnav/{robot}/control/cmd", t.WalkCommand, 10.0, "planning_host",
          reliability="reliable", priority="real_time", congestion="drop", express=True,
          latest_only=True),
    Topic("clock", "hcnav/{robot}/clock", t.Clock, 200.0, "robot_host",
          priority="real_time", congestion="drop", express=True, latest_only=True),
    Topic("events", "hcnav/{robot}/events", t.Event, None, "any",
          reliability="reliable", priority="interactive_high", congestion="block"),
    Topic("health", "hcnav/{robot}/health/{host}", t.Health, 1.0, "any",
          priority="background", latest_only=True),
)

TOPICS: dict[str, Topic] = {topic.name: topic for topic in _TABLE}

ALIVE_KEY = "hcnav/{robot}/alive/{host}"


def topic(name: str) -> Topic:
    try:
        return TOPICS[name]
    except KeyError:
        raise KeyError(f"unknown topic {name!r}; known: {sorted(TOPICS)}") from None


def alive_key(robot: str, host: str = "*") -> str:
    return ALIVE_KEY.format(robot=robot, host=host)
