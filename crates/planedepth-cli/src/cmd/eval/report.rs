//! The outputs of `planedepth eval`: the table on stdout (with monodepth2's `&`-separated
//! row) and the per-image CSV.

use std::io::Write;
use std::path::Path;

use anyhow::Result;
use planedepth_core::metrics::ground::GroundSummary;
use planedepth_core::metrics::{self, Crop, EvalOptions};

use super::{ground, Scored, Summary};

/// Stages the `--per-image` CSV: one row per image, in name order.
pub(super) fn stage_per_image(
    staged: &mut crate::atomic::Staged,
    p: &Path,
    ok: &[(String, Scored)],
    with_ground: bool,
) -> Result<()> {
    staged.add(p, |w| {
        write!(
            w,
            "name,n_pixels,scale,abs_rel,sq_rel,rmse,rmse_log,a1,a2,a3"
        )?;
        if with_ground {
            write!(w, "{}", ground::CSV_COLUMNS)?;
        }
        writeln!(w)?;
        for (name, (r, g)) in ok {
            let e = &r.errors;
            write!(
                w,
                "{name},{},{},{},{},{},{},{},{},{}",
                r.n_pixels, r.scale, e.abs_rel, e.sq_rel, e.rmse, e.rmse_log, e.a1, e.a2, e.a3
            )?;
            if let Some(g) = g {
                write!(w, "{}", ground::csv_cells(g))?;
            }
            writeln!(w)?;
        }
        Ok(())
    })
}

/// `writeln!` into a `String` (which cannot fail).
macro_rules! outln {
    ($s:expr, $($arg:tt)*) => {{
        let _ = std::fmt::Write::write_fmt(&mut $s, format_args!($($arg)*));
        $s.push('\n');
    }};
}

/// The report printed to stdout: the table, the `&` row and, with ground masks, the
/// ground metrics.
pub(super) fn report(
    r: &Summary,
    opts: &EvalOptions,
    scales: &[f64],
    ground: Option<&GroundSummary>,
) -> String {
    let mut out = String::new();
    let crop = match opts.crop {
        Crop::Eigen => "eigen",
        Crop::None => "none",
    };
    outln!(
        out,
        "evaluated {} images, {} pixels (crop {crop}, {} < gt < {}, median scaling {})",
        r.n_images,
        r.n_pixels,
        opts.min_depth,
        opts.max_depth,
        if opts.median_scaling { "on" } else { "off" }
    );
    if opts.median_scaling && !scales.is_empty() {
        let n = scales.len() as f64;
        let med = metrics::median(&mut scales.to_vec());
        let mean = scales.iter().sum::<f64>() / n;
        let std = (scales
            .iter()
            .map(|s| (s / med - mean / med).powi(2))
            .sum::<f64>()
            / n)
            .sqrt();
        outln!(out, " Scaling ratios | med: {med:0.3} | std: {std:0.3}");
    }
    let names = ["abs_rel", "sq_rel", "rmse", "rmse_log", "a1", "a2", "a3"];
    let vals = [r.abs_rel, r.sq_rel, r.rmse, r.rmse_log, r.a1, r.a2, r.a3];
    out.push('\n');
    for (n, v) in names.iter().zip(vals) {
        outln!(out, "  {n:<9}{v:>10.4}");
    }
    out.push('\n');
    outln!(
        out,
        "{}",
        names
            .iter()
            .map(|n| format!("{n:>8} | "))
            .collect::<String>()
    );
    outln!(
        out,
        "{}\\\\",
        vals.iter()
            .map(|v| format!("&{v:8.3}  "))
            .collect::<String>()
    );
    if let Some(g) = ground {
        out.push('\n');
        outln!(out, "ground (all pixels, no crop):");
        outln!(out, "  {:<18}{:>10.4}", "ground_iou", g.iou);
        outln!(out, "  {:<18}{:>10.4}", "ground_precision", g.precision);
        outln!(out, "  {:<18}{:>10.4}", "ground_recall", g.recall);
        match g.roughness {
            Some(v) => outln!(
                out,
                "  {:<18}{v:>10.4}  (px, over {} images)",
                "ground_roughness",
                g.n_roughness
            ),
            None => outln!(out, "  {:<18}{:>10}", "ground_roughness", "n/a"),
        }
        outln!(out, "  {:<18}{:>10.4}", "ground_iou_pooled", g.iou_pooled);
    }
    out
}
