//! What this core can do at most, measured in the same run as the benchmark that is compared
//! with it: the multiply-add rate of independent FMA chains and the exponential and GELU rates
//! of the kernels the fast path uses, on the kernel set it picked (AVX-512, AVX2 + FMA or
//! portable). `touchstone bench` divides a network's counted work (`touchstone_nn::work`) by
//! these rates for its roofline.

use crate::{exp2_lanes, madd, Kernels, EXP2_POLY, LANES};
use std::time::Instant;

/// The core's peak rates on the kernel set in use.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct PeakRates {
    /// The kernel set (`avx512`, `avx2` or `portable`).
    pub instruction_set: &'static str,
    /// Multiply-adds per second (one FMA lane = one multiply-add).
    pub macs_per_s: f64,
    /// Exponentials per second by the softmax's kernel (`2^x`): its operations on independent
    /// registers (`exp2_rounds_t`).
    pub exps_per_s: f64,
    /// GELUs per second by the activation kernel.
    pub gelus_per_s: f64,
}

impl PeakRates {
    /// GFLOP/s at the multiply-add peak (a multiply-add is two floating-point operations).
    pub fn peak_gflops(&self) -> f64 {
        2.0 * self.macs_per_s / 1e9
    }

    /// The time the work needs at these rates, µs: its multiply-adds, exponentials and GELUs
    /// each at its own peak, one after another (they share the vector units). The roofline of a
    /// network's work: a lower bound on any run of it.
    pub fn roofline_us(&self, macs: u64, exps: u64, gelus: u64) -> f64 {
        self.macs_us(macs) + self.transcendental_us(exps, gelus)
    }

    /// The multiply-adds' part of [`PeakRates::roofline_us`], µs.
    pub fn macs_us(&self, macs: u64) -> f64 {
        1e6 * macs as f64 / self.macs_per_s
    }

    /// The exponentials' and GELUs' part of [`PeakRates::roofline_us`], µs.
    pub fn transcendental_us(&self, exps: u64, gelus: u64) -> f64 {
        1e6 * (exps as f64 / self.exps_per_s + gelus as f64 / self.gelus_per_s)
    }
}

/// Independent chains of multiply-adds, each step depending on the last (so the compiler can
/// neither hoist nor fold them), enough of them to cover the FMA latency on every port: on the
/// x86 sets written with intrinsics, twelve registers (AVX-512: zmm, AVX2 + FMA: ymm), because
/// the same loop over lane arrays compiled to gathers and scatters of the stack on AVX-512 (a
/// fiftieth of the peak) and can fall to shuffles on AVX2; the portable set runs it over lane
/// arrays, as its kernels are written. Returns a checksum and the multiply-adds done.
///
/// # Safety
/// With `FMA` the CPU must have AVX2 and FMA, and with `WIDE` also AVX-512F (the kernel set's
/// dispatcher checks both).
#[inline(always)]
pub(crate) unsafe fn fma_chains_t<const FMA: bool, const WIDE: bool>(rounds: usize, seed: f32) -> (f32, u64) {
    #[cfg(target_arch = "x86_64")]
    if FMA {
        // SAFETY: the caller's contract.
        return unsafe {
            if WIDE {
                fma_avx512_chains(rounds, seed)
            } else {
                fma_avx2_chains(rounds, seed)
            }
        };
    }
    chains::<FMA, 6>(rounds, seed)
}

#[inline(always)]
fn chains<const FMA: bool, const N: usize>(rounds: usize, seed: f32) -> (f32, u64) {
    // a ← a·m + s converges to s / (1 − m): the values stay finite for any number of rounds.
    let m = [std::hint::black_box(0.999_99f32); LANES];
    let s = std::hint::black_box(1e-3f32);
    let mut acc = [[seed; LANES]; N];
    for _ in 0..rounds {
        for a in acc.iter_mut() {
            for k in 0..LANES {
                a[k] = madd::<FMA>(a[k], m[k], s);
            }
        }
    }
    (acc.iter().flatten().sum(), (rounds * N * LANES) as u64)
}

