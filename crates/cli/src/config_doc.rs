//! `thermovis config --default`: every parameter of every stage as one TOML document, each
//! key commented with the paper's symbol and meaning (Zhao & Cheung 2012: eq. 6 local
//! tracker, eq. 7 combined tracker, eq. 8 thermal model, eq. 9 / Algorithm 2 codebook;
//! Kim et al. for the codebook's own parameters). The values come from the struct
//! (`PipelineConfig::default()` serialised), the comments from the table below, so the two
//! cannot drift apart silently: a key without a comment is marked and fails the test.

use thermovis::fuse::PipelineConfig;

/// Section, key, comment. Key `*` is an enum written as `variant = value`.
const DOC: &[(&str, &str, &str)] = &[
    ("thermal", "z_threshold", "ε₂, eq. 8: |T − μ|/σ above which a thermal pixel is foreground (paper §7: 2; read on |z|, not z²)"),
    ("thermal", "z_threshold_joint", "ε₂′, Algorithm 2: the raised |z| threshold of the joint subtraction, so warmed furniture drops out (paper §7: 3)"),
    ("thermal", "sigma_floor_8bit", "floor on σ of eq. 8 for 8-bit thermal, grey levels (a noiseless training pixel would otherwise flag any change)"),
    ("thermal", "sigma_floor_16bit", "floor on σ of eq. 8 for 16-bit thermal, raw counts"),
    ("thermal", "learning_rate", "adaptation rate of μ, σ² on background pixels per frame (0 = the paper's fixed model)"),
    ("thermal", "adapt_gate_z", "only pixels with |z| at most this feed the adaptation (≥ z_threshold)"),
    ("codebook", "alpha", "α (Kim): brightness lower bound I_lo = α·Î of a codeword, 0 < α < 1 (shadows)"),
    ("codebook", "beta", "β (Kim): brightness upper bound min(β·Î, Ǐ/α), β ≥ 1 (highlights)"),
    ("codebook", "eps_train", "ε₁ (Kim): colorDist accepted when training a codeword"),
    ("codebook", "eps_detect", "ε₃, eq. 9 and Algorithm 2: colorDist accepted when detecting (Kim's ε₂)"),
    ("codebook", "relaxed_below", "Ǐ′, Algorithm 2: relaxed brightness margin below I_lo in the joint subtraction (paper §7: 10)"),
    ("codebook", "relaxed_above", "Î′, Algorithm 2: relaxed brightness margin above I_hi (paper §7: 20)"),
    ("codebook", "shadow_min_ratio", "beyond the paper: a shadow keeps at least this fraction of the background's brightness (darker: not shadow-like)"),
    ("codebook", "mnrl_fraction", "MNRL filter (Kim): keep codewords whose longest absence λ ≤ N·this (Kim: 1/2)"),
    ("codebook", "max_codewords", "background codewords per pixel (1–32)"),
    ("codebook", "max_cache", "cache codewords per pixel of the layered update (1–32)"),
    ("codebook", "cache_timeout", "T_H (Kim), frames: a cache codeword unseen this long is removed"),
    ("codebook", "cache_add", "T_add (Kim), frames: a cache codeword seen this long joins the background"),
    ("codebook", "background_delete", "T_delete (Kim), frames: a background codeword unseen this long is removed"),
    ("fusion", "min_row_overlap", "cross-view blob matching: least fraction of the shorter blob's rectified rows two blobs share (§6.1)"),
    ("fusion", "match_margin_px", "beyond the paper: once every track of a thermal blob has a disparity, colour blobs match it only within this margin of those disparities (rectified px; inf = the calibrated range, as the paper)"),
    ("fusion", "halo_correction", "beyond the paper: Algorithm 1's edge-to-edge pairs are corrected for the thermal silhouette's halo, measured on people alone (false = the paper's pairs)"),
    ("fusion", "roi_margin_px", "Algorithm 2 runs within this margin around each object's region, colour px"),
    ("fusion", "edge_band_px", "beyond the paper: boundary band where colour alone decides, colour px (0 = the paper's AND; at most 64)"),
    ("fusion", "edge_min_contrast", "beyond the paper: fused boundary pixels go to the nearer colour, the person's just inside or the background codeword's (majority coverage); skipped below this RGB contrast; 0 = off"),
    ("fusion", "edge_min_shade", "beyond the paper: in that rule a pixel beside the mask is compared with the person's colour just inside scaled by the best factor down to this, within [0, 1] (a rounded body darkens towards its outline; shadow-like pixels never join); 1 = unscaled"),
    ("fusion", "edge_outside_passes", "beyond the paper: where the thermal camera does not look, that rule then runs this many more times, only to join (a shaded rim and its blend are about two pixels wide; colour is the only witness there); 0 = once"),
    ("fusion", "edge_outside_join_ratio", "beyond the paper: where the thermal camera does not look, a pixel beside the mask joins in that rule when its colour is nearer the person's than this many times its distance to the background (a blend from a 1/(1+ratio) share of person; colour is the only witness there); 1 = nearer wins, as inside the view; below 1 against joining; at most 100"),
    ("fusion", "hull_min_support", "beyond the paper: least fraction of an object's thermal pixels colour must confirm before thermal fills its colour holes"),
    ("fusion", "hull_max_gap_px", "beyond the paper: widest colour hole (row or column, colour px) the thermal region fills"),
    ("fusion", "hull_outside_holes", "beyond the paper: where the thermal camera does not look, the hull fill takes the colour camera's cleaned mask instead of the thermal region, in holes only (a pixel in both a row's and a column's gap), in an object's region and over a colour blob no thermal blob matched; false = no colour fill beyond the view (the thermal region only)"),
    ("fusion", "outside_memory_frames", "beyond the paper: where the thermal camera does not look, a colour blob no thermal blob matched keeps, for at most this many frames, the last fused silhouette moved by its colour track (pixels colour does not call background: dark clothes of a person walking out of the thermal view); 0 = off, at most 254"),
    ("fusion", "hull_static_frames", "beyond the paper: the hull fill leaves out a warm pixel that has been in the local thermal mask for at least this many frames in a row and at least hull_static_ratio times as long as the region's confirmed pixels' median (a static warm object a walker passes, as a chair just left); 0 = off"),
    ("fusion", "hull_static_ratio", "... how many times as long as that median"),
    ("fusion", "camouflage_ratio", "beyond the paper: a trusted track whose fused pixels fall below this fraction of its thermal pixels keeps its thermal pixels"),
    ("fusion", "camouflage_min_travel", "... trusted once it has moved this many of its own widths (pixels warm far longer than the region's confirmed ones stay out, as in the hull fill)"),
    ("fusion", "camouflage_min_aspect", "... and is at least this many times taller than wide"),
    ("fusion", "camouflage_min_warmth", "beyond the paper: a camouflage pixel is at least this fraction as warm (z) as the track's confirmed pixels' median (0 = any)"),
    ("fusion", "camouflage_min_confirmed", "beyond the paper: the confirmed pixels set that median only when at least this fraction of the region's raised-test thermal pixels; else the track's last, else the raised-test pixels' own median"),
    ("fusion", "shadow_min_warmth", "beyond the paper: a shadow-like pixel stays only where thermal reads at least this fraction of the region's confirmed pixels' median z (0 = keep them all)"),
    ("fusion", "outside_shadow_min_ratio", "beyond the paper: where the thermal camera does not look (colour alone), a pixel of the background's colour, darker, down to this fraction of its brightness is a shadow too; at or above codebook.shadow_min_ratio (the default) off; lower catches deep cast shadows and loses dark clothes"),
    ("fusion", "outside_link_shadow_ratio", "beyond the paper: where the thermal camera does not look, a fused pixel not linked (8-connected, through such pixels) to the region's fused pixels inside the view, and of the background's colour, darker, down to this fraction of its brightness, is a cast shadow and leaves (parts of a region with no fused pixel inside the view excepted); at or above codebook.shadow_min_ratio off"),
    ("fusion", "outside_support_px", "beyond the paper: where the thermal camera does not look, a pixel colour calls foreground counts only within this many pixels (square window) of the colour camera's cleaned local mask, so sensor noise there does not join a region; 0 = off"),
    ("fusion", "ring_px", "beyond the paper: the region then grows by up to this many pixels where thermal alone vouches for the body (first-tier test, warmth and brightness below); 0 = off"),
    ("fusion", "ring_min_warmth", "... where z is at least this fraction of the median over the region's pixels where the raised thermal test fires"),
    ("fusion", "ring_min_brightness_change", "... and the colour's brightness differs from the background codeword's by at least this fraction (a shaded silhouette edge, not the background beside it)"),
    ("fusion", "start_min_width_ratio", "an object's tracked disparity starts only from an observation of it alone, and, where its thermal blob is cut by the left or right image border, once that blob is at least this fraction as wide as tall; until then its own estimate registers it untracked (0: any lone observation starts it; beyond the paper)"),
    ("fusion", "start_border_agree_px", "where its thermal blob is cut by the left or right image border, an object's tracked disparity starts only in a frame where the edge alignment and Algorithm 1 both answer and agree within this many rectified px (0: not checked; nor where edge_align_window_px = 0, for the thermal method or on registered streams; beyond the paper)"),
    ("fusion", "part_box_foot_px", "in a blob several tracked people share, each part's predicted box reaches this many colour px further down when pixels are given to parts (shoes are cool: a thermal box ends above the feet; beyond the paper)"),
    ("fusion", "edge_align_window_px", "the observation of a person alone is refined, within this many rectified px of Algorithm 1's estimate (or of the tracked disparity), to the disparity that lays the thermal silhouette's edges on the colour image's edges (their difference from the background model); 0: Algorithm 1's estimate as it is (beyond the paper)"),
    ("fusion.morphology", "*", "open/close of each local mask before blobs: square | cross | disc = radius (1 = a 3×3 window)"),
    ("fusion.blobs", "min_area", "blobs smaller than this many pixels are dropped"),
    ("fusion.blobs", "connectivity", "\"eight\" or \"four\" neighbours in the labelling"),
    ("fusion.blobs", "contours", "trace each blob's contour (Algorithm 1 needs them)"),
    ("fusion.tracker", "alpha", "α, eq. 6: weight of the previous velocity, v_t = α·v_{t−1} + (1 − α)·v̂_t"),
    ("fusion.tracker", "gate_diagonals", "tracking gate (§6.1): largest centre distance of an association, in track-box diagonals"),
    ("fusion.tracker", "gate_min_px", "... but never less than this many pixels"),
    ("fusion.tracker", "confirm_frames", "K: consecutive observed frames before a candidate track becomes a track (§6.1 'a few frames')"),
    ("fusion.tracker", "max_misses", "M: frames without an observation before a track is deleted (§6.1 'an extended period')"),
    ("fusion.tracker", "appearance_weight", "weight of appearance dissimilarity in the association cost, box diagonals (texture similarity of [37])"),
    ("fusion.tracker", "merge_cover", "a blob merges two tracks when it covers this fraction of each predicted box (occlusion)"),
    ("fusion.tracker", "stay_cover", "a track already occluded stays in a merged blob that covers this fraction of its predicted box (beyond the paper: its coasting box drifts from the person)"),
    ("fusion.disparity", "gate", "ε₁, eq. 7: gate on z = 1/(d_max − d̂), relative to the state (the paper's absolute 10 reads as relative here)"),
    ("fusion.disparity", "smoothing", "a, eq. 7: weight of the previous state z_{t−1}"),
    ("fusion.disparity", "reinit_after", "consecutive agreeing gated-out observations after which z is re-initialised (beyond the paper)"),
    ("fusion.disparity", "window", "observations whose median feeds the gate and the smoothing, 1 to 31 (1: eq. 7 as printed; beyond the paper)"),
    ("fusion.disparity", "velocity_gain", "β of a velocity on z, so the prediction used when no scan line survives moves with the person (0: eq. 7 as printed, the prediction holds; beyond the paper)"),
    ("fusion.disparity", "coast_frames", "frames without an accepted observation (none, or gated out) over which the velocity is still extrapolated; the state holds after that"),
    ("fusion.disparity", "merged_gate_ratio", "once observations of an object alone have set its state, while it is merged with another an observation passes only within this fraction of the gate, and one gated out empties the median window and the re-initialisation count: the state holds (0: holds through the merge; 1: as a lone object; beyond the paper)"),
    ("fusion.scanline", "line_step_px", "Algorithm 1: spacing of the scan lines, rectified px (at least 0.1)"),
    ("fusion.scanline", "bin_px", "Algorithm 1: histogram bin of the disparity mode, rectified px (at least 0.01)"),
    ("fusion.scanline", "min_samples", "Algorithm 1: fewest disparity samples for an estimate (else the tracker's prediction)"),
    ("fusion.scanline", "min_mode_fraction", "§8 merged people: a second mode must hold this fraction of the samples"),
    ("fusion.scanline", "min_mode_separation_px", "§8: modes closer than this are one, rectified px"),
    ("fusion.scanline", "max_width_mismatch_px", "beyond the paper: drop scan-line runs whose widths differ between the views by more than this, rectified px (inf = off)"),
    ("fusion.scanline", "max_width_mismatch_fraction", "... or by more than this fraction of the thermal width"),
];

