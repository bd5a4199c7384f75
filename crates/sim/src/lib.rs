//! # thermovis-sim
//!
//! Synthetic colour + thermal stereo rigs and scenes with ground truth, used by the tests,
//! the demo and the paper's Table 2 experiment (§7, first experiment).

pub mod calib_video;
pub mod disc_video;
pub mod layered;
pub mod rig;
pub mod scene;
pub mod true_calib;
pub mod warping;
