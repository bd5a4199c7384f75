//! Scene-level tests: determinism, ground truth against truth, thermal contrast, shadows,
//! warm chairs, lens-consistent ray generation, the written directory. Timings are printed.

use super::*;
use nalgebra::Point3;
use std::path::PathBuf;
use std::time::Instant;
use thermovis::geom::Pt;

fn tmp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("thermovis-scene-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn files(dir: &std::path::Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(dir).unwrap().to_string_lossy().into_owned();
                out.push((rel, std::fs::read(&p).unwrap()));
            }
        }
    }
    out.sort();
    out
}

fn count(img: &image::GrayImage, v: u8) -> usize {
    img.pixels().filter(|p| p.0[0] == v).count()
}

#[test]
fn presets_exist_and_reject_bad_input() {
    for name in PRESETS {
        let s = preset(name, 1, None).unwrap();
        assert!(s.frames >= 60 && s.frames <= 120, "{name}: {}", s.frames);
        assert_eq!(s.rig.color_size, [320, 240]);
        assert!(!s.people.is_empty());
    }
    assert_eq!(
        preset("stress", 1, None).unwrap().rig.thermal_size,
        [160, 120]
    );
    assert_eq!(preset("hallway", 1, Some(7)).unwrap().frames, 7);
    let e = preset("nope", 1, None).unwrap_err().to_string();
    assert!(e.contains("nope") && e.contains("hallway"), "{e}");
    assert!(preset("hallway", 1, Some(0)).is_err());
}

#[test]
fn same_seed_same_bytes_different_seed_differs() {
    let write = |seed: u64, tag: &str| {
        let mut s = preset("whiteboard", seed, Some(3)).unwrap();
        s.background_frames = 2;
        let d = tmp_dir(tag);
        let t0 = Instant::now();
        let sum = write_sequence(&s, &d).unwrap();
        eprintln!(
            "whiteboard 3 + 2 frames: render {:.3} s, total {:.3} s (wall {:.3} s)",
            sum.render_seconds,
            sum.total_seconds,
            t0.elapsed().as_secs_f64()
        );
        let f = files(&d);
        let _ = std::fs::remove_dir_all(&d);
        f
    };
    let a = write(5, "a");
    let b = write(5, "b");
    let c = write(6, "c");
    let names: Vec<&str> = a.iter().map(|(n, _)| n.as_str()).collect();
    for want in [
        "color/000000.png",
        "thermal/000002.png",
        "background/color/000001.png",
        "background/thermal/000000.png",
        "gt/000002.png",
        "gt_thermal/000000.png",
        "truth.json",
        "sim/shadow/000001.png",
        "sim/warm_chair/000002.png",
        "sim/warm_chair_thermal/000000.png",
    ] {
        assert!(
            names.iter().any(|n| n.replace('\\', "/") == want),
            "{want} missing: {names:?}"
        );
    }
    assert_eq!(names.len(), 3 * 7 + 2 * 2 + 1);
    assert_eq!(a, b, "same seed must give identical bytes");
    let differing = a.iter().zip(&c).filter(|(x, y)| x.1 != y.1).count();
    assert!(
        differing >= 10,
        "only {differing} files differ between seeds"
    );
    // truth.json has the contract's shape.
    let truth: serde_json::Value =
        serde_json::from_slice(&a.iter().find(|(n, _)| n == "truth.json").unwrap().1).unwrap();
    assert!(truth["rig"]["color"]["intrinsics"]["fx"].is_number());
    let f0 = &truth["frames"][0];
    assert_eq!(f0["stem"], "000000");
    let p = &f0["people"][0];
    assert!(p["id"].is_number() && p["center_m"].as_array().unwrap().len() == 3);
    assert_eq!(p["bbox_color"].as_array().unwrap().len(), 4);
    // And it reads back, rig included.
    let text = std::str::from_utf8(&a.iter().find(|(n, _)| n == "truth.json").unwrap().1).unwrap();
    let back = TruthFile::parse(text).unwrap();
    assert_eq!(back.frames.len(), 3);
    let rig = back.stereo_rig().unwrap();
    assert!(
        (rig.baseline_m() - preset("whiteboard", 5, None).unwrap().rig.baseline_m()).abs() < 1e-9
    );
}

