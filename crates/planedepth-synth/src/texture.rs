//! Band-limited procedural texture lookups on the noise mip pyramid of `synth/texture.py`
//! (`noise_tables`): trilinear filtered noise, the coarse bilinear layer, their sum, and the
//! exact box-filtered coverage of stripes and single bands.
//!
//! The tables are built once per process by numpy (one FFT noise tile and its pyramid) and
//! copied here; every formula below is the float32 arithmetic of the former numpy lookups.

/// floor(x), exact for every float32 (numpy's np.floor), inlined: without SSE4.1 (the
/// portable x86-64 baseline) `f32::floor` is a libm call, a tenth of the shading time.
#[inline]
pub fn floor(x: f32) -> f32 {
    if x.abs() < 8_388_608.0 {
        let t = (x as i32) as f32; // truncation towards zero
        if t > x {
            t - 1.0
        } else {
            t
        }
    } else {
        x // already integral (or inf / nan)
    }
}

/// Texels per side of mip level 0 (`texture.TILE`).
pub const TILE: i32 = 1024;
/// Highest mip level (1 x 1 texel).
const TOP: i32 = 10;
/// Texels per side of the coarse (level-3) table.
const LV3: i32 = TILE / 8;

/// The noise pyramid (`texture.noise_tables`): per cell of every level the bilinear
/// coefficients (a, b, c, d) of that level and those of the next level minus them; the
/// start cell of each level; and the plain bilinear coefficients of level 3.
pub struct NoiseTables {
    cells: Vec<[f32; 8]>,
    offsets: [usize; (TOP + 1) as usize],
    lv3: Vec<[f32; 4]>,
}

impl NoiseTables {
    /// Check the table layout (11 levels of 1024^2 .. 1 cells, in order; a 128^2 level-3
    /// table) and take ownership; the error names what does not fit.
    pub fn new(cells: Vec<[f32; 8]>, offsets: &[i64], lv3: Vec<[f32; 4]>) -> Result<Self, String> {
        if offsets.len() != (TOP + 1) as usize {
            return Err(format!(
                "noise table: {} level offsets, expected {}",
                offsets.len(),
                TOP + 1
            ));
        }
        let mut off = [0usize; (TOP + 1) as usize];
        let mut next = 0i64;
        for (l, (&o, slot)) in offsets.iter().zip(off.iter_mut()).enumerate() {
            if o != next {
                return Err(format!(
                    "noise table: level {l} starts at cell {o}, expected {next}"
                ));
            }
            *slot = o as usize;
            let n = i64::from(TILE >> l);
            next += n * n;
        }
        if cells.len() as i64 != next {
            return Err(format!(
                "noise table: {} cells, expected {next}",
                cells.len()
            ));
        }
        if lv3.len() != (LV3 * LV3) as usize {
            return Err(format!(
                "noise table: {} level-3 cells, expected {}",
                lv3.len(),
                LV3 * LV3
            ));
        }
        Ok(Self {
            cells,
            offsets: off,
            lv3,
        })
    }

    /// Unit-std noise at surface coordinates (s, t) (m) filtered to the footprint `fp` (m);
    /// `inv` is 1 / texel size (`texture.noise`): trilinear, with the mip fraction log2
    /// linearised between powers of two.
    #[inline]
    pub fn noise(&self, s: f32, t: f32, fp: f32, inv: f32) -> f32 {
        let v = (fp * inv).clamp(1.0, (1 << TOP) as f32);
        let bits = v.to_bits();
        // v = m 2^lv with m in [1, 2): level lv, fraction m - 1 (exact)
        let lv = ((((bits >> 23) & 0xff) as i32) - 127).clamp(0, TOP);
        let frac = f32::from_bits((bits & 0x007f_ffff) | (127 << 23)) - 1.0;
        let scale = inv * f32::from_bits(((127 - lv) as u32) << 23); // inv / 2^lv, exact
        let x = s * scale - 0.5;
        let y = t * scale - 0.5;
        let (x0, y0) = (floor(x), floor(y));
        let (fx, fy) = (x - x0, y - y0);
        let mask = (TILE - 1) >> lv;
        let idx = (((y0 as i32) & mask) << (TOP - lv)) | ((x0 as i32) & mask);
        let q = self
            .cells
            .get(self.offsets[lv as usize] + idx as usize)
            .copied()
            .unwrap_or([0.0; 8]);
        let c0 = q[4] * frac + q[0];
        let c1 = q[5] * frac + q[1];
        let c2 = q[6] * frac + q[2];
        let c3 = q[7] * frac + q[3];
        (c3 * fx + c2) * fy + c0 + c1 * fx
    }

