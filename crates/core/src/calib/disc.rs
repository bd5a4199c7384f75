//! Detection of the paper's calibration target (§4, Fig. 5): a circular metal plate painted
//! a distinctive colour and slightly heated, whose centre in each view is one
//! correspondence. This module holds the per-frame result types, the shape tests shared by
//! both views, and the thermal detector; the colour classifier is in [`super::hue`].
//!
//! ## Pipeline (both views)
//! 1. A binary mask of target-like pixels, cleaned by a 3×3 opening and closing. Colour: the
//!    hue mixture classifier ([`super::hue`]). Thermal: the paper's "simple threshold",
//!    relative to the frame: by default several levels from the frame's maximum down to
//!    `median + 6 σ_noise` (σ_noise from neighbour differences, so scene structure does not
//!    inflate it), pooling the disc-like candidates of all levels (see [`ThermalThreshold`]);
//!    a single `median + k σ` or Otsu threshold are options.
//! 2. 8-connected components; each one large enough and away from the border is a candidate.
//! 3. Per candidate a *membership* image on a small window: `m = 0` on the local background
//!    level, `m = 1` on the target's interior level, linear in between (thermal: intensity;
//!    colour: the RGB value projected on the background→target colour axis). Because a
//!    blurred, partially covered pixel mixes the two radiances linearly, `m` is the target's
//!    coverage and its 0.5 level is the edge. `m` is smoothed by a 3×3 binomial kernel
//!    (symmetric, so it does not move a straight edge).
//! 4. The 0.5-level crossings between adjacent pixels near the component are the sub-pixel
//!    boundary; a direct ellipse fit ([`super::ellipse`]) to them, refitted once without
//!    points farther than [`DiscShapeConfig::outlier_px`] (Sampson distance).
//! 5. Disc tests: axis ratio, RMS residual, and agreement of the covered area with the
//!    ellipse's `π a b`. The paper says only "least-square ellipse fitting"; these tests are
//!    ours, to turn ambiguous frames into reported rejections rather than bad points.
//! 6. Among the candidates that pass, the best wins (thermal: the hottest interior, as the
//!    paper's plate is heated above everything else; colour: the highest contrast), unless
//!    the runner-up comes close (see [`DiscShapeConfig::ambiguity_ratio`]); then the frame is
//!    rejected as [`Rejection::SeveralCandidates`].
//!
//! ## Ellipse centre versus the image of the disc centre
//! Under perspective the image of a circle's centre is not the centre of its image ellipse.
//! For a disc of radius `R` at depth `Z` whose normal is tilted by `θ` from the optical axis
//! and a focal length `f` (pixels), the two ends of the tilted diameter project to
//! `f R cosθ / (Z ± R sinθ)`, whose midpoint is off the projected centre by
//! `Δ ≈ f R² sinθ cosθ / Z²` (to first order in `R/Z`), along the ellipse's minor axis and
//! towards the nearer edge. With the ellipse's own semi-major axis `a ≈ f R / Z` and
//! `cosθ ≈ b / a` this is `Δ ≈ (a² / f) sinθ cosθ` ([`perspective_bias_px`]). A disc parallel
//! to the image plane has no offset, whatever its position in the image.
//!
//! We bound the offset rather than correct it. The correction (the image of the centre is
//! the pole of the disc plane's vanishing line with respect to the ellipse) needs that
//! vanishing line, which a single plain disc does not give without the intrinsics, and the
//! paper's calibration is uncalibrated (Hartley). The sign of the tilt is also ambiguous
//! from one ellipse under weak perspective. The bound is small in practice: with the plate
//! held facing the cameras (tilt ≤ 10°), `R = 0.15 m`, `f = 500 px`, it is 0.85 px at
//! `Z = 1.5 m`, 0.21 px at 3 m and 0.03 px at 8 m. The simulator's videos (crate
//! `thermovis-sim`, `disc_video`) give the exact offset per frame: with the default motion
//! (1.5–10 m, tilt ≤ 10°, 0.10–0.15 m plate) it is median 0.02 px, p90 0.10 px, max 0.39 px
//! in both views; for oblique close plates (tilt ≤ 35°, 1.5–4 m) median 0.19 px, max 0.77 px,
//! while the detector stays within 0.01 px (median) of the ellipse centre. A few points
//! with sub-pixel bias, mostly at the near end of the range, are well inside what RANSAC and
//! the fundamental-matrix fit absorb. The detection reports the axes, so a caller that knows
//! a focal length can drop oblique close frames with [`perspective_bias_px`].

use super::ellipse::{fit_ellipse_with, Ellipse, EllipseFitConfig};
use super::regions::{self, BoxPx, Component};
use crate::geom::Correspondence;
use crate::{Error, Result};
use image::{GrayImage, ImageBuffer, Luma};
use serde::{Deserialize, Serialize};
use std::fmt;

/// Pixels of margin around a candidate's box for its membership window.
const WINDOW_MARGIN: usize = 4;
/// Least fraction of its bounding box a disc-like component fills.
const MIN_BOX_FILL: f64 = 0.45;
/// A component whose box comes this close to the image edge is cut off by it.
const BORDER_MARGIN: usize = 2;

