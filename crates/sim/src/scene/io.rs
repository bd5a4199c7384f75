//! Writing a scene as the contract's sequence directory:
//!
//! ```text
//! SEQ/color/000000.png …            8-bit RGB
//! SEQ/thermal/000000.png …          8-bit or 16-bit grey (the scene's ThermalBits)
//! SEQ/background/color/000000.png … empty-scene frames (same stems in both)
//! SEQ/background/thermal/000000.png …
//! SEQ/gt/000000.png …               colour-view masks (0/255; 128 = don't care if enabled)
//! SEQ/gt_thermal/000000.png …       thermal-view masks
//! SEQ/truth.json                    {"rig": …, "frames": [{"stem", "people": [...]}], "scene": {...}}
//! SEQ/sim/shadow/000000.png …       extras outside the contract (readers ignore them): colour-view
//! SEQ/sim/warm_chair/000000.png …   cast-shadow and warm-chair masks, and the thermal-view
//! SEQ/sim/warm_chair_thermal/…      warm-chair masks (0/255), for end-to-end tests
//! SEQ/sim/highlight/000000.png …    the lit floor of the scene's light patch (0/255; only
//!                                   when it has one)
//! ```
//! `truth.json`'s `rig` is [`crate::rig::RigJson`]; each person has `id`, `center_m` (torso
//! centre, colour camera frame), `bbox_color` and the extras `bbox_thermal`,
//! `visible_px_color`, `visible_px_thermal`. People are listed when present in the scene and
//! visible in at least one view. `scene` is informative (name, seed, fps, thermal units, and
//! the light patch where there is one).
//! The calibration video (`calib/`) is written by the disc-target renderer, not here.
//! Same scene and seed → byte-identical files.

use super::render::{RenderedFrame, ThermalImage};
use super::truth::{PersonTruth, TruthFrame};
use super::{Scene, ThermalBits};
use crate::rig::RigJson;
use rayon::prelude::*;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

/// Failure to write a sequence directory; names the path at fault.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("cannot write {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot encode {path}: {source}")]
    Image {
        path: PathBuf,
        source: image::ImageError,
    },
    #[error("cannot serialise truth.json: {0}")]
    Json(#[from] serde_json::Error),
    #[error(transparent)]
    Core(#[from] thermovis::Error),
}

/// What [`write_sequence`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct WriteSummary {
    pub frames: usize,
    pub background_frames: usize,
    /// Time spent rendering (excluding PNG encoding and writing), summed over the frames
    /// rendered in parallel, seconds.
    pub render_seconds: f64,
    /// Total wall time, seconds.
    pub total_seconds: f64,
}

#[derive(Serialize)]
struct SceneInfo {
    name: String,
    seed: u64,
    fps: f64,
    frames: usize,
    background_frames: usize,
    /// "8-bit: counts = 9 (T - 12 C)" or "16-bit: centikelvin".
    thermal_units: String,
    /// The sunlit floor patch, when the scene has one (its truth is in `sim/highlight/`).
    #[serde(skip_serializing_if = "Option::is_none")]
    light_patch: Option<super::LightPatch>,
}

#[derive(Serialize)]
struct Truth {
    rig: RigJson,
    frames: Vec<TruthFrame>,
    scene: SceneInfo,
}

/// The `truth.json` text for rendered frames of `scene`.
pub fn truth_json(
    scene: &Scene,
    frames: &[(String, Vec<PersonTruth>)],
) -> Result<String, SceneError> {
    let truth = Truth {
        rig: scene.rig.to_json(),
        frames: frames
            .iter()
            .map(|(stem, people)| TruthFrame {
                stem: stem.clone(),
                people: people
                    .iter()
                    .filter(|p| p.visible_px_color > 0 || p.visible_px_thermal > 0)
                    .cloned()
                    .collect(),
            })
            .collect(),
        scene: SceneInfo {
            name: scene.name.clone(),
            seed: scene.seed,
            fps: scene.fps,
            frames: scene.frames,
            background_frames: scene.background_frames,
            thermal_units: match scene.thermal.bits {
                ThermalBits::Eight => "8-bit: counts = 9 (T - 12 C)".into(),
                ThermalBits::Sixteen => "16-bit: centikelvin, counts = 100 (T + 273.15)".into(),
            },
            light_patch: scene.light_patch,
        },
    };
    Ok(serde_json::to_string_pretty(&truth)?)
}

