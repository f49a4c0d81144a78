"""`planedepth eval --model`: the one-command numbers equal the three-step path
infer -> export-gt -> eval exactly, on a synthetic KITTI-layout world, for velodyne and improved
GT, depth and disparity predictions, with and without flip post-processing; the GT cache is
reused; --save-pred writes infer's arrays; bad inputs fail with one clear line and no output;
`compare` separates a 1.1x depth scaling from noise."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
MODEL = REPO / "models" / "planedepth-tiny-synth.onnx"


def run(cmd: list, cwd: Path | None = None, code: int = 0) -> subprocess.CompletedProcess:
    r = subprocess.run([str(c) for c in cmd], cwd=cwd, capture_output=True, text=True)
    assert r.returncode == code, f"{' '.join(map(str, cmd))} -> {r.returncode}\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    return r


@pytest.fixture(scope="module")
def world(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One test drive of 8 frames (6 split lines) at 640x192 with velodyne scans, dense GT and ground masks."""
    w = tmp_path_factory.mktemp("world") / "w"
    run(
        [
            sys.executable,
            "-m",
            "planedepth_train.synth",
            "--out",
            w,
            "--drives",
            "2",
            "--test-drives",
            "1",
            "--frames",
            "8",
            "--seed",
            "777",
            "--width",
            "640",
            "--height",
            "192",
            "--lidar",
            "test",
            "--workers",
            "1",
        ]
    )
    return w


def split_of(world: Path) -> tuple[Path, list[list[str]]]:
    split = world / "splits" / "test_files.txt"
    return split, [ln.split() for ln in split.read_text().splitlines() if ln.strip()]


def three_step(
    bin_: Path, world: Path, work: Path, source: str, kind: str, post: str, batch: int = 4
) -> tuple[dict, str]:
    """infer -> export-gt -> link NNNNNN names -> eval, the way bench/learn does it."""
    split, lines = split_of(world)
    rel = [Path(f) / "image_02" / "data" / f"{int(fr):010d}.png" for f, fr, _ in lines]
    (work / "inputs.txt").write_text("\n".join(map(str, rel)) + "\n")
    pred = work / "infer"
    run(
        [
            bin_,
            "infer",
            "--input-list",
            work / "inputs.txt",
            "--out",
            pred,
            "--model",
            MODEL,
            "--outputs",
            "depth-npy,disp-npy,ground",
            "--threads",
            "2",
            "--post-process",
            post,
            "--batch",
            batch,
        ],
        cwd=world,
    )
    gt = work / "gt"
    run([bin_, "export-gt", "--kitti-root", world, "--split", split, "--out", gt, "--source", source])
    arrays, masks, truth = work / "p", work / "g", work / "t"
    for d in (arrays, masks, truth):
        d.mkdir()
    suffix = "_depth.npy" if kind == "depth" else "_disp.npy"
    for i, (r, (folder, fr, _)) in enumerate(zip(rel, lines)):
        (arrays / f"{i:06d}.npy").symlink_to(pred / r.parent / f"{r.stem}{suffix}")
        (masks / f"{i:06d}.png").symlink_to(pred / r.parent / f"{r.stem}_ground.png")
        (truth / f"{i:06d}.png").symlink_to(world / folder / "ground_mask" / "image_02" / f"{int(fr):010d}.png")
    js, csv = work / "three.json", work / "three.csv"
    run(
        [
            bin_,
            "eval",
            "--gt",
            gt,
            "--pred",
            arrays,
            "--pred-kind",
            kind,
            "--pred-ground",
            masks,
            "--gt-ground",
            truth,
            "--json",
            js,
            "--per-image",
            csv,
        ]
    )
    return json.loads(js.read_text()), csv.read_text()


def one_command(bin_: Path, world: Path, work: Path, *extra) -> tuple[dict, str, subprocess.CompletedProcess]:
    split, _ = split_of(world)
    js, csv = work / "one.json", work / "one.csv"
    r = run(
        [
            bin_,
            "eval",
            "--model",
            MODEL,
            "--kitti-root",
            world,
            "--split",
            split,
            "--gt-ground",
            world,
            "--threads",
            "2",
            "--json",
            js,
            "--per-image",
            csv,
            *extra,
        ]
    )
    return json.loads(js.read_text()), csv.read_text(), r


