#!/usr/bin/env python3
"""Merges one scripts/bench run into bench/results/latest.json and a markdown table.

Inputs: frametree-load's JSON, core_bench's and tree_bench's Google Benchmark JSON, the text of
`tree_bench --memory`, and a few facts about the machine. Every target is listed, met or not; a
figure that could not be measured in this run says so instead of a number.
Only the Python standard library is used.
"""
import argparse
import json
import re
import statistics
import sys


def load_json(path):
    if not path:
        return None
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def bench_rows(doc):
    """Google Benchmark JSON -> {name: row}, keeping only the fields the report uses."""
    rows = {}
    if not doc:
        return rows
    for b in doc.get("benchmarks", []):
        if b.get("run_type", "iteration") != "iteration":
            continue
        row = {k: b[k] for k in ("name", "real_time", "cpu_time", "time_unit",
                                 "items_per_second", "iterations") if k in b}
        for k, v in b.items():
            if k.endswith("_per_s"):
                row[k] = v
        rows[b["name"]] = row
    return rows


def repetition_rates(doc, pattern):
    """The rate (see rate()) of each repetition of the benchmark whose name matches."""
    rx = re.compile(pattern)
    return [rate(b) for b in (doc or {}).get("benchmarks", [])
            if b.get("run_type", "iteration") == "iteration" and rx.search(b["name"])]


def find(rows, pattern):
    """The first benchmark whose name matches the regex `pattern`."""
    rx = re.compile(pattern)
    for name, row in rows.items():
        if rx.search(name):
            return row
    return None


def rate(row):
    """Items per second of a benchmark row (or 1/cpu time when it counts no items)."""
    if row is None:
        return None
    if row.get("items_per_second"):
        return row["items_per_second"]
    scale = {"ns": 1e-9, "us": 1e-6, "ms": 1e-3, "s": 1.0}[row.get("time_unit", "ns")]
    return 1.0 / (row["cpu_time"] * scale)


def fmt(x, digits=3):
    if x is None:
        return "not measured"
    if isinstance(x, str):
        return x
    if abs(x) >= 1e6:
        return f"{x / 1e6:.2f}M"
    if abs(x) >= 1e4:
        return f"{x / 1e3:.1f}k"
    if abs(x) >= 100:
        return f"{x:.0f}"
    return f"{x:.{digits}g}"


class Targets:
    def __init__(self):
        self.rows = []

    def add(self, area, target, measured, baseline, value, limit, kind, note=""):
        """kind: 'max' (value <= limit), 'min' (value >= limit), or None (reported only)."""
        if value is None:
            met = None
        elif kind == "max":
            met = value <= limit
        elif kind == "min":
            met = value >= limit
        else:
            met = None
        self.rows.append({"area": area, "target": target, "measured": measured,
                          "baseline": baseline, "value": value, "limit": limit,
                          "kind": kind, "met": met, "note": note})


