"""Benchmark: `planedepth infer` on a video against the same frames given as PNG files, and the
peak memory of a video run against the clip's length.

    .venv/bin/python -m bench.video [--size 320x96] [--frames 100] [--long 2000]
        [--threads 2] [--repeat 3] [--every 10] [--bin target/release/planedepth]

Frames are made from examples/synth_*.png (each with its own brightness and shift) at `--size`,
encoded lossless (`libx264rgb -crf 0`) into an mp4; the PNG set is that mp4 decoded by FFmpeg, so
both runs see the same pixels. Both runs use the bundled model, the same `--threads`, `--batch`
and `--outputs depth-npy`; they alternate `--repeat` times and the median of each is kept.
Throughput is the stream's frames per second (`--json`'s `images_per_s`; the model is loaded
before the stream in both). The target: video >= 0.9x PNG.

Memory: peak resident set size (`wait4`'s `ru_maxrss`, the planedepth process; ffmpeg is a
separate child, its peak is not added) of a video run over a `--frames`-frame and a
`--long`-frame clip (with `--every`): with no whole-video buffering it does not grow with the
clip. Prints a table and writes bench/out/video.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from PIL import Image

REPO = Path(__file__).resolve().parents[2]
OUT = REPO / "bench" / "out" / "video.json"


def ffmpeg(*args: str) -> None:
    subprocess.run(
        ["ffmpeg", "-nostdin", "-hide_banner", "-loglevel", "error", "-y", *args],
        check=True,
    )


def make_frames(d: Path, n: int, size: tuple[int, int]) -> None:
    """n frames at `size` from examples/, each with its own brightness and horizontal shift."""
    d.mkdir(parents=True, exist_ok=True)
    srcs = [
        np.asarray(Image.open(p).convert("RGB").resize(size, Image.BILINEAR), dtype=np.float32)
        for p in sorted((REPO / "examples").glob("synth_*.png"))
    ]
    for i in range(n):
        a = np.roll(srcs[i % len(srcs)], i % size[0], axis=1) * (0.7 + 0.3 * ((i * 7) % 10) / 10)
        Image.fromarray(np.clip(a, 0, 255).astype(np.uint8)).save(d / f"f_{i:06d}.png")


def make_clip(work: Path, n: int, size: tuple[int, int], name: str) -> Path:
    frames = work / f"src_{name}"
    make_frames(frames, n, size)
    clip = work / f"{name}.mp4"
    ffmpeg(
        "-framerate",
        "10",
        "-i",
        str(frames / "f_%06d.png"),
        "-c:v",
        "libx264rgb",
        "-crf",
        "0",
        str(clip),
    )
    for p in frames.iterdir():
        p.unlink()
    frames.rmdir()
    return clip


def peak_rss(bin_: str, inputs: list[str], out: Path, args: argparse.Namespace, extra: list[str]) -> dict:
    """Like `run`, waiting with wait4 to read this child's own peak RSS."""
    cmd = [
        bin_,
        "infer",
        *inputs,
        "--out",
        str(out),
        "--outputs",
        "depth-npy",
        "--threads",
        str(args.threads),
        "--batch",
        str(args.batch),
        "--json",
        "--quiet",
        "--overwrite",
        *extra,
    ]
    t0 = time.perf_counter()
    with tempfile.TemporaryFile() as so, tempfile.TemporaryFile() as se:
        p = subprocess.Popen(cmd, stdout=so, stderr=se, cwd=REPO)
        _, status, usage = os.wait4(p.pid, 0)
        p.returncode = os.waitstatus_to_exitcode(status)
        wall = time.perf_counter() - t0
        so.seek(0)
        se.seek(0)
        if p.returncode:
            sys.exit(f"{' '.join(cmd)} failed:\n{se.read().decode()}")
        doc = json.loads(so.read())
    doc["wall_s"] = wall
    doc["peak_rss_mib"] = usage.ru_maxrss / 1024
    return doc


def parse_args() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", default="320x96", help="frame size WxH (default 320x96)")
    ap.add_argument("--frames", type=int, default=100, help="frames of the throughput clip")
    ap.add_argument("--long", type=int, default=2000, help="frames of the long clip (memory)")
    ap.add_argument("--every", type=int, default=10, help="--every of the memory runs (default 10)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--batch", type=int, default=4)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--bin", default=str(REPO / "target" / "release" / "planedepth"))
    return ap.parse_args()


