//! `planedepth planes`: JSON contract, crop rectification, table output and bad input.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use assert_cmd::Command;
use predicates::str::contains;
use serde_json::Value;

fn planes(args: &[&str]) -> Value {
    let out = Command::cargo_bin("planedepth")
        .unwrap()
        .arg("planes")
        .args(args)
        .arg("--json")
        .assert()
        .success()
        .get_output()
        .stdout
        .clone();
    serde_json::from_slice(&out).unwrap()
}

fn nums(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

#[test]
fn full_image_json_contract() {
    let v = planes(&["--width", "640", "--height", "192"]);
    let d = nums(&v["vertical_disparity_px"]);
    let z = nums(&v["vertical_depth_m"]);
    assert_eq!((d.len(), z.len()), (49, 49));
    assert!((d[0] - 300.0).abs() < 1e-9 && (d[48] - 2.0).abs() < 1e-9);
    // 0.54·0.58·640/d: 0.668 m … 100.2 m
    assert!((z[0] - 0.54 * 0.58 * 640.0 / 300.0).abs() < 1e-9);
    assert!((z[48] - 100.224).abs() < 1e-9);
    let h = nums(&v["ground_height_m"]);
    assert_eq!(h.len(), 14);
    assert!((h[0] - 1.0).abs() < 1e-12 && (h[13] - 2.0).abs() < 1e-12);
    assert_eq!(nums(&v["ground_normal"]), vec![0.0, 1.0, 0.0]);
    assert_eq!(nums(&v["ground_distance"]), h);
    assert_eq!(
        nums(&v["rc"]),
        vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    );
    assert_eq!(v["fs"].as_f64(), Some(1.0));
}

#[test]
fn crop_rectifies_the_ground_plane() {
    let v = planes(&[
        "--width",
        "640",
        "--height",
        "192",
        "--crop-scale",
        "0.5",
        "--crop-x",
        "-0.2",
        "--crop-y",
        "0.3",
    ]);
    let rc = nums(&v["rc"]);
    assert!((rc[2] - 0.2 / (2.0 * 0.58)).abs() < 1e-12);
    assert!((rc[5] + 0.3 / (2.0 * 1.92)).abs() < 1e-12 && rc[8] == 0.5);
    let b: f64 = 0.3 / (2.0 * 1.92 * 0.5);
    let s = 1.0 / (1.0 + b * b).sqrt();
    let n = nums(&v["ground_normal"]);
    assert!((n[1] - s).abs() < 1e-12 && (n[2] - b * s).abs() < 1e-12 && n[0] == 0.0);
    let dist = nums(&v["ground_distance"]);
    assert!((dist[13] - 2.0 * s).abs() < 1e-12);
    // metric depth of a vertical plane doubles its net depth at fs = 0.5
    let z = nums(&v["vertical_depth_m"]);
    assert!((z[0] - 0.54 * 0.58 * 640.0 / 300.0 / 0.5).abs() < 1e-9);
}

#[test]
fn residual_file_shifts_planes() {
    let dir = tempfile::tempdir().unwrap();
    let mut r = vec![0.0f64; 63];
    r[0] = 0.5;
    r[49] = -0.25;
    let p = dir.path().join("res.json");
    std::fs::write(&p, serde_json::json!({ "residual": r }).to_string()).unwrap();
    let v = planes(&[
        "--width",
        "640",
        "--height",
        "192",
        "--residual",
        p.to_str().unwrap(),
    ]);
    let d = nums(&v["vertical_disparity_px"]);
    assert!((d[0] - 300.0 * (2.0f64 / 300.0).powf(0.5 / 48.0)).abs() < 1e-4);
    let h = nums(&v["ground_height_m"]);
    assert!((h[0] - (1.0 - 0.25 / 13.0)).abs() < 1e-6);
}

#[test]
fn table_output_and_bad_input() {
    Command::cargo_bin("planedepth")
        .unwrap()
        .args(["planes", "--width", "1280", "--height", "384"])
        .assert()
        .success()
        .stdout(contains("vertical planes (49)"))
        .stdout(contains("ground planes (14)"));
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, "[0.1, 0.2]").unwrap();
    Command::cargo_bin("planedepth")
        .unwrap()
        .args(["planes", "--width", "640", "--height", "192", "--residual"])
        .arg(&bad)
        .assert()
        .failure()
        .stderr(contains("bad.json"))
        .stderr(contains("2 values"));
    Command::cargo_bin("planedepth")
        .unwrap()
        .args(["planes", "--width", "0", "--height", "192"])
        .assert()
        .code(2)
        .stderr(contains("--width <WIDTH>': must be at least 1"));
    Command::cargo_bin("planedepth")
        .unwrap()
        .args([
            "planes",
            "--width",
            "640",
            "--height",
            "192",
            "--crop-scale",
            "-1",
        ])
        .assert()
        .failure()
        .stderr(contains("scale"));
}
