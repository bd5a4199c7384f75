//! Ray–primitive intersection for the scene renderer (§7's synthetic benchmark scenes; no
//! paper formula behind it): spheres, ellipsoids, capsules, axis-aligned boxes and the
//! inside of the room box, plus the hash-based value noise the procedural textures use.
//!
//! All directions given to the intersectors are unit vectors, so `t` is a distance in metres.

use nalgebra::{Point3, Vector3};

/// Smallest hit distance accepted, metres: keeps a shadow ray leaving a surface from hitting it.
pub const RAY_EPS: f64 = 1e-6;

/// A primitive solid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Prim {
    Sphere {
        centre: Point3<f64>,
        radius: f64,
    },
    /// Ellipsoid with orthonormal axes `axes` and semi-axis lengths `radii`.
    Ellipsoid {
        centre: Point3<f64>,
        axes: [Vector3<f64>; 3],
        radii: [f64; 3],
    },
    /// All points within `radius` of the segment `a`–`b`.
    Capsule {
        a: Point3<f64>,
        b: Point3<f64>,
        radius: f64,
    },
    /// Axis-aligned box.
    Aabb {
        min: Point3<f64>,
        max: Point3<f64>,
    },
}

/// First intersection in front of the origin: distance and outward unit normal.
pub fn intersect(p: &Prim, o: &Point3<f64>, d: &Vector3<f64>) -> Option<(f64, Vector3<f64>)> {
    match *p {
        Prim::Sphere { centre, radius } => {
            let t = sphere_t(o, d, &centre, radius)?;
            Some((t, (o + d * t - centre) / radius))
        }
        Prim::Ellipsoid {
            centre,
            axes,
            radii,
        } => {
            let oc = o - centre;
            let lo = Vector3::new(
                oc.dot(&axes[0]) / radii[0],
                oc.dot(&axes[1]) / radii[1],
                oc.dot(&axes[2]) / radii[2],
            );
            let ld = Vector3::new(
                d.dot(&axes[0]) / radii[0],
                d.dot(&axes[1]) / radii[1],
                d.dot(&axes[2]) / radii[2],
            );
            let a = ld.dot(&ld);
            let b = lo.dot(&ld);
            let c = lo.dot(&lo) - 1.0;
            let h = b * b - a * c;
            if h < 0.0 {
                return None;
            }
            let t = (-b - h.sqrt()) / a;
            if t <= RAY_EPS {
                return None;
            }
            let q = lo + ld * t;
            let n = axes[0] * (q.x / radii[0])
                + axes[1] * (q.y / radii[1])
                + axes[2] * (q.z / radii[2]);
            Some((t, n.normalize()))
        }
        Prim::Capsule { a, b, radius } => capsule(o, d, &a, &b, radius),
        Prim::Aabb { min, max } => aabb(o, d, &min, &max),
    }
}

/// True when the primitive blocks the ray before distance `t_max`.
pub fn occludes(p: &Prim, o: &Point3<f64>, d: &Vector3<f64>, t_max: f64) -> bool {
    intersect(p, o, d).is_some_and(|(t, _)| t < t_max)
}

/// Nearest positive root of a ray–sphere intersection.
pub fn sphere_t(o: &Point3<f64>, d: &Vector3<f64>, c: &Point3<f64>, r: f64) -> Option<f64> {
    let oc = o - c;
    let b = oc.dot(d);
    let cc = oc.dot(&oc) - r * r;
    let h = b * b - cc;
    if h < 0.0 {
        return None;
    }
    let t = -b - h.sqrt();
    (t > RAY_EPS).then_some(t)
}

/// True when the ray passes within `r` of `c` ahead of its origin (a bounding-sphere test;
/// also true when the origin is inside).
pub fn hits_bound(o: &Point3<f64>, d: &Vector3<f64>, c: &Point3<f64>, r: f64) -> bool {
    let oc = o - c;
    let cc = oc.dot(&oc) - r * r;
    if cc <= 0.0 {
        return true;
    }
    let b = oc.dot(d);
    b < 0.0 && b * b - cc >= 0.0
}

