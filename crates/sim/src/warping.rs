//! The paper's first experiment (§7, Table 2): the registration error of image warping (one
//! homography for the whole scene) on the paper's simulated rig, in five depth ranges, with
//! the error of the blob-homography model (§3.4) in the same scenes beside it.
//!
//! ## What the paper says, and the reading chosen where it is vague
//! Paper: 8 mm lenses, 5.6 µm pixels, VGA, 100 mm baseline; per scenario, 20 random 3-D
//! calibration points "within the distance range", a homography by RANSAC and global error
//! minimisation (Mathematica), then 500 random 3-D test points projected into one view, mapped
//! by the homography and compared with their direct projection into the other.
//!
//! Here, for each scenario `[z_min, z_max]` and each of [`WarpConfig::repeats`] independent
//! repeats (the paper reports one draw; one draw of 20 points makes the means swing by a factor
//! of two between seeds, so we average):
//! - **Random 3-D point**: depth `z ~ U[z_min, z_max]` (camera z of the colour camera, uniform
//!   in depth, not in volume), then a colour pixel uniform over the whole image
//!   `[0, W−1] × [0, H−1]` back-projected to that depth (so laterally uniform over the colour
//!   camera's field of view at that depth); the point is kept only if it also projects inside
//!   the thermal image, otherwise both are redrawn.
//! - **Warping**: 20 such points give (thermal px, colour px) pairs; `homography_ransac`
//!   (threshold [`WarpConfig::ransac_threshold_px`], then its least-squares re-fit on the
//!   inliers, our stand-in for "RANSAC and global error minimisation") fits `H: thermal →
//!   colour`; 500 fresh points give errors `|H x_t − x_c|` in colour pixels. (Thermal →
//!   colour is the pipeline's direction; the rig is symmetric, so the other direction gives
//!   the same statistics.) A test point that `H` sends to infinity is left out.
//! - **Blob homography**: the two views are rectified from the same draw's 20 calibration
//!   correspondences as the pipeline does (§4: `fundamental_ransac`, then Hartley's
//!   `rectify_uncalibrated`; [`RectificationSource::TrueRig`] uses the true cameras instead);
//!   then [`WarpConfig::objects`] human-sized objects per draw: an axis-aligned ellipsoid of
//!   [`WarpConfig::object_size_m`] (0.5 × 1.7 × 0.5 m) whose nearest point is at a depth
//!   `~ U[z_min, z_max]` and whose centre projects to a uniform colour pixel. Its blob is the
//!   set of colour pixels whose ray hits it at a surface point that the thermal camera also
//!   sees (front-facing for both cameras: the body is convex) and that falls in the thermal
//!   image. The object's single disparity is the median of `x'_t − x'_c` over
//!   [`WarpConfig::object_points`] random blob points; the blob homography with that disparity
//!   then maps another [`WarpConfig::object_points`] blob points, error `|H_blob x_t − x_c|`.
//!   The disparity is estimated from true correspondences, so this column is the error of the
//!   *model* (one disparity per object, in the estimated rectified frame), not of the paper's
//!   Algorithm 1 on real contours. At close-up only the part of the body inside both fields of
//!   view counts, which is a small patch of it.
//! - **Statistics**: mean and (population) standard deviation over all test errors pooled
//!   across the repeats.
//!
//! Random streams: one [`Rng`] per scenario seeded from `(seed, scenario index)`; RANSAC
//! seeds derive from it, so the table is a pure function of the seed.
//!
//! ## Results (seed 1, default settings; colour px)
//! ```text
//! scenario              warp mean (paper)    warp std (paper)   blob mean  blob std
//! close-up 0.3-1 m        100.6  (224.5)       134.1 (204.3)      6.520     6.984
//! conference 1-3 m        30.42  (16.70)       32.52 (13.93)      1.532     1.824
//! indoor surv. 3-10 m     9.318  (4.674)       8.179 (3.978)      0.2253    0.2614
//! outdoor mid 10-20 m     2.328  (1.339)       1.886 (0.8405)     0.03649   0.03253
//! outdoor long 20-30 m    0.6417 (0.3301)      0.3904 (0.2015)    0.01236   0.009643
//! ```
//! Over seeds 1–6 the warp/paper ratio of the means is 0.34–1.10 at close-up and 1.5–2.1 in the
//! other rows, and the blob column stays at 6.5–6.6, 1.5–1.7 and 0.23 px in the three indoor
//! rows (15×, 18× and 40× below warping). Things to know when reading them:
//! - The warping errors are heavy-tailed: a homography fitted to a few exact points at
//!   different depths now and then sends a test point near its vanishing line, so a single
//!   draw can move a mean several-fold (close-up most, conference sometimes). The paper's one
//!   draw is one sample of that.
//! - Rows 2–5 sit about 2× above the paper's. Under depth-uniform sampling no single map can do
//!   much better: for the parallel rig the error of any map at a point is at least the spread
//!   of the disparity `f B / z` over the depths seen at that pixel, whose mean absolute
//!   deviation is 20.5, 6.98, 1.68 and 0.583 px for rows 2–5 (ignoring visibility), already
//!   above the paper's means. The paper's sampling (or error measure) must differ from ours
//!   in a way the text does not state.
//! - The blob column with the true rectification is 6.8, 1.6, 0.22, 0.037, 0.012 px: the body's
//!   depth relief alone (0 for flat objects). The estimated rectification reaches the same
//!   because its colour x row is chosen conformal ([`ColorXRow::Conformal`]). With Hartley &
//!   Zisserman's least-squares `H_A` ([`ColorXRow::Disparity`]) it was 41.6, 4.46, 0.85,
//!   0.13, 0.021 px: that fit balances the 20 calibration points' disparities over all depths,
//!   so the frame picks up an x-shear/scale and a fronto-parallel plane no longer has one
//!   disparity (flat objects showed 33.8, 4.6, 1.0 px in the first three rows). The paper's
//!   Theorem 31 argument (`a11 = 1, a12 = 0`) assumes that Euclidean frame.

