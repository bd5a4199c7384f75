//! The element's processing, free of GStreamer: the same steps as `thermovis segment`
//! (crates/cli/src/commands/segment.rs) on a stream instead of a folder, so the element's masks
//! are bit-identical to the CLI's on the same frames (paper §6, the two-tier pipeline of
//! `thermovis::fuse::Pipeline`).
//!
//! - Training: the first `train_frames` pairs (at least 1) are held back; once that many have
//!   arrived (or the stream ends) the colour codebook is trained on them and the thermal model by
//!   the per-pixel median (a plain mean below 3 frames), exactly as `segment` does for a sequence
//!   without `background/`. Then every held pair is processed and emitted, so the output has one
//!   frame per input pair, the training frames included, only later.
//! - Privacy: the colour frame with the privacy mask of the frame's privacy evidence hidden
//!   (`Pipeline::hide_people`: `FrameOutput::privacy_evidence`, the fused mask with each
//!   object's thermal support, its holes filled and grown by the CLI's default margin), as
//!   `segment --privacy` hides, or the frame unchanged for [`PrivacyChoice::None`].

use image::{GrayImage, RgbImage};
use thermovis::bgs::{CodebookModel, ColorFrame, Gray16Image, ThermalFrame, ThermalModel};
use thermovis::calib::Calibration;
use thermovis::fuse::{Method, ObjectReport, Pipeline, PipelineConfig, RigGeometry};
use thermovis::geom::{ColorPx, Homography, ThermalPx};
use thermovis::privacy::{PrivacyMode, DEFAULT_PRIVACY_MARGIN_PX};
use thermovis::{Error, Mask, Result};

/// Default number of pairs the background models are trained on (the CLI's `--train-frames`).
pub const DEFAULT_TRAIN_FRAMES: u32 = 30;
/// Blur radius of the `blur` privacy mode (the CLI's value).
pub const PRIVACY_BLUR_RADIUS: u32 = 8;
/// Block size of the `pixelate` privacy mode (the CLI's value).
pub const PRIVACY_PIXELATE_BLOCK: u32 = 12;

/// A thermal frame owned by the element.
#[derive(Debug, Clone, PartialEq)]
pub enum ThermalOwned {
    U8(GrayImage),
    U16(Gray16Image),
}

impl ThermalOwned {
    pub fn as_frame(&self) -> ThermalFrame<'_> {
        match self {
            ThermalOwned::U8(i) => ThermalFrame::U8(i),
            ThermalOwned::U16(i) => ThermalFrame::U16(i),
        }
    }

    pub fn dimensions(&self) -> (u32, u32) {
        match self {
            ThermalOwned::U8(i) => i.dimensions(),
            ThermalOwned::U16(i) => i.dimensions(),
        }
    }
}

/// The element's `privacy` property.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PrivacyChoice {
    #[default]
    None,
    Fill,
    Remove,
    Blur,
    Pixelate,
}

impl PrivacyChoice {
    /// The library's mode, with the CLI's parameters.
    pub fn mode(self) -> Option<PrivacyMode> {
        match self {
            PrivacyChoice::None => None,
            PrivacyChoice::Fill => Some(PrivacyMode::default()),
            PrivacyChoice::Remove => Some(PrivacyMode::Remove),
            PrivacyChoice::Blur => Some(PrivacyMode::Blur {
                radius: PRIVACY_BLUR_RADIUS,
            }),
            PrivacyChoice::Pixelate => Some(PrivacyMode::Pixelate {
                block: PRIVACY_PIXELATE_BLOCK,
            }),
        }
    }
}

/// Where the rig geometry comes from.
#[derive(Debug, Clone)]
pub enum GeometrySource {
    /// Pixel-aligned streams of one size.
    Registered,
    /// A calibration file; `source` names it in errors.
    Calibrated {
        calib: Box<Calibration>,
        source: String,
    },
}

/// Everything the element reads from its properties when it starts.
#[derive(Debug, Clone)]
pub struct FuserSettings {
    pub geometry: GeometrySource,
    pub method: Method,
    pub privacy: PrivacyChoice,
    pub train_frames: usize,
    pub config: PipelineConfig,
}

