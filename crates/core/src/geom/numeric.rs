//! Numerical helpers shared by the estimators of paper §4: Hartley's point normalisation,
//! null vectors of small design matrices and a point-spread (collinearity) measure.

use nalgebra::{DMatrix, Matrix3, SVector};

/// Hartley normalisation: the similarity that moves the centroid of `pts` to the origin and
/// scales their mean distance from it to √2. `None` when the points all coincide (or are
/// not finite), since no such map exists.
pub(crate) fn hartley_normalization(pts: &[(f64, f64)]) -> Option<Matrix3<f64>> {
    if pts.is_empty() {
        return None;
    }
    let n = pts.len() as f64;
    let (sx, sy) = pts
        .iter()
        .fold((0.0, 0.0), |(a, b), &(x, y)| (a + x, b + y));
    let (cx, cy) = (sx / n, sy / n);
    let mean_dist = pts
        .iter()
        .map(|&(x, y)| (x - cx).hypot(y - cy))
        .sum::<f64>()
        / n;
    if !(mean_dist.is_finite() && mean_dist > 1e-12 * (1.0 + cx.abs() + cy.abs())) {
        return None;
    }
    let s = std::f64::consts::SQRT_2 / mean_dist;
    Some(Matrix3::new(
        s,
        0.0,
        -s * cx,
        0.0,
        s,
        -s * cy,
        0.0,
        0.0,
        1.0,
    ))
}

/// Applies a normalising matrix (affine, last row 0 0 1) to a point.
#[inline]
pub(crate) fn apply_affine(t: &Matrix3<f64>, (x, y): (f64, f64)) -> (f64, f64) {
    (
        t[(0, 0)] * x + t[(0, 1)] * y + t[(0, 2)],
        t[(1, 0)] * x + t[(1, 1)] * y + t[(1, 2)],
    )
}

/// Right null vector of a design matrix with 9 columns (unit norm), and the singular values
/// sorted ascending (padded with zeros when there are fewer than 9 rows, so the smallest
/// ones reveal the nullity).
pub(crate) fn null_vector9(rows: &[[f64; 9]]) -> Option<(SVector<f64, 9>, [f64; 9])> {
    let m = rows.len().max(9);
    let mut a = DMatrix::<f64>::zeros(m, 9);
    for (i, r) in rows.iter().enumerate() {
        for (j, v) in r.iter().enumerate() {
            a[(i, j)] = *v;
        }
    }
    let svd = a.svd(false, true);
    let v_t = svd.v_t?;
    let mut order: Vec<usize> = (0..svd.singular_values.len()).collect();
    order.sort_by(|&i, &j| svd.singular_values[i].total_cmp(&svd.singular_values[j]));
    let mut sv = [0.0; 9];
    for (k, &i) in order.iter().enumerate().take(9) {
        sv[k] = svd.singular_values[i];
    }
    let imin = order[0];
    let v = SVector::<f64, 9>::from_iterator(v_t.row(imin).iter().copied());
    v.iter().all(|x| x.is_finite()).then_some((v, sv))
}

/// Right null vector of a design matrix with 5 columns (see [`null_vector9`]).
pub(crate) fn null_vector5(rows: &[[f64; 5]]) -> Option<(SVector<f64, 5>, [f64; 5])> {
    let m = rows.len().max(5);
    let mut a = DMatrix::<f64>::zeros(m, 5);
    for (i, r) in rows.iter().enumerate() {
        for (j, v) in r.iter().enumerate() {
            a[(i, j)] = *v;
        }
    }
    let svd = a.svd(false, true);
    let v_t = svd.v_t?;
    let mut order: Vec<usize> = (0..svd.singular_values.len()).collect();
    order.sort_by(|&i, &j| svd.singular_values[i].total_cmp(&svd.singular_values[j]));
    let mut sv = [0.0; 5];
    for (k, &i) in order.iter().enumerate().take(5) {
        sv[k] = svd.singular_values[i];
    }
    let v = SVector::<f64, 5>::from_iterator(v_t.row(order[0]).iter().copied());
    v.iter().all(|x| x.is_finite()).then_some((v, sv))
}

/// Standard deviations of a point set along its major and minor principal axes. The minor
/// one is ~0 for collinear points.
pub(crate) fn principal_spread(pts: &[(f64, f64)]) -> (f64, f64) {
    if pts.is_empty() {
        return (0.0, 0.0);
    }
    let n = pts.len() as f64;
    let (sx, sy) = pts
        .iter()
        .fold((0.0, 0.0), |(a, b), &(x, y)| (a + x, b + y));
    let (cx, cy) = (sx / n, sy / n);
    let (mut cxx, mut cxy, mut cyy) = (0.0, 0.0, 0.0);
    for &(x, y) in pts {
        let (dx, dy) = (x - cx, y - cy);
        cxx += dx * dx;
        cxy += dx * dy;
        cyy += dy * dy;
    }
    let (cxx, cxy, cyy) = (cxx / n, cxy / n, cyy / n);
    let tr = cxx + cyy;
    let disc = ((cxx - cyy).powi(2) + 4.0 * cxy * cxy).sqrt();
    let l1 = 0.5 * (tr + disc);
    let l2 = (0.5 * (tr - disc)).max(0.0);
    (l1.sqrt(), l2.sqrt())
}

/// Median of a slice (sorts a copy); NaN for an empty slice.
#[allow(dead_code)]
pub(crate) fn median(values: &[f64]) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    let mut v = values.to_vec();
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normalisation_centres_and_scales() {
        let pts = [(10.0, 20.0), (30.0, 20.0), (20.0, 40.0), (0.0, 0.0)];
        let t = hartley_normalization(&pts).unwrap();
        let q: Vec<_> = pts.iter().map(|&p| apply_affine(&t, p)).collect();
        let (mx, my) = q.iter().fold((0.0, 0.0), |(a, b), &(x, y)| (a + x, b + y));
        assert!(mx.abs() < 1e-12 && my.abs() < 1e-12);
        let md = q.iter().map(|&(x, y)| x.hypot(y)).sum::<f64>() / 4.0;
        assert!((md - std::f64::consts::SQRT_2).abs() < 1e-12);
        assert!(hartley_normalization(&[(1.0, 1.0), (1.0, 1.0)]).is_none());
    }

    #[test]
    fn spread_of_collinear_points_is_zero() {
        let pts: Vec<_> = (0..10).map(|i| (i as f64, 2.0 * i as f64 + 1.0)).collect();
        let (a, b) = principal_spread(&pts);
        assert!(a > 1.0 && b < 1e-9);
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
    }
}
