//! Camera models of the paper's §3: the pinhole camera `P = K[R|t]` (§3.1) with an optional
//! lens model (§3.2, [`LensDistortion`]), the parallel-projection family (§3.3: affine,
//! weak-perspective, scaled-orthographic), the plane homography between two views and the
//! rectified blob homography (§3.4, eqs. 2–5).
//!
//! ## Conventions
//! - A camera is typed by the pixel space it images into (`Camera<ColorPx>` ...), so its
//!   projections can only meet homographies of that space.
//! - Pose is world → camera: `X_cam = R X_world + t`; the camera looks along its +z, x right,
//!   y down (as the pixel axes). The centre is `C = −Rᵀ t`.
//! - "Ideal" pixels are `K X_cam / z`; with a lens model, raw pixels are the ideal ones
//!   distorted (the lens model maps raw → ideal in closed form, as the paper writes it).
//!   Plane and blob homographies act on ideal (undistorted) pixels.

use super::homography::Homography;
use super::lens::LensDistortion;
use super::spaces::{ColorPx, Pt, RectPx, Space, ThermalPx};
use crate::{Error, Result};
use nalgebra::{Matrix2x4, Matrix3, Matrix3x4, Point3, Vector2, Vector3};
use serde::{Deserialize, Serialize};
use std::marker::PhantomData;

/// Tolerance on `RᵀR = I` and `det R = 1` when a rotation is accepted.
pub const ROTATION_TOLERANCE: f64 = 1e-6;

/// The intrinsic matrix `K = [[fx, s, cx], [0, fy, cy], [0, 0, 1]]` (§3.1), in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    pub fx: f64,
    pub fy: f64,
    #[serde(default)]
    pub skew: f64,
    pub cx: f64,
    pub cy: f64,
}

impl Intrinsics {
    /// Validated intrinsics: finite, positive focal lengths.
    pub fn new(fx: f64, fy: f64, skew: f64, cx: f64, cy: f64) -> Result<Self> {
        let k = Intrinsics {
            fx,
            fy,
            skew,
            cx,
            cy,
        };
        k.validate()?;
        Ok(k)
    }

    /// Square pixels, no skew, principal point at the image centre `((w−1)/2, (h−1)/2)`
    /// (pixel origin at the centre of the top-left pixel).
    pub fn centred(f: f64, width: u32, height: u32) -> Result<Self> {
        Self::new(
            f,
            f,
            0.0,
            (width as f64 - 1.0) / 2.0,
            (height as f64 - 1.0) / 2.0,
        )
    }

    pub fn validate(&self) -> Result<()> {
        let v = [self.fx, self.fy, self.skew, self.cx, self.cy];
        if v.iter().any(|x| !x.is_finite()) {
            return Err(Error::NonFinite(format!("intrinsics {self:?}")));
        }
        if self.fx <= 0.0 || self.fy <= 0.0 {
            return Err(Error::invalid(
                "intrinsics",
                format!(
                    "focal lengths must be positive, got fx {} fy {}",
                    self.fx, self.fy
                ),
            ));
        }
        Ok(())
    }

    pub fn matrix(&self) -> Matrix3<f64> {
        Matrix3::new(
            self.fx, self.skew, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0,
        )
    }

    /// `K⁻¹` in closed form (upper triangular with positive diagonal, always invertible).
    pub fn inverse_matrix(&self) -> Matrix3<f64> {
        let (fx, fy, s, cx, cy) = (self.fx, self.fy, self.skew, self.cx, self.cy);
        Matrix3::new(
            1.0 / fx,
            -s / (fx * fy),
            (s * cy - cx * fy) / (fx * fy),
            0.0,
            1.0 / fy,
            -cy / fy,
            0.0,
            0.0,
            1.0,
        )
    }
}

fn check_rotation(r: &Matrix3<f64>) -> Result<()> {
    if r.iter().any(|v| !v.is_finite()) {
        return Err(Error::NonFinite(format!("rotation {r:?}")));
    }
    let ortho = (r.transpose() * r - Matrix3::identity()).abs().max();
    let det = r.determinant();
    if ortho > ROTATION_TOLERANCE || (det - 1.0).abs() > ROTATION_TOLERANCE {
        return Err(Error::invalid(
            "rotation",
            format!("not a proper rotation (|RᵀR − I| = {ortho:.3e}, det = {det:.6})"),
        ));
    }
    Ok(())
}

