//! A blob's boundary as straight segments along pixel edges ("crack" edges, between a
//! foreground pixel and a background one), ready to be mapped into the rectified frame.
//!
//! Why crack edges and not a contour through pixel centres: a centre contour sits half a pixel
//! inside the region on every side, and the colour and thermal pixels differ in size (a thermal
//! pixel can be four rectified pixels wide), so the left and right edges would be biased by
//! different amounts in the two views and split the disparity histogram into two peaks. Pixel
//! edges are where the region really ends, in either view.
//!
//! Only the endpoints of segments are mapped (through undistortion and the rectifying
//! homography), never whole images. Runs are cut at [`MAX_RUN_PX`] so that a straight segment
//! stays a good approximation of its image under lens distortion.

use crate::geom::{Pt, Space};

/// Longest merged run of unit edges, in source pixels.
pub const MAX_RUN_PX: u32 = 8;

/// A straight boundary segment in space `S`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment<S: Space> {
    pub a: Pt<S>,
    pub b: Pt<S>,
}

/// All boundary segments of one region (outer boundary and the boundaries of any holes).
#[derive(Debug, Clone, PartialEq)]
pub struct BoundarySegments<S: Space> {
    pub segments: Vec<Segment<S>>,
}

impl<S: Space> BoundarySegments<S> {
    /// Boundary of the pixels `inside(x, y)` within the box `[x0, x0 + w) × [y0, y0 + h)`;
    /// pixels outside the box count as background. Pixel (x, y) covers
    /// `[x − ½, x + ½] × [y − ½, y + ½]` (origin at the top-left pixel's centre).
    pub fn from_region(
        x0: u32,
        y0: u32,
        w: u32,
        h: u32,
        inside: impl Fn(u32, u32) -> bool,
    ) -> Self {
        Self::from_rows(
            x0,
            y0,
            w,
            h,
            |y, row| {
                for (k, v) in row.iter_mut().enumerate() {
                    *v = inside(x0 + k as u32, y);
                }
            },
            Some,
        )
    }

    /// The same boundary from whole rows at a time: `fill_row(y, row)` sets `row[k]` for the
    /// pixel `x0 + k` of row `y` (the row arrives all `false`). Each endpoint goes through `map`
    /// as the segment is made (segments with an endpoint that does not map are dropped), so a
    /// blob's boundary reaches the rectified frame without an intermediate copy.
    ///
    /// Segments come in the order of the pixel-by-pixel definition: horizontal edges row by
    /// row, left to right, then vertical edges column by column, top to bottom. Cost is a few
    /// byte compares per box pixel (a blob's spans take [`Self::from_runs`] instead).
    pub fn from_rows<T: Space>(
        x0: u32,
        y0: u32,
        w: u32,
        h: u32,
        mut fill_row: impl FnMut(u32, &mut [bool]),
        map: impl Fn(Pt<S>) -> Option<Pt<T>>,
    ) -> BoundarySegments<T> {
        let wu = w as usize;
        let max_run = MAX_RUN_PX as i64;
        let mut above = vec![false; wu];
        let mut below = vec![false; wu];
        let mut segments = Vec::new();
        let mut push = |a: Pt<S>, b: Pt<S>| {
            if let (Some(a), Some(b)) = (map(a), map(b)) {
                segments.push(Segment { a, b });
            }
        };
        // Vertical unit edges (x of the edge's right pixel, row, foreground is right).
        let mut vertical: Vec<(i64, i64, bool)> = Vec::new();
        let (x0, y0, y1) = (x0 as i64, y0 as i64, (y0 + h) as i64);
        for y in y0..=y1 {
            below.fill(false);
            if y < y1 {
                fill_row(y as u32, &mut below);
            }
            // Horizontal edges between row y-1 and row y, at height y - 0.5.
            let mut run: Option<(i64, bool)> = None; // (start x, foreground is below)
            let mut k = 0;
            while k <= wu {
                if run.is_none() {
                    // Nothing happens until the next edge: skip to it a block at a time.
                    k = next_mismatch(&above, &below, k);
                    if k == wu {
                        break;
                    }
                }
                let x = x0 + k as i64;
                let edge = if k < wu {
                    (above[k] != below[k]).then_some(below[k])
                } else {
                    None
                };
                match (run, edge) {
                    (Some((s, side)), Some(e)) if e == side && x - s < max_run => {}
                    _ => {
                        if let Some((s, _)) = run {
                            let yy = y as f64 - 0.5;
                            push(Pt::new(s as f64 - 0.5, yy), Pt::new(x as f64 - 0.5, yy));
                        }
                        run = edge.map(|e| (x, e));
                    }
                }
                k += 1;
            }
            if y < y1 && wu > 0 {
                // Transitions between neighbours, then the two ends of the row.
                if below[0] {
                    vertical.push((x0, y, true));
                }
                let mut k = 1;
                loop {
                    k = 1 + next_mismatch(&below[..wu - 1], &below[1..], k - 1);
                    if k >= wu {
                        break;
                    }
                    vertical.push((x0 + k as i64, y, below[k]));
                    k += 1;
                }
                if below[wu - 1] {
                    vertical.push((x0 + wu as i64, y, false));
                }
            }
            std::mem::swap(&mut above, &mut below);
        }
        vertical_runs(&vertical, x0, wu + 1, &mut push);
        BoundarySegments { segments }
    }