def measure(args: argparse.Namespace, w: int, h: int) -> tuple[dict[str, list[float]], bool, dict, dict]:
    """The throughput runs (mp4 and PNG, alternating), whether their depth is bit-equal, and
    the memory runs over the short and the long clip."""
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        clip = make_clip(work, args.frames, (w, h), "clip")
        pngs = work / "png"
        pngs.mkdir()
        ffmpeg("-i", str(clip), "-pix_fmt", "rgb24", "-start_number", "0", str(pngs / "clip_%06d.png"))
        rates: dict[str, list[float]] = {"mp4": [], "png": []}
        for _ in range(args.repeat):
            for kind, inp in (("mp4", str(clip)), ("png", str(pngs))):
                doc = peak_rss(args.bin, [inp], work / f"out_{kind}", args, [])
                assert doc["done"] == args.frames, doc
                rates[kind].append(doc["images_per_s"])
        same = all(
            (work / "out_mp4" / f"clip_{i:06d}_depth.npy").read_bytes()
            == (work / "out_png" / f"clip_{i:06d}_depth.npy").read_bytes()
            for i in range(args.frames)
        )
        long_clip = make_clip(work, args.long, (w, h), "long")
        every = ["--every", str(args.every)]
        mem_short = peak_rss(args.bin, [str(clip)], work / "mem_short", args, every)
        mem_long = peak_rss(args.bin, [str(long_clip)], work / "mem_long", args, every)
    return rates, same, mem_short, mem_long


def print_tables(result: dict, args: argparse.Namespace) -> None:
    w, h = result["size"]
    t = result["throughput"]
    mp4, png = t["mp4_frames_per_s"], t["png_frames_per_s"]
    print(
        f"video input vs PNG frames ({w}x{h}, --threads {args.threads}, --batch {args.batch}, "
        f"median of {args.repeat}; load {result['machine']['load'][0]:.1f})"
    )
    print(
        f"| input | frames | frames/s |\n|---|---:|---:|\n| mp4 | {args.frames} | {mp4:.1f} |\n"
        f"| PNG | {args.frames} | {png:.1f} |"
    )
    print(f"ratio mp4/PNG {mp4 / png:.2f} (target >= 0.90); depth bit-equal: {t['depth_bit_equal']}")
    m = result["memory"]
    print(
        f"| clip | frames | processed | peak RSS MiB |\n|---|---:|---:|---:|\n"
        f"| short | {args.frames} | {m['short']['done']} | {m['short']['peak_rss_mib']:.1f} |\n"
        f"| long | {args.long} | {m['long']['done']} | {m['long']['peak_rss_mib']:.1f} |"
    )
    print(f"peak RSS long/short {m['ratio']:.2f}")


def main() -> int:
    args = parse_args()
    w, h = (int(v) for v in args.size.split("x"))
    rates, same, mem_short, mem_long = measure(args, w, h)
    mp4, png = statistics.median(rates["mp4"]), statistics.median(rates["png"])
    result = {
        "command": "python -m bench.video " + " ".join(sys.argv[1:]),
        "machine": {
            "cpu": platform.processor() or platform.machine(),
            "cores": os.cpu_count(),
            "load": os.getloadavg(),
        },
        "size": [w, h],
        "threads": args.threads,
        "batch": args.batch,
        "repeat": args.repeat,
        "throughput": {
            "frames": args.frames,
            "mp4_frames_per_s": mp4,
            "png_frames_per_s": png,
            "ratio": mp4 / png,
            "runs": rates,
            "depth_bit_equal": same,
            "target_ratio": 0.9,
            "meets_target": mp4 / png >= 0.9,
        },
        "memory": {
            "every": args.every,
            "short": {
                "frames": args.frames,
                "done": mem_short["done"],
                "peak_rss_mib": mem_short["peak_rss_mib"],
            },
            "long": {
                "frames": args.long,
                "done": mem_long["done"],
                "peak_rss_mib": mem_long["peak_rss_mib"],
            },
            "ratio": mem_long["peak_rss_mib"] / mem_short["peak_rss_mib"],
        },
    }
    print_tables(result, args)
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {OUT}")
    return 0
