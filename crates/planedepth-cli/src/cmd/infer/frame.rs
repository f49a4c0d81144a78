//! One frame's way through `infer`: decode and resize to the network input (the training
//! loader's bicubic resize), then, from the network's heads, the plane maps, the official
//! composition, optional flip post-processing, the cv2-style bilinear resize back to the
//! input size (disparity values kept in network-width pixels, as the official evaluation
//! does) and the metric conversion.

use anyhow::{bail, Context, Result};
use planedepth_core::planes::{plane_rows, PlaneSet};
use planedepth_core::postprocess::{self, PostProcess};
use planedepth_core::rectify::CropGrid;
use planedepth_core::resize::bicubic;
use planedepth_core::{mixture, resize};

use super::inputs::InputItem;
use super::outputs::{FrameResult, OutputKind};
use super::timings::{Stage, StageTimes};
use super::CameraSpec;
use crate::model_meta::ModelMeta;
use crate::ort_runtime::Heads;

/// Where one frame's prediction sits in a network call: image `i` of `heads`, and with
/// flip post-processing its mirror at `flipped`.
#[derive(Clone, Copy)]
pub struct HeadsAt<'a> {
    /// The network's outputs for the batch.
    pub heads: &'a Heads,
    /// The frame's image index.
    pub i: usize,
    /// The index of its mirrored image.
    pub flipped: Option<usize>,
}

/// A decoded frame, resized for the network.
#[derive(Debug)]
pub struct Prepared {
    /// The input.
    pub item: InputItem,
    /// Input width.
    pub width: usize,
    /// Input height.
    pub height: usize,
    /// The input's colours (interleaved RGB), kept only for point-cloud outputs.
    pub rgb: Vec<u8>,
    /// `[3][H][W]` network input in `[0, 1]`.
    pub net_input: Vec<f32>,
}

/// What a model implies for every frame: plane set, input size, grids, metric convention.
#[derive(Debug, Clone)]
pub struct FrameModel {
    /// Network input width.
    pub width: usize,
    /// Network input height.
    pub height: usize,
    /// The plane set from the model's metadata.
    pub set: PlaneSet,
    /// The full-frame crop grid (f_s = 1).
    pub crop: CropGrid,
    /// `[2][H][W]` grid input.
    pub grid: Vec<f32>,
    /// Grid of the mirrored input (flip post-processing).
    pub grid_flipped: Vec<f32>,
    /// Stereo baseline (metres).
    pub baseline_m: f32,
    /// Normalised horizontal focal length of the training convention.
    pub fx_norm: f32,
}

/// Decodes an image and turns it upright by its EXIF orientation (JPEG, WebP, TIFF): a phone
/// photo tagged "rotate 90°" is processed, and its outputs written, as it is seen.
pub fn decode_upright(bytes: &[u8]) -> image::ImageResult<image::DynamicImage> {
    use image::ImageDecoder;
    let mut decoder = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(image::ImageError::IoError)?
        .into_decoder()?;
    let orientation = decoder
        .orientation()
        .unwrap_or(image::metadata::Orientation::NoTransforms);
    let mut img = image::DynamicImage::from_decoder(decoder)?;
    img.apply_orientation(orientation);
    Ok(img)
}

/// Whether a JPEG stream is complete: an end-of-image marker (`FF D9`) follows its last
/// start-of-scan marker (`FF DA`). The decoder fills a cut-off scan with grey instead of
/// failing; entropy-coded data cannot hold either marker (an `FF` byte there is stuffed).
pub fn jpeg_complete(bytes: &[u8]) -> bool {
    let last = |m: [u8; 2]| bytes.windows(2).rposition(|w| w == m);
    match (last([0xFF, 0xDA]), last([0xFF, 0xD9])) {
        (Some(sos), Some(eoi)) => eoi > sos,
        _ => false,
    }
}

/// Hard cap on decoded input size (pixels): 40 megapixels, above common camera frames. With
/// every output a frame needs about 86 bytes per pixel, so this bounds one frame near 3.4 GB
/// (docs/limits.md); the header's size is checked before anything is decoded.
const MAX_PIXELS: u64 = 40_000_000;

