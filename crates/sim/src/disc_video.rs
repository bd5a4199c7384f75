//! Simulated calibration videos of the paper's target (§4, Fig. 5): a heated, coloured
//! circular plate moved around in front of a colour + thermal rig, rendered by both cameras
//! with their own resolution, lens distortion, blur and noise, plus a distractor in each
//! modality (an elongated object of a similar hue in colour; a warm radiator in thermal).
//! Every frame comes with the TRUE image of the plate's 3-D centre in each view (projected
//! and then distorted), which is what a correspondence should be.
//!
//! ## Model
//! - World frame = colour camera frame (metres; x right, y down, z forward).
//! - Each camera: pinhole `x_ideal = f (R X + t)_xy / (R X + t)_z + c`, then the contract's
//!   radial model ([`RadialDistortion`], raw → ideal in closed form; ideal → raw by Newton).
//!   This is a minimal private camera; it can move onto the shared camera type
//!   (`geom::camera`, `sim::rig`) once those land.
//! - Rendering: for each raw pixel near the plate, 5×5 sub-samples are undistorted, cast as
//!   rays and intersected with the plate's plane (exact perspective, exact distortion), giving
//!   the pixel's coverage. The frame is `blur(background) + blur(coverage · (plate −
//!   background))` (the blur is linear, so the background is blurred once per video), a
//!   Gaussian point-spread function per camera, then Gaussian noise and quantisation.
//! - Thermal frames are 16-bit counts of `100 × kelvin` (0.01 K per count); [`thermal_to_u8`]
//!   maps a temperature window to 8 bits.
//! - Plate orientation: its normal is the rig's −z axis tilted by a random angle up to
//!   [`DiscVideoConfig::max_tilt_deg`] (a person holding the plate roughly facing the
//!   cameras). [`DiscTruth::color_offset_px`] / `thermal_offset_px` give, per frame, the exact
//!   offset between the image ellipse's centre and the true centre (the perspective bias the
//!   detector cannot see; see `thermovis::calib::disc`).

use image::{ImageBuffer, Luma, Rgb, RgbImage};
use nalgebra::{Matrix3, Rotation3, Unit, Vector3};
use thermovis::calib::ellipse::fit_ellipse;
use thermovis::geom::RadialDistortion;
use thermovis::rng::Rng;

/// Sub-samples per pixel side when rendering the plate's coverage.
const SUPERSAMPLE: usize = 5;
/// Thermal counts per kelvin.
pub const COUNTS_PER_KELVIN: f64 = 100.0;
/// Pixels a plate must stay inside the frame to count as fully visible.
const VISIBLE_MARGIN_PX: f64 = 3.0;

/// 16-bit grey image (thermal counts).
pub type Gray16Image = ImageBuffer<Luma<u16>, Vec<u16>>;

/// One camera: pinhole intrinsics, pose relative to the colour camera, radial distortion.
#[derive(Debug, Clone)]
pub struct PinholeView {
    pub width: u32,
    pub height: u32,
    pub focal_px: f64,
    pub principal: (f64, f64),
    /// Rotation world (colour camera) → this camera.
    pub rotation: Matrix3<f64>,
    /// Translation world → this camera: `X_cam = R X + t`.
    pub translation: Vector3<f64>,
    /// Raw → ideal pixels (the contract's model).
    pub distortion: RadialDistortion,
}

impl PinholeView {
    /// Raw (distorted) pixel of a world point, `None` behind the camera or where the
    /// distortion model does not invert.
    pub fn project(&self, p: &Vector3<f64>) -> Option<(f64, f64)> {
        let q = self.rotation * p + self.translation;
        if q.z <= 1e-6 {
            return None;
        }
        let xi = self.focal_px * q.x / q.z + self.principal.0;
        let yi = self.focal_px * q.y / q.z + self.principal.1;
        self.distortion.distort(xi, yi)
    }

    /// Ideal (undistorted) pixel of a world point.
    pub fn project_ideal(&self, p: &Vector3<f64>) -> Option<(f64, f64)> {
        let q = self.rotation * p + self.translation;
        (q.z > 1e-6).then(|| {
            (
                self.focal_px * q.x / q.z + self.principal.0,
                self.focal_px * q.y / q.z + self.principal.1,
            )
        })
    }

