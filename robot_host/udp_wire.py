"""What the UDP bridge (``udp_bridge``) and the UDP simulator (``udp_sim``) need to know of a robot's
packets: one ``Wire`` per packet family, so the link logic (sequence checks, loss, timeouts,
damping) is written once.

| wire | robot | packets | sequence numbers | hello | damping |
|---|---|---|---|---|---|
| ``BipedWire`` | the knee biped | ``udp_packets`` (docs/udp_packets.md) | 32 bits | motor packet answering ``NO_SENSOR_SEQ`` | a motor mode; the robot applies -K_d qdot |
| ``cassie_udp.CassieWire`` | Cassie | ``cassie_out_t`` / ``cassie_user_in_t`` with the 2-byte header (docs/cassie.md) | 8 bits | none: both ends know each other's port | torques -K_d qdot computed by the controller from the newest ``cassie_out_t`` |

A wire's methods (``BipedWire`` is the reference):

- controller side: ``decode_sensor(buf) -> SensorPacket``, ``stamp(packet, d)`` (the reading of an
  accepted packet, ``d`` its sequence step), ``encode_motor(seq, sensor_seq, mode, tau, reading)``
  (``sensor_seq`` None: a hello; returns None when nothing is to be sent);
- robot side: ``decode_motor(buf) -> MotorPacket``, ``encode_sensor(seq, ack, status, rejects,
  backend)``, ``damping_torques(kd, backend)`` (-K_d qdot, K_d per leg motor, joint side);
- both: ``seq_delta(new, old)`` (signed, modulo ``seq_modulus``), ``n_motors``, ``robot``
  (``robots.ROBOTS``), ``fixed_peer`` (the robot sends to a configured controller address without
  waiting for a hello), ``default_kd``, ``default_local_port`` (the controller's UDP port).
All decoding errors are ``udp_packets.PacketError`` with a ``reason``.
"""

from __future__ import annotations

import numpy as np

from robot_host import biped_constants as bc
from robot_host.udp_packets import (NO_SENSOR_SEQ, SEQ_MODULUS, MotorMode, MotorPacket, SensorPacket,
                                    pack_motor, pack_sensor, seq_delta, unpack_motor, unpack_sensor)


class BipedWire:
    robot = "biped"
    n_motors = bc.N_JOINTS
    seq_modulus = SEQ_MODULUS
    hello_seq = NO_SENSOR_SEQ
    fixed_peer = False
    default_kd = (20.0, 20.0, 30.0, 30.0)   # N m s/rad per leg joint (roll, yaw, pitch, knee)
    default_local_port = 0

    seq_delta = staticmethod(seq_delta)
    decode_sensor = staticmethod(unpack_sensor)
    decode_motor = staticmethod(unpack_motor)

    def stamp(self, packet: SensorPacket, d: int | None):
        return packet.reading   # the packet carries the robot's clock

    def encode_motor(self, seq: int, sensor_seq: int | None, mode: MotorMode, tau: np.ndarray,
                     reading) -> bytes:
        return pack_motor(MotorPacket(seq, NO_SENSOR_SEQ if sensor_seq is None else sensor_seq, mode, tau))

    def encode_sensor(self, seq: int, ack: int | None, status: int, rejects: int, backend) -> bytes:
        return pack_sensor(SensorPacket(seq, status, rejects, backend.read_sensors()))

    def damping_torques(self, kd: np.ndarray, backend) -> np.ndarray:
        return -kd * backend.data.qvel[bc.QVEL_JOINTS]
