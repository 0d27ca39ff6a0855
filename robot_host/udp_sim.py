"""The simulated biped served behind the low-level UDP packets, so it behaves like the hardware.

    python -m robot_host.udp_sim --port P [--bind HOST] [--world FILE]
                                 [--lockstep | --realtime (default)] [--duration S]
                                 [--motor-timeout-ms 20] [--drop-sensor P] [--seed N]
                                 [--stats-json FILE] [--truth-log FILE.npz]
                                 [--start-offset DX,DY,DYAW] [--cameras PORT [--camera-params JSON]]

``UdpRobotSim`` serves any robot of ``robots.ROBOTS`` with its own packets (``UdpSimConfig.robot``,
``udp_wire``); ``python -m robot_host.cassie_udp_sim`` is the same simulator for Cassie.
``--drop-sensor P`` leaves a share P of the sensor packets unsent (seeded; counted
``sensor_dropped``): a lossy link, for tests.

The world is ``ClosedLoopSim``'s (biped spec + ``worlds.add_world``, robot at the scenario's
start pose, mid-step of its first stance); its ``MujocoBackend`` produces the sensor packets.
A controller connects by sending hello motor packets (``NO_SENSOR_SEQ``); the simulator answers
the address they come from, if that is its configured peer (``--peer HOST[:PORT]``, default
127.0.0.1): a datagram from any other address, hello or not, is counted ``foreign`` and dropped.

- lockstep (deterministic, for tests): it publishes a sensor packet and advances one physics step
  when the motor packet answering it arrives, so the in-process loop is reproduced bit for bit.
  A motor packet answering an older sensor packet is counted ``late`` and makes it send the
  newest sensor packet again (recovery from a lost packet).
- realtime: one physics step per 0.5 ms of wall clock, with the newest motor command, then a
  sensor packet; physics waits for the first hello.  Missed deadlines are counted
  (``overruns``) and skipped; a motor packet answering an older sensor packet is ``late``.

Motor safety (Cassie's damping mode): if no valid motor packet arrives for ``motor_timeout_s``
(20 ms), the motors switch to joint damping tau = -K_d qdot by themselves
(``STATUS_MOTOR_TIMEOUT``); a damping-mode motor packet commands the same.  The next valid motor
packet ends the timeout.  Malformed, duplicated, out-of-order and foreign motor packets are
rejected and counted (``SimCounters``); the total goes out as ``motor_rejects``.

``--cameras PORT`` also serves the robot's simulated depth and tracking cameras, with the
simulation clock and the ground-truth falls and collisions, on a TCP port beside the UDP link
(``robot_host.sim_cameras``: on a real robot the camera drivers run on its computer, not behind its
UDP interface); the robot host's bridge forwards them to the bus (``--cameras HOST:PORT``).

``--truth-log`` records what a motion-capture system would: after every physics step k the
pelvis position and both foot centres in the world (arrays ``step``, ``pelvis_m`` (n, 3),
``feet_m`` (n, 2, 3)); ``--stats-json`` writes the counters and the round-trip times at exit.

| symbol | value | meaning |
|---|---|---|
| K_d | (20, 20, 30, 30) N m s/rad | damping gains per leg joint (roll, yaw, pitch, knee) |
| motor_timeout_s | 0.020 s | silence after which the motors damp |
"""

from __future__ import annotations

import argparse
import json
import math
import select
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import mujoco
import numpy as np

from robot_host import biped_constants as bc
from simworld import worlds
from robot_host.biped_model import DEFAULT_GEOMETRY, BipedGeometry
from robot_host.controller_config import ControllerConfig
from robot_host.robots import ROBOTS
from robot_host.sim import ClosedLoopSim
from robot_host.udp_packets import (STATUS_DAMPING, STATUS_FALLEN, STATUS_MOTOR_TIMEOUT, STATUS_SIMULATED,
                                    LinkCounts, MotorMode)
from robot_host.udp_wire import BipedWire

_RING = 256
_MAX_RTT_SAMPLES = 1_000_000
_POLL_S = 0.05
_RESEND_S = 0.005   # lockstep, a robot that sends unasked (Cassie): repeat an unanswered sensor packet