fn mkdir(p: &Path) -> Result<(), SceneError> {
    std::fs::create_dir_all(p).map_err(|source| SceneError::Io {
        path: p.to_path_buf(),
        source,
    })
}

fn save<P, C>(img: &image::ImageBuffer<P, C>, path: PathBuf) -> Result<(), SceneError>
where
    P: image::Pixel + image::PixelWithColorType,
    [P::Subpixel]: image::EncodableLayout,
    C: std::ops::Deref<Target = [P::Subpixel]>,
{
    img.save_with_format(&path, image::ImageFormat::Png)
        .map_err(|source| SceneError::Image { path, source })
}

fn save_frame(f: &RenderedFrame, color_dir: &Path, thermal_dir: &Path) -> Result<(), SceneError> {
    let name = format!("{}.png", f.stem);
    save(&f.color, color_dir.join(&name))?;
    match &f.thermal {
        ThermalImage::Eight(i) => save(i, thermal_dir.join(&name)),
        ThermalImage::Sixteen(i) => save(i, thermal_dir.join(&name)),
    }
}

/// Render `scene` and write it to `dir` (created if needed; existing files are overwritten).
pub fn write_sequence(scene: &Scene, dir: &Path) -> Result<WriteSummary, SceneError> {
    write_sequence_with_progress(scene, dir, &|| {})
}

/// [`write_sequence`], calling `tick` once per frame written (background frames included), from
/// any thread, so a caller can show progress.
pub fn write_sequence_with_progress(
    scene: &Scene,
    dir: &Path,
    tick: &(dyn Fn() + Sync),
) -> Result<WriteSummary, SceneError> {
    let start = Instant::now();
    let dirs = [
        "color",
        "thermal",
        "background/color",
        "background/thermal",
        "gt",
        "gt_thermal",
        "sim/shadow",
        "sim/warm_chair",
        "sim/warm_chair_thermal",
    ]
    .map(|d| dir.join(d));
    for d in &dirs {
        mkdir(d)?;
    }
    let [color, thermal, bg_color, bg_thermal, gt, gt_thermal, shadow, warm, warm_t] = &dirs;
    let highlight = scene.light_patch.map(|_| dir.join("sim/highlight"));
    if let Some(d) = &highlight {
        mkdir(d)?;
    }
    let r = scene.renderer();
    // Frames are independent: render and encode several at once (rows are parallel too), so
    // PNG encoding overlaps rendering. Output bytes do not depend on the scheduling.
    let render_ns = AtomicU64::new(0);
    let timed = |f: &dyn Fn() -> RenderedFrame| {
        let t0 = Instant::now();
        let out = f();
        render_ns.fetch_add(t0.elapsed().as_nanos() as u64, Ordering::Relaxed);
        out
    };
    (0..scene.background_frames)
        .into_par_iter()
        .try_for_each(|i| {
            save_frame(&timed(&|| r.render_background(i)), bg_color, bg_thermal)?;
            tick();
            Ok::<(), SceneError>(())
        })?;
    let truth = (0..scene.frames)
        .into_par_iter()
        .map(|i| {
            let f = timed(&|| r.render_frame(i));
            save_frame(&f, color, thermal)?;
            let name = format!("{}.png", f.stem);
            save(&f.gt_color, gt.join(&name))?;
            save(&f.gt_thermal, gt_thermal.join(&name))?;
            save(&f.shadow_color, shadow.join(&name))?;
            save(&f.warm_chair_color, warm.join(&name))?;
            save(&f.warm_chair_thermal, warm_t.join(&name))?;
            if let Some(d) = &highlight {
                save(&f.highlight_color, d.join(&name))?;
            }
            tick();
            Ok((f.stem, f.people))
        })
        .collect::<Result<Vec<_>, SceneError>>()?;
    // Summed over threads, so it can exceed the wall time.
    let render_seconds = render_ns.load(Ordering::Relaxed) as f64 * 1e-9;
    let path = dir.join("truth.json");
    std::fs::write(&path, truth_json(scene, &truth)?)
        .map_err(|source| SceneError::Io { path, source })?;
    Ok(WriteSummary {
        frames: scene.frames,
        background_frames: scene.background_frames,
        render_seconds,
        total_seconds: start.elapsed().as_secs_f64(),
    })
}
