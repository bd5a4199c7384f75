//! A colour + thermal stereo rig with known ("true") cameras, for the simulator and the
//! paper's Table 2 experiment (§7: 8 mm lenses, 5.6 µm square pixels, VGA, 100 mm baseline).
//!
//! ## Frames
//! The world frame is the colour camera's frame (x right, y down, z forward, metres), as the
//! contract's `truth.json` `center_m` is. Each camera's pose is world → camera,
//! `X_cam = R X + t`. The thermal camera of [`StereoRig::paper_table2`] sits at `x = +0.1 m`,
//! so its points lie to the left of the colour ones and the rectified disparity
//! `d = x'_t − x'_c = −f B / z` is negative (the contract's example range is negative too).
//!
//! ## JSON form (`truth.json`'s `"rig"`)
//! ```json
//! {"color": {"intrinsics": {"fx": .., "fy": .., "skew": .., "cx": .., "cy": ..},
//!            "rotation": [[..], [..], [..]], "translation": [tx, ty, tz],
//!            "distortion": null | {"center": [cx, cy], "radial": [k1, ..], "tangential": [D1, D2, ..]}},
//!  "thermal": {...same...},
//!  "color_size": [640, 480], "thermal_size": [640, 480], "baseline_m": 0.1}
//! ```
//! Pixels as in the contract (origin at the centre of the top-left pixel); `rotation` is
//! row-major world → camera; distortion is the paper's model (raw → ideal pixels, see
//! `thermovis::geom::LensDistortion`). `baseline_m` is informative (recomputed on write).

use nalgebra::{Matrix3, Point3, Vector3};
use serde::{Deserialize, Serialize};
use thermovis::geom::{
    Camera, ColorPx, Homography, Intrinsics, LensDistortion, Pt, RectPx, Space, ThermalPx,
};
use thermovis::{Error, Result};

/// Focal length of the paper's simulated cameras (§7), millimetres.
pub const PAPER_FOCAL_MM: f64 = 8.0;
/// Pixel pitch of the paper's simulated cameras (§7), millimetres (5.6 µm, square).
pub const PAPER_PIXEL_MM: f64 = 0.0056;
/// Baseline of the paper's simulated rig (§7), metres.
pub const PAPER_BASELINE_M: f64 = 0.1;
/// Image size of the paper's simulated cameras (§7): standard VGA.
pub const PAPER_SIZE: [u32; 2] = [640, 480];

/// Two calibrated cameras looking at one scene.
#[derive(Debug, Clone, PartialEq)]
pub struct StereoRig {
    pub color: Camera<ColorPx>,
    pub thermal: Camera<ThermalPx>,
    pub color_size: [u32; 2],
    pub thermal_size: [u32; 2],
}

fn in_image<S: Space>(p: &Pt<S>, size: [u32; 2]) -> bool {
    p.x >= 0.0 && p.y >= 0.0 && p.x <= size[0] as f64 - 1.0 && p.y <= size[1] as f64 - 1.0
}

impl StereoRig {
    /// The rig of the paper's first experiment: identical 8 mm / 5.6 µm VGA cameras
    /// (`f = 8 / 0.0056 ≈ 1428.6 px`), principal points at the image centres, parallel optical
    /// axes, thermal camera 100 mm to the right of the colour camera, no distortion.
    pub fn paper_table2() -> Self {
        Self::parallel(
            PAPER_FOCAL_MM / PAPER_PIXEL_MM,
            PAPER_SIZE,
            PAPER_FOCAL_MM / PAPER_PIXEL_MM,
            PAPER_SIZE,
            PAPER_BASELINE_M,
        )
        .expect("the paper's constants form a valid rig")
    }

    /// Parallel rig: both cameras unrotated, thermal centre at `(baseline_m, 0, 0)`, square
    /// pixels, centred principal points. Errors on non-positive focal lengths or empty sizes.
    pub fn parallel(
        f_color_px: f64,
        color_size: [u32; 2],
        f_thermal_px: f64,
        thermal_size: [u32; 2],
        baseline_m: f64,
    ) -> Result<Self> {
        let kc = Intrinsics::centred(f_color_px, color_size[0], color_size[1])?;
        let kt = Intrinsics::centred(f_thermal_px, thermal_size[0], thermal_size[1])?;
        let color = Camera::new(kc, Matrix3::identity(), Vector3::zeros())?;
        let thermal =
            Camera::at_centre(kt, Matrix3::identity(), Point3::new(baseline_m, 0.0, 0.0))?;
        Self::new(color, thermal, color_size, thermal_size)
    }

