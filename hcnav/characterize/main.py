"""``hcnav characterize``: sweep the closed loop, build X_cfeas, fit heuristics and vSLIP.

    hcnav characterize [--quick] [--slopes 0,10,-10] [--workers N] [--seed S] [--out DIR]

Per slope:
1. feasible set: bisection along ``n_rays`` rays at each height (``feasible_set.py``), trials of
   ``trial_s`` seconds (30 s in full runs, paper §III-C);
2. yaw-rate range: bisection on the yaw rate at a nominal command, both signs;
3. X_cfeas: the largest shrink of the border hull holding only feasible tested commands;
4. verification: ``n_verify`` random commands inside X_cfeas in fresh trials, which also collect the
   samples for the foot-placement fit (eq. 6) and the vSLIP fit (eq. 3);
5. vSLIP validation: rollouts from the verification trials against the simulated pelvis over 2 s.

Trials run in ``--workers`` processes; every finished trial is cached in ``--cache`` (JSON lines,
keyed by its spec), so an interrupted run resumes where it stopped. Outputs in ``--out``:
``closed_loop_<slope>.json`` (what the planners load), ``characterization_<slope>.json`` (every
trial's outcome, borders, fit quality, timing) and plots (``feasible_set_<slope>.png``,
``foot_placement_<slope>.png``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import time
from dataclasses import asdict, dataclass
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from closed_loop_data import CASSIE_DATA_DIR, robot_data_dir
from hcnav.characterize.feasible_set import SweepPlan, bisect_ray, convex_subset, sample_inside
from hcnav.characterize.fit import fit_foot_placement, fit_vslip, rollout
from hcnav.characterize.trials import TrialResult, TrialSpec, closed_loop_fingerprint, run_trial
from hcnav.cli import fail
from hcnav.cluster import ClusterError, check_address, raising, worker_pool
from robot_host.robots import ROBOTS

TOOL_VERSION = "hcnav-characterize 1"
REPO = Path(__file__).resolve().parents[2]


@dataclass(frozen=True)
class Settings:
    heights_m: tuple[float, ...]
    n_rays: int
    tol: float
    trial_s: float
    verify_s: float
    n_verify: int
    yaw_tol_degps: float
    settle_s: float = 4.0

    @staticmethod
    def full() -> "Settings":
        return Settings(heights_m=(0.65, 0.7, 0.75, 0.8, 0.85, 0.9, 0.95, 1.0), n_rays=8, tol=1 / 16,
                        trial_s=30.0, verify_s=30.0, n_verify=24, yaw_tol_degps=2.0)

    @staticmethod
    def quick() -> "Settings":
        return Settings(heights_m=(0.7, 1.0), n_rays=4, tol=1 / 2, trial_s=3.0, verify_s=5.0,
                        n_verify=3, yaw_tol_degps=30.0, settle_s=1.5)


# -- cache ------------------------------------------------------------------------------------
class TrialCache:
    """JSON-lines files, one per process, read all at start: interrupted runs resume."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        folder.mkdir(parents=True, exist_ok=True)
        self.results: dict[str, TrialResult] = {}
        for path in sorted(folder.glob("*.jsonl")):
            for line in path.read_text().splitlines():
                try:
                    raw = json.loads(line)
                    self.results[raw["key"]] = TrialResult.from_json(raw["result"])
                except (ValueError, KeyError, TypeError):
                    continue  # a torn last line from an interrupted run

    def run(self, spec: TrialSpec) -> TrialResult:
        key = spec.key()
        hit = self.results.get(key)
        if hit is not None:
            return hit
        result = run_trial(spec)
        self.results[key] = result
        with open(self.folder / f"trials-{os.getpid()}.jsonl", "a") as fh:
            fh.write(json.dumps({"key": key, "result": result.to_json()}) + "\n")
        return result


_CACHE: TrialCache | None = None


def _worker_init(folder: str) -> None:
    global _CACHE
    _CACHE = TrialCache(Path(folder))


def _ray_task(args: tuple) -> tuple:
    slope, plan, k, height, trial_s, robot = args
    tested = []

    def feasible(vx: float, vy: float, qz: float) -> bool:
        res = _CACHE.run(TrialSpec(slope, vx, vy, qz, duration_s=trial_s, robot=robot))
        tested.append((vx, vy, qz, not res.fell))
        return not res.fell

    r = bisect_ray(feasible, plan, k, height)
    return k, height, r, tested