use crate::rig::StereoRig;
use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use thermovis::geom::{
    blob_homography, fundamental_ransac, homography_ransac, rectify_uncalibrated, ColorPx,
    ColorXRow, Correspondence, Homography, Pt, RansacConfig, RectPx, RectifyConfig, ThermalPx,
};
use thermovis::rng::Rng;
use thermovis::{Error, Result};

/// One scenario of Table 2 with the paper's numbers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scenario {
    pub name: &'static str,
    pub z_min_m: f64,
    pub z_max_m: f64,
    /// Table 2's mean warping error, pixels.
    pub paper_mean_px: f64,
    /// Table 2's standard deviation, pixels.
    pub paper_std_px: f64,
}

/// Table 2's five scenarios in the paper's order.
pub const PAPER_SCENARIOS: [Scenario; 5] = [
    Scenario {
        name: "close-up",
        z_min_m: 0.3,
        z_max_m: 1.0,
        paper_mean_px: 224.5,
        paper_std_px: 204.3,
    },
    Scenario {
        name: "conference",
        z_min_m: 1.0,
        z_max_m: 3.0,
        paper_mean_px: 16.70,
        paper_std_px: 13.93,
    },
    Scenario {
        name: "indoor surveillance",
        z_min_m: 3.0,
        z_max_m: 10.0,
        paper_mean_px: 4.674,
        paper_std_px: 3.978,
    },
    Scenario {
        name: "outdoor mid-range",
        z_min_m: 10.0,
        z_max_m: 20.0,
        paper_mean_px: 1.339,
        paper_std_px: 0.8405,
    },
    Scenario {
        name: "outdoor long-range",
        z_min_m: 20.0,
        z_max_m: 30.0,
        paper_mean_px: 0.3301,
        paper_std_px: 0.2015,
    },
];

/// One row of the result; field names are the contract's JSON keys.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WarpRow {
    pub scenario: String,
    pub z_min_m: f64,
    pub z_max_m: f64,
    pub warp_mean_px: f64,
    pub warp_std_px: f64,
    pub blob_mean_px: f64,
    pub blob_std_px: f64,
}

/// The contract's `simulate warping-error --json` object: `{"rows": [...]}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WarpReport {
    pub rows: Vec<WarpRow>,
}

/// How the blob-homography column rectifies the two views.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RectificationSource {
    /// As the paper's pipeline does (§4): `fundamental_ransac` on the draw's calibration
    /// correspondences, then Hartley's `rectify_uncalibrated` on its inliers. The default.
    Calibration,
    /// From the true cameras ([`StereoRig::true_rectification`]): the model error alone,
    /// without any rectification error.
    TrueRig,
}

