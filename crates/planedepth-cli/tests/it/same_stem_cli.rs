//! `IMG_1.jpg` next to `IMG_1.png` in one folder: infer processes both, naming each output
//! with its extension (`IMG_1.jpg_depth.npy`) while other inputs keep their stem, and
//! `eval --pred` pairs both with the ground truth `IMG_1` by stem.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use assert_cmd::Command;
use predicates::str::contains;

fn cmd() -> Command {
    let mut c = Command::cargo_bin("planedepth").unwrap();
    c.current_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("../.."))
        .env_remove("ORT_DYLIB_PATH");
    c
}

/// A 96×32 gradient picture, mirrored left-right when `flip`.
fn picture(flip: bool) -> image::RgbImage {
    image::RgbImage::from_fn(96, 32, |x, y| {
        let x = if flip { 95 - x } else { x };
        image::Rgb([(x * 2) as u8, (y * 7) as u8, 120])
    })
}

fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| !n.starts_with('.'))
        .collect();
    v.sort();
    v
}

#[test]
fn same_stem_other_extension_both_run_and_eval_matches_them() {
    let d = tempfile::tempdir().unwrap();
    let (src, out, gt) = (
        d.path().join("in"),
        d.path().join("out"),
        d.path().join("gt"),
    );
    std::fs::create_dir_all(&src).unwrap();
    std::fs::create_dir_all(&gt).unwrap();
    picture(false).save(src.join("IMG_1.png")).unwrap();
    picture(true).save(src.join("IMG_1.jpg")).unwrap();
    picture(false).save(src.join("IMG_2.png")).unwrap();
    cmd()
        .arg("infer")
        .arg(&src)
        .arg("--out")
        .arg(&out)
        .args(["--outputs", "depth-npy,ground", "--threads", "2"])
        .assert()
        .success()
        .stderr(contains("done 3"));
    assert_eq!(
        names(&out),
        [
            "IMG_1.jpg_depth.npy",
            "IMG_1.jpg_ground.png",
            "IMG_1.png_depth.npy",
            "IMG_1.png_ground.png",
            "IMG_2_depth.npy",
            "IMG_2_ground.png"
        ]
    );
    // Ground truth per frame, by stem: IMG_1's is the PNG's prediction, so that one scores 0
    // and the mirrored JPEG does not.
    let copy = |from: &str, to: &str| {
        std::fs::copy(out.join(from), gt.join(to)).unwrap();
    };
    copy("IMG_1.png_depth.npy", "IMG_1.npy");
    copy("IMG_2_depth.npy", "IMG_2.npy");
    let per: PathBuf = d.path().join("per.csv");
    cmd()
        .arg("eval")
        .arg("--gt")
        .arg(&gt)
        .arg("--pred")
        .arg(&out)
        .arg("--per-image")
        .arg(&per)
        .assert()
        .success()
        .stdout(contains("evaluated 3 images"));
    let csv = std::fs::read_to_string(&per).unwrap();
    let rows: Vec<(String, f64)> = csv
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[0].to_string(), f[3].parse().unwrap())
        })
        .collect();
    let got: Vec<&str> = rows.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(got, ["IMG_1.jpg", "IMG_1.png", "IMG_2"], "{csv}");
    // (0 up to the float rounding of the metrics.)
    assert!(rows[0].1 > 0.1, "{csv}");
    assert!(rows[1].1 < 1e-6 && rows[2].1 < 1e-6, "{csv}");
    // The ground masks are found the same way: the prediction's by its own name.
    let gt_ground = d.path().join("gt_ground");
    std::fs::create_dir_all(&gt_ground).unwrap();
    std::fs::copy(
        out.join("IMG_1.png_ground.png"),
        gt_ground.join("IMG_1.png"),
    )
    .unwrap();
    std::fs::copy(out.join("IMG_2_ground.png"), gt_ground.join("IMG_2.png")).unwrap();
    cmd()
        .arg("eval")
        .arg("--gt")
        .arg(&gt)
        .arg("--pred")
        .arg(&out)
        .arg("--pred-ground")
        .arg(&out)
        .arg("--gt-ground")
        .arg(&gt_ground)
        .assert()
        .success()
        .stdout(contains("evaluated 3 images"));
    // Extensions that differ only in case still clash.
    let clash = d.path().join("clash");
    std::fs::create_dir_all(&clash).unwrap();
    picture(false).save(clash.join("x.png")).unwrap();
    std::fs::copy(clash.join("x.png"), clash.join("x.PNG")).unwrap();
    cmd()
        .arg("infer")
        .arg(&clash)
        .arg("--out")
        .arg(d.path().join("out2"))
        .assert()
        .code(1)
        .stderr(contains("differ only in the case of their extension"));
    assert!(!d.path().join("out2").exists());
}
