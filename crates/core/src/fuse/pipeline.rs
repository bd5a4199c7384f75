//! The two-tier pipeline of the paper (§6, Fig. 7), one frame at a time:
//!
//! 1. local background subtraction in each camera (thermal Gaussian, colour codebook);
//! 2. morphology and blobs; blob boundaries mapped into the rectified frame;
//! 3. tier 1: local trackers (restored afterwards), cross-view matching, Algorithm 1 per
//!    matched pair, the eq. 7 combined tracker → one disparity d̄ per object;
//! 4. per object, the joint background subtraction of Algorithm 2 over the colour pixels of
//!    the object's region, each paired with its thermal pixel through the blob homography;
//! 5. tier 2: the trackers are updated with the improved blobs.
//!
//! Readings of the paper:
//! - Objects are anchored on thermal blobs (a person is reliably warm; colour blobs break up
//!   with shadows and camouflage): each thermal blob is matched to the colour blobs whose
//!   rectified rows overlap it and whose offset is inside the calibrated disparity range, and
//!   Algorithm 1 runs between the thermal boundary and the union of those colour boundaries.
//! - An object whose disparity is still unknown (never measured, e.g. a warm chair with no
//!   colour blob) is not registered and contributes nothing to the fused mask: Algorithm 2
//!   needs aligned pixels.
//! - Algorithm 2 runs only inside each object's region (its colour blobs and its thermal blob
//!   mapped into colour, widened by a margin); everywhere else the fused mask is background.
//!   The paper's "a pixel is foreground only where both say so" then holds per object.

use super::geometry::RigGeometry;
use crate::bgs::{CodebookModel, ColorFrame, ThermalFrame, ThermalModel};
use crate::blobs::{Blob, BlobConfig, BlobExtractor, Morphology, StructuringElement};
use crate::geom::{ColorPx, Homography, Pt, RectPx, ThermalPx};
use crate::mask::Mask;
use crate::register::{estimate_disparity, BoundarySegments, ScanLineConfig};
use crate::track::{
    Appearance, BBox, DisparityTracker, DisparityTrackerConfig, LocalTracker, LocalTrackerConfig,
    Observation, TrackState,
};
use crate::{Error, Pair, Result};
use image::RgbImage;

/// Which segmentation the pipeline outputs as its main mask.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// The paper's system (the default).
    #[default]
    Fused,
    /// Codebook only.
    Color,
    /// Thermal model only, warped into colour by each object's blob homography.
    Thermal,
    /// One global homography from the calibration points applied to the thermal mask, then
    /// fused with colour as in Algorithm 2: the usual image-warping approach.
    Warp,
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::Fused => "fused",
            Method::Color => "color",
            Method::Thermal => "thermal",
            Method::Warp => "warp",
        }
    }
}

/// Parameters of the per-frame stages that belong to fusion itself.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FusionConfig {
    /// Structuring element for the open/close of each local mask.
    pub morphology: StructuringElement,
    pub blobs: BlobConfig,
    pub tracker: LocalTrackerConfig,
    pub disparity: DisparityTrackerConfig,
    pub scanline: ScanLineConfig,
    /// Smallest fraction of the shorter blob's rectified height two blobs must share to match.
    pub min_row_overlap: f64,
    /// Margin around each object's region in which Algorithm 2 runs, colour px.
    pub roi_margin_px: u32,
}

impl Default for FusionConfig {
    fn default() -> Self {
        FusionConfig {
            morphology: StructuringElement::Square(1),
            blobs: BlobConfig::default(),
            tracker: LocalTrackerConfig::default(),
            disparity: DisparityTrackerConfig::default(),
            scanline: ScanLineConfig::default(),
            min_row_overlap: 0.5,
            roi_margin_px: 6,
        }
    }
}

/// One object in the output.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ObjectReport {
    pub id: u32,
    /// Colour-view box `[x, y, w, h]`.
    pub bbox: [f64; 4],
    /// d̄, rectified px; `None` while unknown.
    pub disparity_px: Option<f64>,
    pub state: TrackState,
}

