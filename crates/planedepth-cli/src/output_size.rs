//! `infer --output-size input|network|max-side=N`: the size infer's outputs (and the frame it
//! decodes) have. The network needs only its own input size, so a large photo is decoded at
//! a reduced scale ([`crate::decode_scaled`]) and every output, depth maps, pictures and point
//! clouds, is written at the chosen size, with the camera scaled to it ([`scaled_intrinsics`]).

use std::str::FromStr;

use anyhow::{bail, Result};

/// The largest photo accepted, by its header: 2e8 pixels (200 MP). Frames up to
/// [`planedepth::MAX_FRAME_PIXELS`] are processed at their own size by default; larger ones at
/// [`DEFAULT_MAX_SIDE`] (docs/limits.md).
pub const MAX_PHOTO_PIXELS: u64 = 200_000_000;

/// The long side of the outputs of a frame over [`planedepth::MAX_FRAME_PIXELS`] when
/// `--output-size` is not given.
pub const DEFAULT_MAX_SIDE: usize = 4096;

/// Largest `max-side` value (beyond any photo's side).
pub const MAX_SIDE_LIMIT: usize = 1_000_000;

/// The `--output-size` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OutputSize {
    /// The input's own size (at most [`planedepth::MAX_FRAME_PIXELS`]).
    Input,
    /// The network's input size (the model's width × height, e.g. 640×192).
    Network,
    /// The input scaled (aspect kept, never enlarged) so its long side is at most N pixels.
    MaxSide(usize),
}

impl FromStr for OutputSize {
    type Err = String;

    /// `input`, `network`, `max-side=N`, `max-side:N` or `max-side N` (one argument).
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        let s = s.trim();
        match s {
            "input" => return Ok(OutputSize::Input),
            "network" => return Ok(OutputSize::Network),
            "max-side" => {
                return Err(
                    "max-side needs its size in the same argument: max-side=4096".to_string(),
                )
            }
            _ => {}
        }
        let Some(rest) = s.strip_prefix("max-side") else {
            return Err(format!(
                "`{s}` is not an output size: input, network or max-side=N"
            ));
        };
        let n = rest.trim_start_matches(['=', ':', ' ']).trim();
        match n.parse::<usize>() {
            Ok(n) if (1..=MAX_SIDE_LIMIT).contains(&n) => Ok(OutputSize::MaxSide(n)),
            _ => Err(format!(
                "max-side `{n}` is not a whole number of pixels in [1, {MAX_SIDE_LIMIT}]"
            )),
        }
    }
}

impl std::fmt::Display for OutputSize {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            OutputSize::Input => write!(f, "input"),
            OutputSize::Network => write!(f, "network"),
            OutputSize::MaxSide(n) => write!(f, "max-side={n}"),
        }
    }
}

/// `w × h` scaled so its long side is at most `n` (aspect kept, rounded, at least 1 pixel;
/// never enlarged).
fn max_side((w, h): (usize, usize), n: usize) -> (usize, usize) {
    let long = w.max(h);
    if long <= n {
        return (w, h);
    }
    let s = n as f64 / long as f64;
    let side = |v: usize| ((v as f64 * s).round() as usize).clamp(1, n);
    (side(w), side(h))
}

/// The size of the outputs of a `w × h` frame (upright), for `--output-size` `choice`
/// (`None`: the default, the input's size up to [`planedepth::MAX_FRAME_PIXELS`], else
/// `max-side=4096`, said once on stderr). Errors when the frame is over
/// [`MAX_PHOTO_PIXELS`] or the output would be over [`planedepth::MAX_FRAME_PIXELS`].
pub fn output_size(
    (w, h): (usize, usize),
    choice: Option<OutputSize>,
    network: (usize, usize),
) -> Result<(usize, usize)> {
    let px = w as u64 * h as u64;
    if px > MAX_PHOTO_PIXELS {
        bail!(
            "is too large ({w}x{h} pixels; the limit is {MAX_PHOTO_PIXELS}, {} MP, docs/limits.md)",
            MAX_PHOTO_PIXELS / 1_000_000
        );
    }
    let big = px > planedepth::MAX_FRAME_PIXELS;
    let out = match choice {
        None if big => {
            crate::warn::once("output-size default", || {
                format!(
                    "frames over {} MP are processed, and their outputs written, at \
                     --output-size max-side={DEFAULT_MAX_SIDE} (the first: {w}x{h}); \
                     --output-size sets another size",
                    planedepth::MAX_FRAME_PIXELS / 1_000_000
                )
            });
            max_side((w, h), DEFAULT_MAX_SIDE)
        }
        None | Some(OutputSize::Input) => (w, h),
        Some(OutputSize::Network) => network,
        Some(OutputSize::MaxSide(n)) => max_side((w, h), n),
    };
    let opx = out.0 as u64 * out.1 as u64;
    if opx > planedepth::MAX_FRAME_PIXELS {
        bail!(
            "is {w}x{h}: its outputs at --output-size {} would be {}x{} ({:.1} MP), over the \
             {} MP an output may have; pass --output-size max-side={DEFAULT_MAX_SIDE} (or \
             network)",
            choice.map_or("input".to_string(), |c| c.to_string()),
            out.0,
            out.1,
            opx as f64 / 1e6,
            planedepth::MAX_FRAME_PIXELS / 1_000_000
        );
    }
    Ok(out)
}

