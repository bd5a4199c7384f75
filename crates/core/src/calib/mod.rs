//! Joint calibration of the colour and thermal cameras (paper §4): the calibration result
//! and its file form. Target detection and estimation from correspondences live in
//! submodules as they are added.

pub mod chessboard;
mod model;

pub use model::{Calibration, CalibrationQuality, DisparityRange, CALIBRATION_VERSION};