/// One detected target in one view.
#[derive(Debug, Clone, PartialEq)]
pub struct DiscDetection {
    /// Ellipse centre, pixels (raw image of that camera).
    pub center: (f64, f64),
    /// Semi-axes `(major, minor)`, pixels.
    pub axes: (f64, f64),
    /// Major-axis angle from +x, radians.
    pub angle: f64,
    /// RMS Sampson distance of the sub-pixel boundary points to the fitted ellipse, pixels.
    pub residual_px: f64,
    /// Covered area `Σ clamp(m, 0, 1)` of the candidate, pixels.
    pub area_px: f64,
    /// Heuristic confidence in `[0, 1]`: fit quality × size × uniqueness (see
    /// [`DiscShapeConfig`]); for ranking and weighting, not a probability.
    pub confidence: f64,
    /// Number of boundary points used in the final fit.
    pub boundary_points: usize,
    /// Target-minus-background contrast in the view's units (thermal levels, RGB distance).
    pub contrast: f64,
}

impl DiscDetection {
    pub fn ellipse(&self) -> Ellipse {
        Ellipse {
            center: self.center,
            axes: self.axes,
            angle: self.angle,
        }
    }
}

/// Why a view of a frame gave no target.
#[derive(Debug, Clone, PartialEq)]
pub enum Rejection {
    /// No pixel (or no component) of the target class.
    NoTarget,
    /// Target-class components exist but all are smaller than the minimum area.
    TooSmall { area_px: usize, min_area_px: usize },
    /// The best candidate is cut by the image border.
    TouchesBorder,
    /// Candidates exist but none passes the disc tests; the reason of the largest one.
    NotDiscLike { reason: String },
    /// Two or more candidates pass the disc tests with similar contrast.
    SeveralCandidates { count: usize },
    /// The target class could not be established (e.g. the configured hue is absent from
    /// the hue model, or the frame has no contrast at all).
    NoModel { reason: String },
}

impl fmt::Display for Rejection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Rejection::NoTarget => write!(f, "no target-like region"),
            Rejection::TooSmall {
                area_px,
                min_area_px,
            } => write!(f, "target too small ({area_px} px < {min_area_px} px)"),
            Rejection::TouchesBorder => write!(f, "target touches the image border"),
            Rejection::NotDiscLike { reason } => write!(f, "not disc-like: {reason}"),
            Rejection::SeveralCandidates { count } => {
                write!(f, "{count} similar disc-like candidates")
            }
            Rejection::NoModel { reason } => write!(f, "no target model: {reason}"),
        }
    }
}

/// Result of one view of one frame.
pub type DetectionResult = std::result::Result<DiscDetection, Rejection>;

/// A frame pair that gave no correspondence, with each view's reason (`None` = that view
/// was fine).
#[derive(Debug, Clone, PartialEq)]
pub struct FrameRejection {
    pub color: Option<Rejection>,
    pub thermal: Option<Rejection>,
}

impl fmt::Display for FrameRejection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (&self.color, &self.thermal) {
            (Some(c), Some(t)) => write!(f, "colour: {c}; thermal: {t}"),
            (Some(c), None) => write!(f, "colour: {c} (thermal found)"),
            (None, Some(t)) => write!(f, "thermal: {t} (colour found)"),
            (None, None) => write!(f, "no rejection"),
        }
    }
}

/// The correspondence of one frame pair: both centres, or each view's reason.
pub fn correspondence(
    color: &DetectionResult,
    thermal: &DetectionResult,
) -> std::result::Result<Correspondence, FrameRejection> {
    match (color, thermal) {
        (Ok(c), Ok(t)) => Ok(Correspondence::new(
            c.center.0, c.center.1, t.center.0, t.center.1,
        )),
        _ => Err(FrameRejection {
            color: color.as_ref().err().cloned(),
            thermal: thermal.as_ref().err().cloned(),
        }),
    }
}

/// First-order offset (pixels) between the ellipse centre and the image of the disc's
/// centre, estimated from the ellipse alone and a focal length `focal_px` (see the module
/// doc): `(a² / f) sinθ cosθ` with `cosθ = b / a`.
pub fn perspective_bias_px(e: &Ellipse, focal_px: f64) -> f64 {
    let (a, b) = e.axes;
    let c = (b / a).clamp(0.0, 1.0);
    let s = (1.0 - c * c).sqrt();
    a * a / focal_px * s * c
}