def make_wire(robot: str):
    """The packets of ``robot`` (``robots.ROBOTS``)."""
    if robot == "cassie":
        from robot_host.cassie_udp import CassieWire

        return CassieWire()
    return BipedWire()


@dataclass(frozen=True)
class UdpSimConfig:
    mode: str = "lockstep"                 # "lockstep" or "realtime"
    motor_timeout_s: float = 0.020
    damping_kd_nm_s_per_rad: tuple[float, ...] | None = None   # per leg motor; None: the robot's own
    monitor_every_steps: int = 4
    bind_host: str = "127.0.0.1"
    port: int = 0                          # 0: any free port (see UdpRobotSim.address)
    # The controller this robot answers: packets from any other host are counted ``foreign`` and
    # dropped, hellos included. ``peer_port`` None accepts any port of that host (a restarted
    # controller may come back on a new port; its hello is then taken as the new peer).
    peer_host: str = "127.0.0.1"
    peer_port: int | None = None
    robot: str = "biped"                   # robots.ROBOTS; its packets (make_wire)
    drop_sensor: float = 0.0               # share of sensor packets not sent (a lossy link), seeded
    seed: int = 0

    def __post_init__(self) -> None:
        if self.robot not in ROBOTS:
            raise ValueError(f"UdpSimConfig.robot must be one of {ROBOTS}, got {self.robot!r}")
        if not (isinstance(self.drop_sensor, (int, float)) and 0.0 <= self.drop_sensor < 1.0):
            raise ValueError(f"UdpSimConfig.drop_sensor must be in [0, 1), got {self.drop_sensor!r}")
        if self.mode not in ("lockstep", "realtime"):
            raise ValueError(f"UdpSimConfig.mode must be 'lockstep' or 'realtime', "
                             f"got {self.mode!r}")
        if not (math.isfinite(self.motor_timeout_s) and self.motor_timeout_s > 0):
            raise ValueError(f"UdpSimConfig.motor_timeout_s must be > 0, "
                             f"got {self.motor_timeout_s!r}")
        n_leg = make_wire(self.robot).n_motors // 2
        if self.damping_kd_nm_s_per_rad is not None and (len(self.damping_kd_nm_s_per_rad) != n_leg or not all(
                isinstance(k, (int, float)) and math.isfinite(k) and k >= 0
                for k in self.damping_kd_nm_s_per_rad)):
            raise ValueError(f"UdpSimConfig.damping_kd_nm_s_per_rad must be {n_leg} values >= 0 "
                             f"(one per leg motor), got {self.damping_kd_nm_s_per_rad!r}")
        if make_wire(self.robot).fixed_peer and self.peer_port is None:
            raise ValueError(f"UdpSimConfig.peer_port: the {self.robot} sends to a fixed controller port; give one")
        if not (isinstance(self.monitor_every_steps, int) and self.monitor_every_steps >= 1):
            raise ValueError(f"UdpSimConfig.monitor_every_steps must be an int >= 1, "
                             f"got {self.monitor_every_steps!r}")
        if not (isinstance(self.port, int) and 0 <= self.port < 65536):
            raise ValueError(f"UdpSimConfig.port must be in 0..65535, got {self.port!r}")
        if not (isinstance(self.peer_host, str) and self.peer_host):
            raise ValueError(f"UdpSimConfig.peer_host must be a host name or address, got {self.peer_host!r}")
        if self.peer_port is not None and not (isinstance(self.peer_port, int) and 0 < self.peer_port < 65536):
            raise ValueError(f"UdpSimConfig.peer_port must be in 1..65535 or None, got {self.peer_port!r}")


@dataclass
class SimCounters(LinkCounts):
    """The link from the robot's side."""

    hellos: int = 0
    damping_commanded: int = 0
    motor_timeouts: int = 0
    sensor_sent: int = 0
    sensor_dropped: int = 0   # not sent: drop_sensor
    steps: int = 0
    overruns: int = 0


