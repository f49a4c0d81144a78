//! What produced the outputs in an `--out` directory, so that resuming never keeps stale
//! results: `DIR/.planedepth-infer.json` records the model (path and content hash) and every
//! flag that changes what is written. An input is skipped only when the record matches this
//! run; otherwise the run refuses (naming `--overwrite`) instead of mixing settings.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use serde_json::{json, Value};

/// File name of the record inside the output directory.
pub const RECORD: &str = ".planedepth-infer.json";
/// Version of the record's layout.
pub const FORMAT: u64 = 1;

/// FNV-1a (64-bit) of `bytes`, as 16 hex digits: a content hash to tell models apart.
pub fn fnv1a64(bytes: &[u8]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    format!("{h:016x}")
}

/// The settings of a run that change its outputs.
#[derive(Debug, Clone, PartialEq)]
pub struct Provenance {
    /// The record, as written.
    pub value: Value,
}

impl Provenance {
    /// The record for `model` (hashed here) and the output-changing `settings` (name, value
    /// as text, in a fixed order).
    pub fn new(model: &Path, settings: &[(&str, String)]) -> Result<Self> {
        let bytes = std::fs::read(model)
            .with_context(|| format!("cannot read model {}", model.display()))?;
        let mut flags = serde_json::Map::new();
        for (k, v) in settings {
            flags.insert((*k).to_string(), json!(v));
        }
        Ok(Provenance {
            value: json!({
                "format": FORMAT,
                "planedepth": env!("CARGO_PKG_VERSION"),
                "model": model.display().to_string(),
                "model_fnv1a64": fnv1a64(&bytes),
                "settings": flags,
            }),
        })
    }

    /// The differences from an earlier record, as `name: old -> new` (the model compared by
    /// hash, the path only named; settings only one of the records has are not compared).
    pub fn differences(&self, old: &Value) -> Vec<String> {
        let mut diffs = Vec::new();
        let text = |v: &Value, k: &str| match v.get(k) {
            Some(Value::String(s)) => s.clone(),
            Some(other) => other.to_string(),
            None => "(none)".into(),
        };
        if text(old, "model_fnv1a64") != text(&self.value, "model_fnv1a64") {
            diffs.push(format!(
                "model: {} -> {}",
                text(old, "model"),
                text(&self.value, "model")
            ));
        }
        for key in ["format", "planedepth"] {
            if text(old, key) != text(&self.value, key) {
                diffs.push(format!(
                    "{key}: {} -> {}",
                    text(old, key),
                    text(&self.value, key)
                ));
            }
        }
        let empty = Value::Object(Default::default());
        let (old_s, new_s) = (
            old.get("settings").unwrap_or(&empty),
            self.value.get("settings").unwrap_or(&empty),
        );
        // Only the settings both runs recorded: a run without pictures records no picture
        // flags, and does not make the pictures of an earlier run stale.
        let keys: Vec<&String> = new_s
            .as_object()
            .map(|m| {
                m.keys()
                    .filter(|k| old_s.get(k.as_str()).is_some())
                    .collect()
            })
            .unwrap_or_default();
        for k in keys {
            if text(old_s, k) != text(new_s, k) {
                diffs.push(format!("--{k}: {} -> {}", text(old_s, k), text(new_s, k)));
            }
        }
        diffs
    }
}

/// The record's path in `out_dir`.
pub fn record_path(out_dir: &Path) -> PathBuf {
    out_dir.join(RECORD)
}

/// Checks that the outputs already in `out_dir` (`existing` inputs have them all) were made
/// as this run would make them. With `overwrite` nothing is checked. Errors name what
/// differs and `--overwrite`.
pub fn check(out_dir: &Path, now: &Provenance, existing: usize, overwrite: bool) -> Result<()> {
    if overwrite || existing == 0 {
        return Ok(());
    }
    let path = record_path(out_dir);
    let old: Value = match std::fs::read(&path) {
        Ok(bytes) => serde_json::from_slice(&bytes)
            .with_context(|| format!("{} is not a valid record (JSON)", path.display()))?,
        Err(_) => bail!(
            "{existing} input(s) already have outputs in {} but there is no record of what \
             made them ({RECORD}, written since planedepth 0.1): pass --overwrite to redo them, \
             or choose another --out",
            out_dir.display()
        ),
    };
    let diffs = now.differences(&old);
    if !diffs.is_empty() {
        bail!(
            "{existing} input(s) already have outputs in {} made with other settings ({}): \
             pass --overwrite to redo them with these, or choose another --out",
            out_dir.display(),
            diffs.join("; ")
        );
    }
    Ok(())
}

/// Writes the record into `out_dir` (created if needed), atomically.
pub fn write(out_dir: &Path, now: &Provenance) -> Result<()> {
    std::fs::create_dir_all(out_dir)
        .with_context(|| format!("cannot create output directory {}", out_dir.display()))?;
    let path = record_path(out_dir);
    let text = serde_json::to_string_pretty(&now.value)? + "\n";
    crate::atomic::write_atomic(&path, text.as_bytes())
        .with_context(|| format!("cannot write {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hash_and_differences() {
        assert_eq!(fnv1a64(b""), "cbf29ce484222325");
        assert_eq!(fnv1a64(b"a"), "af63dc4c8601ec8c");
        let d = tempfile::tempdir().unwrap();
        let m = d.path().join("m.onnx");
        std::fs::write(&m, b"model one").unwrap();
        let a = Provenance::new(&m, &[("post-process", "none".into())]).unwrap();
        assert!(a.differences(&a.value).is_empty());
        let b = Provenance::new(&m, &[("post-process", "plain".into())]).unwrap();
        assert_eq!(
            b.differences(&a.value),
            vec!["--post-process: none -> plain"]
        );
        std::fs::write(&m, b"model two").unwrap();
        let c = Provenance::new(&m, &[("post-process", "none".into())]).unwrap();
        assert_eq!(c.differences(&a.value).len(), 1);
        assert!(check(d.path(), &a, 1, false)
            .unwrap_err()
            .to_string()
            .contains("--overwrite"));
        write(d.path(), &a).unwrap();
        check(d.path(), &a, 1, false).unwrap();
        assert!(check(d.path(), &b, 1, false)
            .unwrap_err()
            .to_string()
            .contains("--post-process: none -> plain"));
        check(d.path(), &b, 1, true).unwrap();
        check(d.path(), &b, 0, false).unwrap();
    }
}
