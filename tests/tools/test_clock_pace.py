"""The real-time factor a run over Zenoh reports: the pace kept while the simulation ran."""

import pytest

from hcnav.run.runner import ClockPace

def test_the_pace_leaves_out_the_hosts_start_up_and_shutdown():
    pace = ClockPace()
    wall = 0.0
    for _ in range(40):            # 2 s of start-up: the robot host's clock has not moved
        pace.sample(wall, 0.0)
        wall += 0.05
    sim = 0.0
    for _ in range(600):           # 30 s running at 0.98 of real time, sampled every 50 ms
        sim += 0.98 * 0.05
        pace.sample(wall, sim)
        wall += 0.05
    for _ in range(20):            # 1 s of shutdown: the clock stands
        pace.sample(wall, sim)
        wall += 0.05
    assert pace.factor() == pytest.approx(0.98, abs=1e-9)
    assert sim / wall == pytest.approx(0.887, abs=0.01)   # what counting start-up and shutdown gives

def test_a_pause_while_running_counts_against_the_pace():
    pace = ClockPace()
    pace.sample(1.0, 0.5)
    pace.sample(2.0, 1.5)
    pace.sample(4.0, 1.5)          # paused for 2 s
    pace.sample(5.0, 2.5)
    assert pace.factor() == pytest.approx(2.0 / 4.0)

@pytest.mark.parametrize("samples", [[], [(0.0, 0.0), (1.0, 0.0)], [(1.0, 0.3)], [(1.0, float("nan"))]])
def test_no_pace_without_two_advances(samples):
    pace = ClockPace()
    for wall, sim in samples:
        pace.sample(wall, sim)
    assert pace.factor() is None
