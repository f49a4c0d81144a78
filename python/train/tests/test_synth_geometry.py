"""Unit checks of the synthetic world's compiled ray caster and texture filters (analytic
cases, textbook references and a numpy parity check of the noise lookup)."""

from __future__ import annotations

import io
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from PIL import Image

from planedepth_train.synth import scene as S
from planedepth_train.synth.kitti_writer import encode_png
from planedepth_train.synth.raycast import native, project_bounds
from planedepth_train.synth.rig import rot_x, rot_y, rot_z
from planedepth_train.synth.texture import _tile, noise_tables, tables

N = native()


def grid(*comps) -> np.ndarray:
    """(R, C, 4) float32 ray records from direction components (R, C) each (length 1)."""
    d = np.broadcast_arrays(*(np.asarray(c, np.float32) for c in comps))
    out = np.ones(d[0].shape + (4,), np.float32)
    for c in range(3):
        out[..., c] = d[c]
    return out


def cast_boxes(rays, lo, hi, rects, ids, bound=None, t=None):
    """native.cast_boxes on fresh buffers (t given: the earlier hits); returns t, obj, code."""
    shape = rays.shape[:2]
    t = np.full(shape, np.inf, np.float32) if t is None else t.copy()
    obj = np.full(shape, -1, np.int32)
    code = np.full(shape, 6, np.uint8)
    N.cast_boxes(
        rays,
        np.asarray(lo, np.float64),
        np.asarray(hi, np.float64),
        np.asarray(rects, np.int64).reshape(-1, 4),
        np.asarray(ids, np.int64),
        None if bound is None else np.asarray(bound, np.float32),
        t,
        obj,
        code,
    )
    return t, obj, code


def safe_inverse(d: np.ndarray) -> np.ndarray:
    """The caster's inverse: 1 / d with |d| < 1e-12 nudged to 1e-12 (float32)."""
    d = np.asarray(d, np.float32)
    return np.float32(1.0) / np.where(np.abs(d) < 1e-12, np.float32(1e-12), d)


def test_slab_hits_a_wall_at_the_analytic_distance():
    # rays (1, y, z) towards a wall x in [10, 11]: t = 10 exactly where |y|, |z| are inside
    ys, zs = np.meshgrid(np.linspace(-0.5, 0.5, 11), np.linspace(-0.3, 0.3, 7))
    rays = grid(np.ones_like(ys), ys, zs)
    lo, hi = np.array([[10.0, -20.0, -10.0]]), np.array([[11.0, 20.0, 10.0]])
    t, obj, code = cast_boxes(rays, lo, hi, [[0, 7, 0, 11]], [0])
    np.testing.assert_allclose(t, 10.0, rtol=1e-6)
    assert (obj == 0).all()
    # a nearer box in front of part of the wall wins there (both tested: nearest bound first)
    lo2, hi2 = np.concatenate([lo, [[5.0, 0.0, -2.0]]]), np.concatenate([hi, [[6.0, 10.0, 2.0]]])
    t, obj, code = cast_boxes(rays, lo2, hi2, [[0, 7, 0, 11]] * 2, [0, 1], [10.0, 5.0])
    assert (t[:, ys[0] > 0] == 5.0).all() and (obj[:, ys[0] > 0] == 1).all()
    assert (t[:, ys[0] < 0] == 10.0).all() and (obj[:, ys[0] < 0] == 0).all()
    assert (code == 0).all()  # every ray entered through a lo x face
    # rays grazing along +y into the side face y = 1 of a box enter through the y slab (lo y)
    t2, _, c2 = cast_boxes(grid([[0.1]], [[1.0]], [[0.0]]), [[-1.0, 1.0, -1.0]], [[1.0, 3.0, 1.0]], [[0, 1, 0, 1]], [0])
    assert t2[0, 0] == 1.0 and c2[0, 0] == 2
    # and a ray going -x into a box behind the origin enters through its hi x face
    t3, _, c3 = cast_boxes(
        grid([[-1.0]], [[0.05]], [[0.0]]), [[-8.0, -1.0, -1.0]], [[-4.0, 1.0, 1.0]], [[0, 1, 0, 1]], [0]
    )
    assert t3[0, 0] == 4.0 and c3[0, 0] == 1
    # a box outside its rectangle's rays is not seen; rays outside the rectangle are not tested
    t4, obj4, _ = cast_boxes(rays, lo, hi, [[2, 4, 3, 5]], [0])
    assert (obj4[2:4, 3:5] == 0).all() and (obj4 >= 0).sum() == 4 and np.isinf(t4[0, 0])


