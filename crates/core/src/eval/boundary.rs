//! Boundary accuracy: how well a mask's outline follows the true outline, which the pixel
//! counts hardly see (a one-pixel error all around a person is a few percent of its area but
//! all of its edge). A boundary pixel is a foreground pixel with a 4-neighbour that is
//! background; a predicted boundary pixel is correct when a true one lies within `tol` pixels
//! (Chebyshev distance), and the other way round for recall. Don't-care ground truth counts as
//! background for finding the outline.

use super::GT_FOREGROUND;
use crate::{Error, Result};
use image::GrayImage;
use serde::{Deserialize, Serialize};

/// Boundary matches, pooled over frames with `+=`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct BoundaryCounts {
    pub pred: u64,
    pub pred_matched: u64,
    pub truth: u64,
    pub truth_matched: u64,
}

impl std::ops::AddAssign for BoundaryCounts {
    fn add_assign(&mut self, o: Self) {
        self.pred += o.pred;
        self.pred_matched += o.pred_matched;
        self.truth += o.truth;
        self.truth_matched += o.truth_matched;
    }
}

fn outline(m: &GrayImage, fg: impl Fn(u8) -> bool) -> Vec<bool> {
    let (w, h) = (m.width() as i64, m.height() as i64);
    let raw = m.as_raw();
    let at = |x: i64, y: i64| x >= 0 && y >= 0 && x < w && y < h && fg(raw[(y * w + x) as usize]);
    let mut out = vec![false; raw.len()];
    for y in 0..h {
        for x in 0..w {
            if at(x, y) && (!at(x - 1, y) || !at(x + 1, y) || !at(x, y - 1) || !at(x, y + 1)) {
                out[(y * w + x) as usize] = true;
            }
        }
    }
    out
}

fn matched(a: &[bool], b: &[bool], w: i64, h: i64, tol: i64) -> (u64, u64) {
    let (mut n, mut hit) = (0, 0);
    for y in 0..h {
        for x in 0..w {
            if !a[(y * w + x) as usize] {
                continue;
            }
            n += 1;
            'search: for yy in (y - tol).max(0)..=(y + tol).min(h - 1) {
                for xx in (x - tol).max(0)..=(x + tol).min(w - 1) {
                    if b[(yy * w + xx) as usize] {
                        hit += 1;
                        break 'search;
                    }
                }
            }
        }
    }
    (n, hit)
}

impl BoundaryCounts {
    pub fn of(pred: &GrayImage, gt: &GrayImage, tol: u32) -> Result<Self> {
        if pred.dimensions() != gt.dimensions() {
            return Err(Error::size_mismatch(
                "predicted mask",
                pred.dimensions(),
                gt.dimensions(),
            ));
        }
        let p = outline(pred, |v| v != 0);
        let g = outline(gt, |v| v == GT_FOREGROUND);
        let (w, h) = (pred.width() as i64, pred.height() as i64);
        let (np, hp) = matched(&p, &g, w, h, tol as i64);
        let (ng, hg) = matched(&g, &p, w, h, tol as i64);
        Ok(BoundaryCounts {
            pred: np,
            pred_matched: hp,
            truth: ng,
            truth_matched: hg,
        })
    }

    /// Boundary F-measure: harmonic mean of boundary precision and recall.
    pub fn f1(&self) -> f64 {
        let p = if self.pred == 0 {
            1.0
        } else {
            self.pred_matched as f64 / self.pred as f64
        };
        let r = if self.truth == 0 {
            1.0
        } else {
            self.truth_matched as f64 / self.truth as f64
        };
        if p + r == 0.0 {
            0.0
        } else {
            2.0 * p * r / (p + r)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::Luma;

    fn square(x0: u32, y0: u32, s: u32) -> GrayImage {
        GrayImage::from_fn(20, 20, |x, y| {
            Luma([if x >= x0 && x < x0 + s && y >= y0 && y < y0 + s {
                255
            } else {
                0
            }])
        })
    }

    #[test]
    fn exact_outline_scores_one_and_a_shift_within_tolerance_too() {
        let gt = square(5, 5, 8);
        assert_eq!(BoundaryCounts::of(&gt, &gt, 0).unwrap().f1(), 1.0);
        let shifted = square(6, 5, 8);
        assert!(BoundaryCounts::of(&shifted, &gt, 0).unwrap().f1() < 0.9);
        assert_eq!(BoundaryCounts::of(&shifted, &gt, 1).unwrap().f1(), 1.0);
        let shrunk = square(7, 7, 4);
        assert!(BoundaryCounts::of(&shrunk, &gt, 1).unwrap().f1() < 0.1);
    }
}
