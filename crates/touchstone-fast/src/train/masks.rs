//! Dropout masks that are pure functions of (step seed, site, sample, element): the backward
//! pass recomputes them instead of storing them, and a seed gives the same masks on any machine.

/// A dropout mask that is a pure function of its element's index: `factor(i)` is 0 with
/// probability p and 1 / (1 − p) otherwise.
#[derive(Debug, Clone, Copy)]
pub(super) struct Mask {
    pub(super) seed: u32,
    pub(super) threshold: u32,
    /// p in 1/65536ths, for [`Mask::lanes`].
    pub(super) threshold16: u32,
    pub(super) scale: f32,
    pub(super) on: bool,
}

/// A 32-bit integer mixer (lowbias32, Wellons): consecutive inputs give unrelated outputs.
#[inline(always)]
pub(super) fn mix(mut x: u32) -> u32 {
    x ^= x >> 16;
    x = x.wrapping_mul(0x21f0_aaad);
    x ^= x >> 15;
    x = x.wrapping_mul(0x735a_2d97);
    x ^= x >> 15;
    x
}

impl Mask {
    pub(super) fn new(p: f32, step_seed: u64, site: u32, sample: u32) -> Mask {
        let s = mix((step_seed as u32) ^ mix((step_seed >> 32) as u32 ^ mix(site.wrapping_mul(0x9E37_79B9) ^ mix(sample))));
        let on = p > 0.0;
        let p64 = p.clamp(0.0, 1.0) as f64;
        Mask {
            seed: s,
            threshold: (p64 * 4_294_967_296.0).min(4_294_967_295.0) as u32,
            threshold16: (p64 * 65_536.0).round() as u32,
            scale: 1.0 / (1.0 - p),
            on,
        }
    }

    /// The factors of elements `2k` and `2k + 1` (`u` = 2k) from one hash, 16 bits each: the
    /// attention's dropout draws one per (query, key) pair, and halving the hashes halved its
    /// cost. p is rounded to 1/65536. The definition [`Mask::lanes`] follows (a test).
    #[cfg(test)]
    pub(super) fn pair(&self, u: u32) -> (f32, f32) {
        let h = mix(self.seed ^ (u >> 1).wrapping_mul(0x9E37_79B9));
        let keep = |bits: u32| if bits >= self.threshold16 { self.scale } else { 0.0 };
        (keep(h & 0xFFFF), keep(h >> 16))
    }

    /// The factors of elements `u .. u + W` (`u` even) and which of them are kept, as bits: the
    /// same draws as `Mask::pair`, one hash per lane (each pair's hash twice) so that the
    /// lanes vectorise. W = 8 is the AVX2 kernels' width (only they instantiate it), and `FMA`
    /// with W = 16 the AVX-512 kernels': there the draws and the bits are explicit intrinsics
    /// (LLVM turned the portable loop's bit packing into a chain of scalar inserts on AVX2, and
    /// into a horizontal OR reduction on AVX-512, where a compare gives the bits as a mask).
    #[inline(always)]
    pub(super) fn lanes<const FMA: bool, const W: usize>(&self, u: u32) -> ([f32; W], u16) {
        #[cfg(target_arch = "x86_64")]
        if W == 8 {
            // SAFETY: W = 8 runs only in the AVX2 kernel set (see `train_kernel_set!`).
            let (f, bits) = unsafe { self.lanes_avx2(u) };
            let mut out = [0f32; W];
            out[..8].copy_from_slice(&f);
            return (out, bits);
        }
        #[cfg(target_arch = "x86_64")]
        if FMA && W == 16 {
            // SAFETY: FMA with W = 16 runs only in the AVX-512 kernel set (see `train_kernel_set!`).
            let (f, bits) = unsafe { self.lanes_avx512(u) };
            let mut out = [0f32; W];
            out.copy_from_slice(&f);
            return (out, bits);
        }
        let (mut factor, mut bits) = ([0f32; W], 0u16);
        for (l, f) in factor.iter_mut().enumerate() {
            let h = mix(self.seed ^ ((u >> 1) + (l as u32 >> 1)).wrapping_mul(0x9E37_79B9));
            let kept = ((h >> ((l as u32 & 1) * 16)) & 0xFFFF) >= self.threshold16;
            bits |= (kept as u16) << l;
            *f = if kept { self.scale } else { 0.0 };
        }
        (factor, bits)
    }

    /// The factors of W lanes from their kept bits (as [`Mask::lanes`] returns them).
    #[inline(always)]
    pub(super) fn factors_of_bits<const FMA: bool, const W: usize>(&self, bits: u16) -> [f32; W] {
        #[cfg(target_arch = "x86_64")]
        if FMA && W == 16 {
            use std::arch::x86_64::*;
            // SAFETY: FMA with W = 16 runs only in the AVX-512 kernel set (see `train_kernel_set!`).
            unsafe {
                let mut out = [0f32; W];
                _mm512_storeu_ps(out.as_mut_ptr(), _mm512_maskz_mov_ps(bits, _mm512_set1_ps(self.scale)));
                return out;
            }
        }
        #[cfg(target_arch = "x86_64")]
        if W == 8 {
            use std::arch::x86_64::*;
            // SAFETY: W = 8 runs only in the AVX2 kernel set (see `train_kernel_set!`).
            unsafe {
                let lane_bits = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
                let kept = _mm256_cmpeq_epi32(_mm256_and_si256(_mm256_set1_epi32(bits as i32), lane_bits), lane_bits);
                let mut out = [0f32; W];
                _mm256_storeu_ps(out.as_mut_ptr(), _mm256_and_ps(_mm256_castsi256_ps(kept), _mm256_set1_ps(self.scale)));
                return out;
            }
        }
        let mut out = [0f32; W];
        for (l, m) in out.iter_mut().enumerate() {
            *m = if (bits >> l) & 1 == 1 { self.scale } else { 0.0 };
        }
        out
    }

