//! Metric documents (the `planedepth eval --json` output) and the regression gate of
//! `eval --baseline-metrics B.json --max-regress abs_rel=0.002,…` (docs/ci.md); the
//! markdown blocks of `--summary-md` are in [`markdown`].

mod markdown;
pub mod strict;

pub use markdown::{eval_markdown, fmt_delta, fmt_value};

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{bail, Context, Result};

use crate::exit;

/// Which way a metric improves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Better {
    /// Errors: lower is better.
    Lower,
    /// Accuracies and overlaps: higher is better.
    Higher,
}

/// Every metric key of `eval --json`, in output order, with its direction.
pub const METRICS: [(&str, Better); 12] = [
    ("abs_rel", Better::Lower),
    ("sq_rel", Better::Lower),
    ("rmse", Better::Lower),
    ("rmse_log", Better::Lower),
    ("a1", Better::Higher),
    ("a2", Better::Higher),
    ("a3", Better::Higher),
    ("ground_iou", Better::Higher),
    ("ground_precision", Better::Higher),
    ("ground_recall", Better::Higher),
    ("ground_roughness", Better::Lower),
    ("ground_iou_pooled", Better::Higher),
];

/// The count keys of `eval --json` (they identify the evaluation set).
pub const COUNTS: [&str; 2] = ["n_images", "n_pixels"];

/// Largest `abs_rel` a loaded document may hold: a mean relative error of 10 means the
/// predictions are on average ten times off, which no run worth gating against or comparing
/// with produces; a larger value is taken for a corrupt or hand-edited file.
pub const MAX_ABS_REL: f64 = 10.0;

/// The values metric `name` can take: `[lo, hi]`. Accuracies, overlaps, precision and recall
/// are fractions; the errors are non-negative (`abs_rel` at most [`MAX_ABS_REL`]).
pub fn range(name: &str) -> (f64, f64) {
    match name {
        "a1" | "a2" | "a3" | "ground_iou" | "ground_precision" | "ground_recall"
        | "ground_iou_pooled" => (0.0, 1.0),
        "abs_rel" => (0.0, MAX_ABS_REL),
        _ => (0.0, f64::MAX),
    }
}

/// The direction of metric `name`, if it is one.
pub fn better(name: &str) -> Option<Better> {
    METRICS.iter().find(|(m, _)| *m == name).map(|(_, b)| *b)
}

fn known_keys() -> String {
    METRICS
        .iter()
        .map(|(m, _)| *m)
        .chain(COUNTS)
        .collect::<Vec<_>>()
        .join(", ")
}

/// One `eval --json` document.
#[derive(Debug, Clone, PartialEq)]
pub struct Doc {
    /// What names it in reports (a file name).
    pub label: String,
    /// The metrics it holds, in [`METRICS`] order; `None` for a JSON `null`.
    pub values: Vec<(&'static str, Option<f64>)>,
    /// Number of images evaluated.
    pub n_images: u64,
    /// Number of depth pixels evaluated (absent in hand-written baselines).
    pub n_pixels: Option<u64>,
}

impl Doc {
    /// From a parsed JSON object; `what` names it in errors. Every key must be a metric or a
    /// count, `n_images` is required, values are numbers (metrics may be `null`).
    pub fn from_json(v: &serde_json::Value, what: &str) -> Result<Doc> {
        let obj = v.as_object().with_context(|| {
            format!("{what}: expected a JSON object (the output of planedepth eval --json)")
        })?;
        if let Some(k) = obj
            .keys()
            .find(|k| better(k).is_none() && !COUNTS.contains(&k.as_str()))
        {
            bail!(
                "{what}: unknown key `{k}` (not a planedepth eval --json document? known keys: {})",
                known_keys()
            );
        }
        let count = |k: &str| -> Result<Option<u64>> {
            match obj.get(k) {
                None => Ok(None),
                Some(v) => v.as_u64().map(Some).with_context(|| {
                    format!("{what}: `{k}` must be a non-negative integer, got {v}")
                }),
            }
        };
        let n_images = count("n_images")?.with_context(|| {
            format!("{what}: no `n_images` (not a planedepth eval --json document?)")
        })?;
        let n_pixels = count("n_pixels")?;
        let mut values = Vec::new();
        for (m, _) in METRICS {
            match obj.get(m) {
                None => {}
                Some(serde_json::Value::Null) => values.push((m, None)),
                Some(v) => {
                    let x = v
                        .as_f64()
                        .with_context(|| format!("{what}: `{m}` must be a number, got {v}"))?;
                    values.push((m, Some(x)));
                }
            }
        }
        if values.is_empty() {
            bail!("{what}: holds no metric (known keys: {})", known_keys());
        }
        Ok(Doc {
            label: what.to_string(),
            values,
            n_images,
            n_pixels,
        })
    }

