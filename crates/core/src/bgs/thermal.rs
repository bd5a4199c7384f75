//! Thermal background model, paper §6.2 eq. 8: a Gaussian per pixel for the ambient
//! temperature, mean μ and standard deviation σ estimated from background frames; a pixel
//! is foreground where (T − μ)² > ε₂ σ².
//!
//! ## Reading of ε₂
//! The paper uses ε₂ = 2 in the first tier and ε₂' = 3 in Algorithm 2 (§7). Taken
//! literally, (T − μ)² > 2 σ² is |z| > 1.41, which flags ~16 % of pure-noise pixels, and
//! the joint threshold 3 would be |z| > 1.73 — neither is a "negligible" false-alarm
//! rate and neither removes warmed furniture. We read ε₂ as a threshold on |z| (the usual
//! "k-sigma" test), i.e. eq. 8 becomes (T − μ)² > ε₂² σ²: [`ThermalConfig::z_threshold`]
//! = 2 and [`ThermalConfig::z_threshold_joint`] = 3 hold the paper's numbers under this
//! reading. Anyone wanting the literal form sets `z_threshold = sqrt(ε₂)`.
//!
//! ## Other choices
//! - σ has a floor (in the frame's grey levels, one per bit depth): a pixel that never
//!   varied in training (quantised or saturated) would otherwise flag every change of one
//!   grey level.
//! - 8- and 16-bit frames are modelled in their own units (no down-conversion); a model
//!   remembers the depth it was trained on and refuses the other.
//! - Optional slow adaptation (paper: offline model; we add an exponential update of μ and
//!   σ² on pixels classified background, rate [`ThermalConfig::learning_rate`]) so that
//!   slow ambient drift does not turn into foreground. The update is gated by its own,
//!   wider |z| bound ([`ThermalConfig::adapt_gate_z`], 3.5): gating σ² with the detection
//!   threshold (|z| ≤ 2) would feed it a truncated sample whose variance is 0.77 σ², so σ
//!   would shrink frame after frame down to the floor and the false-alarm rate would climb
//!   (measured: 7 % → 24 % over 260 frames). At 3.5 the truncation bias is 0.6 % and the
//!   estimate is stable. People and freshly warmed chairs (|z| ≫ 3.5) never feed the model.

use image::{GrayImage, ImageBuffer, Luma};

use super::{check_size, BitDepth, ByteReader, ByteWriter, Learning};
use crate::mask::Mask;
use crate::{Error, Result};

/// A 16-bit grey image (raw radiometric thermal frames).
pub type Gray16Image = ImageBuffer<Luma<u16>, Vec<u16>>;

/// Default |z| threshold of the first tier (paper §7: ε₂ = 2; see the module doc).
pub const Z_THRESHOLD: f32 = 2.0;
/// Default |z| threshold of Algorithm 2 (paper §7: ε₂' = 3).
pub const Z_THRESHOLD_JOINT: f32 = 3.0;
/// Default σ floor for 8-bit frames, grey levels.
pub const SIGMA_FLOOR_8BIT: f32 = 1.0;
/// Default σ floor for 16-bit frames, raw counts (a Lepton-class core has ~5–10 counts of
/// temporal noise; 1 grey level of an 8-bit stretch is ~16–64 counts).
pub const SIGMA_FLOOR_16BIT: f32 = 4.0;
/// Default adaptation rate on background pixels (per frame; 0 = offline model as in the paper).
pub const LEARNING_RATE: f32 = 0.02;
/// Default |z| bound below which a pixel feeds the adaptation (module doc).
pub const ADAPT_GATE_Z: f32 = 3.5;

const MAGIC: &[u8; 4] = b"TVTM";
const VERSION: u32 = 1;

/// One thermal frame, 8- or 16-bit.
#[derive(Debug, Clone, Copy)]
pub enum ThermalFrame<'a> {
    U8(&'a GrayImage),
    U16(&'a Gray16Image),
}

impl<'a> ThermalFrame<'a> {
    pub fn dimensions(&self) -> (u32, u32) {
        match self {
            ThermalFrame::U8(i) => i.dimensions(),
            ThermalFrame::U16(i) => i.dimensions(),
        }
    }
    pub fn depth(&self) -> BitDepth {
        match self {
            ThermalFrame::U8(_) => BitDepth::Eight,
            ThermalFrame::U16(_) => BitDepth::Sixteen,
        }
    }
}

impl<'a> From<&'a GrayImage> for ThermalFrame<'a> {
    fn from(i: &'a GrayImage) -> Self {
        ThermalFrame::U8(i)
    }
}

impl<'a> From<&'a Gray16Image> for ThermalFrame<'a> {
    fn from(i: &'a Gray16Image) -> Self {
        ThermalFrame::U16(i)
    }
}

/// Parameters of the thermal model; `Default` holds the paper's values (module doc).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ThermalConfig {
    /// First-tier threshold on |T − μ| / σ (paper ε₂ = 2, read on |z|).
    pub z_threshold: f32,
    /// Algorithm 2 threshold on |z| (paper ε₂' = 3).
    pub z_threshold_joint: f32,
    /// Floor on σ for 8-bit models, grey levels.
    pub sigma_floor_8bit: f32,
    /// Floor on σ for 16-bit models, raw counts.
    pub sigma_floor_16bit: f32,
    /// Exponential adaptation rate of μ, σ² on background pixels while learning; 0 = none.
    pub learning_rate: f32,
    /// Pixels with |z| ≤ this feed the adaptation (≥ `z_threshold`).
    pub adapt_gate_z: f32,
}

