//! Direct least-squares ellipse fitting (paper §4: "a least-square ellipse fitting algorithm
//! to determine the centers of the detected regions").
//!
//! The paper does not name its fitter; we use Fitzgibbon, Pilu & Fisher's direct
//! ellipse-specific fit in the numerically stable form of Halíř & Flusser (1998): the
//! scatter matrix is split into quadratic and linear blocks, the linear part is eliminated,
//! and the ellipse constraint `4ac − b² = 1` selects the one admissible eigenvector of a
//! 3×3 problem. Points are first translated to their centroid and scaled to unit RMS
//! radius, which keeps the scatter matrix well conditioned at any image size.
//!
//! Widely used fitters return a wild ellipse (or a hyperbola presented as one) on
//! near-degenerate input; here such input is refused with an error instead:
//! fewer than [`MIN_POINTS`] points, (near-)collinear points, a conic that is not a real
//! ellipse, an ellipse far larger than the point cloud (extrapolation from a nearly straight
//! arc), or points covering less than [`EllipseFitConfig::min_arc_deg`] of the ellipse.
//!
//! The residual is the RMS Sampson distance `|Q(x)| / |∇Q(x)|`, the first-order
//! approximation of the geometric distance from a point to the conic, in input units.

use crate::{Error, Result};
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// Five points determine a conic; a sixth is the least that over-determines it.
pub const MIN_POINTS: usize = 6;

/// Smallest allowed ratio of the point cloud's minor to major spread (normalised
/// coordinates). Below this the points are treated as collinear.
const COLLINEAR_RATIO: f64 = 1e-6;

/// An ellipse in image coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ellipse {
    /// Centre `(x, y)`.
    pub center: (f64, f64),
    /// Semi-axes `(major, minor)`, `major >= minor > 0`.
    pub axes: (f64, f64),
    /// Angle of the major axis from the +x axis, radians, in `(-π/2, π/2]` (y down, so a
    /// positive angle turns from +x towards +y).
    pub angle: f64,
}

impl Ellipse {
    /// Point at parameter `t` (radians) on the ellipse.
    pub fn point_at(&self, t: f64) -> (f64, f64) {
        let (a, b) = self.axes;
        let (s, c) = self.angle.sin_cos();
        let (u, v) = (a * t.cos(), b * t.sin());
        (self.center.0 + c * u - s * v, self.center.1 + s * u + c * v)
    }

    /// Area `π a b`.
    pub fn area(&self) -> f64 {
        std::f64::consts::PI * self.axes.0 * self.axes.1
    }

    /// Minor / major semi-axis ratio in `(0, 1]`.
    pub fn axis_ratio(&self) -> f64 {
        self.axes.1 / self.axes.0
    }

    /// Parametric angle of the point `(x, y)` as seen from the centre in the ellipse's
    /// own (unit-circle) frame.
    fn parameter_of(&self, x: f64, y: f64) -> f64 {
        let (s, c) = self.angle.sin_cos();
        let (dx, dy) = (x - self.center.0, y - self.center.1);
        let u = c * dx + s * dy;
        let v = -s * dx + c * dy;
        (v / self.axes.1).atan2(u / self.axes.0)
    }
}

/// Options of [`fit_ellipse_with`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct EllipseFitConfig {
    /// Least angular coverage (degrees of the ellipse's parameter) the points must span.
    /// A 180° arc still fixes the centre well; much shorter arcs leave it to noise.
    pub min_arc_deg: f64,
    /// Largest allowed ratio of the fitted major semi-axis to the point cloud's RMS radius
    /// about its centroid. A closed contour gives about 1.4 (circle: `a / (a/√2)`); a fit
    /// far beyond that extrapolates from a nearly straight arc.
    pub max_extrapolation: f64,
    /// Largest allowed RMS residual as a fraction of the fitted minor semi-axis. The direct
    /// fit always returns an ellipse, even for points on a hyperbola or a noisy flat arc; such
    /// a forced ellipse is thin and leaves residuals comparable to its own width.
    pub max_relative_residual: f64,
}

impl Default for EllipseFitConfig {
    fn default() -> Self {
        EllipseFitConfig {
            min_arc_deg: 120.0,
            max_extrapolation: 8.0,
            max_relative_residual: 0.1,
        }
    }
}

