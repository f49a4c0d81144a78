//! `planedepth eval --baseline-metrics --max-regress --summary-md` and `planedepth compare`
//! from the command line: exit 0 within the allowances, 3 on a regression, 1/2 on bad
//! baselines or flags with nothing written, the summary markdown (snapshot), and compare's
//! table and bootstrap intervals.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::fs;
use std::path::{Path, PathBuf};

use assert_cmd::Command;
use planedepth_io::npy::encode_f32;
use predicates::str::contains;

const H: usize = 20;
const W: usize = 30;

/// GT 10 m in the lower half; predictions 11 m for `a` and 10 m for `b` (abs_rel 0.05,
/// a1 1, over 2 images of 243 pixels).
fn fixture(root: &Path, scale: f32) -> (PathBuf, PathBuf) {
    let (gt, pred) = (root.join("gt"), root.join(format!("pred{scale}")));
    fs::create_dir_all(&gt).unwrap();
    fs::create_dir_all(&pred).unwrap();
    let g: Vec<f32> = (0..H * W)
        .map(|i| if i / W >= H / 2 { 10.0 } else { 0.0 })
        .collect();
    for (name, p) in [("a", 11.0f32), ("b", 10.0)] {
        fs::write(
            gt.join(format!("{name}.npy")),
            encode_f32(&[H, W], &g).unwrap(),
        )
        .unwrap();
        fs::write(
            pred.join(format!("{name}.npy")),
            encode_f32(&[H, W], &vec![p * scale; H * W]).unwrap(),
        )
        .unwrap();
    }
    (gt, pred)
}

fn eval(gt: &Path, pred: &Path) -> Command {
    let mut c = Command::cargo_bin("planedepth").unwrap();
    c.arg("eval").arg("--gt").arg(gt).arg("--pred").arg(pred);
    c
}

fn write_json(p: &Path, v: serde_json::Value) -> PathBuf {
    fs::write(p, v.to_string()).unwrap();
    p.to_path_buf()
}

#[test]
fn gate_exits_0_within_and_3_on_a_regression() {
    let d = tempfile::tempdir().unwrap();
    let (gt, pred) = fixture(d.path(), 1.0);
    let run_js = d.path().join("run.json");
    eval(&gt, &pred)
        .arg("--json")
        .arg(&run_js)
        .assert()
        .success();
    // Against itself: every metric gated at 0, all equal.
    eval(&gt, &pred)
        .arg("--baseline-metrics")
        .arg(&run_js)
        .assert()
        .code(0)
        .stdout(contains(
            "gate: PASS (7 gated metrics within their allowance)",
        ));
    // A baseline 0.004 better in abs_rel: allowed 0.005 passes, 0.002 fails with exit 3.
    let base = write_json(
        &d.path().join("base.json"),
        serde_json::json!({"abs_rel": 0.046, "a1": 1.0, "n_images": 2, "n_pixels": 486}),
    );
    eval(&gt, &pred)
        .arg("--baseline-metrics")
        .arg(&base)
        .args(["--max-regress", "abs_rel=0.005,a1=0"])
        .assert()
        .code(0)
        .stdout(contains("gate: PASS (2 gated metrics"));
    let js = d.path().join("out.json");
    eval(&gt, &pred)
        .arg("--baseline-metrics")
        .arg(&base)
        .args(["--max-regress", "abs_rel=0.002"])
        .arg("--json")
        .arg(&js)
        .assert()
        .code(3)
        .stdout(contains(
            "  abs_rel               0.046000    0.050000   +0.004000    0.002000  REGRESSED",
        ))
        .stdout(contains(
            "  a1                    1.000000    1.000000   +0.000000           -  not gated",
        ))
        .stdout(contains(
            "gate: FAIL (1 of 1 gated metrics regressed: abs_rel)",
        ))
        .stderr(contains(
            "error: regression: 1 of 1 gated metrics worse than allowed (abs_rel)",
        ));
    // The run's own outputs are complete even when the gate fails.
    let v: serde_json::Value = serde_json::from_str(&fs::read_to_string(&js).unwrap()).unwrap();
    assert!((v["abs_rel"].as_f64().unwrap() - 0.05).abs() < 1e-9);
    // Higher-is-better metrics regress downwards.
    let base = write_json(
        &d.path().join("base_a1.json"),
        serde_json::json!({"a1": 1.0, "n_images": 2}),
    );
    let (_, worse) = fixture(d.path(), 1.3);
    eval(&gt, &worse)
        .arg("--baseline-metrics")
        .arg(&base)
        .args(["--max-regress", "a1=0.4"])
        .assert()
        .code(3)
        .stdout(contains("REGRESSED"));
}

