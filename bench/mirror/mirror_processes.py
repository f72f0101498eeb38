#!/usr/bin/env python3
"""Process-level mirror benchmarks (BENCHMARKS.md, "Scale"; scripts/bench --only mirror).

Every server and process is its own, on loopback, started here and ended here by its pid; every
wait is bounded. Two runs:

(a) fan-out: one frametree-server (--store=memory) with N dynamic frames (default 1e4, 100
    samples each, world <- N/100 parents <- about 100 children each) and P mirror processes
    (default 16, frametree-mirror-process) on this host. Measured: the server's CPU time
    (/proc/PID/stat utime+stime) per commit over a window of single-frame sample writes at a
    fixed rate (default 200/s for 5 s), with no mirror following and with P; each mirror
    process's memory per frame, (its VmRSS once synced - its VmRSS synced to the empty tree)
    / frames, beside the server's (VmRSS after the load - VmRSS at start) / frames. Repeated
    (default 3 times, a fresh server and processes each), medians quoted.
(b) first sync: a server with M frames (default 1e5, 100 samples each: 1e7 samples) and one
    mirror process: Start to first copy (MirrorStatus::first_sync), the peak RSS (VmHWM) of the
    server and of the mirror process, the largest message the mirror received.

  mirror_processes.py run --build=build-bench --out=RUN.json [--sizes=1e4,1e5 --repeats=3]
  mirror_processes.py report --run=RUN.json --out-json=bench/results/mirror.json \
      --out-md=bench/results/mirror.md --machine=... --date=... --commit=... --command=...

The report's check lines (PASS/FAIL) judge the same run; the exit code does not depend on them.
Only the Python standard library is used.
"""
import argparse
import json
import os
import selectors
import signal
import statistics
import subprocess
import sys
import tempfile
import time

MIB = 1 << 20
# Mirror memory per frame against the server's (the median mirror).
MIRROR_OVER_SERVER_MEMORY = 1.2
# gRPC's default receive limit in stock clients.
LARGEST_MESSAGE_LIMIT = 4 * MIB


def log(msg):
    print(f"mirror: {msg}", file=sys.stderr, flush=True)


class Failed(Exception):
    pass


# ---------------------------------------------------------------------------------------------
# Processes: each one started here is registered and ended by its pid.

STARTED = []


def start(args, stdin=None, stdout=None, log_path=None):
    err = open(log_path, "ab") if log_path else subprocess.DEVNULL
    try:
        p = subprocess.Popen(args, stdin=stdin, stdout=stdout if stdout is not None else err,
                             stderr=err)
    finally:
        if log_path:
            err.close()
    STARTED.append(p)
    return p


def end(p, timeout=10.0):
    """SIGTERM (unless it has exited), then SIGKILL after `timeout`; returns the exit code."""
    if p.poll() is None:
        p.send_signal(signal.SIGTERM)
        try:
            p.wait(timeout)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
    for f in (p.stdin, p.stdout):
        if f:
            try:
                f.close()
            except OSError:
                pass
    if p in STARTED:
        STARTED.remove(p)
    return p.returncode


def end_all():
    for p in list(STARTED):
        end(p, timeout=5.0)


def proc_status(pid):
    """VmRSS and VmHWM of a process, bytes."""
    out = {}
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            for key, name in (("VmRSS:", "rss_bytes"), ("VmHWM:", "hwm_bytes")):
                if line.startswith(key):
                    out[name] = int(line.split()[1]) * 1024
    return out


