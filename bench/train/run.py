"""bench/train: seconds per training step, reference path against the fast path, side by side.

    .venv/bin/python -m bench.train [--recipes tiny@192x64,tiny@640x192,paper@640x192]
        [--stages 1,3] [--threads 1,2] [--paths reference,fast] [--steps 8] [--warmup 2]

Per recipe, stage and thread count one child process trains every path on a small synthetic
world (the real loader, objective, backward and Adam step: `planedepth_train.trainer.one_step`),
the paths' steps interleaved (round s: path A's step s, then B's; the next round B first), and
reports the median seconds per step, pairs per second and a per-part table (means) (encoder,
decoder, heads, plane maps + composition, warp + likelihood, smoothness, teacher, backward,
optimizer, waiting for data). After every step the same child times the network alone on the
same batch (forward, backward of a fixed linear function of its outputs, Adam step):
"plane + loss" = median step - median network-only. "step ×" is the ratio of the median steps,
"paired step ×" the median over rounds of the reference's step over the path's step in the
same round (on a shared host one core's speed drifts by tens of percent within a minute).

- reference: the official algorithm as the code has it (`kernel=reference`: per-plane 2-D
  grid_sample of RGB, logit and sigma), data loading on the training thread, eager fp32.
- fast: the defaults (`kernel=fused`, one loader worker with prefetch, speed.py's rules).

Recipes: tiny@192x64 is bench/learn's (192x64 crops of a 640x192 world, batch 2 + 2 mirrored);
tiny@640x192 the tiny preset (batch 2 + 2); paper@640x192 ResNet-50 + DenseASPP (batch 1 + 1,
the official per-GPU batch). Stage 3 keeps the recipe's size with a random-init frozen teacher.
Writes bench/out/train.json and prints a markdown table.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
PY = sys.executable

#: recipe -> (preset, overrides). bench/learn's recipe is its variants.BASE.
RECIPES = {
    "tiny@192x64": (
        "tiny",
        [
            "width=192",
            "height=64",
            "d_min=0.6",
            "d_max=90",
            "scale_min=0.44",
            "scale_max=0.88",
            "lr=2e-4",
            "milestones=",
        ],
    ),
    "tiny@640x192": ("tiny", ["batch_size=4"]),
    "paper@640x192": ("paper", ["batch_size=2"]),
}
PATHS = {
    "reference": ["kernel=reference", "num_workers=0", "autocast=off", "channels_last=off", "compile=off"],
    "fast": [],
}


def parse(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--recipes", default="tiny@192x64,tiny@640x192,paper@640x192")
    p.add_argument("--stages", default="1,3")
    p.add_argument("--threads", default="1,2")
    p.add_argument("--paths", default="reference,fast")
    p.add_argument("--steps", type=int, default=8, help="timed steps per run (after --warmup)")
    p.add_argument("--warmup", type=int, default=2)
    p.add_argument("--work", type=Path, default=Path("/tmp/planedepth-bench-train"))
    p.add_argument("--json", type=Path, default=REPO / "bench" / "out" / "train.json")
    p.add_argument("--child", default=None, help=argparse.SUPPRESS)
    return p.parse_args(argv)


def world(work: Path) -> Path:
    """A small 640x192 synthetic world (2 drives x 12 frames), made once."""
    root = work / "world"
    if not (root / "splits" / "train_files.txt").is_file():
        subprocess.run(
            [
                PY,
                "-m",
                "planedepth_train.synth",
                "--out",
                str(root),
                "--drives",
                "2",
                "--frames",
                "12",
                "--width",
                "640",
                "--height",
                "192",
                "--test-drives",
                "1",
                "--val-fraction",
                "0",
                "--lidar",
                "none",
                "--seed",
                "3",
            ],
            check=True,
            cwd=REPO,
            stdout=subprocess.DEVNULL,
        )
    return root


class _Runner:
    """One path's model, optimiser, loader and timings inside the child process."""

    def __init__(self, spec: dict, path: str) -> None:
        import torch

        from planedepth_train.config import Config
        from planedepth_train.data import StepBatchSampler, StereoDataset
        from planedepth_train.distill import freeze
        from planedepth_train.models import build_model
        from planedepth_train.schedule import setup_optim
        from planedepth_train.speed import Spans
        from planedepth_train.stereo_ops import build_stereo_ops
        from planedepth_train.trainer import build_loader, set_threads

        preset, over = RECIPES[spec["recipe"]]
        cfg = Config.preset(preset).override(over + PATHS[path] + [f"threads={spec['threads']}"])
        if spec["stage"] == 3:  # stage-3 losses and batch at the recipe's size
            cfg = cfg.override(
                ["stage=3", "flip_right=false", "do_crop=false", f"batch_size={max(1, cfg.batch_size // 2)}"]
            )
        self.cfg = cfg.validate()
        self.path = path
        self.threads = set_threads(cfg, torch.device("cpu"))
        torch.manual_seed(0)
        root = Path(spec["world"])
        dataset = StereoDataset(root, root / "splits" / "train_files.txt", cfg)
        self.loader_batch = cfg.batch_size // 2 if cfg.flip_right else cfg.batch_size
        n = spec["warmup"] + spec["steps"]
        sampler = StepBatchSampler(len(dataset), self.loader_batch, 0, n, cfg.seed)
        self.it = iter(build_loader(dataset, sampler, cfg))
        self.model = build_model(cfg)
        self.teacher = freeze(build_model(cfg)) if spec["stage"] == 3 else None
        self.opt, _ = setup_optim(self.model, cfg)
        self.ops = build_stereo_ops(cfg)  # as a training run builds it: once
        self.spans, self.times, self.waits, self.net_times = Spans(), [], [], []
        self.weights: list | None = None

    def step(self, s: int, timed: bool) -> None:
        """A training step, then the network alone on the same batch (forward, backward of a
        fixed linear function of its outputs, Adam)."""
        import torch

        from planedepth_train.data import append_mirrored
        from planedepth_train.speed import recording
        from planedepth_train.trainer import one_step

        t0 = time.perf_counter()
        batch = next(self.it)
        t1 = time.perf_counter()
        if timed:
            with recording(self.spans):
                one_step(self.model, batch, self.cfg, self.opt, s, self.teacher, ops=self.ops)
        else:
            one_step(self.model, batch, self.cfg, self.opt, s, self.teacher, ops=self.ops)
        t2 = time.perf_counter()
        full = append_mirrored(batch) if self.cfg.flip_right else batch
        if self.weights is None:
            g = torch.Generator().manual_seed(0)
            with torch.no_grad():
                self.weights = [torch.randn(o.shape, generator=g) for o in self.model(full["aug_l"], full["grid"])]
        t3 = time.perf_counter()
        outs = self.model(full["aug_l"], full["grid"])
        loss = sum((o * w).mean() for o, w in zip(outs, self.weights))
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        self.opt.step()
        if timed:
            self.times.append(t2 - t0)
            self.waits.append(t1 - t0)
            self.net_times.append(time.perf_counter() - t3)

    def result(self, spec: dict) -> dict:
        k = len(self.times)
        parts = {name: v / k for name, v in self.spans.total.items()}
        parts["data wait"] = sum(self.waits) / k
        step, net = statistics.median(self.times), statistics.median(self.net_times)
        return {
            **{x: v for x, v in spec.items() if x != "paths"},
            "path": self.path,
            "torch_threads": self.threads,
            "workers": self.cfg.num_workers,
            "kernel": self.cfg.kernel,
            "sec_per_step": step,
            "pairs_per_s": self.loader_batch / step,
            "network_only_s": net,
            "plane_loss_s": step - net,
            "parts_s": parts,
            "steps_s": self.times,
            "network_steps_s": self.net_times,
        }


