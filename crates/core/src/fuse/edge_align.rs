//! Beyond the paper (§5, Algorithm 1, refined): an object's disparity from where its thermal
//! silhouette's edges meet colour edges.
//!
//! Algorithm 1 pairs the crossings of the colour and the thermal contours on each scan line.
//! Where colour segments a person badly (a suit the colour of the wall, so that the colour
//! blob is the face, a hand and the person's own cast shadow) the surviving pairs are
//! fragments against the silhouette and the per-frame estimate scatters by pixels; the
//! tracker's median cannot remove a bias that most frames share. The image edges are still
//! there: shading separates a body from a flat wall, and the body occludes its own shadow
//! along its outline. So around Algorithm 1's answer (or the tracked disparity) the
//! disparity is searched that best lays the thermal silhouette's edges on the colour
//! image's edges:
//!
//! `S(d) = Σ |∂x z_d(p)| · |∂x L(p)|` over the colour pixels `p` around the object,
//!
//! where `z_d` is the thermal background model's z-score image read through the object's
//! map at disparity `d` (so static warm structure, which the model explains, has no edge)
//! and `L = R + G + B`. Only horizontal gradients carry disparity. Over a person's box a
//! change of disparity moves the mapped silhouette by a nearly constant number of colour
//! pixels `q` per rectified pixel, so the map is evaluated once, at the search's centre, and
//! `S` is a correlation over integer colour-pixel shifts with a parabola through its peak:
//! one mapping of the region instead of one per candidate disparity.
//!
//! The search gives no answer where the peak lies on the window's edge (the right answer is
//! outside it, or there is no edge to find), where the region has no thermal or colour
//! gradient, or where the map is degenerate; Algorithm 1's estimate then stands.
//!
//! Written by hand: no crate does multimodal edge alignment under a per-object homography.

use super::geometry::ObjectMap;
use super::sample::bilinear;
use super::tables::PointGrid;
use crate::bgs::{CodebookModel, ColorFrame};

/// Rows of the region searched: every `ROW_STEP`-th.
const ROW_STEP: usize = 2;

/// Buffers reused across objects and frames.
#[derive(Debug, Default)]
pub(crate) struct EdgeScratch {
    ox: Vec<f64>,
    oy: Vec<f64>,
    z_row: Vec<f32>,
    rows: DiffRows,
    /// |∂x z| and ‖∂x E‖ over the region, row-major.
    gz: Vec<f32>,
    gl: Vec<f32>,
    /// The correlation at each shift.
    score: Vec<f64>,
}

/// What the search reads.
pub(crate) struct EdgeInputs<'a> {
    pub color: ColorFrame<'a>,
    /// The thermal model's z image (row-major, `thermal_size`).
    pub z: &'a [f32],
    pub thermal_size: (u32, u32),
}

/// One object's search.
pub(crate) struct EdgeSearch<'a> {
    /// Colour pixel centres, undistorted.
    pub undistorted: &'a PointGrid,
    /// The colour background model (its most used codeword's colour per pixel).
    pub background: &'a CodebookModel,
    /// The object's map at the search's centre disparity, and at one rectified pixel more.
    pub map: ObjectMap<'a>,
    pub map_next: ObjectMap<'a>,
    pub centre: f64,
    /// Half-width of the search, rectified px.
    pub window_px: f64,
    /// The thermal blob's box in colour pixels at the centre, `[x, y, w, h]`.
    pub silhouette: [f64; 4],
    /// Thermal pixels `[x0, y0, x1, y1]` (inclusive) the object's z may be read from: its
    /// blob's box, widened a little, so that nearby warm things do not lend it their edges.
    pub thermal_box: [u32; 4],
}

