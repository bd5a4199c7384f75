//! Binary morphology on [`Mask`]s (paper §6: cleaning the local foreground before blobs).
//!
//! A structuring element is decomposed into horizontal segments, one per row offset dy
//! with half-width w(dy); erosion is the AND over dy of the row-eroded mask shifted by dy
//! (dilation the OR of row-dilations). Written by hand on bit-packed rows (64 pixels a
//! word): the mask is packed once, a chain of steps (opening then closing) runs on words,
//! and the result is unpacked once. The cost is O(radius) word operations per 64 pixels and
//! row offset, which suits the small radii used for mask cleaning. (The byte version before
//! it skipped empty rows with a branch per row and offset: a tenth of the pipeline's
//! mispredicted branches, in callgrind's simulation.)
//!
//! Border: pixels outside the image neither erode nor dilate (erosion treats them as
//! foreground, dilation as background), so a person touching the frame edge keeps its
//! extent.

use crate::mask::{Mask, BG, FG};
use crate::{Error, Result};

/// Largest accepted structuring-element radius (a 129×129 window).
pub const MAX_RADIUS: u32 = 64;

/// Shape of a structuring element, by radius (radius 1 = 3×3 window).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum StructuringElement {
    /// (2r+1)×(2r+1) square.
    Square(u32),
    /// Plus sign with arms of length r.
    Cross(u32),
    /// Pixels with dx² + dy² ≤ r².
    Disc(u32),
}

impl StructuringElement {
    pub fn radius(&self) -> u32 {
        match *self {
            StructuringElement::Square(r)
            | StructuringElement::Cross(r)
            | StructuringElement::Disc(r) => r,
        }
    }

    /// Half-width of the element's row at offset dy ∈ [−r, r].
    fn half_width(&self, dy: i64) -> usize {
        let r = self.radius() as i64;
        match *self {
            StructuringElement::Square(_) => r as usize,
            StructuringElement::Cross(_) => {
                if dy == 0 {
                    r as usize
                } else {
                    0
                }
            }
            StructuringElement::Disc(_) => {
                let mut w = 0i64;
                while (w + 1) * (w + 1) + dy * dy <= r * r {
                    w += 1;
                }
                w as usize
            }
        }
    }

    /// Whether (dx, dy) belongs to the element.
    pub fn contains(&self, dx: i64, dy: i64) -> bool {
        let r = self.radius() as i64;
        dy.abs() <= r && dx.unsigned_abs() as usize <= self.half_width(dy)
    }

    fn validate(&self) -> Result<()> {
        if self.radius() > MAX_RADIUS {
            return Err(Error::invalid(
                "structuring element radius",
                format!("{}; at most {MAX_RADIUS}", self.radius()),
            ));
        }
        Ok(())
    }
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Op {
    Erode,
    Dilate,
}

/// Guard words either side of a packed row: a shift of up to 64 pixels reads one word and
/// the next beyond it.
const GUARD: usize = 2;

/// A bit-packed mask with guards: pixel `x` of row `y` is bit `x % 64` of word
/// `(y + guard_rows) * stride + GUARD + x / 64`. The guard words, the guard rows above and
/// below, and the bits past the width are set to the next operation's neutral value before
/// it runs (outside pixels neither erode nor dilate), so that each step is a few loops over
/// the whole buffer with no row ends or image borders to test.
#[derive(Debug, Clone, Default)]
struct Bits {
    w: usize,
    h: usize,
    words: usize,
    stride: usize,
    guard_rows: usize,
    data: Vec<u64>,
}

impl Bits {
    /// Sizes the buffer (every word is written before it is read, so nothing is cleared).
    fn shape(&mut self, w: usize, h: usize, guard_rows: usize) {
        self.w = w;
        self.h = h;
        self.words = w.div_ceil(64);
        self.stride = self.words + 2 * GUARD;
        self.guard_rows = guard_rows;
        self.data.resize(self.stride * (h + 2 * guard_rows), 0);
    }