def _yaw_task(args: tuple) -> tuple:
    slope, sign, nominal, tol_degps, trial_s, robot = args
    lo, hi = 0.0, 60.0
    tested = []

    def ok(rate_degps: float) -> bool:
        res = _CACHE.run(TrialSpec(slope, nominal[0], nominal[1], nominal[2],
                                   yaw_rate_radps=sign * math.radians(rate_degps), duration_s=trial_s,
                                   robot=robot))
        tested.append((sign * rate_degps, not res.fell))
        return not res.fell

    if ok(hi):
        return sign, hi, tested
    while hi - lo > tol_degps:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return sign, lo, tested


def _spec_task(spec: TrialSpec) -> TrialResult:
    return _CACHE.run(spec)


def trial_pool(workers: int, cache: Path, cluster: str | None):
    """A pool of ``workers`` trial processes (``hcnav.cluster.worker_pool``): local (spawned), or
    Ray actors on a cluster. Every trial is deterministic and the results are gathered in a fixed
    order, so both give the same files.

    With a cluster, each worker keeps its own trial cache under ``cache`` on the machine it runs
    on: on a local Ray that is this machine's cache (resumable as with local processes); across
    machines, point ``--cache`` at a shared folder to resume from trials run elsewhere."""
    return worker_pool(workers, cluster, initializer=_worker_init, initargs=(str(cache),))


def _raising(results):
    return raising(results, "a characterization trial")


def _progress(total: int, label: str):
    from tqdm import tqdm

    return tqdm(total=total, desc=label, unit="task", file=sys.stderr, dynamic_ncols=True)


def characterize_slope(slope: float, s: Settings, pool, seed: int, out: Path, robot_mass_kg: float,
                       robot: str = "biped") -> dict:
    started = time.monotonic()
    plan = SweepPlan(heights_m=s.heights_m, n_rays=s.n_rays, tol=s.tol)
    tasks = [(slope, plan, k, h, s.trial_s, robot) for h in s.heights_m for k in range(s.n_rays)]
    borders, tested = {}, []
    bar = _progress(len(tasks), f"slope {slope:+.0f} feasible set")
    for k, h, r, t in _raising(pool.imap_unordered(_ray_task, tasks)):
        borders[(k, h)] = r
        tested.extend(t)
        bar.update()
    bar.close()
    nominal = (0.3, 0.0, 0.9)
    yaw = {}
    for sign, rate, t in _raising(pool.imap_unordered(_yaw_task, [
            (slope, +1, nominal, s.yaw_tol_degps, s.trial_s, robot),
            (slope, -1, nominal, s.yaw_tol_degps, s.trial_s, robot)])):
        yaw[sign] = rate
    tested_unique = {(round(a, 6), round(b, 6), round(c, 6)): f for a, b, c, f in tested}
    tested_list = [(*k, f) for k, f in sorted(tested_unique.items())]
    verified: list[TrialResult] = []
    for round_ in range(4):  # a failed verification joins the infeasible points; shrink and retry
        subset = convex_subset(plan, borders, tested_list,
                               vertex_heights=(min(s.heights_m), 0.85, max(s.heights_m)))
        verify_cmds = sample_inside(subset.vertices, s.n_verify, seed + round_)
        specs = [TrialSpec(slope, float(c[0]), float(c[1]), float(c[2]), duration_s=s.verify_s, collect=True,
                           settle_s=s.settle_s, robot=robot)
                 for c in verify_cmds]
        bar = _progress(len(specs), f"slope {slope:+.0f} verification {round_ + 1}")
        verified = []
        for res in _raising(pool.imap(_spec_task, specs)):
            verified.append(res)
            bar.update()
        bar.close()
        failed = [r for r in verified if r.fell]
        if not failed:
            break
        tested_list += [(r.spec.vx_mps, r.spec.vy_mps, r.spec.q_z_m, False) for r in failed]
    touchdowns = np.array([row for r in verified if not r.fell for row in r.touchdowns])
    stance = [np.array(r.stance) for r in verified if not r.fell and r.stance]
    feet = fit_foot_placement(touchdowns)
    vslip = fit_vslip(np.vstack(stance), robot_mass_kg, l0_min_m=float(subset.vertices[:, 2].max()))
    errors = _validate_rollouts(verified, vslip, feet, slope_deg=slope)
    n_tested = len(tested_list) + len(specs)
    n_feasible = sum(f for *_, f in tested_list) + sum(not r.fell for r in verified)
    record = {
        "slope_deg": slope, "robot": robot, "settings": asdict(s), "tool_version": TOOL_VERSION, "seed": seed,
        "closed_loop_fingerprint": closed_loop_fingerprint(robot),
        "tested": [list(t) for t in tested_list],
        "borders": [[k, h, r] for (k, h), r in sorted(borders.items(), key=lambda kv: (kv[0][1], kv[0][0]))],
        "yaw_rate_range_degps": [-yaw[-1], yaw[1]],
        "X_cfeas": {"vertices": subset.vertices.tolist(), "shrink": subset.shrink,
                    "volume": subset.volume, "feasible_volume": subset.feasible_volume,
                    "volume_fraction": subset.volume_fraction, "heights_used": list(subset.heights_used)},
        "verification": [{"command": [r.spec.vx_mps, r.spec.vy_mps, r.spec.q_z_m], "fell": r.fell,
                          "duration_s": r.spec.duration_s} for r in verified],
        "verification_all_passed": not any(r.fell for r in verified),
        "foot_placement": {"A": feet.A.tolist(), "b": feet.b.tolist(), "r2": list(feet.r2),
                           "half_width_m": feet.half_width_m, "samples": feet.samples},
        "vslip": {"m_kg": vslip.m_kg, "l0_m": vslip.l0_m, "K_coeffs": list(vslip.K_coeffs),
                  "rms_force_n": vslip.rms_force_n, "samples": vslip.samples},
        "vslip_rollout_error_2s": errors,
        "commands_tested": n_tested, "commands_feasible": int(n_feasible),
        "wall_time_s": time.monotonic() - started,
    }
    tag = f"{round(slope):+03d}"
    # The files hold only what the trials determine (the same bytes for the same trials, whichever
    # pool ran them); how long it took is printed, not written.
    (out / f"characterization_{tag}.json").write_text(
        json.dumps({k: v for k, v in record.items() if k != "wall_time_s"}, indent=1))
    _write_closed_loop(record, out / f"closed_loop_{tag}.json")
    try:
        from hcnav.characterize.plots import plot_feasible_set, plot_foot_placement

        plot_feasible_set(record, out / f"feasible_set_{tag}.png")
        plot_foot_placement(record, touchdowns, out / f"foot_placement_{tag}.png")
    except ImportError as exc:
        print(f"plots skipped: {exc}", file=sys.stderr)
    return record