    /// [`Self::from_rows`] of a region given as its runs `(y, x_first, x_last)` (a blob's
    /// spans): the same segments in the same order, at a cost in the runs and the boundary's
    /// length instead of the box's area (this runs on every blob of every frame, and from
    /// whole rows it was a scan of every box pixel). Runs may come in any order (raster order,
    /// as spans come, is taken as it is); they are clipped to the box, and runs of a row that
    /// touch or overlap are joined.
    pub fn from_runs<T: Space>(
        x0: u32,
        y0: u32,
        w: u32,
        h: u32,
        runs: impl IntoIterator<Item = (u32, u32, u32)>,
        map: impl Fn(Pt<S>) -> Option<Pt<T>>,
    ) -> BoundarySegments<T> {
        let (w, h) = (w as i64, h as i64);
        // Each row's runs as half-open column ranges relative to the box, `starts[r]..` in
        // `ranges`.
        let mut runs: Vec<(u32, u32, u32)> = runs.into_iter().collect();
        if !runs.is_sorted() {
            runs.sort_unstable();
        }
        let mut ranges: Vec<(i64, i64)> = Vec::with_capacity(runs.len());
        let mut starts = vec![0usize; h as usize + 1];
        let mut row = 0i64;
        for (y, a, b) in runs {
            let r = y as i64 - y0 as i64;
            let (a, b) = (
                (a as i64 - x0 as i64).max(0),
                (b as i64 + 1 - x0 as i64).min(w),
            );
            if r < 0 || r >= h || a >= b {
                continue;
            }
            while row < r {
                row += 1;
                starts[row as usize] = ranges.len();
            }
            let in_row = ranges.len() > starts[r as usize];
            match ranges.last_mut() {
                Some(last) if in_row && a <= last.1 => {
                    last.1 = last.1.max(b);
                }
                _ => ranges.push((a, b)),
            }
        }
        while row < h {
            row += 1;
            starts[row as usize] = ranges.len();
        }
        let row_ranges = |r: i64| -> &[(i64, i64)] {
            if r < 0 || r >= h {
                &[]
            } else {
                &ranges[starts[r as usize]..starts[r as usize + 1]]
            }
        };
        let max_run = MAX_RUN_PX as i64;
        let (x0, y0) = (x0 as i64, y0 as i64);
        let mut segments = Vec::new();
        let mut push = |a: Pt<S>, b: Pt<S>| {
            if let (Some(a), Some(b)) = (map(a), map(b)) {
                segments.push(Segment { a, b });
            }
        };
        // Horizontal edges between rows r − 1 and r: where exactly one of them is foreground,
        // in pieces of one side (foreground below or above), cut every `max_run` pixels.
        let mut cuts: Vec<i64> = Vec::new();
        for r in 0..=h {
            let (above, below) = (row_ranges(r - 1), row_ranges(r));
            cuts.clear();
            cuts.extend(above.iter().chain(below).flat_map(|&(a, b)| [a, b]));
            cuts.sort_unstable();
            cuts.dedup();
            // Whether each row covers a piece's start: the pieces come left to right, so one
            // pointer per row walks its runs once (linear in the runs).
            let (mut ia, mut ib) = (0, 0);
            let covers = |rs: &[(i64, i64)], i: &mut usize, x: i64| {
                while *i < rs.len() && rs[*i].1 <= x {
                    *i += 1;
                }
                *i < rs.len() && rs[*i].0 <= x
            };
            let yy = (y0 + r) as f64 - 0.5;
            // The open run: (start, end, side).
            let mut run: Option<(i64, i64, bool)> = None;
            let mut flush = |run: Option<(i64, i64, bool)>| {
                if let Some((mut s, e, _)) = run {
                    while s < e {
                        let t = (s + max_run).min(e);
                        push(
                            Pt::new((x0 + s) as f64 - 0.5, yy),
                            Pt::new((x0 + t) as f64 - 0.5, yy),
                        );
                        s = t;
                    }
                }
            };
            for pair in cuts.windows(2) {
                let (p, q) = (pair[0], pair[1]);
                let (up, down) = (covers(above, &mut ia, p), covers(below, &mut ib, p));
                if up == down {
                    continue;
                }
                match run {
                    Some((s, e, side)) if e == p && side == down => run = Some((s, q, side)),
                    _ => {
                        flush(run);
                        run = Some((p, q, down));
                    }
                }
            }
            flush(run);
        }
        // Vertical unit edges (x of the edge's right pixel, row, foreground is right).
        let mut vertical: Vec<(i64, i64, bool)> = Vec::with_capacity(2 * ranges.len());
        for r in 0..h {
            for &(a, b) in row_ranges(r) {
                vertical.push((x0 + a, y0 + r, true));
                vertical.push((x0 + b, y0 + r, false));
            }
        }
        vertical_runs(&vertical, x0, w as usize + 1, &mut push);
        BoundarySegments { segments }
    }

