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

    /// [`RadialDistortion::distort`] started from a tabulated radius: the same iteration and
    /// checks, converging in one or two steps instead of four or five. The result agrees with
    /// `distort` to the iteration's tolerance (1e-12 relative); for radii off the table it is
    /// `distort` itself.
    pub fn distort_from_table(
        &self,
        table: &InverseRadialTable,
        x: f64,
        y: f64,
    ) -> Option<(f64, f64)> {
        let (ux, uy) = (x - self.center[0], y - self.center[1]);
        let ru = (ux * ux + uy * uy).sqrt();
        if ru == 0.0 {
            return Some((x, y));
        }
        let r = self.solve_radius(ru, table.start(ru))?;
        let s = r / ru;
        Some((self.center[0] + s * ux, self.center[1] + s * uy))
    }

    /// Tabulates the raw radius of undistorted radii `0, step, 2 step, ... ≥ max_radius`.
    pub fn inverse_table(&self, max_radius: f64, step: f64) -> InverseRadialTable {
        let step = if step.is_finite() && step > 0.0 {
            step
        } else {
            1.0
        };
        let n = (max_radius.max(0.0) / step).ceil().min(1e6) as usize + 2;
        let r = (0..n)
            .map(|k| {
                let ru = k as f64 * step;
                if ru == 0.0 {
                    0.0
                } else {
                    self.solve_radius(ru, ru).unwrap_or(f64::NAN)
                }
            })
            .collect();
        InverseRadialTable { step, r }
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

/// Raw radius as a function of undistorted radius, sampled for [`RadialDistortion::distort_from_table`].
#[derive(Debug, Clone, PartialEq)]
pub struct InverseRadialTable {
    step: f64,
    /// NaN where the model has no inverse.
    r: Vec<f64>,
}

impl InverseRadialTable {
    /// Starting radius for `ru`: linear between the two samples around it, or `ru` itself
    /// off the table or next to a fold (where `distort`'s own start is used).
    #[inline]
    fn start(&self, ru: f64) -> f64 {
        let t = ru / self.step;
        let k = t as usize;
        match (self.r.get(k), self.r.get(k + 1)) {
            (Some(&a), Some(&b)) if !a.is_nan() && !b.is_nan() => a + (b - a) * (t - k as f64),
            _ => ru,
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
            let t = d.inverse_table(200.0, 0.5);
            match (d.distort(x, y), d.distort_from_table(&t, x, y)) {
                (Some(a), Some(b)) => {
                    prop_assert!((a.0 - b.0).abs() <= 1e-9 && (a.1 - b.1).abs() <= 1e-9,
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
