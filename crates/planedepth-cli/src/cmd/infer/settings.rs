//! The output-changing settings of `infer` as words, the way the provenance record
//! ([`super::provenance`]) stores them and its refusals show them: `--intrinsics` as
//! `721.5,721.5,609.6,172.9` (or `none`), `--post-process` as `plain`, `--depth-range` as
//! `1,80`, `--calib` as `PATH: fx,fy,cx,cy at WxH`.
//!
//! Records written before these words (planedepth 0.1.0 until 2026-12-23) hold Rust's debug
//! text of the same values (`None`, `Some(Intrinsics { fx: 721.5, … })`, `Plain`,
//! `Some(DepthRange { min_m: 1.0, max_m: 80.0 })`). [`legacy_words`] turns such a value into
//! today's words, so an output made by the earlier version with the same settings still
//! counts as made with them (resume keeps it; no refusal), and a refusal names old values in
//! words too.

use planedepth::Camera;
use planedepth_core::camera::Intrinsics;
use planedepth_core::postprocess::PostProcess;

/// Settings added to the record after it was first written, with the words of their
/// default: an older record that lacks one was made with its default. Whoever adds a
/// setting to the record adds it here, so outputs of earlier runs are not refused.
pub const ADDED_DEFAULTS: &[(&str, &str)] = &[];

/// `--post-process` in words (its flag value).
pub fn post_process_words(p: PostProcess) -> String {
    match p {
        PostProcess::None => "none",
        PostProcess::Plain => "plain",
        PostProcess::Edge => "edge",
    }
    .to_string()
}

fn four(k: &Intrinsics) -> String {
    format!("{},{},{},{}", k.fx, k.fy, k.cx, k.cy)
}

/// `--intrinsics` in words: `fx,fy,cx,cy` as the flag takes them, or `none`.
pub fn intrinsics_words(k: Option<&Intrinsics>) -> String {
    k.map_or_else(|| "none".to_string(), four)
}

/// A camera in words: `kitti`, `35 mm-equivalent F mm`, `fx,fy,cx,cy`, or for a calibration `fx,fy,cx,cy at WxH` (the
/// size its intrinsics belong to, when the file gives one).
pub fn camera_words(c: &Camera) -> String {
    match c {
        Camera::Kitti => "kitti".to_string(),
        Camera::Focal35mm(f) => format!("35 mm-equivalent {f} mm"),
        Camera::Intrinsics(k) => four(k),
        Camera::Calib(k, Some((w, h))) => format!("{} at {w}x{h}", four(k)),
        Camera::Calib(k, None) => four(k),
    }
}

/// `--depth-range` in words: `MIN,MAX` in metres as the flag takes them, or `none`.
pub fn depth_range_words(r: Option<[f32; 2]>) -> String {
    r.map_or_else(|| "none".to_string(), |[a, b]| format!("{a},{b}"))
}

/// The numbers in `text`, in order (`1.5e3`, `-2` and `721.0` included).
fn numbers(text: &str) -> Vec<f64> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let flush = |cur: &mut String, out: &mut Vec<f64>| {
        if let Ok(v) = cur.parse::<f64>() {
            out.push(v);
        }
        cur.clear();
    };
    for ch in text.chars() {
        let part = ch.is_ascii_digit()
            || ch == '.'
            || (ch == '-' && cur.is_empty())
            || ((ch == 'e' || ch == 'E') && !cur.is_empty())
            || ((ch == '-' || ch == '+') && cur.ends_with(['e', 'E']));
        if part {
            cur.push(ch);
        } else {
            flush(&mut cur, &mut out);
        }
    }
    flush(&mut cur, &mut out);
    out
}

fn join(v: &[f64]) -> String {
    v.iter().map(f64::to_string).collect::<Vec<_>>().join(",")
}

