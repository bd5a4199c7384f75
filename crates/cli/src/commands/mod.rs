//! One module per command.

pub mod bench;
pub mod calibrate;
pub mod check_calib;
pub mod demo;
pub mod eval;
pub mod segment;
pub mod simulate;
