"""Shared pieces of the hardening harness: running `planedepth` under a time and memory
limit, and the checks every bad-input case makes (non-zero exit, no panic text, the message
names the input, nothing left behind). Imported by the tests as `tests.hardening.harness`."""

from __future__ import annotations

import os
import resource
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
MODEL = REPO / "models" / "planedepth-tiny-synth.onnx"
#: Address-space cap of every run: far above what the small cases need, far below the
#: multi-gigabyte allocations the bounded sizes used to trigger.
MEMORY_LIMIT = 6 << 30
TIMEOUT_S = 60


@dataclass
class Run:
    """One finished run."""

    code: int
    stderr: str
    stdout: str


def _limits(file_kib: int | None):
    def apply() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))
        if file_kib is not None:
            size = file_kib * 1024
            resource.setrlimit(resource.RLIMIT_FSIZE, (size, size))

    return apply


def runner(binary: Path):
    """`run(*args, file_kib=None, timeout=TIMEOUT_S)`: runs `binary` under the memory limit
    (and a file-size limit of `file_kib` KiB when given); a hang fails the test."""

    def go(*args: str | Path, file_kib: int | None = None, timeout: float = TIMEOUT_S) -> Run:
        cmd = [str(binary), *map(str, args)]
        env = {**os.environ, "OMP_NUM_THREADS": "1"}
        try:
            r = subprocess.run(
                cmd,
                capture_output=True,
                text=True,
                errors="replace",
                cwd=REPO,
                env=env,
                timeout=timeout,
                preexec_fn=_limits(file_kib),
            )
        except subprocess.TimeoutExpired:
            pytest.fail(f"hung for {timeout} s: {cmd}")
        return Run(r.returncode, r.stderr, r.stdout)

    return go


def assert_clean_failure(r: Run, *fragments: str, code: int = 1) -> None:
    """A refused input: exit `code`, no panic or backtrace, every fragment in the message."""
    assert r.code == code, (r.code, r.stderr)
    for bad in ("panicked", "RUST_BACKTRACE", "stack backtrace", "memory allocation of"):
        assert bad not in r.stderr, r.stderr
    for f in fragments:
        assert f in r.stderr, (f, r.stderr)


#: infer's record of what made the outputs of an --out directory (resume checks it).
RECORD = ".planedepth-infer.json"


def leftovers(d: Path) -> list[str]:
    """Hidden files and folders under `d` (where temporaries would be), but infer's RECORD."""
    if not d.exists():
        return []
    return sorted(str(p.relative_to(d)) for p in d.rglob(".*") if p.relative_to(d) != Path(RECORD))


def outputs(d: Path) -> list[str]:
    """Every file under `d`, relative, but infer's RECORD beside the outputs."""
    if not d.exists():
        return []
    return sorted(str(p.relative_to(d)) for p in d.rglob("*") if p.is_file() and p.relative_to(d) != Path(RECORD))


def png(path: Path, w: int = 40, h: int = 24, seed: int = 0) -> Path:
    """A random RGB PNG."""
    from PIL import Image

    path.parent.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    Image.fromarray(rng.integers(0, 255, (h, w, 3), dtype=np.uint8)).save(path)
    return path


def jpeg(path: Path, w: int = 64, h: int = 48) -> Path:
    """A random RGB JPEG."""
    from PIL import Image

    path.parent.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(3)
    Image.fromarray(rng.integers(0, 255, (h, w, 3), dtype=np.uint8)).save(path, quality=90)
    return path