@pytest.mark.parametrize(
    "source,kind,post",
    [("velodyne", "disparity", "none"), ("improved", "depth", "none"), ("improved", "disparity", "plain")],
)
def test_one_command_equals_three_steps(
    planedepth_bin: Path, world: Path, tmp_path: Path, source: str, kind: str, post: str
) -> None:
    # The same --batch on both sides: ONNX Runtime's results depend on the batch size in the
    # last bits (tested below).
    three, three_csv = three_step(planedepth_bin, world, tmp_path, source, kind, post, batch=3)
    one, one_csv, _ = one_command(
        planedepth_bin,
        world,
        tmp_path,
        "--gt-source",
        source,
        "--pred-kind",
        kind,
        "--post-process",
        post,
        "--batch",
        "3",
    )
    assert one == three  # every metric, bit for bit
    assert one_csv == three_csv
    assert (
        one["n_images"] == len(split_of(world)[1]) >= 3
        and 0.05 < one["abs_rel"] < 1.0
        and 0.0 < one["ground_iou"] <= 1.0
    )
    # --gt with the exported files gives the same numbers again.
    again, _, _ = one_command(
        planedepth_bin,
        world,
        tmp_path,
        "--gt",
        tmp_path / "gt",
        "--pred-kind",
        kind,
        "--post-process",
        post,
        "--batch",
        "3",
    )
    assert again == three
    # Another batch size moves the network's outputs in the last bits only.
    other, _, _ = one_command(
        planedepth_bin,
        world,
        tmp_path,
        "--gt",
        tmp_path / "gt",
        "--pred-kind",
        kind,
        "--post-process",
        post,
        "--batch",
        "4",
    )
    assert all(abs(other[k] - three[k]) <= 1e-6 * abs(three[k]) for k in three), (other, three)


def test_gt_cache_is_exported_once_and_reused(planedepth_bin: Path, world: Path, tmp_path: Path) -> None:
    cache = tmp_path / "cache"
    first, _, r1 = one_command(planedepth_bin, world, tmp_path, "--gt-cache", cache)
    dirs = list(cache.iterdir())
    assert len(dirs) == 1 and dirs[0].name.startswith("test_files-velodyne-"), dirs
    n = len(split_of(world)[1])
    assert sorted(p.name for p in dirs[0].iterdir()) == [f"{i:06d}.npy" for i in range(n)]
    assert "from the cache" not in r1.stderr
    second, _, r2 = one_command(planedepth_bin, world, tmp_path, "--gt-cache", cache)
    assert "from the cache" in r2.stderr and second == first
    memory, _, _ = one_command(planedepth_bin, world, tmp_path)
    assert memory == first
    run(
        [
            planedepth_bin,
            "eval",
            "--model",
            MODEL,
            "--kitti-root",
            world,
            "--split",
            split_of(world)[0],
            "--gt-cache",
            cache,
            "--gt-source",
            "improved",
            "--json",
            tmp_path / "imp.json",
        ]
    )
    assert len(list(cache.iterdir())) == 2


def test_save_pred_writes_the_arrays_infer_writes(planedepth_bin: Path, world: Path, tmp_path: Path) -> None:
    three_step(planedepth_bin, world, tmp_path, "velodyne", "disparity", "none")
    saved = tmp_path / "saved"
    one_command(planedepth_bin, world, tmp_path, "--save-pred", saved)
    names = sorted(p.name for p in saved.iterdir())
    n = len(split_of(world)[1])
    assert names == sorted([f"{i:06d}.npy" for i in range(n)] + [f"{i:06d}_ground.png" for i in range(n)])
    for i in range(n):
        assert np.array_equal(np.load(saved / f"{i:06d}.npy"), np.load(tmp_path / "p" / f"{i:06d}.npy"))
        assert (saved / f"{i:06d}_ground.png").read_bytes() == (tmp_path / "g" / f"{i:06d}.png").read_bytes()


