"""``hcnav eval``'s trials: the progress bar and its ETA, resuming, and the cluster path (a run in a
scratch folder whose files come back), then a real tiny eval on a local Ray against the local pool."""

import contextlib
import io
import json
import subprocess
import sys
from multiprocessing.pool import ThreadPool
from pathlib import Path

import pytest

import hcnav.run.batch as batch
from hcnav.progress import Progress, clock_text, eta_s

REPO = Path(__file__).resolve().parents[2]
OVERHANG = REPO / "scenarios" / "test" / "overhang.toml"


class _Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_eta_is_the_median_trial_time_over_the_workers():
    assert eta_s([], [0.0], 3, 2) is None          # nothing ran yet: unknown
    assert eta_s([10.0], [], 0, 2) == 0.0         # nothing left
    # two running for 4 s and 0 s, three queued, median 10 s, two workers: 6 | 10 -> 16 | 20 -> 26
    assert eta_s([9.0, 10.0, 30.0], [4.0, 0.0], 3, 2) == pytest.approx(26.0)
    assert eta_s([10.0], [12.0], 0, 2) == 0.0     # overdue: ends any moment


def test_plain_lines_off_a_terminal_with_count_elapsed_and_eta():
    clock, out = _Clock(), io.StringIO()
    p = Progress(total=5, to_run=4, workers=2, stream=out, clock=clock)
    p.finish("a (reused)", None)
    for t, dur in ((10.0, 10.0), (11.0, 11.0), (21.0, 11.0), (22.0, 11.0)):
        clock.t = t
        p.finish("run", dur)
    p.close()
    lines = out.getvalue().splitlines()
    assert lines[0] == "[1/5] a (reused); 0 s elapsed, ETA ?"
    # after the first run: the other running one ends at 10 s, the two queued ones take 10 s each
    # on the two workers: 10 s
    assert lines[1] == "[2/5] run; 10 s elapsed, ETA 10 s"
    assert lines[-1] == "[5/5] run; 22 s elapsed, ETA 0 s"
    assert "\r" not in out.getvalue()


class _Tty(io.StringIO):
    def isatty(self):
        return True


def test_a_terminal_gets_a_redrawn_bar_under_the_trial_lines():
    clock, out = _Clock(), _Tty()
    p = Progress(total=4, to_run=4, workers=1, stream=out, clock=clock, refresh_s=0, width=8)
    clock.t = 100.0
    p.finish("first", 100.0)
    clock.t = 130.0  # the ETA counts down between two ends
    assert p.eta_s() == pytest.approx(270.0)
    assert p.bar() == f"eval [##------] 1/4  {clock_text(130.0)} elapsed  ETA {clock_text(270.0)}"
    p.close()
    text = out.getvalue()
    assert text.startswith("eval [--------] 0/4")
    assert "\r\033[K[1/4] first\neval [##------] 1/4" in text and text.endswith("\n")


def _fake_run(calls):
    def run_once(scenario, folder, extra):
        calls.append((scenario, Path(scenario).read_text() if scenario.endswith(".toml") else None, list(extra)))
        folder.mkdir(parents=True, exist_ok=True)
        seed = int(extra[extra.index("--seed") + 1])
        (folder / "run.log").write_text(f"ran {scenario}\n")
        (folder / "plots").mkdir(exist_ok=True)
        (folder / "plots" / "p.png").write_bytes(b"\x89PNG" + bytes([seed]))
        result = {"scenario": "test_overhang", "seed": seed, "outcome": "goal_reached"}
        (folder / "result.json").write_text(json.dumps(result))
        return result
    return run_once


def _trials():
    return [batch.Trial(f"overhang-s{seed}", str(OVERHANG), ("--seed", str(seed))) for seed in range(3)]


