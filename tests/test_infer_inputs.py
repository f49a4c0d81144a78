"""`planedepth infer` input handling: bad inputs of each class (message, exit code, no partial
output), --keep-going, skip-existing / --overwrite, --shard, directories, globs and list files."""

from __future__ import annotations

import os
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("model") / "tiny.onnx"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "planedepth_train.export",
            "--random-init",
            "tiny",
            "--out",
            str(out),
            "--width",
            "128",
            "--height",
            "64",
        ],
        capture_output=True,
        text=True,
        cwd=REPO,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    assert r.returncode == 0, r.stderr[-3000:]
    return out


def png(path: Path, w: int = 40, h: int = 24, seed: int = 0) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    Image.fromarray(rng.integers(0, 255, (h, w, 3), dtype=np.uint8)).save(path)
    return path


def infer(binary: Path, model: Path, *args: str, outputs: str = "depth-npy,ground") -> subprocess.CompletedProcess[str]:
    cmd = [str(binary), "infer", "--model", str(model), "--outputs", outputs, "--threads", "1", *args]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=REPO)


RECORD = ".planedepth-infer.json"  # what made the outputs (resume checks it)


def files(d: Path) -> list[str]:
    return sorted(str(p.relative_to(d)) for p in d.rglob("*") if p.is_file() and p.name != RECORD) if d.exists() else []


def bad_inputs(d: Path) -> dict[str, tuple[Path, str]]:
    """name -> (path, expected message fragment) for each bad-input class."""
    d.mkdir(parents=True, exist_ok=True)
    text = d / "text.png"
    text.write_text("this is not an image\n")
    good = png(d / "src.png", 64, 48)
    trunc = d / "trunc.png"
    trunc.write_bytes(good.read_bytes()[:200])
    empty = d / "empty.png"
    empty.write_bytes(b"")
    zero = d / "zero.png"  # a well-formed PNG whose header declares a 0x0 image
    hdr = good.read_bytes()
    ihdr = b"IHDR" + bytes(8) + hdr[24:29]
    zero.write_bytes(hdr[:12] + ihdr + struct.pack(">I", zlib.crc32(ihdr)) + hdr[33:])
    cases = {
        "not-an-image": (text, "is not a PNG or JPEG image"),
        "truncated": (trunc, "is not a valid image"),
        "zero-bytes": (empty, "is empty (0 bytes)"),
        "zero-size": (zero, "Invalid image dimensions"),
        "missing": (d / "missing.png", "cannot read the file: No such file or directory"),
    }
    if os.geteuid() == 0:  # root reads anything chmod forbids; /proc/self/mem fails to read
        cases["unreadable"] = (Path("/proc/self/mem"), "cannot read the file")
    else:
        locked = png(d / "locked.png")
        locked.chmod(0)
        cases["unreadable"] = (locked, "cannot read the file: Permission denied")
    good.unlink()
    return cases


def test_each_bad_input_fails_cleanly(model: Path, planedepth_bin: Path, tmp_path: Path) -> None:
    for name, (path, fragment) in bad_inputs(tmp_path / "bad").items():
        out = tmp_path / f"out-{name}"
        r = infer(planedepth_bin, model, str(path), "--out", str(out))
        assert r.returncode == 1, (name, r.stderr)
        assert f"error: {path}: " in r.stderr and fragment in r.stderr, (name, r.stderr)
        assert "panicked" not in r.stderr
        assert files(out) == [], (name, files(out))


def test_keep_going_processes_the_rest(model: Path, planedepth_bin: Path, tmp_path: Path) -> None:
    d = tmp_path / "in"
    cases = bad_inputs(d)
    png(d / "good.png")
    out = tmp_path / "out"
    r = infer(planedepth_bin, model, str(d), str(cases["missing"][0]), "--out", str(out), "--keep-going")
    assert r.returncode == 1
    n_bad = 5 if os.geteuid() == 0 else 6  # /proc/self/mem is outside the folder
    assert f"done 1, skipped 0, failed {n_bad}" in r.stderr, r.stderr
    assert f"error: {n_bad} of {n_bad + 1} inputs failed" in r.stderr
    assert f"failed: {d / 'trunc.png'}: is not a valid image" in r.stderr
    assert files(out) == ["good_depth.npy", "good_ground.png"]


