"""Which robot the robot host runs: the simulated robots and the ``--robot`` backends (light: no
MuJoCo, so ``hcnav up`` can check its argument before starting anything).

| ``--robot`` | backend |
|---|---|
| ``sim`` | the config's ``params.robot`` simulated in the robot host (default: the biped) |
| ``biped``, ``cassie`` | that robot simulated in the robot host, whatever the config says |
| ``udp:HOST:PORT`` | a robot (or ``robot_host.udp_sim``) behind the biped's UDP packets |
| ``cassie-udp:HOST:PORT`` | Cassie (or ``robot_host.cassie_udp_sim``) behind its ``cassie_out_t`` / ``cassie_user_in_t`` packets |
"""

from __future__ import annotations

ROBOTS = ("biped", "cassie")   # the simulated robots; the first is the default
BACKENDS = "sim, " + ", ".join(ROBOTS) + ", udp:HOST:PORT or cassie-udp:HOST:PORT"
UDP_PREFIXES = ("udp:", "cassie-udp:")
UDP_ROBOTS = {"udp": "biped", "cassie-udp": "cassie"}  # a UDP backend's prefix -> the robot behind it


def check_backend(text: str) -> str:
    """``text`` if it names a robot backend (table above), else ValueError."""
    if text != "sim" and text not in ROBOTS and not text.startswith(UDP_PREFIXES):
        raise ValueError(f"robot backend {text!r}: use {BACKENDS}")
    return text


def robot_of(backend: str) -> str | None:
    """The robot a backend runs (``biped``, ``cassie``), or None for ``sim`` (the config says)."""
    if backend in ROBOTS:
        return backend
    return UDP_ROBOTS.get(backend.partition(":")[0]) if backend.startswith(UDP_PREFIXES) else None


def parse_address(text: str, what: str = "camera link") -> tuple[str, int]:
    """``HOST:PORT`` -> (host, port), or ValueError naming ``what``."""
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"{what} address must look like HOST:PORT, got {text!r}")
    return host, int(port)