impl FuserSettings {
    /// The global thermal → colour homography `--method warp` needs (identity when registered).
    fn warp(&self) -> Result<Option<Homography<ThermalPx, ColorPx>>> {
        if self.method != Method::Warp {
            return Ok(None);
        }
        match &self.geometry {
            GeometrySource::Registered => Ok(Some(Homography::identity())),
            GeometrySource::Calibrated { calib, source } => calib.warp.map(Some).ok_or_else(|| {
                Error::invalid(
                    format!("calibration {source}"),
                    "has no [warp] homography for method warp",
                )
            }),
        }
    }

    /// Errors, naming both sizes, unless frames of these sizes fit the geometry.
    pub fn check_sizes(
        &self,
        color: Option<(u32, u32)>,
        thermal: Option<(u32, u32)>,
    ) -> Result<()> {
        match &self.geometry {
            GeometrySource::Registered => {
                if let (Some(c), Some(t)) = (color, thermal) {
                    if c != t {
                        return Err(Error::invalid(
                            "registered=true",
                            format!(
                                "needs streams of one size, but colour is {}x{} and thermal {}x{}",
                                c.0, c.1, t.0, t.1
                            ),
                        ));
                    }
                }
                Ok(())
            }
            GeometrySource::Calibrated { calib, source } => {
                for (what, got, want) in [
                    ("colour", color, calib.color_size),
                    ("thermal", thermal, calib.thermal_size),
                ] {
                    if let Some(g) = got {
                        if [g.0, g.1] != want {
                            return Err(Error::SizeMismatch {
                                what: format!(
                                    "{what} stream (calibration {source} is for colour {}x{}, thermal {}x{})",
                                    calib.color_size[0],
                                    calib.color_size[1],
                                    calib.thermal_size[0],
                                    calib.thermal_size[1]
                                ),
                                got_w: g.0,
                                got_h: g.1,
                                want_w: want[0],
                                want_h: want[1],
                            });
                        }
                    }
                }
                Ok(())
            }
        }
    }

    fn geometry_for(&self, color: (u32, u32), thermal: (u32, u32)) -> Result<RigGeometry> {
        self.check_sizes(Some(color), Some(thermal))?;
        match &self.geometry {
            GeometrySource::Registered => Ok(RigGeometry::registered([color.0, color.1])),
            GeometrySource::Calibrated { calib, .. } => RigGeometry::calibrated(calib),
        }
    }
}

/// One processed frame pair. `tag` is whatever the caller attached (the element: timestamps).
#[derive(Debug, Clone)]
pub struct Output<T> {
    pub tag: T,
    /// Index of the pair in the stream, from 0.
    pub frame: u64,
    /// The method's mask, colour view, 0/255.
    pub mask: Mask,
    /// The colour frame, privacy-rendered when a privacy mode is set.
    pub video: RgbImage,
    pub objects: Vec<ObjectReport>,
}

impl<T> Output<T> {
    /// The tracks side stream's line for this frame (no newline).
    pub fn tracks_json(&self, pts_ns: Option<u64>) -> String {
        serde_json::json!({ "frame": self.frame, "pts": pts_ns, "objects": self.objects })
            .to_string()
    }
}

/// Training, then per-pair processing.
pub struct Fuser<T> {
    settings: FuserSettings,
    held: Vec<(RgbImage, ThermalOwned, T)>,
    pipeline: Option<Pipeline>,
    frames: u64,
}

impl<T> Fuser<T> {
    pub fn new(settings: FuserSettings) -> Result<Self> {
        settings.warp()?;
        Ok(Fuser {
            settings,
            held: Vec::new(),
            pipeline: None,
            frames: 0,
        })
    }

    pub fn settings(&self) -> &FuserSettings {
        &self.settings
    }

    /// Whether the background models are trained.
    pub fn trained(&self) -> bool {
        self.pipeline.is_some()
    }

    /// Pairs held for training.
    pub fn held(&self) -> usize {
        self.held.len()
    }

