//! `thermovis bench`: per-stage and whole-pipeline throughput on a synthetic scene (frames
//! rendered in memory first, so decoding is excluded), at 320×240 and 640×480, on one thread
//! and with one pipeline per core; also the process's peak resident memory. The criterion
//! benches in `crates/core/benches` measure the same stages in isolation.

use crate::Global;
use anyhow::{Context, Result};
use std::time::Instant;
use thermovis::bgs::ColorFrame;
use thermovis::fuse::{FrameOutput, Method, Pipeline, PipelineConfig, RigGeometry};
use thermovis::privacy::{PrivacyMode, DEFAULT_PRIVACY_MARGIN_PX};
use thermovis_sim::scene::{preset, train_models, RenderedFrame};
use thermovis_sim::true_calib::true_calibration;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
    /// Scene preset to render.
    #[arg(long, default_value = "whiteboard")]
    preset: String,
    /// Frames per measurement (the scene's frames are cycled).
    #[arg(long, default_value_t = 300, value_parser = crate::commands::segment::at_least_one)]
    frames: usize,
    /// Colour sizes to measure, as scales of the preset's 320x240 (1 = 320x240, 2 = 640x480),
    /// each within [0.25, 4].
    #[arg(long, value_delimiter = ',', default_values_t = [1.0, 2.0], value_parser = scale)]
    scales: Vec<f64>,
    /// Skip the all-threads measurement.
    #[arg(long)]
    one_thread: bool,
    /// Measure the one-thread run this many times (a fresh pipeline each time) and report
    /// each stage's best and median: on a shared or throttled machine, where one run's
    /// figures can move by a third, the best run is the least disturbed.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    repeat: u32,
    /// Pipeline parameters, as `segment --config` reads them (the models are trained with
    /// its [thermal] and [codebook] sections).
    #[arg(long)]
    config: Option<std::path::PathBuf>,
    /// Override one pipeline parameter, as `segment --set` does (e.g. --set fusion.ring_px=0
    /// to measure what a rule costs). Repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    overrides: Vec<String>,
}

/// Smallest and largest `--scales`: below, the rendered scene's people are a few pixels and
/// its calibration degenerates; above, the frames held in memory pass a few GiB (2.5 GiB at 4).
const SCALES: std::ops::RangeInclusive<f64> = 0.25..=4.0;

fn scale(s: &str) -> Result<f64, String> {
    let v = crate::io::parse_number(s)?;
    if !SCALES.contains(&v) {
        return Err(format!(
            "{} is outside [{}, {}] (1 = 320x240)",
            s.trim(),
            SCALES.start(),
            SCALES.end()
        ));
    }
    Ok(v)
}

struct Scene {
    geometry: RigGeometry,
    background: Vec<RenderedFrame>,
    frames: Vec<RenderedFrame>,
    size: [u32; 2],
}

fn render(name: &str, scale: f64) -> Result<Scene> {
    let mut scene = preset(name, 1, Some(60))?;
    if scale != 1.0 {
        scene.rig = scene.rig.scaled(scale)?;
    }
    let calib = true_calibration(&scene.rig, (1.0, 14.0), 3.0, 1)?;
    let r = scene.renderer();
    Ok(Scene {
        geometry: RigGeometry::calibrated(&calib)?,
        background: (0..scene.background_frames)
            .map(|i| r.render_background(i))
            .collect(),
        frames: (0..scene.frames).map(|i| r.render_frame(i)).collect(),
        size: scene.rig.color_size,
    })
}

fn pipeline(s: &Scene, cfg: &PipelineConfig) -> Result<Pipeline> {
    let (cb, th) = train_models(&s.background, &cfg.codebook, &cfg.thermal)?;
    Ok(Pipeline::new(
        cfg.fusion,
        Method::Fused,
        s.geometry.clone(),
        cb,
        th,
        None,
    )?)
}

