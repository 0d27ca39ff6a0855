"""``hcnav view``: watch a running robot in Foxglove, or draw a recording.

Why Foxglove (``foxglove-sdk``) and not Rerun: the SDK is one small wheel whose WebSocket server the
Foxglove app (desktop or browser) connects to; the same app opens the MCAP files ``hcnav record``
writes as they are (JSON channels with JSON Schemas); and its well-known schemas (Grid,
SceneUpdate, FrameTransform, RawImage) express a 2.5D map, paths and poses directly. Rerun would
bring a second data model and a native viewer binary onto every operator machine.

    hcnav view [--port-base N] [--port WS_PORT]     live: subscribe to hcnav/{robot}/** and serve
                                                    the scene of ``hcnav.foxglove_scene`` on
                                                    ws://127.0.0.1:WS_PORT (default 8765)
    hcnav view --snapshot FILE.mcap --png OUT.png   draw a recording (at --at S, default its end)
    hcnav view --snapshot FILE.mcap --scene OUT.mcap
                                                    write the Foxglove scene channels of a
                                                    recording to MCAP, for Foxglove's 3D panel
    hcnav view --layout OUT.json                    write a Foxglove layout for these channels

What is shown is what the wire carries: the 2.5D grid, and the voxel map as the perception host
sends it on map/voxels (occupied, non-ground voxels nearest the camera, capped).
"""

from __future__ import annotations

import argparse
import queue
import signal
import sys
import threading
import time
from pathlib import Path

from hcnav.cli import fail
import messages as m


def serve_live(robot: str, port_base: int | None, config: str | None, ws_host: str, ws_port: int,
               duration_s: float | None) -> int:
    """Subscribe to the robot and feed the Foxglove scene to a WebSocket server until stopped."""
    import foxglove
    import zenoh

    from hcnav.foxglove_scene import FoxgloveScene
    from hcnav.operator_tools import operator_session, wait_for_peers
    from hcnav.record import KeyResolver

    inbox: queue.Queue[tuple[str, bytes]] = queue.Queue(maxsize=2000)
    dropped = [0]
    stop = threading.Event()

    def on_sample(sample: zenoh.Sample) -> None:
        try:
            inbox.put_nowait((str(sample.key_expr), sample.payload.to_bytes()))
        except queue.Full:
            dropped[0] += 1

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    server = foxglove.start_server(name=f"hcnav {robot}", host=ws_host, port=ws_port)
    scene = FoxgloveScene(robot=robot)
    resolve = KeyResolver(robot)
    session = operator_session(port_base, config)
    shown = malformed = 0
    try:
        sub = session.declare_subscriber(f"hcnav/{robot}/**", on_sample)
        peers = wait_for_peers(session)
        print(f"hcnav view: {peers} peer(s); in Foxglove open a Foxglove WebSocket connection to "
              f"ws://{ws_host}:{server.port}", flush=True)
        deadline = None if duration_s is None else time.monotonic() + duration_s
        while not stop.is_set() and (deadline is None or time.monotonic() < deadline):
            try:
                key, data = inbox.get(timeout=0.1)
            except queue.Empty:
                continue
            name = resolve(key)
            if name is None:
                continue
            try:
                env = m.decode(data, m.topic(name).message)
            except m.DecodeError:
                malformed += 1
                continue
            scene.on_message(name, key, env)
            shown += 1
        sub.undeclare()
    finally:
        session.close()
        server.stop()
    print(f"hcnav view: showed {shown} messages ({malformed} malformed, {dropped[0]} dropped as backlog)")
    return 0


def export_scene(recording: str | Path, out: str | Path) -> int:
    """Write the Foxglove scene of a recording to ``out`` (MCAP); returns the messages converted."""
    import foxglove

    from hcnav.foxglove_scene import FoxgloveScene
    from hcnav.replay import read_recording, recording_info

    context = foxglove.Context()
    writer = foxglove.open_mcap(str(out), allow_overwrite=True, context=context)
    scene = FoxgloveScene(context, robot=recording_info(recording).get("robot", "cassie"))
    count = 0
    try:
        for t_s, name, key, data in read_recording(recording):
            try:
                env = m.decode(data, m.topic(name).message)
            except m.DecodeError:
                continue
            scene.on_message(name, key, env, log_time_ns=int(round(t_s * 1e9)))
            count += 1
    finally:
        writer.close()
    return count


def live_main(argv: list[str]) -> int:
    """``hcnav view [--port-base N] [--port WS_PORT] | --snapshot FILE.mcap (--png OUT | --scene OUT)``."""
    p = argparse.ArgumentParser(prog="hcnav view", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--robot-id", default="cassie")
    p.add_argument("--port-base", type=int, default=None, help="loopback layout starting at this port")
    p.add_argument("--config", default=None, help="operator Zenoh config (JSON5)")
    p.add_argument("--host", default="127.0.0.1", help="WebSocket listen address (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8765, help="WebSocket port (default 8765; 0 = any free)")
    p.add_argument("--duration", type=float, default=None, help="stop after S seconds (default: Ctrl-C)")
    p.add_argument("--snapshot", default=None, metavar="FILE.mcap", help="draw a recording instead")
    p.add_argument("--png", default=None, help="with --snapshot: write a PNG of the scene")
    p.add_argument("--scene", default=None, help="with --snapshot: write Foxglove scene channels to MCAP")
    p.add_argument("--layout", default=None, help="write a Foxglove layout (JSON) for the view and exit")
    p.add_argument("--at", type=float, default=None, help="with --png: seconds after the first message to draw (default: the end)")
    args = p.parse_args(argv)
    if args.layout is not None:
        from hcnav.foxglove_layout import layout_json

        Path(args.layout).write_text(layout_json())
        print(f"wrote {args.layout}: in Foxglove, Layouts > Import from file")
        return 0
    if args.snapshot is None:
        if args.png or args.scene or args.at is not None:
            p.error("--png, --scene and --at need --snapshot FILE.mcap")
        if not 0 <= args.port < 65536:
            p.error(f"--port must be in [0, 65535], got {args.port}")
        return serve_live(args.robot_id, args.port_base, args.config, args.host, args.port, args.duration)
    if not (args.png or args.scene):
        p.error("--snapshot needs --png OUT.png and/or --scene OUT.mcap")
    from hcnav.replay import RecordingError

    try:
        if args.png:
            from hcnav.view_snapshot import render_snapshot

            at = render_snapshot(args.snapshot, args.png, at_s=args.at)
            print(f"wrote {args.png} (scene {at:.2f} s after the first recorded message)")
        if args.scene:
            count = export_scene(args.snapshot, args.scene)
            print(f"wrote {args.scene} ({count} messages converted)")
    except (RecordingError, OSError, ValueError) as exc:
        return fail("view", exc, 2)
    return 0


if __name__ == "__main__":
    sys.exit(live_main(sys.argv[1:]))
