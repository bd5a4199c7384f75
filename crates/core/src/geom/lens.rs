//! The general lens model of the paper's §3.2: radial distortion `Σ κ_i r^{2i}` plus
//! tangential (decentring) distortion `D1, D2` with its radial factor `1 + Σ D_{i+2} r^{2i}`.
//!
//! As in the paper, the formulas map a distorted (raw) pixel `x_d` to its undistorted
//! (ideal) pixel `x_u`, so [`LensDistortion::undistort`] is closed form and
//! [`LensDistortion::distort`] inverts it by Newton's method in two dimensions with the
//! analytic Jacobian. With `δ = x_d − c`, `r² = |δ|²`:
//!
//! ```text
//! x_u = c + (1 + Σ κ_i r^{2i}) δ
//!         + (1 + Σ_{i≥1} D_{i+2} r^{2i}) [ D1 (r² + 2 δx²) + 2 D2 δx δy ,
//!                                          D2 (r² + 2 δy²) + 2 D1 δx δy ]
//! ```
//!
//! Reading chosen: the paper typesets the factor `(1 + Σ D_{i+2} r^{2i})` inside each row after
//! the second term, which would scale only one of the two terms; we apply it to the whole
//! tangential vector, as in Brown's decentring model the paper cites (\[4\]). The paper states
//! the two kinds separately; their sum about one centre is the combined model (radial alone
//! is exactly [`RadialDistortion`]). `r` is in pixels, as in the calibration file, so the
//! coefficients are small (κ1 ≈ 1e-7 for a few pixels of distortion at a VGA corner).

use super::distortion::RadialDistortion;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};

/// Newton iterations allowed in [`LensDistortion::distort`]; convergence is quadratic, so a
/// well-posed point needs fewer than ten.
pub const DISTORT_MAX_ITERATIONS: usize = 50;
/// Residual (pixels) below which [`LensDistortion::distort`] accepts its solution.
pub const DISTORT_TOLERANCE_PX: f64 = 1e-9;

/// Radial + tangential lens distortion about `center` (pixels).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct LensDistortion {
    pub center: [f64; 2],
    /// `κ1, κ2, ...`: coefficients of `r², r⁴, ...` in the radial factor.
    #[serde(default)]
    pub radial: Vec<f64>,
    /// `D1, D2, D3, ...`: the two decentring coefficients, then the coefficients of `r², r⁴, ...`
    /// in the tangential factor `1 + Σ D_{i+2} r^{2i}`. Empty or `[D1]` mean the missing ones are 0.
    #[serde(default)]
    pub tangential: Vec<f64>,
}

impl From<&RadialDistortion> for LensDistortion {
    fn from(r: &RadialDistortion) -> Self {
        LensDistortion {
            center: r.center,
            radial: r.k.clone(),
            tangential: Vec::new(),
        }
    }
}

/// A polynomial `1 + Σ_{i≥1} a_i s^i` in `s = r²` and its derivative with respect to `s`.
fn poly_in_r2(coeffs: &[f64], r2: f64) -> (f64, f64) {
    let mut value = 1.0;
    let mut deriv = 0.0;
    let mut p = 1.0; // r2^(i-1)
    for (i, a) in coeffs.iter().enumerate() {
        deriv += (i + 1) as f64 * a * p;
        p *= r2;
        value += a * p;
    }
    (value, deriv)
}

impl LensDistortion {
    pub fn new(center: [f64; 2], radial: Vec<f64>, tangential: Vec<f64>) -> Result<Self> {
        if center
            .iter()
            .chain(radial.iter())
            .chain(tangential.iter())
            .any(|v| !v.is_finite())
        {
            return Err(Error::NonFinite(format!(
                "lens distortion parameters (center {center:?}, radial {radial:?}, tangential {tangential:?})"
            )));
        }
        Ok(LensDistortion {
            center,
            radial,
            tangential,
        })
    }

    /// True when every coefficient is zero (the model is the identity).
    pub fn is_identity(&self) -> bool {
        self.radial
            .iter()
            .chain(&self.tangential)
            .all(|v| *v == 0.0)
    }

    fn d(&self, i: usize) -> f64 {
        self.tangential.get(i).copied().unwrap_or(0.0)
    }

