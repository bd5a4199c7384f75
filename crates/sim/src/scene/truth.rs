//! Per-frame truth of the benchmark scenes (contract: `truth.json`), and the true rectified
//! disparity of a 3-D point (§3.4's `d = x'_t − x'_c` under the contract's sign), which is what
//! the blob-homography tests compare an estimated disparity with.

use crate::rig::{RigJson, StereoRig};
use nalgebra::Point3;
use serde::{Deserialize, Serialize};
use thermovis::geom::{ColorPx, Homography, RectPx, ThermalPx};
use thermovis::{Error, Result};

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

impl PersonTruth {
    /// True disparity of the torso centre under a rectification (see [`true_disparity`]).
    pub fn disparity(
        &self,
        rig: &StereoRig,
        h_color: &Homography<ColorPx, RectPx>,
        h_thermal: &Homography<ThermalPx, RectPx>,
    ) -> Option<f64> {
        true_disparity(rig, h_color, h_thermal, &Point3::from(self.center_m))
    }
}

/// One frame of a parsed `truth.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TruthFrame {
    pub stem: String,
    #[serde(default)]
    pub people: Vec<PersonTruth>,
}

/// A parsed `truth.json` (the `scene` block is informative and not read back).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TruthFile {
    pub rig: RigJson,
    pub frames: Vec<TruthFrame>,
}

impl TruthFile {
    /// Parse `truth.json` text; errors name what is wrong.
    pub fn parse(text: &str) -> Result<Self> {
        serde_json::from_str(text).map_err(|e| Error::Parse {
            what: "truth.json".into(),
            why: e.to_string(),
        })
    }

    /// The rig the sequence was rendered with.
    pub fn stereo_rig(&self) -> Result<StereoRig> {
        StereoRig::from_json(&self.rig)
    }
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
    fn truth_file_parses_and_rejects_garbage() {
        let rig = StereoRig::parallel(340.0, [320, 240], 340.0, [320, 240], 0.1).unwrap();
        let text = serde_json::json!({
            "rig": rig.to_json(),
            "frames": [{"stem": "000001", "people": [{"id": 1, "center_m": [0.0, 0.2, 4.0],
                         "bbox_color": [10, 20, 30, 40]}]}],
            "scene": {"name": "x"}
        })
        .to_string();
        let t = TruthFile::parse(&text).unwrap();
        assert_eq!(t.frames[0].people[0].bbox_color, Some([10, 20, 30, 40]));
        let r = t.stereo_rig().unwrap();
        let (hc, ht) = (Homography::identity(), Homography::identity());
        let d = t.frames[0].people[0].disparity(&r, &hc, &ht).unwrap();
        assert!((d + 340.0 * 0.1 / 4.0).abs() < 1e-9);
        let e = TruthFile::parse("{\"frames\": 3}").unwrap_err().to_string();
        assert!(e.contains("truth.json"), "{e}");
    }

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
