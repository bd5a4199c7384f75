//! Calibration from point correspondences (paper §4, with the §3.2 lens model): input checks,
//! RANSAC fundamental matrix, joint Levenberg–Marquardt refinement of F and per-camera radial
//! distortion ([`super::refine`]), Hartley rectification of the undistorted inliers with its
//! disparity range, and the global warping homography of the image-warping baseline. Also the
//! scoring of a calibration on correspondences: the distance from each raw thermal point to the
//! epipolar *curve* of its raw colour point under the full model.
//!
//! Distortion model choice ([`DistortionModel::Auto`], the default): the paper gives the model
//! but not how many terms to fit. Each camera is fitted with no distortion or with k1, and the
//! combination is chosen by 5-fold cross-validation on contiguous blocks of the inliers (files
//! of board corners list a frame's corners together, so a block is roughly a set of unseen
//! frames), keeping the simpler model unless the held-out median improves by
//! [`AUTO_MIN_GAIN`]; below [`CV_MIN_INLIERS`] inliers it fits none. k2 is available on
//! request (`K1K2`) but never chosen automatically: on the real ZED/Lepton rig it over-fits.
//! With 30 points of a synthetic rig that distorts, `Auto` fits distortion in 20 of 20 draws,
//! and the held-out error is at most 0.44 of the distortion-free model's. With 24 or 30
//! points of a pinhole rig it fits a distortion the rig lacks in 7 or 9 of 20 draws: held-out
//! error median 1.00 of the distortion-free model's, mean 1.03, worst 1.22
//! (`auto_with_few_points_fits_the_distortion_a_rig_has`).
//!
//! Measured (tests in `points_tests.rs`): real ZED/Lepton corners, calibrate on even frames /
//! score odd: held-out median 0.517 px (odd -> even 0.410; random half splits 0.45–0.47), the
//! issue's 0.30 px bar is NOT met. Fitted to all 50 frames and scored on those same points the
//! median is still 0.424, so no split of these frames can reach 0.30 with F + radial
//! distortion: the frames disagree with any one epipolar geometry by per-frame offsets of
//! ~±0.5 px (hand-held board; most likely a capture-time offset between the cameras).
//! Synthetic rig with k1 on both cameras: held-out median at the noise floor (0.101–0.115 vs
//! 0.106 with the true model; 0.396 without distortion). LITIV RGB/NIR, 4-fold: 1.08 px.

use super::model::{Calibration, CalibrationQuality};
use super::refine::{refine_joint, JointFit, LensParam, RawPair};
use crate::geom::{
    fundamental_ransac, homography_ransac, rectify_uncalibrated, Correspondence, Fundamental, Pt,
    RadialDistortion, RansacConfig, RectifyConfig,
};
use crate::{Error, Pair, Result};
use nalgebra::{Matrix3, Vector3};

/// Smallest relative improvement of the cross-validated median that justifies a more complex
/// distortion model under [`DistortionModel::Auto`].
pub const AUTO_MIN_GAIN: f64 = 0.02;
/// Folds of the model-choice cross-validation.
const CV_FOLDS: usize = 5;
/// Below this many inliers `Auto` does not cross-validate and fits no distortion. At 24 each
/// fold holds out at least 4 points and fits F and two k1 (9 parameters) to at least 19. It
/// was 60, which left a short disc video (31 points, `thermovis demo --preset stress`) without
/// the thermal distortion the rig has: fused FNR 2.91 % against 2.00 % with it. The price is
/// an occasional needless k1 on a pinhole rig (module docs).
const CV_MIN_INLIERS: usize = 24;
/// Gauss–Newton iterations for the distance to an epipolar curve.
const CURVE_ITERATIONS: usize = 30;

/// Radial distortion fitted for one camera.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DistortionModel {
    /// No distortion (plain pinhole).
    None,
    /// `k1` only.
    K1,
    /// `k1` and `k2`.
    K1K2,
    /// Chosen from `None` and `K1` by cross-validation (see the module docs).
    Auto,
}

impl DistortionModel {
    fn candidates(self) -> &'static [usize] {
        match self {
            DistortionModel::None => &[0],
            DistortionModel::K1 => &[1],
            DistortionModel::K1K2 => &[2],
            DistortionModel::Auto => &[0, 1],
        }
    }
}

/// Settings of [`calibrate_points`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointCalibrationConfig {
    pub ransac: RansacConfig,
    pub rectify: RectifyConfig,
    /// Distortion fitted per camera.
    pub distortion: Pair<DistortionModel>,
    /// Fewest correspondences accepted (never fewer than 8).
    pub min_points: usize,
}

impl Default for PointCalibrationConfig {
    fn default() -> Self {
        PointCalibrationConfig {
            ransac: RansacConfig::default(),
            rectify: RectifyConfig::default(),
            distortion: Pair::new(DistortionModel::Auto, DistortionModel::Auto),
            min_points: 8,
        }
    }
}

