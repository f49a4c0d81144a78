//! `planedepth --version`, `planedepth completions SHELL` and `planedepth man`: what an
//! installed binary offers a shell.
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

#[test]
fn version_names_the_crate_and_the_runtime() {
    let v = env!("CARGO_PKG_VERSION");
    cmd()
        .arg("--version")
        .assert()
        .success()
        .stdout(contains(format!("planedepth {v}, ONNX Runtime 1.")).and(contains("found via")));
    // A runtime that cannot be loaded is named in the same line, not an error.
    let d = tempfile::tempdir().unwrap();
    let not_a_lib = d.path().join("libonnxruntime.so");
    std::fs::write(&not_a_lib, b"no").unwrap();
    cmd()
        .env("ORT_DYLIB_PATH", &not_a_lib)
        .arg("-V")
        .assert()
        .success()
        .stdout(
            contains(format!("planedepth {v}, ONNX Runtime: cannot be loaded"))
                .and(contains("libonnxruntime.so")),
        );
}

#[test]
fn completions_and_man_page_come_from_the_flags() {
    for (shell, marker) in [
        ("bash", "complete -F"),
        ("zsh", "#compdef planedepth"),
        ("fish", "complete -c planedepth"),
    ] {
        cmd()
            .args(["completions", shell])
            .assert()
            .success()
            .stdout(contains(marker).and(contains("depth-range")));
    }
    cmd()
        .args(["completions", "tcsh"])
        .assert()
        .code(2)
        .stderr(contains("invalid value 'tcsh'"));
    cmd()
        .arg("man")
        .assert()
        .success()
        .stdout(contains(".TH planedepth").and(contains("infer")));
}
