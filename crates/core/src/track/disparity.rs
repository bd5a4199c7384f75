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
//! - Beyond the paper: when no scan line survives, the paper uses "the tracker's prediction",
//!   which for eq. 7 as printed is the last state. Here the state carries a velocity on `z`
//!   (an α-β filter: α = `1 − a`, β = [`DisparityTrackerConfig::velocity_gain`]), so the
//!   prediction keeps moving with a person walking in depth through frames where their
//!   silhouette is cut by a border or lost, for up to [`DisparityTrackerConfig::coast_frames`].
//!   `z` is proportional to depth, so a person at constant speed moves at constant velocity
//!   in it. The velocity is held while an object is merged with another
//!   ([`DisparityTracker::update_moving`]): a merged blob's modes jump between its people.
//! - Beyond the paper: while an object is merged, and if observations of it alone have set
//!   its state, its observation must also lie within
//!   [`DisparityTrackerConfig::merged_gate_ratio`] of the gate, and one gated out neither
//!   moves the state nor counts towards re-initialisation: the state holds. The modes of a
//!   merged blob pair crossings of either person with either view's edges, and a cast shadow
//!   beside one person gives a mode 1.2–1.5 px beyond their disparity in frame after frame
//!   (`stress` seed 5): inside the full gate it dragged the seated person's state there, and a
//!   tighter gate alone did not help, because four such rejections in a row re-initialised
//!   the state on them. A held observation empties the median window: what it held from
//!   before the merge, and the merged modes it took while their median still passed, say
//!   nothing of where the object is when alone again. A state that only
//!   merged observations set (a person who entered already merged, started from the edge
//!   search beside the other) is not held: it needs the modes to refine it. People seldom
//!   change depth much while they overlap, and the object's observations alone again
//!   correct it.
//!   Measured on the stress scene (seeds 1 / 2 / 3, before the start rule of
//!   `FusionConfig::start_min_width_ratio`): median disparity error 1.25 / 1.54 / 1.03 px with
//!   β = 0, 1.09 / 0.97 / 1.10 with β = 0.25; whiteboard within 0.0001 F1. β = 0 is eq. 7
//!   exactly (bit for bit).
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
    /// Beyond the paper: gain β of a velocity on `z` (an α-β filter whose α is
    /// `1 − smoothing`), so that the prediction used when no scan line survives moves with
    /// the person instead of holding. 0: eq. 7 as printed (the prediction holds).
    pub velocity_gain: f64,
    /// Frames without an accepted observation (none, or gated out) over which the velocity
    /// is still extrapolated; the state holds after that.
    pub coast_frames: u32,
    /// Beyond the paper: while the object is merged with another, once observations of it
    /// alone have set its state, an observation passes only
    /// within this fraction of [`Self::gate`], and one gated out (held) empties the median
    /// window and the re-initialisation count: the state holds. 0: the state holds through
    /// the whole merge. 1: merged objects are gated and re-initialised as lone ones.
    pub merged_gate_ratio: f64,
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
            velocity_gain: 0.25,
            coast_frames: 15,
            merged_gate_ratio: 0.3,
        }
    }
}

/// Eq. 7 for one object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DisparityTracker {
    d_max: f64,
    z: Option<f64>,
    /// Velocity of `z` per frame (0 unless [`DisparityTrackerConfig::velocity_gain`] > 0).
    #[serde(default)]
    v: f64,
    /// Frames since the last accepted observation.
    #[serde(default)]
    coasted: u32,
    rejected: Vec<f64>,
    /// Whether an observation of the object alone has set or moved the state (only such a
    /// state is held while merged).
    #[serde(default)]
    seen_alone: bool,
    /// The last observations in `z`, oldest first.
    recent: VecDeque<f64>,
    cfg: DisparityTrackerConfig,
}