fn check_vector(what: &str, v: &Vector3<f64>) -> Result<()> {
    if v.iter().any(|x| !x.is_finite()) {
        return Err(Error::NonFinite(format!("{what} {v:?}")));
    }
    Ok(())
}

/// Pinhole camera `P = K[R|t]` (§3.1; 11 degrees of freedom: 5 intrinsic, 3 rotation,
/// 3 translation) with an optional lens model (§3.2), imaging into pixel space `S`.
#[derive(Debug, Clone, PartialEq)]
pub struct Camera<S: Space> {
    pub intrinsics: Intrinsics,
    rotation: Matrix3<f64>,
    translation: Vector3<f64>,
    pub lens: Option<LensDistortion>,
    _space: PhantomData<S>,
}

impl<S: Space> Camera<S> {
    /// A camera with pose world → camera `X_cam = R X + t`; errors on invalid intrinsics, a
    /// non-rotation `R` or a non-finite `t`.
    pub fn new(
        intrinsics: Intrinsics,
        rotation: Matrix3<f64>,
        translation: Vector3<f64>,
    ) -> Result<Self> {
        intrinsics.validate()?;
        check_rotation(&rotation)?;
        check_vector("translation", &translation)?;
        Ok(Camera {
            intrinsics,
            rotation,
            translation,
            lens: None,
            _space: PhantomData,
        })
    }

    /// A camera at world position `centre` with orientation `rotation` (world → camera).
    pub fn at_centre(
        intrinsics: Intrinsics,
        rotation: Matrix3<f64>,
        centre: Point3<f64>,
    ) -> Result<Self> {
        check_vector("camera centre", &centre.coords)?;
        Self::new(intrinsics, rotation, -(rotation * centre.coords))
    }

    pub fn with_lens(mut self, lens: Option<LensDistortion>) -> Self {
        self.lens = lens.filter(|l| !l.is_identity());
        self
    }

    pub fn rotation(&self) -> &Matrix3<f64> {
        &self.rotation
    }

    pub fn translation(&self) -> &Vector3<f64> {
        &self.translation
    }

    /// The 3×4 projection matrix `K[R|t]` (ideal pixels).
    pub fn matrix(&self) -> Matrix3x4<f64> {
        let mut rt = Matrix3x4::zeros();
        rt.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.rotation);
        rt.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.translation);
        self.intrinsics.matrix() * rt
    }

    /// The camera centre `C = −Rᵀ t` in world coordinates.
    pub fn centre(&self) -> Point3<f64> {
        Point3::from(-(self.rotation.transpose() * self.translation))
    }

    /// World point to camera coordinates.
    pub fn to_camera(&self, x: &Point3<f64>) -> Vector3<f64> {
        self.rotation * x.coords + self.translation
    }

    /// Camera coordinates to world point.
    pub fn to_world(&self, xc: &Vector3<f64>) -> Point3<f64> {
        Point3::from(self.rotation.transpose() * (xc - self.translation))
    }

    /// Depth (camera z) of a world point.
    pub fn depth(&self, x: &Point3<f64>) -> f64 {
        self.to_camera(x).z
    }

    /// Ideal (undistorted) pixel of a world point; `None` at or behind the camera plane.
    pub fn project_ideal(&self, x: &Point3<f64>) -> Option<Pt<S>> {
        let xc = self.to_camera(x);
        if xc.z <= 0.0 || !xc.z.is_finite() {
            return None;
        }
        Pt::from_homogeneous(self.intrinsics.matrix() * xc)
    }

    /// Raw pixel of a world point: ideal projection, then the lens distortion if any;
    /// `None` behind the camera or where the lens model has no preimage.
    pub fn project(&self, x: &Point3<f64>) -> Option<Pt<S>> {
        let p = self.project_ideal(x)?;
        match &self.lens {
            None => Some(p),
            Some(lens) => lens.distort(p.x, p.y).map(|(x, y)| Pt::new(x, y)),
        }
    }

    /// Raw pixel to ideal pixel (identity without a lens model).
    pub fn undistort(&self, p: Pt<S>) -> Pt<S> {
        match &self.lens {
            None => p,
            Some(lens) => {
                let (x, y) = lens.undistort(p.x, p.y);
                Pt::new(x, y)
            }
        }
    }

    /// Direction (world frame, not normalised) of the ray through an ideal pixel.
    pub fn ray_ideal(&self, p: Pt<S>) -> Vector3<f64> {
        self.rotation.transpose() * (self.intrinsics.inverse_matrix() * p.homogeneous())
    }

    /// The world point on the ray of raw pixel `p` at camera depth `depth` (camera z, not
    /// distance along the ray); `None` for a non-positive or non-finite depth or pixel.
    pub fn back_project(&self, p: Pt<S>, depth: f64) -> Option<Point3<f64>> {
        if !(depth.is_finite() && depth > 0.0 && p.is_finite()) {
            return None;
        }
        let q = self.undistort(p);
        let xc = self.intrinsics.inverse_matrix() * q.homogeneous() * depth;
        Some(self.to_world(&xc))
    }
}