/// The camera's intrinsics for a frame of `full` pixels whose outputs are `out` pixels:
/// `camera.at(full)` scaled by `out / full` on each axis (`fx, cx` by the width ratio, `fy,
/// cy` by the height ratio), so that metric depth and points are those of the full frame.
pub fn scaled_intrinsics(
    camera: &planedepth::Camera,
    full: (usize, usize),
    out: (usize, usize),
    fx_norm: f32,
) -> Result<[f32; 4]> {
    let k = camera.at(full.0, full.1, fx_norm)?;
    let sx = out.0 as f64 / full.0 as f64;
    let sy = out.1 as f64 / full.1 as f64;
    let s = |v: f32, r: f64| (v as f64 * r) as f32;
    Ok([s(k[0], sx), s(k[1], sy), s(k[2], sx), s(k[3], sy)])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_every_spelling() {
        for s in ["max-side=4096", "max-side:4096", "max-side 4096"] {
            assert_eq!(s.parse(), Ok(OutputSize::MaxSide(4096)), "{s}");
        }
        assert_eq!("input".parse(), Ok(OutputSize::Input));
        assert_eq!("network".parse(), Ok(OutputSize::Network));
        let e = "max-side".parse::<OutputSize>().unwrap_err();
        assert!(e.contains("max-side=4096"), "{e}");
        for bad in ["max-side=0", "max-side=-3", "max-side=4k", "half"] {
            assert!(bad.parse::<OutputSize>().is_err(), "{bad}");
        }
        assert_eq!(OutputSize::MaxSide(7).to_string(), "max-side=7");
    }

    #[test]
    fn sizes_by_choice() {
        let net = (640, 192);
        // 48 MP: the default is max-side 4096 (8000x6000 -> 4096x3072).
        assert_eq!(output_size((8000, 6000), None, net).unwrap(), (4096, 3072));
        assert_eq!(output_size((4000, 3000), None, net).unwrap(), (4000, 3000));
        let e = output_size((8000, 6000), Some(OutputSize::Input), net).unwrap_err();
        assert!(e.to_string().contains("over the 40 MP"), "{e}");
        assert_eq!(
            output_size((8000, 6000), Some(OutputSize::Network), net).unwrap(),
            net
        );
        assert_eq!(
            output_size((300, 5000), Some(OutputSize::MaxSide(1000)), net).unwrap(),
            (60, 1000)
        );
        // Never enlarged.
        assert_eq!(
            output_size((300, 200), Some(OutputSize::MaxSide(1000)), net).unwrap(),
            (300, 200)
        );
        let e = output_size((20000, 10001), None, net).unwrap_err();
        assert!(
            e.to_string().contains("the limit is 200000000, 200 MP"),
            "{e}"
        );
    }

    #[test]
    fn intrinsics_follow_the_output_scale() {
        let k = planedepth_core::camera::Intrinsics::new(4000.0, 4000.0, 4000.0, 3000.0).unwrap();
        let fixed = planedepth::Camera::Intrinsics(k);
        let s = scaled_intrinsics(&fixed, (8000, 6000), (4096, 3072), 0.58).unwrap();
        assert_eq!(s, [2048.0, 2048.0, 2048.0, 1536.0]);
        // The KITTI default scales with the frame already: the same either way.
        let kitti = planedepth::Camera::Kitti;
        let s = scaled_intrinsics(&kitti, (8000, 6000), (4000, 3000), 0.58).unwrap();
        let direct = kitti.at(4000, 3000, 0.58).unwrap();
        for (a, b) in s.iter().zip(direct) {
            assert!((a - b).abs() <= 1e-3, "{s:?} {direct:?}");
        }
    }
}
