//! Tracking (paper §6.1): the local blob trackers of each camera (eq. 6) and the combined
//! tracker that smooths each matched object's disparity (eq. 7).

mod disparity;
mod local;

pub use disparity::{DisparityTracker, DisparityTrackerConfig, MAX_WINDOW};
pub use local::{
    Appearance, BBox, LocalTracker, LocalTrackerConfig, Observation, Track, TrackState,
};