fn capsule(
    o: &Point3<f64>,
    d: &Vector3<f64>,
    pa: &Point3<f64>,
    pb: &Point3<f64>,
    r: f64,
) -> Option<(f64, Vector3<f64>)> {
    // Cylinder body first, then the end cap the ray meets.
    let ba = pb - pa;
    let oa = o - pa;
    let baba = ba.dot(&ba);
    let bard = ba.dot(d);
    let baoa = ba.dot(&oa);
    let rdoa = d.dot(&oa);
    let oaoa = oa.dot(&oa);
    let a = baba - bard * bard;
    let b = baba * rdoa - baoa * bard;
    let c = baba * oaoa - baoa * baoa - r * r * baba;
    let h = b * b - a * c;
    if h < 0.0 {
        return None;
    }
    // Nearest of the cylinder body and the two end spheres (robust for rays along the axis).
    let mut best: Option<(f64, Vector3<f64>)> = None;
    if a > 1e-12 {
        let t = (-b - h.sqrt()) / a;
        let y = baoa + t * bard;
        if y > 0.0 && y < baba && t > RAY_EPS {
            let q = pa + ba * (y / baba);
            best = Some((t, (o + d * t - q) / r));
        }
    }
    for cap in [pa, pb] {
        if let Some(t) = sphere_t(o, d, cap, r) {
            if best.is_none_or(|(bt, _)| t < bt) {
                best = Some((t, (o + d * t - cap) / r));
            }
        }
    }
    best
}

fn aabb(
    o: &Point3<f64>,
    d: &Vector3<f64>,
    min: &Point3<f64>,
    max: &Point3<f64>,
) -> Option<(f64, Vector3<f64>)> {
    let mut t0 = f64::NEG_INFINITY;
    let mut t1 = f64::INFINITY;
    let mut axis = 0;
    for i in 0..3 {
        let inv = 1.0 / d[i];
        let (mut a, mut b) = ((min[i] - o[i]) * inv, (max[i] - o[i]) * inv);
        if a > b {
            std::mem::swap(&mut a, &mut b);
        }
        if a > t0 {
            t0 = a;
            axis = i;
        }
        t1 = t1.min(b);
        if t0 > t1 {
            return None;
        }
    }
    if t0 <= RAY_EPS || !t0.is_finite() {
        return None;
    }
    let mut n = Vector3::zeros();
    n[axis] = -d[axis].signum();
    Some((t0, n))
}

/// Where a ray from inside the box `min..max` leaves it: distance, the axis (0 x, 1 y, 2 z)
/// and whether it leaves through the `max` side; the normal points into the box.
pub fn room_exit(
    o: &Point3<f64>,
    d: &Vector3<f64>,
    min: &Point3<f64>,
    max: &Point3<f64>,
) -> Option<(f64, usize, bool)> {
    let mut best: Option<(f64, usize, bool)> = None;
    for i in 0..3 {
        if d[i].abs() < 1e-15 {
            continue;
        }
        let far = d[i] > 0.0;
        let bound = if far { max[i] } else { min[i] };
        let t = (bound - o[i]) / d[i];
        if t > RAY_EPS && best.is_none_or(|b| t < b.0) {
            best = Some((t, i, far));
        }
    }
    best
}