def test_local_trials_write_their_folders_and_a_second_eval_reuses_them(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(batch, "run_once", _fake_run(calls))
    bar = io.StringIO()
    got = batch.run_trials(_trials(), tmp_path, 2, None, lambda t, r: t.name, stream=bar)
    assert [got[f"overhang-s{i}"]["seed"] for i in range(3)] == [0, 1, 2]
    assert sorted(c[0] for c in calls) == [str(OVERHANG)] * 3  # the file itself, here
    assert (tmp_path / "overhang-s2" / "plots" / "p.png").read_bytes() == b"\x89PNG\x02"
    (tmp_path / "overhang-s1" / "result.json").unlink()       # an interrupted run
    calls.clear()
    bar = io.StringIO()
    again = batch.run_trials(_trials(), tmp_path, 2, None, lambda t, r: t.name, stream=bar)
    assert [c[2] for c in calls] == [["--seed", "1"]] and again == got
    assert bar.getvalue().count("(reused)") == 2


def test_on_a_cluster_a_run_happens_in_scratch_and_its_files_come_back(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(batch, "run_once", _fake_run(calls))

    @contextlib.contextmanager
    def pool(workers, cluster, threads=False):  # a cluster's pool, here as threads
        assert cluster == "ray://10.0.0.1:10001" and threads
        with ThreadPool(workers) as p:
            yield p

    monkeypatch.setattr(batch, "worker_pool", pool)
    got = batch.run_trials(_trials(), tmp_path / "out", 2, "ray://10.0.0.1:10001", lambda t, r: t.name,
                           stream=io.StringIO())
    # the scenario file travelled with the trial: the run read a copy outside the eval's folder
    assert all(c[0] != str(OVERHANG) and c[1] == OVERHANG.read_text() for c in calls)
    for seed in range(3):
        folder = tmp_path / "out" / f"overhang-s{seed}"
        assert json.loads((folder / "result.json").read_text()) == got[folder.name]
        assert (folder / "plots" / "p.png").read_bytes() == b"\x89PNG" + bytes([seed])
        assert (folder / "run.log").read_text().startswith("ran /")
    assert not any(Path(c[0]).parent.exists() for c in calls), "a scratch folder was left behind"


def test_eval_refuses_a_bad_cluster_address_and_time_limit(capsys):
    from hcnav.cli import main as hcnav

    with pytest.raises(SystemExit) as exc:
        hcnav(["eval", "--cluster", "10.0.0.1:10001"])
    assert exc.value.code == 2 and "ray://HOST:PORT or auto" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        hcnav(["eval", "--time-limit", "nan"])
    assert "--time-limit must be a positive" in capsys.readouterr().err


def _eval(out, *extra):
    return subprocess.run([sys.executable, "-m", "hcnav.run.eval", "--scenarios", str(OVERHANG), "--seeds", "2",
                           "--ablation", "", "--time-limit", "2", "--workers", "2", "--out", str(out), *extra],
                          capture_output=True, text=True, timeout=900)


@pytest.mark.slow
@pytest.mark.timeout(1200)
def test_a_local_ray_gives_the_results_of_the_local_pool(tmp_path):
    pytest.importorskip("ray")
    local = _eval(tmp_path / "local")
    ray = _eval(tmp_path / "ray", "--cluster", "auto")
    assert ray.returncode == local.returncode == 1, ray.stderr[-3000:]  # 2 s is too short to reach the goal
    names = ["overhang-s0", "overhang-s1"]
    for name in names:
        a = json.loads((tmp_path / "local" / name / "result.json").read_text())
        b = json.loads((tmp_path / "ray" / name / "result.json").read_text())
        for key in batch.WALL_CLOCK_KEYS:
            a.pop(key), b.pop(key)
        assert a == b, name
        assert a["seed"] == int(name[-1]) and a["sim_time_s"] > 2.0
        assert sorted(p.name for p in (tmp_path / "ray" / name).iterdir()) == \
            sorted(p.name for p in (tmp_path / "local" / name).iterdir())
    assert "Ray cluster auto" in ray.stdout and (tmp_path / "ray" / "report.html").exists()
    again = _eval(tmp_path / "ray", "--cluster", "auto")  # resumed: every run reused, Ray not needed for them
    assert again.returncode == 1 and again.stderr.count("(reused)") == 2


def test_eval_passes_its_robot_to_every_run():
    from hcnav.run.eval import paper_trials

    biped = paper_trials(["sim_validation"], ["sim_validation"], 2)
    cassie = paper_trials(["sim_validation"], ["sim_validation"], 2, robot="cassie")
    assert len(biped) == len(cassie) == 4
    assert all("--robot" not in trial.args for trial, _ in biped)  # the default robot: no flag
    for trial, _ in cassie:
        i = trial.args.index("--robot")
        assert trial.args[i + 1] == "cassie"
    # their own folders: an eval of one robot never reuses the other's finished runs
    assert {t.name for t, _ in biped}.isdisjoint({t.name for t, _ in cassie})
