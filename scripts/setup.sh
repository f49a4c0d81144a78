#!/usr/bin/env bash
# Installs and builds everything the project needs on a fresh machine (idempotent):
# the Python side into .venv/ at the repository root and the release `planedepth` binary.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  echo "== creating .venv"
  "$PY" -m venv .venv
fi
if ! .venv/bin/python -c "import planedepth_train, torch, onnxruntime, pytest" 2>/dev/null \
   || [ python/train/pyproject.toml -nt .venv/.installed ]; then
  echo "== installing the Python side (torch is large: this takes a few minutes the first time)"
  .venv/bin/pip install -q --upgrade pip
  .venv/bin/pip install -q -e "python/train[dev]"
  touch .venv/.installed
fi
echo "== building planedepth (release)"
cargo build --release --workspace --quiet
echo "== ready: target/release/planedepth"
