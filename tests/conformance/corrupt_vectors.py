#!/usr/bin/env python3
"""Negative test of frametree-vectors: it must fail on corrupted copies of a vectors file.

usage: corrupt_vectors.py RUNNER VECTORS.json WORKDIR

Each copy changes exactly one thing, at a size just above the file's tolerance (so a runner
that ignores the comparison, or one whose tolerance is 10x too loose, is caught):
  * a compose case's expected translation moved by 10x its tolerance;
  * a sclerp case's expected quaternion turned by 10x its rotation tolerance;
  * an unknown case kind;
  * a tree case with one more frame, whose parent never appears (off every query's path).
The runner must exit non-zero and report exactly one failure for each copy, and pass the
untouched file.
"""
import copy
import json
import math
import os
import subprocess
import sys


def run(runner, path):
    proc = subprocess.run([runner, path], capture_output=True, text=True)
    return proc.returncode, proc.stdout


def main():
    runner, vectors, workdir = sys.argv[1:4]
    with open(vectors) as f:
        doc = json.load(f)
    n = len(doc["cases"])

    def first(kind):
        return next(i for i, c in enumerate(doc["cases"]) if c["kind"] == kind)

    variants = {}

    d = copy.deepcopy(doc)
    c = d["cases"][first("compose")]
    tol = c["tol"]
    bound = tol["trans_abs"] + tol["trans_rel"] * math.sqrt(sum(v * v for v in c["expected"]["c"]["t"]))
    c["expected"]["c"]["t"][0] += 10 * bound
    variants["translation"] = d

    d = copy.deepcopy(doc)
    c = d["cases"][first("sclerp")]
    x, y, z, w = c["expected"]["poses"][1]["q"]
    half = 5 * c["tol"]["rot_rad"]  # rotate by 10x the tolerance about z
    cz, sz = math.cos(half), math.sin(half)
    # q * (cos h + k sin h), Hamilton product, [x, y, z, w] order.
    c["expected"]["poses"][1]["q"] = [x * cz + y * sz, y * cz - x * sz, z * cz + w * sz, w * cz - z * sz]
    variants["rotation"] = d

    d = copy.deepcopy(doc)
    d["cases"][0]["kind"] = "no_such_kind"
    variants["unknown_kind"] = d

    d = copy.deepcopy(doc)
    frames = d["cases"][first("tree")]["input"]["frames"]
    frames.append(dict(copy.deepcopy(frames[-1]), name="orphan", parent="no_such_parent"))
    variants["orphan_frame"] = d

    ok = True
    code, out = run(runner, vectors)
    if code != 0 or f"{n} passed, 0 failed" not in out:
        print(f"untouched file: expected a pass, got exit {code}: {out[-300:]}")
        ok = False
    for name, d in variants.items():
        path = os.path.join(workdir, f"vectors_corrupt_{name}.json")
        with open(path, "w") as f:
            json.dump(d, f)
        code, out = run(runner, path)
        want = f"{n - 1} passed, 1 failed"
        if code == 0 or want not in out:
            print(f"{name}: expected exit != 0 and '{want}', got exit {code}: {out[-300:]}")
            ok = False
        else:
            print(f"{name}: rejected as expected: {out.splitlines()[0][:200]}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