    /// Camera centre and world direction of the ray through raw pixel `(u, v)`.
    fn ray(&self, u: f64, v: f64) -> (Vector3<f64>, Vector3<f64>) {
        let (xi, yi) = self.distortion.undistort(u, v);
        let d_cam = Vector3::new(
            (xi - self.principal.0) / self.focal_px,
            (yi - self.principal.1) / self.focal_px,
            1.0,
        );
        let rt = self.rotation.transpose();
        (-(rt * self.translation), rt * d_cam)
    }

    fn inside(&self, (x, y): (f64, f64), margin: f64) -> bool {
        x >= margin
            && y >= margin
            && x <= self.width as f64 - 1.0 - margin
            && y <= self.height as f64 - 1.0 - margin
    }
}

/// The two cameras.
#[derive(Debug, Clone)]
pub struct DiscRig {
    pub color: PinholeView,
    pub thermal: PinholeView,
}

fn random_view(rng: &mut Rng, sizes: &[(u32, u32)], hfov_deg: (f64, f64)) -> PinholeView {
    let (w, h) = sizes[rng.below(sizes.len())];
    let hfov = rng.range(hfov_deg.0, hfov_deg.1).to_radians();
    let focal = w as f64 / 2.0 / (hfov / 2.0).tan();
    let principal = (
        (w as f64 - 1.0) / 2.0 + rng.range(-0.02, 0.02) * w as f64,
        (h as f64 - 1.0) / 2.0 + rng.range(-0.02, 0.02) * h as f64,
    );
    // Mild barrel distortion: 0.5–2.5 % radial stretch at the corner.
    let rc2 = (w as f64 / 2.0).powi(2) + (h as f64 / 2.0).powi(2);
    let k1 = rng.range(0.005, 0.025) / rc2;
    PinholeView {
        width: w,
        height: h,
        focal_px: focal,
        principal,
        rotation: Matrix3::identity(),
        translation: Vector3::zeros(),
        distortion: RadialDistortion {
            center: [principal.0, principal.1],
            k: vec![k1],
        },
    }
}

impl DiscRig {
    /// A random rig: colour 640×480 or 320×240 (HFOV 50–65°), thermal 320×240 or 160×120
    /// (HFOV 38–50°), thermal camera 8–12 cm to the right, rotated by up to 2° per axis.
    pub fn random(rng: &mut Rng) -> DiscRig {
        let color = random_view(rng, &[(640, 480), (320, 240)], (50.0, 65.0));
        let mut thermal = random_view(rng, &[(320, 240), (160, 120)], (38.0, 50.0));
        let r = Rotation3::from_euler_angles(
            rng.range(-2.0, 2.0).to_radians(),
            rng.range(-2.0, 2.0).to_radians(),
            rng.range(-2.0, 2.0).to_radians(),
        );
        let centre = Vector3::new(
            rng.range(0.08, 0.12),
            rng.range(-0.01, 0.01),
            rng.range(-0.01, 0.01),
        );
        thermal.rotation = *r.matrix();
        thermal.translation = -(r * centre);
        DiscRig { color, thermal }
    }
}

/// A plate in the world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiscPose {
    pub center: Vector3<f64>,
    /// Unit normal.
    pub normal: Vector3<f64>,
    pub radius: f64,
}

impl DiscPose {
    fn rim(&self, t: f64) -> Vector3<f64> {
        let a = if self.normal.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        let u = self.normal.cross(&a).normalize();
        let v = self.normal.cross(&u);
        self.center + self.radius * (t.cos() * u + t.sin() * v)
    }

    /// Ray–plate intersection test.
    fn hit(&self, o: &Vector3<f64>, d: &Vector3<f64>) -> bool {
        let den = self.normal.dot(d);
        if den.abs() < 1e-12 {
            return false;
        }
        let s = self.normal.dot(&(self.center - o)) / den;
        s > 0.0 && (o + s * d - self.center).norm_squared() <= self.radius * self.radius
    }
}

/// Configuration of a simulated calibration video.
#[derive(Debug, Clone, PartialEq)]
pub struct DiscVideoConfig {
    pub frames: usize,
    /// Plate radius range, metres (one radius per video).
    pub radius_m: (f64, f64),
    /// Plate depth range, metres.
    pub depth_m: (f64, f64),
    /// Largest tilt of the plate's normal from the rig's optical axis, degrees.
    pub max_tilt_deg: f64,
    /// Gaussian PSF σ, pixels, of the colour and thermal cameras.
    pub blur_px: (f64, f64),
    /// Noise σ: colour levels (of 255), thermal counts (0.01 K).
    pub noise: (f64, f64),
    /// Plate temperature above ambient, kelvin.
    pub heat_k: (f64, f64),
    /// Whether to add the distractors (similar-hue bar, warm radiator).
    pub distractors: bool,
}

