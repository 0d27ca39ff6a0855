"""Fall and collision detection on the simulated robot (the simulator is the judge here).

- Fall: pelvis less than ``min_pelvis_height_m`` (0.4 m) above the ground under it, torso tilt
  (angle between the pelvis z axis and the world z axis) over ``max_tilt_rad`` (45 deg), or a
  robot geometry other than a foot touching a ``ground*`` geometry.
- Collision: any robot geometry (``robot/...``, sensor head included) touching a ``world/*``
  geometry.  Each contact pair is reported once when it starts touching.

Events are frozen ``MonitorEvent`` values with the simulation time, the kind (``"fall"`` or
``"collision"``), a reason and the geometry names involved.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from robot_host import biped_constants as bc

_OTHER, _FOOT, _ROBOT, _GROUND, _WORLD = range(5)


@dataclass(frozen=True)
class MonitorConfig:
    min_pelvis_height_m: float = 0.4
    max_tilt_rad: float = math.radians(45.0)

    def __post_init__(self) -> None:
        if not self.min_pelvis_height_m > 0:
            raise ValueError(f"min_pelvis_height_m must be > 0, got {self.min_pelvis_height_m!r}")
        if not 0 < self.max_tilt_rad < math.pi:
            raise ValueError(f"max_tilt_rad must be in (0, pi), got {self.max_tilt_rad!r}")


@dataclass(frozen=True)
class MonitorEvent:
    stamp_s: float
    kind: str            # "fall" or "collision"
    reason: str          # "pelvis_low", "tilt", "body_on_ground", "contact"
    geoms: tuple[str, ...] = ()


def _classify(name: str) -> int:
    if name in bc.FOOT_GEOMS:
        return _FOOT
    if name.startswith(bc.ROBOT_GEOM_PREFIX):
        return _ROBOT
    if name.startswith(bc.GROUND_GEOM_PREFIX):
        return _GROUND
    if name.startswith(bc.WORLD_GEOM_PREFIX):
        return _WORLD
    return _OTHER


class SafetyMonitor:
    """Watches a MuJoCo model/data pair; ``check`` returns the events that started now."""

    def __init__(self, model: mujoco.MjModel, config: MonitorConfig = MonitorConfig(),
                 ground_height_fn: Callable[[float, float], float] | None = None) -> None:
        self.model = model
        self.config = config
        self._ground_height = ground_height_fn or (lambda x, y: 0.0)
        self._names = [model.geom(i).name for i in range(model.ngeom)]
        self._cls = np.array([_classify(n) for n in self._names], dtype=int)
        self._pelvis_id = model.body(bc.PELVIS_BODY).id
        self._cos_tilt = math.cos(config.max_tilt_rad)
        self._active_pairs: set[tuple[int, int]] = set()
        self.events: list[MonitorEvent] = []
        self.fall_time_s: float | None = None

    @property
    def fallen(self) -> bool:
        return self.fall_time_s is not None

    def check(self, data: mujoco.MjData) -> list[MonitorEvent]:
        new: list[MonitorEvent] = []
        stamp = float(data.time)
        pos = data.xpos[self._pelvis_id]
        z_axis_up = data.xmat[self._pelvis_id][8]
        if not self.fallen:
            height = float(pos[2]) - self._ground_height(float(pos[0]), float(pos[1]))
            if height < self.config.min_pelvis_height_m:
                new.append(MonitorEvent(stamp, "fall", "pelvis_low", ()))
            elif z_axis_up < self._cos_tilt:
                new.append(MonitorEvent(stamp, "fall", "tilt", ()))
        pairs = set()
        ncon = data.ncon
        if ncon:
            geom = data.contact.geom[:ncon]
            cls = self._cls
            for g1, g2 in geom.tolist():
                c1, c2 = cls[g1], cls[g2]
                if c1 > c2:
                    g1, g2, c1, c2 = g2, g1, c2, c1
                if c2 == _WORLD and c1 in (_FOOT, _ROBOT):
                    kind, reason = "collision", "contact"
                elif c1 == _ROBOT and c2 == _GROUND:
                    kind, reason = "fall", "body_on_ground"
                else:
                    continue
                pair = (g1, g2)
                if pair in pairs:
                    continue
                pairs.add(pair)
                if pair in self._active_pairs:
                    continue
                if kind == "fall" and (self.fallen or any(e.kind == "fall" for e in new)):
                    continue
                new.append(MonitorEvent(stamp, kind, reason, (self._names[g1], self._names[g2])))
        self._active_pairs = pairs
        for event in new:
            if event.kind == "fall" and self.fall_time_s is None:
                self.fall_time_s = event.stamp_s
        self.events.extend(new)
        return new
