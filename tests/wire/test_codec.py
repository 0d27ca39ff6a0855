"""Wire contract: round trips, golden fixtures, strict decoding."""

from pathlib import Path

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import messages as m
from messages.samples import sample_messages
from messages.schema import REGISTRY

GOLDEN = Path(__file__).parent.parent / "golden"
SAMPLES = sample_messages()


def _raw(msg) -> dict:
    return msgpack.unpackb(m.encode(msg, stamp_s=1.0, seq=1, source="t"), raw=False)


def _pack(raw: dict) -> bytes:
    return msgpack.packb(raw, use_bin_type=True)


def test_every_registered_message_has_a_sample_and_a_topic():
    assert set(SAMPLES) == set(REGISTRY)
    carried = {t.message.SCHEMA for t in m.TOPICS.values()}
    assert carried == set(REGISTRY)


@pytest.mark.parametrize("schema", sorted(SAMPLES))
def test_round_trip(schema):
    msg = SAMPLES[schema]
    env = m.decode(m.encode(msg, stamp_s=3.5, seq=42, source="robot_host"), type(msg))
    assert env.body == msg
    assert env.header == m.Header(schema, type(msg).VERSION, 3.5, 42, "robot_host")


@pytest.mark.parametrize("schema", sorted(SAMPLES))
def test_golden_fixture_matches(schema):
    golden = (GOLDEN / f"{schema}.msgpack").read_bytes()
    assert m.encode(SAMPLES[schema], stamp_s=100.25, seq=7, source="golden") == golden, (
        f"wire format of {schema} changed; bump its version and run tests/golden/regen.py")
    assert m.decode(golden).body == SAMPLES[schema]


@pytest.mark.parametrize("schema", sorted(SAMPLES))
def test_truncated_bytes_rejected(schema):
    data = m.encode(SAMPLES[schema], stamp_s=1.0, seq=1, source="t")
    for cut in (1, len(data) // 2, len(data) - 1):
        with pytest.raises(m.DecodeError):
            m.decode(data[:cut])


def test_unknown_schema_and_version_rejected():
    raw = _raw(SAMPLES["hcnav.Goal"])
    raw["h"][1] = 99
    with pytest.raises(m.DecodeError, match="header.version"):
        m.decode(_pack(raw))
    raw["h"][0] = "hcnav.Nope"
    with pytest.raises(m.DecodeError, match="unknown schema"):
        m.decode(_pack(raw))


def test_wrong_type_names_field():
    raw = _raw(SAMPLES["hcnav.WalkCommand"])
    raw["b"]["vx_mps"] = "fast"
    with pytest.raises(m.DecodeError) as info:
        m.decode(_pack(raw))
    assert info.value.field == "vx_mps"


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_scalar_rejected(bad):
    raw = _raw(SAMPLES["hcnav.WalkCommand"])
    raw["b"]["qz_m"] = bad
    with pytest.raises(m.DecodeError) as info:
        m.decode(_pack(raw))
    assert info.value.field == "qz_m"


def test_nan_in_array_rejected_inf_only_where_allowed():
    odom = SAMPLES["hcnav.Odometry"]
    raw = _raw(odom)
    raw["b"]["position_m"]["data"] = np.array([0.0, np.nan, 1.0]).tobytes()
    with pytest.raises(m.DecodeError, match="position_m.*NaN"):
        m.decode(_pack(raw))
    raw["b"]["position_m"]["data"] = np.array([0.0, np.inf, 1.0]).tobytes()
    with pytest.raises(m.DecodeError, match="position_m.*inf"):
        m.decode(_pack(raw))
    grid = SAMPLES["hcnav.MapGrid"]
    assert np.isinf(m.decode(m.encode(grid, stamp_s=0, seq=0, source="t")).body.admissible_height_m).any()


def test_wrong_shape_and_dtype_rejected():
    raw = _raw(SAMPLES["hcnav.Odometry"])
    raw["b"]["position_m"]["shape"] = [1, 3]
    with pytest.raises(m.DecodeError, match="position_m.*shape"):
        m.decode(_pack(raw))
    raw = _raw(SAMPLES["hcnav.Odometry"])
    raw["b"]["position_m"]["dtype"] = "<f4"
    with pytest.raises(m.DecodeError, match="position_m.*dtype"):
        m.decode(_pack(raw))
    raw = _raw(SAMPLES["hcnav.Odometry"])
    raw["b"]["position_m"]["shape"] = [4]
    with pytest.raises(m.DecodeError, match="bytes do not hold"):
        m.decode(_pack(raw))


def test_out_of_range_and_cross_field_rejected():
    raw = _raw(SAMPLES["hcnav.WalkCommand"])
    raw["b"]["qz_m"] = 5.0
    with pytest.raises(m.DecodeError, match="qz_m.*maximum"):
        m.decode(_pack(raw))
    raw = _raw(SAMPLES["hcnav.MapGrid"])
    raw["b"]["cell_class"]["data"] = bytes([1, 2, 3, 7])
    with pytest.raises(m.DecodeError, match="cell_class"):
        m.decode(_pack(raw))
    raw = _raw(SAMPLES["hcnav.Odometry"])
    raw["b"]["orientation_wxyz"]["data"] = np.array([0.5, 0.0, 0.0, 0.0]).tobytes()
    with pytest.raises(m.DecodeError, match="unit quaternion"):
        m.decode(_pack(raw))


def test_voxels_carry_int16_indices_and_their_count_is_checked():
    voxels = SAMPLES["hcnav.MapVoxels"]
    body = _raw(voxels)["b"]
    assert body["index_xyz"]["dtype"] == "<i2" and len(body["index_xyz"]["data"]) == 6 * 3
    assert np.allclose(voxels.centres_m()[0], [0.05, 0.05, 0.55])  # -10 + 100.5 * 0.1, ..., -1 + 15.5 * 0.1
    raw = _raw(voxels)
    raw["b"]["occupied_count"] = 2  # fewer than the three voxels sent
    with pytest.raises(m.DecodeError, match="occupied_count"):
        m.decode(_pack(raw))
    raw = _raw(voxels)
    raw["b"]["index_xyz"]["dtype"] = "<f4"
    with pytest.raises(m.DecodeError, match="index_xyz.*dtype"):
        m.decode(_pack(raw))
    many = np.zeros((m.MAX_VOXELS + 1, 3), dtype=np.int16)
    with pytest.raises(m.EncodeError, match="index_xyz"):
        m.encode(m.MapVoxels(voxels.origin_m, 0.1, many, voxels.nearest_to_m, m.MAX_VOXELS + 1),
                 stamp_s=0, seq=0, source="t")


def test_missing_extra_fields_and_topic_mismatch_rejected():
    raw = _raw(SAMPLES["hcnav.Goal"])
    del raw["b"]["x_m"]
    with pytest.raises(m.DecodeError, match="x_m: missing"):
        m.decode(_pack(raw))
    raw = _raw(SAMPLES["hcnav.Goal"])
    raw["b"]["z_m"] = 1.0
    with pytest.raises(m.DecodeError, match="z_m: unknown field"):
        m.decode(_pack(raw))
    with pytest.raises(m.DecodeError, match="this topic carries"):
        m.decode(m.encode(SAMPLES["hcnav.Goal"], stamp_s=0, seq=0, source="t"), m.WalkCommand)


def test_encode_refuses_invalid_message():
    with pytest.raises(m.EncodeError, match="vx_mps"):
        m.encode(m.WalkCommand(float("nan"), 0.0, 0.9, 0.0), stamp_s=0, seq=0, source="t")
    with pytest.raises(m.EncodeError, match="stamp_s"):
        m.encode(SAMPLES["hcnav.Goal"], stamp_s=float("nan"), seq=0, source="t")


def test_decoded_arrays_are_read_only():
    env = m.decode(m.encode(SAMPLES["hcnav.Odometry"], stamp_s=0, seq=0, source="t"))
    with pytest.raises(ValueError):
        env.body.position_m[0] = 3.0


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=512))
def test_random_bytes_never_escape_decode_error(data):
    try:
        m.decode(data)
    except m.DecodeError:
        pass


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(sorted(SAMPLES)), st.integers(0, 10_000), st.integers(0, 255))
def test_bit_flips_never_escape_decode_error(schema, pos, byte):
    data = bytearray(m.encode(SAMPLES[schema], stamp_s=1.0, seq=1, source="t"))
    data[pos % len(data)] = byte
    try:
        m.decode(bytes(data))
    except m.DecodeError:
        pass


