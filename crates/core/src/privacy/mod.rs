//! Privacy rendering (paper §7, last experiment; Fig. 14): a person's pixels, given by the
//! fused mask, are hidden in the colour frame by a solid fill, by painting the background
//! model's image over them (removal: the person becomes transparent), or by a strong blur or
//! pixelation. A segmentation is never exact at the boundary, and may miss a person's
//! inside where both cameras do: [`privacy_mask`] fills the mask's holes and grows it by a
//! safety margin (beyond the paper). `thermovis segment --privacy` hides the privacy mask of
//! the fused mask together with each object's thermal foreground in the colour view and any
//! colour blob past the thermal camera's edge that thermal cannot rule out
//! (`FrameOutput::privacy_evidence`): Algorithm 2's AND drops a limb that colour lost (dark
//! trousers on a dark floor), though thermal still sees it, and for privacy a little
//! background hidden too is the safe side. On the `privacy` scene that leaves 0.072 % of the
//! true pixels beyond the edge tolerance showing, against 0.20 % from the fused mask alone.
//! [`privacy_boxes`] (`--privacy-shape box`) hides a box around each part of the privacy
//! mask instead: none showing there (seed 1; 28 of 3.38 M pixels over seeds 1-10), for about
//! 7.5 times the hidden background.

// Channel loops index three parallel arrays; iterator chains would obscure them.
#![allow(clippy::needless_range_loop)]

use crate::blobs::morphology::{Morphology, StructuringElement, MAX_RADIUS};
use crate::blobs::{blobs, BBox, BlobConfig, Connectivity};
use crate::{Error, Mask, Result};
use image::{GrayImage, RgbImage};
use serde::{Deserialize, Serialize};

/// How to hide a person.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase", tag = "mode")]
pub enum PrivacyMode {
    /// A solid colour (the paper uses red).
    Fill { color: [u8; 3] },
    /// The background image painted over the person.
    Remove,
    /// A box blur of this radius applied three times (close to a Gaussian of σ ≈ radius); at
    /// most [`MAX_BLUR_RADIUS`], which `apply_privacy` enforces.
    Blur { radius: u32 },
    /// Blocks of this size each replaced by their mean colour.
    Pixelate { block: u32 },
}

impl Default for PrivacyMode {
    fn default() -> Self {
        PrivacyMode::Fill {
            color: [220, 30, 30],
        }
    }
}

fn check_size(what: &str, w: u32, h: u32, frame: &RgbImage) -> Result<()> {
    if (w, h) != frame.dimensions() {
        return Err(Error::size_mismatch(what, (w, h), frame.dimensions()));
    }
    Ok(())
}

/// Hides every pixel where `mask` is non-zero, in place. `background` is needed for
/// [`PrivacyMode::Remove`].
pub fn apply_privacy(
    frame: &mut RgbImage,
    mask: &GrayImage,
    mode: PrivacyMode,
    background: Option<&RgbImage>,
) -> Result<()> {
    check_size("privacy mask", mask.width(), mask.height(), frame)?;
    if !mask.as_raw().iter().any(|&m| m != 0) {
        return Ok(());
    }
    let source: Option<RgbImage> = match mode {
        PrivacyMode::Fill { .. } => None,
        PrivacyMode::Remove => {
            let bg = background.ok_or_else(|| {
                Error::invalid("privacy mode remove", "needs the background image")
            })?;
            check_size("background image", bg.width(), bg.height(), frame)?;
            None
        }
        PrivacyMode::Blur { radius } if radius > MAX_BLUR_RADIUS => {
            return Err(Error::invalid(
                "privacy blur radius",
                format!("{radius} px is more than the {MAX_BLUR_RADIUS} px allowed"),
            ));
        }
        PrivacyMode::Blur { radius } => Some(box_blur3(frame, radius.max(1))),
        PrivacyMode::Pixelate { block } => Some(pixelate(frame, block.max(2))),
    };
    let m = mask.as_raw();
    let dst: &mut [u8] = frame;
    for (i, &mv) in m.iter().enumerate() {
        if mv == 0 {
            continue;
        }
        let px: [u8; 3] = match (&mode, &source, background) {
            (PrivacyMode::Fill { color }, _, _) => *color,
            (PrivacyMode::Remove, _, Some(bg)) => {
                let s = &bg.as_raw()[3 * i..3 * i + 3];
                [s[0], s[1], s[2]]
            }
            (_, Some(src), _) => {
                let s = &src.as_raw()[3 * i..3 * i + 3];
                [s[0], s[1], s[2]]
            }
            _ => continue,
        };
        dst[3 * i..3 * i + 3].copy_from_slice(&px);
    }
    Ok(())
}

/// The widest gap along a row (three times this along a column: people are taller than
/// wide) that [`privacy_mask`] fills between two of a mask's pixels. It bounds how much
/// background a privacy rendering hides between people; on the `privacy` scene, with the
/// privacy mask of the fused mask alone, 16 px left 0.36 % of the inner person pixels
/// showing, 64 px 0.20 %, no bound 0.14 % (docs/measurements.md).
pub const PRIVACY_MAX_GAP_PX: usize = 64;

/// The margin [`privacy_mask`] grows a segmentation by in `thermovis segment --privacy`, the
/// demo and the GStreamer element: the edge's uncertainty, a pixel or two.
pub const DEFAULT_PRIVACY_MARGIN_PX: u32 = 2;

