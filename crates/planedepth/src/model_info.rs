//! The `metadata_props` an exported PlaneDepth model carries (written by
//! `planedepth_train.export`): the plane set (Eqs. 2–3), input size, normalisation, the
//! disparity / baseline convention and provenance. A model without them is refused, because
//! the heads cannot be composed into depth (Eq. 4) without the plane set.

use std::collections::HashMap;

use planedepth_core::planes::PlaneSet;

use crate::error::{Error, Result};

/// An error about the metadata of `what` (the message starts with the model's name).
macro_rules! bail {
    ($what:expr, $($arg:tt)*) => {
        return Err(Error::Metadata { model: $what.to_string(), message: format!($($arg)*) })
    };
}

/// Metadata key prefix used by `planedepth_train.export`.
pub const PREFIX: &str = "planedepth.";

/// The keys every model must carry (without [`PREFIX`]).
pub const REQUIRED: [&str; 11] = [
    "format",
    "n_vertical",
    "n_ground",
    "d_min",
    "d_max",
    "h_min",
    "h_max",
    "width",
    "height",
    "baseline_m",
    "fx_norm",
];

/// Largest network input side accepted from metadata (`width`, `height`; docs/limits.md).
pub const MAX_SIDE: usize = 8192;
/// Largest network input area accepted from metadata, pixels.
pub const MAX_PIXELS: usize = 1 << 24;
/// Most planes of each kind accepted from metadata (`n_vertical`, `n_ground`).
pub const MAX_PLANES: usize = 1024;
/// Most values of one per-plane output (`planes × width × height`) accepted from metadata.
pub const MAX_VALUES: usize = 1 << 28;

/// Accepted stereo baseline `baseline_m`, metres (KITTI 0.54; docs/limits.md).
pub const BASELINE_M: (f32, f32) = (1e-3, 100.0);
/// Accepted normalised focal length `fx_norm` (KITTI 0.58).
pub const FX_NORM: (f32, f32) = (1e-2, 100.0);
/// Accepted vertical-plane disparities `d_min`, `d_max`, pixels at the network width.
pub const DISPARITY_PX: (f32, f32) = (1e-3, 1e5);
/// Accepted ground-plane camera heights `h_min`, `h_max`, metres.
pub const HEIGHT_M: (f32, f32) = (1e-3, 1e3);

/// The numeric form of the network (`planedepth.variant`; absent means fp32).
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum Variant {
    /// Float32 weights and activations (`fp32`).
    #[default]
    Fp32,
    /// Float32 activations, int8-compressed weights (`fp32-int8-weights`).
    Fp32Int8Weights,
    /// Static int8 quantize-dequantize (`int8-qdq`, `planedepth_train.quantize`).
    Int8Qdq,
    /// A form this build does not know, kept by name.
    Other(String),
}

impl Variant {
    /// From the metadata value.
    pub fn parse(s: &str) -> Self {
        match s.trim() {
            "fp32" => Variant::Fp32,
            "fp32-int8-weights" => Variant::Fp32Int8Weights,
            "int8-qdq" => Variant::Int8Qdq,
            other => Variant::Other(other.to_string()),
        }
    }

    /// The metadata value.
    pub fn as_str(&self) -> &str {
        match self {
            Variant::Fp32 => "fp32",
            Variant::Fp32Int8Weights => "fp32-int8-weights",
            Variant::Int8Qdq => "int8-qdq",
            Variant::Other(s) => s,
        }
    }
}

/// Parsed model metadata.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelInfo {
    /// Number of vertical (fronto-parallel) planes (official `disp_levels`, 49).
    pub n_vertical: usize,
    /// Number of ground planes (official `xz_levels`, 14).
    pub n_ground: usize,
    /// Smallest vertical-plane disparity, pixels at `width` (official `disp_min`, 2).
    pub d_min: f32,
    /// Largest vertical-plane disparity, pixels at `width` (official `disp_max`, 300).
    pub d_max: f32,
    /// Lowest camera height of the ground planes, metres (official `xz_min` × 5.4 = 1.0).
    pub h_min: f32,
    /// Highest camera height of the ground planes, metres (official `xz_max` × 5.4 = 2.0).
    pub h_max: f32,
    /// Network input width.
    pub width: usize,
    /// Network input height.
    pub height: usize,
    /// Stereo baseline of the metric convention, metres (KITTI 0.54).
    pub baseline_m: f32,
    /// Normalised horizontal focal length of the convention (KITTI 0.58).
    pub fx_norm: f32,
    /// The network's numeric form.
    pub variant: Variant,
    /// What the network was trained on (`planedepth.training_data`: `synthetic`, `kitti`,
    /// `none`, `unknown`), when the model says.
    pub training_data: Option<String>,
    /// Where the weights came from (`planedepth.source`: a checkpoint, official weights).
    pub source: Option<String>,
    /// The training configuration's name (`planedepth.config`: `tiny`, `paper`, …).
    pub config: Option<String>,
    /// Every `planedepth.*` key, for `planedepth info` (prefix stripped), sorted.
    pub all: Vec<(String, String)>,
}

