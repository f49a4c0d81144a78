//! Decoding inputs for `planedepth infer`: EXIF orientation applied (a JPEG tagged
//! Orientation=6, built here), WebP, BMP and TIFF read like PNG, and a directory without a
//! supported image says what it skipped and why.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::Cursor;

use assert_cmd::Command;
use image::{ImageFormat, Rgb, RgbImage};
use planedepth_cli::decode::decode_upright;
use predicates::prelude::*;
use predicates::str::contains;

const RED: Rgb<u8> = Rgb([230, 20, 20]);
const BLUE: Rgb<u8> = Rgb([20, 20, 230]);

/// 40×20, red left half, blue right half.
fn halves() -> RgbImage {
    RgbImage::from_fn(40, 20, |x, _| if x < 20 { RED } else { BLUE })
}

fn encoded(img: &RgbImage, format: ImageFormat) -> Vec<u8> {
    let mut buf = Cursor::new(Vec::new());
    img.write_to(&mut buf, format).unwrap();
    buf.into_inner()
}

/// An APP1 EXIF segment holding one IFD entry: Orientation (0x0112, SHORT) = `value`.
fn exif_orientation(value: u16) -> Vec<u8> {
    let mut tiff = b"II*\0".to_vec();
    tiff.extend(8u32.to_le_bytes()); // offset of IFD0
    tiff.extend(1u16.to_le_bytes()); // one entry
    tiff.extend(0x0112u16.to_le_bytes());
    tiff.extend(3u16.to_le_bytes()); // SHORT
    tiff.extend(1u32.to_le_bytes()); // count
    tiff.extend(value.to_le_bytes());
    tiff.extend(0u16.to_le_bytes()); // value padding
    tiff.extend(0u32.to_le_bytes()); // no next IFD
    let mut payload = b"Exif\0\0".to_vec();
    payload.extend(tiff);
    let mut seg = vec![0xFF, 0xE1];
    seg.extend(((payload.len() + 2) as u16).to_be_bytes());
    seg.extend(payload);
    seg
}

fn close(a: Rgb<u8>, b: Rgb<u8>) -> bool {
    a.0.iter().zip(b.0).all(|(x, y)| x.abs_diff(y) <= 12)
}

#[test]
fn jpeg_tagged_orientation_6_is_decoded_upright() {
    let jpeg = encoded(&halves(), ImageFormat::Jpeg);
    assert_eq!(&jpeg[..2], &[0xFF, 0xD8]);
    let mut tagged = jpeg[..2].to_vec();
    tagged.extend(exif_orientation(6));
    tagged.extend(&jpeg[2..]);
    // Orientation 6: the stored picture is shown turned 90° clockwise, so its left half (red)
    // becomes the top.
    let img = decode_upright(&tagged).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (20, 40));
    assert!(
        close(*img.get_pixel(10, 5), RED),
        "{:?}",
        img.get_pixel(10, 5)
    );
    assert!(
        close(*img.get_pixel(10, 35), BLUE),
        "{:?}",
        img.get_pixel(10, 35)
    );
    // infer processes it upright: its depth map is 20 wide and 40 tall.
    let d = tempfile::tempdir().unwrap();
    let photo = d.path().join("phone.jpg");
    std::fs::write(&photo, &tagged).unwrap();
    Command::cargo_bin("planedepth")
        .unwrap()
        .current_dir(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../.."))
        .env_remove("ORT_DYLIB_PATH")
        .arg("infer")
        .arg(&photo)
        .arg("--out")
        .arg(d.path().join("out"))
        .args(["--outputs", "depth-npy", "--threads", "1", "-q"])
        .assert()
        .success();
    let npy = std::fs::read(d.path().join("out/phone_depth.npy")).unwrap();
    let depth = planedepth_io::npy::decode_f32(&npy, "phone_depth.npy").unwrap();
    assert_eq!(depth.shape, vec![40, 20]);
    // Untagged, the same data stays as stored.
    let plain = decode_upright(&jpeg).unwrap().to_rgb8();
    assert_eq!(plain.dimensions(), (40, 20));
    assert!(close(*plain.get_pixel(5, 10), RED));
}

#[test]
fn webp_bmp_and_tiff_are_read() {
    let want = halves();
    for format in [ImageFormat::WebP, ImageFormat::Bmp, ImageFormat::Tiff] {
        let img = decode_upright(&encoded(&want, format)).unwrap().to_rgb8();
        assert_eq!(img, want, "{format:?} (lossless) reads back exactly");
    }
}

#[test]
fn a_directory_of_unsupported_files_says_what_it_skipped() {
    let d = tempfile::tempdir().unwrap();
    let frames = d.path().join("frames");
    std::fs::create_dir(&frames).unwrap();
    std::fs::write(frames.join("a.gif"), b"GIF89a").unwrap();
    std::fs::write(frames.join("b.gif"), b"GIF89a").unwrap();
    std::fs::write(frames.join("notes.txt"), b"hi").unwrap();
    Command::cargo_bin("planedepth")
        .unwrap()
        .arg("infer")
        .arg(&frames)
        .arg("--out")
        .arg(d.path().join("out"))
        .assert()
        .code(1)
        .stderr(
            contains(
                "has no image: 3 files skipped (2 .gif, 1 .txt): not PNG, JPEG, WebP, BMP or TIFF",
            )
            .and(contains("no input images")),
        );
    assert!(!d.path().join("out").exists());
}
