"""The training run behind `python -m planedepth_train.train` (the command line, which imports
no torch until it runs, is `train.py`): config, data, model, optimiser, the step loop,
validation and checkpoints.

RUN_DIR gets config.json, last.ckpt (atomic, every `ckpt_every` steps and at each epoch end),
best.ckpt (best validation Abs Rel), log.csv and curves.png.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import DataLoader
from tqdm import tqdm

from .checkpoint import load_checkpoint, read_training_state, rng_state, save_checkpoint, set_rng_state, unwrap
from .config import Config
from .data import (
    StepBatchSampler,
    StereoDataset,
    append_mirrored,
    gt_path,
    image_path,
    load_depth_png,
    load_image,
    read_split,
)
from .distill import distill_objective, load_teacher, stage3_config
from .distributed import barrier, cleanup, gather_objects, init_distributed, mean_over_processes, wrap_model
from .logging_utils import CsvLog
from .losses import build_perceptual, stereo_objective
from .metrics import abs_rel, mean_score
from .models import build_model
from .models.pose import build_pose_net
from .mono import mono_objective, scale_report
from .plots import plot_curves
from .predict import predict
from .schedule import reschedule, setup_optim
from .sequence_data import SequenceDataset, append_mirrored_sequence
from .speed import auto_threads, prepare_model, span
from .stereo_ops import StereoOps, build_stereo_ops
from .supervised import DepthDataset, append_mirrored_depth, depth_objective

log = logging.getLogger("planedepth_train")

#: Called with the step number after each optimiser step, its log row and its checkpoint (the
#: resume tests pass one that kills the process at a known step).
StepHook = Callable[[int], None]


def training_data(root: Path) -> str:
    """What the run trains on, for the exported model's `planedepth.training_data`:
    "synthetic" for a world written by planedepth_train.synth (its synth_config.json), else
    "unknown" (KITTI or another dataset in the KITTI layout)."""
    return "synthetic" if (Path(root) / "synth_config.json").is_file() else "unknown"


def flag_values(args: argparse.Namespace) -> dict[str, Any]:
    """The config fields that the given command-line flags set (flags left out are absent)."""
    flags = {
        "init_from": args.init_from,
        "pretrained": args.pretrained,
        "vgg_weights": args.vgg_weights,
        "photometric": args.photometric,
        "planes": args.planes,
        "steps": args.steps,
        "epochs": args.epochs,
        "mode": args.mode,
        "teacher": args.teacher,
        "sd_label": args.sd_label,
    }
    return {k: v for k, v in flags.items() if v is not None}


def build_config(args: argparse.Namespace) -> Config:
    """Preset, stage preset, `key=value` overrides, then the flags."""
    cfg = Config.preset(args.config).with_stage(args.stage).override(args.overrides)
    cfg = dataclasses.replace(cfg, **flag_values(args))
    if args.epochs is not None:
        cfg.steps = 0
    return stage3_config(cfg.validate())


def resumed_config(args: argparse.Namespace, saved: dict[str, Any]) -> Config:
    """The saved config of a resumed run, plus what this command line says."""
    cfg = Config.from_dict(saved)
    if args.overrides:
        log.warning("resume with overrides %s: the run is no longer an exact continuation", args.overrides)
    cfg = cfg.override(args.overrides)
    if args.steps is not None or args.epochs is not None:
        cfg = dataclasses.replace(cfg, steps=args.steps or 0, epochs=args.epochs or cfg.epochs)
    return cfg.validate()


def seed_all(seed: int) -> None:
    import random

    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def validate(model: torch.nn.Module, cfg: Config, root: Path, split: Path, device: torch.device) -> float | None:
    """Mean per-image Abs Rel with the `planedepth eval` protocol against dense GT PNGs (frames
    without GT or without an evaluated pixel are left out), or None."""
    net = unwrap(model)
    was_training = net.training
    net.eval()
    scores: list[float | None] = []
    for line in read_split(split, allow_empty=True)[: cfg.val_max]:
        gp = gt_path(root, line)
        if gp.is_file():
            gt = load_depth_png(gp)
            pred = predict(net, cfg, load_image(image_path(root, line, line.side)), gt.shape)
            scores.append(abs_rel(gt, pred.depth))
    net.train(was_training)
    return mean_score(scores)


def build_loader(dataset: torch.utils.data.Dataset, sampler: StepBatchSampler, cfg: Config) -> DataLoader:
    """The training loader: `num_workers` processes decode, resize-crop and augment the next
    batches (2 ahead each) while the step runs; items are seeded per sample, so the batches do
    not depend on the worker count."""
    workers = cfg.num_workers
    return DataLoader(
        dataset,
        batch_sampler=sampler,
        num_workers=workers,
        prefetch_factor=2 if workers else None,
        persistent_workers=workers > 0,
    )


def set_threads(cfg: Config, device: torch.device, saved: int | None = None) -> int:
    """torch CPU threads of this process: `threads`, else on a resume the count the run used
    (`saved`, recorded in last.ckpt: the auto rule depends on the machine's load, and another
    count changes the float sums), else the auto rule of speed.py (which samples the machine's
    load for half a second, so only where the threads run the step: on CPU)."""
    if device.type != "cpu":
        return cfg.threads or torch.get_num_threads()
    if saved and cfg.threads and cfg.threads != saved:
        print(
            f"note: threads={cfg.threads} overrides the {saved} thread(s) recorded in the resumed "
            f"checkpoint: the continuation may differ from an uninterrupted run in the last bits",
            file=sys.stderr,
        )
    n = cfg.threads or saved or auto_threads()
    torch.set_num_threads(n)
    return n


def one_step(
    net: Any,
    batch: dict[str, torch.Tensor],
    cfg: Config,
    opt: torch.optim.Optimizer,
    step: int,
    teacher: torch.nn.Module | None = None,
    pose_net: Any = None,
    perceptual: torch.nn.Module | None = None,
    ops: StereoOps | None = None,
) -> Any:
    """One optimiser step on a loader batch (mirrored half appended here); returns the outputs.
    `ops`: the stereo terms' backend (`build_stereo_ops`, built once per run)."""
    if cfg.flip_right:
        mirror = append_mirrored_depth if "depth_l" in batch else append_mirrored
        batch = mirror(batch) if pose_net is None else append_mirrored_sequence(batch)
    if cfg.supervision == "depth":  # the supervised ceiling (a control, supervised.py)
        outp = depth_objective(net, batch, cfg)
    elif pose_net is None or step < cfg.mono_warmup:  # (ms warm-up: stereo alone, pose net idle)
        if teacher is not None:
            outp = distill_objective(net, teacher, batch, cfg, perceptual, ops)
        else:
            outp = stereo_objective(net, batch, cfg, perceptual, ops=ops)
    else:
        outp = mono_objective(net, pose_net, batch, cfg, perceptual, ops)
    opt.zero_grad(set_to_none=True)
    with span("backward"):
        outp.total.backward()
    with span("optimizer"):
        opt.step()
    return outp


