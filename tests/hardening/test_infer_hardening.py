"""`planedepth infer` and `info` on hostile inputs: each refused cleanly, nothing hangs,
nothing is left behind, and `--keep-going` still processes the good frames."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from tests.hardening.harness import RECORD, assert_clean_failure, jpeg, leftovers, outputs, png


def infer(run, model: Path, out: Path, *args: str | Path, **kw):
    return run("infer", "--model", model, "--outputs", "depth-npy", "--threads", "1", "--out", out, *args, **kw)


def test_non_regular_files_are_refused_without_hanging(run, model: Path, tmp_path: Path) -> None:
    fifo = tmp_path / "x.png"
    os.mkfifo(fifo)
    zero = tmp_path / "zero.png"
    zero.symlink_to("/dev/zero")
    for path, kind in [(fifo, "FIFO"), (zero, "character device")]:
        out = tmp_path / f"out-{path.stem}"
        r = infer(run, model, out, path, timeout=30)
        assert_clean_failure(r, str(path), kind)
        assert outputs(out) == []
        assert not (out / RECORD).exists()  # a run that wrote nothing leaves no record


def test_truncated_jpeg_is_an_error(run, model: Path, tmp_path: Path) -> None:
    full = jpeg(tmp_path / "full.jpg")
    cut = tmp_path / "cut.jpg"
    cut.write_bytes(full.read_bytes()[: full.stat().st_size // 2])
    out = tmp_path / "out"
    assert_clean_failure(infer(run, model, out, cut), str(cut), "truncated")
    assert outputs(out) == []
    r = infer(run, model, out, full)
    assert r.code == 0, r.stderr
    assert outputs(out) == ["full_depth.npy"]


@pytest.mark.parametrize(
    "flag,value,fragment",
    [
        ("--threads", "100000", "--threads"),
        ("--threads", "0", "--threads"),
        ("--intrinsics", "1e300,100,20,12", "fx"),
        ("--intrinsics", "1e-300,100,20,12", "fx"),
        ("--intrinsics", "100,100,nan,12", "cx"),
    ],
)
def test_absurd_flag_values_are_usage_errors(
    run, model: Path, tmp_path: Path, flag: str, value: str, fragment: str
) -> None:
    src = png(tmp_path / "a.png")
    r = infer(run, model, tmp_path / "out", src, flag, value)
    assert_clean_failure(r, flag, fragment, code=2)
    assert outputs(tmp_path / "out") == []


def test_huge_shard_numbers_do_not_overflow(run, model: Path, tmp_path: Path) -> None:
    d = tmp_path / "frames"
    for i in range(5):  # 5 × (K + 1) overflows 64 bits for this K
        png(d / f"{i}.png", seed=i)
    out = tmp_path / "out"
    r = infer(run, model, out, d, "--shard", "4611686018427387903/4611686018427387904")
    assert r.code == 0 and "panicked" not in r.stderr, r.stderr
    assert "shard 4611686018427387903/4611686018427387904: 1 of 5 inputs" in r.stderr
    assert outputs(out) == ["4_depth.npy"]
    r = infer(run, model, tmp_path / "o2", d, "--shard", "0/18446744073709551615")
    assert r.code == 0 and "0 of 5 inputs" in r.stderr, r.stderr


@pytest.mark.parametrize(
    "line,field",
    [
        ("S_rect_02: 0 0", "S_rect_02"),
        ("S_rect_02: -1242 375", "S_rect_02"),
        ("P_rect_02: 1e999 0 32 0 0 40 16 0 0 0 1 0", "P_rect_02"),
    ],
)
def test_bad_calibration_numbers_name_the_field(run, model: Path, tmp_path: Path, line: str, field: str) -> None:
    calib = tmp_path / "calib.txt"
    good = {"S_rect_02": "S_rect_02: 40 24", "P_rect_02": "P_rect_02: 40 0 20 0 0 40 12 0 0 0 1 0"}
    good[line.split(":")[0]] = line
    calib.write_text("\n".join(good.values()) + "\n")
    src = png(tmp_path / "a.png")
    r = infer(run, model, tmp_path / "out", src, "--calib", calib)
    assert_clean_failure(r, str(calib), field)
    assert outputs(tmp_path / "out") == []


def test_symlink_loops_and_output_inside_input(run, model: Path, tmp_path: Path) -> None:
    d = tmp_path / "frames"
    png(d / "a.png", seed=1)
    png(d / "sub" / "b.png", seed=2)
    (d / "sub" / "loop").symlink_to(d)  # a loop back to the top
    (d / "link.png").symlink_to(d / "a.png")  # a file link is followed once
    out = d / "out"
    r = infer(run, model, out, d, timeout=60)
    assert r.code == 0, r.stderr
    assert outputs(out) == ["a_depth.npy", "link_depth.npy", "sub/b_depth.npy"]
    r = infer(run, model, out, d)
    assert r.code == 0 and "done 0, skipped 3" in r.stderr, r.stderr
    assert outputs(out) == ["a_depth.npy", "link_depth.npy", "sub/b_depth.npy"]


def test_file_size_limit_is_a_clean_error_without_leftovers(run, model: Path, tmp_path: Path) -> None:
    src = png(tmp_path / "a.png", 400, 240)  # its depth .npy is about 375 KiB
    out = tmp_path / "out"
    r = infer(run, model, out, src, file_kib=64)
    assert_clean_failure(r, "a_depth.npy", "File too large")
    assert outputs(out) == [] and leftovers(out) == []


def test_stale_temporaries_of_a_killed_run_are_removed(run, model: Path, tmp_path: Path) -> None:
    # Where the run writes (--out and the sub-folders its outputs go to); --out is not walked.
    out = tmp_path / "out"
    dead = 4_000_000_000  # above any pid_max: no such process
    (out / "sub").mkdir(parents=True)
    (out / f".pdtmp.{dead}.0").write_bytes(b"partial")
    (out / "sub" / f".pdtmp.{dead}.7").mkdir()
    (out / ".notes").write_text("not ours")
    src = tmp_path / "in"
    png(src / "a.png")
    png(src / "sub" / "b.png", seed=1)
    r = infer(run, model, out, src)
    assert r.code == 0, r.stderr
    assert leftovers(out) == [".notes"]


def test_long_names_and_odd_names(run, model: Path, tmp_path: Path) -> None:
    long = png(tmp_path / ("s" * 232 + ".png"))
    out = tmp_path / "out"
    r = infer(run, model, out, long)
    assert r.code == 0, r.stderr
    assert outputs(out) == ["s" * 232 + "_depth.npy"] and leftovers(out) == []
    odd = tmp_path / "new\nline.png"
    odd.write_bytes(b"not an image")
    r = infer(run, model, tmp_path / "o2", odd, "--keep-going")
    assert_clean_failure(r, 'failed: "', "new\\nline.png")
    assert all(not line.startswith("line.png") for line in r.stderr.splitlines())


def test_keep_going_processes_the_good_frames(run, model: Path, tmp_path: Path) -> None:
    d = tmp_path / "frames"
    png(d / "good.png")
    os.mkfifo(d / "fifo.png")
    full = jpeg(tmp_path / "full.jpg")
    (d / "cut.jpg").write_bytes(full.read_bytes()[:300])
    (d / "loop").symlink_to(d)
    out = tmp_path / "out"
    r = infer(run, model, out, d, "--keep-going", timeout=60)
    assert_clean_failure(r, "done 1, skipped 0, failed 2", "fifo.png", "cut.jpg")
    assert outputs(out) == ["good_depth.npy"] and leftovers(out) == []


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads a chmod 000 folder; needs a non-root user")
def test_unreadable_sub_folder_is_one_failure(run, model: Path, tmp_path: Path) -> None:
    d = tmp_path / "frames"
    png(d / "good.png")
    png(d / "locked" / "x.png")
    (d / "locked").chmod(0)
    try:
        r = infer(run, model, tmp_path / "out", d, "--keep-going")
    finally:
        (d / "locked").chmod(0o755)
    assert_clean_failure(r, "done 1, skipped 0, failed 1", "locked")


@pytest.mark.parametrize(
    "meta,fragment",
    [
        ({"width": "100000", "height": "100000"}, "width"),
        ({"n_vertical": "100000000"}, "n_vertical"),
        ({"n_vertical": "26"}, "40 planes"),
        ({"width": "640"}, "width 640"),
    ],
)
def test_model_metadata_is_bounded_and_checked_against_the_graph(
    run, edited_model, tmp_path: Path, meta: dict[str, str], fragment: str
) -> None:
    m = edited_model("-".join(f"{k}{v}" for k, v in meta.items()), **meta)
    assert_clean_failure(run("info", m), str(m), fragment)
    r = infer(run, m, tmp_path / "out", png(tmp_path / "a.png"))
    assert_clean_failure(r, str(m), fragment)
    assert outputs(tmp_path / "out") == []


def test_killed_run_then_rerun_and_concurrent_shards(planedepth_bin: Path, model: Path, tmp_path: Path) -> None:
    import signal
    import subprocess
    import time

    d = tmp_path / "frames"
    for i in range(24):
        png(d / f"{i:03}.png", 200, 120, seed=i)
    out = tmp_path / "out"
    base = [
        str(planedepth_bin),
        "infer",
        "--model",
        str(model),
        "--outputs",
        "depth-npy,ground",
        "--threads",
        "1",
        "--out",
        str(out),
        str(d),
    ]
    p = subprocess.Popen(base, stderr=subprocess.DEVNULL)
    time.sleep(1.0)  # wherever it is (loading, writing), a kill must leave nothing that lingers
    p.send_signal(signal.SIGKILL)
    p.wait(timeout=30)
    shards = [subprocess.Popen([*base, "--shard", f"{k}/2"], stderr=subprocess.PIPE, text=True) for k in range(2)]
    for s in shards:
        _, err = s.communicate(timeout=120)
        assert s.returncode == 0, err
    want = sorted(f"{i:03}_{kind}" for i in range(24) for kind in ("depth.npy", "ground.png"))
    assert outputs(out) == want and leftovers(out) == []


def test_non_utf8_names_are_os_paths(run, model: Path, tmp_path: Path) -> None:
    import os as _os

    raw = tmp_path / _os.fsdecode(b"caf\xe9.png")
    png(raw)
    out = tmp_path / "out"
    r = infer(run, model, out, raw)
    assert r.code == 0, r.stderr
    assert outputs(out) == [_os.fsdecode(b"caf\xe9_depth.npy")]


def test_an_image_over_the_pixel_cap_is_refused_from_its_header(run, model: Path, tmp_path: Path) -> None:
    import struct
    import zlib

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    big = tmp_path / "big.png"  # 20000 x 10001 = 200.02 MP declared, 40 bytes of data
    ihdr = struct.pack(">IIBBBBB", 20000, 10001, 8, 2, 0, 0, 0)
    big.write_bytes(
        b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(bytes(40))) + chunk(b"IEND", b"")
    )
    r = infer(run, model, tmp_path / "out", big)
    assert_clean_failure(r, str(big), "is too large (20000x10001 pixels; the limit is 200000000, 200 MP")
    # 48 MP declared is accepted by its header (shrunk while decoded): its missing data is the error.
    ihdr = struct.pack(">IIBBBBB", 8000, 6000, 8, 2, 0, 0, 0)
    big.write_bytes(
        b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(bytes(40))) + chunk(b"IEND", b"")
    )
    r = infer(run, model, tmp_path / "out", big)
    assert_clean_failure(r, str(big), "is not a valid image (truncated or corrupt data)")
