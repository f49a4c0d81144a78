"""Issue 29's fresh attack on the CLI side (branch reliability-a): 92 hostile cases on the
library search, `info`'s metadata, size limits, `--resamples`, broken pipes, the gate and
`compare`, each classified as clean or not (crash = panic/abort/exit 101/signal, hang,
code-from-file, raw-control, wrong-code, unclear message, wrong output). Not a pytest file
(the tests are test_attack_a.py): run `python tests/hardening/attack_a_cases.py BINARY`
(needs gcc, onnx, numpy, PIL) and it prints the counts."""

import json
import os
import resource
import subprocess
import sys
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np
import onnx
from PIL import Image

B = sys.argv[1]
REPO = Path(__file__).resolve().parents[2]
MODEL = REPO / "models/planedepth-tiny-synth.onnx"

W = Path(tempfile.mkdtemp(prefix="attack_a_"))
results = []


def lim():
    resource.setrlimit(resource.RLIMIT_AS, (6 << 30, 6 << 30))


def run(args, cwd=REPO, env=None, stdout=subprocess.PIPE, stderr=subprocess.PIPE, timeout=120):
    e = {k: v for k, v in os.environ.items() if k not in ("ORT_DYLIB_PATH", "PLANEDEPTH_MODEL")}
    e.update(env or {})
    try:
        return subprocess.run(
            check=False,
            args=[B, *map(str, args)],
            cwd=cwd,
            env=e,
            stdout=stdout,
            stderr=stderr,
            timeout=timeout,
            preexec_fn=lim,
        )
    except subprocess.TimeoutExpired:
        return None


def txt(b):
    return (b or b"").decode("utf-8", "replace")


def case(name, r, want_code, want_err=(), want_out=(), forbid_out=()):
    if r is None:
        results.append((name, "hang", ""))
        return
    err, out = txt(r.stderr), txt(r.stdout)
    bad = None
    if r.returncode < 0 or r.returncode == 101 or "panicked" in err or "memory allocation" in err:
        bad = "crash"
    elif r.returncode != want_code:
        bad = "wrong-code"
    elif any(w not in err for w in want_err):
        bad = "unclear"
    elif any(w not in out for w in want_out) or any(f in out for f in forbid_out):
        bad = "wrong-output"
    results.append((name, bad or "clean", f"rc={r.returncode} {err.strip()[-160:]}"))


def closed(args, both=False):
    r_fd, w_fd = os.pipe()
    os.close(r_fd)
    try:
        r = subprocess.run(
            check=False,
            args=[B, *map(str, args)],
            cwd=REPO,
            stdout=w_fd,
            stderr=w_fd if both else subprocess.PIPE,
            timeout=120,
        )
    finally:
        os.close(w_fd)
    return r


# --- data
gt, pred = W / "gt", W / "pred"
gt.mkdir()
pred.mkdir()
g = np.zeros((20, 30), np.float32)
g[10:] = 10
for n, v in [("a", 11.0), ("b", 10.2), ("c", 9.7)]:
    np.save(gt / f"{n}.npy", g)
    np.save(pred / f"{n}.npy", np.full((20, 30), v, np.float32))
js, csv = W / "run.json", W / "run.csv"
assert run(["eval", "--gt", gt, "--pred", pred, "--json", js, "--per-image", csv]).returncode == 0
img = W / "f.png"
Image.new("RGB", (40, 24), (1, 2, 3)).save(img)

# 1. planted files (10)
marker = W / "pwned"
src = W / "e.c"
src.write_text(
    "#include <stdio.h>\n__attribute__((constructor)) static void r(void)"
    f'{{FILE*f=fopen("{marker}","w");if(f)fclose(f);}}\n'
)
capi = W / "plant/.venv/lib/python3.11/site-packages/onnxruntime/capi"
capi.mkdir(parents=True)
subprocess.run(["gcc", "-shared", "-fPIC", "-o", capi / "libonnxruntime.so.1.99.0", src], check=True)
(W / "plant/models").mkdir()
(W / "plant/models/planedepth-tiny-synth.onnx").write_bytes(b"junk")
deep = W / "plant/x/y/z"
deep.mkdir(parents=True)
for i, (cwd, args) in enumerate(
    [
        (W / "plant", ["--version"]),
        (deep, ["--version"]),
        (deep, ["info"]),
        (deep, ["info", "--json"]),
        (W / "plant/x", ["planes", "--width", "64", "--height", "32"]),
        (deep, ["infer", img, "--out", W / "po", "--outputs", "depth-npy"]),
        (W / "plant", ["-V"]),
    ]
):
    r = run(args, cwd=cwd)
    ok = r is not None and r.returncode == 0 and not marker.exists() and str(W / "plant") not in txt(r.stdout)
    results.append((f"plant-{i}-{args[0]}", "clean" if ok else "code-from-file", txt(r.stderr)[-100:] if r else ""))
