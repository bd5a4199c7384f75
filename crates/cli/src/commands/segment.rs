//! `thermovis segment`: runs the pipeline over a sequence directory, streaming frame by frame
//! (memory stays flat however long the sequence), and writes the contract's outputs.

use crate::commands::check_calib::load_calibration;
use crate::io::{existing_parent, write_mask_staged, write_png_staged, write_staged};
use crate::sequence::{
    list_frames, pair_dirs, pair_frames, read_color, read_thermal, stem, stream_dirs, FramePaths,
    ThermalImage,
};
use crate::stream::{take_front, DirSource, Frame, FrameFeed, FrameSource, VideoSource};
use crate::video::VideoWriter;
use crate::Global;
use anyhow::{bail, Context, Result};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;
use thermovis::bgs::{CodebookModel, ColorFrame, ThermalFrame, ThermalModel};
use thermovis::eval::mask_overlay;
use thermovis::fuse::{FrameOutput, Method, Pipeline, PipelineConfig, RigGeometry};
use thermovis::privacy::{PrivacyMode, PrivacyShape};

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

#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum PrivacyShapeArg {
    Outline,
    Box,
}

#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    /// Sequence directory (color/ and thermal/, or dataset folder names such as visual/ir,
    /// vi/ir, rgb/lwir; optional background/). Give SEQ, --color-dir with --thermal-dir, or
    /// --color-video with --thermal-video.
    #[arg(required_unless_present_any = ["color_video", "color_dir", "synthetic"])]
    pub seq: Option<PathBuf>,
    /// More sequence directories: each is segmented into OUT/<its folder name>/, one
    /// sequence per worker, --jobs at a time.
    #[arg(conflicts_with_all = ["color_video", "color_dir", "synthetic", "live"])]
    pub more_seqs: Vec<PathBuf>,
    /// Sequences segmented at once with several SEQ (default: the number of cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Colour frame folder, for layouts SEQ does not cover (e.g. LLVIP's visible/test);
    /// needs --thermal-dir. Frames pair by stem or by the last digits of the stem.
    #[arg(long, requires = "thermal_dir", conflicts_with_all = ["seq", "color_video"])]
    pub color_dir: Option<PathBuf>,
    /// Thermal frame folder (with --color-dir).
    #[arg(long, requires = "color_dir")]
    pub thermal_dir: Option<PathBuf>,
    /// Keep only colour frames whose file stem contains this text (both streams in one
    /// folder, e.g. LITIV 2014's `Vis*.jpg` beside `IR*.jpg`: --color-match Vis).
    #[arg(long)]
    pub color_match: Option<String>,
    /// Keep only thermal frames whose file stem contains this text (e.g. --thermal-match IR).
    #[arg(long)]
    pub thermal_match: Option<String>,
    /// Colour video file (any format FFmpeg reads); needs --thermal-video.
    #[arg(long, requires = "thermal_video", conflicts_with = "seq")]
    pub color_video: Option<PathBuf>,
    /// Thermal video file: deep grey (gray16le, ...) is read at 16 bits, anything else by
    /// its luminance.
    #[arg(long, requires = "color_video", conflicts_with = "seq")]
    pub thermal_video: Option<PathBuf>,
    /// For unsynchronised videos: N > 0 skips the first N thermal frames (the thermal
    /// recording started earlier), N < 0 skips the first |N| colour frames.
    #[arg(long, default_value_t = 0, allow_hyphen_values = true)]
    pub frame_offset: i64,
    /// Calibration file (TOML); required unless --registered.
    #[arg(
        long,
        conflicts_with = "registered",
        required_unless_present_any = ["registered", "synthetic"]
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
    /// With --privacy: the hidden region is the mask together with (for the fused and
    /// thermal methods) each object's thermal foreground (a limb colour lost is still warm)
    /// and (fused) any colour blob past the thermal camera's edge that thermal cannot rule
    /// out, its holes (and the short gaps between its pixels along both a row and a column)
    /// filled, grown by this many pixels, since a segmentation's edge is uncertain by a pixel
    /// or two. 0 still fills the holes.
    #[arg(long, default_value_t = thermovis::privacy::DEFAULT_PRIVACY_MARGIN_PX, requires = "privacy")]
    pub privacy_margin: u32,
    /// With --privacy: hide the region --privacy-margin describes (outline), or a box around
    /// each of its parts grown on every side by --privacy-box-grow times the box's height
    /// (box), which also hides what neither camera told from the background (a shoe on a
    /// floor of its colour) at the cost of more background.
    #[arg(long, value_enum, default_value = "outline", requires = "privacy")]
    pub privacy_shape: PrivacyShapeArg,
    /// With --privacy-shape box: the growth, a fraction of each box's height in [0, 1]
    /// [default: 0.2].
    #[arg(long, value_parser = box_growth, requires = "privacy")]
    pub privacy_box_grow: Option<f64>,
    /// Frames used to train the background models when there is no background/ folder
    /// (always, for videos).
    #[arg(long, alias = "background-frames", default_value_t = 30, value_parser = at_least_one)]
    pub train_frames: usize,
    /// Skip frames that have no partner in the other camera.
    #[arg(long)]
    pub allow_unpaired: bool,
    /// Write into an existing non-empty output folder: this run's files replace those of the
    /// same name, and anything else already there (an earlier run's privacy/ folder, say) is
    /// left as it is.
    #[arg(long)]
    pub force: bool,
    /// Pipeline parameters (TOML with [thermal], [codebook], [fusion]; missing keys keep their
    /// defaults, unknown keys are errors).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Override one pipeline parameter, over the --config file: KEY=VALUE with a dotted key
    /// as `thermovis config --default` prints them (e.g. --set fusion.edge_band_px=3).
    /// Repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
    /// Also write OUT/overlay.mp4 (the mask tinted on the colour frames) and, with
    /// --privacy, OUT/privacy.mp4.
    #[arg(long)]
    pub video_out: bool,
    /// Frame rate of the written videos (default: the colour video's, else 25), frames/s
    /// within (0, 1000].
    #[arg(long, value_parser = frame_rate)]
    pub fps: Option<f64>,
    /// Live: a reader keeps only the newest frame pair; when processing falls behind,
    /// pairs are dropped (and counted) instead of queued.
    #[arg(long)]
    pub live: bool,
    /// With --live, deliver pairs at this rate like a camera (default: as fast as they decode),
    /// frames/s within (0, 1000].
    #[arg(long, requires = "live", value_parser = frame_rate)]
    pub live_fps: Option<f64>,
    /// Testing aid: sleep this long after each frame (processing slower than the input).
    #[arg(long, hide = true, default_value_t = 0)]
    pub process_delay_ms: u64,
    /// How frames are read without --live: `auto` (on the processing thread when the process
    /// may use one CPU only, else a decode-ahead thread), `thread` or `inline`.
    #[arg(long, hide = true, value_enum, default_value_t = Reader::Auto)]
    pub reader: Reader,
    /// Flat-memory check: segment N frames of a synthetic scene rendered in memory (the
    /// preset's frames cycled), with its true calibration; nothing is read from disk.
    #[arg(long, conflicts_with_all = ["seq", "color_video"])]
    pub synthetic: Option<usize>,
    /// Preset of --synthetic.
    #[arg(long, default_value = "whiteboard")]
    pub synthetic_preset: String,
    /// With --synthetic: print peak resident memory (VmHWM) every this many frames.
    #[arg(long)]
    pub report_memory_every: Option<usize>,
}

