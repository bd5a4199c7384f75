//! Chessboard target detection in colour and thermal images (calibration, paper §4).
//!
//! The paper calibrates with a heated disc; the contract also offers a heated chessboard
//! (`--target chessboard:COLSxROWS`). This module finds its `cols x rows` inner corners in
//! one image of either modality and returns them in a canonical order, so the corners of a
//! colour frame and of the simultaneous thermal frame pair index by index.
//!
//! Pipeline (our reading; the paper has no chessboard):
//! 1. Luminance. Thermal frames are often pseudo-colour palettes. [`Luminance::from_rgb`]
//!    uses Rec. 601 luma, which is monotonic along the common "ironbow" palette (checked on
//!    the Lepton 3.5 data: its 256 colours sorted by luma form one continuous chain), while
//!    the first principal component of the colours is not (blue rises then falls).
//!    [`Luminance::from_rgb_principal_component`] is there for palettes where it is.
//! 2. Small images (thermal) are upsampled by bicubic interpolation so that the corner
//!    response and the refinement window have enough samples.
//! 3. Saddle response `R = -σ⁴ det(Hessian(G_σ * I))` at several scales (coarse scales on a
//!    box-decimated image). `det` is unchanged by `I -> -I`, so polarity does not matter.
//!    Non-maximum suppression gives candidates, each checked on a ring around it (see
//!    `ring_profile`): after removing the first harmonic (a brightness gradient from uneven
//!    heating), an X-junction's ring profile is point-symmetric with four sign changes,
//!    which give its two edge directions.
//! 4. Grid recovery: from a seed, its neighbours along the two edge directions and the
//!    fourth corner of that cell define grid coordinates; the grid grows layer by layer,
//!    predicting each new position with a homography fitted to the corners found so far,
//!    up to two rows/columns beyond the board size, because the T- and L-junctions where
//!    the pattern meets the board's rim can pass the ring test. The board-sized window
//!    whose corners are most X-like (equal opposite quadrants, sampled through the grid
//!    homography) is kept; seeds are tried until the candidates are used up (or
//!    `MAX_SEEDS`) and the best-scoring complete grid wins. Gaps are filled by refining at
//!    the predicted position; the whole grid must agree with one homography.
//! 5. Sub-pixel refinement by gradient orthogonality (Förstner): at the corner `q`, every
//!    image gradient `g` at `p` near `q` satisfies `gᵀ(p - q) = 0`; `q` is the weighted least
//!    squares solution, iterated on a window re-sampled at the new `q`. A detected corner
//!    whose refinement fails (glare on foil squares) keeps its detected position. (Newton
//!    steps to the saddle of a local quadratic fit were tried: 2-3x more accurate on
//!    synthetic boards, but on the real boards, whose two bright squares differ (foil
//!    glare, uneven heating), the intensity saddle drifts 1-2 px from the edge crossing.)
//! 6. Canonical order (see [`ChessboardCorners`]).
//!
//! Measured (tests below): on the ZED 2i + Lepton 3.5 pairs every board is found in both
//! views; against that set's reference corners (OpenCV-style detector, thermal upscaled
//! 4x) the median distance is ~0.004 px in colour and ~0.17 px in thermal. Where the
//! reference differs by several pixels (19 colour corners), visual inspection puts ours
//! on the junction and the reference off it.
//!
//! Pixel convention: origin at the centre of the top-left pixel, x right, y down.

use image::{GrayImage, RgbImage, RgbaImage};
use nalgebra::{DMatrix, Matrix3, Vector3};

/// A single-channel image of `f32` values, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Luminance {
    pub width: usize,
    pub height: usize,
    pub data: Vec<f32>,
}

impl Luminance {
    /// Wraps a buffer; `data.len()` must be `width * height`.
    pub fn new(width: usize, height: usize, data: Vec<f32>) -> crate::Result<Self> {
        if data.len() != width * height {
            return Err(crate::Error::SizeMismatch {
                what: "luminance buffer".into(),
                got_w: data.len() as u32,
                got_h: 1,
                want_w: (width * height) as u32,
                want_h: 1,
            });
        }
        Ok(Luminance {
            width,
            height,
            data,
        })
    }

    pub fn from_gray(img: &GrayImage) -> Self {
        Luminance {
            width: img.width() as usize,
            height: img.height() as usize,
            data: img.as_raw().iter().map(|&v| v as f32).collect(),
        }
    }

    /// Rec. 601 luma of an RGB image.
    pub fn from_rgb(img: &RgbImage) -> Self {
        Self::from_pixels(img.width(), img.height(), img.as_raw(), 3)
    }

    /// Rec. 601 luma of an RGBA image (alpha ignored).
    pub fn from_rgba(img: &RgbaImage) -> Self {
        Self::from_pixels(img.width(), img.height(), img.as_raw(), 4)
    }

    fn from_pixels(w: u32, h: u32, raw: &[u8], ch: usize) -> Self {
        let data = raw
            .chunks_exact(ch)
            .map(|p| 0.299 * p[0] as f32 + 0.587 * p[1] as f32 + 0.114 * p[2] as f32)
            .collect();
        Luminance {
            width: w as usize,
            height: h as usize,
            data,
        }
    }

    /// Projection of the colours on their first principal component (sign chosen so that
    /// the projection increases with luma). Suits palettes whose colours lie near a line.
    pub fn from_rgb_principal_component(img: &RgbImage) -> Self {
        let raw = img.as_raw();
        let n = (raw.len() / 3).max(1) as f64;
        let mut mean = [0.0f64; 3];
        for p in raw.chunks_exact(3) {
            for c in 0..3 {
                mean[c] += p[c] as f64 / n;
            }
        }
        let mut cov = Matrix3::<f64>::zeros();
        for p in raw.chunks_exact(3) {
            let d = Vector3::new(
                p[0] as f64 - mean[0],
                p[1] as f64 - mean[1],
                p[2] as f64 - mean[2],
            );
            cov += d * d.transpose();
        }
        let eig = cov.symmetric_eigen();
        let k = eig.eigenvalues.imax();
        let mut v = eig.eigenvectors.column(k).into_owned();
        if 0.299 * v[0] + 0.587 * v[1] + 0.114 * v[2] < 0.0 {
            v = -v;
        }
        let data = raw
            .chunks_exact(3)
            .map(|p| {
                (v[0] * (p[0] as f64 - mean[0])
                    + v[1] * (p[1] as f64 - mean[1])
                    + v[2] * (p[2] as f64 - mean[2])) as f32
            })
            .collect();
        Luminance {
            width: img.width() as usize,
            height: img.height() as usize,
            data,
        }
    }

    #[inline]
    fn at(&self, x: usize, y: usize) -> f32 {
        self.data[y * self.width + x]
    }

    /// Bilinear sample with clamping at the borders.
    #[inline]
    fn bilinear(&self, x: f64, y: f64) -> f32 {
        let xm = (self.width - 1) as f64;
        let ym = (self.height - 1) as f64;
        let x = x.clamp(0.0, xm);
        let y = y.clamp(0.0, ym);
        let x0 = (x.floor() as usize).min(self.width.saturating_sub(2));
        let y0 = (y.floor() as usize).min(self.height.saturating_sub(2));
        let x1 = (x0 + 1).min(self.width - 1);
        let y1 = (y0 + 1).min(self.height - 1);
        let fx = (x - x0 as f64) as f32;
        let fy = (y - y0 as f64) as f32;
        let a = self.at(x0, y0) * (1.0 - fx) + self.at(x1, y0) * fx;
        let b = self.at(x0, y1) * (1.0 - fx) + self.at(x1, y1) * fx;
        a * (1.0 - fy) + b * fy
    }
}

