"""Perception benchmark: per-frame integration time and grid build time at the default settings.

    .venv/bin/python benchmarks/bench_perception.py [--world height_constrained] [--frames 150]

Frames come from the simulated D435-like camera (simworld.cameras, default 212 x 120, noise on)
swept along the scenario's route; they are rendered first, then fed to `perception_host.Mapper`
with the default `PerceptionConfig` (20 m map, 0.1 m voxels, 0.5 m cells). Open3D is limited to one
thread (OMP_NUM_THREADS=1) so the figures are for one core. Both wall time and the process CPU
time are reported: the CPU time is what one free core would take, the wall time includes whatever
else the machine is doing. Prints a summary and writes benchmarks/results/perception.json.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from hcnav.map_tool import (DEFAULT_HEIGHT_M, DEFAULT_TILT_DEG, resolve_world,  # noqa: E402
                            world_model)
from perception_host.config import PerceptionConfig  # noqa: E402
from perception_host.mapper import Mapper  # noqa: E402
from simworld.cameras import DepthCamera, DepthCameraConfig, kinematic_sweep_poses  # noqa: E402
from simworld.worlds import load_scenario, terrain_profile  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results" / "perception.json"
FRAME_RATE_HZ = 30.0
GRID_RATE_HZ = 1.0


def percentiles(values_ms: list[float]) -> dict[str, float]:
    array = np.asarray(values_ms)
    return {"p50": round(float(np.percentile(array, 50)), 3),
            "p99": round(float(np.percentile(array, 99)), 3),
            "mean": round(float(array.mean()), 3), "max": round(float(array.max()), 3)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--world", default="height_constrained")
    parser.add_argument("--frames", type=int, default=150)
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args(argv)

    scenario = load_scenario(resolve_world(args.world))
    model, data = world_model(scenario)
    camera_config = DepthCameraConfig(noise=True)
    camera = DepthCamera(model, camera_config)
    poses = kinematic_sweep_poses(scenario.route_m, DEFAULT_HEIGHT_M, np.radians(DEFAULT_TILT_DEG),
                                  0.05, terrain_profile=terrain_profile(scenario))
    poses = [poses[i % len(poses)] for i in range(args.frames)]
    frames = [camera.render(data, pose) for pose in poses]
    config = PerceptionConfig(centre_xy_m=(4.0, 0.0), recentre_margin_m=0.0,
                              terrain_profile=tuple(tuple(p) for p in terrain_profile(scenario)))
    mapper = Mapper(config)

    integrate_wall_ms, integrate_cpu_ms, grid_wall_ms, grid_cpu_ms = [], [], [], []
    grid_every = int(FRAME_RATE_HZ / GRID_RATE_HZ)
    for i, frame in enumerate(frames):
        wall, cpu = time.perf_counter(), time.process_time()
        mapper.integrate(frame.depth_m, frame.fx_px, frame.fy_px, frame.cx_px, frame.cy_px,
                         frame.T_world_camera, stamp_s=i / FRAME_RATE_HZ)
        integrate_cpu_ms.append((time.process_time() - cpu) * 1e3)
        integrate_wall_ms.append((time.perf_counter() - wall) * 1e3)
        if (i + 1) % grid_every == 0 or i + 1 == len(frames):
            wall, cpu = time.perf_counter(), time.process_time()
            grid = mapper.grid()
            grid_cpu_ms.append((time.process_time() - cpu) * 1e3)
            grid_wall_ms.append((time.perf_counter() - wall) * 1e3)
    stages = mapper.timing()

    cpu = percentiles(integrate_cpu_ms)
    grid_cpu = percentiles(grid_cpu_ms)
    busy_ms_per_s = GRID_RATE_HZ * grid_cpu["mean"]
    sustained_hz = (1000.0 - busy_ms_per_s) / cpu["mean"]
    result = {
        "world": scenario.name,
        "frames": len(frames),
        "image_px": [camera_config.width_px, camera_config.height_px],
        "camera_noise": True,
        "map": {"extent_m": config.extent_m, "voxel_m": config.voxel_size_m,
                "cell_m": config.cell_size_m, "cells": list(grid.shape)},
        "integrate_ms": {"cpu": cpu, "wall": percentiles(integrate_wall_ms)},
        "stage_p50_wall_ms": {"depth_to_cloud": round(stages.cloud_p50_ms, 3),
                              "voxel_update": round(stages.voxel_p50_ms, 3)},
        "grid_build_ms": {"cpu": grid_cpu, "wall": percentiles(grid_wall_ms)},
        "sustained_frame_rate_hz_one_core": round(sustained_hz, 1),
        "keeps_up_with_30_hz": bool(sustained_hz >= FRAME_RATE_HZ),
        "omp_num_threads": os.environ.get("OMP_NUM_THREADS"),
        "python": platform.python_version(),
        "machine": platform.machine(),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"perception on {scenario.name}: {len(frames)} frames of "
          f"{camera_config.width_px}x{camera_config.height_px}, map {config.extent_m:g} m")
    print(f"  integrate per frame  cpu p50 {cpu['p50']:.1f} ms  p99 {cpu['p99']:.1f} ms   "
          f"wall p50 {result['integrate_ms']['wall']['p50']:.1f} ms  "
          f"p99 {result['integrate_ms']['wall']['p99']:.1f} ms")
    print(f"  stages (wall p50)    depth->cloud {stages.cloud_p50_ms:.1f} ms, "
          f"voxel update {stages.voxel_p50_ms:.1f} ms")
    print(f"  grid build           cpu p50 {grid_cpu['p50']:.1f} ms  p99 {grid_cpu['p99']:.1f} ms")
    print(f"  one core sustains about {sustained_hz:.0f} frames/s with the grid at 1 Hz "
          f"({'keeps' if sustained_hz >= FRAME_RATE_HZ else 'does not keep'} up with 30 Hz)")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
