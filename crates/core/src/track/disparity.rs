//! The combined tracker of eq. 7: per object, a state `z` on `1 / (d_max − d)`, which is
//! proportional to depth, gated and smoothed; the disparity used for registration is
//! `d̄ = d_max − 1/z`.
//!
//! Readings of the paper:
//! - The gate ε₁ is applied to `z`, as written, but relative to the state
//!   (`|z − z_obs| > ε₁ · z`): with `z` around 1/30 an absolute ε₁ of 10 (the value the paper
//!   reports) could never gate, so the paper's number must be on another scale. A relative gate
//!   keeps the property the paper wants (the same tolerance in depth at every distance).
//! - The paper does not say how a track starts or recovers from a wrong start. Here the first
//!   observation initialises `z`, and after [`DisparityTrackerConfig::reinit_after`]
//!   consecutive gated-out observations that agree with each other the state jumps to them, so a
//!   bad first frame (a shadow, a merged blob) cannot lock the object at the wrong depth.
//! - Beyond the paper: the gate and the smoothing read the median of the last
//!   [`DisparityTrackerConfig::window`] observations rather than each observation. Algorithm 1
//!   on a fragmented colour silhouette (a camouflaged person whose cast shadow is the largest
//!   part of their colour blob) gives single-frame outliers several pixels off; a median drops
//!   them without the bias that averaging in `z` has (`z` is convex in `d`, so the mean of noisy
//!   observations lies towards `d_max`; the median commutes with the monotone map). At 7 frames
//!   it lags a person walking in depth by about 3 frames (0.3 px at the scenes' fastest).
//! - `d_max − d` is floored at [`MIN_GAP_PX`] so that an observation at the edge of the range
//!   does not make `z` infinite.

use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// Smallest `d_max − d` used, rectified px.
pub const MIN_GAP_PX: f64 = 0.25;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DisparityTrackerConfig {
    /// ε₁: relative gate on `z`.
    pub gate: f64,
    /// a: smoothing weight of the previous state.
    pub smoothing: f64,
    /// Consecutive agreeing gated-out observations after which the state is re-initialised.
    pub reinit_after: u32,
    /// Observations whose median feeds the gate and the smoothing (1: each observation, as
    /// in the paper; at most [`MAX_WINDOW`]).
    pub window: u32,
}

/// Largest [`DisparityTrackerConfig::window`].
pub const MAX_WINDOW: u32 = 31;

impl Default for DisparityTrackerConfig {
    fn default() -> Self {
        DisparityTrackerConfig {
            gate: 0.25,
            smoothing: 0.6,
            reinit_after: 4,
            window: 7,
        }
    }
}

/// Eq. 7 for one object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DisparityTracker {
    d_max: f64,
    z: Option<f64>,
    rejected: Vec<f64>,
    /// The last observations in `z`, oldest first.
    recent: VecDeque<f64>,
    cfg: DisparityTrackerConfig,
}

impl DisparityTracker {
    pub fn new(d_max: f64, cfg: DisparityTrackerConfig) -> Self {
        DisparityTracker {
            d_max,
            z: None,
            rejected: Vec::new(),
            recent: VecDeque::new(),
            cfg,
        }
    }

    fn to_z(&self, d: f64) -> f64 {
        1.0 / (self.d_max - d).max(MIN_GAP_PX)
    }

    /// Feeds one Algorithm 1 output (`None` when it gave none) and returns `d̄`, or `None`
    /// while the object has never had an observation.
    pub fn update(&mut self, observed: Option<f64>) -> Option<f64> {
        if let Some(d) = observed.filter(|d| d.is_finite()) {
            let zo = self.median_of_recent(self.to_z(d));
            match self.z {
                None => self.z = Some(zo),
                Some(z) if (z - zo).abs() <= self.cfg.gate * z => {
                    self.z = Some(self.cfg.smoothing * z + (1.0 - self.cfg.smoothing) * zo);
                    self.rejected.clear();
                }
                Some(_) => {
                    // Keep only rejected observations that agree with each other.
                    if let Some(&last) = self.rejected.last() {
                        if (last - zo).abs() > self.cfg.gate * last {
                            self.rejected.clear();
                        }
                    }
                    self.rejected.push(zo);
                    if self.rejected.len() as u32 >= self.cfg.reinit_after.max(1) {
                        let mean = self.rejected.iter().sum::<f64>() / self.rejected.len() as f64;
                        self.z = Some(mean);
                        self.rejected.clear();
                    }
                }
            }
        }
        self.disparity()
    }