#[test]
fn gt_masks_agree_with_truth() {
    let s = preset("whiteboard", 3, None).unwrap();
    let r = s.renderer();
    for i in [0, 25, 60, 85] {
        let f = r.render_frame(i);
        let fg = count(&f.gt_color, 255);
        assert_eq!(count(&f.gt_color, 0) + fg, 320 * 240, "strictly 0/255");
        let visible: usize = f.people.iter().map(|p| p.visible_px_color).sum();
        assert_eq!(visible, fg, "frame {i}");
        for (k, p) in f.people.iter().enumerate() {
            let Some([x, y, w, h]) = p.bbox_color else {
                continue;
            };
            let label = k as u8 + 1;
            let mut touches = [false; 4];
            for (px, py, v) in f.labels_color.enumerate_pixels() {
                if v.0[0] != label {
                    continue;
                }
                assert!(px >= x && px < x + w && py >= y && py < y + h);
                assert_eq!(f.gt_color.get_pixel(px, py).0[0], 255);
                touches[0] |= px == x;
                touches[1] |= px == x + w - 1;
                touches[2] |= py == y;
                touches[3] |= py == y + h - 1;
            }
            assert!(
                touches.iter().all(|&t| t),
                "frame {i} person {}: bbox not tight",
                p.id
            );
            // The torso centre projects (through the true, distorted lens) into the person's
            // box in both views, unless hidden behind someone or something.
            let c = Point3::from(p.center_m);
            let pc = s.rig.color.project(&c).unwrap();
            if p.visible_px_color > 800 {
                assert!(
                    pc.x >= x as f64 - 2.0 && pc.x <= (x + w) as f64 + 2.0,
                    "frame {i} person {}: {pc:?} vs {:?}",
                    p.id,
                    p.bbox_color
                );
            }
            if let (Some([tx, ty, tw, th]), Some(pt)) = (p.bbox_thermal, s.rig.thermal.project(&c))
            {
                if p.visible_px_thermal > 800 {
                    assert!(pt.x >= tx as f64 - 2.0 && pt.x <= (tx + tw) as f64 + 2.0);
                    assert!(pt.y >= ty as f64 - 2.0 && pt.y <= (ty + th) as f64 + 2.0);
                }
            }
        }
    }
    let bg = r.render_background(0);
    assert_eq!(count(&bg.gt_color, 0), 320 * 240);
    assert_eq!(count(&bg.gt_thermal, 0), 320 * 240);
    assert!(bg.people.is_empty());
}

#[test]
fn hallway_walker_approaches_from_ten_to_two_metres() {
    let s = preset("hallway", 2, None).unwrap();
    let r = s.renderer();
    let t0 = Instant::now();
    let first = r.render_frame(0);
    let last = r.render_frame(s.frames - 1);
    eprintln!(
        "hallway: {:.1} ms a frame (colour 320x240 + thermal 320x240, 2x2 samples)",
        t0.elapsed().as_secs_f64() * 500.0
    );
    let (a, b) = (&first.people[0], &last.people[0]);
    assert!((a.center_m[2] - 10.0).abs() < 0.2, "{:?}", a.center_m);
    assert!((b.center_m[2] - 2.0).abs() < 0.2, "{:?}", b.center_m);
    let ha = a.bbox_color.unwrap()[3];
    let hb = b.bbox_color.unwrap()[3];
    assert!(ha > 45 && ha < 75, "height at 10 m: {ha} px");
    // At 2 m the legs leave the bottom of the image, so the box grows less than 5x.
    assert!(
        hb as f64 > 2.5 * ha as f64,
        "height at 2 m: {hb} px vs {ha} px at 10 m"
    );
    // Torso centre about 1.23 m above the floor (camera at 1.5 m): y ≈ +0.27 m.
    assert!((a.center_m[1] - 0.27).abs() < 0.06);
}

#[test]
fn people_are_warmer_than_the_background_in_thermal() {
    // The stress preset is a warmer room with cooler clothes: less contrast by design.
    for (name, bar) in [("hallway", 4.0), ("stress", 2.5)] {
        let s = preset(name, 4, None).unwrap();
        let r = s.renderer();
        let f = r.render_frame(30);
        let (mut fg, mut nf, mut bg, mut nb) = (0.0, 0, 0.0, 0);
        for (i, v) in f.gt_thermal.pixels().enumerate() {
            if v.0[0] == 255 {
                fg += f.thermal_c[i] as f64;
                nf += 1;
            } else {
                bg += f.thermal_c[i] as f64;
                nb += 1;
            }
        }
        let contrast = fg / nf as f64 - bg / nb as f64;
        // The quantised image shows it too (8-bit: 9 counts/°C; 16-bit: 100).
        let counts: Vec<f64> = match &f.thermal {
            ThermalImage::Eight(i) => i.pixels().map(|p| p.0[0] as f64).collect(),
            ThermalImage::Sixteen(i) => i.pixels().map(|p| p.0[0] as f64).collect(),
        };
        let (mut cf, mut cb) = (0.0, 0.0);
        for (i, v) in f.gt_thermal.pixels().enumerate() {
            if v.0[0] == 255 {
                cf += counts[i];
            } else {
                cb += counts[i];
            }
        }
        let count_contrast = (cf / nf as f64 - cb / nb as f64) / s.thermal.bits.gain();
        assert!(
            (count_contrast - contrast).abs() < 0.3,
            "{count_contrast} vs {contrast}"
        );
        eprintln!("{name}: thermal contrast {contrast:.2} °C over {nf} person pixels");
        assert!(nf > 100 && contrast > bar, "{name}: {contrast} over {nf}");
    }
}

