"""What every robot host node shares, simulated or real: the command path and the state report.

``CommandPath`` takes wire commands as a latest value (from the node thread), and on each control
tick (from the 2 kHz thread) passes the newest through the command gate (safety filter, X_cfeas,
watchdog) to the controller's command, which the controller follows through its rate limiter.
``state_message`` builds ``state/robot`` from the controller's estimate and targets.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from typing import Callable

import numpy as np

import messages as m
from robot_host import biped_constants as bc
from robot_host.command_gate import CommandGate, GatedCommand
from robot_host.controller import WalkingController
from runtime.stats import RecentSamples


class CommandPath:
    """Wire commands in (``offer``, node thread), this tick's gated command out (``tick``, control
    thread). The command gate's work is split the same way: ``offer`` checks the command and
    projects it onto X_cfeas of every measured slope (``CommandGate.prepare``) where it is
    decoded, so the 2 kHz tick only picks the slope's ready command (``CommandGate.apply``) and
    runs the watchdog; on the ticks without a new command it builds nothing."""

    def __init__(self, gate: CommandGate, initial_height_m: float) -> None:
        self.gate = gate
        self._lock = threading.Lock()
        self._pending: tuple[GatedCommand, float | None, float, float | None, int] | None = None
        self.depth_stamp_s: float | None = None
        # wall time from a command's arrival to the tick that applied it (the last 2000 commands)
        self.latency_s = RecentSamples(2000)
        # Age of each applied command: clock time at the tick that applied it minus the stamp of
        # the state it was planned from (WalkCommand.state_stamp_s); the newest AGE_WINDOW only.
        self.ages_s: deque[float] = deque(maxlen=AGE_WINDOW)
        self.aged = 0  # commands with a state stamp applied so far
        self.on_applied: Callable[[int, float], None] | None = None  # (seq, now_s): tracing hook
        self.watchdog_tripped = False  # set by the control tick, cleared by whoever reports it

    @property
    def applied(self) -> np.ndarray:
        """The gate's latest output [vx, vy, q_z, yaw_rate] (read-only)."""
        return self.gate.target

    def offer(self, msg: m.WalkCommand, head: m.Header) -> None:
        """Node thread: check and project the newest command (``CommandGate.prepare``) and keep it
        for the next tick; a refused one is counted and drops any command still waiting."""
        gated = self.gate.prepare(msg.as_array())
        with self._lock:
            self._pending = None if gated is None else (
                gated, msg.depth_stamp_s, time.time(), msg.state_stamp_s, head.seq)

    def tick(self, t_s: float, now_s: float, controller: WalkingController | None = None) -> m.WalkCommand:
        """Control thread: the command for this tick (``t_s`` robot time, ``now_s`` clock time).

        ``controller``'s latest estimate (none before its first tick, or no controller): its walking
        height feeds the watchdog, its ground slope along the heading picks the gate's X_cfeas.
        The same ``WalkCommand`` object is returned until the gate's output changes."""
        gate = self.gate
        if self._pending is not None:
            with self._lock:
                pending, self._pending = self._pending, None
            if pending is not None:
                gated, depth_stamp, arrived_wall_s, state_stamp, seq = pending
                slope_deg = None if controller is None else controller.estimated_heading_slope_deg()
                gate.apply(gated, t_s, 0.0 if slope_deg is None else slope_deg)
                self.depth_stamp_s = depth_stamp
                self.latency_s.add(max(0.0, time.time() - arrived_wall_s))
                if state_stamp is not None:
                    self.ages_s.append(now_s - state_stamp)
                    self.aged += 1
                if self.on_applied is not None:
                    self.on_applied(seq, now_s)
        if not gate.watchdog_active:
            height_m = None if controller is None else controller.estimated_height_m()
            if gate.poll(t_s, gate.command.qz_m if height_m is None else height_m):
                self.watchdog_tripped = True
        return gate.command


def gated_command(path: CommandPath, controller: WalkingController, t_s: float, now_s: float) -> m.WalkCommand:
    """This tick's command through the gate (``t_s`` robot time, ``now_s`` clock time), and the
    gate's X_cfeas ∩ box handed to the controller's rate limiter (``WalkingController.feasible_region``);
    on a stop (the gate's watchdog, or a command with vx = vy = 0) the limiter brakes
    (``WalkingController.braking``)."""
    command = path.tick(t_s, now_s, controller)
    controller.feasible_region = path.gate.region()
    # a stop (the watchdog's, or a planner's stop command: vx = vy = 0) brakes harder (ControllerConfig)
    controller.braking = path.gate.watchdog_active or (command.vx_mps == 0.0 and command.vy_mps == 0.0)
    return command


