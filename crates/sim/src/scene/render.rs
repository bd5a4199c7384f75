//! The ray-cast renderer of the benchmark scenes (§7): both cameras of the rig see the same
//! 3-D world; colour and thermal are shaded independently. See the module doc of
//! [`super`] for the shading model and the ground-truth rule.

use super::geometry::{fbm, hash3, intersect, mix64, occludes, room_exit, Prim};
use super::person::{pose_body, Body, BodyPart, Person};
use super::room::{prop_albedo, room_albedo, room_temperature, ChairPart, PropKind};
use super::truth::PersonTruth;
use super::{Scene, ThermalBits};
use image::{GrayImage, ImageBuffer, Luma, RgbImage};
use nalgebra::{Point3, Vector3};
use rayon::prelude::*;
use thermovis::geom::{Camera, Pt, Space};
use thermovis::rng::Rng;

/// Largest supported `supersample` (4 → 16 samples a pixel); larger values are clamped.
pub const MAX_SUPERSAMPLE: u32 = 4;
/// A chair point counts as "warm" in the warm-chair masks above this warming, °C.
pub const WARM_CHAIR_MASK_C: f64 = 1.0;
/// Offset of a shadow ray's origin along the surface normal, metres.
const SHADOW_OFFSET_M: f64 = 1e-4;
/// Specular strength of skin (the face).
pub const SKIN_GLOSS: f32 = 0.15;
/// Ground-truth value of a "don't care" pixel.
pub const DONT_CARE: u8 = 128;

/// A thermal frame in the scene's bit depth.
#[derive(Debug, Clone, PartialEq)]
pub enum ThermalImage {
    Eight(GrayImage),
    Sixteen(ImageBuffer<Luma<u16>, Vec<u16>>),
}

impl ThermalImage {
    /// The frame as the background models take it.
    pub fn as_frame(&self) -> thermovis::bgs::ThermalFrame<'_> {
        match self {
            ThermalImage::Eight(i) => thermovis::bgs::ThermalFrame::U8(i),
            ThermalImage::Sixteen(i) => thermovis::bgs::ThermalFrame::U16(i),
        }
    }

    pub fn dimensions(&self) -> (u32, u32) {
        match self {
            ThermalImage::Eight(i) => i.dimensions(),
            ThermalImage::Sixteen(i) => i.dimensions(),
        }
    }
}

/// Everything rendered for one frame.
#[derive(Debug, Clone)]
pub struct RenderedFrame {
    pub stem: String,
    /// True for an empty-scene (background) frame.
    pub background: bool,
    pub time_s: f64,
    pub color: RgbImage,
    pub thermal: ThermalImage,
    /// Thermal frame in °C (after blur and noise, before quantisation), row-major.
    pub thermal_c: Vec<f32>,
    /// Colour-view person mask (0/255, 128 = don't care if enabled).
    pub gt_color: GrayImage,
    /// Thermal-view person mask.
    pub gt_thermal: GrayImage,
    /// Colour view: background pixels darkened by a person's cast shadow (≥ 50 % of samples).
    pub shadow_color: GrayImage,
    /// Colour view: background pixels brightened by the scene's light patch (≥ 50 % of
    /// samples; empty without one).
    pub highlight_color: GrayImage,
    /// Colour view: pixels of a chair warmer than ambient by more than [`WARM_CHAIR_MASK_C`].
    pub warm_chair_color: GrayImage,
    /// Thermal view: the same in thermal pixels.
    pub warm_chair_thermal: GrayImage,
    /// Colour view: index into `people` + 1 of the person owning each foreground pixel, 0 else.
    pub labels_color: GrayImage,
    pub people: Vec<PersonTruth>,
}

/// Both background models trained on rendered empty-scene frames with default settings, as
/// the benches and the scene tests start their pipelines.
pub fn train_default_models(
    background: &[RenderedFrame],
) -> thermovis::Result<(thermovis::bgs::CodebookModel, thermovis::bgs::ThermalModel)> {
    train_models(background, &Default::default(), &Default::default())
}

/// The two background models trained on the background frames with the given parameters.
pub fn train_models(
    background: &[RenderedFrame],
    codebook: &thermovis::bgs::CodebookConfig,
    thermal: &thermovis::bgs::ThermalConfig,
) -> thermovis::Result<(thermovis::bgs::CodebookModel, thermovis::bgs::ThermalModel)> {
    use thermovis::bgs::{CodebookModel, ColorFrame, ThermalFrame, ThermalModel};
    let cf: Vec<ColorFrame> = background
        .iter()
        .map(|f| ColorFrame::Rgb(&f.color))
        .collect();
    let tf: Vec<ThermalFrame> = background.iter().map(|f| f.thermal.as_frame()).collect();
    Ok((
        CodebookModel::train(*codebook, &cf)?,
        ThermalModel::train(*thermal, &tf)?,
    ))
}

