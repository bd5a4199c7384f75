//! Colour background model, paper §6.2 eq. 9: the codebook model of Kim, Chalidabhongse,
//! Harwood & Davis, "Real-time foreground–background segmentation using codebook model"
//! (Real-Time Imaging 11, 2005), implemented completely: training with the maximum
//! negative run-length (MNRL) filter, detection, and the layered update with a cache
//! codebook.
//!
//! ## Choices where the papers differ or are vague
//! - Colour distortion: the seed paper prints sqrt(‖x‖² − ⟨v,x⟩/‖v‖²), missing the square
//!   on the inner product; we use Kim's formula colordist = sqrt(‖x‖² − ⟨x,v⟩²/‖v‖²), the
//!   distance of x from the line through the origin and v (zero for a pure brightness
//!   change). For v = 0 it is ‖x‖.
//! - Brightness: Kim's I = ‖x‖ (the seed paper names luminance 0.3R+0.59G+0.11B, but the
//!   bounds of Kim only make sense for the norm that the colour distortion decomposes).
//!   A codeword with brightness range [Ǐ, Î] accepts I_lo ≤ I ≤ I_hi with I_lo = αÎ and
//!   I_hi = min(βÎ, Ǐ/α).
//! - Thresholds: ε₁ ([`CodebookConfig::eps_train`]) in training, ε₂ of Kim = ε₃ of the seed
//!   paper ([`CodebookConfig::eps_detect`]) in detection.
//! - Layered update (Kim §"layered modeling"), while learning: a pixel matching no
//!   background codeword is foreground and its colour goes to the cache H (matched and
//!   updated, or a new codeword); cache codewords not seen for T_H frames are deleted;
//!   those older than T_add frames (first seen more than T_add frames ago, and kept alive)
//!   move into the background; background codewords not matched for T_delete frames are
//!   deleted (checked in a sweep every [`DELETE_SWEEP_PERIOD`] frames, so deletion happens
//!   up to that many frames late; sweeps that could delete nothing, before the first frame
//!   on which any codeword can be stale, are skipped). Capacity is bounded per pixel; a
//!   full cache replaces its least recently seen codeword, a full background its least
//!   recently matched one.
//! - Algorithm 2's relaxed brightness range: the seed paper's experiments used OpenCV's
//!   codebook with "I' = 10 and I' = 20"; OpenCV's bounds are additive margins below and
//!   above a learnt range, so we expand [I_lo, I_hi] to
//!   [I_lo − relaxed_below, I_hi + relaxed_above] ([`CodebookModel::classify_relaxed`]).
//! - Shadow-like (beyond the papers, for Algorithm 2's edge and outside-view rules): a colour
//!   on a background codeword's line (Kim's colour distortion) below the relaxed range, but
//!   at least [`CodebookConfig::shadow_min_ratio`] of the codeword's brightness. Kim's
//!   distortion is absolute, so every dark colour passes it; the floor keeps dark clothing
//!   from reading as shadow.
//! - Grey frames are replicated to RGB (then colour distortion is ~0 and only the
//!   brightness test discriminates).
//!
//! ## Layout
//! Codewords live in fixed slots per pixel, slot-major (`slot * pixels + pixel`), split in
//! a hot part (colour) and a cold part (Ǐ, Î, frequency, λ, first and last access), one
//! plane per field. Detection reads slot 0 of consecutive pixels contiguously. What it
//! derives (‖v‖² and the squared brightness bounds) is recomputed from v, Ǐ and Î where it
//! is read rather than stored: the same operations give the same bits, and the learning pass
//! over every pixel, which waits on memory in `segment`, moves a quarter fewer bytes (its
//! share of `segment`'s samples under `perf` went from 22 % to 14 %). Frozen detection uses a
//! fixed-point copy of slot 0 (10 bytes a pixel, rebuilt after any learning) in a
//! vectorised pass, then the exact test on the other slots of the few pixels that failed.
//! Detection while learning is also compiled for AVX2 and chosen at run time where the CPU has
//! it (the same operations, eight lanes wide: results are bit for bit the baseline build's,
//! and the golden digests of `crates/sim/tests/fusion.rs` pin them).

mod fused;

use image::{GrayImage, RgbImage};

use super::{check_size, ByteReader, ByteWriter, Learning};
use crate::mask::Mask;
use crate::{Error, Result};

/// Default α (Kim: 0.4–0.7). Low enough to accept shadows darkening to about half, and
/// to leave room (Ǐ/α) above a range that has absorbed shadows while learning.
pub const ALPHA: f32 = 0.45;
/// Default β (Kim: 1.1–1.5).
pub const BETA: f32 = 1.3;
/// Default ε₁, colour-distortion threshold in training (8-bit units).
pub const EPS_TRAIN: f32 = 10.0;
/// Default ε₂ (Kim) = ε₃ (seed paper), colour-distortion threshold in detection.
pub const EPS_DETECT: f32 = 12.0;
/// Default Algorithm 2 margin below the brightness range (seed paper §7: I' = 10).
pub const RELAXED_BELOW: f32 = 10.0;
/// Default Algorithm 2 margin above the brightness range (seed paper §7: I' = 20).
pub const RELAXED_ABOVE: f32 = 20.0;
/// Kim's MNRL filter keeps codewords with λ ≤ N · this fraction (Kim: N/2).
pub const MNRL_FRACTION: f32 = 0.5;
/// Default floor of a shadow's brightness, as a fraction of the background codeword's.
pub const SHADOW_MIN_RATIO: f32 = 0.2;
/// Default background codewords per pixel.
pub const MAX_CODEWORDS: u8 = 6;
/// Default cache codewords per pixel.
pub const MAX_CACHE: u8 = 3;
/// Default T_H: cache codewords not seen for this many frames are deleted.
pub const CACHE_TIMEOUT: u32 = 20;
/// Default T_add: cache codewords kept this many frames join the background (~5 s at 30 Hz).
pub const CACHE_ADD: u32 = 150;
/// Default T_delete: background codewords not matched for this many frames are deleted.
pub const BACKGROUND_DELETE: u32 = 1000;
/// Frames between sweeps that delete stale background codewords.
pub const DELETE_SWEEP_PERIOD: u32 = 8;
/// Codewords per pixel kept during training before the MNRL filter.
const TRAIN_MAX_CODEWORDS: usize = 48;

const MAGIC: &[u8; 4] = b"TVCB";
/// 2: `shadow_min_ratio` in the stored config.
const VERSION: u32 = 2;

/// One colour frame: RGB, or grey (replicated to RGB).
#[derive(Debug, Clone, Copy)]
pub enum ColorFrame<'a> {
    Rgb(&'a RgbImage),
    Gray(&'a GrayImage),
}

impl<'a> ColorFrame<'a> {
    pub fn dimensions(&self) -> (u32, u32) {
        match self {
            ColorFrame::Rgb(i) => i.dimensions(),
            ColorFrame::Gray(i) => i.dimensions(),
        }
    }
    fn pixel(&self, i: usize) -> [f32; 3] {
        match self {
            ColorFrame::Rgb(img) => {
                let r = &img.as_raw()[3 * i..3 * i + 3];
                [r[0] as f32, r[1] as f32, r[2] as f32]
            }
            ColorFrame::Gray(img) => [img.as_raw()[i] as f32; 3],
        }
    }
}

impl<'a> From<&'a RgbImage> for ColorFrame<'a> {
    fn from(i: &'a RgbImage) -> Self {
        ColorFrame::Rgb(i)
    }
}

impl<'a> From<&'a GrayImage> for ColorFrame<'a> {
    fn from(i: &'a GrayImage) -> Self {
        ColorFrame::Gray(i)
    }
}

/// Parameters of the codebook model; `Default` holds Kim's / the seed paper's values.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CodebookConfig {
    /// α: lower brightness bound I_lo = αÎ, upper Ǐ/α (0 < α < 1).
    pub alpha: f32,
    /// β: upper brightness bound βÎ (β ≥ 1).
    pub beta: f32,
    /// ε₁: colour distortion accepted when training.
    pub eps_train: f32,
    /// ε₂ (Kim) / ε₃ (seed paper): colour distortion accepted when detecting.
    pub eps_detect: f32,
    /// Algorithm 2: brightness margin below I_lo (seed paper Ǐ').
    pub relaxed_below: f32,
    /// Algorithm 2: brightness margin above I_hi (seed paper Î').
    pub relaxed_above: f32,
    /// Beyond the paper: a shadow keeps at least this fraction of the background's brightness
    /// (‖x‖ ≥ r‖v‖). Darker pixels are not shadow-like: with Kim's absolute colour distortion
    /// every dark colour is near every hue, so without a floor dark clothing reads as shadow.
    pub shadow_min_ratio: f32,
    /// MNRL filter: keep codewords with λ ≤ N · `mnrl_fraction` (Kim: 1/2).
    pub mnrl_fraction: f32,
    /// Background codewords per pixel (1–32).
    pub max_codewords: u8,
    /// Cache codewords per pixel (1–32).
    pub max_cache: u8,
    /// T_H, frames.
    pub cache_timeout: u32,
    /// T_add, frames.
    pub cache_add: u32,
    /// T_delete, frames.
    pub background_delete: u32,
}

impl Default for CodebookConfig {
    fn default() -> Self {
        CodebookConfig {
            alpha: ALPHA,
            beta: BETA,
            eps_train: EPS_TRAIN,
            eps_detect: EPS_DETECT,
            relaxed_below: RELAXED_BELOW,
            relaxed_above: RELAXED_ABOVE,
            shadow_min_ratio: SHADOW_MIN_RATIO,
            mnrl_fraction: MNRL_FRACTION,
            max_codewords: MAX_CODEWORDS,
            max_cache: MAX_CACHE,
            cache_timeout: CACHE_TIMEOUT,
            cache_add: CACHE_ADD,
            background_delete: BACKGROUND_DELETE,
        }
    }
}

impl CodebookConfig {
    pub fn validate(&self) -> Result<()> {
        let bad = |what: &str, v: f32, why: &str| {
            Err(Error::invalid(
                format!("codebook.{what}"),
                format!("{v}; {why}"),
            ))
        };
        if !(self.alpha.is_finite() && self.alpha > 0.0 && self.alpha < 1.0) {
            return bad("alpha", self.alpha, "must be in (0, 1)");
        }
        if !(self.beta.is_finite() && self.beta >= 1.0) {
            return bad("beta", self.beta, "must be >= 1");
        }
        for (what, v) in [
            ("eps_train", self.eps_train),
            ("eps_detect", self.eps_detect),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(what, v, "must be finite and > 0");
            }
        }
        for (what, v) in [
            ("relaxed_below", self.relaxed_below),
            ("relaxed_above", self.relaxed_above),
            ("shadow_min_ratio", self.shadow_min_ratio),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(what, v, "must be finite and >= 0");
            }
        }
        if !(self.mnrl_fraction.is_finite()
            && self.mnrl_fraction > 0.0
            && self.mnrl_fraction <= 1.0)
        {
            return bad("mnrl_fraction", self.mnrl_fraction, "must be in (0, 1]");
        }
        for (what, v) in [
            ("max_codewords", self.max_codewords),
            ("max_cache", self.max_cache),
        ] {
            if !(1..=32).contains(&v) {
                return Err(Error::invalid(
                    format!("codebook.{what}"),
                    format!("{v}; must be in 1..=32"),
                ));
            }
        }
        Ok(())
    }

    /// Squared brightness bounds (I_lo², I_hi²) of a range [Ǐ, Î].
    fn bounds2(&self, i_min: f32, i_max: f32) -> (f32, f32) {
        let lo = self.alpha * i_max;
        let hi = (self.beta * i_max).min(i_min / self.alpha);
        (lo * lo, hi * hi)
    }
}

/// The detection-side data of a codeword: its colour and what detection derives from it and
/// from its brightness range. Only the colour is stored in the planes ([`HotPlanes`]); the
/// rest is recomputed where it is read ([`Hot::of`]), which is bit for bit what was stored
/// and moves a quarter fewer bytes through the learning pass.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Hot {
    v: [f32; 3],
    /// ‖v‖².
    vv: f32,
    /// I_lo², I_hi².
    lo2: f32,
    hi2: f32,
}

impl Hot {
    /// The codeword of colour `v` and brightness range [`i_min`, `i_max`]: ‖v‖² and
    /// [`CodebookConfig::bounds2`] of the range.
    #[inline(always)]
    fn of(v: [f32; 3], i_min: f32, i_max: f32, cfg: &CodebookConfig) -> Hot {
        let (lo2, hi2) = cfg.bounds2(i_min, i_max);
        Hot {
            v,
            vv: v[0] * v[0] + v[1] * v[1] + v[2] * v[2],
            lo2,
            hi2,
        }
    }

    /// Algorithm 2's relaxed upper brightness bound, I_hi + `above`.
    #[inline]
    fn relaxed_hi(&self, above: f32) -> f32 {
        self.hi2.sqrt() + above
    }

    /// Algorithm 2's relaxed lower brightness bound, (I_lo − `below`)⁺.
    #[inline]
    fn relaxed_lo(&self, below: f32) -> f32 {
        (self.lo2.sqrt() - below).max(0.0)
    }
}

/// The colours of all background codewords, one plane per slot and channel (`v₀, v₁, v₂`),
/// so that detection of slot 0 over consecutive pixels is a branch-free vectorisable pass
/// over contiguous arrays.
#[derive(Debug, Clone, PartialEq)]
struct HotPlanes {
    n: usize,
    data: Vec<f32>,
}

const HOT_FIELDS: usize = 3;

impl HotPlanes {
    fn new(n: usize, slots: usize) -> Self {
        HotPlanes {
            n,
            data: vec![0.0; n * slots * HOT_FIELDS],
        }
    }
    #[inline(always)]
    fn v(&self, s: usize, i: usize) -> [f32; 3] {
        let b = s * HOT_FIELDS * self.n + i;
        let (d, n) = (&self.data, self.n);
        [d[b], d[b + n], d[b + 2 * n]]
    }
    #[inline(always)]
    fn set(&mut self, s: usize, i: usize, v: [f32; 3]) {
        let b = s * HOT_FIELDS * self.n + i;
        let n = self.n;
        let d = &mut self.data;
        d[b] = v[0];
        d[b + n] = v[1];
        d[b + 2 * n] = v[2];
    }
    /// The three colour planes of slot `s`, writable.
    fn slot_mut(&mut self, s: usize) -> [&mut [f32]; HOT_FIELDS] {
        let n = self.n;
        let b = s * HOT_FIELDS * n;
        let mut planes = self.data[b..b + HOT_FIELDS * n].chunks_exact_mut(n.max(1));
        std::array::from_fn(|_| planes.next().unwrap_or_default())
    }
    /// The three colour planes of slot `s`.
    fn slot(&self, s: usize) -> [&[f32]; HOT_FIELDS] {
        let n = self.n;
        let b = s * HOT_FIELDS * n;
        std::array::from_fn(|f| &self.data[b + f * n..b + (f + 1) * n])
    }
}

/// The bookkeeping of a codeword (Kim's aux tuple).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Cold {
    i_min: f32,
    i_max: f32,
    /// Frequency f.
    f: u32,
    /// Maximum negative run-length λ.
    lambda: u32,
    /// First access p, last access q (frame numbers, training starts at 1).
    p: u32,
    q: u32,
}

