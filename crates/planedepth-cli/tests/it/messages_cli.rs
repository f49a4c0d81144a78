//! Messages in words: per-frame warnings name the first frame and the count, and the
//! provenance record's settings are words, while a record written with the earlier debug
//! text of the same settings is still honoured.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use assert_cmd::Command;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn run(args: &[&str], extra: &[&std::ffi::OsStr]) -> (bool, String) {
    let o = Command::cargo_bin("planedepth")
        .unwrap()
        .current_dir(repo())
        .env_remove("ORT_DYLIB_PATH")
        .env_remove("PLANEDEPTH_MODEL")
        .args(args)
        .args(extra)
        .output()
        .unwrap();
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

#[test]
fn per_frame_warnings_name_the_first_frame_and_the_count() {
    let d = tempfile::tempdir().unwrap();
    let frames = d.path().join("frames");
    std::fs::create_dir_all(&frames).unwrap();
    for i in 0..5 {
        image::RgbImage::from_pixel(40, 40, image::Rgb([40 * i as u8, 90, 60]))
            .save(frames.join(format!("sq{i}.png")))
            .unwrap();
    }
    let out = d.path().join("out");
    let (ok, err) = run(
        &["infer", "--outputs", "depth-npy", "--threads", "1"],
        &[frames.as_os_str(), "--out".as_ref(), out.as_os_str()],
    );
    assert!(ok, "{err}");
    let first = frames.join("sq0.png").display().to_string();
    // In full once, at the first frame ...
    assert_eq!(
        err.matches("but the model takes 192x64").count(),
        1,
        "{err}"
    );
    assert!(err.contains(&format!("{first} is 40x40")), "{err}");
    // ... and at the end the first and how many more.
    assert!(
        err.contains(&format!(
            "warning: 5 frames were squashed to the model's aspect 3.00: {first} and 4 more"
        )),
        "{err}"
    );
    assert!(
        err.contains(&format!(
            "warning: 5 frames that are not KITTI-shaped have metres from the KITTI \
             focal-length default: {first} and 4 more"
        )),
        "{err}"
    );
    assert_eq!(err.matches(" and 4 more").count(), 2, "{err}");
    // One frame: no summary line; --quiet: neither.
    let one = frames.join("sq3.png");
    let (ok, err) = run(
        &["infer", "--outputs", "depth-npy", "--overwrite"],
        &[one.as_os_str(), "--out".as_ref(), out.as_os_str()],
    );
    assert!(
        ok && err.contains("sq3.png is 40x40") && !err.contains("more"),
        "{err}"
    );
    let (ok, err) = run(
        &["infer", "--outputs", "depth-npy", "--overwrite", "-q"],
        &[frames.as_os_str(), "--out".as_ref(), out.as_os_str()],
    );
    assert!(ok && !err.contains("warning"), "{err}");
}

/// Rewrites every recorded set's settings as planedepth 0.1.0 wrote them (Rust's debug text),
/// under a set id that is not this version's.
fn make_record_old(out: &Path) {
    let path = out.join(".planedepth-infer.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let old_text = |k: &str, s: &str| -> String {
        match (k, s) {
            (_, "none") => "None".into(),
            ("post-process", "edge") => "Edge".into(),
            ("intrinsics", "700,690,96,32") => {
                "Some(Intrinsics { fx: 700.0, fy: 690.0, cx: 96.0, cy: 32.0 })".into()
            }
            ("depth-range", "1,80") => "Some(DepthRange { min_m: 1.0, max_m: 80.0 })".into(),
            (_, s) => s.into(),
        }
    };
    let sets = v["sets"].as_object().unwrap().clone();
    let mut new_sets = serde_json::Map::new();
    for (i, (id, mut set)) in sets.into_iter().enumerate() {
        let settings = set["settings"].as_object_mut().unwrap();
        for (k, val) in settings.iter_mut() {
            *val = serde_json::Value::String(old_text(k, val.as_str().unwrap()));
        }
        let old_id = format!("{i:016x}");
        for f in v["files"].as_object_mut().unwrap().values_mut() {
            if f.as_str() == Some(id.as_str()) {
                *f = serde_json::Value::String(old_id.clone());
            }
        }
        new_sets.insert(old_id, set);
    }
    v["sets"] = serde_json::Value::Object(new_sets);
    std::fs::write(&path, serde_json::to_string_pretty(&v).unwrap()).unwrap();
}

#[test]
fn record_settings_are_words_and_old_records_still_count() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("out");
    let flags = [
        "infer",
        "examples/synth_0000.png",
        "--outputs",
        "depth-npy,color",
        "--intrinsics",
        "700,690,96,32",
        "--post-process",
        "edge",
        "--depth-range",
        "1,80",
        "-q",
    ];
    let o: [&std::ffi::OsStr; 2] = ["--out".as_ref(), out.as_os_str()];
    let (ok, err) = run(&flags, &o);
    assert!(ok && err.contains("done 1, skipped 0"), "{err}");
    let record = std::fs::read_to_string(out.join(".planedepth-infer.json")).unwrap();
    for words in [
        r#""intrinsics": "700,690,96,32""#,
        r#""post-process": "edge""#,
        r#""depth-range": "1,80""#,
    ] {
        assert!(record.contains(words), "{words} in {record}");
    }
    assert!(!record.contains("Some("), "{record}");
    // A record of the earlier version (debug text) with the same settings: resumed, not refused.
    make_record_old(&out);
    let old = std::fs::read_to_string(out.join(".planedepth-infer.json")).unwrap();
    assert!(old.contains("Some(Intrinsics { fx: 700.0"), "{old}");
    let depth = out.join("synth_0000_depth.npy");
    let before = std::fs::read(&depth).unwrap();
    let (ok, err) = run(&flags, &o);
    assert!(ok && err.contains("done 0, skipped 1"), "{err}");
    // Other settings against the old record: refused, each difference in words.
    let mut other = flags.to_vec();
    other[5] = "701,690,96,32";
    other[7] = "plain";
    let (ok, err) = run(&other, &o);
    assert!(!ok, "{err}");
    assert!(
        err.contains("--intrinsics: 700,690,96,32 -> 701,690,96,32")
            && err.contains("--post-process: edge -> plain")
            && !err.contains("--depth-range")
            && !err.contains("Some(")
            && !err.contains("Intrinsics {"),
        "{err}"
    );
    assert_eq!(std::fs::read(&depth).unwrap(), before, "nothing rewritten");
    // Without the flags: "none" in words.
    let (ok, err) = run(&flags[..4], &o);
    assert!(
        !ok && err.contains("--intrinsics: 700,690,96,32 -> none"),
        "{err}"
    );
}
