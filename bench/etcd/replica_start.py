#!/usr/bin/python3
"""A new etcd replica's start on a big tree (BENCHMARKS.md, "Scale"): a throwaway etcd 3.4 with
its default limits, replica A loads N frames (world, N/100 groups, their leaves) in PutFrames
batches of 10,000 (each staged: beyond one etcd transaction), then replica B starts on the
prefix; timed from B's exec until it answers a read (it listens once it has loaded), then B lists the whole tree through a
stock grpcio channel (default limits). Prints one JSON line per repeat.

  FRAMETREE_BUILD_DIR=build-bench /usr/bin/python3 bench/etcd/replica_start.py --frames=1e5
"""
import argparse
import json
import os
import sys
import time

import grpc

HERE = os.path.dirname(os.path.abspath(__file__))
for d in ("interop", "e2e", "etcd"):
    sys.path.insert(0, os.path.join(HERE, "..", "..", "tests", d))
from ft_proto import list_all, pb, pb_grpc  # noqa: E402
from ft_e2e import ServerProcess  # noqa: E402
from etcd_cluster import EtcdCluster, free_port  # noqa: E402


def static(name, parent, x):
    return pb.FrameOperation(upsert=pb.UpsertFrame(
        name=name, parent=parent, kind=pb.FRAME_KIND_STATIC,
        pose=pb.TransformInput(rotation_translation=pb.RotationTranslation(
            rotation=pb.Quaternion(w=1), translation=pb.Vector3(x=x)))))


def tree_ops(n):
    """world, then n/100 groups each followed by its leaves: n frames in all."""
    groups = max(1, n // 100)
    ops = [static("world", "", 0)]
    leaves = n - 1 - groups
    for g in range(groups):
        ops.append(static(f"g{g}", "world", g))
        k = leaves // groups + (1 if g < leaves % groups else 0)
        ops.extend(static(f"g{g}_l{j}", f"g{g}", j) for j in range(k))
    return ops


def wait_answering(stub, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            return stub.ListFrames(pb.ListFramesRequest(page_size=1), timeout=5)
        except grpc.RpcError:
            time.sleep(0.01)
    raise RuntimeError("replica did not answer in time")


def run(n, members):
    with EtcdCluster(members) as cluster:
        spec = "--store=etcd://" + ",".join(cluster.endpoints) + f"/ft-start-{os.getpid()}"
        pa = free_port()
        with ServerProcess(spec, listen=f"127.0.0.1:{pa}"):
            a = pb_grpc.FrameTreeStub(grpc.insecure_channel(f"127.0.0.1:{pa}"))
            wait_answering(a, 30)
            ops = tree_ops(n)
            t0 = time.monotonic()
            for i in range(0, len(ops), 10_000):
                a.PutFrames(pb.PutFramesRequest(operations=ops[i:i + 10_000]), timeout=120)
            load_s = time.monotonic() - t0
            pb_port = free_port()
            t0 = time.monotonic()
            # (ServerProcess returns once the server logs that it listens, which it does once
            # the store is loaded; a channel opened before would time gRPC's reconnect backoff.)
            with ServerProcess(spec, listen=f"127.0.0.1:{pb_port}"):
                b = pb_grpc.FrameTreeStub(grpc.insecure_channel(f"127.0.0.1:{pb_port}"))
                first = wait_answering(b, 300)
                start_s = time.monotonic() - t0
                t0 = time.monotonic()
                whole = list_all(b, 300)
                list_s = time.monotonic() - t0
            if len(whole.frames) != n or first.total_size != n:
                raise RuntimeError(f"replica B holds {len(whole.frames)} frames of {n}")
    return {"frames": n, "etcd_members": members, "load_s": round(load_s, 3),
            "replica_start_s": round(start_s, 3), "grpcio_list_s": round(list_s, 3)}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=float, default=1e5)
    ap.add_argument("--members", type=int, default=3)
    ap.add_argument("--repeats", type=int, default=1)
    a = ap.parse_args()
    for _ in range(a.repeats):
        print(json.dumps(run(int(a.frames), a.members)), flush=True)


if __name__ == "__main__":
    main()
