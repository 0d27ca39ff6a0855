"""Over mutual TLS with the shipped access control, only the operator may read or set parameters.

perception_host runs the real daemon path (``run_node``, its shipped secure loopback config); the
operator uses its shipped secure config. The intruder holds a valid certificate of another host
(planning_host) and connects without an access-control section of its own: the receiving host's
ACL drops its queries, so it gets no reply and the value stays what the operator set.
"""

import json
import shutil
import subprocess
import threading
import time
from pathlib import Path

import pytest
import zenoh

from perception_host.perception_node import PerceptionNode
from runtime.params import param_key
from runtime.secure import secure_loopback_config, tls_section
from runtime.zenoh_runtime import open_session, run_node

pytestmark = pytest.mark.serial
REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def certs(tmp_path_factory) -> Path:
    if shutil.which("openssl") is None:
        pytest.fail("openssl not found: the TLS/ACL tests need it to make certificates")
    out = tmp_path_factory.mktemp("param_certs")
    done = subprocess.run(["bash", str(REPO / "scripts" / "make_certs.sh"), str(out)], capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    return out


def _ask(session: zenoh.Session, request: dict, timeout_s: float = 3.0) -> dict | None:
    for reply in session.get(param_key("cassie", "perception_host"), payload=json.dumps(request).encode(),
                             timeout=timeout_s):
        if reply.ok is not None:
            return json.loads(reply.ok.payload.to_bytes())
    return None


def _linked(session: zenoh.Session, timeout_s: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if list(session.info.peers_zid()):
            return True
        time.sleep(0.05)
    return False


def test_only_the_operator_may_query_parameters(certs, port_base):
    node, stop, ready = PerceptionNode(), threading.Event(), threading.Event()
    host = threading.Thread(target=run_node, daemon=True,
                            args=(node, secure_loopback_config("perception_host", port_base, certs), stop, ready))
    host.start()
    operator = intruder = None
    try:
        assert ready.wait(20.0), "perception_host did not start"
        operator = open_session(secure_loopback_config("operator", port_base, certs).zenoh)
        assert _linked(operator)
        reply = None
        deadline = time.monotonic() + 10.0
        while reply is None and time.monotonic() < deadline:
            reply = _ask(operator, {"op": "get", "key": "voxel_max_count"}, 1.0)
        assert reply == {"ok": True, "host": "perception_host", "key": "voxel_max_count", "value": 8192}
        assert _ask(operator, {"op": "set", "key": "voxel_max_count", "value": 100})["ok"]

        def plain_session(cert_name: str) -> zenoh.Session:
            conf = {"mode": "peer", "listen": {"endpoints": []},
                    "connect": {"endpoints": [f"tls/127.0.0.1:{port_base + 1}"]},
                    "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
                    "transport": {"link": {"tls": tls_section(cert_name, certs)}}}
            return zenoh.open(zenoh.Config.from_json5(json.dumps(conf)))

        # the same plain session with the operator's certificate is answered: the refusal below
        # is the host's ACL judging the certificate's name
        as_operator = plain_session("operator")
        try:
            assert _linked(as_operator)
            time.sleep(0.6)
            assert _ask(as_operator, {"op": "get", "key": "voxel_max_count"})["value"] == 100
        finally:
            as_operator.close()
        intruder = plain_session("planning_host")
        assert _linked(intruder), "the intruder's certificate is valid: it gets a link"
        time.sleep(0.6)
        assert _ask(intruder, {"op": "set", "key": "voxel_max_count", "value": 7}, 2.0) is None
        assert _ask(intruder, {"op": "dump"}, 2.0) is None
        assert node.params.voxel_max_count == 100
        assert _ask(operator, {"op": "get", "key": "voxel_max_count"})["value"] == 100
    finally:
        for session in (operator, intruder):
            if session is not None:
                session.close()
        stop.set()
        host.join(10.0)