AGE_WINDOW = 2000  # applied commands whose age the health report covers (200 s at 10 Hz)


def state_message(controller: WalkingController, fallen: bool, path: CommandPath,
                  default_yaw_rad: float = 0.0, damping: bool = False) -> m.RobotState:
    est = controller.last_state
    yaw, vel, yaw_rate, slope_deg = default_yaw_rad, np.zeros(2), 0.0, 0.0
    height = float(path.applied[2])
    if est is not None:
        yaw, yaw_rate, height = float(est.yaw_rad), float(est.yaw_rate_radps), float(est.q_z_m)
        vel = np.array([float(est.vel_mps[0]), float(est.vel_mps[1])])
        slope = controller.estimated_heading_slope_deg()   # None before the first tick: flat
        slope_deg = 0.0 if slope is None else slope
    if fallen:
        mode = m.ControllerMode.FALLEN
    elif damping:
        mode = m.ControllerMode.DAMPING
    elif path.gate.watchdog_active:
        mode = m.ControllerMode.STOPPING
    else:
        mode = m.ControllerMode.WALKING
    return m.RobotState(
        walking_height_m=min(max(height, 0.0), 3.0), vel_heading_mps=np.clip(vel, -50, 50),
        yaw_rad=yaw, yaw_rate_radps=min(max(yaw_rate, -100.0), 100.0),
        gait_phase=min(max(controller.phase, 0.0), 1.0),
        stance_leg=m.StanceLeg.LEFT if controller.stance_leg == bc.LEFT else m.StanceLeg.RIGHT,
        mode=mode, fallen=fallen, last_cmd=np.clip(np.array(controller.targets), -10, 10),
        ground_slope_deg=min(max(slope_deg, -60.0), 60.0))


def report_latency(ctx, path: CommandPath) -> None:
    """Command-to-actuation latency into the host's health counters, in microseconds: the network
    part (publisher's send time -> arrival, Zenoh runtime only) and the hand-off part (arrival ->
    the 2 kHz tick that applied it), wall clock; and the command age (the applying tick's clock
    time minus the stamp of the state the command was planned from, p50/p99/max over the newest
    ``AGE_WINDOW`` applied commands, ``cmd_age_count`` of them in all)."""
    if len(path.latency_s):
        lat = path.latency_s.values() * 1e6
        ctx.stats.counters["cmd_handoff_us_p50"] = int(np.percentile(lat, 50))
        ctx.stats.counters["cmd_handoff_us_p99"] = int(np.percentile(lat, 99))
    net = getattr(ctx, "latency", None)
    if net is not None and net.samples.get("control/cmd"):
        lat = np.asarray(net.samples["control/cmd"]) * 1e6
        ctx.stats.counters["cmd_network_us_p50"] = int(np.percentile(lat, 50))
        ctx.stats.counters["cmd_network_us_p99"] = int(np.percentile(lat, 99))
    if path.ages_s:
        age = np.asarray(path.ages_s) * 1e6
        ctx.stats.counters["cmd_age_us_p50"] = int(np.percentile(age, 50))
        ctx.stats.counters["cmd_age_us_p99"] = int(np.percentile(age, 99))
        ctx.stats.counters["cmd_age_us_max"] = int(age.max())
        ctx.stats.counters["cmd_age_count"] = path.aged
    ctx.stats.counters["cmd_rejected"] = path.gate.rejected
    ctx.stats.counters["cmd_clipped"] = path.gate.clipped
    ctx.stats.counters["cmd_projected"] = path.gate.projected
    ctx.stats.counters["watchdog_trips"] = path.gate.watchdog_trips


def report_watchdog(ctx, path: CommandPath) -> None:
    """Raise the ``watchdog`` event once per trip of the command gate's watchdog."""
    if path.watchdog_tripped:
        path.watchdog_tripped = False
        ctx.event(m.EventKind.WATCHDOG, m.Severity.WARNING,
                  f"no valid command for {path.gate.config.watchdog_s} s: stepping in place at current height")


def report_loop_periods(counters: dict, periods_s) -> None:
    """A loop's period percentiles (``RecentSamples`` of wall-clock periods, s) into a host's health
    counters, in microseconds: ``loop_period_us_p50`` / ``_p99`` / ``_max``. The percentiles cost
    about 0.3 ms over 4000 samples: callers report at 10 Hz."""
    if len(periods_s):
        periods = periods_s.values() * 1e6
        counters["loop_period_us_p50"] = int(np.percentile(periods, 50))
        counters["loop_period_us_p99"] = int(np.percentile(periods, 99))
        counters["loop_period_us_max"] = int(periods.max())