#[derive(Debug, Clone, Copy)]
enum Surf {
    Room { axis: usize, far: bool },
    Chair { i: usize, part: ChairPart },
    Prop { i: usize },
    Person { b: usize, part: BodyPart },
}

#[derive(Debug, Clone, Copy)]
struct Hit {
    t: f64,
    n: Vector3<f64>,
    surf: Surf,
}

/// Per-sample ray directions of one camera, row-major by pixel then sample.
struct RayTable {
    origin: Point3<f64>,
    dirs: Vec<Vector3<f64>>,
    /// Distance to the static scene along each ray.
    static_t: Vec<f64>,
    width: u32,
    height: u32,
}

impl RayTable {
    fn new<S: Space>(cam: &Camera<S>, size: [u32; 2], ss: u32) -> Self {
        let mut dirs = Vec::with_capacity((size[0] * size[1] * ss * ss) as usize);
        for y in 0..size[1] {
            for x in 0..size[0] {
                for sy in 0..ss {
                    for sx in 0..ss {
                        let (ox, oy) = sample_offset(sx, sy, ss);
                        let ideal = cam.undistort(Pt::new(x as f64 + ox, y as f64 + oy));
                        dirs.push(cam.ray_ideal(ideal).normalize());
                    }
                }
            }
        }
        RayTable {
            origin: cam.centre(),
            static_t: vec![0.0; dirs.len()],
            dirs,
            width: size[0],
            height: size[1],
        }
    }
}

/// Renders frames of a [`Scene`]; holds the precomputed rays of both cameras.
pub struct Renderer<'a> {
    scene: &'a Scene,
    ss: u32,
    color_rays: RayTable,
    thermal_rays: RayTable,
    chair_boxes: Vec<(Prim, Vec<(Prim, ChairPart)>)>,
    /// Lighting of the static scene per colour sample (people are added per frame).
    color_static: Vec<Lit>,
    /// Temperature of the static scene per thermal sample.
    thermal_static: Vec<ThermalHit>,
}

/// Origin, unit direction, static-scene distance and raw image position of a thermal sample.
pub type ThermalSample = (
    Point3<f64>,
    Vector3<f64>,
    f64,
    Pt<thermovis::geom::ThermalPx>,
);

/// One colour pixel's results: colour, ground truth, owner label, shadow, warm-chair and
/// highlight masks.
type ColorPx8 = ([f32; 3], u8, u8, u8, u8, u8);

/// Colour lighting of a hit, split so that a person's shadow can be applied later:
/// `colour = gain · (base + lit_add · visibility)`.
#[derive(Debug, Clone, Copy)]
struct Lit {
    base: [f32; 3],
    lit_add: [f32; 3],
    /// Shadow-ray origin, direction to the light and distance.
    so: Point3<f64>,
    l: Vector3<f64>,
    dist: f64,
    /// Faces the light and no chair or prop is in the way.
    static_lit: bool,
    /// Chair index and contact weight when the hit is on a chair.
    warm: Option<(usize, f64)>,
}

/// Thermal value of a hit; chairs' warmth is added per frame.
#[derive(Debug, Clone, Copy)]
enum ThermalHit {
    Fixed(f64),
    Chair {
        base_c: f64,
        chair: usize,
        contact: f64,
    },
    Person(f64, usize),
}

/// The dynamic state of one instant.
struct World<'a> {
    bodies: Vec<Body>,
    persons: Vec<&'a Person>,
    warmth: Vec<f64>,
    gain: [f32; 3],
    /// The light patch, where it is lit at this instant.
    patch: Option<super::LightPatch>,
}

struct ColorSample {
    rgb: [f32; 3],
    person: Option<usize>,
    shadow: bool,
    warm: bool,
    /// Lit by the light patch.
    patch: bool,
}

fn mul(a: [f32; 3], k: f32) -> [f32; 3] {
    a.map(|v| v * k)
}

