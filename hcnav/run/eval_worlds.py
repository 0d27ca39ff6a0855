"""``hcnav eval --worlds DIR``: every scenario file of a folder, in-process, a table per world class.

Each world runs as ``hcnav run FILE --inproc --time-limit T`` in its own process (``--workers`` at a
time; latency-faithful like every in-process run unless ``--no-compute-delay``), with T scaled by the world's ground-truth shortest path (``hcnav.worlds_gen.time_limit_s``).
The shortest path and the world class come from the ``.truth.json`` sidecar ``hcnav worlds`` writes;
for a file without one they are computed here (``hcnav.world_check``) and the class is
``hand-made``. ``summary.md`` and ``summary.json`` in the output folder give, per class: runs,
successes, falls, collisions, timeouts, mean time to goal and mean path length over the
ground-truth shortest path to the goal disc (successful runs); per world: its outcome and the failure cause from the
events the run recorded. Finished runs are reused (delete a world's folder to run it again).
Columns: docs/worlds.md.
"""

from __future__ import annotations

import inspect
import json
import math
from collections import Counter
from pathlib import Path

import numpy as np

from hcnav.cluster import ClusterError
from hcnav.run.batch import Trial, run_trials
from hcnav.run.eval import _fmt, markdown_table
from hcnav.run.supervisor import Supervisor
from robot_host.robots import ROBOTS

# A run ends within the supervisor's goal tolerance of the goal: the robot's path is compared with
# the ground-truth shortest path to that disc, the shortest path to the goal minus the tolerance.
GOAL_TOLERANCE_M = inspect.signature(Supervisor.__init__).parameters["goal_tolerance_m"].default

# events that are not a cause (bookkeeping and the run's own end)
_QUIET_EVENTS = {"host_up", "host_down", "info", "goal_reached", "damping"}


def world_jobs(folder: Path, limit: int | None = None) -> list[dict]:
    """One job per ``*.toml`` in ``folder`` (sorted, first ``limit``): file, class, shortest path, time limit."""
    from hcnav.world_check import Unsolvable, check_world
    from hcnav.worlds_gen import time_limit_s
    from simworld.worlds import ScenarioError, load_scenario

    files = sorted(folder.glob("*.toml"))
    if not files:
        raise ValueError(f"no scenario files (*.toml) in {folder}")
    jobs = []
    for path in files[:limit]:
        sidecar = path.with_suffix(".truth.json")
        job = {"world": path.stem, "file": str(path), "class": "hand-made", "shortest_path_m": None, "problem": None}
        if sidecar.exists():
            truth = json.loads(sidecar.read_text())
            job.update({"class": truth["class"], "shortest_path_m": truth["shortest_path_m"],
                        "openings": truth.get("openings", []), "description": truth.get("description", "")})
        else:
            try:
                job["shortest_path_m"] = check_world(load_scenario(path)).shortest_path_m
            except (Unsolvable, ScenarioError) as exc:
                job["problem"] = str(exc)
        job["time_limit_s"] = time_limit_s(job["shortest_path_m"]) if job["shortest_path_m"] is not None else None
        jobs.append(job)
    return jobs


def failure_cause(result: dict) -> str:
    """Why a run failed, from its outcome and the events it recorded ('' for a success)."""
    if result.get("success"):
        return ""
    outcome = result.get("outcome")
    events = result.get("events", [])
    if outcome == "collision":
        c = result["collisions"][0] if result.get("collisions") else {}
        return f"collision at t = {c.get('t_s', math.nan):.1f} s with {', '.join(c.get('geoms', [])) or '?'}"
    if outcome == "fall":
        fall = next((e for e in events if e["kind"] == "fall"), None)
        if fall is None:
            return "fall"
        return f"fall at t = {fall['t_s']:.1f} s" + (f": {fall['detail']}" if fall.get("detail") else "")
    counts = Counter(e["kind"] for e in events if e["kind"] not in _QUIET_EVENTS)
    parts = []
    for kind, n in counts.most_common():
        first = next(e for e in events if e["kind"] == kind)
        detail = f" ({first['detail']})" if first.get("detail") else ""
        parts.append(f"{kind} x{n} from t = {first['t_s']:.1f} s{detail}")
    where = result.get("final_distance_to_goal_m")
    head = outcome or "no outcome"
    if where is not None:
        head += f", {where:.1f} m from the goal"
    return head + ("; " + "; ".join(parts) if parts else "; no planner or robot events")


