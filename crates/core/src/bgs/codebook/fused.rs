//! Detection while learning (Kim's codebook as §6.2 uses it) for RGB frames, written with AVX2
//! intrinsics: one pass per eight pixels that de-interleaves them, tests slot 0, updates it
//! (counts and floats) and marks the pixels with more to do, where the portable form makes
//! four passes over a block through arrays of lanes (`CodebookModel::learn_block`).
//!
//! Written by hand for speed: this is the codebook's inner loop, the largest stage of the
//! fused pipeline, and the compiler's vectorisation of the portable form spent about 50
//! instructions a pixel; this kernel spends about 15 on the pixels slot 0 matches. Measured:
//! `thermovis bench` (320×240, interleaved runs) codebook stage about 1 600 → 2 050 frames/s.
//! In the `segment` process, where PNG decoding runs on a second thread of the same core,
//! the gain did not show within this machine's run-to-run noise (probably because the stage
//! there waits on memory more than on instructions; this VM has no counters to tell). Every
//! operation is the portable form's IEEE operation in the same order (no FMA), so the model
//! and the masks are bit for bit the same (pinned by
//! `the_fused_kernel_is_the_portable_pass_bit_for_bit` and the fusion goldens).

#![cfg(target_arch = "x86_64")]

use super::{CodebookModel, LANE_BLOCK};
use crate::bgs::ColorFrame;
use std::arch::x86_64::*;

