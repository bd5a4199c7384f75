//! Evaluation against ground truth (paper §7, Table 3): pixel counters pooled over frames,
//! with the contract's "don't care" codes (any ground-truth value other than 0 and 255 is
//! left out of every count), and the usual scores derived from them.

mod boundary;
mod overlay;

pub use boundary::BoundaryCounts;
pub use overlay::{mask_overlay, truth_overlay, COLOR_FN, COLOR_FP, COLOR_TP};

use crate::{Error, Result};
use image::GrayImage;
use serde::{Deserialize, Serialize};

/// Ground-truth value for background.
pub const GT_BACKGROUND: u8 = 0;
/// Ground-truth value for foreground.
pub const GT_FOREGROUND: u8 = 255;

/// Confusion counts in pixels. Add frames with [`Counts::add`] or `+=`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Counts {
    pub tp: u64,
    pub fp: u64,
    #[serde(rename = "fn")]
    pub fn_: u64,
    pub tn: u64,
    /// Pixels whose ground truth is neither 0 nor 255.
    pub dont_care: u64,
}

impl std::ops::AddAssign for Counts {
    fn add_assign(&mut self, o: Counts) {
        self.tp += o.tp;
        self.fp += o.fp;
        self.fn_ += o.fn_;
        self.tn += o.tn;
        self.dont_care += o.dont_care;
    }
}

/// Scores as fractions in [0, 1]. A ratio whose denominator is zero is defined as follows:
/// precision and recall are 1 when there is nothing to find and nothing was found (so an empty
/// frame predicted empty scores perfectly), F1 and IoU likewise; rates with no negatives are 0.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Scores {
    pub precision: f64,
    pub recall: f64,
    pub f1: f64,
    /// False-negative rate fn / (tp + fn).
    pub fnr: f64,
    /// False-positive rate fp / (fp + tn).
    pub fpr: f64,
    /// Intersection over union tp / (tp + fp + fn).
    pub iou: f64,
}

fn ratio(num: u64, den: u64, empty: f64) -> f64 {
    if den == 0 {
        empty
    } else {
        num as f64 / den as f64
    }
}

impl Counts {
    /// Counts one predicted mask (any non-zero is foreground) against ground truth.
    pub fn of(pred: &GrayImage, gt: &GrayImage) -> Result<Counts> {
        if pred.dimensions() != gt.dimensions() {
            return Err(Error::size_mismatch(
                "predicted mask",
                pred.dimensions(),
                gt.dimensions(),
            ));
        }
        let mut c = Counts::default();
        for (&p, &g) in pred.as_raw().iter().zip(gt.as_raw()) {
            let p = p != 0;
            match g {
                GT_FOREGROUND if p => c.tp += 1,
                GT_FOREGROUND => c.fn_ += 1,
                GT_BACKGROUND if p => c.fp += 1,
                GT_BACKGROUND => c.tn += 1,
                _ => c.dont_care += 1,
            }
        }
        Ok(c)
    }

    pub fn add(&mut self, other: Counts) {
        *self += other;
    }

    pub fn scores(&self) -> Scores {
        let nothing = self.tp + self.fp + self.fn_ == 0;
        let empty = if nothing { 1.0 } else { 0.0 };
        let precision = ratio(
            self.tp,
            self.tp + self.fp,
            if self.fn_ == 0 { 1.0 } else { 0.0 },
        );
        let recall = ratio(self.tp, self.tp + self.fn_, 1.0);
        let f1 = ratio(2 * self.tp, 2 * self.tp + self.fp + self.fn_, empty);
        Scores {
            precision,
            recall,
            f1,
            fnr: ratio(self.fn_, self.tp + self.fn_, 0.0),
            fpr: ratio(self.fp, self.fp + self.tn, 0.0),
            iou: ratio(self.tp, self.tp + self.fp + self.fn_, empty),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn img(w: u32, h: u32, px: &[u8]) -> GrayImage {
        GrayImage::from_raw(w, h, px.to_vec()).unwrap()
    }

    #[test]
    fn counts_and_scores_on_a_hand_made_frame() {
        let gt = img(4, 1, &[255, 255, 0, 128]);
        let pred = img(4, 1, &[255, 0, 255, 255]);
        let c = Counts::of(&pred, &gt).unwrap();
        assert_eq!(
            c,
            Counts {
                tp: 1,
                fp: 1,
                fn_: 1,
                tn: 0,
                dont_care: 1
            }
        );
        let s = c.scores();
        assert_eq!(
            (s.precision, s.recall, s.f1, s.fnr, s.fpr),
            (0.5, 0.5, 0.5, 0.5, 1.0)
        );
        assert!((s.iou - 1.0 / 3.0).abs() < 1e-12);
    }

    #[test]
    fn empty_truth_predicted_empty_is_perfect() {
        let gt = img(2, 1, &[0, 0]);
        let s = Counts::of(&img(2, 1, &[0, 0]), &gt).unwrap().scores();
        assert_eq!(
            (s.precision, s.recall, s.f1, s.iou, s.fpr),
            (1.0, 1.0, 1.0, 1.0, 0.0)
        );
    }

    #[test]
    fn pooled_counts_add_up_and_sizes_must_match() {
        let gt = img(2, 1, &[255, 0]);
        let mut total = Counts::default();
        total += Counts::of(&img(2, 1, &[255, 0]), &gt).unwrap();
        total += Counts::of(&img(2, 1, &[0, 255]), &gt).unwrap();
        assert_eq!(
            total,
            Counts {
                tp: 1,
                fp: 1,
                fn_: 1,
                tn: 1,
                dont_care: 0
            }
        );
        assert!(matches!(
            Counts::of(&img(1, 1, &[0]), &gt),
            Err(Error::SizeMismatch { .. })
        ));
    }
}
