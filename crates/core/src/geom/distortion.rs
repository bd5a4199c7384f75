//! Radial lens distortion as the paper writes it (§3.2) and the calibration file stores it:
//! `x_u = c + (1 + k1 r² + k2 r⁴ + …)(x_d − c)`, with `r = |x_d − c|` in pixels.
//!
//! The model maps distorted (raw) pixels to undistorted ones in closed form, so
//! [`RadialDistortion::undistort`] is direct and [`RadialDistortion::distort`] inverts it by
//! Newton iteration on the radius (the map is radial, so the inverse is one-dimensional).

use crate::{Error, Result};
use serde::{Deserialize, Serialize};

/// Radial distortion about `center` with coefficients `k` (k1 for r², k2 for r⁴, ...).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RadialDistortion {
    pub center: [f64; 2],
    pub k: Vec<f64>,
}

impl RadialDistortion {
    pub fn new(center: [f64; 2], k: Vec<f64>) -> Result<Self> {
        if center.iter().chain(k.iter()).any(|v| !v.is_finite()) {
            return Err(Error::NonFinite("distortion parameters".into()));
        }
        Ok(RadialDistortion { center, k })
    }

    /// `1 + k1 r² + k2 r⁴ + ...` at squared radius `r2`.
    pub fn factor(&self, r2: f64) -> f64 {
        let mut f = 1.0;
        let mut p = r2;
        for k in &self.k {
            f += k * p;
            p *= r2;
        }
        f
    }

    /// Derivative of the undistorted radius `r f(r²)` with respect to `r`.
    fn radius_derivative(&self, r: f64) -> f64 {
        // d/dr [r (1 + Σ k_i r^{2i})] = 1 + Σ (2i + 1) k_i r^{2i}
        let r2 = r * r;
        let mut d = 1.0;
        let mut p = r2;
        for (i, k) in self.k.iter().enumerate() {
            d += (2 * (i + 1) + 1) as f64 * k * p;
            p *= r2;
        }
        d
    }

    /// The smallest radius in `[0, max_radius]` (px, from the centre) at which the map from raw
    /// to undistorted radius stops growing (the polynomial folds back: two raw radii would
    /// share an undistorted one), sampled every `max_radius / 256`; `None` where it grows
    /// throughout.
    pub fn folds_within(&self, max_radius: f64) -> Option<f64> {
        const SAMPLES: u32 = 256;
        (0..=SAMPLES)
            .map(|k| max_radius.max(0.0) * k as f64 / SAMPLES as f64)
            .find(|&r| self.radius_derivative(r) <= 0.0)
    }

    /// Raw (distorted) pixel to undistorted pixel.
    pub fn undistort(&self, x: f64, y: f64) -> (f64, f64) {
        let (dx, dy) = (x - self.center[0], y - self.center[1]);
        let f = self.factor(dx * dx + dy * dy);
        (self.center[0] + f * dx, self.center[1] + f * dy)
    }

    /// Undistorted pixel to raw pixel; `None` where the model is not invertible there
    /// (beyond the radius at which the polynomial folds back).
    pub fn distort(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        let (ux, uy) = (x - self.center[0], y - self.center[1]);
        let ru = ux.hypot(uy);
        if ru == 0.0 {
            return Some((x, y));
        }
        let r = self.solve_radius(ru, ru)?;
        let s = r / ru;
        Some((self.center[0] + s * ux, self.center[1] + s * uy))
    }

    /// [`RadialDistortion::distort`] from a table of the radius ratio (no iteration): linear
    /// interpolation in r_u², within 1e-5 px of Newton's answer (tested). Off the table, or
    /// near a radius where the model folds, it is `distort` itself.
    #[inline]
    pub fn distort_from_table(
        &self,
        table: &InverseRadialTable,
        x: f64,
        y: f64,
    ) -> Option<(f64, f64)> {
        let (ux, uy) = (x - self.center[0], y - self.center[1]);
        match table.ratio(ux * ux + uy * uy) {
            Some(s) => Some((self.center[0] + s * ux, self.center[1] + s * uy)),
            None => self.distort(x, y),
        }
    }

    /// Tabulates the ratio r / r_u of raw to undistorted radius at r_u² = 0, step, 2 step, …
    /// up to `max_radius²`.
    pub fn inverse_table(&self, max_radius: f64, step_r2: f64) -> InverseRadialTable {
        let step = if step_r2.is_finite() && step_r2 > 0.0 {
            step_r2
        } else {
            1.0
        };
        let max_r2 = max_radius.max(0.0).powi(2);
        let n = (max_r2 / step).ceil().min(1e7) as usize + 2;
        let s = (0..n)
            .map(|k| {
                let ru = (k as f64 * step).sqrt();
                if ru == 0.0 {
                    1.0
                } else {
                    // Near a fold the inverse is steep and interpolation poor: there Newton is used.
                    match self.solve_radius(ru, ru) {
                        Some(r) if self.radius_derivative(r) >= MIN_TABLE_SLOPE => r / ru,
                        _ => f64::NAN,
                    }
                }
            })
            .collect();
        InverseRadialTable {
            inv_step: 1.0 / step,
            s,
        }
    }

