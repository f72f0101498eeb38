#!/usr/bin/python3
"""Runs the `tree` and `timed_tree` cases of test-vector files through a frametree server's API
(PutFrames in; LookupBatch and Apply out) and checks them with each file's comparison rule.

    vectors_via_api.py --server=127.0.0.1:50051 FILE.json...
    vectors_via_api.py --server-binary=build/frametree-server FILE.json...   (starts its own)

Each case gets its own frame-name prefix ("c<N>/"), so cases never collide. Dynamic frames are
written with a history window of one hour, because the timed vectors span 14 s of stamps and
the server's default window is 10 s. Every query must get exactly one result and have exactly
one expectation (a case without queries fails too). Ends with "N passed, M failed"; exit 1 on
any failure. corrupt_vectors_via_api.py checks that it does fail.
Other case kinds are counted as skipped (they test the core math, see frametree-vectors).
"""

import argparse
import json
import math
import os
import re
import subprocess
import sys

import grpc

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import ft_proto  # noqa: E402
from ft_proto import pb, pb_grpc, pose, timestamp, timestamp_ns  # noqa: E402

HOUR = pb.google_dot_protobuf_dot_duration__pb2.Duration(seconds=3600)


def rot_angle(q_got_wxyz, q_exp_xyzw):
    w, x, y, z = q_got_wxyz
    n = math.sqrt(w * w + x * x + y * y + z * z)
    g = (x / n, y / n, z / n, w / n)
    s = 1.0 if sum(a * b for a, b in zip(g, q_exp_xyzw)) >= 0 else -1.0
    d = math.sqrt(sum((a - s * b) ** 2 for a, b in zip(g, q_exp_xyzw)))
    return 2 * math.asin(min(1.0, d / 2))


def pose_error(transform, expected, tol):
    """None if `transform` (a pb.Transform) matches `expected` within `tol`, else a message."""
    r = transform.rotation
    t = transform.translation
    angle = rot_angle((r.w, r.x, r.y, r.z), expected["q"])
    dist = math.dist((t.x, t.y, t.z), expected["t"])
    t_tol = tol["trans_abs"] + tol["trans_rel"] * math.hypot(*expected["t"])
    if angle > tol["rot_rad"] or dist > t_tol:
        return f"rotation off by {angle:.3g} rad (tol {tol['rot_rad']:.3g}), " \
               f"translation by {dist:.3g} m (tol {t_tol:.3g})"
    return None


def lengths_differ(queries, results, expected):
    """The errors of a case whose queries, answers and expectations do not pair up one to one
    (a response with fewer results, or a damaged file, would otherwise compare nothing)."""
    if len(queries) == len(results) == len(expected) and queries:
        return []
    return [f"{len(queries)} queries, {len(results)} results, {len(expected)} expected"]


