//! `planedepth infer` / `planedepth info` from the command line: flag and set-up errors (clear
//! message, exit code 1 or 2, no panic, nothing written) and a run of the bundled default
//! model on the bundled examples. The numeric contract (parity with torch, every output
//! re-read) lives in tests/test_infer_parity.py and tests/test_infer_inputs.py.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use assert_cmd::Command;
use predicates::prelude::*;
use predicates::str::contains;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn cmd() -> Command {
    let mut c = Command::cargo_bin("planedepth").unwrap();
    c.current_dir(repo()).env_remove("ORT_DYLIB_PATH");
    c
}

fn tiny_png(dir: &Path) -> PathBuf {
    let p = dir.join("f.png");
    image::RgbImage::from_pixel(8, 6, image::Rgb([10, 20, 30]))
        .save(&p)
        .unwrap();
    p
}

#[test]
fn flag_errors_are_clear_and_write_nothing() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("out");
    let img = tiny_png(d.path());
    let img = img.to_str().unwrap();
    let o = out.to_str().unwrap();
    // Every flag error is a usage error (exit 2) naming the flag; a run-time error is 1.
    let cases: [(&[&str], &str, i32); 12] = [
        (&["infer", "--out", o], "no input images", 1),
        (
            &["infer", img, "--out", o, "--outputs", "depth-npy,mesh"],
            "invalid value 'mesh' for '--outputs",
            2,
        ),
        (&["infer", img, "--out", o, "--outputs", ""], "--outputs", 2),
        (
            &["infer", img, "--out", o, "--batch", "0"],
            "invalid value '0' for '--batch <BATCH>': must be at least 1",
            2,
        ),
        (
            &["infer", img, "--out", o, "--threads", "0"],
            "--threads",
            2,
        ),
        (
            &["infer", img, "--out", o, "--intrinsics", "1,2,3"],
            "expected four numbers",
            2,
        ),
        (
            &["infer", img, "--out", o, "--intrinsics", "0,2,3,4"],
            "fx = 0.0 is not in [0.001, 10000000.0] pixels",
            2,
        ),
        (
            &["infer", img, "--out", o, "--intrinsics", "1,1e-300,3,4"],
            "fy = 1e-300 is not in",
            2,
        ),
        (
            &["infer", img, "--out", o, "--intrinsics", "1,2,3,-1e300"],
            "cy = -1e300 is not in",
            2,
        ),
        (
            &["infer", img, "--out", o, "--threads", "257"],
            "must be at most 256, got 257",
            2,
        ),
        (
            &["infer", img, "--out", o, "--post-process", "mean"],
            "[possible values: none, plain, edge]",
            2,
        ),
        (
            &["infer", img, "--out", o, "--shard", "4/4"],
            "0 <= K < N",
            2,
        ),
    ];
    for (args, msg, code) in cases {
        cmd()
            .args(args)
            .assert()
            .code(code)
            .stderr(contains(msg).and(contains("panicked").not()));
    }
    assert!(!out.exists());
}

#[test]
fn missing_runtime_or_model_is_an_error_not_a_panic() {
    let d = tempfile::tempdir().unwrap();
    let img = tiny_png(d.path());
    let fake_model = d.path().join("m.onnx");
    std::fs::write(&fake_model, b"not onnx").unwrap();
    let out = d.path().join("out");
    cmd()
        .arg("infer")
        .arg(&img)
        .arg("--out")
        .arg(&out)
        .arg("--model")
        .arg(d.path().join("absent.onnx"))
        .assert()
        .code(1)
        .stderr(contains("absent.onnx: No such file or directory"));
    cmd()
        .arg("infer")
        .arg(&img)
        .arg("--out")
        .arg(&out)
        .arg("--model")
        .arg(&fake_model)
        .arg("--ort-lib")
        .arg(d.path().join("libnothing.so"))
        .assert()
        .code(1)
        .stderr(contains("libnothing.so (from --ort-lib) does not exist"));
    // A file that is not a shared library, through the environment variable.
    cmd()
        .env("ORT_DYLIB_PATH", &img)
        .arg("info")
        .arg(&fake_model)
        .assert()
        .code(1)
        .stderr(contains("cannot load ONNX Runtime from").and(contains("panicked").not()));
    // A real runtime but a file that is not a model.
    cmd()
        .arg("info")
        .arg(&fake_model)
        .assert()
        .code(1)
        .stderr(contains("cannot open model").and(contains("m.onnx")));
    assert!(!out.exists());
}

#[test]
fn bundled_model_runs_on_the_examples() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("demo");
    cmd()
        .args(["info"])
        .assert()
        .success()
        .stdout(contains("planedepth-tiny-synth.onnx").and(contains("plane set: 63 planes")));
    cmd()
        .arg("infer")
        .arg("examples/")
        .arg("--out")
        .arg(&out)
        .args(["--outputs", "depth-png,ground,bev", "--threads", "2"])
        .assert()
        .success()
        .stderr(contains("failed 0").and(contains("images/s")));
    let n_examples = std::fs::read_dir(repo().join("examples"))
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .path()
                .extension()
                .is_some_and(|x| x == "png")
        })
        .count();
    assert!(n_examples >= 3);
    let written = std::fs::read_dir(&out)
        .unwrap()
        .filter(|e| {
            !e.as_ref()
                .unwrap()
                .file_name()
                .to_string_lossy()
                .starts_with('.')
        })
        .count();
    assert_eq!(written, 3 * n_examples);
    let depth = image::open(
        std::fs::read_dir(&out)
            .unwrap()
            .find_map(|e| {
                let p = e.unwrap().path();
                p.to_string_lossy().ends_with("_depth.png").then_some(p)
            })
            .unwrap(),
    )
    .unwrap();
    assert_eq!(depth.color(), image::ColorType::L16);
}