def test_bad_arrays_raise_value_errors_naming_the_problem():
    rays = grid(np.ones((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)))
    lo, hi = [[1.0, -1.0, -1.0]], [[2.0, 1.0, 1.0]]
    with pytest.raises(ValueError, match=r"rects\[0\]"):
        cast_boxes(rays, lo, hi, [[0, 3, 0, 3]], [0])  # 3 rows > 2
    with pytest.raises(ValueError, match=r"ids\[0\]"):
        cast_boxes(rays, lo, hi, [[0, 2, 0, 3]], [1])
    with pytest.raises(ValueError, match="lo has shape"):
        cast_boxes(rays, [[1.0, 2.0]], hi, [[0, 2, 0, 3]], [0])
    with pytest.raises(ValueError, match="rays has shape"):
        cast_boxes(rays[..., :3].copy(), lo, hi, [[0, 2, 0, 3]], [0])
    with pytest.raises(ValueError, match="must be equal"):
        N.pulse(np.zeros(3, np.float32), 0.1, np.zeros(2, np.float32))


def _scene(half_width=3.0, kerb=0.15, sidewalk=2.0, boxes=()):
    """A compiled scene with this ground and boxes (lo, hi, class id) of style METAL."""
    road = SimpleNamespace(
        half_width=half_width,
        lane_width=3.0,
        kerb_height=kerb,
        sidewalk_width=sidewalk,
        centre_line=False,
        edge_lines=False,
        dash=3.0,
        gap=5.0,
    )
    n = len(boxes)
    light = {"sun": np.array([0.0, 0.0, 1.0], np.float32), "ambient": 0.5, "sky_off": np.zeros(2, np.float32)}
    sc = N.Scene(
        tables(),
        road,
        np.array([b[2] for b in boxes], np.uint8),
        np.full(n, S.METAL, np.uint8),
        np.full((n, 3), 0.5, np.float32),
        np.zeros((n, 2), np.float32),
        np.zeros((n, 5), np.float32),
        light,
    )
    lo = np.array([b[0] for b in boxes], np.float64).reshape(n, 3)
    hi = np.array([b[1] for b in boxes], np.float64).reshape(n, 3)
    return sc, lo, hi


