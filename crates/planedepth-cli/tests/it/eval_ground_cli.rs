//! `planedepth eval --pred-ground --gt-ground`: the ground metrics' JSON keys and CSV
//! columns on tiny files with known values, and clear errors (no output) for bad masks.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::fs;
use std::path::{Path, PathBuf};

use assert_cmd::Command;
use planedepth_io::npy::encode_f32;
use predicates::str::contains;

const H: usize = 20;
const W: usize = 30;

fn save_f32(dir: &Path, name: &str, shape: &[usize], data: &[f32]) {
    fs::create_dir_all(dir).unwrap();
    let p = dir.join(format!("{name}.npy"));
    fs::write(p, encode_f32(shape, data).unwrap()).unwrap();
}

fn save_u8_npy(p: &Path, h: usize, w: usize, data: &[u8]) {
    let mut header = format!("{{'descr': '|u1', 'fortran_order': False, 'shape': ({h}, {w}), }}");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend((header.len() as u16).to_le_bytes());
    out.extend(header.as_bytes());
    out.extend(data);
    fs::write(p, out).unwrap();
}

fn save_png(p: &Path, h: usize, w: usize, data: Vec<u8>) {
    image::GrayImage::from_raw(w as u32, h as u32, data)
        .unwrap()
        .save(p)
        .unwrap();
}

/// Rows `>= from` set to `v`, of an `h × w` mask.
fn rows_from(h: usize, w: usize, from: usize, v: u8) -> Vec<u8> {
    (0..h * w)
        .map(|i| if i / w >= from { v } else { 0 })
        .collect()
}

/// Depth GT/pred as in eval_cli.rs, plus masks:
/// - a: true ground rows >= 10 (PNG 255); predicted (15x10 uint8 .npy) rows >= 4, i.e.
///   rows >= 8 at 30x20: |P| = 360, |G| = 300, |P∩G| = 300.
/// - b: true ground rows >= 15 (PNG 128); predicted (`b_ground.png`, 15x10) rows >= 5,
///   i.e. rows >= 10: |P| = 300, |G| = 150, |P∩G| = 150.
fn fixture(root: &Path) -> [PathBuf; 4] {
    let (gt, pred) = (root.join("gt"), root.join("pred"));
    let (gg, pg) = (root.join("gt_ground"), root.join("pred_ground"));
    fs::create_dir_all(&gg).unwrap();
    fs::create_dir_all(&pg).unwrap();
    let g: Vec<f32> = (0..H * W)
        .map(|i| if i / W >= H / 2 { 10.0 } else { 0.0 })
        .collect();
    for (name, p) in [("a", 11.0f32), ("b", 10.0)] {
        save_f32(&gt, name, &[H, W], &g);
        save_f32(&pred, name, &[H / 2, W / 2], &vec![p; H * W / 4]);
    }
    save_png(&gg.join("a.png"), H, W, rows_from(H, W, 10, 255));
    save_png(&gg.join("b.png"), H, W, rows_from(H, W, 15, 128));
    save_u8_npy(
        &pg.join("a.npy"),
        H / 2,
        W / 2,
        &rows_from(H / 2, W / 2, 4, 1),
    );
    save_png(
        &pg.join("b_ground.png"),
        H / 2,
        W / 2,
        rows_from(H / 2, W / 2, 5, 255),
    );
    [gt, pred, gg, pg]
}

fn eval(f: &[PathBuf; 4], ground: bool) -> Command {
    let mut c = Command::cargo_bin("planedepth").unwrap();
    c.arg("eval")
        .arg("--gt")
        .arg(&f[0])
        .arg("--pred")
        .arg(&f[1]);
    if ground {
        c.arg("--gt-ground")
            .arg(&f[2])
            .arg("--pred-ground")
            .arg(&f[3]);
    }
    c
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * b.abs().max(1.0)
}

