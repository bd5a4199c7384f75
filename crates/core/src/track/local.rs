//! The local blob tracker of one camera (paper §6.1): bounding box and velocity per track, the
//! velocity adapted at rate α (eq. 6), association of each blob to the closest track within a
//! gate, candidate tracks confirmed after K consecutive frames, deletion after M misses, and
//! brief occlusions handled as merge and split.
//!
//! Merge and split follow the paper's earlier work (velocity of the box and texture
//! similarity): when one blob covers the predicted boxes of two or more confirmed tracks, those
//! tracks become `Occluded`, share the blob, and coast on their velocities with their appearance
//! frozen; when separate blobs reappear, the association cost combines the distance to each
//! track's predicted box with the appearance (colour histogram) similarity, so each person
//! gets their own identity back even when their paths crossed.
//!
//! Beyond the paper: a box cut by the image's left or right border moves at the speed of its
//! other edge (see `moved_x`); a person entering the view widens their box, whose centre moves
//! at half their speed, and a track merged on entry would otherwise coast far behind them.
//! Nor does such a box add a vertical step to the velocity estimate (see `moved_y`; the
//! velocity already there decays at the rate α): as a person comes into view, the part
//! of them the image holds changes shape, so its box's top and bottom move with the shape
//! (`stress` seed 8: a walker entering as a head-and-shoulders blob got a velocity 2 px a
//! frame upwards, coasted out of the blob it merged into, and was lost; its occlusion frames
//! split 0 -> 15 of 15). Seeds 1–10 pooled: `stress` FNR 1.85 -> 1.74 %, F1 0.9099 ->
//! 0.9105, occlusions split 113 -> 126 of 140; held-out seeds 11–20: 1.82 -> 1.69 %, 0.9080 ->
//! 0.9096, 138 -> 134 of 140; `whiteboard` figures the same to the printed digits (README).
//!
//! A tracker is a plain value: the two-tier scheme of §6.1 clones it before tier 1 and
//! restores the clone before tier 2.

use serde::{Deserialize, Serialize};

/// An axis-aligned box: top-left corner `(x, y)` and size, in pixels of its view.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct BBox {
    pub x: f64,
    pub y: f64,
    pub w: f64,
    pub h: f64,
}

impl BBox {
    pub fn new(x: f64, y: f64, w: f64, h: f64) -> Self {
        BBox { x, y, w, h }
    }

    pub fn center(&self) -> [f64; 2] {
        [self.x + 0.5 * self.w, self.y + 0.5 * self.h]
    }

    pub fn area(&self) -> f64 {
        self.w.max(0.0) * self.h.max(0.0)
    }

    pub fn translated(&self, dx: f64, dy: f64) -> BBox {
        BBox::new(self.x + dx, self.y + dy, self.w, self.h)
    }

    pub fn intersection_area(&self, o: &BBox) -> f64 {
        let w = (self.x + self.w).min(o.x + o.w) - self.x.max(o.x);
        let h = (self.y + self.h).min(o.y + o.h) - self.y.max(o.y);
        w.max(0.0) * h.max(0.0)
    }

    pub fn iou(&self, o: &BBox) -> f64 {
        let i = self.intersection_area(o);
        let u = self.area() + o.area() - i;
        if u > 0.0 {
            i / u
        } else {
            0.0
        }
    }

    pub fn union(&self, o: &BBox) -> BBox {
        let (x0, y0) = (self.x.min(o.x), self.y.min(o.y));
        let (x1, y1) = (
            (self.x + self.w).max(o.x + o.w),
            (self.y + self.h).max(o.y + o.h),
        );
        BBox::new(x0, y0, x1 - x0, y1 - y0)
    }
}

/// A normalised colour histogram (entries sum to 1) describing a blob's texture.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Appearance(pub Vec<f32>);

impl Appearance {
    /// Bhattacharyya coefficient in [0, 1]; 1 for identical histograms.
    pub fn similarity(&self, o: &Appearance) -> f64 {
        self.0
            .iter()
            .zip(&o.0)
            .map(|(a, b)| ((*a as f64) * (*b as f64)).sqrt())
            .sum::<f64>()
            .min(1.0)
    }
}