/// Twelve zmm chains of `a ← a·m + s` (see [`fma_chains_t`]).
///
/// # Safety
/// The CPU must have AVX-512F.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn fma_avx512_chains(rounds: usize, seed: f32) -> (f32, u64) {
    use std::arch::x86_64::*;
    const N: usize = 12;
    let m = _mm512_set1_ps(std::hint::black_box(0.999_99));
    let s = _mm512_set1_ps(std::hint::black_box(1e-3));
    let mut acc = [_mm512_set1_ps(seed); N];
    for _ in 0..rounds {
        for a in acc.iter_mut() {
            *a = _mm512_fmadd_ps(*a, m, s);
        }
    }
    (acc.iter().map(|a| _mm512_reduce_add_ps(*a)).sum(), (rounds * N * 16) as u64)
}

/// Twelve ymm chains of `a ← a·m + s` (see [`fma_chains_t`]).
///
/// # Safety
/// The CPU must have AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn fma_avx2_chains(rounds: usize, seed: f32) -> (f32, u64) {
    use std::arch::x86_64::*;
    const N: usize = 12;
    let m = _mm256_set1_ps(std::hint::black_box(0.999_99));
    let s = _mm256_set1_ps(std::hint::black_box(1e-3));
    let mut acc = [_mm256_set1_ps(seed); N];
    for _ in 0..rounds {
        for a in acc.iter_mut() {
            *a = _mm256_fmadd_ps(*a, m, s);
        }
    }
    let mut lanes = [0f32; 8];
    let mut sum = 0f32;
    for a in acc {
        _mm256_storeu_ps(lanes.as_mut_ptr(), a);
        sum += lanes.iter().sum::<f32>();
    }
    (sum, (rounds * N * 8) as u64)
}

/// The softmax exponential's rate: its operations on independent registers per round, the
/// results summed. On the x86 sets, written with intrinsics, the kernel's own sequence: AVX-512
/// [`crate::exp2_lanes`]' (`vrndscaleps`, the degree-4 polynomial, `vscalefps`), AVX2
/// [`crate::exp2_near`]'s (round by the magic constant, the polynomial, n added into the
/// exponent bits). The same loops over lane arrays, with nothing around them, compiled to lane
/// shuffles, scalar code or gathers and ran at a quarter of this or less, while inside the
/// attention the compiler vectorises them. The portable set streams [`crate::exp2_lanes`] over a
/// buffer in L1. Returns a checksum and the exponentials done.
///
/// # Safety
/// As [`fma_chains_t`].
#[inline(always)]
pub(crate) unsafe fn exp2_rounds_t<const FMA: bool, const WIDE: bool>(rounds: usize) -> (f32, u64) {
    #[cfg(target_arch = "x86_64")]
    if FMA {
        // SAFETY: the caller's contract.
        return unsafe {
            if WIDE {
                exp2_avx512_rounds(rounds)
            } else {
                exp2_avx2_rounds(rounds)
            }
        };
    }
    // 1,024 values in and out: 8 KiB, inside L1; a pass per 64 rounds (16 exponentials each).
    let x: [f32; 1024] = std::array::from_fn(|i| -20.0 + 20.0 * i as f32 / 1024.0);
    let mut out = [0f32; 1024];
    let passes = rounds.div_ceil(64);
    let mut checksum = 0f32;
    for _ in 0..passes {
        for (xs, os) in x.chunks_exact(LANES).zip(out.chunks_exact_mut(LANES)) {
            os.copy_from_slice(&exp2_lanes::<FMA, WIDE>(xs.try_into().expect("16 lanes")));
        }
        checksum += std::hint::black_box(&out)[17];
    }
    (checksum, (passes * x.len()) as u64)
}

/// [`exp2_rounds_t`] on AVX-512: eight independent zmm registers per round.
///
/// # Safety
/// The CPU must have AVX-512F.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn exp2_avx512_rounds(rounds: usize) -> (f32, u64) {
    use std::arch::x86_64::*;
    const N: usize = 8;
    let c = EXP2_POLY.map(|v| _mm512_set1_ps(v));
    let step = _mm512_set1_ps(std::hint::black_box(1e-7));
    let mut x: [__m512; N] = std::array::from_fn(|i| _mm512_set1_ps(-0.5 * i as f32 / N as f32));
    let mut acc = [_mm512_setzero_ps(); N];
    for _ in 0..rounds {
        for i in 0..N {
            let n = _mm512_roundscale_ps::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(x[i]);
            let r = _mm512_sub_ps(x[i], n);
            let mut p = c[0];
            for ck in &c[1..] {
                p = _mm512_fmadd_ps(p, r, *ck);
            }
            acc[i] = _mm512_add_ps(acc[i], _mm512_scalef_ps(p, n));
            x[i] = _mm512_sub_ps(x[i], step);
        }
    }
    (acc.iter().map(|a| _mm512_reduce_add_ps(*a)).sum(), (rounds * N * 16) as u64)
}