impl Default for DiscVideoConfig {
    fn default() -> Self {
        DiscVideoConfig {
            frames: 30,
            radius_m: (0.10, 0.15),
            depth_m: (1.5, 10.0),
            max_tilt_deg: 10.0,
            blur_px: (0.6, 0.8),
            noise: (2.0, 4.0),
            heat_k: (8.0, 20.0),
            distractors: true,
        }
    }
}

/// Truth for one plate in one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct DiscTruth {
    pub pose: DiscPose,
    /// True projected centre in each raw image, `None` if the plate is not fully visible.
    pub color: Option<(f64, f64)>,
    pub thermal: Option<(f64, f64)>,
    /// Distance between the (distorted) image ellipse's centre and the true centre, pixels:
    /// the perspective (and distortion) bias a perfect ellipse detector still has.
    pub color_offset_px: f64,
    pub thermal_offset_px: f64,
    /// Centre of the image ellipse (fitted to the exactly projected, distorted rim), per view;
    /// `None` if the plate is not fully visible there.
    pub color_ellipse_center: Option<(f64, f64)>,
    pub thermal_ellipse_center: Option<(f64, f64)>,
}

/// One rendered frame pair with its truth.
#[derive(Debug, Clone)]
pub struct DiscFrame {
    pub color: RgbImage,
    pub thermal: Gray16Image,
    pub truth: Vec<DiscTruth>,
}

/// A scene: rig, plate appearance and the static (pre-blurred) backgrounds.
#[derive(Debug, Clone)]
pub struct DiscScene {
    pub rig: DiscRig,
    pub config: DiscVideoConfig,
    pub radius: f64,
    /// Plate colour (linear RGB, 0–255) and its hue, degrees.
    pub plate_rgb: [f64; 3],
    pub plate_hue_deg: f64,
    pub ambient_c: f64,
    pub plate_c: f64,
    color_bg: Vec<[f64; 3]>,
    color_bg_blurred: Vec<[f64; 3]>,
    thermal_bg: Vec<f64>,
    thermal_bg_blurred: Vec<f64>,
}

/// Hue of an RGB triple, degrees.
fn hue_of(c: [f64; 3]) -> f64 {
    let q = c.map(|v| v.round().clamp(0.0, 255.0) as u8);
    thermovis::calib::hue::rgb_to_hsv(q[0], q[1], q[2]).0
}

/// RGB (0–255) of hue `h` degrees at saturation `s` and value `v`.
fn hsv_rgb(h: f64, s: f64, v: f64) -> [f64; 3] {
    let c = v * s;
    let hp = h.rem_euclid(360.0) / 60.0;
    let x = c * (1.0 - (hp % 2.0 - 1.0).abs());
    let (r, g, b) = match hp as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    [(r + m) * 255.0, (g + m) * 255.0, (b + m) * 255.0]
}

/// Axis-aligned rectangle `(x0, x1, y0, y1)`, pixels.
type Rect = (f64, f64, f64, f64);

/// Exact coverage of pixel `(x, y)` by the axis-aligned rectangle `[x0, x1] × [y0, y1]`
/// (pixel = unit square centred on its coordinates).
fn rect_coverage(x: usize, y: usize, r: Rect) -> f64 {
    let ox = ((x as f64 + 0.5).min(r.1) - (x as f64 - 0.5).max(r.0)).max(0.0);
    let oy = ((y as f64 + 0.5).min(r.3) - (y as f64 - 0.5).max(r.2)).max(0.0);
    ox * oy
}

fn gaussian_kernel(sigma: f64) -> Vec<f64> {
    let r = (3.0 * sigma).ceil().max(1.0) as i64;
    let mut k: Vec<f64> = (-r..=r)
        .map(|i| (-0.5 * (i as f64 / sigma).powi(2)).exp())
        .collect();
    let s: f64 = k.iter().sum();
    k.iter_mut().for_each(|v| *v /= s);
    k
}

