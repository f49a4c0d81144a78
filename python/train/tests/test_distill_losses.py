"""The M^R-masked stage-3 losses against the plain (unchunked) reference warp and MLL map."""

from __future__ import annotations

import torch
from torch import nn

from planedepth_train.config import Config
from planedepth_train.distill import distill_objective, freeze, run_teacher
from planedepth_train.losses import smooth_loss
from planedepth_train.mixture import compose_official
from planedepth_train.models import build_model
from planedepth_train.planes import plane_maps
from planedepth_train.rectify import full_grid
from tests.reference.stereo import mll_map, reconstruct_right


class Recorder(nn.Module):
    """A stand-in perceptual loss that keeps what it was given."""

    def forward(self, pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        self.pred, self.target = pred.detach().clone(), target.detach().clone()
        return ((pred - target) ** 2).mean()


def test_masked_mll_pc_and_sd_terms_match_the_reference() -> None:
    torch.set_num_threads(1)
    torch.manual_seed(3)
    cfg = Config.preset("tiny").override(["width=96", "height=64", "n_vertical=9", "n_ground=4"]).validate()
    student = build_model(cfg)
    teacher = freeze(build_model(cfg))  # a different (random) network: masks and labels are non-trivial
    student.eval()  # deterministic BatchNorm so the reference forward below sees the same numbers
    img_l, img_r = torch.rand(2, 3, 64, 96), torch.rand(2, 3, 64, 96)
    batch = {"aug_l": img_l * 0.9, "color_l": img_l, "color_r": img_r, "grid": full_grid(2, 64, 96)}
    rec_pc = Recorder()
    out = distill_objective(student, teacher, batch, cfg, rec_pc)

    t = run_teacher(teacher, cfg, batch["aug_l"], batch["grid"])
    assert 0.0 <= float(t.m_r.min()) and float(t.m_r.max()) <= 1.0 and float(t.m_r.min()) < 1.0
    logits, sigma, residual = student(batch["aug_l"], batch["grid"])
    dp, mask = plane_maps(cfg, residual, batch["grid"], 96)
    disp, _ = compose_official(logits, sigma, dp, mask)
    rec = reconstruct_right(batch["color_l"], logits, sigma, dp, mask)
    mll = (mll_map(rec.rgb_planes, img_r, rec.pi, rec.sigma) * t.m_r[:, 0]).mean()
    torch.testing.assert_close(out.terms["mll"], mll, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(rec_pc.pred, rec.rgb * t.m_r + img_r * (1 - t.m_r), rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(rec_pc.target, img_r)
    sd = (disp - t.label("bilateral")).abs().mean()
    torch.testing.assert_close(out.terms["sd"], sd, rtol=1e-5, atol=1e-6)
    total = mll + cfg.lambda_pc * out.terms["pc"] + cfg.lambda_smooth * smooth_loss(disp, img_l) + sd
    torch.testing.assert_close(out.total, total, rtol=1e-5, atol=1e-6)
    # another label switches only the sd term
    cfg.sd_label = "pp"
    out_pp = distill_objective(student, teacher, batch, cfg, None)
    torch.testing.assert_close(out_pp.terms["sd"], (disp - t.label("pp")).abs().mean(), rtol=1e-5, atol=1e-6)
    assert not torch.equal(out_pp.terms["sd"], out.terms["sd"])