    fn same_shape(&mut self, o: &Bits) {
        self.shape(o.w, o.h, o.guard_rows);
    }

    /// Word index of row `y`'s first pixel.
    fn start(&self, y: usize) -> usize {
        (y + self.guard_rows) * self.stride + GUARD
    }

    /// Everything outside the image (guards, guard rows, bits past the width) to `fill`.
    #[inline(always)]
    fn set_outside(&mut self, fill: u64) {
        let (s, g, words, h) = (self.stride, self.guard_rows, self.words, self.h);
        let tail = self.w % 64;
        let valid = if tail == 0 { !0u64 } else { (1u64 << tail) - 1 };
        self.data[..g * s].fill(fill);
        self.data[(g + h) * s..].fill(fill);
        for row in self.data[g * s..(g + h) * s].chunks_exact_mut(s) {
            row[..GUARD].fill(fill);
            row[GUARD + words..].fill(fill);
            if words > 0 {
                let last = &mut row[GUARD + words - 1];
                *last = (*last & valid) | (fill & !valid);
            }
        }
    }

    /// Packs rows `rows` of a mask (its codes are 0 and 255 only) as a mask of those rows.
    #[inline(always)]
    fn pack(&mut self, m: &Mask, rows: std::ops::Range<usize>, guard_rows: usize) {
        let w = m.width() as usize;
        self.shape(w, rows.len(), guard_rows);
        if w == 0 {
            return;
        }
        let raw = &m.as_raw()[rows.start * w..rows.end * w];
        for (y, src) in raw.chunks_exact(w).enumerate() {
            let at = self.start(y);
            for (chunk, word) in src.chunks(64).zip(&mut self.data[at..at + self.words]) {
                // Masks are mostly background: a whole word of it is one vector test.
                if chunk.iter().fold(0, |a, &b| a | b) == 0 {
                    *word = 0;
                    continue;
                }
                let mut bytes = chunk.chunks_exact(8);
                let mut v = 0u64;
                for (k, eight) in (&mut bytes).enumerate() {
                    let eight = u64::from_le_bytes(eight.try_into().expect("8 bytes"));
                    v |= (gather8(eight) as u64) << (8 * k);
                }
                let done = chunk.len() - bytes.remainder().len();
                for (k, &b) in bytes.remainder().iter().enumerate() {
                    v |= ((b != 0) as u64) << (done + k);
                }
                *word = v;
            }
        }
    }