/// A count that must be at least 1.
pub fn at_least_one(s: &str) -> std::result::Result<usize, String> {
    match s.parse::<usize>() {
        Ok(0) => Err("must be at least 1".into()),
        Ok(n) => Ok(n),
        Err(e) => Err(e.to_string()),
    }
}

/// Fastest frame rate `--fps` and `--live-fps` take: beyond any camera's, and FFmpeg's
/// encoders refuse much higher ones.
const MAX_FPS: f64 = 1000.0;

/// A frame rate (frames/s) in (0, [`MAX_FPS`]].
fn frame_rate(s: &str) -> std::result::Result<f64, String> {
    let v = crate::io::parse_number(s)?;
    if !(v > 0.0 && v <= MAX_FPS) {
        return Err(format!("{} frames/s is outside (0, {MAX_FPS}]", s.trim()));
    }
    Ok(v)
}

/// A box growth in [0, 1] (`--privacy-box-grow`).
fn box_growth(s: &str) -> std::result::Result<f64, String> {
    let v = crate::io::parse_number(s)?;
    if !(0.0..=1.0).contains(&v) {
        return Err(format!("{} is outside [0, 1]", s.trim()));
    }
    Ok(v)
}

/// The privacy shape `--privacy-shape` and `--privacy-box-grow` ask for.
pub fn privacy_shape(shape: PrivacyShapeArg, grow: Option<f64>) -> Result<PrivacyShape> {
    Ok(match (shape, grow) {
        (PrivacyShapeArg::Outline, None) => PrivacyShape::Outline,
        (PrivacyShapeArg::Outline, Some(_)) => {
            bail!("--privacy-box-grow is for --privacy-shape box")
        }
        (PrivacyShapeArg::Box, g) => PrivacyShape::Box {
            grow: g.unwrap_or(thermovis::privacy::DEFAULT_PRIVACY_BOX_GROW),
        },
    })
}

/// The pipeline parameters of `--config FILE` (defaults without one), then each `--set`.
pub fn load_config(file: Option<&Path>, overrides: &[String]) -> Result<PipelineConfig> {
    Ok(match file {
        // A zero-byte file is more often a failed write than a wish for the defaults, so it
        // stays an error (as for every text input), one that says how to get the defaults.
        // Only a regular file's size says so: a pipe's is 0 before it is read.
        Some(p) if std::fs::metadata(p).is_ok_and(|m| m.is_file() && m.len() == 0) => bail!(
            "{} is empty (0 bytes); for the defaults leave out --config",
            p.display()
        ),
        Some(p) => PipelineConfig::from_toml_with_overrides(
            &crate::io::read_text(p)?,
            &p.display().to_string(),
            overrides,
        )?,
        None => PipelineConfig::from_toml_with_overrides("", "(defaults)", overrides)?,
    })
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
    check_out(out, inputs, force)?;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))
}

/// Trains the colour and thermal models on `frames`. `empty_scene`: the frames show no one
/// (a background/ folder), else the sequence's own first frames, which may show people.
pub fn train_on(
    frames: &[Frame],
    empty_scene: bool,
    config: &PipelineConfig,
) -> Result<(CodebookModel, ThermalModel)> {
    if frames.is_empty() {
        bail!("no frames to train the background models on");
    }
    let cf: Vec<ColorFrame> = frames.iter().map(|f| ColorFrame::Rgb(&f.color)).collect();
    let tf: Vec<ThermalFrame> = frames.iter().map(|f| thermal_frame(&f.thermal)).collect();
    let codebook =
        CodebookModel::train(config.codebook, &cf).context("cannot train the colour model")?;
    let thermal = ThermalModel::train_for_scene(config.thermal, &tf, empty_scene)
        .context("cannot train the thermal model")?;
    Ok((codebook, thermal))
}

