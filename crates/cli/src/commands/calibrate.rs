//! `thermovis calibrate`: a calibration file from correspondences (paper §4), written
//! atomically; nothing is written when calibration fails.

use crate::io::{check_output_file, parse_size, read_points_csv, write_atomic};
use crate::sequence::{pair_dirs, read_color, read_thermal, ThermalImage};
use crate::Global;
use anyhow::{bail, Context, Result};
use std::path::Path;
use std::path::PathBuf;
use thermovis::calib::chessboard::{detect_chessboard, pair_corners, ChessboardConfig, Luminance};
use thermovis::calib::disc::{
    correspondence, detect_thermal_disc_u16, detect_thermal_disc_u8, ThermalDiscConfig,
};
use thermovis::calib::hue::{detect_color_disc, learn_target_hue, ColorDiscConfig};
use thermovis::calib::{calibrate_points, Calibration, PointCalibrationConfig};
use thermovis::geom::{ColorXRow, Correspondence};

/// Frames from the start of a target video used to learn the disc's hue.
const HUE_LEARNING_FRAMES: usize = 12;
/// Fewest target positions accepted for a calibration.
const MIN_POSITIONS: usize = 12;
/// The target positions must span at least this fraction of each image's width and height.
const MIN_SPREAD: f64 = 0.3;

/// The calibration target of a video.
#[derive(Debug, Clone, PartialEq)]
pub enum Target {
    /// The paper's heated coloured disc; its hue in degrees, or learned from the video.
    Disc { hue: Option<f64> },
    /// A heated chessboard with `cols` x `rows` inner corners.
    Chessboard { cols: usize, rows: usize },
}

impl std::str::FromStr for Target {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        let (kind, arg) = match s.split_once(':') {
            Some((k, a)) => (k, Some(a)),
            None => (s, None),
        };
        match (kind, arg) {
            ("disc", None) => Ok(Target::Disc { hue: None }),
            ("disc", Some(h)) => {
                let hue: f64 = h
                    .parse()
                    .map_err(|_| format!("disc hue '{h}' is not a number of degrees"))?;
                if !(0.0..360.0).contains(&hue) {
                    return Err(format!("disc hue {hue} must be in [0, 360) degrees"));
                }
                Ok(Target::Disc { hue: Some(hue) })
            }
            ("chessboard", Some(g)) => {
                let [c, r] =
                    crate::io::parse_size(g).map_err(|e| format!("chessboard size: {e}"))?;
                if c < 2 || r < 2 {
                    return Err(format!(
                        "chessboard needs at least 2x2 inner corners, got {c}x{r}"
                    ));
                }
                Ok(Target::Chessboard {
                    cols: c as usize,
                    rows: r as usize,
                })
            }
            ("chessboard", None) => Err("give the inner corners, e.g. chessboard:4x6".into()),
            _ => Err(format!(
                "unknown target '{s}' (disc, disc:HUE or chessboard:COLSxROWS)"
            )),
        }
    }
}

/// What a target video gave.
#[derive(Debug, Clone, Default)]
pub struct VideoReport {
    /// Frames that gave correspondences.
    pub used: usize,
    /// Frames that gave none, with the reason.
    pub rejected: Vec<(String, String)>,
    /// The disc hue used, degrees.
    pub hue_deg: Option<f64>,
}

/// Correspondences found in a target video, with the frame sizes and the per-frame report.
pub struct VideoPoints {
    pub points: Vec<Correspondence>,
    pub color_size: [u32; 2],
    pub thermal_size: [u32; 2],
    pub report: VideoReport,
}

