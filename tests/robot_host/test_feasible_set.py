"""The command gate's X_cfeas: reading the closed-loop data file, exact projection, gate behaviour."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import minimize

import messages as m
from closed_loop_data import DATA_DIR, load_closed_loop_data
from runtime.inproc import InProcessRuntime
from robot_host.command_gate import DEFAULT_FEASIBLE_SET, CommandGate, GateConfig
from robot_host.feasible_set import FeasibleSetError, load_feasible_sets
from robot_host.robot_node import RobotHostParams, RobotSimNode

DATA = DATA_DIR / "closed_loop_+00.json"
BOX_LO, BOX_HI = np.array([-0.6, -0.5, 0.65]), np.array([1.2, 0.5, 1.0])


@pytest.fixture(scope="module", params=[1.0, 30.0], ids=["euclidean", "height_weight_30"])
def polytope(request):
    return load_feasible_sets(DATA, BOX_LO, BOX_HI, height_weight=request.param).polytopes[0]


def _hull_contains(p_cfeas, x, tol=1e-9):
    from scipy.spatial import ConvexHull

    eq = ConvexHull(p_cfeas).equations
    return bool(np.all(eq[:, :3] @ x + eq[:, 3] <= tol))


def test_default_config_finds_the_repository_data_file():
    gate = CommandGate()
    assert Path(DEFAULT_FEASIBLE_SET).resolve() == DATA.parent
    assert gate.feasible_sets is not None and 0.0 in gate.feasible_sets.slopes_deg
    assert gate.slope_deg == 0.0  # flat ground until the estimator says otherwise
    assert str(DATA) in gate.feasible_sets.paths


def test_polytope_is_x_cfeas_cut_by_the_box(polytope):
    p = load_closed_loop_data(DATA).p_cfeas
    for v in polytope.vertices:
        assert _hull_contains(p, v) and np.all(v >= BOX_LO - 1e-9) and np.all(v <= BOX_HI + 1e-9)
    assert p[:, 0].max() > BOX_HI[0]  # the measured set reaches past the box: the cut is real
    assert polytope.vertices[:, 0].max() == pytest.approx(BOX_HI[0])


def test_projection_of_inside_points_is_identity(polytope):
    rng = np.random.default_rng(1)
    pts = rng.uniform(BOX_LO, BOX_HI, (400, 3))
    inside = [x for x in pts if polytope.contains(x, 0.0)]
    assert len(inside) > 100
    for x in inside:
        assert np.array_equal(polytope.project(x), x)


def test_projection_of_outside_points_is_the_nearest_boundary_point(polytope):
    rng = np.random.default_rng(2)
    pts = rng.uniform([-2.0, -1.2, 0.3], [2.5, 1.2, 1.4], (300, 3))
    outside = [x for x in pts if not polytope.contains(x, 1e-6)]
    assert len(outside) > 150
    eq, verts, w2 = polytope.equations, polytope.vertices, polytope.weights ** 2
    for x in outside:
        q = polytope.project(x)
        slack = eq[:, :3] @ q + eq[:, 3]
        assert slack.max() <= 1e-9 and slack.max() >= -1e-9  # inside and on the boundary
        # optimality of a projection onto a convex set, in the metric W: (W(x - q)) . (W(v - q)) <= 0
        # for every vertex v (linear in v, so it then holds for every point of the polytope)
        assert np.max((verts - q) @ (w2 * (x - q))) <= 1e-9 * max(1.0, np.linalg.norm(x - q))


def test_projection_matches_a_numerical_optimizer(polytope):
    rng = np.random.default_rng(3)
    w = polytope.weights
    a, b = polytope.equations[:, :3] / w, polytope.equations[:, 3]  # the half-spaces in scaled y = W x
    norms = np.linalg.norm(a, axis=1)
    a, b = a / norms[:, None], b / norms
    cons = {"type": "ineq", "fun": lambda y: -(a @ y + b), "jac": lambda y: -a}
    for x in rng.uniform([-2.0, -1.2, 0.3], [2.5, 1.2, 1.4], (8, 3)):
        xw = w * x
        ref = minimize(lambda y: float(np.sum((y - xw) ** 2)), w * np.array([0.0, 0.0, 0.85]),
                       jac=lambda y: 2.0 * (y - xw), constraints=[cons], method="SLSQP",
                       options={"ftol": 1e-12, "maxiter": 500})
        assert ref.success, ref.message
        q = polytope.project(x)
        assert np.sum((w * (q - x)) ** 2) <= np.sum((ref.x - xw) ** 2) + 1e-9
        assert np.allclose(q, ref.x / w, atol=1e-5)


def test_height_weight_slows_down_rather_than_rising():
    plain = load_feasible_sets(DATA, BOX_LO, BOX_HI, height_weight=1.0).polytopes[0]
    weighted = load_feasible_sets(DATA, BOX_LO, BOX_HI, height_weight=30.0).polytopes[0]
    crouched_fast = np.array([0.9, 0.3, 0.65])
    assert plain.project(crouched_fast)[2] > 0.75  # Euclidean: up the slanted side, towards a ceiling
    q = weighted.project(crouched_fast)
    assert q[2] < 0.66 and q[0] < 0.3
    rng = np.random.default_rng(4)
    for x in rng.uniform([-1.5, -0.8, 0.65], [1.6, 0.8, 1.0], (500, 3)):
        assert weighted.project(x)[2] - x[2] < 0.01


def _hold(gate, command, t0_s, duration_s):
    """Offer ``command`` at 50 Hz and tick the gate at 1 kHz; the outputs of every tick."""
    outs = []
    for k in range(1, int(round(duration_s * 1000)) + 1):
        t = t0_s + k * 0.001
        if k % 20 == 1:
            assert gate.offer(np.asarray(command, dtype=float), t)
        outs.append(gate.output(t, 0.95)[0])
    return outs


def test_gate_output_for_an_out_of_set_command_converges_inside_and_stays_inside():
    gate = CommandGate(GateConfig(feasible_set=str(DATA)), initial_height_m=1.0)
    p = load_closed_loop_data(DATA).p_cfeas
    assert _hold(gate, [1.1, 0.0, 0.95, 0.0], 0.0, 2.0)[-1][:3] == pytest.approx([1.1, 0.0, 0.95])
    assert gate.projected == 0
    # from fast and tall to crouched: outside X_cfeas (max vx at 0.65 m is about 0.26 m/s), q_z below the box
    command = np.array([0.9, 0.3, 0.6, 0.1])
    assert not _hull_contains(p, command[:3])
    outs = _hold(gate, command, 2.0, 4.0)
    assert gate.projected == gate.clipped == 200 and gate.watchdog_trips == 0
    assert all(_hull_contains(p, o[:3]) for o in outs)  # every tick on the way, not only the end
    final = outs[-1]
    assert np.array_equal(outs[-2], final)  # converged
    assert not _hull_contains(p, final[:3], tol=-1e-6)  # on the boundary
    assert final[2] >= 0.65 - 1e-12 and final[3] == pytest.approx(0.1)
    assert final[0] < 0.3


def test_gate_still_refuses_non_finite_commands():
    gate = CommandGate(GateConfig(feasible_set=str(DATA)))
    for bad in ([math.nan, 0, 0.9, 0], [0.2, math.inf, 0.9, 0], [0.2, 0, 0.9]):
        assert not gate.offer(np.array(bad, dtype=float), 0.0)
    assert gate.rejected == 3 and gate.projected == 0 and gate.watchdog_active


def test_box_only_when_the_feasible_set_is_none():
    gate = CommandGate(GateConfig(feasible_set="none"))
    assert gate.feasible_sets is None
    out = _hold(gate, [1.0, 0.0, 0.66, 0.0], 0.0, 2.0)[-1]  # outside X_cfeas, inside the box
    assert out[:3] == pytest.approx([1.0, 0.0, 0.66]) and gate.projected == 0


def _write(path: Path, doc) -> Path:
    path.write_text(doc if isinstance(doc, str) else json.dumps(doc), encoding="utf-8")
    return path


def _doc(**changes):
    doc = json.loads(DATA.read_text())
    doc.update(changes)
    return doc


def test_set_of_the_nearest_slope_is_used(tmp_path):
    flat = _doc()
    up = _doc(slope_deg=10.0)
    up["X_cfeas"] = {"p_cfeas": (np.array(flat["X_cfeas"]["p_cfeas"]) * [0.5, 0.5, 1.0]).tolist()}
    _write(tmp_path / "closed_loop_+00.json", flat)
    _write(tmp_path / "closed_loop_+10.json", up)
    _write(tmp_path / "characterization_+00.json", {"not": "a closed-loop file"})  # ignored
    gate = CommandGate(GateConfig(feasible_set=str(tmp_path)))
    assert gate.feasible_sets.slopes_deg == (0.0, 10.0)
    command = np.array([1.0, 0.0, 0.9, 0.0])
    gate.offer(command, 0.0, ground_slope_deg=2.0)
    assert gate.projected == 0
    gate.offer(command, 0.1, ground_slope_deg=7.0)
    assert gate.projected == 1
    assert gate.target[0] < 0.7 and _hull_contains(np.array(up["X_cfeas"]["p_cfeas"]), gate.target[:3])


@pytest.mark.parametrize("content, field", [
    ("{not json", "<file>"),
    ([1, 2], "<root>"),
    (_doc(schema="other"), "schema"),
    (_doc(version=2), "version"),
    (_doc(slope_deg="flat"), "slope_deg"),
    (_doc(X_cfeas={}), "X_cfeas"),
    (_doc(X_cfeas={"p_cfeas": [[0.0, 0.0, 0.9]] * 3}), "X_cfeas.p_cfeas"),
    (_doc(X_cfeas={"p_cfeas": [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]]}), "X_cfeas.p_cfeas"),
    (json.dumps(_doc(X_cfeas={"p_cfeas": [[math.nan, 0, 0.7], [1, 0, 0.7], [0, 1, 0.7], [0, 0, 1.0]]})),
     "X_cfeas.p_cfeas"),
    (_doc(X_cfeas={"p_cfeas": [[0, 0, 0.7], [1, 0, 0.7], [0, 1, 0.7], [1, 1, 0.7]]}), "X_cfeas.p_cfeas"),
    (_doc(X_cfeas={"p_cfeas": [[0.2, 0, 0.7], [1, 0, 0.7], [0.2, 1, 0.7], [0.5, 0.3, 1.0]]}), "X_cfeas.p_cfeas"),
])
def test_loader_rejects_malformed_files_naming_file_and_field(tmp_path, content, field):
    path = _write(tmp_path / "closed_loop_+00.json", content)
    with pytest.raises(FeasibleSetError) as err:
        CommandGate(GateConfig(feasible_set=str(path)))
    assert err.value.field == field
    assert str(path) in str(err.value) and field in str(err.value)


def test_loader_rejects_missing_sources_and_mislabelled_or_disjoint_sets(tmp_path):
    with pytest.raises(FeasibleSetError, match="no such file"):
        CommandGate(GateConfig(feasible_set=str(tmp_path / "absent.json")))
    with pytest.raises(FeasibleSetError, match="holds no closed_loop"):
        CommandGate(GateConfig(feasible_set=str(tmp_path)))
    _write(tmp_path / "closed_loop_+10.json", _doc())  # says 0 deg
    with pytest.raises(FeasibleSetError, match="slope_deg.*expected 10"):
        CommandGate(GateConfig(feasible_set=str(tmp_path)))
    with pytest.raises(FeasibleSetError, match="does not overlap the command box"):
        CommandGate(GateConfig(feasible_set=str(DATA), q_z_range_m=(1.2, 1.4)))
    with pytest.raises(ValueError, match="feasible_set"):
        GateConfig(feasible_set="")


def test_robot_node_refuses_a_broken_set_and_reports_projected_commands_in_health(tmp_path):
    broken = _write(tmp_path / "closed_loop_+00.json", _doc(version=7))
    with pytest.raises(FeasibleSetError, match="version"):
        RobotSimNode(RobotHostParams(depth_rate_hz=1.0, gate={"feasible_set": str(broken)}))
    robot = RobotSimNode(RobotHostParams(depth_rate_hz=1.0))
    rt = InProcessRuntime([robot])
    rt.run(0.2)
    outside = m.encode(m.WalkCommand(1.1, 0.45, 0.7, 0.0), stamp_s=0.2, seq=1, source="planning_host")
    rt.inject("control/cmd", outside)
    rt.run(1.5)
    assert robot.gate.projected == 1 and robot.gate.clipped == 0
    assert rt.contexts["robot_host"].stats.counters["cmd_projected"] == 1
    p = load_closed_loop_data(DATA).p_cfeas
    assert _hull_contains(p, robot.applied_cmd[:3])
