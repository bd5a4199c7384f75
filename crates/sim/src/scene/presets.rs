//! The named benchmark scenes, modelled on the paper's §7 experiments 2–5 (320×240 cameras on
//! a horizontal bar, indoor scenes 2–10 m away).
//!
//! | preset | paper | content |
//! | --- | --- | --- |
//! | `hallway` | exp. 2–3 | one person walking down a corridor from 10 m to 2 m toward the cameras |
//! | `whiteboard` | exp. 4–5 | three sitters; the middle one stands up, writes on a whiteboard, walks behind it and behind the left sitter and exits left; then the right one stands and follows; both chairs stay warm |
//! | `privacy` | exp. 5 | person 1 (to be filled) stands up from a chair and gestures; person 2 (to be removed) walks in and stands; moderate motion |
//! | `stress` | – | illumination drift (dimming, warmer), clothing the wall's colour, strong shadows, glossy highlights, a warm chair, ≈4× thermal noise (0.3 °C), 160×120 thermal camera with strong barrel distortion, 16-bit thermal |
//!
//! The rig is the same for every seed (so one calibration serves all seeds of a preset); the
//! seed changes sensor noise, textures, and small jitters of positions, speeds, clothing and
//! body temperatures.

use super::person::{Action, Heat, Look, Person};
use super::room::{Chair, Light, Poster, Prop, PropKind, Room, Wall};
use super::{ColorConfig, Scene, ThermalBits, ThermalConfig};
use crate::rig::StereoRig;
use nalgebra::{Point3, Rotation3};
use thermovis::geom::{Camera, ColorPx, Intrinsics, LensDistortion, ThermalPx};
use thermovis::rng::Rng;
use thermovis::{Error, Result};

/// The preset names, in documentation order.
pub const PRESETS: [&str; 4] = ["hallway", "whiteboard", "privacy", "stress"];
/// Colour image size (the paper's 320×240).
pub const COLOR_SIZE: [u32; 2] = [320, 240];
/// Colour focal length, pixels (≈ 50° horizontal field of view, a Fire-i-like webcam).
pub const COLOR_F_PX: f64 = 340.0;
/// Thermal focal length for a 320-pixel-wide image, pixels (≈ 47°, slightly narrower).
pub const THERMAL_F_PX_320: f64 = 370.0;
/// Thermal camera centre in the colour frame, metres (100 mm to the right on the bar).
pub const THERMAL_CENTRE_M: [f64; 3] = [0.1, 0.005, 0.01];
/// Thermal camera orientation (roll, pitch, yaw), radians: a slightly misaligned bar mount.
pub const THERMAL_EULER_RAD: [f64; 3] = [0.005, -0.007, 0.012];
/// Camera height above the floor, metres (the floor is `y = +CAMERA_HEIGHT_M`).
pub const CAMERA_HEIGHT_M: f64 = 1.5;
/// Radial coefficient of the colour lens (≈ 3 px barrel at the 320×240 corners).
pub const COLOR_K1: f64 = 4e-7;
/// Radial coefficient of the 320×240 thermal lens.
pub const THERMAL_K1: f64 = 3e-7;
/// Radial coefficient of the stress preset's 160×120 thermal lens (≈ 5 px at the corners).
pub const STRESS_THERMAL_K1: f64 = 5e-6;
/// Default number of background frames.
pub const BACKGROUND_FRAMES: usize = 20;

