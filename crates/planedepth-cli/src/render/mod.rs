//! Everything `infer` writes from a prediction: the output formats (names and layouts are
//! a contract, see docs/infer.md), each encoded fully in memory, and the pictures people
//! look at (`picture`, `panel`, `bev`, with a 5×7 font on a small canvas). Nothing here
//! knows a command: it takes a [`Frame`] (a prediction at the input's size and the input's
//! colours).

pub mod bev;
pub mod canvas;
pub mod colormap;
pub mod font;
pub mod legend;
pub mod outside;
pub mod panel;
pub mod picture;
pub mod ply;

use std::io::Cursor;

use anyhow::{Context, Result};
use image::{ImageBuffer, ImageFormat, Luma, Rgb};
use planedepth::InputPrediction;

use picture::PictureOptions;
use ply::Point;

/// One output format (`--outputs` names: the kebab-case variant names).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, clap::ValueEnum)]
pub enum OutputKind {
    /// `<stem>_depth.npy`: float32 metres, H×W of the input (0 = invalid).
    DepthNpy,
    /// `<stem>_depth.png`: uint16 metres × 256 (KITTI convention), 0 = invalid.
    DepthPng,
    /// `<stem>_disp.npy`: float32 disparity in pixels of the input image width.
    DispNpy,
    /// `<stem>_color.png`: magma-coloured disparity (monodepth2: max = 95th percentile, or
    /// `--depth-range`), a colour bar in metres below it unless `--no-legend`.
    Color,
    /// `<stem>_ground.png`: uint8 0/255, ground probability > 0.5.
    Ground,
    /// `<stem>_confidence.png`: uint8, confidence × 255, a legend below it unless `--no-legend`.
    Confidence,
    /// `<stem>.ply`: coloured point cloud in metres, camera frame.
    Ply,
    /// `<stem>_bev.png`: bird's-eye view, 0–40 m ahead, ±20 m sideways, ground tinted violet,
    /// range rings every 10 m.
    Bev,
    /// `<stem>_panel.png`: input | depth | ground | confidence side by side, with captions.
    Panel,
    /// `<seq>_color.mp4`: the `_color.png` pictures of a sequence's frames as one video, on
    /// one fixed depth scale (a per-sequence output, docs/video.md).
    ColorVideo,
    /// `<seq>_ground.mp4`: the `_ground.png` masks of a sequence's frames as one video.
    GroundVideo,
    /// `<seq>_panel.mp4`: the `_panel.png` pictures of a sequence's frames as one video.
    PanelVideo,
}

impl OutputKind {
    /// The file-name suffix appended to the stem.
    pub fn suffix(self) -> &'static str {
        match self {
            OutputKind::DepthNpy => "_depth.npy",
            OutputKind::DepthPng => "_depth.png",
            OutputKind::DispNpy => "_disp.npy",
            OutputKind::Color => "_color.png",
            OutputKind::Ground => "_ground.png",
            OutputKind::Confidence => "_confidence.png",
            OutputKind::Ply => ".ply",
            OutputKind::Bev => "_bev.png",
            OutputKind::Panel => "_panel.png",
            OutputKind::ColorVideo => "_color.mp4",
            OutputKind::GroundVideo => "_ground.mp4",
            OutputKind::PanelVideo => "_panel.mp4",
        }
    }

    /// Whether this output is one video per sequence rather than a file per frame.
    pub fn is_video(self) -> bool {
        matches!(
            self,
            OutputKind::ColorVideo | OutputKind::GroundVideo | OutputKind::PanelVideo
        )
    }

    /// Whether this output needs the input image's colours.
    pub fn needs_rgb(self) -> bool {
        matches!(
            self,
            OutputKind::Ply | OutputKind::Bev | OutputKind::Panel | OutputKind::PanelVideo
        )
    }

    /// Whether this output needs the ground probability map.
    pub fn needs_ground(self) -> bool {
        matches!(
            self,
            OutputKind::Ground
                | OutputKind::Bev
                | OutputKind::Panel
                | OutputKind::GroundVideo
                | OutputKind::PanelVideo
        )
    }

    /// Whether this output needs the confidence map.
    pub fn needs_confidence(self) -> bool {
        matches!(
            self,
            OutputKind::Confidence | OutputKind::Panel | OutputKind::PanelVideo
        )
    }
}

/// One frame as the encoders see it, at the input image's resolution.
#[derive(Debug, Clone, Copy)]
pub struct Frame<'a> {
    /// Input width.
    pub width: usize,
    /// Input height.
    pub height: usize,
    /// Metric depth (metres), 0 where invalid.
    pub depth: &'a [f32],
    /// Disparity in pixels of the input width.
    pub disp: &'a [f32],
    /// Ground probability (sum of the ground-plane weights); empty unless an output needs it.
    pub ground_prob: &'a [f32],
    /// Confidence in [0, 1]; empty unless an output needs it.
    pub confidence: &'a [f32],
    /// The input's colours, interleaved RGB (empty unless a point-cloud output is requested).
    pub rgb: &'a [u8],
    /// Camera intrinsics at the input resolution (fx, fy, cx, cy), pixels.
    pub intrinsics: [f32; 4],
}

impl<'a> Frame<'a> {
    /// A prediction at its input's size and the input's colours (empty when not kept).
    pub fn new(p: &'a InputPrediction, rgb: &'a [u8]) -> Self {
        Frame {
            width: p.width,
            height: p.height,
            depth: &p.depth_m,
            disp: &p.disparity,
            ground_prob: &p.ground_prob,
            confidence: &p.confidence,
            rgb,
            intrinsics: p.intrinsics,
        }
    }