class Runner:
    def __init__(self, stub):
        self.stub = stub
        self.index = 0  # the last case's number: its frames are named c<N>/...

    def put(self, prefix, frames):
        ops = []
        for f in frames:
            name = prefix + f["name"]
            parent = prefix + f["parent"] if f["parent"] is not None else ""
            up = pb.UpsertFrame(name=name, parent=parent)
            if f.get("type") == "dynamic":
                up.kind = pb.FRAME_KIND_DYNAMIC
                up.history_window.CopyFrom(HOUR)
                for s in f["samples"]:
                    up.samples.add(stamp=timestamp(s["stamp_ns"]), pose=pose(s["q"], s["t"]))
            else:
                up.kind = pb.FRAME_KIND_STATIC
                up.pose.CopyFrom(pose(f["q"], f["t"]))
            ops.append(pb.FrameOperation(upsert=up))
        self.stub.PutFrames(pb.PutFramesRequest(operations=ops, authority="vectors"), timeout=60)

    def tree_case(self, index, case):
        prefix = f"c{index}/"
        self.put(prefix, case["input"]["frames"])
        queries = case["input"]["queries"]
        batch = pb.LookupBatchRequest(lookups=[
            pb.LookupRequest(target_frame=prefix + q["target"], source_frame=prefix + q["source"])
            for q in queries])
        answers = self.stub.LookupBatch(batch, timeout=60)
        errors = lengths_differ(queries, answers.results, case["expected"]["results"])
        if errors:
            return errors
        for i, (q, result, expected) in enumerate(
                zip(queries, answers.results, case["expected"]["results"])):
            if result.HasField("error"):
                errors.append(f"query {i}: {result.error.message}")
                continue
            e = pose_error(result.response.transform, expected["pose"], case["tol"])
            if e:
                errors.append(f"query {i} ({q['target']} <- {q['source']}): {e}")
            applied = self.stub.Apply(pb.ApplyRequest(
                transform=pb.ComposeTerm(lookup=pb.LookupRequest(
                    target_frame=prefix + q["target"], source_frame=prefix + q["source"])),
                points=q["point"]), timeout=60)
            want = expected["point"]
            if len(applied.points) != len(want):
                errors.append(f"query {i}: Apply returned {len(applied.points)} coordinates "
                              f"for {len(want)}")
                continue
            dist = math.dist(applied.points, want)
            t_tol = case["tol"]["trans_abs"] + case["tol"]["trans_rel"] * math.hypot(*want)
            if dist > t_tol:
                errors.append(f"query {i}: point off by {dist:.3g} m (tol {t_tol:.3g})")
        return errors

    def timed_case(self, index, case):
        prefix = f"c{index}/"
        self.put(prefix, case["input"]["frames"])
        queries = case["input"]["queries"]
        errors = []
        modes = {"at": pb.TIME_MODE_AT, "latest": pb.TIME_MODE_LATEST,
                 "latest_common": pb.TIME_MODE_LATEST_COMMON}
        for method, key in ((pb.INTERPOLATION_SCLERP, "pose"),
                            (pb.INTERPOLATION_SLERP_LERP, "expected_slerp_lerp")):
            lookups = []
            for q in queries:
                req = pb.LookupRequest(target_frame=prefix + q["target"],
                                       source_frame=prefix + q["source"],
                                       mode=modes[q["mode"]], interpolation=method)
                if q["mode"] == "at":
                    req.time.CopyFrom(timestamp(q["time_ns"]))
                lookups.append(req)
            answers = self.stub.LookupBatch(pb.LookupBatchRequest(lookups=lookups), timeout=60)
            mismatch = lengths_differ(queries, answers.results, case["expected"]["results"])
            if mismatch:
                errors.extend(mismatch)
                continue
            for i, (q, result, expected) in enumerate(
                    zip(queries, answers.results, case["expected"]["results"])):
                where = f"query {i} ({q['mode']} {q['target']} <- {q['source']}, {key})"
                if "error" in expected:
                    if not result.HasField("error"):
                        errors.append(f"{where}: expected OUT_OF_RANGE, got a pose")
                        continue
                    if result.error.code != grpc.StatusCode.OUT_OF_RANGE.value[0]:
                        errors.append(f"{where}: expected OUT_OF_RANGE, got {result.error.message}")
                        continue
                    edges = [prefix + e for e in expected["edges"]]
                    if result.error.edge not in edges:
                        errors.append(f"{where}: OUT_OF_RANGE edge '{result.error.edge}' "
                                      f"not in {edges}")
                    if q["mode"] == "latest_common" and (
                            not result.error.HasField("requested_time") or
                            timestamp_ns(result.error.requested_time) != expected["time_used_ns"]):
                        errors.append(f"{where}: time used differs from {expected['time_used_ns']}")
                    continue
                if result.HasField("error"):
                    errors.append(f"{where}: {result.error.message}")
                    continue
                e = pose_error(result.response.transform, expected[key], case["tol"])
                if e:
                    errors.append(f"{where}: {e}")
                if q["mode"] == "latest_common":
                    want = expected["time_used_ns"]
                    got = (timestamp_ns(result.response.time_used)
                           if result.response.HasField("time_used") else None)
                    if got != want:
                        errors.append(f"{where}: time used {got}, expected {want}")
        return errors


def run_cases(runner, cases, out=sys.stdout):
    """Runs the cases through `runner`; prints each failure; returns (passed, failed, skipped)."""
    passed = failed = skipped = 0
    for case in cases:
        runner.index += 1
        kind = case["kind"]
        try:
            if kind == "tree":
                errors = runner.tree_case(runner.index, case)
            elif kind == "timed_tree":
                errors = runner.timed_case(runner.index, case)
            else:
                skipped += 1
                continue
        except grpc.RpcError as e:
            errors = [f"{e.code().name}: {e.details()}"]
        if errors:
            failed += 1
            for e in errors[:5]:
                print(f"FAIL {case['id']}: {e}", file=out)
        else:
            passed += 1
    return passed, failed, skipped


def start_server(binary):
    """Starts `binary` on a free loopback port; returns (process, address or None)."""
    proc = subprocess.Popen([binary, "--listen=127.0.0.1:0", "--store=memory"],
                            stderr=subprocess.PIPE, text=True)
    for line in proc.stderr:
        m = re.search(r"listening on \S+ \(port (\d+)\)", line)
        if m:
            return proc, f"127.0.0.1:{m.group(1)}"
    return proc, None


def connect(address):
    """A Runner on a new channel to `address` (close its .channel before stopping the server:
    the server's graceful stop waits for open connections)."""
    channel = grpc.insecure_channel(address, options=[
        ("grpc.max_receive_message_length", 64 << 20)])
    runner = Runner(pb_grpc.FrameTreeStub(channel))
    runner.channel = channel
    return runner


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--server", help="address of a running server")
    parser.add_argument("--server-binary", help="start this frametree-server on a free port")
    parser.add_argument("files", nargs="+")
    args = parser.parse_args()
    proc = None
    address = args.server
    if args.server_binary:
        proc, address = start_server(args.server_binary)
        if address is None:
            print("server did not start", file=sys.stderr)
            return 1
    if address is None:
        parser.error("give --server or --server-binary")
    passed = failed = skipped = 0
    try:
        runner = connect(address)
        for path in args.files:
            with open(path) as f:
                data = json.load(f)  # Python ints are exact: int64 stamps survive
            p, f_, s = run_cases(runner, data["cases"])
            passed, failed, skipped = passed + p, failed + f_, skipped + s
        runner.channel.close()
    finally:
        if proc is not None:
            proc.terminate()
            proc.wait(timeout=15)
    print(f"{passed} passed, {failed} failed, {skipped} skipped")
    return 1 if failed or passed == 0 else 0


if __name__ == "__main__":
    sys.exit(main())