/// Shape tests and selection rules shared by both views.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct DiscShapeConfig {
    /// Smallest component (pixels) considered; below it a centre is not reliable.
    pub min_area_px: usize,
    /// Largest component, as a fraction of the frame (a whole-frame blob is not a plate).
    pub max_area_fraction: f64,
    /// Smallest minor/major axis ratio (0.5 = tilted at most 60°).
    pub min_axis_ratio: f64,
    /// Largest RMS residual of the boundary points to the ellipse, pixels.
    pub max_residual_px: f64,
    /// Largest relative difference between the covered area and the ellipse area `π a b`.
    pub max_area_mismatch: f64,
    /// Boundary points farther than this from the first fit are dropped before the refit.
    pub outlier_px: f64,
    /// The runner-up makes the frame ambiguous if its rank (thermal: interior level, so the
    /// hottest plate wins; colour: contrast) is within `(1 − ratio)` of the winner's
    /// contrast below the winner's rank.
    pub ambiguity_ratio: f64,
    /// Residual (pixels) at which the fit term of the confidence is 0.5.
    pub confidence_residual_px: f64,
    /// Area (pixels) at which the size term of the confidence is 0.5.
    pub confidence_area_px: f64,
    /// Options of the ellipse fit itself.
    pub ellipse: EllipseFitConfig,
}

impl Default for DiscShapeConfig {
    fn default() -> Self {
        DiscShapeConfig {
            min_area_px: 12,
            max_area_fraction: 0.25,
            min_axis_ratio: 0.5,
            max_residual_px: 0.3,
            max_area_mismatch: 0.2,
            outlier_px: 1.0,
            ambiguity_ratio: 0.7,
            confidence_residual_px: 0.15,
            confidence_area_px: 40.0,
            ellipse: EllipseFitConfig {
                min_arc_deg: 270.0,
                max_extrapolation: 4.0,
                max_relative_residual: 0.15,
            },
        }
    }
}

/// A candidate that passed the disc tests.
#[derive(Debug, Clone)]
pub(crate) struct Candidate {
    pub det: DiscDetection,
    /// What "best" means for this view: the interior level (thermal: hottest wins) or the
    /// contrast (colour), in the same units as `det.contrast`.
    pub rank: f64,
}

/// A candidate's membership window and how to rank it.
pub(crate) struct Membership {
    /// 0 on the local background, 1 on the target's interior, per window pixel.
    pub m: Vec<f32>,
    /// Interior minus background level (view units).
    pub contrast: f64,
    /// Larger = better candidate (see [`Candidate::rank`]).
    pub rank: f64,
    /// Reject the candidate if its half-level region spills out of it (thermal: a piece of
    /// a larger warm object cut out by a high threshold level).
    pub check_leak: bool,
}

/// A window of the image with the component's own pixels and the pixels allowed for
/// boundary crossings.
pub(crate) struct Window {
    pub b: BoxPx,
    /// Component's pixels (1) in the window.
    pub own: Vec<u8>,
    /// Background pixels of the window: not in any component, and outside the component
    /// dilated by 2.
    pub ring: Vec<u8>,
    /// Interior pixels: the component eroded by 1 (or the component itself when that
    /// leaves too few).
    pub interior: Vec<u8>,
    /// Where crossings may be taken: component dilated by 2, excluding other components.
    pub allow: Vec<u8>,
}

impl Window {
    pub(crate) fn new(labels: &[u32], w: usize, h: usize, c: &Component) -> Window {
        let b = c.bbox.grown(WINDOW_MARGIN, w, h);
        let (ww, wh) = (b.width(), b.height());
        let mut own = vec![0u8; ww * wh];
        let mut other = vec![0u8; ww * wh];
        for y in 0..wh {
            for x in 0..ww {
                let l = labels[(b.y0 + y) * w + b.x0 + x];
                own[y * ww + x] = (l == c.label) as u8;
                other[y * ww + x] = (l != 0 && l != c.label) as u8;
            }
        }
        let grown = regions::dilate(&own, ww, wh, 2);
        let ring: Vec<u8> = (0..ww * wh)
            .map(|i| (grown[i] == 0 && other[i] == 0) as u8)
            .collect();
        let allow: Vec<u8> = (0..ww * wh)
            .map(|i| (grown[i] != 0 && other[i] == 0) as u8)
            .collect();
        let mut interior = regions::erode(&own, ww, wh, 1);
        if interior.iter().filter(|&&v| v != 0).count() < 3 {
            interior = own.clone();
        }
        Window {
            b,
            own,
            ring,
            interior,
            allow,
        }
    }

    pub(crate) fn len(&self) -> usize {
        self.own.len()
    }
}

fn touches_border(b: &BoxPx, w: usize, h: usize) -> bool {
    b.x0 < BORDER_MARGIN
        || b.y0 < BORDER_MARGIN
        || b.x1 + BORDER_MARGIN >= w
        || b.y1 + BORDER_MARGIN >= h
}

/// Whether the candidate's half-level region (pixels with `m ≥ 0.5` 8-connected to the
/// component) reaches outside the pixels allowed for its boundary. That happens for a
/// warm head seen at a threshold that cuts it off its body, or a plate touching an object of
/// the same colour: the component is then a piece of something larger, not a plate.
fn leaks(win: &Window, ms: &[f32]) -> bool {
    let (ww, wh) = (win.b.width(), win.b.height());
    let mut seen = vec![false; ww * wh];
    let mut stack: Vec<usize> = (0..ww * wh).filter(|&i| win.own[i] != 0).collect();
    for &i in &stack {
        seen[i] = true;
    }
    while let Some(i) = stack.pop() {
        if win.allow[i] == 0 {
            return true;
        }
        let (x, y) = (i % ww, i / ww);
        for ny in y.saturating_sub(1)..=(y + 1).min(wh - 1) {
            for nx in x.saturating_sub(1)..=(x + 1).min(ww - 1) {
                let j = ny * ww + nx;
                if !seen[j] && ms[j] >= 0.5 {
                    seen[j] = true;
                    stack.push(j);
                }
            }
        }
    }
    false
}

