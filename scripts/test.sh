#!/usr/bin/env bash
# Set up, then run every check: formatting, clippy, all Rust tests (core,
# CLI, Python binding crate) and the Python test suite.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup.sh
. .venv/bin/activate
echo "== cargo fmt --check"
cargo fmt --all --check
echo "== cargo clippy"
cargo clippy --workspace --all-targets -q -- -D warnings
echo "== cargo test (release: the physics tests simulate)"
cargo test --workspace --release
echo "== checkpoint damage tests in a debug build (integer overflow checked)"
cargo test -q -p granflow-core --test checkpoint
echo "== pytest"
python -m pytest -q tests/python
