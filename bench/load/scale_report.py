#!/usr/bin/env python3
"""Turns one run of `frametree-load --workloads=scale` into bench/results/scale.json and the
markdown tables of BENCHMARKS.md ("Scale"), and checks the growth criteria on the same run's
medians, printed as PASS/FAIL lines (a report: the exit code does not depend on them).

  scale_report.py --scale=RUN.json --machine=... --date=... --commit=... \
      --out-json=bench/results/scale.json --out-md=bench/results/scale.md

Only the Python standard library is used.
"""
import argparse
import json
import sys

MIB = 1 << 20
# gRPC's default receive limit in every stock client (Python, Go, grpcurl).
DEFAULT_RECEIVE_LIMIT = 4 * MIB
# Linear growth with 10% slack: 10x the frames may cost 11x the time.
LINEAR_SLACK = 1.1
# Per-call latency may not grow with the tree beyond this.
LATENCY_GROWTH = 1.5
# RSS after a bulk load against RSS after a restart of the same tree.
LOAD_OVER_RESTART_RSS = 1.5
# Restart to SERVING of 1e6 frames, seconds.
RESTART_1E6_S = 5.0


def size_name(n):
    """1e4, 3e5, 1e6; other sizes as written (12345)."""
    for exp in range(2, 10):
        for lead in range(1, 10):
            if n == lead * 10 ** exp:
                return f"{lead}e{exp}"
    return str(n)


def check(name, value, limit, unit="x", note=""):
    """One criterion: value <= limit, or not measured (value None)."""
    return {"check": name, "value": value, "limit": limit, "unit": unit, "note": note,
            "met": None if value is None else value <= limit}


def checks(rows):
    """The growth criteria of the scale run, from each size's medians.

    Growth is judged from the second-largest to the largest size, its limit the size ratio times
    LINEAR_SLACK (11x for 1e5 -> 1e6); latencies from the smallest to the largest size; the RSS
    ratio at the largest size; the 5 s restart at 1e6 only; reply sizes at every size."""
    ok = sorted((r for r in rows if r.get("median")), key=lambda r: r["frames"])
    out = []
    med = lambda r, k: r["median"].get(k)  # noqa: E731
    ratio = lambda a, b: a / b if a is not None and b else None  # noqa: E731
    if len(ok) >= 2:
        small, big = ok[-2], ok[-1]
        limit = LINEAR_SLACK * big["frames"] / small["frames"]
        span = f"{size_name(small['frames'])} -> {size_name(big['frames'])}"
        for key, what in (("restart_s", "restart to SERVING"), ("list_s", "full ListFrames")):
            out.append(check(f"{what} growth {span} <= {limit:.3g}x (linear)",
                             ratio(med(big, key), med(small, key)), limit,
                             note=f"{fmt_s(med(small, key))} -> {fmt_s(med(big, key))}"))
        low = ok[0]
        lspan = f"{size_name(big['frames'])} over {size_name(low['frames'])}"
        for key, what in (("write_after_load_p99_us", "write p99 after load"),
                          ("write_after_restart_p99_us", "write p99 after restart"),
                          ("lookup_after_load_p99_us", "lookup p99 after load"),
                          ("lookup_after_restart_p99_us", "lookup p99 after restart")):
            out.append(check(f"{what}: {lspan} <= {LATENCY_GROWTH}x",
                             ratio(med(big, key), med(low, key)), LATENCY_GROWTH,
                             note=f"{fmt_ms(med(low, key))} -> {fmt_ms(med(big, key))} ms"))
    else:
        out.append(check("growth criteria", None, None, note="fewer than two sizes measured"))
    if ok:
        big = ok[-1]
        out.append(check(
            f"RSS after load <= {LOAD_OVER_RESTART_RSS}x RSS after restart at "
            f"{size_name(big['frames'])}",
            ratio(med(big, "load_rss_bytes"), med(big, "restart_rss_bytes")),
            LOAD_OVER_RESTART_RSS,
            note=f"{fmt_mb(med(big, 'load_rss_bytes'))} vs {fmt_mb(med(big, 'restart_rss_bytes'))} MB"))
    at_1e6 = next((r for r in ok if r["frames"] == 10 ** 6), None)
    out.append(check(f"restart of 1e6 frames <= {RESTART_1E6_S:g} s",
                     med(at_1e6, "restart_s") if at_1e6 else None, RESTART_1E6_S, unit=" s",
                     note="" if at_1e6 else "no 1e6 run"))
    for r in ok:
        largest = max(med(r, "list_largest_reply_bytes") or 0,
                      med(r, "watch_largest_event_bytes") or 0)
        out.append(check(f"largest ListFrames reply and WatchTree event at "
                         f"{size_name(r['frames'])} <= 4 MiB (stock clients' receive limit)",
                         largest / MIB, DEFAULT_RECEIVE_LIMIT / MIB, unit=" MiB"))
    for r in ok:
        listed = med(r, "grpcio_list_frames")
        out.append({"check": f"a stock grpcio client (default limits) lists all "
                             f"{size_name(r['frames'])} frames",
                    "value": med(r, "grpcio_list_s"), "limit": None, "unit": " s",
                    "note": "" if listed is None else
                    f"{listed:.0f} frames in {med(r, 'grpcio_list_pages'):.0f} pages",
                    "met": None if listed is None else listed == r["frames"]})
    for r in rows:
        for e in r.get("errors", []):
            out.append({"check": f"run at {size_name(r['frames'])} completed", "value": None,
                        "limit": None, "unit": "", "note": e, "met": False})
    return out


