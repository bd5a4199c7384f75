//! Uncalibrated rectification of the colour/thermal pair (paper §4: "Hartley's method for
//! rectifying noncalibrated cameras is applied \[22\] ... the two homographies that maps the
//! epipoles to infinity"; §3.4 eq. 3) and the disparity range of §5.
//!
//! Method: Hartley 1999, "Theory and practice of projective rectification", as in Hartley &
//! Zisserman §11.12. With the contract's `x_tᵀ F x_c = 0`, the thermal image is H&Z's primed
//! image:
//! 1. `H_t = G R T` sends the thermal epipole `e_t` to infinity `(1, 0, 0)` with least
//!    distortion near the thermal image centre: `T` moves the centre to the origin, `R` rotates
//!    the epipole onto the x axis (by the smaller angle, |θ| ≤ 90°, so a camera on either side
//!    keeps the image upright), `G = [[1,0,0],[0,1,0],[−1/f,0,1]]` with `(f, 0, 1)` the rotated
//!    epipole.
//! 2. The matched colour map is `H_c = H_A H_t M` with `F ∝ [e_t]ₓ M`, `M = [e_t]ₓ F`. Only rows
//!    2 and 3 of `H_t M` matter (they fix the rectified y and the projective part); row 1 is
//!    found by linear least squares minimising `Σ (x'_c − x'_t)²` over the inliers, which is
//!    H&Z's `H_A = [[a,b,c],[0,1,0],[0,0,1]]` fit (rows of a non-singular `H_t M` span R³).
//! 3. One shared frame: a common `S = [[±s,0,tx],[0,±s,ty],[0,0,1]]` is applied to both maps (a
//!    common map keeps equal y equal and disparity a pure x shift). `s` makes the rectified
//!    colour image cover the colour image's area (colour is the reference view, so rectified
//!    pixels are about colour pixels even beside a 4× lower-resolution thermal camera); signs keep
//!    x increasing left to right and y down in the colour image; `tx, ty` put the bounding box
//!    of both rectified images at the origin and `rectified_size` covers it.
//!
//! Disparity (`d = x'_t − x'_c`, rectified px) is then, by §3.4, constant over a fronto-parallel
//! blob. Because H_A balances the colour map against the thermal one, disparities straddle zero
//! (zero for the mean depth of the calibration points), which is as valid as the paper's range.
//!
//! Guards (errors, not wild maps): an epipole inside or near either image, an image that would
//! straddle the line sent to infinity or be stretched beyond [`RectifyConfig::max_stretch`], a
//! thermal map mirrored relative to the colour map, and an oversized rectified frame.

use super::fundamental::Fundamental;
use super::numeric::{apply_affine, hartley_normalization};
use super::{ColorPx, Correspondence, Homography, Pt, RectPx, ThermalPx};
use crate::calib::DisparityRange;
use crate::{Error, Result};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

/// Rectification settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RectifyConfig {
    /// Absolute widening of the measured disparity range on each side, rectified px.
    pub disparity_margin_px: f64,
    /// Relative widening on each side, as a fraction of the measured range (max − min): the
    /// calibration target seldom reaches the exact extremes of the working volume.
    pub disparity_margin_fraction: f64,
    /// An epipole closer to an image's centre than this many half-diagonals of that image is
    /// an error (1 = on the corner circle). Hartley's `G` stretches the far side of the image
    /// by `(D + 1)/(D − 1)` for an epipole at D half-diagonals: 5× at the default 1.5.
    pub min_epipole_distance: f64,
    /// Largest allowed ratio of the projective scale factors (`w`) between the corners of an
    /// image: bounds the local stretch of the colour map, whose epipole is checked the same way.
    pub max_stretch: f64,
    /// The rectified frame may be at most this many times the colour image's width and height.
    pub max_size_factor: f64,
    /// Largest rotation (degrees) that brings the thermal epipole onto the x axis: beyond it
    /// the baseline is more vertical than horizontal, and the rectified images would be turned
    /// on their side (disparity along image columns), which the pipeline does not expect.
    pub max_rotation_deg: f64,
    /// How row 1 of the colour map (rectified x, the one row rectification leaves free) is
    /// chosen; see [`ColorXRow`].
    pub color_x_row: ColorXRow,
}

