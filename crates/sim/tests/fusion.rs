//! End-to-end fusion on the simulator's benchmark scenes (issue: fusion core). Each test renders
//! a preset in memory, trains the background models on its empty-scene frames, runs the
//! pipeline with every method and checks the paper's claims with a statistical bar. The
//! comparison tables are printed (run with `--nocapture` to see them).

use image::GrayImage;
use nalgebra::Point3;
use thermovis::bgs::ColorFrame;
use thermovis::calib::Calibration;
use thermovis::eval::{BoundaryCounts, Counts};
use thermovis::fuse::{FusionConfig, Method, Pipeline, RigGeometry};
use thermovis::track::DisparityTrackerConfig;
use thermovis_sim::scene::{preset, train_default_models, RenderedFrame, Scene};
use thermovis_sim::true_calib::true_calibration;

/// Frames at the start of a sequence not scored (trackers confirming, disparities settling).
const WARM_UP: usize = 5;

struct Rendered {
    scene: Scene,
    background: Vec<RenderedFrame>,
    frames: Vec<RenderedFrame>,
}

fn render(name: &str, seed: u64) -> Rendered {
    render_scene(preset(name, seed, None).unwrap())
}

fn render_scene(scene: Scene) -> Rendered {
    let r = scene.renderer();
    let background = (0..scene.background_frames)
        .map(|i| r.render_background(i))
        .collect();
    let frames = (0..scene.frames).map(|i| r.render_frame(i)).collect();
    Rendered {
        scene,
        background,
        frames,
    }
}

#[derive(Default)]
struct Outcome {
    counts: Counts,
    boundary: BoundaryCounts,
    shadow_px: u64,
    shadow_fg: u64,
    /// Shadow and chair pixels kept beyond 1 px, by chessboard distance to the nearest
    /// person pixel: 2, 3, 4–5, 6–10, more.
    far_hist: [[u64; 5]; 2],
    chair_px: u64,
    chair_fg: u64,
    /// The same two, over the pixels more than one pixel from every true person pixel.
    shadow_far_px: u64,
    shadow_far_fg: u64,
    chair_far_px: u64,
    chair_far_fg: u64,
    /// Pixels lit by the scene's light patch (a highlight), and those the mask keeps; then
    /// the same beyond one pixel of every true person pixel.
    highlight_px: u64,
    highlight_fg: u64,
    highlight_far_px: u64,
    highlight_far_fg: u64,
    /// Per person (index into scene.people): true foreground pixels and those kept.
    person_px: Vec<(u64, u64)>,
    /// True person pixels the thermal camera also sees (mapped at their person's true
    /// disparity), and those of them the mask misses.
    in_view_px: u64,
    in_view_missed: u64,
    /// Of those misses, the ones on the silhouette's outer ring (a true background pixel
    /// among their 8 neighbours): edge placement, not a lost region.
    in_view_missed_ring: u64,
    /// True person pixels the thermal camera does not see, and those the mask misses.
    out_of_view_px: u64,
    out_of_view_missed: u64,
    out_of_view_missed_ring: u64,
    /// True pixels of people whose centre the thermal camera does not see (no true
    /// disparity), and those the mask misses.
    unmapped_px: u64,
    unmapped_missed: u64,
    /// |d̄ − d_true| of each confirmed object matched to a person.
    disparity_errors: Vec<f64>,
    /// d̄ − d_true of the same objects (a bias shows here).
    disparity_signed: Vec<f64>,
    /// Frames where two people overlap in the colour view, and those where each of them got
    /// their own object within 1 px of their own disparity.
    overlap_frames: usize,
    overlap_split: usize,
    /// FNV-1a over every frame's fused, colour and thermal masks and object reports: the
    /// performance work must leave it unchanged.
    digest: u64,
}

fn fnv(h: &mut u64, bytes: &[u8]) {
    for b in bytes {
        *h ^= *b as u64;
        *h = h.wrapping_mul(0x100_0000_01b3);
    }
}

fn true_disparity(r: &Rendered, calib: &Calibration, c: [f64; 3]) -> Option<f64> {
    let p = Point3::new(c[0], c[1], c[2]);
    let (a, b) = r.scene.rig.project_visible(&p)?;
    Some(calib.rectify_thermal(b.x, b.y)?.x - calib.rectify_color(a.x, a.y)?.x)
}

fn iou(a: &[f64; 4], b: &[u32; 4]) -> f64 {
    let inter = overlap(a, b);
    let union = a[2] * a[3] + (b[2] * b[3]) as f64 - inter;
    if union > 0.0 {
        inter / union
    } else {
        0.0
    }
}

fn overlap(a: &[f64; 4], b: &[u32; 4]) -> f64 {
    let b = [b[0] as f64, b[1] as f64, b[2] as f64, b[3] as f64];
    let w = (a[0] + a[2]).min(b[0] + b[2]) - a[0].max(b[0]);
    let h = (a[1] + a[3]).min(b[1] + b[3]) - a[1].max(b[1]);
    w.max(0.0) * h.max(0.0)
}

fn count_and(a: &GrayImage, b: &GrayImage) -> (u64, u64) {
    count_and_where(a, b, |_| true)
}

/// Pixels set in `b`, and of them those set in `a`, over the pixels `keep(i)` accepts.
fn count_and_where(a: &GrayImage, b: &GrayImage, keep: impl Fn(usize) -> bool) -> (u64, u64) {
    let mut n = 0;
    let mut both = 0;
    for (i, (x, y)) in a.as_raw().iter().zip(b.as_raw()).enumerate() {
        if *y != 0 && keep(i) {
            n += 1;
            if *x != 0 {
                both += 1;
            }
        }
    }
    (n, both)
}

