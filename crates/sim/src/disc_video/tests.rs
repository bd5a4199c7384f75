use super::*;
use thermovis::calib::disc::{
    correspondence, detect_thermal_disc_u16, detect_thermal_disc_u8, DetectionResult, Rejection,
    ThermalDiscConfig,
};
use thermovis::calib::hue::{detect_color_disc, hue_diff, learn_target_hue, ColorDiscConfig};

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        f64::NAN
    } else {
        v[v.len() / 2]
    }
}

fn pct(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        f64::NAN
    } else {
        v[((v.len() - 1) as f64 * p).round() as usize]
    }
}

fn err(d: &DetectionResult, truth: Option<(f64, f64)>) -> Option<f64> {
    let (d, t) = (d.as_ref().ok()?, truth?);
    Some((d.center.0 - t.0).hypot(d.center.1 - t.1))
}

#[test]
fn projection_and_ray_agree() {
    let mut rng = Rng::new(9);
    let rig = DiscRig::random(&mut rng);
    for view in [&rig.color, &rig.thermal] {
        let p = Vector3::new(0.3, -0.2, 4.0);
        let (u, v) = view.project(&p).unwrap();
        let (o, d) = view.ray(u, v);
        let s = (p - o).dot(&d) / d.norm_squared();
        assert!((o + s * d - p).norm() < 1e-9);
    }
}

fn color_cfg(hue: f64) -> ColorDiscConfig {
    ColorDiscConfig {
        target_hue_deg: Some(hue),
        ..Default::default()
    }
}

/// The main accuracy test: several random rigs and seeds; the detected centre against the
/// true projected disc centre in each view.
#[test]
fn detected_centres_match_true_projected_centres() {
    let cfg = DiscVideoConfig {
        frames: 24,
        ..Default::default()
    };
    let (mut ec, mut et, mut et8) = (Vec::new(), Vec::new(), Vec::new());
    let (mut off_c, mut off_t) = (Vec::new(), Vec::new());
    let (mut n, mut acc_c, mut acc_t) = (0usize, 0usize, 0usize);
    let mut reasons: Vec<String> = Vec::new();
    for seed in 0..6u64 {
        let video = disc_video(&cfg, 1000 + seed);
        let s = &video.scene;
        let firsts: Vec<&RgbImage> = video.frames.iter().take(6).map(|f| &f.color).collect();
        let (hue, _) = learn_target_hue(&firsts, 3, &ColorDiscConfig::default()).unwrap();
        assert!(
            hue_diff(hue, s.plate_hue_deg).abs() < 5.0,
            "seed {seed}: learned hue {hue:.1}, plate {:.1}",
            s.plate_hue_deg
        );
        let ccfg = color_cfg(hue);
        let tcfg = ThermalDiscConfig::default();
        for f in &video.frames {
            let t = &f.truth[0];
            n += 1;
            let dc = detect_color_disc(&f.color, &ccfg).unwrap();
            let dt = detect_thermal_disc_u16(&f.thermal, &tcfg).unwrap();
            let dt8 = detect_thermal_disc_u8(
                &thermal_to_u8(&f.thermal, s.ambient_c - 8.0, s.plate_c + 8.0),
                &tcfg,
            )
            .unwrap();
            off_c.push(t.color_offset_px);
            off_t.push(t.thermal_offset_px);
            match err(&dc, t.color) {
                Some(e) => {
                    acc_c += 1;
                    ec.push(e)
                }
                None => reasons.push(format!("colour: {}", dc.unwrap_err())),
            }
            match err(&dt, t.thermal) {
                Some(e) => {
                    acc_t += 1;
                    et.push(e)
                }
                None => reasons.push(format!("thermal: {}", dt.unwrap_err())),
            }
            if let Some(e) = err(&dt8, t.thermal) {
                et8.push(e);
            }
        }
    }
    let (mc, mt, mt8) = (median(&mut ec), median(&mut et), median(&mut et8));
    eprintln!(
        "disc centre error over {n} frames, 6 rigs: colour median {mc:.3} px p90 {:.3} px ({acc_c} accepted); \
         thermal 16-bit median {mt:.3} px p90 {:.3} px ({acc_t} accepted); thermal 8-bit median {mt8:.3} px ({} accepted)",
        pct(&mut ec, 0.9),
        pct(&mut et, 0.9),
        et8.len()
    );
    eprintln!(
        "true ellipse-centre offset (perspective + distortion): colour median {:.3} p90 {:.3} max {:.3} px; thermal median {:.3} p90 {:.3} max {:.3} px",
        median(&mut off_c),
        pct(&mut off_c, 0.9),
        pct(&mut off_c, 1.0),
        median(&mut off_t),
        pct(&mut off_t, 0.9),
        pct(&mut off_t, 1.0)
    );
    for r in &reasons {
        eprintln!("  rejected {r}");
    }
    assert!(mc < 0.3, "colour median {mc}");
    assert!(mt < 0.3, "thermal median {mt}");
    assert!(mt8 < 0.3, "thermal 8-bit median {mt8}");
    // Most frames (plate fully visible in both views) must give a detection.
    assert!(
        acc_c as f64 >= 0.75 * n as f64,
        "colour accepted {acc_c}/{n}"
    );
    assert!(
        acc_t as f64 >= 0.75 * n as f64,
        "thermal accepted {acc_t}/{n}"
    );
}