class UdpRobotSim:
    """One simulated robot behind a UDP socket; ``serve()`` runs it until ``stop()``."""

    def __init__(self, config: UdpSimConfig = UdpSimConfig(),
                 scenario: worlds.Scenario | None = None,
                 geometry: BipedGeometry = DEFAULT_GEOMETRY,
                 controller_config: ControllerConfig = ControllerConfig()) -> None:
        self.config = config
        self.wire = make_wire(config.robot)
        world = ClosedLoopSim(scenario, geometry, controller_config,
                              monitor_every_steps=config.monitor_every_steps, robot=config.robot)
        self.scenario = world.scenario
        self.model, self.data = world.model, world.data
        self.backend, self.monitor = world.backend, world.monitor
        self.period_s = float(self.model.opt.timestep)
        self.counters = SimCounters()
        self.lock = threading.Lock()   # held while a physics step changes data (camera_link reads it)
        self.on_step: Callable[[int, mujoco.MjData], None] | None = None
        self.rtt_s: list[float] = []
        self._kd = np.array(tuple(config.damping_kd_nm_s_per_rad or self.wire.default_kd) * 2)
        self._drop_rng = np.random.default_rng(config.seed)
        self._peer_ip = socket.getaddrinfo(config.peer_host, None, socket.AF_INET, socket.SOCK_DGRAM)[0][4][0]
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind((config.bind_host, config.port))
        self._sock.setblocking(False)
        self._stop = threading.Event()
        # the controller's address: learnt from its hello, or configured (a wire with a fixed peer)
        self.peer: tuple[str, int] | None = (self._peer_ip, config.peer_port) if self.wire.fixed_peer else None
        self._sensor_seq = 0
        self._published: bytes | None = None
        self._published_seq: int | None = None
        self._sent_at = np.full(_RING, -1.0)
        self._sent_seq = np.full(_RING, -1, dtype=np.int64)
        self._motor_seq: int | None = None
        self._mode = MotorMode.DAMPING
        self._tau = np.zeros(self.wire.n_motors)
        self.timed_out = False
        self.timeout_since_s: float | None = None
        self.last_motor_rx_s: float | None = None

    @property
    def address(self) -> tuple[str, int]:
        return self._sock.getsockname()[:2]

    @property
    def damping(self) -> bool:
        return self.timed_out or self._mode == MotorMode.DAMPING

    def stop(self) -> None:
        """Ask ``serve()`` to return (thread-safe)."""
        self._stop.set()

    def close(self) -> None:
        self._sock.close()

    # -- serving --------------------------------------------------------------------------------
    def serve(self, duration_s: float | None = None) -> SimCounters:
        """Serve until ``stop()``, or until ``duration_s`` of simulated time has passed."""
        if duration_s is not None and not (math.isfinite(duration_s) and duration_s > 0):
            raise ValueError(f"duration_s must be > 0, got {duration_s!r}")
        max_steps = (None if duration_s is None
                     else self.counters.steps + round(duration_s / self.period_s))
        if self.config.mode == "lockstep":
            self._serve_lockstep(max_steps)
        else:
            self._serve_realtime(max_steps)
        return self.counters

    def _serve_lockstep(self, max_steps: int | None) -> None:
        unasked = self.wire.fixed_peer   # sends first and repeats an unanswered packet
        if unasked and self._published is None:
            self._publish()
        while not self._stop.is_set():
            if max_steps is not None and self.counters.steps >= max_steps:
                return
            self._check_timeout(time.monotonic())
            wait_s = _RESEND_S if unasked else _POLL_S
            if self.last_motor_rx_s is not None and not self.timed_out:
                wait_s = min(wait_s, max(0.0, self.last_motor_rx_s + self.config.motor_timeout_s
                                         - time.monotonic()))
            readable, _, _ = select.select([self._sock], [], [], wait_s)
            if not readable:
                if unasked:
                    self._resend()
                continue
            for packet in self._drain():
                if packet is None:
                    continue
                if packet.sensor_seq == self._published_seq:
                    self._physics_step()
                    self._publish()
                    if max_steps is not None and self.counters.steps >= max_steps:
                        return
                else:
                    self.counters.late += 1
                    self._resend()

    def _serve_realtime(self, max_steps: int | None) -> None:
        period = self.period_s
        next_s = time.monotonic()
        while not self._stop.is_set():
            if max_steps is not None and self.counters.steps >= max_steps:
                return
            while True:
                wait_s = next_s - time.monotonic()
                if wait_s <= 0:
                    break
                readable, _, _ = select.select([self._sock], [], [], min(wait_s, _POLL_S))
                if readable:
                    for packet in self._drain():
                        if packet is not None and packet.sensor_seq != self._published_seq:
                            self.counters.late += 1
            now = time.monotonic()
            if self.peer is None or (self.wire.fixed_peer and self.last_motor_rx_s is None):
                if self.peer is not None:
                    self._publish()   # a robot that sends unasked: sensor packets until answered
                next_s = now + period
                continue
            self._check_timeout(now)
            self._physics_step()
            self._publish()
            next_s += period
            behind_s = time.monotonic() - next_s
            if behind_s > 0:
                missed = int(behind_s / period) + 1
                self.counters.overruns += missed
                next_s += missed * period

    # -- packets --------------------------------------------------------------------------------
    def _drain(self):
        """Yield each received datagram as an accepted MotorPacket or None (rejected/hello)."""
        while True:
            try:
                buf, addr = self._sock.recvfrom(2048)
            except BlockingIOError:
                return
            except ConnectionError:
                continue
            yield self._accept(buf, addr[:2], time.monotonic())

    def _accept(self, buf: bytes, addr: tuple[str, int], now: float):
        c = self.counters
        packet = c.unpack(self.wire.decode_motor, buf)
        if packet is None:
            return None
        if addr[0] != self._peer_ip or (self.config.peer_port is not None and addr[1] != self.config.peer_port):
            c.foreign += 1  # only the configured controller may connect or drive
            return None
        if packet.sensor_seq == self.wire.hello_seq:
            c.hellos += 1
            self.peer, self._motor_seq = addr, packet.seq
            self._take(replace(packet, mode=MotorMode.DAMPING), now)   # a hello never drives
            if self._published is None:
                self._publish()
            elif self.config.mode == "lockstep":
                self._resend()
            return None
        if addr != self.peer:
            c.foreign += 1
            return None
        if self._motor_seq is not None and c.check_sequence(packet.seq, self._motor_seq,
                                                            delta=self.wire.seq_delta) is None:
            return None
        self._motor_seq = packet.seq
        c.accepted += 1
        slot = packet.sensor_seq % _RING
        if self._sent_seq[slot] == packet.sensor_seq and len(self.rtt_s) < _MAX_RTT_SAMPLES:
            self.rtt_s.append(now - self._sent_at[slot])
        self._take(packet, now)
        return packet

    def _take(self, packet, now: float) -> None:
        self.last_motor_rx_s = now
        self.timed_out = False
        self.timeout_since_s = None
        self._mode = packet.mode
        if packet.mode == MotorMode.DAMPING:
            self.counters.damping_commanded += 1
        else:
            self._tau = packet.tau_nm

    def _check_timeout(self, now: float) -> None:
        if (self.last_motor_rx_s is not None and not self.timed_out
                and now - self.last_motor_rx_s > self.config.motor_timeout_s):
            self.timed_out = True
            self.timeout_since_s = now
            self.counters.motor_timeouts += 1

    def _status(self) -> int:
        status = STATUS_SIMULATED
        if self.damping:
            status |= STATUS_DAMPING
        if self.timed_out:
            status |= STATUS_MOTOR_TIMEOUT
        if self.monitor.fallen:
            status |= STATUS_FALLEN
        return status

    def _publish(self) -> None:
        seq = self._sensor_seq
        self._sensor_seq = (seq + 1) % self.wire.seq_modulus
        self._published = self.wire.encode_sensor(seq, self._motor_seq, self._status(), self.counters.rejected,
                                                  self.backend)
        self._published_seq = seq
        slot = seq % _RING
        self._sent_seq[slot] = seq
        self._sent_at[slot] = time.monotonic()
        if self.config.drop_sensor and self._drop_rng.random() < self.config.drop_sensor:
            self.counters.sensor_dropped += 1   # lost on the way
            return
        self._send(self._published)

    def _resend(self) -> None:
        if self._published is not None:
            self._send(self._published)

    def _send(self, buf: bytes) -> None:
        try:
            self._sock.sendto(buf, self.peer)
        except OSError:
            return
        self.counters.sensor_sent += 1

    # -- physics --------------------------------------------------------------------------------
    def damping_torques_nm(self) -> np.ndarray:
        """tau = -K_d qdot on the current joint velocities (motor side)."""
        return self.wire.damping_torques(self._kd, self.backend)

    def _physics_step(self) -> None:
        tau = self.damping_torques_nm() if self.damping else self._tau
        with self.lock:
            self.backend.write_torques(tau)
            self.backend.step()
        c = self.counters
        c.steps += 1
        if c.steps % self.config.monitor_every_steps == 0:
            self.monitor.check(self.data)
        if self.on_step is not None:
            self.on_step(c.steps, self.data)

    def rtt_percentiles_ms(self) -> dict[str, float]:
        """Sensor-packet-out to answering-motor-packet-in round trip: p50, p99, max (ms)."""
        if not self.rtt_s:
            return {}
        r = np.array(self.rtt_s) * 1e3
        return {"p50_ms": float(np.percentile(r, 50)), "p99_ms": float(np.percentile(r, 99)),
                "max_ms": float(r.max()), "samples": int(r.size)}