/// The `background/` pairs of a sequence, when it has them.
pub fn background_pairs(seq: &Path, allow_unpaired: bool) -> Result<Option<Vec<FramePaths>>> {
    let bg_c = seq.join("background/color");
    let bg_t = seq.join("background/thermal");
    if bg_c.is_dir() && bg_t.is_dir() && !list_frames(&bg_c)?.is_empty() {
        Ok(Some(pair_dirs(&bg_c, &bg_t, allow_unpaired)?))
    } else {
        Ok(None)
    }
}

fn read_all(pairs: &[FramePaths]) -> Result<Vec<Frame>> {
    let mut src = DirSource::new(pairs.to_vec());
    let mut v = Vec::with_capacity(pairs.len());
    while let Some(f) = src.next_frame()? {
        v.push(f);
    }
    Ok(v)
}

/// The `background/` frames, which must have the sequence's sizes (`first`: its first pair,
/// which `geometry` was made for): the reader checks them against each other, and here the
/// first against the sequence, naming both files (training would name neither).
fn read_background(
    bg: &[FramePaths],
    first: &FramePaths,
    geometry: &RigGeometry,
) -> Result<Vec<Frame>> {
    let frames = read_all(bg)?;
    if let (Some(f), Some(p)) = (frames.first(), bg.first()) {
        let color = [f.color.width(), f.color.height()];
        let (tw, th) = f.thermal.dimensions();
        for (got, want, path, theirs) in [
            (color, geometry.color_size, &p.color, &first.color),
            ([tw, th], geometry.thermal_size, &p.thermal, &first.thermal),
        ] {
            if got != want {
                bail!(
                    "{} is {}x{}, but the sequence's frames ({} and the rest) are {}x{}: \
                     background/ must hold frames of the sequence's size",
                    path.display(),
                    got[0],
                    got[1],
                    theirs.display(),
                    want[0],
                    want[1]
                );
            }
        }
    }
    Ok(frames)
}

/// What a run over a sequence produced, for the demo and the summary.
pub struct RunResult {
    pub frames: usize,
    pub seconds: f64,
    /// Frames the live reader dropped (0 unless live).
    pub dropped: u64,
    /// Per frame: the stem and the objects reported (only with `keep_objects`).
    pub objects: Vec<(String, Vec<thermovis::fuse::ObjectReport>)>,
}

/// Geometry for frames of the given sizes: from a calibration file, or registered.
pub fn geometry_for_sizes(
    what: &str,
    color: ((u32, u32), &str),
    thermal: ((u32, u32), &str),
    calib: Option<&Path>,
    registered: bool,
) -> Result<RigGeometry> {
    let (cs, ts) = (color.0, thermal.0);
    if registered {
        if cs != ts {
            bail!(
                "--registered needs frames of one size, but {} is {}x{} and {} is {}x{}",
                color.1,
                cs.0,
                cs.1,
                thermal.1,
                ts.0,
                ts.1
            );
        }
        return Ok(RigGeometry::registered([cs.0, cs.1]));
    }
    let path = calib.context("give --calib FILE or --registered")?;
    let calib = load_calibration(path)?;
    let g = RigGeometry::calibrated(&calib)?;
    g.check_sizes(cs, ts)
        .with_context(|| format!("{} does not fit the frames of {what}", path.display()))?;
    Ok(g)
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
    geometry_for_sizes(
        &seq.display().to_string(),
        (first_c.dimensions(), &pairs[0].color.display().to_string()),
        (
            first_t.dimensions(),
            &pairs[0].thermal.display().to_string(),
        ),
        calib,
        registered,
    )
}

/// Several sequences, one per worker thread (batch throughput on all cores): each goes to
/// OUT/<folder name>/ exactly as a single run would write it. A failed sequence does not stop
/// the others; the command fails at the end naming every failed one.
fn run_batch(args: Args, global: Global) -> Result<()> {
    let seqs: Vec<PathBuf> = args.seq.iter().chain(&args.more_seqs).cloned().collect();
    let mut names = std::collections::BTreeMap::new();
    for seq in &seqs {
        let name = seq
            .canonicalize()
            .ok()
            .and_then(|p| p.file_name().map(|n| n.to_os_string()))
            .with_context(|| format!("{} is not a sequence folder", seq.display()))?;
        if let Some(other) = names.insert(name.clone(), seq.clone()) {
            bail!(
                "{} and {} have the same folder name; OUT/{} cannot hold both",
                other.display(),
                seq.display(),
                name.to_string_lossy()
            );
        }
    }
    let inputs: Vec<&Path> = seqs.iter().map(|p| p.as_path()).collect();
    check_out(&args.out, &inputs, args.force)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let jobs = args
        .jobs
        .unwrap_or_else(|| {
            std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1)
        })
        .clamp(1, seqs.len());
    let queue = std::sync::Mutex::new(names.into_iter().collect::<Vec<_>>());
    let failures = std::sync::Mutex::new(Vec::new());
    std::thread::scope(|scope| {
        for _ in 0..jobs {
            scope.spawn(|| {
                while let Some((name, seq)) = queue.lock().map(|mut q| q.pop()).ok().flatten() {
                    let one = Args {
                        seq: Some(seq.clone()),
                        more_seqs: Vec::new(),
                        out: args.out.join(&name),
                        ..args.clone()
                    };
                    // Several progress bars would interleave: each worker reports one line.
                    let r = run(one, Global { quiet: true });
                    match &r {
                        Ok(()) if !global.quiet => {
                            eprintln!(
                                "segmented {} into {}",
                                seq.display(),
                                args.out.join(&name).display()
                            )
                        }
                        Ok(()) => {}
                        Err(e) => {
                            if let Ok(mut f) = failures.lock() {
                                f.push(format!("{}: {e:#}", seq.display()));
                            }
                        }
                    }
                }
            });
        }
    });
    let failures = failures.into_inner().unwrap_or_default();
    if !failures.is_empty() {
        bail!(
            "{} of {} sequences failed:\n  {}",
            failures.len(),
            seqs.len(),
            failures.join("\n  ")
        );
    }
    Ok(())
}