impl Default for ThermalConfig {
    fn default() -> Self {
        ThermalConfig {
            z_threshold: Z_THRESHOLD,
            z_threshold_joint: Z_THRESHOLD_JOINT,
            sigma_floor_8bit: SIGMA_FLOOR_8BIT,
            sigma_floor_16bit: SIGMA_FLOOR_16BIT,
            learning_rate: LEARNING_RATE,
            adapt_gate_z: ADAPT_GATE_Z,
        }
    }
}

impl ThermalConfig {
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("thermal.z_threshold", self.z_threshold),
            ("thermal.z_threshold_joint", self.z_threshold_joint),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::invalid(name, format!("{v}; must be finite and > 0")));
            }
        }
        for (name, v) in [
            ("thermal.sigma_floor_8bit", self.sigma_floor_8bit),
            ("thermal.sigma_floor_16bit", self.sigma_floor_16bit),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::invalid(
                    name,
                    format!("{v}; must be finite and >= 0"),
                ));
            }
        }
        if !(self.adapt_gate_z.is_finite() && self.adapt_gate_z >= self.z_threshold) {
            return Err(Error::invalid(
                "thermal.adapt_gate_z",
                format!(
                    "{}; must be finite and >= z_threshold ({})",
                    self.adapt_gate_z, self.z_threshold
                ),
            ));
        }
        let r = self.learning_rate;
        if !(r.is_finite() && (0.0..1.0).contains(&r)) {
            return Err(Error::invalid(
                "thermal.learning_rate",
                format!("{r}; must be in [0, 1)"),
            ));
        }
        Ok(())
    }

    fn sigma_floor(&self, depth: BitDepth) -> f32 {
        match depth {
            BitDepth::Eight => self.sigma_floor_8bit,
            BitDepth::Sixteen => self.sigma_floor_16bit,
        }
    }
}

/// The per-pixel Gaussian ambient-temperature model of eq. 8.
#[derive(Debug, Clone)]
pub struct ThermalModel {
    config: ThermalConfig,
    width: u32,
    height: u32,
    depth: BitDepth,
    learning: Learning,
    mean: Vec<f32>,
    var: Vec<f32>,
    /// Cached z_threshold² · max(σ², floor²), the right-hand side of eq. 8.
    thr: Vec<f32>,
    /// Cached integer form of eq. 8 at `z_threshold`: foreground iff T < lo or T > hi.
    /// Recomputed lazily after learning (`bounds_stale`).
    lo: Vec<u16>,
    hi: Vec<u16>,
    bounds_stale: bool,
}

/// Models are equal when their statistics and settings are (caches are not compared).
impl PartialEq for ThermalModel {
    fn eq(&self, o: &Self) -> bool {
        self.config == o.config
            && (self.width, self.height, self.depth, self.learning)
                == (o.width, o.height, o.depth, o.learning)
            && self.mean == o.mean
            && self.var == o.var
    }
}

