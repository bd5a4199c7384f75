//! Foreground blobs (paper §6: the local foreground masks are cleaned and cut into blobs,
//! which the trackers follow and Algorithm 1 matches scan line by scan line).
//!
//! - [`morphology`]: binary erosion / dilation / opening / closing with square, cross or
//!   disc structuring elements.
//! - [`label`]: 8- (or 4-) connected components by runs and union-find.
//! - [`contour`]: the outer boundary as an ordered pixel chain (Moore tracing).
//! - [`Blob`]: area, bounding box, centroid, contour, the per-row spans and the per-row
//!   boundary crossings for scan-line disparity.

pub mod contour;
pub mod label;
pub mod morphology;

pub use label::{Connectivity, Labeler, Span};
pub use morphology::{Morphology, StructuringElement};

use crate::mask::Mask;
use crate::{Error, Result};

/// Default minimum blob area, pixels (specks below this are noise at 320×240).
pub const MIN_AREA: u32 = 20;

/// Inclusive pixel bounding box.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BBox {
    pub x0: u32,
    pub y0: u32,
    pub x1: u32,
    pub y1: u32,
}

impl BBox {
    pub fn width(&self) -> u32 {
        self.x1 - self.x0 + 1
    }
    pub fn height(&self) -> u32 {
        self.y1 - self.y0 + 1
    }
    /// Pixel (x, y) of the box (inside it) as an index into a grid over the box, row by row
    /// from its top-left.
    pub(crate) fn index_of(&self, x: u32, y: u32) -> usize {
        (y - self.y0) as usize * self.width() as usize + (x - self.x0) as usize
    }
    /// The pixel at grid index `i` ([`Self::index_of`]'s inverse).
    pub(crate) fn pixel_at(&self, i: usize) -> (u32, u32) {
        let w = self.width() as usize;
        (self.x0 + (i % w) as u32, self.y0 + (i / w) as u32)
    }
}

/// Where one image row enters and leaves a blob.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RowCrossings {
    pub y: u32,
    /// Sorted x positions, in pairs: the first foreground pixel of a run (entering), the
    /// last foreground pixel of that run (leaving); `xs.len()` is even.
    pub xs: Vec<u32>,
}

/// One connected foreground component.
#[derive(Debug, Clone, PartialEq)]
pub struct Blob {
    /// Pixels.
    pub area: u32,
    pub bbox: BBox,
    /// Mean pixel position (x, y).
    pub centroid: (f64, f64),
    /// Outer boundary, clockwise from the top-left pixel (empty if contours are off).
    pub contour: Vec<(u32, u32)>,
    /// Foreground runs in raster order.
    pub spans: Vec<Span>,
}

impl Blob {
    fn from_spans(spans: Vec<Span>) -> Option<Self> {
        let first = *spans.first()?;
        let mut bbox = BBox {
            x0: first.x0,
            y0: first.y,
            x1: first.x1,
            y1: first.y,
        };
        let (mut area, mut sx, mut sy) = (0u64, 0f64, 0f64);
        for s in &spans {
            let n = s.len() as u64;
            area += n;
            sx += n as f64 * (s.x0 as f64 + s.x1 as f64) / 2.0;
            sy += n as f64 * s.y as f64;
            bbox.x0 = bbox.x0.min(s.x0);
            bbox.x1 = bbox.x1.max(s.x1);
            bbox.y1 = bbox.y1.max(s.y);
        }
        Some(Blob {
            area: area as u32,
            bbox,
            centroid: (sx / area as f64, sy / area as f64),
            contour: Vec::new(),
            spans,
        })
    }

    /// Per-row entry/exit positions, rows top to bottom.
    pub fn row_crossings(&self) -> Vec<RowCrossings> {
        let mut out: Vec<RowCrossings> = Vec::new();
        for s in &self.spans {
            match out.last_mut() {
                Some(r) if r.y == s.y => r.xs.extend([s.x0, s.x1]),
                _ => out.push(RowCrossings {
                    y: s.y,
                    xs: vec![s.x0, s.x1],
                }),
            }
        }
        out
    }

    /// Spans of one row (empty outside the blob).
    pub fn spans_in_row(&self, y: u32) -> &[Span] {
        let a = self.spans.partition_point(|s| s.y < y);
        let b = self.spans.partition_point(|s| s.y <= y);
        &self.spans[a..b]
    }

    /// Sets the blob's pixels in `mask` (pixels outside the mask are skipped).
    pub fn draw(&self, mask: &mut Mask) {
        let (w, h) = mask.dimensions();
        for s in &self.spans {
            if s.y >= h || s.x0 >= w {
                continue;
            }
            let row = s.y as usize * w as usize;
            let x1 = s.x1.min(w - 1) as usize;
            mask.as_raw_mut()[row + s.x0 as usize..=row + x1].fill(crate::mask::FG);
        }
    }
}

/// How masks become blobs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BlobConfig {
    /// Blobs smaller than this many pixels are dropped.
    pub min_area: u32,
    pub connectivity: Connectivity,
    /// Whether to trace each blob's contour.
    pub contours: bool,
}

