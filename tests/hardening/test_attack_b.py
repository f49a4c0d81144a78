"""Issue 29, data safety of the CLI: no user file is overwritten and nothing is written outside
what was asked (infer's outputs, `--timings`; eval's `--save-pred`, `--json`, `--per-image`,
`--summary-md`), the resume record describes every output it covers and survives a failed run,
stale temporaries of a live writer are kept whatever its pid, and the other defects of the
issue (calibration keys, `S_rect_02`, absurd metadata, `n_side`, GT-cache shapes, KITTI-style
input lists, `--out /`, empty `--out`, unwritable `--timings`, half-written frames)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

try:  # main imports the harness as a package; this branch registers it by name
    from tests.hardening.harness import RECORD, REPO, assert_clean_failure, leftovers, outputs, png
except ImportError:
    from planedepth_hardening import RECORD, REPO, assert_clean_failure, leftovers, outputs, png

CALIB = "S_rect_02: 40 24\nP_rect_02: 40 0 20 0 0 40 12 0 0 0 1 0\n"


def infer(run, model: Path, out: Path, *args: str | Path, outs: str = "depth-npy", **kw):
    return run("infer", "--model", model, "--outputs", outs, "--threads", "1", "-q", "--out", out, *args, **kw)


def record(out: Path) -> dict:
    return json.loads((out / RECORD).read_text())


# ---- infer: no user file overwritten, nothing written outside --out -------------------------


def test_a_users_file_with_an_outputs_name_is_not_replaced(run, model: Path, tmp_path: Path) -> None:
    src = png(tmp_path / "scene.png")
    out = tmp_path / "out"
    out.mkdir()
    mine = out / "scene_depth.npy"
    mine.write_bytes(b"my own file")
    r = infer(run, model, out, src)
    assert_clean_failure(r, str(mine), "--overwrite", "not made by planedepth")
    assert mine.read_bytes() == b"my own file"
    r = infer(run, model, out, src, "--overwrite")
    assert r.code == 0, r.stderr
    assert mine.read_bytes() != b"my own file"


def test_an_output_that_is_an_input_is_refused_even_with_overwrite(run, model: Path, tmp_path: Path) -> None:
    d = tmp_path / "frames"
    x = png(d / "x.png")
    other = png(d / "x_depth.png", seed=2)  # an input with the name of x's depth picture
    before = other.read_bytes()
    for extra in ([], ["--overwrite"]):
        r = infer(run, model, d, x, other, *extra, outs="depth-png")
        assert_clean_failure(r, str(other), "is an input of this run", str(x))
        assert other.read_bytes() == before


def test_a_symlinked_subfolder_cannot_take_outputs_outside_out(run, model: Path, tmp_path: Path) -> None:
    src = tmp_path / "in"
    png(src / "sub" / "a.png")
    outside = tmp_path / "outside"
    outside.mkdir()
    victim = outside / "a_depth.npy"
    victim.write_bytes(b"keep")
    out = tmp_path / "out"
    out.mkdir()
    (out / "sub").symlink_to(outside)
    for extra in ([], ["--overwrite"]):
        r = infer(run, model, out, src, *extra)
        assert_clean_failure(r, "outside --out", str(out), "a.png")
        assert victim.read_bytes() == b"keep"
    assert sorted(p.name for p in outside.iterdir()) == ["a_depth.npy"]


def test_timings_may_not_be_an_input_and_is_checked_before_the_work(run, model: Path, tmp_path: Path) -> None:
    src = png(tmp_path / "a.png")
    before = src.read_bytes()
    r = infer(run, model, tmp_path / "o1", src, "--timings", src)
    assert_clean_failure(r, "--timings", str(src), "input")
    assert src.read_bytes() == before and outputs(tmp_path / "o1") == []
    # A copy of the model: on code without the check the bundled model would be replaced.
    copy = tmp_path / "model.onnx"
    copy.write_bytes(model.read_bytes())
    r = infer(run, copy, tmp_path / "o2", src, "--timings", copy)
    assert_clean_failure(r, "--timings", "input")
    assert copy.read_bytes() == model.read_bytes()
    # A --timings that cannot be written (its folder is a file; works as root too) is found
    # before any frame is processed.
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    t0 = time.time()
    r = infer(run, model, tmp_path / "o3", src, "--timings", blocker / "t.json")
    assert_clean_failure(r, "--timings", str(blocker))
    assert not (tmp_path / "o3").exists(), "refused before any output"
    assert time.time() - t0 < 30
    r = infer(run, model, tmp_path / "o4", src, "--timings", "-")
    assert_clean_failure(r, "--timings", code=2)


# ---- infer: the resume record -----------------------------------------------------------------


def test_record_lists_every_output_per_file(run, model: Path, tmp_path: Path) -> None:
    d = tmp_path / "f"
    png(d / "a.png")
    png(d / "b.png", seed=1)
    out = tmp_path / "out"
    r = infer(run, model, out, d, outs="depth-npy,color")
    assert r.code == 0, r.stderr
    rec = record(out)
    assert rec["format"] == 2
    assert sorted(rec["files"]) == ["a_color.png", "a_depth.npy", "b_color.png", "b_depth.npy"]
    ids = {rec["files"]["a_depth.npy"], rec["files"]["a_color.png"]}
    assert len(ids) == 2, "pictures and arrays have their own settings sets"
    assert all(i in rec["sets"] for i in ids)


def test_another_models_outputs_are_not_skipped_as_this_models(run, model: Path, edited_model, tmp_path: Path) -> None:
    d = tmp_path / "f"
    png(d / "a.png")
    png(d / "b.png", seed=1)
    out = tmp_path / "out"
    assert infer(run, model, out, d / "a.png").code == 0
    other = edited_model("other", source="another checkpoint")
    # b is new; a's outputs were made by the other model: not skipped as this one's.
    r = infer(run, other, out, d)
    assert_clean_failure(r, "made with other settings", "model", "--overwrite")
    r = infer(run, other, out, d / "b.png")
    assert r.code == 0, r.stderr
    rec = record(out)
    assert rec["files"]["a_depth.npy"] != rec["files"]["b_depth.npy"]
    r = infer(run, model, out, d / "a.png")
    assert r.code == 0 and "skipped 1" in r.stderr, r.stderr


def test_bare_no_legend_pictures_are_redone_not_kept_when_legends_are_asked(run, model: Path, tmp_path: Path) -> None:
    a, b = png(tmp_path / "a.png"), png(tmp_path / "b.png", seed=1)
    out = tmp_path / "out"
    assert infer(run, model, out, a, "--no-legend", outs="color").code == 0
    bare = (out / "a_color.png").read_bytes()
    # A run without pictures in between (one record per folder used to lose the picture flags).
    assert infer(run, model, out, b, outs="depth-npy").code == 0
    r = infer(run, model, out, a, outs="color")
    assert_clean_failure(r, "--no-legend: true -> false", "--overwrite")
    assert (out / "a_color.png").read_bytes() == bare
    # Depth arrays do not depend on the legend: they are still this run's.
    assert infer(run, model, out, a, "--no-legend", outs="depth-npy").code == 0
    r = infer(run, model, out, a, outs="depth-npy")
    assert r.code == 0 and "skipped 1" in r.stderr, r.stderr


def test_a_failed_run_keeps_the_record_of_what_is_there(run, model: Path, tmp_path: Path) -> None:
    d = tmp_path / "f"
    png(d / "a.png")
    out = tmp_path / "out"
    assert infer(run, model, out, d).code == 0
    (d / "b.png").write_bytes(b"not a png")
    r = infer(run, model, out, d)
    assert r.code == 1
    assert "a_depth.npy" in record(out)["files"]
    (d / "b.png").unlink()
    r = infer(run, model, out, d)
    assert r.code == 0 and "skipped 1" in r.stderr, r.stderr


@pytest.mark.parametrize("kind", ["fifo", "zero", "dir", "garbage", "format1", "huge"])
def test_a_hostile_record_is_refused_naming_it(run, model: Path, tmp_path: Path, kind: str) -> None:
    src = png(tmp_path / "a.png")
    out = tmp_path / "out"
    assert infer(run, model, out, src).code == 0
    rec = out / RECORD
    rec.unlink()
    if kind == "fifo":
        os.mkfifo(rec)
    elif kind == "zero":
        rec.symlink_to("/dev/zero")
    elif kind == "dir":
        rec.mkdir()
    elif kind == "garbage":
        rec.write_bytes(b"\x00{{not json")
    elif kind == "format1":
        rec.write_text('{"format": 1, "model_fnv1a64": "0"}')
    else:
        with open(rec, "wb") as f:
            f.truncate(65 << 20)
    r = infer(run, model, out, src, timeout=30)
    assert_clean_failure(r, str(rec))


# ---- infer: other defects -------------------------------------------------------------------


def test_a_repeated_calibration_key_is_refused(run, model: Path, tmp_path: Path) -> None:
    src = png(tmp_path / "a.png")
    calib = tmp_path / "calib.txt"
    calib.write_text(CALIB + "P_rect_02: 80 0 20 0 0 80 12 0 0 0 1 0\n")
    r = infer(run, model, tmp_path / "out", src, "--calib", calib)
    assert_clean_failure(r, str(calib), "P_rect_02", "twice")


def test_a_one_pixel_s_rect_is_refused(run, model: Path, tmp_path: Path) -> None:
    src = png(tmp_path / "a.png")
    calib = tmp_path / "calib.txt"
    calib.write_text(CALIB.replace("S_rect_02: 40 24", "S_rect_02: 1 1"))
    r = infer(run, model, tmp_path / "out", src, "--calib", calib)
    assert_clean_failure(r, str(calib), "S_rect_02")
    assert outputs(tmp_path / "out") == []


@pytest.mark.parametrize("key,value", [("baseline_m", "1e30"), ("fx_norm", "1e12"), ("d_max", "1e20"), ("n_side", "5")])
def test_absurd_metadata_is_refused(run, edited_model, tmp_path: Path, key: str, value: str) -> None:
    import onnx

    m = edited_model(f"bad_{key}")
    model = onnx.load(str(m))
    if not any(p.key == f"planedepth.{key}" for p in model.metadata_props):
        model.metadata_props.add(key=f"planedepth.{key}", value=value)
    for p in model.metadata_props:
        if p.key == f"planedepth.{key}":
            p.value = value
    onnx.save(model, str(m))
    src = png(tmp_path / "a.png")
    r = infer(run, m, tmp_path / "out", src)
    assert_clean_failure(r, str(m.name), key)
    assert not (tmp_path / "out").exists()


def test_kitti_split_lines_in_an_input_list_are_explained(run, model: Path, tmp_path: Path) -> None:
    lst = tmp_path / "list.txt"
    # a line in the KITTI split layout (`folder frame side`), made up for the test
    lst.write_text("2099_01_01/2099_01_01_drive_0001_sync 0000000007 l\n")
    r = infer(run, model, tmp_path / "out", "--input-list", lst)
    assert_clean_failure(r, str(lst), "line 1", "KITTI split line", "one image path per line")


def test_out_root_does_not_walk_the_file_system(run, model: Path, tmp_path: Path) -> None:
    # The old clean-up walked all of --out (here: the whole file system) before the inputs were
    # read, deleting every dead-looking temporary on the way; only the folders written into
    # are cleaned now.
    far = tmp_path / "deep" / "down"
    far.mkdir(parents=True)
    marker = far / ".pdtmp.4000000000.0"
    marker.write_bytes(b"not in a folder this run writes")
    t0 = time.time()
    r = infer(run, model, "/", tmp_path / "missing.png", timeout=20)
    assert r.code == 1 and "missing.png" in r.stderr, r.stderr
    assert marker.exists(), "--out / was walked"
    assert time.time() - t0 < 15
    assert not Path("/", RECORD).exists()


def test_no_empty_out_folder_is_left(run, model: Path, tmp_path: Path) -> None:
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"nope")
    out = tmp_path / "new" / "out"
    r = infer(run, model, out, bad)
    assert r.code == 1
    assert not out.exists() and not (tmp_path / "new").exists()


def test_a_write_failure_part_way_leaves_none_of_the_frame(run, model: Path, tmp_path: Path) -> None:
    src = png(tmp_path / "a.png", w=96, h=64)
    out = tmp_path / "out"
    # depth-npy (~25 KB) fits, the PLY after it (points as text) does not.
    r = infer(run, model, out, src, outs="depth-npy,ply", file_kib=40)
    assert r.code == 1, r.stderr
    assert outputs(out) == [] and leftovers(out) == []


# ---- stale temporaries ------------------------------------------------------------------------


def test_a_live_writers_temporary_is_kept_whatever_its_pid(run, model: Path, tmp_path: Path) -> None:
    """A writer in another PID namespace has a pid this one cannot see: its lock protects it."""
    src = png(tmp_path / "a.png")
    out = tmp_path / "out"
    out.mkdir()
    live = out / ".pdtmp.4000000000.0"  # no such pid here
    dead = out / ".pdtmp.4000000000.1"
    for p in (live, dead):
        p.write_bytes(b"partial")
        os.utime(p, (time.time() - 3600, time.time() - 3600))
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import fcntl,sys,time; f=open(sys.argv[1],'rb+'); "
            "fcntl.flock(f, fcntl.LOCK_EX); print('locked', flush=True); time.sleep(60)",
            str(live),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "locked"
        r = infer(run, model, out, src)
        assert r.code == 0, r.stderr
        assert live.exists(), "a locked temporary is a live writer's"
        assert not dead.exists(), "an unlocked, old temporary is removed"
    finally:
        holder.kill()
        holder.wait()


# ---- eval ---------------------------------------------------------------------------------


def arrays(d: Path, n: int = 3, scale: float = 1.0, h: int = 24, w: int = 40) -> Path:
    d.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(5)
    for i in range(n):
        np.save(d / f"{i:06d}.npy", (rng.uniform(5, 50, (h, w)) * scale).astype(np.float32))
    return d


def ev(run, gt: Path, pred: Path, *args):
    return run("eval", "--gt", gt, "--pred", pred, "--crop", "none", *args)


@pytest.mark.parametrize("flag", ["--json", "--per-image", "--summary-md"])
def test_eval_outputs_may_not_replace_the_baseline(run, tmp_path: Path, flag: str) -> None:
    gt, pred = arrays(tmp_path / "gt"), arrays(tmp_path / "pred", scale=1.1)
    base = tmp_path / "base.json"
    assert ev(run, gt, pred, "--json", base).code == 0
    before = base.read_bytes()
    r = ev(run, gt, pred, "--baseline-metrics", base, flag, base)
    assert_clean_failure(r, flag, "--baseline-metrics", str(base), code=2)
    assert base.read_bytes() == before


@pytest.mark.parametrize(
    "a,b", [("--json", "--per-image"), ("--json", "--summary-md"), ("--per-image", "--summary-md")]
)
def test_eval_outputs_must_be_distinct(run, tmp_path: Path, a: str, b: str) -> None:
    gt, pred = arrays(tmp_path / "gt"), arrays(tmp_path / "pred", scale=1.1)
    same = tmp_path / "same.txt"
    r = ev(run, gt, pred, a, same, b, same)
    assert_clean_failure(r, a, b, str(same), code=2)
    assert not same.exists()


@pytest.mark.parametrize("flag", ["--per-image", "--summary-md"])
def test_dash_is_stdout_only_for_json(run, tmp_path: Path, flag: str) -> None:
    gt, pred = arrays(tmp_path / "gt"), arrays(tmp_path / "pred", scale=1.1)
    r = ev(run, gt, pred, flag, "-")
    assert_clean_failure(r, flag, code=2)
    assert not (REPO / "-").exists()
    r = ev(run, gt, pred, "--json", "-")
    assert r.code == 0 and json.loads(r.stdout)["n_images"] == 3


def test_eval_exit_1_leaves_no_json_csv_or_markdown(run, tmp_path: Path) -> None:
    gt, pred = arrays(tmp_path / "gt"), arrays(tmp_path / "pred", scale=1.1)
    (pred / "000001.npy").write_bytes(b"broken")
    js, csv, md = tmp_path / "m.json", tmp_path / "p.csv", tmp_path / "s.md"
    r = ev(run, gt, pred, "--keep-going", "--json", js, "--per-image", csv, "--summary-md", md)
    assert r.code == 1, r.stderr
    assert not js.exists() and not csv.exists() and not md.exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


@pytest.fixture(scope="module")
def world(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A synthetic KITTI-layout drive (4 frames) with velodyne scans and ground masks."""
    w = tmp_path_factory.mktemp("world") / "w"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "planedepth_train.synth",
            "--out",
            str(w),
            "--drives",
            "2",
            "--test-drives",
            "1",
            "--frames",
            "4",
            "--seed",
            "29",
            "--width",
            "320",
            "--height",
            "96",
            "--lidar",
            "test",
            "--workers",
            "1",
        ],
        capture_output=True,
        text=True,
        cwd=REPO,
    )
    if r.returncode != 0:
        pytest.skip(f"synthetic world not made: {r.stderr[-500:]}")
    return w


