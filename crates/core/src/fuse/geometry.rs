//! The rig geometry the per-frame pipeline needs (paper §3.4, eq. 4): raw pixels of either
//! camera into the rectified frame, and per object the blob homography that, for that
//! object's disparity d̄, takes colour pixels to the thermal pixels that see the same point.
//!
//! The pipeline works in the colour view (the contract's reference), so the map it applies is
//! colour → thermal: `x_t,ideal ~ H_t⁻¹ · [1 0 d̄; 0 1 0; 0 0 1] · H_c · x_c,ideal`, the inverse
//! of the paper's thermal → colour blob homography `H = H_c⁻¹ [1 0 d̄; 0 1 0; 0 0 1] H_t`,
//! with lens distortion undone before and applied after (the file's radial model).
//!
//! `Registered` streams (most public RGB-thermal datasets) are already pixel-aligned: the
//! rectification is the identity, and the disparity range is a small window around 0 so that
//! a residual misalignment of a few pixels is still estimated per object.

use crate::calib::{Calibration, DisparityRange};
use crate::geom::{
    ColorPx, Homography, InverseRadialTable, Pt, RadialDistortion, RectPx, ThermalPx,
};
use crate::{Error, Result};
use nalgebra::Matrix3;

/// Half-width of the disparity window used for registered streams, pixels.
pub const REGISTERED_DISPARITY_WINDOW_PX: f64 = 6.0;

/// How the two cameras relate.
#[derive(Debug, Clone, PartialEq)]
pub struct RigGeometry {
    pub color_size: [u32; 2],
    pub thermal_size: [u32; 2],
    h_color: Homography<ColorPx, RectPx>,
    h_thermal: Homography<ThermalPx, RectPx>,
    h_thermal_inv: Homography<RectPx, ThermalPx>,
    distortion_color: Option<RadialDistortion>,
    distortion_thermal: Option<RadialDistortion>,
    pub disparity: DisparityRange,
    registered: bool,
}

impl RigGeometry {
    /// From a calibration file's contents.
    pub fn calibrated(c: &Calibration) -> Result<Self> {
        let h_thermal_inv = c.h_thermal.inverse().ok_or_else(|| {
            Error::degenerate("the thermal rectifying homography is not invertible")
        })?;
        Ok(RigGeometry {
            color_size: c.color_size,
            thermal_size: c.thermal_size,
            h_color: c.h_color,
            h_thermal: c.h_thermal,
            h_thermal_inv,
            distortion_color: c.distortion.color.clone(),
            distortion_thermal: c.distortion.thermal.clone(),
            disparity: c.disparity,
            registered: false,
        })
    }

    /// Pixel-aligned streams of one size.
    pub fn registered(size: [u32; 2]) -> Self {
        RigGeometry {
            color_size: size,
            thermal_size: size,
            h_color: Homography::identity(),
            h_thermal: Homography::identity(),
            h_thermal_inv: Homography::identity(),
            distortion_color: None,
            distortion_thermal: None,
            disparity: DisparityRange {
                min: -REGISTERED_DISPARITY_WINDOW_PX,
                max: REGISTERED_DISPARITY_WINDOW_PX,
            },
            registered: true,
        }
    }

    pub fn is_registered(&self) -> bool {
        self.registered
    }

    /// Errors unless the frames have the sizes this geometry was made for.
    pub fn check_sizes(&self, color: (u32, u32), thermal: (u32, u32)) -> Result<()> {
        for (what, got, want) in [
            ("colour frame", color, self.color_size),
            ("thermal frame", thermal, self.thermal_size),
        ] {
            if [got.0, got.1] != want {
                // A registered rig has no calibration to blame.
                let what = if self.registered {
                    format!("{what} of a registered rig")
                } else {
                    format!("{what} (the calibration is for {}x{})", want[0], want[1])
                };
                return Err(Error::SizeMismatch {
                    what,
                    got_w: got.0,
                    got_h: got.1,
                    want_w: want[0],
                    want_h: want[1],
                });
            }
        }
        Ok(())
    }

    /// The thermal camera's lens model, if any.
    pub fn thermal_distortion(&self) -> Option<&RadialDistortion> {
        self.distortion_thermal.as_ref()
    }

    /// Raw colour pixel to undistorted colour pixel.
    pub fn undistort_color(&self, x: f64, y: f64) -> (f64, f64) {
        self.distortion_color
            .as_ref()
            .map_or((x, y), |d| d.undistort(x, y))
    }

