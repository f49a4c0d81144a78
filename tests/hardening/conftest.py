"""Fixtures of the hardening harness (helpers live in harness.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.hardening.harness import MODEL, runner


@pytest.fixture(scope="session")
def run(planedepth_bin: Path):
    """Runs the binary under the harness's limits (see harness.runner)."""
    return runner(planedepth_bin)


@pytest.fixture(scope="session")
def model() -> Path:
    """The bundled model."""
    if not MODEL.exists():
        pytest.skip(f"bundled model {MODEL} not found")
    return MODEL


@pytest.fixture(scope="session")
def edited_model(tmp_path_factory: pytest.TempPathFactory, model: Path):
    """`edited_model(name, **metadata)`: the bundled model with `planedepth.*` metadata values
    replaced."""
    onnx = pytest.importorskip("onnx")
    base = onnx.load(str(model))
    d = tmp_path_factory.mktemp("models")

    def make(name: str, **meta: str) -> Path:
        m = onnx.ModelProto()
        m.CopyFrom(base)
        for p in m.metadata_props:
            key = p.key.removeprefix("planedepth.")
            if key in meta:
                p.value = meta[key]
        out = d / f"{name}.onnx"
        onnx.save(m, str(out))
        return out

    return make