def model_eval(run, model: Path, world: Path, *args):
    return run(
        "eval",
        "--model",
        model,
        "--kitti-root",
        world,
        "--split",
        world / "splits" / "test_files.txt",
        "--threads",
        "1",
        *args,
    )


def test_save_pred_into_the_gt_folders_is_refused(run, model: Path, world: Path, tmp_path: Path) -> None:
    gt = tmp_path / "gt"
    r = run("export-gt", "--kitti-root", world, "--split", world / "splits" / "test_files.txt", "--out", gt)
    assert r.code == 0, r.stderr
    before = {p.name: p.read_bytes() for p in gt.iterdir()}
    r = model_eval(run, model, world, "--gt", gt, "--save-pred", gt)
    assert_clean_failure(r, "--save-pred", "--gt", str(gt), code=2)
    assert {p.name: p.read_bytes() for p in gt.iterdir()} == before
    r = model_eval(run, model, world, "--gt-ground", world, "--save-pred", world / "sub")
    assert_clean_failure(r, "--save-pred", "--gt-ground", code=2)


def test_save_pred_does_not_replace_files_silently(run, model: Path, world: Path, tmp_path: Path) -> None:
    save = tmp_path / "save"
    save.mkdir()
    mine = save / "000000.npy"
    np.save(mine, np.zeros((2, 2), np.float32))
    before = mine.read_bytes()
    r = model_eval(run, model, world, "--save-pred", save)
    assert_clean_failure(r, "--save-pred", str(mine), "--overwrite")
    assert mine.read_bytes() == before
    r = model_eval(run, model, world, "--save-pred", save, "--overwrite")
    assert r.code == 0, r.stderr
    assert mine.read_bytes() != before


def test_a_gt_cache_entry_of_the_wrong_shape_is_an_error(run, model: Path, world: Path, tmp_path: Path) -> None:
    cache = tmp_path / "cache"
    r = model_eval(run, model, world, "--gt-cache", cache, "--json", tmp_path / "a.json")
    assert r.code == 0, r.stderr
    (entry_dir,) = list(cache.iterdir())
    np.save(entry_dir / "000001.npy", np.full((7, 9), 10.0, np.float32))
    r = model_eval(run, model, world, "--gt-cache", cache, "--json", tmp_path / "b.json")
    assert_clean_failure(r, "--gt-cache", "000001", "7")
    assert not (tmp_path / "b.json").exists()
