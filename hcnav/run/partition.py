"""A network partition on loopback without root: every link of one host runs through a TCP relay
that can be cut and restored (``hcnav run --fault partition:HOST@T+D``).

The partitioned host listens on a private loopback port and connects to nobody; the relay listens
on the host's public port of the loopback layout and forwards each connection the other hosts (and
the run's supervisor and recorder) open to it. So all of the host's Zenoh links pass the relay.

``cut()`` turns the relay into a black hole, as a pulled cable or a dead switch would: nothing is
forwarded in either direction and connections opened meanwhile are held unanswered; the TCP
connections themselves stay open (no reset), so each Zenoh session notices the partition only when
its lease (1 s in ``deploy/loopback``) runs out without a keep-alive, closes the link and drops the
peer's liveliness token. ``restore()`` forwards again: the held connections are passed on, and
the sessions that gave up reconnect by themselves (Zenoh retries the endpoints it was told to
connect to). No byte is ever dropped or reordered inside a connection: the relay stops reading
while cut, so the kernel's buffers and TCP flow control hold the data back.
"""

from __future__ import annotations

import socket
import threading

CHUNK = 65536


def free_loopback_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (the kernel's choice)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class LinkRelay:
    """Forward ``127.0.0.1:listen_port`` to ``127.0.0.1:target_port``; ``cut`` / ``restore``."""

    def __init__(self, listen_port: int, target_port: int) -> None:
        self.target_port = target_port
        self._open = threading.Event()
        self._open.set()
        self._closed = threading.Event()
        self._lock = threading.Lock()
        self._sockets: set[socket.socket] = set()
        self.connections = 0  # accepted so far
        self.cuts = 0
        self._server = socket.create_server(("127.0.0.1", listen_port), reuse_port=False)
        self._server.settimeout(0.2)
        self._thread = threading.Thread(target=self._accept, name=f"relay:{listen_port}", daemon=True)
        self._thread.start()

    @property
    def port(self) -> int:
        """The port it listens on (the partitioned host's public port)."""
        return self._server.getsockname()[1]

    @property
    def is_cut(self) -> bool:
        return not self._open.is_set()

    def cut(self) -> None:
        self.cuts += 1
        self._open.clear()

    def restore(self) -> None:
        self._open.set()

    def close(self) -> None:
        self._closed.set()
        self._open.set()  # release held pumps so they see the close
        self._server.close()
        with self._lock:
            for s in list(self._sockets):
                _close(s)
            self._sockets.clear()
        self._thread.join(2.0)

    def _track(self, s: socket.socket) -> None:
        with self._lock:
            self._sockets.add(s)

    def _accept(self) -> None:
        while not self._closed.is_set():
            try:
                client, _ = self._server.accept()
            except socket.timeout:
                continue
            except OSError:
                return
            self.connections += 1
            self._track(client)
            threading.Thread(target=self._serve, args=(client,), daemon=True).start()

    def _serve(self, client: socket.socket) -> None:
        self._open.wait()  # a connection opened during a cut waits, unanswered, for the restore
        if self._closed.is_set():
            _close(client)
            return
        try:
            upstream = socket.create_connection(("127.0.0.1", self.target_port), timeout=2.0)
        except OSError:
            _close(client)
            return
        upstream.settimeout(None)
        self._track(upstream)
        for src, dst in ((client, upstream), (upstream, client)):
            threading.Thread(target=self._pump, args=(src, dst), daemon=True).start()

    def _pump(self, src: socket.socket, dst: socket.socket) -> None:
        try:
            while True:
                self._open.wait()  # cut: stop reading; TCP flow control holds the sender back
                data = src.recv(CHUNK)
                if not data:
                    break
                self._open.wait()
                if self._closed.is_set():
                    break
                dst.sendall(data)
        except OSError:
            pass
        finally:
            _close(src)
            _close(dst)
            with self._lock:
                self._sockets.discard(src)
                self._sockets.discard(dst)


def _close(s: socket.socket) -> None:
    try:
        s.shutdown(socket.SHUT_RDWR)
    except OSError:
        pass
    try:
        s.close()
    except OSError:
        pass
