//! A small single-view 2-D sequence generator for the local background models
//! (paper §6.2): a textured room, a person-shaped silhouette (ellipses for head, torso and
//! legs) that walks in, stands in front of a chair, and walks out; a cast shadow on the
//! floor (background darkened with the same chromaticity); a specular highlight on the wall;
//! a global slow illumination drift; Gaussian sensor noise. The thermal version (registered
//! to the colour view, same pixels) has a noisy ambient background, a warm person, and the
//! chair left warm after the person leaves it. Every frame comes with ground-truth masks.
//!
//! Deterministic per seed: frame `t` depends only on (config, seed, t).
//!
//! Timeline (frames): `0..train_frames` is the training period, empty except for a person
//! running across during `training_person` (to exercise the codebook's MNRL filter; thermal
//! training should use the frames before it); then the person walks in to the chair,
//! stays `stay_frames`, walks out, and the chair cools down.

use image::{GrayImage, ImageBuffer, Luma, Rgb, RgbImage};
use thermovis::bgs::thermal::Gray16Image;
use thermovis::mask::Mask;
use thermovis::rng::Rng;

/// Parameters of a layered sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct LayeredConfig {
    pub width: u32,
    pub height: u32,
    /// Frames of the training period.
    pub train_frames: u32,
    /// Frames (within the training period) when a person runs across.
    pub training_person: (u32, u32),
    /// Frames to walk from the edge to the chair (and from the chair out).
    pub walk_frames: u32,
    /// Frames the person stays in front of the chair.
    pub stay_frames: u32,
    /// Empty frames at the end (the chair cools).
    pub tail_frames: u32,
    /// Colour noise σ per channel, grey levels.
    pub color_noise: f64,
    /// Thermal noise σ, 8-bit grey levels.
    pub thermal_noise: f64,
    /// Cast-shadow darkening factor (same chromaticity).
    pub shadow_factor: f64,
    /// Specular-highlight brightening factor.
    pub highlight_gain: f64,
    /// Illumination gain reached at the end (linear from 1 after training).
    pub final_gain: f64,
    /// Chair warmth just after the person leaves, grey levels above ambient.
    pub chair_warmth: f64,
    /// Chair cooling time constant, frames.
    pub chair_tau: f64,
    /// Ambient thermal drift over the whole sequence, grey levels.
    pub ambient_drift: f64,
}

impl Default for LayeredConfig {
    fn default() -> Self {
        LayeredConfig {
            width: 160,
            height: 120,
            train_frames: 60,
            training_person: (25, 45),
            walk_frames: 45,
            stay_frames: 40,
            tail_frames: 40,
            color_noise: 3.0,
            thermal_noise: 1.5,
            shadow_factor: 0.6,
            highlight_gain: 1.25,
            final_gain: 1.2,
            chair_warmth: 40.0,
            chair_tau: 25.0,
            ambient_drift: 3.0,
        }
    }
}

impl LayeredConfig {
    /// Total number of frames.
    pub fn frames(&self) -> u32 {
        self.train_frames + 2 * self.walk_frames + self.stay_frames + self.tail_frames
    }
    /// First frame after the person left the chair.
    pub fn leave_frame(&self) -> u32 {
        self.train_frames + self.walk_frames + self.stay_frames
    }
}

/// One frame with its ground truth.
#[derive(Debug, Clone)]
pub struct LayeredFrame {
    pub t: u32,
    pub color: RgbImage,
    /// Thermal, 8-bit.
    pub thermal: GrayImage,
    /// The same thermal frame with 16-bit precision (8-bit value × 64 before rounding).
    pub thermal16: Gray16Image,
    /// Person pixels (both views).
    pub person: Mask,
    /// Cast-shadow pixels (background, darkened), not overlapping the person.
    pub shadow: Mask,
    /// Specular-highlight pixels (background, brightened), not overlapping the person.
    pub highlight: Mask,
    /// Chair pixels that are still warm in the thermal view (background in truth, but
    /// expected to be reported by the thermal model alone).
    pub warm_chair: Mask,
}

/// The scene: texture and geometry fixed by the seed.
#[derive(Debug, Clone)]
pub struct LayeredScene {
    cfg: LayeredConfig,
    seed: u64,
    albedo: Vec<[f64; 3]>,
    ambient: Vec<f64>,
    floor_y: f64,
    chair: (f64, f64, f64, f64),
}

#[derive(Clone, Copy)]
enum Part {
    Head,
    Torso,
    Legs,
}

struct Person {
    cx: f64,
    feet: f64,
    size: f64,
    swing: f64,
}

impl Person {
    fn part(&self, x: f64, y: f64) -> Option<Part> {
        let s = self.size;
        let inside = |cx: f64, cy: f64, rx: f64, ry: f64| {
            let (u, v) = ((x - cx) / rx, (y - cy) / ry);
            u * u + v * v <= 1.0
        };
        if inside(self.cx, self.feet - 0.9 * s, 0.07 * s, 0.085 * s) {
            Some(Part::Head)
        } else if inside(self.cx, self.feet - 0.6 * s, 0.13 * s, 0.22 * s) {
            Some(Part::Torso)
        } else if inside(
            self.cx - 0.05 * s + self.swing,
            self.feet - 0.22 * s,
            0.05 * s,
            0.23 * s,
        ) || inside(
            self.cx + 0.05 * s - self.swing,
            self.feet - 0.22 * s,
            0.05 * s,
            0.23 * s,
        ) {
            Some(Part::Legs)
        } else {
            None
        }
    }

