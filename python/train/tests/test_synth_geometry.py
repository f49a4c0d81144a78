"""Unit checks of the synthetic world's ray caster and texture filters (analytic cases)."""

from __future__ import annotations

import io

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from planedepth_train.synth.raycast import cast_boxes, entry_axes, project_bounds, safe_inverse
from planedepth_train.synth.rig import rot_x, rot_y, rot_z
from PIL import Image

from planedepth_train.synth.kitti_writer import encode_png
from planedepth_train.synth.texture import _tile, noise, pulse, stripes


def test_slab_hits_a_wall_at_the_analytic_distance():
    # rays (1, y, z) towards a wall x in [10, 11]: t = 10 exactly where |y|, |z| are inside
    ys, zs = np.meshgrid(np.linspace(-0.5, 0.5, 11), np.linspace(-0.3, 0.3, 7))
    d = (np.ones_like(ys, np.float32), ys.astype(np.float32), zs.astype(np.float32))
    inv = tuple(safe_inverse(c) for c in d)
    t = np.full(ys.shape, np.inf, np.float32)
    obj = np.full(ys.shape, -1, np.int32)
    lo, hi = np.array([[10.0, -20.0, -10.0]]), np.array([[11.0, 20.0, 10.0]])
    cast_boxes(inv, lo, hi, np.array([[0, 7, 0, 11]]), np.array([0]), t, obj)
    np.testing.assert_allclose(t, 10.0, rtol=1e-6)
    assert (obj == 0).all()
    # a nearer box in front of part of the wall wins there
    lo2, hi2 = np.array([[5.0, 0.0, -2.0]]), np.array([[6.0, 10.0, 2.0]])
    cast_boxes(inv, lo2, hi2, np.array([[0, 7, 0, 11]]), np.array([1]), t, obj)
    assert (t[:, ys[0] > 0] == 5.0).all() and (obj[:, ys[0] > 0] == 1).all()
    assert (t[:, ys[0] < 0] == 10.0).all()
    axis, hi_face = entry_axes(inv, np.concatenate([lo, lo2]), np.concatenate([hi, hi2]), obj)
    assert (axis == 0).all() and not hi_face.any()  # every ray entered through a lo x face
    # rays grazing along +y into the side face y = 1 of a box enter through the y slab
    t2 = np.full((1, 1), np.inf, np.float32)
    o2 = np.full((1, 1), -1, np.int32)
    d2 = tuple(safe_inverse(np.full((1, 1), v, np.float32)) for v in (0.1, 1.0, 0.0))
    lo3, hi3 = np.array([[-1.0, 1.0, -1.0]]), np.array([[1.0, 3.0, 1.0]])
    cast_boxes(d2, lo3, hi3, np.array([[0, 1, 0, 1]]), np.array([0]), t2, o2)
    a2, h2 = entry_axes(d2, lo3, hi3, o2)
    assert t2[0, 0] == 1.0 and a2[0, 0] == 1 and not h2[0, 0]
    # and a ray going -x into a box behind the origin enters through its hi x face
    d3 = tuple(safe_inverse(np.full((1, 1), v, np.float32)) for v in (-1.0, 0.05, 0.0))
    t3, o3 = np.full((1, 1), np.inf, np.float32), np.full((1, 1), -1, np.int32)
    lo4, hi4 = np.array([[-8.0, -1.0, -1.0]]), np.array([[-4.0, 1.0, 1.0]])
    cast_boxes(d3, lo4, hi4, np.array([[0, 1, 0, 1]]), np.array([0]), t3, o3)
    a3, h3 = entry_axes(d3, lo4, hi4, o3)
    assert t3[0, 0] == 4.0 and a3[0, 0] == 0 and h3[0, 0]


@settings(max_examples=60, deadline=None)
@given(st.floats(-1.0, 1.0), st.floats(-0.3, 0.3), st.floats(-0.2, 0.2), st.integers(0, 10_000))
def test_projected_bounds_contain_every_visible_box_point(yaw, pitch, roll, seed):
    rng = np.random.default_rng(seed)
    lo = rng.uniform(-20, 20, (1, 3))
    hi = lo + rng.uniform(0.1, 15, (1, 3))
    r_world_cam = rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)
    r_sensor = r_world_cam.T
    u0, u1, v0, v1, ok = project_bounds(lo, hi, r_sensor, near=0.05)
    pts = lo + rng.random((4000, 3)) * (hi - lo)
    c = pts @ r_sensor.T
    vis = c[:, 2] > 0.05
    if not ok[0]:
        assert not vis.any()
        return
    u, v = c[vis, 0] / c[vis, 2], c[vis, 1] / c[vis, 2]
    eps = 1e-9
    assert (u >= u0[0] - eps).all() and (u <= u1[0] + eps).all()
    assert (v >= v0[0] - eps).all() and (v <= v1[0] + eps).all()