fn run(r: &Rendered, calib: &Calibration, method: Method, cfg: FusionConfig) -> Outcome {
    let (cb, th) = train_default_models(&r.background).unwrap();
    let view = RigGeometry::calibrated(calib).unwrap();
    let mut p = Pipeline::new(cfg, method, view.clone(), cb, th, calib.warp).unwrap();
    let mut o = Outcome {
        person_px: vec![(0, 0); r.scene.people.len()],
        digest: 0xcbf2_9ce4_8422_2325,
        ..Outcome::default()
    };
    for (i, f) in r.frames.iter().enumerate() {
        let out = p
            .process(ColorFrame::Rgb(&f.color), f.thermal.as_frame())
            .unwrap();
        for m in [&out.mask, &out.color, &out.thermal] {
            fnv(&mut o.digest, m.as_gray().as_raw());
        }
        for ob in &out.objects {
            fnv(&mut o.digest, &ob.id.to_le_bytes());
            for v in ob.bbox.iter().chain(&ob.disparity_px) {
                fnv(&mut o.digest, &v.to_le_bytes());
            }
        }
        if i < WARM_UP {
            continue;
        }
        let m = out.mask.as_gray();
        if let Ok(dir) = std::env::var("FUSION_DUMP") {
            if i % 20 == 10 {
                let d = std::path::Path::new(&dir);
                let _ = std::fs::create_dir_all(d);
                let tag = format!("{}_{}_{i:03}", r.scene.name, method.name());
                let _ = thermovis::eval::truth_overlay(&f.color, m, &f.gt_color)
                    .unwrap()
                    .save(d.join(format!("{tag}_overlay.png")));
                let _ = f.shadow_color.save(d.join(format!("{tag}_shadow.png")));
                let _ = m.save(d.join(format!("{tag}_mask.png")));
                let _ = f.gt_color.save(d.join(format!("{tag}_gt.png")));
                let _ = f.warm_chair_color.save(d.join(format!("{tag}_chair.png")));
                let _ = out.color.as_gray().save(d.join(format!("{tag}_color.png")));
                let _ = out
                    .thermal
                    .as_gray()
                    .save(d.join(format!("{tag}_thermal.png")));
                let _ = f.color.save(d.join(format!("{tag}_frame.png")));
            }
        }
        o.counts += Counts::of(m, &f.gt_color).unwrap();
        o.boundary += BoundaryCounts::of(m, &f.gt_color, 1).unwrap();
        let (n, k) = count_and(m, &f.shadow_color);
        o.shadow_px += n;
        o.shadow_fg += k;
        let (n, k) = count_and(m, &f.warm_chair_color);
        o.chair_px += n;
        o.chair_fg += k;
        // Chessboard distance at most 1: true person pixels and their 8 neighbours, where a
        // shadow or chair pixel shares the person's blurred, partly covered edge.
        let dist = chessboard_distance(&f.gt_color, 11);
        let near: Vec<bool> = dist.iter().map(|&d| d <= 1).collect();
        for (k, region) in [&f.shadow_color, &f.warm_chair_color]
            .into_iter()
            .enumerate()
        {
            for (j, (&px, &inside)) in m.as_raw().iter().zip(region.as_raw()).enumerate() {
                if px != 0 && inside != 0 && dist[j] >= 2 {
                    let b = match dist[j] {
                        2 => 0,
                        3 => 1,
                        4..=5 => 2,
                        6..=10 => 3,
                        _ => 4,
                    };
                    o.far_hist[k][b] += 1;
                }
            }
        }
        let (n, k) = count_and_where(m, &f.shadow_color, |i| !near[i]);
        o.shadow_far_px += n;
        o.shadow_far_fg += k;
        let (n, k) = count_and_where(m, &f.warm_chair_color, |i| !near[i]);
        o.chair_far_px += n;
        o.chair_far_fg += k;
        let (n, k) = count_and(m, &f.highlight_color);
        o.highlight_px += n;
        o.highlight_fg += k;
        let (n, k) = count_and_where(m, &f.highlight_color, |i| !near[i]);
        o.highlight_far_px += n;
        o.highlight_far_fg += k;
        // FNR within the common field of view: where the thermal camera sees the person too.
        let (tw, th) = f.thermal.as_frame().dimensions();
        let maps: Vec<Option<_>> = (1..=r.scene.people.len() as u32)
            .map(|id| {
                let p = f.people.iter().find(|p| p.id == id)?;
                Some(view.object_map(true_disparity(r, calib, p.center_m)?))
            })
            .collect();
        for (j, (px, &lab)) in m.as_raw().iter().zip(f.labels_color.as_raw()).enumerate() {
            let Some(map) = maps.get((lab as usize).wrapping_sub(1)) else {
                continue;
            };
            let Some(map) = map else {
                o.unmapped_px += 1;
                o.unmapped_missed += (*px == 0) as u64;
                continue;
            };
            let (x, y) = (
                (j % m.width() as usize) as f64,
                (j / m.width() as usize) as f64,
            );
            let seen = map.apply(x, y).is_some_and(|(tx, ty)| {
                tx > -0.5 && ty > -0.5 && tx < tw as f64 - 0.5 && ty < th as f64 - 0.5
            });
            if seen {
                o.in_view_px += 1;
                o.in_view_missed += (*px == 0) as u64;
                o.in_view_missed_ring += (*px == 0 && on_outer_ring(&f.gt_color, x, y)) as u64;
            } else {
                o.out_of_view_px += 1;
                o.out_of_view_missed += (*px == 0) as u64;
                o.out_of_view_missed_ring += (*px == 0 && on_outer_ring(&f.gt_color, x, y)) as u64;
            }
        }
        for (px, &lab) in m.as_raw().iter().zip(f.labels_color.as_raw()) {
            if lab > 0 && (lab as usize) <= o.person_px.len() {
                let e = &mut o.person_px[lab as usize - 1];
                e.0 += 1;
                e.1 += (*px != 0) as u64;
            }
        }
        // Disparity of each tracked object against its person: objects and people are paired
        // one to one by box IoU (greedy, best first, as in CLEAR-MOT's matching), so that one
        // merged box can neither serve two people nor crowd out the right object of either.
        // A person whose centre the thermal camera does not see has no true disparity and is
        // not scored.
        let people: Vec<_> = f
            .people
            .iter()
            .filter(|p| p.bbox_color.is_some() && p.visible_px_color > 200)
            .filter_map(|p| Some((p.bbox_color?, true_disparity(r, calib, p.center_m)?)))
            .collect();
        let objects: Vec<_> = out
            .objects
            .iter()
            .filter(|ob| ob.state != thermovis::track::TrackState::Candidate)
            .filter_map(|ob| Some((ob.bbox, ob.disparity_px?)))
            .collect();
        let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
        for (i, (pb, _)) in people.iter().enumerate() {
            for (j, (ob, _)) in objects.iter().enumerate() {
                let v = iou(ob, pb);
                if v > 0.0 {
                    pairs.push((v, i, j));
                }
            }
        }
        pairs.sort_by(|a, b| b.0.total_cmp(&a.0));
        let (mut person_done, mut object_done) =
            (vec![false; people.len()], vec![false; objects.len()]);
        let mut good = vec![false; people.len()];
        for (_, i, j) in pairs {
            if person_done[i] || object_done[j] {
                continue;
            }
            (person_done[i], object_done[j]) = (true, true);
            let err = objects[j].1 - people[i].1;
            o.disparity_errors.push(err.abs());
            o.disparity_signed.push(err);
            good[i] = err.abs() <= 1.0;
        }
        // Occlusions: two scored people whose boxes overlap; split correctly when each of
        // them has their own object within 1 px of their own disparity.
        let mut involved = vec![false; people.len()];
        for a in 0..people.len() {
            for b in a + 1..people.len() {
                let (pa, pb) = (people[a].0, people[b].0);
                if overlap(
                    &[pa[0] as f64, pa[1] as f64, pa[2] as f64, pa[3] as f64],
                    &pb,
                ) > 0.0
                {
                    (involved[a], involved[b]) = (true, true);
                }
            }
        }
        if involved.iter().any(|v| *v) {
            o.overlap_frames += 1;
            if involved.iter().zip(&good).all(|(inv, ok)| !inv || *ok) {
                o.overlap_split += 1;
            }
        }
    }
    o
}

fn median(v: &[f64]) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        f64::NAN
    } else {
        v[v.len() / 2]
    }
}

fn table(name: &str, rows: &[(Method, &Outcome)]) {
    println!("\n{name}: method   precision recall  F1      FNR%   FPR%   IoU     boundaryF1 shadow%  chair%  disp.med  disp.signed  FNR%(both views)");
    for (m, o) in rows {
        let s = o.counts.scores();
        println!(
            "{name}: {:<8} {:.4}    {:.4}  {:.4}  {:5.2}  {:5.2}  {:.4}  {:.4}     {:5.2}    {:5.2}   {:.3}     {:+.3}       {:5.2}",
            m.name(),
            s.precision,
            s.recall,
            s.f1,
            100.0 * s.fnr,
            100.0 * s.fpr,
            s.iou,
            o.boundary.f1(),
            100.0 * o.shadow_fg as f64 / o.shadow_px.max(1) as f64,
            100.0 * o.chair_fg as f64 / o.chair_px.max(1) as f64,
            median(&o.disparity_errors),
            median(&o.disparity_signed),
            100.0 * o.in_view_missed as f64 / o.in_view_px.max(1) as f64
        );
    }
    for (m, o) in rows.iter().filter(|(m, _)| *m == Method::Fused) {
        println!(
            "{name}: {:<8} misses: within both views {} ({:.1} % on the silhouette's outer pixel ring); outside the thermal view {} of {} ({:.1} % on the ring); of people whose centre it does not see {} of {}; the last two are {:.2} % of all true pixels",
            m.name(),
            o.in_view_missed,
            100.0 * o.in_view_missed_ring as f64 / o.in_view_missed.max(1) as f64,
            o.out_of_view_missed,
            o.out_of_view_px,
            100.0 * o.out_of_view_missed_ring as f64 / o.out_of_view_missed.max(1) as f64,
            o.unmapped_missed,
            o.unmapped_px,
            100.0 * (o.out_of_view_missed + o.unmapped_missed) as f64
                / o.true_px().max(1) as f64
        );
    }
    for (m, o) in rows.iter().filter(|(m, _)| *m == Method::Fused) {
        for (k, what) in ["shadow", "warm chair"].into_iter().enumerate() {
            let h = o.far_hist[k];
            println!(
                "{name}: {:<8} {what} kept beyond 1 px, by distance to the nearest person: 2 px {}, 3 px {}, 4-5 px {}, 6-10 px {}, more {}",
                m.name(),
                h[0],
                h[1],
                h[2],
                h[3],
                h[4]
            );
        }
    }
    for (m, o) in rows {
        println!(
            "{name}: {:<8} kept beyond 1 px of every person: shadow {} of {} ({:.2} %), warm chair {} of {} ({:.2} %)",
            m.name(),
            o.shadow_far_fg,
            o.shadow_far_px,
            100.0 * o.shadow_far_fg as f64 / o.shadow_far_px.max(1) as f64,
            o.chair_far_fg,
            o.chair_far_px,
            100.0 * o.chair_far_fg as f64 / o.chair_far_px.max(1) as f64,
        );
    }
    for (m, o) in rows {
        println!("{name}: {:<8} digest {:#018x}", m.name(), o.digest);
    }
}

