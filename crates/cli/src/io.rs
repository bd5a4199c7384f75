//! File formats and safe writing: the correspondence CSV, sizes, and atomic output files.

use anyhow::{bail, Context, Result};
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use thermovis::geom::Correspondence;

/// Correspondences read from a CSV, with the optional `frame` column kept for grouping.
#[derive(Debug, Clone)]
pub struct PointTable {
    pub points: Vec<Correspondence>,
    /// Per point, the `frame` column's value (empty when the file has none).
    pub frames: Vec<String>,
}

/// Reads a CSV whose header includes `x_color,y_color,x_thermal,y_thermal` (other columns,
/// e.g. `frame`, are kept or ignored). Every bad row is an error naming the file and line.
pub fn read_points_csv(path: &Path) -> Result<PointTable> {
    let text = read_text(path)?;
    parse_points_csv(&text).with_context(|| format!("in {}", path.display()))
}

pub fn parse_points_csv(text: &str) -> Result<PointTable> {
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'));
    let Some((_, header)) = lines.next() else {
        bail!("the file is empty (expected a header with x_color,y_color,x_thermal,y_thermal)");
    };
    let names: Vec<String> = header
        .split(',')
        .map(|s| s.trim().trim_matches('"').to_ascii_lowercase())
        .collect();
    let col = |name: &str| names.iter().position(|n| n == name);
    let wanted = ["x_color", "y_color", "x_thermal", "y_thermal"];
    let missing: Vec<&str> = wanted
        .iter()
        .copied()
        .filter(|n| col(n).is_none())
        .collect();
    if !missing.is_empty() {
        bail!(
            "missing column(s) {} in the header '{}'",
            missing.join(", "),
            header.trim()
        );
    }
    let idx: Vec<usize> = wanted.iter().filter_map(|n| col(n)).collect();
    let frame_col = col("frame");
    let mut table = PointTable {
        points: Vec::new(),
        frames: Vec::new(),
    };
    for (lineno, line) in lines {
        let fields: Vec<&str> = line.split(',').map(|s| s.trim()).collect();
        let mut v = [0.0f64; 4];
        for (k, &i) in idx.iter().enumerate() {
            let raw = fields
                .get(i)
                .with_context(|| format!("line {}: missing field {}", lineno + 1, wanted[k]))?;
            let x: f64 = raw.parse().with_context(|| {
                format!(
                    "line {}: {} = '{raw}' is not a number",
                    lineno + 1,
                    wanted[k]
                )
            })?;
            if !x.is_finite() {
                bail!("line {}: {} = {raw} is not finite", lineno + 1, wanted[k]);
            }
            v[k] = x;
        }
        table
            .points
            .push(Correspondence::new(v[0], v[1], v[2], v[3]));
        table.frames.push(
            frame_col
                .and_then(|i| fields.get(i))
                .map(|s| s.to_string())
                .unwrap_or_default(),
        );
    }
    Ok(table)
}

/// Reads a text input (calibration, configuration, CSV): a zero-byte file or one that is not
/// UTF-8 (a binary file given by mistake) is an error naming the file.
pub fn read_text(path: &Path) -> Result<String> {
    let bytes = fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    if bytes.is_empty() {
        bail!("{} is empty (0 bytes)", path.display());
    }
    let text = String::from_utf8(bytes).map_err(|e| {
        anyhow::anyhow!(
            "{} is not a text file (invalid UTF-8 at byte {})",
            path.display(),
            e.utf8_error().valid_up_to()
        )
    })?;
    // A byte-order mark (spreadsheets and some editors write one) is no part of the text: in
    // a CSV it was read into the first column's name, which then went missing.
    let text = match text.strip_prefix('\u{feff}') {
        Some(rest) => rest.to_string(),
        None => text,
    };
    if text.is_empty() {
        bail!("{} is empty (a byte-order mark alone)", path.display());
    }
    Ok(text)
}

/// Parses a number given on the command line (the ranges are the caller's).
pub fn parse_number(s: &str) -> Result<f64, String> {
    s.trim()
        .parse()
        .map_err(|_| format!("'{s}' is not a number"))
}