class TruthLog:
    """Ground truth after every physics step of ``sim`` (installs itself as ``sim.on_step``)."""

    def __init__(self, sim: UdpRobotSim) -> None:
        self._pelvis = sim.model.body(bc.PELVIS_BODY).id
        if sim.wire.robot == "cassie":   # a foot's centre: the middle of its toe and heel
            from robot_host import cassie_constants as cc

            self._feet = [[sim.model.site(n).id for n in pair] for pair in zip(cc.TOE_SITES, cc.HEEL_SITES)]
        else:
            self._feet = [[sim.model.site(name).id] for name in bc.FOOT_SITES]
        self.steps: list[int] = []
        self.rows: list[np.ndarray] = []
        sim.on_step = self._record

    def _record(self, step: int, data: mujoco.MjData) -> None:
        self.steps.append(step)
        feet = [data.site_xpos[ids].mean(axis=0) for ids in self._feet]
        self.rows.append(np.concatenate((data.xpos[self._pelvis], *feet)))

    def save(self, path: Path) -> None:
        rows = np.array(self.rows).reshape(-1, 9)
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(path, step=np.array(self.steps, dtype=np.int64), pelvis_m=rows[:, :3],
                 feet_m=rows[:, 3:].reshape(-1, 2, 3))


def _floats(text: str, flag: str) -> tuple[float, ...]:
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"{flag} wants numbers separated by commas, got {text!r}") from None