/// Chessboard distance of each pixel to the nearest set pixel of `gt`, capped at `cap`
/// (two passes).
fn chessboard_distance(gt: &GrayImage, cap: u8) -> Vec<u8> {
    let (w, h) = (gt.width() as usize, gt.height() as usize);
    let mut d: Vec<u8> = gt
        .as_raw()
        .iter()
        .map(|&g| if g != 0 { 0 } else { cap })
        .collect();
    for y in 0..h {
        for x in 0..w {
            let mut v = d[y * w + x];
            if x > 0 {
                v = v.min(d[y * w + x - 1].saturating_add(1));
            }
            if y > 0 {
                for u in x.saturating_sub(1)..(x + 2).min(w) {
                    v = v.min(d[(y - 1) * w + u].saturating_add(1));
                }
            }
            d[y * w + x] = v;
        }
    }
    for y in (0..h).rev() {
        for x in (0..w).rev() {
            let mut v = d[y * w + x];
            if x + 1 < w {
                v = v.min(d[y * w + x + 1].saturating_add(1));
            }
            if y + 1 < h {
                for u in x.saturating_sub(1)..(x + 2).min(w) {
                    v = v.min(d[(y + 1) * w + u].saturating_add(1));
                }
            }
            d[y * w + x] = v;
        }
    }
    d
}

/// Whether a true pixel has a true background pixel among its 8 neighbours (the image's edge
/// does not count).
fn on_outer_ring(gt: &GrayImage, x: f64, y: f64) -> bool {
    let (x, y) = (x as i64, y as i64);
    (-1..=1).any(|dy| {
        (-1..=1).any(|dx| {
            let (u, v) = (x + dx, y + dy);
            u >= 0
                && v >= 0
                && u < gt.width() as i64
                && v < gt.height() as i64
                && gt.get_pixel(u as u32, v as u32)[0] == 0
        })
    })
}

/// Every frame's masks and reports, hashed, as the pipeline gave them before the performance
/// work (issue: performance — "no accuracy change"). Optimisations must keep them bit for bit;
/// a deliberate change of the algorithm updates them (the test prints the new digests).
const GOLDEN: &[(&str, &str, u64)] = &[
    ("stress", "fused", 0xd234c5ba3f146d6b),
    ("stress", "color", 0x74ed31e23d77d6fa),
    ("stress", "thermal", 0xf6c2792aac502b31),
    ("stress", "warp", 0x4b083daad6b88e50),
    ("whiteboard", "fused", 0xb4cfb4ba2436da24),
    ("whiteboard", "color", 0xe6be5f940d4ffd13),
    ("whiteboard", "thermal", 0x9d1f634c5bc1b7bc),
    ("whiteboard", "warp", 0xa8e1be1a0aef72de),
];

fn check_golden(name: &str, outs: &[(Method, Outcome)]) {
    // For trying a change out on the scores before recording it.
    if std::env::var("FUSION_NO_GOLDEN").is_ok() {
        return;
    }
    for (m, o) in outs {
        let want = GOLDEN
            .iter()
            .find(|g| g.0 == name && g.1 == m.name())
            .map(|g| g.2);
        assert_eq!(
            Some(o.digest),
            want,
            "{name} {}: masks differ from the recorded run (digest {:#018x})",
            m.name(),
            o.digest
        );
    }
}

/// The methods the comparison tables show, the fused one first.
const METHODS: [Method; 4] = [Method::Fused, Method::Color, Method::Thermal, Method::Warp];

/// The rig's true calibration over the scenes' depth range, which every test here scores with.
fn calibration(r: &Rendered, seed: u64) -> Calibration {
    true_calibration(&r.scene.rig, (1.0, 14.0), 3.0, seed).unwrap()
}

/// Each of `methods` over a rendered scene, with the default parameters.
fn each_method(r: &Rendered, calib: &Calibration, methods: &[Method]) -> Vec<(Method, Outcome)> {
    methods
        .iter()
        .map(|&m| (m, run(r, calib, m, FusionConfig::default())))
        .collect()
}

