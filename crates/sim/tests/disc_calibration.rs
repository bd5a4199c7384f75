//! Joint calibration from simulated heated-disc videos (paper §4) over several random rigs and
//! seeds: the disc is detected in both views, the rig calibrated from the centres, and the
//! calibration scored on true correspondences it never saw.

use nalgebra::Vector3;
use thermovis::calib::disc::{correspondence, detect_thermal_disc_u16, ThermalDiscConfig};
use thermovis::calib::hue::{detect_color_disc, learn_target_hue, ColorDiscConfig};
use thermovis::calib::{
    calibrate_points, epipolar_errors, EpipolarSummary, PointCalibrationConfig,
};
use thermovis::geom::Correspondence;
use thermovis::rng::Rng;
use thermovis_sim::disc_video::{disc_video_on, DiscRig, DiscVideoConfig, PinholeView};

fn inside(v: &PinholeView, p: (f64, f64)) -> bool {
    p.0 >= 0.0 && p.1 >= 0.0 && p.0 <= v.width as f64 - 1.0 && p.1 <= v.height as f64 - 1.0
}

#[test]
fn disc_calibration_on_random_rigs_scores_under_a_third_of_a_pixel() {
    let mut medians = Vec::new();
    for seed in 0..4u64 {
        let mut rng = Rng::new(100 + seed);
        let rig = DiscRig::random(&mut rng);
        let video = disc_video_on(
            rig.clone(),
            &DiscVideoConfig {
                frames: 40,
                ..DiscVideoConfig::default()
            },
            &mut rng,
        );
        let firsts: Vec<&image::RgbImage> =
            video.frames.iter().take(12).map(|f| &f.color).collect();
        let mut ccfg = ColorDiscConfig::default();
        ccfg.target_hue_deg = Some(learn_target_hue(&firsts, 5, &ccfg).unwrap().0);
        let tcfg = ThermalDiscConfig::default();
        let points: Vec<Correspondence> = video
            .frames
            .iter()
            .filter_map(|f| {
                let c = detect_color_disc(&f.color, &ccfg).unwrap();
                let t = detect_thermal_disc_u16(&f.thermal, &tcfg).unwrap();
                correspondence(&c, &t).ok()
            })
            .collect();
        let cs = [rig.color.width, rig.color.height];
        let ts = [rig.thermal.width, rig.thermal.height];
        let (calib, _) =
            calibrate_points(&points, cs, ts, &PointCalibrationConfig::default()).unwrap();
        // Unseen true correspondences at the video's depths.
        let mut held = Vec::new();
        while held.len() < 200 {
            let z = rng.range(1.5, 10.0);
            let p = Vector3::new(rng.range(-0.5, 0.5) * z, rng.range(-0.35, 0.35) * z, z);
            if let (Some(c), Some(t)) = (rig.color.project(&p), rig.thermal.project(&p)) {
                if inside(&rig.color, c) && inside(&rig.thermal, t) {
                    held.push(Correspondence::new(c.0, c.1, t.0, t.1));
                }
            }
        }
        let s = EpipolarSummary::from_errors(&epipolar_errors(&calib, &held).unwrap());
        println!(
            "rig {seed}: colour {}x{}, thermal {}x{}: {} disc positions, unseen epipolar median {:.3} px, p90 {:.3}",
            cs[0], cs[1], ts[0], ts[1], points.len(), s.median, s.p90
        );
        medians.push(s.median);
    }
    assert!(medians.iter().all(|m| *m < 0.3), "{medians:?}");
}
