"""CI's handful of generated worlds: short worlds of the classes where the robot has to find its way
(rooms joined by doorways at random places, gaps at random offsets, a low ceiling) are run
in-process through ``hcnav eval --worlds`` and must all be reached without a fall or a collision.

The worlds are drawn by ``hcnav worlds`` with a fixed seed, so the files are the same on every
machine (tests/worlds/test_generator.py checks that the generator is deterministic)."""

import json

import pytest

from hcnav.cli import main as hcnav

SEED = 2027
CLASSES = "rooms,gaps,low_ceiling"


@pytest.mark.timeout(3600)  # three runs of up to about a minute simulated each; slow on a loaded machine
def test_a_handful_of_generated_worlds_are_reached(tmp_path):
    worlds, out = tmp_path / "worlds", tmp_path / "eval"
    assert hcnav(["worlds", "--seed", str(SEED), "--count", "3", "--out", str(worlds), "--classes", CLASSES,
                  "--max-length", "7"]) == 0
    code = hcnav(["eval", "--worlds", str(worlds), "--workers", "1", "--out", str(out)])
    rows = json.loads((out / "summary.json").read_text())["worlds"]
    assert len(rows) == 3
    failed = [(r["world"], r["outcome"], r.get("cause")) for r in rows if not r["success"]]
    assert not failed, failed
    assert all(r["falls"] == 0 and r["collisions"] == 0 for r in rows), rows
    assert code == 0
