#!/usr/bin/env bash
# The test command: installs the Python readers used as independent checks (pyarrow reads our
# shards and map packs, mcap reads our exports), then runs every Rust test in the workspace.
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m pip install --quiet --disable-pip-version-check pyarrow mcap 2>&1 | grep -v "Running pip as the 'root' user" || true
cargo test --workspace --locked "$@"