def test_ground_cast_is_the_analytic_road_kerb_and_sidewalk():
    # origin 1.5 m above the road at y = 1; road |y| < 3, kerb 0.15 m, sidewalk 2 m wide, terrain beyond
    o = np.array([0.0, 1.0, 1.5])
    sc, lo, hi = _scene()
    dirs = [
        (1.0, 0.0, -0.25),  # road at t = 6
        (1.0, 0.5, -0.25),  # y = 1 + 0.5 t: |y| = 3 at t = 4 (z = 0.5): over the kerb, sidewalk at z = 0.15
        (1.0, 1.0, -1.0),  # y = 3 at t = 2 where z = -0.5 < 0: the road first, at t = 1.5 (y = 2.5)
        (1.0, 0.8, -0.6),  # road at t = 2.5 would be y = 3: kerb face at t = 2.5, z = 0 -> kerb (t = 2.5)
        (1.0, 2.0, -0.1),  # far out: terrain beyond y = 5
        (1.0, 0.0, 0.1),
    ]  # up: sky
    rays = grid(*np.array(dirs, np.float32).T[:, None, :])
    t, cls, obj, code = N.cast(sc, rays, o, lo, hi, np.zeros((0, 4), np.int64), np.zeros(0, np.int64), None)
    np.testing.assert_allclose(t[0, :4], [6.0, 1.35 / 0.25, 1.5, 2.5], rtol=1e-6)
    assert list(cls[0]) == [S.ROAD, S.SIDEWALK, S.ROAD, S.KERB, S.TERRAIN, S.SKY]
    assert np.isinf(t[0, 5]) and (obj == -1).all()
    np.testing.assert_allclose(t[0, 4], 1.35 / 0.1, rtol=1e-6)
    # a box on the road occludes the ground and gives its class and face
    sc2, lo2, hi2 = _scene(boxes=[((4.0, -1.0, 0.0), (5.0, 2.0, 2.0), S.CAR)])
    t2, cls2, obj2, code2 = N.cast(sc2, rays, o, lo2, hi2, np.array([[0, 1, 0, 6]]), np.array([0]), None)
    assert cls2[0, 0] == S.CAR and obj2[0, 0] == 0 and code2[0, 0] == 0 and t2[0, 0] == 4.0
    assert cls2[0, 2] == S.ROAD  # the road at t = 1.5 is nearer than the box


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
    x = np.linspace(0, 1, 100001)[:-1].astype(np.float32)
    for fp in (0.01, 0.05, 0.3, 2.0):
        cov = N.stripes(x, 1.0, 0.1, np.full_like(x, fp))
        assert abs(cov.mean() - 0.1) < 1e-3
    sharp = N.stripes(np.array([0.0, 0.04, 0.06, 0.5], np.float32), 1.0, 0.1, np.full(4, 1e-3, np.float32))
    np.testing.assert_allclose(sharp, [1, 1, 0, 0], atol=1e-4)  # float32 coordinates
    half = N.pulse(np.array([0.0, 0.05, 1.0], np.float32), 0.1, np.full(3, 0.02, np.float32))
    np.testing.assert_allclose(half, [1, 0.5, 0], atol=1e-5)


