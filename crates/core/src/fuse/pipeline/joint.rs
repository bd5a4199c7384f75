//! Algorithm 2 (§6.2) over one object's region, and the beyond-the-paper refinements that
//! follow it there, in their order: the camouflage rule, the link rule beyond the thermal view,
//! hull fill, the colour edge band, the boundary rule, the thermal ring and the cool-shadow
//! rule. Beyond the thermal view, where colour decides alone, its answer counts only near the
//! colour camera's cleaned mask ([`near_mask`]).
//!
//! Written by hand for speed (no crate does this): the region's buffers live in a
//! [`RoiScratch`] reused across objects and frames, and the work is split into short passes
//! (map, thermal tests, colour where asked) that run whole rows, blocks or the asked span of a
//! row through loops the compiler vectorises (AVX2 where the CPU has it):
//! `ObjectMap::apply_row_undistorted`,
//! [`z_tests`] and `CodebookModel::relaxed_and_shadowed_row`. Later passes read plain slices
//! instead of going through bounds-checked accessors, and the boundary rule reads a
//! precomputed interior mask. The boundary rule, the thermal ring and the hull fill act only
//! along a region's edges: a branch-free pass over whole rows marks those pixels, and only
//! they take the per-pixel path (a branch per pixel mispredicted all along the edge). Every
//! result is bit for bit what the direct per-pixel formulation gives (pinned by the golden
//! digests of `crates/sim/tests/fusion.rs`, and each kernel by a test against its per-pixel
//! form).

use super::{Method, Pipeline, Registered, SampleRows};
use crate::bgs::{ColorFrame, ThermalFrame};
use crate::fuse::sample::bilinear;
use crate::mask::Mask;

/// Per-region buffers, kept between objects and frames so that no pixel pass allocates.
#[derive(Debug, Default)]
pub(super) struct RoiScratch {
    /// Where each colour pixel lands in the thermal image, x and y (NaN: nowhere).
    at_x: Vec<f64>,
    at_y: Vec<f64>,
    /// One row mapped through one part's homography (merged regions).
    row_x: Vec<f64>,
    row_y: Vec<f64>,
    /// One row's colour answers (foreground, shadow-like).
    row_fg: Vec<bool>,
    row_shadow: Vec<bool>,
    part_of: Vec<u8>,
    /// The thermal z-score where the joint test read it (0 elsewhere).
    z: Vec<f32>,
    /// Per-pixel flags ([`T_FG`], ...).
    flags: Vec<u8>,
    /// The fused region, then its copy while a pass reads the previous state.
    f: Vec<bool>,
    prev: Vec<bool>,
    /// `f` widened by one pixel, and its interior (pixel and its 4 neighbours set).
    interior: Vec<bool>,
    /// Per column of the region, the last row of a fused pixel (hull fill).
    last_row: Vec<u32>,
    /// z-scores gathered for a median (warmth of the confirmed pixels).
    zs: Vec<f32>,
    /// One row's candidates of a pass (1: the pass decides this pixel), and the region
    /// indices of all of them: the tests that pick them run branch-free over whole rows, and
    /// only the few picked (the region's edge) take the per-pixel path.
    cand: Vec<u8>,
    picked: Vec<usize>,
    /// The link rule's window of the region, padded by one (beyond the thermal view).
    link: Vec<u8>,
    /// The hull fill's pixels beyond the thermal view that lie in a row's gap.
    row_gap: Vec<bool>,
    /// The warm streaks of the region's confirmed pixels, for their median.
    streaks: Vec<u16>,
}

impl RoiScratch {
    /// Starts a colour-only region of `w`×`h` pixels (a colour blob no thermal blob matched,
    /// beyond the thermal view): nothing kept and nothing to fill yet.
    pub(super) fn begin_colour_only(&mut self, w: usize, h: usize) {
        self.f.clear();
        self.f.resize(w * h, false);
        self.flags.clear();
        self.flags.resize(w * h, 0);
    }

    /// Pixel `i` of the colour-only region lies on the blob beyond the thermal view: `kept`
    /// where colour's own answer keeps it, else a hole the fill may take.
    pub(super) fn mark_colour_only(&mut self, i: usize, kept: bool) {
        self.f[i] = kept;
        self.flags[i] = (OUTSIDE | LOCAL) * !kept as u8;
    }

    /// With `max_gap`, the hull fill's rule beyond the view over the colour-only region (no
    /// pixel has a thermal answer, so only the blob's holes in both a row's and a column's gap
    /// fill; skipped where colour rejected none); then the region's pixels, row by row.
    pub(super) fn fill_colour_only(
        &mut self,
        w: usize,
        h: usize,
        max_gap: Option<usize>,
    ) -> &[bool] {
        if let Some(gap) = max_gap {
            if self.flags.iter().any(|&fl| fl != 0) {
                hull_fill(self, w, h, gap, true, |_| false);
            }
        }
        &self.f
    }
}

/// The frame pair and the thermal camera's local mask, as Algorithm 2 reads them.
#[derive(Clone, Copy)]
pub(super) struct FrameRefs<'a> {
    pub color: ColorFrame<'a>,
    pub thermal: ThermalFrame<'a>,
    pub local_t: &'a Mask,
    /// The colour camera's local mask (after morphology): beyond the thermal view colour's
    /// answer counts only near it.
    pub local_c: &'a Mask,
    /// The thermal frame's z image (each pixel against its own Gaussian), which pass 2
    /// samples.
    pub z: &'a [f32],
    /// Per thermal pixel, the frames in a row its local mask has been foreground.
    pub warm_streak: &'a [u16],
}

/// Thermal (raised threshold ε₂') says foreground.
const T_FG: u8 = 1;
/// Thermal (first-tier threshold) says foreground.
const T_LOOSE: u8 = 2;
/// Colour (relaxed range) says foreground.
const C_FG: u8 = 4;
/// Colour is the background's, darker (shadow-like).
const SHADOW: u8 = 8;
/// Outside the thermal view: colour decides alone.
const OUTSIDE: u8 = 16;
/// The colour tests are needed here.
const ASK: u8 = 32;
/// Beyond the thermal view, the colour camera's cleaned mask says foreground.
const LOCAL: u8 = 64;