    /// [`Mask::lanes`] for 8 lanes in AVX2 registers.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    ///
    /// # Safety
    /// The CPU must have AVX2 (called only from kernels compiled for it).
    unsafe fn lanes_avx2(&self, u: u32) -> ([f32; 8], u16) {
        use std::arch::x86_64::*;
        let c = |v: u32| _mm256_set1_epi32(v as i32);
        let pair = _mm256_add_epi32(c(u >> 1), _mm256_setr_epi32(0, 0, 1, 1, 2, 2, 3, 3));
        let mut x = _mm256_xor_si256(c(self.seed), _mm256_mullo_epi32(pair, c(0x9E37_79B9)));
        x = _mm256_xor_si256(x, _mm256_srli_epi32::<16>(x));
        x = _mm256_mullo_epi32(x, c(0x21f0_aaad));
        x = _mm256_xor_si256(x, _mm256_srli_epi32::<15>(x));
        x = _mm256_mullo_epi32(x, c(0x735a_2d97));
        x = _mm256_xor_si256(x, _mm256_srli_epi32::<15>(x));
        let half = _mm256_and_si256(_mm256_srlv_epi32(x, _mm256_setr_epi32(0, 16, 0, 16, 0, 16, 0, 16)), c(0xFFFF));
        // half ≥ threshold16 as a signed compare: both are at most 65536.
        let kept = _mm256_cmpgt_epi32(half, _mm256_set1_epi32(self.threshold16 as i32 - 1));
        let factor = _mm256_and_ps(_mm256_castsi256_ps(kept), _mm256_set1_ps(self.scale));
        let mut out = [0f32; 8];
        _mm256_storeu_ps(out.as_mut_ptr(), factor);
        (out, _mm256_movemask_ps(_mm256_castsi256_ps(kept)) as u16)
    }

    /// [`Mask::lanes`] for 16 lanes in AVX-512 registers: [`Mask::lanes_avx2`]'s draws, the kept
    /// bits straight from the compare's mask register.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    ///
    /// # Safety
    /// The CPU must have AVX-512F (called only from kernels compiled for it, and from tests
    /// where the CPU has it).
    unsafe fn lanes_avx512(&self, u: u32) -> ([f32; 16], u16) {
        use std::arch::x86_64::*;
        let c = |v: u32| _mm512_set1_epi32(v as i32);
        let pair = _mm512_add_epi32(c(u >> 1), _mm512_setr_epi32(0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 5, 5, 6, 6, 7, 7));
        let mut x = _mm512_xor_si512(c(self.seed), _mm512_mullo_epi32(pair, c(0x9E37_79B9)));
        x = _mm512_xor_si512(x, _mm512_srli_epi32::<16>(x));
        x = _mm512_mullo_epi32(x, c(0x21f0_aaad));
        x = _mm512_xor_si512(x, _mm512_srli_epi32::<15>(x));
        x = _mm512_mullo_epi32(x, c(0x735a_2d97));
        x = _mm512_xor_si512(x, _mm512_srli_epi32::<15>(x));
        let shifts = _mm512_setr_epi32(0, 16, 0, 16, 0, 16, 0, 16, 0, 16, 0, 16, 0, 16, 0, 16);
        let half = _mm512_and_si512(_mm512_srlv_epi32(x, shifts), c(0xFFFF));
        let kept = _mm512_cmpge_epu32_mask(half, c(self.threshold16));
        let mut out = [0f32; 16];
        _mm512_storeu_ps(out.as_mut_ptr(), _mm512_maskz_mov_ps(kept, _mm512_set1_ps(self.scale)));
        (out, kept)
    }

    #[inline(always)]
    pub(super) fn factor(&self, i: u32) -> f32 {
        if mix(self.seed ^ i.wrapping_mul(0x9E37_79B9)) >= self.threshold {
            self.scale
        } else {
            0.0
        }
    }
}
/// Dropout sites: every layer that drops draws its own mask.
pub(super) const SITE_HEAD: u32 = 1;
pub(super) const SITE_MAL_WEIGHTS: u32 = 2;
pub(super) const SITE_SQUEEZE: u32 = 100;
pub(super) const SITE_LAYER: u32 = 1000;

#[derive(Debug, Clone, Copy)]
pub(super) struct Masks {
    pub(super) p: f32,
    pub(super) seed: u64,
}

impl Masks {
    pub(super) fn site(&self, site: u32, sample: u32) -> Mask {
        Mask::new(self.p, self.seed, site, sample)
    }
}