def _validate_rollouts(verified: list[TrialResult], vslip, feet, horizon_s: float = 2.0,
                       slope_deg: float = 0.0) -> dict:
    """RMS and final error of 2 s vSLIP rollouts against the simulated pelvis (on the trial's
    incline: footholds on the ground, the heuristics on the height above it); a rollout that
    diverges (non-finite) is counted apart, not averaged."""
    rms, final, diverged = [], [], 0
    for res in verified:
        if res.fell or len(res.stance) < 400:
            continue
        st = np.array(res.stance)
        # start at the first sample of a stance (foot changed), with finite-difference velocity
        starts = [i for i in range(1, len(st) - 1) if st[i, 7] != st[i - 1, 7]]
        if not starts:
            continue
        i = starts[0]
        dt = st[i + 1, 0] - st[i, 0]
        vel = (st[i + 1, 1:4] - st[i, 1:4]) / dt
        x0 = np.array([*st[i, 1:4], 0.0, *vel, 0.0])
        pred = rollout(x0, st[i, 4:7], vslip, feet, horizon_s, dt_s=dt,
                       ground_slope=math.tan(math.radians(slope_deg)))
        n = min(len(pred), len(st) - i)
        err = np.linalg.norm(pred[:n, 1:4] - st[i:i + n, 1:4], axis=1)
        if not np.all(np.isfinite(err)):
            diverged += 1
            continue
        rms.append(float(np.sqrt(np.mean(err ** 2))))
        final.append(float(err[-1]))
    if not rms:
        return {"trials": 0, "diverged": diverged}
    return {"trials": len(rms), "diverged": diverged, "rms_m_median": float(np.median(rms)), "rms_m_max": float(np.max(rms)),
            "final_m_median": float(np.median(final)), "final_m_max": float(np.max(final))}


def _run_date() -> datetime:
    """Now, or ``$SOURCE_DATE_EPOCH`` (the reproducible-builds convention) when set."""
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    if epoch is not None and epoch.isdigit():
        return datetime.fromtimestamp(int(epoch), timezone.utc)
    return datetime.now(timezone.utc)


