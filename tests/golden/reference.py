"""Independent numpy reference for PlaneDepth's geometry; writes tests/golden/*.json.

Implemented from the equations (paper Sec. 3 + supplement, and the plane maps and composition
of the official `DepthDecoder`), not from the Rust or PyTorch code.
All maths in float64. Schema: tests/golden/README.md. Run from the repository root:

    .venv/bin/python tests/golden/reference.py
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parent
FX_NORM, FY_NORM, BASELINE_M, NET_B = 0.58, 1.92, 0.54, 0.1
SCALE = BASELINE_M / NET_B  # 5.4 m per net unit
PLANES = dict(n_vertical=49, d_min=2.0, d_max=300.0, n_ground=14, h_min=1.0, h_max=2.0)
SIG_MIN, SIG_MAX, GY_EPS = 0.01, 1.0, 1e-7


def arr(a, digits: int | None = None) -> dict:
    """{"shape", "data"} with data flattened in C order, rounded to `digits` significant digits
    (default: 17 = exact for arrays of at most 64 values, 9 for larger ones)."""
    a = np.asarray(a)
    if digits is None:
        digits = 17 if a.size <= 64 else 9
    if a.dtype.kind in "biu":
        data = [int(v) for v in a.ravel()]
    else:
        data = [float(f"{v:.{digits}g}") for v in a.astype(np.float64).ravel()]
    return {"shape": list(a.shape), "data": data}


def f32_inputs(a) -> np.ndarray:
    """Rounds inputs to 4 decimals so that both languages parse exactly the same numbers."""
    return np.round(np.asarray(a, dtype=np.float64), 4)


# ---------------------------------------------------------------- crop grid and R_C
def grid_case(c: dict) -> dict:
    """gx_first/gx_last/gy_first/gy_last of a case (from_crop, resize_crop or full)."""
    if c["kind"] == "full":
        return dict(gx=(-1.0, 1.0), gy=(-1.0, 1.0))
    if c["kind"] == "crop":  # fraction fs of width and height centred at (gx0, gy0)
        fs, gx0, gy0 = c["fs"], c["gx0"], c["gy0"]
        return dict(gx=(gx0 - fs, gx0 + fs), gy=(gy0 - fs, gy0 + fs))
    # resize_crop: the resized full image has grid linspace(-1, 1); crop a window of it
    lx = np.linspace(-1.0, 1.0, c["resized_w"])
    ly = np.linspace(-1.0, 1.0, c["resized_h"])
    x0, y0, w, h = c["x0"], c["y0"], c["width"], c["height"]
    return dict(gx=(lx[x0], lx[x0 + w - 1]), gy=(ly[y0], ly[y0 + h - 1]))


def grid_of(c: dict) -> np.ndarray:
    g = grid_case(c)
    xs = np.linspace(*g["gx"], c["width"])
    ys = np.linspace(*g["gy"], c["height"])
    gx, gy = np.meshgrid(xs, ys)
    return np.stack([gx, gy])  # [2,H,W]


def crop_quantities(grid: np.ndarray) -> tuple[float, float, float]:
    """fs, gx0, gy0 from the grid corners (official trainer.predict_poses)."""
    fs = (grid[0, 0, -1] - grid[0, 0, 0]) / 2
    gx0 = (grid[0, 0, -1] + grid[0, 0, 0]) / 2
    gy0 = (grid[1, -1, 0] + grid[1, 0, 0]) / 2
    return fs, gx0, gy0


def rc_matrix(fs: float, gx0: float, gy0: float) -> np.ndarray:
    """Paper Eq. Rc with (c_x - p_x)/f_x = -gx0/(2*0.58), (c_y - p_y)/f_y = -gy0/(2*1.92)."""
    return np.array([[1, 0, -gx0 / (2 * FX_NORM)], [0, 1, -gy0 / (2 * FY_NORM)], [0, 0, fs]])


def rectify_plane(rc: np.ndarray, n: np.ndarray, delta: float):
    """Paper Eq. ground_planes_rc: n~ = R_C^-T n / |R_C^-T n|, delta~ = delta / |R_C^-T n|."""
    m = np.linalg.inv(rc).T @ n
    return m / np.linalg.norm(m), delta / np.linalg.norm(m)


# ---------------------------------------------------------------- planes
def planes_of(residual: np.ndarray):
    p = PLANES
    nv, ng = p["n_vertical"], p["n_ground"]
    k = np.arange(nv) + residual[:nv]
    d = p["d_max"] * (p["d_min"] / p["d_max"]) ** (k / (nv - 1))  # Eq. d_space
    j = np.arange(ng) + residual[nv:]
    h = p["h_min"] + j / (ng - 1) * (p["h_max"] - p["h_min"])  # Eq. h_space, metres
    return d, h


def plane_maps(c: dict, residual: np.ndarray):
    """Official DepthDecoder: disparity [N,H,W] at width W and mask [N,H,W]."""
    grid = grid_of(c)
    w = c["width"]
    fs, _, _ = crop_quantities(grid)
    d, h = planes_of(residual)
    gy = grid[1]
    mask_g = (gy >= GY_EPS).astype(np.int64)
    gyc = np.maximum(gy, GY_EPS)
    hn = h / SCALE  # net units
    z = fs * hn[:, None, None] * FY_NORM / (gyc[None] / 2)  # net depth of ground planes
    dg = NET_B * FX_NORM * w / z
    dv = np.broadcast_to(d[:, None, None], (len(d),) + gy.shape)
    disp = np.concatenate([dv, dg])
    mask = np.concatenate([np.ones(dv.shape, np.int64), np.broadcast_to(mask_g, dg.shape)])
    return disp, mask


# ---------------------------------------------------------------- composition
def softmax_masked(logits, mask):
    lm = logits * mask
    e = np.exp(lm - lm.max(axis=0, keepdims=True))
    return e / e.sum(axis=0, keepdims=True)


def compose_official(logits, sigma, disp, mask, nv):
    pi = softmax_masked(logits, mask)
    w = pi / np.clip(sigma, SIG_MIN, SIG_MAX) * mask
    w = w / w.sum(axis=0, keepdims=True)
    return dict(
        weights=w,
        disp=(w * disp).sum(0),
        ground_prob=w[nv:].sum(0),
        confidence=w.max(0),
        argmax=w.argmax(0),
    )


def compose_density(logits, sigma, disp, mask, nv, width):
    """Paper Eq. pred_depth in net depth D = 0.1*0.58*W/d; masked planes take no part."""
    pi = softmax_masked(logits, mask) * mask
    s = np.clip(sigma, SIG_MIN, SIG_MAX)
    depth = NET_B * FX_NORM * width / disp
    n, hgt, wid = logits.shape
    p = np.zeros_like(pi)
    for i in range(n):  # p_i = sum_j pi_j exp(-|D_i - D_j|/s_j) / (2 s_j)
        p[i] = (pi / (2 * s) * np.exp(-np.abs(depth[i][None] - depth) / s)).sum(0)
    p = p * mask
    z = p.sum(0)
    dhat = (p * depth).sum(0) / z
    return dict(
        prob=p / z,
        depth=dhat,
        disp=NET_B * FX_NORM * width / dhat,
        ground_prob=p[nv:].sum(0) / z,
        confidence=p.max(0) / z,
        argmax=p.argmax(0),
        mmp=float((p.max(0) / z).mean()),
    )


# ---------------------------------------------------------------- homography
def homography(k, r, t, n, delta):
    """Paper Eq. homography: H = K (R + t n^T / delta) K^-1 (plane's view -> other view)."""
    return k @ (r + np.outer(t, n) / delta) @ np.linalg.inv(k)


def map_point(k, r, t, n, delta, x, y):
    """Maps pixel (x, y) of the plane's view; valid when the ray meets the plane in front
    of the first camera (lambda > 0) and the point is in front of the second (z2 > 0)."""
    ray = np.linalg.inv(k) @ np.array([x, y, 1.0])
    denom = n @ ray
    lam = delta / denom if denom != 0 else -1.0
    w2 = r @ (lam * ray) + t
    ok = bool(lam > 0 and w2[2] > 0)
    q = k @ w2
    return [float(q[0] / q[2]), float(q[1] / q[2])] if ok else None


def rot(ax, ay, az):
    cx, sx, cy, sy, cz, sz = np.cos(ax), np.sin(ax), np.cos(ay), np.sin(ay), np.cos(az), np.sin(az)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


# ---------------------------------------------------------------- post-processing
def pp_mean(d, d_flip):
    return 0.5 * (d + d_flip[:, ::-1])


def pp_edge(d, d_flip):
    """monodepth2 batch_post_process_disparity with r = flip(d_flip)."""
    h, w = d.shape
    r = d_flip[:, ::-1]
    m = 0.5 * (d + r)
    lgrid, _ = np.meshgrid(np.linspace(0, 1, w), np.linspace(0, 1, h))
    l_mask = 1.0 - np.clip(20 * (lgrid - 0.05), 0, 1)
    r_mask = l_mask[:, ::-1]
    return r_mask * d + l_mask * r + (1.0 - l_mask - r_mask) * m


# ---------------------------------------------------------------- cases
CASES = [
    dict(name="full_8x6", kind="full", width=8, height=6, residual="zero"),
    dict(name="crop_8x6", kind="crop", width=8, height=6, fs=0.5, gx0=0.25, gy0=0.3, residual="random"),
    dict(name="crop_low_8x6", kind="crop", width=8, height=6, fs=0.7, gx0=-0.3, gy0=-0.4, residual="random"),
    dict(
        name="resize_crop_8x6",
        kind="resize_crop",
        width=8,
        height=6,
        resized_w=20,
        resized_h=12,
        x0=5,
        y0=4,
        residual="random",
    ),
]


def residual_of(c, rng):
    n = PLANES["n_vertical"] + PLANES["n_ground"]
    return np.zeros(n) if c["residual"] == "zero" else f32_inputs(rng.uniform(-0.5, 0.5, n))


def case_json(c, res):
    d = {k: v for k, v in c.items() if k not in ("residual",)}
    d["residual"] = [float(v) for v in res]
    return d


def write(name: str, obj: dict) -> None:
    (OUT / name).write_text(json.dumps(obj, separators=(",", ":")) + "\n")


def main() -> None:
    rng = np.random.default_rng(20230613)
    meta = {"planes": PLANES, "generator": "tests/golden/reference.py"}
    # grids, R_C, rectified ground normal, pose rectification, plane maps
    cases, residuals = [], {}
    for c in CASES:
        res = residual_of(c, rng)
        residuals[c["name"]] = res
        grid = grid_of(c)
        fs, gx0, gy0 = crop_quantities(grid)
        rc = rc_matrix(fs, gx0, gy0)
        d, h = planes_of(res)
        n_g, s = rectify_plane(rc, np.array([0.0, 1.0, 0.0]), 1.0)
        r = rot(0.02, -0.05, 0.01)
        t = np.array([-0.1, 0.02, 0.3])
        disp, mask = plane_maps(c, res)
        cases.append(
            dict(
                case=case_json(c, res),
                grid=arr(grid),
                fs=float(fs),
                gx0=float(gx0),
                gy0=float(gy0),
                rc=arr(rc),
                vertical_disparity_px=arr(d),
                ground_height_m=arr(h),
                ground_normal=arr(n_g),
                ground_distance_m=arr(h * s),
                pose=dict(r=arr(r), t=arr(t), r_rect=arr(rc @ r @ np.linalg.inv(rc)), t_rect=arr(rc @ t)),
                disp=arr(disp),
                mask=arr(mask),
            )
        )
    write("planes.json", {**meta, "cases": cases})

    # compositions on two of the cases, plus the density rule on a wider image
    comp = []
    for name in ("full_8x6", "crop_8x6"):
        c = next(x for x in CASES if x["name"] == name)
        disp, mask = plane_maps(c, residuals[name])
        shape = disp.shape
        logits = f32_inputs(rng.normal(0, 3, shape))
        logits[5, :, :3] = 60.0  # large logits (stability) on a few pixels
        logits[50, 4:, 5:] = -45.0
        sigma = f32_inputs(rng.uniform(0.004, 1.2, shape))  # outside [0.01, 1] too (clamp)
        o = compose_official(logits, sigma, disp, mask, PLANES["n_vertical"])
        de = compose_density(logits, sigma, disp, mask, PLANES["n_vertical"], c["width"])
        comp.append(
            dict(
                case=case_json(c, residuals[name]),
                logits=arr(logits),
                sigma=arr(sigma),
                official={k: arr(v) for k, v in o.items()},
                density={k: (v if k == "mmp" else arr(v)) for k, v in de.items() if k != "prob"},
            )
        )
    wide = dict(name="full_64x3", kind="full", width=64, height=3, residual="random")
    res = residual_of(wide, rng)
    disp, mask = plane_maps(wide, res)
    logits = f32_inputs(rng.normal(0, 4, disp.shape))
    sigma = f32_inputs(rng.uniform(0.01, 0.3, disp.shape))
    de = compose_density(logits, sigma, disp, mask, PLANES["n_vertical"], 64)
    comp.append(
        dict(
            case=case_json(wide, res),
            logits=arr(logits),
            sigma=arr(sigma),
            density={k: (v if k == "mmp" else arr(v)) for k, v in de.items() if k != "prob"},
        )
    )
    write("composition.json", {**meta, "cases": comp})

    # homographies
    homs = []
    k = np.array([[0.58 * 64, 0, 32], [0, 1.92 * 20, 10], [0, 0, 1.0]])
    pts = [(3.0, 2.0), (32.0, 10.0), (60.5, 18.0), (10.0, 1.0), (50.0, 15.0)]
    for r, t, n, delta in [
        (np.eye(3), np.array([-0.54, 0, 0]), np.array([0, 0, 1.0]), 7.5),
        (rot(0.01, 0.03, -0.02), np.array([0.1, -0.05, 0.8]), np.array([0, 1.0, 0]), 1.6),
        (rot(-0.04, 0.02, 0.0), np.array([0.3, 0.0, -0.2]), np.array([0.0, 0.6, 0.8]), 4.0),
    ]:
        hm = homography(k, r, t, n, delta)
        homs.append(
            dict(
                k=arr(k),
                r=arr(r),
                t=arr(t),
                n=arr(n),
                delta=delta,
                h=arr(hm),
                points=[list(p) for p in pts],
                mapped=[map_point(k, r, t, n, delta, *p) for p in pts],
            )
        )
    write("homography.json", {**meta, "cases": homs})

    # post-processing
    d = f32_inputs(rng.uniform(1, 80, (4, 25)))
    dfl = f32_inputs(rng.uniform(1, 80, (4, 25)))
    write(
        "postprocess.json",
        {**meta, "disp": arr(d), "disp_flipped": arr(dfl), "mean": arr(pp_mean(d, dfl)), "edge": arr(pp_edge(d, dfl))},
    )


if __name__ == "__main__":
    main()