/// Parses `WxH` (e.g. `640x480`).
pub fn parse_size(s: &str) -> Result<[u32; 2], String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("'{s}' is not a size like 640x480"))?;
    let w: u32 = w
        .trim()
        .parse()
        .map_err(|_| format!("'{s}': width '{w}' is not a whole number"))?;
    let h: u32 = h
        .trim()
        .parse()
        .map_err(|_| format!("'{s}': height '{h}' is not a whole number"))?;
    if w == 0 || h == 0 {
        return Err(format!("'{s}': width and height must be positive"));
    }
    Ok([w, h])
}

/// Encodes an image as PNG in memory (`path` only names it in errors).
pub fn encode_png<P>(path: &Path, img: &image::ImageBuffer<P, Vec<P::Subpixel>>) -> Result<Vec<u8>>
where
    P: image::PixelWithColorType,
    [P::Subpixel]: image::EncodableLayout,
{
    use image::codecs::png::{CompressionType, FilterType, PngEncoder};
    let mut bytes = Vec::new();
    // Fast deflate: rendered frames are written every frame, and the default level costs
    // several times the encode time for a few per cent of size.
    let enc = PngEncoder::new_with_quality(&mut bytes, CompressionType::Fast, FilterType::Adaptive);
    img.write_with_encoder(enc)
        .with_context(|| format!("cannot encode {}", path.display()))?;
    Ok(bytes)
}

/// Writes an image as PNG into a folder this run owns (the staging folder `segment` moves
/// into place whole when the run ends): no temporary file and no sync per file, since it is
/// the folder that appears atomically.
pub fn write_png_staged<P>(path: &Path, img: &image::ImageBuffer<P, Vec<P::Subpixel>>) -> Result<()>
where
    P: image::PixelWithColorType,
    [P::Subpixel]: image::EncodableLayout,
{
    write_staged(path, &encode_png(path, img)?)
}

/// [`write_png_staged`] for a 0/255 mask, through the run-length encoder of
/// [`crate::mask_png`] (`image`'s encoder for an image without pixels, whose error it gives).
pub fn write_mask_staged(path: &Path, mask: &image::GrayImage) -> Result<()> {
    let bytes = match crate::mask_png::encode_gray_png(mask) {
        Some(bytes) => bytes,
        None => encode_png(path, mask)?,
    };
    write_staged(path, &bytes)
}

/// Writes a file into a folder this run owns (see [`write_png_staged`]).
pub fn write_staged(path: &Path, bytes: &[u8]) -> Result<()> {
    fs::write(path, bytes).with_context(|| format!("cannot write {}", path.display()))
}

/// Writes an image as PNG, atomically, replacing an earlier output of the same run.
pub fn write_png<P>(path: &Path, img: &image::ImageBuffer<P, Vec<P::Subpixel>>) -> Result<()>
where
    P: image::PixelWithColorType,
    [P::Subpixel]: image::EncodableLayout,
{
    write_atomic(path, &encode_png(path, img)?, true, &[])
}

/// The folder `path` will be written in (`.` for a bare name), which must exist.
pub fn existing_parent(path: &Path) -> Result<PathBuf> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    if !dir.is_dir() {
        bail!(
            "cannot write {}: folder {} does not exist",
            path.display(),
            dir.display()
        );
    }
    Ok(dir)
}