/// One blob as the tracker sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    pub bbox: BBox,
    pub appearance: Option<Appearance>,
    /// The box is cut by the image's left, right border: its edge there is the image's, not
    /// the object's.
    pub cut: [bool; 2],
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TrackState {
    /// Seen for fewer than K consecutive frames.
    Candidate,
    /// A formal track.
    Confirmed,
    /// Merged with other tracks into one blob; coasting on its velocity.
    Occluded,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Track {
    pub id: u32,
    pub bbox: BBox,
    /// Pixels per frame.
    pub velocity: [f64; 2],
    /// Frames since the track was created.
    pub age: u32,
    /// Consecutive frames with an observation.
    pub hits: u32,
    /// Consecutive frames without one.
    pub misses: u32,
    pub state: TrackState,
    pub appearance: Option<Appearance>,
    /// The last observed box was cut by the left, right image border.
    #[serde(default)]
    pub cut: [bool; 2],
}

impl Track {
    pub fn predicted(&self) -> BBox {
        self.bbox.translated(self.velocity[0], self.velocity[1])
    }

    pub fn is_confirmed(&self) -> bool {
        self.state != TrackState::Candidate
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LocalTrackerConfig {
    /// α of eq. 6: weight of the previous velocity.
    pub alpha: f64,
    /// Gate: largest centre distance for an association, as a multiple of the track box's
    /// diagonal (so that near, large people get a proportionally larger gate) ...
    pub gate_diagonals: f64,
    /// ... but never less than this many pixels.
    pub gate_min_px: f64,
    /// K: consecutive frames for a candidate to become confirmed.
    pub confirm_frames: u32,
    /// M: missed frames after which a confirmed track is deleted.
    pub max_misses: u32,
    /// Weight of appearance dissimilarity in the association cost, in box diagonals.
    pub appearance_weight: f64,
    /// A blob merges two tracks when it covers this fraction of each predicted box.
    pub merge_cover: f64,
    /// ... and a track already occluded stays in a merged blob that covers this fraction of
    /// its predicted box (beyond the paper: a coasting box drifts from the person it stands
    /// for, and dropping out of the blob loses them until they reappear alone).
    pub stay_cover: f64,
}

impl Default for LocalTrackerConfig {
    fn default() -> Self {
        LocalTrackerConfig {
            alpha: 0.7,
            gate_diagonals: 0.75,
            gate_min_px: 12.0,
            confirm_frames: 3,
            max_misses: 8,
            appearance_weight: 1.0,
            merge_cover: 0.5,
            stay_cover: 0.25,
        }
    }
}

/// The tracker of one camera.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LocalTracker {
    tracks: Vec<Track>,
    next_id: u32,
    cfg: LocalTrackerConfig,
}

impl LocalTracker {
    pub fn new(cfg: LocalTrackerConfig) -> Self {
        LocalTracker {
            tracks: Vec::new(),
            next_id: 1,
            cfg,
        }
    }

    pub fn tracks(&self) -> &[Track] {
        &self.tracks
    }

    pub fn track(&self, id: u32) -> Option<&Track> {
        self.tracks.iter().find(|t| t.id == id)
    }

    fn gate(&self, t: &Track) -> f64 {
        (self.cfg.gate_diagonals * t.bbox.w.hypot(t.bbox.h)).max(self.cfg.gate_min_px)
    }

    /// One frame: associates the observations and updates every track. Returns, per
    /// observation, the ids of the tracks it belongs to (one, or several for a merged blob).
    pub fn update(&mut self, obs: &[Observation]) -> Vec<Vec<u32>> {
        let mut owners: Vec<Vec<u32>> = vec![Vec::new(); obs.len()];
        let mut track_obs: Vec<Option<usize>> = vec![None; self.tracks.len()];
        let predicted: Vec<BBox> = self.tracks.iter().map(Track::predicted).collect();

        // Greedy association on cost, lowest first.
        let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
        for (ti, t) in self.tracks.iter().enumerate() {
            let pc = predicted[ti].center();
            let diag = t.bbox.w.hypot(t.bbox.h).max(1.0);
            for (oi, o) in obs.iter().enumerate() {
                let oc = o.bbox.center();
                let dist = (pc[0] - oc[0]).hypot(pc[1] - oc[1]);
                if dist > self.gate(t) {
                    continue;
                }
                let sim = match (&t.appearance, &o.appearance) {
                    (Some(a), Some(b)) => a.similarity(b),
                    _ => 1.0,
                };
                let cost = dist + self.cfg.appearance_weight * diag * (1.0 - sim);
                pairs.push((cost, ti, oi));
            }
        }
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
        for &(_, ti, oi) in &pairs {
            if track_obs[ti].is_none() && owners[oi].is_empty() {
                track_obs[ti] = Some(oi);
                owners[oi].push(self.tracks[ti].id);
            }
        }

        // Merge: a confirmed track left without a blob whose predicted box is mostly covered by
        // a blob that already explains another confirmed track joins that blob as occluded (an
        // occluded one stays while the blob covers `stay_cover` of its box).
        let mut occluded = vec![false; self.tracks.len()];
        for ti in 0..self.tracks.len() {
            if track_obs[ti].is_some() || !self.tracks[ti].is_confirmed() {
                continue;
            }
            let p = predicted[ti];
            let need = if self.tracks[ti].state == TrackState::Occluded {
                self.cfg.stay_cover
            } else {
                self.cfg.merge_cover
            };
            let best = obs
                .iter()
                .enumerate()
                .filter(|(oi, _)| !owners[*oi].is_empty())
                .map(|(oi, o)| (oi, o.bbox.intersection_area(&p) / p.area().max(1e-9)))
                .filter(|(_, cover)| *cover >= need)
                .max_by(|a, b| a.1.total_cmp(&b.1));
            if let Some((oi, _)) = best {
                occluded[ti] = true;
                track_obs[ti] = Some(oi);
                owners[oi].push(self.tracks[ti].id);
            }
        }
        // The track that first owned a merged blob is occluded too.
        for o in owners.iter().filter(|o| o.len() > 1) {
            for id in o {
                if let Some(ti) = self.tracks.iter().position(|t| t.id == *id) {
                    occluded[ti] = true;
                }
            }
        }

        // Update tracks.
        let alpha = self.cfg.alpha;
        for (ti, t) in self.tracks.iter_mut().enumerate() {
            t.age += 1;
            match track_obs[ti] {
                Some(oi) if occluded[ti] => {
                    // Coast inside the merged blob: keep size and appearance, move by velocity,
                    // clamped to stay within the blob.
                    let b = obs[oi].bbox;
                    let mut p = predicted[ti];
                    p.x = p.x.clamp(b.x, (b.x + b.w - p.w).max(b.x));
                    p.y = p.y.clamp(b.y, (b.y + b.h - p.h).max(b.y));
                    t.bbox = p;
                    t.state = TrackState::Occluded;
                    t.misses = 0;
                }
                Some(oi) => {
                    let o = &obs[oi];
                    let v_hat = [moved_x(t, o), moved_y(t, o)];
                    t.velocity = [
                        alpha * t.velocity[0] + (1.0 - alpha) * v_hat[0],
                        alpha * t.velocity[1] + (1.0 - alpha) * v_hat[1],
                    ];
                    t.bbox = o.bbox;
                    t.cut = o.cut;
                    t.hits += 1;
                    t.misses = 0;
                    if let Some(a) = &o.appearance {
                        t.appearance = Some(a.clone());
                    }
                    t.state = match t.state {
                        TrackState::Candidate if t.hits >= self.cfg.confirm_frames => {
                            TrackState::Confirmed
                        }
                        TrackState::Candidate => TrackState::Candidate,
                        _ => TrackState::Confirmed,
                    };
                }
                None => {
                    t.bbox = predicted[ti];
                    t.hits = 0;
                    t.misses += 1;
                }
            }
        }
        let max_misses = self.cfg.max_misses;
        self.tracks.retain(|t| match t.state {
            TrackState::Candidate => t.misses == 0,
            _ => t.misses <= max_misses,
        });

        // New candidates for blobs nobody explains.
        for (oi, o) in obs.iter().enumerate() {
            if owners[oi].is_empty() {
                let id = self.next_id;
                self.next_id += 1;
                let state = if self.cfg.confirm_frames <= 1 {
                    TrackState::Confirmed
                } else {
                    TrackState::Candidate
                };
                self.tracks.push(Track {
                    id,
                    bbox: o.bbox,
                    velocity: [0.0, 0.0],
                    age: 0,
                    hits: 1,
                    misses: 0,
                    state,
                    appearance: o.appearance.clone(),
                    cut: o.cut,
                });
                owners[oi].push(id);
            }
        }
        owners
    }
}

/// How far an object moved across the image between its track's box and a new observation.
/// A box that grows out of (or shrinks into) an image border moves at half the object's speed
/// (a person entering at the left edge widens the box, and its centre, by half their step), so
/// the horizontal step is read from the edge no border cuts, in either box, and from the
/// centre when neither or both borders cut.
fn moved_x(t: &Track, o: &Observation) -> f64 {
    let (a, b) = (&t.bbox, &o.bbox);
    match (t.cut[0] || o.cut[0], t.cut[1] || o.cut[1]) {
        (true, false) => (b.x + b.w) - (a.x + a.w),
        (false, true) => b.x - a.x,
        _ => b.center()[0] - a.center()[0],
    }
}

/// The vertical move of a track's box to an observation: that of its centre, except for a box
/// cut by the image's left or right border (in this frame or the last), which does not move
/// vertically (its top and bottom follow the visible part's shape; see the module doc).
fn moved_y(t: &Track, o: &Observation) -> f64 {
    let cut = t.cut[0] || t.cut[1] || o.cut[0] || o.cut[1];
    if cut {
        0.0
    } else {
        o.bbox.center()[1] - t.bbox.center()[1]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ob(x: f64, y: f64) -> Observation {
        Observation {
            bbox: BBox::new(x, y, 20.0, 50.0),
            appearance: None,
            cut: [false; 2],
        }
    }

    fn ob_app(x: f64, y: f64, hue: usize) -> Observation {
        let mut h = vec![0.0f32; 4];
        h[hue] = 1.0;
        Observation {
            bbox: BBox::new(x, y, 20.0, 50.0),
            appearance: Some(Appearance(h)),
            cut: [false; 2],
        }
    }

    #[test]
    fn candidate_confirms_after_k_frames_and_dies_after_m_misses() {
        let cfg = LocalTrackerConfig::default();
        let mut tr = LocalTracker::new(cfg);
        for i in 0..cfg.confirm_frames {
            let ids = tr.update(&[ob(10.0 + 2.0 * i as f64, 10.0)]);
            assert_eq!(ids, vec![vec![1]]);
        }
        assert_eq!(tr.tracks()[0].state, TrackState::Confirmed);
        // Velocity follows eq. 6 towards 2 px/frame.
        assert!(tr.tracks()[0].velocity[0] > 0.5);
        for _ in 0..cfg.max_misses {
            tr.update(&[]);
            assert_eq!(tr.tracks().len(), 1);
        }
        tr.update(&[]);
        assert!(tr.tracks().is_empty());
    }

    #[test]
    fn a_person_entering_at_the_border_moves_at_their_inner_edges_speed() {
        let cfg = LocalTrackerConfig {
            alpha: 0.0,
            ..LocalTrackerConfig::default()
        };
        let mut tr = LocalTracker::new(cfg);
        // Entering at the left border at 3 px/frame: the box widens by 3, its centre moves 1.5.
        for (i, w) in [4.0, 7.0, 10.0].into_iter().enumerate() {
            let ids = tr.update(&[Observation {
                bbox: BBox::new(0.0, 10.0, w, 50.0),
                appearance: None,
                cut: [true, false],
            }]);
            assert_eq!(ids, vec![vec![1]], "frame {i}");
        }
        assert!((tr.tracks()[0].velocity[0] - 3.0).abs() < 1e-9);
        // Wholly inside: the right edge moved 3 px more (the last box was cut); then the
        // centre rules.
        let inside = |x: f64| Observation {
            bbox: BBox::new(x, 10.0, 12.0, 50.0),
            appearance: None,
            cut: [false; 2],
        };
        tr.update(&[inside(1.0)]);
        assert!((tr.tracks()[0].velocity[0] - 3.0).abs() < 1e-9);
        tr.update(&[inside(3.0)]);
        assert!((tr.tracks()[0].velocity[0] - 2.0).abs() < 1e-9);
        // Leaving at the right border: the left edge is the object's.
        let mut tr = LocalTracker::new(cfg);
        for x in [100.0, 102.0] {
            tr.update(&[Observation {
                bbox: BBox::new(x, 10.0, 120.0 - x, 50.0),
                appearance: None,
                cut: [false, true],
            }]);
        }
        assert!((tr.tracks()[0].velocity[0] - 2.0).abs() < 1e-9);
    }

    #[test]
    fn a_box_cut_by_the_border_does_not_move_vertically() {
        let cfg = LocalTrackerConfig {
            alpha: 0.0,
            ..LocalTrackerConfig::default()
        };
        // Entering at the left border while more of the person comes into view: the box's
        // top rises 4 px a frame, its centre 2; that is shape, not motion.
        let mut tr = LocalTracker::new(cfg);
        for (k, y) in [40.0, 36.0, 32.0].into_iter().enumerate() {
            tr.update(&[Observation {
                bbox: BBox::new(0.0, y, 6.0 + 2.0 * k as f64, 60.0 - y),
                appearance: None,
                cut: [true, false],
            }]);
        }
        assert_eq!(tr.tracks()[0].velocity[1], 0.0);
        assert!((tr.tracks()[0].velocity[0] - 2.0).abs() < 1e-9);
        // Inside the image the centre's vertical move counts (the last box was cut: not yet).
        let inside = |y: f64| Observation {
            bbox: BBox::new(20.0, y, 12.0, 40.0),
            appearance: None,
            cut: [false; 2],
        };
        tr.update(&[inside(20.0)]);
        assert_eq!(tr.tracks()[0].velocity[1], 0.0);
        tr.update(&[inside(23.0)]);
        assert!((tr.tracks()[0].velocity[1] - 3.0).abs() < 1e-9);
    }

    #[test]
    fn a_box_reaching_the_right_border_smooths_its_vertical_velocity_towards_zero() {
        let mut tr = LocalTracker::new(LocalTrackerConfig {
            alpha: 0.5,
            ..LocalTrackerConfig::default()
        });
        let at = |y: f64, cut: [bool; 2]| Observation {
            bbox: BBox::new(100.0, y, 12.0, 40.0),
            appearance: None,
            cut,
        };
        // Inside, walking down 3 px a frame: vy 0 -> 1.5.
        tr.update(&[at(10.0, [false; 2])]);
        tr.update(&[at(13.0, [false; 2])]);
        assert!((tr.tracks()[0].velocity[1] - 1.5).abs() < 1e-9);
        // Now cut by the right border (only the observation is): its centre's 3 px count as 0,
        // and the estimate is smoothed towards that, not zeroed.
        tr.update(&[at(16.0, [false, true])]);
        assert!((tr.tracks()[0].velocity[1] - 0.75).abs() < 1e-9);
    }

    #[test]
    fn an_occluded_track_stays_in_its_blob_while_the_blob_covers_stay_cover_of_it() {
        let run = |stay_cover: f64| {
            let mut tr = LocalTracker::new(LocalTrackerConfig {
                stay_cover,
                ..LocalTrackerConfig::default()
            });
            // Two people 40 px apart, confirmed, then one blob over both.
            for _ in 0..3 {
                tr.update(&[ob(0.0, 10.0), ob(40.0, 10.0)]);
            }
            let blob = |x0: f64, x1: f64| Observation {
                bbox: BBox::new(x0, 10.0, x1 - x0, 50.0),
                appearance: None,
                cut: [false; 2],
            };
            let merged = tr.update(&[blob(0.0, 60.0)]);
            assert_eq!(merged.len(), 1);
            assert_eq!(merged[0].len(), 2);
            // The blob shrinks to B's side: it covers 30 % of A's box (x 0–20).
            tr.update(&[blob(14.0, 60.0)])
        };
        assert_eq!(run(0.25)[0].len(), 2, "A stays occluded in the blob");
        assert_eq!(run(0.5)[0].len(), 1, "A drops out of the blob");
    }

    #[test]
    fn a_one_frame_blob_never_becomes_a_track() {
        let mut tr = LocalTracker::new(LocalTrackerConfig::default());
        tr.update(&[ob(10.0, 10.0), ob(200.0, 10.0)]);
        for i in 1..5 {
            tr.update(&[ob(10.0 + i as f64, 10.0)]);
        }
        assert_eq!(tr.tracks().len(), 1);
        assert_eq!(tr.tracks()[0].id, 1);
    }

    #[test]
    fn crossing_people_keep_their_identities_through_a_merge() {
        let mut tr = LocalTracker::new(LocalTrackerConfig::default());
        // A walks right from x=0, B walks left from x=120, 4 px/frame each; they meet near x=60.
        let mut merged_seen = false;
        for f in 0..31 {
            let (xa, xb) = (4.0 * f as f64, 120.0 - 4.0 * f as f64);
            let obs = if (xa - xb).abs() < 20.0 {
                merged_seen = true;
                let u = ob_app(xa, 10.0, 0).bbox.union(&ob_app(xb, 10.0, 1).bbox);
                vec![Observation {
                    bbox: u,
                    appearance: None,
                    cut: [false; 2],
                }]
            } else {
                vec![ob_app(xa, 10.0, 0), ob_app(xb, 10.0, 1)]
            };
            let ids = tr.update(&obs);
            if obs.len() == 1 && f > 5 {
                assert_eq!(
                    ids[0].len(),
                    2,
                    "frame {f}: merged blob explains both tracks"
                );
            }
        }
        assert!(merged_seen);
        // After the split, A (hue 0) is to the right of B and keeps id 1.
        let a = tr.track(1).unwrap();
        let b = tr.track(2).unwrap();
        assert!(a.bbox.x > b.bbox.x, "identities swapped: {a:?} {b:?}");
        assert_eq!(a.state, TrackState::Confirmed);
        assert_eq!(tr.tracks().iter().filter(|t| t.is_confirmed()).count(), 2);
    }
}