#[test]
fn bad_baselines_and_flags_fail_without_output() {
    let d = tempfile::tempdir().unwrap();
    let (gt, pred) = fixture(d.path(), 1.0);
    let (js, md) = (d.path().join("m.json"), d.path().join("m.md"));
    let cases: [(serde_json::Value, &str, &str, i32); 5] = [
        (
            serde_json::json!({"abs_rel": 0.05, "n_images": 697}),
            "abs_rel=0.1",
            "baseline from another evaluation set: n_images 697 but this run evaluates 2",
            1,
        ),
        (
            serde_json::json!({"abs_rel": 0.05, "n_images": 2, "n_pixels": 7}),
            "abs_rel=0.1",
            "n_pixels 7 but this run evaluates 486",
            1,
        ),
        (
            serde_json::json!({"abs_rel": 0.05, "iou": 1, "n_images": 2}),
            "abs_rel=0.1",
            "unknown key `iou`",
            1,
        ),
        (
            serde_json::json!({"abs_rel": 0.05, "n_images": 2}),
            "abs_rel=0.1,iou=0.1",
            "--max-regress: unknown metric `iou`",
            2,
        ),
        (
            serde_json::json!({"abs_rel": 0.05, "n_images": 2}),
            "ground_iou=0.1",
            "does not hold",
            1,
        ),
    ];
    for (i, (base, allow, msg, code)) in cases.into_iter().enumerate() {
        let b = write_json(&d.path().join(format!("b{i}.json")), base);
        let out = eval(&gt, &pred)
            .arg("--baseline-metrics")
            .arg(&b)
            .args(["--max-regress", allow])
            .arg("--json")
            .arg(&js)
            .arg("--summary-md")
            .arg(&md)
            .assert()
            .code(code)
            .stderr(contains(msg))
            .get_output()
            .clone();
        let err = String::from_utf8_lossy(&out.stderr).to_string();
        assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
        assert!(!js.exists() && !md.exists(), "case {i} wrote output");
    }
    let b = d.path().join("missing.json");
    eval(&gt, &pred)
        .arg("--baseline-metrics")
        .arg(&b)
        .assert()
        .code(1)
        .stderr(contains("--baseline-metrics"))
        .stderr(contains("missing.json"));
    // --max-regress needs a baseline.
    eval(&gt, &pred)
        .args(["--max-regress", "abs_rel=1"])
        .assert()
        .code(2);
}

