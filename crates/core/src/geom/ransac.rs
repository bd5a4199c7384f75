//! The RANSAC outlier rejection that paper §4 runs before estimating the fundamental matrix
//! ("A RANSAC algorithm is first performed to remove outliers"), shared by the homography
//! and fundamental-matrix estimators.
//!
//! The paper names RANSAC without details; the reading chosen here is the standard one
//! (Hartley & Zisserman §4.7.1) with two common improvements that change no interface:
//! hypotheses are scored MSAC-style (sum of residuals² truncated at the threshold², which
//! picks the more accurate of two hypotheses with equal inlier counts), and the iteration
//! count adapts to the best inlier ratio seen so far, `N = log(1 − p) / log(1 − wˢ)`, capped at
//! `max_iterations`. All sampling uses [`crate::rng::Rng`] seeded from the config, so a fit
//! is reproducible bit for bit.

use crate::rng::Rng;

/// RANSAC settings. `Default` is 1 px, 99.9 % confidence, at most 5000 samples, seed 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RansacConfig {
    /// Inlier threshold on the model's residual in pixels (transfer error for homographies,
    /// Sampson distance for fundamental matrices).
    pub threshold_px: f64,
    /// Probability of drawing at least one all-inlier sample, used to stop early.
    pub confidence: f64,
    /// Upper bound on the number of samples drawn.
    pub max_iterations: usize,
    /// Seed of the sampler.
    pub seed: u64,
}

impl Default for RansacConfig {
    fn default() -> Self {
        RansacConfig {
            threshold_px: 1.0,
            confidence: 0.999,
            max_iterations: 5000,
            seed: 0,
        }
    }
}

impl RansacConfig {
    pub(crate) fn validate(&self) -> crate::Result<()> {
        if !(self.threshold_px.is_finite() && self.threshold_px > 0.0) {
            return Err(crate::Error::invalid(
                "RANSAC threshold_px",
                format!("{} is not a positive number", self.threshold_px),
            ));
        }
        if !(self.confidence > 0.0 && self.confidence < 1.0) {
            return Err(crate::Error::invalid(
                "RANSAC confidence",
                format!("{} is not in (0, 1)", self.confidence),
            ));
        }
        if self.max_iterations == 0 {
            return Err(crate::Error::invalid(
                "RANSAC max_iterations",
                "must be >= 1",
            ));
        }
        Ok(())
    }
}

/// A robust fit: the model (re-fitted on its inliers), which inputs are inliers under it, and
/// how many random samples were drawn.
#[derive(Debug, Clone, PartialEq)]
pub struct RansacFit<M> {
    pub model: M,
    pub inliers: Vec<bool>,
    pub iterations: usize,
}

impl<M> RansacFit<M> {
    pub fn inlier_count(&self) -> usize {
        self.inliers.iter().filter(|&&b| b).count()
    }
}

/// Samples needed so that, with inlier ratio `w`, one of them is outlier-free with
/// probability `confidence`.
pub(crate) fn adaptive_iterations(w: f64, sample_size: usize, confidence: f64) -> usize {
    let ws = w.clamp(0.0, 1.0).powi(sample_size as i32);
    if ws >= 1.0 - 1e-12 {
        return 1;
    }
    if ws <= 0.0 {
        return usize::MAX;
    }
    let n = (1.0 - confidence).ln() / (1.0 - ws).ln();
    if n.is_finite() && n < 1e12 {
        n.ceil().max(1.0) as usize
    } else {
        usize::MAX
    }
}

/// The best hypothesis found by [`run`].
pub(crate) struct Best<M> {
    pub model: M,
    pub inliers: Vec<bool>,
    pub iterations: usize,
}

/// MSAC cost of a model over `n` data: `Σ min(r², t²)`.
pub(crate) fn msac_cost<M>(m: &M, n: usize, t: f64, residual: &impl Fn(&M, usize) -> f64) -> f64 {
    let t2 = t * t;
    (0..n)
        .map(|i| {
            let r = residual(m, i);
            if r.is_finite() {
                (r * r).min(t2)
            } else {
                t2
            }
        })
        .sum()
}

/// Rounds of local optimisation tried on each new best hypothesis.
const LO_ROUNDS: usize = 4;

