#!/usr/bin/env bash
# Set up everything granflow needs on a fresh machine, idempotently:
#   * system libraries: HDF5 (Debian's libhdf5-dev) and pkg-config, via apt
#     when missing (needs root, as on the project's machines and CI);
#   * a Python virtualenv in .venv with maturin, numpy, matplotlib, h5py, pytest;
#   * the granflow Python package (`pip install .`, builds the Rust extension);
#   * the granflow binary (`cargo build --release`).
# Sourced by scripts/main.sh and scripts/test.sh; safe to run again.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

need_apt=()
pkg-config --exists hdf5 2>/dev/null || [ -e /usr/include/hdf5/serial/hdf5.h ] || need_apt+=(libhdf5-dev)
command -v pkg-config >/dev/null || need_apt+=(pkg-config)
if [ ${#need_apt[@]} -gt 0 ]; then
    if [ "$(id -u)" = 0 ]; then
        echo "setup: installing ${need_apt[*]} with apt-get"
        export DEBIAN_FRONTEND=noninteractive
        apt-get update -qq
        apt-get install -y -qq "${need_apt[@]}" >/dev/null
    else
        echo "setup: please install ${need_apt[*]} (sudo apt-get install ${need_apt[*]})" >&2
        exit 1
    fi
fi

if [ ! -x .venv/bin/python ]; then
    echo "setup: creating .venv"
    python3 -m venv .venv
fi
# shellcheck disable=SC1091
. .venv/bin/activate
python -m pip install -q --upgrade pip >/dev/null
python -m pip install -q maturin numpy matplotlib h5py pytest
echo "setup: building and installing the granflow Python package (pip install .)"
python -m pip install -q .
echo "setup: building the granflow binary (cargo build --release)"
cargo build --release -q -p granflow-cli