/// The disparity within the window whose mapped thermal edges best meet the colour edges.
#[inline(always)]
pub(crate) fn edge_disparity(
    inputs: &EdgeInputs<'_>,
    search: &EdgeSearch<'_>,
    s: &mut EdgeScratch,
) -> Option<f64> {
    let (cw, ch) = inputs.color.dimensions();
    let (tw, th) = inputs.thermal_size;
    if tw == 0 || th == 0 || inputs.z.len() < tw as usize * th as usize || cw < 3 || ch < 1 {
        return None;
    }
    let q = shift_per_disparity(search, (cw, ch))?;
    let shifts = (search.window_px * q.abs()).ceil() as usize;
    if shifts == 0 || shifts > 64 {
        return None;
    }
    // The box, widened by the search and the gradients' reach; columns 1..w-1 have a
    // central difference.
    let [bx, by, bw, bh] = search.silhouette;
    let m = shifts as f64 + 2.0;
    let x0 = ((bx - m).floor().max(1.0) as usize).min(cw as usize - 1);
    let x1 = ((bx + bw + m).ceil().max(0.0) as usize).min(cw as usize - 1);
    let y0 = ((by - 1.0).floor().max(0.0) as usize).min(ch as usize);
    let y1 = ((by + bh + 1.0).ceil().max(0.0) as usize).min(ch as usize);
    if x1 < x0 + 2 * shifts + 3 || y1 <= y0 {
        return None;
    }
    let rw = x1 - x0;
    // Every other row: the search's answer is the same to a few hundredths of a pixel, at
    // half the cost.
    let rows = (y1 - y0).div_ceil(ROW_STEP);
    s.gz.clear();
    s.gz.resize(rw * rows, 0.0);
    s.gl.clear();
    s.gl.resize(rw * rows, 0.0);
    s.ox.resize(rw, 0.0);
    s.oy.resize(rw, 0.0);
    s.z_row.resize(rw, f32::NAN);
    let tb = search.thermal_box;
    for (r, y) in (y0..y1).step_by(ROW_STEP).enumerate() {
        let Some(und) = search.undistorted.row(y, x0, x1) else {
            continue;
        };
        search.map.apply_row_undistorted(und, &mut s.ox, &mut s.oy);
        z_row_in_box(inputs.z, (tw, th), tb, (&s.ox, &s.oy), &mut s.z_row);
        let gz = &mut s.gz[r * rw + 1..(r + 1) * rw - 1];
        for (g, w) in gz.iter_mut().zip(s.z_row.windows(3)) {
            let d = (w[2] - w[0]).abs();
            *g = if d.is_nan() { 0.0 } else { d };
        }
        difference_gradient(
            inputs.color,
            search.background,
            y,
            x0,
            &mut s.rows,
            &mut s.gl[r * rw..(r + 1) * rw],
        );
    }
    // S(i) = Σ gl[x] · gz[x − i]: the silhouette moved i colour px to the right.
    let n = 2 * shifts + 1;
    s.score.clear();
    s.score.resize(n, 0.0);
    let score = &mut s.score;
    let (a0, a1) = (shifts, rw - shifts);
    for r in 0..rows {
        let gl = &s.gl[r * rw + a0..r * rw + a1];
        for (j, sc) in score.iter_mut().enumerate() {
            // gz[x − i] for x in a0..a1, i = j − shifts.
            let start = r * rw + a0 + shifts - j;
            *sc += dot(gl, &s.gz[start..start + gl.len()]) as f64;
        }
    }
    let (best, &peak) = score.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1))?;
    if best == 0 || best == n - 1 || peak <= 0.0 {
        return None;
    }
    let (l, r) = (score[best - 1], score[best + 1]);
    let curve = l - 2.0 * peak + r;
    let off = if curve < 0.0 {
        (0.5 * (l - r) / curve).clamp(-0.5, 0.5)
    } else {
        0.0
    };
    let moved = best as f64 - shifts as f64 + off;
    let d = search.centre + moved / q;
    d.is_finite().then_some(d)
}

/// Colour pixels the mapped silhouette moves right per rectified pixel of disparity, at the
/// region's centre.
#[inline(always)]
fn shift_per_disparity(search: &EdgeSearch<'_>, (cw, ch): (u32, u32)) -> Option<f64> {
    let [bx, by, bw, bh] = search.silhouette;
    let cx = (bx + 0.5 * bw).clamp(0.0, cw.saturating_sub(2) as f64) as usize;
    let cy = (by + 0.5 * bh).clamp(0.0, ch.saturating_sub(1) as f64) as usize;
    let (ux, uy) = search.undistorted.get(cx, cy)?;
    let (ux1, uy1) = search.undistorted.get(cx + 1, cy)?;
    let t0 = search.map.apply_undistorted(ux, uy)?;
    let t_next_d = search.map_next.apply_undistorted(ux, uy)?;
    let t_next_x = search.map.apply_undistorted(ux1, uy1)?;
    // A thermal point seen at colour x for disparity d is seen at x + q for d + 1.
    let q = -(t_next_d.0 - t0.0) / (t_next_x.0 - t0.0);
    (q.is_finite() && q.abs() > 0.05 && q.abs() < 20.0).then_some(q)
}

/// One row's background colours and differences from them, in planes.
#[derive(Debug, Default)]
pub(crate) struct DiffRows {
    bg: [Vec<f32>; 3],
    has: Vec<bool>,
    e: [Vec<f32>; 3],
}