/// Detection parameters. The defaults suit 640x480..1920x1080 colour frames and
/// 80x60..320x240 thermal frames with squares of at least ~5 pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct ChessboardConfig {
    /// Images whose larger side is below this are upsampled by `upsample` first.
    pub small_image_side: usize,
    /// Integer bicubic upsampling factor for small images.
    pub upsample: usize,
    /// Corner-response scales (Gaussian σ, in working pixels), tried in this order; the
    /// first scale that yields a complete grid wins.
    pub sigmas: Vec<f64>,
    /// Candidates weaker than this fraction of the strongest response are dropped.
    pub min_relative_response: f64,
    /// At most this many candidates (strongest first) per scale.
    pub max_candidates: usize,
    /// Ring radius for the X-junction check, in multiples of the level σ.
    pub ring_radius_sigmas: f64,
    /// Largest RMS ratio of the odd (non-point-symmetric) to the even part of the ring
    /// profile, after removing its first harmonic. Measured on the Lepton/ZED boards:
    /// true corners <= 0.16, rim T/L-junctions 0.08..0.3 (those are sorted out later).
    pub max_ring_asymmetry: f64,
    /// Neighbour directions must be within this angle (degrees) of a corner's edge.
    pub edge_angle_tolerance_deg: f64,
    /// A candidate is accepted at a predicted grid position within this fraction of the
    /// local grid spacing.
    pub grid_tolerance: f64,
    /// Largest allowed residual to the grid homography, as a fraction of the spacing
    /// (allows for lens distortion).
    pub max_homography_residual: f64,
    /// Half-size of the sub-pixel refinement window, in pixels, for images used at their
    /// own resolution. The window biases corners on textured or blurred boards by a few
    /// tenths of a pixel; 7 (a 15x15 window) is common practice at 720p.
    pub refine_half_window: usize,
    /// The same for upsampled (small) images, in upsampled pixels. On blurred boards the
    /// gradient-orthogonality iteration needs a window of at least ~1.75 blur σ: inside the
    /// blurred core it has spurious fixed points (synthetic boards, blur σ = 4 upsampled
    /// pixels: half-window 5 errs by up to 1 px, 7 by < 0.02 px). 7 (1.75 thermal pixels
    /// at 4x) also stays clear of neighbouring corners on boards with 5-pixel squares.
    /// (The Lepton set's reference corners were refined with 5: set 5 to reproduce them to
    /// a median 0.03 px; with 7 they are a median 0.17 px away.)
    pub refine_half_window_upsampled: usize,
    /// Refinement stops when the update is below this many working pixels.
    pub refine_epsilon: f64,
    pub refine_max_iterations: usize,
}

impl Default for ChessboardConfig {
    fn default() -> Self {
        ChessboardConfig {
            small_image_side: 400,
            upsample: 4,
            sigmas: vec![8.0, 5.0, 12.0, 3.0, 18.0],
            min_relative_response: 0.03,
            max_candidates: 300,
            ring_radius_sigmas: 2.0,
            max_ring_asymmetry: 0.25,
            edge_angle_tolerance_deg: 22.0,
            grid_tolerance: 0.3,
            max_homography_residual: 0.25,
            refine_half_window: 7,
            refine_half_window_upsampled: 7,
            refine_epsilon: 1e-3,
            refine_max_iterations: 30,
        }
    }
}

/// The `cols * rows` inner corners in canonical order: index `r * cols + c`, where `c`
/// runs along a row and `r` down the columns. Of the labelings of the detected grid that
/// keep `cols` corners per row, only those whose handedness matches the image's
/// (row direction × column direction > 0, i.e. not mirrored) are kept, and of those the one
/// whose row direction is closest to +x and column direction closest to +y is chosen. For
/// a board seen roughly upright this is row-major from the top-left corner; two cameras
/// that see the same side of the board therefore label it alike.
#[derive(Debug, Clone, PartialEq)]
pub struct ChessboardCorners {
    pub cols: usize,
    pub rows: usize,
    /// `(x, y)` in input-image pixels.
    pub points: Vec<[f64; 2]>,
    /// Scale (σ, working pixels) at which the grid was found.
    pub sigma: f64,
    /// RMS distance of the refined corners to their best-fitting homography, in pixels.
    pub homography_rms: f64,
}

/// Why no board was returned.
#[derive(Debug, Clone, PartialEq)]
pub enum ChessboardRejection {
    /// `cols` or `rows` below 2, or an image too small to hold a board.
    InvalidInput(String),
    /// No scale gave a grid; `best` is the largest number of corners assembled.
    NotFound { best: usize },
}

impl std::fmt::Display for ChessboardRejection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ChessboardRejection::InvalidInput(s) => write!(f, "invalid chessboard input: {s}"),
            ChessboardRejection::NotFound { best } => write!(
                f,
                "no complete chessboard found (largest partial grid: {best} corners)"
            ),
        }
    }
}

impl std::error::Error for ChessboardRejection {}

impl From<ChessboardRejection> for crate::Error {
    fn from(r: ChessboardRejection) -> Self {
        match r {
            ChessboardRejection::InvalidInput(why) => {
                crate::Error::invalid("chessboard input", why)
            }
            ChessboardRejection::NotFound { .. } => crate::Error::degenerate(r.to_string()),
        }
    }
}

/// Pairs the corners of one colour and one thermal detection of the same board, index by
/// index (both are in canonical order), as raw-pixel correspondences.
pub fn pair_corners(
    color: &ChessboardCorners,
    thermal: &ChessboardCorners,
) -> crate::Result<Vec<crate::geom::Correspondence>> {
    if color.cols != thermal.cols
        || color.rows != thermal.rows
        || color.points.len() != thermal.points.len()
    {
        return Err(crate::Error::invalid(
            "chessboard pair",
            format!(
                "colour board is {}x{} ({} corners), thermal {}x{} ({} corners)",
                color.cols,
                color.rows,
                color.points.len(),
                thermal.cols,
                thermal.rows,
                thermal.points.len()
            ),
        ));
    }
    Ok(color
        .points
        .iter()
        .zip(&thermal.points)
        .map(|(c, t)| crate::geom::Correspondence::new(c[0], c[1], t[0], t[1]))
        .collect())
}

/// Largest accepted `ChessboardConfig::upsample` (memory grows with its square).
pub const MAX_UPSAMPLE: usize = 8;

/// Convenience wrapper for 8-bit grey images.
pub fn detect_chessboard_gray(
    gray: &GrayImage,
    cols: usize,
    rows: usize,
    cfg: &ChessboardConfig,
) -> Result<ChessboardCorners, ChessboardRejection> {
    detect_chessboard(&Luminance::from_gray(gray), cols, rows, cfg)
}

/// Finds the `cols x rows` inner corners of a chessboard (a board of `(cols+1) x (rows+1)`
/// squares) in `img`, either polarity, and returns them in canonical order.
pub fn detect_chessboard(
    img: &Luminance,
    cols: usize,
    rows: usize,
    cfg: &ChessboardConfig,
) -> Result<ChessboardCorners, ChessboardRejection> {
    if cols < 2 || rows < 2 {
        return Err(ChessboardRejection::InvalidInput(format!(
            "board needs at least 2x2 inner corners, got {cols}x{rows}"
        )));
    }
    if img.width < 8 || img.height < 8 || img.data.len() != img.width * img.height {
        return Err(ChessboardRejection::InvalidInput(format!(
            "image {}x{} (buffer {}) is too small or inconsistent",
            img.width,
            img.height,
            img.data.len()
        )));
    }
    if img.data.iter().any(|v| !v.is_finite()) {
        return Err(ChessboardRejection::InvalidInput(
            "image has non-finite values".into(),
        ));
    }
    if cfg.upsample > MAX_UPSAMPLE {
        return Err(ChessboardRejection::InvalidInput(format!(
            "upsample factor {} exceeds {MAX_UPSAMPLE}",
            cfg.upsample
        )));
    }
    let factor = if img.width.max(img.height) < cfg.small_image_side && cfg.upsample > 1 {
        cfg.upsample
    } else {
        1
    };
    let work = if factor > 1 {
        upsample_bicubic(img, factor)
    } else {
        img.clone()
    };
    let refine_hw = if factor > 1 {
        cfg.refine_half_window_upsampled
    } else {
        cfg.refine_half_window
    };
    let mut best = 0;
    for &sigma in &cfg.sigmas {
        if !(sigma.is_finite() && sigma > 0.5) {
            continue;
        }
        let (cands, level) = candidates(&work, sigma, cfg);
        match assemble_grid(&work, &level, &cands, (cols, rows), refine_hw, cfg) {
            Ok(grid) => {
                let mut pts = Vec::with_capacity(grid.len());
                for p in &grid {
                    let f = factor as f64;
                    pts.push([(p[0] + 0.5) / f - 0.5, (p[1] + 0.5) / f - 0.5]);
                }
                let rms = homography_rms(&pts, cols, rows);
                return Ok(ChessboardCorners {
                    cols,
                    rows,
                    points: pts,
                    sigma,
                    homography_rms: rms,
                });
            }
            Err(n) => best = best.max(n),
        }
    }
    Err(ChessboardRejection::NotFound { best })
}

// ---------------------------------------------------------------------------------------
// Image operations

/// Keys cubic convolution kernel with a = -0.5 (Catmull-Rom).
fn cubic_weights(t: f64) -> [f64; 4] {
    let a = -0.5;
    let w = |x: f64| {
        let x = x.abs();
        if x <= 1.0 {
            (a + 2.0) * x * x * x - (a + 3.0) * x * x + 1.0
        } else if x < 2.0 {
            a * x * x * x - 5.0 * a * x * x + 8.0 * a * x - 4.0 * a
        } else {
            0.0
        }
    };
    [w(1.0 + t), w(t), w(1.0 - t), w(2.0 - t)]
}

