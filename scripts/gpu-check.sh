#!/usr/bin/env bash
# The checks that need an NVIDIA GPU, one PASS/FAIL line each (exit 1 if any failed):
#   1. `planedepth infer --device cuda` equals the CPU within 1e-3 relative disparity;
#   2. bench/infer on the GPU (planedepth CUDA vs PyTorch CUDA eager fp32 and fp16 autocast);
#   3. the training CUDA smoke path: 20 steps of stage 1 with bf16 autocast, channels_last and
#      the fused kernels' CUDA fall-backs, then DDP over nccl on the GPUs present.
# Without a GPU it says it skipped and why, and exits 0.
set -uo pipefail
cd "$(dirname "$0")/.."
if ! command -v nvidia-smi >/dev/null 2>&1 || ! nvidia-smi -L >/dev/null 2>&1; then
  echo "SKIP gpu-check: no NVIDIA GPU here (nvidia-smi is missing or lists no GPU)"
  exit 0
fi
NGPU=$(nvidia-smi -L | wc -l)
bash scripts/setup-gpu.sh >/tmp/planedepth-gpu-setup.log 2>&1 || { echo "FAIL setup-gpu (log: /tmp/planedepth-gpu-setup.log)"; exit 1; }
B=./target/release/planedepth
W=$(mktemp -d)
failed=0
line() { if [ "$2" = 0 ]; then echo "PASS $1"; else echo "FAIL $1"; failed=1; fi; }

# 1. CUDA outputs equal the CPU ones within 1e-3 relative disparity
$B infer examples --out "$W/cpu" --outputs disp-npy --device cpu --quiet \
  && $B infer examples --out "$W/cuda" --outputs disp-npy --device cuda --quiet \
  && .venv/bin/python - "$W" <<'PY'
import sys, glob, numpy as np, pathlib
w = pathlib.Path(sys.argv[1]); worst = 0.0
for f in sorted((w / "cpu").glob("*_disp.npy")):
    a, b = np.load(f), np.load(w / "cuda" / f.name)
    worst = max(worst, float(np.max(np.abs(a - b) / np.maximum(np.abs(a), 1e-6))))
print(f"  max relative disparity difference {worst:.2e}")
sys.exit(0 if worst <= 1e-3 else 1)
PY
line "infer --device cuda equals the CPU (1e-3 relative disparity)" $?

# 2. the GPU benchmark (targets: fp32 >= 1.5x PyTorch CUDA eager, fp16 >= 1.2x autocast)
.venv/bin/python -m bench.infer --device cuda --configs paper@1280x384:64 --images 64 --batch 16 \
  --accuracy-frames 0 > "$W/bench.txt" 2>&1
rc=$?; cat "$W/bench.txt"; line "bench.infer --device cuda" $rc

# 3. the training CUDA smoke path
.venv/bin/python -m planedepth_train.synth --out "$W/world" --drives 2 --frames 8 --width 640 \
  --height 192 --seed 0 --workers 2 >/dev/null 2>&1
TRAIN=(--config tiny --data-root "$W/world" --train-split "$W/world/splits/train_files.txt"
       --val-split "$W/world/splits/val_files.txt" --steps 20 --device cuda
       width=192 height=64 d_min=0.6 d_max=90 autocast=on channels_last=on)
.venv/bin/python -m planedepth_train.train "${TRAIN[@]}" --out "$W/run1" >"$W/train1.log" 2>&1
line "train: 20 steps of stage 1 on CUDA, bf16 autocast, channels_last (log $W/train1.log)" $?
.venv/bin/torchrun --standalone --nproc_per_node "$NGPU" -m planedepth_train.train "${TRAIN[@]}" \
  --out "$W/run_ddp" >"$W/train_ddp.log" 2>&1
line "train: DDP over nccl on $NGPU GPU(s) (log $W/train_ddp.log)" $?
exit $failed