/// What one frame produces.
#[derive(Debug, Clone)]
pub struct FrameOutput {
    /// The method's mask in the colour view.
    pub mask: Mask,
    /// Local colour foreground (after morphology).
    pub color: Mask,
    /// Local thermal foreground (after morphology), thermal view.
    pub thermal: Mask,
    pub objects: Vec<ObjectReport>,
}

/// An object followed across frames: a thermal track and its disparity.
#[derive(Debug, Clone)]
struct FusedObject {
    thermal_track: u32,
    disparity: DisparityTracker,
    seen: u32,
}

/// The two-tier pipeline. Holds the trained models, the trackers and reusable buffers.
pub struct Pipeline {
    cfg: FusionConfig,
    method: Method,
    geometry: RigGeometry,
    codebook: CodebookModel,
    thermal: ThermalModel,
    /// Thermal → colour global homography for [`Method::Warp`].
    warp: Option<Homography<ThermalPx, ColorPx>>,
    trackers: Pair<LocalTracker>,
    fused_tracker: LocalTracker,
    objects: Vec<FusedObject>,
    morph: Morphology,
    extractor: BlobExtractor,
    raw: Pair<Mask>,
}

impl Pipeline {
    /// A pipeline over trained models. `warp` is required for [`Method::Warp`].
    pub fn new(
        cfg: FusionConfig,
        method: Method,
        geometry: RigGeometry,
        codebook: CodebookModel,
        thermal: ThermalModel,
        warp: Option<Homography<ThermalPx, ColorPx>>,
    ) -> Result<Self> {
        let (cw, ch) = codebook.dimensions();
        let (tw, th) = thermal.dimensions();
        geometry.check_sizes((cw, ch), (tw, th))?;
        if method == Method::Warp && warp.is_none() {
            return Err(Error::invalid(
                "method warp",
                "needs the global homography of the calibration",
            ));
        }
        Ok(Pipeline {
            cfg,
            method,
            geometry,
            codebook,
            thermal,
            warp,
            trackers: Pair::new(
                LocalTracker::new(cfg.tracker),
                LocalTracker::new(cfg.tracker),
            ),
            fused_tracker: LocalTracker::new(cfg.tracker),
            objects: Vec::new(),
            morph: Morphology::new(cfg.morphology)?,
            extractor: BlobExtractor::new(cfg.blobs),
            raw: Pair::new(Mask::new(cw, ch), Mask::new(tw, th)),
        })
    }

    pub fn method(&self) -> Method {
        self.method
    }

    pub fn geometry(&self) -> &RigGeometry {
        &self.geometry
    }

    /// The colour background model's image (for privacy `remove`).
    pub fn background_image(&self) -> RgbImage {
        self.codebook.background_image()
    }

