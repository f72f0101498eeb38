#!/usr/bin/python3
"""frametree.Client beside a raw grpcio stub of the same requests, in one run:

* lookup: ``Client.lookup(target, source)`` calls/s vs the generated stub's ``Lookup`` of the
  same LookupRequest (built once, the stub's best case), one call in flight, on an 8-frame chain
  (leaf to root); target: the Client >= 0.8x the stub.
* apply: ``Client.apply`` of 1e6 points (ndarray (N, 3) float64 in, ndarray out) vs the stub's
  ``Apply`` with the points given as ``ApplyRequest(points=ndarray.ravel())`` and read back with
  ``numpy.fromiter`` (the fastest of the plain protobuf ways measured), points/s; target: the
  Client >= 0.8x the stub.

Each lookup measurement alternates the two sides in blocks of 50 calls (both see the same
machine), ``--repeats`` times; apply alternates whole calls. Medians are reported; the server
is a fresh ``frametree-server --store=memory`` on a free loopback port, ended by its pid. Prints
a table and PASS/FAIL lines, and writes JSON (``--out``: the rows and verdicts that
bench/python/report.py merges, and every run).

  FRAMETREE_BUILD_DIR=build /usr/bin/python3 bench/python/client_bench.py [--build=DIR]
      [--server=BINARY] [--repeats=5] [--seconds=1.0] [--points=1000000] [--quick]
      [--out=bench/results/python_client.json]

It imports the package from ``<build>/python`` (the build assembles it there); scripts/bench
runs it with the other bench/python/*_bench.py (``--build``, ``--server``, ``--out``).
"""

import argparse
import json
import os
import re
import signal
import statistics
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.abspath(os.path.join(HERE, "..", ".."))


