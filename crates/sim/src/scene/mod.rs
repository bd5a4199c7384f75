//! Synthetic benchmark scenes for the paper's §7 experiments 2–5 (issues 5 and 6): a 3-D room
//! with articulated people, ray-cast independently into BOTH cameras of a [`StereoRig`], with
//! pixel ground truth and per-frame 3-D truth.
//!
//! - [`presets::preset`]: `hallway` (one person walking from 10 m to 2 m, experiments 2–3),
//!   `whiteboard` (three sitters; the middle one writes on a whiteboard, walks behind it and
//!   behind another person and leaves left, then the right one follows; chairs stay warm,
//!   experiments 4–5), `privacy` (two people, one to be filled and one removed, experiment 5),
//!   `stress` (illumination change, clothing the wall's colour, strong shadows and highlights,
//!   a warm chair, thermal noise, a 160×120 thermal camera with its own lens distortion).
//! - [`render::Renderer`]: per-frame colour and thermal images, ground-truth masks in both
//!   views, the person truth, and test masks (cast shadows in colour, warm chairs).
//! - [`io::write_sequence`]: the contract's sequence directory (`color/`, `thermal/`,
//!   `background/…`, `gt/`, `gt_thermal/`, `truth.json`).
//! - [`truth::true_disparity`]: the true rectified disparity of a 3-D point under any
//!   rectification.
//!
//! ## Rendering model (the paper does not specify one; these are the choices)
//! - Each camera casts, per sample, the ray of its raw pixel: raw → ideal through the lens
//!   model's closed-form undistortion, then `K⁻¹`. Images are therefore distorted exactly as the
//!   rig's [`thermovis::geom::LensDistortion`] says.
//! - `supersample × supersample` samples a pixel (2×2 by default), averaged (anti-aliasing).
//! - Ground truth: a pixel is foreground (255) when ≥ 50 % of its samples hit a person. With
//!   [`Scene::mask_dont_care`] pixels of partial coverage (some but not all samples on a
//!   person: a 1-px band along silhouettes) are marked 128 ("don't care" in the contract); the
//!   presets leave it off so the masks are strictly 0/255, like the paper's hand-segmented
//!   ground truth. Truth boxes and `visible_px_*` always follow the ≥ 50 % rule.
//! - Colour: albedo × (ambient + diffuse · Lambert · falloff · visibility) + Blinn–Phong
//!   highlight on glossy surfaces, times a global illumination gain that may drift over the
//!   sequence; visibility is a shadow ray to the point light, so a shadow keeps the lit
//!   surface's chromaticity and scales its brightness. Gaussian sensor noise per channel.
//! - Thermal: rendered from the 3-D scene, not from the colour image: room ambient with a
//!   vertical gradient and slow spatial variation, people by body part (skin, hair, clothes,
//!   trousers) with cooler silhouette edges, chairs warmed where a sitter touched them and
//!   cooling exponentially once vacated, warm props; optional Gaussian blur (optics), then
//!   Gaussian noise (NETD), then quantisation: 8-bit `counts = 9 (T − 12 °C)`, or 16-bit
//!   centikelvin `counts = 100 (T + 273.15)`.

//!
//! ## Test helpers per frame ([`RenderedFrame`])
//! `gt_color` / `gt_thermal` (person masks), `labels_color` (which person owns a pixel),
//! `shadow_color` (background pixels darkened by a person's cast shadow; what a colour-only
//! background subtraction wrongly keeps), `warm_chair_color` / `warm_chair_thermal` (vacated
//! chairs still more than [`render::WARM_CHAIR_MASK_C`] above ambient; what a thermal-only one
//! wrongly keeps), `highlight_color` (floor lit by the scene's [`LightPatch`], when it has one:
//! a highlight colour keeps and thermal does not see), `thermal_c` (°C before quantisation)
//! and [`PersonTruth`] per person.
//!
//! ## Limits (known, by choice)
//! - Furniture is axis-aligned (chairs face the cameras); people turn instantly; no
//!   inter-reflections, no soft shadows (a point light), no motion blur, no thermal reflections
//!   or shadows, no rolling shutter or frame-time offset between the two cameras.
//! - The thermal camera sees the same geometry as the colour one; there is no emissivity model
//!   beyond the part temperatures and the cooler silhouette edges.

pub mod geometry;
pub mod io;
pub mod person;
pub mod presets;
pub mod render;
pub mod room;
pub mod truth;