    /// Processes one frame pair.
    pub fn process(
        &mut self,
        color: ColorFrame<'_>,
        thermal: ThermalFrame<'_>,
    ) -> Result<FrameOutput> {
        self.geometry
            .check_sizes(color.dimensions(), thermal.dimensions())?;
        let (cw, ch) = color.dimensions();
        let (tw, th) = thermal.dimensions();

        // 1–2. Local background subtraction, morphology, blobs.
        self.codebook.apply(color, &mut self.raw.color)?;
        self.thermal.apply(thermal, &mut self.raw.thermal)?;
        let mut local_c = Mask::new(cw, ch);
        let mut local_t = Mask::new(tw, th);
        self.clean(true, &mut local_c)?;
        self.clean(false, &mut local_t)?;
        let mut blobs_c = Vec::new();
        let mut blobs_t = Vec::new();
        self.extractor.extract(&local_c, &mut blobs_c)?;
        self.extractor.extract(&local_t, &mut blobs_t)?;

        if self.method == Method::Color {
            let obs: Vec<Observation> = blobs_c
                .iter()
                .map(|b| observation(b, Some(color)))
                .collect();
            let ids = self.trackers.color.update(&obs);
            let objects = reports(&self.trackers.color, &ids, |_| None);
            return Ok(FrameOutput {
                mask: local_c.clone(),
                color: local_c,
                thermal: local_t,
                objects,
            });
        }

        // 3. Tier 1: trackers on the local blobs (restored afterwards).
        let saved = self.trackers.clone();
        let obs_t: Vec<Observation> = blobs_t.iter().map(|b| observation(b, None)).collect();
        let ids_t = self.trackers.thermal.update(&obs_t);
        let obs_c: Vec<Observation> = blobs_c
            .iter()
            .map(|b| observation(b, Some(color)))
            .collect();
        self.trackers.color.update(&obs_c);

        let rect_c: Vec<BoundarySegments<RectPx>> = blobs_c
            .iter()
            .map(|b| boundary::<ColorPx>(b).map(|p| self.geometry.color_to_rect(p)))
            .collect();
        let rect_t: Vec<BoundarySegments<RectPx>> = blobs_t
            .iter()
            .map(|b| boundary::<ThermalPx>(b).map(|p| self.geometry.thermal_to_rect(p)))
            .collect();

        // Per thermal blob: matching colour blobs, Algorithm 1, eq. 7.
        let range = self.geometry.disparity;
        let mut registered: Vec<(usize, Vec<usize>, f64, u32)> = Vec::new();
        for (ti, rt) in rect_t.iter().enumerate() {
            let Some((ty0, ty1)) = rt.y_range() else {
                continue;
            };
            let (tx0, tx1) = x_range(rt);
            let mut matched = Vec::new();
            for (ci, rc) in rect_c.iter().enumerate() {
                let Some((cy0, cy1)) = rc.y_range() else {
                    continue;
                };
                let overlap = ty1.min(cy1) - ty0.max(cy0);
                let shorter = (ty1 - ty0).min(cy1 - cy0).max(1e-9);
                if overlap / shorter < self.cfg.min_row_overlap {
                    continue;
                }
                // The colour blob's x extent, shifted by some disparity in range, must meet the
                // thermal blob's.
                let (cx0, cx1) = x_range(rc);
                if cx0 + range.max < tx0 - 1.0 || cx1 + range.min > tx1 + 1.0 {
                    continue;
                }
                matched.push(ci);
            }
            let mut union = BoundarySegments {
                segments: Vec::new(),
            };
            for &ci in &matched {
                union.segments.extend_from_slice(&rect_c[ci].segments);
            }
            let d_hat =
                estimate_disparity(&union, rt, range, &self.cfg.scanline).map(|e| e.disparity);
            let track_id = ids_t[ti].first().copied().unwrap_or(0);
            let obj = match self
                .objects
                .iter_mut()
                .find(|o| o.thermal_track == track_id)
            {
                Some(o) => o,
                None => {
                    self.objects.push(FusedObject {
                        thermal_track: track_id,
                        disparity: DisparityTracker::new(range.max, self.cfg.disparity),
                        seen: 0,
                    });
                    self.objects.last_mut().expect("just pushed")
                }
            };
            obj.seen += 1;
            if let Some(d_bar) = obj.disparity.update(d_hat) {
                registered.push((ti, matched, d_bar, track_id));
            }
        }
        let alive: Vec<u32> = self
            .trackers
            .thermal
            .tracks()
            .iter()
            .map(|t| t.id)
            .collect();
        self.objects.retain(|o| alive.contains(&o.thermal_track));
        self.trackers = saved;

        // 4. Algorithm 2 (or a baseline) per registered object.
        let mut out = Mask::new(cw, ch);
        let mut disparity_of: Vec<(u32, f64)> = Vec::new();
        match self.method {
            Method::Warp => self.warp_fuse(color, &local_t, &mut out)?,
            _ => {
                for (ti, matched, d_bar, track_id) in &registered {
                    let roi = self.object_roi(
                        &blobs_t[*ti],
                        matched.iter().map(|&ci| &blobs_c[ci]),
                        *d_bar,
                    );
                    let Some(roi) = roi else { continue };
                    self.fuse_object(color, thermal, &local_t, roi, *d_bar, &mut out);
                    disparity_of.push((*track_id, *d_bar));
                }
            }
        }
        let mut fused = Mask::new(cw, ch);
        self.morph.close(&out, &mut fused)?;

        // 5. Tier 2: trackers updated with the improved blobs.
        let mut blobs_f = Vec::new();
        self.extractor.extract(&fused, &mut blobs_f)?;
        self.trackers.thermal.update(&obs_t);
        self.trackers.color.update(&obs_c);
        let obs_f: Vec<Observation> = blobs_f
            .iter()
            .map(|b| observation(b, Some(color)))
            .collect();
        let ids_f = self.fused_tracker.update(&obs_f);
        // Each fused blob takes the disparity of the object whose thermal blob, mapped into
        // colour, it overlaps most.
        let objects = reports(&self.fused_tracker, &ids_f, |k| {
            let b = &blobs_f[k];
            registered
                .iter()
                .filter_map(|(ti, _, d, _)| {
                    let bt = &blobs_t[*ti];
                    let r = self.thermal_box_in_color(bt, *d)?;
                    let ov = r.intersection_area(&bbox_of(b));
                    (ov > 0.0).then_some((ov, *d))
                })
                .max_by(|a, b| a.0.total_cmp(&b.0))
                .map(|(_, d)| d)
        });
        let _ = disparity_of;
        Ok(FrameOutput {
            mask: fused,
            color: local_c,
            thermal: local_t,
            objects,
        })
    }

