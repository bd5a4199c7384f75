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
//! - Fundamental matrix: `x_tᵀ F x_c = 0` ([`Fundamental`]); disparity `d = x'_t − x'_c`.
//!
//! ## Estimation (paper §4), all on undistorted pixels
//! - [`homography_dlt`] / [`homography_ransac`] ([`estimate_h`]): normalised DLT, 4-point
//!   LO-MSAC on the forward transfer error.
//! - [`fundamental_8point`] / [`fundamental_ransac`] ([`fundamental`]): normalised 8-point with
//!   rank 2; LO-MSAC on the Sampson distance; typed errors for collinear or planar input.
//! - [`refine_fundamental`] ([`refine_f`]): Levenberg–Marquardt on the Sampson distance over a
//!   minimal rank-2 parametrisation.
//! - [`rectify_uncalibrated`] / [`disparity_range`] ([`rectify`]): Hartley's uncalibrated
//!   rectification into one shared frame at about colour-pixel scale.

pub mod camera;
pub mod distortion;
pub mod estimate_h;
#[cfg(test)]
mod estimation_tests;
pub mod fundamental;
mod homography;
pub mod lens;
mod numeric;
pub mod ransac;
pub mod rectify;
pub mod refine_f;
mod spaces;
#[cfg(test)]
pub(crate) mod test_rig;

pub use camera::{
    blob_homography, plane_homography, AffineCamera, Camera, Intrinsics, ParallelModel,
};
pub use distortion::{InverseRadialTable, RadialDistortion, INVERSE_TABLE_STEP_PX2};
pub use estimate_h::{homography_dlt, homography_ransac, transfer_error};
pub use fundamental::{fundamental_8point, fundamental_ransac, Fundamental};
pub use homography::Homography;
pub use lens::LensDistortion;
pub use ransac::{RansacConfig, RansacFit};
pub use rectify::{disparity_range, rectify_uncalibrated, ColorXRow, Rectification, RectifyConfig};
pub use refine_f::{refine_fundamental, refine_fundamental_weighted, sampson_cost};
pub use spaces::{ColorPx, Pt, RectPx, Space, ThermalPx};

/// One point correspondence between the two cameras (raw pixels unless a function says
/// otherwise): the same scene point seen in colour and in thermal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Correspondence {
    pub color: Pt<ColorPx>,
    pub thermal: Pt<ThermalPx>,
}

impl Correspondence {
    pub fn new(xc: f64, yc: f64, xt: f64, yt: f64) -> Self {
        Correspondence {
            color: Pt::new(xc, yc),
            thermal: Pt::new(xt, yt),
        }
    }

    pub fn is_finite(&self) -> bool {
        self.color.is_finite() && self.thermal.is_finite()
    }
}