/// Fits and tests one candidate from its membership window `m` (0 background, 1 target).
pub(crate) fn evaluate_candidate(
    win: &Window,
    mem: &Membership,
    cfg: &DiscShapeConfig,
) -> std::result::Result<Candidate, String> {
    let (m, contrast) = (&mem.m, mem.contrast);
    let (ww, wh) = (win.b.width(), win.b.height());
    let ms = regions::smooth3(m, ww, wh);
    if mem.check_leak && leaks(win, &ms) {
        return Err("part of a larger region (its half level extends beyond the component)".into());
    }
    let origin = (win.b.x0 as f64, win.b.y0 as f64);
    let mut pts = regions::level_crossings(&ms, &win.allow, ww, wh, 0.5, origin);
    let first = fit_ellipse_with(&pts, &cfg.ellipse).map_err(|e| e.to_string())?;
    let before = pts.len();
    pts.retain(|&(x, y)| first.sampson_distance(x, y) <= cfg.outlier_px);
    let fit = if pts.len() == before {
        first
    } else {
        fit_ellipse_with(&pts, &cfg.ellipse).map_err(|e| e.to_string())?
    };
    let e = fit.ellipse;
    if e.axis_ratio() < cfg.min_axis_ratio {
        return Err(format!(
            "axis ratio {:.2} below {}",
            e.axis_ratio(),
            cfg.min_axis_ratio
        ));
    }
    if fit.rms_residual > cfg.max_residual_px {
        return Err(format!(
            "ellipse residual {:.2} px above {} px",
            fit.rms_residual, cfg.max_residual_px
        ));
    }
    // Covered area of this candidate: membership summed over its allowed pixels.
    let area: f64 = (0..win.len())
        .filter(|&i| win.allow[i] != 0)
        .map(|i| m[i].clamp(0.0, 1.0) as f64)
        .sum();
    let mismatch = (area - e.area()).abs() / e.area();
    if mismatch > cfg.max_area_mismatch {
        return Err(format!(
            "covered area {:.0} px differs from the ellipse's {:.0} px by {:.0} %",
            area,
            e.area(),
            100.0 * mismatch
        ));
    }
    let q_fit = 1.0 / (1.0 + (fit.rms_residual / cfg.confidence_residual_px).powi(2));
    let q_size = area / (area + cfg.confidence_area_px);
    Ok(Candidate {
        det: DiscDetection {
            center: e.center,
            axes: e.axes,
            angle: e.angle,
            residual_px: fit.rms_residual,
            area_px: area,
            confidence: q_fit * q_size,
            boundary_points: fit.n_points,
            contrast,
        },
        rank: mem.rank,
    })
}

/// Candidates of one mask: those passing the disc tests, and the rejection to report if
/// none does.
pub(crate) struct Collected {
    pub passed: Vec<Candidate>,
    pub failure: Rejection,
}

/// Runs `membership` and the disc tests on each usable component of one mask.
/// `membership(window) -> Ok((m, contrast))` or the reason it has no usable contrast.
pub(crate) fn collect_candidates(
    labels: &[u32],
    comps: &[Component],
    w: usize,
    h: usize,
    cfg: &DiscShapeConfig,
    mut membership: impl FnMut(&Window) -> std::result::Result<Membership, String>,
) -> Collected {
    let mut passed: Vec<Candidate> = Vec::new();
    if comps.is_empty() {
        return Collected {
            passed,
            failure: Rejection::NoTarget,
        };
    }
    let max_area = (cfg.max_area_fraction * (w * h) as f64) as usize;
    let mut order: Vec<&Component> = comps.iter().collect();
    order.sort_by_key(|c| std::cmp::Reverse(c.area));
    let mut first_failure: Option<Rejection> = None;
    let largest = order[0].area;
    for c in order {
        if c.area < cfg.min_area_px {
            break; // sorted by area: the rest are smaller
        }
        let fail = if c.area > max_area {
            Some(Rejection::NotDiscLike {
                reason: format!("region of {} px is too large", c.area),
            })
        } else if touches_border(&c.bbox, w, h) {
            Some(Rejection::TouchesBorder)
        } else if (c.area as f64) < MIN_BOX_FILL * (c.bbox.width() * c.bbox.height()) as f64 {
            // Cheap pre-test before any window is built: an ellipse fills at least ~63 % of
            // its bounding box (axis ratio 0.5 at 45°), less a margin for rasterisation.
            Some(Rejection::NotDiscLike {
                reason: format!(
                    "region fills {:.0} % of its bounding box",
                    100.0 * c.area as f64 / (c.bbox.width() * c.bbox.height()) as f64
                ),
            })
        } else {
            let win = Window::new(labels, w, h, c);
            match membership(&win).and_then(|m| evaluate_candidate(&win, &m, cfg)) {
                Ok(cand) => {
                    passed.push(cand);
                    None
                }
                Err(reason) => Some(Rejection::NotDiscLike { reason }),
            }
        };
        if first_failure.is_none() {
            first_failure = fail;
        }
    }
    Collected {
        passed,
        failure: first_failure.unwrap_or(Rejection::TooSmall {
            area_px: largest,
            min_area_px: cfg.min_area_px,
        }),
    }
}

