//! Colour-view detection of the calibration plate (paper §4, Fig. 5c): "a mixture-of-Gaussian
//! classifier is applied to the hue channel of the image to robustly identify all pixels
//! that match the target hue", then the ellipse fit of [`super::disc`].
//!
//! Readings of the paper chosen here (it gives no details):
//! - RGB → HSV; only pixels with saturation ≥ [`ColorDiscConfig::min_saturation`] and value
//!   ≥ [`ColorDiscConfig::min_value`] have a meaningful hue and enter the model.
//! - The mixture is fitted per frame by EM on the 1°-bin hue histogram of those pixels (so
//!   its cost does not depend on the image size), with `K` Gaussian components plus one
//!   uniform component that absorbs hue noise. Hue is circular: each component works on the
//!   differences `wrap(h − μ)` in `(−180°, 180°]`, i.e. on a window unwrapped around its own
//!   mean, which is exact for the σ ≤ 60° we allow.
//! - The target component is anchored at the configured target hue (its mean is held, its σ
//!   and weight are fitted), so that even a small plate keeps its own component next to a
//!   larger object of a similar hue. The target hue is given, or learned by
//!   [`learn_target_hue`] from the first frames: per frame, the component whose pixels form
//!   the largest disc-like blob; over frames, the circular mean of the winners of the frames
//!   where that blob is largest.
//! - A pixel is target-like when the target component has the largest responsibility and
//!   the pixel's hue is within [`ColorDiscConfig::max_sigmas`] σ of its mean.
//!
//! Illumination changes move value and saturation more than hue, which is why the paper
//! classifies on hue; the value/saturation gates only remove pixels whose hue is undefined.

use super::disc::{select_disc, DetectionResult, DiscShapeConfig, Membership, Rejection, Window};
use super::regions;
use crate::{Error, Result};
use image::RgbImage;
use serde::{Deserialize, Serialize};

/// Hue histogram bins per degree is 1.
const HUE_BINS: usize = 360;
/// Bounds on a component's σ, degrees.
const MIN_SIGMA_DEG: f64 = 2.0;
const MAX_SIGMA_DEG: f64 = 60.0;
/// EM stops after this many iterations or when the log-likelihood gains less than this.
const EM_MAX_ITER: usize = 60;
const EM_TOL: f64 = 1e-7;

/// `(h, s, v)` of an RGB pixel: hue in degrees `[0, 360)`, saturation and value in `[0, 1]`.
pub fn rgb_to_hsv(r: u8, g: u8, b: u8) -> (f64, f64, f64) {
    let (r, g, b) = (r as f64 / 255.0, g as f64 / 255.0, b as f64 / 255.0);
    let max = r.max(g).max(b);
    let min = r.min(g).min(b);
    let d = max - min;
    let s = if max > 0.0 { d / max } else { 0.0 };
    if d <= 0.0 {
        return (0.0, s, max);
    }
    let h = if max == r {
        60.0 * ((g - b) / d).rem_euclid(6.0)
    } else if max == g {
        60.0 * ((b - r) / d + 2.0)
    } else {
        60.0 * ((r - g) / d + 4.0)
    };
    (h.rem_euclid(360.0), s, max)
}

/// Signed circular difference `a − b` in `(−180, 180]` degrees.
pub fn hue_diff(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(360.0);
    if d > 180.0 {
        d - 360.0
    } else {
        d
    }
}

/// One Gaussian component on the hue circle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HueComponent {
    pub mean_deg: f64,
    pub sigma_deg: f64,
    pub weight: f64,
}

/// A mixture of Gaussians on the hue circle plus a uniform component.
#[derive(Debug, Clone, PartialEq)]
pub struct HueMixture {
    pub components: Vec<HueComponent>,
    /// Weight of the uniform (noise) component; the weights sum to 1 with it.
    pub uniform_weight: f64,
    /// Number of pixels the model was fitted on.
    pub pixels: usize,
}

fn gauss(d: f64, sigma: f64) -> f64 {
    (-0.5 * (d / sigma).powi(2)).exp() / (sigma * (2.0 * std::f64::consts::PI).sqrt())
}

