#!/bin/bash
# Alternated throughput runs on a noisy machine (docs/performance.md).
#
#   benches/alternate.sh ROUNDS "label1=command1" "label2=command2" ...
#
# Runs every command once per round, in order, ROUNDS times; each command
# is a granflow-perf invocation printing one JSON object. Prints, per label,
# the median particle-steps/s (M/s), the median over rounds of its ratio to
# the first label's run of the same round, and every run.
set -euo pipefail
rounds=$1
shift
out=$(mktemp)
trap 'rm -f "$out"' EXIT
for _ in $(seq "$rounds"); do
  line=""
  for spec in "$@"; do
    cmd=${spec#*=}
    v=$(eval "$cmd" | python3 -c "import json, sys; print(json.load(sys.stdin)['particle_steps_per_second'] / 1e6)")
    line="$line $v"
  done
  echo "$line" >> "$out"
done
python3 - "$out" "$@" <<'PY'
import statistics as st
import sys

rows = [list(map(float, l.split())) for l in open(sys.argv[1])]
labels = [a.split("=", 1)[0] for a in sys.argv[2:]]
for k, label in enumerate(labels):
    vals = [r[k] for r in rows]
    ratio = [r[k] / r[0] for r in rows]
    runs = " ".join(f"{x:.2f}" for x in vals)
    print(f"{label:8s} median {st.median(vals):6.2f} M/s  ratio to {labels[0]} {st.median(ratio):.3f}  [{runs}]")
PY
