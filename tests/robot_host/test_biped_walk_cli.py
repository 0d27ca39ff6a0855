"""``python -m robot_host.walk`` (``hcnav walk``): summary output, JSON, schedule, errors."""

from __future__ import annotations

import json

from robot_host.walk import main


def test_walk_writes_a_json_summary(tmp_path, capsys):
    out = tmp_path / "walk.json"
    rc = main(["--vx", "0.4", "--height", "0.9", "--duration", "4", "--json", str(out)])
    assert rc == 0
    data = json.loads(out.read_text())
    assert data["fell"] is False and data["fall_time_s"] is None
    assert data["steps"] == 10
    assert data["command"][:3] == [0.4, 0.0, 0.9]
    assert 0.15 < data["mean_vx_mps"] < 0.5            # still accelerating at 0.5 m/s^2
    assert "mean velocity" in capsys.readouterr().out


def test_walk_follows_a_schedule(tmp_path):
    schedule = tmp_path / "schedule.json"
    schedule.write_text(json.dumps([
        {"t_s": 0.0, "vx_mps": 0.0, "vy_mps": 0.0, "q_z_m": 1.0},
        {"t_s": 1.0, "vx_mps": 0.0, "vy_mps": 0.0, "q_z_m": 0.8, "yaw_rate_degps": 10.0},
    ]))
    out = tmp_path / "walk.json"
    assert main(["--schedule", str(schedule), "--duration", "4", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["command"][2] == 0.8
    assert data["mean_height_m"] < 0.95


def test_bad_input_is_reported_with_exit_status_2(tmp_path, capsys):
    assert main(["--height", "3.0", "--duration", "1"]) == 2
    assert "3.0" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps([{"t_s": 0.0, "vx_mps": 0.1, "q_z_m": 0.9, "speed": 1}]))
    assert main(["--schedule", str(bad), "--duration", "1"]) == 2
    assert "speed" in capsys.readouterr().err
    assert main(["--world", str(tmp_path / "missing.toml"), "--duration", "1"]) == 2