/// The mask a privacy rendering should hide, from a segmentation's `mask` (beyond the paper):
/// its holes filled (background pixels that no 4-connected path of background links to the
/// image border: a person's inside that both cameras missed), then the pixels that lie in a
/// short gap between two of its pixels both along their row and along their column (at most
/// [`PRIVACY_MAX_GAP_PX`] and three times that: a missed strip of a limb, open to one side,
/// which is no hole), and
/// the result grown by `margin_px` pixels in every direction (a square window), because a
/// segmentation's edge is uncertain by a pixel or two and an outline left in place still
/// shows who is there. A hole that touches the image border is not found (it cannot be told
/// from the background there).
///
/// Written by hand for speed, and checked against the plain version it replaced (a flood
/// fill from the border over every pixel, gaps over whole rows and columns) by a property
/// test: it works inside the box of the mask's pixels, and finds holes by background runs
/// rather than pixels. `segment --privacy` on 320×240 frames: 8.3 M instructions a frame
/// before, 1.2 M after (callgrind).
pub fn privacy_mask(mask: &GrayImage, margin_px: u32) -> GrayImage {
    let (w, h) = (mask.width() as usize, mask.height() as usize);
    if w == 0 || h == 0 {
        return mask.clone();
    }
    // Holes and gaps lie inside the box of the mask's pixels, so the work is done there. A
    // background pixel on the box's edge reaches the image border (everything past the box
    // is background, and every pixel there reaches the border moving straight away from the
    // box), and a path from inside the box to the border leaves it through such a pixel: the
    // box's edge stands in for the image's.
    let Some([x0, y0, x1, y1]) = foreground_box(mask) else {
        return GrayImage::new(w as u32, h as u32);
    };
    let (bw, bh) = (x1 - x0, y1 - y0);
    let raw = mask.as_raw();
    let mut filled: Vec<bool> = Vec::with_capacity(bw * bh);
    for y in y0..y1 {
        filled.extend(raw[y * w + x0..y * w + x1].iter().map(|&v| v != 0));
    }
    fill_holes(&mut filled, bw, bh);
    // And the pixels in a short gap between two of its pixels along both their row and their
    // column (both found on the mask with its holes filled).
    let in_row = row_gaps(&filled, bw, bh, PRIVACY_MAX_GAP_PX);
    let in_col = column_gaps(&filled, bw, bh, 3 * PRIVACY_MAX_GAP_PX);
    for (f, (&r, &c)) in filled.iter_mut().zip(in_row.iter().zip(&in_col)) {
        *f |= r & c;
    }
    let mut out = GrayImage::new(w as u32, h as u32);
    for (yy, row) in filled.chunks_exact(bw).enumerate() {
        let o = (y0 + yy) * w + x0;
        for (v, &f) in out.as_mut()[o..o + bw].iter_mut().zip(row) {
            *v = 255 * f as u8;
        }
    }
    grown_by(Mask::from_gray_threshold(out), margin_px).into_gray()
}

/// What shape a privacy rendering hides (beyond the paper).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum PrivacyShape {
    /// The person's outline: [`privacy_mask`].
    #[default]
    Outline,
    /// A box around each part of the outline: [`privacy_boxes`] with this growth.
    Box { grow: f64 },
}

/// The growth [`PrivacyShape::Box`] takes unless told (`segment --privacy-box-grow`): a fifth
/// of each box's height on every side. On the `privacy` scene (seed 1) it leaves no true
/// person pixel beyond the edge tolerance showing where the outline leaves 236, for 23 616
/// background pixels hidden a frame against 3 148, about 7.5 times as many; over seeds 1-10,
/// 28 of 3.38 M against 3 078 (README).
pub const DEFAULT_PRIVACY_BOX_GROW: f64 = 0.2;

/// The region a privacy rendering of `evidence` (a segmentation, or
/// `FrameOutput::privacy_evidence`) hides: [`privacy_mask`] or [`privacy_boxes`] by `shape`.
pub fn privacy_region(
    evidence: &GrayImage,
    margin_px: u32,
    shape: PrivacyShape,
) -> Result<GrayImage> {
    match shape {
        PrivacyShape::Outline => Ok(privacy_mask(evidence, margin_px)),
        PrivacyShape::Box { grow } => privacy_boxes(evidence, margin_px, grow),
    }
}

/// A box-shaped privacy mask: each 8-connected part of [`privacy_mask`]`(mask, margin_px)`
/// replaced by its bounding box, grown on every side by `grow` times the box's height
/// (rounded up). A segmentation misses parts of a person that neither camera tells from the
/// background (a shoe on a floor of its colour, hair against a dark wall); those lie within a
/// fraction of the person's size from what it found, so a box hides them at the cost of the
/// background around the person. `grow` must be finite and in [0, 1].
pub fn privacy_boxes(mask: &GrayImage, margin_px: u32, grow: f64) -> Result<GrayImage> {
    if !(0.0..=1.0).contains(&grow) {
        return Err(Error::invalid(
            "privacy box growth",
            format!("{grow} must be finite and within [0, 1] of the box's height"),
        ));
    }
    let base = Mask::from_gray_threshold(privacy_mask(mask, margin_px));
    let (w, h) = (base.width(), base.height());
    let mut out = GrayImage::new(w, h);
    let parts = BlobConfig {
        min_area: 1,
        connectivity: Connectivity::Eight,
        contours: false,
    };
    for part in blobs(&base, parts)? {
        let BBox { x0, y0, x1, y1 } = part.bbox;
        // Inclusive corners; the fill's ends are exclusive.
        // Less a hair before rounding up: 0.7 × 10 is 7.000000000000001 in floats.
        let g = (grow * f64::from(y1 - y0 + 1) - 1e-9).ceil().max(0.0) as u32;
        let (x0, y0) = (x0.saturating_sub(g), y0.saturating_sub(g));
        let (x1, y1) = ((x1 + 1 + g).min(w), (y1 + 1 + g).min(h));
        for y in y0..y1 {
            let row = (y * w) as usize;
            out.as_mut()[row + x0 as usize..row + x1 as usize].fill(255);
        }
    }
    Ok(out)
}