def test_topic_table_keys():
    assert m.topic("control/cmd").key("cassie") == "hcnav/cassie/control/cmd"
    assert m.topic("health").key("r2", host="robot_host") == "hcnav/r2/health/robot_host"
    assert m.alive_key("cassie") == "hcnav/cassie/alive/*"
    with pytest.raises(KeyError):
        m.topic("nope")


def test_a_goal_cancel_round_trips_and_names_no_place():
    cancel = m.decode(m.encode(m.Goal.cancel_current(), stamp_s=1.0, seq=1, source="operator"), m.Goal)
    assert cancel.header.version == 2 and cancel.body.cancel and cancel.body == m.Goal.cancel_current()
    assert m.decode(m.encode(SAMPLES["hcnav.Goal"], stamp_s=1.0, seq=1, source="t")).body.cancel is False
    with pytest.raises(m.EncodeError, match="cancel: a cancel names no goal"):
        m.encode(m.Goal(x_m=4.0, y_m=0.0, cancel=True), stamp_s=1.0, seq=1, source="operator")
    raw = _raw(m.Goal.cancel_current())
    raw["b"]["yaw_rad"] = 0.5
    with pytest.raises(m.DecodeError, match="cancel: a cancel names no goal"):
        m.decode(_pack(raw))
    raw = _raw(m.Goal.cancel_current())
    raw["b"]["cancel"] = 1  # an integer is not a flag
    with pytest.raises(m.DecodeError, match="cancel"):
        m.decode(_pack(raw))
    raw = _raw(SAMPLES["hcnav.Goal"])
    raw["h"][1] = 1  # a version 1 goal (no cancel field) is not this contract
    del raw["b"]["cancel"]
    with pytest.raises(m.DecodeError, match="version 1 is not supported"):
        m.decode(_pack(raw))


def test_the_cancelled_event_kind_is_on_the_wire():
    event = m.Event(m.EventKind.GOAL_CANCELLED, m.Severity.INFO, "goal (4.00, 0.00) cancelled", 3.5)
    env = m.decode(m.encode(event, stamp_s=3.5, seq=1, source="planning_host"), m.Event)
    assert env.header.version == 2 and env.body.kind is m.EventKind.GOAL_CANCELLED
