//! `thermovis demo`: the whole system on a built-in synthetic scene. Renders a preset
//! (with its calibration-disc video), calibrates from the disc video, segments with every
//! method, scores each against the ground truth, and writes masks, overlays, an animation,
//! privacy frames and an HTML report.

use crate::anim::write_apng;
use crate::commands::calibrate::{calibrate_video, point_config, Target};
use crate::commands::segment::{run_sequence, RunOptions};
use crate::io::{write_atomic, write_png};
use crate::report::{Figure, MethodRow, Report, Series};
use crate::sequence::{pair_dirs, read_color, FramePaths};
use crate::Global;
use anyhow::{bail, Context, Result};
use image::{GrayImage, RgbImage};
use nalgebra::Point3;
use std::path::{Path, PathBuf};
use std::time::Instant;
use thermovis::calib::{epipolar_errors, Calibration, EpipolarSummary};
use thermovis::eval::{truth_overlay, BoundaryCounts, Counts};
use thermovis::fuse::{Method, RigGeometry};
use thermovis::geom::ColorXRow;
use thermovis::geom::Correspondence;
use thermovis::privacy::{apply_privacy, privacy_mask, PrivacyMode, DEFAULT_PRIVACY_MARGIN_PX};
use thermovis::rng::Rng;
use thermovis_sim::scene::Scene;

/// Marks a folder as written by the demo, so a later demo run may replace it.
const MARKER: &str = ".thermovis-demo";

