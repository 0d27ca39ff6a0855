"""Characterization: border bisection, X_cfeas, fits, and the quick pipeline end to end."""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from hcnav.characterize.feasible_set import (SweepPlan, bisect_ray, convex_subset, feasible_volume,
                                             inside_hull, sample_inside)
from hcnav.characterize.fit import fit_foot_placement, fit_vslip, leg_coordinates
from closed_loop_data import load_closed_loop_data


def _ellipse(vx, vy, qz):
    """A synthetic closed loop: feasible inside an ellipse that narrows with height."""
    scale = 1.0 - 1.5 * (qz - 0.85) ** 2
    return (vx / (1.0 * scale)) ** 2 + (vy / (0.4 * scale)) ** 2 <= 1.0


def _sweep(plan):
    tested, borders = [], {}

    def feasible(vx, vy, qz):
        ok = _ellipse(vx, vy, qz)
        tested.append((vx, vy, qz, ok))
        return ok

    for h in plan.heights_m:
        for k in range(plan.n_rays):
            borders[(k, h)] = bisect_ray(feasible, plan, k, h)
    return borders, tested


def test_bisection_finds_the_border_within_tolerance():
    plan = SweepPlan(heights_m=(0.85,), n_rays=8, tol=1 / 32)
    borders, _ = _sweep(plan)
    for k in range(plan.n_rays):
        r = borders[(k, 0.85)]
        dx, dy = plan.direction(k)
        true_r = 1.0 / math.hypot(dx / 1.0, dy / 0.4)
        assert r <= true_r + 1e-9
        assert true_r - r <= plan.tol + 1e-9


def test_convex_subset_holds_only_feasible_tested_commands_and_is_convex():
    plan = SweepPlan(heights_m=(0.7, 0.775, 0.85, 0.925, 1.0), n_rays=12, tol=1 / 16)
    borders, tested = _sweep(plan)
    sub = convex_subset(plan, borders, tested, vertex_heights=(0.7, 0.85, 1.0))
    pts = np.array([t[:3] for t in tested])
    ok = np.array([t[3] for t in tested])
    inside = inside_hull(sub.vertices, pts)
    assert inside.any()
    assert ok[inside].all(), "an infeasible tested command lies inside X_cfeas"
    assert len(ConvexHull(sub.vertices).vertices) == len(sub.vertices)  # convex position
    assert 0.3 < sub.volume_fraction <= 1.0 + 1e-9
    assert sub.volume <= feasible_volume(plan, borders) * 1.05
    samples = sample_inside(sub.vertices, 50, seed=3)
    assert inside_hull(sub.vertices, samples).all()
    assert all(_ellipse(*s) for s in samples)


def test_foot_placement_fit_recovers_a_known_law():
    rng = np.random.default_rng(0)
    A = np.array([[0.05, 0.0, 1.0], [-0.3, 0.0, 0.2], [0.0, 0.8, -0.1]])
    b = np.array([0.02, 1.2, 0.05])
    rows = []
    for i in range(200):
        p = np.array([rng.uniform(-0.5, 1.0), rng.uniform(-0.3, 0.3), rng.uniform(0.7, 1.0)])
        q_ll, q_la, q_1 = A @ p + b
        leg = i % 2
        reach = q_ll * math.cos(q_la)
        dx, dy = reach * math.cos(q_1), reach * math.sin(q_1) + (0.1 if leg == 0 else -0.1)
        rows.append([*p, dx, dy, -q_ll * math.sin(q_la), leg])
    fit = fit_foot_placement(np.array(rows))
    # the alternating half width is estimated from a lateral offset that is not exactly linear in p
    assert fit.half_width_m == pytest.approx(0.1, abs=2e-3)
    assert np.allclose(fit.A, A, atol=0.02) and np.allclose(fit.b, b, atol=0.02)
    assert min(fit.r2) > 0.99
    assert np.allclose(leg_coordinates(np.array(rows), 0.1)[:, 0], [A[0] @ r[:3] + b[0] for r in rows])