/// A fitted ellipse with its residual.
#[derive(Debug, Clone, PartialEq)]
pub struct EllipseFit {
    pub ellipse: Ellipse,
    /// Conic coefficients `[A, B, C, D, E, F]` of `A x² + B xy + C y² + D x + E y + F = 0`
    /// in input coordinates (defined up to scale; only ratios matter).
    pub conic: [f64; 6],
    /// RMS Sampson distance of the points to the conic, input units (pixels).
    pub rms_residual: f64,
    /// Angular coverage of the points, degrees of the ellipse parameter (360 = closed).
    pub arc_deg: f64,
    /// Number of points used.
    pub n_points: usize,
}

impl EllipseFit {
    /// Sampson distance of `(x, y)` to the fitted conic, input units.
    pub fn sampson_distance(&self, x: f64, y: f64) -> f64 {
        sampson(&self.conic, x, y)
    }
}

/// Fits an ellipse to `points` with the default [`EllipseFitConfig`].
pub fn fit_ellipse(points: &[(f64, f64)]) -> Result<EllipseFit> {
    fit_ellipse_with(points, &EllipseFitConfig::default())
}

/// Direct least-squares ellipse fit (Halíř–Flusser); see the module doc for what is refused.
pub fn fit_ellipse_with(points: &[(f64, f64)], cfg: &EllipseFitConfig) -> Result<EllipseFit> {
    let n = points.len();
    if n < MIN_POINTS {
        return Err(Error::NotEnough {
            what: "ellipse boundary points",
            needed: MIN_POINTS,
            got: n,
        });
    }
    if points.iter().any(|(x, y)| !x.is_finite() || !y.is_finite()) {
        return Err(Error::NonFinite("ellipse boundary points".into()));
    }

    // Normalise: centroid to the origin, RMS radius to 1.
    let nf = n as f64;
    let mx = points.iter().map(|p| p.0).sum::<f64>() / nf;
    let my = points.iter().map(|p| p.1).sum::<f64>() / nf;
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for &(x, y) in points {
        let (dx, dy) = (x - mx, y - my);
        sxx += dx * dx;
        sxy += dx * dy;
        syy += dy * dy;
    }
    let rms_radius = ((sxx + syy) / nf).sqrt();
    if rms_radius <= f64::EPSILON * (mx.abs() + my.abs() + 1.0) {
        return Err(Error::degenerate("ellipse fit: all points coincide"));
    }
    // Collinearity: smallest / largest eigenvalue of the 2x2 scatter.
    let tr = sxx + syy;
    let det = sxx * syy - sxy * sxy;
    let disc = ((tr * tr / 4.0) - det).max(0.0).sqrt();
    let (l_max, l_min) = (tr / 2.0 + disc, (tr / 2.0 - disc).max(0.0));
    if l_min <= COLLINEAR_RATIO * COLLINEAR_RATIO * l_max {
        return Err(Error::degenerate("ellipse fit: points are collinear"));
    }
    let s = 1.0 / rms_radius;
    let norm: Vec<(f64, f64)> = points
        .iter()
        .map(|&(x, y)| ((x - mx) * s, (y - my) * s))
        .collect();

    // Halíř–Flusser: D1 = [x², xy, y²], D2 = [x, y, 1].
    let mut s1 = Matrix3::<f64>::zeros();
    let mut s2 = Matrix3::<f64>::zeros();
    let mut s3 = Matrix3::<f64>::zeros();
    for &(x, y) in &norm {
        let d1 = Vector3::new(x * x, x * y, y * y);
        let d2 = Vector3::new(x, y, 1.0);
        s1 += d1 * d1.transpose();
        s2 += d1 * d2.transpose();
        s3 += d2 * d2.transpose();
    }
    let s3_inv = s3
        .try_inverse()
        .ok_or_else(|| Error::degenerate("ellipse fit: singular linear scatter"))?;
    let t = -s3_inv * s2.transpose();
    let m = s1 + s2 * t;
    // Premultiply by C1⁻¹ where C1 = [[0,0,2],[0,-1,0],[2,0,0]].
    let mut mm = Matrix3::<f64>::zeros();
    for j in 0..3 {
        mm[(0, j)] = m[(2, j)] / 2.0;
        mm[(1, j)] = -m[(1, j)];
        mm[(2, j)] = m[(0, j)] / 2.0;
    }
    let a1 = admissible_eigenvector(&mm).ok_or_else(|| {
        Error::degenerate("ellipse fit: no elliptic solution (hyperbola or degenerate conic)")
    })?;
    let a2 = t * a1;
    let cn = [a1[0], a1[1], a1[2], a2[0], a2[1], a2[2]];
    if cn.iter().any(|v| !v.is_finite()) {
        return Err(Error::degenerate("ellipse fit: non-finite conic"));
    }

    let en = conic_to_ellipse(&cn)
        .ok_or_else(|| Error::degenerate("ellipse fit: conic is not a real ellipse"))?;
    if en.axes.0 > cfg.max_extrapolation {
        return Err(Error::degenerate(format!(
            "ellipse fit: major semi-axis {:.3} times the points' RMS radius exceeds {} (arc too flat)",
            en.axes.0, cfg.max_extrapolation
        )));
    }

    // Back to input coordinates: x = m + x'/s. Conic in input coords by substitution.
    let ellipse = Ellipse {
        center: (mx + en.center.0 / s, my + en.center.1 / s),
        axes: (en.axes.0 / s, en.axes.1 / s),
        angle: en.angle,
    };
    let conic = denormalise_conic(&cn, mx, my, s);

    let arc_deg = arc_coverage_deg(&ellipse, points);
    if arc_deg < cfg.min_arc_deg {
        return Err(Error::degenerate(format!(
            "ellipse fit: points cover {arc_deg:.0}° of the ellipse, need {}°",
            cfg.min_arc_deg
        )));
    }

    let ss: f64 = norm.iter().map(|&(x, y)| sampson(&cn, x, y).powi(2)).sum();
    let rms_residual = (ss / nf).sqrt() / s;
    if rms_residual > cfg.max_relative_residual * ellipse.axes.1 {
        return Err(Error::degenerate(format!(
            "ellipse fit: RMS residual {rms_residual:.3} exceeds {} of the minor semi-axis {:.3} (points are not on an ellipse)",
            cfg.max_relative_residual, ellipse.axes.1
        )));
    }
    Ok(EllipseFit {
        ellipse,
        conic,
        rms_residual,
        arc_deg,
        n_points: n,
    })
}

