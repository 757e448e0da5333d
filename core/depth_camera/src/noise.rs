//! D435 stereo depth-noise model and its deterministic per-row random streams.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use super::error::DepthCameraError;

/// Active-stereo depth error of the D435 (REFERENCE.md section 4).
///
/// A disparity error of `subpixel` pixels becomes a depth error that grows with Z squared:
/// RMS = Z^2 * s / (f * B). Pixels are independent here; the real sensor's errors are
/// spatially correlated, which this model does not try to reproduce.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct D435NoiseModel {
    /// RMS subpixel disparity error, pixels (about 0.08 px).
    pub subpixel: f64,
    /// Stereo baseline, metres (50 mm).
    pub baseline: f64,
    /// Nearer than this the stereo search finds no match: no return. Metres (about 0.11 m).
    pub min_depth: f64,
    /// Farther than this the camera reports no return. Metres.
    pub max_depth: f64,
    /// Probability that a pixel with a valid return is dropped anyway (0 by default).
    pub dropout_probability: f64,
    /// Switches the Gaussian error and dropouts on. The range limits apply either way: they
    /// are the sensor's working range, not noise.
    pub enabled: bool,
}

impl Default for D435NoiseModel {
    fn default() -> Self {
        Self {
            subpixel: 0.08,
            baseline: 0.05,
            min_depth: 0.11,
            max_depth: 3.0,
            dropout_probability: 0.0,
            enabled: true,
        }
    }
}

impl D435NoiseModel {
    /// RMS depth error in metres at optical depth `z` for focal length `fx` (pixels).
    pub fn rms_at(&self, z: f64, fx: f64) -> f64 {
        z * z * self.subpixel / (fx * self.baseline)
    }

    /// Checks ranges: positive baseline and far limit, non-negative subpixel error,
    /// `0 <= min_depth < max_depth`, dropout probability in `[0, 1]`.
    pub fn validate(&self) -> Result<(), DepthCameraError> {
        let bad = |field, value, reason| {
            Err(DepthCameraError::InvalidNoise {
                field,
                value,
                reason,
            })
        };
        if !(self.subpixel.is_finite() && self.subpixel >= 0.0) {
            return bad("subpixel", self.subpixel, "must be finite and >= 0");
        }
        if !(self.baseline.is_finite() && self.baseline > 0.0) {
            return bad("baseline", self.baseline, "must be finite and > 0");
        }
        if !(self.min_depth.is_finite() && self.min_depth >= 0.0) {
            return bad("min_depth", self.min_depth, "must be finite and >= 0");
        }
        if !(self.max_depth.is_finite() && self.max_depth > self.min_depth) {
            return bad(
                "max_depth",
                self.max_depth,
                "must be finite and > min_depth",
            );
        }
        if !(0.0..=1.0).contains(&self.dropout_probability) {
            return bad(
                "dropout_probability",
                self.dropout_probability,
                "must lie in [0, 1]",
            );
        }
        Ok(())
    }
}

/// Random stream of one image row. All rows share the key derived from the frame seed and
/// differ by ChaCha stream id, so the draws depend only on `(seed, row)` and never on which
/// thread renders the row or in what order.
pub(crate) struct RowNoise {
    rng: ChaCha8Rng,
}

impl RowNoise {
    pub(crate) fn new(seed: u64, row: u32) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(u64::from(row));
        Self { rng }
    }

    pub(crate) fn standard_normal(&mut self) -> f64 {
        self.rng.sample(StandardNormal)
    }

    pub(crate) fn uniform(&mut self) -> f64 {
        self.rng.random::<f64>()
    }
}