    /// Offset from the centre after undistortion, and its 2×2 Jacobian `∂δ_u/∂δ_d`
    /// (row-major), at distorted offset `(dx, dy)`.
    fn map_offset(&self, dx: f64, dy: f64) -> ([f64; 2], [[f64; 2]; 2]) {
        let r2 = dx * dx + dy * dy;
        let (s, ds) = poly_in_r2(&self.radial, r2);
        let (d1, d2) = (self.d(0), self.d(1));
        let (q, dq) = poly_in_r2(self.tangential.get(2..).unwrap_or(&[]), r2);
        let px = d1 * (r2 + 2.0 * dx * dx) + 2.0 * d2 * dx * dy;
        let py = d2 * (r2 + 2.0 * dy * dy) + 2.0 * d1 * dx * dy;
        let u = [s * dx + q * px, s * dy + q * py];
        // ∂(s δ)/∂δ = s I + 2 s' δ δᵀ ; ∂(q p)/∂δ = q ∂p/∂δ + 2 q' p δᵀ.
        let dp = [
            [6.0 * d1 * dx + 2.0 * d2 * dy, 2.0 * d1 * dy + 2.0 * d2 * dx],
            [2.0 * d2 * dx + 2.0 * d1 * dy, 6.0 * d2 * dy + 2.0 * d1 * dx],
        ];
        let delta = [dx, dy];
        let p = [px, py];
        let mut j = [[0.0; 2]; 2];
        for a in 0..2 {
            for b in 0..2 {
                let eye = if a == b { 1.0 } else { 0.0 };
                j[a][b] = s * eye
                    + 2.0 * ds * delta[a] * delta[b]
                    + q * dp[a][b]
                    + 2.0 * dq * p[a] * delta[b];
            }
        }
        (u, j)
    }

    /// Raw (distorted) pixel to undistorted pixel (closed form, the paper's direction).
    pub fn undistort(&self, x: f64, y: f64) -> (f64, f64) {
        let (u, _) = self.map_offset(x - self.center[0], y - self.center[1]);
        (self.center[0] + u[0], self.center[1] + u[1])
    }

    /// Jacobian of [`undistort`](Self::undistort) at a raw pixel, row-major.
    pub fn undistort_jacobian(&self, x: f64, y: f64) -> [[f64; 2]; 2] {
        self.map_offset(x - self.center[0], y - self.center[1]).1
    }

    /// Undistorted pixel to raw pixel, by Newton's method from the undistorted point.
    /// `None` where it does not converge or lands where the model folds over (Jacobian
    /// determinant ≤ 0), i.e. outside the region where the lens model is a valid bijection.
    pub fn distort(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        self.distort_counted(x, y).map(|(p, _)| p)
    }