const HEADER: &str = "\
# thermovis pipeline parameters (segment --config FILE). Every key is optional: a missing
# key keeps the default shown; an unknown key is an error. Symbols are those of Zhao &
# Cheung 2012 (eq. 6-9, Algorithms 1-2) or of Kim et al.'s codebook where the paper
# defers to it; \"beyond the paper\" marks this implementation's additions.
";

fn section<'a>(root: &'a toml::Table, path: &str) -> Option<&'a toml::Table> {
    let mut t = root;
    for part in path.split('.') {
        t = t.get(part)?.as_table()?;
    }
    Some(t)
}

/// A value as TOML; an `f32` field (widened to `f64` by serialisation) is written in its
/// shortest `f32` form (`0.02`, not `0.019999999552965164`), which parses back exactly.
fn value(v: &toml::Value) -> String {
    match v.as_float() {
        Some(f) if f.is_finite() && f64::from(f as f32) == f => {
            let s = format!("{:?}", f as f32);
            if s.contains(['.', 'e', 'E']) {
                s
            } else {
                format!("{s}.0")
            }
        }
        _ => v.to_string(),
    }
}

/// The commented TOML of `cfg`.
pub fn commented_toml(cfg: &PipelineConfig) -> String {
    let root: toml::Table = toml::Table::try_from(cfg).unwrap_or_default();
    let mut out = String::from(HEADER);
    let mut sections: Vec<&str> = DOC.iter().map(|d| d.0).collect();
    sections.dedup();
    for sec in sections {
        let Some(table) = section(&root, sec) else {
            continue;
        };
        out += &format!("\n[{sec}]\n");
        let docs: Vec<&(&str, &str, &str)> = DOC.iter().filter(|d| d.0 == sec).collect();
        // In the table's order of meaning; keys it lacks a comment for come last, marked.
        let mut keys: Vec<(&String, &str)> = Vec::new();
        for d in &docs {
            for k in table.keys() {
                if (d.1 == k || d.1 == "*") && !keys.iter().any(|(x, _)| *x == k) {
                    keys.push((k, d.2));
                }
            }
        }
        for k in table.keys() {
            if !keys.iter().any(|(x, _)| *x == k) {
                keys.push((k, "(undocumented)"));
            }
        }
        for (k, comment) in keys {
            let v = &table[k.as_str()];
            if v.is_table() {
                continue; // a sub-section, written on its own
            }
            out += &format!("{k} = {}  # {comment}\n", value(v));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every (section, key) of the serialised config.
    fn keys(t: &toml::Table, prefix: &str, out: &mut Vec<(String, String)>) {
        for (k, v) in t {
            match v.as_table() {
                Some(sub) => keys(
                    sub,
                    &if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    },
                    out,
                ),
                None => out.push((prefix.to_string(), k.clone())),
            }
        }
    }

    #[test]
    fn parses_back_to_the_defaults() {
        let text = commented_toml(&PipelineConfig::default());
        let back = PipelineConfig::from_toml(&text, "printed defaults").unwrap();
        assert_eq!(back, PipelineConfig::default());
    }

    #[test]
    fn every_key_is_printed_with_a_comment() {
        let cfg = PipelineConfig::default();
        let text = commented_toml(&cfg);
        let mut all = Vec::new();
        keys(&toml::Table::try_from(cfg).unwrap(), "", &mut all);
        assert!(all.len() >= 40, "{all:?}");
        let mut current = String::new();
        let mut seen = Vec::new();
        for line in text.lines() {
            if let Some(sec) = line.strip_prefix('[') {
                current = sec.trim_end_matches(']').to_string();
            } else if let Some((k, rest)) = line.split_once(" = ") {
                if line.starts_with('#') {
                    continue;
                }
                let (_, comment) = rest.split_once("  # ").expect(line);
                assert!(
                    comment.len() > 10 && !comment.contains("undocumented"),
                    "{line}"
                );
                seen.push((current.clone(), k.to_string()));
            }
        }
        for k in &all {
            assert!(seen.contains(k), "{k:?} not printed");
        }
        assert_eq!(seen.len(), all.len());
        // No comment names a key the struct no longer has.
        for (sec, key, _) in DOC {
            assert!(
                *key == "*" || all.iter().any(|(s, k)| s == sec && k == key),
                "stale doc entry {sec}.{key}"
            );
        }
    }

    #[test]
    fn symbols_of_the_paper_are_given() {
        let text = commented_toml(&PipelineConfig::default());
        for needle in [
            "z_threshold = 2.0  # ε₂, eq. 8",
            "ε₂′",
            "ε₃, eq. 9",
            "α, eq. 6",
            "ε₁, eq. 7",
            "a, eq. 7",
        ] {
            assert!(text.contains(needle), "{needle}");
        }
    }
}