const METHODS: [Method; 4] = [Method::Fused, Method::Color, Method::Thermal, Method::Warp];

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Output folder (a folder from an earlier demo run is replaced).
    #[arg(long, default_value = "thermovis-demo")]
    pub out: PathBuf,
    /// Scene preset: hallway, whiteboard, privacy or stress.
    #[arg(long, default_value = "whiteboard")]
    pub preset: String,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Frames to render (default: the preset's own length).
    #[arg(long)]
    pub frames: Option<usize>,
    /// Print the summary as one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

fn prepare(out: &Path) -> Result<()> {
    if out.exists() {
        let empty = std::fs::read_dir(out)
            .with_context(|| format!("cannot read {}", out.display()))?
            .next()
            .is_none();
        if !empty {
            if !out.join(MARKER).is_file() {
                bail!(
                    "{} exists and was not written by `thermovis demo`; choose another --out",
                    out.display()
                );
            }
            std::fs::remove_dir_all(out)
                .with_context(|| format!("cannot clear {}", out.display()))?;
        }
    }
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    crate::io::write_atomic(&out.join(MARKER), b"written by thermovis demo\n", true, &[])?;
    Ok(())
}

struct MethodResult {
    method: Method,
    counts: Counts,
    boundary: BoundaryCounts,
    per_frame_f1: Vec<f64>,
    fps: f64,
    objects: Vec<(String, Vec<thermovis::fuse::ObjectReport>)>,
}

fn read_gray(path: &Path) -> Result<GrayImage> {
    Ok(image::open(path)
        .with_context(|| format!("cannot read {}", path.display()))?
        .to_luma8())
}

/// True correspondences of the scene's rig (random points at the scene's depths), for scoring
/// the calibration on points it never saw.
fn true_correspondences(scene: &Scene, n: usize, seed: u64) -> Vec<Correspondence> {
    let mut rng = Rng::new(seed);
    let mut out = Vec::new();
    let mut tries = 0;
    while out.len() < n && tries < 100 * n {
        tries += 1;
        let z = rng.range(1.5, 11.0);
        let p = Point3::new(rng.range(-0.6, 0.6) * z, rng.range(-0.45, 0.45) * z, z);
        if let Some((c, t)) = scene.rig.project_visible(&p) {
            out.push(Correspondence {
                color: c,
                thermal: t,
            });
        }
    }
    out
}

/// The true disparity of a 3-D point under a calibration (project in both cameras, rectify).
fn true_disparity(scene: &Scene, calib: &Calibration, p: &Point3<f64>) -> Option<f64> {
    let (c, t) = scene.rig.project_visible(p)?;
    let rc = calib.rectify_color(c.x, c.y)?;
    let rt = calib.rectify_thermal(t.x, t.y)?;
    Some(rt.x - rc.x)
}

pub fn run(args: Args, global: Global) -> Result<()> {
    let started = Instant::now();
    prepare(&args.out)?;
    let say = |s: &str| {
        if !global.quiet && !args.json {
            eprintln!("{s}");
        }
    };

    // 1. The scene and its calibration video.
    let scene = thermovis_sim::scene::preset(&args.preset, args.seed, args.frames)?;
    let seq = args.out.join("scene");
    say(&format!(
        "rendering preset '{}' ({} frames) into {}",
        scene.name,
        scene.frames,
        seq.display()
    ));
    let bar = crate::progress::bar(
        (scene.frames + scene.background_frames) as u64,
        "render",
        global.quiet || args.json,
    );
    thermovis_sim::scene::write_sequence_with_progress(&scene, &seq, &|| bar.inc(1))?;
    bar.finish_and_clear();
    let calib_frames = thermovis_sim::calib_video::write_disc_video(
        &scene.rig,
        &seq.join("calib"),
        40,
        (1.5, 11.0),
        args.seed,
    )?;

    // 2. Calibration from the disc video.
    say(&format!("calibrating from {calib_frames} disc frames"));
    let (calib, vreport) = calibrate_video(
        &seq.join("calib/color"),
        &seq.join("calib/thermal"),
        &Target::Disc { hue: None },
        &point_config(args.seed, ColorXRow::Conformal),
        global.quiet || args.json,
    )?;
    write_atomic(
        &args.out.join("calib.toml"),
        calib.to_toml().as_bytes(),
        true,
        &[],
    )?;
    let held_out = true_correspondences(&scene, 300, args.seed ^ 0xCA11B);
    let check = EpipolarSummary::from_errors(&epipolar_errors(&calib, &held_out)?);

    // 3. Every method over the sequence.
    let pairs = pair_dirs(&seq.join("color"), &seq.join("thermal"), false)?;
    let gts: Vec<GrayImage> = pairs
        .iter()
        .map(|p| read_gray(&seq.join("gt").join(format!("{}.png", p.stem))))
        .collect::<Result<_>>()?;
    let mut results = Vec::new();
    for method in METHODS {
        let out = args.out.join("methods").join(method.name());
        std::fs::create_dir_all(&out)
            .with_context(|| format!("cannot create {}", out.display()))?;
        let r = run_sequence(
            &RunOptions {
                seq: &seq,
                out: &out,
                method,
                privacy: None,
                privacy_margin: 0,
                privacy_shape: Default::default(),
                write_privacy_evidence: method == Method::Fused,
                train_frames: 30,
                allow_unpaired: false,
                warp: if method == Method::Warp {
                    calib.warp
                } else {
                    None
                },
                config: thermovis::fuse::PipelineConfig::default(),
                quiet: global.quiet || args.json,
            },
            &pairs,
            RigGeometry::calibrated(&calib)?,
        )
        .with_context(|| format!("method {}", method.name()))?;
        let mut counts = Counts::default();
        let mut boundary = BoundaryCounts::default();
        let mut per_frame_f1 = Vec::new();
        for (p, gt) in pairs.iter().zip(&gts) {
            let m = read_gray(&out.join("mask").join(format!("{}.png", p.stem)))?;
            let c = Counts::of(&m, gt)?;
            counts += c;
            boundary += BoundaryCounts::of(&m, gt, 1)?;
            per_frame_f1.push(c.scores().f1);
        }
        results.push(MethodResult {
            method,
            counts,
            boundary,
            per_frame_f1,
            fps: r.frames as f64 / r.seconds.max(1e-9),
            objects: r.objects,
        });
    }

    // 4. Pictures.
    let img = args.out.join("img");
    std::fs::create_dir_all(&img).context("cannot create the image folder")?;
    let samples: Vec<usize> = (1..=4)
        .map(|k| (k * pairs.len()) / 5)
        .filter(|&i| i < pairs.len())
        .collect();
    let mut overlays = Vec::new();
    for &i in &samples {
        let frame = read_color(&pairs[i].color)?;
        for r in &results {
            let mask = read_gray(
                &args
                    .out
                    .join("methods")
                    .join(r.method.name())
                    .join("mask")
                    .join(format!("{}.png", pairs[i].stem)),
            )?;
            let o = truth_overlay(&frame, &mask, &gts[i])?;
            let name = format!("overlay_{}_{}.png", r.method.name(), pairs[i].stem);
            write_png(&img.join(&name), &o)?;
            overlays.push(Figure {
                caption: format!(
                    "{} — frame {} (F1 {:.3})",
                    r.method.name(),
                    pairs[i].stem,
                    r.per_frame_f1[i]
                ),
                src: format!("img/{name}"),
            });
        }
    }
    let fused = &results[0];
    let anim_frames: Vec<RgbImage> = pairs
        .iter()
        .zip(&gts)
        .map(|(p, gt)| {
            let frame = read_color(&p.color)?;
            let mask = read_gray(
                &args
                    .out
                    .join("methods/fused/mask")
                    .join(format!("{}.png", p.stem)),
            )?;
            Ok(truth_overlay(&frame, &mask, gt)?)
        })
        .collect::<Result<_>>()?;
    write_apng(
        &img.join("fused.png"),
        &anim_frames,
        scene.fps.round().clamp(1.0, 60.0) as u16,
    )?;
    let (mut privacy, privacy_anim) = privacy_frames(&args.out, &pairs, fused, &samples)?;
    // The privacy video: an animated PNG for the report (every browser plays it), and an
    // MP4 beside it where ffmpeg can write one.
    let fps = scene.fps.round().clamp(1.0, 60.0);
    write_apng(&img.join("privacy.png"), &privacy_anim, fps as u16)?;
    privacy.insert(
        0,
        Figure {
            caption: "the privacy video: first person filled, second removed".into(),
            src: "img/privacy.png".into(),
        },
    );
    let mp4 = args.out.join("privacy.mp4");
    if crate::video::available() {
        let (w, h) = privacy_anim[0].dimensions();
        let mut v = crate::video::VideoWriter::create(&mp4, w, h, fps)?;
        for f in &privacy_anim {
            v.write(f)?;
        }
        v.finish()?;
    }
    drop(privacy_anim);

    // 5. Disparity over time: each reported object matched to the true person it overlaps most.
    let disparity_series = disparity_series(&scene, &calib, fused, &pairs, &seq)?;

    // 6. The report.
    let colors = ["#c0392b", "#2980b9", "#27ae60", "#8e44ad"];
    let f1_series = results
        .iter()
        .zip(colors)
        .map(|(r, c)| Series {
            name: r.method.name().to_string(),
            color: c,
            points: r
                .per_frame_f1
                .iter()
                .enumerate()
                .map(|(i, f)| (i as f64, *f))
                .collect(),
            dashed: false,
        })
        .collect();
    let rows: Vec<MethodRow> = results
        .iter()
        .map(|r| {
            let s = r.counts.scores();
            MethodRow {
                name: r.method.name().to_string(),
                precision: s.precision,
                recall: s.recall,
                f1: s.f1,
                fnr: s.fnr,
                fpr: s.fpr,
                iou: s.iou,
                boundary_f1: r.boundary.f1(),
                fps: r.fps,
            }
        })
        .collect();
    let rig = &scene.rig;
    let report = Report {
        title: format!(
            "thermovis demo — preset '{}', seed {}",
            scene.name, args.seed
        ),
        scene: vec![
            ("preset".into(), scene.name.clone()),
            (
                "frames".into(),
                format!(
                    "{} (+{} background frames)",
                    scene.frames, scene.background_frames
                ),
            ),
            (
                "colour camera".into(),
                format!("{}x{}", rig.color_size[0], rig.color_size[1]),
            ),
            (
                "thermal camera".into(),
                format!("{}x{}", rig.thermal_size[0], rig.thermal_size[1]),
            ),
            ("baseline".into(), format!("{:.3} m", rig.baseline_m())),
            ("people".into(), scene.people.len().to_string()),
        ],
        calibration: vec![
            (
                "disc frames".into(),
                format!("{} used, {} rejected", vreport.used, vreport.rejected.len()),
            ),
            (
                "RANSAC inliers".into(),
                format!("{} of {}", calib.quality.inliers, calib.quality.points),
            ),
            (
                "epipolar error on its own points".into(),
                format!("{:.3} thermal px RMS", calib.quality.rms_epipolar_px),
            ),
            (
                "epipolar error on 300 unseen true points".into(),
                format!(
                    "median {:.3}, p90 {:.3} thermal px",
                    check.median, check.p90
                ),
            ),
            (
                "colour lens".into(),
                super::calibrate::lens_text(&calib.distortion.color),
            ),
            (
                "thermal lens".into(),
                super::calibrate::lens_text(&calib.distortion.thermal),
            ),
            (
                "disparity range".into(),
                format!(
                    "[{:.1}, {:.1}] rectified px",
                    calib.disparity.min, calib.disparity.max
                ),
            ),
            (
                "rectified frame".into(),
                format!("{}x{}", calib.rectified_size[0], calib.rectified_size[1]),
            ),
        ],
        methods: rows,
        f1_series,
        disparity_series,
        overlays,
        privacy,
        animation: Some(Figure {
            caption:
                "fused segmentation over the whole sequence (pink correct, red missed, blue false)"
                    .into(),
            src: "img/fused.png".into(),
        }),
        notes: vreport
            .rejected
            .iter()
            .take(10)
            .map(|(stem, why)| format!("disc frame {stem} rejected: {why}"))
            .collect(),
    };
    let report_path = args.out.join("report.html");
    write_atomic(&report_path, report.to_html().as_bytes(), true, &[])?;

    // 7. Summary.
    let seconds = started.elapsed().as_secs_f64();
    if args.json {
        let methods: Vec<serde_json::Value> = results
            .iter()
            .map(|r| {
                let s = r.counts.scores();
                serde_json::json!({
                    "method": r.method.name(), "tp": r.counts.tp, "fp": r.counts.fp, "fn": r.counts.fn_, "tn": r.counts.tn,
                    "precision": s.precision, "recall": s.recall, "f1": s.f1, "fnr": s.fnr, "fpr": s.fpr, "iou": s.iou,
                    "boundary_f1": r.boundary.f1(), "fps": r.fps,
                })
            })
            .collect();
        outln!(
            "{}",
            serde_json::json!({
                "preset": scene.name, "seed": args.seed, "frames": pairs.len(), "seconds": seconds,
                "report": report_path.display().to_string(),
                "calibration": {"inliers": calib.quality.inliers, "points": calib.quality.points,
                                "median_epipolar_px_unseen": check.median},
                "methods": methods,
            })
        );
    } else if !global.quiet {
        outln!(
            "thermovis demo: preset '{}', {} frames, {:.1} s",
            scene.name,
            pairs.len(),
            seconds
        );
        outln!(
            "calibration: {} disc frames used, {} rejected; unseen-point epipolar error median {:.3} thermal px",
            vreport.used,
            vreport.rejected.len(),
            check.median
        );
        outln!(
            "{:<8} {:>9} {:>7} {:>7} {:>7} {:>7} {:>7} {:>10}",
            "method",
            "precision",
            "recall",
            "F1",
            "FNR%",
            "FPR%",
            "IoU",
            "boundaryF1"
        );
        for r in &results {
            let s = r.counts.scores();
            outln!(
                "{:<8} {:>9.4} {:>7.4} {:>7.4} {:>7.2} {:>7.2} {:>7.4} {:>10.4}",
                r.method.name(),
                s.precision,
                s.recall,
                s.f1,
                100.0 * s.fnr,
                100.0 * s.fpr,
                s.iou,
                r.boundary.f1()
            );
        }
        outln!("report: {}", report_path.display());
    }
    Ok(())
}

/// Privacy renderings of the fused result, over what `segment --privacy` hides: the first
/// person of each frame with something hidden (by track id) filled, the second removed
/// (painted over with the background), alternating after that, as in the paper's Fig. 14;
/// all frames under `privacy/`, a few in the report, and every frame returned for the video.
fn privacy_frames(
    out: &Path,
    pairs: &[FramePaths],
    fused: &MethodResult,
    samples: &[usize],
) -> Result<(Vec<Figure>, Vec<RgbImage>)> {
    let dir = out.join("privacy");
    std::fs::create_dir_all(&dir).context("cannot create the privacy folder")?;
    let bg = read_color(
        &out.join("scene/background/color")
            .join(first_stem(&out.join("scene/background/color"))?),
    )?;
    let mut figs = Vec::new();
    let mut frames = Vec::with_capacity(pairs.len());
    for (i, p) in pairs.iter().enumerate() {
        let mut frame = read_color(&p.color)?;
        let evidence = read_gray(
            &out.join("methods/fused/privacy_evidence")
                .join(format!("{}.png", p.stem)),
        )?;
        // Everything `segment --privacy` hides, each pixel in the mode of the person whose box
        // is nearest (inside a box: distance 0; between overlapping boxes, the nearer centre),
        // so a limb or a colour blob beyond a box is hidden too; with no person, filled.
        let hide = privacy_mask(&evidence, DEFAULT_PRIVACY_MARGIN_PX);
        let mut ordered: Vec<_> = fused.objects[i].1.iter().collect();
        ordered.sort_by_key(|o| o.id);
        // Per hidden pixel, the index of its person in `ordered` (none without people).
        let owner: Vec<Option<usize>> = (hide.enumerate_pixels())
            .map(|(px, py, v)| {
                if v.0[0] == 0 {
                    return None;
                }
                let (fx, fy) = (px as f64 + 0.5, py as f64 + 0.5);
                let nearness = |b: [f64; 4]| {
                    let [x, y, w, h] = b;
                    let dx = (x - fx).max(fx - (x + w)).max(0.0);
                    let dy = (y - fy).max(fy - (y + h)).max(0.0);
                    let (cx, cy) = (x + w / 2.0 - fx, y + h / 2.0 - fy);
                    (dx * dx + dy * dy, cx * cx + cy * cy)
                };
                (ordered.iter().enumerate())
                    .min_by(|a, b| {
                        let (da, db) = (nearness(a.1.bbox), nearness(b.1.bbox));
                        da.0.total_cmp(&db.0).then(da.1.total_cmp(&db.1))
                    })
                    .map(|(k, _)| k)
            })
            .collect();
        // Modes alternate over the people who have something hidden, in id order.
        let mut shown: Vec<usize> = owner.iter().flatten().copied().collect();
        shown.sort_unstable();
        shown.dedup();
        let modes = [PrivacyMode::default(), PrivacyMode::Remove];
        let mut parts = [0, 1].map(|_| GrayImage::new(hide.width(), hide.height()));
        for (j, (v, o)) in hide.as_raw().iter().zip(&owner).enumerate() {
            if *v == 0 {
                continue;
            }
            let rank = o.and_then(|k| shown.binary_search(&k).ok()).unwrap_or(0);
            let (px, py) = (j as u32 % hide.width(), j as u32 / hide.width());
            parts[rank % 2].put_pixel(px, py, image::Luma([255]));
        }
        for (mode, part) in modes.into_iter().zip(&parts) {
            apply_privacy(&mut frame, part, mode, Some(&bg))?;
        }
        let name = format!("{}.png", p.stem);
        write_png(&dir.join(&name), &frame)?;
        if samples.contains(&i) {
            figs.push(Figure {
                caption: format!("frame {}: first person filled, second removed", p.stem),
                src: format!("privacy/{name}"),
            });
        }
        frames.push(frame);
    }
    Ok((figs, frames))
}

fn first_stem(dir: &Path) -> Result<String> {
    let files = crate::sequence::list_frames(dir)?;
    let f = files
        .first()
        .with_context(|| format!("no frames in {}", dir.display()))?;
    Ok(f.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default())
}

/// People of one frame from the sequence's `truth.json` (contract format).
struct TruthPerson {
    id: u64,
    center_m: [f64; 3],
    bbox_color: Option<[f64; 4]>,
}

fn read_truth(seq: &Path) -> Result<std::collections::HashMap<String, Vec<TruthPerson>>> {
    let path = seq.join("truth.json");
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("cannot parse {}", path.display()))?;
    let mut out = std::collections::HashMap::new();
    for f in v["frames"]
        .as_array()
        .map(|a| a.as_slice())
        .unwrap_or_default()
    {
        let stem = f["stem"].as_str().unwrap_or_default().to_string();
        let people = f["people"]
            .as_array()
            .map(|a| a.as_slice())
            .unwrap_or_default()
            .iter()
            .filter_map(|p| {
                let c = p["center_m"].as_array()?;
                let bbox = p["bbox_color"].as_array().and_then(|b| {
                    let v: Vec<f64> = b.iter().filter_map(|x| x.as_f64()).collect();
                    (v.len() == 4).then(|| [v[0], v[1], v[2], v[3]])
                });
                Some(TruthPerson {
                    id: p["id"].as_u64()?,
                    center_m: [
                        c.first()?.as_f64()?,
                        c.get(1)?.as_f64()?,
                        c.get(2)?.as_f64()?,
                    ],
                    bbox_color: bbox,
                })
            })
            .collect();
        out.insert(stem, people);
    }
    Ok(out)
}

