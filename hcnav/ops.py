"""What ``hcnav up`` started, seen and stopped from any terminal: ``hcnav ps``, ``down``, ``logs``.

``hcnav up`` writes its state to ``<state dir>/up-<port base>/``:

| file | what |
|---|---|
| `state.json` | the `up` process and each host: pid, its start time (from `/proc`, so a reused pid is never mistaken for a host), command line, log file |
| `logs/<host>.log` | each host's standard output and error, appended across restarts |

The state directory is ``$HCNAV_STATE_DIR`` if set, else ``~/.hcnav``. One ``up`` per port base:
a second one refuses to start while the first's processes live. ``docs/operating.md`` describes
the verbs.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

STATE_VERSION = 1


class OpsError(RuntimeError):
    """An operator verb cannot do what was asked (the message says why and what to do)."""


def state_root() -> Path:
    return Path(os.environ.get("HCNAV_STATE_DIR") or Path.home() / ".hcnav")


def run_dir(port_base: int) -> Path:
    return state_root() / f"up-{port_base}"


@dataclass(frozen=True)
class Proc:
    pid: int
    start_ticks: int  # field 22 of /proc/<pid>/stat: with the pid, names one process for good
    cmd: list[str]
    log: str | None = None


def proc_start_ticks(pid: int) -> int | None:
    """The process's start time in clock ticks since boot, or None when no such process lives."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError, PermissionError):
        return None
    fields = stat[stat.rindex(")") + 2:].split()  # after "pid (comm) "
    return int(fields[19])


def proc_state(p: Proc) -> str:
    """running, sleeping, stopped, zombie, or gone (exited, or the pid now names another process)."""
    try:
        stat = Path(f"/proc/{p.pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return "gone"
    rest = stat[stat.rindex(")") + 2:].split()
    if int(rest[19]) != p.start_ticks:
        return "gone"
    return {"R": "running", "S": "sleeping", "D": "sleeping", "T": "stopped", "t": "stopped",
            "Z": "zombie", "X": "gone"}.get(rest[0], rest[0])


def alive(p: Proc) -> bool:
    return proc_state(p) not in ("gone", "zombie")


def uptime_s(p: Proc) -> float | None:
    if not alive(p):
        return None
    boot_s = float(Path("/proc/uptime").read_text().split()[0])
    return boot_s - p.start_ticks / os.sysconf("SC_CLK_TCK")


def rss_mib(p: Proc) -> float | None:
    try:
        for line in Path(f"/proc/{p.pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except FileNotFoundError:
        return None
    return None


def describe(pid: int, cmd: list[str], log: str | None = None) -> Proc:
    ticks = proc_start_ticks(pid)
    if ticks is None:
        raise OpsError(f"process {pid} ({' '.join(cmd)}) exited before it could be recorded")
    return Proc(pid, ticks, list(cmd), log)


@dataclass(frozen=True)
class UpState:
    port_base: int
    up: Proc
    hosts: dict[str, Proc]
    started_unix: float

    def write(self) -> Path:
        path = run_dir(self.port_base) / "state.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps({"version": STATE_VERSION, "port_base": self.port_base,
                                   "started_unix": self.started_unix, "up": asdict(self.up),
                                   "hosts": {h: asdict(p) for h, p in self.hosts.items()}}, indent=1))
        tmp.replace(path)
        return path

    @staticmethod
    def read(port_base: int) -> "UpState | None":
        path = run_dir(port_base) / "state.json"
        if not path.exists():
            return None
        try:
            raw = json.loads(path.read_text())
            if raw.get("version") != STATE_VERSION:
                raise OpsError(f"{path}: state version {raw.get('version')!r}, this hcnav writes {STATE_VERSION}")
            return UpState(int(raw["port_base"]), Proc(**raw["up"]),
                           {h: Proc(**p) for h, p in raw["hosts"].items()}, float(raw["started_unix"]))
        except (ValueError, KeyError, TypeError) as exc:
            raise OpsError(f"{path} is not an hcnav up state file ({exc}); remove it if no hcnav up runs") from exc

    def live(self) -> dict[str, Proc]:
        every = {"up": self.up, **self.hosts}
        return {name: p for name, p in every.items() if alive(p)}


def all_states() -> list[UpState]:
    states = []
    for path in sorted(state_root().glob("up-*/state.json")):
        try:
            port = int(path.parent.name.removeprefix("up-"))
        except ValueError:
            continue
        state = UpState.read(port)
        if state is not None:
            states.append(state)
    return states


def claim(port_base: int) -> None:
    """Refuse a second ``hcnav up`` on a port base whose processes still live."""
    state = UpState.read(port_base)
    if state is not None and state.live():
        names = ", ".join(f"{n} (pid {p.pid})" for n, p in state.live().items())
        raise OpsError(f"hcnav up on port base {port_base} is already running: {names}; "
                       f"stop it with `hcnav down --port-base {port_base}`")


# -- the verbs ---------------------------------------------------------------------------------------

def _selected(port_base: int | None) -> list[UpState]:
    states = all_states() if port_base is None else [s for s in [UpState.read(port_base)] if s is not None]
    return states


def health_rates(port_base: int, robot: str, listen_s: float) -> dict[str, dict]:
    """Each host's latest Health (rates, overruns, uptime) heard within ``listen_s``; {} if none."""
    import threading

    import zenoh

    import messages as m
    from hcnav.operator_tools import operator_session

    heard: dict[str, dict] = {}
    lock = threading.Lock()

    def on_sample(sample: zenoh.Sample) -> None:
        try:
            env = m.decode(sample.payload.to_bytes(), m.Health)
        except m.DecodeError:
            return
        with lock:
            heard[env.body.host] = {"rates_hz": dict(env.body.rates_hz), "overruns": dict(env.body.overruns)}

    session = operator_session(port_base, None)
    try:
        sub = session.declare_subscriber(m.topic("health").key(robot, host="*"), on_sample)
        time.sleep(listen_s)
        sub.undeclare()
    finally:
        session.close()
    with lock:
        return dict(heard)


