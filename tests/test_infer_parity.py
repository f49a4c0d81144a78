"""`planedepth infer` vs PyTorch on the same exported tiny model: the network in torch, the
official composition of planedepth_train, the training loader's resize; then every output format
re-read with an independent reader (numpy, PIL, a small PLY parser), `planedepth info`, and a
model without metadata rejected."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import onnx
import pytest
import torch
from PIL import Image

from planedepth_train.checkpoint import save_checkpoint
from planedepth_train.config import Config
from planedepth_train.data import resize_image
from planedepth_train.mixture import compose_official
from planedepth_train.models import build_model
from planedepth_train.planes import plane_maps
from planedepth_train.rectify import full_grid

REPO = Path(__file__).resolve().parents[1]
W, H = 128, 64
ALL = "depth-npy,depth-png,disp-npy,color,ground,confidence,ply,bev,panel"


@pytest.fixture(scope="module")
def model(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, torch.nn.Module, Config]:
    """A tiny random network whose ground logits are pushed up, so the ground mask is not empty."""
    torch.set_num_threads(1)
    torch.manual_seed(3)
    cfg = Config.preset("tiny")
    net = build_model(cfg).eval()
    with torch.no_grad():
        net.heads.dispconv.conv.bias[cfg.n_vertical :] += 1.5
    d = tmp_path_factory.mktemp("model")
    ckpt = save_checkpoint(d / "m.ckpt", net, cfg, step=7)
    out = d / "tiny.onnx"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "planedepth_train.export",
            "--checkpoint",
            str(ckpt),
            "--out",
            str(out),
            "--width",
            str(W),
            "--height",
            str(H),
        ],
        capture_output=True,
        text=True,
        cwd=REPO,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    assert "max abs diff" in r.stdout
    return out, net, cfg


def cv2_bilinear(src: np.ndarray, dw: int, dh: int) -> np.ndarray:
    """numpy cv2.resize(INTER_LINEAR) for float maps (independent of the Rust code)."""

    def taps(s: int, d: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        f = ((np.arange(d) + 0.5) * (s / d) - 0.5).astype(np.float32)
        i0 = np.floor(f).astype(np.int64)
        a = f - i0
        a[i0 < 0] = 0
        i0[i0 < 0] = 0
        hi = i0 >= s - 1
        a[hi] = 0
        i0[hi] = s - 1
        return i0, np.minimum(i0 + 1, s - 1), a

    x0, x1, ax = taps(src.shape[1], dw)
    y0, y1, ay = taps(src.shape[0], dh)
    rows = src[:, x0] * (1 - ax) + src[:, x1] * ax
    return rows[y0] * (1 - ay)[:, None] + rows[y1] * ay[:, None]


def reference(net: torch.nn.Module, cfg: Config, path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(depth [h,w] metres, ground prob [h,w]) at the input's size: the network on the
    loader-resized image, official composition, bilinear resize, depth 0.54 * 0.58 * W / disp."""
    rgb = np.asarray(Image.open(path).convert("RGB"), dtype=np.float32) / 255.0
    h, w = rgb.shape[:2]
    img = resize_image(torch.from_numpy(rgb).permute(2, 0, 1)[None], H, W)
    grid = full_grid(1, H, W)
    with torch.no_grad():
        logits, sigma, residual = net(img, grid)
        disp, mask = plane_maps(cfg, residual, grid, W)
        d, weights = compose_official(logits, sigma, disp, mask)
    d = d[0, 0].double().numpy()
    g = weights[0, cfg.n_vertical :].sum(0).double().numpy()
    if (h, w) != (H, W):
        d, g = cv2_bilinear(d, w, h), cv2_bilinear(g, w, h)
    return 0.54 * 0.58 * W / d, g


def images(d: Path) -> list[Path]:
    rng = np.random.default_rng(5)
    d.mkdir(parents=True, exist_ok=True)
    out = []
    for name, (h, w) in [("exact", (H, W)), ("wide", (90, 300))]:
        y, x = np.mgrid[0:h, 0:w]
        base = np.stack([x / w, y / h, 0.5 + 0.5 * np.sin(x / 7.0)], -1)
        img = np.clip(base + 0.1 * rng.standard_normal((h, w, 3)), 0, 1)
        p = d / f"{name}.png"
        Image.fromarray((img * 255).astype(np.uint8)).save(p)
        out.append(p)
    return out