impl HueMixture {
    /// Density of each component (index `k`, uniform last) at hue `h`, weighted.
    fn weighted_densities(&self, h: f64, out: &mut Vec<f64>) {
        out.clear();
        for c in &self.components {
            out.push(c.weight * gauss(hue_diff(h, c.mean_deg), c.sigma_deg));
        }
        out.push(self.uniform_weight / 360.0);
    }

    /// Index of the component with the largest responsibility at `h` (`None` = uniform).
    pub fn classify(&self, h: f64) -> Option<usize> {
        let mut d = Vec::with_capacity(self.components.len() + 1);
        self.weighted_densities(h, &mut d);
        let (best, _) = d.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1))?;
        (best < self.components.len()).then_some(best)
    }

    /// Fits `k` components by EM to a 360-bin hue histogram (`hist[i]` = pixels with hue in
    /// `[i, i+1)`). Components start at the histogram's largest peaks. With `anchor_hue`,
    /// component 0 sits at that hue and keeps its mean (its σ and weight are fitted): a
    /// small plate next to a larger object of a similar hue would otherwise lose its
    /// component to that object.
    pub fn fit_histogram(hist: &[f64], k: usize, anchor_hue: Option<f64>) -> Result<HueMixture> {
        if hist.len() != HUE_BINS {
            return Err(Error::invalid(
                "hue histogram",
                format!("{} bins, expected {HUE_BINS}", hist.len()),
            ));
        }
        if k == 0 {
            return Err(Error::invalid("hue mixture components", "k = 0"));
        }
        let total: f64 = hist.iter().sum();
        if hist.iter().any(|v| !v.is_finite() || *v < 0.0) {
            return Err(Error::NonFinite("hue histogram".into()));
        }
        if total <= 0.0 {
            return Err(Error::NotEnough {
                what: "coloured pixels for the hue model",
                needed: 1,
                got: 0,
            });
        }
        let mut means = initial_means(hist, k, anchor_hue);
        let kk = means.len();
        let mut comps: Vec<HueComponent> = means
            .drain(..)
            .map(|m| HueComponent {
                mean_deg: m,
                sigma_deg: 8.0,
                weight: 0.9 / kk as f64,
            })
            .collect();
        let mut model = HueMixture {
            components: std::mem::take(&mut comps),
            uniform_weight: 0.1,
            pixels: total as usize,
        };
        let mut dens = Vec::new();
        let mut prev_ll = f64::NEG_INFINITY;
        for _ in 0..EM_MAX_ITER {
            // E and M steps in one pass over the bins.
            let mut sw = vec![0.0; kk + 1];
            let mut sd = vec![0.0; kk];
            let mut sdd = vec![0.0; kk];
            let mut ll = 0.0;
            for (i, &n) in hist.iter().enumerate() {
                if n == 0.0 {
                    continue;
                }
                let h = i as f64 + 0.5;
                model.weighted_densities(h, &mut dens);
                let z: f64 = dens.iter().sum::<f64>().max(1e-300);
                ll += n * z.ln();
                for j in 0..=kk {
                    let r = n * dens[j] / z;
                    sw[j] += r;
                    if j < kk {
                        let d = hue_diff(h, model.components[j].mean_deg);
                        sd[j] += r * d;
                        sdd[j] += r * d * d;
                    }
                }
            }
            for (j, c) in model.components.iter_mut().enumerate() {
                c.weight = sw[j] / total;
                if sw[j] > 1e-9 {
                    let shift = sd[j] / sw[j];
                    // Variance about the new mean; + 1/12 for the 1° bin width.
                    let var = (sdd[j] / sw[j] - shift * shift).max(0.0) + 1.0 / 12.0;
                    let anchored = j == 0 && anchor_hue.is_some();
                    let var = if anchored {
                        sdd[j] / sw[j] + 1.0 / 12.0
                    } else {
                        c.mean_deg = (c.mean_deg + shift).rem_euclid(360.0);
                        var
                    };
                    c.sigma_deg = var.sqrt().clamp(MIN_SIGMA_DEG, MAX_SIGMA_DEG);
                }
            }
            model.uniform_weight = sw[kk] / total;
            if (ll - prev_ll).abs() <= EM_TOL * ll.abs() {
                break;
            }
            prev_ll = ll;
        }
        Ok(model)
    }
}