def log_exceptions(run_log: str) -> str:
    """Exceptions the hosts logged during a run (a failed periodic task keeps the run going):
    ``"reactive failed x3: ValueError: ..."`` per distinct task and error, '' when none."""
    lines = run_log.splitlines()
    found: Counter = Counter()
    for i, line in enumerate(lines):
        if line.startswith("periodic task ") and line.endswith(" failed"):
            task = line[len("periodic task "):-len(" failed")]
            error = next((x for x in lines[i + 1:] if x and not x.startswith((" ", "Traceback"))), "?")
            found[(task, error)] += 1
    return "; ".join(f"{task} failed x{n}: {error}" for (task, error), n in found.most_common())


def nearest_opening(openings: list[dict], xy, within_m: float = 2.0) -> str:
    """'ended 0.6 m from door0 (door 1.13 m wide, ...)' for the opening nearest ``xy`` within
    ``within_m``, '' when there is none: where a stalled robot stood."""
    if not openings or xy is None:
        return ""
    o = min(openings, key=lambda o: math.dist(o["center_m"], xy))
    d = math.dist(o["center_m"], xy)
    if d > within_m:
        return ""
    extra = [f"{o['kind']} {o['width_m']:.2f} m wide"]
    extra += ["open leaf"] if o.get("leaf") else []
    extra += [f"{label} {o[k]:.2f} m" for k, label in (("admissible_m", "admissible"),
                                                          ("slab_admissible_m", "slab beside it admissible"))
              if o.get(k) is not None]
    return f"ended {d:.1f} m from {o['name']} ({', '.join(extra)})"


def world_row(job: dict, result: dict | None, run_log: str = "") -> dict:
    """The per-world entry of the summary."""
    row = {k: job[k] for k in ("world", "class", "shortest_path_m", "time_limit_s")}
    if job.get("problem"):
        return {**row, "outcome": "not run", "success": False, "falls": 0, "collisions": 0,
                "time_to_goal_s": None, "path_ratio": None, "cause": f"world rejected: {job['problem']}"}
    if result is None:
        return {**row, "outcome": "did not run", "success": False, "falls": 0, "collisions": 0,
                "time_to_goal_s": None, "path_ratio": None, "cause": "did not run (see its run.log)"}
    length = result.get("path_length_gait_m", result.get("path_length_m"))
    reference = (job["shortest_path_m"] or 0.0) - GOAL_TOLERANCE_M
    ratio = (length / reference) if result.get("success") and length and reference > 0 else None
    cause = failure_cause(result)
    near = nearest_opening(job.get("openings", []), result.get("final_xy_m")) if not result.get("success") else ""
    if near and result.get("outcome") != "collision":
        cause += "; " + near
    errors = log_exceptions(run_log)
    if errors:
        cause = (cause + "; " if cause else "") + "host exceptions: " + errors
    return {**row, "outcome": result["outcome"], "success": bool(result["success"]), "falls": result.get("falls", 0),
            "collisions": len(result.get("collisions", [])), "time_to_goal_s": result.get("time_to_goal_s"),
            "path_ratio": ratio, "cause": cause, "wall_time_s": result.get("wall_time_s")}


def summarize_worlds(rows: list[dict]) -> list[dict]:
    """Per world class (in order of appearance) and over all: counts and means."""
    classes = list(dict.fromkeys(r["class"] for r in rows))
    out = []
    for cls in classes + ["all"]:
        rs = [r for r in rows if cls == "all" or r["class"] == cls]
        times = [r["time_to_goal_s"] for r in rs if r["success"] and r["time_to_goal_s"] is not None]
        ratios = [r["path_ratio"] for r in rs if r["path_ratio"] is not None]
        out.append({"class": cls, "runs": len(rs), "successes": sum(r["success"] for r in rs),
                    "falls": sum(r["falls"] for r in rs), "collisions": sum(r["collisions"] for r in rs),
                    "timeouts": sum(r["outcome"] == "timeout" for r in rs),
                    "time_to_goal_mean_s": float(np.mean(times)) if times else None,
                    "path_ratio_mean": float(np.mean(ratios)) if ratios else None,
                    "path_ratio_max": float(np.max(ratios)) if ratios else None})
    return out


