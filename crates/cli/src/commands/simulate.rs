//! `thermovis simulate`: the paper's Table 2 experiment (§7) and synthetic scenes.

use crate::Global;
use anyhow::Result;

#[derive(clap::Subcommand, Debug)]
pub enum SimulateCommand {
    /// The paper's Table 2: single-homography warping error versus the blob homography.
    WarpingError {
        /// Print one JSON object on stdout.
        #[arg(long)]
        json: bool,
        /// Random seed of the experiment.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// Writes a synthetic sequence directory with ground truth and a calibration-disc video.
    Scene {
        /// Output sequence directory (must be new or empty unless --force).
        #[arg(long)]
        out: std::path::PathBuf,
        /// hallway, whiteboard, privacy or stress.
        #[arg(long, default_value = "whiteboard")]
        preset: String,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Frames (default: the preset's own length).
        #[arg(long)]
        frames: Option<usize>,
        /// Disc positions in the calibration video.
        #[arg(long, default_value_t = 40)]
        calib_frames: usize,
        /// Write into an existing non-empty folder.
        #[arg(long)]
        force: bool,
    },
}

pub fn run(cmd: SimulateCommand, global: Global) -> Result<()> {
    match cmd {
        SimulateCommand::WarpingError { json, seed } => {
            let rows = thermovis_sim::warping::warping_error(seed)?;
            if json {
                println!("{}", serde_json::json!({ "rows": rows }));
            } else {
                print!("{}", thermovis_sim::warping::format_table(&rows));
            }
            Ok(())
        }
        SimulateCommand::Scene {
            out,
            preset,
            seed,
            frames,
            calib_frames,
            force,
        } => {
            crate::commands::segment::prepare_out(&out, &[], force)?;
            let scene = thermovis_sim::scene::preset(&preset, seed, frames)?;
            let bar = crate::progress::bar(
                (scene.frames + scene.background_frames) as u64,
                "render",
                global.quiet,
            );
            let w =
                thermovis_sim::scene::write_sequence_with_progress(&scene, &out, &|| bar.inc(1))?;
            bar.finish_and_clear();
            let n = thermovis_sim::calib_video::write_disc_video(
                &scene.rig,
                &out.join("calib"),
                calib_frames,
                (1.5, 11.0),
                seed,
            )?;
            if !global.quiet {
                eprintln!(
                    "wrote preset '{preset}' (seed {seed}): {} frames, {} background frames, {n} calibration frames into {} ({:.1} s)",
                    w.frames,
                    w.background_frames,
                    out.display(),
                    w.total_seconds
                );
            }
            Ok(())
        }
    }
}
