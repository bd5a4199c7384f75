//! Privacy rendering (paper §7, last experiment; Fig. 14): a person's pixels, given by the
//! fused mask, are hidden in the colour frame by a solid fill, by painting the background
//! model's image over them (removal: the person becomes transparent), or by a strong blur or
//! pixelation. The mask is expected to be dilated by the caller by a small safety margin, as
//! a segmentation is never exact at the boundary.

// Channel loops index three parallel arrays; iterator chains would obscure them.
#![allow(clippy::needless_range_loop)]

use crate::{Error, Result};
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
    /// A box blur of this radius applied three times (close to a Gaussian of σ ≈ radius).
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

fn box_blur3(img: &RgbImage, r: u32) -> RgbImage {
    let mut a = img.clone();
    for _ in 0..3 {
        a = box_blur_pass(&a, r, true);
        a = box_blur_pass(&a, r, false);
    }
    a
}

/// One separable box-filter pass with a running sum (edges clamp).
fn box_blur_pass(img: &RgbImage, r: u32, horizontal: bool) -> RgbImage {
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
