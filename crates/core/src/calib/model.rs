//! The calibration result (everything the per-frame pipeline needs) and its TOML form, exactly
//! as `CONTRACT.md` specifies. Parsing validates every number, so a corrupt or hand-edited file
//! gives an error naming the key instead of a NaN deep inside the pipeline.

use crate::geom::{ColorPx, Homography, Pt, RadialDistortion, RectPx, ThermalPx};
use crate::{Error, Pair, Result};
use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};

/// The calibration file format version written and accepted.
pub const CALIBRATION_VERSION: u32 = 1;

/// Disparity range `[min, max]` in rectified pixels, margin already applied.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DisparityRange {
    pub min: f64,
    pub max: f64,
}

/// How well the calibration explains its own correspondences.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct CalibrationQuality {
    /// Correspondences used.
    pub points: usize,
    /// RANSAC inliers among them.
    pub inliers: usize,
    /// RMS distance from thermal points to their epipolar lines (thermal pixels), over inliers.
    pub rms_epipolar_px: f64,
}

/// A complete two-camera calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    pub color_size: [u32; 2],
    pub thermal_size: [u32; 2],
    pub rectified_size: [u32; 2],
    /// `x_t^T F x_c = 0` on undistorted pixels.
    pub fundamental: Matrix3<f64>,
    pub h_color: Homography<ColorPx, RectPx>,
    pub h_thermal: Homography<ThermalPx, RectPx>,
    pub disparity: DisparityRange,
    /// Optional radial distortion per camera, applied before the rectifying homography.
    pub distortion: Pair<Option<RadialDistortion>>,
    pub quality: CalibrationQuality,
    /// One global thermal → colour homography fitted to the calibration points (raw pixels):
    /// the usual image-warping approach, kept as a baseline (`--method warp`).
    pub warp: Option<Homography<ThermalPx, ColorPx>>,
}

impl Calibration {
    /// Raw colour pixel to the rectified frame (undistortion, then `H_c`).
    pub fn rectify_color(&self, x: f64, y: f64) -> Option<Pt<RectPx>> {
        let (ux, uy) = match &self.distortion.color {
            Some(d) => d.undistort(x, y),
            None => (x, y),
        };
        self.h_color.apply(Pt::new(ux, uy))
    }

    /// Raw thermal pixel to the rectified frame (undistortion, then `H_t`).
    pub fn rectify_thermal(&self, x: f64, y: f64) -> Option<Pt<RectPx>> {
        let (ux, uy) = match &self.distortion.thermal {
            Some(d) => d.undistort(x, y),
            None => (x, y),
        };
        self.h_thermal.apply(Pt::new(ux, uy))
    }

    /// Serialises to the contract's TOML.
    pub fn to_toml(&self) -> String {
        let file = CalibrationFile {
            version: CALIBRATION_VERSION,
            color_size: self.color_size,
            thermal_size: self.thermal_size,
            rectified_size: self.rectified_size,
            fundamental: rows(&self.fundamental),
            rectify: RectifyFile {
                color: rows(self.h_color.matrix()),
                thermal: rows(self.h_thermal.matrix()),
            },
            disparity: self.disparity,
            distortion: if self.distortion.color.is_none() && self.distortion.thermal.is_none() {
                None
            } else {
                Some(DistortionFile {
                    color: self.distortion.color.clone(),
                    thermal: self.distortion.thermal.clone(),
                })
            },
            quality: Some(self.quality),
            warp: self.warp.map(|h| WarpFile {
                homography: rows(h.matrix()),
            }),
        };
        // Serialising plain numbers and arrays cannot fail.
        toml::to_string(&file).unwrap_or_default()
    }

    /// Parses and validates the contract's TOML. `source` names the file in errors.
    pub fn from_toml(text: &str, source: &str) -> Result<Self> {
        let parse_err = |why: String| Error::Parse {
            what: format!("calibration {source}"),
            why,
        };
        let file: CalibrationFile =
            toml::from_str(text).map_err(|e| parse_err(e.message().to_string()))?;
        if file.version != CALIBRATION_VERSION {
            return Err(parse_err(format!(
                "version {} is not supported (this build reads version {CALIBRATION_VERSION})",
                file.version
            )));
        }
        for (key, s) in [
            ("color_size", file.color_size),
            ("thermal_size", file.thermal_size),
            ("rectified_size", file.rectified_size),
        ] {
            if s[0] == 0 || s[1] == 0 {
                return Err(parse_err(format!(
                    "{key} must be positive, got {}x{}",
                    s[0], s[1]
                )));
            }
        }
        let fundamental = matrix(&file.fundamental, "fundamental").map_err(parse_err)?;
        let hc = matrix(&file.rectify.color, "rectify.color").map_err(parse_err)?;
        let ht = matrix(&file.rectify.thermal, "rectify.thermal").map_err(parse_err)?;
        let h_color =
            Homography::from_matrix(hc).map_err(|e| parse_err(format!("rectify.color: {e}")))?;
        let h_thermal =
            Homography::from_matrix(ht).map_err(|e| parse_err(format!("rectify.thermal: {e}")))?;
        let d = file.disparity;
        if !(d.min.is_finite() && d.max.is_finite() && d.min < d.max) {
            return Err(parse_err(format!(
                "disparity range must be finite with min < max, got [{}, {}]",
                d.min, d.max
            )));
        }
        let (dc, dt) = match file.distortion {
            Some(df) => (df.color, df.thermal),
            None => (None, None),
        };
        for (key, dist) in [("distortion.color", &dc), ("distortion.thermal", &dt)] {
            if let Some(dist) = dist {
                if dist
                    .center
                    .iter()
                    .chain(dist.k.iter())
                    .any(|v| !v.is_finite())
                {
                    return Err(parse_err(format!("{key} has a non-finite value")));
                }
            }
        }
        let warp = match &file.warp {
            Some(w) => {
                let m = matrix(&w.homography, "warp.homography").map_err(parse_err)?;
                Some(
                    Homography::from_matrix(m)
                        .map_err(|e| parse_err(format!("warp.homography: {e}")))?,
                )
            }
            None => None,
        };
        Ok(Calibration {
            warp,
            color_size: file.color_size,
            thermal_size: file.thermal_size,
            rectified_size: file.rectified_size,
            fundamental,
            h_color,
            h_thermal,
            disparity: d,
            distortion: Pair::new(dc, dt),
            quality: file.quality.unwrap_or_default(),
        })
    }
}

