//! Sequence directories (CONTRACT.md "Sequence directory"): listing frames, pairing colour
//! and thermal frames by stem (or by the last run of digits in the stem), and reading frames
//! with errors that name the file.

use anyhow::{bail, Context, Result};
use image::{DynamicImage, GrayImage, ImageBuffer, Luma, RgbImage};
use std::path::{Path, PathBuf};

/// File endings read as frames.
pub const FRAME_EXTENSIONS: [&str; 7] = ["png", "jpg", "jpeg", "bmp", "tif", "tiff", "pgm"];

/// One colour/thermal frame pair on disk.
#[derive(Debug, Clone, PartialEq)]
pub struct FramePaths {
    /// The colour frame's stem, used to name every output of this frame.
    pub stem: String,
    pub color: PathBuf,
    pub thermal: PathBuf,
}

/// A thermal frame as read: 8- or 16-bit, never rescaled.
#[derive(Debug, Clone)]
pub enum ThermalImage {
    U8(GrayImage),
    U16(ImageBuffer<Luma<u16>, Vec<u16>>),
}

impl ThermalImage {
    pub fn dimensions(&self) -> (u32, u32) {
        match self {
            ThermalImage::U8(i) => i.dimensions(),
            ThermalImage::U16(i) => i.dimensions(),
        }
    }
}

/// Frame files of a folder, sorted by stem in natural order (so `frame10` follows `frame9`).
pub fn list_frames(dir: &Path) -> Result<Vec<PathBuf>> {
    let rd =
        std::fs::read_dir(dir).with_context(|| format!("cannot read folder {}", dir.display()))?;
    let mut files = Vec::new();
    for entry in rd {
        let path = entry
            .with_context(|| format!("cannot read folder {}", dir.display()))?
            .path();
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase());
        if path.is_file() && ext.is_some_and(|e| FRAME_EXTENSIONS.contains(&e.as_str())) {
            files.push(path);
        }
    }
    files.sort_by(|a, b| natural_cmp(&stem(a), &stem(b)));
    Ok(files)
}

pub fn stem(p: &Path) -> String {
    p.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// The last run of ASCII digits in a stem, as a number (`1815v` -> 1815).
pub fn last_digits(stem: &str) -> Option<u64> {
    let bytes = stem.as_bytes();
    let end = bytes.iter().rposition(|b| b.is_ascii_digit())? + 1;
    let start = bytes[..end]
        .iter()
        .rposition(|b| !b.is_ascii_digit())
        .map_or(0, |i| i + 1);
    stem[start..end].parse().ok()
}

fn natural_cmp(a: &str, b: &str) -> std::cmp::Ordering {
    match (last_digits(a), last_digits(b)) {
        (Some(x), Some(y)) if x != y => x.cmp(&y),
        _ => a.cmp(b),
    }
}

/// Pairs colour and thermal frames: by identical stem when every stem matches, otherwise by
/// the last run of digits. Frames without a partner are an error naming them, unless
/// `allow_unpaired`, when they are skipped.
pub fn pair_frames(
    color: &[PathBuf],
    thermal: &[PathBuf],
    allow_unpaired: bool,
) -> Result<Vec<FramePaths>> {
    let cs: Vec<String> = color.iter().map(|p| stem(p)).collect();
    let ts: Vec<String> = thermal.iter().map(|p| stem(p)).collect();
    let by_stem = cs.iter().any(|c| ts.contains(c));
    let key = |s: &str| -> Option<String> {
        if by_stem {
            Some(s.to_string())
        } else {
            last_digits(s).map(|d| d.to_string())
        }
    };
    let mut pairs = Vec::new();
    let mut unpaired: Vec<String> = Vec::new();
    let mut used = vec![false; thermal.len()];
    for (ci, c) in cs.iter().enumerate() {
        let k = key(c);
        let found = k
            .as_ref()
            .and_then(|k| (0..ts.len()).find(|&ti| !used[ti] && key(&ts[ti]).as_ref() == Some(k)));
        match found {
            Some(ti) => {
                used[ti] = true;
                pairs.push(FramePaths {
                    stem: c.clone(),
                    color: color[ci].clone(),
                    thermal: thermal[ti].clone(),
                });
            }
            None => unpaired.push(color[ci].display().to_string()),
        }
    }
    for (ti, u) in used.iter().enumerate() {
        if !u {
            unpaired.push(thermal[ti].display().to_string());
        }
    }
    if !unpaired.is_empty() && !allow_unpaired {
        let n = unpaired.len();
        let shown: Vec<&str> = unpaired.iter().take(5).map(|s| s.as_str()).collect();
        bail!(
            "{n} frame(s) have no partner in the other camera: {}{} (use --allow-unpaired to skip them)",
            shown.join(", "),
            if n > 5 { ", ..." } else { "" }
        );
    }
    Ok(pairs)
}

/// Lists and pairs `SEQ/color` with `SEQ/thermal` (or the given sub-folders of `root`).
pub fn pair_dirs(
    color_dir: &Path,
    thermal_dir: &Path,
    allow_unpaired: bool,
) -> Result<Vec<FramePaths>> {
    let color = list_frames(color_dir)?;
    let thermal = list_frames(thermal_dir)?;
    if color.is_empty() {
        bail!(
            "no frames in {} (expected PNG, JPEG, BMP or TIFF files)",
            color_dir.display()
        );
    }
    if thermal.is_empty() {
        bail!(
            "no frames in {} (expected PNG, JPEG, BMP or TIFF files)",
            thermal_dir.display()
        );
    }
    pair_frames(&color, &thermal, allow_unpaired)
}

fn open(path: &Path) -> Result<DynamicImage> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    if bytes.is_empty() {
        bail!("{} is empty (0 bytes)", path.display());
    }
    image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .with_context(|| format!("cannot read {}", path.display()))?
        .decode()
        .with_context(|| {
            format!(
                "cannot decode {} (corrupt or unsupported image)",
                path.display()
            )
        })
}

