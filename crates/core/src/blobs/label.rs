//! Connected-component labelling by runs (paper §6: foreground blobs for the trackers).
//!
//! Each row is cut into runs of foreground pixels; a run is joined (union-find with path
//! halving) to every run of the previous row it touches — with 8-connectivity a run
//! touches runs that overlap it after widening by one pixel. A person-sized mask has a few
//! hundred runs, so this is far cheaper than per-pixel labelling, and the runs are exactly
//! the per-row spans that scan-line disparity needs.

use crate::mask::Mask;

/// Pixel adjacency used to join foreground pixels into one component.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Connectivity {
    Four,
    #[default]
    Eight,
}

/// A horizontal run of foreground pixels: row `y`, columns `x0..=x1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Span {
    pub y: u32,
    pub x0: u32,
    pub x1: u32,
}

impl Span {
    pub fn len(&self) -> u32 {
        self.x1 - self.x0 + 1
    }
    pub fn is_empty(&self) -> bool {
        false
    }
}

/// Reusable labelling buffers.
#[derive(Debug, Clone, Default)]
pub struct Labeler {
    runs: Vec<Span>,
    parent: Vec<u32>,
    comp: Vec<u32>,
}

impl Labeler {
    pub fn new() -> Self {
        Self::default()
    }

    /// Labels `mask`; calls `visit(component, area, spans)` once per component,
    /// components in raster order of their first pixel, spans in raster order.
    pub fn label(
        &mut self,
        mask: &Mask,
        conn: Connectivity,
        mut visit: impl FnMut(usize, u32, &mut dyn Iterator<Item = Span>),
    ) -> usize {
        self.find_runs(mask);
        self.join(conn);
        // Root → component id, in raster order of roots (a root is its set's first run).
        let n = self.runs.len();
        self.comp.clear();
        self.comp.resize(n, u32::MAX);
        let mut n_comp = 0u32;
        for i in 0..n {
            let r = find(&mut self.parent, i as u32) as usize;
            if self.comp[r] == u32::MAX {
                self.comp[r] = n_comp;
                n_comp += 1;
            }
            self.comp[i] = self.comp[r];
        }
        // Group runs by component with a counting sort (stable, keeps raster order).
        let mut start = vec![0usize; n_comp as usize + 1];
        let mut area = vec![0u32; n_comp as usize];
        for (i, &c) in self.comp.iter().enumerate() {
            start[c as usize + 1] += 1;
            area[c as usize] += self.runs[i].len();
        }
        for k in 0..n_comp as usize {
            start[k + 1] += start[k];
        }
        let mut order = vec![0usize; n];
        let mut fill = start.clone();
        for (i, &c) in self.comp.iter().enumerate() {
            order[fill[c as usize]] = i;
            fill[c as usize] += 1;
        }
        for k in 0..n_comp as usize {
            let runs = &self.runs;
            let mut it = order[start[k]..start[k + 1]].iter().map(|&i| runs[i]);
            visit(k, area[k], &mut it);
        }
        n_comp as usize
    }

    fn find_runs(&mut self, mask: &Mask) {
        self.runs.clear();
        let w = mask.width() as usize;
        if w == 0 {
            return;
        }
        for (y, row) in mask.as_raw().chunks_exact(w).enumerate() {
            let mut x = 0;
            while let Some(x0) = next_where(row, x, false) {
                x = next_where(row, x0, true).unwrap_or(w);
                self.runs.push(Span {
                    y: y as u32,
                    x0: x0 as u32,
                    x1: (x - 1) as u32,
                });
            }
        }
    }

