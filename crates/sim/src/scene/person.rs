//! Articulated people for the benchmark scenes of the paper's §7 (people walking toward the
//! cameras, sitting, standing up, writing on a whiteboard, walking behind each other).
//!
//! A body is ten primitives at its true depth: a head sphere, a torso ellipsoid, and upper and
//! lower segments (capsules) of two arms and two legs. Limbs swing in the sagittal plane with a
//! walk phase; a sit blend `s ∈ [0, 1]` bends hips and knees and lowers the pelvis onto a
//! chair seat. Motion is a script of [`Action`]s from a start point; positions are on the floor
//! plane as `[x, z]` (metres, colour camera frame).
//!
//! Reading chosen: people turn instantly to their walking direction and the stand-up/sit-down
//! transitions are a smoothstep blend of the two poses; the paper's videos only need plausible,
//! articulated silhouettes at the right depths, not biomechanics.

use super::geometry::Prim;
use nalgebra::{Point3, Vector3};

/// Pelvis height above the floor when standing, metres.
pub const PELVIS_STANDING_M: f64 = 0.95;
/// Pelvis height above the floor when sitting (seat top 0.46 m plus flesh), metres.
pub const PELVIS_SITTING_M: f64 = 0.53;
/// Distance of one full gait cycle (two steps), metres.
pub const STRIDE_M: f64 = 1.4;
/// How far the sitting pelvis lies behind the standing position (over the seat), metres.
pub const SIT_BACK_M: f64 = 0.25;

/// Body parts, also used to choose texture and temperature.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BodyPart {
    Head,
    Torso,
    UpperArm,
    Forearm,
    Thigh,
    Shin,
}

/// A person's appearance in colour.
#[derive(Debug, Clone, PartialEq)]
pub struct Look {
    /// Shirt/jacket albedo (linear 0–1 RGB).
    pub shirt: [f32; 3],
    /// Trousers albedo.
    pub trousers: [f32; 3],
    pub skin: [f32; 3],
    pub hair: [f32; 3],
    /// Amplitude (0–1) of the shirt's stripe texture; 0 = plain.
    pub stripes: f32,
    /// Forearms bare (skin colour and skin temperature).
    pub short_sleeves: bool,
}

/// A person's thermal signature, °C at a surface seen face-on.
#[derive(Debug, Clone, PartialEq)]
pub struct Heat {
    pub skin_c: f64,
    pub hair_c: f64,
    pub clothes_c: f64,
    pub trousers_c: f64,
    /// Fraction of the contrast to ambient kept at grazing view angles: silhouette edges read
    /// cooler, as a real body's do (emissivity and the body's curvature).
    pub edge_keep: f64,
}

impl Default for Heat {
    fn default() -> Self {
        Heat {
            skin_c: 34.0,
            hair_c: 30.0,
            clothes_c: 30.5,
            trousers_c: 29.0,
            edge_keep: 0.7,
        }
    }
}

/// One step of a person's script.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// Be seated on chair `chair` (index into the scene's chairs) for `secs`, facing the way
    /// the chair faces; jumps to the chair (use at the start of a script or after `SitDown`).
    Sit { chair: usize, secs: f64 },
    /// Move to chair `chair` and sit down on it over `secs`.
    SitDown { chair: usize, secs: f64 },
    /// Stand up in place over `secs`.
    StandUp { secs: f64 },
    /// Walk in a straight line to `to` at `speed` m/s.
    Walk { to: [f64; 2], speed: f64 },
    /// Stand still for `secs` facing `facing` (floor direction `[x, z]`; `None` keeps the
    /// current one); `reach` raises the right arm forward (writing on a board).
    Stand {
        secs: f64,
        facing: Option<[f64; 2]>,
        reach: bool,
    },
}

