"""Shared pytest fixtures for every test folder (Python package tests and cross-language tests).

Test helpers are packages under the repository root (pytest.ini `pythonpath = .`):
`tests.reference` (references, fake data) and `tests.hardening.harness`."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent
SHARED = REPO.parent / "shared"
GOLDEN = REPO / "tests" / "golden"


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