/// The free row of the colour rectifying map.
///
/// Any `H_A = [[a,b,c],[0,1,0],[0,0,1]]` keeps a rectification valid, but only one choice
/// makes a fronto-parallel plane (a standing person) have a single disparity: the Euclidean
/// rectified frame. The paper's Hartley fit picks `a, b` by least squares over the
/// calibration points' disparities, and those points lie at many depths, so `a, b` absorb
/// whatever correlation the draw has between image position and depth: with 20 points at
/// 0.3–1 m this shears the frame enough that a person's disparity varies by tens of pixels
/// from head to foot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ColorXRow {
    /// Hartley & Zisserman's `H_A` (a, b, c all by least squares on the x-disparity).
    Disparity,
    /// Beyond the paper (the default): the colour map is conformal (a rotation and a scale,
    /// no shear, square pixels kept square) at the colour image's centre, as the thermal map
    /// `G R T` is at the thermal centre; only the offset `c` is fitted to the disparities
    /// (their mean becomes 0). For square pixels and a near-parallel rig this is the
    /// Euclidean frame up to the one-parameter shift, whatever the depths of the points.
    Conformal,
}

impl Default for RectifyConfig {
    /// 10 % of the range plus 2 px on each side; epipole at least 1.5 half-diagonals from the
    /// centre; stretch at most 5×; frame at most 4× the colour image per side; rotation at
    /// most 60°; conformal colour x row.
    fn default() -> Self {
        RectifyConfig {
            disparity_margin_px: 2.0,
            disparity_margin_fraction: 0.1,
            min_epipole_distance: 1.5,
            max_stretch: 5.0,
            max_size_factor: 4.0,
            max_rotation_deg: 60.0,
            color_x_row: ColorXRow::Conformal,
        }
    }
}

/// The pair of rectifying homographies into one shared frame, its size and the disparity
/// range of the calibration points (margin applied).
#[derive(Debug, Clone, PartialEq)]
pub struct Rectification {
    pub h_color: Homography<ColorPx, RectPx>,
    pub h_thermal: Homography<ThermalPx, RectPx>,
    pub rectified_size: [u32; 2],
    pub disparity: DisparityRange,
}

impl Rectification {
    /// Both points of a correspondence in the rectified frame.
    pub fn rectify(&self, c: &Correspondence) -> Option<(Pt<RectPx>, Pt<RectPx>)> {
        Some((
            self.h_color.apply(c.color)?,
            self.h_thermal.apply(c.thermal)?,
        ))
    }

    /// Rectified `y'_t − y'_c` (0 for a perfect calibration), rectified px.
    pub fn y_error(&self, c: &Correspondence) -> Option<f64> {
        self.rectify(c).map(|(pc, pt)| pt.y - pc.y)
    }

    /// Disparity `x'_t − x'_c`, rectified px.
    pub fn disparity_of(&self, c: &Correspondence) -> Option<f64> {
        self.rectify(c).map(|(pc, pt)| pt.x - pc.x)
    }
}

fn check_size(what: &str, s: [u32; 2]) -> Result<()> {
    if s[0] == 0 || s[1] == 0 {
        return Err(Error::invalid(
            format!("{what} image size"),
            format!("{}x{} is empty", s[0], s[1]),
        ));
    }
    Ok(())
}

/// Pixel-extent corners of a `w × h` image (pixel centres at integers).
fn corners(s: [u32; 2]) -> [Vector3<f64>; 4] {
    let (x1, y1) = (s[0] as f64 - 0.5, s[1] as f64 - 0.5);
    [
        Vector3::new(-0.5, -0.5, 1.0),
        Vector3::new(x1, -0.5, 1.0),
        Vector3::new(x1, y1, 1.0),
        Vector3::new(-0.5, y1, 1.0),
    ]
}

fn centre(s: [u32; 2]) -> (f64, f64) {
    (0.5 * (s[0] as f64 - 1.0), 0.5 * (s[1] as f64 - 1.0))
}

/// Errors when the (homogeneous) epipole is within `min_dist` half-diagonals of the centre.
fn check_epipole(e: &Vector3<f64>, size: [u32; 2], name: &str, min_dist: f64) -> Result<()> {
    let (cx, cy) = centre(size);
    let half_diag = 0.5 * (size[0] as f64).hypot(size[1] as f64);
    // Distance of e/e.z from the centre, computed without dividing by a tiny e.z.
    let dx = e.x - cx * e.z;
    let dy = e.y - cy * e.z;
    let r = dx.hypot(dy);
    if r <= min_dist * half_diag * e.z.abs() {
        let (px, py) = if e.z.abs() > 0.0 {
            (e.x / e.z, e.y / e.z)
        } else {
            (f64::INFINITY, f64::INFINITY)
        };
        return Err(Error::degenerate(format!(
            "the {name} epipole ({px:.1}, {py:.1}) lies inside or near the {name} image \
             ({}x{}): the cameras converge too much (or F is wrong) for rectification to a \
             usable frame",
            size[0], size[1]
        )));
    }
    Ok(())
}

