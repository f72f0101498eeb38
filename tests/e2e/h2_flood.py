"""A hostile HTTP/2 client for end-to-end tests: raw frames (python3-h2's hyperframe and hpack)
over one loopback TCP connection, ignoring whatever the server announces (its stream limit
included), as an attacker would. It acknowledges the server's SETTINGS and reads (and drops)
everything the server sends, so that the server is never blocked on a full socket.
"""

import socket
import threading

import hpack
from hyperframe.frame import (HeadersFrame, RstStreamFrame, SettingsFrame,
                              WindowUpdateFrame)

PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n"
CANCEL = 0x8


class Flood:
    """One connection; open_half_open() and open_and_cancel() send streams in batches."""

    def __init__(self, host, port, path="/frametree.v1.FrameTree/Lookup", extra_headers=()):
        self.sock = socket.create_connection((host, port), timeout=30)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.encoder = hpack.Encoder()
        self.headers = [(":method", "POST"), (":scheme", "http"), (":path", path),
                        (":authority", f"{host}:{port}"), ("content-type", "application/grpc"),
                        ("te", "trailers"), *extra_headers]
        self.next_id = 1
        self.received = 0
        self.closed = threading.Event()
        self.sock.sendall(PREFACE + SettingsFrame(0).serialize() +
                          WindowUpdateFrame(0, window_increment=1 << 30).serialize())
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self):
        # Acknowledges SETTINGS frames (found by their header: type 0x4, flags 0) and drops the
        # rest. Frames are parsed only by their 9-byte headers.
        buf = b""
        try:
            while True:
                data = self.sock.recv(1 << 16)
                if not data:
                    break
                self.received += len(data)
                buf += data
                while len(buf) >= 9:
                    length = int.from_bytes(buf[0:3], "big")
                    if len(buf) < 9 + length:
                        break
                    ftype, flags = buf[3], buf[4]
                    if ftype == 0x4 and not flags & 0x1:
                        self.sock.sendall(SettingsFrame(0, flags=["ACK"]).serialize())
                    buf = buf[9 + length:]
        except OSError:
            pass
        self.closed.set()

    def _headers(self, stream_id):
        return HeadersFrame(stream_id, self.encoder.encode(self.headers),
                            flags=["END_HEADERS"]).serialize()

    def open_half_open(self, count, batch=500):
        """`count` streams with headers and no body (never ended by the client)."""
        sent = 0
        while sent < count:
            n = min(batch, count - sent)
            chunk = b"".join(self._headers(self.next_id + 2 * i) for i in range(n))
            self.next_id += 2 * n
            sent += n
            if not self._send(chunk):
                return sent
        return sent

    def open_and_cancel(self, count, batch=500):
        """`count` streams, each opened and at once reset (the rapid-reset pattern)."""
        sent = 0
        while sent < count:
            n = min(batch, count - sent)
            parts = []
            for i in range(n):
                sid = self.next_id + 2 * i
                parts.append(self._headers(sid))
                parts.append(RstStreamFrame(sid, error_code=CANCEL).serialize())
            self.next_id += 2 * n
            sent += n
            if not self._send(b"".join(parts)):
                return sent
        return sent

    def _send(self, data):
        try:
            self.sock.sendall(data)
            return True
        except OSError:
            return False  # the server closed the connection: that bounds the flood too

    def close(self):
        try:
            self.sock.close()
        except OSError:
            pass
        self.reader.join(timeout=10)