/// RANSAC inlier threshold for the warping homography, pixels. The calibration points are
/// exact, so the threshold only decides which depth band the fit favours. 3 px is OpenCV's
/// `findHomography` default, the "standard RANSAC" a reader would reach for; with the library's
/// 1 px default the means are the same within ±15 % in four rows but swing more between seeds
/// (a 4–6 point consensus extrapolates wildly), see the module doc.
pub const CALIBRATION_RANSAC_THRESHOLD_PX: f64 = 3.0;
/// Draws allowed for one random point visible in both cameras before the scenario is
/// declared invisible.
pub const MAX_POINT_DRAWS: usize = 100_000;
/// Fresh calibration draws allowed when RANSAC fails on one (e.g. near-collinear points).
pub const MAX_CALIBRATION_DRAWS: usize = 20;
/// Ray draws allowed per wanted blob point.
pub const MAX_RAYS_PER_BLOB_POINT: usize = 200;
/// Object placements allowed per wanted object before giving up.
pub const MAX_OBJECT_DRAWS: usize = 50;

/// Settings of the experiment; `Default` is the paper's counts plus our averaging.
#[derive(Debug, Clone, PartialEq)]
pub struct WarpConfig {
    /// Calibration points per draw (paper: 20).
    pub calibration_points: usize,
    /// Test points per draw (paper: 500).
    pub test_points: usize,
    /// Independent draws averaged per scenario (ours; the paper reports one).
    pub repeats: usize,
    pub ransac_threshold_px: f64,
    /// Objects placed per draw for the blob column.
    pub objects: usize,
    /// Blob points per object used to estimate its disparity, and as many again to test.
    pub object_points: usize,
    /// Object extent (width x, height y, depth z), metres.
    pub object_size_m: [f64; 3],
    pub rectification: RectificationSource,
    /// How the estimated rectification picks the colour map's free x row.
    pub color_x_row: ColorXRow,
}

impl Default for WarpConfig {
    fn default() -> Self {
        WarpConfig {
            calibration_points: 20,
            test_points: 500,
            repeats: 20,
            ransac_threshold_px: CALIBRATION_RANSAC_THRESHOLD_PX,
            objects: 25,
            object_points: 20,
            object_size_m: [0.5, 1.7, 0.5],
            rectification: RectificationSource::Calibration,
            color_x_row: ColorXRow::Conformal,
        }
    }
}

/// Table 2 with the blob column, on the paper's rig with the default settings.
pub fn warping_error(seed: u64) -> Result<Vec<WarpRow>> {
    warping_error_with(&StereoRig::paper_table2(), &WarpConfig::default(), seed)
}

/// Table 2 with the blob column on any rig and settings.
pub fn warping_error_with(rig: &StereoRig, cfg: &WarpConfig, seed: u64) -> Result<Vec<WarpRow>> {
    if cfg.calibration_points < 4 || cfg.test_points == 0 || cfg.repeats == 0 {
        return Err(Error::invalid(
            "warping experiment config",
            format!(
                "need >= 4 calibration points, >= 1 test point and >= 1 repeat; got {}, {}, {}",
                cfg.calibration_points, cfg.test_points, cfg.repeats
            ),
        ));
    }
    if cfg.objects == 0 || cfg.object_points == 0 {
        return Err(Error::invalid(
            "warping experiment config",
            "need at least one object and one point per object",
        ));
    }
    if cfg
        .object_size_m
        .iter()
        .any(|s| !(s.is_finite() && *s > 0.0))
    {
        return Err(Error::invalid(
            "object size",
            format!("{:?} must be positive", cfg.object_size_m),
        ));
    }
    PAPER_SCENARIOS
        .iter()
        .enumerate()
        .map(|(i, sc)| {
            let mut rng = Rng::new(seed ^ (0x5EED_0000_0000_0000 | i as u64).rotate_left(17));
            run_scenario(rig, cfg, sc, &mut rng)
        })
        .collect()
}

