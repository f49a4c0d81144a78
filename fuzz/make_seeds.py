"""Writes seed corpora for the cargo-fuzz targets into fuzz/corpus/<target>/ (git-ignored),
from the fake-KITTI writer of tests/reference and small numpy arrays.

Run from the repository root: .venv/bin/python -m fuzz.make_seeds
"""

from __future__ import annotations

import io
import tempfile
from pathlib import Path

import numpy as np
from PIL import Image

from tests.reference import fake_kitti

REPO = Path(__file__).resolve().parents[1]
CORPUS = REPO / "fuzz" / "corpus"


def _put(target: str, name: str, data: bytes) -> None:
    d = CORPUS / target
    d.mkdir(parents=True, exist_ok=True)
    (d / name).write_bytes(data)


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        split = fake_kitti.write_fake_kitti(root, 3, 64, width=64, height=32, improved_dir="imp")
        for i, p in enumerate(sorted(root.glob("*/calib_*.txt"))):
            _put("calib", f"calib{i}.txt", p.read_bytes())
        for i, d in enumerate(sorted(root.glob("2011_*"))):
            # Both files in one: the target builds the projection from a single text.
            both = (d / "calib_cam_to_cam.txt").read_bytes() + (d / "calib_velo_to_cam.txt").read_bytes()
            _put("calib", f"both{i}.txt", both)
        _put("split", "fake.txt", split.read_bytes())
        for i, p in enumerate(sorted(root.rglob("*.bin"))):
            _put("velodyne", f"scan{i}.bin", p.read_bytes())
        for i, p in enumerate(sorted(root.rglob("*.png"))):
            _put("png16", f"gt{i}.png", p.read_bytes())
    shared = REPO.parent / "shared" / "kitti" / "splits" / "eigen" / "test_files.txt"
    if shared.exists():
        _put("split", "eigen_head.txt", b"".join(shared.read_bytes().splitlines(True)[:20]))
    arrays = {
        "f4_2d": np.arange(12, dtype="<f4").reshape(3, 4),
        "f8_1d": np.linspace(-1, 1, 5),
        "f4_0d": np.float32(2.5).reshape(()),
        "f4_3d": np.ones((1, 2, 3), dtype="<f4"),
    }
    for name, a in arrays.items():
        b = io.BytesIO()
        np.save(b, a)
        _put("npy", f"{name}.npy", b.getvalue())
    for name, save in [("stored", np.savez), ("deflated", np.savez_compressed)]:
        b = io.BytesIO()
        save(b, **{"000000": arrays["f4_2d"], "000001": arrays["f8_1d"]})
        _put("npz", f"{name}.npz", b.getvalue())
    b = io.BytesIO()
    Image.fromarray(np.arange(24, dtype=np.uint16).reshape(4, 6) * 1000).save(b, format="PNG")
    _put("png16", "ramp.png", b.getvalue())
    print(f"seeds written to {CORPUS}")


if __name__ == "__main__":
    main()