impl DisparityTracker {
    pub fn new(d_max: f64, cfg: DisparityTrackerConfig) -> Self {
        DisparityTracker {
            d_max,
            z: None,
            v: 0.0,
            coasted: 0,
            rejected: Vec::new(),
            seen_alone: false,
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
        self.update_moving(observed, true)
    }

    /// [`Self::update`], where `moving = false` marks an object merged with another, whose
    /// observations are the blob's modes: the velocity is held (neither extrapolated nor
    /// updated), and once lone observations have set the state, the merged gate of
    /// [`DisparityTrackerConfig::merged_gate_ratio`] applies.
    pub fn update_moving(&mut self, observed: Option<f64>, moving: bool) -> Option<f64> {
        let v = if moving { self.v } else { 0.0 };
        // The prediction: one frame of velocity (none once coasting has lasted too long, or
        // where it would carry the state through infinite depth).
        let predicted = self.z.map(|z| {
            let p = z + v;
            if self.coasted < self.cfg.coast_frames && p > 0.0 && p <= 1.0 / MIN_GAP_PX {
                p
            } else {
                z
            }
        });
        let raw = observed.filter(|d| d.is_finite()).map(|d| self.to_z(d));
        let zo = raw.map(|z| self.median_with(z));
        let held = !moving && self.seen_alone && self.cfg.merged_gate_ratio < 1.0;
        let gate = if held {
            self.cfg.gate * self.cfg.merged_gate_ratio
        } else {
            self.cfg.gate
        };
        let passes = match (predicted, zo) {
            (Some(z), Some(zo)) => (z - zo).abs() <= gate * z,
            _ => true,
        };
        if let Some(z) = raw {
            if passes || !held {
                self.push_recent(z);
            } else {
                // Held: the window starts afresh. Its observations from before the merge, and
                // the merged modes it took, say nothing of where the object is when alone again.
                self.recent.clear();
            }
        }
        match (predicted, zo) {
            (None, None) => {}
            (None, Some(zo)) => {
                self.z = Some(zo);
                self.coasted = 0;
                self.seen_alone |= moving;
            }
            (Some(z), Some(zo)) if passes => {
                // With no velocity `z` is the state itself: eq. 7 exactly.
                self.z = Some(self.cfg.smoothing * z + (1.0 - self.cfg.smoothing) * zo);
                if moving {
                    self.v += self.cfg.velocity_gain * (zo - z);
                }
                self.coasted = 0;
                self.rejected.clear();
                self.seen_alone |= moving;
            }
            // No observation, or one gated out: the state follows the prediction.
            (Some(z), zo) => {
                self.z = Some(z);
                self.coasted = self.coasted.saturating_add(1);
                match zo {
                    // Re-initialisation needs consecutive rejections of the object alone.
                    Some(_) if held => self.rejected.clear(),
                    Some(zo) => {
                        // Keep only rejected observations that agree with each other.
                        if let Some(&last) = self.rejected.last() {
                            if (last - zo).abs() > self.cfg.gate * last {
                                self.rejected.clear();
                            }
                        }
                        self.rejected.push(zo);
                        if self.rejected.len() as u32 >= self.cfg.reinit_after.max(1) {
                            let mean =
                                self.rejected.iter().sum::<f64>() / self.rejected.len() as f64;
                            self.z = Some(mean);
                            self.v = 0.0;
                            self.coasted = 0;
                            self.rejected.clear();
                            self.seen_alone = moving;
                        }
                    }
                    None => {}
                }
            }
        }
        self.disparity()
    }

    fn window_len(&self) -> usize {
        self.cfg.window.clamp(1, MAX_WINDOW) as usize
    }

    /// The median (the upper one of an even count) of the window with `zo` added, as
    /// [`Self::push_recent`] would leave it; the window itself is not changed.
    fn median_with(&self, zo: f64) -> f64 {
        let n = self.window_len();
        let kept = self.recent.len().min(n - 1);
        let mut sorted = [0.0; MAX_WINDOW as usize];
        let sorted = &mut sorted[..kept + 1];
        for (s, z) in sorted
            .iter_mut()
            .zip(self.recent.iter().skip(self.recent.len() - kept))
        {
            *s = *z;
        }
        sorted[kept] = zo;
        sorted.sort_unstable_by(f64::total_cmp);
        sorted[sorted.len() / 2]
    }

    /// Adds an observation to the window, dropping the oldest beyond its length.
    fn push_recent(&mut self, zo: f64) {
        let n = self.window_len();
        self.recent.push_back(zo);
        while self.recent.len() > n {
            self.recent.pop_front();
        }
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
            velocity_gain: 0.0,
            ..DisparityTrackerConfig::default()
        }
    }

    /// A person walking towards the cameras at constant speed (depth ∝ `1/(d_max − d)`),
    /// observed exactly except in frames `gap`: the worst error inside the gap.
    fn worst_in_gap(cfg: DisparityTrackerConfig, gap: std::ops::Range<usize>) -> f64 {
        let d_max = -2.0;
        let truth = |i: usize| d_max - 1.0 / (0.2 - 0.002 * i as f64);
        let mut t = DisparityTracker::new(d_max, cfg);
        let mut worst: f64 = 0.0;
        for i in 0..gap.end {
            let d = t.update((!gap.contains(&i)).then(|| truth(i))).unwrap();
            if gap.contains(&i) {
                worst = worst.max((d - truth(i)).abs());
            }
        }
        worst
    }

    /// A track at −7 px alone, then `merged` frames merged with another whose blob's mode
    /// reads `mode`: the disparity at the end of the merge.
    fn after_merge(ratio: f64, mode: f64, merged: usize) -> f64 {
        let cfg = DisparityTrackerConfig {
            merged_gate_ratio: ratio,
            ..DisparityTrackerConfig::default()
        };
        let mut t = DisparityTracker::new(0.0, cfg);
        for _ in 0..10 {
            t.update(Some(-7.0));
        }
        let mut d = None;
        for _ in 0..merged {
            d = t.update_moving(Some(mode), false);
        }
        d.unwrap()
    }

