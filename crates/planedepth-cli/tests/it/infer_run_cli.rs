//! `planedepth infer` / `info` runs of the bundled model: the once-per-run warnings and
//! `--quiet`, the record that keeps resume from reusing stale outputs, the plain progress line
//! when stderr is not a terminal, and the `--json` summaries.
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
    c.current_dir(repo())
        .env_remove("ORT_DYLIB_PATH")
        .env_remove("PLANEDEPTH_MODEL");
    c
}

fn stderr_of(c: &mut Command) -> (bool, String, String) {
    let o = c.output().unwrap();
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn square_pngs(dir: &Path, n: usize) {
    std::fs::create_dir_all(dir).unwrap();
    for i in 0..n {
        image::RgbImage::from_pixel(40, 40, image::Rgb([30 * i as u8, 90, 60]))
            .save(dir.join(format!("sq{i}.png")))
            .unwrap();
    }
}

#[test]
fn warnings_come_once_and_quiet_silences_them() {
    let d = tempfile::tempdir().unwrap();
    let frames = d.path().join("frames");
    square_pngs(&frames, 3);
    let run = |extra: &[&str], out: &str| {
        let mut c = cmd();
        c.arg("infer")
            .arg(&frames)
            .arg("--out")
            .arg(d.path().join(out))
            .args(["--outputs", "depth-npy", "--threads", "1"])
            .args(extra);
        stderr_of(&mut c)
    };
    let (ok, _, err) = run(&[], "a");
    assert!(ok, "{err}");
    for what in [
        "trained on synthetic frames only",
        "aspect 1.00) but the model takes 192x64",
        "metric scale rests on the KITTI focal-length default",
        // The end-of-run summaries of the per-frame warnings.
        "3 frames were squashed to the model's aspect 3.00",
        "3 frames that are not KITTI-shaped have metres from the KITTI focal-length default",
    ] {
        assert_eq!(err.matches(what).count(), 1, "{what} once in:\n{err}");
    }
    // Given intrinsics, metres no longer rest on the default.
    let (ok, _, err) = run(&["--intrinsics", "50,50,20,20"], "b");
    assert!(ok && !err.contains("KITTI focal-length default"), "{err}");
    let (ok, _, err) = run(&["--quiet"], "c");
    assert!(ok && !err.contains("warning"), "{err}");
    assert!(err.contains("done 3"), "the summary stays: {err}");
}

#[test]
fn resume_refuses_outputs_made_with_other_settings() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("out");
    let run = |extra: &[&str]| {
        let mut c = cmd();
        c.args([
            "infer",
            "examples/synth_0000.png",
            "--outputs",
            "depth-npy",
            "-q",
        ])
        .arg("--out")
        .arg(&out)
        .args(extra);
        stderr_of(&mut c)
    };
    let (ok, _, err) = run(&[]);
    assert!(ok && err.contains("done 1, skipped 0"), "{err}");
    let record = std::fs::read_to_string(out.join(".planedepth-infer.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&record).unwrap();
    assert_eq!(v["format"], 2);
    let sets = v["sets"].as_object().unwrap();
    assert_eq!(sets.len(), 1, "{record}");
    let set = sets.values().next().unwrap();
    assert_eq!(set["model_fnv1a64"].as_str().unwrap().len(), 16);
    let id = sets.keys().next().unwrap();
    assert_eq!(
        v["files"]["synth_0000_depth.npy"].as_str(),
        Some(id.as_str())
    );
    let (ok, _, err) = run(&[]);
    assert!(
        ok && err.contains("done 0, skipped 1"),
        "same settings resume: {err}"
    );
    let depth = out.join("synth_0000_depth.npy");
    let before = std::fs::read(&depth).unwrap();
    let (ok, _, err) = run(&["--post-process", "plain"]);
    assert!(!ok, "{err}");
    assert!(
        err.contains("made with other settings (--post-process: none -> plain)")
            && err.contains("--overwrite"),
        "{err}"
    );
    assert_eq!(std::fs::read(&depth).unwrap(), before, "nothing rewritten");
    let (ok, _, err) = run(&["--post-process", "plain", "--overwrite"]);
    assert!(ok && err.contains("done 1, skipped 0"), "{err}");
    assert_ne!(std::fs::read(&depth).unwrap(), before);
    let (ok, _, err) = run(&["--post-process", "plain"]);
    assert!(
        ok && err.contains("skipped 1"),
        "the record follows --overwrite: {err}"
    );
    // Outputs without any record are not trusted either.
    std::fs::remove_file(out.join(".planedepth-infer.json")).unwrap();
    let (ok, _, err) = run(&["--post-process", "plain"]);
    assert!(!ok && err.contains("no record of what made them"), "{err}");
}

#[test]
fn progress_lines_without_a_terminal_and_json_summaries() {
    let d = tempfile::tempdir().unwrap();
    let mut c = cmd();
    c.env("PLANEDEPTH_PROGRESS_SECS", "0.02")
        .args([
            "infer",
            "examples/",
            "--outputs",
            "depth-npy,ground",
            "--json",
        ])
        .args(["--threads", "1", "--batch", "1"])
        .arg("--out")
        .arg(d.path().join("o"));
    let (ok, out, err) = stderr_of(&mut c);
    assert!(ok, "{err}");
    assert!(err.contains("infer: ") && err.contains("/s, eta "), "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["done"], 4);
    assert_eq!(v["failed"], 0);
    assert_eq!(v["outputs"], serde_json::json!(["depth-npy", "ground"]));

    cmd()
        .arg("info")
        .assert()
        .success()
        .stdout(contains("disparities 0.6..90 px at width 192").and(contains("0.60000").not()));
    let (ok, out, err) = stderr_of(cmd().args(["info", "--json"]));
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["plane_set"]["n_planes"], 63);
    assert_eq!(v["planes"][0]["kind"], "vertical");
    assert!(v["planes"][0]["disparity_px"].as_f64().unwrap() > 0.0);
    assert_eq!(v["planes"][62]["kind"], "ground");
    assert_eq!(v["metadata"]["config"], "tiny");
}
