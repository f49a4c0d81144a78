"""One configuration object for model, planes, data, losses and schedule.

`Config.preset("tiny" | "paper")` gives the two model presets; `Config.with_stage(k)` applies the
stage presets of the paper's training strategy (Sec. 4.1, supplement Sec. 3.1):

- stage 1: 640x192, random resize-crop, lr 1e-4, milestones [30, 40], 50 epochs.
- stage 2: 1280x384 "HR" finetune, no crop, lr 2.5e-5, 1 epoch.
- stage 3 (self-distillation, `distill.py`): 1280x384, no crop, no flip_right, batch 4,
  lr 2e-5 halved at epoch 5, 10 epochs, lambda_sd = 1, a frozen `teacher` checkpoint.

Key=value overrides (`lr=5e-5 milestones=10,20 use_denseaspp=false`) are parsed against the
field types, so a misspelt key or a bad value is a clear error.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable
from dataclasses import dataclass, fields
from enum import Enum
from typing import Any

#: KITTI stereo baseline in metres (official STEREO_SCALE_FACTOR 5.4 x 0.1).
KITTI_BASELINE_M = 0.54
#: Normalised focal lengths of the KITTI intrinsics used by monodepth2 / PlaneDepth.
KITTI_FX_NORM = 0.58
KITTI_FY_NORM = 1.92


#: Largest network input side (width or height) accepted: far above KITTI's 1242 x 375, far
#: below sizes whose activations cannot be allocated.
MAX_SIDE = 8192


class ConfigError(ValueError):
    """A bad preset name, override key or override value."""


class StrEnum(str, Enum):
    """A string-valued choice that prints as its value (`enum.StrEnum` is Python 3.11+; the
    package supports 3.10): `str(Kernel.FUSED) == f"{Kernel.FUSED}" == "fused"`."""

    def __str__(self) -> str:
        return str(self.value)

    def __format__(self, spec: str) -> str:
        return format(str(self.value), spec)


class Photometric(StrEnum):
    """Photometric term: the paper's mixture likelihood, or the composite-image L1 baseline."""

    MLL = "mll"
    L1 = "l1"


class PlaneSet(StrEnum):
    """Plane set: vertical and ground planes, or the vertical-only ablation."""

    ORTHOGONAL = "orthogonal"
    VERTICAL_ONLY = "vertical-only"


class Kernel(StrEnum):
    """Training kernels: row-shift warps and the fused likelihood, or per-plane grid_sample."""

    FUSED = "fused"
    REFERENCE = "reference"


class Switch(StrEnum):
    """A speed switch: on where it helps (`auto`), always, or never."""

    AUTO = "auto"
    ON = "on"
    OFF = "off"


class Mode(StrEnum):
    """Training signal: stereo pairs, monocular sequences, or both."""

    STEREO = "stereo"
    MONO = "mono"
    MS = "ms"


class MonoScale(StrEnum):
    """Scale of pure monocular training: the known |t| of the poses, or the ground planes."""

    POSE_PRIOR = "pose_prior"
    GROUND = "ground"


class Supervision(StrEnum):
    """Training signal of stage 1: the stereo self-supervision, or the supervised ceiling on the
    dense ground truth (`supervised.py`, a control of bench/learn; not the method)."""

    SELF = "self"
    DEPTH = "depth"


class SdLabel(StrEnum):
    """Stage-3 distillation label (docs/distillation.md)."""

    PP = "pp"
    UNILATERAL = "unilateral"
    BILATERAL = "bilateral"


#: The stage-3 label names, for choices (distill.py and the torch-free command line).
SD_LABELS = tuple(label.value for label in SdLabel)


def _enum_value(kind: type[Enum], raw: Any, key: str) -> Enum:
    """`raw` as a member of `kind`, or a ConfigError naming the choices."""
    try:
        return kind(raw)
    except ValueError:
        choices = ", ".join(str(m.value) for m in kind)
        raise ConfigError(f"{key} must be one of {choices}, got {raw!r}") from None


