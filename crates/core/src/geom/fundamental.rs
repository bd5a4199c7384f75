//! The fundamental matrix between the colour and thermal cameras (paper §4: "A RANSAC
//! algorithm is first performed to remove outliers before the estimation of the fundamental
//! matrix. The epipoles are then obtained by decomposing the fundamental matrix.").
//!
//! Convention (CONTRACT.md): `x_tᵀ F x_c = 0` for a colour point `x_c` and its thermal point
//! `x_t`, so the thermal image plays the role of the "primed" image of Hartley & Zisserman.
//!
//! The paper does not say how F is estimated; the reading chosen is the textbook one:
//! normalised 8-point algorithm with rank 2 enforced by SVD (H&Z Alg. 11.1), inside an
//! 8-point MSAC loop on the Sampson distance, re-fitted on the inliers, then optionally refined
//! by Levenberg–Marquardt on the Sampson distance ([`super::refine_f`]).
//!
//! Degeneracies are errors, not wild matrices: fewer than 8 points, points collinear in either
//! view, and a scene whose correspondences all fit one homography (a plane, or a rig with no
//! baseline): there F is a one-parameter family and the epipoles are arbitrary.

use super::estimate_h::{homography_dlt, homography_ransac, transfer_error, COLLINEAR_RELATIVE};
use super::numeric::{
    apply_affine, hartley_normalization, null_vector5, null_vector9, principal_spread,
};
use super::ransac::{self, RansacConfig, RansacFit};
use super::refine_f::refine_fundamental;
use super::{ColorPx, Correspondence, Pt, ThermalPx};
use crate::{Error, Result};
use nalgebra::{Matrix3, Vector3};

/// Minimum number of correspondences of the 8-point algorithm.
pub const MIN_POINTS_F: usize = 8;

/// A scene is planar (F not determined) when a single homography explains at least this
/// fraction of the points that F explains, at the same pixel threshold.
pub const PLANAR_INLIER_FRACTION: f64 = 0.95;

/// Pixel threshold of the planar-scene check inside [`fundamental_8point`], which has no
/// RANSAC threshold of its own (the same value as `RansacConfig::default().threshold_px`).
pub const PLANAR_CHECK_PX: f64 = 1.0;

/// Ratio of the 8th to the 1st singular value of the normalised 8-point design matrix below
/// which the linear system is rank-deficient (noise-free planar or otherwise degenerate data).
const DESIGN_NULLITY_RATIO: f64 = 1e-9;

/// Re-fit / re-classify rounds after RANSAC.
const REFIT_ROUNDS: usize = 5;

/// A fundamental matrix with `x_tᵀ F x_c = 0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fundamental(pub Matrix3<f64>);

impl Fundamental {
    /// Epipolar line `F x_c` of a colour point in the thermal image.
    pub fn thermal_line(&self, c: Pt<ColorPx>) -> Vector3<f64> {
        self.0 * c.homogeneous()
    }

    /// Epipolar line `Fᵀ x_t` of a thermal point in the colour image.
    pub fn color_line(&self, t: Pt<ThermalPx>) -> Vector3<f64> {
        self.0.transpose() * t.homogeneous()
    }

    /// Algebraic residual `x_tᵀ F x_c`.
    pub fn algebraic(&self, c: &Correspondence) -> f64 {
        c.thermal
            .homogeneous()
            .dot(&(self.0 * c.color.homogeneous()))
    }

    /// Sampson distance in pixels, NOT squared: `|x_tᵀ F x_c| / sqrt((F x_c)₁² + (F x_c)₂² +
    /// (Fᵀ x_t)₁² + (Fᵀ x_t)₂²)`, the first-order approximation of the smallest total
    /// displacement (over both images together) that puts the pair on the epipolar geometry.
    pub fn sampson_error(&self, c: &Correspondence) -> f64 {
        self.signed_sampson(c).abs()
    }

