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
echo "== cargo doc (the library's reference: no warnings)"
RUSTDOCFLAGS="-D warnings" cargo doc -p planedepth --no-deps --release --quiet
echo "== cargo test"
cargo test --workspace --release --quiet
echo "== ruff (python/train, bench, tests)"
.venv/bin/ruff check --config python/train/pyproject.toml python/train bench tests conftest.py crates/planedepth-py/python
.venv/bin/ruff format --check --config python/train/pyproject.toml python/train bench tests conftest.py crates/planedepth-py/python
echo "== mypy (planedepth_train)"
.venv/bin/mypy --config-file python/train/pyproject.toml python/train/planedepth_train
echo "== pytest"
PLANEDEPTH_BIN="$PWD/target/release/planedepth" .venv/bin/python -m pytest