    /// Maps every endpoint; segments with an endpoint that does not map are dropped.
    pub fn map<T: Space>(&self, f: impl Fn(Pt<S>) -> Option<Pt<T>>) -> BoundarySegments<T> {
        BoundarySegments {
            segments: self
                .segments
                .iter()
                .filter_map(|s| {
                    Some(Segment {
                        a: f(s.a)?,
                        b: f(s.b)?,
                    })
                })
                .collect(),
        }
    }

    /// Vertical extent `(min y, max y)`, or `None` when empty.
    pub fn y_range(&self) -> Option<(f64, f64)> {
        let mut it = self.segments.iter().flat_map(|s| [s.a.y, s.b.y]);
        let first = it.next()?;
        Some(it.fold((first, first), |(lo, hi), y| (lo.min(y), hi.max(y))))
    }

    /// [`Self::crossings`] of every line `y_k = y0 + (k + ½) step`, `k < lines`, at once:
    /// each segment visits only the lines it spans, instead of each line visiting every
    /// segment. Same values, same order.
    pub fn crossings_on_lines(&self, y0: f64, step: f64, lines: usize) -> LineCrossings {
        let line_y = |k: usize| y0 + (k as f64 + 0.5) * step;
        let mut hits: Vec<(usize, f64)> = Vec::new();
        for s in &self.segments {
            let (p, q) = if s.a.y <= s.b.y {
                (s.a, s.b)
            } else {
                (s.b, s.a)
            };
            if q.y.partial_cmp(&p.y) != Some(std::cmp::Ordering::Greater) || lines == 0 {
                continue;
            }
            // Lines near [p.y, q.y), widened by one and then tested exactly as `crossings` does.
            let k_of = |y: f64| ((y - y0) / step - 0.5).floor();
            let lo = (k_of(p.y) - 1.0).max(0.0);
            let hi = (k_of(q.y) + 1.0).min(lines as f64 - 1.0);
            if lo.is_nan() || hi.is_nan() || lo > hi {
                continue;
            }
            for k in lo as usize..=hi as usize {
                let y = line_y(k);
                if p.y <= y && y < q.y {
                    hits.push((k, p.x + (y - p.y) * (q.x - p.x) / (q.y - p.y)));
                }
            }
        }
        // Grouped by line with a counting sort, then each line's few crossings sorted: the
        // order of one sort on (line, x), where equal x are equal bits, without its cost (a
        // sort of all the hits was half of this function's).
        let mut starts = vec![0usize; lines + 1];
        for &(k, _) in &hits {
            starts[k + 1] += 1;
        }
        for k in 0..lines {
            starts[k + 1] += starts[k];
        }
        let mut next = starts.clone();
        let mut xs = vec![0.0; hits.len()];
        for &(k, x) in &hits {
            xs[next[k]] = x;
            next[k] += 1;
        }
        for k in 0..lines {
            xs[starts[k]..starts[k + 1]].sort_unstable_by(f64::total_cmp);
        }
        LineCrossings { starts, xs }
    }