class LineReader:
    """JSON lines from a child's stdout, each awaited with a deadline."""

    def __init__(self, p, what):
        self.p, self.what, self.buf = p, what, b""
        self.sel = selectors.DefaultSelector()
        self.sel.register(p.stdout, selectors.EVENT_READ)
        os.set_blocking(p.stdout.fileno(), False)

    def line(self, timeout):
        deadline = time.monotonic() + timeout
        while b"\n" not in self.buf:
            left = deadline - time.monotonic()
            if left <= 0:
                raise Failed(f"{self.what}: no answer within {timeout:g} s")
            if not self.sel.select(left):
                continue
            chunk = os.read(self.p.stdout.fileno(), 65536)
            if not chunk:
                raise Failed(f"{self.what} exited (status {self.p.wait()}) without an answer")
            self.buf += chunk
        text, self.buf = self.buf.split(b"\n", 1)
        try:
            out = json.loads(text)
        except ValueError:
            raise Failed(f"{self.what}: not JSON: {text[:300]!r}")
        if "error" in out:
            raise Failed(f"{self.what}: {out['error']}")
        return out


class Server:
    def __init__(self, binary, log_path, timeout=10.0):
        self.log_path = log_path
        self.p = start([binary, "--listen=127.0.0.1:0", "--store=memory"], log_path=log_path)
        self.pid = self.p.pid
        deadline = time.monotonic() + timeout
        self.port = None
        while self.port is None:
            with open(log_path, errors="replace") as f:
                text = f.read()
            at = text.rfind("(port ")
            if at >= 0 and ")" in text[at:]:
                self.port = int(text[at + 6:text.index(")", at)])
            elif self.p.poll() is not None or time.monotonic() > deadline:
                raise Failed(f"frametree-server did not start: {text[-400:]}")
            else:
                time.sleep(0.05)
        self.target = f"127.0.0.1:{self.port}"

    def memory(self):
        return proc_status(self.pid)

    def log_tail(self, lines=3):
        with open(self.log_path, errors="replace") as f:
            return " | ".join(f.read().strip().splitlines()[-lines:])

    def stop(self):
        code = end(self.p, timeout=15.0)
        if code != 0:
            log(f"frametree-server exited with {code} on SIGTERM")


class MirrorProcess:
    def __init__(self, binary, target, settle, timeout, log_path):
        self.p = start([binary, f"--target={target}", f"--settle={settle}s",
                        f"--sync_timeout={timeout}s"], stdin=subprocess.PIPE,
                       stdout=subprocess.PIPE, log_path=log_path)
        self.pid = self.p.pid
        self.out = LineReader(self.p, f"mirror process {self.pid}")

    def send(self, command):
        self.p.stdin.write(command.encode() + b"\n")
        self.p.stdin.flush()

    def close(self, timeout=10.0):
        """Closes stdin (the process exits 0) and waits; SIGTERM after `timeout`."""
        try:
            self.p.stdin.close()
            self.p.wait(timeout)
        except (OSError, subprocess.TimeoutExpired):
            pass
        return end(self.p)


def ask_all(mirrors, command, timeout):
    for m in mirrors:
        m.send(command)
    return [m.out.line(timeout) for m in mirrors]


def load_tree(a, target, frames, timeout):
    out = subprocess.run(
        [a.loader, f"--target={target}", "--mode=load", f"--frames={frames}",
         f"--samples={a.samples}", f"--batch_bytes={a.batch_bytes}", f"--timeout={timeout}s"],
        capture_output=True, timeout=timeout + 30, text=True)
    result = json.loads(out.stdout.strip().splitlines()[-1]) if out.stdout.strip() else {}
    if out.returncode != 0 or "error" in result:
        raise Failed(f"load of {frames} frames: {result.get('error') or out.stderr[-400:]}")
    return result


def write_window(a, target, frames, stamp_base, first_sample, pids):
    duration = a.window + a.warmup
    out = subprocess.run(
        [a.loader, f"--target={target}", "--mode=write", f"--frames={frames}",
         f"--rate={a.rate}", f"--duration={a.window}s", f"--warmup={a.warmup}s",
         f"--stamp_base_ns={stamp_base}", f"--first_sample={first_sample}",
         "--cpu_pids=" + ",".join(str(p) for p in pids), "--timeout=30s"],
        capture_output=True, timeout=duration + 60, text=True)
    result = json.loads(out.stdout.strip().splitlines()[-1]) if out.stdout.strip() else {}
    if out.returncode != 0 or "error" in result or None in result.get("cpu_s", [None]):
        raise Failed(f"write window: {result.get('error') or result or out.stderr[-400:]}")
    return result


