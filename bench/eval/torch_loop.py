"""The PyTorch eager evaluation loop of bench/eval one_command (the official
`evaluate_depth_HR.py` procedure): the network in PyTorch eager (training-loader resize,
official composition), disparity at the network width, numpy metrics
(tests/reference/protocol.py), GT read from an exported GT folder.

    python -m bench.eval.torch_loop SPEC_JSON

SPEC_JSON holds threads, width, height, batch, gt (the folder of NNNNNN.npy) and images (the
frames in split order). Prints one JSON line: wall_s, net_s (the network alone) and the metrics.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from PIL import Image

from planedepth_train.config import Config
from planedepth_train.data import resize_image
from planedepth_train.models import build_model
from planedepth_train.predict import composed_disparity, network_heads
from planedepth_train.rectify import full_grid
from tests.reference import protocol


def load_batch(paths: list[Path], height: int, width: int) -> tuple[torch.Tensor, torch.Tensor]:
    """(network input [B,3,H,W], full grid) of the images, resized as the training loader does."""
    imgs = [np.asarray(Image.open(q).convert("RGB"), dtype=np.float32) / 255.0 for q in paths]
    x = torch.cat([resize_image(torch.from_numpy(a).permute(2, 0, 1)[None], height, width) for a in imgs])
    return x, full_grid(len(paths), height, width)


def evaluate(spec: dict[str, Any]) -> dict[str, Any]:
    """The timed loop over all frames of `spec`."""
    torch.set_num_threads(spec["threads"])
    torch.manual_seed(0)
    cfg = Config.preset("tiny")
    model = build_model(cfg).eval()
    w, h, b = spec["width"], spec["height"], spec["batch"]
    cfg.width, cfg.height = w, h
    paths, gt_dir = [Path(p) for p in spec["images"]], Path(spec["gt"])
    opts = protocol.Options(pred_kind="disparity")
    t0 = time.perf_counter()
    per, net_s = [], 0.0
    with torch.inference_mode():
        for i in range(0, len(paths), b):
            x, grid = load_batch(paths[i : i + b], h, w)
            t1 = time.perf_counter()
            heads = network_heads(model, x, grid)
            net_s += time.perf_counter() - t1
            disp, _ = composed_disparity(cfg, heads, grid)
            for k, d in enumerate(disp[:, 0].numpy()):
                gt = np.load(gt_dir / f"{i + k:06d}.npy")
                per.append(protocol.evaluate_image(gt, d.astype(np.float32), opts, f"{i + k:06d}"))
    metrics: dict[str, float] = {k: float(np.mean([r[k] for r in per])) for k in protocol.METRICS}
    metrics["n_images"] = len(per)
    return {"wall_s": time.perf_counter() - t0, "net_s": net_s, "metrics": metrics}


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    print(json.dumps(evaluate(json.loads(args[0]))))
    return 0


if __name__ == "__main__":
    sys.exit(main())