impl<'a> Renderer<'a> {
    pub fn new(scene: &'a Scene) -> Self {
        let ss = scene.supersample.clamp(1, MAX_SUPERSAMPLE);
        let floor_y = scene.room.max.y;
        let mut r = Renderer {
            scene,
            ss,
            color_rays: RayTable::new(&scene.rig.color, scene.rig.color_size, ss),
            thermal_rays: RayTable::new(&scene.rig.thermal, scene.rig.thermal_size, ss),
            chair_boxes: scene
                .chairs
                .iter()
                .map(|c| (c.bound(floor_y), c.boxes(floor_y)))
                .collect(),
            color_static: Vec::new(),
            thermal_static: Vec::new(),
        };
        // The static scene is the same in every frame: trace and light it once.
        let empty = r.world(0.0, None, [1.0; 3]);
        let cr = &r.color_rays;
        let (ct, cl): (Vec<f64>, Vec<Lit>) = cr
            .dirs
            .par_iter()
            .map(|d| {
                let hit = r.trace_static(&cr.origin, d);
                (hit.t, r.light_hit(&empty, &hit, &cr.origin, d))
            })
            .unzip();
        let tr = &r.thermal_rays;
        let (tt, tl): (Vec<f64>, Vec<ThermalHit>) = tr
            .dirs
            .par_iter()
            .map(|d| {
                let hit = r.trace_static(&tr.origin, d);
                (hit.t, r.thermal_hit(&empty, &hit, &tr.origin, d))
            })
            .unzip();
        r.color_rays.static_t = ct;
        r.color_static = cl;
        r.thermal_rays.static_t = tt;
        r.thermal_static = tl;
        r
    }

    pub fn scene(&self) -> &Scene {
        self.scene
    }

    /// Sample `k` of thermal pixel `(x, y)`: ray origin, unit direction, distance to the
    /// static scene and the raw (distorted) image position it was cast through.
    pub fn thermal_sample(&self, x: u32, y: u32, k: u32) -> Option<ThermalSample> {
        let tr = &self.thermal_rays;
        let nss = self.ss * self.ss;
        if x >= tr.width || y >= tr.height || k >= nss {
            return None;
        }
        let j = ((y * tr.width + x) * nss + k) as usize;
        let (ox, oy) = sample_offset(k % self.ss, k / self.ss, self.ss);
        Some((
            tr.origin,
            tr.dirs[j],
            tr.static_t[j],
            Pt::new(x as f64 + ox, y as f64 + oy),
        ))
    }

