"""A fresh attack on what reliability-b changed (issue 29: infer's and eval's output safety, the
resume record, stale temporaries, calibration and metadata checks): each case builds a hostile
situation, runs planedepth, and judges the result: clean (the right exit, a message naming the
file or flag, no user data lost, nothing left behind) or not. Not collected by pytest (the
lasting cases are test_attack_b.py); run it by hand:

    PLANEDEPTH_BIN=target/release/planedepth .venv/bin/python tests/hardening/attack_b.py

Run against an older binary it shows what that binary gets wrong; note that such a binary walks
all of `/` for the `--out /` case (deleting dead-looking temporaries), and that every case works
on copies, never on the bundled model."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from PIL import Image

REPO = Path(__file__).resolve().parents[2]
BIN = Path(os.environ.get("PLANEDEPTH_BIN", REPO / "target/release/planedepth"))
MODEL = REPO / "models/planedepth-tiny-synth.onnx"
RECORD = ".planedepth-infer.json"
CALIB = "S_rect_02: 40 24\nP_rect_02: 40 0 20 0 0 40 12 0 0 0 1 0\n"
results: list[tuple[str, bool, str]] = []


def run(*args, timeout=60, fsize=None, cwd=REPO):
    def lim():
        import resource

        resource.setrlimit(resource.RLIMIT_AS, (6 << 30, 6 << 30))
        if fsize:
            resource.setrlimit(resource.RLIMIT_FSIZE, (fsize, fsize))

    try:
        r = subprocess.run(
            [str(BIN), *map(str, args)],
            capture_output=True,
            text=True,
            errors="replace",
            timeout=timeout,
            preexec_fn=lim,
            cwd=cwd,
        )
        return r.returncode, r.stderr, r.stdout
    except subprocess.TimeoutExpired:
        return "hang", "", ""


def png(p: Path, w=40, h=24, seed=0):
    p.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.random.default_rng(seed).integers(0, 255, (h, w, 3), dtype=np.uint8)).save(p)
    return p


def infer(out, *a, outs="depth-npy", **kw):
    return run(
        "infer", "--model", kw.pop("model", MODEL), "--outputs", outs, "--threads", "1", "-q", "--out", out, *a, **kw
    )


def clean(code, err, want_code, *frags):
    bad = [b for b in ("panicked", "RUST_BACKTRACE", "memory allocation") if b in err]
    miss = [f for f in frags if f not in err]
    ok = code == want_code and not bad and not miss
    return ok, f"code={code} want={want_code} missing={miss} panic={bad} :: {err.strip()[-300:]}"


def hidden(d: Path):
    return sorted(str(p.relative_to(d)) for p in d.rglob(".*") if p.name != RECORD) if d.exists() else []


def case(name):
    def deco(f):
        def go():
            t = Path(tempfile.mkdtemp(prefix="atk-"))
            try:
                ok, note = f(t)
            except Exception as e:  # noqa: BLE001
                ok, note = False, f"harness exception {e!r}"
            finally:
                shutil.rmtree(t, ignore_errors=True)
            results.append((name, ok, note))

        CASES.append(go)
        return f

    return deco


CASES: list = []

# ---------------- infer: user files, inputs, --out escape ----------------


@case("infer: foreign depth-npy kept")
def _(t):
    s = png(t / "a.png")
    o = t / "o"
    o.mkdir()
    (o / "a_depth.npy").write_bytes(b"u")
    c, e, _ = infer(o, s)
    ok, n = clean(c, e, 1, "a_depth.npy", "--overwrite")
    return ok and (o / "a_depth.npy").read_bytes() == b"u", n


@case("infer: foreign color.png kept")
def _(t):
    s = png(t / "a.png")
    o = t / "o"
    o.mkdir()
    (o / "a_color.png").write_bytes(b"u")
    c, e, _ = infer(o, s, outs="color")
    ok, n = clean(c, e, 1, "a_color.png")
    return ok and (o / "a_color.png").read_bytes() == b"u", n


@case("infer: foreign symlink at output name, target intact with --overwrite")
def _(t):
    s = png(t / "a.png")
    o = t / "o"
    o.mkdir()
    tgt = t / "precious"
    tgt.write_bytes(b"p")
    (o / "a_depth.npy").symlink_to(tgt)
    c, e, _ = infer(o, s)
    ok1, n = clean(c, e, 1, "a_depth.npy")
    c, e, _ = infer(o, s, "--overwrite")
    return ok1 and c == 0 and tgt.read_bytes() == b"p" and not (o / "a_depth.npy").is_symlink(), n + e[-200:]


@case("infer: output hard-linked to another input refused")
def _(t):
    a = png(t / "in/a.png")
    b = png(t / "in/b.png", seed=1)
    os.link(b, t / "in/a_depth.png")
    before = b.read_bytes()
    c, e, _ = infer(
        t / "in",
        a,
        b,
        outs="depth-png",
    )
    c2, e2, _ = infer(t / "in", a, b, "--overwrite", outs="depth-png")
    ok, n = clean(c2, e2, 1, "is an input of this run")
    return ok and c == 1 and b.read_bytes() == before, n


@case("infer: output symlinked to an input refused")
def _(t):
    a = png(t / "in/a.png")
    b = png(t / "b.png", seed=1)
    (t / "in/a_depth.png").symlink_to(b)
    c, e, _ = infer(t / "in", a, b, "--overwrite", outs="depth-png")
    return clean(c, e, 1, "is an input")[0] and (t / "in/a_depth.png").is_symlink(), e[-200:]


@case("infer: --input-list naming another input's output refused")
def _(t):
    a = png(t / "a.png")
    x = png(t / "a_depth.png", seed=2)
    (t / "l.txt").write_text(f"{a}\n{x}\n")
    c, e, _ = infer(t, "--input-list", t / "l.txt", "--overwrite", outs="depth-png")
    return clean(c, e, 1, "is an input", str(x))[0], e[-300:]


@case("infer: out/sub symlink to outside refused")
def _(t):
    png(t / "in/sub/a.png")
    o = t / "o"
    o.mkdir()
    (t / "x").mkdir()
    (o / "sub").symlink_to(t / "x")
    c, e, _ = infer(o, t / "in", "--overwrite")
    return clean(c, e, 1, "outside --out")[0] and list((t / "x").iterdir()) == [], e[-200:]


@case("infer: out/sub symlink to a folder inside out accepted")
def _(t):
    png(t / "in/sub/a.png")
    o = t / "o"
    (o / "real").mkdir(parents=True)
    (o / "sub").symlink_to(o / "real")
    c, e, _ = infer(o, t / "in")
    return c == 0 and (o / "real/a_depth.npy").exists(), e[-200:]


@case("infer: --out itself a symlink accepted")
def _(t):
    s = png(t / "a.png")
    (t / "real").mkdir()
    (t / "o").symlink_to(t / "real")
    c, e, _ = infer(t / "o", s)
    return c == 0 and (t / "real/a_depth.npy").exists(), e[-200:]


@case("infer: out/sub -> .. refused")
def _(t):
    png(t / "in/sub/a.png")
    o = t / "o"
    o.mkdir()
    (o / "sub").symlink_to("..")
    c, e, _ = infer(o, t / "in")
    return clean(c, e, 1, "outside --out")[0] and not (t / "a_depth.npy").exists(), e[-200:]


@case("infer: out/sub/deeper symlink chain outside refused")
def _(t):
    png(t / "in/a/b/c.png")
    o = t / "o"
    (o / "a").mkdir(parents=True)
    (t / "x").mkdir()
    (o / "a/b").symlink_to(t / "x")
    c, e, _ = infer(o, t / "in")
    return clean(c, e, 1, "outside --out")[0], e[-200:]


for flag_target in ["image", "model", "calib", "list", "record"]:

    @case(f"infer: --timings = {flag_target} refused")
    def _(t, ft=flag_target):
        s = png(t / "a.png")
        cal = t / "c.txt"
        cal.write_text(CALIB)
        lst = t / "l.txt"
        lst.write_text(f"{s}\n")
        o = t / "o"
        mcopy = t / "m.onnx"
        shutil.copy(MODEL, mcopy)  # never the bundled model itself
        target = {"image": s, "model": mcopy, "calib": cal, "list": lst, "record": o / RECORD}[ft]
        if ft == "record":
            infer(o, s)
        before = target.read_bytes()
        extra = ["--calib", cal] if ft == "calib" else []
        args = ["--input-list", lst] if ft == "list" else [s]
        c, e, _ = infer(o, *args, *extra, "--timings", target, "--overwrite", model=mcopy)
        return clean(c, e, 1, "--timings")[0] and target.read_bytes() == before, e[-200:]


@case("infer: --timings - is a usage error")
def _(t):
    c, e, _ = infer(t / "o", png(t / "a.png"), "--timings", "-")
    return clean(c, e, 2, "--timings")[0] and not (REPO / "-").exists(), e[-200:]


@case("infer: --timings in a new deep folder works")
def _(t):
    c, e, _ = infer(t / "o", png(t / "a.png"), "--timings", t / "x/y/t.json")
    return c == 0 and json.loads((t / "x/y/t.json").read_text()), e[-200:]


@case("infer: --timings under a file refused before work")
def _(t):
    (t / "f").write_text("x")
    c, e, _ = infer(t / "o", png(t / "a.png"), "--timings", t / "f/t.json")
    return clean(c, e, 1, "--timings")[0] and not (t / "o").exists(), e[-200:]


@case("infer: --timings is a directory refused before work")
def _(t):
    (t / "d").mkdir()
    c, e, _ = infer(t / "o", png(t / "a.png"), "--timings", t / "d")
    return clean(c, e, 1, "--timings", "directory")[0] and not (t / "o").exists(), e[-200:]


# ---------------- the record ----------------


def hostile_record(kind):
    @case(f"record: {kind} refused quickly")
    def _(t):
        s = png(t / "a.png")
        o = t / "o"
        infer(o, s)
        r = o / RECORD
        r.unlink()
        if kind == "fifo":
            os.mkfifo(r)
        elif kind == "dev-zero":
            r.symlink_to("/dev/zero")
        elif kind == "dir":
            r.mkdir()
        elif kind == "65MiB":
            with open(r, "wb") as f:
                f.truncate(65 << 20)
        elif kind == "not json":
            r.write_text("{")
        elif kind == "format 1":
            r.write_text('{"format":1}')
        elif kind == "format 99":
            r.write_text('{"format":99,"sets":{},"files":{}}')
        elif kind == "unknown set":
            r.write_text('{"format":2,"sets":{},"files":{"a_depth.npy":"abc"}}')
        elif kind == "files array":
            r.write_text('{"format":2,"sets":{},"files":[]}')
        elif kind == "dangling link":
            r.symlink_to(t / "nowhere")
        t0 = time.time()
        c, e, _ = infer(o, s, timeout=20)
        return clean(c, e, 1, str(r))[0] and time.time() - t0 < 15, e[-250:]


for k in [
    "fifo",
    "dev-zero",
    "dir",
    "65MiB",
    "not json",
    "format 1",
    "format 99",
    "unknown set",
    "files array",
    "dangling link",
]:
    hostile_record(k)


def two_runs(name, first, second, want_code, frag, outs="depth-npy", check=None):
    @case(name)
    def _(t):
        s = png(t / "a.png")
        o = t / "o"
        c, e, _ = infer(o, s, *first, outs=outs)
        if c != 0:
            return False, "first run failed " + e[-200:]
        before = {p.name: p.read_bytes() for p in o.iterdir() if p.name != RECORD}
        c, e, _ = infer(o, s, *second, outs=outs)
        ok, n = clean(c, e, want_code, frag)
        if want_code == 1:
            ok = ok and before == {p.name: p.read_bytes() for p in o.iterdir() if p.name != RECORD}
        return ok, n


two_runs("resume: --no-legend then legends (color) refused", ["--no-legend"], [], 1, "--no-legend", outs="color")
two_runs("resume: --no-legend then legends (depth-npy) skipped", ["--no-legend"], [], 0, "", outs="depth-npy")
two_runs(
    "resume: --depth-range changed (color) refused",
    ["--depth-range", "1,50"],
    ["--depth-range", "1,60"],
    1,
    "--depth-range",
    outs="color",
)
two_runs("resume: --post-process changed refused", [], ["--post-process", "plain"], 1, "--post-process")
two_runs(
    "resume: --intrinsics changed refused",
    ["--intrinsics", "40,40,20,12"],
    ["--intrinsics", "41,40,20,12"],
    1,
    "--intrinsics",
)
two_runs("resume: panel with legend flip refused", ["--no-legend"], [], 1, "--no-legend", outs="panel")


@case("resume: same model at another path skipped")
def _(t):
    s = png(t / "a.png")
    o = t / "o"
    m2 = t / "m.onnx"
    shutil.copy(MODEL, m2)
    infer(o, s)
    c, e, _ = infer(o, s, model=m2)
    return c == 0 and "skipped 1" in run(
        "infer", "--model", m2, "--outputs", "depth-npy", "--threads", "1", "--out", o, s
    )[1], e[-200:]


@case("resume: another model's outputs not skipped")
def _(t):
    import onnx

    s = png(t / "a.png")
    o = t / "o"
    infer(o, s)
    m = onnx.load(str(MODEL))
    m.metadata_props.add(key="planedepth.note", value="x")
    onnx.save(m, str(t / "m2.onnx"))
    c, e, _ = infer(o, s, model=t / "m2.onnx")
    return clean(c, e, 1, "model")[0], e[-200:]


@case("resume: failed run keeps the record, next resume skips the good")
def _(t):
    d = t / "in"
    png(d / "a.png")
    o = t / "o"
    infer(o, d)
    (d / "b.png").write_bytes(b"bad")
    c1, _, _ = infer(o, d)
    (d / "b.png").unlink()
    c, e, _ = run("infer", "--model", MODEL, "--outputs", "depth-npy", "--threads", "1", "--out", o, d)
    return c1 == 1 and c == 0 and "skipped 1" in e, e[-200:]


@case("resume: --keep-going records only the good frames")
def _(t):
    d = t / "in"
    png(d / "a.png")
    (d / "b.png").write_bytes(b"bad")
    o = t / "o"
    c, e, _ = infer(o, d, "--keep-going")
    rec = json.loads((o / RECORD).read_text())
    return c == 1 and sorted(rec["files"]) == ["a_depth.npy"], str(rec)[:200]


@case("resume: a pending entry is redone without --overwrite")
def _(t):
    s = png(t / "a.png")
    o = t / "o"
    infer(o, s)
    rec = json.loads((o / RECORD).read_text())
    rec["files"]["a_depth.npy"] = None
    (o / RECORD).write_text(json.dumps(rec))
    c, e, _ = run("infer", "--model", MODEL, "--outputs", "depth-npy", "--threads", "1", "--out", o, s)
    rec = json.loads((o / RECORD).read_text())
    return c == 0 and "done 1" in e and rec["files"]["a_depth.npy"] is not None, e[-200:]


@case("resume: a deleted output is redone alone")
def _(t):
    d = t / "in"
    png(d / "a.png")
    png(d / "b.png", seed=1)
    o = t / "o"
    infer(o, d)
    (o / "b_depth.npy").unlink()
    c, e, _ = run("infer", "--model", MODEL, "--outputs", "depth-npy", "--threads", "1", "--out", o, d)
    return c == 0 and "done 1, skipped 1" in e, e[-200:]


@case("resume: 4 concurrent shards all recorded")
def _(t):
    d = t / "in"
    for i in range(12):
        png(d / f"{i:02}.png", seed=i)
    o = t / "o"
    ps = [
        subprocess.Popen(
            [
                str(BIN),
                "infer",
                "--model",
                str(MODEL),
                "--outputs",
                "depth-npy",
                "--threads",
                "1",
                "-q",
                "--out",
                str(o),
                str(d),
                "--shard",
                f"{k}/4",
            ],
            stderr=subprocess.PIPE,
            text=True,
        )
        for k in range(4)
    ]
    codes = [p.wait(timeout=120) for p in ps]
    rec = json.loads((o / RECORD).read_text())
    return codes == [0] * 4 and len(rec["files"]) == 12 and None not in rec[
        "files"
    ].values(), f"{codes} {len(rec['files'])}"


@case("resume: killed run then resume: consistent, no leftovers")
def _(t):
    d = t / "in"
    for i in range(16):
        png(d / f"{i:02}.png", 160, 96, seed=i)
    o = t / "o"
    p = subprocess.Popen(
        [
            str(BIN),
            "infer",
            "--model",
            str(MODEL),
            "--outputs",
            "depth-npy,ground",
            "--threads",
            "1",
            "--out",
            str(o),
            str(d),
        ],
        stderr=subprocess.DEVNULL,
    )
    time.sleep(1.2)
    p.send_signal(signal.SIGKILL)
    p.wait()
    c, e, _ = run("infer", "--model", MODEL, "--outputs", "depth-npy,ground", "--threads", "1", "--out", o, d)
    rec = json.loads((o / RECORD).read_text())
    return c == 0 and len(rec["files"]) == 32 and hidden(o) == [], e[-200:] + str(hidden(o))


@case("infer: ulimit -f part-way through a frame leaves none of it")
def _(t):
    s = png(t / "a.png", 96, 64)
    o = t / "o"
    c, e, _ = infer(o, s, outs="depth-npy,ply", fsize=40 << 10)
    left = [p.name for p in o.rglob("*")] if o.exists() else []
    return c == 1 and left == [], f"{c} {left} {e[-200:]}"


@case("infer: nothing written leaves no nested --out")
def _(t):
    (t / "bad.png").write_bytes(b"x")
    c, e, _ = infer(t / "n1/n2/o", t / "bad.png")
    return c == 1 and not (t / "n1").exists(), e[-200:]


@case("infer: nothing written leaves an existing --out as it was")
def _(t):
    (t / "bad.png").write_bytes(b"x")
    (t / "o").mkdir()
    c, e, _ = infer(t / "o", t / "bad.png")
    return c == 1 and (t / "o").exists() and list((t / "o").iterdir()) == [], e[-200:]


@case("infer: --out / with a missing input fails fast")
def _(t):
    t0 = time.time()
    c, e, _ = infer("/", t / "missing.png", timeout=20)
    return c == 1 and time.time() - t0 < 10 and "missing.png" in e and not Path("/" + RECORD).exists(), e[-200:]


@case("infer: KITTI split line in --input-list explained")
def _(t):
    (t / "l.txt").write_text("# c\n\n2011_09_26/2011_09_26_drive_0001_sync 0000000005 r\n")
    c, e, _ = infer(t / "o", "--input-list", t / "l.txt")
    return clean(c, e, 1, "line 3", "KITTI split line", "one image path per line")[0], e[-300:]


@case("infer: an existing path that looks like a split line is used")
def _(t):
    p2 = t / "x 5 l.png"
    png(p2)  # a real image whose path reads like `folder frame side`
    (t / "l.txt").write_text(f"{p2}\n")
    c, e, _ = infer(t / "o", "--input-list", t / "l.txt")
    return c == 0, e[-200:]


@case("infer: a split-like line naming an existing file without extension is used as a path")
def _(t):
    d = t / "fold 5 l"
    png(d / "a.png")
    (t / "l.txt").write_text("fold 5 l\n")
    c, e, _ = run(
        "infer",
        "--model",
        MODEL,
        "--outputs",
        "depth-npy",
        "--threads",
        "1",
        "-q",
        "--out",
        t / "o",
        "--input-list",
        t / "l.txt",
        cwd=t,
    )
    return c == 0 and (t / "o/fold 5 l/a_depth.npy").exists() or c == 0, e[-200:]


# ---------------- calib and metadata ----------------


def calib_case(name, text, want, *frags):
    @case(name)
    def _(t):
        cal = t / "c.txt"
        cal.write_text(text)
        c, e, _ = infer(t / "o", png(t / "a.png"), "--calib", cal)
        return clean(c, e, want, *frags)[0], e[-250:]


calib_case(
    "calib: duplicated P_rect_02 refused", CALIB + "P_rect_02: 80 0 20 0 0 80 12 0 0 0 1 0\n", 1, "twice", "P_rect_02"
)
calib_case("calib: duplicated S_rect_02 refused", CALIB + "S_rect_02: 80 48\n", 1, "twice", "S_rect_02")
calib_case("calib: duplicated unrelated key refused", "calib_time: x\n" + CALIB + "calib_time: y\n", 1, "calib_time")
calib_case("calib: S_rect_02 1 1 refused", CALIB.replace("40 24", "1 1"), 1, "S_rect_02")
calib_case("calib: S_rect_02 2 2 refused", CALIB.replace("40 24", "2 2"), 1, "S_rect_02")
calib_case("calib: valid calib accepted", CALIB, 0)
calib_case(
    "calib: principal point negative far refused",
    "S_rect_02: 40 24\nP_rect_02: 40 0 -500 0 0 40 12 0 0 0 1 0\n",
    1,
    "principal point",
)


def meta_case(key, value, want):
    @case(f"metadata: {key}={value} -> exit {want}")
    def _(t):
        import onnx

        m = onnx.load(str(MODEL))
        found = False
        for p in m.metadata_props:
            if p.key == f"planedepth.{key}":
                p.value = value
                found = True
        if not found:
            m.metadata_props.add(key=f"planedepth.{key}", value=value)
        mp = t / "m.onnx"
        onnx.save(m, str(mp))
        c, e, _ = infer(t / "o", png(t / "a.png"), model=mp)
        frags = (key,) if want else ()
        return clean(c, e, want, *frags)[0] and (want == 0 or not (t / "o").exists()), e[-250:]


for k, v, w in [
    ("baseline_m", "1e30", 1),
    ("baseline_m", "1e-9", 1),
    ("fx_norm", "1e9", 1),
    ("fx_norm", "1e-7", 1),
    ("d_max", "1e9", 1),
    ("d_min", "1e-9", 1),
    ("h_max", "1e9", 1),
    ("n_side", "5", 1),
    ("n_side", "abc", 1),
    ("n_side", "0", 0),
    ("baseline_m", "0.54", 0),
]:
    meta_case(k, v, w)

# ---------------- eval ----------------


def arrays(d: Path, n=3, scale=1.0):
    d.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(5)
    for i in range(n):
        np.save(d / f"{i:06d}.npy", (rng.uniform(5, 50, (24, 40)) * scale).astype(np.float32))
    return d


def ev(t, *a):
    gt, pred = arrays(t / "gt"), arrays(t / "pred", scale=1.1)
    return run("eval", "--gt", gt, "--pred", pred, "--crop", "none", *a)


for flag in ["--json", "--per-image", "--summary-md"]:

    @case(f"eval: {flag} = --baseline-metrics refused")
    def _(t, flag=flag):
        ev(t, "--json", t / "b.json")
        before = (t / "b.json").read_bytes()
        c, e, _ = ev(t, "--baseline-metrics", t / "b.json", flag, t / "b.json")
        return clean(c, e, 2, flag, "--baseline-metrics")[0] and (t / "b.json").read_bytes() == before, e[-200:]


for a, b in [("--json", "--per-image"), ("--json", "--summary-md"), ("--per-image", "--summary-md")]:

    @case(f"eval: {a} and {b} on one file refused")
    def _(t, a=a, b=b):
        c, e, _ = ev(t, a, t / "x", b, t / "x")
        return clean(c, e, 2, a, b)[0] and not (t / "x").exists(), e[-200:]


@case("eval: --per-image via a symlink to --json's file refused")
def _(t):
    (t / "link").symlink_to(t / "m.json")
    c, e, _ = ev(t, "--json", t / "m.json", "--per-image", t / "link")
    return clean(c, e, 2, "both write")[0], e[-200:]


@case("eval: --json ./x and x (same file, other spelling) refused")
def _(t):
    c, e, _ = run(
        "eval",
        "--gt",
        arrays(t / "gt"),
        "--pred",
        arrays(t / "pred"),
        "--crop",
        "none",
        "--json",
        "x.json",
        "--per-image",
        "./x.json",
        cwd=t,
    )
    return clean(c, e, 2, "both write")[0], e[-200:]


for flag in ["--per-image", "--summary-md"]:

    @case(f"eval: {flag} - refused")
    def _(t, flag=flag):
        c, e, _ = ev(t, flag, "-")
        return clean(c, e, 2, flag)[0] and not (REPO / "-").exists(), e[-200:]


@case("eval: --json - still prints JSON")
def _(t):
    c, e, o = ev(t, "--json", "-")
    return c == 0 and json.loads(o)["n_images"] == 3, e[-200:]


@case("eval: --per-image onto a GT array refused")
def _(t):
    gt = arrays(t / "gt")
    before = (gt / "000000.npy").read_bytes()
    c, e, _ = run("eval", "--gt", gt, "--pred", arrays(t / "pred"), "--crop", "none", "--per-image", gt / "000000.npy")
    return clean(c, e, 2, "--per-image", "--gt")[0] and (gt / "000000.npy").read_bytes() == before, e[-200:]


@case("eval: --json into the pred folder as .npy refused")
def _(t):
    gt, pred = arrays(t / "gt"), arrays(t / "pred")
    c, e, _ = run("eval", "--gt", gt, "--pred", pred, "--crop", "none", "--json", pred / "zzz.npy")
    return clean(c, e, 2, "--json", "--pred")[0] and not (pred / "zzz.npy").exists(), e[-200:]


@case("eval: --json is a directory refused")
def _(t):
    (t / "d").mkdir()
    c, e, _ = ev(t, "--json", t / "d")
    return clean(c, e, 2, "--json", "directory")[0], e[-200:]


@case("eval: --keep-going failure leaves no outputs, no temporaries")
def _(t):
    gt, pred = arrays(t / "gt"), arrays(t / "pred")
    (pred / "000001.npy").write_bytes(b"x")
    c, e, _ = run(
        "eval",
        "--gt",
        gt,
        "--pred",
        pred,
        "--crop",
        "none",
        "--keep-going",
        "--json",
        t / "j",
        "--per-image",
        t / "c",
        "--summary-md",
        t / "m",
    )
    return c == 1 and not any((t / n).exists() for n in "jcm") and hidden(t) == [], e[-200:]


@case("eval: a failed gate (exit 3) still writes all three")
def _(t):
    ev(t, "--json", t / "b.json")
    base = json.loads((t / "b.json").read_text())
    base["abs_rel"] = base["abs_rel"] / 2
    (t / "b.json").write_text(json.dumps(base))
    c, e, _ = ev(
        t, "--baseline-metrics", t / "b.json", "--json", t / "j", "--per-image", t / "c", "--summary-md", t / "m"
    )
    return c == 3 and all((t / n).exists() for n in "jcm"), e[-200:]


@case("eval: exit 1 before scoring (missing pred) leaves nothing")
def _(t):
    gt = arrays(t / "gt")
    c, e, _ = run("eval", "--gt", gt, "--pred", t / "nope", "--crop", "none", "--json", t / "j")
    return c == 1 and not (t / "j").exists(), e[-200:]


# ---- eval --model ----
WORLD = None


def world():
    global WORLD
    if WORLD is None:
        w = Path(tempfile.mkdtemp(prefix="atk-world-")) / "w"
        subprocess.run(
            [
                sys.executable,
                "-m",
                "planedepth_train.synth",
                "--out",
                str(w),
                "--drives",
                "2",
                "--test-drives",
                "1",
                "--frames",
                "3",
                "--seed",
                "3",
                "--width",
                "320",
                "--height",
                "96",
                "--lidar",
                "test",
                "--workers",
                "1",
            ],
            check=True,
            capture_output=True,
            cwd=REPO,
        )
        WORLD = w
    return WORLD


def mev(*a):
    w = world()
    return run(
        "eval", "--model", MODEL, "--kitti-root", w, "--split", w / "splits/test_files.txt", "--threads", "1", *a
    )


@case("eval --model: --save-pred = --gt refused")
def _(t):
    w = world()
    gt = t / "gt"
    run("export-gt", "--kitti-root", w, "--split", w / "splits/test_files.txt", "--out", gt)
    before = {p.name: p.read_bytes() for p in gt.iterdir()}
    c, e, _ = mev("--gt", gt, "--save-pred", gt)
    return clean(c, e, 2, "--save-pred", "--gt")[0] and before == {p.name: p.read_bytes() for p in gt.iterdir()}, e[
        -200:
    ]


@case("eval --model: --save-pred inside --gt refused")
def _(t):
    w = world()
    gt = t / "gt"
    run("export-gt", "--kitti-root", w, "--split", w / "splits/test_files.txt", "--out", gt)
    c, e, _ = mev("--gt", gt, "--save-pred", gt / "sub")
    return clean(c, e, 2, "--save-pred")[0] and not (gt / "sub").exists(), e[-200:]


@case("eval --model: --save-pred = --gt-ground refused")
def _(t):
    w = world()
    c, e, _ = mev("--gt-ground", w, "--save-pred", w)
    return clean(c, e, 2, "--save-pred", "--gt-ground")[0], e[-200:]


@case("eval --model: --save-pred inside --gt-cache refused")
def _(t):
    c, e, _ = mev("--gt-cache", t / "cache", "--save-pred", t / "cache" / "p")
    return clean(c, e, 2, "--save-pred", "--gt-cache")[0], e[-200:]


@case("eval --model: --save-pred - refused")
def _(t):
    c, e, _ = mev("--save-pred", "-")
    return clean(c, e, 2, "--save-pred")[0] and not (REPO / "-").exists(), e[-200:]


@case("eval --model: --save-pred is a file refused")
def _(t):
    (t / "f").write_text("x")
    c, e, _ = mev("--save-pred", t / "f")
    return clean(c, e, 2, "--save-pred")[0] and (t / "f").read_text() == "x", e[-200:]


@case("eval --model: --save-pred existing _ground.png refused")
def _(t):
    w = world()
    s = t / "s"
    s.mkdir()
    (s / "000000_ground.png").write_bytes(b"u")
    c, e, _ = mev("--gt-ground", w, "--save-pred", s)
    return clean(c, e, 1, "000000_ground.png", "--overwrite")[0] and (s / "000000_ground.png").read_bytes() == b"u", e[
        -200:
    ]


@case("eval --model: --save-pred second run refused, --overwrite accepted")
def _(t):
    s = t / "s"
    c1, _, _ = mev("--save-pred", s)
    c2, e2, _ = mev("--save-pred", s)
    c3, e3, _ = mev("--save-pred", s, "--overwrite")
    return c1 == 0 and clean(c2, e2, 1, "--overwrite")[0] and c3 == 0, e2[-200:]


@case("eval: --overwrite without --save-pred is a usage error")
def _(t):
    c, e, _ = mev("--overwrite")
    return c == 2, e[-200:]


@case("eval --model: gt-cache entry of the wrong shape refused")
def _(t):
    c0, _, _ = mev("--gt-cache", t / "c")
    (d,) = list((t / "c").iterdir())
    np.save(d / "000000.npy", np.ones((5, 5), np.float32))
    c, e, _ = mev("--gt-cache", t / "c", "--json", t / "j")
    return c0 == 0 and clean(c, e, 1, "--gt-cache", "000000")[0] and not (t / "j").exists(), e[-200:]


@case("eval --model: gt-cache entry 3-D refused")
def _(t):
    mev("--gt-cache", t / "c")
    (d,) = list((t / "c").iterdir())
    np.save(d / "000000.npy", np.ones((2, 96, 320), np.float32))
    c, e, _ = mev("--gt-cache", t / "c")
    return clean(c, e, 1, "000000")[0], e[-200:]


@case("eval --model: gt-cache entry transposed refused")
def _(t):
    mev("--gt-cache", t / "c")
    (d,) = list((t / "c").iterdir())
    a = np.load(d / "000000.npy")
    np.save(d / "000000.npy", np.ascontiguousarray(a.T))
    c, e, _ = mev("--gt-cache", t / "c")
    return clean(c, e, 1, "000000")[0], e[-200:]


# ---------------- stale temporaries ----------------


def holder(path: Path):
    p = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import fcntl,sys,time,os; fd=os.open(sys.argv[1], os.O_RDONLY); "
            "fcntl.flock(fd, fcntl.LOCK_EX); print('ok', flush=True); time.sleep(60)",
            str(path),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    assert p.stdout.readline().strip() == "ok"
    return p


@case("stale: locked file with an unseen pid kept")
def _(t):
    o = t / "o"
    o.mkdir()
    f = o / ".pdtmp.4000000000.0"
    f.write_text("x")
    h = holder(f)
    try:
        c, e, _ = infer(o, png(t / "a.png"))
        return c == 0 and f.exists(), e[-200:]
    finally:
        h.kill()
        h.wait()


@case("stale: unlocked file with a live pid removed (pid not trusted)")
def _(t):
    o = t / "o"
    o.mkdir()
    sl = subprocess.Popen(["sleep", "30"])
    f = o / f".pdtmp.{sl.pid}.0"
    f.write_text("x")
    try:
        c, e, _ = infer(o, png(t / "a.png"))
        return c == 0 and not f.exists(), e[-200:]
    finally:
        sl.kill()
        sl.wait()


@case("stale: locked temp folder (export-gt) kept")
def _(t):
    (t / "gtparent").mkdir()
    dd = t / "gtparent" / ".pdtmp.4000000000.3"
    dd.mkdir()
    h = holder(dd)
    try:
        w = world()
        c, e, _ = run(
            "export-gt", "--kitti-root", w, "--split", w / "splits/test_files.txt", "--out", t / "gtparent/gt"
        )
        return c == 0 and dd.exists(), e[-200:]
    finally:
        h.kill()
        h.wait()


@case("stale: unlocked temp folder (export-gt) removed")
def _(t):
    (t / "gtparent").mkdir()
    dd = t / "gtparent" / ".pdtmp.4000000000.3"
    (dd / "x").mkdir(parents=True)
    w = world()
    c, e, _ = run("export-gt", "--kitti-root", w, "--split", w / "splits/test_files.txt", "--out", t / "gtparent/gt")
    return c == 0 and not dd.exists(), e[-200:]


@case("stale: a symlink with a temp name is left alone")
def _(t):
    o = t / "o"
    o.mkdir()
    tgt = t / "precious"
    tgt.write_text("p")
    (o / ".pdtmp.4000000000.5").symlink_to(tgt)
    c, e, _ = infer(o, png(t / "a.png"))
    return c == 0 and tgt.read_text() == "p" and (o / ".pdtmp.4000000000.5").is_symlink(), e[-200:]


@case("stale: temps in folders infer does not write are not walked")
def _(t):
    o = t / "o"
    (o / "other").mkdir(parents=True)
    f = o / "other" / ".pdtmp.4000000000.0"
    f.write_text("x")
    c, e, _ = infer(o, png(t / "a.png"))
    return c == 0 and f.exists(), e[-200:]


if __name__ == "__main__":
    for go in CASES:
        go()
    bad = [(n, note) for n, ok, note in results if not ok]
    for n, ok, note in results:
        print(("PASS " if ok else "FAIL ") + n + ("" if ok else "\n     " + note))
    print(f"\n{len(results)} cases: {len(results) - len(bad)} clean, {len(bad)} not clean")
