#!/usr/bin/env bash
# Runs every test of the project on a fresh machine: sets up, then Rust checks and tests,
# then the Python and cross-language tests.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
echo "== cargo fmt --check"
cargo fmt --all -- --check
echo "== cargo clippy"
cargo clippy --workspace --all-targets --release --quiet -- -D warnings
echo "== cargo test"
cargo test --workspace --release --quiet
echo "== pytest"
PLANEDEPTH_BIN="$PWD/target/release/planedepth" .venv/bin/python -m pytest