    /// Reads and checks `path`; errors name `flag` and the file. Beyond [`Doc::from_json`]'s
    /// checks, a key given twice, a value outside its metric's [`range`], `a1 > a2 > a3`
    /// out of order, and `n_images = 0` are refused: such a file was not written by eval.
    pub fn load(path: &Path, flag: &str) -> Result<Doc> {
        let what = format!("{flag} {}", path.display());
        let text = planedepth_io::regular::read_text(path)
            .with_context(|| format!("cannot read {what}"))?;
        let v: serde_json::Value =
            strict::parse(&text).with_context(|| format!("{what}: not valid JSON"))?;
        let mut doc = Doc::from_json(&v, &what)?;
        doc.check_plausible(&what)?;
        doc.label = path.display().to_string();
        Ok(doc)
    }

    /// Refuses values no eval run produces (see [`Doc::load`]).
    fn check_plausible(&self, what: &str) -> Result<()> {
        if self.n_images == 0 {
            bail!("{what}: `n_images` is 0 (a document over no image cannot be compared)");
        }
        for (m, v) in &self.values {
            let Some(x) = *v else { continue };
            let (lo, hi) = range(m);
            if !(x.is_finite() && (lo..=hi).contains(&x)) {
                let want = if hi == f64::MAX {
                    format!("a finite number ≥ {lo}")
                } else {
                    format!("in [{lo}, {hi}]")
                };
                bail!("{what}: `{m}` = {x} is impossible (it must be {want})");
            }
        }
        let acc: Vec<(&str, f64)> = ["a1", "a2", "a3"]
            .iter()
            .filter_map(|m| Some((*m, self.get(m)??)))
            .collect();
        for w in acc.windows(2) {
            if w[0].1 > w[1].1 + 1e-12 {
                bail!(
                    "{what}: `{}` = {} is above `{}` = {}, which is impossible (the thresholds \
                     1.25 < 1.25² < 1.25³ nest: a1 ≤ a2 ≤ a3)",
                    w[0].0,
                    w[0].1,
                    w[1].0,
                    w[1].1
                );
            }
        }
        Ok(())
    }