/// The eigenvector of the reduced 3×3 problem with `4ac − b² > 0` (Fitzgibbon's constraint).
/// Among several admissible ones (possible only with noise-free degenerate data) the one
/// with the smallest non-negative eigenvalue is the least-squares solution.
fn admissible_eigenvector(m: &Matrix3<f64>) -> Option<Vector3<f64>> {
    let eig = m.complex_eigenvalues();
    let mut best: Option<(f64, Vector3<f64>)> = None;
    let scale = m.abs().max().max(f64::MIN_POSITIVE);
    for z in eig.iter() {
        if z.im.abs() > 1e-9 * scale.max(z.re.abs()) {
            continue;
        }
        let lambda = z.re;
        let Some(v) = null_vector(&(m - Matrix3::identity() * lambda)) else {
            continue;
        };
        let cond = 4.0 * v[0] * v[2] - v[1] * v[1];
        if cond > 0.0 && best.as_ref().is_none_or(|(l, _)| lambda < *l) {
            best = Some((lambda, v));
        }
    }
    best.map(|(_, v)| v)
}

/// Unit vector spanning the (numerical) null space of a rank-2 3×3 matrix: the largest
/// cross product of two of its rows.
fn null_vector(a: &Matrix3<f64>) -> Option<Vector3<f64>> {
    let r: [Vector3<f64>; 3] = [
        a.row(0).transpose(),
        a.row(1).transpose(),
        a.row(2).transpose(),
    ];
    let cands = [r[0].cross(&r[1]), r[0].cross(&r[2]), r[1].cross(&r[2])];
    let best = cands
        .iter()
        .max_by(|p, q| p.norm_squared().total_cmp(&q.norm_squared()))?;
    let n = best.norm();
    if n > 0.0 && n.is_finite() {
        Some(best / n)
    } else {
        None
    }
}

