//! The library's `Prediction` resized to the input equals what `planedepth infer` writes
//! (`_disp.npy`, `_depth.npy`) bit for bit, on the synthetic example frames, with one
//! thread and batch 1 on both sides (ONNX Runtime's results depend on the batch size).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;

use assert_cmd::Command;
use planedepth::{Camera, FrameView, Maps, PredictOptions, Predictor, RuntimeOptions};
use planedepth_core::postprocess::PostProcess;

fn repo() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn npy_f32(path: &Path) -> Vec<f32> {
    let bytes = std::fs::read(path).unwrap();
    planedepth_io::npy::decode_f32(&bytes, &path.display().to_string())
        .unwrap()
        .data
}

#[test]
fn library_prediction_equals_infer_outputs_bit_for_bit() {
    let model = repo().join("models/planedepth-tiny-synth.onnx");
    let dir = tempfile::tempdir().unwrap();
    for post in [PostProcess::None, PostProcess::Edge] {
        let out = dir.path().join(format!("{post:?}"));
        Command::cargo_bin("planedepth")
            .unwrap()
            .args(["infer", "--quiet", "--threads", "1", "--batch", "1"])
            .arg(repo().join("examples"))
            .arg("--out")
            .arg(&out)
            .arg("--model")
            .arg(&model)
            .args(["--outputs", "depth-npy,disp-npy", "--post-process"])
            .arg(format!("{post:?}").to_lowercase())
            .assert()
            .success();
        let p = Predictor::open(&model, &RuntimeOptions::with_threads(1)).unwrap();
        for stem in ["synth_0000", "synth_0012", "synth_0024", "synth_0036"] {
            let img = image::open(repo().join("examples").join(format!("{stem}.png")))
                .unwrap()
                .to_rgb8();
            let (w, h) = (img.width() as usize, img.height() as usize);
            let frame = FrameView::packed(img.as_raw(), w, h);
            let opts = PredictOptions {
                post_process: post,
                ..PredictOptions::default()
            };
            let pred = p.predict(&[frame], &Camera::Kitti, &opts).unwrap();
            let full = pred[0].at_input_size(Maps::default()).unwrap();
            let disp = npy_f32(&out.join(format!("{stem}_disp.npy")));
            let depth = npy_f32(&out.join(format!("{stem}_depth.npy")));
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(
                bits(&full.disparity),
                bits(&disp),
                "{stem} {post:?} disparity"
            );
            assert_eq!(bits(&full.depth_m), bits(&depth), "{stem} {post:?} depth");
        }
    }
}
