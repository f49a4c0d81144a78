"""The generator's PNG encoder (planedepth_synth.encode_png via kitti_writer): exact round
trips through Pillow for every array kind the KITTI layout writes, and bad inputs."""

from __future__ import annotations

import io
import struct

import numpy as np
import pytest
from PIL import Image

from planedepth_train.synth.kitti_writer import encode_png, write_png
from planedepth_train.synth.raycast import native


def decode(data: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(data)))


def ihdr(data: bytes) -> tuple[int, int, int, int]:
    """(width, height, bit depth, colour type) of a PNG."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR"
    w, h, depth, colour = struct.unpack(">IIBB", data[16:26])
    return w, h, depth, colour


def arrays(rng: np.random.Generator, h: int = 37, w: int = 53) -> dict[str, np.ndarray]:
    noisy = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    depth = (np.linspace(1.0, 80.0, w)[None, :] * 256 + rng.integers(0, 3, (h, w))).astype(np.uint16)
    depth[:5] = 0  # sky
    depth[-1, -1] = 65535  # full range: the high byte is written first (big-endian)
    mask = np.where(rng.random((h, w)) < 0.5, 255, 0).astype(np.uint8)
    return {"rgb": noisy, "depth16": depth, "grey8": mask}


@pytest.mark.parametrize("level", [0, 1, 6])
def test_round_trip_every_kind(level):
    want_header = {"rgb": (8, 2), "depth16": (16, 0), "grey8": (8, 0)}
    for kind, a in arrays(np.random.default_rng(level)).items():
        data = encode_png(a, level)
        assert ihdr(data) == (a.shape[1], a.shape[0], *want_header[kind]), kind
        back = decode(data)
        assert back.shape == a.shape, kind
        np.testing.assert_array_equal(back.astype(np.int64), a.astype(np.int64), err_msg=kind)


def test_levels_and_filters_change_the_size_not_the_pixels():
    a = arrays(np.random.default_rng(7), 64, 96)["rgb"]
    stored = native().encode_png(a, 0)
    assert len(stored) > a.size  # no compression: the raw bytes plus a filter byte per row
    for f in ["none", "sub", "up", "avg", "paeth", "adaptive"]:
        np.testing.assert_array_equal(decode(native().encode_png(a, 1, f)), a, err_msg=f)
    flat = np.full((64, 96), 9, np.uint8)  # maps compress at level 0 too (max(level, 1))
    assert len(encode_png(flat, 0)) < flat.size // 10  # stored it would be > flat.size


def test_views_and_byte_orders_are_encoded_by_value(tmp_path):
    rng = np.random.default_rng(3)
    a = arrays(rng)
    view = a["rgb"][::2, 1::3]  # not C-contiguous
    np.testing.assert_array_equal(decode(encode_png(view, 1)), view)
    big = a["depth16"].astype(">u2")
    np.testing.assert_array_equal(decode(encode_png(big, 1)).astype(np.int64), a["depth16"].astype(np.int64))
    write_png(tmp_path / "d" / "x.png", a["depth16"], 1)
    assert [p.name for p in (tmp_path / "d").iterdir()] == ["x.png"]  # no temporary left
    np.testing.assert_array_equal(
        decode((tmp_path / "d" / "x.png").read_bytes()).astype(np.int64), a["depth16"].astype(np.int64)
    )


def test_bad_inputs_raise_clear_errors(tmp_path):
    enc = native().encode_png
    with pytest.raises(TypeError, match="float32"):
        enc(np.zeros((4, 4), np.float32), 1)
    with pytest.raises(TypeError, match="uint16"):
        enc(np.zeros((4, 4, 3), np.uint16), 1)  # RGB must be 8 bit
    with pytest.raises(TypeError, match="list"):
        enc([[1, 2], [3, 4]], 1)
    with pytest.raises(ValueError, match=r"\(4, 4, 4\)"):
        enc(np.zeros((4, 4, 4), np.uint8), 1)
    with pytest.raises(ValueError, match="C-contiguous"):
        enc(np.zeros((4, 8), np.uint8)[:, ::2], 1)
    with pytest.raises(ValueError, match="non-empty"):
        enc(np.zeros((0, 5), np.uint8), 1)
    with pytest.raises(ValueError, match="level"):
        enc(np.zeros((4, 4), np.uint8), 10)
    with pytest.raises(ValueError, match="filter"):
        enc(np.zeros((4, 4), np.uint8), 1, "best")
    with pytest.raises(TypeError, match="bad.png"):
        write_png(tmp_path / "bad.png", np.zeros((4, 4), np.int32), 1)
    assert list(tmp_path.iterdir()) == []  # nothing written
