"""Operator verbs: hcnav up's state, ps, down, logs, topics --hz/--bw, echo --field/--once, goal --cancel."""

import json
import os
import subprocess
import sys
import time
from collections import deque
from pathlib import Path

import numpy as np
import pytest

import messages as m
from hcnav import ops
from hcnav.operator_tools import FieldError, field_value, rate_window

REPO = Path(__file__).resolve().parents[2]
IGNORES_TERM = "import signal, time; signal.signal(signal.SIGTERM, signal.SIG_IGN); print('ready', flush=True); time.sleep(60)"


@pytest.fixture
def state_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("HCNAV_STATE_DIR", str(tmp_path / "state"))
    return tmp_path / "state"


def _spawn(code: str) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready"
    return proc


def test_a_process_is_named_by_pid_and_start_time():
    me = ops.describe(os.getpid(), ["pytest"])
    assert ops.alive(me) and ops.proc_state(me) in ("running", "sleeping")
    assert ops.uptime_s(me) > 0
    reused = ops.Proc(me.pid, me.start_ticks + 1, ["another"])  # same pid, another start: not ours
    assert ops.proc_state(reused) == "gone" and not ops.alive(reused)


def test_state_round_trip_and_a_broken_state_file(state_dir):
    me = ops.describe(os.getpid(), ["hcnav", "up"])
    state = ops.UpState(7990, me, {"robot_host": me}, 1.5)
    state.write()
    assert ops.UpState.read(7990) == state
    assert [s.port_base for s in ops.all_states()] == [7990]
    with pytest.raises(ops.OpsError, match="already running"):
        ops.claim(7990)
    (state_dir / "up-7990" / "state.json").write_text("{not json")
    with pytest.raises(ops.OpsError, match="not an hcnav up state file"):
        ops.UpState.read(7990)


def test_down_stops_politely_then_kills_and_leaves_nothing(state_dir):
    polite = _spawn("import time; print('ready', flush=True); time.sleep(60)")
    stubborn = _spawn(IGNORES_TERM)
    up = _spawn("import time; print('ready', flush=True); time.sleep(60)")
    state = ops.UpState(7991, ops.describe(up.pid, ["up"]),
                        {"perception_host": ops.describe(polite.pid, ["p"]),
                         "planning_host": ops.describe(stubborn.pid, ["s"])}, time.time())
    state.write()
    ended = ops.down(state, timeout_s=0.5)
    assert ended == {"up": "stopped", "perception_host": "stopped", "planning_host": "killed"}
    for proc in (polite, stubborn, up):
        proc.wait(2.0)
    assert stubborn.returncode == -9 and polite.returncode == -15
    assert ops.UpState.read(7991) is None
    assert ops.down_main(7991) == 0  # nothing left to stop is not an error


def test_rate_window_counts_rate_period_and_bandwidth():
    arrivals = deque((0.1 * k, 100) for k in range(101))  # 10 Hz for 10 s, 100 B each
    stats = rate_window(arrivals, now_s=10.0, window_s=5.0)
    assert stats["count"] == 51
    assert stats["rate_hz"] == pytest.approx(10.0)
    assert stats["period_min_s"] == pytest.approx(0.1) and stats["period_std_s"] < 1e-9
    assert stats["bandwidth_Bps"] == pytest.approx(1000.0)
    assert rate_window(deque(), 1.0, 5.0)["rate_hz"] == 0.0


def test_field_paths_into_messages():
    odom = m.Odometry(position_m=np.array([1.0, 2.0, 0.9]), orientation_wxyz=np.array([1.0, 0, 0, 0]),
                      lin_vel_world_mps=np.zeros(3), ang_vel_body_radps=np.zeros(3))
    assert field_value(odom, "position_m.1") == 2.0
    health = m.Health(host="robot_host", uptime_s=1.0, rates_hz={"control": 2000.0}, overruns={}, counters={})
    assert field_value(health, "rates_hz.control") == 2000.0
    with pytest.raises(FieldError, match="no field 'nope'.*position_m"):
        field_value(odom, "nope")
    with pytest.raises(FieldError, match="out of range"):
        field_value(odom, "position_m.7")


