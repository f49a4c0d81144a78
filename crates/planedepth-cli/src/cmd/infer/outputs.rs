//! The output formats of `planedepth infer` (names and layouts are a contract, see
//! docs/infer.md): each is encoded fully in memory, then written atomically.

use std::io::Cursor;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use image::{ImageBuffer, ImageFormat, Luma, Rgb};

use crate::picture::PictureOptions;
use crate::ply::Point;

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
        }
    }

    /// Whether this output needs the input image's colours.
    pub fn needs_rgb(self) -> bool {
        matches!(self, OutputKind::Ply | OutputKind::Bev | OutputKind::Panel)
    }

    /// Whether this output needs the ground probability map.
    pub fn needs_ground(self) -> bool {
        matches!(
            self,
            OutputKind::Ground | OutputKind::Bev | OutputKind::Panel
        )
    }

    /// Whether this output needs the confidence map.
    pub fn needs_confidence(self) -> bool {
        matches!(self, OutputKind::Confidence | OutputKind::Panel)
    }
}

/// The `--outputs` kinds in their fixed order, each once.
pub fn normalise(kinds: &[OutputKind]) -> Vec<OutputKind> {
    let mut out = kinds.to_vec();
    out.sort();
    out.dedup();
    out
}

/// The path of output `kind` for the relative stem `rel_stem` under `out_dir`.
pub fn output_path(out_dir: &Path, rel_stem: &Path, kind: OutputKind) -> PathBuf {
    let mut name = rel_stem.file_name().unwrap_or_default().to_os_string();
    name.push(kind.suffix());
    out_dir.join(rel_stem).with_file_name(name)
}

/// Everything the encoders need for one frame, at the input image's resolution.
#[derive(Debug, Clone)]
pub struct FrameResult {
    /// Input width.
    pub width: usize,
    /// Input height.
    pub height: usize,
    /// Metric depth (metres), 0 where invalid.
    pub depth: Vec<f32>,
    /// Disparity in pixels of the input width.
    pub disp: Vec<f32>,
    /// Ground probability (sum of the ground-plane weights); empty unless an output needs it.
    pub ground_prob: Vec<f32>,
    /// Confidence in [0, 1]; empty unless an output needs it.
    pub confidence: Vec<f32>,
    /// The input's colours, interleaved RGB (empty unless a point-cloud output is requested).
    pub rgb: Vec<u8>,
    /// Camera intrinsics at the input resolution (fx, fy, cx, cy), pixels.
    pub intrinsics: [f32; 4],
}

impl FrameResult {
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
    r: &FrameResult,
    comment: &str,
    pics: &PictureOptions,
) -> Result<Vec<u8>> {
    let (w, h) = (r.width, r.height);
    match kind {
        OutputKind::DepthNpy => Ok(planedepth_io::npy::encode_f32(&[h, w], &r.depth)?),
        OutputKind::DispNpy => Ok(planedepth_io::npy::encode_f32(&[h, w], &r.disp)?),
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
            let c = crate::picture::color_picture(r, pics);
            png_rgb8(c.width, c.height, c.data)
        }
        OutputKind::Ground => png_gray8(
            w,
            h,
            r.ground_prob
                .iter()
                .map(|&p| if p > 0.5 { 255 } else { 0 })
                .collect(),
        ),
        OutputKind::Confidence => {
            let (pw, ph, grey) = crate::picture::confidence_picture(r, pics);
            png_gray8(pw, ph, grey)
        }
        OutputKind::Ply => {
            let (pts, _) = r.points();
            let mut v = Vec::with_capacity(pts.len() * 15 + 300);
            crate::ply::write_ply(&mut v, &pts, comment)?;
            Ok(v)
        }
        OutputKind::Bev => {
            let (pts, ground) = r.points();
            let (bw, bh) = crate::bev::size();
            png_rgb8(bw, bh, crate::bev::render(&pts, &ground))
        }
        OutputKind::Panel => {
            let c = crate::picture::panel::render(r, pics);
            png_rgb8(c.width, c.height, c.data)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_paths_and_depth_codes() {
        use OutputKind::{DepthNpy, Ground};
        assert_eq!(
            normalise(&[Ground, DepthNpy, Ground]),
            vec![DepthNpy, Ground]
        );
        let names: Vec<String> = <OutputKind as clap::ValueEnum>::value_variants()
            .iter()
            .filter_map(clap::ValueEnum::to_possible_value)
            .map(|v| v.get_name().to_string())
            .collect();
        let want = "depth-npy depth-png disp-npy color ground confidence ply bev panel";
        assert_eq!(names.join(" "), want);
        let p = output_path(Path::new("out"), Path::new("a/b/0001"), OutputKind::Ply);
        assert_eq!(p, PathBuf::from("out/a/b/0001.ply"));
        let p = output_path(Path::new("out"), Path::new("x"), OutputKind::DepthPng);
        assert_eq!(p, PathBuf::from("out/x_depth.png"));
        assert_eq!(kitti_depth_u16(10.0), 2560);
        assert_eq!(kitti_depth_u16(0.0), 0);
        assert_eq!(kitti_depth_u16(f32::NAN), 0);
        assert_eq!(kitti_depth_u16(1e6), 65535);
    }
}
