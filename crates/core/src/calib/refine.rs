//! Joint refinement of the fundamental matrix and per-camera radial lens distortion from point
//! correspondences (paper §3.2 distortion model, §4 "by minimizing the projection error, an
//! iterative method is used").
//!
//! Model: raw pixels are undistorted with the contract's radial model
//! `x_u = c + (1 + k1 r² + k2 r⁴)(x_d − c)`, centre `c` fixed at the image centre (the paper
//! gives no way to estimate it and, on the real rig, freeing it over-fits), then
//! `x_tᵀ F x_c = 0` holds on the undistorted points.
//!
//! Cost: the signed Sampson distance measured in *raw* pixels — the algebraic error divided by
//! the gradient of `x_tᵀ F x_c` with respect to the raw coordinates of both points (chain rule
//! through the undistortion Jacobians). Measuring it in undistorted pixels instead lets the
//! optimiser "win" by shrinking the undistorted image (a strongly negative k), which was the
//! first thing the prototype did. The coefficients are optimised in units of the image's half
//! diagonal `R` (`k̂_i = k_i R^{2i}`), with a weak zero-mean prior of
//! [`PRIOR_K_SIGMA`] on each `k̂_i`: with a board that covers only the image centre, F and a
//! large `k` trade off almost freely and the prior keeps the pair physical.
//!
//! F is kept rank 2 with the orthonormal representation `F̂ = U diag(1, s, 0) Vᵀ` (Bartoli &
//! Sturm) in Hartley-normalised coordinates; Levenberg–Marquardt with a central-difference
//! Jacobian (≤ 11 parameters, so the normal equations are tiny).

use crate::geom::RadialDistortion;
use nalgebra::{DMatrix, DVector, Matrix2, Matrix3, Rotation3, Vector3};

/// Standard deviation of the zero-mean prior on each normalised coefficient `k̂_i`
/// (a 50 % change of scale at the image corner is already an extreme lens).
pub const PRIOR_K_SIGMA: f64 = 0.5;
/// Levenberg–Marquardt iteration cap.
const MAX_ITERATIONS: usize = 200;
/// Stop when an accepted step lowers the cost by less than this fraction.
const REL_TOLERANCE: f64 = 1e-10;
/// Finite-difference step (radians, ratio, normalised coefficients are all O(1)).
const FD_STEP: f64 = 1e-6;

/// One camera's distortion parametrisation: centre, normalising radius and number of
/// coefficients (0 = no distortion).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct LensParam {
    pub center: [f64; 2],
    pub radius: f64,
    pub n_k: usize,
}

impl LensParam {
    /// Centre at the image centre (pixel-centre convention), `R` = half diagonal.
    pub fn centred(size: [u32; 2], n_k: usize) -> Self {
        let (w, h) = (size[0] as f64, size[1] as f64);
        LensParam {
            center: [0.5 * (w - 1.0), 0.5 * (h - 1.0)],
            radius: (0.5 * w).hypot(0.5 * h).max(1.0),
            n_k,
        }
    }

    /// Undistorted point and the Jacobian of the undistortion at raw `(x, y)`.
    fn undistort_jac(&self, k: &[f64], x: f64, y: f64) -> ((f64, f64), Matrix2<f64>) {
        let (dx, dy) = (x - self.center[0], y - self.center[1]);
        let (nx, ny) = (dx / self.radius, dy / self.radius);
        let r2 = nx * nx + ny * ny;
        let (mut f, mut fp, mut p) = (1.0, 0.0, 1.0);
        for (i, ki) in k.iter().enumerate() {
            fp += (i + 1) as f64 * ki * p; // d f / d(r̂²)
            p *= r2;
            f += ki * p;
        }
        // u = c + f(r̂²) d, with r̂² = |d|²/R²: J = f I + 2 f' d̂ d̂ᵀ.
        let j = Matrix2::new(
            f + 2.0 * fp * nx * nx,
            2.0 * fp * nx * ny,
            2.0 * fp * nx * ny,
            f + 2.0 * fp * ny * ny,
        );
        ((self.center[0] + f * dx, self.center[1] + f * dy), j)
    }

    /// The contract's distortion (pixel-unit coefficients), or `None` without coefficients.
    pub fn to_distortion(self, k: &[f64]) -> Option<RadialDistortion> {
        if self.n_k == 0 {
            return None;
        }
        let mut scale = 1.0;
        let kp: Vec<f64> = k
            .iter()
            .map(|ki| {
                scale *= self.radius * self.radius;
                ki / scale
            })
            .collect();
        RadialDistortion::new(self.center, kp).ok()
    }
}

