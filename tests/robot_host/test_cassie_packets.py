"""Cassie's UDP packets: byte-for-byte agreement with golden bytes of the reference library."""

from __future__ import annotations

import copy
import json
import math
import struct
from pathlib import Path

import numpy as np
import pytest

from robot_host import cassie_packets as cp

GOLDEN = Path(__file__).parent / "golden"
CASES = json.loads((GOLDEN / "cassie_golden.json").read_text())["cases"]
LAYOUTS = {"cassie_out_t": cp.CASSIE_OUT, "cassie_user_in_t": cp.CASSIE_USER_IN}


def _f32(value):
    """``value`` with every float rounded to float32, as the wire carries it."""
    if isinstance(value, dict):
        return {k: _f32(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_f32(v) for v in value]
    if isinstance(value, float):
        return float(np.float32(value))
    return value


def test_sizes_match_the_public_definitions():
    assert cp.CASSIE_OUT_SIZE == 697
    assert cp.CASSIE_USER_IN_SIZE == 58
    assert cp.CASSIE_OUT_DATAGRAM_SIZE == 699
    assert cp.CASSIE_USER_IN_DATAGRAM_SIZE == 60
    assert (cp.ROBOT_PORT, cp.CONTROLLER_PORT) == (25000, 25001)
    assert len(cp.CASSIE_OUT.leaf_paths) == 193
    assert cp.CASSIE_USER_IN.leaf_paths[0] == "torque[0]"
    assert cp.CASSIE_USER_IN.leaf_paths[-1] == "telemetry[8]"


def test_every_golden_case_is_present():
    assert sorted(CASES) == ["cassie_out_ramp", "cassie_out_standing", "cassie_out_zero",
                             "cassie_user_in_limits", "cassie_user_in_ramp",
                             "cassie_user_in_standing", "cassie_user_in_zero"]


@pytest.mark.parametrize("case", sorted(CASES))
def test_pack_matches_reference_bytes(case):
    c = CASES[case]
    golden = (GOLDEN / c["file"]).read_bytes()
    layout = LAYOUTS[c["struct"]]
    assert len(golden) == layout.size
    assert layout.pack(c["packed_from"]) == golden


@pytest.mark.parametrize("case", sorted(CASES))
def test_unpack_matches_reference_values(case):
    c = CASES[case]
    golden = (GOLDEN / c["file"]).read_bytes()
    ours = LAYOUTS[c["struct"]].unpack(golden)
    reference = copy.deepcopy(c["unpacked"])
    if c["struct"] == "cassie_out_t":
        # The reference unpack leaves messages[] at zero; the bytes carry them and so do we.
        assert ours["messages"] == c["packed_from"]["messages"]
        reference["messages"] = ours["messages"]
    assert ours == reference
    assert ours == _f32(c["packed_from"])


def test_user_in_layout_is_ten_float32_then_nine_int16():
    value = {"torque": [float(i) - 4.5 for i in range(10)], "telemetry": list(range(-4, 5))}
    data = cp.pack_cassie_user_in(value)
    assert struct.unpack("<10f9h", data) == (*value["torque"], *value["telemetry"])


def test_named_field_lands_at_its_offset():
    value = cp.CASSIE_OUT.zero()
    value["rightLeg"]["kneeDrive"]["position"] = -1.25
    data = cp.pack_cassie_out(value)
    # pelvis 332 bytes, left leg 178, right leg: 3 drives of 30 bytes, then statusWord (2 bytes)
    offset = 332 + 178 + 3 * 30 + 2
    assert struct.unpack_from("<f", data, offset)[0] == -1.25
    assert sum(1 for b in data if b) == 2   # -1.25f = 0x bfa00000: only two non-zero bytes


def _random_payload(layout, rng) -> bytes:
    """Random wire bytes of ``layout``: any integer, finite float32 and 0/1 bools."""
    parts = []
    for kind in layout.leaf_kinds:
        if kind == "bool":
            parts.append(bytes((int(rng.integers(0, 2)),)))
        elif kind == "f32":
            x = np.float32(rng.standard_normal() * 10.0 ** rng.integers(-6, 7))
            parts.append(struct.pack("<f", x))
        else:
            n = struct.calcsize({"i32": "i", "u32": "I", "i16": "h", "u16": "H", "u8": "B"}[kind])
            parts.append(rng.integers(0, 256, size=n, dtype=np.uint8).tobytes())
    return b"".join(parts)


def test_round_trips_of_random_values():
    rng = np.random.default_rng(16)
    for layout in (cp.CASSIE_OUT, cp.CASSIE_USER_IN):
        for _ in range(50):
            raw = _random_payload(layout, rng)
            assert len(raw) == layout.size
            value = layout.unpack(raw)
            assert layout.pack(value) == raw
            assert layout.unpack(layout.pack(value)) == value


def test_datagram_header_round_trip():
    value = cp.CASSIE_USER_IN.zero()
    value["torque"][3] = 2.5
    datagram = cp.frame(bytes((7, 250)), cp.pack_cassie_user_in(value))
    assert len(datagram) == cp.CASSIE_USER_IN_DATAGRAM_SIZE
    header, back = cp.split_datagram(datagram, cp.CASSIE_USER_IN)
    assert header == bytes((7, 250)) and back == value


@pytest.mark.parametrize("layout", [cp.CASSIE_OUT, cp.CASSIE_USER_IN], ids=lambda l: l.name)
@pytest.mark.parametrize("delta", [-1, 1, -2, 2 + 100])
def test_wrong_lengths_are_rejected(layout, delta):
    payload = layout.pack(layout.zero())
    bad = payload + bytes(delta) if delta > 0 else payload[:delta]
    with pytest.raises(cp.CassiePacketError, match=f"{len(bad)} bytes, expected {layout.size}"):
        layout.unpack(bad)
    datagram = cp.frame(b"\x00\x00", bad)
    with pytest.raises(cp.CassiePacketError, match="datagram"):
        cp.split_datagram(datagram, layout)
    # a datagram of the other packet is not taken for this one
    with pytest.raises(cp.CassiePacketError):
        cp.split_datagram(cp.frame(b"\x00\x00", payload), LAYOUTS[
            "cassie_user_in_t" if layout is cp.CASSIE_OUT else "cassie_out_t"])


def test_bad_values_are_rejected_with_the_field_name():
    good = cp.CASSIE_USER_IN.zero()
    bad = copy.deepcopy(good)
    bad["torque"][4] = math.nan
    with pytest.raises(cp.CassiePacketError, match=r"torque\[4\]"):
        cp.pack_cassie_user_in(bad)
    bad = copy.deepcopy(good)
    bad["torque"] = [0.0] * 9
    with pytest.raises(cp.CassiePacketError, match="9 elements, expected 10"):
        cp.pack_cassie_user_in(bad)
    bad = copy.deepcopy(good)
    bad["telemetry"][0] = 40000
    with pytest.raises(cp.CassiePacketError, match=r"telemetry\[0\] = 40000"):
        cp.pack_cassie_user_in(bad)
    with pytest.raises(cp.CassiePacketError, match="missing field telemetry"):
        cp.pack_cassie_user_in({"torque": [0.0] * 10})
    with pytest.raises(cp.CassiePacketError, match="unknown field"):
        cp.pack_cassie_user_in({**good, "mode": 1})
    out = cp.CASSIE_OUT.zero()
    out["pelvis"]["vectorNav"]["orientation"][0] = 1e39
    with pytest.raises(cp.CassiePacketError, match=r"pelvis.vectorNav.orientation\[0\]"):
        cp.pack_cassie_out(out)
    out = cp.CASSIE_OUT.zero()
    out["leftLeg"]["reedSwitchState"] = 2
    with pytest.raises(cp.CassiePacketError, match="reedSwitchState must be a bool"):
        cp.pack_cassie_out(out)


def test_non_finite_floats_on_the_wire_are_rejected():
    data = bytearray(cp.pack_cassie_user_in(cp.CASSIE_USER_IN.zero()))
    struct.pack_into("<f", data, 8, math.inf)
    with pytest.raises(cp.CassiePacketError, match=r"torque\[2\] is not finite"):
        cp.unpack_cassie_user_in(bytes(data))


def test_sequence_tracker_counts_delay_and_loss():
    robot, controller = cp.SequenceTracker(), cp.SequenceTracker()
    header = controller.answer(b"\x00\x00")            # controller's first packet: 1, 0
    assert header == bytes((1, 0))
    for _ in range(300):                                # wraps past 255
        reply = robot.answer(header)
        header = controller.answer(reply)
        assert robot.seq_in_diff == 1 and controller.seq_in_diff == 1
        assert controller.delay == 1                    # the reply loops back our last counter
    assert header[0] == 301 % 256
    robot.answer(bytes(((header[0] + 3) % 256, 0)))     # two controller packets lost
    assert robot.seq_in_diff == 4
    with pytest.raises(cp.CassiePacketError, match="header has 3 bytes"):
        robot.answer(b"\x00\x00\x00")