/// The presets' rig: 320×240 colour, thermal of `thermal_size` with the same field of view.
pub fn preset_rig(thermal_size: [u32; 2], thermal_k1: f64) -> Result<StereoRig> {
    let kc = Intrinsics::centred(COLOR_F_PX, COLOR_SIZE[0], COLOR_SIZE[1])?;
    let ft = THERMAL_F_PX_320 * thermal_size[0] as f64 / 320.0;
    let kt = Intrinsics::centred(ft, thermal_size[0], thermal_size[1])?;
    let centre = |s: [u32; 2]| [(s[0] as f64 - 1.0) / 2.0, (s[1] as f64 - 1.0) / 2.0];
    let color = Camera::<ColorPx>::new(
        kc,
        nalgebra::Matrix3::identity(),
        nalgebra::Vector3::zeros(),
    )?
    .with_lens(Some(LensDistortion::new(
        centre(COLOR_SIZE),
        vec![COLOR_K1],
        vec![],
    )?));
    let [r, p, y] = THERMAL_EULER_RAD;
    let rot = *Rotation3::from_euler_angles(r, p, y).matrix();
    let thermal =
        Camera::<ThermalPx>::at_centre(kt, rot, Point3::from(THERMAL_CENTRE_M))?.with_lens(Some(
            LensDistortion::new(centre(thermal_size), vec![thermal_k1], vec![])?,
        ));
    StereoRig::new(color, thermal, COLOR_SIZE, thermal_size)
}

/// A preset scene. `frames` overrides the preset's frame count (the scripts run on or are
/// cut short). Errors on an unknown name or zero frames.
pub fn preset(name: &str, seed: u64, frames: Option<usize>) -> Result<Scene> {
    let mut rng = Rng::new(seed ^ 0x5CE7E);
    let mut scene = match name {
        "hallway" => hallway(&mut rng)?,
        "whiteboard" => whiteboard(&mut rng)?,
        "privacy" => privacy(&mut rng)?,
        "stress" => stress(&mut rng)?,
        _ => {
            return Err(Error::invalid(
                "scene preset",
                format!("unknown preset {name:?}; known: {}", PRESETS.join(", ")),
            ))
        }
    };
    if let Some(n) = frames {
        if n == 0 {
            return Err(Error::invalid("frame count", "must be at least 1"));
        }
        scene.frames = n;
    }
    scene.seed = seed;
    Ok(scene)
}

fn jitter3(rng: &mut Rng, c: [f32; 3], amount: f64) -> [f32; 3] {
    c.map(|v| (v as f64 * (1.0 + rng.range(-amount, amount))).clamp(0.0, 1.0) as f32)
}

fn jitter_heat(rng: &mut Rng, h: Heat) -> Heat {
    let d = rng.range(-0.4, 0.4);
    Heat {
        skin_c: h.skin_c + d,
        hair_c: h.hair_c + d,
        clothes_c: h.clothes_c + d + rng.range(-0.3, 0.3),
        trousers_c: h.trousers_c + d + rng.range(-0.3, 0.3),
        edge_keep: h.edge_keep,
    }
}

fn jp(rng: &mut Rng, p: [f64; 2], m: f64) -> [f64; 2] {
    [p[0] + rng.range(-m, m), p[1] + rng.range(-m, m)]
}

fn look(shirt: [f32; 3], trousers: [f32; 3], skin: [f32; 3], hair: [f32; 3], stripes: f32) -> Look {
    Look {
        shirt,
        trousers,
        skin,
        hair,
        stripes,
        short_sleeves: false,
    }
}

fn chair(seat: [f64; 2], colour: [f32; 3]) -> Chair {
    Chair {
        seat,
        colour,
        warm_peak_c: 6.0,
        cool_tau_s: 25.0,
    }
}

fn office_room(depth: f64, wall: [f32; 3]) -> Room {
    Room {
        min: Point3::new(-3.2, CAMERA_HEIGHT_M - 2.8, -1.0),
        max: Point3::new(3.2, CAMERA_HEIGHT_M, depth),
        wall,
        floor: [0.45, 0.36, 0.27],
        ceiling: [0.85, 0.85, 0.83],
        wall_gloss: 0.0,
        floor_gloss: 0.15,
        posters: vec![
            Poster {
                wall: Wall::Back,
                u: [-2.4, -1.5],
                v: [1.1, 1.9],
                colour: [0.2, 0.35, 0.6],
                pattern: 1,
            },
            Poster {
                wall: Wall::Back,
                u: [0.6, 1.4],
                v: [0.0, 2.0],
                colour: [0.42, 0.3, 0.2],
                pattern: 0,
            },
            Poster {
                wall: Wall::Left,
                u: [6.8, 7.6],
                v: [1.0, 1.6],
                colour: [0.7, 0.25, 0.2],
                pattern: 2,
            },
        ],
        ambient_c: 21.5,
        vertical_gradient_c: 0.3,
        wall_variation_c: 0.6,
    }
}

