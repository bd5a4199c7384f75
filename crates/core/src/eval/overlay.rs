//! Pictures of a segmentation: the paper's Fig. 13 colouring against ground truth (pink where
//! correct, red for false negatives, blue for false positives) and a plain tinted overlay.

use super::{GT_BACKGROUND, GT_FOREGROUND};
use crate::{Error, Result};
use image::{GrayImage, Rgb, RgbImage};

/// Correctly classified foreground (the paper's pink).
pub const COLOR_TP: [u8; 3] = [255, 105, 180];
/// False negatives (red).
pub const COLOR_FN: [u8; 3] = [230, 20, 20];
/// False positives (blue).
pub const COLOR_FP: [u8; 3] = [30, 80, 255];

fn check(frame: &RgbImage, m: &GrayImage, what: &str) -> Result<()> {
    if frame.dimensions() != m.dimensions() {
        return Err(Error::size_mismatch(
            what,
            m.dimensions(),
            frame.dimensions(),
        ));
    }
    Ok(())
}

fn blend(a: [u8; 3], b: [u8; 3], t: f32) -> Rgb<u8> {
    Rgb([0, 1, 2].map(|c| (a[c] as f32 * (1.0 - t) + b[c] as f32 * t).round() as u8))
}

/// The frame, dimmed, with TP / FN / FP pixels painted in the paper's colours; don't-care
/// ground truth is left dimmed.
pub fn truth_overlay(frame: &RgbImage, pred: &GrayImage, gt: &GrayImage) -> Result<RgbImage> {
    check(frame, pred, "predicted mask")?;
    check(frame, gt, "ground-truth mask")?;
    Ok(RgbImage::from_fn(frame.width(), frame.height(), |x, y| {
        let f = frame.get_pixel(x, y).0;
        let p = pred.get_pixel(x, y).0[0] != 0;
        match (gt.get_pixel(x, y).0[0], p) {
            (GT_FOREGROUND, true) => blend(f, COLOR_TP, 0.7),
            (GT_FOREGROUND, false) => blend(f, COLOR_FN, 0.85),
            (GT_BACKGROUND, true) => blend(f, COLOR_FP, 0.85),
            _ => blend(f, [0, 0, 0], 0.45),
        }
    }))
}

/// The frame with the mask tinted in `color` (no ground truth needed).
pub fn mask_overlay(frame: &RgbImage, mask: &GrayImage, color: [u8; 3]) -> Result<RgbImage> {
    check(frame, mask, "mask")?;
    Ok(RgbImage::from_fn(frame.width(), frame.height(), |x, y| {
        let f = frame.get_pixel(x, y).0;
        if mask.get_pixel(x, y).0[0] != 0 {
            blend(f, color, 0.6)
        } else {
            Rgb(f)
        }
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::Luma;

    #[test]
    fn colours_follow_the_confusion_class() {
        let frame = RgbImage::from_pixel(4, 1, Rgb([100, 100, 100]));
        let gt = GrayImage::from_raw(4, 1, vec![255, 255, 0, 0]).unwrap();
        let pred = GrayImage::from_raw(4, 1, vec![255, 0, 255, 0]).unwrap();
        let o = truth_overlay(&frame, &pred, &gt).unwrap();
        let dominant = |p: &Rgb<u8>| {
            p.0.iter()
                .enumerate()
                .max_by_key(|(_, v)| **v)
                .map(|(i, _)| i)
                .unwrap()
        };
        assert_eq!(dominant(o.get_pixel(1, 0)), 0); // FN red
        assert_eq!(dominant(o.get_pixel(2, 0)), 2); // FP blue
        assert!(o.get_pixel(3, 0).0[0] < 100); // TN dimmed
        assert!(o.get_pixel(0, 0).0[0] > 200); // TP pink
        let bad = GrayImage::from_pixel(3, 1, Luma([0]));
        assert!(truth_overlay(&frame, &bad, &gt).is_err());
    }
}
