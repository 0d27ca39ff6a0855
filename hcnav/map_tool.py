"""``hcnav map WORLD [--path x,y x,y ...] [--out DIR] [--noise]``: map a world with the simulated sensors.

Builds the world-only MuJoCo model of the scenario, moves the simulated depth camera kinematically
along the path (default: the scenario's mapping route), feeds every frame to the perception core
(`perception_host.mapper.Mapper`) and writes the resulting 2.5D grid as JSON
(`docs/grid_format.md`) and as a PNG (gray-scale admissible height, black obstacles, light blue
unexplored, the path in red).

The sweep camera sits `--height` above the local ground (default 0.95 m: the sensor of a robot
walking crouched at q_z = 0.7 m, 0.25 m below its head top; the robot passes arches this way, and
only a camera below an arch's underside sees it) and is pitched down by `--tilt-deg`.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from hcnav.cli import fail
from messages.grid import GridMapData
from perception_host.config import PerceptionConfig
from perception_host.grid_json import grid_to_json_dict
from perception_host.mapper import Mapper
from simworld.cameras import DepthCamera, DepthCameraConfig, kinematic_sweep_poses
from simworld.worlds import Scenario, load_scenario, terrain_profile, world_model

SCENARIO_DIR = Path(__file__).resolve().parents[1] / "scenarios"
DEFAULT_HEIGHT_M = 0.95
DEFAULT_TILT_DEG = 15.0
DEFAULT_SPACING_M = 0.1


@dataclasses.dataclass(frozen=True)
class SweepResult:
    grid: GridMapData
    mapper: Mapper
    poses: tuple[np.ndarray, ...]
    path_xy_m: tuple[tuple[float, float], ...]
    wall_s: float


def resolve_world(world: str) -> Path:
    """A scenario file path, or the name of a file in scenarios/ (with or without .toml)."""
    path = Path(world)
    if path.is_file():
        return path
    for candidate in (SCENARIO_DIR / world, SCENARIO_DIR / f"{world}.toml"):
        if candidate.is_file():
            return candidate
    names = sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))
    raise FileNotFoundError(f"no scenario {world!r} (a file, or one of {names})")


def perception_config_for(scenario: Scenario, **overrides) -> PerceptionConfig:
    """Map centred on the scenario's map extent, large enough to hold it, fixed (no recentring),
    with the scenario's terrain profile for ground removal."""
    ext = scenario.map_extent
    span_m = max(ext.x_range_m[1] - ext.x_range_m[0], ext.y_range_m[1] - ext.y_range_m[0])
    cell = overrides.get("cell_size_m", PerceptionConfig.cell_size_m)
    extent_m = max(20.0, math.ceil((span_m + 2.0) / cell) * cell)
    values = dict(extent_m=extent_m, recentre_margin_m=0.0,
                  centre_xy_m=((ext.x_range_m[0] + ext.x_range_m[1]) / 2,
                               (ext.y_range_m[0] + ext.y_range_m[1]) / 2),
                  terrain_profile=tuple(tuple(p) for p in terrain_profile(scenario)))
    values.update(overrides)
    return PerceptionConfig(**values)


def sweep(scenario: Scenario, path_xy_m: Sequence[Sequence[float]] | None = None, *,
          config: PerceptionConfig | None = None, noise: bool = False,
          camera: DepthCameraConfig | None = None, height_m: float = DEFAULT_HEIGHT_M,
          tilt_deg: float = DEFAULT_TILT_DEG, spacing_m: float = DEFAULT_SPACING_M,
          frame_rate_hz: float = 30.0,
          progress: Callable[[int, int], None] | None = None) -> SweepResult:
    """Sweep the depth camera along the path and integrate every frame; return the grid."""
    path = tuple((float(x), float(y)) for x, y in (path_xy_m or scenario.route_m))
    config = perception_config_for(scenario) if config is None else config
    camera = DepthCameraConfig(noise=noise) if camera is None else camera
    model, data = world_model(scenario)
    depth_camera = DepthCamera(model, camera)
    poses = kinematic_sweep_poses(path, height_m, math.radians(tilt_deg), spacing_m,
                                  terrain_profile=terrain_profile(scenario))
    mapper = Mapper(config)
    start = time.perf_counter()
    for i, pose in enumerate(poses):
        frame = depth_camera.render(data, pose)
        mapper.integrate(frame.depth_m, frame.fx_px, frame.fy_px, frame.cx_px, frame.cy_px,
                         frame.T_world_camera, stamp_s=i / frame_rate_hz)
        if progress is not None:
            progress(i + 1, len(poses))
    grid = mapper.grid()
    return SweepResult(grid, mapper, tuple(poses), path, time.perf_counter() - start)