/// Options of one pipeline run.
pub struct RunOptions<'a> {
    pub seq: &'a Path,
    pub out: &'a Path,
    pub method: Method,
    pub privacy: Option<PrivacyMode>,
    /// See `--privacy-margin`.
    pub privacy_margin: u32,
    /// See `--privacy-shape`.
    pub privacy_shape: PrivacyShape,
    /// Also write each frame's [`FrameOutput::privacy_evidence`] as `privacy_evidence/<stem>.png`
    /// (the demo renders its per-person privacy frames from them; not a contract output).
    pub write_privacy_evidence: bool,
    pub train_frames: usize,
    pub allow_unpaired: bool,
    pub warp:
        Option<thermovis::geom::Homography<thermovis::geom::ThermalPx, thermovis::geom::ColorPx>>,
    pub config: PipelineConfig,
    pub quiet: bool,
}

/// Where frames are decoded when every frame is processed (not `--live`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum Reader {
    /// `Inline` when the process may run on one CPU only, else `Thread`.
    #[default]
    Auto,
    /// A decode-ahead thread: the next pair is decoded while this one is processed.
    Thread,
    /// On the processing thread, before each pair.
    Inline,
}

impl Reader {
    /// With one CPU a reader thread overlaps nothing, and its switches and the caches it
    /// takes cost: 12 interleaved pairs of `segment` on 300 whiteboard frames under
    /// `taskset -c 0` took 0.79–0.92 s read inline against 0.83–1.03 s with the thread
    /// (median 0.86 against 0.92; inline faster in 11 of the 12).
    fn inline(self) -> bool {
        match self {
            Reader::Inline => true,
            Reader::Thread => false,
            Reader::Auto => std::thread::available_parallelism().is_ok_and(|n| n.get() == 1),
        }
    }
}

/// How frames are delivered and what else is written.
#[derive(Debug, Clone, Default)]
pub struct StreamOptions {
    /// Keep only the newest pair (drop when behind); `live_fps` paces the reader.
    pub live: bool,
    pub live_fps: Option<f64>,
    /// Write overlay.mp4 (and privacy.mp4) at this rate.
    pub video_fps: Option<f64>,
    /// Sleep after each frame (tests: processing slower than the input).
    pub process_delay: std::time::Duration,
    /// Where frames are decoded when not live.
    pub reader: Reader,
    /// Keep every frame's objects in the result (the demo; memory grows with the run).
    pub keep_objects: bool,
    /// Print peak resident memory every this many frames.
    pub report_memory_every: Option<usize>,
}

/// How many of a sequence's `available` frames train the models when it has no background/
/// folder: the `requested` number, at most all of them. Warns (unless `quiet`) when that is
/// half the sequence or more: whoever walks through those frames is then part of what the
/// models learn as background, and the rest of the sequence is short.
fn train_count(requested: usize, available: usize, quiet: bool) -> usize {
    let n = requested.clamp(1, available.max(1));
    if !quiet && 2 * n >= available {
        eprintln!(
            "thermovis: warning: {n} of the {available} frames train the background models \
             (--train-frames {requested}); people in them may be learnt as background. A background/ \
             folder of empty frames, or a smaller --train-frames, avoids it"
        );
    }
    n
}

/// Runs the pipeline over a sequence and writes the contract's outputs into `o.out` (which
/// the caller has prepared).
pub fn run_sequence(
    o: &RunOptions<'_>,
    pairs: &[FramePaths],
    geometry: RigGeometry,
) -> Result<RunResult> {
    if pairs.is_empty() {
        bail!("no frame pairs in {}", o.seq.display());
    }
    let (training, empty_scene) = match background_pairs(o.seq, o.allow_unpaired)? {
        Some(bg) => (read_background(&bg, &pairs[0], &geometry)?, true),
        None => {
            let n = train_count(o.train_frames, pairs.len(), o.quiet);
            (read_all(&pairs[..n])?, false)
        }
    };
    let s = StreamOptions {
        keep_objects: true,
        ..Default::default()
    };
    run_stream(
        o,
        &s,
        Training {
            frames: training,
            empty_scene,
            replay: false,
        },
        Box::new(DirSource::new(pairs.to_vec())),
        geometry,
    )
}

/// Frames the models train on.
pub struct Training {
    pub frames: Vec<Frame>,
    /// The frames show the empty scene.
    pub empty_scene: bool,
    /// The frames are also the stream's first frames (processed before the source's).
    pub replay: bool,
}

/// Peak resident set size of this process, kB (Linux `VmHWM`).
pub fn peak_rss_kb() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    s.lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
}

/// Per-frame outputs: masks as PNG, the tracks line, optional privacy frame and videos.
struct Writer<'a> {
    o: &'a RunOptions<'a>,
    s: &'a StreamOptions,
    dirs: Vec<PathBuf>,
    tracks: std::io::BufWriter<std::fs::File>,
    tracks_path: PathBuf,
    overlay: Option<VideoWriter>,
    privacy_video: Option<VideoWriter>,
    evidence_dir: Option<PathBuf>,
}

