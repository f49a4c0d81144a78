"""Training entry point (a contract):

    python -m planedepth_train.train --config tiny|paper --data-root DIR --train-split FILE
        --val-split FILE --out RUN_DIR [--stage 1|2|3] [--teacher CKPT] [--steps N | --epochs N] [--resume] [key=value ...]

Under `torchrun --nproc_per_node K` the same command runs DDP (see `distributed.py`).
RUN_DIR gets config.json, last.ckpt (atomic, every `ckpt_every` steps and at each epoch end),
best.ckpt (best validation Abs Rel), log.csv and curves.png.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import os
import signal
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch.utils.data import DataLoader
from tqdm import tqdm

from .checkpoint import load_checkpoint, rng_state, save_checkpoint, set_rng_state, unwrap
from .config import Config, ConfigError
from .distill import SD_LABELS, distill_objective, load_teacher, stage3_config
from .data import DataError, StepBatchSampler, StereoDataset, append_mirrored, gt_path, image_path
from .data import load_depth_png, load_image, read_split, resize_image
from .distributed import barrier, cleanup, gather_objects, init_distributed, mean_over_processes
from .distributed import wrap_model
from .logging_utils import CsvLog
from .losses import build_perceptual, stereo_objective
from .mixture import compose_official, disp_to_depth
from .models import build_model
from .planes import plane_maps
from .plots import plot_curves
from .rectify import full_grid
from .mono import mono_objective, scale_report
from .models.pose import build_pose_net
from .sequence_data import SequenceDataset, append_mirrored_sequence
from .speed import auto_threads, prepare_model, span

log = logging.getLogger("planedepth_train")

#: Garg/Eigen crop as fractions of the GT size (rows, then columns), and the depth range.
GARG_CROP = (0.40810811, 0.99189189, 0.03594771, 0.96405229)
MIN_DEPTH, MAX_DEPTH = 1e-3, 80.0


def parse_args(argv: list[str] | None) -> tuple[argparse.Namespace, list[str]]:
    p = argparse.ArgumentParser(prog="python -m planedepth_train.train", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", default="tiny", help="preset: tiny | paper")
    p.add_argument("--data-root", required=True, type=Path)
    p.add_argument("--train-split", required=True, type=Path)
    p.add_argument("--val-split", type=Path, default=None)
    p.add_argument("--out", required=True, type=Path, help="run directory")
    p.add_argument("--stage", type=int, default=1, choices=[1, 2, 3])
    p.add_argument("--teacher", default=None, help="stage 3: frozen teacher checkpoint (stage 2)")
    p.add_argument("--sd-label", choices=list(SD_LABELS), default=None,
                   help="stage 3 distillation label (default bilateral; docs/distillation.md)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--steps", type=int, default=None, help="total optimiser steps of this stage")
    g.add_argument("--epochs", type=int, default=None)
    p.add_argument("--resume", action="store_true", help="continue RUN_DIR/last.ckpt exactly")
    p.add_argument("--max-minutes", type=float, default=0.0,
                   help="wall-clock budget of this invocation: checkpoint and stop after it (0 = none)")
    p.add_argument("--init-from", default=None, help="start from this checkpoint's weights (stage 2)")
    p.add_argument("--pretrained", default=None, help="torchvision ImageNet ResNet state_dict")
    p.add_argument("--vgg-weights", default=None, help="torchvision VGG19 state_dict (perceptual loss)")
    p.add_argument("--photometric", choices=["mll", "l1"], default=None)
    p.add_argument("--planes", choices=["orthogonal", "vertical-only"], default=None)
    p.add_argument("--device", default="auto", help="auto | cpu | cuda")
    p.add_argument("--mode", choices=["stereo", "mono", "ms"], default=None,
                   help="stereo (default) | mono | ms: temporal neighbours (docs/monocular.md)")
    p.add_argument("overrides", nargs="*", help="key=value config overrides")
    return p.parse_intermixed_args(argv), []


def build_config(args: argparse.Namespace) -> Config:
    cfg = Config.preset(args.config).with_stage(args.stage)
    cfg = cfg.override(args.overrides)
    flags = {"init_from": args.init_from, "pretrained": args.pretrained, "vgg_weights": args.vgg_weights,
             "photometric": args.photometric, "planes": args.planes, "steps": args.steps, "epochs": args.epochs,
             "mode": getattr(args, "mode", None)}
    cfg = cfg.override(f"{k}={v}" for k, v in flags.items() if v is not None)
    sd = {"teacher": args.teacher, "sd_label": args.sd_label}
    cfg = cfg.override(f"{k}={v}" for k, v in sd.items() if v is not None)
    if args.epochs is not None:
        cfg.steps = 0
    return stage3_config(cfg.validate())


def seed_all(seed: int) -> None:
    import random

    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


@torch.no_grad()
def validate(model: torch.nn.Module, cfg: Config, root: Path, split: Path, device: torch.device) -> float | None:
    """Mean per-image Abs Rel with the `planedepth eval` protocol against dense GT PNGs, or None."""
    net = unwrap(model)
    was_training = net.training
    net.eval()
    errors: list[float] = []
    for line in read_split(split, allow_empty=True)[: cfg.val_max]:
        gp = gt_path(root, line)
        if not gp.is_file():
            continue
        gt = torch.from_numpy(load_depth_png(gp))
        img = resize_image(load_image(image_path(root, line, line.side))[None], cfg.height, cfg.width)
        grid = full_grid(1, cfg.height, cfg.width)
        logits, sigma, residual = net(img.to(device), grid.to(device))
        dp, mask = plane_maps(cfg, residual, grid.to(device), cfg.width)
        disp, _ = compose_official(logits, sigma, dp, mask)
        disp = F.interpolate(disp, size=gt.shape, mode="bilinear", align_corners=False)
        pred = disp_to_depth(disp, cfg.width, 1.0, cfg.baseline)[0, 0].cpu()
        h, w = gt.shape
        crop = torch.zeros_like(gt, dtype=torch.bool)
        crop[int(GARG_CROP[0] * h) : int(GARG_CROP[1] * h), int(GARG_CROP[2] * w) : int(GARG_CROP[3] * w)] = True
        valid = (gt > MIN_DEPTH) & (gt < MAX_DEPTH) & crop
        if valid.sum() == 0:
            continue
        p, t = pred[valid].clamp(MIN_DEPTH, MAX_DEPTH), gt[valid]
        errors.append(float(((p - t).abs() / t).mean()))
    net.train(was_training)
    return float(np.mean(errors)) if errors else None


def setup_optim(model: torch.nn.Module, cfg: Config) -> tuple[torch.optim.Optimizer, Any]:
    """Adam (official betas) and the step schedule. The fused Adam kernel (one pass over all
    parameters; 6x faster than the per-tensor loop on CPU) unless `kernel=reference`."""
    fused = cfg.kernel == "fused" and all(p.dtype in (torch.float32, torch.float64) for p in model.parameters())
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, betas=(cfg.beta1, cfg.beta2), fused=fused or None)
    sched = torch.optim.lr_scheduler.MultiStepLR(opt, milestones=[int(m) for m in cfg.milestones], gamma=cfg.lr_gamma)
    return opt, sched


def build_loader(dataset: torch.utils.data.Dataset, sampler: StepBatchSampler, cfg: Config) -> DataLoader:
    """The training loader: `num_workers` processes decode, resize-crop and augment the next
    batches (2 ahead each) while the step runs; items are seeded per sample, so the batches do
    not depend on the worker count."""
    workers = cfg.num_workers
    return DataLoader(dataset, batch_sampler=sampler, num_workers=workers,
                      prefetch_factor=2 if workers else None, persistent_workers=workers > 0)


def set_threads(cfg: Config, device: torch.device) -> int:
    """torch CPU threads of this process: `threads`, or the auto rule of speed.py."""
    n = cfg.threads or auto_threads()
    if device.type == "cpu":
        torch.set_num_threads(n)
    return n


def one_step(net: Any, batch: dict[str, torch.Tensor], cfg: Config, opt: torch.optim.Optimizer, step: int,
             teacher: torch.nn.Module | None = None, pose_net: Any = None,
             perceptual: torch.nn.Module | None = None) -> Any:
    """One optimiser step on a loader batch (mirrored half appended here); returns the outputs."""
    if cfg.flip_right:
        batch = append_mirrored(batch) if pose_net is None else append_mirrored_sequence(batch)
    if pose_net is None or step < cfg.mono_warmup:  # (ms warm-up: stereo alone, pose net idle)
        if teacher is not None:
            outp = distill_objective(net, teacher, batch, cfg, perceptual)
        else:
            outp = stereo_objective(net, batch, cfg, perceptual)
    else:
        outp = mono_objective(net, pose_net, batch, cfg, perceptual)
    opt.zero_grad(set_to_none=True)
    with span("backward"):
        outp.total.backward()
    with span("optimizer"):
        opt.step()
    return outp


def init_weights_from(model: torch.nn.Module, opt: torch.optim.Optimizer, cfg: Config, path: str) -> None:
    """Start a stage from another run's checkpoint: weights and Adam moments; the LR is the
    CONFIGURED one (the official code silently keeps the saved LR; here the configured LR wins)."""
    state = load_checkpoint(path)
    unwrap(model).load_state_dict(state["model"])
    if state.get("optimizer"):
        try:
            opt.load_state_dict(state["optimizer"])
        except ValueError as e:
            log.warning("optimizer state of %s not loaded (%s)", path, e)
    for group in opt.param_groups:
        group["lr"] = cfg.lr
        group["initial_lr"] = cfg.lr


def run(args: argparse.Namespace) -> int:
    env = init_distributed(args.device)
    logging.basicConfig(level=logging.INFO if env.is_main else logging.WARNING, format="%(message)s")
    out: Path = args.out
    ckpt = out / "last.ckpt"
    resume_state = load_checkpoint(ckpt) if args.resume and ckpt.is_file() else None
    if args.resume and resume_state is None:
        log.info("no %s yet: starting fresh", ckpt)
    if resume_state is not None:  # the saved config, plus what this command line says
        cfg = dataclasses.replace(Config.from_dict(resume_state["config"]), debug_kill_at=0)
        if args.overrides:
            log.warning("resume with overrides %s: the run is no longer an exact continuation", args.overrides)
        cfg = cfg.override(args.overrides)
        if args.steps is not None or args.epochs is not None:
            cfg = cfg.override([f"steps={args.steps or 0}", f"epochs={args.epochs or cfg.epochs}"])
        cfg.validate()
    else:
        cfg = build_config(args)
    seed_all(cfg.seed + env.rank)
    dataset = StereoDataset(args.data_root, args.train_split, cfg) if cfg.mode == "stereo" else \
        SequenceDataset(args.data_root, args.train_split, cfg, need_poses=cfg.mode == "mono" and cfg.mono_scale == "pose_prior")
    if args.val_split is not None and not read_split(args.val_split, allow_empty=True):
        log.info("validation split %s is empty: no validation", args.val_split)
        args.val_split = None
    loader_batch = cfg.batch_size // 2 if cfg.flip_right else cfg.batch_size
    model = build_model(cfg)
    pose_net = build_pose_net(cfg.num_ep, cfg.pose_npe) if cfg.mode != "stereo" else None
    opt, sched = setup_optim(model if pose_net is None else torch.nn.ModuleList([model, pose_net]), cfg)
    start_step, epoch, best = 0, 0, float("inf")
    if resume_state is not None:
        model.load_state_dict(resume_state["model"])
        if pose_net is not None:
            pose_net.load_state_dict(resume_state["pose_net"])
        opt.load_state_dict(resume_state["optimizer"])
        sched.load_state_dict(resume_state["scheduler"])
        start_step, epoch = int(resume_state["step"]), int(resume_state["epoch"])
        best = float(resume_state.get("best", best))
        rngs = resume_state["rng"]
        set_rng_state(rngs[env.rank] if isinstance(rngs, list) and env.rank < len(rngs) else rngs)
    elif cfg.init_from:
        init_weights_from(model, opt, cfg, cfg.init_from)
    elif cfg.stage > 1:
        log.warning("stage %d without --init-from: starting from random weights", cfg.stage)
    model = wrap_model(model, env)
    teacher = load_teacher(cfg, env.device) if cfg.stage == 3 else None
    pose_net = wrap_model(pose_net, env) if pose_net is not None else None
    perceptual = build_perceptual(cfg)
    if perceptual is not None:
        perceptual = perceptual.to(env.device)
    sampler = StepBatchSampler(len(dataset), loader_batch, 0, 1, cfg.seed, env.rank, env.world)
    total = cfg.steps if cfg.steps > 0 else cfg.epochs * sampler.steps_per_epoch
    sampler = StepBatchSampler(len(dataset), loader_batch, start_step, total, cfg.seed, env.rank, env.world)
    loader = build_loader(dataset, sampler, cfg)
    threads = set_threads(cfg, env.device)
    net = prepare_model(model, cfg.channels_last, cfg.compile, env.device)
    if env.is_main:
        out.mkdir(parents=True, exist_ok=True)
        (out / "stopped.json").unlink(missing_ok=True)
        (out / "config.json").write_text(json.dumps(cfg.to_dict(), indent=2) + "\n")
        log.info("config %s stage %d: %d planes, %dx%d, global batch %d on %d process(es) [%s], steps %d..%d",
                 cfg.name, cfg.stage, cfg.n_planes, cfg.width, cfg.height, cfg.batch_size, env.world,
                 env.device, start_step, total)
        log.info("mode %s; %s", cfg.mode, scale_report(cfg))
        log.info("speed: kernel %s, %d torch thread(s), %d loader worker(s), autocast %s, channels_last %s, "
                 "compile %s", cfg.kernel, threads, cfg.num_workers, cfg.autocast, cfg.channels_last, cfg.compile)
    csv = CsvLog(out, start_step if resume_state is not None else None) if env.is_main else None

    def checkpoint(step: int) -> None:
        rngs = gather_objects(rng_state(), env)
        if env.is_main:
            save_checkpoint(ckpt, model, cfg, step=step, epoch=epoch, optimizer=opt, scheduler=sched,
                            rng=rngs, extra={"best": best, **({"pose_net": unwrap(pose_net).state_dict()} if pose_net is not None else {})})
            plot_curves(out)

    step, t0 = start_step, time.time()
    model.train()
    bar = tqdm(loader, total=len(sampler), initial=0, disable=not env.is_main, desc=f"stage {cfg.stage}")
    for batch in bar:
        batch = {k: v.to(env.device, non_blocking=True) for k, v in batch.items()}
        outp = one_step(net, batch, cfg, opt, step, teacher, pose_net, perceptual)
        step += 1
        row: dict[str, Any] | None = None
        if step % cfg.log_every == 0 or step == total:
            vals = mean_over_processes({k: float(v.detach()) for k, v in outp.terms.items()}, env)
            row = {"step": step, "epoch": epoch, "lr": opt.param_groups[0]["lr"],
                   "sec_per_step": (time.time() - t0) / max(1, step - start_step), **vals}
            bar.set_postfix(loss=f"{vals['total']:.4f}")
        end_of_epoch = step % sampler.steps_per_epoch == 0
        if end_of_epoch:
            epoch += 1
            sched.step()
        if (end_of_epoch and cfg.val_every == 0) or (cfg.val_every and step % cfg.val_every == 0):
            if env.is_main and args.val_split is not None:
                abs_rel = validate(model, cfg, args.data_root, args.val_split, env.device)
                if abs_rel is not None:
                    row = row or {"step": step, "epoch": epoch, "lr": opt.param_groups[0]["lr"]}
                    row["val_abs_rel"] = abs_rel
                    if abs_rel < best:
                        best = abs_rel
                        save_checkpoint(out / "best.ckpt", model, cfg, step=step, epoch=epoch,
                                        extra={"val_abs_rel": abs_rel})
            barrier(env)
        if csv is not None and row is not None:
            csv.write(row)
        if step % cfg.ckpt_every == 0 or end_of_epoch or step == total:
            checkpoint(step)
        if cfg.debug_kill_at and step == cfg.debug_kill_at:
            os.kill(os.getpid(), signal.SIGKILL)
        if args.max_minutes and time.time() - t0 > 60.0 * args.max_minutes and step < total:
            checkpoint(step)
            if env.is_main:
                (out / "stopped.json").write_text(json.dumps({"step": step, "reason": "max_minutes"}) + "\n")
            log.info("wall-clock budget of %.1f min reached at step %d", args.max_minutes, step)
            break
    if step == start_step:
        checkpoint(step)
    if csv is not None:
        csv.close()
        log.info("done: step %d, checkpoint %s", step, ckpt)
    cleanup(env)
    return 0


def main(argv: list[str] | None = None) -> int:
    args, _ = parse_args(argv)
    try:
        return run(args)
    except (ConfigError, DataError, FileNotFoundError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
