//! `thermovis segment`: runs the pipeline over a sequence directory, streaming frame by frame
//! (memory stays flat however long the sequence), and writes the contract's outputs.

use crate::commands::check_calib::load_calibration;
use crate::io::{write_atomic, write_png};
use crate::sequence::{list_frames, pair_dirs, read_color, read_thermal, FramePaths, ThermalImage};
use crate::Global;
use anyhow::{bail, Context, Result};
use image::RgbImage;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;
use thermovis::bgs::{CodebookModel, ColorFrame, ThermalFrame, ThermalModel};
use thermovis::fuse::{FrameOutput, Method, Pipeline, PipelineConfig, RigGeometry};
use thermovis::privacy::{apply_privacy, PrivacyMode};

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum MethodArg {
    Fused,
    Color,
    Thermal,
    Warp,
}

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum PrivacyArg {
    Fill,
    Remove,
    Blur,
    Pixelate,
}

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Sequence directory (color/, thermal/, optional background/).
    pub seq: PathBuf,
    /// Calibration file (TOML).
    #[arg(
        long,
        conflicts_with = "registered",
        required_unless_present = "registered"
    )]
    pub calib: Option<PathBuf>,
    /// The two streams are already pixel-aligned (same size).
    #[arg(long)]
    pub registered: bool,
    /// Output folder (must be new or empty unless --force).
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, value_enum, default_value = "fused")]
    pub method: MethodArg,
    /// Also write privacy-rendered colour frames.
    #[arg(long, value_enum)]
    pub privacy: Option<PrivacyArg>,
    /// Frames used to train the background models when the sequence has no background/.
    #[arg(long, default_value_t = 30)]
    pub train_frames: usize,
    /// Skip frames that have no partner in the other camera.
    #[arg(long)]
    pub allow_unpaired: bool,
    /// Write into an existing non-empty output folder.
    #[arg(long)]
    pub force: bool,
    /// Pipeline parameters (TOML with [thermal], [codebook], [fusion]; missing keys keep their
    /// defaults, unknown keys are errors).
    #[arg(long)]
    pub config: Option<PathBuf>,
}

pub fn method(m: MethodArg) -> Method {
    match m {
        MethodArg::Fused => Method::Fused,
        MethodArg::Color => Method::Color,
        MethodArg::Thermal => Method::Thermal,
        MethodArg::Warp => Method::Warp,
    }
}

pub fn privacy_mode(p: PrivacyArg) -> PrivacyMode {
    match p {
        PrivacyArg::Fill => PrivacyMode::default(),
        PrivacyArg::Remove => PrivacyMode::Remove,
        PrivacyArg::Blur => PrivacyMode::Blur { radius: 8 },
        PrivacyArg::Pixelate => PrivacyMode::Pixelate { block: 12 },
    }
}

fn thermal_frame(t: &ThermalImage) -> ThermalFrame<'_> {
    match t {
        ThermalImage::U8(i) => ThermalFrame::U8(i),
        ThermalImage::U16(i) => ThermalFrame::U16(i),
    }
}

/// Refuses an output folder that is an input or is non-empty (unless `force`), then creates it.
pub fn prepare_out(out: &Path, inputs: &[&Path], force: bool) -> Result<()> {
    for input in inputs {
        if let (Ok(a), Ok(b)) = (out.canonicalize(), input.canonicalize()) {
            if a == b || b.starts_with(&a) || a.starts_with(&b) {
                bail!(
                    "refusing to write into {}: it overlaps the input {}",
                    out.display(),
                    input.display()
                );
            }
        }
    }
    if out.exists() {
        if !out.is_dir() {
            bail!("--out {} exists and is not a folder", out.display());
        }
        let non_empty = std::fs::read_dir(out)
            .with_context(|| format!("cannot read {}", out.display()))?
            .next()
            .is_some();
        if non_empty && !force {
            bail!(
                "--out {} is not empty (use --force to write into it)",
                out.display()
            );
        }
    }
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))
}

