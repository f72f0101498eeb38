#!/usr/bin/python3
"""The echo server's fan-out (frametree-load --role=echo_server), through its raw gRPC methods:
every Subscribe stream receives every Tick published after it opened, once and in order, on
several connections and fan-out threads; closing the server's stdin ends every stream with
UNAVAILABLE and the server exits 0. Loopback only; every wait is bounded.

  echo_server_test.py FRAMETREE_LOAD_BINARY
"""
import subprocess
import sys
import threading
import time

import grpc

CONNECTIONS = 3
STREAMS_PER_CONNECTION = 4
TICKS = 300
DEADLINE_S = 30


def tick(sequence):
    """A serialized frametree.bench.Tick: field 1, varint."""
    out = b""
    while True:
        low, sequence = sequence & 0x7F, sequence >> 7
        out += bytes([low | (0x80 if sequence else 0)])
        if not sequence:
            return b"\x08" + out


def sequence_of(message):
    value, shift = 0, 0
    for byte in message[1:]:
        value |= (byte & 0x7F) << shift
        shift += 7
    return value


def wait_for(condition, what):
    deadline = time.monotonic() + DEADLINE_S
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.01)


def main():
    server = subprocess.Popen([sys.argv[1], "--role=echo_server", "--watch_fanout_threads=2"],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE)
    try:
        port = int(server.stdout.readline().split()[1])
        ident = lambda b: b  # noqa: E731
        # A distinct channel argument makes a distinct connection.
        channels = [grpc.insecure_channel(f"127.0.0.1:{port}", options=[("frametree.test", i)])
                    for i in range(CONNECTIONS)]
        calls = [c.unary_stream("/frametree.bench.Echo/Subscribe", request_serializer=ident,
                                response_deserializer=ident)(b"")
                 for c in channels for _ in range(STREAMS_PER_CONNECTION)]
        received = [[] for _ in calls]
        ended = [None] * len(calls)

        def read(i):
            try:
                for message in calls[i]:
                    received[i].append(sequence_of(message))
            except grpc.RpcError as e:
                ended[i] = e.code()

        readers = [threading.Thread(target=read, args=(i,)) for i in range(len(calls))]
        for r in readers:
            r.start()
        publish = channels[0].unary_unary("/frametree.bench.Echo/Publish",
                                          request_serializer=ident, response_deserializer=ident)
        # Until every stream is registered (has received a tick), then TICKS more.
        sequence = 0
        deadline = time.monotonic() + DEADLINE_S
        while not all(received):
            if time.monotonic() > deadline:
                raise AssertionError("a Subscribe stream received no tick")
            sequence += 1
            publish(tick(sequence), timeout=DEADLINE_S)
            time.sleep(0.01)
        last = sequence + TICKS
        while sequence < last:
            sequence += 1
            publish(tick(sequence), timeout=DEADLINE_S)
        wait_for(lambda: all(r and r[-1] == last for r in received), "the last tick on every stream")
        for i, r in enumerate(received):
            expected = list(range(r[0], last + 1))
            if r != expected:
                missing = sorted(set(expected) - set(r))[:5]
                raise AssertionError(f"stream {i}: {len(r)} ticks from {r[0]}, expected "
                                     f"{len(expected)} in order (missing e.g. {missing})")
        server.stdin.close()
        for r in readers:
            r.join(DEADLINE_S)
        if any(code != grpc.StatusCode.UNAVAILABLE for code in ended):
            raise AssertionError(f"streams ended with {set(ended)}, expected UNAVAILABLE")
        if server.wait(DEADLINE_S) != 0:
            raise AssertionError(f"echo server exited with {server.returncode}")
        print(f"{len(calls)} streams on {CONNECTIONS} connections: every tick, in order")
    finally:
        if server.poll() is None:
            server.kill()
            server.wait()


if __name__ == "__main__":
    main()
