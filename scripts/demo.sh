#!/usr/bin/env bash
# The main job on the bundled default: sets everything up, then runs `planedepth infer`
# with the bundled model on the example frames and prints where the outputs are.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
out=${1:-out/demo}
./target/release/planedepth infer examples/ --out "$out" --overwrite \
  --outputs depth-npy,depth-png,color,ground,confidence,ply,bev
echo "outputs written under $out/"