#[cfg(test)]
mod tests;

pub use io::{truth_json, write_sequence, write_sequence_with_progress, SceneError, WriteSummary};
pub use person::{Action, Heat, Look, Person, PersonState};
pub use presets::{preset, PRESETS};
pub use render::{train_default_models, train_models, RenderedFrame, Renderer, ThermalImage};
pub use room::{Chair, Light, Poster, Prop, PropKind, Room, Wall};
pub use truth::{true_disparity, PersonTruth, TruthFile, TruthFrame};

use crate::rig::StereoRig;
use thermovis::Result;

/// Thermal output bit depth.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ThermalBits {
    /// `counts = 9 (T − 12 °C)`, clamped to 0–255 (12–40 °C).
    Eight,
    /// Centikelvin, `counts = 100 (T + 273.15)`.
    Sixteen,
}

/// 8-bit thermal counts per °C.
pub const THERMAL8_GAIN: f64 = 9.0;
/// Temperature of 8-bit thermal count 0, °C.
pub const THERMAL8_OFFSET_C: f64 = 12.0;

impl ThermalBits {
    /// Counts for a temperature (clamped to the format's range).
    pub fn encode(self, t_c: f64) -> u16 {
        match self {
            ThermalBits::Eight => ((t_c - THERMAL8_OFFSET_C) * THERMAL8_GAIN)
                .round()
                .clamp(0.0, 255.0) as u16,
            ThermalBits::Sixteen => ((t_c + 273.15) * 100.0).round().clamp(0.0, 65535.0) as u16,
        }
    }

    /// Counts per °C.
    pub fn gain(self) -> f64 {
        match self {
            ThermalBits::Eight => THERMAL8_GAIN,
            ThermalBits::Sixteen => 100.0,
        }
    }
}

/// Colour sensor and illumination settings.
#[derive(Debug, Clone, PartialEq)]
pub struct ColorConfig {
    /// Standard deviation of the per-channel sensor noise, 8-bit levels.
    pub noise_sigma: f64,
    /// Illumination gain (per channel) at the first frame (and in the background frames) ...
    pub gain_start: [f32; 3],
    /// ... and at the last frame; smoothstep in between (slow global illumination change).
    pub gain_end: [f32; 3],
}

impl Default for ColorConfig {
    fn default() -> Self {
        ColorConfig {
            noise_sigma: 2.0,
            gain_start: [1.0; 3],
            gain_end: [1.0; 3],
        }
    }
}

/// Thermal sensor settings.
#[derive(Debug, Clone, PartialEq)]
pub struct ThermalConfig {
    /// Noise equivalent temperature difference (σ of the per-pixel noise), °C.
    pub noise_c: f64,
    /// σ of the optical blur in thermal pixels (0 = none).
    pub blur_sigma_px: f64,
    pub bits: ThermalBits,
}

impl Default for ThermalConfig {
    fn default() -> Self {
        ThermalConfig {
            noise_c: 0.08,
            blur_sigma_px: 0.5,
            bits: ThermalBits::Eight,
        }
    }
}

/// A complete synthetic scene: rig, room, furniture, people and sensor settings.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    pub name: String,
    pub seed: u64,
    pub rig: StereoRig,
    pub fps: f64,
    /// Frames of the sequence proper (people present as scripted).
    pub frames: usize,
    /// Empty-scene frames for training the background models.
    pub background_frames: usize,
    pub room: Room,
    pub chairs: Vec<Chair>,
    pub props: Vec<Prop>,
    pub people: Vec<Person>,
    pub light: Light,
    pub color: ColorConfig,
    pub thermal: ThermalConfig,
    /// Samples per pixel along each axis (2 → 2×2).
    pub supersample: u32,
    /// Mark partially covered pixels 128 ("don't care") in the ground-truth masks.
    pub mask_dont_care: bool,
    /// Extra light on part of the floor for a stretch of frames (none in the presets).
    pub light_patch: Option<LightPatch>,
}

