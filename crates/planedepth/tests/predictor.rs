//! The library on the bundled model: open, info, predict, the stream, and its errors.
//! ONNX Runtime comes from the repository's `.venv` (scripts/setup.sh); threads are pinned
//! to 1 wherever two results are compared bit for bit.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};

use planedepth::{
    Camera, Error, FrameProblem, FrameView, Image, Job, Maps, PredictOptions, Prediction,
    Predictor, RuntimeOptions, StageTimes, StreamOptions, Variant,
};
use planedepth_core::postprocess::PostProcess;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn model() -> PathBuf {
    repo().join("models/planedepth-tiny-synth.onnx")
}

fn open(path: &Path) -> planedepth::Result<Predictor> {
    Predictor::open(path, &RuntimeOptions::with_threads(1))
}

/// An example frame of the synthetic world (621×188 RGB).
fn example(name: &str) -> Image {
    let img = image::open(repo().join("examples").join(name))
        .unwrap()
        .to_rgb8();
    Image {
        width: img.width() as usize,
        height: img.height() as usize,
        rgb: img.into_raw(),
    }
}

#[test]
fn info_is_the_typed_metadata() {
    let p = open(&model()).unwrap();
    let info = p.info();
    assert_eq!((info.width, info.height), (192, 64));
    assert_eq!(
        (info.n_vertical, info.n_ground, info.n_planes()),
        (49, 14, 63)
    );
    assert_eq!((info.d_min, info.d_max), (0.6, 90.0));
    assert_eq!((info.baseline_m, info.fx_norm), (0.54, 0.58));
    assert_eq!(info.variant, Variant::Fp32Int8Weights);
    assert_eq!(info.training_data.as_deref(), Some("synthetic"));
    assert_eq!(info.config.as_deref(), Some("tiny"));
    assert!(info.synthetic_only(&model()));
    assert_eq!(p.network_size(), (192, 64));
    assert_eq!(info.plane_set().unwrap().n_planes(), 63);
}

#[test]
fn predict_gives_depth_consistent_with_disparity_at_both_sizes() {
    let p = open(&model()).unwrap();
    let img = example("synth_0000.png");
    let preds = p
        .predict(&[img.view()], &Camera::Kitti, &PredictOptions::default())
        .unwrap();
    assert_eq!(preds.len(), 1);
    let pr = &preds[0];
    assert_eq!((pr.width, pr.height), (192, 64));
    assert_eq!((pr.input_width, pr.input_height), (621, 188));
    // the KITTI convention at the input's size: fx = 0.58 W_in
    assert_eq!(pr.intrinsics[0], 0.58f32 * 621.0);
    // depth = 0.54·fx_in / (d_net · W_in / W_net) = 0.54·0.58·192 / d_net
    for (&d, &z) in pr.disparity.iter().zip(&pr.depth_m) {
        assert!(d > 0.0 && d <= 90.0, "{d}");
        let want = 0.54 * (0.58 * 621.0) / (d * (621.0 / 192.0));
        assert!((z - want).abs() <= 1e-4 * want, "{z} vs {want}");
    }
    for v in pr.ground_prob.iter().chain(&pr.confidence) {
        assert!((0.0..=1.0).contains(v));
    }
    let full = pr.at_input_size(Maps::ALL).unwrap();
    assert_eq!((full.width, full.height), (621, 188));
    assert_eq!(full.depth_m.len(), 621 * 188);
    assert_eq!(full.ground_prob.len(), 621 * 188);
    let bare = pr.at_input_size(Maps::default()).unwrap();
    assert!(bare.ground_prob.is_empty() && bare.confidence.is_empty());
    assert_eq!(bare.depth_m, full.depth_m);
    // the bottom rows of a road scene are ground
    let bottom = &full.ground_prob[187 * 621..];
    assert!(bottom.iter().filter(|&&g| g > 0.5).count() > 621 / 2);
    // points: only valid pixels, z is the depth
    let pts = full.points();
    assert_eq!(pts.len(), full.depth_m.iter().filter(|&&z| z > 0.0).count());
    let (xyz, i) = pts[pts.len() / 2];
    assert_eq!(xyz[2], full.depth_m[i]);
}