impl ThermalModel {
    /// Estimates μ and σ per pixel from background frames (all of one size and depth).
    pub fn train(config: ThermalConfig, frames: &[ThermalFrame<'_>]) -> Result<Self> {
        config.validate()?;
        let first = frames.first().ok_or(Error::NotEnough {
            what: "thermal training frames",
            needed: 1,
            got: 0,
        })?;
        let (w, h) = first.dimensions();
        let depth = first.depth();
        let n = w as usize * h as usize;
        let mut sum = vec![0f64; n];
        let mut sum2 = vec![0f64; n];
        for (k, f) in frames.iter().enumerate() {
            check_size(
                &format!("thermal training frame {k}"),
                f.dimensions(),
                (w, h),
            )?;
            if f.depth() != depth {
                return Err(Error::invalid(
                    format!("thermal training frame {k}"),
                    format!(
                        "{}-bit, but frame 0 is {}-bit",
                        f.depth().bits(),
                        depth.bits()
                    ),
                ));
            }
            let mut acc = |v: f64, i: usize| {
                sum[i] += v;
                sum2[i] += v * v;
            };
            match f {
                ThermalFrame::U8(img) => img
                    .as_raw()
                    .iter()
                    .enumerate()
                    .for_each(|(i, &v)| acc(v as f64, i)),
                ThermalFrame::U16(img) => img
                    .as_raw()
                    .iter()
                    .enumerate()
                    .for_each(|(i, &v)| acc(v as f64, i)),
            }
        }
        let k = frames.len() as f64;
        let mean: Vec<f32> = sum.iter().map(|s| (s / k) as f32).collect();
        let var: Vec<f32> = sum
            .iter()
            .zip(&sum2)
            .map(|(s, s2)| {
                let m = s / k;
                (s2 / k - m * m).max(0.0) as f32
            })
            .collect();
        let mut m = ThermalModel {
            config,
            width: w,
            height: h,
            depth,
            learning: Learning::On,
            mean,
            var,
            thr: Vec::new(),
            lo: Vec::new(),
            hi: Vec::new(),
            bounds_stale: false,
        };
        m.refresh_thresholds();
        Ok(m)
    }

    /// The model for a sequence's training frames: [`Self::train`] when they show an empty
    /// scene (or are fewer than 3), else [`Self::train_median`], because a sequence's own first
    /// frames may show people and the median ignores them where they pass (a mean would take
    /// them into the background). `segment` and the GStreamer element both train this way.
    pub fn train_for_scene(
        config: ThermalConfig,
        frames: &[ThermalFrame<'_>],
        empty_scene: bool,
    ) -> Result<Self> {
        if empty_scene || frames.len() < 3 {
            Self::train(config, frames)
        } else {
            Self::train_median(config, frames)
        }
    }

    /// Robust training for frames that may contain people passing through (e.g. a real
    /// sequence without an empty stretch): μ = per-pixel temporal median, σ = 1.4826 × the
    /// median absolute deviation (the consistent estimate for Gaussian noise). A person
    /// covering a pixel in fewer than half the frames does not move either estimate much.
    /// Needs at least 3 frames.
    pub fn train_median(config: ThermalConfig, frames: &[ThermalFrame<'_>]) -> Result<Self> {
        if frames.len() < 3 {
            return Err(Error::NotEnough {
                what: "thermal training frames for the median model",
                needed: 3,
                got: frames.len(),
            });
        }
        // Size and depth checks (and a model to fill) from the plain estimate.
        let mut m = Self::train(config, frames)?;
        let n = m.mean.len();
        let mut vals = vec![0f32; frames.len()];
        for i in 0..n {
            for (v, f) in vals.iter_mut().zip(frames) {
                *v = match f {
                    ThermalFrame::U8(img) => img.as_raw()[i] as f32,
                    ThermalFrame::U16(img) => img.as_raw()[i] as f32,
                };
            }
            let med = median(&mut vals);
            for v in vals.iter_mut() {
                *v = (*v - med).abs();
            }
            let mad = median(&mut vals);
            m.mean[i] = med;
            let sigma = MAD_TO_SIGMA * mad;
            m.var[i] = sigma * sigma;
        }
        m.refresh_thresholds();
        Ok(m)
    }

    fn refresh_thresholds(&mut self) {
        let z2 = self.config.z_threshold * self.config.z_threshold;
        let f = self.config.sigma_floor(self.depth);
        let f2 = f * f;
        self.thr = self.var.iter().map(|&v| z2 * v.max(f2)).collect();
        self.refresh_bounds();
    }

    fn refresh_bounds(&mut self) {
        let maxv = self.depth.max_value();
        let (lo, hi): (Vec<u16>, Vec<u16>) = self
            .mean
            .iter()
            .zip(&self.thr)
            .map(|(&m, &t)| int_bounds(m, t, maxv))
            .unzip();
        self.lo = lo;
        self.hi = hi;
        self.bounds_stale = false;
    }

    pub fn config(&self) -> &ThermalConfig {
        &self.config
    }
    pub fn dimensions(&self) -> (u32, u32) {
        (self.width, self.height)
    }
    pub fn depth(&self) -> BitDepth {
        self.depth
    }
    pub fn learning(&self) -> Learning {
        self.learning
    }
    pub fn set_learning(&mut self, learning: Learning) {
        self.learning = learning;
    }
    /// Per-pixel mean μ, row-major, in the frame's units.
    pub fn mean(&self) -> &[f32] {
        &self.mean
    }
    /// σ at (x, y) after the floor, or `None` outside the image.
    pub fn sigma_at(&self, x: u32, y: u32) -> Option<f32> {
        let i = self.index(x, y)?;
        let f = self.config.sigma_floor(self.depth);
        Some(self.var[i].sqrt().max(f))
    }

    fn index(&self, x: u32, y: u32) -> Option<usize> {
        (x < self.width && y < self.height).then(|| y as usize * self.width as usize + x as usize)
    }

    /// z = (T − μ) / σ at (x, y) for a temperature value in the model's units.
    pub fn z_score_at(&self, x: u32, y: u32, value: f32) -> Option<f32> {
        let i = self.index(x, y)?;
        Some((value - self.mean[i]) / self.sigma_at(x, y)?)
    }

    /// Every pixel's z for one frame of the model's size, into `out` (row-major): the same
    /// arithmetic as [`Self::z_score_at`]. Algorithm 2 samples this image.
    pub(crate) fn z_image<T: Copy + Into<f64>>(&self, raw: &[T], out: &mut Vec<f32>) {
        let floor = self.config.sigma_floor(self.depth);
        out.clear();
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked just above).
            unsafe { z_lanes_avx2(raw, (&self.mean, &self.var), floor, out) };
            return;
        }
        z_lanes(raw, (&self.mean, &self.var), floor, out);
    }

    /// Eq. 8 at one pixel with an arbitrary |z| threshold; `false` outside the image.
    pub fn is_foreground_at(&self, x: u32, y: u32, value: f32, z_threshold: f32) -> bool {
        self.z_score_at(x, y, value)
            .is_some_and(|z| z.abs() > z_threshold)
    }

    /// Algorithm 2's thermal test at one pixel (threshold ε₂' = `z_threshold_joint`).
    pub fn is_foreground_joint(&self, x: u32, y: u32, value: f32) -> bool {
        self.is_foreground_at(x, y, value, self.config.z_threshold_joint)
    }

    fn check_frame(&self, frame: &ThermalFrame<'_>, out: &Mask) -> Result<()> {
        check_size("thermal frame", frame.dimensions(), self.dimensions())?;
        check_size("thermal output mask", out.dimensions(), self.dimensions())?;
        if frame.depth() != self.depth {
            return Err(Error::invalid(
                "thermal frame",
                format!(
                    "{}-bit frame given to a model trained on {}-bit frames",
                    frame.depth().bits(),
                    self.depth.bits()
                ),
            ));
        }
        Ok(())
    }

    /// First-tier segmentation (eq. 8 with `z_threshold`); adapts on background pixels
    /// when learning is on and the rate is non-zero.
    pub fn apply(&mut self, frame: ThermalFrame<'_>, out: &mut Mask) -> Result<()> {
        self.check_frame(&frame, out)?;
        let rate = self.config.learning_rate;
        if self.learning == Learning::Frozen || rate == 0.0 {
            if self.bounds_stale {
                self.refresh_bounds();
            }
            classify_int(frame, &self.lo, &self.hi, out.as_raw_mut());
            return Ok(());
        }
        let z2 = self.config.z_threshold * self.config.z_threshold;
        let g = self.config.adapt_gate_z / self.config.z_threshold;
        let f = self.config.sigma_floor(self.depth);
        let f2 = f * f;
        let o = out.as_raw_mut();
        let p = AdaptParams {
            rate,
            z2,
            f2,
            gate2: g * g,
        };
        match frame {
            ThermalFrame::U8(img) => adapt(img.as_raw(), self, p, o),
            ThermalFrame::U16(img) => adapt(img.as_raw(), self, p, o),
        }
        self.bounds_stale = true;
        Ok(())
    }

    /// Eq. 8 with another |z| threshold (e.g. Algorithm 2's); never changes the model.
    pub fn classify_with(
        &self,
        frame: ThermalFrame<'_>,
        z_threshold: f32,
        out: &mut Mask,
    ) -> Result<()> {
        self.check_frame(&frame, out)?;
        if !(z_threshold.is_finite() && z_threshold > 0.0) {
            return Err(Error::invalid(
                "thermal z threshold",
                format!("{z_threshold}; must be finite and > 0"),
            ));
        }
        let s = z_threshold / self.config.z_threshold;
        classify(frame, &self.mean, &self.thr, s * s, out.as_raw_mut());
        Ok(())
    }

    /// Algorithm 2's thermal segmentation (`z_threshold_joint`); never changes the model.
    pub fn classify_joint(&self, frame: ThermalFrame<'_>, out: &mut Mask) -> Result<()> {
        self.classify_with(frame, self.config.z_threshold_joint, out)
    }

    /// Versioned binary form: magic "TVTM", version, width, height, depth, config,
    /// learning flag, then μ and σ² per pixel (little-endian f32).
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut w = ByteWriter::new(MAGIC, VERSION);
        w.u32(self.width);
        w.u32(self.height);
        w.u8(self.depth.bits() as u8);
        let c = &self.config;
        for v in [
            c.z_threshold,
            c.z_threshold_joint,
            c.sigma_floor_8bit,
            c.sigma_floor_16bit,
            c.learning_rate,
            c.adapt_gate_z,
        ] {
            w.f32(v);
        }
        w.u8((self.learning == Learning::Frozen) as u8);
        for &v in self.mean.iter().chain(&self.var) {
            w.f32(v);
        }
        w.0
    }