fn disparity_series(
    scene: &Scene,
    calib: &Calibration,
    fused: &MethodResult,
    pairs: &[FramePaths],
    seq: &Path,
) -> Result<Vec<Series>> {
    let truth = read_truth(seq)?;
    let colors = ["#c0392b", "#2980b9", "#27ae60", "#8e44ad", "#d35400"];
    let mut ids: Vec<u64> = truth.values().flatten().map(|p| p.id).collect();
    ids.sort_unstable();
    ids.dedup();
    let mut est: Vec<Vec<(f64, f64)>> = vec![Vec::new(); ids.len()];
    let mut tru: Vec<Vec<(f64, f64)>> = vec![Vec::new(); ids.len()];
    for (i, p) in pairs.iter().enumerate() {
        for person in truth.get(&p.stem).map(|v| v.as_slice()).unwrap_or_default() {
            let Some(k) = ids.iter().position(|id| *id == person.id) else {
                continue;
            };
            let Some(b) = person.bbox_color else { continue };
            let c = Point3::new(person.center_m[0], person.center_m[1], person.center_m[2]);
            if let Some(d) = true_disparity(scene, calib, &c) {
                tru[k].push((i as f64, d));
            }
            let best = fused.objects[i]
                .1
                .iter()
                .filter_map(|o| {
                    let d = o.disparity_px?;
                    let ov = overlap(&o.bbox, &b);
                    (ov > 0.0).then_some((ov, d))
                })
                .max_by(|a, b| a.0.total_cmp(&b.0));
            if let Some((_, d)) = best {
                est[k].push((i as f64, d));
            }
        }
    }
    let mut out = Vec::new();
    for (k, id) in ids.iter().enumerate() {
        let color = colors[k % colors.len()];
        out.push(Series {
            name: format!("person {id} d̄"),
            color,
            points: est[k].clone(),
            dashed: false,
        });
        out.push(Series {
            name: format!("person {id} true"),
            color,
            points: tru[k].clone(),
            dashed: true,
        });
    }
    Ok(out)
}

fn overlap(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    let w = (a[0] + a[2]).min(b[0] + b[2]) - a[0].max(b[0]);
    let h = (a[1] + a[3]).min(b[1] + b[3]) - a[1].max(b[1]);
    w.max(0.0) * h.max(0.0)
}
