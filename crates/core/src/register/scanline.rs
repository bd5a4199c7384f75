//! Algorithm 1 of the paper (§5): one disparity per blob pair from horizontal scan lines over
//! the two rectified boundaries.
//!
//! On each scan line the boundary crossings of the colour and thermal blobs are paired in
//! order. A line whose crossing counts differ between the views is dropped (occlusion,
//! shadow, segmentation defects: the red line of Fig. 6); a pair whose disparity lies outside
//! the calibrated range is dropped (the blue line). The estimate is the statistical mode of
//! what remains.
//!
//! Readings of the paper: the mode is taken on a histogram of [`ScanLineConfig::bin_px`] bins
//! smoothed with a [1 2 1] kernel, then refined to sub-pixel by a few mean-shift steps (the mean
//! of the samples within 1.5 bins of the current peak), which is both robust to the outliers
//! that survive the two filters and not limited to the bin grid. Scan lines are spaced
//! [`ScanLineConfig::line_step_px`] apart in the rectified frame, offset by half a step from
//! the top of the overlap.
//!
//! Beyond the paper: a blob cut off by the image border has no silhouette edge there, so a
//! crossing on the border says where the image ends, not where the person does (a person
//! walking out of the thermal camera's narrower view would otherwise be measured several pixels
//! off). [`estimate_disparity_clipped`] takes each view's border segments. A run cut by one
//! view's border at one end gives the disparity of its other end alone (an edge, as in the
//! paper, rather than the run's centre). A run cut at both ends, or cut at the same end in both
//! views, gives nothing. The last case is a measured choice, not geometry (the other end is
//! still an edge in both views): in `stress`, a camouflaged walker leaving both views has only
//! its cast shadow as a colour edge there, and measuring it moved the walker 2–3 px off and
//! raised the scene's fused FNR from 4.8 to 5.9 %.
//!
//! Beyond the paper: a thermal silhouette is wider than the colour one by a roughly constant
//! halo (the lower resolution's blur, the threshold below the body's temperature), so each
//! edge pairs about half the halo off: the left edges measure `d − h/2`, the right ones
//! `d + h/2`. Runs seen whole in both views are measured by their centres, which the halo does
//! not move; but the paper's edge-wise pairs (a merged blob, whose edges belong to different
//! people) split each person's disparity into two modes a halo apart.
//! [`estimate_disparity_with_halo`] takes the halo, measured by the caller on runs of people
//! alone ([`DisparityEstimate::width_excess`]), and moves each edge sample by half of it back.

use super::boundary::BoundarySegments;
use crate::calib::DisparityRange;
use crate::geom::RectPx;

/// Parameters of Algorithm 1.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScanLineConfig {
    /// Spacing of scan lines, rectified px (the pipeline's configuration takes at least 0.1).
    pub line_step_px: f64,
    /// Histogram bin width for the mode, rectified px (the pipeline's configuration takes at
    /// least 0.01).
    pub bin_px: f64,
    /// Fewest surviving disparity samples for an estimate; below it the caller falls back to
    /// the tracker's prediction.
    pub min_samples: usize,
    /// A secondary mode must hold at least this fraction of the samples (§8 split).
    pub min_mode_fraction: f64,
    /// Modes closer than this are one mode, rectified px.
    pub min_mode_separation_px: f64,
    /// Beyond the paper: on each scan line, a run between two crossings must have nearly the
    /// same width in both views (a shadow or a reflection attached to one side of a colour blob
    /// widens it; such a line would pair one edge correctly and the other wrongly). Runs whose
    /// widths differ by more than this many rectified px, or by more than
    /// `max_width_mismatch_fraction` of the thermal width, are dropped. `f64::INFINITY` turns
    /// the check off (the paper's algorithm).
    pub max_width_mismatch_px: f64,
    pub max_width_mismatch_fraction: f64,
}

impl Default for ScanLineConfig {
    fn default() -> Self {
        ScanLineConfig {
            line_step_px: 1.0,
            bin_px: 0.5,
            min_samples: 6,
            min_mode_fraction: 0.2,
            min_mode_separation_px: 3.0,
            max_width_mismatch_px: 4.0,
            max_width_mismatch_fraction: 0.15,
        }
    }
}