/// ‖E(x + 1) − E(x − 1)‖₁ for x = x0.. along row y, into `out`, where E = I − B is a pixel's
/// difference from its background colour (0 where it has none): the image's gradient less
/// the background's, so that the static edges of the scene cancel (the caller keeps
/// 1 ≤ x0 and x0 + out.len() < width). In planes, so that each pass vectorises.
#[inline(always)]
fn difference_gradient(
    c: ColorFrame<'_>,
    background: &CodebookModel,
    y: usize,
    x0: usize,
    rows: &mut DiffRows,
    out: &mut [f32],
) {
    let n = out.len() + 2;
    for p in rows.bg.iter_mut().chain(rows.e.iter_mut()) {
        p.resize(n, 0.0);
    }
    rows.has.resize(n, false);
    let [b0, b1, b2] = &mut rows.bg;
    background.background_planes_row(x0 as u32 - 1, y as u32, [b0, b1, b2], &mut rows.has[..n]);
    let [e0, e1, e2] = &mut rows.e;
    let (e0, e1, e2) = (&mut e0[..n], &mut e1[..n], &mut e2[..n]);
    let (b0, b1, b2, has) = (&b0[..n], &b1[..n], &b2[..n], &rows.has[..n]);
    // The row's pixels x0 − 1 .. x0 + out.len() + 1 as one slice (inside the image, as the
    // caller keeps them).
    let start = y * c.dimensions().0 as usize + x0 - 1;
    match c {
        ColorFrame::Rgb(img) => {
            let px = &img.as_raw()[3 * start..3 * (start + n)];
            for k in 0..n {
                let p = [px[3 * k], px[3 * k + 1], px[3 * k + 2]].map(f32::from);
                let h = has[k];
                e0[k] = if h { p[0] - b0[k] } else { 0.0 };
                e1[k] = if h { p[1] - b1[k] } else { 0.0 };
                e2[k] = if h { p[2] - b2[k] } else { 0.0 };
            }
        }
        ColorFrame::Gray(img) => {
            let px = &img.as_raw()[start..start + n];
            for k in 0..n {
                let (p, h) = (f32::from(px[k]), has[k]);
                e0[k] = if h { p - b0[k] } else { 0.0 };
                e1[k] = if h { p - b1[k] } else { 0.0 };
                e2[k] = if h { p - b2[k] } else { 0.0 };
            }
        }
    }
    for (k, g) in out.iter_mut().enumerate() {
        *g = (e0[k + 2] - e0[k]).abs() + (e1[k + 2] - e1[k]).abs() + (e2[k + 2] - e2[k]).abs();
    }
}

/// A dot product in eight independent lanes (so that it vectorises).
#[inline(always)]
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut lanes = [0.0f32; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for l in 0..8 {
            lanes[l] += x[l] * y[l];
        }
    }
    let tail: f32 = ra.iter().zip(rb).map(|(x, y)| x * y).sum();
    lanes.iter().sum::<f32>() + tail
}

/// [`z_in_box`] at the points `(xs[k], ys[k])`, into `out[k]`: four at a time in AVX2 where
/// the CPU has it (the compiler left the per-point form scalar, about 40 instructions a
/// point), bit for bit the same. `tw`, `th` > 0 and `z` holds `tw × th` values (the caller
/// checks both).
fn z_row_in_box(
    z: &[f32],
    (tw, th): (u32, u32),
    b: [u32; 4],
    (xs, ys): (&[f64], &[f64]),
    out: &mut [f32],
) {
    let n = out.len().min(xs.len()).min(ys.len());
    let mut done = 0;
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2")
        && tw > 0
        && th > 0
        && (tw as u64) * (th as u64) < (1 << 31)
        && z.len() >= tw as usize * th as usize
    {
        // SAFETY: AVX2, nonzero sizes whose product fits, and z that large: all just checked.
        done = unsafe { z_row_in_box_avx2(z, (tw, th), b, (&xs[..n], &ys[..n]), &mut out[..n]) };
    }
    for k in done..n {
        out[k] = z_in_box(z, tw, th, b, xs[k], ys[k]);
    }
}

