//! `planedepth compare A.json B.json [C.json …] [--per-image A.csv B.csv …]`: every metric
//! of `eval --json` runs side by side (plain text or `--markdown`), and with the runs'
//! `--per-image` CSVs a paired bootstrap interval of the change of Abs Rel and A1 per image
//! of each run against the first, so a reviewer sees whether a change is outside the noise
//! of the test set ([`planedepth_core::bootstrap`]).

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use planedepth_core::bootstrap::{self, PairedInterval};

use crate::cli::compare::CompareArgs;
use crate::exit;
use crate::gate::{self, Better, Doc, METRICS};

/// The per-image metrics whose paired change is bootstrapped.
pub const PAIRED: [&str; 2] = ["abs_rel", "a1"];

/// One run's per-image values of [`PAIRED`], by image name (file order).
#[derive(Debug, Clone, PartialEq)]
pub struct PerImage {
    /// Image names.
    pub names: Vec<String>,
    /// `values[k][i]`: metric `PAIRED[k]` of image `i`.
    pub values: [Vec<f64>; 2],
}

/// Fewer paired images than this get a caution beside their bootstrap interval: the
/// percentile interval of a mean over a handful of images undercovers.
pub const MIN_RELIABLE_IMAGES: usize = 30;

/// Parses an `eval --per-image` CSV (`what` names it in errors). An image name given twice
/// is an error (it would hide that two runs' image sets differ).
pub fn parse_per_image(text: &str, what: &str) -> Result<PerImage> {
    parse_per_image_with(text, what, &mut |_, _| {})
}

/// [`parse_per_image`], calling `at(line, lines)` every few thousand lines (progress).
pub fn parse_per_image_with(
    text: &str,
    what: &str,
    at: &mut dyn FnMut(usize, usize),
) -> Result<PerImage> {
    let total = text.lines().count();
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let (_, header) = lines
        .next()
        .with_context(|| format!("{what}: empty (expected an eval --per-image CSV)"))?;
    let cols: Vec<&str> = header.split(',').map(str::trim).collect();
    let col = |name: &str| {
        cols.iter()
            .position(|c| *c == name)
            .with_context(|| format!("{what}: no `{name}` column (not an eval --per-image CSV?)"))
    };
    let name_col = col("name")?;
    let idx = [col(PAIRED[0])?, col(PAIRED[1])?];
    let mut out = PerImage {
        names: Vec::new(),
        values: [Vec::new(), Vec::new()],
    };
    let mut seen: std::collections::HashMap<String, usize> = std::collections::HashMap::new();
    for (n, line) in lines {
        if n % 4096 == 0 {
            at(n, total);
        }
        let cells: Vec<&str> = line.split(',').collect();
        if cells.len() != cols.len() {
            bail!(
                "{what}: line {}: {} cells, the header has {}",
                n + 1,
                cells.len(),
                cols.len()
            );
        }
        let name = cells[name_col].trim().to_string();
        if let Some(first) = seen.insert(name.clone(), n + 1) {
            bail!(
                "{what}: line {}: image `{name}` appears twice (first on line {first}); \
                 per-image rows must name distinct images",
                n + 1
            );
        }
        out.names.push(name);
        for (k, &c) in idx.iter().enumerate() {
            let v: f64 = cells[c].trim().parse().map_err(|_| {
                anyhow::anyhow!(
                    "{what}: line {}: `{}` is not a number ({})",
                    n + 1,
                    cells[c],
                    PAIRED[k]
                )
            })?;
            out.values[k].push(v);
        }
    }
    if out.names.is_empty() {
        bail!("{what}: no image rows");
    }
    Ok(out)
}