    pub fn new(
        color: Camera<ColorPx>,
        thermal: Camera<ThermalPx>,
        color_size: [u32; 2],
        thermal_size: [u32; 2],
    ) -> Result<Self> {
        for (what, s) in [
            ("colour image", color_size),
            ("thermal image", thermal_size),
        ] {
            if s[0] == 0 || s[1] == 0 {
                return Err(Error::invalid(
                    what,
                    format!("empty size {}x{}", s[0], s[1]),
                ));
            }
        }
        Ok(StereoRig {
            color,
            thermal,
            color_size,
            thermal_size,
        })
    }

    /// The same rig with both images scaled by `s` (e.g. 2 for 640×480 from 320×240): focal
    /// lengths and principal points scale about pixel edges, distortion coefficients by the
    /// matching power of `s`, poses are unchanged.
    pub fn scaled(&self, s: f64) -> Result<Self> {
        if !(s.is_finite() && s > 0.0) {
            return Err(Error::invalid(
                "rig scale",
                format!("{s}; must be positive"),
            ));
        }
        fn cam<S: Space>(c: &Camera<S>, s: f64) -> Result<Camera<S>> {
            let k = &c.intrinsics;
            let px = |v: f64| s * (v + 0.5) - 0.5;
            let ki = Intrinsics::new(s * k.fx, s * k.fy, s * k.skew, px(k.cx), px(k.cy))?;
            let lens = match &c.lens {
                None => None,
                Some(l) => {
                    let radial = l
                        .radial
                        .iter()
                        .enumerate()
                        .map(|(i, k)| k / s.powi(2 * (i as i32 + 1)))
                        .collect();
                    let tangential = l
                        .tangential
                        .iter()
                        .enumerate()
                        .map(|(i, d)| {
                            if i < 2 {
                                d / s
                            } else {
                                d / s.powi(2 * (i as i32 - 1))
                            }
                        })
                        .collect();
                    Some(LensDistortion::new(
                        [px(l.center[0]), px(l.center[1])],
                        radial,
                        tangential,
                    )?)
                }
            };
            Ok(Camera::new(ki, *c.rotation(), *c.translation())?.with_lens(lens))
        }
        let size = |v: [u32; 2]| {
            [
                (v[0] as f64 * s).round() as u32,
                (v[1] as f64 * s).round() as u32,
            ]
        };
        StereoRig::new(
            cam(&self.color, s)?,
            cam(&self.thermal, s)?,
            size(self.color_size),
            size(self.thermal_size),
        )
    }

    /// Distance between the two camera centres, metres.
    pub fn baseline_m(&self) -> f64 {
        (self.thermal.centre() - self.color.centre()).norm()
    }

    /// Raw pixels of a world point in both cameras, if it lies in front of both and inside
    /// both images.
    pub fn project_visible(&self, x: &Point3<f64>) -> Option<(Pt<ColorPx>, Pt<ThermalPx>)> {
        let c = self
            .color
            .project(x)
            .filter(|p| in_image(p, self.color_size))?;
        let t = self
            .thermal
            .project(x)
            .filter(|p| in_image(p, self.thermal_size))?;
        Some((c, t))
    }

    /// Rectified disparity `x'_t − x'_c` of a world point under the rectification `(hc, ht)`
    /// (which act on undistorted pixels, as the calibration file's do): the point's raw
    /// pixels in both cameras are undistorted with the true lens models and rectified. `None`
    /// if the point is not visible in both images. This is how `truth.json`'s `center_m`
    /// gives the true disparity under any calibration.
    pub fn disparity_under(
        &self,
        x: &Point3<f64>,
        hc: &Homography<ColorPx, RectPx>,
        ht: &Homography<ThermalPx, RectPx>,
    ) -> Option<f64> {
        let (c, t) = self.project_visible(x)?;
        let rc = hc.apply(self.color.undistort(c))?;
        let rt = ht.apply(self.thermal.undistort(t))?;
        Some(rt.x - rc.x)
    }