impl Pipeline {
    /// Algorithm 2 (or the thermal-only baseline) over one object's region, then the
    /// beyond-the-paper refinements of the module doc (the camouflage rule, the link rule
    /// beyond the thermal view, the hull fill and the edge rules).
    /// Returns, per part, the box of the pixels it set, and, where a part is trusted and both
    /// modalities confirm some pixels, their median thermal z-score (the person's warmth, for
    /// the trusted parts' tracks to remember).
    pub(super) fn fuse_object(
        &self,
        frame: FrameRefs<'_>,
        roi: [u32; 4],
        reg: &Registered,
        s: &mut RoiScratch,
        out: (&mut Mask, &mut Mask),
    ) -> (Vec<Option<[u32; 4]>>, Option<f32>) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked just above).
            return unsafe { self.fuse_object_avx2(frame, roi, reg, s, out) };
        }
        self.fuse_object_body(frame, roi, reg, s, out)
    }

    /// [`Self::fuse_object`] compiled for AVX2, with the passes it makes over the region
    /// inlined into it: the same IEEE operations, wider where the compiler vectorises (no FMA:
    /// LLVM does not contract Rust's `a * b + c`), so the masks are bit for bit the baseline
    /// build's (the fusion goldens pin them).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn fuse_object_avx2(
        &self,
        frame: FrameRefs<'_>,
        roi: [u32; 4],
        reg: &Registered,
        s: &mut RoiScratch,
        out: (&mut Mask, &mut Mask),
    ) -> (Vec<Option<[u32; 4]>>, Option<f32>) {
        self.fuse_object_body(frame, roi, reg, s, out)
    }

    #[inline(always)]
    fn fuse_object_body(
        &self,
        frame: FrameRefs<'_>,
        roi: [u32; 4],
        reg: &Registered,
        s: &mut RoiScratch,
        (out, support): (&mut Mask, &mut Mask),
    ) -> (Vec<Option<[u32; 4]>>, Option<f32>) {
        let FrameRefs {
            color,
            thermal,
            local_t,
            local_c,
            z,
            warm_streak,
        } = frame;
        let (rw, rh) = ((roi[2] - roi[0]) as usize, (roi[3] - roi[1]) as usize);
        let n = rw * rh;
        // `map_region` writes every pixel of these two: no need to clear them first.
        s.at_x.resize(n, f64::NAN);
        s.at_y.resize(n, f64::NAN);
        s.part_of.resize(n, 0);
        s.flags.clear();
        s.flags.resize(n, 0);
        s.z.clear();
        s.z.resize(n, 0.0);
        self.map_region(roi, reg, s);
        self.thermal_tests(z, thermal.dimensions(), local_t, s);
        self.colour_tests(color, local_c, roi, rw, s);

        if self.privacy_support {
            privacy_support(s, roi, local_t, support);
        }
        let fused = self.method == Method::Fused;
        let mut warmth = None;
        s.f.clear();
        s.f.extend(s.flags.iter().map(|&fl| match self.method {
            Method::Thermal => fl & T_FG != 0,
            _ => fl & (T_FG | C_FG) == (T_FG | C_FG),
        }));
        if fused {
            let n_t = s.flags.iter().filter(|&&fl| fl & T_FG != 0).count();
            let n_f = s.f.iter().filter(|v| **v).count();
            let trusted = reg.parts.iter().any(|p| p.trusted);
            if trusted && n_t > 0 {
                if n_f as f64 >= self.cfg.camouflage_min_confirmed * n_t as f64 {
                    warmth = median_z_where(s, |f, fl| f & (fl & T_FG != 0));
                }
                if (n_f as f64) < self.cfg.camouflage_ratio * n_t as f64 {
                    // Colour misses most of a moving, person-shaped warm track: camouflage.
                    let own = warmth
                        .or(reg.warmth)
                        .or_else(|| median_z_where(s, |_, fl| fl & T_FG != 0));
                    self.camouflage_fill(reg, s, own, (warm_streak, thermal.dimensions()));
                }
            }
            // Whether the region reaches beyond the thermal view (no later pass changes that).
            let beyond_view = s.flags.iter().any(|&fl| fl & OUTSIDE != 0);
            let dark = self.cfg.outside_link_shadow_ratio as f32;
            if beyond_view && dark < self.codebook.config().shadow_min_ratio {
                drop_unlinked_outside(s, (color, roi, &self.codebook), dark);
            }
            if n_t > 0 && n_f as f64 >= self.cfg.hull_min_support * n_t as f64 {
                // Holes beyond the view only where the region reaches there.
                let holes = self.cfg.hull_outside_holes && beyond_view;
                let gap = self.cfg.hull_max_gap_px;
                let (frames, ratio) = (self.cfg.hull_static_frames, self.cfg.hull_static_ratio);
                if frames > 0 {
                    let streak = (warm_streak, thermal.dimensions());
                    hull_fill_leaving_static(s, (rw, rh), (gap, holes), streak, (frames, ratio));
                } else {
                    hull_fill(s, rw, rh, gap, holes, |_| false);
                }
            }
            // Edges: grow the region into pixels both colour and the first-tier thermal
            // test call foreground (ε₂' is for rejecting warm objects, not for edges).
            // Shadow-like pixels (the background's colour, darker) never join the band.
            grow_into(s, rw, rh, self.cfg.edge_band_px);
            if self.cfg.edge_min_contrast > 0.0 && self.cfg.edge_band_px > 0 {
                self.refine_edges(color, roi, s, false);
                // Only regions that reach beyond the thermal view, and only while a pass joins.
                if beyond_view {
                    for _ in 0..self.cfg.edge_outside_passes {
                        if !self.refine_edges(color, roi, s, true) {
                            break;
                        }
                    }
                }
            }
            if self.cfg.ring_px > 0 {
                self.thermal_ring(color, roi, s);
            }
            if self.cfg.shadow_min_warmth > 0.0 {
                self.drop_cool_shadow(s);
            }
        }
        // Into the frame's mask (the region lies inside it: `Pipeline::roi` clamps it), and
        // each part's box from the first and last pixel it sets in a row.
        let mut boxes: Vec<Option<[u32; 4]>> = vec![None; reg.parts.len()];
        let ow = out.width() as usize;
        let raw = out.as_raw_mut();
        let grow = |b: &mut Option<[u32; 4]>, x0: u32, x1: u32, y: u32| {
            *b = Some(match *b {
                None => [x0, y, x1 + 1, y + 1],
                Some(b) => [b[0].min(x0), b[1].min(y), b[2].max(x1 + 1), b[3].max(y + 1)],
            });
        };
        for yy in 0..rh {
            let row = &s.f[yy * rw..(yy + 1) * rw];
            let y = roi[1] + yy as u32;
            let start = y as usize * ow + roi[0] as usize;
            for (o, &f) in raw[start..start + rw].iter_mut().zip(row) {
                *o |= crate::mask::FG * f as u8;
            }
            let Some(first) = row.iter().position(|&f| f) else {
                continue;
            };
            let x = |xx: usize| roi[0] + xx as u32;
            if boxes.len() == 1 {
                let last = row.iter().rposition(|&f| f).unwrap_or(first);
                grow(&mut boxes[0], x(first), x(last), y);
                continue;
            }
            let parts = &s.part_of[yy * rw..(yy + 1) * rw];
            for (xx, (_, &k)) in row
                .iter()
                .zip(parts)
                .enumerate()
                .skip(first)
                .filter(|(_, (f, _))| **f)
            {
                grow(&mut boxes[k as usize], x(xx), x(xx), y);
            }
        }
        (boxes, warmth)
    }

    /// The camouflage rule: in the parts of the region whose own track is trusted, the
    /// first-tier thermal pixels that are as warm as a person join the region. "As warm as a
    /// person" is relative to the track itself: at least [`super::FusionConfig::camouflage_min_warmth`]
    /// of the median z-score over the pixels both modalities confirm, so the residual heat of a
    /// chair just left (cooler than the body that warmed it) stays out even when its blob has
    /// merged with the person's.
    ///
    /// `warmth` is that median, or, where colour confirms too little in this frame
    /// ([`super::FusionConfig::camouflage_min_confirmed`]), the one the track last had:
    /// otherwise a trusted track that the thermal tracker has handed to the chair its person
    /// just left (they walk off, the chair's blob is the nearer) would keep the whole chair.
    /// With neither (a track colour has never seen), the median over the region's pixels where
    /// the raised test fires; with none of those, any first-tier pixel joins.
    ///
    /// As in the hull fill ([`super::FusionConfig::hull_static_frames`]), a pixel whose thermal
    /// pixel has been warm far longer than the region's confirmed ones (or, with none, than
    /// its raised-test pixels: a person colour never sees may stand still) does not join: a
    /// chair a person has just stood up from is as warm as they are, but has been warm since
    /// they sat down.
    #[inline(always)]
    fn camouflage_fill(
        &self,
        reg: &Registered,
        s: &mut RoiScratch,
        warmth: Option<f32>,
        (streak, (tw, th)): (&[u16], (u32, u32)),
    ) {
        let z_min = warmth.map_or(0.0, |w| w * self.cfg.camouflage_min_warmth as f32);
        let frames = self.cfg.hull_static_frames;
        let at = warm_count_at((&s.at_x, &s.at_y), streak, (tw, th));
        let floor = if frames > 0 {
            let ratio = self.cfg.hull_static_ratio;
            static_floor(&s.flags, at, (frames, ratio), &mut s.streaks, true)
        } else {
            f64::INFINITY
        };
        let parts = s.flags.iter().zip(&s.part_of).zip(&s.z);
        for (i, (f, ((&fl, &k), &z))) in s.f.iter_mut().zip(parts).enumerate() {
            if reg.parts[k as usize].trusted {
                let joins = z >= z_min && !at(i).is_some_and(|v| v as f64 >= floor);
                *f = fl & T_LOOSE != 0 && (*f || joins);
            }
        }
    }

    /// The thermal ring of [`super::FusionConfig::ring_px`]: up to that many 4-connected steps
    /// out of the region into pixels inside the thermal view where the first-tier test fires,
    /// z is at least [`super::FusionConfig::ring_min_warmth`] of the median over the region's
    /// pixels where the raised test fires, and the colour is brighter or darker than the
    /// background codeword by the configured fraction (a pixel without a background codeword
    /// is not vetoed by colour).
    #[inline(always)]
    fn thermal_ring(&self, color: ColorFrame<'_>, roi: [u32; 4], s: &mut RoiScratch) {
        let Some(median) = median_z_where(s, |f, fl| f & (fl & T_FG != 0)) else {
            return;
        };
        let z_min = median * self.cfg.ring_min_warmth as f32;
        let c = self.cfg.ring_min_brightness_change as f32;
        let (lo2, hi2) = ((1.0 - c).max(0.0).powi(2), (1.0 + c).powi(2));
        let (rw, rh) = ((roi[2] - roi[0]) as usize, (roi[3] - roi[1]) as usize);
        let pw = rw + 2;
        for _ in 0..self.cfg.ring_px {
            pad_into(&s.f, rw, rh, &mut s.prev);
            s.picked.clear();
            s.cand.resize(rw, 0);
            for yy in 0..rh {
                let (mid, near) = with_neighbours(&s.prev, (yy + 1) * pw + 1, pw, rw);
                let (flags, z) = (
                    &s.flags[yy * rw..(yy + 1) * rw],
                    &s.z[yy * rw..(yy + 1) * rw],
                );
                let here = flags.iter().zip(z).zip(mid);
                for (o, (((&fl, &zv), &m), (((&u, &d), &l), &r))) in
                    s.cand.iter_mut().zip(here.zip(near))
                {
                    // `!(z < z_min)`, not `z >= z_min`: a NaN z is not vetoed here.
                    #[allow(clippy::neg_cmp_op_on_partial_ord)]
                    let warm = (fl & (T_LOOSE | OUTSIDE) == T_LOOSE) & !(zv < z_min);
                    *o = (!m & (u | d | l | r) & warm) as u8;
                }
                push_picked(&s.cand, yy * rw, &mut s.picked);
            }
            let mut grew = false;
            for &i in &s.picked {
                let (x, y) = (roi[0] + (i % rw) as u32, roi[1] + (i / rw) as u32);
                if let Some(bg) = self.codebook.background_colour(x, y) {
                    let b2 = bg.iter().map(|v| v * v).sum::<f32>().max(1.0);
                    let x2 = color_rgb(color, x, y)
                        .iter()
                        .map(|&v| v as f32 * v as f32)
                        .sum::<f32>();
                    if x2 > lo2 * b2 && x2 < hi2 * b2 {
                        continue;
                    }
                }
                s.f[i] = true;
                grew = true;
            }
            if !grew {
                break;
            }
        }
    }

    /// The shadow rule of [`super::FusionConfig::shadow_min_warmth`]: shadow-like pixels of
    /// the region (inside the thermal view) leave it where thermal is cooler than that
    /// fraction of the median z of its confirmed, not shadow-like pixels.
    #[inline(always)]
    fn drop_cool_shadow(&self, s: &mut RoiScratch) {
        let Some(median) = median_z_where(s, |f, fl| f & (fl & (T_FG | SHADOW) == T_FG)) else {
            return;
        };
        let z_min = median * self.cfg.shadow_min_warmth as f32;
        for ((f, &fl), &z) in s.f.iter_mut().zip(&s.flags).zip(&s.z) {
            *f &= !((fl & (SHADOW | OUTSIDE) == SHADOW) & (z < z_min));
        }
    }

    /// Pass 1: where each colour pixel of the region lands in the thermal image, through the
    /// blob homography of its part.
    #[inline(always)]
    fn map_region(&self, roi: [u32; 4], reg: &Registered, s: &mut RoiScratch) {
        let maps: Vec<_> = reg
            .parts
            .iter()
            .map(|p| {
                self.geometry
                    .object_map(p.d)
                    .with_distort_table(self.tables.thermal_distort.as_ref())
            })
            .collect();
        let rw = (roi[2] - roi[0]) as usize;
        let (x0, x1) = (roi[0] as usize, roi[2] as usize);
        if maps.len() == 1 {
            s.part_of.fill(0);
        } else {
            let rows = SampleRows::new(&reg.samples);
            let boxes: Vec<(usize, [f64; 4])> = reg
                .parts
                .iter()
                .enumerate()
                .filter_map(|(k, p)| Some((k, p.color_box?)))
                .collect();
            for y in roi[1]..roi[3] {
                let base = (y - roi[1]) as usize * rw;
                for (k, x) in (x0..x1).enumerate() {
                    s.part_of[base + k] = match sole_box(&boxes, x as f64, y as f64) {
                        Some(p) => p,
                        None => self
                            .tables
                            .color_rect
                            .get(x, y as usize)
                            .and_then(|(rx, ry)| rows.nearest(ry, rx))
                            .unwrap_or(0),
                    } as u8;
                }
            }
        }
        s.row_x.resize(rw, 0.0);
        s.row_y.resize(rw, 0.0);
        for y in roi[1]..roi[3] {
            let base = (y - roi[1]) as usize * rw;
            let (at_x, at_y) = (&mut s.at_x[base..base + rw], &mut s.at_y[base..base + rw]);
            let Some(undistorted) = self.tables.color_undistorted.row(y as usize, x0, x1) else {
                at_x.fill(f64::NAN);
                continue;
            };
            if maps.len() == 1 {
                maps[0].apply_row_undistorted(undistorted, at_x, at_y);
                continue;
            }
            // Each part's map over the row, kept where the part owns the pixel: the vector
            // loop over the whole row beats a per-pixel choice of map.
            let part_of = &s.part_of[base..base + rw];
            for (p, map) in maps.iter().enumerate() {
                if !part_of.contains(&(p as u8)) {
                    continue;
                }
                map.apply_row_undistorted(undistorted, &mut s.row_x, &mut s.row_y);
                for k in 0..rw {
                    if part_of[k] == p as u8 {
                        (at_x[k], at_y[k]) = (s.row_x[k], s.row_y[k]);
                    }
                }
            }
        }
    }

    /// Pass 2: the thermal tests. Colour is consulted only where its answer is used: outside
    /// the thermal view and where either thermal threshold fires (the joint test, the edge
    /// band).
    ///
    /// The test reads the z image bilinearly: each thermal pixel is compared with its own
    /// Gaussian, and the z-scores are interpolated. (Interpolating the temperatures and
    /// comparing them with the nearest pixel's Gaussian, as a first reading of eq. 8 would,
    /// fires along every static thermal edge: half a pixel off a radiator's edge is tens of σ
    /// from the nearest pixel's mean.) Over a uniform background the two readings agree.
    #[inline(always)]
    fn thermal_tests(
        &self,
        z_img: &[f32],
        (tw, th): (u32, u32),
        local_t: &Mask,
        s: &mut RoiScratch,
    ) {
        let z_loose = self.thermal.config().z_threshold;
        let z_joint = self.thermal.config().z_threshold_joint;
        let fused = self.method == Method::Fused;
        let pixels = tw as usize * th as usize;
        let z_fits = tw > 0 && th > 0 && pixels < i32::MAX as usize && z_img.len() >= pixels;
        if self.method != Method::Thermal && z_fits {
            let planes = ThermalPlanes {
                at_x: &s.at_x,
                at_y: &s.at_y,
                flags: &mut s.flags,
                z: &mut s.z,
            };
            z_tests(planes, z_img, (tw, th), (z_loose, z_joint), fused);
            return;
        }
        let at = s.at_x.iter().zip(&s.at_y);
        for (((&tx, &ty), fl), zo) in at.zip(s.flags.iter_mut()).zip(s.z.iter_mut()) {
            if tx.is_nan() {
                continue;
            }
            let (Some(ix), Some(iy)) = (round_index(tx, tw), round_index(ty, th)) else {
                // Outside the thermal camera's view colour is the only witness: beyond the
                // paper, it decides alone there (shadow-like pixels excepted) rather than the
                // pixel being lost.
                if fused {
                    *fl = OUTSIDE | ASK;
                }
                continue;
            };
            *fl = match self.method {
                Method::Thermal => T_FG * local_t.get(ix, iy) as u8,
                _ => {
                    let z = bilinear(z_img, tw, th, tx, ty).abs();
                    *zo = z;
                    let t = (T_FG * (z > z_joint) as u8) | (T_LOOSE * (z > z_loose) as u8);
                    t | (ASK * (t != 0) as u8)
                }
            };
        }
    }

    /// Pass 3: the colour tests where pass 2 asked for them, a row at a time where the row
    /// has any: the row kernel answers every pixel from the row's first asked pixel to its
    /// last, faster than a per-pixel test answers the asked ones.
    #[inline(always)]
    fn colour_tests(
        &self,
        color: ColorFrame<'_>,
        local_c: &Mask,
        roi: [u32; 4],
        rw: usize,
        s: &mut RoiScratch,
    ) {
        s.row_fg.resize(rw, false);
        s.row_shadow.resize(rw, false);
        let radius = self.cfg.outside_support_px;
        for (yy, row) in s.flags.chunks_mut(rw).enumerate() {
            let y = roi[1] + yy as u32;
            // The row kernel over the span of the asked pixels only.
            let Some(first) = row.iter().position(|fl| fl & ASK != 0) else {
                continue;
            };
            let end = 1 + row.iter().rposition(|fl| fl & ASK != 0).unwrap_or(first);
            let by_row = self.codebook.relaxed_and_shadowed_row(
                color,
                roi[0] + first as u32,
                y,
                &mut s.row_fg[..end - first],
                &mut s.row_shadow[..end - first],
            );
            for (xx, fl) in row.iter_mut().enumerate().filter(|(_, fl)| **fl & ASK != 0) {
                let x = roi[0] + xx as u32;
                let (c_fg, shadowed) = if by_row {
                    (s.row_fg[xx - first], s.row_shadow[xx - first])
                } else {
                    self.codebook
                        .relaxed_and_shadowed(x, y, color_rgb(color, x, y))
                };
                *fl |= (C_FG * c_fg as u8) | (SHADOW * shadowed as u8);
                if *fl & OUTSIDE != 0 {
                    let on_mask = local_c.get(x, y);
                    *fl |= LOCAL * on_mask as u8;
                    // Colour alone, without thermal to veto a shadow: shadow-like is background;
                    // nor to veto noise: far from the colour camera's cleaned mask, too.
                    let alone = c_fg
                        && !shadowed
                        && !self.deep_shadow_alone(x, y, color_rgb(color, x, y))
                        && (on_mask || near_mask(local_c, x, y, radius));
                    *fl |= (T_FG | T_LOOSE) * alone as u8;
                }
            }
        }
    }

    /// The boundary rule of [`super::FusionConfig::edge_min_contrast`] over one region's mask:
    /// each call one pass, decided on the mask as it was (no pixel's change feeds another's).
    /// Pixels beside the mask may join where the colour is not shadow-like and either the
    /// first-tier thermal test fires or the thermal camera does not see them (and colour calls
    /// them background, not a deep shadow): there colour is the only
    /// witness, and its fixed threshold would otherwise keep out every low-contrast edge pixel
    /// that the rule takes inside the view (the six estimated-calibration scenes of the
    /// README: whole-frame FNR 0.09 to 0.13 points lower, F1 higher on each, measured before
    /// the shading below). A pixel beside
    /// the mask is compared with the interior's colour shaded down to
    /// [`super::FusionConfig::edge_min_shade`]; one inside it, with that colour as it is (the
    /// `KEEP` margin below already allows for the shading). Beyond the thermal view a pixel
    /// beside the mask joins when nearer the person than
    /// [`super::FusionConfig::edge_outside_join_ratio`] times its distance to the background.
    ///
    /// With `outside_join`, a further pass beyond the thermal view
    /// ([`super::FusionConfig::edge_outside_passes`]): only pixels beside the mask that the
    /// thermal camera does not see are decided, and only to join. Returns whether a pixel
    /// joined.
    #[inline(always)]
    fn refine_edges(
        &self,
        color: ColorFrame<'_>,
        roi: [u32; 4],
        s: &mut RoiScratch,
        outside_join: bool,
    ) -> bool {
        let (rw, rh) = ((roi[2] - roi[0]) as usize, (roi[3] - roi[1]) as usize);
        // The previous mask, padded by 3 pixels of background on every side so that the
        // 4-neighbour and 5×5-window reads below need no bounds tests.
        const P: usize = 3;
        let pw = rw + 2 * P;
        let ph = rh + 2 * P;
        s.prev.clear();
        s.prev.resize(pw * ph, false);
        for yy in 0..rh {
            s.prev[(yy + P) * pw + P..(yy + P) * pw + P + rw]
                .copy_from_slice(&s.f[yy * rw..(yy + 1) * rw]);
        }
        // One pass over the region's rows (only its own pixels can be interior: the padding is
        // background): the interior, and the pixels the rule decides, on the mask's edge and
        // inside it or free to join.
        s.interior.clear();
        s.interior.resize(pw * ph, false);
        s.picked.clear();
        s.cand.resize(rw, 0);
        for yy in 0..rh {
            let c = (yy + P) * pw + P;
            let (mid, near) = with_neighbours(&s.prev, c, pw, rw);
            let flags = &s.flags[yy * rw..(yy + 1) * rw];
            let outs = s.interior[c..c + rw].iter_mut().zip(s.cand.iter_mut());
            for ((inner, o), ((&fl, &m), (((&u, &d), &l), &r))) in
                outs.zip(flags.iter().zip(mid).zip(near))
            {
                *inner = m & u & d & l & r;
                let edge = (u ^ m) | (d ^ m) | (l ^ m) | (r ^ m);
                // Beyond the view only pixels colour calls background: one it calls foreground
                // but not alone (a deep shadow under `outside_shadow_min_ratio`) stays out.
                let may_join =
                    (fl & SHADOW == 0) & ((fl & T_LOOSE != 0) | (fl & (OUTSIDE | C_FG) == OUTSIDE));
                let decided = if outside_join {
                    !m & may_join & (fl & OUTSIDE != 0)
                } else {
                    m | may_join
                };
                *o = (edge & decided) as u8;
            }
            push_picked(&s.cand, yy * rw, &mut s.picked);
        }
        let rgb = |xx: usize, yy: usize| {
            let c = color_rgb(color, roi[0] + xx as u32, roi[1] + yy as u32);
            [c[0] as f32, c[1] as f32, c[2] as f32]
        };
        let d2 =
            |a: [f32; 3], b: [f32; 3]| (0..3).map(|k| (a[k] - b[k]) * (a[k] - b[k])).sum::<f32>();
        let min_c2 = self.cfg.edge_min_contrast * self.cfg.edge_min_contrast;
        let min_shade = self.cfg.edge_min_shade as f32;
        let outside_bias =
            (self.cfg.edge_outside_join_ratio * self.cfg.edge_outside_join_ratio) as f32;
        // An inside pixel leaves only when its colour is within this fraction of the
        // person-to-it distance from the background (under ~20 % coverage): rounded bodies
        // darken towards their silhouette, so "nearer the background" alone cuts them.
        const KEEP: f32 = 0.25;
        let mut joined = false;
        for &i in &s.picked {
            let (xx, yy) = (i % rw, i / rw);
            let q = (yy + P) * pw + xx + P;
            let inside = s.prev[q];
            let (mut sum, mut n) = ([0f32; 3], 0u32);
            for wy in 0..5 {
                let wrow = (yy + P + wy - 2) * pw + xx + P - 2;
                for wx in 0..5 {
                    if s.interior[wrow + wx] {
                        let c = rgb(xx + wx - 2, yy + wy - 2);
                        (0..3).for_each(|k| sum[k] += c[k]);
                        n += 1;
                    }
                }
            }
            if n == 0 {
                continue;
            }
            let Some(bg) = self
                .codebook
                .background_colour(roi[0] + xx as u32, roi[1] + yy as u32)
            else {
                continue;
            };
            let fg = sum.map(|v| v / n as f32);
            if d2(fg, bg) < min_c2 {
                continue;
            }
            let c = rgb(xx, yy);
            let to_bg = d2(c, bg);
            s.f[i] = if inside {
                to_bg > KEEP * KEEP * d2(c, fg)
            } else {
                // The person's colour shaded towards the silhouette: the interior's, scaled
                // by the factor in [min_shade, 1] nearest the pixel (its projection on fg).
                let ff = fg[0] * fg[0] + fg[1] * fg[1] + fg[2] * fg[2];
                let dot = c[0] * fg[0] + c[1] * fg[1] + c[2] * fg[2];
                let k = (dot / ff.max(1.0)).clamp(min_shade, 1.0);
                let bias = if s.flags[i] & OUTSIDE != 0 {
                    outside_bias
                } else {
                    1.0
                };
                let join = d2(c, fg.map(|v| v * k)) < bias * to_bg;
                joined |= join;
                join
            };
        }
        joined
    }
}