    /// Sampson distance with the sign of the algebraic residual (for least squares).
    pub(crate) fn signed_sampson(&self, c: &Correspondence) -> f64 {
        let fx = self.0 * c.color.homogeneous();
        let ftx = self.0.transpose() * c.thermal.homogeneous();
        let num = c.thermal.homogeneous().dot(&fx);
        let den = (fx.x * fx.x + fx.y * fx.y + ftx.x * ftx.x + ftx.y * ftx.y).sqrt();
        if den > 0.0 {
            num / den
        } else {
            f64::INFINITY
        }
    }

    /// Distance in thermal pixels from the thermal point to the epipolar line `F x_c` of its
    /// colour point.
    pub fn epipolar_distance_thermal(&self, c: &Correspondence) -> f64 {
        let l = self.thermal_line(c.color);
        let n = l.x.hypot(l.y);
        if n > 0.0 {
            l.dot(&c.thermal.homogeneous()).abs() / n
        } else {
            f64::INFINITY
        }
    }

    /// Distance in colour pixels from the colour point to the epipolar line `Fᵀ x_t`.
    pub fn epipolar_distance_color(&self, c: &Correspondence) -> f64 {
        let l = self.color_line(c.thermal);
        let n = l.x.hypot(l.y);
        if n > 0.0 {
            l.dot(&c.color.homogeneous()).abs() / n
        } else {
            f64::INFINITY
        }
    }

    /// Epipoles `(e_c, e_t)` as unit homogeneous vectors: `F e_c = 0` (colour image, the
    /// image of the thermal camera's centre) and `Fᵀ e_t = 0` (thermal image). A third
    /// coordinate near 0 means an epipole at infinity (parallel rig).
    pub fn epipoles(&self) -> (Vector3<f64>, Vector3<f64>) {
        let svd = self.0.svd(true, true);
        let (u, v_t) = match (svd.u, svd.v_t) {
            (Some(u), Some(v)) => (u, v),
            _ => return (Vector3::zeros(), Vector3::zeros()),
        };
        let imin = svd.singular_values.imin();
        let ec: Vector3<f64> = v_t.row(imin).transpose();
        let et: Vector3<f64> = u.column(imin).into_owned();
        (canonical_sign(ec), canonical_sign(et))
    }

    /// Scaled to unit Frobenius norm, with the sign that makes the largest-magnitude entry
    /// positive (a canonical representative for comparison and output).
    pub fn normalized(&self) -> Fundamental {
        let n = self.0.norm();
        if !(n > 0.0 && n.is_finite()) {
            return *self;
        }
        let m = self.0 / n;
        let big = m
            .iter()
            .copied()
            .max_by(|a, b| a.abs().total_cmp(&b.abs()))
            .unwrap_or(1.0);
        Fundamental(if big < 0.0 { -m } else { m })
    }

    pub fn is_finite(&self) -> bool {
        self.0.iter().all(|v| v.is_finite())
    }
}

/// Sign so that the last nonzero-ish coordinate is positive (finite epipoles get z > 0).
fn canonical_sign(v: Vector3<f64>) -> Vector3<f64> {
    let key = if v.z.abs() > 1e-12 {
        v.z
    } else if v.x.abs() > 1e-12 {
        v.x
    } else {
        v.y
    };
    if key < 0.0 {
        -v
    } else {
        v
    }
}

fn check_input(c: &[Correspondence]) -> Result<()> {
    if c.len() < MIN_POINTS_F {
        return Err(Error::NotEnough {
            what: "correspondences for a fundamental matrix",
            needed: MIN_POINTS_F,
            got: c.len(),
        });
    }
    if let Some(i) = c.iter().position(|p| !p.is_finite()) {
        return Err(Error::NonFinite(format!("correspondence {i}")));
    }
    Ok(())
}

/// Errors when the points are collinear in either view: minor principal spread at most
/// `abs_px` pixels or `COLLINEAR_RELATIVE` of the major one.
fn check_collinear(c: &[Correspondence], abs_px: f64) -> Result<()> {
    let col: Vec<_> = c.iter().map(|p| (p.color.x, p.color.y)).collect();
    let th: Vec<_> = c.iter().map(|p| (p.thermal.x, p.thermal.y)).collect();
    for (name, pts) in [("colour", col), ("thermal", th)] {
        let (major, minor) = principal_spread(&pts);
        if minor <= abs_px.max(COLLINEAR_RELATIVE * major) {
            return Err(Error::degenerate(format!(
                "the {} correspondences are collinear in the {name} image (spread {minor:.3} px \
                 across the line): the fundamental matrix is not determined",
                pts.len()
            )));
        }
    }
    Ok(())
}