    /// Writes the packed pixels into rows `first..` of a mask of the same width (0 / 255).
    #[inline(always)]
    fn unpack(&self, m: &mut Mask, first: usize) {
        let w = self.w;
        if w == 0 {
            return;
        }
        let raw = &mut m.as_raw_mut()[first * w..(first + self.h) * w];
        for (y, dst) in raw.chunks_exact_mut(w).enumerate() {
            let at = self.start(y);
            for (chunk, &word) in dst.chunks_mut(64).zip(&self.data[at..at + self.words]) {
                if word == 0 {
                    chunk.fill(BG);
                    continue;
                }
                let full = chunk.len() / 8 * 8;
                let (eights, rest) = chunk.split_at_mut(full);
                for (k, eight) in eights.chunks_exact_mut(8).enumerate() {
                    eight.copy_from_slice(&SPREAD[(word >> (8 * k)) as u8 as usize].to_le_bytes());
                }
                for (k, b) in rest.iter_mut().enumerate() {
                    *b = if (word >> (full + k)) & 1 != 0 {
                        FG
                    } else {
                        BG
                    };
                }
            }
        }
    }
}

/// The eight bytes of `v` (each 0 or 255) as eight bits, byte `k` to bit `k`: each byte
/// keeps one distinct bit, and the multiplication sums them into the top byte without carries.
#[inline]
fn gather8(v: u64) -> u8 {
    ((v & 0x8040_2010_0804_0201).wrapping_mul(0x0101_0101_0101_0101) >> 56) as u8
}

/// Per byte value, its eight bits as eight bytes of 0 or 255 (bit `k` to byte `k`).
static SPREAD: [u64; 256] = {
    let mut t = [0u64; 256];
    let mut b = 0;
    while b < 256 {
        let mut k = 0;
        while k < 8 {
            if (b >> k) & 1 != 0 {
                t[b] |= 0xff << (8 * k);
            }
            k += 1;
        }
        b += 1;
    }
    t
};

/// Reusable morphology buffers for one structuring element.
#[derive(Debug, Clone)]
pub struct Morphology {
    se: StructuringElement,
    /// Row offsets and, per offset, the row-filtered plane it reads (`None`: width 0, the
    /// source itself).
    rows: Vec<(i64, Option<usize>)>,
    /// The distinct non-zero half-widths, and one row-filtered plane for each.
    widths: Vec<usize>,
    planes: Vec<Bits>,
    /// The packed source, result and intermediate.
    a: Bits,
    b: Bits,
}

impl Morphology {
    pub fn new(se: StructuringElement) -> Result<Self> {
        se.validate()?;
        let r = se.radius() as i64;
        let mut widths: Vec<usize> = (-r..=r)
            .map(|dy| se.half_width(dy))
            .filter(|&w| w > 0)
            .collect();
        widths.sort_unstable();
        widths.dedup();
        let rows = (-r..=r)
            .map(|dy| (dy, widths.binary_search(&se.half_width(dy)).ok()))
            .collect();
        Ok(Morphology {
            se,
            rows,
            planes: vec![Bits::default(); widths.len()],
            widths,
            a: Bits::default(),
            b: Bits::default(),
        })
    }

    pub fn element(&self) -> StructuringElement {
        self.se
    }

    pub fn erode(&mut self, src: &Mask, dst: &mut Mask) -> Result<()> {
        self.chain(src, dst, &[Op::Erode])
    }

    pub fn dilate(&mut self, src: &Mask, dst: &mut Mask) -> Result<()> {
        self.chain(src, dst, &[Op::Dilate])
    }

    /// Opening (erode then dilate): removes specks smaller than the element.
    pub fn open(&mut self, src: &Mask, dst: &mut Mask) -> Result<()> {
        self.chain(src, dst, &[Op::Erode, Op::Dilate])
    }

    /// Closing (dilate then erode): fills gaps smaller than the element.
    pub fn close(&mut self, src: &Mask, dst: &mut Mask) -> Result<()> {
        self.chain(src, dst, &[Op::Dilate, Op::Erode])
    }

    /// Opening then closing, on the mask packed once (the result is `close(open(src))`).
    pub fn open_close(&mut self, src: &Mask, dst: &mut Mask) -> Result<()> {
        self.chain(src, dst, &[Op::Erode, Op::Dilate, Op::Dilate, Op::Erode])
    }

    #[cfg(test)]
    fn run(&mut self, src: &Mask, dst: &mut Mask, op: Op) -> Result<()> {
        self.chain(src, dst, &[op])
    }