/// Geometric parameters of the conic `[A, B, C, D, E, F]`, or `None` when it is not a real,
/// non-degenerate ellipse.
pub fn conic_to_ellipse(c: &[f64; 6]) -> Option<Ellipse> {
    let [a, b, cc, d, e, f] = *c;
    let det = 4.0 * a * cc - b * b;
    if det.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    // Centre: gradient zero.
    let x0 = (b * e - 2.0 * cc * d) / det;
    let y0 = (b * d - 2.0 * a * e) / det;
    let f0 = f + (d * x0 + e * y0) / 2.0;
    // Eigen-decomposition of [[a, b/2], [b/2, c]].
    let tr = a + cc;
    let disc = (((a - cc) / 2.0).powi(2) + (b / 2.0).powi(2)).sqrt();
    let l1 = tr / 2.0 - disc; // smaller eigenvalue: major axis
    let l2 = tr / 2.0 + disc;
    let r1 = -f0 / l1;
    let r2 = -f0 / l2;
    if !(r1 > 0.0 && r2 > 0.0 && r1.is_finite() && r2.is_finite()) {
        return None;
    }
    // Eigenvector of l1: (b/2, l1 - a) or (l1 - c, b/2).
    let (vx, vy) = if (l1 - a).abs() + (b / 2.0).abs() >= (l1 - cc).abs() + (b / 2.0).abs() {
        (b / 2.0, l1 - a)
    } else {
        (l1 - cc, b / 2.0)
    };
    let mut angle = if vx == 0.0 && vy == 0.0 {
        0.0
    } else {
        vy.atan2(vx)
    };
    let half_pi = std::f64::consts::FRAC_PI_2;
    if angle > half_pi {
        angle -= std::f64::consts::PI;
    } else if angle <= -half_pi {
        angle += std::f64::consts::PI;
    }
    Some(Ellipse {
        center: (x0, y0),
        axes: (r1.sqrt(), r2.sqrt()),
        angle,
    })
}

/// The conic in normalised coordinates `x' = s (x − m)` rewritten in input coordinates.
fn denormalise_conic(c: &[f64; 6], mx: f64, my: f64, s: f64) -> [f64; 6] {
    let [a, b, cc, d, e, f] = *c;
    // Substitute x' = s x − s mx, y' = s y − s my.
    let (px, py) = (-s * mx, -s * my);
    let a_ = a * s * s;
    let b_ = b * s * s;
    let c_ = cc * s * s;
    let d_ = 2.0 * a * s * px + b * s * py + d * s;
    let e_ = 2.0 * cc * s * py + b * s * px + e * s;
    let f_ = a * px * px + b * px * py + cc * py * py + d * px + e * py + f;
    [a_, b_, c_, d_, e_, f_]
}

fn sampson(c: &[f64; 6], x: f64, y: f64) -> f64 {
    let [a, b, cc, d, e, f] = *c;
    let q = a * x * x + b * x * y + cc * y * y + d * x + e * y + f;
    let gx = 2.0 * a * x + b * y + d;
    let gy = b * x + 2.0 * cc * y + e;
    let g = gx.hypot(gy);
    if g > 0.0 {
        q.abs() / g
    } else {
        q.abs().sqrt()
    }
}