/// Globally normalised coordinates for the 8-point algorithm.
pub(crate) struct F8 {
    c: Vec<(f64, f64)>,
    t: Vec<(f64, f64)>,
    tc: Matrix3<f64>,
    tt: Matrix3<f64>,
}

impl F8 {
    pub(crate) fn new(c: &[Correspondence]) -> Result<F8> {
        let col: Vec<_> = c.iter().map(|p| (p.color.x, p.color.y)).collect();
        let th: Vec<_> = c.iter().map(|p| (p.thermal.x, p.thermal.y)).collect();
        let tc = hartley_normalization(&col)
            .ok_or_else(|| Error::degenerate("all colour points coincide"))?;
        let tt = hartley_normalization(&th)
            .ok_or_else(|| Error::degenerate("all thermal points coincide"))?;
        Ok(F8 {
            c: col.iter().map(|&p| apply_affine(&tc, p)).collect(),
            t: th.iter().map(|&p| apply_affine(&tt, p)).collect(),
            tc,
            tt,
        })
    }

    /// 8-point solution over the given indices, rank 2 enforced, in pixel coordinates.
    /// `None` when the linear system is rank-deficient.
    pub(crate) fn solve(&self, idx: impl Iterator<Item = usize>) -> Option<Fundamental> {
        let rows: Vec<[f64; 9]> = idx
            .map(|i| {
                let (xc, yc) = self.c[i];
                let (xt, yt) = self.t[i];
                [xt * xc, xt * yc, xt, yt * xc, yt * yc, yt, xc, yc, 1.0]
            })
            .collect();
        let (f, sv) = null_vector9(&rows)?;
        if sv[1] <= DESIGN_NULLITY_RATIO * sv[8] {
            return None;
        }
        let fhat = enforce_rank2(&Matrix3::from_row_slice(f.as_slice()))?;
        let f = self.tt.transpose() * fhat * self.tc;
        let f = Fundamental(f).normalized();
        f.is_finite().then_some(f)
    }
}

impl F8 {
    /// Affine fundamental matrix (epipoles at infinity: the parallel-projection model of
    /// §3.3, H&Z §14.2) through the given indices, `x_t a + y_t b + x_c c + y_c d + e = 0`.
    /// Four points determine it.
    pub(crate) fn solve_affine(&self, idx: impl Iterator<Item = usize>) -> Option<Fundamental> {
        let rows: Vec<[f64; 5]> = idx
            .map(|i| {
                let (xc, yc) = self.c[i];
                let (xt, yt) = self.t[i];
                [xt, yt, xc, yc, 1.0]
            })
            .collect();
        let (v, sv) = null_vector5(&rows)?;
        if sv[1] <= DESIGN_NULLITY_RATIO * sv[4] {
            return None;
        }
        let fhat = Matrix3::new(0.0, 0.0, v[0], 0.0, 0.0, v[1], v[2], v[3], v[4]);
        let f = Fundamental(self.tt.transpose() * fhat * self.tc).normalized();
        f.is_finite().then_some(f)
    }
}

/// Closest rank-2 matrix in Frobenius norm (zeroes the smallest singular value).
pub(crate) fn enforce_rank2(m: &Matrix3<f64>) -> Option<Matrix3<f64>> {
    let mut svd = m.svd(true, true);
    let imin = svd.singular_values.imin();
    svd.singular_values[imin] = 0.0;
    svd.recompose().ok()
}