/// Frames per second of each stage and of the whole pipeline on one thread.
fn one_thread(
    s: &Scene,
    cfg: &PipelineConfig,
    n: usize,
) -> Result<serde_json::Map<String, serde_json::Value>> {
    let mut p = pipeline(s, cfg)?;
    let mut privacy = std::time::Duration::ZERO;
    // Resident memory after a tenth of the run and at its end: a streaming pipeline stays
    // flat however many frames it has seen.
    let mut rss_early = None;
    // As `segment` streams: one output, its buffers reused frame after frame.
    let mut out = FrameOutput::default();
    let started = Instant::now();
    for i in 0..n {
        if i == n / 10 {
            rss_early = rss_mib("VmRSS:");
        }
        let f = &s.frames[i % s.frames.len()];
        p.process_into(ColorFrame::Rgb(&f.color), f.thermal.as_frame(), &mut out)?;
        let t = Instant::now();
        let mut frame = f.color.clone();
        p.hide_people(
            &mut frame,
            &out,
            PrivacyMode::default(),
            DEFAULT_PRIVACY_MARGIN_PX,
            Default::default(),
        )?;
        privacy += t.elapsed();
    }
    let total = started.elapsed() - privacy;
    let st = p.stage_times();
    let fps = |d: std::time::Duration| n as f64 / d.as_secs_f64().max(1e-12);
    let mut m = serde_json::Map::new();
    for (k, d) in [
        ("thermal", st.thermal),
        ("codebook", st.codebook),
        ("blobs", st.blobs),
        ("registration", st.registration),
        ("joint", st.joint + st.tier2),
        ("privacy", privacy),
        ("pipeline", total),
    ] {
        m.insert(k.into(), serde_json::json!(fps(d)));
    }
    m.insert(
        "rss_mib".into(),
        serde_json::json!({"after_tenth": rss_early, "at_end": rss_mib("VmRSS:"), "frames": n}),
    );
    Ok(m)
}

/// Per stage, the best and the median frames per second over the runs (for an even count, the
/// lower of the two middle runs: a figure that was measured).
fn best_and_median(
    runs: &[serde_json::Map<String, serde_json::Value>],
) -> (
    serde_json::Map<String, serde_json::Value>,
    serde_json::Map<String, serde_json::Value>,
) {
    let (mut best, mut median) = (serde_json::Map::new(), serde_json::Map::new());
    let Some(first) = runs.first() else {
        return (best, median);
    };
    for k in first.keys() {
        let mut v: Vec<f64> = runs.iter().filter_map(|r| r.get(k)?.as_f64()).collect();
        v.sort_by(f64::total_cmp);
        if let (Some(&b), Some(&m)) = (v.last(), v.get((v.len().max(1) - 1) / 2)) {
            best.insert(k.clone(), serde_json::json!(b));
            median.insert(k.clone(), serde_json::json!(m));
        }
    }
    (best, median)
}

/// Aggregate frames per second with one pipeline per core, each over its own copy of the run.
fn all_threads(s: &Scene, cfg: &PipelineConfig, n: usize) -> Result<(usize, f64)> {
    let threads = std::thread::available_parallelism()
        .map(|v| v.get())
        .unwrap_or(1);
    let started = Instant::now();
    std::thread::scope(|scope| -> Result<()> {
        let handles: Vec<_> = (0..threads)
            .map(|_| {
                scope.spawn(|| -> Result<()> {
                    let mut p = pipeline(s, cfg)?;
                    let mut out = FrameOutput::default();
                    for i in 0..n {
                        let f = &s.frames[i % s.frames.len()];
                        p.process_into(ColorFrame::Rgb(&f.color), f.thermal.as_frame(), &mut out)?;
                    }
                    Ok(())
                })
            })
            .collect();
        for h in handles {
            h.join()
                .map_err(|_| anyhow::anyhow!("a bench thread panicked"))??;
        }
        Ok(())
    })?;
    Ok((
        threads,
        (threads * n) as f64 / started.elapsed().as_secs_f64(),
    ))
}

