"""Parameters: the tree of each host, set validated as at start-up, parameter files, the in-process
service, and `hcnav param` / `--params` against running daemons over loopback Zenoh."""

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

import messages as m
from hcnav.params_tool import HOST_PARAMS, dump_file_text, host_tree
from runtime.config import loopback_config
from runtime.params import ParamError, load_params_file, merge, parse_value, with_params_file

REPO = Path(__file__).resolve().parents[2]
PY = sys.executable


def test_each_host_tree_dumps_nested_sections_and_reads_dotted_keys():
    perception = host_tree("perception_host")
    values = perception.values(perception.defaults())
    assert values["mapper"]["voxel_size_m"] == 0.1 and values["mapper"]["terrain_profile"] == [[0.0, 0.0]]
    assert perception.get(perception.defaults(), "mapper.voxel_size_m") == 0.1
    robot = host_tree("robot_host")
    assert robot.get(robot.defaults(), "gate.watchdog_s") == 0.3
    assert robot.get(robot.defaults(), "depth_camera.width_px") == 212
    planning = host_tree("planning_host")
    assert "goal_tolerance_m" in planning.live and planning.get(planning.defaults(), "goal_tolerance_m") == 0.5
    for host in HOST_PARAMS:  # every declared live key is a parameter (checked when the tree is made)
        tree = host_tree(host)
        assert set(tree.live) <= set(tree.keys())


def test_set_is_validated_exactly_as_at_start_up_and_refusals_change_nothing():
    from planning_host.planning_node import PlanningHostParams

    tree = host_tree("planning_host")
    params = tree.defaults()
    with pytest.raises(ValueError) as at_start:
        PlanningHostParams.from_dict({"goal_tolerance_m": -1.0})
    with pytest.raises(ParamError) as at_set:
        tree.with_value(params, "goal_tolerance_m", -1.0)
    assert str(at_set.value) == str(at_start.value) == "planning_host params: goal_tolerance_m must be positive, got -1.0"
    with pytest.raises(ParamError, match="initial_velocity must be feedforward, measured or zero"):
        tree.with_value(params, "initial_velocity", "backwards")
    with pytest.raises(ParamError, match=r"r_robot_m needs a restart"):
        tree.with_value(params, "r_robot_m", 0.4)
    with pytest.raises(ParamError, match=r"unknown parameter 'goal_tolerance'; did you mean"):
        tree.with_value(params, "goal_tolerance", 1.0)
    with pytest.raises(ParamError, match="not a finite number"):
        tree.with_value(params, "goal_tolerance_m", float("nan"))
    assert tree.with_value(params, "goal_tolerance_m", 0.8).goal_tolerance_m == 0.8
    assert params.goal_tolerance_m == 0.5  # params are frozen: a set builds new ones


def test_values_from_the_command_line_are_strict_json():
    assert parse_value("0.8") == 0.8 and parse_value('"zero"') == "zero" and parse_value("[1, 2]") == [1, 2]
    with pytest.raises(ParamError, match=r"not JSON \(a string needs quotes"):
        parse_value("zero")
    for bad in ("NaN", "Infinity", "-Infinity", "[1, NaN]"):
        with pytest.raises(ParamError, match="not a number a parameter can take"):
            parse_value(bad)


@pytest.mark.parametrize("host", sorted(HOST_PARAMS))
def test_committed_parameter_files_are_what_params_dump_prints(host):
    path = REPO / "deploy" / "params" / f"{host}.json5"
    assert path.read_text() == dump_file_text(host), f"regenerate: hcnav params dump {host} > {path}"
    tree = host_tree(host)
    loaded = tree.build(load_params_file(path))  # the file loads, and gives every default
    assert tree.values(loaded) == tree.values(tree.defaults())
    text = path.read_text()
    for key in tree.live:
        assert f"(live)\n" in text and key.split(".")[-1] in text


def test_a_params_file_merges_over_the_config_and_its_errors_name_the_key(tmp_path):
    config = loopback_config("perception_host")
    good = tmp_path / "p.json5"
    good.write_text("{ voxel_max_count: 77, mapper: { voxel_size_m: 0.05 } }")
    merged = with_params_file(config, good)
    assert merged.params["voxel_max_count"] == 77 and merged.params["mapper"]["voxel_size_m"] == 0.05
    assert merge({"mapper": {"a": 1, "b": 2}}, {"mapper": {"b": 3}}) == {"mapper": {"a": 1, "b": 3}}
    bad = tmp_path / "nan.json5"
    bad.write_text("{ mapper: { voxel_size_m: NaN } }")
    with pytest.raises(ParamError, match=r"params.mapper.voxel_size_m: nan is not a finite number"):
        load_params_file(bad)
    listed = tmp_path / "list.json5"
    listed.write_text("[1, 2]")
    with pytest.raises(ParamError, match="a parameter file is one object"):
        load_params_file(listed)