/// Normalised 8-point fundamental matrix (H&Z Alg. 11.1) from at least 8 correspondences,
/// least squares on the algebraic error, rank 2 enforced by SVD; unit Frobenius norm.
///
/// Errors: `NotEnough` below 8, `NonFinite` for NaN/inf, `Degenerate` when the points are
/// collinear in either view or when one homography fits at least [`PLANAR_INLIER_FRACTION`]
/// of them within [`PLANAR_CHECK_PX`] thermal pixels (planar scene).
pub fn fundamental_8point(c: &[Correspondence]) -> Result<Fundamental> {
    check_input(c)?;
    check_collinear(c, 0.0)?;
    let f8 = F8::new(c)?;
    let f = f8.solve(0..c.len()).ok_or_else(|| {
        Error::degenerate(format!(
            "the {} correspondences do not determine a fundamental matrix (planar scene or \
             too few distinct points)",
            c.len()
        ))
    })?;
    check_planar_dlt(c, PLANAR_CHECK_PX)?;
    Ok(f)
}

fn as_pairs(c: &[Correspondence]) -> Vec<(Pt<ColorPx>, Pt<ThermalPx>)> {
    c.iter().map(|p| (p.color, p.thermal)).collect()
}

/// Planar check without RANSAC: a least-squares homography on all points.
fn check_planar_dlt(c: &[Correspondence], threshold_px: f64) -> Result<()> {
    let pairs = as_pairs(c);
    let Ok(h) = homography_dlt(&pairs) else {
        return Ok(()); // no homography at all: certainly not a plane
    };
    let fit = pairs
        .iter()
        .filter(|p| transfer_error(&h, p.0, p.1) < threshold_px)
        .count();
    planar_verdict(fit, c.len(), threshold_px)
}

fn planar_verdict(h_inliers: usize, f_inliers: usize, threshold_px: f64) -> Result<()> {
    if h_inliers as f64 >= PLANAR_INLIER_FRACTION * f_inliers as f64 {
        return Err(Error::degenerate(format!(
            "{h_inliers} of the {f_inliers} correspondences fit a single homography within \
             {threshold_px} px (a planar target or no baseline): the fundamental matrix and \
             epipoles are not determined; move the target through a range of depths"
        )));
    }
    Ok(())
}

/// Robust fundamental matrix: MSAC on the Sampson distance (threshold `cfg.threshold_px`,
/// adaptive sample count, seeded) over general 8-point hypotheses (rank 2 by SVD) alternated
/// with affine 4-point ones, with local optimisation (LO-RANSAC) of each new best hypothesis, then re-fitted on the inliers (8-point, polished by [`refine_fundamental`]) and
/// re-classified while the MSAC cost falls.
/// The returned model is thus already Sampson-refined on the returned inliers; calling
/// [`refine_fundamental`] again is harmless.
///
/// Errors: as [`fundamental_8point`]; the collinearity check runs on the inliers with the
/// threshold as noise floor, and the planar check compares a RANSAC homography's inlier count
/// with F's at the same threshold.
pub fn fundamental_ransac(
    c: &[Correspondence],
    cfg: &RansacConfig,
) -> Result<RansacFit<Fundamental>> {
    cfg.validate()?;
    check_input(c)?;
    check_collinear(c, 0.0)?;
    let f8 = F8::new(c)?;
    let mut parity = false;
    let best = ransac::run(
        c.len(),
        MIN_POINTS_F,
        cfg,
        |s| {
            // Alternate general 8-point hypotheses with affine 4-point ones (the first half of
            // the sample): with a short baseline the 8-point samples' epipoles scatter along
            // the baseline and rarely fall in the basin of a far (nearly parallel) solution,
            // while the affine model's epipoles at infinity start LO right there. Every
            // hypothesis is scored and locally optimised as a general F.
            parity = !parity;
            if parity {
                f8.solve(s.iter().copied())
            } else {
                f8.solve_affine(s.iter().copied().take(4))
            }
        },
        |f, i| f.sampson_error(&c[i]),
        |m, _| local_opt(c, m, cfg.threshold_px),
    )
    .ok_or_else(|| {
        Error::degenerate(format!(
            "no 8-point sample of the {} correspondences gives a fundamental matrix (planar \
             scene?)",
            c.len()
        ))
    })?;
    let mut model = best.model;
    let mut inliers = best.inliers;
    let resid = |f: &Fundamental, i: usize| f.sampson_error(&c[i]);
    let mut cost = ransac::msac_cost(&model, c.len(), cfg.threshold_px, &resid);
    for _ in 0..REFIT_ROUNDS {
        let Ok(f) = refit(c, &inliers) else { break };
        let new_cost = ransac::msac_cost(&f, c.len(), cfg.threshold_px, &resid);
        if new_cost >= cost {
            break;
        }
        cost = new_cost;
        model = f;
        inliers = c
            .iter()
            .map(|p| model.sampson_error(p) < cfg.threshold_px)
            .collect();
    }
    let n_in = count(&inliers);
    if n_in < MIN_POINTS_F {
        return Err(Error::NotEnough {
            what: "RANSAC inliers for a fundamental matrix",
            needed: MIN_POINTS_F,
            got: n_in,
        });
    }
    let sel: Vec<Correspondence> = c
        .iter()
        .zip(&inliers)
        .filter(|(_, &ok)| ok)
        .map(|(p, _)| *p)
        .collect();
    check_collinear(&sel, cfg.threshold_px)?;
    // Planar check: the best homography, at the same threshold (on the thermal transfer error,
    // comparable to F's residual), on all points.
    let hcfg = RansacConfig {
        seed: cfg.seed ^ 0x9E37_79B9_7F4A_7C15,
        ..*cfg
    };
    if let Ok(hfit) = homography_ransac(&as_pairs(c), &hcfg) {
        planar_verdict(hfit.inlier_count(), n_in, cfg.threshold_px)?;
    }
    Ok(RansacFit {
        model,
        inliers,
        iterations: best.iterations,
    })
}

