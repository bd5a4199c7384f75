//! Image sampling shared by the fusion passes: Algorithm 2's thermal tests (§5) and the edge
//! refinement of the disparity read the thermal z image through the same bilinear sampler, so
//! that both see the same values at the same point.

/// `x.floor()` as an integer (exact for |x| < 2⁶³, saturating beyond; NaN gives 0), without a
/// libm call.
#[inline]
pub(crate) fn floor_i64(x: f64) -> i64 {
    let i = x as i64;
    i.saturating_sub(((i as f64) > x) as i64)
}

/// Bilinear sample of a grey image, edges clamped.
#[inline]
pub(crate) fn bilinear<T: Copy + Into<f64>>(raw: &[T], w: u32, h: u32, x: f64, y: f64) -> f32 {
    let at = |xi: i64, yi: i64| -> f64 {
        let xi = xi.clamp(0, w as i64 - 1) as usize;
        let yi = yi.clamp(0, h as i64 - 1) as usize;
        raw[yi * w as usize + xi].into()
    };
    let (xi, yi) = (floor_i64(x), floor_i64(y));
    let (fx, fy) = (x - xi as f64, y - yi as f64);
    // Inside the image (nearly always) the four samples are read without clamping.
    let [a, b, c, d] = if xi >= 0 && yi >= 0 && xi + 1 < w as i64 && yi + 1 < h as i64 {
        let i = yi as usize * w as usize + xi as usize;
        let w = w as usize;
        match (raw.get(i..i + 2), raw.get(i + w..i + w + 2)) {
            (Some(t), Some(u)) => [t[0].into(), t[1].into(), u[0].into(), u[1].into()],
            _ => [0.0; 4],
        }
    } else {
        [
            at(xi, yi),
            at(xi + 1, yi),
            at(xi, yi + 1),
            at(xi + 1, yi + 1),
        ]
    };
    let top = a * (1.0 - fx) + b * fx;
    let bottom = c * (1.0 - fx) + d * fx;
    (top * (1.0 - fy) + bottom * fy) as f32
}
