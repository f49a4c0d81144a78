//! `planedepth info MODEL.onnx`: an exported model's metadata and its plane set.

use std::fmt::Write as _;

use anyhow::Result;

use planedepth::{ModelInfo, Predictor, RuntimeOptions};

use crate::cli::info::InfoArgs;

/// `v` for people: at most three decimals, trailing zeros dropped (`0.6000000238` → `0.6`).
pub fn human(v: f64) -> String {
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.to_string()
    }
}

/// The report as JSON: `model`, `metadata` (every `planedepth.*` key but `config_json`, as
/// text), `plane_set` and `planes` (per plane its `index`, `kind`, and `disparity_px` with
/// `depth_m` for vertical planes or `camera_height_m` for ground planes, at residual 0).
pub fn report_json(meta: &ModelInfo, model: &str) -> Result<serde_json::Value> {
    let set = &meta.plane_set()?;
    let metadata: serde_json::Map<String, serde_json::Value> = meta
        .all
        .iter()
        .filter(|(k, _)| k != "config_json")
        .map(|(k, v)| (k.clone(), serde_json::json!(v)))
        .collect();
    let bf = meta.baseline_m as f64 * meta.fx_norm as f64 * meta.width as f64;
    let mut planes = Vec::new();
    for k in 0..set.n_vertical {
        let d = set.vertical_disparity(k, 0.0);
        planes.push(serde_json::json!({
            "index": k, "kind": "vertical", "disparity_px": d, "depth_m": bf / d,
        }));
    }
    for j in 0..set.n_ground {
        planes.push(serde_json::json!({
            "index": set.n_vertical + j, "kind": "ground",
            "camera_height_m": set.ground_height_m(j, 0.0),
        }));
    }
    Ok(serde_json::json!({
        "model": model,
        "metadata": metadata,
        "plane_set": {
            "n_planes": set.n_planes(), "n_vertical": set.n_vertical, "n_ground": set.n_ground,
            "disparity_min_px": set.d_min, "disparity_max_px": set.d_max,
            "at_width": meta.width,
            "camera_height_min_m": set.h_min, "camera_height_max_m": set.h_max,
        },
        "planes": planes,
    }))
}

/// The report printed by `planedepth info` (metadata, then one line per plane at residual 0,
/// with depths in metres for an uncropped frame under the KITTI stereo convention).
pub fn report(meta: &ModelInfo, model: &str) -> Result<String> {
    let set = &meta.plane_set()?;
    let mut s = String::new();
    writeln!(s, "model: {model}")?;
    for (k, v) in &meta.all {
        if k != "config_json" {
            writeln!(s, "  {k}: {v}")?;
        }
    }
    writeln!(
        s,
        "plane set: {} planes = {} vertical (disparities {}..{} px at width {}) + {} ground (camera heights {}..{} m)",
        set.n_planes(),
        set.n_vertical,
        human(set.d_min),
        human(set.d_max),
        meta.width,
        set.n_ground,
        human(set.h_min),
        human(set.h_max)
    )?;
    writeln!(
        s,
        "  index  kind      disparity    metric depth (full frame, residual 0)"
    )?;
    let bf = meta.baseline_m as f64 * meta.fx_norm as f64 * meta.width as f64;
    for k in 0..set.n_vertical {
        let d = set.vertical_disparity(k, 0.0);
        writeln!(s, "  {k:5}  vertical  {d:8.3} px  {:8.3} m", bf / d)?;
    }
    for j in 0..set.n_ground {
        let hm = set.ground_height_m(j, 0.0);
        writeln!(
            s,
            "  {:5}  ground    {hm:8.3} m   (camera height, not a disparity; depth varies per row)",
            set.n_vertical + j
        )?;
    }
    Ok(s)
}

/// Runs the command.
pub fn run(args: InfoArgs) -> Result<()> {
    let path = match args.model {
        Some(p) => p,
        None => crate::model::default_model()?,
    };
    let runtime = RuntimeOptions {
        ort_lib: args.ort_lib.clone(),
        device: args.device,
        ..RuntimeOptions::with_threads(1)
    };
    let predictor = Predictor::open(&path, &runtime)?;
    let choice = predictor.device()?;
    let providers = planedepth::device::providers_offered();
    let name = path.display().to_string();
    let meta = predictor.info();
    if args.json {
        let mut doc = report_json(meta, &name)?;
        doc["providers"] = serde_json::json!(providers);
        doc["device"] = serde_json::json!(choice.device.to_string());
        if let Some(note) = &choice.note {
            doc["device_note"] = serde_json::json!(note);
        }
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        print!("{}", report(meta, &name)?);
        let why = choice
            .note
            .as_ref()
            .map(|n| format!(" (auto: {n})"))
            .unwrap_or_default();
        println!(
            "runtime: providers {}; device {}{why}",
            providers.join(", "),
            choice.device
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn numbers_for_people() {
        assert_eq!(super::human(0.6000000238418579), "0.6");
        assert_eq!(super::human(90.0), "90");
        assert_eq!(super::human(1.23456), "1.235");
        assert_eq!(super::human(-0.0001), "0");
    }
}