    /// Reads [`ThermalModel::to_bytes`] output; errors on a wrong magic or version,
    /// truncated or oversized data, or invalid values.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self> {
        let mut r = ByteReader::new(bytes, "thermal model", MAGIC, VERSION)?;
        let width = r.u32("width")?;
        let height = r.u32("height")?;
        let depth = match r.u8("bit depth")? {
            8 => BitDepth::Eight,
            16 => BitDepth::Sixteen,
            d => return Err(r.err(format!("bit depth {d}, expected 8 or 16"))),
        };
        let config = ThermalConfig {
            z_threshold: r.f32_finite("z_threshold")?,
            z_threshold_joint: r.f32_finite("z_threshold_joint")?,
            sigma_floor_8bit: r.f32_finite("sigma_floor_8bit")?,
            sigma_floor_16bit: r.f32_finite("sigma_floor_16bit")?,
            learning_rate: r.f32_finite("learning_rate")?,
            adapt_gate_z: r.f32_finite("adapt_gate_z")?,
        };
        config
            .validate()
            .map_err(|e| r.err(format!("stored config: {e}")))?;
        let learning = r.learning()?;
        let n = width as usize * height as usize;
        let need = n
            .checked_mul(8)
            .ok_or_else(|| r.err(format!("size {width}x{height} too large")))?;
        if r.remaining() != need {
            return Err(r.err(format!(
                "size {width}x{height} needs {need} bytes of statistics, found {}",
                r.remaining()
            )));
        }
        let mut mean = Vec::with_capacity(n);
        for _ in 0..n {
            mean.push(r.f32_finite("mean")?);
        }
        let mut var = Vec::with_capacity(n);
        for _ in 0..n {
            let v = r.f32_finite("variance")?;
            if v < 0.0 {
                return Err(r.err(format!("negative variance {v}")));
            }
            var.push(v);
        }
        r.finish()?;
        let mut m = ThermalModel {
            config,
            width,
            height,
            depth,
            learning,
            mean,
            var,
            thr: Vec::new(),
            lo: Vec::new(),
            hi: Vec::new(),
            bounds_stale: false,
        };
        m.refresh_thresholds();
        Ok(m)
    }
}

/// Ratio of σ to the median absolute deviation for Gaussian data (1 / Φ⁻¹(3/4)).
const MAD_TO_SIGMA: f32 = 1.4826;

