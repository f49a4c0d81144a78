"""bench/learn's true-ground folder: built once per split, kept when it is right, rebuilt whole
(never half made) when it is not, so runs sharing a work directory do not race."""

from __future__ import annotations

from pathlib import Path

from bench.learn import steps


def _world(root: Path) -> tuple[Path, Path]:
    world = root / "world"
    for side, cam in (("l", "image_02"), ("r", "image_03")):
        d = world / "2011_09_26" / "2011_09_26_drive_0001_sync" / "ground_mask" / cam
        d.mkdir(parents=True)
        for f in range(2):
            (d / f"{f:010d}.png").write_bytes(f"{side}{f}".encode())
    split = root / "split.txt"
    split.write_text("2011_09_26/2011_09_26_drive_0001_sync 0 l\n2011_09_26/2011_09_26_drive_0001_sync 1 r\n")
    return world, split


def test_links_each_line_and_keeps_a_right_folder(tmp_path: Path) -> None:
    world, split = _world(tmp_path)
    out = tmp_path / "gt" / "ground"
    assert steps.true_ground(world, split, out) == out
    assert sorted(p.name for p in out.iterdir()) == ["000000.png", "000001.png"]
    assert (out / "000000.png").read_bytes() == b"l0"
    assert (out / "000001.png").read_bytes() == b"r1"
    inode = out.stat().st_ino
    steps.true_ground(world, split, out)
    assert out.stat().st_ino == inode, "a right folder is kept, not rebuilt"
    # A stale folder (another split's) is replaced whole; no temporaries are left.
    (out / "000001.png").unlink()
    (out / "000009.png").symlink_to(world)
    steps.true_ground(world, split, out)
    assert sorted(p.name for p in out.iterdir()) == ["000000.png", "000001.png"]
    assert sorted(p.name for p in out.parent.iterdir()) == ["ground"]
