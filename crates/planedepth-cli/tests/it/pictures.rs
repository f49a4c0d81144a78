//! The pictures of `planedepth infer` (`_color.png`, `_confidence.png`, `_bev.png`,
//! `_panel.png`), encoded from a known frame and decoded again: size, the map unchanged in
//! the top-left corner, the legend strip present (colour bar ends, white text), colours at
//! known values.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use image::{DynamicImage, GenericImageView};
use planedepth::InputPrediction;
use planedepth_cli::render::colormap::{colorize_disparity, MAGMA};
use planedepth_cli::render::legend;
use planedepth_cli::render::picture::{DepthRange, PictureOptions};
use planedepth_cli::render::{encode, Frame, OutputKind};

const W: usize = 300;
const H: usize = 90;
/// 0.54 m × 0.58·W px, the KITTI convention at this width.
const BF: f32 = 0.54 * 0.58 * W as f32;
const GREEN: [u8; 3] = [10, 200, 10];

/// Depth from 50 m (top row) to 5 m (bottom row); ground in the bottom half; confidence
/// rising from 0 (left) to 1 (right); a green input.
fn frame() -> InputPrediction {
    let mut depth = Vec::new();
    let mut ground = Vec::new();
    let mut conf = Vec::new();
    for v in 0..H {
        for u in 0..W {
            depth.push(50.0 - 45.0 * v as f32 / (H - 1) as f32);
            ground.push(if v >= H / 2 { 1.0 } else { 0.0 });
            conf.push(u as f32 / (W - 1) as f32);
        }
    }
    InputPrediction {
        width: W,
        height: H,
        disparity: depth.iter().map(|z| BF / z).collect(),
        depth_m: depth,
        ground_prob: ground,
        confidence: conf,
        intrinsics: [
            0.58 * W as f32,
            1.92 * H as f32,
            W as f32 / 2.0,
            H as f32 / 2.0,
        ],
        band: planedepth::Band {
            x: 0,
            y: 0,
            width: W,
            height: H,
        },
    }
}

fn picture(kind: OutputKind, opts: &PictureOptions) -> DynamicImage {
    let (pred, rgb) = (frame(), GREEN.repeat(W * H));
    let bytes = encode(kind, &Frame::new(&pred, &rgb), "", opts).unwrap();
    image::load_from_memory(&bytes).unwrap()
}

fn rgb(img: &DynamicImage, x: u32, y: u32) -> [u8; 3] {
    let p = img.get_pixel(x, y).0;
    [p[0], p[1], p[2]]
}

fn white_pixels(img: &DynamicImage, rows: std::ops::Range<u32>) -> usize {
    rows.flat_map(|y| (0..img.width()).map(move |x| (x, y)))
        .filter(|&(x, y)| rgb(img, x, y) == legend::FG)
        .count()
}

const LEGEND: PictureOptions = PictureOptions {
    legend: true,
    depth_range: None,
};

#[test]
fn color_has_the_map_then_a_colour_bar_in_metres() {
    let img = picture(OutputKind::Color, &LEGEND);
    let strip = legend::strip_height(1) as u32;
    assert_eq!((img.width(), img.height()), (W as u32, H as u32 + strip));
    let want = colorize_disparity(&frame().disparity);
    let map: Vec<u8> = img.to_rgb8().as_raw()[..W * H * 3].to_vec();
    assert_eq!(
        map, want,
        "the map is monodepth2's colouring, untouched by the legend"
    );
    let bar_y = H as u32 + legend::bar_top(1) as u32 + 2;
    assert_eq!(rgb(&img, 4, bar_y), MAGMA[0]);
    assert_eq!(rgb(&img, W as u32 - 5, bar_y), MAGMA[255]);
    let h = H as u32;
    assert!(white_pixels(&img, h + 3..h + 10) > 30, "caption");
    assert!(white_pixels(&img, h + 27..h + 34) > 30, "metre labels");

    let bare = picture(
        OutputKind::Color,
        &PictureOptions {
            legend: false,
            depth_range: None,
        },
    );
    assert_eq!((bare.width(), bare.height()), (W as u32, H as u32));
    assert_eq!(bare.to_rgb8().into_raw(), want);
}

