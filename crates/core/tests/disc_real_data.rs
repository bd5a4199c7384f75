//! The calibration-target detectors (paper §4) on real frames from `/work/shared/data`:
//! frames without a plate must be rejected, and a plate composited into real backgrounds
//! (exact ellipse coverage, blurred, over the real pixels and their real noise) must be found
//! at its true centre. Skips with a message where the data folder is absent.

use image::{GrayImage, Rgb, RgbImage};
use std::path::{Path, PathBuf};
use thermovis::calib::disc::{detect_thermal_disc_u8, ThermalDiscConfig};
use thermovis::calib::ellipse::Ellipse;
use thermovis::calib::hue::{detect_color_disc, rgb_to_hsv, ColorDiscConfig};
use thermovis::rng::Rng;

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data");

fn files(dir: &Path, limit: usize) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|r| r.filter_map(|e| e.ok().map(|e| e.path())).collect())
        .unwrap_or_default();
    v.sort();
    v.truncate(limit);
    v
}

/// Blurred coverage of `e` over a window: `(x0, y0, w, h, coverage)`.
fn coverage(e: &Ellipse, iw: u32, ih: u32) -> (u32, u32, u32, u32, Vec<f64>) {
    let g = e.axes.0.ceil() as i64 + 4;
    let x0 = (e.center.0 as i64 - g).max(0) as u32;
    let y0 = (e.center.1 as i64 - g).max(0) as u32;
    let x1 = ((e.center.0 as i64 + g) as u32).min(iw - 1);
    let y1 = ((e.center.1 as i64 + g) as u32).min(ih - 1);
    let (w, h) = ((x1 - x0 + 1) as usize, (y1 - y0 + 1) as usize);
    let (s, c) = e.angle.sin_cos();
    let mut cov = vec![0.0; w * h];
    for y in 0..h {
        for x in 0..w {
            let mut n = 0;
            for sy in 0..5 {
                for sx in 0..5 {
                    let px = (x0 as usize + x) as f64 - 0.5 + (sx as f64 + 0.5) / 5.0 - e.center.0;
                    let py = (y0 as usize + y) as f64 - 0.5 + (sy as f64 + 0.5) / 5.0 - e.center.1;
                    let u = (c * px + s * py) / e.axes.0;
                    let v = (-s * px + c * py) / e.axes.1;
                    n += (u * u + v * v <= 1.0) as usize;
                }
            }
            cov[y * w + x] = n as f64 / 25.0;
        }
    }
    // [1 4 6 4 1]/16 each way: σ ≈ 1 px, like a real lens + sensor.
    let k = [1.0, 4.0, 6.0, 4.0, 1.0].map(|v| v / 16.0);
    let pass = |src: &[f64], horiz: bool| -> Vec<f64> {
        (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as i64, (i / w) as i64);
                (0..5)
                    .map(|j| {
                        let (xx, yy) = if horiz {
                            ((x + j - 2).clamp(0, w as i64 - 1), y)
                        } else {
                            (x, (y + j - 2).clamp(0, h as i64 - 1))
                        };
                        k[j as usize] * src[yy as usize * w + xx as usize]
                    })
                    .sum()
            })
            .collect()
    };
    let cov = pass(&pass(&cov, true), false);
    (x0, y0, w as u32, h as u32, cov)
}

