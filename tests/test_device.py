"""`--device`: a GPU that cannot be used is an error naming the check that failed, never a
silent CPU run; `auto` falls back to the CPU and says why. Checked with the CPU runtime of
.venv and with the real onnxruntime-gpu wheel (extracted, on this GPU-less machine), whose
CUDA libraries are faked by file names to reach each check in turn."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
MODEL = REPO / "models" / "planedepth-tiny-synth.onnx"
EXAMPLES = REPO / "examples"
CACHE = Path(os.environ.get("PLANEDEPTH_TEST_CACHE", Path.home() / ".cache" / "planedepth-tests"))


def run(bin_: Path, *args, env: dict | None = None) -> subprocess.CompletedProcess:
    """The binary with `args`; PLANEDEPTH_DEVICE only as `env` sets it."""
    e = {k: v for k, v in os.environ.items() if k != "PLANEDEPTH_DEVICE"}
    e.update(env or {})
    return subprocess.run([str(bin_), *map(str, args)], capture_output=True, text=True, env=e, timeout=300)


def test_cuda_on_the_cpu_runtime_is_an_error_that_writes_nothing(planedepth_bin: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    for cmd in (["infer", EXAMPLES, "--out", out, "--model", MODEL], ["info", MODEL]):
        r = run(planedepth_bin, *cmd, "--device", "cuda")
        assert r.returncode == 1, r.stderr
        assert "device cuda:0: the ONNX Runtime loaded from" in r.stderr
        assert "is a CPU-only build" in r.stderr and "scripts/setup-gpu.sh" in r.stderr
    assert not out.exists()
    r = run(planedepth_bin, "infer", EXAMPLES, "--out", out, "--model", MODEL, env={"PLANEDEPTH_DEVICE": "tensorrt:1"})
    assert r.returncode == 1 and "device tensorrt:1:" in r.stderr and "TensorrtExecutionProvider" in r.stderr
    r = run(
        planedepth_bin,
        "infer",
        EXAMPLES,
        "--out",
        out,
        "--model",
        MODEL,
        "--device",
        "cpu",
        "--quiet",
        env={"PLANEDEPTH_DEVICE": "cuda"},
    )
    assert r.returncode == 0, r.stderr  # the flag wins over the environment


def test_bad_device_names_are_usage_errors(planedepth_bin: Path, tmp_path: Path) -> None:
    for bad, text in [("tpu", "unknown device"), ("cuda:x", "not a whole number"), ("cpu:1", "no GPU index")]:
        r = run(planedepth_bin, "infer", EXAMPLES, "--out", tmp_path / "o", "--device", bad)
        assert r.returncode == 2 and text in r.stderr, r.stderr


def test_auto_picks_the_cpu_says_why_and_gives_the_cpu_numbers(planedepth_bin: Path, tmp_path: Path) -> None:
    cpu, auto = tmp_path / "cpu", tmp_path / "auto"
    assert run(planedepth_bin, "infer", EXAMPLES, "--out", cpu, "--model", MODEL, "--quiet").returncode == 0
    r = run(
        planedepth_bin,
        "infer",
        EXAMPLES,
        "--out",
        auto,
        "--model",
        MODEL,
        "--device",
        "auto",
        "--json",
        "--timings",
        tmp_path / "t.json",
    )
    assert r.returncode == 0, r.stderr
    assert "device auto: the CPU (the ONNX Runtime loaded from" in r.stderr
    assert json.loads(r.stdout)["device"] == "cpu"
    assert json.loads((tmp_path / "t.json").read_text())["device"] == "cpu"
    for f in sorted(cpu.glob("*_depth.npy")):
        assert np.array_equal(np.load(f), np.load(auto / f.name))
    info = json.loads(run(planedepth_bin, "info", MODEL, "--json", "--device", "auto").stdout)
    assert (
        info["providers"] == ["CPUExecutionProvider"] and info["device"] == "cpu" and "CPU-only" in info["device_note"]
    )
    v = run(planedepth_bin, "--version").stdout
    assert "providers: CPUExecutionProvider; device: cpu" in v


def _gpu_wheel() -> Path:
    """The onnxruntime-gpu wheel of the same version as the CPU runtime (downloaded once into
    the cache: about 250 MB)."""
    import onnxruntime

    version = onnxruntime.__version__
    CACHE.mkdir(parents=True, exist_ok=True)
    found = sorted(CACHE.glob(f"onnxruntime_gpu-{version}-*.whl"))
    if not found:
        r = subprocess.run(
            [
                sys.executable,
                "-m",
                "pip",
                "download",
                "-q",
                "--no-deps",
                "--only-binary=:all:",
                "-d",
                str(CACHE),
                f"onnxruntime-gpu=={version}",
            ],
            capture_output=True,
            text=True,
            timeout=900,
        )
        found = sorted(CACHE.glob(f"onnxruntime_gpu-{version}-*.whl"))
        if r.returncode != 0 or not found:
            pytest.skip(f"needs the onnxruntime-gpu {version} wheel (pip download failed: {r.stderr[-300:]})")
    return found[-1]


@pytest.fixture(scope="module")
def gpu_site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A site-packages with the GPU runtime's onnxruntime/capi (no nvidia-* wheels)."""
    site = tmp_path_factory.mktemp("site")
    with zipfile.ZipFile(_gpu_wheel()) as z:
        for n in z.namelist():
            if n.startswith("onnxruntime/capi/lib") and ".so" in n:
                z.extract(n, site)
    return site