/// How the calibration fits its own correspondences.
#[derive(Debug, Clone, PartialEq)]
pub struct PointCalibrationReport {
    pub points: usize,
    pub inliers: usize,
    /// Over the inliers, full model (curve distance, thermal px).
    pub rms_epipolar_px: f64,
    pub median_epipolar_px: f64,
    /// Number of radial coefficients fitted (colour, thermal).
    pub distortion_terms: Pair<usize>,
    /// Cross-validated median |Sampson| (raw px) of each candidate tried, `(colour terms,
    /// thermal terms, median)`; empty when no choice was made.
    pub model_selection: Vec<(usize, usize, f64)>,
}

/// Median, mean and 90th percentile of epipolar distances.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpipolarSummary {
    pub points: usize,
    pub median: f64,
    pub mean: f64,
    pub p90: f64,
}

impl EpipolarSummary {
    /// Summary of the finite values of `errors` (`points` counts all of them).
    pub fn from_errors(errors: &[f64]) -> Self {
        let mut v: Vec<f64> = errors.iter().copied().filter(|e| e.is_finite()).collect();
        v.sort_by(f64::total_cmp);
        let q = |f: f64| {
            if v.is_empty() {
                f64::NAN
            } else {
                v[((v.len() - 1) as f64 * f).round() as usize]
            }
        };
        EpipolarSummary {
            points: errors.len(),
            median: q(0.5),
            mean: if v.is_empty() {
                f64::NAN
            } else {
                v.iter().sum::<f64>() / v.len() as f64
            },
            p90: q(0.9),
        }
    }
}

/// Same as [`EpipolarSummary::from_errors`].
pub fn summarize(errors: &[f64]) -> EpipolarSummary {
    EpipolarSummary::from_errors(errors)
}

fn check_input(
    points: &[Correspondence],
    color_size: [u32; 2],
    thermal_size: [u32; 2],
    min: usize,
) -> Result<()> {
    for (what, s) in [
        ("colour image size", color_size),
        ("thermal image size", thermal_size),
    ] {
        if s[0] == 0 || s[1] == 0 {
            return Err(Error::invalid(what, format!("{}x{} is empty", s[0], s[1])));
        }
    }
    let need = min.max(8);
    if points.len() < need {
        return Err(Error::NotEnough {
            what: "correspondences",
            needed: need,
            got: points.len(),
        });
    }
    check_inside(points, color_size, thermal_size)
}

/// Every point finite and inside its image (pixel centres at integers, edges at −½ and
/// size − ½).
fn check_inside(
    points: &[Correspondence],
    color_size: [u32; 2],
    thermal_size: [u32; 2],
) -> Result<()> {
    for (i, p) in points.iter().enumerate() {
        if !p.is_finite() {
            return Err(Error::NonFinite(format!(
                "correspondence {i} ({}, {}) -> ({}, {})",
                p.color.x, p.color.y, p.thermal.x, p.thermal.y
            )));
        }
        let inside = |x: f64, y: f64, s: [u32; 2]| {
            x >= -0.5 && y >= -0.5 && x <= s[0] as f64 - 0.5 && y <= s[1] as f64 - 0.5
        };
        for (name, x, y, s) in [
            ("colour", p.color.x, p.color.y, color_size),
            ("thermal", p.thermal.x, p.thermal.y, thermal_size),
        ] {
            if !inside(x, y, s) {
                return Err(Error::invalid(
                    format!("correspondence {i}"),
                    format!(
                        "{name} point ({x}, {y}) lies outside the {}x{} image",
                        s[0], s[1]
                    ),
                ));
            }
        }
    }
    Ok(())
}

