"""End-to-end: one hostile HTTP/2 connection (raw frames, tests/e2e/h2_flood.py) against the
real frametree-server with --auth_file: 20,000 half-open streams on one connection, then 5
rounds of 50,000 opened-and-reset streams (the rapid-reset pattern), while another client (a
process of its own) keeps looking up.

Bounds checked (README, "Server flags"): the half-open streams add less than 128 MiB above idle
and the server closes that connection (--max_concurrent_streams); once the rounds are over the
resident size comes back within 128 MiB of idle (the server trims freed memory); the server
stays up and answers. The other client's Lookups are printed (p99: 7-24 ms in quiet runs here)
and asserted loosely, as the suite runs beside other tests on a loaded machine: p99 under
200 ms, at most 1% of them failed. While gRPC 1.51 works through the reset streams its resident
size still peaks above the bound, and a few of the other client's calls can wait seconds: the
test prints the peak and the failures."""

import hashlib
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
import unittest

import grpc

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "interop"))
from ft_proto import pb, pb_grpc  # noqa: E402
from ft_e2e import ServerProcess  # noqa: E402
from h2_flood import Flood  # noqa: E402

MIB = 1 << 20
BOUND = 128 * MIB
TOKEN = "tok-flood-reader-7c1d"


# The other client: Lookups until its stdin closes, then their latencies as JSON.
LOOKER = r"""
import json, sys, threading, time
import grpc
from ft_proto import pb, pb_grpc
address, token = sys.argv[1], sys.argv[2]
stub = pb_grpc.FrameTreeStub(grpc.insecure_channel(address))
metadata = (("authorization", "Bearer " + token),)
request = pb.LookupRequest(target_frame="world", source_frame="world")
latencies, failures, done = [], [], threading.Event()
threading.Thread(target=lambda: (sys.stdin.read(), done.set()), daemon=True).start()
while not done.is_set():
    start = time.monotonic()
    try:
        stub.Lookup(request, metadata=metadata, timeout=10)
    except grpc.RpcError as e:
        failures.append(e.code().name)
    latencies.append(time.monotonic() - start)
print(json.dumps({"latencies": latencies, "failures": failures}))
"""


def resident_bytes(pid):
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    raise RuntimeError("no VmRSS")


class FloodTest(unittest.TestCase):
    def test_one_connection_cannot_take_the_servers_memory(self):
        with tempfile.TemporaryDirectory() as d:
            auth = os.path.join(d, "auth.txt")
            with open(auth, "w") as f:
                f.write(f"sha256:{hashlib.sha256(TOKEN.encode()).hexdigest()} reader admin\n")
            metadata = (("authorization", f"Bearer {TOKEN}"),)
            with ServerProcess(f"--auth_file={auth}") as server:
                pid = server.proc.pid
                channel = grpc.insecure_channel(server.address)
                stub = pb_grpc.FrameTreeStub(channel)
                stub.PutFrames(pb.PutFramesRequest(operations=[
                    pb.FrameOperation(upsert=pb.UpsertFrame(name="world"))]),
                    metadata=metadata, timeout=10)
                lookup = pb.LookupRequest(target_frame="world", source_frame="world")
                for _ in range(200):
                    stub.Lookup(lookup, metadata=metadata, timeout=10)
                idle = resident_bytes(pid)
                # The other client runs in a process of its own, so that the flood's sending
                # (this process) does not delay it; it stops when its stdin closes.
                looker = subprocess.Popen(
                    [sys.executable, "-c", LOOKER, server.address, TOKEN],
                    stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                    env={**os.environ, "PYTHONPATH": os.path.dirname(os.path.abspath(__file__))
                         + os.pathsep + os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                                     "..", "interop")})
                stop = threading.Event()
                peak = [idle]

                def sampler():
                    while not stop.is_set():
                        peak[0] = max(peak[0], resident_bytes(pid))
                        time.sleep(0.02)

                threads = [threading.Thread(target=sampler)]
                for t in threads:
                    t.start()
                try:
                    auth_header = (("authorization", f"Bearer {TOKEN}"),)
                    half_open = Flood("127.0.0.1", server.port, extra_headers=auth_header)
                    half_open.open_half_open(20_000)
                    # The server refuses streams past its limit and then drops the connection.
                    closed = half_open.closed.wait(timeout=30)
                    after_half_open = resident_bytes(pid)
                    for _ in range(5):
                        rapid = Flood("127.0.0.1", server.port, extra_headers=auth_header)
                        rapid.open_and_cancel(50_000)
                        rapid.close()
                    half_open.close()
                finally:
                    stop.set()
                    for t in threads:
                        t.join(timeout=30)
                    out, _ = looker.communicate(input="", timeout=60)
                result = json.loads(out)
                latencies, failures = result["latencies"], result["failures"]
                # The memory comes back (before: 0.5-1.8 GiB still held long after).
                deadline = time.monotonic() + 60
                while resident_bytes(pid) > idle + BOUND and time.monotonic() < deadline:
                    time.sleep(0.1)
                settled = resident_bytes(pid)
                self.assertIsNone(server.proc.poll(), "the server died")
                stub.Lookup(lookup, metadata=metadata, timeout=10)
                channel.close()
                self.assertEqual(server.stop(), 0, "".join(server.log))
            latencies.sort()
            p99 = latencies[int(len(latencies) * 0.99)]
            report = (f"idle {idle / MIB:.0f} MiB, after half-open +{(after_half_open - idle) / MIB:.0f}"
                      f" MiB, peak +{(peak[0] - idle) / MIB:.0f} MiB, settled "
                      f"+{(settled - idle) / MIB:.0f} MiB; {len(latencies)} lookups, "
                      f"p99 {p99 * 1000:.1f} ms, failures {sorted(set(failures))} x{len(failures)}")
            print(report, file=sys.stderr)
            self.assertTrue(closed, "the server kept the connection that opened 20,000 streams")
            self.assertLess(after_half_open - idle, BOUND, report)
            self.assertLess(settled - idle, BOUND, report)
            self.assertLessEqual(len(failures), len(latencies) // 100, report)
            self.assertLess(p99, 0.200, report)


if __name__ == "__main__":
    unittest.main()
