//! The markdown blocks of `--summary-md`, shared by `eval` and `compare` (docs/ci.md), and
//! the value and delta formats of their tables.

use std::fmt::Write as _;

use super::{Better, Doc, Gate};

/// A metric value for tables (4 decimals; `n/a` when unknown).
pub fn fmt_value(v: Option<f64>) -> String {
    v.map_or("n/a".to_string(), |x| format!("{x:.4}"))
}

/// A change with its arrow and whether it is better or worse for metric direction `b`:
/// `▲ +0.0012 (worse)`, `▼ -0.0030 (better)`, `= 0.0000`.
pub fn fmt_delta(d: Option<f64>, b: Better) -> String {
    let Some(d) = d else {
        return "n/a".to_string();
    };
    if d == 0.0 {
        return "= 0.0000".to_string();
    }
    let arrow = if d > 0.0 { "▲" } else { "▼" };
    let worse = match b {
        Better::Lower => d > 0.0,
        Better::Higher => d < 0.0,
    };
    let verdict = if worse { "worse" } else { "better" };
    if d.abs() < 5e-5 {
        // Too small for 4 decimals: still shown, not hidden as 0.
        format!("{arrow} {d:+.1e} ({verdict})")
    } else {
        format!("{arrow} {d:+.4} ({verdict})")
    }
}

/// The markdown block of `eval --summary-md`: a heading with the verdict, `source` (one
/// line saying what was evaluated), the metric row and, with a gate, the baseline row, the
/// deltas with arrows and the per-metric pass/fail table.
pub fn eval_markdown(source: &str, cur: &Doc, gate: Option<&Gate>) -> String {
    let mut s = String::new();
    let verdict = match gate {
        None => "evaluated".to_string(),
        Some(g) if g.regressed().is_empty() => "PASS ✅".to_string(),
        Some(g) => format!(
            "FAIL ❌ ({} of {} gated metrics regressed)",
            g.regressed().len(),
            g.gated()
        ),
    };
    let _ = writeln!(s, "### planedepth eval: {verdict}\n");
    let pixels = cur
        .n_pixels
        .map_or(String::new(), |p| format!(", {p} pixels"));
    let _ = writeln!(s, "{source} ({} images{pixels})\n", cur.n_images);
    let names: Vec<&str> = cur.values.iter().map(|(m, _)| *m).collect();
    let _ = writeln!(s, "| | {} |", names.join(" | "));
    let _ = writeln!(s, "|---|{}", "---:|".repeat(names.len()));
    let row = |f: &dyn Fn(&str) -> String| names.iter().map(|m| f(m)).collect::<Vec<_>>();
    let _ = writeln!(
        s,
        "| this run | {} |",
        row(&|m| fmt_value(cur.get(m).flatten())).join(" | ")
    );
    let Some(g) = gate else {
        return s;
    };
    let find = |m: &str| g.rows.iter().find(|r| r.metric == m);
    let _ = writeln!(
        s,
        "| baseline | {} |",
        row(&|m| find(m).map_or("n/a".into(), |r| fmt_value(r.baseline))).join(" | ")
    );
    let _ = writeln!(
        s,
        "| Δ | {} |",
        row(&|m| find(m).map_or("n/a".into(), |r| fmt_delta(r.delta(), r.better))).join(" | ")
    );
    let _ = writeln!(s, "\nGate against `{}`:\n", g.baseline);
    let _ = writeln!(s, "| metric | baseline | value | Δ | allowance | result |");
    let _ = writeln!(s, "|---|---:|---:|---:|---:|---|");
    for r in &g.rows {
        let (allow, result) = match (r.allowance, r.baseline) {
            (Some(a), Some(_)) => (
                format!("{a}"),
                if r.regressed {
                    "❌ regressed"
                } else {
                    "✅ within"
                },
            ),
            _ => ("–".to_string(), "not gated"),
        };
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {allow} | {result} |",
            r.metric,
            fmt_value(r.baseline),
            fmt_value(r.value),
            fmt_delta(r.delta(), r.better)
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deltas_have_arrows() {
        assert_eq!(fmt_delta(Some(0.0012), Better::Lower), "▲ +0.0012 (worse)");
        assert_eq!(
            fmt_delta(Some(0.0012), Better::Higher),
            "▲ +0.0012 (better)"
        );
        assert_eq!(fmt_delta(Some(-0.5), Better::Higher), "▼ -0.5000 (worse)");
        assert_eq!(fmt_delta(Some(0.0), Better::Higher), "= 0.0000");
        assert_eq!(fmt_delta(Some(-2e-7), Better::Lower), "▼ -2.0e-7 (better)");
    }
}