def test_bad_inputs_fail_in_one_line_without_output(planedepth_bin: Path, world: Path, tmp_path: Path) -> None:
    split, lines = split_of(world)
    js, md = tmp_path / "m.json", tmp_path / "m.md"
    base = [planedepth_bin, "eval", "--model", MODEL, "--kitti-root", world, "--json", js, "--summary-md", md]
    # A split line whose frame is missing.
    bad_split = tmp_path / "bad_split.txt"
    bad_split.write_text(split.read_text() + f"{lines[0][0]} 99 l\n")
    errs = []
    r = run([*base, "--split", bad_split], code=1)
    errs.append(r)
    assert f"line {len(lines) + 1} " in r.stderr and "0000000099.png" in r.stderr and "frame not found" in r.stderr
    # A model whose metadata lacks the plane set.
    onnx = pytest.importorskip("onnx")
    m = onnx.load(str(MODEL))
    keep = [p for p in m.metadata_props if p.key not in ("planedepth.n_vertical", "planedepth.d_min")]
    del m.metadata_props[:]
    m.metadata_props.extend(keep)
    stripped = tmp_path / "stripped.onnx"
    onnx.save(m, str(stripped))
    r = run(
        [planedepth_bin, "eval", "--model", stripped, "--kitti-root", world, "--split", split, "--json", js], code=1
    )
    errs.append(r)
    assert "stripped.onnx" in r.stderr and "n_vertical" in r.stderr
    # A baseline from another split, and one with an unknown key.
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"abs_rel": 0.2, "a1": 0.5, "n_images": 697}))
    r = run([*base, "--split", split, "--baseline-metrics", other], code=1)
    errs.append(r)
    assert "another evaluation set" in r.stderr and "n_images 697" in r.stderr and str(other) in r.stderr
    other.write_text(json.dumps({"abs_rel": 0.2, "accuracy": 0.5, "n_images": len(lines)}))
    r = run([*base, "--split", split, "--baseline-metrics", other], code=1)
    errs.append(r)
    assert "unknown key `accuracy`" in r.stderr
    # An unknown metric in --max-regress is a usage error.
    other.write_text(json.dumps({"abs_rel": 0.2, "n_images": len(lines)}))
    r = run([*base, "--split", split, "--baseline-metrics", other, "--max-regress", "abs_rel=0.1,iou=0.1"], code=2)
    errs.append(r)
    assert "unknown metric `iou`" in r.stderr
    assert len(errs) == 5
    for r_ in errs:
        assert len(r_.stderr.strip().splitlines()) == 1 and r_.stderr.startswith("error: "), r_.stderr
    assert not js.exists() and not md.exists()
    assert not list(tmp_path.glob(".m.*"))


def test_compare_separates_a_depth_scaling_from_noise(planedepth_bin: Path, world: Path, tmp_path: Path) -> None:
    """A model vs the same model with depth x2: the paired bootstrap interval of the change of
    abs_rel excludes 0; two identical runs give [0, 0] for abs_rel and a1. (x2, not a small
    factor: a small scaling brings a model that sees some frames too near closer on those, so
    whether it is worse everywhere would depend on the bundled model's bias.)"""
    split, _ = split_of(world)
    saved = tmp_path / "saved"
    a_js, a_csv = tmp_path / "a.json", tmp_path / "a.csv"
    run(
        [
            planedepth_bin,
            "eval",
            "--model",
            MODEL,
            "--kitti-root",
            world,
            "--split",
            split,
            "--pred-kind",
            "depth",
            "--save-pred",
            saved,
            "--json",
            a_js,
            "--per-image",
            a_csv,
        ]
    )
    gt = tmp_path / "gt"
    run([planedepth_bin, "export-gt", "--kitti-root", world, "--split", split, "--out", gt])
    scaled = tmp_path / "scaled"
    scaled.mkdir()
    for p in saved.glob("*.npy"):
        np.save(scaled / p.name, np.load(p) * np.float32(2.0))
    b_js, b_csv = tmp_path / "b.json", tmp_path / "b.csv"
    run([planedepth_bin, "eval", "--gt", gt, "--pred", scaled, "--json", b_js, "--per-image", b_csv])
    md = tmp_path / "cmp.md"
    r = run([planedepth_bin, "compare", a_js, b_js, "--per-image", a_csv, b_csv, "--summary-md", md])
    rows = {ln.split()[1]: ln for ln in r.stdout.splitlines() if ln.startswith("  b ")}
    assert set(rows) == {"abs_rel", "a1"}, r.stdout
    a, b = json.loads(a_js.read_text()), json.loads(b_js.read_text())
    for m, row in rows.items():
        lo, hi = (float(x) for x in row[row.index("[") + 1 : row.index("]")].split(","))
        assert lo <= b[m] - a[m] + 1e-5 and b[m] - a[m] - 1e-5 <= hi, row
        assert f"{b[m] - a[m]:+.5f}" in row
    # Abs Rel gets worse on every image: outside noise. (A1 moves both ways here, because the
    # model's depth ratios straddle 1.25 on both sides; its interval is whatever the data say.)
    lo, hi = (float(x) for x in rows["abs_rel"][rows["abs_rel"].index("[") + 1 : rows["abs_rel"].index("]")].split(","))
    assert 0 < lo < hi, rows["abs_rel"]
    assert "worse, outside noise" in rows["abs_rel"]
    assert "| b | abs_rel |" in md.read_text()
    r = run([planedepth_bin, "compare", a_js, a_js, "--per-image", a_csv, a_csv])
    same = [ln for ln in r.stdout.splitlines() if "within noise" in ln]
    assert len(same) == 2 and all("[+0.00000, +0.00000]" in ln for ln in same), r.stdout
