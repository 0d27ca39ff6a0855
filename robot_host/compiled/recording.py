"""Recorded 2 kHz ticks: sensor readings, commands and torques of a simulated walk, and their replay.

A recording is what the controller saw and answered on every tick of a real closed-loop run
(``ClosedLoopSim`` with the Python reference controller), so the compiled path can be checked
against the reference, and timed, on readings from the robot rather than on made-up ones.

    python -m robot_host.compiled.recording --out tests/robot_host/data/walk_ticks.npz

File format (``numpy.savez_compressed``, all float64, N ticks; format in ``docs/compiled_2khz.md``):

| key | shape | meaning |
|---|---|---|
| ``format`` | (1,) | 1 |
| ``stamp_s`` | (N,) | reading time, s (non-decreasing: the simulator's first two readings share t = 0) |
| ``imu_quat_wxyz``, ``gyro_radps``, ``accel_mps2`` | (N, 4), (N, 3), (N, 3) | IMU |
| ``joint_pos_rad``, ``joint_vel_radps``, ``motor_torque_nm`` | (N, 8) each | joints |
| ``command`` | (N, 4) | the controller's command c = [vx, vy, q_z, yaw_rate] on that tick |
| ``tau_nm`` | (N, 8) | the torques the Python reference answered |
| ``start_xy_yaw`` | (3,) | where the robot started in the scenario (m, m, rad) |
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

from messages import WalkCommand
from robot_host.backend import SensorReading
from robot_host.compiled import default_implementation

FORMAT = 1
READING_FIELDS = {"imu_quat_wxyz": 4, "gyro_radps": 3, "accel_mps2": 3, "joint_pos_rad": 8,
                  "joint_vel_radps": 8, "motor_torque_nm": 8}
DEFAULT_SCHEDULE = ((0.0, (0.4, 0.0, 0.95, 0.0)), (0.6, (0.6, 0.1, 0.9, 0.25)),
                    (1.3, (0.3, -0.1, 1.0, -0.25)))


class RecordingError(ValueError):
    """A recording file that is missing, of another format or inconsistent."""


@dataclasses.dataclass(frozen=True)
class TickRecording:
    stamp_s: np.ndarray
    readings: dict[str, np.ndarray]
    command: np.ndarray
    tau_nm: np.ndarray
    start_xy_yaw: np.ndarray

    def __len__(self) -> int:
        return len(self.stamp_s)

    def reading(self, i: int) -> SensorReading:
        return SensorReading(stamp_s=float(self.stamp_s[i]),
                             **{k: v[i] for k, v in self.readings.items()})

    def walk_command(self, i: int) -> WalkCommand:
        return WalkCommand(*(float(v) for v in self.command[i]))


def record_walk(scenario_name: str = "slopes", start_offset=(1.0, 0.0, 0.0), seconds: float = 2.0,
                schedule=DEFAULT_SCHEDULE) -> TickRecording:
    """Walk ``seconds`` with the Python reference (controller and motor drivers) in
    ``ClosedLoopSim``'s control loop and record every tick.

    The default walks onto the 10 deg incline of ``slopes`` (start moved 1 m ahead, 0.5 m before
    the incline) changing speed, heading rate and height twice, so the recording covers
    stance changes, step planning, the ground-slope update and the rate limits."""
    from robot_host.robot_node import resolve_scenario
    from robot_host.command_gate import CommandGate, GateConfig
    from robot_host.sim import ClosedLoopSim, CommandSchedule

    scenario = resolve_scenario(scenario_name)
    dx, dy, dyaw = start_offset
    st = scenario.start
    scenario = dataclasses.replace(scenario, start=dataclasses.replace(
        st, x_m=st.x_m + dx, y_m=st.y_m + dy, yaw_rad=st.yaw_rad + dyaw))
    with default_implementation("python"):
        sim = ClosedLoopSim(scenario)
    # the schedule's commands through the command gate (onto the flat X_cfeas ∩ box), and the
    # gate's region handed to the rate limiter, as on the robot
    gate = CommandGate(GateConfig(), float(schedule[0][1][2]))
    entries = []
    for t, c in schedule:
        if not gate.offer(np.array(c, dtype=float), 0.0):
            raise ValueError(f"schedule command {c!r} refused by the gate")
        entries.append((t, WalkCommand(*(float(v) for v in gate.output(0.0, float(c[2]))[0]))))
    sim.set_schedule(CommandSchedule(tuple(entries)))
    sim.controller.feasible_region = gate.region()
    n = int(round(seconds / sim.model.opt.timestep))
    stamps, commands, taus = np.empty(n), np.empty((n, 4)), np.empty((n, 8))
    fields = {k: np.empty((n, size)) for k, size in READING_FIELDS.items()}
    tick = 0

    def record(reading: SensorReading, tau: np.ndarray) -> None:
        cmd = sim.controller.command
        stamps[tick] = reading.stamp_s
        for k in READING_FIELDS:
            fields[k][tick] = getattr(reading, k)
        commands[tick] = (cmd.vx_mps, cmd.vy_mps, cmd.qz_m, cmd.yaw_rate_radps)
        taus[tick] = tau

    for tick in range(n):
        sim.loop.tick(record)
    sim.monitor.check(sim.data)
    if sim.monitor.fallen:
        raise RuntimeError("the recorded walk fell; choose another schedule")
    return TickRecording(stamps, fields, commands, taus,
                         np.array([scenario.start.x_m, scenario.start.y_m, scenario.start.yaw_rad]))


def save(rec: TickRecording, path: str | Path) -> None:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, format=np.array([FORMAT]), stamp_s=rec.stamp_s, command=rec.command,
                        tau_nm=rec.tau_nm, start_xy_yaw=rec.start_xy_yaw, **rec.readings)


def load(path: str | Path) -> TickRecording:
    path = Path(path)
    if not path.is_file():
        raise RecordingError(f"{path}: no such recording")
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: np.asarray(z[k], dtype=float) for k in z.files}
    except (OSError, ValueError) as exc:
        raise RecordingError(f"{path}: not a tick recording ({exc})") from exc
    missing = ({"format", "stamp_s", "command", "tau_nm", "start_xy_yaw"} | set(READING_FIELDS)) - set(data)
    if missing:
        raise RecordingError(f"{path}: missing {sorted(missing)}")
    if data["format"].tolist() != [FORMAT]:
        raise RecordingError(f"{path}: format {data['format'].tolist()}, expected [{FORMAT}]")
    n = len(data["stamp_s"])
    shapes = {"command": 4, "tau_nm": 8, **READING_FIELDS}
    for k, width in shapes.items():
        if data[k].shape != (n, width):
            raise RecordingError(f"{path}: {k} has shape {data[k].shape}, expected ({n}, {width})")
        if not np.all(np.isfinite(data[k])):
            raise RecordingError(f"{path}: {k} holds non-finite values")
    if n < 2 or not np.all(np.diff(data["stamp_s"]) >= 0):
        raise RecordingError(f"{path}: stamp_s must hold at least 2 non-decreasing stamps")
    return TickRecording(data["stamp_s"], {k: data[k] for k in READING_FIELDS}, data["command"],
                         data["tau_nm"], data["start_xy_yaw"])


def replay(rec: TickRecording, controller) -> np.ndarray:
    """Torques (N, 8) of ``controller`` fed the recorded readings and commands, tick by tick."""
    out = np.empty((len(rec), 8))
    last = None
    for i in range(len(rec)):
        cmd = tuple(rec.command[i])
        if cmd != last:
            controller.set_command(rec.walk_command(i))
            last = cmd
        out[i] = controller.tick(rec.reading(i))
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="Record the 2 kHz ticks of a simulated walk.")
    p.add_argument("--out", type=Path, required=True, help="output .npz")
    p.add_argument("--scenario", default="slopes", help="scenario name or file (default slopes)")
    p.add_argument("--start-offset", type=float, nargs=3, default=(1.0, 0.0, 0.0),
                   metavar=("DX_M", "DY_M", "DYAW_RAD"))
    p.add_argument("--seconds", type=float, default=2.0)
    args = p.parse_args(argv)
    if not 0 < args.seconds <= 60:
        print(f"--seconds must be in (0, 60], got {args.seconds!r}", file=sys.stderr)
        return 2
    rec = record_walk(args.scenario, tuple(args.start_offset), args.seconds)
    save(rec, args.out)
    print(f"{len(rec)} ticks, {rec.stamp_s[-1] - rec.stamp_s[0]:.3f} s -> {args.out} "
          f"({args.out.stat().st_size / 1e6:.2f} MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())


def record_cassie_walk(seconds: float = 2.0, schedule=((0.0, (0.5, 0.0, 0.9, 0.0)),)):
    """Cassie walks ``seconds`` on flat ground with the MuJoCo reference path in the loop
    (``HCNAV_2KHZ=python``); every tick's reading and command, in order (kept in memory: Cassie's
    readings have their own layout, 16 joints, so they are not written in this module's format)."""
    from robot_host.sim import ClosedLoopSim, CommandSchedule
    from simworld import worlds

    with default_implementation("python"):
        sim = ClosedLoopSim(worlds.flat_scenario("cassie_recording"), robot="cassie")
    sim.set_schedule(CommandSchedule(tuple((t, WalkCommand(*c)) for t, c in schedule)))
    readings, commands, tick = [], [], sim.controller.tick

    def recording_tick(reading):
        readings.append(reading)
        commands.append(sim.controller.command)
        return tick(reading)

    sim.controller.tick = recording_tick
    sim.run(seconds)
    if sim.monitor.fallen:
        raise RecordingError(f"Cassie fell at {sim.monitor.fall_time_s} s while recording")
    return readings, commands


def replay_controllers(readings, commands, controllers) -> float:
    """Feed the same readings and commands to fresh ``controllers``; the largest torque difference
    of any of them to the first, over every tick (N m)."""
    worst = 0.0
    for reading, command in zip(readings, commands):
        for c in controllers:
            if c.command != command:
                c.set_command(command)
        taus = [c.tick(reading) for c in controllers]
        for tau in taus[1:]:
            worst = max(worst, float(np.max(np.abs(tau - taus[0]))))
    return worst
