"""Python Mirror benchmark: frametree.Mirror.lookup per call (median of repeats, µs) beside
frametree.Client.lookup's calls/s against the same server in the same run, and the variants
that show where the time goes (the engine's lookup through frametree.core, the same Mirror
lookup with the GIL released around the engine's call).

  /usr/bin/python3 bench/python/mirror_bench.py --build=BUILD [--server=BIN] [--quick]
      [--out=FILE.json]

The tree: a chain root ─ f1 ─ … ─ f16 of static frames and a dynamic frame (100 samples) at
its end; lookups are leaf to root (16 or 17 edges). The server listens on a free loopback port
and is ended by its pid. Targets (issue 24): Mirror.lookup <= 3 µs per call and >= 20x
Client.lookup's calls/s.
"""

import argparse
import json
import os
import random
import re
import signal
import statistics
import subprocess
import sys
import time

DEPTH = 16
SAMPLES = 100
T0 = 1_700_000_000_000_000_000


def start_server(binary):
    proc = subprocess.Popen([binary, "--listen=127.0.0.1:0", "--store=memory"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        line = proc.stderr.readline()
        if not line:
            break
        m = re.search(r"\(port (\d+)\)", line)
        if m:
            return proc, f"127.0.0.1:{m.group(1)}"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    raise SystemExit("mirror_bench: frametree-server did not start")


def interleaved(cases, repeats, seed=24):
    """µs per call of each case (name, fn, calls): `repeats` rounds, each running every case
    once in a random order, so that a busy moment of a shared machine falls on all of them;
    the median of each case's runs."""
    rng = random.Random(seed)
    runs = {name: [] for name, _, _ in cases}
    for _ in range(repeats):
        order = list(cases)
        rng.shuffle(order)
        for name, fn, calls in order:
            t = time.perf_counter()
            for _ in range(calls):
                fn()
            runs[name].append((time.perf_counter() - t) / calls * 1e6)
    return {name: (statistics.median(r), r) for name, r in runs.items()}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--build", required=True, help="a build directory with build/python")
    ap.add_argument("--server", help="frametree-server (default: BUILD/frametree-server)")
    ap.add_argument("--quick", action="store_true", help="short runs (a smoke test)")
    ap.add_argument("--out", help="write the results here as JSON")
    args = ap.parse_args()
    sys.path.insert(0, os.path.join(os.path.abspath(args.build), "python"))
    import numpy as np

    import frametree
    from frametree import Transform

    mirror_calls, client_calls, repeats = (20_000, 300, 3) if args.quick else (200_000, 3_000, 7)
    proc, address = start_server(args.server or os.path.join(args.build, "frametree-server"))
    try:
        client = frametree.Client(address)
        client.put_static("f0", "", Transform())
        for i in range(1, DEPTH + 1):
            client.put_static(f"f{i}", f"f{i - 1}",
                              Transform.from_rpy(0.01 * i, -0.02 * i, 0.03 * i, (0.1, 0.2, 0.3)))
        stamps = [T0 + k * 10_000_000 for k in range(SAMPLES)]
        poses = [Transform.from_rpy(0.001 * k, 0.0, 0.002 * k, (0.001 * k, 0.0, 0.0))
                 for k in range(SAMPLES)]
        w = client.put_samples("dyn", f"f{DEPTH}", stamps, poses)
        leaf, at = f"f{DEPTH}", T0 + 505 * 1_000_000 + 3

        mirror = frametree.Mirror(client)
        mirror.wait_for_revision(w.revision, 10.0)
        snapshot = mirror.snapshot()
        assert mirror.lookup("f0", leaf) == client.lookup("f0", leaf)

        m = mirror._m  # the binding itself, for the GIL variants (the same arguments)
        pts = np.random.default_rng(1).normal(size=(1000, 3))
        names = {
            "core": "core.Snapshot.lookup (leaf to root, latest)",
            "mirror": "Mirror.lookup (leaf to root, latest)",
            "nogil": "Mirror binding, GIL released around the engine's lookup",
            "gil": "Mirror binding, GIL held (the same call as Mirror.lookup)",
            "at": "Mirror.lookup at a time (ScLERP, 17 edges)",
            "apply": "Mirror.apply of 1000 points",
            "client": "Client.lookup (leaf to root, latest; unary RPC)",
        }
        cases = [
            (names["core"], lambda: snapshot.lookup("f0", leaf), mirror_calls),
            (names["mirror"], lambda: mirror.lookup("f0", leaf), mirror_calls),
            (names["nogil"],
             lambda: m.lookup_nogil("f0", leaf, None, "sclerp", False, 0, None, None),
             mirror_calls),
            (names["gil"], lambda: m.lookup("f0", leaf, None, "sclerp", False, 0, None, None),
             mirror_calls),
            (names["at"], lambda: mirror.lookup("f0", "dyn", at), mirror_calls),
            (names["apply"], lambda: mirror.apply(("f0", leaf), pts),
             max(mirror_calls // 100, 100)),
            (names["client"], lambda: client.lookup("f0", leaf), client_calls),
        ]
        measured = interleaved(cases, repeats)
        rows = []
        for name, _, calls in cases:
            median, runs = measured[name]
            rows.append({"name": name, "us_per_call": median, "calls_per_s": 1e6 / median,
                         "runs_us": runs, "calls": calls})
            print(f"{name:<58} {median:9.3f} µs/call  {1e6 / median:12.0f} calls/s", flush=True)
        mirror_us = measured[names["mirror"]][0]
        client_us = measured[names["client"]][0]
        ratio = client_us / mirror_us
        gil, nogil = measured[names["gil"]][0], measured[names["nogil"]][0]
        print(f"GIL released / held: {nogil / gil:.3f} (the Mirror keeps the GIL for lookups)")
        verdicts = [
            {"target": "Mirror.lookup <= 3 µs per call", "value": mirror_us, "pass": mirror_us <= 3.0},
            {"target": "Mirror.lookup >= 20x Client.lookup calls/s", "value": ratio,
             "pass": ratio >= 20.0},
        ]
        for v in verdicts:
            print(f"{'PASS' if v['pass'] else 'FAIL'} {v['target']}: {v['value']:.3g}")
        mirror.close()
        client.close()
    finally:
        os.kill(proc.pid, signal.SIGTERM)
        proc.wait()
    if args.out:
        with open(args.out, "w", encoding="utf-8") as f:
            json.dump({"bench": "python_mirror", "rows": rows, "verdicts": verdicts,
                       "mirror_to_client_ratio": ratio, "gil_released_to_held": nogil / gil,
                       "quick": args.quick}, f, indent=1)


if __name__ == "__main__":
    main()
