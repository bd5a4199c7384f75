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
        let c = Calibration {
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
        };
        c.check_geometry().map_err(parse_err)?;
        Ok(c)
    }

    /// Checks that the numbers describe a rig the pipeline can use, beyond each being finite:
    /// a hand-edited or corrupt file whose lens folds or flings the image away, whose
    /// rectification sends part of an image through the line at infinity, or whose disparity
    /// range shifts one view past the other would otherwise run and find no one, without a
    /// word. `calibrate` checks what it fits the same way, so every file it writes loads. The
    /// bounds are loose: a lens may fold between its image's inscribed circle and the corners
    /// (those pixels stay unmapped), and scale its farthest corner by 0.1 to 10.
    pub(crate) fn check_geometry(&self) -> std::result::Result<(), String> {
        let rect_w = self.rectified_size[0] as f64;
        let far = 100.0 * self.rectified_size[0].max(self.rectified_size[1]) as f64;
        let d = self.disparity;
        if d.min.abs().max(d.max.abs()) > rect_w {
            return Err(format!(
                "disparity range [{}, {}] reaches beyond the rectified width ({rect_w} px): \
                 the two views would not overlap",
                d.min, d.max
            ));
        }
        let cameras = [
            (
                "color",
                self.color_size,
                &self.distortion.color,
                self.h_color.matrix(),
            ),
            (
                "thermal",
                self.thermal_size,
                &self.distortion.thermal,
                self.h_thermal.matrix(),
            ),
        ];
        for (cam, [w, h], dist, m) in cameras {
            let (w, h) = (w as f64, h as f64);
            // The corners and the edges' midpoints: a lens bends the edges between corners.
            let outline = [
                (0.0, 0.0),
                (w / 2.0, 0.0),
                (w, 0.0),
                (w, h / 2.0),
                (w, h),
                (w / 2.0, h),
                (0.0, h),
                (0.0, h / 2.0),
            ];
            let (undistorted, through) = match dist {
                Some(dist) => {
                    let [cx, cy] = dist.center;
                    if !((-w..=2.0 * w).contains(&cx) && (-h..=2.0 * h).contains(&cy)) {
                        return Err(format!(
                            "distortion.{cam}.center [{cx}, {cy}] is far outside the \
                             {w}x{h} image"
                        ));
                    }
                    let r_max = outline
                        .iter()
                        .map(|&(x, y)| (x - cx).hypot(y - cy))
                        .fold(0.0, f64::max);
                    let r_in = cx.min(w - cx).min(cy).min(h - cy).max(0.0);
                    if let Some(r) = dist.folds_within(r_in) {
                        return Err(format!(
                            "distortion.{cam}.k folds back {r:.0} px from the centre, inside \
                             the image's inscribed circle (the lens model has no inverse there)"
                        ));
                    }
                    let stretch = dist.factor(r_max * r_max);
                    if !(0.1..=10.0).contains(&stretch) {
                        return Err(format!(
                            "distortion.{cam}.k scales the image's farthest corner by \
                             {stretch:.3e} (a lens model stays within 0.1 to 10)"
                        ));
                    }
                    (
                        outline.map(|(x, y)| dist.undistort(x, y)),
                        format!(" (after distortion.{cam})"),
                    )
                }
                None => (outline, String::new()),
            };
            let ws = undistorted.map(|(x, y)| m[(2, 0)] * x + m[(2, 1)] * y + m[(2, 2)]);
            let side = ws[0].signum();
            for (&(x, y), &wz) in undistorted.iter().zip(&ws) {
                if wz == 0.0 || wz.signum() != side {
                    return Err(format!(
                        "rectify.{cam} sends part of the {w}x{h} image{through} through the \
                         line at infinity"
                    ));
                }
                let rx = (m[(0, 0)] * x + m[(0, 1)] * y + m[(0, 2)]) / wz;
                let ry = (m[(1, 0)] * x + m[(1, 1)] * y + m[(1, 2)]) / wz;
                if !(rx.abs() <= far && ry.abs() <= far) {
                    return Err(format!(
                        "rectify.{cam} maps the image's outline point ({x:.0}, {y:.0}){through} \
                         to ({rx:.3e}, {ry:.3e}), far outside the {}x{} rectified frame",
                        self.rectified_size[0], self.rectified_size[1]
                    ));
                }
            }
        }
        Ok(())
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

    /// Finite numbers that describe no usable rig are refused, naming the key; the disparity
    /// and lens-centre bounds are checked on both sides.
    #[test]
    fn rejects_a_geometry_no_rig_has() {
        let ok = sample();
        let check = |c: &Calibration, expect: &str| {
            let e = Calibration::from_toml(&c.to_toml(), "g.toml").unwrap_err();
            let e = e.to_string();
            assert!(e.contains("g.toml") && e.contains(expect), "{e}");
        };
        let loads = |c: &Calibration| Calibration::from_toml(&c.to_toml(), "g.toml").unwrap();
        // The disparity range: up to the rectified width (700 px).
        let mut c = ok.clone();
        c.disparity.min = -700.0;
        loads(&c);
        c.disparity.min = -700.5;
        check(&c, "disparity range [-700.5");
        let mut c = ok.clone();
        c.disparity.max = 701.0;
        check(&c, "beyond the rectified width");

        // The lens centre: within an image size of the 640x480 image.
        let lens = |center: [f64; 2], k: Vec<f64>| {
            let mut c = ok.clone();
            c.distortion.color = Some(RadialDistortion::new(center, k).unwrap());
            c
        };
        loads(&lens([-640.0, 960.0], vec![1e-9]));
        check(
            &lens([-641.0, 240.0], vec![1e-9]),
            "distortion.color.center",
        );
        check(&lens([320.0, 961.0], vec![1e-9]), "distortion.color.center");
        // A fold inside the inscribed circle (240 px): 1 − 3·k·r² reaches 0 at r ≈ 183 px for
        // k = −1e-5; for k = −4e-6 at r ≈ 289 px, between that circle and the corner's 400 (the
        // corners stay unmapped), which is allowed.
        check(&lens([320.0, 240.0], vec![-1e-5]), "folds back");
        loads(&lens([320.0, 240.0], vec![-4e-6]));
        // The farthest corner (r = 400) scaled by 1 + k·160 000: 10.6 is refused, 9.8 is not.
        check(
            &lens([320.0, 240.0], vec![6e-5]),
            "scales the image's farthest corner",
        );
        loads(&lens([320.0, 240.0], vec![5.5e-5]));

        // A rectification whose line at infinity crosses the thermal image (w = 1 − x/80).
        let thermal = |w_x: f64| {
            let mut c = ok.clone();
            c.h_thermal =
                Homography::from_matrix(Matrix3::new(4.0, 0.0, 1.0, 0.0, 4.0, 0.0, w_x, 0.0, 1.0))
                    .unwrap();
            c
        };
        check(
            &thermal(-0.0125),
            "rectify.thermal sends part of the 160x120 image through the line at infinity",
        );
        // One that flings a corner past 100 rectified frames: w ≈ 5e-5 at x = 160 puts it
        // 1.3e7 px out, past the bound of 70 000; w = 0.02 puts it 32 000 px out, within it.
        check(
            &thermal(-0.0062497),
            "far outside the 700x500 rectified frame",
        );
        loads(&thermal(-0.006125));
        // A lens that carries the colour image's corners through the line at infinity of a
        // rectification its raw corners clear: the message names the lens too.
        let mut c = lens([320.0, 240.0], vec![5e-5]);
        c.h_color = Homography::from_matrix(Matrix3::new(
            1.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.1e-3, 0.0, 1.0,
        ))
        .unwrap();
        check(
            &c,
            "image (after distortion.color) through the line at infinity",
        );
    }
}
