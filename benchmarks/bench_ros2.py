"""ROS 2 gateway benchmark: mapping + CDR time per hcnav message, and export speed.

    .venv/bin/python benchmarks/bench_ros2.py [--repeats N] [--out benchmarks/results/ros2.json]

Per hcnav topic the gateway maps: median and p99 time to map one message to its ROS 2 messages and
serialize them to CDR (what the gateway does per received sample), and the CDR bytes out; the
depth frame at the simulated camera's 212 x 120, the grid at 80 x 80 cells (40 m x 40 m), a local
plan of 31 nodes. Export: messages per second of ``hcnav.export_ros2.export`` on an in-process
recording of the same messages.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import messages as m
from messages.samples import sample_messages
from ros2_gateway import cdr
from ros2_gateway.mapping import to_ros

TOPIC_OF = {"hcnav.Odometry": "state/odom", "hcnav.DepthFrame": "sensors/depth", "hcnav.MapGrid": "map/grid",
            "hcnav.GlobalPath": "nav/global_path", "hcnav.LocalPlan": "nav/local_plan",
            "hcnav.WalkCommand": "control/cmd", "hcnav.Clock": "clock"}


def bench_messages() -> dict[str, object]:
    samples = sample_messages(depth_shape=(120, 212))
    rng = np.random.default_rng(3)
    classes = rng.integers(0, 4, size=(80, 80)).astype(np.uint8)
    heights = np.where(classes == 1, np.inf, rng.uniform(0.3, 1.2, size=(80, 80))).astype(np.float32)
    samples["hcnav.MapGrid"] = m.MapGrid(origin_xy_m=np.array([-20.0, -20.0]), resolution_m=0.5,
                                         admissible_height_m=heights, cell_class=classes, depth_stamp_s=1.0)
    n = 31
    states = np.zeros((n, 8))
    states[:, 0], states[:, 2] = np.linspace(0, 3, n), 0.9
    samples["hcnav.LocalPlan"] = m.LocalPlan(m.PlanStatus.OK, np.linspace(0, 3, n), states, np.zeros((n, 4)),
                                             np.zeros((6, 2)), states[-1], 1.0, 0.1, "ipopt")
    return {TOPIC_OF[k]: v for k, v in samples.items() if k in TOPIC_OF}


def map_times(repeats: int) -> dict:
    out = {}
    for topic, msg in bench_messages().items():
        times, size = [], 0
        for i in range(repeats):
            t0 = time.perf_counter()
            payloads = [cdr.serialize(t, v) for _, t, v in to_ros(topic, msg, 1_765_000_000.0 + i)]
            times.append(time.perf_counter() - t0)
            size = sum(len(p) for p in payloads)
        times.sort()
        out[topic] = {"map_cdr_p50_us": round(statistics.median(times) * 1e6, 1),
                      "map_cdr_p99_us": round(times[int(0.99 * (len(times) - 1))] * 1e6, 1), "cdr_bytes": size}
    return out


def export_rate(count: int) -> dict:
    from hcnav.export_ros2 import export
    from hcnav.record import McapRecorder

    msgs = bench_messages()
    with tempfile.TemporaryDirectory() as tmp:
        src, dst = Path(tmp) / "in.mcap", Path(tmp) / "out.mcap"
        with McapRecorder(src, json_max_hz={}) as rec:
            for i in range(count):
                topic = list(msgs)[i % len(msgs)]
                rec.on_message(topic, m.encode(msgs[topic], stamp_s=1.0 + i * 1e-3, seq=i, source="bench"))
        t0 = time.perf_counter()
        summary = export(src, dst)
        dt = time.perf_counter() - t0
    return {"recorded": summary.read, "ros2_written": sum(summary.written.values()), "seconds": round(dt, 3),
            "recorded_per_s": round(summary.read / dt)}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=300)
    p.add_argument("--export-count", type=int, default=2100)
    p.add_argument("--out", default=str(Path(__file__).parent / "results" / "ros2.json"))
    args = p.parse_args(argv)
    result = {"map_and_cdr": map_times(args.repeats), "export": export_rate(args.export_count),
              "note": "shared 2-core machine; medians"}
    for topic, r in result["map_and_cdr"].items():
        print(f"{topic:<16} p50 {r['map_cdr_p50_us']:8.1f} us  p99 {r['map_cdr_p99_us']:8.1f} us  "
              f"{r['cdr_bytes']:7d} B CDR")
    e = result["export"]
    print(f"export: {e['recorded']} recorded -> {e['ros2_written']} ROS 2 messages in {e['seconds']} s "
          f"({e['recorded_per_s']} recorded messages/s)")
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