/// Checks that no part of the image is sent across infinity (w keeps its sign) and that the
/// projective stretch between corners stays bounded.
fn check_w(m: &Matrix3<f64>, size: [u32; 2], name: &str, max_stretch: f64) -> Result<()> {
    let w: Vec<f64> = corners(size)
        .iter()
        .map(|c| m.row(2).dot(&c.transpose()))
        .collect();
    let all_pos = w.iter().all(|&v| v > 0.0);
    let all_neg = w.iter().all(|&v| v < 0.0);
    if !(all_pos || all_neg) {
        return Err(Error::degenerate(format!(
            "the {name} image straddles the line its rectifying homography sends to infinity \
             (epipole inside or near the image)"
        )));
    }
    let (lo, hi) = w.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &v| {
        (lo.min(v.abs()), hi.max(v.abs()))
    });
    if hi > max_stretch * lo {
        return Err(Error::degenerate(format!(
            "rectifying the {name} image would stretch it {:.1}x from one corner to another \
             (limit {max_stretch}): its epipole is too close",
            hi / lo
        )));
    }
    Ok(())
}

fn map(m: &Matrix3<f64>, x: &Vector3<f64>) -> (f64, f64) {
    let v = m * x;
    (v.x / v.z, v.y / v.z)
}

/// Jacobian diagonal (dx'/dx, dy'/dy) at an image's centre.
fn jac_diag(m: &Matrix3<f64>, size: [u32; 2]) -> (f64, f64) {
    let (cx, cy) = centre(size);
    let p0 = map(m, &Vector3::new(cx, cy, 1.0));
    let px = map(m, &Vector3::new(cx + 1.0, cy, 1.0));
    let py = map(m, &Vector3::new(cx, cy + 1.0, 1.0));
    (px.0 - p0.0, py.1 - p0.1)
}

fn check_finite_points(points: &[Correspondence], what: &str) -> Result<()> {
    if let Some(i) = points.iter().position(|p| !p.is_finite()) {
        return Err(Error::NonFinite(format!("{what} correspondence {i}")));
    }
    Ok(())
}