def fmt_s(x):
    return "-" if x is None else (f"{x:.3g} s" if x < 100 else f"{x:.0f} s")


def fmt_ms(us):
    return "-" if us is None else f"{us / 1000:.3g}"


def fmt_mb(b):
    return "-" if b is None else f"{b / 1e6:,.1f}"


def check_line(c):
    state = {True: "PASS", False: "FAIL", None: "NOT MEASURED"}[c["met"]]
    value = "" if c["value"] is None else f": {c['value']:.3g}{c['unit']}"
    note = f" ({c['note']})" if c["note"] else ""
    return f"{state} {c['check']}{value}{note}"


def tables(rows):
    """Two markdown tables of the medians: load, memory and restart; reads and single calls."""
    a = ["| N frames | load | load rate | RSS after load | RSS after restart | load / restart RSS "
         "| restart to SERVING | stop (SIGTERM) | store on disk |",
         "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    b = ["| N frames | ListFrames (pages) | largest page | Client::ListFrames | grpcio, default "
         "limits | WatchTree first "
         "event / whole snapshot (events) | largest event | write p50 / p99 after load "
         "| write p50 / p99 after restart | lookup p50 / p99 |",
         "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in sorted(rows, key=lambda r: r["frames"]):
        m, n = r.get("median") or {}, r["frames"]
        name = size_name(n)
        if not m:
            why = "; ".join(r.get("errors", [])) or "not run"
            a.append(f"| {name} | failed: {why} |" + " |" * 7)
            b.append(f"| {name} | failed |" + " |" * 8)
            continue
        g = m.get
        per = lambda k: f"{g(k) / n:,.0f} B/frame" if g(k) else "-"  # noqa: E731
        rss_ratio = g("load_rss_bytes") / g("restart_rss_bytes") if g("restart_rss_bytes") else None
        a.append(f"| {name} | {fmt_s(g('load_s'))} | {g('load_frames_per_s', 0):,.0f} frames/s "
                 f"| {fmt_mb(g('load_rss_bytes'))} MB ({per('load_rss_bytes')}; peak "
                 f"{fmt_mb(g('load_hwm_bytes'))}) | {fmt_mb(g('restart_rss_bytes'))} MB "
                 f"({per('restart_rss_bytes')}; peak {fmt_mb(g('restart_hwm_bytes'))}) "
                 f"| {rss_ratio:.2f}x | {fmt_s(g('restart_s'))} | {fmt_s(g('stop_s'))} "
                 f"| {fmt_mb(g('store_bytes'))} MB |")
        lat = lambda k: f"{fmt_ms(g(k + '_p50_us'))} / {fmt_ms(g(k + '_p99_us'))} ms"  # noqa: E731
        b.append(f"| {name} | {fmt_s(g('list_s'))} ({g('list_pages', 0):.0f}) "
                 f"| {fmt_mb(g('list_largest_reply_bytes'))} MB | {fmt_s(g('client_list_s'))} "
                 f"| {fmt_s(g('grpcio_list_s'))} "
                 f"| {fmt_s(g('watch_first_event_s'))} / {fmt_s(g('watch_snapshot_s'))} "
                 f"({g('watch_snapshot_events', 0):.0f}) "
                 f"| {fmt_mb(g('watch_largest_event_bytes'))} MB | {lat('write_after_load')} "
                 f"| {lat('write_after_restart')} | {lat('lookup_after_restart')} |")
    return "\n".join(a) + "\n\n" + "\n".join(b) + "\n"


def markdown(meta, run, rows, results):
    head = [f"Machine: {meta['machine']}  ", f"Date: {meta['date']}  ",
            f"Commit: {meta['commit']}  ",
            f"Command: `{meta['command']}` ({meta['elapsed']})  ",
            f"Medians of {run.get('repeats')} runs per size, each on a fresh server and SQLite "
            f"store; batches of {run.get('batch')} frames; {run.get('writes')} writes and "
            f"{run.get('lookups')} lookups per probe"
            + (f"; server flags `{run['server_flags']}`" if run.get("server_flags") else ""),
            ""]
    return ("\n".join(head) + "\n" + tables(rows) + "\n"
            + "\n".join(f"- {check_line(c)}" for c in results) + "\n")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scale", required=True, help="frametree-load --workloads=scale output")
    ap.add_argument("--machine", default="")
    ap.add_argument("--date", default="")
    ap.add_argument("--commit", default="")
    ap.add_argument("--command", default="scripts/bench --only scale")
    ap.add_argument("--elapsed", default="")
    ap.add_argument("--out-json", required=True)
    ap.add_argument("--out-md", required=True)
    a = ap.parse_args()
    try:
        with open(a.scale) as f:
            run = json.load(f).get("scale", {})
    except (OSError, ValueError) as e:
        print(f"scale_report.py: no scale run to report ({e})", file=sys.stderr)
        run = {}
    rows = run.get("rows", [])
    results = checks(rows)
    meta = {"machine": a.machine, "date": a.date, "commit": a.commit, "command": a.command,
            "elapsed": a.elapsed}
    with open(a.out_json, "w") as f:
        json.dump({"meta": meta, "checks": results, "scale": run}, f, indent=1)
        f.write("\n")
    md = markdown(meta, run, rows, results)
    with open(a.out_md, "w") as f:
        f.write(md)
    sys.stdout.write(md)
    passed = sum(1 for c in results if c["met"] is True)
    failed = sum(1 for c in results if c["met"] is False)
    print(f"\nscale checks: {passed} passed, {failed} failed, "
          f"{len(results) - passed - failed} not measured")


if __name__ == "__main__":
    main()
