"""bench/distill: accuracy of the three self-distillation labels (paper Table "distillation label").

On a synthetic KITTI-layout world (dense true depth; 3 drives x 40 frames at 640x192, one test
drive) and a briefly trained tiny stage-1 -> stage-2 model (32 planes, 192x64), the teacher (`planedepth_train.distill.run_teacher`) runs on every test frame and its
mirror; the labels "pp" (plain post-processing), "unilateral" (FAL-Net mask) and "bilateral"
(paper Eq. disp_pp), plus the teacher's own d and d_ff, are scored against the true depth with
the eval protocol (disparity bilinearly resized to the GT size, metric depth B f_x W / d,
1e-3 < gt < 80, Garg crop, prediction clamped to [1e-3, 80], mean of per-image Abs Rel).
Also: Abs Rel on the mask bands (M_RL^L or M_LR^L < 0.9, where the masks move the labels),
their share of the pixels (GT size, before the crop), and the share of pixels with each mask < 0.5.

On a synthetic world (dense true depth, synth_config.json) it also splits the pixels by the
geometrically TRUE occlusion (`distill.true_occlusion` of the true disparity): "hidden R" (left
pixels the right camera cannot see: where d should have artefacts and M_RL^L should be 0),
"hidden M" (pixels a camera one baseline to the left cannot see: where d_ff should have
artefacts and M_LR^L should be 0), each split into the bands beside objects ("obj") and the
image border the other camera never sees ("bord"), and the rest; it scores the labels rebuilt with the true masks
(`*_true_masks`: what perfect masks would give with this teacher), and the precision and recall
of M_RL^L < 0.5 and M_LR^L < 0.5 against the true bands. This separates the two things the
paper's ordering needs: a teacher whose d and d_ff really fail on opposite sides, and masks
that find those sides.

  # everything (synth world, a few minutes of niced CPU training, scoring):
  .venv/bin/python bench/distill/run.py --work /tmp/sd_bench
  # score an existing world and checkpoint only:
  .venv/bin/python bench/distill/run.py --data DIR --ckpt RUN/last.ckpt

Prints a table and writes bench/out/distill.json (or --json PATH); `--picture PNG
[--picture-frame N]` also draws one test frame (bench/distill/picture.py).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

REPO = Path(__file__).resolve().parents[2]
OUT = REPO / "bench" / "out" / "distill.json"
#: A pixel is in an occlusion band when M_RL^L or M_LR^L is below this.
BAND = 0.9
#: The true-occlusion regions split into the bands beside objects and the image borders, with
#: their table headings ("hid R": hidden in the right view, d should fail; "hid M": hidden from a
#: camera one baseline to the left, d_ff should fail).
SIDES = {"right_objects": "hid R obj", "right_border": "hid R bord", "mirror_objects": "hid M obj",
         "mirror_border": "hid M bord"}
#: The labels rebuilt with the geometrically true masks (synthetic world only): what perfect
#: masks would give with this teacher's d and d_ff.
ORACLES = ("unilateral_true_masks", "bilateral_true_masks")
#: Frames (the first ones) on which the receptive-field offset of d and d_ff is measured.
LOOK_FRAMES = 3
GARG = (0.40810811, 0.99189189, 0.03594771, 0.96405229)
#: The small plane set and sizes of the bench model (shared 2-core CPU, <= 10 min of training):
#: stage 1 with the resize-crop at 192x64, then a stage-2 style no-crop full-frame finetune kept at
#: 192x64 (the 2x stage-2 size costs 4x per step), which is also the size the labels are built at.
PLANES = ["n_vertical=25", "n_ground=7"]
S1 = ["--steps", "125", "width=192", "height=64", "ckpt_every=25", "log_every=10", "lr=3e-4"]
S2 = ["--steps", "25", "width=192", "height=64", "ckpt_every=5", "log_every=5", "lr=7.5e-5"]


def sh(cmd: list[str]) -> float:
    t = time.time()
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    subprocess.run(["nice", "-n", "10", *cmd], check=True, env=env, cwd=REPO)
    return time.time() - t


def prepare(work: Path, seed: int) -> tuple[Path, Path, dict[str, float]]:
    """Synthetic world + stage 1 + stage 2 (tiny); returns (data root, stage-2 ckpt, wall times)."""
    py, data = sys.executable, work / "world"
    times = {"synth_s": sh([py, "-m", "planedepth_train.synth", "--out", str(data), "--drives", "3", "--frames", "40",
                            "--seed", str(seed), "--width", "640", "--height", "192", "--lidar", "none"])}
    base = [py, "-m", "planedepth_train.train", "--config", "tiny", "--data-root", str(data),
            "--train-split", str(data / "splits" / "train_files.txt")]
    times["stage1_s"] = sh([*base, "--out", str(work / "s1"), *S1, *PLANES])
    times["stage2_s"] = sh([*base, "--stage", "2", "--init-from", str(work / "s1" / "last.ckpt"),
                            "--out", str(work / "s2"), *S2, *PLANES])
    return data, work / "s2" / "last.ckpt", times


def abs_rel(disp: torch.Tensor, gt: torch.Tensor, width: int, baseline: float, where: torch.Tensor | None = None
            ) -> float | None:
    """Eval-protocol Abs Rel of a [1,1,h,w] disparity against GT [H,W]; `where` [H,W] restricts it."""
    from planedepth_train.mixture import disp_to_depth

    d = F.interpolate(disp, size=gt.shape, mode="bilinear", align_corners=False)
    pred = disp_to_depth(d, width, 1.0, baseline)[0, 0]
    h, w = gt.shape
    crop = torch.zeros_like(gt, dtype=torch.bool)
    crop[int(GARG[0] * h) : int(GARG[1] * h), int(GARG[2] * w) : int(GARG[3] * w)] = True
    valid = (gt > 1e-3) & (gt < 80) & crop
    if where is not None:
        valid &= where
    if valid.sum() == 0:
        return None
    p, t = pred[valid].clamp(1e-3, 80), gt[valid]
    return float(((p - t).abs() / t).mean())


def to_gt(x: torch.Tensor, gt: torch.Tensor, mode: str = "bilinear") -> torch.Tensor:
    """[B,C,h,w] resized to the GT size (bilinear, align_corners=False, as the eval protocol; or nearest)."""
    extra = {} if mode == "nearest" else {"align_corners": False}
    return F.interpolate(x, size=gt.shape, mode=mode, **extra)


def true_bands(data: Path, gt: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None:
    """(hidden in the right view, hidden from the mirror camera, true disparity) [H,W] from the
    dense true depth.

    Only for a synthetic world (its synth_config.json gives f and the baseline at the GT size and
    its depth is dense; sky = 0 counts as infinitely far); None on real KITTI (sparse lidar GT).
    """
    from planedepth_train.distill import true_occlusion

    conf = data / "synth_config.json"
    if not conf.is_file():
        return None
    c = json.loads(conf.read_text())
    disp = torch.where(gt > 0, c["baseline"] * c["intrinsics"]["f"] / gt.clamp(min=1e-3), torch.zeros_like(gt))
    hid_r, hid_m = true_occlusion(disp.double())
    return hid_r, hid_m, disp


def look_offset(model: torch.nn.Module, cfg, img: torch.Tensor) -> tuple[float, float]:
    """Horizontal receptive-field centroid of the teacher's disparity, minus the pixel (network px).

    For pixels on a coarse grid, the |gradient| of the composed disparity with respect to the
    input image gives where the prediction at x draws its evidence from; its column centroid
    minus x is averaged. Returned for d and for d_ff, both in the ORIGINAL image's coordinates
    (the mirror branch's offset negated). Positive: d at x is driven by content to the right of x,
    so near a depth edge it bleeds the foreground into the band LEFT of objects (the paper's
    occlusion artefact side); negative: into the band right of them.
    """
    from planedepth_train.mixture import compose_official
    from planedepth_train.planes import plane_maps
    from planedepth_train.rectify import flip_grid, full_grid

    h, w = cfg.height, cfg.width
    grid = full_grid(1, h, w)
    out = []
    for mirror in (False, True):
        x_in = (img.flip(-1) if mirror else img).clone().requires_grad_(True)
        g = flip_grid(grid) if mirror else grid
        with torch.enable_grad():
            logits, sigma, residual = model(x_in, g)
            d_planes, mask = plane_maps(cfg, residual, g, w)
            disp, _ = compose_official(logits, sigma, d_planes, mask)
            cols = torch.arange(w, dtype=img.dtype)
            offs = []
            for yy in (h * 5 // 16, h // 2, h * 11 // 16):
                for xx in range(w // 8, w - w // 8 + 1, max(1, w // 16)):
                    (grad,) = torch.autograd.grad(disp[0, 0, yy, xx], x_in, retain_graph=True)
                    a = grad.abs().sum(dim=(0, 1)).sum(dim=0)
                    offs.append(float((a * cols).sum() / a.sum().clamp(min=1e-12)) - xx)
        out.append(float(np.mean(offs)) * (-1.0 if mirror else 1.0))
    return out[0], out[1]


def _mean(v: list[float]) -> float | None:
    return float(np.mean(v)) if v else None


@torch.no_grad()
def score(data: Path, ckpt: Path, split: Path, max_frames: int) -> dict:
    from planedepth_train.checkpoint import model_from_checkpoint
    from planedepth_train.data import gt_path, image_path, load_depth_png, load_image, read_split, resize_image
    from planedepth_train.distill import SD_LABELS, pseudo_label, run_teacher
    from planedepth_train.rectify import full_grid

    model, cfg, meta = model_from_checkpoint(ckpt)
    names = ["d", "d_ff", *SD_LABELS, *ORACLES]
    regions = ("all", "mask_band", "hidden_right", "hidden_mirror", "rest", *SIDES)
    acc: dict[str, dict[str, list[float]]] = {k: {r: [] for r in regions} for k in names}
    cover: dict[str, list[float]] = {"m_rl": [], "m_lr": [], "m_r": []}
    differ: list[float] = []
    truth = {"hidden_right": [], "hidden_mirror": []}
    loc: dict[str, list[tuple[float, float, float]]] = {"m_rl": [], "m_lr": []}  # (|M<.5 & T|, |M<.5|, |T|)
    looks: list[tuple[float, float]] = []
    lines = read_split(split)[:max_frames]
    for line in lines:
        gt = torch.from_numpy(load_depth_png(gt_path(data, line)))
        img = resize_image(load_image(image_path(data, line, line.side))[None], cfg.height, cfg.width)
        t = run_teacher(model, cfg, img, full_grid(1, cfg.height, cfg.width))

        def up(x: torch.Tensor, mode: str = "bilinear") -> torch.Tensor:
            return to_gt(x, gt, mode)

        occ = (t.m_rl < BAND) | (t.m_lr < BAND)  # where the masks move the labels away from pp / d
        occ = up(occ.float(), "nearest")[0, 0] > 0.5
        differ.append(float(occ.float().mean()))
        where: dict[str, torch.Tensor | None] = {"all": None, "mask_band": occ}
        labels = {"d": t.disp, "d_ff": t.disp_ff, **{k: t.label(k) for k in SD_LABELS}}
        bands = true_bands(data, gt)
        if bands is not None:
            hid_r, hid_m, true_disp = bands
            where.update(hidden_right=hid_r, hidden_mirror=hid_m, rest=~(hid_r | hid_m))
            # the image borders the other camera never sees, apart from the bands beside objects
            x = torch.arange(gt.shape[1], dtype=true_disp.dtype)
            border_r, border_m = (x - true_disp) < -0.5, (x + true_disp) > gt.shape[1] - 0.5
            where.update(right_objects=hid_r & ~border_r, right_border=border_r,
                         mirror_objects=hid_m & ~border_m, mirror_border=border_m)
            truth["hidden_right"].append(float(hid_r.float().mean()))
            truth["hidden_mirror"].append(float(hid_m.float().mean()))
            # the labels with the geometrically true masks, at the GT size (abs_rel's resize is then a no-op)
            m_rl, m_lr = (~hid_r).double()[None, None], (~hid_m).double()[None, None]
            d, d_ff = up(t.disp).double(), up(t.disp_ff).double()
            labels["unilateral_true_masks"] = pseudo_label("unilateral", d, d_ff, m_rl, m_lr)
            labels["bilateral_true_masks"] = pseudo_label("bilateral", d, d_ff, m_rl, m_lr)
            for k, hid in (("m_rl", hid_r), ("m_lr", hid_m)):
                est = up((getattr(t, k) < 0.5).float(), "nearest")[0, 0] > 0.5
                loc[k].append((float((est & hid).sum()), float(est.sum()), float(hid.sum())))
        for k, disp in labels.items():
            for r, mask in where.items():
                v = abs_rel(disp.float(), gt, cfg.width, cfg.baseline, mask)
                if v is not None:
                    acc[k][r].append(v)
        for k in cover:
            cover[k].append(float((getattr(t, k) < 0.5).float().mean()))
        if len(looks) < LOOK_FRAMES:
            looks.append(look_offset(model, cfg, img))
    res = {
        "checkpoint": str(ckpt), "stage": meta.get("stage"), "step": meta.get("step"),
        "size": [cfg.width, cfg.height], "planes": cfg.n_planes, "frames": len(lines),
        "abs_rel": {k: _mean(v["all"]) for k, v in acc.items() if v["all"]},
        "abs_rel_occlusion_band": {k: _mean(acc[k]["mask_band"]) for k in names if acc[k]["all"]},
        "frames_with_band": len(acc["pp"]["mask_band"]),
        "band_fraction": float(np.mean(differ)),
        "mask_fraction_below_half": {k: float(np.mean(v)) for k, v in cover.items()},
        "look_offset_px": {"d": float(np.mean([a for a, _ in looks])), "d_ff": float(np.mean([b for _, b in looks])),
                           "frames": len(looks)},
    }
    if truth["hidden_right"]:
        res["abs_rel_by_true_region"] = {k: {r: _mean(acc[k][r]) for r in regions[2:]} for k in names}
        res["true_band_fraction"] = {k: float(np.mean(v)) for k, v in truth.items()}
        res["mask_localisation"] = {
            k: {"precision": sum(a for a, _, _ in v) / max(1.0, sum(b for _, b, _ in v)),
                "recall": sum(a for a, _, _ in v) / max(1.0, sum(c for _, _, c in v)),
                "against": "hidden_right" if k == "m_rl" else "hidden_mirror"}
            for k, v in loc.items()}
    return res


@torch.no_grad()
def draw(data: Path, ckpt: Path, split: Path, index: int, path: Path) -> Path:
    """bench/distill/picture.py's panel for test frame `index` (synthetic world only)."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import picture
    from planedepth_train.checkpoint import model_from_checkpoint
    from planedepth_train.data import gt_path, image_path, load_depth_png, load_image, read_split, resize_image
    from planedepth_train.distill import run_teacher
    from planedepth_train.mixture import disp_to_depth
    from planedepth_train.rectify import full_grid

    model, cfg, _ = model_from_checkpoint(ckpt)
    lines = read_split(split)
    if not 0 <= index < len(lines):
        raise SystemExit(f"error: --picture-frame {index}: {split} has {len(lines)} lines")
    line = lines[index]
    gt = torch.from_numpy(load_depth_png(gt_path(data, line)))
    bands = true_bands(data, gt)
    if bands is None:
        raise SystemExit(f"error: --picture needs a synthetic world with dense depth (no synth_config.json in {data})")
    hid_r, hid_m, truth = bands
    full = load_image(image_path(data, line, line.side))[None]
    t = run_teacher(model, cfg, resize_image(full, cfg.height, cfg.width), full_grid(1, cfg.height, cfg.width))

    def up(x: torch.Tensor) -> torch.Tensor:
        return to_gt(x, gt)

    def rel_err(disp: torch.Tensor) -> np.ndarray:
        pred = disp_to_depth(up(disp), cfg.width, 1.0, cfg.baseline)[0, 0].clamp(1e-3, 80)
        return torch.where(gt > 0, (pred - gt).abs() / gt.clamp(min=1e-3), torch.zeros_like(gt)).numpy()

    image = (full[0].permute(1, 2, 0).clamp(0, 1).numpy() * 255).astype(np.uint8)
    arr = picture.panel(image, truth.numpy(), rel_err(t.disp), rel_err(t.disp_ff), up(t.m_rl)[0, 0].numpy(),
                        up(t.m_lr)[0, 0].numpy(), hid_r.numpy(), hid_m.numpy())
    return picture.save(path, arr)


def report(res: dict) -> None:
    """Print the tables of a score() result."""
    print(f"teacher {res['checkpoint']} (stage {res['stage']}, step {res['step']}, {res['size'][0]}x"
          f"{res['size'][1]}, {res['planes']} planes), {res['frames']} test frames")
    by_true = res.get("abs_rel_by_true_region")
    head = f"{'label':<24}{'Abs Rel':>9}{'mask bands':>12}"
    if by_true:
        head += "".join(f"{SIDES[r]:>11}" for r in SIDES) + f"{'rest':>9}"
    print(head + f"   (mask bands: M_RL or M_LR < {BAND}, {res['band_fraction']:.4f} of the pixels)")
    for k, v in res["abs_rel"].items():
        b = res["abs_rel_occlusion_band"].get(k)
        row = f"{k:<24}{v:>9.4f}{(f'{b:.4f}' if b is not None else '-'):>12}"
        if by_true:
            row += "".join(f"{by_true[k][r]:>11.4f}" if by_true[k][r] is not None else f"{'-':>11}" for r in SIDES)
            row += f"{by_true[k]['rest']:>9.4f}"
        print(row)
    print("fraction of pixels with mask < 0.5:", {k: round(v, 4) for k, v in res["mask_fraction_below_half"].items()})
    lo = res["look_offset_px"]
    print(f"receptive-field centroid minus pixel (network px, + = draws on content to the right; {lo['frames']} frames):"
          f" d {lo['d']:+.2f}, d_ff {lo['d_ff']:+.2f}")
    if by_true:
        print("true occlusion bands (share of pixels):", {k: round(v, 4) for k, v in res["true_band_fraction"].items()})
        for k, v in res["mask_localisation"].items():
            print(f"{k} < 0.5 against {v['against']}: precision {v['precision']:.3f}, recall {v['recall']:.3f}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", type=Path, default=Path("/tmp/planedepth_distill_bench"))
    ap.add_argument("--data", type=Path, default=None, help="existing synthetic world (skips preparation)")
    ap.add_argument("--ckpt", type=Path, default=None, help="existing teacher checkpoint (skips preparation)")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--max-frames", type=int, default=40)
    ap.add_argument("--json", type=Path, default=OUT)
    ap.add_argument("--picture", type=Path, default=None,
                    help="also write bench/distill/picture.py's panel of one test frame to this PNG")
    ap.add_argument("--picture-frame", type=int, default=0, help="index in the test split of the --picture frame")
    args = ap.parse_args()
    torch.set_num_threads(1)
    times: dict[str, float] = {}
    if args.data is None or args.ckpt is None:
        args.data, args.ckpt, times = prepare(args.work, args.seed)
    t0 = time.time()
    res = score(args.data, args.ckpt, args.data / "splits" / "test_files.txt", args.max_frames)
    times["score_s"] = time.time() - t0
    res.update({"times": times, "host": platform.node(), "load_avg": os.getloadavg(), "torch": torch.__version__})
    report(res)
    args.json.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.json.with_name(args.json.name + ".tmp")
    tmp.write_text(json.dumps(res, indent=2) + "\n")
    tmp.replace(args.json)
    print(f"wrote {args.json}")
    if args.picture is not None:
        print(f"wrote {draw(args.data, args.ckpt, args.data / 'splits' / 'test_files.txt', args.picture_frame, args.picture)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