    fn join(&mut self, conn: Connectivity) {
        let n = self.runs.len();
        self.parent.clear();
        self.parent.extend(0..n as u32);
        let grow = (conn == Connectivity::Eight) as u32;
        // prev = runs of the previous row, cur = runs of this row.
        let mut prev = 0..0;
        let mut i = 0;
        while i < n {
            let y = self.runs[i].y;
            let mut j = i;
            while j < n && self.runs[j].y == y {
                j += 1;
            }
            let cur = i..j;
            if prev.end > prev.start && self.runs[prev.start].y + 1 == y {
                let mut p = prev.start;
                for c in cur.clone() {
                    let (cx0, cx1) = (self.runs[c].x0, self.runs[c].x1);
                    // Skip previous runs wholly left of this one.
                    while p < prev.end && self.runs[p].x1 + grow < cx0 {
                        p += 1;
                    }
                    let mut q = p;
                    while q < prev.end && self.runs[q].x0 <= cx1 + grow {
                        union(&mut self.parent, q as u32, c as u32);
                        q += 1;
                    }
                }
            }
            prev = cur;
            i = j;
        }
    }
}

/// The first index from `from` on whose byte is zero (`zero`) or not, eight bytes at a time:
/// a word's first non-zero byte is its lowest set bit's, and its first zero byte the lowest
/// one flagged by the has-zero-byte test (whose flags above the first zero byte may be
/// false, never below it).
#[inline]
fn next_where(row: &[u8], from: usize, zero: bool) -> Option<usize> {
    const LO: u64 = 0x0101_0101_0101_0101;
    const HI: u64 = 0x8080_8080_8080_8080;
    let mut x = from;
    if !zero {
        // Masks are mostly background: skip it 32 bytes at a time first.
        while let Some(c) = row.get(x..x + 32) {
            if c.iter().fold(0, |a, &b| a | b) != 0 {
                break;
            }
            x += 32;
        }
    }
    while x + 8 <= row.len() {
        let v = u64::from_le_bytes(row[x..x + 8].try_into().expect("8 bytes"));
        let hits = if zero {
            v.wrapping_sub(LO) & !v & HI
        } else {
            v
        };
        if hits != 0 {
            return Some(x + hits.trailing_zeros() as usize / 8);
        }
        x += 8;
    }
    row[x..]
        .iter()
        .position(|&b| (b == 0) == zero)
        .map(|k| x + k)
}

fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let g = parent[parent[i as usize] as usize];
        parent[i as usize] = g;
        i = g;
    }
    i
}

/// Joins two sets; the smaller index (earlier run) becomes the root.
fn union(parent: &mut [u32], a: u32, b: u32) {
    let (ra, rb) = (find(parent, a), find(parent, b));
    if ra < rb {
        parent[rb as usize] = ra;
    } else if rb < ra {
        parent[ra as usize] = rb;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// The word-at-a-time run search finds the runs a byte-by-byte scan does, for any
        /// non-zero code and any row width (whole words and the bytes past them).
        #[test]
        fn runs_are_the_byte_scans(
            w in 1u32..150, h in 1u32..4,
            runs in proptest::collection::vec((0usize..100, 0usize..40, 1u8..=255), 1..12),
        ) {
            // Alternating runs of background (0–99 bytes, past the 32-byte skip) and of one
            // non-zero code (0–39 bytes, past whole words), laid along the rows.
            let mut bytes = Vec::new();
            for &(zeros, set, code) in &runs {
                bytes.extend(std::iter::repeat_n(0u8, zeros));
                bytes.extend(std::iter::repeat_n(code, set));
            }
            let n = (w * h) as usize;
            bytes.resize(n.max(bytes.len()), 0);
            let mut m = Mask::new(w, h);
            m.as_raw_mut().copy_from_slice(&bytes[..n]);
            let mut want = Vec::new();
            for (y, row) in m.as_raw().chunks_exact(w as usize).enumerate() {
                let mut x = 0;
                while x < row.len() {
                    if row[x] == 0 {
                        x += 1;
                        continue;
                    }
                    let x0 = x;
                    while x < row.len() && row[x] != 0 {
                        x += 1;
                    }
                    want.push(Span { y: y as u32, x0: x0 as u32, x1: x as u32 - 1 });
                }
            }
            let mut l = Labeler::new();
            l.find_runs(&m);
            prop_assert_eq!(&l.runs, &want);
        }
    }
}