/// Trained models: from `background/` when present, else from the first frames.
pub fn train_models(
    seq: &Path,
    pairs: &[FramePaths],
    n: usize,
    allow_unpaired: bool,
    config: &PipelineConfig,
) -> Result<(CodebookModel, ThermalModel)> {
    let bg_c = seq.join("background/color");
    let bg_t = seq.join("background/thermal");
    let empty_scene = bg_c.is_dir() && bg_t.is_dir() && !list_frames(&bg_c)?.is_empty();
    let training: Vec<FramePaths> = if empty_scene {
        pair_dirs(&bg_c, &bg_t, allow_unpaired)?
    } else {
        pairs.iter().take(n.max(1)).cloned().collect()
    };
    if training.is_empty() {
        bail!(
            "no frames to train the background models on in {}",
            seq.display()
        );
    }
    let colors: Vec<RgbImage> = training
        .iter()
        .map(|p| read_color(&p.color))
        .collect::<Result<_>>()?;
    let thermals: Vec<ThermalImage> = training
        .iter()
        .map(|p| read_thermal(&p.thermal))
        .collect::<Result<_>>()?;
    let cf: Vec<ColorFrame> = colors.iter().map(ColorFrame::Rgb).collect();
    let tf: Vec<ThermalFrame> = thermals.iter().map(thermal_frame).collect();
    let codebook =
        CodebookModel::train(config.codebook, &cf).context("cannot train the colour model")?;
    // The sequence's own first frames may show people: the median model ignores them where
    // they pass (a mean would take them into the background).
    let thermal = if empty_scene || tf.len() < 3 {
        ThermalModel::train(config.thermal, &tf)
    } else {
        ThermalModel::train_median(config.thermal, &tf)
    }
    .context("cannot train the thermal model")?;
    Ok((codebook, thermal))
}

/// What a run over a sequence produced, for the demo and the summary.
pub struct RunResult {
    pub frames: usize,
    pub seconds: f64,
    /// Per frame: the stem and the objects reported.
    pub objects: Vec<(String, Vec<thermovis::fuse::ObjectReport>)>,
}

/// Geometry for a sequence: from a calibration file, or registered (same-size streams).
pub fn geometry_for(
    seq: &Path,
    pairs: &[FramePaths],
    calib: Option<&Path>,
    registered: bool,
) -> Result<RigGeometry> {
    let first_c = read_color(&pairs[0].color)?;
    let first_t = read_thermal(&pairs[0].thermal)?;
    if registered {
        let (cs, ts) = (first_c.dimensions(), first_t.dimensions());
        if cs != ts {
            bail!(
                "--registered needs frames of one size, but {} is {}x{} and {} is {}x{}",
                pairs[0].color.display(),
                cs.0,
                cs.1,
                pairs[0].thermal.display(),
                ts.0,
                ts.1
            );
        }
        return Ok(RigGeometry::registered([cs.0, cs.1]));
    }
    let path = calib.context("give --calib FILE or --registered")?;
    let calib = load_calibration(path)?;
    let g = RigGeometry::calibrated(&calib)?;
    g.check_sizes(first_c.dimensions(), first_t.dimensions())
        .with_context(|| {
            format!(
                "{} does not fit the frames of {}",
                path.display(),
                seq.display()
            )
        })?;
    Ok(g)
}

/// Options of one pipeline run.
pub struct RunOptions<'a> {
    pub seq: &'a Path,
    pub out: &'a Path,
    pub method: Method,
    pub privacy: Option<PrivacyMode>,
    pub train_frames: usize,
    pub allow_unpaired: bool,
    pub warp:
        Option<thermovis::geom::Homography<thermovis::geom::ThermalPx, thermovis::geom::ColorPx>>,
    pub config: PipelineConfig,
    pub quiet: bool,
}

