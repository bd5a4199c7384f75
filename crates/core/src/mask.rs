//! Binary masks (contract: 8-bit single channel, 0 = background, 255 = foreground).
//!
//! [`Mask`] is a thin newtype over [`GrayImage`] so that every stage agrees on the codes;
//! the counting helpers are what the tests and the evaluation use to score masks.

use image::GrayImage;

use crate::{Error, Result};

/// Foreground code in a [`Mask`].
pub const FG: u8 = 255;
/// Background code in a [`Mask`].
pub const BG: u8 = 0;

/// A binary mask: each pixel is [`BG`] (0) or [`FG`] (255).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Mask(GrayImage);

/// An empty (0×0) mask, as `Mask::new(0, 0)` makes it.
impl Default for Mask {
    fn default() -> Self {
        Mask::new(0, 0)
    }
}

impl Mask {
    /// An all-background mask.
    pub fn new(width: u32, height: u32) -> Self {
        Mask(GrayImage::new(width, height))
    }

    /// Wraps a grey image, mapping every non-zero value to [`FG`].
    pub fn from_gray_threshold(img: GrayImage) -> Self {
        let mut img = img;
        for p in img.iter_mut() {
            *p = if *p != 0 { FG } else { BG };
        }
        Mask(img)
    }

    /// Wraps a grey image that must hold only 0 and 255.
    pub fn try_from_gray(img: GrayImage) -> Result<Self> {
        if let Some(v) = img.iter().find(|&&v| v != FG && v != BG) {
            return Err(Error::invalid(
                "mask",
                format!("pixel value {v}; a mask holds only 0 and 255"),
            ));
        }
        Ok(Mask(img))
    }

    pub fn width(&self) -> u32 {
        self.0.width()
    }

    pub fn height(&self) -> u32 {
        self.0.height()
    }

    pub fn dimensions(&self) -> (u32, u32) {
        self.0.dimensions()
    }

    /// Number of pixels.
    pub fn len(&self) -> usize {
        self.0.as_raw().len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Row-major pixel codes.
    pub fn as_raw(&self) -> &[u8] {
        self.0.as_raw()
    }

    /// Row-major pixel codes, mutable. Writers must store only [`BG`] or [`FG`].
    pub fn as_raw_mut(&mut self) -> &mut [u8] {
        &mut self.0
    }

    pub fn as_gray(&self) -> &GrayImage {
        &self.0
    }

    pub fn into_gray(self) -> GrayImage {
        self.0
    }

    /// Whether (x, y) is foreground; out-of-range pixels are background.
    pub fn get(&self, x: u32, y: u32) -> bool {
        x < self.width() && y < self.height() && self.0.as_raw()[self.idx(x, y)] != BG
    }

    /// Sets (x, y); out-of-range writes are ignored.
    pub fn set(&mut self, x: u32, y: u32, fg: bool) {
        if x < self.width() && y < self.height() {
            let i = self.idx(x, y);
            self.0.as_mut()[i] = if fg { FG } else { BG };
        }
    }

    fn idx(&self, x: u32, y: u32) -> usize {
        y as usize * self.width() as usize + x as usize
    }

    pub fn fill(&mut self, fg: bool) {
        let v = if fg { FG } else { BG };
        self.0.as_mut().fill(v);
    }

    /// Number of foreground pixels.
    pub fn count_foreground(&self) -> usize {
        self.0.iter().filter(|&&v| v != BG).count()
    }

    /// Number of pixels foreground in both masks (sizes must match).
    pub fn count_and(&self, other: &Mask) -> Result<usize> {
        self.check_same_size(other, "second mask")?;
        Ok(self
            .as_raw()
            .iter()
            .zip(other.as_raw())
            .filter(|(&a, &b)| a != BG && b != BG)
            .count())
    }

    /// Errors unless `other` has this mask's size; `what` names `other` in the message.
    pub fn check_same_size(&self, other: &Mask, what: &str) -> Result<()> {
        if self.dimensions() != other.dimensions() {
            return Err(Error::SizeMismatch {
                what: what.to_string(),
                got_w: other.width(),
                got_h: other.height(),
                want_w: self.width(),
                want_h: self.height(),
            });
        }
        Ok(())
    }
}

impl From<Mask> for GrayImage {
    fn from(m: Mask) -> Self {
        m.0
    }
}

impl TryFrom<GrayImage> for Mask {
    type Error = Error;
    fn try_from(img: GrayImage) -> Result<Self> {
        Mask::try_from_gray(img)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn set_get_count() {
        let mut m = Mask::new(4, 3);
        m.set(1, 2, true);
        m.set(3, 0, true);
        m.set(9, 9, true); // ignored
        assert!(m.get(1, 2) && m.get(3, 0) && !m.get(0, 0) && !m.get(9, 9));
        assert_eq!(m.count_foreground(), 2);
        let mut n = Mask::new(4, 3);
        n.set(1, 2, true);
        assert_eq!(m.count_and(&n).unwrap(), 1);
        assert!(matches!(
            m.count_and(&Mask::new(3, 3)),
            Err(Error::SizeMismatch { got_w: 3, .. })
        ));
    }

    #[test]
    fn conversions_check_codes() {
        let mut g = GrayImage::new(2, 1);
        g.as_mut()[0] = 7;
        assert!(Mask::try_from(g.clone()).is_err());
        let m = Mask::from_gray_threshold(g);
        assert_eq!(m.as_raw(), &[255, 0]);
        let back: GrayImage = m.into();
        assert_eq!(back.as_raw(), &[255, 0]);
    }
}