def test_vslip_fit_recovers_a_known_spring():
    m, l0, K = 31.6, 1.1, (1500.0, 300.0, 200.0, 50.0)  # equilibrium near q_z = 0.95

    def k_of(length):
        return K[0] + K[1] * length + K[2] * length ** 2 + K[3] * length ** 4

    dt, rows = 0.005, []
    foot = np.zeros(3)
    for leg in range(4):  # four stances of an exact vSLIP bounce
        q = foot + np.array([-0.03, 0.0, 0.95 + 0.01 * leg])
        v = np.array([0.15, 0.0, 0.0])
        for i in range(80):
            length = np.linalg.norm(q - foot)
            gamma = k_of(length) / m * (l0 / length - 1.0)
            rows.append([i * dt + leg, *q, *foot, leg % 2])
            acc = gamma * (q - foot) - np.array([0, 0, 9.81])
            v = v + acc * dt
            q = q + v * dt
        foot = foot + np.array([0.4, 0.0, 0.0])
    fit = fit_vslip(np.array(rows), m, l0_min_m=l0 - 0.05, l0_margin_m=0.05)
    assert fit.l0_m == pytest.approx(l0)
    ls = np.linspace(0.85, 1.0, 5)
    assert np.allclose(fit.K(ls), k_of(ls), rtol=0.03)


def _quick(out, cache, *extra):
    env = {**os.environ, "SOURCE_DATE_EPOCH": "1800000000"}  # the files' provenance date, fixed
    return subprocess.run([sys.executable, "-m", "hcnav.characterize.main", "--quick", "--workers", "2",
                           "--out", str(out), "--cache", str(cache), *extra], capture_output=True, text=True,
                          timeout=900, env=env)


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("quick")
    proc = _quick(root / "out", root / "cache")
    assert proc.returncode == 0, proc.stderr[-3000:]
    return root / "out", root / "cache"


def test_quick_pipeline_end_to_end(quick_run):
    out, cache = quick_run
    data = load_closed_loop_data(out / "closed_loop_+00.json", expected_slope_deg=0.0)
    record = json.loads((out / "characterization_+00.json").read_text())
    tested = np.array(record["tested"], dtype=float)
    inside = data.contains(tested[:, :3], tol=-1e-9)
    assert (tested[inside, 3] > 0.5).all(), "X_cfeas holds a tested command that fell"
    assert record["verification_all_passed"]
    assert (out / "feasible_set_+00.png").stat().st_size > 10_000
    assert (out / "foot_placement_+00.png").stat().st_size > 10_000
    again = _quick(out, cache)  # every trial from the cache: the same files
    assert again.returncode == 0
    assert json.loads((out / "characterization_+00.json").read_text())["tested"] == record["tested"]


def test_a_local_ray_cluster_gives_the_same_files_as_local_processes(quick_run, tmp_path):
    pytest.importorskip("ray")
    local_out, _ = quick_run
    proc = _quick(tmp_path / "out", tmp_path / "cache", "--cluster", "auto")  # its own cache: every trial re-run
    assert proc.returncode == 0, proc.stderr[-3000:]
    local = sorted(p.name for p in local_out.iterdir())
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == local
    for name in local:
        assert (tmp_path / "out" / name).read_bytes() == (local_out / name).read_bytes(), name