def _hcnav(*args: str, timeout: float = 30.0, env=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hcnav.cli", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=REPO, env=env)


@pytest.mark.serial
def test_up_ps_logs_topics_echo_down_against_running_daemons(state_dir):
    env = {**os.environ, "HCNAV_STATE_DIR": str(state_dir)}
    base = "7960"
    up = subprocess.Popen([sys.executable, "-m", "hcnav.cli", "up", "--port-base", base, "--quiet"],
                          cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        rows = []
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline:
            time.sleep(1.0)
            got = _hcnav("ps", "--port-base", base, "--json", env=env)
            if got.returncode == 0:
                rows = json.loads(got.stdout)
                planning = [r for r in rows if r["name"] == "planning_host"]
                if planning and planning[0]["rates_hz"].get("reactive"):
                    break
        names = {r["name"]: r for r in rows}
        assert set(names) == {"up", "robot_host", "perception_host", "planning_host"}
        assert all(r["state"] in ("running", "sleeping") for r in rows), rows
        assert names["robot_host"]["rates_hz"]["state"] > 50.0  # 100 Hz nominal, from its health report
        assert names["planning_host"]["rates_hz"]["reactive"] > 5.0

        second = _hcnav("up", "--port-base", base, env=env)
        assert second.returncode == 1 and "already running" in second.stderr

        logs = _hcnav("logs", "planning_host", "-n", "200", env=env)
        assert logs.returncode == 0 and "planning_host INFO starting" in logs.stdout

        hz = _hcnav("topics", "--port-base", base, "--hz", "state/robot", "--duration", "3", "--window", "2",
                    "--json", env=env)
        last = json.loads(hz.stdout.strip().splitlines()[-1])
        assert hz.returncode == 0 and 50.0 < last["rate_hz"] < 150.0

        echo = _hcnav("echo", "state/robot", "--port-base", base, "--once", "--field", "walking_height_m",
                      "--timeout", "10", env=env)
        assert echo.returncode == 0 and 0.5 < float(echo.stdout.strip()) < 1.2
        bad = _hcnav("echo", "state/robot", "--port-base", base, "--field", "no_such_field", env=env)
        assert bad.returncode == 2 and "no field 'no_such_field'" in bad.stderr

        # a goal, then its cancel: the planning host answers goal_cancelled and commands a stop
        assert _hcnav("goal", "3", "0", "--port-base", base, env=env).returncode == 0
        cancel = _hcnav("goal", "--cancel", "--wait", "10", "--port-base", base, env=env)
        assert cancel.returncode == 0, cancel.stderr
        assert "planning_host: goal_cancelled: goal (3.00, 0.00) cancelled" in cancel.stdout
        stop = _hcnav("echo", "control/cmd", "--port-base", base, "--count", "3", "--timeout", "10", env=env)
        cmds = [json.loads(line) for line in stop.stdout.splitlines()]
        assert stop.returncode == 0 and len(cmds) == 3
        assert all(c["msg"]["vx_mps"] == c["msg"]["vy_mps"] == c["msg"]["yaw_rate_radps"] == 0.0 for c in cmds)
        again = _hcnav("goal", "--cancel", "--wait", "10", "--port-base", base, env=env)
        assert again.returncode == 1 and "cancel: no goal to cancel" in again.stdout
        assert _hcnav("goal", "--cancel", "1", "2", env=env).returncode == 2

        started = ops.UpState.read(int(base))
        down = _hcnav("down", "--port-base", base, env=env)
        assert down.returncode == 0, down.stderr
        assert "robot_host stopped" in down.stdout and "planning_host stopped" in down.stdout
        up.wait(10.0)
        assert [n for n, p in {"up": started.up, **started.hosts}.items() if ops.alive(p)] == []
        assert _hcnav("ps", "--port-base", base, env=env).returncode == 1  # nothing left to list
    finally:
        if up.poll() is None:
            _hcnav("down", "--port-base", base, env=env)
            up.kill()