/// Degrees of the ellipse's parameter covered by the points: 360 minus the largest gap.
fn arc_coverage_deg(e: &Ellipse, points: &[(f64, f64)]) -> f64 {
    let mut ts: Vec<f64> = points.iter().map(|&(x, y)| e.parameter_of(x, y)).collect();
    ts.sort_by(f64::total_cmp);
    let tau = std::f64::consts::TAU;
    let mut gap = ts[0] + tau - ts[ts.len() - 1];
    for w in ts.windows(2) {
        gap = gap.max(w[1] - w[0]);
    }
    (tau - gap).to_degrees()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn sample(
        e: &Ellipse,
        n: usize,
        t0: f64,
        t1: f64,
        noise: f64,
        rng: &mut Rng,
    ) -> Vec<(f64, f64)> {
        (0..n)
            .map(|i| {
                let t = t0 + (t1 - t0) * (i as f64 + 0.5) / n as f64;
                let (x, y) = e.point_at(t);
                (x + noise * rng.normal(), y + noise * rng.normal())
            })
            .collect()
    }

    fn random_ellipse(rng: &mut Rng) -> Ellipse {
        let a = rng.range(5.0, 80.0);
        Ellipse {
            center: (rng.range(-500.0, 1500.0), rng.range(-500.0, 1500.0)),
            axes: (a, a * rng.range(0.4, 1.0)),
            angle: rng.range(-1.5, 1.5),
        }
    }

    #[test]
    fn exact_points_recover_the_ellipse() {
        let e = Ellipse {
            center: (320.5, 241.25),
            axes: (40.0, 25.0),
            angle: 0.6,
        };
        let mut rng = Rng::new(1);
        let f = fit_ellipse(&sample(&e, 50, 0.0, std::f64::consts::TAU, 0.0, &mut rng)).unwrap();
        let g = f.ellipse;
        assert!((g.center.0 - e.center.0).abs() < 1e-8);
        assert!((g.center.1 - e.center.1).abs() < 1e-8);
        assert!((g.axes.0 - 40.0).abs() < 1e-8 && (g.axes.1 - 25.0).abs() < 1e-8);
        assert!((g.angle - 0.6).abs() < 1e-8);
        assert!(f.rms_residual < 1e-8);
        assert!(f.arc_deg > 350.0);
        // Conic in input coordinates vanishes on the ellipse.
        let (x, y) = e.point_at(1.0);
        assert!(f.sampson_distance(x, y) < 1e-8);
    }

    #[test]
    fn circle_angle_is_finite_and_axes_equal() {
        let e = Ellipse {
            center: (10.0, -4.0),
            axes: (7.0, 7.0),
            angle: 0.0,
        };
        let mut rng = Rng::new(2);
        let f = fit_ellipse(&sample(&e, 40, 0.0, std::f64::consts::TAU, 0.0, &mut rng)).unwrap();
        assert!((f.ellipse.axes.0 - 7.0).abs() < 1e-8);
        assert!((f.ellipse.axes.1 - 7.0).abs() < 1e-8);
        assert!(f.ellipse.angle.is_finite());
    }

    /// Closed contours, 0.1 px noise: 200 random ellipses, 95 % with centre within 0.05 px.
    #[test]
    fn noisy_closed_contours_statistical() {
        let mut rng = Rng::new(3);
        let mut errs = Vec::new();
        for _ in 0..200 {
            let e = random_ellipse(&mut rng);
            let n = (e.axes.0 * 4.0) as usize + 8;
            let pts = sample(&e, n, 0.0, std::f64::consts::TAU, 0.1, &mut rng);
            let f = fit_ellipse(&pts).unwrap();
            let d = (f.ellipse.center.0 - e.center.0).hypot(f.ellipse.center.1 - e.center.1);
            errs.push(d);
            assert!(
                (f.rms_residual - 0.1).abs() < 0.05,
                "rms {}",
                f.rms_residual
            );
        }
        errs.sort_by(f64::total_cmp);
        let p95 = errs[189];
        eprintln!(
            "closed contours, 0.1 px noise: median centre error {:.4} px, p95 {:.4} px",
            errs[100], p95
        );
        assert!(p95 < 0.05, "p95 {p95}");
    }

    /// 180° arcs, 0.1 px noise: 200 random ellipses (semi-major ≥ 10 px), 95 % with centre
    /// within 0.5 px.
    #[test]
    fn half_arcs_recover_centre() {
        let mut rng = Rng::new(4);
        let mut errs = Vec::new();
        for _ in 0..200 {
            let mut e = random_ellipse(&mut rng);
            e.axes.0 = e.axes.0.max(10.0);
            e.axes.1 = e.axes.1.max(0.5 * e.axes.0);
            let t0 = rng.range(0.0, std::f64::consts::TAU);
            let n = (e.axes.0 * 2.0) as usize + 8;
            let pts = sample(&e, n, t0, t0 + std::f64::consts::PI, 0.1, &mut rng);
            let f = fit_ellipse(&pts).unwrap();
            errs.push((f.ellipse.center.0 - e.center.0).hypot(f.ellipse.center.1 - e.center.1));
        }
        errs.sort_by(f64::total_cmp);
        eprintln!(
            "180° arcs, 0.1 px noise: median centre error {:.3} px, p95 {:.3} px",
            errs[100], errs[189]
        );
        assert!(errs[189] < 0.5, "p95 {}", errs[189]);
    }

    #[test]
    fn too_few_points_rejected() {
        let pts = [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0), (0.5, 2.0)];
        assert!(matches!(
            fit_ellipse(&pts),
            Err(Error::NotEnough { got: 5, .. })
        ));
    }

    #[test]
    fn collinear_and_coincident_rejected() {
        let line: Vec<(f64, f64)> = (0..20).map(|i| (i as f64, 2.0 * i as f64 + 1.0)).collect();
        assert!(matches!(fit_ellipse(&line), Err(Error::Degenerate(_))));
        // Nearly collinear: 1e-9 px wobble on a 20 px line.
        let near: Vec<(f64, f64)> = (0..20)
            .map(|i| (i as f64, 3.0 + 1e-9 * ((i % 2) as f64)))
            .collect();
        assert!(fit_ellipse(&near).is_err());
        let same = vec![(5.0, 5.0); 10];
        assert!(matches!(fit_ellipse(&same), Err(Error::Degenerate(_))));
    }

    #[test]
    fn non_finite_rejected() {
        let mut pts: Vec<(f64, f64)> = (0..10).map(|i| (i as f64, (i * i) as f64)).collect();
        pts[3].1 = f64::NAN;
        assert!(matches!(fit_ellipse(&pts), Err(Error::NonFinite(_))));
    }

    #[test]
    fn hyperbola_points_rejected() {
        // Points on both branches of x² − y² = 1: no ellipse explains them.
        let mut pts = Vec::new();
        for i in -5..=5 {
            let y = i as f64 * 0.4;
            let x = (1.0 + y * y).sqrt();
            pts.push((x, y));
            pts.push((-x, y));
        }
        match fit_ellipse(&pts) {
            Err(_) => {}
            Ok(f) => panic!("hyperbola accepted as {:?}", f.ellipse),
        }
    }

    #[test]
    fn short_arc_rejected() {
        let e = Ellipse {
            center: (100.0, 100.0),
            axes: (50.0, 30.0),
            angle: 0.3,
        };
        let mut rng = Rng::new(5);
        // 30° arc with noise: fit would be ill-determined.
        for seed in 0..20 {
            let mut r = Rng::new(seed);
            let t0 = r.range(0.0, 6.0);
            let pts = sample(&e, 30, t0, t0 + 30f64.to_radians(), 0.2, &mut rng);
            let r = fit_ellipse(&pts);
            assert!(r.is_err(), "short arc accepted (seed {seed}): {r:?}");
        }
    }

    proptest::proptest! {
        /// Fitting commutes with similarity transforms of the points (the normalisation
        /// makes the fit independent of where and how large the ellipse is).
        #[test]
        fn fit_is_similarity_equivariant(
            cx in -2000.0f64..2000.0, cy in -2000.0f64..2000.0,
            a in 3.0f64..300.0, ratio in 0.3f64..1.0, angle in -1.5f64..1.5,
            tx in -500.0f64..500.0, ty in -500.0f64..500.0, rot in -3.1f64..3.1, scale in 0.1f64..10.0,
            seed in 0u64..1000,
        ) {
            let e = Ellipse { center: (cx, cy), axes: (a, a * ratio), angle };
            let mut rng = Rng::new(seed);
            let pts = sample(&e, 40, 0.0, std::f64::consts::TAU, 0.02 * a, &mut rng);
            let (s, c) = rot.sin_cos();
            let map = |(x, y): (f64, f64)| (scale * (c * x - s * y) + tx, scale * (s * x + c * y) + ty);
            let moved: Vec<(f64, f64)> = pts.iter().map(|&p| map(p)).collect();
            let cfg = EllipseFitConfig { max_relative_residual: 1.0, ..Default::default() };
            let f1 = fit_ellipse_with(&pts, &cfg).unwrap();
            let f2 = fit_ellipse_with(&moved, &cfg).unwrap();
            let mc = map(f1.ellipse.center);
            let tol = 1e-6 * scale * (a + cx.abs() + cy.abs());
            proptest::prop_assert!((f2.ellipse.center.0 - mc.0).abs() < tol + 1e-9);
            proptest::prop_assert!((f2.ellipse.center.1 - mc.1).abs() < tol + 1e-9);
            proptest::prop_assert!((f2.ellipse.axes.0 - scale * f1.ellipse.axes.0).abs() < 1e-6 * scale * a);
            proptest::prop_assert!((f2.rms_residual - scale * f1.rms_residual).abs() < 1e-6 * scale * a);
        }
    }

    #[test]
    fn conic_roundtrip_via_parameters() {
        // Conic of a known ellipse, built by hand, converts back.
        let e = Ellipse {
            center: (3.0, -2.0),
            axes: (5.0, 2.0),
            angle: -0.4,
        };
        let mut rng = Rng::new(6);
        let f = fit_ellipse(&sample(&e, 30, 0.0, 6.0, 0.0, &mut rng)).unwrap();
        let g = conic_to_ellipse(&f.conic).unwrap();
        assert!((g.center.0 - 3.0).abs() < 1e-7 && (g.center.1 + 2.0).abs() < 1e-7);
        assert!((g.angle + 0.4).abs() < 1e-7);
    }
}
