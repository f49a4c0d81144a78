//! clap value parsers for the flags whose values have rules: a bad value is a clap usage
//! error (exit 2) naming the flag, like an unknown flag or an unknown choice.

use planedepth_core::camera::Intrinsics;

/// An execution device (`--device`): `cpu`, `cuda[:N]`, `tensorrt[:N]`, `auto`.
pub fn device(s: &str) -> Result<planedepth::Device, String> {
    s.parse()
}

/// The batch size when `--batch` is not given: 4 on the CPU (docs/performance.md), 16 on a
/// GPU, where larger calls keep the device busy (a default, not measured on a GPU here).
pub fn default_batch(device: planedepth::Device) -> usize {
    match device {
        planedepth::Device::Cpu | planedepth::Device::Auto => 4,
        planedepth::Device::Cuda(_) | planedepth::Device::TensorRt(_) => 16,
    }
}

/// A count of at least 1 (`--batch`, `--threads`).
pub fn at_least_one(s: &str) -> Result<usize, String> {
    match s.trim().parse::<usize>() {
        Ok(n) if n >= 1 => Ok(n),
        Ok(_) => Err("must be at least 1".into()),
        Err(_) => Err(format!("{s:?} is not a whole number")),
    }
}

/// A frame step of at least 1 (`infer --every`).
pub fn every(s: &str) -> Result<u64, String> {
    match s.trim().parse::<u64>() {
        Ok(n) if n >= 1 => Ok(n),
        Ok(_) => Err("must be at least 1".into()),
        Err(_) => Err(format!("{s:?} is not a whole number")),
    }
}

/// Most worker threads accepted by `--threads`.
pub const MAX_THREADS: usize = 256;

/// A thread count in `1..=MAX_THREADS` (`--threads`).
pub fn threads(s: &str) -> Result<usize, String> {
    let n = at_least_one(s)?;
    if n > MAX_THREADS {
        return Err(format!("must be at most {MAX_THREADS}, got {n}"));
    }
    Ok(n)
}

/// A finite number in `[lo, hi]`.
fn within(s: &str, lo: f64, hi: f64) -> Result<f64, String> {
    let v = finite(s)?;
    if (lo..=hi).contains(&v) {
        Ok(v)
    } else {
        Err(format!("must be in [{lo:?}, {hi:?}], got {v:?}"))
    }
}

/// A crop scale in `[1e-3, 1e3]` (`planes --crop-scale`).
pub fn crop_scale(s: &str) -> Result<f64, String> {
    within(s, 1e-3, 1e3)
}

/// A crop centre coordinate in `[-1e3, 1e3]` (`planes --crop-x`, `--crop-y`).
pub fn crop_centre(s: &str) -> Result<f64, String> {
    within(s, -1e3, 1e3)
}

/// A fraction in `[0, 1]` (`infer --crop-y`).
pub fn fraction(s: &str) -> Result<f32, String> {
    within(s, 0.0, 1.0).map(|v| v as f32)
}

pub use planedepth::camera::checked_intrinsics;

fn finite(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(format!("{s:?} is not a finite number")),
    }
}

/// A finite number above 0 (`--baseline`, `--fx-norm`, `--max-depth`).
pub fn positive(s: &str) -> Result<f64, String> {
    let v = finite(s)?;
    if v > 0.0 {
        Ok(v)
    } else {
        Err(format!("must be positive, got {v}"))
    }
}

/// [`positive`] as `f32` (`--png-scale`).
pub fn positive_f32(s: &str) -> Result<f32, String> {
    let v = positive(s)? as f32;
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(format!("{s:?} is out of range"))
    }
}

/// A finite number of at least 0 (`--min-depth`).
pub fn non_negative(s: &str) -> Result<f64, String> {
    let v = finite(s)?;
    if v >= 0.0 {
        Ok(v)
    } else {
        Err(format!("must be at least 0, got {v}"))
    }
}

/// A depth scale in metres, `MIN,MAX` with `0 < MIN < MAX` (`--depth-range`): the
/// nearest and the farthest depth.
pub fn depth_range(s: &str) -> Result<[f32; 2], String> {
    let v: Vec<&str> = s.split(',').collect();
    if v.len() != 2 {
        return Err("expected two depths in metres, MIN,MAX".into());
    }
    let (min, max) = (positive(v[0])?, positive(v[1])?);
    if min >= max {
        return Err(format!("MIN must be below MAX, got {min},{max}"));
    }
    Ok([min as f32, max as f32])
}

/// Pinhole intrinsics in pixels, `fx,fy,cx,cy` (`--intrinsics`).
pub fn intrinsics(s: &str) -> Result<Intrinsics, String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| "expected four numbers fx,fy,cx,cy".to_string())?;
    if v.len() != 4 {
        return Err(format!(
            "expected four numbers fx,fy,cx,cy, got {}",
            v.len()
        ));
    }
    checked_intrinsics([v[0], v[1], v[2], v[3]])
}
