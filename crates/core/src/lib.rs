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
//! ## Quick start
//!
//! Train the two background models on empty frames, build a [`fuse::Pipeline`] for the rig,
//! then give it one frame pair at a time; each [`fuse::FrameOutput`] holds the fused mask in
//! the colour view and the tracked objects with their disparities. Here the two streams are
//! already pixel-aligned ([`fuse::RigGeometry::registered`]); for a side-by-side rig, build
//! the geometry from a [`calib::Calibration`] (`RigGeometry::calibrated`), which
//! [`calib::calibrate_points`] fits from colour-thermal correspondences and the `thermovis
//! calibrate` command from a heated-disc video.
//!
//! ```
//! use image::{GrayImage, Luma, Rgb, RgbImage};
//! use thermovis::bgs::{CodebookModel, ColorFrame, ThermalFrame, ThermalModel};
//! use thermovis::fuse::{Method, Pipeline, PipelineConfig, RigGeometry};
//!
//! let (w, h) = (160, 120);
//! // An empty room: a grey wall at 20 °C (thermal grey level 60), with a little texture.
//! let wall = RgbImage::from_fn(w, h, |x, y| Rgb([120 + ((x * 7 + y * 3) % 9) as u8; 3]));
//! let cold = GrayImage::from_fn(w, h, |x, y| Luma([60 + ((x + y) % 3) as u8]));
//! // A person: a blue, warm (grey level 200) upright box that walks to the right.
//! let frame = |t: u32| {
//!     let inside = |x: u32, y: u32| (30 + 2 * t..52 + 2 * t).contains(&x) && (30..100).contains(&y);
//!     let color = RgbImage::from_fn(w, h, |x, y| {
//!         if inside(x, y) { Rgb([40, 60, 170]) } else { *wall.get_pixel(x, y) }
//!     });
//!     let thermal = GrayImage::from_fn(w, h, |x, y| {
//!         if inside(x, y) { Luma([200]) } else { *cold.get_pixel(x, y) }
//!     });
//!     (color, thermal)
//! };
//!
//! let cfg = PipelineConfig::default();
//! let codebook = CodebookModel::train(cfg.codebook, &[ColorFrame::Rgb(&wall); 10])?;
//! let thermal = ThermalModel::train(cfg.thermal, &[ThermalFrame::U8(&cold); 10])?;
//! let geometry = RigGeometry::registered([w, h]);
//! let mut pipeline = Pipeline::new(cfg.fusion, Method::Fused, geometry, codebook, thermal, None)?;
//!
//! let mut out = Default::default();
//! for t in 0..12 {
//!     let (color, thermal) = frame(t);
//!     pipeline.process_into(ColorFrame::Rgb(&color), ThermalFrame::U8(&thermal), &mut out)?;
//! }
//! // The last frame's person covers 22 x 70 = 1540 pixels.
//! let found = out.mask.count_foreground();
//! assert!((1500..1600).contains(&found), "{found} pixels");
//! let person = out.objects.first().expect("one person tracked");
//! assert!(person.disparity_px.is_some_and(|d| d.abs() < 1.0), "{person:?}");
//! # Ok::<(), thermovis::Error>(())
//! ```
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
