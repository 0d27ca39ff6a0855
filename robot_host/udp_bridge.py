"""``UdpBridgeBackend``: the controller's ``Backend`` on a robot reached by UDP packets at 2 kHz.

The robot drives the timing: ``step()`` waits for the next valid sensor packet, ``read_sensors()``
returns the newest one, ``write_torques()`` answers it with a motor packet (``udp_packets``).
Start with ``connect()``: it sends hello packets (damping mode, ``NO_SENSOR_SEQ``) until the
first sensor packet arrives.  The packets are the ``wire``'s (``udp_wire``: the biped's by default,
``cassie_udp.CassieWire`` for Cassie's ``cassie_out_t`` / ``cassie_user_in_t``, which has no
hellos, no status and computes damping torques itself).

Every datagram is checked in this order and counted in ``LinkCounters`` (docs/udp_packets.md):

| check | counted as | packet |
|---|---|---|
| size, magic, version, CRC, flags, non-finite | ``malformed`` (by ``reason``) | rejected |
| not from the robot's address | ``foreign`` | rejected |
| seq equal to the newest accepted | ``duplicate`` | rejected |
| seq older than the newest accepted | ``out_of_order`` | rejected |
| seq older, first packet after a link loss | ``robot_restarts`` | accepted |
| seq jumps by d > 1 | ``lost`` += d - 1 | accepted |
| arrives more than ``late_after_s`` after the previous valid one | ``late`` | accepted |

Link loss: when no valid sensor packet has arrived for ``link_timeout_s`` (10 ms), the bridge
enters damping mode: it sends a damping-mode motor packet at once, then one per control period
while the link is down (from ``step()``, which then returns after one period without new data)
and in answer to every sensor packet after the link is back.  While the link is down these are
hellos (``NO_SENSOR_SEQ``), so a robot that restarted learns the controller's address again.
It reports the transition through
``damping`` / ``link_up`` / ``damping_since_s`` and the ``on_event`` hook (``LinkEvent``).  Only
``resume()`` returns to torque mode; the bridge never does so by itself.  Sensor packets whose
status says the robot itself is damping (``STATUS_DAMPING``) raise a ``robot_damping`` event on
the change.  Times are ``time.monotonic()`` seconds.
"""

from __future__ import annotations

import math
import select
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from robot_host.backend import SensorReading
from robot_host.udp_packets import STATUS_DAMPING, LinkCounts, MotorMode
from robot_host.udp_wire import BipedWire
from runtime.config import require_positive

_RECV_BYTES = 2048


class LinkTimeout(RuntimeError):
    """No valid sensor packet from the robot in time."""


@dataclass(frozen=True)
class UdpBridgeConfig:
    link_timeout_s: float = 0.010
    control_period_s: float = 0.0005
    late_after_s: float = 0.001
    local_host: str = "0.0.0.0"

    def __post_init__(self) -> None:
        require_positive(self, ("link_timeout_s", "control_period_s", "late_after_s"))
        if self.link_timeout_s < self.control_period_s:
            raise ValueError(f"link_timeout_s {self.link_timeout_s!r} is shorter than one control "
                             f"period {self.control_period_s!r}")


@dataclass(frozen=True)
class LinkEvent:
    kind: str          # "link_lost", "link_restored", "resumed", "robot_damping", "robot_torque"
    stamp_s: float     # time.monotonic()
    detail: str


@dataclass
class LinkCounters(LinkCounts):
    """Running counts of the link from the controller's side (see the module table)."""

    motor_sent: int = 0
    damping_sent: int = 0
    link_losses: int = 0
    robot_restarts: int = 0


def parse_udp_target(text: str) -> tuple[str, int]:
    """``"udp:HOST:PORT"`` (as in ``hcnav up --robot udp:10.10.10.3:25000``) -> (HOST, PORT)."""
    return parse_target(text, "udp")


def parse_target(text: str, kind: str) -> tuple[str, int]:
    """``"KIND:HOST:PORT"`` -> (HOST, PORT)."""
    head, sep, rest = text.partition(":")
    host, sep2, port = rest.rpartition(":")
    if head != kind or not sep or not sep2 or not host or not port.isdigit():
        raise ValueError(f"robot address must look like {kind}:HOST:PORT, got {text!r}")
    if not 0 < int(port) < 65536:
        raise ValueError(f"robot port must be in 1..65535, got {text!r}")
    return host, int(port)


