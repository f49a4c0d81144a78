//! What produced each output in an `--out` directory, so that resuming never keeps stale
//! results and never replaces a file this tool did not make.
//!
//! `DIR/.planedepth-infer.json` (format 2) holds the settings sets of the runs that wrote
//! into `DIR` (`sets`: the model, its content hash and every flag that changes one output
//! kind, keyed by a hash of the set) and, per output file (`files`, relative to `DIR`), the
//! set that made it, or `null` while a run is writing it (pending: this tool's file, but of
//! unknown settings, so a resume redoes it). An input is skipped only when every one of its
//! outputs is recorded with this run's set for its kind.
//!
//! The record is read with [`planedepth_io::regular`] (a regular file, at most
//! [`MAX_TEXT_BYTES`](planedepth_io::regular::MAX_TEXT_BYTES)), changed only while the
//! output directory is locked (`flock`), so that concurrent shards writing into one `--out`
//! keep each other's entries, and written atomically before the stream (the outputs about
//! to be written, as pending) and after it (what was written, also after a failure).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use serde_json::{json, Value};

use super::outputs::OutputKind;

/// File name of the record inside the output directory.
pub const RECORD: &str = ".planedepth-infer.json";
/// Version of the record's layout.
pub const FORMAT: u64 = 2;

/// FNV-1a (64-bit) of `bytes`, as 16 hex digits: a content hash to tell models apart.
pub fn fnv1a64(bytes: &[u8]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    format!("{h:016x}")
}

/// The settings of a run that change one kind of output.
#[derive(Debug, Clone, PartialEq)]
pub struct Provenance {
    /// The settings set, as recorded.
    pub value: Value,
    /// Its key in the record: a hash of `value`.
    pub id: String,
}

impl Provenance {
    /// The set for `model` (its bytes hashed by the caller, `model_hash`) and the
    /// output-changing `settings` (name, value as text).
    pub fn new(model: &Path, model_hash: &str, settings: &[(&str, String)]) -> Self {
        let mut flags = serde_json::Map::new();
        for (k, v) in settings {
            flags.insert((*k).to_string(), json!(v));
        }
        let value = json!({
            "planedepth": env!("CARGO_PKG_VERSION"),
            "model": model.display().to_string(),
            "model_fnv1a64": model_hash,
            "settings": flags,
        });
        // The id ignores the model's path: the same model moved is the same set.
        let mut keyed = value.clone();
        keyed["model"] = Value::Null;
        let id = fnv1a64(keyed.to_string().as_bytes());
        Provenance { value, id }
    }

    /// The differences from an earlier set, as `name: old -> new` in words (the model
    /// compared by hash, the path only named; settings compared by
    /// [`settings::same_setting`](super::settings::same_setting), so the debug text of an
    /// earlier record is the same as today's words for the same value).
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
        if text(old, "planedepth") != text(&self.value, "planedepth") {
            diffs.push(format!(
                "planedepth: {} -> {}",
                text(old, "planedepth"),
                text(&self.value, "planedepth")
            ));
        }
        let empty = Value::Object(Default::default());
        let (old_s, new_s) = (
            old.get("settings").unwrap_or(&empty),
            self.value.get("settings").unwrap_or(&empty),
        );
        let mut keys: Vec<&String> = Vec::new();
        for m in [old_s.as_object(), new_s.as_object()].into_iter().flatten() {
            keys.extend(m.keys());
        }
        keys.sort();
        keys.dedup();
        let setting = |v: &Value, k: &str| match v.get(k) {
            Some(Value::String(s)) => Some(s.clone()),
            Some(other) => Some(other.to_string()),
            None => None,
        };
        for k in keys {
            let (o, n) = (setting(old_s, k), setting(new_s, k));
            if !super::settings::same_setting(k, o.as_deref(), n.as_deref()) {
                let words = |v: Option<String>| {
                    v.map_or("(not recorded)".to_string(), |v| {
                        super::settings::legacy_words(k, &v)
                    })
                };
                diffs.push(format!("--{k}: {} -> {}", words(o), words(n)));
            }
        }
        diffs
    }
}

/// The record's path in `out_dir`.
pub fn record_path(out_dir: &Path) -> PathBuf {
    out_dir.join(RECORD)
}