fn raw_pairs(points: &[Correspondence]) -> Vec<RawPair> {
    points
        .iter()
        .map(|c| ((c.color.x, c.color.y), (c.thermal.x, c.thermal.y)))
        .collect()
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::INFINITY;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Cross-validated median |residual| of one model on contiguous blocks of `pairs`.
fn cross_validate(f0: &Matrix3<f64>, pairs: &[RawPair], lens: (LensParam, LensParam)) -> f64 {
    let n = pairs.len();
    let mut held = Vec::with_capacity(n);
    for fold in 0..CV_FOLDS {
        let (lo, hi) = (fold * n / CV_FOLDS, (fold + 1) * n / CV_FOLDS);
        let train: Vec<RawPair> = pairs[..lo].iter().chain(&pairs[hi..]).copied().collect();
        match refine_joint(f0, &train, lens) {
            Some(fit) => held.extend(pairs[lo..hi].iter().map(|p| fit.residual(p).abs())),
            None => return f64::INFINITY,
        }
    }
    median(held)
}

/// Calibrates the rig from raw-pixel correspondences: validation, RANSAC F, joint refinement
/// of F with the distortion `cfg.distortion` asks for, rectification of the undistorted
/// inliers and their disparity range.
///
/// Errors: `NotEnough` below 8 (or `cfg.min_points`) points, `NonFinite` / `Invalid` naming the
/// first bad point, `Degenerate` for collinear points or points that all fit one homography
/// (a plane, or no baseline), and the rectification's own errors.
pub fn calibrate_points(
    points: &[Correspondence],
    color_size: [u32; 2],
    thermal_size: [u32; 2],
    cfg: &PointCalibrationConfig,
) -> Result<(Calibration, PointCalibrationReport)> {
    check_input(points, color_size, thermal_size, cfg.min_points)?;
    let fit = fundamental_ransac(points, &cfg.ransac)?;
    let f0 = fit.model.normalized().0;
    let all = raw_pairs(points);
    let mut inlier_mask = fit.inliers.clone();
    let select = |mask: &[bool]| -> Vec<RawPair> {
        all.iter()
            .zip(mask)
            .filter(|(_, &k)| k)
            .map(|(p, _)| *p)
            .collect()
    };
    let inl = select(&inlier_mask);

    // Model choice.
    let mut combos: Vec<(usize, usize)> = Vec::new();
    for &nc in cfg.distortion.color.candidates() {
        for &nt in cfg.distortion.thermal.candidates() {
            combos.push((nc, nt));
        }
    }
    combos.sort_by_key(|&(a, b)| (a + b, b));
    let lens_of = |nc: usize, nt: usize| {
        (
            LensParam::centred(color_size, nc),
            LensParam::centred(thermal_size, nt),
        )
    };
    let mut selection = Vec::new();
    let (nc, nt) = if combos.len() == 1 || inl.len() < CV_MIN_INLIERS {
        combos[0]
    } else {
        let mut best = (combos[0], f64::INFINITY);
        for &(a, b) in &combos {
            let cv = cross_validate(&f0, &inl, lens_of(a, b));
            selection.push((a, b, cv));
            // A model whose folds cannot be fitted is never chosen (if none can, the simplest
            // stays).
            if cv.is_finite() && (cv < best.1 * (1.0 - AUTO_MIN_GAIN) || !best.1.is_finite()) {
                best = ((a, b), cv);
            }
        }
        best.0
    };
    let lens = lens_of(nc, nt);
    let refit = |pairs: &[RawPair]| -> Result<JointFit> {
        refine_joint(&f0, pairs, lens).ok_or_else(|| {
            Error::degenerate("the joint refinement of F and distortion could not start")
        })
    };
    let mut joint = refit(&inl)?;
    // Re-classify with the full model (distortion can turn RANSAC's edge cases either way)
    // and refit once if the set changed.
    let thr = cfg.ransac.threshold_px;
    let new_mask: Vec<bool> = all.iter().map(|p| joint.residual(p).abs() < thr).collect();
    if new_mask != inlier_mask && new_mask.iter().filter(|&&k| k).count() >= 8 {
        inlier_mask = new_mask;
        joint = refit(&select(&inlier_mask))?;
    }
    let dist = Pair::new(
        lens.0.to_distortion(&joint.k_color),
        lens.1.to_distortion(&joint.k_thermal),
    );
    let inliers: Vec<Correspondence> = points
        .iter()
        .zip(&inlier_mask)
        .filter(|(_, &k)| k)
        .map(|(p, _)| *p)
        .collect();
    let undistorted: Vec<Correspondence> = inliers
        .iter()
        .map(|c| {
            let (cx, cy) = undistort(dist.color.as_ref(), c.color.x, c.color.y);
            let (tx, ty) = undistort(dist.thermal.as_ref(), c.thermal.x, c.thermal.y);
            Correspondence::new(cx, cy, tx, ty)
        })
        .collect();
    let f = Fundamental(joint.f);
    let rect = rectify_uncalibrated(&f, &undistorted, color_size, thermal_size, &cfg.rectify)?;
    let pairs: Vec<_> = inliers
        .iter()
        .map(|c| {
            (
                Pt::new(c.thermal.x, c.thermal.y),
                Pt::new(c.color.x, c.color.y),
            )
        })
        .collect();
    let warp = homography_ransac(
        &pairs,
        &RansacConfig {
            threshold_px: 3.0,
            ..cfg.ransac
        },
    )
    .ok()
    .map(|r| r.model);
    let mut calib = Calibration {
        color_size,
        thermal_size,
        rectified_size: rect.rectified_size,
        fundamental: joint.f,
        h_color: rect.h_color,
        h_thermal: rect.h_thermal,
        disparity: rect.disparity,
        distortion: dist,
        quality: CalibrationQuality::default(),
        warp,
    };
    // What a calibration file must hold to load: a fit that fails it is no usable rig.
    calib
        .check_geometry()
        .map_err(|why| Error::degenerate(format!("the fitted calibration's {why}")))?;
    let errors = epipolar_errors(&calib, &inliers)?;
    let rms = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len().max(1) as f64).sqrt();
    calib.quality = CalibrationQuality {
        points: points.len(),
        inliers: inliers.len(),
        rms_epipolar_px: rms,
    };
    let report = PointCalibrationReport {
        points: points.len(),
        inliers: inliers.len(),
        rms_epipolar_px: rms,
        median_epipolar_px: summarize(&errors).median,
        distortion_terms: Pair::new(nc, nt),
        model_selection: selection,
    };
    Ok((calib, report))
}