    /// Sorted x positions where the horizontal line at `y` crosses the boundary. Half-open
    /// rule (a segment counts for `min(ya, yb) <= y < max(ya, yb)`) so that a line through a
    /// vertex is counted once and a closed boundary always gives an even count.
    pub fn crossings(&self, y: f64, out: &mut Vec<f64>) {
        out.clear();
        for s in &self.segments {
            let (p, q) = if s.a.y <= s.b.y {
                (s.a, s.b)
            } else {
                (s.b, s.a)
            };
            if p.y <= y && y < q.y {
                out.push(p.x + (y - p.y) * (q.x - p.x) / (q.y - p.y));
            }
        }
        out.sort_by(|a, b| a.total_cmp(b));
    }
}

/// Crossings of a set of scan lines (see [`BoundarySegments::crossings_on_lines`]).
#[derive(Debug, Clone, PartialEq)]
pub struct LineCrossings {
    starts: Vec<usize>,
    xs: Vec<f64>,
}

impl LineCrossings {
    /// Sorted crossings of line `k` (empty past the last line).
    pub fn line(&self, k: usize) -> &[f64] {
        match (self.starts.get(k), self.starts.get(k + 1)) {
            (Some(&a), Some(&b)) => &self.xs[a..b],
            _ => &[],
        }
    }
}

/// The vertical unit edges `(x, y, foreground is right)` of a box whose columns start at
/// `x0`, found row by row, as segments column by column: runs down each column of one side,
/// cut at [`MAX_RUN_PX`], each through `push`.
fn vertical_runs<S: Space>(
    edges: &[(i64, i64, bool)],
    x0: i64,
    columns: usize,
    push: &mut impl FnMut(Pt<S>, Pt<S>),
) {
    let max_run = MAX_RUN_PX as i64;
    let mut segment = |x: i64, top: i64, bottom: i64| {
        let xx = x as f64 - 0.5;
        push(
            Pt::new(xx, top as f64 - 0.5),
            Pt::new(xx, bottom as f64 + 0.5),
        );
    };
    let mut run: Option<(i64, i64, i64, bool)> = None; // (x, start y, last y, side)
    for &(x, y, side) in &column_major(edges, x0, columns) {
        if let Some((rx, s, last, rs)) = run {
            if rx == x && y == last + 1 && side == rs && y - s < max_run {
                run = Some((rx, s, y, rs));
                continue;
            }
            segment(rx, s, last);
        }
        run = Some((x, y, y, side));
    }
    if let Some((rx, s, last, _)) = run {
        segment(rx, s, last);
    }
}

/// The vertical edges, found row by row, in column-major order: a counting sort on the
/// column (`x0..x0 + columns`), which keeps each column's edges in the row order they were
/// found in. Keys (x, y) are distinct, so this is the order a comparison sort on (x, y)
/// gives, in linear time (the sort was a third of the boundary's cost).
fn column_major(edges: &[(i64, i64, bool)], x0: i64, columns: usize) -> Vec<(i64, i64, bool)> {
    let column = |x: i64| (x - x0) as usize;
    let mut next = vec![0usize; columns + 1];
    for &(x, ..) in edges {
        next[column(x) + 1] += 1;
    }
    for c in 1..next.len() {
        next[c] += next[c - 1];
    }
    let mut out = vec![(0, 0, false); edges.len()];
    for &e in edges {
        let slot = &mut next[column(e.0)];
        out[*slot] = e;
        *slot += 1;
    }
    out
}