    /// Back-projects every valid pixel: `X = (u - cx) Z / fx`, `Y = (v - cy) Z / fy`, with the
    /// pixel's colour, and whether it is ground.
    pub fn points(&self) -> (Vec<Point>, Vec<bool>) {
        let [fx, fy, cx, cy] = self.intrinsics;
        let mut pts = Vec::with_capacity(self.depth.len());
        let mut ground = Vec::with_capacity(self.depth.len());
        for v in 0..self.height {
            for u in 0..self.width {
                let i = v * self.width + u;
                let z = self.depth[i];
                if !(z.is_finite() && z > 0.0) {
                    continue;
                }
                let rgb = self
                    .rgb
                    .get(i * 3..i * 3 + 3)
                    .map(|c| [c[0], c[1], c[2]])
                    .unwrap_or([255; 3]);
                pts.push(Point {
                    xyz: [(u as f32 - cx) * z / fx, (v as f32 - cy) * z / fy, z],
                    rgb,
                });
                ground.push(self.ground_prob.get(i).is_some_and(|&g| g > 0.5));
            }
        }
        (pts, ground)
    }
}

fn png_gray8(w: usize, h: usize, data: Vec<u8>) -> Result<Vec<u8>> {
    let img: ImageBuffer<Luma<u8>, Vec<u8>> = ImageBuffer::from_raw(w as u32, h as u32, data)
        .context("grey image buffer has the wrong size")?;
    let mut buf = Cursor::new(Vec::new());
    img.write_to(&mut buf, ImageFormat::Png)
        .context("PNG encoding failed")?;
    Ok(buf.into_inner())
}

fn png_rgb8(w: usize, h: usize, data: Vec<u8>) -> Result<Vec<u8>> {
    let img: ImageBuffer<Rgb<u8>, Vec<u8>> = ImageBuffer::from_raw(w as u32, h as u32, data)
        .context("RGB image buffer has the wrong size")?;
    let mut buf = Cursor::new(Vec::new());
    img.write_to(&mut buf, ImageFormat::Png)
        .context("PNG encoding failed")?;
    Ok(buf.into_inner())
}

/// KITTI depth PNG value of a depth in metres: `round(256 d)` clamped to `1..=65535`, 0 if invalid.
pub fn kitti_depth_u16(d: f32) -> u16 {
    if d.is_finite() && d > 0.0 {
        (d * 256.0).round().clamp(1.0, 65535.0) as u16
    } else {
        0
    }
}

/// Encodes one output of a frame into the bytes of its file (`pics`: how the pictures are
/// drawn; `comment`: the PLY header comment).
pub fn encode(
    kind: OutputKind,
    r: &Frame<'_>,
    comment: &str,
    pics: &PictureOptions,
) -> Result<Vec<u8>> {
    let (w, h) = (r.width, r.height);
    match kind {
        OutputKind::DepthNpy => Ok(planedepth_io::npy::encode_f32(&[h, w], r.depth)?),
        OutputKind::DispNpy => Ok(planedepth_io::npy::encode_f32(&[h, w], r.disp)?),
        OutputKind::DepthPng => {
            let data: Vec<u16> = r.depth.iter().map(|&d| kitti_depth_u16(d)).collect();
            let img: ImageBuffer<Luma<u16>, Vec<u16>> =
                ImageBuffer::from_raw(w as u32, h as u32, data)
                    .context("depth buffer has the wrong size")?;
            let mut buf = Cursor::new(Vec::new());
            img.write_to(&mut buf, ImageFormat::Png)
                .context("PNG encoding failed")?;
            Ok(buf.into_inner())
        }
        OutputKind::Color => {
            let c = picture::color_picture(r, pics);
            png_rgb8(c.width, c.height, c.data)
        }
        OutputKind::Ground => png_gray8(
            w,
            h,
            r.ground_prob
                .iter()
                .zip(r.disp)
                .map(|(&p, d)| match (d.is_nan(), p > 0.5) {
                    (true, _) => outside::GROUND_OUTSIDE,
                    (false, true) => 255,
                    (false, false) => 0,
                })
                .collect(),
        ),
        OutputKind::Confidence => {
            let (pw, ph, grey) = picture::confidence_picture(r, pics);
            png_gray8(pw, ph, grey)
        }
        OutputKind::Ply => {
            let (pts, _) = r.points();
            let mut v = Vec::with_capacity(pts.len() * 15 + 300);
            ply::write_ply(&mut v, &pts, comment)?;
            Ok(v)
        }
        OutputKind::Bev => {
            let (pts, ground) = r.points();
            let (bw, bh) = bev::size();
            png_rgb8(bw, bh, bev::render(&pts, &ground))
        }
        OutputKind::Panel => {
            let c = panel::render(r, pics);
            png_rgb8(c.width, c.height, c.data)
        }
        OutputKind::ColorVideo | OutputKind::GroundVideo | OutputKind::PanelVideo => {
            anyhow::bail!("internal: {kind:?} is a video of a sequence, not a file of a frame")
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn depth_codes() {
        assert_eq!(kitti_depth_u16(10.0), 2560);
        assert_eq!(kitti_depth_u16(0.0), 0);
        assert_eq!(kitti_depth_u16(f32::NAN), 0);
        assert_eq!(kitti_depth_u16(1e6), 65535);
    }
}