/// A person in a scene.
#[derive(Debug, Clone, PartialEq)]
pub struct Person {
    /// Identifier written to `truth.json` (1-based by convention).
    pub id: u32,
    /// Floor position `[x, z]` at `appear_at`.
    pub start: [f64; 2],
    /// Facing direction at the start (`[x, z]`, need not be normalised).
    pub facing: [f64; 2],
    /// Scene time (s) at which the person enters; before it they are absent.
    pub appear_at: f64,
    pub actions: Vec<Action>,
    /// The person is gone once the script ends (they walked out of the room); otherwise they
    /// stay in their last state.
    pub leaves_at_end: bool,
    /// Overall height scale (1.0 = 1.75 m).
    pub scale: f64,
    pub look: Look,
    pub heat: Heat,
}

/// A person's pose at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PersonState {
    pub id: u32,
    /// Floor point under the standing pelvis, `[x, z]`.
    pub pos: [f64; 2],
    /// Unit facing direction on the floor.
    pub facing: [f64; 2],
    /// 0 = standing, 1 = seated.
    pub sit: f64,
    /// Gait phase (radians) and swing amplitude (0 standing still, 1 walking).
    pub phase: f64,
    pub swing: f64,
    /// 0–1: right arm raised to a board.
    pub reach: f64,
    /// Chair being sat on (or sat down on / stood up from), if any.
    pub chair: Option<usize>,
    pub scale: f64,
}

