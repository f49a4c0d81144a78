"""The PyTorch-eager baseline of `planedepth infer --outputs depth-npy`: the same job on the
same model and images (read, training-loader resize, forward, then `planedepth_train.predict`'s
official composition, bilinear resize back to the input size and metric depth from the config's
baseline; write <stem>_depth.npy).

    python -m bench.infer.torch_infer --checkpoint CKPT | --random-init PRESET --seed S
        --inputs DIR --out DIR [--width 640 --height 192] [--batch 4] [--threads 2] [--bf16 | --fp16]
        [--device cpu|cuda]

``--bf16``: the network under ``torch.autocast(device, bfloat16)`` with channels_last weights and
inputs (the fastest PyTorch CPU path measured on the 2-core CPUs of docs/benchmarks.md); ``--fp16``
the same with float16 (CUDA only). The heads are cast back to fp32 for the composition. With
``--device cuda`` the network runs on the GPU (the composition on the CPU, as planedepth's) and
``net_s`` is measured after ``torch.cuda.synchronize()``.

Prints one JSON line: {"images": n, "wall_s": t, "net_s": t_forward}.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np
import torch
from PIL import Image

from planedepth_train.config import Config
from planedepth_train.data import resize_image
from planedepth_train.predict import depth_maps, network_heads
from planedepth_train.rectify import full_grid


def load_model(args: argparse.Namespace) -> tuple[torch.nn.Module, Config]:
    if args.checkpoint:
        from planedepth_train.checkpoint import model_from_checkpoint

        model, cfg, _ = model_from_checkpoint(args.checkpoint)
        return model, cfg
    from planedepth_train.models import build_model

    torch.manual_seed(args.seed)
    cfg = Config.preset(args.random_init)
    return build_model(cfg).eval(), cfg


def main() -> None:
    p = argparse.ArgumentParser()
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--checkpoint")
    src.add_argument("--random-init")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--inputs", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=192)
    p.add_argument("--batch", type=int, default=4)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--bf16", action="store_true", help="bf16 autocast + channels_last (composition in fp32)")
    p.add_argument("--fp16", action="store_true", help="float16 autocast + channels_last (CUDA)")
    p.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    model, cfg = load_model(args)
    half = args.bf16 or args.fp16
    fmt = torch.channels_last if half else torch.contiguous_format
    dev = torch.device(args.device)
    model = model.to(device=dev, memory_format=fmt)
    dtype = torch.float16 if args.fp16 else torch.bfloat16
    autocast = torch.autocast(args.device, dtype=dtype, enabled=half)
    cfg = dataclasses.replace(cfg, width=args.width, height=args.height)
    paths = sorted(Path(args.inputs).glob("*.png"))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    net_s = 0.0
    with torch.inference_mode():
        for i in range(0, len(paths), args.batch):
            chunk = paths[i : i + args.batch]
            imgs = [np.asarray(Image.open(q).convert("RGB"), dtype=np.float32) / 255.0 for q in chunk]
            x = torch.cat(
                [resize_image(torch.from_numpy(a).permute(2, 0, 1)[None], cfg.height, cfg.width) for a in imgs]
            )
            grid = full_grid(len(chunk), cfg.height, cfg.width)
            t1 = time.perf_counter()
            with autocast:
                x_dev = x.to(dev).contiguous(memory_format=fmt)
                heads = network_heads(model, x_dev, grid.to(dev).contiguous(memory_format=fmt))
            if dev.type == "cuda":
                torch.cuda.synchronize()
                heads = tuple(h.float().cpu() for h in heads)
            net_s += time.perf_counter() - t1
            for q, depth in zip(chunk, depth_maps(cfg, heads, grid, imgs[0].shape[:2])):
                np.save(out / f"{q.stem}_depth.npy", depth)
    print(json.dumps({"images": len(paths), "wall_s": time.perf_counter() - t0, "net_s": net_s}))


if __name__ == "__main__":
    main()
