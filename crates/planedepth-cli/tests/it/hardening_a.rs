//! Issue 29, the CLI side of "no code from files", "no crash on a small file", the broken
//! pipe and "no gate that passes on nothing": where ONNX Runtime and the default model come
//! from (never the working directory's parents), a quiet exit on a closed stdout for every
//! subcommand that writes there, and the gate and `compare` refusing documents that would
//! let them pass on nothing.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Output, Stdio};

use assert_cmd::Command;
use planedepth_io::npy::encode_f32;
use predicates::prelude::*;
use predicates::str::contains;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn bin() -> PathBuf {
    assert_cmd::cargo::cargo_bin("planedepth")
}

fn cmd() -> Command {
    let mut c = Command::cargo_bin("planedepth").unwrap();
    c.current_dir(repo())
        .env_remove("ORT_DYLIB_PATH")
        .env_remove("PLANEDEPTH_MODEL");
    c
}

/// The write end of a pipe whose reader has gone: the stdin of a `true` that has exited
/// (every write fails with EPIPE, as under `| head -1` once head has gone).
fn dead_pipe() -> std::os::fd::OwnedFd {
    let mut reader = std::process::Command::new("true")
        .stdin(Stdio::piped())
        .spawn()
        .unwrap();
    let writer = reader.stdin.take().unwrap();
    reader.wait().unwrap();
    std::os::fd::OwnedFd::from(writer)
}

/// Runs `planedepth ARGS` with stdout a [`dead_pipe`].
fn with_closed_stdout(args: &[&str]) -> Output {
    let writer = dead_pipe();
    std::process::Command::new(bin())
        .args(args)
        .current_dir(repo())
        .env_remove("ORT_DYLIB_PATH")
        .stdout(writer)
        .stderr(Stdio::piped())
        .output()
        .unwrap()
}

fn assert_quiet_epipe(args: &[&str], code: i32) {
    let out = with_closed_stdout(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(code), "{args:?}: {err}");
    for bad in ["panicked", "Broken pipe", "RUST_BACKTRACE"] {
        assert!(!err.contains(bad), "{args:?}: {err}");
    }
    // A success says nothing of the pipe; a gate failure (exit 3) keeps its own message.
    assert!(code != 0 || !err.contains("error:"), "{args:?}: {err}");
}

const H: usize = 20;
const W: usize = 30;

/// Ground truth and predictions of two images (as eval_gate_cli's fixture).
fn fixture(root: &Path) -> (PathBuf, PathBuf) {
    let (gt, pred) = (root.join("gt"), root.join("pred"));
    fs::create_dir_all(&gt).unwrap();
    fs::create_dir_all(&pred).unwrap();
    let g: Vec<f32> = (0..H * W)
        .map(|i| if i / W >= H / 2 { 10.0 } else { 0.0 })
        .collect();
    for (name, p) in [("a", 11.0f32), ("b", 10.3)] {
        fs::write(
            gt.join(format!("{name}.npy")),
            encode_f32(&[H, W], &g).unwrap(),
        )
        .unwrap();
        fs::write(
            pred.join(format!("{name}.npy")),
            encode_f32(&[H, W], &vec![p; H * W]).unwrap(),
        )
        .unwrap();
    }
    (gt, pred)
}

fn eval(gt: &Path, pred: &Path) -> Command {
    let mut c = cmd();
    c.arg("eval").arg("--gt").arg(gt).arg("--pred").arg(pred);
    c
}

/// The run's `--json` and `--per-image` files.
fn run_files(d: &Path) -> (PathBuf, PathBuf, PathBuf, PathBuf) {
    let (gt, pred) = fixture(d);
    let (js, csv) = (d.join("run.json"), d.join("run.csv"));
    eval(&gt, &pred)
        .arg("--json")
        .arg(&js)
        .arg("--per-image")
        .arg(&csv)
        .assert()
        .success();
    (gt, pred, js, csv)
}

