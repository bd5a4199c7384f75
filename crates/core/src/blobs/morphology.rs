//! Binary morphology on [`Mask`]s (paper §6: cleaning the local foreground before blobs).
//!
//! A structuring element is decomposed into horizontal segments, one per row offset dy
//! with half-width w(dy); erosion is the AND over dy of the row-eroded mask shifted by dy
//! (dilation the OR of row-dilations). Each step is a plain loop over byte slices, which
//! the compiler vectorises; the cost is O(radius) per pixel and row offset, which suits the
//! small radii used for mask cleaning.
//!
//! Border: pixels outside the image neither erode nor dilate (erosion treats them as
//! foreground, dilation as background), so a person touching the frame edge keeps its
//! extent.

use crate::mask::Mask;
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

/// Reusable morphology buffers for one structuring element.
#[derive(Debug, Clone)]
pub struct Morphology {
    se: StructuringElement,
    /// Row offsets and their half-widths, and the distinct half-widths.
    rows: Vec<(i64, usize)>,
    widths: Vec<usize>,
    /// One row-filtered image per distinct width.
    planes: Vec<Vec<u8>>,
    /// Per source row: any pixel set (an empty row filters to an empty row).
    row_set: Vec<bool>,
    tmp: Mask,
}

impl Morphology {
    pub fn new(se: StructuringElement) -> Result<Self> {
        se.validate()?;
        let r = se.radius() as i64;
        let rows: Vec<(i64, usize)> = (-r..=r).map(|dy| (dy, se.half_width(dy))).collect();
        let mut widths: Vec<usize> = rows.iter().map(|&(_, w)| w).collect();
        widths.sort_unstable();
        widths.dedup();
        Ok(Morphology {
            se,
            rows,
            planes: vec![Vec::new(); widths.len()],
            widths,
            row_set: Vec::new(),
            tmp: Mask::new(0, 0),
        })
    }

    pub fn element(&self) -> StructuringElement {
        self.se
    }

    pub fn erode(&mut self, src: &Mask, dst: &mut Mask) -> Result<()> {
        self.run(src, dst, Op::Erode)
    }

    pub fn dilate(&mut self, src: &Mask, dst: &mut Mask) -> Result<()> {
        self.run(src, dst, Op::Dilate)
    }

    /// Opening (erode then dilate): removes specks smaller than the element.
    pub fn open(&mut self, src: &Mask, dst: &mut Mask) -> Result<()> {
        let mut tmp = std::mem::replace(&mut self.tmp, Mask::new(0, 0));
        if tmp.dimensions() != src.dimensions() {
            tmp = Mask::new(src.width(), src.height());
        }
        let r = self
            .run(src, &mut tmp, Op::Erode)
            .and_then(|_| self.run(&tmp, dst, Op::Dilate));
        self.tmp = tmp;
        r
    }

    /// Closing (dilate then erode): fills gaps smaller than the element.
    pub fn close(&mut self, src: &Mask, dst: &mut Mask) -> Result<()> {
        let mut tmp = std::mem::replace(&mut self.tmp, Mask::new(0, 0));
        if tmp.dimensions() != src.dimensions() {
            tmp = Mask::new(src.width(), src.height());
        }
        let r = self
            .run(src, &mut tmp, Op::Dilate)
            .and_then(|_| self.run(&tmp, dst, Op::Erode));
        self.tmp = tmp;
        r
    }

    fn run(&mut self, src: &Mask, dst: &mut Mask, op: Op) -> Result<()> {
        src.check_same_size(dst, "morphology output mask")
            .map_err(|_| Error::SizeMismatch {
                what: "morphology output mask".into(),
                got_w: dst.width(),
                got_h: dst.height(),
                want_w: src.width(),
                want_h: src.height(),
            })?;
        let (w, h) = (src.width() as usize, src.height() as usize);
        let s = src.as_raw();
        // Masks are mostly empty: an empty row stays empty through the row filter, ends an
        // erosion that reads it, and adds nothing to a dilation, so those rows are skipped
        // (the result is the same bytes).
        self.row_set.clear();
        self.row_set
            .extend((0..h).map(|y| s[y * w..(y + 1) * w].iter().fold(0u8, |a, &v| a | v) != 0));
        // Only the set rows of a plane are written and read (an empty source row is skipped
        // below), and width 0 reads the source itself: no whole-image copies.
        for (plane, &hw) in self.planes.iter_mut().zip(&self.widths) {
            if hw == 0 {
                continue;
            }
            plane.resize(w * h, 0);
            for y in (0..h).filter(|&y| self.row_set[y]) {
                let row_in = &s[y * w..(y + 1) * w];
                let row_out = &mut plane[y * w..(y + 1) * w];
                row_out.copy_from_slice(row_in);
                row_filter(row_in, row_out, hw, op);
            }
        }
        let d = dst.as_raw_mut();
        let init = if op == Op::Erode { 255 } else { 0 };
        for y in 0..h {
            let out = &mut d[y * w..(y + 1) * w];
            let read = self
                .rows
                .iter()
                .map(|&(dy, _)| y as i64 + dy)
                .filter(|&yy| yy >= 0 && yy < h as i64);
            let empty = match op {
                Op::Erode => read.clone().any(|yy| !self.row_set[yy as usize]),
                Op::Dilate => read.clone().all(|yy| !self.row_set[yy as usize]),
            };
            if empty {
                out.fill(0);
                continue;
            }
            out.fill(init);
            for &(dy, hw) in &self.rows {
                let yy = y as i64 + dy;
                // An empty row adds nothing to a dilation (and an erosion reading one was
                // emptied above).
                if yy < 0 || yy >= h as i64 || !self.row_set[yy as usize] {
                    continue;
                }
                let yy = yy as usize;
                let row = if hw == 0 {
                    &s[yy * w..(yy + 1) * w]
                } else {
                    let k = self.widths.binary_search(&hw).unwrap_or(0);
                    &self.planes[k][yy * w..(yy + 1) * w]
                };
                match op {
                    Op::Erode => out.iter_mut().zip(row).for_each(|(o, &v)| *o &= v),
                    Op::Dilate => out.iter_mut().zip(row).for_each(|(o, &v)| *o |= v),
                }
            }
        }
        Ok(())
    }
}

/// `out[x]` = AND (erode) or OR (dilate) of `inp[x−hw ..= x+hw]`, ignoring outside pixels.
/// `out` arrives as a copy of `inp`.
fn row_filter(inp: &[u8], out: &mut [u8], hw: usize, op: Op) {
    let n = inp.len();
    for k in 1..=hw.min(n.saturating_sub(1)) {
        let (a, b) = (&mut out[..n - k], &inp[k..]);
        let (c, e) = (&inp[..n - k], k);
        match op {
            Op::Erode => {
                a.iter_mut().zip(b).for_each(|(o, &v)| *o &= v);
                out[e..].iter_mut().zip(c).for_each(|(o, &v)| *o &= v);
            }
            Op::Dilate => {
                a.iter_mut().zip(b).for_each(|(o, &v)| *o |= v);
                out[e..].iter_mut().zip(c).for_each(|(o, &v)| *o |= v);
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
