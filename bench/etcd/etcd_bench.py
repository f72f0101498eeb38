#!/usr/bin/python3
"""Benchmarks of frametree replicas on a 3-member etcd cluster (all on loopback, started here,
ended by pid):

* lookups: frametree-load's lookup_pair workload: the same unary Lookup on a replica
  (--store=etcd://...) and on the same binary with --store=memory, from one client process,
  alternating run by run (each side first in half of the --repeats pairs); the ratio is the
  median of the pairs' own ratios. A control row runs the same workload between two
  --store=memory servers, which shows how far two equal servers read apart on this machine.
  (--legacy_lookups also runs each side in a frametree-load process of its own.)
* write latency: sequential PutFrames of a 10-frame batch through a replica, p50/p99, beside
  etcd's own Txn latency for the same batch (a Txn comparing one key and putting 11 keys with
  values the size frametree writes), both from this Python client;
* watch delivery: a PutFrames on replica A, the WatchTree event on replica B: p50/p99 from the
  call and from A's acknowledgement.

  bench/etcd/etcd_bench.py --build=build-bench [--repeats=3] [--out=FILE.json]
"""

import argparse
import atexit
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time

import grpc

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.join(HERE, "..", "..")
sys.path.insert(0, os.path.join(ROOT, "tests", "etcd"))
sys.path.insert(0, os.path.join(ROOT, "tests", "interop"))
from etcd_cluster import EtcdCluster, free_port  # noqa: E402
from ft_proto import pb, pb_grpc  # noqa: E402


def etcd_stubs():
    from grpc_tools import protoc
    out = tempfile.mkdtemp(prefix="frametree-etcd-py-")
    atexit.register(shutil.rmtree, out, True)
    if protoc.main(["grpc_tools.protoc", f"-I{os.path.join(ROOT, 'proto')}", f"--python_out={out}",
                    f"--grpc_python_out={out}", "etcd/kv.proto", "etcd/rpc.proto"]) != 0:
        raise RuntimeError("protoc failed on proto/etcd")
    sys.path.insert(0, out)
    from etcd import rpc_pb2, rpc_pb2_grpc
    return rpc_pb2, rpc_pb2_grpc


def pct(values, p):
    v = sorted(values)
    return v[min(len(v) - 1, int(round(p / 100 * (len(v) - 1))))]


class Server:
    def __init__(self, binary, store, *flags):
        self.port = free_port()
        self.proc = subprocess.Popen([binary, f"--listen=127.0.0.1:{self.port}", f"--store={store}",
                                      *flags], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                     text=True)
        self.address = f"127.0.0.1:{self.port}"
        self.stub = pb_grpc.FrameTreeStub(grpc.insecure_channel(self.address))
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            try:
                self.stub.GetStats(pb.GetStatsRequest(), timeout=1)
                return
            except grpc.RpcError:
                time.sleep(0.1)
        raise RuntimeError(f"server with --store={store} did not start")

    def close(self):
        self.proc.kill()
        self.proc.wait()


def upsert(name, x, parent="world"):
    return pb.FrameOperation(upsert=pb.UpsertFrame(
        name=name, parent=parent, kind=pb.FRAME_KIND_STATIC,
        pose=pb.TransformInput(rotation_translation=pb.RotationTranslation(
            rotation=pb.Quaternion(w=1), translation=pb.Vector3(x=x)))))


def lookups(load, target, args):
    with tempfile.NamedTemporaryFile(suffix=".json") as f:
        subprocess.run([load, f"--target={target}", "--workloads=lookup", f"--out={f.name}",
                        f"--duration={args.duration}", "--warmup=300ms", "--repeats=1"],
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                       timeout=300)
        data = json.load(open(f.name))
    rows = data["workloads"]["lookup"] if "workloads" in data else data["lookup"]
    return {r["in_flight"]: r["service"]["calls_per_s"] for r in rows}


