"""KITTI-raw stereo data (official `datasets/mono_dataset.py`, `pair_transforms.py`).

Split lines are `date/drive frame side` (side l|r; image_02 = l, image_03 = r); images are
`<root>/<date/drive>/image_0X/data/<frame:010d>.png` (or .jpg). Each training item is a stereo
pair: l/r swap-and-mirror (p = 0.5) on the original frames, then either a random resize
(factor U(max(scale_min, (h+1)/H, (w+1)/W), scale_max) of the original frame) plus a random
w x h crop with its grid, or (no crop) the whole frame resized to w x h with the full grid.
Colour augmentation touches the network input only ("aug_*"); losses use "color_*".
Items are drawn with an explicit per-sample seed, so a run is reproducible and resumable.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from PIL import Image
from torch.utils.data import Dataset, Sampler

from .config import Config
from .rectify import crop_grid, flip_grid, full_grid

SIDES = {"l": "image_02", "r": "image_03"}
OTHER = {"l": "r", "r": "l"}


class DataError(ValueError):
    """A bad split file, a missing image or an unreadable image."""


@dataclass(frozen=True)
class SplitLine:
    """One `folder frame side` line of a split file."""

    folder: str
    frame: int
    side: str


def read_split(path: str | Path, allow_empty: bool = False) -> list[SplitLine]:
    """Parse a split file; errors name the file and the line."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"split file {path} not found")
    out: list[SplitLine] = []
    for no, raw in enumerate(path.read_text().splitlines(), 1):
        parts = raw.split()
        if not parts:
            continue
        if len(parts) != 3 or parts[2] not in SIDES or not parts[1].lstrip("-").isdigit():
            raise DataError(f"{path}:{no}: expected 'date/drive frame l|r', got {raw!r}")
        out.append(SplitLine(parts[0], int(parts[1]), parts[2]))
    if not out and not allow_empty:
        raise DataError(f"split file {path} has no lines")
    return out


def image_path(root: Path, line: SplitLine, side: str) -> Path:
    """The PNG (preferred) or JPEG of `line` for camera `side`."""
    base = root / line.folder / SIDES[side] / "data" / f"{line.frame:010d}"
    for ext in (".png", ".jpg", ".jpeg"):
        if base.with_suffix(ext).is_file():
            return base.with_suffix(ext)
    raise DataError(f"image {base}.png (or .jpg) not found")


def gt_path(root: Path, line: SplitLine) -> Path:
    """Dense GT depth PNG beside the drive (KITTI improved-GT layout, uint16 / 256)."""
    return root / line.folder / "proj_depth" / "groundtruth" / SIDES[line.side] / f"{line.frame:010d}.png"


def load_image(path: Path) -> torch.Tensor:
    """[3, H, W] float32 in [0, 1]."""
    try:
        with Image.open(path) as im:
            arr = np.asarray(im.convert("RGB"), dtype=np.float32) / 255.0
    except OSError as e:
        raise DataError(f"image {path}: cannot be read ({e})") from e
    return torch.from_numpy(arr).permute(2, 0, 1).contiguous()


def load_depth_png(path: Path, scale: float = 256.0) -> np.ndarray:
    """uint16 depth PNG -> float32 metres (0 = invalid)."""
    try:
        with Image.open(path) as im:
            arr = np.asarray(im, dtype=np.float32)
    except OSError as e:
        raise DataError(f"depth {path}: cannot be read ({e})") from e
    return arr / scale