def median(v):
    v = [x for x in v if x is not None]
    return statistics.median(v) if v else None


# ---------------------------------------------------------------------------------------------
# (a) P mirror processes following one server.

def fan_out_once(a, frames, tmp, rep):
    fig = {}
    server = Server(a.server, f"{tmp}/fanout-{rep}-server.log")
    mirrors = []
    try:
        time.sleep(a.settle)
        fig["server_start_rss_bytes"] = server.memory()["rss_bytes"]
        log(f"fan-out n={frames} repeat {rep}: {a.procs} mirror processes on the empty tree")
        for i in range(a.procs):
            mirrors.append(MirrorProcess(a.mirror, server.target, a.settle, a.timeout,
                                         f"{tmp}/fanout-{rep}-mirror-{i}.log"))
        empty = [m.out.line(a.timeout + a.settle + 30) for m in mirrors]
        empty_trimmed = ask_all(mirrors, "trim", 30)
        ask_all(mirrors, "stop", 30)
        log(f"fan-out n={frames} repeat {rep}: load")
        loaded = load_tree(a, server.target, frames, a.timeout)
        fig.update({k: loaded[k] for k in ("load_s", "batches", "largest_request_bytes",
                                           "request_bytes", "revision")})
        time.sleep(a.settle)
        mem = server.memory()
        fig["server_load_rss_bytes"], fig["server_load_hwm_bytes"] = mem["rss_bytes"], mem["hwm_bytes"]
        pids = [server.pid] + [m.pid for m in mirrors]
        log(f"fan-out n={frames} repeat {rep}: writes, no mirror following")
        w0 = write_window(a, server.target, frames, loaded["stamp_base_ns"], a.samples, pids)
        log(f"fan-out n={frames} repeat {rep}: {a.procs} mirrors sync")
        synced = ask_all(mirrors, "start", a.timeout + a.settle + 30)
        trimmed = ask_all(mirrors, "trim", 30)
        log(f"fan-out n={frames} repeat {rep}: writes, {a.procs} mirrors following")
        w1 = write_window(a, server.target, frames, loaded["stamp_base_ns"], w0["next_sample"],
                          pids)
        after = ask_all(mirrors, f"wait {w1['revision']}", 60)
        tree_frames = synced[0]["frames"]
        for name, w in (("0", w0), ("n", w1)):
            fig[f"server_cpu_per_commit_us_{name}"] = w["cpu_s"][0] / w["writes"] * 1e6
            fig[f"mirror_procs_cpu_per_commit_us_{name}"] = median(w["cpu_s"][1:]) / w["writes"] * 1e6
            fig[f"write_p50_us_{name}"] = w["write_p50_us"]
            fig[f"write_p99_us_{name}"] = w["write_p99_us"]
            fig[f"late_writes_{name}"] = w["late_writes"]
            fig[f"window_s_{name}"] = w["window_s"]
            fig[f"commits_{name}"] = w["writes"]
        fig["server_cpu_ratio"] = (fig["server_cpu_per_commit_us_n"] /
                                   fig["server_cpu_per_commit_us_0"]
                                   if fig["server_cpu_per_commit_us_0"] else None)
        fig["server_cpu_per_commit_per_mirror_us"] = (
            (fig["server_cpu_per_commit_us_n"] - fig["server_cpu_per_commit_us_0"]) / a.procs)
        per = [(s["rss_bytes"] - e["rss_bytes"]) / tree_frames for s, e in zip(synced, empty)]
        fig["frames"] = tree_frames
        fig["mirror_empty_rss_bytes"] = median([e["rss_bytes"] for e in empty])
        fig["mirror_synced_rss_bytes"] = median([s["rss_bytes"] for s in synced])
        fig["mirror_synced_hwm_bytes"] = median([s["hwm_bytes"] for s in synced])
        fig["mirror_after_writes_rss_bytes"] = median([s["rss_bytes"] for s in after])
        fig["mirror_approximate_bytes"] = median([s["approximate_bytes"] for s in synced])
        fig["mirror_bytes_per_frame"] = median(per)
        fig["mirror_bytes_per_frame_min"] = min(per)
        fig["mirror_bytes_per_frame_max"] = max(per)
        fig["mirror_trimmed_rss_bytes"] = median([t["rss_bytes"] for t in trimmed])
        fig["mirror_trimmed_bytes_per_frame"] = median(
            [(t["rss_bytes"] - e["rss_bytes"]) / tree_frames for t, e in zip(trimmed, empty_trimmed)])
        fig["server_bytes_per_frame"] = ((fig["server_load_rss_bytes"] -
                                          fig["server_start_rss_bytes"]) / tree_frames)
        fig["mirror_over_server_memory"] = fig["mirror_bytes_per_frame"] / fig["server_bytes_per_frame"]
        fig["first_sync_s"] = median([s["first_sync_s"] for s in synced])
        fig["first_sync_max_s"] = max(s["first_sync_s"] for s in synced)
        fig["largest_message_bytes"] = max(s["largest_message_bytes"] for s in synced)
        fig["mirrors_caught_up"] = sum(1 for s in after if s["revision"] >= w1["revision"])
        fig["mirror_resyncs"] = sum(s["resyncs"] for s in after)
        fig["mirror_reconnects"] = sum(s["reconnects"] for s in after)
    except Failed as e:
        raise Failed(f"{e} [server log: {server.log_tail()}]")
    finally:
        for m in mirrors:
            m.close()
        server.stop()
    return fig