fn mean_rgb(img: &image::RgbImage, mask: &image::GrayImage) -> [f64; 3] {
    let mut acc = [0.0; 3];
    let mut n = 0;
    for (p, m) in img.pixels().zip(mask.pixels()) {
        if m.0[0] == 255 {
            for (a, v) in acc.iter_mut().zip(p.0) {
                *a += v as f64;
            }
            n += 1;
        }
    }
    acc.map(|v| v / n.max(1) as f64)
}

#[test]
fn stress_has_cast_shadows_that_keep_chromaticity() {
    let s = preset("stress", 9, None).unwrap();
    let r = s.renderer();
    let bg = r.render_background(0);
    // Frame 5: illumination has barely drifted, so the darkening is the shadow's.
    let f = r.render_frame(5);
    let n = count(&f.shadow_color, 255);
    assert!(n > 300, "shadow pixels: {n}");
    // Shadow pixels are never person pixels.
    for (a, b) in f.shadow_color.pixels().zip(f.gt_color.pixels()) {
        assert!(!(a.0[0] == 255 && b.0[0] == 255));
    }
    let lit = mean_rgb(&bg.color, &f.shadow_color);
    let dark = mean_rgb(&f.color, &f.shadow_color);
    let ratio = [0, 1, 2].map(|c| dark[c] / lit[c]);
    eprintln!("stress shadow: {n} px, brightness ratios {ratio:?}");
    assert!(ratio.iter().all(|&k| k < 0.6), "{ratio:?}");
    let spread = ratio.iter().cloned().fold(f64::MIN, f64::max)
        / ratio.iter().cloned().fold(f64::MAX, f64::min);
    assert!(spread < 1.15, "chromaticity changed: {ratio:?}");
    // The global illumination drifts: the last frame's empty wall is darker.
    let last = r.render_frame(s.frames - 1);
    let empty = image::GrayImage::from_fn(320, 240, |x, y| {
        let free =
            last.gt_color.get_pixel(x, y).0[0] == 0 && last.shadow_color.get_pixel(x, y).0[0] == 0;
        image::Luma([if free && y < 100 { 255 } else { 0 }])
    });
    let (a, b) = (mean_rgb(&bg.color, &empty), mean_rgb(&last.color, &empty));
    assert!(b[2] < 0.7 * a[2] && b[0] < 0.8 * a[0], "{a:?} -> {b:?}");
}

#[test]
fn a_light_patch_brightens_its_floor_only_while_lit() {
    let plain = preset("stress", 9, None).unwrap();
    let mut lit = plain.clone();
    lit.light_patch = Some(crate::scene::LightPatch {
        x: [0.6, 2.4],
        z: [5.0, 6.5],
        frames: [10, 20],
        strength: 1.0,
    });
    let (rp, rl) = (plain.renderer(), lit.renderer());
    // Outside its frames (and in the empty-scene frames) nothing changes, bit for bit.
    for i in [9, 20] {
        let (a, b) = (rp.render_frame(i), rl.render_frame(i));
        assert_eq!(a.color, b.color, "frame {i}");
        assert_eq!(count(&b.highlight_color, 255), 0);
    }
    assert_eq!(rp.render_background(0).color, rl.render_background(0).color);
    let (a, b) = (rp.render_frame(12), rl.render_frame(12));
    let n = count(&b.highlight_color, 255);
    assert!(n > 1000, "highlight pixels: {n}");
    // Only the patch changes (its pixels, and the half-covered ones at its edge), it is
    // never a person pixel, and it is the floor's own colour, brighter.
    let mut edge = 0;
    for (((pa, pb), h), g) in a
        .color
        .pixels()
        .zip(b.color.pixels())
        .zip(b.highlight_color.pixels())
        .zip(b.gt_color.pixels())
    {
        if h.0[0] == 255 {
            assert_eq!(g.0[0], 0);
        } else if pa != pb {
            edge += 1;
        }
    }
    assert!(
        edge < n / 5,
        "{edge} changed pixels outside the {n} of the patch"
    );
    let (before, after) = (
        mean_rgb(&a.color, &b.highlight_color),
        mean_rgb(&b.color, &b.highlight_color),
    );
    let ratio = [0, 1, 2].map(|c| after[c] / before[c]);
    eprintln!("light patch: {n} px, brightness ratios {ratio:?}");
    assert!(ratio.iter().all(|&k| k > 1.5), "{ratio:?}");
    let spread = ratio.iter().cloned().fold(f64::MIN, f64::max)
        / ratio.iter().cloned().fold(f64::MAX, f64::min);
    assert!(spread < 1.15, "chromaticity changed: {ratio:?}");
    // The thermal camera does not see it.
    assert_eq!(a.thermal_c, b.thermal_c);
}

