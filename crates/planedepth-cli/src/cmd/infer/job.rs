//! `infer`'s use of the library's stream: each input is read and decoded here, predicted by
//! the library, then encoded by [`crate::render`] and written atomically.

use std::path::PathBuf;

use anyhow::{bail, Result};
use planedepth::{Camera, Fit, Image, Job, Maps, Prediction, Stage, StageTimes};

use super::inputs::InputItem;
use super::outputs::{self, OutputKind};
use crate::render::{self, picture::PictureOptions, Frame};

/// What the job needs besides the inputs and the predictor.
pub struct Settings {
    /// Output directory.
    pub out_dir: PathBuf,
    /// Requested outputs.
    pub outputs: Vec<OutputKind>,
    /// The camera for metric depth and points (for the KITTI-focal warning).
    pub camera: Camera,
    /// The model's input size, for the aspect warning.
    pub network_size: (usize, usize),
    /// Comment for PLY headers.
    pub comment: String,
    /// How the pictures are drawn (legends, fixed depth scale).
    pub pictures: PictureOptions,
    /// How frames are fitted to the network input.
    pub fit: Fit,
    /// Whether a photo's EXIF focal length replaces the KITTI default (`--camera auto`
    /// without `--intrinsics` or `--calib`).
    pub exif: bool,
    /// Which frames used their EXIF focal length.
    pub cameras: super::camera::CameraLog,
    /// `--output-size` (`None`: the default).
    pub output_size: Option<crate::output_size::OutputSize>,
    /// The model's normalised focal length (for the camera of a shrunk frame).
    pub fx_norm: f32,
    /// The full size of each frame decoded at another output size, until its outputs are
    /// written (their intrinsics are the full frame's, scaled).
    pub shrunk: std::sync::Mutex<std::collections::HashMap<PathBuf, (usize, usize)>>,
}

impl Settings {
    /// Whether some output needs the input colours.
    pub fn needs_rgb(&self) -> bool {
        self.outputs.iter().any(|k| k.needs_rgb())
    }

    /// The maps the outputs need at the input's size.
    pub fn maps(&self) -> Maps {
        Maps {
            ground: self.outputs.iter().any(|&k| k.needs_ground()),
            confidence: self.outputs.iter().any(|&k| k.needs_confidence()),
        }
    }
}

/// The job: decode each input, write every requested output of its prediction.
pub struct InferJob<'a> {
    /// The run's settings.
    pub settings: &'a Settings,
    /// The progress bar.
    pub progress: &'a indicatif::ProgressBar,
    /// The output stems of the inputs fully written (for the record).
    pub written: &'a std::sync::Mutex<Vec<PathBuf>>,
    /// The ordered writers of the sequences whose videos this run writes.
    pub videos: Option<&'a crate::video::sequence_writer::SequenceWriters>,
}

impl InferJob<'_> {
    /// A failed frame of a sequence fails the sequence's videos.
    fn failed<T>(&self, item: &InputItem, r: Result<T>) -> Result<T> {
        if let (Err(_), Some(v), Some(sf)) = (&r, self.videos, &item.seq) {
            v.frame_failed(sf, &item.path);
        }
        r
    }

    fn load_frame(&self, item: &InputItem) -> Result<(Image, Option<Camera>)> {
        if let Some(problem) = &item.problem {
            bail!("{problem}");
        }
        let s = self.settings;
        let (mw, mh) = s.network_size;
        // A decoded video frame carries its pixels (no EXIF, never shrunk); an image file is
        // read here.
        if let Some(image) = item.pixels.take() {
            if s.fit == Fit::Squash {
                crate::frame_warnings::aspect(&item.path, image.width, image.height, mw, mh);
            }
            return Ok((image, None));
        }
        if crate::video::is_video(&item.path) {
            bail!("internal: frame without pixels");
        }
        let photo = crate::decode_scaled::read_photo(&item.path, s.output_size, s.network_size)?;
        let image = photo.image;
        let (fw, fh) = photo.full;
        if s.fit == Fit::Squash {
            crate::frame_warnings::aspect(&item.path, fw, fh, mw, mh);
        }
        if (image.width, image.height) != photo.full {
            if let Ok(mut m) = s.shrunk.lock() {
                m.insert(item.path.clone(), photo.full);
            }
        }
        let mut camera = None;
        if s.exif {
            // The EXIF focal length refers to the full frame; a 35 mm-equivalent camera
            // scales with the frame, so the shrunk frame keeps it.
            let focal = photo
                .exif
                .as_deref()
                .and_then(|b| crate::exif::focal(b, fw, fh));
            camera = focal.and_then(|f| Camera::focal_35mm(f.f35_mm));
            s.cameras
                .record(&item.path, focal.as_ref().filter(|_| camera.is_some()));
        }
        Ok((image, camera))
    }
}