impl ModelInfo {
    /// Total number of planes N.
    pub fn n_planes(&self) -> usize {
        self.n_vertical + self.n_ground
    }

    /// The orthogonal plane set of the metadata (Eqs. 2–3), checked.
    pub fn plane_set(&self) -> Result<PlaneSet> {
        let set = PlaneSet {
            n_vertical: self.n_vertical,
            d_min: self.d_min as f64,
            d_max: self.d_max as f64,
            n_ground: self.n_ground,
            h_min: self.h_min as f64,
            h_max: self.h_max as f64,
            n_side: 0,
        };
        set.validate().map_err(Error::PlaneSet)?;
        Ok(set)
    }

    /// Whether the model says it was trained on synthetic frames only: metadata
    /// `planedepth.training_data` = `synthetic`, or, for models without that key, a file
    /// name with `synth` in it (the bundled `planedepth-tiny-synth.onnx`).
    pub fn synthetic_only(&self, model: &std::path::Path) -> bool {
        match &self.training_data {
            Some(v) => v.trim().eq_ignore_ascii_case("synthetic"),
            None => model
                .file_name()
                .is_some_and(|n| n.to_string_lossy().to_lowercase().contains("synth")),
        }
    }

    /// Parses the metadata of the model `what` (a file name, for messages).
    pub fn parse(props: &HashMap<String, String>, what: &str) -> Result<Self> {
        let r = Props { props, what };
        r.check_present()?;
        if r.text("format") != "1" {
            bail!(
                what,
                "{what}: unsupported PlaneDepth metadata format {:?} (this build reads 1)",
                r.text("format")
            );
        }
        let mut all: Vec<(String, String)> = props
            .iter()
            .filter_map(|(k, v)| k.strip_prefix(PREFIX).map(|k| (k.to_string(), v.clone())))
            .collect();
        all.sort();
        let meta = ModelInfo {
            n_vertical: r.count("n_vertical", MAX_PLANES)?,
            n_ground: r.count("n_ground", MAX_PLANES)?,
            d_min: r.number("d_min")?,
            d_max: r.number("d_max")?,
            h_min: r.number("h_min")?,
            h_max: r.number("h_max")?,
            width: r.count("width", MAX_SIDE)?,
            height: r.count("height", MAX_SIDE)?,
            baseline_m: r.number("baseline_m")?,
            fx_norm: r.number("fx_norm")?,
            variant: r
                .get("variant")
                .map_or(Variant::Fp32, |v| Variant::parse(v)),
            training_data: r.get("training_data").cloned(),
            source: r.get("source").cloned(),
            config: r.get("config").cloned(),
            all,
        };
        meta.validate(what)?;
        // The plane set has no side planes (official `n_side`); a model asking for them
        // would be composed without them.
        if let Some(v) = r.get("n_side") {
            if v.trim() != "0" {
                bail!(
                    what,
                    "{what}: metadata `{PREFIX}n_side` = {v:?}: side planes are not supported (only 0)"
                );
            }
        }
        Ok(meta)
    }

    /// The checks of values that parsed: sizes within the limits, a usable plane set.
    fn validate(&self, what: &str) -> Result<()> {
        if self.n_vertical < 2 || self.width < 2 || self.height < 2 {
            bail!(
                what,
                "{what}: metadata gives an unusable plane set or input size (n_vertical {}, \
                 input {}x{}; at least 2 vertical planes and 2x2 pixels are needed)",
                self.n_vertical,
                self.width,
                self.height
            );
        }
        let pixels = self.width * self.height;
        if pixels > MAX_PIXELS {
            bail!(
                what,
                "{what}: metadata input size {}x{} is over the limit of {MAX_PIXELS} pixels",
                self.width,
                self.height
            );
        }
        if self.n_planes() * pixels > MAX_VALUES {
            bail!(
                what,
                "{what}: metadata gives {} planes at {}x{}: over the limit of {MAX_VALUES} values per output",
                self.n_planes(),
                self.width,
                self.height
            );
        }
        if !(self.d_min > 0.0 && self.d_max > self.d_min) {
            bail!(what, "{what}: metadata needs 0 < d_min < d_max");
        }
        if self.n_ground > 0 && !(self.h_min > 0.0 && self.h_max >= self.h_min) {
            bail!(what, "{what}: metadata needs 0 < h_min <= h_max");
        }
        if self.baseline_m <= 0.0 || self.fx_norm <= 0.0 {
            bail!(
                what,
                "{what}: metadata needs a positive baseline_m and fx_norm"
            );
        }
        // Finite but absurd values would give absurd depths (1e30 m baselines).
        let bounded = [
            ("baseline_m", self.baseline_m, BASELINE_M, "m"),
            ("fx_norm", self.fx_norm, FX_NORM, ""),
            ("d_min", self.d_min, DISPARITY_PX, "px"),
            ("d_max", self.d_max, DISPARITY_PX, "px"),
            ("h_min", self.h_min, HEIGHT_M, "m"),
            ("h_max", self.h_max, HEIGHT_M, "m"),
        ];
        for (key, v, (lo, hi), unit) in bounded {
            if key.starts_with('h') && self.n_ground == 0 {
                continue;
            }
            if !(lo..=hi).contains(&v) {
                bail!(
                    what,
                    "{what}: metadata `{PREFIX}{key}` = {v} is outside the accepted [{lo}, {hi}]{}{unit} (docs/limits.md)",
                    if unit.is_empty() { "" } else { " " }
                );
            }
        }
        Ok(())
    }

