//! Iterative refinement of the fundamental matrix (paper §4: "by minimizing the projection
//! error, an iterative method is used"): Levenberg–Marquardt on the Sampson distance of the
//! given (inlier) correspondences.
//!
//! Parametrisation: the rank-2 matrix is written, in Hartley-normalised coordinates, as
//! `F̂ = U diag(1, s, 0) Vᵀ` with `U, V ∈ SO(3)` and `0 ≤ s ≤ 1` — seven parameters for the
//! seven degrees of freedom of F, so rank 2 holds exactly at every step (the orthonormal
//! representation of Bartoli & Sturm, 2004). Updates are `U ← U exp([ω_u]ₓ)`,
//! `V ← V exp([ω_v]ₓ)`, `s ← s + δs`. The residual of a point is its signed Sampson distance
//! in pixels, computed with the denormalised F. The Jacobian is by central differences (seven
//! parameters, cheap and free of algebra slips). A step is accepted only when it lowers the
//! cost, and the result is never worse than the input (the input itself is returned
//! otherwise).

use super::fundamental::{Fundamental, MIN_POINTS_F};
use super::numeric::hartley_normalization;
use super::Correspondence;
use crate::{Error, Result};
use nalgebra::{Matrix3, Rotation3, SMatrix, SVector, Vector3};

/// Levenberg–Marquardt iteration cap.
const MAX_ITERATIONS: usize = 100;
/// Stop when an accepted step lowers the cost by less than this fraction.
const REL_TOLERANCE: f64 = 1e-12;
/// Finite-difference step for the Jacobian (parameters are radians and a ratio).
const FD_STEP: f64 = 1e-6;

struct Params {
    u: Matrix3<f64>,
    v: Matrix3<f64>,
    s: f64,
}

impl Params {
    fn from_matrix(fhat: &Matrix3<f64>) -> Option<Params> {
        let svd = fhat.svd(true, true);
        let (u, v_t) = (svd.u?, svd.v_t?);
        let sv = svd.singular_values;
        let mut order = [0usize, 1, 2];
        order.sort_by(|&a, &b| sv[b].total_cmp(&sv[a]));
        let mut uu = Matrix3::zeros();
        let mut vv = Matrix3::zeros();
        for (k, &i) in order.iter().enumerate() {
            uu.set_column(k, &u.column(i));
            vv.set_column(k, &v_t.row(i).transpose());
        }
        // The third singular value is (set to) zero, so flipping its vectors changes nothing.
        if uu.determinant() < 0.0 {
            let c = -uu.column(2);
            uu.set_column(2, &c);
        }
        if vv.determinant() < 0.0 {
            let c = -vv.column(2);
            vv.set_column(2, &c);
        }
        let s1 = sv[order[0]];
        if !(s1 > 0.0 && s1.is_finite()) {
            return None;
        }
        Some(Params {
            u: uu,
            v: vv,
            s: (sv[order[1]] / s1).clamp(0.0, 1.0),
        })
    }

    fn matrix(&self) -> Matrix3<f64> {
        self.u * Matrix3::from_diagonal(&Vector3::new(1.0, self.s, 0.0)) * self.v.transpose()
    }

    fn step(&self, d: &SVector<f64, 7>) -> Params {
        let ru = Rotation3::new(Vector3::new(d[0], d[1], d[2]));
        let rv = Rotation3::new(Vector3::new(d[3], d[4], d[5]));
        Params {
            u: self.u * ru.matrix(),
            v: self.v * rv.matrix(),
            s: (self.s + d[6]).clamp(0.0, 1.0),
        }
    }
}

struct Problem<'a> {
    c: &'a [Correspondence],
    /// Square roots of the per-point weights.
    sw: &'a [f64],
    tc: Matrix3<f64>,
    tt: Matrix3<f64>,
}

impl Problem<'_> {
    fn pixel_f(&self, fhat: &Matrix3<f64>) -> Fundamental {
        Fundamental(self.tt.transpose() * fhat * self.tc)
    }

    fn residuals(&self, p: &Params, out: &mut Vec<f64>) {
        let f = self.pixel_f(&p.matrix());
        out.clear();
        out.extend(
            self.c
                .iter()
                .zip(self.sw)
                .map(|(q, w)| w * f.signed_sampson(q)),
        );
    }
}