/// Runs the pipeline over a sequence and writes the contract's outputs into `o.out` (which
/// the caller has prepared).
pub fn run_sequence(
    o: &RunOptions<'_>,
    pairs: &[FramePaths],
    geometry: RigGeometry,
) -> Result<RunResult> {
    let (codebook, thermal) =
        train_models(o.seq, pairs, o.train_frames, o.allow_unpaired, &o.config)?;
    let mut pipeline = Pipeline::new(
        o.config.fusion,
        o.method,
        geometry,
        codebook,
        thermal,
        o.warp,
    )?;
    let dirs = ["mask", "mask_color", "mask_thermal"]
        .into_iter()
        .chain(o.privacy.map(|_| "privacy"))
        .map(|d| {
            let p = o.out.join(d);
            std::fs::create_dir_all(&p)
                .with_context(|| format!("cannot create {}", p.display()))?;
            Ok(p)
        })
        .collect::<Result<Vec<_>>>()?;
    let bar = crate::progress::bar(pairs.len() as u64, o.method.name(), o.quiet);
    let mut tracks = String::new();
    let mut objects = Vec::with_capacity(pairs.len());
    let started = Instant::now();
    for fp in pairs {
        let c = read_color(&fp.color)?;
        let t = read_thermal(&fp.thermal)?;
        let out: FrameOutput = pipeline
            .process(ColorFrame::Rgb(&c), thermal_frame(&t))
            .with_context(|| format!("frame {}", fp.stem))?;
        let name = format!("{}.png", fp.stem);
        for (dir, m) in dirs.iter().zip([&out.mask, &out.color, &out.thermal]) {
            let p = dir.join(&name);
            write_png(&p, m.as_gray())?;
        }
        if let Some(mode) = o.privacy {
            let mut frame = c.clone();
            let bg = pipeline.background_image();
            apply_privacy(&mut frame, out.mask.as_gray(), mode, Some(&bg))?;
            let p = dirs[3].join(&name);
            write_png(&p, &frame)?;
        }
        let line = serde_json::json!({ "stem": fp.stem, "objects": out.objects });
        tracks += &line.to_string();
        tracks.push('\n');
        objects.push((fp.stem.clone(), out.objects));
        bar.inc(1);
    }
    bar.finish_and_clear();
    let seconds = started.elapsed().as_secs_f64();
    write_atomic(&o.out.join("tracks.jsonl"), tracks.as_bytes(), true, &[])?;
    let summary = serde_json::json!({
        "frames": pairs.len(), "seconds": seconds, "fps": pairs.len() as f64 / seconds.max(1e-9),
        "method": o.method.name(),
    });
    write_atomic(
        &o.out.join("summary.json"),
        summary.to_string().as_bytes(),
        true,
        &[],
    )?;
    Ok(RunResult {
        frames: pairs.len(),
        seconds,
        objects,
    })
}

pub fn run(args: Args, global: Global) -> Result<()> {
    if !args.seq.is_dir() {
        bail!("sequence folder {} does not exist", args.seq.display());
    }
    let pairs = pair_dirs(
        &args.seq.join("color"),
        &args.seq.join("thermal"),
        args.allow_unpaired,
    )?;
    if pairs.is_empty() {
        bail!("no frame pairs in {}", args.seq.display());
    }
    let calib = match &args.calib {
        Some(p) if !args.registered => Some(load_calibration(p)?),
        _ => None,
    };
    let geometry = geometry_for(&args.seq, &pairs, args.calib.as_deref(), args.registered)?;
    let method = method(args.method);
    let warp = match (method, &calib) {
        (Method::Warp, Some(c)) => Some(
            c.warp
                .context("the calibration has no [warp] homography for --method warp")?,
        ),
        (Method::Warp, None) => Some(thermovis::geom::Homography::identity()),
        _ => None,
    };
    let config = match &args.config {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("cannot read {}", p.display()))?;
            PipelineConfig::from_toml(&text, &p.display().to_string())?
        }
        None => PipelineConfig::default(),
    };
    prepare_out(&args.out, &[args.seq.as_path()], args.force)?;
    let r = run_sequence(
        &RunOptions {
            seq: &args.seq,
            out: &args.out,
            method,
            privacy: args.privacy.map(privacy_mode),
            train_frames: args.train_frames,
            allow_unpaired: args.allow_unpaired,
            warp,
            config,
            quiet: global.quiet,
        },
        &pairs,
        geometry,
    )?;
    if !global.quiet {
        let mut e = std::io::stderr();
        let _ = writeln!(
            e,
            "segmented {} frames in {:.2} s ({:.1} frames/s); wrote {}",
            r.frames,
            r.seconds,
            r.frames as f64 / r.seconds.max(1e-9),
            args.out.display()
        );
    }
    Ok(())
}
