//! Joint calibration of the colour and thermal cameras (paper §4): the calibration result
//! and its file form. Target detection and estimation from correspondences live in
//! submodules as they are added.

pub mod chessboard;
pub mod disc;
pub mod ellipse;
pub mod hue;
mod model;
mod points;
mod refine;
mod regions;

pub use model::{Calibration, CalibrationQuality, DisparityRange, CALIBRATION_VERSION};
pub use points::{
    calibrate_points, epipolar_errors, summarize, DistortionModel, EpipolarSummary,
    PointCalibrationConfig, PointCalibrationReport, AUTO_MIN_GAIN,
};
pub use refine::PRIOR_K_SIGMA;