#[test]
fn a_closed_stdout_ends_every_subcommand_quietly() {
    let d = tempfile::tempdir().unwrap();
    let (gt, pred, js, csv) = run_files(d.path());
    let (gt, pred, js, csv) = (
        gt.to_str().unwrap(),
        pred.to_str().unwrap(),
        js.to_str().unwrap(),
        csv.to_str().unwrap(),
    );
    let img = d.path().join("f.png");
    image::RgbImage::from_pixel(8, 6, image::Rgb([10, 20, 30]))
        .save(&img)
        .unwrap();
    let out = d.path().join("out");
    let (img, out) = (img.to_str().unwrap(), out.to_str().unwrap());
    let cases: [&[&str]; 15] = [
        &["info"],
        &["info", "--json"],
        &["planes", "--width", "640", "--height", "192"],
        &["planes", "--width", "640", "--height", "192", "--json"],
        &["eval", "--gt", gt, "--pred", pred],
        &["eval", "--gt", gt, "--pred", pred, "--json", "-"],
        &["compare", js, js],
        &["compare", js, js, "--markdown"],
        &[
            "compare",
            js,
            js,
            "--per-image",
            csv,
            csv,
            "--resamples",
            "50",
        ],
        &["completions", "bash"],
        &["man"],
        &["--version"],
        &["--help"],
        &["infer", "--help"],
        &[
            "infer",
            img,
            "--out",
            out,
            "--outputs",
            "depth-npy",
            "--json",
        ],
    ];
    for args in cases {
        assert_quiet_epipe(args, 0);
    }
    // The files are still written and the gate still decides the exit code.
    let bad = d.path().join("better.json");
    fs::write(&bad, r#"{"abs_rel": 0.001, "a1": 1.0, "n_images": 2}"#).unwrap();
    let bad = bad.to_str().unwrap();
    let per = d.path().join("per.csv");
    let per_s = per.to_str().unwrap();
    assert_quiet_epipe(
        &[
            "eval",
            "--gt",
            gt,
            "--pred",
            pred,
            "--json",
            "-",
            "--baseline-metrics",
            bad,
            "--per-image",
            per_s,
        ],
        3,
    );
    assert!(per.is_file());
}

/// Runs `planedepth ARGS` with stdout and stderr one pipe whose reader is gone
/// (`2>&1 | head -1`).
fn with_both_closed(args: &[&str]) -> std::process::ExitStatus {
    let writer = dead_pipe();
    let err = writer.try_clone().unwrap();
    std::process::Command::new(bin())
        .args(args)
        .current_dir(repo())
        .env_remove("ORT_DYLIB_PATH")
        .stdout(writer)
        .stderr(err)
        .status()
        .unwrap()
}

#[test]
fn a_closed_stderr_is_no_panic_either() {
    let d = tempfile::tempdir().unwrap();
    let (gt, pred, _, _) = run_files(d.path());
    let (gt, pred) = (gt.to_str().unwrap(), pred.to_str().unwrap());
    let img = d.path().join("f.png");
    image::RgbImage::from_pixel(8, 6, image::Rgb([10, 20, 30]))
        .save(&img)
        .unwrap();
    let out = d.path().join("out");
    let (img_s, out_s) = (img.to_str().unwrap(), out.to_str().unwrap());
    let s = with_both_closed(&["infer", img_s, "--out", out_s, "--outputs", "depth-npy"]);
    assert_eq!(s.code(), Some(0));
    assert!(out.join("f_depth.npy").is_file());
    let base = write(d.path(), "b.json", r#"{"abs_rel": 0.0001, "n_images": 2}"#);
    let base = base.to_str().unwrap();
    let s = with_both_closed(&[
        "eval",
        "--gt",
        gt,
        "--pred",
        pred,
        "--json",
        "-",
        "--baseline-metrics",
        base,
    ]);
    assert_eq!(s.code(), Some(3), "the gate decides, not the pipe");
    // An error is still exit 1 (its message lost with the pipe, never a panic's 101).
    let s = with_both_closed(&["eval", "--gt", gt, "--pred", "/nonexistent"]);
    assert_eq!(s.code(), Some(1));
}

/// A `.venv` with a fake `libonnxruntime.so` and a `models/` folder with a fake default model,
/// planted in `root`.
fn plant(root: &Path) -> PathBuf {
    let capi = root.join(".venv/lib/python3.99/site-packages/onnxruntime/capi");
    fs::create_dir_all(&capi).unwrap();
    fs::write(capi.join("libonnxruntime.so.9.9.9"), b"planted").unwrap();
    fs::create_dir_all(root.join("models")).unwrap();
    fs::write(root.join("models/planedepth-tiny-synth.onnx"), b"planted").unwrap();
    root.join("a/b")
}

#[test]
fn the_working_directory_and_its_parents_are_never_searched() {
    let d = tempfile::tempdir().unwrap();
    let deep = plant(d.path());
    fs::create_dir_all(&deep).unwrap();
    for cwd in [d.path(), &deep] {
        let out = Command::cargo_bin("planedepth")
            .unwrap()
            .current_dir(cwd)
            .env_remove("ORT_DYLIB_PATH")
            .env_remove("PLANEDEPTH_MODEL")
            .arg("--version")
            .assert()
            .success()
            .get_output()
            .stdout
            .clone();
        let text = String::from_utf8_lossy(&out);
        assert!(!text.contains(&*d.path().to_string_lossy()), "{text}");
        assert!(!text.contains("9.9.9"), "{text}");
        // The rule that found each is named.
        assert!(
            text.contains("found via the build workspace's .venv"),
            "{text}"
        );
        assert!(
            text.contains("default model") && text.contains("found via the build workspace"),
            "{text}"
        );
        // `info` without --model opens the build's model, not the planted one.
        Command::cargo_bin("planedepth")
            .unwrap()
            .current_dir(cwd)
            .env_remove("ORT_DYLIB_PATH")
            .env_remove("PLANEDEPTH_MODEL")
            .arg("info")
            .assert()
            .success()
            .stdout(contains("plane set:").and(contains(&*d.path().to_string_lossy()).not()));
    }
    // PLANEDEPTH_MODEL is a rule the user chose, and --version says so.
    cmd()
        .env(
            "PLANEDEPTH_MODEL",
            d.path().join("models/planedepth-tiny-synth.onnx"),
        )
        .arg("--version")
        .assert()
        .success()
        .stdout(contains("found via PLANEDEPTH_MODEL"));
}

fn write(d: &Path, name: &str, text: &str) -> PathBuf {
    let p = d.join(name);
    fs::write(&p, text).unwrap();
    p
}

#[test]
fn a_gate_never_passes_on_nothing() {
    let d = tempfile::tempdir().unwrap();
    let (gt, pred, _, _) = run_files(d.path());
    let gate = |base: &Path, allow: Option<&str>| {
        let mut c = eval(&gt, &pred);
        c.arg("--baseline-metrics").arg(base);
        if let Some(a) = allow {
            c.args(["--max-regress", a]);
        }
        c.assert()
    };
    let cases: [(&str, Option<&str>, &str); 9] = [
        (
            r#"{"abs_rel": null, "a1": null, "n_images": 2}"#,
            Some("abs_rel=0.01"),
            "holds `null` for it",
        ),
        (
            r#"{"abs_rel": null, "a1": null, "n_images": 2}"#,
            None,
            "every metric is null",
        ),
        (
            r#"{"ground_iou": 0.5, "n_images": 2}"#,
            None,
            "share no metric",
        ),
        (
            r#"{"abs_rel": 0.1, "a1": -1, "n_images": 2}"#,
            None,
            "`a1` = -1 is impossible",
        ),
        (
            r#"{"abs_rel": 100, "a1": 0.9, "n_images": 2}"#,
            None,
            "`abs_rel` = 100 is impossible",
        ),
        (
            r#"{"abs_rel": 9, "a1": 0.9, "n_images": 2, "abs_rel": 0.1}"#,
            None,
            "the key `abs_rel` appears twice",
        ),
        (
            r#"{"abs_rel": 0.1, "a1": 0.95, "a2": 0.9, "n_images": 2}"#,
            None,
            "a1 ≤ a2 ≤ a3",
        ),
        (
            r#"{"abs_rel": 0.1, "n_images": 0}"#,
            None,
            "`n_images` is 0",
        ),
        (
            r#"{"abs_rel": 0.1, "rmse": 1e400, "n_images": 2}"#,
            None,
            "not valid JSON",
        ),
    ];
    for (k, (text, allow, msg)) in cases.iter().enumerate() {
        let base = write(d.path(), &format!("base{k}.json"), text);
        gate(&base, *allow)
            .code(1)
            .stderr(contains(*msg).and(contains(&*base.to_string_lossy())));
    }
    // A null beside a named metric the baseline holds is fine: only named metrics count.
    let base = write(
        d.path(),
        "mixed.json",
        r#"{"abs_rel": 0.05, "ground_roughness": null, "n_images": 2}"#,
    );
    gate(&base, Some("abs_rel=0.02"))
        .code(0)
        .stdout(contains("gate: PASS (1 gated metrics"));
}

#[test]
fn a_run_compared_with_itself_is_exactly_equal() {
    let d = tempfile::tempdir().unwrap();
    let (gt, pred, js, _) = run_files(d.path());
    let md = d.path().join("gate.md");
    eval(&gt, &pred)
        .arg("--baseline-metrics")
        .arg(&js)
        .arg("--summary-md")
        .arg(&md)
        .assert()
        .success();
    let text = fs::read_to_string(&md).unwrap();
    assert!(!text.contains('▲') && !text.contains('▼'), "{text}");
    assert!(text.contains("= 0.0000"), "{text}");
    let out = cmd()
        .arg("compare")
        .arg(&js)
        .arg(&js)
        .assert()
        .success()
        .get_output()
        .stdout
        .clone();
    let text = String::from_utf8_lossy(&out);
    assert!(!text.contains('▲') && !text.contains('▼'), "{text}");
}

#[test]
fn compare_checks_the_image_sets_and_bounds_its_work() {
    let d = tempfile::tempdir().unwrap();
    let (_, _, js, csv) = run_files(d.path());
    let text = fs::read_to_string(&csv).unwrap();
    let mut lines: Vec<&str> = text.lines().collect();
    // A duplicated image name (the set {a, a} hides that b is missing).
    let dup = lines[1].to_string();
    lines[2] = &dup;
    let dup_csv = write(d.path(), "dup.csv", &(lines.join("\n") + "\n"));
    cmd()
        .arg("compare")
        .arg(&js)
        .arg(&js)
        .arg("--per-image")
        .arg(&csv)
        .arg(&dup_csv)
        .assert()
        .code(1)
        .stderr(contains("appears twice").and(contains("dup.csv")));
    // A CSV of another run: its rows disagree with the JSON's n_images.
    let one = write(
        d.path(),
        "one.csv",
        &format!("{}\n{}\n", lines[0], lines[1]),
    );
    cmd()
        .arg("compare")
        .arg(&js)
        .arg(&js)
        .arg("--per-image")
        .arg(&csv)
        .arg(&one)
        .assert()
        .code(1)
        .stderr(contains("one.csv holds 1 images").and(contains("n_images 2")));
    // --resamples is bounded by a value parser (exit 2, naming the limit).
    for n in ["18446744073709551615", "1000000000", "1000001", "0", "-1"] {
        cmd()
            .arg("compare")
            .arg(&js)
            .arg(&js)
            .arg(format!("--resamples={n}"))
            .assert()
            .code(2)
            .stderr(contains("--resamples"));
    }
    // Two images: a caution beside the interval; a slow bootstrap reports progress.
    cmd()
        .env("PLANEDEPTH_PROGRESS_SECS", "0.000001")
        .arg("compare")
        .arg(&js)
        .arg(&js)
        .arg("--per-image")
        .arg(&csv)
        .arg(&csv)
        .args(["--resamples", "1000"])
        .assert()
        .success()
        .stdout(contains("caution: only 2 images per run (fewer than 30)"))
        .stderr(contains("compare: bootstrap: ").and(contains("warning: only 2 images")));
}