/// Reorders `b` to `a`'s image order; the two must hold the same images.
fn paired(a: &PerImage, b: &PerImage, wa: &str, wb: &str) -> Result<[Vec<f64>; 2]> {
    let pos: std::collections::HashMap<&str, usize> = b
        .names
        .iter()
        .enumerate()
        .map(|(i, n)| (n.as_str(), i))
        .collect();
    if pos.len() != b.names.len() {
        bail!("{wb}: an image name appears twice");
    }
    if a.names.len() != b.names.len() {
        bail!(
            "{wa} and {wb} are not paired: {} and {} images",
            a.names.len(),
            b.names.len()
        );
    }
    let mut out = [Vec::new(), Vec::new()];
    for n in &a.names {
        let &j = pos
            .get(n.as_str())
            .with_context(|| format!("{wa} and {wb} are not paired: `{n}` is only in {wa}"))?;
        for (o, v) in out.iter_mut().zip(&b.values) {
            o.push(v[j]);
        }
    }
    Ok(out)
}

/// One bootstrap result: run index (≥ 1), metric, interval.
pub type Interval = (usize, &'static str, PairedInterval);

/// Column labels: the file stems, numbered (`stem#k`, from 1) when two stems are equal.
fn labels(runs: &[PathBuf]) -> Vec<String> {
    let stems: Vec<String> = runs
        .iter()
        .map(|p| {
            p.file_stem().map_or(p.display().to_string(), |s| {
                s.to_string_lossy().into_owned()
            })
        })
        .collect();
    let unique = stems
        .iter()
        .collect::<std::collections::BTreeSet<_>>()
        .len()
        == stems.len();
    if unique {
        stems
    } else {
        stems
            .iter()
            .enumerate()
            .map(|(k, s)| format!("{s}#{}", k + 1))
            .collect()
    }
}

fn verdict(iv: &PairedInterval, b: Better) -> &'static str {
    if iv.contains_zero() {
        "within noise"
    } else if (iv.mean_diff > 0.0) == (b == Better::Lower) {
        "worse, outside noise"
    } else {
        "better, outside noise"
    }
}

/// The comparison as text (`markdown = false`) or markdown: the metric table, then (with
/// per-image files) the paired-bootstrap intervals.
pub fn render(
    labels: &[String],
    docs: &[Doc],
    intervals: &[Interval],
    resamples: usize,
    seed: u64,
    markdown: bool,
) -> String {
    let (head, rows) = metric_table(labels, docs);
    let mut s = String::new();
    if markdown {
        let _ = writeln!(s, "### planedepth compare\n");
        let _ = writeln!(s, "| {} |", head.join(" | "));
        let _ = writeln!(s, "|---|{}", "---:|".repeat(head.len() - 1));
        for r in &rows {
            let _ = writeln!(s, "| {} |", r.join(" | "));
        }
    } else {
        s.push_str(&aligned(&head, &rows));
    }
    if !intervals.is_empty() {
        s.push_str(&interval_table(
            labels, intervals, resamples, seed, markdown,
        ));
    }
    s
}

/// The header and rows of the metric table: each metric every run, the change of each run
/// against the first, and the image counts.
fn metric_table(labels: &[String], docs: &[Doc]) -> (Vec<String>, Vec<Vec<String>>) {
    let mut head: Vec<String> = vec!["metric".into()];
    head.extend(labels.iter().cloned());
    head.extend(labels[1..].iter().map(|l| format!("Δ {l}")));
    let mut rows: Vec<Vec<String>> = Vec::new();
    let shown = METRICS
        .iter()
        .filter(|(m, _)| docs.iter().any(|d| d.get(m).is_some()));
    for (m, b) in shown {
        let mut r = vec![m.to_string()];
        r.extend(docs.iter().map(|d| gate::fmt_value(d.get(m).flatten())));
        let first = docs[0].get(m).flatten();
        for d in &docs[1..] {
            let delta = d.get(m).flatten().zip(first).map(|(x, y)| x - y);
            r.push(gate::fmt_delta(delta, *b));
        }
        rows.push(r);
    }
    let mut counts = vec!["n_images".to_string()];
    counts.extend(docs.iter().map(|d| d.n_images.to_string()));
    counts.extend(docs[1..].iter().map(|_| String::new()));
    rows.push(counts);
    (head, rows)
}

