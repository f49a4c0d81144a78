//! `planedepth export-gt` on a generated fake KITTI tree: layouts, and each bad input gives a
//! clear error, a non-zero exit and no output at all.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::fs;
use std::path::Path;

use assert_cmd::Command;
use planedepth_io::npy::decode_f32;
use predicates::str::contains;

const CAM: &str = "calib_time: 09-Jan-2012 13:57:47\n\
S_rect_02: 6.400000e+01 3.200000e+01\n\
R_rect_00: 1 0 0 0 1 0 0 0 1\n\
P_rect_02: 40 0 32 0 0 40 16 0 0 0 1 0\n";
const VELO: &str = "calib_time: 15-Mar-2012 11:37:16\nR: 0 -1 0 0 0 -1 1 0 0\nT: 0 0 0\n";
const DRIVE: &str = "2011_09_26/2011_09_26_drive_0001_sync";

fn points(n: usize, seed: u32) -> Vec<u8> {
    let mut b = Vec::new();
    for i in 0..n {
        let t = (i as f32 + seed as f32 * 0.37) * 0.61;
        for v in [
            5.0 + (t * 1.3).sin().abs() * 40.0,
            t.cos() * 8.0,
            t.sin() * 3.0,
            0.5,
        ] {
            b.extend_from_slice(&f32::to_le_bytes(v));
        }
    }
    b
}

/// Writes a two-frame tree under `root` and returns the split file path.
fn tree(root: &Path) -> std::path::PathBuf {
    let date = root.join("2011_09_26");
    fs::create_dir_all(date.join("2011_09_26_drive_0001_sync/velodyne_points/data")).unwrap();
    fs::write(date.join("calib_cam_to_cam.txt"), CAM).unwrap();
    fs::write(date.join("calib_velo_to_cam.txt"), VELO).unwrap();
    for f in [3u32, 7] {
        let p = root
            .join(DRIVE)
            .join(format!("velodyne_points/data/{f:010}.bin"));
        fs::write(p, points(500, f)).unwrap();
    }
    let split = root.join("split.txt");
    fs::write(&split, format!("{DRIVE} 3 l\n{DRIVE} 0000000007 l\n")).unwrap();
    split
}

fn export(root: &Path, split: &Path, out: &Path) -> Command {
    let mut c = Command::cargo_bin("planedepth").unwrap();
    c.args(["export-gt", "--kitti-root"])
        .arg(root)
        .arg("--split")
        .arg(split)
        .arg("--out")
        .arg(out);
    c
}

/// Nothing named like the output (or its temporary) exists beside it.
fn assert_no_output(out: &Path) {
    assert!(!out.exists(), "{} exists", out.display());
    let name = out.file_name().unwrap().to_string_lossy().into_owned();
    for e in fs::read_dir(out.parent().unwrap()).unwrap() {
        let n = e.unwrap().file_name().to_string_lossy().into_owned();
        assert!(!n.contains(&name), "leftover {n}");
    }
}

#[test]
fn writes_directory_and_npz() {
    let d = tempfile::tempdir().unwrap();
    let split = tree(d.path());
    let out = d.path().join("gt");
    export(d.path(), &split, &out).assert().success();
    let a = decode_f32(&fs::read(out.join("000000.npy")).unwrap(), "a").unwrap();
    assert_eq!(a.shape, vec![32, 64]);
    let valid = a.data.iter().filter(|&&v| v > 0.0).count();
    assert!(valid > 20, "{valid} valid pixels");
    assert!(a
        .data
        .iter()
        .all(|&v| v == 0.0 || (5.0..=45.0).contains(&v)));
    assert!(out.join("000001.npy").is_file());
    // A second run refuses to replace the directory without --overwrite.
    export(d.path(), &split, &out)
        .assert()
        .failure()
        .stderr(contains("already exists and is not empty"));
    export(d.path(), &split, &out)
        .arg("--overwrite")
        .assert()
        .success();
    let npz = d.path().join("gt.npz");
    export(d.path(), &split, &npz).assert().success();
    let entries = planedepth_io::store::decode_npz(&fs::read(&npz).unwrap(), "gt.npz").unwrap();
    assert_eq!(entries.len(), 2);
    assert_eq!(entries[0].0, "000000");
    assert_eq!(entries[0].1, a);
}

