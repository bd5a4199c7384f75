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
        // Solve r f(r²) = ru for r by Newton from r = ru.
        let mut r = ru;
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
        let s = r / ru;
        Some((self.center[0] + s * ux, self.center[1] + s * uy))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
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