def test_noise_is_filtered_towards_zero_far_away():
    rng = np.random.default_rng(0)
    s, t = rng.uniform(0, 100, 20000).astype(np.float32), rng.uniform(0, 100, 20000).astype(np.float32)
    near = N.noise(tables(), s, t, np.full(s.shape, 0.001, np.float32), 0.01)
    far = N.noise(tables(), s, t, np.full(s.shape, 2.0, np.float32), 0.01)
    assert 0.5 < near.std() < 1.5
    assert far.std() < 0.5 * near.std()
    # the same surface point gives the same value (left/right views agree)
    fp = np.full(s.shape, 0.02, np.float32)
    np.testing.assert_array_equal(N.noise(tables(), s, t, fp, 0.01), N.noise(tables(), s.copy(), t.copy(), fp, 0.01))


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
    rays = grid(*d)
    ref_t, ref_obj, ref_axis = _textbook_slab(tuple(1.0 / safe_inverse(c) for c in d), lo, hi)
    nearest = np.linalg.norm(np.clip(0.0, lo, hi), axis=1) / np.sqrt(3.0)  # |d| <= sqrt(3)
    rects = np.tile([0, 9, 0, 13], (n, 1))
    for bound in (None, nearest):
        t, obj, code = cast_boxes(rays, lo, hi, rects, np.arange(n), bound)
        axis = code >> 1
        np.testing.assert_allclose(t, ref_t, rtol=1e-5)
        hit = np.isfinite(ref_t)
        assert (obj == ref_obj).mean() > 0.99  # float32 ties
        if hit.any():  # a draw where no ray meets a box has no entry faces to compare
            assert (axis[hit] == ref_axis[hit]).mean() > 0.99
        assert not (obj == 0).any()
        # the entry face is the hi face exactly when the ray runs against that axis
        mine = obj >= 0
        hit_dir = np.choose(np.where(mine, axis, 0).astype(int), d)
        assert ((code[mine] & 1 == 1) == (hit_dir[mine] < 0)).all()
        assert (code[~mine] == 6).all()  # untouched where no box is hit


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000))
def test_boxes_are_tested_nearest_bound_first_and_ties_keep_the_earlier_hit(seed):
    # the caster must give the very t and box ids of a float32 textbook test of the boxes one
    # by one in bound order on their rectangles, after the earlier hits: duplicated boxes
    # (exact ties everywhere) go to the box tested first, and a box never replaces an
    # earlier hit at the same distance
    rng = np.random.default_rng(seed)
    n = 10
    lo = rng.uniform(-12, 12, (n, 3))
    hi = lo + rng.uniform(0.2, 6, (n, 3))
    lo[0], hi[0] = [2.0, -3.0, -3.0], [4.0, 3.0, 3.0]  # ahead of the +x rays below
    lo[1], hi[1] = lo[0], hi[0]  # an exact duplicate
    lo[2], hi[2] = [-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]  # contains the origin
    d = [rng.uniform(-1, 1, (12, 17)).astype(np.float32) for _ in range(3)]
    d[0][:, :9] = np.abs(d[0][:, :9]) + 0.5
    rays = grid(*d)
    r0, c0 = rng.integers(0, 6, n), rng.integers(0, 8, n)
    rects = np.stack([r0, r0 + rng.integers(1, 7, n), c0, c0 + rng.integers(1, 10, n)], 1)
    rects[0] = rects[1] = [0, 12, 0, 17]
    # valid lower bounds of the hit distance (|d| <= sqrt(3)), in a random order
    bound = (np.linalg.norm(np.clip(0.0, lo, hi), axis=1) / np.sqrt(3.0) * rng.uniform(0, 1, n)).astype(np.float32)
    bound[1] = bound[0]
    ids = rng.permutation(40)[:n]
    big_lo, big_hi = np.zeros((40, 3)), np.ones((40, 3))
    big_lo[ids], big_hi[ids] = lo, hi
    t_before = np.full((12, 17), np.inf, np.float32)
    t_before[:3] = rng.uniform(0.5, 20, (3, 17))  # earlier hits (ground) in the top rows
    t, obj, _ = cast_boxes(rays, big_lo, big_hi, rects, ids, bound, t_before)
    ref_t, ref_obj = t_before.copy(), np.full((12, 17), -1)
    inv = [safe_inverse(c) for c in d]
    for k in np.argsort(bound, kind="stable"):
        a0, a1, b0, b1 = rects[k]
        sl = (slice(a0, a1), slice(b0, b1))
        e1 = [inv[c][sl] * np.float32(lo[k, c]) for c in range(3)]
        e2 = [inv[c][sl] * np.float32(hi[k, c]) for c in range(3)]
        tn = np.max([np.minimum(x, y) for x, y in zip(e1, e2)], 0)
        tf = np.min([np.maximum(x, y) for x, y in zip(e1, e2)], 0)
        win = (tn <= tf) & (tn > 0) & (tn < ref_t[sl])
        ref_t[sl][win], ref_obj[sl][win] = tn[win], ids[k]
    np.testing.assert_array_equal(t, ref_t)
    np.testing.assert_array_equal(obj, ref_obj)
    assert not np.isin(obj, ids[[1, 2]]).any()  # the duplicate loses every tie; the origin's box is unseen
    assert (obj == ids[0]).sum() > 20


def test_trilinear_noise_is_the_exact_mip_level_at_power_of_two_footprints():
    # at footprint = texel * 2^l the lookup must be plain periodic bilinear on mip level l
    tile = _tile(12345)
    rng = np.random.default_rng(1)
    s, t = rng.uniform(-30, 30, 3000).astype(np.float32), rng.uniform(-30, 30, 3000).astype(np.float32)
    for lvl in (0, 2, 5):
        m = tile.reshape(1024 >> lvl, 1 << lvl, 1024 >> lvl, 1 << lvl).mean(axis=(1, 3))
        x, y = s / 0.01 / 2**lvl - 0.5, t / 0.01 / 2**lvl - 0.5
        x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
        fx, fy = x - x0, y - y0
        n = m.shape[0]

        def at(i, j, m=m, n=n):
            return m[j % n, i % n]

        ref = (1 - fy) * ((1 - fx) * at(x0, y0) + fx * at(x0 + 1, y0)) + fy * (
            (1 - fx) * at(x0, y0 + 1) + fx * at(x0 + 1, y0 + 1)
        )
        got = N.noise(tables(), s, t, np.full(s.shape, 0.01 * 2**lvl, np.float32), 0.01)
        np.testing.assert_allclose(got, ref, atol=2e-3)  # float32 texel coordinates