/// `mask` grown by a square window of radius `margin_px`: the blobs' morphology, in steps of
/// at most its largest element (squares compose: a square of radius a, then b, is one of
/// radius a + b). A radius past the mask's longer side is that side: from any pixel the
/// window already covers the whole mask, so the result is the same, and the work stays
/// bounded however large the margin asked for.
fn grown_by(mut grown: Mask, margin_px: u32) -> Mask {
    let mut left = margin_px.min(grown.width().max(grown.height()));
    while left > 0 {
        let r = left.min(MAX_RADIUS);
        let mut next = Mask::new(grown.width(), grown.height());
        Morphology::new(StructuringElement::Square(r))
            .and_then(|mut m| m.dilate(&grown, &mut next))
            .expect("a square of at most MAX_RADIUS on a mask of the mask's own size");
        grown = next;
        left -= r;
    }
    grown
}

/// The box `[x0, y0, x1, y1)` of a mask's non-zero pixels; `None` where it has none.
fn foreground_box(mask: &GrayImage) -> Option<[usize; 4]> {
    let w = mask.width() as usize;
    let mut b: Option<[usize; 4]> = None;
    for (y, row) in mask.as_raw().chunks_exact(w).enumerate() {
        let Some(first) = row.iter().position(|&v| v != 0) else {
            continue;
        };
        let last = row.iter().rposition(|&v| v != 0).unwrap_or(first);
        b = Some(match b {
            None => [first, y, last + 1, y + 1],
            Some([x0, y0, x1, _]) => [x0.min(first), y0, x1.max(last + 1), y + 1],
        });
    }
    b
}

