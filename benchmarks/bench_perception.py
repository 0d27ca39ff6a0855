"""Perception benchmark: integration per frame and grid build at 0.1 m, before and after in one run.

    .venv/bin/python benchmarks/bench_perception.py [--world height_constrained] [--frames 120]
        [--baseline main] [--rounds 2] [--out benchmarks/results/perception.json]

Frames come from the simulated D435-like camera (simworld.cameras, 212 x 120, noise on) swept along
the scenario's route at the `hcnav map` camera height and tilt, one frame every 0.05 m (the route is
repeated to reach `--frames`); every variant renders the same frames. The grid is built after
every third frame: 15 frames/s with the grid at 5 Hz. Each variant runs in its own process with
Open3D on one thread (OMP_NUM_THREADS=1), so the figures are for one core:

- `after`: this tree's perception_host with its defaults (0.1 m cells);
- `before`: perception_host as of the git revision `--baseline` (extracted with `git archive`),
  with its defaults except `cell_size_m = 0.1`, the grid resolution now published;
- `before_0.5m`: the same revision at its own default 0.5 m cells (what was published before).

Variants alternate `--rounds` times and the figures pool the rounds, so a load change on a shared
machine hits both. Per frame and per grid both the process CPU time and the wall time are
recorded (the first 3 frames and grid of each run are a warm-up, not timed); CPU time is what a
free core would take. Prints a table and writes the JSON.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tarfile  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from io import BytesIO  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benchmarks" / "results" / "perception.json"
FRAME_RATE_HZ = 15.0
GRID_EVERY = 3  # frames per grid: 5 Hz
WARM_UP_FRAMES = 3
TARGET_INTEGRATE_MS = 10.0
TARGET_GRID_MS = 50.0


def percentiles(values_ms) -> dict[str, float]:
    array = np.asarray(values_ms, dtype=float)
    return {"p50": round(float(np.percentile(array, 50)), 3),
            "p99": round(float(np.percentile(array, 99)), 3),
            "mean": round(float(array.mean()), 3), "max": round(float(array.max()), 3),
            "n": int(array.size)}


def worker(world: str, frames: int, config_json: str) -> dict:
    """Run one variant in this process (perception_host as found on sys.path); timings in ms."""
    from hcnav.map_tool import DEFAULT_HEIGHT_M, DEFAULT_TILT_DEG, resolve_world
    from perception_host.config import PerceptionConfig
    from perception_host.mapper import Mapper
    from simworld.cameras import DepthCamera, DepthCameraConfig, kinematic_sweep_poses
    from simworld.worlds import load_scenario, terrain_profile, world_model

    scenario = load_scenario(resolve_world(world))
    model, data = world_model(scenario)
    camera = DepthCamera(model, DepthCameraConfig(noise=True, seed=0))
    poses = kinematic_sweep_poses(scenario.route_m, DEFAULT_HEIGHT_M, np.radians(DEFAULT_TILT_DEG),
                                  0.05, terrain_profile=terrain_profile(scenario))
    rendered = [camera.render(data, poses[i % len(poses)]) for i in range(frames)]
    overrides = json.loads(config_json)
    config = PerceptionConfig(centre_xy_m=(4.0, 0.0), recentre_margin_m=0.0,
                              terrain_profile=tuple(tuple(p) for p in terrain_profile(scenario)),
                              **overrides)
    mapper = Mapper(config)
    out = {"integrate_cpu": [], "integrate_wall": [], "grid_cpu": [], "grid_wall": []}
    for frame in rendered[:WARM_UP_FRAMES]:  # first allocations and imports, not timed
        mapper.integrate(frame.depth_m, frame.fx_px, frame.fy_px, frame.cx_px, frame.cy_px,
                         frame.T_world_camera, stamp_s=0.0)
    mapper.grid()
    for i, frame in enumerate(rendered[WARM_UP_FRAMES:], start=WARM_UP_FRAMES):
        wall, cpu = time.perf_counter(), time.process_time()
        mapper.integrate(frame.depth_m, frame.fx_px, frame.fy_px, frame.cx_px, frame.cy_px,
                         frame.T_world_camera, stamp_s=i / FRAME_RATE_HZ)
        out["integrate_cpu"].append((time.process_time() - cpu) * 1e3)
        out["integrate_wall"].append((time.perf_counter() - wall) * 1e3)
        if (i + 1) % GRID_EVERY == 0:
            wall, cpu = time.perf_counter(), time.process_time()
            grid = mapper.grid()
            out["grid_cpu"].append((time.process_time() - cpu) * 1e3)
            out["grid_wall"].append((time.perf_counter() - wall) * 1e3)
    stages = mapper.timing()
    out["cloud_p50_ms"], out["voxel_p50_ms"] = stages.cloud_p50_ms, stages.voxel_p50_ms
    out["cells"] = list(grid.shape)
    out["cell_m"] = config.cell_size_m
    out["outlier_method"] = config.outlier_method
    return out


def baseline_tree(revision: str, into: Path) -> Path:
    """perception_host/ of a git revision, extracted under `into`; returns the directory to put
    first on PYTHONPATH."""
    archive = subprocess.run(["git", "-C", str(REPO), "archive", revision, "perception_host"],
                             check=True, capture_output=True).stdout
    with tarfile.open(fileobj=BytesIO(archive)) as tar:
        tar.extractall(into, filter="data")
    return into


def run_variant(path_first: Path | None, world: str, frames: int, overrides: dict) -> dict:
    env = dict(os.environ, OMP_NUM_THREADS="1")
    paths = ([str(path_first)] if path_first else []) + [str(REPO)]
    env["PYTHONPATH"] = os.pathsep.join(paths + [env.get("PYTHONPATH", "")])
    done = subprocess.run([sys.executable, __file__, "--worker", "--world", world, "--frames",
                           str(frames), "--config", json.dumps(overrides)],
                          check=True, capture_output=True, text=True, env=env, cwd=REPO)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--world", default="height_constrained")
    parser.add_argument("--frames", type=int, default=120)
    parser.add_argument("--baseline", default="main",
                        help="git revision of the 'before' perception_host (default main)")
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--out", type=Path, default=RESULTS)
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--config", default="{}", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.frames < WARM_UP_FRAMES + GRID_EVERY or args.rounds < 1:
        parser.error(f"--frames must be at least {WARM_UP_FRAMES + GRID_EVERY} and --rounds at "
                     "least 1")
    if args.worker:
        print(json.dumps(worker(args.world, args.frames, args.config)))
        return 0

    pooled: dict[str, dict] = {}
    with tempfile.TemporaryDirectory(prefix="bench_perception_") as tmp:
        before = baseline_tree(args.baseline, Path(tmp))
        variants = (("before", before, {"cell_size_m": 0.1}),
                    ("before_0.5m", before, {}),
                    ("after", None, {}))
        for _ in range(args.rounds):
            for name, path_first, overrides in variants:
                result = run_variant(path_first, args.world, args.frames, overrides)
                slot = pooled.setdefault(name, {"runs": []})
                slot["runs"].append(result)
    summary = {}
    for name, slot in pooled.items():
        runs = slot["runs"]
        summary[name] = {
            "cell_m": runs[0]["cell_m"], "cells": runs[0]["cells"],
            "outlier_method": runs[0]["outlier_method"],
            "integrate_ms": {k: percentiles(np.concatenate([r[f"integrate_{k}"] for r in runs]))
                             for k in ("cpu", "wall")},
            "grid_build_ms": {k: percentiles(np.concatenate([r[f"grid_{k}"] for r in runs]))
                              for k in ("cpu", "wall")},
            "stage_p50_wall_ms": {"depth_to_cloud": round(float(np.median([r["cloud_p50_ms"] for r in runs])), 3),
                                  "voxel_update": round(float(np.median([r["voxel_p50_ms"] for r in runs])), 3)},
        }
    after, before = summary["after"], summary["before"]
    result = {
        "world": args.world, "frames_per_run": args.frames, "rounds": args.rounds,
        "baseline_revision": args.baseline,
        "baseline_commit": subprocess.run(["git", "-C", str(REPO), "rev-parse", args.baseline],
                                          capture_output=True, text=True).stdout.strip(),
        "frame_rate_hz": FRAME_RATE_HZ, "grid_rate_hz": FRAME_RATE_HZ / GRID_EVERY,
        "image_px": [212, 120], "camera_noise": True,
        "targets_ms": {"integrate_p99": TARGET_INTEGRATE_MS, "grid_p99": TARGET_GRID_MS},
        "variants": summary,
        "speedup_cpu_p50": {
            "integrate": round(before["integrate_ms"]["cpu"]["p50"] / after["integrate_ms"]["cpu"]["p50"], 2),
            "grid_build": round(before["grid_build_ms"]["cpu"]["p50"] / after["grid_build_ms"]["cpu"]["p50"], 2)},
        "meets_targets_cpu_p99": bool(after["integrate_ms"]["cpu"]["p99"] <= TARGET_INTEGRATE_MS
                                      and after["grid_build_ms"]["cpu"]["p99"] <= TARGET_GRID_MS),
        "load_average_1m": round(os.getloadavg()[0], 2),
        "omp_num_threads": "1", "python": platform.python_version(),
        "machine": platform.machine(), "cpu_count": os.cpu_count(),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"perception on {args.world}: {args.frames} frames x {args.rounds} rounds per variant, "
          f"212x120 with noise, grid every {GRID_EVERY} frames; before = {args.baseline} "
          f"({result['baseline_commit'][:9]}); load average {result['load_average_1m']}")
    print(f"{'variant':<12} {'cells':>8} {'integrate cpu p50/p99':>22} {'wall p50/p99':>16} "
          f"{'grid cpu p50/p99':>18} {'wall p50/p99':>16}")
    for name, v in summary.items():
        i, g = v["integrate_ms"], v["grid_build_ms"]
        print(f"{name:<12} {v['cell_m']:>6g} m {i['cpu']['p50']:>10.1f} / {i['cpu']['p99']:<9.1f} "
              f"{i['wall']['p50']:>7.1f} / {i['wall']['p99']:<7.1f} {g['cpu']['p50']:>8.1f} / "
              f"{g['cpu']['p99']:<8.1f} {g['wall']['p50']:>7.1f} / {g['wall']['p99']:<7.1f}")
    print(f"speed-up (cpu p50, before -> after at 0.1 m): integrate x{result['speedup_cpu_p50']['integrate']}, "
          f"grid x{result['speedup_cpu_p50']['grid_build']}; targets (p99 <= {TARGET_INTEGRATE_MS:g} / "
          f"{TARGET_GRID_MS:g} ms) {'met' if result['meets_targets_cpu_p99'] else 'not met'}")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
