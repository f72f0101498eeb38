"""Merges the JSON of the Python benchmarks (bench/python/*_bench.py, each run by scripts/bench
with --out) into bench/results/python.json and a Markdown table, python.md (BENCHMARKS.md,
"Python").

  report.py --machine=TEXT --date=TEXT --commit=TEXT --command=TEXT --out-json=F --out-md=F
            RUN.json...

A run's JSON: {"bench": name, "rows": [{"name", "us_per_call", "calls_per_s", ...}],
"verdicts": [{"target", "value", "pass"}]}.
"""

import argparse
import json


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for a in ("machine", "date", "commit", "command", "out_json", "out_md"):
        ap.add_argument("--" + a.replace("_", "-"), dest=a, required=True)
    ap.add_argument("runs", nargs="*")
    args = ap.parse_args()
    runs = []
    for path in args.runs:
        try:
            with open(path, encoding="utf-8") as f:
                runs.append(json.load(f))
        except (OSError, ValueError) as e:
            runs.append({"bench": path, "error": str(e), "rows": [], "verdicts": []})
    doc = {"machine": args.machine, "date": args.date, "commit": args.commit,
           "command": args.command, "runs": runs}
    with open(args.out_json, "w", encoding="utf-8") as f:
        json.dump(doc, f, indent=1)
    lines = [f"Python benchmarks, {args.date}, commit {args.commit}, `{args.command}`; "
             f"{args.machine}.", "", "| benchmark | µs per call | calls/s |", "| --- | ---: | ---: |"]
    for run in runs:
        for r in run.get("rows", []):
            lines.append(f"| {r['name']} | {r['us_per_call']:.3f} | {r['calls_per_s']:,.0f} |")
    lines.append("")
    for run in runs:
        if run.get("error"):
            lines.append(f"- {run['bench']}: did not run ({run['error']})")
        for v in run.get("verdicts", []):
            lines.append(f"- {'met' if v['pass'] else 'MISSED'}: {v['target']} "
                         f"(measured {v['value']:.3g})")
    with open(args.out_md, "w", encoding="utf-8") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
