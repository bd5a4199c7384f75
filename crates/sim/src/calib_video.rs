//! A calibration-disc video (paper §4) for a given [`StereoRig`]: the simulator's disc
//! renderer driven by the rig's own cameras, written as `calib/color` and `calib/thermal` of
//! a sequence directory.
//!
//! The disc renderer models each camera as a pinhole with one focal length and the contract's
//! radial distortion, so a rig camera with `fx ≠ fy`, skew or tangential distortion is refused
//! rather than silently approximated.

use crate::disc_video::{disc_video_on, DiscRig, DiscVideoConfig, PinholeView};
use crate::rig::StereoRig;
use image::ImageFormat;
use std::path::Path;
use thermovis::geom::{Camera, RadialDistortion, Space};
use thermovis::rng::Rng;
use thermovis::{Error, Result};

fn view<S: Space>(c: &Camera<S>, size: [u32; 2]) -> Result<PinholeView> {
    let k = &c.intrinsics;
    if (k.fx - k.fy).abs() > 1e-9 * k.fx.abs() || k.skew != 0.0 {
        return Err(Error::invalid(
            "rig camera",
            "the disc renderer needs square pixels and no skew",
        ));
    }
    let distortion = match &c.lens {
        None => RadialDistortion::new([k.cx, k.cy], vec![])?,
        Some(l) if l.tangential.iter().all(|d| *d == 0.0) => {
            RadialDistortion::new(l.center, l.radial.clone())?
        }
        Some(_) => {
            return Err(Error::invalid(
                "rig camera",
                "the disc renderer has no tangential distortion",
            ))
        }
    };
    Ok(PinholeView {
        width: size[0],
        height: size[1],
        focal_px: k.fx,
        principal: (k.cx, k.cy),
        rotation: *c.rotation(),
        translation: *c.translation(),
        distortion,
    })
}

/// The disc renderer's rig for a stereo rig.
pub fn disc_rig(rig: &StereoRig) -> Result<DiscRig> {
    Ok(DiscRig {
        color: view(&rig.color, rig.color_size)?,
        thermal: view(&rig.thermal, rig.thermal_size)?,
    })
}

/// Renders `frames` disc positions at depths `depth_m` and writes them as PNG (colour RGB,
/// thermal 16-bit) under `dir/color` and `dir/thermal`. Returns the frames written.
pub fn write_disc_video(
    rig: &StereoRig,
    dir: &Path,
    frames: usize,
    depth_m: (f64, f64),
    seed: u64,
) -> Result<usize> {
    let cfg = DiscVideoConfig {
        frames,
        depth_m,
        ..DiscVideoConfig::default()
    };
    let mut rng = Rng::new(seed ^ 0xD15C);
    let video = disc_video_on(disc_rig(rig)?, &cfg, &mut rng);
    let (cd, td) = (dir.join("color"), dir.join("thermal"));
    for d in [&cd, &td] {
        std::fs::create_dir_all(d)
            .map_err(|e| Error::invalid(format!("folder {}", d.display()), e.to_string()))?;
    }
    for (i, f) in video.frames.iter().enumerate() {
        let stem = format!("{i:06}.png");
        f.color
            .save_with_format(cd.join(&stem), ImageFormat::Png)
            .map_err(|e| {
                Error::invalid(format!("file {}", cd.join(&stem).display()), e.to_string())
            })?;
        f.thermal
            .save_with_format(td.join(&stem), ImageFormat::Png)
            .map_err(|e| {
                Error::invalid(format!("file {}", td.join(&stem).display()), e.to_string())
            })?;
    }
    Ok(video.frames.len())
}
