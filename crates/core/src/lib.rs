//! # thermovis
//!
//! Human segmentation by geometrically fusing visible-light and thermal video, after
//! Zhao & Cheung, "Human segmentation by geometrically fusing visible-light and thermal
//! imageries", Multimedia Tools and Applications (2012).
//!
//! This crate holds every algorithm and no file or terminal I/O (but for the hidden
//! `test_support`, which the workspace's tests use); the `thermovis` binary
//! (crate `thermovis-cli`) reads and writes files around it.
//!
//! ## Conventions (see also `CONTRACT.md`)
//! - Pixel coordinates: origin at the centre of the top-left pixel, x right (column), y down (row).
//! - The colour camera is the reference view; fused masks are in colour pixels.
//! - Fundamental matrix: `x_t^T F x_c = 0` for a colour point `x_c` and its thermal point `x_t`.
//! - `H_c`, `H_t` map (undistorted) colour / thermal pixels into one shared rectified frame
//!   where corresponding points share y; disparity `d = x'_t - x'_c` in rectified pixels.
//! - Masks: 0 = background, 255 = foreground; other values in ground truth are "don't care".

pub mod bgs;
pub mod blobs;
pub mod calib;
pub mod error;
pub mod eval;
pub mod fuse;
pub mod geom;
pub mod mask;
pub mod pair;
pub mod privacy;
pub mod register;
pub mod rng;
pub mod track;

/// Support for this workspace's tests (not part of the library's API).
#[doc(hidden)]
pub mod test_support {
    /// Reports why a test skips (a missing system program or data folder), past libtest's
    /// output capture: a passing test's `eprintln!` output is never shown, so a plain
    /// `cargo test` would hide the skip.
    pub fn skip(reason: std::fmt::Arguments<'_>) {
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), "{reason}");
    }
}

pub use error::{Error, Result};
pub use mask::Mask;
pub use pair::Pair;