#[test]
fn depth_range_fixes_the_colours_in_metres() {
    // 50 m (top row) is the far end of 5..50, 5 m (bottom row) the near end; 10 m sits at
    // disparity fraction (1/10 - 1/50) / (1/5 - 1/50) = 4/9 of the scale.
    let opts = PictureOptions {
        legend: false,
        depth_range: Some(DepthRange {
            min_m: 5.0,
            max_m: 50.0,
        }),
    };
    let img = picture(OutputKind::Color, &opts);
    assert_eq!(rgb(&img, 0, 0), MAGMA[0]);
    assert_eq!(rgb(&img, 0, H as u32 - 1), MAGMA[255]);
    let wide = picture(
        OutputKind::Color,
        &PictureOptions {
            depth_range: Some(DepthRange {
                min_m: 1.0,
                max_m: 100.0,
            }),
            ..opts
        },
    );
    assert_ne!(
        rgb(&wide, 0, H as u32 - 1),
        MAGMA[255],
        "5 m is not the top of 1..100 m"
    );
}

#[test]
fn confidence_is_grey_with_its_meaning_below() {
    let img = picture(OutputKind::Confidence, &LEGEND);
    assert_eq!(img.color(), image::ColorType::L8);
    let strip = legend::strip_height(1) as u32;
    assert_eq!((img.width(), img.height()), (W as u32, H as u32 + strip));
    let g = img.to_luma8();
    assert_eq!(g.get_pixel(0, 0).0[0], 0);
    assert_eq!(g.get_pixel(W as u32 - 1, 0).0[0], 255);
    let bar_y = H as u32 + legend::bar_top(1) as u32 + 2;
    assert_eq!(g.get_pixel(4, bar_y).0[0], 0);
    assert_eq!(g.get_pixel(W as u32 - 5, bar_y).0[0], 255);
    let labels = (H as u32 + 27..H as u32 + 34)
        .flat_map(|y| (0..W as u32).map(move |x| (x, y)))
        .filter(|&(x, y)| g.get_pixel(x, y).0[0] == 255)
        .count();
    assert!(labels > 40, "0 UNSURE / 1 SURE");
    let bare = picture(OutputKind::Confidence, &PictureOptions::default());
    assert_eq!((bare.width(), bare.height()), (W as u32, H as u32));
}

#[test]
fn bev_has_rings_camera_and_a_ground_tint_that_is_not_green() {
    let img = picture(OutputKind::Bev, &LEGEND);
    assert_eq!((img.width(), img.height()), (400, 400));
    let tinted = planedepth_cli::render::bev::tint(GREEN);
    assert!(
        tinted[1] < tinted[0].max(tinted[2]),
        "{tinted:?} reads as green"
    );
    let pixels: Vec<[u8; 3]> = img.to_rgb8().pixels().map(|p| p.0).collect();
    assert!(pixels.contains(&tinted), "ground points are tinted");
    assert!(pixels.contains(&GREEN), "other points keep their colour");
    for r in [100, 200, 300] {
        assert_eq!(rgb(&img, 200, 400 - r), planedepth_cli::render::bev::RING);
    }
    assert_eq!(rgb(&img, 200, 398), planedepth_cli::render::bev::CAMERA);
    assert!(white_pixels(&img, 2..10) > 20, "FORWARD");
}

#[test]
fn panel_puts_four_captioned_tiles_side_by_side() {
    let img = picture(OutputKind::Panel, &LEGEND);
    let lay = planedepth_cli::render::panel::Layout::new(W, H, true);
    let (pw, ph) = lay.size();
    assert_eq!((img.width(), img.height()), (pw as u32, ph as u32));
    assert_eq!((pw, ph), (4 * W + 12, 11 + H + 40));
    let top = lay.caption_h as u32;
    let x = |i: usize| lay.tile_x(i) as u32;
    assert_eq!(rgb(&img, x(0) + 10, top + 10), GREEN, "input");
    assert_eq!(rgb(&img, x(1) + 10, top), MAGMA[0], "far depth");
    assert_eq!(rgb(&img, x(2) + 10, top + 10), GREEN, "not ground");
    let ground = rgb(&img, x(2) + 10, top + H as u32 - 2);
    assert_eq!(ground, planedepth_cli::render::bev::tint(GREEN), "ground");
    assert_eq!(rgb(&img, x(3), top + 10), [0, 0, 0], "confidence 0");
    assert_eq!(
        rgb(&img, x(3) + W as u32 - 1, top + 10),
        [255; 3],
        "confidence 1"
    );
    assert!(white_pixels(&img, 2..9) > 4 * 20, "captions");
    let bar_y = top + H as u32 + legend::bar_top(1) as u32 + 2;
    assert_eq!(rgb(&img, x(1) + 4, bar_y), MAGMA[0], "depth legend");
    assert_eq!(
        rgb(&img, x(3) + W as u32 - 5, bar_y),
        [255; 3],
        "confidence legend"
    );
}
