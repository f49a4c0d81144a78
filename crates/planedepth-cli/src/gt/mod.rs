//! KITTI ground-truth depth for every line of a split, from raw velodyne scans
//! (monodepth2's `export_gt_depth.py`, `generate_depth_map(cam, vel_depth=True)`) or from
//! the improved 16-bit PNG annotations: per frame in memory ([`GtFrames`], what
//! `eval --model` scores against) or written as `NNNNNN.npy` files (float32 metres, 0 = no
//! measurement) in a directory or as keys of an `.npz` ([`export`], what `export-gt` and
//! `eval --gt-cache` write).

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{bail, Context, Result};
use planedepth_core::kitti::{self, Calib, SplitEntry, VeloProjection};
use planedepth_io::npy::encode_f32_into;
use rayon::prelude::*;

mod output_dir;
mod sparse;
use crate::failures::Failures;
use output_dir::OutDir;
use planedepth_io::image::decode_png16;
use planedepth_io::store::{is_npz, NpzWriter};

/// Where the ground truth comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Source {
    /// Project the raw velodyne scan (Eigen `eigen_raw`).
    Velodyne,
    /// The KITTI depth-completion annotations (`proj_depth/groundtruth`, Eigen improved).
    Improved,
}

/// What [`export`] writes and how.
#[derive(Debug, Clone)]
pub struct ExportOptions {
    /// KITTI raw root.
    pub kitti_root: PathBuf,
    /// The split list file.
    pub split: PathBuf,
    /// A directory (one `NNNNNN.npy` per split line) or a path ending in `.npz`.
    pub out: PathBuf,
    /// Ground-truth source.
    pub source: Source,
    /// Root of the improved ground truth (default: the KITTI root).
    pub improved_root: Option<PathBuf>,
    /// PNG value per metre.
    pub png_scale: f32,
    /// Replace an existing output.
    pub overwrite: bool,
    /// Write the frames that succeed and fail at the end with a summary.
    pub keep_going: bool,
}

fn read_text(p: &Path) -> Result<String> {
    planedepth_io::regular::read_text(p).with_context(|| format!("cannot read {}", p.display()))
}

/// Loads both calibration files of every date folder the split uses.
fn load_calibs(root: &Path, split: &[SplitEntry]) -> Result<BTreeMap<String, (Calib, Calib)>> {
    let mut out = BTreeMap::new();
    for e in split {
        if out.contains_key(e.date()) {
            continue;
        }
        let dir = root.join(e.date());
        let c2c = dir.join("calib_cam_to_cam.txt");
        let v2c = dir.join("calib_velo_to_cam.txt");
        let c2c = Calib::parse(&read_text(&c2c)?, &c2c.display().to_string())?;
        let v2c = Calib::parse(&read_text(&v2c)?, &v2c.display().to_string())?;
        out.insert(e.date().to_string(), (c2c, v2c));
    }
    Ok(out)
}