def core_targets(t, rows):
    area = "core (core_bench)"
    if not rows:
        for name in ("compose <= 1.2x Eigen Quaterniond+Vector3d time",
                     "apply 1e6 points >= 0.9x Isometry3d points/s",
                     "one-point apply <= 2x Isometry3d time"):
            t.add(area, name, None, None, None, None, None, "core_bench did not run")
        return
    ours, eig = find(rows, r"^BM_Compose_DualQuaternion$"), find(rows, r"^BM_Compose_EigenQuaternionVector$")
    v = rate(eig) / rate(ours) if ours and eig else None
    t.add(area, "compose <= 1.2x Eigen Quaterniond+Vector3d time",
          f"{fmt(rate(ours))} composes/s", f"{fmt(rate(eig))}/s", v, 1.2, "max")
    # Against the fastest of core_bench's Isometry3d forms (the strictest baseline).
    ours = find(rows, r"^BM_ApplyPoints1e6_DualQuaternion")
    variants = [r for n, r in rows.items() if n.startswith("BM_ApplyPoints1e6_EigenIsometry")]
    best = max(variants, key=rate) if variants else None
    v = rate(ours) / rate(best) if ours and best else None
    note = ""
    if best is not None and ours is not None:
        note = "baseline: " + best["name"].replace("BM_ApplyPoints1e6_", "") + "; " + ", ".join(
            f"{r['name'].replace('BM_ApplyPoints1e6_', '')} {rate(ours) / rate(r):.2f}x"
            for r in variants if r is not best)
    t.add(area, "apply 1e6 points >= 0.9x Isometry3d points/s",
          f"{fmt(rate(ours))} points/s", f"{fmt(rate(best))}/s" if best else None, v, 0.9, "min",
          note)
    ours, eig = find(rows, r"^BM_ApplyPoint_DualQuaternion$"), find(rows, r"^BM_ApplyPoint_EigenIsometry$")
    v = rate(eig) / rate(ours) if ours and eig else None
    t.add(area, "one-point apply <= 2x Isometry3d time",
          f"{fmt(rate(ours))} points/s", f"{fmt(rate(eig))}/s", v, 2.0, "max")