    fn clean(&mut self, color: bool, out: &mut Mask) -> Result<()> {
        let raw = if color {
            &self.raw.color
        } else {
            &self.raw.thermal
        };
        let mut tmp = Mask::new(raw.width(), raw.height());
        self.morph.open(raw, &mut tmp)?;
        self.morph.close(&tmp, out)
    }

    /// The thermal blob's box mapped into colour pixels by the blob homography.
    fn thermal_box_in_color(&self, bt: &Blob, d: f64) -> Option<BBox> {
        let h = self.geometry.blob_homography(d)?;
        let b = bt.bbox;
        let corners = [
            (b.x0 as f64 - 0.5, b.y0 as f64 - 0.5),
            (b.x1 as f64 + 0.5, b.y0 as f64 - 0.5),
            (b.x0 as f64 - 0.5, b.y1 as f64 + 0.5),
            (b.x1 as f64 + 0.5, b.y1 as f64 + 0.5),
        ];
        let mut pts = Vec::with_capacity(4);
        for (x, y) in corners {
            let (ux, uy) = self.geometry.undistort_thermal(x, y);
            let p = h.apply(Pt::new(ux, uy))?;
            let (cx, cy) = self.geometry.distort_color(p.x, p.y)?;
            pts.push((cx, cy));
        }
        let (x0, x1) = pts
            .iter()
            .fold((f64::MAX, f64::MIN), |a, p| (a.0.min(p.0), a.1.max(p.0)));
        let (y0, y1) = pts
            .iter()
            .fold((f64::MAX, f64::MIN), |a, p| (a.0.min(p.1), a.1.max(p.1)));
        Some(BBox::new(x0, y0, x1 - x0, y1 - y0))
    }