impl FrameModel {
    /// From a model's metadata.
    pub fn new(meta: &ModelMeta) -> Result<Self> {
        let set = PlaneSet {
            n_vertical: meta.n_vertical,
            d_min: meta.d_min as f64,
            d_max: meta.d_max as f64,
            n_ground: meta.n_ground,
            h_min: meta.h_min as f64,
            h_max: meta.h_max as f64,
            n_side: 0,
        };
        set.validate().context("the model's plane set")?;
        let crop = CropGrid::full(meta.width, meta.height);
        Ok(FrameModel {
            width: meta.width,
            height: meta.height,
            set,
            grid: crop.grid(),
            grid_flipped: crop.flipped().grid(),
            crop,
            baseline_m: meta.baseline_m,
            fx_norm: meta.fx_norm,
        })
    }

    /// Reads, decodes and resizes one input. Errors say what is wrong with the file (the
    /// caller adds its path).
    pub fn prepare(
        &self,
        item: &InputItem,
        keep_rgb: bool,
        times: &StageTimes,
    ) -> Result<Prepared> {
        let t0 = std::time::Instant::now();
        if let Some(problem) = &item.problem {
            bail!("{problem}");
        }
        let bytes =
            planedepth_io::regular::read(&item.path, planedepth_io::regular::MAX_IMAGE_BYTES)
                .map_err(|e| anyhow::anyhow!("{}", e.problem()))?;
        if bytes.is_empty() {
            bail!("is empty (0 bytes), not an image");
        }
        let reader = image::ImageReader::new(std::io::Cursor::new(&bytes))
            .with_guessed_format()
            .context("cannot read the file")?;
        match reader.format() {
            None => {
                bail!("is not a PNG or JPEG image, nor WebP, BMP or TIFF (unrecognised content)")
            }
            Some(image::ImageFormat::Jpeg) if !jpeg_complete(&bytes) => {
                bail!("is not a valid image (truncated JPEG: no end-of-image marker after its last scan)")
            }
            Some(_) => {}
        }
        let (w, h) = reader
            .into_dimensions()
            .context("is not a valid image (bad header)")?;
        if w == 0 || h == 0 {
            bail!("has zero size ({w}x{h})");
        }
        if w as u64 * h as u64 > MAX_PIXELS {
            bail!("is too large ({w}x{h} pixels; the limit is {MAX_PIXELS})");
        }
        let img =
            decode_upright(&bytes).context("is not a valid image (truncated or corrupt data)")?;
        let rgb = img.to_rgb8();
        times.add(Stage::Decode, t0.elapsed());
        let t1 = std::time::Instant::now();
        let (w, h) = (rgb.width() as usize, rgb.height() as usize);
        super::warnings::aspect(&item.path, w, h, self.width, self.height);
        let mut planar = vec![0f32; 3 * w * h];
        for (i, px) in rgb.as_raw().chunks_exact(3).enumerate() {
            for c in 0..3 {
                planar[c * w * h + i] = px[c] as f32 / 255.0;
            }
        }
        let net_input = bicubic::resize_image(&planar, 3, h, w, self.height, self.width)?;
        times.add(Stage::Resize, t1.elapsed());
        Ok(Prepared {
            item: item.clone(),
            width: w,
            height: h,
            rgb: if keep_rgb { rgb.into_raw() } else { Vec::new() },
            net_input,
        })
    }

    /// The network input (`[3][H][W]`) of the mirrored image.
    pub fn mirrored(&self, net_input: &[f32]) -> Vec<f32> {
        let mut out = net_input.to_vec();
        postprocess::flip_rows(&mut out, self.width);
        out
    }

    fn compose(&self, heads: &Heads, i: usize, crop: &CropGrid) -> Result<mixture::Composition> {
        let n = heads.n_planes;
        if n != self.set.n_planes() {
            bail!(
                "the network gives {n} planes but its metadata describes {}",
                self.set.n_planes()
            );
        }
        let len = n * self.width * self.height;
        let (logits, sigma) = (heads.logits(), heads.sigma());
        if logits.len() < (i + 1) * len || sigma.len() < (i + 1) * len {
            bail!("the network's heads hold fewer than {} images", i + 1);
        }
        let logits = &logits[i * len..(i + 1) * len];
        let sigma = &sigma[i * len..(i + 1) * len];
        let residual = &heads.residual[i * n..(i + 1) * n];
        // Plane disparities are constant along rows: the row form avoids two [N][H][W]
        // buffers per frame and gives bit-identical results.
        let rows = plane_rows(&self.set, residual, crop)?;
        Ok(mixture::compose_official_rows(
            logits,
            sigma,
            &rows,
            self.set.n_vertical,
        )?)
    }