def child(spec: dict) -> list[dict]:
    """Timed runs of every path in one fresh process (thread settings do not leak between
    recipes), their steps interleaved (path A step s, path B step s, A step s+1, ...) so that
    every path sees the same machine: on a shared host the speed of one core drifts by tens of
    percent within a minute, which separate runs would read as a difference of the paths."""
    runners = [_Runner(spec, path) for path in spec["paths"]]
    for s in range(spec["warmup"] + spec["steps"]):
        for r in runners if s % 2 == 0 else runners[::-1]:  # alternate who goes first
            r.step(s, s >= spec["warmup"])
    return [r.result(spec) for r in runners]


def run_child(spec: dict) -> list[dict]:
    env = {**os.environ, "OMP_NUM_THREADS": str(spec["threads"])}
    r = subprocess.run(
        [PY, "-m", "bench.train", "--child", json.dumps(spec)], capture_output=True, text=True, cwd=REPO, env=env
    )
    if r.returncode != 0:
        raise SystemExit(f"error: child {spec} failed:\n{r.stderr[-3000:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


PART_ORDER = (
    "encoder",
    "decoder",
    "heads",
    "planes",
    "likelihood",
    "smoothness",
    "teacher",
    "backward",
    "optimizer",
    "data wait",
)


def paired(ref: dict, r: dict) -> float:
    """Median over rounds of reference step / this path's step (the two ran back to back in
    each round, so the drift of the machine's speed cancels)."""
    return statistics.median(a / b for a, b in zip(ref["steps_s"], r["steps_s"]))


def table(rows: list[dict]) -> str:
    head = (
        "| recipe | stage | threads | path | s/step | pairs/s | network-only s | plane+loss s | "
        "step × | paired step × | plane+loss × |\n|---|---|---|---|---|---|---|---|---|---|---|"
    )
    lines = [head]
    ref = {(r["recipe"], r["stage"], r["threads"]): r for r in rows if r["path"] == "reference"}
    for r in rows:
        b = ref.get((r["recipe"], r["stage"], r["threads"]))
        sx = f"{b['sec_per_step'] / r['sec_per_step']:.2f}" if b else "–"
        qx = f"{paired(b, r):.2f}" if b else "–"
        if not b:
            px = "–"
        elif r["plane_loss_s"] <= 0.02 * r["sec_per_step"]:  # within the step's noise: no ratio
            px = f"> {b['plane_loss_s'] / (0.02 * r['sec_per_step']):.0f} (below noise)"
        else:
            px = f"{b['plane_loss_s'] / r['plane_loss_s']:.2f}"
        lines.append(
            f"| {r['recipe']} | {r['stage']} | {r['threads']} | {r['path']} | {r['sec_per_step']:.3f} | "
            f"{r['pairs_per_s']:.2f} | {r['network_only_s']:.3f} | {r['plane_loss_s']:.3f} | {sx} | {qx} | "
            f"{px} |"
        )
    lines += [
        "",
        "Per part (seconds per step; forward parts, then backward of everything, Adam, data):",
        "",
        "| recipe | stage | threads | path | " + " | ".join(PART_ORDER) + " |",
        "|---" * (4 + len(PART_ORDER)) + "|",
    ]
    for r in rows:
        vals = " | ".join(f"{r['parts_s'][p]:.3f}" if p in r["parts_s"] else "–" for p in PART_ORDER)
        lines.append(f"| {r['recipe']} | {r['stage']} | {r['threads']} | {r['path']} | {vals} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    a = parse(argv)
    if a.child is not None:
        print(json.dumps(child(json.loads(a.child))))
        return 0
    recipes = [r for r in a.recipes.split(",") if r]
    bad = [r for r in recipes if r not in RECIPES] + [p for p in a.paths.split(",") if p not in PATHS]
    if bad:
        raise SystemExit(f"error: unknown recipe or path {bad}; known: {list(RECIPES)}, {list(PATHS)}")
    root = world(a.work)
    load0 = os.getloadavg()
    rows = []
    for recipe in recipes:
        for stage in (int(s) for s in a.stages.split(",")):
            for threads in (int(t) for t in a.threads.split(",")):
                spec = {
                    "recipe": recipe,
                    "stage": stage,
                    "threads": threads,
                    "paths": a.paths.split(","),
                    "steps": a.steps,
                    "warmup": a.warmup,
                    "world": str(root),
                }
                for r in run_child(spec):
                    print(
                        f"{recipe} stage {stage} threads {threads} {r['path']}: {r['sec_per_step']:.3f} s/step "
                        f"(network {r['network_only_s']:.3f})",
                        flush=True,
                    )
                    rows.append(r)
    text = table(rows)
    print(text)
    meta = {
        "load_before": load0,
        "load_after": os.getloadavg(),
        "cpu": platform.processor() or platform.machine(),
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
    }
    a.json.parent.mkdir(parents=True, exist_ok=True)
    tmp = a.json.with_suffix(".json.part")
    tmp.write_text(json.dumps({"meta": meta, "rows": rows}, indent=1) + "\n")
    tmp.replace(a.json)
    a.json.with_suffix(".md").write_text(text + "\n")
    print(f"load average before {load0[0]:.2f}, after {meta['load_after'][0]:.2f}; wrote {a.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