/// Upsamples by an integer factor; output pixel `X` samples input `x = (X + 0.5)/f - 0.5`
/// (pixel centres aligned), borders clamped.
fn upsample_bicubic(img: &Luminance, f: usize) -> Luminance {
    let (w, h) = (img.width, img.height);
    let (ow, oh) = (w * f, h * f);
    // Per-output-coordinate taps, shared by all rows / columns.
    let taps = |n: usize, on: usize| -> Vec<([usize; 4], [f64; 4])> {
        (0..on)
            .map(|o| {
                let x = (o as f64 + 0.5) / f as f64 - 0.5;
                let x0 = x.floor();
                let wts = cubic_weights(x - x0);
                let mut idx = [0usize; 4];
                for (k, i) in idx.iter_mut().enumerate() {
                    *i = (x0 as i64 - 1 + k as i64).clamp(0, n as i64 - 1) as usize;
                }
                (idx, wts)
            })
            .collect()
    };
    let tx = taps(w, ow);
    let ty = taps(h, oh);
    // Horizontal pass.
    let mut tmp = vec![0f32; ow * h];
    for y in 0..h {
        let row = &img.data[y * w..(y + 1) * w];
        for (x, (idx, wt)) in tx.iter().enumerate() {
            let mut s = 0.0;
            for k in 0..4 {
                s += wt[k] * row[idx[k]] as f64;
            }
            tmp[y * ow + x] = s as f32;
        }
    }
    let mut out = vec![0f32; ow * oh];
    for (y, (idx, wt)) in ty.iter().enumerate() {
        for x in 0..ow {
            let mut s = 0.0;
            for k in 0..4 {
                s += wt[k] * tmp[idx[k] * ow + x] as f64;
            }
            out[y * ow + x] = s as f32;
        }
    }
    Luminance {
        width: ow,
        height: oh,
        data: out,
    }
}

/// Box-average decimation by `d`; level pixel `u` is centred on input `u*d + (d-1)/2`.
fn decimate(img: &Luminance, d: usize) -> Luminance {
    let (w, h) = (img.width / d, img.height / d);
    let mut out = vec![0f32; w * h];
    let norm = 1.0 / (d * d) as f32;
    for y in 0..h {
        for x in 0..w {
            let mut s = 0.0;
            for yy in 0..d {
                let r = &img.data[(y * d + yy) * img.width + x * d..];
                s += r[..d].iter().sum::<f32>();
            }
            out[y * w + x] = s * norm;
        }
    }
    Luminance {
        width: w,
        height: h,
        data: out,
    }
}

fn gaussian_blur(img: &Luminance, sigma: f64) -> Luminance {
    let r = (3.0 * sigma).ceil().max(1.0) as i64;
    let k: Vec<f32> = (-r..=r)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp() as f32)
        .collect();
    let s: f32 = k.iter().sum();
    let k: Vec<f32> = k.iter().map(|v| v / s).collect();
    let (w, h) = (img.width as i64, img.height as i64);
    let mut tmp = vec![0f32; img.data.len()];
    for y in 0..h {
        let row = &img.data[(y * w) as usize..((y + 1) * w) as usize];
        for x in 0..w {
            let mut acc = 0.0;
            if x >= r && x + r < w {
                // Interior: no clamping (the hot loop).
                let win = &row[(x - r) as usize..=(x + r) as usize];
                for (kv, v) in k.iter().zip(win) {
                    acc += kv * v;
                }
            } else {
                for (j, kv) in k.iter().enumerate() {
                    let xx = (x + j as i64 - r).clamp(0, w - 1) as usize;
                    acc += kv * row[xx];
                }
            }
            tmp[(y * w + x) as usize] = acc;
        }
    }
    let mut out = vec![0f32; img.data.len()];
    for y in 0..h {
        for (j, kv) in k.iter().enumerate() {
            let yy = (y + j as i64 - r).clamp(0, h - 1) as usize;
            let src = &tmp[yy * w as usize..(yy + 1) * w as usize];
            let dst = &mut out[(y * w) as usize..((y + 1) * w) as usize];
            for (d, s) in dst.iter_mut().zip(src) {
                *d += kv * s;
            }
        }
    }
    Luminance {
        width: img.width,
        height: img.height,
        data: out,
    }
}

// ---------------------------------------------------------------------------------------
// Candidates

#[derive(Debug, Clone, Copy)]
struct Candidate {
    /// Position in working pixels.
    p: [f64; 2],
    /// Two edge directions (unit vectors, each up to sign).
    e: [[f64; 2]; 2],
}

/// The smoothed, possibly decimated image the candidates were found on.
struct Level {
    l: Luminance,
    /// Decimation factor: level pixel `u` is centred on working pixel `u*d + (d-1)/2`.
    d: usize,
}

impl Level {
    /// Level image value at working-pixel position `p`.
    fn sample(&self, p: [f64; 2]) -> f32 {
        let d = self.d as f64;
        self.l
            .bilinear((p[0] - (d - 1.0) / 2.0) / d, (p[1] - (d - 1.0) / 2.0) / d)
    }
}

/// Saddle candidates at scale `sigma` (working pixels), validated by the ring test.
fn candidates(work: &Luminance, sigma: f64, cfg: &ChessboardConfig) -> (Vec<Candidate>, Level) {
    // Decimate so that the level σ stays >= ~2.5 pixels: cheap and still well sampled.
    let mut d = 1usize;
    while sigma / (2 * d) as f64 >= 2.5 && work.width / (2 * d) >= 16 && work.height / (2 * d) >= 16
    {
        d *= 2;
    }
    let level = if d > 1 {
        decimate(work, d)
    } else {
        work.clone()
    };
    // A d-box adds variance (d²-1)/12 input pixels², i.e. about 1/12 level pixels².
    let ls = ((sigma / d as f64).powi(2) - if d > 1 { 1.0 / 12.0 } else { 0.0 }).sqrt();
    let l = gaussian_blur(&level, ls);
    let (w, h) = (l.width, l.height);
    let mut resp = vec![0f32; w * h];
    let s4 = (ls * ls * ls * ls) as f32;
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            let c = l.at(x, y);
            let lxx = l.at(x + 1, y) - 2.0 * c + l.at(x - 1, y);
            let lyy = l.at(x, y + 1) - 2.0 * c + l.at(x, y - 1);
            let lxy = 0.25
                * (l.at(x + 1, y + 1) - l.at(x + 1, y - 1) - l.at(x - 1, y + 1)
                    + l.at(x - 1, y - 1));
            resp[y * w + x] = -(lxx * lyy - lxy * lxy) * s4;
        }
    }
    let ring_r = cfg.ring_radius_sigmas * ls;
    let max = resp.iter().cloned().fold(0.0f32, f32::max);
    if max <= 0.0 {
        return (Vec::new(), Level { l, d });
    }
    let thr = max * cfg.min_relative_response as f32;
    let nr = (ls.round() as usize).max(2);
    let margin = nr + 1;
    let mut peaks: Vec<(f32, usize, usize)> = Vec::new();
    if w <= 2 * margin || h <= 2 * margin {
        return (Vec::new(), Level { l, d });
    }
    for y in margin..h - margin {
        for x in margin..w - margin {
            let v = resp[y * w + x];
            if v < thr {
                continue;
            }
            let mut is_max = true;
            'nb: for yy in y - nr..=y + nr {
                for xx in x - nr..=x + nr {
                    let u = resp[yy * w + xx];
                    if u > v || (u == v && (yy, xx) < (y, x)) {
                        is_max = false;
                        break 'nb;
                    }
                }
            }
            if is_max {
                peaks.push((v, x, y));
            }
        }
    }
    peaks.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut out = Vec::new();
    // Strongest first: seeds are tried in this order.
    for &(_, x, y) in &peaks {
        if out.len() >= cfg.max_candidates {
            break;
        }
        // Quadratic peak interpolation of the response.
        let f = |xx: usize, yy: usize| resp[yy * w + xx] as f64;
        let dx = 0.5 * (f(x + 1, y) - f(x - 1, y));
        let dy = 0.5 * (f(x, y + 1) - f(x, y - 1));
        let dxx = f(x + 1, y) - 2.0 * f(x, y) + f(x - 1, y);
        let dyy = f(x, y + 1) - 2.0 * f(x, y) + f(x, y - 1);
        let ox = if dxx < 0.0 {
            (-dx / dxx).clamp(-0.5, 0.5)
        } else {
            0.0
        };
        let oy = if dyy < 0.0 {
            (-dy / dyy).clamp(-0.5, 0.5)
        } else {
            0.0
        };
        let pl = [x as f64 + ox, y as f64 + oy];
        let (ratio, Some(e)) = ring_profile(&l, pl, ring_r) else {
            continue;
        };
        if ratio > cfg.max_ring_asymmetry {
            continue;
        }
        let dd = d as f64;
        out.push(Candidate {
            p: [pl[0] * dd + (dd - 1.0) / 2.0, pl[1] * dd + (dd - 1.0) / 2.0],
            e,
        });
    }
    (out, Level { l, d })
}