    /// `ops` in turn, on the mask packed once (and unpacked once at the end).
    fn chain(&mut self, src: &Mask, dst: &mut Mask, ops: &[Op]) -> Result<()> {
        src.check_same_size(dst, "morphology output mask")
            .map_err(|_| Error::SizeMismatch {
                what: "morphology output mask".into(),
                got_w: dst.width(),
                got_h: dst.height(),
                want_w: src.width(),
                want_h: src.height(),
            })?;
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked just above).
            unsafe { self.chain_avx2(src, dst, ops) };
            return Ok(());
        }
        self.chain_packed(src, dst, ops);
        Ok(())
    }

    /// [`Self::chain_packed`] compiled for AVX2 (the same word operations, wider; the packing
    /// loops gain most).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn chain_avx2(&mut self, src: &Mask, dst: &mut Mask, ops: &[Op]) {
        self.chain_packed(src, dst, ops)
    }

    /// The body of [`Self::chain`], on masks of one size.
    #[inline(always)]
    fn chain_packed(&mut self, src: &Mask, dst: &mut Mask, ops: &[Op]) {
        // Only the rows that the result can differ from background in are packed and run.
        let Some(rows) = self.reach(src, ops) else {
            dst.fill(false);
            return;
        };
        let w = src.width() as usize;
        let raw = dst.as_raw_mut();
        raw[..rows.start * w].fill(BG);
        raw[rows.end * w..].fill(BG);
        let (mut a, mut b) = (std::mem::take(&mut self.a), std::mem::take(&mut self.b));
        a.pack(src, rows.clone(), self.se.radius() as usize);
        for &op in ops {
            self.step(&mut a, &mut b, op);
            std::mem::swap(&mut a, &mut b);
        }
        a.unpack(dst, rows.start);
        (self.a, self.b) = (a, b);
    }

    /// The rows of `src` that `ops` must run over for an exact result: those of its
    /// foreground widened by the element's radius once per dilation and once more, clipped to
    /// the image (`None`: no foreground, so the result is empty). Every other row is
    /// background in the result. The support of the foreground grows by the radius at each
    /// dilation and never at an erosion, so at every step it stays at least the radius clear
    /// of the cut's edges: there a dilation reads background either way, and an erosion (which treats
    /// the rows beyond the cut as foreground, where the whole mask has background) reaches
    /// only pixels that are background already and stay so, since the element holds its
    /// centre. At the image's own edges the cut is the image's.
    #[inline(always)]
    fn reach(&self, src: &Mask, ops: &[Op]) -> Option<std::ops::Range<usize>> {
        let w = src.width() as usize;
        if w == 0 {
            return None;
        }
        let raw = src.as_raw();
        let busy = |row: &[u8]| row.iter().fold(0, |a, &b| a | b) != 0;
        let first = raw.chunks_exact(w).position(busy)?;
        let last = raw.chunks_exact(w).rposition(busy)?;
        let dilations = ops.iter().filter(|&&op| op == Op::Dilate).count();
        let margin = self.se.radius() as usize * (dilations + 1);
        let h = src.height() as usize;
        Some(first.saturating_sub(margin)..(last + 1 + margin).min(h))
    }

    /// One erosion or dilation of `src` into `out`: each distinct half-width's row filter
    /// over the whole buffer, then the AND (OR) of the filtered planes at the element's row
    /// offsets.
    #[inline(always)]
    fn step(&mut self, src: &mut Bits, out: &mut Bits, op: Op) {
        let fill = if op == Op::Erode { !0u64 } else { 0 };
        src.set_outside(fill);
        for (plane, &hw) in self.planes.iter_mut().zip(&self.widths) {
            plane.same_shape(src);
            row_filter(&src.data, &mut plane.data, hw, op);
        }
        out.same_shape(src);
        let (s, g, h) = (src.stride, src.guard_rows, src.h);
        let o = &mut out.data[g * s..(g + h) * s];
        o.fill(fill);
        for &(dy, plane) in &self.rows {
            // The guard rows hold the neutral value: rows outside the image neither erode
            // nor dilate.
            let from = (g as i64 + dy) as usize * s;
            let inp = match plane {
                None => &src.data[from..from + h * s],
                Some(k) => &self.planes[k].data[from..from + h * s],
            };
            match op {
                Op::Erode => o.iter_mut().zip(inp).for_each(|(o, &v)| *o &= v),
                Op::Dilate => o.iter_mut().zip(inp).for_each(|(o, &v)| *o |= v),
            }
        }
    }
}

