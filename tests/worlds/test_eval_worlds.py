"""hcnav eval --worlds: jobs from a folder, failure causes, the per-class table (on fake run results)."""

import io
import json

import pytest

import hcnav.run.batch as batch
import hcnav.run.eval_worlds as ew
from hcnav.worlds_gen import generate, time_limit_s


def _result(outcome, t=None, length=None, events=(), collisions=(), falls=0, final=0.3):
    return {"success": outcome == "goal_reached", "outcome": outcome, "time_to_goal_s": t, "path_length_m": length,
            "path_length_gait_m": length, "falls": falls, "collisions": list(collisions), "events": list(events),
            "final_distance_to_goal_m": final, "wall_time_s": 10.0}


RESULTS = {
    "000_rooms": _result("timeout", final=4.2, events=[
        {"t_s": 12.0, "kind": "solver_failure", "detail": "local: iteration limit", "geoms": []},
        {"t_s": 15.0, "kind": "solver_failure", "detail": "local: iteration limit", "geoms": []},
        {"t_s": 30.0, "kind": "no_path", "detail": "", "geoms": []},
        {"t_s": 1.0, "kind": "host_up", "detail": "", "geoms": []}]),
    "001_corridor": _result("goal_reached", t=30.0, length=11.0),
    "002_rooms": _result("collision", collisions=[{"t_s": 20.5, "geoms": ["left_thigh", "world/wall/door0_wall_a"],
                                                   "detail": ""}]),
    "003_corridor": _result("goal_reached", t=50.0, length=12.0),
    "004_corridor": _result("fall", falls=1, events=[{"t_s": 8.25, "kind": "fall", "detail": "pelvis low", "geoms": []}]),
}
SHORTEST = {"000_rooms": 9.0, "001_corridor": 10.0, "002_rooms": 8.0, "003_corridor": 10.0, "004_corridor": 9.0}


@pytest.fixture
def fake_dir(tmp_path):
    """Five scenario files with sidecars (contents do not matter: runs are faked)."""
    for name, length in SHORTEST.items():
        (tmp_path / f"{name}.toml").write_text("# fake\n")
        (tmp_path / f"{name}.truth.json").write_text(json.dumps(
            {"class": name.split("_", 1)[1], "shortest_path_m": length}))
    return tmp_path


def test_failure_causes_name_the_events_and_geometry():
    assert ew.failure_cause(RESULTS["001_corridor"]) == ""
    timeout = ew.failure_cause(RESULTS["000_rooms"])
    assert timeout.startswith("timeout, 4.2 m from the goal; solver_failure x2 from t = 12.0 s (local: iteration limit)")
    assert "no_path x1 from t = 30.0 s" in timeout and "host_up" not in timeout
    assert ew.failure_cause(RESULTS["002_rooms"]) == "collision at t = 20.5 s with left_thigh, world/wall/door0_wall_a"
    assert ew.failure_cause(RESULTS["004_corridor"]) == "fall at t = 8.2 s: pelvis low"


def test_a_stall_names_the_opening_the_robot_ended_next_to():
    openings = [{"kind": "door", "name": "door0", "center_m": [4.0, 0.5], "width_m": 0.953, "leaf": True,
                 "admissible_m": None, "slab_admissible_m": 0.81},
                {"kind": "door", "name": "door1", "center_m": [9.0, 0.5], "width_m": 1.2, "leaf": False}]
    assert ew.nearest_opening(openings, [3.4, 0.5]) == \
        "ended 0.6 m from door0 (door 0.95 m wide, open leaf, slab beside it admissible 0.81 m)"
    assert ew.nearest_opening(openings, [6.5, -2.0]) == ""
    job = {"world": "w", "class": "rooms", "shortest_path_m": 9.0, "time_limit_s": 100.0, "openings": openings}
    row = ew.world_row(job, {**RESULTS["000_rooms"], "final_xy_m": [8.8, 0.4]})
    assert row["cause"].endswith("; ended 0.2 m from door1 (door 1.20 m wide)")


def test_host_exceptions_in_the_run_log_are_part_of_the_cause():
    log = ("t = 5.0 s\nperiodic task reactive failed\nTraceback (most recent call last):\n  File \"x.py\"\n"
           "ValueError: obstacles must be finite\nperiodic task reactive failed\nTraceback (most recent call last):\n"
           "  File \"x.py\"\nValueError: obstacles must be finite\n")
    assert ew.log_exceptions(log) == "reactive failed x2: ValueError: obstacles must be finite"
    row = ew.world_row({"world": "w", "class": "c", "shortest_path_m": 9.0, "time_limit_s": 100.0},
                       RESULTS["000_rooms"], log)
    assert row["cause"].endswith("host exceptions: reactive failed x2: ValueError: obstacles must be finite")