def test_skip_existing_and_overwrite(model: Path, planedepth_bin: Path, tmp_path: Path) -> None:
    src = png(tmp_path / "a.png")
    out = tmp_path / "out"
    assert infer(planedepth_bin, model, str(src), "--out", str(out)).returncode == 0
    target = out / "a_depth.npy"
    os.utime(target, (1, 1))
    r = infer(planedepth_bin, model, str(src), "--out", str(out))
    assert r.returncode == 0 and "done 0, skipped 1" in r.stderr
    assert target.stat().st_mtime == 1
    (out / "a_ground.png").unlink()  # an interrupted run: one output missing -> redo the frame
    r = infer(planedepth_bin, model, str(src), "--out", str(out))
    assert "done 1, skipped 0" in r.stderr and (out / "a_ground.png").exists()
    r = infer(planedepth_bin, model, str(src), "--out", str(out), "--overwrite")
    assert "done 1, skipped 0" in r.stderr and target.stat().st_mtime > 1
    assert not any(p.name.startswith(".") and p.name != RECORD for p in out.iterdir())


def test_directories_globs_lists_and_shards(model: Path, planedepth_bin: Path, tmp_path: Path) -> None:
    d = tmp_path / "frames"
    names = ["a/0001.png", "a/0002.jpg", "b/c/0003.png", "0004.png", "0005.png"]
    for i, n in enumerate(names):
        p = d / n
        if n.endswith(".jpg"):
            p.parent.mkdir(parents=True, exist_ok=True)
            Image.fromarray(np.full((20, 30, 3), 90, np.uint8)).save(p)
        else:
            png(p, seed=i)
    (d / "notes.txt").write_text("ignored")
    out = tmp_path / "out"
    shards = []
    for k in range(2):
        r = infer(planedepth_bin, model, str(d), "--out", str(out / "shards"), "--shard", f"{k}/2")
        assert r.returncode == 0, r.stderr
        shards.append(files(out / "shards"))
    assert len(shards[0]) == 4 and len(shards[1]) == 10  # 2 of 5 frames, then all 5
    assert "b/c/0003_depth.npy" in shards[1] and "a/0002_ground.png" in shards[1]
    r = infer(planedepth_bin, model, str(d / "**" / "000[12].*"), "--out", str(out / "glob"))
    assert r.returncode == 0, r.stderr
    assert files(out / "glob") == ["a/0001_depth.npy", "a/0001_ground.png", "a/0002_depth.npy", "a/0002_ground.png"]
    lst = tmp_path / "list.txt"
    lst.write_text(f"# frames\n{d / '0004.png'}\n\n{d / 'b/c/0003.png'}\n")
    r = infer(planedepth_bin, model, "--input-list", str(lst), "--out", str(out / "list"))
    assert r.returncode == 0, r.stderr
    assert files(out / "list") == ["0003_depth.npy", "0003_ground.png", "0004_depth.npy", "0004_ground.png"]
    r = infer(planedepth_bin, model, str(d), "--out", str(out / "x"), "--shard", "2/2")
    assert r.returncode == 2 and "0 <= K < N" in r.stderr
    png(d / "b" / "0001.png")
    r = infer(planedepth_bin, model, str(d / "a" / "0001.png"), str(d / "b" / "0001.png"), "--out", str(out / "y"))
    assert r.returncode == 1 and "would write the same outputs" in r.stderr


def test_runtime_and_flag_errors(model: Path, planedepth_bin: Path, tmp_path: Path) -> None:
    src = png(tmp_path / "a.png")
    r = infer(planedepth_bin, model, str(src), "--out", str(tmp_path / "o"), "--ort-lib", str(tmp_path / "nope.so"))
    assert r.returncode == 1 and "nope.so (from --ort-lib) does not exist" in r.stderr
    r = infer(planedepth_bin, model, str(src), "--out", str(tmp_path / "o"), "--ort-lib", str(src))
    assert r.returncode == 1 and "cannot load ONNX Runtime from" in r.stderr and "panicked" not in r.stderr
    r = infer(planedepth_bin, model, str(src), "--out", str(tmp_path / "o"), outputs="depth,ply")
    assert r.returncode == 2 and "invalid value 'depth' for '--outputs" in r.stderr
    r = infer(planedepth_bin, tmp_path / "none.onnx", str(src), "--out", str(tmp_path / "o"))
    assert r.returncode == 1 and "none.onnx: No such file or directory" in r.stderr
    assert files(tmp_path / "o") == []