/// Correspondences from a target video: one per frame for the disc, one per corner for a
/// chessboard; every frame without one is reported with its reason.
pub fn video_correspondences(
    color_dir: &Path,
    thermal_dir: &Path,
    target: &Target,
    quiet: bool,
) -> Result<VideoPoints> {
    let bar = crate::progress::bar(0, "target", quiet);
    let pairs = pair_dirs(color_dir, thermal_dir, false)?;
    let first_c = read_color(&pairs[0].color)?;
    let first_t = read_thermal(&pairs[0].thermal)?;
    let color_size = [first_c.width(), first_c.height()];
    let (tw, th) = first_t.dimensions();
    let thermal_size = [tw, th];
    let mut report = VideoReport::default();
    let mut points = Vec::new();
    match target {
        Target::Disc { hue } => {
            let mut ccfg = ColorDiscConfig::default();
            let hue = match hue {
                Some(h) => *h,
                None => {
                    let frames: Vec<image::RgbImage> = pairs
                        .iter()
                        .take(HUE_LEARNING_FRAMES)
                        .map(|p| read_color(&p.color))
                        .collect::<Result<_>>()?;
                    let refs: Vec<&image::RgbImage> = frames.iter().collect();
                    learn_target_hue(&refs, 5, &ccfg)
                        .with_context(|| {
                            format!(
                                "cannot find the disc's hue in the first frames of {}",
                                color_dir.display()
                            )
                        })?
                        .0
                }
            };
            ccfg.target_hue_deg = Some(hue);
            report.hue_deg = Some(hue);
            let tcfg = ThermalDiscConfig::default();
            bar.set_length(pairs.len() as u64);
            for p in &pairs {
                bar.inc(1);
                let c = read_color(&p.color)?;
                if [c.width(), c.height()] != color_size {
                    bail!(
                        "{} is {}x{}, the other colour frames {}x{}",
                        p.color.display(),
                        c.width(),
                        c.height(),
                        color_size[0],
                        color_size[1]
                    );
                }
                let t = read_thermal(&p.thermal)?;
                if t.dimensions() != (tw, th) {
                    bail!(
                        "{} has another size than the other thermal frames ({tw}x{th})",
                        p.thermal.display()
                    );
                }
                let dc = detect_color_disc(&c, &ccfg)
                    .with_context(|| format!("{}", p.color.display()))?;
                let dt = match &t {
                    ThermalImage::U8(i) => detect_thermal_disc_u8(i, &tcfg),
                    ThermalImage::U16(i) => detect_thermal_disc_u16(i, &tcfg),
                }
                .with_context(|| format!("{}", p.thermal.display()))?;
                match correspondence(&dc, &dt) {
                    Ok(x) => {
                        points.push(x);
                        report.used += 1;
                    }
                    Err(why) => report.rejected.push((p.stem.clone(), why.to_string())),
                }
            }
        }
        Target::Chessboard { cols, rows } => {
            let cfg = ChessboardConfig::default();
            bar.set_length(pairs.len() as u64);
            for p in &pairs {
                bar.inc(1);
                let lc = luminance(&p.color)?;
                let lt = luminance(&p.thermal)?;
                if [lc.width as u32, lc.height as u32] != color_size
                    || (lt.width as u32, lt.height as u32) != (tw, th)
                {
                    bail!(
                        "{} / {}: frame sizes differ from the first pair's",
                        p.color.display(),
                        p.thermal.display()
                    );
                }
                let dc = detect_chessboard(&lc, *cols, *rows, &cfg);
                let dt = detect_chessboard(&lt, *cols, *rows, &cfg);
                match (dc, dt) {
                    (Ok(c), Ok(t)) => {
                        points.extend(pair_corners(&c, &t)?);
                        report.used += 1;
                    }
                    (c, t) => {
                        let why = match (c.err(), t.err()) {
                            (Some(a), Some(b)) => format!("colour: {a}; thermal: {b}"),
                            (Some(a), None) => format!("colour: {a} (thermal found)"),
                            (None, Some(b)) => format!("thermal: {b} (colour found)"),
                            (None, None) => unreachable!("both detections succeeded"),
                        };
                        report.rejected.push((p.stem.clone(), why));
                    }
                }
            }
        }
    }
    bar.finish_and_clear();
    Ok(VideoPoints {
        points,
        color_size,
        thermal_size,
        report,
    })
}