/// Median of a non-empty slice (mean of the middle two for even lengths); reorders it.
fn median(v: &mut [f32]) -> f32 {
    v.sort_unstable_by(f32::total_cmp);
    let k = v.len();
    if k % 2 == 1 {
        v[k / 2]
    } else {
        0.5 * (v[k / 2 - 1] + v[k / 2])
    }
}

/// Integer bounds equivalent to (T − μ)² > thr for integer T: fg iff T < lo or T > hi.
#[inline(always)]
fn int_bounds(mean: f32, thr: f32, maxv: f32) -> (u16, u16) {
    // floor / ceil through an integer cast: `f32::floor` is a libm call on baseline x86-64
    // (no SSE4.1), which made the learning loop 5× slower. Saturating casts keep huge
    // values in range before the clamp.
    let s = thr.sqrt();
    let (a, b) = (mean - s, mean + s);
    let ta = a as i32 as f32;
    let lo = if ta < a { ta + 1.0 } else { ta };
    let tb = b as i32 as f32;
    let hi = if tb > b { tb - 1.0 } else { tb };
    (lo.clamp(0.0, maxv) as u16, hi.clamp(0.0, maxv) as u16)
}

/// The frozen first-tier hot loop: integer compares only, so it vectorises well.
fn classify_int(frame: ThermalFrame<'_>, lo: &[u16], hi: &[u16], out: &mut [u8]) {
    fn run<T: Copy + Into<u16>>(px: &[T], lo: &[u16], hi: &[u16], out: &mut [u8]) {
        let n = px.len().min(lo.len()).min(hi.len()).min(out.len());
        let (px, lo, hi, out) = (&px[..n], &lo[..n], &hi[..n], &mut out[..n]);
        for i in 0..n {
            let t: u16 = px[i].into();
            out[i] = (((t < lo[i]) | (t > hi[i])) as u8).wrapping_neg();
        }
    }
    match frame {
        ThermalFrame::U8(img) => run(img.as_raw(), lo, hi, out),
        ThermalFrame::U16(img) => run(img.as_raw(), lo, hi, out),
    }
}

/// The float form of eq. 8 (any threshold scale): fg where (T − μ)² > scale · thr. Branch-free so it vectorises.
fn classify(frame: ThermalFrame<'_>, mean: &[f32], thr: &[f32], scale: f32, out: &mut [u8]) {
    fn run<T: Copy + Into<f32>>(px: &[T], mean: &[f32], thr: &[f32], scale: f32, out: &mut [u8]) {
        for (((&t, &m), &th), o) in px.iter().zip(mean).zip(thr).zip(out.iter_mut()) {
            let d = t.into() - m;
            *o = ((d * d > scale * th) as u8).wrapping_neg();
        }
    }
    match frame {
        ThermalFrame::U8(img) => run(img.as_raw(), mean, thr, scale, out),
        ThermalFrame::U16(img) => run(img.as_raw(), mean, thr, scale, out),
    }
}

#[derive(Clone, Copy)]
struct AdaptParams {
    rate: f32,
    /// z_threshold², floor², (adapt_gate_z / z_threshold)².
    z2: f32,
    f2: f32,
    gate2: f32,
}

/// Classify and adapt μ, σ² on pixels within the adaptation gate (exponential forgetting).
fn adapt<T: Copy + Into<f32>>(px: &[T], m: &mut ThermalModel, p: AdaptParams, out: &mut [u8]) {
    let planes = (&mut m.mean[..], &mut m.var[..], &mut m.thr[..]);
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked just above).
        unsafe { adapt_avx2(px, planes, p, out) };
        return;
    }
    adapt_lanes(px, planes, p, out);
}

/// [`z_lanes`] compiled for AVX2: the same IEEE operations eight lanes wide (a quarter of
/// the baseline build's instructions for this pass, in callgrind).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn z_lanes_avx2<T: Copy + Into<f64>>(
    raw: &[T],
    planes: (&[f32], &[f32]),
    floor: f32,
    out: &mut Vec<f32>,
) {
    z_lanes(raw, planes, floor, out)
}

/// z = (T − μ) / max(σ, floor) per pixel, appended to `out`.
#[inline(always)]
fn z_lanes<T: Copy + Into<f64>>(
    raw: &[T],
    (mean, var): (&[f32], &[f32]),
    floor: f32,
    out: &mut Vec<f32>,
) {
    out.extend(
        raw.iter()
            .zip(mean.iter().zip(var))
            .map(|(&v, (&m, &var))| (v.into() as f32 - m) / var.sqrt().max(floor)),
    );
}

/// [`adapt_lanes`] compiled for AVX2: the same IEEE operations eight lanes wide.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn adapt_avx2<T: Copy + Into<f32>>(
    px: &[T],
    planes: (&mut [f32], &mut [f32], &mut [f32]),
    p: AdaptParams,
    out: &mut [u8],
) {
    adapt_lanes(px, planes, p, out)
}

