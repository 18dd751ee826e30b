#!/usr/bin/env python3
"""Median, min and max time per iteration of every criterion benchmark
under target/criterion (from each benchmark's new/sample.json)."""
import json, pathlib, statistics, sys

root = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else "target/criterion")
for bench in sorted(root.glob("**/new/benchmark.json")):
    meta = json.loads(bench.read_text())
    sample = json.loads((bench.parent / "sample.json").read_text())
    per = [t / n for t, n in zip(sample["times"], sample["iters"])]
    fmt = lambda ns: f"{ns / 1e6:.3f} ms" if ns >= 1e5 else f"{ns / 1e3:.1f} us"
    print(f"| {meta['full_id']} | {fmt(statistics.median(per))} | {fmt(min(per))} | {fmt(max(per))} |")