    /// Integer colour-pixel region `[x0, x1) × [y0, y1)` for one object.
    fn object_roi<'b>(
        &self,
        bt: &Blob,
        colour_blobs: impl Iterator<Item = &'b Blob>,
        d: f64,
    ) -> Option<[u32; 4]> {
        let mut b = self.thermal_box_in_color(bt, d)?;
        for c in colour_blobs {
            b = b.union(&bbox_of(c));
        }
        let m = self.cfg.roi_margin_px as f64;
        let [w, h] = self.geometry.color_size;
        let x0 = (b.x - m).floor().clamp(0.0, w as f64) as u32;
        let y0 = (b.y - m).floor().clamp(0.0, h as f64) as u32;
        let x1 = (b.x + b.w + m).ceil().clamp(0.0, w as f64) as u32;
        let y1 = (b.y + b.h + m).ceil().clamp(0.0, h as f64) as u32;
        (x1 > x0 && y1 > y0).then_some([x0, y0, x1, y1])
    }

    /// Algorithm 2 (or the thermal-only baseline) over one object's region.
    fn fuse_object(
        &self,
        color: ColorFrame<'_>,
        thermal: ThermalFrame<'_>,
        local_t: &Mask,
        roi: [u32; 4],
        d: f64,
        out: &mut Mask,
    ) {
        let map = self.geometry.object_map(d);
        let (tw, th) = thermal.dimensions();
        for y in roi[1]..roi[3] {
            for x in roi[0]..roi[2] {
                let Some((tx, ty)) = map.apply(x as f64, y as f64) else {
                    continue;
                };
                let (ix, iy) = (tx.round(), ty.round());
                if ix < 0.0 || iy < 0.0 || ix >= tw as f64 || iy >= th as f64 {
                    continue;
                }
                let (ix, iy) = (ix as u32, iy as u32);
                let fg = match self.method {
                    Method::Thermal => local_t.get(ix, iy),
                    _ => {
                        let value = sample_thermal(thermal, tx, ty);
                        self.thermal.is_foreground_joint(ix, iy, value)
                            && !self.codebook.matches_background_relaxed(
                                x,
                                y,
                                color_rgb(color, x, y),
                            )
                    }
                };
                if fg {
                    out.set(x, y, true);
                }
            }
        }
    }

    /// The image-warping baseline: thermal mask through one global homography, fused with the
    /// relaxed colour test.
    fn warp_fuse(&self, color: ColorFrame<'_>, local_t: &Mask, out: &mut Mask) -> Result<()> {
        let Some(inv) = self.warp.and_then(|h| h.inverse()) else {
            return Err(Error::invalid(
                "method warp",
                "the global homography is not invertible",
            ));
        };
        let (cw, ch) = color.dimensions();
        let (tw, th) = local_t.dimensions();
        for y in 0..ch {
            for x in 0..cw {
                let (ux, uy) = self.geometry.undistort_color(x as f64, y as f64);
                let Some(t) = inv.apply(Pt::new(ux, uy)) else {
                    continue;
                };
                let Some((tx, ty)) = self.geometry.distort_thermal(t.x, t.y) else {
                    continue;
                };
                let (ix, iy) = (tx.round(), ty.round());
                if ix < 0.0 || iy < 0.0 || ix >= tw as f64 || iy >= th as f64 {
                    continue;
                }
                if local_t.get(ix as u32, iy as u32)
                    && !self
                        .codebook
                        .matches_background_relaxed(x, y, color_rgb(color, x, y))
                {
                    out.set(x, y, true);
                }
            }
        }
        Ok(())
    }
}

fn color_rgb(frame: ColorFrame<'_>, x: u32, y: u32) -> [u8; 3] {
    match frame {
        ColorFrame::Rgb(i) => i.get_pixel(x, y).0,
        ColorFrame::Gray(i) => [i.get_pixel(x, y).0[0]; 3],
    }
}

/// Bilinear sample of a thermal frame in its own units.
fn sample_thermal(frame: ThermalFrame<'_>, x: f64, y: f64) -> f32 {
    let (w, h) = frame.dimensions();
    let at = |xi: i64, yi: i64| -> f64 {
        let xi = xi.clamp(0, w as i64 - 1) as u32;
        let yi = yi.clamp(0, h as i64 - 1) as u32;
        match frame {
            ThermalFrame::U8(i) => i.get_pixel(xi, yi).0[0] as f64,
            ThermalFrame::U16(i) => i.get_pixel(xi, yi).0[0] as f64,
        }
    };
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let (xi, yi) = (x0 as i64, y0 as i64);
    let top = at(xi, yi) * (1.0 - fx) + at(xi + 1, yi) * fx;
    let bottom = at(xi, yi + 1) * (1.0 - fx) + at(xi + 1, yi + 1) * fx;
    (top * (1.0 - fy) + bottom * fy) as f32
}