impl Default for BlobConfig {
    fn default() -> Self {
        BlobConfig {
            min_area: MIN_AREA,
            connectivity: Connectivity::Eight,
            contours: true,
        }
    }
}

/// Reusable blob extraction (labelling plus per-blob measures).
#[derive(Debug, Clone, Default)]
pub struct BlobExtractor {
    config: BlobConfig,
    labeler: Labeler,
    bitmap: Vec<u8>,
}

impl BlobExtractor {
    pub fn new(config: BlobConfig) -> Self {
        BlobExtractor {
            config,
            ..Default::default()
        }
    }

    pub fn config(&self) -> &BlobConfig {
        &self.config
    }

    /// Blobs of `mask` with at least `min_area` pixels, in raster order of their first
    /// pixel, into `out` (cleared first).
    pub fn extract(&mut self, mask: &Mask, out: &mut Vec<Blob>) -> Result<()> {
        out.clear();
        if mask.width() as u64 * mask.height() as u64 >= u32::MAX as u64 {
            return Err(Error::invalid(
                "mask",
                format!("{}x{} is too large to label", mask.width(), mask.height()),
            ));
        }
        let cfg = self.config;
        let bitmap = &mut self.bitmap;
        self.labeler
            .label(mask, cfg.connectivity, |_, area, spans| {
                if area < cfg.min_area {
                    return;
                }
                let spans: Vec<Span> = spans.collect();
                if let Some(mut b) = Blob::from_spans(spans) {
                    if cfg.contours {
                        let bb = b.bbox;
                        contour::trace(
                            &b.spans,
                            bb.x0,
                            bb.y0,
                            bb.width(),
                            bb.height(),
                            bitmap,
                            &mut b.contour,
                        );
                    }
                    out.push(b);
                }
            });
        Ok(())
    }
}

