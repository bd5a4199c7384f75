//! The static part of a benchmark scene (§7's hallway and office room): the room box with
//! procedural textures and mild thermal gradients, chairs that stay warm after being sat on,
//! props (whiteboard, radiator, cabinet) and the light.
//!
//! Frames as everywhere in the simulator: world = colour camera frame, x right, y down,
//! z forward, metres; the floor is the plane `y = room.max.y` (1.5 m below the cameras in the
//! presets). Chairs face the cameras (−z), so all furniture is axis-aligned boxes.

use super::geometry::{fbm, hash3, Prim};
use nalgebra::Point3;

/// Seat top height above the floor, metres.
pub const SEAT_TOP_M: f64 = 0.46;
/// Seat slab thickness, metres.
pub const SEAT_THICK_M: f64 = 0.05;
/// Half the seat's width and depth, metres.
pub const SEAT_HALF_M: f64 = 0.22;
/// Backrest top height above the floor, metres.
pub const BACK_TOP_M: f64 = 0.92;

/// The room's inside: an axis-aligned box. The floor is `y = max.y`, the ceiling `y = min.y`,
/// the back wall `z = max.z`, the side walls `x = min.x` / `x = max.x`.
#[derive(Debug, Clone, PartialEq)]
pub struct Room {
    pub min: Point3<f64>,
    pub max: Point3<f64>,
    pub wall: [f32; 3],
    pub floor: [f32; 3],
    pub ceiling: [f32; 3],
    /// Specular strength of the back wall (glossy paint), 0 = matte.
    pub wall_gloss: f32,
    /// Specular strength of the floor.
    pub floor_gloss: f32,
    /// Posters / doors on the walls (texture for the colour background model).
    pub posters: Vec<Poster>,
    /// Air/wall temperature, °C.
    pub ambient_c: f64,
    /// Temperature rise per metre of height above the floor (warm air rises), °C/m.
    pub vertical_gradient_c: f64,
    /// Peak-to-peak amplitude of the slow spatial variation of wall temperature, °C.
    pub wall_variation_c: f64,
}

/// Which wall a poster hangs on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wall {
    Back,
    Left,
    Right,
}

/// A coloured rectangle on a wall. `u` is x on the back wall and z on the side walls; `v` is
/// the height above the floor; metres.
#[derive(Debug, Clone, PartialEq)]
pub struct Poster {
    pub wall: Wall,
    pub u: [f64; 2],
    pub v: [f64; 2],
    pub colour: [f32; 3],
    /// Pattern: 0 plain, 1 checker, 2 stripes.
    pub pattern: u8,
}

/// A chair facing the cameras, seat centred at floor point `[x, z]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Chair {
    pub seat: [f64; 2],
    pub colour: [f32; 3],
    /// Peak warming of the seat and backrest by a sitter, °C.
    pub warm_peak_c: f64,
    /// Time constant of the cooling once vacated, seconds.
    pub cool_tau_s: f64,
}

/// The parts of a chair.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChairPart {
    Seat,
    Back,
    Leg,
}

impl Chair {
    /// Chairs face −z (toward the cameras).
    pub const FACING: [f64; 2] = [0.0, -1.0];

    /// Boxes of the chair and their parts; `floor_y` is the floor's y.
    pub fn boxes(&self, floor_y: f64) -> Vec<(Prim, ChairPart)> {
        let [x, z] = self.seat;
        let h = SEAT_HALF_M;
        let b = |x0: f64, x1: f64, y_lo: f64, y_hi: f64, z0: f64, z1: f64| Prim::Aabb {
            min: Point3::new(x0, floor_y - y_hi, z0),
            max: Point3::new(x1, floor_y - y_lo, z1),
        };
        let seat_lo = SEAT_TOP_M - SEAT_THICK_M;
        let mut out = vec![
            (
                b(x - h, x + h, seat_lo, SEAT_TOP_M, z - h, z + h),
                ChairPart::Seat,
            ),
            (
                b(x - h, x + h, SEAT_TOP_M, BACK_TOP_M, z + h - 0.04, z + h),
                ChairPart::Back,
            ),
        ];
        for (dx, dz) in [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)] {
            let cx = x + dx * (h - 0.03);
            let cz = z + dz * (h - 0.03);
            out.push((
                b(cx - 0.02, cx + 0.02, 0.0, seat_lo, cz - 0.02, cz + 0.02),
                ChairPart::Leg,
            ));
        }
        out
    }

    /// Bounding box of [`boxes`](Self::boxes).
    pub fn bound(&self, floor_y: f64) -> Prim {
        let [x, z] = self.seat;
        let h = SEAT_HALF_M + 1e-6;
        Prim::Aabb {
            min: Point3::new(x - h, floor_y - BACK_TOP_M - 1e-6, z - h),
            max: Point3::new(x + h, floor_y + 1e-6, z + h),
        }
    }

    /// Warming profile (0–1) of a point on the seat or backrest: where the body touched.
    pub fn contact(&self, part: ChairPart, p: &Point3<f64>, floor_y: f64) -> f64 {
        let [x, z] = self.seat;
        let s2 = 2.0 * 0.12f64 * 0.12;
        match part {
            ChairPart::Seat => {
                let (dx, dz) = (p.x - x, p.z - z);
                (-(dx * dx + dz * dz) / s2).exp()
            }
            ChairPart::Back => {
                let (dx, dh) = (p.x - x, (floor_y - p.y) - 0.68);
                (-(dx * dx + dh * dh) / s2).exp()
            }
            ChairPart::Leg => 0.0,
        }
    }
}