    /// [`FrameModel::finish`] with the intrinsics of `camera` at the frame's size, timed as
    /// the compose stage.
    pub fn finish_timed(
        &self,
        p: &Prepared,
        at: HeadsAt<'_>,
        post: PostProcess,
        camera: &CameraSpec,
        outputs: &[OutputKind],
        times: &StageTimes,
    ) -> Result<FrameResult> {
        super::warnings::kitti_focal(camera, p.width, p.height);
        let cam = camera.at(p.width, p.height, self.fx_norm);
        times.time(Stage::Compose, || {
            self.finish(p, at.heads, at.i, at.flipped, post, cam, outputs)
        })
    }

    /// Composes image `i` of `heads` (and its mirror at `flipped`), resizes to the input's
    /// size and converts to metres with the camera `cam` (`[fx, fy, cx, cy]`, input pixels).
    /// The ground and confidence maps are resized only when one of `outputs` uses them.
    #[allow(clippy::too_many_arguments)]
    pub fn finish(
        &self,
        p: &Prepared,
        heads: &Heads,
        i: usize,
        flipped: Option<usize>,
        post: PostProcess,
        cam: [f32; 4],
        outputs: &[OutputKind],
    ) -> Result<FrameResult> {
        let (w, h) = (self.width, self.height);
        let comp = self.compose(heads, i, &self.crop)?;
        let disp = match flipped {
            Some(j) if post.flips() => {
                let comp_f = self.compose(heads, j, &self.crop.flipped())?;
                postprocess::post_process(post, &comp.disp, &comp_f.disp, h, w)?
            }
            _ => comp.disp,
        };
        let back = |m: &[f32]| -> Result<Vec<f32>> {
            if (p.width, p.height) == (w, h) {
                Ok(m.to_vec())
            } else {
                Ok(resize::resize_bilinear(m, w, h, p.width, p.height)?)
            }
        };
        let disp_net = back(&disp)?;
        let wanted = |need: fn(OutputKind) -> bool, m: &[f32]| -> Result<Vec<f32>> {
            if outputs.iter().any(|&k| need(k)) {
                back(m)
            } else {
                Ok(Vec::new())
            }
        };
        let ground_prob = wanted(OutputKind::needs_ground, &comp.ground_prob)?;
        let confidence = wanted(OutputKind::needs_confidence, &comp.confidence)?;
        // Disparity in input pixels, then depth = B·fx / disp (fx in input pixels). With the
        // default camera fx = fx_norm·W_in this is the official 0.54·0.58·W_net / disp_net.
        let to_input = p.width as f32 / w as f32;
        let disp_in: Vec<f32> = disp_net.iter().map(|&d| d * to_input).collect();
        let bf = self.baseline_m * cam[0];
        let depth = disp_in
            .iter()
            .map(|&d| {
                let z = bf / d;
                if d > 0.0 && z.is_finite() {
                    z
                } else {
                    0.0
                }
            })
            .collect();
        Ok(FrameResult {
            width: p.width,
            height: p.height,
            depth,
            disp: disp_in,
            ground_prob,
            confidence,
            rgb: p.rgb.clone(),
            intrinsics: cam,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::jpeg_complete;

    #[test]
    fn a_jpeg_cut_inside_its_scan_is_incomplete() {
        // SOI, a thumbnail-like inner image (SOS..EOI), then the main scan.
        let mut full = vec![0xFF, 0xD8, 0xFF, 0xDA, 1, 2, 0xFF, 0xD9, 0xFF, 0xDA];
        full.extend_from_slice(&[7, 0xFF, 0x00, 9, 0xFF, 0xD9]);
        assert!(jpeg_complete(&full));
        assert!(!jpeg_complete(&full[..full.len() - 3]));
        assert!(!jpeg_complete(&full[..4]));
        let mut trailer = full.clone();
        trailer.extend_from_slice(b"appended data");
        assert!(jpeg_complete(&trailer));
    }
}