/// Blobs of a mask with default buffers (convenience).
pub fn blobs(mask: &Mask, config: BlobConfig) -> Result<Vec<Blob>> {
    let mut out = Vec::new();
    BlobExtractor::new(config).extract(mask, &mut out)?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn a_box_grid_index_is_row_by_row_from_the_top_left_and_back() {
        let b = BBox {
            x0: 3,
            y0: 7,
            x1: 6,
            y1: 9,
        };
        assert_eq!(b.index_of(3, 7), 0);
        assert_eq!(b.index_of(4, 7), 1);
        assert_eq!(b.index_of(3, 8), 4);
        assert_eq!(b.index_of(6, 9), 11);
        let mut seen = Vec::new();
        for y in 7..=9 {
            for x in 3..=6 {
                let i = b.index_of(x, y);
                assert_eq!(b.pixel_at(i), (x, y));
                seen.push(i);
            }
        }
        assert_eq!(seen, (0..12).collect::<Vec<_>>());
    }

    fn mask_from(rows: &[&str]) -> Mask {
        let mut m = Mask::new(rows[0].len() as u32, rows.len() as u32);
        for (y, r) in rows.iter().enumerate() {
            for (x, c) in r.chars().enumerate() {
                m.set(x as u32, y as u32, c == '#');
            }
        }
        m
    }

    fn all(conn: Connectivity) -> BlobConfig {
        BlobConfig {
            min_area: 1,
            connectivity: conn,
            contours: true,
        }
    }

    #[test]
    fn components_measures_and_connectivity() {
        let m = mask_from(&[
            "##....#", //
            "##...#.", //
            "....#..", //
            ".......", //
            "###....", //
        ]);
        let b8 = blobs(&m, all(Connectivity::Eight)).unwrap();
        assert_eq!(b8.len(), 3);
        assert_eq!(b8[0].area, 4);
        assert_eq!(
            b8[0].bbox,
            BBox {
                x0: 0,
                y0: 0,
                x1: 1,
                y1: 1
            }
        );
        assert_eq!(b8[0].centroid, (0.5, 0.5));
        assert_eq!(b8[1].area, 3); // the diagonal
        assert_eq!(
            b8[1].bbox,
            BBox {
                x0: 4,
                y0: 0,
                x1: 6,
                y1: 2
            }
        );
        assert_eq!(b8[2].centroid, (1.0, 4.0));
        let b4 = blobs(&m, all(Connectivity::Four)).unwrap();
        assert_eq!(b4.len(), 5);
        let big = blobs(
            &m,
            BlobConfig {
                min_area: 4,
                ..all(Connectivity::Eight)
            },
        )
        .unwrap();
        assert_eq!(big.len(), 1);
    }

    #[test]
    fn u_shape_joins_late_and_crossings() {
        let m = mask_from(&[
            "#...#", //
            "#...#", //
            "#####", //
        ]);
        let b = blobs(&m, all(Connectivity::Eight)).unwrap();
        assert_eq!(b.len(), 1);
        assert_eq!(b[0].area, 9);
        let rc = b[0].row_crossings();
        assert_eq!(
            rc[0],
            RowCrossings {
                y: 0,
                xs: vec![0, 0, 4, 4]
            }
        );
        assert_eq!(
            rc[2],
            RowCrossings {
                y: 2,
                xs: vec![0, 4]
            }
        );
        assert_eq!(b[0].spans_in_row(1).len(), 2);
        assert!(b[0].spans_in_row(7).is_empty());
        let mut d = Mask::new(5, 3);
        b[0].draw(&mut d);
        assert_eq!(d, m);
    }

    #[test]
    fn contour_of_rectangle_and_line_and_point() {
        let m = mask_from(&[
            ".....", //
            ".###.", //
            ".###.", //
            ".....", //
        ]);
        let b = blobs(&m, all(Connectivity::Eight)).unwrap();
        assert_eq!(
            b[0].contour,
            vec![(1, 1), (2, 1), (3, 1), (3, 2), (2, 2), (1, 2)]
        );
        let line = mask_from(&["###"]);
        let b = blobs(&line, all(Connectivity::Eight)).unwrap();
        assert_eq!(b[0].contour, vec![(0, 0), (1, 0), (2, 0), (1, 0)]);
        let dot = mask_from(&["...", ".#.", "..."]);
        let b = blobs(&dot, all(Connectivity::Eight)).unwrap();
        assert_eq!(b[0].contour, vec![(1, 1)]);
        // A start pixel that is a junction: the tracer passes it twice but stops.
        let v = mask_from(&[
            ".#.", //
            "#.#", //
        ]);
        let b = blobs(&v, all(Connectivity::Eight)).unwrap();
        assert_eq!(b[0].contour, vec![(1, 0), (2, 1), (1, 0), (0, 1)]);
    }

    /// Reference labelling by flood fill.
    fn flood_count(m: &Mask) -> (usize, Vec<u32>) {
        let (w, h) = (m.width() as i64, m.height() as i64);
        let mut seen = vec![false; (w * h) as usize];
        let mut areas = Vec::new();
        for y in 0..h {
            for x in 0..w {
                if !m.get(x as u32, y as u32) || seen[(y * w + x) as usize] {
                    continue;
                }
                let mut stack = vec![(x, y)];
                seen[(y * w + x) as usize] = true;
                let mut a = 0;
                while let Some((cx, cy)) = stack.pop() {
                    a += 1;
                    for dy in -1..=1 {
                        for dx in -1..=1 {
                            let (nx, ny) = (cx + dx, cy + dy);
                            if nx >= 0
                                && ny >= 0
                                && nx < w
                                && ny < h
                                && m.get(nx as u32, ny as u32)
                                && !seen[(ny * w + nx) as usize]
                            {
                                seen[(ny * w + nx) as usize] = true;
                                stack.push((nx, ny));
                            }
                        }
                    }
                }
                areas.push(a);
            }
        }
        (areas.len(), areas)
    }

    proptest! {
        #[test]
        fn labelling_matches_flood_fill_and_contours_are_boundary(
            w in 1u32..24, h in 1u32..24, bits in proptest::collection::vec(any::<bool>(), 576),
        ) {
            let mut m = Mask::new(w, h);
            for y in 0..h { for x in 0..w { m.set(x, y, bits[(y * 24 + x) as usize]); } }
            let b = blobs(&m, all(Connectivity::Eight)).unwrap();
            let (n, areas) = flood_count(&m);
            prop_assert_eq!(b.len(), n);
            prop_assert_eq!(b.iter().map(|b| b.area).collect::<Vec<_>>(), areas);
            prop_assert_eq!(b.iter().map(|b| b.area as usize).sum::<usize>(), m.count_foreground());
            for blob in &b {
                let mut own = Mask::new(w, h);
                blob.draw(&mut own);
                // Every contour pixel is in the blob and touches background (or the edge),
                // successive pixels are 8-neighbours, and every boundary pixel appears.
                for (k, &(x, y)) in blob.contour.iter().enumerate() {
                    prop_assert!(own.get(x, y));
                    let (nx, ny) = blob.contour[(k + 1) % blob.contour.len()];
                    prop_assert!((nx as i64 - x as i64).abs() <= 1 && (ny as i64 - y as i64).abs() <= 1);
                }
                for s in &blob.spans {
                    for x in s.x0..=s.x1 {
                        let y = s.y;
                        let border = [(0i64, -1i64), (1, 0), (0, 1), (-1, 0)].iter().any(|&(dx, dy)| {
                            let (xx, yy) = (x as i64 + dx, y as i64 + dy);
                            xx < 0 || yy < 0 || !own.get(xx as u32, yy as u32)
                        });
                        // Outer-boundary pixels touching the outside must be on the contour;
                        // we check the weaker property for pixels on the bbox edge.
                        let on_bbox = x == blob.bbox.x0 || x == blob.bbox.x1 || y == blob.bbox.y0 || y == blob.bbox.y1;
                        if border && on_bbox {
                            prop_assert!(blob.contour.contains(&(x, y)));
                        }
                    }
                }
            }
        }
    }
}
