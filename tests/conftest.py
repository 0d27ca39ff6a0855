"""Shared test set-up: seeded property tests, free loopback ports per test."""

import os
import random
import socket

import pytest
from hypothesis import settings

# Property tests are seeded: the same examples on every run and machine (the "hcnav" profile);
# HCNAV_HYPOTHESIS=explore draws fresh examples (random seed, printed on a failure) to hunt for
# new ones. Per-test @settings (example counts) add to the profile.
settings.register_profile("hcnav", derandomize=True, print_blob=True)
settings.register_profile("explore", derandomize=False, print_blob=True)
settings.load_profile("explore" if os.environ.get("HCNAV_HYPOTHESIS") == "explore" else "hcnav")


def _free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


@pytest.fixture
def port_base() -> int:
    """A base port with three free consecutive loopback ports above it (own ports per test).

    Drawn below Linux's ephemeral range (32768-60999 by default): a port there can be taken as the
    local end of any outgoing connection (another test's, another user's) between this check and
    the host binding it. The draw ignores the test seed (pytest-randomly reseeds ``random``), so
    two runs of the suite at once do not pick the same ports."""
    rng = random.Random()  # seeded from os.urandom, not from the reseeded global generator
    low, high = 20000, 32760
    try:
        with open("/proc/sys/net/ipv4/ip_local_port_range") as f:
            high = max(low + 1000, min(high, int(f.read().split()[0]) - 4))
    except (OSError, ValueError, IndexError):
        pass
    for _ in range(200):
        base = rng.randrange(low, high)
        if all(_free(base + i) for i in range(4)):
            return base
    raise RuntimeError("no free loopback ports")


def _processes() -> dict[int, tuple[int, str]]:
    """pid -> (parent pid, command line) of every live process (from /proc; zombies left out:
    they hold no CPU nor port, their parent reaps them)."""
    found = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as f:
                stat = f.read()
            with open(f"/proc/{entry}/cmdline", "rb") as f:
                cmd = f.read().replace(b"\0", b" ").decode(errors="replace").strip()
        except OSError:
            continue
        fields = stat[stat.rfind(")") + 2:].split()
        if fields[0] != "Z":
            found[int(entry)] = (int(fields[1]), cmd)
    return found


def _ours(root: int, marker: str | None) -> dict[int, str]:
    """Processes below ``root``, and any whose command line names ``marker`` (a test's tmp_path:
    the hosts of ``hcnav run`` carry their config path, and stay findable when their parent was
    killed and they were handed to init)."""
    procs = _processes()
    children: dict[int, list[int]] = {}
    for pid, (ppid, _) in procs.items():
        children.setdefault(ppid, []).append(pid)
    found, todo = {}, list(children.get(root, []))
    while todo:
        pid = todo.pop()
        found[pid] = procs[pid][1]
        todo.extend(children.get(pid, []))
    if marker:
        found.update({pid: cmd for pid, (_, cmd) in procs.items() if marker in cmd and pid != root})
    # the interpreter's own helpers, started once on first use and kept for its lifetime
    return {pid: cmd for pid, cmd in found.items() if not any(h in cmd for h in INTERPRETER_HELPERS)}


INTERPRETER_HELPERS = ("multiprocessing.resource_tracker", "multiprocessing.forkserver")


@pytest.fixture(autouse=True)
def _no_leftover_processes(request):
    """A serial (multi-process) test must leave no process of its own running: a host left over
    would load the machine and hold its ports for the next test, whatever the order. Processes that
    module-scoped fixtures started before the test are not counted; one the test started and left is
    killed and the test fails naming it."""
    if request.node.get_closest_marker("serial") is None:
        yield
        return
    marker = str(request.getfixturevalue("tmp_path")) + os.sep if "tmp_path" in request.fixturenames else None
    before = set(_ours(os.getpid(), marker))
    yield
    import signal
    import time

    deadline = time.monotonic() + 5.0  # hosts told to stop may take a moment to exit
    while True:
        left = {p: c for p, c in _ours(os.getpid(), marker).items() if p not in before}
        if not left or time.monotonic() > deadline:
            break
        time.sleep(0.1)
    for pid in left:
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass
    if left:
        pytest.fail(f"the test left processes running (now killed): {sorted(left.items())}", pytrace=False)