/// Luminance of a frame for the chessboard detector: grey as is (16-bit kept in full), colour
/// and palette frames by luma, which is monotonic along the usual thermal palettes.
fn luminance(path: &Path) -> Result<Luminance> {
    let img = image::open(path).with_context(|| format!("cannot read {}", path.display()))?;
    Ok(match img {
        image::DynamicImage::ImageLuma8(g) => Luminance::from_gray(&g),
        image::DynamicImage::ImageLuma16(g) => Luminance::new(
            g.width() as usize,
            g.height() as usize,
            g.as_raw().iter().map(|v| *v as f32).collect(),
        )?,
        other => Luminance::from_rgb(&other.to_rgb8()),
    })
}

/// Errors unless the target positions are numerous and spread over both images.
fn check_positions(
    points: &[Correspondence],
    color_size: [u32; 2],
    thermal_size: [u32; 2],
    report: &VideoReport,
) -> Result<()> {
    if points.len() < MIN_POSITIONS {
        let reasons: Vec<String> = report
            .rejected
            .iter()
            .take(4)
            .map(|(s, w)| format!("{s}: {w}"))
            .collect();
        bail!(
            "only {} frames show the target in both cameras (need {MIN_POSITIONS}); rejected frames include {}",
            points.len(),
            if reasons.is_empty() { "none".to_string() } else { reasons.join("; ") }
        );
    }
    let spread = |v: Vec<f64>, size: u32| {
        let (lo, hi) = v
            .iter()
            .fold((f64::MAX, f64::MIN), |a, x| (a.0.min(*x), a.1.max(*x)));
        (hi - lo) / size as f64
    };
    for (view, xs, ys, size) in [
        (
            "colour",
            points.iter().map(|p| p.color.x).collect::<Vec<_>>(),
            points.iter().map(|p| p.color.y).collect::<Vec<_>>(),
            color_size,
        ),
        (
            "thermal",
            points.iter().map(|p| p.thermal.x).collect(),
            points.iter().map(|p| p.thermal.y).collect(),
            thermal_size,
        ),
    ] {
        let (sx, sy) = (spread(xs, size[0]), spread(ys, size[1]));
        if sx < MIN_SPREAD || sy < MIN_SPREAD {
            bail!(
                "the target positions are too clustered in the {view} view (they span {:.0} % x {:.0} % of the image; need {:.0} %): move the target over the whole field of view",
                100.0 * sx,
                100.0 * sy,
                100.0 * MIN_SPREAD
            );
        }
    }
    Ok(())
}

/// Calibration from a target video (paper §4).
pub fn calibrate_video(
    color_dir: &Path,
    thermal_dir: &Path,
    target: &Target,
    cfg: &PointCalibrationConfig,
    quiet: bool,
) -> Result<(Calibration, VideoReport)> {
    let VideoPoints {
        points,
        color_size,
        thermal_size,
        report,
    } = video_correspondences(color_dir, thermal_dir, target, quiet)?;
    check_positions(&points, color_size, thermal_size, &report)?;
    let (calib, _) =
        calibrate_points(&points, color_size, thermal_size, cfg).with_context(|| {
            format!(
                "calibration from the target video in {} failed",
                color_dir.display()
            )
        })?;
    Ok((calib, report))
}

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Correspondences CSV with columns x_color,y_color,x_thermal,y_thermal.
    #[arg(long, conflicts_with_all = ["color", "thermal"])]
    points: Option<PathBuf>,
    /// Colour image size, WxH (with --points).
    #[arg(long, value_parser = parse_size)]
    color_size: Option<[u32; 2]>,
    /// Thermal image size, WxH (with --points).
    #[arg(long, value_parser = parse_size)]
    thermal_size: Option<[u32; 2]>,
    /// Folder of colour frames of the calibration target.
    #[arg(long)]
    color: Option<PathBuf>,
    /// Folder of thermal frames of the calibration target.
    #[arg(long)]
    thermal: Option<PathBuf>,
    /// Calibration target: disc, disc:HUE or chessboard:COLSxROWS.
    #[arg(long, default_value = "disc")]
    target: Target,
    /// Output calibration file (TOML).
    #[arg(long)]
    out: PathBuf,
    /// Replace an existing output file.
    #[arg(long)]
    force: bool,
    /// RANSAC seed (results are reproducible for a seed).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// How the colour map's free x row is chosen: `conformal` (no shear at the image centre,
    /// offset fitted; a fronto-parallel person keeps one disparity) or `disparity` (the
    /// paper's Hartley least squares over the calibration points' disparities).
    #[arg(long, value_enum, default_value_t = XRow::Conformal)]
    x_row: XRow,
    /// Print the summary as one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug)]