/// Fills the holes of `f` (`w` × `h`): background pixels that no 4-connected path of
/// background links to its edge. By runs rather than pixels: the background's runs, row by
/// row, joined (union-find) with the runs of the row above that share a column; a set with a
/// run on the edge is outside, and the runs of the other sets are filled.
fn fill_holes(f: &mut [bool], w: usize, h: usize) {
    // (row, first column, one past the last) of each background run, and where each row's
    // runs start.
    let mut runs: Vec<(usize, usize, usize)> = Vec::new();
    let mut row_start = Vec::with_capacity(h + 1);
    for (y, row) in f.chunks_exact(w).enumerate() {
        row_start.push(runs.len());
        let mut x = 0;
        while x < w {
            if row[x] {
                x += 1;
                continue;
            }
            let s = x;
            while x < w && !row[x] {
                x += 1;
            }
            runs.push((y, s, x));
        }
    }
    row_start.push(runs.len());
    let mut parent: Vec<usize> = (0..runs.len()).collect();
    let mut outside: Vec<bool> = runs
        .iter()
        .map(|&(y, s, e)| y == 0 || y + 1 == h || s == 0 || e == w)
        .collect();
    fn root(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    for y in 1..h {
        let (mut a, a_end) = (row_start[y - 1], row_start[y]);
        let (mut b, b_end) = (row_start[y], row_start[y + 1]);
        while a < a_end && b < b_end {
            let ((_, sa, ea), (_, sb, eb)) = (runs[a], runs[b]);
            if sa < eb && sb < ea {
                let (ra, rb) = (root(&mut parent, a), root(&mut parent, b));
                if ra != rb {
                    parent[ra] = rb;
                    outside[rb] |= outside[ra];
                }
            }
            // The run that ends first can overlap nothing further on.
            if ea < eb {
                a += 1;
            } else {
                b += 1;
            }
        }
    }
    for (i, &(y, s, e)) in runs.iter().enumerate() {
        if !outside[root(&mut parent, i)] {
            f[y * w + s..y * w + e].fill(true);
        }
    }
}

/// The pixels of `f` (`w` × `h`) in a gap of at most `max_gap` between two of its pixels in
/// the same row.
fn row_gaps(f: &[bool], w: usize, h: usize, max_gap: usize) -> Vec<bool> {
    let mut out = vec![false; w * h];
    for (row, o) in f.chunks_exact(w).zip(out.chunks_exact_mut(w)) {
        let mut last: Option<usize> = None;
        for (k, _) in row.iter().enumerate().filter(|(_, &v)| v) {
            if let Some(j) = last.filter(|&j| k - j - 1 <= max_gap) {
                o[j + 1..k].fill(true);
            }
            last = Some(k);
        }
    }
    out
}

/// The pixels of `f` (`w` × `h`) in a gap of at most `max_gap` between two of its pixels in
/// the same column: row by row, with each column's last pixel so far (the image read in its
/// memory order).
fn column_gaps(f: &[bool], w: usize, h: usize, max_gap: usize) -> Vec<bool> {
    let mut out = vec![false; w * h];
    let mut last: Vec<Option<usize>> = vec![None; w];
    for (y, row) in f.chunks_exact(w).enumerate() {
        for (x, _) in row.iter().enumerate().filter(|(_, &v)| v) {
            if let Some(j) = last[x].filter(|&j| y - j - 1 <= max_gap) {
                for g in j + 1..y {
                    out[g * w + x] = true;
                }
            }
            last[x] = Some(y);
        }
    }
    out
}

/// Three box-filter passes of radius `r` (at most [`MAX_BLUR_RADIUS`]) each way (edges clamp).
/// Written by hand for speed and checked against the plain version it replaced (the tests
/// keep it): the vertical passes run along the rows with a running sum per column, and each
/// window's mean comes from a table, where a division per byte made `--privacy blur` cost
/// 45 M instructions a 320×240 frame. The sums are integers, so the order they are taken in
/// changes nothing.
fn box_blur3(img: &RgbImage, r: u32) -> RgbImage {
    debug_assert!(r <= MAX_BLUR_RADIUS, "apply_privacy checks the radius");
    let (w, h) = (img.width() as usize, img.height() as usize);
    if w == 0 || h == 0 {
        return img.clone();
    }
    let mean = WindowMean::new(r);
    let mut a = img.as_raw().clone();
    let mut b = vec![0u8; a.len()];
    let mut sums = vec![0u32; 3 * w];
    for _ in 0..3 {
        blur_rows(&a, &mut b, w, r, &mean);
        blur_columns(&b, &mut a, (w, h), r, &mean, &mut sums);
    }
    RgbImage::from_raw(w as u32, h as u32, a).expect("the image's own size")
}

/// The largest radius [`PrivacyMode::Blur`] takes (a window of 4 097 pixels, far past any
/// face): larger ones are an error, not hours of summing.
pub const MAX_BLUR_RADIUS: u32 = 2048;

/// The rounded mean `(sum + win / 2) / win` of a window of `win = 2r + 1` samples (one
/// channel's values), from a table of every possible sum (at most 255 × 4 097 + 1 bytes).
struct WindowMean(Vec<u8>);

impl WindowMean {
    fn new(r: u32) -> Self {
        let win = 2 * r.min(MAX_BLUR_RADIUS) + 1;
        WindowMean(
            (0..=255 * win)
                .map(|s| ((s + win / 2) / win) as u8)
                .collect(),
        )
    }

    /// The mean of a window's sum (at most 255 × the window, which the table holds).
    #[inline(always)]
    fn of(&self, sum: u32) -> u8 {
        self.0[sum as usize]
    }
}

/// One horizontal pass: along each row, a running sum over the window (edges clamp).
fn blur_rows(src: &[u8], dst: &mut [u8], w: usize, r: u32, mean: &WindowMean) {
    let r = r as i64;
    let at = |k: i64| 3 * k.clamp(0, w as i64 - 1) as usize;
    for (s, d) in src.chunks_exact(3 * w).zip(dst.chunks_exact_mut(3 * w)) {
        let mut sum = [0u32; 3];
        for k in -r..=r {
            let i = at(k);
            for c in 0..3 {
                sum[c] += s[i + c] as u32;
            }
        }
        for (k, o) in d.chunks_exact_mut(3).enumerate() {
            for c in 0..3 {
                o[c] = mean.of(sum[c]);
            }
            let (add, sub) = (at(k as i64 + r + 1), at(k as i64 - r));
            for c in 0..3 {
                sum[c] = sum[c] + s[add + c] as u32 - s[sub + c] as u32;
            }
        }
    }
}

/// One vertical pass, row by row: a running sum per column over the window of rows (edges
/// clamp), so the image is read in its memory order.
fn blur_columns(
    src: &[u8],
    dst: &mut [u8],
    (w, h): (usize, usize),
    r: u32,
    mean: &WindowMean,
    sums: &mut [u32],
) {
    let r = r as i64;
    let row = |y: i64| {
        let y = y.clamp(0, h as i64 - 1) as usize;
        &src[3 * w * y..3 * w * (y + 1)]
    };
    sums.fill(0);
    for k in -r..=r {
        for (s, &v) in sums.iter_mut().zip(row(k)) {
            *s += v as u32;
        }
    }
    for (y, d) in dst.chunks_exact_mut(3 * w).enumerate() {
        for (o, &s) in d.iter_mut().zip(sums.iter()) {
            *o = mean.of(s);
        }
        let (add, sub) = (row(y as i64 + r + 1), row(y as i64 - r));
        for ((s, &a), &b) in sums.iter_mut().zip(add).zip(sub) {
            *s = *s + a as u32 - b as u32;
        }
    }
}

fn pixelate(img: &RgbImage, block: u32) -> RgbImage {
    let (w, h) = img.dimensions();
    let mut out = img.clone();
    for by in (0..h).step_by(block as usize) {
        for bx in (0..w).step_by(block as usize) {
            let (x1, y1) = ((bx + block).min(w), (by + block).min(h));
            let mut sum = [0u64; 3];
            for y in by..y1 {
                for x in bx..x1 {
                    let p = img.get_pixel(x, y).0;
                    for c in 0..3 {
                        sum[c] += p[c] as u64;
                    }
                }
            }
            let n = ((x1 - bx) * (y1 - by)) as u64;
            let mean = image::Rgb([0, 1, 2].map(|c| ((sum[c] + n / 2) / n) as u8));
            for y in by..y1 {
                for x in bx..x1 {
                    out.put_pixel(x, y, mean);
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::{Luma, Rgb};

    /// [`privacy_mask`] as first written (a flood fill from the image border over every
    /// pixel, the gaps over whole rows and columns), which the box-and-runs version must
    /// equal; only the margin's growth is shared.
    fn privacy_mask_reference(mask: &GrayImage, margin_px: u32) -> GrayImage {
        let (w, h) = (mask.width() as usize, mask.height() as usize);
        if w == 0 || h == 0 {
            return mask.clone();
        }
        let fg: Vec<bool> = mask.as_raw().iter().map(|&v| v != 0).collect();
        // Background reached from the border; whatever background it does not reach is a hole.
        let mut outside = vec![false; w * h];
        let mut stack: Vec<usize> = Vec::new();
        let seed = |i: usize, outside: &mut [bool], stack: &mut Vec<usize>| {
            if !fg[i] && !outside[i] {
                outside[i] = true;
                stack.push(i);
            }
        };
        for x in 0..w {
            seed(x, &mut outside, &mut stack);
            seed((h - 1) * w + x, &mut outside, &mut stack);
        }
        for y in 0..h {
            seed(y * w, &mut outside, &mut stack);
            seed(y * w + w - 1, &mut outside, &mut stack);
        }
        while let Some(i) = stack.pop() {
            let (x, y) = (i % w, i / w);
            if x > 0 {
                seed(i - 1, &mut outside, &mut stack);
            }
            if x + 1 < w {
                seed(i + 1, &mut outside, &mut stack);
            }
            if y > 0 {
                seed(i - w, &mut outside, &mut stack);
            }
            if y + 1 < h {
                seed(i + w, &mut outside, &mut stack);
            }
        }
        let mut filled: Vec<bool> = outside.iter().map(|&o| !o).collect();
        // And the pixels in a short gap between two of its pixels along both their row and their
        // column.
        let gaps = |along_rows: bool, max_gap: usize| -> Vec<bool> {
            let mut out = vec![false; w * h];
            let (lines, len) = if along_rows { (h, w) } else { (w, h) };
            let at = |line: usize, k: usize| {
                if along_rows {
                    line * w + k
                } else {
                    k * w + line
                }
            };
            for line in 0..lines {
                let mut last_on: Option<usize> = None;
                for k in 0..len {
                    if !filled[at(line, k)] {
                        continue;
                    }
                    if let Some(j) = last_on.filter(|&j| k - j - 1 <= max_gap) {
                        for g in j + 1..k {
                            out[at(line, g)] = true;
                        }
                    }
                    last_on = Some(k);
                }
            }
            out
        };
        let in_row = gaps(true, PRIVACY_MAX_GAP_PX);
        let in_col = gaps(false, 3 * PRIVACY_MAX_GAP_PX);
        for (f, (&r, &c)) in filled.iter_mut().zip(in_row.iter().zip(&in_col)) {
            *f |= r & c;
        }
        let filled = GrayImage::from_raw(
            w as u32,
            h as u32,
            filled.iter().map(|&v| if v { 255 } else { 0 }).collect(),
        )
        .expect("the buffer has the mask's size");
        // The growth is the one thing unchanged, and shared.
        grown_by(Mask::from_gray_threshold(filled), margin_px).into_gray()
    }

    /// The box blur as first written (a division per byte, columns read across rows), which
    /// [`box_blur3`] must equal.
    fn box_blur3_reference(img: &RgbImage, r: u32) -> RgbImage {
        let mut a = img.clone();
        for _ in 0..3 {
            a = box_blur_pass_reference(&a, r, true);
            a = box_blur_pass_reference(&a, r, false);
        }
        a
    }

    /// One separable box-filter pass with a running sum (edges clamp).
    fn box_blur_pass_reference(img: &RgbImage, r: u32, horizontal: bool) -> RgbImage {
        let (w, h) = img.dimensions();
        let (n_lines, len) = if horizontal { (h, w) } else { (w, h) };
        let mut out = RgbImage::new(w, h);
        let src = img.as_raw();
        let idx = |line: u32, k: u32| -> usize {
            let (x, y) = if horizontal { (k, line) } else { (line, k) };
            3 * (y as usize * w as usize + x as usize)
        };
        let r = r as i64;
        let win = (2 * r + 1) as u32;
        for line in 0..n_lines {
            let at = |k: i64| idx(line, k.clamp(0, len as i64 - 1) as u32);
            let mut sum = [0u32; 3];
            for k in -r..=r {
                let i = at(k);
                for c in 0..3 {
                    sum[c] += src[i + c] as u32;
                }
            }
            for k in 0..len as i64 {
                let o = idx(line, k as u32);
                for c in 0..3 {
                    out.as_mut()[o + c] = ((sum[c] + win / 2) / win) as u8;
                }
                let (add, sub) = (at(k + r + 1), at(k - r));
                for c in 0..3 {
                    sum[c] = sum[c] + src[add + c] as u32 - src[sub + c] as u32;
                }
            }
        }
        out
    }

    fn scene() -> (RgbImage, GrayImage, RgbImage) {
        let frame = RgbImage::from_fn(16, 12, |x, y| Rgb([(x * 15) as u8, (y * 20) as u8, 77]));
        let mask = GrayImage::from_fn(16, 12, |x, y| {
            Luma([if (4..10).contains(&x) && (3..9).contains(&y) {
                255
            } else {
                0
            }])
        });
        let bg = RgbImage::from_pixel(16, 12, Rgb([1, 2, 3]));
        (frame, mask, bg)
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(96))]
        /// The privacy mask equals the reference's on masks of random rectangles, rings
        /// (holes), rings open on one side (pockets, not holes), outlines broken on every side
        /// (no hole, but gaps both ways: the gap rule) and specks, from a pixel to wider and
        /// taller than the gap bounds (64 and 192), with margins from none to past the
        /// morphology's largest square.
        #[test]
        fn the_privacy_mask_is_the_reference_s(
            w in 1u32..260,
            h in 1u32..280,
            rects in proptest::collection::vec(
                (0.0..1.0f64, 0.0..1.0f64, 1u32..90, 1u32..210, 0u8..7),
                0..6,
            ),
            specks in proptest::collection::vec((0.0..1.0f64, 0.0..1.0f64), 0..40),
            margin in proptest::prop_oneof![0u32..10, MAX_RADIUS - 2..MAX_RADIUS + 8],
        ) {
            let at = |f: f64, n: u32| ((f * n as f64) as u32).min(n - 1);
            let mut mask = GrayImage::new(w, h);
            for (fx, fy, rw, rh, shape) in rects {
                let (x, y) = (at(fx, w), at(fy, h));
                let (x1, y1) = ((x + rw).min(w), (y + rh).min(h));
                let (mx, my) = ((x + x1) / 2, (y + y1) / 2);
                for yy in y..y1 {
                    for xx in x..x1 {
                        let sides = [xx == x, yy == y, xx + 1 == x1, yy + 1 == y1];
                        let on = match shape {
                            0 => true,
                            // A ring (a hole).
                            1 => sides.iter().any(|&v| v),
                            // The outline with the middle pixel of each side missing.
                            6 => sides.iter().any(|&v| v) && xx != mx && yy != my,
                            // A ring open on one side (a pocket).
                            open => sides
                                .iter()
                                .enumerate()
                                .any(|(k, &v)| v && k != (open - 2) as usize),
                        };
                        if on {
                            mask.put_pixel(xx, yy, Luma([255]));
                        }
                    }
                }
            }
            for (fx, fy) in specks {
                mask.put_pixel(at(fx, w), at(fy, h), Luma([255]));
            }
            let fast = privacy_mask(&mask, margin);
            let reference = privacy_mask_reference(&mask, margin);
            proptest::prop_assert!(fast == reference, "{w}x{h}, margin {margin}");
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]
        /// Boxes hide all the outline hides, and nothing farther from the outline's own box
        /// than the growth of the tallest part allows.
        #[test]
        fn boxes_hold_the_outline_and_stay_near_it(
            w in 1u32..120,
            h in 1u32..120,
            specks in proptest::collection::vec((0u32..120, 0u32..120, 1u32..30), 0..12),
            margin in 0u32..4,
            grow in 0.0..=1.0f64,
        ) {
            let mut mask = GrayImage::new(w, h);
            for (x, y, len) in specks {
                for yy in y.min(h - 1)..(y + len).min(h) {
                    mask.put_pixel(x.min(w - 1), yy, Luma([255]));
                }
            }
            let outline = privacy_mask(&mask, margin);
            let boxes = privacy_boxes(&mask, margin, grow).unwrap();
            // No part is taller than the outline's own box.
            let near = foreground_box(&outline).map(|[x0, y0, x1, y1]| {
                let g = (grow * (y1 - y0) as f64).ceil() as usize;
                [x0.saturating_sub(g), y0.saturating_sub(g), x1 + g, y1 + g]
            });
            for (x, y, p) in boxes.enumerate_pixels() {
                let (x, y) = (x as usize, y as usize);
                if outline.get_pixel(x as u32, y as u32).0[0] != 0 {
                    proptest::prop_assert!(p.0[0] != 0, "({x}, {y}) left out");
                }
                if p.0[0] != 0 {
                    let [x0, y0, x1, y1] = near.unwrap();
                    proptest::prop_assert!(x >= x0 && x < x1 && y >= y0 && y < y1, "({x}, {y})");
                }
            }
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]
        /// The box blur equals the reference's on random images from a pixel to 59 × 49,
        /// with radii from 1 to past the image's size, and the largest radius allowed.
        #[test]
        fn box_blur3_matches_the_reference(
            w in 1u32..60,
            h in 1u32..50,
            seed in proptest::prelude::any::<u64>(),
            r in proptest::prop_oneof![1u32..80, proptest::strategy::Just(MAX_BLUR_RADIUS)],
        ) {
            let mut state = seed | 1;
            let img = RgbImage::from_fn(w, h, |_, _| {
                let mut byte = || {
                    state ^= state << 13;
                    state ^= state >> 7;
                    state ^= state << 17;
                    (state >> 56) as u8
                };
                Rgb([byte(), byte(), byte()])
            });
            proptest::prop_assert!(box_blur3(&img, r) == box_blur3_reference(&img, r), "{w}x{h}, r {r}");
        }
    }

    /// Images one pixel wide, high or both, blurred with small radii and the largest allowed,
    /// equal the reference's; a larger radius is an error naming it, and leaves the frame.
    #[test]
    fn box_blur3_on_thin_images_and_the_radius_bound() {
        for (w, h) in [(1, 1), (1, 7), (7, 1)] {
            let img =
                RgbImage::from_fn(w, h, |x, y| Rgb([(40 * x + 3) as u8, (30 * y) as u8, 200]));
            for r in [1, 5, MAX_BLUR_RADIUS] {
                assert_eq!(
                    box_blur3(&img, r),
                    box_blur3_reference(&img, r),
                    "{w}x{h}, r {r}"
                );
            }
        }
        let (mut frame, mask, _) = scene();
        let before = frame.clone();
        let e = apply_privacy(
            &mut frame,
            &mask,
            PrivacyMode::Blur {
                radius: MAX_BLUR_RADIUS + 1,
            },
            None,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("blur radius") && e.contains("2049"), "{e}");
        assert_eq!(frame, before);
    }

    /// The margin is a square window of its radius, up to and past the image's longer side
    /// (where the growth stops early: the window covers the image already), and the largest
    /// margin there is ends as quickly.
    #[test]
    fn a_margin_is_a_square_window_up_to_and_past_the_image() {
        let mut mask = GrayImage::new(23, 9);
        mask.put_pixel(1, 2, Luma([255]));
        for m in [0, 1, 5, 20, 21, 22, 23, 24, 60, u32::MAX] {
            let want = GrayImage::from_fn(23, 9, |x, y| {
                let d = x.abs_diff(1).max(y.abs_diff(2));
                Luma([if d <= m { 255 } else { 0 }])
            });
            assert_eq!(privacy_mask(&mask, m), want, "margin {m}");
        }
    }

    /// A ring open on one side, in each of the four directions: its pocket reaches the
    /// image border only through the side of the mask's box it opens on, so it is no hole.
    #[test]
    fn a_pocket_open_to_any_side_of_the_mask_s_box_is_not_a_hole() {
        for open in 0..4 {
            // The ring spans x 4..=10, y 3..=9 of a 16 × 14 image, and is the mask's box.
            let mut mask = GrayImage::new(16, 14);
            for y in 3..=9u32 {
                for x in 4..=10u32 {
                    let sides = [x == 4, y == 3, x == 10, y == 9];
                    if sides.iter().enumerate().any(|(k, &v)| v && k != open) {
                        mask.put_pixel(x, y, Luma([255]));
                    }
                }
            }
            let m = privacy_mask(&mask, 0);
            assert_eq!(m.get_pixel(7, 6).0[0], 0, "open on side {open}: not a hole");
            assert_eq!(m, privacy_mask_reference(&mask, 0), "open on side {open}");
            // Closed, it is one.
            mask.put_pixel([4, 7, 10, 7][open], [6, 3, 6, 9][open], Luma([255]));
            let closed: Vec<(u32, u32)> = match open {
                0 => (3..=9).map(|y| (4, y)).collect(),
                1 => (4..=10).map(|x| (x, 3)).collect(),
                2 => (3..=9).map(|y| (10, y)).collect(),
                _ => (4..=10).map(|x| (x, 9)).collect(),
            };
            for (x, y) in closed {
                mask.put_pixel(x, y, Luma([255]));
            }
            assert_eq!(
                privacy_mask(&mask, 0).get_pixel(7, 6).0[0],
                255,
                "closed: a hole"
            );
        }
    }

    /// Background is 4-connected: a diamond drawn in diagonal steps encloses its middle
    /// (background does not leak between two pixels that touch at a corner). It is wider than
    /// the row gap bound, so the middle is filled as a hole, not as a gap.
    #[test]
    fn a_diagonal_ring_encloses_a_hole() {
        let r = PRIVACY_MAX_GAP_PX as u32;
        let (c, size) = (r + 2, 2 * r + 5);
        let mut mask = GrayImage::new(size, size);
        for k in 0..=r {
            for (x, y) in [
                (c + k, c - r + k),
                (c + r - k, c + k),
                (c - k, c + r - k),
                (c - r + k, c - k),
            ] {
                mask.put_pixel(x, y, Luma([255]));
            }
        }
        let m = privacy_mask(&mask, 0);
        assert_eq!(m.get_pixel(c, c).0[0], 255, "the middle is a hole");
        assert_eq!(m.get_pixel(2, 2).0[0], 0);
        assert_eq!(m, privacy_mask_reference(&mask, 0));
    }

    /// The gap fill's bounds, exactly: a pixel between two mask pixels joins when the row gap
    /// is at most [`PRIVACY_MAX_GAP_PX`] and the column gap at most three times that, and not
    /// one pixel more. The frames are open (no hole), so only the gap rule can join them.
    #[test]
    fn the_gap_fill_stops_at_its_bounds() {
        // Two bars `gap` pixels apart across (rows) or down (columns), joined at their ends
        // by two bars 10 pixels apart, and one pixel missing from each of the first two, so
        // that nothing is closed.
        let frame = |gap: u32, along_rows: bool| {
            let (long, short) = (gap + 2, 12u32);
            let (w, h) = if along_rows {
                (long, short)
            } else {
                (short, long)
            };
            let mut m = GrayImage::new(w, h);
            for k in 0..long {
                for j in [0, short - 1] {
                    let (x, y) = if along_rows { (k, j) } else { (j, k) };
                    m.put_pixel(x, y, Luma([255]));
                }
            }
            for k in (0..short).filter(|&k| k != 5) {
                for j in [0, long - 1] {
                    let (x, y) = if along_rows { (j, k) } else { (k, j) };
                    m.put_pixel(x, y, Luma([255]));
                }
            }
            m
        };
        for (along_rows, bound) in [
            (true, PRIVACY_MAX_GAP_PX as u32),
            (false, 3 * PRIVACY_MAX_GAP_PX as u32),
        ] {
            for (gap, joins) in [(bound, true), (bound + 1, false)] {
                let m = frame(gap, along_rows);
                let out = privacy_mask(&m, 0);
                let (x, y) = if along_rows {
                    (gap / 2, 3)
                } else {
                    (3, gap / 2)
                };
                assert_eq!(
                    out.get_pixel(x, y).0[0] != 0,
                    joins,
                    "gap {gap} along {}",
                    if along_rows { "a row" } else { "a column" }
                );
                assert_eq!(out, privacy_mask_reference(&m, 0));
            }
        }
    }

    #[test]
    fn boxes_cover_each_part_grown_by_a_share_of_its_height() {
        let mut mask = GrayImage::new(100, 100);
        let mut rect = |x0: u32, y0: u32, w: u32, h: u32| {
            for y in y0..y0 + h {
                for x in x0..x0 + w {
                    mask.put_pixel(x, y, Luma([255]));
                }
            }
        };
        // A person 40 px tall (its box grows by 4 px at 0.1), an L-shaped part (its box holds
        // the corner it leaves empty) and a part at the image's corner (clamped).
        rect(10, 20, 20, 40);
        rect(60, 10, 4, 20);
        rect(60, 26, 20, 4);
        rect(0, 90, 3, 10);
        let on = |m: &GrayImage| m.pixels().filter(|p| p.0[0] != 0).count();
        let exact = privacy_boxes(&mask, 0, 0.0).unwrap();
        assert_eq!(on(&exact), 20 * 40 + 20 * 20 + 3 * 10);
        assert_eq!(exact.get_pixel(79, 10).0[0], 255, "the L's empty corner");
        let grown = privacy_boxes(&mask, 0, 0.1).unwrap();
        let want = |x: u32, y: u32| {
            (6..34).contains(&x) && (16..64).contains(&y)
                || (58..82).contains(&x) && (8..32).contains(&y)
                || x < 4 && y >= 89
        };
        for (x, y, p) in grown.enumerate_pixels() {
            assert_eq!(p.0[0] != 0, want(x, y), "({x}, {y})");
        }
        // The margin grows the outline before its box is taken.
        let margin = privacy_boxes(&mask, 2, 0.0).unwrap();
        assert_eq!(margin.get_pixel(8, 18).0[0], 255);
        assert_eq!(margin.get_pixel(7, 18).0[0], 0);
        assert_eq!(
            privacy_region(&mask, 2, PrivacyShape::Box { grow: 0.0 }).unwrap(),
            margin
        );
        assert_eq!(
            privacy_region(&mask, 2, PrivacyShape::Outline).unwrap(),
            privacy_mask(&mask, 2)
        );
        for bad in [-0.1, 1.5, f64::NAN, f64::INFINITY] {
            let e = privacy_boxes(&mask, 0, bad).unwrap_err().to_string();
            assert!(e.contains("growth"), "{bad}: {e}");
        }
        assert_eq!(
            on(&privacy_boxes(&GrayImage::new(5, 4), 3, 1.0).unwrap()),
            0
        );
    }

    #[test]
    fn the_privacy_mask_fills_holes_and_grows_by_the_margin() {
        // A ring (a person whose middle both cameras missed) and a lone pixel.
        let mut mask = GrayImage::new(12, 10);
        for y in 2..7 {
            for x in 2..7 {
                let edge = x == 2 || x == 6 || y == 2 || y == 6;
                mask.put_pixel(x, y, image::Luma([if edge { 255 } else { 0 }]));
            }
        }
        mask.put_pixel(10, 8, image::Luma([255]));
        let same = privacy_mask(&mask, 0);
        assert_eq!(same.get_pixel(4, 4).0[0], 255, "the hole is filled");
        assert_eq!(same.get_pixel(7, 4).0[0], 0, "nothing grows with no margin");
        let on = |m: &GrayImage| m.pixels().filter(|p| p.0[0] != 0).count();
        assert_eq!(on(&same), 25 + 1);
        let grown = privacy_mask(&mask, 1);
        // The 5x5 square grows to 7x7 and the lone pixel to a 3x3 clipped at the border
        // (columns 9..=11, rows 7..=9).
        assert_eq!(on(&grown), 49 + 9);
        assert_eq!(grown.get_pixel(1, 1).0[0], 255);
        assert_eq!(grown.get_pixel(0, 0).0[0], 0);
        assert_eq!(grown.get_pixel(11, 9).0[0], 255);
        // A background pocket open to the border is not a hole.
        let mut cup = GrayImage::new(8, 8);
        for y in 2..8 {
            cup.put_pixel(2, y, image::Luma([255]));
            cup.put_pixel(5, y, image::Luma([255]));
        }
        assert_eq!(privacy_mask(&cup, 0).get_pixel(3, 4).0[0], 0);
        // A strip missed inside a limb, open at the bottom: in a short gap along its rows and
        // its columns, so filled; the space beside the limb is in no column gap, and a gap
        // wider than the limit is left.
        let mut limb = GrayImage::new(40, 20);
        for y in 2..14 {
            for x in (4..12).chain([20]) {
                let missed = (7..9).contains(&x) && y >= 6;
                if !missed {
                    limb.put_pixel(x, y, image::Luma([255]));
                }
            }
        }
        for x in 4..12 {
            limb.put_pixel(x, 14, image::Luma([255]));
        }
        let m = privacy_mask(&limb, 0);
        assert_eq!(m.get_pixel(7, 10).0[0], 255, "the missed strip is hidden");
        assert_eq!(m.get_pixel(15, 10).0[0], 0, "beside the limb is not");
        let mut far = GrayImage::new(PRIVACY_MAX_GAP_PX as u32 + 8, 6);
        for y in 0..6 {
            far.put_pixel(1, y, image::Luma([255]));
            far.put_pixel(2 + PRIVACY_MAX_GAP_PX as u32 + 1, y, image::Luma([255]));
        }
        for x in 1..=(2 + PRIVACY_MAX_GAP_PX as u32 + 1) {
            far.put_pixel(x, 0, image::Luma([255]));
            far.put_pixel(x, 5, image::Luma([255]));
        }
        // A closed box is a hole: one pixel open at its bottom makes it none, and its inside
        // then lies in column gaps but in row gaps one pixel wider than the limit.
        far.put_pixel(2, 5, image::Luma([0]));
        assert_eq!(
            privacy_mask(&far, 0).get_pixel(5, 3).0[0],
            0,
            "a wide gap stays"
        );
        let mut near = far.clone();
        for y in 0..6 {
            near.put_pixel(2 + PRIVACY_MAX_GAP_PX as u32 + 1, y, image::Luma([0]));
            near.put_pixel(2 + PRIVACY_MAX_GAP_PX as u32, y, image::Luma([255]));
        }
        assert_eq!(
            privacy_mask(&near, 0).get_pixel(5, 3).0[0],
            255,
            "a gap at the limit"
        );
        assert_eq!(privacy_mask(&GrayImage::new(0, 4), 3).dimensions(), (0, 4));
        // A margin beyond the morphology's largest element grows in steps, to the same square.
        let mut dot = GrayImage::new(200, 200);
        dot.put_pixel(100, 100, image::Luma([255]));
        let big = privacy_mask(&dot, MAX_RADIUS + 6);
        let side = 2 * (MAX_RADIUS + 6) as usize + 1;
        assert_eq!(on(&big), side * side);
    }

    #[test]
    fn fill_and_remove_touch_exactly_the_mask() {
        for mode in [PrivacyMode::Fill { color: [9, 8, 7] }, PrivacyMode::Remove] {
            let (orig, mask, bg) = scene();
            let mut f = orig.clone();
            apply_privacy(&mut f, &mask, mode, Some(&bg)).unwrap();
            for (x, y, p) in f.enumerate_pixels() {
                let want = if mask.get_pixel(x, y)[0] == 0 {
                    *orig.get_pixel(x, y)
                } else if mode == PrivacyMode::Remove {
                    *bg.get_pixel(x, y)
                } else {
                    Rgb([9, 8, 7])
                };
                assert_eq!(*p, want, "{mode:?} at {x},{y}");
            }
        }
    }

    #[test]
    fn blur_and_pixelate_change_the_inside_only() {
        for mode in [
            PrivacyMode::Blur { radius: 3 },
            PrivacyMode::Pixelate { block: 4 },
        ] {
            let (orig, mask, _) = scene();
            let mut f = orig.clone();
            apply_privacy(&mut f, &mask, mode, None).unwrap();
            let mut changed = 0;
            for (x, y, p) in f.enumerate_pixels() {
                if mask.get_pixel(x, y)[0] == 0 {
                    assert_eq!(p, orig.get_pixel(x, y));
                } else if p != orig.get_pixel(x, y) {
                    changed += 1;
                }
            }
            assert!(changed > 20, "{mode:?} changed only {changed}");
        }
    }

    #[test]
    fn errors_on_size_mismatch_and_missing_background() {
        let (mut f, _, _) = scene();
        let small = GrayImage::new(3, 3);
        assert!(matches!(
            apply_privacy(&mut f, &small, PrivacyMode::default(), None),
            Err(Error::SizeMismatch { .. })
        ));
        let (mut f, mask, _) = scene();
        assert!(apply_privacy(&mut f, &mask, PrivacyMode::Remove, None).is_err());
    }
}