    /// Calibrated rectification from the true cameras (Fusiello, Trucco & Verri's construction):
    /// both views are rotated to a common orientation whose x axis is the baseline and imaged
    /// with the colour camera's intrinsics, so `H_i = K_c R_rect R_iᵀ K_i⁻¹` (ideal pixels).
    /// Corresponding points then share y and `d = x'_t − x'_c = −f_c B / z_rect`. This is the
    /// ground truth the uncalibrated rectification of paper §4 estimates (up to a projective
    /// ambiguity). Errors for a zero baseline.
    pub fn true_rectification(
        &self,
    ) -> Result<(Homography<ColorPx, RectPx>, Homography<ThermalPx, RectPx>)> {
        let b = self.thermal.centre() - self.color.centre();
        if b.norm() < 1e-12 {
            return Err(Error::degenerate("rig baseline is zero: no rectification"));
        }
        let x = b.normalize();
        // Keep the colour camera's viewing direction as far as the baseline allows.
        let z_old = self.color.rotation().row(2).transpose();
        let y = z_old.cross(&x);
        if y.norm() < 1e-9 {
            return Err(Error::degenerate(
                "baseline along the colour optical axis: no horizontal rectification",
            ));
        }
        let y = y.normalize();
        let z = x.cross(&y);
        let r_rect = Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]);
        let k = self.color.intrinsics.matrix();
        let hc =
            k * r_rect * self.color.rotation().transpose() * self.color.intrinsics.inverse_matrix();
        let ht = k
            * r_rect
            * self.thermal.rotation().transpose()
            * self.thermal.intrinsics.inverse_matrix();
        Ok((Homography::from_matrix(hc)?, Homography::from_matrix(ht)?))
    }

    /// The serialisable form (see the module doc).
    pub fn to_json(&self) -> RigJson {
        RigJson {
            color: CameraJson::from_camera(&self.color),
            thermal: CameraJson::from_camera(&self.thermal),
            color_size: self.color_size,
            thermal_size: self.thermal_size,
            baseline_m: Some(self.baseline_m()),
        }
    }

    pub fn from_json(j: &RigJson) -> Result<Self> {
        Self::new(
            j.color.to_camera()?,
            j.thermal.to_camera()?,
            j.color_size,
            j.thermal_size,
        )
    }
}

/// One camera of a [`RigJson`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraJson {
    pub intrinsics: Intrinsics,
    /// World → camera rotation, row-major.
    pub rotation: [[f64; 3]; 3],
    /// World → camera translation (metres): `X_cam = R X + t`.
    pub translation: [f64; 3],
    #[serde(default)]
    pub distortion: Option<LensDistortion>,
}

impl CameraJson {
    pub fn from_camera<S: Space>(c: &Camera<S>) -> Self {
        let r = c.rotation();
        let t = c.translation();
        CameraJson {
            intrinsics: c.intrinsics,
            rotation: [0, 1, 2].map(|i| [r[(i, 0)], r[(i, 1)], r[(i, 2)]]),
            translation: [t.x, t.y, t.z],
            distortion: c.lens.clone(),
        }
    }

    pub fn to_camera<S: Space>(&self) -> Result<Camera<S>> {
        let r = Matrix3::from_fn(|i, j| self.rotation[i][j]);
        let t = Vector3::from(self.translation);
        let lens = match &self.distortion {
            Some(l) => Some(LensDistortion::new(
                l.center,
                l.radial.clone(),
                l.tangential.clone(),
            )?),
            None => None,
        };
        Ok(Camera::new(self.intrinsics, r, t)?.with_lens(lens))
    }
}

