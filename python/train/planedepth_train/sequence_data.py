"""Temporal sequences for monocular / MS training (monodepth2 `KITTIRAWDataset` with
frame_ids [0, -1, 1]; split lines `date/drive frame side`, eigen_zhou style).

An item is the stereo pair of `data.StereoDataset` plus the frames t-1 and t+1 of BOTH cameras,
all cut by the SAME resize-crop (so one grid, one R_C, holds for every frame of the item):

- "color_l", "color_r", "aug_l", "aug_r", "grid": as `StereoDataset`;
- "seq_l", "seq_r", "seq_aug_l", "seq_aug_r": [2,3,H,W] frames (t-1, t+1) of each camera;
- "t_norm" [2]: |t| of the true motion t -> t-1 and t -> t+1 in metres (pose prior; NaN when the
  drive has no `poses.txt`, which KITTI raw does not ship).

`poses.txt` (synthetic world, docs/synth.md): one line per frame, the 3x4 row-major
camera-02-of-frame-f to camera-02-of-frame-0 transform P_f. The motion from frame a to b
(X_b = R X_a + t) is P_b^{-1} P_a. The l/r swap and mirror keep |t| (translation norms are
mirror- and camera-invariant up to the rig's rotation, negligible here).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import Dataset

from .config import Config
from .data import (
    OTHER,
    DataError,
    SplitLine,
    color_augment,
    image_path,
    load_image,
    random_resize_crop,
    read_split,
    resize_image,
)
from .rectify import flip_grid, full_grid

#: The temporal neighbours, in the order of the "seq_*" tensors.
FRAME_IDS = (-1, 1)


def read_poses(path: Path) -> np.ndarray:
    """[F,4,4] camera-to-frame-0 poses from a `poses.txt`; errors name the file and line."""
    rows = []
    for no, raw in enumerate(path.read_text().splitlines(), 1):
        vals = raw.split()
        if not vals:
            continue
        try:
            m = np.array([float(v) for v in vals], dtype=np.float64)
        except ValueError as e:
            raise DataError(f"{path}:{no}: not numbers ({e})") from e
        if m.size != 12:
            raise DataError(f"{path}:{no}: expected 12 numbers (3x4 row-major), got {m.size}")
        rows.append(np.vstack([m.reshape(3, 4), [0.0, 0.0, 0.0, 1.0]]))
    if not rows:
        raise DataError(f"{path}: no poses")
    return np.stack(rows)


def relative_pose(poses: np.ndarray, a: int, b: int) -> np.ndarray:
    """[4,4] motion from frame a to frame b: X_b = T X_a, T = P_b^{-1} P_a."""
    return np.linalg.inv(poses[b]) @ poses[a]


class SequenceDataset(Dataset):
    """Training items with temporal neighbours; index with `(i, seed)` like `StereoDataset`."""

    def __init__(
        self, root: str | Path, split: str | Path, cfg: Config, augment: bool = True, need_poses: bool = False
    ) -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise DataError(f"data root {self.root} is not a directory")
        self.lines = read_split(split)
        self.cfg, self.augment = cfg, augment
        self.poses: dict[str, np.ndarray] = {}
        for line in self.lines:  # fail before training, naming the first missing frame
            for side in ("l", "r"):
                for f in (0, *FRAME_IDS):
                    image_path(self.root, SplitLine(line.folder, line.frame + f, side), side)
            if line.folder not in self.poses:
                pf = self.root / line.folder / "poses.txt"
                if pf.is_file():
                    self.poses[line.folder] = read_poses(pf)
                elif need_poses:
                    raise DataError(f"{pf} not found: mono_scale=pose_prior needs per-frame poses")
            p = self.poses.get(line.folder)
            if p is not None and not (line.frame >= 1 and line.frame + 1 < len(p)):
                raise DataError(f"{self.root / line.folder / 'poses.txt'}: no pose for frame {line.frame} +-1")

    def __len__(self) -> int:
        return len(self.lines)

    def frames(self, line: SplitLine, side: str) -> list[torch.Tensor]:
        """Frames t, t-1, t+1 of camera `side` at the original size."""
        return [
            load_image(image_path(self.root, SplitLine(line.folder, line.frame + f, side), side))
            for f in (0, *FRAME_IDS)
        ]

    def t_norms(self, line: SplitLine) -> torch.Tensor:
        p = self.poses.get(line.folder)
        if p is None:
            return torch.full((len(FRAME_IDS),), float("nan"))
        return torch.tensor(
            [float(np.linalg.norm(relative_pose(p, line.frame, line.frame + f)[:3, 3])) for f in FRAME_IDS],
            dtype=torch.float32,
        )

    def __getitem__(self, key: Any) -> dict[str, torch.Tensor]:
        i, seed = key if isinstance(key, tuple) else (key, key)
        g = torch.Generator().manual_seed(int(seed))
        line = self.lines[i]
        left, right = self.frames(line, line.side), self.frames(line, OTHER[line.side])
        if line.side == "r":  # keep the stereo geometry: mirror both cameras (no swap, data.py)
            left, right = [x.flip(-1) for x in left], [x.flip(-1) for x in right]
        if self.augment and self.cfg.lr_flip and torch.rand(1, generator=g).item() < 0.5:
            left, right = [x.flip(-1) for x in right], [x.flip(-1) for x in left]
        h, w = self.cfg.height, self.cfg.width
        stack = torch.stack(left + right)  # [6,3,h0,w0]: l_t, l_-1, l_+1, r_t, r_-1, r_+1
        if self.augment and self.cfg.do_crop:
            stack, grid = random_resize_crop(stack, h, w, self.cfg, g)
        else:
            stack, grid = resize_image(stack, h, w), full_grid(1, h, w)[0]
        frames = list(stack.unbind(0))
        aug = color_augment(frames, g) if self.augment and self.cfg.color_aug else frames
        return {
            "color_l": frames[0],
            "color_r": frames[3],
            "aug_l": aug[0],
            "aug_r": aug[3],
            "grid": grid,
            "seq_l": torch.stack(frames[1:3]),
            "seq_r": torch.stack(frames[4:6]),
            "seq_aug_l": torch.stack(aug[1:3]),
            "seq_aug_r": torch.stack(aug[4:6]),
            "t_norm": self.t_norms(line),
        }


def append_mirrored_sequence(batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """`flip_right` for sequence batches: the mirrored right camera becomes a left camera,
    with its own (mirrored) temporal neighbours."""
    out = {}
    for a, b in (("color_l", "color_r"), ("aug_l", "aug_r"), ("seq_l", "seq_r"), ("seq_aug_l", "seq_aug_r")):
        out[a] = torch.cat([batch[a], batch[b].flip(-1)])
        out[b] = torch.cat([batch[b], batch[a].flip(-1)])
    out["grid"] = torch.cat([batch["grid"], flip_grid(batch["grid"])])
    out["t_norm"] = torch.cat([batch["t_norm"], batch["t_norm"]])
    return out
