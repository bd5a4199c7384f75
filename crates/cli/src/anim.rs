//! Animated overlays as APNG: every browser shows them, they are lossless, and encoding is
//! far faster than GIF through the `image` crate (DEPENDENCIES.md: ~15 ms a frame).

use anyhow::{bail, Context, Result};
use image::RgbImage;
use std::path::Path;

/// Encodes `frames` (all the same size) as an endlessly looping APNG at `fps`.
pub fn apng_bytes(frames: &[RgbImage], fps: u16) -> Result<Vec<u8>> {
    let Some(first) = frames.first() else {
        bail!("an animation needs at least one frame");
    };
    let (w, h) = first.dimensions();
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::Fast);
        enc.set_animated(frames.len() as u32, 0)
            .context("APNG header")?;
        enc.set_frame_delay(1, fps.max(1))
            .context("APNG frame delay")?;
        let mut writer = enc.write_header().context("APNG header")?;
        for f in frames {
            if f.dimensions() != (w, h) {
                bail!("animation frames differ in size");
            }
            writer.write_image_data(f.as_raw()).context("APNG frame")?;
        }
        writer.finish().context("APNG end")?;
    }
    Ok(out)
}

/// Writes an APNG atomically.
pub fn write_apng(path: &Path, frames: &[RgbImage], fps: u16) -> Result<()> {
    let bytes = apng_bytes(frames, fps)?;
    crate::io::write_atomic(path, &bytes, true, &[])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn apng_decodes_with_all_frames() {
        let frames: Vec<RgbImage> = (0..3)
            .map(|i| RgbImage::from_pixel(4, 3, image::Rgb([i * 80, 0, 0])))
            .collect();
        let bytes = apng_bytes(&frames, 10).unwrap();
        let dec = png::Decoder::new(std::io::Cursor::new(bytes));
        let reader = dec.read_info().unwrap();
        let info = reader.info();
        assert_eq!(info.animation_control().map(|a| a.num_frames), Some(3));
        assert!(apng_bytes(&[], 10).is_err());
    }
}
