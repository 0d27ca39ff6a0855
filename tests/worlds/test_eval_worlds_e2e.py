"""End to end: generate two small worlds and run them in-process through ``hcnav eval --worlds``."""

import json

import pytest

from hcnav.cli import main as hcnav


@pytest.mark.slow
@pytest.mark.timeout(3600)  # two runs of up to 75 s simulated each; on a loaded machine many minutes
def test_generated_worlds_run_through_hcnav_eval(tmp_path):
    worlds, out = tmp_path / "worlds", tmp_path / "eval"
    assert hcnav(["worlds", "--seed", "11", "--count", "2", "--out", str(worlds), "--classes", "low_ceiling,corridor",
                  "--max-length", "5"]) == 0
    code = hcnav(["eval", "--worlds", str(worlds), "--workers", "1", "--out", str(out)])
    summary = json.loads((out / "summary.json").read_text())
    rows = summary["worlds"]
    assert [r["world"] for r in rows] == ["000_low_ceiling", "001_corridor"]
    assert all(r["outcome"] in ("goal_reached", "timeout", "collision", "fall") for r in rows), rows
    for r in rows:
        result = json.loads((out / r["world"] / "result.json").read_text())
        assert result["outcome"] == r["outcome"] and result["scenario"] == r["world"]
        assert r["time_limit_s"] == pytest.approx(json.loads((worlds / f"{r['world']}.truth.json").read_text())["time_limit_s"])
    by_class = {c["class"]: c for c in summary["classes"]}
    assert by_class["all"]["runs"] == 2 and by_class["low_ceiling"]["runs"] == 1 and by_class["corridor"]["runs"] == 1
    assert by_class["all"]["successes"] == sum(r["success"] for r in rows)
    assert by_class["all"]["falls"] == sum(r["falls"] for r in rows)
    assert code == (0 if all(r["success"] for r in rows) else 1)
    md = (out / "summary.md").read_text()
    assert md.count("\n| 00") == 2 and "| all | 2 |" in md
