//! Pictures at any size: on a 64×48 and a 4000×3000 frame the captions and colour-bar labels
//! of `_color.png`, `_confidence.png` and `_panel.png` lie inside the picture and apart from
//! each other (the layout's boxes, and the white pixels of the decoded PNGs), the text grows
//! with the picture, and the colour bar's ticks are spread by pixels with the far limit named.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use planedepth::InputPrediction;
use planedepth_cli::render::canvas::{check_apart_and_inside, scale_for, Rect};
use planedepth_cli::render::picture::{self, DepthRange, PictureOptions};
use planedepth_cli::render::{encode, font, legend, panel, Frame, OutputKind};

/// Depth from 80 m (top row) to 3 m (bottom row), confidence 0 (left) to 1 (right).
fn frame(w: usize, h: usize) -> InputPrediction {
    let bf = 0.54 * 0.58 * w as f32;
    let mut depth = Vec::with_capacity(w * h);
    let mut conf = Vec::with_capacity(w * h);
    for v in 0..h {
        for u in 0..w {
            depth.push(80.0 - 77.0 * v as f32 / (h - 1) as f32);
            conf.push(u as f32 / (w - 1) as f32);
        }
    }
    InputPrediction {
        width: w,
        height: h,
        disparity: depth.iter().map(|z| bf / z).collect(),
        depth_m: depth,
        ground_prob: vec![0.0; w * h],
        confidence: conf,
        intrinsics: [
            0.58 * w as f32,
            1.92 * h as f32,
            w as f32 / 2.0,
            h as f32 / 2.0,
        ],
        band: planedepth::Band {
            x: 0,
            y: 0,
            width: w,
            height: h,
        },
    }
}

const KINDS: [OutputKind; 3] = [OutputKind::Color, OutputKind::Confidence, OutputKind::Panel];

fn options() -> [PictureOptions; 2] {
    [
        PictureOptions {
            legend: true,
            depth_range: None,
        },
        PictureOptions {
            legend: true,
            depth_range: Some(DepthRange {
                min_m: 1.0,
                max_m: 80.0,
            }),
        },
    ]
}

#[test]
fn labels_lie_inside_and_apart_at_64x48_and_4000x3000() {
    for (w, h) in [(64, 48), (4000, 3000)] {
        let pred = frame(w, h);
        let rgb = vec![90u8; w * h * 3];
        let f = Frame::new(&pred, &rgb);
        for opts in options() {
            for kind in KINDS {
                let ((pw, ph), boxes) = picture::label_boxes(kind, &f, &opts);
                let what = format!("{kind:?} of {w}x{h}, {opts:?}");
                check_apart_and_inside(&boxes, pw, ph).unwrap_or_else(|e| panic!("{what}: {e}"));
                let expected = match kind {
                    OutputKind::Panel => 4 + 1 + 2,
                    _ => 1 + 2,
                };
                assert!(boxes.len() >= expected, "{what}: {boxes:?}");
                // Legible: text at least 1/72 of the picture's width tall (63 px at 4000).
                let tallest = boxes.iter().map(|b| b.h).max().unwrap();
                let drawn_w = match kind {
                    OutputKind::Panel => panel::Layout::new(w, h, true).col_w,
                    _ => pw,
                };
                assert!(tallest * 72 >= drawn_w, "{what}: text {tallest} px tall");
            }
        }
        let s = scale_for(4000);
        assert_eq!(font::text_height(s), 63);
    }
}

