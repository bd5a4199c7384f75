//! Local background subtraction at each camera (paper §6.2): the thermal per-pixel
//! Gaussian model of eq. 8 ([`thermal`]) and the colour codebook model of eq. 9, after
//! Kim, Chalidabhongse, Harwood & Davis (2005) ([`codebook`]).
//!
//! Both models share the same life cycle: built ready to use by `train(config, frames)`,
//! then `apply(frame, &mut Mask)` per frame into a caller-owned mask; an explicit
//! [`Learning`] switch (frozen means the model does not change at all, so its
//! `to_bytes()` stays identical); `to_bytes()` / `from_bytes()` for saving a trained model
//! (versioned binary format, no file I/O here). Each also exposes the relaxed second-tier
//! test of the paper's Algorithm 2 (`classify_with` / `classify_relaxed`) and per-pixel
//! queries for the joint subtraction in aligned coordinates.

pub mod codebook;
pub mod thermal;

pub use codebook::{CodebookConfig, CodebookModel, CodebookTrainer, ColorFrame};
pub use thermal::{Gray16Image, ThermalConfig, ThermalFrame, ThermalModel};

use crate::{Error, Result};

/// Whether a model adapts to the frames it classifies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Learning {
    /// The model updates itself from each frame it classifies.
    #[default]
    On,
    /// The model does not change at all (no statistics, counters or clock).
    Frozen,
}

/// Bit depth of a thermal frame (and of the frames a thermal model was trained on).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BitDepth {
    Eight,
    Sixteen,
}

impl BitDepth {
    /// Largest pixel value.
    pub fn max_value(self) -> f32 {
        match self {
            BitDepth::Eight => u8::MAX as f32,
            BitDepth::Sixteen => u16::MAX as f32,
        }
    }

    pub fn bits(self) -> u32 {
        match self {
            BitDepth::Eight => 8,
            BitDepth::Sixteen => 16,
        }
    }
}

pub(crate) fn check_size(what: &str, got: (u32, u32), want: (u32, u32)) -> Result<()> {
    if got != want {
        return Err(Error::SizeMismatch {
            what: what.to_string(),
            got_w: got.0,
            got_h: got.1,
            want_w: want.0,
            want_h: want.1,
        });
    }
    Ok(())
}

/// Little-endian writer for the model formats.
pub(crate) struct ByteWriter(pub Vec<u8>);

impl ByteWriter {
    pub fn new(magic: &[u8; 4], version: u32) -> Self {
        let mut w = ByteWriter(Vec::new());
        w.0.extend_from_slice(magic);
        w.u32(version);
        w
    }
    pub fn u8(&mut self, v: u8) {
        self.0.push(v);
    }
    pub fn u32(&mut self, v: u32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    pub fn f32(&mut self, v: f32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
}

/// Little-endian reader with errors naming the model and the field at fault.
pub(crate) struct ByteReader<'a> {
    buf: &'a [u8],
    pos: usize,
    what: &'static str,
}

impl<'a> ByteReader<'a> {
    /// Checks the magic and version; returns the reader positioned after them.
    pub fn new(buf: &'a [u8], what: &'static str, magic: &[u8; 4], version: u32) -> Result<Self> {
        let mut r = ByteReader { buf, pos: 0, what };
        let m = r.take(4, "magic")?;
        if m != magic {
            return Err(r.err(format!(
                "bad magic {:?}, expected {:?}",
                String::from_utf8_lossy(m),
                String::from_utf8_lossy(magic)
            )));
        }
        let v = r.u32("version")?;
        if v != version {
            return Err(r.err(format!(
                "format version {v}, this build reads version {version}"
            )));
        }
        Ok(r)
    }
    pub fn err(&self, why: String) -> Error {
        Error::Parse {
            what: self.what.to_string(),
            why,
        }
    }
    fn take(&mut self, n: usize, field: &str) -> Result<&'a [u8]> {
        if self.buf.len() - self.pos < n {
            return Err(self.err(format!(
                "truncated at byte {} reading {field}: need {n} more bytes, {} left",
                self.pos,
                self.buf.len() - self.pos
            )));
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }
    pub fn u8(&mut self, field: &str) -> Result<u8> {
        Ok(self.take(1, field)?[0])
    }
    /// The learning flag both model formats store (0 = on, 1 = frozen).
    pub fn learning(&mut self) -> Result<Learning> {
        match self.u8("learning flag")? {
            0 => Ok(Learning::On),
            1 => Ok(Learning::Frozen),
            v => Err(self.err(format!("learning flag {v}, expected 0 or 1"))),
        }
    }
    pub fn u32(&mut self, field: &str) -> Result<u32> {
        let s = self.take(4, field)?;
        Ok(u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
    }
    pub fn f32(&mut self, field: &str) -> Result<f32> {
        let s = self.take(4, field)?;
        Ok(f32::from_le_bytes([s[0], s[1], s[2], s[3]]))
    }
    /// A finite f32 (config and statistics fields).
    pub fn f32_finite(&mut self, field: &str) -> Result<f32> {
        let v = self.f32(field)?;
        if !v.is_finite() {
            return Err(self.err(format!("{field} is not finite ({v})")));
        }
        Ok(v)
    }
    /// Bytes left; used to check an array length before allocating for it.
    pub fn remaining(&self) -> usize {
        self.buf.len() - self.pos
    }
    pub fn finish(&self) -> Result<()> {
        if self.pos != self.buf.len() {
            return Err(self.err(format!(
                "{} trailing bytes after the model",
                self.buf.len() - self.pos
            )));
        }
        Ok(())
    }
}