CLASS_COLUMNS = [("class", "class"), ("runs", "runs"), ("successes", "success"), ("falls", "falls"),
                 ("collisions", "collisions"), ("timeouts", "timeouts"), ("time_to_goal_mean_s", "time to goal s"),
                 ("path_ratio_mean", "path / shortest"), ("path_ratio_max", "worst path / shortest")]
WORLD_COLUMNS = [("world", "world"), ("class", "class"), ("shortest_path_m", "shortest m"), ("time_limit_s", "limit s"),
                 ("outcome", "outcome"), ("time_to_goal_s", "time to goal s"), ("path_ratio", "path / shortest"),
                 ("cause", "failure cause")]


def worlds_markdown(classes: list[dict], rows: list[dict]) -> str:
    lines = markdown_table(CLASS_COLUMNS, classes) + [""] + markdown_table(WORLD_COLUMNS, rows)
    return "\n".join(lines) + "\n"


def eval_worlds_main(folder: Path, out: Path, workers: int = 2, limit: int | None = None, seed: int = 0,
                     data_dir: str | None = None, compute_delay: bool = True, log=print,
                     cluster: str | None = None, progress=None, robot: str = ROBOTS[0]) -> int:
    """``progress``: the stream of the progress bar (default standard error)."""
    if limit is not None and limit < 1:
        log(f"hcnav eval: --limit must be >= 1, got {limit}")
        return 2
    try:
        jobs = world_jobs(folder, limit)
    except ValueError as exc:
        log(f"hcnav eval: {exc}")
        return 2
    out.mkdir(parents=True, exist_ok=True)
    log(f"hcnav eval: {len(jobs)} worlds from {folder}, {max(1, workers)} at a time"
        f"{' on the Ray cluster ' + cluster if cluster else ''}, results in {out}")
    by_world = {j["world"]: j for j in jobs}
    trials = []
    for job in jobs:
        if job["problem"]:
            continue
        args = ["--seed", str(seed), "--time-limit", f"{job['time_limit_s']:g}"]
        args += ["--data-dir", data_dir] if data_dir else []
        args += [] if compute_delay else ["--no-compute-delay"]
        args += ["--robot", robot] if robot != ROBOTS[0] else []
        trials.append(Trial(job["world"], job["file"], tuple(args)))

    def row(world: str, result: dict | None) -> dict:
        log_path = out / world / "run.log"
        return world_row(by_world[world], result, log_path.read_text(errors="replace") if log_path.exists() else "")

    def describe(trial: Trial, result: dict | None) -> str:
        r = row(trial.name, result)
        what = (f"goal in {r['time_to_goal_s']:.1f} s, path {_fmt(r['path_ratio'])} x shortest" if r["success"]
                else r["cause"])
        return f"{r['world']} ({r['class']}): {r['outcome']}: {what}"

    try:
        results = run_trials(trials, out, workers, cluster, describe, stream=progress, label="eval worlds")
    except ClusterError as exc:
        log(f"hcnav eval: {exc}")
        return 2
    ordered = [row(j["world"], results.get(j["world"])) if not j["problem"] else world_row(j, None) for j in jobs]
    classes = summarize_worlds(ordered)
    summary = {"worlds_dir": str(folder), "seed": seed, "classes": classes, "worlds": ordered}
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    text = worlds_markdown(classes, ordered)
    (out / "summary.md").write_text(text)
    from hcnav.run.report import write_report

    write_report(out, summary, {k: v for k, v in results.items() if v is not None})
    log(text)
    log(f"wrote {out / 'summary.md'}, {out / 'summary.json'}, {out / 'summary.png'} and {out / 'report.html'}")
    return 0 if all(r["success"] for r in ordered) else 1