/// Decodes `kind`'s picture and checks that every white pixel of its caption and label rows
/// lies in a label box, and that every box holds white pixels (it was drawn).
fn white_pixels_stay_in_boxes(kind: OutputKind, w: usize, h: usize, opts: &PictureOptions) {
    let pred = frame(w, h);
    let rgb = vec![90u8; w * h * 3];
    let f = Frame::new(&pred, &rgb);
    let ((pw, ph), boxes) = picture::label_boxes(kind, &f, opts);
    let img = image::load_from_memory(&encode(kind, &f, "", opts).unwrap())
        .unwrap()
        .to_rgb8();
    assert_eq!((img.width() as usize, img.height() as usize), (pw, ph));
    // The text rows: the caption row of a panel, and each strip's caption and label rows.
    let mut rows: Vec<std::ops::Range<usize>> = Vec::new();
    let (y0, s) = match kind {
        OutputKind::Panel => {
            let lay = panel::Layout::new(w, h, true);
            rows.push(0..lay.caption_h);
            (lay.caption_h + lay.tile_h, lay.scale)
        }
        _ => (h, scale_for(pw)),
    };
    rows.push(y0 + 3 * s..y0 + 10 * s);
    rows.push(y0 + 27 * s..y0 + 34 * s);
    let mut lit = vec![0usize; boxes.len()];
    for y in rows.into_iter().flatten() {
        for x in 0..pw {
            if img.get_pixel(x as u32, y as u32).0 != legend::FG {
                continue;
            }
            let inside: Vec<usize> = (0..boxes.len())
                .filter(|&i| boxes[i].contains(x, y))
                .collect();
            assert_eq!(
                inside.len(),
                1,
                "{kind:?} {w}x{h}: white ({x}, {y}) in boxes {inside:?}"
            );
            lit[inside[0]] += 1;
        }
    }
    let empty: Vec<&Rect> = boxes
        .iter()
        .zip(&lit)
        .filter(|(_, &n)| n == 0)
        .map(|(b, _)| b)
        .collect();
    assert!(
        empty.is_empty(),
        "{kind:?} {w}x{h}: nothing drawn in {empty:?}"
    );
}

#[test]
fn rendered_text_stays_in_its_boxes() {
    for opts in options() {
        for kind in KINDS {
            white_pixels_stay_in_boxes(kind, 64, 48, &opts);
        }
    }
    white_pixels_stay_in_boxes(OutputKind::Color, 4000, 3000, &options()[1]);
    white_pixels_stay_in_boxes(OutputKind::Panel, 4000, 3000, &options()[0]);
}

#[test]
fn colour_bar_ticks_are_spread_by_pixels_and_name_the_far_limit() {
    for (w, h) in [(64, 48), (1242, 375), (4000, 3000)] {
        let pred = frame(w, h);
        let f = Frame::new(&pred, &[]);
        let opts = options()[1];
        let ((pw, _), _) = picture::label_boxes(OutputKind::Color, &f, &opts);
        let scale = picture::depth_scale(&f, &opts);
        let lay = picture::depth_legend_layout(0, h, pw, &scale);
        let labels: Vec<(String, Rect)> =
            lay.ticks.iter().filter_map(|t| t.label.clone()).collect();
        assert_eq!(labels[0].0, "≥80", "{w}x{h}: the far limit at the left end");
        assert!(labels.len() >= 4, "{w}x{h}: {labels:?}");
        let gap = legend::min_label_gap(lay.bar.w, scale_for(pw));
        for pair in labels.windows(2) {
            assert!(
                pair[0].1.x + pair[0].1.w + gap <= pair[1].1.x,
                "{w}x{h}: labels closer than {gap} px: {labels:?}"
            );
        }
        // Not crowded at the far end: the near half of the bar has labels too.
        let mid = lay.bar.x + lay.bar.w / 2;
        assert!(labels.iter().any(|(_, r)| r.x > mid), "{w}x{h}: {labels:?}");
    }
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

#[test]
fn infer_writes_the_pictures_of_a_64x48_frame() {
    let d = tempfile::tempdir().unwrap();
    let src = d.path().join("tiny.png");
    image::RgbImage::from_fn(64, 48, |x, y| {
        image::Rgb([(x * 4) as u8, (y * 5) as u8, 90])
    })
    .save(&src)
    .unwrap();
    let out = d.path().join("out");
    let o = assert_cmd::Command::cargo_bin("planedepth")
        .unwrap()
        .current_dir(repo())
        .env_remove("ORT_DYLIB_PATH")
        .env_remove("PLANEDEPTH_MODEL")
        .args(["infer", "--outputs", "color,panel,confidence,bev", "-q"])
        .arg(&src)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let size = |name: &str| image::image_dimensions(out.join(name)).unwrap();
    let strip = legend::strip_height(1) as u32;
    assert_eq!(size("tiny_color.png"), (240, 48 + strip));
    assert_eq!(size("tiny_confidence.png"), (240, 48 + strip));
    // 64 px tiles are doubled into 128-px columns, where the captions fit.
    let lay = panel::Layout::new(64, 48, true);
    assert_eq!((lay.tile_w, lay.tile_h, lay.col_w), (128, 96, 128));
    let (pw, ph) = lay.size();
    assert_eq!(size("tiny_panel.png"), (pw as u32, ph as u32));
    assert_eq!(size("tiny_bev.png"), (400, 400));
}