/// Word `i` of `out` = AND (erode) or OR (dilate), per pixel, of the packed words' pixels
/// `x − hw ..= x + hw`, along the buffer (the guard words end each row; the first and last
/// [`GUARD`] words, guards themselves, are copied).
#[inline(always)]
fn row_filter(inp: &[u64], out: &mut [u64], hw: usize, op: Op) {
    let n = inp.len().min(out.len());
    out[..n].copy_from_slice(&inp[..n]);
    if n <= 2 * GUARD {
        return;
    }
    for k in 1..=hw {
        let (q, r) = (k / 64, (k % 64) as u32);
        let body = &mut out[GUARD..n - GUARD];
        // Pixel x + k comes from the right, x − k from the left; hw ≤ 64 keeps q + 1 within
        // the guards.
        for (j, o) in body.iter_mut().enumerate() {
            let c = j + GUARD;
            let (right, left) = if r == 0 {
                (inp[c + q], inp[c - q])
            } else {
                (
                    (inp[c + q] >> r) | (inp[c + q + 1] << (64 - r)),
                    (inp[c - q] << r) | (inp[c - q - 1] >> (64 - r)),
                )
            };
            match op {
                Op::Erode => *o &= right & left,
                Op::Dilate => *o |= right | left,
            }
        }
    }
}

/// Opening with a fresh buffer set (convenience; reuse a [`Morphology`] per frame).
pub fn open(src: &Mask, se: StructuringElement) -> Result<Mask> {
    let mut dst = Mask::new(src.width(), src.height());
    Morphology::new(se)?.open(src, &mut dst)?;
    Ok(dst)
}