    /// Sizes (colour, thermal) of the frames the models were trained on or are being held.
    pub fn sizes(&self) -> Option<((u32, u32), (u32, u32))> {
        if let Some(p) = &self.pipeline {
            let g = p.geometry();
            return Some((
                (g.color_size[0], g.color_size[1]),
                (g.thermal_size[0], g.thermal_size[1]),
            ));
        }
        self.held
            .first()
            .map(|(c, t, _)| (c.dimensions(), t.dimensions()))
    }

    /// One frame pair in; zero (still training), one, or — when training completes — all
    /// held pairs out, in order.
    pub fn push(
        &mut self,
        color: RgbImage,
        thermal: ThermalOwned,
        tag: T,
    ) -> Result<Vec<Output<T>>> {
        if let Some(((cw, ch), (tw, th))) = self.sizes() {
            let (c, t) = (color.dimensions(), thermal.dimensions());
            if c != (cw, ch) || t != (tw, th) {
                return Err(Error::invalid(
                    "frame size",
                    format!(
                        "changed mid-stream from colour {cw}x{ch}, thermal {tw}x{th} to colour {}x{}, thermal {}x{}; the background models are trained for the first size (restart the stream to re-train)",
                        c.0, c.1, t.0, t.1
                    ),
                ));
            }
        }
        if self.pipeline.is_none() {
            self.held.push((color, thermal, tag));
            if self.held.len() >= self.settings.train_frames.max(1) {
                return self.train_and_flush();
            }
            return Ok(Vec::new());
        }
        Ok(vec![self.process(color, thermal, tag)?])
    }

    /// End of stream: trains on the pairs held so far (if any) and emits them.
    pub fn finish(&mut self) -> Result<Vec<Output<T>>> {
        if self.pipeline.is_none() && !self.held.is_empty() {
            return self.train_and_flush();
        }
        Ok(Vec::new())
    }

    fn train_and_flush(&mut self) -> Result<Vec<Output<T>>> {
        let held = std::mem::take(&mut self.held);
        let Some((c0, t0, _)) = held.first() else {
            return Ok(Vec::new());
        };
        let geometry = self
            .settings
            .geometry_for(c0.dimensions(), t0.dimensions())?;
        let cfg = self.settings.config;
        let cf: Vec<ColorFrame> = held.iter().map(|(c, _, _)| ColorFrame::Rgb(c)).collect();
        let tf: Vec<ThermalFrame> = held.iter().map(|(_, t, _)| t.as_frame()).collect();
        let codebook = CodebookModel::train(cfg.codebook, &cf)?;
        // As `segment` without background/: the stream's first frames may show people.
        let thermal = ThermalModel::train_for_scene(cfg.thermal, &tf, false)?;
        let mut pipeline = Pipeline::new(
            cfg.fusion,
            self.settings.method,
            geometry,
            codebook,
            thermal,
            self.settings.warp()?,
        )?;
        // Only the privacy rendering reads the support.
        pipeline.set_privacy_support(self.settings.privacy.mode().is_some());
        self.pipeline = Some(pipeline);
        held.into_iter()
            .map(|(c, t, tag)| self.process(c, t, tag))
            .collect()
    }

    fn process(&mut self, color: RgbImage, thermal: ThermalOwned, tag: T) -> Result<Output<T>> {
        let pipeline = self
            .pipeline
            .as_mut()
            .ok_or_else(|| Error::invalid("thermovisfuse", "processing before training"))?;
        let out = pipeline.process(ColorFrame::Rgb(&color), thermal.as_frame())?;
        let mut video = color;
        if let Some(mode) = self.settings.privacy.mode() {
            pipeline.hide_people(
                &mut video,
                &out,
                mode,
                DEFAULT_PRIVACY_MARGIN_PX,
                Default::default(),
            )?;
        }
        let frame = self.frames;
        self.frames += 1;
        Ok(Output {
            tag,
            frame,
            mask: out.mask,
            video,
            objects: out.objects,
        })
    }
}

/// Byte layout of a packed colour format: bytes per pixel and the offsets of R, G, B.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ColorLayout {
    pub bpp: usize,
    pub rgb: [usize; 3],
}