/// The parallel-projection models of §3.3, from most to least general. Degrees of freedom as
/// the paper counts them: the 5 intrinsics of `K` plus the 3 of the rotation (the camera
/// centre is at infinity, so position adds none in the paper's normalised eq. 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ParallelModel {
    /// Eq. (1), any skew: 8 parameters.
    Affine,
    /// Skew 0: 7 parameters.
    WeakPerspective,
    /// Skew 0 and `fx = fy`: 6 parameters.
    ScaledOrthographic,
}

impl ParallelModel {
    /// The paper's parameter count (8, 7, 6).
    pub const fn parameters(self) -> usize {
        match self {
            ParallelModel::Affine => 8,
            ParallelModel::WeakPerspective => 7,
            ParallelModel::ScaledOrthographic => 6,
        }
    }
}

/// A parallel-projection camera (§3.3). Projection:
/// `x = [[fx, s], [0, fy]] (X_cam.x, X_cam.y)ᵀ / z0 + (cx, cy)` with `X_cam = R X + t`.
///
/// The paper's eq. (1) `P∞ = K [[r1ᵀ 0], [r2ᵀ 0], [0 0 0 1]]` is the case `t = 0`, `z0 = 1`. We
/// keep the translation and the reference depth `z0` (Hartley & Zisserman's general affine
/// camera, whose last row is `(0, 0, 0, z0)`) because that is what lets the model stand in
/// for a pinhole camera at average object depth `z0`, the "scaling by a factor proportional to
/// the inverse of the average depth" of the paper's Fig. 3.
#[derive(Debug, Clone, PartialEq)]
pub struct AffineCamera<S: Space> {
    pub intrinsics: Intrinsics,
    rotation: Matrix3<f64>,
    translation: Vector3<f64>,
    reference_depth: f64,
    model: ParallelModel,
    _space: PhantomData<S>,
}

impl<S: Space> AffineCamera<S> {
    /// Errors where the intrinsics break the model's constraints (skew ≠ 0 for weak
    /// perspective; also `fx ≠ fy` for scaled orthographic) or `z0` is not positive.
    pub fn new(
        model: ParallelModel,
        intrinsics: Intrinsics,
        rotation: Matrix3<f64>,
        translation: Vector3<f64>,
        reference_depth: f64,
    ) -> Result<Self> {
        intrinsics.validate()?;
        check_rotation(&rotation)?;
        check_vector("translation", &translation)?;
        if !(reference_depth.is_finite() && reference_depth > 0.0) {
            return Err(Error::invalid(
                "reference depth",
                format!("must be positive and finite, got {reference_depth}"),
            ));
        }
        let needs_zero_skew = model != ParallelModel::Affine;
        if needs_zero_skew && intrinsics.skew != 0.0 {
            return Err(Error::invalid(
                "weak-perspective camera",
                format!("skew must be 0, got {}", intrinsics.skew),
            ));
        }
        if model == ParallelModel::ScaledOrthographic && intrinsics.fx != intrinsics.fy {
            return Err(Error::invalid(
                "scaled-orthographic camera",
                format!(
                    "fx must equal fy, got {} and {}",
                    intrinsics.fx, intrinsics.fy
                ),
            ));
        }
        Ok(AffineCamera {
            intrinsics,
            rotation,
            translation,
            reference_depth,
            model,
            _space: PhantomData,
        })
    }