/// The median thermal z-score of the region's pixels that `keep(fused, flags)` selects (the
/// upper one of an even count; `None`: there are none), gathered in the scratch's buffer.
#[inline(always)]
fn median_z_where(s: &mut RoiScratch, keep: impl Fn(bool, u8) -> bool) -> Option<f32> {
    // Every z is written and only the kept ones are counted: no branch on the pixels (the
    // median does not depend on the order gathered). The buffer only grows: every slot the
    // median reads is written first, so it is not cleared.
    if s.zs.len() < s.z.len() {
        s.zs.resize(s.z.len(), 0.0);
    }
    let mut n = 0;
    for ((&f, &fl), &z) in s.f.iter().zip(&s.flags).zip(&s.z) {
        // SAFETY: n counts the pixels kept before this one, so n ≤ its index < z.len() ≤
        // zs.len().
        unsafe { *s.zs.get_unchecked_mut(n) = z };
        n += keep(f, fl) as usize;
    }
    if n == 0 {
        return None;
    }
    let (_, median, _) = s.zs[..n].select_nth_unstable_by(n / 2, f32::total_cmp);
    Some(*median)
}

/// The one part whose track's box (colour px, `[x0, y0, x1, y1)`) holds the point, when exactly
/// one does. Where a merged blob's people do not overlap, their own boxes say whose a pixel is
/// better than the nearest scan-line sample, which a person colour hardly sees (camouflage)
/// lacks; where the boxes overlap, or no box reaches, the samples decide.
fn sole_box(boxes: &[(usize, [f64; 4])], x: f64, y: f64) -> Option<usize> {
    let mut holders = boxes
        .iter()
        .filter(|(_, b)| b[0] <= x && x < b[2] && b[1] <= y && y < b[3]);
    match (holders.next(), holders.next()) {
        (Some((k, _)), None) => Some(*k),
        _ => None,
    }
}