fn office_light() -> Light {
    Light {
        pos: Point3::new(1.0, CAMERA_HEIGHT_M - 2.7, 2.5),
        colour: [1.0, 0.98, 0.94],
        ambient: 0.35,
        diffuse: 0.75,
        ref_dist_m: 5.0,
        falloff: 1.0,
        shininess: 30.0,
    }
}

fn radiator(back_z: f64) -> Prop {
    let fy = CAMERA_HEIGHT_M;
    Prop {
        kind: PropKind::Radiator,
        min: Point3::new(2.0, fy - 0.9, back_z - 0.1),
        max: Point3::new(3.0, fy - 0.3, back_z - 0.01),
        colour: [0.86, 0.86, 0.84],
        temp_c: Some(38.0),
    }
}

fn hallway(rng: &mut Rng) -> Result<Scene> {
    let fy = CAMERA_HEIGHT_M;
    let room = Room {
        min: Point3::new(-1.6, fy - 2.8, -1.0),
        max: Point3::new(1.6, fy, 14.0),
        wall: [0.74, 0.72, 0.66],
        floor: [0.5, 0.47, 0.42],
        ceiling: [0.9, 0.9, 0.88],
        wall_gloss: 0.0,
        floor_gloss: 0.2,
        posters: vec![
            Poster {
                wall: Wall::Left,
                u: [4.0, 5.0],
                v: [0.0, 2.1],
                colour: [0.45, 0.3, 0.18],
                pattern: 0,
            },
            Poster {
                wall: Wall::Right,
                u: [7.5, 8.5],
                v: [0.0, 2.1],
                colour: [0.45, 0.3, 0.18],
                pattern: 0,
            },
            Poster {
                wall: Wall::Right,
                u: [3.0, 3.8],
                v: [1.2, 1.8],
                colour: [0.25, 0.5, 0.3],
                pattern: 1,
            },
            Poster {
                wall: Wall::Back,
                u: [-0.6, 0.6],
                v: [1.0, 1.8],
                colour: [0.7, 0.6, 0.3],
                pattern: 2,
            },
        ],
        ambient_c: 21.0,
        vertical_gradient_c: 0.3,
        wall_variation_c: 0.6,
    };
    let x = 0.25 + rng.range(-0.1, 0.1);
    let walker = Person {
        id: 1,
        start: [x, 10.0],
        facing: [0.0, -1.0],
        appear_at: 0.0,
        actions: vec![
            Action::Walk {
                to: [x + rng.range(-0.1, 0.1), 2.0],
                speed: 1.3 * (1.0 + rng.range(-0.04, 0.04)),
            },
            Action::Stand {
                secs: 2.0,
                facing: None,
                reach: false,
            },
        ],
        leaves_at_end: false,
        scale: 1.0 + rng.range(-0.03, 0.03),
        look: look(
            jitter3(rng, [0.55, 0.12, 0.12], 0.05),
            jitter3(rng, [0.15, 0.17, 0.25], 0.05),
            [0.8, 0.6, 0.5],
            [0.12, 0.08, 0.05],
            0.3,
        ),
        heat: jitter_heat(rng, Heat::default()),
    };
    Ok(Scene {
        name: "hallway".into(),
        seed: 0,
        rig: preset_rig([320, 240], THERMAL_K1)?,
        fps: 15.0,
        frames: 100,
        background_frames: BACKGROUND_FRAMES,
        room,
        chairs: vec![],
        props: vec![],
        people: vec![walker],
        light: Light {
            pos: Point3::new(0.6, fy - 2.7, 4.0),
            ..office_light()
        },
        color: ColorConfig::default(),
        thermal: ThermalConfig::default(),
        supersample: 2,
        mask_dont_care: false,
        light_patch: None,
    })
}