/// Hartley's uncalibrated rectification for `F` (`x_tᵀ F x_c = 0`) and its inlier
/// correspondences (undistorted pixels), into one shared frame; see the module docs.
/// Errors: `NotEnough` below 3 inliers, `NonFinite`, `Invalid` for empty sizes or a bad
/// config, `Degenerate` for an epipole inside or near an image, a mirrored map, an unusable
/// frame size or inliers that do not fix the colour map.
pub fn rectify_uncalibrated(
    f: &Fundamental,
    inliers: &[Correspondence],
    color_size: [u32; 2],
    thermal_size: [u32; 2],
    cfg: &RectifyConfig,
) -> Result<Rectification> {
    check_size("colour", color_size)?;
    check_size("thermal", thermal_size)?;
    if !f.is_finite() {
        return Err(Error::NonFinite("fundamental matrix".into()));
    }
    for (what, v, lo) in [
        ("disparity_margin_px", cfg.disparity_margin_px, 0.0),
        (
            "disparity_margin_fraction",
            cfg.disparity_margin_fraction,
            0.0,
        ),
        ("min_epipole_distance", cfg.min_epipole_distance, 1.0),
        ("max_stretch", cfg.max_stretch, 1.0),
        ("max_size_factor", cfg.max_size_factor, 1.0),
        ("max_rotation_deg", cfg.max_rotation_deg, 0.0),
    ] {
        if !(v.is_finite() && v >= lo) {
            return Err(Error::invalid(
                format!("rectify config {what}"),
                format!("{v} is not a number >= {lo}"),
            ));
        }
    }
    if inliers.len() < 3 {
        return Err(Error::NotEnough {
            what: "inlier correspondences for rectification",
            needed: 3,
            got: inliers.len(),
        });
    }
    check_finite_points(inliers, "inlier")?;
    let f = f.normalized();
    if f.0.norm() == 0.0 {
        return Err(Error::invalid("fundamental matrix", "it is zero"));
    }
    let (e_c, e_t) = f.epipoles();
    check_epipole(&e_t, thermal_size, "thermal", cfg.min_epipole_distance)?;
    check_epipole(&e_c, color_size, "colour", cfg.min_epipole_distance)?;

    // 1. Thermal: H_t0 = G R T.
    let (cx, cy) = centre(thermal_size);
    let t = Matrix3::new(1.0, 0.0, -cx, 0.0, 1.0, -cy, 0.0, 0.0, 1.0);
    let e1 = t * e_t;
    let mut theta = e1.y.atan2(e1.x);
    if e1.x < 0.0 {
        // Epipole to the left: rotate it onto the negative x axis instead of turning the
        // image upside down.
        theta -= std::f64::consts::PI.copysign(theta);
    }
    if theta.abs().to_degrees() > cfg.max_rotation_deg {
        return Err(Error::degenerate(format!(
            "the epipolar lines run {:.0} degrees from horizontal (limit {}): the baseline \
             between the cameras must be mostly horizontal",
            theta.abs().to_degrees(),
            cfg.max_rotation_deg
        )));
    }
    let (sn, cs) = theta.sin_cos();
    let r = Matrix3::new(cs, sn, 0.0, -sn, cs, 0.0, 0.0, 0.0, 1.0);
    let e2 = r * e1;
    if e2.x.abs() <= f64::EPSILON * e2.z.abs() {
        return Err(Error::degenerate("thermal epipole at the image centre"));
    }
    let g = Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, -e2.z / e2.x, 0.0, 1.0);
    let h_t0 = g * r * t;

    // 2. Colour: rows 2-3 from H_t0 [e_t]x F, row 1 by least squares on x-disparity.
    let h0 = h_t0 * e_t.cross_matrix() * f.0;
    let (r2, r3) = (h0.row(1).transpose(), h0.row(2).transpose());
    let scale = r3.norm().max(r2.norm());
    if !(scale > 0.0 && scale.is_finite()) {
        return Err(Error::degenerate("matched colour homography is zero"));
    }
    let (r2, r3) = (r2 / scale, r3 / scale);
    let col: Vec<_> = inliers.iter().map(|c| (c.color.x, c.color.y)).collect();
    let tc = hartley_normalization(&col)
        .ok_or_else(|| Error::degenerate("all inlier colour points coincide"))?;
    let mut a = DMatrix::<f64>::zeros(inliers.len(), 3);
    let mut b = DVector::<f64>::zeros(inliers.len());
    for (i, c) in inliers.iter().enumerate() {
        let w = r3.dot(&c.color.homogeneous());
        if w.abs() < 1e-300 {
            return Err(Error::degenerate(format!(
                "inlier {i} maps to infinity under the colour rectification"
            )));
        }
        let (xn, yn) = apply_affine(&tc, (c.color.x, c.color.y));
        a[(i, 0)] = xn / w;
        a[(i, 1)] = yn / w;
        a[(i, 2)] = 1.0 / w;
        let (xt, _) = map(&h_t0, &c.thermal.homogeneous());
        b[i] = xt;
    }
    let svd = a.svd(true, true);
    let smax = svd.singular_values.max();
    if svd.singular_values.min() <= 1e-10 * smax {
        return Err(Error::degenerate(
            "the inliers do not fix the colour rectification (collinear colour points?)",
        ));
    }
    let r1n = svd
        .solve(&b, 1e-12 * smax)
        .map_err(|e| Error::degenerate(format!("colour rectification least squares: {e}")))?;
    // r1 · x = r1n · (Tc x)  =>  r1ᵀ = r1nᵀ Tc.
    let r1_ls = tc.transpose() * Vector3::new(r1n[0], r1n[1], r1n[2]);
    let r1 = match cfg.color_x_row {
        ColorXRow::Disparity => r1_ls,
        ColorXRow::Conformal => conformal_x_row(&r1_ls, &r2, &r3, inliers, &h_t0, color_size)?,
    };
    let h_c0 = Matrix3::from_rows(&[r1.transpose(), r2.transpose(), r3.transpose()]);
    if h_c0.iter().any(|v| !v.is_finite()) {
        return Err(Error::NonFinite("colour rectifying homography".into()));
    }
    check_w(&h_t0, thermal_size, "thermal", cfg.max_stretch)?;
    check_w(&h_c0, color_size, "colour", cfg.max_stretch)?;

    // 3. Shared frame: orientation from the colour image, scale to colour pixels.
    let (jcx, jcy) = jac_diag(&h_c0, color_size);
    let (fx, fy) = (jcx.signum(), jcy.signum());
    let (jtx, jty) = jac_diag(&h_t0, thermal_size);
    if jtx * fx <= 0.0 || jty * fy <= 0.0 {
        return Err(Error::degenerate(
            "the thermal image would be mirrored relative to the colour image in the rectified \
             frame (a mirrored thermal stream, or a wrong F)",
        ));
    }
    let quad: Vec<(f64, f64)> = corners(color_size).iter().map(|c| map(&h_c0, c)).collect();
    let area = 0.5
        * (0..4)
            .map(|i| {
                let (a, b) = (quad[i], quad[(i + 1) % 4]);
                a.0 * b.1 - b.0 * a.1
            })
            .sum::<f64>()
            .abs();
    let color_area = color_size[0] as f64 * color_size[1] as f64;
    if !(area > 0.0 && area.is_finite()) {
        return Err(Error::degenerate("the rectified colour image has no area"));
    }
    let s = (color_area / area).sqrt();
    let flip = Matrix3::new(s * fx, 0.0, 0.0, 0.0, s * fy, 0.0, 0.0, 0.0, 1.0);
    let (hc1, ht1) = (flip * h_c0, flip * h_t0);
    let pts: Vec<(f64, f64)> = corners(color_size)
        .iter()
        .map(|c| map(&hc1, c))
        .chain(corners(thermal_size).iter().map(|c| map(&ht1, c)))
        .collect();
    let (xmin, ymin, xmax, ymax) = pts.iter().fold(
        (
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ),
        |(a, b, c, d), &(x, y)| (a.min(x), b.min(y), c.max(x), d.max(y)),
    );
    let (wr, hr) = ((xmax - xmin).ceil(), (ymax - ymin).ceil());
    let (wmax, hmax) = (
        cfg.max_size_factor * color_size[0] as f64,
        cfg.max_size_factor * color_size[1] as f64,
    );
    if !(wr.is_finite() && hr.is_finite() && wr <= wmax && hr <= hmax) {
        return Err(Error::degenerate(format!(
            "the rectified frame would be {wr}x{hr} px, over {wmax}x{hmax} \
             ({}x the colour image): the two views overlap too little or F is wrong",
            cfg.max_size_factor
        )));
    }
    let shift = Matrix3::new(1.0, 0.0, -0.5 - xmin, 0.0, 1.0, -0.5 - ymin, 0.0, 0.0, 1.0);
    let h_color = Homography::<ColorPx, RectPx>::from_matrix(shift * hc1)?.normalized();
    let h_thermal = Homography::<ThermalPx, RectPx>::from_matrix(shift * ht1)?.normalized();

    let raw = disparity_range(&h_color, &h_thermal, inliers, 0.0)?;
    let margin = cfg.disparity_margin_fraction * (raw.max - raw.min) + cfg.disparity_margin_px;
    Ok(Rectification {
        h_color,
        h_thermal,
        rectified_size: [wr.max(1.0) as u32, hr.max(1.0) as u32],
        disparity: DisparityRange {
            min: raw.min - margin,
            max: raw.max + margin,
        },
    })
}