def init_weights_from(model: torch.nn.Module, opt: torch.optim.Optimizer, cfg: Config, path: str) -> None:
    """Start a stage from another run's checkpoint: weights and Adam moments; the LR is the
    CONFIGURED one (the official code silently keeps the saved LR; here the configured LR wins)."""
    state = read_training_state(path)  # a weights file has no optimiser state: fresh Adam moments
    unwrap(model).load_state_dict(state["model"])
    if state.get("optimizer"):
        try:
            opt.load_state_dict(state["optimizer"])
        except ValueError as e:
            log.warning("optimizer state of %s not loaded (%s)", path, e)
    for group in opt.param_groups:
        group["lr"] = cfg.lr
        group["initial_lr"] = cfg.lr


def build_dataset(args: argparse.Namespace, cfg: Config) -> StereoDataset | SequenceDataset:
    """Stereo pairs, or temporal sequences for `mode` mono / ms."""
    if cfg.supervision == "depth":
        return DepthDataset(args.data_root, args.train_split, cfg)
    if cfg.mode == "stereo":
        return StereoDataset(args.data_root, args.train_split, cfg)
    need_poses = cfg.mode == "mono" and cfg.mono_scale == "pose_prior"
    return SequenceDataset(args.data_root, args.train_split, cfg, need_poses=need_poses)


