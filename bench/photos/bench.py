"""Benchmark: peak memory (max RSS, `/usr/bin/time -v`) and wall time of `planedepth infer` on
one synthetic photo per size and format, at the default `--output-size` (the input's size up to
40 MP, else max-side=4096) and at `--output-size network`.

    .venv/bin/python -m bench.photos [--sizes 12,48,200] [--png-sizes 12,48] [--threads 2]
        [--outputs depth-png,color,ply] [--keep]

The photos (a smooth colour gradient with mild noise, so they compress like photos and a 200 MP
PNG stays under the 512 MiB file limit) are made with numpy and PIL under bench/out/photos/
(removed afterwards unless --keep). Each run writes into a fresh output folder. Prints a table
and writes bench/out/photos.json. The machine's load (`uptime`) is recorded beside the numbers:
on a shared machine the times vary, the peak memory much less.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from PIL import Image

REPO = Path(__file__).resolve().parents[2]
OUT = REPO / "bench" / "out"
WORK = OUT / "photos"
#: megapixels -> (width, height), 4:3
SIZES = {12: (4000, 3000), 24: (5656, 4242), 48: (8000, 6000), 100: (11548, 8661), 200: (16320, 12240)}


def binary() -> Path:
    env = os.environ.get("PLANEDEPTH_BIN")
    return Path(env) if env else REPO / "target" / "release" / "planedepth"


def make_photo(path: Path, w: int, h: int) -> None:
    """A 4:3 gradient with mild noise, saved as JPEG (quality 90) or PNG (level 1), in bands of
    rows so the array is made without a second full-size copy."""
    if path.exists():
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)
    img = np.empty((h, w, 3), np.uint8)
    x = np.linspace(0.0, 1.0, w, dtype=np.float32)[None, :]
    for y0 in range(0, h, 1024):
        y1 = min(h, y0 + 1024)
        y = np.linspace(y0 / h, y1 / h, y1 - y0, dtype=np.float32)[:, None]
        noise = rng.integers(0, 4, size=(y1 - y0, w), dtype=np.uint8)
        img[y0:y1, :, 0] = (200 * x + 40 * y).astype(np.uint8) + noise
        img[y0:y1, :, 1] = (60 + 150 * y + 0 * x).astype(np.uint8) + noise
        img[y0:y1, :, 2] = (180 - 120 * y * x).astype(np.uint8) + noise
    pil = Image.fromarray(img)
    del img
    tmp = path.with_name(".tmp-" + path.name)
    if path.suffix == ".png":
        pil.save(tmp, format="PNG", compress_level=1)
    else:
        pil.save(tmp, format="JPEG", quality=90)
    tmp.rename(path)


def measure(photo: Path, out: Path, args: argparse.Namespace, output_size: str | None) -> dict:
    """One `infer` run under `/usr/bin/time -v`: peak RSS (MiB), wall seconds, output size."""
    shutil.rmtree(out, ignore_errors=True)
    cmd = [str(binary()), "infer", str(photo), "--out", str(out), "--outputs", args.outputs]
    cmd += ["--threads", str(args.threads)]
    if output_size:
        cmd += ["--output-size", output_size]
    t0 = time.perf_counter()
    r = subprocess.run(["/usr/bin/time", "-v", *cmd], capture_output=True, text=True, cwd=REPO)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        sys.exit(f"failed: {' '.join(cmd)}\n{r.stderr[-3000:]}")
    rss = re.search(r"Maximum resident set size \(kbytes\): (\d+)", r.stderr)
    depth = next(out.glob("*_depth.png"), None)
    size = Image.open(depth).size if depth else None
    shutil.rmtree(out, ignore_errors=True)
    return {
        "command": " ".join(["/usr/bin/time", "-v", *cmd]).replace(str(REPO) + "/", ""),
        "peak_rss_mib": round(int(rss.group(1)) / 1024, 1) if rss else None,
        "seconds": round(wall, 2),
        "output": f"{size[0]}x{size[1]}" if size else "?",
    }


def parse_sizes(s: str) -> list[int]:
    sizes = [int(v) for v in s.split(",") if v]
    for v in sizes:
        if v not in SIZES:
            raise SystemExit(f"--sizes: {v} is not one of {sorted(SIZES)}")
    return sizes


def parse_args() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="12,48,200", help="JPEG sizes in MP (of 12, 24, 48, 100, 200)")
    ap.add_argument("--png-sizes", default="12,48", help="PNG sizes in MP (empty for none)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--outputs", default="depth-png,color,ply")
    ap.add_argument("--keep", action="store_true", help="keep the photos under bench/out/photos/")
    return ap.parse_args()


def run_jobs(args: argparse.Namespace) -> list[dict]:
    """One row per photo (size, format) and `--output-size` (the default, then network)."""
    jobs = [(mp, "jpg") for mp in parse_sizes(args.sizes)] + [(mp, "png") for mp in parse_sizes(args.png_sizes)]
    rows = []
    for mp, ext in jobs:
        w, h = SIZES[mp]
        photo = WORK / f"photo_{mp}mp.{ext}"
        make_photo(photo, w, h)
        for choice in (None, "network"):
            r = measure(photo, WORK / "out", args, choice)
            row = {
                "mp": mp,
                "format": ext,
                "input": f"{w}x{h}",
                "file_mib": round(photo.stat().st_size / 2**20, 1),
                "output_size": choice or "default",
                **r,
            }
            rows.append(row)
            print(
                f"{mp:>4} MP {ext:<4} {row['input']:>12} {row['file_mib']:>7} MiB  "
                f"{row['output_size']:<8} -> {row['output']:>10}  peak {row['peak_rss_mib']:>8} MiB  "
                f"{row['seconds']:>6} s",
                flush=True,
            )
    return rows


def main() -> int:
    args = parse_args()
    if not binary().exists():
        raise SystemExit(f"{binary()} is missing: cargo build --release -p planedepth-cli (or set PLANEDEPTH_BIN)")
    if not Path("/usr/bin/time").exists():
        raise SystemExit("/usr/bin/time is missing (Debian package `time`)")
    load_before = os.getloadavg()
    rows = run_jobs(args)
    if not args.keep:
        shutil.rmtree(WORK, ignore_errors=True)
    doc = {
        "bench": "photos",
        "when": time.strftime("%Y-%m-%d %H:%M:%S"),
        "machine": {
            "cpus": os.cpu_count(),
            "platform": platform.platform(),
            "load_before": [round(v, 2) for v in load_before],
            "load_after": [round(v, 2) for v in os.getloadavg()],
        },
        "threads": args.threads,
        "outputs": args.outputs,
        "rows": rows,
    }
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "photos.json").write_text(json.dumps(doc, indent=2) + "\n")
    print()
    print("| photo | format | file | --output-size | outputs | peak RSS (MiB) | seconds |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['mp']} MP ({r['input']}) | {r['format']} | {r['file_mib']} MiB | {r['output_size']} | "
            f"{r['output']} | {r['peak_rss_mib']} | {r['seconds']} |"
        )
    print(f"\nwrote {OUT / 'photos.json'} (load {doc['machine']['load_before']} -> {doc['machine']['load_after']})")
    return 0