/// The record's key of an output path under `out_dir`: the relative path as UTF-8, or its
/// bytes in hex (`hex:...`) when the name is not UTF-8.
pub fn key_of(out_dir: &Path, path: &Path) -> String {
    let rel = path.strip_prefix(out_dir).unwrap_or(path);
    match rel.to_str() {
        Some(s) => s.to_string(),
        None => {
            use std::os::unix::ffi::OsStrExt;
            let hex: String = rel
                .as_os_str()
                .as_bytes()
                .iter()
                .map(|b| format!("{b:02x}"))
                .collect();
            format!("hex:{hex}")
        }
    }
}

/// The record of one output directory.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Record {
    /// Settings sets by id.
    pub sets: BTreeMap<String, Value>,
    /// Output files (relative keys, [`key_of`]) and the set that made them (`None`: being
    /// written).
    pub files: BTreeMap<String, Option<String>>,
}

/// What the record says about one existing output file.
#[derive(Debug, Clone, PartialEq)]
pub enum Made {
    /// Made with this run's set for its kind (or the same settings in an earlier
    /// version's words).
    Same,
    /// Made by this tool with another set (the set, as recorded).
    Other(Value),
    /// Made by this tool, settings unknown (a run was writing it).
    Pending,
    /// Not in the record: a file this tool did not make.
    Foreign,
}

impl Record {
    /// Reads the record of `out_dir`; none there is an empty record. A record that is not a
    /// regular file, too large, not JSON or of another format is an error naming it.
    pub fn load(out_dir: &Path) -> Result<Record> {
        let path = record_path(out_dir);
        match std::fs::symlink_metadata(&path) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Record::default()),
            _ => {}
        }
        let bytes = planedepth_io::regular::read(&path, planedepth_io::regular::MAX_TEXT_BYTES)
            .with_context(|| format!("cannot read the record {}", path.display()))?;
        let bad = |what: &str| {
            anyhow::anyhow!(
                "{} is not a valid record of planedepth infer ({what}): remove it, or choose another --out",
                path.display()
            )
        };
        let v: Value = serde_json::from_slice(&bytes).map_err(|e| bad(&format!("JSON: {e}")))?;
        match v.get("format").and_then(Value::as_u64) {
            Some(FORMAT) => {}
            Some(1) => bail!(
                "{} was written by an older planedepth (record format 1, one record for the \
                 whole folder): it does not say which outputs it covers; pass --overwrite to \
                 redo them, or choose another --out",
                path.display()
            ),
            _ => return Err(bad("unknown format")),
        }
        let mut rec = Record::default();
        if let Some(sets) = v.get("sets").and_then(Value::as_object) {
            for (k, s) in sets {
                rec.sets.insert(k.clone(), s.clone());
            }
        } else {
            return Err(bad("no `sets`"));
        }
        let Some(files) = v.get("files").and_then(Value::as_object) else {
            return Err(bad("no `files`"));
        };
        for (k, id) in files {
            let id = match id {
                Value::Null => None,
                Value::String(s) if rec.sets.contains_key(s) => Some(s.clone()),
                _ => return Err(bad(&format!("file `{k}` names no recorded set"))),
            };
            rec.files.insert(k.clone(), id);
        }
        Ok(rec)
    }

    /// What made the existing output `key`, compared with `now`.
    pub fn made(&self, key: &str, now: &Provenance) -> Made {
        match self.files.get(key) {
            None => Made::Foreign,
            Some(None) => Made::Pending,
            Some(Some(id)) if *id == now.id => Made::Same,
            Some(Some(id)) => {
                let old = self.sets.get(id).cloned().unwrap_or(Value::Null);
                // The same settings in an earlier record's words (see `settings`).
                if old.is_object() && now.differences(&old).is_empty() {
                    Made::Same
                } else {
                    Made::Other(old)
                }
            }
        }
    }

    /// Writes the record into `out_dir` atomically (only the sets still referenced), or
    /// removes it when it covers no file.
    pub fn store(&mut self, out_dir: &Path) -> Result<()> {
        let path = record_path(out_dir);
        let used: std::collections::BTreeSet<&String> = self.files.values().flatten().collect();
        self.sets.retain(|k, _| used.contains(k));
        if self.files.is_empty() {
            return match std::fs::remove_file(&path) {
                Ok(()) => Ok(()),
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
                Err(e) => Err(e).with_context(|| format!("cannot remove {}", path.display())),
            };
        }
        let doc = json!({
            "format": FORMAT,
            "sets": self.sets,
            "files": self.files,
        });
        let text = serde_json::to_string_pretty(&doc)? + "\n";
        crate::atomic::write_atomic(&path, text.as_bytes())
            .with_context(|| format!("cannot write {}", path.display()))
    }
}