impl CodebookModel {
    /// [`CodebookModel::detect_learning`] for an RGB frame (`rgb`: its bytes), the full blocks
    /// by [`Self::fused_block`].
    ///
    /// # Safety
    /// The CPU must have AVX2.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn detect_learning_rgb_avx2(
        &mut self,
        frame: ColorFrame<'_>,
        rgb: &[u8],
        out: &mut [u8],
    ) {
        let t = self.begin_learning_frame();
        let eps2 = self.config.eps_detect * self.config.eps_detect;
        let n = out.len().min(self.pixels()).min(rgb.len() / 3);
        let mut start = 0;
        while start < n {
            let len = LANE_BLOCK.min(n - start);
            // SAFETY: AVX2 (this function's contract); pixels start..start + 64 lie inside
            // the frame's bytes and every plane when the block is full (n bounds them all).
            let bits = (len == LANE_BLOCK)
                .then(|| unsafe { self.fused_block(rgb, start, t, eps2, out) })
                .flatten();
            match bits {
                Some(bits) => self.learn_busy(frame, start, bits, t, eps2, out),
                None => self.learn_block(frame, start, len, t, eps2, out),
            }
            start += len;
        }
        self.end_learning_frame(t);
    }

    /// Slot 0's test and update over the 64 pixels from `start`, eight at a time; writes the
    /// block's mask bytes 0 and returns the (busy, missed) bits of
    /// [`CodebookModel::learn_busy`]. `None`, having changed nothing, where a frequency is
    /// 2³¹ or more (it would not convert exactly as an i32 lane; never reached in practice):
    /// the block then takes the portable pass.
    ///
    /// # Safety
    /// AVX2; `start + 64` pixels within `rgb` (3 bytes each), `out` and every slot-0 plane.
    #[target_feature(enable = "avx2")]
    unsafe fn fused_block(
        &mut self,
        rgb: &[u8],
        start: usize,
        t: u32,
        eps2: f32,
        out: &mut [u8],
    ) -> Option<(u64, u64)> {
        let n = self.pixels();
        debug_assert!(
            start + LANE_BLOCK <= n.min(out.len()) && 3 * (start + LANE_BLOCK) <= rgb.len()
        );
        let (alpha, beta) = (self.config.alpha, self.config.beta);
        let [v0, v1, v2] = self.hot.slot_mut(0);
        let (v0, v1, v2) = (v0.as_mut_ptr(), v1.as_mut_ptr(), v2.as_mut_ptr());
        let c = &mut self.cold;
        let (imin, imax) = (c.i_min.as_mut_ptr(), c.i_max.as_mut_ptr());
        let (fq, lam, qq) = (c.f.as_mut_ptr(), c.lambda.as_mut_ptr(), c.q.as_mut_ptr());
        let (nb, nc, due) = (
            self.n_bg.as_ptr(),
            self.n_cache.as_ptr(),
            self.cache_due.as_ptr(),
        );
        // SAFETY: f holds n ≥ start + 64 lanes.
        let high = unsafe {
            let mut any = _mm256_setzero_si256();
            for j in 0..LANE_BLOCK / 8 {
                let f = _mm256_loadu_si256(fq.add(start + 8 * j) as *const __m256i);
                any = _mm256_or_si256(any, f);
            }
            _mm256_movemask_ps(_mm256_castsi256_ps(any))
        };
        if high != 0 {
            return None;
        }
        let (mut busy, mut missed) = (0u64, 0u64);
        // SAFETY (the whole block): every pointer is read or written at i..i + 8 with
        // i + 8 <= start + 64 <= n, inside its plane (each holds n pixels' slot 0, slot 0
        // first), and the frame at 3i..3i + 24 <= 3(start + 64) <= rgb.len(); unaligned
        // loads and stores.
        unsafe {
            // De-interleaving: the eight pixels' bytes 0..16 and 16..24, each channel gathered
            // by a byte shuffle of each half (-1 clears a byte).
            let (r_lo, r_hi) = (
                _mm_setr_epi8(0, 3, 6, 9, 12, 15, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1),
                _mm_setr_epi8(-1, -1, -1, -1, -1, -1, 2, 5, -1, -1, -1, -1, -1, -1, -1, -1),
            );
            let (g_lo, g_hi) = (
                _mm_setr_epi8(1, 4, 7, 10, 13, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1),
                _mm_setr_epi8(-1, -1, -1, -1, -1, 0, 3, 6, -1, -1, -1, -1, -1, -1, -1, -1),
            );
            let (b_lo, b_hi) = (
                _mm_setr_epi8(2, 5, 8, 11, 14, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1),
                _mm_setr_epi8(-1, -1, -1, -1, -1, 1, 4, 7, -1, -1, -1, -1, -1, -1, -1, -1),
            );
            let one = _mm256_set1_ps(1.0);
            let (va, vb, ve) = (
                _mm256_set1_ps(alpha),
                _mm256_set1_ps(beta),
                _mm256_set1_ps(eps2),
            );
            let (zero_i, one_i) = (_mm256_setzero_si256(), _mm256_set1_epi32(1));
            let tv = _mm256_set1_epi32(t as i32);
            let ldf = |p: *const f32, i: usize| _mm256_loadu_ps(p.add(i));
            let ldi = |p: *const u32, i: usize| _mm256_loadu_si256(p.add(i) as *const __m256i);
            let ld8 = |p: *const u8, i: usize| {
                _mm256_cvtepu8_epi32(_mm_loadl_epi64(p.add(i) as *const __m128i))
            };
            // A bitwise select (not `blendv`, which LLVM folds into a microcoded masked store
            // when the old value is the plane's own load).
            let sel_ps = |h: __m256, new: __m256, old: __m256| {
                _mm256_or_ps(_mm256_and_ps(h, new), _mm256_andnot_ps(h, old))
            };
            let sel_si = |h: __m256i, new: __m256i, old: __m256i| {
                _mm256_or_si256(_mm256_and_si256(h, new), _mm256_andnot_si256(h, old))
            };
            for j in 0..LANE_BLOCK / 8 {
                let i = start + 8 * j;
                let p = rgb.as_ptr().add(3 * i);
                let lo = _mm_loadu_si128(p as *const __m128i);
                let hi = _mm_loadl_epi64(p.add(16) as *const __m128i);
                let chan = |ml: __m128i, mh: __m128i| {
                    let b8 = _mm_or_si128(_mm_shuffle_epi8(lo, ml), _mm_shuffle_epi8(hi, mh));
                    _mm256_cvtepi32_ps(_mm256_cvtepu8_epi32(b8))
                };
                let (x0, x1, x2) = (chan(r_lo, r_hi), chan(g_lo, g_hi), chan(b_lo, b_hi));

                // Slot 0's test (`learn_block`'s hit test).
                let xx = _mm256_add_ps(
                    _mm256_add_ps(_mm256_mul_ps(x0, x0), _mm256_mul_ps(x1, x1)),
                    _mm256_mul_ps(x2, x2),
                );
                let (o0, o1, o2) = (ldf(v0, i), ldf(v1, i), ldf(v2, i));
                let (omin, omax) = (ldf(imin, i), ldf(imax, i));
                let (ovv, olo, ohi) = derived8([o0, o1, o2], omin, omax, va, vb);
                let dot = _mm256_add_ps(
                    _mm256_add_ps(_mm256_mul_ps(o0, x0), _mm256_mul_ps(o1, x1)),
                    _mm256_mul_ps(o2, x2),
                );
                let has = _mm256_castsi256_ps(_mm256_cmpgt_epi32(ld8(nb, i), zero_i));
                let colour = _mm256_or_ps(
                    _mm256_cmp_ps::<_CMP_LE_OQ>(xx, ve),
                    _mm256_cmp_ps::<_CMP_LT_OQ>(
                        _mm256_mul_ps(_mm256_sub_ps(xx, ve), ovv),
                        _mm256_mul_ps(dot, dot),
                    ),
                );
                let h = _mm256_and_ps(
                    _mm256_and_ps(has, colour),
                    _mm256_and_ps(
                        _mm256_cmp_ps::<_CMP_GE_OQ>(xx, olo),
                        _mm256_cmp_ps::<_CMP_LE_OQ>(xx, ohi),
                    ),
                );
                let hit_i = _mm256_castps_si256(h);

                // More to do: slot 0 missed, or a cache codeword is due (t >= due, unsigned).
                // Every load of the group comes before its stores: the planes are separate
                // page-aligned allocations, so a load after a store to another plane at the
                // same pixel matches it in the address bits the CPU checks first (4K
                // aliasing) and waits for it; loaded last, `due` was a fifth of this kernel's
                // time in `segment` (`perf annotate`).
                let cached = _mm256_cmpgt_epi32(ld8(nc, i), zero_i);
                let d = ldi(due, i);
                let is_due = _mm256_cmpeq_epi32(_mm256_max_epu32(d, tv), tv);
                let more = _mm256_or_ps(
                    _mm256_andnot_ps(h, _mm256_castsi256_ps(_mm256_cmpeq_epi32(zero_i, zero_i))),
                    _mm256_castsi256_ps(_mm256_and_si256(cached, is_due)),
                );
                let (f, l, q) = (ldi(fq, i), ldi(lam, i), ldi(qq, i));

                // Counts (`update_slot0_counts`): λ = max(λ, t − q) saturating, q = t,
                // f + 1 (below 2³¹ here, so it cannot saturate), at the hit lanes.
                let f_old = _mm256_cvtepi32_ps(f);
                let gap = _mm256_sub_epi32(tv, _mm256_min_epu32(tv, q));
                let st = |p: *mut u32, v: __m256i| _mm256_storeu_si256(p.add(i) as *mut __m256i, v);
                st(lam, sel_si(hit_i, _mm256_max_epu32(l, gap), l));
                st(qq, sel_si(hit_i, tv, q));
                st(fq, sel_si(hit_i, _mm256_add_epi32(f, one_i), f));

                // Floats (`update_slot0_avx`, the same operations in the same order).
                let kf = _mm256_div_ps(one, _mm256_add_ps(f_old, one));
                let n0 = _mm256_add_ps(o0, _mm256_mul_ps(_mm256_sub_ps(x0, o0), kf));
                let n1 = _mm256_add_ps(o1, _mm256_mul_ps(_mm256_sub_ps(x1, o1), kf));
                let n2 = _mm256_add_ps(o2, _mm256_mul_ps(_mm256_sub_ps(x2, o2), kf));
                let bright = _mm256_sqrt_ps(xx);
                let nmin = _mm256_min_ps(omin, bright);
                let nmax = _mm256_max_ps(omax, bright);
                let stf = |p: *mut f32, v: __m256| _mm256_storeu_ps(p.add(i), v);
                stf(v0, sel_ps(h, n0, o0));
                stf(v1, sel_ps(h, n1, o1));
                stf(v2, sel_ps(h, n2, o2));
                stf(imin, sel_ps(h, nmin, omin));
                stf(imax, sel_ps(h, nmax, omax));

                let hit_bits = _mm256_movemask_ps(h) as u64;
                busy |= (_mm256_movemask_ps(more) as u64) << (8 * j);
                missed |= (!hit_bits & 0xff) << (8 * j);
                _mm_storel_epi64(out.as_mut_ptr().add(i) as *mut __m128i, _mm_setzero_si128());
            }
        }
        Some((busy, missed))
    }
}