def build_parser(prog: str = "python -m robot_host.udp_sim", description: str | None = None,
                 port: int | None = None, peer: str = "127.0.0.1") -> argparse.ArgumentParser:
    """The simulator's command line (``port`` None: --port is required; ``peer`` the default
    --peer)."""
    p = argparse.ArgumentParser(prog=prog, description=description or __doc__.split("\n")[0])
    if port is None:
        p.add_argument("--port", type=int, required=True, help="UDP port (0: any free port)")
    else:
        p.add_argument("--port", type=int, default=port, help=f"UDP port (default {port}; 0: any free port)")
    p.add_argument("--bind", default="127.0.0.1", help="address to listen on")
    p.add_argument("--peer", default=peer,
                   help=f"the controller's HOST or HOST:PORT (default {peer}); datagrams from anywhere else are dropped")
    p.add_argument("--world", default=None, help="scenario: a TOML file or a shipped name (default: flat)")
    p.add_argument("--start-offset", default="0,0,0", metavar="DX,DY,DYAW",
                   help="move the scenario's start pose by DX, DY m and DYAW deg (default 0,0,0)")
    p.add_argument("--cameras", type=int, default=None, metavar="PORT",
                   help="also serve the simulated depth and tracking cameras (and the ground-truth "
                        "falls and collisions) on this TCP port of --bind (0: any free port; "
                        "robot_host.sim_cameras); the robot host's bridge reads them with --cameras HOST:PORT")
    p.add_argument("--camera-params", default="{}", metavar="JSON",
                   help="with --cameras: a JSON object of camera link settings (sim_cameras.CameraLinkConfig: "
                        "odom_rate_hz, depth_rate_hz, clock_rate_hz, depth_camera, tracking_camera)")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--lockstep", dest="mode", action="store_const", const="lockstep")
    mode.add_argument("--realtime", dest="mode", action="store_const", const="realtime")
    p.set_defaults(mode="realtime")
    p.add_argument("--duration", type=float, default=None, help="simulated seconds, then exit")
    p.add_argument("--motor-timeout-ms", type=float, default=20.0)
    p.add_argument("--drop-sensor", type=float, default=0.0,
                   help="share of sensor packets not sent (a lossy link; seeded by --seed)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--stats-json", type=Path, default=None, help="write counters and RTT here")
    p.add_argument("--truth-log", type=Path, default=None, help="write ground truth here (.npz)")
    return p


