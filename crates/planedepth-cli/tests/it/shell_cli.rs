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

#[test]
fn man_has_a_page_per_subcommand() {
    // The top page promises planedepth-infer(1) under SEE ALSO; `man infer` prints it.
    cmd()
        .arg("man")
        .assert()
        .success()
        .stdout(contains("planedepth\\-infer(1)"));
    cmd().args(["man", "infer"]).assert().success().stdout(
        contains(".TH planedepth-infer 1")
            .and(contains("depth\\-range"))
            .and(contains(".TH planedepth 1").not()),
    );
    cmd()
        .args(["man", "export-gt"])
        .assert()
        .success()
        .stdout(contains(".TH planedepth-export-gt 1"));
    // An unknown subcommand is a usage error that lists the valid ones.
    cmd().args(["man", "infre"]).assert().code(2).stderr(
        contains("invalid value 'infre'")
            .and(contains("infer"))
            .and(contains("export-gt")),
    );
    // --out writes every page, refuses to replace them, and replaces them with --overwrite.
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("man/man1");
    cmd().args(["man", "--out"]).arg(&out).assert().success();
    let mut names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names.len(), 9, "{names:?}");
    assert!(names.contains(&"planedepth.1".to_string()));
    assert!(names.contains(&"planedepth-infer.1".to_string()));
    let infer = std::fs::read(out.join("planedepth-infer.1")).unwrap();
    let printed = cmd().args(["man", "infer"]).output().unwrap().stdout;
    assert_eq!(infer, printed);
    std::fs::write(out.join("planedepth-eval.1"), b"mine").unwrap();
    cmd()
        .args(["man", "--out"])
        .arg(&out)
        .assert()
        .code(1)
        .stderr(contains("already exists").and(contains("--overwrite")));
    assert_eq!(
        std::fs::read(out.join("planedepth-eval.1")).unwrap(),
        b"mine"
    );
    cmd()
        .args(["man", "--overwrite", "--out"])
        .arg(&out)
        .assert()
        .success();
    assert_ne!(
        std::fs::read(out.join("planedepth-eval.1")).unwrap(),
        b"mine"
    );
}