/// Errors unless `data` holds `height` rows of `row_bytes` at `stride` bytes apart.
fn check_rows(
    what: &str,
    data: &[u8],
    stride: usize,
    row_bytes: usize,
    width: u32,
    height: u32,
) -> Result<()> {
    let h = height as usize;
    if stride < row_bytes || (h > 0 && data.len() < stride * (h - 1) + row_bytes) {
        return Err(Error::invalid(
            what,
            format!(
                "{} bytes with stride {stride} are too few for {width}x{height}",
                data.len()
            ),
        ));
    }
    Ok(())
}

/// Packed rows (with `stride` bytes per row) into an RGB image.
pub fn color_from_packed(
    data: &[u8],
    stride: usize,
    width: u32,
    height: u32,
    layout: ColorLayout,
) -> Result<RgbImage> {
    let (w, h) = (width as usize, height as usize);
    let row_bytes = w * layout.bpp;
    check_rows("colour buffer", data, stride, row_bytes, width, height)?;
    let mut out = vec![0u8; w * h * 3];
    for y in 0..h {
        let row = &data[y * stride..y * stride + row_bytes];
        let dst = &mut out[y * w * 3..(y + 1) * w * 3];
        for (px, d) in row.chunks_exact(layout.bpp).zip(dst.chunks_exact_mut(3)) {
            d[0] = px[layout.rgb[0]];
            d[1] = px[layout.rgb[1]];
            d[2] = px[layout.rgb[2]];
        }
    }
    RgbImage::from_raw(width, height, out)
        .ok_or_else(|| Error::invalid("colour buffer", "size overflow"))
}

/// Grey rows, 8 bits (`bytes_per_px` 1) or 16 bits little-endian (2), into a thermal frame.
pub fn thermal_from_packed(
    data: &[u8],
    stride: usize,
    width: u32,
    height: u32,
    sixteen: bool,
) -> Result<ThermalOwned> {
    let (w, h) = (width as usize, height as usize);
    let row_bytes = w * if sixteen { 2 } else { 1 };
    check_rows("thermal buffer", data, stride, row_bytes, width, height)?;
    let rows = (0..h).map(|y| &data[y * stride..y * stride + row_bytes]);
    let bad = || Error::invalid("thermal buffer", "size overflow");
    if sixteen {
        let v: Vec<u16> = rows
            .flat_map(|r| r.chunks_exact(2).map(|b| u16::from_le_bytes([b[0], b[1]])))
            .collect();
        Gray16Image::from_raw(width, height, v)
            .map(ThermalOwned::U16)
            .ok_or_else(bad)
    } else {
        let v: Vec<u8> = rows.flatten().copied().collect();
        GrayImage::from_raw(width, height, v)
            .map(ThermalOwned::U8)
            .ok_or_else(bad)
    }
}