    /// Solves `r f(r²) = ru` for r by Newton from `r`; `None` where the map folds.
    fn solve_radius(&self, ru: f64, mut r: f64) -> Option<f64> {
        for _ in 0..50 {
            let g = r * self.factor(r * r) - ru;
            let dg = self.radius_derivative(r);
            if dg <= 1e-9 {
                return None;
            }
            let step = g / dg;
            r -= step;
            if !r.is_finite() || r < 0.0 {
                return None;
            }
            if step.abs() < 1e-12 * ru.max(1.0) {
                break;
            }
        }
        if (r * self.factor(r * r) - ru).abs() > 1e-6 * ru.max(1.0)
            || self.radius_derivative(r) <= 0.0
        {
            return None;
        }
        Some(r)
    }
}

/// Where the undistorted radius grows slower than this with the raw one, the table defers to
/// Newton (near a fold; the polynomials a calibration fits are far from one in the image).
const MIN_TABLE_SLOPE: f64 = 0.5;

/// Sample spacing, in squared undistorted radius (px²), of the table the pipeline's object maps
/// read. At 1 px² a 160×120 lens's table was 320 KiB and every pixel's lookup missed the L1
/// cache (the map pass's largest stall); at 16 px² it is 20 KiB, within 1e-5 px of
/// Newton (the property test below runs at this step), and the fusion goldens are unchanged.
pub const INVERSE_TABLE_STEP_PX2: f64 = 16.0;

/// The ratio of raw to undistorted radius as a function of the undistorted radius squared,
/// sampled for [`RadialDistortion::distort_from_table`]. The ratio is a smooth function of
/// r_u² (a power series near 0), so linear interpolation in r_u² is accurate to far below a
/// pixel at [`INVERSE_TABLE_STEP_PX2`]; interpolating in r_u² also spares the square root and
/// the division.
#[derive(Debug, Clone, PartialEq)]
pub struct InverseRadialTable {
    inv_step: f64,
    /// NaN where the model has no inverse or is near a fold.
    s: Vec<f64>,
}

impl InverseRadialTable {
    /// The table's inverse step (1 / px²) and samples, for row kernels that interpolate it
    /// exactly as [`Self::ratio`] does.
    pub(crate) fn samples(&self) -> (f64, &[f64]) {
        (self.inv_step, &self.s)
    }

    /// The ratio at squared undistorted radius `r2`; `None` off the table or next to a fold.
    #[inline]
    fn ratio(&self, r2: f64) -> Option<f64> {
        let t = r2 * self.inv_step;
        let k = t as usize;
        match (self.s.get(k), self.s.get(k + 1)) {
            (Some(&a), Some(&b)) if !(a.is_nan() || b.is_nan()) => {
                Some(a + (b - a) * (t - k as f64))
            }
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn tabulated_distort_agrees_with_distort(
            k1 in -3e-6f64..3e-6, k2 in -1e-11f64..1e-11,
            x in -100.0f64..300.0, y in -100.0f64..250.0,
        ) {
            let d = RadialDistortion::new([80.0, 60.0], vec![k1, k2]).unwrap();
            let t = d.inverse_table(260.0, INVERSE_TABLE_STEP_PX2);
            match (d.distort(x, y), d.distort_from_table(&t, x, y)) {
                (Some(a), Some(b)) => {
                    prop_assert!((a.0 - b.0).abs() <= 1e-5 && (a.1 - b.1).abs() <= 1e-5,
                        "{a:?} vs {b:?}");
                }
                (None, None) => {}
                (a, b) => prop_assert!(false, "{a:?} vs {b:?}"),
            }
        }

        #[test]
        fn distort_undistort_round_trip(k1 in -3e-7f64..3e-7, k2 in -1e-12f64..1e-12,
                                        x in 0.0f64..640.0, y in 0.0f64..480.0) {
            let d = RadialDistortion::new([320.0, 240.0], vec![k1, k2]).unwrap();
            let (ux, uy) = d.undistort(x, y);
            let (bx, by) = d.distort(ux, uy).expect("invertible inside the image");
            prop_assert!((bx - x).abs() < 1e-6 && (by - y).abs() < 1e-6, "{bx},{by} vs {x},{y}");
        }
    }

    #[test]
    fn zero_coefficients_are_identity() {
        let d = RadialDistortion::new([10.0, 20.0], vec![0.0]).unwrap();
        assert_eq!(d.undistort(3.0, 4.0), (3.0, 4.0));
        assert_eq!(d.distort(3.0, 4.0), Some((3.0, 4.0)));
    }

    #[test]
    fn rejects_nan() {
        assert!(RadialDistortion::new([f64::NAN, 0.0], vec![]).is_err());
    }
}
