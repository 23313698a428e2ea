#!/usr/bin/env python3
"""Markdown tables of the criterion results under target/criterion (after
`cargo bench -p granflow-benches`): per benchmark group, the median
throughput in millions of elements per second (particle-steps for `step_*`,
pair evaluations for `force_kernel`, particles per build for
`neighbor_build`) with criterion's 95 % interval of the median.

    python3 benches/criterion_table.py [TARGET_DIR/criterion]
"""
import json
import os
import sys


def results(root):
    """(group, id, throughput elements, median ns, lower ns, upper ns) per benchmark."""
    out = []
    for dirpath, _, files in os.walk(root):
        if os.path.basename(dirpath) != "new" or "estimates.json" not in files:
            continue
        with open(os.path.join(dirpath, "benchmark.json")) as f:
            bench = json.load(f)
        with open(os.path.join(dirpath, "estimates.json")) as f:
            est = json.load(f)["median"]
        elements = (bench.get("throughput") or {}).get("Elements")
        if not elements:
            continue
        ci = est["confidence_interval"]
        name = bench["full_id"][len(bench["group_id"]) + 1 :]
        out.append((bench["group_id"], name, elements, est["point_estimate"], ci["lower_bound"], ci["upper_bound"]))
    return sorted(out)


def main():
    root = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.environ.get("CARGO_TARGET_DIR", "target"), "criterion")
    rows = results(root)
    if not rows:
        sys.exit(f"no criterion results with a throughput under {root}: run `cargo bench -p granflow-benches` first")
    group = None
    for g, name, n, med, lo, hi in rows:
        if g != group:
            group = g
            print(f"\n### {g}\n\n| benchmark | M elements/s (median) | 95 % interval |\n|---|---|---|")
        # Elements per iteration / ns per iteration = G elements/s.
        print(f"| {name} | {n / med * 1e3:.2f} | {n / hi * 1e3:.2f}–{n / lo * 1e3:.2f} |")


if __name__ == "__main__":
    main()
