"""The scenario format's door without a leaf (``leaf = false``)."""

import pytest

from simworld.worlds import ScenarioError, parse_scenario, scenario_solids


def _doc(**door):
    return {"name": "door", "route_m": [[0.0, 0.0]], "goal": {"x_m": 4.0, "y_m": 0.0},
            "map": {"x_range_m": [-1.0, 5.0], "y_range_m": [-2.0, 2.0]},
            "doors": [{"name": "d", "center_m": [2.0, 1.0], "yaw_deg": 0.0, **door}]}


def test_a_door_has_a_leaf_by_default_and_none_with_leaf_false():
    names = {s.name for s in scenario_solids(parse_scenario(_doc(), "a.toml"))}
    assert "world/door/d/leaf" in names
    scenario = parse_scenario(_doc(leaf=False), "b.toml")
    assert scenario.doors[0].leaf is False
    names = {s.name for s in scenario_solids(scenario)}
    assert names == {f"world/door/d/{p}" for p in ("jamb_negative", "jamb_positive", "lintel")}


def test_a_leaf_that_is_not_a_boolean_names_the_field():
    with pytest.raises(ScenarioError, match=r"^c.toml: doors\[0\].leaf: must be true or false, got 'no'"):
        parse_scenario(_doc(leaf="no"), "c.toml")