/// Kinds of props, which choose texture.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PropKind {
    /// White glossy panel with marker strokes and an aluminium frame.
    Whiteboard,
    /// Finned panel, usually warm.
    Radiator,
    /// Plain box (cabinet, pillar).
    Block,
}

/// An axis-aligned box in the room.
#[derive(Debug, Clone, PartialEq)]
pub struct Prop {
    pub kind: PropKind,
    pub min: Point3<f64>,
    pub max: Point3<f64>,
    pub colour: [f32; 3],
    /// Surface temperature; `None` = room ambient.
    pub temp_c: Option<f64>,
}

impl Prop {
    pub fn prim(&self) -> Prim {
        Prim::Aabb {
            min: self.min,
            max: self.max,
        }
    }
}

/// A point light with an ambient term. Intensities are relative (1.0 = white surface at full
/// exposure); diffuse light falls off as `(ref_dist / d)^falloff`, capped at 1.5.
#[derive(Debug, Clone, PartialEq)]
pub struct Light {
    pub pos: Point3<f64>,
    pub colour: [f32; 3],
    pub ambient: f32,
    pub diffuse: f32,
    pub ref_dist_m: f64,
    pub falloff: f64,
    /// Blinn–Phong exponent of the glossy surfaces.
    pub shininess: f64,
}

fn scale(c: [f32; 3], k: f64) -> [f32; 3] {
    c.map(|v| (v as f64 * k) as f32)
}

/// Colour albedo of the room's inside at `p` (`axis`, `far` from [`super::geometry::room_exit`]).
pub fn room_albedo(room: &Room, seed: u64, axis: usize, far: bool, p: &Point3<f64>) -> [f32; 3] {
    let floor_y = room.max.y;
    match (axis, far) {
        (1, true) => {
            // Planks along z, 0.2 m wide, each with its own tone, plus grain.
            let plank = (p.x / 0.2).floor() as i64;
            let seg = ((p.z + hash3(seed, plank, 7, 1) * 2.0) / 1.6).floor() as i64;
            let tone = 0.82 + 0.3 * hash3(seed, plank, seg, 2);
            let grain = 0.88 + 0.24 * fbm(seed ^ 0xF1, p.x * 9.0, p.z * 1.2);
            let gap = if (p.x / 0.2).fract().abs() < 0.04 {
                0.7
            } else {
                1.0
            };
            scale(room.floor, tone * grain * gap)
        }
        (1, false) => scale(
            room.ceiling,
            0.95 + 0.1 * fbm(seed ^ 0xC3, p.x * 0.7, p.z * 0.7),
        ),
        _ => {
            let (wall, u) = match (axis, far) {
                (2, _) => (Wall::Back, p.x),
                (0, false) => (Wall::Left, p.z),
                _ => (Wall::Right, p.z),
            };
            let v = floor_y - p.y;
            for poster in &room.posters {
                if poster.wall == wall
                    && (poster.u[0]..=poster.u[1]).contains(&u)
                    && (poster.v[0]..=poster.v[1]).contains(&v)
                {
                    let k = match poster.pattern {
                        1 => {
                            if ((u / 0.15).floor() + (v / 0.15).floor()) as i64 % 2 == 0 {
                                1.0
                            } else {
                                0.55
                            }
                        }
                        2 => 0.7 + 0.3 * (v * 25.0).sin().signum(),
                        _ => 1.0,
                    };
                    return scale(poster.colour, k);
                }
            }
            // Skirting board, then paint with a slow mottle.
            if v < 0.1 {
                return scale(room.wall, 0.55);
            }
            let w = wall as u64;
            scale(
                room.wall,
                0.9 + 0.2 * fbm(seed ^ (0xA0 + w), u * 1.3, v * 1.3),
            )
        }
    }
}

/// Temperature of the room's inside at `p`, °C (before sensor noise).
pub fn room_temperature(room: &Room, seed: u64, axis: usize, far: bool, p: &Point3<f64>) -> f64 {
    let h = room.max.y - p.y;
    let base = room.ambient_c + room.vertical_gradient_c * h;
    let var = room.wall_variation_c;
    match (axis, far) {
        (1, true) => base - 0.6 + var * (fbm(seed ^ 0x7E, p.x * 0.4, p.z * 0.4) - 0.5),
        (1, false) => base + 0.4,
        _ => {
            let u = if axis == 2 { p.x } else { p.z };
            base + var * (fbm(seed ^ (0x3D + axis as u64), u * 0.5, h * 0.5) - 0.5)
        }
    }
}

/// Colour albedo of a prop at `p`.
pub fn prop_albedo(prop: &Prop, p: &Point3<f64>) -> [f32; 3] {
    match prop.kind {
        PropKind::Whiteboard => {
            let border = 0.03;
            let near_edge = p.x - prop.min.x < border
                || prop.max.x - p.x < border
                || p.y - prop.min.y < border
                || prop.max.y - p.y < border;
            if near_edge {
                return [0.55, 0.56, 0.58];
            }
            // Marker strokes: wavy lines of handwriting in the upper-left part.
            let (u, v) = (p.x - prop.min.x, p.y - prop.min.y);
            let w = prop.max.x - prop.min.x;
            if u > 0.08 && u < 0.7 * w && v > 0.1 && v < 0.55 {
                let line = (v / 0.09).fract();
                let wave = 0.5 + 0.25 * (u * 70.0).sin() * (u * 13.0).cos();
                if (line - wave).abs() < 0.09 {
                    return [0.1, 0.15, 0.45];
                }
            }
            prop.colour
        }
        PropKind::Radiator => {
            let fin = 0.85 + 0.15 * (p.x * 90.0 + p.z * 90.0).sin();
            scale(prop.colour, fin)
        }
        PropKind::Block => prop.colour,
    }
}
