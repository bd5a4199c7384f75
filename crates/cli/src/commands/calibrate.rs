//! `thermovis calibrate`: a calibration file from correspondences (paper §4), written
//! atomically; nothing is written when calibration fails.

use crate::io::{parse_size, read_points_csv, write_atomic};
use crate::Global;
use anyhow::{bail, Context, Result};
use std::path::PathBuf;
use thermovis::calib::{calibrate_points, PointCalibrationConfig};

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
    target: String,
    /// Output calibration file (TOML).
    #[arg(long)]
    out: PathBuf,
    /// Replace an existing output file.
    #[arg(long)]
    force: bool,
    /// RANSAC seed (results are reproducible for a seed).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Print the summary as one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args, global: Global) -> Result<()> {
    let Some(points_path) = &args.points else {
        if args.color.is_some() || args.thermal.is_some() {
            bail!(
                "calibration from a target video (--color/--thermal, --target {}) is not available in this build yet; \
                 use --points FILE.csv",
                args.target
            );
        }
        bail!("give --points FILE.csv (with --color-size and --thermal-size), or --color DIR --thermal DIR");
    };
    let color_size = args.color_size.context("--points needs --color-size WxH")?;
    let thermal_size = args
        .thermal_size
        .context("--points needs --thermal-size WxH")?;
    if args.out.exists() && !args.force {
        bail!(
            "{} already exists (use --force to replace it)",
            args.out.display()
        );
    }
    let table = read_points_csv(points_path)?;
    let mut cfg = PointCalibrationConfig::default();
    cfg.ransac.seed = args.seed;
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
        });
        println!("{v}");
    } else if !global.quiet {
        println!(
            "calibrated from {} points: {} inliers, epipolar error rms {:.3} / median {:.3} thermal px",
            report.points, report.inliers, report.rms_epipolar_px, report.median_epipolar_px
        );
        println!(
            "disparity range [{:.2}, {:.2}] rectified px; rectified frame {}x{}",
            d.min, d.max, calib.rectified_size[0], calib.rectified_size[1]
        );
        for (name, dist) in [
            ("colour", &calib.distortion.color),
            ("thermal", &calib.distortion.thermal),
        ] {
            if let Some(dist) = dist {
                println!(
                    "{name} radial distortion: centre ({:.1}, {:.1}), k = {:?}",
                    dist.center[0], dist.center[1], dist.k
                );
            }
        }
        println!("wrote {}", args.out.display());
    }
    Ok(())
}
