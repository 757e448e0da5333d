//! The timing of one straight-line effector motion: constant speed between smooth ramps.
//!
//! The paper's actions move at constant speed; the Franka refuses a velocity step, so the
//! speed ramps up and down along a quintic smoothstep (continuous acceleration, bounded
//! jerk). Both execution modes use the same profile, so they see the same motion.

/// Progress along a line, 0 to 1, as a function of time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineProfile {
    /// Total duration, s.
    pub duration: f64,
    /// Duration of each ramp, s (at most half the total).
    pub ramp: f64,
}

impl LineProfile {
    /// The profile that covers a unit of progress in which the slowest-moving coordinate
    /// (`extent / rate` for each `(extent, rate)` pair) cruises at its rate, with `ramp`-long
    /// speed ramps. A motion of zero extent takes `2 ramp`.
    pub fn new(extents: &[(f64, f64)], ramp: f64) -> Self {
        let cruise = extents
            .iter()
            .map(|(extent, rate)| extent.abs() / rate)
            .fold(0.0, f64::max);
        // Each ramp covers half of its duration at cruise speed.
        Self {
            duration: cruise + ramp,
            ramp,
        }
        .at_least(2.0 * ramp)
    }

    /// The same motion `factor` times slower (ramps included).
    pub fn stretched(&self, factor: f64) -> Self {
        Self {
            duration: self.duration * factor,
            ramp: self.ramp * factor,
        }
    }

    fn at_least(self, duration: f64) -> Self {
        if self.duration >= duration {
            self
        } else {
            Self {
                duration,
                ramp: 0.5 * duration,
            }
        }
    }

    /// Progress at time `t` (clamped to the motion), in [0, 1].
    pub fn progress(&self, t: f64) -> f64 {
        if self.duration <= 0.0 {
            return 1.0;
        }
        let t = t.clamp(0.0, self.duration);
        let (ta, total) = (self.ramp, self.duration);
        // Cruise speed in progress per second: the ramps cover ta/2 each.
        let v = 1.0 / (total - ta);
        // Integral of the smoothstep 10x^3 - 15x^4 + 6x^5 from 0 to x.
        let ramp_area = |x: f64| x * x * x * x * (2.5 + x * (-3.0 + x));
        if ta <= 0.0 {
            return t / total;
        }
        if t < ta {
            v * ta * ramp_area(t / ta)
        } else if t <= total - ta {
            v * (0.5 * ta + (t - ta))
        } else {
            1.0 - v * ta * ramp_area((total - t) / ta)
        }
    }

    /// Number of cycles of `dt` the motion takes (at least one).
    pub fn cycles(&self, dt: f64) -> u64 {
        ((self.duration / dt).ceil() as u64).max(1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn progress_is_monotone_from_zero_to_one_and_cruises_at_the_rate() {
        let p = LineProfile::new(&[(0.3, 0.2), (0.5, 1.0)], 0.1);
        assert!((p.duration - 1.6).abs() < 1e-12);
        assert_eq!(p.progress(0.0), 0.0);
        assert!((p.progress(p.duration) - 1.0).abs() < 1e-12);
        let mut last = 0.0;
        for k in 1..=1600 {
            let s = p.progress(k as f64 * 1e-3);
            assert!(s >= last - 1e-15);
            last = s;
        }
        // Mid-motion speed: 0.3 m of line at 0.2 m/s.
        let speed = (p.progress(0.81) - p.progress(0.79)) / 0.02 * 0.3;
        assert!((speed - 0.2).abs() < 1e-9, "{speed}");
    }

    #[test]
    fn short_motions_are_all_ramp() {
        let p = LineProfile::new(&[(0.0, 0.2)], 0.1);
        assert!((p.duration - 0.2).abs() < 1e-12);
        assert!((p.progress(0.1) - 0.5).abs() < 1e-12);
    }
}