/// One surviving correspondence: scan line `y`, colour crossing `x_color`, disparity `d`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DisparitySample {
    pub y: f64,
    pub x_color: f64,
    pub d: f64,
}

/// The result of Algorithm 1 for one blob pair.
#[derive(Debug, Clone, PartialEq)]
pub struct DisparityEstimate {
    /// The mode, rectified px (`x'_t − x'_c`).
    pub disparity: f64,
    /// Samples within 1.5 bins of the mode.
    pub support: usize,
    /// Scan lines over the vertical overlap of the two blobs.
    pub lines: usize,
    /// Lines dropped because the crossing counts differed.
    pub lines_count_mismatch: usize,
    /// Crossing pairs dropped for a disparity outside the range.
    pub pairs_out_of_range: usize,
    /// Runs dropped because their widths differ between the views.
    pub runs_width_mismatch: usize,
    /// Runs with an end on an image border: measured by their other end where one view cut
    /// one end, dropped otherwise.
    pub runs_clipped: usize,
    /// Every surviving sample.
    pub samples: Vec<DisparitySample>,
    /// For each run measured by its centre (seen whole in both views, widths within the
    /// check): thermal width − colour width, rectified px. Its median is the halo that
    /// [`estimate_disparity_with_halo`] corrects edge samples by.
    pub width_excess: Vec<f64>,
}

impl DisparityEstimate {
    /// Keeps the sample `(y, x_color, d)` if `d` lies in the calibrated range; counts it as
    /// out of range otherwise.
    fn record(&mut self, range: DisparityRange, y: f64, x_color: f64, d: f64) {
        if d < range.min || d > range.max {
            self.pairs_out_of_range += 1;
        } else {
            self.samples.push(DisparitySample { y, x_color, d });
        }
    }
}

/// One mode of the disparity distribution (for splitting merged blobs, §8).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DisparityMode {
    pub disparity: f64,
    pub support: usize,
}

/// Runs Algorithm 1. `None` when fewer than `cfg.min_samples` samples survive (the caller then
/// uses the tracker's prediction, as the paper does).
pub fn estimate_disparity(
    color: &BoundarySegments<RectPx>,
    thermal: &BoundarySegments<RectPx>,
    range: DisparityRange,
    cfg: &ScanLineConfig,
) -> Option<DisparityEstimate> {
    estimate_disparity_clipped(color, thermal, Borders::default(), range, cfg)
}

/// The parts of each view's boundary that lie on its image border (segments of the boundaries
/// given to [`estimate_disparity_clipped`], mapped the same way); `None`: the blob does not
/// touch the border.
#[derive(Debug, Clone, Copy, Default)]
pub struct Borders<'a> {
    pub color: Option<&'a BoundarySegments<RectPx>>,
    pub thermal: Option<&'a BoundarySegments<RectPx>>,
}

/// [`estimate_disparity`] for blobs that may be cut off by an image border: crossings that
/// lie on `borders` are not silhouette edges (see the module doc).
pub fn estimate_disparity_clipped(
    color: &BoundarySegments<RectPx>,
    thermal: &BoundarySegments<RectPx>,
    borders: Borders<'_>,
    range: DisparityRange,
    cfg: &ScanLineConfig,
) -> Option<DisparityEstimate> {
    estimate_disparity_with_halo(color, thermal, borders, 0.0, range, cfg)
}