@dataclass
class Config:
    """Everything that defines a PlaneDepth run. Field names are stable: they are the keys of
    `key=value` overrides, of config.json and of the config stored in checkpoints and exports."""

    name: str = "paper"
    # --- network (official `ResnetEncoder`, `DepthDecoder`) ---
    encoder_layers: int = 50
    use_denseaspp: bool = True
    use_npe: bool = True
    num_ep: int = 8
    dec_channels: tuple[int, ...] = (16, 32, 64, 128, 256)
    plane_residual: bool = True
    pretrained: str = ""  # path of a torchvision ImageNet ResNet state_dict ("" = random init)
    # --- input size ---
    width: int = 640
    height: int = 192
    # --- planes (paper Eq. 2-3; official defaults) ---
    n_vertical: int = 49
    d_min: float = 2.0  # pixel disparity at `width`
    d_max: float = 300.0
    n_ground: int = 14
    h_min: float = 1.0  # camera height in metres
    h_max: float = 2.0
    baseline: float = KITTI_BASELINE_M
    # --- data ---
    do_crop: bool = True  # stage 1 random resize-crop; False = whole frame resized (stages 2/3)
    scale_min: float = 0.75
    scale_max: float = 1.5
    color_aug: bool = True
    lr_flip: bool = True  # dataset-level l/r swap-and-mirror, p = 0.5
    flip_right: bool = True  # half of every batch is the mirrored pair
    num_workers: int = 0
    # --- losses ---
    photometric: Photometric = Photometric.MLL
    planes: PlaneSet = PlaneSet.ORTHOGONAL
    rectify_planes: bool = True  # R_C ablation: False = ground planes built from the crop as if uncropped
    vgg_weights: str = ""  # path of a torchvision VGG19 state_dict ("" = perceptual loss off)
    lambda_pc: float = 0.1
    lambda_smooth: float = 0.04
    smooth_gamma: float = 2.0
    smooth_border: float = 0.2
    # --- speed (docs/training.md "Speed"): the same numbers, faster ---
    kernel: Kernel = Kernel.FUSED
    threads: int = 0  # torch CPU threads; 0 = auto (cores - other load, speed.py)
    autocast: Switch = Switch.AUTO  # bf16 autocast of the network; auto: CUDA, native-bf16 CPUs
    channels_last: Switch = Switch.AUTO  # auto: CUDA
    compile: Switch = Switch.AUTO  # torch.compile of the network; auto: CUDA
    # --- monocular / MS training (mono.py, docs/monocular.md) ---
    mode: Mode = Mode.STEREO
    mono_scale: MonoScale = MonoScale.POSE_PRIOR
    automask: bool = True  # monodepth2 auto-mask of static pixels
    pose_npe: bool = True  # NPE of the crop grid at the pose decoder input
    lambda_mono: float = 1.0
    supervision: Supervision = Supervision.SELF  # depth: L1 on log depth vs dense GT (a control)
    mono_warmup: int = 0  # ms: steps of the stereo objective alone before the temporal term joins
    # --- schedule ---
    stage: int = 1
    batch_size: int = 8  # global batch, mirrored half included
    lr: float = 1e-4
    beta1: float = 0.5
    beta2: float = 0.999
    epochs: int = 50
    steps: int = 0  # > 0: stop after this many optimiser steps (overrides epochs)
    milestones: tuple[int, ...] = (30, 40)  # epochs, integers (never strings)
    lr_gamma: float = 0.5
    seed: int = 1
    # --- bookkeeping ---
    ckpt_every: int = 200  # steps between atomic checkpoints (and one at every epoch end)
    log_every: int = 10
    val_every: int = 0  # steps between validations (0 = at every epoch end only)
    val_max: int = 200  # validate on at most this many lines of the val split
    init_from: str = ""  # checkpoint whose weights start this stage (e.g. stage 1 -> stage 2)
    # --- stage 3: augmented self-distillation (distill.py, docs/distillation.md) ---
    teacher: str = ""  # frozen teacher checkpoint (the stage-2 model)
    sd_label: SdLabel = SdLabel.BILATERAL  # paper Eq. disp_pp
    lambda_sd: float = 1.0  # lambda_3 of L_distill

    def __post_init__(self) -> None:
        """String modes (config.json, `key=value`, `dataclasses.replace`) become their Enum."""
        for f in fields(self):
            kind = type(f.default)
            if isinstance(f.default, Enum) and not isinstance(getattr(self, f.name), kind):
                setattr(self, f.name, _enum_value(kind, getattr(self, f.name), f.name))

    # ------------------------------------------------------------------ presets
    @staticmethod
    def preset(name: str) -> Config:
        """The `tiny` (CPU, ResNet-18, no DenseASPP) or `paper` (ResNet-50-A) preset."""
        if name == "paper":
            return Config(name="paper", num_workers=4)  # GPU machines: decode + resize in workers
        if name == "tiny":
            return Config(
                name="tiny",
                encoder_layers=18,
                use_denseaspp=False,
                batch_size=4,
                epochs=20,
                milestones=(12, 16),
                lr=2e-4,
                ckpt_every=100,
                num_workers=1,  # decode, resize-crop and colour augmentation beside the step
            )
        raise ConfigError(f"unknown config preset {name!r} (expected 'tiny' or 'paper')")

    def with_stage(self, stage: int) -> Config:
        """Apply a stage preset (1 = resize-crop, 2 = high-resolution finetune, 3 = SD schedule)."""
        c = dataclasses.replace(self, stage=stage)
        if stage == 1:
            return c
        if stage == 2:
            c.width, c.height = 2 * self.width, 2 * self.height
            c.do_crop = False
            c.lr = self.lr / 4.0
            c.epochs = 1
            c.milestones = ()
            return c
        if stage == 3:
            c.width, c.height = 2 * self.width, 2 * self.height
            c.do_crop = False
            c.flip_right = False
            c.batch_size = max(1, self.batch_size // 2)
            c.lr = self.lr / 5.0
            c.epochs = 10
            c.milestones = (5,)
            return c
        raise ConfigError(f"unknown stage {stage} (expected 1, 2 or 3)")

    # -------------------------------------------------------------- derived
    @property
    def n_planes(self) -> int:
        """N = vertical + ground planes actually used (ground off for `planes=vertical-only`)."""
        return self.n_vertical + self.n_ground_used

    @property
    def n_ground_used(self) -> int:
        """Ground planes in use (0 under the `vertical-only` ablation)."""
        return 0 if self.planes == "vertical-only" else self.n_ground

    def validate(self) -> Config:
        """Raise ConfigError on inconsistent values; return self. (Mode fields are checked, and
        made Enums, wherever they are set: construction, `override`, `from_dict`.)"""
        self.__post_init__()
        if self.encoder_layers not in (18, 34, 50, 101, 152):
            raise ConfigError(f"encoder_layers must be 18/34/50/101/152, got {self.encoder_layers}")
        if self.width % 32 or self.height % 32 or min(self.width, self.height) < 64:
            raise ConfigError(f"width/height must be multiples of 32 and >= 64, got {self.width}x{self.height}")
        if max(self.width, self.height) > MAX_SIDE:
            raise ConfigError(f"width/height must be <= {MAX_SIDE}, got {self.width}x{self.height}")
        if self.n_vertical < 2 or not 0 < self.d_min < self.d_max:
            raise ConfigError(
                f"need n_vertical >= 2 and 0 < d_min < d_max, got n_vertical={self.n_vertical}, "
                f"d_min={self.d_min}, d_max={self.d_max}"
            )
        if self.n_ground_used == 1 or (self.n_ground_used and not 0 < self.h_min < self.h_max):
            raise ConfigError("need n_ground = 0 or >= 2, and 0 < h_min < h_max")
        if self.batch_size < 1:
            raise ConfigError(f"batch_size must be >= 1, got {self.batch_size}")
        if self.flip_right and self.batch_size % 2:
            raise ConfigError(
                f"batch_size must be even with flip_right=true (half of each batch is the mirrored "
                f"right view), got {self.batch_size}: use an even batch_size or flip_right=false"
            )
        if not 0 < self.scale_min <= self.scale_max:
            raise ConfigError("need 0 < scale_min <= scale_max")
        if self.threads < 0 or self.num_workers < 0:
            raise ConfigError(f"threads and num_workers must be >= 0, got {self.threads}, {self.num_workers}")
        if self.supervision == "depth" and (self.mode != "stereo" or self.stage == 3):
            raise ConfigError("supervision=depth (the supervised ceiling) is a stage-1/2 stereo-mode control")
        if self.mono_warmup < 0:
            raise ConfigError(f"mono_warmup must be >= 0 steps, got {self.mono_warmup}")
        return self

    # --------------------------------------------------------- (de)serialise
    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able dict (tuples become lists, Enums their strings)."""
        d = dataclasses.asdict(self)

        def plain(v: Any) -> Any:
            return list(v) if isinstance(v, tuple) else str(v.value) if isinstance(v, Enum) else v

        return {k: plain(v) for k, v in d.items()}

    @staticmethod
    def from_dict(d: dict[str, Any]) -> Config:
        """Inverse of `to_dict`; unknown keys are an error, missing keys take defaults."""
        known = {f.name: f for f in fields(Config)}
        unknown = sorted(set(d) - set(known))
        if unknown:
            raise ConfigError(f"unknown config keys {unknown}")
        defaults = Config()
        for k, v in d.items():
            _check_type(k, v, getattr(defaults, k))
        kwargs: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}
        return Config(**kwargs)

    def override(self, items: Iterable[str]) -> Config:
        """Apply `key=value` strings, parsed by the field's type."""
        c = dataclasses.replace(self)
        known = {f.name: f for f in fields(Config)}
        for item in items:
            if "=" not in item:
                raise ConfigError(f"override {item!r} is not key=value")
            key, raw = item.split("=", 1)
            key = key.strip().replace("-", "_")
            if key not in known:
                raise ConfigError(f"unknown config key {key!r} in override {item!r}")
            setattr(c, key, _parse(raw.strip(), getattr(self, key), key))
        return c


def _check_type(key: str, value: Any, default: Any) -> None:
    """ConfigError naming `key` when a saved `value` is not of the field's JSON type (a float
    field takes an integer; floats must be finite where the default is)."""
    if isinstance(default, bool):
        ok, kind = isinstance(value, bool), "true/false"
    elif isinstance(default, (int, float)):
        num = isinstance(value, (int, float)) and not isinstance(value, bool)
        ok = num and (isinstance(default, float) or isinstance(value, int))
        ok = ok and (not isinstance(value, float) or math.isfinite(value) or not math.isfinite(default))
        kind = "a finite number" if isinstance(default, float) else "an integer"
    elif isinstance(default, tuple):
        ok, kind = isinstance(value, (list, tuple)), "a list"
    else:
        ok, kind = isinstance(value, str), "a string"
    if not ok:
        raise ConfigError(f"config key {key!r} must be {kind}, got {value!r:.60}")


def _parse(raw: str, current: Any, key: str) -> Any:
    if isinstance(current, Enum):
        return _enum_value(type(current), raw, key)
    try:
        if isinstance(current, bool):
            low = raw.lower()
            if low in ("1", "true", "yes", "on"):
                return True
            if low in ("0", "false", "no", "off"):
                return False
            raise ValueError("expected true/false")
        if isinstance(current, int):
            return int(raw)
        if isinstance(current, float):
            return float(raw)
        if isinstance(current, tuple):
            if raw in ("", "[]", "()"):
                return ()
            return tuple(int(v) for v in raw.strip("[]()").split(",") if v.strip())
        return raw
    except ValueError as e:
        raise ConfigError(f"bad value {raw!r} for {key} ({type(current).__name__}): {e}") from e
