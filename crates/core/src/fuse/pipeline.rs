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
//! - Beyond the paper: where the thermal camera does not look, colour is the only witness, and
//!   it decides alone (shadow-like pixels are background): inside an object's region, and over
//!   a colour blob that no thermal blob matched, pixel by pixel where it lies beyond the thermal
//!   view at the median tracked disparity (the range's middle before any). A person walking out
//!   of the thermal camera's narrower view is kept while colour still sees them; a colour blob
//!   inside the thermal view with no thermal partner (a highlight) stays out, as in the paper.
//!   With [`FusionConfig::hull_outside_holes`] (on), a pixel there that colour rejects still
//!   joins where it lies in a gap (at most [`FusionConfig::hull_max_gap_px`]) of both its row
//!   and its column of the pixels colour keeps (dark clothes), in either case.
//! - Beyond the paper: a silhouette memory beyond the thermal view
//!   ([`FusionConfig::outside_memory_frames`]). A person walking out of the thermal view had
//!   a silhouette that thermal vouched for, and colour alone then loses the dark clothes of
//!   it (shadow-like there). Over a colour blob that no thermal blob matched, followed by a
//!   confirmed colour track, and [`MEMORY_REACH_PX`] around it, a pixel beyond the view that
//!   colour's relaxed test does not call background joins where the last frame's fused mask,
//!   moved by the track's velocity, held a pixel, for at most that many frames since thermal
//!   or colour's own answer last held it.
//! - Beyond the paper: the hull fill (thermal pixels in the gaps of the region's fused rows and
//!   columns) leaves out a pixel that has been warm for at least
//!   [`FusionConfig::hull_static_frames`] frames and at least
//!   [`FusionConfig::hull_static_ratio`] times as long as the median of the region's confirmed
//!   pixels: a chair just left, seen between the legs of the person walking past it, not the
//!   holes of a seated person.
//! - Beyond the paper: the observation of a person alone is refined on the image edges before
//!   eq. 7 (see `super::edge_align`), and a histogram mode that no track claims gets its own
//!   part of the region only in a blob that two or more tracks share (in a blob of one track
//!   it was a highlight's or a shadow's contour far more often than a second person).
//! - Beyond the paper: a person who joins a merged blob before their disparity has started (who
//!   entered at the image border beside someone, so was never seen alone and whole) is
//!   edge-searched, when they are the blob's only such owner, over the band of the blob that
//!   the started owners' boxes do not reach, within [`BAND_WINDOW_PX`] of those owners'
//!   disparities; the answer starts theirs. In a blob of several parts a pixel goes to the one
//!   owner whose box (mapped at its disparity) holds it, and to the nearest scan-line sample's
//!   part where the boxes overlap or none does: a person colour hardly sees has few samples,
//!   and the nearest one was their neighbour's.

use super::edge_align::{edge_disparity, EdgeInputs, EdgeScratch, EdgeSearch};
use super::geometry::{ObjectMap, RigGeometry};
use super::tables::{GeometryTables, PointGrid};
use crate::bgs::{CodebookModel, ColorFrame, ThermalFrame, ThermalModel};
use crate::blobs::{Blob, BlobConfig, BlobExtractor, Morphology, StructuringElement};
use crate::geom::{ColorPx, Homography, Pt, RectPx, ThermalPx};
use crate::mask::Mask;
use crate::privacy::{apply_privacy, privacy_region, PrivacyMode, PrivacyShape};
use crate::register::{
    disparity_modes, estimate_disparity_clipped, estimate_disparity_with_halo, Borders,
    BoundarySegments, ScanLineConfig,
};
use crate::track::{
    Appearance, BBox, DisparityTracker, DisparityTrackerConfig, LocalTracker, LocalTrackerConfig,
    Observation, TrackState, MAX_WINDOW,
};
use crate::{Error, Pair, Result};
use image::RgbImage;
use std::time::{Duration, Instant};

mod joint;
use joint::{color_rgb, round_index, FrameRefs, RoiScratch};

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

/// Every parameter of the pipeline, as one TOML document (`segment --config FILE`): the two
/// local background models and the fusion stages. Unknown keys are errors that name the key.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PipelineConfig {
    pub thermal: crate::bgs::ThermalConfig,
    pub codebook: crate::bgs::CodebookConfig,
    pub fusion: FusionConfig,
}

impl PipelineConfig {
    /// Parses TOML; `source` names the file in errors.
    pub fn from_toml(text: &str, source: &str) -> Result<Self> {
        Self::from_toml_with_overrides(text, source, &[])
    }

    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_default()
    }

    /// Parses TOML (`text`, may be empty) and then applies `KEY=VALUE` overrides, where KEY is
    /// a dotted path such as `fusion.edge_band_px` and VALUE a TOML value (`3`, `0.5`, `true`;
    /// anything else is taken as a string). The overrides are the command line's, so they win
    /// over the file. Unknown keys, in the file or in an override, are errors naming them.
    pub fn from_toml_with_overrides(
        text: &str,
        source: &str,
        overrides: &[String],
    ) -> Result<Self> {
        let parse_err = |what: String, why: String| Error::Parse { what, why };
        let mut table: toml::Table = toml::from_str(text)
            .map_err(|e| parse_err(format!("configuration {source}"), e.message().to_string()))?;
        for o in overrides {
            apply_override(&mut table, o)?;
        }
        match decode_config(table) {
            Ok(c) => Ok(c),
            Err(why) => {
                // Name the override at fault: the first that fails on the defaults alone.
                for o in overrides {
                    let mut alone = toml::Table::new();
                    apply_override(&mut alone, o)?;
                    if let Err(why) = decode_config(alone) {
                        return Err(parse_err(format!("override '{o}'"), why));
                    }
                }
                Err(parse_err(format!("configuration {source}"), why))
            }
        }
    }
}

fn decode_config(t: toml::Table) -> std::result::Result<PipelineConfig, String> {
    toml::Value::Table(t)
        .try_into()
        .map_err(|e: toml::de::Error| e.message().to_string())
}