def test_in_process_set_of_a_live_key_takes_effect_on_the_next_cycle():
    from perception_host.perception_node import PerceptionNode
    from robot_host.robot_node import RobotHostParams, RobotSimNode
    from runtime.inproc import InProcessRuntime

    rt = InProcessRuntime([RobotSimNode(RobotHostParams(scenario="height_constrained")), PerceptionNode()])
    voxels, events = [], []

    def tap(name, data):
        if name == "map/voxels":
            voxels.append(m.decode(data, m.MapVoxels).body)
        elif name == "events":
            events.append(m.decode(data, m.Event).body.detail)

    rt.taps.append(tap)
    rt.run(2.05)
    assert voxels[-1].index_xyz.shape[0] > 100  # the obstacles ahead, all sent (cap 8192)
    assert rt.param("perception_host", {"op": "get", "key": "mapper.voxel_size_m"})["value"] == 0.1
    refused = rt.param("perception_host", {"op": "set", "key": "voxel_max_count", "value": 0})
    assert not refused["ok"] and refused["error"].startswith("voxel_max_count must be an integer")
    assert rt.param("perception_host", {"op": "get", "key": "voxel_max_count"})["value"] == 8192
    restart = rt.param("perception_host", {"op": "set", "key": "mapper.voxel_size_m", "value": 0.2})
    assert not restart["ok"] and "mapper.voxel_size_m needs a restart" in restart["error"]
    done = rt.param("perception_host", {"op": "set", "key": "voxel_max_count", "value": 5})
    assert done == {"ok": True, "host": "perception_host", "key": "voxel_max_count", "value": 5, "previous": 8192}
    assert "parameter voxel_max_count set to 5 (was 8192)" in events
    rt.run(4.05)
    assert voxels[-1].index_xyz.shape[0] == 5 and voxels[-1].occupied_count > 5
    dump = rt.param("perception_host", {"op": "dump"})
    assert dump["values"]["voxel_max_count"] == 5 and dump["live"] == ["voxel_max_count"]
    assert not rt.param("nobody", {"op": "dump"})["ok"]
    assert not rt.param("robot_host", {"op": "frobnicate"})["ok"]


# --- against running daemons -----------------------------------------------------------------------
def _hcnav(*args: str, timeout: float = 40.0, env=None) -> subprocess.CompletedProcess:
    return subprocess.run([PY, "-m", "hcnav.cli", *args], capture_output=True, text=True, timeout=timeout,
                          cwd=REPO, env=env)