fn random_ellipse(rng: &mut Rng, w: u32, h: u32, a: (f64, f64)) -> Ellipse {
    let a = rng.range(a.0, a.1);
    let m = a + 8.0;
    Ellipse {
        center: (rng.range(m, w as f64 - m), rng.range(m, h as f64 - m)),
        axes: (a, a * rng.range(0.8, 1.0)),
        angle: rng.range(-1.5, 1.5),
    }
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

#[test]
fn thermal_detector_on_real_thermal_frames() {
    let root = Path::new(DATA).join("tno");
    if !root.is_dir() {
        thermovis::test_support::skip(format_args!("skipping: {} not found", root.display()));
        return;
    }
    let mut frames: Vec<GrayImage> = Vec::new();
    let mut names = Vec::new();
    for seq in ["Nato_camp_sequence", "Tree_sequence", "seq7400"] {
        for p in files(&root.join(seq).join("thermal"), 12) {
            if let Ok(img) = image::open(&p) {
                frames.push(img.to_luma8());
                names.push(p.display().to_string());
            }
        }
    }
    if frames.is_empty() {
        thermovis::test_support::skip(format_args!("skipping: no TNO thermal frames readable"));
        return;
    }
    // Crowded scenes, plate not held: the setting for that (see `reject_attached`).
    let cfg = ThermalDiscConfig {
        reject_attached: true,
        ..Default::default()
    };
    let mut false_hits = 0;
    let (mut errs, mut conf_true, mut conf_false) = (Vec::new(), Vec::new(), Vec::new());
    let mut rng = Rng::new(11);
    for (img, name) in frames.iter().zip(&names) {
        if let Ok(d) = detect_thermal_disc_u8(img, &cfg).unwrap() {
            false_hits += 1;
            conf_false.push(d.confidence);
            eprintln!(
                "  plate-free frame {name}: detection at ({:.1}, {:.1}), axes ({:.1}, {:.1}), confidence {:.2}",
                d.center.0, d.center.1, d.axes.0, d.axes.1, d.confidence
            );
        }
        // A heated plate, 4–12 px radius, composited at a level above the frame's 99th
        // percentile.
        let mut vals: Vec<u8> = img.as_raw().clone();
        vals.sort_unstable();
        let hot = (vals[vals.len() * 99 / 100] as f64 + 40.0).min(250.0);
        let e = random_ellipse(&mut rng, img.width(), img.height(), (4.0, 12.0));
        let (x0, y0, w, h, cov) = coverage(&e, img.width(), img.height());
        let mut out = img.clone();
        for y in 0..h {
            for x in 0..w {
                let c = cov[(y * w + x) as usize];
                let p = out.get_pixel_mut(x0 + x, y0 + y);
                p[0] = (p[0] as f64 * (1.0 - c) + hot * c).round() as u8;
            }
        }
        match detect_thermal_disc_u8(&out, &cfg).unwrap() {
            Ok(d) => {
                errs.push((d.center.0 - e.center.0).hypot(d.center.1 - e.center.1));
                conf_true.push(d.confidence);
            }
            Err(r) => eprintln!("  composited plate r={:.1} rejected: {r}", e.axes.0),
        }
    }
    let n = frames.len();
    let found = errs.len();
    let m = median(&mut errs);
    eprintln!(
        "TNO thermal, {n} frames: {false_hits} detections without a plate (median confidence {:.2}); \
         composited plate found in {found} (median confidence {:.2}), median centre error {m:.3} px",
        median(&mut conf_false),
        median(&mut conf_true)
    );
    // These scenes are full of walking people a few pixels wide: a distant head is as
    // round, as small and nearly as warm as a plate, so plate-free frames do give
    // detections (with lower confidence). A calibration video is expected to show the plate
    // as the hottest compact object, which the composites check.
    assert!(
        false_hits * 3 <= n,
        "{false_hits} detections in {n} plate-free frames"
    );
    assert!(found * 10 >= n * 8, "found {found} of {n}");
    assert!(m < 0.3, "median error {m}");
}

#[test]
fn color_detector_on_real_colour_frames() {
    let dirs = [
        Path::new(DATA).join("llvip/Train_LLVIP_vi"),
        Path::new(DATA).join("zed-lepton/color"),
    ];
    let mut frames: Vec<RgbImage> = Vec::new();
    for d in &dirs {
        for p in files(d, 10) {
            if let Ok(img) = image::open(&p) {
                // Halve the size (2×2 mean): these are 1280-wide; the tests stay fast.
                let img = img.to_rgb8();
                let (w, h) = (img.width() / 2, img.height() / 2);
                frames.push(RgbImage::from_fn(w, h, |x, y| {
                    let mut s = [0u32; 3];
                    for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                        let p = img.get_pixel(2 * x + dx, 2 * y + dy);
                        for c in 0..3 {
                            s[c] += p[c] as u32;
                        }
                    }
                    Rgb(s.map(|v| (v / 4) as u8))
                }));
            }
        }
    }
    if frames.is_empty() {
        thermovis::test_support::skip(format_args!(
            "skipping: no LLVIP / zed-lepton colour frames under {DATA}"
        ));
        return;
    }
    let plate = [215.0, 35.0, 165.0]; // magenta
    let hue = rgb_to_hsv(215, 35, 165).0;
    let cfg = ColorDiscConfig {
        target_hue_deg: Some(hue),
        ..Default::default()
    };
    let mut rng = Rng::new(12);
    let (mut false_hits, mut errs) = (0, Vec::new());
    for img in &frames {
        if let Ok(d) = detect_color_disc(img, &cfg).unwrap() {
            false_hits += 1;
            eprintln!("  plate-free frame gave a detection at {:?}", d.center);
        }
        let e = random_ellipse(&mut rng, img.width(), img.height(), (5.0, 25.0));
        let (x0, y0, w, h, cov) = coverage(&e, img.width(), img.height());
        let shade = rng.range(0.6, 1.0);
        let mut out = img.clone();
        for y in 0..h {
            for x in 0..w {
                let c = cov[(y * w + x) as usize];
                let p = out.get_pixel_mut(x0 + x, y0 + y);
                for k in 0..3 {
                    p[k] = (p[k] as f64 * (1.0 - c) + shade * plate[k] * c + 1.5 * rng.normal())
                        .round()
                        .clamp(0.0, 255.0) as u8;
                }
            }
        }
        match detect_color_disc(&out, &cfg).unwrap() {
            Ok(d) => errs.push((d.center.0 - e.center.0).hypot(d.center.1 - e.center.1)),
            Err(r) => eprintln!("  composited plate r={:.1} rejected: {r}", e.axes.0),
        }
    }
    let n = frames.len();
    let found = errs.len();
    let m = median(&mut errs);
    eprintln!(
        "real colour frames (LLVIP, zed-lepton), {n} frames: {false_hits} false detections without a plate; composited plate found in {found}, median centre error {m:.3} px"
    );
    assert!(
        false_hits * 10 <= n,
        "{false_hits} false detections in {n} frames"
    );
    assert!(found * 10 >= n * 8, "found {found} of {n}");
    assert!(m < 0.3, "median error {m}");
}
