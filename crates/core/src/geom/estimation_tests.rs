//! Statistical tests of the §4 estimation chain (RANSAC F, refinement, rectification) on
//! random synthetic rigs from [`super::test_rig`], plus a real-data sanity check. Every test
//! prints its measured statistics so they can be quoted.

use super::fundamental::{fundamental_8point, fundamental_ransac, Fundamental};
use super::numeric::median;
use super::refine_f::refine_fundamental;
use super::test_rig::{add_noise, Rig};
use super::{Correspondence, RansacConfig};
use crate::rng::Rng;
use crate::Error;

const SIZES: [[u32; 2]; 2] = [[160, 120], [320, 240]];

fn med_epi(f: &Fundamental, c: &[Correspondence]) -> f64 {
    median(
        &c.iter()
            .map(|p| f.epipolar_distance_thermal(p))
            .collect::<Vec<_>>(),
    )
}

fn pct(v: &[f64], q: f64) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// Quality of an estimated F against the truth: (median epipolar distance of noisy held-out
/// points under the estimate / under the true F, median distance of noise-free held-out
/// points under the estimate, in thermal px).
fn quality(
    f: &Fundamental,
    rig: &Rig,
    held_noisy: &[Correspondence],
    held_clean: &[Correspondence],
) -> (f64, f64) {
    let ratio = med_epi(f, held_noisy) / med_epi(&rig.f_true(), held_noisy);
    (ratio, med_epi(f, held_clean))
}

struct Stats {
    name: String,
    ratios: Vec<f64>,
    clean: Vec<f64>,
    pass: usize,
    trials: usize,
}

impl Stats {
    fn report(&self, sigma: f64) {
        eprintln!(
            "{}: {}/{} trials pass; held-out noisy median epipolar dist est/true ratio: median {:.3}, \
             p95 {:.3}; noise-free median epipolar dist: median {:.3} px, p95 {:.3} px (sigma {sigma} px)",
            self.name,
            self.pass,
            self.trials,
            pct(&self.ratios, 0.5),
            pct(&self.ratios, 0.95),
            pct(&self.clean, 0.5),
            pct(&self.clean, 0.95),
        );
    }
}

/// (a): RANSAC + refinement on noisy correspondences without outliers.
#[test]
fn fundamental_accuracy_on_random_rigs() {
    let sigma = 0.5;
    let trials = 100;
    for size in SIZES {
        let mut st = Stats {
            name: format!("F accuracy, thermal {}x{}", size[0], size[1]),
            ratios: vec![],
            clean: vec![],
            pass: 0,
            trials,
        };
        for t in 0..trials {
            let mut rng = Rng::new(7000 + t as u64 + 1000 * size[0] as u64);
            let rig = Rig::random(&mut rng, size);
            let (fit_noisy, _) = rig.correspondences(&mut rng, 100, sigma);
            let (held_noisy, held_clean) = rig.correspondences(&mut rng, 50, sigma);
            let cfg = RansacConfig {
                threshold_px: 3.0 * sigma,
                seed: t as u64,
                ..Default::default()
            };
            let ok = match fundamental_ransac(&fit_noisy, &cfg) {
                Ok(fit) => {
                    let inl: Vec<_> = fit_noisy
                        .iter()
                        .zip(&fit.inliers)
                        .filter(|(_, &b)| b)
                        .map(|(c, _)| *c)
                        .collect();
                    let f = refine_fundamental(&fit.model, &inl).unwrap();
                    let (ratio, clean) = quality(&f, &rig, &held_noisy, &held_clean);
                    st.ratios.push(ratio);
                    st.clean.push(clean);
                    ratio <= 1.5 && clean <= 1.5 * sigma
                }
                Err(e) => {
                    eprintln!("trial {t}: {e}");
                    false
                }
            };
            st.pass += ok as usize;
        }
        st.report(sigma);
        assert!(st.pass * 100 >= 95 * trials, "{} / {}", st.pass, trials);
    }
}

