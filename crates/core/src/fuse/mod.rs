//! Fusion (paper §5–6): the rig geometry used per frame, the joint thermal-colour background
//! subtraction of Algorithm 2 and the two-tier pipeline.

mod edge_align;
mod geometry;
mod pipeline;
mod sample;
mod tables;

pub use geometry::{ObjectMap, RigGeometry, REGISTERED_DISPARITY_WINDOW_PX};
pub use pipeline::{
    FrameOutput, FusionConfig, Method, ObjectReport, Pipeline, PipelineConfig, StageTimes,
};