/// The cold parts of all background codewords, one plane per field, indexed like the hot
/// planes (`slot * pixels + pixel`), so that the learning update of slot 0 over consecutive
/// pixels is a pass over contiguous arrays too.
#[derive(Debug, Clone, PartialEq)]
struct ColdPlanes {
    i_min: Vec<f32>,
    i_max: Vec<f32>,
    f: Vec<u32>,
    lambda: Vec<u32>,
    p: Vec<u32>,
    q: Vec<u32>,
}

impl ColdPlanes {
    fn new(len: usize) -> Self {
        ColdPlanes {
            i_min: vec![0.0; len],
            i_max: vec![0.0; len],
            f: vec![0; len],
            lambda: vec![0; len],
            p: vec![0; len],
            q: vec![0; len],
        }
    }
    #[inline(always)]
    fn get(&self, j: usize) -> Cold {
        Cold {
            i_min: self.i_min[j],
            i_max: self.i_max[j],
            f: self.f[j],
            lambda: self.lambda[j],
            p: self.p[j],
            q: self.q[j],
        }
    }
    #[inline(always)]
    fn set(&mut self, j: usize, c: Cold) {
        self.i_min[j] = c.i_min;
        self.i_max[j] = c.i_max;
        self.f[j] = c.f;
        self.lambda[j] = c.lambda;
        self.p[j] = c.p;
        self.q[j] = c.q;
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Codeword {
    hot: Hot,
    cold: Cold,
}

// SAFETY: every field is an `f32` or a `u32`, for which all-zero bytes are a valid value (0.0
// and 0), and there is no padding. With it the cache is allocated zeroed: its pages are not
// touched until a pixel caches a codeword (most never do), where `vec![blank; n]` wrote all
// of them (11 MB at 320×240).
unsafe impl bytemuck::Zeroable for Codeword {}

impl Codeword {
    fn new(x: [f32; 3], t: u32, cfg: &CodebookConfig) -> Self {
        let i = norm(x);
        let mut c = Codeword {
            hot: Hot {
                v: x,
                ..Hot::default()
            },
            cold: Cold {
                i_min: i,
                i_max: i,
                f: 1,
                lambda: t.saturating_sub(1),
                p: t,
                q: t,
            },
        };
        c.refresh(cfg);
        c
    }

    fn refresh(&mut self, cfg: &CodebookConfig) {
        self.hot = Hot::of(self.hot.v, self.cold.i_min, self.cold.i_max, cfg);
    }

    /// Kim's update of a matched codeword at time t.
    fn update(&mut self, x: [f32; 3], t: u32, cfg: &CodebookConfig) {
        // Running mean (f v + x) / (f + 1), with one division.
        self.update_mean_and_range(x, 1.0 / (self.cold.f as f32 + 1.0), cfg);
        let c = &mut self.cold;
        c.f = c.f.saturating_add(1);
        c.lambda = c.lambda.max(t.saturating_sub(c.q));
        c.q = t;
    }

    /// The float part of [`Self::update`]: the running mean with weight `k` = 1 / (f + 1),
    /// the brightness range, and the derived detection bounds.
    #[inline(always)]
    fn update_mean_and_range(&mut self, x: [f32; 3], k: f32, cfg: &CodebookConfig) {
        for (vk, xk) in self.hot.v.iter_mut().zip(x) {
            *vk += (xk - *vk) * k;
        }
        let i = norm(x);
        let c = &mut self.cold;
        c.i_min = c.i_min.min(i);
        c.i_max = c.i_max.max(i);
        self.refresh(cfg);
    }
}

/// De-interleaves pixels `start..start + len` of a frame into f32 lanes.
#[inline(always)]
fn fill_lanes(
    frame: ColorFrame<'_>,
    start: usize,
    len: usize,
    r: &mut [f32],
    g: &mut [f32],
    b: &mut [f32],
) {
    // Cut to `len` first so that the loops carry no bounds checks and vectorise.
    let (r, g, b) = (&mut r[..len], &mut g[..len], &mut b[..len]);
    match frame {
        ColorFrame::Rgb(img) => {
            let px = &img.as_raw()[3 * start..3 * (start + len)];
            for (((c, r), g), b) in px.chunks_exact(3).zip(r).zip(g).zip(b) {
                (*r, *g, *b) = (c[0] as f32, c[1] as f32, c[2] as f32);
            }
        }
        ColorFrame::Gray(img) => {
            let px = &img.as_raw()[start..start + len];
            for (((&c, r), g), b) in px.iter().zip(r).zip(g).zip(b) {
                let v = c as f32;
                (*r, *g, *b) = (v, v, v);
            }
        }
    }
}

/// `c.round().clamp(0.0, 255.0) as u8`, bit for bit (NaN gives 0), without `f32::round`:
/// the baseline x86-64 target has no rounding instruction, and the library call it makes
/// instead was most of [`CodebookModel::background_image`]'s time. Clamped first (which
/// commutes with rounding at these bounds), `c − trunc(c)` is exact, and rounding half away
/// from zero is the truncation plus one where that fraction is at least a half.
#[inline(always)]
fn round_to_u8(c: f32) -> u8 {
    // `max` takes 0 for NaN (where `clamp` would keep the NaN), so `c` is a number in
    // [0, 255] from here.
    #[allow(clippy::manual_clamp)]
    let c = c.max(0.0).min(255.0);
    // SAFETY: `c` is finite and in [0, 255], which i32 holds. (The checked `as` casts do not
    // vectorise; this one does.)
    let t = unsafe { c.to_int_unchecked::<i32>() };
    (t + (c - t as f32 >= 0.5) as i32) as u8
}

fn norm(x: [f32; 3]) -> f32 {
    (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt()
}

/// colordist(x, v) ≤ ε without division or root: ‖x‖² − ⟨x,v⟩²/‖v‖² ≤ ε².
#[inline(always)]
fn color_ok(xx: f32, dot: f32, vv: f32, eps2: f32) -> bool {
    // If ‖x‖ ≤ ε the distortion (≤ ‖x‖) is within ε whatever v is; otherwise v = 0 gives
    // colordist = ‖x‖ > ε, which the strict inequality rejects (0 < 0 is false).
    xx <= eps2 || (xx - eps2) * vv < dot * dot
}

#[inline(always)]
fn matches(h: &Hot, x: [f32; 3], xx: f32, eps2: f32) -> bool {
    let dot = h.v[0] * x[0] + h.v[1] * x[1] + h.v[2] * x[2];
    xx >= h.lo2 && xx <= h.hi2 && color_ok(xx, dot, h.vv, eps2)
}

/// The first frame on which a background codeword last matched on frame `q` is stale (more
/// than `limit` frames unmatched), saturating at `u32::MAX` (never later than the true
/// frame, so a bound made of it never skips a sweep that would delete).
fn stale_from(q: u32, limit: u32) -> u32 {
    q.saturating_add(limit).saturating_add(1)
}

/// The first frame at which a cache codeword first seen at `p` and last at `q` is stale
/// (`t − q > T_H`) or, if not, promoted (`t − p > T_add`).
fn cache_due(cfg: &CodebookConfig, p: u32, q: u32) -> u32 {
    let stale = q.saturating_add(cfg.cache_timeout).saturating_add(1);
    let promote = p.saturating_add(cfg.cache_add).saturating_add(1);
    stale.min(promote)
}

/// A hit flag as a vector lane mask: all bits set (a NaN) where true, zero where false, for
/// the float update's bitwise select.
#[inline(always)]
fn lane_mask(hit: bool) -> f32 {
    f32::from_bits((hit as u32).wrapping_neg())
}

/// The integer part of Kim's update (frequency, λ, last access) at the hit lanes, with the
/// frequency before it as floats and the hit mask as lane masks (all bits set where hit) for
/// [`update_slot0_floats`]. Separate simple loops over distinct slices, which the compiler
/// vectorises.
#[inline(always)]
fn update_slot0_counts(
    [f, lam, q]: [&mut [u32]; 3],
    hit: &[bool],
    t: u32,
    f_old: &mut [f32],
    sel: &mut [f32],
) {
    let len = hit.len();
    let (f, lam, q, f_old, sel) = (
        &mut f[..len],
        &mut lam[..len],
        &mut q[..len],
        &mut f_old[..len],
        &mut sel[..len],
    );
    for k in 0..len {
        f_old[k] = f[k] as f32;
        sel[k] = lane_mask(hit[k]);
    }
    // Selects by mask arithmetic, every lane stored: written as `if h { new } else { old }`
    // the compiler emits masked stores, which are microcoded and slow on AMD's cores.
    for k in 0..len {
        let m = (hit[k] as u32).wrapping_neg();
        let (l, qk, fk) = (lam[k], q[k], f[k]);
        lam[k] = (l.max(t.saturating_sub(qk)) & m) | (l & !m);
        q[k] = (t & m) | (qk & !m);
        f[k] = (fk.saturating_add(1) & m) | (fk & !m);
    }
}

/// The float part of Kim's update over a block of lanes (see
/// [`CodebookModel::update_slot0_lanes`]): on x86-64 eight lanes at a time in AVX where the
/// CPU has it, then four at a time in SSE2 (the compiler's cost model will not vectorise the
/// division and root on the baseline target), the rest through
/// [`Codeword::update_mean_and_range`] itself. The vector paths are the same IEEE operations
/// in the same order (`minps`/`maxps` are the `min`/`max` of non-NaN values), so the result is
/// bit for bit the scalar update's.
#[inline(always)]
fn update_slot0_floats(planes: [&mut [f32]; 5], lanes: [&[f32]; 5], cfg: &CodebookConfig) {
    let len = lanes[4].len();
    let [v0, v1, v2, imin, imax] = planes;
    #[cfg(target_arch = "x86_64")]
    let done = {
        let wide = if std::arch::is_x86_feature_detected!("avx") {
            let planes = [&mut *v0, &mut *v1, &mut *v2, &mut *imin, &mut *imax];
            // SAFETY: the CPU has AVX (checked just above).
            unsafe { update_slot0_avx(planes, lanes, 0) }
        } else {
            0
        };
        let planes = [&mut *v0, &mut *v1, &mut *v2, &mut *imin, &mut *imax];
        update_slot0_sse2(planes, lanes, wide)
    };
    #[cfg(not(target_arch = "x86_64"))]
    let done = 0;
    let [r, g, b, f_old, sel] = lanes;
    for k in (done..len).filter(|&k| sel[k].to_bits() != 0) {
        let mut c = Codeword {
            hot: Hot {
                v: [v0[k], v1[k], v2[k]],
                ..Hot::default()
            },
            cold: Cold {
                i_min: imin[k],
                i_max: imax[k],
                ..Cold::default()
            },
        };
        c.update_mean_and_range([r[k], g[k], b[k]], 1.0 / (f_old[k] + 1.0), cfg);
        [v0[k], v1[k], v2[k]] = c.hot.v;
        (imin[k], imax[k]) = (c.cold.i_min, c.cold.i_max);
    }
}

/// Eq. 9 against slot 0 of `hot` and `cold` ([`matches`] of [`Hot::of`], lane by lane) for
/// the pixels `start..` whose
/// colours are `x`, into `hit`; with `n_bg`, only where the pixel has a background codeword
/// at all. A straight-line loop over contiguous arrays, which the compiler vectorises.
#[inline(always)]
fn slot0_hits(
    (hot, cold): (&HotPlanes, &ColdPlanes),
    n_bg: Option<&[u8]>,
    start: usize,
    [r, g, b]: [&[f32]; 3],
    (eps2, cfg): (f32, &CodebookConfig),
    hit: &mut [bool],
) {
    let len = hit.len();
    let rng = start..start + len;
    let [v0, v1, v2] = hot.slot(0);
    let (a0, a1, a2) = (&v0[rng.clone()], &v1[rng.clone()], &v2[rng.clone()]);
    let (amin, amax) = (&cold.i_min[rng.clone()], &cold.i_max[rng]);
    let (r, g, b) = (&r[..len], &g[..len], &b[..len]);
    let some = n_bg.map(|nb| &nb[..len]);
    for k in 0..len {
        let h = Hot::of([a0[k], a1[k], a2[k]], amin[k], amax[k], cfg);
        let xx = r[k] * r[k] + g[k] * g[k] + b[k] * b[k];
        let dot = a0[k] * r[k] + a1[k] * g[k] + a2[k] * b[k];
        let has = some.is_none_or(|nb| nb[k] > 0);
        hit[k] =
            has & (xx >= h.lo2) & (xx <= h.hi2) & ((xx <= eps2) | ((xx - eps2) * h.vv < dot * dot));
    }
}

/// Kim's update ([`Codeword::update`], the same arithmetic) of slot 0 of `planes` at the
/// pixels `start..` whose `hit` is set, over a block: the counts, then the floats lane-wise
/// (every lane computes the update, and a select keeps it only where hit). Shared by
/// detection while learning and by training, whose first codewords are a slot of planes too.
#[inline(always)]
fn update_slot0_block(
    (hot, cold): (&mut HotPlanes, &mut ColdPlanes),
    start: usize,
    hit: &[bool],
    x: [&[f32]; 3],
    t: u32,
    cfg: &CodebookConfig,
) {
    let len = hit.len();
    let rng = start..start + len;
    let [v0, v1, v2] = hot.slot_mut(0);
    let (v0, v1, v2) = (
        &mut v0[rng.clone()],
        &mut v1[rng.clone()],
        &mut v2[rng.clone()],
    );
    let c = cold;
    let (imin, imax) = (&mut c.i_min[rng.clone()], &mut c.i_max[rng.clone()]);
    let (f, lam, q) = (
        &mut c.f[rng.clone()],
        &mut c.lambda[rng.clone()],
        &mut c.q[rng],
    );
    let [r, g, b] = x;
    let (r, g, b) = (&r[..len], &g[..len], &b[..len]);
    // Integer bookkeeping first, keeping the frequency before the update for the float pass.
    let mut f_old = [0f32; LANE_BLOCK];
    let mut sel = [0f32; LANE_BLOCK];
    update_slot0_counts([f, lam, q], hit, t, &mut f_old[..len], &mut sel[..len]);
    update_slot0_floats(
        [v0, v1, v2, imin, imax],
        [r, g, b, &f_old[..len], &sel[..len]],
        cfg,
    );
}

/// Slot 0's float update over lanes `from..`, a vector of `$w` lanes at a time, written once
/// for both vector widths (`$name` is the function, the rest name its intrinsics). Returns the
/// end of the lanes it did, a multiple of `$w` past `from`. `$select(h, new, old)` keeps the
/// old value where the hit mask `h` (all ones or all zeros per lane) is clear, and
/// `min`/`max` are the `min`/`max` of non-NaN values, so every lane is bit for bit the scalar
/// update's.
macro_rules! slot0_kernel {
    (
        $(#[$meta:meta])*
        [$($qual:tt)*] fn $name:ident($v:ty, $w:literal);
        $ld:ident, $st:ident, $set1:ident,
        $add:ident, $sub:ident, $mul:ident, $div:ident, $sqrt:ident,
        $min:ident, $max:ident, $select:expr
    ) => {
        $(#[$meta])*
        #[cfg(target_arch = "x86_64")]
        $($qual)* fn $name(
            [v0, v1, v2, imin, imax]: [&mut [f32]; 5],
            [r, g, b, f_old, sel]: [&[f32]; 5],
            from: usize,
        ) -> usize {
            use std::arch::x86_64::*;
            let len = sel.len();
            let end = from + len.saturating_sub(from) / $w * $w;
            // Every plane holds at least `len` lanes: the pointer reads and writes below stay
            // inside.
            let planes_ok = [&*v0, &*v1, &*v2, &*imin, &*imax]
                .iter()
                .chain([&r, &g, &b, &f_old])
                .all(|p| p.len() >= len);
            if !planes_ok {
                return from;
            }
            // SAFETY: the instructions are available (see the function's doc); every access is
            // at `k..k + $w` with `k + $w <= end <= len`, inside each slice (checked above);
            // unaligned loads and stores.
            unsafe {
                let one = $set1(1.0);
                let ld = |p: &[f32], k: usize| $ld(p.as_ptr().add(k));
                for k in (from..end).step_by($w) {
                    let h = ld(sel, k);
                    let (x0, x1, x2) = (ld(r, k), ld(g, k), ld(b, k));
                    let kf = $div(one, $add(ld(f_old, k), one));
                    let (o0, o1, o2) = (ld(v0, k), ld(v1, k), ld(v2, k));
                    let n0 = $add(o0, $mul($sub(x0, o0), kf));
                    let n1 = $add(o1, $mul($sub(x1, o1), kf));
                    let n2 = $add(o2, $mul($sub(x2, o2), kf));
                    let xx = $add($add($mul(x0, x0), $mul(x1, x1)), $mul(x2, x2));
                    let i = $sqrt(xx);
                    let (omin, omax) = (ld(imin, k), ld(imax, k));
                    // min(a, b) = a < b ? a : b; max(a, b) = a > b ? a : b.
                    let nmin = $min(omin, i);
                    let nmax = $max(omax, i);
                    let sel = |new: $v, old: $v| ($select)(h, new, old);
                    let st = |p: &mut [f32], v: $v| $st(p.as_mut_ptr().add(k), v);
                    st(v0, sel(n0, o0));
                    st(v1, sel(n1, o1));
                    st(v2, sel(n2, o2));
                    st(imin, sel(nmin, omin));
                    st(imax, sel(nmax, omax));
                }
            }
            end
        }
    };
}

slot0_kernel! {
    /// Four lanes at a time in SSE2, part of the x86-64 baseline.
    [] fn update_slot0_sse2(__m128, 4);
    _mm_loadu_ps, _mm_storeu_ps, _mm_set1_ps,
    _mm_add_ps, _mm_sub_ps, _mm_mul_ps, _mm_div_ps, _mm_sqrt_ps,
    _mm_min_ps, _mm_max_ps,
    |h, new, old| _mm_or_ps(_mm_and_ps(h, new), _mm_andnot_ps(h, old))
}

slot0_kernel! {
    /// Eight lanes at a time in AVX; the caller checks that the CPU has it. The select is
    /// bitwise, not `blendv`: LLVM folds a `blendv` whose old value is the plane's own load,
    /// stored back, into a masked store (`vmaskmovps`), which AMD's cores run microcoded;
    /// with the integer counts' masked stores gone too, the codebook stage of `thermovis
    /// bench` went from 1 103 to 1 556 frames/s at 320×240 (best of 8 interleaved runs).
    [#[target_feature(enable = "avx")] unsafe] fn update_slot0_avx(__m256, 8);
    _mm256_loadu_ps, _mm256_storeu_ps, _mm256_set1_ps,
    _mm256_add_ps, _mm256_sub_ps, _mm256_mul_ps, _mm256_div_ps, _mm256_sqrt_ps,
    _mm256_min_ps, _mm256_max_ps,
    |h, new, old| _mm256_or_ps(_mm256_and_ps(h, new), _mm256_andnot_ps(h, old))
}

/// Builds a codebook model from training frames one at a time (Kim's construction).
///
/// Each pixel's first codeword (made from the first frame) lives in planes like the model's
/// slot 0, and is matched and updated for 64 pixels at a time by the same lane-wise pass as
/// detection while learning; only the pixels it does not match search the rest of their
/// codewords, which are kept per pixel in the order made. A static background's pixels never
/// make a second codeword, so most pixels allocate nothing (a list per pixel cost an
/// allocation per pixel and 216 bytes of it). The codewords, their order and every update are
/// those of the one-list-per-pixel construction.
#[derive(Debug, Clone)]
pub struct CodebookTrainer {
    config: CodebookConfig,
    width: u32,
    height: u32,
    t: u32,
    /// Every pixel's first codeword, one slot of planes.
    first_hot: HotPlanes,
    first_cold: ColdPlanes,
    /// The rest of each pixel's codewords, in the order made.
    rest: Vec<Vec<Codeword>>,
}

impl CodebookTrainer {
    pub fn new(config: CodebookConfig, width: u32, height: u32) -> Result<Self> {
        config.validate()?;
        let n = width as usize * height as usize;
        Ok(CodebookTrainer {
            config,
            width,
            height,
            t: 0,
            first_hot: HotPlanes::new(n, 1),
            first_cold: ColdPlanes::new(n),
            rest: vec![Vec::new(); n],
        })
    }

    /// Adds one training frame.
    pub fn add(&mut self, frame: ColorFrame<'_>) -> Result<()> {
        check_size(
            &format!("codebook training frame {}", self.t),
            frame.dimensions(),
            (self.width, self.height),
        )?;
        self.t += 1;
        let t = self.t;
        if t == 1 {
            // Every book is empty: each pixel's first codeword.
            for i in 0..self.rest.len() {
                let c = Codeword::new(frame.pixel(i), t, &self.config);
                self.first_hot.set(0, i, c.hot.v);
                self.first_cold.set(i, c.cold);
            }
            return Ok(());
        }
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked just above).
            unsafe { self.add_avx2(frame, t) };
            return Ok(());
        }
        self.add_lanes(frame, t);
        Ok(())
    }

    /// [`Self::add_lanes`] compiled for AVX2 (the same operations; see
    /// `CodebookModel::detect_learning_avx2`).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn add_avx2(&mut self, frame: ColorFrame<'_>, t: u32) {
        self.add_lanes(frame, t)
    }

    /// Kim's construction step at frame `t` > 1: the first codeword is tested and updated a
    /// block of pixels at a time; a pixel it does not match takes the first of its other
    /// codewords that matches, else makes a new one (replacing the least recently matched of
    /// all its codewords once it has [`TRAIN_MAX_CODEWORDS`]).
    #[inline(always)]
    fn add_lanes(&mut self, frame: ColorFrame<'_>, t: u32) {
        let cfg = self.config;
        let eps2 = cfg.eps_train * cfg.eps_train;
        let n = self.rest.len();
        const B: usize = LANE_BLOCK;
        let (mut r, mut g, mut b) = ([0f32; B], [0f32; B], [0f32; B]);
        let mut hit = [false; B];
        let mut start = 0;
        while start < n {
            let len = B.min(n - start);
            fill_lanes(frame, start, len, &mut r, &mut g, &mut b);
            // Every pixel has a first codeword from frame 1 on.
            let lanes = [&r[..len], &g[..len], &b[..len]];
            slot0_hits(
                (&self.first_hot, &self.first_cold),
                None,
                start,
                lanes,
                (eps2, &cfg),
                &mut hit[..len],
            );
            let mut missed = hit[..len]
                .iter()
                .enumerate()
                .fold(0u64, |m, (k, &h)| m | (!h as u64) << k);
            update_slot0_block(
                (&mut self.first_hot, &mut self.first_cold),
                start,
                &hit[..len],
                [&r[..len], &g[..len], &b[..len]],
                t,
                &cfg,
            );
            while missed != 0 {
                let k = missed.trailing_zeros() as usize;
                missed &= missed - 1;
                self.add_unmatched(start + k, [r[k], g[k], b[k]], t, eps2);
            }
            start += len;
        }
    }

    /// A pixel its first codeword did not match (the rest of Kim's step).
    fn add_unmatched(&mut self, i: usize, x: [f32; 3], t: u32, eps2: f32) {
        let cfg = self.config;
        let xx = x[0] * x[0] + x[1] * x[1] + x[2] * x[2];
        let rest = &mut self.rest[i];
        if let Some(c) = rest.iter_mut().find(|c| matches(&c.hot, x, xx, eps2)) {
            c.update(x, t, &cfg);
        } else if 1 + rest.len() < TRAIN_MAX_CODEWORDS {
            rest.push(Codeword::new(x, t, &cfg));
        } else {
            // The first of the least recently matched, the first codeword included.
            let q0 = self.first_cold.q[i];
            match rest.iter_mut().min_by_key(|c| c.cold.q) {
                Some(c) if c.cold.q < q0 => *c = Codeword::new(x, t, &cfg),
                _ => {
                    let c = Codeword::new(x, t, &cfg);
                    self.first_hot.set(0, i, c.hot.v);
                    self.first_cold.set(i, c.cold);
                }
            }
        }
    }

    /// Frames added so far.
    pub fn frames(&self) -> u32 {
        self.t
    }

    /// Applies the MNRL filter and returns the model (learning on).
    pub fn finish(self) -> Result<CodebookModel> {
        let n_frames = self.t;
        if n_frames == 0 {
            return Err(Error::NotEnough {
                what: "codebook training frames",
                needed: 1,
                got: 0,
            });
        }
        let cfg = self.config;
        let t_m = (n_frames as f32 * cfg.mnrl_fraction).floor() as u32;
        let n = self.rest.len();
        let k = cfg.max_codewords as usize;
        let mut m = CodebookModel::empty(cfg, self.width, self.height);
        m.t = n_frames;
        let mut book = Vec::new();
        let wrap = |c: &mut Cold| {
            // Wrap around: the run before the first and after the last access.
            let wrap = (n_frames - c.q + c.p).saturating_sub(1);
            c.lambda = c.lambda.max(wrap);
        };
        for (i, rest) in self.rest.into_iter().enumerate() {
            let cold = self.first_cold.get(i);
            if rest.is_empty() {
                // One codeword (most pixels): the general path's filter, with nothing to sort.
                // (Its wrap-around run is 0 as training goes, the codeword having matched at
                // every frame; applied all the same, as the general path does.)
                let mut cold = cold;
                wrap(&mut cold);
                let keep = cold.lambda <= t_m && k > 0;
                if keep {
                    m.hot.set(0, i, self.first_hot.v(0, i));
                    m.cold.set(i, cold);
                }
                m.n_bg[i] = keep as u8;
                continue;
            }
            book.clear();
            book.push(Codeword {
                hot: Hot::of(self.first_hot.v(0, i), cold.i_min, cold.i_max, &cfg),
                cold,
            });
            book.extend(rest);
            for c in book.iter_mut() {
                wrap(&mut c.cold);
            }
            book.retain(|c| c.cold.lambda <= t_m);
            // Most frequent first: detection usually stops at slot 0.
            book.sort_by_key(|c| std::cmp::Reverse(c.cold.f));
            book.truncate(k);
            for (s, c) in book.iter().enumerate() {
                m.hot.set(s, i, c.hot.v);
                m.cold.set(s * n + i, c.cold);
            }
            m.n_bg[i] = book.len() as u8;
        }
        Ok(m)
    }
}

/// The codebook background model with its cache layer.
#[derive(Debug, Clone)]
pub struct CodebookModel {
    config: CodebookConfig,
    width: u32,
    height: u32,
    learning: Learning,
    /// Current frame number (training frames are 1..=N).
    t: u32,
    n_bg: Vec<u8>,
    hot: HotPlanes,
    cold: ColdPlanes,
    n_cache: Vec<u8>,
    /// Per pixel, a frame number before which none of its cache codewords can be stale or
    /// promoted (a lower bound: matching only delays both), so `maintain_cache` need not
    /// read the cache before then.
    cache_due: Vec<u32>,
    cache: Vec<Codeword>,
    /// A frame number before which no background codeword can be stale (a lower bound on
    /// every codeword's q + T_delete + 1: matching raises q, and a promotion lowers the
    /// bound to its codeword's), so the deletion sweep is skipped before then: a sweep that
    /// could delete nothing changes nothing. 0: not known yet (the next sweep finds it).
    sweep_due: u32,
    /// Compact copy of slot 0 for frozen detection; rebuilt after learning.
    fast: FastSlot0,
}

/// Models are equal when their codewords and settings are (the detection copy is not
/// compared).
impl PartialEq for CodebookModel {
    fn eq(&self, o: &Self) -> bool {
        self.config == o.config
            && (self.width, self.height, self.learning, self.t)
                == (o.width, o.height, o.learning, o.t)
            && self.n_bg == o.n_bg
            && self.hot == o.hot
            && self.cold == o.cold
            && self.n_cache == o.n_cache
            && self.cache == o.cache
    }
}

/// Fixed-point copy of every pixel's slot-0 codeword: colour × 64 and the brightness
/// bounds (not squared) × 128 in u16 — 10 bytes a pixel instead of 20, so a 320×240
/// model fits in L2 and frozen detection is not memory-bound. Rounding: colour to 1/128
/// grey level; I_lo rounded down and I_hi up by < 1/128, so the copy never rejects a
/// pixel the exact test accepts (it may accept one within 1/128 of a bound).
/// Pixels without codewords get an empty range.
#[derive(Debug, Clone, Default)]
struct FastSlot0 {
    stale: bool,
    v: [Vec<u16>; 3],
    lo: Vec<u16>,
    hi: Vec<u16>,
}

/// Pixels per block of the lane-wise passes of learning.
const LANE_BLOCK: usize = 64;
// A block's busy lanes are the bits of a u64.
const _: () = assert!(LANE_BLOCK <= 64);

const FAST_V: f32 = 64.0;
const FAST_I: f32 = 128.0;

impl CodebookModel {
    /// Background codeword `s` of pixel `i` as detection reads it (its colour from the
    /// planes, the rest derived: [`Hot::of`]).
    #[inline(always)]
    fn hot_at(&self, s: usize, i: usize) -> Hot {
        let j = s * self.pixels() + i;
        Hot::of(
            self.hot.v(s, i),
            self.cold.i_min[j],
            self.cold.i_max[j],
            &self.config,
        )
    }

    fn empty(config: CodebookConfig, width: u32, height: u32) -> Self {
        let n = width as usize * height as usize;
        let k = config.max_codewords as usize;
        let kc = config.max_cache as usize;
        CodebookModel {
            config,
            width,
            height,
            learning: Learning::On,
            t: 0,
            n_bg: vec![0; n],
            hot: HotPlanes::new(n, k),
            cold: ColdPlanes::new(n * k),
            n_cache: vec![0; n],
            cache_due: vec![0; n],
            cache: bytemuck::zeroed_vec(n * kc),
            sweep_due: 0,
            fast: FastSlot0 {
                stale: true,
                ..FastSlot0::default()
            },
        }
    }

    /// Trains on frames of one size (Kim's construction plus MNRL filter).
    pub fn train(config: CodebookConfig, frames: &[ColorFrame<'_>]) -> Result<Self> {
        let first = frames.first().ok_or(Error::NotEnough {
            what: "codebook training frames",
            needed: 1,
            got: 0,
        })?;
        let (w, h) = first.dimensions();
        let mut tr = CodebookTrainer::new(config, w, h)?;
        for f in frames {
            tr.add(*f)?;
        }
        tr.finish()
    }

    pub fn config(&self) -> &CodebookConfig {
        &self.config
    }
    pub fn dimensions(&self) -> (u32, u32) {
        (self.width, self.height)
    }
    pub fn learning(&self) -> Learning {
        self.learning
    }
    pub fn set_learning(&mut self, learning: Learning) {
        self.learning = learning;
    }
    /// Frame counter (frames trained plus frames applied while learning).
    pub fn frame_count(&self) -> u32 {
        self.t
    }
    fn pixels(&self) -> usize {
        self.n_bg.len()
    }
    /// Background codewords at a pixel.
    pub fn codewords_at(&self, x: u32, y: u32) -> usize {
        self.index(x, y).map_or(0, |i| self.n_bg[i] as usize)
    }
    /// Cache codewords at a pixel.
    pub fn cache_at(&self, x: u32, y: u32) -> usize {
        self.index(x, y).map_or(0, |i| self.n_cache[i] as usize)
    }
    /// Background codewords in the whole model.
    pub fn total_codewords(&self) -> usize {
        self.n_bg.iter().map(|&c| c as usize).sum()
    }

    fn index(&self, x: u32, y: u32) -> Option<usize> {
        (x < self.width && y < self.height).then(|| y as usize * self.width as usize + x as usize)
    }

    fn check(&self, frame: &ColorFrame<'_>, out: &Mask) -> Result<()> {
        check_size("colour frame", frame.dimensions(), self.dimensions())?;
        check_size("colour output mask", out.dimensions(), self.dimensions())
    }

    /// Eq. 9 segmentation; while learning, Kim's layered update (module doc).
    pub fn apply(&mut self, frame: ColorFrame<'_>, out: &mut Mask) -> Result<()> {
        self.check(&frame, out)?;
        match self.learning {
            Learning::Frozen => {
                if self.fast.stale {
                    self.rebuild_fast();
                }
                self.detect_fast(frame, out.as_raw_mut());
            }
            Learning::On => {
                #[cfg(target_arch = "x86_64")]
                if std::arch::is_x86_feature_detected!("avx2") {
                    // SAFETY: the CPU has AVX2 (checked just above).
                    unsafe { self.detect_learning_avx2(frame, out.as_raw_mut()) };
                    return Ok(());
                }
                self.detect_learning(frame, out.as_raw_mut())
            }
        }
        Ok(())
    }

    /// Eq. 9 without any update (same as `apply` while frozen).
    pub fn classify(&self, frame: ColorFrame<'_>, out: &mut Mask) -> Result<()> {
        self.check(&frame, out)?;
        if self.fast.stale {
            self.detect_frozen(frame, out.as_raw_mut());
        } else {
            self.detect_fast(frame, out.as_raw_mut());
        }
        Ok(())
    }

    fn detect_frozen(&self, frame: ColorFrame<'_>, out: &mut [u8]) {
        let eps2 = self.config.eps_detect * self.config.eps_detect;
        // Pass 1: slot 0 (the most frequent codeword) for every pixel, branch-free, a block
        // of lanes at a time (pixels without codewords are foreground).
        let n = out.len().min(self.pixels());
        const B: usize = LANE_BLOCK;
        let (mut r, mut g, mut b) = ([0f32; B], [0f32; B], [0f32; B]);
        let mut hit = [false; B];
        let mut start = 0;
        while start < n {
            let len = B.min(n - start);
            fill_lanes(frame, start, len, &mut r, &mut g, &mut b);
            slot0_hits(
                (&self.hot, &self.cold),
                Some(&self.n_bg[start..start + len]),
                start,
                [&r[..len], &g[..len], &b[..len]],
                (eps2, &self.config),
                &mut hit[..len],
            );
            for (o, &h) in out[start..start + len].iter_mut().zip(&hit[..len]) {
                *o = (!h as u8).wrapping_neg();
            }
            start += len;
        }
        // Pass 2: the remaining slots, only where slot 0 failed.
        self.detect_other_slots(frame, out, eps2);
    }

    fn rebuild_fast(&mut self) {
        let n = self.pixels();
        let mut f = std::mem::take(&mut self.fast);
        for p in f.v.iter_mut().chain([&mut f.lo, &mut f.hi]) {
            p.clear();
            p.resize(n, 0);
        }
        for i in 0..n {
            if self.n_bg[i] == 0 {
                f.lo[i] = u16::MAX;
                f.hi[i] = 0;
                continue;
            }
            let h = self.hot_at(0, i);
            for c in 0..3 {
                f.v[c][i] = (h.v[c] * FAST_V).round().clamp(0.0, u16::MAX as f32) as u16;
            }
            f.lo[i] = (h.lo2.sqrt() * FAST_I).floor().clamp(0.0, u16::MAX as f32) as u16;
            f.hi[i] = (h.hi2.sqrt() * FAST_I).ceil().clamp(0.0, u16::MAX as f32) as u16;
        }
        f.stale = false;
        self.fast = f;
    }

    /// Frozen detection from the compact slot-0 copy, then the exact test on the other
    /// slots where slot 0 failed.
    fn detect_fast(&self, frame: ColorFrame<'_>, out: &mut [u8]) {
        let eps2 = self.config.eps_detect * self.config.eps_detect;
        let f = &self.fast;
        let n = out.len().min(f.lo.len());
        const B: usize = 64;
        let (mut r, mut g, mut b) = ([0f32; B], [0f32; B], [0f32; B]);
        let (kv, ki) = (1.0 / FAST_V, 1.0 / FAST_I);
        let mut start = 0;
        while start < n {
            let len = B.min(n - start);
            fill_lanes(frame, start, len, &mut r, &mut g, &mut b);
            let rng = start..start + len;
            let (a0, a1, a2) = (
                &f.v[0][rng.clone()],
                &f.v[1][rng.clone()],
                &f.v[2][rng.clone()],
            );
            let (alo, ahi, o) = (&f.lo[rng.clone()], &f.hi[rng.clone()], &mut out[rng]);
            let (r, g, b) = (&r[..len], &g[..len], &b[..len]);
            for k in 0..len {
                let (v0, v1, v2) = (a0[k] as f32 * kv, a1[k] as f32 * kv, a2[k] as f32 * kv);
                let (lo, hi) = (alo[k] as f32 * ki, ahi[k] as f32 * ki);
                let xx = r[k] * r[k] + g[k] * g[k] + b[k] * b[k];
                let dot = v0 * r[k] + v1 * g[k] + v2 * b[k];
                let vv = v0 * v0 + v1 * v1 + v2 * v2;
                let ok = (xx >= lo * lo)
                    & (xx <= hi * hi)
                    & ((xx <= eps2) | ((xx - eps2) * vv < dot * dot));
                o[k] = (!ok as u8).wrapping_neg();
            }
            start += len;
        }
        self.detect_other_slots(frame, out, eps2);
    }

    fn detect_other_slots(&self, frame: ColorFrame<'_>, out: &mut [u8], eps2: f32) {
        // Foreground after slot 0 is sparse: skip all-background blocks of 16 pixels.
        const C: usize = 16;
        for (c, block) in out.chunks_mut(C).enumerate() {
            if block.iter().fold(0u8, |a, &v| a | v) == 0 {
                continue;
            }
            for (k, o) in block.iter_mut().enumerate() {
                let i = c * C + k;
                let nb = self.n_bg[i] as usize;
                if *o == 0 || nb < 2 {
                    continue;
                }
                let x = frame.pixel(i);
                let xx = x[0] * x[0] + x[1] * x[1] + x[2] * x[2];
                if (1..nb).any(|s| matches(&self.hot_at(s, i), x, xx, eps2)) {
                    *o = 0;
                }
            }
        }
    }

    /// [`Self::detect_learning`] where the CPU has AVX2: RGB frames through the hand-written
    /// kernel (`fused.rs`), grey ones through the portable pass compiled for AVX2 (the same
    /// operations, eight lanes wide where the compiler vectorises; no FMA: LLVM does not
    /// contract Rust's `a * b + c`).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn detect_learning_avx2(&mut self, frame: ColorFrame<'_>, out: &mut [u8]) {
        match frame {
            // SAFETY: AVX2 (this function's contract).
            ColorFrame::Rgb(img) => unsafe {
                self.detect_learning_rgb_avx2(frame, img.as_raw(), out)
            },
            ColorFrame::Gray(_) => self.detect_learning(frame, out),
        }
    }

    #[inline(always)]
    fn detect_learning(&mut self, frame: ColorFrame<'_>, out: &mut [u8]) {
        let t = self.begin_learning_frame();
        let eps2 = self.config.eps_detect * self.config.eps_detect;
        let n = out.len().min(self.pixels());
        let mut start = 0;
        while start < n {
            let len = LANE_BLOCK.min(n - start);
            self.learn_block(frame, start, len, t, eps2, out);
            start += len;
        }
        self.end_learning_frame(t);
    }

    /// The frame count of a learning frame, which starts it.
    #[inline(always)]
    fn begin_learning_frame(&mut self) -> u32 {
        self.fast.stale = true;
        self.t = self.t.saturating_add(1);
        self.t
    }

    /// Kim's deletion of stale background codewords, every [`DELETE_SWEEP_PERIOD`] frames
    /// from the first frame one can be stale on ([`Self::sweep_due`]).
    fn end_learning_frame(&mut self, t: u32) {
        if t % DELETE_SWEEP_PERIOD == 0 && t >= self.sweep_due {
            self.sweep_background(t);
        }
    }

    /// Detection while learning over pixels `start..start + len` (at most [`LANE_BLOCK`]):
    /// slot 0 (the most frequent codeword, the match for most pixels) is tested for the whole
    /// block in one vectorisable pass, as in frozen detection, and updated lane-wise; then the
    /// pixels with more to do. Pixels are independent, so this is the per-pixel order.
    #[inline(always)]
    fn learn_block(
        &mut self,
        frame: ColorFrame<'_>,
        start: usize,
        len: usize,
        t: u32,
        eps2: f32,
        out: &mut [u8],
    ) {
        const B: usize = LANE_BLOCK;
        let (mut r, mut g, mut b) = ([0f32; B], [0f32; B], [0f32; B]);
        let mut hit0 = [false; B];
        fill_lanes(frame, start, len, &mut r, &mut g, &mut b);
        let lanes = [&r[..len], &g[..len], &b[..len]];
        let nb = Some(&self.n_bg[start..start + len]);
        slot0_hits(
            (&self.hot, &self.cold),
            nb,
            start,
            lanes,
            (eps2, &self.config),
            &mut hit0[..len],
        );
        let cfg = self.config;
        update_slot0_block(
            (&mut self.hot, &mut self.cold),
            start,
            &hit0[..len],
            lanes,
            t,
            &cfg,
        );
        let (nc, due) = (
            &self.n_cache[start..start + len],
            &self.cache_due[start..start + len],
        );
        let (mut busy, mut missed) = (0u64, 0u64);
        for k in 0..len {
            let more = !hit0[k] | ((nc[k] > 0) & (t >= due[k]));
            busy |= (more as u64) << k;
            missed |= (!hit0[k] as u64) << k;
        }
        out[start..start + len].fill(0);
        self.learn_busy(frame, start, (busy, missed), t, eps2, out);
    }

    /// The lanes of a block with more to do, by their bits (`busy`): slot 0 missed (`missed`),
    /// or a cache codeword may expire or be promoted. Most blocks have none (background
    /// throughout, empty caches), and the rest a few, visited by their bits rather than by a
    /// branchy pass over every lane. The block's mask bytes are 0 already.
    #[inline(always)]
    fn learn_busy(
        &mut self,
        frame: ColorFrame<'_>,
        start: usize,
        (mut busy, missed): (u64, u64),
        t: u32,
        eps2: f32,
        out: &mut [u8],
    ) {
        while busy != 0 {
            let k = busy.trailing_zeros() as usize;
            busy &= busy - 1;
            let i = start + k;
            if missed >> k & 1 != 0 {
                out[i] = self.learn_unmatched_slot0(i, frame.pixel(i), t, eps2);
            }
            if self.n_cache[i] > 0 && t >= self.cache_due[i] {
                self.maintain_cache(i, t);
            }
        }
    }

    /// Kim's update of background codeword `s` at pixel `i`.
    #[inline(always)]
    fn update_codeword(&mut self, s: usize, i: usize, x: [f32; 3], t: u32) {
        let n = self.pixels();
        let mut c = Codeword {
            hot: self.hot_at(s, i),
            cold: self.cold.get(s * n + i),
        };
        c.update(x, t, &self.config);
        self.hot.set(s, i, c.hot.v);
        self.cold.set(s * n + i, c.cold);
    }

    /// A pixel slot 0 did not match: the other slots, else the cache (Kim's layered update).
    /// Returns the mask value.
    #[inline(always)]
    fn learn_unmatched_slot0(&mut self, i: usize, x: [f32; 3], t: u32, eps2: f32) -> u8 {
        let cfg = self.config;
        let kc = cfg.max_cache as usize;
        let xx = x[0] * x[0] + x[1] * x[1] + x[2] * x[2];
        let nb = self.n_bg[i] as usize;
        if let Some(s) = (1..nb).find(|&s| matches(&self.hot_at(s, i), x, xx, eps2)) {
            self.update_codeword(s, i, x, t);
            return 0;
        }
        let nc = self.n_cache[i] as usize;
        let cache = &mut self.cache[i * kc..i * kc + kc];
        if let Some(h) = cache[..nc]
            .iter_mut()
            .find(|h| matches(&h.hot, x, xx, eps2))
        {
            h.update(x, t, &cfg);
        } else {
            if nc < kc {
                cache[nc] = Codeword::new(x, t, &cfg);
                self.n_cache[i] += 1;
            } else if let Some(old) = cache.iter_mut().min_by_key(|h| h.cold.q) {
                *old = Codeword::new(x, t, &cfg);
            }
            self.cache_due[i] = self.cache_due[i].min(cache_due(&cfg, t, t));
        }
        255
    }

    /// Drops cache codewords unseen for T_H; promotes those older than T_add.
    #[inline(always)]
    fn maintain_cache(&mut self, i: usize, t: u32) {
        let cfg = self.config;
        let kc = cfg.max_cache as usize;
        let n = self.pixels();
        let mut s = 0;
        while s < self.n_cache[i] as usize {
            let h = self.cache[i * kc + s];
            let stale = t - h.cold.q > cfg.cache_timeout;
            let promote = !stale && t - h.cold.p > cfg.cache_add;
            if promote {
                let nb = self.n_bg[i] as usize;
                let slot = if nb < cfg.max_codewords as usize {
                    self.n_bg[i] += 1;
                    nb
                } else {
                    (0..nb).min_by_key(|&k| self.cold.q[k * n + i]).unwrap_or(0)
                };
                self.hot.set(slot, i, h.hot.v);
                self.cold.set(slot * n + i, h.cold);
                self.sweep_due = self
                    .sweep_due
                    .min(stale_from(h.cold.q, cfg.background_delete));
            }
            if stale || promote {
                let last = self.n_cache[i] as usize - 1;
                self.cache[i * kc + s] = self.cache[i * kc + last];
                self.n_cache[i] -= 1;
            } else {
                s += 1;
            }
        }
        let kept = &self.cache[i * kc..i * kc + self.n_cache[i] as usize];
        self.cache_due[i] = kept
            .iter()
            .map(|h| cache_due(&cfg, h.cold.p, h.cold.q))
            .min()
            .unwrap_or(u32::MAX);
    }

    /// Deletes background codewords not matched for T_delete frames.
    /// Also sets [`Self::sweep_due`] from the codewords kept.
    fn sweep_background(&mut self, t: u32) {
        let n = self.pixels();
        let limit = self.config.background_delete;
        let mut oldest = u32::MAX;
        for i in 0..n {
            let nb = self.n_bg[i] as usize;
            let mut w = 0;
            for s in 0..nb {
                let q = self.cold.q[s * n + i];
                if t - q <= limit {
                    oldest = oldest.min(q);
                    if w != s {
                        let v = self.hot.v(s, i);
                        self.hot.set(w, i, v);
                        let c = self.cold.get(s * n + i);
                        self.cold.set(w * n + i, c);
                    }
                    w += 1;
                }
            }
            self.n_bg[i] = w as u8;
        }
        self.sweep_due = stale_from(oldest, limit);
    }

    /// Whether `rgb` at (x, y) matches a background codeword (eq. 9); `false` outside.
    pub fn matches_background(&self, x: u32, y: u32, rgb: [u8; 3]) -> bool {
        self.match_at(x, y, rgb, None)
    }

    /// Algorithm 2's colour test at one pixel: eq. 9 with the relaxed brightness range.
    pub fn matches_background_relaxed(&self, x: u32, y: u32, rgb: [u8; 3]) -> bool {
        self.match_at(
            x,
            y,
            rgb,
            Some((self.config.relaxed_below, self.config.relaxed_above)),
        )
    }

    /// Whether the pixel could be the background in shadow: a background codeword's colour at
    /// a lower brightness down to [`CodebookConfig::shadow_min_ratio`] of it (Kim's colour
    /// distortion), or within Algorithm 2's relaxed range.
    pub fn matches_background_shadowed(&self, x: u32, y: u32, rgb: [u8; 3]) -> bool {
        let (fg, shadow) = self.relaxed_and_shadowed(x, y, rgb);
        !fg || shadow
    }

    /// Both of Algorithm 2's colour answers at one pixel in one pass over its codewords:
    /// `(foreground, shadow)` = (not [`Self::matches_background_relaxed`], foreground and
    /// [`Self::matches_background_shadowed`]). The shadow range contains the relaxed one, so a
    /// relaxed match settles both.
    pub fn relaxed_and_shadowed(&self, x: u32, y: u32, rgb: [u8; 3]) -> (bool, bool) {
        self.relaxed_and_shadowed_down_to(x, y, rgb, self.config.shadow_min_ratio)
    }

    /// Whether the pixel is shadow-like (the relaxed test's second answer) with the
    /// brightness floor at `min_ratio` of the codeword's instead of the configured
    /// [`CodebookConfig::shadow_min_ratio`]; false where a codeword matches it as background.
    pub fn shadowed_down_to(&self, x: u32, y: u32, rgb: [u8; 3], min_ratio: f32) -> bool {
        self.relaxed_and_shadowed_down_to(x, y, rgb, min_ratio).1
    }

    /// [`Self::relaxed_and_shadowed`] with the shadow floor at `min_ratio`.
    fn relaxed_and_shadowed_down_to(
        &self,
        x: u32,
        y: u32,
        rgb: [u8; 3],
        min_ratio: f32,
    ) -> (bool, bool) {
        let Some(i) = self.index(x, y) else {
            return (true, false);
        };
        let x = [rgb[0] as f32, rgb[1] as f32, rgb[2] as f32];
        let cfg = &self.config;
        let eps2 = cfg.eps_detect * cfg.eps_detect;
        let xx = x[0] * x[0] + x[1] * x[1] + x[2] * x[2];
        let r2 = min_ratio * min_ratio;
        let mut shadow = false;
        for s in 0..self.n_bg[i] as usize {
            let h = &self.hot_at(s, i);
            let hi = h.relaxed_hi(cfg.relaxed_above);
            let dot = h.v[0] * x[0] + h.v[1] * x[1] + h.v[2] * x[2];
            if !(xx <= hi * hi && color_ok(xx, dot, h.vv, eps2)) {
                continue;
            }
            // The bounds `match_index` uses.
            let lo = h.relaxed_lo(cfg.relaxed_below);
            if xx >= lo * lo {
                return (false, false);
            }
            shadow |= xx >= r2 * h.vv;
        }
        (true, shadow)
    }

    /// [`Self::relaxed_and_shadowed`] at pixels `x0..x0 + fg.len()` of row `y`, bit for bit
    /// (the same operations per codeword; its early return only skips codewords whose answers
    /// would not change the result). Slot by slot over blocks of lanes, which the compiler
    /// vectorises, instead of codeword by codeword per pixel. Returns false, writing nothing,
    /// where the frame or the span does not fit the model.
    pub fn relaxed_and_shadowed_row(
        &self,
        frame: ColorFrame<'_>,
        x0: u32,
        y: u32,
        fg: &mut [bool],
        shadow: &mut [bool],
    ) -> bool {
        let len = fg.len().min(shadow.len());
        if frame.dimensions() != self.dimensions()
            || y >= self.height
            || x0 as usize + len > self.width as usize
        {
            return false;
        }
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked just above).
            unsafe { self.relaxed_and_shadowed_row_avx2(frame, x0, y, fg, shadow) };
            return true;
        }
        self.relaxed_and_shadowed_lanes(frame, x0, y, fg, shadow);
        true
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn relaxed_and_shadowed_row_avx2(
        &self,
        frame: ColorFrame<'_>,
        x0: u32,
        y: u32,
        fg: &mut [bool],
        shadow: &mut [bool],
    ) {
        self.relaxed_and_shadowed_lanes(frame, x0, y, fg, shadow);
    }

    #[inline(always)]
    fn relaxed_and_shadowed_lanes(
        &self,
        frame: ColorFrame<'_>,
        x0: u32,
        y: u32,
        fg: &mut [bool],
        shadow: &mut [bool],
    ) {
        let cfg = &self.config;
        let eps2 = cfg.eps_detect * cfg.eps_detect;
        let r2 = cfg.shadow_min_ratio * cfg.shadow_min_ratio;
        let (below, above) = (cfg.relaxed_below, cfg.relaxed_above);
        let row_start = y as usize * self.width as usize + x0 as usize;
        let n = fg.len().min(shadow.len());
        const B: usize = LANE_BLOCK;
        let (mut r, mut g, mut b, mut xx) = ([0f32; B], [0f32; B], [0f32; B], [0f32; B]);
        let (mut full, mut sh) = ([false; B], [false; B]);
        let mut done = 0;
        while done < n {
            let len = B.min(n - done);
            let start = row_start + done;
            fill_lanes(frame, start, len, &mut r, &mut g, &mut b);
            let nb = &self.n_bg[start..start + len];
            for k in 0..len {
                xx[k] = r[k] * r[k] + g[k] * g[k] + b[k] * b[k];
            }
            full[..len].fill(false);
            sh[..len].fill(false);
            let slots = nb.iter().copied().max().unwrap_or(0) as usize;
            for slot in 0..slots {
                let [v0, v1, v2] = self.hot.slot(slot).map(|p| &p[start..start + len]);
                let j = slot * self.pixels() + start;
                let (imin, imax) = (&self.cold.i_min[j..j + len], &self.cold.i_max[j..j + len]);
                for k in 0..len {
                    let h = Hot::of([v0[k], v1[k], v2[k]], imin[k], imax[k], cfg);
                    let (hi, lo) = (h.relaxed_hi(above), h.relaxed_lo(below));
                    let dot = v0[k] * r[k] + v1[k] * g[k] + v2[k] * b[k];
                    let x2 = xx[k];
                    let colour = (x2 <= eps2) | ((x2 - eps2) * h.vv < dot * dot);
                    let near = (slot < nb[k] as usize) & (x2 <= hi * hi) & colour;
                    full[k] |= near & (x2 >= lo * lo);
                    sh[k] |= near & (x2 >= r2 * h.vv);
                }
            }
            for k in 0..len {
                fg[done + k] = !full[k];
                shadow[done + k] = !full[k] & sh[k];
            }
            done += len;
        }
    }

    fn match_at(&self, x: u32, y: u32, rgb: [u8; 3], relax: Option<(f32, f32)>) -> bool {
        let Some(i) = self.index(x, y) else {
            return false;
        };
        let px = [rgb[0] as f32, rgb[1] as f32, rgb[2] as f32];
        self.match_index(i, px, relax)
    }

    fn match_index(&self, i: usize, x: [f32; 3], relax: Option<(f32, f32)>) -> bool {
        let eps2 = self.config.eps_detect * self.config.eps_detect;
        let xx = x[0] * x[0] + x[1] * x[1] + x[2] * x[2];
        (0..self.n_bg[i] as usize).any(|s| {
            let h = &self.hot_at(s, i);
            match relax {
                None => matches(h, x, xx, eps2),
                Some((below, above)) => {
                    let (lo, hi) = (h.relaxed_lo(below), h.relaxed_hi(above));
                    let dot = h.v[0] * x[0] + h.v[1] * x[1] + h.v[2] * x[2];
                    xx >= lo * lo && xx <= hi * hi && color_ok(xx, dot, h.vv, eps2)
                }
            }
        })
    }

    /// Algorithm 2's colour segmentation (relaxed brightness range); never changes the model.
    pub fn classify_relaxed(&self, frame: ColorFrame<'_>, out: &mut Mask) -> Result<()> {
        self.check(&frame, out)?;
        let relax = Some((self.config.relaxed_below, self.config.relaxed_above));
        for (i, o) in out.as_raw_mut().iter_mut().enumerate() {
            *o = if self.match_index(i, frame.pixel(i), relax) {
                0
            } else {
                255
            };
        }
        Ok(())
    }

    /// The colour of the most used background codeword at `(x, y)`, if it has one.
    pub fn background_colour(&self, x: u32, y: u32) -> Option<[f32; 3]> {
        self.background_at(self.index(x, y)?)
    }

    /// [`Self::background_colour`] of pixel index `i`: the common single-codeword pixel read
    /// directly, and of equal counts the later codeword.
    #[inline]
    fn background_at(&self, i: usize) -> Option<[f32; 3]> {
        let best = match self.n_bg[i] as usize {
            0 => return None,
            1 => 0,
            k => {
                let (n, f) = (self.pixels(), &self.cold.f[i..]);
                let (mut best, mut most) = (0, f[0]);
                for s in 1..k {
                    if f[s * n] >= most {
                        (best, most) = (s, f[s * n]);
                    }
                }
                best
            }
        };
        Some(self.hot.v(best, i))
    }

    /// [`Self::background_colour`] of the pixels `x0..x0 + out.len()` of row `y` (`None`
    /// where a pixel has no background codeword or lies outside the image), the row's index
    /// computed once.
    pub fn background_colours_row(&self, x0: u32, y: u32, out: &mut [Option<[f32; 3]>]) {
        let w = self.width as usize;
        if y >= self.height {
            out.fill(None);
            return;
        }
        let row = y as usize * w;
        for (x, o) in (x0 as usize..).zip(out.iter_mut()) {
            *o = if x < w {
                self.background_at(row + x)
            } else {
                None
            };
        }
    }

    /// [`Self::background_colours_row`] in planes: for the pixels `x0..x0 + has.len()` of row
    /// `y`, the colour of the most used background codeword (of equal counts the later one)
    /// in `v[c][k]`, and whether there is one (`has[k]`; where not, `v` is unspecified).
    /// Slot by slot, a select over contiguous planes, so that it vectorises where the
    /// per-pixel search over a pixel's counts does not (the edge search reads every pixel of
    /// an object's box). Each `v[c]` holds at least `has.len()` values.
    pub(crate) fn background_planes_row(
        &self,
        x0: u32,
        y: u32,
        v: [&mut [f32]; 3],
        has: &mut [bool],
    ) {
        has.fill(false);
        let (w, n) = (self.width as usize, self.pixels());
        if y >= self.height || x0 as usize >= w {
            return;
        }
        let len = has.len().min(w - x0 as usize);
        let i0 = y as usize * w + x0 as usize;
        let nb = &self.n_bg[i0..i0 + len];
        let [v0, v1, v2] = v;
        let (v0, v1, v2) = (&mut v0[..len], &mut v1[..len], &mut v2[..len]);
        let slots = nb.iter().copied().max().unwrap_or(0) as usize;
        let mut most = [0u32; 64];
        for start in (0..len).step_by(most.len()) {
            let m = most.len().min(len - start);
            let (a, b) = (i0 + start, i0 + start + m);
            let most = &mut most[..m];
            let nb = &nb[start..start + m];
            let out = (
                &mut v0[start..start + m],
                &mut v1[start..start + m],
                &mut v2[start..start + m],
            );
            let [p0, p1, p2] = self.hot.slot(0);
            out.0.copy_from_slice(&p0[a..b]);
            out.1.copy_from_slice(&p1[a..b]);
            out.2.copy_from_slice(&p2[a..b]);
            most.copy_from_slice(&self.cold.f[a..b]);
            for (h, &c) in has[start..start + m].iter_mut().zip(nb) {
                *h = c != 0;
            }
            for s in 1..slots {
                let [q0, q1, q2] = self.hot.slot(s);
                let f = &self.cold.f[s * n + a..s * n + b];
                for k in 0..m {
                    let take = (s < nb[k] as usize) & (f[k] >= most[k]);
                    most[k] = if take { f[k] } else { most[k] };
                    out.0[k] = if take { q0[a + k] } else { out.0[k] };
                    out.1[k] = if take { q1[a + k] } else { out.1[k] };
                    out.2[k] = if take { q2[a + k] } else { out.2[k] };
                }
            }
        }
    }

    /// Background image: per pixel the colour of the most used background codeword
    /// (black where a pixel has none).
    pub fn background_image(&self) -> RgbImage {
        let n = self.pixels();
        // Slot 0, the one codeword of most pixels, rounded plane by plane in loops the
        // compiler vectorises; then interleaved, with the pixels of no codeword black and
        // those of several their most used one.
        let planes = self.hot.slot(0).map(|p| {
            let mut o = vec![0u8; n];
            for (o, &v) in o.iter_mut().zip(&p[..n]) {
                *o = round_to_u8(v);
            }
            o
        });
        let mut raw = vec![0u8; 3 * n];
        let (r, g, b) = (&planes[0][..n], &planes[1][..n], &planes[2][..n]);
        for (i, px) in raw.chunks_exact_mut(3).enumerate() {
            px.copy_from_slice(&[r[i], g[i], b[i]]);
        }
        for (i, _) in self.n_bg.iter().enumerate().filter(|(_, &k)| k != 1) {
            let v = self.background_at(i).map_or([0; 3], |v| v.map(round_to_u8));
            raw[3 * i..3 * i + 3].copy_from_slice(&v);
        }
        RgbImage::from_raw(self.width, self.height, raw).expect("three bytes a pixel")
    }

    /// Versioned binary form: magic "TVCB", version, width, height, config, learning flag,
    /// frame counter, then per pixel the background and cache codewords.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut w = ByteWriter::new(MAGIC, VERSION);
        w.u32(self.width);
        w.u32(self.height);
        let c = &self.config;
        for v in [
            c.alpha,
            c.beta,
            c.eps_train,
            c.eps_detect,
            c.relaxed_below,
            c.relaxed_above,
            c.shadow_min_ratio,
            c.mnrl_fraction,
        ] {
            w.f32(v);
        }
        w.u8(c.max_codewords);
        w.u8(c.max_cache);
        w.u32(c.cache_timeout);
        w.u32(c.cache_add);
        w.u32(c.background_delete);
        w.u8((self.learning == Learning::Frozen) as u8);
        w.u32(self.t);
        let n = self.pixels();
        let kc = c.max_cache as usize;
        let put = |w: &mut ByteWriter, v3: [f32; 3], c: &Cold| {
            for v in v3 {
                w.f32(v);
            }
            w.f32(c.i_min);
            w.f32(c.i_max);
            for v in [c.f, c.lambda, c.p, c.q] {
                w.u32(v);
            }
        };
        for i in 0..n {
            w.u8(self.n_bg[i]);
            for s in 0..self.n_bg[i] as usize {
                put(&mut w, self.hot.v(s, i), &self.cold.get(s * n + i));
            }
            w.u8(self.n_cache[i]);
            for h in &self.cache[i * kc..i * kc + self.n_cache[i] as usize] {
                put(&mut w, h.hot.v, &h.cold);
            }
        }
        w.0
    }

    /// Reads [`CodebookModel::to_bytes`] output; errors on a wrong magic or version,
    /// truncated or trailing bytes, or out-of-range values.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self> {
        let mut r = ByteReader::new(bytes, "codebook model", MAGIC, VERSION)?;
        let width = r.u32("width")?;
        let height = r.u32("height")?;
        let config = CodebookConfig {
            alpha: r.f32_finite("alpha")?,
            beta: r.f32_finite("beta")?,
            eps_train: r.f32_finite("eps_train")?,
            eps_detect: r.f32_finite("eps_detect")?,
            relaxed_below: r.f32_finite("relaxed_below")?,
            relaxed_above: r.f32_finite("relaxed_above")?,
            shadow_min_ratio: r.f32_finite("shadow_min_ratio")?,
            mnrl_fraction: r.f32_finite("mnrl_fraction")?,
            max_codewords: r.u8("max_codewords")?,
            max_cache: r.u8("max_cache")?,
            cache_timeout: r.u32("cache_timeout")?,
            cache_add: r.u32("cache_add")?,
            background_delete: r.u32("background_delete")?,
        };
        config
            .validate()
            .map_err(|e| r.err(format!("stored config: {e}")))?;
        let learning = r.learning()?;
        let t = r.u32("frame counter")?;
        let n = (width as usize)
            .checked_mul(height as usize)
            .ok_or_else(|| r.err(format!("size {width}x{height} too large")))?;
        // Every pixel needs at least its two count bytes (compared by halving: 2n may overflow).
        if r.remaining() / 2 < n {
            return Err(r.err(format!(
                "size {width}x{height} needs at least {} bytes, found {}",
                n.saturating_mul(2),
                r.remaining()
            )));
        }
        let mut m = CodebookModel::empty(config, width, height);
        m.learning = learning;
        m.t = t;
        let kc = config.max_cache as usize;
        let get = |r: &mut ByteReader| -> Result<Codeword> {
            let v = [
                r.f32_finite("colour")?,
                r.f32_finite("colour")?,
                r.f32_finite("colour")?,
            ];
            let i_min = r.f32_finite("brightness")?;
            let i_max = r.f32_finite("brightness")?;
            let mut c = Codeword {
                hot: Hot {
                    v,
                    ..Hot::default()
                },
                cold: Cold {
                    i_min,
                    i_max,
                    f: r.u32("frequency")?,
                    lambda: r.u32("lambda")?,
                    p: r.u32("first access")?,
                    q: r.u32("last access")?,
                },
            };
            if c.cold.q > t || c.cold.p > c.cold.q {
                return Err(r.err(format!(
                    "codeword access times p={} q={} inconsistent with frame counter {t}",
                    c.cold.p, c.cold.q
                )));
            }
            c.refresh(&config);
            Ok(c)
        };
        for i in 0..n {
            let nb = r.u8("codeword count")?;
            if nb > config.max_codewords {
                return Err(r.err(format!(
                    "pixel {i} has {nb} codewords, max_codewords is {}",
                    config.max_codewords
                )));
            }
            for s in 0..nb as usize {
                let c = get(&mut r)?;
                m.hot.set(s, i, c.hot.v);
                m.cold.set(s * n + i, c.cold);
            }
            m.n_bg[i] = nb;
            let nc = r.u8("cache count")?;
            if nc > config.max_cache {
                return Err(r.err(format!(
                    "pixel {i} has {nc} cache codewords, max_cache is {}",
                    config.max_cache
                )));
            }
            for s in 0..nc as usize {
                m.cache[i * kc + s] = get(&mut r)?;
            }
            m.n_cache[i] = nc;
        }
        r.finish()?;
        Ok(m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use image::Rgb;

    fn solid(w: u32, h: u32, c: [u8; 3]) -> RgbImage {
        RgbImage::from_pixel(w, h, Rgb(c))
    }

    /// Kim's construction with one list of codewords per pixel, as the trainer did before its
    /// first codewords moved into planes: the reference the trainer must equal.
    fn train_by_lists(cfg: CodebookConfig, frames: &[RgbImage]) -> CodebookModel {
        let (w, h) = frames[0].dimensions();
        let n = (w * h) as usize;
        let mut books: Vec<Vec<Codeword>> = vec![Vec::new(); n];
        let eps2 = cfg.eps_train * cfg.eps_train;
        for (k, f) in frames.iter().enumerate() {
            let t = k as u32 + 1;
            for (i, book) in books.iter_mut().enumerate() {
                let x = ColorFrame::Rgb(f).pixel(i);
                let xx = x[0] * x[0] + x[1] * x[1] + x[2] * x[2];
                if let Some(c) = book.iter_mut().find(|c| matches(&c.hot, x, xx, eps2)) {
                    c.update(x, t, &cfg);
                } else if book.len() < TRAIN_MAX_CODEWORDS {
                    book.push(Codeword::new(x, t, &cfg));
                } else if let Some(stale) = book.iter_mut().min_by_key(|c| c.cold.q) {
                    *stale = Codeword::new(x, t, &cfg);
                }
            }
        }
        // Kim's filter and order, from the lists: λ with the wrap-around run, λ ≤ N·fraction
        // kept, most frequent first, at most `max_codewords`.
        let n_frames = frames.len() as u32;
        let t_m = (n_frames as f32 * cfg.mnrl_fraction).floor() as u32;
        let mut m = CodebookModel::empty(cfg, w, h);
        m.t = n_frames;
        for (i, mut book) in books.into_iter().enumerate() {
            for c in book.iter_mut() {
                let wrap = (n_frames - c.cold.q + c.cold.p).saturating_sub(1);
                c.cold.lambda = c.cold.lambda.max(wrap);
            }
            book.retain(|c| c.cold.lambda <= t_m);
            book.sort_by_key(|c| std::cmp::Reverse(c.cold.f));
            book.truncate(cfg.max_codewords as usize);
            for (s, c) in book.iter().enumerate() {
                m.hot.set(s, i, c.hot.v);
                m.cold.set(s * n + i, c.cold);
            }
            m.n_bg[i] = book.len() as u8;
        }
        m
    }

    #[test]
    fn training_equals_the_one_list_per_pixel_construction() {
        let mut rng = Rng::new(17);
        // 67 pixels (a partial lane block); three kinds of pixel: static with noise, two
        // alternating colours, and a new colour nearly every frame (which fills the book and
        // replaces the least recently matched codewords, the first one included).
        let (w, h) = (67, 1);
        let frames: Vec<RgbImage> = (0..120)
            .map(|t| {
                RgbImage::from_fn(w, h, |x, _| {
                    let c = match x % 3 {
                        0 => [90.0 + 2.0 * rng.normal(), 60.0 + 2.0 * rng.normal(), 40.0],
                        1 if t % 2 == 0 => [200.0, 30.0, 30.0],
                        1 => [30.0, 30.0, 200.0],
                        _ => [
                            rng.range(0.0, 255.0),
                            rng.range(0.0, 255.0),
                            rng.range(0.0, 255.0),
                        ],
                    };
                    Rgb(c.map(|v: f64| v.round().clamp(0.0, 255.0) as u8))
                })
            })
            .collect();
        // A small MNRL fraction drops even a pixel's only codeword (λ = 1 > N·fraction).
        let strict = CodebookConfig {
            mnrl_fraction: 0.05,
            ..CodebookConfig::default()
        };
        for cfg in [CodebookConfig::default(), strict] {
            for n in [1, 2, 3, 30, 120] {
                let refs: Vec<ColorFrame> = frames[..n].iter().map(|f| f.into()).collect();
                let got = CodebookModel::train(cfg, &refs).unwrap();
                let want = train_by_lists(cfg, &frames[..n]);
                assert!(got == want, "{n} frames, {cfg:?}");
                if cfg == strict && n == 3 {
                    assert!(want.n_bg.iter().step_by(3).all(|&b| b == 0), "dropped");
                }
            }
        }
        // The random pixels did fill their books, and replacement reached the first codeword
        // (made at frame 1, so a later first access means it was replaced). Within a pixel
        // no two codewords share a last access (one is matched or made each frame), so the
        // rule for ties of "least recently matched" never decides.
        let mut tr = CodebookTrainer::new(CodebookConfig::default(), w, h).unwrap();
        for f in &frames {
            tr.add(f.into()).unwrap();
        }
        assert!(tr.rest[2].len() + 1 == TRAIN_MAX_CODEWORDS);
        assert!(tr.first_cold.p[2] > 1, "the first codeword was replaced");
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_fused_kernel_is_the_portable_pass_bit_for_bit() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            eprintln!("skipped: this CPU has no AVX2, so the fused kernel never runs");
            return;
        }
        // 45×7 = 315 pixels: four full blocks and a 59-pixel tail. Short cache timings, so
        // that cache codewords expire and are promoted, and background ones are deleted.
        let cfg = CodebookConfig {
            cache_timeout: 4,
            cache_add: 12,
            background_delete: 30,
            ..CodebookConfig::default()
        };
        let (w, h) = (45u32, 7u32);
        let mut rng = Rng::new(5);
        let base: Vec<[f64; 3]> = (0..w * h)
            .map(|_| {
                [
                    rng.range(20.0, 230.0),
                    rng.range(20.0, 230.0),
                    rng.range(20.0, 230.0),
                ]
            })
            .collect();
        let frame = |t: u32, rng: &mut Rng| {
            RgbImage::from_fn(w, h, |x, y| {
                let i = (y * w + x) as usize;
                let mut c = base[i].map(|v| v + 2.0 * rng.normal());
                // A moving block (foreground, then cache codewords), shadows (darker), a
                // highlight (brighter) and a block that stays (promoted to the background).
                let xm = (t * 2) % w;
                if i == 70 {
                    c = [3.0; 3];
                } else if x >= xm && x < xm + 6 && y < 4 {
                    c = [200.0, 40.0, 40.0];
                } else if x % 9 == 4 {
                    c = c.map(|v| v * if t % 3 == 0 { 0.6 } else { 1.25 });
                } else if t > 20 && x < 5 {
                    c = [30.0, 200.0, 60.0];
                }
                Rgb(c.map(|v| v.round().clamp(0.0, 255.0) as u8))
            })
        };
        let train: Vec<RgbImage> = (0..10).map(|_| frame(0, &mut rng)).collect();
        let refs: Vec<ColorFrame> = train.iter().map(|f| f.into()).collect();
        let mut fused = CodebookModel::train(cfg, &refs).unwrap();
        // A frequency of 2³¹ in the second block sends that block to the portable pass. (As
        // an i32 lane it would be negative: the update's weight 1 / (f + 1) would change sign,
        // which shows where slot 0's colour is 0 and the pixel near black.)
        // Slot 0 black, its brightness range [6, 6]: the pixel's 3 3 3 (norm 5.2) lies within
        // [α 6, min(β 6, 6 / α)], so it matches and is updated.
        fused.cold.f[70] = 1 << 31;
        fused.hot.set(0, 70, [0.0; 3]);
        (fused.cold.i_min[70], fused.cold.i_max[70]) = (6.0, 6.0);
        // Wide brightness ranges in the third block, where Ǐ/α rather than βÎ bounds I_hi.
        for i in 130..140 {
            fused.cold.i_min[i] = 0.4 * fused.cold.i_max[i];
        }
        let mut portable = fused.clone();
        let (mut a, mut b) = (Mask::new(w, h), Mask::new(w, h));
        for t in 1..80 {
            let f = frame(t, &mut rng);
            fused.apply((&f).into(), &mut a).unwrap();
            portable.detect_learning((&f).into(), b.as_raw_mut());
            assert_eq!(a, b, "mask at frame {t}");
            assert!(fused == portable, "model at frame {t}");
            assert_eq!(fused.cache_due, portable.cache_due, "frame {t}");
        }
        assert!(fused.n_cache.iter().any(|&c| c > 0) && fused.n_bg.iter().any(|&c| c > 1));
    }

    #[test]
    fn lane_update_is_kims_update_bit_for_bit() {
        // Odd length: the AVX blocks (where the CPU has AVX), the SSE2 blocks and the scalar
        // tail all run.
        const N: usize = 63;
        let cfg = CodebookConfig::default();
        let mut rng = Rng::new(7);
        let mut words = Vec::new();
        for k in 0..N {
            let v = [0; 3].map(|_| rng.range(0.0, 255.0) as f32);
            let mut c = Codeword::new(v, 1, &cfg);
            c.cold.i_min = rng.range(0.0, 300.0) as f32;
            c.cold.i_max = c.cold.i_min + rng.range(0.0, 100.0) as f32;
            c.cold.f = if k == 5 {
                u32::MAX
            } else {
                rng.below(5000) as u32
            };
            c.refresh(&cfg);
            words.push(c);
        }
        let x: Vec<[f32; 3]> = (0..N)
            .map(|_| [0; 3].map(|_| rng.below(256) as f32))
            .collect();
        let hit: Vec<bool> = (0..N).map(|_| rng.below(4) != 0).collect();
        // The five float fields the lane-wise update reads and writes, in its plane order.
        let fields = |c: &Codeword| {
            let h = c.hot;
            [h.v[0], h.v[1], h.v[2], c.cold.i_min, c.cold.i_max]
        };
        let mut planes: Vec<Vec<f32>> = (0..5).map(|_| vec![0.0; N]).collect();
        for (k, c) in words.iter().enumerate() {
            for (p, v) in planes.iter_mut().zip(fields(c)) {
                p[k] = v;
            }
        }
        let lanes: Vec<Vec<f32>> = vec![
            x.iter().map(|v| v[0]).collect(),
            x.iter().map(|v| v[1]).collect(),
            x.iter().map(|v| v[2]).collect(),
            words.iter().map(|c| c.cold.f as f32).collect(),
            hit.iter().map(|&h| lane_mask(h)).collect(),
        ];
        let mut it = planes.iter_mut();
        let refs: [&mut [f32]; 5] = std::array::from_fn(|_| it.next().unwrap().as_mut_slice());
        let lane_refs: [&[f32]; 5] = std::array::from_fn(|i| lanes[i].as_slice());
        update_slot0_floats(refs, lane_refs, &cfg);
        for (k, c) in words.iter_mut().enumerate() {
            if hit[k] {
                c.update(x[k], 10, &cfg);
            }
            for (p, w) in planes.iter().zip(fields(c)) {
                assert_eq!(p[k].to_bits(), w.to_bits(), "lane {k}: {} vs {w}", p[k]);
            }
        }
    }

    fn noisy(w: u32, h: u32, c: [f64; 3], sigma: f64, rng: &mut Rng) -> RgbImage {
        RgbImage::from_fn(w, h, |_, _| noisy_pixel(c, sigma, rng))
    }

    /// Colour `c` plus Gaussian noise of `sigma`, rounded and clamped to bytes.
    fn noisy_pixel(c: [f64; 3], sigma: f64, rng: &mut Rng) -> Rgb<u8> {
        Rgb(c.map(|v| (v + sigma * rng.normal()).round().clamp(0.0, 255.0) as u8))
    }

    /// `n` noisy (σ = 4) frames of a flat tan background, every `every`-th one green instead:
    /// training data for two codewords a pixel.
    fn two_colour_frames(w: u32, h: u32, n: usize, every: usize, rng: &mut Rng) -> Vec<RgbImage> {
        (0..n)
            .map(|k| {
                let c = if k % every == 0 {
                    [60.0, 160.0, 90.0]
                } else {
                    [150.0, 120.0, 90.0]
                };
                noisy(w, h, c, 4.0, rng)
            })
            .collect()
    }

    /// A default model trained on [`two_colour_frames`].
    fn two_colour_model(w: u32, h: u32, n: usize, every: usize, rng: &mut Rng) -> CodebookModel {
        let frames = two_colour_frames(w, h, n, every, rng);
        let refs: Vec<ColorFrame> = frames.iter().map(|f| f.into()).collect();
        CodebookModel::train(CodebookConfig::default(), &refs).unwrap()
    }

    /// A model trained on 30 frames of one flat colour (σ = 2) at 4×4.
    fn trained_on_flat(bg: [f64; 3], cfg: CodebookConfig) -> CodebookModel {
        let mut rng = Rng::new(1);
        let frames: Vec<RgbImage> = (0..30).map(|_| noisy(4, 4, bg, 2.0, &mut rng)).collect();
        let refs: Vec<ColorFrame> = frames.iter().map(|f| f.into()).collect();
        CodebookModel::train(cfg, &refs).unwrap()
    }

    #[test]
    fn color_distortion_is_kims_formula() {
        // x = (3, 4, 0), v = (1, 0, 0): colordist = sqrt(25 − 9) = 4 (the misprinted
        // formula would give sqrt(25 − 3) ≈ 4.69).
        let (xx, dot, vv) = (25.0, 3.0, 1.0);
        assert!(color_ok(xx, dot, vv, 4.01 * 4.01));
        assert!(!color_ok(xx, dot, vv, 3.99 * 3.99));
        // v = 0: colordist = ‖x‖ = 5.
        assert!(!color_ok(25.0, 0.0, 0.0, 4.9 * 4.9));
        assert!(color_ok(25.0, 0.0, 0.0, 5.1 * 5.1));
        // A pure scaling of v has zero distortion.
        let v = [100.0f32, 50.0, 20.0];
        let x = v.map(|c| c * 0.6);
        let xx: f32 = x.iter().map(|c| c * c).sum();
        let dot: f32 = x.iter().zip(&v).map(|(a, b)| a * b).sum();
        let vv: f32 = v.iter().map(|c| c * c).sum();
        assert!(color_ok(xx, dot, vv, 0.5));
    }

    #[test]
    fn brightness_bounds_follow_kim() {
        let cfg = CodebookConfig {
            alpha: 0.5,
            ..CodebookConfig::default()
        };
        // Ǐ = 80, Î = 100: I_lo = 50, I_hi = min(130, 160) = 130.
        let (lo2, hi2) = cfg.bounds2(80.0, 100.0);
        assert!((lo2.sqrt() - 50.0).abs() < 1e-3 && (hi2.sqrt() - 130.0).abs() < 1e-3);
        // Ǐ = 60, Î = 100: I_hi = min(130, 120) = 120.
        let (_, hi2) = cfg.bounds2(60.0, 100.0);
        assert!((hi2.sqrt() - 120.0).abs() < 1e-3);
    }

    /// [`round_to_u8`] is `round`, `clamp` and the cast: 256 floats either side of every
    /// integer and every half from -2 to 258 (where rounding turns), a sample of every
    /// 4 999th float below 258 of either sign, and the special values.
    #[test]
    fn round_to_u8_is_round_clamp_and_cast() {
        let reference = |c: f32| c.round().clamp(0.0, 255.0) as u8;
        let check = |c: f32| {
            assert_eq!(round_to_u8(c), reference(c), "{c:e} ({:#x})", c.to_bits());
        };
        for k in -4..=516 {
            let b = (k as f32 / 2.0).to_bits();
            for d in 0..=256 {
                check(f32::from_bits(b.wrapping_add(d)));
                check(f32::from_bits(b.wrapping_sub(d)));
            }
        }
        for b in (0..=258.0f32.to_bits()).step_by(4_999) {
            check(f32::from_bits(b));
            check(-f32::from_bits(b));
        }
        for c in [
            f32::NAN,
            -f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::MAX,
            f32::MIN,
        ] {
            check(c);
        }
    }

    /// Algorithm 2's shadow-like answer: the background's colour darker than the relaxed range,
    /// but not darker than `shadow_min_ratio` of it (dark clothing), and never another hue.
    #[test]
    fn shadow_like_has_a_brightness_floor() {
        let bg = [150.0, 120.0, 90.0];
        let p = |k: f64| bg.map(|v| (v * k).round() as u8);
        for (floor, dark_is_shadow) in [(0.0, true), (SHADOW_MIN_RATIO, false)] {
            let cfg = CodebookConfig {
                shadow_min_ratio: floor,
                ..CodebookConfig::default()
            };
            let m = trained_on_flat(bg, cfg);
            // Within the relaxed range: background, not a shadow.
            assert_eq!(m.relaxed_and_shadowed(0, 0, p(1.0)), (false, false));
            // A deep shadow (the stress scene's are ~0.27 of the lit wall).
            assert_eq!(m.relaxed_and_shadowed(0, 0, p(0.27)), (true, true));
            // Near black: Kim's absolute distortion accepts it on any hue.
            assert_eq!(
                m.relaxed_and_shadowed(0, 0, p(0.1)),
                (true, dark_is_shadow),
                "floor {floor}"
            );
            assert_eq!(m.relaxed_and_shadowed(0, 0, [40, 40, 80]), (true, false));
            assert_eq!(m.matches_background_shadowed(0, 0, p(0.1)), dark_is_shadow);
        }
    }

    #[test]
    fn shadows_and_highlights_are_background_colour_changes_are_not() {
        let bg = [150.0, 120.0, 90.0];
        let cfg = CodebookConfig {
            alpha: 0.5,
            ..CodebookConfig::default()
        };
        let m = trained_on_flat(bg, cfg);
        let p = |c: [f64; 3]| c.map(|v| v.round() as u8);
        assert!(m.matches_background(0, 0, p(bg)));
        assert!(m.matches_background(0, 0, p(bg.map(|v| v * 0.6)))); // shadow
        assert!(m.matches_background(0, 0, p(bg.map(|v| v * 1.2)))); // highlight
        assert!(!m.matches_background(0, 0, p(bg.map(|v| v * 0.3)))); // too dark
        assert!(!m.matches_background(0, 0, p(bg.map(|v| v * 1.6)))); // too bright
        assert!(!m.matches_background(0, 0, [90, 120, 150])); // another hue
                                                              // Relaxed range (Algorithm 2) accepts a little more: 0.47 · 212 ≈ 100 is below
                                                              // I_lo = 0.5 · Î ≈ 107 but above I_lo − 10.
        let dark = p(bg.map(|v| v * 0.47));
        assert!(!m.matches_background(0, 0, dark));
        assert!(m.matches_background_relaxed(0, 0, dark));
        // Background image is the trained colour.
        let b = m.background_image();
        for (got, want) in b.get_pixel(1, 1).0.iter().zip(bg) {
            assert!((*got as f64 - want).abs() <= 2.0);
        }
    }

    /// The background image is, per pixel, the most used background codeword's colour
    /// rounded (`background_colour`), black where a pixel has none: on a model whose pixels
    /// have one codeword, two (a colour that alternates with another, one of them seen more
    /// often), and none.
    #[test]
    fn background_image_is_each_pixel_s_most_used_codeword() {
        let frames: Vec<RgbImage> = (0..30)
            .map(|t| {
                RgbImage::from_fn(5, 3, |x, y| match (x, y) {
                    // Two colours, the second on every third frame.
                    (0, 0) if t % 3 == 2 => Rgb([30, 200, 40]),
                    (0, 0) => Rgb([200, 30, 40]),
                    // Two colours as often, and a colour that is half a step off integers.
                    (1, 0) if t % 2 == 0 => Rgb([10, 20, 250]),
                    (1, 0) => Rgb([250, 240, 10]),
                    _ => Rgb([(40 * x + t % 2) as u8, (60 * y) as u8, 90]),
                })
            })
            .collect();
        let refs: Vec<ColorFrame> = frames.iter().map(|f| f.into()).collect();
        let mut m = CodebookModel::train(CodebookConfig::default(), &refs).unwrap();
        assert!(m.n_bg[0] >= 2 && m.n_bg[1] >= 2, "{:?}", &m.n_bg[..2]);
        // A pixel with no background codeword at all.
        m.n_bg[7] = 0;
        let img = m.background_image();
        for (x, y, px) in img.enumerate_pixels() {
            let want = m
                .background_colour(x, y)
                .map_or([0; 3], |v| v.map(|c| c.round().clamp(0.0, 255.0) as u8));
            assert_eq!(px.0, want, "{x},{y}");
        }
        assert_eq!(img.get_pixel(2, 1).0, [0; 3], "no codeword: black");
        assert_eq!(img.get_pixel(0, 0).0, [200, 30, 40], "the more used of two");
    }

    #[test]
    fn mnrl_filter_drops_transient_foreground_from_training() {
        // 40 frames: background (100, 100, 200); frames 10..20 a red object passes.
        let frames: Vec<RgbImage> = (0..40)
            .map(|t| {
                if (10..20).contains(&t) {
                    solid(2, 2, [200, 30, 30])
                } else {
                    solid(2, 2, [100, 100, 200])
                }
            })
            .collect();
        let refs: Vec<ColorFrame> = frames.iter().map(|f| f.into()).collect();
        let m = CodebookModel::train(CodebookConfig::default(), &refs).unwrap();
        assert_eq!(m.codewords_at(0, 0), 1);
        assert!(!m.matches_background(0, 0, [200, 30, 30]));
        // Two backgrounds alternating (waving tree) both stay.
        let frames: Vec<RgbImage> = (0..40)
            .map(|t| {
                if t % 3 == 0 {
                    solid(2, 2, [40, 160, 40])
                } else {
                    solid(2, 2, [100, 100, 200])
                }
            })
            .collect();
        let refs: Vec<ColorFrame> = frames.iter().map(|f| f.into()).collect();
        let m = CodebookModel::train(CodebookConfig::default(), &refs).unwrap();
        assert_eq!(m.codewords_at(1, 1), 2);
    }

    #[test]
    fn layered_update_absorbs_a_moved_object_and_forgets_transients() {
        let cfg = CodebookConfig {
            cache_timeout: 5,
            cache_add: 30,
            background_delete: 100,
            ..CodebookConfig::default()
        };
        let bg = solid(2, 1, [100, 100, 200]);
        let obj = solid(2, 1, [200, 30, 30]);
        let refs = vec![ColorFrame::Rgb(&bg); 20];
        let mut m = CodebookModel::train(cfg, &refs).unwrap();
        let mut mask = Mask::new(2, 1);
        // A transient: 3 frames of object, then background: cache entry expires.
        for _ in 0..3 {
            m.apply((&obj).into(), &mut mask).unwrap();
            assert_eq!(mask.count_foreground(), 2);
        }
        assert_eq!(m.cache_at(0, 0), 1);
        for _ in 0..10 {
            m.apply((&bg).into(), &mut mask).unwrap();
            assert_eq!(mask.count_foreground(), 0);
        }
        assert_eq!(m.cache_at(0, 0), 0);
        // An object left in place: foreground until T_add, then background.
        let mut became_bg = None;
        for k in 0..60 {
            m.apply((&obj).into(), &mut mask).unwrap();
            if mask.count_foreground() == 0 && became_bg.is_none() {
                became_bg = Some(k);
            }
        }
        let k = became_bg.expect("object never absorbed");
        assert!((29..=33).contains(&k), "absorbed after {k} frames");
        assert_eq!(m.codewords_at(0, 0), 2);
        // The old background is still known; after T_delete without use it is dropped.
        for _ in 0..120 {
            m.apply((&obj).into(), &mut mask).unwrap();
        }
        assert_eq!(m.codewords_at(0, 0), 1);
        assert!(!m.matches_background(0, 0, [100, 100, 200]));
    }

    /// The cache's zeroed allocation holds the blank codeword (the `Zeroable` impl's claim).
    #[test]
    fn a_zeroed_codeword_is_the_blank_one() {
        let blank = Codeword {
            hot: Hot::default(),
            cold: Cold::default(),
        };
        assert_eq!(<Codeword as bytemuck::Zeroable>::zeroed(), blank);
        assert_eq!(bytemuck::zeroed_vec::<Codeword>(3), vec![blank; 3]);
        // Every field is 4 bytes wide: no bool or enum could hide in the 48.
        assert_eq!(std::mem::size_of::<Codeword>(), 12 * 4);
    }

    /// Skipping the deletion sweeps that could delete nothing ([`CodebookModel::sweep_due`])
    /// changes nothing: against a model that sweeps every period, frame by frame, through
    /// objects that come and go, are absorbed (promotion) and leave codewords to go stale.
    #[test]
    fn skipped_sweeps_are_the_sweeps_that_delete_nothing() {
        let cfg = CodebookConfig {
            cache_timeout: 4,
            cache_add: 12,
            background_delete: 30,
            ..CodebookConfig::default()
        };
        let mut rng = Rng::new(5);
        let colours = [
            [100.0, 100.0, 200.0],
            [200.0, 40.0, 30.0],
            [40.0, 180.0, 60.0],
        ];
        let train: Vec<RgbImage> = (0..10)
            .map(|_| noisy(5, 4, colours[0], 2.0, &mut rng))
            .collect();
        let refs: Vec<ColorFrame> = train.iter().map(|f| f.into()).collect();
        let mut skipping = CodebookModel::train(cfg, &refs).unwrap();
        let mut sweeping = skipping.clone();
        let (mut m1, mut m2) = (Mask::new(5, 4), Mask::new(5, 4));
        let (mut deleted, mut skipped) = (0, 0);
        for k in 0..400 {
            // Each pixel shows one colour for a stretch of 5 to 60 frames.
            let f = RgbImage::from_fn(5, 4, |x, y| {
                let stretch = 5 + 11 * ((x + 2 * y) as usize % 6);
                noisy_pixel(colours[(k / stretch + x as usize) % 3], 2.0, &mut rng)
            });
            let before: usize = (0..20).map(|i| sweeping.n_bg[i] as usize).sum();
            let t = skipping.t + 1;
            skipped += (t % DELETE_SWEEP_PERIOD == 0 && t < skipping.sweep_due) as usize;
            sweeping.sweep_due = 0;
            skipping.apply((&f).into(), &mut m1).unwrap();
            sweeping.apply((&f).into(), &mut m2).unwrap();
            let after: usize = (0..20).map(|i| sweeping.n_bg[i] as usize).sum();
            deleted += before.saturating_sub(after);
            assert_eq!(skipping, sweeping, "frame {k}");
            assert_eq!(m1, m2, "frame {k}");
        }
        assert!(deleted > 0, "some codewords went stale and were deleted");
        assert!(skipped > 0, "some sweeps were skipped");
    }

    /// A codeword promoted just after a sweep, older than every codeword that sweep saw,
    /// lowers the bound: it goes stale on the sweep frame 48, and is deleted there.
    #[test]
    fn a_promotion_lowers_the_sweep_bound() {
        let cfg = CodebookConfig {
            cache_timeout: 4,
            cache_add: 5,
            background_delete: 32,
            ..CodebookConfig::default()
        };
        let (a, b) = (solid(1, 1, [100, 100, 200]), solid(1, 1, [200, 40, 30]));
        let mut m = CodebookModel::train(cfg, &[ColorFrame::Rgb(&a); 10]).unwrap();
        let mut mask = Mask::new(1, 1);
        // Frames 11..=16: b, a, b, a, b, a (the sweep on 16 sees a, last matched on 16);
        // on 17 b (cached since 11, last seen on 15) is promoted; then only a.
        for t in 11..=48u32 {
            let f = if t <= 16 && t % 2 == 1 { &b } else { &a };
            m.apply(f.into(), &mut mask).unwrap();
            let expected = if (17..48).contains(&t) { 2 } else { 1 };
            assert_eq!(m.codewords_at(0, 0), expected, "after frame {t}");
        }
    }

    #[test]
    fn slow_illumination_drift_is_absorbed() {
        let mut rng = Rng::new(9);
        let base = [120.0, 100.0, 80.0];
        let frames: Vec<RgbImage> = (0..30).map(|_| noisy(6, 6, base, 2.0, &mut rng)).collect();
        let refs: Vec<ColorFrame> = frames.iter().map(|f| f.into()).collect();
        let mut m = CodebookModel::train(CodebookConfig::default(), &refs).unwrap();
        let mut mask = Mask::new(6, 6);
        // Brightness ramps +80 % over 400 frames: far beyond β = 1.3 of the trained range.
        let mut fg = 0;
        for k in 0..400 {
            let g = 1.0 + 0.8 * k as f64 / 400.0;
            let f = noisy(6, 6, base.map(|v| v * g), 2.0, &mut rng);
            m.apply((&f).into(), &mut mask).unwrap();
            fg += mask.count_foreground();
        }
        assert!(fg < 36 * 400 / 100, "foreground pixels during drift: {fg}");
        // The frozen model would have rejected the final brightness.
        let frozen = CodebookModel::train(CodebookConfig::default(), &refs).unwrap();
        let last = base.map(|v| (v * 1.8).round() as u8);
        assert!(!frozen.matches_background(0, 0, last));
        assert!(m.matches_background(0, 0, last));
    }

    #[test]
    fn frozen_means_frozen_and_bytes_round_trip() {
        let mut rng = Rng::new(4);
        let frames: Vec<RgbImage> = (0..20)
            .map(|_| noisy(8, 5, [90.0, 140.0, 60.0], 3.0, &mut rng))
            .collect();
        let refs: Vec<ColorFrame> = frames.iter().map(|f| f.into()).collect();
        let mut m = CodebookModel::train(CodebookConfig::default(), &refs).unwrap();
        let mut mask = Mask::new(8, 5);
        // Some learning first so the cache is not empty.
        for _ in 0..5 {
            let f = noisy(8, 5, [200.0, 20.0, 20.0], 3.0, &mut rng);
            m.apply((&f).into(), &mut mask).unwrap();
        }
        let b = m.to_bytes();
        let back = CodebookModel::from_bytes(&b).unwrap();
        assert_eq!(back, m);
        // A header claiming a huge size is an error, not an overflow (found by the fuzz target).
        let mut huge = b.clone();
        huge[8..16].copy_from_slice(&[0xff; 8]);
        let e = CodebookModel::from_bytes(&huge).unwrap_err().to_string();
        assert!(e.contains("4294967295x4294967295"), "{e}");
        m.set_learning(Learning::Frozen);
        let before = m.to_bytes();
        for k in 0..30 {
            let c = if k % 2 == 0 {
                [90.0, 140.0, 60.0]
            } else {
                [10.0, 10.0, 250.0]
            };
            let f = noisy(8, 5, c, 3.0, &mut rng);
            m.apply((&f).into(), &mut mask).unwrap();
        }
        assert_eq!(m.to_bytes(), before);
        // Errors: truncation, version, magic, trailing bytes, size.
        for cut in [0, 5, 30, b.len() / 2, b.len() - 1] {
            assert!(matches!(
                CodebookModel::from_bytes(&b[..cut]),
                Err(Error::Parse { .. })
            ));
        }
        let mut v = b.clone();
        v[4] = VERSION as u8 + 1;
        assert!(CodebookModel::from_bytes(&v)
            .unwrap_err()
            .to_string()
            .contains(&format!("version {}", VERSION + 1)));
        let mut g = b.clone();
        g[1] = b'?';
        assert!(CodebookModel::from_bytes(&g)
            .unwrap_err()
            .to_string()
            .contains("magic"));
        let mut t = b.clone();
        t.push(1);
        assert!(CodebookModel::from_bytes(&t)
            .unwrap_err()
            .to_string()
            .contains("trailing"));
        let mut s = b.clone();
        s[8] = 9; // width 8 -> 9
        assert!(CodebookModel::from_bytes(&s).is_err());
    }

    #[test]
    fn grey_frames_are_accepted() {
        let g = GrayImage::from_pixel(3, 3, image::Luma([100]));
        let refs = vec![ColorFrame::Gray(&g); 10];
        let mut m = CodebookModel::train(CodebookConfig::default(), &refs).unwrap();
        let mut mask = Mask::new(3, 3);
        let shadow = GrayImage::from_pixel(3, 3, image::Luma([60]));
        m.apply((&shadow).into(), &mut mask).unwrap();
        assert_eq!(mask.count_foreground(), 0);
        let bright = GrayImage::from_pixel(3, 3, image::Luma([200]));
        m.apply((&bright).into(), &mut mask).unwrap();
        assert_eq!(mask.count_foreground(), 9);
    }

    #[test]
    fn bad_inputs_are_typed_errors() {
        assert!(matches!(
            CodebookModel::train(CodebookConfig::default(), &[]),
            Err(Error::NotEnough { got: 0, .. })
        ));
        let a = solid(5, 4, [1, 2, 3]);
        let b = solid(4, 4, [1, 2, 3]);
        let e = CodebookModel::train(CodebookConfig::default(), &[(&a).into(), (&b).into()])
            .unwrap_err();
        assert!(
            matches!(
                e,
                Error::SizeMismatch {
                    got_w: 4,
                    want_w: 5,
                    ..
                }
            ),
            "{e}"
        );
        let mut m = CodebookModel::train(CodebookConfig::default(), &[(&a).into()]).unwrap();
        let mut mask = Mask::new(5, 4);
        assert!(matches!(
            m.apply((&b).into(), &mut mask),
            Err(Error::SizeMismatch { .. })
        ));
        let mut small = Mask::new(2, 2);
        assert!(m.apply((&a).into(), &mut small).is_err());
        let cfg = CodebookConfig {
            alpha: 1.5,
            ..CodebookConfig::default()
        };
        assert!(CodebookModel::train(cfg, &[(&a).into()])
            .unwrap_err()
            .to_string()
            .contains("alpha"));
    }

    #[test]
    fn the_row_colour_test_is_the_per_pixel_one_bit_for_bit() {
        // Two background colours per pixel (two codewords, in either slot order), tested with
        // shadows, highlights, other hues and black, over rows of odd lengths and offsets so
        // that whole blocks and tails both run.
        let mut rng = Rng::new(23);
        let frames = two_colour_frames(150, 6, 24, 3, &mut rng);
        let refs: Vec<ColorFrame> = frames.iter().map(|f| f.into()).collect();
        let m = CodebookModel::train(CodebookConfig::default(), &refs).unwrap();
        assert!(
            m.n_bg.iter().any(|&n| n >= 2),
            "the model has one codeword a pixel"
        );
        let (mut fg, mut sh) = (vec![false; 150], vec![false; 150]);
        let mut seen = [0usize; 3];
        for (k, c) in [
            [150.0, 120.0, 90.0],
            [90.0, 72.0, 54.0],
            [45.0, 36.0, 27.0],
            [60.0, 160.0, 90.0],
            [21.0, 56.0, 32.0],
            [230.0, 190.0, 140.0],
            [200.0, 40.0, 40.0],
            [0.0, 0.0, 0.0],
        ]
        .iter()
        .enumerate()
        {
            let f = noisy(150, 6, *c, 6.0, &mut rng);
            for (y, (x0, len)) in [(0u32, 150usize), (3, 70), (77, 73), (1, 1)]
                .iter()
                .enumerate()
            {
                let y = (y + k) as u32 % 6;
                let n = *len;
                assert!(m.relaxed_and_shadowed_row(
                    (&f).into(),
                    *x0,
                    y,
                    &mut fg[..n],
                    &mut sh[..n]
                ));
                for i in 0..n {
                    let x = x0 + i as u32;
                    let want = m.relaxed_and_shadowed(x, y, f.get_pixel(x, y).0);
                    assert_eq!((fg[i], sh[i]), want, "pixel ({x}, {y}) of colour {c:?}");
                    seen[want.0 as usize + want.1 as usize] += 1;
                }
            }
        }
        assert!(
            seen.iter().all(|&n| n > 50),
            "every answer is exercised: {seen:?}"
        );
        // A span beyond the model is refused, not read.
        assert!(!m.relaxed_and_shadowed_row(
            (&frames[0]).into(),
            100,
            0,
            &mut fg[..60],
            &mut sh[..60]
        ));
        assert!(!m.relaxed_and_shadowed_row((&frames[0]).into(), 0, 6, &mut fg, &mut sh));
    }

    #[test]
    fn a_lower_shadow_floor_catches_deeper_shadows_only() {
        let bg = [150.0, 120.0, 90.0];
        let m = trained_on_flat(bg, CodebookConfig::default());
        let p = |k: f64| bg.map(|v| (v * k).round() as u8);
        // 0.17 of the background's brightness: below the default floor (0.2), so the relaxed
        // test calls it foreground, not a shadow; a floor of 0.15 calls it a shadow.
        assert_eq!(m.relaxed_and_shadowed(1, 1, p(0.17)), (true, false));
        assert!(m.shadowed_down_to(1, 1, p(0.17), 0.15));
        assert!(!m.shadowed_down_to(1, 1, p(0.17), 0.18));
        // Another colour, the background itself, and a pixel outside the model: never.
        assert!(!m.shadowed_down_to(1, 1, [20, 30, 10], 0.1));
        assert!(!m.shadowed_down_to(1, 1, p(1.0), 0.1));
        assert!(!m.shadowed_down_to(9, 1, p(0.17), 0.1));
        // Where the default floor already calls it a shadow, so does a lower one.
        assert_eq!(m.relaxed_and_shadowed(1, 1, p(0.3)), (true, true));
        assert!(m.shadowed_down_to(1, 1, p(0.3), 0.15));
    }

    #[test]
    fn the_background_row_is_the_per_pixel_background_colour() {
        // Pixels with one and with two codewords (either most used), and spans that run off
        // the image's right edge or lie below it.
        let mut rng = Rng::new(29);
        let mut m = two_colour_model(40, 3, 24, 3, &mut rng);
        m.n_bg[5] = 1;
        m.n_bg[7] = 0;
        // Equal counts: the later codeword is the one `background_colour` picks.
        let n = m.pixels();
        let tied = (0..n)
            .filter(|&i| m.n_bg[i] >= 2)
            .nth(3)
            .expect("a pixel with two codewords");
        m.cold.f[n + tied] = m.cold.f[tied];
        assert_ne!(m.hot.v(0, tied), m.hot.v(1, tied));
        let want = (0..m.n_bg[tied] as usize)
            .max_by_key(|&s| m.cold.f[s * n + tied])
            .map(|s| m.hot.v(s, tied));
        let (tx, ty) = ((tied % 40) as u32, (tied / 40) as u32);
        assert_eq!(m.background_colour(tx, ty), want, "max_by_key's pick");
        let counts: std::collections::BTreeSet<u8> = m.n_bg.iter().copied().collect();
        assert!(counts.len() >= 3, "codeword counts {counts:?}");
        let mut out = vec![Some([1.0; 3]); 50];
        for (x0, y, len) in [
            (0u32, 0u32, 40usize),
            (3, 1, 30),
            (0, 1, 40),
            (0, 2, 40),
            (25, 2, 50),
            (0, 3, 10),
            (45, 0, 5),
        ] {
            m.background_colours_row(x0, y, &mut out[..len]);
            let mut planes = [[7.0f32; 50]; 3];
            let mut has = [true; 50];
            let [p0, p1, p2] = &mut planes;
            m.background_planes_row(x0, y, [p0, p1, p2], &mut has[..len]);
            for (k, got) in out[..len].iter().enumerate() {
                let want = m.background_colour(x0 + k as u32, y);
                assert_eq!(*got, want, "({x0} + {k}, {y})");
                let planar = has[k].then_some([planes[0][k], planes[1][k], planes[2][k]]);
                assert_eq!(planar, want, "planes at ({x0} + {k}, {y})");
            }
        }
    }

    #[test]
    fn the_background_planes_of_rows_wider_than_a_block_are_the_per_pixel_colours() {
        // Rows of several 64-pixel blocks, from offsets that do not start a block, and a row
        // that runs past the image.
        let mut rng = Rng::new(31);
        let m = two_colour_model(150, 2, 24, 3, &mut rng);
        assert!(m.n_bg.iter().any(|&c| c >= 2), "pixels with two codewords");
        for (x0, y, len) in [(0u32, 0u32, 150usize), (5, 1, 140), (70, 0, 100)] {
            let mut planes = vec![vec![7.0f32; len]; 3];
            let mut has = vec![true; len];
            let [p0, p1, p2] = &mut planes[..] else {
                unreachable!()
            };
            m.background_planes_row(x0, y, [p0, p1, p2], &mut has);
            for k in 0..len {
                let want = m.background_colour(x0 + k as u32, y);
                let got = has[k].then_some([planes[0][k], planes[1][k], planes[2][k]]);
                assert_eq!(got, want, "({x0} + {k}, {y})");
            }
        }
    }

    #[test]
    fn compact_frozen_path_agrees_with_exact_test() {
        let mut rng = Rng::new(17);
        let mut m = two_colour_model(40, 30, 20, 4, &mut rng);
        m.set_learning(Learning::Frozen);
        let (mut a, mut b) = (vec![0u8; 1200], vec![0u8; 1200]);
        m.rebuild_fast();
        let mut diff = 0;
        for k in 0..20 {
            // Test colours around the learnt ones, including shadows and other hues.
            let c = [
                [150.0, 120.0, 90.0],
                [90.0, 72.0, 54.0],
                [60.0, 160.0, 90.0],
                [200.0, 40.0, 40.0],
            ][k % 4];
            let f = noisy(40, 30, c, 12.0, &mut rng);
            m.detect_frozen((&f).into(), &mut a);
            m.detect_fast((&f).into(), &mut b);
            diff += a.iter().zip(&b).filter(|(x, y)| x != y).count();
        }
        assert!(diff <= 3, "{diff} of 24000 pixels differ");
    }
}