/// SplitMix64 finaliser: a well-mixed 64-bit hash.
pub fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Hash of a seed and three lattice coordinates, uniform in [0, 1).
pub fn hash3(seed: u64, x: i64, y: i64, z: i64) -> f64 {
    let h = mix64(
        seed ^ mix64(
            (x as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
                ^ mix64((y as u64).wrapping_add(0x632B_E59B_D9B4_E019))
                ^ mix64((z as u64).wrapping_mul(0xD6E8_FEB8_6659_FD93)),
        ),
    );
    (h >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// Smooth 2-D value noise in [0, 1] with unit lattice spacing.
pub fn value_noise(seed: u64, x: f64, y: f64) -> f64 {
    let (fx, fy) = (x.floor(), y.floor());
    let (ix, iy) = (fx as i64, fy as i64);
    let s = |t: f64| t * t * (3.0 - 2.0 * t);
    let (u, v) = (s(x - fx), s(y - fy));
    let h = |dx: i64, dy: i64| hash3(seed, ix + dx, iy + dy, 0);
    let a = h(0, 0) + (h(1, 0) - h(0, 0)) * u;
    let b = h(0, 1) + (h(1, 1) - h(0, 1)) * u;
    a + (b - a) * v
}

/// Three octaves of value noise, in [0, 1].
pub fn fbm(seed: u64, x: f64, y: f64) -> f64 {
    (value_noise(seed, x, y) * 0.57
        + value_noise(seed ^ 0x51, 2.03 * x, 2.03 * y) * 0.29
        + value_noise(seed ^ 0xA3, 4.1 * x, 4.1 * y) * 0.14)
        .clamp(0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ray(o: [f64; 3], d: [f64; 3]) -> (Point3<f64>, Vector3<f64>) {
        (Point3::from(o), Vector3::from(d).normalize())
    }

    #[test]
    fn primitives_hit_where_expected() {
        let (o, d) = ray([0.0, 0.0, 0.0], [0.0, 0.0, 1.0]);
        let s = Prim::Sphere {
            centre: Point3::new(0.0, 0.0, 5.0),
            radius: 1.0,
        };
        let (t, n) = intersect(&s, &o, &d).unwrap();
        assert!((t - 4.0).abs() < 1e-12 && (n.z + 1.0).abs() < 1e-12);
        let e = Prim::Ellipsoid {
            centre: Point3::new(0.0, 0.0, 5.0),
            axes: [Vector3::x(), Vector3::y(), Vector3::z()],
            radii: [0.2, 0.3, 0.5],
        };
        assert!((intersect(&e, &o, &d).unwrap().0 - 4.5).abs() < 1e-12);
        let c = Prim::Capsule {
            a: Point3::new(-1.0, 0.0, 5.0),
            b: Point3::new(1.0, 0.0, 5.0),
            radius: 0.25,
        };
        let (t, n) = intersect(&c, &o, &d).unwrap();
        assert!((t - 4.75).abs() < 1e-12 && (n.z + 1.0).abs() < 1e-12);
        // End cap: a ray along the capsule axis meets the cap sphere.
        let (o2, d2) = ray([-3.0, 0.0, 5.0], [1.0, 0.0, 0.0]);
        assert!((intersect(&c, &o2, &d2).unwrap().0 - 1.75).abs() < 1e-12);
        let b = Prim::Aabb {
            min: Point3::new(-1.0, -1.0, 3.0),
            max: Point3::new(1.0, 1.0, 4.0),
        };
        let (t, n) = intersect(&b, &o, &d).unwrap();
        assert!((t - 3.0).abs() < 1e-12 && n == Vector3::new(0.0, 0.0, -1.0));
        // Misses and things behind the origin.
        let (o3, d3) = ray([0.0, 2.0, 0.0], [0.0, 0.0, 1.0]);
        for p in [s, e, c, b] {
            assert!(intersect(&p, &o3, &d3).is_none(), "{p:?}");
            assert!(intersect(&p, &o, &(-d)).is_none(), "{p:?}");
        }
        assert!(hits_bound(&o, &d, &Point3::new(0.0, 0.9, 5.0), 1.0));
        assert!(!hits_bound(&o, &d, &Point3::new(0.0, 1.1, 5.0), 1.0));
        assert!(!hits_bound(&o, &d, &Point3::new(0.0, 0.0, -5.0), 1.0));
    }

    #[test]
    fn room_exit_finds_the_wall() {
        let (o, d) = ray([0.0, 0.0, 0.0], [0.0, 1.0, 1.0]);
        let (t, axis, far) = room_exit(
            &o,
            &d,
            &Point3::new(-2.0, -1.0, -1.0),
            &Point3::new(2.0, 1.5, 10.0),
        )
        .unwrap();
        assert_eq!((axis, far), (1, true));
        assert!((t - 1.5 * 2f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn noise_is_bounded_and_deterministic() {
        for i in 0..200 {
            let (x, y) = (i as f64 * 0.37, i as f64 * 0.11);
            let v = fbm(7, x, y);
            assert!((0.0..=1.0).contains(&v));
            assert_eq!(v, fbm(7, x, y));
        }
        assert_ne!(value_noise(1, 0.5, 0.5), value_noise(2, 0.5, 0.5));
    }
}