/// Sets the dotted key of a `KEY=VALUE` override in a TOML table.
fn apply_override(table: &mut toml::Table, o: &str) -> Result<()> {
    let Some((key, value)) = o.split_once('=') else {
        return Err(Error::invalid(
            format!("override '{o}'"),
            "expected KEY=VALUE, e.g. fusion.edge_band_px=3",
        ));
    };
    let (key, value) = (key.trim(), value.trim());
    // TOML spells the special floats `nan` and `inf`; Rust's spellings (`NaN`, `inf`,
    // `infinity`, any case) are read as floats too, so that the parameter's own range check
    // names what is wrong rather than a type error about a string.
    let parsed: toml::Value = toml::from_str::<toml::Table>(&format!("v = {value}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .or_else(|| value.parse::<f64>().ok().map(toml::Value::Float))
        .unwrap_or_else(|| toml::Value::String(value.to_string()));
    let path: Vec<&str> = key.split('.').collect();
    if path.iter().any(|p| p.is_empty()) {
        return Err(Error::invalid(format!("override '{o}'"), "empty key"));
    }
    let mut t = table;
    for part in &path[..path.len() - 1] {
        let entry = t
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        t = entry.as_table_mut().ok_or_else(|| {
            Error::invalid(
                format!("override '{o}'"),
                format!("'{part}' is not a table"),
            )
        })?;
    }
    t.insert(path[path.len() - 1].to_string(), parsed);
    Ok(())
}

/// Parameters of the per-frame stages that belong to fusion itself.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FusionConfig {
    /// Structuring element for the open/close of each local mask.
    pub morphology: StructuringElement,
    pub blobs: BlobConfig,
    pub tracker: LocalTrackerConfig,
    pub disparity: DisparityTrackerConfig,
    pub scanline: ScanLineConfig,
    /// Smallest fraction of the shorter blob's rectified height two blobs must share to match.
    pub min_row_overlap: f64,
    /// Beyond the paper: once every thermal track a thermal blob holds has a tracked
    /// disparity, a colour blob matches it only if shifted by a disparity within this margin
    /// of theirs (rectified px) rather than anywhere in the calibrated range. A highlight or a
    /// shadow several people-widths away then no longer joins the colour silhouette that
    /// Algorithm 1 scans. Infinite: the calibrated range, as the paper.
    pub match_margin_px: f64,
    /// Beyond the paper: Algorithm 1's edge-to-edge pairs (merged blobs, and a person's
    /// fallback when no run passes the width check) are corrected for the thermal
    /// silhouette's halo, measured on the runs of people alone (see
    /// [`crate::register::estimate_disparity_with_halo`]). False: the paper's pairs as they are.
    pub halo_correction: bool,
    /// Margin around each object's region in which Algorithm 2 runs, colour px.
    pub roi_margin_px: u32,
    /// Width of the boundary band in which colour alone decides, colour px (0 = the paper's AND;
    /// at most 64).
    pub edge_band_px: u32,
    /// Beyond the paper: each pixel on the fused boundary is finally given to whichever it is
    /// nearer in colour, the person's colour just inside (the mean of the interior pixels
    /// within 2 px) or the background codeword. A boundary pixel is a blend of the two in
    /// proportion to coverage, so this is the majority-coverage rule that ground truth uses,
    /// where the codebook's fixed threshold keeps low-contrast edge pixels out (beyond the
    /// thermal view biased towards the person: [`FusionConfig::edge_outside_join_ratio`]). A
    /// pixel beside the region may join only where its colour is not shadow-like and the
    /// first-tier thermal test fires or, where the thermal camera does not see it, colour
    /// calls it background (not a deep shadow); it is compared with the person's colour
    /// shaded ([`FusionConfig::edge_min_shade`]), and beyond the thermal view the rule runs
    /// again ([`FusionConfig::edge_outside_passes`]). Skipped where person and background
    /// differ by less than this (RGB distance); 0 turns it off, and so does `edge_band_px = 0`
    /// (the paper's AND).
    pub edge_min_contrast: f32,
    /// Beyond the paper: in that rule, a pixel beside the region compares its colour with the
    /// person's colour just inside scaled by the best factor down to this (rather than with
    /// that colour as it is): a rounded body darkens towards its silhouette, so the person's
    /// part of an edge pixel's blend is a darker version of the interior's colour, and the
    /// unscaled comparison hands majority-covered edge pixels to the background. Shadow-like
    /// pixels (below the codebook's brightness range) never join; a background pixel within
    /// that range but darker than its codeword (down to about α = 0.45 of it: a light cast
    /// shadow) can be taken for a shaded body beside a person whose colour has the
    /// background's hue: one pixel inside the thermal view, where the rule runs once (one per
    /// pass beyond it). 1 = unscaled. 0.5: whole-frame FNR 2.71 -> 1.87 % in `whiteboard`,
    /// 1.78 -> 1.48 % in `stress` (README).
    pub edge_min_shade: f64,
    /// Beyond the paper: where the thermal camera does not look, the boundary rule then runs
    /// this many more times, only to join (pixels beside the region, the thermal camera not
    /// seeing them), as the thermal ring ([`FusionConfig::ring_px`]) grows the region inside
    /// the view: a shaded rim and its blend are about two pixels wide, and there colour is the
    /// only witness. 0: once, as inside the view; at most 8. No effect where the rule is off
    /// (`edge_min_contrast = 0` or `edge_band_px = 0`). 2, with the bias below (without it a
    /// second pass left `whiteboard` seeds 2 and 3 at 2.03 and 2.02 % FNR, estimated
    /// calibration).
    pub edge_outside_passes: u32,
    /// Beyond the paper: where the thermal camera does not look, a pixel beside the region
    /// joins in that rule when its colour distance to the person's (shaded) colour is below
    /// this many times its distance to the background codeword, rather than below it (1, the
    /// majority-coverage rule, as inside the view): a blend joins from a person's share of
    /// `1 / (1 + ratio)` on (below 1 the bias is against joining; at most 100). Colour is the
    /// only witness there, a pixel a pass leaves out also keeps the next pass from the one
    /// beyond it, and a missed body pixel is what privacy renderings leak; inside the view
    /// thermal backs colour up and the rule stays unbiased.
    /// 2 (a third), with two passes: whole-frame FNR in `whiteboard` 1.40 -> 1.11 % (seeds 2
    /// and 3: 2.34 -> 1.83, 2.43 -> 1.89 %; README).
    pub edge_outside_join_ratio: f64,
    /// Colour must confirm at least this fraction of an object's thermal pixels before the
    /// thermal region fills the holes of its colour silhouette.
    pub hull_min_support: f64,
    /// Widest colour hole (colour px, along a row or a column) that the thermal region fills.
    pub hull_max_gap_px: usize,
    /// Beyond the paper: where the thermal camera does not look there is no thermal region
    /// to fill a colour hole, so the colour camera's cleaned mask stands in, but only inside
    /// the region: a pixel in both a row's gap and a column's (a cast shadow beside the feet
    /// lies between them along the row only). Dark clothes there are the background's colour,
    /// darker, which the per-pixel test calls shadow, while the codebook's own test (behind
    /// the local mask) calls what is darker than α of the background's brightness foreground.
    /// The same holds over a colour blob that no thermal blob matched (a person the thermal
    /// camera does not see): its own pixels that colour rejects fill where they lie in both
    /// gaps of the pixels colour keeps. false: the thermal region alone (the previous masks,
    /// bit for bit). true: `stress` FNR 1.47 -> 1.35 %, 2.24 -> 2.06, 1.90 -> 1.65 % on seeds
    /// 1 / 2 / 3 (README).
    pub hull_outside_holes: bool,
    /// Beyond the paper: a silhouette memory where the thermal camera does not look. Over a
    /// colour blob that no thermal blob matched (and 4 px around it), a pixel beyond the
    /// view that colour's relaxed test does not call background joins where the last frame's
    /// fused mask, moved by the velocity of the confirmed colour track over the blob, held a
    /// pixel, for at most this many frames since that pixel's own evidence (thermal's, or
    /// colour's alone) last held it: a person walking out of the thermal view keeps the dark
    /// clothes colour alone calls shadow. 0 turns it off (the previous masks, bit for bit).
    /// 5: `stress` FNR 1.74 -> 1.60 % pooled over seeds 1-10 (2.24 -> 1.92 % on seed 6, where
    /// a person in a black suit walks out past the left border; no seed above 2 % where four
    /// were), F1 0.9105 -> 0.9110, shadow beyond 1 px 5.49 -> 5.58 %; `whiteboard` within
    /// 0.01 points (docs/measurements.md). At most 254.
    pub outside_memory_frames: u32,
    /// Beyond the paper: the hull fill leaves out a warm pixel whose thermal pixel has been in
    /// the local thermal mask for at least this many frames in a row and at least
    /// [`FusionConfig::hull_static_ratio`] times as long as the median of the region's
    /// confirmed pixels: a static warm object (the chair a walker passes, between their legs),
    /// not the person's own holes, which have been warm as long as the rest of them. 0 turns
    /// it off; at most 65 535 (the count saturates there: at 30 frames/s, after 36 minutes a
    /// seated person and the warm object beside them are as old). 20: `stress` warm chair kept
    /// beyond 1 px 5.12 -> 1.64 % (seed 1), F1 0.9073 -> 0.9118, FNR within 0.01 points
    /// (README). The median is the whole region's: in a merged region a seated person's long
    /// count raises the floor for the gaps of a walker beside them.
    pub hull_static_frames: u32,
    /// See [`FusionConfig::hull_static_frames`]; at least 1.
    pub hull_static_ratio: f64,
    /// Camouflage rule: a trusted track whose fused pixels are fewer than this fraction of its
    /// thermal pixels keeps its thermal pixels.
    pub camouflage_ratio: f64,
    /// A track is trusted once it has moved this many of its own widths from where it appeared...
    /// (0.25, was 1: TNO's `Nato_camp` walker, far away and slow, moves under a width in each
    /// of the sequence's two unbroken runs; see README. A warm chair does not move at all, and
    /// the rule leaves out pixels warm far longer than the person's, as the hull fill does.)
    pub camouflage_min_travel: f64,
    /// ... and is at least this many times taller than wide (person-shaped).
    pub camouflage_min_aspect: f64,
    /// Beyond the paper: a pixel the camouflage rule adds must be at least this fraction as
    /// warm (thermal z-score) as the median of the track's pixels that both modalities confirm
    /// (human temperature, not a warm chair's); in a frame where colour confirms none, the
    /// median its track last had while trusted; where it never had one, the median of the
    /// region's pixels where the raised thermal test (ε₂') fires. 0 keeps every first-tier
    /// thermal pixel.
    pub camouflage_min_warmth: f64,
    /// Beyond the paper: the pixels both modalities confirm speak for the track's warmth
    /// (above) only when they are at least this fraction of the region's pixels where the
    /// raised thermal test fires: a few pixels of colour noise on a person colour does not see
    /// are no measure of how warm the person is (on TNO they were the hottest, and the rule
    /// then kept a third of the walker). 0: any confirmed pixel does.
    pub camouflage_min_confirmed: f64,
    /// Beyond the paper: a shadow-like pixel (the background's colour, darker) stays in the
    /// fused region only where thermal reads at least this fraction of the median z-score of
    /// the region's confirmed, not shadow-like pixels. A cast shadow touching a body is warm
    /// only through the blur of the body's thermal edge; dark clothing is as warm as the
    /// person. 0 keeps them all (the paper's AND). 0.3 (was 0.2): `whiteboard` shadow kept
    /// beyond 1 px 2.99 -> 2.18 %, warm chair 1.78 -> 1.06 %, for FNR 1.11 -> 1.15 % (README).
    pub shadow_min_warmth: f64,
    /// Beyond the paper: where the thermal camera does not look, colour decides alone, and
    /// there a pixel of the background's colour, darker, down to this fraction of its
    /// brightness is a shadow too (below the codebook's own `shadow_min_ratio`: a deep cast
    /// shadow reaches below that floor, but so do dark clothes). At or above the codebook's
    /// floor (the default): off. 0.15 takes the shadow that survives in `stress` from 5.5 to
    /// 4.1 % for about +0.15 points of FNR (README).
    pub outside_shadow_min_ratio: f64,
    /// Beyond the paper: where the thermal camera does not look, a fused pixel that no chain
    /// of such pixels (8-connected) links to the region's fused pixels inside the view, and
    /// that is the background's colour, darker, down to this fraction of its brightness, is a
    /// shadow and leaves the region. Inside the view the AND removes a cast shadow, which cuts
    /// off its part beyond the view from the person, while a person crossing the view's edge
    /// is one body across it (so their dark clothes, linked, keep colour's answer). Parts of a
    /// region with no fused pixel inside the view keep it too. The hull fill and the edge rules
    /// after it may take a removed pixel back, as any other. At or above the codebook's
    /// `shadow_min_ratio`: off. 0.05: the shadow kept beyond 1 px of every person in `stress`
    /// 9.03 -> 5.5 % for FNR 1.41 -> 1.48 % (README).
    pub outside_link_shadow_ratio: f64,
    /// Beyond the paper: where the thermal camera does not look, a pixel that colour calls
    /// foreground counts only within this many pixels (a square window) of the colour
    /// camera's own cleaned mask (the local mask after morphology). There no second witness
    /// vetoes sensor noise, and a region's box that reaches beyond the view (a person near
    /// the frame's bottom edge) would otherwise keep the speckle of a whole band of it,
    /// linked to the person. Not the cleaned mask itself: its opening erases the slivers and
    /// porous limbs of people crossing the frame's edge, which the per-pixel test keeps. The
    /// cost: a limb beyond the view narrower than that opening and farther than this from the
    /// rest of the mask is lost too. 0 turns it off. 3: `stress` F1 0.8960 -> 0.9070 for FNR
    /// 1.46 -> 1.47 % (true calibration, README).
    pub outside_support_px: u32,
    /// Beyond the paper: after the boundary rule, the region grows by up to this many pixels
    /// (4-connected) into pixels that thermal alone vouches for: inside the thermal view, the
    /// first-tier test fires, the z-score is at least [`FusionConfig::ring_min_warmth`] of the
    /// region's median (below), and the colour's brightness differs from the background
    /// codeword's by at least [`FusionConfig::ring_min_brightness_change`]. A rounded body's
    /// silhouette is shaded: its outer pixel ring is often the background's hue, a little
    /// darker, which the codebook calls background, while thermal sees the body there (two
    /// steps: the shading and the thermal halo are each about a pixel and a half wide here). 0
    /// turns it off.
    pub ring_px: u32,
    /// The ring's warmth floor, as a fraction of the median z-score of the region's pixels
    /// where the raised thermal test (ε₂') fires (the body's own warmth; the blur of its
    /// thermal edge halves z at the silhouette).
    pub ring_min_warmth: f64,
    /// The ring's colour test: |brightness / background brightness − 1| at least this. Keeps out
    /// the background-coloured pixels the thermal halo covers beside the body (and a warm
    /// chair's, which are the background's own colour); 0 lets any of them in.
    pub ring_min_brightness_change: f64,
    /// Beyond the paper: an object's tracked disparity (eq. 7) starts only from an observation
    /// of it alone, and, where its thermal blob is cut by the image's left or right border,
    /// only once that blob is at least this fraction as wide as it is tall. A sliver at the
    /// border measures the border and whatever colour lies beside it, not the person; and in a
    /// merged blob an object with no disparity yet cannot be told which mode is its own. Until
    /// it starts, the object's own estimate registers it frame by frame, untracked (on
    /// registered streams the prior, 0 px, registers it under its track). 0 lets
    /// any observation of it alone start it. 0.3: a person seen whole is about that wide.
    pub start_min_width_ratio: f64,
    /// Beyond the paper: where its thermal blob is cut by the image's left or right border, an
    /// object's tracked disparity starts only from a frame where the edge alignment
    /// ([`FusionConfig::edge_align_window_px`]) and Algorithm 1 both answer and agree within
    /// this many rectified px. A person entering has no silhouette edge on the border side, and
    /// there each witness can lock on to something else (a camouflaged walker entering at
    /// `stress` seed 9 started at −0.91 px, the range's far end, where Algorithm 1 read −2.10
    /// and the truth is −4.7; merged with the seated person three frames later, no lone
    /// observation came to correct it). Until then the object is registered as before a start
    /// (see [`FusionConfig::start_min_width_ratio`]). Not checked at 0, where the edge
    /// alignment does not run (`edge_align_window_px = 0`, or the thermal-only method), or on
    /// registered (pixel-aligned) streams. 1: `stress` seeds 1–10 pooled, occlusions split 101
    /// -> 113 of 140 frames (seed 9: 0 -> 12 of 13), FNR 1.91 -> 1.85 %, F1 0.9088 -> 0.9099;
    /// held-out seeds 11–20 123 -> 138, 1.94 -> 1.82 %; `whiteboard` masks unchanged on seeds
    /// 1–20 (README).
    pub start_border_agree_px: f64,
    /// Beyond the paper: in a blob several tracked people share, each part's predicted box
    /// (its thermal track's box in the colour view) reaches this many colour px further down
    /// when pixels are given to parts (a pixel in one part's box alone is that part's; others
    /// go to the nearest Algorithm 1 sample). Shoes are cooler than the body, so a thermal box
    /// ends above the feet in colour, and a seated person's feet fell in the box of a walker
    /// behind them alone (whose box reaches the floor): the walker's object then reported a box
    /// down to the floor, which the occlusion check pairs with the seated person. 3: `stress`
    /// seeds 1–10 pooled, occlusions split 130 -> 137 of 140 frames, FNR and F1 unchanged;
    /// held-out seeds 11–20 134 -> 137; `whiteboard` 163 -> 162 of 164, held-out 163 of 163
    /// unchanged (README).
    pub part_box_foot_px: f64,
    /// Beyond the paper: the observation of a person alone is refined, within this many
    /// rectified px of Algorithm 1's estimate (or of the tracked disparity once there is one),
    /// to the disparity that lays the thermal silhouette's edges on the colour image's edges
    /// (see `fuse::edge_align`). 0: Algorithm 1's estimate as it is (the paper).
    pub edge_align_window_px: f64,
}

/// Finest scan-line spacing of [`ScanLineConfig::line_step_px`] (rectified px): ten lines a
/// rectified row. Algorithm 1's work grows as the inverse, and finer lines find nothing more.
const MIN_LINE_STEP_PX: f64 = 0.1;
/// Finest histogram bin of [`ScanLineConfig::bin_px`] (rectified px): a hundredth of a pixel,
/// for the same reason.
const MIN_BIN_PX: f64 = 0.01;

/// Most passes of [`FusionConfig::edge_outside_passes`]: each grows the region by at most a
/// pixel, and a rim is about two wide.
const MAX_OUTSIDE_PASSES: u32 = 8;

/// Largest [`FusionConfig::edge_outside_join_ratio`]: at 100 a pixel joins from a hundredth's
/// share of person, which is already every pixel beside the region; beyond it the squared
/// ratio would run out of `f32` range.
const MAX_OUTSIDE_JOIN_RATIO: f64 = 100.0;

/// Fewest runs of people alone in a frame for its median width excess to update the halo.
const HALO_MIN_RUNS: usize = 10;
/// Weight of the past in the halo's running mean (about ten frames' memory).
const HALO_MEMORY: f64 = 0.9;

/// What a configuration number may be.
#[derive(Clone, Copy)]
enum Allowed {
    /// Finite and > 0.
    Positive,
    /// Finite and ≥ 0.
    NonNegative,
    /// ≥ 0, infinity included (a check turned off).
    NonNegativeOrInf,
    /// In [0, 1].
    Fraction,
    /// Finite and ≥ this floor.
    AtLeast(f64),
}

impl FusionConfig {
    /// Every number in range, named by its `thermovis config` key where it is not: a NaN or
    /// a negative from a configuration file is an error here, not a silent default or a
    /// pipeline that never gates. (The morphology element is checked where it is built.)
    pub fn validate(&self) -> Result<()> {
        use Allowed::*;
        let t = &self.tracker;
        let d = &self.disparity;
        let s = &self.scanline;
        let checks: [(&str, f64, Allowed); 37] = [
            ("fusion.tracker.alpha", t.alpha, Fraction),
            (
                "fusion.tracker.gate_diagonals",
                t.gate_diagonals,
                NonNegative,
            ),
            ("fusion.tracker.gate_min_px", t.gate_min_px, NonNegative),
            (
                "fusion.tracker.appearance_weight",
                t.appearance_weight,
                NonNegative,
            ),
            ("fusion.tracker.merge_cover", t.merge_cover, Fraction),
            ("fusion.tracker.stay_cover", t.stay_cover, Fraction),
            ("fusion.disparity.gate", d.gate, Positive),
            ("fusion.disparity.smoothing", d.smoothing, Fraction),
            ("fusion.disparity.velocity_gain", d.velocity_gain, Fraction),
            (
                "fusion.scanline.line_step_px",
                s.line_step_px,
                AtLeast(MIN_LINE_STEP_PX),
            ),
            ("fusion.scanline.bin_px", s.bin_px, AtLeast(MIN_BIN_PX)),
            (
                "fusion.scanline.min_mode_fraction",
                s.min_mode_fraction,
                Fraction,
            ),
            (
                "fusion.scanline.min_mode_separation_px",
                s.min_mode_separation_px,
                NonNegative,
            ),
            (
                "fusion.scanline.max_width_mismatch_px",
                s.max_width_mismatch_px,
                NonNegativeOrInf,
            ),
            (
                "fusion.scanline.max_width_mismatch_fraction",
                s.max_width_mismatch_fraction,
                NonNegativeOrInf,
            ),
            ("fusion.min_row_overlap", self.min_row_overlap, Fraction),
            (
                "fusion.match_margin_px",
                self.match_margin_px,
                NonNegativeOrInf,
            ),
            (
                "fusion.edge_min_contrast",
                self.edge_min_contrast as f64,
                NonNegative,
            ),
            ("fusion.edge_min_shade", self.edge_min_shade, Fraction),
            (
                "fusion.edge_outside_join_ratio",
                self.edge_outside_join_ratio,
                Positive,
            ),
            (
                "fusion.hull_min_support",
                self.hull_min_support,
                NonNegative,
            ),
            (
                "fusion.camouflage_ratio",
                self.camouflage_ratio,
                NonNegative,
            ),
            (
                "fusion.camouflage_min_travel",
                self.camouflage_min_travel,
                NonNegative,
            ),
            (
                "fusion.camouflage_min_aspect",
                self.camouflage_min_aspect,
                NonNegative,
            ),
            (
                "fusion.camouflage_min_warmth",
                self.camouflage_min_warmth,
                NonNegative,
            ),
            (
                "fusion.camouflage_min_confirmed",
                self.camouflage_min_confirmed,
                Fraction,
            ),
            (
                "fusion.shadow_min_warmth",
                self.shadow_min_warmth,
                NonNegative,
            ),
            (
                "fusion.outside_shadow_min_ratio",
                self.outside_shadow_min_ratio,
                NonNegative,
            ),
            (
                "fusion.outside_link_shadow_ratio",
                self.outside_link_shadow_ratio,
                NonNegative,
            ),
            ("fusion.ring_min_warmth", self.ring_min_warmth, NonNegative),
            (
                "fusion.ring_min_brightness_change",
                self.ring_min_brightness_change,
                NonNegative,
            ),
            (
                "fusion.start_min_width_ratio",
                self.start_min_width_ratio,
                NonNegative,
            ),
            (
                "fusion.start_border_agree_px",
                self.start_border_agree_px,
                NonNegative,
            ),
            (
                "fusion.edge_align_window_px",
                self.edge_align_window_px,
                NonNegative,
            ),
            (
                "fusion.part_box_foot_px",
                self.part_box_foot_px,
                NonNegative,
            ),
            (
                "fusion.disparity.reinit_after",
                d.reinit_after as f64,
                Positive,
            ),
            (
                "fusion.disparity.merged_gate_ratio",
                d.merged_gate_ratio,
                Fraction,
            ),
        ];
        for (key, v, allowed) in checks {
            let (ok, want) = match allowed {
                Positive => (v.is_finite() && v > 0.0, "finite and > 0".into()),
                NonNegative => (v.is_finite() && v >= 0.0, "finite and >= 0".into()),
                NonNegativeOrInf => (v >= 0.0, ">= 0 (inf turns it off)".into()),
                Fraction => ((0.0..=1.0).contains(&v), "within [0, 1]".into()),
                AtLeast(min) => (v.is_finite() && v >= min, format!("finite and >= {min}")),
            };
            if !ok {
                return Err(Error::invalid(key, format!("{v}; must be {want}")));
            }
        }
        if !(1..=MAX_WINDOW).contains(&d.window) {
            return Err(Error::invalid(
                "fusion.disparity.window",
                format!("{}; must be within [1, {MAX_WINDOW}]", d.window),
            ));
        }
        let counts = [
            (
                "fusion.edge_outside_passes",
                self.edge_outside_passes,
                MAX_OUTSIDE_PASSES,
            ),
            (
                "fusion.outside_support_px",
                self.outside_support_px,
                crate::blobs::morphology::MAX_RADIUS,
            ),
            // The band's cost grows with its width (a width of 10⁵ took a minute a frame).
            (
                "fusion.edge_band_px",
                self.edge_band_px,
                crate::blobs::morphology::MAX_RADIUS,
            ),
            (
                "fusion.outside_memory_frames",
                self.outside_memory_frames,
                MAX_MEMORY_FRAMES,
            ),
        ];
        for (key, v, max) in counts {
            if v > max {
                return Err(Error::invalid(
                    key,
                    format!("{v}; must be within [0, {max}]"),
                ));
            }
        }
        if self.hull_static_ratio.is_nan() || self.hull_static_ratio < 1.0 {
            return Err(Error::invalid(
                "fusion.hull_static_ratio",
                format!(
                    "{}; must be at least 1 (below it a region's own pixels, as long warm as its \
                     median, would be left out)",
                    self.hull_static_ratio
                ),
            ));
        }
        if self.hull_static_frames > u16::MAX as u32 {
            return Err(Error::invalid(
                "fusion.hull_static_frames",
                format!(
                    "{}; must be at most {} (the count of frames saturates there)",
                    self.hull_static_frames,
                    u16::MAX
                ),
            ));
        }
        if self.edge_outside_join_ratio > MAX_OUTSIDE_JOIN_RATIO {
            return Err(Error::invalid(
                "fusion.edge_outside_join_ratio",
                format!(
                    "{}; must be within (0, {MAX_OUTSIDE_JOIN_RATIO}]",
                    self.edge_outside_join_ratio
                ),
            ));
        }
        Ok(())
    }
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
            match_margin_px: 4.0,
            halo_correction: true,
            roi_margin_px: 6,
            edge_band_px: 2,
            edge_min_contrast: 12.0,
            edge_min_shade: 0.5,
            edge_outside_passes: 2,
            edge_outside_join_ratio: 2.0,
            hull_min_support: 0.3,
            hull_max_gap_px: 30,
            hull_outside_holes: true,
            outside_memory_frames: 5,
            hull_static_frames: 20,
            hull_static_ratio: 2.0,
            camouflage_ratio: 0.5,
            camouflage_min_travel: 0.25,
            camouflage_min_aspect: 1.3,
            camouflage_min_warmth: 0.7,
            camouflage_min_confirmed: 0.1,
            shadow_min_warmth: 0.3,
            // The codebook's default floor: off.
            outside_shadow_min_ratio: 0.2,
            outside_link_shadow_ratio: 0.05,
            outside_support_px: 3,
            ring_px: 2,
            ring_min_warmth: 0.3,
            ring_min_brightness_change: 0.1,
            start_min_width_ratio: 0.3,
            start_border_agree_px: 1.0,
            part_box_foot_px: 3.0,
            edge_align_window_px: 3.0,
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
#[derive(Debug, Clone, Default)]
pub struct FrameOutput {
    /// The method's mask in the colour view.
    pub mask: Mask,
    /// Local colour foreground (after morphology).
    pub color: Mask,
    /// Local thermal foreground (after morphology), thermal view.
    pub thermal: Mask,
    /// What [`Self::privacy_evidence`] adds to the mask, in the colour view: the pixels of
    /// every registered object's region whose thermal pixel (by the object's own blob
    /// homography) the thermal camera's cleaned local mask holds, as the thermal-only
    /// baseline reads them (not the raw per-pixel test, whose speckle the privacy mask's gap
    /// fill would join into a block three times a distant person's size), and,
    /// with the fused method, the whole of each colour blob that no thermal blob matched and
    /// that reaches beyond the thermal camera's view, where thermal cannot rule it out. Not a
    /// segmentation (it takes a warm chair, thermal's blurred edge and a shadow there).
    /// Filled for the fused and thermal methods; empty for the others.
    pub privacy_support: Mask,
    pub objects: Vec<ObjectReport>,
}

impl FrameOutput {
    /// What a privacy rendering should hide before any margin: the mask and
    /// [`Self::privacy_support`], which holds a person's limb that colour lost (dark trousers
    /// on a dark floor) and that the AND of Algorithm 2 therefore dropped, and a person
    /// entering past the thermal camera's edge, whom thermal does not see yet. Hiding a
    /// little background too is the safe side of privacy. A new image each call.
    pub fn privacy_evidence(&self) -> image::GrayImage {
        let mut m = self.mask.as_gray().clone();
        if self.privacy_support.dimensions() == self.mask.dimensions() {
            for (o, &t) in m.iter_mut().zip(self.privacy_support.as_raw()) {
                *o |= t;
            }
        }
        m
    }
}

/// An object followed across frames: a thermal track and its disparity.
#[derive(Debug, Clone)]
struct FusedObject {
    thermal_track: u32,
    disparity: DisparityTracker,
    /// Where the track was first seen (thermal px), and the farthest it has been from there.
    origin: [f64; 2],
    travelled: f64,
    /// The median thermal z-score of the pixels both modalities last confirmed in this track's
    /// region, while it was trusted: how warm the person is, for the camouflage rule on
    /// frames where colour confirms nothing (see [`FusionConfig::camouflage_min_warmth`]).
    warmth: Option<f32>,
}

/// One registered part of a thermal blob: the thermal track it belongs to (0 for an
/// unclaimed mode) and its disparity d̄.
#[derive(Debug, Clone, Copy)]
struct Part {
    track: u32,
    d: f64,
    /// This part's own track is a moving, person-shaped warm track.
    trusted: bool,
    /// Its track's thermal box in colour pixels at `d`, `[x0, y0, x1, y1]`, with
    /// [`FusionConfig::part_box_foot_px`] added below, when it has a track and shares its blob
    /// with others.
    color_box: Option<[f64; 4]>,
}

/// Tier-1 registration of one thermal blob.
#[derive(Debug, Clone)]
struct Registered {
    thermal_blob: usize,
    color_blobs: Vec<usize>,
    parts: Vec<Part>,
    /// The largest remembered warmth ([`FusedObject::warmth`]) of the trusted parts' tracks.
    warmth: Option<f32>,
    /// Algorithm 1 samples (rectified y, rectified colour x, part) when there are several parts.
    samples: Vec<(f64, f64, usize)>,
}

/// Samples bucketed by rectified row, to find the part nearest a pixel. The rows are a dense
/// table from the lowest sampled row (a pixel's lookup is an index, not a tree search: it ran
/// at every pixel of a merged region and was a fifth of Algorithm 2's time).
struct SampleRows {
    first: i64,
    rows: Vec<Vec<(f64, usize)>>,
    /// Per table row from `first − 8` to 8 past the last, the row [`Self::nearest`] reads
    /// ([`NO_ROW`]: none within 8): the search is done once per row, not once per pixel.
    near: Vec<u32>,
}

/// [`SampleRows::near`]: no row with samples within 8 rows.
const NO_ROW: u32 = u32::MAX;
/// How far [`SampleRows::nearest`] looks for a row with samples.
const NEAR_ROWS: i64 = 8;

/// Rectified rows beyond this magnitude (or not finite) hold no sample: scan lines lie inside
/// the rectified image, far smaller, and the table (at most 2¹⁷ rows, 3 MiB) must stay small
/// whatever a degenerate calibration gives.
const MAX_SAMPLE_ROW: f64 = 65536.0;

impl SampleRows {
    fn new(samples: &[(f64, f64, usize)]) -> Self {
        let row_of = |y: f64| (y.abs() <= MAX_SAMPLE_ROW).then(|| round_i64(y));
        let rows_of = samples.iter().filter_map(|s| row_of(s.0));
        let (Some(lo), Some(hi)) = (rows_of.clone().min(), rows_of.max()) else {
            return SampleRows {
                first: 0,
                rows: Vec::new(),
                near: Vec::new(),
            };
        };
        let mut rows = vec![Vec::new(); (hi - lo + 1) as usize];
        for &(y, x, k) in samples {
            if let Some(r) = row_of(y) {
                rows[(r - lo) as usize].push((x, k));
            }
        }
        let filled = |r: i64| {
            usize::try_from(r)
                .ok()
                .filter(|&i| rows.get(i).is_some_and(|v| !v.is_empty()))
        };
        // The nearest filled row, the upper one first at equal distance.
        let near = (-NEAR_ROWS..rows.len() as i64 + NEAR_ROWS)
            .map(|r| {
                (0..=NEAR_ROWS)
                    .find_map(|dy| filled(r - dy).or_else(|| filled(r + dy)))
                    .map_or(NO_ROW, |i| i as u32)
            })
            .collect();
        SampleRows {
            first: lo,
            rows,
            near,
        }
    }

    /// The part of the sample nearest in x on the nearest row that has samples (within 8 rows).
    fn nearest(&self, y: f64, x: f64) -> Option<usize> {
        if y.is_nan() || y.abs() > MAX_SAMPLE_ROW + NEAR_ROWS as f64 {
            return None;
        }
        let r = round_i64(y) - self.first + NEAR_ROWS;
        let &i = usize::try_from(r).ok().and_then(|r| self.near.get(r))?;
        let v = self.rows.get(i as usize)?;
        v.iter()
            .min_by(|a, b| (a.0 - x).abs().total_cmp(&(b.0 - x).abs()))
            .map(|s| s.1)
    }
}

/// `y.round() as i64` (half away from zero) for |y| ≤ 2⁵², without the libm call `f64::round`
/// costs on baseline x86-64.
#[inline]
fn round_i64(y: f64) -> i64 {
    let i = y as i64; // truncates towards zero; `y − i` is exact here
    let f = y - i as f64;
    i + (f >= 0.5) as i64 - (f <= -0.5) as i64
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
    objects: Vec<FusedObject>,
    /// How much wider thermal silhouettes are than colour ones (rectified px): a running mean
    /// of each frame's median [`crate::register::DisparityEstimate::width_excess`] over people
    /// alone. `None` until a frame has given enough runs.
    halo: Option<f64>,
    morph: Morphology,
    extractor: BlobExtractor,
    raw: Pair<Mask>,
    tables: GeometryTables,
    times: StageTimes,
    scratch: RoiScratch,
    /// This frame's thermal z image (Algorithm 2 samples it).
    z_img: Vec<f32>,
    edge_scratch: EdgeScratch,
    /// Per thermal pixel, the frames in a row it has been in the local thermal mask.
    warm_streak: Vec<u16>,
    /// Whether [`FrameOutput::privacy_support`] is filled ([`Pipeline::set_privacy_support`]).
    privacy_support: bool,
    /// The buffer of Algorithm 2's mask before the closing (cleared each frame; kept only for
    /// its allocation).
    joint: Mask,
    /// Per colour pixel, the last frame's fused mask (before its closing) as a memory age: 0
    /// where the pixel was fused from that frame's own evidence, k where the silhouette
    /// memory beyond the view had carried it k frames, [`NOT_FUSED`] where it was not fused.
    /// Not after the closing: a pixel that only the closing added would come back fresh
    /// beside carried ones, and the memory would never end.
    memory: Vec<u8>,
    /// This frame's memory ages of the pixels the memory rule adds (0 elsewhere).
    memory_next: Vec<u8>,
}

/// [`Pipeline`]'s memory age of a pixel the last frame did not fuse.
const NOT_FUSED: u8 = u8::MAX;
/// The longest [`FusionConfig::outside_memory_frames`]: ages are bytes, one value of which
/// is [`NOT_FUSED`].
const MAX_MEMORY_FRAMES: u32 = NOT_FUSED as u32 - 1;
/// How far around a colour blob the silhouette memory looks, pixels: a limb colour lost
/// lies beside the blob's box.
const MEMORY_REACH_PX: i64 = 4;

/// Wall time spent in each stage, summed over the frames processed (for `thermovis bench`).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StageTimes {
    pub frames: u64,
    pub codebook: Duration,
    pub thermal: Duration,
    /// Morphology, labelling and tracker observations of both views.
    pub blobs: Duration,
    /// Tier 1: trackers, matching, Algorithm 1, eq. 7.
    pub registration: Duration,
    /// Algorithm 2 (or the baseline's alignment) in the objects' regions.
    pub joint: Duration,
    /// Tier 2: improved blobs and tracker updates.
    pub tier2: Duration,
}

fn lap(clock: &mut Instant) -> Duration {
    let now = Instant::now();
    let d = now - *clock;
    *clock = now;
    d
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
        cfg.validate()?;
        if method == Method::Warp && warp.is_none() {
            return Err(Error::invalid(
                "method warp",
                "needs the global homography of the calibration",
            ));
        }
        let tables = GeometryTables::new(&geometry);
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
            objects: Vec::new(),
            halo: None,
            morph: Morphology::new(cfg.morphology)?,
            extractor: BlobExtractor::new(cfg.blobs),
            raw: Pair::new(Mask::new(cw, ch), Mask::new(tw, th)),
            tables,
            times: StageTimes::default(),
            scratch: RoiScratch::default(),
            z_img: Vec::new(),
            edge_scratch: EdgeScratch::default(),
            warm_streak: vec![0; tw as usize * th as usize],
            joint: Mask::new(cw, ch),
            privacy_support: true,
            memory: vec![NOT_FUSED; cw as usize * ch as usize],
            memory_next: vec![0; cw as usize * ch as usize],
        })
    }

    /// Whether each frame fills [`FrameOutput::privacy_support`] (on by default). A caller
    /// that renders no privacy turns it off: the support costs about 4.5 % of
    /// [`Self::process_into`]'s instructions (callgrind, `whiteboard`), and nothing else reads
    /// it. Off, the support stays empty and [`FrameOutput::privacy_evidence`] is the mask.
    pub fn set_privacy_support(&mut self, on: bool) {
        self.privacy_support = on;
    }

    /// Time spent per stage so far.
    pub fn stage_times(&self) -> StageTimes {
        self.times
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

    /// Hides in `frame` (this output's colour frame) what `segment --privacy` hides: the
    /// privacy region ([`crate::privacy::privacy_region`]: the privacy mask grown by
    /// `margin_px`, or boxes around it, by `shape`) of [`FrameOutput::privacy_evidence`], by
    /// `mode`. The background image is built only for [`PrivacyMode::Remove`], the one mode
    /// that paints it.
    pub fn hide_people(
        &self,
        frame: &mut RgbImage,
        out: &FrameOutput,
        mode: PrivacyMode,
        margin_px: u32,
        shape: PrivacyShape,
    ) -> Result<()> {
        let bg = matches!(mode, PrivacyMode::Remove).then(|| self.background_image());
        let hide = privacy_region(&out.privacy_evidence(), margin_px, shape)?;
        apply_privacy(frame, &hide, mode, bg.as_ref())
    }

    /// Processes one frame pair.
    pub fn process(
        &mut self,
        color: ColorFrame<'_>,
        thermal: ThermalFrame<'_>,
    ) -> Result<FrameOutput> {
        let mut out = FrameOutput::default();
        self.process_into(color, thermal, &mut out)?;
        Ok(out)
    }

    /// [`Self::process`] into `out`: its four masks are overwritten in place where they
    /// already have this frame's sizes (re-created otherwise) and `out.objects` is replaced,
    /// so nothing of an earlier frame remains. After a stream's first frame no mask is
    /// allocated; the per-frame blob, observation and report vectors still are. On an error
    /// `out` holds no meaningful frame.
    pub fn process_into(
        &mut self,
        color: ColorFrame<'_>,
        thermal: ThermalFrame<'_>,
        out: &mut FrameOutput,
    ) -> Result<()> {
        self.geometry
            .check_sizes(color.dimensions(), thermal.dimensions())?;
        let (cw, ch) = color.dimensions();
        let (tw, th) = thermal.dimensions();
        // Every pixel of these is written below (morphology, or the copy for `Method::Color`).
        let FrameOutput {
            mask: fused,
            color: local_c,
            thermal: local_t,
            privacy_support: support,
            objects,
        } = out;
        for (m, (w, h)) in [
            (&mut *fused, (cw, ch)),
            (&mut *local_c, (cw, ch)),
            (&mut *local_t, (tw, th)),
        ] {
            if m.dimensions() != (w, h) {
                *m = Mask::new(w, h);
            }
        }
        // Not every pixel of this one: cleared, then set inside the objects' regions.
        if support.dimensions() == (cw, ch) {
            support.fill(false);
        } else {
            *support = Mask::new(cw, ch);
        }

        // 1–2. Local background subtraction, morphology, blobs.
        let mut clock = Instant::now();
        self.codebook.apply(color, &mut self.raw.color)?;
        self.times.codebook += lap(&mut clock);
        self.thermal.apply(thermal, &mut self.raw.thermal)?;
        self.times.thermal += lap(&mut clock);
        self.clean(true, local_c)?;
        self.clean(false, local_t)?;
        if self.method == Method::Fused && self.cfg.hull_static_frames > 0 {
            for (n, &v) in self.warm_streak.iter_mut().zip(local_t.as_raw()) {
                *n = if v != 0 { n.saturating_add(1) } else { 0 };
            }
        }
        let mut blobs_c = Vec::new();
        let mut blobs_t = Vec::new();
        self.extractor.extract(local_c, &mut blobs_c)?;
        self.extractor.extract(local_t, &mut blobs_t)?;
        let obs_c: Vec<Observation> = blobs_c
            .iter()
            .map(|b| observation(b, cw, Some(color)))
            .collect();
        let obs_t: Vec<Observation> = blobs_t.iter().map(|b| observation(b, tw, None)).collect();
        self.times.blobs += lap(&mut clock);

        if self.method == Method::Color {
            let ids = self.trackers.color.update(&obs_c);
            *objects = color_reports(&self.trackers.color, &ids);
            // Not `clone_from`: derived, it allocates a new mask.
            fused.as_raw_mut().copy_from_slice(local_c.as_raw());
            return Ok(());
        }

        // 3. Tier 1: trackers on the local blobs (restored afterwards).
        let saved = self.trackers.clone();
        let ids_t = self.trackers.thermal.update(&obs_t);
        self.trackers.color.update(&obs_c);
        let mut z_img = std::mem::take(&mut self.z_img);
        if self.method == Method::Fused && !blobs_t.is_empty() {
            match thermal {
                ThermalFrame::U8(img) => self.thermal.z_image(img.as_raw(), &mut z_img),
                ThermalFrame::U16(img) => self.thermal.z_image(img.as_raw(), &mut z_img),
            }
        }
        let edges = (self.method == Method::Fused).then_some(EdgeInputs {
            color,
            z: &z_img,
            thermal_size: (tw, th),
        });
        let registered = self.register(&blobs_c, &blobs_t, &ids_t, edges.as_ref());
        self.trackers = saved;
        self.times.registration += lap(&mut clock);

        // 4. Algorithm 2 (or a baseline) per registered object, into the frame's mask before
        // the closing (its buffer reused across frames, cleared here).
        let mut joint = std::mem::take(&mut self.joint);
        if joint.dimensions() == (cw, ch) {
            joint.fill(false);
        } else {
            joint = Mask::new(cw, ch);
        }
        let mut boxes: Vec<(u32, [u32; 4], f64)> = Vec::new();
        if self.method == Method::Warp {
            self.warp_fuse(color, local_t, &mut joint)?;
        } else {
            let mut scratch = std::mem::take(&mut self.scratch);
            for reg in &registered {
                let parts: Vec<f64> = reg.parts.iter().map(|p| p.d).collect();
                let mut roi_box: Option<BBox> = None;
                for &d in &parts {
                    if let Some(b) = self.thermal_box_in_color(blobs_t[reg.thermal_blob].bbox, d) {
                        roi_box = Some(roi_box.map_or(b, |r| r.union(&b)));
                    }
                }
                let Some(mut roi_box) = roi_box else { continue };
                for &ci in &reg.color_blobs {
                    roi_box = roi_box.union(&bbox_of(&blobs_c[ci]));
                }
                let Some(roi) = self.roi(roi_box) else {
                    continue;
                };
                let frame = FrameRefs {
                    color,
                    thermal,
                    local_t,
                    local_c,
                    z: &z_img,
                    warm_streak: &self.warm_streak,
                };
                let (part_boxes, warmth) =
                    self.fuse_object(frame, roi, reg, &mut scratch, (&mut joint, support));
                if let Some(w) = warmth {
                    for part in reg.parts.iter().filter(|p| p.trusted) {
                        if let Some(o) = self
                            .objects
                            .iter_mut()
                            .find(|o| o.thermal_track == part.track)
                        {
                            o.warmth = Some(w);
                        }
                    }
                }
                for (k, pb) in part_boxes.into_iter().enumerate() {
                    let part = &reg.parts[k];
                    if let (Some(pb), true) = (pb, part.track != 0) {
                        boxes.push((part.track, pb, part.d));
                    }
                }
            }
            if self.method == Method::Fused {
                let frame = (color, (tw, th));
                let out = (&mut joint, support);
                let mut next = std::mem::take(&mut self.memory_next);
                let memory = (self.cfg.outside_memory_frames > 0).then_some(&mut next[..]);
                self.colour_beyond_thermal(frame, &blobs_c, &registered, &mut scratch, out, memory);
                self.memory_next = next;
            }
            self.scratch = scratch;
        }
        self.z_img = z_img;
        let closed = self.morph.close(&joint, fused);
        if self.method == Method::Fused && self.cfg.outside_memory_frames > 0 {
            for ((m, n), &f) in self
                .memory
                .iter_mut()
                .zip(self.memory_next.iter_mut())
                .zip(joint.as_gray().as_raw())
            {
                *m = if f != 0 { *n } else { NOT_FUSED };
                *n = 0;
            }
        }
        self.joint = joint;
        closed?;

        self.times.joint += lap(&mut clock);

        // 5. Tier 2: trackers updated with the improved blobs.
        let mut blobs_f = Vec::new();
        self.extractor.extract(fused, &mut blobs_f)?;
        let obs_f: Vec<Observation> = blobs_f
            .iter()
            .map(|b| observation(b, cw, Some(color)))
            .collect();
        self.trackers.thermal.update(&obs_t);
        let ids_f = self.trackers.color.update(&obs_f);
        *objects = if self.method == Method::Warp {
            color_reports(&self.trackers.color, &ids_f)
        } else {
            boxes
                .iter()
                .filter_map(|(id, b, d)| {
                    let t = self.trackers.thermal.track(*id)?;
                    Some(ObjectReport {
                        id: *id,
                        bbox: [
                            b[0] as f64,
                            b[1] as f64,
                            (b[2] - b[0]) as f64,
                            (b[3] - b[1]) as f64,
                        ],
                        disparity_px: Some(*d),
                        state: t.state,
                    })
                })
                .collect()
        };
        self.times.tier2 += lap(&mut clock);
        self.times.frames += 1;
        Ok(())
    }

    /// Tier-1 registration: per thermal blob, the colour blobs it matches, Algorithm 1, and
    /// eq. 7 for each thermal track the blob holds (two or more when people merged, §8).
    fn register(
        &mut self,
        blobs_c: &[Blob],
        blobs_t: &[Blob],
        ids_t: &[Vec<u32>],
        edges: Option<&EdgeInputs<'_>>,
    ) -> Vec<Registered> {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked just above).
            return unsafe { self.register_avx2(blobs_c, blobs_t, ids_t, edges) };
        }
        self.register_body(blobs_c, blobs_t, ids_t, edges)
    }

    /// [`Self::register`] compiled for AVX2, the edge search inlined into it (the same IEEE
    /// operations, wider where the compiler vectorises; the fusion goldens pin the results).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn register_avx2(
        &mut self,
        blobs_c: &[Blob],
        blobs_t: &[Blob],
        ids_t: &[Vec<u32>],
        edges: Option<&EdgeInputs<'_>>,
    ) -> Vec<Registered> {
        self.register_body(blobs_c, blobs_t, ids_t, edges)
    }

    #[inline(always)]
    fn register_body(
        &mut self,
        blobs_c: &[Blob],
        blobs_t: &[Blob],
        ids_t: &[Vec<u32>],
        edges: Option<&EdgeInputs<'_>>,
    ) -> Vec<Registered> {
        let mut edge_scratch = std::mem::take(&mut self.edge_scratch);
        let rect_c: Vec<BoundarySegments<RectPx>> = blobs_c
            .iter()
            .map(|b| rect_boundary::<ColorPx>(b, &self.tables.color_corner_rect))
            .collect();
        let border_c: Vec<Option<BoundarySegments<RectPx>>> = blobs_c
            .iter()
            .map(|b| border_boundary::<ColorPx>(b, &self.tables.color_corner_rect))
            .collect();
        let range = self.geometry.disparity;
        let scan = self.cfg.scanline;
        // The border start rule's tolerance: the same for every object of the frame.
        let agree_px = border_agree_tolerance(
            self.cfg.start_border_agree_px,
            edges.is_some() && self.cfg.edge_align_window_px > 0.0,
            self.geometry.is_registered(),
        );
        let halo = self
            .halo
            .filter(|_| self.cfg.halo_correction)
            .unwrap_or(0.0);
        let mut registered = Vec::new();
        let mut width_excess: Vec<f64> = Vec::new();
        for (ti, bt) in blobs_t.iter().enumerate() {
            let rt = rect_boundary::<ThermalPx>(bt, &self.tables.thermal_corner_rect);
            let border_t = border_boundary::<ThermalPx>(bt, &self.tables.thermal_corner_rect);
            let mut border_union: Option<BoundarySegments<RectPx>> = None;
            let Some((ty0, ty1)) = rt.y_range() else {
                continue;
            };
            let (tx0, tx1) = x_range(&rt);
            let owners: &[u32] = &ids_t[ti];
            let (match_min, match_max) = self.match_range(owners);
            let mut color_blobs = Vec::new();
            let mut union = BoundarySegments {
                segments: Vec::new(),
            };
            for (ci, rc) in rect_c.iter().enumerate() {
                let Some((cy0, cy1)) = rc.y_range() else {
                    continue;
                };
                let overlap = ty1.min(cy1) - ty0.max(cy0);
                let shorter = (ty1 - ty0).min(cy1 - cy0).max(1e-9);
                let (cx0, cx1) = x_range(rc);
                // Rows must overlap, and the colour blob shifted by some disparity in range must
                // meet the thermal blob.
                if overlap / shorter >= self.cfg.min_row_overlap
                    && cx0 + match_min <= tx1 + 1.0
                    && cx1 + match_max >= tx0 - 1.0
                {
                    color_blobs.push(ci);
                    union.segments.extend_from_slice(&rc.segments);
                    if let Some(b) = &border_c[ci] {
                        border_union
                            .get_or_insert_with(|| BoundarySegments {
                                segments: Vec::new(),
                            })
                            .segments
                            .extend_from_slice(&b.segments);
                    }
                }
            }
            // One person: lines whose runs differ in width are dropped (shadows); merged people
            // differ in width by nature, so their split uses the paper's lines (§8).
            let paper = ScanLineConfig {
                max_width_mismatch_px: f64::INFINITY,
                ..scan
            };
            let borders = Borders {
                color: border_union.as_ref(),
                thermal: border_t.as_ref(),
            };
            let paper_lines =
                || estimate_disparity_with_halo(&union, &rt, borders, halo, range, &paper);
            let est = if owners.len() > 1 {
                paper_lines()
            } else {
                let e = estimate_disparity_clipped(&union, &rt, borders, range, &scan);
                if let Some(e) = &e {
                    width_excess.extend_from_slice(&e.width_excess);
                }
                e.or_else(paper_lines)
            };
            let modes: Vec<f64> = est
                .as_ref()
                .map(|e| {
                    disparity_modes(e, range, &scan)
                        .iter()
                        .map(|m| m.disparity)
                        .collect()
                })
                .unwrap_or_default();
            // Observations for each owner: the mode nearest its current disparity.
            let mut obs_for: Vec<Option<f64>> = vec![None; owners.len()];
            {
                let current: Vec<Option<f64>> = owners
                    .iter()
                    .map(|&id| self.tracked_disparity(id))
                    .collect();
                let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
                for (k, cur) in current.iter().enumerate() {
                    for (j, m) in modes.iter().enumerate() {
                        let cost = match cur {
                            Some(c) => (c - m).abs(),
                            None => 1e6 + j as f64 * 1e3 + k as f64,
                        };
                        pairs.push((cost, k, j));
                    }
                }
                pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
                let mut used = vec![false; modes.len()];
                for (_, k, j) in pairs {
                    if obs_for[k].is_none() && !used[j] {
                        obs_for[k] = Some(modes[j]);
                        used[j] = true;
                    }
                }
            }
            let centre = [bt.centroid.0, bt.centroid.1];
            let mut parts = Vec::new();
            for (k, &id) in owners.iter().enumerate() {
                let idx = match self.objects.iter().position(|o| o.thermal_track == id) {
                    Some(i) => i,
                    None => {
                        self.objects.push(FusedObject {
                            thermal_track: id,
                            disparity: DisparityTracker::new(range.max, self.cfg.disparity),
                            origin: centre,
                            travelled: 0.0,
                            warmth: None,
                        });
                        self.objects.len() - 1
                    }
                };
                let tracked = self.objects[idx].disparity.disparity();
                let edge_obs = match (edges, tracked.or(obs_for[k])) {
                    (Some(inputs), Some(centre))
                        if owners.len() == 1 && self.cfg.edge_align_window_px > 0.0 =>
                    {
                        self.edge_observation(inputs, bt, centre, &mut edge_scratch)
                    }
                    _ => None,
                };
                // Beyond the paper: a person who joined a merged blob before their disparity
                // started (entering at the border beside someone) is searched where the
                // blob's other, started owners' boxes do not reach.
                let band_obs = match (edges, tracked, self.trackers.thermal.track(id)) {
                    (Some(inputs), None, Some(t))
                        if owners.len() > 1
                            && self.cfg.edge_align_window_px > 0.0
                            && t.state != TrackState::Candidate
                            && t.bbox.h >= PERSON_MIN_ASPECT * t.bbox.w
                            // The band is one person's: with two unstarted, whose is unknown.
                            && owners
                                .iter()
                                .filter(|&&o| self.tracked_disparity(o).is_none())
                                .count()
                                == 1 =>
                    {
                        let started: Vec<(BBox, f64)> = owners
                            .iter()
                            .filter(|&&o| o != id)
                            .filter_map(|&o| {
                                Some((
                                    self.trackers.thermal.track(o)?.bbox,
                                    self.tracked_disparity(o)?,
                                ))
                            })
                            .collect();
                        let covers: Vec<BBox> = started.iter().map(|s| s.0).collect();
                        let centre =
                            started.iter().map(|s| s.1).sum::<f64>() / started.len().max(1) as f64;
                        uncovered_band(bt.bbox, &covers).and_then(|b| {
                            self.edge_observation_in(
                                inputs,
                                b,
                                [b.x0, b.y0, b.x1, b.y1],
                                centre,
                                BAND_WINDOW_PX,
                                &mut edge_scratch,
                            )
                        })
                    }
                    _ => None,
                };
                let obj = &mut self.objects[idx];
                if owners.len() == 1 {
                    obj.travelled = obj
                        .travelled
                        .max((centre[0] - obj.origin[0]).hypot(centre[1] - obj.origin[1]));
                }
                let height = bt.bbox.height() as f64;
                let part_trusted = obj.travelled
                    >= self.cfg.camouflage_min_travel * bt.bbox.width().max(1) as f64
                    && height >= self.cfg.camouflage_min_aspect * bt.bbox.width() as f64;
                // Registered streams are pixel-aligned by definition: until Algorithm 1 has
                // measured an object, its disparity is taken as 0 (a faint or camouflaged
                // person in colour is then still registered).
                let prior = self.geometry.is_registered().then_some(0.0);
                // A merged blob's modes say nothing of how each of its people moves in depth.
                let alone = owners.len() == 1;
                // What may start an object's disparity (beyond the paper): an observation of
                // it alone, not of a sliver cut by the image border, and at the border only
                // where both witnesses agree.
                let starts = obj.disparity.disparity().is_some()
                    || (may_start(
                        alone,
                        border_t.is_some(),
                        bt.bbox,
                        self.cfg.start_min_width_ratio,
                    ) && border_start_agrees(
                        border_t.is_some(),
                        (edge_obs, obs_for[k]),
                        agree_px,
                    ));
                let obs = edge_obs.or(obs_for[k]).filter(|_| starts).or(band_obs);
                match obj.disparity.update_moving(obs, alone).or(prior) {
                    Some(d) => parts.push(Part {
                        track: id,
                        d,
                        trusted: part_trusted,
                        color_box: None,
                    }),
                    // Not started yet: its own estimate registers it for this frame only.
                    None => {
                        if let (true, Some(d)) = (alone, edge_obs.or(obs_for[k])) {
                            parts.push(Part {
                                track: 0,
                                d,
                                trusted: false,
                                color_box: None,
                            });
                        }
                    }
                }
            }
            // Modes that no track claims (people entering already merged) still register
            // their part of the blob. Only in a blob two or more tracks share: in a blob of one
            // track a second mode was a fragment (a highlight's or a shadow's colour contour
            // paired with the wrong thermal edge) far more often than a second person, and it
            // took whole rows of the person to the wrong disparity.
            for m in &modes {
                if owners.len() > 1
                    && parts
                        .iter()
                        .all(|p| (p.d - m).abs() >= scan.min_mode_separation_px)
                    && !parts.is_empty()
                {
                    parts.push(Part {
                        track: 0,
                        d: *m,
                        trusted: false,
                        color_box: None,
                    });
                }
            }
            if parts.is_empty() {
                continue;
            }
            if parts.len() > 1 {
                for p in parts.iter_mut().filter(|p| p.track != 0) {
                    let Some(t) = self.trackers.thermal.track(p.track) else {
                        continue;
                    };
                    let b = crate::blobs::BBox {
                        x0: t.bbox.x.max(0.0).floor() as u32,
                        y0: t.bbox.y.max(0.0).floor() as u32,
                        x1: (t.bbox.x + t.bbox.w).max(1.0).ceil() as u32 - 1,
                        y1: (t.bbox.y + t.bbox.h).max(1.0).ceil() as u32 - 1,
                    };
                    let foot = self.cfg.part_box_foot_px;
                    p.color_box = self
                        .thermal_box_in_color(b, p.d)
                        .map(|c| [c.x, c.y, c.x + c.w, c.y + c.h + foot]);
                }
            }
            let mut samples = Vec::new();
            if parts.len() > 1 {
                if let Some(e) = &est {
                    for s in &e.samples {
                        let (k, dist) = parts
                            .iter()
                            .enumerate()
                            .map(|(k, p)| (k, (p.d - s.d).abs()))
                            .fold((0, f64::MAX), |a, b| if b.1 < a.1 { b } else { a });
                        if dist <= 2.0 * scan.bin_px.max(0.5) {
                            samples.push((s.y, s.x_color, k));
                        }
                    }
                }
            }
            let warmth = parts
                .iter()
                .filter(|p| p.trusted)
                .filter_map(|p| self.object(p.track)?.warmth)
                .reduce(f32::max);
            registered.push(Registered {
                thermal_blob: ti,
                color_blobs,
                parts,
                warmth,
                samples,
            });
        }
        let alive: Vec<u32> = self
            .trackers
            .thermal
            .tracks()
            .iter()
            .map(|t| t.id)
            .collect();
        self.objects.retain(|o| alive.contains(&o.thermal_track));
        self.update_halo(&mut width_excess);
        self.edge_scratch = edge_scratch;
        registered
    }

    /// Where colour decides alone, whether a pixel colour calls foreground and not
    /// shadow-like is a deep shadow ([`FusionConfig::outside_shadow_min_ratio`]).
    fn deep_shadow_alone(&self, x: u32, y: u32, rgb: [u8; 3]) -> bool {
        let r = self.cfg.outside_shadow_min_ratio as f32;
        r < self.codebook.config().shadow_min_ratio && self.codebook.shadowed_down_to(x, y, rgb, r)
    }

    /// Colour blobs that no thermal blob matched: their pixels beyond the thermal camera's view
    /// (at the median tracked disparity) that colour calls foreground and not shadow-like join
    /// the fused mask (see the module doc), and, with [`FusionConfig::hull_outside_holes`],
    /// the blob's pixels beyond the view that lie in both a row's gap and a column's of those
    /// (dark clothes, which the per-pixel test calls shadow, as inside an object's region).
    /// Such a blob goes whole into the privacy support (`FrameOutput::privacy_support`).
    /// Then, given `memory_next` ([`FusionConfig::outside_memory_frames`] above 0), the
    /// silhouette memory over each such blob ([`Self::remember_beyond_view`]), once every
    /// blob's own pixels are in: a blob that thermal matched is an object's, whose region
    /// the thermal camera still sees. (Remembering over those too, even only where the blob's
    /// centre lies beyond the view, kept more of the left wall's shadow in `stress`: shadow
    /// beyond 1 px 5.58 -> 5.76 %, seed 6's FNR 1.92 -> 2.04 %.)
    fn colour_beyond_thermal(
        &self,
        (color, (tw, th)): (ColorFrame<'_>, (u32, u32)),
        blobs_c: &[Blob],
        registered: &[Registered],
        s: &mut RoiScratch,
        (out, support): (&mut Mask, &mut Mask),
        memory_next: Option<&mut [u8]>,
    ) {
        let unmatched: Vec<&Blob> = blobs_c
            .iter()
            .enumerate()
            .filter(|(ci, _)| !registered.iter().any(|r| r.color_blobs.contains(ci)))
            .map(|(_, b)| b)
            .collect();
        if unmatched.is_empty() {
            return;
        }
        let map = self.median_object_map();
        let max_gap = self
            .cfg
            .hull_outside_holes
            .then_some(self.cfg.hull_max_gap_px);
        for &b in &unmatched {
            let (bw, bh) = (b.bbox.width() as usize, b.bbox.height() as usize);
            s.begin_colour_only(bw, bh);
            let mut reaches_beyond = false;
            for sp in &b.spans {
                for x in sp.x0..=sp.x1 {
                    let y = sp.y;
                    if !self.beyond_view(&map, (tw, th), x, y) {
                        continue;
                    }
                    reaches_beyond = true;
                    let rgb = color_rgb(color, x, y);
                    let (fg, shadow) = self.codebook.relaxed_and_shadowed(x, y, rgb);
                    let kept = fg && !shadow && !self.deep_shadow_alone(x, y, rgb);
                    s.mark_colour_only(b.bbox.index_of(x, y), kept);
                }
            }
            let region = s.fill_colour_only(bw, bh, max_gap);
            for (i, _) in region.iter().enumerate().filter(|(_, k)| **k) {
                let (x, y) = b.bbox.pixel_at(i);
                out.set(x, y, true);
            }
            if reaches_beyond && self.privacy_support {
                for sp in &b.spans {
                    for x in sp.x0..=sp.x1 {
                        support.set(x, sp.y, true);
                    }
                }
            }
        }
        if let Some(next) = memory_next {
            for b in unmatched {
                self.remember_beyond_view(color, (tw, th), &map, b, out, next);
            }
        }
    }

    /// Whether colour pixel (x, y) lies beyond the thermal view (`tw` x `th`) by `map`. Where
    /// the map fails (no thermal point at all) it does not: the pixel is background there,
    /// as in an object's region.
    fn beyond_view(&self, map: &ObjectMap<'_>, (tw, th): (u32, u32), x: u32, y: u32) -> bool {
        self.tables
            .color_undistorted
            .get(x as usize, y as usize)
            .and_then(|(ux, uy)| map.apply_undistorted(ux, uy))
            .is_some_and(|(tx, ty)| round_index(tx, tw).is_none() || round_index(ty, th).is_none())
    }

    /// Colour → thermal at the median tracked disparity (the range's middle before any): where
    /// a pixel no object's own map places lies in thermal, as the colour-only rules beyond
    /// the view read it.
    fn median_object_map(&self) -> ObjectMap<'_> {
        let mut ds: Vec<f64> = (self.objects.iter())
            .filter_map(|o| o.disparity.disparity())
            .collect();
        ds.sort_by(f64::total_cmp);
        let range = self.geometry.disparity;
        let d = (ds.get(ds.len() / 2).copied()).unwrap_or(0.5 * (range.min + range.max));
        self.geometry
            .object_map(d)
            .with_distort_table(self.tables.thermal_distort.as_ref())
    }

    /// Over `b` and [`MEMORY_REACH_PX`] around it, the pixels beyond the thermal view (at the
    /// median disparity) where the last frame's fused mask, moved by the velocity of the
    /// confirmed colour track whose predicted box overlaps `b` most, held a pixel younger
    /// than the limit, and that colour's relaxed test does not call background (shadow-like
    /// counts: dark clothes are) join `out`.
    fn remember_beyond_view(
        &self,
        color: ColorFrame<'_>,
        (tw, th): (u32, u32),
        map: &ObjectMap<'_>,
        b: &Blob,
        out: &mut Mask,
        memory_next: &mut [u8],
    ) {
        let bb = bbox_of(b);
        let Some(t) = self
            .trackers
            .color
            .tracks()
            .iter()
            .filter(|t| t.is_confirmed())
            .max_by(|a, c| {
                a.predicted()
                    .intersection_area(&bb)
                    .total_cmp(&c.predicted().intersection_area(&bb))
            })
            .filter(|t| t.predicted().intersection_area(&bb) > 0.0)
        else {
            return;
        };
        let r = MEMORY_REACH_PX;
        let window = [
            b.bbox.x0 as i64 - r,
            b.bbox.y0 as i64 - r,
            b.bbox.x1 as i64 + r,
            b.bbox.y1 as i64 + r,
        ];
        // A shift past the frame carries nothing; clamped, it cannot overflow either.
        let (w, h) = (out.width() as f64, out.height() as f64);
        let shift = [
            t.velocity[0].round().clamp(-w, w) as i64,
            t.velocity[1].round().clamp(-h, h) as i64,
        ];
        let limit = self.cfg.outside_memory_frames.min(MAX_MEMORY_FRAMES) as u8;
        let joins = |x: u32, y: u32| {
            self.beyond_view(map, (tw, th), x, y)
                && self
                    .codebook
                    .relaxed_and_shadowed(x, y, color_rgb(color, x, y))
                    .0
        };
        carry_memory(
            &self.memory,
            window,
            shift,
            limit,
            joins,
            (out, memory_next),
        );
    }

    /// Folds one frame's width excesses (thermal − colour run width, people alone) into the
    /// halo: their median, averaged over frames (weight [`HALO_MEMORY`] on the past), once a
    /// frame has at least [`HALO_MIN_RUNS`] of them.
    fn update_halo(&mut self, width_excess: &mut [f64]) {
        let n = width_excess.len();
        if n < HALO_MIN_RUNS {
            return;
        }
        let (_, median, _) = width_excess.select_nth_unstable_by(n / 2, f64::total_cmp);
        let m = *median;
        self.halo = Some(
            self.halo
                .map_or(m, |h| HALO_MEMORY * h + (1.0 - HALO_MEMORY) * m),
        );
    }

    /// The fused object of a thermal track.
    fn object(&self, thermal_track: u32) -> Option<&FusedObject> {
        self.objects
            .iter()
            .find(|o| o.thermal_track == thermal_track)
    }

    /// A thermal track's eq. 7 disparity, once it has one.
    fn tracked_disparity(&self, thermal_track: u32) -> Option<f64> {
        self.object(thermal_track)?.disparity.disparity()
    }

    /// The disparities at which a colour blob may match a thermal blob holding these thermal
    /// tracks: the calibrated range, narrowed to their tracked disparities ±
    /// [`FusionConfig::match_margin_px`] once every one of them has one.
    fn match_range(&self, owners: &[u32]) -> (f64, f64) {
        let range = self.geometry.disparity;
        let tracked: Option<Vec<f64>> = owners
            .iter()
            .map(|&id| self.tracked_disparity(id))
            .collect();
        match tracked {
            Some(ds) if !ds.is_empty() && self.cfg.match_margin_px.is_finite() => {
                let lo = ds.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = ds.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                let m = self.cfg.match_margin_px.max(0.0);
                ((lo - m).max(range.min), (hi + m).min(range.max))
            }
            _ => (range.min, range.max),
        }
    }

    fn clean(&mut self, color: bool, out: &mut Mask) -> Result<()> {
        let raw = if color {
            &self.raw.color
        } else {
            &self.raw.thermal
        };
        self.morph.open_close(raw, out)
    }

    /// A thermal pixel box (a blob's, say) mapped into colour pixels by the blob homography
    /// at `d`.
    fn thermal_box_in_color(&self, b: crate::blobs::BBox, d: f64) -> Option<BBox> {
        let h = self.geometry.blob_homography(d);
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

    /// An object alone: the disparity near `centre` that lays its thermal edges on the colour
    /// edges (see `edge_align`).
    #[inline(always)]
    fn edge_observation(
        &self,
        inputs: &EdgeInputs<'_>,
        bt: &Blob,
        centre: f64,
        s: &mut EdgeScratch,
    ) -> Option<f64> {
        let b = bt.bbox;
        let read = [
            b.x0.saturating_sub(2),
            b.y0.saturating_sub(2),
            b.x1 + 2,
            b.y1 + 2,
        ];
        self.edge_observation_in(inputs, b, read, centre, self.cfg.edge_align_window_px, s)
    }

    /// The edge search over the thermal box `b` (z read within `read`, inclusive) around
    /// `centre`, within `window` rectified px.
    #[inline(always)]
    fn edge_observation_in(
        &self,
        inputs: &EdgeInputs<'_>,
        b: crate::blobs::BBox,
        read: [u32; 4],
        centre: f64,
        window: f64,
        s: &mut EdgeScratch,
    ) -> Option<f64> {
        let sil = self.thermal_box_in_color(b, centre)?;
        let table = self.tables.thermal_distort.as_ref();
        let search = EdgeSearch {
            undistorted: &self.tables.color_undistorted,
            background: &self.codebook,
            map: self.geometry.object_map(centre).with_distort_table(table),
            map_next: self
                .geometry
                .object_map(centre + 1.0)
                .with_distort_table(table),
            centre,
            window_px: window,
            silhouette: [sil.x, sil.y, sil.w, sil.h],
            thermal_box: read,
        };
        let range = self.geometry.disparity;
        edge_disparity(inputs, &search, s).filter(|d| (range.min..=range.max).contains(d))
    }

    /// Integer colour-pixel region `[x0, y0, x1, y1)` around a box, widened by the margin.
    fn roi(&self, b: BBox) -> Option<[u32; 4]> {
        let m = self.cfg.roi_margin_px as f64;
        let [w, h] = self.geometry.color_size;
        let x0 = (b.x - m).floor().clamp(0.0, w as f64) as u32;
        let y0 = (b.y - m).floor().clamp(0.0, h as f64) as u32;
        let x1 = (b.x + b.w + m).ceil().clamp(0.0, w as f64) as u32;
        let y1 = (b.y + b.h + m).ceil().clamp(0.0, h as f64) as u32;
        (x1 > x0 && y1 > y0).then_some([x0, y0, x1, y1])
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
                let (Some(ix), Some(iy)) = (round_index(tx, tw), round_index(ty, th)) else {
                    continue;
                };
                if local_t.get(ix, iy)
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

/// A thermal track is person-shaped (for the search of [`uncovered_band`]) when its box is at
/// least this many times as tall as wide.
const PERSON_MIN_ASPECT: f64 = 1.5;
/// The search of [`uncovered_band`] looks this far, rectified px, either side of the started
/// owners' mean disparity.
const BAND_WINDOW_PX: f64 = 6.0;

/// The largest band of a merged thermal blob's box, at its top, bottom, left or right, that
/// none of `covers` (its other owners' boxes) reaches: where a person who has no disparity yet
/// is seen without the others. `None` when no band is at least 3 px across and 4 px long.
fn uncovered_band(blob: crate::blobs::BBox, covers: &[BBox]) -> Option<crate::blobs::BBox> {
    if covers.is_empty() {
        return None;
    }
    let u = covers.iter().skip(1).fold(covers[0], |a, b| a.union(b));
    // The covered box in whole pixels, inclusive.
    let (cx0, cy0) = (u.x.ceil(), u.y.ceil());
    let (cx1, cy1) = ((u.x + u.w).floor() - 1.0, (u.y + u.h).floor() - 1.0);
    let (bx0, by0, bx1, by1) = (
        blob.x0 as f64,
        blob.y0 as f64,
        blob.x1 as f64,
        blob.y1 as f64,
    );
    let bands = [
        (bx0, by0, bx1, cy0 - 1.0),
        (bx0, cy1 + 1.0, bx1, by1),
        (bx0, by0, cx0 - 1.0, by1),
        (cx1 + 1.0, by0, bx1, by1),
    ];
    bands
        .iter()
        .map(|&(x0, y0, x1, y1)| (x0.max(bx0), y0.max(by0), x1.min(bx1), y1.min(by1)))
        .filter(|&(x0, y0, x1, y1)| {
            let (w, h) = (x1 - x0 + 1.0, y1 - y0 + 1.0);
            w.min(h) >= 3.0 && w.max(h) >= 4.0
        })
        .max_by(|a, b| {
            let area = |r: &(f64, f64, f64, f64)| (r.2 - r.0 + 1.0) * (r.3 - r.1 + 1.0);
            area(a).total_cmp(&area(b))
        })
        .map(|(x0, y0, x1, y1)| crate::blobs::BBox {
            x0: x0 as u32,
            y0: y0 as u32,
            x1: x1 as u32,
            y1: y1 as u32,
        })
}

/// Whether an observation may start an object's tracked disparity
/// ([`FusionConfig::start_min_width_ratio`]): of the object alone, and not of a thermal blob cut
/// by the image's left or right border to a sliver narrower than `min_width_ratio` of its height.
fn may_start(
    alone: bool,
    cut_by_border: bool,
    thermal_box: crate::blobs::BBox,
    min_width_ratio: f64,
) -> bool {
    let sliver = cut_by_border
        && (thermal_box.width() as f64) < min_width_ratio * thermal_box.height() as f64;
    alone && !sliver
}

/// Whether an object cut by the image border may start its disparity
/// ([`FusionConfig::start_border_agree_px`]): the edge alignment's and Algorithm 1's
/// observations both there and within `agree_px` of each other. Always where the blob is not
/// cut, or `agree_px` is 0.
fn border_start_agrees(
    cut_by_border: bool,
    (edge, scan): (Option<f64>, Option<f64>),
    agree_px: f64,
) -> bool {
    match (edge, scan) {
        _ if !cut_by_border || agree_px <= 0.0 => true,
        (Some(a), Some(b)) => (a - b).abs() <= agree_px,
        _ => false,
    }
}

/// The tolerance [`border_start_agrees`] applies: the configured one where the edge alignment
/// runs (a second witness) on a calibrated rig; 0 (not checked) otherwise, and on registered
/// streams, where the prior (0 px) registers an unstarted object anyway.
fn border_agree_tolerance(configured: f64, edge_alignment_runs: bool, registered: bool) -> f64 {
    if edge_alignment_runs && !registered {
        configured
    } else {
        0.0
    }
}

/// One frame of the silhouette memory over `window` (inclusive corners, clipped to the
/// mask): each pixel that `out` does not hold, whose source `shift` back held a pixel of
/// `memory` (ages as [`Pipeline`] keeps them) younger than `limit`, and that `joins` takes,
/// joins `out` with its source's age plus one in `next`.
fn carry_memory(
    memory: &[u8],
    [x0, y0, x1, y1]: [i64; 4],
    [vx, vy]: [i64; 2],
    limit: u8,
    joins: impl Fn(u32, u32) -> bool,
    (out, next): (&mut Mask, &mut [u8]),
) {
    let (w, h) = (out.width() as i64, out.height() as i64);
    for y in y0.max(0)..=y1.min(h - 1) {
        for x in x0.max(0)..=x1.min(w - 1) {
            let (sx, sy) = (x - vx, y - vy);
            if sx < 0 || sy < 0 || sx >= w || sy >= h {
                continue;
            }
            let age = memory[(sy * w + sx) as usize];
            let (ux, uy) = (x as u32, y as u32);
            if age < limit && !out.get(ux, uy) && joins(ux, uy) {
                out.set(ux, uy, true);
                next[(y * w + x) as usize] = age + 1;
            }
        }
    }
}

fn bbox_of(b: &Blob) -> BBox {
    BBox::new(
        b.bbox.x0 as f64,
        b.bbox.y0 as f64,
        b.bbox.width() as f64,
        b.bbox.height() as f64,
    )
}

/// A blob's crack-edge boundary, its corners read from the rectifying table.
fn rect_boundary<S: crate::geom::Space>(b: &Blob, corners: &PointGrid) -> BoundarySegments<RectPx> {
    blob_boundary::<S>(b, |p| GeometryTables::corner(corners, p))
}

/// The segments of a blob's boundary that lie on the image's left or right border (the edges
/// where the image, not the blob, ends), mapped like [`rect_boundary`]'s; `None` when the blob
/// touches neither. Scan lines are horizontal, so only the vertical borders cut their runs.
fn border_boundary<S: crate::geom::Space>(
    b: &Blob,
    corners: &PointGrid,
) -> Option<BoundarySegments<RectPx>> {
    let bb = b.bbox;
    let w = corners.columns().saturating_sub(1) as u32;
    if bb.x0 > 0 && bb.x1 + 1 < w {
        return None;
    }
    let right = w as f64 - 0.5;
    // Both ends on a border: a vertical border edge. Every other segment has an end off the
    // border and is dropped.
    Some(blob_boundary::<S>(b, |p| {
        (p.x == -0.5 || p.x == right).then(|| GeometryTables::corner(corners, p))?
    }))
}

/// A blob's crack-edge boundary, each segment end through `map`.
fn blob_boundary<S: crate::geom::Space>(
    b: &Blob,
    map: impl Fn(Pt<S>) -> Option<Pt<RectPx>>,
) -> BoundarySegments<RectPx> {
    let bb = b.bbox;
    let runs = b.spans.iter().map(|s| (s.y, s.x0, s.x1));
    BoundarySegments::<S>::from_runs(bb.x0, bb.y0, bb.width(), bb.height(), runs, map)
}

fn x_range(b: &BoundarySegments<RectPx>) -> (f64, f64) {
    b.segments
        .iter()
        .flat_map(|s| [s.a.x, s.b.x])
        .fold((f64::MAX, f64::MIN), |a, x| (a.0.min(x), a.1.max(x)))
}

/// A blob of an image `width` pixels wide as a tracker observation, with a coarse colour
/// histogram when colour is given.
fn observation(b: &Blob, width: u32, color: Option<ColorFrame<'_>>) -> Observation {
    let appearance = color.map(|frame| {
        // Counted in four interleaved integer histograms: consecutive pixels of a blob mostly
        // share a bin, and one histogram would chain every increment on the one before. Below
        // 2²⁴ pixels a blob's counts are exact in f32, so the histogram is bit for bit the
        // per-pixel float sum's (which, beyond, stopped counting at 2²⁴; these stay exact).
        let mut counts = [[0u32; 64]; 4];
        let bin = |[r, g, bl]: [u8; 3]| {
            ((r >> 6) as usize) << 4 | ((g >> 6) as usize) << 2 | (bl >> 6) as usize
        };
        let w = frame.dimensions().0 as usize;
        for s in &b.spans {
            // The span's pixels as one slice of the frame (spans lie inside it; the per-pixel
            // read is the fallback).
            let (i0, i1) = (
                s.y as usize * w + s.x0 as usize,
                s.y as usize * w + s.x1 as usize + 1,
            );
            let row = match frame {
                ColorFrame::Rgb(img) => img.as_raw().get(3 * i0..3 * i1),
                ColorFrame::Gray(img) => img.as_raw().get(i0..i1),
            };
            match (frame, row) {
                (ColorFrame::Rgb(_), Some(row)) if s.x1 < w as u32 => {
                    count_interleaved::<3>(&mut counts, row, |p| bin([p[0], p[1], p[2]]))
                }
                (ColorFrame::Gray(_), Some(row)) if s.x1 < w as u32 => {
                    count_interleaved::<1>(&mut counts, row, |p| bin([p[0]; 3]))
                }
                _ => {
                    for x in s.x0..=s.x1 {
                        counts[0][bin(color_rgb(frame, x, s.y))] += 1;
                    }
                }
            }
        }
        let mut hist: Vec<f32> = (0..64)
            .map(|i| counts.iter().map(|c| c[i]).sum::<u32>() as f32)
            .collect();
        let n = counts.iter().flatten().sum::<u32>() as f32;
        if n > 0.0 {
            hist.iter_mut().for_each(|v| *v /= n);
        }
        Appearance(hist)
    });
    Observation {
        bbox: bbox_of(b),
        appearance,
        cut: [b.bbox.x0 == 0, b.bbox.x1 + 1 >= width],
    }
}

/// Counts the bins of a row's pixels (`C` bytes each) into four histograms in turn, four
/// pixels a step, so that consecutive increments of one bin land in different histograms and
/// do not wait on each other; the pixels past the last whole four go to the first.
#[inline(always)]
fn count_interleaved<const C: usize>(
    counts: &mut [[u32; 64]; 4],
    row: &[u8],
    bin: impl Fn(&[u8]) -> usize,
) {
    let quads = row.chunks_exact(4 * C);
    let rest = quads.remainder();
    for q in quads {
        for (k, p) in q.chunks_exact(C).enumerate() {
            counts[k][bin(p)] += 1;
        }
    }
    for p in rest.chunks_exact(C) {
        counts[0][bin(p)] += 1;
    }
}

fn color_reports(tracker: &LocalTracker, ids: &[Vec<u32>]) -> Vec<ObjectReport> {
    let mut out = Vec::new();
    for owners in ids {
        for id in owners {
            if let Some(t) = tracker.track(*id) {
                out.push(ObjectReport {
                    id: t.id,
                    bbox: [t.bbox.x, t.bbox.y, t.bbox.w, t.bbox.h],
                    disparity_px: None,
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
    use crate::fuse::sample::floor_i64;

    /// A blob's colour histogram, counted in four interleaved integer histograms, is the
    /// per-pixel float sum's, bit for bit: spans of every length (whole groups of four and
    /// the rest), RGB and grey frames.
    #[test]
    fn the_appearance_histogram_is_the_per_pixel_sums() {
        let mut rng = crate::rng::Rng::new(12);
        let (w, h) = (37u32, 11u32);
        let rgb = RgbImage::from_fn(w, h, |_, _| {
            Rgb([0, 1, 2].map(|_| (rng.uniform() * 256.0) as u8))
        });
        let grey = image::GrayImage::from_fn(w, h, |x, y| image::Luma([rgb.get_pixel(x, y)[1]]));
        // A frame narrower than the mask: spans that end beyond it take the per-pixel reads.
        let narrow = RgbImage::from_fn(w - 6, h, |x, y| *rgb.get_pixel(x, y));
        let mut mask = Mask::new(w, h);
        for y in 0..h {
            for x in 0..w {
                mask.set(x, y, rng.uniform() < 0.8);
            }
        }
        let mut blobs = Vec::new();
        BlobExtractor::new(BlobConfig {
            min_area: 1,
            connectivity: crate::blobs::Connectivity::Eight,
            contours: false,
        })
        .extract(&mask, &mut blobs)
        .unwrap();
        assert!(!blobs.is_empty());
        for frame in [
            ColorFrame::Rgb(&rgb),
            ColorFrame::Gray(&grey),
            ColorFrame::Rgb(&narrow),
        ] {
            for b in &blobs {
                let (mut want, mut n) = (vec![0f32; 64], 0f32);
                for s in &b.spans {
                    for x in s.x0..=s.x1 {
                        let [r, g, bl] = color_rgb(frame, x, s.y);
                        want[((r >> 6) as usize) << 4
                            | ((g >> 6) as usize) << 2
                            | (bl >> 6) as usize] += 1.0;
                        n += 1.0;
                    }
                }
                want.iter_mut().for_each(|v| *v /= n);
                let got = observation(b, w, Some(frame))
                    .appearance
                    .expect("a colour frame");
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&got.0), bits(&want));
            }
        }
    }

    /// The row lookup as first written (a tree of rows, `f64::round`), for the dense table to
    /// equal.
    fn nearest_by_tree(samples: &[(f64, f64, usize)], y: f64, x: f64) -> Option<usize> {
        let mut rows: std::collections::BTreeMap<i64, Vec<(f64, usize)>> = Default::default();
        for &(sy, sx, k) in samples {
            rows.entry(sy.round() as i64).or_default().push((sx, k));
        }
        let r = y.round() as i64;
        for dy in 0..=8 {
            for row in [r - dy, r + dy] {
                if let Some(v) = rows.get(&row) {
                    return v
                        .iter()
                        .min_by(|a, b| (a.0 - x).abs().total_cmp(&(b.0 - x).abs()))
                        .map(|s| s.1);
                }
            }
        }
        None
    }

    proptest::proptest! {
        #[test]
        fn the_dense_sample_rows_find_the_part_the_tree_did(
            samples in proptest::collection::vec((-40.0f64..40.0, 0.0f64..50.0, 0usize..3), 0..30),
            queries in proptest::collection::vec((-60.0f64..60.0, -5.0f64..55.0), 1..40),
            halves in proptest::collection::vec(-60i32..60, 1..10),
        ) {
            let rows = SampleRows::new(&samples);
            let ys = queries.iter().map(|q| q.0).chain(halves.iter().map(|&h| h as f64 + 0.5));
            for (y, &(_, x)) in ys.zip(queries.iter().cycle()) {
                proptest::prop_assert_eq!(rows.nearest(y, x), nearest_by_tree(&samples, y, x));
                proptest::prop_assert_eq!(round_i64(y), y.round() as i64);
                proptest::prop_assert_eq!(round_i64(-y), (-y).round() as i64);
            }
        }
    }

    #[test]
    fn overrides_win_over_the_file_and_unknown_keys_are_named() {
        let file = "[fusion]\nedge_band_px = 5\nroi_margin_px = 9\n";
        let c = PipelineConfig::from_toml_with_overrides(
            file,
            "f.toml",
            &[
                "fusion.edge_band_px=1".into(),
                "thermal.z_threshold = 2.5".into(),
            ],
        )
        .unwrap();
        assert_eq!(c.fusion.edge_band_px, 1);
        assert_eq!(c.fusion.roi_margin_px, 9);
        assert_eq!(c.thermal.z_threshold, 2.5);
        assert_eq!(
            PipelineConfig::from_toml_with_overrides("", "-", &[]).unwrap(),
            PipelineConfig::default()
        );
        for (bad, needle) in [
            ("fusion.edge_band=1", "edge_band"),
            ("fusion.edge_band_px=many", "edge_band_px"),
            ("nothing", "KEY=VALUE"),
            ("fusion..x=1", "empty key"),
        ] {
            let e = PipelineConfig::from_toml_with_overrides(file, "f.toml", &[bad.into()])
                .unwrap_err()
                .to_string();
            assert!(e.contains(needle), "{bad}: {e}");
        }
    }

    #[test]
    fn bad_fusion_numbers_are_errors_naming_their_key() {
        assert!(FusionConfig::default().validate().is_ok());
        let overrides = [
            ("fusion.scanline.bin_px=nan", "fusion.scanline.bin_px"),
            (
                "fusion.scanline.line_step_px=0",
                "fusion.scanline.line_step_px",
            ),
            ("fusion.disparity.gate=nan", "fusion.disparity.gate"),
            // Rust's and other common spellings of the special floats, not only TOML's.
            ("fusion.disparity.gate=NaN", "fusion.disparity.gate"),
            ("fusion.scanline.bin_px=-Infinity", "fusion.scanline.bin_px"),
            (
                "fusion.disparity.smoothing=-3",
                "fusion.disparity.smoothing",
            ),
            ("fusion.disparity.window=0", "fusion.disparity.window"),
            ("fusion.disparity.window=99", "fusion.disparity.window"),
            ("fusion.tracker.alpha=1.5", "fusion.tracker.alpha"),
            ("fusion.match_margin_px=-1", "fusion.match_margin_px"),
            (
                "fusion.camouflage_min_warmth=inf",
                "fusion.camouflage_min_warmth",
            ),
            ("fusion.edge_min_shade=1.5", "fusion.edge_min_shade"),
            (
                "fusion.outside_link_shadow_ratio=nan",
                "fusion.outside_link_shadow_ratio",
            ),
            (
                "fusion.edge_outside_passes=4000000000",
                "fusion.edge_outside_passes",
            ),
            ("fusion.outside_support_px=65", "fusion.outside_support_px"),
            ("fusion.edge_band_px=65", "fusion.edge_band_px"),
            (
                "fusion.scanline.line_step_px=0.099",
                "fusion.scanline.line_step_px",
            ),
            ("fusion.scanline.bin_px=0.0099", "fusion.scanline.bin_px"),
            (
                "fusion.edge_outside_join_ratio=0",
                "fusion.edge_outside_join_ratio",
            ),
            (
                "fusion.edge_outside_join_ratio=nan",
                "fusion.edge_outside_join_ratio",
            ),
            (
                "fusion.edge_outside_join_ratio=1e30",
                "fusion.edge_outside_join_ratio",
            ),
            ("fusion.hull_static_ratio=0.5", "fusion.hull_static_ratio"),
            ("fusion.hull_static_ratio=nan", "fusion.hull_static_ratio"),
            (
                "fusion.hull_static_frames=70000",
                "fusion.hull_static_frames",
            ),
        ];
        for (o, key) in overrides {
            let cfg = PipelineConfig::from_toml_with_overrides("", "f.toml", &[o.into()]).unwrap();
            let e = cfg.fusion.validate().unwrap_err().to_string();
            assert!(e.contains(key), "{o}: {e}");
            // And the pipeline refuses it.
            let e = try_pipeline_with(Method::Fused, cfg.fusion).err();
            assert!(e.is_some_and(|e| e.to_string().contains(key)), "{o}");
        }
        // Infinity turns a check off where the key says so; the bounds themselves are allowed.
        for o in [
            "fusion.match_margin_px=inf",
            "fusion.scanline.max_width_mismatch_px=inf",
            "fusion.edge_band_px=64",
            "fusion.scanline.line_step_px=0.1",
            "fusion.scanline.bin_px=0.01",
        ] {
            let cfg = PipelineConfig::from_toml_with_overrides("", "f.toml", &[o.into()]).unwrap();
            assert!(cfg.fusion.validate().is_ok(), "{o}");
        }
    }

    #[test]
    fn a_tracked_object_matches_only_colour_blobs_near_its_own_disparity() {
        // Thermal blob at x 40..52; its person in colour at 43..55 (d = -3); a highlight in
        // colour only at 30..36, which some disparity of the calibrated range (±6) would put
        // on the thermal blob, but not one near -3.
        let rect = |x0: u32, x1: u32| {
            let mut m = Mask::new(W, H);
            for y in 20..60 {
                for x in x0..x1 {
                    m.set(x, y, true);
                }
            }
            m
        };
        let blobs = |p: &mut Pipeline, m: &Mask| {
            let mut v = Vec::new();
            p.extractor.extract(m, &mut v).unwrap();
            v
        };
        let mut colour = rect(43, 55);
        for y in 24..40 {
            for x in 30..36 {
                colour.set(x, y, true);
            }
        }
        let matched = |margin: f64, tracked: bool| {
            let cfg = FusionConfig {
                match_margin_px: margin,
                ..FusionConfig::default()
            };
            let mut p = pipeline_with(Method::Fused, cfg);
            let (bc, bt) = (blobs(&mut p, &colour), blobs(&mut p, &rect(40, 52)));
            assert_eq!((bc.len(), bt.len()), (2, 1));
            let mut disparity = DisparityTracker::new(6.0, cfg.disparity);
            if tracked {
                disparity.update(Some(-3.0));
            }
            p.objects.push(FusedObject {
                thermal_track: 7,
                disparity,
                origin: [0.0; 2],
                travelled: 0.0,
                warmth: None,
            });
            let reg = p.register(&bc, &bt, &[vec![7]], None);
            let mut x0s: Vec<u32> = reg[0].color_blobs.iter().map(|&i| bc[i].bbox.x0).collect();
            x0s.sort_unstable();
            x0s
        };
        assert_eq!(matched(4.0, true), vec![43]);
        // The paper's whole range, and an object with no disparity yet: both blobs.
        assert_eq!(matched(f64::INFINITY, true), vec![30, 43]);
        assert_eq!(matched(4.0, false), vec![30, 43]);
    }

    #[test]
    fn a_disparity_starts_from_an_object_alone_and_not_from_a_border_sliver() {
        let b = |x0, x1| crate::blobs::BBox {
            x0,
            y0: 10,
            x1,
            y1: 50,
        };
        // 5 px wide, 40 tall, cut by the border: a sliver.
        assert!(!may_start(true, true, b(0, 5), 0.25));
        // The same blob away from the border, or once it is a quarter as wide as tall.
        assert!(may_start(true, false, b(20, 25), 0.25));
        assert!(may_start(true, true, b(0, 10), 0.25));
        // Merged with another object: never, whatever its shape.
        assert!(!may_start(false, false, b(20, 40), 0.25));
        // 0 lets any observation of it alone start it.
        assert!(may_start(true, true, b(0, 1), 0.0));
    }

    #[test]
    fn at_the_border_a_disparity_starts_only_where_both_witnesses_agree() {
        // Not cut by the border, or the check off: whatever the witnesses say.
        assert!(border_start_agrees(false, (None, None), 1.0));
        assert!(border_start_agrees(false, (Some(-0.9), Some(-2.1)), 1.0));
        assert!(border_start_agrees(true, (Some(-0.9), Some(-2.1)), 0.0));
        // Cut: both must be there, within the tolerance (inclusive).
        assert!(!border_start_agrees(true, (Some(-0.91), Some(-2.10)), 1.0));
        assert!(border_start_agrees(true, (Some(-4.7), Some(-5.2)), 1.0));
        assert!(border_start_agrees(true, (Some(-4.0), Some(-5.0)), 1.0));
        assert!(!border_start_agrees(true, (Some(-4.7), None), 1.0));
        assert!(!border_start_agrees(true, (None, Some(-4.7)), 1.0));
        assert!(!border_start_agrees(
            true,
            (Some(f64::NAN), Some(-4.7)),
            1.0
        ));
        // Checked only with the edge alignment running, on a calibrated rig.
        assert_eq!(border_agree_tolerance(1.5, true, false), 1.5);
        assert_eq!(border_agree_tolerance(1.5, false, false), 0.0);
        assert_eq!(border_agree_tolerance(1.5, true, true), 0.0);
    }

    #[test]
    fn the_uncovered_band_is_the_largest_strip_beside_the_other_owners_boxes() {
        let blob = crate::blobs::BBox {
            x0: 0,
            y0: 51,
            x1: 40,
            y1: 119,
        };
        // A seated person's box at the right: the strip at the left, the taller one.
        let seated = BBox::new(16.0, 64.0, 25.0, 56.0);
        let b = uncovered_band(blob, &[seated]).unwrap();
        assert_eq!((b.x0, b.y0, b.x1, b.y1), (0, 51, 15, 119));
        // Covered from x = 4 on: the top strip (13 rows above the box) is the larger.
        let wide = BBox::new(4.0, 64.0, 37.0, 56.0);
        let b = uncovered_band(blob, &[wide]).unwrap();
        assert_eq!((b.x0, b.y0, b.x1, b.y1), (0, 51, 40, 63));
        // Covered everywhere, or no other owner: nothing to search.
        assert!(uncovered_band(blob, &[BBox::new(0.0, 50.0, 42.0, 71.0)]).is_none());
        assert!(uncovered_band(blob, &[]).is_none());
    }

    #[test]
    fn round_index_and_floor_match_the_float_functions() {
        let mut rng = crate::rng::Rng::new(7);
        let mut xs: Vec<f64> = (0..20_000).map(|_| rng.range(-3.0, 12.0)).collect();
        for k in -4..14 {
            let k = k as f64;
            xs.extend([k, k + 0.5, k - 0.5, k + 0.5 - 1e-15, k - 0.5 + 1e-15, -0.0]);
        }
        xs.extend([
            0.49999999999999994,
            -0.49999999999999994,
            f64::NAN,
            1e300,
            -1e300,
        ]);
        for x in xs {
            let r = x.round();
            let want = (0.0..10.0).contains(&r).then_some(r as u32);
            assert_eq!(round_index(x, 10), want, "round {x}");
            if x.abs() < 1e15 {
                assert_eq!(floor_i64(x), x.floor() as i64, "floor {x}");
            }
        }
    }

    #[test]
    fn pipeline_config_round_trips_and_names_unknown_keys() {
        let c = PipelineConfig::default();
        assert_eq!(PipelineConfig::from_toml(&c.to_toml(), "x").unwrap(), c);
        let e = PipelineConfig::from_toml("[fusion]\nedge_band_pz = 3\n", "my.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("edge_band_pz") && e.contains("my.toml"), "{e}");
        let partial = PipelineConfig::from_toml("[thermal]\nz_threshold = 2.5\n", "x").unwrap();
        assert_eq!(partial.thermal.z_threshold, 2.5);
        assert_eq!(partial.fusion, FusionConfig::default());
    }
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

    /// A stream through one reused output gives what fresh outputs give, for every method
    /// (warp needs a global homography: the identity, as the rig is registered). The reused
    /// output starts stale: masks of another size and objects from elsewhere.
    #[test]
    fn process_into_a_reused_output_is_process() {
        for method in [Method::Fused, Method::Color, Method::Thermal, Method::Warp] {
            let make = || {
                let mut p = pipeline(if method == Method::Warp {
                    Method::Fused
                } else {
                    method
                });
                if method == Method::Warp {
                    p.method = Method::Warp;
                    p.warp = Some(Homography::identity());
                }
                p
            };
            let (mut fresh, mut reused) = (make(), make());
            let mut rng = Rng::new(9);
            let mut out = FrameOutput {
                mask: Mask::new(3, 2),
                color: Mask::new(W, H),
                thermal: Mask::new(1, 1),
                privacy_support: Mask::new(W, H),
                objects: vec![ObjectReport {
                    id: 99,
                    bbox: [0.0; 4],
                    disparity_px: None,
                    state: TrackState::Confirmed,
                }],
            };
            // Stale pixels where the size is right already: they must be cleared.
            out.color.fill(true);
            out.privacy_support.fill(true);
            let mut last: Option<[*const u8; 4]> = None;
            for f in 0..10 {
                let (c, t, _, _) = frame(&mut rng, 20 + 2 * f, -3);
                let want = fresh
                    .process(ColorFrame::Rgb(&c), ThermalFrame::U8(&t))
                    .unwrap();
                reused
                    .process_into(ColorFrame::Rgb(&c), ThermalFrame::U8(&t), &mut out)
                    .unwrap();
                let m = method.name();
                // After the first frame the buffers stay where they are (compared with the
                // frame before: a freed block may come back later).
                let at = [&out.mask, &out.color, &out.thermal, &out.privacy_support]
                    .map(|k| k.as_raw().as_ptr());
                if let Some(prev) = last {
                    assert_eq!(at, prev, "{m} frame {f}: a mask was allocated anew");
                }
                last = Some(at);
                assert_eq!(out.mask, want.mask, "{m} frame {f}");
                assert_eq!(out.color, want.color, "{m} frame {f}");
                assert_eq!(out.thermal, want.thermal, "{m} frame {f}");
                assert_eq!(out.privacy_support, want.privacy_support, "{m} frame {f}");
                assert_eq!(out.objects, want.objects, "{m} frame {f}");
                if f == 9 {
                    assert!(
                        out.mask.count_foreground() > 100,
                        "{m}: the person is found"
                    );
                }
            }
        }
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

    fn pipeline_with(method: Method, cfg: FusionConfig) -> Pipeline {
        try_pipeline_with(method, cfg).unwrap()
    }

    fn try_pipeline_with(method: Method, cfg: FusionConfig) -> Result<Pipeline> {
        try_pipeline_on(method, cfg, RigGeometry::registered([W, H]))
    }

    /// [`try_pipeline_with`] on another rig of `W` x `H` streams.
    fn try_pipeline_on(
        method: Method,
        cfg: FusionConfig,
        geometry: RigGeometry,
    ) -> Result<Pipeline> {
        let mut rng = Rng::new(5);
        let bgs: Vec<(RgbImage, GrayImage)> = (0..20).map(|_| background(&mut rng)).collect();
        let cf: Vec<ColorFrame> = bgs.iter().map(|(c, _)| ColorFrame::Rgb(c)).collect();
        let tf: Vec<ThermalFrame> = bgs.iter().map(|(_, t)| ThermalFrame::U8(t)).collect();
        let cb = CodebookModel::train(CodebookConfig::default(), &cf).unwrap();
        let th = ThermalModel::train(ThermalConfig::default(), &tf).unwrap();
        Pipeline::new(cfg, method, geometry, cb, th, None)
    }

    /// A person 6 px wide at column `x0`, rows 20..60: a red top over dark trousers (rows
    /// 42..60, the background's colour at 0.35 of its brightness, which colour alone calls
    /// shadow), warm in thermal `shift` columns to the left (where that is in the image).
    fn paint_walker(c: &mut RgbImage, t: &mut GrayImage, x0: u32, shift: u32) {
        for y in 20..60 {
            for x in x0..x0 + 6 {
                let rgb = if y < 42 {
                    [200, 40, 40]
                } else {
                    c.get_pixel(x, y).0.map(|v| (v as f32 * 0.35) as u8)
                };
                c.put_pixel(x, y, Rgb(rgb));
                if x >= shift {
                    t.put_pixel(x - shift, y, Luma([120]));
                }
            }
        }
    }

    /// Paints a person: colour box (or nothing where `camo`), warm thermal box shifted by d.
    #[allow(clippy::too_many_arguments)]
    fn person(
        c: &mut RgbImage,
        t: &mut GrayImage,
        gt: &mut GrayImage,
        x0: i32,
        d: i32,
        rows: std::ops::Range<u32>,
        rgb: [u8; 3],
        camo: bool,
    ) {
        // Clipped by the image's borders in either view (a person entering).
        for y in rows.clone() {
            for x in x0.max(0)..(x0 + 12).min(W as i32) {
                if !camo || y < rows.start + 8 {
                    c.put_pixel(x as u32, y, Rgb(rgb));
                }
                gt.put_pixel(x as u32, y, Luma([255]));
                if (0..W as i32).contains(&(x + d)) {
                    t.put_pixel((x + d) as u32, y, Luma([120]));
                }
            }
        }
    }

    /// A red, warm person at colour columns 6..20, rows 20..60, and at thermal x = colour x − 6,
    /// so that colour columns 0..6 lie beyond the thermal view.
    fn person_at_the_view_edge(rng: &mut Rng) -> (RgbImage, GrayImage) {
        let (mut c, mut t) = background(rng);
        for y in 20..60 {
            for x in 6..20 {
                c.put_pixel(x, y, Rgb([200, 40, 40]));
                t.put_pixel(x - 6, y, Luma([120]));
            }
        }
        (c, t)
    }

    /// Outside the thermal camera's view colour decides alone: a person's arm there is kept,
    /// their cast shadow there (the background's colour, darker) is not.
    #[test]
    fn outside_the_thermal_view_colour_keeps_the_person_and_drops_shadow() {
        // Thermal x = colour x − 6, so colour columns 0–5 are outside its view.
        const OUT: std::ops::Range<u32> = 0..6;
        for with_shadow in [false, true] {
            let mut p = pipeline(Method::Fused);
            let mut rng = Rng::new(3);
            let (mut n, mut kept, mut d) = (0, 0, None);
            for f in 0..12 {
                let (mut c, t) = person_at_the_view_edge(&mut rng);
                let rows = if with_shadow { 30..60 } else { 40..50 };
                for y in rows.clone() {
                    for x in OUT {
                        let v = c.get_pixel(x, y).0;
                        let shadow = v.map(|v| (v as f32 * 0.35) as u8);
                        c.put_pixel(x, y, Rgb(if with_shadow { shadow } else { [200, 40, 40] }));
                    }
                }
                let out = p
                    .process(ColorFrame::Rgb(&c), ThermalFrame::U8(&t))
                    .unwrap();
                if f < 3 {
                    continue;
                }
                d = out.objects.iter().find_map(|o| o.disparity_px);
                for y in rows {
                    for x in OUT {
                        n += 1;
                        kept += out.mask.get(x, y) as u32;
                    }
                }
            }
            let d = d.expect("the person is registered");
            assert!((d + 6.0).abs() < 0.5, "disparity {d}");
            if with_shadow {
                assert_eq!(
                    kept, 0,
                    "{kept} of {n} shadow pixels kept outside the thermal view"
                );
            } else {
                assert!(
                    kept as f64 >= 0.9 * n as f64,
                    "arm kept outside the thermal view: {kept} of {n}"
                );
            }
        }
    }

    /// The share of `cols` (over rows 34..38 of frames `scored`) that the fused mask keeps, for
    /// a red person at colour columns 6..20 (thermal x = colour x − 6, so colour columns 0–5
    /// are beyond its view) and an arm beyond the view at columns 1..6, rows 32..40 (one square
    /// of the background's checkerboard), painted by `arm(x, background colour)`. Column 0
    /// stays background (the final closing fills it against the image's edge). Scored from
    /// frame 3 at the earliest; a static edge pixel that matches the background codeword is
    /// absorbed into it by Kim's update after a few frames, which a moving person's is not.
    fn kept_beside_an_arm_beyond_the_view(
        cfg: FusionConfig,
        scored: std::ops::RangeInclusive<u32>,
        cols: &[u32],
        arm: impl Fn(u32, [f32; 3]) -> [f32; 3],
    ) -> Vec<f64> {
        let at: Vec<Vec<(u32, u32)>> = (cols.iter())
            .map(|&x| (34..38).map(|y| (x, y)).collect())
            .collect();
        let paint = |x, y, b| ((1..6).contains(&x) && (32..40).contains(&y)).then(|| arm(x, b));
        kept_beside_a_person_at_the_view_edge(cfg, scored, &at, paint)
    }

    /// The red person of [`kept_beside_an_arm_beyond_the_view`] with `paint` (pixel, background
    /// colour → colour, or `None` to leave it) applied beside them: the share of each group of
    /// pixels `at` the fused mask keeps over the scored frames.
    fn kept_beside_a_person_at_the_view_edge(
        cfg: FusionConfig,
        scored: std::ops::RangeInclusive<u32>,
        at: &[Vec<(u32, u32)>],
        paint: impl Fn(u32, u32, [f32; 3]) -> Option<[f32; 3]>,
    ) -> Vec<f64> {
        let mut p = pipeline_with(Method::Fused, cfg);
        let mut rng = Rng::new(6);
        let (mut n, mut k) = (0u32, vec![0u32; at.len()]);
        for f in 0..12 {
            let (mut c, t) = person_at_the_view_edge(&mut rng);
            for y in 0..H {
                for x in (0..W).filter(|x| !(6..20).contains(x) || !(20..60).contains(&y)) {
                    let b = c.get_pixel(x, y).0.map(|v| v as f32);
                    if let Some(v) = paint(x, y, b) {
                        c.put_pixel(x, y, Rgb(v.map(|v| v.round().clamp(0.0, 255.0) as u8)));
                    }
                }
            }
            let out = p
                .process(ColorFrame::Rgb(&c), ThermalFrame::U8(&t))
                .unwrap();
            if scored.contains(&f) {
                n += 1;
                for (kc, group) in k.iter_mut().zip(at) {
                    *kc += group
                        .iter()
                        .map(|&(x, y)| out.mask.get(x, y) as u32)
                        .sum::<u32>();
                }
            }
        }
        (k.iter().zip(at))
            .map(|(&kc, group)| kc as f64 / (n as usize * group.len()) as f64)
            .collect()
    }

    /// Beyond the thermal view colour decides alone, but not far from its own cleaned mask
    /// (`outside_support_px`): single noisy pixels there (columns 0..3, 4 or more from the
    /// person's first column 6; opening erases them from the local mask) stay out by
    /// default and are kept with the rule off (0), while those within the window (column 4,
    /// 2 from the person) are kept either way, and so is the person.
    #[test]
    fn beyond_the_thermal_view_noise_far_from_the_colour_mask_stays_out() {
        assert_eq!(FusionConfig::default().outside_support_px, 3);
        let speckle =
            |x: u32, y: u32| (x < 3 || x == 4) && (22..58).contains(&y) && (x + y) % 3 == 0;
        let group = |xs: std::ops::Range<u32>| -> Vec<(u32, u32)> {
            xs.flat_map(|x| (22..58).map(move |y| (x, y)))
                .filter(|&(x, y)| speckle(x, y))
                .collect()
        };
        let (noise, near) = (group(0..3), group(4..5));
        let body: Vec<(u32, u32)> = (8..18)
            .flat_map(|x| (24..56).map(move |y| (x, y)))
            .collect();
        let mut kept = Vec::new();
        for support in [FusionConfig::default().outside_support_px, 0] {
            let cfg = FusionConfig {
                outside_support_px: support,
                ..FusionConfig::default()
            };
            let paint = |x, y, _| speckle(x, y).then_some([200.0, 40.0, 40.0]);
            let groups = [noise.clone(), body.clone(), near.clone()];
            let k = kept_beside_a_person_at_the_view_edge(cfg, 3..=11, &groups, paint);
            eprintln!(
                "outside_support_px {support}: noise kept {:.3}, body {:.3}, near noise {:.3}",
                k[0], k[1], k[2]
            );
            kept.push(k);
        }
        assert!(kept[0][0] <= 0.05, "default: noise stays out: {kept:?}");
        assert!(
            kept[1][0] >= 0.5,
            "rule off: colour keeps the noise: {kept:?}"
        );
        assert!(
            kept.iter().all(|k| k[1] >= 0.95),
            "the body is kept: {kept:?}"
        );
        // Within the window colour's answer stands.
        assert!(
            kept.iter().all(|k| k[2] >= 0.5),
            "noise near the body: {kept:?}"
        );
    }

    /// A `paint` for [`kept_beside_a_person_at_the_view_edge`]: the person's red where `red`,
    /// else dark clothing (0.35 of the background's brightness, which the per-pixel test calls
    /// shadow) where `dark`.
    fn red_or_dark(
        red: impl Fn(u32, u32) -> bool + Copy,
        dark: impl Fn(u32, u32) -> bool + Copy,
    ) -> impl Fn(u32, u32, [f32; 3]) -> Option<[f32; 3]> + Copy {
        move |x, y, b| {
            if red(x, y) {
                Some([200.0, 40.0, 40.0])
            } else {
                dark(x, y).then(|| b.map(|v| 0.35 * v))
            }
        }
    }

    /// Beyond the thermal view the hull fill takes the colour camera's cleaned mask for a hole
    /// (`hull_outside_holes`): dark clothing there (0.35 of the background's brightness, which
    /// the per-pixel test calls shadow) enclosed by the person along both its rows and its
    /// columns joins; the same colour enclosed along its rows only (a bay, as a shadow beside
    /// the feet) stays out, and with the rule off neither joins.
    #[test]
    fn beyond_the_thermal_view_a_hole_in_the_person_is_filled_from_the_colour_mask() {
        // Columns 2..6, beside the person's column 6: the hole, rows 24..34, framed by red at
        // rows 22..24 and 34..36 and column 1; the bay, rows 44..54, with red at column 1 only.
        let red = |x: u32, y: u32| {
            ((1..6).contains(&x) && ((22..24).contains(&y) || (34..36).contains(&y)))
                || (x == 1 && ((24..34).contains(&y) || (44..54).contains(&y)))
        };
        let dark = |x: u32, y: u32| {
            (2..6).contains(&x) && ((24..34).contains(&y) || (44..54).contains(&y))
        };
        let paint = red_or_dark(red, dark);
        let hole: Vec<(u32, u32)> = (2..6).flat_map(|x| (25..33).map(move |y| (x, y))).collect();
        let bay: Vec<(u32, u32)> = (2..6).flat_map(|x| (45..53).map(move |y| (x, y))).collect();
        let mut kept = Vec::new();
        for holes in [true, false] {
            let cfg = FusionConfig {
                hull_outside_holes: holes,
                ..FusionConfig::default()
            };
            let k = kept_beside_a_person_at_the_view_edge(
                cfg,
                3..=11,
                &[hole.clone(), bay.clone()],
                paint,
            );
            eprintln!(
                "hull_outside_holes {holes}: hole kept {:.3}, bay {:.3}",
                k[0], k[1]
            );
            kept.push(k);
        }
        assert!(FusionConfig::default().hull_outside_holes);
        assert!(kept[0][0] >= 0.9, "the hole joins: {kept:?}");
        assert!(kept[0][1] <= 0.1, "the bay stays out: {kept:?}");
        assert!(
            kept[1].iter().all(|&k| k <= 0.1),
            "rule off: neither joins: {kept:?}"
        );
    }

    /// The same rule over a colour blob that no thermal blob matches (all of it beyond the
    /// view, apart from the person's): a red frame at columns 1..6, rows 2..16, around dark
    /// clothing (0.35 of the background's brightness) at columns 2..5, rows 4..14, fills; the
    /// same clothing between red columns 1 and 5 only, rows 62..70 (a bay), does not, and with
    /// the rule off neither does, and nothing beside the blob joins. (The local mask's closing
    /// takes column 0 into the blob against the image's edge, so its box starts at 0 here;
    /// the box's grid offsets are tested on their own in `blobs`.)
    #[test]
    fn beyond_the_thermal_view_a_hole_in_a_colour_only_blob_is_filled() {
        let red = |x: u32, y: u32| {
            ((1..6).contains(&x) && ((2..4).contains(&y) || (14..16).contains(&y)))
                || ((x == 1 || x == 5) && ((4..14).contains(&y) || (62..70).contains(&y)))
        };
        let dark =
            |x: u32, y: u32| (2..5).contains(&x) && ((4..14).contains(&y) || (62..70).contains(&y));
        let paint = red_or_dark(red, dark);
        let hole: Vec<(u32, u32)> = (2..5).flat_map(|x| (5..13).map(move |y| (x, y))).collect();
        let bay: Vec<(u32, u32)> = (2..5).flat_map(|x| (63..69).map(move |y| (x, y))).collect();
        // The frame's top rows and right column, and the background just right of it.
        let frame: Vec<(u32, u32)> = ((1..6).flat_map(|x| (2..4).map(move |y| (x, y))))
            .chain((4..14).map(|y| (5, y)))
            .collect();
        let beside: Vec<(u32, u32)> = (6..9).flat_map(|x| (2..16).map(move |y| (x, y))).collect();
        let mut kept = Vec::new();
        for holes in [true, false] {
            let cfg = FusionConfig {
                hull_outside_holes: holes,
                ..FusionConfig::default()
            };
            let groups = [hole.clone(), bay.clone(), frame.clone(), beside.clone()];
            let k = kept_beside_a_person_at_the_view_edge(cfg, 3..=11, &groups, paint);
            eprintln!(
                "hull_outside_holes {holes}: hole kept {:.3}, bay {:.3}, red frame {:.3}, \
                 beside it {:.3}",
                k[0], k[1], k[2], k[3]
            );
            kept.push(k);
        }
        assert!(
            kept.iter().all(|k| k[2] >= 0.9 && k[3] <= 0.05),
            "the red frame, and nothing beside it: {kept:?}"
        );
        assert!(kept[0][0] >= 0.9, "the hole joins: {kept:?}");
        assert!(kept[0][1] <= 0.1, "the bay stays out: {kept:?}");
        assert!(
            kept[1][..2].iter().all(|&k| k <= 0.1),
            "rule off: neither joins: {kept:?}"
        );
    }

    /// The background's colour `b` moved by `by` at right angles to it (the background's
    /// colours are (v, v, v + 20)).
    fn moved(b: [f32; 3], by: f32) -> [f32; 3] {
        let dir = [-1.0f32, 1.0, 0.0];
        std::array::from_fn(|j| b[j] + by * dir[j] / 2f32.sqrt())
    }

    /// Beyond the thermal camera's view the boundary rule decides too: unbiased
    /// (`edge_outside_join_ratio = 1`), a low-contrast arm's edge column 70 % covered (a colour
    /// the codebook's threshold calls background) joins, one 30 % covered does not; with the
    /// rule off (`edge_min_contrast = 0`) colour alone keeps none of the 70 % column.
    #[test]
    fn beyond_the_thermal_view_boundary_pixels_go_to_the_nearer_colour() {
        // The arm 2..6, its edge column 1. The arm's colour is the background's moved by 16 at
        // right angles to it (colour distortion 16 against ε = 12), the edge column's by 0.7
        // or 0.3 of that (11.2 and 4.8). Frames 3..=8: here the 70 % column is absorbed
        // into the codeword after frame 8.
        let mut kept = Vec::new();
        for (contrast, cover) in [(12.0, 0.7f32), (12.0, 0.3), (0.0, 0.7)] {
            let cfg = FusionConfig {
                edge_min_contrast: contrast,
                edge_outside_join_ratio: 1.0,
                ..FusionConfig::default()
            };
            let share = |x: u32| if x == 1 { cover } else { 1.0 };
            let arm = |x: u32, b: [f32; 3]| moved(b, 16.0 * share(x));
            kept.push(kept_beside_an_arm_beyond_the_view(cfg, 3..=8, &[1], arm)[0]);
        }
        eprintln!("edge column kept (70 %, 30 %, 70 % with the rule off): {kept:?}");
        assert!(kept[0] >= 0.9, "70 % column: {kept:?}");
        assert!(kept[1] <= 0.1, "30 % column: {kept:?}");
        assert!(kept[2] <= 0.1, "colour alone: {kept:?}");
    }

    /// Inside the thermal view the boundary rule stays unbiased whatever
    /// `edge_outside_join_ratio` says: a warm, low-contrast person's edge column 40 % covered
    /// (nearer the background than the person, and warm, so the rule decides it) stays out with
    /// the default ratio and with a large one.
    #[test]
    fn inside_the_thermal_view_the_boundary_rule_stays_unbiased() {
        // The body is the background moved by 20 at right angles to it (colour distortion 20
        // against ε = 12), the edge column by 0.4 of that (8.0: colour calls it background;
        // 12.0 from the body, so the biased rule would take it with 4 to spare).
        for ratio in [2.0, 8.0] {
            let cfg = FusionConfig {
                edge_outside_join_ratio: ratio,
                ..FusionConfig::default()
            };
            let paint = |c: &mut RgbImage, t: &mut GrayImage, x0: u32| {
                for y in 12..60 {
                    for x in x0 - 1..x0 + 12 {
                        let b = c.get_pixel(x, y).0.map(|v| v as f32);
                        let by = if x < x0 { 0.4 * 20.0 } else { 20.0 };
                        let m = moved(b, by);
                        c.put_pixel(x, y, Rgb(m.map(|v| v.round().clamp(0.0, 255.0) as u8)));
                        t.put_pixel(x, y, Luma([120]));
                    }
                }
            };
            let kept = kept_beside_a_walking_person(cfg, 30, paint, &[-1, 6]);
            let (k, b) = (kept[0], kept[1]);
            eprintln!("inside the view, ratio {ratio}: 40 % column kept {k:.3}, body {b:.3}");
            assert!(b >= 0.9, "the body is found: {b}");
            // About a tenth stays, where noise takes the column over ε; biased, 0.86 and 1.0.
            assert!(k <= 0.3, "ratio {ratio}: the 40 % column stays out: {k}");
        }
    }

    /// A person walking right 2 px a frame from colour column `start` over 12 frames, painted
    /// into each frame pair by `paint(colour, thermal, x0)` at their left column `x0` (the
    /// thermal view coincides): the share of rows 16..56 of frames 5..12 that the fused mask
    /// keeps at each column `x0 + dx` of `at`.
    fn kept_beside_a_walking_person(
        cfg: FusionConfig,
        start: u32,
        paint: impl Fn(&mut RgbImage, &mut GrayImage, u32),
        at: &[i32],
    ) -> Vec<f64> {
        let mut p = pipeline_with(Method::Fused, cfg);
        let mut rng = Rng::new(8);
        let (mut kept, mut rows) = (vec![0u32; at.len()], 0u32);
        for f in 0..12u32 {
            let (mut c, mut t) = background(&mut rng);
            let x0 = start + 2 * f;
            paint(&mut c, &mut t, x0);
            let out = p
                .process(ColorFrame::Rgb(&c), ThermalFrame::U8(&t))
                .unwrap();
            if f >= 5 {
                for y in 16..56 {
                    rows += 1;
                    for (k, &dx) in kept.iter_mut().zip(at) {
                        *k += out.mask.get((x0 as i32 + dx) as u32, y) as u32;
                    }
                }
            }
        }
        kept.iter().map(|&k| k as f64 / rows as f64).collect()
    }

    /// Beyond the thermal view a boundary pixel joins from a third's share of person
    /// (`edge_outside_join_ratio = 2`, the default): the arm's edge column 40 % covered, nearer
    /// the background than the person, joins with the bias and stays out without it (1); one
    /// 20 % covered stays out with it.
    #[test]
    fn beyond_the_thermal_view_a_boundary_pixel_joins_from_a_third_share_of_person() {
        // As the nearer-colour test, with the arm moved by 24: the edge column by 0.4 of that
        // (colour distortion 9.6 against ε = 12; 14.4 from the arm: 4.8 from where each ratio
        // decides) or 0.2.
        let mut kept = Vec::new();
        for (ratio, cover) in [(2.0, 0.4f32), (1.0, 0.4), (2.0, 0.2)] {
            let cfg = FusionConfig {
                edge_outside_join_ratio: ratio,
                ..FusionConfig::default()
            };
            let share = |x: u32| if x == 1 { cover } else { 1.0 };
            let arm = |x: u32, b: [f32; 3]| moved(b, 24.0 * share(x));
            kept.push(kept_beside_an_arm_beyond_the_view(cfg, 3..=8, &[1], arm)[0]);
        }
        eprintln!("edge column kept (40 % biased, 40 % unbiased, 20 % biased): {kept:?}");
        assert!(kept[0] >= 0.9, "40 % column, biased: {kept:?}");
        assert!(kept[1] <= 0.1, "40 % column, unbiased: {kept:?}");
        assert!(kept[2] <= 0.1, "20 % column, biased: {kept:?}");
    }

    /// A shaded silhouette: the arm's edge column is 70 % covered by the arm's colour darkened
    /// to 0.6 (a rounded body's rim), which the codebook calls background. Compared with the
    /// interior's colour shaded down to `edge_min_shade` = 0.5 it joins; compared with that
    /// colour as it is (1) it is nearer the background (squared distances 108 apart, noise
    /// aside).
    #[test]
    fn a_shaded_edge_pixel_goes_to_the_person_when_their_colour_is_shaded() {
        // The arm 2..6, its edge column 1; the arm's colour is the background's moved by 26 at
        // right angles to it, the edge pixel 0.7 · 0.6 of the arm's plus 0.3 of the
        // background's (colour distortion 0.42 · 26 = 10.9 against ε = 12).
        let arm = |x: u32, b: [f32; 3]| {
            let a = moved(b, 26.0);
            if x == 1 {
                std::array::from_fn(|j| 0.7 * 0.6 * a[j] + 0.3 * b[j])
            } else {
                a
            }
        };
        let mut kept = Vec::new();
        for shade in [0.5, 1.0] {
            let cfg = FusionConfig {
                edge_min_shade: shade,
                // Unbiased, as inside the view: the bias beyond it takes the pixel unshaded too.
                edge_outside_join_ratio: 1.0,
                ..FusionConfig::default()
            };
            kept.push(kept_beside_an_arm_beyond_the_view(cfg, 3..=11, &[1], arm)[0]);
        }
        eprintln!("shaded edge column kept (edge_min_shade 0.5, 1): {kept:?}");
        assert!(kept[0] >= 0.9, "shaded: {kept:?}");
        assert!(kept[1] <= 0.25, "unshaded comparison: {kept:?}");
    }

    /// A two-pixel rim beyond the thermal view: the arm's column 2 is its colour shaded to 0.6,
    /// column 1 that blended 70 % over the background, both of which the codebook calls
    /// background. The boundary rule's first pass takes column 2; column 1 is beside the mask
    /// only after it, so it joins only with `edge_outside_passes` ≥ 1.
    #[test]
    fn beyond_the_thermal_view_the_boundary_rule_takes_a_two_pixel_rim() {
        // The arm 3..6 is the background moved by 18 at right angles to it (colour distortion
        // 18 against ε = 12), column 2 is 0.6 of the arm's colour (10.8), column 1 0.7 · 0.6
        // of it plus 0.3 of the background's (7.6).
        let arm = |x: u32, b: [f32; 3]| {
            let a = moved(b, 18.0);
            match x {
                1 => std::array::from_fn(|j| 0.7 * 0.6 * a[j] + 0.3 * b[j]),
                2 => a.map(|v| 0.6 * v),
                _ => a,
            }
        };
        let mut kept = Vec::new();
        for passes in [1, 0] {
            let cfg = FusionConfig {
                edge_outside_passes: passes,
                ..FusionConfig::default()
            };
            let k = kept_beside_an_arm_beyond_the_view(cfg, 3..=8, &[1, 2], arm);
            kept.push((k[0], k[1]));
        }
        eprintln!("rim columns 1, 2 kept (one more pass, none): {kept:?}");
        assert!(kept[0].0 >= 0.9 && kept[0].1 >= 0.9, "{kept:?}");
        assert!(kept[1].1 >= 0.9, "the first pass takes column 2: {kept:?}");
        assert!(kept[1].0 <= 0.1, "column 1 needs the second pass: {kept:?}");
    }

    /// The link rule beyond the thermal view (`outside_link_shadow_ratio`): a deep cast shadow
    /// (0.1 of the background's brightness, below the codebook's shadow floor of 0.2, so colour
    /// calls it foreground) runs from under the person, inside the view, to beyond it, where
    /// colour alone decides; inside the view the AND removes it, which cuts its far part off
    /// from the person. That part leaves the mask; a dark arm beyond the view as dark as the
    /// shadow but joined to the body stays, its hand too, which is farther from the body than
    /// the region's growth steps reach. With the rule off (1) colour keeps both.
    #[test]
    fn beyond_the_thermal_view_a_shadow_cut_off_from_its_person_is_dropped() {
        // The shadow: rows 60..68 under the person (columns 6..14, inside the view), and
        // columns 0..6 (beyond it) from row 62, so that no pixel of it there touches the body.
        // The arm leaves the body (column 6) at rows 32..36 and hangs down columns 1..3 to row
        // 43, then, stepping one pixel right through a corner only (8-connected, not
        // 4-connected), columns 3..5 to row 57, four rows above the shadow beyond the view.
        let shadow = |x: u32, y: u32| (60..68).contains(&y) && (x < 14) && (x >= 6 || y >= 62);
        let arm = |x: u32, y: u32| {
            (1..6).contains(&x) && (32..36).contains(&y)
                || (1..3).contains(&x) && (36..44).contains(&y)
                || (3..5).contains(&x) && (44..58).contains(&y)
        };
        let paint = |x, y, b: [f32; 3]| (shadow(x, y) || arm(x, y)).then(|| b.map(|v| 0.1 * v));
        let at = [
            (0..6).flat_map(|x| (63..67).map(move |y| (x, y))).collect(),
            (3..5).flat_map(|x| (48..56).map(move |y| (x, y))).collect(),
        ];
        let mut kept = Vec::new();
        for ratio in [0.05, 1.0] {
            let cfg = FusionConfig {
                outside_link_shadow_ratio: ratio,
                // The arm's chain is 2 px wide, narrower than the colour mask's opening, and up
                // to 5 px from what that mask keeps: the support rule would cut the chain
                // (`beyond_the_thermal_view_noise_far_from_the_colour_mask_stays_out` tests
                // that rule). This one tests the link rule alone.
                outside_support_px: 0,
                ..FusionConfig::default()
            };
            let k = kept_beside_a_person_at_the_view_edge(cfg, 3..=11, &at, paint);
            kept.push((k[0], k[1]));
        }
        eprintln!("shadow, dark arm beyond the view kept (rule on, off): {kept:?}");
        assert!(kept[0].0 <= 0.05, "the cut-off shadow leaves: {kept:?}");
        assert!(kept[0].1 >= 0.9, "the dark arm stays: {kept:?}");
        assert!(kept[1].0 >= 0.9, "colour alone keeps the shadow: {kept:?}");
        assert!(kept[1].1 >= 0.9, "and the arm: {kept:?}");
    }

    /// A person the colour camera sees beyond the thermal camera's view has no thermal blob to
    /// be registered with: colour decides alone there too (a shadow-like blob excepted), while
    /// a colour-only blob inside the thermal view (a highlight, no heat) stays out. The
    /// privacy evidence takes the blob beyond the view whole, shadow or not (thermal cannot
    /// rule it out there), and leaves out the highlight, which thermal does rule out.
    #[test]
    fn a_colour_blob_beyond_the_thermal_view_is_kept_without_a_thermal_partner() {
        // Thermal x = colour x − 6 (the registered person sets the disparity): colour columns
        // 0–5 are beyond the thermal view.
        for with_shadow in [false, true] {
            let mut p = pipeline(Method::Fused);
            let mut rng = Rng::new(3);
            let (mut n, mut kept, mut highlight) = (0, 0, 0);
            let (mut hidden, mut highlight_hidden) = (0, 0);
            for f in 0..12 {
                let (mut c, mut t) = background(&mut rng);
                for y in 20..60 {
                    for x in 40..52 {
                        c.put_pixel(x, y, Rgb([200, 40, 40]));
                        t.put_pixel(x - 6, y, Luma([120]));
                    }
                    for x in 0..5 {
                        let v = c.get_pixel(x, y).0;
                        let shadow = v.map(|v| (v as f32 * 0.35) as u8);
                        c.put_pixel(x, y, Rgb(if with_shadow { shadow } else { [40, 200, 40] }));
                    }
                }
                for y in 10..30 {
                    for x in 70..80 {
                        c.put_pixel(x, y, Rgb([250, 250, 250]));
                    }
                }
                let out = p
                    .process(ColorFrame::Rgb(&c), ThermalFrame::U8(&t))
                    .unwrap();
                if f < 3 {
                    continue;
                }
                let evidence = out.privacy_evidence();
                let hides = |x: u32, y: u32| evidence.get_pixel(x, y).0[0] != 0;
                for y in 20..60 {
                    for x in 0..5 {
                        n += 1;
                        kept += out.mask.get(x, y) as u32;
                        hidden += hides(x, y) as u32;
                    }
                }
                for (x, y) in (10..30).flat_map(|y| (70..80).map(move |x| (x, y))) {
                    highlight += out.mask.get(x, y) as u32;
                    highlight_hidden += hides(x, y) as u32;
                }
            }
            assert!(
                hidden as f64 >= 0.9 * n as f64 && highlight_hidden == 0,
                "privacy evidence: {hidden} of {n} beyond the view, {highlight_hidden} of the highlight"
            );
            assert_eq!(
                highlight, 0,
                "the colour-only highlight in the thermal view"
            );
            if with_shadow {
                assert_eq!(
                    kept, 0,
                    "{kept} of {n} shadow pixels kept beyond the thermal view"
                );
            } else {
                assert!(
                    kept as f64 >= 0.9 * n as f64,
                    "person beyond the thermal view kept: {kept} of {n}"
                );
            }
        }
    }

    /// The memory's limit in a run: with a rig whose thermal camera sees colour column x at
    /// x - 40 (colour columns 0-39 lie beyond its view, most of them away from the image's
    /// border, so the colour track keeps its velocity), a person 6 px wide (red top, dark
    /// trousers that colour alone calls shadow) walks left at 6 px a frame, from wholly in
    /// the view to wholly beyond it in one step. The trousers stay fused beyond the view for
    /// exactly `outside_memory_frames` frames (the carried silhouette ages each frame), then
    /// leave; with 0 they are never fused there.
    #[test]
    fn the_silhouette_memory_lasts_its_frames_beyond_the_view() {
        use crate::calib::{Calibration, CalibrationQuality, DisparityRange};
        let calib = Calibration {
            color_size: [W, H],
            thermal_size: [W, H],
            rectified_size: [W, H],
            fundamental: nalgebra::Matrix3::zeros(),
            h_color: Homography::identity(),
            h_thermal: Homography::identity(),
            disparity: DisparityRange {
                min: -50.0,
                max: -30.0,
            },
            distortion: Pair::new(None, None),
            quality: CalibrationQuality::default(),
            warp: None,
        };
        let run = |frames: u32| {
            let cfg = FusionConfig {
                outside_memory_frames: frames,
                ..FusionConfig::default()
            };
            let geometry = RigGeometry::calibrated(&calib).unwrap();
            let mut p = try_pipeline_on(Method::Fused, cfg, geometry).unwrap();
            let mut rng = Rng::new(13);
            // Frames whose trousers lie wholly beyond the view, and whether most are fused.
            let mut fused = Vec::new();
            for f in 0..30u32 {
                let x0 = 64u32.saturating_sub(6 * f);
                let (mut c, mut t) = background(&mut rng);
                paint_walker(&mut c, &mut t, x0, 40);
                let out = p
                    .process(ColorFrame::Rgb(&c), ThermalFrame::U8(&t))
                    .unwrap();
                if x0 + 6 <= 40 && x0 >= 4 {
                    let k = (42..60)
                        .flat_map(|y| (x0..x0 + 6).map(move |x| (x, y)))
                        .filter(|&(x, y)| out.mask.get(x, y))
                        .count();
                    fused.push(k >= 54);
                }
            }
            fused
        };
        for frames in [0, 1, 3, 5] {
            let fused = run(frames);
            eprintln!("memory {frames}: frames beyond the view with the trousers fused {fused:?}");
            // Six frames wholly beyond the view (x0 = 34, 28, ..., 4): the first `frames` of
            // them fused, the rest not.
            let want: Vec<bool> = (0..6).map(|k| k < frames).collect();
            assert_eq!(fused, want, "memory {frames}");
        }
    }

    /// The memory's ages: a pixel carried one frame is one frame old, and one as old as the
    /// limit is not carried; only pixels `joins` takes and `out` lacks join, in the window.
    #[test]
    fn the_silhouette_memory_ages_each_carried_pixel_and_ends_at_its_limit() {
        let (w, h) = (8u32, 6u32);
        let mut memory = vec![NOT_FUSED; (w * h) as usize];
        memory[(2 * w + 1) as usize] = 0;
        memory[(2 * w + 2) as usize] = 2;
        memory[(2 * w + 3) as usize] = 3;
        memory[(4 * w + 1) as usize] = 0;
        let mut out = Mask::new(w, h);
        out.set(3, 4, true);
        let mut next = vec![0u8; (w * h) as usize];
        // Moving right by 2; (5, 4) refused by `joins`, though its source (3, 4) is young;
        // the limit 3.
        memory[(4 * w + 3) as usize] = 1;
        let joins = |x: u32, y: u32| (x, y) != (5, 4);
        carry_memory(
            &memory,
            [0, 0, 7, 5],
            [2, 0],
            3,
            joins,
            (&mut out, &mut next),
        );
        let on: Vec<(u32, u32)> = (0..h)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .filter(|&(x, y)| out.get(x, y))
            .collect();
        // (3, 2) from age 0, (4, 2) from age 2; not (5, 2) (its source is at the limit);
        // (3, 4) was already in `out`, so its age stays 0; (5, 4) was refused.
        assert_eq!(on, vec![(3, 2), (4, 2), (3, 4)]);
        assert_eq!(
            (next[(2 * w + 3) as usize], next[(2 * w + 4) as usize]),
            (1, 3)
        );
        assert_eq!(
            (next[(4 * w + 3) as usize], next[(4 * w + 5) as usize]),
            (0, 0)
        );
        // The window clips: nothing lands outside it.
        let mut out = Mask::new(w, h);
        carry_memory(
            &memory,
            [4, 0, 7, 5],
            [2, 0],
            3,
            |_, _| true,
            (&mut out, &mut next),
        );
        assert!(!out.get(3, 2) && out.get(4, 2));
        // Ages are bytes with one value kept for "not fused": a longer memory is refused.
        let cfg = |frames| FusionConfig {
            outside_memory_frames: frames,
            ..FusionConfig::default()
        };
        assert!(cfg(MAX_MEMORY_FRAMES).validate().is_ok());
        let e = cfg(MAX_MEMORY_FRAMES + 1)
            .validate()
            .unwrap_err()
            .to_string();
        assert!(e.contains("fusion.outside_memory_frames"), "{e}");
    }

    /// The privacy support is the thermal camera's cleaned mask over an object's region, not
    /// the raw per-pixel test: single warm pixels beside a person (which the opening removes)
    /// stay out of the privacy evidence, while the person's warm legs, which colour does not
    /// see (the floor's colour), are in it.
    #[test]
    fn privacy_support_is_the_cleaned_thermal_mask_over_the_region() {
        let mut p = pipeline(Method::Fused);
        let mut rng = Rng::new(5);
        let specks = [(31u32, 30u32), (31, 44), (49, 36)];
        let (mut legs, mut n, mut specks_hidden, mut specks_warm) = (0, 0, 0, 0);
        let mut legs_in_mask = 0;
        for f in 0..12 {
            let (mut c, mut t) = background(&mut rng);
            for y in 20..60 {
                for x in 40..52 {
                    if y < 48 {
                        c.put_pixel(x, y, Rgb([200, 40, 40]));
                    }
                    t.put_pixel(x - 6, y, Luma([120]));
                }
            }
            for &(tx, ty) in &specks {
                t.put_pixel(tx, ty, Luma([120]));
            }
            let out = p
                .process(ColorFrame::Rgb(&c), ThermalFrame::U8(&t))
                .unwrap();
            if f < 3 {
                continue;
            }
            let evidence = out.privacy_evidence();
            let hides = |x: u32, y: u32| evidence.get_pixel(x, y).0[0] != 0;
            for y in 49..59 {
                for x in 41..51 {
                    n += 1;
                    legs += hides(x, y) as u32;
                    legs_in_mask += out.mask.get(x, y) as u32;
                }
            }
            for &(tx, ty) in &specks {
                specks_hidden += hides(tx + 6, ty) as u32;
                specks_warm += !out.thermal.get(tx, ty) as u32;
            }
        }
        // The specks are warm in the frame and gone from the cleaned mask.
        assert_eq!(specks_warm, 27, "specks the thermal mask does not hold");
        assert_eq!(specks_hidden, 0, "specks in the privacy evidence");
        assert!(legs as f64 >= 0.9 * n as f64, "legs hidden: {legs} of {n}");
        // The fused mask does not hold them: the support does.
        assert!(
            (legs_in_mask as f64) < 0.5 * n as f64,
            "legs in the mask: {legs_in_mask} of {n}"
        );
    }

    /// With the privacy support off, the support stays empty and nothing else changes.
    #[test]
    fn privacy_support_off_leaves_the_rest_unchanged() {
        let (mut on, mut off) = (pipeline(Method::Fused), pipeline(Method::Fused));
        off.set_privacy_support(false);
        let mut rng = Rng::new(9);
        let mut support = 0;
        for f in 0..10 {
            let (c, t, _, _) = frame(&mut rng, 20 + 2 * f, -3);
            let a = on
                .process(ColorFrame::Rgb(&c), ThermalFrame::U8(&t))
                .unwrap();
            let b = off
                .process(ColorFrame::Rgb(&c), ThermalFrame::U8(&t))
                .unwrap();
            support += a.privacy_support.count_foreground();
            assert_eq!(b.privacy_support.count_foreground(), 0, "frame {f}");
            assert_eq!(b.privacy_evidence(), *b.mask.as_gray(), "frame {f}");
            assert_eq!((a.mask, a.color, a.thermal), (b.mask, b.color, b.thermal));
            assert_eq!(a.objects, b.objects, "frame {f}");
        }
        assert!(support > 0, "the support is filled when on");
    }

    /// The thermal ring: a body's shaded outer column (the background's hue, a fifth darker,
    /// which the codebook calls background) joins where thermal sees the body, while the
    /// thermal halo over the unchanged background on the other side stays out. (Warm columns on
    /// both sides in thermal, so that Algorithm 1 registers the body exactly.)
    #[test]
    fn a_shaded_silhouette_edge_joins_where_thermal_sees_it_but_the_halo_does_not() {
        let kept = |ring_px: u32| {
            let cfg = FusionConfig {
                ring_px,
                ..FusionConfig::default()
            };
            let mut p = pipeline_with(Method::Fused, cfg);
            let mut rng = Rng::new(11);
            let (mut n, mut shaded, mut halo) = (0, 0, 0);
            for f in 0..12u32 {
                let (mut c, mut t) = background(&mut rng);
                let x0 = 20 + 2 * f;
                let d = -3i32;
                for y in 20..60 {
                    for x in x0..x0 + 12 {
                        c.put_pixel(x, y, Rgb([200, 40, 40]));
                        t.put_pixel((x as i32 + d) as u32, y, Luma([120]));
                    }
                    let v = Rgb(c.get_pixel(x0 - 1, y).0.map(|v| (v as f32 * 0.8) as u8));
                    c.put_pixel(x0 - 1, y, v);
                    for x in [x0 - 1, x0 + 12] {
                        t.put_pixel((x as i32 + d) as u32, y, Luma([90]));
                    }
                }
                let out = p
                    .process(ColorFrame::Rgb(&c), ThermalFrame::U8(&t))
                    .unwrap();
                if f < 4 {
                    continue;
                }
                for y in 22..58 {
                    n += 1;
                    shaded += out.mask.get(x0 - 1, y) as u32;
                    halo += out.mask.get(x0 + 12, y) as u32;
                }
            }
            (shaded as f64 / n as f64, halo as f64 / n as f64)
        };
        let (shaded_on, halo_on) = kept(FusionConfig::default().ring_px);
        let (shaded_off, halo_off) = kept(0);
        assert!(
            shaded_on > 0.9,
            "with the ring {shaded_on} of the shaded column kept"
        );
        assert!(shaded_off < 0.2, "without it {shaded_off} kept");
        assert!(
            halo_on < 0.05 && halo_off < 0.05,
            "the halo column kept: {halo_on} with the ring, {halo_off} without"
        );
    }

    /// The shadow rule: a cast shadow beside the body (the background's colour, darker) that
    /// thermal reaches only through the blur of the body's edge leaves the mask, while dark
    /// trousers of the same shadow-like colour, as warm as the person, stay. (Shadow and blur
    /// on both sides, so that Algorithm 1's run centres register the body exactly.)
    #[test]
    fn cool_shadow_beside_the_body_leaves_but_dark_warm_clothing_stays() {
        let kept = |warmth: f64| {
            let cfg = FusionConfig {
                shadow_min_warmth: warmth,
                ..FusionConfig::default()
            };
            let mut p = pipeline_with(Method::Fused, cfg);
            let mut rng = Rng::new(9);
            let (mut shadow, mut shadow_kept, mut legs, mut legs_kept) = (0, 0, 0, 0);
            for f in 0..12u32 {
                let (mut c, mut t) = background(&mut rng);
                let x0 = 20 + 2 * f;
                let d = -3i32;
                let dark = |c: &RgbImage, x: u32, y: u32| Rgb(c.get_pixel(x, y).0.map(|v| v / 4));
                for y in 20..60 {
                    for x in x0..x0 + 12 {
                        // Red shirt above, trousers the background's colour at a quarter.
                        let v = if y < 40 {
                            Rgb([200, 40, 40])
                        } else {
                            dark(&c, x, y)
                        };
                        c.put_pixel(x, y, v);
                        t.put_pixel((x as i32 + d) as u32, y, Luma([120]));
                    }
                    for x in [x0 - 1, x0 + 12] {
                        let v = dark(&c, x, y);
                        c.put_pixel(x, y, v);
                        // The body's thermal edge, blurred one pixel into the shadow: about
                        // 5 σ, a seventh of the body's z.
                        t.put_pixel((x as i32 + d) as u32, y, Luma([68]));
                    }
                }
                let out = p
                    .process(ColorFrame::Rgb(&c), ThermalFrame::U8(&t))
                    .unwrap();
                if f < 4 {
                    continue;
                }
                for y in 20..60 {
                    for x in [x0 - 1, x0 + 12] {
                        shadow += 1;
                        shadow_kept += out.mask.get(x, y) as u32;
                    }
                }
                for y in 40..60 {
                    for x in x0 + 1..x0 + 11 {
                        legs += 1;
                        legs_kept += out.mask.get(x, y) as u32;
                    }
                }
            }
            (
                shadow_kept as f64 / shadow as f64,
                legs_kept as f64 / legs as f64,
            )
        };
        let (shadow_on, legs_on) = kept(FusionConfig::default().shadow_min_warmth);
        let (shadow_off, legs_off) = kept(0.0);
        assert!(
            shadow_on < 0.05,
            "with the rule {shadow_on} of the warm shadow column kept"
        );
        assert!(
            shadow_off > 0.5,
            "without it {shadow_off}: the test must reach the rule"
        );
        assert!(
            legs_on > 0.9 && legs_off > 0.9,
            "dark warm trousers: {legs_on}, {legs_off}"
        );
    }

    /// Columns of the warm chair of the two chair tests, in the thermal image (rows 40..60).
    const CHAIR: std::ops::Range<u32> = 64..78;

    fn paint_chair(t: &mut GrayImage) {
        for y in 40..60 {
            for x in CHAIR {
                t.put_pixel(x, y, Luma([90]));
            }
        }
    }

    /// The chair's pixels in the colour view (thermal x + 2, as the person's disparity).
    fn chair_in_color() -> impl Iterator<Item = (u32, u32)> {
        (40..60).flat_map(|y| CHAIR.map(move |x| (x + 2, y)))
    }

    /// The camouflage rule keeps a person colour cannot see, but not the residual heat of a
    /// chair their thermal blob merges with as they pass it: the chair is cooler than the
    /// pixels colour confirms (the head), so `camouflage_min_warmth` keeps it out.
    #[test]
    fn camouflage_keeps_the_person_but_not_the_warm_chair_they_pass() {
        let mut chair_kept = Vec::new();
        for warmth in [0.0, 0.7] {
            let cfg = FusionConfig {
                camouflage_min_warmth: warmth,
                ..FusionConfig::default()
            };
            let mut p = pipeline_with(Method::Fused, cfg);
            let mut rng = Rng::new(4);
            let (mut counts, mut chair_fg, mut merged) = (Counts::default(), 0, 0);
            for f in 0..19u32 {
                let (mut c, mut t) = background(&mut rng);
                let mut gt = GrayImage::new(W, H);
                paint_chair(&mut t);
                let x0 = 10 + 3 * f;
                person(
                    &mut c,
                    &mut t,
                    &mut gt,
                    x0 as i32,
                    -2,
                    12..60,
                    [200, 40, 40],
                    true,
                );
                let out = p
                    .process(ColorFrame::Rgb(&c), ThermalFrame::U8(&t))
                    .unwrap();
                if f < 6 {
                    continue;
                }
                counts += Counts::of(out.mask.as_gray(), &gt).unwrap();
                let m = out.mask.as_gray();
                let n = chair_in_color()
                    .filter(|&(x, y)| gt.get_pixel(x, y).0[0] == 0 && m.get_pixel(x, y).0[0] > 0)
                    .count();
                chair_fg += n;
                merged += (x0 + 10 >= CHAIR.start) as u32;
            }
            assert!(
                merged >= 4,
                "the person must pass the chair ({merged} frames)"
            );
            let s = counts.scores();
            eprintln!(
                "warmth {warmth}: recall {:.3}, chair pixels kept {chair_fg}",
                s.recall
            );
            assert!(
                s.recall >= 0.95,
                "warmth {warmth}: camouflaged person keeps {:.3} of their pixels",
                s.recall
            );
            chair_kept.push(chair_fg);
        }
        assert!(
            chair_kept[0] > 100,
            "without the warmth test the chair joins: {chair_kept:?}"
        );
        // What is left are single pixels where the thermal model's σ came out small.
        assert!(
            chair_kept[1] * 10 <= chair_kept[0],
            "chair pixels kept without and with the warmth test: {chair_kept:?}"
        );
    }

    /// Recall from frame 8 on of a person colour never sees (three pixels of colour noise on
    /// the head aside), walking one pixel a frame, warmer at the head (160) than the body
    /// (120); and the pixels kept of a chair on their path (columns 56..68, reached from frame
    /// 24 on) that has been as warm as they are from the start.
    fn slow_camouflaged_walker(cfg: FusionConfig) -> (f64, usize) {
        slow_camouflaged_walker_pausing(cfg, 0..0).0
    }

    /// [`slow_camouflaged_walker`] with the walker standing still over frames `pause` (the
    /// walk lasts that much longer); also the recall over the pause's last ten frames.
    fn slow_camouflaged_walker_pausing(
        cfg: FusionConfig,
        pause: std::ops::Range<u32>,
    ) -> ((f64, usize), f64) {
        let mut p = pipeline_with(Method::Fused, cfg);
        let mut rng = Rng::new(9);
        let (mut counts, mut chair_fg) = (Counts::default(), 0);
        let mut late_pause = Counts::default();
        let paused = |f: u32| f.min(pause.end).saturating_sub(pause.start);
        for f in 0..36 + pause.len() as u32 {
            let (mut c, mut t) = background(&mut rng);
            let mut gt = GrayImage::new(W, H);
            for y in 40..60 {
                for x in 56..68 {
                    t.put_pixel(x, y, Luma([120]));
                }
            }
            let x0 = 20 + f - paused(f);
            for y in 12..60 {
                for x in x0..x0 + 12 {
                    gt.put_pixel(x, y, Luma([255]));
                    t.put_pixel(x, y, Luma([if y < 20 { 160 } else { 120 }]));
                }
            }
            // The noise only while walking: a pause then has nothing colour confirms.
            for k in (0..3).filter(|_| !pause.contains(&f)) {
                c.put_pixel(x0 + 4 + k, 15, Rgb([200, 40, 40]));
            }
            let out = p
                .process(ColorFrame::Rgb(&c), ThermalFrame::U8(&t))
                .unwrap();
            if pause.end >= 10 && (pause.end - 10..pause.end).contains(&f) {
                late_pause += Counts::of(out.mask.as_gray(), &gt).unwrap();
            }
            if f >= 8 {
                counts += Counts::of(out.mask.as_gray(), &gt).unwrap();
                let m = out.mask.as_gray();
                chair_fg += (40..60)
                    .flat_map(|y| (56..68).map(move |x| (x, y)))
                    .filter(|&(x, y)| gt.get_pixel(x, y).0[0] == 0 && m.get_pixel(x, y).0[0] > 0)
                    .count();
            }
        }
        (
            (counts.scores().recall, chair_fg),
            late_pause.scores().recall,
        )
    }

    /// The camouflage rule trusts a slow walker after a quarter of their width, measures their
    /// warmth on their own thermal pixels when colour confirms too few (not on three hot pixels
    /// of noise), and leaves out a chair beside them that has been warm for far longer.
    #[test]
    fn a_slow_walker_colour_never_sees_is_kept_and_an_old_warm_chair_is_not() {
        let (recall, chair) = slow_camouflaged_walker(FusionConfig::default());
        let old_travel = FusionConfig {
            camouflage_min_travel: 1.0,
            ..FusionConfig::default()
        };
        let any_confirmed = FusionConfig {
            camouflage_min_confirmed: 0.0,
            ..FusionConfig::default()
        };
        let no_static = FusionConfig {
            hull_static_frames: 0,
            ..FusionConfig::default()
        };
        let (r_travel, _) = slow_camouflaged_walker(old_travel);
        let (r_any, _) = slow_camouflaged_walker(any_confirmed);
        let (r_static, chair_static) = slow_camouflaged_walker(no_static);
        eprintln!(
            "recall {recall:.3} (travel 1: {r_travel:.3}, any confirmed: {r_any:.3}, no static \
             veto: {r_static:.3}); chair pixels kept {chair} (no static veto: {chair_static})"
        );
        assert!(recall >= 0.8, "the slow walker keeps {recall:.3}");
        assert!(
            r_travel + 0.2 <= recall,
            "trusted only after a width: {r_travel:.3}"
        );
        assert!(
            r_any + 0.2 <= recall,
            "warmth from three hot pixels: {r_any:.3}"
        );
        assert!(
            chair_static >= 50 && chair * 10 <= chair_static,
            "{chair} / {chair_static}"
        );
        // Standing still for 30 frames (before the chair), the walker stays: their pixels have
        // been warm for long, but no longer than the rest of them.
        let (_, still) = slow_camouflaged_walker_pausing(FusionConfig::default(), 12..42);
        eprintln!("recall over the last ten frames of a 30-frame pause: {still:.3}");
        assert!(still >= 0.8, "a pausing walker keeps {still:.3}");
    }

    /// A person walks up to a warm chair and vanishes (behind something) while their blob and
    /// the chair's are merged: the thermal tracker hands the person's trusted track to the
    /// chair, which colour does not see. The camouflage rule then compares the chair with the
    /// warmth the track had as a person, and the chair stays out.
    #[test]
    fn a_trusted_track_handed_to_a_chair_does_not_keep_it() {
        let mut p = pipeline(Method::Fused);
        let mut rng = Rng::new(4);
        let (mut chair_fg, mut alone) = (0, 0);
        for f in 0..24u32 {
            let (mut c, mut t) = background(&mut rng);
            let mut gt = GrayImage::new(W, H);
            let x0 = 10 + 4 * f;
            let gone = x0 + 12 > CHAIR.start + 4;
            // The chair's warmth shows once the person reaches it (as a seat's does once they
            // stand up), so its blob is born merged with theirs.
            if x0 + 12 >= CHAIR.start {
                paint_chair(&mut t);
            }
            if !gone {
                person(
                    &mut c,
                    &mut t,
                    &mut gt,
                    x0 as i32,
                    -2,
                    12..60,
                    [200, 40, 40],
                    false,
                );
            }
            let out = p
                .process(ColorFrame::Rgb(&c), ThermalFrame::U8(&t))
                .unwrap();
            if gone {
                alone += 1;
                let m = out.mask.as_gray();
                chair_fg += chair_in_color()
                    .filter(|&(x, y)| m.get_pixel(x, y).0[0] > 0)
                    .count();
            }
        }
        assert!(alone >= 8, "the chair must be left alone ({alone} frames)");
        assert!(
            p.objects
                .iter()
                .any(|o| o.warmth.is_some() && o.travelled > 0.0),
            "the person's track must have been trusted"
        );
        // Without the remembered warmth the whole chair (280 px) stayed in every frame.
        let area = CHAIR.len() * 20;
        assert!(
            chair_fg * 10 <= area * alone,
            "chair pixels kept: {chair_fg} over {alone} frames"
        );
    }

    /// Antialiased edges: a column 60 % covered by the person is theirs (ground truth's
    /// majority rule), one 15 % covered is background's, even where the codebook's threshold
    /// and a thermal blob one pixel wider call both foreground.
    #[test]
    fn boundary_pixels_go_to_the_nearer_colour() {
        let mut fractions = Vec::new();
        for contrast in [0.0, 12.0] {
            let cfg = FusionConfig {
                edge_min_contrast: contrast,
                ..FusionConfig::default()
            };
            let paint = |c: &mut RgbImage, t: &mut GrayImage, x0: u32| {
                let mut gt = GrayImage::new(W, H);
                person(c, t, &mut gt, x0 as i32, 0, 12..60, [200, 40, 40], false);
                for y in 12..60 {
                    for (x, cover) in [(x0 - 1, 0.6f32), (x0 + 12, 0.15)] {
                        let b = c.get_pixel(x, y).0;
                        let mix = |k: usize| {
                            (cover * [200.0, 40.0, 40.0][k] + (1.0 - cover) * b[k] as f32) as u8
                        };
                        c.put_pixel(x, y, Rgb([mix(0), mix(1), mix(2)]));
                        t.put_pixel(x, y, Luma([120]));
                    }
                }
            };
            let kept = kept_beside_a_walking_person(cfg, 16, paint, &[-1, 12]);
            let (a, b) = (kept[0], kept[1]);
            eprintln!(
                "edge_min_contrast {contrast}: 60 % column kept {a:.2}, 15 % column kept {b:.2}"
            );
            fractions.push((a, b));
        }
        let (off, on) = (fractions[0], fractions[1]);
        assert!(on.0 >= 0.95, "60 % column: {on:?}");
        assert!(on.1 <= 0.05, "15 % column: {on:?}");
        assert!(on.0 >= off.0 && on.1 <= off.1, "on {on:?} vs off {off:?}");
    }

    #[test]
    fn two_people_merged_at_two_depths_keep_their_own_disparities() {
        let mut p = pipeline(Method::Fused);
        let mut rng = Rng::new(3);
        let mut split_frames = 0;
        let mut merged_frames = 0;
        for f in 0..16u32 {
            let (mut c, mut t) = background(&mut rng);
            let mut gt = GrayImage::new(W, H);
            // A (far, d = -1) walks right; B (near, d = -5) walks left, in front of A.
            let (xa, xb) = (14 + 2 * f, 60 - 2 * f);
            person(
                &mut c,
                &mut t,
                &mut gt,
                xa as i32,
                -1,
                15..60,
                [200, 40, 40],
                false,
            );
            person(
                &mut c,
                &mut t,
                &mut gt,
                xb as i32,
                -5,
                18..63,
                [40, 40, 200],
                false,
            );
            let out = p
                .process(ColorFrame::Rgb(&c), ThermalFrame::U8(&t))
                .unwrap();
            let overlapping = xa + 12 > xb && xb + 12 > xa;
            if overlapping && f > 4 {
                merged_frames += 1;
                let mut ds: Vec<f64> = out.objects.iter().filter_map(|o| o.disparity_px).collect();
                ds.sort_by(f64::total_cmp);
                if ds.len() == 2 && (ds[0] + 5.0).abs() < 0.75 && (ds[1] + 1.0).abs() < 0.75 {
                    split_frames += 1;
                }
            }
        }
        assert!(
            merged_frames >= 3,
            "the scene must merge the two people ({merged_frames})"
        );
        assert!(
            split_frames * 4 >= merged_frames * 3,
            "split in {split_frames} of {merged_frames} merged frames"
        );
    }

    /// A camouflaged person enters at the left border and merges with a seated one before
    /// their thermal blob is ever whole, so no observation of them alone starts their
    /// disparity. Searched above the seated person's box, where their head is, it starts, and
    /// their head's Algorithm 1 mode then refines it; without the search they stay at the
    /// registered prior, 0, in every merged frame.
    #[test]
    fn a_person_entering_merged_gets_their_own_disparity() {
        let mut p = pipeline(Method::Fused);
        let mut rng = Rng::new(11);
        let (mut merged, mut own) = (0, 0);
        for f in 0..21i32 {
            let (mut c, mut t) = background(&mut rng);
            let mut gt = GrayImage::new(W, H);
            // Seated: their box starts below the walker's head.
            person(
                &mut c,
                &mut t,
                &mut gt,
                12,
                -1,
                32..60,
                [40, 40, 200],
                false,
            );
            let x0 = -12 + 2 * f;
            person(&mut c, &mut t, &mut gt, x0, -5, 15..60, [200, 40, 40], true);
            let out = p
                .process(ColorFrame::Rgb(&c), ThermalFrame::U8(&t))
                .unwrap();
            if f >= 10 {
                merged += 1;
                let ds: Vec<f64> = out.objects.iter().filter_map(|o| o.disparity_px).collect();
                if ds.iter().any(|d| (d + 5.0).abs() < 0.75)
                    && ds.iter().any(|d| (d + 1.0).abs() < 0.75)
                {
                    own += 1;
                }
            }
        }
        assert!(
            own * 4 >= merged * 3,
            "own disparities in {own} of {merged} merged frames"
        );
    }

    #[test]
    fn a_camouflaged_moving_person_is_kept_and_edges_come_from_colour() {
        let mut plain_recall = 1.0;
        for (camo, edge_band, rule) in [
            (true, 2, 0.5),
            (true, 2, 0.0),
            (false, 0, 0.5),
            (false, 2, 0.5),
        ] {
            let cfg = FusionConfig {
                edge_band_px: edge_band,
                camouflage_ratio: rule,
                ..FusionConfig::default()
            };
            let mut p = pipeline_with(Method::Fused, cfg);
            let mut rng = Rng::new(4);
            let mut counts = Counts::default();
            for f in 0..14u32 {
                let (mut c, mut t) = background(&mut rng);
                let mut gt = GrayImage::new(W, H);
                let x0 = 10 + 3 * f;
                person(
                    &mut c,
                    &mut t,
                    &mut gt,
                    x0 as i32,
                    -2,
                    12..60,
                    [200, 40, 40],
                    camo,
                );
                if !camo {
                    // Thermal edges only lukewarm (blur, lower resolution): above the first-tier
                    // threshold, below Algorithm 2's raised one.
                    for y in 12..60 {
                        for x in [x0, x0 + 11] {
                            t.put_pixel((x as i32 - 2) as u32, y, Luma([64]));
                        }
                    }
                }
                let out = p
                    .process(ColorFrame::Rgb(&c), ThermalFrame::U8(&t))
                    .unwrap();
                if f >= 6 {
                    counts += Counts::of(out.mask.as_gray(), &gt).unwrap();
                }
            }
            let s = counts.scores();
            if camo && rule == 0.0 {
                assert!(
                    s.recall < 0.5,
                    "without the rule the AND deletes the camouflaged person: {s:?}"
                );
            } else if camo {
                assert!(
                    s.recall >= 0.95,
                    "camouflaged person keeps {:.3} of their pixels",
                    s.recall
                );
            } else if edge_band == 0 {
                plain_recall = s.recall;
                assert!(
                    s.recall < 0.95,
                    "the plain AND loses the edge columns: {s:?}"
                );
            } else {
                assert!(s.f1 > 0.97, "the edge band recovers them: {s:?}");
                assert!(
                    s.recall > plain_recall + 0.05,
                    "{s:?} vs plain recall {plain_recall}"
                );
            }
        }
    }
}