    /// Raw thermal pixel to undistorted thermal pixel.
    pub fn undistort_thermal(&self, x: f64, y: f64) -> (f64, f64) {
        self.distortion_thermal
            .as_ref()
            .map_or((x, y), |d| d.undistort(x, y))
    }

    /// Undistorted colour pixel to raw colour pixel.
    pub fn distort_color(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        self.distortion_color
            .as_ref()
            .map_or(Some((x, y)), |d| d.distort(x, y))
    }

    /// Undistorted thermal pixel to raw thermal pixel.
    pub fn distort_thermal(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        self.distortion_thermal
            .as_ref()
            .map_or(Some((x, y)), |d| d.distort(x, y))
    }

    /// Raw colour pixel into the rectified frame.
    pub fn color_to_rect(&self, p: Pt<ColorPx>) -> Option<Pt<RectPx>> {
        let (x, y) = match &self.distortion_color {
            Some(d) => d.undistort(p.x, p.y),
            None => (p.x, p.y),
        };
        self.h_color.apply(Pt::new(x, y))
    }

    /// Raw thermal pixel into the rectified frame.
    pub fn thermal_to_rect(&self, p: Pt<ThermalPx>) -> Option<Pt<RectPx>> {
        let (x, y) = match &self.distortion_thermal {
            Some(d) => d.undistort(p.x, p.y),
            None => (p.x, p.y),
        };
        self.h_thermal.apply(Pt::new(x, y))
    }

    /// The colour → thermal map of one object at disparity `d` (see the module doc).
    pub fn object_map(&self, d: f64) -> ObjectMap<'_> {
        let shift = Matrix3::new(1.0, 0.0, d, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        let m = self.h_thermal_inv.matrix() * shift * self.h_color.matrix();
        ObjectMap {
            m,
            undistort: self.distortion_color.as_ref(),
            distort: self.distortion_thermal.as_ref(),
            distort_table: None,
        }
    }

    /// The paper's blob homography (eq. 4) for disparity `d`, thermal → colour, on
    /// undistorted pixels. With the contract's `d = x'_t − x'_c` the rectified shift from the
    /// thermal to the colour point is `−d`; the paper's `[1 0 d]` is written for the opposite
    /// sign convention.
    pub fn blob_homography(&self, d: f64) -> Homography<ThermalPx, ColorPx> {
        crate::geom::blob_homography(&self.h_color, &self.h_thermal, d)
    }
}

/// Colour raw pixel → thermal raw pixel for one object's disparity.
#[derive(Debug, Clone, Copy)]
pub struct ObjectMap<'a> {
    m: Matrix3<f64>,
    undistort: Option<&'a RadialDistortion>,
    distort: Option<&'a RadialDistortion>,
    distort_table: Option<&'a InverseRadialTable>,
}

impl<'a> ObjectMap<'a> {
    /// Applies the thermal lens distortion from a table of its inverse (see
    /// [`RadialDistortion::distort_from_table`]) instead of iterating.
    pub fn with_distort_table(self, table: Option<&'a InverseRadialTable>) -> Self {
        ObjectMap {
            distort_table: table,
            ..self
        }
    }

    pub fn apply(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        let (x, y) = match self.undistort {
            Some(d) => d.undistort(x, y),
            None => (x, y),
        };
        self.apply_undistorted(x, y)
    }

    /// The map from an already undistorted colour pixel.
    #[inline]
    pub fn apply_undistorted(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        let m = &self.m;
        let w = m[(2, 0)] * x + m[(2, 1)] * y + m[(2, 2)];
        if w.abs() < 1e-12 {
            return None;
        }
        let tx = (m[(0, 0)] * x + m[(0, 1)] * y + m[(0, 2)]) / w;
        let ty = (m[(1, 0)] * x + m[(1, 1)] * y + m[(1, 2)]) / w;
        match (self.distort, self.distort_table) {
            (Some(d), Some(t)) => d.distort_from_table(t, tx, ty),
            (Some(d), None) => d.distort(tx, ty),
            (None, _) => Some((tx, ty)),
        }
    }