#[derive(Serialize, Deserialize)]
struct CalibrationFile {
    version: u32,
    color_size: [u32; 2],
    thermal_size: [u32; 2],
    rectified_size: [u32; 2],
    fundamental: [[f64; 3]; 3],
    rectify: RectifyFile,
    disparity: DisparityRange,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    distortion: Option<DistortionFile>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    quality: Option<CalibrationQuality>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    warp: Option<WarpFile>,
}

#[derive(Serialize, Deserialize)]
struct WarpFile {
    homography: [[f64; 3]; 3],
}

#[derive(Serialize, Deserialize)]
struct RectifyFile {
    color: [[f64; 3]; 3],
    thermal: [[f64; 3]; 3],
}

#[derive(Serialize, Deserialize)]
struct DistortionFile {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    color: Option<RadialDistortion>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    thermal: Option<RadialDistortion>,
}

fn rows(m: &Matrix3<f64>) -> [[f64; 3]; 3] {
    [0, 1, 2].map(|r| [0, 1, 2].map(|c| m[(r, c)]))
}

fn matrix(a: &[[f64; 3]; 3], key: &str) -> std::result::Result<Matrix3<f64>, String> {
    if a.iter().flatten().any(|v| !v.is_finite()) {
        return Err(format!("{key} has a non-finite value"));
    }
    Ok(Matrix3::from_fn(|r, c| a[r][c]))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Calibration {
        Calibration {
            color_size: [640, 480],
            thermal_size: [160, 120],
            rectified_size: [700, 500],
            fundamental: Matrix3::new(0.0, -1e-4, 0.02, 1e-4, 0.0, -0.05, -0.01, 0.05, 1.0),
            h_color: Homography::from_matrix(Matrix3::new(
                1.0, 0.01, 3.0, 0.0, 1.0, -2.0, 0.0, 1e-5, 1.0,
            ))
            .unwrap(),
            h_thermal: Homography::from_matrix(Matrix3::new(
                4.0, 0.0, 1.0, 0.0, 4.0, 0.0, 0.0, 0.0, 1.0,
            ))
            .unwrap(),
            disparity: DisparityRange {
                min: -80.0,
                max: -2.0,
            },
            distortion: Pair::new(
                Some(RadialDistortion::new([320.0, 240.0], vec![1e-7, -2e-13]).unwrap()),
                None,
            ),
            quality: CalibrationQuality {
                points: 100,
                inliers: 97,
                rms_epipolar_px: 0.21,
            },
            warp: Some(
                Homography::from_matrix(Matrix3::new(4.0, 0.1, -3.0, 0.0, 4.0, 2.0, 0.0, 0.0, 1.0))
                    .unwrap(),
            ),
        }
    }

    #[test]
    fn toml_round_trip_is_exact() {
        let c = sample();
        let text = c.to_toml();
        assert!(
            text.contains("[rectify]") && text.contains("[disparity]"),
            "{text}"
        );
        assert!(text.contains("[distortion.color]"), "{text}");
        let back = Calibration::from_toml(&text, "t.toml").unwrap();
        assert_eq!(back, c);
    }

    #[test]
    fn rejects_bad_files_naming_the_key() {
        let text = sample().to_toml();
        let e = Calibration::from_toml(&text.replace("version = 1", "version = 9"), "x.toml")
            .unwrap_err();
        assert!(
            e.to_string().contains("version 9") && e.to_string().contains("x.toml"),
            "{e}"
        );
        let e = Calibration::from_toml("version = 1\n", "y.toml").unwrap_err();
        assert!(e.to_string().contains("y.toml"), "{e}");
        let bad = text.replace("min = -80.0", "min = nan");
        let e = Calibration::from_toml(&bad, "z.toml").unwrap_err();
        assert!(e.to_string().contains("disparity"), "{e}");
    }
}