/// X-junction test on a ring of radius `r` around `p`. The ring profile of an X-junction
/// seen under any affine view is point-symmetric (only even harmonics), with four sign
/// changes; a smooth brightness gradient across the ring (uneven heating) adds only a
/// first harmonic, which is removed first. What remains odd — large at the L-junctions on
/// the board's rim — must stay below `max_asym` times the even part (RMS ratio).
/// Returns that ratio and, when there are four sign changes, the two edge directions.
fn ring_profile(l: &Luminance, p: [f64; 2], r: f64) -> (f64, Option<[[f64; 2]; 2]>) {
    const N: usize = 48;
    let step = std::f64::consts::TAU / N as f64;
    let mut v = [0f64; N];
    for (k, vk) in v.iter_mut().enumerate() {
        let a = k as f64 * step;
        *vk = l.bilinear(p[0] + r * a.cos(), p[1] + r * a.sin()) as f64;
    }
    // Remove the mean and the first harmonic.
    let mean = v.iter().sum::<f64>() / N as f64;
    let (mut c, mut s) = (0.0, 0.0);
    for (k, vk) in v.iter().enumerate() {
        let a = k as f64 * step;
        c += (vk - mean) * a.cos();
        s += (vk - mean) * a.sin();
    }
    c *= 2.0 / N as f64;
    s *= 2.0 / N as f64;
    for (k, vk) in v.iter_mut().enumerate() {
        let a = k as f64 * step;
        *vk -= mean + c * a.cos() + s * a.sin();
    }
    let (mut even, mut odd) = (0.0, 0.0);
    for k in 0..N / 2 {
        even += (0.5 * (v[k] + v[k + N / 2])).powi(2);
        odd += (0.5 * (v[k] - v[k + N / 2])).powi(2);
    }
    if even <= 1e-9 {
        return (1.0, None);
    }
    let ratio = (odd / even).sqrt();
    // Sign changes, with the crossing angle interpolated.
    let mut cross = Vec::new();
    for k in 0..N {
        let a = v[k];
        let b = v[(k + 1) % N];
        if (a >= 0.0) != (b >= 0.0) {
            let t = a / (a - b);
            cross.push((k as f64 + t) * step);
        }
    }
    if cross.len() != 4 {
        return (ratio, None);
    }
    // Opposite crossings describe the same edge; average them as doubled angles.
    let edge = |a: f64, b: f64| {
        let (s, c) = (
            (2.0 * a).sin() + (2.0 * b).sin(),
            (2.0 * a).cos() + (2.0 * b).cos(),
        );
        let t = 0.5 * s.atan2(c);
        [t.cos(), t.sin()]
    };
    (
        ratio,
        Some([edge(cross[0], cross[2]), edge(cross[1], cross[3])]),
    )
}

// ---------------------------------------------------------------------------------------
// Grid recovery

/// Normalised DLT homography from grid coordinates to image points (>= 4 pairs).
fn fit_homography(src: &[[f64; 2]], dst: &[[f64; 2]]) -> Option<Matrix3<f64>> {
    let n = src.len();
    if n < 4 || dst.len() != n {
        return None;
    }
    let norm = |pts: &[[f64; 2]]| {
        let (mut cx, mut cy) = (0.0, 0.0);
        for p in pts {
            cx += p[0];
            cy += p[1];
        }
        cx /= n as f64;
        cy /= n as f64;
        let mut s = 0.0;
        for p in pts {
            s += ((p[0] - cx).powi(2) + (p[1] - cy).powi(2)).sqrt();
        }
        let s = if s > 0.0 {
            std::f64::consts::SQRT_2 * n as f64 / s
        } else {
            1.0
        };
        Matrix3::new(s, 0.0, -s * cx, 0.0, s, -s * cy, 0.0, 0.0, 1.0)
    };
    let ts = norm(src);
    let td = norm(dst);
    let rows = (2 * n).max(9);
    let mut a = DMatrix::<f64>::zeros(rows, 9);
    for i in 0..n {
        let s = ts * Vector3::new(src[i][0], src[i][1], 1.0);
        let d = td * Vector3::new(dst[i][0], dst[i][1], 1.0);
        let (x, y) = (s[0], s[1]);
        let (u, v) = (d[0], d[1]);
        let r = 2 * i;
        a.row_mut(r)
            .copy_from_slice(&[-x, -y, -1.0, 0.0, 0.0, 0.0, u * x, u * y, u]);
        a.row_mut(r + 1)
            .copy_from_slice(&[0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v]);
    }
    let svd = a.svd(false, true);
    let vt = svd.v_t?;
    let k = svd.singular_values.imin();
    let h = vt.row(k);
    let hm = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    let m = td.try_inverse()? * hm * ts;
    if !m.iter().all(|v| v.is_finite()) {
        return None;
    }
    Some(m)
}

