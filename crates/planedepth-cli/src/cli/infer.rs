//! The flags of `planedepth infer`.

use std::path::PathBuf;

use planedepth_core::camera::Intrinsics;
use planedepth_core::postprocess::PostProcess;

use super::parse;
use crate::render::OutputKind;

/// Arguments of `planedepth infer`.
#[derive(Debug, clap::Args)]
pub struct InferArgs {
    /// Images (PNG, JPEG, WebP, BMP, TIFF), videos (MP4, MKV, MOV, WebM, AVI: decoded by the
    /// system's FFmpeg, docs/video.md), directories (searched recursively) or glob patterns.
    /// A video's frames are written as `<stem>_<frame:06>_…` (frames numbered from 0 in
    /// decode order) with the table `<stem>_frames.csv` (frame,time_s,stem).
    pub inputs: Vec<PathBuf>,
    /// Output directory (sub-folders of directory inputs are kept under it).
    #[arg(long)]
    pub out: PathBuf,
    /// Exported model (default: the bundled models/planedepth-tiny-synth.onnx).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// A file with one image path per line (blank lines and `#` comments ignored).
    #[arg(long)]
    pub input_list: Option<PathBuf>,
    /// Process only the K-th (0-based) of N contiguous slices of the sorted input list.
    #[arg(long, value_name = "K/N")]
    pub shard: Option<Shard>,
    /// Images per network call (default: 4 on the CPU, 16 on a GPU).
    #[arg(long, value_parser = parse::at_least_one)]
    pub batch: Option<usize>,
    /// Threads for decoding/encoding and for ONNX Runtime (default: all cores).
    #[arg(long, value_parser = parse::threads)]
    pub threads: Option<usize>,
    /// Where the network runs: cpu, cuda[:N], tensorrt[:N], or auto (CUDA when it can be
    /// used, else the CPU, said on stderr). A GPU that cannot be used is an error, never a
    /// silent fall-back.
    #[arg(long, env = "PLANEDEPTH_DEVICE", default_value = "cpu", value_parser = parse::device)]
    pub device: planedepth::Device,
    /// Outputs, comma-separated or repeated (each is written once).
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "depth-npy,depth-png,color,ground"
    )]
    pub outputs: Vec<OutputKind>,
    /// Flip post-processing (official `--post_process`).
    #[arg(long, value_enum, default_value_t = PostProcess::None)]
    pub post_process: PostProcess,
    /// Camera intrinsics in pixels of the input images: fx,fy,cx,cy.
    #[arg(long, value_name = "FX,FY,CX,CY", conflicts_with = "calib", value_parser = parse::intrinsics)]
    pub intrinsics: Option<Intrinsics>,
    /// KITTI calib_cam_to_cam.txt: P_rect_02 (scaled by S_rect_02 to the input size).
    #[arg(long)]
    pub calib: Option<PathBuf>,
    /// The camera when neither --intrinsics nor --calib is given: `auto` takes each photo's
    /// EXIF focal length (35 mm equivalent, square pixels, centred) where it has one, else
    /// the KITTI default; `kitti` always the KITTI default (fx = 0.58 x width, fy = fx).
    #[arg(long, value_enum, default_value_t = CameraChoice::Auto, conflicts_with_all = ["intrinsics", "calib"])]
    pub camera: CameraChoice,
    /// How frames meet the model's aspect: `squash` resizes the whole frame (official,
    /// distorts frames of another aspect); `crop` takes a band of the model's aspect
    /// (undistorted; outside it depth is invalid: 0 in PNG, NaN in .npy).
    #[arg(long, value_enum, default_value_t = FitChoice::Squash)]
    pub fit: FitChoice,
    /// Where the band of `--fit crop` lies, from 0 (top) to 1 (bottom) (default 0.5,
    /// centred).
    #[arg(long, value_name = "F", value_parser = parse::fraction)]
    pub crop_y: Option<f32>,
    /// Continue after a bad input; exit non-zero at the end if any failed.
    #[arg(long)]
    pub keep_going: bool,
    /// Rewrite outputs that already exist (default: skip inputs whose outputs all exist).
    #[arg(long)]
    pub overwrite: bool,
    /// ONNX Runtime library (default: ORT_DYLIB_PATH, the repository's .venv, python3).
    #[arg(long)]
    pub ort_lib: Option<PathBuf>,
    /// Draw no legends: `_color.png` and `_confidence.png` are then the bare maps at the
    /// input size (default: a colour bar in metres / the confidence meaning below them).
    #[arg(long)]
    pub no_legend: bool,
    /// A fixed depth scale for `_color.png` and the panel, metres (near,far): frames of one
    /// sequence get comparable colours (default: each frame's own scale; videos: a scale
    /// set from the first 8 frames of their sequence and kept).
    #[arg(long, value_name = "MIN,MAX", value_parser = parse::depth_range)]
    pub depth_range: Option<[f32; 2]>,
    /// The size of the outputs (and of the frame as decoded): `input` (the frame's own, at
    /// most 40 MP), `network` (the model's input size, e.g. 640x192) or `max-side=N` (long
    /// side at most N pixels, aspect kept, never enlarged; also `max-side:N`). Default: the
    /// input's size up to 40 MP, else max-side=4096. Photos up to 200 MP are accepted.
    #[arg(long, value_name = "input|network|max-side=N")]
    pub output_size: Option<crate::output_size::OutputSize>,
    /// Videos: take every N-th frame in range (decode order; the first in range, then every
    /// N-th after it: `--every 5` takes frames 0, 5, 10, …).
    #[arg(long, value_name = "N", value_parser = parse::every, default_value_t = 1)]
    pub every: u64,
    /// Videos: first frame to take, inclusive: seconds of presentation time (`2.5` or
    /// `2.5s`) or a frame number in decode order (`f120`).
    #[arg(long, value_name = "T")]
    pub start: Option<crate::video::select::Point>,
    /// Videos: end of the range, exclusive: seconds (`10`, `10s`: frames before 10 s) or a
    /// frame number (`f300`: frames before frame 300).
    #[arg(long, value_name = "T")]
    pub end: Option<crate::video::select::Point>,
    /// Treat the images of each directory given (each folder of it that holds images) as
    /// one sequence, in the order of their names, for the video outputs (color-video,
    /// ground-video, panel-video): a KITTI drive's `image_02/data` becomes one video.
    #[arg(long)]
    pub as_video: bool,
    /// Frame rate of the videos of `--as-video` image sequences, frames per second
    /// (default 10, KITTI's camera rate).
    #[arg(long, value_name = "F", default_value_t = crate::video::frames_dir::DEFAULT_FPS,
          value_parser = parse::positive, requires = "as_video")]
    pub fps: f64,
    /// Print a JSON summary of the run on stdout (done, skipped, failed, seconds, images/s,
    /// out, model, outputs).
    #[arg(long)]
    pub json: bool,
    /// Write per-stage timings (decode, resize, network, compose, encode, write) as JSON.
    #[arg(long, value_name = "FILE")]
    pub timings: Option<PathBuf>,
}