/// Separable Gaussian blur of `C` channels, edges clamped.
fn blur<const C: usize>(v: &[[f64; C]], w: usize, h: usize, sigma: f64) -> Vec<[f64; C]> {
    let k = gaussian_kernel(sigma);
    let r = (k.len() / 2) as i64;
    let mut tmp = vec![[0.0; C]; w * h];
    for y in 0..h {
        for x in 0..w {
            let mut acc = [0.0; C];
            for (j, kv) in k.iter().enumerate() {
                let xx = (x as i64 + j as i64 - r).clamp(0, w as i64 - 1) as usize;
                for c in 0..C {
                    acc[c] += kv * v[y * w + xx][c];
                }
            }
            tmp[y * w + x] = acc;
        }
    }
    let mut out = vec![[0.0; C]; w * h];
    for y in 0..h {
        for x in 0..w {
            let mut acc = [0.0; C];
            for (j, kv) in k.iter().enumerate() {
                let yy = (y as i64 + j as i64 - r).clamp(0, h as i64 - 1) as usize;
                for c in 0..C {
                    acc[c] += kv * tmp[yy * w + x][c];
                }
            }
            out[y * w + x] = acc;
        }
    }
    out
}

fn kelvin_counts(t_c: f64) -> f64 {
    (t_c + 273.15) * COUNTS_PER_KELVIN
}