/// The colour at an in-image pixel (grey replicated); black outside (never asked).
#[inline]
pub(super) fn color_rgb(frame: ColorFrame<'_>, x: u32, y: u32) -> [u8; 3] {
    let (w, h) = frame.dimensions();
    if x >= w || y >= h {
        return [0; 3];
    }
    let i = y as usize * w as usize + x as usize;
    match frame {
        ColorFrame::Rgb(img) => {
            let p = &img.as_raw()[3 * i..3 * i + 3];
            [p[0], p[1], p[2]]
        }
        ColorFrame::Gray(img) => [img.as_raw()[i]; 3],
    }
}

/// The hull fill, leaving out the pixels whose thermal pixel has been in the local thermal mask
/// for at least `frames` frames in a row and at least `ratio` times as long as the median of
/// the region's confirmed pixels (both modalities): the warm chair a walker passes, whose heat
/// the fill would otherwise take in the gaps between their legs. A person's own holes
/// (clothing the background's colour) have been warm as long as the rest of them, a seated
/// person's too; a walker's body is warm only for the frames it takes to pass, the chair since
/// it was left.
///
/// Only the pixels the fill would take are looked up, and the median is taken over the
/// confirmed pixels on a grid of at most [`STATIC_GRID`] of the region's pixels (over all of
/// them where that finds fewer than [`STATIC_MIN_SAMPLES`]). Against the rule off, this form
/// costs `Pipeline::process` +1.7 % instructions; a count of the confirmed pixels and a sample
/// by a filtered `step_by` cost +3.4 % (README). The first form, a look-up for every warm pixel
/// of the region, had cost +8 % against the build before the rule.
#[inline(always)]
fn hull_fill_leaving_static(
    s: &mut RoiScratch,
    (w, h): (usize, usize),
    (max_gap, outside_holes): (usize, bool),
    (streak, (tw, th)): (&[u16], (u32, u32)),
    (frames, ratio): (u32, f64),
) {
    // The pipeline sizes the count by the thermal frame, which it checks against the rig.
    debug_assert_eq!(streak.len(), tw as usize * th as usize);
    // Out of the scratch while the fill borrows it; put back after.
    let (at_x, at_y) = (std::mem::take(&mut s.at_x), std::mem::take(&mut s.at_y));
    let at = warm_count_at((&at_x, &at_y), streak, (tw, th));
    let floor = static_floor(&s.flags, at, (frames, ratio), &mut s.streaks, false);
    hull_fill(s, w, h, max_gap, outside_holes, |i| {
        at(i).is_some_and(|v| v as f64 >= floor)
    });
    (s.at_x, s.at_y) = (at_x, at_y);
}

/// The warm count (frames in a row in the local thermal mask) of the thermal pixel a region
/// pixel maps to (`at`: its thermal coordinates); `None` beyond the thermal view.
#[inline(always)]
fn warm_count_at<'a>(
    (at_x, at_y): (&'a [f64], &'a [f64]),
    streak: &'a [u16],
    (tw, th): (u32, u32),
) -> impl Fn(usize) -> Option<u16> + Copy + 'a {
    move |i| {
        let ix = round_index(*at_x.get(i)?, tw)?;
        let iy = round_index(*at_y.get(i)?, th)?;
        streak.get(iy as usize * tw as usize + ix as usize).copied()
    }
}

/// `max(frames, ratio × median)` of the warm counts (`at`) of the region's confirmed pixels
/// (both modalities, inside the thermal view) on a grid of at most [`STATIC_GRID`] of its
/// pixels; of all of them where the grid finds fewer than [`STATIC_MIN_SAMPLES`]. With
/// `warm_if_none` and no confirmed pixel at all, of the pixels where the raised thermal test
/// fires instead (a person colour never sees, who may have stood still).
#[inline(always)]
fn static_floor(
    flags: &[u8],
    at: impl Fn(usize) -> Option<u16>,
    (frames, ratio): (u32, f64),
    streaks: &mut Vec<u16>,
    warm_if_none: bool,
) -> f64 {
    let floor = static_floor_of(flags, &at, (frames, ratio), streaks, |fl| {
        fl & (T_FG | C_FG | OUTSIDE) == T_FG | C_FG
    });
    match floor {
        Some(f) => f,
        None if warm_if_none => static_floor_of(flags, &at, (frames, ratio), streaks, |fl| {
            fl & (T_FG | OUTSIDE) == T_FG
        })
        .unwrap_or(frames as f64),
        None => frames as f64,
    }
}

/// [`static_floor`] over the pixels `pick` selects; `None` when it selects none.
#[inline(always)]
fn static_floor_of(
    flags: &[u8],
    at: &impl Fn(usize) -> Option<u16>,
    (frames, ratio): (u32, f64),
    streaks: &mut Vec<u16>,
    confirmed: impl Fn(u8) -> bool,
) -> Option<f64> {
    let n = flags.len();
    let mut step = n.div_ceil(STATIC_GRID).max(1);
    loop {
        streaks.clear();
        for i in (0..n).step_by(step) {
            if confirmed(flags[i]) {
                streaks.extend(at(i));
            }
        }
        if step == 1 || streaks.len() >= STATIC_MIN_SAMPLES {
            break;
        }
        step = 1;
    }
    if streaks.is_empty() {
        return None;
    }
    let m = streaks.len() / 2;
    Some((frames as f64).max(ratio * *streaks.select_nth_unstable(m).1 as f64))
}

/// The region's pixels sampled for the median warm streak of its confirmed ones ...
const STATIC_GRID: usize = 1024;
/// ... and the fewest confirmed ones that median is taken over.
const STATIC_MIN_SAMPLES: usize = 32;

/// Region from the fused evidence: a gap of at most `max_gap` pixels between two fused pixels
/// of a row or a column is filled with the thermal pixels in it (colour holes where clothing
/// matches the background), while warm pixels beyond the fused extent, or across a wider gap (a
/// chair or a radiator beside the person), stay out. With `outside_holes`
/// ([`super::FusionConfig::hull_outside_holes`]), beyond the thermal view, where there is no
/// thermal pixel, the colour camera's cleaned mask stands in, but only in a hole: a pixel in both
/// a row's gap and a column's.
///
/// `keep_out(i)` vetoes a thermal pixel ([`hull_fill_leaving_static`]); it is asked only about
/// the thermal pixels in a gap.
#[inline(always)]
fn hull_fill(
    s: &mut RoiScratch,
    w: usize,
    h: usize,
    max_gap: usize,
    outside_holes: bool,
    keep_out: impl Fn(usize) -> bool,
) {
    s.prev.clear();
    s.prev.extend_from_slice(&s.f);
    if outside_holes {
        s.row_gap.clear();
        s.row_gap.resize(s.f.len(), false);
    }
    let (src, f, flags, row_gap) = (&s.prev, &mut s.f, &s.flags, &mut s.row_gap);
    let local = |i: usize| outside_holes & (flags[i] & (OUTSIDE | LOCAL) == OUTSIDE | LOCAL);
    let mut fill = |i: usize| {
        f[i] |= flags[i] & T_FG != 0 && !keep_out(i);
        if local(i) {
            row_gap[i] = true;
        }
    };
    // Rows: each run's first and last pixel are marked in a branch-free pass; a gap lies
    // between one run's last pixel and the next run's first.
    s.cand.resize(w, 0);
    for y in 0..h {
        run_ends(&src[y * w..(y + 1) * w], &mut s.cand);
        s.picked.clear();
        push_picked(&s.cand, 0, &mut s.picked);
        let mut last: Option<usize> = None;
        for &x in &s.picked {
            let ends = s.cand[x];
            if let (Some(l), true) = (last, ends & RUN_START != 0) {
                if x - l - 1 <= max_gap {
                    (l + 1..x).for_each(|m| fill(y * w + m));
                }
            }
            if ends & RUN_END != 0 {
                last = Some(x);
            }
        }
    }
    // Columns, a row at a time (memory order) with each column's last fused row: the
    // columns whose gap closes in this row are marked in a branch-free pass.
    s.last_row.clear();
    s.last_row.resize(w, u32::MAX);
    for y in 0..h {
        let row = &src[y * w..(y + 1) * w];
        let yu = y as u32;
        for ((c, &set), &l) in s.cand.iter_mut().zip(row).zip(&s.last_row) {
            // With no fused row yet (u32::MAX) the gap wraps to y, which `l != MAX` vetoes.
            let gap = yu.wrapping_sub(l).wrapping_sub(1);
            *c = (set & (l != u32::MAX) & (gap >= 1) & (gap as usize <= max_gap)) as u8;
        }
        s.picked.clear();
        push_picked(&s.cand, 0, &mut s.picked);
        for &x in &s.picked {
            let l = s.last_row[x] as usize;
            for i in (l + 1..y).map(|m| m * w + x) {
                s.f[i] |= (s.flags[i] & T_FG != 0 && !keep_out(i)) | (local(i) && s.row_gap[i]);
            }
        }
        for (l, &set) in s.last_row.iter_mut().zip(row) {
            *l = if set { yu } else { *l };
        }
    }
}