#[test]
fn vacated_chairs_stay_warm_in_thermal() {
    for (name, frame, chair) in [("whiteboard", 30, 1), ("stress", 40, 0)] {
        let s = preset(name, 11, None).unwrap();
        let t = s.time_of(frame);
        assert!(s.chair_warmth(chair, t) > 3.0, "{name}");
        assert_eq!(s.chair_warmth(chair, -1.0), 0.0);
        let r = s.renderer();
        let f = r.render_frame(frame);
        let bg = r.render_background(0);
        let (mut warm, mut n) = (0.0, 0);
        for (i, v) in f.warm_chair_thermal.pixels().enumerate() {
            if v.0[0] == 255 {
                warm += (f.thermal_c[i] - bg.thermal_c[i]) as f64;
                n += 1;
            }
        }
        let rise = warm / n.max(1) as f64;
        eprintln!("{name}: warm chair {n} thermal px, {rise:.2} °C above the empty scene");
        assert!(n >= 8 && rise > 1.5, "{name}: {n} px, {rise} °C");
        assert!(count(&f.warm_chair_color, 255) > 20);
        // Background frames have cold chairs.
        assert_eq!(count(&bg.warm_chair_thermal, 255), 0);
    }
}

#[test]
fn whiteboard_story_and_privacy_ids() {
    let s = preset("whiteboard", 1, None).unwrap();
    let ids = |t: f64| -> Vec<u32> { s.states_at(t).iter().map(|p| p.id).collect() };
    assert_eq!(ids(0.0), vec![1, 2, 3]);
    // The middle person has left by the end; the right one is walking out.
    let end = s.time_of(s.frames - 1);
    assert!(!ids(end).contains(&2), "{:?}", ids(end));
    let walking_right = s.states_at(8.0).into_iter().find(|p| p.id == 3).unwrap();
    assert!(walking_right.sit == 0.0 && walking_right.swing > 0.0);
    // The middle person passes behind the seated left person (greater depth, same side).
    let behind = s.states_at(8.5).into_iter().find(|p| p.id == 2);
    if let Some(p) = behind {
        assert!(p.pos[1] > 6.0);
    }
    let p = preset("privacy", 1, None).unwrap();
    assert_eq!(
        p.people.iter().map(|x| x.id).collect::<Vec<_>>(),
        vec![1, 2]
    );
}

#[test]
fn rays_follow_the_lens_model() {
    // The stress thermal lens is strongly distorted: a ray-cast sample's 3-D hit point must
    // project (ideal projection, then distortion) back onto the raw pixel it was cast from.
    let s = preset("stress", 1, None).unwrap();
    let r = s.renderer();
    let cam = &s.rig.thermal;
    let (w, h) = (s.rig.thermal_size[0], s.rig.thermal_size[1]);
    for (x, y) in [
        (0, 0),
        (w - 1, 0),
        (0, h - 1),
        (w - 1, h - 1),
        (w / 2, h / 2),
        (17, 93),
    ] {
        for k in 0..4 {
            let (o, d, t, raw) = r.thermal_sample(x, y, k).unwrap();
            let back = cam.project(&(o + d * t)).unwrap();
            assert!(
                back.dist(&raw) < 1e-6,
                "({x}, {y}) sample {k}: {raw:?} -> {back:?}"
            );
            assert!((raw.x - x as f64).abs() < 0.5 && (raw.y - y as f64).abs() < 0.5);
        }
    }
    // And the lens really distorts: the corner's ideal position is several pixels out.
    let corner = cam.undistort(Pt::new(0.0, 0.0));
    assert!(corner.x < -3.0 && corner.y < -2.0, "{corner:?}");
}