    fn in_shadow(&self, x: f64, y: f64) -> bool {
        let s = self.size;
        let (u, v) = (
            (x - (self.cx + 0.3 * s)) / (0.35 * s),
            (y - (self.feet - 0.01 * s)) / (0.07 * s),
        );
        u * u + v * v <= 1.0
    }
}

const SKIN: [f64; 3] = [205.0, 150.0, 120.0];
const SHIRT: [f64; 3] = [40.0, 75.0, 165.0];
const TROUSERS: [f64; 3] = [45.0, 50.0, 85.0];
const CHAIR: [f64; 3] = [110.0, 70.0, 45.0];

impl LayeredScene {
    pub fn new(cfg: LayeredConfig, seed: u64) -> Self {
        let (w, h) = (cfg.width as usize, cfg.height as usize);
        let mut rng = Rng::new(seed);
        let floor_y = 0.62 * h as f64;
        let size = 0.6 * h as f64;
        let feet = 0.92 * h as f64;
        let ccx = 0.45 * w as f64;
        let chair = (
            ccx - 0.13 * size,
            feet - 0.55 * size,
            ccx + 0.13 * size,
            feet - 0.05 * size,
        );
        // Posters on the wall: random rectangles and colours.
        let posters: Vec<(f64, f64, f64, f64, [f64; 3])> = (0..4)
            .map(|_| {
                let x0 = rng.range(0.0, w as f64 * 0.85);
                let y0 = rng.range(0.0, floor_y * 0.6);
                let pw = rng.range(0.08, 0.2) * w as f64;
                let ph = rng.range(0.15, 0.35) * floor_y;
                let c = [
                    rng.range(60.0, 190.0),
                    rng.range(60.0, 190.0),
                    rng.range(60.0, 190.0),
                ];
                (x0, y0, x0 + pw, y0 + ph, c)
            })
            .collect();
        let tile = (w as f64 / 8.0).max(4.0);
        let mut albedo = Vec::with_capacity(w * h);
        let mut ambient = Vec::with_capacity(w * h);
        for y in 0..h {
            for x in 0..w {
                let (xf, yf) = (x as f64, y as f64);
                let in_chair = xf >= chair.0 && xf <= chair.2 && yf >= chair.1 && yf <= chair.3;
                let (c, a) = if in_chair {
                    (CHAIR, 70.0)
                } else if yf >= floor_y {
                    let grout = (xf % tile) < 1.0 || ((yf - floor_y) % (tile * 0.5)) < 1.0;
                    let checker = ((xf / tile) as i64 + ((yf - floor_y) / (tile * 0.5)) as i64) % 2;
                    let k = if grout {
                        -45.0
                    } else if checker == 0 {
                        10.0
                    } else {
                        -10.0
                    };
                    ([170.0 + k, 150.0 + k, 120.0 + k * 0.8], 74.0)
                } else if let Some(p) = posters
                    .iter()
                    .find(|p| xf >= p.0 && xf <= p.2 && yf >= p.1 && yf <= p.3)
                {
                    (p.4, 62.0)
                } else {
                    let g = 15.0 * (xf / w as f64 - 0.5);
                    ([140.0 + g, 150.0 + g, 165.0 - g], 60.0 + 4.0 * yf / floor_y)
                };
                albedo.push(c);
                ambient.push(a);
            }
        }
        LayeredScene {
            cfg,
            seed,
            albedo,
            ambient,
            floor_y,
            chair,
        }
    }

    pub fn config(&self) -> &LayeredConfig {
        &self.cfg
    }

    fn person_at(&self, t: u32) -> Option<Person> {
        let c = &self.cfg;
        let (w, h) = (c.width as f64, c.height as f64);
        let size = 0.6 * h;
        let feet = 0.92 * h;
        let (left, right, chair_x) = (-0.15 * w, 1.15 * w, 0.45 * w);
        let lerp = |a: f64, b: f64, u: f64| a + (b - a) * u;
        let (t0, t1) = c.training_person;
        let cx = if t >= t0 && t < t1 {
            lerp(left, right, (t - t0) as f64 / (t1 - t0) as f64)
        } else if t >= c.train_frames {
            let k = t - c.train_frames;
            if k < c.walk_frames {
                lerp(left, chair_x, k as f64 / c.walk_frames as f64)
            } else if k < c.walk_frames + c.stay_frames {
                chair_x
            } else if k < 2 * c.walk_frames + c.stay_frames {
                let u = (k - c.walk_frames - c.stay_frames) as f64 / c.walk_frames as f64;
                lerp(chair_x, right, u)
            } else {
                return None;
            }
        } else {
            return None;
        };
        let walking = (cx - chair_x).abs() > 1e-9;
        let swing = if walking {
            0.04 * size * (cx / (0.25 * size)).sin()
        } else {
            0.0
        };
        Some(Person {
            cx,
            feet,
            size,
            swing,
        })
    }

