//! Joint calibration of the colour and thermal cameras (paper §4): the calibration result
//! and its file form. Target detection and estimation from correspondences live in
//! submodules as they are added.

pub mod disc;
pub mod ellipse;
pub mod hue;
mod model;
mod points;
mod regions;

pub use model::{Calibration, CalibrationQuality, DisparityRange, CALIBRATION_VERSION};
pub use points::{
    calibrate_points, epipolar_errors, EpipolarSummary, PointCalibrationConfig,
    PointCalibrationReport,
};