/// Peak resident set size of this process, MiB (Linux; `None` elsewhere).
pub fn peak_rss_mib() -> Option<f64> {
    rss_mib("VmHWM:")
}

/// A memory line of /proc/self/status (`VmHWM:` peak, `VmRSS:` current), MiB.
fn rss_mib(key: &str) -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with(key))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

pub fn run(args: Args, global: Global) -> Result<()> {
    let cfg = super::segment::load_config(args.config.as_deref(), &args.overrides)?;
    let mut sizes = Vec::new();
    for &scale in &args.scales {
        if !global.quiet && !args.json {
            eprintln!("rendering '{}' at scale {scale}...", args.preset);
        }
        let s = render(&args.preset, scale)
            .with_context(|| format!("cannot render '{}'", args.preset))?;
        let mut runs = Vec::new();
        for _ in 0..args.repeat {
            runs.push(one_thread(&s, &cfg, args.frames)?);
        }
        // Resident memory as the last run saw it.
        let mut rss = None;
        for r in &mut runs {
            rss = r.remove("rss_mib");
        }
        let (fps, median) = best_and_median(&runs);
        // `None` (JSON null) when skipped, not a NaN that reads as a failed measurement.
        let (threads, all) = if args.one_thread {
            (1, None)
        } else {
            let (t, fps) = all_threads(&s, &cfg, args.frames)?;
            (t, Some(fps))
        };
        let mut size = serde_json::json!({
            "width": s.size[0], "height": s.size[1], "fps": fps, "rss_mib": rss,
            "all_threads": {"threads": threads, "pipeline_fps": all},
        });
        if args.repeat > 1 {
            size["fps_median"] = serde_json::Value::Object(median);
            size["repeat"] = serde_json::json!(args.repeat);
        }
        sizes.push(size);
    }
    let rss = peak_rss_mib();
    if args.json {
        let mut top = sizes[0].as_object().cloned().unwrap_or_default();
        top.insert("sizes".into(), serde_json::Value::Array(sizes.clone()));
        top.insert("peak_rss_mib".into(), serde_json::json!(rss));
        outln!("{}", serde_json::Value::Object(top));
    } else {
        let of_runs = if args.repeat > 1 {
            format!(", best (median) of {} runs", args.repeat)
        } else {
            String::new()
        };
        outln!(
            "frames/s, one thread (decode excluded){of_runs}; preset '{}'",
            args.preset
        );
        for s in &sizes {
            let fps = &s["fps"];
            outln!("{}x{}:", s["width"], s["height"]);
            for k in [
                "thermal",
                "codebook",
                "blobs",
                "registration",
                "joint",
                "privacy",
                "pipeline",
            ] {
                let best = fps[k].as_f64().unwrap_or(f64::NAN);
                match s["fps_median"][k].as_f64() {
                    Some(m) => outln!("  {k:<13} {best:>10.0} ({m:.0})"),
                    None => outln!("  {k:<13} {best:>10.0}"),
                }
            }
            let rss = &s["rss_mib"];
            outln!(
                "  resident memory {:.1} MiB after {} frames, {:.1} MiB after {}",
                rss["after_tenth"].as_f64().unwrap_or(f64::NAN),
                args.frames / 10,
                rss["at_end"].as_f64().unwrap_or(f64::NAN),
                args.frames
            );
            match s["all_threads"]["pipeline_fps"].as_f64() {
                Some(all) => outln!(
                    "  pipeline on {} threads (one pipeline each): {all:.0}",
                    s["all_threads"]["threads"]
                ),
                None => outln!("  pipeline on all threads: not measured (--one-thread)"),
            }
        }
        if let Some(r) = rss {
            outln!("peak RSS {r:.1} MiB");
        }
    }
    Ok(())
}