fn all_methods(name: &str, seed: u64) -> (Rendered, Calibration, Vec<(Method, Outcome)>) {
    // FUSION_SEED=N looks at another seed (the digests are recorded for the default only).
    let recorded = seed;
    let seed = std::env::var("FUSION_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(seed);
    let r = render(name, seed);
    let calib = calibration(&r, seed);
    let outs = each_method(&r, &calib, &METHODS);
    let rows: Vec<(Method, &Outcome)> = outs.iter().map(|(m, o)| (*m, o)).collect();
    table(name, &rows);
    if seed == recorded {
        check_golden(name, &outs);
    }
    (r, calib, outs)
}

/// Regression bars at the level reached today, with the targets beside them in the
/// messages; the gaps are listed in the fusion issue's notes. Tighten as the fusion improves.
struct Bars {
    /// Baselines the fused F1 must beat.
    beats: &'static [Method],
    max_fnr: f64,
    /// FNR over the true pixels both cameras see.
    max_fnr_in_view: f64,
    /// Fused FPR may be at most this multiple of colour-only's (target: 1.0).
    max_fpr_vs_color: f64,
    max_shadow: f64,
    max_chair: f64,
}

fn check(name: &str, outs: &[(Method, Outcome)], bars: &Bars) {
    let fused = &outs[0].1;
    let sf = fused.counts.scores();
    for (m, o) in &outs[1..] {
        if bars.beats.contains(m) {
            assert!(
                sf.f1 > o.counts.scores().f1,
                "{name}: fused F1 {:.4} must beat {} {:.4}",
                sf.f1,
                m.name(),
                o.counts.scores().f1
            );
        }
    }
    let color = outs[1].1.counts.scores();
    assert!(
        sf.fnr <= bars.max_fnr,
        "{name}: fused FNR {:.4} > {} (issue target 0.02)",
        sf.fnr,
        bars.max_fnr
    );
    let fnr_in_view = fused.in_view_missed as f64 / fused.in_view_px.max(1) as f64;
    assert!(
        fused.in_view_px > 0 && fnr_in_view <= bars.max_fnr_in_view,
        "{name}: fused FNR within both views {fnr_in_view:.4} > {} (issue target 0.02)",
        bars.max_fnr_in_view
    );
    assert!(
        sf.fpr <= bars.max_fpr_vs_color * color.fpr,
        "{name}: fused FPR {:.5} above {} x colour-only {:.5}",
        sf.fpr,
        bars.max_fpr_vs_color,
        color.fpr
    );
    let dm = median(&fused.disparity_errors);
    assert!(
        dm <= 1.0,
        "{name}: median disparity error {dm:.3} px (issue target 1 px)"
    );
    let shadow = fused.shadow_fg as f64 / fused.shadow_px.max(1) as f64;
    let chair = fused.chair_fg as f64 / fused.chair_px.max(1) as f64;
    assert!(
        fused.shadow_px > 0 && fused.chair_px > 0,
        "{name}: the scene must have shadows and a warm chair"
    );
    assert!(
        shadow <= bars.max_shadow,
        "{name}: {:.1} % of shadow pixels survive fusion (target: none)",
        100.0 * shadow
    );
    assert!(
        chair <= bars.max_chair,
        "{name}: {:.1} % of warm-chair pixels survive fusion (target: none)",
        100.0 * chair
    );
    // The thermal model alone does report the chair.
    let thermal = &outs[2].1;
    assert!(thermal.chair_fg as f64 > 0.1 * thermal.chair_px as f64);
}

#[test]
fn stress_scene_fused_against_every_baseline() {
    let (r, calib, outs) = all_methods("stress", 1);
    outside_shadow_rules(&r, &calib, &outs[0].1);
    static_warmth_rule(&r, &calib, &outs[0].1);
    memory_off_gives_the_previous_masks(&r, &calib, &outs[0].1, 0x643f47a00a431cbd);
    camouflage_check(&outs);
    let fused = &outs[0].1;
    println!(
        "stress: occlusion frames {}, split correctly {}",
        fused.overlap_frames, fused.overlap_split
    );
    // The walker enters at the border already merged with the seated person: split in 0 of 14
    // frames until they were searched beside the others' boxes (12 of 14), 14 of 14 since an
    // occluded track stays in its blob while the blob covers a quarter of its box, 13 of 14 since
    // border-cut boxes stopped moving vertically, 14 of 14 with the parts' foot margin (issue:
    // most).
    assert!(
        fused.overlap_frames > 0 && 10 * fused.overlap_split >= 9 * fused.overlap_frames,
        "stress: occlusions split correctly in {} of {} frames (issue: most)",
        fused.overlap_split,
        fused.overlap_frames
    );
    check(
        "stress",
        &outs,
        &Bars {
            beats: &[Method::Color, Method::Thermal, Method::Warp],
            // Since the disparity is refined on the image edges (seed 1): FNR 3.49 -> 3.19 %,
            // within both views 2.85 -> 2.52 %, shadows 22.7 -> 17.7 %, F1 0.864 -> 0.880;
            // since a blob of one track gets no part for a second mode: FNR 2.44 %, within both
            // views 1.77 % (the target), shadows 16.4 %, F1 0.887; since a person who
            // enters merged is searched beside the others' boxes: FNR 1.93 % (the target), within
            // both views 1.23 %, F1 0.889; since an occluded track stays in its blob: 1.89 %,
            // 1.19 %, F1 0.890; since the boundary rule also decides where the thermal camera
            // does not look: 1.78 %, 1.18 %, F1 0.890; since it compares edge pixels with the
            // person's colour shaded (fusion.edge_min_shade): 1.48 %, 0.90 %, F1 0.889; since
            // it runs once more beyond the thermal view (fusion.edge_outside_passes): 1.41 %,
            // 0.89 %, F1 0.890; since a shadow beyond the view cut off from its person leaves
            // (fusion.outside_link_shadow_ratio): 1.48 %, 0.92 %, F1 0.896, shadows 16.5 ->
            // 13.3 %; since a boundary pixel beyond the view joins from a third's share of
            // person (fusion.edge_outside_join_ratio): 1.42 %, 0.92 %, F1 0.896; since shadow-like
            // pixels need three tenths of the body's warmth (fusion.shadow_min_warmth): 1.46 %,
            // 0.96 %, F1 0.896; since colour beyond the view counts only near its cleaned mask
            // (fusion.outside_support_px): 1.47 %, 0.97 %, F1 0.907; since the hull fill takes
            // that mask for holes beyond the view (fusion.hull_outside_holes): 1.35 %, 0.97 %,
            // F1 0.907; since it does so over colour-only blobs too: 1.35 %, 0.97 %, F1 0.907
            // (seeds 2 / 3: FNR 2.13 -> 2.06 %, 1.68 -> 1.65).
            max_fnr: 0.02,
            max_fnr_in_view: 0.02,
            max_fpr_vs_color: 0.3,
            max_shadow: 0.15,
            max_chair: 0.08,
        },
    );
}

/// A highlight (paper §6.2: the relaxed brightness range I′ lets shadows and highlights
/// into the colour test, and the thermal AND removes them): sunlight falls on a patch of
/// the stress scene's floor from frame 20 on, where the camouflaged walker crosses it in
/// the last third. Colour-only keeps most of it; the fused mask must not.
#[test]
fn stress_scene_with_a_sunlit_floor_patch() {
    let seed = std::env::var("FUSION_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let mut scene = preset("stress", seed, None).unwrap();
    scene.light_patch = Some(thermovis_sim::scene::LightPatch {
        x: [0.6, 2.4],
        z: [5.0, 6.5],
        frames: [20, scene.frames],
        strength: 1.0,
    });
    let r = render_scene(scene);
    let calib = calibration(&r, seed);
    let outs = each_method(&r, &calib, &METHODS[..3]);
    let rows: Vec<(Method, &Outcome)> = outs.iter().map(|(m, o)| (*m, o)).collect();
    table("stress+sunlight", &rows);
    let share = |k: u64, n: u64| k as f64 / n.max(1) as f64;
    for (m, o) in &outs {
        println!(
            "stress+sunlight: {:<8} highlight kept {} of {} ({:.2} %); beyond 1 px of every person {} of {} ({:.2} %)",
            m.name(),
            o.highlight_fg,
            o.highlight_px,
            100.0 * share(o.highlight_fg, o.highlight_px),
            o.highlight_far_fg,
            o.highlight_far_px,
            100.0 * share(o.highlight_far_fg, o.highlight_far_px)
        );
    }
    let (fused, color) = (&outs[0].1, &outs[1].1);
    assert!(fused.highlight_px > 10_000, "the patch is in view");
    assert!(
        share(color.highlight_fg, color.highlight_px) > 0.5,
        "colour alone keeps the highlight"
    );
    assert!(
        share(fused.highlight_far_fg, fused.highlight_far_px) < 0.01,
        "fusion rejects the highlight"
    );
    assert!(fused.counts.scores().f1 > color.counts.scores().f1 + 0.3);
}

/// `fusion.hull_static_frames` (20, on by default) on the stress scene of the run's seed: the
/// hull fill leaves out pixels warm far longer than the region's confirmed ones, the warm
/// chair a walker passes (frames 30-36 of seed 1, between the suited walker's legs). Measured
/// on seeds 1 / 2 / 3, off -> on: chair kept beyond 1 px 5.12 -> 1.64 %, 4.15 -> 1.98, 6.33 ->
/// 2.58; FNR 1.35 -> 1.35 %, 2.06 -> 2.07, 1.65 -> 1.65; F1 0.9073 -> 0.9118, 0.9065 ->
/// 0.9093, 0.9068 -> 0.9111 (whiteboard seeds 1 / 2 / 3: FNR 1.14 -> 1.15 %, 1.85 -> 1.85,
/// 1.91 -> 1.91; its seated person's holes are as old as the rest of them).
fn static_warmth_rule(r: &Rendered, calib: &Calibration, default: &Outcome) {
    let off = run(
        r,
        calib,
        Method::Fused,
        FusionConfig {
            hull_static_frames: 0,
            ..FusionConfig::default()
        },
    );
    let chair = |o: &Outcome| o.chair_far_fg as f64 / o.chair_far_px.max(1) as f64;
    let (s0, s1) = (default.counts.scores(), off.counts.scores());
    println!(
        "stress: default -> hull_static_frames 0 (off): warm chair beyond 1 px {:.2} -> {:.2} %, FNR {:.2} -> {:.2} %, F1 {:.4} -> {:.4}",
        100.0 * chair(default),
        100.0 * chair(&off),
        100.0 * s0.fnr,
        100.0 * s1.fnr,
        s0.f1,
        s1.f1
    );
    assert!(
        chair(default) < 0.6 * chair(&off) && s0.f1 > s1.f1,
        "the hull fill leaves the static warm chair out"
    );
    assert!(s0.fnr < s1.fnr + 0.001, "at no more than 0.1 points of FNR");
    // Off, the masks were the ones recorded before the rule (seed 1, 0xe487a8cd90680b00), which
    // showed the rule off to be the code before it. Re-recorded when the local trackers stopped
    // moving border-cut boxes vertically (335aee2), and again with the merged objects' gate
    // (`fusion.disparity.merged_gate_ratio`) and the parts' foot margin, and with the
    // silhouette memory beyond the view (`fusion.outside_memory_frames`): since then it only
    // pins the rule-off masks.
    let seed = std::env::var("FUSION_SEED").unwrap_or_else(|_| "1".into());
    if seed == "1" && std::env::var("FUSION_NO_GOLDEN").is_err() {
        assert_eq!(
            off.digest, 0x44ba6951c2e2ad6c,
            "the rule off gives the recorded masks"
        );
    }
}

/// The two shadow rules where the thermal camera does not look, on the stress scene of the
/// run's seed (`FUSION_SEED`, 1 in CI).
/// `fusion.outside_link_shadow_ratio` (on by default): a deep cast shadow there that the AND
/// inside the view has cut off from its person leaves the region. Measured on seeds 1 / 2 / 3,
/// without it -> with it: shadow kept beyond 1 px 9.03 -> 5.49 %, 8.32 -> 5.39, 9.52 -> 5.43;
/// FNR 1.41 -> 1.48 %, 2.18 -> 2.24, 1.77 -> 1.88; F1 0.8895 -> 0.8963, 0.8937 -> 0.8991,
/// 0.8871 -> 0.8946. `fusion.outside_shadow_min_ratio` (off by default) then lowers the
/// shadow floor for every pixel there, linked or not: 5.51 -> 4.09 % on seed 1, for FNR
/// 1.35 -> 1.49 % (dark clothes of people the thermal camera does not see; measured with
/// the boundary rule's bias beyond the view, `fusion.shadow_min_warmth = 0.3`,
/// `fusion.outside_support_px = 3` and `fusion.hull_outside_holes`).
fn outside_shadow_rules(r: &Rendered, calib: &Calibration, default: &Outcome) {
    let far = |o: &Outcome| o.shadow_far_fg as f64 / o.shadow_far_px.max(1) as f64;
    let s0 = default.counts.scores();
    for (name, link_off, cfg) in [
        (
            "outside_link_shadow_ratio 1 (off)",
            true,
            FusionConfig {
                outside_link_shadow_ratio: 1.0,
                ..FusionConfig::default()
            },
        ),
        (
            "outside_shadow_min_ratio 0.15",
            false,
            FusionConfig {
                outside_shadow_min_ratio: 0.15,
                ..FusionConfig::default()
            },
        ),
    ] {
        let other = run(r, calib, Method::Fused, cfg);
        let s1 = other.counts.scores();
        println!(
            "stress: default -> {name}: shadow beyond 1 px {:.2} -> {:.2} %, FNR {:.2} -> {:.2} %, F1 {:.4} -> {:.4}",
            100.0 * far(default),
            100.0 * far(&other),
            100.0 * s0.fnr,
            100.0 * s1.fnr,
            s0.f1,
            s1.f1
        );
        if link_off {
            assert!(
                far(default) < 0.75 * far(&other) && s0.f1 > s1.f1,
                "cut-off shadows beyond the view are dropped"
            );
            assert!(s0.fnr < s1.fnr + 0.002, "at a small cost in FNR");
        } else {
            assert!(
                far(&other) < 0.85 * far(default) && s1.f1 > s0.f1,
                "the lower floor catches more"
            );
            assert!(
                s1.fnr < s0.fnr + 0.005,
                "and loses at most 0.5 points of FNR"
            );
        }
    }
}

#[test]
fn whiteboard_scene_fused_against_every_baseline_and_occlusions() {
    let (r, calib, outs) = all_methods("whiteboard", 1);
    let fused = &outs[0].1;
    println!(
        "whiteboard: occlusion frames {}, split correctly {}",
        fused.overlap_frames, fused.overlap_split
    );
    check(
        "whiteboard",
        &outs,
        &Bars {
            beats: &[Method::Color, Method::Thermal, Method::Warp],
            // 3.96 % since shadow-like pixels outside the thermal view are background (was
            // 3.65 %, for F1 0.947 -> 0.949, FPR 0.64 -> 0.57 %, shadows 19.5 -> 15.9 %); 3.97 %
            // since cool shadow-like pixels leave (F1 0.949 -> 0.954, shadows 15.6 -> 10.6 %);
            // 2.96 % (1.23 % within both views: the target) since the thermal ring
            // keeps the shaded silhouette edge (F1 0.957 -> 0.960); 2.92 % (1.16 % within both
            // views) since the disparity is refined on the image edges (F1 0.960 -> 0.962);
            // 2.80 % (1.01 %) since an occluded track stays in its blob (F1 0.963); 2.71 %
            // (1.01 %) since the boundary rule also decides where the thermal camera does not
            // look (F1 0.9634 -> 0.9638); 1.87 %, the 2 % over the whole frame (0.74 %
            // within both views), since it compares edge pixels with the person's colour
            // shaded (fusion.edge_min_shade; F1 0.9675); 1.39 % (0.74 %) since it runs once
            // more beyond the thermal view (fusion.edge_outside_passes; F1 0.9698); 1.40 %
            // since a shadow beyond the view cut off from its person leaves
            // (fusion.outside_link_shadow_ratio; seeds 2 and 3: 2.34 and 2.43 %); 1.11 % since
            // beyond the view a boundary pixel joins from a third's share of person and the
            // rule runs twice more there (fusion.edge_outside_join_ratio; F1 0.9709; seeds 2
            // and 3: 1.83 and 1.89 %); 1.15 % since shadow-like pixels need three tenths of
            // the body's warmth, not a fifth (fusion.shadow_min_warmth; F1 0.9724, shadows 10.4
            // -> 8.6 %, chair 4.0 -> 2.9 %; seeds 2 and 3: 1.87 and 1.92 %); 1.15 % since
            // colour beyond the view counts only near its cleaned mask
            // (fusion.outside_support_px); 1.14 % since the hull fill takes that mask for holes
            // beyond the view (fusion.hull_outside_holes; seeds 2 and 3: 1.85 and 1.91 %).
            max_fnr: 0.02,
            max_fnr_in_view: 0.02,
            max_fpr_vs_color: 1.0,
            max_shadow: 0.10,
            max_chair: 0.04,
        },
    );
    assert!(
        fused.overlap_frames >= 3,
        "the scene must contain occlusions"
    );
    outside_join_rule(&r, &calib, fused);
    memory_off_gives_the_previous_masks(&r, &calib, fused, 0x044f8243a1339a86);
    // 16 of 17 frames, 17 of 17 since an occluded track stays in its blob while the blob covers
    // a quarter of its box (issue: most).
    assert!(
        10 * fused.overlap_split >= 9 * fused.overlap_frames,
        "occlusions split correctly in {} of {} frames (issue: most)",
        fused.overlap_split,
        fused.overlap_frames
    );
}

/// The silhouette memory beyond the thermal view (`fusion.outside_memory_frames`) off gives
/// the fused masks recorded before it (`previous`, seed 1 of the scene), bit for bit, and on
/// (the default) lowers the FNR. Measured on seeds 1-10 (docs/measurements.md): `stress`
/// FNR 1.74 -> 1.60 % pooled, no seed above 2 % where four were.
fn memory_off_gives_the_previous_masks(
    r: &Rendered,
    calib: &Calibration,
    default: &Outcome,
    previous: u64,
) {
    let off = run(
        r,
        calib,
        Method::Fused,
        FusionConfig {
            outside_memory_frames: 0,
            ..FusionConfig::default()
        },
    );
    let (s0, s1) = (default.counts.scores(), off.counts.scores());
    println!(
        "{}: default -> outside_memory_frames 0 (off): FNR {:.2} -> {:.2} %, F1 {:.4} -> {:.4}",
        r.scene.name,
        100.0 * s0.fnr,
        100.0 * s1.fnr,
        s0.f1,
        s1.f1
    );
    assert!(s0.fnr <= s1.fnr, "the memory keeps more of the people");
    let seed = std::env::var("FUSION_SEED").unwrap_or_else(|_| "1".into());
    if seed == "1" && std::env::var("FUSION_NO_GOLDEN").is_err() {
        assert_eq!(
            off.digest, previous,
            "the memory off gives the recorded masks"
        );
    }
}

/// The boundary rule beyond the thermal view, on the whiteboard scene of the run's seed (1 in
/// CI), whose sitting person is partly beyond it: with `fusion.edge_outside_join_ratio` 2 and
/// `fusion.edge_outside_passes` 2 (the defaults) against the unbiased rule run once more (1,
/// 1: the code before them). Measured on seeds 1 / 2 / 3, default against unbiased: FNR 1.14
/// against 1.41 %, 1.85 against 2.35, 1.91 against 2.44; F1 0.9724 against 0.9714, 0.9657
/// against 0.9636, 0.9678 against 0.9654. The bars are for seed 1 (CI).
fn outside_join_rule(r: &Rendered, calib: &Calibration, default: &Outcome) {
    let unbiased = run(
        r,
        calib,
        Method::Fused,
        FusionConfig {
            edge_outside_join_ratio: 1.0,
            edge_outside_passes: 1,
            ..FusionConfig::default()
        },
    );
    let (s0, s1) = (default.counts.scores(), unbiased.counts.scores());
    println!(
        "whiteboard: default -> edge_outside_join_ratio 1, edge_outside_passes 1: FNR {:.2} -> {:.2} %, FPR {:.2} -> {:.2} %, F1 {:.4} -> {:.4}",
        100.0 * s0.fnr,
        100.0 * s1.fnr,
        100.0 * s0.fpr,
        100.0 * s1.fpr,
        s0.f1,
        s1.f1
    );
    assert!(
        s0.fnr + 0.002 < s1.fnr,
        "the biased rule beyond the view misses at least 0.2 points fewer"
    );
    assert!(s0.f1 > s1.f1, "and raises F1");
}

/// Other seeds, fused only: the FNR target (2 % over the whole frame) holds on the
/// whiteboard scene's seeds 2 and 3 and the stress scene's seed 3 too, not on seed 1 alone
/// (measured 1.85, 1.91 and 1.65 %, true calibration; `FUSION_SEED=N` runs every method and
/// bar on a seed). Stress seed 2 (2.07 %) does not meet it: see the README.
#[test]
fn fnr_target_holds_on_other_seeds() {
    for (name, seed) in [("whiteboard", 2), ("whiteboard", 3), ("stress", 3)] {
        let r = render(name, seed);
        let calib = calibration(&r, seed);
        let sc = run(&r, &calib, Method::Fused, FusionConfig::default())
            .counts
            .scores();
        println!(
            "{name} seed {seed}: fused FNR {:.2} %, F1 {:.4}",
            100.0 * sc.fnr,
            sc.f1
        );
        assert!(
            sc.fnr <= 0.02,
            "{name} seed {seed}: fused FNR {:.4} > 0.02 (issue target)",
            sc.fnr
        );
    }
}

fn camouflage_check(outs: &[(Method, Outcome)]) {
    for (m, o) in outs {
        for (k, (n, kept)) in o.person_px.iter().enumerate() {
            println!(
                "stress: {:<8} person {k}: kept {kept} of {n} pixels ({:.1} %)",
                m.name(),
                100.0 * *kept as f64 / (*n).max(1) as f64
            );
        }
    }
    // Person 0 of the stress preset wears the wall's colour (issue target: keeps 95 %; seeds
    // 1 / 2 / 3 keep 97.8 / 97.1 / 97.9 %, 95.3 / 93.8 / 94.4 % before their disparity was
    // refined on the image edges, single-track blobs lost their second-mode parts and people
    // entering merged got their own disparity).
    let (n, kept) = outs[0].1.person_px[0];
    assert!(
        kept as f64 >= 0.95 * n as f64,
        "camouflaged person kept {kept} of {n}"
    );
    let (nc, kc) = outs[1].1.person_px[0];
    assert!(
        (kc as f64 / nc as f64) < 0.7,
        "colour alone should lose the camouflaged person"
    );
}

impl Outcome {
    /// True person pixels, in view, beyond it and of people whose centre it does not see.
    fn true_px(&self) -> u64 {
        self.in_view_px + self.out_of_view_px + self.unmapped_px
    }

    /// Adds another run's counts to these (pooling over seeds): sums, concatenated disparity
    /// errors, per-person sums by index (the presets give every seed the same cast).
    fn absorb(&mut self, o: Outcome) {
        self.counts += o.counts;
        self.boundary += o.boundary;
        for (a, b) in self.far_hist.iter_mut().zip(o.far_hist) {
            for (x, y) in a.iter_mut().zip(b) {
                *x += y;
            }
        }
        for (a, b) in [
            (&mut self.shadow_px, o.shadow_px),
            (&mut self.shadow_fg, o.shadow_fg),
            (&mut self.chair_px, o.chair_px),
            (&mut self.chair_fg, o.chair_fg),
            (&mut self.shadow_far_px, o.shadow_far_px),
            (&mut self.shadow_far_fg, o.shadow_far_fg),
            (&mut self.chair_far_px, o.chair_far_px),
            (&mut self.chair_far_fg, o.chair_far_fg),
            (&mut self.highlight_px, o.highlight_px),
            (&mut self.highlight_fg, o.highlight_fg),
            (&mut self.highlight_far_px, o.highlight_far_px),
            (&mut self.highlight_far_fg, o.highlight_far_fg),
            (&mut self.in_view_px, o.in_view_px),
            (&mut self.in_view_missed, o.in_view_missed),
            (&mut self.in_view_missed_ring, o.in_view_missed_ring),
            (&mut self.out_of_view_px, o.out_of_view_px),
            (&mut self.out_of_view_missed, o.out_of_view_missed),
            (&mut self.out_of_view_missed_ring, o.out_of_view_missed_ring),
            (&mut self.unmapped_px, o.unmapped_px),
            (&mut self.unmapped_missed, o.unmapped_missed),
        ] {
            *a += b;
        }
        if self.person_px.len() < o.person_px.len() {
            self.person_px.resize(o.person_px.len(), (0, 0));
        }
        for (a, b) in self.person_px.iter_mut().zip(o.person_px) {
            (a.0, a.1) = (a.0 + b.0, a.1 + b.1);
        }
        self.disparity_errors.extend(o.disparity_errors);
        self.disparity_signed.extend(o.disparity_signed);
        self.overlap_frames += o.overlap_frames;
        self.overlap_split += o.overlap_split;
    }
}

/// Seeds from `FUSION_SEEDS`: a range `A-B` (A ≤ B) or a list `A,B,C` of distinct seeds
/// (default 1-10).
fn seeds_from_env() -> Vec<u64> {
    let spec = match std::env::var("FUSION_SEEDS") {
        Ok(s) => s,
        Err(std::env::VarError::NotPresent) => "1-10".into(),
        Err(e) => panic!("FUSION_SEEDS: {e}"),
    };
    let parsed: Option<Vec<u64>> = match spec.split_once('-') {
        Some((a, b)) => (|| Some((a.trim().parse().ok()?..=b.trim().parse().ok()?).collect()))(),
        None => spec.split(',').map(|s| s.trim().parse().ok()).collect(),
    };
    let seeds = match parsed {
        Some(v) if !v.is_empty() => v,
        Some(_) => panic!("FUSION_SEEDS '{spec}': an empty range (A-B needs A <= B)"),
        None => panic!("FUSION_SEEDS '{spec}': expected A-B or A,B,C"),
    };
    let mut distinct = seeds.clone();
    distinct.sort_unstable();
    distinct.dedup();
    assert_eq!(
        distinct.len(),
        seeds.len(),
        "FUSION_SEEDS '{spec}': a seed listed twice would count twice in the pooled rows"
    );
    seeds
}

/// One line of the many-seeds table.
fn seed_row(name: &str, seed: &str, m: Method, o: &Outcome) {
    let s = o.counts.scores();
    let pct = |k: u64, n: u64| 100.0 * k as f64 / n.max(1) as f64;
    let camouflaged = if name == "stress" {
        let (n, k) = o.person_px.first().copied().unwrap_or((0, 0));
        format!("{:6.1}", pct(k, n))
    } else {
        "     -".into()
    };
    println!(
        "{name:<10} {seed:<6} {:<8} {:.4}  {:5.2}  {:5.2}  {:5.2}  {:6.2}  {:6.2}  {camouflaged}  {:>3}/{:<3}  {:.3}",
        m.name(),
        s.f1,
        100.0 * s.fnr,
        pct(o.in_view_missed, o.in_view_px),
        100.0 * s.fpr,
        pct(o.shadow_far_fg, o.shadow_far_px),
        pct(o.chair_far_fg, o.chair_far_px),
        o.overlap_split,
        o.overlap_frames,
        median(&o.disparity_errors),
    );
    if m == Method::Fused {
        // Where the fused misses lie, as shares of all true pixels (together, about the FNR): in
        // both views on the silhouette's outer ring (edge placement) or inside it, beyond the
        // thermal view, and on people whose centre the thermal camera does not see.
        let all = o.true_px().max(1) as f64;
        let pct = |k: u64| 100.0 * k as f64 / all;
        println!(
            "{:<10} {:<6} {:<8} misses: both views {:.2} % (ring) + {:.2} % (inside), beyond the thermal view {:.2} %, people the thermal camera does not see {:.2} %",
            "",
            "",
            "",
            pct(o.in_view_missed_ring),
            pct(o.in_view_missed - o.in_view_missed_ring),
            pct(o.out_of_view_missed),
            pct(o.unmapped_missed),
        );
    }
}

/// Both scenes over many seeds (`FUSION_SEEDS`, default 1-10), every method: each seed's
/// figures and the pooled ones (every count summed over the seeds, as a paper pools its
/// sequences). The regression tests above score seed 1, on which the rules were tuned with
/// seeds 2 and 3 beside it (and seed 9 for `fusion.start_border_agree_px`); this shows how far
/// those figures carry to other seeds, and `FUSION_SEEDS=11-20` to seeds no rule was tuned
/// on. About 90 s in release on this repository's 2-core machine, so not run by default:
/// `cargo test --release -p thermovis-sim --test fusion -- --ignored --nocapture many_seeds`.
#[test]
#[ignore = "about 90 s in release: run with --ignored (see its doc)"]
fn many_seeds() {
    let seeds = seeds_from_env();
    let workers = std::thread::available_parallelism().map_or(1, |n| n.get());
    for name in ["stress", "whiteboard"] {
        // Seeds are independent: one per worker at a time, rows printed in seed order.
        let next = std::sync::atomic::AtomicUsize::new(0);
        let results = std::sync::Mutex::new(Vec::new());
        std::thread::scope(|sc| {
            for _ in 0..workers.min(seeds.len()) {
                sc.spawn(|| loop {
                    let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    let Some(&seed) = seeds.get(k) else { break };
                    let r = render(name, seed);
                    let outs = each_method(&r, &calibration(&r, seed), &METHODS);
                    results.lock().unwrap().push((seed, outs));
                });
            }
        });
        let mut results = results.into_inner().unwrap();
        results.sort_by_key(|(seed, _)| *seed);
        println!(
            "\n{:<10} {:<6} {:<8} F1      FNR%   FNR%   FPR%   shadow%  chair%  camou%  occl.    disp.",
            "scene", "seed", "method"
        );
        println!(
            "{:<10} {:<6} {:<8}                (both                >1 px    >1 px   kept    split    med.",
            "", "", ""
        );
        println!("{:<10} {:<6} {:<8}                views)", "", "", "");
        let mut pooled: Vec<(Method, Outcome)> =
            METHODS.iter().map(|&m| (m, Outcome::default())).collect();
        let mut fnrs = Vec::new();
        for (seed, outs) in results {
            for (k, (m, o)) in outs.into_iter().enumerate() {
                seed_row(name, &seed.to_string(), m, &o);
                if m == Method::Fused {
                    fnrs.push((seed, o.counts.scores().fnr));
                }
                pooled[k].1.absorb(o);
            }
        }
        for (m, o) in &pooled {
            seed_row(name, "pooled", *m, o);
        }
        let over: Vec<String> = fnrs
            .iter()
            .filter(|(_, f)| *f > 0.02)
            .map(|(s, f)| format!("{s} ({:.2} %)", 100.0 * f))
            .collect();
        println!(
            "{name}: fused FNR above 2 % on {} of {} seeds{}{}",
            over.len(),
            fnrs.len(),
            if over.is_empty() { "" } else { ": " },
            over.join(", ")
        );
    }
}

/// The fused method with the default parameters and with `other` (a rule turned off).
fn fused_default_and(r: &Rendered, calib: &Calibration, other: FusionConfig) -> (Outcome, Outcome) {
    (
        run(r, calib, Method::Fused, FusionConfig::default()),
        run(r, calib, Method::Fused, other),
    )
}

/// `fusion.start_border_agree_px` on the seed where it matters, `stress` seed 9: a camouflaged
/// walker entering at the left border, merged with the seated person from frame 8. Without the
/// rule their disparity started at frame 5 from the edge alignment's −0.91 px (the range's
/// far end; Algorithm 1 read −2.10, the truth is −4.7), and no lone observation came to
/// correct it: 0 of 13 occlusion frames split. With it the walker starts in the merged blob,
/// searched beside the seated person's box. Pooled over seeds 1–10 (the `many_seeds` test):
/// 101 -> 113 of 140 frames split, FNR 1.91 -> 1.85 %.
#[test]
fn a_border_start_needs_both_witnesses() {
    let r = render("stress", 9);
    let calib = calibration(&r, 9);
    let (on, off) = fused_default_and(
        &r,
        &calib,
        FusionConfig {
            start_border_agree_px: 0.0,
            ..FusionConfig::default()
        },
    );
    let (s_on, s_off) = (on.counts.scores(), off.counts.scores());
    println!(
        "stress seed 9: start_border_agree_px 0 (off) -> 1: occlusions split {} -> {} of {} frames, FNR {:.2} -> {:.2} %, F1 {:.4} -> {:.4}, median disparity error {:.3} -> {:.3} px",
        off.overlap_split,
        on.overlap_split,
        on.overlap_frames,
        100.0 * s_off.fnr,
        100.0 * s_on.fnr,
        s_off.f1,
        s_on.f1,
        median(&off.disparity_errors),
        median(&on.disparity_errors),
    );
    assert!(
        off.overlap_split * 4 < off.overlap_frames,
        "without the rule the walker's wrong start stands"
    );
    assert!(
        10 * on.overlap_split >= 8 * on.overlap_frames,
        "with it most occlusion frames split"
    );
    assert!(s_on.f1 > s_off.f1 && s_on.fnr < s_off.fnr);
    // Where the edge alignment does not run there is no second witness, and the rule is not
    // checked: the thermal-only method, and the fused one with the alignment off, give the same
    // masks with it and without it.
    for (method, window) in [(Method::Thermal, None), (Method::Fused, Some(0.0))] {
        let cfg = |agree| FusionConfig {
            start_border_agree_px: agree,
            edge_align_window_px: window.unwrap_or(FusionConfig::default().edge_align_window_px),
            ..FusionConfig::default()
        };
        let (a, b) = (
            run(&r, &calib, method, cfg(1.0)),
            run(&r, &calib, method, cfg(0.0)),
        );
        assert_eq!(
            a.digest,
            b.digest,
            "{}: not checked without the edge alignment",
            method.name()
        );
    }
}

/// `fusion.disparity.merged_gate_ratio` on the seed where it matters, `stress` seed 5: while
/// the walker passes behind the seated person, Algorithm 1's mode in their merged blob lies
/// 1.2–1.5 px beyond the seated person's disparity (−8.2 to −8.45 px, true −6.95) frame after
/// frame. Inside the full gate it dragged the seated person's state there (7 of 13 occlusion
/// frames split; 8 with the parts' foot margin); with the merged gate the state holds until
/// the two part. Pooled over seeds 1–10 (the `many_seeds` test, before the foot margin):
/// 126 -> 130 of 140 frames split, median disparity error 0.184 -> 0.180 px.
#[test]
fn a_merged_object_holds_its_disparity() {
    let r = render("stress", 5);
    let calib = calibration(&r, 5);
    let (on, off) = fused_default_and(
        &r,
        &calib,
        FusionConfig {
            disparity: DisparityTrackerConfig {
                merged_gate_ratio: 1.0,
                ..DisparityTrackerConfig::default()
            },
            ..FusionConfig::default()
        },
    );
    println!(
        "stress seed 5: merged_gate_ratio 1 (off) -> {}: occlusions split {} -> {} of {} frames, median disparity error {:.3} -> {:.3} px, FNR {:.2} -> {:.2} %",
        DisparityTrackerConfig::default().merged_gate_ratio,
        off.overlap_split,
        on.overlap_split,
        on.overlap_frames,
        median(&off.disparity_errors),
        median(&on.disparity_errors),
        100.0 * off.counts.scores().fnr,
        100.0 * on.counts.scores().fnr,
    );
    assert_eq!(on.overlap_frames, 13, "the scene's occlusion frames");
    assert!(
        3 * off.overlap_split <= 2 * off.overlap_frames,
        "without the merged gate the seated person's state follows the shadow's mode"
    );
    assert!(
        4 * on.overlap_split >= 3 * on.overlap_frames,
        "with it at least three quarters of the occlusion frames split"
    );
    assert!(median(&on.disparity_errors) < median(&off.disparity_errors));
    // `fusion.part_box_foot_px` on the same seed: without it the seated person's feet, inside
    // the walker's predicted box alone, were the walker's, whose object's box then reached the
    // floor and was paired with the seated person (frame 16), though both disparities were right.
    let flat = run(
        &r,
        &calib,
        Method::Fused,
        FusionConfig {
            part_box_foot_px: 0.0,
            ..FusionConfig::default()
        },
    );
    println!(
        "stress seed 5: part_box_foot_px 0 -> {}: occlusions split {} -> {} of {} frames",
        FusionConfig::default().part_box_foot_px,
        flat.overlap_split,
        on.overlap_split,
        on.overlap_frames,
    );
    assert!(on.overlap_split > flat.overlap_split);
}

/// Per privacy variant (`(with the privacy support, margin)`; no margin: the mask as it
/// is), over the `privacy` scene of `seed` after the warm-up: true person pixels farther
/// than 1 px inside the edge, those of them `fill` leaves showing, those showing on the
/// outer ring, and pixels hidden that are not a person's; and the frames scored. Checks on
/// the way that `remove` paints exactly the background model's image.
fn privacy_counts(
    seed: u64,
    variants: &[(bool, Option<u32>, Option<f64>)],
) -> (Vec<(u64, u64, u64, u64)>, usize) {
    use thermovis::privacy::{apply_privacy, privacy_boxes, privacy_mask, PrivacyMode};
    let r = render("privacy", seed);
    let calib = calibration(&r, seed);
    let (cb, th) = train_default_models(&r.background).unwrap();
    let view = RigGeometry::calibrated(&calib).unwrap();
    let mut p = Pipeline::new(
        FusionConfig::default(),
        Method::Fused,
        view,
        cb,
        th,
        calib.warp,
    )
    .unwrap();
    let mut shown = vec![(0u64, 0u64, 0u64, 0u64); variants.len()];
    let mut frames = 0;
    for (i, f) in r.frames.iter().enumerate() {
        let out = p
            .process(ColorFrame::Rgb(&f.color), f.thermal.as_frame())
            .unwrap();
        if i < WARM_UP {
            continue;
        }
        frames += 1;
        // Distance of each true pixel to the nearest pixel that is not the person's.
        let outside = GrayImage::from_fn(f.gt_color.width(), f.gt_color.height(), |x, y| {
            image::Luma([255 * (f.gt_color.get_pixel(x, y).0[0] != 255) as u8])
        });
        let inside = chessboard_distance(&outside, 4);
        let bg = p.background_image();
        let evidence = out.privacy_evidence();
        for (k, &(with_support, margin, boxes)) in variants.iter().enumerate() {
            let base = if with_support {
                &evidence
            } else {
                out.mask.as_gray()
            };
            let hide = match (margin, boxes) {
                (None, _) => base.clone(),
                (Some(m), None) => privacy_mask(base, m),
                (Some(m), Some(g)) => privacy_boxes(base, m, g).unwrap(),
            };
            let mut filled = f.color.clone();
            apply_privacy(&mut filled, &hide, PrivacyMode::default(), None).unwrap();
            let mut removed = f.color.clone();
            apply_privacy(&mut removed, &hide, PrivacyMode::Remove, Some(&bg)).unwrap();
            let w = f.color.width();
            for (j, &d) in inside.iter().enumerate() {
                let (x, y) = (j as u32 % w, j as u32 / w);
                let hidden = hide.get_pixel(x, y).0[0] != 0;
                if hidden {
                    assert_eq!(
                        removed.get_pixel(x, y),
                        bg.get_pixel(x, y),
                        "remove, {x},{y}"
                    );
                }
                if f.gt_color.get_pixel(x, y).0[0] != 255 {
                    shown[k].3 += hidden as u64;
                    continue;
                }
                let kept = filled.get_pixel(x, y) == f.color.get_pixel(x, y);
                if d >= 2 {
                    shown[k].0 += 1;
                    shown[k].1 += kept as u64;
                } else {
                    shown[k].2 += kept as u64;
                }
            }
        }
    }
    (shown, frames)
}

/// Privacy (paper §7; issue: fusion core): on the `privacy` scene, the privacy evidence
/// (`FrameOutput::privacy_evidence`: the fused mask with each object's thermal support) made
/// into a privacy mask ([`thermovis::privacy::privacy_mask`]: holes and short row-and-column
/// gaps filled, grown by `segment --privacy-margin`'s default of 2 px) hides the people: with
/// `remove` every hidden pixel is the background image's, and with `fill` the true person
/// pixels farther than 1 px inside the person's edge that keep their colour are far fewer than
/// with the fused mask as it is, or with the privacy mask of the fused mask alone. They are not
/// none: almost all are the dark shoe and trouser leg of a person walking in past the left
/// border (frames 11-20), which neither camera tells from the floor. The box shape
/// (`segment --privacy-shape box`, [`thermovis::privacy::privacy_boxes`] at the default
/// growth) hides those too: none left showing.
#[test]
fn privacy_hides_the_people_beyond_the_edge_tolerance() {
    use thermovis::privacy::{DEFAULT_PRIVACY_BOX_GROW, DEFAULT_PRIVACY_MARGIN_PX};
    // Per variant (the fused mask as it is; privacy masks of the fused mask alone, as before
    // the thermal support joined, margins 0 and 2; of the privacy evidence, margins 0..=3):
    // true pixels beyond the tolerance, those of them left showing, those showing on the
    // outer ring, and pixels hidden that are not a person's.
    let variants: [(bool, Option<u32>, Option<f64>); 8] = [
        (false, None, None),
        (false, Some(0), None),
        (false, Some(2), None),
        (true, Some(0), None),
        (true, Some(1), None),
        (true, Some(2), None),
        (true, Some(3), None),
        (true, Some(2), Some(DEFAULT_PRIVACY_BOX_GROW)),
    ];
    let (shown, frames) = privacy_counts(1, &variants);
    let share = |k: usize| shown[k].1 as f64 / shown[k].0.max(1) as f64;
    for (k, &(with_support, margin, boxes)) in variants.iter().enumerate() {
        let what = match (with_support, margin, boxes) {
            (false, None, _) => "the fused mask as it is".to_string(),
            (false, Some(m), _) => format!("privacy mask of the fused mask alone, margin {m} px"),
            (true, m, None) => {
                format!("privacy mask of the evidence, margin {} px", m.unwrap_or(0))
            }
            (true, m, Some(g)) => format!(
                "boxes around the evidence's privacy mask, margin {} px, grown by {g} of their height",
                m.unwrap_or(0)
            ),
        };
        println!(
            "privacy: {what}: of {} true person pixels beyond 1 px of the edge, {} ({:.3} %) keep their colour with fill ({} more on the outer ring); {} non-person pixels hidden ({:.0} a frame); {frames} frames",
            shown[k].0,
            shown[k].1,
            100.0 * share(k),
            shown[k].2,
            shown[k].3,
            shown[k].3 as f64 / frames.max(1) as f64
        );
    }
    // The default (the evidence, margin 2 px): at most 0.1 % left showing (0.072 % measured),
    // half or less of what the fused mask alone leaves at the same margin (0.20 %), and
    // fewer than with margin 0.
    let default = 5;
    assert_eq!(
        variants[default],
        (true, Some(DEFAULT_PRIVACY_MARGIN_PX), None)
    );
    assert!(
        share(default) <= 0.001,
        "{:.4} % showing",
        100.0 * share(default)
    );
    assert!(2 * shown[default].1 <= shown[2].1, "{shown:?}");
    assert!(shown[default].1 < shown[3].1, "{shown:?}");
    // What it hides beyond the people (thermal's blurred edge, the margin) stays below the
    // people's own area.
    assert!(shown[default].3 < shown[default].0, "{shown:?}");
    // Boxes hide every true pixel beyond the tolerance, for more background (about 24 000
    // pixels a frame against the outline's 3 000).
    let boxes = 7;
    assert_eq!(
        variants[boxes],
        (
            true,
            Some(DEFAULT_PRIVACY_MARGIN_PX),
            Some(DEFAULT_PRIVACY_BOX_GROW)
        )
    );
    assert_eq!(shown[boxes].1, 0, "{shown:?}");
    assert!(shown[boxes].3 > shown[default].3, "{shown:?}");
}

/// The privacy figures of `privacy_hides_the_people_beyond_the_edge_tolerance` (tuned on
/// seed 1) over many seeds (`FUSION_SEEDS`, default 1-10): per seed and pooled, the true
/// pixels beyond the edge tolerance that `fill` leaves showing with the privacy mask of the
/// fused mask alone and of the privacy evidence, both at the default margin. Not run by
/// default (about 40 s in release):
/// `cargo test --release -p thermovis-sim --test fusion -- --ignored --nocapture privacy_many_seeds`.
#[test]
#[ignore = "about 40 s in release: run with --ignored (see its doc)"]
fn privacy_many_seeds() {
    use thermovis::privacy::{DEFAULT_PRIVACY_BOX_GROW, DEFAULT_PRIVACY_MARGIN_PX};
    let m = Some(DEFAULT_PRIVACY_MARGIN_PX);
    let variants = [
        (false, m, None),
        (true, m, None),
        (true, m, Some(DEFAULT_PRIVACY_BOX_GROW)),
    ];
    let mut pooled = [(0u64, 0u64, 0u64); 3];
    println!("privacy scene, margin {DEFAULT_PRIVACY_MARGIN_PX} px: true pixels beyond 1 px of the edge left showing (non-person pixels hidden a frame)");
    println!("seed  true px  fused mask alone     with the privacy support  boxes around that, grown by {DEFAULT_PRIVACY_BOX_GROW}");
    for seed in seeds_from_env() {
        let (shown, frames) = privacy_counts(seed, &variants);
        let cell = |k: usize| {
            let (t, s, _, h) = shown[k];
            format!(
                "{s:>5} ({:.3} %, {:>4})",
                100.0 * s as f64 / t.max(1) as f64,
                h / frames.max(1) as u64
            )
        };
        println!(
            "{seed:>4} {:>8}  {}  {}  {}",
            shown[0].0,
            cell(0),
            cell(1),
            cell(2)
        );
        for (k, p) in pooled.iter_mut().enumerate() {
            p.0 += shown[k].0;
            p.1 += shown[k].1;
            p.2 += shown[k].3;
        }
    }
    let pct = |k: usize| 100.0 * pooled[k].1 as f64 / pooled[k].0.max(1) as f64;
    println!(
        "pooled {:>7}  {:>5} ({:.3} %)         {:>5} ({:.3} %)        {:>5} ({:.4} %)",
        pooled[0].0,
        pooled[0].1,
        pct(0),
        pooled[1].1,
        pct(1),
        pooled[2].1,
        pct(2)
    );
    // The support hides more of the people than the mask alone, pooled, and boxes more still.
    assert!(pooled[1].1 < pooled[0].1, "{pooled:?}");
    assert!(pooled[2].1 < pooled[1].1, "{pooled:?}");
}