def tree_targets(t, rows, memory, judged=None):
    """`rows`: the suite's run of the benchmarks no target judges. `judged` (scripts/bench's
    second tree_bench run): the judged pairs, 5 repetitions of each benchmark in random order;
    a pair is judged on the ratio of the two medians, and each side's repetitions are listed."""
    area = "tree (tree_bench)"
    why = "" if rows or judged else "tree_bench not built/run (needs libtf2-dev)"

    def side(pattern):
        """(median rate, repetitions) of one benchmark of the repeated run."""
        reps = repetition_rates(judged, pattern)
        return (statistics.median(reps) if reps else None), reps

    def pair(name, unit, ours_pattern, base_pattern, target, sense, ratio, note=""):
        ours, ours_reps = side(ours_pattern)
        base, base_reps = side(base_pattern)
        v = ratio(ours, base) if ours and base else None
        if ours_reps and base_reps:
            note = "; ".join(x for x in (note, (
                f"medians of {len(ours_reps)} and {len(base_reps)} repetitions in random order: "
                + ", ".join(fmt(x) for x in ours_reps) + " vs "
                + ", ".join(fmt(x) for x in base_reps))) if x)
        t.add(area, name, f"{fmt(ours)} {unit}" if ours else None,
              f"{fmt(base)}/s" if base else None, v, target, sense, note or why)

    time_ratio = lambda ours, base: base / ours  # our time over the baseline's
    for depth in (16, 64):
        pair(f"latest lookup <= 0.2x tf2 time, depth {depth}", "lookups/s",
             rf"^BM_Latest_LeafToRoot_FrameTree/{depth}$", rf"^BM_Latest_LeafToRoot_Tf2/{depth}$",
             0.2, "max", time_ratio)
    # A Mirror (client/mirror.h) of an in-process server, looked up in this process.
    pair("mirror latest lookup <= 1.3x in-process FrameTree time, depth 16", "lookups/s",
         r"^BM_Latest_LeafToRoot_Mirror/16$", r"^BM_Latest_LeafToRoot_FrameTree/16$",
         1.3, "max", time_ratio)
    pair("mirror latest lookup <= 0.25x tf2 BufferCore time, depth 16", "lookups/s",
         r"^BM_Latest_LeafToRoot_Mirror/16$", r"^BM_Latest_LeafToRoot_Tf2/16$",
         0.25, "max", time_ratio)
    pair("mirror lookups/s >= 100x unary Lookup (one in flight, same server), depth 16",
         "lookups/s", r"^BM_Latest_LeafToRoot_Mirror/16$",
         r"^BM_Latest_LeafToRoot_UnaryLookup/16(/real_time)?$", 100, "min",
         lambda ours, base: ours / base)
    pair("interpolated ScLERP lookup <= 1.0x tf2 slerp+lerp time, depth 16", "lookups/s",
         r"^BM_Interp_LeafToRoot_FrameTree<.*ScLerp>/16$", r"^BM_Interp_LeafToRoot_Tf2/16$",
         1.0, "max", time_ratio)
    # Judged prepared against prepared: FrameTree::CommitSample of a PreparedSample (new stamp
    # each time) against tf2 re-sending one prepared TransformStamped. The forms that build
    # their input every time are reported beside it, not judged.
    pair("insert <= 0.5x tf2 time", "inserts/s", r"^BM_InsertOne_FrameTree$",
         r"^BM_InsertOne_Tf2$", 0.5, "max", time_ratio,
         "" if why else "both prepared: CommitSample vs setTransform of a prepared message")
    ours = find(rows, r"^BM_InsertOne_FrameTreeBuildBatch$")
    tf2 = find(rows, r"^BM_InsertOne_Tf2BuildMessage$")
    v = rate(tf2) / rate(ours) if ours and tf2 else None
    t.add(area, "insert, both building their input every time (reported)",
          f"{fmt(rate(ours))} inserts/s (a WriteBatch per Commit)" if ours else None,
          f"{fmt(rate(tf2))}/s (a message per setTransform)" if tf2 else None, v, None, None,
          why or "value: time / tf2's time")
    writer = [b["writer_batches_per_s"] for b in (judged or {}).get("benchmarks", [])
              if b.get("run_type", "iteration") == "iteration" and "writer_batches_per_s" in b
              and b["name"].startswith("BM_ReadersWithWriter_FrameTree/")]
    pair("2 readers >= 1.7x one reader's lookups/s, writer at 1,000 batches/s",
         "lookups/s (2 readers)", r"^BM_ReadersWithWriter_FrameTree/.*threads:2$",
         r"^BM_ReadersWithWriter_FrameTree/.*threads:1$", 1.7, "min",
         lambda two, one: two / one,
         f"the writer committed {min(writer):.0f} to {max(writer):.0f} batches/s" if writer
         else "")
    # Judged on the steady-state split (the growth from 50 to 100 samples per frame gives the
    # cost of a sample, what 100 samples leave beyond that the cost of a frame); the split from
    # 1 to 100 samples is shown beside it (BENCHMARKS.md says why it is not judged).
    def pick(prefix, *words):
        return next((m for m in memory if m["what"].startswith(prefix)
                     and all(w in m["what"] for w in words)), None)
    mem = pick("steady: frametree") or pick("frametree", "default") or pick("frametree")
    old = pick("frametree", "default", "100-frame")
    tf2m = pick("steady: tf2") or pick("tf2")
    mnote = f"({mem['what']})" if mem else "tree_bench --memory did not run"
    if mem and old and old is not mem:
        mnote += (f"; split from 1 to 100 samples instead: {old['bytes_per_sample']:.1f} B/sample, "
                  f"{old['bytes_per_frame']:.1f} B/frame")
    if mem:
        total = mem["heap_mb"] * 1e6 / 10000
        mnote += f"; whole heap {total:.0f} B per frame with its 100 samples (budget 100 x 100 + 300 = 10300)"
    if tf2m:
        mnote += f"; tf2: {tf2m['bytes_per_sample']:.1f} B/sample, {tf2m['bytes_per_frame']:.1f} B/frame"
    t.add(area, "memory <= 100 B/sample at 10,000 frames x 100 samples",
          f"{mem['bytes_per_sample']:.1f} B/sample" if mem else None, None,
          mem["bytes_per_sample"] if mem else None, 100, "max", mnote)
    t.add(area, "memory <= 300 B/frame at 10,000 frames x 100 samples",
          f"{mem['bytes_per_frame']:.1f} B/frame" if mem else None, None,
          mem["bytes_per_frame"] if mem else None, 300, "max", mnote)