impl Job for InferJob<'_> {
    type Item = InputItem;
    type Error = anyhow::Error;
    type State = ();

    fn load(&self, item: &InputItem) -> Result<Image> {
        self.load_with_camera(item).map(|(image, _)| image)
    }

    fn load_with_camera(&self, item: &InputItem) -> Result<(Image, Option<Camera>)> {
        self.failed(item, self.load_frame(item))
    }

    fn done(
        &self,
        _: &mut (),
        item: &InputItem,
        image: &Image,
        prediction: Prediction,
        times: &StageTimes,
    ) -> Result<()> {
        let r = self.done_frame(item, image, prediction, times);
        self.failed(item, r)
    }

    fn progress(&self, finished: u64) {
        self.progress.inc(finished);
    }
}

impl InferJob<'_> {
    /// Writes the per-frame outputs of a frame, then hands it to its sequence's videos.
    fn done_frame(
        &self,
        item: &InputItem,
        image: &Image,
        mut prediction: Prediction,
        times: &StageTimes,
    ) -> Result<()> {
        let s = self.settings;
        let (w, h) = (prediction.input_width, prediction.input_height);
        let full = s.shrunk.lock().ok().and_then(|mut m| m.remove(&item.path));
        if let Some(full) = full {
            // Metric depth and points of the full frame: its camera, scaled to the outputs.
            let k =
                crate::output_size::scaled_intrinsics(&prediction.camera, full, (w, h), s.fx_norm)?;
            prediction.intrinsics = k;
        }
        crate::frame_warnings::kitti_focal(&prediction.camera, &item.path, w, h);
        let exif = s.cameras.source_of(&item.path);
        let comment = format!(
            "{} {}",
            s.comment,
            super::camera::describe(prediction.intrinsics, &prediction.camera, exif)
        );
        let full = times.time(Stage::Compose, || prediction.at_input_size(s.maps()))?;
        let frame = Frame::new(&full, &image.rgb);
        // Encode everything first, so a failure leaves no output of this frame at all.
        let encoded: Vec<(PathBuf, Vec<u8>)> = times.time(Stage::Encode, || {
            s.outputs
                .iter()
                .filter(|k| !k.is_video())
                .map(|&k| {
                    Ok((
                        outputs::output_path(&s.out_dir, &item.rel_stem, k),
                        render::encode(k, &frame, &comment, &s.pictures)?,
                    ))
                })
                .collect::<Result<_>>()
        })?;
        times.time(Stage::Write, || {
            for (i, (path, bytes)) in encoded.iter().enumerate() {
                if let Err(e) = crate::atomic::write_atomic(path, bytes) {
                    // No half-written frame: remove the outputs of this frame already written.
                    for (done, _) in &encoded[..i] {
                        let _ = std::fs::remove_file(done);
                    }
                    return Err(e);
                }
            }
            Ok(())
        })?;
        if let Ok(mut w) = self.written.lock() {
            w.push(item.rel_stem.clone());
        }
        if let (Some(v), Some(sf)) = (self.videos, &item.seq) {
            times.time(Stage::Encode, || v.frame_done(sf, &item.path, &frame));
        }
        Ok(())
    }
}