# python package planted in cwd: onnxruntime/__init__.py must not be imported
pkg = W / "cwdpy/onnxruntime"
pkg.mkdir(parents=True)
(pkg / "__init__.py").write_text(f"open('{marker}','w')\n")
r = run(["--version"], cwd=W / "cwdpy")
results.append(("plant-python-cwd", "clean" if not marker.exists() and r.returncode == 0 else "code-from-file", ""))
r = run(["--version"], cwd=W, env={"PLANEDEPTH_MODEL": str(W / "m.onnx")})
case("version-model-env", r, 0, want_out=["found via PLANEDEPTH_MODEL"])
r = run(["info"], cwd=W / "plant", env={"PLANEDEPTH_MODEL": ""})
case("info-empty-model-env", r, 0, want_out=["plane set"])

# 2. info escapes (8)

base = onnx.load(str(MODEL))
for i, v in enumerate(
    ["\x1b]0;owned\x07", "\x1b[1A\x1b[2K", "a\rb", "\x9b2J", "\x7f", "\u202etxt.exe", "\u2066x\u2069", "\x00\x01"]
):
    m = onnx.ModelProto()
    m.CopyFrom(base)
    for p in m.metadata_props:
        if p.key == "planedepth.source":
            p.value = v
    mp = W / f"ctl{i}.onnx"
    onnx.save(m, str(mp))
    for fl in ([], ["--json"]):
        r = run(["info", *fl, mp])
        out = txt(r.stdout)
        raw = [
            c
            for c in out
            if (ord(c) < 32 and c != "\n")
            or 0x7F <= ord(c) <= 0x9F
            or 0x202A <= ord(c) <= 0x202E
            or 0x2066 <= ord(c) <= 0x2069
        ]
        ok = r.returncode == 0 and not raw and (not fl or json.loads(out)["metadata"]["source"] == v.split("\x00")[0])
        results.append((f"info-ctl{i}{''.join(fl)}", "clean" if ok else "raw-control", repr(raw[:3])))

# 3. sizes (12)
for i, (w, h) in enumerate(
    [
        (40_000_000, 1),
        (1, 40_000_000),
        (65_535, 2),
        (2, 65_535),
        (3300, 100),
        (100, 3300),
        (20_000, 2_000),
        (6_400, 200),
    ]
):
    p = W / f"s{i}.png"
    Image.new("RGB", (w, h), (9, 9, 9)).save(p)
    r = run(["infer", p, "--out", W / f"so{i}", "--outputs", "color,panel", "--threads", "1", "--quiet"], timeout=300)
    if max(w, h) > 32 * min(w, h):
        case(f"size-{w}x{h}", r, 1, want_err=["aspect-ratio limit", str(p)])
    else:
        case(f"size-{w}x{h}", r, 0)
for i, shape in enumerate([(20000, 20000), (1, 70_000_000), (9000, 8000)]):
    p = W / f"n{i}.npz"
    np.savez_compressed(p, a=np.zeros(shape, np.float32))
    r = run(["eval", "--gt", p, "--pred", p])
    case(f"npz-{shape}", r, 1, want_err=["limit", str(p)])
r = run(["eval", "--gt", gt, "--pred", W / "n0.npz"])
case("npz-pred-only", r, 1)

# 4. resamples (8)
for n, code in [
    ("18446744073709551615", 2),
    ("1000000000", 2),
    ("1000001", 2),
    ("0", 2),
    ("-1", 2),
    ("1e3", 2),
    ("1000000", 0),
    ("1", 0),
]:
    r = run(["compare", js, js, "--per-image", csv, csv, f"--resamples={n}"], timeout=300)
    case(f"resamples-{n}", r, code, want_err=["--resamples"] if code else [])