    /// The value of metric `m`: `None` if absent, `Some(None)` if `null`.
    pub fn get(&self, m: &str) -> Option<Option<f64>> {
        self.values.iter().find(|(k, _)| *k == m).map(|(_, v)| *v)
    }
}

/// Parses `--max-regress METRIC=ALLOWANCE,…` (absolute allowances in the metric's units).
/// Errors are usage errors (exit 2) naming the flag.
pub fn parse_allowances(s: &str) -> Result<Vec<(&'static str, f64)>> {
    let mut out: Vec<(&'static str, f64)> = Vec::new();
    for item in s.split(',').map(str::trim).filter(|t| !t.is_empty()) {
        let Some((k, v)) = item.split_once('=') else {
            return exit::usage(format!(
                "--max-regress {item:?}: expected METRIC=ALLOWANCE, e.g. abs_rel=0.002"
            ));
        };
        let k = k.trim();
        let Some(&(name, _)) = METRICS.iter().find(|(m, _)| *m == k) else {
            let names: Vec<&str> = METRICS.iter().map(|(m, _)| *m).collect();
            return exit::usage(format!(
                "--max-regress: unknown metric `{k}` (known: {})",
                names.join(", ")
            ));
        };
        let x: f64 = match v.trim().parse() {
            Ok(x) if f64::is_finite(x) && x >= 0.0 => x,
            _ => {
                return exit::usage(format!(
                    "--max-regress {item:?}: the allowance must be a non-negative number"
                ))
            }
        };
        if out.iter().any(|(m, _)| *m == name) {
            return exit::usage(format!("--max-regress: `{name}` is given twice"));
        }
        out.push((name, x));
    }
    if out.is_empty() {
        return exit::usage("--max-regress is empty (expected METRIC=ALLOWANCE,...)");
    }
    Ok(out)
}

/// Checks that the baseline holds a finite number for metric `m` (named by `--max-regress`).
pub fn check_baseline_holds(base: &Doc, m: &str) -> Result<()> {
    match base.get(m) {
        None => bail!(
            "--max-regress names `{m}`, which the baseline {} does not hold",
            base.label
        ),
        Some(v) if !v.is_some_and(f64::is_finite) => bail!(
            "--max-regress names `{m}`, but the baseline {} holds `null` for it: it cannot be gated",
            base.label
        ),
        Some(_) => Ok(()),
    }
}

/// Checks that `base` was computed on the same evaluation set as a run of `n_images`
/// images (and `n_pixels` depth pixels, when both know it).
pub fn check_same_set(base: &Doc, n_images: u64, n_pixels: Option<u64>) -> Result<()> {
    if base.n_images != n_images {
        bail!(
            "--baseline-metrics {}: baseline from another evaluation set: n_images {} but this run evaluates {n_images}",
            base.label,
            base.n_images
        );
    }
    if let (Some(b), Some(n)) = (base.n_pixels, n_pixels) {
        if b != n {
            bail!(
                "--baseline-metrics {}: baseline from another evaluation set or ground truth: n_pixels {b} but this run evaluates {n}",
                base.label
            );
        }
    }
    Ok(())
}

/// One metric of the gate.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// The metric.
    pub metric: &'static str,
    /// Its direction.
    pub better: Better,
    /// The baseline's value (`None`: `null` there).
    pub baseline: Option<f64>,
    /// This run's value (`None`: `null` or not finite).
    pub value: Option<f64>,
    /// The allowance; `None` when the metric is only reported, not gated.
    pub allowance: Option<f64>,
    /// Gated and worse than the baseline by more than the allowance.
    pub regressed: bool,
}

impl Row {
    /// `value − baseline`, when both are known.
    pub fn delta(&self) -> Option<f64> {
        Some(self.value? - self.baseline?)
    }

