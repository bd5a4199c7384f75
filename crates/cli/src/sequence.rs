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
        if !ext.is_some_and(|e| FRAME_EXTENSIONS.contains(&e.as_str())) {
            continue;
        }
        match std::fs::metadata(&path) {
            Ok(m) if m.is_file() => files.push(path),
            Ok(_) => {}
            // A link to nothing: a frame that went missing (say, a moved dataset), not a
            // file to pass over; skipped, the pairs would shift without a word.
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => bail!(
                "{} is a symbolic link to a missing file ({})",
                path.display(),
                std::fs::read_link(&path)
                    .map(|t| t.display().to_string())
                    .unwrap_or_else(|e| e.to_string())
            ),
            // A link loop, a permission refused: the frame cannot be read.
            Err(e) => bail!("cannot read {}: {e}", path.display()),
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

/// The last run of ASCII digits in a stem, as the number it writes: without its leading
/// zeros, of any length (`1815v` -> "1815", `frame_0042` -> "42", `f000` -> "0"). Kept as
/// digits, not parsed, so that runs past 20 digits (a timestamp in nanoseconds with a
/// counter) pair and sort as the shorter ones do.
pub fn last_digits(stem: &str) -> Option<&str> {
    let bytes = stem.as_bytes();
    let end = bytes.iter().rposition(|b| b.is_ascii_digit())? + 1;
    let start = bytes[..end]
        .iter()
        .rposition(|b| !b.is_ascii_digit())
        .map_or(0, |i| i + 1);
    let run = &stem[start..end];
    let zeros = run.bytes().take_while(|&b| b == b'0').count();
    // All zeros: the last one stands for the number.
    Some(&run[zeros.min(run.len() - 1)..])
}

/// Numeric order of digits without leading zeros: shorter is smaller, then digit by digit.
fn numeric_cmp(x: &str, y: &str) -> std::cmp::Ordering {
    (x.len(), x).cmp(&(y.len(), y))
}

fn natural_cmp(a: &str, b: &str) -> std::cmp::Ordering {
    match (last_digits(a), last_digits(b)) {
        (Some(x), Some(y)) if x != y => numeric_cmp(x, y),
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
    let thermal_stems: std::collections::HashSet<&str> = ts.iter().map(|s| s.as_str()).collect();
    let by_stem = cs.iter().any(|c| thermal_stems.contains(c.as_str()));
    let key = |s: &str| -> Option<String> {
        if by_stem {
            Some(s.to_string())
        } else {
            last_digits(s).map(str::to_string)
        }
    };
    // Each key's thermal frames in their order, taken from the front (one look-up a colour
    // frame, where a scan of every thermal frame made 10 000 pairs a minute's work).
    let mut by_key: std::collections::HashMap<String, std::collections::VecDeque<usize>> =
        std::collections::HashMap::new();
    for (ti, t) in ts.iter().enumerate() {
        if let Some(k) = key(t) {
            by_key.entry(k).or_default().push_back(ti);
        }
    }
    let mut pairs = Vec::new();
    let mut unpaired: Vec<String> = Vec::new();
    let mut used = vec![false; thermal.len()];
    for (ci, c) in cs.iter().enumerate() {
        let found = key(c).and_then(|k| by_key.get_mut(&k)?.pop_front());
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

/// Sub-folder name words read as the colour stream (public datasets: `visual` (TNO),
/// `vi`/`visible` (LLVIP, VIFB, KAIST), `rgb` (LITIV 2018), `syncrgb` (VAP trimodal)).
pub const COLOR_DIR_WORDS: [&str; 9] = [
    "color", "colour", "rgb", "visible", "visual", "vi", "vis", "syncrgb", "optical",
];
/// Sub-folder name words read as the thermal stream (`thermal` (TNO), `ir`/`infrared`
/// (LLVIP, VIFB), `lwir` (KAIST, LITIV 2018), `synct` (VAP trimodal)).
pub const THERMAL_DIR_WORDS: [&str; 7] =
    ["thermal", "ir", "infrared", "lwir", "synct", "thermo", "ti"];
/// Words that mark a folder as not a frame stream (ground truth, masks, background).
const SKIP_DIR_WORDS: [&str; 6] = ["gt", "groundtruth", "mask", "masks", "background", "calib"];

fn words(name: &str) -> Vec<String> {
    name.to_ascii_lowercase()
        .split(|c: char| !c.is_ascii_alphanumeric())
        .filter(|w| !w.is_empty())
        .map(str::to_string)
        .collect()
}

/// The colour and thermal folders of a sequence: `color/` and `thermal/` (the contract),
/// else the one sub-folder whose name has a colour word and the one with a thermal word
/// (`visual/` + `thermal/`, `vi/` + `ir/`, `visible/` + `lwir/`, `Train_LLVIP_vi/` + ...).
/// Several candidates are an error naming them (give `--color-dir` and `--thermal-dir`).
pub fn stream_dirs(seq: &Path) -> Result<(PathBuf, PathBuf)> {
    let (c, t) = (seq.join("color"), seq.join("thermal"));
    if c.is_dir() && t.is_dir() {
        return Ok((c, t));
    }
    let rd =
        std::fs::read_dir(seq).with_context(|| format!("cannot read folder {}", seq.display()))?;
    let mut dirs: Vec<PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_dir())
        .collect();
    dirs.sort();
    let pick = |vocab: &[&str], other: &[&str]| -> Vec<PathBuf> {
        dirs.iter()
            .filter(|d| {
                let w = words(
                    &d.file_name()
                        .map(|n| n.to_string_lossy())
                        .unwrap_or_default(),
                );
                w.iter().any(|x| vocab.contains(&x.as_str()))
                    && !w.iter().any(|x| other.contains(&x.as_str()))
                    && !w.iter().any(|x| SKIP_DIR_WORDS.contains(&x.as_str()))
            })
            .cloned()
            .collect()
    };
    let colors = pick(&COLOR_DIR_WORDS, &THERMAL_DIR_WORDS);
    let thermals = pick(&THERMAL_DIR_WORDS, &COLOR_DIR_WORDS);
    let names = |v: &[PathBuf]| {
        v.iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    };
    match (colors.as_slice(), thermals.as_slice()) {
        ([c], [t]) => Ok((c.clone(), t.clone())),
        ([], _) | (_, []) => bail!(
            "no colour and thermal folders in {} (expected color/ and thermal/, or names like visual, vi, rgb, visible / thermal, ir, lwir, infrared)",
            seq.display()
        ),
        _ => bail!(
            "several colour or thermal folders in {}: colour {}; thermal {} (choose with --color-dir and --thermal-dir)",
            seq.display(),
            names(&colors),
            names(&thermals)
        ),
    }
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

/// Largest frame side accepted: a corrupt header claiming a huge image is an error, not a
/// multi-gigabyte allocation.
pub const MAX_FRAME_SIDE: u32 = 16384;
/// Largest decoder allocation, bytes.
pub const MAX_FRAME_ALLOC: u64 = 1 << 30;

/// The decoder's limits: frame sides and allocations.
fn decode_limits(max_side: u32, max_alloc: u64) -> image::Limits {
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(max_side);
    limits.max_image_height = Some(max_side);
    limits.max_alloc = Some(max_alloc);
    limits
}

/// Decodes an image file's bytes; `name` names it in errors.
pub fn decode_image(
    bytes: &[u8],
    name: &str,
    max_side: u32,
    max_alloc: u64,
) -> Result<DynamicImage> {
    if bytes.is_empty() {
        bail!("{name} is empty (0 bytes)");
    }
    let mut reader = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .with_context(|| format!("cannot read {name}"))?;
    reader.limits(decode_limits(max_side, max_alloc));
    reader
        .decode()
        .with_context(|| format!("cannot decode {name} (corrupt or unsupported image)"))
}

/// Reads a colour frame: RGB, or grey replicated, or RGBA with alpha dropped; 16-bit colour
/// is reduced to 8 bits.
pub fn read_color(path: &Path) -> Result<RgbImage> {
    read_color_reusing(path, None)
}

/// [`read_color`], decoding into `spare`'s buffer where the file is an 8-bit RGB PNG (the
/// usual frame): a fresh buffer per frame is zeroed before the decoder overwrites it, and at
/// frame sizes the allocator maps it anew each time, paying a page fault per 4 KiB.
pub fn read_color_reusing(path: &Path, spare: Option<RgbImage>) -> Result<RgbImage> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    let spare = spare.map(|i| i.into_raw()).unwrap_or_default();
    if let Some((w, h, buf)) = decode_png_into(&bytes, image::ColorType::Rgb8, spare) {
        if let Some(img) = RgbImage::from_raw(w, h, buf) {
            return Ok(img);
        }
    }
    let name = path.display().to_string();
    // `into_rgb8` moves an RGB frame's buffer out (`to_rgb8` would copy it).
    Ok(decode_image(&bytes, &name, MAX_FRAME_SIDE, MAX_FRAME_ALLOC)?.into_rgb8())
}

/// Reads a thermal frame: 8- or 16-bit grey kept as is; a 3-channel frame (palette or
/// replicated grey) is read as its luminance.
pub fn read_thermal(path: &Path) -> Result<ThermalImage> {
    read_thermal_reusing(path, None)
}

/// [`read_thermal`], decoding an 8-bit grey PNG into `spare`'s buffer (see
/// [`read_color_reusing`]).
pub fn read_thermal_reusing(path: &Path, spare: Option<ThermalImage>) -> Result<ThermalImage> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    let spare = match spare {
        Some(ThermalImage::U8(i)) => i.into_raw(),
        _ => Vec::new(),
    };
    if let Some((w, h, buf)) = decode_png_into(&bytes, image::ColorType::L8, spare) {
        if let Some(img) = GrayImage::from_raw(w, h, buf) {
            return Ok(ThermalImage::U8(img));
        }
    }
    let name = path.display().to_string();
    thermal_image(
        decode_image(&bytes, &name, MAX_FRAME_SIDE, MAX_FRAME_ALLOC)?,
        &name,
    )
}

/// Decodes a PNG of colour type `want` into `buf` (resized, never zeroed first: the decoder
/// writes every byte). `None` for anything else, or on any error, so that the general path
/// reads the file and reports what is wrong with it.
fn decode_png_into(
    bytes: &[u8],
    want: image::ColorType,
    mut buf: Vec<u8>,
) -> Option<(u32, u32, Vec<u8>)> {
    use image::ImageDecoder;
    if !bytes.starts_with(b"\x89PNG\r\n\x1a\n") {
        return None;
    }
    // The limits go in at construction: the header's ancillary chunks (a compressed ICC
    // profile, text) are read then, and the PNG decoder caps their allocations by them.
    let limits = decode_limits(MAX_FRAME_SIDE, MAX_FRAME_ALLOC);
    let dec =
        image::codecs::png::PngDecoder::with_limits(std::io::Cursor::new(bytes), limits).ok()?;
    if dec.color_type() != want || dec.total_bytes() > MAX_FRAME_ALLOC {
        return None;
    }
    let (w, h) = dec.dimensions();
    let n = usize::try_from(dec.total_bytes()).ok()?;
    buf.resize(n, 0);
    dec.read_image(&mut buf).ok()?;
    Some((w, h, buf))
}

/// A decoded image as a thermal frame (see [`read_thermal`]).
pub fn thermal_image(img: DynamicImage, name: &str) -> Result<ThermalImage> {
    Ok(match img {
        DynamicImage::ImageLuma8(i) => ThermalImage::U8(i),
        DynamicImage::ImageLuma16(i) => ThermalImage::U16(i),
        DynamicImage::ImageLumaA16(_)
        | DynamicImage::ImageRgb16(_)
        | DynamicImage::ImageRgba16(_) => {
            bail!("{name}: 16-bit colour is not a thermal format (expected 16-bit grey)")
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
        assert_eq!(last_digits("frame_0042"), Some("42"));
        assert_eq!(last_digits("20251006_103617"), Some("103617"));
        assert_eq!(last_digits("f000"), Some("0"));
        assert_eq!(last_digits("abc"), None);
        let mut v = vec!["f10".to_string(), "f9".to_string(), "f009".to_string()];
        v.sort_by(|a, b| natural_cmp(a, b));
        assert_eq!(v, vec!["f009", "f9", "f10"]);
        // Past u64 (20 digits and more): still numbers, in their order.
        let big = "v18446744073709551616";
        assert_eq!(last_digits(big), Some("18446744073709551616"));
        let mut v: Vec<String> = ["f100000000000000000000", "f99999999999999999999", "f2"]
            .map(String::from)
            .to_vec();
        v.sort_by(|a, b| natural_cmp(a, b));
        assert_eq!(
            v,
            vec!["f2", "f99999999999999999999", "f100000000000000000000"]
        );
    }

    /// A frame that is a link to nothing is an error naming it and its target (skipped, the
    /// pairs shifted without a word); a link to a frame is read as the frame.
    #[test]
    fn a_link_to_a_missing_frame_is_an_error() {
        let dir = std::env::temp_dir().join(format!("tv-dangling-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        image::GrayImage::new(2, 2)
            .save(dir.join("000000.png"))
            .unwrap();
        std::os::unix::fs::symlink(dir.join("000000.png"), dir.join("000001.png")).unwrap();
        assert_eq!(list_frames(&dir).unwrap().len(), 2);
        std::os::unix::fs::symlink(dir.join("gone.png"), dir.join("000002.png")).unwrap();
        let e = list_frames(&dir).unwrap_err().to_string();
        assert!(
            e.contains("000002.png is a symbolic link to a missing file") && e.contains("gone.png"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// Frames pair by the number their last digits write, however long, leading zeros aside;
    /// a number twice in one camera pairs in order.
    #[test]
    fn pairs_by_long_digit_runs_and_leading_zeros() {
        let c = [
            p("c/v18446744073709551616.png"),
            p("c/v18446744073709551617.png"),
            p("c/v0007.png"),
            p("c/w0007.png"),
        ];
        let t = [
            p("t/i18446744073709551617.png"),
            p("t/i7.png"),
            p("t/i18446744073709551616.png"),
            p("t/j07.png"),
        ];
        let pairs = pair_frames(&c, &t, false).unwrap();
        let got: Vec<(&str, PathBuf)> = pairs
            .iter()
            .map(|f| (f.stem.as_str(), f.thermal.clone()))
            .collect();
        assert_eq!(
            got,
            vec![
                ("v18446744073709551616", p("t/i18446744073709551616.png")),
                ("v18446744073709551617", p("t/i18446744073709551617.png")),
                ("v0007", p("t/i7.png")),
                ("w0007", p("t/j07.png")),
            ]
        );
    }

    fn real_data() -> Option<PathBuf> {
        let d = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data"));
        d.is_dir().then_some(d)
    }

    #[test]
    fn folder_aliases() {
        let d = std::env::temp_dir().join(format!("thermovis-alias-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        for (c, t) in [("visible", "lwir"), ("VI", "IR"), ("rgb", "lwir_gt_masks")] {
            let s = d.join(format!("{c}-{t}"));
            std::fs::create_dir_all(s.join(c)).unwrap();
            std::fs::create_dir_all(s.join(t)).unwrap();
            if t.contains("gt") {
                // A ground-truth folder is not a stream.
                assert!(stream_dirs(&s).is_err());
                std::fs::create_dir_all(s.join("lwir")).unwrap();
                assert_eq!(stream_dirs(&s).unwrap().1, s.join("lwir"));
            } else {
                assert_eq!(stream_dirs(&s).unwrap(), (s.join(c), s.join(t)));
            }
        }
        let s = d.join("two");
        for n in ["Train_vi", "Test_vi", "Train_ir", "Test_ir"] {
            std::fs::create_dir_all(s.join(n)).unwrap();
        }
        let e = stream_dirs(&s).unwrap_err().to_string();
        assert!(e.contains("Test_vi") && e.contains("--color-dir"), "{e}");
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn real_dataset_layouts_pair_in_place() {
        let Some(data) = real_data() else {
            thermovis::test_support::skip(format_args!("skipping: ../shared/data not found"));
            return;
        };
        // (folder, pairs expected, a colour/thermal stem pair)
        for (seq, n, stems) in [
            ("tno/seq7400", 23, ("7400v", "7400i")),
            ("tno/Nato_camp_sequence", 32, ("1800v", "1800i")),
            ("tno/Tree_sequence", 19, ("4900v", "4900i")),
            ("vifb", 21, ("carLight", "carLight")),
            ("zed-lepton", 51, ("20251006_103617", "20251006_103617")),
        ] {
            let dir = data.join(seq);
            if !dir.is_dir() {
                thermovis::test_support::skip(format_args!("skipping {seq}: absent"));
                continue;
            }
            let (c, t) = stream_dirs(&dir).unwrap();
            let pairs = pair_dirs(&c, &t, false).unwrap();
            assert_eq!(pairs.len(), n, "{seq}");
            assert_eq!(
                (stem(&pairs[0].color), stem(&pairs[0].thermal)),
                (stems.0.to_string(), stems.1.to_string()),
                "{seq}"
            );
            // Every frame decodes; LLVIP/VIFB-style 3-channel thermal is read by luminance.
            let t0 = read_thermal(&pairs[0].thermal).unwrap();
            let c0 = read_color(&pairs[0].color).unwrap();
            assert!(t0.dimensions().0 > 0 && c0.width() > 0);
        }
        // LLVIP's sample has train and test folders: ambiguous in place, paired per split.
        let llvip = data.join("llvip");
        if llvip.is_dir() {
            assert!(stream_dirs(&llvip).is_err());
            let pairs = pair_dirs(
                &llvip.join("Test_LLVIP_vi"),
                &llvip.join("Test_LLVIP_ir"),
                false,
            )
            .unwrap();
            assert_eq!(pairs.len(), 12);
            let t = read_thermal(&pairs[0].thermal).unwrap();
            assert!(matches!(t, ThermalImage::U8(_)));
            assert_eq!(t.dimensions(), (1280, 1024));
        }
    }

    /// A scratch folder of this test's own under the system's temporary folder.
    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("thermovis-seq-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn frames_decode_into_the_spare_buffer_and_read_as_before() {
        let d = scratch("reuse");
        let rgb = RgbImage::from_fn(37, 11, |x, y| image::Rgb([x as u8 * 7, y as u8 * 23, 5]));
        let grey = GrayImage::from_fn(37, 11, |x, y| Luma([(x * y) as u8]));
        let (c, t) = (d.join("c.png"), d.join("t.png"));
        rgb.save(&c).unwrap();
        grey.save(&t).unwrap();

        // Into the spare's allocation, with the pixels the general decoder gives.
        let spare = RgbImage::new(37, 11);
        let at = spare.as_raw().as_ptr();
        let got = read_color_reusing(&c, Some(spare)).unwrap();
        assert_eq!(got.as_raw().as_ptr(), at, "decoded into the spare buffer");
        assert_eq!(got, rgb);
        assert_eq!(got, open_general(&c).into_rgb8());
        let spare = ThermalImage::U8(GrayImage::new(37, 11));
        let got = read_thermal_reusing(&t, Some(spare)).unwrap();
        assert!(matches!(&got, ThermalImage::U8(g) if *g == grey));

        // A spare of another size is resized; other kinds of file take the general path.
        let got = read_color_reusing(&c, Some(RgbImage::new(3, 2))).unwrap();
        assert_eq!(got, rgb);
        let as_colour = read_color_reusing(&t, Some(RgbImage::new(37, 11))).unwrap();
        assert_eq!(as_colour, open_general(&t).into_rgb8());
        let as_thermal = read_thermal_reusing(&c, None).unwrap();
        assert!(matches!(as_thermal, ThermalImage::U8(_)));

        // A header claiming a frame beyond the size limit is refused, as by the general path.
        let huge = d.join("huge.png");
        let mut big = Vec::new();
        image::ImageEncoder::write_image(
            image::codecs::png::PngEncoder::new(&mut big),
            &[0u8; 3],
            1,
            1,
            image::ExtendedColorType::Rgb8,
        )
        .unwrap();
        // IHDR's width is bytes 16..20; its CRC is not checked by default.
        big[16..20].copy_from_slice(&(MAX_FRAME_SIDE + 1).to_be_bytes());
        std::fs::write(&huge, &big).unwrap();
        let e = read_color_reusing(&huge, Some(RgbImage::new(37, 11))).unwrap_err();
        assert!(format!("{e:#}").contains("huge.png"), "{e:#}");

        // A damaged PNG is still an error that names the file.
        let bad = d.join("bad.png");
        let mut bytes = std::fs::read(&c).unwrap();
        bytes.truncate(bytes.len() / 2);
        std::fs::write(&bad, bytes).unwrap();
        let e = read_color_reusing(&bad, Some(RgbImage::new(37, 11))).unwrap_err();
        assert!(format!("{e:#}").contains("bad.png"), "{e:#}");
        let _ = std::fs::remove_dir_all(&d);
    }

    fn open_general(path: &Path) -> DynamicImage {
        let bytes = std::fs::read(path).unwrap();
        decode_image(&bytes, "test", MAX_FRAME_SIDE, MAX_FRAME_ALLOC).unwrap()
    }
}