    /// Low-frequency unit-std noise: one bilinear lookup on mip level 3, unfiltered
    /// (`texture.coarse_noise`); `inv` is 1 / texel size.
    #[inline]
    pub fn coarse(&self, s: f32, t: f32, inv: f32) -> f32 {
        let x = s * inv;
        let y = t * inv;
        let (x0, y0) = (floor(x), floor(y));
        let (fx, fy) = (x - x0, y - y0);
        let idx = (((y0 as i32) & (LV3 - 1)) << 7) | ((x0 as i32) & (LV3 - 1));
        let c = self.lv3.get(idx as usize).copied().unwrap_or([0.0; 4]);
        ((c[3] * fx + c[2]) * fy + c[0] + c[1] * fx) * 2.0
    }

    /// Fine filtered noise plus an incommensurate coarse layer (`texture.multi_noise`).
    #[inline]
    pub fn multi(&self, s: f32, t: f32, fp: f32, tex: Texel) -> f32 {
        let fine = self.noise(s, t, fp, tex.inv) * 0.75;
        fine + self.coarse(s * 0.37 + 91.0, t * 0.37, tex.inv_coarse) * 0.4
    }
}

/// A texel size as the float32 inverses the lookups use: 1 / texel and, for the coarse layer
/// of `multi`, 1 / (23 texel) (both rounded from float64 like numpy's scalars).
#[derive(Clone, Copy)]
pub struct Texel {
    /// 1 / texel (1 / m)
    pub inv: f32,
    /// 1 / (23 texel) (1 / m)
    pub inv_coarse: f32,
}

impl Texel {
    /// The inverses of a texel size of `texel` metres.
    pub fn new(texel: f64) -> Self {
        Self {
            inv: (1.0 / texel) as f32,
            inv_coarse: (1.0 / (texel * 23.0)) as f32,
        }
    }
}

/// Periodic lines of a width centred on multiples of a period (`texture.stripes`).
#[derive(Clone, Copy)]
pub struct Lines {
    inv_period: f32,
    period: f32,
    width: f32,
    half_width: f32,
}

impl Lines {
    /// Lines of `width` (m) every `period` (m).
    pub fn new(period: f64, width: f64) -> Self {
        Self {
            inv_period: (1.0 / period) as f32,
            period: period as f32,
            width: width as f32,
            half_width: (0.5 * width) as f32,
        }
    }

    /// Antiderivative of the periodic line indicator, lines [0, width) + k period.
    #[inline]
    fn integral(self, x: f32) -> f32 {
        let k = floor(x * self.inv_period);
        let r = (x - k * self.period).min(self.width);
        k * self.width + r
    }

    /// Box-filtered coverage in [0, 1] through a pixel footprint `fp` (m): the exact mean of
    /// the indicator over the footprint, for any footprint.
    #[inline]
    pub fn coverage(self, coord: f32, fp: f32) -> f32 {
        let fp = fp.max(1e-4);
        let half = fp * 0.5;
        let x = coord + self.half_width;
        (self.integral(x + half) - self.integral(x - half)) / fp
    }
}

/// Box-filtered coverage of one band |coord| < width / 2 (`texture.pulse`), given half the
/// band's width.
#[inline]
pub fn pulse(coord: f32, half_width: f32, fp: f32) -> f32 {
    let fp = fp.max(1e-4);
    let d = coord.abs();
    let hi = (d + 0.5 * fp).min(half_width);
    let lo = (d - 0.5 * fp).max(-half_width);
    (hi - lo).max(0.0) / fp
}