/// The per-pixel update over slices cut to one length, indexed, with the gate a select: the
/// compiler vectorises this form (the zip of five iterators stayed scalar, about 9.5
/// instructions a pixel).
#[inline(always)]
fn adapt_lanes<T: Copy + Into<f32>>(
    px: &[T],
    (mean, var, thr): (&mut [f32], &mut [f32], &mut [f32]),
    p: AdaptParams,
    out: &mut [u8],
) {
    let AdaptParams {
        rate,
        z2,
        f2,
        gate2,
    } = p;
    let n = px
        .len()
        .min(mean.len())
        .min(var.len())
        .min(thr.len())
        .min(out.len());
    let (px, mean, var, thr, out) = (
        &px[..n],
        &mut mean[..n],
        &mut var[..n],
        &mut thr[..n],
        &mut out[..n],
    );
    for k in 0..n {
        let (mu, v, th) = (mean[k], var[k], thr[k]);
        let d = px[k].into() - mu;
        let d2 = d * d;
        out[k] = ((d2 > th) as u8).wrapping_neg();
        let r = if d2 > gate2 * th { 0.0 } else { rate };
        mean[k] = mu + r * d;
        let nv = v + r * (d2 - v);
        var[k] = nv;
        thr[k] = z2 * nv.max(f2);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn noisy_u8(w: u32, h: u32, base: f64, sigma: f64, rng: &mut Rng) -> GrayImage {
        GrayImage::from_fn(w, h, |_, _| {
            Luma([(base + sigma * rng.normal()).round().clamp(0.0, 255.0) as u8])
        })
    }

    /// The z image where the CPU has AVX2 is the portable pass's, bit for bit, over random
    /// means and variances (zero and tiny ones, below the floor, included) and a length that
    /// is not a multiple of the vector width.
    #[test]
    fn the_z_image_is_the_portable_pass_bit_for_bit() {
        let mut rng = Rng::new(5);
        let n = 1003;
        let raw: Vec<u16> = (0..n).map(|_| rng.below(65536) as u16).collect();
        let mean: Vec<f32> = (0..n).map(|_| rng.range(0.0, 65535.0) as f32).collect();
        let var: Vec<f32> = (0..n)
            .map(|i| match i % 3 {
                0 => 0.0,
                1 => rng.range(0.0, 1e-3) as f32,
                _ => rng.range(0.0, 1e6) as f32,
            })
            .collect();
        // A zero floor too, where a zero variance divides by zero (±inf, or NaN at T = μ).
        for floor in [0.7, 0.0] {
            let mut portable = Vec::new();
            z_lanes(&raw, (&mean, &var), floor, &mut portable);
            assert_eq!(portable.len(), n);
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") {
                let mut wide = Vec::new();
                // SAFETY: the CPU has AVX2 (checked just above).
                unsafe { z_lanes_avx2(&raw, (&mean, &var), floor, &mut wide) };
                let bits = |v: &[f32]| v.iter().map(|z| z.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&wide), bits(&portable), "floor {floor}");
                continue;
            }
            println!("no AVX2 on this CPU: only the portable pass ran");
        }
    }

    #[test]
    fn mean_sigma_and_eq8() {
        // Two frames 10 and 20 at every pixel: μ = 15, σ = 5.
        let a = GrayImage::from_pixel(3, 2, Luma([10]));
        let b = GrayImage::from_pixel(3, 2, Luma([20]));
        let m = ThermalModel::train(ThermalConfig::default(), &[(&a).into(), (&b).into()]).unwrap();
        assert_eq!(m.mean()[0], 15.0);
        assert_eq!(m.sigma_at(0, 0), Some(5.0));
        // |z| > 2 ⇔ |T − 15| > 10.
        assert!(!m.is_foreground_at(0, 0, 25.0, 2.0));
        assert!(m.is_foreground_at(0, 0, 25.5, 2.0));
        assert!(m.is_foreground_at(0, 0, 4.0, 2.0));
        assert!(!m.is_foreground_joint(0, 0, 29.0));
        assert!(m.is_foreground_joint(0, 0, 30.5));
        let mut mask = Mask::new(3, 2);
        let f = GrayImage::from_fn(3, 2, |x, _| Luma([[15, 26, 31][x as usize]]));
        m.classify_with((&f).into(), 2.0, &mut mask).unwrap();
        assert_eq!(&mask.as_raw()[..3], &[0, 255, 255]);
        m.classify_joint((&f).into(), &mut mask).unwrap();
        assert_eq!(&mask.as_raw()[..3], &[0, 0, 255]);
    }

    #[test]
    fn sigma_floor_applies_to_constant_pixels() {
        let a = GrayImage::from_pixel(2, 2, Luma([100]));
        let m = ThermalModel::train(ThermalConfig::default(), &[(&a).into()]).unwrap();
        assert_eq!(m.sigma_at(1, 1), Some(SIGMA_FLOOR_8BIT));
        assert!(!m.is_foreground_at(0, 0, 101.0, 2.0));
        assert!(m.is_foreground_at(0, 0, 103.0, 2.0));
    }

    #[test]
    fn sixteen_bit_keeps_full_precision() {
        // Values that collide after a down-conversion to 8 bits (all >> 8 == 39).
        let a = Gray16Image::from_pixel(2, 1, Luma([10_000]));
        let b = Gray16Image::from_pixel(2, 1, Luma([10_010]));
        let m = ThermalModel::train(ThermalConfig::default(), &[(&a).into(), (&b).into()]).unwrap();
        assert_eq!(m.mean()[0], 10_005.0);
        assert_eq!(m.sigma_at(0, 0), Some(5.0));
        let f = Gray16Image::from_fn(2, 1, |x, _| Luma([[10_012, 10_020][x as usize]]));
        let mut mask = Mask::new(2, 1);
        let mut m2 = m.clone();
        m2.set_learning(Learning::Frozen);
        m2.apply((&f).into(), &mut mask).unwrap();
        assert_eq!(mask.as_raw(), &[0, 255]);
    }

    #[test]
    fn bad_inputs_are_typed_errors() {
        assert!(matches!(
            ThermalModel::train(ThermalConfig::default(), &[]),
            Err(Error::NotEnough { got: 0, .. })
        ));
        let a = GrayImage::new(4, 3);
        let mut m = ThermalModel::train(ThermalConfig::default(), &[(&a).into()]).unwrap();
        let mut mask = Mask::new(4, 3);
        let small = GrayImage::new(3, 3);
        let e = m.apply((&small).into(), &mut mask).unwrap_err();
        assert!(
            matches!(
                e,
                Error::SizeMismatch {
                    got_w: 3,
                    want_w: 4,
                    ..
                }
            ),
            "{e}"
        );
        let deep = Gray16Image::new(4, 3);
        let e = m.apply((&deep).into(), &mut mask).unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("16-bit") && msg.contains("8-bit"), "{msg}");
        let e = ThermalModel::train(ThermalConfig::default(), &[(&a).into(), (&deep).into()])
            .unwrap_err();
        assert!(e.to_string().contains("16-bit"), "{e}");
        let bad = ThermalConfig {
            learning_rate: 1.5,
            ..ThermalConfig::default()
        };
        assert!(ThermalModel::train(bad, &[(&a).into()]).is_err());
        assert!(m.classify_with((&a).into(), f32::NAN, &mut mask).is_err());
    }

    #[test]
    fn bytes_round_trip_and_errors() {
        let mut rng = Rng::new(3);
        let frames: Vec<GrayImage> = (0..5)
            .map(|_| noisy_u8(6, 4, 80.0, 2.0, &mut rng))
            .collect();
        let refs: Vec<ThermalFrame> = frames.iter().map(|f| f.into()).collect();
        let m = ThermalModel::train(ThermalConfig::default(), &refs).unwrap();
        let b = m.to_bytes();
        assert_eq!(ThermalModel::from_bytes(&b).unwrap(), m);
        // Truncation, wrong version, wrong magic, inconsistent size.
        for cut in [0, 3, 7, 20, b.len() - 1] {
            let e = ThermalModel::from_bytes(&b[..cut]).unwrap_err();
            assert!(matches!(e, Error::Parse { .. }), "{e}");
        }
        let mut v = b.clone();
        v[4] = 9;
        assert!(ThermalModel::from_bytes(&v)
            .unwrap_err()
            .to_string()
            .contains("version 9"));
        let mut g = b.clone();
        g[0] = b'X';
        assert!(ThermalModel::from_bytes(&g)
            .unwrap_err()
            .to_string()
            .contains("magic"));
        let mut s = b.clone();
        s[8] = 7; // width 6 -> 7
        assert!(ThermalModel::from_bytes(&s)
            .unwrap_err()
            .to_string()
            .contains("7x4"));
        let mut t = b.clone();
        t.push(0);
        assert!(ThermalModel::from_bytes(&t).is_err());
    }

    #[test]
    fn frozen_model_does_not_change_and_learning_adapts() {
        let mut rng = Rng::new(5);
        let frames: Vec<GrayImage> = (0..20)
            .map(|_| noisy_u8(8, 8, 80.0, 2.0, &mut rng))
            .collect();
        let refs: Vec<ThermalFrame> = frames.iter().map(|f| f.into()).collect();
        let mut m = ThermalModel::train(ThermalConfig::default(), &refs).unwrap();
        let mut mask = Mask::new(8, 8);
        m.set_learning(Learning::Frozen);
        let before = m.to_bytes();
        for _ in 0..10 {
            let f = noisy_u8(8, 8, 82.0, 2.0, &mut rng);
            m.apply((&f).into(), &mut mask).unwrap();
        }
        assert_eq!(m.to_bytes(), before);
        // Learning: a slow drift of +3 levels is absorbed on background pixels.
        m.set_learning(Learning::On);
        for _ in 0..1500 {
            let f = noisy_u8(8, 8, 83.0, 2.0, &mut rng);
            m.apply((&f).into(), &mut mask).unwrap();
        }
        let mean: f32 = m.mean().iter().sum::<f32>() / 64.0;
        assert!((mean - 83.0).abs() < 0.5, "mean {mean}");
    }

    #[test]
    fn noise_false_alarm_rate_matches_z_reading() {
        // With Gaussian noise σ = 3 and 100 training frames, |z| > 2 flags ≈ 4.6 % and
        // |z| > 3 ≈ 0.27 % of background pixels.
        let mut rng = Rng::new(11);
        let frames: Vec<GrayImage> = (0..100)
            .map(|_| noisy_u8(50, 40, 100.0, 3.0, &mut rng))
            .collect();
        let refs: Vec<ThermalFrame> = frames.iter().map(|f| f.into()).collect();
        let m = ThermalModel::train(ThermalConfig::default(), &refs).unwrap();
        let mut mask = Mask::new(50, 40);
        let (mut n2, mut n3, mut tot) = (0, 0, 0);
        for _ in 0..20 {
            let f = noisy_u8(50, 40, 100.0, 3.0, &mut rng);
            m.classify_with((&f).into(), 2.0, &mut mask).unwrap();
            n2 += mask.count_foreground();
            m.classify_joint((&f).into(), &mut mask).unwrap();
            n3 += mask.count_foreground();
            tot += mask.len();
        }
        let (r2, r3) = (n2 as f64 / tot as f64, n3 as f64 / tot as f64);
        assert!((0.03..0.07).contains(&r2), "rate at z>2: {r2}");
        assert!(r3 < 0.01, "rate at z>3: {r3}");
    }

    #[test]
    fn adaptation_does_not_shrink_sigma() {
        // Learning on stationary noise for 400 frames: σ stays near the truth (3) and the
        // |z| > 2 false-alarm rate stays near 4.6 % (a detection-gated update collapses σ).
        let mut rng = Rng::new(12);
        let frames: Vec<GrayImage> = (0..50)
            .map(|_| noisy_u8(40, 30, 100.0, 3.0, &mut rng))
            .collect();
        let refs: Vec<ThermalFrame> = frames.iter().map(|f| f.into()).collect();
        let mut m = ThermalModel::train(ThermalConfig::default(), &refs).unwrap();
        let mut mask = Mask::new(40, 30);
        let mut late = 0;
        for k in 0..400 {
            let f = noisy_u8(40, 30, 100.0, 3.0, &mut rng);
            m.apply((&f).into(), &mut mask).unwrap();
            if k >= 300 {
                late += mask.count_foreground();
            }
        }
        let rate = late as f64 / (100.0 * 1200.0);
        let mean_sigma: f32 = (0..30)
            .flat_map(|y| (0..40).map(move |x| (x, y)))
            .map(|(x, y)| m.sigma_at(x, y).unwrap())
            .sum::<f32>()
            / 1200.0;
        assert!((2.7..3.2).contains(&mean_sigma), "mean sigma {mean_sigma}");
        assert!((0.03..0.07).contains(&rate), "false-alarm rate {rate}");
    }

    #[test]
    fn median_training_ignores_a_passing_object() {
        // 9 frames of noise around 80; a hot object (200) covers pixel 0 in 3 of them.
        let mut rng = Rng::new(21);
        let frames: Vec<GrayImage> = (0..9)
            .map(|k| {
                let mut f = noisy_u8(4, 4, 80.0, 2.0, &mut rng);
                if k < 3 {
                    f.put_pixel(0, 0, Luma([200]));
                }
                f
            })
            .collect();
        let refs: Vec<ThermalFrame> = frames.iter().map(|f| f.into()).collect();
        let robust = ThermalModel::train_median(ThermalConfig::default(), &refs).unwrap();
        let plain = ThermalModel::train(ThermalConfig::default(), &refs).unwrap();
        assert!(
            (robust.mean()[0] - 80.0).abs() < 3.0,
            "{}",
            robust.mean()[0]
        );
        assert!(robust.sigma_at(0, 0).unwrap() < 6.0);
        assert!(plain.mean()[0] > 110.0);
        assert!(robust.is_foreground_joint(0, 0, 200.0));
        assert!(!plain.is_foreground_joint(0, 0, 200.0)); // σ inflated by the object
        assert!(matches!(
            ThermalModel::train_median(ThermalConfig::default(), &refs[..2]),
            Err(Error::NotEnough {
                needed: 3,
                got: 2,
                ..
            })
        ));
    }

    #[test]
    fn integer_fast_path_equals_eq8() {
        // The frozen apply (integer bounds) and classify_with (float eq. 8) agree, up to
        // rounding at exact ties |T − μ| = zσ (integer data makes a few of those).
        let mut rng = Rng::new(31);
        let frames: Vec<GrayImage> = (0..10)
            .map(|_| noisy_u8(64, 48, 120.0, 4.0, &mut rng))
            .collect();
        let refs: Vec<ThermalFrame> = frames.iter().map(|f| f.into()).collect();
        let mut m = ThermalModel::train(ThermalConfig::default(), &refs).unwrap();
        m.set_learning(Learning::Frozen);
        let (mut a, mut b) = (Mask::new(64, 48), Mask::new(64, 48));
        for _ in 0..10 {
            let f = noisy_u8(64, 48, 121.0, 6.0, &mut rng);
            m.apply((&f).into(), &mut a).unwrap();
            m.classify_with((&f).into(), ThermalConfig::default().z_threshold, &mut b)
                .unwrap();
            let diff = a
                .as_raw()
                .iter()
                .zip(b.as_raw())
                .filter(|(x, y)| x != y)
                .count();
            assert!(diff <= 4, "{diff} of 3072 pixels differ");
            assert!(a.count_foreground() > 100);
        }
        // 16-bit too, near the top of the range.
        let f16: Vec<Gray16Image> = (0..10)
            .map(|_| {
                Gray16Image::from_fn(20, 10, |_, _| {
                    Luma([(65_500.0 + 20.0 * rng.normal()).clamp(0.0, 65535.0) as u16])
                })
            })
            .collect();
        let refs: Vec<ThermalFrame> = f16.iter().map(|f| f.into()).collect();
        let mut m = ThermalModel::train(ThermalConfig::default(), &refs).unwrap();
        m.set_learning(Learning::Frozen);
        let (mut a, mut b) = (Mask::new(20, 10), Mask::new(20, 10));
        m.apply((&f16[0]).into(), &mut a).unwrap();
        m.classify_with((&f16[0]).into(), 2.0, &mut b).unwrap();
        assert_eq!(a, b);
    }
}