#[test]
fn ground_keys_in_json_csv_and_table() {
    let d = tempfile::tempdir().unwrap();
    let f = fixture(d.path());
    let (js, csv) = (d.path().join("m.json"), d.path().join("per.csv"));
    eval(&f, true)
        .arg("--json")
        .arg(&js)
        .arg("--per-image")
        .arg(&csv)
        .assert()
        .success()
        .stdout(contains("ground_iou_pooled"))
        .stdout(contains("ground_roughness"));
    let v: serde_json::Value = serde_json::from_str(&fs::read_to_string(&js).unwrap()).unwrap();
    let num = |k: &str| {
        v[k].as_f64()
            .unwrap_or_else(|| panic!("{k} missing in {v}"))
    };
    let (iou_a, iou_b) = (300.0 / 360.0, 150.0 / 300.0);
    assert!(close(num("ground_iou"), (iou_a + iou_b) / 2.0), "{v}");
    assert!(close(num("ground_precision"), (iou_a + 0.5) / 2.0), "{v}");
    assert!(close(num("ground_recall"), 1.0), "{v}");
    assert!(close(num("ground_iou_pooled"), 450.0 / 660.0), "{v}");
    // Constant depth predictions: a flat disparity on the ground.
    assert_eq!(num("ground_roughness"), 0.0);
    assert!(close(num("abs_rel"), 0.05), "depth metrics unchanged: {v}");
    let text = fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "name,n_pixels,scale,abs_rel,sq_rel,rmse,rmse_log,a1,a2,a3,ground_iou,ground_precision,\
         ground_recall,ground_roughness,ground_pred_pixels,ground_gt_pixels,ground_inter_pixels"
    );
    let b: Vec<&str> = lines.nth(1).unwrap().split(',').collect();
    assert_eq!(b[0], "b");
    assert_eq!(&b[10..], ["0.5", "0.5", "1", "0", "300", "150", "150"]);
}

#[test]
fn without_ground_flags_no_ground_keys() {
    let d = tempfile::tempdir().unwrap();
    let f = fixture(d.path());
    let js = d.path().join("m.json");
    eval(&f, false).arg("--json").arg(&js).assert().success();
    let v: serde_json::Value = serde_json::from_str(&fs::read_to_string(&js).unwrap()).unwrap();
    assert!(
        v.get("abs_rel").is_some() && v.get("ground_iou").is_none(),
        "{v}"
    );
}

fn assert_fails_without_output(mut c: Command, root: &Path, msg: &str) {
    let js = root.join("out.json");
    c.arg("--json")
        .arg(&js)
        .assert()
        .failure()
        .stderr(contains(msg));
    assert!(!js.exists());
}

#[test]
fn one_flag_alone_is_an_error() {
    let d = tempfile::tempdir().unwrap();
    let f = fixture(d.path());
    let mut c = eval(&f, false);
    c.arg("--pred-ground").arg(&f[3]);
    assert_fails_without_output(c, d.path(), "--gt-ground");
}

#[test]
fn missing_mask_names_the_image() {
    let d = tempfile::tempdir().unwrap();
    let f = fixture(d.path());
    fs::remove_file(f[2].join("b.png")).unwrap();
    assert_fails_without_output(eval(&f, true), d.path(), "no ground mask for b");
}

#[test]
fn true_mask_of_the_wrong_size_names_the_file() {
    let d = tempfile::tempdir().unwrap();
    let f = fixture(d.path());
    save_png(&f[2].join("a.png"), H, W + 1, rows_from(H, W + 1, 10, 255));
    assert_fails_without_output(eval(&f, true), d.path(), "a.png: shape mismatch");
}

#[test]
fn bad_masks_name_the_file() {
    let d = tempfile::tempdir().unwrap();
    let f = fixture(d.path());
    fs::write(f[3].join("a.npy"), b"not an npy").unwrap();
    assert_fails_without_output(eval(&f, true), d.path(), "a.npy: not a .npy file");
    let f = fixture(d.path());
    image::RgbImage::new(W as u32, H as u32)
        .save(f[2].join("b.png"))
        .unwrap();
    assert_fails_without_output(eval(&f, true), d.path(), "expected an 8-bit grayscale PNG");
}
