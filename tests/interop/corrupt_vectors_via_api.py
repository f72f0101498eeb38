#!/usr/bin/python3
"""Negative test of vectors_via_api.py: it must fail on corrupted vectors and on a server that
answers with nothing.

usage: corrupt_vectors_via_api.py SERVER_BINARY TIMED.json TREE.json

On a few timed_tree cases (real server), each copy changes exactly one thing:
  * one expected translation moved by 10x its tolerance;
  * one expectation dropped (a case's queries and expectations no longer pair up);
  * one query dropped (likewise, the other way).
The runner (vectors_via_api.run_cases, in this process, against one server) must report
exactly one failed case for each, and pass the untouched cases. Then a
stand-in server whose LookupBatch and Apply return empty responses: every case must fail.
"""
import copy
import io
import json
import math
import os
import sys
from concurrent import futures

import grpc

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from ft_proto import pb, pb_grpc  # noqa: E402
import vectors_via_api  # noqa: E402

CASES = 4


class EmptyAnswers(pb_grpc.FrameTreeServicer):
    """Accepts every write; answers every read with an empty response."""

    def PutFrames(self, request, context):
        return pb.PutFramesResponse(revision=1)

    def LookupBatch(self, request, context):
        return pb.LookupBatchResponse(revision=1)

    def Apply(self, request, context):
        return pb.ApplyResponse(revision=1)


def run(runner, cases):
    """vectors_via_api's verdict on `cases`: (passed, failed, the failures it printed)."""
    out = io.StringIO()
    passed, failed, _ = vectors_via_api.run_cases(runner, cases, out)
    return passed, failed, out.getvalue()


def main():
    server_binary, timed_path, tree_path = sys.argv[1:4]
    with open(timed_path) as f:
        timed = json.load(f)["cases"][:CASES]
    with open(tree_path) as f:
        tree = [c for c in json.load(f)["cases"] if c["kind"] == "tree"]

    variants = {}
    d = copy.deepcopy(timed)
    case = d[1]
    k = next(i for i, r in enumerate(case["expected"]["results"]) if "pose" in r)
    bound = case["tol"]["trans_abs"] + case["tol"]["trans_rel"] * math.hypot(
        *case["expected"]["results"][k]["pose"]["t"])
    case["expected"]["results"][k]["pose"]["t"][0] += 10 * bound
    variants["translation"] = d
    d = copy.deepcopy(timed)
    d[2]["expected"]["results"].pop()
    variants["expectation_dropped"] = d
    d = copy.deepcopy(timed)
    d[3]["input"]["queries"].pop()
    variants["query_dropped"] = d

    ok = True
    proc, address = vectors_via_api.start_server(server_binary)
    try:
        if address is None:
            print("server did not start")
            return 1
        runner = vectors_via_api.connect(address)  # each case gets frame names of its own
        passed, failed, out = run(runner, timed)
        if (passed, failed) != (CASES, 0):
            print(f"untouched cases: expected {CASES} passed, got {passed} passed, {failed} "
                  f"failed: {out[-300:]}")
            ok = False
        for name, cases in variants.items():
            passed, failed, out = run(runner, cases)
            if (passed, failed) != (CASES - 1, 1):
                print(f"{name}: expected {CASES - 1} passed and 1 failed, got {passed} passed, "
                      f"{failed} failed: {out[-300:]}")
                ok = False
            else:
                print(f"{name}: rejected as expected: {out.splitlines()[0][:200]}")
        runner.channel.close()
    finally:
        proc.terminate()
        proc.wait(timeout=15)

    server = grpc.server(futures.ThreadPoolExecutor(max_workers=4))
    pb_grpc.add_FrameTreeServicer_to_server(EmptyAnswers(), server)
    port = server.add_insecure_port("127.0.0.1:0")
    server.start()
    try:
        runner = vectors_via_api.connect(f"127.0.0.1:{port}")
        for label, cases in (("timed", timed), ("tree", tree)):
            passed, failed, out = run(runner, cases)
            if (passed, failed) != (0, len(cases)):
                print(f"empty responses ({label}): expected every case to fail, got {passed} "
                      f"passed, {failed} failed")
                ok = False
            else:
                print(f"empty responses ({label}): rejected as expected")
        runner.channel.close()
    finally:
        server.stop(grace=None)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
