//! Estimating a plane homography (paper §3.4, eq. 2: `x_1 = H x_2`) from point pairs: the
//! normalised direct linear transform (Hartley & Zisserman Alg. 4.2) and a RANSAC wrapper
//! (H&Z Alg. 4.6) that re-fits on the inliers. Also used by [`super::fundamental`] to detect a
//! planar scene, where the fundamental matrix is not determined.
//!
//! The residual is the forward transfer error `|b − H a|` in pixels of the target space `B`
//! (not the symmetric or Sampson error): it is what a caller warping `A` onto `B` sees, and
//! it is measured in the same pixels as the fundamental matrix's thermal epipolar distance
//! when `A` is colour and `B` thermal.

use super::numeric::{apply_affine, hartley_normalization, null_vector9, principal_spread};
use super::ransac::{self, RansacConfig, RansacFit};
use super::{Homography, Pt, Space};
use crate::{Error, Result};
use nalgebra::Matrix3;

/// Below this ratio of the second-smallest to the largest singular value of the normalised
/// design matrix, the points do not determine a homography (e.g. three of four collinear).
const DLT_NULLITY_RATIO: f64 = 1e-9;

/// Relative minor/major spread below which a point set counts as collinear in [`homography_dlt`]
/// (exact or near-exact collinearity; noisy data are judged against the RANSAC threshold).
pub(crate) const COLLINEAR_RELATIVE: f64 = 1e-6;

/// Maximum number of re-fit / re-classify rounds after RANSAC.
const REFIT_ROUNDS: usize = 5;

fn check_pairs<A: Space, B: Space>(pairs: &[(Pt<A>, Pt<B>)], needed: usize) -> Result<()> {
    if pairs.len() < needed {
        return Err(Error::NotEnough {
            what: "point pairs for a homography",
            needed,
            got: pairs.len(),
        });
    }
    if let Some(i) = pairs
        .iter()
        .position(|(a, b)| !(a.is_finite() && b.is_finite()))
    {
        return Err(Error::NonFinite(format!(
            "homography point pair {i} ({} -> {})",
            A::NAME,
            B::NAME
        )));
    }
    Ok(())
}

fn coords<S: Space>(p: &[Pt<S>]) -> Vec<(f64, f64)> {
    p.iter().map(|q| (q.x, q.y)).collect()
}

/// Normalised coordinates and the normalising matrices of both sides.
struct Normalised {
    a: Vec<(f64, f64)>,
    b: Vec<(f64, f64)>,
    ta: Matrix3<f64>,
    tb: Matrix3<f64>,
}

fn normalise<A: Space, B: Space>(pairs: &[(Pt<A>, Pt<B>)]) -> Result<Normalised> {
    let a: Vec<_> = pairs.iter().map(|(p, _)| (p.x, p.y)).collect();
    let b: Vec<_> = pairs.iter().map(|(_, q)| (q.x, q.y)).collect();
    let ta = hartley_normalization(&a).ok_or_else(|| {
        Error::degenerate(format!("all {} points coincide: no homography", A::NAME))
    })?;
    let tb = hartley_normalization(&b).ok_or_else(|| {
        Error::degenerate(format!("all {} points coincide: no homography", B::NAME))
    })?;
    Ok(Normalised {
        a: a.iter().map(|&p| apply_affine(&ta, p)).collect(),
        b: b.iter().map(|&p| apply_affine(&tb, p)).collect(),
        ta,
        tb,
    })
}

/// DLT on normalised coordinates for the given indices; the normalised-space matrix.
fn dlt_normalised(n: &Normalised, idx: impl Iterator<Item = usize>) -> Option<Matrix3<f64>> {
    let mut rows = Vec::new();
    for i in idx {
        let (x, y) = n.a[i];
        let (u, v) = n.b[i];
        rows.push([0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v]);
        rows.push([x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y, -u]);
    }
    let (h, sv) = null_vector9(&rows)?;
    if sv[1] <= DLT_NULLITY_RATIO * sv[8] {
        return None;
    }
    Some(Matrix3::from_row_slice(h.as_slice()))
}

fn denormalise<A: Space, B: Space>(n: &Normalised, hn: &Matrix3<f64>) -> Result<Homography<A, B>> {
    let tb_inv =
        n.tb.try_inverse()
            .ok_or_else(|| Error::degenerate("normalisation not invertible"))?;
    let h = Homography::from_matrix(tb_inv * hn * n.ta).map_err(|_| {
        Error::degenerate(format!("singular homography {} -> {}", A::NAME, B::NAME))
    })?;
    Ok(h.normalized())
}