def test_noise_lookups_match_a_numpy_reference_at_any_footprint():
    # the trilinear lookup (mip fraction from frexp) and the coarse layer of multi_noise,
    # written here in numpy on the same tables, in float32 like the compiled core
    table, offsets, lv3 = noise_tables()
    rng = np.random.default_rng(2)
    k = 5000
    s, t = rng.uniform(-50, 400, k).astype(np.float32), rng.uniform(-50, 50, k).astype(np.float32)
    fp = np.exp(rng.uniform(np.log(1e-4), np.log(20.0), k)).astype(np.float32)
    f32 = np.float32

    def cell(x, y, n):
        x0, y0 = np.floor(x), np.floor(y)
        return (y0.astype(np.int64) % n) * n + x0.astype(np.int64) % n, x - x0, y - y0

    def fine(s, t, fp, texel):
        inv = f32(1.0 / texel)
        v = np.clip(fp * inv, f32(1.0), f32(1024.0))
        m, e = np.frexp(v)
        frac, lv = m * f32(2.0) - f32(1.0), e - 1
        scale = np.ldexp(inv, -lv).astype(np.float32)
        idx, fx, fy = cell(s * scale - f32(0.5), t * scale - f32(0.5), 1024 >> lv)
        q = table[offsets[lv] + idx]
        c = q[:, :4] + frac[:, None] * q[:, 4:]
        return (c[:, 3] * fx + c[:, 2]) * fy + c[:, 0] + c[:, 1] * fx

    def coarse(s, t, texel):
        inv = f32(1.0 / texel)
        idx, fx, fy = cell(s * inv, t * inv, 128)
        c = lv3[idx]
        return ((c[:, 3] * fx + c[:, 2]) * fy + c[:, 0] + c[:, 1] * fx) * f32(2.0)

    ref = fine(s, t, fp, 0.008)
    assert ref.dtype == np.float32 and ref.std() > 0.3
    np.testing.assert_allclose(N.noise(tables(), s, t, fp, 0.008), ref, atol=1e-5)
    ref_multi = ref * f32(0.75) + coarse(s * f32(0.37) + f32(91.0), t * f32(0.37), 0.008 * 23.0) * f32(0.4)
    np.testing.assert_allclose(N.multi_noise(tables(), s, t, fp, 0.008), ref_multi, atol=1e-5)


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from([0, 1, 6]))
def test_png_encoder_round_trips_through_pil(seed, level):
    rng = np.random.default_rng(seed)
    h, w = rng.integers(1, 20, 2)
    for a in (
        rng.integers(0, 256, (h, w, 3), dtype=np.uint8),
        rng.integers(0, 65536, (h, w), dtype=np.uint16),
        rng.integers(0, 256, (h, w), dtype=np.uint8),
    ):
        back = np.array(Image.open(io.BytesIO(encode_png(a, level))))
        np.testing.assert_array_equal(back.astype(np.int64), a.astype(np.int64))
    with pytest.raises(TypeError):
        encode_png(np.zeros((4, 4), np.float32), 1)


def test_compiled_ids_match_scene_py() -> None:
    """The class and style ids compiled into the core are scene.py's (one definition each side)."""
    import planedepth_synth as core

    names = [
        "SKY",
        "ROAD",
        "LANE",
        "SIDEWALK",
        "KERB",
        "TERRAIN",
        "PLASTER",
        "BRICK",
        "CONCRETE",
        "LEAVES",
        "BARK",
        "METAL",
        "PAINT",
        "GLASS",
    ]
    assert {n: getattr(core, n) for n in names} == {n: getattr(S, n) for n in names}
