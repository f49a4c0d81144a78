#!/usr/bin/env bash
# The main job on the bundled default: sets up only what inference needs (ONNX Runtime from
# PyPI into .venv/ and the release `planedepth` binary; no PyTorch), then runs
# `planedepth infer` with the bundled model on the example frames and prints where the
# outputs are. The full Python side (PyTorch, training, tests) is `bash scripts/setup.sh`,
# which scripts/test.sh calls; it reuses this .venv/.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  echo "== creating .venv"
  "$PY" -m venv .venv
fi
# the CLI loads libonnxruntime.so from .venv's onnxruntime wheel (crates/planedepth/src/runtime.rs)
if ! .venv/bin/python -c "import onnxruntime" 2>/dev/null; then
  echo "== installing ONNX Runtime into .venv (about 20 MB; no PyTorch)"
  .venv/bin/pip install -q "onnxruntime>=1.22"
fi
echo "== building planedepth (release)"
cargo build --release -p planedepth-cli --quiet
out=${1:-out/demo}
./target/release/planedepth infer examples/ --out "$out" --overwrite \
  --outputs depth-npy,depth-png,color,ground,confidence,ply,bev
echo "outputs written under $out/"
