//! `Pair<T>`: one value per camera, so that every per-camera stage is one call on a pair
//! instead of duplicated `_color` / `_thermal` variables.

use serde::{Deserialize, Serialize};

/// A value for each of the two cameras.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Pair<T> {
    pub color: T,
    pub thermal: T,
}

impl<T> Pair<T> {
    pub fn new(color: T, thermal: T) -> Self {
        Pair { color, thermal }
    }

    pub fn map<U>(self, mut f: impl FnMut(T) -> U) -> Pair<U> {
        Pair {
            color: f(self.color),
            thermal: f(self.thermal),
        }
    }

    pub fn zip<U>(self, other: Pair<U>) -> Pair<(T, U)> {
        Pair {
            color: (self.color, other.color),
            thermal: (self.thermal, other.thermal),
        }
    }

    pub fn as_ref(&self) -> Pair<&T> {
        Pair {
            color: &self.color,
            thermal: &self.thermal,
        }
    }

    pub fn as_mut(&mut self) -> Pair<&mut T> {
        Pair {
            color: &mut self.color,
            thermal: &mut self.thermal,
        }
    }
}

impl<T, E> Pair<Result<T, E>> {
    /// Both results, or the first error (colour first).
    pub fn transpose(self) -> Result<Pair<T>, E> {
        Ok(Pair {
            color: self.color?,
            thermal: self.thermal?,
        })
    }
}