/// [`exp2_rounds_t`] on AVX2: six independent ymm registers per round.
///
/// # Safety
/// The CPU must have AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn exp2_avx2_rounds(rounds: usize) -> (f32, u64) {
    use std::arch::x86_64::*;
    const N: usize = 6;
    let magic = _mm256_set1_ps(12_582_912.0);
    let c = EXP2_POLY.map(|v| _mm256_set1_ps(v));
    let step = _mm256_set1_ps(std::hint::black_box(1e-7));
    let mut x: [__m256; N] = std::array::from_fn(|i| _mm256_set1_ps(-0.5 * i as f32 / N as f32));
    let mut acc = [_mm256_setzero_ps(); N];
    for _ in 0..rounds {
        for i in 0..N {
            let y = _mm256_add_ps(x[i], magic);
            let r = _mm256_sub_ps(x[i], _mm256_sub_ps(y, magic));
            let mut p = c[0];
            for ck in &c[1..] {
                p = _mm256_fmadd_ps(p, r, *ck);
            }
            let e = _mm256_castsi256_ps(_mm256_add_epi32(_mm256_castps_si256(p), _mm256_slli_epi32::<23>(_mm256_castps_si256(y))));
            acc[i] = _mm256_add_ps(acc[i], e);
            x[i] = _mm256_sub_ps(x[i], step);
        }
    }
    let mut lanes = [0f32; 8];
    let mut sum = 0f32;
    for a in acc {
        _mm256_storeu_ps(lanes.as_mut_ptr(), a);
        sum += lanes.iter().sum::<f32>();
    }
    (sum, (rounds * N * 8) as u64)
}

/// The best of `runs` timings of `f`, each repeated until it has run for `min_s` seconds:
/// operations per second, `f` returning how many it did. The best, not the median: a peak is
/// what the core can do, and a busy host only ever lowers a run's rate. On a shared machine
/// the median once came out at 67 GFLOP/s against 117 a run later, which put a measured
/// throughput at 1.21 of its "roofline".
fn rate(runs: usize, min_s: f64, mut f: impl FnMut() -> u64) -> f64 {
    (0..runs)
        .map(|_| {
            let (t0, mut done) = (Instant::now(), 0u64);
            while t0.elapsed().as_secs_f64() < min_s {
                done += f();
            }
            done as f64 / t0.elapsed().as_secs_f64()
        })
        .fold(0.0, f64::max)
}

/// Measures the peak rates on this CPU's kernel set: five runs of 20 ms each per rate (about
/// 0.3 s in all), the best kept.
pub fn peak_rates() -> PeakRates {
    let k = Kernels::for_this_cpu();
    let mut checksum = 0f32;
    // SAFETY: `for_this_cpu` picked a kernel set this CPU runs.
    let macs_per_s = rate(5, 0.02, || {
        let (sum, n) = unsafe { (k.fma_peak)(1 << 12, 1.0) };
        checksum += sum;
        n
    });
    // SAFETY: as above.
    let exps_per_s = rate(5, 0.02, || {
        let (sum, n) = unsafe { (k.exp_peak)(1 << 10) };
        checksum += sum;
        n
    });
    // 1,024 values, 4 KiB, in L1; GELU of GELU stays in range (GELU(x) ≤ max(x, 0)).
    let mut g: Vec<f32> = (0..1024).map(|i| -5.0 + 10.0 * i as f32 / 1024.0).collect();
    // SAFETY: as above.
    let gelus_per_s = rate(5, 0.02, || {
        unsafe { (k.gelu)(&mut g) };
        checksum += g[17];
        g.len() as u64
    });
    std::hint::black_box(checksum);
    PeakRates { instruction_set: k.name, macs_per_s, exps_per_s, gelus_per_s }
}