fn whiteboard(rng: &mut Rng) -> Result<Scene> {
    let fy = CAMERA_HEIGHT_M;
    let back_z = 8.0;
    let chairs = vec![
        chair(jp(rng, [-1.5, 4.4], 0.05), [0.2, 0.22, 0.3]),
        chair(jp(rng, [0.35, 5.0], 0.05), [0.2, 0.22, 0.3]),
        chair(jp(rng, [1.5, 5.0], 0.05), [0.2, 0.22, 0.3]),
    ];
    let board_z = 5.6;
    let props = vec![
        Prop {
            kind: PropKind::Whiteboard,
            min: Point3::new(-1.1, fy - 1.75, board_z),
            max: Point3::new(-0.2, fy - 0.75, board_z + 0.04),
            colour: [0.93, 0.94, 0.95],
            temp_c: None,
        },
        Prop {
            kind: PropKind::Block,
            min: Point3::new(-0.67, fy - 0.75, board_z + 0.005),
            max: Point3::new(-0.63, fy, board_z + 0.035),
            colour: [0.3, 0.3, 0.32],
            temp_c: None,
        },
        radiator(back_z),
    ];
    let skin = [[0.8, 0.6, 0.5], [0.55, 0.38, 0.28], [0.9, 0.72, 0.62]];
    let s = |rng: &mut Rng, v: f64| v * (1.0 + rng.range(-0.05, 0.05));
    let left = Person {
        id: 1,
        start: [-1.5, 4.15],
        facing: [0.0, -1.0],
        appear_at: 0.0,
        actions: vec![Action::Sit {
            chair: 0,
            secs: 1e6,
        }],
        leaves_at_end: false,
        scale: 1.0 + rng.range(-0.03, 0.03),
        look: look(
            jitter3(rng, [0.2, 0.45, 0.25], 0.05),
            jitter3(rng, [0.3, 0.3, 0.32], 0.05),
            skin[0],
            [0.1, 0.07, 0.05],
            0.0,
        ),
        heat: jitter_heat(rng, Heat::default()),
    };
    let middle = Person {
        id: 2,
        start: [0.35, 4.75],
        facing: [0.0, -1.0],
        appear_at: 0.0,
        actions: vec![
            Action::Sit {
                chair: 1,
                secs: s(rng, 1.0),
            },
            Action::StandUp { secs: 1.0 },
            Action::Walk {
                to: [-0.65, 5.2],
                speed: s(rng, 0.9),
            },
            Action::Stand {
                secs: s(rng, 2.0),
                facing: Some([0.0, 1.0]),
                reach: true,
            },
            Action::Walk {
                to: [0.0, 5.35],
                speed: 1.0,
            },
            Action::Walk {
                to: [0.0, 6.4],
                speed: 1.2,
            },
            Action::Walk {
                to: [-3.7, 6.4],
                speed: s(rng, 1.3),
            },
        ],
        leaves_at_end: true,
        scale: 1.0 + rng.range(-0.03, 0.03),
        look: Look {
            short_sleeves: true,
            ..look(
                jitter3(rng, [0.75, 0.7, 0.2], 0.05),
                jitter3(rng, [0.12, 0.14, 0.3], 0.05),
                skin[1],
                [0.05, 0.04, 0.03],
                0.0,
            )
        },
        heat: jitter_heat(rng, Heat::default()),
    };
    let right = Person {
        id: 3,
        start: [1.5, 4.75],
        facing: [0.0, -1.0],
        appear_at: 0.0,
        actions: vec![
            Action::Sit {
                chair: 2,
                secs: s(rng, 5.5),
            },
            Action::StandUp { secs: 1.0 },
            Action::Walk {
                to: [2.1, 4.9],
                speed: 1.0,
            },
            Action::Walk {
                to: [2.1, 6.4],
                speed: 1.3,
            },
            Action::Walk {
                to: [-3.7, 6.4],
                speed: s(rng, 1.45),
            },
        ],
        leaves_at_end: true,
        scale: 1.0 + rng.range(-0.03, 0.03),
        look: look(
            jitter3(rng, [0.5, 0.2, 0.5], 0.05),
            jitter3(rng, [0.35, 0.3, 0.22], 0.05),
            skin[2],
            [0.45, 0.32, 0.15],
            0.4,
        ),
        heat: jitter_heat(rng, Heat::default()),
    };
    Ok(Scene {
        name: "whiteboard".into(),
        seed: 0,
        rig: preset_rig([320, 240], THERMAL_K1)?,
        fps: 10.0,
        frames: 120,
        background_frames: BACKGROUND_FRAMES,
        room: office_room(back_z, [0.78, 0.76, 0.7]),
        chairs,
        props,
        people: vec![left, middle, right],
        light: office_light(),
        color: ColorConfig::default(),
        thermal: ThermalConfig::default(),
        supersample: 2,
        mask_dont_care: false,
        light_patch: None,
    })
}

