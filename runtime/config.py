"""Host configuration files (JSON5 under ``deploy/``).

A host config holds three sections::

    {
      hcnav: { host: "planning_host", robot: "cassie", clock: "wall" },   // who and which clock
      zenoh: { mode: "peer", listen: {...}, connect: {...}, ... },       // a Zenoh 1.x config
      params: { ... },                                                   // the host's own settings
    }

Unknown keys are an error. ``--listen``/``--connect`` on a daemon's command line override the
endpoints of the file (tests and ``hcnav up --port-base`` use that to pick their own ports).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import json5

from messages.topics import HOSTS

CLOCKS = ("wall", "sim")
DEPLOY_DIR = Path(__file__).resolve().parent.parent / "deploy"
LOOPBACK_PORTS = {"robot_host": 7447, "perception_host": 7448, "planning_host": 7449}


class ConfigError(ValueError):
    """A configuration file is unreadable or invalid; the message names the file and field."""


@dataclass(frozen=True)
class HostConfig:
    host: str
    robot: str = "cassie"
    clock: str = "wall"
    zenoh: dict = field(default_factory=dict)
    params: dict = field(default_factory=dict)
    source: str = "<memory>"

    def __post_init__(self) -> None:
        if self.host not in HOSTS:
            raise ConfigError(f"{self.source}: hcnav.host {self.host!r} is not one of {HOSTS}")
        if not self.robot.isidentifier():
            raise ConfigError(f"{self.source}: hcnav.robot {self.robot!r} must be an identifier")
        if self.clock not in CLOCKS:
            raise ConfigError(f"{self.source}: hcnav.clock {self.clock!r} is not one of {CLOCKS}")

    def with_endpoints(self, listen: list[str] | None, connect: list[str] | None) -> "HostConfig":
        zenoh = zenoh_with_endpoints(self.zenoh, listen, connect)
        return HostConfig(self.host, self.robot, self.clock, zenoh, self.params, self.source)


def zenoh_with_endpoints(zenoh: dict, listen: list[str] | None, connect: list[str] | None) -> dict:
    """A copy of a Zenoh config with its listen/connect endpoints replaced (None: kept)."""
    out = copy.deepcopy(zenoh)
    if listen is not None:
        out.setdefault("listen", {})["endpoints"] = listen
    if connect is not None:
        out.setdefault("connect", {})["endpoints"] = connect
    return out


def read_json5(path: str | Path) -> Any:
    """A JSON5 file's content; ConfigError naming the file when it cannot be read or parsed."""
    path = Path(path)
    try:
        return json5.loads(path.read_text())
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read ({exc.strerror})") from None
    except ValueError as exc:
        raise ConfigError(f"{path}: not valid JSON5 ({exc})") from None


def load_host_config(path: str | Path) -> HostConfig:
    return parse_host_config(read_json5(path), source=str(path))


def parse_host_config(raw: Any, source: str = "<memory>") -> HostConfig:
    if not isinstance(raw, dict):
        raise ConfigError(f"{source}: top level must be an object")
    unknown = set(raw) - {"hcnav", "zenoh", "params"}
    if unknown:
        raise ConfigError(f"{source}: unknown key {sorted(unknown)[0]!r} (allowed: hcnav, zenoh, params)")
    head = raw.get("hcnav")
    if not isinstance(head, dict):
        raise ConfigError(f"{source}: missing object 'hcnav'")
    unknown = set(head) - {"host", "robot", "clock"}
    if unknown:
        raise ConfigError(f"{source}: unknown key hcnav.{sorted(unknown)[0]}")
    if "host" not in head:
        raise ConfigError(f"{source}: missing hcnav.host")
    for key in ("zenoh", "params"):
        if not isinstance(raw.get(key, {}), dict):
            raise ConfigError(f"{source}: '{key}' must be an object")
    return HostConfig(host=head["host"], robot=head.get("robot", "cassie"),
                      clock=head.get("clock", "wall"), zenoh=raw.get("zenoh", {}),
                      params=raw.get("params", {}), source=source)


def loopback_endpoints(host: str, port_base: int = 7447) -> tuple[list[str], list[str]]:
    """(listen, connect) endpoints of ``host`` in the loopback layout starting at ``port_base``."""
    offsets = {name: port - 7447 for name, port in LOOPBACK_PORTS.items()}
    connect = [f"tcp/127.0.0.1:{port_base + off}" for name, off in offsets.items() if name != host]
    if host not in offsets:  # operator tools listen nowhere and reach every host
        return [], connect
    return [f"tcp/127.0.0.1:{port_base + offsets[host]}"], connect


def default_config_path(host: str) -> Path:
    return DEPLOY_DIR / "loopback" / f"{host}.json5"


def loopback_config(host: str, port_base: int = 7447) -> HostConfig:
    """The shipped loopback config of ``host`` with its endpoints moved to ``port_base``."""
    listen, connect = loopback_endpoints(host, port_base)
    return load_host_config(default_config_path(host)).with_endpoints(listen, connect)


def from_dict_strict(cls, raw: dict, label: str):
    """``cls(**raw)`` for a frozen config dataclass, refusing unknown keys (named, with the known
    ones) and turning JSON lists into tuples."""
    if not isinstance(raw, dict):
        raise ValueError(f"{label}: expected an object, got {type(raw).__name__}")
    known = set(cls.__dataclass_fields__)
    unknown = set(raw) - known
    if unknown:
        raise ValueError(f"{label}: unknown key {sorted(unknown)[0]!r} (known: {sorted(known)})")
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in raw.items()})


def _is_number(value: Any) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, float))


def require_positive(obj: Any, names: tuple[str, ...] | list[str], label: str | None = None) -> None:
    """Raise ``ValueError`` for the first of the fields ``names`` of ``obj`` that is not a finite
    number > 0; the message names ``label`` (default: the class name), the field and the value."""
    owner = label or type(obj).__name__
    for name in names:
        value = getattr(obj, name)
        if not (_is_number(value) and math.isfinite(value) and value > 0):
            raise ValueError(f"{owner}.{name} must be a finite number > 0, got {value!r}")


def require_finite(obj: Any, names: tuple[str, ...] | list[str], label: str | None = None) -> None:
    """Raise ``ValueError`` for the first of the fields ``names`` of ``obj`` that is not a finite
    number (a tuple field: every element); the message names the field and the value."""
    owner = label or type(obj).__name__
    for name in names:
        value = getattr(obj, name)
        values = value if isinstance(value, tuple) else (value,)
        if not all(_is_number(v) and math.isfinite(v) for v in values):
            raise ValueError(f"{owner}.{name} must be finite, got {value!r}")
