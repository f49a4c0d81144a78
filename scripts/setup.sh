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
   || [ ! -x .venv/bin/ruff ] || [ ! -x .venv/bin/mypy ] || [ python/train/pyproject.toml -nt .venv/.installed ]; then
  echo "== installing the Python side (torch is large: this takes a few minutes the first time)"
  .venv/bin/pip install -q --upgrade pip
  .venv/bin/pip install -q -e "python/train[dev]"
  touch .venv/.installed
  # a GPU set-up (scripts/setup-gpu.sh) keeps onnxruntime-gpu instead of the CPU wheel
  if [ -e .venv/.gpu-installed ]; then
    bash scripts/setup-gpu.sh --swap-only
  fi
fi
# the synthetic world's compiled core (crates/planedepth-synth, a pyo3 extension built by
# maturin, which pip fetches from PyPI), rebuilt whenever a file of that crate is newer
if ! .venv/bin/python -c "import planedepth_synth" 2>/dev/null || [ ! -e .venv/.synth-installed ] \
   || [ -n "$(find crates/planedepth-synth -newer .venv/.synth-installed -print -quit)" ]; then
  echo "== building the synthetic world's compiled core (planedepth_synth)"
  .venv/bin/pip install -q --force-reinstall --no-deps ./crates/planedepth-synth
  touch .venv/.synth-installed
fi
# the training kernels (crates/planedepth-kernels: the fused plane-warp likelihood), same rule
if ! .venv/bin/python -c "import planedepth_kernels" 2>/dev/null || [ ! -e .venv/.kernels-installed ] \
   || [ -n "$(find crates/planedepth-kernels -newer .venv/.kernels-installed -print -quit)" ]; then
  echo "== building the training kernels (planedepth_kernels)"
  .venv/bin/pip install -q --force-reinstall --no-deps ./crates/planedepth-kernels
  touch .venv/.kernels-installed
fi
# the Python package `planedepth` (crates/planedepth-py over the planedepth library), rebuilt
# whenever a file of it or of the crates it is built from is newer
PY_CRATES="crates/planedepth-py crates/planedepth crates/planedepth-core crates/planedepth-io"
if ! .venv/bin/python -c "import planedepth" 2>/dev/null || [ ! -e .venv/.planedepth-py-installed ] \
   || [ -n "$(find $PY_CRATES -newer .venv/.planedepth-py-installed -print -quit)" ]; then
  echo "== building the Python package (planedepth)"
  .venv/bin/pip install -q --force-reinstall --no-deps ./crates/planedepth-py
  touch .venv/.planedepth-py-installed
fi
# actionlint lints the docs/ci.md workflow (tests/test_ci_workflow.py): a Go module, built from
# the Go module proxy where Go is installed (the test skips, saying why, without it)
if command -v go >/dev/null 2>&1 && [ ! -x "$(go env GOPATH)/bin/actionlint" ]; then
  echo "== installing actionlint (go install)"
  go install github.com/rhysd/actionlint/cmd/actionlint@v1.7.12 || echo "warning: actionlint not installed"
fi
# FFmpeg decodes video inputs of `planedepth infer` (docs/video.md): Debian's `ffmpeg`
# package where apt can install it; never a failure of the set-up (the video tests skip)
if ! command -v ffmpeg >/dev/null 2>&1 || ! command -v ffprobe >/dev/null 2>&1; then
  SUDO=""
  if [ "$(id -u)" != 0 ] && command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then
    SUDO="sudo -n"
  fi
  if command -v apt-get >/dev/null 2>&1 && { [ "$(id -u)" = 0 ] || [ -n "$SUDO" ]; }; then
    echo "== installing FFmpeg (apt-get install ffmpeg) for video inputs"
    { $SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq ffmpeg; } \
      || echo "warning: ffmpeg could not be installed: video inputs fail and the video tests skip"
  else
    echo "note: ffmpeg is not installed and apt cannot be used here: video inputs need it" \
         "(install FFmpeg, docs/video.md); the video tests skip"
  fi
fi
echo "== building planedepth (release)"
cargo build --release --workspace --quiet
echo "== ready: target/release/planedepth"
