"""Shared pytest fixtures for every test folder (Python package tests and cross-language tests)."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent
SHARED = REPO.parent / "shared"
GOLDEN = REPO / "tests" / "golden"


def _register(name: str, path: Path) -> None:
    """Imports a test helper under a unique name (so it cannot clash with other helpers of the
    same file name); test modules import it by that name."""
    if name in sys.modules:
        return
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)


#: tests/hardening: the bad-input harness's helpers.
_register("planedepth_hardening", REPO / "tests" / "hardening" / "harness.py")
#: the tiny stereo set of the package tests.
_register("planedepth_toy_stereo", REPO / "python" / "train" / "tests" / "toy_stereo.py")


def _binary() -> Path:
    env = os.environ.get("PLANEDEPTH_BIN")
    if env:
        return Path(env)
    return REPO / "target" / "release" / "planedepth"


@pytest.fixture(scope="session")
def planedepth_bin() -> Path:
    """Path to the release `planedepth` binary (built by scripts/test.sh)."""
    exe = _binary()
    if not exe.exists():
        subprocess.run(["cargo", "build", "--release", "-p", "planedepth-cli"], cwd=REPO, check=True)
    return exe


@pytest.fixture(scope="session")
def splits_dir() -> Path:
    """The shared KITTI split lists (third-party data, never copied into the project)."""
    d = SHARED / "kitti" / "splits"
    if not d.exists():
        pytest.skip(f"shared split lists not found at {d}")
    return d