#[test]
fn truncated_velodyne_is_an_error() {
    let d = tempfile::tempdir().unwrap();
    let split = tree(d.path());
    let bin = d
        .path()
        .join(DRIVE)
        .join("velodyne_points/data/0000000007.bin");
    fs::write(&bin, &points(10, 1)[..151]).unwrap();
    for out in [d.path().join("gt"), d.path().join("gt.npz")] {
        export(d.path(), &split, &out)
            .assert()
            .failure()
            .stderr(contains(
                "0000000007.bin: velodyne file size 151 bytes is not a multiple of 16",
            ))
            .stderr(contains("split line 2"));
        assert_no_output(&out);
    }
}

#[test]
fn calib_without_p_rect_02_is_an_error() {
    let d = tempfile::tempdir().unwrap();
    let split = tree(d.path());
    let calib = d.path().join("2011_09_26/calib_cam_to_cam.txt");
    fs::write(&calib, CAM.replace("P_rect_02", "P_rect_00")).unwrap();
    let out = d.path().join("gt");
    export(d.path(), &split, &out)
        .assert()
        .failure()
        .stderr(contains("calib_cam_to_cam.txt: missing key `P_rect_02`"));
    assert_no_output(&out);
}

#[test]
fn split_line_naming_a_missing_file_is_an_error() {
    let d = tempfile::tempdir().unwrap();
    let split = tree(d.path());
    fs::write(&split, format!("{DRIVE} 3 l\n{DRIVE} 99 l\n")).unwrap();
    let out = d.path().join("gt");
    export(d.path(), &split, &out)
        .assert()
        .failure()
        .stderr(contains("split line 2"))
        .stderr(contains("cannot read"))
        .stderr(contains("0000000099.bin"));
    assert_no_output(&out);
    // --keep-going writes the frames that work and still fails with a summary.
    export(d.path(), &split, &out)
        .arg("--keep-going")
        .assert()
        .failure()
        .stderr(contains("1 of 2 frames failed"));
    assert!(out.join("000000.npy").is_file() && !out.join("000001.npy").exists());
}

#[test]
fn bad_split_files_are_errors() {
    let d = tempfile::tempdir().unwrap();
    tree(d.path());
    let out = d.path().join("gt");
    let split = d.path().join("bad.txt");
    fs::write(&split, format!("{DRIVE} 3 l\n{DRIVE} 3 x\n")).unwrap();
    export(d.path(), &split, &out)
        .assert()
        .failure()
        .stderr(contains("bad.txt: line 2: side `x` is not `l` or `r`"));
    fs::write(&split, "\n").unwrap();
    export(d.path(), &split, &out)
        .assert()
        .failure()
        .stderr(contains("the split list is empty"));
    export(d.path(), &d.path().join("nope.txt"), &out)
        .assert()
        .failure()
        .stderr(contains("cannot read"));
    assert_no_output(&out);
}

#[test]
fn improved_ground_truth_png() {
    let d = tempfile::tempdir().unwrap();
    let split = tree(d.path());
    let dir = d
        .path()
        .join("val/2011_09_26_drive_0001_sync/proj_depth/groundtruth/image_02");
    fs::create_dir_all(&dir).unwrap();
    let vals: Vec<u16> = (0..12).map(|i| i * 300).collect();
    let png = planedepth_io::image::encode_png16(&vals, 4, 3).unwrap();
    fs::write(dir.join("0000000003.png"), &png).unwrap();
    let out = d.path().join("imp");
    // Frame 7 has no PNG: an error naming the places searched, and no output.
    export(d.path(), &split, &out)
        .args(["--source", "improved"])
        .assert()
        .failure()
        .stderr(contains("improved ground truth for"))
        .stderr(contains("0000000007.png"));
    assert_no_output(&out);
    fs::write(dir.join("0000000007.png"), &png).unwrap();
    export(d.path(), &split, &out)
        .args(["--source", "improved", "--png-scale", "255"])
        .assert()
        .success();
    let a = decode_f32(&fs::read(out.join("000001.npy")).unwrap(), "a").unwrap();
    assert_eq!(a.shape, vec![3, 4]);
    assert_eq!(a.data[1], 300.0 / 255.0);
    // An 8-bit PNG is rejected.
    let img = image::GrayImage::new(4, 3);
    img.save(dir.join("0000000007.png")).unwrap();
    let out2 = d.path().join("imp2");
    export(d.path(), &split, &out2)
        .args(["--source", "improved"])
        .assert()
        .failure()
        .stderr(contains("expected a 16-bit grayscale PNG"));
    assert_no_output(&out2);
}
