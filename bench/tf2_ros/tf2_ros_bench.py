#!/usr/bin/env python3
"""tf2's networked path on loopback: a ROS master, one node serving a tf2_ros::Buffer through a
BufferServer, and 1 or more client processes calling BufferClient::lookupTransform in a loop
(tf2_ros_bench, built from this directory). Writes one JSON document:

  {"clients": {"1": {"lookups_per_s": ..., "p50_us": ..., "p99_us": ..., "each_repeat": [...]},
               "4": {...}}}

lookups_per_s is the median over repeats of the total over client processes; p50_us the median
of the clients' p50s, p99_us the largest client p99, both from the median repeat.
Every process is started here, on loopback, and ended by pid; every wait is bounded.

  /usr/bin/python3 bench/tf2_ros/tf2_ros_bench.py --binary=build-bench/bench/tf2_ros/tf2_ros_bench \
      --out=tf2_ros.json [--duration=1 --warmup=0.3 --repeats=3 --clients=1,4]
"""

import argparse
import json
import os
import select
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import time
import xmlrpc.client


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_master(uri, deadline):
    proxy = xmlrpc.client.ServerProxy(uri)
    while time.monotonic() < deadline:
        try:
            code, _, _ = proxy.getSystemState("/frametree_bench")
            if code == 1:
                return True
        except OSError:
            pass
        time.sleep(0.1)
    return False


def stop(proc):
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)


def run_clients(binary, env, n, duration, warmup):
    procs = [subprocess.Popen([binary, "lookups", str(duration), str(warmup)], env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(n)]
    results = []
    for p in procs:
        try:
            out, err = p.communicate(timeout=60 + duration + warmup)
        except subprocess.TimeoutExpired:
            p.kill()
            out, err = p.communicate(timeout=10)
        if p.returncode != 0:
            raise RuntimeError(f"tf2_ros_bench lookups exited {p.returncode}: {err.strip()}")
        results.append(json.loads(out.strip().splitlines()[-1]))
    return {"lookups_per_s": sum(r["lookups"] / r["seconds"] for r in results),
            "p50_us": statistics.median(r["p50_us"] for r in results),
            "p99_us": max(r["p99_us"] for r in results)}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--binary", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--duration", type=float, default=1.0)
    ap.add_argument("--warmup", type=float, default=0.3)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--clients", default="1,4")
    a = ap.parse_args()
    if not shutil.which("rosmaster"):
        sys.exit("tf2_ros_bench.py: rosmaster not found (Debian ros-core)")

    home = tempfile.mkdtemp(prefix="frametree-tf2-ros.")
    port = free_port()
    env = dict(os.environ, ROS_MASTER_URI=f"http://127.0.0.1:{port}", ROS_IP="127.0.0.1",
               ROS_HOME=home, ROS_LOG_DIR=home)
    master = subprocess.Popen(["rosmaster", "--core", "-p", str(port)], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    server = None
    try:
        if not wait_master(env["ROS_MASTER_URI"], time.monotonic() + 30):
            sys.exit("tf2_ros_bench.py: the ROS master did not come up within 30 s")
        server = subprocess.Popen([a.binary, "serve"], env=env, stdin=subprocess.PIPE,
                                  stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + 30
        ready = b""
        while b"ready" not in ready and time.monotonic() < deadline and server.poll() is None:
            if select.select([server.stdout], [], [], 0.1)[0]:
                ready += os.read(server.stdout.fileno(), 4096)
        if b"ready" not in ready:
            sys.exit("tf2_ros_bench.py: the BufferServer node was not ready within 30 s")
        doc = {"clients": {}}
        for n in [int(c) for c in a.clients.split(",")]:
            runs = [run_clients(a.binary, env, n, a.duration, a.warmup) for _ in range(a.repeats)]
            runs.sort(key=lambda r: r["lookups_per_s"])
            mid = runs[len(runs) // 2]
            doc["clients"][str(n)] = dict(mid, each_repeat=[r["lookups_per_s"] for r in runs])
            print(f"tf2_ros: {n} client(s): {mid['lookups_per_s']:.0f} lookups/s, "
                  f"p50 {mid['p50_us']:.0f} us, p99 {mid['p99_us']:.0f} us", file=sys.stderr)
        with open(a.out, "w") as f:
            json.dump(doc, f, indent=1)
            f.write("\n")
    finally:
        if server is not None:
            server.stdin.close()
            stop(server)
        stop(master)
        shutil.rmtree(home, ignore_errors=True)


if __name__ == "__main__":
    main()