/// Row 1 of the colour map such that, at the colour centre `p0`, the map's Jacobian is a
/// rotation and scale: `(∂u/∂x, ∂u/∂y) = ±(∂v/∂y, −∂v/∂x)`, with the sign that keeps the least
/// squares row's x orientation, plus `Σ (u_i − x'_t,i) = 0` over the inliers. All three
/// conditions are linear in the row.
fn conformal_x_row(
    r1_ls: &Vector3<f64>,
    r2: &Vector3<f64>,
    r3: &Vector3<f64>,
    inliers: &[Correspondence],
    h_t0: &Matrix3<f64>,
    color_size: [u32; 2],
) -> Result<Vector3<f64>> {
    let (cx, cy) = centre(color_size);
    let p0 = Vector3::new(cx, cy, 1.0);
    let w0 = r3.dot(&p0);
    // ∂(r·x / w)/∂x and /∂y at p0 are (r_x w0 − (r·p0) r3_x) / w0² and likewise in y: linear
    // in r, with these coefficient rows.
    let dx_row = Vector3::new(w0 - cx * r3.x, -cy * r3.x, -r3.x) / (w0 * w0);
    let dy_row = Vector3::new(-cx * r3.y, w0 - cy * r3.y, -r3.y) / (w0 * w0);
    let grad = |r: &Vector3<f64>| (dx_row.dot(r), dy_row.dot(r));
    let (vx, vy) = grad(r2);
    let (ux_ls, uy_ls) = grad(r1_ls);
    // Same x orientation as the least-squares row (which follows the data).
    let sign = if ux_ls * vy - uy_ls * vx >= 0.0 {
        1.0
    } else {
        -1.0
    };
    let (want_ux, want_uy) = (sign * vy, -sign * vx);
    let mut mean_row = Vector3::zeros();
    let mut target = 0.0;
    for c in inliers {
        let x = c.color.homogeneous();
        let w = r3.dot(&x);
        mean_row += x / w;
        target += map(h_t0, &c.thermal.homogeneous()).0;
    }
    let n = inliers.len() as f64;
    let (mean_row, target) = (mean_row / n, target / n);
    let a = Matrix3::from_rows(&[dx_row.transpose(), dy_row.transpose(), mean_row.transpose()]);
    let r = a
        .lu()
        .solve(&Vector3::new(want_ux, want_uy, target))
        .filter(|r| r.iter().all(|v| v.is_finite()))
        .ok_or_else(|| {
            Error::degenerate("the conformal colour rectification is singular at the image centre")
        })?;
    Ok(r)
}

