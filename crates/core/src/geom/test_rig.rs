//! Test-only random stereo rigs for the estimation tests: two ideal pinhole cameras (colour
//! 640×480 as reference at the origin, thermal of a given size), a 5–30 cm mostly horizontal
//! baseline, small random rotations, and 3-D points at 1–15 m seen by both.

use super::fundamental::Fundamental;
use super::Correspondence;
use crate::rng::Rng;
use nalgebra::{Matrix3, Rotation3, Vector3};

#[derive(Debug, Clone)]
pub(crate) struct Rig {
    pub kc: Matrix3<f64>,
    pub kt: Matrix3<f64>,
    /// Thermal camera frame: `X_t = R X_c + t`.
    pub r: Matrix3<f64>,
    pub t: Vector3<f64>,
    pub color_size: [u32; 2],
    pub thermal_size: [u32; 2],
}

fn intrinsics(rng: &mut Rng, size: [u32; 2], hfov_deg: (f64, f64)) -> Matrix3<f64> {
    let (w, h) = (size[0] as f64, size[1] as f64);
    let hfov = rng.range(hfov_deg.0, hfov_deg.1).to_radians();
    let f = 0.5 * w / (0.5 * hfov).tan();
    let cx = 0.5 * (w - 1.0) + rng.range(-0.02, 0.02) * w;
    let cy = 0.5 * (h - 1.0) + rng.range(-0.02, 0.02) * h;
    Matrix3::new(f, 0.0, cx, 0.0, f, cy, 0.0, 0.0, 1.0)
}

impl Rig {
    pub fn random(rng: &mut Rng, thermal_size: [u32; 2]) -> Rig {
        let color_size = [640, 480];
        let kc = intrinsics(rng, color_size, (45.0, 65.0));
        let kt = intrinsics(rng, thermal_size, (35.0, 55.0));
        let b = rng.range(0.05, 0.30);
        let side = if rng.uniform() < 0.5 { -1.0 } else { 1.0 };
        let centre = Vector3::new(
            side * b,
            rng.range(-0.15, 0.15) * b,
            rng.range(-0.1, 0.1) * b,
        );
        let a = 2f64.to_radians();
        let rot = Rotation3::new(Vector3::new(
            rng.range(-a, a),
            rng.range(-a, a),
            rng.range(-a, a),
        ));
        let r = *rot.matrix();
        Rig {
            kc,
            kt,
            r,
            t: -(r * centre),
            color_size,
            thermal_size,
        }
    }

    pub fn f_true(&self) -> Fundamental {
        let kti = self.kt.try_inverse().expect("intrinsics invertible");
        let kci = self.kc.try_inverse().expect("intrinsics invertible");
        Fundamental(kti.transpose() * self.t.cross_matrix() * self.r * kci).normalized()
    }

    fn project(k: &Matrix3<f64>, x: &Vector3<f64>) -> Option<(f64, f64)> {
        (x.z > 0.1).then(|| {
            let p = k * x;
            (p.x / p.z, p.y / p.z)
        })
    }

    fn inside(p: (f64, f64), size: [u32; 2]) -> bool {
        p.0 >= 0.0 && p.1 >= 0.0 && p.0 <= size[0] as f64 - 1.0 && p.1 <= size[1] as f64 - 1.0
    }

    /// A 3-D point seen by both cameras, depth 1–15 m, and its noise-free images.
    pub fn point(&self, rng: &mut Rng) -> Correspondence {
        let kci = self.kc.try_inverse().expect("intrinsics invertible");
        loop {
            let u = rng.range(0.0, self.color_size[0] as f64 - 1.0);
            let v = rng.range(0.0, self.color_size[1] as f64 - 1.0);
            let z = rng.range(1.0, 15.0);
            let x = kci * Vector3::new(u, v, 1.0) * z;
            let xt = self.r * x + self.t;
            if let Some(pt) = Self::project(&self.kt, &xt) {
                if Self::inside(pt, self.thermal_size) {
                    return Correspondence::new(u, v, pt.0, pt.1);
                }
            }
        }
    }

    /// The images of the colour pixel `(u, v)` back-projected to depth `z` (colour camera
    /// frame), when the thermal camera sees it.
    pub fn at_depth(&self, u: f64, v: f64, z: f64) -> Option<Correspondence> {
        let kci = self.kc.try_inverse().expect("intrinsics invertible");
        let x = kci * Vector3::new(u, v, 1.0) * z;
        let pt = Self::project(&self.kt, &(self.r * x + self.t))?;
        Self::inside(pt, self.thermal_size).then(|| Correspondence::new(u, v, pt.0, pt.1))
    }

    /// `n` correspondences: (noisy with σ px in each image, noise-free).
    pub fn correspondences(
        &self,
        rng: &mut Rng,
        n: usize,
        sigma: f64,
    ) -> (Vec<Correspondence>, Vec<Correspondence>) {
        let clean: Vec<_> = (0..n).map(|_| self.point(rng)).collect();
        let noisy = clean.iter().map(|c| add_noise(c, sigma, rng)).collect();
        (noisy, clean)
    }
}

pub(crate) fn add_noise(c: &Correspondence, sigma: f64, rng: &mut Rng) -> Correspondence {
    Correspondence::new(
        c.color.x + sigma * rng.normal(),
        c.color.y + sigma * rng.normal(),
        c.thermal.x + sigma * rng.normal(),
        c.thermal.y + sigma * rng.normal(),
    )
}

#[test]
fn true_f_satisfies_the_contract_convention() {
    let mut rng = Rng::new(9);
    for size in [[160, 120], [320, 240]] {
        let rig = Rig::random(&mut rng, size);
        let f = rig.f_true();
        let (_, clean) = rig.correspondences(&mut rng, 50, 0.0);
        for c in &clean {
            assert!(f.epipolar_distance_thermal(c) < 1e-9);
        }
    }
}