/// The link rule of [`super::FusionConfig::outside_link_shadow_ratio`]. Beyond the thermal
/// view colour decides alone, and a cast shadow there, darker than the codebook's shadow floor,
/// is colour foreground as much as the person is. Inside the view the AND removes the shadow,
/// so a shadow reaching beyond the view is cut off from the person's fused pixels, while a
/// person crossing the view's edge is one body across it. A fused pixel beyond the view is
/// linked where a chain of such pixels (8-connected) reaches a fused pixel inside the view
/// (reaching a first-tier warm one too changed the scenes' figures by at most 0.01 points, and
/// thermal noise fires that test on cold pixels); an unlinked one that is the background's
/// colour, darker, down to `dark` of its brightness leaves the region. Dark clothes are as
/// dark, which is why linked pixels keep colour's answer. Parts of a region with no fused
/// pixel inside the view (as a person the thermal camera does not see at all) keep it too.
///
/// A removed pixel keeps its flags, so the hull fill (a gap between fused pixels) and the
/// edge rules (a pixel beside the region) may take it back, as they may any pixel colour
/// calls foreground. That is what keeps the fragments of a camouflaged person beyond the view
/// next to their linked body: clearing the flags too (removal for good) took 0.6 points more
/// shadow out in `stress` but cost 0.07–0.26 points more FNR (estimated calibration,
/// seeds 1–3: 1.66 / 2.48 / 2.24 % against 1.59 / 2.31 / 1.98 %).
#[inline(always)]
fn drop_unlinked_outside(
    s: &mut RoiScratch,
    (color, roi, codebook): (ColorFrame<'_>, [u32; 4], &crate::bgs::CodebookModel),
    dark: f32,
) {
    let (w, h) = ((roi[2] - roi[0]) as usize, (roi[3] - roi[1]) as usize);
    if w == 0 || h == 0 {
        return;
    }
    // The box of the region's pixels beyond the view (a strip along the view's edge), grown
    // by one for their neighbours: the window the rule reads.
    let (mut x0, mut x1, mut y0, mut y1) = (w, 0, h, 0);
    for (y, fl) in s.flags.chunks(w).enumerate() {
        if let Some(a) = fl.iter().position(|&v| v & OUTSIDE != 0) {
            let b = fl.iter().rposition(|&v| v & OUTSIDE != 0).unwrap_or(a);
            (x0, x1, y0, y1) = (x0.min(a), x1.max(b), y0.min(y), y);
        }
    }
    if y0 > y1 {
        return;
    }
    let (x0, x1) = (x0.saturating_sub(1), (x1 + 1).min(w - 1));
    let (y0, y1) = (y0.saturating_sub(1), (y1 + 1).min(h - 1));
    // The window's fused pixels, padded by one so that a neighbour is a fixed offset.
    const ANCHOR: u8 = 1;
    const BEYOND: u8 = 2;
    const LINKED: u8 = 3;
    let (ww, wh) = (x1 - x0 + 1, y1 - y0 + 1);
    let pw = ww + 2;
    let (link, stack) = (&mut s.link, &mut s.picked);
    link.clear();
    link.resize(pw * (wh + 2), 0);
    let mut n_beyond = 0u32;
    for y in y0..=y1 {
        let (f, fl) = (
            &s.f[y * w + x0..=y * w + x1],
            &s.flags[y * w + x0..=y * w + x1],
        );
        let row = &mut link[(y - y0 + 1) * pw + 1..][..ww];
        for ((l, &f), &fl) in row.iter_mut().zip(f).zip(fl) {
            let v = f as u8 * (ANCHOR + (fl & OUTSIDE != 0) as u8);
            *l = v;
            n_beyond += (v == BEYOND) as u32;
        }
    }
    if n_beyond == 0 {
        return;
    }
    let offsets = [pw + 1, pw, pw - 1, 1].map(|o| [o as isize, -(o as isize)]);
    let near = |p: usize| {
        offsets
            .iter()
            .flatten()
            .map(move |&o| p.wrapping_add_signed(o))
    };
    stack.clear();
    for p in pw..pw * (wh + 1) {
        if link[p] == BEYOND && near(p).any(|q| link[q] == ANCHOR) {
            link[p] = LINKED;
            stack.push(p);
        }
    }
    let mut n_linked = 0u32;
    while let Some(p) = stack.pop() {
        n_linked += 1;
        for q in near(p) {
            if link[q] == BEYOND {
                link[q] = LINKED;
                stack.push(q);
            }
        }
    }
    if n_linked == n_beyond {
        return;
    }
    // Parts (by index, up to 64; later ones are left alone) with a fused pixel in the view.
    let mut seen_parts = 0u64;
    for ((&f, &fl), &k) in s.f.iter().zip(&s.flags).zip(&s.part_of) {
        if f && fl & OUTSIDE == 0 {
            seen_parts |= 1u64.checked_shl(k as u32).unwrap_or(0);
        }
    }
    let seen = |k: u8| k < 64 && seen_parts >> k & 1 != 0;
    for y in y0..=y1 {
        let row = &link[(y - y0 + 1) * pw + 1..][..ww];
        for (x, _) in row.iter().enumerate().filter(|(_, &l)| l == BEYOND) {
            let i = y * w + x0 + x;
            let (cx, cy) = (roi[0] + (x0 + x) as u32, roi[1] + y as u32);
            if seen(s.part_of[i])
                && codebook.shadowed_down_to(cx, cy, color_rgb(color, cx, cy), dark)
            {
                // Its flags stay: the hull fill and the edge rules after this decide it again
                // like any pixel beside the region (see the function's doc).
                s.f[i] = false;
            }
        }
    }
}

/// Marks of [`run_ends`].
const RUN_START: u8 = 1;
const RUN_END: u8 = 2;

/// Per pixel of `row`, [`RUN_START`] where a run of set pixels begins and [`RUN_END`] where
/// one ends (both for a run of one), into `out`.
fn run_ends(row: &[bool], out: &mut [u8]) {
    let n = row.len().min(out.len());
    if n == 0 {
        return;
    }
    let (row, out) = (&row[..n], &mut out[..n]);
    let mark = |left: bool, here: bool, right: bool| {
        ((here & !left) as u8 * RUN_START) | ((here & !right) as u8 * RUN_END)
    };
    if n == 1 {
        out[0] = mark(false, row[0], false);
        return;
    }
    out[0] = mark(false, row[0], row[1]);
    out[n - 1] = mark(row[n - 2], row[n - 1], false);
    for (o, ((&l, &c), &r)) in out[1..n - 1]
        .iter_mut()
        .zip(row.iter().zip(&row[1..]).zip(&row[2..]))
    {
        *o = mark(l, c, r);
    }
}

/// Grows the region by up to `steps` 4-connected pixels into the colour band: pixels both
/// colour and the first-tier thermal test call foreground, and not shadow-like.
#[inline(always)]
fn grow_into(s: &mut RoiScratch, w: usize, h: usize, steps: u32) {
    // The previous state padded by one pixel of background, so that every pixel reads its
    // four neighbours without bounds tests (and the loop vectorises).
    let pw = w + 2;
    for _ in 0..steps {
        pad_into(&s.f, w, h, &mut s.prev);
        for y in 0..h {
            let (mid, near) = with_neighbours(&s.prev, (y + 1) * pw + 1, pw, w);
            let flags = &s.flags[y * w..(y + 1) * w];
            let out = &mut s.f[y * w..(y + 1) * w];
            for ((o, (&fl, &m)), (((&u, &d), &l), &r)) in
                out.iter_mut().zip(flags.iter().zip(mid)).zip(near)
            {
                let allowed = fl & (C_FG | T_LOOSE | SHADOW) == C_FG | T_LOOSE;
                *o = m | (allowed & (u | d | l | r));
            }
        }
    }
}

/// Appends `base + k` for each nonzero `cand[k]`, eight bytes at a time (most are zero).
#[inline(always)]
fn push_picked(cand: &[u8], base: usize, out: &mut Vec<usize>) {
    let mut chunks = cand.chunks_exact(8);
    for (c, chunk) in (&mut chunks).enumerate() {
        let mut word = u64::from_le_bytes(chunk.try_into().expect("chunks of 8"));
        while word != 0 {
            let b = word.trailing_zeros() / 8;
            out.push(base + c * 8 + b as usize);
            word &= !(0xff << (8 * b));
        }
    }
    let start = cand.len() - chunks.remainder().len();
    for (k, &v) in chunks.remainder().iter().enumerate() {
        if v != 0 {
            out.push(base + start + k);
        }
    }
}

/// A pixel's four neighbours, `(((up, down), left), right)`.
type Neighbours<'a> = (((&'a bool, &'a bool), &'a bool), &'a bool);

