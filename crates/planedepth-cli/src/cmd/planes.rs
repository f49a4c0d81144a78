//! `planedepth planes`: the plane set as the network sees it for a `W×H` input that is a
//! crop covering the fraction `FS` of the original width, centred at normalised original
//! coordinates `(GX, GY)` (paper Eqs. d_space, h_space, Rc, ground_planes_rc).

use std::io::Write;
use std::path::Path;

use anyhow::{bail, Context, Result};
use planedepth_core::camera::{disparity_to_depth_m, KITTI_FY_NORM};
use planedepth_core::planes::PlaneSet;
use planedepth_core::rectify::{rectified_ground_normal, CropGrid};
use serde::Serialize;

use crate::cli::planes::PlanesArgs;

/// The `--json` document (key names are a contract).
#[derive(Debug, Serialize)]
pub struct PlanesReport {
    /// Input width.
    pub width: usize,
    /// Input height.
    pub height: usize,
    /// Crop scale f_s.
    pub fs: f64,
    /// Crop centre x.
    pub crop_x: f64,
    /// Crop centre y.
    pub crop_y: f64,
    /// Vertical-plane disparities (px at `width`).
    pub vertical_disparity_px: Vec<f64>,
    /// Metric depth of each vertical plane: `0.54·0.58·W/(d·fs)`.
    pub vertical_depth_m: Vec<f64>,
    /// Ground-plane camera heights (m).
    pub ground_height_m: Vec<f64>,
    /// Rectified ground normal `R_C^{-T}(0,1,0)/‖·‖`.
    pub ground_normal: [f64; 3],
    /// Rectified ground distances (m): `h/‖R_C^{-T}(0,1,0)‖`.
    pub ground_distance: Vec<f64>,
    /// `R_C`, row-major.
    pub rc: [f64; 9],
}

/// Reads a residual file (errors name the file).
pub fn read_residual(path: &Path, n_planes: usize) -> Result<Vec<f32>> {
    let text = planedepth_io::regular::read_text(path)
        .with_context(|| format!("cannot read residual file {}", path.display()))?;
    let value: serde_json::Value = serde_json::from_str(&text)
        .with_context(|| format!("{}: not valid JSON", path.display()))?;
    let arr = match &value {
        serde_json::Value::Array(a) => a,
        serde_json::Value::Object(o) => match o.get("residual") {
            Some(serde_json::Value::Array(a)) => a,
            _ => bail!("{}: expected a \"residual\" array", path.display()),
        },
        _ => bail!(
            "{}: expected an array of {n_planes} numbers or an object with \"residual\"",
            path.display()
        ),
    };
    if arr.len() != n_planes {
        bail!(
            "{}: residual has {} values, the plane set has {n_planes} planes",
            path.display(),
            arr.len()
        );
    }
    arr.iter()
        .enumerate()
        .map(|(i, v)| match v.as_f64() {
            Some(x) if (-0.5..=0.5).contains(&x) => Ok(x as f32),
            _ => bail!(
                "{}: residual[{i}] = {v} is not a number in [-0.5, 0.5]",
                path.display()
            ),
        })
        .collect()
}

/// Computes the report for a plane set, input size, crop and residual.
pub fn report(
    set: &PlaneSet,
    width: usize,
    height: usize,
    fs: f64,
    gx: f64,
    gy: f64,
    residual: &[f32],
) -> Result<PlanesReport> {
    if width == 0 || height == 0 {
        bail!("--width and --height must be positive (got {width}x{height})");
    }
    let grid = CropGrid::from_crop(width, height, fs, gx, gy)?;
    let rc = grid.rc();
    let d = set.vertical_disparities(residual)?;
    let h = set.ground_heights_m(residual)?;
    // = R_C^{-T}(0,1,0)/‖·‖ (paper Eq. ground_planes_rc; tested equal in planedepth-core)
    let (n, scale) = rectified_ground_normal(grid.fs(), grid.gy0(), KITTI_FY_NORM);
    let mut rc_rows = [0.0; 9];
    for r in 0..3 {
        for c in 0..3 {
            rc_rows[r * 3 + c] = rc[(r, c)] + 0.0; // no "-0"
        }
    }
    Ok(PlanesReport {
        width,
        height,
        fs,
        crop_x: gx,
        crop_y: gy,
        vertical_depth_m: d
            .iter()
            .map(|&d| disparity_to_depth_m(d, width) / fs)
            .collect(),
        vertical_disparity_px: d,
        ground_distance: h.iter().map(|&h| h * scale).collect(),
        ground_height_m: h,
        ground_normal: [n.x, n.y, n.z],
        rc: rc_rows,
    })
}

fn write_table(w: &mut impl Write, r: &PlanesReport) -> std::io::Result<()> {
    writeln!(
        w,
        "input {}x{}, crop scale fs = {}, centre ({}, {})",
        r.width, r.height, r.fs, r.crop_x, r.crop_y
    )?;
    writeln!(w, "R_C = [{:.6} {:.6} {:.6}]", r.rc[0], r.rc[1], r.rc[2])?;
    writeln!(w, "      [{:.6} {:.6} {:.6}]", r.rc[3], r.rc[4], r.rc[5])?;
    writeln!(w, "      [{:.6} {:.6} {:.6}]", r.rc[6], r.rc[7], r.rc[8])?;
    writeln!(
        w,
        "\nvertical planes ({}):\n  {:>3}  {:>12}  {:>10}",
        r.vertical_disparity_px.len(),
        "k",
        "disparity_px",
        "depth_m"
    )?;
    for (k, (d, z)) in r
        .vertical_disparity_px
        .iter()
        .zip(&r.vertical_depth_m)
        .enumerate()
    {
        writeln!(w, "  {k:>3}  {d:>12.4}  {z:>10.3}")?;
    }
    let n = r.ground_normal;
    writeln!(
        w,
        "\nground planes ({}), rectified normal ({:.6}, {:.6}, {:.6}):\n  {:>3}  {:>8}  {:>10}",
        r.ground_height_m.len(),
        n[0],
        n[1],
        n[2],
        "j",
        "height_m",
        "distance_m"
    )?;
    for (j, (h, d)) in r.ground_height_m.iter().zip(&r.ground_distance).enumerate() {
        writeln!(w, "  {j:>3}  {h:>8.4}  {d:>10.4}")?;
    }
    Ok(())
}

/// Runs the command.
pub fn run(args: PlanesArgs) -> Result<()> {
    let set = PlaneSet::default();
    let residual = match &args.residual {
        Some(p) => read_residual(p, set.n_planes())?,
        None => Vec::new(),
    };
    let r = report(
        &set,
        args.width,
        args.height,
        args.crop_scale,
        args.crop_x,
        args.crop_y,
        &residual,
    )?;
    let mut out: Vec<u8> = Vec::new();
    if args.json {
        serde_json::to_writer_pretty(&mut out, &r).context("writing JSON")?;
        writeln!(out)?;
    } else {
        write_table(&mut out, &r)?;
    }
    crate::stdout::print(&out)
}
