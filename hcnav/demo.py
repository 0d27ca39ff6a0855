"""``hcnav demo``: the three hosts over Zenoh on loopback, and what each sees of the others.

Starts robot_host, perception_host and planning_host as separate processes, waits until every
host's liveliness token is visible, prints the live topics (rate, size, latency) and the hosts'
own logs of whom they see, then stops them all.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

from hcnav.operator_tools import alive_hosts, operator_session, topics_main
from hcnav.up import HOST_ORDER, start_hosts, stop_hosts


def demo_main(port_base: int, out_dir: str | None) -> int:
    logs = Path(out_dir) if out_dir else Path(tempfile.mkdtemp(prefix="hcnav-demo-"))
    print(f"hcnav demo: starting {', '.join(HOST_ORDER)} on loopback (ports {port_base}-{port_base + 2})")
    procs = start_hosts(port_base, log_dir=logs)
    try:
        session = operator_session(port_base, None)
        deadline = time.monotonic() + 20.0
        hosts: list[str] = []
        while time.monotonic() < deadline and len(hosts) < 3:
            hosts = alive_hosts(session, "cassie")
            time.sleep(0.2)
        session.close()
        print(f"alive: {', '.join(hosts) or 'none'}")
        if len(hosts) < 3:
            print("hcnav demo: not every host came up; see the logs in " + str(logs), file=sys.stderr)
            return 1
        topics_main("cassie", 3.0, port_base, None, as_json=False)
    finally:
        codes = stop_hosts(procs)
    print("host logs (who sees whom):")
    for host in HOST_ORDER:
        for line in (logs / f"{host}.log").read_text().splitlines():
            if " host " in line and (" alive" in line or " gone" in line):
                print("  " + line)
    print(f"stopped: {codes}; logs in {logs}")
    return 0 if all(c == 0 for c in codes.values()) else 1