def start_server(binary):
    proc = subprocess.Popen([binary, "--listen=127.0.0.1:0", "--store=memory"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 20
    for line in proc.stderr:
        m = re.search(r"\(port (\d+)\)", line)
        if m:
            # Keep draining its log so that the pipe never fills.
            import threading
            threading.Thread(target=lambda: [None for _ in proc.stderr], daemon=True).start()
            return proc, f"127.0.0.1:{m.group(1)}"
        if time.monotonic() > deadline:
            break
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    raise RuntimeError("frametree-server did not start")


def rate(fn, seconds):
    """Calls of fn per second over about `seconds` (at least 3 calls)."""
    n = 0
    t0 = time.perf_counter()
    while True:
        fn()
        n += 1
        elapsed = time.perf_counter() - t0
        if elapsed >= seconds and n >= 3:
            return n / elapsed


def paired_rates(a, b, seconds, block=50):
    """Calls/s of a and of b, measured in alternating blocks of `block` calls for about
    `seconds` each, so that both see the same machine (load that comes and goes)."""
    spent = [0.0, 0.0]
    calls = [0, 0]
    while min(spent) < seconds:
        for i, fn in enumerate((a, b)):
            t0 = time.perf_counter()
            for _ in range(block):
                fn()
            spent[i] += time.perf_counter() - t0
            calls[i] += block
    return calls[0] / spent[0], calls[1] / spent[1]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--build", default=os.environ.get("FRAMETREE_BUILD_DIR",
                                                      os.path.join(REPO, "build")))
    ap.add_argument("--server", help="the frametree-server binary (default: <build>/...)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=1.0, help="per lookup measurement")
    ap.add_argument("--points", type=int, default=1_000_000)
    ap.add_argument("--quick", action="store_true",
                    help="a smoke run: 1 repeat, 0.3 s, 1e5 points (not for BENCHMARKS.md)")
    ap.add_argument("--out", default=os.path.join(REPO, "bench", "results",
                                                  "python_client.json"))
    a = ap.parse_args()
    if a.quick:
        a.repeats, a.seconds, a.points = 1, 0.3, 100_000
    sys.path.insert(0, os.path.join(os.path.abspath(a.build), "python"))
    import grpc
    import numpy as np

    import frametree
    from frametree.v1 import frametree_pb2 as pb
    from frametree.v1 import frametree_pb2_grpc as pb_grpc

    proc, address = start_server(a.server or os.path.join(a.build, "frametree-server"))
    try:
        client = frametree.Client(address, timeout=60)
        chain = ["world"] + [f"link{i}" for i in range(1, 8)]
        batch = frametree.Batch().put_static("world", "", frametree.Transform())
        for parent, name in zip(chain, chain[1:]):
            batch.put_static(name, parent,
                             frametree.Transform.from_rpy(0.1, 0.2, 0.3, (0.1, 0.0, 0.2)))
        client.put_frames(batch)
        target, source = "world", chain[-1]

        channel = grpc.insecure_channel(address, options=[
            ("grpc.max_receive_message_length", 64 << 20)])
        stub = pb_grpc.FrameTreeStub(channel)
        lookup_request = pb.LookupRequest(target_frame=target, source_frame=source,
                                          mode=pb.TIME_MODE_LATEST)
        term = pb.ComposeTerm(lookup=lookup_request)
        points = np.random.default_rng(1).uniform(-10, 10, size=(a.points, 3))

        def raw_lookup():
            stub.Lookup(lookup_request, timeout=60)

        def client_lookup():
            client.lookup(target, source)

        def raw_apply():
            r = stub.Apply(pb.ApplyRequest(transform=term, points=points.ravel()), timeout=60)
            out = np.fromiter(r.points, dtype=np.float64, count=len(r.points)).reshape(-1, 3)
            assert out.shape == points.shape

        def client_apply():
            out = client.apply(frametree.Query(target, source), points).points
            assert out.shape == points.shape

        # The two sides agree (the benchmark compares equal work).
        raw = stub.Apply(pb.ApplyRequest(transform=term, points=points[:10].ravel()))
        np.testing.assert_allclose(np.array(raw.points).reshape(-1, 3),
                                   client.apply(frametree.Query(target, source),
                                                points[:10]).points, rtol=0, atol=0)
        for f in (raw_lookup, client_lookup):  # warm up channels and caches
            rate(f, 0.2)
        runs = {"raw_lookup": [], "client_lookup": [], "raw_apply": [], "client_apply": []}
        for _ in range(a.repeats):
            raw_rate, client_rate = paired_rates(raw_lookup, client_lookup, a.seconds)
            runs["raw_lookup"].append(raw_rate)
            runs["client_lookup"].append(client_rate)
        for _ in range(a.repeats):
            t = time.perf_counter()
            raw_apply()
            runs["raw_apply"].append(a.points / (time.perf_counter() - t))
            t = time.perf_counter()
            client_apply()
            runs["client_apply"].append(a.points / (time.perf_counter() - t))
        channel.close()
        client.close()
    finally:
        os.kill(proc.pid, signal.SIGTERM)
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait()

    med = {k: statistics.median(v) for k, v in runs.items()}
    lookup_ratio = med["client_lookup"] / med["raw_lookup"]
    apply_ratio = med["client_apply"] / med["raw_apply"]
    points = f"{a.points:.0e}".replace("e+0", "e")
    # The schema bench/python/report.py merges (rows and verdicts), with the raw runs.
    results = {
        "bench": "client",
        "rows": [
            {"name": "Client.lookup (8-frame chain)", "us_per_call": 1e6 / med["client_lookup"],
             "calls_per_s": med["client_lookup"]},
            {"name": "raw grpcio stub Lookup, same request", "us_per_call":
             1e6 / med["raw_lookup"], "calls_per_s": med["raw_lookup"]},
            {"name": f"Client.apply, {points} points", "us_per_call":
             1e6 * a.points / med["client_apply"], "calls_per_s": med["client_apply"] / a.points,
             "points_per_s": med["client_apply"]},
            {"name": f"raw grpcio stub Apply, {points} points", "us_per_call":
             1e6 * a.points / med["raw_apply"], "calls_per_s": med["raw_apply"] / a.points,
             "points_per_s": med["raw_apply"]},
        ],
        "verdicts": [
            {"target": "Client.lookup >= 0.8x the raw stub's calls/s", "value": lookup_ratio,
             "pass": lookup_ratio >= 0.8},
            {"target": f"Client.apply of {points} points >= 0.8x the raw stub's points/s",
             "value": apply_ratio, "pass": apply_ratio >= 0.8},
        ],
        "load_average_1m": os.getloadavg()[0],
        "repeats": a.repeats,
        "points": a.points,
        "runs": runs,
        "lookup_ratio": lookup_ratio,
        "apply_ratio": apply_ratio,
    }
    print(f"{'':26}{'Client':>14}{'raw stub':>14}{'ratio':>8}")
    print(f"{'lookup (calls/s)':26}{med['client_lookup']:>14.0f}{med['raw_lookup']:>14.0f}"
          f"{results['lookup_ratio']:>8.2f}")
    print(f"{'apply ' + points + ' pts (points/s)':26}{med['client_apply']:>14.3g}{med['raw_apply']:>14.3g}"
          f"{results['apply_ratio']:>8.2f}")
    for v in results["verdicts"]:
        print(f"{'PASS' if v['pass'] else 'FAIL'} {v['target']}: {v['value']:.2f}x")
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    with open(a.out + ".tmp", "w") as f:
        json.dump(results, f, indent=1)
    os.replace(a.out + ".tmp", a.out)
    return 0  # a missed target is a verdict, not a failure of the run


if __name__ == "__main__":
    sys.exit(main())