fn undistort(d: Option<&RadialDistortion>, x: f64, y: f64) -> (f64, f64) {
    d.map_or((x, y), |d| d.undistort(x, y))
}

/// Distance, raw thermal px, from the raw thermal point of `c` to the epipolar curve of its raw
/// colour point: the line `F x_c(undistorted)` in undistorted thermal pixels, mapped back
/// through the thermal distortion. `None` where the curve leaves the invertible range of the
/// thermal model or F gives no line.
fn curve_distance(
    f: &Matrix3<f64>,
    dc: Option<&RadialDistortion>,
    dt: Option<&RadialDistortion>,
    c: &Correspondence,
) -> Option<f64> {
    let (ucx, ucy) = undistort(dc, c.color.x, c.color.y);
    let l = f * Vector3::new(ucx, ucy, 1.0);
    let n = l[0].hypot(l[1]);
    if !(n > 0.0 && n.is_finite()) {
        return None;
    }
    let (q, dt) = match dt {
        None => return Some((l[0] * c.thermal.x + l[1] * c.thermal.y + l[2]).abs() / n),
        Some(d) => ((c.thermal.x, c.thermal.y), d),
    };
    let (nx, ny) = (l[0] / n, l[1] / n);
    let (utx, uty) = dt.undistort(q.0, q.1);
    let s = nx * utx + ny * uty + l[2] / n;
    let foot = (utx - s * nx, uty - s * ny);
    let dir = (-ny, nx);
    // Minimise |distort(foot + t dir) − q|² over t by Gauss–Newton: the distortion is near
    // the identity, so t = 0 is close and a few steps converge.
    let resid = |t: f64| -> Option<(f64, f64)> {
        let (x, y) = dt.distort(foot.0 + t * dir.0, foot.1 + t * dir.1)?;
        Some((x - q.0, y - q.1))
    };
    let h = 1e-4;
    let mut t = 0.0;
    let mut best = resid(t)?;
    for _ in 0..CURVE_ITERATIONS {
        let (a, b) = (resid(t + h)?, resid(t - h)?);
        let j = ((a.0 - b.0) / (2.0 * h), (a.1 - b.1) / (2.0 * h));
        let jj = j.0 * j.0 + j.1 * j.1;
        if jj <= 0.0 {
            break;
        }
        let step = -(j.0 * best.0 + j.1 * best.1) / jj;
        let next = resid(t + step)?;
        if next.0.hypot(next.1) > best.0.hypot(best.1) {
            break;
        }
        t += step;
        best = next;
        if step.abs() < 1e-10 {
            break;
        }
    }
    Some(best.0.hypot(best.1))
}

/// Per point, the distance in thermal pixels from the raw thermal point to the epipolar curve
/// of its raw colour point under the full model of `calib` (colour undistortion, the line
/// `F x_c` in undistorted thermal pixels, that line mapped back through the thermal
/// distortion). Errors: `NotEnough` without points, `NonFinite` naming a bad point, `Invalid`
/// naming a point outside the calibration's images (correspondences of another rig) or one
/// whose curve cannot be formed (F gives no line, or the thermal distortion is not invertible
/// there).
pub fn epipolar_errors(calib: &Calibration, points: &[Correspondence]) -> Result<Vec<f64>> {
    if points.is_empty() {
        return Err(Error::NotEnough {
            what: "correspondences",
            needed: 1,
            got: 0,
        });
    }
    check_inside(points, calib.color_size, calib.thermal_size)?;
    points
        .iter()
        .enumerate()
        .map(|(i, p)| {
            if !p.is_finite() {
                return Err(Error::NonFinite(format!("correspondence {i}")));
            }
            curve_distance(
                &calib.fundamental,
                calib.distortion.color.as_ref(),
                calib.distortion.thermal.as_ref(),
                p,
            )
            .ok_or_else(|| {
                Error::invalid(
                    format!("correspondence {i}"),
                    "its epipolar curve cannot be formed under this calibration (no line, or \
                     outside the invertible range of the thermal distortion)",
                )
            })
        })
        .collect()
}

#[cfg(test)]
#[path = "points_tests.rs"]
mod tests;