/// Plain-text columns: the first left-aligned, the others right-aligned, two spaces apart.
fn aligned(head: &[String], rows: &[Vec<String>]) -> String {
    let width = |c: usize| {
        rows.iter()
            .map(|r| r[c].chars().count())
            .chain([head[c].chars().count()])
            .max()
            .unwrap_or(0)
    };
    let widths: Vec<usize> = (0..head.len()).map(width).collect();
    let line = |r: &[String]| {
        r.iter()
            .enumerate()
            .map(|(c, v)| {
                let pad = " ".repeat(widths[c].saturating_sub(v.chars().count()));
                if c == 0 {
                    format!("{v}{pad}")
                } else {
                    format!("{pad}{v}")
                }
            })
            .collect::<Vec<_>>()
            .join("  ")
    };
    let mut s = String::new();
    let _ = writeln!(s, "{}", line(head));
    for r in rows {
        let _ = writeln!(s, "{}", line(r).trim_end());
    }
    s
}

/// The paired-bootstrap section: per run and metric the mean change, its interval and the
/// verdict.
fn interval_table(
    labels: &[String],
    intervals: &[Interval],
    resamples: usize,
    seed: u64,
    markdown: bool,
) -> String {
    let (n, level) = (intervals[0].2.n, intervals[0].2.level);
    let pct = format!("{}", level * 100.0);
    let mut s = String::new();
    let _ = writeln!(
        s,
        "\nPaired bootstrap of the per-image change against {} ({n} images, {resamples} resamples, seed {seed}, {pct} % interval):\n",
        labels[0]
    );
    let head = [
        "run",
        "metric",
        "mean Δ",
        &format!("{pct} % interval"),
        "verdict",
    ];
    let rows: Vec<[String; 5]> = intervals
        .iter()
        .map(|(k, m, iv)| {
            let b = gate::better(m).unwrap_or(Better::Lower);
            [
                labels[*k].clone(),
                m.to_string(),
                format!("{:+.5}", iv.mean_diff),
                format!("[{:+.5}, {:+.5}]", iv.lo, iv.hi),
                verdict(iv, b).to_string(),
            ]
        })
        .collect();
    if markdown {
        let _ = writeln!(s, "| {} |", head.join(" | "));
        let _ = writeln!(s, "|---|---|---:|---:|---|");
        for r in &rows {
            let _ = writeln!(s, "| {} |", r.join(" | "));
        }
    } else {
        for r in std::iter::once(head.map(String::from)).chain(rows) {
            let _ = writeln!(
                s,
                "  {:<14}{:<10}{:>10}  {:<24}  {}",
                r[0], r[1], r[2], r[3], r[4]
            );
        }
    }
    if n < MIN_RELIABLE_IMAGES {
        let _ = writeln!(s, "\n{}", caution(n));
    }
    s
}

/// The caution printed under an interval over `n` (< [`MIN_RELIABLE_IMAGES`]) images.
pub fn caution(n: usize) -> String {
    format!(
        "caution: only {n} images per run (fewer than {MIN_RELIABLE_IMAGES}): the bootstrap \
         interval of so few images is too narrow to trust; read it as a rough guide"
    )
}

/// Reads and parses the `--per-image` CSV `p`, with progress after 2 s.
fn read_per_image(p: &std::path::Path) -> Result<PerImage> {
    let what = format!("--per-image {}", p.display());
    let text =
        planedepth_io::regular::read_text(p).with_context(|| format!("cannot read {what}"))?;
    let mut slow = crate::progress::Slow::new(&format!("compare: reading {}", p.display()));
    parse_per_image_with(&text, &what, &mut |line, lines| {
        slow.tick(line as u64, lines as u64)
    })
}

/// Checks that the CSV of run `k` holds as many images as its JSON's `n_images`.
fn check_rows(per: &PerImage, doc: &Doc, csv: &std::path::Path) -> Result<()> {
    if per.names.len() as u64 != doc.n_images {
        bail!(
            "--per-image {} holds {} images but {} says n_images {}: not the same run \
             (give each run's own --per-image CSV, in the order of the JSONs)",
            csv.display(),
            per.names.len(),
            doc.label,
            doc.n_images
        );
    }
    Ok(())
}