def fan_out(a, frames, tmp):
    """a.repeats runs; a failed one is run again once (a second failure ends the runs)."""
    each, errors, retried = [], [], []
    rep = 0
    while len(each) < a.repeats:
        rep += 1
        try:
            fig = fan_out_once(a, frames, tmp, rep)
        except (Failed, subprocess.TimeoutExpired, OSError, KeyError, ValueError) as e:
            log(f"fan-out n={frames} run {rep} failed: {e}")
            if retried:
                errors.append(f"run {rep}: {e}")
                break  # the next runs would fail alike
            retried.append(f"run {rep}: {e}")
            continue
        each.append(fig)
        log(f"fan-out n={frames} repeat {rep}: server CPU/commit "
            f"{fig['server_cpu_per_commit_us_0']:.0f} us -> {fig['server_cpu_per_commit_us_n']:.0f}"
            f" us with {a.procs} mirrors; memory/frame mirror {fig['mirror_bytes_per_frame']:.0f} B"
            f", server {fig['server_bytes_per_frame']:.0f} B")
    med = {}
    for k in (each[0] if each else {}):
        med[k] = median([r.get(k) for r in each])
    return {"dynamic_frames": frames, "procs": a.procs, "repeats_ok": len(each),
            "median": med, "each_repeat": each, "errors": errors, "retried": retried}


# ---------------------------------------------------------------------------------------------
# (b) One mirror's first sync of a big tree.

def first_sync(a, frames, tmp):
    """One run; a failed one is run again once."""
    first = first_sync_once(a, frames, tmp, 1)
    if not first["errors"]:
        return first
    again = first_sync_once(a, frames, tmp, 2)
    again["retried"] = first["errors"]
    return again