/// Starting means: the `k` largest local maxima of the (5°-smoothed, circular) histogram, at
/// least 15° apart, plus `seed` (which replaces a peak closer than 15° to it).
fn initial_means(hist: &[f64], k: usize, seed: Option<f64>) -> Vec<f64> {
    let n = hist.len();
    let sm: Vec<f64> = (0..n)
        .map(|i| (0..5).map(|j| hist[(i + n + j - 2) % n]).sum::<f64>())
        .collect();
    let mut peaks: Vec<(f64, f64)> = (0..n)
        .filter(|&i| sm[i] > 0.0 && sm[i] >= sm[(i + n - 1) % n] && sm[i] > sm[(i + 1) % n])
        .map(|i| (i as f64 + 0.5, sm[i]))
        .collect();
    peaks.sort_by(|a, b| b.1.total_cmp(&a.1));
    let mut means: Vec<f64> = Vec::new();
    if let Some(s) = seed {
        means.push(s.rem_euclid(360.0));
    }
    for (h, _) in peaks {
        if means.len() >= k.max(1) + seed.is_some() as usize {
            break;
        }
        if means.iter().all(|&m| hue_diff(h, m).abs() >= 15.0) {
            means.push(h);
        }
    }
    // Fill with evenly spread means when there are fewer peaks than components.
    let mut j = 0;
    while means.len() < k {
        let h = (j as f64 * 360.0 / k as f64 + 7.0).rem_euclid(360.0);
        if means.iter().all(|&m| hue_diff(h, m).abs() >= 15.0) {
            means.push(h);
        }
        j += 1;
        if j > 4 * k {
            break;
        }
    }
    means
}

/// Configuration of the colour-view detector.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ColorDiscConfig {
    /// Target hue, degrees; `None` until learned (see [`learn_target_hue`]).
    pub target_hue_deg: Option<f64>,
    /// Largest σ of the target component (anchored at the target hue): a wider one means no
    /// pixels of that hue, only the tails of other hues.
    pub hue_tolerance_deg: f64,
    /// Gaussian components of the mixture (besides the uniform one).
    pub components: usize,
    /// Saturation gate in `[0, 1]`.
    pub min_saturation: f64,
    /// Value (brightness) gate in `[0, 1]`.
    pub min_value: f64,
    /// Largest distance of a target pixel's hue from the target mean, in its σ.
    pub max_sigmas: f64,
    /// Least RGB distance between the plate's interior and its surroundings.
    pub min_contrast: f64,
    pub shape: DiscShapeConfig,
}

impl Default for ColorDiscConfig {
    fn default() -> Self {
        ColorDiscConfig {
            target_hue_deg: None,
            hue_tolerance_deg: 20.0,
            components: 6,
            min_saturation: 0.35,
            min_value: 0.15,
            max_sigmas: 3.0,
            min_contrast: 30.0,
            shape: DiscShapeConfig::default(),
        }
    }
}

/// HSV planes of an image and the hue histogram of its gated pixels.
struct HsvFrame {
    hue: Vec<f32>,
    gated: Vec<bool>,
    hist: Vec<f64>,
}

fn hsv_frame(img: &RgbImage, cfg: &ColorDiscConfig) -> HsvFrame {
    let n = (img.width() * img.height()) as usize;
    let mut hue = Vec::with_capacity(n);
    let mut gated = Vec::with_capacity(n);
    let mut hist = vec![0.0; HUE_BINS];
    for p in img.pixels() {
        let (h, s, v) = rgb_to_hsv(p[0], p[1], p[2]);
        let ok = s >= cfg.min_saturation && v >= cfg.min_value;
        if ok {
            hist[(h as usize).min(HUE_BINS - 1)] += 1.0;
        }
        hue.push(h as f32);
        gated.push(ok);
    }
    HsvFrame { hue, gated, hist }
}