fn cost(r: &[f64]) -> f64 {
    r.iter().map(|v| v * v).sum()
}

/// Sum of squared Sampson distances (px²) of `c` under `f`.
pub fn sampson_cost(f: &Fundamental, c: &[Correspondence]) -> f64 {
    c.iter().map(|q| f.sampson_error(q).powi(2)).sum()
}

/// Levenberg–Marquardt refinement of `f` on the Sampson distance of `c` (pass the RANSAC
/// inliers), keeping rank 2 exactly. The returned matrix (unit Frobenius norm) has a total
/// squared Sampson distance no larger than the input's. Errors: `NotEnough` below 8 points,
/// `NonFinite` for NaN/inf in `f` or `c`, `Invalid` for a zero matrix.
pub fn refine_fundamental(f: &Fundamental, c: &[Correspondence]) -> Result<Fundamental> {
    refine_fundamental_weighted(f, c, &vec![1.0; c.len()])
}

/// Weighted version of [`refine_fundamental`]: minimises `Σ w_i r_i²` (one weight >= 0 per
/// point, e.g. inverse variances or robust IRLS weights), never worse than the input in that
/// cost. Errors as [`refine_fundamental`], plus `Invalid` when the lengths differ.
pub fn refine_fundamental_weighted(
    f: &Fundamental,
    c: &[Correspondence],
    weights: &[f64],
) -> Result<Fundamental> {
    if weights.len() != c.len() {
        return Err(Error::invalid(
            "refinement weights",
            format!("{} weights for {} correspondences", weights.len(), c.len()),
        ));
    }
    if weights.iter().any(|w| !w.is_finite()) {
        return Err(Error::NonFinite("refinement weights".into()));
    }
    if c.len() < MIN_POINTS_F {
        return Err(Error::NotEnough {
            what: "correspondences to refine a fundamental matrix",
            needed: MIN_POINTS_F,
            got: c.len(),
        });
    }
    if let Some(i) = c.iter().position(|p| !p.is_finite()) {
        return Err(Error::NonFinite(format!("correspondence {i}")));
    }
    if !f.is_finite() {
        return Err(Error::NonFinite("fundamental matrix to refine".into()));
    }
    if f.0.norm() == 0.0 {
        return Err(Error::invalid("fundamental matrix to refine", "it is zero"));
    }
    let input = f.normalized();
    let sw: Vec<f64> = weights.iter().map(|w| w.max(0.0).sqrt()).collect();
    let weighted_cost = |f: &Fundamental| -> f64 {
        c.iter()
            .zip(weights)
            .map(|(q, w)| w * f.sampson_error(q).powi(2))
            .sum()
    };
    let input_cost = weighted_cost(&input);

    let col: Vec<_> = c.iter().map(|p| (p.color.x, p.color.y)).collect();
    let th: Vec<_> = c.iter().map(|p| (p.thermal.x, p.thermal.y)).collect();
    let (Some(tc), Some(tt)) = (hartley_normalization(&col), hartley_normalization(&th)) else {
        return Ok(input); // all points coincide: nothing to refine against
    };
    let (Some(tc_inv), Some(tt_inv)) = (tc.try_inverse(), tt.try_inverse()) else {
        return Ok(input);
    };
    let prob = Problem { c, sw: &sw, tc, tt };
    // F = Ttᵀ F̂ Tc  =>  F̂ = Tt⁻ᵀ F Tc⁻¹.
    let fhat = tt_inv.transpose() * input.0 * tc_inv;
    let Some(mut p) = Params::from_matrix(&(fhat / fhat.norm())) else {
        return Ok(input);
    };

    let n = c.len();
    let mut r = Vec::with_capacity(n);
    let mut rp = Vec::with_capacity(n);
    let mut rm = Vec::with_capacity(n);
    prob.residuals(&p, &mut r);
    let mut cur = cost(&r);
    let mut lambda = 1e-3;
    for _ in 0..MAX_ITERATIONS {
        if !cur.is_finite() {
            break;
        }
        // Jacobian by central differences, accumulated straight into JᵀJ and Jᵀr.
        let mut jac = vec![[0.0; 7]; n];
        for k in 0..7 {
            let mut d = SVector::<f64, 7>::zeros();
            d[k] = FD_STEP;
            prob.residuals(&p.step(&d), &mut rp);
            d[k] = -FD_STEP;
            prob.residuals(&p.step(&d), &mut rm);
            for i in 0..n {
                jac[i][k] = (rp[i] - rm[i]) / (2.0 * FD_STEP);
            }
        }
        let mut jtj = SMatrix::<f64, 7, 7>::zeros();
        let mut jtr = SVector::<f64, 7>::zeros();
        for (row, ri) in jac.iter().zip(&r) {
            for a in 0..7 {
                jtr[a] += row[a] * ri;
                for b in 0..7 {
                    jtj[(a, b)] += row[a] * row[b];
                }
            }
        }
        let mut improved = false;
        while lambda < 1e12 {
            let mut m = jtj;
            for a in 0..7 {
                m[(a, a)] += lambda * jtj[(a, a)].max(1e-12);
            }
            let Some(delta) = m.cholesky().map(|ch| ch.solve(&(-jtr))) else {
                lambda *= 10.0;
                continue;
            };
            let cand = p.step(&delta);
            prob.residuals(&cand, &mut rp);
            let new_cost = cost(&rp);
            if new_cost.is_finite() && new_cost < cur {
                let rel = (cur - new_cost) / cur.max(f64::MIN_POSITIVE);
                p = cand;
                std::mem::swap(&mut r, &mut rp);
                cur = new_cost;
                lambda = (lambda / 10.0).max(1e-12);
                improved = rel > REL_TOLERANCE;
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    let out = prob.pixel_f(&p.matrix()).normalized();
    if out.is_finite() && weighted_cost(&out) <= input_cost {
        Ok(out)
    } else {
        Ok(input)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::fundamental::fundamental_8point;
    use crate::geom::test_rig::Rig;
    use crate::rng::Rng;

    #[test]
    fn refinement_never_worse_and_usually_better_than_8point() {
        let mut better = 0;
        let trials = 40;
        let mut gain = Vec::new();
        for t in 0..trials {
            let mut rng = Rng::new(1000 + t);
            let rig = Rig::random(&mut rng, [160, 120]);
            let (noisy, _) = rig.correspondences(&mut rng, 60, 0.5);
            let f0 = fundamental_8point(&noisy).unwrap();
            let f1 = refine_fundamental(&f0, &noisy).unwrap();
            let (c0, c1) = (sampson_cost(&f0, &noisy), sampson_cost(&f1, &noisy));
            assert!(c1 <= c0, "trial {t}: {c1} > {c0}");
            assert!(f1.0.determinant().abs() < 1e-12);
            if c1 < 0.999 * c0 {
                better += 1;
            }
            gain.push(c1 / c0);
        }
        gain.sort_by(|a, b| a.total_cmp(b));
        eprintln!(
            "refine_fundamental: cost lowered in {better}/{trials} trials, median cost ratio {:.3}",
            gain[gain.len() / 2]
        );
        assert!(better >= trials * 8 / 10);
    }

    #[test]
    fn refinement_rejects_bad_input() {
        let f = Fundamental(Matrix3::identity());
        let c = vec![Correspondence::new(1.0, 2.0, 3.0, 4.0); 5];
        assert!(matches!(
            refine_fundamental(&f, &c),
            Err(Error::NotEnough { .. })
        ));
        let c = vec![Correspondence::new(1.0, 2.0, 3.0, 4.0); 9];
        assert!(matches!(
            refine_fundamental(&Fundamental(Matrix3::zeros()), &c),
            Err(Error::Invalid { .. })
        ));
        let mut m = Matrix3::identity();
        m[(1, 1)] = f64::NAN;
        assert!(matches!(
            refine_fundamental(&Fundamental(m), &c),
            Err(Error::NonFinite(_))
        ));
    }
}
