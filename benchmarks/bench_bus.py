"""Wire and bus benchmark: codec time per message type, Zenoh loopback latency.

    .venv/bin/python benchmarks/bench_bus.py [--seconds S] [--out benchmarks/results/bus.json]

Codec: median and p99 encode/decode time per message (depth frame at 212 x 120, about 100 KB).
Latency: publish-to-receive on loopback between two processes for a WalkCommand at 10 Hz and a
depth frame at 30 Hz, from the send time each sample carries.
"""

from __future__ import annotations

import argparse
import json
import random
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import messages as m
from runtime.config import loopback_config
from runtime.probe import ProbePublisher, ProbeRecorder
from runtime.spawn import spawn_node, stop_process
from messages.samples import sample_messages


def codec_times(repeats: int) -> dict:
    out = {}
    for schema, msg in sample_messages(depth_shape=(120, 212)).items():
        enc, dec = [], []
        data = m.encode(msg, stamp_s=1.0, seq=0, source="bench")
        for i in range(repeats):
            t0 = time.perf_counter()
            data = m.encode(msg, stamp_s=1.0, seq=i, source="bench")
            t1 = time.perf_counter()
            m.decode(data, type(msg))
            t2 = time.perf_counter()
            enc.append(t1 - t0)
            dec.append(t2 - t1)
        out[schema] = {"bytes": len(data),
                       "encode_us_p50": float(np.median(enc) * 1e6), "encode_us_p99": float(np.percentile(enc, 99) * 1e6),
                       "decode_us_p50": float(np.median(dec) * 1e6), "decode_us_p99": float(np.percentile(dec, 99) * 1e6)}
    return out


def loopback_latency(seconds: float, port_base: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "rec.json"
        rec = spawn_node(ProbeRecorder("perception_host", ["control/cmd", "sensors/depth"], str(out)),
                         loopback_config("perception_host", port_base))
        pub = spawn_node(ProbePublisher("robot_host", {"control/cmd": 10.0, "sensors/depth": 30.0}),
                         loopback_config("robot_host", port_base))
        time.sleep(seconds + 1.5)
        stop_process(pub)
        stop_process(rec)
        report = json.loads(out.read_text())
    result = {}
    for name in ("control/cmd", "sensors/depth"):
        lat = np.array(report["latency_s"].get(name, [])[5:]) * 1e3  # skip discovery
        result[name] = {"samples": int(lat.size),
                        "latency_ms_p50": float(np.median(lat)) if lat.size else None,
                        "latency_ms_p99": float(np.percentile(lat, 99)) if lat.size else None}
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=10.0, help="latency measurement time")
    parser.add_argument("--repeats", type=int, default=2000, help="codec repetitions per message")
    parser.add_argument("--out", default="benchmarks/results/bus.json")
    args = parser.parse_args(argv)
    print("codec ...", flush=True)
    codec = codec_times(args.repeats)
    for schema, row in codec.items():
        print(f"  {schema:20} {row['bytes']:7d} B  encode p50 {row['encode_us_p50']:7.1f} us  "
              f"decode p50 {row['decode_us_p50']:7.1f} us")
    print(f"zenoh loopback latency over {args.seconds:.0f} s ...", flush=True)
    latency = loopback_latency(args.seconds, random.Random(0).randrange(30000, 50000))
    for name, row in latency.items():
        print(f"  {name:16} p50 {row['latency_ms_p50']:.3f} ms  p99 {row['latency_ms_p99']:.3f} ms "
              f"({row['samples']} samples)")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps({"codec": codec, "zenoh_loopback": latency,
                                          "date": time.strftime("%Y-%m-%d %H:%M:%S")}, indent=2))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