/// The whole groups of four of [`z_row_in_box`]; returns how many points it did.
///
/// # Safety
/// AVX2; `tw`, `th` > 0, `tw × th` < 2³¹ and `z.len() ≥ tw × th`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn z_row_in_box_avx2(
    z: &[f32],
    (tw, th): (u32, u32),
    b: [u32; 4],
    (xs, ys): (&[f64], &[f64]),
    out: &mut [f32],
) -> usize {
    use super::sample::{bilinear4_avx2, narrow_mask_avx2};
    use std::arch::x86_64::*;
    let n = out.len().min(xs.len()).min(ys.len());
    let body = n - n % 4;
    // z_in_box's box: its far sides within the image.
    let (bx0, by0) = (b[0] as f64, b[1] as f64);
    let (bx1, by1) = (b[2].min(tw - 1) as f64, b[3].min(th - 1) as f64);
    // SAFETY: xs, ys and out hold n ≥ k + 4 values at k; the reads' points are clamped to the
    // box's sides, which lie inside the image even where the box is empty (the upper bound is
    // applied last): bilinear4_avx2's contract with the caller's.
    unsafe {
        let (lo_x, lo_y) = (_mm256_set1_pd(bx0), _mm256_set1_pd(by0));
        let (hi_x, hi_y) = (_mm256_set1_pd(bx1), _mm256_set1_pd(by1));
        let nan = _mm_set1_ps(f32::NAN);
        let mut k = 0;
        while k < body {
            let (x, y) = (
                _mm256_loadu_pd(xs.as_ptr().add(k)),
                _mm256_loadu_pd(ys.as_ptr().add(k)),
            );
            let inside = _mm256_and_pd(
                _mm256_and_pd(
                    _mm256_cmp_pd::<_CMP_GE_OQ>(x, lo_x),
                    _mm256_cmp_pd::<_CMP_GE_OQ>(y, lo_y),
                ),
                _mm256_and_pd(
                    _mm256_cmp_pd::<_CMP_LE_OQ>(x, hi_x),
                    _mm256_cmp_pd::<_CMP_LE_OQ>(y, hi_y),
                ),
            );
            // Points outside read at the box's side instead (max gives its second operand, the
            // bound, for NaN); inside, the point itself, unclamped (max of −0.0 and +0.0 would
            // give +0.0, and the sign of a zero fraction reaches the value).
            let xc = _mm256_blendv_pd(_mm256_min_pd(_mm256_max_pd(x, lo_x), hi_x), x, inside);
            let yc = _mm256_blendv_pd(_mm256_min_pd(_mm256_max_pd(y, lo_y), hi_y), y, inside);
            let v = bilinear4_avx2(z.as_ptr(), (tw, th), xc, yc);
            let ins = narrow_mask_avx2(inside);
            _mm_storeu_ps(
                out.as_mut_ptr().add(k),
                _mm_blendv_ps(nan, v, _mm_castsi128_ps(ins)),
            );
            k += 4;
        }
    }
    body
}

