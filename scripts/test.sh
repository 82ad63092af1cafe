#!/usr/bin/env bash
# The test command: installs the Python readers used as independent checks (pyarrow reads our
# shards and map packs, mcap reads our exports), then runs every Rust test in the workspace,
# then builds the `carp` Python package (py/, a release wheel via maturin in the same
# CARGO_TARGET_DIR), installs it and runs its pytest tests (py/tests).
set -euo pipefail
cd "$(dirname "$0")/.."
pip_quiet() {
  python3 -m pip install --quiet --disable-pip-version-check "$@" 2>&1 | grep -v "Running pip as the 'root' user" || true
}
pip_quiet pyarrow mcap numpy pytest 'maturin>=1.9.4,<2'
cargo test --workspace --locked "$@"

echo "== Python package (py/): wheel, install, pytest"
TARGET="${CARGO_TARGET_DIR:-$PWD/target}"
export CARGO_TARGET_DIR="$TARGET"
WHEELS="$TARGET/wheels-carp-py"
rm -rf "$WHEELS"
python3 -m maturin build --release --locked --manifest-path py/Cargo.toml -i python3 \
  --out "$WHEELS" --quiet
python3 -m pip install --quiet --disable-pip-version-check --force-reinstall --no-deps \
  "$WHEELS"/carp-*.whl 2>&1 | { grep -v "Running pip as the 'root' user" || true; }
# The fixtures build their cache with the CLI that `cargo test` just built.
CARP_BIN="$TARGET/debug/carp" python3 -m pytest -q py/tests