/// Forward transfer error `|b − H a|` in pixels of `B` (infinite when `a` maps to infinity).
pub fn transfer_error<A: Space, B: Space>(h: &Homography<A, B>, a: Pt<A>, b: Pt<B>) -> f64 {
    h.apply(a).map_or(f64::INFINITY, |p| p.dist(&b))
}

/// Normalised DLT homography `b ~ H a` from at least 4 pairs `(a, b)` (least squares on
/// the algebraic error for more than 4). Errors: `NotEnough` below 4 pairs, `NonFinite` for
/// NaN/inf input, `Degenerate` for (near-)collinear points in either space or a singular result.
pub fn homography_dlt<A: Space, B: Space>(pairs: &[(Pt<A>, Pt<B>)]) -> Result<Homography<A, B>> {
    check_pairs(pairs, 4)?;
    let pa: Vec<_> = pairs.iter().map(|p| p.0).collect();
    let pb: Vec<_> = pairs.iter().map(|p| p.1).collect();
    for (name, pts) in [(A::NAME, coords(&pa)), (B::NAME, coords(&pb))] {
        let (major, minor) = principal_spread(&pts);
        if minor <= COLLINEAR_RELATIVE * major {
            return Err(Error::degenerate(format!(
                "{name} points are collinear: a homography is not determined"
            )));
        }
    }
    let n = normalise(pairs)?;
    let hn = dlt_normalised(&n, 0..pairs.len()).ok_or_else(|| {
        Error::degenerate(format!(
            "{} -> {} point pairs do not determine a homography (three or more collinear?)",
            A::NAME,
            B::NAME
        ))
    })?;
    denormalise(&n, &hn)
}

/// Robust homography `b ~ H a`: 4-point RANSAC on the forward transfer error (threshold
/// `cfg.threshold_px` in `B` pixels), then DLT re-fits on the inliers, re-classifying until
/// the inlier set stops growing. Errors as [`homography_dlt`], plus `Degenerate` when no
/// sample gives a model or the inliers are collinear within the threshold.
pub fn homography_ransac<A: Space, B: Space>(
    pairs: &[(Pt<A>, Pt<B>)],
    cfg: &RansacConfig,
) -> Result<RansacFit<Homography<A, B>>> {
    cfg.validate()?;
    check_pairs(pairs, 4)?;
    let n = normalise(pairs)?;
    let best = ransac::run(
        pairs.len(),
        4,
        cfg,
        |s| {
            let hn = dlt_normalised(&n, s.iter().copied())?;
            denormalise::<A, B>(&n, &hn).ok()
        },
        |h, i| transfer_error(h, pairs[i].0, pairs[i].1),
        |_, inl| {
            let hn = dlt_normalised(&n, (0..pairs.len()).filter(|&i| inl[i]))?;
            denormalise::<A, B>(&n, &hn).ok()
        },
    )
    .ok_or_else(|| {
        Error::degenerate(format!(
            "no 4-point sample of the {} pairs gives a homography {} -> {}",
            pairs.len(),
            A::NAME,
            B::NAME
        ))
    })?;
    let mut model = best.model;
    let mut inliers = best.inliers;
    for _ in 0..REFIT_ROUNDS {
        let sel: Vec<_> = pairs
            .iter()
            .zip(&inliers)
            .filter(|(_, &ok)| ok)
            .map(|(p, _)| *p)
            .collect();
        if sel.len() < 4 {
            break;
        }
        let Ok(h) = homography_dlt(&sel) else { break };
        let new: Vec<bool> = pairs
            .iter()
            .map(|p| transfer_error(&h, p.0, p.1) < cfg.threshold_px)
            .collect();
        let (old_count, new_count) = (count(&inliers), count(&new));
        if new_count < old_count {
            break;
        }
        let same = new == inliers;
        model = h;
        inliers = new;
        if same {
            break;
        }
    }
    let sel_a: Vec<_> = pairs
        .iter()
        .zip(&inliers)
        .filter(|(_, &ok)| ok)
        .map(|(p, _)| (p.0.x, p.0.y))
        .collect();
    let sel_b: Vec<_> = pairs
        .iter()
        .zip(&inliers)
        .filter(|(_, &ok)| ok)
        .map(|(p, _)| (p.1.x, p.1.y))
        .collect();
    for (name, pts) in [(A::NAME, sel_a), (B::NAME, sel_b)] {
        if principal_spread(&pts).1 <= cfg.threshold_px {
            return Err(Error::degenerate(format!(
                "the {} homography inliers are collinear in {name} (spread across the line <= {} px)",
                pts.len(),
                cfg.threshold_px
            )));
        }
    }
    Ok(RansacFit {
        model,
        inliers,
        iterations: best.iterations,
    })
}