/// The output directory, locked (`flock`) for as long as this value lives: the record is
/// read, changed and written only under it.
pub struct Locked {
    _dir: std::fs::File,
}

/// Locks `out_dir` (which must exist), waiting for another run's update to end.
pub fn lock(out_dir: &Path) -> Result<Locked> {
    let dir = std::fs::File::open(out_dir)
        .with_context(|| format!("cannot open output directory {}", out_dir.display()))?;
    crate::flock::lock(&dir)
        .with_context(|| format!("cannot lock output directory {}", out_dir.display()))?;
    Ok(Locked { _dir: dir })
}

/// The kinds' sets of a run, by kind.
pub type Sets = BTreeMap<OutputKind, Provenance>;

/// Refusal of the outputs that exist and would be replaced: `foreign` files this tool did
/// not make, `other` files made with other settings (with the differences).
pub fn refusal(
    out_dir: &Path,
    foreign: &[PathBuf],
    other: &[(PathBuf, Vec<String>)],
) -> Result<()> {
    if let Some(first) = foreign.first() {
        bail!(
            "{} file(s) in {} have the names of this run's outputs but were not made by \
             planedepth infer (no record of what made them in {RECORD}), first {}: pass --overwrite to \
             replace them, or choose another --out",
            foreign.len(),
            out_dir.display(),
            first.display()
        );
    }
    if let Some((first, diffs)) = other.first() {
        bail!(
            "{} output(s) in {} were made with other settings ({}), first {}: pass \
             --overwrite to redo them with these, or choose another --out",
            other.len(),
            out_dir.display(),
            diffs.join("; "),
            first.display()
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hash_and_differences() {
        assert_eq!(fnv1a64(b""), "cbf29ce484222325");
        assert_eq!(fnv1a64(b"a"), "af63dc4c8601ec8c");
        let m = Path::new("m.onnx");
        let a = Provenance::new(m, "1", &[("post-process", "none".into())]);
        assert!(a.differences(&a.value).is_empty());
        let b = Provenance::new(m, "1", &[("post-process", "plain".into())]);
        assert_ne!(a.id, b.id);
        assert_eq!(
            b.differences(&a.value),
            vec!["--post-process: none -> plain"]
        );
        let moved = Provenance::new(
            Path::new("elsewhere/m.onnx"),
            "1",
            &[("post-process", "none".into())],
        );
        assert_eq!(moved.id, a.id);
        let c = Provenance::new(m, "2", &[("post-process", "none".into())]);
        assert_eq!(c.differences(&a.value).len(), 1);
    }

    #[test]
    fn record_round_trip_and_refusals() {
        let d = tempfile::tempdir().unwrap();
        let a = Provenance::new(Path::new("m"), "1", &[]);
        let b = Provenance::new(Path::new("m"), "2", &[]);
        assert_eq!(Record::load(d.path()).unwrap(), Record::default());
        let mut r = Record::default();
        r.sets.insert(a.id.clone(), a.value.clone());
        r.files.insert("x_depth.npy".into(), Some(a.id.clone()));
        r.files.insert("y_depth.npy".into(), None);
        r.store(d.path()).unwrap();
        let back = Record::load(d.path()).unwrap();
        assert_eq!(back, r);
        assert_eq!(back.made("x_depth.npy", &a), Made::Same);
        assert!(matches!(back.made("x_depth.npy", &b), Made::Other(_)));
        assert_eq!(back.made("y_depth.npy", &a), Made::Pending);
        assert_eq!(back.made("z_depth.npy", &a), Made::Foreign);
        let mut empty = Record::default();
        empty.store(d.path()).unwrap();
        assert!(!record_path(d.path()).exists());
        std::fs::create_dir(record_path(d.path())).unwrap();
        let e = format!("{:#}", Record::load(d.path()).unwrap_err());
        assert!(e.contains(RECORD) && e.contains("directory"), "{e}");
        std::fs::remove_dir(record_path(d.path())).unwrap();
        std::fs::write(record_path(d.path()), br#"{"format": 1}"#).unwrap();
        let e = format!("{:#}", Record::load(d.path()).unwrap_err());
        assert!(e.contains("--overwrite"), "{e}");
        let _l = lock(d.path()).unwrap();
    }
}
