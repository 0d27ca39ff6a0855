"""The robot host's command age: applying tick's clock time minus the command's state stamp."""

import messages as m
from robot_host import robot_io
from robot_host.command_gate import CommandGate, GateConfig
from robot_host.robot_io import CommandPath, report_latency
from runtime.node import Stats


class _Ctx:
    def __init__(self) -> None:
        self.stats = Stats()


def _head(seq: int) -> m.Header:
    return m.Header("hcnav.WalkCommand", 2, 0.0, seq, "planning_host")


def test_each_applied_command_reports_its_age_once_and_in_bounded_memory(monkeypatch):
    monkeypatch.setattr(robot_io, "AGE_WINDOW", 50)
    path = CommandPath(CommandGate(GateConfig(feasible_set="none"), 0.9), 0.9)
    applied = []
    path.on_applied = lambda seq, now_s: applied.append((seq, now_s))
    now = 10.0
    for i in range(120):
        now += 0.1
        path.offer(m.WalkCommand(0.1, 0.0, 0.9, 0.0, state_stamp_s=now - 0.03 - 0.001 * (i % 3)), _head(i))
        for k in range(4):  # four 2 kHz ticks: the first applies the command, the others hold it
            path.tick(now + k * 0.0005, now + k * 0.0005, None)
    path.offer(m.WalkCommand(0.1, 0.0, 0.9, 0.0), _head(999))  # no stamp (an older planner): not aged
    path.tick(now + 0.1, now + 0.1, None)
    assert path.aged == 120 and len(path.ages_s) == 50  # every one counted, the newest kept
    assert [s for s, _ in applied] == list(range(120)) + [999]
    ctx = _Ctx()
    report_latency(ctx, path)
    c = ctx.stats.counters
    assert c["cmd_age_count"] == 120
    assert 30_000 <= c["cmd_age_us_p50"] <= c["cmd_age_us_p99"] <= c["cmd_age_us_max"] <= 32_001