/// The `n` pixels of a padded plane from index `c` (its row stride `pw`), and alongside them
/// their four neighbours as `(((up, down), left), right)`: the padding spares the bounds
/// tests, so the loops over them vectorise.
#[inline(always)]
fn with_neighbours(
    p: &[bool],
    c: usize,
    pw: usize,
    n: usize,
) -> (&[bool], impl Iterator<Item = Neighbours<'_>>) {
    let (up, down) = (&p[c - pw..c - pw + n], &p[c + pw..c + pw + n]);
    let (left, right) = (&p[c - 1..c - 1 + n], &p[c + 1..c + 1 + n]);
    (&p[c..c + n], up.iter().zip(down).zip(left).zip(right))
}

/// `f` (`w` × `h`) with a border of one background pixel, into `out`.
#[inline(always)]
fn pad_into(f: &[bool], w: usize, h: usize, out: &mut Vec<bool>) {
    let pw = w + 2;
    out.clear();
    out.resize(pw * (h + 2), false);
    for y in 0..h {
        out[(y + 1) * pw + 1..(y + 1) * pw + 1 + w].copy_from_slice(&f[y * w..(y + 1) * w]);
    }
}

/// The privacy support (`FrameOutput::privacy_support`) over a region: the thermal
/// camera's cleaned mask, each pixel at the thermal pixel it maps to.
fn privacy_support(s: &RoiScratch, roi: [u32; 4], local_t: &Mask, support: &mut Mask) {
    let (rw, rh) = ((roi[2] - roi[0]) as usize, (roi[3] - roi[1]) as usize);
    let ow = support.width() as usize;
    let (tw, th) = local_t.dimensions();
    let support_raw = support.as_raw_mut();
    for yy in 0..rh {
        let start = (roi[1] as usize + yy) * ow + roi[0] as usize;
        let at = s.at_x[yy * rw..(yy + 1) * rw]
            .iter()
            .zip(&s.at_y[yy * rw..(yy + 1) * rw]);
        for (o, (&tx, &ty)) in support_raw[start..start + rw].iter_mut().zip(at) {
            if let (Some(ix), Some(iy)) = (round_index(tx, tw), round_index(ty, th)) {
                *o |= crate::mask::FG * local_t.get(ix, iy) as u8;
            }
        }
    }
}

/// `x.round()` (half away from zero) as an index in `0..n`, `None` outside (or NaN). Exact,
/// and without the libm call `f64::round` costs on baseline x86-64 (no SSE4.1).
#[inline]
pub(super) fn round_index(x: f64, n: u32) -> Option<u32> {
    // round(x) ∈ [0, n) exactly when −½ < x < n − ½.
    if !(x > -0.5 && x < n as f64 - 0.5) {
        return None;
    }
    let i = x as i64; // truncates; |x| < 2³² so `x − i` is exact
    Some((i + (x - i as f64 >= 0.5) as i64) as u32)
}

/// The region's planes pass 2 reads and writes.
struct ThermalPlanes<'a> {
    at_x: &'a [f64],
    at_y: &'a [f64],
    flags: &'a mut [u8],
    z: &'a mut [f32],
}

/// Pass 2's z-score tests (not the thermal-only baseline) over the whole region, with the same
/// operations as the per-pixel loop: the view test is `round_index`'s, and the bilinear read
/// clamps its four taps, which inside the image are the unclamped ones (bit for bit
/// [`bilinear`]). Blocks of branch-free loops without `Option` ([`z_tests_lanes`]), and a
/// hand-written AVX2 kernel where the CPU has it ([`z_tests_avx2`]). `tw`, `th` > 0, `tw × th` < 2³¹, and `z_img` holds at least
/// `tw × th` values.
fn z_tests(
    p: ThermalPlanes<'_>,
    z_img: &[f32],
    size: (u32, u32),
    z_thresholds: (f32, f32),
    fused: bool,
) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked just above).
        unsafe { z_tests_avx2(p, z_img, size, z_thresholds, fused) };
        return;
    }
    z_tests_lanes(p, z_img, size, z_thresholds, fused);
}

/// [`z_tests_lanes`] four pixels at a time in AVX2 intrinsics, the tail by
/// [`z_tests_lanes`]. Written by hand because the compiler left the bilinear read and the
/// tests scalar (about 70 instructions a pixel, 8 % of the pipeline's); the same IEEE
/// operations in the same order (no FMA; the floor by rounding, the same integer), so bit for
/// bit the portable form.
///
/// # Safety
/// The CPU must have AVX2; `tw`, `th` > 0, `tw × th` < 2³¹ and `z_img.len() ≥ tw × th`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn z_tests_avx2(
    p: ThermalPlanes<'_>,
    z_img: &[f32],
    (tw, th): (u32, u32),
    (z_loose, z_joint): (f32, f32),
    fused: bool,
) {
    use crate::fuse::sample::{bilinear4_avx2, narrow_mask_avx2};
    use std::arch::x86_64::*;
    let n = p
        .at_x
        .len()
        .min(p.at_y.len())
        .min(p.flags.len())
        .min(p.z.len());
    let body = n - n % 4;
    let (wf, hf) = (tw as f64 - 0.5, th as f64 - 0.5);
    let outside = if fused { OUTSIDE | ASK } else { 0 };
    // SAFETY (the whole loop): every plane holds n ≥ k + 4 values at k; the taps' indices are
    // clamped into 0..tw·th, inside z_img (the caller's contract), and fit an i32 there.
    unsafe {
        let (m_half, m_two) = (_mm256_set1_pd(-0.5), _mm256_set1_pd(-2.0));
        let (wfv, hfv) = (_mm256_set1_pd(wf), _mm256_set1_pd(hf));
        let (wcap, hcap) = (_mm256_set1_pd(wf + 2.0), _mm256_set1_pd(hf + 2.0));
        let zero_i = _mm_setzero_si128();
        let (zl, zj) = (_mm_set1_ps(z_loose), _mm_set1_ps(z_joint));
        let abs_mask = _mm_castsi128_ps(_mm_set1_epi32(i32::MAX));
        let (t_fg, t_loose, ask) = (
            _mm_set1_epi32(T_FG as i32),
            _mm_set1_epi32(T_LOOSE as i32),
            _mm_set1_epi32(ASK as i32),
        );
        let out_v = _mm_set1_epi32(outside as i32);
        // Byte 0 of each 32-bit lane.
        let pack = _mm_setr_epi8(0, 4, 8, 12, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1);
        let zp = z_img.as_ptr();
        let (ax, ay) = (p.at_x.as_ptr(), p.at_y.as_ptr());
        let (fp, zo) = (p.flags.as_mut_ptr(), p.z.as_mut_ptr());
        let mut k = 0;
        while k < body {
            let (x, y) = (_mm256_loadu_pd(ax.add(k)), _mm256_loadu_pd(ay.add(k)));
            let inside = _mm256_and_pd(
                _mm256_and_pd(
                    _mm256_cmp_pd::<_CMP_GT_OQ>(x, m_half),
                    _mm256_cmp_pd::<_CMP_LT_OQ>(x, wfv),
                ),
                _mm256_and_pd(
                    _mm256_cmp_pd::<_CMP_GT_OQ>(y, m_half),
                    _mm256_cmp_pd::<_CMP_LT_OQ>(y, hfv),
                ),
            );
            let nan_x = _mm256_cmp_pd::<_CMP_UNORD_Q>(x, x);
            // `floor`'s clamp: max then min (max returns its second operand, −2, for NaN).
            let xc = _mm256_min_pd(_mm256_max_pd(x, m_two), wcap);
            let yc = _mm256_min_pd(_mm256_max_pd(y, m_two), hcap);
            let zz = bilinear4_avx2(zp, (tw, th), xc, yc);
            let zz = _mm_and_ps(zz, abs_mask);
            let t = _mm_or_si128(
                _mm_and_si128(_mm_castps_si128(_mm_cmpgt_ps(zz, zj)), t_fg),
                _mm_and_si128(_mm_castps_si128(_mm_cmpgt_ps(zz, zl)), t_loose),
            );
            let in_view = _mm_or_si128(t, _mm_andnot_si128(_mm_cmpeq_epi32(t, zero_i), ask));
            let old_f = _mm_cvtepu8_epi32(_mm_cvtsi32_si128(
                (fp.add(k) as *const i32).read_unaligned(),
            ));
            let (ins, nan) = (narrow_mask_avx2(inside), narrow_mask_avx2(nan_x));
            let off_view = _mm_blendv_epi8(out_v, old_f, nan);
            let fl = _mm_blendv_epi8(off_view, in_view, ins);
            (fp.add(k) as *mut i32).write_unaligned(_mm_cvtsi128_si32(_mm_shuffle_epi8(fl, pack)));
            let old_z = _mm_loadu_ps(zo.add(k));
            _mm_storeu_ps(zo.add(k), _mm_blendv_ps(old_z, zz, _mm_castsi128_ps(ins)));
            k += 4;
        }
    }
    let rest = ThermalPlanes {
        at_x: &p.at_x[body..n],
        at_y: &p.at_y[body..n],
        flags: &mut p.flags[body..n],
        z: &mut p.z[body..n],
    };
    z_tests_lanes(rest, z_img, (tw, th), (z_loose, z_joint), fused);
}