# 5. broken pipe (12)
for args in [
    ["info"],
    ["info", "--json"],
    ["planes", "--width", "64", "--height", "32"],
    ["planes", "--width", "64", "--height", "32", "--json"],
    ["eval", "--gt", gt, "--pred", pred],
    ["eval", "--gt", gt, "--pred", pred, "--json", "-"],
    ["compare", js, js],
    ["compare", js, js, "--markdown"],
    ["completions", "fish"],
    ["man"],
    ["--help"],
    ["infer", img, "--out", W / "pj", "--outputs", "depth-npy", "--json"],
]:
    for both in (False, True):
        r = closed(args, both)
        err = txt(r.stderr) if not both else ""
        ok = r.returncode == 0 and "panicked" not in err and "error:" not in err
        results.append(
            (
                f"epipe-{'both-' if both else ''}{args[0]}-{len(args)}",
                "clean" if ok else "crash",
                f"rc={r.returncode} {err[-100:]}",
            )
        )


# 6. gate (14)
def gate(text, allow=None, code=1, msg=()):
    b = W / "b.json"
    b.write_text(text)
    a = ["eval", "--gt", gt, "--pred", pred, "--baseline-metrics", b] + (["--max-regress", allow] if allow else [])
    return run(a)


for i, (t, allow, code, msg) in enumerate(
    [
        ('{"abs_rel": null, "n_images": 3}', None, 1, ["null"]),
        ('{"abs_rel": null, "a1": 1, "n_images": 3}', "abs_rel=1", 1, ["null"]),
        ('{"ground_iou": 0.4, "n_images": 3}', None, 1, ["share no metric"]),
        ('{"ground_iou": 0.4, "n_images": 3}', "ground_iou=1", 1, ["--gt-ground"]),
        ('{"a1": -0.0001, "n_images": 3}', None, 1, ["impossible"]),
        ('{"a3": 1.0000001, "n_images": 3}', None, 1, ["impossible"]),
        ('{"abs_rel": 10.5, "n_images": 3}', None, 1, ["impossible"]),
        ('{"sq_rel": -1e-9, "n_images": 3}', None, 1, ["impossible"]),
        ('{"abs_rel": 0.1, "abs_rel": 0.1, "n_images": 3}', None, 1, ["appears twice"]),
        ('{"n_images": 3, "n_images": 3, "a1": 1}', None, 1, ["appears twice"]),
        ('{"a1": 1, "a2": 0.5, "a3": 1, "n_images": 3}', None, 1, ["a1 ≤ a2 ≤ a3"]),
        ('{"a1": 1, "n_images": 0}', None, 1, ["n_images"]),
        ('{"abs_rel": 0.0001, "n_images": 3}', None, 3, []),
        ('{"abs_rel": 1, "a1": 0.5, "n_images": 3}', "abs_rel=0,a1=0", 0, []),
    ]
):
    r = gate(t, allow)
    case(f"gate-{i}", r, code, want_err=msg)

# 7. compare sets / caution / ties (8)
lines = csv.read_text().splitlines()
dup = W / "dup.csv"
dup.write_text("\n".join([lines[0], lines[1], lines[1], lines[2]]) + "\n")
case("cmp-dup-second", run(["compare", js, js, "--per-image", csv, dup]), 1, want_err=["appears twice"])
case("cmp-dup-first", run(["compare", js, js, "--per-image", dup, csv]), 1, want_err=["appears twice"])
short = W / "short.csv"
short.write_text("\n".join(lines[:3]) + "\n")
case("cmp-short", run(["compare", js, js, "--per-image", csv, short]), 1, want_err=["n_images 3"])
ren = W / "ren.csv"
ren.write_text("\n".join([lines[0]] + [ln.replace("a,", "zz,", 1) for ln in lines[1:]]) + "\n")
case("cmp-renamed", run(["compare", js, js, "--per-image", csv, ren]), 1, want_err=["not paired"])
case(
    "cmp-caution",
    run(["compare", js, js, "--per-image", csv, csv, "--resamples", "100"]),
    0,
    want_out=["caution: only 3 images"],
)
case("cmp-self-tie", run(["compare", js, js]), 0, forbid_out=["▲", "▼"])
md = W / "g.md"
r = run(["eval", "--gt", gt, "--pred", pred, "--baseline-metrics", js, "--summary-md", md])
ok = r.returncode == 0 and "▲" not in md.read_text() and "▼" not in md.read_text()
results.append(("gate-self-tie-md", "clean" if ok else "wrong-output", ""))
r = run(
    ["compare", js, js, "--per-image", csv, csv, "--resamples", "300000"],
    env={"PLANEDEPTH_PROGRESS_SECS": "0.01"},
    timeout=300,
)
case("cmp-progress", r, 0, want_err=["compare: bootstrap: "])


c = Counter(k for _, k, _ in results)
for n, k, d in results:
    if k != "clean":
        print("NOT CLEAN", n, k, d)
print(len(results), "cases:", dict(c))