    /// The parallel approximation of a pinhole camera at average depth `z0` (same K and pose).
    pub fn approximating(camera: &Camera<S>, model: ParallelModel, z0: f64) -> Result<Self> {
        Self::new(
            model,
            camera.intrinsics,
            camera.rotation,
            camera.translation,
            z0,
        )
    }

    pub fn model(&self) -> ParallelModel {
        self.model
    }

    pub fn reference_depth(&self) -> f64 {
        self.reference_depth
    }

    /// The 3×4 matrix `K [[r1ᵀ t1], [r2ᵀ t2], [0 0 0 z0]]`; its last row is `(0, 0, 0, z0)`, so
    /// parallel world rays map to one pixel.
    pub fn matrix(&self) -> Matrix3x4<f64> {
        let mut e = Matrix3x4::zeros();
        e.fixed_view_mut::<2, 3>(0, 0)
            .copy_from(&self.rotation.fixed_view::<2, 3>(0, 0));
        e[(0, 3)] = self.translation.x;
        e[(1, 3)] = self.translation.y;
        e[(2, 3)] = self.reference_depth;
        self.intrinsics.matrix() * e
    }

    /// The 2×4 affine map (pixels from homogeneous world points).
    pub fn affine_matrix(&self) -> Matrix2x4<f64> {
        let m = self.matrix() / self.reference_depth;
        m.fixed_view::<2, 4>(0, 0).into_owned()
    }

    /// Pixel of a world point (defined everywhere: there is no "behind" for parallel rays).
    pub fn project(&self, x: &Point3<f64>) -> Pt<S> {
        let xc = self.rotation * x.coords + self.translation;
        let k = &self.intrinsics;
        let v = Vector2::new(xc.x, xc.y) / self.reference_depth;
        Pt::new(k.fx * v.x + k.skew * v.y + k.cx, k.fy * v.y + k.cy)
    }
}

/// Homography induced by the plane `nᵀ X = d` (camera-1 coordinates) between the ideal pixels
/// of two cameras: `H = K2 (R + t nᵀ / d) K1⁻¹` with `R = R2 R1ᵀ`, `t = t2 − R t1` the pose of
/// camera 2 relative to camera 1 (a plane point satisfies `nᵀX/d = 1`, so
/// `X2 = R X1 + t = (R + t nᵀ/d) X1`). Hartley & Zisserman's `R − t nᵀ/d` is the same map for
/// their plane `nᵀX + d = 0`. Errors for `d = 0` (plane through the centre of camera 1), a
/// zero normal, or a plane through the centre of camera 2 (singular map).
pub fn plane_homography<A: Space, B: Space>(
    cam1: &Camera<A>,
    cam2: &Camera<B>,
    normal: Vector3<f64>,
    d: f64,
) -> Result<Homography<A, B>> {
    check_vector("plane normal", &normal)?;
    if !d.is_finite() || d == 0.0 || normal.norm() == 0.0 {
        return Err(Error::degenerate(format!(
            "plane nᵀX = d with n = {normal:?}, d = {d} does not induce a homography"
        )));
    }
    let r = cam2.rotation * cam1.rotation.transpose();
    let t = cam2.translation - r * cam1.translation;
    let m = cam2.intrinsics.matrix()
        * (r + t * normal.transpose() / d)
        * cam1.intrinsics.inverse_matrix();
    Homography::from_matrix(m)
}

/// `adj(M)`, a non-zero multiple of `M⁻¹` for an invertible `M`: for homographies the scale is
/// irrelevant, so this inverts without a failure path.
fn adjugate(m: &Matrix3<f64>) -> Matrix3<f64> {
    let c = |r0: usize, r1: usize, c0: usize, c1: usize| {
        m[(r0, c0)] * m[(r1, c1)] - m[(r0, c1)] * m[(r1, c0)]
    };
    Matrix3::new(
        c(1, 2, 1, 2),
        -c(0, 2, 1, 2),
        c(0, 1, 1, 2),
        -c(1, 2, 0, 2),
        c(0, 2, 0, 2),
        -c(0, 1, 0, 2),
        c(1, 2, 0, 1),
        -c(0, 2, 0, 1),
        c(0, 1, 0, 1),
    )
}

