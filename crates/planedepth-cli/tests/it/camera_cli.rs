//! `infer --camera` and `--fit` on the bundled model: a JPEG with an EXIF
//! `FocalLengthIn35mmFilm` (built here) has its depth scaled by exactly f_exif / f_kitti
//! against the same JPEG without EXIF, and `--camera kitti` gives the old depth bit for bit;
//! `--fit crop` on a 4:3 frame gives, inside its band, the depth of the band alone (same fx)
//! and NaN / 0 / no points outside it.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::Cursor;
use std::path::{Path, PathBuf};

use assert_cmd::Command;
use planedepth_cli::exif::testing::{app1, block};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn infer(inputs: &[&Path], out: &Path, extra: &[&str]) -> (bool, String) {
    let o = Command::cargo_bin("planedepth")
        .unwrap()
        .current_dir(repo())
        .env_remove("ORT_DYLIB_PATH")
        .env_remove("PLANEDEPTH_MODEL")
        .arg("infer")
        .args(inputs)
        .arg("--out")
        .arg(out)
        .args(["--threads", "1"])
        .args(extra)
        .output()
        .unwrap();
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn npy(path: &Path) -> (Vec<usize>, Vec<f32>) {
    let a = planedepth_io::npy::decode_f32(&std::fs::read(path).unwrap(), "npy").unwrap();
    (a.shape, a.data)
}

fn example() -> image::RgbImage {
    image::open(repo().join("examples/synth_0012.png"))
        .unwrap()
        .to_rgb8()
}

#[test]
fn exif_focal_length_scales_depth_and_camera_kitti_restores_the_default() {
    let d = tempfile::tempdir().unwrap();
    let img = example();
    let (w, h) = (img.width() as f64, img.height() as f64);
    let mut jpeg = Cursor::new(Vec::new());
    img.write_to(&mut jpeg, image::ImageFormat::Jpeg).unwrap();
    let jpeg = jpeg.into_inner();
    let mut tagged = jpeg[..2].to_vec();
    tagged.extend(app1(&block(&[(0xA405, 28)], &[])));
    tagged.extend(&jpeg[2..]);
    let (plain_p, exif_p) = (d.path().join("plain.jpg"), d.path().join("IMG_1.jpg"));
    std::fs::write(&plain_p, &jpeg).unwrap();
    std::fs::write(&exif_p, &tagged).unwrap();
    let out = d.path().join("out");
    let (ok, err) = infer(&[&plain_p, &exif_p], &out, &["--outputs", "depth-npy,ply"]);
    assert!(ok, "{err}");
    assert!(
        err.contains("note: 1 frame used its EXIF focal length (")
            && err.contains("IMG_1.jpg); 1 frame had none and used the KITTI default ("),
        "{err}"
    );
    let (_, plain) = npy(&out.join("plain_depth.npy"));
    let (shape, exif) = npy(&out.join("IMG_1_depth.npy"));
    assert_eq!(shape, [h as usize, w as usize]);
    let f_exif = (28.0 / 43.27 * (w * w + h * h).sqrt()) as f32;
    let f_kitti = 0.58f32 * w as f32;
    let ratio = f_exif / f_kitti;
    assert!(
        (ratio - 1.0).abs() > 0.05,
        "the test needs a visible change"
    );
    for (&a, &b) in plain.iter().zip(&exif) {
        assert!(a > 0.0);
        assert!(
            (b / a - ratio).abs() <= 2e-6 * ratio,
            "{b} / {a} vs {ratio}"
        );
    }
    let ply = std::fs::read(out.join("IMG_1.ply")).unwrap();
    let head = String::from_utf8_lossy(&ply[..600]).into_owned();
    assert!(
        head.contains(&format!(
            "intrinsics fx {f_exif} fy {f_exif} cx {} cy {}",
            w / 2.0,
            h / 2.0
        )) && head.contains("from EXIF FocalLengthIn35mmFilm (28 mm"),
        "{head}"
    );
    // --camera kitti: the EXIF photo's depth is the plain one, bit for bit, and no note.
    let out_k = d.path().join("kitti");
    let (ok, err) = infer(
        &[&exif_p],
        &out_k,
        &["--outputs", "depth-npy", "--camera", "kitti"],
    );
    assert!(ok && !err.contains("EXIF"), "{err}");
    assert_eq!(npy(&out_k.join("IMG_1_depth.npy")).1, plain);
    // --intrinsics decides alone: --camera with it is a usage error.
    let o = Command::cargo_bin("planedepth")
        .unwrap()
        .current_dir(repo())
        .args(["infer", "x.png", "--out", "o", "--camera", "kitti"])
        .args(["--intrinsics", "1,1,1,1"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn crop_is_the_band_alone_in_the_frames_camera_and_nothing_outside() {
    let d = tempfile::tempdir().unwrap();
    // The example's left 564 columns (the model's 3:1) as the band of a 564×423 (4:3)
    // frame at rows 118..306 (--crop-y 0.5), other content above and below.
    let ex = example();
    let band = image::imageops::crop_imm(&ex, 0, 0, 564, 188).to_image();
    let mut tall = image::RgbImage::from_fn(564, 423, |x, y| {
        image::Rgb([(x * 7) as u8, 90, (y * 3) as u8])
    });
    image::imageops::replace(&mut tall, &band, 0, 118);
    let (band_p, tall_p) = (d.path().join("band.png"), d.path().join("tall.png"));
    band.save(&band_p).unwrap();
    tall.save(&tall_p).unwrap();
    let outputs = "depth-npy,disp-npy,depth-png,ply,ground,color,confidence,panel";
    let out = d.path().join("out");
    let (ok, err) = infer(
        &[&band_p],
        &out,
        &["--outputs", outputs, "--camera", "kitti"],
    );
    assert!(ok, "{err}");
    let (ok, err) = infer(
        &[&tall_p],
        &out,
        &["--outputs", outputs, "--camera", "kitti", "--fit", "crop"],
    );
    assert!(ok, "{err}");
    assert!(
        !err.contains("squashed"),
        "no aspect warning with --fit crop: {err}"
    );
    let (w, rows) = (564, 118..306);
    for map in ["depth", "disp"] {
        let (_, b) = npy(&out.join(format!("band_{map}.npy")));
        let (shape, t) = npy(&out.join(format!("tall_{map}.npy")));
        assert_eq!(shape, [423, 564]);
        assert_eq!(
            &t[rows.start * w..rows.end * w],
            &b[..],
            "{map} inside the band"
        );
        let outside = t[..rows.start * w].iter().chain(&t[rows.end * w..]);
        assert!(outside.into_iter().all(|v| v.is_nan()), "{map} outside");
    }
    let png = image::open(out.join("tall_depth.png")).unwrap().to_luma16();
    assert_eq!(png.get_pixel(10, 10).0, [0]);
    assert!(png.get_pixel(10, 200).0[0] > 0);
    let ground = image::open(out.join("tall_ground.png")).unwrap().to_luma8();
    assert_eq!(ground.get_pixel(10, 10).0, [128]);
    // The same number of points (x, z the same; y shifted by the band's place).
    let count = |name: &str| {
        let ply = std::fs::read(out.join(name)).unwrap();
        let head = String::from_utf8_lossy(&ply[..600]).into_owned();
        let n = head.split("element vertex ").nth(1).unwrap();
        n.split('\n').next().unwrap().parse::<usize>().unwrap()
    };
    assert_eq!(count("tall.ply"), count("band.ply"));
    // The pictures hatch what lies outside: two greys, no magma.
    let color = image::open(out.join("tall_color.png")).unwrap().to_rgb8();
    let top: std::collections::BTreeSet<[u8; 3]> =
        (0..100).map(|x| color.get_pixel(x, 50).0).collect();
    assert_eq!(top.into_iter().collect::<Vec<_>>(), [[72; 3], [112; 3]]);
    // --crop-y belongs to --fit crop and lies in [0, 1].
    for bad in [
        &["--crop-y", "0.2"][..],
        &["--fit", "crop", "--crop-y", "1.5"],
    ] {
        let (ok, err) = infer(&[&tall_p], &d.path().join("bad"), bad);
        assert!(!ok && err.contains("crop-y"), "{err}");
    }
}