    /// The world at time `t`; `frame` is the sequence frame shown (`None`: an empty-scene
    /// frame, where the light patch is never lit).
    fn world(&self, t: f64, frame: Option<usize>, gain: [f32; 3]) -> World<'a> {
        let with_people = frame.is_some();
        let s = self.scene;
        let floor_y = s.room.max.y;
        let mut bodies = Vec::new();
        let mut persons = Vec::new();
        if with_people {
            for p in &s.people {
                if let Some(st) = p.state_at(t, s) {
                    bodies.push(pose_body(&st, floor_y));
                    persons.push(p);
                }
            }
        }
        let warmth = (0..s.chairs.len())
            .map(|i| {
                if with_people {
                    s.chair_warmth(i, t)
                } else {
                    0.0
                }
            })
            .collect();
        let patch = s
            .light_patch
            .filter(|p| frame.is_some_and(|i| (p.frames[0]..p.frames[1]).contains(&i)));
        World {
            bodies,
            persons,
            warmth,
            gain,
            patch,
        }
    }

    /// Nearest hit of the room, chairs and props.
    fn trace_static(&self, o: &Point3<f64>, d: &Vector3<f64>) -> Hit {
        let room = &self.scene.room;
        let (t, axis, far) = room_exit(o, d, &room.min, &room.max).unwrap_or((1e4, 2, true));
        let mut n = Vector3::zeros();
        n[axis] = if far { -1.0 } else { 1.0 };
        let mut best = Hit {
            t,
            n,
            surf: Surf::Room { axis, far },
        };
        for (i, (bound, boxes)) in self.chair_boxes.iter().enumerate() {
            if !occludes(bound, o, d, best.t) {
                continue;
            }
            for (b, part) in boxes {
                if let Some((t, n)) = intersect(b, o, d) {
                    if t < best.t {
                        best = Hit {
                            t,
                            n,
                            surf: Surf::Chair { i, part: *part },
                        };
                    }
                }
            }
        }
        for (i, p) in self.scene.props.iter().enumerate() {
            if let Some((t, n)) = intersect(&p.prim(), o, d) {
                if t < best.t {
                    best = Hit {
                        t,
                        n,
                        surf: Surf::Prop { i },
                    };
                }
            }
        }
        best
    }

    /// Nearest body hit closer than `t_max`.
    fn trace_bodies(
        &self,
        w: &World,
        o: &Point3<f64>,
        d: &Vector3<f64>,
        t_max: f64,
    ) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        for (b, body) in w.bodies.iter().enumerate() {
            if !(inside(&body.bound, o) || occludes(&body.bound, o, d, t_max)) {
                continue;
            }
            for (prim, part) in &body.prims {
                if let Some((t, n)) = intersect(prim, o, d) {
                    if t < best.map_or(t_max, |h| h.t) {
                        best = Some(Hit {
                            t,
                            n,
                            surf: Surf::Person { b, part: *part },
                        });
                    }
                }
            }
        }
        best
    }

    /// Whether a body blocks the segment from `o` along `l` for `dist`.
    fn person_shadowed(&self, w: &World, o: &Point3<f64>, l: &Vector3<f64>, dist: f64) -> bool {
        w.bodies.iter().any(|body| {
            (inside(&body.bound, o) || occludes(&body.bound, o, l, dist))
                && body.prims.iter().any(|(p, _)| occludes(p, o, l, dist))
        })
    }

    /// Whether a chair or prop blocks the segment from `o` along `l` for `dist`.
    fn static_shadowed(&self, o: &Point3<f64>, l: &Vector3<f64>, dist: f64) -> bool {
        let chairs = self.chair_boxes.iter().any(|(bound, boxes)| {
            (inside(bound, o) || occludes(bound, o, l, dist))
                && boxes.iter().any(|(b, _)| occludes(b, o, l, dist))
        });
        chairs
            || self
                .scene
                .props
                .iter()
                .any(|p| occludes(&p.prim(), o, l, dist))
    }

    fn albedo(&self, w: &World, hit: &Hit, p: &Point3<f64>) -> ([f32; 3], f32) {
        let s = self.scene;
        let floor_y = s.room.max.y;
        match hit.surf {
            Surf::Room { axis, far } => {
                let gloss = match (axis, far) {
                    (2, true) => s.room.wall_gloss,
                    (1, true) => s.room.floor_gloss,
                    _ => 0.0,
                };
                (room_albedo(&s.room, s.seed, axis, far, p), gloss)
            }
            Surf::Chair { i, part } => {
                let c = &s.chairs[i];
                let k = if part == ChairPart::Leg { 0.5 } else { 1.0 };
                let tex = 0.9 + 0.1 * fbm(s.seed ^ 0xC4, p.x * 9.0 + p.z * 5.0, p.y * 9.0) as f32;
                (mul(c.colour, k * tex), 0.0)
            }
            Surf::Prop { i } => {
                let pr = &s.props[i];
                let gloss = if pr.kind == PropKind::Whiteboard {
                    0.45
                } else {
                    0.0
                };
                (prop_albedo(pr, p), gloss)
            }
            Surf::Person { b, part } => {
                let body = &w.bodies[b];
                let look = &w.persons[b].look;
                let h = floor_y - p.y;
                let fabric = 0.93
                    + 0.07
                        * hash3(s.seed, (p.x * 200.0) as i64, (p.y * 200.0) as i64, b as i64)
                            as f32;
                let shirt = || {
                    let st = 1.0 - look.stripes * 0.5 * (0.5 + 0.5 * (h * 45.0).sin() as f32);
                    mul(look.shirt, st * fabric)
                };
                let mut gloss = 0.0;
                let c = match part {
                    BodyPart::Head => {
                        if is_hair(body, p) {
                            look.hair
                        } else {
                            // Skin has a faint sheen: people carry small highlights of their own.
                            gloss = SKIN_GLOSS;
                            look.skin
                        }
                    }
                    BodyPart::Torso | BodyPart::UpperArm => shirt(),
                    BodyPart::Forearm => {
                        if look.short_sleeves {
                            look.skin
                        } else {
                            shirt()
                        }
                    }
                    BodyPart::Thigh | BodyPart::Shin => {
                        if h < 0.08 * body_scale(body) {
                            [0.08, 0.07, 0.07]
                        } else {
                            mul(look.trousers, fabric)
                        }
                    }
                };
                (c, gloss)
            }
        }
    }

    /// Lighting of a hit seen along `d` from `o`, split by the shadow term (see [`Lit`]).
    fn light_hit(&self, w: &World, hit: &Hit, o: &Point3<f64>, d: &Vector3<f64>) -> Lit {
        let s = self.scene;
        let p = o + d * hit.t;
        let n = if hit.n.dot(d) > 0.0 { -hit.n } else { hit.n };
        let (albedo, gloss) = self.albedo(w, hit, &p);
        let light = &s.light;
        let lv = light.pos - p;
        let dist = lv.norm();
        let l = lv / dist;
        let ndl = n.dot(&l);
        let fall = (light.ref_dist_m / dist).powf(light.falloff).min(1.5) as f32;
        let mut lit_add = [0.0f32; 3];
        let mut spec = 0.0f32;
        if ndl > 0.0 && gloss > 0.0 {
            let hv = (l - d).normalize();
            spec = gloss * (n.dot(&hv).max(0.0).powf(light.shininess) as f32) * fall;
        }
        let diffuse = light.diffuse * ndl.max(0.0) as f32 * fall;
        let mut base = [0.0f32; 3];
        for c in 0..3 {
            base[c] = light.colour[c] * albedo[c] * light.ambient;
            lit_add[c] = light.colour[c] * (albedo[c] * diffuse + spec);
        }
        let so = p + n * SHADOW_OFFSET_M;
        let static_lit = ndl > 0.0 && !self.static_shadowed(&so, &l, dist);
        let warm = match hit.surf {
            Surf::Chair { i, part } => Some((i, s.chairs[i].contact(part, &p, s.room.max.y))),
            _ => None,
        };
        Lit {
            base,
            lit_add,
            so,
            l,
            dist,
            static_lit,
            warm,
        }
    }

    /// Colour of a sample in the current world, starting from its static precomputation.
    fn shade_color(
        &self,
        w: &World,
        o: &Point3<f64>,
        d: &Vector3<f64>,
        st: &Lit,
        static_t: f64,
    ) -> ColorSample {
        let (lit, person, shadow_ok) = match self.trace_bodies(w, o, d, static_t) {
            Some(hit) => {
                let Surf::Person { b, .. } = hit.surf else {
                    unreachable!("trace_bodies returns people")
                };
                (self.light_hit(w, &hit, o, d), Some(b), false)
            }
            None => (*st, None, true),
        };
        let pers = lit.static_lit && self.person_shadowed(w, &lit.so, &lit.l, lit.dist);
        let vis = if lit.static_lit && !pers { 1.0 } else { 0.0 };
        // The patch adds the light's colour times the albedo (`base` / ambient) on the floor
        // (the shadow ray starts just above it).
        let floor_y = self.scene.room.max.y;
        let ambient = self.scene.light.ambient;
        let patch = w.patch.filter(|p| {
            person.is_none()
                && ambient > 0.0
                && (lit.so.y - floor_y).abs() < 1e-3
                && (p.x[0]..p.x[1]).contains(&lit.so.x)
                && (p.z[0]..p.z[1]).contains(&lit.so.z)
        });
        let extra = patch.map_or(0.0, |p| p.strength / ambient);
        let rgb = [0, 1, 2]
            .map(|c| w.gain[c] * (lit.base[c] + lit.lit_add[c] * vis + lit.base[c] * extra));
        let warm = person.is_none()
            && lit
                .warm
                .is_some_and(|(i, k)| w.warmth[i] * k > WARM_CHAIR_MASK_C);
        ColorSample {
            rgb,
            person,
            shadow: shadow_ok && pers,
            warm,
            patch: patch.is_some(),
        }
    }

    /// Temperature (°C), person index and warm-chair flag of a thermal sample.
    fn thermal_hit(&self, w: &World, hit: &Hit, o: &Point3<f64>, d: &Vector3<f64>) -> ThermalHit {
        let s = self.scene;
        let amb = s.room.ambient_c;
        let floor_y = s.room.max.y;
        let p = o + d * hit.t;
        let _ = w;
        match hit.surf {
            Surf::Room { axis, far } => {
                ThermalHit::Fixed(room_temperature(&s.room, s.seed, axis, far, &p))
            }
            Surf::Chair { i, part } => ThermalHit::Chair {
                base_c: amb - 0.3,
                chair: i,
                contact: s.chairs[i].contact(part, &p, floor_y),
            },
            Surf::Prop { i } => ThermalHit::Fixed(s.props[i].temp_c.unwrap_or(amb - 0.2)),
            Surf::Person { b, part } => {
                let body = &w.bodies[b];
                let heat = &w.persons[b].heat;
                let look = &w.persons[b].look;
                let h = floor_y - p.y;
                let t = match part {
                    BodyPart::Head => {
                        if is_hair(body, &p) {
                            heat.hair_c
                        } else {
                            heat.skin_c
                        }
                    }
                    BodyPart::Torso | BodyPart::UpperArm => heat.clothes_c,
                    BodyPart::Forearm => {
                        if look.short_sleeves {
                            heat.skin_c - 1.0
                        } else {
                            heat.clothes_c + 0.5
                        }
                    }
                    BodyPart::Thigh | BodyPart::Shin => {
                        if h < 0.08 * body_scale(body) {
                            amb + 3.0
                        } else {
                            heat.trousers_c
                        }
                    }
                };
                let facing = hit.n.dot(d).abs();
                let keep = heat.edge_keep + (1.0 - heat.edge_keep) * facing;
                ThermalHit::Person(amb + (t - amb) * keep, b)
            }
        }
    }

    /// Temperature, person index and warm-chair flag of a thermal sample.
    fn shade_thermal(
        &self,
        w: &World,
        o: &Point3<f64>,
        d: &Vector3<f64>,
        st: &ThermalHit,
        static_t: f64,
    ) -> (f64, Option<usize>, bool) {
        let th = match self.trace_bodies(w, o, d, static_t) {
            Some(hit) => self.thermal_hit(w, &hit, o, d),
            None => *st,
        };
        match th {
            ThermalHit::Fixed(t) => (t, None, false),
            ThermalHit::Chair {
                base_c,
                chair,
                contact,
            } => {
                let dt = w.warmth[chair] * contact;
                (base_c + dt, None, dt > WARM_CHAIR_MASK_C)
            }
            ThermalHit::Person(t, b) => (t, Some(b), false),
        }
    }

    /// Frame `i` of the sequence.
    pub fn render_frame(&self, i: usize) -> RenderedFrame {
        let s = self.scene;
        let t = s.time_of(i);
        self.render(t, Some(i), s.gain_of(Some(i)), i as u64, Scene::stem(i))
    }

    /// Background (empty-scene) frame `i`: no people, chairs cold, first-frame illumination,
    /// fresh noise.
    pub fn render_background(&self, i: usize) -> RenderedFrame {
        let s = self.scene;
        self.render(
            0.0,
            None,
            s.gain_of(None),
            1_000_000 + i as u64,
            Scene::stem(i),
        )
    }

    /// The frame at time `t`: sequence frame `frame`, or an empty-scene frame (`None`).
    fn render(
        &self,
        t: f64,
        frame: Option<usize>,
        gain: [f32; 3],
        key: u64,
        stem: String,
    ) -> RenderedFrame {
        let s = self.scene;
        let with_people = frame.is_some();
        let w = self.world(t, frame, gain);
        let nss = (self.ss * self.ss) as usize;
        let half = nss.div_ceil(2);

        // Colour view.
        let cr = &self.color_rays;
        let (cw, ch) = (cr.width as usize, cr.height as usize);
        let rows: Vec<Vec<ColorPx8>> = (0..ch)
            .into_par_iter()
            .map(|y| {
                let mut row = Vec::with_capacity(cw);
                let mut labels = [usize::MAX; 16];
                for x in 0..cw {
                    let base = (y * cw + x) * nss;
                    let mut acc = [0.0f32; 3];
                    let (mut sh, mut warm, mut lit) = (0, 0, 0);
                    for (k, lab) in labels.iter_mut().enumerate().take(nss) {
                        let j = base + k;
                        let smp = self.shade_color(
                            &w,
                            &cr.origin,
                            &cr.dirs[j],
                            &self.color_static[j],
                            cr.static_t[j],
                        );
                        for (a, v) in acc.iter_mut().zip(smp.rgb) {
                            *a += v;
                        }
                        *lab = smp.person.unwrap_or(usize::MAX);
                        sh += smp.shadow as usize;
                        warm += smp.warm as usize;
                        lit += smp.patch as usize;
                    }
                    let (gt, label) = mask_value(&labels[..nss], half, s.mask_dont_care);
                    // Person pixels are never shadow, chair or highlight pixels (2 of 4 samples
                    // could be both).
                    let bg = label == 0;
                    row.push((
                        acc.map(|v| v / nss as f32),
                        gt,
                        label,
                        if bg && sh >= half { 255 } else { 0 },
                        if bg && warm >= half { 255 } else { 0 },
                        if bg && lit >= half { 255 } else { 0 },
                    ));
                }
                row
            })
            .collect();
        let mut rng = Rng::new(mix64(s.seed ^ mix64(key)) ^ 0xC0);
        let sigma = s.color.noise_sigma;
        let mut color = RgbImage::new(cr.width, cr.height);
        let mut gt_color = GrayImage::new(cr.width, cr.height);
        let mut labels_color = GrayImage::new(cr.width, cr.height);
        let mut shadow_color = GrayImage::new(cr.width, cr.height);
        let mut warm_chair_color = GrayImage::new(cr.width, cr.height);
        let mut highlight_color = GrayImage::new(cr.width, cr.height);
        for (y, row) in rows.iter().enumerate() {
            for (x, (rgb, gt, label, sh, warm, lit)) in row.iter().enumerate() {
                let px = rgb.map(|v| {
                    (v as f64 * 255.0 + sigma * rng.normal())
                        .round()
                        .clamp(0.0, 255.0) as u8
                });
                let (x, y) = (x as u32, y as u32);
                color.put_pixel(x, y, image::Rgb(px));
                gt_color.put_pixel(x, y, Luma([*gt]));
                labels_color.put_pixel(x, y, Luma([*label]));
                shadow_color.put_pixel(x, y, Luma([*sh]));
                warm_chair_color.put_pixel(x, y, Luma([*warm]));
                highlight_color.put_pixel(x, y, Luma([*lit]));
            }
        }

        // Thermal view.
        let tr = &self.thermal_rays;
        let (tw, th) = (tr.width as usize, tr.height as usize);
        let trows: Vec<Vec<(f64, u8, u8, u8)>> = (0..th)
            .into_par_iter()
            .map(|y| {
                let mut row = Vec::with_capacity(tw);
                let mut labels = [usize::MAX; 16];
                for x in 0..tw {
                    let base = (y * tw + x) * nss;
                    let (mut acc, mut warm) = (0.0, 0);
                    for (k, lab) in labels.iter_mut().enumerate().take(nss) {
                        let j = base + k;
                        let (tc, who, wm) = self.shade_thermal(
                            &w,
                            &tr.origin,
                            &tr.dirs[j],
                            &self.thermal_static[j],
                            tr.static_t[j],
                        );
                        acc += tc;
                        *lab = who.unwrap_or(usize::MAX);
                        warm += wm as usize;
                    }
                    let (gt, label) = mask_value(&labels[..nss], half, s.mask_dont_care);
                    let warm = if label == 0 && warm >= half { 255 } else { 0 };
                    row.push((acc / nss as f64, gt, label, warm));
                }
                row
            })
            .collect();
        let mut temp: Vec<f64> = trows.iter().flat_map(|r| r.iter().map(|v| v.0)).collect();
        if s.thermal.blur_sigma_px > 0.0 {
            temp = gaussian_blur(&temp, tw, th, s.thermal.blur_sigma_px);
        }
        let mut rng_t = Rng::new(mix64(s.seed ^ mix64(key)) ^ 0x7E);
        for v in temp.iter_mut() {
            *v += s.thermal.noise_c * rng_t.normal();
        }
        let mut gt_thermal = GrayImage::new(tr.width, tr.height);
        let mut labels_thermal = GrayImage::new(tr.width, tr.height);
        let mut warm_chair_thermal = GrayImage::new(tr.width, tr.height);
        for (y, row) in trows.iter().enumerate() {
            for (x, (_, gt, label, warm)) in row.iter().enumerate() {
                let (x, y) = (x as u32, y as u32);
                gt_thermal.put_pixel(x, y, Luma([*gt]));
                labels_thermal.put_pixel(x, y, Luma([*label]));
                warm_chair_thermal.put_pixel(x, y, Luma([*warm]));
            }
        }
        let thermal = match s.thermal.bits {
            ThermalBits::Eight => ThermalImage::Eight(
                GrayImage::from_raw(
                    tr.width,
                    tr.height,
                    temp.iter()
                        .map(|&v| ThermalBits::Eight.encode(v) as u8)
                        .collect(),
                )
                .expect("buffer sized to the image"),
            ),
            ThermalBits::Sixteen => ThermalImage::Sixteen(
                ImageBuffer::from_raw(
                    tr.width,
                    tr.height,
                    temp.iter()
                        .map(|&v| ThermalBits::Sixteen.encode(v))
                        .collect(),
                )
                .expect("buffer sized to the image"),
            ),
        };

        let people = w
            .bodies
            .iter()
            .enumerate()
            .map(|(b, body)| {
                let (bc, nc) = bbox_of(&labels_color, b as u8 + 1);
                let (bt, nt) = bbox_of(&labels_thermal, b as u8 + 1);
                PersonTruth {
                    id: body.id,
                    center_m: [
                        body.torso_centre.x,
                        body.torso_centre.y,
                        body.torso_centre.z,
                    ],
                    bbox_color: bc,
                    bbox_thermal: bt,
                    visible_px_color: nc,
                    visible_px_thermal: nt,
                }
            })
            .collect();
        RenderedFrame {
            stem,
            background: !with_people,
            time_s: t,
            color,
            thermal,
            thermal_c: temp.iter().map(|&v| v as f32).collect(),
            gt_color,
            gt_thermal,
            shadow_color,
            highlight_color,
            warm_chair_color,
            warm_chair_thermal,
            labels_color,
            people,
        }
    }
}

