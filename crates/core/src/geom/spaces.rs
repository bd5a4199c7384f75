//! Zero-sized markers for the pixel spaces and a point typed by its space.

use nalgebra::{Point2, Vector3};
use std::fmt;
use std::marker::PhantomData;

/// A pixel space. Implemented only by the zero-sized markers below.
pub trait Space: Copy + Clone + fmt::Debug + Default + PartialEq + Send + Sync + 'static {
    const NAME: &'static str;
}

macro_rules! space {
    ($(#[$doc:meta])* $name:ident, $label:literal) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
        pub struct $name;
        impl Space for $name {
            const NAME: &'static str = $label;
        }
    };
}

space!(
    /// Colour-camera pixels (the reference view).
    ColorPx,
    "colour px"
);
space!(
    /// Thermal-camera pixels.
    ThermalPx,
    "thermal px"
);
space!(
    /// The shared rectified frame, where corresponding points have equal y.
    RectPx,
    "rectified px"
);

/// A 2-D point in space `S`.
#[derive(Clone, Copy, PartialEq)]
pub struct Pt<S: Space> {
    pub x: f64,
    pub y: f64,
    _space: PhantomData<S>,
}

impl<S: Space> Pt<S> {
    pub const fn new(x: f64, y: f64) -> Self {
        Pt {
            x,
            y,
            _space: PhantomData,
        }
    }

    pub fn point(&self) -> Point2<f64> {
        Point2::new(self.x, self.y)
    }

    pub fn homogeneous(&self) -> Vector3<f64> {
        Vector3::new(self.x, self.y, 1.0)
    }

    /// From homogeneous coordinates; `None` for a point at (or numerically near) infinity.
    pub fn from_homogeneous(v: Vector3<f64>) -> Option<Self> {
        if v.z.abs() <= f64::EPSILON * (v.x.abs() + v.y.abs()).max(1.0) {
            return None;
        }
        let p = Pt::new(v.x / v.z, v.y / v.z);
        p.is_finite().then_some(p)
    }

    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite()
    }

    pub fn dist(&self, other: &Self) -> f64 {
        (self.x - other.x).hypot(self.y - other.y)
    }
}

impl<S: Space> fmt::Debug for Pt<S> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "({}, {}) [{}]", self.x, self.y, S::NAME)
    }
}