def first_sync_once(a, frames, tmp, attempt):
    fig, errors = {}, []
    server = mirror = None
    try:
        server = Server(a.server, f"{tmp}/sync-{attempt}-server.log")
        time.sleep(a.settle)
        fig["server_start_rss_bytes"] = server.memory()["rss_bytes"]
        mirror = MirrorProcess(a.mirror, server.target, a.settle, a.timeout, f"{tmp}/sync-{attempt}-mirror.log")
        empty = mirror.out.line(a.timeout + 30)
        empty_trimmed = ask_all([mirror], "trim", 30)[0]
        ask_all([mirror], "stop", 30)
        log(f"first sync n={frames}: load")
        loaded = load_tree(a, server.target, frames, a.timeout)
        fig.update({k: loaded[k] for k in ("load_s", "batches", "largest_request_bytes",
                                           "request_bytes", "samples_per_s", "revision")})
        time.sleep(a.settle)
        mem = server.memory()
        fig["server_load_rss_bytes"], fig["server_load_hwm_bytes"] = mem["rss_bytes"], mem["hwm_bytes"]
        log(f"first sync n={frames}: the mirror syncs")
        synced = ask_all([mirror], "start", a.timeout + a.settle + 30)[0]
        trimmed = ask_all([mirror], "trim", 30)[0]
        if synced["revision"] < loaded["revision"]:
            raise Failed(f"the mirror synced at revision {synced['revision']}, "
                         f"the load ended at {loaded['revision']}")
        mem = server.memory()
        fig["server_end_rss_bytes"], fig["server_end_hwm_bytes"] = mem["rss_bytes"], mem["hwm_bytes"]
        fig["frames"] = synced["frames"]
        fig["first_sync_s"] = synced["first_sync_s"]
        fig["largest_message_bytes"] = synced["largest_message_bytes"]
        fig["mirror_empty_rss_bytes"] = empty["rss_bytes"]
        fig["mirror_synced_rss_bytes"] = synced["rss_bytes"]
        fig["mirror_hwm_bytes"] = synced["hwm_bytes"]
        fig["mirror_approximate_bytes"] = synced["approximate_bytes"]
        fig["mirror_bytes_per_frame"] = (synced["rss_bytes"] - empty["rss_bytes"]) / synced["frames"]
        fig["mirror_trimmed_rss_bytes"] = trimmed["rss_bytes"]
        fig["mirror_trimmed_bytes_per_frame"] = (
            (trimmed["rss_bytes"] - empty_trimmed["rss_bytes"]) / synced["frames"])
        fig["server_bytes_per_frame"] = ((fig["server_load_rss_bytes"] -
                                          fig["server_start_rss_bytes"]) / synced["frames"])
        log(f"first sync n={frames}: {fig['first_sync_s']:.2f} s, largest message "
            f"{fig['largest_message_bytes'] / MIB:.2f} MiB, peak RSS server "
            f"{fig['server_end_hwm_bytes'] / 1e6:.0f} MB, mirror {fig['mirror_hwm_bytes'] / 1e6:.0f} MB")
    except (Failed, subprocess.TimeoutExpired, OSError, KeyError, ValueError) as e:
        errors.append(str(e) + (f" [server log: {server.log_tail()}]" if server else ""))
        log(f"first sync n={frames} failed: {errors[-1]}")
    finally:
        if mirror:
            mirror.close()
        if server:
            server.stop()
    return {"dynamic_frames": frames, "figures": fig, "errors": errors}


def parse_size(s):
    v = float(s)
    if v < 1 or v != int(v) or v > 1e6:
        raise argparse.ArgumentTypeError(f"'{s}' is not a whole number of frames in 1..1e6")
    return int(v)


def run(a):
    a.server = a.server or f"{a.build}/frametree-server"
    a.mirror = f"{a.build}/bench/mirror/frametree-mirror-process"
    a.loader = f"{a.build}/bench/mirror/frametree-mirror-load"
    sizes = [parse_size(s) for s in a.sizes.split(",")]
    if len(sizes) != 2:
        raise SystemExit("--sizes: two sizes, the fan-out run's and the first sync's (1e4,1e5)")
    for b in (a.server, a.mirror, a.loader):
        if not os.access(b, os.X_OK):
            raise SystemExit(f"mirror_processes.py: no {b} (build it first)")
    parent = a.dir or tempfile.gettempdir()
    tmp = tempfile.mkdtemp(prefix="frametree-mirror.", dir=parent)
    t0 = time.monotonic()
    try:
        out = {"procs": a.procs, "repeats": a.repeats, "samples": a.samples, "rate": a.rate,
               "window_s": a.window, "warmup_s": a.warmup, "batch_bytes": a.batch_bytes,
               "settle_s": a.settle, "sizes": sizes}
        out["fan_out"] = fan_out(a, sizes[0], tmp)
        out["first_sync"] = first_sync(a, sizes[1], tmp)
        out["elapsed_s"] = time.monotonic() - t0
    finally:
        end_all()
    if out["fan_out"]["errors"] or out["first_sync"]["errors"]:
        log(f"the processes' logs are kept in {tmp}")
    else:
        for name in os.listdir(tmp):
            os.remove(os.path.join(tmp, name))
        os.rmdir(tmp)
    with open(a.out, "w") as f:
        json.dump(out, f, indent=1)
        f.write("\n")


