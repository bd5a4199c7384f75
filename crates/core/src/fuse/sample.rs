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

/// Four bilinear reads of a grey f32 image in AVX2 at points already clamped to within two
/// pixels of it (`xc`, `yc`), the taps clamped into it: the operations of [`bilinear`] in its
/// order (the floor by rounding instead of truncating and correcting, the same integer), so
/// bit for bit its value wherever its four taps are inside the image or clamped the same way
/// (as at the last row and column).
///
/// # Safety
/// The CPU must have AVX2; `z` holds `w × h` values (w, h > 0, w × h < 2³¹); `xc`, `yc` are
/// finite and within −2 … 2³¹ − 1 (a coordinate within a pixel of 2³¹ − 1 wraps its second
/// tap to column or row 0: callers discard such lanes, which lie off the image).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
pub(crate) unsafe fn bilinear4_avx2(
    z: *const f32,
    (w, h): (u32, u32),
    xc: std::arch::x86_64::__m256d,
    yc: std::arch::x86_64::__m256d,
) -> std::arch::x86_64::__m128 {
    use std::arch::x86_64::*;
    const FLOOR: i32 = _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC;
    let (xi, yi) = (
        _mm256_cvttpd_epi32(_mm256_round_pd::<FLOOR>(xc)),
        _mm256_cvttpd_epi32(_mm256_round_pd::<FLOOR>(yc)),
    );
    // The fraction against the integer's float, as `bilinear`'s is: at −0.0 it keeps the sign
    // (−0.0 − 0.0), where against the rounded float (−0.0) it would not.
    let (fx, fy) = (
        _mm256_sub_pd(xc, _mm256_cvtepi32_pd(xi)),
        _mm256_sub_pd(yc, _mm256_cvtepi32_pd(yi)),
    );
    let (zero, one_i) = (_mm_setzero_si128(), _mm_set1_epi32(1));
    let (wmax, hmax) = (_mm_set1_epi32(w as i32 - 1), _mm_set1_epi32(h as i32 - 1));
    let clamp = |v: __m128i, hi: __m128i| _mm_min_epi32(_mm_max_epi32(v, zero), hi);
    let (x0, x1) = (clamp(xi, wmax), clamp(_mm_add_epi32(xi, one_i), wmax));
    let wv = _mm_set1_epi32(w as i32);
    let y0 = _mm_mullo_epi32(clamp(yi, hmax), wv);
    let y1 = _mm_mullo_epi32(clamp(_mm_add_epi32(yi, one_i), hmax), wv);
    // SAFETY: every index is y·w + x with 0 ≤ x < w, 0 ≤ y < h: inside z (the contract).
    let tap = |i: __m128i| unsafe { _mm256_cvtps_pd(_mm_i32gather_ps::<4>(z, i)) };
    let (a, b) = (tap(_mm_add_epi32(y0, x0)), tap(_mm_add_epi32(y0, x1)));
    let (c, d) = (tap(_mm_add_epi32(y1, x0)), tap(_mm_add_epi32(y1, x1)));
    let one = _mm256_set1_pd(1.0);
    let gx = _mm256_sub_pd(one, fx);
    let top = _mm256_add_pd(_mm256_mul_pd(a, gx), _mm256_mul_pd(b, fx));
    let bottom = _mm256_add_pd(_mm256_mul_pd(c, gx), _mm256_mul_pd(d, fx));
    _mm256_cvtpd_ps(_mm256_add_pd(
        _mm256_mul_pd(top, _mm256_sub_pd(one, fy)),
        _mm256_mul_pd(bottom, fy),
    ))
}

/// Four 64-bit lane masks (a comparison of `f64`s) as four 32-bit ones, their low halves: the
/// width of the `f32` and `i32` lanes the results go to.
///
/// # Safety
/// The CPU must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
pub(crate) unsafe fn narrow_mask_avx2(m: std::arch::x86_64::__m256d) -> std::arch::x86_64::__m128i {
    use std::arch::x86_64::*;
    let low_halves = _mm256_setr_epi32(0, 2, 4, 6, 0, 2, 4, 6);
    _mm256_castsi256_si128(_mm256_permutevar8x32_epi32(
        _mm256_castpd_si256(m),
        low_halves,
    ))
}