def write_png(grid: GridMapData, path: Path, path_xy_m=(), title: str = "",
              view_xy_m: tuple[tuple[float, float], tuple[float, float]] | None = None) -> None:
    """Gray-scale admissible height (white = free), black obstacles, light blue unexplored;
    `view_xy_m` = ((x_min, x_max), (y_min, y_max)) crops the picture (default: the whole grid)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h = grid.admissible_height_m
    shade = np.clip((np.where(np.isinf(h), 1.0, h) - 0.7) / (1.0 - 0.7), 0.0, 1.0)
    gray = 0.35 + 0.65 * shade  # 0.7 m -> dark gray, >= 1.0 m -> white
    rgb = np.repeat(gray[:, :, None], 3, axis=2)
    rgb[grid.cell_class == 3] = (0.0, 0.0, 0.0)
    rgb[grid.cell_class == 0] = (0.68, 0.85, 0.95)
    x0, y0 = grid.origin_xy_m
    rows, cols = grid.shape
    extent = (x0, x0 + cols * grid.resolution_m, y0, y0 + rows * grid.resolution_m)
    if view_xy_m is not None:
        aspect = (view_xy_m[1][1] - view_xy_m[1][0]) / max(view_xy_m[0][1] - view_xy_m[0][0], 1e-6)
    else:
        aspect = rows / max(cols, 1)
    fig, ax = plt.subplots(figsize=(10, 10 * aspect + 1.0), dpi=100)
    ax.imshow(rgb, origin="lower", extent=extent, interpolation="nearest")
    if len(path_xy_m):
        pts = np.asarray(path_xy_m, dtype=float)
        ax.plot(pts[:, 0], pts[:, 1], "-", color="red", linewidth=1.5, label="sweep path")
        ax.legend(loc="upper right", fontsize=8)
    if view_xy_m is not None:
        ax.set_xlim(*view_xy_m[0])
        ax.set_ylim(*view_xy_m[1])
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or "2.5D grid: black obstacle, gray height-constrained, blue unexplored")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _point(text: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected x,y in metres, got {text!r}") from exc
    if not (math.isfinite(x) and math.isfinite(y)):
        raise argparse.ArgumentTypeError(f"non-finite point {text!r}")
    return x, y


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="hcnav map", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("world", help="scenario file or name in scenarios/ (e.g. slopes)")
    parser.add_argument("--path", type=_point, nargs="+", default=None, metavar="X,Y",
                        help="sweep path (default: the scenario's route)")
    parser.add_argument("--out", type=Path, default=Path("maps"), help="output folder (default maps/)")
    parser.add_argument("--noise", action="store_true", help="depth camera noise on")
    parser.add_argument("--height", type=float, default=DEFAULT_HEIGHT_M,
                        help=f"camera height above ground, m (default {DEFAULT_HEIGHT_M})")
    parser.add_argument("--tilt-deg", type=float, default=DEFAULT_TILT_DEG,
                        help=f"camera pitch down, degrees (default {DEFAULT_TILT_DEG})")
    parser.add_argument("--spacing", type=float, default=DEFAULT_SPACING_M,
                        help=f"distance between frames, m (default {DEFAULT_SPACING_M})")
    args = parser.parse_args(argv)
    try:
        scenario = load_scenario(resolve_world(args.world))
    except (FileNotFoundError, ValueError) as exc:
        return fail("map", exc, 2)
    if args.path is not None and len(args.path) < 2:
        return fail("map", "--path needs at least two points", 2)

    def progress(done: int, total: int) -> None:
        if done == total or done % 25 == 0:
            print(f"  frame {done}/{total}", flush=True)

    print(f"mapping {scenario.name}: height {args.height} m, tilt {args.tilt_deg} deg, "
          f"noise {'on' if args.noise else 'off'}", flush=True)
    try:
        result = sweep(scenario, args.path, noise=args.noise, height_m=args.height,
                       tilt_deg=args.tilt_deg, spacing_m=args.spacing, progress=progress)
    except ValueError as exc:
        return fail("map", exc, 2)
    timing = result.mapper.timing()
    args.out.mkdir(parents=True, exist_ok=True)
    stem = args.out / f"{scenario.name}_grid"
    meta = {"world": scenario.name, "path_xy_m": [list(p) for p in result.path_xy_m],
            "frames": len(result.poses), "noise": args.noise, "camera_height_m": args.height,
            "tilt_deg": args.tilt_deg, "integrate_p50_ms": round(timing.integrate_p50_ms, 2)}
    stem.with_suffix(".json").write_text(json.dumps(grid_to_json_dict(result.grid, meta)))
    ext = scenario.map_extent
    write_png(result.grid, stem.with_suffix(".png"), result.path_xy_m,
              title=f"{scenario.name}: black obstacle, gray height-constrained, blue unexplored",
              view_xy_m=(ext.x_range_m, ext.y_range_m))
    counts = np.bincount(result.grid.cell_class.ravel(), minlength=4)
    print(f"{len(result.poses)} frames in {result.wall_s:.1f} s (integration p50 "
          f"{timing.integrate_p50_ms:.1f} ms); cells unexplored {counts[0]}, free {counts[1]}, "
          f"height-constrained {counts[2]}, obstacle {counts[3]}")
    print(f"wrote {stem.with_suffix('.json')} and {stem.with_suffix('.png')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