/// Picks the winner among passing candidates (highest contrast), or rejects the frame as
/// ambiguous; `failure` is reported when there is none.
pub(crate) fn choose(
    mut passed: Vec<Candidate>,
    failure: Rejection,
    cfg: &DiscShapeConfig,
) -> DetectionResult {
    if passed.is_empty() {
        return Err(failure);
    }
    passed.sort_by(|a, b| b.rank.total_cmp(&a.rank));
    let (best_rank, best_contrast) = (passed[0].rank, passed[0].det.contrast);
    // A rival within (1 − ratio) of the winner's contrast is too close to call.
    let margin = (1.0 - cfg.ambiguity_ratio) * best_contrast;
    let rivals = passed
        .iter()
        .filter(|c| c.rank >= best_rank - margin)
        .count();
    if rivals > 1 {
        return Err(Rejection::SeveralCandidates { count: rivals });
    }
    let mut det = passed.swap_remove(0);
    // Uniqueness term: the runner-up's distance below the winner, in winner contrasts.
    if let Some(second) = passed.iter().map(|c| c.rank).reduce(f64::max) {
        det.det.confidence *= ((best_rank - second) / best_contrast).clamp(0.0, 1.0);
    }
    Ok(det.det)
}

/// Single-mask selection: [`collect_candidates`] then [`choose`].
pub(crate) fn select_disc(
    labels: &[u32],
    comps: &[Component],
    w: usize,
    h: usize,
    cfg: &DiscShapeConfig,
    membership: impl FnMut(&Window) -> std::result::Result<Membership, String>,
) -> DetectionResult {
    let c = collect_candidates(labels, comps, w, h, cfg, membership);
    choose(c.passed, c.failure, cfg)
}

/// How the thermal frame is thresholded into "hot" pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum ThermalThreshold {
    /// Default. `levels` thresholds stepped evenly from just below the frame's maximum down
    /// to `median + k σ_noise`; the disc-like candidates of all levels are pooled (one per
    /// object, the best-fitting) and the hottest wins. A single threshold cannot serve real
    /// scenes: people, lamps and warm walls spread the frame's values, and a plate in front
    /// of a warm region merges with it at any threshold low enough to catch the plate's rim.
    Levels { k: f64, levels: usize },
    /// One threshold `median + k σ_noise`. A small target barely moves the frame's median,
    /// so this works at any target size on a uniform background.
    SigmaAboveMedian { k: f64 },
    /// Otsu's threshold on a 256-bin histogram between the frame's min and max (needs the
    /// target to be a sizeable share of the frame).
    Otsu,
}

/// Configuration of the thermal-view detector.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ThermalDiscConfig {
    pub threshold: ThermalThreshold,
    /// Least contrast of a candidate's interior over its surroundings, in σ_noise.
    pub min_contrast_sigma: f64,
    /// Floor of the noise estimate σ_noise, in input units (quantisation of a clean 8-bit
    /// frame can make the estimate zero).
    pub noise_floor: f64,
    /// Reject a hot component whose half-level region runs on beyond it (a piece of a
    /// larger warm object, such as a head above its body, cut out by a high threshold
    /// level). Off by default: the paper's plate is moved around by a person, and an arm
    /// warmer than halfway between the background and the plate touches it (simulated held
    /// plate: 35/36 frames found with it off, 12/36 with it on). Turn it on for a plate on a
    /// stand or stick in scenes with other people (real TNO frames with a composited plate:
    /// 31/36 found with it on, 23/36 with it off, where pieces of people compete).
    pub reject_attached: bool,
    pub shape: DiscShapeConfig,
}

impl Default for ThermalDiscConfig {
    fn default() -> Self {
        ThermalDiscConfig {
            threshold: ThermalThreshold::Levels { k: 6.0, levels: 8 },
            min_contrast_sigma: 8.0,
            noise_floor: 0.5,
            reject_attached: false,
            shape: DiscShapeConfig::default(),
        }
    }
}

/// Detects the heated plate in an 8-bit thermal frame.
pub fn detect_thermal_disc_u8(img: &GrayImage, cfg: &ThermalDiscConfig) -> Result<DetectionResult> {
    let v: Vec<f32> = img.as_raw().iter().map(|&p| p as f32).collect();
    detect_thermal_disc(&v, img.width() as usize, img.height() as usize, cfg)
}

