//! The camera and the fit of a run: `--fit`/`--crop-y` as the library takes them, and which
//! camera each frame was seen by (the photo's EXIF focal length or the run's camera:
//! `--intrinsics`, `--calib`, the KITTI default), for the once-per-run note and the PLY header.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use anyhow::Result;
use planedepth::{Camera, Fit};

use crate::cli::infer::{FitChoice, InferArgs};

use crate::exif::{Focal, Source};

/// `--fit` and `--crop-y` as the library takes them; `--crop-y` without `--fit crop` is a
/// usage error.
pub fn fit_of(args: &InferArgs) -> Result<Fit> {
    match (args.fit, args.crop_y) {
        (FitChoice::Squash, None) => Ok(Fit::Squash),
        (FitChoice::Squash, Some(_)) => crate::exit::usage(
            "--crop-y places the band of --fit crop: add --fit crop (the default, squash, \
             resizes the whole frame)",
        ),
        (FitChoice::Crop, y) => Ok(Fit::crop(y.unwrap_or(0.5))?),
    }
}

/// `--fit` for the record: `squash` or `crop Y`.
pub fn fit_text(args: &InferArgs) -> String {
    match args.fit {
        FitChoice::Squash => "squash".into(),
        FitChoice::Crop => format!("crop {}", args.crop_y.unwrap_or(0.5)),
    }
}

/// The frames that used their EXIF focal length and those that used the KITTI default.
#[derive(Debug, Default)]
pub struct CameraLog {
    exif: Mutex<HashMap<PathBuf, Source>>,
    default: Mutex<Vec<PathBuf>>,
}

impl CameraLog {
    /// Records the camera of the frame `path`: its EXIF focal length, or the default.
    pub fn record(&self, path: &Path, focal: Option<&Focal>) {
        match focal {
            Some(f) => {
                if let Ok(mut v) = self.exif.lock() {
                    v.insert(path.to_path_buf(), f.source);
                }
            }
            None => {
                if let Ok(mut v) = self.default.lock() {
                    v.push(path.to_path_buf());
                }
            }
        }
    }

    /// The EXIF tags that gave the frame `path` its camera, if any.
    pub fn source_of(&self, path: &Path) -> Option<Source> {
        self.exif.lock().ok()?.get(path).copied()
    }

    /// The note of a run in which some frame used its EXIF focal length: how many, the
    /// first by path, and the same for the KITTI default; `None` when no frame did.
    pub fn note(&self) -> Option<String> {
        let mut exif: Vec<PathBuf> = self.exif.lock().ok()?.keys().cloned().collect();
        if exif.is_empty() {
            return None;
        }
        let mut default = self.default.lock().ok()?.clone();
        let their = if exif.len() == 1 { "its" } else { "their" };
        let mut text = format!(
            "{} used {their} EXIF focal length ({})",
            frames(exif.len()),
            first_and_more(&mut exif)
        );
        if !default.is_empty() {
            text += &format!(
                "; {} had none and used the KITTI default ({})",
                frames(default.len()),
                first_and_more(&mut default)
            );
        }
        Some(text)
    }
}

fn frames(n: usize) -> String {
    if n == 1 {
        "1 frame".into()
    } else {
        format!("{n} frames")
    }
}

/// `a.jpg and 11 more` (the first by path).
fn first_and_more(paths: &mut [PathBuf]) -> String {
    paths.sort();
    let first = paths
        .first()
        .map(|p| p.display().to_string())
        .unwrap_or_default();
    match paths.len() {
        0 | 1 => first,
        n => format!("{first} and {} more", n - 1),
    }
}

/// The PLY header's words on the camera: the intrinsics and where they came from.
pub fn describe(intrinsics: [f32; 4], camera: &Camera, exif: Option<Source>) -> String {
    let [fx, fy, cx, cy] = intrinsics;
    let from = match camera {
        Camera::Kitti => "the KITTI default (KITTI's horizontal field of view, square pixels, \
                          centred: metres and shape are estimates)"
            .to_string(),
        Camera::Focal35mm(f35) => format!(
            "{} ({f35} mm 35 mm-equivalent, square pixels, centred)",
            exif.map_or("a 35 mm-equivalent focal length", Source::tags)
        ),
        Camera::Intrinsics(_) => "--intrinsics".to_string(),
        Camera::Calib(..) => "--calib P_rect_02".to_string(),
    };
    format!("intrinsics fx {fx} fy {fy} cx {cx} cy {cy} pixels from {from}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_note_names_the_first_frame_and_the_count() {
        let log = CameraLog::default();
        assert_eq!(log.note(), None);
        let f = Focal {
            f35_mm: 26.0,
            source: Source::Film35,
        };
        for name in ["IMG_9.jpg", "IMG_1.jpg", "IMG_5.jpg"] {
            log.record(Path::new(name), Some(&f));
        }
        log.record(Path::new("b.png"), None);
        assert_eq!(
            log.note().unwrap(),
            "3 frames used their EXIF focal length (IMG_1.jpg and 2 more); \
             1 frame had none and used the KITTI default (b.png)"
        );
        assert_eq!(log.source_of(Path::new("IMG_5.jpg")), Some(Source::Film35));
        assert_eq!(log.source_of(Path::new("b.png")), None);
        let d = describe(
            [1.0, 1.0, 2.0, 3.0],
            &Camera::Focal35mm(26.0),
            Some(Source::Film35),
        );
        assert_eq!(
            d,
            "intrinsics fx 1 fy 1 cx 2 cy 3 pixels from EXIF FocalLengthIn35mmFilm \
             (26 mm 35 mm-equivalent, square pixels, centred)"
        );
    }
}