fn bbox_of(b: &Blob) -> BBox {
    BBox::new(
        b.bbox.x0 as f64,
        b.bbox.y0 as f64,
        b.bbox.width() as f64,
        b.bbox.height() as f64,
    )
}

fn boundary<S: crate::geom::Space>(b: &Blob) -> BoundarySegments<S> {
    let bb = b.bbox;
    BoundarySegments::from_region(bb.x0, bb.y0, bb.width(), bb.height(), |x, y| {
        b.spans_in_row(y).iter().any(|s| s.x0 <= x && x <= s.x1)
    })
}

fn x_range(b: &BoundarySegments<RectPx>) -> (f64, f64) {
    b.segments
        .iter()
        .flat_map(|s| [s.a.x, s.b.x])
        .fold((f64::MAX, f64::MIN), |a, x| (a.0.min(x), a.1.max(x)))
}

/// A blob as a tracker observation, with a coarse colour histogram when colour is given.
fn observation(b: &Blob, color: Option<ColorFrame<'_>>) -> Observation {
    let appearance = color.map(|frame| {
        let mut hist = vec![0f32; 64];
        let mut n = 0f32;
        for s in &b.spans {
            for x in s.x0..=s.x1 {
                let [r, g, bl] = color_rgb(frame, x, s.y);
                hist[((r >> 6) as usize) << 4 | ((g >> 6) as usize) << 2 | (bl >> 6) as usize] +=
                    1.0;
                n += 1.0;
            }
        }
        if n > 0.0 {
            hist.iter_mut().for_each(|v| *v /= n);
        }
        Appearance(hist)
    });
    Observation {
        bbox: bbox_of(b),
        appearance,
    }
}

