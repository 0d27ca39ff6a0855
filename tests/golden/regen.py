"""Rewrite the golden wire fixtures: `python tests/golden/regen.py`.

Run only for a deliberate schema change (and bump the message's version); the fixture test fails
on any accidental change of the wire format.
"""

from pathlib import Path

from messages import encode
from messages.samples import sample_messages

HERE = Path(__file__).parent

if __name__ == "__main__":
    for schema, msg in sample_messages().items():
        path = HERE / f"{schema}.msgpack"
        path.write_bytes(encode(msg, stamp_s=100.25, seq=7, source="golden"))
        print(f"wrote {path}")