/// ‖v‖² and the squared brightness bounds (I_lo², I_hi²) of eight codewords of colours `v` and
/// ranges [`i_min`, `i_max`], as `Hot::of` derives them: the same IEEE operations in the same
/// order (`minps` is `f32::min` here: neither operand can be NaN, α and β being finite and
/// the range a finite brightness). `va`, `vb`: α and β in every lane.
///
/// # Safety
/// The CPU must have AVX (the caller's target features, into which this is inlined).
#[inline(always)]
unsafe fn derived8(
    [v0, v1, v2]: [__m256; 3],
    i_min: __m256,
    i_max: __m256,
    va: __m256,
    vb: __m256,
) -> (__m256, __m256, __m256) {
    // SAFETY: AVX (this function's contract); register operations only.
    unsafe {
        let vv = _mm256_add_ps(
            _mm256_add_ps(_mm256_mul_ps(v0, v0), _mm256_mul_ps(v1, v1)),
            _mm256_mul_ps(v2, v2),
        );
        let lo = _mm256_mul_ps(va, i_max);
        let hi = _mm256_min_ps(_mm256_mul_ps(vb, i_max), _mm256_div_ps(i_min, va));
        (vv, _mm256_mul_ps(lo, lo), _mm256_mul_ps(hi, hi))
    }
}

