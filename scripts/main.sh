#!/usr/bin/env bash
# The main job: set up, then run the shipped demonstration case, a real
# sheared-box simulation (the paper's linear law at phi = 0.6, S = 0.1,
# 1135 grains, strain 500; about a minute), into runs/demo/.
# Pass another case file as the first argument to run that instead.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup.sh
case_file=${1:-configs/ji-shen-2006/demo.toml}
out=${2:-runs/demo}
./target/release/granflow run "$case_file" --out "$out"
echo "main: results in $out/summary.json and $out/run.h5 (layout: docs/output-format.md)"
