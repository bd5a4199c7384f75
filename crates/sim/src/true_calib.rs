//! The calibration a perfect calibration procedure would produce for a simulated rig: the
//! true fundamental matrix, the true (calibrated) rectification, the true radial distortion,
//! the disparity range of the scene's depths and the global warping homography of the
//! baseline. Tests use it to judge the fusion stages apart from estimation error.

use crate::rig::StereoRig;
use nalgebra::{Matrix3, Point3};
use thermovis::calib::{Calibration, CalibrationQuality, DisparityRange};
use thermovis::geom::{homography_ransac, Camera, Pt, RadialDistortion, RansacConfig, Space};
use thermovis::rng::Rng;
use thermovis::{Error, Pair, Result};

fn radial<S: Space>(c: &Camera<S>) -> Result<Option<RadialDistortion>> {
    match &c.lens {
        None => Ok(None),
        Some(l) if l.tangential.iter().all(|d| *d == 0.0) => {
            Ok(Some(RadialDistortion::new(l.center, l.radial.clone())?))
        }
        Some(_) => Err(Error::invalid(
            "rig lens",
            "tangential distortion has no place in the calibration file",
        )),
    }
}

fn skew(v: &nalgebra::Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// The true calibration of `rig` for objects at depths `z_m` (metres, colour camera frame),
/// with the disparity range widened by `margin_px`.
pub fn true_calibration(
    rig: &StereoRig,
    z_m: (f64, f64),
    margin_px: f64,
    seed: u64,
) -> Result<Calibration> {
    // Relative pose colour -> thermal: X_t = R X_c + t (world = colour camera frame).
    let (rc, tc) = (rig.color.rotation(), rig.color.translation());
    let (rt, tt) = (rig.thermal.rotation(), rig.thermal.translation());
    let r = rt * rc.transpose();
    let t = tt - r * tc;
    let kc_inv = rig.color.intrinsics.inverse_matrix();
    let kt_inv = rig.thermal.intrinsics.inverse_matrix();
    let f = kt_inv.transpose() * skew(&t) * r * kc_inv;
    let (h_color, h_thermal) = rig.true_rectification()?;
    let mut rng = Rng::new(seed);
    let (mut dmin, mut dmax) = (f64::MAX, f64::MIN);
    let mut warp_pairs = Vec::new();
    let mut tries = 0;
    while warp_pairs.len() < 400 && tries < 40_000 {
        tries += 1;
        let z = rng.range(z_m.0, z_m.1);
        let p = Point3::new(rng.range(-0.7, 0.7) * z, rng.range(-0.5, 0.5) * z, z);
        let (Some(c), Some(th)) = (rig.color.project_ideal(&p), rig.thermal.project_ideal(&p))
        else {
            continue;
        };
        let (Some(rc), Some(rt)) = (h_color.apply(c), h_thermal.apply(th)) else {
            continue;
        };
        if let Some((cr, tr)) = rig.project_visible(&p) {
            let d = rt.x - rc.x;
            dmin = dmin.min(d);
            dmax = dmax.max(d);
            warp_pairs.push((Pt::new(tr.x, tr.y), Pt::new(cr.x, cr.y)));
        }
    }
    if warp_pairs.len() < 8 {
        return Err(Error::degenerate(
            "the two cameras share almost no field of view at these depths",
        ));
    }
    let warp = homography_ransac(
        &warp_pairs,
        &RansacConfig {
            threshold_px: 3.0,
            ..RansacConfig::default()
        },
    )?
    .model;
    Ok(Calibration {
        color_size: rig.color_size,
        thermal_size: rig.thermal_size,
        rectified_size: rig.color_size,
        fundamental: f / f.abs().max(),
        h_color,
        h_thermal,
        disparity: DisparityRange {
            min: dmin - margin_px,
            max: dmax + margin_px,
        },
        distortion: Pair::new(radial(&rig.color)?, radial(&rig.thermal)?),
        quality: CalibrationQuality {
            points: warp_pairs.len(),
            inliers: warp_pairs.len(),
            rms_epipolar_px: 0.0,
        },
        warp: Some(warp),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn true_calibration_rectifies_true_points_exactly() {
        let rig = StereoRig::paper_table2();
        let c = true_calibration(&rig, (2.0, 10.0), 2.0, 1).unwrap();
        let mut rng = Rng::new(3);
        for _ in 0..50 {
            let z = rng.range(2.0, 10.0);
            let p = Point3::new(rng.range(-0.3, 0.3) * z, rng.range(-0.2, 0.2) * z, z);
            let Some((a, b)) = rig.project_visible(&p) else {
                continue;
            };
            let ra = c.rectify_color(a.x, a.y).unwrap();
            let rb = c.rectify_thermal(b.x, b.y).unwrap();
            assert!((ra.y - rb.y).abs() < 1e-6);
            let d = rb.x - ra.x;
            assert!(d >= c.disparity.min && d <= c.disparity.max);
            let e = nalgebra::Vector3::new(b.x, b.y, 1.0)
                .dot(&(c.fundamental * nalgebra::Vector3::new(a.x, a.y, 1.0)));
            assert!(e.abs() < 1e-6, "epipolar residual {e}");
        }
    }
}
