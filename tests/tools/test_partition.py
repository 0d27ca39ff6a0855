"""The loopback link relay behind ``--fault partition:HOST@T+D`` (hcnav.run.partition)."""

import socket
import threading
import time

import pytest

from hcnav.run.partition import LinkRelay, free_loopback_port
from runtime.faults import FaultError, parse_faults


@pytest.fixture
def echo_port():
    """A loopback echo server: what a host would be behind the relay."""
    server = socket.create_server(("127.0.0.1", 0))
    port = server.getsockname()[1]

    def serve(conn):
        with conn:
            while data := conn.recv(4096):
                conn.sendall(data)

    def accept():
        while True:
            try:
                conn, _ = server.accept()
            except OSError:
                return
            threading.Thread(target=serve, args=(conn,), daemon=True).start()

    threading.Thread(target=accept, daemon=True).start()
    yield port
    server.close()


def _recv_exactly(s, n, timeout_s):
    s.settimeout(timeout_s)
    out = b""
    while len(out) < n:
        chunk = s.recv(n - len(out))
        if not chunk:
            break
        out += chunk
    return out


def test_cut_holds_every_byte_back_and_restore_delivers_them_in_order(echo_port):
    relay = LinkRelay(free_loopback_port(), echo_port)
    try:
        port = relay.port
        with socket.create_connection(("127.0.0.1", port)) as s:
            s.sendall(b"before")
            assert _recv_exactly(s, 6, 2.0) == b"before"
            relay.cut()
            s.sendall(b"during")
            s.settimeout(0.5)
            with pytest.raises(socket.timeout):  # a black hole: nothing comes back, no reset either
                s.recv(16)
            with socket.create_connection(("127.0.0.1", port)) as late:  # opened during the cut
                late.sendall(b"late")
                late.settimeout(0.3)
                with pytest.raises(socket.timeout):
                    late.recv(16)
                relay.restore()
                assert _recv_exactly(s, 6, 2.0) == b"during"
                assert _recv_exactly(late, 4, 2.0) == b"late"
        assert relay.cuts == 1 and relay.connections == 2
    finally:
        relay.close()


def test_closing_the_relay_closes_its_connections(echo_port):
    relay = LinkRelay(free_loopback_port(), echo_port)
    port = relay.port
    s = socket.create_connection(("127.0.0.1", port))
    s.sendall(b"x")
    assert _recv_exactly(s, 1, 2.0) == b"x"
    relay.close()
    time.sleep(0.1)
    s.settimeout(2.0)
    assert s.recv(16) == b""  # closed
    s.close()
    with pytest.raises(OSError):
        socket.create_connection(("127.0.0.1", port), timeout=1.0)


def test_partition_specs_parse_and_bad_ones_say_why():
    plan = parse_faults(["partition:planning_host@11+3", "pause:planning_host@20+2"])
    assert [(f.action, f.host, f.at_s, f.duration_s) for f in plan.host_faults] == [
        ("partition", "planning_host", 11.0, 3.0), ("pause", "planning_host", 20.0, 2.0)]
    for bad, words in (("partition:planning_host@11", r"partition:HOST@T\+D"), ("partition:router@1+1", "HOST"),
                       ("partition:robot_host@1+nan", "outside")):
        with pytest.raises(FaultError, match=words):
            parse_faults([bad])
