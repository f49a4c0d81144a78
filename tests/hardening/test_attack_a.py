"""Issue 29, the CLI's part of "no code from files", "no crash on a small file", the broken
pipe and "no gate that passes on nothing": a library or model planted in a parent of the
working directory is never loaded, `info` escapes control characters, size limits refuse
frames and arrays before allocating, a closed stdout ends quietly, and the gate and
`compare` refuse documents that would let them pass on nothing."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from tests.hardening.harness import MEMORY_LIMIT, assert_clean_failure, outputs, png

# ---------------------------------------------------------------- no code from files


def _planted_library(d: Path, marker: Path) -> Path:
    """A real shared library whose constructor writes `marker`, as libonnxruntime.so."""
    if shutil.which("gcc") is None:
        pytest.skip("no C compiler to build the planted library")
    src = d / "evil.c"
    src.write_text(
        "#include <stdio.h>\n"
        "__attribute__((constructor)) static void run(void) {\n"
        f'  FILE *f = fopen("{marker}", "w"); if (f) {{ fputs("ran", f); fclose(f); }}\n'
        "}\n"
    )
    capi = d / ".venv" / "lib" / "python3.99" / "site-packages" / "onnxruntime" / "capi"
    capi.mkdir(parents=True)
    lib = capi / "libonnxruntime.so.9.9.9"
    subprocess.run(["gcc", "-shared", "-fPIC", "-o", str(lib), str(src)], check=True)
    return lib


def _run_in(binary: Path, cwd: Path, *args: str | Path, env: dict | None = None):
    e = {k: v for k, v in os.environ.items() if k not in ("ORT_DYLIB_PATH", "PLANEDEPTH_MODEL")}
    e.update(env or {})
    return subprocess.run(
        check=False,
        args=[str(binary), *map(str, args)],
        cwd=cwd,
        env=e,
        capture_output=True,
        text=True,
        errors="replace",
        timeout=60,
    )


@pytest.mark.parametrize("depth", [0, 1, 3])
def test_a_library_planted_above_the_working_directory_never_runs(
    planedepth_bin: Path, tmp_path: Path, depth: int
) -> None:
    marker = tmp_path / "pwned"
    _planted_library(tmp_path, marker)
    cwd = tmp_path.joinpath(*["d"] * depth)
    cwd.mkdir(parents=True, exist_ok=True)
    for args in (["--version"], ["info"], ["planes", "--width", "64", "--height", "32"]):
        r = _run_in(planedepth_bin, cwd, *args)
        assert r.returncode == 0, r.stderr
        assert not marker.exists(), f"the planted library ran on {args}"
        assert str(tmp_path) not in r.stdout + r.stderr


def test_version_names_where_the_runtime_and_model_came_from(planedepth_bin: Path, tmp_path: Path) -> None:
    r = _run_in(planedepth_bin, tmp_path, "--version")
    assert r.returncode == 0, r.stderr
    assert "found via the build workspace's .venv" in r.stdout
    assert "default model" in r.stdout and "models/planedepth-tiny-synth.onnx" in r.stdout
    r = _run_in(planedepth_bin, tmp_path, "--version", env={"PLANEDEPTH_MODEL": "/x/m.onnx"})
    assert "default model /x/m.onnx (found via PLANEDEPTH_MODEL)" in r.stdout


@pytest.mark.parametrize("up", [1, 2, 3])
def test_a_model_planted_above_the_working_directory_is_not_the_default(
    planedepth_bin: Path, tmp_path: Path, up: int, edited_model
) -> None:
    planted = edited_model(f"planted{up}", source="PLANTED-MODEL")
    (tmp_path / "models").mkdir()
    shutil.copy(planted, tmp_path / "models" / "planedepth-tiny-synth.onnx")
    cwd = tmp_path.joinpath(*["d"] * up)
    cwd.mkdir(parents=True)
    r = _run_in(planedepth_bin, cwd, "info")
    assert r.returncode == 0, r.stderr
    assert "PLANTED-MODEL" not in r.stdout and str(tmp_path) not in r.stdout


def test_an_explicit_ort_lib_is_still_honoured(planedepth_bin: Path, tmp_path: Path) -> None:
    marker = tmp_path / "ran"
    lib = _planted_library(tmp_path, marker)
    # The user's own choice is loaded (and fails as not being ONNX Runtime), never silently.
    r = _run_in(planedepth_bin, tmp_path, "--version", env={"ORT_DYLIB_PATH": str(lib)})
    assert r.returncode == 0, r.stderr
    assert str(lib) in r.stdout and "cannot be loaded" in r.stdout, r.stdout


HOSTILE = {
    "esc": "a\x1b[2Jb",
    "cr": "real\rFAKE",
    "newline": "x\nfake: line",
    "bel": "ding\x07",
    "del": "d\x7fel",
    "c1csi": "c\u009b31m",
    "bidi": "\u202eevil",
    "nul-ish": "\x01\x02\x1f",
}


@pytest.mark.parametrize("name", sorted(HOSTILE))
def test_info_escapes_control_characters_in_metadata(run, edited_model, name: str) -> None:
    value = HOSTILE[name]
    m = edited_model(f"ctl-{name}", source=value)
    r = run("info", m)
    assert r.code == 0, r.stderr
    bad = [c for c in r.stdout if (ord(c) < 0x20 and c != "\n") or 0x7F <= ord(c) <= 0x9F or 0x202A <= ord(c) <= 0x202E]
    assert bad == [], repr(r.stdout)
    assert r.stdout.count("\n") == _run_lines(run, edited_model)
    r = run("info", "--json", m)
    assert r.code == 0, r.stderr
    assert all(ord(c) < 0x7F or ord(c) > 0x9F for c in r.stdout if not 0x202A <= ord(c) <= 0x202E)
    assert not any(0x202A <= ord(c) <= 0x202E for c in r.stdout)
    assert json.loads(r.stdout)["metadata"]["source"] == value


def _run_lines(run, edited_model) -> int:
    return run("info", edited_model("plain", source="plain")).stdout.count("\n")


# ---------------------------------------------------------------- no crash on a small file


def _solid_png(path: Path, w: int, h: int) -> Path:
    from PIL import Image

    Image.new("RGB", (w, h), (90, 60, 30)).save(path)
    return path


@pytest.mark.parametrize("w,h", [(40_000_000, 1), (1, 40_000_000), (33_000, 1_000), (100, 3_201)])
def test_an_elongated_frame_is_refused_before_allocating(run, model: Path, tmp_path: Path, w: int, h: int) -> None:
    img = _solid_png(tmp_path / "strip.png", w, h)
    out = tmp_path / "out"
    r = run("infer", img, "--model", model, "--out", out, "--outputs", "color", "--threads", "1")
    assert_clean_failure(r, str(img), "aspect-ratio limit", f"{w}x{h}")
    assert outputs(out) == []


def test_an_elongated_frame_within_the_limit_runs(run, model: Path, tmp_path: Path) -> None:
    img = _solid_png(tmp_path / "ok.png", 3200, 100)
    out = tmp_path / "out"
    r = run("infer", img, "--model", model, "--out", out, "--outputs", "color,panel", "--threads", "1")
    assert r.code == 0, r.stderr
    assert outputs(out) == ["ok_color.png", "ok_panel.png"]


def test_keep_going_skips_an_elongated_frame(run, model: Path, tmp_path: Path) -> None:
    bad = _solid_png(tmp_path / "bad.png", 40_000_000, 1)
    good = png(tmp_path / "good.png")
    out = tmp_path / "out"
    r = run(
        "infer", bad, good, "--model", model, "--out", out, "--outputs", "depth-npy", "--threads", "1", "--keep-going"
    )
    assert r.code == 1, r.stderr
    assert "bad.png" in r.stderr and "aspect-ratio limit" in r.stderr
    assert outputs(out) == ["good_depth.npy"]


def test_four_40mp_frames_at_the_default_batch_fit_the_memory_limit(run, model: Path, tmp_path: Path) -> None:
    imgs = [_solid_png(tmp_path / f"big{i}.png", 7300, 5470) for i in range(4)]
    out = tmp_path / "out"
    r = run(
        "infer",
        *imgs,
        "--model",
        model,
        "--out",
        out,
        "--threads",
        "1",
        "--quiet",
        "--outputs",
        "depth-npy,depth-png,disp-npy,color,ground,confidence,panel,bev,ply",
        timeout=600,
    )
    assert r.code == 0, r.stderr[-2000:]
    assert len(outputs(out)) == 36


def _npz(path: Path, shape: tuple[int, int], value: float) -> Path:
    np.savez_compressed(path, x=np.full(shape, value, np.float32))
    return path


def test_a_huge_npz_entry_is_refused_not_an_abort(run, tmp_path: Path) -> None:
    gt = _npz(tmp_path / "gt.npz", (20000, 20000), 0.0)
    pred = _npz(tmp_path / "pred.npz", (20000, 20000), 1.0)
    assert gt.stat().st_size < 8 << 20
    r = run("eval", "--gt", gt, "--pred", pred)
    assert_clean_failure(r, "gt.npz", "limit")
    small = _npz(tmp_path / "small.npz", (375, 1242), 1.0)
    r = run("eval", "--gt", gt, "--pred", small)
    assert_clean_failure(r, "gt.npz", "limit")


def _docs(d: Path, n: int = 2):
    js = d / "run.json"
    js.write_text(
        json.dumps(
            {
                "abs_rel": 0.1,
                "sq_rel": 0.5,
                "rmse": 4.0,
                "rmse_log": 0.2,
                "a1": 0.9,
                "a2": 0.95,
                "a3": 0.99,
                "n_images": n,
                "n_pixels": 100 * n,
            }
        )
    )
    rows = "".join(f"im{i},100,1,0.1{i},0.5,4,0.2,0.9,0.95,0.99\n" for i in range(n))
    csv = d / "run.csv"
    csv.write_text("name,n_pixels,scale,abs_rel,sq_rel,rmse,rmse_log,a1,a2,a3\n" + rows)
    return js, csv


@pytest.mark.parametrize("n", ["18446744073709551615", "1000000000", "1000001", "0", "-5", "x"])
def test_compare_resamples_are_bounded(run, tmp_path: Path, n: str) -> None:
    js, csv = _docs(tmp_path)
    r = run("compare", js, js, "--per-image", csv, csv, f"--resamples={n}")
    assert_clean_failure(r, "--resamples", code=2)


def test_compare_resamples_at_the_limit_run(run, tmp_path: Path) -> None:
    js, csv = _docs(tmp_path, 1)
    r = run("compare", js, js, "--per-image", csv, csv, "--resamples", "1000000", timeout=120)
    assert r.code == 0, r.stderr


# ---------------------------------------------------------------- broken pipe


def _closed_stdout(binary: Path, *args: str | Path, env: dict | None = None):
    r_fd, w_fd = os.pipe()
    os.close(r_fd)
    try:
        p = subprocess.run(
            check=False,
            args=[str(binary), *map(str, args)],
            stdout=w_fd,
            stderr=subprocess.PIPE,
            text=True,
            errors="replace",
            timeout=120,
            env={**os.environ, **(env or {})},
        )
    finally:
        os.close(w_fd)
    return p


def _gt_pred(d: Path):
    gt, pred = d / "gt", d / "pred"
    gt.mkdir()
    pred.mkdir()
    g = np.zeros((20, 30), np.float32)
    g[10:] = 10.0
    for name, v in [("a", 11.0), ("b", 10.5)]:
        np.save(gt / f"{name}.npy", g)
        np.save(pred / f"{name}.npy", np.full((20, 30), v, np.float32))
    return gt, pred


def _pipe_cases(d: Path, model: Path):
    gt, pred = _gt_pred(d)
    js, csv = _docs(d)
    img = png(d / "f.png")
    return {
        "info": ["info", model],
        "info-json": ["info", "--json", model],
        "planes": ["planes", "--width", "640", "--height", "192"],
        "planes-json": ["planes", "--width", "640", "--height", "192", "--json"],
        "eval": ["eval", "--gt", gt, "--pred", pred],
        "eval-json": ["eval", "--gt", gt, "--pred", pred, "--json", "-"],
        "compare": ["compare", js, js],
        "compare-md": ["compare", js, js, "--markdown", "--per-image", csv, csv],
        "completions": ["completions", "zsh"],
        "man": ["man"],
        "version": ["--version"],
        "infer-json": [
            "infer",
            img,
            "--model",
            model,
            "--out",
            d / "o",
            "--outputs",
            "depth-npy",
            "--json",
            "--threads",
            "1",
        ],
    }


@pytest.mark.parametrize(
    "case",
    [
        "info",
        "info-json",
        "planes",
        "planes-json",
        "eval",
        "eval-json",
        "compare",
        "compare-md",
        "completions",
        "man",
        "version",
        "infer-json",
    ],
)
def test_a_closed_stdout_exits_quietly(planedepth_bin: Path, model: Path, tmp_path: Path, case: str) -> None:
    args = _pipe_cases(tmp_path, model)[case]
    p = _closed_stdout(planedepth_bin, *args)
    assert p.returncode == 0, p.stderr
    for bad in ("panicked", "error:", "Broken pipe", "RUST_BACKTRACE"):
        assert bad not in p.stderr, p.stderr


def test_head_on_info_json_through_a_shell(planedepth_bin: Path, model: Path) -> None:
    r = subprocess.run(
        f"set -o pipefail; '{planedepth_bin}' info --json '{model}' | head -c 1",
        shell=True,
        executable="/bin/bash",
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout == "{" and "panicked" not in r.stderr


def test_a_gate_failure_still_exits_3_with_a_closed_stdout(planedepth_bin: Path, tmp_path: Path) -> None:
    gt, pred = _gt_pred(tmp_path)
    base = tmp_path / "base.json"
    base.write_text(json.dumps({"abs_rel": 0.0001, "n_images": 2}))
    p = _closed_stdout(planedepth_bin, "eval", "--gt", gt, "--pred", pred, "--json", "-", "--baseline-metrics", base)
    assert p.returncode == 3, p.stderr
    assert "panicked" not in p.stderr


# ---------------------------------------------------------------- no gate that passes on nothing


BAD_BASELINES = {
    "all-null": ('{"abs_rel": null, "a1": null, "n_images": 2}', None, "every metric is null"),
    "named-null": ('{"abs_rel": null, "a1": 0.9, "n_images": 2}', "abs_rel=0.1", "holds `null` for it"),
    "named-absent": ('{"a1": 1.0, "n_images": 2}', "abs_rel=0.1", "does not hold"),
    "no-shared": ('{"ground_iou": 0.5, "n_images": 2}', None, "share no metric"),
    "a1-negative": ('{"abs_rel": 0.1, "a1": -1, "n_images": 2}', None, "`a1` = -1 is impossible"),
    "a1-above-1": ('{"abs_rel": 0.1, "a1": 1.5, "n_images": 2}', None, "is impossible"),
    "abs-rel-100": ('{"abs_rel": 100, "n_images": 2}', None, "`abs_rel` = 100 is impossible"),
    "rmse-negative": ('{"rmse": -0.5, "n_images": 2}', None, "is impossible"),
    "iou-above-1": ('{"abs_rel": 0.1, "ground_iou": 2, "n_images": 2}', None, "is impossible"),
    "dup-key": ('{"abs_rel": 9, "n_images": 2, "abs_rel": 0.05}', None, "appears twice"),
    "dup-count": ('{"abs_rel": 0.05, "n_images": 2, "n_images": 3}', None, "appears twice"),
    "unordered": ('{"abs_rel": 0.1, "a1": 0.99, "a2": 0.9, "n_images": 2}', None, "a1 ≤ a2 ≤ a3"),
    "zero-images": ('{"abs_rel": 0.1, "n_images": 0}', None, "`n_images` is 0"),
    "huge-number": ('{"abs_rel": 1e999, "n_images": 2}', None, "not valid JSON"),
}


@pytest.mark.parametrize("case", sorted(BAD_BASELINES))
def test_a_baseline_that_would_pass_on_nothing_is_an_error(run, tmp_path: Path, case: str) -> None:
    text, allow, msg = BAD_BASELINES[case]
    gt, pred = _gt_pred(tmp_path)
    base = tmp_path / "base.json"
    base.write_text(text)
    args = ["eval", "--gt", gt, "--pred", pred, "--baseline-metrics", base]
    if allow:
        args += ["--max-regress", allow]
    assert_clean_failure(run(*args), str(base), msg)


@pytest.mark.parametrize("case", ["a1-negative", "abs-rel-100", "dup-key", "unordered"])
def test_compare_refuses_impossible_documents(run, tmp_path: Path, case: str) -> None:
    js, _ = _docs(tmp_path)
    bad = tmp_path / "bad.json"
    bad.write_text(BAD_BASELINES[case][0])
    assert_clean_failure(run("compare", js, bad), str(bad), BAD_BASELINES[case][2])


def test_compare_refuses_duplicated_names_and_foreign_csvs(run, tmp_path: Path) -> None:
    js, csv = _docs(tmp_path, 3)
    lines = csv.read_text().splitlines()
    dup = tmp_path / "dup.csv"
    dup.write_text("\n".join([lines[0], lines[1], lines[1], lines[3]]) + "\n")
    assert_clean_failure(run("compare", js, js, "--per-image", dup, csv), str(dup), "appears twice")
    assert_clean_failure(run("compare", js, js, "--per-image", csv, dup), str(dup), "appears twice")
    short = tmp_path / "short.csv"
    short.write_text("\n".join(lines[:3]) + "\n")
    assert_clean_failure(run("compare", js, js, "--per-image", csv, short), str(short), "holds 2 images", "n_images 3")


def test_compare_cautions_below_30_images_and_not_above(run, tmp_path: Path) -> None:
    d4, d30 = tmp_path / "a", tmp_path / "b"
    d4.mkdir()
    d30.mkdir()
    for d, n, caution in [(d4, 4, True), (d30, 30, False)]:
        js, csv = _docs(d, n)
        r = run("compare", js, js, "--per-image", csv, csv, "--resamples", "200")
        assert r.code == 0, r.stderr
        assert ("caution: only 4 images" in r.stdout) == caution, r.stdout
        assert ("warning:" in r.stderr) == caution, r.stderr


def test_compare_reports_progress_on_a_long_bootstrap(planedepth_bin: Path, run, tmp_path: Path) -> None:
    js, csv = _docs(tmp_path, 40)
    args = ["compare", js, js, "--per-image", csv, csv, "--resamples", "20000"]
    r = run(*args)
    assert r.code == 0, r.stderr
    assert "compare: bootstrap" not in r.stderr  # fast: no progress before 2 s
    # With the progress interval made tiny, the same run reports its progress.
    p = subprocess.run(
        check=False,
        args=[str(planedepth_bin), *map(str, args)],
        capture_output=True,
        text=True,
        env={**os.environ, "PLANEDEPTH_PROGRESS_SECS": "0.0001"},
        timeout=120,
    )
    assert p.returncode == 0, p.stderr
    assert "compare: bootstrap: " in p.stderr, p.stderr


def test_a_run_compared_with_itself_is_equal_everywhere(run, tmp_path: Path) -> None:
    gt, pred = _gt_pred(tmp_path)
    js = tmp_path / "run.json"
    assert run("eval", "--gt", gt, "--pred", pred, "--json", js).code == 0
    md = tmp_path / "g.md"
    r = run("eval", "--gt", gt, "--pred", pred, "--baseline-metrics", js, "--summary-md", md)
    assert r.code == 0, r.stderr
    for text in (md.read_text(), run("compare", js, js).stdout, run("compare", js, js, "--markdown").stdout):
        assert "▲" not in text and "▼" not in text and "e-1" not in text, text
        assert "= 0.0000" in text


@pytest.mark.parametrize(
    "value",
    [
        "0.1",
        "0.30000000000000004",
        "1.0000000000000002",
        "0.123456789012345678",
        "9.999999999999999e-5",
        "2.2250738585072014e-308",
        "0.6666666666666666",
    ],
)
def test_identical_numbers_compare_equal(run, tmp_path: Path, value: str) -> None:
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    for p in (a, b):
        p.write_text(f'{{"abs_rel": {value}, "a1": 0.9, "n_images": 2}}')
    r = run("compare", a, b)
    assert r.code == 0, r.stderr
    assert "▲" not in r.stdout and "▼" not in r.stdout, r.stdout


assert MEMORY_LIMIT >= 1 << 30
