//! `thermovis check-calib`: scores a calibration on correspondences it did not see, as the
//! distance in thermal pixels from each thermal point to the epipolar curve of its colour
//! point under the full model (distortion, then rectification).

use crate::io::read_points_csv;
use crate::Global;
use anyhow::{Context, Result};
use std::path::PathBuf;
use thermovis::calib::{epipolar_errors, Calibration, EpipolarSummary};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Calibration file (TOML) to score.
    #[arg(long)]
    calib: PathBuf,
    /// Correspondences CSV with columns x_color,y_color,x_thermal,y_thermal.
    #[arg(long)]
    points: PathBuf,
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

pub fn load_calibration(path: &std::path::Path) -> Result<Calibration> {
    let text = crate::io::read_text(path)?;
    Ok(Calibration::from_toml(&text, &path.display().to_string())?)
}

pub fn run(args: Args, global: Global) -> Result<()> {
    let calib = load_calibration(&args.calib)?;
    let table = read_points_csv(&args.points)?;
    let errors = epipolar_errors(&calib, &table.points).with_context(|| {
        format!(
            "cannot score {} on {}",
            args.calib.display(),
            args.points.display()
        )
    })?;
    let s = EpipolarSummary::from_errors(&errors);
    if args.json {
        let v = serde_json::json!({
            "points": s.points,
            "median_epipolar_px": s.median,
            "mean_epipolar_px": s.mean,
            "p90_epipolar_px": s.p90,
        });
        outln!("{v}");
    } else if !global.quiet {
        outln!(
            "{} points: epipolar distance median {:.3}, mean {:.3}, p90 {:.3} thermal px",
            s.points,
            s.median,
            s.mean,
            s.p90
        );
    }
    Ok(())
}