fn run_scenario(
    rig: &StereoRig,
    cfg: &WarpConfig,
    sc: &Scenario,
    rng: &mut Rng,
) -> Result<WarpRow> {
    let mut warp = Vec::with_capacity(cfg.repeats * cfg.test_points);
    let mut blob = Vec::with_capacity(cfg.repeats * cfg.objects * cfg.object_points);
    for _ in 0..cfg.repeats {
        let cal = calibrate(rig, cfg, sc, rng)?;
        let h = cal.warp;
        let (hc, ht) = (cal.h_color, cal.h_thermal);
        for _ in 0..cfg.test_points {
            let (c, t) = sample_visible(rig, sc, rng)?;
            if let Some(q) = h.apply(t) {
                warp.push(q.dist(&c));
            }
        }
        for _ in 0..cfg.objects {
            blob.extend(object_errors(rig, cfg, sc, &hc, &ht, rng)?);
        }
    }
    let (warp_mean_px, warp_std_px) = mean_std(&warp);
    let (blob_mean_px, blob_std_px) = mean_std(&blob);
    Ok(WarpRow {
        scenario: sc.name.to_string(),
        z_min_m: sc.z_min_m,
        z_max_m: sc.z_max_m,
        warp_mean_px,
        warp_std_px,
        blob_mean_px,
        blob_std_px,
    })
}

/// What one calibration draw gives: the warping homography and the rectification.
struct Calibrated {
    warp: Homography<ThermalPx, ColorPx>,
    h_color: Homography<ColorPx, RectPx>,
    h_thermal: Homography<ThermalPx, RectPx>,
}

/// One calibration draw: its RANSAC homography thermal → colour and (with
/// [`RectificationSource::Calibration`]) the uncalibrated rectification from the same points.
/// A draw on which the homography fit fails is replaced by a fresh one; when only the
/// rectification fails (see [`rectify_uncalibrated`]'s guards), the warp keeps its draw and the
/// rectification alone is taken from fresh draws, so the warping column is not conditioned on
/// the rectification succeeding.
fn calibrate(
    rig: &StereoRig,
    cfg: &WarpConfig,
    sc: &Scenario,
    rng: &mut Rng,
) -> Result<Calibrated> {
    let draw = |rng: &mut Rng| -> Result<Vec<Correspondence>> {
        (0..cfg.calibration_points)
            .map(|_| {
                sample_visible(rig, sc, rng).map(|(c, t)| Correspondence {
                    color: c,
                    thermal: t,
                })
            })
            .collect()
    };
    let mut last_err = None;
    let mut fitted = None;
    for _ in 0..MAX_CALIBRATION_DRAWS {
        let corr = draw(rng)?;
        let pairs: Vec<_> = corr.iter().map(|c| (c.thermal, c.color)).collect();
        let ransac = RansacConfig {
            threshold_px: cfg.ransac_threshold_px,
            seed: rng.next_u64(),
            ..RansacConfig::default()
        };
        match homography_ransac(&pairs, &ransac) {
            Ok(fit) => {
                fitted = Some((fit.model, corr));
                break;
            }
            Err(e) => last_err = Some(e),
        }
    }
    let Some((warp, mut corr)) = fitted else {
        return Err(
            last_err.unwrap_or_else(|| Error::degenerate("no calibration draw gave a homography"))
        );
    };
    if cfg.rectification == RectificationSource::TrueRig {
        let (h_color, h_thermal) = rig.true_rectification()?;
        let cal = Calibrated {
            warp,
            h_color,
            h_thermal,
        };
        return Ok(cal);
    }
    for redraws in 0..MAX_CALIBRATION_DRAWS {
        if redraws > 0 {
            corr = draw(rng)?;
        }
        let f_ransac = RansacConfig {
            seed: rng.next_u64(),
            ..RansacConfig::default()
        };
        let rect = fundamental_ransac(&corr, &f_ransac).and_then(|fit| {
            let inliers: Vec<Correspondence> = corr
                .iter()
                .zip(&fit.inliers)
                .filter(|(_, &ok)| ok)
                .map(|(c, _)| *c)
                .collect();
            rectify_uncalibrated(
                &fit.model,
                &inliers,
                rig.color_size,
                rig.thermal_size,
                &RectifyConfig {
                    color_x_row: cfg.color_x_row,
                    ..RectifyConfig::default()
                },
            )
        });
        match rect {
            Ok(r) => {
                let cal = Calibrated {
                    warp,
                    h_color: r.h_color,
                    h_thermal: r.h_thermal,
                };
                return Ok(cal);
            }
            Err(e) => last_err = Some(e),
        }
    }
    Err(last_err.unwrap_or_else(|| Error::degenerate("no calibration draw could be rectified")))
}

