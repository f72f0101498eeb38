#!/usr/bin/python3
"""A small scale run (frametree-load --workloads=scale at 1,000 and 2,000 frames, several load
batches each) against the real frametree-server: every phase completes and reports consistent
figures, the workload's own checks (every frame listed and in the snapshot, every lookup found)
pass, its store directories are removed; and a server that refuses the load (--max_frames below
N) ends that size's run with the server's error, which the report marks FAIL. Loopback only;
every phase is bounded by --scale_timeout.

  scale_run_test.py FRAMETREE_LOAD FRAMETREE_SERVER
"""
import json
import math
import os
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
BATCH = 300
WRITES = 20
LOOKUPS = 100


def run_scale(load, server, work, sizes, extra=()):
    out = os.path.join(work, "scale.json")
    cmd = [load, "--workloads=scale", f"--scale_sizes={sizes}", "--repeats=1",
           f"--scale_server={server}", f"--scale_dir={work}", f"--scale_batch={BATCH}",
           f"--scale_writes={WRITES}", f"--scale_lookups={LOOKUPS}", "--scale_settle=0s",
           "--scale_timeout=60s", f"--out={out}", *extra]
    done = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                          timeout=300)
    if done.returncode != 0:
        raise AssertionError(f"frametree-load exited {done.returncode}:\n{done.stderr[-2000:]}")
    with open(out) as f:
        return json.load(f)["scale"], out


def expect(condition, what):
    if not condition:
        raise AssertionError(what)


def check_row(row):
    n = row["frames"]
    expect(row["errors"] == [] and row["repeats_ok"] == 1, f"n={n}: {row['errors']}")
    m = row["median"]
    expect(m["load_batches"] == math.ceil(n / BATCH), f"n={n}: {m['load_batches']} batches")
    expect(m["load_frames_per_s"] > 0 and m["load_s"] > 0, f"n={n}: load {m['load_s']}")
    for key in ("start_empty_s", "restart_s", "stop_s", "list_s", "client_list_s",
                "watch_first_event_s", "store_bytes"):
        expect(m[key] > 0, f"n={n}: {key} = {m[key]}")
    expect(m["watch_snapshot_s"] >= m["watch_first_event_s"], f"n={n}: snapshot before event 1")
    expect(m["watch_snapshot_events"] >= 1 and m["list_pages"] >= 1, f"n={n}: pages/events")
    expect(0 < m["list_largest_reply_bytes"] <= m["list_bytes"], f"n={n}: list bytes")
    # A frame is at least its name, parent and pose on the wire.
    expect(m["list_bytes"] > 20 * n and m["watch_largest_event_bytes"] > 0, f"n={n}: bytes")
    for phase in ("load", "restart"):
        rss, hwm = m[f"{phase}_rss_bytes"], m[f"{phase}_hwm_bytes"]
        expect(0 < rss <= hwm, f"n={n}: {phase} RSS {rss}, peak {hwm}")
    for call, count in (("write", WRITES), ("lookup", LOOKUPS)):
        for phase in ("after_load", "after_restart"):
            k = f"{call}_{phase}"
            expect(m[f"{k}_calls"] == count, f"n={n}: {m[f'{k}_calls']} {k} calls")
            expect(0 < m[f"{k}_p50_us"] <= m[f"{k}_p99_us"] <= m[f"{k}_max_us"],
                   f"n={n}: {k} percentiles")


def main():
    load, server = sys.argv[1], sys.argv[2]
    with tempfile.TemporaryDirectory() as work:
        scale, out = run_scale(load, server, work, "1000,2e3")
        expect([r["frames"] for r in scale["rows"]] == [1000, 2000], "sizes")
        for row in scale["rows"]:
            check_row(row)
        left = [d for d in os.listdir(work) if d.startswith("frametree-scale.")]
        expect(not left, f"store directories left behind: {left}")
        report = subprocess.run(
            ["/usr/bin/python3", os.path.join(HERE, "scale_report.py"), f"--scale={out}",
             f"--out-json={work}/r.json", f"--out-md={work}/r.md"],
            stdout=subprocess.PIPE, text=True, timeout=60, check=True).stdout
        expect("growth 1e3 -> 2e3 <= 2.2x (linear)" in report, report)

        # The server refuses the second batch: the run ends with its error, the report says so.
        scale, out = run_scale(load, server, work, "1000", ["--scale_server_flags=--max_frames=500"])
        row = scale["rows"][0]
        expect(row["repeats_ok"] == 0 and len(row["errors"]) == 1, f"refused load: {row}")
        expect("RESOURCE_EXHAUSTED" in row["errors"][0] and "PutFrames" in row["errors"][0],
               row["errors"][0])
        report = subprocess.run(
            ["/usr/bin/python3", os.path.join(HERE, "scale_report.py"), f"--scale={out}",
             f"--out-json={work}/r.json", f"--out-md={work}/r.md"],
            stdout=subprocess.PIPE, text=True, timeout=60, check=True).stdout
        expect("FAIL run at 1e3 completed" in report, report)
    print("scale run at 1e3 and 2e3: every phase measured; a refused load reported")


if __name__ == "__main__":
    main()