def load_targets(t, load, durable_note):
    area = "service (frametree-load)"
    if not load:
        t.add(area, "frametree-load", None, None, None, None, None, "frametree-load did not run")
        return
    for row in load.get("lookup", []):
        s, e = row["service"], row["echo"]
        t.add(area, f"unary Lookup >= 0.8x echo req/s, {row['in_flight']} in flight",
              f"{fmt(s['calls_per_s'])} req/s (p50 {fmt(s['p50_us'])} us, p99 {fmt(s['p99_us'])} us)",
              f"{fmt(e['calls_per_s'])} req/s (p50 {fmt(e['p50_us'])}, p99 {fmt(e['p99_us'])})",
              row["ratio"], 0.8, "min",
              "each repeat: " + ", ".join(f"{r:.2f}" for r in row["ratio_each_repeat"] if r))
    batches = load.get("batch", [])
    if batches:
        best = max(batches, key=lambda r: r["service"]["items_per_s"])
        s, e = best["service"], best["echo"]
        t.add(area, "LookupBatch of 1,000 >= 1,000,000 lookups/s on one connection",
              f"{fmt(s['items_per_s'])} lookups/s ({best['in_flight']} in flight, p50 {fmt(s['p50_us'])} us, p99 {fmt(s['p99_us'])} us)",
              f"echo of 8 doubles/lookup: {fmt(e['items_per_s'])} items/s ({best['ratio']:.2f}x)",
              s["items_per_s"], 1e6, "min",
              "; ".join(f"{r['in_flight']} in flight: {fmt(r['service']['items_per_s'])}/s"
                        for r in batches))
    for row in load.get("apply", []):
        s, e = row["service"], row["echo"]
        t.add(area, f"Apply 100,000 points >= 0.7x echo points/s, {row['in_flight']} in flight",
              f"{fmt(s['items_per_s'])} points/s (p50 {fmt(s['p50_us'])} us, p99 {fmt(s['p99_us'])} us)",
              f"{fmt(e['items_per_s'])} points/s (p50 {fmt(e['p50_us'])}, p99 {fmt(e['p99_us'])})",
              row["ratio"], 0.7, "min")
    w = load.get("watch")
    if w:
        s, e = w["service"], w["echo"]
        # The judged figure is commit-to-delivery: from the revision's commit time (in the
        # PutFrames response, the server's clock) to each stream's receipt (the same host's
        # clock). Send-to-receive (from the writer's send) is an upper bound, kept beside it.
        if s.get("commit_to_delivery_p99_us") is not None:
            judged, judged_on = s["commit_to_delivery_p99_us"], "commit_time-to-receive p99"
        else:
            judged, judged_on = s["p99_us"], "client send-to-receive p99 (no commit times)"
        t.add(area, f"WatchTransform, {s['streams']} streams: p99 commit-to-delivery <= 2 ms",
              f"send-to-receive p99 {fmt(s['p99_us'])} us (p50 {fmt(s['p50_us'])}); "
              f"commit_time-to-receive p99 {fmt(s.get('commit_to_delivery_p99_us'))} us; "
              f"delivered {s['delivered_fraction']:.3f} of {s['commits']} commits x {s['streams']}"
              + (f", last commit reached {s['streams_with_last_commit']}/{s['streams']} streams"
                 if "streams_with_last_commit" in s else ""),
              f"echo fan-out p99 {fmt(e['p99_us'])} us (p50 {fmt(e['p50_us'])}), delivered "
              f"{e['delivered_fraction']:.3f}"
              + (f"; each repeat: {', '.join(fmt(x) for x in w['echo_p99_each_repeat'])} us"
                 if w.get("echo_p99_each_repeat") else ""),
              judged / 1000.0, 2.0, "max",
              f"judged on {judged_on}, ms; {s['commits_per_s']:.0f} commits/s"
              + (f"; the median of {w['repeats']} repeats: "
                 + ", ".join(fmt(x) for x in w["service_commit_to_delivery_p99_each_repeat"]) + " us"
                 if w.get("service_commit_to_delivery_p99_each_repeat") else ""))
    m = load.get("mirror")
    if m:
        s, e = m["service"], m["echo"]
        t.add(area, f"Mirror propagation, {s['streams']} mirrors on {m['connections']} connections "
              f"at {s['commits_per_s']:.0f} commits/s: p99 <= 1.1x echo fan-out",
              f"send-to-visible p99 {fmt(s['p99_us'])} us (p50 {fmt(s['p50_us'])}); delivered "
              f"{s['delivered_fraction']:.3f} of {s['commits']} commits x {s['streams']}",
              f"echo fan-out p99 {fmt(e['p99_us'])} us (p50 {fmt(e['p50_us'])})",
              m["ratio"], 1.1, "max",
              f"the median of {m['repeats']} repeats; each: "
              + ", ".join(fmt(x) for x in m["service_p99_each_repeat"]) + " us vs "
              + ", ".join(fmt(x) for x in m["echo_p99_each_repeat"]) + " us")
    p = load.get("put")
    if p:
        s, e = p["service"], p["echo"]
        t.add(area, f"PutFrames at {p['target_calls_per_s']:.0f} calls/s x {p['frame_updates_per_call']} updates (reported)",
              f"{fmt(s['calls_per_s'])} calls/s achieved, p50 {fmt(s['p50_us'])} us, p99 {fmt(s['p99_us'])} us",
              f"echo at the same rate: p50 {fmt(e['p50_us'])}, p99 {fmt(e['p99_us'])} us",
              p["ratio"], None, None, "value: p99 / echo p99")
    m = load.get("mixed")
    if m:
        s, e = m["service"], m["echo"]
        t.add(area, f"mixed read/write, {s['processes']} client processes (reported)",
              f"{fmt(s['reads_per_s'])} lookups/s + {fmt(s['writes_per_s'])} writes/s; read p99 {fmt(s['read_p99_us_max_over_processes'])} us, write p99 {fmt(s['write_p99_us_max_over_processes'])} us",
              f"echo: {fmt(e['reads_per_s'])} + {fmt(e['writes_per_s'])} calls/s",
              m["ratio"], None, None, "value: lookups/s / echo reads/s")
    tls = load.get("tls", [])
    if not tls:
        t.add("security (frametree-load tls)", "TLS unary Lookup >= 0.7x plaintext req/s",
              None, None, None, None, None, "no TLS server in this run")
    for row in tls:
        s, e = row["service"], row["echo"]
        t.add("security (frametree-load tls)",
              f"TLS unary Lookup >= 0.7x plaintext req/s, {row['in_flight']} in flight",
              f"{fmt(s['calls_per_s'])} req/s over TLS (p50 {fmt(s['p50_us'])} us, p99 {fmt(s['p99_us'])} us)",
              f"plaintext: {fmt(e['calls_per_s'])} req/s (p50 {fmt(e['p50_us'])}, p99 {fmt(e['p99_us'])})",
              row["ratio"], 0.7, "min",
              "each repeat: " + ", ".join(f"{r:.2f}" for r in row["ratio_each_repeat"] if r))
    area = "store (frametree-load durable)"
    dur = {(r["writers"], r["frame_updates_per_call"]): r for r in load.get("durable", [])}
    b, one = dur.get((4, 100)), dur.get((16, 1))

    def durable(r, field):
        return r["durable"][field] if r and "durable" in r else None

    def mem(r):
        if not r:
            return None
        each = r.get("memory_items_per_s_each_repeat")
        text = (f"--store=memory: {fmt(r['memory']['items_per_s'])}/s, p99 {fmt(r['memory']['p99_us'])} us"
                + (f" (each repeat: {', '.join(fmt(x) for x in each)})" if each else ""))
        if "echo_append_sync" in r:
            # The transport's own durable-write figure (frametree-load --durable_echo_dir).
            text += (f"; echo Append of {r['echo_payload_bytes']} B with group fdatasync: "
                     f"{fmt(r['echo_append_sync']['items_per_s'])}/s (each repeat: "
                     + ", ".join(fmt(x) for x in r["echo_append_sync_items_per_s_each_repeat"])
                     + f"), without: {fmt(r['echo_append']['items_per_s'])}/s")
        return text

    def repeats(r, key):
        # Every repeat's figure, in run order (the judged figure is their median).
        each = r.get(key) if r else None
        if not each:
            return ""
        return f"; median of {len(each)} repeats: {', '.join(fmt(x) for x in each)}"

    def p99_ms(r):
        if not r or "durable" not in r:
            return None
        return r.get("durable_p99_median_us", r["durable"]["p99_us"]) / 1000.0

    note = durable_note
    t.add(area, ">= 200,000 durable frame updates/s, batches of 100 from 4 writers",
          f"{fmt(durable(b, 'items_per_s'))} updates/s, p99 of that run {fmt(durable(b, 'p99_us'))} us"
          + repeats(b, "durable_items_per_s_each_repeat") if durable(b, 'items_per_s') is not None else None,
          mem(b), durable(b, "items_per_s"), 200000, "min", note)
    t.add(area, ">= 20,000 durable single-frame PutFrames/s from 16 writers",
          f"{fmt(durable(one, 'calls_per_s'))} calls/s"
          + repeats(one, "durable_items_per_s_each_repeat") if durable(one, 'calls_per_s') is not None else None,
          mem(one), durable(one, "calls_per_s"), 20000, "min", note)
    for r, what in ((b, "batches of 100 from 4 writers"), (one, "single-frame PutFrames from 16 writers")):
        if r and "durable_over_echo_append_sync" in r:
            t.add(area, f"durable {what} against the echo Append with group fdatasync (reported)",
                  f"{fmt(durable(r, 'items_per_s'))} updates/s",
                  f"echo Append with group fdatasync, same writers and request size: "
                  f"{fmt(r['echo_append_sync']['items_per_s'])}/s",
                  r["durable_over_echo_append_sync"], None, None,
                  "median of the repeats' ratios; the echo server does one pwrite and one fdatasync "
                  "a group of calls, nothing else")
    t.add(area, "p99 write latency <= 5 ms under that load (16 writers)",
          f"p99 {fmt(p99_ms(one) * 1000.0)} us" + repeats(one, "durable_p99_us_each_repeat")
          if p99_ms(one) is not None else None,
          mem(one), p99_ms(one), 5.0, "max", note)