def _write_closed_loop(record: dict, path: Path) -> None:
    from closed_loop_data import ClosedLoopData, Provenance, save_closed_loop_data

    data = ClosedLoopData(
        slope_deg=record["slope_deg"], p_cfeas=np.array(record["X_cfeas"]["vertices"]),
        yaw_rate_range_radps=np.radians(record["yaw_rate_range_degps"]),
        A=np.array(record["foot_placement"]["A"]), b=np.array(record["foot_placement"]["b"]),
        m_kg=record["vslip"]["m_kg"], l0_m=record["vslip"]["l0_m"],
        K_coeffs=np.array(record["vslip"]["K_coeffs"]),
        provenance=Provenance(tool_version=TOOL_VERSION, seed=record["seed"],
                              date_utc=_run_date().strftime("%Y-%m-%dT%H:%M:%SZ"),
                              commands_tested=record["commands_tested"],
                              commands_feasible=record["commands_feasible"],
                              note=(f"quick run on the simulated {record['robot']}: coarse grid, short trials; "
                                    "not for planning" if record["settings"]["trial_s"] < 30 else
                                    f"measured by hcnav characterize on the simulated {record['robot']}")
                              + f"; closed-loop fingerprint {record['closed_loop_fingerprint']}"))
    save_closed_loop_data(data, path)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="hcnav characterize", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="coarse grid and short trials (CI check of the pipeline)")
    parser.add_argument("--slopes", default="0", help="comma-separated slopes in degrees (default 0; e.g. 0,10,-10)")
    parser.add_argument("--workers", type=int, default=max(1, (os.cpu_count() or 2)), help="trial processes")
    parser.add_argument("--seed", type=int, default=0, help="seed of the verification sampling")
    parser.add_argument("--out", default=None, help="output folder (default closed_loop_data/data, or out/characterize-quick with --quick)")
    parser.add_argument("--cache", default=None, help="trial cache folder (default .cache/characterize)")
    parser.add_argument("--rays", type=int, default=None, help="rays per height (default 8; quick 4)")
    parser.add_argument("--robot", choices=ROBOTS, default=ROBOTS[0],
                        help=f"simulated robot (default {ROBOTS[0]}); Cassie's data go to "
                             f"{CASSIE_DATA_DIR.relative_to(REPO)} by default")
    parser.add_argument("--cluster", default=None, metavar="ADDRESS",
                        help="run the trials on a Ray cluster: ray://HOST:PORT (a running cluster's client "
                             "address) or auto (a local Ray started by this command); default: local processes")
    args = parser.parse_args(argv)
    try:
        slopes = [float(v) for v in args.slopes.split(",") if v.strip()]
    except ValueError:
        parser.error(f"--slopes wants numbers, got {args.slopes!r}")
    if args.workers < 1:
        parser.error("--workers must be >= 1")
    try:
        check_address(args.cluster)
    except ClusterError as exc:
        parser.error(str(exc))
    settings = Settings.quick() if args.quick else Settings.full()
    if args.rays is not None:
        settings = dataclasses.replace(settings, n_rays=args.rays)
    out = Path(args.out) if args.out else (REPO / "out" / "characterize-quick" if args.quick
                                            else robot_data_dir(args.robot))
    out.mkdir(parents=True, exist_ok=True)
    cache = Path(args.cache) if args.cache else REPO / ".cache" / "characterize"
    mass = robot_mass_kg(args.robot)
    started = time.monotonic()
    try:
        with trial_pool(args.workers, cache, args.cluster) as pool:
            _characterize(slopes, settings, pool, args.seed, out, mass, args.robot)
    except ClusterError as exc:
        return fail("characterize", exc, 2)
    print(f"wrote {out} in {time.monotonic() - started:.0f} s")
    return 0


def robot_mass_kg(robot: str) -> float:
    """The simulated robot's total mass (the vSLIP fit's m)."""
    if robot == "cassie":
        from robot_host.cassie_model import total_mass_kg

        return total_mass_kg()
    from robot_host.biped_model import DEFAULT_GEOMETRY

    return DEFAULT_GEOMETRY.total_mass_kg


def _characterize(slopes: list[float], settings: Settings, pool, seed: int, out: Path, mass: float,
                  robot: str = "biped") -> None:
    for slope in slopes:
        rec = characterize_slope(slope, settings, pool, seed, out, mass, robot)
        sub = rec["X_cfeas"]
        print(f"{robot}, slope {slope:+.0f} deg: {rec['commands_feasible']}/{rec['commands_tested']} commands feasible; "
              f"X_cfeas {len(sub['vertices'])} vertices, shrink {sub['shrink']:.2f}, "
              f"{100 * sub['volume_fraction']:.0f}% of the feasible volume; verification "
              f"{'passed' if rec['verification_all_passed'] else 'FAILED'}; yaw rate "
              f"{rec['yaw_rate_range_degps']} deg/s; foot-placement R^2 "
              f"{[round(r, 3) for r in rec['foot_placement']['r2']]}; vSLIP rollout "
              f"{rec['vslip_rollout_error_2s']}; {rec['wall_time_s']:.0f} s", flush=True)


if __name__ == "__main__":
    # Run the module's own copy, not __main__'s: the pool pickles the task functions by module
    # name, and a Ray worker has no __main__ to find them in.
    from hcnav.characterize.main import main as _main

    sys.exit(_main())
