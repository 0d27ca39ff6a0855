"""The trials of ``hcnav eval`` (paper scenarios and ``--worlds``): each one ``hcnav run SCENARIO
--inproc`` in its own process, ``workers`` at a time, here or on a Ray cluster (``hcnav.cluster``).

A trial's folder under the eval's output folder holds its ``result.json``, ``run.log`` and plots; a
folder with a ``result.json`` is reused, so an interrupted eval resumes where it stopped, on either
pool. On the local pool a run writes into its folder directly; on a cluster it writes into a
scratch folder on the machine that runs it (a scenario file travels with the trial) and its files
come back to the eval's folder when it ends. In-process runs are deterministic for a given seed, so
both give the same results except the wall-clock figures (``WALL_CLOCK_KEYS``).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable, TextIO

from hcnav.cluster import raising, worker_pool
from hcnav.progress import Progress

REPO = Path(__file__).resolve().parents[2]

# result.json figures measured on the wall clock: they differ from run to run and machine to machine
WALL_CLOCK_KEYS = ("planner_solve_time_ms", "solve_times_ms", "wall_time_s", "real_time_factor",
                   "real_time_factor_with_startup", "host_counters")


@dataclass(frozen=True)
class Trial:
    name: str                     # its folder under the eval's output folder
    scenario: str                 # a paper scenario's name or a scenario file
    args: tuple[str, ...] = ()    # more ``hcnav run`` arguments (seed, time limit, ...)
    scenario_text: str | None = None  # a scenario file's contents, for a machine that lacks the file


def run_once(scenario: str, folder: Path, extra: list[str]) -> dict | None:
    """``hcnav run SCENARIO --inproc`` in its own process, writing to ``folder``; its result, or
    None when it wrote none (``folder/run.log`` says why). A folder with a result is reused."""
    result_path = folder / "result.json"
    if not result_path.exists():
        cmd = [sys.executable, "-m", "hcnav.run.main", scenario, "--inproc", "--out", str(folder), "--no-record",
               *extra]
        # the run imports the same hcnav as this process (on a cluster: the uploaded sources)
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (str(REPO), os.environ.get("PYTHONPATH"))
                                                          if p)}
        folder.mkdir(parents=True, exist_ok=True)
        with open(folder / "run.log", "w") as log:
            subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT, check=False, env=env)
    return json.loads(result_path.read_text()) if result_path.exists() else None


def run_trial(task: tuple[Trial, str | None]) -> dict:
    """One trial in a pool's worker: into ``folder`` when given (it is on this machine), else into
    a scratch folder whose files are returned. ``{"name", "result", "files", "wall_s"}``."""
    trial, folder = task
    started = time.monotonic()
    if folder is not None:
        result = run_once(trial.scenario, Path(folder), list(trial.args))
        return {"name": trial.name, "result": result, "files": None, "wall_s": time.monotonic() - started}
    scratch = Path(tempfile.mkdtemp(prefix="hcnav-eval-"))
    try:
        scenario = trial.scenario
        if trial.scenario_text is not None:
            scenario = str(scratch / Path(trial.scenario).name)
            Path(scenario).write_text(trial.scenario_text)
        target = scratch / trial.name
        result = run_once(scenario, target, list(trial.args))
        files = {str(p.relative_to(target)): p.read_bytes() for p in sorted(target.rglob("*")) if p.is_file()}
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    return {"name": trial.name, "result": result, "files": files, "wall_s": time.monotonic() - started}


def _for_cluster(trial: Trial) -> Trial:
    path = Path(trial.scenario)
    return replace(trial, scenario_text=path.read_text()) if path.suffix == ".toml" and path.is_file() else trial


def run_trials(trials: list[Trial], out: Path, workers: int, cluster: str | None,
               describe: Callable[[Trial, dict | None], str], stream: TextIO | None = None,
               label: str = "eval") -> dict[str, dict | None]:
    """Run every trial without a result in ``out`` (reuse the others), with a progress bar on
    ``stream`` (default standard error; ``describe`` gives a finished trial's line). Returns each
    trial's result by name (None: the run wrote none, see its run.log). Raises
    ``hcnav.cluster.ClusterError`` when the cluster cannot be used."""
    by_name = {t.name: t for t in trials}
    if len(by_name) != len(trials):
        raise ValueError("two trials share an output folder")
    results: dict[str, dict | None] = {}
    for t in trials:
        path = out / t.name / "result.json"
        if path.exists():
            results[t.name] = json.loads(path.read_text())
    todo = [t for t in trials if t.name not in results]
    progress = Progress(len(trials), len(todo), min(workers, len(todo)) or 1, label=label, stream=stream)
    try:
        for t in trials:
            if t.name in results:
                progress.finish(describe(t, results[t.name]) + " (reused)", None)
        if todo:
            tasks = [(_for_cluster(t), None) if cluster else (t, str(out / t.name)) for t in todo]
            with worker_pool(max(1, min(workers, len(todo))), cluster, threads=True) as pool:
                for done in raising(pool.imap_unordered(run_trial, tasks), "an eval run"):
                    if done["files"] is not None:
                        folder = out / done["name"]
                        # result.json last: a folder with a result is complete
                        for rel, data in sorted(done["files"].items(), key=lambda kv: kv[0] == "result.json"):
                            (folder / rel).parent.mkdir(parents=True, exist_ok=True)
                            (folder / rel).write_bytes(data)
                    results[done["name"]] = done["result"]
                    progress.finish(describe(by_name[done["name"]], done["result"]), done["wall_s"])
    finally:
        progress.close()
    return results