/// Offset of sample `(sx, sy)` of an `ss × ss` grid from the pixel centre.
fn sample_offset(sx: u32, sy: u32, ss: u32) -> (f64, f64) {
    (
        (sx as f64 + 0.5) / ss as f64 - 0.5,
        (sy as f64 + 0.5) / ss as f64 - 0.5,
    )
}

/// True when `o` lies inside the axis-aligned box `b` (other primitives: false).
fn inside(b: &Prim, o: &Point3<f64>) -> bool {
    match b {
        Prim::Aabb { min, max } => (0..3).all(|i| o[i] >= min[i] && o[i] <= max[i]),
        _ => false,
    }
}

fn body_scale(body: &Body) -> f64 {
    match body.prims.get(1) {
        Some((Prim::Sphere { radius, .. }, _)) => radius / 0.11,
        _ => 1.0,
    }
}

/// Hair covers the top and back of the head sphere.
fn is_hair(body: &Body, p: &Point3<f64>) -> bool {
    let Some((Prim::Sphere { centre, radius }, _)) = body.prims.get(1) else {
        return false;
    };
    let rel = p - centre;
    -rel.y > 0.25 * radius || rel.dot(&body.forward) < -0.3 * radius
}

/// Ground-truth value and owner label (index + 1, 0 none) from the per-sample hits. The label
/// follows the ≥ 50 % rule whatever `dont_care` says; with `dont_care`, every partially
/// covered pixel (some but not all samples on a person) reads [`DONT_CARE`].
fn mask_value(labels: &[usize], half: usize, dont_care: bool) -> (u8, u8) {
    let hits = labels.iter().filter(|&&l| l != usize::MAX).count();
    let mut label = 0u8;
    if hits >= half {
        // The person with most samples owns the pixel (first on ties).
        let mut best = (0, usize::MAX);
        for &l in labels {
            if l == usize::MAX {
                continue;
            }
            let c = labels.iter().filter(|&&m| m == l).count();
            if c > best.0 {
                best = (c, l);
            }
        }
        label = (best.1 + 1).min(255) as u8;
    }
    let gt = if dont_care && hits > 0 && hits < labels.len() {
        DONT_CARE
    } else if hits >= half {
        255
    } else {
        0
    };
    (gt, label)
}