def resize_image(img: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """Official loader resize: bicubic, align_corners=True, clamped to [0, 1]. img [B,3,h,w]."""
    if img.shape[-2:] == (height, width):
        return img
    out = F.interpolate(img, size=(height, width), mode="bicubic", align_corners=True)
    return out.clamp(0.0, 1.0)


def color_augment(imgs: list[torch.Tensor], g: torch.Generator) -> list[torch.Tensor]:
    """Official colour augmentation (`pair_transforms`), each step with p=0.5: gamma U(0.8,1.2) and
    brightness U(0.5,2) clipped at 1, one draw shared by all images of the item; per-channel
    multipliers U(0.8,1.2) clipped at 1, drawn independently for every image and channel
    (`RandomColorBrightness`: one decision, then a fresh factor per channel and image).

    The per-image multipliers are drawn for images 0 and n//2 first, then the others in order: the
    reference pair of a stereo item [l, r] and of a sequence item [l_t, l_-1, l_+1, r_t, r_-1, r_+1]
    then get the same numbers from the same generator state (the draw order does not change the
    distribution).
    """

    def u(lo: float, hi: float, n: int = 1) -> torch.Tensor:
        return lo + (hi - lo) * torch.rand(n, generator=g)

    n = len(imgs)
    do = torch.rand(3, generator=g) < 0.5
    gamma, bright = u(0.8, 1.2), u(0.5, 2.0)
    order = [0, n // 2] + [k for k in range(n) if k not in (0, n // 2)] if n > 1 else [0]
    drawn = u(0.8, 1.2, 3 * n).view(n, 3, 1, 1)
    chan = torch.empty_like(drawn)
    chan[order] = drawn
    out = []
    for x, c in zip(imgs, chan):
        if do[0]:
            x = x.clamp(min=0.0) ** gamma
        if do[1]:
            x = (x * bright).clamp(max=1.0)
        if do[2]:
            x = (x * c).clamp(max=1.0)
        out.append(x)
    return out


class StereoDataset(Dataset):
    """Training pairs; index with `(i, seed)` (see `StepBatchSampler`) or a plain int."""

    def __init__(self, root: str | Path, split: str | Path, cfg: Config, augment: bool = True) -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise DataError(f"data root {self.root} is not a directory")
        self.lines = read_split(split)
        self.cfg = cfg
        self.augment = augment
        for line in self.lines:  # fail before training starts, naming the first missing image
            image_path(self.root, line, "l")
            image_path(self.root, line, "r")

    def __len__(self) -> int:
        return len(self.lines)

    def __getitem__(self, key: Any) -> dict[str, torch.Tensor]:
        i, seed = key if isinstance(key, tuple) else (key, key)
        g = torch.Generator().manual_seed(int(seed))
        line = self.lines[i]
        left = load_image(image_path(self.root, line, line.side))
        right = load_image(image_path(self.root, line, OTHER[line.side]))
        if line.side == "r":  # an r line's view is image_03, a RIGHT camera: mirroring both
            # views (no swap) makes flip(image_03) a left view of flip(image_02), with positive
            # disparities (a swap as well would reverse them: tests/test_data.py)
            left, right = left.flip(-1), right.flip(-1)
        if self.augment and self.cfg.lr_flip and torch.rand(1, generator=g).item() < 0.5:
            left, right = right.flip(-1), left.flip(-1)
        h, w = self.cfg.height, self.cfg.width
        if self.augment and self.cfg.do_crop:
            pair, grid = random_resize_crop(torch.stack([left, right]), h, w, self.cfg, g)
        else:
            pair, grid = resize_image(torch.stack([left, right]), h, w), full_grid(1, h, w)[0]
        color_l, color_r = pair[0], pair[1]
        aug_l, aug_r = (
            color_augment([color_l, color_r], g) if self.augment and self.cfg.color_aug else (color_l, color_r)
        )
        return {"color_l": color_l, "color_r": color_r, "aug_l": aug_l, "aug_r": aug_r, "grid": grid}


def random_resize_crop(
    pair: torch.Tensor, h: int, w: int, cfg: Config, g: torch.Generator
) -> tuple[torch.Tensor, torch.Tensor]:
    """Resize the original frames by a random factor, crop h x w; returns (pair, grid [2,h,w])."""
    h0, w0 = pair.shape[-2:]
    lo = max(cfg.scale_min, (h + 1) / h0, (w + 1) / w0)
    hi = max(cfg.scale_max, lo)
    factor = lo + (hi - lo) * torch.rand(1, generator=g).item()
    hr, wr = int(h0 * factor), int(w0 * factor)
    resized = resize_image(pair, hr, wr)
    x0 = int(torch.randint(0, wr - w + 1, (1,), generator=g))
    y0 = int(torch.randint(0, hr - h + 1, (1,), generator=g))
    return resized[..., y0 : y0 + h, x0 : x0 + w], crop_grid(hr, wr, x0, y0, h, w)


def append_mirrored(batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """`flip_right`: append the mirrored pairs (l' = flip(r), r' = flip(l), mirrored grid)."""
    out = {
        "color_l": torch.cat([batch["color_l"], batch["color_r"].flip(-1)]),
        "color_r": torch.cat([batch["color_r"], batch["color_l"].flip(-1)]),
        "aug_l": torch.cat([batch["aug_l"], batch["aug_r"].flip(-1)]),
        "aug_r": torch.cat([batch["aug_r"], batch["aug_l"].flip(-1)]),
        "grid": torch.cat([batch["grid"], flip_grid(batch["grid"])]),
    }
    return out


class StepBatchSampler(Sampler):
    """Batches of `(index, seed)` for global steps start..total-1, this rank's slice only.

    Epoch e visits a permutation seeded by (seed, e); step s takes the s-th block of `global_batch`
    items and rank r its r-th part, so 1 process and K processes see the same global batch and a
    resumed run continues with exactly the items and augmentations it would have drawn.
    """

    def __init__(
        self, n_items: int, global_batch: int, start: int, total: int, seed: int, rank: int = 0, world: int = 1
    ) -> None:
        if global_batch % world:
            raise ValueError(f"global loader batch {global_batch} not divisible by {world} processes")
        self.n, self.gb, self.start, self.total = n_items, global_batch, start, total
        self.seed, self.rank, self.world = seed, rank, world
        self.steps_per_epoch = max(1, n_items // global_batch)

    def __len__(self) -> int:
        return max(0, self.total - self.start)

    def __iter__(self) -> Iterator[list[tuple[int, int]]]:
        per = self.gb // self.world
        for s in range(self.start, self.total):
            epoch, pos = divmod(s, self.steps_per_epoch)
            perm = torch.randperm(self.n, generator=torch.Generator().manual_seed(self.seed * 7919 + epoch))
            idx = [int(perm[(pos * self.gb + j) % self.n]) for j in range(self.gb)]
            mine = range(self.rank * per, (self.rank + 1) * per)
            yield [(idx[j], self.seed * 1_000_003 + s * self.gb + j) for j in mine]
