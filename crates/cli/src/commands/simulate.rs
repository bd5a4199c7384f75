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
        /// Sunlight on a floor rectangle X0,X1,Z0,Z1 (metres: x across the room, z away from
        /// the cameras; the stress scene's test uses 0.6,2.4,5,6.5): a highlight that colour
        /// sees and thermal does not. Its truth goes to sim/highlight/ (score a method on it
        /// with `eval --gt SEQ/sim/highlight`: the recall is the share kept).
        #[arg(
            long,
            value_name = "X0,X1,Z0,Z1",
            value_delimiter = ',',
            allow_hyphen_values = true,
            action = clap::ArgAction::Set
        )]
        light_patch: Option<Vec<f64>>,
        /// First lit frame of --light-patch.
        #[arg(long, default_value_t = 0, requires = "light_patch")]
        light_from: usize,
        /// Frame after the last lit one (default, and at most: the end).
        #[arg(long, requires = "light_patch")]
        light_until: Option<usize>,
        /// Light added by --light-patch, a multiple of the floor's ambient colour (1 about
        /// doubles the stress scene floor's brightness).
        #[arg(
            long,
            default_value_t = 1.0,
            requires = "light_patch",
            allow_negative_numbers = true
        )]
        light_strength: f32,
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
                outln!("{}", serde_json::json!({ "rows": rows }));
            } else {
                out!("{}", thermovis_sim::warping::format_table(&rows));
            }
            Ok(())
        }
        SimulateCommand::Scene {
            out,
            preset,
            seed,
            frames,
            calib_frames,
            light_patch,
            light_from,
            light_until,
            light_strength,
            force,
        } => {
            let mut scene = thermovis_sim::scene::preset(&preset, seed, frames)?;
            if let Some(r) = light_patch {
                anyhow::ensure!(
                    r.len() == 4,
                    "--light-patch takes four numbers X0,X1,Z0,Z1; got {}",
                    r.len()
                );
                anyhow::ensure!(
                    light_from < scene.frames,
                    "--light-from {light_from}: the scene has {} frames, so no frame would be lit",
                    scene.frames
                );
                let until = light_until.unwrap_or(scene.frames).min(scene.frames);
                scene.light_patch = Some(thermovis_sim::scene::LightPatch::new(
                    [r[0], r[1]],
                    [r[2], r[3]],
                    [light_from, until],
                    light_strength,
                )?);
                // The cheap refusal first: the check below renders frames.
                crate::commands::segment::check_out(&out, &[], force)?;
                ensure_patch_is_seen(&scene, light_from, until, &r)?;
            }
            crate::commands::segment::prepare_out(&out, &[], force)?;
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

/// Refuses a light patch the colour camera sees none of (off the floor, behind a wall or
/// outside the view), which would write empty truth masks without a word: the first and
/// the last lit frame are rendered (a person may hide the patch in one of them; one hiding
/// all of it in both is refused too), before anything is written.
fn ensure_patch_is_seen(
    scene: &thermovis_sim::scene::Scene,
    from: usize,
    until: usize,
    r: &[f64],
) -> Result<()> {
    let renderer = scene.renderer();
    let lit = |i: usize| {
        renderer
            .render_frame(i)
            .highlight_color
            .pixels()
            .any(|p| p.0[0] == 255)
    };
    let last = until.saturating_sub(1).max(from);
    if !lit(from) && (last == from || !lit(last)) {
        let (lo, hi) = (scene.room.min, scene.room.max);
        let frames = if last == from {
            format!("frame {from}")
        } else {
            format!("frames {from} and {last}")
        };
        anyhow::bail!(
            "--light-patch {},{},{},{}: the colour camera sees none of it in {frames} \
             (the room's floor spans x {:.2} to {:.2} m and z {:.2} to {:.2} m, and the camera sees \
             only part of that)",
            r[0],
            r[1],
            r[2],
            r[3],
            lo.x,
            hi.x,
            lo.z,
            hi.z
        );
    }
    Ok(())
}