def test_a_bad_cluster_address_is_refused():
    proc = subprocess.run([sys.executable, "-m", "hcnav.characterize.main", "--quick", "--cluster", "10.0.0.1:1"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "ray://HOST:PORT or auto" in proc.stderr


def test_a_cassie_trial_measures_its_feet_on_the_ground_and_keys_apart_from_the_biped():
    from hcnav.characterize.trials import TrialSpec, closed_loop_fingerprint, run_trial

    spec = TrialSpec(0.0, 0.4, 0.0, 0.85, duration_s=4.0, collect=True, settle_s=1.5, robot="cassie")
    res = run_trial(spec)
    assert not res.fell
    assert abs(res.mean_vx_mps - 0.4) < 0.15 and abs(res.mean_height_m - 0.85) < 0.03
    stance = np.array(res.stance)
    # the stance foot's contact point (the capsule's middle less its radius) is on the flat ground
    assert np.median(np.abs(stance[:, 6])) < 0.01, np.percentile(stance[:, 6], [1, 50, 99])
    td = np.array(res.touchdowns)
    assert len(td) >= 5
    # the new stance foot below the pelvis by about the walking height: Cassie switches support at
    # a fixed step time, the swing having aimed 3 cm into the ground, so the new foot is down by
    # then (within 1 cm; it was 1-4 cm above the ground with a 1 cm aim: docs/cassie.md, "Landing")
    assert np.all(np.abs(td[:, 5] + td[:, 2]) < 0.01), td[:, [2, 5]]
    assert set(td[:, 6]) == {0.0, 1.0}  # both legs
    assert closed_loop_fingerprint("cassie") != closed_loop_fingerprint("biped")
    assert spec.key() != TrialSpec(0.0, 0.4, 0.0, 0.85, duration_s=4.0, collect=True, settle_s=1.5).key()


def test_quick_pipeline_on_cassie(tmp_path):
    proc = _quick(tmp_path / "out", tmp_path / "cache", "--robot", "cassie")
    assert proc.returncode == 0, proc.stderr[-3000:]
    record = json.loads((tmp_path / "out" / "characterization_+00.json").read_text())
    assert record["robot"] == "cassie"
    data = load_closed_loop_data(tmp_path / "out" / "closed_loop_+00.json", expected_slope_deg=0.0)
    assert "simulated cassie" in data.provenance.note
    assert abs(data.m_kg - 33.3) < 0.5


def test_convex_subset_starts_at_the_lowest_height_the_robot_steps_in_place_at():
    """Crouched heights where stepping in place falls (as on an incline) have no region: X_cfeas
    spans the heights that have one, from the lowest of them, and holds no tested fall."""
    plan = SweepPlan(heights_m=(0.65, 0.7, 0.75, 0.8, 0.85, 0.9, 0.95, 1.0), n_rays=8, tol=1 / 16)
    tested, borders = [], {}

    def feasible(vx, vy, qz):
        ok = qz >= 0.8 - 1e-9 and _ellipse(vx, vy, qz)
        tested.append((vx, vy, qz, ok))
        return ok

    for h in plan.heights_m:
        for k in range(plan.n_rays):
            borders[(k, h)] = bisect_ray(feasible, plan, k, h)
    assert [borders[(0, h)] < 0 for h in plan.heights_m] == [True, True, True] + [False] * 5
    sub = convex_subset(plan, borders, tested, vertex_heights=(0.65, 0.85, 1.0))
    assert sub.heights_used == (0.8, 0.85, 1.0)
    assert sub.vertices[:, 2].min() == pytest.approx(0.8)
    assert sub.vertices[:, 2].max() == pytest.approx(1.0)
    pts = np.array([t[:3] for t in tested])
    ok = np.array([t[3] for t in tested])
    assert ok[inside_hull(sub.vertices, pts)].all()


def _stepper_in_place():
    """A vSLIP spring and a foot-placement law that puts each foothold under the pelvis."""
    from hcnav.characterize.fit import FootPlacementFit, VslipFit

    spring = VslipFit(m_kg=33.0, l0_m=1.0, K_coeffs=(6000.0, 0.0, 0.0, 0.0), rms_force_n=0.0, samples=0)
    under = FootPlacementFit(A=np.zeros((3, 3)), b=np.zeros(3), r2=(1.0, 1.0, 1.0), half_width_m=0.0, samples=0)
    return spring, under


def test_rollout_on_an_incline_puts_its_footholds_on_the_ground():
    from hcnav.characterize.fit import rollout

    spring, under = _stepper_in_place()
    x0 = np.array([0.0, 0.0, 0.95, 0.0, 0.0, 0.0, 0.0, 0.0])
    flat2 = rollout(x0, np.array([0.0, 0.0]), spring, under, 1.5)
    flat3 = rollout(x0, np.array([0.0, 0.0, 0.0]), spring, under, 1.5)
    assert np.array_equal(flat2, flat3)
    # the same robot on a 0.2 incline, its foot 0.3 m up the ground: the same motion, 0.3 m higher
    z0 = 0.3
    up = rollout(x0 + np.array([0, 0, z0, 0, 0, 0, 0, 0]), np.array([0.0, 0.0, z0]), spring, under, 1.5,
                 ground_slope=0.2)
    assert np.allclose(up[:, 1:3], flat2[:, 1:3], atol=1e-9)
    assert np.allclose(up[:, 3] - z0, flat2[:, 3], atol=1e-9)
    # walking down a 10 deg decline it steps down with the ground: after 2 s its height above the
    # ground is the flat run's (within 0.1 m; footholds left at the first one's height, 0.3 m more)
    slope = math.tan(math.radians(-10.0))
    x_walk = np.array([0.0, 0.0, 0.95, 0.0, 0.4, 0.0, 0.0, 0.0])
    down = rollout(x_walk, np.array([0.0, 0.0, 0.0]), spring, under, 2.0, ground_slope=slope)
    level = rollout(x_walk, np.array([0.0, 0.0, 0.0]), spring, under, 2.0)
    assert np.all(np.isfinite(down))
    assert down[-1, 1] > 1.0   # it walked 1 m and more down the decline
    assert abs((down[-1, 3] - slope * down[-1, 1]) - level[-1, 3]) < 0.1
