"""``hcnav param get|set|dump HOST [KEY [VALUE]]`` on a running host and ``hcnav params dump HOST``
(a parameter file with every default), ``docs/operating.md``; the mechanism is ``runtime.params``."""

from __future__ import annotations

import importlib
import json
import sys

from runtime.params import ParamError, ParamTree, param_key, parse_value, render_json5

# host -> (module, params class, node class): the hosts whose parameters are files and queries.
HOST_PARAMS = {
    "robot_host": ("robot_host.robot_node", "RobotHostParams", "RobotSimNode"),
    "perception_host": ("perception_host.perception_node", "PerceptionHostParams", "PerceptionNode"),
    "planning_host": ("planning_host.planning_node", "PlanningHostParams", "PlanningNode"),
    "ros2_gateway": ("ros2_gateway.node", "GatewayParams", "Ros2GatewayNode"),  # optional (hcnav up --ros2)
}


def _check_host(host: str) -> None:
    if host not in HOST_PARAMS:
        raise ParamError(f"unknown host {host!r}; hosts with parameters: {', '.join(HOST_PARAMS)}")


def host_tree(host: str) -> ParamTree:
    _check_host(host)
    module, params_cls, node_cls = HOST_PARAMS[host]
    mod = importlib.import_module(module)
    return ParamTree.of_class(host, getattr(mod, params_cls), getattr(mod, node_cls))


def dump_file_text(host: str) -> str:
    """The parameter file ``hcnav params dump HOST`` prints (and deploy/params/HOST.json5 holds)."""
    return render_json5(host_tree(host), f"hcnav params dump {host}")


def request(robot: str, host: str, req: dict, port_base: int | None, config: str | None,
            timeout_s: float) -> dict:
    """One parameter request to a running host over Zenoh; ParamError when no host answers."""
    from hcnav.operator_tools import operator_session, wait_for_peers

    _check_host(host)
    session = operator_session(port_base, config)
    try:
        wait_for_peers(session, min(timeout_s, 3.0))
        for reply in session.get(param_key(robot, host), payload=json.dumps(req).encode(), timeout=timeout_s):
            if reply.ok is not None:
                return json.loads(reply.ok.payload.to_bytes())
            raise ParamError(f"{host} replied with an error: {reply.err.payload.to_string()}")
    finally:
        session.close()
    raise ParamError(f"no reply from {host} within {timeout_s:g} s (is it running? hcnav ps)")


def param_main(op: str, host: str, key: str | None, value: str | None, robot: str, port_base: int | None,
               config: str | None, timeout_s: float) -> int:
    """``hcnav param``: 0 done, 1 refused by the host or no reply, 2 bad input."""
    try:
        _check_host(host)
        if op in ("get", "set") and not key:
            raise ParamError(f"param {op} needs a KEY (hcnav param dump {host} lists them)")
        if op == "set" and value is None:
            raise ParamError("param set needs a VALUE (JSON: 0.8, true, '\"zero\"')")
        if op == "dump" and key:
            raise ParamError("param dump takes no KEY (use param get)")
        req: dict = {"op": op}
        if key:
            req["key"] = key
        if op == "set":
            req["value"] = parse_value(value)
    except ParamError as exc:
        print(f"hcnav param {op}: {exc}", file=sys.stderr)
        return 2
    try:
        reply = request(robot, host, req, port_base, config, timeout_s)
    except ParamError as exc:
        print(f"hcnav param {op}: {exc}", file=sys.stderr)
        return 1
    if not reply.get("ok"):
        print(f"hcnav param {op}: {reply.get('error')}", file=sys.stderr)
        return 1
    if op == "dump":
        print(json.dumps(reply["values"], indent=2))
    elif op == "get":
        print(json.dumps(reply["value"]))
    else:
        print(f"{host}: {key} = {json.dumps(reply['value'])} (was {json.dumps(reply['previous'])})")
    return 0


def params_dump_main(host: str) -> int:
    try:
        text = dump_file_text(host)
    except ParamError as exc:
        print(f"hcnav params dump: {exc}", file=sys.stderr)
        return 2
    sys.stdout.write(text)
    return 0
