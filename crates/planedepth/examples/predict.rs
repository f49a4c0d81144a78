//! `cargo run -p planedepth --example predict -- IMAGE`: opens the bundled model, predicts
//! one image and prints the depth at its centre and the share of ground pixels.

use std::process::ExitCode;

use planedepth::{Camera, FrameView, Maps, PredictOptions, Predictor, RuntimeOptions};

fn main() -> ExitCode {
    let Some(path) = std::env::args_os().nth(1) else {
        eprintln!("usage: predict IMAGE");
        return ExitCode::from(2);
    };
    match run(std::path::Path::new(&path)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(path: &std::path::Path) -> Result<(), Box<dyn std::error::Error>> {
    let model = planedepth::default_model().ok_or("the bundled model was not found")?;
    let predictor = Predictor::open(&model, &RuntimeOptions::default())?;
    let img = image::open(path)
        .map_err(|e| format!("{}: {e}", path.display()))?
        .to_rgb8();
    let (w, h) = (img.width() as usize, img.height() as usize);
    let frame = FrameView::packed(img.as_raw(), w, h);
    let preds = predictor.predict(&[frame], &Camera::Kitti, &PredictOptions::default())?;
    let full = preds[0].at_input_size(Maps::ALL)?;
    let centre = full.depth_m[(h / 2) * w + w / 2];
    let ground = full.ground_prob.iter().filter(|&&g| g > 0.5).count() as f64 / (w * h) as f64;
    println!(
        "{}: {w}x{h}, depth at the centre {centre:.2} m, ground {:.1} % of the pixels",
        path.display(),
        100.0 * ground
    );
    Ok(())
}