/// (b): 30 % outliers (thermal point replaced by a random thermal pixel).
#[test]
fn fundamental_ransac_rejects_outliers() {
    let sigma = 0.5;
    let trials = 100;
    for size in SIZES {
        let mut st = Stats {
            name: format!("F with 30% outliers, thermal {}x{}", size[0], size[1]),
            ratios: vec![],
            clean: vec![],
            pass: 0,
            trials,
        };
        let mut accuracies = vec![];
        for t in 0..trials {
            let mut rng = Rng::new(9100 + t as u64 + 1000 * size[0] as u64);
            let rig = Rig::random(&mut rng, size);
            let (mut pts, _) = rig.correspondences(&mut rng, 150, sigma);
            let mut truth = vec![true; pts.len()];
            for (i, p) in pts.iter_mut().enumerate() {
                if i % 10 < 3 {
                    p.thermal.x = rng.range(0.0, size[0] as f64 - 1.0);
                    p.thermal.y = rng.range(0.0, size[1] as f64 - 1.0);
                    truth[i] = false;
                }
            }
            let (held_noisy, held_clean) = rig.correspondences(&mut rng, 50, sigma);
            let cfg = RansacConfig {
                threshold_px: 3.0 * sigma,
                seed: t as u64,
                ..Default::default()
            };
            let ok = match fundamental_ransac(&pts, &cfg) {
                Ok(fit) => {
                    let agree = fit
                        .inliers
                        .iter()
                        .zip(&truth)
                        .filter(|(a, b)| a == b)
                        .count();
                    let acc = agree as f64 / pts.len() as f64;
                    accuracies.push(acc);
                    let inl: Vec<_> = pts
                        .iter()
                        .zip(&fit.inliers)
                        .filter(|(_, &b)| b)
                        .map(|(c, _)| *c)
                        .collect();
                    let f = refine_fundamental(&fit.model, &inl).unwrap();
                    let (ratio, clean) = quality(&f, &rig, &held_noisy, &held_clean);
                    st.ratios.push(ratio);
                    st.clean.push(clean);
                    let ok = acc >= 0.95 && ratio <= 1.5 && clean <= 1.5 * sigma;
                    if !ok {
                        let fa = fit
                            .inliers
                            .iter()
                            .zip(&truth)
                            .filter(|(a, b)| **a && !**b)
                            .count();
                        let fr = fit
                            .inliers
                            .iter()
                            .zip(&truth)
                            .filter(|(a, b)| !**a && **b)
                            .count();
                        let ft = rig.f_true();
                        let acc_true = pts
                            .iter()
                            .zip(&truth)
                            .filter(|(p, b)| !**b && ft.sampson_error(p) < cfg.threshold_px)
                            .count();
                        let rej_true = pts
                            .iter()
                            .zip(&truth)
                            .filter(|(p, b)| **b && ft.sampson_error(p) >= cfg.threshold_px)
                            .count();
                        eprintln!("  trial {t} fails: accuracy {acc:.3}, ratio {ratio:.3}, clean {clean:.3}, inliers {}, false acc {fa} rej {fr}; true F would acc {acc_true} rej {rej_true}; rig {:?}", fit.inlier_count(), rig.t.transpose());
                    }
                    ok
                }
                Err(e) => {
                    eprintln!("trial {t}: {e}");
                    false
                }
            };
            st.pass += ok as usize;
        }
        st.report(sigma);
        eprintln!(
            "  inlier classification accuracy: median {:.3}, min {:.3}",
            pct(&accuracies, 0.5),
            pct(&accuracies, 0.0)
        );
        assert!(st.pass * 100 >= 95 * trials, "{} / {}", st.pass, trials);
    }
}

/// Same seed, same fit; another seed, an equally good fit.
#[test]
fn fundamental_ransac_is_reproducible() {
    let mut rng = Rng::new(123);
    let rig = Rig::random(&mut rng, [320, 240]);
    let (mut pts, _) = rig.correspondences(&mut rng, 120, 0.4);
    for p in pts.iter_mut().step_by(4) {
        p.thermal = super::Pt::new(rng.range(0.0, 319.0), rng.range(0.0, 239.0));
    }
    let (held_noisy, held_clean) = rig.correspondences(&mut rng, 40, 0.4);
    let cfg = RansacConfig {
        threshold_px: 1.2,
        seed: 5,
        ..Default::default()
    };
    let a = fundamental_ransac(&pts, &cfg).unwrap();
    let b = fundamental_ransac(&pts, &cfg).unwrap();
    assert_eq!(a, b);
    let c = fundamental_ransac(&pts, &RansacConfig { seed: 6, ..cfg }).unwrap();
    for fit in [&a, &c] {
        let (ratio, clean) = quality(&fit.model, &rig, &held_noisy, &held_clean);
        assert!(ratio < 1.5 && clean < 0.4, "{ratio} {clean}");
    }
}