/// Today's words for `value` of setting `key` as an earlier record may hold it (Rust's debug
/// text); a value that is not in that form is returned as it is.
pub fn legacy_words(key: &str, value: &str) -> String {
    let v = value.trim();
    if v == "None" {
        return "none".to_string();
    }
    match key {
        "post-process" if ["Plain", "Edge"].contains(&v) => v.to_lowercase(),
        "intrinsics" if v.starts_with("Some(Intrinsics {") => {
            let n = numbers(v);
            if n.len() == 4 {
                join(&n)
            } else {
                value.to_string()
            }
        }
        "depth-range" if v.starts_with("Some(DepthRange {") => {
            // Recorded as f32: today's words print the same f32.
            let n: Vec<String> = numbers(v).iter().map(|&x| (x as f32).to_string()).collect();
            if n.len() == 2 {
                n.join(",")
            } else {
                value.to_string()
            }
        }
        "calib" => match value.rfind(" Calib(Intrinsics {") {
            Some(at) => {
                let n = numbers(&value[at..]);
                let path = &value[..at];
                match n.len() {
                    4 => format!("{path}: {}", join(&n)),
                    6 => format!("{path}: {} at {}x{}", join(&n[..4]), n[4], n[5]),
                    _ => value.to_string(),
                }
            }
            None => value.to_string(),
        },
        _ => value.to_string(),
    }
}

/// Whether setting `key` recorded as `old` (`None`: the record lacks it) is the same as
/// `new` (today's words).
pub fn same_setting(key: &str, old: Option<&str>, new: Option<&str>) -> bool {
    let default = || {
        ADDED_DEFAULTS
            .iter()
            .find(|(k, _)| *k == key)
            .map(|(_, d)| *d)
    };
    match (old, new) {
        (Some(o), Some(n)) => o == n || legacy_words(key, o) == n,
        (None, Some(n)) => default() == Some(n),
        (Some(o), None) => default() == Some(o),
        (None, None) => true,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn words_and_the_debug_text_of_earlier_records() {
        let k = Intrinsics {
            fx: 721.5377,
            fy: 721.0,
            cx: 609.5593,
            cy: 172.854,
        };
        assert_eq!(intrinsics_words(Some(&k)), "721.5377,721,609.5593,172.854");
        assert_eq!(intrinsics_words(None), "none");
        // What planedepth 0.1.0 recorded for the same values: `format!("{:?}", …)`.
        let old = format!("{:?}", Some(k));
        assert_eq!(
            old,
            "Some(Intrinsics { fx: 721.5377, fy: 721.0, cx: 609.5593, cy: 172.854 })"
        );
        assert_eq!(legacy_words("intrinsics", &old), intrinsics_words(Some(&k)));
        assert_eq!(legacy_words("intrinsics", "None"), "none");
        assert_eq!(legacy_words("post-process", "Edge"), "edge");
        assert_eq!(legacy_words("post-process", "None"), "none");
        assert_eq!(post_process_words(PostProcess::Edge), "edge");
        assert_eq!(
            legacy_words(
                "depth-range",
                "Some(DepthRange { min_m: 1.0, max_m: 80.5 })"
            ),
            depth_range_words(Some([1.0, 80.5]))
        );
        assert_eq!(depth_range_words(Some([1.0, 80.5])), "1,80.5");
        let cal = Camera::Calib(k, Some((1242.0, 375.0)));
        assert_eq!(
            legacy_words("calib", &format!("my calib.txt {cal:?}")),
            format!("my calib.txt: {}", camera_words(&cal))
        );
        assert_eq!(
            camera_words(&cal),
            "721.5377,721,609.5593,172.854 at 1242x375"
        );
        let cal = Camera::Calib(k, None);
        assert_eq!(
            legacy_words("calib", &format!("c.txt {cal:?}")),
            "c.txt: 721.5377,721,609.5593,172.854"
        );
        assert_eq!(numbers("a 1e-3, -2 x7.25"), vec![1e-3, -2.0, 7.25]);
        assert!(same_setting(
            "intrinsics",
            Some(&old),
            Some("721.5377,721,609.5593,172.854")
        ));
        assert!(!same_setting(
            "intrinsics",
            Some(&old),
            Some("721,721,609.5593,172.854")
        ));
        assert!(same_setting("no-legend", Some("false"), Some("false")));
        assert!(!same_setting("no-legend", None, Some("false")));
    }
}