#[test]
fn a_batch_equals_its_frames_one_by_one_up_to_batch_noise_and_keeps_sizes() {
    let p = open(&model()).unwrap();
    let a = example("synth_0000.png");
    let b = example("synth_0012.png");
    // a frame of another size in the same batch, with padded rows
    let (w, h) = (300, 100);
    let mut padded = Vec::new();
    for y in 0..h {
        let row = &b.rgb[y * b.width * 3..y * b.width * 3 + w * 3];
        padded.extend_from_slice(row);
        padded.extend_from_slice(&[0; 6]);
    }
    let c = FrameView::new(&padded, w, h, 3 * w + 6);
    let opts = PredictOptions {
        post_process: PostProcess::Edge,
        ..PredictOptions::default()
    };
    let batch = p.predict(&[a.view(), c], &Camera::Kitti, &opts).unwrap();
    let alone = p.predict(&[c], &Camera::Kitti, &opts).unwrap();
    assert_eq!((batch[1].input_width, batch[1].input_height), (300, 100));
    let close = batch[1]
        .disparity
        .iter()
        .zip(&alone[0].disparity)
        .all(|(x, y)| (x - y).abs() <= 1e-3 * y.abs().max(1.0));
    assert!(close);
    assert!(batch[0].timings.network_s > 0.0 && batch[0].timings.compose_s > 0.0);
}

