"""Fault injection for runs and tests: ``hcnav run ... --fault SPEC`` (repeatable).

| spec | effect |
|---|---|
| ``kill:HOST@T`` | SIGKILL the host at simulation time T s (in-process: the host is removed) |
| ``restart:HOST@T`` | start a killed host again at T s |
| ``pause:HOST@T+D`` | SIGSTOP the host at T s, SIGCONT D s later (Zenoh runs only) |
| ``partition:HOST@T+D`` | cut every network link of the host at T s, restore them D s later (Zenoh runs only) |
| ``hog:CORE@T+D`` | a busy process pinned to CPU core CORE from T s for D s (Zenoh runs only) |
| ``drop:TOPIC=P`` | every receiver drops a share P (0..1) of the messages on TOPIC (seeded) |
| ``delay:TOPIC=S`` | every receiver gets the messages on TOPIC S seconds late |
| ``drift:R`` | odometry drift: random walk of R m/sqrt(s) in position and R rad/sqrt(s) in yaw |

Receiver-side faults (drop, delay) act in the shared delivery path of every host
(``runtime.node.Context``), so they behave the same under both runtimes; over Zenoh they reach the
host processes through the ``HCNAV_FAULTS`` environment variable (JSON).
"""

from __future__ import annotations

import json
import math
import os
import random
from dataclasses import dataclass, field

from messages.topics import HOSTS, TOPICS

ENV = "HCNAV_FAULTS"
HOST_KINDS = ("kill", "restart", "pause", "partition")
TIMED_KINDS = ("pause", "partition", "hog")  # ...@T+D: the fault lasts D s
KINDS = HOST_KINDS + ("hog", "drop", "delay", "drift")


class FaultError(ValueError):
    """A fault spec that cannot be understood; the message says which and why."""


@dataclass(frozen=True)
class HostFault:
    action: str  # kill | restart | pause | partition | hog
    host: str  # "" for a hog
    at_s: float
    duration_s: float = 0.0
    core: int | None = None  # hog: the CPU core it occupies


@dataclass(frozen=True)
class FaultPlan:
    host_faults: tuple[HostFault, ...] = ()
    drop: dict = field(default_factory=dict)  # topic -> share
    delay: dict = field(default_factory=dict)  # topic -> seconds
    odom_drift: float = 0.0
    seed: int = 0

    def receiver_faults(self) -> dict:
        return {"drop": dict(self.drop), "delay": dict(self.delay), "seed": self.seed}

    def to_env(self) -> str:
        return json.dumps(self.receiver_faults())


def _number(spec: str, text: str, lo: float, hi: float) -> float:
    try:
        value = float(text)
    except ValueError:
        raise FaultError(f"fault {spec!r}: {text!r} is not a number") from None
    if not (math.isfinite(value) and lo <= value <= hi):
        raise FaultError(f"fault {spec!r}: {value} is outside [{lo}, {hi}]")
    return value


def parse_faults(specs: list[str], seed: int = 0) -> FaultPlan:
    host_faults, drop, delay, drift = [], {}, {}, 0.0
    for spec in specs:
        kind, sep, rest = spec.partition(":")
        if not sep:
            raise FaultError(f"fault {spec!r}: expected KIND:..., kinds {', '.join(KINDS)}")
        if kind in HOST_KINDS:
            host, sep, when = rest.partition("@")
            if host not in HOSTS or host == "operator" or not sep:
                raise FaultError(f"fault {spec!r}: expected {kind}:HOST@T with HOST one of robot_host, "
                                 "perception_host, planning_host")
            duration = 0.0
            if kind in TIMED_KINDS:
                start, plus, length = when.partition("+")
                if not plus:
                    raise FaultError(f"fault {spec!r}: expected {kind}:HOST@T+D")
                when, duration = start, _number(spec, length, 0.0, 1e5)
            host_faults.append(HostFault(kind, host, _number(spec, when, 0.0, 1e5), duration))
        elif kind == "hog":
            core, sep, when = rest.partition("@")
            start, plus, length = when.partition("+")
            if not (sep and plus and core.isdigit()):
                raise FaultError(f"fault {spec!r}: expected hog:CORE@T+D with CORE a CPU number")
            cores = sorted(os.sched_getaffinity(0))
            if int(core) not in cores:
                raise FaultError(f"fault {spec!r}: core {core} is not one this process may use ({cores})")
            host_faults.append(HostFault("hog", "", _number(spec, start, 0.0, 1e5), _number(spec, length, 0.0, 1e5),
                                         int(core)))
        elif kind in ("drop", "delay"):
            topic, sep, value = rest.partition("=")
            if topic not in TOPICS or not sep:
                raise FaultError(f"fault {spec!r}: expected {kind}:TOPIC=VALUE with TOPIC one of {sorted(TOPICS)}")
            if kind == "drop":
                drop[topic] = _number(spec, value, 0.0, 1.0)
            else:
                delay[topic] = _number(spec, value, 0.0, 60.0)
        elif kind == "drift":
            drift = _number(spec, rest, 0.0, 10.0)
        else:
            raise FaultError(f"fault {spec!r}: unknown kind {kind!r} ({', '.join(KINDS)})")
    return FaultPlan(tuple(sorted(host_faults, key=lambda f: f.at_s)), drop, delay, drift, seed)


class ReceiverFaults:
    """Drop or delay arriving messages per topic; used by ``Context._deliver``."""

    def __init__(self, drop: dict, delay: dict, seed: int = 0) -> None:
        self.drop, self.delay = dict(drop), dict(delay)
        self._rng = random.Random(seed)

    def dropped(self, topic: str) -> bool:
        share = self.drop.get(topic, 0.0)
        return share > 0.0 and self._rng.random() < share

    @staticmethod
    def from_env() -> "ReceiverFaults | None":
        raw = os.environ.get(ENV)
        if not raw:
            return None
        try:
            cfg = json.loads(raw)
            return ReceiverFaults(cfg.get("drop", {}), cfg.get("delay", {}), int(cfg.get("seed", 0)))
        except (ValueError, TypeError, AttributeError) as exc:
            raise FaultError(f"{ENV} is not a valid fault description: {exc}") from None