#[test]
fn stress_thermal_is_sixteen_bit_on_disk() {
    let mut s = preset("stress", 2, Some(1)).unwrap();
    s.background_frames = 1;
    let d = tmp_dir("16");
    write_sequence(&s, &d).unwrap();
    let img = image::open(d.join("thermal/000000.png")).unwrap();
    assert_eq!(img.color(), image::ColorType::L16);
    let g = img.to_luma16();
    assert_eq!(g.dimensions(), (160, 120));
    // Centikelvin around room temperature.
    let v = g.get_pixel(10, 10).0[0];
    assert!((29000..31500).contains(&v), "{v}");
    assert_eq!(
        image::open(d.join("gt_thermal/000000.png"))
            .unwrap()
            .to_luma8()
            .dimensions(),
        (160, 120)
    );
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn render_timings() {
    for name in PRESETS {
        let s = preset(name, 1, None).unwrap();
        let t0 = Instant::now();
        let r = s.renderer();
        let setup = t0.elapsed().as_secs_f64();
        let t1 = Instant::now();
        for i in [0, s.frames / 2] {
            let _ = r.render_frame(i);
        }
        let per = t1.elapsed().as_secs_f64() / 2.0;
        eprintln!(
            "{name}: setup {:.0} ms, {:.0} ms a frame -> {:.1} s for {} frames (test profile)",
            setup * 1e3,
            per * 1e3,
            setup + per * s.frames as f64,
            s.frames
        );
    }
}

#[test]
fn true_disparity_under_the_true_rectification() {
    // Under the rig's own calibrated rectification rows agree and d = −f B / z_rect; the
    // helper agrees with the rig's visibility-checked `disparity_under`.
    for name in ["hallway", "stress"] {
        let s = preset(name, 1, None).unwrap();
        let (hc, ht) = s.rig.true_rectification().unwrap();
        let f = s.rig.color.intrinsics.fx;
        let b = s.rig.baseline_m();
        for z in [2.0, 4.0, 7.0, 10.0] {
            let x = Point3::new(0.3, 0.2, z);
            let d = true_disparity(&s.rig, &hc, &ht, &x).unwrap();
            let row = truth::rectified_row_error(&s.rig, &hc, &ht, &x).unwrap();
            assert!(row.abs() < 1e-6, "{name} z {z}: row error {row}");
            // The rectified frame's z differs from the colour z by the small mount rotation.
            assert!(
                (d + f * b / z).abs() < 0.03 * f * b / z,
                "{name} z {z}: {d}"
            );
            let e = s.rig.disparity_under(&x, &hc, &ht).unwrap();
            assert!((d - e).abs() < 1e-6, "{d} vs {e}");
        }
    }
}

#[test]
fn dont_care_band_marks_partial_coverage_only() {
    let mut s = preset("hallway", 1, Some(40)).unwrap();
    let strict = s.renderer().render_frame(39);
    s.mask_dont_care = true;
    let f = s.renderer().render_frame(39);
    let band = count(&f.gt_color, render::DONT_CARE);
    assert!(band > 50, "band pixels: {band}");
    // The band only relabels pixels next to the silhouette: 255 stays 255 or becomes 128, and
    // the owner labels (hence the truth boxes) do not change.
    for (a, b) in strict.gt_color.pixels().zip(f.gt_color.pixels()) {
        match b.0[0] {
            255 => assert_eq!(a.0[0], 255),
            0 => assert_eq!(a.0[0], 0),
            _ => {}
        }
    }
    assert_eq!(strict.labels_color, f.labels_color);
    assert_eq!(strict.people, f.people);
    for (x, y, v) in f.gt_color.enumerate_pixels() {
        if v.0[0] == render::DONT_CARE {
            let near = (-1i32..=1).any(|dy| {
                (-1i32..=1).any(|dx| {
                    let (xx, yy) = (x as i32 + dx, y as i32 + dy);
                    xx >= 0
                        && yy >= 0
                        && xx < 320
                        && yy < 240
                        && f.gt_color.get_pixel(xx as u32, yy as u32).0[0] == 255
                })
            });
            let edge = x == 0 || y == 0 || x == 319 || y == 239;
            assert!(near || edge, "isolated don't-care pixel at ({x}, {y})");
        }
    }
}