/// Sunlight through a window falling on a rectangle of the floor for a stretch of frames (a
/// cloud passes): the floor's own colour, brighter. Kim's brightness bounds make it
/// foreground for a colour-only model, and §6.2's relaxed range I′ lets part of it through
/// the colour test of Algorithm 2, so it is the highlight that fusion must reject. It is
/// seen in colour only: the patch is not modelled as warming the floor, and it lights the
/// floor only (a person walking through it is not brightened, and neither people nor chairs
/// block it). Empty-scene (training) frames are never lit, and a light without an ambient
/// term (`ambient` 0) gives no patch.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct LightPatch {
    /// The floor rectangle, metres: its x range and its z range (in `truth.json`, `x_m` and
    /// `z_m`).
    #[serde(rename = "x_m")]
    pub x: [f64; 2],
    #[serde(rename = "z_m")]
    pub z: [f64; 2],
    /// Frames lit: from the first, up to but not including the second.
    pub frames: [usize; 2],
    /// Light added, as a multiple of the light's own colour times the floor's albedo (the
    /// ambient term's colour at full strength): on the stress scene's floor, 1.0 about
    /// doubles its brightness (measured in the scene tests).
    pub strength: f32,
}

impl LightPatch {
    /// A patch over `x` × `z` (floor metres: x across the room, z away from the cameras),
    /// lit over `frames`. Errors, naming the value, unless both ranges are finite and
    /// increasing, the frames are a non-empty range and the strength is finite and positive.
    pub fn new(x: [f64; 2], z: [f64; 2], frames: [usize; 2], strength: f32) -> Result<Self> {
        for (what, r) in [("x", x), ("z", z)] {
            if !(r[0].is_finite() && r[1].is_finite() && r[0] < r[1]) {
                return Err(thermovis::Error::invalid(
                    format!("light patch {what} range"),
                    format!("{} to {}; must be finite metres, increasing", r[0], r[1]),
                ));
            }
        }
        if frames[0] >= frames[1] {
            return Err(thermovis::Error::invalid(
                "light patch frames",
                format!("{} to {}; must be a non-empty range", frames[0], frames[1]),
            ));
        }
        if !(strength.is_finite() && strength > 0.0) {
            return Err(thermovis::Error::invalid(
                "light patch strength",
                format!("{strength}; must be finite and positive"),
            ));
        }
        Ok(LightPatch {
            x,
            z,
            frames,
            strength,
        })
    }
}

impl person::Seats for Scene {
    fn seat(&self, chair: usize) -> Option<([f64; 2], [f64; 2])> {
        self.chairs.get(chair).map(|c| (c.seat, Chair::FACING))
    }
}

impl Scene {
    /// Scene time of frame `i`, seconds.
    pub fn time_of(&self, i: usize) -> f64 {
        i as f64 / self.fps
    }

    /// Stem of frame `i` (six digits, zero-padded).
    pub fn stem(i: usize) -> String {
        format!("{i:06}")
    }

    /// Everyone present at time `t`, posed.
    pub fn states_at(&self, t: f64) -> Vec<PersonState> {
        self.people
            .iter()
            .filter_map(|p| p.state_at(t, self))
            .collect()
    }

    /// Warming of chair `chair` at time `t` above ambient, °C: the peak while occupied, then
    /// `peak · exp(−Δt/τ)` after it was vacated; 0 before anyone sat on it. Reading chosen:
    /// contact warms the seat quickly compared with the time it is hidden under the sitter,
    /// so warming-up is not modelled.
    pub fn chair_warmth(&self, chair: usize, t: f64) -> f64 {
        let Some(c) = self.chairs.get(chair) else {
            return 0.0;
        };
        let mut warm: f64 = 0.0;
        for p in &self.people {
            for (from, to) in p.chair_intervals(chair, self) {
                if t < from {
                    continue;
                }
                let w = match to {
                    Some(end) if t >= end => {
                        c.warm_peak_c * (-(t - end) / c.cool_tau_s.max(1e-6)).exp()
                    }
                    _ => c.warm_peak_c,
                };
                warm = warm.max(w);
            }
        }
        warm
    }

    /// Global illumination gain of frame `i` (`None`: background frames).
    pub fn gain_of(&self, i: Option<usize>) -> [f32; 3] {
        let Some(i) = i else {
            return self.color.gain_start;
        };
        let f = if self.frames > 1 {
            i as f64 / (self.frames - 1) as f64
        } else {
            0.0
        };
        let s = (f * f * (3.0 - 2.0 * f)) as f32;
        let (a, b) = (self.color.gain_start, self.color.gain_end);
        [0, 1, 2].map(|c| a[c] + (b[c] - a[c]) * s)
    }

    /// A renderer (precomputes the per-sample rays of both cameras).
    pub fn renderer(&self) -> Renderer<'_> {
        Renderer::new(self)
    }
}