def lookup_pair(load, target, baseline, args):
    with tempfile.NamedTemporaryFile(suffix=".json") as f:
        subprocess.run([load, f"--target={target}", f"--baseline_target={baseline}",
                        "--workloads=lookup_pair", f"--out={f.name}", f"--duration={args.duration}",
                        "--warmup=300ms", f"--repeats={args.repeats}"],
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                       timeout=900)
        data = json.load(open(f.name))
    return data["lookup_pair"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--build", default=os.path.join(ROOT, "build-bench"))
    # (absolute paths: the servers and frametree-load are started from here)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--duration", default="1s")
    ap.add_argument("--writes", type=int, default=300)
    ap.add_argument("--out", default="")
    ap.add_argument("--legacy_lookups", action="store_true",
                    help="also the older lookup comparison (one frametree-load process per run)")
    args = ap.parse_args()
    args.build = os.path.abspath(args.build)
    server_bin = os.path.join(args.build, "frametree-server")
    load_bin = os.path.join(args.build, "frametree-load")
    rpc_pb2, rpc_pb2_grpc = etcd_stubs()
    result = {"load_before": open("/proc/loadavg").read().split()[:3]}
    with EtcdCluster(3) as cluster:
        spec = "etcd://" + ",".join(cluster.endpoints) + "/bench"
        a = Server(server_bin, spec)
        b = Server(server_bin, spec)
        m = Server(server_bin, "memory")
        m2 = Server(server_bin, "memory")
        try:
            # ---- lookups: replica vs memory in one client, alternating; memory vs memory
            # ratio: the median of the pairs' own ratios (each pair two runs a second apart);
            # the calls/s are each side's median run.
            for key, target, name in (("lookup", a, "replica"),
                                      ("lookup_control_memory_vs_memory", m2, "memory2")):
                result[key] = [{"in_flight": r["in_flight"],
                                "memory_calls_per_s": r["echo"]["calls_per_s"],
                                f"{name}_calls_per_s": r["service"]["calls_per_s"],
                                "ratio": statistics.median(r["ratio_each_repeat"]),
                                "ratio_each_pair": r["ratio_each_repeat"]}
                               for r in lookup_pair(load_bin, target.address, m.address, args)]
            if args.legacy_lookups:
                # ---- lookups: replica vs memory, alternating
                per = {"memory": [], "replica": []}
                # The order alternates too, so that neither side always runs first.
                for i in range(args.repeats):
                    order = [("memory", m), ("replica", a)]
                    for kind, server in (order if i % 2 == 0 else order[::-1]):
                        per[kind].append(lookups(load_bin, server.address, args))
                rows = []
                for k in sorted(per["memory"][0]):
                    mem = statistics.median(r[k] for r in per["memory"])
                    rep = statistics.median(r[k] for r in per["replica"])
                    rows.append({"in_flight": k, "memory_calls_per_s": mem,
                                 "replica_calls_per_s": rep, "ratio": rep / mem})
                result["lookup_legacy"] = rows

            # ---- write latency: 10 frames per PutFrames through a replica vs etcd's Txn
            a.stub.PutFrames(pb.PutFramesRequest(operations=[
                pb.FrameOperation(upsert=pb.UpsertFrame(name="world"))]), timeout=10)
            ft = []
            for i in range(args.writes):
                ops = [upsert(f"f{k}", i) for k in range(10)]
                t0 = time.perf_counter()
                a.stub.PutFrames(pb.PutFramesRequest(operations=ops), timeout=10)
                ft.append((time.perf_counter() - t0) * 1e3)
            kv = rpc_pb2_grpc.KVStub(grpc.insecure_channel(cluster.endpoints[0]))
            et = []
            for i in range(args.writes):
                txn = rpc_pb2.TxnRequest()
                cmp = txn.compare.add()
                cmp.result, cmp.target, cmp.key = 0, 2, b"/raw/guard"
                cmp.mod_revision = 0 if i == 0 else last
                txn.success.add().request_put.CopyFrom(
                    rpc_pb2.PutRequest(key=b"/raw/guard", value=b"g" * 700))
                for k in range(10):
                    txn.success.add().request_put.CopyFrom(
                        rpc_pb2.PutRequest(key=b"/raw/f/f%d" % k, value=b"r" * 110))
                t0 = time.perf_counter()
                resp = kv.Txn(txn, timeout=10)
                et.append((time.perf_counter() - t0) * 1e3)
                if not resp.succeeded:
                    raise RuntimeError("raw Txn guard failed")
                last = resp.header.revision
            result["write_ms"] = {
                "replica_putframes_10": {"p50": pct(ft, 50), "p99": pct(ft, 99), "n": len(ft)},
                "etcd_txn_10": {"p50": pct(et, 50), "p99": pct(et, 99), "n": len(et)}}

            # ---- watch delivery: commit on A, event on B
            arrivals = {}
            call = b.stub.WatchTree(pb.WatchTreeRequest(start_after_revision=0))

            def watch():
                try:
                    for ev in call:
                        arrivals[ev.revision] = time.perf_counter()
                except grpc.RpcError:
                    pass
            t = threading.Thread(target=watch, daemon=True)
            t.start()
            time.sleep(0.5)
            sends = []
            for i in range(200):
                t0 = time.perf_counter()
                r = a.stub.PutFrames(pb.PutFramesRequest(operations=[upsert("w", i)]), timeout=10)
                sends.append((r.revision, t0, time.perf_counter()))
                time.sleep(0.02)
            deadline = time.monotonic() + 10
            while time.monotonic() < deadline and sends[-1][0] not in arrivals:
                time.sleep(0.05)
            call.cancel()
            from_call = [(arrivals[r] - t0) * 1e3 for r, t0, _ in sends if r in arrivals]
            from_ack = [(arrivals[r] - ta) * 1e3 for r, _, ta in sends if r in arrivals]
            result["watch_delivery_ms"] = {
                "from_call_on_A": {"p50": pct(from_call, 50), "p99": pct(from_call, 99)},
                "after_ack_on_A": {"p50": pct(from_ack, 50), "p99": pct(from_ack, 99)},
                "delivered": len(from_call), "sent": len(sends)}
        finally:
            for s in (a, b, m, m2):
                s.close()
    result["load_after"] = open("/proc/loadavg").read().split()[:3]
    text = json.dumps(result, indent=2)
    if args.out:
        open(args.out, "w").write(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