impl<'a> Writer<'a> {
    fn new(o: &'a RunOptions<'a>, s: &'a StreamOptions) -> Result<Self> {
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
        let evidence_dir = match o.write_privacy_evidence {
            true => {
                let p = o.out.join("privacy_evidence");
                std::fs::create_dir_all(&p)
                    .with_context(|| format!("cannot create {}", p.display()))?;
                Some(p)
            }
            false => None,
        };
        // Written in place, without a temporary file or a sync: `o.out` is the run's own
        // folder (`segment`'s staging folder, whose contents move into OUT when the run
        // ends; the demo's own output folder). A
        // sync here cost 5 % of a 300-frame run, for ext4 flushes every file written before.
        let tracks_path = o.out.join("tracks.jsonl");
        let f = std::fs::File::create(&tracks_path)
            .with_context(|| format!("cannot write {}", tracks_path.display()))?;
        Ok(Writer {
            o,
            s,
            dirs,
            tracks: std::io::BufWriter::new(f),
            tracks_path,
            overlay: None,
            privacy_video: None,
            evidence_dir,
        })
    }

    fn frame(&mut self, f: &Frame, out: &FrameOutput, pipeline: &Pipeline) -> Result<()> {
        let name = format!("{}.png", f.stem);
        for (dir, m) in self.dirs.iter().zip([&out.mask, &out.color, &out.thermal]) {
            write_mask_staged(&dir.join(&name), m.as_gray())?;
        }
        if let Some(dir) = &self.evidence_dir {
            write_mask_staged(&dir.join(&name), &out.privacy_evidence())?;
        }
        let (w, h) = f.color.dimensions();
        if let Some(fps) = self.s.video_fps {
            if self.overlay.is_none() {
                self.overlay = Some(VideoWriter::create(
                    &self.o.out.join("overlay.mp4"),
                    w,
                    h,
                    fps,
                )?);
            }
            let tinted = mask_overlay(&f.color, out.mask.as_gray(), OVERLAY_TINT)?;
            if let Some(v) = self.overlay.as_mut() {
                v.write(&tinted)?;
            }
        }
        if let Some(mode) = self.o.privacy {
            let mut frame = f.color.clone();
            pipeline.hide_people(
                &mut frame,
                out,
                mode,
                self.o.privacy_margin,
                self.o.privacy_shape,
            )?;
            write_png_staged(&self.dirs[3].join(&name), &frame)?;
            if let Some(fps) = self.s.video_fps {
                if self.privacy_video.is_none() {
                    self.privacy_video = Some(VideoWriter::create(
                        &self.o.out.join("privacy.mp4"),
                        w,
                        h,
                        fps,
                    )?);
                }
                if let Some(v) = self.privacy_video.as_mut() {
                    v.write(&frame)?;
                }
            }
        }
        let line = serde_json::json!({ "stem": f.stem, "objects": out.objects });
        writeln!(self.tracks, "{line}")
            .with_context(|| format!("cannot write {}", self.tracks_path.display()))?;
        Ok(())
    }

    fn finish(mut self) -> Result<()> {
        self.tracks
            .flush()
            .with_context(|| format!("cannot write {}", self.tracks_path.display()))?;
        if let Some(v) = self.overlay.take() {
            v.finish()?;
        }
        if let Some(v) = self.privacy_video.take() {
            v.finish()?;
        }
        Ok(())
    }
}

/// Tint of the mask in overlay.mp4.
const OVERLAY_TINT: [u8; 3] = [255, 60, 40];

/// Runs the pipeline over a stream of frames and writes the contract's outputs into `o.out`.
pub fn run_stream(
    o: &RunOptions<'_>,
    s: &StreamOptions,
    training: Training,
    source: Box<dyn FrameSource>,
    geometry: RigGeometry,
) -> Result<RunResult> {
    let (codebook, thermal) = train_on(&training.frames, training.empty_scene, &o.config)?;
    let mut pipeline = Pipeline::new(
        o.config.fusion,
        o.method,
        geometry,
        codebook,
        thermal,
        o.warp,
    )?;
    // Only the privacy renderings read the support.
    pipeline.set_privacy_support(o.privacy.is_some() || o.write_privacy_evidence);
    let replay: Vec<Frame> = if training.replay {
        training.frames
    } else {
        Vec::new()
    };
    let total = source.remaining().map(|n| n + replay.len()).unwrap_or(0);
    let bar = crate::progress::bar(total as u64, o.method.name(), o.quiet);
    let mut writer = Writer::new(o, s)?;
    let mut objects = Vec::new();
    let mut frames = 0usize;
    let started = Instant::now();
    // One output for the whole stream: each frame's masks reuse the last one's buffers.
    let mut out = FrameOutput::default();
    let mut one = |f: &Frame, pipeline: &mut Pipeline| -> Result<()> {
        if interrupted() {
            bail!("interrupted before frame {}; no outputs were kept", f.stem);
        }
        pipeline
            .process_into(
                ColorFrame::Rgb(&f.color),
                thermal_frame(&f.thermal),
                &mut out,
            )
            .with_context(|| format!("frame {}", f.stem))?;
        writer.frame(f, &out, pipeline)?;
        if s.keep_objects {
            objects.push((f.stem.clone(), std::mem::take(&mut out.objects)));
        }
        frames += 1;
        if let Some(every) = s.report_memory_every.filter(|&e| e > 0) {
            if frames % every == 0 {
                eprintln!(
                    "frames {frames}: peak RSS {} kB",
                    peak_rss_kb().unwrap_or(0)
                );
            }
        }
        if !s.process_delay.is_zero() {
            std::thread::sleep(s.process_delay);
        }
        bar.inc(1);
        Ok(())
    };
    // Decode-ahead starts before the replayed frames are processed; a live reader starts
    // after them (the training frames are never dropped).
    let mut feed: Box<dyn FrameFeed> = if s.live {
        for f in replay {
            one(&f, &mut pipeline)?;
        }
        Box::new(crate::stream::live(source, s.live_fps))
    } else {
        let mut feed: Box<dyn FrameFeed> = if s.reader.inline() {
            Box::new(crate::stream::Inline(source))
        } else {
            Box::new(crate::stream::prefetch(source))
        };
        // Each replayed frame is freed once processed, or handed to the reader to decode into.
        for f in replay {
            one(&f, &mut pipeline)?;
            feed.give_back(f);
        }
        feed
    };
    while let Some(f) = feed.next_frame()? {
        one(&f, &mut pipeline)?;
        feed.give_back(f);
    }
    let dropped = feed.dropped();
    drop(feed);
    bar.finish_and_clear();
    let seconds = started.elapsed().as_secs_f64();
    writer.finish()?;
    let mut summary = serde_json::json!({
        "frames": frames, "seconds": seconds, "fps": frames as f64 / seconds.max(1e-9),
        "method": o.method.name(),
    });
    if s.live {
        summary["live"] = true.into();
        summary["dropped"] = dropped.into();
    }
    if let Some(kb) = peak_rss_kb() {
        summary["peak_rss_kb"] = kb.into();
    }
    write_staged(&o.out.join("summary.json"), summary.to_string().as_bytes())?;
    Ok(RunResult {
        frames,
        seconds,
        dropped,
        objects,
    })
}

