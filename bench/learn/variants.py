"""The benchmark's training recipe and the paper's ablations as config overrides.

Everything is the `tiny` config (ResNet-18, no DenseASPP, NPE, 49 vertical + 14 ground planes),
stage 1 with the resize-crop, made small enough for 2 CPU cores:

- 192x64 network input on a 640x192 world. The plane disparities are pixels at the network
  width (official semantics), so d_min/d_max are scaled by 192/640 (2 -> 0.6 px, 300 -> 90 px):
  the same metric range as the paper's 640-wide network (about 100 m down to 0.7 m).
- scale_min/scale_max 0.44-0.88 of the 640-wide frame, so the crop covers f_s = 0.34-0.69 of the
  width, the official range (1242-wide frames, 0.75-1.5, 640 crops).
"""

from __future__ import annotations

#: The recipe of the main run (and of every ablation, which changes one thing).
BASE = [
    "width=192",
    "height=64",
    "d_min=0.6",
    "d_max=90",
    "scale_min=0.44",
    "scale_max=0.88",
    "lr=2e-4",
    "milestones=",
    "log_every=10",
    "ckpt_every=100",
]

#: name -> (overrides on top of BASE, what it is).
VARIANTS: dict[str, tuple[list[str], str]] = {
    "op": ([], "orthogonal planes 49+14, MLL, R_C + NPE (the method)"),
    "vp49": (["planes=vertical-only"], "vertical planes only (49)"),
    "vp63": (["planes=vertical-only", "n_vertical=63"], "vertical planes only (63)"),
    "l1": (["photometric=l1"], "composite-image L1 instead of MLL"),
    "no_rc": (["rectify_planes=false"], "no R_C plane rectification"),
    "no_npe": (["use_npe=false"], "no NPE"),
    "no_rc_no_npe": (["rectify_planes=false", "use_npe=false"], "neither R_C nor NPE"),
    # controls (docs/results.md "Controls"): not the method
    "sup": (["supervision=depth"], "supervised ceiling: L1 on log depth of the composed depth vs dense GT"),
    "smooth0": (["lambda_smooth=0"], "no smoothness term (ground-recall control)"),
    # control 3: resolution and width at the same wall-clock. The plane range and the crop
    # coverage stay those of BASE: d in pixels at the network width (x 320/192, x 640/192), and
    # the resize scale that keeps the crop at f_s = 0.34-0.68 of the frame width.
    "res320": (
        ["width=320", "height=96", "d_min=1.0", "d_max=150", "scale_min=0.7333", "scale_max=1.4667"],
        "320x96 network input",
    ),
    "res640": (
        ["width=640", "height=192", "d_min=2.0", "d_max=300", "scale_min=1.4667", "scale_max=2.9333"],
        "640x192 network input",
    ),
    "wide": (["dec_channels=32,64,128,256,512"], "wider tiny: decoder channels x2 (ResNet-18 kept)"),
    # control 4: the encoder starts from the supervised ceiling's (a pretext on the world's
    # dense GT, run.py --pretext), decoder and heads random
    "init_sup": (["pretrained={pretext}"], "encoder initialised from the supervised ceiling's"),
    # stage 3 on top of the main run's checkpoint (the teacher, run.py --teacher); the stage-3
    # preset's LR (the tiny LR / 5) restored over BASE's, 192x64 kept (BASE overrides the preset)
    "sd_pp": (["lr=4e-5"], "stage 3, label d_pp (plain post-processing)"),
    "sd_uni": (["lr=4e-5"], "stage 3, unilateral occlusion mask"),
    "sd_bi": (["lr=4e-5"], "stage 3, bilateral occlusion masks (the method)"),
}

#: CLI flags of the stage-3 variants ("{teacher}" is replaced by the teacher checkpoint).
STAGE3_ARGS: dict[str, list[str]] = {
    "sd_pp": ["--stage", "3", "--teacher", "{teacher}", "--sd-label", "pp"],
    "sd_uni": ["--stage", "3", "--teacher", "{teacher}", "--sd-label", "unilateral"],
    "sd_bi": ["--stage", "3", "--teacher", "{teacher}", "--sd-label", "bilateral"],
}

#: The paper's tables: name -> the variants it compares (first = the method).
TABLES: dict[str, list[str]] = {
    "planes": ["op", "vp49", "vp63"],
    "loss": ["op", "l1"],
    "rc_npe": ["op", "no_rc", "no_npe", "no_rc_no_npe"],
    "sd": ["sd_bi", "sd_pp", "sd_uni"],
    "controls": ["op", "sup", "smooth0"],
    "resolution": ["op", "res320", "res640", "wide"],
    "init": ["op", "init_sup", "sup"],
}


def variants_of(tables: list[str]) -> list[str]:
    """The variants the given tables need, in a stable order."""
    names: list[str] = []
    for t in tables:
        for v in TABLES[t]:
            if v not in names:
                names.append(v)
    return names