/// [`estimate_disparity_clipped`] where the thermal silhouette is `halo_px` wider than the
/// colour one (rectified px, both sides together): every sample paired edge to edge (the
/// paper's pairs, and runs where the width check is off) is moved by half of it towards the
/// run's inside, so that a person's left and right edges agree (see the module doc). Runs
/// measured by their centres, and the single edges of runs cut by a border, are unchanged.
pub fn estimate_disparity_with_halo(
    color: &BoundarySegments<RectPx>,
    thermal: &BoundarySegments<RectPx>,
    borders: Borders<'_>,
    halo_px: f64,
    range: DisparityRange,
    cfg: &ScanLineConfig,
) -> Option<DisparityEstimate> {
    let (yc0, yc1) = color.y_range()?;
    let (yt0, yt1) = thermal.y_range()?;
    let (y0, y1) = (yc0.max(yt0), yc1.min(yt1));
    let step = if cfg.line_step_px > 0.0 {
        cfg.line_step_px
    } else {
        1.0
    };
    if y1.partial_cmp(&y0) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    let lines = ((y1 - y0) / step).floor() as usize;
    let (lc, lt) = (
        color.crossings_on_lines(y0, step, lines),
        thermal.crossings_on_lines(y0, step, lines),
    );
    let border_lines = |b: Option<&BoundarySegments<RectPx>>| {
        b.filter(|b| !b.segments.is_empty())
            .map(|b| b.crossings_on_lines(y0, step, lines))
    };
    let (bc, bt) = (border_lines(borders.color), border_lines(borders.thermal));
    let mut est = DisparityEstimate {
        disparity: f64::NAN,
        support: 0,
        lines,
        lines_count_mismatch: 0,
        pairs_out_of_range: 0,
        runs_width_mismatch: 0,
        runs_clipped: 0,
        samples: Vec::new(),
        width_excess: Vec::new(),
    };
    // Left edges read d − h/2, right edges d + h/2.
    let half = if halo_px.is_finite() {
        0.5 * halo_px
    } else {
        0.0
    };
    for k in 0..lines {
        let y = y0 + (k as f64 + 0.5) * step;
        let (xc, xt) = (lc.line(k), lt.line(k));
        if xc.len() != xt.len() {
            est.lines_count_mismatch += 1;
            continue;
        }
        let (on_bc, on_bt) = (
            bc.as_ref().map_or(&[][..], |b| b.line(k)),
            bt.as_ref().map_or(&[][..], |b| b.line(k)),
        );
        // The same segment gives the same crossing in both lists; the tolerance only absorbs
        // the order of floating-point operations.
        let on = |x: f64, border: &[f64]| border.iter().any(|b| (x - b).abs() < 1e-6);
        // Crossings come in (enter, leave) pairs: one run each.
        for (rc, rt) in xc.chunks_exact(2).zip(xt.chunks_exact(2)) {
            let ends = |i: usize| (on(rc[i], on_bc), on(rt[i], on_bt));
            let [(c0, t0), (c1, t1)] = [ends(0), ends(1)];
            if c0 || t0 || c1 || t1 {
                est.runs_clipped += 1;
                // One view cut at one end: the other end is an edge seen in both views. Both
                // views cut at the same end (the person crossing both borders at once): the
                // run is dropped (see the module doc).
                let keep = match ((c0 || t0, c1 || t1), (c0 && t0) || (c1 && t1)) {
                    ((true, false), false) => Some(1),
                    ((false, true), false) => Some(0),
                    _ => None,
                };
                if let Some(i) = keep {
                    est.record(range, y, rc[i], rt[i] - rc[i]);
                }
                continue;
            }
            let (wc, wt) = (rc[1] - rc[0], rt[1] - rt[0]);
            let checked = cfg.max_width_mismatch_px.is_finite();
            if checked {
                let tol = cfg
                    .max_width_mismatch_px
                    .max(cfg.max_width_mismatch_fraction * wt.abs());
                if (wc - wt).abs() > tol {
                    est.runs_width_mismatch += 1;
                    continue;
                }
                // A run seen in both views: its centre's disparity is immune to a silhouette
                // that is uniformly wider in one view (thermal blur, lower resolution), which
                // would otherwise split the edges into two clusters half the difference apart.
                let (mc, mt) = (0.5 * (rc[0] + rc[1]), 0.5 * (rt[0] + rt[1]));
                est.record(range, y, mc, mt - mc);
                est.width_excess.push(wt - wc);
                continue;
            }
            est.record(range, y, rc[0], rt[0] - rc[0] + half);
            est.record(range, y, rc[1], rt[1] - rc[1] - half);
        }
    }
    if est.samples.len() < cfg.min_samples.max(1) {
        return None;
    }
    let modes = histogram_modes(&est.samples, range, cfg);
    let best = modes.first()?;
    est.disparity = best.disparity;
    est.support = best.support;
    Some(est)
}