/// Moves everything in `stage` into `out` (created if missing), replacing files of the same
/// name, then removes `stage`.
fn commit_stage(stage: &Path, out: &Path) -> Result<()> {
    if !out.exists() {
        return std::fs::rename(stage, out)
            .with_context(|| format!("cannot create {}", out.display()));
    }
    for entry in
        std::fs::read_dir(stage).with_context(|| format!("cannot read {}", stage.display()))?
    {
        let entry = entry.with_context(|| format!("cannot read {}", stage.display()))?;
        let dest = out.join(entry.file_name());
        if entry.path().is_dir() && dest.is_dir() {
            commit_stage(&entry.path(), &dest)?;
        } else {
            std::fs::rename(entry.path(), &dest)
                .with_context(|| format!("cannot write {}", dest.display()))?;
        }
    }
    std::fs::remove_dir_all(stage).with_context(|| format!("cannot remove {}", stage.display()))
}

/// Set by the first Ctrl-C or termination signal once [`watch_interrupts`] runs.
static INTERRUPTED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

fn interrupted() -> bool {
    INTERRUPTED.load(std::sync::atomic::Ordering::Relaxed)
}

/// Whether a Ctrl-C came, waiting a little for the handler's thread when `video`: a signal
/// to the group ends FFprobe at once, and its failure can reach the main thread before the
/// handler has set the flag (seen under load), which would misreport the Ctrl-C as an
/// unreadable video.
fn interrupted_by_now(video: bool) -> bool {
    let started = Instant::now();
    while !interrupted() && video && started.elapsed() < std::time::Duration::from_millis(300) {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    interrupted()
}

/// From now on, Ctrl-C (SIGINT) or SIGTERM stops a run before its next frame, and the run's
/// error path removes its staging folder; a second signal exits at once (130).
fn watch_interrupts() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = ctrlc::set_handler(|| {
            if INTERRUPTED.swap(true, std::sync::atomic::Ordering::Relaxed) {
                // A forced exit skips the drops that end FFmpeg: end it here.
                crate::video::kill_children();
                std::process::exit(130);
            }
        });
    });
}