/// Threshold multipliers of the local optimisation: re-fit on the inliers at a wide threshold,
/// then at narrower ones (Chum et al.'s iterative least squares). A hypothesis from a noisy
/// minimal sample fits only the neighbourhood of its sample; its inliers at the nominal
/// threshold are truncated, and re-fitting on them alone keeps that bias.
const LO_THRESHOLD_STEPS: [f64; 4] = [3.0, 2.0, 1.5, 1.0];

fn local_opt(c: &[Correspondence], m: &Fundamental, t: f64) -> Option<Fundamental> {
    let mut f = *m;
    for k in LO_THRESHOLD_STEPS {
        let inl: Vec<bool> = c.iter().map(|p| f.sampson_error(p) < k * t).collect();
        f = refit(c, &inl).ok()?;
    }
    Some(f)
}

/// Linear 8-point re-fit on the marked inliers, polished by Sampson LM: the linear fit alone
/// misclassifies borderline points when the parallax is small (low-resolution thermal, short
/// baseline).
fn refit(c: &[Correspondence], inliers: &[bool]) -> Result<Fundamental> {
    let sel: Vec<Correspondence> = c
        .iter()
        .zip(inliers)
        .filter(|(_, &ok)| ok)
        .map(|(p, _)| *p)
        .collect();
    if sel.len() < MIN_POINTS_F {
        return Err(Error::NotEnough {
            what: "inliers to re-fit F",
            needed: MIN_POINTS_F,
            got: sel.len(),
        });
    }
    let lin = F8::new(&sel)?
        .solve(0..sel.len())
        .ok_or_else(|| Error::degenerate("inliers do not determine F"))?;
    refine_fundamental(&lin, &sel)
}

