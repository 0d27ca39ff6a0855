"""The in-process runtime's latency-faithful mode (compute budgets) and its hop tracing."""

import json

import numpy as np
import pytest

import messages as m
from runtime.inproc import ComputeDelay, InProcessRuntime
from runtime.node import Context, Node
from runtime.trace import chrome_trace


class Planner(Node):
    """10 Hz: one command per tick whose vx is the newest odometry x (0 before any)."""

    host = "planning_host"

    def __init__(self, rate_hz: float = 10.0) -> None:
        self.rate_hz = rate_hz

    def setup(self, ctx: Context) -> None:
        self.ctx = ctx
        self.odom = ctx.subscribe("state/odom")
        self.ticks: list[float] = []
        self.side: list[float] = []
        pub = ctx.publisher("control/cmd")

        def plan(now: float) -> None:
            self.ticks.append(now)
            odom = self.odom.get()
            x = 0.0 if odom is None else float(odom.position_m[0])
            pub.put(m.WalkCommand(min(x, 3.0), 0.0, 0.9, 0.0, state_stamp_s=None if odom is None else self.odom.header.stamp_s))

        ctx.periodic("plan", self.rate_hz, plan)
        ctx.periodic("side", 10.0, lambda now: self.side.append(now))  # a second task of the host


class Robot(Node):
    """30 Hz odometry at x = t; records every command's arrival (time, vx, header stamp)."""

    host = "robot_host"

    def setup(self, ctx: Context) -> None:
        self.received: list[tuple[float, float, float]] = []
        pub = ctx.publisher("state/odom")
        ctx.periodic("odom", 30.0, lambda now: pub.put(m.Odometry(
            np.array([now, 0.0, 1.0]), np.array([1.0, 0, 0, 0]), np.zeros(3), np.zeros(3))))
        ctx.subscribe("control/cmd", lambda msg, head: self.received.append((ctx.clock.now(), msg.vx_mps, head.stamp_s)))


def _run(delay, until=2.0, trace=False, rate_hz=10.0):
    planner, robot = Planner(rate_hz), Robot()
    rt = InProcessRuntime([robot, planner], compute_delay=delay, trace=trace)
    rt.run(until)
    return rt, planner, robot


def test_a_budgeted_task_publishes_its_outputs_at_start_plus_budget_stamped_then():
    rt, planner, robot = _run(ComputeDelay(tasks={("planning_host", "plan"): 0.03}))
    starts = planner.ticks
    arrivals = [t for t, _, _ in robot.received]
    assert len(starts) in (20, 21) and np.allclose(np.diff(starts), 0.1)
    assert np.allclose(arrivals[:20], np.array(starts[:20]) + 0.03)
    assert all(stamp == t for t, _, stamp in robot.received)  # stamped when it reached the wire
    # the odometry read is the one at the tick's start, not at its end
    assert [vx for _, vx, _ in robot.received[1:4]] == pytest.approx([0.1, 0.2, 0.3], abs=1 / 30 + 1e-9)
    cmd_log = [e.t_s for e in rt.log if e.topic == "control/cmd"]
    assert cmd_log == arrivals


def test_a_task_slower_than_its_period_runs_at_the_slower_rate_and_counts_overruns():
    rt, planner, robot = _run(ComputeDelay(tasks={("planning_host", "plan"): 0.25}))
    starts = planner.ticks
    assert np.allclose(np.diff(starts), 0.3)  # 0, 0.3, 0.6, ...: never starts while computing
    assert np.allclose([t for t, _, _ in robot.received], np.array(starts[:len(robot.received)]) + 0.25)
    plan = next(p for p in rt.contexts["planning_host"].periodics if p.name == "plan")
    assert plan.overruns == 2 * len(starts)  # two deadlines skipped by each run