#[test]
fn frame_errors_name_the_frame_and_what_is_wrong() {
    let p = open(&model()).unwrap();
    let good = example("synth_0000.png");
    let none = PredictOptions::default();
    let err = p.predict(&[], &Camera::Kitti, &none).unwrap_err();
    assert!(matches!(err, Error::EmptyBatch), "{err}");
    let zero = FrameView::packed(&[], 0, 10);
    let err = p
        .predict(&[good.view(), zero], &Camera::Kitti, &none)
        .unwrap_err();
    assert!(
        matches!(
            err,
            Error::Frame {
                index: 1,
                problem: FrameProblem::ZeroSize { .. }
            }
        ),
        "{err}"
    );
    assert_eq!(err.to_string(), "frame 1 has zero size (0x10)");
    let short = FrameView::packed(&good.rgb[..good.rgb.len() - 1], good.width, good.height);
    let err = p.predict(&[short], &Camera::Kitti, &none).unwrap_err();
    assert!(
        matches!(
            err,
            Error::Frame {
                index: 0,
                problem: FrameProblem::Buffer { .. }
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("need 350244"), "{err}");
}

/// The model file with its `metadata_props` (ModelProto field 14) taken out, or with the
/// `planedepth.n_vertical` value replaced: a walk over the top-level protobuf fields.
fn rewrite_model(bytes: &[u8], edit: &dyn Fn(&[u8]) -> Option<Vec<u8>>) -> Vec<u8> {
    fn varint(b: &[u8], i: &mut usize) -> u64 {
        let mut v = 0u64;
        let mut shift = 0;
        loop {
            let byte = b[*i];
            *i += 1;
            v |= ((byte & 0x7f) as u64) << shift;
            if byte & 0x80 == 0 {
                return v;
            }
            shift += 7;
        }
    }
    fn put_varint(out: &mut Vec<u8>, mut v: u64) {
        loop {
            let byte = (v & 0x7f) as u8;
            v >>= 7;
            if v == 0 {
                out.push(byte);
                return;
            }
            out.push(byte | 0x80);
        }
    }
    let (mut out, mut i) = (Vec::new(), 0);
    while i < bytes.len() {
        let start = i;
        let tag = varint(bytes, &mut i);
        match tag & 7 {
            0 => {
                varint(bytes, &mut i);
            }
            2 => {
                let len = varint(bytes, &mut i) as usize;
                let body = &bytes[i..i + len];
                i += len;
                if tag >> 3 == 14 {
                    if let Some(new) = edit(body) {
                        put_varint(&mut out, tag);
                        put_varint(&mut out, new.len() as u64);
                        out.extend_from_slice(&new);
                    }
                    continue;
                }
            }
            5 => i += 4,
            1 => i += 8,
            w => panic!("wire type {w}"),
        }
        out.extend_from_slice(&bytes[start..i]);
    }
    out
}

#[test]
fn model_errors_are_typed() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("absent.onnx");
    let err = open(&missing).unwrap_err();
    assert!(matches!(err, Error::ModelFile { .. }), "{err}");
    assert!(err.to_string().contains("absent.onnx"), "{err}");

    let bytes = std::fs::read(model()).unwrap();
    let bare = dir.path().join("bare.onnx");
    std::fs::write(&bare, rewrite_model(&bytes, &|_| None)).unwrap();
    let err = open(&bare).unwrap_err();
    assert!(matches!(err, Error::Metadata { .. }), "{err}");
    assert!(
        err.to_string().contains("has no PlaneDepth metadata"),
        "{err}"
    );

    // metadata that disagrees with the graph: 40 vertical planes, 63 in the graph
    let key = b"planedepth.n_vertical";
    let lying = dir.path().join("lying.onnx");
    let edit = |body: &[u8]| {
        if !body.windows(key.len()).any(|w| w == key) {
            return Some(body.to_vec());
        }
        let mut e = vec![0x0a, key.len() as u8];
        e.extend_from_slice(key);
        e.extend_from_slice(&[0x12, 2, b'4', b'0']);
        Some(e)
    };
    std::fs::write(&lying, rewrite_model(&bytes, &edit)).unwrap();
    let err = open(&lying).unwrap_err();
    assert!(err.to_string().contains("metadata says 54 planes"), "{err}");

    let not_onnx = dir.path().join("text.onnx");
    std::fs::write(&not_onnx, b"not a model").unwrap();
    let err = open(&not_onnx).unwrap_err();
    assert!(matches!(err, Error::Session { .. }), "{err}");
}

/// A stream job that keeps each prediction by its item index.
struct Collect {
    frames: Vec<Image>,
    out: std::sync::Mutex<Vec<Option<Prediction>>>,
}

impl Job for Collect {
    type Item = usize;
    type Error = Error;
    type State = ();

    fn load(&self, i: &usize) -> planedepth::Result<Image> {
        match self.frames.get(*i) {
            Some(f) => Ok(f.clone()),
            None => Err(Error::EmptyBatch),
        }
    }

    fn done(
        &self,
        _: &mut (),
        i: &usize,
        image: &Image,
        p: Prediction,
        _: &StageTimes,
    ) -> planedepth::Result<()> {
        assert!(image.rgb.is_empty(), "colours are dropped unless kept");
        self.out.lock().unwrap()[*i] = Some(p);
        Ok(())
    }
}

#[test]
fn the_stream_equals_predict_at_the_same_batch_and_reports_failures() {
    let p = open(&model()).unwrap();
    let frames: Vec<Image> = ["synth_0000.png", "synth_0012.png", "synth_0024.png"]
        .iter()
        .map(|n| example(n))
        .collect();
    let job = Collect {
        out: std::sync::Mutex::new(vec![None; 4]),
        frames,
    };
    let opts = StreamOptions {
        batch: 1,
        keep_going: true,
        post_process: PostProcess::None,
        camera: Camera::Kitti,
        fit: planedepth::Fit::Squash,
        keep_images: false,
    };
    // item 3 has no frame: it fails, the others are done
    let s = p.stream(0..4usize, &job, &opts).unwrap();
    assert_eq!(s.done, 3);
    assert_eq!(s.failed.len(), 1);
    assert_eq!(s.failed[0].0, 3);
    let out = job.out.into_inner().unwrap();
    for (i, f) in job.frames.iter().enumerate() {
        let direct = p
            .predict(&[f.view()], &Camera::Kitti, &PredictOptions::default())
            .unwrap();
        let streamed = out[i].as_ref().unwrap();
        assert_eq!(streamed.disparity, direct[0].disparity, "frame {i}");
        assert_eq!(streamed.depth_m, direct[0].depth_m, "frame {i}");
        assert_eq!(streamed.ground_prob, direct[0].ground_prob, "frame {i}");
    }
}