enum XRow {
    Conformal,
    Disparity,
}

/// The default point calibration with a RANSAC seed and a choice of the colour x row.
pub fn point_config(seed: u64, x_row: ColorXRow) -> PointCalibrationConfig {
    let mut cfg = PointCalibrationConfig::default();
    cfg.ransac.seed = seed;
    cfg.rectify.color_x_row = x_row;
    cfg
}

impl Args {
    fn point_config(&self) -> PointCalibrationConfig {
        let x_row = match self.x_row {
            XRow::Conformal => ColorXRow::Conformal,
            XRow::Disparity => ColorXRow::Disparity,
        };
        point_config(self.seed, x_row)
    }
}

pub fn run(args: Args, global: Global) -> Result<()> {
    let Some(points_path) = &args.points else {
        return run_video(&args, global);
    };
    let color_size = args.color_size.context("--points needs --color-size WxH")?;
    let thermal_size = args
        .thermal_size
        .context("--points needs --thermal-size WxH")?;
    // Before the work, so that a refused output costs nothing (checked again at the write).
    check_output_file(&args.out, args.force, &[points_path.as_path()])?;
    let table = read_points_csv(points_path)?;
    let cfg = args.point_config();
    let (calib, report) = calibrate_points(&table.points, color_size, thermal_size, &cfg)
        .with_context(|| format!("calibration from {} failed", points_path.display()))?;
    write_atomic(
        &args.out,
        calib.to_toml().as_bytes(),
        args.force,
        &[points_path.as_path()],
    )?;
    let d = calib.disparity;
    if args.json {
        let v = serde_json::json!({
            "out": args.out.display().to_string(),
            "points": report.points,
            "inliers": report.inliers,
            "rms_epipolar_px": report.rms_epipolar_px,
            "median_epipolar_px": report.median_epipolar_px,
            "disparity_min": d.min,
            "disparity_max": d.max,
            "rectified_size": calib.rectified_size,
            "distortion": lens_json(&calib),
        });
        outln!("{v}");
    } else if !global.quiet {
        outln!(
            "calibrated from {} points: {} inliers, epipolar error rms {:.3} / median {:.3} thermal px",
            report.points, report.inliers, report.rms_epipolar_px, report.median_epipolar_px
        );
        outln!(
            "disparity range [{:.2}, {:.2}] rectified px; rectified frame {}x{}",
            d.min,
            d.max,
            calib.rectified_size[0],
            calib.rectified_size[1]
        );
        print_lens(&calib)?;
        outln!("wrote {}", args.out.display());
    }
    Ok(())
}

fn run_video(args: &Args, global: Global) -> Result<()> {
    let (Some(color), Some(thermal)) = (&args.color, &args.thermal) else {
        bail!("give --points FILE.csv (with --color-size and --thermal-size), or --color DIR --thermal DIR");
    };
    check_output_file(&args.out, args.force, &[color.as_path(), thermal.as_path()])?;
    let (calib, report) = calibrate_video(
        color,
        thermal,
        &args.target,
        &args.point_config(),
        global.quiet || args.json,
    )?;
    write_atomic(
        &args.out,
        calib.to_toml().as_bytes(),
        args.force,
        &[color.as_path(), thermal.as_path()],
    )?;
    let d = calib.disparity;
    if args.json {
        let rejected: Vec<serde_json::Value> = report
            .rejected
            .iter()
            .map(|(s, w)| serde_json::json!({"frame": s, "reason": w}))
            .collect();
        outln!(
            "{}",
            serde_json::json!({
                "out": args.out.display().to_string(), "frames_used": report.used, "frames_rejected": rejected,
                "hue_deg": report.hue_deg, "points": calib.quality.points, "inliers": calib.quality.inliers,
                "rms_epipolar_px": calib.quality.rms_epipolar_px, "disparity_min": d.min, "disparity_max": d.max,
                "distortion": lens_json(&calib),
            })
        );
    } else if !global.quiet {
        outln!(
            "target frames: {} used, {} rejected{}",
            report.used,
            report.rejected.len(),
            report
                .hue_deg
                .map(|h| format!(" (disc hue {h:.1} deg)"))
                .unwrap_or_default()
        );
        for (stem, why) in &report.rejected {
            outln!("  rejected {stem}: {why}");
        }
        outln!(
            "{} inliers of {} correspondences, epipolar error rms {:.3} thermal px; disparity range [{:.2}, {:.2}]",
            calib.quality.inliers, calib.quality.points, calib.quality.rms_epipolar_px, d.min, d.max
        );
        print_lens(&calib)?;
        outln!("wrote {}", args.out.display());
    }
    Ok(())
}

