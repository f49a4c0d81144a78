//! `planedepth eval`: output formats, and each bad input gives a clear error, a non-zero exit
//! and no partial output.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::fs;
use std::path::Path;

use assert_cmd::Command;
use planedepth_io::npy::encode_f32;
use predicates::prelude::*;
use predicates::str::contains;

const H: usize = 20;
const W: usize = 30;

fn save(dir: &Path, name: &str, shape: &[usize], data: &[f32]) {
    fs::create_dir_all(dir).unwrap();
    fs::write(
        dir.join(format!("{name}.npy")),
        encode_f32(shape, data).unwrap(),
    )
    .unwrap();
}

/// GT: 10 m everywhere in the lower half (so it survives the Eigen crop); predictions: 11 m
/// for image `a`, 10 m for `b`.
fn fixture(root: &Path) -> (std::path::PathBuf, std::path::PathBuf) {
    let (gt, pred) = (root.join("gt"), root.join("pred"));
    let g: Vec<f32> = (0..H * W)
        .map(|i| if i / W >= H / 2 { 10.0 } else { 0.0 })
        .collect();
    for (name, p) in [("a", 11.0f32), ("b", 10.0)] {
        save(&gt, name, &[H, W], &g);
        save(&pred, name, &[H / 2, W / 2], &vec![p; H * W / 4]);
    }
    (gt, pred)
}

fn eval(gt: &Path, pred: &Path) -> Command {
    let mut c = Command::cargo_bin("planedepth").unwrap();
    c.arg("eval").arg("--gt").arg(gt).arg("--pred").arg(pred);
    c
}

#[test]
fn table_row_json_and_csv() {
    let d = tempfile::tempdir().unwrap();
    let (gt, pred) = fixture(d.path());
    let (js, csv) = (d.path().join("m.json"), d.path().join("per.csv"));
    eval(&gt, &pred)
        .arg("--json")
        .arg(&js)
        .arg("--per-image")
        .arg(&csv)
        .assert()
        .success()
        .stdout(contains("evaluated 2 images"))
        .stdout(contains(
            " abs_rel |   sq_rel |     rmse | rmse_log |       a1 |",
        ))
        .stdout(contains("&   0.050  &   0.050  &   0.500  &"));
    let v: serde_json::Value = serde_json::from_str(&fs::read_to_string(&js).unwrap()).unwrap();
    let keys: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
    let mut want = vec![
        "a1", "a2", "a3", "abs_rel", "n_images", "n_pixels", "rmse", "rmse_log", "sq_rel",
    ];
    want.sort();
    let mut keys_sorted = keys.clone();
    keys_sorted.sort();
    assert_eq!(keys_sorted, want);
    // Image a: |10-11|/10 = 0.1; image b: 0 -> mean 0.05. Crop rows [8, 19), cols [1, 28)
    // intersected with the lower half (rows >= 10): 9 rows x 27 cols per image.
    assert!((v["abs_rel"].as_f64().unwrap() - 0.05).abs() < 1e-6);
    assert_eq!(v["n_images"], 2);
    assert_eq!(v["n_pixels"], 2 * 9 * 27);
    let text = fs::read_to_string(&csv).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(
        lines[0],
        "name,n_pixels,scale,abs_rel,sq_rel,rmse,rmse_log,a1,a2,a3"
    );
    assert!(lines[1].starts_with("a,243,1,0.1"), "{}", lines[1]);
    assert!(
        lines[2].starts_with("b,243,1,0,0,0,0,1,1,1"),
        "{}",
        lines[2]
    );
}

#[test]
fn median_scaling_and_disparity() {
    let d = tempfile::tempdir().unwrap();
    let (gt, pred) = fixture(d.path());
    eval(&gt, &pred)
        .arg("--median-scaling")
        .assert()
        .success()
        .stdout(contains("Scaling ratios | med:"))
        .stdout(contains(
            "&   0.000  &   0.000  &   0.000  &   0.000  &   1.000  &",
        ));
    // Disparity at width 15 giving 10 m: 0.54*0.58*15/10.
    let dp = d.path().join("disp");
    let disp = (0.54 * 0.58 * 15.0 / 10.0) as f32;
    for n in ["a", "b"] {
        save(&dp, n, &[H / 2, W / 2], &vec![disp; H * W / 4]);
    }
    eval(&gt, &dp)
        .args(["--pred-kind", "disparity"])
        .assert()
        .success()
        .stdout(contains(
            "&   0.000  &   0.000  &   0.000  &   0.000  &   1.000  &",
        ));
}