fn smooth(t: f64) -> f64 {
    let t = t.clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

fn norm2(v: [f64; 2]) -> [f64; 2] {
    let n = (v[0] * v[0] + v[1] * v[1]).sqrt();
    if n > 1e-12 {
        [v[0] / n, v[1] / n]
    } else {
        [0.0, -1.0]
    }
}

/// Where a person stands to sit on a chair at `seat` facing `facing`.
pub fn standing_spot(seat: [f64; 2], facing: [f64; 2]) -> [f64; 2] {
    [
        seat[0] + facing[0] * SIT_BACK_M,
        seat[1] + facing[1] * SIT_BACK_M,
    ]
}

/// A seat position and facing for chair indices (supplied by the scene).
pub trait Seats {
    fn seat(&self, chair: usize) -> Option<([f64; 2], [f64; 2])>;
}

impl Person {
    fn duration(a: &Action, pos: [f64; 2]) -> f64 {
        match a {
            Action::Sit { secs, .. }
            | Action::SitDown { secs, .. }
            | Action::StandUp { secs }
            | Action::Stand { secs, .. } => secs.max(0.0),
            Action::Walk { to, speed } => {
                let d = ((to[0] - pos[0]).powi(2) + (to[1] - pos[1]).powi(2)).sqrt();
                d / speed.max(1e-6)
            }
        }
    }

    /// Total script length in seconds (with the chairs' positions).
    pub fn script_secs(&self, seats: &dyn Seats) -> f64 {
        let mut pos = self.start;
        let mut total = 0.0;
        for a in &self.actions {
            total += Self::duration(a, pos);
            pos = Self::end_pos(a, pos, seats);
        }
        total
    }

    fn end_pos(a: &Action, pos: [f64; 2], seats: &dyn Seats) -> [f64; 2] {
        match a {
            Action::Sit { chair, .. } | Action::SitDown { chair, .. } => seats
                .seat(*chair)
                .map(|(s, f)| standing_spot(s, f))
                .unwrap_or(pos),
            Action::Walk { to, .. } => *to,
            _ => pos,
        }
    }

    /// Time intervals `[from, to)` (scene seconds) during which chair `chair` is occupied by
    /// this person; `to` is when they begin to stand up (`None`: never vacated).
    pub fn chair_intervals(&self, chair: usize, seats: &dyn Seats) -> Vec<(f64, Option<f64>)> {
        let mut out = Vec::new();
        let mut t = self.appear_at;
        let mut pos = self.start;
        let mut open: Option<f64> = None;
        for a in &self.actions {
            let dur = Self::duration(a, pos);
            match a {
                Action::Sit { chair: c, .. } if *c == chair => {
                    open.get_or_insert(t);
                }
                Action::SitDown { chair: c, .. } if *c == chair => {
                    open.get_or_insert(t + dur);
                }
                Action::Walk { .. } | Action::StandUp { .. } | Action::Stand { .. } => {
                    if let Some(s) = open.take() {
                        out.push((s, Some(t)));
                    }
                }
                _ => {}
            }
            t += dur;
            pos = Self::end_pos(a, pos, seats);
        }
        if let Some(s) = open {
            // Still seated when the script ends: vacated only if the person then vanishes.
            out.push((s, self.leaves_at_end.then_some(t)));
        }
        out
    }

    /// The pose at scene time `t`, or `None` while the person is absent.
    pub fn state_at(&self, t: f64, seats: &dyn Seats) -> Option<PersonState> {
        if t < self.appear_at {
            return None;
        }
        let mut st = PersonState {
            id: self.id,
            pos: self.start,
            facing: norm2(self.facing),
            sit: 0.0,
            phase: 0.0,
            swing: 0.0,
            reach: 0.0,
            chair: None,
            scale: self.scale,
        };
        let mut tau = t - self.appear_at;
        let mut walked = 0.0;
        for a in &self.actions {
            let dur = Self::duration(a, st.pos);
            let f = if dur > 0.0 { (tau / dur).min(1.0) } else { 1.0 };
            st.swing = 0.0;
            st.reach = 0.0;
            match a {
                Action::Sit { chair, .. } => {
                    if let Some((s, fc)) = seats.seat(*chair) {
                        st.pos = standing_spot(s, fc);
                        st.facing = norm2(fc);
                    }
                    st.sit = 1.0;
                    st.chair = Some(*chair);
                }
                Action::SitDown { chair, .. } => {
                    if let Some((s, fc)) = seats.seat(*chair) {
                        let target = standing_spot(s, fc);
                        let g = smooth(f * 2.0); // step in during the first half
                        st.pos = [
                            st.pos[0] + (target[0] - st.pos[0]) * g,
                            st.pos[1] + (target[1] - st.pos[1]) * g,
                        ];
                        st.facing = norm2(fc);
                    }
                    st.sit = smooth(f);
                    st.chair = Some(*chair);
                }
                Action::StandUp { .. } => {
                    st.sit = 1.0 - smooth(f);
                }
                Action::Walk { to, .. } => {
                    let dir = [to[0] - st.pos[0], to[1] - st.pos[1]];
                    let len = (dir[0] * dir[0] + dir[1] * dir[1]).sqrt();
                    if len > 1e-9 {
                        st.facing = norm2(dir);
                    }
                    st.pos = [st.pos[0] + dir[0] * f, st.pos[1] + dir[1] * f];
                    walked += len * f;
                    st.sit = 0.0;
                    st.chair = None;
                    st.swing = if f < 1.0 { 1.0 } else { 0.0 };
                }
                Action::Stand { facing, reach, .. } => {
                    if let Some(fc) = facing {
                        st.facing = norm2(*fc);
                    }
                    if *reach {
                        // Raise over the first 0.4 s, lower over the last 0.4 s.
                        let up = (tau / 0.4).min((dur - tau) / 0.4).clamp(0.0, 1.0);
                        st.reach = smooth(up);
                    }
                    st.chair = None;
                }
            }
            st.phase = std::f64::consts::TAU * walked / STRIDE_M;
            if tau < dur {
                return Some(st);
            }
            tau -= dur;
        }
        st.swing = 0.0;
        st.reach = 0.0;
        (!self.leaves_at_end).then_some(st)
    }
}

/// A posed body: its primitives with their parts, and a bounding sphere.
#[derive(Debug, Clone)]
pub struct Body {
    pub id: u32,
    pub prims: Vec<(Prim, BodyPart)>,
    /// Axis-aligned box containing every primitive (a [`Prim::Aabb`]).
    pub bound: Prim,
    /// Torso centre (the truth's `center_m`).
    pub torso_centre: Point3<f64>,
    /// Floor point under the pelvis and the body's up/forward/right axes, for textures.
    pub origin: Point3<f64>,
    pub forward: Vector3<f64>,
    pub right: Vector3<f64>,
}

/// Build the body of a state. `floor_y` is the floor's y (world y points down).
pub fn pose_body(st: &PersonState, floor_y: f64) -> Body {
    let k = st.scale;
    let up = Vector3::new(0.0, -1.0, 0.0);
    let fwd = Vector3::new(st.facing[0], 0.0, st.facing[1]);
    let right = fwd.cross(&up); // facing +z with y down: right = +x... sign irrelevant here
    let origin = Point3::new(st.pos[0], floor_y, st.pos[1]);
    let s = st.sit;
    let pelvis_h = (PELVIS_STANDING_M + (PELVIS_SITTING_M - PELVIS_STANDING_M) * s) * k;
    let pelvis = origin + up * pelvis_h - fwd * (SIT_BACK_M * s);
    let at = |base: Point3<f64>, lat: f64, h: f64| base + right * (lat * k) + up * (h * k);
    // A limb direction at angle `a` from straight down, positive toward the front.
    let limb = |a: f64| -up * a.cos() + fwd * a.sin();

    let torso_centre = at(pelvis, 0.0, 0.28);
    let mut prims = Vec::with_capacity(10);
    prims.push((
        Prim::Ellipsoid {
            centre: torso_centre,
            axes: [right, up, fwd],
            radii: [0.19 * k, 0.31 * k, 0.12 * k],
        },
        BodyPart::Torso,
    ));
    prims.push((
        Prim::Sphere {
            centre: at(pelvis, 0.0, 0.69) + fwd * (0.02 * k),
            radius: 0.11 * k,
        },
        BodyPart::Head,
    ));
    let swing = st.swing * st.phase.sin();
    for side in [-1.0f64, 1.0] {
        // Arms: opposite to the leg on the same side; the right arm may reach up.
        let arm_swing = -side * 0.35 * swing;
        let reach = if side > 0.0 { st.reach } else { 0.0 };
        let a_upper = arm_swing + (1.9 - arm_swing) * reach + 0.15 * s;
        let a_fore = a_upper + 0.25 + 0.6 * s - 0.1 * reach;
        let shoulder = at(pelvis, side * 0.22, 0.52);
        let elbow = shoulder + limb(a_upper) * (0.29 * k);
        let hand = elbow + limb(a_fore) * (0.27 * k);
        prims.push((
            Prim::Capsule {
                a: shoulder,
                b: elbow,
                radius: 0.052 * k,
            },
            BodyPart::UpperArm,
        ));
        prims.push((
            Prim::Capsule {
                a: elbow,
                b: hand,
                radius: 0.045 * k,
            },
            BodyPart::Forearm,
        ));
        // Legs: swing, knee bends on the forward swing; sitting puts the thigh horizontal.
        let leg_swing = side * 0.4 * swing;
        let knee_bend = 0.35 * st.swing * (0.5 + 0.5 * (st.phase + side * 1.2).sin());
        let a_thigh = leg_swing + (std::f64::consts::FRAC_PI_2 - leg_swing) * s;
        let a_shin = (leg_swing - knee_bend) * (1.0 - s) + 0.05 * s;
        let hip = at(pelvis, side * 0.095, 0.0);
        let knee = hip + limb(a_thigh) * (0.45 * k);
        let foot = knee + limb(a_shin) * (0.44 * k);
        prims.push((
            Prim::Capsule {
                a: hip,
                b: knee,
                radius: 0.075 * k,
            },
            BodyPart::Thigh,
        ));
        prims.push((
            Prim::Capsule {
                a: knee,
                b: foot,
                radius: 0.058 * k,
            },
            BodyPart::Shin,
        ));
    }
    let bound = bounding_box(prims.iter().map(|(p, _)| p));
    Body {
        id: st.id,
        prims,
        bound,
        torso_centre,
        origin,
        forward: fwd,
        right,
    }
}

/// The axis-aligned box containing primitives (slightly padded).
pub fn bounding_box<'a>(prims: impl Iterator<Item = &'a Prim>) -> Prim {
    let mut lo = Vector3::repeat(f64::INFINITY);
    let mut hi = Vector3::repeat(f64::NEG_INFINITY);
    let mut add = |c: Vector3<f64>, e: Vector3<f64>| {
        lo = lo.inf(&(c - e));
        hi = hi.sup(&(c + e));
    };
    for p in prims {
        match *p {
            Prim::Sphere { centre, radius } => add(centre.coords, Vector3::repeat(radius)),
            Prim::Capsule { a, b, radius } => {
                add(a.coords, Vector3::repeat(radius));
                add(b.coords, Vector3::repeat(radius));
            }
            Prim::Ellipsoid {
                centre,
                axes,
                radii,
            } => {
                let e =
                    axes[0].abs() * radii[0] + axes[1].abs() * radii[1] + axes[2].abs() * radii[2];
                add(centre.coords, e);
            }
            Prim::Aabb { min, max } => {
                add(min.coords, Vector3::zeros());
                add(max.coords, Vector3::zeros());
            }
        }
    }
    let pad = Vector3::repeat(1e-3);
    Prim::Aabb {
        min: Point3::from(lo - pad),
        max: Point3::from(hi + pad),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct OneChair;
    impl Seats for OneChair {
        fn seat(&self, chair: usize) -> Option<([f64; 2], [f64; 2])> {
            (chair == 0).then_some(([0.0, 5.0], [0.0, -1.0]))
        }
    }

    fn walker() -> Person {
        Person {
            id: 1,
            start: [0.0, 10.0],
            facing: [0.0, -1.0],
            appear_at: 0.0,
            actions: vec![Action::Walk {
                to: [0.0, 2.0],
                speed: 1.0,
            }],
            leaves_at_end: false,
            scale: 1.0,
            look: Look {
                shirt: [0.5; 3],
                trousers: [0.2; 3],
                skin: [0.8, 0.6, 0.5],
                hair: [0.1; 3],
                stripes: 0.0,
                short_sleeves: false,
            },
            heat: Heat::default(),
        }
    }

    #[test]
    fn walking_moves_and_swings_inside_the_bound() {
        let p = walker();
        let s = p.state_at(4.0, &OneChair).unwrap();
        assert!((s.pos[1] - 6.0).abs() < 1e-12 && s.swing == 1.0);
        let body = pose_body(&s, 1.5);
        assert_eq!(body.prims.len(), 10);
        // Torso centre about 1.23 m above the floor.
        assert!((body.torso_centre.y - (1.5 - 1.23)).abs() < 1e-9);
        for (prim, _) in &body.prims {
            let pts: Vec<Point3<f64>> = match prim {
                Prim::Capsule { a, b, .. } => vec![*a, *b],
                Prim::Sphere { centre, .. } | Prim::Ellipsoid { centre, .. } => vec![*centre],
                Prim::Aabb { min, max } => vec![*min, *max],
            };
            let Prim::Aabb { min, max } = body.bound else {
                panic!("bound is a box")
            };
            for q in pts {
                assert!((0..3).all(|i| q[i] > min[i] && q[i] < max[i]), "{q:?}");
                assert!(q.y <= 1.5 + 1e-9, "below the floor: {q:?}");
            }
        }
        assert!(p.state_at(9.0, &OneChair).unwrap().swing == 0.0);
    }

    #[test]
    fn sitting_then_leaving_gives_a_vacated_chair() {
        let mut p = walker();
        p.start = [3.0, 5.0];
        p.actions = vec![
            Action::Sit {
                chair: 0,
                secs: 2.0,
            },
            Action::StandUp { secs: 1.0 },
            Action::Walk {
                to: [3.0, 5.0],
                speed: 1.0,
            },
        ];
        p.leaves_at_end = true;
        let seated = p.state_at(1.0, &OneChair).unwrap();
        assert_eq!(seated.sit, 1.0);
        let body = pose_body(&seated, 1.5);
        // Seated torso centre is lower than standing and over the seat (behind the spot).
        assert!(body.torso_centre.y > 1.5 - 1.0);
        assert!((body.torso_centre.z - 5.0).abs() < 1e-9);
        assert_eq!(p.chair_intervals(0, &OneChair), vec![(0.0, Some(2.0))]);
        let total = p.script_secs(&OneChair);
        assert!(p.state_at(total + 0.1, &OneChair).is_none());
        assert!(p.state_at(2.5, &OneChair).unwrap().sit > 0.0);
    }
}