impl DiscScene {
    /// Builds a scene on `rig`: plate colour (a saturated hue), backgrounds and distractors.
    pub fn new(rig: DiscRig, config: DiscVideoConfig, rng: &mut Rng) -> DiscScene {
        let radius = rng.range(config.radius_m.0, config.radius_m.1);
        let plate_hue = rng.range(0.0, 360.0);
        let plate_rgb = hsv_rgb(plate_hue, rng.range(0.75, 0.95), rng.range(0.75, 0.9));
        let plate_hue_deg = hue_of(plate_rgb);
        let ambient_c = rng.range(19.0, 24.0);
        let plate_c = ambient_c + rng.range(config.heat_k.0, config.heat_k.1);

        // Colour background: low-saturation walls with a gradient and texture, a few
        // saturated objects of hues far from the plate's, and a similar-hue bar.
        let (w, h) = (rig.color.width as usize, rig.color.height as usize);
        let wall = hsv_rgb(
            rng.range(0.0, 360.0),
            rng.range(0.05, 0.2),
            rng.range(0.45, 0.7),
        );
        let (gx, gy) = (rng.range(-0.15, 0.15), rng.range(-0.15, 0.15));
        let (fx, fy, ph) = (
            rng.range(0.01, 0.05),
            rng.range(0.01, 0.05),
            rng.range(0.0, 6.3),
        );
        let mut color_bg: Vec<[f64; 3]> = (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f64 / w as f64, (i / w) as f64 / h as f64);
                let tex = 6.0 * ((i % w) as f64 * fx + ph).sin() * ((i / w) as f64 * fy).cos();
                let g = 1.0 + gx * (x - 0.5) + gy * (y - 0.5);
                wall.map(|c| c * g + tex)
            })
            .collect();
        let mut rects: Vec<(Rect, [f64; 3])> = Vec::new();
        for _ in 0..3 {
            let hue = plate_hue + rng.range(70.0, 290.0);
            let col = hsv_rgb(hue, rng.range(0.4, 0.9), rng.range(0.4, 0.9));
            let (cx, cy) = (rng.range(0.0, w as f64), rng.range(0.0, h as f64));
            let (hw, hh) = (
                rng.range(0.03, 0.12) * w as f64,
                rng.range(0.03, 0.12) * h as f64,
            );
            rects.push(((cx - hw, cx + hw, cy - hh, cy + hh), col));
        }
        if config.distractors {
            let hue = plate_hue + rng.range(-8.0, 8.0);
            let col = hsv_rgb(hue, rng.range(0.6, 0.9), rng.range(0.6, 0.9));
            let (cx, cy) = (
                rng.range(0.15, 0.85) * w as f64,
                rng.range(0.15, 0.85) * h as f64,
            );
            // Elongated: a bar 4–6 times longer than wide.
            let hw = rng.range(0.01, 0.025) * w as f64;
            let hh = hw * rng.range(4.0, 6.0);
            rects.push(((cx - hw, cx + hw, cy - hh, cy + hh), col));
        }
        for (r, col) in &rects {
            let (x0, x1) = (
                r.0.floor().max(0.0) as usize,
                (r.1.ceil().max(0.0) as usize).min(w - 1),
            );
            let (y0, y1) = (
                r.2.floor().max(0.0) as usize,
                (r.3.ceil().max(0.0) as usize).min(h - 1),
            );
            for y in y0..=y1 {
                for x in x0..=x1 {
                    let a = rect_coverage(x, y, *r);
                    let p = &mut color_bg[y * w + x];
                    for c in 0..3 {
                        p[c] += a * (col[c] - p[c]);
                    }
                }
            }
        }
        let color_bg_blurred = blur(&color_bg, w, h, config.blur_px.0);

        // Thermal background: ambient with a gentle gradient, a cool window, a warm radiator.
        let (tw, th) = (rig.thermal.width as usize, rig.thermal.height as usize);
        let (tgx, tgy) = (rng.range(-1.0, 1.0), rng.range(-1.0, 1.0));
        let mut thermal_bg: Vec<[f64; 1]> = (0..tw * th)
            .map(|i| {
                let (x, y) = ((i % tw) as f64 / tw as f64, (i / tw) as f64 / th as f64);
                [kelvin_counts(ambient_c + tgx * (x - 0.5) + tgy * (y - 0.5))]
            })
            .collect();
        let mut trects = Vec::new();
        {
            let (cx, cy) = (
                rng.range(0.1, 0.9) * tw as f64,
                rng.range(0.1, 0.5) * th as f64,
            );
            let (hw, hh) = (
                rng.range(0.05, 0.12) * tw as f64,
                rng.range(0.05, 0.12) * th as f64,
            );
            trects.push((
                (cx - hw, cx + hw, cy - hh, cy + hh),
                ambient_c - rng.range(2.0, 5.0),
            ));
        }
        if config.distractors {
            let (cx, cy) = (
                rng.range(0.15, 0.85) * tw as f64,
                rng.range(0.5, 0.9) * th as f64,
            );
            let hh = rng.range(0.015, 0.03) * th as f64;
            let hw = hh * rng.range(4.0, 7.0);
            let t = ambient_c + rng.range(0.6, 1.1) * (plate_c - ambient_c);
            trects.push(((cx - hw, cx + hw, cy - hh, cy + hh), t));
        }
        for (r, t) in &trects {
            let (x0, x1) = (
                r.0.floor().max(0.0) as usize,
                (r.1.ceil().max(0.0) as usize).min(tw - 1),
            );
            let (y0, y1) = (
                r.2.floor().max(0.0) as usize,
                (r.3.ceil().max(0.0) as usize).min(th - 1),
            );
            for y in y0..=y1 {
                for x in x0..=x1 {
                    let a = rect_coverage(x, y, *r);
                    let p = &mut thermal_bg[y * tw + x][0];
                    *p += a * (kelvin_counts(*t) - *p);
                }
            }
        }
        let thermal_bg_blurred = blur(&thermal_bg, tw, th, config.blur_px.1)
            .into_iter()
            .map(|v| v[0])
            .collect();
        DiscScene {
            rig,
            config,
            radius,
            plate_rgb,
            plate_hue_deg,
            ambient_c,
            plate_c,
            color_bg,
            color_bg_blurred,
            thermal_bg: thermal_bg.into_iter().map(|v| v[0]).collect(),
            thermal_bg_blurred,
        }
    }

    /// Whether the whole plate is inside `view` (with a small margin).
    fn visible(&self, view: &PinholeView, pose: &DiscPose) -> bool {
        (0..48).all(|i| {
            view.project(&pose.rim(i as f64 * std::f64::consts::TAU / 48.0))
                .is_some_and(|p| view.inside(p, VISIBLE_MARGIN_PX))
        }) && view.project(&pose.center).is_some()
    }

    /// A random pose: depth in the configured range, tilt up to the configured maximum, and
    /// full visibility in the colour view iff `in_color`, in the thermal view iff
    /// `in_thermal` (a plate "not in" a view is entirely outside it). `None` if 2000 draws
    /// did not find one.
    pub fn random_pose(&self, rng: &mut Rng, in_color: bool, in_thermal: bool) -> Option<DiscPose> {
        let c = &self.rig.color;
        for _ in 0..2000 {
            let z = rng.range(self.config.depth_m.0, self.config.depth_m.1);
            // Uniform over a slightly enlarged colour image at that depth.
            let u = rng.range(-0.1, 1.1) * c.width as f64;
            let v = rng.range(-0.1, 1.1) * c.height as f64;
            let x = (u - c.principal.0) / c.focal_px * z;
            let y = (v - c.principal.1) / c.focal_px * z;
            let tilt = rng.range(0.0, 1.0).sqrt() * self.config.max_tilt_deg.to_radians();
            let az = rng.range(0.0, std::f64::consts::TAU);
            let axis = Unit::new_normalize(Vector3::new(az.cos(), az.sin(), 0.0));
            let normal = Rotation3::from_axis_angle(&axis, tilt) * -Vector3::z();
            let pose = DiscPose {
                center: Vector3::new(x, y, z),
                normal,
                radius: self.radius,
            };
            let ok_view = |view: &PinholeView, want: bool| {
                if want {
                    self.visible(view, &pose)
                } else {
                    self.outside(view, &pose)
                }
            };
            if ok_view(c, in_color) && ok_view(&self.rig.thermal, in_thermal) {
                return Some(pose);
            }
        }
        None
    }

    fn outside(&self, view: &PinholeView, pose: &DiscPose) -> bool {
        (0..48).all(|i| {
            view.project(&pose.rim(i as f64 * std::f64::consts::TAU / 48.0))
                .is_none_or(|p| !view.inside(p, -3.0))
        })
    }

    /// Centre of the ellipse fitted to the exactly projected (distorted) rim.
    fn ellipse_center(view: &PinholeView, pose: &DiscPose) -> Option<(f64, f64)> {
        let rim: Vec<(f64, f64)> = (0..72)
            .filter_map(|i| view.project(&pose.rim(i as f64 * std::f64::consts::TAU / 72.0)))
            .collect();
        fit_ellipse(&rim).ok().map(|f| f.ellipse.center)
    }

    /// Exact offset between the image ellipse's centre and the distorted projection of the
    /// plate's centre.
    fn offset(view: &PinholeView, pose: &DiscPose) -> f64 {
        match (Self::ellipse_center(view, pose), view.project(&pose.center)) {
            (Some(e), Some(c)) => (e.0 - c.0).hypot(e.1 - c.1),
            _ => f64::NAN,
        }
    }

    /// Per-pixel coverage of `pose` in `view` over the plate's bounding box (grown by the
    /// blur support): `(x0, y0, w, h, coverage)`; `None` if the plate is not in the view.
    fn coverage(
        view: &PinholeView,
        pose: &DiscPose,
        grow: usize,
    ) -> Option<(usize, usize, usize, usize, Vec<f64>)> {
        let pts: Vec<(f64, f64)> = (0..96)
            .filter_map(|i| view.project(&pose.rim(i as f64 * std::f64::consts::TAU / 96.0)))
            .collect();
        if pts.len() < 96 {
            return None;
        }
        let (w, h) = (view.width as i64, view.height as i64);
        let g = grow as i64 + 2;
        let x0 = (pts
            .iter()
            .map(|p| p.0)
            .fold(f64::INFINITY, f64::min)
            .floor() as i64
            - g)
            .max(0);
        let x1 = (pts
            .iter()
            .map(|p| p.0)
            .fold(f64::NEG_INFINITY, f64::max)
            .ceil() as i64
            + g)
            .min(w - 1);
        let y0 = (pts
            .iter()
            .map(|p| p.1)
            .fold(f64::INFINITY, f64::min)
            .floor() as i64
            - g)
            .max(0);
        let y1 = (pts
            .iter()
            .map(|p| p.1)
            .fold(f64::NEG_INFINITY, f64::max)
            .ceil() as i64
            + g)
            .min(h - 1);
        if x1 < x0 || y1 < y0 {
            return None;
        }
        let (bw, bh) = ((x1 - x0 + 1) as usize, (y1 - y0 + 1) as usize);
        let mut cov = vec![0.0; bw * bh];
        let n = SUPERSAMPLE as f64;
        for by in 0..bh {
            for bx in 0..bw {
                let (px, py) = ((x0 as usize + bx) as f64, (y0 as usize + by) as f64);
                let mut hits = 0usize;
                for sy in 0..SUPERSAMPLE {
                    for sx in 0..SUPERSAMPLE {
                        let u = px - 0.5 + (sx as f64 + 0.5) / n;
                        let v = py - 0.5 + (sy as f64 + 0.5) / n;
                        let (o, d) = view.ray(u, v);
                        hits += pose.hit(&o, &d) as usize;
                    }
                }
                cov[by * bw + bx] = hits as f64 / (n * n);
            }
        }
        Some((x0 as usize, y0 as usize, bw, bh, cov))
    }

    /// Renders one frame pair with the given plates (0, 1 or more); `shade` scales the
    /// plate's colour (illumination) in `(0, 1]`.
    pub fn render(&self, discs: &[DiscPose], shade: f64, rng: &mut Rng) -> DiscFrame {
        self.render_impl(discs, shade, None, rng)
    }

    /// Like [`DiscScene::render`], with each plate held from below by an arm: a band half
    /// the plate's image radius wide, from inside the plate's image down to three radii
    /// below its centre, behind the plate, at `arm_c` °C and skin-coloured. This is the
    /// paper's plate "moved around" by a person, whose arm touches the plate in both views.
    pub fn render_held(
        &self,
        discs: &[DiscPose],
        shade: f64,
        arm_c: f64,
        rng: &mut Rng,
    ) -> DiscFrame {
        self.render_impl(discs, shade, Some(arm_c), rng)
    }

    fn render_impl(
        &self,
        discs: &[DiscPose],
        shade: f64,
        arm_c: Option<f64>,
        rng: &mut Rng,
    ) -> DiscFrame {
        const SKIN: [f64; 3] = [200.0, 150.0, 120.0];
        let cv = &self.rig.color;
        let (w, h) = (cv.width as usize, cv.height as usize);
        let mut col = self.color_bg_blurred.clone();
        let plate = self.plate_rgb.map(|c| c * shade);
        for pose in discs {
            let arm = arm_c.and_then(|_| arm_rect(cv, pose)).map(|r| (r, SKIN));
            composite(
                cv,
                pose,
                &self.color_bg,
                &mut col,
                plate,
                arm,
                self.config.blur_px.0,
            );
        }
        let noise_c = self.config.noise.0;
        let color = RgbImage::from_fn(w as u32, h as u32, |x, y| {
            let p = col[y as usize * w + x as usize];
            Rgb(p.map(|v| (v + noise_c * rng.normal()).round().clamp(0.0, 255.0) as u8))
        });

        let tv = &self.rig.thermal;
        let (tw, th) = (tv.width as usize, tv.height as usize);
        let mut thm: Vec<[f64; 1]> = self.thermal_bg_blurred.iter().map(|&v| [v]).collect();
        let bg: Vec<[f64; 1]> = self.thermal_bg.iter().map(|&v| [v]).collect();
        let hot = [kelvin_counts(self.plate_c)];
        for pose in discs {
            let arm = arm_c.and_then(|t| arm_rect(tv, pose).map(|r| (r, [kelvin_counts(t)])));
            composite(tv, pose, &bg, &mut thm, hot, arm, self.config.blur_px.1);
        }
        let noise_t = self.config.noise.1;
        let thermal = Gray16Image::from_fn(tw as u32, th as u32, |x, y| {
            let v = thm[y as usize * tw + x as usize][0] + noise_t * rng.normal();
            Luma([v.round().clamp(0.0, u16::MAX as f64) as u16])
        });

        let truth = discs
            .iter()
            .map(|pose| DiscTruth {
                pose: *pose,
                color: self
                    .visible(cv, pose)
                    .then(|| cv.project(&pose.center))
                    .flatten(),
                thermal: self
                    .visible(tv, pose)
                    .then(|| tv.project(&pose.center))
                    .flatten(),
                color_offset_px: Self::offset(cv, pose),
                thermal_offset_px: Self::offset(tv, pose),
                color_ellipse_center: self
                    .visible(cv, pose)
                    .then(|| Self::ellipse_center(cv, pose))
                    .flatten(),
                thermal_ellipse_center: self
                    .visible(tv, pose)
                    .then(|| Self::ellipse_center(tv, pose))
                    .flatten(),
            })
            .collect();
        DiscFrame {
            color,
            thermal,
            truth,
        }
    }
}