/// Range of `d = x'_t − x'_c` (rectified px) over `points`, widened by `margin_px` on each
/// side (§5: the calibration points placed at the extremes of the working volume bound the
/// disparities searched online).
pub fn disparity_range(
    h_color: &Homography<ColorPx, RectPx>,
    h_thermal: &Homography<ThermalPx, RectPx>,
    points: &[Correspondence],
    margin_px: f64,
) -> Result<DisparityRange> {
    if points.is_empty() {
        return Err(Error::NotEnough {
            what: "correspondences for a disparity range",
            needed: 1,
            got: 0,
        });
    }
    if !(margin_px.is_finite() && margin_px >= 0.0) {
        return Err(Error::invalid(
            "disparity margin",
            format!("{margin_px} px is not a non-negative number"),
        ));
    }
    check_finite_points(points, "disparity")?;
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for (i, c) in points.iter().enumerate() {
        let (Some(pc), Some(pt)) = (h_color.apply(c.color), h_thermal.apply(c.thermal)) else {
            return Err(Error::degenerate(format!(
                "correspondence {i} maps to infinity in the rectified frame"
            )));
        };
        let d = pt.x - pc.x;
        lo = lo.min(d);
        hi = hi.max(d);
    }
    Ok(DisparityRange {
        min: lo - margin_px,
        max: hi + margin_px,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::test_rig::Rig;
    use crate::rng::Rng;

    /// A plane facing the colour camera should have one disparity (§3.4). Calibrated from 20
    /// points at 1–15 m, the least-squares `H_A` shears the frame so the plane's disparity
    /// spreads; the conformal row keeps it flat up to the rig's small verge (±2° here).
    #[test]
    fn conformal_row_keeps_a_fronto_parallel_plane_at_one_disparity() {
        let mut spread = [Vec::new(), Vec::new()];
        for seed in 0..40u64 {
            let mut rng = Rng::new(1000 + seed);
            let rig = Rig::random(&mut rng, [160, 120]);
            let (noisy, _) = rig.correspondences(&mut rng, 20, 0.2);
            for (k, mode) in [ColorXRow::Disparity, ColorXRow::Conformal]
                .into_iter()
                .enumerate()
            {
                let cfg = RectifyConfig {
                    color_x_row: mode,
                    ..RectifyConfig::default()
                };
                let rect = rectify_uncalibrated(
                    &rig.f_true(),
                    &noisy,
                    rig.color_size,
                    rig.thermal_size,
                    &cfg,
                )
                .unwrap();
                let d: Vec<f64> = (0..15)
                    .flat_map(|i| (0..15).map(move |j| (i, j)))
                    .filter_map(|(i, j)| {
                        rig.at_depth(160.0 + 20.0 * i as f64, 100.0 + 20.0 * j as f64, 3.0)
                    })
                    .filter_map(|c| rect.disparity_of(&c))
                    .collect();
                assert!(d.len() > 50, "seed {seed}: plane barely visible");
                let (lo, hi) = d
                    .iter()
                    .fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
                spread[k].push(hi - lo);
            }
        }
        for s in &mut spread {
            s.sort_by(f64::total_cmp);
        }
        let (ls, conf) = (spread[0][20], spread[1][20]);
        eprintln!("plane at 3 m, 280x280 px patch: median disparity spread least squares {ls:.2} px, conformal {conf:.2} px");
        assert!(conf < 0.5 * ls, "conformal {conf} vs least squares {ls}");
        assert!(conf < 2.0, "conformal spread {conf}");
    }

    #[test]
    fn true_f_rectifies_noise_free_points_exactly() {
        for (seed, size) in [
            (1u64, [160u32, 120u32]),
            (2, [320, 240]),
            (3, [160, 120]),
            (4, [320, 240]),
        ] {
            let mut rng = Rng::new(seed);
            let rig = Rig::random(&mut rng, size);
            let (_, clean) = rig.correspondences(&mut rng, 80, 0.0);
            let rect = rectify_uncalibrated(
                &rig.f_true(),
                &clean,
                rig.color_size,
                size,
                &RectifyConfig::default(),
            )
            .unwrap();
            let worst = clean
                .iter()
                .map(|c| rect.y_error(c).unwrap().abs())
                .fold(0.0, f64::max);
            eprintln!(
                "rig {seed} thermal {size:?}: rectified {:?}, disparity [{:.1}, {:.1}], worst y {worst:.1e}",
                rect.rectified_size, rect.disparity.min, rect.disparity.max
            );
            assert!(worst < 1e-6, "seed {seed}: worst y error {worst}");
            // Orientation: x increases to the right and y down in both images.
            for (jx, jy) in [
                jac_diag(rect.h_color.matrix(), rig.color_size),
                jac_diag(rect.h_thermal.matrix(), size),
            ] {
                assert!(jx > 0.0 && jy > 0.0, "{jx} {jy}");
            }
            // Rectified colour pixels are about colour pixels; the frame holds both images.
            let (jx, jy) = jac_diag(rect.h_color.matrix(), rig.color_size);
            assert!(
                (0.7..1.4).contains(&jx) && (0.7..1.4).contains(&jy),
                "{jx} {jy}"
            );
            let [w, h] = rect.rectified_size;
            assert!(
                (600..1400).contains(&w) && (440..1000).contains(&h),
                "{w}x{h}"
            );
            for c in corners(rig.color_size) {
                let p = rect.h_color.apply(Pt::new(c.x, c.y)).unwrap();
                assert!(p.x >= -0.51 && p.y >= -0.51 && p.x <= w as f64 && p.y <= h as f64);
            }
            // Disparity range holds every calibration point with the margin.
            for c in &clean {
                let d = rect.disparity_of(c).unwrap();
                assert!(d > rect.disparity.min + 2.0 && d < rect.disparity.max - 2.0);
            }
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]
        /// On any random rig, the true F rectifies noise-free points to equal y, keeps both
        /// images upright and unmirrored, and the disparity range holds the points.
        #[test]
        fn rectification_invariants(seed in 0u64..1_000_000, wide in proptest::bool::ANY) {
            let size = if wide { [320, 240] } else { [160, 120] };
            let mut rng = Rng::new(seed);
            let rig = Rig::random(&mut rng, size);
            let (_, clean) = rig.correspondences(&mut rng, 30, 0.0);
            let rect = rectify_uncalibrated(
                &rig.f_true(), &clean, rig.color_size, size, &RectifyConfig::default(),
            ).unwrap();
            for c in &clean {
                proptest::prop_assert!(rect.y_error(c).unwrap().abs() < 1e-6);
                let d = rect.disparity_of(c).unwrap();
                proptest::prop_assert!(d >= rect.disparity.min && d <= rect.disparity.max);
            }
            for (jx, jy) in [
                jac_diag(rect.h_color.matrix(), rig.color_size),
                jac_diag(rect.h_thermal.matrix(), size),
            ] {
                proptest::prop_assert!(jx > 0.0 && jy > 0.0);
            }
        }
    }

    #[test]
    fn vertical_baseline_is_refused() {
        // Thermal camera 10 cm below the colour camera: vertical epipolar lines.
        let k = Matrix3::new(500.0, 0.0, 320.0, 0.0, 500.0, 240.0, 0.0, 0.0, 1.0);
        let ki = k.try_inverse().unwrap();
        let t = Vector3::new(0.0, -0.1, 0.0);
        let f = Fundamental(ki.transpose() * t.cross_matrix() * ki);
        let pts: Vec<_> = (0..20)
            .map(|i| {
                let x = Vector3::new(
                    -1.0 + 0.1 * i as f64,
                    0.3 * ((i % 5) as f64 - 2.0),
                    3.0 + (i % 7) as f64,
                );
                let (pc, pt) = (k * x, k * (x + t));
                Correspondence::new(pc.x / pc.z, pc.y / pc.z, pt.x / pt.z, pt.y / pt.z)
            })
            .collect();
        let e = rectify_uncalibrated(&f, &pts, [640, 480], [640, 480], &RectifyConfig::default())
            .unwrap_err();
        assert!(
            matches!(&e, Error::Degenerate(m) if m.contains("horizontal")),
            "{e}"
        );
    }

    #[test]
    fn disparity_is_monotonic_in_inverse_depth() {
        let mut rng = Rng::new(21);
        let rig = Rig::random(&mut rng, [320, 240]);
        let (_, clean) = rig.correspondences(&mut rng, 60, 0.0);
        let rect = rectify_uncalibrated(
            &rig.f_true(),
            &clean,
            rig.color_size,
            [320, 240],
            &RectifyConfig::default(),
        )
        .unwrap();
        // Same colour pixel at depths 1..15 m: disparity must change monotonically.
        let kci = rig.kc.try_inverse().unwrap();
        let ds: Vec<f64> = (1..=15)
            .map(|z| {
                let x = kci * Vector3::new(320.0, 240.0, 1.0) * z as f64;
                let xt = rig.kt * (rig.r * x + rig.t);
                let c = Correspondence::new(320.0, 240.0, xt.x / xt.z, xt.y / xt.z);
                assert!(rect.y_error(&c).unwrap().abs() < 1e-6);
                rect.disparity_of(&c).unwrap()
            })
            .collect();
        let inc = ds.windows(2).all(|w| w[1] > w[0]);
        let dec = ds.windows(2).all(|w| w[1] < w[0]);
        assert!(inc || dec, "{ds:?}");
    }

    #[test]
    fn epipole_in_image_is_an_error() {
        // Forward motion: thermal camera 20 cm ahead of the colour camera; epipoles at the
        // image centres.
        let k = Matrix3::new(500.0, 0.0, 320.0, 0.0, 500.0, 240.0, 0.0, 0.0, 1.0);
        let ki = k.try_inverse().unwrap();
        let t = Vector3::new(0.01, 0.0, -0.2);
        let f = Fundamental(ki.transpose() * t.cross_matrix() * ki);
        let pts: Vec<_> = (0..20)
            .map(|i| {
                let x = Vector3::new(
                    -1.0 + 0.1 * i as f64,
                    0.3 * ((i % 5) as f64 - 2.0),
                    3.0 + (i % 7) as f64,
                );
                let (pc, pt) = (k * x, k * (x + t));
                Correspondence::new(pc.x / pc.z, pc.y / pc.z, pt.x / pt.z, pt.y / pt.z)
            })
            .collect();
        let e = rectify_uncalibrated(&f, &pts, [640, 480], [640, 480], &RectifyConfig::default())
            .unwrap_err();
        assert!(
            matches!(&e, Error::Degenerate(m) if m.contains("epipole")),
            "{e}"
        );
    }

    #[test]
    fn bad_inputs() {
        let mut rng = Rng::new(5);
        let rig = Rig::random(&mut rng, [160, 120]);
        let (_, clean) = rig.correspondences(&mut rng, 20, 0.0);
        let f = rig.f_true();
        let cfg = RectifyConfig::default();
        assert!(matches!(
            rectify_uncalibrated(&f, &clean[..2], [640, 480], [160, 120], &cfg),
            Err(Error::NotEnough { .. })
        ));
        assert!(matches!(
            rectify_uncalibrated(&f, &clean, [0, 480], [160, 120], &cfg),
            Err(Error::Invalid { .. })
        ));
        let mut bad = clean.clone();
        bad[0].thermal.x = f64::NAN;
        assert!(matches!(
            rectify_uncalibrated(&f, &bad, [640, 480], [160, 120], &cfg),
            Err(Error::NonFinite(_))
        ));
        // A mirrored thermal stream (x flipped): F changes accordingly, and the rectification
        // must refuse rather than produce a mirrored map.
        let flip = Matrix3::new(-1.0, 0.0, 159.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        let fm = Fundamental(flip.try_inverse().unwrap().transpose() * f.0);
        let mirrored: Vec<_> = clean
            .iter()
            .map(|c| Correspondence::new(c.color.x, c.color.y, 159.0 - c.thermal.x, c.thermal.y))
            .collect();
        assert!(mirrored
            .iter()
            .all(|c| fm.epipolar_distance_thermal(c) < 1e-6));
        let e = rectify_uncalibrated(&fm, &mirrored, [640, 480], [160, 120], &cfg).unwrap_err();
        assert!(
            matches!(&e, Error::Degenerate(m) if m.contains("mirrored")),
            "{e}"
        );
        let h = Homography::<ColorPx, RectPx>::identity();
        let ht = Homography::<ThermalPx, RectPx>::identity();
        assert!(matches!(
            disparity_range(&h, &ht, &[], 1.0),
            Err(Error::NotEnough { .. })
        ));
        let d = disparity_range(&h, &ht, &[Correspondence::new(10.0, 0.0, 4.0, 0.0)], 1.0).unwrap();
        assert_eq!((d.min, d.max), (-7.0, -5.0));
    }
}
