"""A minimal WebSocket client for tests of the Foxglove server (RFC 6455 framing, no extensions)."""

import base64
import json
import os
import socket
import struct
import time


class WsClient:
    """Connects with the Foxglove subprotocol; ``recv()`` returns (opcode, payload) of one frame."""

    def __init__(self, port, protocol="foxglove.sdk.v1", timeout_s=5.0):
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=timeout_s)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall((f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
                           f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
                           f"Sec-WebSocket-Protocol: {protocol}\r\n\r\n").encode())
        head = b""
        while b"\r\n\r\n" not in head:
            head += self.sock.recv(1)
        self.status = head.split(b"\r\n")[0].decode()
        self._buf = b""
        self.channels = {}  # advertised channel id -> channel description

    def _read(self, n):
        while len(self._buf) < n:
            chunk = self.sock.recv(65536)
            if not chunk:
                raise ConnectionError("closed")
            self._buf += chunk
        out, self._buf = self._buf[:n], self._buf[n:]
        return out

    def recv(self):
        b0, b1 = self._read(2)
        n = b1 & 0x7F
        if n == 126:
            n = struct.unpack(">H", self._read(2))[0]
        elif n == 127:
            n = struct.unpack(">Q", self._read(8))[0]
        mask = self._read(4) if b1 & 0x80 else None
        data = self._read(n)
        if mask:
            data = bytes(c ^ mask[i % 4] for i, c in enumerate(data))
        return b0 & 0x0F, data

    def send_text(self, text):
        data = text.encode()
        mask = os.urandom(4)
        n = len(data)
        head = bytes([0x81]) + (bytes([0x80 | n]) if n < 126 else bytes([0x80 | 126]) + struct.pack(">H", n))
        self.sock.sendall(head + mask + bytes(c ^ mask[i % 4] for i, c in enumerate(data)))

    def watch(self, seconds):
        """Subscribe to every advertised channel and count messages per topic for ``seconds``."""
        channels, counts = self.channels, {}
        deadline = time.monotonic() + seconds
        self.sock.settimeout(0.2)
        while time.monotonic() < deadline:
            try:
                opcode, data = self.recv()
            except socket.timeout:
                continue
            if opcode == 1:
                doc = json.loads(data)
                if doc.get("op") == "advertise":
                    fresh = [ch for ch in doc["channels"] if ch["id"] not in channels]
                    channels.update({ch["id"]: ch for ch in fresh})
                    if fresh:
                        subs = [{"id": ch["id"], "channelId": ch["id"]} for ch in fresh]
                        self.send_text(json.dumps({"op": "subscribe", "subscriptions": subs}))
            elif opcode == 2 and data[:1] == b"\x01":  # messageData: op, subscription id (u32 LE), ...
                topic = channels[int.from_bytes(data[1:5], "little")]["topic"]
                counts[topic] = counts.get(topic, 0) + 1
        return {ch["topic"]: ch for ch in channels.values()}, counts

    def close(self):
        self.sock.close()