def parse_memory(text):
    out = []
    rx = re.compile(r"^(.*?)\s+heap\s+([\d.]+) MB:\s+([\d.]+) B/sample,\s+(-?[\d.]+) B/frame")
    for line in (text or "").splitlines():
        m = rx.match(line.strip())
        if m:
            out.append({"what": m.group(1).strip(), "heap_mb": float(m.group(2)),
                        "bytes_per_sample": float(m.group(3)),
                        "bytes_per_frame": float(m.group(4))})
    return out


def tf2_ros_targets(t, tf2_ros, load):
    """tf2's networked path (BufferClient -> BufferServer over ROS 1) beside frametree's unary
    Lookup of the same chain at the same concurrency (clients vs calls in flight)."""
    area = "tf2 networked (tf2_ros_bench)"
    if not tf2_ros:
        t.add(area, "BufferClient lookups beside unary Lookup (reported)", None, None, None, None,
              None, "not run: needs Debian ros-core and libtf2-ros-dev")
        return
    ours = {row["in_flight"]: row["service"] for row in (load or {}).get("lookup", [])}
    for n, r in sorted(tf2_ros.get("clients", {}).items(), key=lambda kv: int(kv[0])):
        s = ours.get(int(n))
        t.add(area,
              f"tf2_ros BufferClient, {n} client process(es) (reported; value: frametree / tf2)",
              f"{fmt(r['lookups_per_s'])} lookups/s (p50 {fmt(r['p50_us'])} us, p99 {fmt(r['p99_us'])} us)",
              (f"frametree unary Lookup, {n} in flight: {fmt(s['calls_per_s'])} req/s "
               f"(p50 {fmt(s['p50_us'])}, p99 {fmt(s['p99_us'])})") if s else "not measured",
              s["calls_per_s"] / r["lookups_per_s"] if s and r["lookups_per_s"] else None,
              None, None,
              "each repeat: " + ", ".join(f"{x:.0f}" for x in r.get("each_repeat", [])))