fn assert_fails_without_output(mut c: Command, root: &Path, msg: &str) {
    let (js, csv) = (root.join("out.json"), root.join("out.csv"));
    c.arg("--json").arg(&js).arg("--per-image").arg(&csv);
    c.assert().failure().stderr(contains(msg));
    assert!(!js.exists() && !csv.exists());
    for e in fs::read_dir(root).unwrap() {
        let n = e.unwrap().file_name().to_string_lossy().into_owned();
        assert!(!n.starts_with('.'), "leftover {n}");
    }
}

#[test]
fn nan_prediction_names_the_image() {
    let d = tempfile::tempdir().unwrap();
    let (gt, pred) = fixture(d.path());
    let mut p = vec![10.0f32; H * W / 4];
    p[7 * (W / 2) + 5] = f32::NAN;
    save(&pred, "b", &[H / 2, W / 2], &p);
    assert_fails_without_output(eval(&gt, &pred), d.path(), "image `b`: predicted depth NaN");
    // --keep-going evaluates `a`, lists `b`, and exits non-zero.
    eval(&gt, &pred)
        .arg("--keep-going")
        .assert()
        .failure()
        .stdout(contains("evaluated 1 images"))
        .stderr(contains("1 of 2 images failed"));
}

#[test]
fn non_positive_prediction_is_an_error() {
    let d = tempfile::tempdir().unwrap();
    let (gt, pred) = fixture(d.path());
    save(&pred, "a", &[H / 2, W / 2], &vec![-1.0; H * W / 4]);
    assert_fails_without_output(eval(&gt, &pred), d.path(), "image `a`: predicted depth");
}

#[test]
fn shape_mismatch_is_an_error() {
    let d = tempfile::tempdir().unwrap();
    let (gt, pred) = fixture(d.path());
    save(&pred, "a", &[2, 5, 7], &[10.0; 70]);
    assert_fails_without_output(
        eval(&gt, &pred),
        d.path(),
        "prediction `a`: shape mismatch: expected a 2-D (H, W) array, found shape [2, 5, 7]",
    );
}

#[test]
fn empty_directory_is_an_error() {
    let d = tempfile::tempdir().unwrap();
    let (gt, _) = fixture(d.path());
    let empty = d.path().join("empty");
    fs::create_dir(&empty).unwrap();
    assert_fails_without_output(eval(&gt, &empty), d.path(), "contains no .npy arrays");
    assert_fails_without_output(
        eval(&gt, &d.path().join("missing")),
        d.path(),
        "no such file or directory",
    );
}

#[test]
fn unmatched_names_are_an_error() {
    let d = tempfile::tempdir().unwrap();
    let (gt, pred) = fixture(d.path());
    fs::remove_file(pred.join("b.npy")).unwrap();
    save(&pred, "c", &[2, 2], &[1.0; 4]);
    assert_fails_without_output(eval(&gt, &pred), d.path(), "only in");
    let e = eval(&gt, &pred).output().unwrap();
    let err = String::from_utf8_lossy(&e.stderr);
    assert!(err.contains(": b") && err.contains(": c"), "{err}");
}

#[test]
fn corrupt_npy_and_npz_are_errors() {
    let d = tempfile::tempdir().unwrap();
    let (gt, pred) = fixture(d.path());
    fs::write(pred.join("a.npy"), b"\x93NUMPY garbage").unwrap();
    assert_fails_without_output(eval(&gt, &pred), d.path(), "a.npy: ");
    let npz = d.path().join("p.npz");
    fs::write(&npz, b"PK not a zip").unwrap();
    assert_fails_without_output(eval(&gt, &npz), d.path(), "not a valid .npz");
}

/// Fuzzing regression: a 440-byte archive whose entries declare 2 GiB used to make the
/// reader reserve 2 GiB up front (libFuzzer out-of-memory). It must now fail or succeed
/// cheaply, like any other archive.
#[test]
fn npz_with_lying_entry_size_is_cheap() {
    let bytes = include_bytes!("../../../../tests/fixtures/fuzz/npz_declared_size_2gib.npz");
    let r = planedepth_io::store::decode_npz(bytes, "fuzz.npz");
    if let Err(e) = r {
        assert!(format!("{e:#}").starts_with("fuzz.npz"), "{e:#}");
    }
}

/// The row-window reader checks the file size like a whole read: a float32 `.npy` whose
/// data is cut short is an error naming the file (GT and prediction side).
#[test]
fn truncated_npy_is_an_error() {
    let d = tempfile::tempdir().unwrap();
    let (gt, pred) = fixture(d.path());
    for (dir, name) in [(&gt, "a"), (&pred, "b")] {
        let p = dir.join(format!("{name}.npy"));
        let bytes = fs::read(&p).unwrap();
        fs::write(&p, &bytes[..bytes.len() - 4]).unwrap();
        assert_fails_without_output(eval(&gt, &pred), d.path(), &format!("{name}.npy: shape"));
        fs::write(&p, &bytes).unwrap();
    }
    eval(&gt, &pred).assert().success();
}