fn apply_h(h: &Matrix3<f64>, p: [f64; 2]) -> Option<[f64; 2]> {
    let v = h * Vector3::new(p[0], p[1], 1.0);
    if v[2].abs() < 1e-12 {
        return None;
    }
    Some([v[0] / v[2], v[1] / v[2]])
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

fn homography_rms(pts: &[[f64; 2]], cols: usize, rows: usize) -> f64 {
    let src: Vec<[f64; 2]> = (0..rows)
        .flat_map(|r| (0..cols).map(move |c| [c as f64, r as f64]))
        .collect();
    let Some(h) = fit_homography(&src, pts) else {
        return f64::INFINITY;
    };
    let mut s = 0.0;
    for (g, p) in src.iter().zip(pts) {
        match apply_h(&h, *g) {
            Some(q) => s += dist(q, *p).powi(2),
            None => return f64::INFINITY,
        }
    }
    (s / pts.len() as f64).sqrt()
}

/// Tries seeds (strongest first) until a complete grid is found. On failure returns the
/// largest partial grid size.
fn assemble_grid(
    work: &Luminance,
    level: &Level,
    cands: &[Candidate],
    (cols, rows): (usize, usize),
    refine_hw: usize,
    cfg: &ChessboardConfig,
) -> Result<Vec<[f64; 2]>, usize> {
    let mut best = 0;
    let cos_tol = cfg.edge_angle_tolerance_deg.to_radians().cos();
    let mut tried_seeds = 0;
    // Candidates already absorbed by a grown grid would only grow the same grid again.
    let mut absorbed = vec![false; cands.len()];
    let mut found: Option<(f64, Vec<[f64; 2]>)> = None;
    for (si, seed) in cands.iter().enumerate() {
        if tried_seeds >= MAX_SEEDS {
            break;
        }
        if absorbed[si] {
            continue;
        }
        let Some(cell) = seed_cell(cands, si, seed, cos_tol, cfg.grid_tolerance) else {
            continue;
        };
        tried_seeds += 1;
        let (grid, n, members) = grow(level, cands, cell, cols, rows, cfg);
        for k in members {
            absorbed[k] = true;
        }
        best = best.max(n);
        if let Some(g) = grid {
            if let Some(done) = finish(work, &g, (cols, rows), refine_hw, cfg) {
                if found.as_ref().is_none_or(|(s, _)| g.score > *s) {
                    found = Some((g.score, done));
                }
            }
        }
    }
    found.map(|f| f.1).ok_or(best)
}

/// Seeds tried per scale (strongest candidates first).
const MAX_SEEDS: usize = 40;

/// A grown grid cut to the board's size.
struct Grown {
    map: GridMap,
    na: usize,
    nb: usize,
    /// Mean X-likeness of the window's corners (see `grow`).
    score: f64,
}

/// A seed, its neighbours along each edge and the cell's fourth corner: indices for grid
/// positions (0,0), (1,0), (0,1), (1,1).
fn seed_cell(
    cands: &[Candidate],
    si: usize,
    seed: &Candidate,
    cos_tol: f64,
    tol: f64,
) -> Option<[usize; 4]> {
    let along = |e: [f64; 2]| -> Option<usize> {
        let mut best: Option<(f64, usize)> = None;
        for (j, c) in cands.iter().enumerate() {
            if j == si {
                continue;
            }
            let d = [c.p[0] - seed.p[0], c.p[1] - seed.p[1]];
            let n = (d[0] * d[0] + d[1] * d[1]).sqrt();
            if n < 3.0 {
                continue;
            }
            let cosang = (d[0] * e[0] + d[1] * e[1]) / n;
            if cosang < cos_tol {
                continue;
            }
            // The neighbour must also have an edge along the connecting line.
            let ok =
                c.e.iter()
                    .any(|f| ((d[0] * f[0] + d[1] * f[1]) / n).abs() >= cos_tol);
            if ok && best.is_none_or(|(bn, _)| n < bn) {
                best = Some((n, j));
            }
        }
        best.map(|b| b.1)
    };
    let a = along(seed.e[0]).or_else(|| along([-seed.e[0][0], -seed.e[0][1]]))?;
    let b = along(seed.e[1]).or_else(|| along([-seed.e[1][0], -seed.e[1][1]]))?;
    let pa = cands[a].p;
    let pb = cands[b].p;
    let pred = [pa[0] + pb[0] - seed.p[0], pa[1] + pb[1] - seed.p[1]];
    let sp = dist(pa, seed.p).min(dist(pb, seed.p));
    let mut best: Option<(f64, usize)> = None;
    for (j, c) in cands.iter().enumerate() {
        let dd = dist(c.p, pred);
        if j != si && j != a && j != b && dd < tol * sp && best.is_none_or(|(bd, _)| dd < bd) {
            best = Some((dd, j));
        }
    }
    Some([si, a, b, best?.1])
}

type GridMap = std::collections::HashMap<(i64, i64), [f64; 2]>;

/// Grows the grid from a seed cell. Returns the points keyed by grid coordinates when the
/// extent reaches the board size, and the number of corners assembled.
fn grow(
    level: &Level,
    cands: &[Candidate],
    cell: [usize; 4],
    cols: usize,
    rows: usize,
    cfg: &ChessboardConfig,
) -> (Option<Grown>, usize, Vec<usize>) {
    let mut map: std::collections::HashMap<(i64, i64), usize> = Default::default();
    let mut used = vec![false; cands.len()];
    for (k, &idx) in cell.iter().enumerate() {
        map.insert(((k % 2) as i64, (k / 2) as i64), idx);
        used[idx] = true;
    }
    // Grow up to MARGIN beyond the board in each direction: corner-like junctions on the
    // board's rim may join the grid, and the best-supported window is chosen afterwards.
    const MARGIN: i64 = 2;
    let big = cols.max(rows) as i64 + MARGIN;
    let small = cols.min(rows) as i64 + MARGIN;
    let fits = |i0: i64, i1: i64, j0: i64, j1: i64| {
        let (a, b) = (i1 - i0 + 1, j1 - j0 + 1);
        (a <= big && b <= big) && (a.min(b) <= small)
    };
    loop {
        let src: Vec<[f64; 2]> = map.keys().map(|&(i, j)| [i as f64, j as f64]).collect();
        let dst: Vec<[f64; 2]> = map.values().map(|&k| cands[k].p).collect();
        let Some(h) = fit_homography(&src, &dst) else {
            break;
        };
        let (i0, i1, j0, j1) = extent(map.keys());
        let mut frontier: Vec<(i64, i64)> = Vec::new();
        for &(i, j) in map.keys() {
            for (di, dj) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
                let q = (i + di, j + dj);
                if map.contains_key(&q) || frontier.contains(&q) {
                    continue;
                }
                if fits(i0.min(q.0), i1.max(q.0), j0.min(q.1), j1.max(q.1)) {
                    frontier.push(q);
                }
            }
        }
        frontier.sort();
        let mut added = Vec::new();
        for q in frontier {
            let g = [q.0 as f64, q.1 as f64];
            let (Some(p), Some(pi), Some(pj)) = (
                apply_h(&h, g),
                apply_h(&h, [g[0] + 1.0, g[1]]),
                apply_h(&h, [g[0], g[1] + 1.0]),
            ) else {
                continue;
            };
            let sp = dist(p, pi).min(dist(p, pj));
            let mut best: Option<(f64, usize)> = None;
            for (k, c) in cands.iter().enumerate() {
                let dd = dist(c.p, p);
                if !used[k] && dd < cfg.grid_tolerance * sp && best.is_none_or(|(bd, _)| dd < bd) {
                    best = Some((dd, k));
                }
            }
            if let Some((_, k)) = best {
                added.push((q, k));
            }
        }
        // Accept new points only if the extent still fits (several may be added per pass).
        let mut any = false;
        for (q, k) in added {
            if used[k] || map.contains_key(&q) {
                continue;
            }
            let (a0, a1, b0, b1) = extent(map.keys());
            if fits(a0.min(q.0), a1.max(q.0), b0.min(q.1), b1.max(q.1)) {
                map.insert(q, k);
                used[k] = true;
                any = true;
            }
        }
        if !any {
            break;
        }
    }
    let n = map.len();
    let members: Vec<usize> = map.values().copied().collect();
    let (i0, i1, j0, j1) = extent(map.keys());
    // Best window of the board's size: the one whose corners are most X-like. At grid
    // position (i, j) the four squares around it are sampled at (i ± D, j ± D) through the
    // grid homography; an X-junction has equal opposite squares and a large contrast
    // between the two pairs, while the T- and L-junctions where the pattern meets the
    // board's rim do not. This geometric test (unlike the ring test) is blind to the
    // junction's exact shape and so also works at corners that were never candidates.
    let src: Vec<[f64; 2]> = map.keys().map(|&(i, j)| [i as f64, j as f64]).collect();
    let dst: Vec<[f64; 2]> = map.values().map(|&k| cands[k].p).collect();
    let Some(h) = fit_homography(&src, &dst) else {
        return (None, n, members);
    };
    const D_SAMPLES: [f64; 3] = [0.15, 0.3, 0.45];
    let mut x_cache: std::collections::HashMap<(i64, i64), f64> = Default::default();
    let mut xness = |i: i64, j: i64| -> f64 {
        *x_cache.entry((i, j)).or_insert_with(|| {
            let (gi, gj) = (i as f64, j as f64);
            let mut q = [0.0f64; 4];
            for (k, (su, sv)) in [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)]
                .iter()
                .enumerate()
            {
                // Average over the quadrant's middle to smooth out texture (foil).
                for du in D_SAMPLES {
                    for dv in D_SAMPLES {
                        match apply_h(&h, [gi + su * du, gj + sv * dv]) {
                            Some(p) => q[k] += level.sample(p) as f64,
                            None => return 0.0,
                        }
                    }
                }
            }
            let pair = ((q[0] + q[2]) - (q[1] + q[3])).abs();
            let den = (q[0] - q[2]).abs() + (q[1] - q[3]).abs() + pair;
            if den > 0.0 {
                pair / den
            } else {
                0.0
            }
        })
    };
    // ((score, corners found), window origin i, j, window size a, b)
    type Window = ((f64, usize), i64, i64, i64, i64);
    let mut best: Option<Window> = None;
    for (a, b) in [(cols as i64, rows as i64), (rows as i64, cols as i64)] {
        // One step beyond the found extent too: a rim row of corners may have been
        // found where a true row was missed entirely.
        for wi in (i0 - 1)..=(i1 - a + 2) {
            for wj in (j0 - 1)..=(j1 - b + 2) {
                let mut cnt = 0;
                let mut sum = 0.0;
                for i in wi..wi + a {
                    for j in wj..wj + b {
                        cnt += map.contains_key(&(i, j)) as usize;
                        sum += xness(i, j);
                    }
                }
                let score = sum / (a * b) as f64;
                if best.as_ref().is_none_or(|(bk, ..)| score > bk.0) {
                    best = Some(((score, cnt), wi, wj, a, b));
                }
            }
        }
    }
    let Some(((score, cnt), wi, wj, a, b)) = best else {
        return (None, n, members);
    };
    if cnt * 10 < cols * rows * 7 {
        return (None, cnt, members);
    }
    let out = map
        .into_iter()
        .filter(|&((i, j), _)| i >= wi && i < wi + a && j >= wj && j < wj + b)
        .map(|((i, j), k)| ((i - wi, j - wj), cands[k].p))
        .collect();
    let grown = Grown {
        map: out,
        na: a as usize,
        nb: b as usize,
        score,
    };
    (Some(grown), cnt, members)
}

fn extent<'a>(keys: impl Iterator<Item = &'a (i64, i64)>) -> (i64, i64, i64, i64) {
    let (mut i0, mut i1, mut j0, mut j1) = (i64::MAX, i64::MIN, i64::MAX, i64::MIN);
    for &(i, j) in keys {
        i0 = i0.min(i);
        i1 = i1.max(i);
        j0 = j0.min(j);
        j1 = j1.max(j);
    }
    (i0, i1, j0, j1)
}