def test_stripe_coverage_is_the_exact_box_filter():
    # a 0.1-wide line every 1.0: coverage averages to 0.1 for any footprint, is 1 at the centre
    x = np.linspace(0, 1, 100001)[:-1]
    for fp in (0.01, 0.05, 0.3, 2.0):
        cov = stripes(x, 1.0, 0.1, np.full_like(x, fp))
        assert abs(cov.mean() - 0.1) < 1e-3
    sharp = stripes(np.array([0.0, 0.04, 0.06, 0.5]), 1.0, 0.1, np.full(4, 1e-3))
    np.testing.assert_allclose(sharp, [1, 1, 0, 0], atol=1e-9)
    np.testing.assert_allclose(pulse(np.array([0.0, 0.05, 1.0]), 0.1, np.full(3, 0.02)), [1, 0.5, 0])


def test_noise_is_filtered_towards_zero_far_away():
    rng = np.random.default_rng(0)
    s, t = rng.uniform(0, 100, 20000), rng.uniform(0, 100, 20000)
    near = noise(s, t, np.full(s.shape, 0.001), 0.01)
    far = noise(s, t, np.full(s.shape, 2.0), 0.01)
    assert 0.5 < near.std() < 1.5
    assert far.std() < 0.5 * near.std()
    # the same surface point gives the same value (left/right views agree)
    np.testing.assert_array_equal(noise(s, t, np.full(s.shape, 0.02), 0.01),
                                  noise(s.copy(), t.copy(), np.full(s.shape, 0.02), 0.01))


def _textbook_slab(d: tuple, lo: np.ndarray, hi: np.ndarray):
    """Reference: nearest hit of every ray (origin 0) over all boxes by the plain slab test."""
    t = np.full(d[0].shape, np.inf)
    obj = np.full(d[0].shape, -1)
    axis = np.zeros(d[0].shape, int)
    for k in range(len(lo)):
        with np.errstate(divide="ignore", invalid="ignore"):
            a = [lo[k, c] / d[c].astype(np.float64) for c in range(3)]
            b = [hi[k, c] / d[c].astype(np.float64) for c in range(3)]
        te = np.stack([np.minimum(x, y) for x, y in zip(a, b)])
        tx = np.stack([np.maximum(x, y) for x, y in zip(a, b)])
        tn, tf = te.max(0), tx.min(0)
        hit = (tn <= tf) & (tn > 0) & (tn < t)
        t[hit], obj[hit], axis[hit] = tn[hit], k, te.argmax(0)[hit]
    return t, obj, axis


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000))
@example(4712)  # no ray meets any box (found by CI)
def test_specialised_slab_test_with_culling_matches_the_textbook_test(seed):
    rng = np.random.default_rng(seed)
    n = 12
    lo = rng.uniform(-15, 15, (n, 3))
    hi = lo + rng.uniform(0.2, 6, (n, 3))
    lo[0], hi[0] = [-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]  # the origin inside a box: it sees nothing of it
    d = tuple(rng.uniform(-1, 1, (9, 13)).astype(np.float32) for _ in range(3))
    inv = tuple(safe_inverse(c) for c in d)
    ref_t, ref_obj, ref_axis = _textbook_slab(tuple(1.0 / c for c in inv), lo, hi)
    nearest = np.linalg.norm(np.clip(0.0, lo, hi), axis=1) / np.sqrt(3.0)  # |d| <= sqrt(3)
    rects = np.tile([0, 9, 0, 13], (n, 1))
    for bound in (None, nearest):
        t = np.full((9, 13), np.inf, np.float32)
        obj = np.full((9, 13), -1, np.int32)
        cast_boxes(inv, lo, hi, rects, np.arange(n), t, obj, bound)
        axis, hi_face = entry_axes(inv, lo, hi, obj)
        np.testing.assert_allclose(t, ref_t, rtol=1e-5)
        hit = np.isfinite(ref_t)
        assert (obj == ref_obj).mean() > 0.99  # float32 ties
        if hit.any():  # a draw where no ray meets a box has no entry faces to compare
            assert (axis[hit] == ref_axis[hit]).mean() > 0.99
        assert not (obj == 0).any()
        # the entry face is the hi face exactly when the ray runs against that axis
        mine = obj >= 0
        hit_dir = np.choose(axis.astype(int), d)
        assert (hi_face[mine] == (hit_dir[mine] < 0)).all()


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000))
def test_batched_small_box_test_equals_the_box_by_box_test(seed):
    # the batched test of small rectangles must give the very t and obj of testing the boxes
    # one by one in bound order, ties included: duplicated boxes (exact ties everywhere) go
    # to the box tested first, and a box never replaces an earlier hit at the same distance
    from planedepth_train.synth import raycast

    rng = np.random.default_rng(seed)
    n = 10
    lo = rng.uniform(-12, 12, (n, 3))
    hi = lo + rng.uniform(0.2, 6, (n, 3))
    lo[0], hi[0] = [2.0, -3.0, -3.0], [4.0, 3.0, 3.0]  # ahead of the +x rays below
    lo[1], hi[1] = lo[0], hi[0]  # an exact duplicate
    lo[2], hi[2] = [-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]  # contains the origin
    d = tuple(rng.uniform(-1, 1, (12, 17)).astype(np.float32) for _ in range(3))
    d[0][:, :9] = np.abs(d[0][:, :9]) + 0.5
    inv = tuple(safe_inverse(c) for c in d)
    r0, c0 = rng.integers(0, 6, n), rng.integers(0, 8, n)
    rects = np.stack([r0, r0 + rng.integers(1, 7, n), c0, c0 + rng.integers(1, 10, n)], 1)
    rects[0] = rects[1] = [0, 12, 0, 17]
    bound = rng.uniform(0, 2, n).astype(np.float32)
    bound[1] = bound[0]
    ids = rng.permutation(40)[:n]
    t_before = np.full((12, 17), np.inf, np.float32)
    t_before[:3] = rng.uniform(0.5, 20, (3, 17))  # earlier hits (ground) in the top rows
    out = []
    saved = raycast.SMALL_AREA
    try:
        for area in (0, 40, 10**9):  # every box one by one / mixed / every box batched
            raycast.SMALL_AREA = area
            t, obj = t_before.copy(), np.full((12, 17), -1, np.intp)
            cast_boxes(inv, lo, hi, rects, ids, t, obj, bound)
            out.append((t, obj))
    finally:
        raycast.SMALL_AREA = saved
    for t, obj in out[1:]:
        np.testing.assert_array_equal(t, out[0][0])
        np.testing.assert_array_equal(obj, out[0][1])
    assert not np.isin(out[0][1], ids[[1, 2]]).any()  # the duplicate loses every tie
    assert (out[0][1] == ids[0]).sum() > 20


