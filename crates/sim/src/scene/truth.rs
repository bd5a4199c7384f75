//! Per-frame truth of the benchmark scenes (contract: `truth.json`), and the true rectified
//! disparity of a 3-D point (§3.4's `d = x'_t − x'_c` under the contract's sign), which is what
//! the blob-homography tests compare an estimated disparity with.

use crate::rig::StereoRig;
use nalgebra::Point3;
use serde::{Deserialize, Serialize};
use thermovis::geom::{ColorPx, Homography, RectPx, ThermalPx};

/// One person in one frame. `center_m` is the torso centre in the colour camera frame.
/// `bbox_*` are `[x, y, w, h]` of the person's ground-truth pixels (`None`/absent when no pixel
/// is visible in that view, e.g. fully occluded or outside the image).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PersonTruth {
    pub id: u32,
    pub center_m: [f64; 3],
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bbox_color: Option<[u32; 4]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bbox_thermal: Option<[u32; 4]>,
    /// Ground-truth pixels of this person in the colour view.
    #[serde(default)]
    pub visible_px_color: usize,
    /// ... and in the thermal view.
    #[serde(default)]
    pub visible_px_thermal: usize,
}

/// True rectified disparity of world point `x` (colour camera frame): project it into both
/// cameras' ideal (undistorted) pixels, rectify with `h_color` / `h_thermal`, return
/// `x'_t − x'_c`. `None` when the point is behind either camera or a homography sends it to
/// infinity. The rectifying homographies act on ideal pixels, as the calibration file says
/// (undistortion is applied before them).
pub fn true_disparity(
    rig: &StereoRig,
    h_color: &Homography<ColorPx, RectPx>,
    h_thermal: &Homography<ThermalPx, RectPx>,
    x: &Point3<f64>,
) -> Option<f64> {
    let c = h_color.apply(rig.color.project_ideal(x)?)?;
    let t = h_thermal.apply(rig.thermal.project_ideal(x)?)?;
    Some(t.x - c.x)
}

/// Rectified row difference `y'_t − y'_c` of `x` (0 for a correct rectification); a check on
/// a calibration, beside [`true_disparity`].
pub fn rectified_row_error(
    rig: &StereoRig,
    h_color: &Homography<ColorPx, RectPx>,
    h_thermal: &Homography<ThermalPx, RectPx>,
    x: &Point3<f64>,
) -> Option<f64> {
    let c = h_color.apply(rig.color.project_ideal(x)?)?;
    let t = h_thermal.apply(rig.thermal.project_ideal(x)?)?;
    Some(t.y - c.y)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parallel_rig_disparity_is_minus_f_b_over_z() {
        let rig = StereoRig::parallel(340.0, [320, 240], 340.0, [320, 240], 0.1).unwrap();
        let (hc, ht) = (Homography::identity(), Homography::identity());
        for z in [2.0, 5.0, 10.0] {
            let x = Point3::new(0.3, -0.2, z);
            let d = true_disparity(&rig, &hc, &ht, &x).unwrap();
            assert!((d + 340.0 * 0.1 / z).abs() < 1e-9, "z {z}: {d}");
            assert!(rectified_row_error(&rig, &hc, &ht, &x).unwrap().abs() < 1e-12);
        }
        assert!(true_disparity(&rig, &hc, &ht, &Point3::new(0.0, 0.0, -1.0)).is_none());
    }
}
