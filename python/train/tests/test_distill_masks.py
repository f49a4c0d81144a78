"""Analytic occlusion masks and pseudo labels: a fronto-parallel box in front of a wall.

Scene (left view, every row alike): wall at disparity dw = 2 px, box at db = 6 px over columns
[a, b) = [16, 24); the difference is D = 4 px. With integer disparities the warps are exact.
Teacher logits are one-hot: the true plane gets K, every other plane 0.
"""

from __future__ import annotations

import torch

from planedepth_train.distill import pseudo_label, teacher_from_branches, true_occlusion

W, H, A, B = 40, 3, 16, 24
DW, DB = 2.0, 6.0
D = int(DB - DW)


def scene_logits(k_box: float, k_wall: float) -> torch.Tensor:
    lg = torch.zeros(1, 2, H, W)
    lg[:, 0] = k_wall
    lg[:, 0, :, A:B] = 0.0
    lg[:, 1, :, A:B] = k_box
    return lg


def teacher(k_box: float, k_wall: float):
    torch.set_num_threads(1)
    lg = scene_logits(k_box, k_wall)
    logits = torch.cat([lg, lg.flip(-1)])  # the teacher sees the mirrored scene in its mirror branch
    d = torch.tensor([DW, DB]).view(1, 2, 1, 1).expand(2, 2, H, W).contiguous()
    return teacher_from_branches(logits, torch.full_like(logits, 0.5), d, torch.ones_like(d), 1)


def row(t: torch.Tensor) -> torch.Tensor:
    assert torch.equal(t[0, 0], t[0, 0, :1].expand(H, W))  # all rows alike
    return t[0, 0, 0]


def expected(zero_cols: list[range], value: float = 0.0) -> torch.Tensor:
    e = torch.ones(W)
    for r in zero_cols:
        e[list(r)] = value
    return e


def test_box_masks_are_bands_of_the_disparity_difference() -> None:
    """Foreground more confident than background (K_box > K_wall): where both planes land on the
    same right-view pixel the box wins, so every band is exactly D = db - dw px wide, value 0."""
    t = teacher(40.0, 20.0)
    # M_RL^L: wall pixels LEFT of the box hidden in the right view, [a - D, a); plus the left
    # image border [0, dw) that the right camera never sees.
    torch.testing.assert_close(row(t.m_rl), expected([range(A - D, A), range(0, int(DW))]), atol=1e-6, rtol=0)
    # M_LR^L (the mirror branch, shifts swapped): the band RIGHT of the box, [b, b + D).
    torch.testing.assert_close(row(t.m_lr), expected([range(B, B + D), range(W - int(DW), W)]), atol=1e-6, rtol=0)
    # M^R (right view): the box sits at [a - db, b - db) there; disoccluded wall right of it,
    # [b - db, b - dw), has no source in the left view.
    cols = [range(B - int(DB), B - int(DW)), range(W - int(DW), W)]
    torch.testing.assert_close(row(t.m_r), expected(cols), atol=1e-6, rtol=0)
    # band widths counted directly (interior only)
    assert int((row(t.m_rl)[4:-4] < 0.5).sum()) == D
    assert int((row(t.m_lr)[4:-4] < 0.5).sum()) == D
    assert int((row(t.m_r)[4:-4] < 0.5).sum()) == D
    # the teacher's disparities: the box and the wall, and d_ff the same (mirror-consistent teacher)
    truth = torch.full((W,), DW)
    truth[A:B] = DB
    torch.testing.assert_close(row(t.disp), truth)
    torch.testing.assert_close(row(t.disp_ff), truth)


def test_equal_confidence_splits_the_contested_pixels() -> None:
    """K_box = K_wall: the contested right-view pixels split the softmax 1/2 : 1/2, so the
    M_RL^L band straddles the box edge: 0.5 over [a - D, a + D) (documented limitation)."""
    t = teacher(20.0, 20.0)
    e = expected([range(A - D, A + D)], 0.5)
    e[: int(DW)] = 0.0
    torch.testing.assert_close(row(t.m_rl), e, atol=1e-6, rtol=0)