/// Runs the command.
pub fn run(args: CompareArgs) -> Result<()> {
    if !args.per_image.is_empty() && args.per_image.len() != args.runs.len() {
        return exit::usage(format!(
            "--per-image: {} CSVs for {} runs (give one per JSON, in the same order)",
            args.per_image.len(),
            args.runs.len()
        ));
    }
    let resamples = args.resamples as usize;
    if resamples == 0 {
        return exit::usage("--resamples must be at least 1");
    }
    if !(args.level > 0.0 && args.level < 1.0) {
        return exit::usage(format!("--level must be in (0, 1), got {}", args.level));
    }
    let docs: Vec<Doc> = args
        .runs
        .iter()
        .map(|p| Doc::load(p, "run"))
        .collect::<Result<_>>()?;
    let labels = labels(&args.runs);
    let mut intervals: Vec<Interval> = Vec::new();
    if !args.per_image.is_empty() {
        let per: Vec<PerImage> = args
            .per_image
            .iter()
            .map(|p| read_per_image(p))
            .collect::<Result<_>>()?;
        for ((p, d), csv) in per.iter().zip(&docs).zip(&args.per_image) {
            check_rows(p, d, csv)?;
        }
        let what = |k: usize| args.per_image[k].display().to_string();
        let mut slow = crate::progress::Slow::new("compare: bootstrap");
        let total = ((per.len() - 1) * PAIRED.len() * resamples) as u64;
        let mut base = 0u64;
        for k in 1..per.len() {
            let b = paired(&per[0], &per[k], &what(0), &what(k))?;
            for (j, m) in PAIRED.iter().enumerate() {
                let iv = bootstrap::paired_mean_diff_with(
                    &per[0].values[j],
                    &b[j],
                    resamples,
                    args.level,
                    args.seed,
                    &format!("{} vs {}: {m}", what(k), what(0)),
                    &mut |done| slow.tick(base + done as u64, total),
                )?;
                base += resamples as u64;
                intervals.push((k, m, iv));
            }
        }
        if per[0].names.len() < MIN_RELIABLE_IMAGES {
            crate::warn::once("compare-few-images", || {
                caution(per[0].names.len())
                    .trim_start_matches("caution: ")
                    .to_string()
            });
        }
    }
    let md = render(&labels, &docs, &intervals, resamples, args.seed, true);
    if let Some(p) = &args.summary_md {
        crate::atomic::write_atomic(p, md.as_bytes())
            .with_context(|| format!("cannot write --summary-md {}", p.display()))?;
    }
    if args.markdown {
        crate::stdout::print(&md)
    } else {
        crate::stdout::print(render(
            &labels, &docs, &intervals, resamples, args.seed, false,
        ))
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn per_image_csv_parses_and_pairs_by_name() {
        let a = parse_per_image(
            "name,n_pixels,scale,abs_rel,sq_rel,rmse,rmse_log,a1,a2,a3\nx,1,1,0.1,0,0,0,0.9,1,1\ny,1,1,0.2,0,0,0,0.8,1,1\n",
            "a.csv",
        )
        .unwrap();
        assert_eq!(a.names, ["x", "y"]);
        assert_eq!(a.values, [vec![0.1, 0.2], vec![0.9, 0.8]]);
        let b = PerImage {
            names: vec!["y".into(), "x".into()],
            values: [vec![0.3, 0.4], vec![0.5, 0.6]],
        };
        assert_eq!(
            paired(&a, &b, "a", "b").unwrap(),
            [vec![0.4, 0.3], vec![0.6, 0.5]]
        );
        let c = PerImage {
            names: vec!["y".into(), "z".into()],
            values: [vec![0.3, 0.4], vec![0.5, 0.6]],
        };
        assert!(paired(&a, &c, "a", "c")
            .unwrap_err()
            .to_string()
            .contains("`x` is only in a"));
        for (bad, msg) in [
            ("", "empty"),
            ("name,abs_rel\nx,1\n", "no `a1` column"),
            ("name,abs_rel,a1\nx,1\n", "line 2: 2 cells"),
            ("name,abs_rel,a1\nx,q,1\n", "not a number"),
            ("name,abs_rel,a1\n", "no image rows"),
        ] {
            let e = parse_per_image(bad, "f.csv").unwrap_err().to_string();
            assert!(e.contains(msg), "{bad:?}: {e}");
        }
    }
}