#[test]
fn frames_without_target_in_a_view_or_with_two_targets_are_rejected() {
    let cfg = DiscVideoConfig::default();
    let mut checked = [0usize; 3];
    for seed in 0..4u64 {
        let mut rng = Rng::new(2000 + seed);
        let rig = DiscRig::random(&mut rng);
        let scene = DiscScene::new(rig, cfg.clone(), &mut rng);
        let ccfg = color_cfg(scene.plate_hue_deg);
        let tcfg = ThermalDiscConfig::default();
        let detect = |f: &DiscFrame| {
            (
                detect_color_disc(&f.color, &ccfg).unwrap(),
                detect_thermal_disc_u16(&f.thermal, &tcfg).unwrap(),
            )
        };

        // No plate at all: both views reject; the distractors are not taken for it.
        let f = scene.render(&[], 1.0, &mut rng);
        let (c, t) = detect(&f);
        assert!(
            c.is_err() && t.is_err(),
            "seed {seed}: empty frame gave {c:?} / {t:?}"
        );
        let r = correspondence(&c, &t).unwrap_err();
        assert!(r.color.is_some() && r.thermal.is_some());
        checked[0] += 1;

        // Plate in the colour view only (outside the narrower thermal field of view).
        if let Some(pose) = scene.random_pose(&mut rng, true, false) {
            let f = scene.render(&[pose], 1.0, &mut rng);
            let (c, t) = detect(&f);
            assert!(
                t.is_err(),
                "seed {seed}: thermal found a plate that is not there: {t:?}"
            );
            let r = correspondence(&c, &t).unwrap_err();
            assert!(r.thermal.is_some());
            eprintln!("seed {seed} colour-only frame: {r}");
            checked[1] += 1;
        }

        // Two plates at similar depth, well apart in both images.
        let mut two = None;
        for _ in 0..200 {
            let (Some(a), Some(b)) = (
                scene.random_pose(&mut rng, true, true),
                scene.random_pose(&mut rng, true, true),
            ) else {
                continue;
            };
            if (a.center.z - b.center.z).abs() > 0.2 * a.center.z || a.center.z > 6.0 {
                continue;
            }
            let far = |v: &PinholeView| {
                let (p, q) = (v.project(&a.center).unwrap(), v.project(&b.center).unwrap());
                let r = v.focal_px * a.radius / a.center.z;
                (p.0 - q.0).hypot(p.1 - q.1) > 4.0 * r + 10.0
            };
            if far(&scene.rig.color) && far(&scene.rig.thermal) {
                two = Some([a, b]);
                break;
            }
        }
        if let Some(poses) = two {
            let f = scene.render(&poses, 1.0, &mut rng);
            let (c, t) = detect(&f);
            assert!(
                matches!(c, Err(Rejection::SeveralCandidates { .. })),
                "seed {seed}: colour with two plates gave {c:?}"
            );
            assert!(
                matches!(t, Err(Rejection::SeveralCandidates { .. })),
                "seed {seed}: thermal with two plates gave {t:?}"
            );
            checked[2] += 1;
        }
    }
    eprintln!(
        "rejection checks run: empty {}, colour-only {}, two plates {}",
        checked[0], checked[1], checked[2]
    );
    assert!(
        checked.iter().all(|&k| k >= 2),
        "too few scenarios generated: {checked:?}"
    );
}

