"""benchmarks/realtime_acceptance.py: each run's result.json against the real-time bars."""

import importlib.util
import json
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def _module():
    spec = importlib.util.spec_from_file_location("realtime_acceptance", REPO / "benchmarks" / "realtime_acceptance.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _result(commands_hz=10.0, misses=0.0004, rtf=1.0):
    return {"success": True, "outcome": "goal_reached", "time_to_goal_s": 30.0, "falls": 0, "collisions": [],
            "min_ground_clearance_m": 0.15, "real_time_factor": rtf, "real_time_factor_with_startup": 0.95,
            "robot_loop": {"deadline_miss_share": misses, "ticks": 60000},
            "message_rates_hz": {"control/cmd": commands_hz},
            "pipeline_latency_depth_to_command_s": {"p50": 0.17}, "command_age_s": {"p50": 0.013},
            "planner_solve_time_ms": {"local": {"p50": 60, "p99": 100, "max": 120},
                                      "reactive": {"p50": 8, "p99": 20, "max": 25}}}


def test_every_bar_is_checked_and_a_failed_one_is_named(tmp_path, capsys):
    mod = _module()
    runs = {"height_constrained_0": _result(), "height_constrained_1": _result(commands_hz=9.4, misses=0.002)}
    for name, result in runs.items():
        (tmp_path / "runs" / name).mkdir(parents=True)
        (tmp_path / "runs" / name / "result.json").write_text(json.dumps(result))
    code = mod.main(["--report-only", "--scenarios", "height_constrained", "--seeds", "2",
                     "--out", str(tmp_path / "runs"), "--results", str(tmp_path / "res")])
    out = capsys.readouterr().out
    assert code == 1
    saved = json.loads((tmp_path / "res" / "realtime_acceptance.json").read_text())
    assert saved["failed"] == ["height_constrained_1: 2 kHz misses <= 0.1 % (0.002)",
                               "height_constrained_1: commands at 10 Hz (9.4)"]
    assert "FAILED height_constrained_1: commands at 10 Hz" in out
    assert "| height_constrained_0 | goal_reached | 30.0 |" in (tmp_path / "res" / "realtime_acceptance.md").read_text()
    (tmp_path / "runs" / "height_constrained_1" / "result.json").write_text(json.dumps(_result()))
    assert mod.main(["--report-only", "--scenarios", "height_constrained", "--seeds", "2",
                     "--out", str(tmp_path / "runs"), "--results", str(tmp_path / "res")]) == 0


def test_a_missing_run_fails(tmp_path):
    mod = _module()
    assert mod.main(["--report-only", "--scenarios", "multiple_arches", "--seeds", "1",
                     "--out", str(tmp_path / "none"), "--results", str(tmp_path / "res")]) == 1
    assert mod.main(["--seeds", "0"]) == 2