@dataclass
class Progress:
    """Where a run stands: the step, the epoch, and the best validation Abs Rel so far."""

    step: int = 0
    epoch: int = 0
    best: float = float("inf")


def restore(
    state: dict[str, Any],
    model: torch.nn.Module,
    pose_net: torch.nn.Module | None,
    opt: torch.optim.Optimizer,
    sched: Any,
    rank: int,
    cfg: Config,
) -> Progress:
    """Loads a `last.ckpt` into the run's objects and RNGs; returns where it stopped. A step
    schedule changed on resume (`milestones=`, `lr_gamma=` in `cfg`) replaces the saved one."""
    model.load_state_dict(state["model"])
    if pose_net is not None:
        pose_net.load_state_dict(state["pose_net"])
    opt.load_state_dict(state["optimizer"])
    sched.load_state_dict(state["scheduler"])
    reschedule(opt, sched, cfg, int(state["epoch"]))
    rngs = state["rng"]
    set_rng_state(rngs[rank] if isinstance(rngs, list) and rank < len(rngs) else rngs)
    return Progress(int(state["step"]), int(state["epoch"]), float(state.get("best", float("inf"))))


@dataclass
class Run:
    """One training invocation's objects, built by `Run.start`."""

    args: argparse.Namespace
    env: Any
    cfg: Config
    model: torch.nn.Module
    pose_net: Any
    opt: torch.optim.Optimizer
    sched: Any
    dataset: StereoDataset | SequenceDataset
    sampler: StepBatchSampler
    teacher: torch.nn.Module | None
    perceptual: torch.nn.Module | None
    ops: StereoOps
    progress: Progress
    start_step: int
    resumed: bool
    warned_no_val: bool = False
    saved_threads: int | None = None  # the thread count recorded in the resumed last.ckpt
    threads: int = 0  # the thread count of this invocation (recorded in last.ckpt)

    @property
    def out(self) -> Path:
        return self.args.out

    @property
    def total(self) -> int:
        return self.sampler.total

    @staticmethod
    def start(args: argparse.Namespace, env: Any) -> Run:
        ckpt = args.out / "last.ckpt"
        state = load_checkpoint(ckpt) if args.resume and ckpt.is_file() else None
        if args.resume and state is None:
            log.info("no %s yet: starting fresh", ckpt)
        cfg = resumed_config(args, state["config"]) if state is not None else build_config(args)
        seed_all(cfg.seed + env.rank)
        dataset = build_dataset(args, cfg)
        if args.val_split is None:
            log.info("no validation: no --val-split given (log.csv gets no val_abs_rel, best.ckpt is not written)")
        elif not read_split(args.val_split, allow_empty=True):
            if env.is_main:
                log.warning(
                    "no validation: the validation split %s is empty (log.csv gets no val_abs_rel, "
                    "best.ckpt is not written)",
                    args.val_split,
                )
            args.val_split = None
        model: torch.nn.Module = build_model(cfg)
        pose_net: torch.nn.Module | None = build_pose_net(cfg.num_ep, cfg.pose_npe) if cfg.mode != "stereo" else None
        opt, sched = setup_optim(model if pose_net is None else torch.nn.ModuleList([model, pose_net]), cfg)
        progress = Progress()
        if state is not None:
            progress = restore(state, model, pose_net, opt, sched, env.rank, cfg)
        elif cfg.init_from:
            init_weights_from(model, opt, cfg, cfg.init_from)
        elif cfg.stage > 1:
            log.warning("stage %d without --init-from: starting from random weights", cfg.stage)
        model = wrap_model(model, env)
        teacher = load_teacher(cfg, env.device) if cfg.stage == 3 else None
        pose_net = wrap_model(pose_net, env) if pose_net is not None else None
        perceptual = build_perceptual(cfg)
        perceptual = perceptual.to(env.device) if perceptual is not None else None
        loader_batch = cfg.batch_size // 2 if cfg.flip_right else cfg.batch_size
        per_epoch = StepBatchSampler(len(dataset), loader_batch, 0, 1, cfg.seed, env.rank, env.world).steps_per_epoch
        total = cfg.steps if cfg.steps > 0 else cfg.epochs * per_epoch
        sampler = StepBatchSampler(len(dataset), loader_batch, progress.step, total, cfg.seed, env.rank, env.world)
        return Run(
            args,
            env,
            cfg,
            model,
            pose_net,
            opt,
            sched,
            dataset,
            sampler,
            teacher,
            perceptual,
            build_stereo_ops(cfg, env.device),
            progress,
            progress.step,
            state is not None,
            saved_threads=int(state["threads"]) if state is not None and state.get("threads") else None,
        )

    def announce(self, threads: int) -> None:
        """Writes config.json and logs the run's shape (main process)."""
        cfg, env = self.cfg, self.env
        self.out.mkdir(parents=True, exist_ok=True)
        (self.out / "stopped.json").unlink(missing_ok=True)
        (self.out / "config.json").write_text(json.dumps(cfg.to_dict(), indent=2) + "\n")
        log.info(
            "config %s stage %d: %d planes, %dx%d, global batch %d on %d process(es) [%s], steps %d..%d",
            cfg.name,
            cfg.stage,
            cfg.n_planes,
            cfg.width,
            cfg.height,
            cfg.batch_size,
            env.world,
            env.device,
            self.start_step,
            self.total,
        )
        log.info("mode %s; %s", cfg.mode, scale_report(cfg))
        log.info(
            "speed: kernel %s, %d torch thread(s), %d loader worker(s), autocast %s, channels_last %s, compile %s",
            cfg.kernel,
            threads,
            cfg.num_workers,
            cfg.autocast,
            cfg.channels_last,
            cfg.compile,
        )

    def checkpoint(self) -> None:
        """Atomic last.ckpt (every process's RNG state) and the curves."""
        rngs = gather_objects(rng_state(), self.env)
        if self.env.is_main:
            p = self.progress
            extra: dict[str, Any] = {
                "best": p.best,
                "training_data": training_data(self.args.data_root),
                "threads": self.threads,
            }
            if self.pose_net is not None:
                extra["pose_net"] = unwrap(self.pose_net).state_dict()
            save_checkpoint(
                self.out / "last.ckpt",
                self.model,
                self.cfg,
                step=p.step,
                epoch=p.epoch,
                optimizer=self.opt,
                scheduler=self.sched,
                rng=rngs,
                extra=extra,
            )
            plot_curves(self.out)

    def validate(self, row: dict[str, Any] | None) -> dict[str, Any] | None:
        """Validation Abs Rel into the log row, best.ckpt when it improves (main process)."""
        p = self.progress
        if self.env.is_main and self.args.val_split is not None:
            abs_rel = validate(self.model, self.cfg, self.args.data_root, self.args.val_split, self.env.device)
            if abs_rel is None and not self.warned_no_val:
                self.warned_no_val = True
                log.warning(
                    "no validation: no frame of the validation split %s has dense ground truth with an "
                    "evaluated pixel (proj_depth/groundtruth under %s)",
                    self.args.val_split,
                    self.args.data_root,
                )
            if abs_rel is not None:
                row = row or {"step": p.step, "epoch": p.epoch, "lr": self.opt.param_groups[0]["lr"]}
                row["val_abs_rel"] = abs_rel
                if abs_rel < p.best:
                    p.best = abs_rel
                    save_checkpoint(
                        self.out / "best.ckpt",
                        self.model,
                        self.cfg,
                        step=p.step,
                        epoch=p.epoch,
                        extra={"val_abs_rel": abs_rel, "training_data": training_data(self.args.data_root)},
                    )
        barrier(self.env)
        return row

    def stop_for_budget(self, t0: float) -> bool:
        """After the --max-minutes budget: checkpoint, write stopped.json and say so."""
        minutes = self.args.max_minutes
        if not minutes or time.time() - t0 <= 60.0 * minutes or self.progress.step >= self.total:
            return False
        self.checkpoint()
        if self.env.is_main:
            (self.out / "stopped.json").write_text(
                json.dumps({"step": self.progress.step, "reason": "max_minutes"}) + "\n"
            )
        log.info("wall-clock budget of %.1f min reached at step %d", minutes, self.progress.step)
        return True