/// A random 3-D point of the scenario visible in both cameras, as its two pixels.
fn sample_visible(
    rig: &StereoRig,
    sc: &Scenario,
    rng: &mut Rng,
) -> Result<(Pt<ColorPx>, Pt<ThermalPx>)> {
    let [w, h] = rig.color_size;
    for _ in 0..MAX_POINT_DRAWS {
        let z = rng.range(sc.z_min_m, sc.z_max_m);
        let p = Pt::<ColorPx>::new(
            rng.range(0.0, w as f64 - 1.0),
            rng.range(0.0, h as f64 - 1.0),
        );
        let Some(x) = rig.color.back_project(p, z) else {
            continue;
        };
        if let Some(v) = rig.project_visible(&x) {
            return Ok(v);
        }
    }
    Err(Error::invalid(
        format!("scenario {}", sc.name),
        format!(
            "no point at {}-{} m is visible in both cameras",
            sc.z_min_m, sc.z_max_m
        ),
    ))
}

/// An axis-aligned ellipsoid (world frame).
struct Ellipsoid {
    centre: Point3<f64>,
    semi: Vector3<f64>,
}

impl Ellipsoid {
    /// Nearest intersection with the ray `o + s dir`, `s > 0`.
    fn hit(&self, o: &Point3<f64>, dir: &Vector3<f64>) -> Option<Point3<f64>> {
        let p = (o - self.centre).component_div(&self.semi);
        let d = dir.component_div(&self.semi);
        let a = d.dot(&d);
        let b = p.dot(&d);
        let c = p.dot(&p) - 1.0;
        let disc = b * b - a * c;
        if disc < 0.0 || a == 0.0 {
            return None;
        }
        let s = (-b - disc.sqrt()) / a;
        (s > 0.0).then(|| o + dir * s)
    }

    fn normal(&self, x: &Point3<f64>) -> Vector3<f64> {
        (x - self.centre).component_div(&self.semi.component_mul(&self.semi))
    }
}