/// Fills gaps, refines every corner, checks the grid against one homography, and orders
/// the corners canonically.
fn finish(
    work: &Luminance,
    grown: &Grown,
    (cols, rows): (usize, usize),
    refine_hw: usize,
    cfg: &ChessboardConfig,
) -> Option<Vec<[f64; 2]>> {
    let (grid, na, nb) = (&grown.map, grown.na, grown.nb);
    let src: Vec<[f64; 2]> = grid.keys().map(|&(i, j)| [i as f64, j as f64]).collect();
    let dst: Vec<[f64; 2]> = grid.values().copied().collect();
    let h = fit_homography(&src, &dst)?;
    let mut pts = vec![[0.0; 2]; na * nb];
    for j in 0..nb {
        for i in 0..na {
            let g = [i as f64, j as f64];
            let p0 = match grid.get(&(i as i64, j as i64)) {
                Some(p) => *p,
                None => apply_h(&h, g)?,
            };
            let sp = dist(apply_h(&h, g)?, apply_h(&h, [g[0] + 1.0, g[1]])?)
                .min(dist(apply_h(&h, g)?, apply_h(&h, [g[0], g[1] + 1.0])?));
            // The window must not reach the neighbouring corners.
            let hw = (refine_hw as f64).min(0.45 * sp).floor().max(2.0) as usize;
            let detected = grid.contains_key(&(i as i64, j as i64));
            // A corner whose refinement fails (glare, texture) keeps its detected
            // position; an undetected one sinks the grid.
            let p = match refine_corner(work, p0, hw, cfg) {
                Some(p) if dist(p, p0) <= cfg.grid_tolerance * sp => p,
                _ if detected => p0,
                _ => {
                    return None;
                }
            };
            pts[j * na + i] = p;
        }
    }
    // Projective consistency of the whole grid.
    let src: Vec<[f64; 2]> = (0..nb)
        .flat_map(|j| (0..na).map(move |i| [i as f64, j as f64]))
        .collect();
    let h = fit_homography(&src, &pts)?;
    for (g, p) in src.iter().zip(&pts) {
        let q = apply_h(&h, *g)?;
        let sp = dist(q, apply_h(&h, [g[0] + 1.0, g[1]])?)
            .min(dist(q, apply_h(&h, [g[0], g[1] + 1.0])?));
        if dist(q, *p) > cfg.max_homography_residual * sp {
            return None;
        }
    }
    Some(canonical_order(&pts, na, nb, cols, rows))
}

/// Orders an `na x nb` grid (index `j * na + i`) as `cols x rows` (see [`ChessboardCorners`]).
fn canonical_order(
    pts: &[[f64; 2]],
    na: usize,
    nb: usize,
    cols: usize,
    rows: usize,
) -> Vec<[f64; 2]> {
    let mut best: Option<(f64, Vec<[f64; 2]>)> = None;
    for transpose in [false, true] {
        let (a, b) = if transpose { (nb, na) } else { (na, nb) };
        if a != cols || b != rows {
            continue;
        }
        for flip_c in [false, true] {
            for flip_r in [false, true] {
                let lab: Vec<[f64; 2]> = (0..rows)
                    .flat_map(|r| (0..cols).map(move |c| (c, r)))
                    .map(|(c, r)| {
                        let c = if flip_c { cols - 1 - c } else { c };
                        let r = if flip_r { rows - 1 - r } else { r };
                        let (i, j) = if transpose { (r, c) } else { (c, r) };
                        pts[j * na + i]
                    })
                    .collect();
                let (mut u, mut v) = ([0.0; 2], [0.0; 2]);
                for r in 0..rows {
                    let (p, q) = (lab[r * cols], lab[r * cols + cols - 1]);
                    u = [u[0] + q[0] - p[0], u[1] + q[1] - p[1]];
                }
                for c in 0..cols {
                    let (p, q) = (lab[c], lab[(rows - 1) * cols + c]);
                    v = [v[0] + q[0] - p[0], v[1] + q[1] - p[1]];
                }
                if u[0] * v[1] - u[1] * v[0] <= 0.0 {
                    continue; // mirrored labeling
                }
                let nu = (u[0] * u[0] + u[1] * u[1]).sqrt().max(1e-12);
                let nv = (v[0] * v[0] + v[1] * v[1]).sqrt().max(1e-12);
                let score = u[0] / nu + v[1] / nv;
                if best.as_ref().is_none_or(|(s, _)| score > *s) {
                    best = Some((score, lab));
                }
            }
        }
    }
    best.map(|b| b.1).unwrap_or_default()
}