/// Each camera's fitted lens model (the model choice is automatic, so say what it chose).
fn print_lens(calib: &Calibration) -> Result<()> {
    outln!("colour lens: {}", lens_text(&calib.distortion.color));
    outln!("thermal lens: {}", lens_text(&calib.distortion.thermal));
    Ok(())
}

/// One camera's lens model in words (the demo's report shows it too).
pub(crate) fn lens_text(d: &Option<thermovis::geom::RadialDistortion>) -> String {
    match d {
        Some(d) => format!(
            "radial distortion, centre ({:.1}, {:.1}), k = {:?}",
            d.center[0], d.center[1], d.k
        ),
        None => "no distortion fitted".into(),
    }
}

/// `{"color": {"center": [x, y], "k": [...]} or null, "thermal": ...}`.
fn lens_json(calib: &Calibration) -> serde_json::Value {
    let one = |d: &Option<thermovis::geom::RadialDistortion>| {
        d.as_ref()
            .map(|d| serde_json::json!({"center": d.center, "k": d.k}))
    };
    serde_json::json!({
        "color": one(&calib.distortion.color),
        "thermal": one(&calib.distortion.thermal),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(n: usize, spread: f64) -> Vec<Correspondence> {
        (0..n)
            .map(|i| {
                let (u, v) = (
                    (i % 4) as f64 / 3.0,
                    (i / 4) as f64 / ((n / 4).max(2) - 1) as f64,
                );
                Correspondence::new(
                    100.0 + spread * 400.0 * u,
                    80.0 + spread * 300.0 * v,
                    20.0 + spread * 100.0 * u,
                    15.0 + spread * 80.0 * v,
                )
            })
            .collect()
    }

    #[test]
    fn positions_must_be_numerous_and_spread() {
        let report = VideoReport::default();
        assert!(check_positions(&grid(16, 1.0), [640, 480], [160, 120], &report).is_ok());
        let e = check_positions(&grid(16, 0.1), [640, 480], [160, 120], &report)
            .unwrap_err()
            .to_string();
        assert!(e.contains("too clustered"), "{e}");
        let few = VideoReport {
            used: 3,
            rejected: vec![("000007".into(), "colour: no target-like region".into())],
            hue_deg: None,
        };
        let e = check_positions(&grid(8, 1.0), [640, 480], [160, 120], &few)
            .unwrap_err()
            .to_string();
        assert!(e.contains("only 8") && e.contains("000007"), "{e}");
    }

    #[test]
    fn targets_parse_with_clear_errors() {
        assert_eq!("disc".parse::<Target>(), Ok(Target::Disc { hue: None }));
        assert_eq!(
            "disc:120".parse::<Target>(),
            Ok(Target::Disc { hue: Some(120.0) })
        );
        assert_eq!(
            "chessboard:4x6".parse::<Target>(),
            Ok(Target::Chessboard { cols: 4, rows: 6 })
        );
        assert!("disc:400".parse::<Target>().unwrap_err().contains("360"));
        assert!("chessboard".parse::<Target>().is_err());
        assert!("square"
            .parse::<Target>()
            .unwrap_err()
            .contains("unknown target"));
    }
}
