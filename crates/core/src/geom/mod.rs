//! Camera geometry (paper §3–4): the pixel spaces, typed points and homographies, lens
//! distortion, and (in submodules) estimation and rectification.
//!
//! ## Conventions
//! - Pixel coordinates: origin at the centre of the top-left pixel, x right, y down.
//! - Spaces: [`ColorPx`] and [`ThermalPx`] are each camera's (undistorted, where a
//!   distortion model is in use) pixels; [`RectPx`] is the shared rectified frame.
//!   A [`Homography<From, To>`] maps only points of its `From` space, so a colour-to-rectified
//!   homography cannot be applied to a thermal point by mistake.
//! - Distortion maps a camera's raw (distorted) pixels to its ideal pixels within the same
//!   space type; see [`distortion`].

pub mod distortion;
mod homography;
mod spaces;

pub use distortion::RadialDistortion;
pub use homography::Homography;
pub use spaces::{ColorPx, Pt, RectPx, Space, ThermalPx};