/// A staging folder beside `out`: the run writes there and is moved into `out` only when it
/// succeeds, so a failed or interrupted run leaves no outputs behind. Staging folders that
/// earlier runs left beside `out` when they were killed outright (their process is gone and
/// nothing has written to them for ten minutes) are removed first.
fn stage_for(out: &Path) -> Result<PathBuf> {
    let name = out
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    let parent = existing_parent(out)?;
    let prefix = format!(".{name}.partial-");
    remove_dead_stages(&parent, &prefix);
    let stage = parent.join(format!("{prefix}{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&stage);
    std::fs::create_dir(&stage).with_context(|| format!("cannot create {}", stage.display()))?;
    Ok(stage)
}

/// A staging folder untouched this long, whose process is not running here, is a killed
/// run's (a live run, even one in another PID namespace or on another host sharing the
/// folder, adds files to it every frame).
const DEAD_STAGE_AGE: std::time::Duration = std::time::Duration::from_secs(600);

/// The newest modification time of `dir` and the folders directly in it.
fn newest_mtime(dir: &Path) -> Option<std::time::SystemTime> {
    let own = std::fs::metadata(dir).and_then(|m| m.modified()).ok();
    let subs = std::fs::read_dir(dir).ok()?.flatten().filter_map(|e| {
        let m = e.metadata().ok()?;
        m.is_dir().then(|| m.modified().ok()).flatten()
    });
    own.into_iter().chain(subs).max()
}

/// Removes `dir`'s folders named `prefix` + a process id whose process no longer runs here
/// (Linux: no `/proc/<pid>`; elsewhere nothing is removed) and which nothing has written to
/// for [`DEAD_STAGE_AGE`].
fn remove_dead_stages(dir: &Path, prefix: &str) {
    if !Path::new("/proc/self").exists() {
        return;
    }
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let Some(pid) = name
            .strip_prefix(prefix)
            .and_then(|p| p.parse::<u32>().ok())
        else {
            continue;
        };
        let idle = newest_mtime(&e.path())
            .and_then(|t| t.elapsed().ok())
            .is_some_and(|age| age >= DEAD_STAGE_AGE);
        if pid != std::process::id() && idle && !Path::new(&format!("/proc/{pid}")).exists() {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
}

/// Refuses an output folder that is an input, is not a folder, or is non-empty (unless
/// `force`). Creates nothing.
pub fn check_out(out: &Path, inputs: &[&Path], force: bool) -> Result<()> {
    check_overlap(out, inputs)?;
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
    Ok(())
}

/// Refuses an output folder inside an input or holding one (paths resolved, also where the
/// output does not exist yet).
fn check_overlap(out: &Path, inputs: &[&Path]) -> Result<()> {
    let a = crate::io::resolve(out);
    for input in inputs {
        let b = crate::io::resolve(input);
        if a.starts_with(&b) || b.starts_with(&a) {
            bail!(
                "refusing to write into {}: it overlaps the input {}",
                out.display(),
                input.display()
            );
        }
    }
    Ok(())
}

/// A synthetic scene's frames rendered in memory and cycled (`--synthetic N`).
struct Synthetic {
    renderer: thermovis_sim::scene::Renderer<'static>,
    scene_frames: usize,
    cache: Vec<Frame>,
    n: usize,
    next: usize,
}

fn sim_frame(f: thermovis_sim::scene::RenderedFrame, stem: String) -> Frame {
    Frame {
        stem,
        color: f.color,
        thermal: match f.thermal {
            thermovis_sim::scene::ThermalImage::Eight(i) => ThermalImage::U8(i),
            thermovis_sim::scene::ThermalImage::Sixteen(i) => ThermalImage::U16(i),
        },
    }
}

impl FrameSource for Synthetic {
    fn next_frame(&mut self) -> Result<Option<Frame>> {
        if self.next == self.n {
            return Ok(None);
        }
        let i = self.next;
        self.next += 1;
        let k = i % self.scene_frames.max(1);
        if k == self.cache.len() {
            let f = self.renderer.render_frame(k);
            self.cache.push(sim_frame(f, String::new()));
        }
        let c = &self.cache[k];
        Ok(Some(Frame {
            stem: format!("{i:06}"),
            color: c.color.clone(),
            thermal: c.thermal.clone(),
        }))
    }
    fn remaining(&self) -> Option<usize> {
        Some(self.n - self.next)
    }
}

/// The input, opened: frames for training, the stream, and the geometry.
struct Input {
    what: PathBuf,
    training: Training,
    source: Box<dyn FrameSource>,
    geometry: RigGeometry,
    fps: Option<f64>,
}

fn open_input(args: &Args, global: Global) -> Result<Input> {
    if let Some(n) = args.synthetic {
        let scene: &'static thermovis_sim::scene::Scene = Box::leak(Box::new(
            thermovis_sim::scene::preset(&args.synthetic_preset, 1, None)?,
        ));
        let calib = thermovis_sim::true_calib::true_calibration(&scene.rig, (1.0, 14.0), 3.0, 1)?;
        let renderer = scene.renderer();
        let training: Vec<Frame> = (0..scene.background_frames)
            .map(|i| sim_frame(renderer.render_background(i), String::new()))
            .collect();
        return Ok(Input {
            what: PathBuf::from(format!("synthetic:{}", args.synthetic_preset)),
            training: Training {
                frames: training,
                empty_scene: true,
                replay: false,
            },
            source: Box::new(Synthetic {
                renderer,
                scene_frames: scene.frames,
                cache: Vec::new(),
                n,
                next: 0,
            }),
            geometry: RigGeometry::calibrated(&calib)?,
            fps: Some(scene.fps),
        });
    }
    if let (Some(cv), Some(tv)) = (&args.color_video, &args.thermal_video) {
        let mut source = VideoSource::open(cv, tv, args.frame_offset)?;
        let fps = source.fps();
        let what = PathBuf::from(format!("{} + {}", cv.display(), tv.display()));
        let front = take_front(&mut source, args.train_frames, &what)?;
        // A video's length is known once it ends: here, when it ends among the training
        // frames, which then are all of it (warned of as for a folder).
        if front.len() < args.train_frames {
            train_count(args.train_frames, front.len(), global.quiet);
        }
        let geometry = geometry_for_sizes(
            &what.display().to_string(),
            (front[0].color.dimensions(), &cv.display().to_string()),
            (front[0].thermal.dimensions(), &tv.display().to_string()),
            args.calib.as_deref(),
            args.registered,
        )?;
        return Ok(Input {
            what,
            training: Training {
                frames: front,
                empty_scene: false,
                replay: true,
            },
            source: Box::new(source),
            geometry,
            fps,
        });
    }
    let (seq, cdir, tdir) = match (&args.color_dir, &args.thermal_dir, args.seq.as_deref()) {
        (Some(c), Some(t), _) => (c.as_path(), c.clone(), t.clone()),
        (_, _, Some(seq)) => {
            if !seq.is_dir() {
                bail!("sequence folder {} does not exist", seq.display());
            }
            let (c, t) = stream_dirs(seq)?;
            (seq, c, t)
        }
        _ => bail!("give a sequence folder SEQ, --color-dir with --thermal-dir, or --color-video with --thermal-video"),
    };
    // The stream folders as resolved (a SEQ's color/ may link to a dataset's folder).
    check_overlap(&args.out, &[cdir.as_path(), tdir.as_path()])?;
    if crate::io::resolve(&cdir) == crate::io::resolve(&tdir)
        && (args.color_match.is_none() || args.thermal_match.is_none())
    {
        bail!(
            "the colour and thermal frames are both read from {}: give --color-match and \
             --thermal-match to tell the two streams apart (e.g. --color-match Vis --thermal-match IR)",
            cdir.display()
        );
    }
    let pairs = if args.color_match.is_some() || args.thermal_match.is_some() {
        let pick = |dir: &Path, m: &Option<String>| -> Result<Vec<PathBuf>> {
            let v: Vec<PathBuf> = list_frames(dir)?
                .into_iter()
                .filter(|p| m.as_ref().is_none_or(|m| stem(p).contains(m.as_str())))
                .collect();
            if v.is_empty() {
                bail!(
                    "no frames in {}{}",
                    dir.display(),
                    m.as_ref()
                        .map(|m| format!(" whose name contains '{m}'"))
                        .unwrap_or_default()
                );
            }
            Ok(v)
        };
        let (colour, thermal) = (
            pick(&cdir, &args.color_match)?,
            pick(&tdir, &args.thermal_match)?,
        );
        if let Some(both) = colour.iter().find(|p| thermal.contains(p)) {
            bail!(
                "{} is picked for both streams: --color-match and --thermal-match must pick \
                 different frames",
                both.display()
            );
        }
        pair_frames(&colour, &thermal, args.allow_unpaired)?
    } else {
        pair_dirs(&cdir, &tdir, args.allow_unpaired)?
    };
    if pairs.is_empty() {
        bail!("no frame pairs in {}", seq.display());
    }
    let geometry = geometry_for(seq, &pairs, args.calib.as_deref(), args.registered)?;
    let (training, source): (Training, Box<dyn FrameSource>) =
        match background_pairs(seq, args.allow_unpaired)? {
            Some(bg) => (
                Training {
                    frames: read_background(&bg, &pairs[0], &geometry)?,
                    empty_scene: true,
                    replay: false,
                },
                Box::new(DirSource::new(pairs)),
            ),
            None => {
                let n = train_count(args.train_frames, pairs.len(), global.quiet);
                let rest = pairs[n..].to_vec();
                (
                    Training {
                        frames: read_all(&pairs[..n])?,
                        empty_scene: false,
                        replay: true,
                    },
                    Box::new(DirSource::new(rest)),
                )
            }
        };
    Ok(Input {
        what: seq.to_path_buf(),
        training,
        source,
        geometry,
        fps: None,
    })
}

pub fn run(args: Args, global: Global) -> Result<()> {
    // Before any batch job starts: each would refuse the same options alike.
    let privacy_shape = privacy_shape(args.privacy_shape, args.privacy_box_grow)?;
    if !args.more_seqs.is_empty() {
        return run_batch(args, global);
    }
    if args.frame_offset != 0 && args.color_video.is_none() {
        bail!("--frame-offset applies to --color-video/--thermal-video only");
    }
    let method = method(args.method);
    let calib = match &args.calib {
        Some(p) if !args.registered => Some(load_calibration(p)?),
        _ => None,
    };
    let warp = match (method, &calib) {
        (Method::Warp, Some(c)) => Some(
            c.warp
                .context("the calibration has no [warp] homography for --method warp")?,
        ),
        (Method::Warp, None) => Some(thermovis::geom::Homography::identity()),
        _ => None,
    };
    let config = load_config(args.config.as_deref(), &args.overrides)?;
    let inputs: Vec<&Path> = [
        args.seq.as_deref(),
        args.color_dir.as_deref(),
        args.thermal_dir.as_deref(),
        args.color_video.as_deref(),
        args.thermal_video.as_deref(),
    ]
    .into_iter()
    .flatten()
    .collect();
    check_out(&args.out, &inputs, args.force)?;
    // Before the inputs open: FFmpeg readers run in process groups of their own, so a
    // Ctrl-C while the training frames are read must reach a handler that can end them.
    watch_interrupts();
    // A Ctrl-C while FFprobe runs (in the terminal's group) ends it too: say what happened.
    let input = match open_input(&args, global) {
        Err(e) if interrupted_by_now(args.color_video.is_some()) => {
            bail!("interrupted while opening the inputs ({e:#})")
        }
        r => r?,
    };
    if interrupted() {
        bail!("interrupted while reading the training frames; nothing was written");
    }
    let stage = stage_for(&args.out)?;
    let seq_dir = args.seq.clone().unwrap_or_default();
    let o = RunOptions {
        seq: &seq_dir,
        out: &stage,
        method,
        privacy: args.privacy.map(privacy_mode),
        privacy_margin: args.privacy_margin,
        privacy_shape,
        write_privacy_evidence: false,
        train_frames: args.train_frames,
        allow_unpaired: args.allow_unpaired,
        warp,
        config,
        quiet: global.quiet,
    };
    let s = StreamOptions {
        live: args.live,
        live_fps: args.live_fps,
        video_fps: args
            .video_out
            .then(|| args.fps.or(input.fps).unwrap_or(25.0)),
        process_delay: std::time::Duration::from_millis(args.process_delay_ms),
        reader: args.reader,
        keep_objects: false,
        report_memory_every: args.report_memory_every,
    };
    let what = input.what.clone();
    let result = run_stream(&o, &s, input.training, input.source, input.geometry)
        .with_context(|| format!("segmenting {}", what.display()))
        .and_then(|r| commit_stage(&stage, &args.out).map(|_| r));
    let r = match result {
        Ok(r) => r,
        Err(e) => {
            let _ = std::fs::remove_dir_all(&stage);
            return Err(e);
        }
    };
    if !global.quiet {
        let mut e = std::io::stderr();
        let _ = writeln!(
            e,
            "segmented {} frames in {:.2} s ({:.1} frames/s){}; wrote {}",
            r.frames,
            r.seconds,
            r.frames as f64 / r.seconds.max(1e-9),
            if args.live {
                format!("; live: dropped {} frame(s)", r.dropped)
            } else {
                String::new()
            },
            args.out.display()
        );
    }
    if args.live && global.quiet {
        // The drop count matters even when quiet: it is the run's one caveat.
        eprintln!("dropped {} frame(s)", r.dropped);
    }
    Ok(())
}