#[test]
fn bad_flag_values_are_usage_errors() {
    // Every flag value error exits 2 (clap's usage code), before any file is read.
    let d = tempfile::tempdir().unwrap();
    let (gt, pred) = (d.path().join("gt"), d.path().join("pred"));
    let cases: [(&[&str], &str); 5] = [
        (&["--baseline", "0"], "--baseline"),
        (&["--fx-norm", "nan"], "--fx-norm"),
        (
            &["--min-depth", "5", "--max-depth", "2"],
            "--min-depth < --max-depth",
        ),
        (&["--batch", "0"], "--batch"),
        (
            &["--post-process", "mean"],
            "possible values: none, plain, edge",
        ),
    ];
    for (args, msg) in cases {
        eval(&gt, &pred)
            .args(args)
            .assert()
            .code(2)
            .stderr(contains(msg));
    }
}

#[test]
fn json_dash_writes_the_document_to_stdout() {
    let d = tempfile::tempdir().unwrap();
    let (gt, pred) = fixture(d.path());
    let out = eval(&gt, &pred)
        .current_dir(d.path())
        .args(["--json", "-"])
        .assert()
        .success()
        .get_output()
        .stdout
        .clone();
    let v: serde_json::Value = serde_json::from_slice(&out).unwrap();
    assert!((v["abs_rel"].as_f64().unwrap() - 0.05).abs() < 1e-6);
    assert_eq!(v["n_images"], 2);
    assert!(!d.path().join("-").exists(), "no file named -");
}

#[test]
fn infer_output_names_are_matched() {
    let d = tempfile::tempdir().unwrap();
    let (gt, _) = fixture(d.path());
    // infer writes NAME_depth.npy (metres) and NAME_disp.npy (pixels of its width) side by side.
    let infer_out = d.path().join("infer");
    let disp = (0.54 * 0.58 * 15.0 / 10.0) as f32;
    for n in ["a", "b"] {
        save(
            &infer_out,
            &format!("{n}_depth"),
            &[H / 2, W / 2],
            &vec![10.0; H * W / 4],
        );
        save(
            &infer_out,
            &format!("{n}_disp"),
            &[H / 2, W / 2],
            &vec![disp; H * W / 4],
        );
    }
    let perfect = "&   0.000  &   0.000  &   0.000  &   0.000  &   1.000  &";
    eval(&gt, &infer_out)
        .assert()
        .success()
        .stdout(contains("evaluated 2 images").and(contains(perfect)));
    // Only the disparities: scored as disparities without --pred-kind.
    for n in ["a", "b"] {
        fs::remove_file(infer_out.join(format!("{n}_depth.npy"))).unwrap();
    }
    eval(&gt, &infer_out)
        .assert()
        .success()
        .stdout(contains(perfect));
    // A Fortran-order array (transposed layout on disk) is read in C order: a prediction that
    // is 10 m in one column block and 11 m elsewhere scores as written.
    let (ph, pw) = (H / 2, W / 2);
    let c_order: Vec<f32> = (0..ph * pw)
        .map(|i| if i % pw < pw / 2 { 10.0 } else { 11.0 })
        .collect();
    let fortran: Vec<f32> = (0..ph * pw)
        .map(|k| c_order[(k % ph) * pw + k / ph])
        .collect();
    let (cdir, fdir) = (d.path().join("c"), d.path().join("f"));
    for n in ["a", "b"] {
        save(&cdir, n, &[ph, pw], &c_order);
        let bytes = encode_f32(&[ph, pw], &fortran).unwrap();
        let header_end = bytes.len() - 4 * ph * pw;
        let text = String::from_utf8_lossy(&bytes[10..header_end])
            .replace("'fortran_order': False", "'fortran_order': True ");
        let mut f = bytes[..10].to_vec();
        f.extend_from_slice(text.as_bytes());
        f.extend_from_slice(&bytes[header_end..]);
        fs::create_dir_all(&fdir).unwrap();
        fs::write(fdir.join(format!("{n}.npy")), f).unwrap();
    }
    let c_out = eval(&gt, &cdir)
        .assert()
        .success()
        .get_output()
        .stdout
        .clone();
    let f_out = eval(&gt, &fdir)
        .assert()
        .success()
        .get_output()
        .stdout
        .clone();
    assert_eq!(
        String::from_utf8_lossy(&c_out),
        String::from_utf8_lossy(&f_out)
    );
}