/// Raw-pixel point pair used by the refinement.
pub(crate) type RawPair = ((f64, f64), (f64, f64));

/// Result of a joint fit.
#[derive(Debug, Clone)]
pub(crate) struct JointFit {
    /// `x_tᵀ F x_c = 0` on undistorted pixels.
    pub f: Matrix3<f64>,
    pub k_color: Vec<f64>,
    pub k_thermal: Vec<f64>,
    pub lens: (LensParam, LensParam),
}

impl JointFit {
    /// Signed raw-pixel Sampson distance of one pair.
    pub fn residual(&self, p: &RawPair) -> f64 {
        sampson_raw(&self.f, &self.lens, &self.k_color, &self.k_thermal, p)
    }
}

fn sampson_raw(
    f: &Matrix3<f64>,
    lens: &(LensParam, LensParam),
    kc: &[f64],
    kt: &[f64],
    p: &RawPair,
) -> f64 {
    let (uc, jc) = lens.0.undistort_jac(kc, p.0 .0, p.0 .1);
    let (ut, jt) = lens.1.undistort_jac(kt, p.1 .0, p.1 .1);
    let xc = Vector3::new(uc.0, uc.1, 1.0);
    let xt = Vector3::new(ut.0, ut.1, 1.0);
    let fx = f * xc;
    let ftx = f.transpose() * xt;
    let num = xt.dot(&fx);
    let gt = jt.transpose() * nalgebra::Vector2::new(fx[0], fx[1]);
    let gc = jc.transpose() * nalgebra::Vector2::new(ftx[0], ftx[1]);
    let den = (gt.norm_squared() + gc.norm_squared()).sqrt();
    if den > 0.0 {
        num / den
    } else {
        f64::INFINITY
    }
}

/// Hartley normalisation (centroid to origin, mean distance √2) of 2-D points.
fn normalization(pts: impl Iterator<Item = (f64, f64)> + Clone) -> Matrix3<f64> {
    let n = pts.clone().count().max(1) as f64;
    let (sx, sy) = pts
        .clone()
        .fold((0.0, 0.0), |(a, b), (x, y)| (a + x, b + y));
    let (mx, my) = (sx / n, sy / n);
    let md = pts.map(|(x, y)| (x - mx).hypot(y - my)).sum::<f64>() / n;
    let s = if md > 0.0 { 2f64.sqrt() / md } else { 1.0 };
    Matrix3::new(s, 0.0, -s * mx, 0.0, s, -s * my, 0.0, 0.0, 1.0)
}

struct State {
    u: Matrix3<f64>,
    v: Matrix3<f64>,
    s: f64,
    k: Vec<f64>, // colour coefficients then thermal
}

fn skew_exp(w: &[f64]) -> Matrix3<f64> {
    Rotation3::new(Vector3::new(w[0], w[1], w[2])).into_inner()
}

