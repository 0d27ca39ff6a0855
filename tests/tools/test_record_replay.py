"""MCAP recording and replay: in-process record, read back, JSON Schema validation, exact replay."""

import dataclasses
import hashlib
import json
from pathlib import Path

import jsonschema
import msgpack
import numpy as np
import pytest
from mcap.reader import make_reader

import messages as m
from runtime.inproc import InProcessRuntime
from hcnav.mcap_schema import json_schema, message_json
from hcnav.record import McapRecorder
from hcnav.replay import RecordingError, read_recording, read_steps, recording_info, replay_into, replay_topics
from messages.samples import sample_messages
from scene_nodes import Follower, Mapper, MovingRobot, Sampler

INPUTS = ["state/odom", "state/robot", "sensors/depth", "map/grid"]


def _commands(runtime):
    return [(e.t_s, e.seq, e.digest) for e in runtime.log if e.topic == "control/cmd"]


@pytest.fixture(scope="module")
def live_run(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "run.mcap"
    runtime = InProcessRuntime([MovingRobot(), Mapper(), Follower()])
    with McapRecorder(path, json_max_hz={}) as recorder:
        recorder.attach(runtime)
        runtime.run(3.0)
    runtime.close()
    return path, runtime, recorder


def test_every_topic_is_recorded_with_decodable_msgpack_and_schema_valid_json(live_run):
    path, runtime, _ = live_run
    raw: dict[str, list[bytes]] = {}
    shown: dict[str, list[dict]] = {}
    steps: dict[str, list[list]] = {}
    validators: dict[int, jsonschema.Draft202012Validator] = {}
    with open(path, "rb") as stream:
        for schema, channel, message in make_reader(stream).iter_messages():
            name = channel.metadata["hcnav_topic"]
            if channel.topic.startswith("inproc_step/"):
                steps.setdefault(name, []).append(msgpack.unpackb(message.data))
            elif channel.message_encoding == "msgpack":
                assert channel.topic == "msgpack/" + channel.metadata["key"]
                m.decode(message.data, m.topic(name).message)  # raises if not decodable
                raw.setdefault(name, []).append(message.data)
            else:
                assert channel.message_encoding == "json" and schema.encoding == "jsonschema"
                doc = json.loads(message.data)
                if schema.id not in validators:
                    validators[schema.id] = jsonschema.Draft202012Validator(json.loads(schema.data))
                validators[schema.id].validate(doc)
                shown.setdefault(name, []).append(doc)
    published = {e.topic for e in runtime.log}
    assert published >= {*INPUTS, "control/cmd", "events", "health"}
    assert set(raw) == published and set(shown) == published
    for name in published:  # every message, byte for byte, in publish order
        digests = [e.digest for e in runtime.log if e.topic == name]
        assert [hashlib.sha1(d).hexdigest() for d in raw[name]] == digests, name
        assert len(shown[name]) == len(digests)
        assert [step[0] for step in steps[name]] == [e.t_s for e in runtime.log if e.topic == name]
    assert all(len(step) == 5 for rows in steps.values() for step in rows)
    assert recording_info(path, "hcnav.inproc") == {"robot_host": "0", "perception_host": "1",
                                                    "planning_host": "2"}
    grid = shown["map/grid"][0]
    assert grid["admissible_height_m"][0][0] is None  # +inf: nothing overhead
    assert grid["admissible_height_m"][2][3] == pytest.approx(1.2)
    assert grid["header"]["source"] == "perception_host"
    health_keys = {d["header"]["source"] for d in shown["health"]}
    assert health_keys == {"robot_host", "perception_host", "planning_host"}


def test_read_recording_yields_wire_bytes_in_time_order_with_their_keys(live_run):
    path, runtime, recorder = live_run
    rows = list(read_recording(path))
    assert len(rows) == len(runtime.log)
    times = [t for t, *_ in rows]
    assert times == sorted(times)
    assert {key for _, _, key, _ in rows} == set(recorder.counts)
    assert "hcnav/cassie/health/perception_host" in recorder.counts
    odom = list(read_recording(path, ["state/odom"]))
    assert {name for _, name, _, _ in odom} == {"state/odom"}
    assert len(odom) == sum(e.topic == "state/odom" for e in runtime.log)
    assert recording_info(path) == {"robot": "cassie", "log_time": "stamp", "json_max_hz": "{}"}


def test_replaying_the_inputs_into_the_planner_reproduces_its_commands(live_run):
    path, live, _ = live_run
    replay = InProcessRuntime([Follower()])
    injected = replay_into(replay, path, topics=INPUTS)
    replay.close()
    assert injected == sum(e.topic in INPUTS for e in live.log)
    assert len(_commands(live)) == injected > 100
    assert _commands(replay) == _commands(live)


def _tie_run(tmp_path, name, attach):
    path = tmp_path / name
    live = InProcessRuntime([MovingRobot(), Mapper(), Sampler()])
    with McapRecorder(path, json_max_hz={}) as recorder:
        if attach:
            recorder.attach(live)
        else:
            live.taps.append(recorder.on_message)
        live.run(3.0)
    return path, live


def test_replay_delivers_a_message_that_shares_a_ticks_time_where_it_was_live(tmp_path):
    """At equal times the grid goes first (the slower task; at 0 s the earlier host). With the
    recorded steps replay reproduces that; without them the tick runs first and commands differ."""
    path, live = _tie_run(tmp_path, "steps.mcap", attach=True)
    ticks = {e.t_s for e in live.log if e.topic == "control/cmd"}
    grids = [e.t_s for e in live.log if e.topic == "map/grid"]
    assert ticks & set(grids) >= {0.0, 0.5}  # exact ties (float sums of 0.1 miss 1.0, 1.5, ...)
    replay = InProcessRuntime([Sampler()])
    assert replay_into(replay, path, topics=["map/grid"]) == len(grids)
    replay.run(3.0)
    assert len(_commands(live)) == 30 and _commands(replay) == _commands(live)
    steps = read_steps(path, ["map/grid"])
    assert [s.clock_s for s in steps] == grids and all(s.step.host_rank == 1 for s in steps)

    plain, live_plain = _tie_run(tmp_path, "plain.mcap", attach=False)
    assert read_steps(plain) is None and _commands(live_plain) == _commands(live)
    replay = InProcessRuntime([Sampler()])
    replay_into(replay, plain, topics=["map/grid"])
    replay.run(3.0)
    differ = {t for (t, *a), (_, *b) in zip(_commands(replay), _commands(live)) if a != b}
    assert differ and differ <= set(grids)


def test_replay_into_a_later_start_shifts_times_but_keeps_spacing(live_run):
    path, live, _ = live_run
    replay = InProcessRuntime([Follower()], start_s=100.0)
    replay_into(replay, path, topics=["state/odom"], start_s=100.0)
    live_t = [e.t_s for e in live.log if e.topic == "state/odom"]
    replay_t = [e.t_s for e in replay.log if e.topic == "control/cmd"]
    assert len(replay_t) == len(live_t)
    assert np.allclose(np.array(replay_t) - 100.0, np.array(live_t) - live_t[0], atol=1e-6)


def test_depth_json_copies_are_rate_limited_but_every_frame_is_kept(tmp_path):
    path = tmp_path / "depth.mcap"
    runtime = InProcessRuntime([MovingRobot()], health_rate_hz=None)
    with McapRecorder(path, topics=["sensors/depth"], json_max_hz={"sensors/depth": 2.0}) as rec:
        runtime.taps.append(rec.on_message)
        runtime.run(2.0)
    stamps = {"json": [], "msgpack": []}
    with open(path, "rb") as stream:
        for _, channel, message in make_reader(stream).iter_messages():
            stamps[channel.message_encoding].append(message.log_time * 1e-9)
    assert len(stamps["msgpack"]) == sum(e.topic == "sensors/depth" for e in runtime.log) >= 20
    assert len(stamps["json"]) == 4  # 10 Hz frames, JSON at most every 0.5 s over [0, 2) s
    assert np.diff(stamps["json"]) == pytest.approx([0.5] * 3, abs=1e-6)


def test_malformed_bytes_are_kept_raw_and_counted_without_a_json_copy(tmp_path):
    path = tmp_path / "bad.mcap"
    good = m.encode(m.WalkCommand(0.1, 0.0, 0.9, 0.0), stamp_s=1.0, seq=0, source="operator")
    with McapRecorder(path) as rec:
        rec.on_message("control/cmd", good)
        rec.on_message("control/cmd", b"\xff\x00junk")
    assert rec.malformed == 1
    assert [d for *_, d in read_recording(path)] == [good, b"\xff\x00junk"]
    with open(path, "rb") as stream:
        encodings = [c.message_encoding for _, c, _ in make_reader(stream).iter_messages()]
    assert encodings.count("json") == 1


def test_every_sample_message_validates_and_schemas_reject_bad_values():
    for cls in m.TOPICS.values():
        schema = json_schema(cls.message)
        jsonschema.Draft202012Validator.check_schema(schema)
    samples = sample_messages()
    for name, msg in samples.items():
        env = m.decode(m.encode(msg, stamp_s=2.0, seq=1, source="robot_host"))
        jsonschema.validate(json.loads(json.dumps(message_json(env), allow_nan=False)),
                            json_schema(type(msg)))
    env = m.decode(m.encode(samples["hcnav.MapGrid"], stamp_s=2.0, seq=1, source="x"))
    doc = message_json(env)
    schema = json_schema(m.MapGrid)
    for bad in ({"cell_class": [[1, 2], [3, 7]]}, {"origin_xy_m": [1.0]}, {"extra": 1},
                {"resolution_m": None}, {"header": {**doc["header"], "schema": "hcnav.Goal"}}):
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate({**doc, **bad}, schema)


def test_replay_leaves_walking_commands_out_unless_named():
    assert "control/cmd" not in replay_topics(None)
    assert set(replay_topics(None)) == set(m.TOPICS) - {"control/cmd"}
    assert replay_topics("control/cmd, state/odom") == ["control/cmd", "state/odom"]
    with pytest.raises(ValueError, match="nav/nowhere"):
        replay_topics("nav/nowhere")


def test_bad_arguments_and_files_are_refused(tmp_path):
    with pytest.raises(ValueError, match="log_time"):
        McapRecorder(tmp_path / "a.mcap", log_time="whenever")
    with pytest.raises(KeyError, match="nav/nowhere"):
        McapRecorder(tmp_path / "b.mcap", topics=["nav/nowhere"])
    with pytest.raises(ValueError, match="json_max_hz"):
        McapRecorder(tmp_path / "c.mcap", json_max_hz={"sensors/depth": 0.0})
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    with pytest.raises(RecordingError, match="junk.mcap"):
        list(read_recording(junk))


@pytest.mark.serial
def test_zenoh_record_then_replay_round_trip_on_loopback(tmp_path, port_base):
    import subprocess
    import sys
    import time

    from runtime.config import loopback_config
    from runtime.probe import ProbePublisher, ProbeRecorder
    from runtime.spawn import spawn_node, stop_process

    path, arrivals_path = tmp_path / "bus.mcap", tmp_path / "arrivals.json"
    rates = {"state/odom": 30.0, "map/grid": 2.0}
    publisher = spawn_node(ProbePublisher("robot_host", rates), loopback_config("robot_host", port_base))
    try:
        rec = subprocess.run([sys.executable, "-m", "hcnav.record", "--port-base", str(port_base),
                              "--duration", "3", "--out", str(path), "--topics", "state/odom,map/grid"],
                             capture_output=True, text=True, timeout=60)
    finally:
        assert stop_process(publisher) == 0
    assert rec.returncode == 0, rec.stderr
    recorded = list(read_recording(path))
    odom_t = [t for t, name, _, _ in recorded if name == "state/odom"]
    assert len(odom_t) >= 45, rec.stdout  # >= 1.5 s of 30 Hz odometry reached the recorder
    assert {name for _, name, _, _ in recorded} == set(rates)
    assert recording_info(path)["log_time"] == "receive"

    listener = spawn_node(ProbeRecorder("perception_host", list(rates), str(arrivals_path)),
                          loopback_config("perception_host", port_base))
    try:
        time.sleep(1.5)
        rep = subprocess.run([sys.executable, "-m", "hcnav.replay", str(path), "--rate", "2",
                              "--port-base", str(port_base)], capture_output=True, text=True, timeout=60)
    finally:
        assert stop_process(listener) == 0
    assert rep.returncode == 0, rep.stderr
    arrivals = json.loads(arrivals_path.read_text())["arrivals"]
    got = arrivals["state/odom"]
    assert 0.9 * len(odom_t) <= len(got) <= len(odom_t)
    recorded_span_s = odom_t[-1] - odom_t[0]
    assert (got[-1] - got[0]) == pytest.approx(recorded_span_s / 2.0, rel=0.15)
    assert len(arrivals["map/grid"]) == sum(name == "map/grid" for _, name, _, _ in recorded)


# --- the real hosts: record a short run, replay the planning host's inputs into a fresh planner ---
SCENARIO = Path(__file__).resolve().parents[2] / "scenarios" / "test" / "overhang.toml"
PLANNING_INPUTS = ["map/grid", "nav/goal", "state/odom", "state/robot"]
PLANNING_OUTPUTS = ["control/cmd", "nav/global_path", "nav/local_plan", "nav/reactive_plan", "events", "health"]


def _planning_node(params):
    from planning_host.planning_node import PlanningHostParams, PlanningNode

    return PlanningNode(PlanningHostParams.from_dict(params["planning_host"]))


@pytest.fixture(scope="module")
def hosts_run(tmp_path_factory):
    """2.6 s of the overhang world with the robot, perception and planning hosts and the supervisor:
    the goal goes out at 0.5 s, the planner plans at 1 s and 2 s and commands at 10 Hz after 1 s."""
    from perception_host.perception_node import PerceptionHostParams, PerceptionNode
    from robot_host.robot_node import RobotHostParams, RobotSimNode, resolve_scenario

    from hcnav.run.runner import RunOptions, host_params
    from hcnav.run.supervisor import Supervisor

    scenario = resolve_scenario(str(SCENARIO))
    path = tmp_path_factory.mktemp("hosts") / "run.mcap"
    params = host_params(RunOptions(scenario=str(SCENARIO), out=path.parent, inproc=True), scenario)
    robot = params["robot_host"]
    live = InProcessRuntime([
        RobotSimNode(RobotHostParams.from_dict({**robot, "start_offset": tuple(robot["start_offset"])})),
        PerceptionNode(PerceptionHostParams.from_dict(params["perception_host"])),
        _planning_node(params),
        Supervisor(scenario.goal_xy_m, time_limit_s=60.0, send_goal_at_s=0.5)])
    with McapRecorder(path) as recorder:
        recorder.attach(live)
        live.run(2.6)
    live.close()
    return path, live, params


def _without_solve_time(name, data):
    """(topic, stamp, seq, wire bytes with solve_time_s zeroed): solve_time_s is wall-clock time."""
    env = m.decode(data, m.topic(name).message)
    body = env.body
    if hasattr(body, "solve_time_s"):
        body = dataclasses.replace(body, solve_time_s=0.0)
    head = env.header
    return name, head.stamp_s, head.seq, m.encode(body, stamp_s=head.stamp_s, seq=head.seq, source=head.source)


def test_a_recorded_run_of_the_real_hosts_has_every_topic_decodable(hosts_run):
    path, live, _ = hosts_run
    rows = list(read_recording(path))
    published = {e.topic for e in live.log}
    assert published >= {*PLANNING_INPUTS, *PLANNING_OUTPUTS, "sensors/depth"} - {"events"}
    assert len(rows) == len(live.log) and {name for _, name, _, _ in rows} == published
    for _, name, _, data in rows:
        m.decode(data, m.topic(name).message)  # raises if not decodable


def test_replaying_the_planning_inputs_into_a_fresh_planning_host_reproduces_its_outputs(hosts_run):
    path, live, params = hosts_run
    replay = InProcessRuntime([_planning_node(params)])
    assert replay.contexts["planning_host"].subscribed_topics == PLANNING_INPUTS
    replayed = []
    replay.taps.append(lambda name, data: replayed.append((name, data)))
    injected = replay_into(replay, path, topics=PLANNING_INPUTS)
    replay.run(2.6)
    replay.close()
    assert injected == sum(e.topic in PLANNING_INPUTS for e in live.log)
    # The commands, byte for byte, at the same simulated times and with the same sequence numbers.
    assert len(_commands(live)) >= 10 and _commands(replay) == _commands(live)
    # Everything the planner published: byte for byte but for solve_time_s.
    recorded = [(name, data) for _, name, _, data in read_recording(path, PLANNING_OUTPUTS)
                if m.decode(data).header.source == "planning_host"]
    assert {name for name, _ in recorded} >= {"control/cmd", "nav/global_path", "nav/local_plan",
                                              "nav/reactive_plan", "health"}
    assert [_without_solve_time(*r) for r in replayed] == [_without_solve_time(*r) for r in recorded]
    # The live run had a planner input at the very time of one of its ticks, before the tick:
    # the 1 Hz map and the 1 Hz global cycle at 1 s and 2 s.
    plan_times = {e.t_s for e in live.log if e.topic == "nav/local_plan"}
    map_steps = [s for s in read_steps(path, ["map/grid"]) if s.clock_s in plan_times]
    assert map_steps and all(s.step.host_rank < live.host_ranks["planning_host"] for s in map_steps)


@pytest.fixture(scope="module")
def delayed_hosts_run(tmp_path_factory):
    """The same 2.6 s with the compute budgets of ``hcnav run --inproc`` (latency-faithful mode)."""
    from perception_host.perception_node import PerceptionHostParams, PerceptionNode
    from robot_host.robot_node import RobotHostParams, RobotSimNode, resolve_scenario

    from hcnav.run.runner import RunOptions, compute_delay, host_params
    from hcnav.run.supervisor import Supervisor

    scenario = resolve_scenario(str(SCENARIO))
    path = tmp_path_factory.mktemp("delayed") / "run.mcap"
    opts = RunOptions(scenario=str(SCENARIO), out=path.parent, inproc=True)
    params = host_params(opts, scenario)
    robot = params["robot_host"]
    delay = compute_delay(opts)
    live = InProcessRuntime([
        RobotSimNode(RobotHostParams.from_dict({**robot, "start_offset": tuple(robot["start_offset"])})),
        PerceptionNode(PerceptionHostParams.from_dict(params["perception_host"])),
        _planning_node(params),
        Supervisor(scenario.goal_xy_m, time_limit_s=60.0, send_goal_at_s=0.5)], compute_delay=delay)
    with McapRecorder(path) as recorder:
        recorder.attach(live)
        recorder.add_metadata("hcnav.compute_delay", {"json": json.dumps(delay.describe())})
        live.run(2.6)
    live.close()
    return path, live, params, delay


def test_a_latency_faithful_run_replays_into_a_planner_with_the_same_budgets_byte_for_byte(delayed_hosts_run, caplog):
    path, live, params, delay = delayed_hosts_run
    commands = _commands(live)
    assert len(commands) >= 10
    # each reactive plan left its budget after its tick: on the 10 Hz grid, or late after the 1 Hz
    # global run that kept the host busy
    react, glob = delay.tasks[("planning_host", "reactive")], delay.tasks[("planning_host", "global")]
    plans = [e.t_s for e in live.log if e.topic == "nav/reactive_plan"]

    def on_grid(t, period):
        return abs(t / period - round(t / period)) < 1e-6

    assert plans and all(on_grid(t - react, 0.1) or on_grid(t - react - glob, 1.0) for t in plans), plans
    replay = InProcessRuntime([_planning_node(params)], compute_delay=delay)
    replay_into(replay, path, topics=PLANNING_INPUTS)
    replay.run(2.6)
    replay.close()
    assert _commands(replay) == commands and "compute delays" not in caplog.text
    plain = InProcessRuntime([_planning_node(params)])  # without the budgets it is another run
    replay_into(plain, path, topics=PLANNING_INPUTS)
    plain.run(2.6)
    plain.close()
    assert _commands(plain) != commands and "compute delays" in caplog.text