def _needed(provider: Path) -> list[str]:
    """The CUDA libraries the provider links (readelf-free: the library's own DT_NEEDED list
    as the CLI reads it is what is under test; here, the names it must ask for)."""
    r = subprocess.run(["readelf", "-d", str(provider)], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip("needs readelf (binutils)")
    names = [ln.split("[")[1].rstrip("]") for ln in r.stdout.splitlines() if "(NEEDED)" in ln]
    return [n for n in names if n.split(".so")[0] in {"libcudart", "libcublas", "libcublasLt", "libcurand", "libcufft"}]


def test_the_gpu_runtime_without_a_gpu_fails_at_each_check_in_turn(
    planedepth_bin: Path, gpu_site: Path, tmp_path: Path
) -> None:
    capi = gpu_site / "onnxruntime" / "capi"
    lib = sorted(capi.glob("libonnxruntime.so.*"))[-1]
    info = json.loads(run(planedepth_bin, "info", MODEL, "--json", "--ort-lib", lib).stdout)
    assert "CUDAExecutionProvider" in info["providers"]

    def cuda() -> subprocess.CompletedProcess:
        r = run(
            planedepth_bin,
            "infer",
            EXAMPLES,
            "--out",
            tmp_path / "o",
            "--model",
            MODEL,
            "--ort-lib",
            lib,
            "--device",
            "cuda",
            env={"LD_LIBRARY_PATH": ""},
        )
        assert r.returncode == 1 and not (tmp_path / "o").exists(), r.stderr
        return r

    needed = _needed(capi / "libonnxruntime_providers_cuda.so")
    assert needed, "the CUDA provider links CUDA libraries"
    r = cuda()
    assert "needs lib" in r.stderr and "which was not found" in r.stderr
    wheel = gpu_site / "nvidia" / "cu" / "lib"
    wheel.mkdir(parents=True)
    first = needed[0]
    stem, major = first.split(".so.")
    (wheel / f"{stem}.so.{int(major) - 1}").touch()  # another major only
    for n in needed[1:]:
        (wheel / n).touch()
    r = cuda()
    assert f"needs {first}, but only {stem}.so.{int(major) - 1} is installed" in r.stderr
    assert "major-version mismatch" in r.stderr
    (wheel / first).touch()
    r = cuda()
    assert "needs libcudnn.so.9" in r.stderr
    (wheel / "libcudnn.so.9").touch()
    r = cuda()
    assert "no NVIDIA driver" in r.stderr
    moved = capi / "libonnxruntime_providers_cuda.so"
    moved.rename(tmp_path / moved.name)
    try:
        r = cuda()
        assert "the provider library" in r.stderr and "is missing" in r.stderr
    finally:
        (tmp_path / moved.name).rename(moved)
    r = run(
        planedepth_bin,
        "infer",
        EXAMPLES,
        "--out",
        tmp_path / "a",
        "--model",
        MODEL,
        "--ort-lib",
        lib,
        "--device",
        "auto",
    )
    assert r.returncode == 0 and "device auto: the CPU (no NVIDIA driver" in r.stderr, r.stderr