/// The arm holding `pose` in `view` (see [`DiscScene::render_held`]), image space.
fn arm_rect(view: &PinholeView, pose: &DiscPose) -> Option<Rect> {
    let (cx, cy) = view.project(&pose.center)?;
    let z = (view.rotation * pose.center + view.translation).z;
    let r = view.focal_px * pose.radius / z;
    Some((cx - 0.25 * r, cx + 0.25 * r, cy + 0.5 * r, cy + 3.0 * r))
}

/// Adds one plate (and the arm behind it, if any) to the blurred frame `out`:
/// `out += blur(v − bg)` over the affected window, `v` being the unblurred composite
/// `bg → arm → plate` by exact coverage (the blur is linear, so the static background is
/// blurred once per video).
fn composite<const C: usize>(
    view: &PinholeView,
    pose: &DiscPose,
    bg: &[[f64; C]],
    out: &mut [[f64; C]],
    plate: [f64; C],
    arm: Option<(Rect, [f64; C])>,
    sigma: f64,
) {
    let (w, h) = (view.width as usize, view.height as usize);
    let grow = gaussian_kernel(sigma).len() / 2;
    let Some((px0, py0, pw, ph, cov)) = DiscScene::coverage(view, pose, grow) else {
        return;
    };
    // Window: the plate's, grown to hold the arm and its blur.
    let (mut x0, mut y0, mut x1, mut y1) = (px0, py0, px0 + pw - 1, py0 + ph - 1);
    if let Some((r, _)) = arm {
        let g = grow as f64 + 2.0;
        x0 = x0.min((r.0 - g).floor().max(0.0) as usize);
        y0 = y0.min((r.2 - g).floor().max(0.0) as usize);
        x1 = x1.max(((r.1 + g).ceil().max(0.0) as usize).min(w - 1));
        y1 = y1.max(((r.3 + g).ceil().max(0.0) as usize).min(h - 1));
    }
    let (bw, bh) = (x1 - x0 + 1, y1 - y0 + 1);
    let mut delta = vec![[0.0; C]; bw * bh];
    for (i, d) in delta.iter_mut().enumerate() {
        let (x, y) = (x0 + i % bw, y0 + i / bw);
        let b = bg[y * w + x];
        let mut under = b;
        if let Some((r, v)) = arm {
            let a = rect_coverage(x, y, r);
            for c in 0..C {
                under[c] += a * (v[c] - under[c]);
            }
        }
        let c_plate = if x >= px0 && y >= py0 && x < px0 + pw && y < py0 + ph {
            cov[(y - py0) * pw + (x - px0)]
        } else {
            0.0
        };
        for c in 0..C {
            d[c] = under[c] + c_plate * (plate[c] - under[c]) - b[c];
        }
    }
    let bl = blur(&delta, bw, bh, sigma);
    for (i, v) in bl.iter().enumerate() {
        let p = &mut out[(y0 + i / bw) * w + x0 + i % bw];
        for c in 0..C {
            p[c] += v[c];
        }
    }
}