def main(argv: list[str] | None = None, robot: str = "biped", parser: argparse.ArgumentParser | None = None) -> int:
    prog = "udp_sim" if robot == "biped" else f"{robot}_udp_sim"
    args = (parser or build_parser()).parse_args(argv)
    cameras = None
    try:
        from robot_host.robot_node import resolve_scenario

        scenario = worlds.with_start_offset(resolve_scenario(args.world), _floats(args.start_offset, "--start-offset"))
        peer_host, _, peer_port = args.peer.partition(":")
        if peer_port and not peer_port.isdigit():
            raise ValueError(f"--peer wants HOST or HOST:PORT, got {args.peer!r}")
        config = UdpSimConfig(mode=args.mode, motor_timeout_s=args.motor_timeout_ms / 1e3,
                              bind_host=args.bind, port=args.port, peer_host=peer_host,
                              peer_port=int(peer_port) if peer_port else None, robot=robot,
                              drop_sensor=args.drop_sensor, seed=args.seed)
        if args.cameras is None and args.camera_params != "{}":
            raise ValueError("--camera-params needs --cameras PORT")
        sim = UdpRobotSim(config, scenario)
        if args.cameras is not None:
            from robot_host.sim_cameras import CameraLinkConfig, CameraLinkServer

            try:
                camera_params = json.loads(args.camera_params)
            except json.JSONDecodeError as exc:
                raise ValueError(f"--camera-params is not valid JSON ({exc})") from None
            if not isinstance(camera_params, dict):
                raise ValueError(f"--camera-params must be a JSON object, got {args.camera_params!r}")
            cameras = CameraLinkServer(sim.model, sim.data, sim.lock, sim.monitor, CameraLinkConfig.from_dict(
                {**camera_params, "bind_host": args.bind, "port": args.cameras}))
    except (ValueError, OSError) as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 2
    signal.signal(signal.SIGTERM, lambda *_: sim.stop())
    truth = TruthLog(sim) if args.truth_log is not None else None
    host, port = sim.address
    print(f"{prog}: serving {sim.scenario.name} on {host}:{port} ({config.mode})", flush=True)
    if cameras is not None:
        cameras.start()
        print(f"{prog}: cameras on tcp {cameras.address[0]}:{cameras.address[1]}", flush=True)
    try:
        sim.serve(args.duration)
    except KeyboardInterrupt:
        pass
    finally:
        sim.close()
        if cameras is not None:
            cameras.close()
    stats = {"counters": asdict(sim.counters), "rtt": sim.rtt_percentiles_ms(),
             "sim_time_s": float(sim.data.time), "fell": sim.monitor.fallen}
    if cameras is not None:
        stats["cameras"] = dict(cameras.counters)
    print(f"{prog}: {json.dumps(stats)}", flush=True)
    if truth is not None:
        truth.save(args.truth_log)
    if args.stats_json is not None:
        args.stats_json.parent.mkdir(parents=True, exist_ok=True)
        args.stats_json.write_text(json.dumps(stats, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