/// Tightly packed rows (`row_bytes` each) copied into rows of `stride` bytes.
pub fn copy_rows(src: &[u8], row_bytes: usize, dst: &mut [u8], stride: usize) {
    if row_bytes == 0 {
        return;
    }
    for (s, d) in src.chunks_exact(row_bytes).zip(dst.chunks_mut(stride)) {
        let n = row_bytes.min(d.len());
        d[..n].copy_from_slice(&s[..n]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn packed_bgrx_with_padding_becomes_rgb() {
        // 2x2 BGRx, stride 12 (4 bytes of padding per row).
        let mut data = vec![0u8; 24];
        for y in 0..2 {
            for x in 0..2 {
                let o = y * 12 + x * 4;
                data[o..o + 4].copy_from_slice(&[x as u8, y as u8, 100 + x as u8 + y as u8, 9]);
            }
        }
        let img = color_from_packed(
            &data,
            12,
            2,
            2,
            ColorLayout {
                bpp: 4,
                rgb: [2, 1, 0],
            },
        )
        .unwrap();
        assert_eq!(img.get_pixel(1, 0).0, [101, 0, 1]);
        assert_eq!(img.get_pixel(0, 1).0, [101, 1, 0]);
        assert_eq!(img.get_pixel(1, 1).0, [102, 1, 1]);
    }

    #[test]
    fn short_buffers_are_errors_not_panics() {
        let layout = ColorLayout {
            bpp: 3,
            rgb: [0, 1, 2],
        };
        assert!(color_from_packed(&[0; 10], 6, 2, 2, layout).is_err());
        assert!(color_from_packed(&[0; 12], 4, 2, 2, layout).is_err());
        assert!(thermal_from_packed(&[0; 3], 2, 2, 2, false).is_err());
        assert!(thermal_from_packed(&[0; 7], 4, 2, 2, true).is_err());
    }

    #[test]
    fn gray16_le_rows_with_stride() {
        // 1x2, stride 4: rows [0x0102], [0x0304].
        let data = [0x02, 0x01, 0xff, 0xff, 0x04, 0x03];
        match thermal_from_packed(&data, 4, 1, 2, true).unwrap() {
            ThermalOwned::U16(i) => assert_eq!(i.as_raw(), &vec![0x0102, 0x0304]),
            other => panic!("expected 16-bit, got {other:?}"),
        }
    }

    #[test]
    fn copy_rows_pads_to_stride() {
        let mut dst = vec![7u8; 8];
        copy_rows(&[1, 2, 3, 4, 5, 6], 3, &mut dst, 4);
        assert_eq!(dst, vec![1, 2, 3, 7, 4, 5, 6, 7]);
    }

    fn registered(train: usize) -> FuserSettings {
        FuserSettings {
            geometry: GeometrySource::Registered,
            method: Method::Fused,
            privacy: PrivacyChoice::Fill,
            train_frames: train,
            config: PipelineConfig::default(),
        }
    }

    #[test]
    fn training_holds_then_emits_every_pair_in_order() {
        let mut f = Fuser::new(registered(3)).unwrap();
        let c = RgbImage::from_pixel(16, 12, image::Rgb([40, 50, 60]));
        let t = ThermalOwned::U8(GrayImage::from_pixel(16, 12, image::Luma([30])));
        assert!(f.push(c.clone(), t.clone(), 0).unwrap().is_empty());
        assert!(f.push(c.clone(), t.clone(), 1).unwrap().is_empty());
        let out = f.push(c.clone(), t.clone(), 2).unwrap();
        assert_eq!(out.iter().map(|o| o.tag).collect::<Vec<_>>(), vec![0, 1, 2]);
        assert_eq!(
            out.iter().map(|o| o.frame).collect::<Vec<_>>(),
            vec![0, 1, 2]
        );
        let out = f.push(c.clone(), t.clone(), 3).unwrap();
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].mask.dimensions(), (16, 12));
        // A size change after training is an error naming both sizes.
        let e = f
            .push(
                RgbImage::new(8, 6),
                ThermalOwned::U8(GrayImage::new(8, 6)),
                4,
            )
            .unwrap_err()
            .to_string();
        assert!(e.contains("16x12") && e.contains("8x6"), "{e}");
    }

    #[test]
    fn finish_trains_on_a_short_stream() {
        let mut f = Fuser::new(registered(30)).unwrap();
        let c = RgbImage::from_pixel(8, 8, image::Rgb([1, 2, 3]));
        let t = ThermalOwned::U16(Gray16Image::from_pixel(8, 8, image::Luma([30000])));
        assert!(f.push(c, t, ()).unwrap().is_empty());
        assert_eq!(f.finish().unwrap().len(), 1);
        assert!(f.finish().unwrap().is_empty());
    }

    #[test]
    fn registered_sizes_must_agree() {
        let s = registered(1);
        let e = s
            .check_sizes(Some((32, 24)), Some((16, 12)))
            .unwrap_err()
            .to_string();
        assert!(e.contains("32x24") && e.contains("16x12"), "{e}");
    }

    #[test]
    fn warp_without_calibration_warp_is_refused() {
        let rig = thermovis_sim::scene::presets::preset_rig([160, 120], 0.0).unwrap();
        let mut calib =
            thermovis_sim::true_calib::true_calibration(&rig, (1.0, 10.0), 3.0, 1).unwrap();
        calib.warp = None;
        let s = FuserSettings {
            geometry: GeometrySource::Calibrated {
                calib: Box::new(calib),
                source: "no_warp.toml".into(),
            },
            method: Method::Warp,
            ..registered(1)
        };
        let e = Fuser::<()>::new(s).err().unwrap().to_string();
        assert!(e.contains("warp"), "{e}");
    }
}
