//! Large photos: a 48 MP JPEG is accepted and, by default, written at a long side of 4096
//! with the metric depth of the full frame; `--output-size network` writes the network's
//! size; `--output-size input` is refused over 40 MP; a photo over 200 MP is refused on its
//! header.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;

use assert_cmd::Command;
use predicates::prelude::*;
use predicates::str::contains;

fn cmd() -> Command {
    let mut c = Command::cargo_bin("planedepth").unwrap();
    c.current_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("../.."))
        .env_remove("ORT_DYLIB_PATH");
    c
}

fn infer(input: &Path, out: &Path, extra: &[&str]) -> Command {
    let mut c = cmd();
    c.arg("infer")
        .arg(input)
        .arg("--out")
        .arg(out)
        .args(["--outputs", "depth-npy,color", "--threads", "2"])
        .args(extra);
    c
}

fn depth(path: &Path) -> (Vec<usize>, Vec<f32>) {
    let bytes = std::fs::read(path).unwrap();
    let a = planedepth_io::npy::decode_f32(&bytes, "depth").unwrap();
    (a.shape, a.data)
}

fn median(v: &[f32]) -> f32 {
    let mut v: Vec<f32> = v.iter().copied().filter(|d| *d > 0.0).collect();
    v.sort_by(f32::total_cmp);
    v[v.len() / 2]
}

/// The model's input size from `planedepth info`.
fn network_size() -> (usize, usize) {
    let out = cmd().arg("info").output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    let field = |k: &str| -> usize {
        let line = text
            .lines()
            .find(|l| l.trim_start().starts_with(&format!("{k}: ")))
            .unwrap();
        line.split(": ").nth(1).unwrap().trim().parse().unwrap()
    };
    (field("width"), field("height"))
}

#[test]
fn a_48_mp_jpeg_is_shrunk_to_its_output_size_with_the_full_frames_camera() {
    let d = tempfile::tempdir().unwrap();
    let photo = d.path().join("big.jpg");
    // 8000x6000: a horizon-like gradient, so the depth varies.
    let img = image::RgbImage::from_fn(8000, 6000, |x, y| {
        image::Rgb([(x / 32) as u8, (y / 24) as u8, ((x + y) / 56) as u8])
    });
    img.save(&photo).unwrap();
    drop(img);
    let out = d.path().join("default");
    infer(&photo, &out, &[]).assert().success().stderr(contains(
        "--output-size max-side=4096 (the first: 8000x6000)",
    ));
    let (shape, default) = depth(&out.join("big_depth.npy"));
    assert_eq!(shape, [3072, 4096]);
    let color = image::open(out.join("big_color.png")).unwrap();
    assert_eq!(color.width(), 4096);
    assert!(color.height() >= 3072);
    // The KITTI camera of the full 8000x6000 frame, given as fixed intrinsics, gives the
    // default's depth: the intrinsics are scaled to the 4096x3072 outputs.
    let fixed = d.path().join("fixed");
    infer(
        &photo,
        &fixed,
        &[
            "--intrinsics",
            &format!("{},11520,4000,3000", 0.58f32 * 8000.0),
        ],
    )
    .assert()
    .success();
    let (_, with_k) = depth(&fixed.join("big_depth.npy"));
    for (a, b) in default.iter().zip(&with_k) {
        assert!((a - b).abs() <= 1e-4 * a.abs().max(1e-3), "{a} {b}");
    }
    // At the network size: its shape, and the same metric scale (fixed intrinsics too).
    let (nw, nh) = network_size();
    let net = d.path().join("net");
    infer(
        &photo,
        &net,
        &[
            "--output-size",
            "network",
            "--intrinsics",
            &format!("{},11520,4000,3000", 0.58f32 * 8000.0),
        ],
    )
    .assert()
    .success();
    let (shape, at_net) = depth(&net.join("big_depth.npy"));
    assert_eq!(shape, [nh, nw]);
    let ratio = median(&at_net) / median(&default);
    assert!((ratio - 1.0).abs() < 0.05, "median depth ratio {ratio}");
    // `input` keeps the frame's own size, at most 40 MP.
    infer(&photo, &d.path().join("input"), &["--output-size", "input"])
        .assert()
        .code(1)
        .stderr(contains("big.jpg").and(contains("over the 40 MP an output may have")));
    assert!(!d.path().join("input").join("big_depth.npy").exists());
    // `max-side N` as the issue writes it needs one argument.
    infer(&photo, &d.path().join("x"), &["--output-size", "max-side"])
        .assert()
        .code(2)
        .stderr(contains("max-side=4096"));
}

#[test]
fn a_photo_over_200_mp_is_refused_on_its_header() {
    let d = tempfile::tempdir().unwrap();
    let photo = d.path().join("huge.png");
    // A PNG declaring 20000x10001 (200.02 MP) with no pixel data.
    {
        let f = std::fs::File::create(&photo).unwrap();
        let enc = png::Encoder::new(f, 20000, 10001);
        let mut w = enc.write_header().unwrap();
        // An empty zlib stream as the only IDAT (the decoder reads the size from there).
        w.write_chunk(png::chunk::IDAT, &[0x78, 0x9c, 0x03, 0x00, 0, 0, 0, 1])
            .unwrap();
    }
    let out = d.path().join("out");
    let t0 = std::time::Instant::now();
    infer(&photo, &out, &[])
        .assert()
        .code(1)
        .stderr(contains("huge.png").and(contains(
            "is too large (20000x10001 pixels; the limit is 200000000, 200 MP",
        )));
    assert!(t0.elapsed().as_secs() < 30);
    assert!(!out.join("huge_depth.npy").exists());
}