    /// Checks the metadata against the shapes the graph declares (`-1` = dynamic, accepted):
    /// `image` `[B, 3, height, width]`, `logits` `[B, N, height, width]` and `residual`
    /// `[B, N]` with `N` = [`ModelInfo::n_planes`]. Errors name the model `what`.
    pub fn check_graph(
        &self,
        image: &[i64],
        logits: &[i64],
        residual: &[i64],
        what: &str,
    ) -> Result<()> {
        let fits =
            |dim: Option<&i64>, want: usize| dim.is_none_or(|&d| d < 0 || d as u64 == want as u64);
        if !fits(image.get(2), self.height) || !fits(image.get(3), self.width) {
            bail!(
                what,
                "{what}: metadata says input width {} and height {}, but the graph's `image` input has shape {image:?}",
                self.width,
                self.height
            );
        }
        let n = self.n_planes();
        for (name, shape) in [("logits", logits), ("residual", residual)] {
            if !fits(shape.get(1), n) {
                bail!(
                    what,
                    "{what}: metadata says {n} planes (n_vertical {} + n_ground {}), but the graph's `{name}` output has shape {shape:?}",
                    self.n_vertical,
                    self.n_ground
                );
            }
        }
        if !fits(logits.get(2), self.height) || !fits(logits.get(3), self.width) {
            bail!(
                what,
                "{what}: metadata says input width {} and height {}, but the graph's `logits` output has shape {logits:?}",
                self.width,
                self.height
            );
        }
        Ok(())
    }

    /// A metadata value by key (prefix stripped), for display.
    pub fn value(&self, key: &str) -> Option<&str> {
        self.all
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }
}

/// The `planedepth.*` metadata of one model, read key by key with errors naming the model.
struct Props<'a> {
    props: &'a HashMap<String, String>,
    what: &'a str,
}

impl Props<'_> {
    fn get(&self, k: &str) -> Option<&String> {
        self.props.get(&format!("{PREFIX}{k}"))
    }

    /// An error unless every required key is there (a model with none: not exported by us).
    fn check_present(&self) -> Result<()> {
        let what = self.what;
        let missing: Vec<&str> = REQUIRED
            .iter()
            .copied()
            .filter(|k| self.get(k).is_none())
            .collect();
        if missing.len() == REQUIRED.len() {
            bail!(
                what,
                "{what} has no PlaneDepth metadata (metadata_props `{PREFIX}*`): export it with \
                 `python -m planedepth_train.export`"
            );
        }
        if !missing.is_empty() {
            bail!(
                what,
                "{what}: PlaneDepth metadata is missing {}",
                missing.join(", ")
            );
        }
        Ok(())
    }

    fn text(&self, k: &str) -> String {
        self.get(k)
            .map(String::as_str)
            .unwrap_or_default()
            .trim()
            .to_string()
    }

    /// A finite number.
    fn number(&self, k: &str) -> Result<f32> {
        let what = self.what;
        let v: f32 = match self.text(k).parse() {
            Ok(v) => v,
            Err(e) => bail!(
                what,
                "{what}: metadata `{PREFIX}{k}` = {:?} is not a number: {e}",
                self.text(k)
            ),
        };
        if !v.is_finite() {
            bail!(what, "{what}: metadata `{PREFIX}{k}` is not finite");
        }
        Ok(v)
    }

    /// A count of at most `limit`.
    fn count(&self, k: &str, limit: usize) -> Result<usize> {
        let what = self.what;
        let n: usize = match self.text(k).parse() {
            Ok(n) => n,
            Err(e) => bail!(
                what,
                "{what}: metadata `{PREFIX}{k}` = {:?} is not a count: {e}",
                self.text(k)
            ),
        };
        if n > limit {
            bail!(
                what,
                "{what}: metadata `{PREFIX}{k}` = {n} is over the limit of {limit}"
            );
        }
        Ok(n)
    }
}

#[cfg(test)]
#[path = "model_info_tests.rs"]
mod tests;
