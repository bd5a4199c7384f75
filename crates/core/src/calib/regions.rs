//! Small private image helpers for target detection: binary morphology with a square
//! element, 8-connected labelling, and sub-pixel 0.5-level crossings.
//!
//! Written here (rather than waiting for the `blobs` module) because the calibration target
//! needs only these few operations on one mask per frame; they can be replaced by the
//! `blobs` module's versions once it lands.

/// Axis-aligned pixel box, inclusive bounds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct BoxPx {
    pub x0: usize,
    pub y0: usize,
    pub x1: usize,
    pub y1: usize,
}

impl BoxPx {
    pub fn width(&self) -> usize {
        self.x1 - self.x0 + 1
    }
    pub fn height(&self) -> usize {
        self.y1 - self.y0 + 1
    }
    /// Grown by `m` pixels, clipped to a `w × h` image.
    pub fn grown(&self, m: usize, w: usize, h: usize) -> BoxPx {
        BoxPx {
            x0: self.x0.saturating_sub(m),
            y0: self.y0.saturating_sub(m),
            x1: (self.x1 + m).min(w - 1),
            y1: (self.y1 + m).min(h - 1),
        }
    }
}

/// One 8-connected component of a mask.
#[derive(Debug, Clone)]
pub(crate) struct Component {
    /// Label in the label image (1-based).
    pub label: u32,
    pub area: usize,
    pub bbox: BoxPx,
}

/// Erosion (`min`) or dilation (`max`) of a 0/1 mask with a `(2r+1)²` square, separable.
/// Outside the image counts as background for dilation and as foreground for erosion, so
/// erosion does not eat objects at the border (they are rejected separately). Every inner
/// loop runs over whole shifted rows so that it vectorises.
fn square_filter<const DILATE: bool>(mask: &[u8], w: usize, h: usize, r: usize) -> Vec<u8> {
    #[inline(always)]
    fn pick<const DILATE: bool>(a: u8, b: u8) -> u8 {
        if DILATE {
            a.max(b)
        } else {
            a.min(b)
        }
    }
    if r == 0 {
        return mask.to_vec();
    }
    let mut tmp = mask.to_vec();
    for y in 0..h {
        let row = &mask[y * w..(y + 1) * w];
        let out = &mut tmp[y * w..(y + 1) * w];
        for d in 1..=r.min(w.saturating_sub(1)) {
            // Left neighbour at distance d, then right neighbour.
            for (o, &v) in out[d..].iter_mut().zip(&row[..w - d]) {
                *o = pick::<DILATE>(*o, v);
            }
            for (o, &v) in out[..w - d].iter_mut().zip(&row[d..]) {
                *o = pick::<DILATE>(*o, v);
            }
        }
    }
    let mut out = vec![0u8; w * h];
    for y in 0..h {
        let lo = y.saturating_sub(r);
        let hi = (y + r).min(h - 1);
        let dst = &mut out[y * w..(y + 1) * w];
        dst.copy_from_slice(&tmp[lo * w..(lo + 1) * w]);
        for yy in lo + 1..=hi {
            for (d, &v) in dst.iter_mut().zip(&tmp[yy * w..(yy + 1) * w]) {
                *d = pick::<DILATE>(*d, v);
            }
        }
    }
    out
}

pub(crate) fn erode(mask: &[u8], w: usize, h: usize, r: usize) -> Vec<u8> {
    square_filter::<false>(mask, w, h, r)
}

pub(crate) fn dilate(mask: &[u8], w: usize, h: usize, r: usize) -> Vec<u8> {
    square_filter::<true>(mask, w, h, r)
}

/// Opening then closing with a 3×3 square: removes isolated noise pixels, fills pinholes.
pub(crate) fn open_close(mask: &[u8], w: usize, h: usize) -> Vec<u8> {
    let opened = dilate(&erode(mask, w, h, 1), w, h, 1);
    erode(&dilate(&opened, w, h, 1), w, h, 1)
}

