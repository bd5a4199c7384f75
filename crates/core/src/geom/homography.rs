//! Homographies typed by the spaces they map between (paper §3.4, eqs. 2–4).

use super::spaces::{Pt, Space};
use crate::{Error, Result};
use nalgebra::Matrix3;
use std::fmt;
use std::marker::PhantomData;

/// A projective map from space `From` to space `To`, stored as a 3×3 matrix acting on
/// homogeneous column vectors.
#[derive(Clone, Copy, PartialEq)]
pub struct Homography<From: Space, To: Space> {
    m: Matrix3<f64>,
    _spaces: PhantomData<(From, To)>,
}

impl<From: Space, To: Space> Homography<From, To> {
    /// Wraps a matrix; errors on a non-finite or singular one.
    pub fn from_matrix(m: Matrix3<f64>) -> Result<Self> {
        if m.iter().any(|v| !v.is_finite()) {
            return Err(Error::NonFinite(format!(
                "homography {} -> {}",
                From::NAME,
                To::NAME
            )));
        }
        let scale = m.abs().max();
        if scale == 0.0 || (m / scale).determinant().abs() < 1e-12 {
            return Err(Error::degenerate(format!(
                "singular homography {} -> {}",
                From::NAME,
                To::NAME
            )));
        }
        Ok(Self::from_matrix_unchecked(m))
    }

    /// Wraps a matrix the caller knows to be finite and invertible.
    pub fn from_matrix_unchecked(m: Matrix3<f64>) -> Self {
        Homography {
            m,
            _spaces: PhantomData,
        }
    }

    pub fn identity() -> Self {
        Self::from_matrix_unchecked(Matrix3::identity())
    }

    pub fn matrix(&self) -> &Matrix3<f64> {
        &self.m
    }

    /// Maps a point; `None` where it lands at infinity.
    pub fn apply(&self, p: Pt<From>) -> Option<Pt<To>> {
        Pt::from_homogeneous(self.m * p.homogeneous())
    }

    pub fn inverse(&self) -> Option<Homography<To, From>> {
        self.m
            .try_inverse()
            .filter(|m| m.iter().all(|v| v.is_finite()))
            .map(Homography::from_matrix_unchecked)
    }

    /// `self` followed by `next`: From -> To -> Next.
    pub fn then<Next: Space>(&self, next: &Homography<To, Next>) -> Homography<From, Next> {
        Homography::from_matrix_unchecked(next.m * self.m)
    }

    /// Scales the matrix so that its largest entry has magnitude 1 (for comparison and output).
    pub fn normalized(&self) -> Self {
        let s = self.m.abs().max();
        if s > 0.0 {
            Self::from_matrix_unchecked(self.m / s)
        } else {
            *self
        }
    }
}

impl<From: Space, To: Space> fmt::Debug for Homography<From, To> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Homography<{} -> {}>{:?}", From::NAME, To::NAME, self.m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::{ColorPx, RectPx, ThermalPx};
    use proptest::prelude::*;

    fn arb_homography() -> impl Strategy<Value = Matrix3<f64>> {
        // Well-conditioned maps near the identity with a mild projective part.
        prop::array::uniform8(-1.0f64..1.0).prop_map(|a| {
            Matrix3::new(
                1.0 + 0.3 * a[0],
                0.3 * a[1],
                50.0 * a[2],
                0.3 * a[3],
                1.0 + 0.3 * a[4],
                50.0 * a[5],
                1e-4 * a[6],
                1e-4 * a[7],
                1.0,
            )
        })
    }

    proptest! {
        #[test]
        fn inverse_round_trip(m in arb_homography(), x in 0.0f64..640.0, y in 0.0f64..480.0) {
            let h = Homography::<ColorPx, RectPx>::from_matrix(m).unwrap();
            let p = Pt::<ColorPx>::new(x, y);
            let q = h.apply(p).unwrap();
            let back = h.inverse().unwrap().apply(q).unwrap();
            prop_assert!(back.dist(&p) < 1e-6, "{:?} vs {:?}", back, p);
        }

        #[test]
        fn compose_equals_sequential(a in arb_homography(), b in arb_homography(),
                                     x in 0.0f64..640.0, y in 0.0f64..480.0) {
            let h1 = Homography::<ThermalPx, RectPx>::from_matrix(a).unwrap();
            let h2 = Homography::<RectPx, ColorPx>::from_matrix(b).unwrap();
            let p = Pt::<ThermalPx>::new(x, y);
            let seq = h2.apply(h1.apply(p).unwrap()).unwrap();
            let comp = h1.then(&h2).apply(p).unwrap();
            prop_assert!(seq.dist(&comp) < 1e-6);
        }
    }

    #[test]
    fn rejects_singular_and_nan() {
        assert!(Homography::<ColorPx, RectPx>::from_matrix(Matrix3::zeros()).is_err());
        let mut m = Matrix3::identity();
        m[(0, 2)] = f64::NAN;
        assert!(matches!(
            Homography::<ColorPx, RectPx>::from_matrix(m),
            Err(Error::NonFinite(_))
        ));
    }
}