def train_loop(r: Run, net: Any, loader: DataLoader, csv: CsvLog | None, after_step: StepHook | None = None) -> None:
    """The optimiser steps, logging, validation, checkpoints and the budget stop."""
    cfg, env, p = r.cfg, r.env, r.progress
    t0 = time.time()
    r.model.train()
    bar = tqdm(loader, total=len(r.sampler), initial=0, disable=not env.is_main, desc=f"stage {cfg.stage}")
    for batch in bar:
        batch = {k: v.to(env.device, non_blocking=True) for k, v in batch.items()}
        outp = one_step(net, batch, cfg, r.opt, p.step, r.teacher, r.pose_net, r.perceptual, r.ops)
        p.step += 1
        row: dict[str, Any] | None = None
        if p.step % cfg.log_every == 0 or p.step == r.total:
            vals = mean_over_processes({k: float(v.detach()) for k, v in outp.terms.items()}, env)
            row = {
                "step": p.step,
                "epoch": p.epoch,
                "lr": r.opt.param_groups[0]["lr"],
                "sec_per_step": (time.time() - t0) / max(1, p.step - r.start_step),
                **vals,
            }
            bar.set_postfix(loss=f"{vals['total']:.4f}")
        end_of_epoch = p.step % r.sampler.steps_per_epoch == 0
        if end_of_epoch:
            p.epoch += 1
            r.sched.step()
        if (end_of_epoch and cfg.val_every == 0) or (cfg.val_every and p.step % cfg.val_every == 0):
            row = r.validate(row)
        if csv is not None and row is not None:
            csv.write(row)
        if p.step % cfg.ckpt_every == 0 or end_of_epoch or p.step == r.total:
            r.checkpoint()
        if after_step is not None:
            after_step(p.step)
        if r.stop_for_budget(t0):
            break


def run(args: argparse.Namespace, after_step: StepHook | None = None) -> int:
    """The whole training invocation; `after_step` (tests) is called after each step."""
    env = init_distributed(args.device)
    logging.basicConfig(level=logging.INFO if env.is_main else logging.WARNING, format="%(message)s")
    r = Run.start(args, env)
    loader = build_loader(r.dataset, r.sampler, r.cfg)
    threads = r.threads = set_threads(r.cfg, env.device, r.saved_threads)
    net = prepare_model(r.model, r.cfg.channels_last, r.cfg.compile, env.device)
    if env.is_main:
        r.announce(threads)
    csv = CsvLog(r.out, r.start_step if r.resumed else None) if env.is_main else None
    train_loop(r, net, loader, csv, after_step)
    if r.progress.step == r.start_step:
        r.checkpoint()
    if csv is not None:
        csv.close()
        log.info("done: step %d, checkpoint %s", r.progress.step, r.out / "last.ckpt")
    cleanup(env)
    return 0