def test_label_picks_d_pp_d_and_d_ff_pixel_for_pixel() -> None:
    torch.manual_seed(0)
    shape = (2, 1, 5, 7)
    d, d_ff = torch.rand(shape) * 50 + 1, torch.rand(shape) * 50 + 1
    m_rl = (torch.rand(shape) > 0.3).float()
    m_lr = (torch.rand(shape) > 0.3).float()
    m_rl[0, 0, 0, :3] = 0.37  # fractional values blend, they are not special cases
    sd = pseudo_label("bilateral", d, d_ff, m_rl, m_lr)
    d_pp = 0.5 * (d + d_ff)
    both = (m_rl == 1) & (m_lr == 1)
    only_rl = (m_rl == 1) & (m_lr == 0)
    assert both.any() and only_rl.any() and (m_rl == 0).any()
    assert torch.equal(sd[both], d_pp[both])  # both masks 1: the post-processed mean
    assert torch.equal(sd[only_rl], d[only_rl])  # right-side occlusion: d (artefacts of d_ff)
    assert torch.equal(sd[m_rl == 0], d_ff[m_rl == 0])  # left-side occlusion: d_ff
    frac = m_rl == 0.37
    want = 0.37 * (m_lr * d_pp + (1 - m_lr) * d) + 0.63 * d_ff
    torch.testing.assert_close(sd[frac], want[frac])
    uni = pseudo_label("unilateral", d, d_ff, m_rl, m_lr)
    assert torch.equal(uni[m_rl == 1], d[m_rl == 1]) and torch.equal(uni[m_rl == 0], d_ff[m_rl == 0])
    assert torch.equal(pseudo_label("pp", d, d_ff, m_rl, m_lr), d_pp)


def test_bilateral_label_removes_both_side_artefacts_of_the_box() -> None:
    """d bleeds the box over its left band, d_ff over its right band (occlusion artefacts):
    the bilateral label is the truth everywhere, plain PP is wrong on both bands."""
    t = teacher(40.0, 20.0)
    truth = torch.full((1, 1, H, W), DW)
    truth[..., A:B] = DB
    d, d_ff = truth.clone(), truth.clone()
    d[..., A - D : A] = DB
    d_ff[..., B : B + D] = DB
    inner = slice(int(DW), W - int(DW))
    bil = pseudo_label("bilateral", d, d_ff, t.m_rl, t.m_lr)
    torch.testing.assert_close(bil[..., inner], truth[..., inner], atol=1e-6, rtol=0)
    pp = pseudo_label("pp", d, d_ff, t.m_rl, t.m_lr)
    err = (pp - truth).abs()[0, 0, 0]
    assert torch.equal(err > 0, expected([range(A - D, A), range(B, B + D)], 0.0) == 0)


def test_true_occlusion_of_the_box_equals_the_one_hot_masks() -> None:
    """The geometric bands from the true disparity (bench/distill's reference) are exactly the
    zero sets of M_RL^L and M_LR^L of the confident one-hot teacher, borders included."""
    truth = torch.full((H, W), DW)
    truth[:, A:B] = DB
    hid_r, hid_m = true_occlusion(truth)
    t = teacher(40.0, 20.0)
    assert torch.equal(hid_r, t.m_rl[0, 0] < 0.5)
    assert torch.equal(hid_m, t.m_lr[0, 0] < 0.5)
    assert int(hid_r[0].sum()) == D + int(DW) and int(hid_m[0].sum()) == D + int(DW)


def test_true_occlusion_of_slanted_and_stepped_rows() -> None:
    # a surface receding to the right (disparity falls 0.4 px per column) hides nothing inside
    slope = 20.0 - 0.4 * torch.arange(W, dtype=torch.float32)
    hid_r, hid_m = true_occlusion(slope)
    cols = torch.arange(W)
    assert torch.equal(hid_r, slope > cols + 0.5)  # only the left border: x - D < -0.5
    assert torch.equal(hid_m, cols + slope > W - 0.5)  # only the right border: x + D > W - 1 + 0.5
    assert hid_r.sum() == 14 and hid_m.sum() == 7  # x < 19.5 / 1.4 and x > 19.5 / 0.6
    # a 10-px step down (near left half, far right half): the right half's first 10 columns
    # are hidden from the mirror camera, nothing is hidden in the right view except the border
    step = torch.where(torch.arange(W) < 20, torch.tensor(12.0), torch.tensor(2.0))
    hid_r, hid_m = true_occlusion(step)
    assert hid_r.nonzero().flatten().tolist() == list(range(12))
    assert hid_m.nonzero().flatten().tolist() == list(range(20, 30)) + [W - 2, W - 1]