def test_while_its_host_computes_nothing_else_of_it_runs_and_inputs_wait():
    rt, planner, robot = _run(ComputeDelay(tasks={("planning_host", "plan"): 0.05}))
    side = planner.side
    # "side" is due at 0, 0.1, ... while "plan" (created first, same due times) computes until +0.05
    assert np.allclose(side[1:6], [0.15, 0.25, 0.35, 0.45, 0.55])
    ctx = rt.contexts["planning_host"]
    # odometry at 30 Hz arrives during the busy 50 ms: kept as the newest only, handled at the end
    assert ctx.stats.counters["rx/state/odom"] < sum(e.topic == "state/odom" for e in rt.log)


def test_a_handler_budget_delays_what_the_handler_publishes():
    class Relay(Node):
        host = "perception_host"

        def setup(self, ctx):
            pub = ctx.publisher("map/grid")
            self.handled = []

            def on_cmd(msg, head):
                self.handled.append(ctx.clock.now())
                pub.put(m.MapGrid(np.zeros(2), 0.5, np.ones((2, 2), np.float32), np.ones((2, 2), np.uint8),
                                  depth_stamp_s=head.stamp_s))

            ctx.subscribe("control/cmd", on_cmd)

    relay = Relay()
    rt = InProcessRuntime([Robot(), Planner(), relay], compute_delay=ComputeDelay(
        tasks={("planning_host", "plan"): 0.02}, handlers={("perception_host", "control/cmd"): 0.01}))
    rt.run(1.0)
    grids = [e.t_s for e in rt.log if e.topic == "map/grid"]
    assert np.allclose(relay.handled, np.arange(0.0, 1.0 - 0.02, 0.1)[:len(relay.handled)] + 0.02)
    assert np.allclose(grids, np.array(relay.handled[:len(grids)]) + 0.01)


def test_fixed_budgets_are_deterministic_and_change_the_log():
    delay = ComputeDelay(tasks={("planning_host", "plan"): 0.042})
    a, _, _ = _run(delay)
    b, _, _ = _run(delay)
    plain, _, _ = _run(None)
    assert len(a.log) > 50 and a.log == b.log and a.log != plain.log


def test_measured_mode_delays_by_the_wall_time_of_each_run():
    rt, planner, robot = _run(ComputeDelay(tasks={("planning_host", "plan"): 1.0}, measured=True), until=0.5)
    starts = planner.ticks
    lags = np.array([t for t, _, _ in robot.received]) - np.array(starts[:len(robot.received)])
    assert len(lags) >= 4 and np.all(lags > 0.0) and np.all(lags < 0.05)  # microseconds, not the 1 s table value


def test_budget_specs_parse_and_bad_ones_are_refused():
    delay = ComputeDelay.from_specs(["planning_host/reactive=0.02", "perception_host/sensors/depth=0.012"])
    assert delay.tasks == {("planning_host", "reactive"): 0.02}
    assert delay.handlers == {("perception_host", "sensors/depth"): 0.012}
    assert delay.describe()["handlers_s"] == {"perception_host/sensors/depth": 0.012}
    for bad in ("planning_host=0.1", "planning_host/reactive", "planning_host/reactive=fast", "x/y=nan"):
        with pytest.raises(ValueError, match="compute budget"):
            ComputeDelay.from_specs([bad])
    with pytest.raises(ValueError, match="seconds"):
        ComputeDelay(tasks={("a", "b"): -1.0})


def test_recorded_run_with_budgets_replays_its_commands_exactly_in_the_same_mode(tmp_path):
    from hcnav.record import McapRecorder
    from hcnav.replay import replay_into

    delay = ComputeDelay(tasks={("planning_host", "plan"): 0.05})
    path = tmp_path / "run.mcap"
    live = InProcessRuntime([Robot(), Planner(rate_hz=30.0)], compute_delay=delay)
    with McapRecorder(path, json_max_hz={}) as rec:
        rec.attach(live)
        live.run(2.0)

    def commands(rt):
        return [(e.t_s, e.seq, e.digest) for e in rt.log if e.topic == "control/cmd"]

    same = InProcessRuntime([Planner(rate_hz=30.0)], compute_delay=delay)
    replay_into(same, path, topics=["state/odom"])
    same.run(2.0)
    assert len(commands(live)) >= 25 and commands(same) == commands(live)
    plain = InProcessRuntime([Planner(rate_hz=30.0)])
    replay_into(plain, path, topics=["state/odom"])
    plain.run(2.0)
    assert commands(plain) != commands(live)