    /// Renders frame `t` (any t; frames past the end are empty scenes).
    pub fn frame(&self, t: u32) -> LayeredFrame {
        let c = &self.cfg;
        let (w, h) = (c.width, c.height);
        let mut rng = Rng::new(
            self.seed
                .wrapping_mul(0x9E37_79B9_7F4A_7C15)
                .wrapping_add(t as u64 + 1),
        );
        let person = self.person_at(t);
        let gain = if t < c.train_frames {
            1.0
        } else {
            let span = (c.frames() - c.train_frames).max(1) as f64;
            1.0 + (c.final_gain - 1.0) * ((t - c.train_frames) as f64 / span).min(1.0)
        };
        let hl_on = t >= c.train_frames + 30 && t < c.train_frames + 130;
        let (hx, hy) = (0.75 * w as f64, 0.3 * h as f64);
        let (hrx, hry) = (0.08 * w as f64, 0.08 * h as f64);
        let warmth = if t >= c.leave_frame() {
            c.chair_warmth * (-((t - c.leave_frame()) as f64) / c.chair_tau).exp()
        } else {
            0.0
        };
        let ambient_drift = c.ambient_drift * t as f64 / c.frames().max(1) as f64;
        let mut out = LayeredFrame {
            t,
            color: RgbImage::new(w, h),
            thermal: GrayImage::new(w, h),
            thermal16: ImageBuffer::new(w, h),
            person: Mask::new(w, h),
            shadow: Mask::new(w, h),
            highlight: Mask::new(w, h),
            warm_chair: Mask::new(w, h),
        };
        for y in 0..h {
            for x in 0..w {
                let i = (y * w + x) as usize;
                let (xf, yf) = (x as f64, y as f64);
                let part = person.as_ref().and_then(|p| p.part(xf, yf));
                let (rgb, temp) = match part {
                    Some(Part::Head) => (SKIN, 195.0),
                    Some(Part::Torso) => (SHIRT, 165.0),
                    Some(Part::Legs) => (TROUSERS, 150.0),
                    None => {
                        let mut k = gain;
                        let shadow = yf >= self.floor_y
                            && person.as_ref().is_some_and(|p| p.in_shadow(xf, yf));
                        if shadow {
                            k *= c.shadow_factor;
                            out.shadow.set(x, y, true);
                        }
                        let (u, v) = ((xf - hx) / hrx, (yf - hy) / hry);
                        if hl_on && u * u + v * v <= 1.0 {
                            k *= c.highlight_gain;
                            out.highlight.set(x, y, true);
                        }
                        let ch = self.chair;
                        let in_chair = xf >= ch.0 && xf <= ch.2 && yf >= ch.1 && yf <= ch.3;
                        let mut temp = self.ambient[i] + ambient_drift;
                        if in_chair && warmth > 1.0 {
                            temp += warmth;
                            out.warm_chair.set(x, y, true);
                        }
                        (self.albedo[i].map(|v| v * k), temp)
                    }
                };
                if part.is_some() {
                    out.person.set(x, y, true);
                }
                let px =
                    rgb.map(|v| (v + c.color_noise * rng.normal()).round().clamp(0.0, 255.0) as u8);
                out.color.put_pixel(x, y, Rgb(px));
                let tv = temp + c.thermal_noise * rng.normal();
                out.thermal
                    .put_pixel(x, y, Luma([tv.round().clamp(0.0, 255.0) as u8]));
                out.thermal16.put_pixel(
                    x,
                    y,
                    Luma([(tv * 64.0).round().clamp(0.0, 65535.0) as u16]),
                );
            }
        }
        out
    }
}

/// Pixel counts of a predicted mask against ground truth, with optional don't-care pixels.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counts {
    pub tp: u64,
    pub fp: u64,
    pub fn_: u64,
    pub tn: u64,
}

impl Counts {
    /// Adds one frame; pixels set in `ignore` are skipped.
    pub fn add(&mut self, pred: &Mask, truth: &Mask, ignore: Option<&Mask>) {
        let ig = ignore.map(|m| m.as_raw());
        for (i, (&p, &g)) in pred.as_raw().iter().zip(truth.as_raw()).enumerate() {
            if ig.is_some_and(|m| m[i] != 0) {
                continue;
            }
            match (p != 0, g != 0) {
                (true, true) => self.tp += 1,
                (true, false) => self.fp += 1,
                (false, true) => self.fn_ += 1,
                (false, false) => self.tn += 1,
            }
        }
    }
    pub fn precision(&self) -> f64 {
        self.tp as f64 / (self.tp + self.fp).max(1) as f64
    }
    pub fn recall(&self) -> f64 {
        self.tp as f64 / (self.tp + self.fn_).max(1) as f64
    }
    pub fn f1(&self) -> f64 {
        let (p, r) = (self.precision(), self.recall());
        if p + r == 0.0 {
            0.0
        } else {
            2.0 * p * r / (p + r)
        }
    }
}