def test_trilinear_noise_is_the_exact_mip_level_at_power_of_two_footprints():
    # at footprint = texel * 2^l the lookup must be plain periodic bilinear on mip level l
    tile = _tile(12345)
    rng = np.random.default_rng(1)
    s, t = rng.uniform(-30, 30, 3000), rng.uniform(-30, 30, 3000)
    for lvl in (0, 2, 5):
        m = tile.reshape(1024 >> lvl, 1 << lvl, 1024 >> lvl, 1 << lvl).mean(axis=(1, 3))
        x, y = s / 0.01 / 2**lvl - 0.5, t / 0.01 / 2**lvl - 0.5
        x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
        fx, fy = x - x0, y - y0
        n = m.shape[0]

        def at(i, j):
            return m[j % n, i % n]

        ref = ((1 - fy) * ((1 - fx) * at(x0, y0) + fx * at(x0 + 1, y0))
               + fy * ((1 - fx) * at(x0, y0 + 1) + fx * at(x0 + 1, y0 + 1)))
        got = noise(s, t, np.full(s.shape, 0.01 * 2**lvl), 0.01)
        np.testing.assert_allclose(got, ref, atol=2e-3)  # float32 texel coordinates


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from([0, 1, 6]))
def test_png_encoder_round_trips_through_pil(seed, level):
    rng = np.random.default_rng(seed)
    h, w = rng.integers(1, 20, 2)
    for a in (rng.integers(0, 256, (h, w, 3), dtype=np.uint8), rng.integers(0, 65536, (h, w), dtype=np.uint16),
              rng.integers(0, 256, (h, w), dtype=np.uint8)):
        back = np.array(Image.open(io.BytesIO(encode_png(a, level))))
        np.testing.assert_array_equal(back.astype(np.int64), a.astype(np.int64))
    with pytest.raises(TypeError):
        encode_png(np.zeros((4, 4), np.float32), 1)
