#!/usr/bin/env bash
# The main job: set up, then reproduce the paper's binary-collision study
# (Table 1, Figs. 1-2, Eq. 6, speed against error) into runs/collisions/.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup.sh
. .venv/bin/activate
out=${1:-runs/collisions}
mkdir -p "$out"
./target/release/granflow calibrate --law hertz --k 1e6 --beta 0.5 --diameter 0.01 --density 1000 --restitution 0.6 --v0 0.6
python -m granflow.reproduce collisions --out "$out"
echo "main: wrote $out/ji-shen-2006-collisions.md, $out/collision-speed-vs-error.md and $out/figures/"