    #[test]
    fn a_merged_object_holds_against_a_mode_the_full_gate_would_pass() {
        // −8.3 px lies inside the full gate (|Δz| = 0.022 against 0.25 · z = 0.036), and
        // outside 0.3 of it.
        assert!(
            (after_merge(1.0, -8.3, 12) + 8.3).abs() < 0.05,
            "the full gate follows it"
        );
        assert_eq!(after_merge(0.3, -8.3, 12), -7.0, "the merged gate holds");
        // Far outside every gate: alone, four agreeing rejections re-initialise the state;
        // merged, none counts.
        assert!((after_merge(1.0, -12.0, 10) + 12.0).abs() < 1e-9);
        assert_eq!(after_merge(0.3, -12.0, 10), -7.0);
        // Within the merged gate an observation is still taken.
        let near = after_merge(0.3, -7.2, 12);
        assert!(near < -7.15 && near > -7.2 - 1e-9, "{near}");
    }

    #[test]
    fn a_state_only_merged_observations_set_is_not_held() {
        // Started inside a merged blob (a person who entered beside another): its modes must
        // still refine it, under the full gate.
        let mut t = DisparityTracker::new(0.0, DisparityTrackerConfig::default());
        t.update_moving(Some(-7.0), false);
        let mut d = None;
        for _ in 0..12 {
            d = t.update_moving(Some(-8.3), false);
        }
        assert!((d.unwrap() + 8.3).abs() < 0.05, "{d:?}");
    }

    #[test]
    fn a_held_observation_does_not_speak_for_the_object_once_alone() {
        let cfg = DisparityTrackerConfig::default();
        let mut t = DisparityTracker::new(0.0, cfg);
        for _ in 0..10 {
            t.update(Some(-7.0));
        }
        for _ in 0..12 {
            t.update_moving(Some(-8.3), false);
        }
        // The first three merged modes entered the window (its median, still −7, passed the
        // merged gate); the fourth was held, and the window started afresh. The re-
        // initialisation count starts afresh too.
        assert!(t.recent.is_empty() && t.rejected.is_empty());
        // Alone again, at its own disparity: with those modes its median would read −8.3.
        let d = t.update(Some(-7.0)).unwrap();
        assert!((d + 7.0).abs() < 1e-9, "{d}");
    }

    #[test]
    fn a_merged_state_re_initialised_by_lone_observations_is_then_held() {
        let mut t = DisparityTracker::new(0.0, DisparityTrackerConfig::default());
        t.update_moving(Some(-3.0), false);
        // Alone at −7, far outside the gate: four agreeing rejections re-initialise the state.
        for _ in 0..10 {
            t.update(Some(-7.0));
        }
        assert!((t.disparity().unwrap() + 7.0).abs() < 1e-9);
        for _ in 0..12 {
            t.update_moving(Some(-8.3), false);
        }
        assert!((t.disparity().unwrap() + 7.0).abs() < 1e-9, "held");
    }

    #[test]
    fn the_prediction_moves_with_a_person_walking_in_depth() {
        let held = worst_in_gap(
            DisparityTrackerConfig {
                velocity_gain: 0.0,
                ..DisparityTrackerConfig::default()
            },
            60..72,
        );
        let moving = worst_in_gap(DisparityTrackerConfig::default(), 60..72);
        assert!(held > 1.0, "held: {held}");
        assert!(moving < 0.5 * held, "with velocity {moving}, held {held}");
    }

    #[test]
    fn coasting_stops_after_its_frames_and_a_merge_holds_the_velocity() {
        let cfg = DisparityTrackerConfig {
            coast_frames: 3,
            ..DisparityTrackerConfig::default()
        };
        let mut t = DisparityTracker::new(-2.0, cfg);
        for i in 0..40 {
            t.update(Some(-2.0 - 1.0 / (0.2 - 0.002 * i as f64)));
        }
        let coasted: Vec<f64> = (0..6).map(|_| t.update(None).unwrap()).collect();
        assert!(
            coasted[0] != coasted[1] && coasted[1] != coasted[2],
            "{coasted:?}"
        );
        assert_eq!(coasted[3], coasted[5], "{coasted:?}");
        // Merged: neither extrapolated nor changed by the blob's modes.
        let before = t.disparity().unwrap();
        assert_eq!(t.update_moving(None, false).unwrap(), before);
    }

    #[test]
    fn without_velocity_gain_the_state_is_eq_7_bit_for_bit() {
        let (a, gate) = (0.6, 0.25);
        let mut t = DisparityTracker::new(-2.0, paper());
        let mut z: Option<f64> = None;
        for i in 0..50 {
            let obs = (i % 7 != 3).then(|| -30.0 + ((i * 37) % 11) as f64 * 0.3);
            let got = t.update(obs);
            if let Some(d) = obs {
                let zo = 1.0 / (-2.0 - d);
                z = Some(match z {
                    None => zo,
                    Some(z) if (z - zo).abs() <= gate * z => a * z + (1.0 - a) * zo,
                    Some(z) => z,
                });
            }
            assert_eq!(got, z.map(|z| -2.0 - 1.0 / z), "frame {i}");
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
