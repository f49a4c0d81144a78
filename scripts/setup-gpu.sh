#!/usr/bin/env bash
# Installs the GPU runtime into .venv on a machine with an NVIDIA GPU: onnxruntime-gpu (the
# version of the CPU wheel it replaces) and the nvidia-* wheels of the CUDA major its CUDA
# provider links (cuDNN 9 included). `planedepth` finds and preloads those libraries itself:
# no LD_LIBRARY_PATH. Idempotent; `scripts/setup.sh` re-runs the swap when it reinstalls the
# CPU wheel. Usage: bash scripts/setup-gpu.sh [--swap-only]
set -euo pipefail
cd "$(dirname "$0")/.."
if [ "${1:-}" != "--swap-only" ]; then
  bash scripts/setup.sh
fi
PY=.venv/bin/python
V=$($PY -c "import importlib.metadata as m; print(m.version('onnxruntime') if any(d.metadata['Name'] == 'onnxruntime' for d in m.distributions()) else m.version('onnxruntime-gpu'))")
if $PY -c "import importlib.metadata as m; m.version('onnxruntime')" 2>/dev/null; then
  echo "== replacing onnxruntime $V (CPU) by onnxruntime-gpu $V"
  .venv/bin/pip uninstall -q -y onnxruntime
fi
# --force-reinstall: removing the CPU wheel also removed the files the two wheels share
.venv/bin/pip install -q --force-reinstall --no-deps "onnxruntime-gpu==$V"
CAPI=$($PY -c "import onnxruntime, os; print(os.path.join(os.path.dirname(onnxruntime.__file__), 'capi'))")
MAJOR=$(readelf -d "$CAPI/libonnxruntime_providers_cuda.so" | sed -n 's/.*\[libcudart\.so\.\([0-9]*\)\].*/\1/p' | head -1)
echo "== the CUDA provider links CUDA $MAJOR: installing its nvidia-* wheels"
case "$MAJOR" in
  12) .venv/bin/pip install -q nvidia-cuda-runtime-cu12 nvidia-cublas-cu12 nvidia-curand-cu12 \
        nvidia-cufft-cu12 nvidia-cuda-nvrtc-cu12 "nvidia-cudnn-cu12>=9,<10" ;;
  13) .venv/bin/pip install -q "nvidia-cuda-runtime>=13,<14" "nvidia-cublas>=13,<14" nvidia-curand \
        nvidia-cufft "nvidia-cudnn-cu13>=9,<10" ;;
  *) echo "error: cannot tell the CUDA major of $CAPI/libonnxruntime_providers_cuda.so" >&2; exit 1 ;;
esac
touch .venv/.gpu-installed
if [ -x target/release/planedepth ]; then
  ./target/release/planedepth --version
fi
