//! Online registration (paper §5): each blob's boundary taken into the rectified frame, the
//! per-pair disparity of Algorithm 1 from scan lines over the two rectified boundaries, and
//! the multi-modal split of the paper's future work (§8).

mod boundary;
mod scanline;

pub use boundary::{BoundarySegments, LineCrossings, Segment};
pub use scanline::{
    disparity_modes, estimate_disparity, estimate_disparity_clipped, estimate_disparity_with_halo,
    Borders, DisparityEstimate, DisparityMode, ScanLineConfig,
};