    /// Adds an observation to the window and returns the window's median (the upper one of
    /// an even count).
    fn median_of_recent(&mut self, zo: f64) -> f64 {
        let n = self.cfg.window.clamp(1, MAX_WINDOW) as usize;
        self.recent.push_back(zo);
        while self.recent.len() > n {
            self.recent.pop_front();
        }
        let mut sorted = [0.0; MAX_WINDOW as usize];
        let sorted = &mut sorted[..self.recent.len()];
        for (s, z) in sorted.iter_mut().zip(&self.recent) {
            *s = *z;
        }
        sorted.sort_unstable_by(f64::total_cmp);
        sorted[sorted.len() / 2]
    }

    /// The current `d̄ = d_max − 1/z`.
    pub fn disparity(&self) -> Option<f64> {
        self.z.map(|z| self.d_max - 1.0 / z)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Eq. 7 as printed: each observation feeds the gate and the smoothing.
    fn paper() -> DisparityTrackerConfig {
        DisparityTrackerConfig {
            window: 1,
            ..DisparityTrackerConfig::default()
        }
    }

    #[test]
    fn smooths_noise_and_gates_outliers() {
        let mut t = DisparityTracker::new(-2.0, paper());
        assert_eq!(t.update(None), None);
        let mut last = 0.0;
        for i in 0..30 {
            let noise = if i % 2 == 0 { 0.8 } else { -0.8 };
            last = t.update(Some(-30.0 + noise)).unwrap();
        }
        assert!((last + 30.0).abs() < 0.5, "{last}");
        // A single wild observation (a shadow pairing) is gated out.
        let after = t.update(Some(-70.0)).unwrap();
        assert!((after - last).abs() < 1e-12);
        // A missing observation keeps the state.
        assert_eq!(t.update(None).unwrap(), after);
    }

    #[test]
    fn the_window_median_drops_outliers_inside_the_gate() {
        // Every third observation is 5 px off, near enough to pass the gate: eq. 7 as printed
        // follows it, the median of the window does not.
        let worst = |cfg: DisparityTrackerConfig| {
            let mut t = DisparityTracker::new(-2.0, cfg);
            let mut worst: f64 = 0.0;
            for i in 0..40 {
                let d = t
                    .update(Some(if i % 3 == 2 { -25.0 } else { -30.0 }))
                    .unwrap();
                if i >= 20 {
                    worst = worst.max((d + 30.0).abs());
                }
            }
            worst
        };
        let (printed, windowed) = (worst(paper()), worst(DisparityTrackerConfig::default()));
        assert!(printed > 1.0, "eq. 7 alone: {printed}");
        assert!(windowed < 1e-9, "with the window: {windowed}");
    }

    #[test]
    fn recovers_from_a_wrong_start() {
        let mut t = DisparityTracker::new(-2.0, DisparityTrackerConfig::default());
        t.update(Some(-70.0));
        let mut d = 0.0;
        for _ in 0..6 {
            d = t.update(Some(-20.0)).unwrap();
        }
        assert!((d + 20.0).abs() < 0.5, "{d}");
    }

    #[test]
    fn gate_is_uniform_in_depth() {
        // The same relative depth change is accepted near and far.
        for d in [-60.0, -6.0] {
            let mut t = DisparityTracker::new(-2.0, DisparityTrackerConfig::default());
            t.update(Some(d));
            let gap = -2.0 - d;
            let d2 = -2.0 - gap / 1.1; // depth 10 % further
            let out = t.update(Some(d2)).unwrap();
            assert!(out != d, "update at d = {d} should pass the gate");
        }
    }
}