/// The rig as stored in `truth.json` (see the module doc).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RigJson {
    pub color: CameraJson,
    pub thermal: CameraJson,
    pub color_size: [u32; 2],
    pub thermal_size: [u32; 2],
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub baseline_m: Option<f64>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scaled_rig_projects_to_scaled_pixels() {
        let rig = StereoRig::paper_table2();
        let big = rig.scaled(2.0).unwrap();
        let p = Point3::new(0.3, -0.2, 4.0);
        let (a, b) = (
            rig.project_visible(&p).unwrap(),
            big.project_visible(&p).unwrap(),
        );
        assert!((b.0.x - (2.0 * (a.0.x + 0.5) - 0.5)).abs() < 1e-9);
        assert!((b.1.y - (2.0 * (a.1.y + 0.5) - 0.5)).abs() < 1e-9);
        assert_eq!(big.color_size, [1280, 960]);
    }

    #[test]
    fn paper_rig_numbers() {
        let rig = StereoRig::paper_table2();
        assert!((rig.color.intrinsics.fx - 1428.571428).abs() < 1e-3);
        assert!((rig.baseline_m() - 0.1).abs() < 1e-12);
        assert_eq!(rig.color_size, [640, 480]);
        // A point 5 m ahead on the colour axis: disparity −f B / z ≈ −28.57 px.
        let (c, t) = rig.project_visible(&Point3::new(0.0, 0.0, 5.0)).unwrap();
        assert!((c.x - 319.5).abs() < 1e-9 && (c.y - 239.5).abs() < 1e-9);
        assert!((t.x - c.x + 1428.571428 * 0.1 / 5.0).abs() < 1e-4, "{t:?}");
        assert!((t.y - c.y).abs() < 1e-12);
        // Too close and off to the left: outside the thermal image.
        assert!(rig.project_visible(&Point3::new(-0.05, 0.0, 0.3)).is_none());
    }

    #[test]
    fn true_rectification_aligns_rows_for_a_rotated_rig() {
        let k = Intrinsics::new(900.0, 910.0, 0.0, 330.0, 250.0).unwrap();
        let kt = Intrinsics::new(400.0, 400.0, 0.0, 160.0, 120.0).unwrap();
        let rc = *nalgebra::Rotation3::from_euler_angles(0.05, -0.1, 0.02).matrix();
        let rt = *nalgebra::Rotation3::from_euler_angles(-0.03, 0.08, 0.01).matrix();
        let color = Camera::new(k, rc, Vector3::new(0.1, 0.0, 0.0)).unwrap();
        let thermal = Camera::at_centre(kt, rt, Point3::new(0.2, 0.01, 0.02)).unwrap();
        let rig = StereoRig::new(color, thermal, [640, 480], [320, 240]).unwrap();
        let (hc, ht) = rig.true_rectification().unwrap();
        let mut rng = thermovis::rng::Rng::new(3);
        let mut n = 0;
        for _ in 0..2000 {
            let x = Point3::new(
                rng.range(-2.0, 2.0),
                rng.range(-1.5, 1.5),
                rng.range(2.0, 10.0),
            );
            let Some((c, t)) = rig.project_visible(&x) else {
                continue;
            };
            let (a, b) = (hc.apply(c).unwrap(), ht.apply(t).unwrap());
            assert!((a.y - b.y).abs() < 1e-6, "{a:?} {b:?}");
            assert!(b.x < a.x, "thermal to the right gives negative disparity");
            n += 1;
        }
        assert!(n > 100);
        let paper = StereoRig::paper_table2();
        let (hc, ht) = paper.true_rectification().unwrap();
        let d = paper
            .disparity_under(&Point3::new(0.2, 0.1, 4.0), &hc, &ht)
            .unwrap();
        assert!((d + 1428.571428 * 0.1 / 4.0).abs() < 1e-4, "{d}");
        assert!((hc.matrix() - Matrix3::identity()).abs().max() < 1e-9);
        assert!((ht.matrix() - Matrix3::identity()).abs().max() < 1e-9);
    }

    #[test]
    fn disparity_under_undoes_the_lens() {
        let plain = StereoRig::paper_table2();
        let mut lensed = plain.clone();
        lensed.thermal.lens =
            Some(LensDistortion::new([320.0, 240.0], vec![2e-7], vec![1e-6, -1e-6]).unwrap());
        let (hc, ht) = plain.true_rectification().unwrap();
        let x = Point3::new(-0.3, 0.2, 3.0);
        let (_, t_plain) = plain.project_visible(&x).unwrap();
        let (_, t_lensed) = lensed.project_visible(&x).unwrap();
        assert!(
            t_plain.dist(&t_lensed) > 1.0,
            "the lens moves the raw pixel"
        );
        let a = plain.disparity_under(&x, &hc, &ht).unwrap();
        let b = lensed.disparity_under(&x, &hc, &ht).unwrap();
        assert!((a - b).abs() < 1e-6, "{a} vs {b}");
    }

    #[test]
    fn json_round_trip_with_lens() {
        let mut rig = StereoRig::paper_table2();
        rig.thermal.lens =
            Some(LensDistortion::new([320.0, 240.0], vec![1e-7], vec![1e-6, -2e-6]).unwrap());
        let text = serde_json::to_string(&rig.to_json()).unwrap();
        let back: RigJson = serde_json::from_str(&text).unwrap();
        let rig2 = StereoRig::from_json(&back).unwrap();
        // serde_json's float parsing is not bit-exact by default: compare to 1e-12.
        let (a, b) = (rig.to_json(), rig2.to_json());
        assert!((a.color.intrinsics.fx - b.color.intrinsics.fx).abs() < 1e-9);
        assert_eq!(a.thermal.translation, b.thermal.translation);
        assert_eq!(a.thermal.rotation, b.thermal.rotation);
        assert_eq!(rig2.thermal.lens, rig.thermal.lens);
        assert_eq!(rig2.color.lens, None);
        assert_eq!(rig2.thermal_size, rig.thermal_size);
        assert!(text.contains("\"fx\""), "{text}");
    }

    #[test]
    fn json_rejects_bad_rotation() {
        let mut j = StereoRig::paper_table2().to_json();
        j.color.rotation[0][0] = 3.0;
        assert!(StereoRig::from_json(&j).is_err());
        j = StereoRig::paper_table2().to_json();
        j.thermal_size = [0, 480];
        assert!(StereoRig::from_json(&j).is_err());
    }
}