/// A calibration video: the scene and its frames, each with one plate visible in both views.
#[derive(Debug, Clone)]
pub struct DiscVideo {
    pub scene: DiscScene,
    pub frames: Vec<DiscFrame>,
}

/// Renders a calibration video on a random rig (seeded).
pub fn disc_video(config: &DiscVideoConfig, seed: u64) -> DiscVideo {
    let mut rng = Rng::new(seed);
    let rig = DiscRig::random(&mut rng);
    disc_video_on(rig, config, &mut rng)
}

/// Renders a calibration video on a given rig.
pub fn disc_video_on(rig: DiscRig, config: &DiscVideoConfig, rng: &mut Rng) -> DiscVideo {
    let scene = DiscScene::new(rig, config.clone(), rng);
    let mut frames = Vec::with_capacity(config.frames);
    for _ in 0..config.frames {
        let Some(pose) = scene.random_pose(rng, true, true) else {
            continue;
        };
        let shade = rng.range(0.75, 1.0);
        frames.push(scene.render(&[pose], shade, rng));
    }
    DiscVideo { scene, frames }
}

/// Maps thermal counts linearly from `[lo_c, hi_c]` °C onto 0–255.
pub fn thermal_to_u8(img: &Gray16Image, lo_c: f64, hi_c: f64) -> image::GrayImage {
    let (lo, hi) = (kelvin_counts(lo_c), kelvin_counts(hi_c));
    image::GrayImage::from_fn(img.width(), img.height(), |x, y| {
        let v = img.get_pixel(x, y)[0] as f64;
        Luma([(255.0 * (v - lo) / (hi - lo)).round().clamp(0.0, 255.0) as u8])
    })
}

#[cfg(test)]
mod tests;