/// Jointly refines `f0` (pixel F on raw points) and the distortion of both cameras on `pairs`
/// (inliers). Returns `None` only when the start is unusable (non-finite F or SVD failure).
pub(crate) fn refine_joint(
    f0: &Matrix3<f64>,
    pairs: &[RawPair],
    lens: (LensParam, LensParam),
) -> Option<JointFit> {
    let tc = normalization(pairs.iter().map(|p| p.0));
    let tt = normalization(pairs.iter().map(|p| p.1));
    let tc_inv = tc.try_inverse()?;
    let tt_inv = tt.try_inverse()?;
    // F = Ttᵀ F̂ Tc  ⇒  F̂ = Tt⁻ᵀ F Tc⁻¹.
    let fhat = tt_inv.transpose() * f0 * tc_inv;
    let svd = fhat.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let sv = svd.singular_values;
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| sv[b].total_cmp(&sv[a]));
    if !(sv[order[0]] > 0.0 && sv[order[0]].is_finite()) {
        return None;
    }
    let mut uu = Matrix3::zeros();
    let mut vv = Matrix3::zeros();
    for (c, &i) in order.iter().enumerate() {
        uu.set_column(c, &u.column(i));
        vv.set_column(c, &v_t.row(i).transpose());
    }
    let n_c = lens.0.n_k;
    let n_t = lens.1.n_k;
    let mut st = State {
        u: uu,
        v: vv,
        s: sv[order[1]] / sv[order[0]],
        k: vec![0.0; n_c + n_t],
    };
    let n_par = 7 + n_c + n_t;
    let n_res = pairs.len() + n_c + n_t;

    let matrix_of = |st: &State, delta: &[f64]| -> Matrix3<f64> {
        let u = st.u * skew_exp(&delta[0..3]);
        let v = st.v * skew_exp(&delta[3..6]);
        let d = Matrix3::from_diagonal(&Vector3::new(1.0, st.s + delta[6], 0.0));
        tt.transpose() * (u * d * v.transpose()) * tc
    };
    let residuals = |st: &State, delta: &[f64]| -> DVector<f64> {
        let f = matrix_of(st, delta);
        let k: Vec<f64> = st.k.iter().zip(&delta[7..]).map(|(a, b)| a + b).collect();
        let (kc, kt) = k.split_at(n_c);
        let mut r = DVector::zeros(n_res);
        for (i, p) in pairs.iter().enumerate() {
            r[i] = sampson_raw(&f, &lens, kc, kt, p);
        }
        for (j, kj) in k.iter().enumerate() {
            r[pairs.len() + j] = kj / PRIOR_K_SIGMA;
        }
        r
    };
    let zero = vec![0.0; n_par];
    let mut r = residuals(&st, &zero);
    let mut cost = r.norm_squared();
    if !cost.is_finite() {
        return None;
    }
    let mut lambda = 1e-3;
    for _ in 0..MAX_ITERATIONS {
        let mut jac = DMatrix::zeros(n_res, n_par);
        let mut d = zero.clone();
        for j in 0..n_par {
            d[j] = FD_STEP;
            let rp = residuals(&st, &d);
            d[j] = -FD_STEP;
            let rm = residuals(&st, &d);
            d[j] = 0.0;
            jac.set_column(j, &((rp - rm) / (2.0 * FD_STEP)));
        }
        let jtj = jac.transpose() * &jac;
        let jtr = jac.transpose() * &r;
        let mut improved = false;
        for _ in 0..12 {
            let mut a = jtj.clone();
            for i in 0..n_par {
                a[(i, i)] += lambda * jtj[(i, i)].max(1e-12);
            }
            let Some(step) = a.lu().solve(&(-&jtr)) else {
                lambda *= 10.0;
                continue;
            };
            let step: Vec<f64> = step.iter().copied().collect();
            let rn = residuals(&st, &step);
            let cn = rn.norm_squared();
            if cn.is_finite() && cn < cost {
                let rel = (cost - cn) / cost.max(1e-300);
                // Fold the step into the state.
                st.u *= skew_exp(&step[0..3]);
                st.v *= skew_exp(&step[3..6]);
                st.s += step[6];
                for (k, s) in st.k.iter_mut().zip(&step[7..]) {
                    *k += s;
                }
                r = rn;
                cost = cn;
                lambda = (lambda * 0.3).max(1e-12);
                improved = rel > REL_TOLERANCE;
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    let mut f = matrix_of(&st, &zero);
    let norm = f.norm();
    if norm > 0.0 {
        f /= norm;
    }
    let (kc, kt) = st.k.split_at(n_c);
    Some(JointFit {
        f,
        k_color: kc.to_vec(),
        k_thermal: kt.to_vec(),
        lens,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn undistortion_jacobian_matches_finite_differences() {
        let lens = LensParam::centred([160, 120], 2);
        let k = [0.15, -0.05];
        let (x, y) = (130.0, 17.0);
        let (_, j) = lens.undistort_jac(&k, x, y);
        let h = 1e-5;
        let f = |x, y| lens.undistort_jac(&k, x, y).0;
        let (a, b) = (f(x + h, y), f(x - h, y));
        let (c, d) = (f(x, y + h), f(x, y - h));
        let num = Matrix2::new(
            (a.0 - b.0) / (2.0 * h),
            (c.0 - d.0) / (2.0 * h),
            (a.1 - b.1) / (2.0 * h),
            (c.1 - d.1) / (2.0 * h),
        );
        assert!((num - j).norm() < 1e-6, "{num} vs {j}");
    }

    #[test]
    fn normalised_coefficients_match_the_contract_model() {
        let lens = LensParam::centred([160, 120], 2);
        let k = [0.15, -0.05];
        let d = lens.to_distortion(&k).unwrap();
        let (x, y) = (3.0, 100.0);
        let (u, _) = lens.undistort_jac(&k, x, y);
        let v = d.undistort(x, y);
        assert!((u.0 - v.0).abs() < 1e-9 && (u.1 - v.1).abs() < 1e-9);
    }
}
