//! Calibration from point correspondences (paper §4): input checks, RANSAC fundamental matrix,
//! Levenberg–Marquardt refinement, Hartley rectification, the disparity range, and the global
//! warping homography of the image-warping baseline. Interim version without lens distortion.

use super::model::{Calibration, CalibrationQuality};
use crate::geom::{
    fundamental_ransac, homography_ransac, rectify_uncalibrated, refine_fundamental,
    Correspondence, Pt, RansacConfig, RectifyConfig,
};
use crate::{Error, Pair, Result};

/// Settings of [`calibrate_points`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointCalibrationConfig {
    pub ransac: RansacConfig,
    pub rectify: RectifyConfig,
    /// Fewest correspondences accepted.
    pub min_points: usize,
}

impl Default for PointCalibrationConfig {
    fn default() -> Self {
        PointCalibrationConfig {
            ransac: RansacConfig::default(),
            rectify: RectifyConfig::default(),
            min_points: 8,
        }
    }
}

/// How the calibration fits its own correspondences.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointCalibrationReport {
    pub points: usize,
    pub inliers: usize,
    pub rms_epipolar_px: f64,
    pub median_epipolar_px: f64,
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

fn check_input(
    points: &[Correspondence],
    color_size: [u32; 2],
    thermal_size: [u32; 2],
    min: usize,
) -> Result<()> {
    let need = min.max(8);
    if points.len() < need {
        return Err(Error::NotEnough {
            what: "correspondences",
            needed: need,
            got: points.len(),
        });
    }
    for (i, p) in points.iter().enumerate() {
        if !p.is_finite() {
            return Err(Error::NonFinite(format!("correspondence {i}")));
        }
        let inside = |x: f64, y: f64, s: [u32; 2]| {
            x >= -0.5 && y >= -0.5 && x <= s[0] as f64 - 0.5 && y <= s[1] as f64 - 0.5
        };
        if !inside(p.color.x, p.color.y, color_size) {
            return Err(Error::invalid(
                format!("correspondence {i}"),
                format!(
                    "colour point ({}, {}) lies outside the {}x{} image",
                    p.color.x, p.color.y, color_size[0], color_size[1]
                ),
            ));
        }
        if !inside(p.thermal.x, p.thermal.y, thermal_size) {
            return Err(Error::invalid(
                format!("correspondence {i}"),
                format!(
                    "thermal point ({}, {}) lies outside the {}x{} image",
                    p.thermal.x, p.thermal.y, thermal_size[0], thermal_size[1]
                ),
            ));
        }
    }
    Ok(())
}

/// Calibrates the rig from raw-pixel correspondences.
pub fn calibrate_points(
    points: &[Correspondence],
    color_size: [u32; 2],
    thermal_size: [u32; 2],
    cfg: &PointCalibrationConfig,
) -> Result<(Calibration, PointCalibrationReport)> {
    check_input(points, color_size, thermal_size, cfg.min_points)?;
    let fit = fundamental_ransac(points, &cfg.ransac)?;
    let inliers: Vec<Correspondence> = points
        .iter()
        .zip(&fit.inliers)
        .filter(|(_, k)| **k)
        .map(|(p, _)| *p)
        .collect();
    let f = refine_fundamental(&fit.model, &inliers).unwrap_or(fit.model);
    let rect = rectify_uncalibrated(&f, &inliers, color_size, thermal_size, &cfg.rectify)?;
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
    let errors: Vec<f64> = inliers
        .iter()
        .map(|c| f.epipolar_distance_thermal(c))
        .collect();
    let rms = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len().max(1) as f64).sqrt();
    let summary = EpipolarSummary::from_errors(&errors);
    let calib = Calibration {
        color_size,
        thermal_size,
        rectified_size: rect.rectified_size,
        fundamental: f.normalized().0,
        h_color: rect.h_color,
        h_thermal: rect.h_thermal,
        disparity: rect.disparity,
        distortion: Pair::new(None, None),
        quality: CalibrationQuality {
            points: points.len(),
            inliers: inliers.len(),
            rms_epipolar_px: rms,
        },
        warp,
    };
    let report = PointCalibrationReport {
        points: points.len(),
        inliers: inliers.len(),
        rms_epipolar_px: rms,
        median_epipolar_px: summary.median,
    };
    Ok((calib, report))
}

/// Distance, in thermal pixels, from each thermal point to the epipolar line of its colour
/// point (interim: lens distortion, where a calibration has it, is undone on both points and
/// the distance measured in undistorted thermal pixels).
pub fn epipolar_errors(calib: &Calibration, points: &[Correspondence]) -> Result<Vec<f64>> {
    let f = crate::geom::Fundamental(calib.fundamental);
    points
        .iter()
        .enumerate()
        .map(|(i, p)| {
            if !p.is_finite() {
                return Err(Error::NonFinite(format!("correspondence {i}")));
            }
            let (cx, cy) = calib
                .distortion
                .color
                .as_ref()
                .map_or((p.color.x, p.color.y), |d| {
                    d.undistort(p.color.x, p.color.y)
                });
            let (tx, ty) = calib
                .distortion
                .thermal
                .as_ref()
                .map_or((p.thermal.x, p.thermal.y), |d| {
                    d.undistort(p.thermal.x, p.thermal.y)
                });
            Ok(f.epipolar_distance_thermal(&Correspondence::new(cx, cy, tx, ty)))
        })
        .collect()
}