/// Bounding box `[x, y, w, h]` and pixel count of label `l`.
fn bbox_of(labels: &GrayImage, l: u8) -> (Option<[u32; 4]>, usize) {
    let (mut x0, mut y0, mut x1, mut y1, mut n) = (u32::MAX, u32::MAX, 0, 0, 0);
    for (x, y, p) in labels.enumerate_pixels() {
        if p.0[0] == l {
            x0 = x0.min(x);
            y0 = y0.min(y);
            x1 = x1.max(x);
            y1 = y1.max(y);
            n += 1;
        }
    }
    if n == 0 {
        (None, 0)
    } else {
        (Some([x0, y0, x1 - x0 + 1, y1 - y0 + 1]), n)
    }
}

/// Separable Gaussian blur with clamp-to-edge borders.
fn gaussian_blur(src: &[f64], w: usize, h: usize, sigma: f64) -> Vec<f64> {
    let r = (3.0 * sigma).ceil() as isize;
    let k: Vec<f64> = (-r..=r)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let sum: f64 = k.iter().sum();
    let k: Vec<f64> = k.iter().map(|v| v / sum).collect();
    let mut tmp = vec![0.0; src.len()];
    for y in 0..h {
        for x in 0..w {
            let mut acc = 0.0;
            for (j, kv) in k.iter().enumerate() {
                let xx = (x as isize + j as isize - r).clamp(0, w as isize - 1) as usize;
                acc += kv * src[y * w + xx];
            }
            tmp[y * w + x] = acc;
        }
    }
    let mut out = vec![0.0; src.len()];
    for y in 0..h {
        for x in 0..w {
            let mut acc = 0.0;
            for (j, kv) in k.iter().enumerate() {
                let yy = (y as isize + j as isize - r).clamp(0, h as isize - 1) as usize;
                acc += kv * tmp[yy * w + x];
            }
            out[y * w + x] = acc;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mask_rule_is_majority_coverage() {
        let n = usize::MAX;
        assert_eq!(mask_value(&[0, 0, n, n], 2, false), (255, 1));
        assert_eq!(mask_value(&[0, n, n, n], 2, false), (0, 0));
        assert_eq!(mask_value(&[0, n, n, n], 2, true), (DONT_CARE, 0));
        assert_eq!(mask_value(&[0, 0, 0, n], 2, true), (DONT_CARE, 1));
        assert_eq!(mask_value(&[0, 0, 0, 0], 2, true), (255, 1));
        assert_eq!(mask_value(&[1, 0, 1, n], 2, false), (255, 2));
        assert_eq!(mask_value(&[n, n, n, n], 2, true), (0, 0));
    }

    #[test]
    fn blur_keeps_constants_and_mass() {
        let v = vec![3.0; 20 * 10];
        assert!(gaussian_blur(&v, 20, 10, 1.2)
            .iter()
            .all(|x| (x - 3.0).abs() < 1e-12));
        let mut d = vec![0.0; 21 * 21];
        d[10 * 21 + 10] = 1.0;
        let b = gaussian_blur(&d, 21, 21, 1.0);
        assert!((b.iter().sum::<f64>() - 1.0).abs() < 1e-9);
        assert!(b[10 * 21 + 10] < 0.2 && b[10 * 21 + 11] > 0.05);
    }
}