/// Gradient-orthogonality sub-pixel refinement around `p0` with a Gaussian-weighted
/// window of half-size `hw`, re-sampled (bilinearly) at each iterate.
fn refine_corner(
    img: &Luminance,
    p0: [f64; 2],
    hw: usize,
    cfg: &ChessboardConfig,
) -> Option<[f64; 2]> {
    let hwi = hw as i64;
    let s2 = (hw * hw) as f64;
    let mut q = p0;
    for _ in 0..cfg.refine_max_iterations.max(1) {
        let (mut a11, mut a12, mut a22, mut b1, mut b2) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for dy in -hwi..=hwi {
            for dx in -hwi..=hwi {
                let (x, y) = (q[0] + dx as f64, q[1] + dy as f64);
                let gx = 0.5 * (img.bilinear(x + 1.0, y) - img.bilinear(x - 1.0, y)) as f64;
                let gy = 0.5 * (img.bilinear(x, y + 1.0) - img.bilinear(x, y - 1.0)) as f64;
                let w = (-((dx * dx + dy * dy) as f64) / s2).exp();
                let (gxx, gxy, gyy) = (w * gx * gx, w * gx * gy, w * gy * gy);
                a11 += gxx;
                a12 += gxy;
                a22 += gyy;
                b1 += gxx * x + gxy * y;
                b2 += gxy * x + gyy * y;
            }
        }
        let det = a11 * a22 - a12 * a12;
        // Singular (flat or single-edge window) or non-finite: no corner here.
        if det.is_nan() || det.abs() <= 1e-9 * (a11 + a22).powi(2) || det == 0.0 {
            return None;
        }
        let nq = [(a22 * b1 - a12 * b2) / det, (a11 * b2 - a12 * b1) / det];
        let step = dist(nq, q);
        q = nq;
        if dist(q, p0) > hw as f64 {
            return None;
        }
        if step < cfg.refine_epsilon {
            break;
        }
    }
    Some(q)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use std::collections::BTreeMap;

    const DATA: &str = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../shared/data/zed-lepton"
    );

    fn median(mut v: Vec<f64>) -> f64 {
        if v.is_empty() {
            return f64::NAN;
        }
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    }

    type Reference = BTreeMap<String, Vec<[f64; 4]>>;

    fn read_reference(path: &str) -> Reference {
        let text = std::fs::read_to_string(path).expect("corners.csv readable");
        let mut out: Reference = BTreeMap::new();
        for line in text.lines().skip(1) {
            let f: Vec<&str> = line.split(',').collect();
            let v: Vec<f64> = f[2..6].iter().map(|s| s.parse().expect("number")).collect();
            out.entry(f[0].to_string())
                .or_default()
                .push([v[0], v[1], v[2], v[3]]);
        }
        out
    }

    /// A rendered board: `(cols+1) x (rows+1)` unit squares with a bright margin, mapped
    /// into a `w x h` image by `h` (board units -> pixels), 4x4 supersampled, blurred,
    /// with noise. Returns the image (0..255 range) and the true inner corners in
    /// board row-major order.
    struct Render {
        w: usize,
        h: usize,
        cols: usize,
        rows: usize,
        blur: f64,
        noise: f64,
        invert: bool,
    }

    impl Render {
        fn draw(&self, quad: [[f64; 2]; 4], rng: &mut Rng) -> (Luminance, Vec<[f64; 2]>) {
            let (bw, bh) = ((self.cols + 1) as f64, (self.rows + 1) as f64);
            let src = [[0.0, 0.0], [bw, 0.0], [bw, bh], [0.0, bh]];
            let hm = fit_homography(&src, &quad).expect("homography");
            let inv = hm.try_inverse().expect("invertible");
            let mut data = vec![0f32; self.w * self.h];
            const SS: usize = 8;
            for y in 0..self.h {
                for x in 0..self.w {
                    let mut acc = 0.0;
                    for sy in 0..SS {
                        for sx in 0..SS {
                            let px = x as f64 + (sx as f64 + 0.5) / SS as f64 - 0.5;
                            let py = y as f64 + (sy as f64 + 0.5) / SS as f64 - 0.5;
                            let b = apply_h(&inv, [px, py]).unwrap_or([-9.0, -9.0]);
                            let margin = 0.6;
                            let v = if b[0] >= 0.0 && b[0] < bw && b[1] >= 0.0 && b[1] < bh {
                                ((b[0].floor() + b[1].floor()) as i64 % 2 == 0) as u8 as f64 * 0.8
                                    + 0.1
                            } else if b[0] > -margin
                                && b[0] < bw + margin
                                && b[1] > -margin
                                && b[1] < bh + margin
                            {
                                0.9
                            } else {
                                0.45
                            };
                            acc += v;
                        }
                    }
                    let v = acc / (SS * SS) as f64;
                    data[y * self.w + x] = if self.invert { 1.0 - v } else { v } as f32;
                }
            }
            let mut img = Luminance::new(self.w, self.h, data).expect("size");
            if self.blur > 0.0 {
                img = gaussian_blur(&img, self.blur);
            }
            for v in img.data.iter_mut() {
                *v = (*v as f64 * 255.0 + self.noise * rng.normal()) as f32;
            }
            let truth = (1..=self.rows)
                .flat_map(|r| (1..=self.cols).map(move |c| [c as f64, r as f64]))
                .map(|g| apply_h(&hm, g).expect("finite"))
                .collect();
            (img, truth)
        }
    }

    /// A random perspective quad around `centre` with half-sizes `sx`, `sy`, rotated by
    /// up to `max_rot` radians.
    fn random_quad(
        rng: &mut Rng,
        centre: [f64; 2],
        sx: f64,
        sy: f64,
        max_rot: f64,
    ) -> [[f64; 2]; 4] {
        let rot = rng.range(-max_rot, max_rot);
        let (c, s) = (rot.cos(), rot.sin());
        let base = [[-sx, -sy], [sx, -sy], [sx, sy], [-sx, sy]];
        let mut q = [[0.0; 2]; 4];
        for (k, b) in base.iter().enumerate() {
            // Up to 12 % of the size in perspective jitter per corner.
            let j = [
                b[0] + rng.range(-0.12, 0.12) * sx,
                b[1] + rng.range(-0.12, 0.12) * sy,
            ];
            q[k] = [
                centre[0] + c * j[0] - s * j[1],
                centre[1] + s * j[0] + c * j[1],
            ];
        }
        q
    }

    fn errors(found: &[[f64; 2]], truth: &[[f64; 2]]) -> Vec<f64> {
        found.iter().zip(truth).map(|(a, b)| dist(*a, *b)).collect()
    }

    #[test]
    fn synthetic_perspective_boards_to_subpixel_accuracy() {
        let mut rng = Rng::new(7);
        let cfg = ChessboardConfig::default();
        let mut all = Vec::new();
        for trial in 0..6 {
            let r = Render {
                w: 480,
                h: 400,
                cols: 4,
                rows: 6,
                blur: 1.2,
                noise: 2.0,
                invert: trial % 2 == 1,
            };
            let quad = random_quad(&mut rng, [240.0, 200.0], 90.0, 125.0, 0.4);
            let (img, truth) = r.draw(quad, &mut rng);
            let got = detect_chessboard(&img, 4, 6, &cfg).expect("board found");
            let e = errors(&got.points, &truth);
            let max = e.iter().cloned().fold(0.0, f64::max);
            assert!(max < 0.15, "trial {trial}: max error {max:.3}");
            all.extend(e);
        }
        let med = median(all);
        eprintln!("synthetic 480x400: median corner error {med:.4} px");
        assert!(med < 0.05, "median {med}");
    }

    #[test]
    fn synthetic_small_thermal_board_through_a_palette() {
        // 120x160, squares of ~7 px, strong blur, noise, inverted polarity, and colours
        // from a dark-blue -> magenta -> orange -> yellow palette (monotonic in luma).
        let mut rng = Rng::new(11);
        let cfg = ChessboardConfig::default();

        let palette = |t: f64| -> [u8; 3] {
            let t = t.clamp(0.0, 1.0);
            let r = (t * 1.6).min(1.0);
            let g = ((t - 0.35) / 0.65).clamp(0.0, 1.0);
            let b = if t < 0.4 {
                0.3 + t
            } else {
                (0.7 - (t - 0.4) * 1.5).max(0.0)
            };
            [(r * 255.0) as u8, (g * 255.0) as u8, (b * 255.0) as u8]
        };
        let mut all = Vec::new();
        for trial in 0..4 {
            let r = Render {
                w: 120,
                h: 160,
                cols: 4,
                rows: 6,
                blur: 1.0,
                noise: 1.5,
                invert: trial % 2 == 0,
            };
            let quad = random_quad(&mut rng, [60.0, 80.0], 18.0, 25.0, 0.3);
            let (img, truth) = r.draw(quad, &mut rng);
            let mut rgb = RgbImage::new(120, 160);
            for (k, px) in rgb.pixels_mut().enumerate() {
                px.0 = palette(img.data[k] as f64 / 255.0);
            }
            let got = detect_chessboard(&Luminance::from_rgb(&rgb), 4, 6, &cfg)
                .expect("thermal-like board found");
            let e = errors(&got.points, &truth);
            let max = e.iter().cloned().fold(0.0, f64::max);
            assert!(max < 0.3, "trial {trial}: max error {max:.3}");
            all.extend(e);
        }
        let med = median(all);
        eprintln!("synthetic 120x160 palette: median corner error {med:.4} px");
        assert!(med < 0.12, "median {med}");
    }

    #[test]
    fn canonical_order_follows_the_image_not_the_board() {
        // The same board turned upside down: the detector still starts top-left in the
        // image, so its corner k is the board's corner n-1-k.
        let mut rng = Rng::new(3);
        let r = Render {
            w: 400,
            h: 400,
            cols: 4,
            rows: 6,
            blur: 1.0,
            noise: 1.0,
            invert: false,
        };
        let q = random_quad(&mut rng, [200.0, 200.0], 80.0, 110.0, 0.2);
        let turned = [q[2], q[3], q[0], q[1]];
        let (img, truth) = r.draw(turned, &mut rng);
        let got = detect_chessboard(&img, 4, 6, &ChessboardConfig::default()).expect("found");
        let n = truth.len();
        for k in 0..n {
            assert!(dist(got.points[k], truth[n - 1 - k]) < 0.2, "corner {k}");
        }
        // Row direction is +x-ish, column direction +y-ish, not mirrored.
        let u = [
            got.points[3][0] - got.points[0][0],
            got.points[3][1] - got.points[0][1],
        ];
        let v = [
            got.points[20][0] - got.points[0][0],
            got.points[20][1] - got.points[0][1],
        ];
        assert!(u[0] > 0.0 && v[1] > 0.0 && u[0] * v[1] - u[1] * v[0] > 0.0);
    }

    #[test]
    fn board_held_sideways_keeps_cols_per_row() {
        // 6 corners across and 4 down, asked as 4x6: rows of 4 then run vertically.
        let mut rng = Rng::new(5);
        let r = Render {
            w: 400,
            h: 360,
            cols: 6,
            rows: 4,
            blur: 1.0,
            noise: 1.0,
            invert: true,
        };
        let q = random_quad(&mut rng, [200.0, 180.0], 120.0, 85.0, 0.15);
        let (img, truth) = r.draw(q, &mut rng);
        let got = detect_chessboard(&img, 4, 6, &ChessboardConfig::default()).expect("found");
        assert_eq!(got.points.len(), 24);
        for p in &got.points {
            let d = truth.iter().map(|t| dist(*p, *t)).fold(f64::MAX, f64::min);
            assert!(d < 0.2, "corner {p:?} is {d:.3} px from every true corner");
        }
        let u = [
            got.points[3][0] - got.points[0][0],
            got.points[3][1] - got.points[0][1],
        ];
        let v = [
            got.points[20][0] - got.points[0][0],
            got.points[20][1] - got.points[0][1],
        ];
        assert!(u[1].abs() > u[0].abs(), "rows of 4 run vertically");
        assert!(u[0] * v[1] - u[1] * v[0] > 0.0, "not mirrored");
    }

    proptest::proptest! {
        /// Whatever labeling the grid arrives in (transposed, flipped), a board turned by
        /// less than 85 degrees comes out row-major from its image top-left, not mirrored.
        #[test]
        fn canonical_order_is_labeling_independent(
            theta in -1.48f64..1.48,
            scale in 5.0f64..60.0,
            transpose in proptest::bool::ANY,
            flip_a in proptest::bool::ANY,
            flip_b in proptest::bool::ANY,
        ) {
            let (cols, rows) = (4usize, 6usize);
            let (c, s) = (theta.cos(), theta.sin());
            let truth: Vec<[f64; 2]> = (0..rows)
                .flat_map(|r| (0..cols).map(move |k| (k as f64 * scale, r as f64 * scale)))
                .map(|(x, y)| [300.0 + c * x - s * y, 200.0 + s * x + c * y])
                .collect();
            let (na, nb) = if transpose { (rows, cols) } else { (cols, rows) };
            let mut input = vec![[0.0; 2]; cols * rows];
            for j in 0..nb {
                for i in 0..na {
                    let (i2, j2) = (
                        if flip_a { na - 1 - i } else { i },
                        if flip_b { nb - 1 - j } else { j },
                    );
                    let (cc, rr) = if transpose { (j2, i2) } else { (i2, j2) };
                    input[j * na + i] = truth[rr * cols + cc];
                }
            }
            let out = canonical_order(&input, na, nb, cols, rows);
            proptest::prop_assert_eq!(out, truth);
        }
    }

    #[test]
    fn principal_component_follows_a_linear_palette() {
        // Colours on a line from dark blue to light orange: the projection is monotonic in
        // the palette position and increases with luma.
        let mut img = RgbImage::new(16, 1);
        for (k, px) in img.pixels_mut().enumerate() {
            let t = k as f64 / 15.0;
            px.0 = [
                (40.0 + 200.0 * t) as u8,
                (10.0 + 150.0 * t) as u8,
                (120.0 - 80.0 * t) as u8,
            ];
        }
        let pc = Luminance::from_rgb_principal_component(&img);
        assert!(pc.data.windows(2).all(|w| w[1] > w[0]), "{:?}", pc.data);
        let luma = Luminance::from_rgb(&img);
        assert!(luma.data.windows(2).all(|w| w[1] > w[0]));
        let cfg = ChessboardConfig {
            upsample: 100,
            ..ChessboardConfig::default()
        };
        let flat = Luminance::new(100, 100, vec![50.0; 10000]).expect("size");
        match detect_chessboard(&flat, 4, 6, &cfg) {
            Err(ChessboardRejection::InvalidInput(why)) => assert!(why.contains("upsample")),
            other => panic!("expected an upsample rejection, got {other:?}"),
        }
    }

    #[test]
    fn pairs_corners_index_by_index() {
        let a = ChessboardCorners {
            cols: 2,
            rows: 2,
            points: vec![[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]],
            sigma: 1.0,
            homography_rms: 0.0,
        };
        let mut b = a.clone();
        for p in b.points.iter_mut() {
            p[0] += 10.0;
        }
        let pairs = pair_corners(&a, &b).expect("same size");
        assert_eq!(
            pairs[3],
            crate::geom::Correspondence::new(1.0, 1.0, 11.0, 1.0)
        );
        b.rows = 3;
        assert!(pair_corners(&a, &b).is_err());
        let e: crate::Error = ChessboardRejection::NotFound { best: 3 }.into();
        assert!(e.to_string().contains("3 corners"));
    }

    #[test]
    fn rejects_bad_input_and_empty_images() {
        let cfg = ChessboardConfig::default();
        let flat = Luminance::new(200, 200, vec![100.0; 40000]).expect("size");
        assert!(matches!(
            detect_chessboard(&flat, 1, 6, &cfg),
            Err(ChessboardRejection::InvalidInput(_))
        ));
        assert!(matches!(
            detect_chessboard(&flat, 4, 6, &cfg),
            Err(ChessboardRejection::NotFound { .. })
        ));
        let tiny = Luminance::new(4, 4, vec![0.0; 16]).expect("size");
        assert!(matches!(
            detect_chessboard(&tiny, 4, 6, &cfg),
            Err(ChessboardRejection::InvalidInput(_))
        ));
        assert!(Luminance::new(3, 3, vec![0.0; 8]).is_err());
        let mut nan = flat.clone();
        nan.data[7] = f32::NAN;
        assert!(matches!(
            detect_chessboard(&nan, 4, 6, &cfg),
            Err(ChessboardRejection::InvalidInput(_))
        ));
    }

    #[test]
    fn no_board_in_real_scenes_without_one() {
        // Visible and thermal street / surveillance frames (LLVIP, VIFB): no chessboard.
        let root = std::path::Path::new(DATA).join("..");
        let dirs = [
            "llvip/Test_LLVIP_ir",
            "llvip/Test_LLVIP_vi",
            "vifb/IR",
            "vifb/VI",
        ];
        let cfg = ChessboardConfig::default();
        let (mut tried, mut false_boards) = (0, Vec::new());
        for d in dirs {
            let Ok(rd) = std::fs::read_dir(root.join(d)) else {
                crate::test_support::skip(format_args!("skipping {d}: not present"));
                continue;
            };
            let mut files: Vec<_> = rd.filter_map(|e| Some(e.ok()?.path())).collect();
            files.sort();
            for f in files.iter().take(NEGATIVES_PER_DIR) {
                let Ok(img) = image::open(f) else { continue };
                tried += 1;
                let lum = Luminance::from_rgb(&img.to_rgb8());
                if detect_chessboard(&lum, 4, 6, &cfg).is_ok() {
                    false_boards.push(f.display().to_string());
                }
            }
        }
        eprintln!("scenes without a board: {tried} tried, false boards: {false_boards:?}");
        assert!(
            false_boards.len() * 10 <= tried,
            "false boards {false_boards:?}"
        );
    }

    const NEGATIVES_PER_DIR: usize = 3;

    #[test]
    fn real_zed_lepton_pairs() {
        let dir = std::path::Path::new(DATA);
        if !dir.join("corners.csv").exists() {
            crate::test_support::skip(format_args!("skipping: {} not present", dir.display()));
            return;
        }
        let reference = read_reference(&format!("{DATA}/corners.csv"));
        let mut frames: Vec<String> = std::fs::read_dir(dir.join("thermal"))
            .expect("thermal dir")
            .filter_map(|e| {
                let name = e.ok()?.file_name().into_string().ok()?;
                name.strip_suffix(".png").map(str::to_string)
            })
            .collect();
        frames.sort();
        if let Ok(only) = std::env::var("CB_FRAME") {
            frames.retain(|f| *f == only);
        }
        let cfg = ChessboardConfig::default();
        type Found = (String, Option<Vec<[f64; 2]>>, Option<Vec<[f64; 2]>>);
        let results: Vec<Found> = {
            use rayon::prelude::*;
            frames
                .par_iter()
                .map(|f| {
                    let c = image::open(dir.join("color").join(format!("{f}.png")))
                        .expect("colour png")
                        .to_rgb8();
                    let t = image::open(dir.join("thermal").join(format!("{f}.png")))
                        .expect("thermal png")
                        .to_rgb8();
                    let dc = detect_chessboard(&Luminance::from_rgb(&c), 4, 6, &cfg).ok();
                    let dt = detect_chessboard(&Luminance::from_rgb(&t), 4, 6, &cfg).ok();
                    (f.clone(), dc.map(|d| d.points), dt.map(|d| d.points))
                })
                .collect()
        };
        let (mut found_c, mut found_t, mut found_both) = (0, 0, 0);
        let (mut errs_c, mut errs_t) = (Vec::new(), Vec::new());
        let mut matched = [0usize; 2];
        let mut both_matched_before;
        let mut matched_both = 0;
        for (f, dc, dt) in &results {
            found_c += dc.is_some() as usize;
            found_t += dt.is_some() as usize;
            found_both += (dc.is_some() && dt.is_some()) as usize;
            both_matched_before = matched;
            let Some(r) = reference.get(f) else {
                eprintln!(
                    "{f}: no reference; colour {} thermal {}",
                    dc.is_some(),
                    dt.is_some()
                );
                continue;
            };
            let mut line = format!("{f}:");
            for (view, d, off, errs) in [
                ("colour", dc, 0, &mut errs_c),
                ("thermal", dt, 2, &mut errs_t),
            ] {
                match d {
                    Some(p) => {
                        let e: Vec<f64> = p
                            .iter()
                            .zip(r)
                            .map(|(p, r)| dist(*p, [r[off], r[off + 1]]))
                            .collect();
                        // A frame counts as matched when its median error is under
                        // 1 px (a wrongly shifted or reordered grid errs by a square).
                        if std::env::var("CB_DEBUG").is_ok() {
                            for (k, (p, r)) in p.iter().zip(r).enumerate() {
                                eprintln!(
                                    "  {view} {k}: ours {:.2} {:.2} ref {:.2} {:.2}",
                                    p[0],
                                    p[1],
                                    r[off],
                                    r[off + 1]
                                );
                            }
                        }
                        if median(e.clone()) < 1.0 {
                            matched[off / 2] += 1;
                        }
                        line += &format!(
                            " {view} median {:.3} max {:.3};",
                            median(e.clone()),
                            e.iter().cloned().fold(0.0, f64::max)
                        );
                        errs.extend(e);
                    }
                    None => line += &format!(" {view} NOT FOUND;"),
                }
            }
            if matched[0] > both_matched_before[0] && matched[1] > both_matched_before[1] {
                matched_both += 1;
            }
            eprintln!("{line}");
        }
        let (mc, mt) = (median(errs_c.clone()), median(errs_t.clone()));
        eprintln!(
            "found: colour {found_c}/{n}, thermal {found_t}/{n}, both {found_both}/{n}; \
             median error vs corners.csv: colour {mc:.3} px, thermal {mt:.3} px; \
             frames matching corners.csv (median < 1 px): colour {}, thermal {}, both \
             {matched_both}/{}",
            matched[0],
            matched[1],
            reference.len(),
            n = frames.len()
        );
        assert!(found_both >= 45, "pairs found in both views: {found_both}");
        assert!(
            matched_both >= 45,
            "pairs matching corners.csv: {matched_both}"
        );
        assert!(mc <= 0.3, "colour median {mc}");
        assert!(mt <= 0.3, "thermal median {mt}");
    }
}