#[cfg(test)]
mod tests {
    use super::derived8;
    use crate::bgs::codebook::{CodebookConfig, Hot};
    use crate::rng::Rng;
    use std::arch::x86_64::*;

    /// Eight lanes of [`derived8`], unpacked.
    #[target_feature(enable = "avx")]
    unsafe fn derived_lanes(
        v: [[f32; 8]; 3],
        lo: [f32; 8],
        hi: [f32; 8],
        a: f32,
        b: f32,
    ) -> [[f32; 8]; 3] {
        // SAFETY: AVX (this function's contract); loads and stores of whole local arrays.
        unsafe {
            let ld = |x: &[f32; 8]| _mm256_loadu_ps(x.as_ptr());
            let (vv, l2, h2) = derived8(
                [ld(&v[0]), ld(&v[1]), ld(&v[2])],
                ld(&lo),
                ld(&hi),
                _mm256_set1_ps(a),
                _mm256_set1_ps(b),
            );
            let mut out = [[0f32; 8]; 3];
            for (o, r) in out.iter_mut().zip([vv, l2, h2]) {
                _mm256_storeu_ps(o.as_mut_ptr(), r);
            }
            out
        }
    }

    #[test]
    fn the_vector_derivation_is_hot_of_bit_for_bit() {
        if !std::arch::is_x86_feature_detected!("avx") {
            eprintln!("skipped: this CPU has no AVX");
            return;
        }
        let cfg = CodebookConfig::default();
        let mut rng = Rng::new(23);
        for round in 0..200 {
            let mut v = [[0f32; 8]; 3];
            let (mut lo, mut hi) = ([0f32; 8], [0f32; 8]);
            for k in 0..8 {
                for c in v.iter_mut() {
                    c[k] = rng.range(0.0, 255.0) as f32;
                }
                // Narrow ranges (βÎ bounds I_hi), wide ones (Ǐ/α does), zeros, equal ends.
                hi[k] = rng.range(0.0, 442.0) as f32;
                lo[k] = match (round + k) % 4 {
                    0 => hi[k] * rng.range(0.8, 1.0) as f32,
                    1 => hi[k] * rng.range(0.0, 0.5) as f32,
                    2 => 0.0,
                    _ => hi[k],
                };
            }
            // SAFETY: the CPU has AVX (checked above).
            let got = unsafe { derived_lanes(v, lo, hi, cfg.alpha, cfg.beta) };
            for k in 0..8 {
                let h = Hot::of([v[0][k], v[1][k], v[2][k]], lo[k], hi[k], &cfg);
                for (g, want) in got.iter().zip([h.vv, h.lo2, h.hi2]) {
                    assert_eq!(
                        g[k].to_bits(),
                        want.to_bits(),
                        "lane {k}: {} vs {want}",
                        g[k]
                    );
                }
            }
        }
    }
}