fn privacy(rng: &mut Rng) -> Result<Scene> {
    let back_z = 8.0;
    let chairs = vec![chair(jp(rng, [0.3, 5.0], 0.05), [0.5, 0.15, 0.12])];
    let filled = Person {
        id: 1,
        start: [0.3, 4.75],
        facing: [0.0, -1.0],
        appear_at: 0.0,
        actions: vec![
            Action::Sit {
                chair: 0,
                secs: 1.5 + rng.range(-0.2, 0.2),
            },
            Action::StandUp { secs: 1.0 },
            Action::Walk {
                to: jp(rng, [0.9, 4.5], 0.1),
                speed: 0.8,
            },
            Action::Stand {
                secs: 1.5,
                facing: Some([-0.3, -1.0]),
                reach: true,
            },
            Action::Walk {
                to: jp(rng, [-0.4, 5.3], 0.1),
                speed: 0.9,
            },
            Action::Stand {
                secs: 10.0,
                facing: Some([0.0, -1.0]),
                reach: false,
            },
        ],
        leaves_at_end: false,
        scale: 1.0 + rng.range(-0.03, 0.03),
        look: look(
            jitter3(rng, [0.25, 0.3, 0.55], 0.05),
            jitter3(rng, [0.2, 0.2, 0.2], 0.05),
            [0.8, 0.6, 0.5],
            [0.1, 0.07, 0.05],
            0.5,
        ),
        heat: jitter_heat(rng, Heat::default()),
    };
    let removed = Person {
        id: 2,
        start: [-3.6, 6.2],
        facing: [1.0, 0.0],
        appear_at: 0.3,
        actions: vec![
            Action::Walk {
                to: jp(rng, [-1.4, 5.6], 0.1),
                speed: 1.0 + rng.range(-0.05, 0.05),
            },
            Action::Stand {
                secs: 2.0,
                facing: Some([0.0, -1.0]),
                reach: false,
            },
            Action::Walk {
                to: jp(rng, [-1.1, 4.4], 0.1),
                speed: 0.6,
            },
            Action::Stand {
                secs: 10.0,
                facing: Some([0.0, -1.0]),
                reach: false,
            },
        ],
        leaves_at_end: false,
        scale: 1.0 + rng.range(-0.03, 0.03),
        look: Look {
            short_sleeves: true,
            ..look(
                jitter3(rng, [0.8, 0.8, 0.78], 0.03),
                jitter3(rng, [0.25, 0.2, 0.15], 0.05),
                [0.6, 0.42, 0.32],
                [0.05, 0.04, 0.03],
                0.0,
            )
        },
        heat: jitter_heat(rng, Heat::default()),
    };
    Ok(Scene {
        name: "privacy".into(),
        seed: 0,
        rig: preset_rig([320, 240], THERMAL_K1)?,
        fps: 12.0,
        frames: 90,
        background_frames: BACKGROUND_FRAMES,
        room: office_room(back_z, [0.7, 0.74, 0.76]),
        chairs,
        props: vec![radiator(back_z)],
        people: vec![filled, removed],
        light: office_light(),
        color: ColorConfig::default(),
        thermal: ThermalConfig::default(),
        supersample: 2,
        mask_dont_care: false,
        light_patch: None,
    })
}