def markdown(meta, targets, load):
    lines = [f"Machine: {meta['machine']}  ",
             f"Date: {meta['date']}  ",
             f"Commit: {meta['commit']}  ",
             f"Command: `{meta['command']}` ({meta['elapsed']})",
             "",
             "| Area | Target | Measured | Baseline, same run | Value | Met |",
             "| --- | --- | --- | --- | --- | --- |"]
    for r in targets:
        met = {True: "yes", False: "**no**", None: "n/a"}[r["met"]]
        if r["value"] is None and r["kind"] is not None:
            met = "not measured"
        measured = r["measured"] or "not measured"
        baseline = r["baseline"] or ""
        note = f" ({r['note']})" if r["note"] else ""
        value = "" if r["value"] is None else f"{r['value']:.3g}"
        lines.append(f"| {r['area']} | {r['target']} | {measured}{note} | {baseline} | {value} | {met} |")
    return "\n".join(lines) + "\n"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--load")
    ap.add_argument("--core")
    ap.add_argument("--tree")
    ap.add_argument("--tree-memory")
    ap.add_argument("--tree-judged")
    ap.add_argument("--tf2-ros")
    ap.add_argument("--durable-note", default="")
    ap.add_argument("--machine", required=True)
    ap.add_argument("--date", required=True)
    ap.add_argument("--commit", required=True)
    ap.add_argument("--command", default="scripts/bench")
    ap.add_argument("--elapsed", default="")
    ap.add_argument("--out-json", required=True)
    ap.add_argument("--out-md", required=True)
    a = ap.parse_args()

    load = load_json(a.load)
    core = bench_rows(load_json(a.core))
    tree = bench_rows(load_json(a.tree))
    memory_text = ""
    if a.tree_memory:
        try:
            with open(a.tree_memory) as f:
                memory_text = f.read()
        except OSError:
            pass
    memory = parse_memory(memory_text)

    t = Targets()
    load_targets(t, load, a.durable_note)
    core_targets(t, core)
    tree_judged = load_json(a.tree_judged)
    tree_targets(t, tree, memory, tree_judged)
    tf2_ros = load_json(a.tf2_ros)
    tf2_ros_targets(t, tf2_ros, load)
    meta = {"machine": a.machine, "date": a.date, "commit": a.commit, "command": a.command,
            "elapsed": a.elapsed}
    if load:
        for row in load.get("mixed", {}).get("service", {}), load.get("mixed", {}).get("echo", {}):
            row.pop("per_process", None)
    doc = {"meta": meta, "targets": t.rows, "load": load, "core_bench": list(core.values()),
           "tree_bench": list(tree.values()),
           "tree_bench_judged": [b for b in (tree_judged or {}).get("benchmarks", [])
                                 if b.get("run_type", "iteration") == "iteration"],
           "tree_memory": memory, "tf2_ros": tf2_ros}
    with open(a.out_json, "w") as f:
        json.dump(doc, f, indent=1)
        f.write("\n")
    md = markdown(meta, t.rows, load)
    with open(a.out_md, "w") as f:
        f.write(md)
    sys.stdout.write(md)
    met = sum(1 for r in t.rows if r["met"] is True)
    missed = sum(1 for r in t.rows if r["met"] is False)
    unmeasured = sum(1 for r in t.rows if r["value"] is None and r["kind"] is not None)
    print(f"\ntargets: {met} met, {missed} missed, {unmeasured} not measured")


if __name__ == "__main__":
    main()
