"""Markdown tables (for docs/performance.md) from bench/out/infer/results.json.

    .venv/bin/python bench/infer/table.py [results.json]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
NAMES = {"torch-fp32": "PyTorch eager fp32", "torch-bf16": "PyTorch eager bf16 autocast + channels_last",
         "rust-fp32": "`planedepth infer` fp32", "rust-int8": "`planedepth infer` int8 QDQ (float heads)",
         "rust-int8all": "`planedepth infer` int8 QDQ (heads quantised too)"}
STAGES = ("decode", "resize", "batch", "network", "compose", "encode", "write")


def main() -> None:
    path = Path(sys.argv[1]) if len(sys.argv) > 1 else REPO / "bench" / "out" / "infer" / "results.json"
    res = json.loads(path.read_text())
    print("| config | path | images | img/s | × PyTorch fp32 | × PyTorch bf16 | network ms/img | network GFLOP/s "
          "| Rust outside network | max / median rel. depth diff vs PyTorch fp32 |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in res["rows"]:
        out = f"{100 * r['outside_network_share']:.1f} %" if "outside_network_share" in r else "–"
        diff = ("–" if r["path"] == "torch-fp32"
                else f"{r['max_rel_depth_diff_vs_torch_fp32']:.1e} / {r['median_rel_depth_diff_vs_torch_fp32']:.1e}")
        print(f"| `{r['config']}` {r['size']} | {NAMES[r['path']]} | {r['images']} | {r['images_per_s']:.2f} "
              f"| **{r['ratio_vs_torch_fp32']:.2f}** | **{r['ratio_vs_torch_bf16']:.2f}** | {r['network_ms_per_image']:.0f} "
              f"| {r['network_gflop_per_s']:.0f} | {out} | {diff} |")
    print("\n| config | path | " + " | ".join(STAGES) + " |")
    print("|---|---|" + "---|" * len(STAGES))
    for r in res["rows"]:
        if "stages_ms_per_image" in r:
            s = r["stages_ms_per_image"]
            print(f"| `{r['config']}` {r['size']} | {r['path']} | " + " | ".join(f"{s[k]:.0f}" for k in STAGES) + " |")
    mm = res["matmul"]
    print(f"\nmatmul {mm['n']}×{mm['n']} on {mm['threads']} threads (torch): fp32 {mm['fp32_gflop_per_s']:.0f} GFLOP/s, "
          f"bf16 {mm['bf16_gflop_per_s']:.0f} GFLOP/s")
    print("\n| model | variant | frames | Abs Rel | Δ Abs Rel | ground IoU | Δ ground IoU |")
    print("|---|---|---|---|---|---|---|")
    for a in res["accuracy"]:
        print(f"| {a['model']} | {a['variant']} | {a['frames']} | {a['abs_rel']:.5f} | {a['abs_rel_delta']:+.5f} "
              f"| {a['ground_iou']:.4f} | {a['ground_iou_delta']:+.4f} |")
    print(f"\nload average (1/5/15 min): start {tuple(round(x, 2) for x in res['load_average_start'])}, "
          f"end {tuple(round(x, 2) for x in res['load_average_end'])}")


if __name__ == "__main__":
    main()