/// The first `k ≥ from` with `a[k] != b[k]`, or the shorter length. Whole blocks are
/// compared first (slice equality of `bool` is a `memcmp`).
fn next_mismatch(a: &[bool], b: &[bool], from: usize) -> usize {
    const BLOCK: usize = 32;
    let n = a.len().min(b.len());
    let mut k = from.min(n);
    while k + BLOCK <= n && a[k..k + BLOCK] == b[k..k + BLOCK] {
        k += BLOCK;
    }
    while k < n && a[k] == b[k] {
        k += 1;
    }
    k
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::ColorPx;

    #[test]
    fn rectangle_boundary_crossings_are_its_pixel_edges() {
        // Pixels x in 2..=5, y in 1..=3 inside a 10x10 box.
        let b = BoundarySegments::<ColorPx>::from_region(0, 0, 10, 10, |x, y| {
            (2..=5).contains(&x) && (1..=3).contains(&y)
        });
        let mut xs = Vec::new();
        b.crossings(2.0, &mut xs);
        assert_eq!(xs, vec![1.5, 5.5]);
        b.crossings(0.4, &mut xs);
        assert!(xs.is_empty());
        assert_eq!(b.y_range(), Some((0.5, 3.5)));
        // Perimeter: 2 * (4 + 3) unit edges, merged into runs.
        let len: f64 = b.segments.iter().map(|s| s.a.dist(&s.b)).sum();
        assert_eq!(len, 14.0);
    }

    #[test]
    fn hole_and_u_shape_give_even_counts() {
        // A ring: 5x5 square with the centre pixel missing.
        let b = BoundarySegments::<ColorPx>::from_region(0, 0, 5, 5, |x, y| !(x == 2 && y == 2));
        let mut xs = Vec::new();
        b.crossings(2.0, &mut xs);
        assert_eq!(xs, vec![-0.5, 1.5, 2.5, 4.5]);
        for k in 0..50 {
            b.crossings(-1.0 + 0.13 * k as f64, &mut xs);
            assert_eq!(xs.len() % 2, 0);
        }
    }

    /// The pixel-by-pixel definition the row-wise builder must reproduce exactly.
    fn reference<S: Space>(
        x0: u32,
        y0: u32,
        w: u32,
        h: u32,
        inside: impl Fn(u32, u32) -> bool,
    ) -> BoundarySegments<S> {
        let at = |x: i64, y: i64| -> bool {
            x >= x0 as i64
                && y >= y0 as i64
                && x < (x0 + w) as i64
                && y < (y0 + h) as i64
                && inside(x as u32, y as u32)
        };
        let mut segments = Vec::new();
        let (x0, y0, x1, y1) = (x0 as i64, y0 as i64, (x0 + w) as i64, (y0 + h) as i64);
        // Horizontal edges: between row y-1 and row y, at height y - 0.5.
        for y in y0..=y1 {
            let mut run: Option<(i64, bool)> = None; // (start x, foreground is below)
            for x in x0..=x1 {
                let edge = if x < x1 {
                    let (above, below) = (at(x, y - 1), at(x, y));
                    (above != below).then_some(below)
                } else {
                    None
                };
                match (run, edge) {
                    (Some((s, side)), Some(e)) if e == side && x - s < MAX_RUN_PX as i64 => {}
                    _ => {
                        if let Some((s, _)) = run {
                            let yy = y as f64 - 0.5;
                            segments.push(Segment {
                                a: Pt::new(s as f64 - 0.5, yy),
                                b: Pt::new(x as f64 - 0.5, yy),
                            });
                        }
                        run = edge.map(|e| (x, e));
                    }
                }
            }
        }
        // Vertical edges: between column x-1 and column x, at x - 0.5.
        for x in x0..=x1 {
            let mut run: Option<(i64, bool)> = None;
            for y in y0..=y1 {
                let edge = if y < y1 {
                    let (left, right) = (at(x - 1, y), at(x, y));
                    (left != right).then_some(right)
                } else {
                    None
                };
                match (run, edge) {
                    (Some((s, side)), Some(e)) if e == side && y - s < MAX_RUN_PX as i64 => {}
                    _ => {
                        if let Some((s, _)) = run {
                            let xx = x as f64 - 0.5;
                            segments.push(Segment {
                                a: Pt::new(xx, s as f64 - 0.5),
                                b: Pt::new(xx, y as f64 - 0.5),
                            });
                        }
                        run = edge.map(|e| (y, e));
                    }
                }
            }
        }
        BoundarySegments { segments }
    }

    proptest::proptest! {
        #[test]
        fn row_builder_equals_the_pixel_definition(
            w in 1u32..24, h in 1u32..24, bits in proptest::collection::vec(0u8..3, 576),
            x0 in 0u32..5, y0 in 0u32..5,
        ) {
            // Sparse, blocky and noisy patterns, from the random bits.
            let inside = |x: u32, y: u32| {
                let (i, j) = ((x - x0) as usize, (y - y0) as usize);
                bits[(j * 24 + i) % 576] == 0
            };
            let fast = BoundarySegments::<ColorPx>::from_region(x0, y0, w, h, inside);
            let slow = reference::<ColorPx>(x0, y0, w, h, inside);
            proptest::prop_assert_eq!(fast, slow);
        }

        /// The runs of a region give its rows' boundary: each row's maximal runs; or each cut
        /// in two overlapping halves given out of order, or in two touching halves (joined
        /// again), some reaching past the box. Sparse to full rows, so that runs are cut.
        #[test]
        fn runs_give_the_rows_boundary(
            w in 1u32..30, h in 1u32..12, bits in proptest::collection::vec(0u8..4, 360),
            x0 in 0u32..5, y0 in 0u32..5, mode in 0u8..3, density in 1u8..5,
        ) {
            let inside = |x: u32, y: u32| {
                let (i, j) = ((x - x0) as usize, (y - y0) as usize);
                bits[(j * 30 + i) % 360] < density
            };
            let mut runs = Vec::new();
            for y in y0..y0 + h {
                let mut x = x0;
                while x < x0 + w {
                    if !inside(x, y) {
                        x += 1;
                        continue;
                    }
                    let a = x;
                    while x < x0 + w && inside(x, y) {
                        x += 1;
                    }
                    let (b, m) = (x - 1, (a + x - 1) / 2);
                    match mode {
                        1 if b > a => runs.extend([(y, m, b), (y, a, m)]),
                        1 if a == x0 => runs.push((y, a.saturating_sub(3), b)),
                        2 if b > a => runs.extend([(y, a, m), (y, m + 1, b)]),
                        _ => runs.push((y, a, b)),
                    }
                }
            }
            let slow = BoundarySegments::<ColorPx>::from_region(x0, y0, w, h, inside);
            let fast = BoundarySegments::<ColorPx>::from_runs(x0, y0, w, h, runs, Some);
            proptest::prop_assert_eq!(fast, slow);
        }

        /// Wide rows of a few boxes: long stretches without an edge (skipped a block at a time)
        /// and long runs (cut at `MAX_RUN_PX`).
        #[test]
        fn row_builder_equals_the_pixel_definition_on_wide_boxes(
            w in 1u32..160, h in 1u32..12,
            boxes in proptest::collection::vec((0u32..160, 0u32..12, 1u32..120, 1u32..12), 0..4),
        ) {
            let inside = |x: u32, y: u32| {
                boxes.iter().any(|&(bx, by, bw, bh)| x >= bx && x < bx + bw && y >= by && y < by + bh)
            };
            let fast = BoundarySegments::<ColorPx>::from_region(0, 0, w, h, inside);
            let slow = reference::<ColorPx>(0, 0, w, h, inside);
            proptest::prop_assert_eq!(fast, slow);
        }
    }

    proptest::proptest! {
        #[test]
        fn line_crossings_equal_one_line_at_a_time(
            w in 1u32..20, h in 1u32..20, bits in proptest::collection::vec(0u8..2, 400),
            y0 in -3.0f64..5.0, step in 0.1f64..2.5, lines in 0usize..60,
            sx in 0.5f64..2.0, sy in 0.5f64..2.0, shear in -0.3f64..0.3, mirror: bool,
        ) {
            // A mirrored map reverses the segments' order along each line.
            let sx = if mirror { -sx } else { sx };
            let b = BoundarySegments::<ColorPx>::from_region(0, 0, w, h, |x, y| {
                bits[(y * 20 + x) as usize] == 1
            })
            .map(|p| Some(Pt::<ColorPx>::new(sx * p.x + shear * p.y, sy * p.y)));
            let all = b.crossings_on_lines(y0, step, lines);
            let mut one = Vec::new();
            for k in 0..lines {
                b.crossings(y0 + (k as f64 + 0.5) * step, &mut one);
                proptest::prop_assert_eq!(all.line(k), &one[..], "line {}", k);
            }
        }
    }

    #[test]
    fn long_runs_are_cut() {
        let b = BoundarySegments::<ColorPx>::from_region(0, 0, 40, 1, |_, _| true);
        assert!(b
            .segments
            .iter()
            .all(|s| s.a.dist(&s.b) <= MAX_RUN_PX as f64));
    }
}