/// Oblique, close plates (tilt up to 35°, 1.5–4 m): the detector still finds the image
/// ellipse's centre, and the error to the true centre is the perspective offset the module
/// doc of `thermovis::calib::disc` describes (measured and printed here).
#[test]
fn oblique_close_plates_show_the_perspective_offset() {
    let cfg = DiscVideoConfig {
        frames: 20,
        depth_m: (1.5, 4.0),
        max_tilt_deg: 35.0,
        ..Default::default()
    };
    let (mut to_ellipse, mut to_true, mut offsets) = (Vec::new(), Vec::new(), Vec::new());
    for seed in 0..3u64 {
        let video = disc_video(&cfg, 3000 + seed);
        let ccfg = color_cfg(video.scene.plate_hue_deg);
        for f in &video.frames {
            let t = &f.truth[0];
            let d = detect_color_disc(&f.color, &ccfg).unwrap();
            if let (Some(a), Some(b)) = (err(&d, t.color_ellipse_center), err(&d, t.color)) {
                to_ellipse.push(a);
                to_true.push(b);
                offsets.push(t.color_offset_px);
            }
        }
    }
    let n = to_ellipse.len();
    let (me, mt, mo) = (
        median(&mut to_ellipse),
        median(&mut to_true),
        median(&mut offsets),
    );
    eprintln!(
        "oblique (≤35°, 1.5–4 m), colour, {n} detections: error to ellipse centre median {me:.3} px; \
         to true centre median {mt:.3} px p90 {:.3} px; true offset median {mo:.3} px max {:.3} px",
        pct(&mut to_true, 0.9),
        pct(&mut offsets, 1.0)
    );
    assert!(n >= 30, "only {n} detections");
    assert!(me < 0.15, "error to the ellipse centre {me}");
    // The offset is real and dominates at these poses.
    assert!(mo > me, "offset {mo} vs detector error {me}");
}

/// The plate held by an arm (31 °C) touching it from below, plate heated 15–20 K above
/// ambient. With `reject_attached` off (the default) the plate is found at its true centre;
/// with it on, the leak test rejects most such frames (its documented trade-off).
#[test]
fn held_plate_and_the_attached_region_trade_off() {
    let cfg = DiscVideoConfig {
        heat_k: (15.0, 20.0),
        depth_m: (1.5, 6.0),
        ..Default::default()
    };
    let loose = ThermalDiscConfig::default();
    let strict = ThermalDiscConfig {
        reject_attached: true,
        ..Default::default()
    };
    let (mut errs_t, mut errs_c) = (Vec::new(), Vec::new());
    let (mut n, mut strict_found) = (0usize, 0usize);
    for seed in 0..3u64 {
        let mut rng = Rng::new(4000 + seed);
        let rig = DiscRig::random(&mut rng);
        let scene = DiscScene::new(rig, cfg.clone(), &mut rng);
        let ccfg = color_cfg(scene.plate_hue_deg);
        for _ in 0..12 {
            let Some(pose) = scene.random_pose(&mut rng, true, true) else {
                continue;
            };
            let f = scene.render_held(&[pose], 1.0, 31.0, &mut rng);
            let t = &f.truth[0];
            n += 1;
            if let Some(e) = err(
                &detect_thermal_disc_u16(&f.thermal, &loose).unwrap(),
                t.thermal,
            ) {
                errs_t.push(e);
            }
            strict_found += detect_thermal_disc_u16(&f.thermal, &strict)
                .unwrap()
                .is_ok() as usize;
            if let Some(e) = err(&detect_color_disc(&f.color, &ccfg).unwrap(), t.color) {
                errs_c.push(e);
            }
        }
    }
    let (ft, fc) = (errs_t.len(), errs_c.len());
    let (mt, mc) = (median(&mut errs_t), median(&mut errs_c));
    eprintln!(
        "held plate, {n} frames: thermal (default, reject_attached off) found {ft}, median error {mt:.3} px; \
         thermal (reject_attached on) found {strict_found}; colour found {fc}, median error {mc:.3} px"
    );
    assert!(ft * 10 >= n * 7, "thermal found {ft} of {n}");
    assert!(mt < 0.3 && mc < 0.3, "medians {mt} {mc}");
    assert!(
        strict_found < ft,
        "the leak test should cost detections here"
    );
}