fn stress(rng: &mut Rng) -> Result<Scene> {
    let fy = CAMERA_HEIGHT_M;
    let back_z = 8.0;
    let wall = [0.7, 0.64, 0.54];
    let mut room = office_room(back_z, wall);
    room.wall_gloss = 0.5;
    room.floor_gloss = 0.3;
    room.ambient_c = 24.0;
    room.wall_variation_c = 1.0;
    let chairs = vec![chair(jp(rng, [-1.2, 4.8], 0.05), [0.62, 0.56, 0.47])];
    // Camouflage: a suit within a few per cent of the wall paint, walking close to the wall.
    let camo = Person {
        id: 1,
        start: [-3.6, 7.0],
        facing: [1.0, 0.0],
        appear_at: 0.0,
        actions: vec![
            Action::Walk {
                to: [2.5, 7.0 + rng.range(-0.1, 0.1)],
                speed: 1.2 * (1.0 + rng.range(-0.04, 0.04)),
            },
            Action::Walk {
                to: jp(rng, [2.0, 4.5], 0.1),
                speed: 1.2,
            },
            Action::Stand {
                secs: 10.0,
                facing: Some([0.0, -1.0]),
                reach: false,
            },
        ],
        leaves_at_end: false,
        scale: 1.0 + rng.range(-0.03, 0.03),
        look: look(
            jitter3(rng, [0.71, 0.65, 0.55], 0.02),
            jitter3(rng, [0.66, 0.6, 0.5], 0.02),
            [0.8, 0.6, 0.5],
            [0.3, 0.2, 0.1],
            0.0,
        ),
        heat: jitter_heat(
            rng,
            Heat {
                clothes_c: 28.0,
                trousers_c: 27.0,
                ..Heat::default()
            },
        ),
    };
    let sitter = Person {
        id: 2,
        start: [-1.2, 4.55],
        facing: [0.0, -1.0],
        appear_at: 0.0,
        actions: vec![
            Action::Sit {
                chair: 0,
                secs: 1.5 + rng.range(-0.2, 0.2),
            },
            Action::StandUp { secs: 1.0 },
            Action::Walk {
                to: [-1.9, 4.3],
                speed: 1.0,
            },
            Action::Walk {
                to: [-3.6, 3.6],
                speed: 1.3,
            },
        ],
        leaves_at_end: true,
        scale: 1.0 + rng.range(-0.03, 0.03),
        look: look(
            jitter3(rng, [0.1, 0.1, 0.12], 0.05),
            jitter3(rng, [0.12, 0.12, 0.14], 0.05),
            [0.7, 0.52, 0.42],
            [0.05, 0.04, 0.03],
            0.0,
        ),
        heat: jitter_heat(rng, Heat::default()),
    };
    Ok(Scene {
        name: "stress".into(),
        seed: 0,
        rig: preset_rig([160, 120], STRESS_THERMAL_K1)?,
        fps: 12.0,
        frames: 100,
        background_frames: BACKGROUND_FRAMES,
        room,
        chairs,
        props: vec![radiator(back_z)],
        people: vec![camo, sitter],
        light: Light {
            pos: Point3::new(1.4, fy - 2.4, 2.2),
            colour: [1.0, 0.97, 0.9],
            ambient: 0.15,
            diffuse: 1.15,
            ref_dist_m: 5.0,
            falloff: 1.0,
            // A compact highlight on the glossy back wall, near the camouflaged walker's path.
            shininess: 60.0,
        },
        color: ColorConfig {
            noise_sigma: 4.0,
            gain_start: [1.0, 1.0, 1.0],
            gain_end: [0.66, 0.6, 0.52],
        },
        thermal: ThermalConfig {
            noise_c: 0.3,
            blur_sigma_px: 0.8,
            bits: ThermalBits::Sixteen,
        },
        supersample: 2,
        mask_dont_care: false,
        light_patch: None,
    })
}