# ---------------------------------------------------------------------------------------------
# The report.

def size_name(n):
    for exp in range(2, 10):
        for lead in range(1, 10):
            if n == lead * 10 ** exp:
                return f"{lead}e{exp}"
    return str(n)


def check(name, value, limit, unit="x", note=""):
    return {"check": name, "value": value, "limit": limit, "unit": unit, "note": note,
            "met": None if value is None else value <= limit}


def checks(r):
    out = []
    fo, fs = r.get("fan_out", {}), r.get("first_sync", {})
    m = fo.get("median", {})
    n = size_name(fo.get("dynamic_frames", 0))
    mirror, server = m.get("mirror_bytes_per_frame"), m.get("server_bytes_per_frame")
    out.append(check(
        f"mirror memory per frame (median of {fo.get('procs')} mirror processes) <= "
        f"{MIRROR_OVER_SERVER_MEMORY}x the server's at {n}",
        mirror / server if mirror is not None and server else None, MIRROR_OVER_SERVER_MEMORY,
        note=f"{fmt_b(mirror)} vs {fmt_b(server)} per frame"))
    caught = m.get("mirrors_caught_up")
    out.append({"check": f"every mirror process reached the last write's revision at {n}",
                "value": None, "limit": None, "unit": "",
                "note": "" if caught is None else f"{caught:.0f} of {fo.get('procs')}",
                "met": None if caught is None else caught == fo.get("procs")})
    f = fs.get("figures", {})
    largest = f.get("largest_message_bytes")
    out.append(check(f"largest message the mirror received in its first sync of "
                     f"{size_name(fs.get('dynamic_frames', 0))} frames <= 4 MiB",
                     None if largest is None else largest / MIB, LARGEST_MESSAGE_LIMIT / MIB,
                     unit=" MiB"))
    for what, errors in (("fan-out", fo.get("errors", [])), ("first sync", fs.get("errors", []))):
        for e in errors:
            out.append({"check": f"{what} run completed", "value": None, "limit": None,
                        "unit": "", "note": e, "met": False})
    return out


def fmt_b(b):
    return "-" if b is None else f"{b:,.0f} B"


def fmt_mb(b):
    return "-" if b is None else f"{b / 1e6:,.1f} MB"


def fmt_us(x):
    return "-" if x is None else f"{x:,.0f} µs"


def fmt_s(x):
    return "-" if x is None else f"{x:.3g} s"


def ratio(a, b):
    return "-" if a is None or not b else f"{a / b:.2f}x"


def check_line(c):
    state = {True: "PASS", False: "FAIL", None: "NOT MEASURED"}[c["met"]]
    value = "" if c["value"] is None else f": {c['value']:.3g}{c['unit']}"
    note = f" ({c['note']})" if c["note"] else ""
    return f"{state} {c['check']}{value}{note}"