def ps_main(port_base: int | None, robot: str = "cassie", listen_s: float = 1.5, as_json: bool = False) -> int:
    states = _selected(port_base)
    if not states:
        where = f"port base {port_base}" if port_base is not None else f"any port base under {state_root()}"
        print(f"no hcnav up found for {where}")
        return 1
    rows = []
    for state in states:
        rates = health_rates(state.port_base, robot, listen_s) if (listen_s > 0 and state.live()) else {}
        for name, p in {"up": state.up, **state.hosts}.items():
            up = uptime_s(p)
            rows.append({"port_base": state.port_base, "name": name, "pid": p.pid, "state": proc_state(p),
                         "uptime_s": None if up is None else round(up, 1), "rss_mib": rss_mib(p) if alive(p) else None,
                         "rates_hz": rates.get(name, {}).get("rates_hz", {}), "log": p.log})
    if as_json:
        print(json.dumps(rows, indent=1))
        return 0
    print(f"{'port':>5} {'name':16} {'pid':>7} {'state':9} {'uptime':>9} {'RSS MiB':>8}  rates (Hz, from health)")
    for r in rows:
        up = "-" if r["uptime_s"] is None else f"{r['uptime_s']:.0f} s"
        rss = "-" if r["rss_mib"] is None else f"{r['rss_mib']:.0f}"
        rates = ", ".join(f"{k} {v:.1f}" for k, v in sorted(r["rates_hz"].items()))
        print(f"{r['port_base']:>5} {r['name']:16} {r['pid']:>7} {r['state']:9} {up:>9} {rss:>8}  {rates or '-'}")
    return 0


def _signal(p: Proc, signum: int) -> None:
    if alive(p):
        try:
            os.kill(p.pid, signum)
        except ProcessLookupError:
            pass


def _wait_gone(procs: list[Proc], timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and any(alive(p) for p in procs):
        time.sleep(0.05)


def down(state: UpState, timeout_s: float = 5.0) -> dict[str, str]:
    """Stop what ``up`` started: SIGTERM to ``up``, which stops its hosts in order; hosts still
    running after ``timeout_s`` (or whose ``up`` is gone) get their own SIGTERM, then SIGKILL
    2 s later. Returns how each ended: ``stopped``, ``killed`` or ``not running``."""
    every = {"up": state.up, **state.hosts}
    ended = {name: "not running" for name, p in every.items() if not alive(p)}
    for p in every.values():
        _signal(p, signal.SIGCONT)  # a paused process cannot act on SIGTERM
    if alive(state.up):
        _signal(state.up, signal.SIGTERM)
        _wait_gone(list(every.values()), timeout_s)
    for p in state.hosts.values():
        _signal(p, signal.SIGTERM)
    _wait_gone(list(every.values()), 2.0)
    for name, p in every.items():
        if name in ended:
            continue
        if alive(p):
            _signal(p, signal.SIGKILL)
            ended[name] = "killed"
        else:
            ended[name] = "stopped"
    _wait_gone(list(every.values()), 2.0)
    left = [f"{n} (pid {p.pid})" for n, p in every.items() if alive(p)]
    if left:
        raise OpsError(f"still running after SIGKILL: {', '.join(left)}")
    (run_dir(state.port_base) / "state.json").unlink(missing_ok=True)
    return ended


def down_main(port_base: int | None, timeout_s: float = 5.0) -> int:
    states = _selected(port_base)
    if not states:
        print("nothing to stop: no hcnav up state found" + (f" for port base {port_base}" if port_base else ""))
        return 0
    code = 0
    for state in states:
        try:
            ended = down(state, timeout_s)
        except OpsError as exc:
            print(f"hcnav down: {exc}", file=sys.stderr)
            code = 1
            continue
        print(f"port base {state.port_base}: " + ", ".join(f"{n} {how}" for n, how in ended.items()))
    return code


def logs_main(host: str, port_base: int | None, follow: bool, lines: int) -> int:
    states = _selected(port_base)
    if not states:
        print("no hcnav up state found: start the hosts with `hcnav up`", file=sys.stderr)
        return 1
    if len(states) > 1:
        print(f"hcnav up runs on several port bases ({', '.join(str(s.port_base) for s in states)}): "
              "choose one with --port-base", file=sys.stderr)
        return 2
    state = states[0]
    if host not in state.hosts:
        print(f"no host {host!r} in this hcnav up; hosts: {', '.join(state.hosts)}", file=sys.stderr)
        return 2
    log = state.hosts[host].log
    if not log or not Path(log).exists():
        print(f"{host} has no log file ({log})", file=sys.stderr)
        return 1
    with open(log, "rb") as f:
        tail = f.read().splitlines()[-lines:] if lines > 0 else []
        for line in tail:
            sys.stdout.write(line.decode(errors="replace") + "\n")
        sys.stdout.flush()
        if not follow:
            return 0
        try:
            while True:
                chunk = f.read()
                if chunk:
                    sys.stdout.write(chunk.decode(errors="replace"))
                    sys.stdout.flush()
                elif not alive(state.hosts[host]):
                    return 0
                else:
                    time.sleep(0.2)
        except KeyboardInterrupt:
            return 0