/// Detects the heated plate in a 16-bit thermal frame.
pub fn detect_thermal_disc_u16(
    img: &ImageBuffer<Luma<u16>, Vec<u16>>,
    cfg: &ThermalDiscConfig,
) -> Result<DetectionResult> {
    let v: Vec<f32> = img.as_raw().iter().map(|&p| p as f32).collect();
    detect_thermal_disc(&v, img.width() as usize, img.height() as usize, cfg)
}

/// Median of a slice (reordered in place); `None` when empty.
pub(crate) fn median(v: &mut [f32]) -> Option<f32> {
    if v.is_empty() {
        return None;
    }
    let k = v.len() / 2;
    let (_, m, _) = v.select_nth_unstable_by(k, f32::total_cmp);
    Some(*m)
}

/// Pixel noise σ from horizontal neighbour differences (`1.4826 · median|Δ| / √2`): scene
/// structure occupies few differences, so unlike the spread of the values this measures
/// the sensor noise.
fn noise_sigma(v: &[f32], w: usize) -> f64 {
    let mut d: Vec<f32> = v
        .chunks_exact(w)
        .flat_map(|row| row.windows(2).map(|p| (p[1] - p[0]).abs()))
        .collect();
    median(&mut d).map_or(0.0, |m| 1.4826 * m as f64 / std::f64::consts::SQRT_2)
}

/// Detects the heated plate in a thermal frame of `w × h` intensities (row-major; any
/// monotone temperature scale, hotter = larger). `Err` only for unusable input (sizes,
/// non-finite values); a frame without a usable target is `Ok(Err(rejection))`.
pub fn detect_thermal_disc(
    v: &[f32],
    w: usize,
    h: usize,
    cfg: &ThermalDiscConfig,
) -> Result<DetectionResult> {
    if w < 8 || h < 8 || v.len() != w * h {
        return Err(Error::invalid(
            "thermal frame",
            format!("{} values for {w}x{h} (need w, h >= 8)", v.len()),
        ));
    }
    if v.iter().any(|x| !x.is_finite()) {
        return Err(Error::NonFinite("thermal frame".into()));
    }
    let mut tmp = v.to_vec();
    let med = median(&mut tmp).unwrap_or(0.0) as f64;
    let top = v.iter().fold(f32::NEG_INFINITY, |a, &b| a.max(b)) as f64;
    let sigma = noise_sigma(v, w).max(cfg.noise_floor);
    let thresholds: Vec<f64> = match cfg.threshold {
        ThermalThreshold::Levels { k, levels } => {
            let base = med + k * sigma;
            if top <= base {
                return Ok(Err(Rejection::NoTarget));
            }
            let n = levels.max(1);
            (1..=n)
                .map(|i| top - (top - base) * i as f64 / n as f64)
                .collect()
        }
        ThermalThreshold::SigmaAboveMedian { k } => vec![med + k * sigma],
        ThermalThreshold::Otsu => match otsu(v) {
            Some(t) => vec![t],
            None => {
                return Ok(Err(Rejection::NoModel {
                    reason: "flat thermal frame".into(),
                }))
            }
        },
    };
    let min_contrast = cfg.min_contrast_sigma * sigma;
    let mut pool: Vec<Candidate> = Vec::new();
    let mut failure = Rejection::NoTarget;
    for &thr in &thresholds {
        let mask: Vec<u8> = v.iter().map(|&x| (x as f64 > thr) as u8).collect();
        let mask = regions::open_close(&mask, w, h);
        let (labels, comps) = regions::label(&mask, w, h);
        let got = collect_candidates(&labels, &comps, w, h, &cfg.shape, |win| {
            thermal_membership(
                v,
                w,
                win,
                min_contrast,
                cfg.min_contrast_sigma,
                cfg.reject_attached,
            )
        });
        // The lowest (most inclusive) level's reason is the one reported.
        failure = got.failure;
        for c in got.passed {
            // One candidate per object: the same plate passes at several levels.
            let same = pool.iter().position(|p| {
                let d = (p.det.center.0 - c.det.center.0).hypot(p.det.center.1 - c.det.center.1);
                d < 0.5 * p.det.axes.1.min(c.det.axes.1)
            });
            match same {
                Some(i) if pool[i].det.residual_px <= c.det.residual_px => {}
                Some(i) => pool[i] = c,
                None => pool.push(c),
            }
        }
    }
    Ok(choose(pool, failure, &cfg.shape))
}

/// Thermal membership of a window: `(T − bg) / (fg − bg)` with the medians of the ring and
/// of the interior.
fn thermal_membership(
    v: &[f32],
    w: usize,
    win: &Window,
    min_contrast: f64,
    min_contrast_sigma: f64,
    reject_attached: bool,
) -> std::result::Result<Membership, String> {
    let (ww, b) = (win.b.width(), win.b);
    let at = |i: usize| v[(b.y0 + i / ww) * w + b.x0 + i % ww];
    let mut ring: Vec<f32> = (0..win.len())
        .filter(|&i| win.ring[i] != 0)
        .map(at)
        .collect();
    let mut inner: Vec<f32> = (0..win.len())
        .filter(|&i| win.interior[i] != 0)
        .map(at)
        .collect();
    let bg = median(&mut ring).ok_or("no background around the region")?;
    let fg = median(&mut inner).ok_or("empty region")?;
    let contrast = (fg - bg) as f64;
    if contrast < min_contrast {
        return Err(format!(
            "contrast {contrast:.1} below {min_contrast:.1} ({min_contrast_sigma} σ)"
        ));
    }
    let m = (0..win.len())
        .map(|i| (at(i) - bg) / (fg - bg))
        .collect::<Vec<f32>>();
    Ok(Membership {
        m,
        contrast,
        rank: fg as f64,
        check_leak: reject_attached,
    })
}

