//! KITTI calibration files (`calib_cam_to_cam.txt`, `calib_velo_to_cam.txt`): one
//! `key: values` pair per line, as read by monodepth2's `read_calib_file`. Values made only of
//! numeric characters become number lists; anything else (`calib_time: 09-Jan-2012 13:57:47`)
//! is kept as text.

use crate::{Error, Result};

/// One value of a calibration file.
#[derive(Debug, Clone, PartialEq)]
pub enum CalibValue {
    /// A whitespace-separated list of numbers.
    Numbers(Vec<f64>),
    /// Anything that is not a number list, kept verbatim (trimmed).
    Text(String),
}

/// A parsed calibration file: its entries in file order and the name it was read from.
#[derive(Debug, Clone, PartialEq)]
pub struct Calib {
    /// The file name (or description) used in error messages.
    pub what: String,
    /// `(key, value)` pairs in file order; each key once (a repeated key is refused).
    pub entries: Vec<(String, CalibValue)>,
}

/// monodepth2's `float_chars`: a value is tried as numbers only if it uses these characters.
fn looks_numeric(v: &str) -> bool {
    v.chars()
        .all(|c| c.is_ascii_digit() || matches!(c, '.' | 'e' | 'E' | '+' | '-' | ' ' | '\t'))
}

fn parse_value(v: &str) -> CalibValue {
    if !v.is_empty() && looks_numeric(v) {
        let nums: std::result::Result<Vec<f64>, _> =
            v.split_whitespace().map(str::parse::<f64>).collect();
        if let Ok(nums) = nums {
            return CalibValue::Numbers(nums);
        }
    }
    CalibValue::Text(v.to_string())
}

impl Calib {
    /// Parses calibration text. Blank lines are skipped; a non-blank line without `:`, and a
    /// key given twice (which value was meant is unknowable), are errors naming `what`, the
    /// key and the line numbers.
    pub fn parse(text: &str, what: &str) -> Result<Calib> {
        let mut entries: Vec<(String, CalibValue)> = Vec::new();
        let mut lines: std::collections::HashMap<String, usize> = Default::default();
        for (i, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() {
                continue;
            }
            let (key, value) = line.split_once(':').ok_or_else(|| Error::Parse {
                what: what.to_string(),
                msg: format!("line {}: expected `key: values`", i + 1),
            })?;
            let key = key.trim().to_string();
            if let Some(first) = lines.insert(key.clone(), i + 1) {
                return Err(Error::Parse {
                    what: what.to_string(),
                    msg: format!(
                        "line {}: key `{key}` is given twice (first on line {first})",
                        i + 1
                    ),
                });
            }
            entries.push((key, parse_value(value.trim())));
        }
        Ok(Calib {
            what: what.to_string(),
            entries,
        })
    }

    /// Parses calibration bytes, which must be UTF-8.
    pub fn parse_bytes(bytes: &[u8], what: &str) -> Result<Calib> {
        let text = std::str::from_utf8(bytes).map_err(|e| Error::Parse {
            what: what.to_string(),
            msg: format!("not UTF-8 text ({e})"),
        })?;
        Calib::parse(text, what)
    }

    /// The value stored under `key`.
    pub fn get(&self, key: &str) -> Option<&CalibValue> {
        self.entries
            .iter()
            .rev()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v)
    }

    /// The numbers stored under `key`, which must hold exactly `len` finite numbers. A missing
    /// key is [`Error::MissingKey`]; text, a wrong count or a non-finite number (`1e999`) is
    /// [`Error::Parse`]; both name the file.
    pub fn numbers(&self, key: &str, len: usize) -> Result<&[f64]> {
        match self.get(key) {
            None => Err(Error::MissingKey {
                what: self.what.clone(),
                key: key.to_string(),
            }),
            Some(CalibValue::Text(t)) => Err(Error::Parse {
                what: self.what.clone(),
                msg: format!("`{key}` is not a list of numbers: `{t}`"),
            }),
            Some(CalibValue::Numbers(v)) if v.len() != len => Err(Error::Parse {
                what: self.what.clone(),
                msg: format!("`{key}` has {} numbers, expected {len}", v.len()),
            }),
            Some(CalibValue::Numbers(v)) if v.iter().any(|x| !x.is_finite()) => Err(Error::Parse {
                what: self.what.clone(),
                msg: format!("`{key}` holds a number that is not finite"),
            }),
            Some(CalibValue::Numbers(v)) => Ok(v),
        }
    }
}