    /// How much worse than the baseline (positive = worse), when both are known.
    pub fn worse_by(&self) -> Option<f64> {
        let d = self.delta()?;
        Some(match self.better {
            Better::Lower => d,
            Better::Higher => -d,
        })
    }
}

/// The outcome of the gate: every metric both documents hold.
#[derive(Debug, Clone, PartialEq)]
pub struct Gate {
    /// The baseline's file.
    pub baseline: String,
    /// One row per metric, in [`METRICS`] order.
    pub rows: Vec<Row>,
}

/// Slack for decimal round trips of the recorded values (a change of exactly the allowance
/// passes).
const EPS: f64 = 1e-12;

impl Gate {
    /// Compares `cur` with `base`. With `allow` only the named metrics are gated (each must
    /// be in both documents); without it every metric both hold is gated with allowance 0.
    /// Every metric `allow` names must be a finite number in both; a gate that would gate
    /// no metric at all (the documents share none, or the baseline's are all `null`) is an
    /// error, never a pass.
    pub fn new(base: &Doc, cur: &Doc, allow: Option<&[(&'static str, f64)]>) -> Result<Gate> {
        if let Some(allow) = allow {
            for (m, _) in allow {
                match cur.get(m) {
                    None => {
                        let hint = if m.starts_with("ground_") {
                            " (ground metrics need --gt-ground)"
                        } else {
                            ""
                        };
                        bail!("--max-regress names `{m}`, which this run does not measure{hint}");
                    }
                    Some(v) if !v.is_some_and(f64::is_finite) => bail!(
                        "--max-regress names `{m}`, which this run could not measure (null): \
                         it cannot be gated"
                    ),
                    Some(_) => {}
                }
                check_baseline_holds(base, m)?;
            }
        }
        let mut rows = Vec::new();
        for (m, b) in METRICS {
            let (Some(bv), Some(cv)) = (base.get(m), cur.get(m)) else {
                continue;
            };
            let allowance = match allow {
                Some(a) => a.iter().find(|(k, _)| *k == m).map(|(_, x)| *x),
                None => bv.map(|_| 0.0),
            };
            let mut row = Row {
                metric: m,
                better: b,
                baseline: bv,
                value: cv.filter(|v| v.is_finite()),
                allowance,
                regressed: false,
            };
            row.regressed = match (row.allowance, row.baseline) {
                (Some(a), Some(_)) => row.worse_by().is_none_or(|w| w > a + EPS),
                _ => false,
            };
            rows.push(row);
        }
        let gate = Gate {
            baseline: base.label.clone(),
            rows,
        };
        if gate.gated() == 0 {
            let shared: Vec<&str> = gate.rows.iter().map(|r| r.metric).collect();
            let why = if shared.is_empty() {
                "the baseline and this run share no metric".to_string()
            } else {
                format!(
                    "the baseline holds no number for the metrics both have ({})",
                    shared.join(", ")
                )
            };
            bail!(
                "--baseline-metrics {}: nothing to gate: {why} (a gate over no metric would pass \
                 on nothing)",
                base.label
            );
        }
        Ok(gate)
    }

    /// The metrics that regressed.
    pub fn regressed(&self) -> Vec<String> {
        self.rows
            .iter()
            .filter(|r| r.regressed)
            .map(|r| r.metric.to_string())
            .collect()
    }

    /// Number of gated metrics.
    pub fn gated(&self) -> usize {
        self.rows
            .iter()
            .filter(|r| r.allowance.is_some() && r.baseline.is_some())
            .count()
    }

    /// The verdict as an error to return (exit 3) when a metric regressed.
    pub fn verdict(&self) -> Result<()> {
        let regressed = self.regressed();
        if regressed.is_empty() {
            Ok(())
        } else {
            Err(exit::Regressed {
                regressed,
                gated: self.gated(),
            }
            .into())
        }
    }

    /// The plain-text report: each metric, its baseline, its value, the change and the
    /// allowance, then the verdict.
    pub fn text(&self) -> String {
        let mut s = format!("regression gate against {}:\n", self.baseline);
        let _ = writeln!(
            s,
            "  {:<18}{:>12}{:>12}{:>12}{:>12}  result",
            "metric", "baseline", "value", "delta", "allowance"
        );
        for r in &self.rows {
            let num = |v: Option<f64>| v.map_or("n/a".to_string(), |x| format!("{x:.6}"));
            let delta = r.delta().map_or("n/a".to_string(), |d| format!("{d:+.6}"));
            let (allow, result) = match (r.allowance, r.baseline) {
                (Some(a), Some(_)) => (
                    format!("{a:.6}"),
                    if r.regressed { "REGRESSED" } else { "ok" },
                ),
                _ => ("-".to_string(), "not gated"),
            };
            let _ = writeln!(
                s,
                "  {:<18}{:>12}{:>12}{:>12}{:>12}  {result}",
                r.metric,
                num(r.baseline),
                num(r.value),
                delta,
                allow
            );
        }
        let regressed = self.regressed();
        if regressed.is_empty() {
            let _ = writeln!(
                s,
                "gate: PASS ({} gated metrics within their allowance)",
                self.gated()
            );
        } else {
            let _ = writeln!(
                s,
                "gate: FAIL ({} of {} gated metrics regressed: {})",
                regressed.len(),
                self.gated(),
                regressed.join(", ")
            );
        }
        s
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests;
