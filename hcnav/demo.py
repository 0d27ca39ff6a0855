"""``hcnav demo``: the main job. The height-constrained-space scenario of the paper (§VIII-B), with
the three hosts as separate processes over Zenoh on loopback.

It is ``hcnav run height_constrained --out out/demo`` (plus ``--port-base``, ``--rtf``, ``--trace``):
the robot walks around the first obstacle, crouches to about 0.72 m under the 1.0 m arch
(admissible height 0.75 m), recovers its height and stops at the goal 8 m ahead. It runs in real
time (``--rtf 1.0``) unless told to slow down (``--rtf 0.3`` when the machine cannot keep up: the
result's ``real_time_factor`` says what was achieved). It prints where the result and plots are.
"""

from __future__ import annotations

from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def demo_main(port_base: int, out_dir: str | None, rtf: float = 1.0, trace: bool = False) -> int:
    from hcnav.run.main import main as run_main

    out = out_dir or str(REPO / "out" / "demo")
    print("hcnav demo: the height-constrained space (paper §VIII-B) with robot_host, perception_host and "
          f"planning_host as three processes over Zenoh on loopback at {rtf:g} x real time; output in {out}",
          flush=True)
    return run_main(["height_constrained", "--out", out, "--port-base", str(port_base), "--rtf", str(rtf)]
                    + (["--trace"] if trace else []))