/// Target-like mask (0/1) of a frame for component `t` of `model`.
fn target_mask(f: &HsvFrame, model: &HueMixture, t: usize, max_sigmas: f64) -> Vec<u8> {
    let c = model.components[t];
    // Classify once per hue bin (the classifier depends on hue only).
    let lut: Vec<bool> = (0..HUE_BINS * 4)
        .map(|i| {
            let h = (i as f64 + 0.5) / 4.0;
            model.classify(h) == Some(t)
                && hue_diff(h, c.mean_deg).abs() <= max_sigmas * c.sigma_deg
        })
        .collect();
    f.hue
        .iter()
        .zip(&f.gated)
        .map(|(&h, &g)| (g && lut[((h * 4.0) as usize).min(HUE_BINS * 4 - 1)]) as u8)
        .collect()
}

/// Projects each window pixel on the background→target colour axis (see [`super::disc`]).
fn color_membership(
    img: &RgbImage,
    win: &Window,
    min_contrast: f64,
) -> std::result::Result<Membership, String> {
    let w = img.width() as usize;
    let raw = img.as_raw();
    let ww = win.b.width();
    let px = |i: usize| {
        let o = 3 * ((win.b.y0 + i / ww) * w + win.b.x0 + i % ww);
        [raw[o] as f32, raw[o + 1] as f32, raw[o + 2] as f32]
    };
    let channel_median = |sel: &[u8]| -> Option<[f32; 3]> {
        let mut out = [0f32; 3];
        for (ch, o) in out.iter_mut().enumerate() {
            let mut v: Vec<f32> = (0..win.len())
                .filter(|&i| sel[i] != 0)
                .map(|i| px(i)[ch])
                .collect();
            *o = super::disc::median(&mut v)?;
        }
        Some(out)
    };
    let bg = channel_median(&win.ring).ok_or("no background around the region")?;
    let fg = channel_median(&win.interior).ok_or("empty region")?;
    let dir = [fg[0] - bg[0], fg[1] - bg[1], fg[2] - bg[2]];
    let n2 = dir.iter().map(|d| d * d).sum::<f32>();
    let contrast = (n2 as f64).sqrt();
    if contrast < min_contrast {
        return Err(format!(
            "colour contrast {contrast:.0} below {min_contrast:.0}"
        ));
    }
    let m = (0..win.len())
        .map(|i| {
            let c = px(i);
            ((c[0] - bg[0]) * dir[0] + (c[1] - bg[1]) * dir[1] + (c[2] - bg[2]) * dir[2]) / n2
        })
        .collect();
    // No leak test: the component is already a connected region of the target hue, while
    // the projection on one colour axis can exceed 0.5 on unrelated bright background.
    Ok(Membership {
        m,
        contrast,
        rank: contrast,
        check_leak: false,
    })
}

/// Detects the plate in one colour frame, `cfg.target_hue_deg` being required. `Err` only
/// for unusable input or configuration; a frame without a usable target is `Ok(Err(..))`.
pub fn detect_color_disc(img: &RgbImage, cfg: &ColorDiscConfig) -> Result<DetectionResult> {
    let target = cfg.target_hue_deg.ok_or_else(|| {
        Error::invalid(
            "colour target hue",
            "not set (configure it or learn it first)",
        )
    })?;
    if !target.is_finite() {
        return Err(Error::NonFinite("colour target hue".into()));
    }
    let (w, h) = (img.width() as usize, img.height() as usize);
    if w < 8 || h < 8 {
        return Err(Error::invalid(
            "colour frame",
            format!("{w}x{h} (need >= 8x8)"),
        ));
    }
    let f = hsv_frame(img, cfg);
    let model = match HueMixture::fit_histogram(&f.hist, cfg.components, Some(target)) {
        Ok(m) => m,
        Err(_) => return Ok(Err(Rejection::NoTarget)), // no coloured pixel at all
    };
    // Component 0 is the one anchored at the target hue.
    let c = model.components[0];
    if c.weight * (model.pixels as f64) < cfg.shape.min_area_px as f64
        || c.sigma_deg > cfg.hue_tolerance_deg
    {
        return Ok(Err(Rejection::NoTarget));
    }
    Ok(detect_with_component(img, &f, &model, 0, cfg))
}