/// z at a thermal point, bilinearly (as Algorithm 2's thermal tests read it), inside the
/// object's thermal box; NaN elsewhere.
fn z_in_box(z: &[f32], tw: u32, th: u32, b: [u32; 4], x: f64, y: f64) -> f32 {
    let (bx0, by0) = (b[0] as f64, b[1] as f64);
    let (bx1, by1) = (b[2].min(tw - 1) as f64, b[3].min(th - 1) as f64);
    if !(x >= bx0 && y >= by0 && x <= bx1 && y <= by1) {
        return f32::NAN;
    }
    bilinear(z, tw, th, x, y)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bgs::CodebookConfig;
    use crate::fuse::geometry::RigGeometry;
    use crate::fuse::tables::GeometryTables;
    use image::{Rgb, RgbImage};

    const W: u32 = 64;
    const H: u32 = 48;

    /// The same bar in a z image, `shift` px to the right, its edges a ramp of one pixel (as
    /// a blurred thermal edge is).
    fn z_image(shift: f64) -> Vec<f32> {
        let mut z = vec![0.0f32; (W * H) as usize];
        for y in 8..40 {
            for x in 0..W {
                let xf = x as f64;
                // Half warm at 19.5 + shift and 35.5 + shift, where the colour edges are.
                let inside = ((xf - (19.0 + shift)).clamp(0.0, 1.0)
                    * ((36.0 + shift) - xf).clamp(0.0, 1.0)) as f32;
                z[(y * W + x) as usize] = 20.0 * inside;
            }
        }
        z
    }

    /// A background model of the empty wall: the bar's columns, and a texture of strong
    /// vertical edges elsewhere that the model explains.
    fn wall(textured: bool) -> RgbImage {
        RgbImage::from_fn(W, H, |x, _| {
            if !textured || (x / 4) % 2 == 0 {
                Rgb([120, 120, 120])
            } else {
                Rgb([60, 60, 60])
            }
        })
    }

    fn on_wall(textured: bool, bar: bool) -> RgbImage {
        let mut c = wall(textured);
        if bar {
            for (x, y, p) in c.enumerate_pixels_mut() {
                if (20..36).contains(&x) && (8..40).contains(&y) {
                    *p = Rgb([150, 140, 130]);
                }
            }
        }
        c
    }

    fn search_at(shift: f64, centre: f64, textured: bool, colour: &RgbImage) -> Option<f64> {
        let wall = wall(textured);
        let frames = vec![ColorFrame::Rgb(&wall); 4];
        let model = CodebookModel::train(CodebookConfig::default(), &frames).unwrap();
        let g = RigGeometry::registered([W, H]);
        let tables = GeometryTables::new(&g);
        let z = z_image(shift);
        let inputs = EdgeInputs {
            color: ColorFrame::Rgb(colour),
            z: &z,
            thermal_size: (W, H),
        };
        let search = EdgeSearch {
            undistorted: &tables.color_undistorted,
            background: &model,
            map: g.object_map(centre),
            map_next: g.object_map(centre + 1.0),
            centre,
            window_px: 3.0,
            silhouette: [20.0 + shift - centre, 8.0, 16.0, 32.0],
            thermal_box: [0, 0, W - 1, H - 1],
        };
        edge_disparity(&inputs, &search, &mut EdgeScratch::default())
    }

    #[test]
    fn finds_the_shift_that_lays_the_thermal_edges_on_the_colour_edges() {
        for textured in [false, true] {
            let c = on_wall(textured, true);
            for (shift, centre) in [(2.0, 3.4), (2.0, 0.5), (-1.5, -0.2), (0.25, 1.9)] {
                let d = search_at(shift, centre, textured, &c).expect("an edge to find");
                assert!(
                    (d - shift).abs() < 0.3,
                    "true {shift}, searched around {centre}, textured {textured}: {d}"
                );
            }
        }
    }

    #[test]
    fn the_row_read_is_the_per_point_read_bit_for_bit() {
        let (tw, th) = (9u32, 6u32);
        let mut rng = crate::rng::Rng::new(5);
        let mut z: Vec<f32> = (0..tw * th).map(|_| rng.range(-8.0, 8.0) as f32).collect();
        // Signed zeros (the sign of a zero weight reaches the value there) and an infinity.
        z[..4].copy_from_slice(&[-0.0, 1.0, 0.0, -0.0]);
        z[9] = -1.0;
        z[20] = f32::INFINITY;
        // On the box's sides and the image's last row and column, beside them, far off, NaN,
        // negative zero.
        let mut pts = vec![
            (-0.0, 0.0),
            (0.0, -0.0),
            (-0.0, -0.0),
            (-0.0, 0.5),
            (2.0, 1.0),
            (6.0, 4.0),
            (1.999, 1.0),
            (8.0, 5.0),
            (8.0, 2.5),
            (3.5, 5.0),
            (f64::NAN, 2.0),
            (3.0, f64::NAN),
            (1e300, 2.0),
            (f64::NEG_INFINITY, 2.0),
        ];
        pts.extend((0..500).map(|_| (rng.range(-2.0, 11.0), rng.range(-2.0, 8.0))));
        let (xs, ys): (Vec<f64>, Vec<f64>) = pts.into_iter().unzip();
        // A box inside, one reaching past the image, and an empty one.
        for b in [[2, 1, 6, 4], [1, 0, 20, 9], [0, 0, 3, 3], [7, 5, 3, 2]] {
            // Lengths with every tail beside the groups of four.
            for n in [xs.len(), xs.len() - 1, xs.len() - 2, xs.len() - 3, 3] {
                let mut out = vec![0.0f32; n];
                z_row_in_box(&z, (tw, th), b, (&xs[..n], &ys[..n]), &mut out);
                for k in 0..n {
                    let want = z_in_box(&z, tw, th, b, xs[k], ys[k]);
                    assert_eq!(
                        out[k].to_bits(),
                        want.to_bits(),
                        "{b:?} ({}, {})",
                        xs[k],
                        ys[k]
                    );
                }
            }
        }
    }

    #[test]
    fn no_answer_beyond_the_window_or_without_foreground_edges() {
        // The truth 5 px from the centre, beyond the 3 px window: the peak is on its edge.
        assert_eq!(search_at(2.0, 7.0, false, &on_wall(false, true)), None);
        // Nothing but the wall: its edges are the background's, not the person's.
        assert_eq!(search_at(2.0, 2.5, true, &on_wall(true, false)), None);
    }
}