fn count(v: &[bool]) -> usize {
    v.iter().filter(|&&b| b).count()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A hand-made rig: colour f = 500, principal point (320, 240); thermal f = 200,
    /// principal point (80, 60), centre C = (0.1, 0.01, 0) m: x_t ~ K_t (X - C), so
    /// F = K_t⁻ᵀ [t]ₓ K_c⁻¹ with t = -C.
    fn simple_points() -> (Vec<Correspondence>, Fundamental) {
        let (fc, ft) = (500.0, 200.0);
        let cc = Vector3::new(0.1, 0.01, 0.0);
        let mut out = Vec::new();
        for i in 0..20 {
            let x = -1.0 + 0.1 * i as f64;
            let y = -0.6 + 0.07 * ((i * 7) % 20) as f64;
            let z = 2.0 + 0.4 * ((i * 3) % 20) as f64;
            let (xc, yc) = (320.0 + fc * x / z, 240.0 + fc * y / z);
            let (xt, yt) = (80.0 + ft * (x - cc.x) / z, 60.0 + ft * (y - cc.y) / z);
            out.push(Correspondence::new(xc, yc, xt, yt));
        }
        let kc = Matrix3::new(fc, 0.0, 320.0, 0.0, fc, 240.0, 0.0, 0.0, 1.0);
        let kt = Matrix3::new(ft, 0.0, 80.0, 0.0, ft, 60.0, 0.0, 0.0, 1.0);
        let tx = (-cc).cross_matrix();
        let f = kt.try_inverse().unwrap().transpose() * tx * kc.try_inverse().unwrap();
        (out, Fundamental(f).normalized())
    }

    #[test]
    fn eight_point_exact_on_noise_free_points() {
        let (c, f_true) = simple_points();
        let f = fundamental_8point(&c).unwrap();
        let diff = (f.0 - f_true.0).norm().min((f.0 + f_true.0).norm());
        assert!(diff < 1e-8, "{f:?} vs {f_true:?}");
        for p in &c {
            assert!(f.epipolar_distance_thermal(p) < 1e-8);
            assert!(f.sampson_error(p) < 1e-8);
        }
        // Contract direction: x_t^T F x_c = 0, and the transposed matrix is not a solution.
        let wrong = Fundamental(f.0.transpose());
        assert!(c.iter().any(|p| wrong.epipolar_distance_thermal(p) > 1.0));
        // Translation parallel to the image planes: epipoles at infinity along (10, 1).
        let (ec, et) = f.epipoles();
        assert!(ec.z.abs() < 1e-9 && et.z.abs() < 1e-9);
        assert!((ec.y / ec.x - 0.1).abs() < 1e-9, "{ec:?}");
        assert!((f.0 * ec).norm() < 1e-9 && (f.0.transpose() * et).norm() < 1e-9);
        assert!((f.0.determinant()).abs() < 1e-12);
    }

    #[test]
    fn sampson_and_epipolar_distance_by_hand() {
        // F for pure horizontal shift (y_t = y_c): x_t^T F x_c = y_c - y_t, F = [e]x-like.
        let f = Fundamental(Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0));
        let c = Correspondence::new(10.0, 20.0, 5.0, 23.0);
        // residual -3; lines: F x_c = (0, -1, 20) -> distance 3 in thermal; Sampson 3/sqrt(2).
        assert!((f.epipolar_distance_thermal(&c) - 3.0).abs() < 1e-12);
        assert!((f.epipolar_distance_color(&c) - 3.0).abs() < 1e-12);
        assert!((f.sampson_error(&c) - 3.0 / 2f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn eight_point_errors() {
        let (c, _) = simple_points();
        assert!(matches!(
            fundamental_8point(&c[..7]),
            Err(Error::NotEnough {
                needed: 8,
                got: 7,
                ..
            })
        ));
        let mut bad = c.clone();
        bad[3].thermal.y = f64::INFINITY;
        assert!(matches!(fundamental_8point(&bad), Err(Error::NonFinite(_))));
        let line: Vec<_> = (0..12)
            .map(|i| {
                let s = i as f64;
                Correspondence::new(
                    10.0 + 20.0 * s,
                    30.0 + 10.0 * s,
                    5.0 + 3.0 * s,
                    (s * s) % 7.0,
                )
            })
            .collect();
        let e = fundamental_8point(&line).unwrap_err();
        assert!(
            matches!(&e, Error::Degenerate(m) if m.contains("collinear in the colour")),
            "{e}"
        );
        // Planar: all points through one homography.
        let h = Matrix3::new(0.25, 0.01, 4.0, -0.01, 0.26, 2.0, 1e-5, 2e-5, 1.0);
        let plane: Vec<_> = (0..30)
            .map(|i| {
                let (x, y) = ((i * 37 % 640) as f64, (i * 91 % 480) as f64);
                let v = h * Vector3::new(x, y, 1.0);
                Correspondence::new(x, y, v.x / v.z, v.y / v.z)
            })
            .collect();
        let e = fundamental_8point(&plane).unwrap_err();
        assert!(matches!(&e, Error::Degenerate(_)), "{e}");
    }
}