fn reports(
    tracker: &LocalTracker,
    ids: &[Vec<u32>],
    disparity: impl Fn(usize) -> Option<f64>,
) -> Vec<ObjectReport> {
    let mut out = Vec::new();
    for (k, owners) in ids.iter().enumerate() {
        let d = disparity(k);
        for id in owners {
            if let Some(t) = tracker.track(*id) {
                out.push(ObjectReport {
                    id: t.id,
                    bbox: [t.bbox.x, t.bbox.y, t.bbox.w, t.bbox.h],
                    disparity_px: d,
                    state: t.state,
                });
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bgs::{CodebookConfig, ThermalConfig};
    use crate::eval::Counts;
    use crate::rng::Rng;
    use image::{GrayImage, Luma, Rgb};

    const W: u32 = 96;
    const H: u32 = 72;

    fn background(rng: &mut Rng) -> (RgbImage, GrayImage) {
        let c = RgbImage::from_fn(W, H, |x, y| {
            let n = (rng.normal() * 2.0) as i32;
            let v = (100 + ((x / 8 + y / 8) % 2) as i32 * 30 + n).clamp(0, 255) as u8;
            Rgb([v, v, (v as i32 + 20).min(255) as u8])
        });
        let t = GrayImage::from_fn(W, H, |_, _| {
            Luma([(60.0 + rng.normal() * 1.5).round() as u8])
        });
        (c, t)
    }

    /// A person (colour + warm) at x0, shifted by `d` in thermal, a shadow beside them in
    /// colour only and a warm chair in thermal only.
    fn frame(rng: &mut Rng, x0: u32, d: i32) -> (RgbImage, GrayImage, GrayImage, GrayImage) {
        let (mut c, mut t) = background(rng);
        let mut gt = GrayImage::new(W, H);
        let mut shadow = GrayImage::new(W, H);
        for y in 20..60 {
            for x in x0..x0 + 12 {
                c.put_pixel(x, y, Rgb([200, 40, 40]));
                gt.put_pixel(x, y, Luma([255]));
                let tx = x as i32 + d;
                t.put_pixel(tx as u32, y, Luma([120]));
            }
            for x in x0 + 12..x0 + 22 {
                if y >= 50 {
                    let p = c.get_pixel(x, y).0;
                    c.put_pixel(x, y, Rgb(p.map(|v| (v as f32 * 0.6) as u8)));
                    shadow.put_pixel(x, y, Luma([255]));
                }
            }
        }
        for y in 45..60 {
            for x in 80..92 {
                t.put_pixel(x, y, Luma([90]));
            }
        }
        (c, t, gt, shadow)
    }

    fn pipeline(method: Method) -> Pipeline {
        let mut rng = Rng::new(5);
        let bgs: Vec<(RgbImage, GrayImage)> = (0..20).map(|_| background(&mut rng)).collect();
        let cf: Vec<ColorFrame> = bgs.iter().map(|(c, _)| ColorFrame::Rgb(c)).collect();
        let tf: Vec<ThermalFrame> = bgs.iter().map(|(_, t)| ThermalFrame::U8(t)).collect();
        let cb = CodebookModel::train(CodebookConfig::default(), &cf).unwrap();
        let th = ThermalModel::train(ThermalConfig::default(), &tf).unwrap();
        Pipeline::new(
            FusionConfig::default(),
            method,
            RigGeometry::registered([W, H]),
            cb,
            th,
            None,
        )
        .unwrap()
    }

    #[test]
    fn fused_mask_keeps_the_person_and_drops_shadow_and_warm_chair() {
        let mut p = pipeline(Method::Fused);
        let mut rng = Rng::new(9);
        let mut counts = Counts::default();
        let mut shadow_fg = 0;
        let mut last_d = None;
        for f in 0..12 {
            let (c, t, gt, shadow) = frame(&mut rng, 20 + 2 * f, -3);
            let out = p
                .process(ColorFrame::Rgb(&c), ThermalFrame::U8(&t))
                .unwrap();
            if f >= 3 {
                counts += Counts::of(out.mask.as_gray(), &gt).unwrap();
                shadow_fg += out
                    .mask
                    .as_raw()
                    .iter()
                    .zip(shadow.as_raw())
                    .filter(|(m, s)| **m != 0 && **s != 0)
                    .count();
                for y in 45..60 {
                    for x in 80..92 {
                        assert!(!out.mask.get(x, y), "warm chair survived at {x},{y}");
                    }
                }
                last_d = out.objects.iter().find_map(|o| o.disparity_px);
            }
        }
        let s = counts.scores();
        assert!(s.f1 > 0.95, "{s:?}");
        assert_eq!(shadow_fg, 0);
        let d = last_d.expect("the person has a disparity");
        assert!((d + 3.0).abs() < 0.5, "disparity {d}");
    }

    #[test]
    fn color_method_returns_the_local_colour_mask() {
        let mut p = pipeline(Method::Color);
        let mut rng = Rng::new(9);
        let (c, t, _, _) = frame(&mut rng, 30, -3);
        let out = p
            .process(ColorFrame::Rgb(&c), ThermalFrame::U8(&t))
            .unwrap();
        assert_eq!(out.mask.as_raw(), out.color.as_raw());
    }

    #[test]
    fn frames_of_the_wrong_size_are_an_error() {
        let mut p = pipeline(Method::Fused);
        let c = RgbImage::new(W + 1, H);
        let t = GrayImage::new(W, H);
        let e = p
            .process(ColorFrame::Rgb(&c), ThermalFrame::U8(&t))
            .unwrap_err();
        assert!(matches!(e, Error::SizeMismatch { .. }), "{e}");
    }
}