def _daemon(host: str, *args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run([PY, "-m", host, *args], capture_output=True, text=True, timeout=timeout, cwd=REPO)


@pytest.mark.serial
@pytest.mark.parametrize("content,named", [
    ("{ nope: 1 }", "unknown key 'nope'"),
    ("{ gate: { nope: 1 } }", "unknown key 'nope'"),
    ("{ depth_camera: { nope: 1 } }", "'nope'"),
    ("{ state_rate_hz: NaN }", "params.state_rate_hz: nan is not a finite number"),
    ("{ state_rate_hz: ", "not valid JSON5"),
])
def test_daemon_refuses_a_bad_params_file_naming_the_key(tmp_path, port_base, content, named):
    path = tmp_path / "bad.json5"
    path.write_text(content)
    done = _daemon("robot_host", "--params", str(path), "--listen", f"tcp/127.0.0.1:{port_base}", "--connect", "")
    assert done.returncode == 2, done.stderr
    assert "robot_host: configuration error:" in done.stderr and named in done.stderr
    missing = _daemon("robot_host", "--params", str(tmp_path / "absent.json5"))
    assert missing.returncode == 2 and "cannot read" in missing.stderr


@pytest.mark.serial
def test_param_verbs_against_a_running_daemon_loaded_from_a_params_file(tmp_path, port_base):
    """perception_host started with --params; get, dump, set (live, invalid, non-live), bad input."""
    params = tmp_path / "perception.json5"
    params.write_text("{ voxel_max_count: 77, mapper: { recentre_margin_m: 3.0 } }")
    listen, connect = f"tcp/127.0.0.1:{port_base + 1}", f"tcp/127.0.0.1:{port_base}"
    proc = subprocess.Popen([PY, "-m", "perception_host", "--params", str(params), "--listen", listen,
                             "--connect", connect], cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    base = str(port_base)
    try:
        deadline = time.monotonic() + 30.0
        got = None
        while time.monotonic() < deadline:
            got = _hcnav("param", "get", "perception_host", "voxel_max_count", "--port-base", base, "--timeout", "2")
            if got.returncode == 0:
                break
        assert got is not None and got.returncode == 0, got.stderr
        assert json.loads(got.stdout) == 77  # from the --params file
        dump = _hcnav("param", "dump", "perception_host", "--port-base", base)
        values = json.loads(dump.stdout)
        assert dump.returncode == 0 and values["mapper"]["recentre_margin_m"] == 3.0
        assert values["mapper"]["voxel_size_m"] == 0.1 and values["map_rate_hz"] == 5.0
        get = _hcnav("param", "get", "perception_host", "mapper.voxel_size_m", "--port-base", base)
        assert get.returncode == 0 and json.loads(get.stdout) == 0.1

        done = _hcnav("param", "set", "perception_host", "voxel_max_count", "500", "--port-base", base)
        assert done.returncode == 0, done.stderr
        assert done.stdout.strip() == "perception_host: voxel_max_count = 500 (was 77)"

        bad_file = tmp_path / "bad.json5"
        bad_file.write_text("{ voxel_max_count: 0 }")
        at_start = _daemon("perception_host", "--params", str(bad_file), "--listen", f"tcp/127.0.0.1:{port_base + 3}",
                           "--connect", "")
        message = at_start.stderr.strip().split("configuration error: ", 1)[1]
        refused = _hcnav("param", "set", "perception_host", "voxel_max_count", "0", "--port-base", base)
        assert refused.returncode == 1 and refused.stderr.strip() == f"hcnav param set: {message}"
        restart = _hcnav("param", "set", "perception_host", "map_rate_hz", "2.0", "--port-base", base)
        assert restart.returncode == 1 and "map_rate_hz needs a restart" in restart.stderr
        unknown = _hcnav("param", "get", "perception_host", "voxel_size_m", "--port-base", base)
        assert unknown.returncode == 1 and "did you mean mapper.voxel_size_m" in unknown.stderr
        after = _hcnav("param", "get", "perception_host", "voxel_max_count", "--port-base", base)
        assert json.loads(after.stdout) == 500  # nothing refused changed anything

        for args, says in ((("set", "perception_host", "voxel_max_count", "NaN"), "not a number a parameter"),
                           (("set", "perception_host", "voxel_max_count", "lots"), "is not JSON"),
                           (("get", "nobody_host", "x"), "unknown host 'nobody_host'"),
                           (("set", "perception_host", "voxel_max_count"), "needs a VALUE")):
            bad = _hcnav("param", *args, "--port-base", base)
            assert bad.returncode == 2 and says in bad.stderr, (args, bad.stderr)
        gone = _hcnav("param", "get", "planning_host", "goal_tolerance_m", "--port-base", base, "--timeout", "1")
        assert gone.returncode == 1 and "no reply from planning_host" in gone.stderr
    finally:
        proc.terminate()
        proc.wait(10.0)
    assert proc.returncode == 0


@pytest.mark.serial
def test_planner_takes_a_live_goal_tolerance_on_its_next_cycle(tmp_path, port_base):
    """hcnav up; a far goal; goal_tolerance_m set live to 1000 m: the planner declares it reached."""
    from hcnav.operator_tools import operator_session

    state = tmp_path / "state"
    env = {**os.environ, "HCNAV_STATE_DIR": str(state)}
    base = str(port_base)
    up = subprocess.Popen([PY, "-m", "hcnav.cli", "up", "--port-base", base, "--quiet"], cwd=REPO, env=env,
                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    session = None
    try:
        deadline = time.monotonic() + 90.0
        while time.monotonic() < deadline:
            got = _hcnav("param", "get", "planning_host", "goal_tolerance_m", "--port-base", base, "--timeout", "2")
            if got.returncode == 0:
                break
        assert got.returncode == 0 and json.loads(got.stdout) == 0.5, got.stderr
        session = operator_session(port_base, None)
        events: list[str] = []
        lock = threading.Lock()

        def on_event(sample):
            detail = m.decode(sample.payload.to_bytes(), m.Event).body.detail
            with lock:
                events.append(detail)

        sub = session.declare_subscriber(m.topic("events").key("cassie"), on_event)
        assert _hcnav("goal", "8", "0", "--port-base", base).returncode == 0
        time.sleep(3.0)  # the planner plans toward it (8 m away, not reached by walking in 3 s)
        with lock:
            assert not any("of the goal" in e for e in events), events
        done = _hcnav("param", "set", "planning_host", "goal_tolerance_m", "1000", "--port-base", base)
        assert done.returncode == 0 and "goal_tolerance_m = 1000 (was 0.5)" in done.stdout, done.stderr
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            with lock:
                if any("within 1000 m of the goal" in e for e in events):
                    break
            time.sleep(0.2)
        with lock:
            assert any("within 1000 m of the goal" in e for e in events), events
            assert "parameter goal_tolerance_m set to 1000 (was 0.5)" in events
        sub.undeclare()
        restart = _hcnav("param", "set", "planning_host", "r_robot_m", "0.4", "--port-base", base)
        assert restart.returncode == 1 and "r_robot_m needs a restart" in restart.stderr
        robot = _hcnav("param", "set", "robot_host", "state_rate_hz", "50", "--port-base", base)
        assert robot.returncode == 1 and "state_rate_hz needs a restart (live on this host: none)" in robot.stderr
    finally:
        if session is not None:
            session.close()
        _hcnav("down", "--port-base", base, env=env)
        up.wait(20.0)