def _resolve(addr: tuple[str, int]) -> tuple[str, int]:
    host, port = addr
    if not isinstance(port, int) or not 0 < port < 65536:
        raise ValueError(f"robot port must be in 1..65535, got {port!r}")
    return socket.getaddrinfo(host, port, socket.AF_INET, socket.SOCK_DGRAM)[0][4][:2]


class UdpBridgeBackend:
    """``Backend`` over UDP, e.g. ``UdpBridgeBackend(("10.10.10.3", 25000), 25001)``.

    Not thread-safe: call every method, ``resume()`` included, from the thread running the loop;
    ``on_event`` runs in that thread too.
    """

    def __init__(self, robot_addr: tuple[str, int], local_port: int = 0,
                 config: UdpBridgeConfig = UdpBridgeConfig(),
                 on_event: Callable[[LinkEvent], None] | None = None, wire=None) -> None:
        if not isinstance(local_port, int) or not 0 <= local_port < 65536:
            raise ValueError(f"local_port must be in 0..65535, got {local_port!r}")
        self.wire = BipedWire() if wire is None else wire
        self.n_motors = self.wire.n_motors
        self.config = config
        self.robot_addr = _resolve(robot_addr)
        self.on_event = on_event
        self.counters = LinkCounters()
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind((config.local_host, local_port))
        self._sock.setblocking(False)
        self.local_port: int = self._sock.getsockname()[1]
        self._reading: SensorReading | None = None
        self.last_seq: int | None = None
        self.robot_status = 0
        self.robot_motor_rejects = 0
        self._motor_seq = 0
        self._damping = False
        self._link_up = False
        self.damping_since_s: float | None = None
        self.last_rx_s = time.monotonic()     # the link-loss clock starts at construction
        self._last_damping_tx_s = -math.inf
        self._zero = np.zeros(self.n_motors)

    # -- state ----------------------------------------------------------------------------------
    @property
    def damping(self) -> bool:
        """True while the bridge commands damping (after a link loss, until ``resume()``)."""
        return self._damping

    @property
    def link_up(self) -> bool:
        return self._link_up

    @property
    def robot_damping(self) -> bool:
        return bool(self.robot_status & STATUS_DAMPING)

    # -- Backend protocol -------------------------------------------------------------------------
    def connect(self, timeout_s: float = 2.0) -> SensorReading:
        """Say hello until the first sensor packet arrives; ``LinkTimeout`` after timeout_s."""
        deadline = time.monotonic() + timeout_s
        while self._reading is None:
            now = time.monotonic()
            if now >= deadline:
                raise LinkTimeout(f"no sensor packet from {self.robot_addr} in {timeout_s} s")
            self._send(MotorMode.DAMPING, self._zero, None)
            self._wait_and_drain(min(0.05, deadline - now))
        self.last_rx_s = time.monotonic()
        return self._reading

    def read_sensors(self) -> SensorReading:
        if self._reading is None:
            raise LinkTimeout(f"no sensor packet from {self.robot_addr} yet; call connect()")
        return self._reading

    def write_torques(self, tau_nm: np.ndarray) -> None:
        """Answer the newest sensor packet: torques, or damping (nothing while the link is down:
        ``step()`` then sends the damping packets)."""
        tau = np.asarray(tau_nm, dtype=float)
        if tau.shape != (self.n_motors,) or not all(map(math.isfinite, tau.tolist())):
            raise ValueError(f"torques must be {self.n_motors} finite values, got {tau!r}")
        if self.last_seq is None:
            raise LinkTimeout(f"no sensor packet from {self.robot_addr} to answer; call connect()")
        if not self._damping:
            self._send(MotorMode.TORQUE, tau, self._answer_seq())
        elif self._link_up:
            self._send(MotorMode.DAMPING, self._zero, self._answer_seq())

    def step(self) -> None:
        """Wait for the next valid sensor packet, or declare the link lost after link_timeout_s.

        While the link is down, return after one control period, having sent a damping packet.
        """
        cfg = self.config
        while True:
            now = time.monotonic()
            if self._link_up or not self._damping:
                deadline = self.last_rx_s + cfg.link_timeout_s
                if self._wait_and_drain(max(0.0, deadline - now)):
                    return
                now = time.monotonic()
                if now >= deadline:
                    self._lose_link(now)
                    return
            else:
                next_tx_s = self._last_damping_tx_s + cfg.control_period_s
                if self._wait_and_drain(max(0.0, next_tx_s - now)):
                    return
                self._send(MotorMode.DAMPING, self._zero, None)
                return

    def resume(self) -> None:
        """Leave damping mode: the next ``write_torques`` sends torques again."""
        if not self._link_up:
            raise LinkTimeout("cannot resume torque mode while the link to the robot is down")
        if self._damping:
            self._damping = False
            self.damping_since_s = None
            self._emit("resumed", "torque mode resumed on request")

    def close(self) -> None:
        self._sock.close()

    def __enter__(self) -> "UdpBridgeBackend":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- internals ------------------------------------------------------------------------------
    def _answer_seq(self) -> int | None:
        return self.last_seq

    def _send(self, mode: MotorMode, tau: np.ndarray, sensor_seq: int | None) -> None:
        """A motor packet answering ``sensor_seq`` (None: a hello, while the link is down)."""
        if mode == MotorMode.DAMPING:
            self._last_damping_tx_s = time.monotonic()
        buf = self.wire.encode_motor(self._motor_seq, sensor_seq, mode, tau, self._reading)
        if buf is None:
            return   # the wire has no hello (Cassie): the robot's own timeout damps it
        self._motor_seq = (self._motor_seq + 1) % self.wire.seq_modulus
        try:
            self._sock.sendto(buf, self.robot_addr)
        except OSError:
            pass    # an unreachable robot shows up as a lost link on the receive side
        self.counters.motor_sent += 1
        if mode == MotorMode.DAMPING:
            self.counters.damping_sent += 1

    def _lose_link(self, now: float) -> None:
        self._link_up = False
        self.counters.link_losses += 1
        was_damping = self._damping
        self._damping = True
        self._send(MotorMode.DAMPING, self._zero, None)
        if not was_damping:
            self.damping_since_s = self._last_damping_tx_s
        self._emit("link_lost", f"no valid sensor packet for {now - self.last_rx_s:.4f} s; "
                                f"motors commanded to damping")

    def _emit(self, kind: str, detail: str) -> None:
        if self.on_event is not None:
            self.on_event(LinkEvent(kind, time.monotonic(), detail))

    def _wait_and_drain(self, wait_s: float) -> bool:
        """Wait up to wait_s for datagrams; True once a new valid sensor packet was accepted."""
        got = False
        while True:
            try:
                buf, addr = self._sock.recvfrom(_RECV_BYTES)
            except BlockingIOError:
                if got or wait_s <= 0:
                    return got
                readable, _, _ = select.select([self._sock], [], [], wait_s)
                wait_s = 0.0
                if not readable:
                    return got
                continue
            except ConnectionError:
                continue    # ICMP port unreachable from an earlier send: nothing to read
            got |= self._accept(buf, addr)

    def _accept(self, buf: bytes, addr) -> bool:
        c = self.counters
        packet = c.unpack(self.wire.decode_sensor, buf)
        if packet is None:
            return False
        if addr[:2] != self.robot_addr:
            c.foreign += 1
            return False
        d = None
        if self.last_seq is not None:
            d = c.check_sequence(packet.seq, self.last_seq, older_ok=not self._link_up,
                                 delta=self.wire.seq_delta)
            if d is None:
                return False
            if d < 0:
                c.robot_restarts += 1   # after an outage, a sequence that starts over
        now = time.monotonic()
        if self._reading is not None and now - self.last_rx_s > self.config.late_after_s:
            c.late += 1
        c.accepted += 1
        first = self._reading is None
        self.last_seq = packet.seq
        self._reading = self.wire.stamp(packet, d)
        self.last_rx_s = now
        self.robot_motor_rejects = packet.motor_rejects
        was_robot_damping = self.robot_damping
        self.robot_status = packet.status
        if self.robot_damping != was_robot_damping and not first:
            self._emit("robot_damping" if self.robot_damping else "robot_torque",
                       f"robot status {packet.status:#x} at sensor packet {packet.seq}")
        if not self._link_up:
            self._link_up = True
            if self.counters.link_losses:
                self._emit("link_restored", f"sensor packets again from packet {packet.seq}; "
                           + ("still damping until resume()" if self._damping else "torque mode"))
        return True