/// The improved-GT PNG of a split entry: the first candidate that exists.
fn improved_path(root: &Path, e: &SplitEntry) -> Result<PathBuf> {
    let tail = Path::new("proj_depth/groundtruth")
        .join(e.side.image_dir())
        .join(format!("{}.png", e.frame_name()));
    let candidates = [
        root.join(&e.folder),
        root.join(e.drive()),
        root.join("train").join(e.drive()),
        root.join("val").join(e.drive()),
    ];
    for c in &candidates {
        let p = c.join(&tail);
        if p.is_file() {
            return Ok(p);
        }
    }
    bail!(
        "improved ground truth for `{} {} {}` not found (looked for {} under {})",
        e.folder,
        e.frame,
        if e.side == kitti::Side::Left {
            "l"
        } else {
            "r"
        },
        tail.display(),
        candidates
            .iter()
            .map(|c| c.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    )
}

/// Per-thread buffers, reused across frames (avoids page-faulting fresh megabytes per frame).
#[derive(Default)]
pub struct Scratch {
    bytes: Vec<u8>,
    /// The last frame's depth map (row-major, metres, 0 = no measurement).
    pub depth: Vec<f32>,
    npy: Vec<u8>,
    velo: kitti::VeloScratch,
    sparse: sparse::SparseNpy,
}

fn read_into(p: &Path, buf: &mut Vec<u8>) -> Result<()> {
    planedepth_io::regular::read_into(p, planedepth_io::regular::MAX_ARRAY_BYTES, buf)?;
    Ok(())
}

/// The projection of `e` and its velodyne scan, read into `bytes`.
fn velodyne_input(
    root: &Path,
    e: &SplitEntry,
    calibs: &BTreeMap<String, (Calib, Calib)>,
    bytes: &mut Vec<u8>,
) -> Result<(VeloProjection, String)> {
    let (c2c, v2c) = calibs
        .get(e.date())
        .with_context(|| format!("no calibration loaded for {}", e.date()))?;
    let proj = VeloProjection::from_calib(c2c, v2c, e.side)?;
    let p = root
        .join(&e.folder)
        .join("velodyne_points/data")
        .join(format!("{}.bin", e.frame_name()));
    read_into(&p, bytes)?;
    if bytes.is_empty() {
        let name = crate::failures::name(&p);
        crate::warn::per_frame(
            "empty-velodyne",
            &name,
            || {
                format!(
                    "{name}: the velodyne scan is empty (0 bytes): its ground truth has no points"
                )
            },
            || "have an empty velodyne scan (no ground-truth points)".into(),
        );
    }
    Ok((proj, p.display().to_string()))
}

/// Fills `s.depth` with the velodyne depth map of `e`; returns `(height, width)`.
fn velodyne_frame(
    root: &Path,
    e: &SplitEntry,
    calibs: &BTreeMap<String, (Calib, Calib)>,
    s: &mut Scratch,
) -> Result<(usize, usize)> {
    let (proj, what) = velodyne_input(root, e, calibs, &mut s.bytes)?;
    let pts = kitti::iter_points(&s.bytes, &what)?;
    kitti::velodyne_depth_map_with(&proj, pts, &mut s.velo, &mut s.depth);
    Ok((proj.height, proj.width))
}

/// The velodyne depth map of `e` written straight to `out` ([`sparse::SparseNpy`]).
fn velodyne_frame_to_file(
    root: &Path,
    e: &SplitEntry,
    calibs: &BTreeMap<String, (Calib, Calib)>,
    s: &mut Scratch,
    out: &Path,
) -> Result<()> {
    let (proj, what) = velodyne_input(root, e, calibs, &mut s.bytes)?;
    let pts = kitti::iter_points(&s.bytes, &what)?;
    s.sparse.project(&proj, pts)?;
    s.sparse.write_and_clear(out)
}

/// Fills `s.depth` with the improved ground truth of `e`; returns `(height, width)`.
fn improved_frame(
    root: &Path,
    e: &SplitEntry,
    scale: f32,
    s: &mut Scratch,
) -> Result<(usize, usize)> {
    let p = improved_path(root, e)?;
    read_into(&p, &mut s.bytes)?;
    let png = decode_png16(&s.bytes, &p.display().to_string())?;
    s.depth = kitti::improved_depth(&png.data, png.width, png.height, scale)?.data;
    Ok((png.height, png.width))
}

/// Ground truth computed frame by frame in memory, with the same functions (and so the
/// same values) as the files `export-gt` writes; used by `eval --model` without a cache.
pub struct GtFrames {
    source: Source,
    root: PathBuf,
    improved_root: PathBuf,
    png_scale: f32,
    calibs: BTreeMap<String, (Calib, Calib)>,
}

impl GtFrames {
    /// Loads what the frames of `split` need (the calibration files for velodyne GT).
    pub fn new(
        source: Source,
        root: &Path,
        improved_root: Option<&Path>,
        png_scale: f32,
        split: &[SplitEntry],
    ) -> Result<Self> {
        let calibs = match source {
            Source::Velodyne => load_calibs(root, split)?,
            Source::Improved => BTreeMap::new(),
        };
        Ok(GtFrames {
            source,
            root: root.to_path_buf(),
            improved_root: improved_root.unwrap_or(root).to_path_buf(),
            png_scale,
            calibs,
        })
    }

    /// Fills `s.depth` with the ground truth of split line `i` (0-based) `e`; returns
    /// `(height, width)`. Errors name the split line and the file.
    pub fn frame(&self, i: usize, e: &SplitEntry, s: &mut Scratch) -> Result<(usize, usize)> {
        match self.source {
            Source::Velodyne => velodyne_frame(&self.root, e, &self.calibs, s),
            Source::Improved => improved_frame(&self.improved_root, e, self.png_scale, s),
        }
        .with_context(|| format!("split line {} ({} {})", i + 1, e.folder, e.frame))
    }

    /// Encodes frame `i` as `.npy` bytes into `s.npy`; returns its array name `NNNNNN`.
    fn encode(&self, i: usize, e: &SplitEntry, s: &mut Scratch) -> Result<String> {
        let (h, w) = self.frame(i, e, s)?;
        encode_f32_into(&[h, w], &s.depth, &mut s.npy)?;
        Ok(format!("{i:06}"))
    }

    /// Writes frame `i` as `dir/NNNNNN.npy` (velodyne frames streamed straight into the
    /// file); returns its name.
    fn write_file(&self, i: usize, e: &SplitEntry, s: &mut Scratch, dir: &Path) -> Result<String> {
        let name = format!("{i:06}");
        let p = dir.join(format!("{name}.npy"));
        if self.source == Source::Velodyne {
            velodyne_frame_to_file(&self.root, e, &self.calibs, s, &p)
                .with_context(|| format!("split line {} ({} {})", i + 1, e.folder, e.frame))?;
            return Ok(name);
        }
        self.encode(i, e, s)?;
        fs::write(&p, &s.npy).with_context(|| format!("cannot write {}", p.display()))?;
        Ok(name)
    }
}

/// Runs frames in parallel until one fails (unless --keep-going), counting them on the bar.
struct Guard {
    stop: AtomicBool,
    keep_going: bool,
    pb: indicatif::ProgressBar,
}

impl Guard {
    /// `f()`, or None when an earlier frame failed and the run stops.
    fn run<T>(&self, f: impl FnOnce() -> Result<T>) -> Option<Result<T>> {
        if self.stopped() {
            return None;
        }
        let r = f();
        if r.is_err() && !self.keep_going {
            self.stop.store(true, Ordering::Relaxed);
        }
        self.pb.inc(1);
        Some(r)
    }

    fn stopped(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }
}

/// The frames as keys of one `.npz`: computed in parallel chunks, streamed in order.
fn write_npz(
    args: &ExportOptions,
    split: &[SplitEntry],
    gt: &GtFrames,
    guard: &Guard,
    failures: &mut Failures,
) -> Result<()> {
    output_dir::check_replaceable_file(&args.out, args.overwrite)?;
    if let Some(parent) = args.out.parent() {
        crate::stale::clean(parent, false);
    }
    let indexed: Vec<(usize, &SplitEntry)> = split.iter().enumerate().collect();
    crate::atomic::write_atomic_with(&args.out, |w| {
        let mut npz = NpzWriter::new(w);
        for chunk in indexed.chunks(32) {
            let done: Vec<(Option<Result<String>>, Vec<u8>)> = chunk
                .par_iter()
                .map_init(Scratch::default, |s, &(i, e)| {
                    let r = guard.run(|| gt.encode(i, e, s));
                    (r, std::mem::take(&mut s.npy))
                })
                .collect();
            for (r, bytes) in done {
                let Some(r) = r else { continue };
                if let Ok(name) = &r {
                    npz.add(name, &bytes)?;
                }
                failures.note(r)?;
            }
            if guard.stopped() {
                break;
            }
        }
        npz.finish()?;
        Ok(())
    })
}

/// The frames as `NNNNNN.npy` files of a directory, which appears whole or not at all.
fn write_dir(
    args: &ExportOptions,
    split: &[SplitEntry],
    gt: &GtFrames,
    guard: &Guard,
    failures: &mut Failures,
) -> Result<()> {
    let out = OutDir::create(&args.out, args.overwrite)?;
    let results: Vec<Result<String>> = split
        .par_iter()
        .enumerate()
        .with_min_len(8)
        .map_init(Scratch::default, |s, (i, e)| {
            guard.run(|| gt.write_file(i, e, s, &out.tmp))
        })
        .flatten()
        .collect();
    for r in results {
        // On error `out` is dropped, which removes the temporary directory.
        failures.note(r)?;
    }
    out.commit()
}

/// Writes the ground truth of every split line of `args.split` to `args.out`, with a
/// progress bar; fails (after writing the rest, with `keep_going`) naming every bad frame.
pub fn export(args: &ExportOptions) -> Result<()> {
    let split_name = args.split.display().to_string();
    let split = kitti::parse_split(&read_text(&args.split)?, &split_name)?;
    if split.is_empty() {
        bail!("{split_name}: the split list is empty");
    }
    let improved = args.improved_root.as_deref();
    let gt = GtFrames::new(
        args.source,
        &args.kitti_root,
        improved,
        args.png_scale,
        &split,
    )?;
    let guard = Guard {
        stop: AtomicBool::new(false),
        keep_going: args.keep_going,
        pb: crate::progress::bar(split.len() as u64, "export-gt"),
    };
    let mut failures = Failures::new(args.keep_going);
    if is_npz(&args.out) {
        write_npz(args, &split, &gt, &guard, &mut failures)?;
    } else {
        write_dir(args, &split, &gt, &guard, &mut failures)?;
    }
    guard.pb.finish_and_clear();
    let written = split.len() - failures.len();
    failures.finish(|n| {
        format!(
            "{n} of {} frames failed; wrote the other {written} to {}",
            split.len(),
            args.out.display()
        )
    })?;
    crate::errln!(
        "wrote {written} ground-truth depth maps to {}",
        args.out.display()
    );
    Ok(())
}