/// Generic MSAC loop over `n` data. `fit` turns a minimal sample of indices into a model
/// (`None` for a degenerate sample); `residual` gives a datum's residual in pixels;
/// `local_opt` (LO-RANSAC, Chum et al. 2003) improves a new best hypothesis, typically by a
/// least-squares re-fit on its inliers, and is kept only while it lowers the MSAC cost: minimal
/// samples of noisy data are individually poor, and without it the search settles on a
/// hypothesis that trades a few true inliers for outliers.
pub(crate) fn run<M>(
    n: usize,
    sample_size: usize,
    cfg: &RansacConfig,
    mut fit: impl FnMut(&[usize]) -> Option<M>,
    residual: impl Fn(&M, usize) -> f64,
    mut local_opt: impl FnMut(&M, &[bool]) -> Option<M>,
) -> Option<Best<M>> {
    let mut rng = Rng::new(cfg.seed);
    let t2 = cfg.threshold_px * cfg.threshold_px;
    let mut sample = Vec::with_capacity(sample_size);
    let mut best: Option<(M, f64)> = None;
    // LO is triggered by a sample that beats the best *raw* sample so far (Chum et al.):
    // comparing raw samples against locally optimised models would almost never trigger it.
    let mut best_raw = f64::INFINITY;
    let mut needed = cfg.max_iterations;
    let mut it = 0;
    while it < needed.min(cfg.max_iterations) {
        it += 1;
        rng.sample_distinct(n, sample_size, &mut sample);
        let Some(model) = fit(&sample) else { continue };
        let mut cost = 0.0;
        for i in 0..n {
            let r = residual(&model, i);
            let r2 = if r.is_finite() { r * r } else { f64::INFINITY };
            cost += r2.min(t2);
            if cost >= best_raw {
                break; // cannot beat the best any more
            }
        }
        if cost < best_raw {
            best_raw = cost;
            let (mut model, mut cost) = (model, cost);
            for _ in 0..LO_ROUNDS {
                let inl: Vec<bool> = (0..n)
                    .map(|i| residual(&model, i) < cfg.threshold_px)
                    .collect();
                let Some(m2) = local_opt(&model, &inl) else {
                    break;
                };
                let c2 = msac_cost(&m2, n, cfg.threshold_px, &residual);
                if c2 < cost {
                    model = m2;
                    cost = c2;
                } else {
                    break;
                }
            }
            if cost < best.as_ref().map_or(f64::INFINITY, |b| b.1) {
                let count = (0..n)
                    .filter(|&i| residual(&model, i) < cfg.threshold_px)
                    .count();
                let w = count as f64 / n as f64;
                needed = adaptive_iterations(w, sample_size, cfg.confidence);
                best = Some((model, cost));
            }
        }
    }
    let (model, _) = best?;
    let inliers = (0..n)
        .map(|i| residual(&model, i) < cfg.threshold_px)
        .collect();
    Some(Best {
        model,
        inliers,
        iterations: it,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn adaptive_count_matches_formula() {
        // 8-point samples at 70 % inliers, 99.9 %: about 117 samples.
        let n = adaptive_iterations(0.7, 8, 0.999);
        assert!((110..=125).contains(&n), "{n}");
        assert_eq!(adaptive_iterations(1.0, 8, 0.999), 1);
        assert_eq!(adaptive_iterations(0.0, 8, 0.999), usize::MAX);
    }

    #[test]
    fn fits_a_line_through_outliers_reproducibly() {
        // 1-D "model": a constant; 70 inliers at 5 +- 0.1, 30 outliers far away.
        let mut rng = Rng::new(3);
        let data: Vec<f64> = (0..100)
            .map(|i| {
                if i % 10 < 7 {
                    5.0 + 0.1 * rng.normal()
                } else {
                    rng.range(-100.0, 100.0)
                }
            })
            .collect();
        let cfg = RansacConfig::default();
        let go = || {
            run(
                data.len(),
                1,
                &cfg,
                |s| Some(data[s[0]]),
                |m, i| (data[i] - m).abs(),
                |_, inl| {
                    let sel: Vec<f64> = (0..data.len())
                        .filter(|&i| inl[i])
                        .map(|i| data[i])
                        .collect();
                    (!sel.is_empty()).then(|| sel.iter().sum::<f64>() / sel.len() as f64)
                },
            )
            .unwrap()
        };
        let a = go();
        let b = go();
        assert!((a.model - 5.0).abs() < 0.05, "{}", a.model);
        assert_eq!(a.inliers, b.inliers);
        assert_eq!(a.model, b.model);
        assert!(a.inliers.iter().filter(|&&x| x).count() >= 68);
    }
}
