//! A prediction at its input frame's size ([`Prediction::at_input_size`], the rule
//! `planedepth infer` writes): the maps resized back to the band the network saw, placed in
//! the frame, and the point cloud of the result.

use planedepth_core::resize;

use crate::camera::depth_from_disparity;
use crate::error::Result;
use crate::fit::Band;
use crate::predictor::Prediction;

/// Which maps [`Prediction::at_input_size`] resizes besides disparity and depth.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Maps {
    /// The ground probability.
    pub ground: bool,
    /// The confidence.
    pub confidence: bool,
}

impl Maps {
    /// Every map.
    pub const ALL: Maps = Maps {
        ground: true,
        confidence: true,
    };
}

/// A prediction resized to its input frame (the rule `planedepth infer` writes).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct InputPrediction {
    /// Input width.
    pub width: usize,
    /// Input height.
    pub height: usize,
    /// Metric depth (metres), 0 where invalid, NaN outside the [`InputPrediction::band`].
    pub depth_m: Vec<f32>,
    /// Disparity in pixels of the input width, NaN outside the band.
    pub disparity: Vec<f32>,
    /// Ground probability; empty unless [`Maps::ground`]; NaN outside the band.
    pub ground_prob: Vec<f32>,
    /// Confidence in `[0, 1]`; empty unless [`Maps::confidence`]; NaN outside the band.
    pub confidence: Vec<f32>,
    /// Camera intrinsics at the input's size (`fx, fy, cx, cy`), pixels.
    pub intrinsics: [f32; 4],
    /// The part of the frame that holds predictions (the whole frame unless cropped).
    pub band: Band,
}

impl InputPrediction {
    /// Back-projects every valid pixel: `X = (u - cx) Z / fx`, `Y = (v - cy) Z / fy`,
    /// camera frame (x right, y down, z forward), metres; with each point its pixel index.
    pub fn points(&self) -> Vec<([f32; 3], usize)> {
        let [fx, fy, cx, cy] = self.intrinsics;
        let mut pts = Vec::with_capacity(self.depth_m.len());
        for v in 0..self.height {
            for u in 0..self.width {
                let i = v * self.width + u;
                let z = self.depth_m[i];
                if z.is_finite() && z > 0.0 {
                    pts.push(([(u as f32 - cx) * z / fx, (v as f32 - cy) * z / fy, z], i));
                }
            }
        }
        pts
    }
}

impl Prediction {
    /// The maps at the input frame's size: disparity and the chosen `maps` resized with
    /// the cv2-style bilinear rule to the band the network saw (the whole frame unless
    /// cropped; disparity values rescaled to input pixels, as the official evaluation
    /// does), depth from the resized disparity; a cropped band is placed at its rows (or
    /// columns) of the frame, NaN elsewhere.
    pub fn at_input_size(&self, maps: Maps) -> Result<InputPrediction> {
        let (w, h) = (self.width, self.height);
        let (iw, ih) = (self.input_width, self.input_height);
        let band = self.band;
        let (bw, bh) = (band.width, band.height);
        let whole = band.is_whole(iw, ih);
        let place = |m: Vec<f32>| if whole { m } else { band.place(&m, iw, ih) };
        let back = |m: &[f32]| -> Result<Vec<f32>> {
            if (bw, bh) == (w, h) {
                Ok(m.to_vec())
            } else {
                Ok(resize::resize_bilinear(m, w, h, bw, bh)?)
            }
        };
        let wanted = |on: bool, m: &[f32]| {
            if on {
                back(m).map(place)
            } else {
                Ok(Vec::new())
            }
        };
        let to_input = bw as f32 / w as f32;
        let disparity: Vec<f32> = back(&self.disparity)?
            .iter()
            .map(|&d| d * to_input)
            .collect();
        let bf = self.baseline_m * self.intrinsics[0];
        let depth_m = place(depth_from_disparity(&disparity, bf));
        Ok(InputPrediction {
            width: iw,
            height: ih,
            depth_m,
            disparity: place(disparity),
            ground_prob: wanted(maps.ground, &self.ground_prob)?,
            confidence: wanted(maps.confidence, &self.confidence)?,
            intrinsics: self.intrinsics,
            band,
        })
    }
}