/// Places one object and returns the blob-homography errors of its test points.
fn object_errors(
    rig: &StereoRig,
    cfg: &WarpConfig,
    sc: &Scenario,
    hc: &Homography<ColorPx, RectPx>,
    ht: &Homography<ThermalPx, RectPx>,
    rng: &mut Rng,
) -> Result<Vec<f64>> {
    let [w, h] = rig.color_size;
    let (wf, hf) = (w as f64 - 1.0, h as f64 - 1.0);
    let want = 2 * cfg.object_points;
    let semi = Vector3::from(cfg.object_size_m) / 2.0;
    let o_c = rig.color.centre();
    let o_t = rig.thermal.centre();
    for _ in 0..MAX_OBJECT_DRAWS {
        let near = rng.range(sc.z_min_m, sc.z_max_m);
        let p = Pt::<ColorPx>::new(rng.range(0.0, wf), rng.range(0.0, hf));
        let Some(centre) = rig.color.back_project(p, near + semi.z) else {
            continue;
        };
        let body = Ellipsoid { centre, semi };
        // Sample rays in the colour-image box of the body's bounding box (clipped).
        let (mut x0, mut y0, mut x1, mut y1) = (wf, hf, 0.0f64, 0.0f64);
        for corner in 0..8 {
            let s = Vector3::new(
                if corner & 1 == 0 { -1.0 } else { 1.0 },
                if corner & 2 == 0 { -1.0 } else { 1.0 },
                if corner & 4 == 0 { -1.0 } else { 1.0 },
            );
            let Some(q) = rig.color.project(&(centre + s.component_mul(&semi))) else {
                (x0, y0, x1, y1) = (0.0, 0.0, wf, hf);
                break;
            };
            (x0, y0, x1, y1) = (x0.min(q.x), y0.min(q.y), x1.max(q.x), y1.max(q.y));
        }
        let (x0, y0, x1, y1) = (x0.max(0.0), y0.max(0.0), x1.min(wf), y1.min(hf));
        if x1 <= x0 || y1 <= y0 {
            continue;
        }
        let mut pts: Vec<(Pt<ColorPx>, Pt<ThermalPx>)> = Vec::with_capacity(want);
        for _ in 0..want * MAX_RAYS_PER_BLOB_POINT {
            if pts.len() == want {
                break;
            }
            let pc = Pt::<ColorPx>::new(rng.range(x0, x1), rng.range(y0, y1));
            let dir = rig.color.ray_ideal(rig.color.undistort(pc));
            let Some(x) = body.hit(&o_c, &dir) else {
                continue;
            };
            // Convex body: the thermal camera sees x iff x faces it.
            if body.normal(&x).dot(&(o_t - x)) <= 0.0 {
                continue;
            }
            if let Some(v) = rig.project_visible(&x) {
                pts.push(v);
            }
        }
        if pts.len() < want {
            continue; // barely visible in both views: place it again
        }
        let (est, test) = pts.split_at(cfg.object_points);
        let mut disp: Vec<f64> = est
            .iter()
            .filter_map(|(c, t)| {
                Some(ht.apply(rig.thermal.undistort(*t))?.x - hc.apply(rig.color.undistort(*c))?.x)
            })
            .collect();
        if disp.is_empty() {
            continue;
        }
        let d = median(&mut disp);
        let hb = blob_homography(hc, ht, d);
        return Ok(test
            .iter()
            .filter_map(|(c, t)| {
                let q = hb.apply(rig.thermal.undistort(*t))?;
                Some(q.dist(&rig.color.undistort(*c)))
            })
            .collect());
    }
    Err(Error::invalid(
        format!("scenario {}", sc.name),
        "no object placement is visible enough in both cameras",
    ))
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// A readable table of the rows with the paper's Table 2 values beside ours.
pub fn format_table(rows: &[WarpRow]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<20} {:>9} | {:>10} {:>10} | {:>10} {:>10} | {:>10} {:>10}",
        "scenario",
        "range m",
        "warp mean",
        "warp std",
        "paper mean",
        "paper std",
        "blob mean",
        "blob std"
    );
    let _ = writeln!(s, "{}", "-".repeat(20 + 1 + 9 + 3 + 21 + 3 + 21 + 3 + 21));
    for r in rows {
        let paper = PAPER_SCENARIOS.iter().find(|p| p.name == r.scenario);
        let (pm, ps) = paper.map_or((String::from("-"), String::from("-")), |p| {
            (sig4(p.paper_mean_px), sig4(p.paper_std_px))
        });
        let _ = writeln!(
            s,
            "{:<20} {:>9} | {:>10} {:>10} | {:>10} {:>10} | {:>10} {:>10}",
            r.scenario,
            format!("{}-{}", r.z_min_m, r.z_max_m),
            sig4(r.warp_mean_px),
            sig4(r.warp_std_px),
            pm,
            ps,
            sig4(r.blob_mean_px),
            sig4(r.blob_std_px)
        );
    }
    let _ = writeln!(
        s,
        "errors in colour pixels; warp = one RANSAC homography thermal->colour per calibration draw,\n\
         blob = one rectified-disparity homography per human-sized object (paper §3.4)"
    );
    s
}