#[inline(always)]
fn z_tests_lanes(
    p: ThermalPlanes<'_>,
    z_img: &[f32],
    (tw, th): (u32, u32),
    (z_loose, z_joint): (f32, f32),
    fused: bool,
) {
    let n = p
        .at_x
        .len()
        .min(p.at_y.len())
        .min(p.flags.len())
        .min(p.z.len());
    let (at_x, at_y, flags, zs) = (&p.at_x[..n], &p.at_y[..n], &mut p.flags[..n], &mut p.z[..n]);
    let (wf, hf) = (tw as f64 - 0.5, th as f64 - 0.5);
    let (w, wmax, hmax) = (tw as i32, tw as i32 - 1, th as i32 - 1);
    let outside = if fused { OUTSIDE | ASK } else { 0 };
    // 32-bit floors and indices, so that the loops vectorise; coordinates are first clamped a
    // little beyond the image, which changes nothing inside it (the only place z is used).
    let floor = |v: f64, hi: f64| {
        let v = v.max(-2.0).min(hi + 2.0);
        // SAFETY: v is finite (`max` drops a NaN) and within −2 … 2³¹ − 1.5.
        let i: i32 = unsafe { v.to_int_unchecked() };
        (v, i - ((i as f64) > v) as i32)
    };
    // Blocks of lanes in three loops: taps and weights, the gathers, the tests. The first and
    // last vectorise; with the gathers in them they did not (LLVM's cost model).
    const B: usize = 64;
    let (mut idx, mut taps) = ([[0i32; 4]; B], [[0f32; 4]; B]);
    let (mut wx, mut wy) = ([0f64; B], [0f64; B]);
    let mut start = 0;
    while start < n {
        let len = B.min(n - start);
        let (bx, by) = (&at_x[start..start + len], &at_y[start..start + len]);
        for k in 0..len {
            let ((xc, xi), (yc, yi)) = (floor(bx[k], wf), floor(by[k], hf));
            (wx[k], wy[k]) = (xc - xi as f64, yc - yi as f64);
            let (x0, x1) = (xi.clamp(0, wmax), (xi + 1).clamp(0, wmax));
            let (y0, y1) = (yi.clamp(0, hmax) * w, (yi + 1).clamp(0, hmax) * w);
            idx[k] = [y0 + x0, y0 + x1, y1 + x0, y1 + x1];
        }
        for (t, i) in taps[..len].iter_mut().zip(&idx[..len]) {
            // SAFETY: 0 ≤ y·w + x ≤ (th − 1)·tw + tw − 1 < tw·th ≤ z_img.len() (the caller's
            // contract, checked by `thermal_tests`), and tw·th < 2³¹ there.
            *t = i.map(|i| unsafe { *z_img.get_unchecked(i as usize) });
        }
        let (fl, zo) = (&mut flags[start..start + len], &mut zs[start..start + len]);
        for k in 0..len {
            let (x, y) = (bx[k], by[k]);
            let inside = (x > -0.5) & (x < wf) & (y > -0.5) & (y < hf);
            let (fx, fy) = (wx[k], wy[k]);
            let [a, b, c, d] = taps[k].map(|v| v as f64);
            let top = a * (1.0 - fx) + b * fx;
            let bottom = c * (1.0 - fx) + d * fx;
            let z = ((top * (1.0 - fy) + bottom * fy) as f32).abs();
            let t = (T_FG * (z > z_joint) as u8) | (T_LOOSE * (z > z_loose) as u8);
            let in_view = t | (ASK * (t != 0) as u8);
            // A NaN x (nowhere) leaves the pixel's flags and z as they were.
            fl[k] = if inside {
                in_view
            } else if x.is_nan() {
                fl[k]
            } else {
                outside
            };
            zo[k] = if inside { z } else { zo[k] };
        }
        start += len;
    }
}

/// Whether some foreground pixel of `mask` lies within `r` of (x, y) (a square window,
/// clipped to the image), or `r` is 0 (the rule off). Asked only of pixels beyond the thermal
/// view that colour calls foreground, most of them on the mask itself: the pixel is read first,
/// then the window's row segments.
fn near_mask(mask: &Mask, x: u32, y: u32, r: u32) -> bool {
    if r == 0 || mask.get(x, y) {
        return true;
    }
    let (w, h) = mask.dimensions();
    if x >= w || y >= h {
        return false;
    }
    let (x0, x1) = (
        x.saturating_sub(r) as usize,
        x.saturating_add(r).min(w - 1) as usize,
    );
    let raw = mask.as_raw();
    (y.saturating_sub(r)..=y.saturating_add(r).min(h - 1)).any(|yy| {
        let row = yy as usize * w as usize;
        raw[row + x0..=row + x1]
            .iter()
            .any(|&v| v != crate::mask::BG)
    })
}

#[cfg(test)]
mod tests {
    use super::{
        grow_into, hull_fill, hull_fill_leaving_static, near_mask, push_picked, round_index,
        sole_box, static_floor, z_tests, z_tests_lanes, Mask, RoiScratch, ThermalPlanes, ASK, C_FG,
        LOCAL, OUTSIDE, SHADOW, STATIC_MIN_SAMPLES, T_FG, T_LOOSE,
    };
    use crate::bgs::{ThermalConfig, ThermalFrame, ThermalModel};
    use crate::fuse::sample::bilinear;
    use crate::rng::Rng;
    use image::{GrayImage, Luma};

    /// A model trained on `level(x)` plus noise, the z image of a frame at the model's mean,
    /// and the model.
    fn model_and_z(level: impl Fn(u32) -> f64) -> (ThermalModel, GrayImage, Vec<f32>) {
        let mut rng = Rng::new(3);
        let train: Vec<GrayImage> = (0..40)
            .map(|_| {
                GrayImage::from_fn(16, 8, |x, _| {
                    Luma([(level(x) + rng.normal()).round() as u8])
                })
            })
            .collect();
        let frames: Vec<ThermalFrame> = train.iter().map(ThermalFrame::U8).collect();
        let model = ThermalModel::train(ThermalConfig::default(), &frames).unwrap();
        let now = GrayImage::from_fn(16, 8, |x, _| Luma([level(x).round() as u8]));
        let mut z = Vec::new();
        model.z_image(now.as_raw(), &mut z);
        (model, now, z)
    }

    /// Between the pixels of a static warm edge (a radiator against the wall, part of the
    /// background), the sampled z image stays near 0, where interpolating the temperatures
    /// against the nearest pixel's Gaussian reads a person.
    #[test]
    fn a_pixel_belongs_to_the_one_box_that_holds_it_else_to_the_samples() {
        let boxes = [(0, [0.0, 0.0, 10.0, 20.0]), (1, [8.0, 0.0, 18.0, 20.0])];
        assert_eq!(sole_box(&boxes, 2.0, 5.0), Some(0));
        assert_eq!(sole_box(&boxes, 15.0, 5.0), Some(1));
        // Both boxes, or none: no answer (the scan-line samples decide).
        assert_eq!(sole_box(&boxes, 9.0, 5.0), None);
        assert_eq!(sole_box(&boxes, 30.0, 5.0), None);
        assert_eq!(sole_box(&boxes, 2.0, 20.0), None);
        assert_eq!(sole_box(&[], 2.0, 5.0), None);
    }

    #[test]
    fn a_static_thermal_edge_does_not_fire_between_its_pixels() {
        let (model, now, z) = model_and_z(|x| if x < 8 { 60.0 } else { 120.0 });
        let z_loose = ThermalConfig::default().z_threshold;
        for y in 1..7 {
            // Just left of the midpoint between columns 7 (wall) and 8 (radiator).
            let (tx, ty) = (7.45, y as f64);
            let sampled = bilinear(&z, 16, 8, tx, ty).abs();
            let temperature = bilinear(now.as_raw(), 16, 8, tx, ty);
            let nearest = model.z_score_at(7, y, temperature).unwrap().abs();
            assert!(sampled < 1.0, "row {y}: z image sampled {sampled}");
            assert!(
                nearest > 10.0 * z_loose,
                "row {y}: the nearest-model reading {nearest}"
            );
        }
    }

    /// Over a uniform background the two readings agree: z is affine in the temperature when
    /// the mean and σ do not change from pixel to pixel.
    #[test]
    fn over_a_uniform_background_the_z_image_reads_as_the_temperatures_do() {
        let (model, _, _) = model_and_z(|_| 60.0);
        // A warm person's edge over that background.
        let frame = GrayImage::from_fn(16, 8, |x, _| Luma([if x < 8 { 60 } else { 95 }]));
        let mut z = Vec::new();
        model.z_image(frame.as_raw(), &mut z);
        let uniform = ThermalModel::train(
            ThermalConfig::default(),
            &[ThermalFrame::U8(&GrayImage::from_pixel(16, 8, Luma([60])))],
        )
        .unwrap();
        let mut zu = Vec::new();
        uniform.z_image(frame.as_raw(), &mut zu);
        let mut rng = Rng::new(8);
        for _ in 0..200 {
            let (tx, ty) = (rng.range(5.0, 10.0), rng.range(1.0, 6.0));
            let (ix, iy) = (tx.round() as u32, ty.round() as u32);
            let temperature = bilinear(frame.as_raw(), 16, 8, tx, ty);
            let direct = uniform.z_score_at(ix, iy, temperature).unwrap();
            let sampled = bilinear(&zu, 16, 8, tx, ty);
            assert!(
                (direct - sampled).abs() < 1e-3 * direct.abs().max(1.0),
                "{direct} vs {sampled}"
            );
        }
        // And with the trained (noisy) model the person's edge still reads as foreground.
        let at_edge = bilinear(&z, 16, 8, 7.6, 3.0);
        assert!(at_edge > ThermalConfig::default().z_threshold, "{at_edge}");
    }

    /// The hull fill as first written: each row, then each column walked down its stride,
    /// marking the gaps; then the thermal pixels in a gap of either (but those `keep_out`
    /// has), and with `outside_holes` the colour mask's pixels beyond the view in a gap of both.
    fn hull_fill_by_lines(
        f: &mut [bool],
        flags: &[u8],
        keep_out: &[bool],
        (w, h): (usize, usize),
        max_gap: usize,
        outside_holes: bool,
    ) {
        let src = f.to_vec();
        let gaps = |first: usize, stride: usize, len: usize, gap: &mut [bool]| {
            let mut last: Option<usize> = None;
            for k in 0..len {
                if src[first + k * stride] {
                    if let Some(l) = last {
                        if k - l > 1 && k - l - 1 <= max_gap {
                            (l + 1..k).for_each(|m| gap[first + m * stride] = true);
                        }
                    }
                    last = Some(k);
                }
            }
        };
        let (mut rows, mut cols) = (vec![false; f.len()], vec![false; f.len()]);
        (0..h).for_each(|y| gaps(y * w, 1, w, &mut rows));
        (0..w).for_each(|x| gaps(x, w, h, &mut cols));
        for i in 0..f.len() {
            let local = flags[i] & (OUTSIDE | LOCAL) == OUTSIDE | LOCAL;
            f[i] |= (flags[i] & T_FG != 0 && !keep_out[i]) & (rows[i] | cols[i])
                | outside_holes & local & rows[i] & cols[i];
        }
    }

    /// Region growing as first written: per pixel, with bounds tests.
    fn grow_by_pixels(f: &mut [bool], flags: &[u8], w: usize, h: usize, steps: u32) {
        for _ in 0..steps {
            let prev = f.to_vec();
            for y in 0..h {
                for x in 0..w {
                    let i = y * w + x;
                    let allowed = flags[i] & (C_FG | T_LOOSE | SHADOW) == C_FG | T_LOOSE;
                    if prev[i] || !allowed {
                        continue;
                    }
                    f[i] = (y > 0 && prev[i - w])
                        || (y + 1 < h && prev[i + w])
                        || (x > 0 && prev[i - 1])
                        || (x + 1 < w && prev[i + 1]);
                }
            }
        }
    }