/// (e): degenerate inputs give typed errors.
#[test]
fn degenerate_inputs_are_errors() {
    let mut rng = Rng::new(77);
    let rig = Rig::random(&mut rng, [160, 120]);
    let cfg = RansacConfig::default();
    let (pts, _) = rig.correspondences(&mut rng, 40, 0.3);
    assert!(matches!(
        fundamental_ransac(&pts[..7], &cfg),
        Err(Error::NotEnough {
            needed: 8,
            got: 7,
            ..
        })
    ));
    let mut bad = pts.clone();
    bad[5].color.x = f64::NAN;
    assert!(matches!(
        fundamental_ransac(&bad, &cfg),
        Err(Error::NonFinite(_))
    ));
    assert!(matches!(fundamental_8point(&bad), Err(Error::NonFinite(_))));

    // Collinear in the colour view: 3-D points on a plane through the colour camera centre.
    let line: Vec<_> = (0..40)
        .map(|_| {
            let mut c = rig.point(&mut rng);
            c.color.y = 200.0 + 0.3 * c.color.x; // force collinear colour points
            add_noise(&c, 0.2, &mut rng)
        })
        .collect();
    let e = fundamental_ransac(&line, &cfg).unwrap_err();
    eprintln!("collinear colour: {e}");
    assert!(matches!(&e, Error::Degenerate(m) if m.contains("collinear")));
    // Collinear thermal view only.
    let tline: Vec<_> = (0..40)
        .map(|_| {
            let mut c = rig.point(&mut rng);
            c.thermal.y = 60.0 - 0.2 * c.thermal.x;
            c
        })
        .collect();
    let e = fundamental_ransac(&tline, &cfg).unwrap_err();
    assert!(
        matches!(&e, Error::Degenerate(m) if m.contains("thermal")),
        "{e}"
    );

    // Planar scene: every point on one 3-D plane (a wall 4 m away, tilted), with noise and
    // 20 % outliers; F is undetermined.
    let kci = rig.kc.try_inverse().unwrap();
    let normal = nalgebra::Vector3::new(0.2, -0.1, 1.0).normalize();
    let plane: Vec<_> = (0..120)
        .filter_map(|i| {
            let u = rng.range(0.0, 639.0);
            let v = rng.range(0.0, 479.0);
            let ray = kci * nalgebra::Vector3::new(u, v, 1.0);
            let x = ray * (4.0 / normal.dot(&ray));
            let xt = rig.kt * (rig.r * x + rig.t);
            let (tx, ty) = (xt.x / xt.z, xt.y / xt.z);
            if !(0.0..159.0).contains(&tx) || !(0.0..119.0).contains(&ty) {
                return None;
            }
            let c = Correspondence::new(u, v, tx, ty);
            let mut c = add_noise(&c, 0.3, &mut rng);
            if i % 5 == 0 {
                c.thermal = super::Pt::new(rng.range(0.0, 159.0), rng.range(0.0, 119.0));
            }
            Some(c)
        })
        .collect();
    assert!(plane.len() > 40);
    let e = fundamental_ransac(&plane, &cfg).unwrap_err();
    eprintln!("planar: {e}");
    assert!(matches!(&e, Error::Degenerate(m) if m.contains("homography")));
}

