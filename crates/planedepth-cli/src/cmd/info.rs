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

/// Whether `c` must not reach a terminal raw: C0 controls (ESC, CR, LF, TAB, …), DEL, C1
/// controls (U+0080–U+009F, e.g. the one-byte CSI U+009B) and the bidirectional overrides and
/// isolates that reorder what a terminal shows (U+202A–U+202E, U+2066–U+2069).
fn is_unsafe_char(c: char) -> bool {
    c.is_control() || matches!(c, '\u{202a}'..='\u{202e}' | '\u{2066}'..='\u{2069}')
}

/// `s` safe for a terminal or a log: every [`is_unsafe_char`] written as `\xHH` (below
/// U+0100) or `\u{HHHH}`, so a model's metadata cannot move the cursor, clear the screen,
/// rewrite earlier lines or hide text (`"a\x1b[2Jb"` is printed as the ten characters
/// `a\x1b[2Jb`).
pub fn escape_control(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        if !is_unsafe_char(c) {
            out.push(c);
        } else if (c as u32) < 0x100 {
            let _ = write!(out, "\\x{:02x}", c as u32);
        } else {
            let _ = write!(out, "\\u{{{:04x}}}", c as u32);
        }
    }
    out
}

/// A JSON text with the characters serde_json leaves raw inside strings (DEL, C1 controls,
/// bidirectional controls; it escapes C0 itself) written as `\uHHHH` escapes: the same JSON
/// value, safe to print. Those characters can only occur inside strings, so replacing them
/// everywhere keeps the document valid.
pub fn json_ascii_controls(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        // C0 characters only occur raw as whitespace between tokens: serde_json escapes them
        // inside strings.
        if is_unsafe_char(c) && c as u32 >= 0x20 {
            let _ = write!(out, "\\u{:04x}", c as u32);
        } else {
            out.push(c);
        }
    }
    out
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
    writeln!(s, "model: {}", escape_control(model))?;
    for (k, v) in &meta.all {
        if k != "config_json" {
            writeln!(s, "  {}: {}", escape_control(k), escape_control(v))?;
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
    let text = if args.json {
        let mut doc = report_json(meta, &name)?;
        doc["providers"] = serde_json::json!(providers);
        doc["device"] = serde_json::json!(choice.device.to_string());
        if let Some(note) = &choice.note {
            doc["device_note"] = serde_json::json!(note);
        }
        let json = serde_json::to_string_pretty(&doc)?;
        format!("{}\n", json_ascii_controls(&json))
    } else {
        let why = choice
            .note
            .as_ref()
            .map(|n| format!(" (auto: {n})"))
            .unwrap_or_default();
        format!(
            "{}runtime: providers {}; device {}{why}\n",
            report(meta, &name)?,
            providers.join(", "),
            choice.device
        )
    };
    crate::stdout::print(&text)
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

    #[test]
    fn control_characters_are_escaped() {
        use super::{escape_control, json_ascii_controls};
        assert_eq!(escape_control("a\x1b[2Jb"), "a\\x1b[2Jb");
        assert_eq!(escape_control("x\ry\nz\t"), "x\\x0dy\\x0az\\x09");
        assert_eq!(escape_control("\u{7f}\u{9b}31m"), "\\x7f\\x9b31m");
        assert_eq!(escape_control("\u{202e}abc"), "\\u{202e}abc");
        assert_eq!(escape_control("Grüße, 东京 – ok"), "Grüße, 东京 – ok");
        let v = serde_json::json!({"k": "a\u{1b}\u{7f}\u{9b}\u{2067}é"});
        let text = json_ascii_controls(&serde_json::to_string_pretty(&v).unwrap_or_default());
        assert!(text.is_ascii() || text.contains('é'), "{text}");
        assert!(
            !text.chars().any(|c| super::is_unsafe_char(c) && c != '\n'),
            "{text}"
        );
        let back: serde_json::Value = serde_json::from_str(&text).unwrap_or_default();
        assert_eq!(back, v);
    }
}