    proptest::proptest! {
        #[test]
        fn the_picked_pixels_are_the_nonzero_candidates_in_order(
            base in 0usize..1000,
            cand in proptest::collection::vec(proptest::sample::select(vec![0u8, 0, 0, 1]), 0..70),
        ) {
            let mut picked = vec![7];
            push_picked(&cand, base, &mut picked);
            let want: Vec<usize> = std::iter::once(7)
                .chain((0..cand.len()).filter(|&k| cand[k] != 0).map(|k| base + k))
                .collect();
            proptest::prop_assert_eq!(picked, want);
        }

        #[test]
        fn hull_fill_and_growing_equal_their_per_line_and_per_pixel_forms(
            w in 1usize..40, h in 1usize..40, gap in 0usize..12, steps in 0u32..4,
            holes in proptest::bool::ANY,
            cells in proptest::collection::vec(
                (proptest::bool::weighted(0.3), 0u8..128, proptest::bool::weighted(0.3)),
                1600,
            ),
        ) {
            let n = w * h;
            let f: Vec<bool> = cells[..n].iter().map(|c| c.0).collect();
            let flags: Vec<u8> = cells[..n].iter().map(|c| c.1).collect();
            let keep_out: Vec<bool> = cells[..n].iter().map(|c| c.2).collect();
            let mut s = RoiScratch {
                f: f.clone(),
                flags: flags.clone(),
                ..RoiScratch::default()
            };
            let mut want = f;
            hull_fill(&mut s, w, h, gap, holes, |i| keep_out[i]);
            hull_fill_by_lines(&mut want, &flags, &keep_out, (w, h), gap, holes);
            proptest::prop_assert_eq!(&s.f, &want);
            grow_into(&mut s, w, h, steps);
            grow_by_pixels(&mut want, &flags, w, h, steps);
            proptest::prop_assert_eq!(&s.f, &want);
        }
    }

    /// Two legs (confirmed: both modalities) with a warm gap between them, as a walker
    /// passing a chair: the gap is left out when it has been warm for the floor's frames and
    /// twice as long as the legs, and filled when the legs are as old (a seated person's
    /// hole) or the gap is younger than the floor. The region maps into a larger thermal image
    /// three columns and a row off, so its counts are read through the mapping.
    #[test]
    fn the_hull_fill_leaves_out_what_was_warm_long_before_the_region() {
        let (w, h) = (9usize, 4usize);
        let (tw, th) = (w + 5, h + 2);
        let fill = |legs: u16, gap: u16| -> usize {
            let mut s = RoiScratch::default();
            let mut streak = vec![0u16; tw * th];
            for i in 0..w * h {
                let (x, y) = (i % w, i / w);
                s.at_x.push(x as f64 + 3.2);
                s.at_y.push(y as f64 + 0.9);
                let leg = x <= 1 || x >= 7;
                s.flags.push(if leg { T_FG | C_FG } else { T_FG });
                s.f.push(leg);
                streak[(y + 1) * tw + x + 3] = if leg { legs } else { gap };
            }
            // A pixel beyond the thermal view is never left out (it has no count).
            s.at_x[4] = -3.0;
            s.flags[4] = OUTSIDE | T_FG;
            let dims = (tw as u32, th as u32);
            hull_fill_leaving_static(&mut s, (w, h), (30, false), (&streak, dims), (20, 2.0));
            assert_eq!(s.at_x.len(), w * h, "the scratch gets its mapping back");
            (0..w * h)
                .filter(|&i| s.f[i] && i % w > 1 && i % w < 7)
                .count()
        };
        let gap = 5 * h;
        assert_eq!(
            fill(3, 40),
            1,
            "the chair stays out (but the pixel beyond the view)"
        );
        assert_eq!(fill(40, 40), gap, "a seated person's hole is filled");
        assert_eq!(
            fill(3, 15),
            gap,
            "a gap warm for fewer frames than the floor is filled"
        );
        assert_eq!(
            fill(12, 23),
            gap,
            "and one warm for less than twice the region's median"
        );
        assert_eq!(fill(12, 24), 1);
    }

    /// The floor's median over a large region: from the grid where it finds enough confirmed
    /// pixels, from every pixel where it does not (here none lies on the grid's columns).
    #[test]
    fn the_static_floor_samples_a_grid_and_falls_back_to_every_pixel() {
        let n = 3000; // a grid of every third pixel
        let count = |i: usize| Some((i % 100) as u16);
        // Confirmed everywhere: the grid's median of 0..100 (about 50), twice.
        let all = vec![T_FG | C_FG; n];
        let floor = static_floor(&all, count, (20, 2.0), &mut Vec::new(), false);
        assert!((96.0..=102.0).contains(&floor), "{floor}");
        // Confirmed only off the grid, and only 40 of them: the median over every pixel.
        let mut sparse = vec![T_FG; n];
        for k in 0..40 {
            sparse[3 * k + 1] = T_FG | C_FG;
        }
        const { assert!(40 > STATIC_MIN_SAMPLES) };
        let floor = static_floor(&sparse, |_| Some(30), (20, 2.0), &mut Vec::new(), false);
        assert_eq!(floor, 60.0, "the median of all 40 confirmed pixels");
        // None at all, or none inside the view: the floor alone.
        let none = static_floor(&vec![T_FG; n], count, (20, 2.0), &mut Vec::new(), false);
        assert_eq!(none, 20.0);
        let outside = vec![T_FG | C_FG | OUTSIDE; n];
        assert_eq!(
            static_floor(&outside, count, (20, 2.0), &mut Vec::new(), false),
            20.0
        );
        // With none confirmed, the camouflage fill's floor comes from the warm pixels.
        let warm = static_floor(
            &vec![T_FG; n],
            |_| Some(30),
            (20, 2.0),
            &mut Vec::new(),
            true,
        );
        assert_eq!(warm, 60.0);
        let cold = static_floor(&vec![0; n], count, (20, 2.0), &mut Vec::new(), true);
        assert_eq!(cold, 20.0);
    }

    #[test]
    fn the_vector_z_tests_are_the_per_pixel_ones_bit_for_bit() {
        let (tw, th) = (7u32, 5u32);
        let mut rng = Rng::new(11);
        let mut z_img: Vec<f32> = (0..35).map(|_| rng.range(-6.0, 6.0) as f32).collect();
        // Signed zeros and infinities among the z-scores.
        z_img[..4].copy_from_slice(&[-0.0, 0.0, f32::INFINITY, -0.0]);
        z_img[8] = f32::NEG_INFINITY;
        // Undefined, on and beside the view's edges, far off, NaN in y alone and in both,
        // negative zeros.
        let mut xs = vec![
            f64::NAN,
            f64::NAN,
            -0.0,
            -0.0,
            0.5,
            -0.5,
            -0.49,
            6.49,
            6.5,
            1e300,
            -1e300,
            f64::INFINITY,
            3.0,
        ];
        let mut ys = vec![
            2.0,
            f64::NAN,
            -0.0,
            0.3,
            -0.0,
            2.0,
            2.0,
            2.0,
            2.0,
            2.0,
            2.0,
            2.0,
            2.0,
            f64::NAN,
        ];
        xs.extend([0.0, 3.0, 3.0, 9e18]);
        ys.extend([4.49, -0.49, 4.5, 1.0]);
        for _ in 0..3000 {
            xs.push(rng.range(-2.0, 9.0));
            ys.push(rng.range(-2.0, 7.0));
        }
        let (z_loose, z_joint) = (2.5f32, 4.0f32);
        let mut seen = [0usize; 4];
        // Every tail beside the groups of four, and regions shorter than a group.
        let full = xs.len();
        let lengths = [full, full - 1, full - 2, full - 3, 3, 2, 1];
        for (fused, n) in [false, true]
            .into_iter()
            .flat_map(|f| lengths.map(|n| (f, n)))
        {
            let (xs, ys) = (&xs[..n], &ys[..n]);
            // What a pixel holds before: kept where x is NaN, z kept off the view.
            let (mut flags, mut z) = (vec![C_FG; n], vec![7f32; n]);
            let planes = ThermalPlanes {
                at_x: xs,
                at_y: ys,
                flags: &mut flags,
                z: &mut z,
            };
            z_tests(planes, &z_img, (tw, th), (z_loose, z_joint), fused);
            // The portable form too (the call above takes the AVX2 kernel where there is one).
            let (mut flags_p, mut z_p) = (vec![C_FG; n], vec![7f32; n]);
            let planes = ThermalPlanes {
                at_x: xs,
                at_y: ys,
                flags: &mut flags_p,
                z: &mut z_p,
            };
            z_tests_lanes(planes, &z_img, (tw, th), (z_loose, z_joint), fused);
            assert_eq!(flags, flags_p);
            let bits = |v: &[f32]| v.iter().map(|z| z.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&z), bits(&z_p));
            for k in 0..n {
                let (x, y) = (xs[k], ys[k]);
                let want = if x.is_nan() {
                    (C_FG, 7.0f32)
                } else {
                    match (round_index(x, tw), round_index(y, th)) {
                        (Some(_), Some(_)) => {
                            let zk = bilinear(&z_img, tw, th, x, y).abs();
                            let t =
                                (T_FG * (zk > z_joint) as u8) | (T_LOOSE * (zk > z_loose) as u8);
                            (t | (ASK * (t != 0) as u8), zk)
                        }
                        _ => (if fused { OUTSIDE | ASK } else { 0 }, 7.0),
                    }
                };
                assert_eq!(
                    (flags[k], z[k].to_bits()),
                    (want.0, want.1.to_bits()),
                    "({x}, {y})"
                );
                seen[(want.0 & (T_FG | T_LOOSE)) as usize] += 1;
            }
        }
        // Background, the loose test alone, both tests (the raised one implies the loose one).
        assert!([0, 2, 3].iter().all(|&i| seen[i] > 100), "{seen:?}");
    }

    /// `near_mask` against the definition: some foreground pixel in the square window
    /// clipped to the image, for random masks, every pixel and radii 0 to 4.
    #[test]
    fn near_mask_is_a_square_window_test() {
        let mut rng = crate::rng::Rng::new(11);
        for _ in 0..20 {
            let mut m = Mask::new(13, 9);
            for y in 0..9 {
                for x in 0..13 {
                    m.set(x, y, rng.uniform() < 0.04);
                }
            }
            for r in 0..5u32 {
                for y in 0..9i64 {
                    for x in 0..13i64 {
                        let r2 = r as i64;
                        let want = r == 0
                            || (y - r2..=y + r2).any(|v| {
                                (x - r2..=x + r2)
                                    .any(|u| u >= 0 && v >= 0 && m.get(u as u32, v as u32))
                            });
                        assert_eq!(
                            near_mask(&m, x as u32, y as u32, r),
                            want,
                            "({x}, {y}), r {r}"
                        );
                    }
                }
            }
        }
    }
}