/// Reads a colour frame: RGB, or grey replicated, or RGBA with alpha dropped.
pub fn read_color(path: &Path) -> Result<RgbImage> {
    Ok(open(path)?.to_rgb8())
}

/// Reads a thermal frame: 8- or 16-bit grey kept as is; a 3-channel frame (palette or
/// replicated grey) is read as its luminance.
pub fn read_thermal(path: &Path) -> Result<ThermalImage> {
    Ok(match open(path)? {
        DynamicImage::ImageLuma8(i) => ThermalImage::U8(i),
        DynamicImage::ImageLuma16(i) => ThermalImage::U16(i),
        DynamicImage::ImageLumaA16(_)
        | DynamicImage::ImageRgb16(_)
        | DynamicImage::ImageRgba16(_) => {
            bail!(
                "{}: 16-bit colour is not a thermal format (expected 16-bit grey)",
                path.display()
            )
        }
        other => ThermalImage::U8(other.to_luma8()),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(s: &str) -> PathBuf {
        PathBuf::from(s)
    }

    #[test]
    fn pairs_by_identical_stem() {
        let c = [p("c/000001.png"), p("c/000002.png")];
        let t = [p("t/000002.png"), p("t/000001.png")];
        let pairs = pair_frames(&c, &t, false).unwrap();
        assert_eq!(pairs.len(), 2);
        assert_eq!(pairs[0].thermal, p("t/000001.png"));
    }

    #[test]
    fn pairs_tno_style_stems_by_last_digits() {
        let c = [p("visual/1815v.bmp"), p("visual/1816v.bmp")];
        let t = [p("thermal/1816i.bmp"), p("thermal/1815i.bmp")];
        let pairs = pair_frames(&c, &t, false).unwrap();
        assert_eq!(pairs[0].stem, "1815v");
        assert_eq!(pairs[0].thermal, p("thermal/1815i.bmp"));
    }

    #[test]
    fn unpaired_frames_are_named_unless_allowed() {
        let c = [p("c/1.png"), p("c/2.png"), p("c/3.png")];
        let t = [p("t/1.png"), p("t/2.png")];
        let e = pair_frames(&c, &t, false).unwrap_err().to_string();
        assert!(
            e.contains("c/3.png") && e.contains("--allow-unpaired"),
            "{e}"
        );
        assert_eq!(pair_frames(&c, &t, true).unwrap().len(), 2);
    }

    #[test]
    fn digits_and_natural_order() {
        assert_eq!(last_digits("frame_0042"), Some(42));
        assert_eq!(last_digits("20251006_103617"), Some(103617));
        assert_eq!(last_digits("abc"), None);
        let mut v = vec!["f10".to_string(), "f9".to_string()];
        v.sort_by(|a, b| natural_cmp(a, b));
        assert_eq!(v, vec!["f9", "f10"]);
    }
}