/// Otsu's threshold over a 256-bin histogram spanning `[min, max]`; `None` for a flat frame.
fn otsu(v: &[f32]) -> Option<f64> {
    let (lo, hi) = v
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    if hi <= lo {
        return None;
    }
    let bins = 256usize;
    let scale = (bins as f32 - 1.0) / (hi - lo);
    let mut hist = vec![0f64; bins];
    for &x in v {
        hist[((x - lo) * scale) as usize] += 1.0;
    }
    let total: f64 = hist.iter().sum();
    let sum_all: f64 = hist.iter().enumerate().map(|(i, c)| i as f64 * c).sum();
    let (mut w0, mut sum0, mut best, mut best_i) = (0.0, 0.0, -1.0, 0usize);
    for (i, &c) in hist.iter().enumerate() {
        w0 += c;
        sum0 += i as f64 * c;
        let w1 = total - w0;
        if w0 == 0.0 || w1 == 0.0 {
            continue;
        }
        let (m0, m1) = (sum0 / w0, (sum_all - sum0) / w1);
        let between = w0 * w1 * (m0 - m1).powi(2);
        if between > best {
            best = between;
            best_i = i;
        }
    }
    Some(lo as f64 + (best_i as f64 + 0.5) / scale as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// Renders an ellipse (4×4 supersampled coverage) at contrast `hot` over `bg` plus
    /// Gaussian noise.
    fn render(
        w: usize,
        h: usize,
        discs: &[Ellipse],
        bg: f32,
        hot: f32,
        noise: f32,
        seed: u64,
    ) -> Vec<f32> {
        let mut rng = Rng::new(seed);
        let mut v = vec![bg; w * h];
        for y in 0..h {
            for x in 0..w {
                let mut cov = 0.0;
                for e in discs {
                    let (s, c) = e.angle.sin_cos();
                    for sy in 0..4 {
                        for sx in 0..4 {
                            let px = x as f64 + (sx as f64 + 0.5) / 4.0 - 0.5 - e.center.0;
                            let py = y as f64 + (sy as f64 + 0.5) / 4.0 - 0.5 - e.center.1;
                            let u = (c * px + s * py) / e.axes.0;
                            let q = (-s * px + c * py) / e.axes.1;
                            if u * u + q * q <= 1.0 {
                                cov += 1.0 / 16.0;
                            }
                        }
                    }
                }
                v[y * w + x] += (hot - bg) * cov as f32 + noise * rng.normal() as f32;
            }
        }
        v
    }

    fn disc(x: f64, y: f64, a: f64, b: f64, angle: f64) -> Ellipse {
        Ellipse {
            center: (x, y),
            axes: (a, b),
            angle,
        }
    }

    #[test]
    fn thermal_single_disc_found_subpixel() {
        let e = disc(61.3, 40.7, 9.0, 7.0, 0.4);
        let v = render(120, 90, &[e], 100.0, 180.0, 1.5, 1);
        let d = detect_thermal_disc(&v, 120, 90, &ThermalDiscConfig::default())
            .unwrap()
            .unwrap();
        let err = (d.center.0 - 61.3).hypot(d.center.1 - 40.7);
        assert!(err < 0.1, "centre error {err}: {d:?}");
        assert!((d.axes.0 - 9.0).abs() < 0.3 && (d.axes.1 - 7.0).abs() < 0.3);
        assert!(d.confidence > 0.3 && d.confidence <= 1.0);
        // Same frame quantised to 8 bits and to 16 bits.
        let img8 = GrayImage::from_fn(120, 90, |x, y| {
            Luma([v[(y * 120 + x) as usize].round().clamp(0.0, 255.0) as u8])
        });
        let d8 = detect_thermal_disc_u8(&img8, &ThermalDiscConfig::default())
            .unwrap()
            .unwrap();
        assert!((d8.center.0 - 61.3).hypot(d8.center.1 - 40.7) < 0.15);
        let img16 = ImageBuffer::<Luma<u16>, Vec<u16>>::from_fn(120, 90, |x, y| {
            Luma([(v[(y * 120 + x) as usize] * 100.0) as u16])
        });
        let d16 = detect_thermal_disc_u16(&img16, &ThermalDiscConfig::default())
            .unwrap()
            .unwrap();
        assert!((d16.center.0 - 61.3).hypot(d16.center.1 - 40.7) < 0.1);
        let otsu_cfg = ThermalDiscConfig {
            threshold: ThermalThreshold::Otsu,
            ..Default::default()
        };
        let dot = detect_thermal_disc(&v, 120, 90, &otsu_cfg)
            .unwrap()
            .unwrap();
        assert!((dot.center.0 - 61.3).hypot(dot.center.1 - 40.7) < 0.1);
    }

    #[test]
    fn thermal_rejections() {
        let cfg = ThermalDiscConfig::default();
        // Empty frame.
        let v = render(100, 80, &[], 100.0, 180.0, 1.5, 2);
        assert_eq!(
            detect_thermal_disc(&v, 100, 80, &cfg).unwrap(),
            Err(Rejection::NoTarget)
        );
        // Two equally hot discs.
        let v = render(
            100,
            80,
            &[
                disc(30.0, 40.0, 7.0, 7.0, 0.0),
                disc(70.0, 40.0, 8.0, 6.5, 0.3),
            ],
            100.0,
            180.0,
            1.5,
            3,
        );
        assert!(matches!(
            detect_thermal_disc(&v, 100, 80, &cfg).unwrap(),
            Err(Rejection::SeveralCandidates { count: 2 })
        ));
        // Disc cut by the border.
        let v = render(
            100,
            80,
            &[disc(3.0, 40.0, 8.0, 8.0, 0.0)],
            100.0,
            180.0,
            1.5,
            4,
        );
        assert_eq!(
            detect_thermal_disc(&v, 100, 80, &cfg).unwrap(),
            Err(Rejection::TouchesBorder)
        );
        // Elongated hot bar only.
        let v = render(
            100,
            80,
            &[disc(50.0, 40.0, 20.0, 4.0, 0.2)],
            100.0,
            180.0,
            1.5,
            5,
        );
        assert!(matches!(
            detect_thermal_disc(&v, 100, 80, &cfg).unwrap(),
            Err(Rejection::NotDiscLike { .. })
        ));
        // Tiny spot.
        let v = render(
            100,
            80,
            &[disc(50.0, 40.0, 1.2, 1.2, 0.0)],
            100.0,
            180.0,
            1.5,
            6,
        );
        assert!(matches!(
            detect_thermal_disc(&v, 100, 80, &cfg).unwrap(),
            Err(Rejection::TooSmall { .. }) | Err(Rejection::NoTarget)
        ));
        // Bad input is an error, not a rejection.
        assert!(detect_thermal_disc(&[0.0; 10], 5, 2, &cfg).is_err());
    }

    #[test]
    fn thermal_disc_beside_a_warm_bar_is_chosen() {
        let v = render(
            120,
            90,
            &[
                disc(40.0, 45.0, 8.0, 7.0, 0.0),
                disc(90.0, 45.0, 25.0, 5.0, 1.3),
            ],
            100.0,
            180.0,
            1.5,
            7,
        );
        let d = detect_thermal_disc(&v, 120, 90, &ThermalDiscConfig::default())
            .unwrap()
            .unwrap();
        assert!((d.center.0 - 40.0).hypot(d.center.1 - 45.0) < 0.1, "{d:?}");
    }

    #[test]
    fn correspondence_reports_each_view() {
        let ok = Ok(DiscDetection {
            center: (1.0, 2.0),
            axes: (3.0, 3.0),
            angle: 0.0,
            residual_px: 0.1,
            area_px: 28.0,
            confidence: 0.5,
            boundary_points: 20,
            contrast: 10.0,
        });
        let c = correspondence(&ok, &ok).unwrap();
        assert_eq!((c.color.x, c.thermal.y), (1.0, 2.0));
        let r = correspondence(&ok, &Err(Rejection::NoTarget)).unwrap_err();
        assert_eq!(r.color, None);
        assert_eq!(r.thermal, Some(Rejection::NoTarget));
        assert!(r.to_string().contains("thermal"));
    }

    #[test]
    fn configs_round_trip_through_toml_and_fill_defaults() {
        let cfg = ThermalDiscConfig {
            threshold: ThermalThreshold::SigmaAboveMedian { k: 5.0 },
            ..Default::default()
        };
        let text = toml::to_string(&cfg).unwrap();
        let back: ThermalDiscConfig = toml::from_str(&text).unwrap();
        assert_eq!(back, cfg);
        let partial: ThermalDiscConfig = toml::from_str("reject_attached = true").unwrap();
        assert!(partial.reject_attached);
        assert_eq!(partial.shape, DiscShapeConfig::default());
        let c: crate::calib::hue::ColorDiscConfig =
            toml::from_str("target_hue_deg = 320.0").unwrap();
        assert_eq!(c.target_hue_deg, Some(320.0));
        assert_eq!(c.components, 6);
    }

    #[test]
    fn perspective_bias_formula() {
        let e = disc(0.0, 0.0, 50.0, 50.0 * 10f64.to_radians().cos(), 0.0);
        let b = perspective_bias_px(&e, 500.0);
        // f R² sinθ cosθ / Z² with f R / Z = 50: 2500/500 * sin10 cos10.
        assert!((b - 5.0 * 10f64.to_radians().sin() * 10f64.to_radians().cos()).abs() < 1e-9);
    }
}