/// The blob homography (§3.4, eqs. 4–5): thermal pixels to colour pixels for one object of
/// rectified disparity `d = x'_t − x'_c` (the contract's sign):
/// `H = H_c⁻¹ · [[1, 0, −d], [0, 1, 0], [0, 0, 1]] · H_t`.
///
/// The paper writes `H = H1⁻¹ H' H2` with `H' = [[1, 0, d], ...]` and `x'_2 − x'_1 = d`, but its
/// eqs. (2) and (3) disagree on the direction of `H'` (eq. 3 maps view 1 to view 2, eq. 4 needs
/// view 2 to view 1). Working it through for thermal → colour: `x'_t = H_t x_t`, then
/// `x'_c = x'_t − d` (same row), then `x_c = H_c⁻¹ x'_c`; hence the `−d`. A non-finite
/// disparity gives a matrix whose [`Homography::apply`] returns `None`.
pub fn blob_homography(
    h_color: &Homography<ColorPx, RectPx>,
    h_thermal: &Homography<ThermalPx, RectPx>,
    disparity: f64,
) -> Homography<ThermalPx, ColorPx> {
    let shift = Matrix3::new(1.0, 0.0, -disparity, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
    let m = adjugate(h_color.matrix()) * shift * h_thermal.matrix();
    Homography::from_matrix_unchecked(m).normalized()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use nalgebra::Rotation3;
    use proptest::prelude::*;

    fn rot(rx: f64, ry: f64, rz: f64) -> Matrix3<f64> {
        *Rotation3::from_euler_angles(rx, ry, rz).matrix()
    }

    fn vga() -> Intrinsics {
        Intrinsics::new(1428.6, 1430.0, 0.5, 319.5, 239.5).unwrap()
    }

    proptest! {
        #[test]
        fn project_back_project_round_trip(rx in -0.3f64..0.3, ry in -0.3f64..0.3, rz in -0.3f64..0.3,
                                           tx in -1.0f64..1.0, ty in -1.0f64..1.0, tz in -1.0f64..1.0,
                                           u in 0.0f64..640.0, v in 0.0f64..480.0, z in 0.2f64..50.0,
                                           k1 in -2e-7f64..2e-7, d1 in -1e-6f64..1e-6) {
            let lens = LensDistortion::new([320.0, 240.0], vec![k1], vec![d1, -d1]).unwrap();
            let cam = Camera::<ColorPx>::new(vga(), rot(rx, ry, rz), Vector3::new(tx, ty, tz))
                .unwrap()
                .with_lens(Some(lens));
            let p = Pt::new(u, v);
            let x = cam.back_project(p, z).unwrap();
            prop_assert!((cam.depth(&x) - z).abs() < 1e-9 * z.max(1.0));
            let q = cam.project(&x).unwrap();
            prop_assert!(q.dist(&p) < 1e-6, "{q:?} vs {p:?}");
            // The projection matrix agrees with the step-by-step ideal projection.
            let h = cam.matrix() * x.to_homogeneous();
            let ideal = cam.project_ideal(&x).unwrap();
            prop_assert!((h.x / h.z - ideal.x).abs() < 1e-6 && (h.y / h.z - ideal.y).abs() < 1e-6);
        }

        #[test]
        fn plane_homography_maps_plane_points(rx in -0.2f64..0.2, ry in -0.2f64..0.2,
                                              tx in -0.5f64..0.5, ty in -0.2f64..0.2,
                                              nx in -0.5f64..0.5, ny in -0.5f64..0.5, d in 2.0f64..20.0,
                                              u in 0.0f64..640.0, v in 0.0f64..480.0) {
            // Camera 1 itself is posed away from the world origin to test the relative pose.
            let c1 = Camera::<ColorPx>::new(vga(), rot(0.05, -0.1, 0.02), Vector3::new(0.3, -0.2, 0.1)).unwrap();
            let c2 = Camera::<ThermalPx>::new(Intrinsics::new(800.0, 810.0, 0.0, 160.0, 120.0).unwrap(),
                                              rot(rx, ry, 0.0) * c1.rotation(),
                                              Vector3::new(tx, ty, 0.05)).unwrap();
            let n = Vector3::new(nx, ny, 1.0).normalize();
            let h = plane_homography(&c1, &c2, n, d).unwrap();
            // The point of the plane nᵀX_cam1 = d seen at pixel (u, v) of camera 1.
            let ray = c1.intrinsics.inverse_matrix() * Vector3::new(u, v, 1.0);
            let s = d / n.dot(&ray);
            prop_assume!(s > 0.0);
            let x = c1.to_world(&(ray * s));
            let p1 = c1.project_ideal(&x).unwrap();
            prop_assume!(c2.depth(&x) > 0.1);
            let p2 = c2.project_ideal(&x).unwrap();
            let q = h.apply(p1).unwrap();
            prop_assert!(q.dist(&p2) < 1e-6 * (1.0 + p2.x.abs() + p2.y.abs()), "{q:?} vs {p2:?}");
        }
    }

    #[test]
    fn centre_projects_nowhere_and_pose_round_trips() {
        let c = Point3::new(1.0, 2.0, -3.0);
        let cam = Camera::<ColorPx>::at_centre(vga(), rot(0.1, 0.2, 0.3), c).unwrap();
        assert!((cam.centre() - c).norm() < 1e-12);
        assert!(cam.project(&c).is_none());
        let ahead = cam.to_world(&Vector3::new(0.0, 0.0, 5.0));
        let p = cam.project(&ahead).unwrap();
        assert!((p.x - 319.5).abs() < 1e-9 && (p.y - 239.5).abs() < 1e-9);
        let behind = cam.to_world(&Vector3::new(0.0, 0.0, -5.0));
        assert!(cam.project(&behind).is_none());
    }

    #[test]
    fn k_inverse_is_inverse() {
        let k = vga();
        let e = (k.matrix() * k.inverse_matrix() - Matrix3::identity())
            .abs()
            .max();
        assert!(e < 1e-12, "{e}");
    }

    #[test]
    fn rejects_bad_parameters() {
        assert!(Intrinsics::new(-1.0, 1.0, 0.0, 0.0, 0.0).is_err());
        assert!(Intrinsics::new(f64::NAN, 1.0, 0.0, 0.0, 0.0).is_err());
        let k = vga();
        let mut r = Matrix3::identity();
        r[(0, 0)] = 2.0;
        assert!(Camera::<ColorPx>::new(k, r, Vector3::zeros()).is_err());
        let mirror = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -1.0));
        assert!(Camera::<ColorPx>::new(k, mirror, Vector3::zeros()).is_err());
        assert!(
            Camera::<ColorPx>::new(k, Matrix3::identity(), Vector3::new(f64::NAN, 0.0, 0.0))
                .is_err()
        );
        let cam = Camera::<ColorPx>::new(k, Matrix3::identity(), Vector3::zeros()).unwrap();
        assert!(cam.back_project(Pt::new(1.0, 1.0), 0.0).is_none());
        assert!(plane_homography(&cam, &cam, Vector3::z(), 0.0).is_err());
    }

    #[test]
    fn parallel_models_constraints_and_counts() {
        let k = vga(); // skew 0.5, fx != fy
        let r = Matrix3::identity();
        let t = Vector3::zeros();
        assert!(AffineCamera::<ColorPx>::new(ParallelModel::Affine, k, r, t, 1.0).is_ok());
        assert!(
            AffineCamera::<ColorPx>::new(ParallelModel::WeakPerspective, k, r, t, 1.0).is_err()
        );
        let k0 = Intrinsics { skew: 0.0, ..k };
        assert!(
            AffineCamera::<ColorPx>::new(ParallelModel::WeakPerspective, k0, r, t, 1.0).is_ok()
        );
        assert!(
            AffineCamera::<ColorPx>::new(ParallelModel::ScaledOrthographic, k0, r, t, 1.0).is_err()
        );
        let ks = Intrinsics { fy: k.fx, ..k0 };
        assert!(
            AffineCamera::<ColorPx>::new(ParallelModel::ScaledOrthographic, ks, r, t, 1.0).is_ok()
        );
        assert!(AffineCamera::<ColorPx>::new(ParallelModel::Affine, k, r, t, 0.0).is_err());
        assert_eq!(
            [
                ParallelModel::Affine,
                ParallelModel::WeakPerspective,
                ParallelModel::ScaledOrthographic
            ]
            .map(ParallelModel::parameters),
            [8, 7, 6]
        );
    }

    #[test]
    fn affine_projection_matches_its_matrix_and_ignores_depth() {
        let cam = AffineCamera::<ColorPx>::new(
            ParallelModel::Affine,
            vga(),
            rot(0.1, -0.2, 0.3),
            Vector3::new(0.1, 0.2, 0.3),
            4.0,
        )
        .unwrap();
        let x = Point3::new(0.3, -0.4, 5.0);
        let p = cam.project(&x);
        let h = cam.matrix() * x.to_homogeneous();
        assert!((h.x / h.z - p.x).abs() < 1e-9 && (h.y / h.z - p.y).abs() < 1e-9);
        let a = cam.affine_matrix() * x.to_homogeneous();
        assert!((a.x - p.x).abs() < 1e-9 && (a.y - p.y).abs() < 1e-9);
        // Moving along the optical axis does not move the projection: parallel rays.
        let axis = cam.rotation.transpose() * Vector3::z();
        let q = cam.project(&(x + axis * 3.0));
        assert!(q.dist(&p) < 1e-9);
    }

    /// §3.3: weak perspective is a good approximation when the depth variation is small
    /// against the average depth. The error at pixel radius ρ from the principal point and
    /// depth z is ρ |z − z0| / z0, so a 1 % depth spread gives under 1 % of ρ.
    #[test]
    fn weak_perspective_approximates_pinhole_for_small_depth_variation() {
        let k = Intrinsics::centred(1428.6, 640, 480).unwrap();
        let pin =
            Camera::<ColorPx>::new(k, rot(0.02, 0.1, -0.05), Vector3::new(0.2, 0.1, 0.0)).unwrap();
        let mut rng = Rng::new(5);
        for (z0, spread, bound_px) in [(10.0, 0.05, 2.0), (10.0, 0.5, 18.0), (30.0, 0.1, 1.4)] {
            let wp = AffineCamera::approximating(&pin, ParallelModel::WeakPerspective, z0).unwrap();
            let mut worst: f64 = 0.0;
            for _ in 0..500 {
                let p = Pt::new(rng.range(0.0, 639.0), rng.range(0.0, 479.0));
                let z = z0 + rng.range(-spread, spread);
                let x = pin.back_project(p, z).unwrap();
                worst = worst.max(wp.project(&x).dist(&p));
            }
            // ρ ≤ 400 px in VGA, so the worst error is at most 400 · spread / z0.
            assert!(
                worst <= 400.0 * spread / z0 + 1e-9,
                "z0 {z0} spread {spread}: {worst}"
            );
            assert!(worst < bound_px, "z0 {z0} spread {spread}: {worst}");
        }
    }

    #[test]
    fn blob_homography_maps_equal_disparity_points() {
        let hc = Homography::<ColorPx, RectPx>::from_matrix(Matrix3::new(
            1.01, 0.02, -3.0, -0.01, 0.99, 2.0, 1e-5, -2e-5, 1.0,
        ))
        .unwrap();
        let ht = Homography::<ThermalPx, RectPx>::from_matrix(Matrix3::new(
            0.5, 0.01, 10.0, 0.0, 0.52, -4.0, 2e-5, 1e-5, 1.0,
        ))
        .unwrap();
        let d = -23.5;
        let h = blob_homography(&hc, &ht, d);
        let ht_inv = ht.inverse().unwrap();
        for (x, y) in [(10.0, 20.0), (300.0, 200.0), (600.0, 450.0)] {
            // A colour point and the thermal point at disparity d on the same rectified row.
            let pc = Pt::<ColorPx>::new(x, y);
            let rc = hc.apply(pc).unwrap();
            let pt = ht_inv.apply(Pt::new(rc.x + d, rc.y)).unwrap();
            let q = h.apply(pt).unwrap();
            assert!(q.dist(&pc) < 1e-9, "{q:?} vs {pc:?}");
        }
        assert!(blob_homography(&hc, &ht, f64::NAN)
            .apply(Pt::new(1.0, 1.0))
            .is_none());
    }
}