/// All significant modes of an estimate's samples, strongest first (§8: two people at
/// different depths merged into one blob give two modes).
pub fn disparity_modes(
    est: &DisparityEstimate,
    range: DisparityRange,
    cfg: &ScanLineConfig,
) -> Vec<DisparityMode> {
    let n = est.samples.len();
    histogram_modes(&est.samples, range, cfg)
        .into_iter()
        .enumerate()
        .filter(|(i, m)| *i == 0 || m.support as f64 >= cfg.min_mode_fraction * n as f64)
        .map(|(_, m)| m)
        .collect()
}

fn histogram_modes(
    samples: &[DisparitySample],
    range: DisparityRange,
    cfg: &ScanLineConfig,
) -> Vec<DisparityMode> {
    const MAX_BINS: usize = 1 << 16;
    // Wider where the range would need more bins than that (a range past 655 px at the
    // configuration's finest 0.01): capping the count instead piled the samples beyond it
    // into the last bin.
    let bin = (if cfg.bin_px > 0.0 { cfg.bin_px } else { 0.5 })
        .max((range.max - range.min) / MAX_BINS as f64);
    let nbins = (((range.max - range.min) / bin).ceil() as usize).clamp(1, MAX_BINS);
    let mut hist = vec![0.0f64; nbins + 2];
    for s in samples {
        let b = (((s.d - range.min) / bin) as usize).min(nbins - 1);
        hist[b + 1] += 1.0;
    }
    let smooth: Vec<f64> = (1..=nbins)
        .map(|i| hist[i - 1] + 2.0 * hist[i] + hist[i + 1])
        .collect();
    // Local maxima, strongest first; plateaus keep their first bin.
    let mut peaks: Vec<usize> = (0..nbins)
        .filter(|&i| {
            let l = if i > 0 { smooth[i - 1] } else { 0.0 };
            let r = if i + 1 < nbins { smooth[i + 1] } else { 0.0 };
            smooth[i] > 0.0 && smooth[i] > l && smooth[i] >= r
        })
        .collect();
    peaks.sort_by(|&a, &b| smooth[b].total_cmp(&smooth[a]).then(a.cmp(&b)));
    let mut modes: Vec<DisparityMode> = Vec::new();
    for p in peaks {
        let mut c = range.min + (p as f64 + 0.5) * bin;
        let mut support = 0;
        for _ in 0..5 {
            let (mut sum, mut n) = (0.0, 0usize);
            for s in samples {
                if (s.d - c).abs() <= 1.5 * bin {
                    sum += s.d;
                    n += 1;
                }
            }
            if n == 0 {
                break;
            }
            c = sum / n as f64;
            support = n;
        }
        if support > 0
            && modes
                .iter()
                .all(|m| (m.disparity - c).abs() >= cfg.min_mode_separation_px)
        {
            modes.push(DisparityMode {
                disparity: c,
                support,
            });
        }
    }
    modes.sort_by_key(|m| std::cmp::Reverse(m.support));
    modes
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::{Pt, RectPx};

    /// The paper's pairing: every crossing, no width check.
    fn paper() -> ScanLineConfig {
        ScanLineConfig {
            max_width_mismatch_px: f64::INFINITY,
            ..ScanLineConfig::default()
        }
    }

    fn rect_blob(x0: u32, y0: u32, w: u32, h: u32) -> BoundarySegments<RectPx> {
        BoundarySegments::from_region(x0, y0, w, h, |_, _| true)
    }

    const RANGE: DisparityRange = DisparityRange {
        min: -60.0,
        max: -1.0,
    };

    #[test]
    fn shifted_silhouette_gives_the_shift() {
        let c = rect_blob(100, 20, 30, 80);
        let t = rect_blob(100, 20, 30, 80).map(|p| Some(Pt::<RectPx>::new(p.x - 17.25, p.y)));
        let e = estimate_disparity(&c, &t, RANGE, &ScanLineConfig::default()).unwrap();
        assert!((e.disparity + 17.25).abs() < 1e-9, "{}", e.disparity);
        assert_eq!(e.lines_count_mismatch, 0);
        // One sample per line: the run's centre.
        assert_eq!(e.samples.len(), e.lines);
        // The paper's pairing gives both edges.
        let paper = paper();
        let e = estimate_disparity(&c, &t, RANGE, &paper).unwrap();
        assert_eq!(e.samples.len(), 2 * e.lines);
    }

    /// A range wider than the histogram's 65 536 bins at the finest bin the configuration
    /// takes: the bins widen, and a shift 1 900 px from the range's start still comes out
    /// where it is (capping the count put every sample past 655 px in the last bin).
    #[test]
    fn a_range_wider_than_the_bins_widens_them() {
        let wide = DisparityRange {
            min: -2000.0,
            max: 0.0,
        };
        let fine = ScanLineConfig {
            bin_px: 0.01,
            ..ScanLineConfig::default()
        };
        let c = rect_blob(1900, 20, 30, 80);
        let t = rect_blob(1900, 20, 30, 80).map(|p| Some(Pt::<RectPx>::new(p.x - 100.0, p.y)));
        let e = estimate_disparity(&c, &t, wide, &fine).unwrap();
        assert!((e.disparity + 100.0).abs() < 0.05, "{}", e.disparity);
    }

    /// The part of a boundary on the vertical line `x = bx` (a border, for these tests).
    fn on_line(b: &BoundarySegments<RectPx>, bx: f64) -> BoundarySegments<RectPx> {
        BoundarySegments {
            segments: b
                .segments
                .iter()
                .filter(|s| s.a.x == bx && s.b.x == bx)
                .copied()
                .collect(),
        }
    }

    #[test]
    fn a_run_cut_by_the_thermal_border_is_measured_by_its_other_edge() {
        // The person spans colour [99.5, 129.5]; thermal sees them 12 px to the left, but its
        // image ends at 105.5, so the thermal run is [87.5, 105.5].
        let c = rect_blob(100, 20, 30, 80);
        let t = rect_blob(88, 20, 18, 80);
        let border = on_line(&t, 105.5);
        let clipped = Borders {
            color: None,
            thermal: Some(&border),
        };
        let e =
            estimate_disparity_clipped(&c, &t, clipped, RANGE, &ScanLineConfig::default()).unwrap();
        assert!((e.disparity + 12.0).abs() < 1e-9, "{}", e.disparity);
        assert_eq!(e.runs_clipped, e.lines);
        assert_eq!(e.samples.len(), e.lines);
        // Without the border the width check drops every run, and the paper's pairing puts
        // half of its samples at the border's -24.
        assert!(estimate_disparity(&c, &t, RANGE, &ScanLineConfig::default()).is_none());
        let paper = paper();
        let e = estimate_disparity(&c, &t, RANGE, &paper).unwrap();
        assert_eq!(
            e.samples
                .iter()
                .filter(|s| (s.d + 24.0).abs() < 1e-9)
                .count(),
            e.lines
        );
        // With the border, the paper's pairing keeps only the true edge too.
        let e = estimate_disparity_clipped(&c, &t, clipped, RANGE, &paper).unwrap();
        assert!(e.samples.iter().all(|s| (s.d + 12.0).abs() < 1e-9));
    }

    proptest::proptest! {
        /// Any silhouette (one run per row, of random extent) seen shifted by `d` in thermal,
        /// with the thermal image ending at a column that cuts the right end of some rows:
        /// every sample is exactly `d`.
        #[test]
        fn a_silhouette_cut_by_the_thermal_border_keeps_its_disparity(
            runs in proptest::collection::vec((0u32..20, 10u32..40), 20..60),
            d in -40.0f64..-2.0, cut_at in 0.3f64..0.9,
        ) {
            let (x0, y0) = (50u32, 10u32);
            let h = runs.len() as u32;
            let inside = |x: u32, y: u32| {
                let (a, len) = runs[(y - y0) as usize];
                x >= x0 + a && x < x0 + a + len
            };
            // The cut lies right of every row's start, so each row keeps a run.
            let widest = runs.iter().map(|&(a, len)| a + len).max().unwrap();
            let cut = x0 + 20 + ((widest.saturating_sub(20)) as f64 * cut_at) as u32;
            let c = BoundarySegments::<RectPx>::from_region(x0, y0, 70, h, inside);
            let shift = |b: BoundarySegments<RectPx>| b.map(|p| Some(Pt::<RectPx>::new(p.x + d, p.y)));
            let t = shift(BoundarySegments::from_region(x0, y0, 70, h, |x, y| inside(x, y) && x < cut));
            let border = on_line(&t, (cut as f64 - 0.5) + d);
            let borders = Borders { color: None, thermal: Some(&border) };
            let e = estimate_disparity_clipped(&c, &t, borders, RANGE, &ScanLineConfig::default());
            let e = e.expect("every row gives a sample");
            proptest::prop_assert_eq!(e.samples.len(), runs.len());
            for smp in &e.samples {
                proptest::prop_assert!((smp.d - d).abs() < 1e-9, "{} against {d}", smp.d);
            }
        }
    }

    #[test]
    fn a_run_cut_at_the_same_end_in_both_views_gives_nothing() {
        let c = rect_blob(100, 20, 30, 80);
        let t = rect_blob(88, 20, 18, 80);
        let (bc, bt) = (on_line(&c, 129.5), on_line(&t, 105.5));
        let both = Borders {
            color: Some(&bc),
            thermal: Some(&bt),
        };
        assert!(
            estimate_disparity_clipped(&c, &t, both, RANGE, &ScanLineConfig::default()).is_none()
        );
        // Cut at opposite ends (colour at its left, thermal at its right): nothing is left to
        // measure either.
        let bc = on_line(&c, 99.5);
        let opposite = Borders {
            color: Some(&bc),
            thermal: Some(&bt),
        };
        let e = estimate_disparity_clipped(&c, &t, opposite, RANGE, &ScanLineConfig::default());
        assert!(e.is_none());
    }

    #[test]
    fn a_uniformly_wider_thermal_silhouette_does_not_bias_the_disparity() {
        // Thermal 2 px wider on both sides (blur): run centres keep the true -10; the paper's
        // edge pairs split into -12 and -8 and the mode lands on one of them.
        let c = rect_blob(100, 20, 30, 80);
        let t = rect_blob(88, 20, 34, 80);
        let e = estimate_disparity(&c, &t, RANGE, &ScanLineConfig::default()).unwrap();
        assert!((e.disparity + 10.0).abs() < 1e-9, "{}", e.disparity);
        let paper = paper();
        let e = estimate_disparity(&c, &t, RANGE, &paper).unwrap();
        assert!((e.disparity + 10.0).abs() > 1.5, "{}", e.disparity);
    }

    #[test]
    fn mismatched_lines_and_out_of_range_pairs_are_dropped() {
        // Colour blob with a "shadow" attached low on the right: those lines have 4 crossings
        // in colour and 2 in thermal, so they are dropped; a shifted right edge out of range too.
        let inside =
            |x: u32, y: u32| (100..130).contains(&x) || ((140..150).contains(&x) && y >= 80);
        let c = BoundarySegments::<RectPx>::from_region(100, 20, 60, 80, inside);
        let t = rect_blob(100, 20, 30, 80).map(|p| Some(Pt::<RectPx>::new(p.x - 10.0, p.y)));
        let e = estimate_disparity(&c, &t, RANGE, &ScanLineConfig::default()).unwrap();
        assert_eq!(e.lines_count_mismatch, 20);
        assert!((e.disparity + 10.0).abs() < 1e-9);
        let narrow = DisparityRange {
            min: -5.0,
            max: -1.0,
        };
        assert!(estimate_disparity(&c, &t, narrow, &ScanLineConfig::default()).is_none());
    }

    #[test]
    fn width_check_drops_lines_where_a_shadow_widens_one_side() {
        // Colour: person x 100..130 plus an attached shadow x 130..150 on the lower 40 rows,
        // so those lines have 2 crossings in both views but a wrong right edge.
        let c = BoundarySegments::<RectPx>::from_region(100, 20, 60, 80, |x, y| {
            x < 130 || (y >= 60 && x < 150)
        });
        let t = rect_blob(100, 20, 30, 80).map(|p| Some(Pt::<RectPx>::new(p.x - 10.0, p.y)));
        let paper = paper();
        let e = estimate_disparity(&c, &t, RANGE, &ScanLineConfig::default()).unwrap();
        assert_eq!(e.runs_width_mismatch, 40);
        assert!((e.disparity + 10.0).abs() < 1e-9);
        // Without the check half of the shadowed lines' samples are wrong (-30).
        let e = estimate_disparity(&c, &t, RANGE, &paper).unwrap();
        assert_eq!(
            e.samples
                .iter()
                .filter(|s| (s.d + 30.0).abs() < 1e-9)
                .count(),
            40
        );
    }

    #[test]
    fn mode_resists_a_minority_of_wrong_samples() {
        // Thermal silhouette is wider on its right side for a third of the rows.
        let t_inside = |x: u32, y: u32| (90..120).contains(&x) || (x == 120 && y < 47);
        let t = BoundarySegments::<RectPx>::from_region(80, 20, 60, 80, t_inside);
        let c = rect_blob(100, 20, 30, 80);
        let e = estimate_disparity(&c, &t, RANGE, &ScanLineConfig::default()).unwrap();
        assert!((e.disparity + 10.0).abs() < 0.2, "{}", e.disparity);
    }

    #[test]
    fn the_thermal_halo_is_measured_alone_and_taken_out_of_edge_pairs() {
        // One person alone, their thermal silhouette 2 px wider on each side: measured by the
        // run centres (unmoved), with a width excess of 4 px on every line.
        let c = rect_blob(100, 0, 30, 100);
        let t =
            BoundarySegments::<RectPx>::from_region(80, 0, 60, 100, |x, _| (88..122).contains(&x));
        let e = estimate_disparity(&c, &t, RANGE, &ScanLineConfig::default()).unwrap();
        assert!((e.disparity + 10.0).abs() < 1e-9, "{}", e.disparity);
        assert_eq!(e.width_excess.len(), e.lines);
        assert!(e.width_excess.iter().all(|w| (w - 4.0).abs() < 1e-9));
        // Two people merged (as in the test below, far -8 and near -20), with the same halo:
        // edge to edge, each person's mode moves 2 px towards the other; given the halo, the
        // modes are theirs again.
        let c = rect_blob(100, 0, 60, 100);
        let t =
            BoundarySegments::<RectPx>::from_region(80, 0, 80, 100, |x, _| (90..142).contains(&x));
        let modes_with = |halo: f64| {
            let e = estimate_disparity_with_halo(&c, &t, Borders::default(), halo, RANGE, &paper())
                .unwrap();
            let mut ds: Vec<f64> = disparity_modes(&e, RANGE, &paper())
                .iter()
                .map(|m| m.disparity)
                .collect();
            ds.sort_by(f64::total_cmp);
            ds
        };
        let off = modes_with(0.0);
        assert!(
            (off[0] + 18.0).abs() < 1e-9 && (off[1] + 10.0).abs() < 1e-9,
            "{off:?}"
        );
        let on = modes_with(4.0);
        assert!(
            (on[0] + 20.0).abs() < 1e-9 && (on[1] + 8.0).abs() < 1e-9,
            "{on:?}"
        );
    }

    #[test]
    fn two_people_at_two_depths_give_two_modes() {
        // One merged blob in each view: the far person (left, disparity -8) partly behind the
        // near one (right, disparity -20). Left edges pair with -8, right edges with -20.
        let c = rect_blob(100, 0, 60, 100);
        let t =
            BoundarySegments::<RectPx>::from_region(80, 0, 80, 100, |x, _| (92..140).contains(&x));
        // The merged blobs have different widths in the two views: the width check (made
        // for one person) drops every line, so the split runs without it.
        assert!(estimate_disparity(&c, &t, RANGE, &ScanLineConfig::default()).is_none());
        let paper = paper();
        let e = estimate_disparity(&c, &t, RANGE, &paper).unwrap();
        let modes = disparity_modes(&e, RANGE, &paper);
        assert_eq!(modes.len(), 2, "{modes:?}");
        let mut ds: Vec<f64> = modes.iter().map(|m| m.disparity).collect();
        ds.sort_by(f64::total_cmp);
        assert!(
            (ds[0] + 20.0).abs() < 1e-9 && (ds[1] + 8.0).abs() < 1e-9,
            "{ds:?}"
        );
        // A single person is unimodal.
        let single = rect_blob(100, 0, 30, 100).map(|p| Some(Pt::<RectPx>::new(p.x - 8.0, p.y)));
        let e = estimate_disparity(
            &rect_blob(100, 0, 30, 100),
            &single,
            RANGE,
            &ScanLineConfig::default(),
        )
        .unwrap();
        assert_eq!(
            disparity_modes(&e, RANGE, &ScanLineConfig::default()).len(),
            1
        );
    }
}