# --- tracing ------------------------------------------------------------------------------------
def _nested(spans):
    """Spans of one thread never partly overlap: each starts after the previous ends or lies inside it."""
    stack = []
    for s in sorted(spans, key=lambda e: (e["ts"], -e["dur"])):
        while stack and s["ts"] >= stack[-1]["ts"] + stack[-1]["dur"]:
            stack.pop()
        if stack and s["ts"] + s["dur"] > stack[-1]["ts"] + stack[-1]["dur"] + 1e-6:
            return False
        stack.append(s)
    return True


def test_trace_holds_every_hop_kind_per_host_tracks_and_nested_spans(tmp_path):
    rt, _, _ = _run(ComputeDelay(tasks={("planning_host", "plan"): 0.03}), until=1.0, trace=True)
    doc = chrome_trace({h: list(t.events) for h, t in rt.tracers.items()}, clock="sim")
    path = tmp_path / "trace.json"
    path.write_text(json.dumps(doc))
    events = json.loads(path.read_text())["traceEvents"]
    assert {e["ph"] for e in events} == {"M", "X", "i", "s", "f"}
    procs = {e["pid"]: e["args"]["name"] for e in events if e["name"] == "process_name"}
    assert set(procs.values()) == {"planning_host", "robot_host"}
    cats = {(procs[e["pid"]], e.get("cat")) for e in events if e["ph"] != "M"}
    assert {("planning_host", "task"), ("planning_host", "publish"), ("planning_host", "receive"),
            ("robot_host", "handler"), ("robot_host", "receive")} <= cats
    plans = [e for e in events if e["ph"] == "X" and e["name"] == "plan"]
    assert plans and all(e["dur"] == pytest.approx(30_000) for e in plans)  # the budget, in us
    by_thread = {}
    for e in events:
        if e["ph"] == "X":
            by_thread.setdefault((e["pid"], e["tid"]), []).append(e)
    assert all(_nested(spans) for spans in by_thread.values())
    starts = {e["id"] for e in events if e["ph"] == "s"}
    ends = [e["id"] for e in events if e["ph"] == "f"]
    assert ends and set(ends) <= starts
    # a command's flow: published at the end of its plan span, received by the robot then
    pub = next(e for e in events if e["ph"] == "i" and e["name"] == "pub control/cmd")
    first_plan = min(plans, key=lambda e: e["ts"])
    assert pub["ts"] == pytest.approx(first_plan["ts"] + first_plan["dur"])


def test_without_tracing_nothing_is_recorded():
    rt, _, _ = _run(None, until=0.5)
    assert rt.tracers == {} and all(ctx.tracer is None for ctx in rt.contexts.values())


def test_a_tick_that_publishes_nothing_is_free_and_its_span_says_so():
    class Idle(Node):
        host = "planning_host"

        def setup(self, ctx):
            self.ticks = []
            pub = ctx.publisher("control/cmd")

            def tick(now):
                self.ticks.append(now)
                if len(self.ticks) % 2 == 0:  # every other tick has something to say
                    pub.put(m.WalkCommand(0.0, 0.0, 0.9, 0.0))

            ctx.periodic("plan", 10.0, tick)

    idle = Idle()
    rt = InProcessRuntime([idle], compute_delay=ComputeDelay(tasks={("planning_host", "plan"): 0.15}), trace=True)
    rt.run(1.0)
    # silent ticks cost nothing; a publishing one keeps the host 150 ms: the tick after it is skipped
    assert idle.ticks[:4] == pytest.approx([0.0, 0.1, 0.3, 0.4])
    spans = [e for e in rt.tracers["planning_host"].events if e[0] == "task" and e[4] == "plan"]
    assert [round(e[2] - e[1], 9) for e in spans[:4]] == [0.0, 0.15, 0.0, 0.15]
