//! Per-pixel look-up tables of the rig geometry (§3.4's maps, evaluated once per rig instead
//! of once per pixel per frame).
//!
//! Beyond the paper, for speed: every frame maps blob boundaries (pixel corners) into the
//! rectified frame and, inside each object's region, undistorts colour pixel centres. Those
//! inputs lie on fixed grids, so each map is evaluated once, by the same function
//! [`RigGeometry`] uses, when the pipeline is made; a frame then reads the table. Results are
//! bit-identical to calling the map, except the thermal lens's inverse: a table of its radius
//! ratio, interpolated (within 1e-5 px of Newton's answer, which costs six polynomial
//! evaluations a pixel).

use super::geometry::RigGeometry;
use crate::geom::{ColorPx, InverseRadialTable, Pt, RectPx, ThermalPx, INVERSE_TABLE_STEP_PX2};

/// A map sampled on a `w × h` grid of points `(i + offset, j + offset)`; NaN where it is
/// undefined.
#[derive(Debug, Clone)]
pub(crate) struct PointGrid {
    w: usize,
    h: usize,
    xy: Vec<[f64; 2]>,
}

impl PointGrid {
    /// Grid points per row (for a corner grid, the image's width plus one).
    pub(crate) fn columns(&self) -> usize {
        self.w
    }

    fn build(w: usize, h: usize, offset: f64, f: impl Fn(f64, f64) -> Option<(f64, f64)>) -> Self {
        let mut xy = Vec::with_capacity(w * h);
        for j in 0..h {
            for i in 0..w {
                let p = f(i as f64 + offset, j as f64 + offset);
                xy.push(p.map_or([f64::NAN; 2], |(x, y)| [x, y]));
            }
        }
        PointGrid { w, h, xy }
    }

    /// Grid points `i0..i1` of row `j` (NaN where undefined); `None` off the grid.
    #[inline]
    pub(crate) fn row(&self, j: usize, i0: usize, i1: usize) -> Option<&[[f64; 2]]> {
        if j >= self.h || i0 > i1 || i1 > self.w {
            return None;
        }
        self.xy.get(j * self.w + i0..j * self.w + i1)
    }

    /// The map at grid point (i, j); `None` off the grid or where undefined.
    #[inline]
    pub(crate) fn get(&self, i: usize, j: usize) -> Option<(f64, f64)> {
        if i >= self.w || j >= self.h {
            return None;
        }
        let [x, y] = self.xy[j * self.w + i];
        (!x.is_nan()).then_some((x, y))
    }
}

/// The tables one pipeline needs.
#[derive(Debug, Clone)]
pub(crate) struct GeometryTables {
    /// Colour pixel corners `(i − ½, j − ½)`, `(w + 1) × (h + 1)`, into the rectified frame.
    pub color_corner_rect: PointGrid,
    /// Thermal pixel corners into the rectified frame.
    pub thermal_corner_rect: PointGrid,
    /// Colour pixel centres, undistorted.
    pub color_undistorted: PointGrid,
    /// Colour pixel centres into the rectified frame.
    pub color_rect: PointGrid,
    /// The thermal lens's inverse, for the object maps.
    pub thermal_distort: Option<InverseRadialTable>,
}

impl GeometryTables {
    pub(crate) fn new(g: &RigGeometry) -> Self {
        let [cw, ch] = g.color_size.map(|v| v as usize);
        let [tw, th] = g.thermal_size.map(|v| v as usize);
        let rect = |p: Option<Pt<RectPx>>| p.map(|p| (p.x, p.y));
        GeometryTables {
            color_corner_rect: PointGrid::build(cw + 1, ch + 1, -0.5, |x, y| {
                rect(g.color_to_rect(Pt::<ColorPx>::new(x, y)))
            }),
            thermal_corner_rect: PointGrid::build(tw + 1, th + 1, -0.5, |x, y| {
                rect(g.thermal_to_rect(Pt::<ThermalPx>::new(x, y)))
            }),
            color_undistorted: PointGrid::build(cw, ch, 0.0, |x, y| Some(g.undistort_color(x, y))),
            color_rect: PointGrid::build(cw, ch, 0.0, |x, y| {
                rect(g.color_to_rect(Pt::<ColorPx>::new(x, y)))
            }),
            // Radii out to twice the farthest image corner: object maps land beyond the image
            // near its edges; farther still, `distort` itself is used.
            thermal_distort: g.thermal_distortion().map(|d| {
                let far = [
                    (0.0, 0.0),
                    (tw as f64, 0.0),
                    (0.0, th as f64),
                    (tw as f64, th as f64),
                ]
                .iter()
                .map(|&(x, y)| (x - d.center[0]).hypot(y - d.center[1]))
                .fold(0.0, f64::max);
                d.inverse_table(2.0 * far, INVERSE_TABLE_STEP_PX2)
            }),
        }
    }

    /// A pixel-corner point `(i − ½, j − ½)` (as boundary segments have) through a corner table.
    #[inline]
    pub(crate) fn corner<S: crate::geom::Space>(grid: &PointGrid, p: Pt<S>) -> Option<Pt<RectPx>> {
        let (i, j) = (p.x + 0.5, p.y + 0.5);
        if i < 0.0 || j < 0.0 {
            return None;
        }
        grid.get(i as usize, j as usize).map(|(x, y)| Pt::new(x, y))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calib::{Calibration, CalibrationQuality, DisparityRange};
    use crate::geom::{Homography, RadialDistortion};
    use crate::Pair;
    use nalgebra::Matrix3;

    #[test]
    fn tables_equal_the_maps_bit_for_bit() {
        let h = Homography::from_matrix(Matrix3::new(
            1.01, 0.02, -3.0, -0.01, 0.99, 2.0, 1e-5, -2e-5, 1.0,
        ))
        .unwrap();
        let c = Calibration {
            color_size: [40, 30],
            thermal_size: [20, 15],
            rectified_size: [40, 30],
            fundamental: Matrix3::zeros(),
            h_color: h,
            h_thermal: Homography::from_matrix(Matrix3::new(
                2.0, 0.0, 1.0, 0.0, 2.0, -1.0, 0.0, 0.0, 1.0,
            ))
            .unwrap(),
            disparity: DisparityRange {
                min: -10.0,
                max: 10.0,
            },
            distortion: Pair::new(
                Some(RadialDistortion::new([20.0, 15.0], vec![-2e-4, 1e-8, 0.0]).unwrap()),
                Some(RadialDistortion::new([10.0, 7.5], vec![3e-4, 0.0, 0.0]).unwrap()),
            ),
            quality: CalibrationQuality::default(),
            warp: None,
        };
        let g = RigGeometry::calibrated(&c).unwrap();
        let t = GeometryTables::new(&g);
        for j in 0..=30u32 {
            for i in 0..=40u32 {
                let p = Pt::<ColorPx>::new(i as f64 - 0.5, j as f64 - 0.5);
                assert_eq!(
                    GeometryTables::corner(&t.color_corner_rect, p),
                    g.color_to_rect(p)
                );
                if i < 40 && j < 30 {
                    let (x, y) = (i as f64, j as f64);
                    assert_eq!(
                        t.color_undistorted.get(i as usize, j as usize),
                        Some(g.undistort_color(x, y))
                    );
                }
            }
        }
        let p = Pt::<ThermalPx>::new(19.5, 14.5);
        assert_eq!(
            GeometryTables::corner(&t.thermal_corner_rect, p),
            g.thermal_to_rect(p)
        );
        assert_eq!(t.color_rect.get(40, 0), None);
    }
}