/// Writes `bytes` to `path` through a temporary file in the same folder and a rename, so an
/// interrupted run never leaves a half-written file. Refuses to replace an existing file
/// unless `force`, and never writes one of `inputs`, into one of them, or over anything but a
/// regular file ([`check_output_file`]).
pub fn write_atomic(path: &Path, bytes: &[u8], force: bool, inputs: &[&Path]) -> Result<()> {
    check_output_file(path, force, inputs)?;
    let dir = existing_parent(path)?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    let result = (|| -> std::io::Result<()> {
        let mut f = fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = fs::remove_file(&tmp);
        return Err(e).with_context(|| format!("cannot write {}", path.display()));
    }
    Ok(())
}

/// Errors unless `path` may take a new output file (see [`write_atomic`]): it is none of
/// `inputs` (files or folders) and lies inside none of them, even with `force`; where
/// something is there already, it is replaced only with `force`, and only a regular file: a
/// symbolic link, a device or a pipe stays (the rename would put a file in its place, and a
/// link's target, perhaps an input, would not get the output).
pub fn check_output_file(path: &Path, force: bool, inputs: &[&Path]) -> Result<()> {
    let target = resolve(path);
    for input in inputs {
        let input_at = resolve(input);
        if target == input_at {
            bail!(
                "refusing to write {}: it is one of the inputs",
                path.display()
            );
        }
        if target.starts_with(&input_at) {
            bail!(
                "refusing to write {}: it lies inside the input {}",
                path.display(),
                input.display()
            );
        }
    }
    let Ok(meta) = fs::symlink_metadata(path) else {
        return Ok(());
    };
    let kind = meta.file_type();
    if !kind.is_file() {
        let what = if kind.is_symlink() {
            "a symbolic link (give the path it points to)"
        } else if kind.is_dir() {
            "a folder"
        } else {
            "not a regular file (a device, a pipe or a socket)"
        };
        bail!("refusing to replace {}: it is {what}", path.display());
    }
    if !force {
        bail!(
            "{} already exists (use --force to replace it)",
            path.display()
        );
    }
    Ok(())
}

/// `path` made absolute with symbolic links and `..` resolved, also where it does not exist
/// yet: its nearest existing ancestor is canonicalised and the rest appended (so that an
/// output to be created inside an input folder is recognised as such).
pub fn resolve(path: &Path) -> PathBuf {
    let abs = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
    let mut rest = Vec::new();
    let mut base = abs.as_path();
    loop {
        if let Ok(c) = fs::canonicalize(base) {
            return rest.iter().rev().fold(c, |p, name| p.join(name));
        }
        match (base.parent(), base.file_name()) {
            (Some(parent), Some(name)) => {
                rest.push(name.to_os_string());
                base = parent;
            }
            _ => return abs,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_path_still_to_be_made_resolves_under_its_existing_ancestor() {
        let dir = std::env::temp_dir().join(format!("tv-resolve-{}", std::process::id()));
        fs::create_dir_all(dir.join("seq")).unwrap();
        let canon = fs::canonicalize(&dir).unwrap();
        assert_eq!(resolve(&dir.join("seq/out/a")), canon.join("seq/out/a"));
        assert_eq!(resolve(&dir.join("seq/../x")), canon.join("x"));
        assert!(resolve(&dir.join("seq/new")).starts_with(resolve(&dir.join("seq"))));
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn csv_with_extra_columns_and_any_order() {
        let t = parse_points_csv("frame,y_color,x_color,x_thermal,y_thermal,extra\nf1,2,1,3,4,z\n")
            .unwrap();
        assert_eq!(t.points.len(), 1);
        assert_eq!(t.points[0], Correspondence::new(1.0, 2.0, 3.0, 4.0));
        assert_eq!(t.frames[0], "f1");
    }

    #[test]
    fn csv_errors_name_the_line_and_column() {
        let e = parse_points_csv("x_color,y_color,x_thermal\n1,2,3\n").unwrap_err();
        assert!(format!("{e:#}").contains("y_thermal"), "{e:#}");
        let e = parse_points_csv("x_color,y_color,x_thermal,y_thermal\n1,2,3,4\n1,NaN,3,4\n")
            .unwrap_err();
        assert!(format!("{e:#}").contains("line 3"), "{e:#}");
        let e = parse_points_csv("x_color,y_color,x_thermal,y_thermal\n1,2,abc,4\n").unwrap_err();
        assert!(format!("{e:#}").contains("x_thermal"), "{e:#}");
        assert!(parse_points_csv("").is_err());
    }

    /// A CSV saved with a byte-order mark reads as without one (the mark was read into the
    /// first column's name, which then went missing).
    #[test]
    fn a_byte_order_mark_is_not_text() {
        let dir = std::env::temp_dir().join(format!("tv-bom-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let csv = dir.join("points.csv");
        fs::write(
            &csv,
            "\u{feff}x_color,y_color,x_thermal,y_thermal\n1,2,3,4\n",
        )
        .unwrap();
        let t = read_points_csv(&csv).unwrap();
        assert_eq!(t.points, vec![Correspondence::new(1.0, 2.0, 3.0, 4.0)]);
        fs::write(&csv, "\u{feff}").unwrap();
        let e = read_text(&csv).unwrap_err().to_string();
        assert!(e.contains("is empty (a byte-order mark alone)"), "{e}");
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn sizes() {
        assert_eq!(parse_size("640x480"), Ok([640, 480]));
        assert!(parse_size("640").is_err());
        assert!(parse_size("0x3").is_err());
        assert!(parse_size("axb").is_err());
    }
}
