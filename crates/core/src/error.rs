//! The library's one error type. Every variant carries enough context (the value or the
//! item at fault) for the binary to print a one-line reason a user can act on.

use thiserror::Error;

/// Errors returned by thermovis algorithms. Library code never panics on user input.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum Error {
    /// Fewer items than an algorithm needs (points, frames, pixels...).
    #[error("not enough {what}: need at least {needed}, got {got}")]
    NotEnough {
        what: &'static str,
        needed: usize,
        got: usize,
    },
    /// A NaN or infinite number where a finite one is required.
    #[error("non-finite value in {0}")]
    NonFinite(String),
    /// The input does not determine the quantity sought (collinear points, a planar scene...).
    #[error("degenerate configuration: {0}")]
    Degenerate(String),
    /// Two inputs that must agree in size do not.
    #[error("size mismatch: {what} is {got_w}x{got_h}, expected {want_w}x{want_h}")]
    SizeMismatch {
        what: String,
        got_w: u32,
        got_h: u32,
        want_w: u32,
        want_h: u32,
    },
    /// A value outside its valid range or otherwise unusable.
    #[error("invalid {what}: {why}")]
    Invalid { what: String, why: String },
    /// A serialised model or calibration that cannot be read.
    #[error("cannot parse {what}: {why}")]
    Parse { what: String, why: String },
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    pub fn invalid(what: impl Into<String>, why: impl Into<String>) -> Self {
        Error::Invalid {
            what: what.into(),
            why: why.into(),
        }
    }

    pub fn degenerate(why: impl Into<String>) -> Self {
        Error::Degenerate(why.into())
    }

    /// `what` is `got` (w, h) but must be `want` (w, h).
    pub fn size_mismatch(what: impl Into<String>, got: (u32, u32), want: (u32, u32)) -> Self {
        Error::SizeMismatch {
            what: what.into(),
            got_w: got.0,
            got_h: got.1,
            want_w: want.0,
            want_h: want.1,
        }
    }
}