def run(binary: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(binary), *args], capture_output=True, text=True, cwd=REPO)


def read_ply(path: Path) -> np.ndarray:
    """Minimal binary_little_endian PLY reader (vertex element only)."""
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii").splitlines()
    assert header[0] == "ply" and header[1] == "format binary_little_endian 1.0"
    n = int(next(line for line in header if line.startswith("element vertex")).split()[2])
    types = {"float": "<f4", "uchar": "u1"}
    props = [(line.split()[2], types[line.split()[1]]) for line in header if line.startswith("property")]
    arr = np.frombuffer(data[end:], dtype=np.dtype(props), count=n)
    assert len(data) - end == n * arr.dtype.itemsize
    return arr


def test_parity_with_torch(model, planedepth_bin: Path, tmp_path: Path) -> None:
    onnx_path, net, cfg = model
    ins = images(tmp_path / "in")
    out = tmp_path / "out"
    r = run(
        planedepth_bin,
        "infer",
        str(tmp_path / "in"),
        "--out",
        str(out),
        "--model",
        str(onnx_path),
        "--outputs",
        "depth-npy,ground",
        "--batch",
        "2",
        "--threads",
        "1",
    )
    assert r.returncode == 0, r.stderr
    assert "done 2, skipped 0" in r.stderr and "failed 0" in r.stderr
    for p in ins:
        depth_ref, ground_ref = reference(net, cfg, p)
        depth = np.load(out / f"{p.stem}_depth.npy")
        assert depth.dtype == np.float32 and depth.shape == depth_ref.shape
        rel = np.abs(depth - depth_ref) / depth_ref
        assert rel.max() < 1e-4, (p.name, rel.max())
        ground = np.asarray(Image.open(out / f"{p.stem}_ground.png"))
        expected = np.where(ground_ref > 0.5, 255, 0)
        assert 0 < (expected == 255).mean() < 1, "the test model must predict some ground and some not"
        np.testing.assert_array_equal(ground, expected)


def test_every_output_reread(model, planedepth_bin: Path, tmp_path: Path) -> None:
    onnx_path, _, _ = model
    src = images(tmp_path / "in")[1]
    out = tmp_path / "out"
    r = run(planedepth_bin, "infer", str(src), "--out", str(out), "--model", str(onnx_path), "--outputs", ALL)
    assert r.returncode == 0, r.stderr
    h, w = 90, 300
    depth = np.load(out / "wide_depth.npy")
    disp = np.load(out / "wide_disp.npy")
    assert depth.shape == disp.shape == (h, w) and disp.dtype == np.float32
    # disparity is in pixels of the input width: depth = 0.54 * fx / disp with fx = 0.58 * w
    np.testing.assert_allclose(depth, 0.54 * 0.58 * w / disp, rtol=1e-5)
    png = Image.open(out / "wide_depth.png")
    assert png.mode in ("I;16", "I") and png.size == (w, h)
    np.testing.assert_array_equal(np.asarray(png).astype(np.int64), np.clip(np.round(depth * 256), 1, 65535))
    legend = np.asarray(Image.open(out / "wide_color.png"))
    assert legend.shape == (h + 40, w, 3) and legend.dtype == np.uint8  # the map, then its legend
    color = legend[:h]
    from matplotlib import colormaps  # monodepth2's recipe

    vmax = np.percentile(disp, 95)
    x = (disp - disp.min()) / (vmax - disp.min())
    ref = (colormaps["magma"](x)[:, :, :3] * 255).astype(np.uint8)
    assert (np.abs(color.astype(int) - ref).max(-1) <= 3).mean() > 0.999
    ground = np.asarray(Image.open(out / "wide_ground.png"))
    assert ground.dtype == np.uint8 and set(np.unique(ground)) <= {0, 255}
    conf = Image.open(out / "wide_confidence.png")
    assert conf.mode == "L" and conf.size == (w, h + 40)
    conf = np.asarray(conf)[:h]
    assert 0 < conf.min() and conf.max() <= 255
    pts = read_ply(out / "wide.ply")
    assert len(pts) == h * w
    v, u = np.mgrid[0:h, 0:w]
    z = depth.ravel()
    np.testing.assert_allclose(pts["z"], z, rtol=1e-6)
    np.testing.assert_allclose(pts["x"], (u.ravel() - 0.5 * w) * z / (0.58 * w), rtol=1e-5, atol=1e-5)
    # square pixels with the KITTI default: fy = fx = 0.58 W (docs/infer.md)
    np.testing.assert_allclose(pts["y"], (v.ravel() - 0.5 * h) * z / (0.58 * w), rtol=1e-5, atol=1e-5)
    rgb = np.asarray(Image.open(src).convert("RGB")).reshape(-1, 3)
    np.testing.assert_array_equal(np.stack([pts["red"], pts["green"], pts["blue"]], -1), rgb)
    bev = Image.open(out / "wide_bev.png")
    assert bev.mode == "RGB" and bev.size == (400, 400)
    panel = Image.open(out / "wide_panel.png")  # 4 tiles of 300 px, 3 gaps of 4, captions 11, legend 40
    assert panel.mode == "RGB" and panel.size == (4 * w + 12, 11 + h + 40)
    # --intrinsics: depth scales with fx (the focal-length assumption of docs/infer.md)
    r = run(
        planedepth_bin,
        "infer",
        str(src),
        "--out",
        str(tmp_path / "k"),
        "--model",
        str(onnx_path),
        "--outputs",
        "depth-npy",
        "--intrinsics",
        f"{2 * 0.58 * w},{1.92 * h},{w / 2},{h / 2}",
    )
    assert r.returncode == 0, r.stderr
    np.testing.assert_allclose(np.load(tmp_path / "k" / "wide_depth.npy"), 2 * depth, rtol=1e-5)