def tables(r):
    fo, fs = r.get("fan_out", {}), r.get("first_sync", {})
    p = r.get("procs")
    a = [f"| N frames | server CPU per commit, 0 mirrors / {p} | ratio | extra per mirror per "
         f"commit | mirror process CPU per commit | write p50 / p99, 0 / {p} mirrors | server "
         f"memory per frame | mirror memory per frame (min–max) | mirror / server | after "
         f"malloc_trim: mirror per frame, / server | mirror RSS empty / synced (tree's own "
         f"bytes) | first sync, {p} at once (slowest) |",
         "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    m = fo.get("median") or {}
    if m:
        g = m.get
        ms = lambda k: "-" if g(k) is None else f"{g(k) / 1000:.3g}"  # noqa: E731
        a.append(
            f"| {size_name(fo['dynamic_frames'])} | {fmt_us(g('server_cpu_per_commit_us_0'))} / "
            f"{fmt_us(g('server_cpu_per_commit_us_n'))} | {g('server_cpu_ratio'):.2f}x "
            f"| {fmt_us(g('server_cpu_per_commit_per_mirror_us'))} "
            f"| {fmt_us(g('mirror_procs_cpu_per_commit_us_n'))} "
            f"| {ms('write_p50_us_0')} / {ms('write_p99_us_0')} ms, {ms('write_p50_us_n')} / "
            f"{ms('write_p99_us_n')} ms | {fmt_b(g('server_bytes_per_frame'))} "
            f"| {fmt_b(g('mirror_bytes_per_frame'))} ({fmt_b(g('mirror_bytes_per_frame_min'))}–"
            f"{fmt_b(g('mirror_bytes_per_frame_max'))}) | {g('mirror_over_server_memory'):.2f}x "
            f"| {fmt_b(g('mirror_trimmed_bytes_per_frame'))}, "
            f"{ratio(g('mirror_trimmed_bytes_per_frame'), g('server_bytes_per_frame'))} "
            f"| {fmt_mb(g('mirror_empty_rss_bytes'))} / {fmt_mb(g('mirror_synced_rss_bytes'))} "
            f"({fmt_mb(g('mirror_approximate_bytes'))}) | {fmt_s(g('first_sync_s'))} "
            f"({fmt_s(g('first_sync_max_s'))}) |")
    else:
        why = "; ".join(fo.get("errors", [])) or "not run"
        a.append(f"| {size_name(fo.get('dynamic_frames', 0))} | failed: {why} |" + " |" * 10)
    b = ["| N frames (samples) | load (requests, largest) | first sync (Start to first copy) "
         "| largest message | server peak RSS (VmHWM) | server RSS after load (per frame) "
         "| mirror peak RSS (VmHWM) | mirror RSS synced (per frame; after malloc_trim; tree's "
         "own bytes) |",
         "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    f = fs.get("figures") or {}
    if f and not fs.get("errors"):
        g = f.get
        nf = fs["dynamic_frames"]
        b.append(
            f"| {size_name(nf)} ({size_name(nf * r.get('samples', 0))}) | {fmt_s(g('load_s'))} "
            f"({g('batches'):.0f}, {g('largest_request_bytes') / MIB:.2f} MiB) "
            f"| {fmt_s(g('first_sync_s'))} | {g('largest_message_bytes') / MIB:.2f} MiB "
            f"| {fmt_mb(g('server_end_hwm_bytes'))} (after the load: "
            f"{fmt_mb(g('server_load_hwm_bytes'))}) | {fmt_mb(g('server_load_rss_bytes'))} "
            f"({fmt_b(g('server_bytes_per_frame'))}) | {fmt_mb(g('mirror_hwm_bytes'))} "
            f"| {fmt_mb(g('mirror_synced_rss_bytes'))} ({fmt_b(g('mirror_bytes_per_frame'))}; "
            f"{fmt_mb(g('mirror_trimmed_rss_bytes'))}, "
            f"{fmt_b(g('mirror_trimmed_bytes_per_frame'))}; "
            f"{fmt_mb(g('mirror_approximate_bytes'))}) |")
    else:
        why = "; ".join(fs.get("errors", [])) or "not run"
        b.append(f"| {size_name(fs.get('dynamic_frames', 0))} | failed: {why} |" + " |" * 6)
    return "\n".join(a) + "\n\n" + "\n".join(b) + "\n"


def markdown(meta, r, results):
    fo = r.get("fan_out", {})
    head = [f"Machine: {meta['machine']}  ", f"Date: {meta['date']}  ",
            f"Commit: {meta['commit']}  ",
            f"Command: `{meta['command']}` ({meta['elapsed']})  ",
            f"Fan-out: medians of {fo.get('repeats_ok', 0)} of {r.get('repeats')} runs, each a "
            f"fresh server (--store=memory) and {r.get('procs')} mirror processes; "
            f"{r.get('samples')} samples a frame, requests of at most "
            f"{r.get('batch_bytes', 0) / MIB:g} MiB; {r.get('rate'):g} single-frame writes/s "
            f"for {r.get('window_s'):g} s a window (after {r.get('warmup_s'):g} s); memory read "
            f"{r.get('settle_s'):g} s after each phase. First sync: one run"]
    for what, part in (("fan-out", fo), ("first sync", r.get("first_sync", {}))):
        for e in part.get("retried", []):
            head[-1] += "  "
            head.append(f"Run again after a failed {what} run: {e}")
    head.append("")
    return ("\n".join(head) + "\n" + tables(r) + "\n"
            + "\n".join(f"- {check_line(c)}" for c in results) + "\n")


def report(a):
    try:
        with open(a.run) as f:
            r = json.load(f)
    except (OSError, ValueError) as e:
        print(f"mirror_processes.py: no mirror run to report ({e})", file=sys.stderr)
        r = {}
    results = checks(r)
    meta = {"machine": a.machine, "date": a.date, "commit": a.commit, "command": a.command,
            "elapsed": a.elapsed or (f"{r['elapsed_s']:.0f} s" if "elapsed_s" in r else "")}
    with open(a.out_json, "w") as f:
        json.dump({"meta": meta, "checks": results, "mirror": r}, f, indent=1)
        f.write("\n")
    md = markdown(meta, r, results)
    with open(a.out_md, "w") as f:
        f.write(md)
    sys.stdout.write(md)
    passed = sum(1 for c in results if c["met"] is True)
    failed = sum(1 for c in results if c["met"] is False)
    print(f"\nmirror checks: {passed} passed, {failed} failed, "
          f"{len(results) - passed - failed} not measured")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="what", required=True)
    r = sub.add_parser("run")
    r.add_argument("--build", default="build-bench", help="the build directory")
    r.add_argument("--server", default="", help="frametree-server (default: BUILD's)")
    r.add_argument("--out", required=True)
    r.add_argument("--dir", default="", help="where the temporary directory goes")
    r.add_argument("--sizes", default="1e4,1e5",
                   help="dynamic frames of the fan-out run and of the first sync")
    r.add_argument("--procs", type=int, default=16)
    r.add_argument("--repeats", type=int, default=3)
    r.add_argument("--samples", type=int, default=100)
    r.add_argument("--batch-bytes", type=int, default=MIB)
    r.add_argument("--rate", type=float, default=200.0)
    r.add_argument("--window", type=float, default=5.0)
    r.add_argument("--warmup", type=float, default=0.5)
    r.add_argument("--settle", type=float, default=2.0,
                   help="seconds between a phase and the memory read after it")
    r.add_argument("--timeout", type=float, default=300.0, help="bound of a load or a sync, s")
    p = sub.add_parser("report")
    p.add_argument("--run", required=True)
    p.add_argument("--out-json", required=True)
    p.add_argument("--out-md", required=True)
    for k in ("machine", "date", "commit", "elapsed"):
        p.add_argument(f"--{k}", default="")
    p.add_argument("--command", default="scripts/bench --only mirror")
    a = ap.parse_args()
    if a.what == "report":
        return report(a)
    # SIGTERM/SIGINT end the run through the cleanup (every process started here is ended).
    for s in (signal.SIGTERM, signal.SIGINT):
        signal.signal(s, lambda *_: sys.exit(1))
    try:
        run(a)
    finally:
        end_all()


if __name__ == "__main__":
    main()