#[test]
fn summary_markdown_snapshot() {
    let d = tempfile::tempdir().unwrap();
    let (gt, pred) = fixture(d.path(), 1.0);
    write_json(
        &d.path().join("base.json"),
        serde_json::json!({"abs_rel": 0.046, "sq_rel": 0.06, "a1": 0.99, "rmse": 1.0, "n_images": 2}),
    );
    let md = d.path().join("summary.md");
    eval(&gt, &pred)
        .current_dir(d.path())
        .arg("--baseline-metrics")
        .arg("base.json")
        .args(["--max-regress", "abs_rel=0.002,a1=0.003"])
        .arg("--summary-md")
        .arg(&md)
        .assert()
        .code(3);
    let text = fs::read_to_string(&md).unwrap();
    let gt_s = gt.display();
    let pred_s = pred.display();
    let want = format!(
        "### planedepth eval: FAIL ❌ (1 of 2 gated metrics regressed)

`{pred_s}` against `{gt_s}` (2 images, 486 pixels)

| | abs_rel | sq_rel | rmse | rmse_log | a1 | a2 | a3 |
|---|---:|---:|---:|---:|---:|---:|---:|
| this run | 0.0500 | 0.0500 | 0.5000 | 0.0477 | 1.0000 | 1.0000 | 1.0000 |
| baseline | 0.0460 | 0.0600 | 1.0000 | n/a | 0.9900 | n/a | n/a |
| Δ | ▲ +0.0040 (worse) | ▼ -0.0100 (better) | ▼ -0.5000 (better) | n/a | ▲ +0.0100 (better) | n/a | n/a |

Gate against `base.json`:

| metric | baseline | value | Δ | allowance | result |
|---|---:|---:|---:|---:|---|
| abs_rel | 0.0460 | 0.0500 | ▲ +0.0040 (worse) | 0.002 | ❌ regressed |
| sq_rel | 0.0600 | 0.0500 | ▼ -0.0100 (better) | – | not gated |
| rmse | 1.0000 | 0.5000 | ▼ -0.5000 (better) | – | not gated |
| a1 | 0.9900 | 1.0000 | ▲ +0.0100 (better) | 0.003 | ✅ within |
"
    );
    assert_eq!(text, want, "got:\n{text}");
    // Without a baseline: the row only.
    eval(&gt, &pred)
        .arg("--summary-md")
        .arg(&md)
        .assert()
        .success();
    let text = fs::read_to_string(&md).unwrap();
    assert!(
        text.starts_with("### planedepth eval: evaluated\n"),
        "{text}"
    );
    assert_eq!(text.lines().count(), 7, "{text}");
}

#[test]
fn compare_table_and_bootstrap() {
    let d = tempfile::tempdir().unwrap();
    let (gt, pred) = fixture(d.path(), 1.0);
    let (_, scaled) = fixture(d.path(), 1.1);
    let mut files = Vec::new();
    for (tag, p) in [("base", &pred), ("scaled", &scaled)] {
        let (js, csv) = (
            d.path().join(format!("{tag}.json")),
            d.path().join(format!("{tag}.csv")),
        );
        eval(&gt, p)
            .arg("--json")
            .arg(&js)
            .arg("--per-image")
            .arg(&csv)
            .assert()
            .success();
        files.push((js, csv));
    }
    let mut c = Command::cargo_bin("planedepth").unwrap();
    c.arg("compare")
        .arg(&files[0].0)
        .arg(&files[1].0)
        .assert()
        .success()
        .stdout(contains("metric      base  scaled           Δ scaled"))
        .stdout(contains("abs_rel   0.0500  0.1550  ▲ +0.1050 (worse)"))
        .stdout(contains("a1        1.0000  1.0000           = 0.0000"));
    // a: 11 -> 12.1 (abs_rel 0.1 -> 0.21), b: 10 -> 11 (0 -> 0.1): both worse, mean +0.105.
    let md = d.path().join("cmp.md");
    let mut c = Command::cargo_bin("planedepth").unwrap();
    c.arg("compare")
        .arg(&files[0].0)
        .arg(&files[1].0)
        .arg("--per-image")
        .arg(&files[0].1)
        .arg(&files[1].1)
        .args(["--markdown", "--summary-md"])
        .arg(&md)
        .assert()
        .success()
        .stdout(contains(
            "| scaled | abs_rel | +0.10500 | [+0.10000, +0.11000] | worse, outside noise |",
        ))
        .stdout(contains("2 images, 10000 resamples, seed 0, 95 % interval"));
    assert!(fs::read_to_string(&md)
        .unwrap()
        .starts_with("### planedepth compare"));
    let mut c = Command::cargo_bin("planedepth").unwrap();
    c.arg("compare")
        .arg(&files[0].0)
        .arg(&files[0].0)
        .arg("--per-image")
        .arg(&files[0].1)
        .arg(&files[0].1)
        .assert()
        .success()
        .stdout(contains("metric    base#1  base#2  Δ base#2"))
        .stdout(contains(
            "  base#2        abs_rel     +0.00000  [+0.00000, +0.00000]      within noise",
        ));
    // One CSV for two runs is a usage error.
    let mut c = Command::cargo_bin("planedepth").unwrap();
    c.arg("compare")
        .arg(&files[0].0)
        .arg(&files[1].0)
        .arg("--per-image")
        .arg(&files[0].1)
        .assert()
        .code(2)
        .stderr(contains("--per-image: 1 CSVs for 2 runs"));
}