def test_info_and_missing_metadata(model, planedepth_bin: Path, tmp_path: Path) -> None:
    onnx_path, _, _ = model
    r = run(planedepth_bin, "info", str(onnx_path))
    assert r.returncode == 0, r.stderr
    assert "plane set: 63 planes = 49 vertical" in r.stdout and "14 ground" in r.stdout
    assert "  width: 128" in r.stdout and "  step: 7" in r.stdout and "  config: tiny" in r.stdout
    # vertical plane 0 at residual 0 is d_max = 300 px: 0.54 * 0.58 * 128 / 300 m
    assert f"300.000 px  {0.54 * 0.58 * 128 / 300:8.3f} m" in r.stdout
    bare = onnx.load(str(onnx_path))
    del bare.metadata_props[:]
    bare_path = tmp_path / "bare.onnx"
    onnx.save(bare, str(bare_path))
    src = images(tmp_path / "in")[0]
    r = run(planedepth_bin, "infer", str(src), "--out", str(tmp_path / "o"), "--model", str(bare_path))
    assert r.returncode == 1
    assert f"{bare_path} has no PlaneDepth metadata" in r.stderr
    assert not (tmp_path / "o").exists()
    r = run(planedepth_bin, "info", str(bare_path))
    assert r.returncode == 1 and "has no PlaneDepth metadata" in r.stderr


def test_plain_post_process_matches_torch(model, planedepth_bin: Path, tmp_path: Path) -> None:
    """--post-process plain: mean of the prediction and the flipped-back prediction of the
    mirrored image with the mirrored grid (official evaluate_depth_HR.py --post_process)."""
    onnx_path, net, cfg = model
    src = images(tmp_path / "in")[0]
    out = tmp_path / "out"
    r = run(
        planedepth_bin,
        "infer",
        str(src),
        "--out",
        str(out),
        "--model",
        str(onnx_path),
        "--outputs",
        "disp-npy",
        "--post-process",
        "plain",
    )
    assert r.returncode == 0, r.stderr
    rgb = np.asarray(Image.open(src).convert("RGB"), dtype=np.float32) / 255.0
    img = torch.from_numpy(rgb).permute(2, 0, 1)[None]
    grid = full_grid(1, H, W)
    from planedepth_train.rectify import flip_grid

    def disp_of(x: torch.Tensor, g: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            logits, sigma, residual = net(x, g)
            d, m = plane_maps(cfg, residual, g, W)
            return compose_official(logits, sigma, d, m)[0][0, 0]

    plain = disp_of(img, grid)
    mirrored = torch.flip(disp_of(torch.flip(img, dims=[-1]), flip_grid(grid)), dims=[-1])
    expected = (0.5 * (plain + mirrored)).double().numpy()
    got = np.load(out / "exact_disp.npy")
    np.testing.assert_allclose(got, expected, rtol=1e-4)
    assert np.abs(plain.numpy() - expected).max() > 1e-3  # the flip branch really contributes