/// Closing with a fresh buffer set.
pub fn close(src: &Mask, se: StructuringElement) -> Result<Mask> {
    let mut dst = Mask::new(src.width(), src.height());
    Morphology::new(se)?.close(src, &mut dst)?;
    Ok(dst)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Definition-level reference: min / max over the element, outside pixels ignored.
    fn reference(src: &Mask, se: StructuringElement, op: Op) -> Mask {
        let (w, h) = (src.width() as i64, src.height() as i64);
        let r = se.radius() as i64;
        let mut out = Mask::new(src.width(), src.height());
        for y in 0..h {
            for x in 0..w {
                let mut v = op == Op::Erode;
                for dy in -r..=r {
                    for dx in -r..=r {
                        let (xx, yy) = (x + dx, y + dy);
                        if !se.contains(dx, dy) || xx < 0 || yy < 0 || xx >= w || yy >= h {
                            continue;
                        }
                        let p = src.get(xx as u32, yy as u32);
                        v = if op == Op::Erode { v && p } else { v || p };
                    }
                }
                out.set(x as u32, y as u32, v);
            }
        }
        out
    }

    fn se_strategy() -> impl Strategy<Value = StructuringElement> {
        (0u32..4, 0u8..3).prop_map(|(r, k)| match k {
            0 => StructuringElement::Square(r),
            1 => StructuringElement::Cross(r),
            _ => StructuringElement::Disc(r),
        })
    }

    proptest! {
        #[test]
        fn matches_definition(
            w in 1u32..20, h in 1u32..20, bits in proptest::collection::vec(any::<bool>(), 400),
            se in se_strategy(),
        ) {
            let mut m = Mask::new(w, h);
            for y in 0..h { for x in 0..w { m.set(x, y, bits[(y * 20 + x) as usize]); } }
            let mut morph = Morphology::new(se).unwrap();
            let mut out = Mask::new(w, h);
            morph.erode(&m, &mut out).unwrap();
            prop_assert_eq!(&out, &reference(&m, se, Op::Erode));
            morph.dilate(&m, &mut out).unwrap();
            prop_assert_eq!(&out, &reference(&m, se, Op::Dilate));
            // Opening is anti-extensive, closing extensive.
            morph.open(&m, &mut out).unwrap();
            prop_assert!(out.as_raw().iter().zip(m.as_raw()).all(|(&o, &i)| o <= i));
            morph.close(&m, &mut out).unwrap();
            prop_assert!(out.as_raw().iter().zip(m.as_raw()).all(|(&o, &i)| o >= i));
        }

        /// The portable body and the build `chain` dispatches to (AVX2 where the CPU has it)
        /// give the same mask, on random masks wide enough for whole and partial words.
        #[test]
        fn the_portable_chain_is_the_dispatched_one(
            w in 1u32..150, h in 1u32..12, seed in any::<u64>(), se in se_strategy(),
            opening_first in any::<bool>(),
        ) {
            let mut rng = crate::rng::Rng::new(seed);
            let mut m = Mask::new(w, h);
            for y in 0..h { for x in 0..w { m.set(x, y, rng.uniform() < 0.4); } }
            let ops: &[Op] = if opening_first {
                &[Op::Erode, Op::Dilate, Op::Dilate, Op::Erode]
            } else {
                &[Op::Dilate, Op::Erode]
            };
            #[cfg(target_arch = "x86_64")]
            if !std::arch::is_x86_feature_detected!("avx2") {
                println!("no AVX2 on this CPU: the portable chain is compared with itself");
            }
            let mut morph = Morphology::new(se).unwrap();
            let (mut a, mut b) = (Mask::new(w, h), Mask::new(w, h));
            morph.chain(&m, &mut a, ops).unwrap();
            b.fill(true);
            morph.chain_packed(&m, &mut b, ops);
            prop_assert_eq!(a, b);
        }

        /// Mostly empty masks (a few boxes), where whole rows are skipped; the same element
        /// reused across masks of two sizes.
        #[test]
        fn matches_definition_on_sparse_masks(
            w in 1u32..40, h in 1u32..40, se in se_strategy(),
            boxes in proptest::collection::vec((0u32..40, 0u32..40, 1u32..12, 1u32..12), 0..3),
        ) {
            let mut morph = Morphology::new(se).unwrap();
            for (w, h) in [(w, h), (h, w)] {
                let mut m = Mask::new(w, h);
                for &(bx, by, bw, bh) in &boxes {
                    for y in by..(by + bh).min(h) {
                        for x in bx..(bx + bw).min(w) {
                            m.set(x, y, true);
                        }
                    }
                }
                let mut out = Mask::new(w, h);
                for op in [Op::Erode, Op::Dilate] {
                    morph.run(&m, &mut out, op).unwrap();
                    prop_assert_eq!(&out, &reference(&m, se, op));
                }
                let mut tmp = Mask::new(w, h);
                morph.close(&m, &mut out).unwrap();
                morph.run(&m, &mut tmp, Op::Dilate).unwrap();
                prop_assert_eq!(&out, &reference(&tmp, se, Op::Erode));
            }
        }

        /// A few boxes (or thin bars) in a tall mask, so that only some rows are run: every
        /// chain equals the definition applied op by op over the whole mask, with the
        /// foreground near the cut's edges and the image's. The output starts dirty, so rows
        /// left unwritten would show.
        #[test]
        fn chains_over_the_foreground_rows_equal_the_definition(
            w in 1u32..150, h in 1u32..70,
            se in (0u32..7, 0u8..3).prop_map(|(r, k)| match k {
                0 => StructuringElement::Square(r),
                1 => StructuringElement::Cross(r),
                _ => StructuringElement::Disc(r),
            }),
            boxes in proptest::collection::vec((0u32..150, 0u32..70, 1u32..40, 1u32..4), 0..3),
        ) {
            let mut m = Mask::new(w, h);
            for &(bx, by, bw, bh) in &boxes {
                for y in by..(by + bh).min(h) {
                    for x in bx..(bx + bw).min(w) {
                        m.set(x, y, true);
                    }
                }
            }
            let mut morph = Morphology::new(se).unwrap();
            let chains: [&[Op]; 4] = [
                &[Op::Erode, Op::Dilate],
                &[Op::Dilate, Op::Erode],
                &[Op::Erode, Op::Dilate, Op::Dilate, Op::Erode],
                &[Op::Dilate, Op::Dilate, Op::Erode, Op::Erode],
            ];
            for ops in chains {
                let mut want = m.clone();
                for &op in ops {
                    want = reference(&want, se, op);
                }
                let mut out = Mask::new(w, h);
                out.fill(true);
                morph.chain(&m, &mut out, ops).unwrap();
                prop_assert_eq!(&out, &want);
            }
        }
    }

    /// Rows of several words (the shifts that cross a word, and the bits past the width),
    /// and half-widths up to a whole word.
    #[test]
    fn packed_rows_across_words_match_the_definition() {
        let mut rng = crate::rng::Rng::new(5);
        let sizes = [(63u32, 3u32), (64, 4), (65, 3), (129, 5), (200, 4)];
        // Sparse masks test dilation, dense ones erosion.
        for ((w, h), density) in sizes
            .into_iter()
            .flat_map(|s| [(s, 0.05), (s, 0.5), (s, 0.97)])
        {
            let mut m = Mask::new(w, h);
            for y in 0..h {
                for x in 0..w {
                    m.set(x, y, rng.uniform() < density);
                }
            }
            for se in [
                StructuringElement::Square(1),
                StructuringElement::Disc(3),
                StructuringElement::Cross(63),
                StructuringElement::Square(64),
            ] {
                let mut morph = Morphology::new(se).unwrap();
                let mut out = Mask::new(w, h);
                for op in [Op::Erode, Op::Dilate] {
                    morph.run(&m, &mut out, op).unwrap();
                    assert_eq!(out, reference(&m, se, op), "{w}x{h} {se:?}");
                }
                let (mut opened, mut want) = (Mask::new(w, h), Mask::new(w, h));
                morph.open(&m, &mut opened).unwrap();
                morph.close(&opened, &mut want).unwrap();
                morph.open_close(&m, &mut out).unwrap();
                assert_eq!(out, want, "{w}x{h} {se:?}: open_close is close(open)");
            }
        }
    }

    /// One pixel set (dilation) or unset (erosion) anywhere in a row of four words: every
    /// shift, up to a whole word, lands where the definition puts it.
    #[test]
    fn one_pixel_spreads_by_the_element_across_words() {
        for se in [
            StructuringElement::Cross(64),
            StructuringElement::Square(2),
            StructuringElement::Disc(2),
        ] {
            let mut morph = Morphology::new(se).unwrap();
            for x0 in [0u32, 1, 62, 63, 64, 65, 127, 128, 130, 199] {
                for op in [Op::Erode, Op::Dilate] {
                    let mut m = Mask::new(200, 3);
                    m.fill(op == Op::Erode);
                    m.set(x0, 1, op == Op::Dilate);
                    let mut out = Mask::new(200, 3);
                    morph.run(&m, &mut out, op).unwrap();
                    assert_eq!(out, reference(&m, se, op), "{se:?} pixel {x0}");
                }
            }
        }
    }

    #[test]
    fn disc_shape_and_opening_removes_specks() {
        let d = StructuringElement::Disc(2);
        assert!(d.contains(2, 0) && d.contains(1, 1) && !d.contains(2, 1) && !d.contains(2, 2));
        let mut m = Mask::new(12, 12);
        m.set(1, 1, true);
        for y in 4..10 {
            for x in 4..10 {
                m.set(x, y, true);
            }
        }
        let o = open(&m, StructuringElement::Square(1)).unwrap();
        assert!(!o.get(1, 1));
        assert_eq!(o.count_foreground(), 36);
        let mut gap = m.clone();
        gap.set(6, 6, false);
        let c = close(&gap, StructuringElement::Cross(1)).unwrap();
        assert!(c.get(6, 6));
    }

    #[test]
    fn errors() {
        assert!(Morphology::new(StructuringElement::Disc(1000)).is_err());
        let mut m = Morphology::new(StructuringElement::Square(1)).unwrap();
        let e = m.erode(&Mask::new(4, 4), &mut Mask::new(3, 4)).unwrap_err();
        assert!(matches!(
            e,
            Error::SizeMismatch {
                got_w: 3,
                want_w: 4,
                ..
            }
        ));
    }
}