/// Four significant digits, like the paper's table.
fn sig4(v: f64) -> String {
    if !v.is_finite() {
        return format!("{v}");
    }
    if v == 0.0 {
        return "0".into();
    }
    let digits = (3 - v.abs().log10().floor() as i32).max(0) as usize;
    format!("{v:.digits$}")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table() -> &'static [WarpRow] {
        use std::sync::OnceLock;
        static ROWS: OnceLock<Vec<WarpRow>> = OnceLock::new();
        ROWS.get_or_init(|| warping_error(1).expect("experiment runs"))
    }

    #[test]
    fn warp_means_near_the_paper_and_decreasing_with_depth() {
        let rows = table();
        eprintln!("{}", format_table(rows));
        assert_eq!(rows.len(), 5);
        for (r, p) in rows.iter().zip(PAPER_SCENARIOS.iter()) {
            assert_eq!(r.scenario, p.name);
            let ratio = r.warp_mean_px / p.paper_mean_px;
            assert!(
                (1.0 / 2.5..=2.5).contains(&ratio),
                "{}: ours {} vs paper {} (ratio {ratio:.2})",
                p.name,
                r.warp_mean_px,
                p.paper_mean_px
            );
        }
        for w in rows.windows(2) {
            assert!(w[1].warp_mean_px < w[0].warp_mean_px, "{w:?}");
        }
    }

    fn table_true_rig(size: [f64; 3]) -> Vec<WarpRow> {
        let cfg = WarpConfig {
            rectification: RectificationSource::TrueRig,
            object_size_m: size,
            repeats: 8,
            ..WarpConfig::default()
        };
        warping_error_with(&StereoRig::paper_table2(), &cfg, 1).unwrap()
    }

    /// With the estimated (conformal) rectification the blob model beats warping by more than
    /// 10x in the three indoor rows (measured 15x, 20x, 41x), and by more than 5x in rows where
    /// Hartley's least-squares `H_A` leaves it far worse.
    #[test]
    fn blob_far_below_warping_indoors() {
        let rows = table();
        for r in &rows[..3] {
            assert!(
                r.blob_mean_px < r.warp_mean_px / 10.0,
                "{}: blob {} vs warp {}",
                r.scenario,
                r.blob_mean_px,
                r.warp_mean_px
            );
        }
        let ls = warping_error_with(
            &StereoRig::paper_table2(),
            &WarpConfig {
                color_x_row: ColorXRow::Disparity,
                ..WarpConfig::default()
            },
            1,
        )
        .unwrap();
        for (c, l) in rows[..3].iter().zip(&ls) {
            assert!(c.blob_mean_px < l.blob_mean_px / 2.5, "{c:?} vs {l:?}");
        }
        for w in rows.windows(2) {
            assert!(w[1].blob_mean_px < w[0].blob_mean_px, "{w:?}");
        }
        for r in rows {
            assert!(r.blob_mean_px.is_finite() && r.blob_std_px >= 0.0, "{r:?}");
        }
    }

    /// With the true rectification the blob error is the body's depth relief alone: far below
    /// warping in all three indoor rows, and zero for flat (fronto-parallel) objects, which is
    /// exactly the case the blob homography is exact for.
    #[test]
    fn blob_model_exact_for_flat_objects_under_true_rectification() {
        let body = table_true_rig([0.5, 1.7, 0.5]);
        for r in &body[..3] {
            assert!(r.blob_mean_px < r.warp_mean_px / 5.0, "{r:?}");
        }
        let flat = table_true_rig([0.5, 1.7, 1e-6]);
        for (f, b) in flat.iter().zip(&body) {
            assert!(f.blob_mean_px < 1e-3 * b.blob_mean_px.max(1.0), "{f:?}");
        }
    }

    #[test]
    fn deterministic_for_a_seed() {
        let cfg = WarpConfig {
            repeats: 2,
            test_points: 50,
            objects: 3,
            ..WarpConfig::default()
        };
        let rig = StereoRig::paper_table2();
        let a = warping_error_with(&rig, &cfg, 7).unwrap();
        let b = warping_error_with(&rig, &cfg, 7).unwrap();
        let c = warping_error_with(&rig, &cfg, 8).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
    }

    #[test]
    fn json_and_table_forms() {
        let report = WarpReport {
            rows: table().to_vec(),
        };
        let v: serde_json::Value = serde_json::to_value(&report).unwrap();
        let row = &v["rows"][0];
        assert_eq!(row["scenario"], "close-up");
        assert_eq!(row["z_min_m"], 0.3);
        for key in ["warp_mean_px", "warp_std_px", "blob_mean_px", "blob_std_px"] {
            assert!(row[key].is_number(), "{key}");
        }
        let t = format_table(table());
        assert!(
            t.contains("224.5") && t.contains("outdoor long-range"),
            "{t}"
        );
        assert_eq!(sig4(0.330_14), "0.3301");
        assert_eq!(sig4(224.46), "224.5");
    }

    #[test]
    fn rejects_bad_config() {
        let rig = StereoRig::paper_table2();
        let cfg = WarpConfig {
            calibration_points: 3,
            ..WarpConfig::default()
        };
        assert!(warping_error_with(&rig, &cfg, 0).is_err());
        let cfg = WarpConfig {
            object_size_m: [0.5, -1.0, 0.5],
            ..WarpConfig::default()
        };
        assert!(warping_error_with(&rig, &cfg, 0).is_err());
    }
}
