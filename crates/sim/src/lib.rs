//! # thermovis-sim
//!
//! Synthetic colour + thermal stereo rigs and scenes with ground truth, used by the tests,
//! the demo and the paper's Table 2 experiment (§7, first experiment).

pub mod layered;