    /// As [`distort`](Self::distort), also returning the Newton iterations used.
    pub fn distort_counted(&self, x: f64, y: f64) -> Option<((f64, f64), usize)> {
        if !(x.is_finite() && y.is_finite()) {
            return None;
        }
        let target = [x - self.center[0], y - self.center[1]];
        let scale = target[0].abs().max(target[1].abs()).max(1.0);
        let mut d = target;
        for it in 0..DISTORT_MAX_ITERATIONS {
            let (u, j) = self.map_offset(d[0], d[1]);
            let g = [u[0] - target[0], u[1] - target[1]];
            let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
            if g[0].abs().max(g[1].abs()) <= DISTORT_TOLERANCE_PX * scale {
                if det <= 0.0 {
                    return None;
                }
                return Some(((self.center[0] + d[0], self.center[1] + d[1]), it));
            }
            if det.abs() < 1e-12 {
                return None;
            }
            let step = [
                (j[1][1] * g[0] - j[0][1] * g[1]) / det,
                (-j[1][0] * g[0] + j[0][0] * g[1]) / det,
            ];
            d = [d[0] - step[0], d[1] - step[1]];
            if !(d[0].is_finite() && d[1].is_finite()) {
                return None;
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn distort_undistort_round_trip(k1 in -3e-7f64..3e-7, k2 in -1e-12f64..1e-12,
                                        t1 in -2e-6f64..2e-6, t2 in -2e-6f64..2e-6,
                                        t3 in -1e-6f64..1e-6,
                                        x in 0.0f64..640.0, y in 0.0f64..480.0) {
            let lens = LensDistortion::new([320.0, 240.0], vec![k1, k2], vec![t1, t2, t3]).unwrap();
            let (ux, uy) = lens.undistort(x, y);
            let ((bx, by), its) = lens.distort_counted(ux, uy).expect("invertible inside the image");
            prop_assert!((bx - x).abs() < 1e-6 && (by - y).abs() < 1e-6, "{bx},{by} vs {x},{y}");
            prop_assert!(its <= 10, "slow convergence: {its} iterations");
            // And the other way round: undistort(distort(p)) = p.
            let (dx, dy) = lens.distort(x, y).expect("invertible inside the image");
            let (rx, ry) = lens.undistort(dx, dy);
            prop_assert!((rx - x).abs() < 1e-6 && (ry - y).abs() < 1e-6);
        }

        #[test]
        fn jacobian_matches_finite_differences(k1 in -3e-7f64..3e-7, t1 in -2e-6f64..2e-6,
                                               t2 in -2e-6f64..2e-6, t3 in -1e-6f64..1e-6,
                                               x in 0.0f64..640.0, y in 0.0f64..480.0) {
            let lens = LensDistortion::new([300.0, 250.0], vec![k1, 1e-13], vec![t1, t2, t3]).unwrap();
            let j = lens.undistort_jacobian(x, y);
            let h = 1e-4;
            let (ax, ay) = lens.undistort(x + h, y);
            let (bx, by) = lens.undistort(x - h, y);
            let (cx, cy) = lens.undistort(x, y + h);
            let (dx, dy) = lens.undistort(x, y - h);
            let num = [[(ax - bx) / (2.0 * h), (cx - dx) / (2.0 * h)],
                       [(ay - by) / (2.0 * h), (cy - dy) / (2.0 * h)]];
            for a in 0..2 { for b in 0..2 {
                prop_assert!((j[a][b] - num[a][b]).abs() < 1e-6, "{j:?} vs {num:?}");
            }}
        }

        #[test]
        fn radial_only_matches_radial_distortion(k1 in -3e-7f64..3e-7, k2 in -1e-12f64..1e-12,
                                                 x in 0.0f64..640.0, y in 0.0f64..480.0) {
            let r = RadialDistortion::new([320.0, 240.0], vec![k1, k2]).unwrap();
            let lens = LensDistortion::from(&r);
            let (a, b) = lens.undistort(x, y);
            let (c, d) = r.undistort(x, y);
            prop_assert!((a - c).abs() < 1e-9 && (b - d).abs() < 1e-9);
            let (e, f) = lens.distort(x, y).unwrap();
            let (g, h) = r.distort(x, y).unwrap();
            prop_assert!((e - g).abs() < 1e-6 && (f - h).abs() < 1e-6);
        }
    }

    #[test]
    fn tangential_hand_value() {
        // δ = (10, 20), r² = 500, D1 = 1e-4, D2 = 2e-4, D3 = 1e-3:
        // p = (1e-4 (500 + 200) + 2·2e-4·200, 2e-4 (500 + 800) + 2·1e-4·200) = (0.15, 0.30)
        // q = 1 + 1e-3·500 = 1.5  ->  offset (0.225, 0.45).
        let lens = LensDistortion::new([0.0, 0.0], vec![], vec![1e-4, 2e-4, 1e-3]).unwrap();
        let (x, y) = lens.undistort(10.0, 20.0);
        assert!(
            (x - 10.225).abs() < 1e-12 && (y - 20.45).abs() < 1e-12,
            "{x},{y}"
        );
    }

    #[test]
    fn identity_and_non_finite() {
        let lens = LensDistortion::new([5.0, 5.0], vec![0.0], vec![]).unwrap();
        assert!(lens.is_identity());
        assert_eq!(lens.undistort(1.0, 2.0), (1.0, 2.0));
        assert_eq!(lens.distort(1.0, 2.0), Some((1.0, 2.0)));
        assert!(lens.distort(f64::NAN, 0.0).is_none());
        assert!(LensDistortion::new([0.0, 0.0], vec![f64::INFINITY], vec![]).is_err());
    }

    #[test]
    fn folded_region_is_rejected() {
        // Strong barrel distortion folds back beyond r = 1/sqrt(3|k1|) ≈ 577 px; a point
        // whose undistorted radius exceeds the maximum reachable one has no preimage.
        let lens = LensDistortion::new([0.0, 0.0], vec![-1e-6], vec![]).unwrap();
        assert!(lens.distort(1000.0, 0.0).is_none());
        assert!(lens.distort(100.0, 0.0).is_some());
    }
}