    /// [`Self::apply_undistorted`] over a row of undistorted points (NaN: undefined) into two
    /// planes (NaN: `None`), with the same IEEE operations in the same order, so each defined
    /// result is bit for bit the per-point one. The homography's loop has no branch or
    /// `Option`, so the compiler vectorises it (AVX2 where the CPU has it); the lens table is
    /// read in blocks whose index and interpolation loops vectorise too, and the few points
    /// neither can finish (beyond the table, next to a fold, a vanishing w) are redone one by
    /// one.
    pub(crate) fn apply_row_undistorted(&self, uxy: &[[f64; 2]], ox: &mut [f64], oy: &mut [f64]) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked just above).
            unsafe { self.apply_row_avx2(uxy, ox, oy) };
            return;
        }
        self.apply_row(uxy, ox, oy);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn apply_row_avx2(&self, uxy: &[[f64; 2]], ox: &mut [f64], oy: &mut [f64]) {
        self.apply_row(uxy, ox, oy);
    }

    #[inline(always)]
    fn apply_row(&self, uxy: &[[f64; 2]], ox: &mut [f64], oy: &mut [f64]) {
        let n = uxy.len().min(ox.len()).min(oy.len());
        let (uxy, ox, oy) = (&uxy[..n], &mut ox[..n], &mut oy[..n]);
        let m = &self.m;
        let (m00, m01, m02) = (m[(0, 0)], m[(0, 1)], m[(0, 2)]);
        let (m10, m11, m12) = (m[(1, 0)], m[(1, 1)], m[(1, 2)]);
        let (m20, m21, m22) = (m[(2, 0)], m[(2, 1)], m[(2, 2)]);
        let table = match (self.distort, self.distort_table.map(|t| t.samples())) {
            (Some(d), Some((inv_step, s))) if s.len() >= 2 => Some((d.center, inv_step, s)),
            _ => None,
        };
        if self.distort.is_some() && table.is_none() {
            // A lens without a usable table: every point through the per-point map below.
            ox.fill(f64::NAN);
        } else {
            // Relative to the lens centre where there is a lens (`x − 0.0` is `x`, bit for
            // bit). Two stages: the divisions vectorise; the table look-ups do not, and would
            // keep this loop scalar.
            let [cx, cy] = table.map_or([0.0; 2], |t| t.0);
            for k in 0..n {
                let [x, y] = uxy[k];
                let w = m20 * x + m21 * y + m22;
                let tx = (m00 * x + m01 * y + m02) / w;
                let ty = (m10 * x + m11 * y + m12) / w;
                ox[k] = if w.abs() >= 1e-12 { tx - cx } else { f64::NAN };
                oy[k] = ty - cy;
            }
            if let Some((_, inv_step, s)) = table {
                // The table in blocks of three loops: indices, the look-ups, the interpolation.
                // The first and last vectorise; with the look-ups in them they did not.
                // t < limit keeps both samples on the table (and is false for NaN); the table
                // has at most 10⁷ + 2 samples, so an index fits an i32.
                let limit = (s.len() - 1) as f64;
                const B: usize = 64;
                let (mut idx, mut ab) = ([0i32; B], [[0f64; 2]; B]);
                let mut start = 0;
                while start < n {
                    let len = B.min(n - start);
                    let (bx, by) = (&mut ox[start..start + len], &mut oy[start..start + len]);
                    for k in 0..len {
                        let t = (bx[k] * bx[k] + by[k] * by[k]) * inv_step;
                        let t = if t < limit { t } else { 0.0 };
                        // SAFETY: 0 ≤ t < limit ≤ 10⁷ + 1, finite.
                        idx[k] = unsafe { t.to_int_unchecked() };
                    }
                    for (v, &i) in ab[..len].iter_mut().zip(&idx[..len]) {
                        let i = i as usize;
                        *v = [s[i], s[i + 1]];
                    }
                    for k in 0..len {
                        let (ux, uy) = (bx[k], by[k]);
                        let t = (ux * ux + uy * uy) * inv_step;
                        let [a, b] = ab[k];
                        // `t − i` with i = t truncated, as `InverseRadialTable::ratio` has it. A
                        // NaN sample (next to a fold) makes r NaN: redone below.
                        let r = a + (b - a) * (t - idx[k] as f64);
                        bx[k] = if t < limit { cx + r * ux } else { f64::NAN };
                        by[k] = cy + r * uy;
                    }
                    start += len;
                }
            }
        }
        for k in 0..n {
            if ox[k].is_nan() {
                let [x, y] = uxy[k];
                let p = if x.is_nan() {
                    None
                } else {
                    self.apply_undistorted(x, y)
                };
                (ox[k], oy[k]) = p.unwrap_or((f64::NAN, f64::NAN));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calib::CalibrationQuality;
    use crate::Pair;

    fn calib() -> Calibration {
        // Thermal at half resolution, rectified frame = colour pixels.
        Calibration {
            color_size: [320, 240],
            thermal_size: [160, 120],
            rectified_size: [320, 240],
            fundamental: Matrix3::zeros(),
            h_color: Homography::identity(),
            h_thermal: Homography::from_matrix(Matrix3::new(
                2.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 1.0,
            ))
            .unwrap(),
            disparity: DisparityRange {
                min: -60.0,
                max: -2.0,
            },
            distortion: Pair::new(
                None,
                Some(RadialDistortion::new([80.0, 60.0], vec![2e-6]).unwrap()),
            ),
            quality: CalibrationQuality::default(),
            warp: None,
        }
    }

    #[test]
    fn object_map_lands_on_the_same_rectified_point_shifted_by_d() {
        let g = RigGeometry::calibrated(&calib()).unwrap();
        let map = g.object_map(-20.0);
        for (x, y) in [(100.0, 50.0), (10.0, 200.0), (300.0, 120.0)] {
            let (tx, ty) = map.apply(x, y).unwrap();
            let rt = g.thermal_to_rect(Pt::new(tx, ty)).unwrap();
            let rc = g.color_to_rect(Pt::new(x, y)).unwrap();
            assert!(
                (rt.x - rc.x + 20.0).abs() < 1e-6 && (rt.y - rc.y).abs() < 1e-6,
                "{rt:?} {rc:?}"
            );
        }
    }

    proptest::proptest! {
        /// The row kernel against the per-point map, through the table, beyond it, next to a
        /// fold (strong barrel), without a lens, and at an undefined point.
        #[test]
        fn a_row_maps_bit_for_bit_as_its_points_do(
            k1 in -4e-6f64..4e-6, lens_on in proptest::bool::ANY, d in -40.0f64..0.0,
            max_r in 50.0f64..400.0, y in -300.0f64..600.0, x0 in -300.0f64..600.0,
            step in 0.1f64..20.0, nan_at in 0usize..40,
        ) {
            let mut c = calib();
            let lens = RadialDistortion::new([80.0, 60.0], vec![k1]).unwrap();
            c.distortion = Pair::new(None, lens_on.then(|| lens.clone()));
            let g = RigGeometry::calibrated(&c).unwrap();
            let table = lens.inverse_table(max_r, crate::geom::INVERSE_TABLE_STEP_PX2);
            let row: Vec<[f64; 2]> = (0..32)
                .map(|k| if k == nan_at { [f64::NAN; 2] } else { [x0 + k as f64 * step, y] })
                .collect();
            for map in [g.object_map(d), g.object_map(d).with_distort_table(Some(&table))] {
                let (mut ox, mut oy) = (vec![0.0; 32], vec![0.0; 32]);
                map.apply_row_undistorted(&row, &mut ox, &mut oy);
                for (k, &[x, y]) in row.iter().enumerate() {
                    let want = if x.is_nan() { None } else { map.apply_undistorted(x, y) };
                    match want {
                        Some((a, b)) if !a.is_nan() => proptest::prop_assert!(
                            a.to_bits() == ox[k].to_bits() && b.to_bits() == oy[k].to_bits(),
                            "({x}, {y}): {:?} vs ({}, {})", want, ox[k], oy[k]
                        ),
                        _ => proptest::prop_assert!(ox[k].is_nan(), "({x}, {y}): {}", ox[k]),
                    }
                }
            }
        }
    }

    #[test]
    fn blob_homography_inverts_the_object_map_without_distortion() {
        let mut c = calib();
        c.distortion = Pair::new(None, None);
        let g = RigGeometry::calibrated(&c).unwrap();
        let h = g.blob_homography(-12.0);
        let (tx, ty) = g.object_map(-12.0).apply(150.0, 90.0).unwrap();
        let back = h.apply(Pt::new(tx, ty)).unwrap();
        assert!((back.x - 150.0).abs() < 1e-9 && (back.y - 90.0).abs() < 1e-9);
    }

    #[test]
    fn sizes_are_checked_with_a_clear_message() {
        let g = RigGeometry::calibrated(&calib()).unwrap();
        assert!(g.check_sizes((320, 240), (160, 120)).is_ok());
        let e = g
            .check_sizes((640, 480), (160, 120))
            .unwrap_err()
            .to_string();
        assert!(e.contains("640x480") && e.contains("320x240"), "{e}");
        assert!(e.contains("calibration"), "{e}");
        let r = RigGeometry::registered([100, 80]);
        assert_eq!(r.object_map(0.0).apply(5.0, 6.0), Some((5.0, 6.0)));
        let e = r.check_sizes((100, 80), (90, 80)).unwrap_err().to_string();
        assert!(
            e.contains("thermal frame") && e.contains("registered") && !e.contains("calibration"),
            "{e}"
        );
    }
}