/// Real data: LITIV RGB/NIR pair, 73 hand-marked correspondences (NIR stands in for thermal).
#[test]
fn litiv_nir_groundtruth_sanity() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../shared/data/litiv-nir/groundtruth.txt"
    );
    let Ok(text) = std::fs::read_to_string(path) else {
        crate::test_support::skip(format_args!("skipping: {path} not found"));
        return;
    };
    let pts: Vec<Correspondence> = text
        .lines()
        .filter_map(|l| {
            let v: Vec<f64> = l
                .split_whitespace()
                .filter_map(|s| s.parse().ok())
                .collect();
            (v.len() == 4).then(|| Correspondence::new(v[0], v[1], v[2], v[3]))
        })
        .collect();
    assert_eq!(pts.len(), 73);
    // Leave-some-out: every 4th point is held out.
    let (held, fit): (Vec<_>, Vec<_>) = pts.iter().enumerate().partition(|(i, _)| i % 4 == 0);
    let held: Vec<_> = held.into_iter().map(|(_, c)| *c).collect();
    let fit: Vec<_> = fit.into_iter().map(|(_, c)| *c).collect();
    // Integer-rounded hand marks: ~0.3-1 px noise, so a 2 px threshold.
    let cfg = RansacConfig {
        threshold_px: 2.0,
        ..Default::default()
    };
    let r = fundamental_ransac(&fit, &cfg).unwrap();
    let inl: Vec<_> = fit
        .iter()
        .zip(&r.inliers)
        .filter(|(_, &b)| b)
        .map(|(c, _)| *c)
        .collect();
    let f = refine_fundamental(&r.model, &inl).unwrap();
    let d_in = med_epi(&f, &inl);
    let d_held = med_epi(&f, &held);
    eprintln!(
        "LITIV NIR: {} fit points, {} inliers, {} iterations; median epipolar distance: \
         inliers {d_in:.3} px, {} held-out {d_held:.3} px",
        fit.len(),
        inl.len(),
        r.iterations,
        held.len()
    );
    assert!(inl.len() >= fit.len() * 8 / 10);
    assert!(d_held < 2.0, "{d_held}");
    // Rectify: held-out points must share y closely (rectified px are about RGB px here).
    let rect = super::rectify::rectify_uncalibrated(
        &f,
        &inl,
        [800, 600],
        [800, 600],
        &super::rectify::RectifyConfig::default(),
    )
    .unwrap();
    let ys: Vec<f64> = held
        .iter()
        .map(|c| rect.y_error(c).unwrap().abs())
        .collect();
    let my = median(&ys);
    eprintln!(
        "LITIV NIR rectified: frame {:?}, disparity [{:.1}, {:.1}], held-out median |dy| {my:.3} px",
        rect.rectified_size, rect.disparity.min, rect.disparity.max
    );
    assert!(my < 2.0, "{my}");
}

/// (c): rectification from estimated F: noise-free held-out correspondences share y.
#[test]
fn rectified_points_share_y() {
    use super::rectify::{rectify_uncalibrated, RectifyConfig};
    let trials = 60;
    for (size, sigma) in [
        ([160u32, 120u32], 0.25),
        ([160, 120], 0.5),
        ([320, 240], 0.5),
    ] {
        let mut medians = vec![];
        let mut p90s = vec![];
        let mut pass = 0;
        for t in 0..trials {
            let mut rng = Rng::new(4400 + t as u64 + 1000 * size[0] as u64);
            let rig = Rig::random(&mut rng, size);
            let (mut pts, _) = rig.correspondences(&mut rng, 150, sigma);
            for (i, p) in pts.iter_mut().enumerate() {
                if i % 10 < 3 {
                    p.thermal.x = rng.range(0.0, size[0] as f64 - 1.0);
                    p.thermal.y = rng.range(0.0, size[1] as f64 - 1.0);
                }
            }
            let (_, held_clean) = rig.correspondences(&mut rng, 50, 0.0);
            let cfg = RansacConfig {
                threshold_px: 3.0 * sigma,
                seed: t as u64,
                ..Default::default()
            };
            let res = fundamental_ransac(&pts, &cfg).and_then(|fit| {
                let inl: Vec<_> = pts
                    .iter()
                    .zip(&fit.inliers)
                    .filter(|(_, &b)| b)
                    .map(|(c, _)| *c)
                    .collect();
                let f = refine_fundamental(&fit.model, &inl)?;
                rectify_uncalibrated(&f, &inl, rig.color_size, size, &RectifyConfig::default())
            });
            match res {
                Ok(rect) => {
                    let ys: Vec<f64> = held_clean
                        .iter()
                        .map(|c| rect.y_error(c).map_or(f64::INFINITY, f64::abs))
                        .collect();
                    let m = median(&ys);
                    medians.push(m);
                    p90s.push(pct(&ys, 0.9));
                    pass += (m < 0.5) as usize;
                }
                Err(e) => eprintln!("trial {t}: {e}"),
            }
        }
        eprintln!(
            "rectification, thermal {}x{}, sigma {sigma} px, 30% outliers: {pass}/{trials} trials with \
             median |y'_t - y'_c| < 0.5 rectified px; per-trial median: median {:.3}, p95 {:.3}; \
             per-trial p90: median {:.3}",
            size[0],
            size[1],
            pct(&medians, 0.5),
            pct(&medians, 0.95),
            pct(&p90s, 0.5)
        );
        if sigma <= 0.25 || size[0] >= 320 {
            assert!(pass * 100 >= 95 * trials, "{pass}/{trials}");
        }
    }
}