/// `--camera`: what camera a frame without --intrinsics or --calib is seen by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum CameraChoice {
    /// The photo's EXIF focal length where it has one, else the KITTI default.
    Auto,
    /// The KITTI default for every frame.
    Kitti,
}

/// `--fit`: how a frame is fitted to the model's input.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum FitChoice {
    /// The whole frame resized to the model's size (official).
    Squash,
    /// A band of the model's aspect, placed by --crop-y.
    Crop,
}

/// A `--shard K/N` selection: the K-th (0-based) of N contiguous slices.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// Slice index, `0 <= k < n`.
    pub k: usize,
    /// Number of slices.
    pub n: usize,
}

impl std::str::FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        let (k, n) = s
            .split_once('/')
            .ok_or_else(|| format!("--shard {s:?}: expected K/N, e.g. 0/4"))?;
        let k: usize = k
            .trim()
            .parse()
            .map_err(|_| format!("--shard {s:?}: K is not a number"))?;
        let n: usize = n
            .trim()
            .parse()
            .map_err(|_| format!("--shard {s:?}: N is not a number"))?;
        if n == 0 || k >= n {
            return Err(format!("--shard {s:?}: need 0 <= K < N (K is 0-based)"));
        }
        Ok(Shard { k, n })
    }
}

impl Shard {
    /// The index range of this shard in a list of `len` items: `[len*k/n, len*(k+1)/n)`,
    /// computed in 128 bits so that no `K`, `N` or length can overflow.
    pub fn range(&self, len: usize) -> std::ops::Range<usize> {
        let at = |k: usize| (len as u128 * k as u128 / self.n as u128) as usize;
        at(self.k)..at(self.k + 1)
    }
}