def test_the_table_counts_per_class_on_fake_results(fake_dir, tmp_path, monkeypatch):
    calls = []

    def fake_run_once(scenario, folder, extra):
        calls.append((scenario, extra))
        return RESULTS[folder.name]

    monkeypatch.setattr(batch, "run_once", fake_run_once)
    out = tmp_path / "out"
    lines, bar = [], io.StringIO()
    code = ew.eval_worlds_main(fake_dir, out, workers=2, log=lines.append, progress=bar)
    assert code == 1  # not every world succeeded
    limits = {s: e[e.index("--time-limit") + 1] for s, e in calls}
    assert limits[str(fake_dir / "000_rooms.toml")] == f"{time_limit_s(9.0):g}"
    summary = json.loads((out / "summary.json").read_text())
    by_class = {c["class"]: c for c in summary["classes"]}
    assert [c["class"] for c in summary["classes"]] == ["rooms", "corridor", "all"]
    assert (by_class["rooms"]["runs"], by_class["rooms"]["successes"], by_class["rooms"]["collisions"],
            by_class["rooms"]["timeouts"]) == (2, 0, 1, 1)
    c = by_class["corridor"]
    assert (c["runs"], c["successes"], c["falls"], c["collisions"]) == (3, 2, 1, 0)
    assert c["time_to_goal_mean_s"] == pytest.approx(40.0)
    # paths of 11 and 12 m over the 10 m shortest path less the 0.5 m goal tolerance
    assert c["path_ratio_mean"] == pytest.approx((11 / 9.5 + 12 / 9.5) / 2) and c["path_ratio_max"] == pytest.approx(12 / 9.5)
    assert (by_class["all"]["runs"], by_class["all"]["successes"]) == (5, 2)
    md = (out / "summary.md").read_text()
    assert "| corridor | 3 | 2 | 1 | 0 | 0 | 40.00 | 1.21 | 1.26 |" in md
    assert "| 002_rooms | rooms | 8.00 |" in md and "world/wall/door0_wall_a" in md
    assert any(line.startswith("[5/5]") and "ETA 0 s" in line for line in bar.getvalue().splitlines())
    report = (out / "report.html").read_text()
    assert '<table id="summary">' in report and "002_rooms" in report and (out / "summary.png").stat().st_size > 10_000
    (out / "report.html").unlink()
    from hcnav.cli import main as hcnav
    assert hcnav(["eval", "--worlds", str(fake_dir), "--report-only", "--out", str(out)]) == 0
    assert (out / "report.html").read_text().count("<tr>") == 1 + 3 + 1 + 5  # class table, world table


def test_limit_takes_the_first_files_and_a_file_without_sidecar_is_measured_here(tmp_path):
    generate(5, 2, tmp_path, classes=("low_ceiling",), log=lambda *_: None)
    (tmp_path / "001_low_ceiling.truth.json").unlink()
    jobs = ew.world_jobs(tmp_path)
    assert [j["world"] for j in jobs] == ["000_low_ceiling", "001_low_ceiling"]
    assert jobs[1]["class"] == "hand-made" and jobs[1]["shortest_path_m"] > 4.0
    assert jobs[1]["time_limit_s"] == time_limit_s(jobs[1]["shortest_path_m"])
    assert [j["world"] for j in ew.world_jobs(tmp_path, limit=1)] == ["000_low_ceiling"]


def test_an_unsolvable_hand_made_world_is_reported_not_run(tmp_path, monkeypatch):
    (tmp_path / "bad.toml").write_text(
        'name = "bad"\nroute_m = [[0.0, 0.0]]\n[goal]\nx_m = 4.0\ny_m = 0.0\n[map]\nx_range_m = [-1.0, 5.0]\n'
        'y_range_m = [-2.0, 2.0]\n[[walls]]\nname = "across"\nstart_m = [2.0, -2.0]\nend_m = [2.0, 2.0]\n')
    monkeypatch.setattr(batch, "run_once", lambda *a: pytest.fail("an unsolvable world must not run"))
    lines = []
    assert ew.eval_worlds_main(tmp_path, tmp_path / "out", workers=1, log=lines.append) == 1
    row = json.loads((tmp_path / "out" / "summary.json").read_text())["worlds"][0]
    assert row["outcome"] == "not run" and row["cause"].startswith("world rejected: goal not reachable")


def test_an_empty_folder_is_an_error(tmp_path):
    lines = []
    assert ew.eval_worlds_main(tmp_path, tmp_path / "out", log=lines.append) == 2
    assert "no scenario files" in lines[0]


def test_reused_results_do_not_count_toward_the_eta(fake_dir, tmp_path, monkeypatch):
    out = tmp_path / "out"
    for name in ("000_rooms", "001_corridor"):   # finished before: reused
        (out / name).mkdir(parents=True)
        (out / name / "result.json").write_text(json.dumps(RESULTS[name]))

    def fake_run_once(scenario, folder, extra):
        return RESULTS[folder.name]

    monkeypatch.setattr(batch, "run_once", fake_run_once)
    bar = io.StringIO()
    ew.eval_worlds_main(fake_dir, out, workers=1, log=lambda *_: None, progress=bar)
    progress = bar.getvalue().splitlines()
    assert len(progress) == 5
    # the two reused first: no trial has run yet, so no ETA; the last: nothing left
    assert all("(reused)" in line and "ETA ?" in line for line in progress[:2]), progress
    assert progress[-1].startswith("[5/5]") and progress[-1].endswith("ETA 0 s")
