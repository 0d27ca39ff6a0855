"""The latency waterfall: chains rebuilt from traced hops, checked against known compute budgets."""

import json

import pytest

import messages as m
from hcnav.run.waterfall import STAGES, _Index, chains, summarize, write_trace
from messages.samples import sample_messages
from runtime.inproc import ComputeDelay, InProcessRuntime
from runtime.node import Node

SAMPLES = sample_messages(depth_shape=(4, 4))


class Robot(Node):
    host = "robot_host"

    def setup(self, ctx):
        pub = ctx.publisher("sensors/depth")
        ctx.periodic("depth", 10.0, lambda now: pub.put(SAMPLES["hcnav.DepthFrame"]))
        ctx.subscribe("control/cmd", lambda msg, head: ctx.trace_mark("applied", topic="control/cmd", seq=head.seq))


class Perception(Node):
    host = "perception_host"

    def setup(self, ctx):
        self.frames = 0
        pub = ctx.publisher("map/grid")
        ctx.subscribe("sensors/depth", lambda msg, head: setattr(self, "frames", self.frames + 1))
        ctx.periodic("map", 1.0, lambda now: pub.put(SAMPLES["hcnav.MapGrid"]) if self.frames else None)


class Planning(Node):
    host = "planning_host"

    def setup(self, ctx):
        grid = ctx.subscribe("map/grid")
        self.planned = False
        local, react, cmd = (ctx.publisher(t) for t in ("nav/local_plan", "nav/reactive_plan", "control/cmd"))

        def glob(now):
            if grid.get() is not None:
                local.put(SAMPLES["hcnav.LocalPlan"])
                self.planned = True

        def reactive(now):
            if self.planned:
                react.put(SAMPLES["hcnav.ReactivePlan"])
                cmd.put(m.WalkCommand(0.1, 0.0, 0.9, 0.0))

        ctx.periodic("global", 1.0, glob)
        ctx.periodic("reactive", 10.0, reactive)


BUDGETS = ComputeDelay(tasks={("perception_host", "map"): 0.05, ("planning_host", "global"): 0.1,
                              ("planning_host", "reactive"): 0.02},
                       handlers={("perception_host", "sensors/depth"): 0.012})


def test_every_stage_of_the_chain_carries_its_budget_and_its_wait(tmp_path):
    rt = InProcessRuntime([Robot(), Perception(), Planning()], compute_delay=BUDGETS, trace=True)
    rt.run(3.95)
    hops = {h: list(t.events) for h, t in rt.tracers.items()}
    rows = chains(hops)
    assert len(rows) >= 20
    # At whole seconds the map build (scheduled longest ago) runs before the frame of that time
    # arrives: it builds from the frame of k - 0.1, integrated by k - 0.088, and is out at k + 0.05
    # (at 0 s the frame goes first: the build waits for its integration and is out at 0.062). The
    # global tick of second k started before that grid: it goes into the plan of k + 1, out at + 0.1.
    for r in rows:
        assert r["depth -> voxels"] == pytest.approx(0.012)  # integration, the host free when it came
        assert r["voxels -> grid"] == pytest.approx(0.138) or r["voxels -> grid"] == pytest.approx(0.05)
        assert r["grid -> local plan"] == pytest.approx(1.05) or r["grid -> local plan"] == pytest.approx(1.038)
        assert 0.02 - 1e-9 <= r["local plan -> reactive plan"] <= 0.92 + 1e-9
        assert r["reactive plan -> command"] == r["command -> robot"] == r["robot -> applied"] == 0.0
        assert r["total"] == pytest.approx(sum(r[s] for s in STAGES))
    # the first reactive run after a local plan was held back by it and started when it was done
    assert min(r["local plan -> reactive plan"] for r in rows) == pytest.approx(0.02)
    summary = summarize(rows)
    assert list(summary["stages"]) == list(STAGES)
    assert sum(s["share"] for s in summary["stages"].values()) == pytest.approx(1.0)
    info = write_trace(tmp_path, hops, "sim")
    assert info["chains"] == len(rows) and json.loads((tmp_path / "waterfall.json").read_text())["count"] == len(rows)
    assert (tmp_path / "waterfall.png").stat().st_size > 10_000
    assert json.loads((tmp_path / "trace.json").read_text())["traceEvents"]


def test_publishes_go_to_the_run_that_ends_with_them_when_runs_touch():
    events = [("task", 1.0, 1.2, "reactive", "reactive", {}), ("task", 1.2, 1.4, "reactive", "reactive", {}),
              ("pub", 1.2, 1.2, "reactive", "nav/reactive_plan", {"seq": 0, "stamp_s": 1.2}),
              ("pub", 1.4, 1.4, "reactive", "nav/reactive_plan", {"seq": 1, "stamp_s": 1.4}),
              ("task", 2.0, 2.0, "reactive", "reactive", {}),
              ("pub", 2.0, 2.0, "reactive", "nav/reactive_plan", {"seq": 2, "stamp_s": 2.0})]
    idx = _Index(events)
    assert idx.span_at("reactive", 1.2)[1] == 1.0 and idx.span_at("reactive", 1.4)[1] == 1.2
    assert idx.pub_in(idx.span_at("reactive", 1.4), "nav/reactive_plan")[5]["seq"] == 1
    assert idx.pub_in(idx.span_at("reactive", 1.2), "nav/reactive_plan")[5]["seq"] == 0
    assert idx.pub_in(idx.span_at("reactive", 2.0), "nav/reactive_plan")[5]["seq"] == 2  # zero-length run
    assert idx.span_at("reactive", 1.5) is None


def test_no_chain_without_the_three_hosts():
    assert chains({"robot_host": []}) == [] and summarize([]) == {"count": 0}