fn count(v: &[bool]) -> usize {
    v.iter().filter(|&&b| b).count()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::{ColorPx, ThermalPx};
    use crate::rng::Rng;

    fn known_h() -> Homography<ColorPx, ThermalPx> {
        Homography::from_matrix(Matrix3::new(
            0.26, 0.01, 5.0, -0.008, 0.24, 3.0, 2e-5, -1e-5, 1.0,
        ))
        .unwrap()
    }

    fn pairs(
        h: &Homography<ColorPx, ThermalPx>,
        n: usize,
        sigma: f64,
        rng: &mut Rng,
    ) -> Vec<(Pt<ColorPx>, Pt<ThermalPx>)> {
        (0..n)
            .map(|_| {
                let a = Pt::new(rng.range(0.0, 640.0), rng.range(0.0, 480.0));
                let b = h.apply(a).unwrap();
                (
                    a,
                    Pt::new(b.x + sigma * rng.normal(), b.y + sigma * rng.normal()),
                )
            })
            .collect()
    }

    fn max_map_error(
        h1: &Homography<ColorPx, ThermalPx>,
        h2: &Homography<ColorPx, ThermalPx>,
    ) -> f64 {
        let mut worst: f64 = 0.0;
        for i in 0..=8 {
            for j in 0..=6 {
                let p = Pt::new(80.0 * i as f64, 80.0 * j as f64);
                worst = worst.max(h1.apply(p).unwrap().dist(&h2.apply(p).unwrap()));
            }
        }
        worst
    }

    #[test]
    fn dlt_recovers_known_homography_exactly_and_with_noise() {
        let h = known_h();
        let mut rng = Rng::new(11);
        let exact = homography_dlt(&pairs(&h, 4, 0.0, &mut rng)).unwrap();
        let e0 = max_map_error(&h, &exact);
        let noisy = homography_dlt(&pairs(&h, 200, 0.3, &mut rng)).unwrap();
        let e1 = max_map_error(&h, &noisy);
        eprintln!(
            "homography DLT: exact 4-point max error {e0:.2e} px, 200 pts sigma 0.3 -> {e1:.3} px"
        );
        assert!(e0 < 1e-8, "{e0}");
        assert!(e1 < 0.25, "{e1}");
    }

    #[test]
    fn ransac_rejects_outliers_and_is_reproducible() {
        let h = known_h();
        let mut rng = Rng::new(5);
        let mut p = pairs(&h, 200, 0.2, &mut rng);
        let mut truth = vec![true; p.len()];
        for (i, t) in truth.iter_mut().enumerate().take(60) {
            p[i].1 = Pt::new(rng.range(0.0, 160.0), rng.range(0.0, 120.0));
            *t = p[i].1.dist(&h.apply(p[i].0).unwrap()) < 1.0;
        }
        let cfg = RansacConfig::default();
        let fit = homography_ransac(&p, &cfg).unwrap();
        let fit2 = homography_ransac(&p, &cfg).unwrap();
        assert_eq!(fit, fit2);
        let agree = fit
            .inliers
            .iter()
            .zip(&truth)
            .filter(|(a, b)| a == b)
            .count();
        let err = max_map_error(&h, &fit.model);
        eprintln!(
            "homography RANSAC: {} iterations, {agree}/200 classified right, max map error {err:.3} px",
            fit.iterations
        );
        assert!(agree >= 196);
        assert!(err < 0.2);
    }

    #[test]
    fn dlt_errors() {
        let h = known_h();
        let mut rng = Rng::new(1);
        let p = pairs(&h, 3, 0.0, &mut rng);
        assert!(matches!(
            homography_dlt(&p),
            Err(Error::NotEnough {
                needed: 4,
                got: 3,
                ..
            })
        ));
        let mut p = pairs(&h, 6, 0.0, &mut rng);
        p[2].0.x = f64::NAN;
        assert!(matches!(homography_dlt(&p), Err(Error::NonFinite(_))));
        let line: Vec<_> = (0..6)
            .map(|i| {
                let a = Pt::<ColorPx>::new(10.0 * i as f64, 5.0 * i as f64 + 2.0);
                (a, h.apply(a).unwrap())
            })
            .collect();
        assert!(matches!(homography_dlt(&line), Err(Error::Degenerate(_))));
        // Three of four collinear.
        let mut p: Vec<_> = (0..3)
            .map(|i| {
                let a = Pt::<ColorPx>::new(10.0 * i as f64, 0.0);
                (a, h.apply(a).unwrap())
            })
            .collect();
        let a = Pt::new(5.0, 40.0);
        p.push((a, h.apply(a).unwrap()));
        assert!(matches!(homography_dlt(&p), Err(Error::Degenerate(_))));
    }
}
