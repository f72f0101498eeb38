#!/usr/bin/python3
"""Negative test of vectors_via_api.py: it must fail on corrupted vectors and on a server that
answers with nothing.

usage: corrupt_vectors_via_api.py SERVER_BINARY TIMED.json TREE.json WORKDIR

On a few timed_tree cases (real server), each copy changes exactly one thing:
  * one expected translation moved by 10x its tolerance;
  * one expectation dropped (a case's queries and expectations no longer pair up);
  * one query dropped (likewise, the other way).
The runner must report exactly one failed case for each, and pass the untouched cases. Then a
stand-in server whose LookupBatch and Apply return empty responses: every case must fail.
"""
import copy
import json
import math
import os
import subprocess
import sys
from concurrent import futures

import grpc

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from ft_proto import pb, pb_grpc  # noqa: E402

RUNNER = os.path.join(HERE, "vectors_via_api.py")
CASES = 4


def run(*args):
    proc = subprocess.run([sys.executable, RUNNER, *args], capture_output=True, text=True,
                          timeout=120)
    return proc.returncode, proc.stdout + proc.stderr


class EmptyAnswers(pb_grpc.FrameTreeServicer):
    """Accepts every write; answers every read with an empty response."""

    def PutFrames(self, request, context):
        return pb.PutFramesResponse(revision=1)

    def LookupBatch(self, request, context):
        return pb.LookupBatchResponse(revision=1)

    def Apply(self, request, context):
        return pb.ApplyResponse(revision=1)


def main():
    server_binary, timed_path, tree_path, workdir = sys.argv[1:5]
    with open(timed_path) as f:
        timed = json.load(f)
    timed["cases"] = timed["cases"][:CASES]
    with open(tree_path) as f:
        tree = json.load(f)
    tree["cases"] = [c for c in tree["cases"] if c["kind"] == "tree"]

    variants = {}
    d = copy.deepcopy(timed)
    case = d["cases"][1]
    k = next(i for i, r in enumerate(case["expected"]["results"]) if "pose" in r)
    bound = case["tol"]["trans_abs"] + case["tol"]["trans_rel"] * math.hypot(
        *case["expected"]["results"][k]["pose"]["t"])
    case["expected"]["results"][k]["pose"]["t"][0] += 10 * bound
    variants["translation"] = d
    d = copy.deepcopy(timed)
    d["cases"][2]["expected"]["results"].pop()
    variants["expectation_dropped"] = d
    d = copy.deepcopy(timed)
    d["cases"][3]["input"]["queries"].pop()
    variants["query_dropped"] = d

    ok = True

    def write(name, doc):
        path = os.path.join(workdir, f"vectors_via_api_{name}.json")
        with open(path, "w") as f:
            json.dump(doc, f)
        return path

    code, out = run(f"--server-binary={server_binary}", write("untouched", timed))
    if code != 0 or f"{CASES} passed, 0 failed" not in out:
        print(f"untouched cases: expected a pass, got exit {code}: {out[-300:]}")
        ok = False
    for name, doc in variants.items():
        code, out = run(f"--server-binary={server_binary}", write(name, doc))
        want = f"{CASES - 1} passed, 1 failed"
        if code == 0 or want not in out:
            print(f"{name}: expected exit != 0 and '{want}', got exit {code}: {out[-300:]}")
            ok = False
        else:
            print(f"{name}: rejected as expected: {out.splitlines()[0][:200]}")

    server = grpc.server(futures.ThreadPoolExecutor(max_workers=4))
    pb_grpc.add_FrameTreeServicer_to_server(EmptyAnswers(), server)
    port = server.add_insecure_port("127.0.0.1:0")
    server.start()
    try:
        for label, doc in (("timed", timed), ("tree", tree)):
            n = len(doc["cases"])
            code, out = run(f"--server=127.0.0.1:{port}", write(f"empty_{label}", doc))
            want = f"0 passed, {n} failed"
            if code == 0 or want not in out:
                print(f"empty responses ({label}): expected exit != 0 and '{want}', got exit "
                      f"{code}: {out[-300:]}")
                ok = False
            else:
                print(f"empty responses ({label}): rejected as expected")
    finally:
        server.stop(grace=None)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