/// 8-connected labelling of the non-zero pixels; returns the label image (0 = none) and the
/// components in label order.
pub(crate) fn label(mask: &[u8], w: usize, h: usize) -> (Vec<u32>, Vec<Component>) {
    let mut labels = vec![0u32; w * h];
    let mut comps = Vec::new();
    let mut stack = Vec::new();
    for start in 0..w * h {
        if mask[start] == 0 || labels[start] != 0 {
            continue;
        }
        let lab = comps.len() as u32 + 1;
        let (sx, sy) = (start % w, start / w);
        let mut c = Component {
            label: lab,
            area: 0,
            bbox: BoxPx {
                x0: sx,
                y0: sy,
                x1: sx,
                y1: sy,
            },
        };
        labels[start] = lab;
        stack.push(start);
        while let Some(i) = stack.pop() {
            let (x, y) = (i % w, i / w);
            c.area += 1;
            c.bbox.x0 = c.bbox.x0.min(x);
            c.bbox.x1 = c.bbox.x1.max(x);
            c.bbox.y0 = c.bbox.y0.min(y);
            c.bbox.y1 = c.bbox.y1.max(y);
            for ny in y.saturating_sub(1)..=(y + 1).min(h - 1) {
                for nx in x.saturating_sub(1)..=(x + 1).min(w - 1) {
                    let j = ny * w + nx;
                    if mask[j] != 0 && labels[j] == 0 {
                        labels[j] = lab;
                        stack.push(j);
                    }
                }
            }
        }
        comps.push(c);
    }
    (labels, comps)
}

/// 3×3 binomial smoothing (`[1 2 1]/4` each way, edges clamped). Symmetric, so the 0.5
/// level of a straight edge does not move.
pub(crate) fn smooth3(v: &[f32], w: usize, h: usize) -> Vec<f32> {
    let mut tmp = vec![0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            let l = v[y * w + x.saturating_sub(1)];
            let r = v[y * w + (x + 1).min(w - 1)];
            tmp[y * w + x] = 0.25 * l + 0.5 * v[y * w + x] + 0.25 * r;
        }
    }
    let mut out = vec![0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            let u = tmp[y.saturating_sub(1) * w + x];
            let d = tmp[(y + 1).min(h - 1) * w + x];
            out[y * w + x] = 0.25 * u + 0.5 * tmp[y * w + x] + 0.25 * d;
        }
    }
    out
}

/// Sub-pixel points where `m` crosses `level` between horizontally or vertically adjacent
/// pixels that are both allowed by `allow`, by linear interpolation. Coordinates are those of
/// the `w × h` buffer, shifted by `(ox, oy)`.
pub(crate) fn level_crossings(
    m: &[f32],
    allow: &[u8],
    w: usize,
    h: usize,
    level: f32,
    (ox, oy): (f64, f64),
) -> Vec<(f64, f64)> {
    let mut pts = Vec::new();
    let mut push = |a: f32, b: f32, x: f64, y: f64, horizontal: bool| {
        let (da, db) = (a - level, b - level);
        if (da < 0.0) != (db < 0.0) && da != db {
            let t = (da / (da - db)) as f64;
            if horizontal {
                pts.push((ox + x + t, oy + y));
            } else {
                pts.push((ox + x, oy + y + t));
            }
        }
    };
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if allow[i] == 0 {
                continue;
            }
            if x + 1 < w && allow[i + 1] != 0 {
                push(m[i], m[i + 1], x as f64, y as f64, true);
            }
            if y + 1 < h && allow[i + w] != 0 {
                push(m[i], m[i + w], x as f64, y as f64, false);
            }
        }
    }
    pts
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labelling_counts_8_connected_components() {
        #[rustfmt::skip]
        let m = [
            1, 0, 0, 1,
            0, 1, 0, 1,
            0, 0, 0, 0,
            1, 1, 0, 1,
        ];
        let (lab, comps) = label(&m, 4, 4);
        assert_eq!(comps.len(), 4);
        assert_eq!(comps[0].area, 2); // diagonal pair joins
        assert_eq!(lab[5], lab[0]);
        assert_eq!(comps.iter().map(|c| c.area).sum::<usize>(), 7);
        assert_eq!(
            comps[1].bbox,
            BoxPx {
                x0: 3,
                y0: 0,
                x1: 3,
                y1: 1
            }
        );
    }

    #[test]
    fn open_close_removes_speck_and_fills_hole() {
        let (w, h) = (12, 12);
        let mut m = vec![0u8; w * h];
        for y in 2..10 {
            for x in 2..10 {
                m[y * w + x] = 1;
            }
        }
        m[5 * w + 5] = 0; // pinhole
        m[11] = 1; // speck
        let r = open_close(&m, w, h);
        assert_eq!(r[5 * w + 5], 1);
        assert_eq!(r[11], 0);
        assert_eq!(r.iter().filter(|&&v| v != 0).count(), 64);
    }

    #[test]
    fn crossings_of_a_linear_ramp() {
        // m = x / 4 on a 5×2 grid: the 0.5 level is at x = 2 exactly.
        let m: Vec<f32> = (0..10).map(|i| (i % 5) as f32 / 4.0).collect();
        let pts = level_crossings(&m, &[1; 10], 5, 2, 0.4, (10.0, 20.0));
        assert_eq!(pts.len(), 2);
        assert!((pts[0].0 - 11.6).abs() < 1e-6 && pts[0].1 == 20.0);
    }
}