fn detect_with_component(
    img: &RgbImage,
    f: &HsvFrame,
    model: &HueMixture,
    t: usize,
    cfg: &ColorDiscConfig,
) -> DetectionResult {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let mask = regions::open_close(&target_mask(f, model, t, cfg.max_sigmas), w, h);
    let (labels, comps) = regions::label(&mask, w, h);
    select_disc(&labels, &comps, w, h, &cfg.shape, |win| {
        color_membership(img, win, cfg.min_contrast)
    })
}

/// Per-frame outcome of hue learning: the hue of the component whose pixels form the largest
/// disc-like blob, with that blob's area.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HueVote {
    pub frame: usize,
    pub hue_deg: f64,
    pub area_px: f64,
}

/// Learns the target hue from `frames` (typically the first few of the calibration video):
/// in each frame, every mixture component is tried as the target and the one whose pixels
/// form the largest disc-like blob votes; the result is the circular mean of the votes of
/// the `top` frames with the largest blobs. Errors when no frame shows a disc-like blob.
pub fn learn_target_hue(
    frames: &[&RgbImage],
    top: usize,
    cfg: &ColorDiscConfig,
) -> Result<(f64, Vec<HueVote>)> {
    let mut votes = Vec::new();
    for (i, img) in frames.iter().enumerate() {
        let f = hsv_frame(img, cfg);
        let Ok(model) = HueMixture::fit_histogram(&f.hist, cfg.components, None) else {
            continue;
        };
        let mut best: Option<HueVote> = None;
        for t in 0..model.components.len() {
            if model.components[t].weight * (model.pixels as f64) < cfg.shape.min_area_px as f64 {
                continue;
            }
            // Ambiguity does not matter here: only "is there a disc of this hue".
            let shape = DiscShapeConfig {
                ambiguity_ratio: f64::INFINITY,
                ..cfg.shape.clone()
            };
            let c = ColorDiscConfig {
                shape,
                ..cfg.clone()
            };
            if let Ok(d) = detect_with_component(img, &f, &model, t, &c) {
                if best.is_none_or(|b| d.area_px > b.area_px) {
                    best = Some(HueVote {
                        frame: i,
                        hue_deg: model.components[t].mean_deg,
                        area_px: d.area_px,
                    });
                }
            }
        }
        votes.extend(best);
    }
    if votes.is_empty() {
        return Err(Error::NotEnough {
            what: "frames showing a disc-like blob of one hue",
            needed: 1,
            got: 0,
        });
    }
    let mut ranked = votes.clone();
    ranked.sort_by(|a, b| b.area_px.total_cmp(&a.area_px));
    ranked.truncate(top.max(1));
    let (s, c) = ranked.iter().fold((0.0, 0.0), |(s, c), v| {
        let (vs, vc) = v.hue_deg.to_radians().sin_cos();
        (s + vs, c + vc)
    });
    Ok((s.atan2(c).to_degrees().rem_euclid(360.0), votes))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use image::Rgb;

    #[test]
    fn hsv_of_primaries_and_grey() {
        assert_eq!(rgb_to_hsv(255, 0, 0), (0.0, 1.0, 1.0));
        let (h, s, _) = rgb_to_hsv(0, 255, 0);
        assert!((h - 120.0).abs() < 1e-9 && s == 1.0);
        assert!((rgb_to_hsv(0, 0, 255).0 - 240.0).abs() < 1e-9);
        assert!((rgb_to_hsv(255, 0, 128).0 - 329.88).abs() < 0.1);
        assert_eq!(rgb_to_hsv(90, 90, 90).1, 0.0);
        assert_eq!(hue_diff(350.0, 10.0), -20.0);
        assert_eq!(hue_diff(10.0, 350.0), 20.0);
    }

    #[test]
    fn em_recovers_components_across_the_wrap() {
        let mut rng = Rng::new(1);
        let mut hist = vec![0.0; 360];
        for (mu, sd, n) in [(355.0, 4.0, 3000), (120.0, 6.0, 5000), (220.0, 3.0, 200)] {
            for _ in 0..n {
                let h: f64 = (mu + sd * rng.normal()).rem_euclid(360.0);
                hist[h as usize % 360] += 1.0;
            }
        }
        for _ in 0..500 {
            hist[rng.below(360)] += 1.0;
        }
        let m = HueMixture::fit_histogram(&hist, 3, None).unwrap();
        for (mu, sd) in [(355.0, 4.0), (120.0, 6.0), (220.0, 3.0)] {
            let c = m
                .components
                .iter()
                .min_by(|a, b| {
                    hue_diff(a.mean_deg, mu)
                        .abs()
                        .total_cmp(&hue_diff(b.mean_deg, mu).abs())
                })
                .unwrap();
            assert!(hue_diff(c.mean_deg, mu).abs() < 1.0, "{mu}: {c:?}");
            assert!((c.sigma_deg - sd).abs() < 1.0, "{mu}: {c:?}");
        }
        assert!(m.classify(357.0).is_some() && m.classify(2.0) == m.classify(352.0));
    }

    fn scene(w: u32, h: u32, discs: &[(f64, f64, f64, [u8; 3])], seed: u64) -> RgbImage {
        let mut rng = Rng::new(seed);
        RgbImage::from_fn(w, h, |x, y| {
            // Greyish-beige background with a gradient, and a blue patch.
            let mut c = [120.0 + 0.1 * x as f64, 110.0 + 0.05 * y as f64, 95.0];
            if x < 20 && y < 30 {
                c = [40.0, 60.0, 190.0];
            }
            for &(cx, cy, r, col) in discs {
                let mut cov = 0.0;
                for sy in 0..4 {
                    for sx in 0..4 {
                        let px = x as f64 + (sx as f64 + 0.5) / 4.0 - 0.5 - cx;
                        let py = y as f64 + (sy as f64 + 0.5) / 4.0 - 0.5 - cy;
                        if px * px + py * py <= r * r {
                            cov += 1.0 / 16.0;
                        }
                    }
                }
                for k in 0..3 {
                    c[k] += cov * (col[k] as f64 - c[k]);
                }
            }
            Rgb(c.map(|v| (v + 2.0 * rng.normal()).round().clamp(0.0, 255.0) as u8))
        })
    }

    #[test]
    fn magenta_disc_found_and_hue_learned() {
        let magenta = [220, 30, 160];
        let img = scene(160, 120, &[(90.3, 60.6, 11.0, magenta)], 2);
        let (hue, votes) = learn_target_hue(&[&img], 1, &ColorDiscConfig::default()).unwrap();
        let true_hue = rgb_to_hsv(220, 30, 160).0;
        assert!(
            hue_diff(hue, true_hue).abs() < 3.0,
            "learned {hue}, votes {votes:?}"
        );
        let cfg = ColorDiscConfig {
            target_hue_deg: Some(hue),
            ..Default::default()
        };
        let d = detect_color_disc(&img, &cfg).unwrap().unwrap();
        assert!((d.center.0 - 90.3).hypot(d.center.1 - 60.6) < 0.1, "{d:?}");
        // A configured hue far from any disc: no target.
        let cfg_green = ColorDiscConfig {
            target_hue_deg: Some(100.0),
            ..Default::default()
        };
        assert_eq!(
            detect_color_disc(&img, &cfg_green).unwrap(),
            Err(Rejection::NoTarget)
        );
    }

    #[test]
    fn two_magenta_discs_are_ambiguous_and_missing_hue_is_an_error() {
        let magenta = [220, 30, 160];
        let img = scene(
            160,
            120,
            &[(50.0, 60.0, 9.0, magenta), (110.0, 60.0, 10.0, magenta)],
            3,
        );
        let cfg = ColorDiscConfig {
            target_hue_deg: Some(rgb_to_hsv(220, 30, 160).0),
            ..Default::default()
        };
        assert!(matches!(
            detect_color_disc(&img, &cfg).unwrap(),
            Err(Rejection::SeveralCandidates { count: 2 })
        ));
        assert!(detect_color_disc(&img, &ColorDiscConfig::default()).is_err());
    }
}
