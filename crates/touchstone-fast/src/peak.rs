//! What this core can do at most, measured in the same run as the benchmark that is compared
//! with it: the multiply-add rate of independent FMA chains and the exponential and GELU rates
//! of the kernels the fast path uses, on the kernel set it picked (AVX-512, AVX2 + FMA or
//! portable). `touchstone bench` divides a network's counted work (`touchstone_nn::work`) by
//! these rates for its roofline.

use crate::{exp2_lanes, madd, Kernels, LANES};
use std::time::Instant;

/// The core's peak rates on the kernel set in use.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct PeakRates {
    /// The kernel set (`avx512`, `avx2` or `portable`).
    pub instruction_set: &'static str,
    /// Multiply-adds per second (one FMA lane = one multiply-add).
    pub macs_per_s: f64,
    /// Exponentials per second by the softmax's kernel (`2^x`, 16 lanes at a time) streamed
    /// over a buffer in L1. Not a peak: inside the attention, where each exponential sits
    /// between independent multiply-adds, the same kernel runs faster than this (adding the
    /// exponentials' time at this rate to the multiply-adds' gave HAPTR2-Light a "roofline"
    /// above its measured latency), so the roofline counts multiply-adds only.
    pub exps_per_s: f64,
    /// GELUs per second by the activation kernel.
    pub gelus_per_s: f64,
}

impl PeakRates {
    /// GFLOP/s at the multiply-add peak (a multiply-add is two floating-point operations).
    pub fn peak_gflops(&self) -> f64 {
        2.0 * self.macs_per_s / 1e9
    }

    /// The time `macs` multiply-adds need at the multiply-add peak, µs: the roofline of a
    /// network's work. A lower bound on any run of it; exponentials and GELUs are counted
    /// beside it but not added (see [`PeakRates::exps_per_s`]).
    pub fn roofline_us(&self, macs: u64) -> f64 {
        1e6 * macs as f64 / self.macs_per_s
    }

    /// The time the exponentials and GELUs take at the rates measured for their kernels alone,
    /// µs (for information: not a bound, see [`PeakRates::exps_per_s`]).
    pub fn transcendental_us(&self, exps: u64, gelus: u64) -> f64 {
        1e6 * (exps as f64 / self.exps_per_s + gelus as f64 / self.gelus_per_s)
    }
}

/// Chains of multiply-adds on 16-lane accumulators, each step depending on the last (so the
/// compiler can neither hoist nor fold them): `CHAINS` of them, enough to cover the FMA
/// latency on both ports (12 × 16 lanes fill 12 AVX-512 or 24 AVX2 registers' worth; AVX2 has
/// 16, so it runs 6 × 16 = 12 ymm chains). Returns a checksum and the multiply-adds done.
#[inline(always)]
pub(crate) fn fma_chains_t<const FMA: bool, const WIDE: bool>(rounds: usize, seed: f32) -> (f32, u64) {
    if WIDE {
        chains::<FMA, 12>(rounds, seed)
    } else {
        chains::<FMA, 6>(rounds, seed)
    }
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

/// `out = 2^x`, 16 lanes at a time, by the softmax's exponential kernel, over a buffer in L1.
#[inline(always)]
pub(crate) fn exp2_stream_t<const FMA: bool, const WIDE: bool>(x: &[f32], out: &mut [f32]) {
    for (xs, os) in x.chunks_exact(LANES).zip(out.chunks_exact_mut(LANES)) {
        os.copy_from_slice(&exp2_lanes::<FMA, WIDE>(xs.try_into().expect("16 lanes")));
    }
}

/// The median of `runs` timings of `f`, each repeated until it has run for `min_s` seconds:
/// operations per second, `f` returning how many it did.
fn rate(runs: usize, min_s: f64, mut f: impl FnMut() -> u64) -> f64 {
    let mut rates: Vec<f64> = (0..runs)
        .map(|_| {
            let (t0, mut done) = (Instant::now(), 0u64);
            while t0.elapsed().as_secs_f64() < min_s {
                done += f();
            }
            done as f64 / t0.elapsed().as_secs_f64()
        })
        .collect();
    rates.sort_by(f64::total_cmp);
    rates[rates.len() / 2]
}

/// Measures the peak rates on this CPU's kernel set: five runs of 20 ms each per rate (about
/// 0.3 s in all), the median kept.
pub fn peak_rates() -> PeakRates {
    let k = Kernels::for_this_cpu();
    let mut checksum = 0f32;
    // SAFETY: `for_this_cpu` picked a kernel set this CPU runs.
    let macs_per_s = rate(5, 0.02, || {
        let (sum, n) = unsafe { (k.fma_peak)(1 << 12, 1.0) };
        checksum += sum;
        n
    });
    // 1,024 values in and out: 8 KiB, inside L1.
    let x: Vec<f32> = (0..1024).map(|i| -20.0 + 20.0 * i as f32 / 1024.0).collect();
    let mut out = vec![0f32; x.len()];
    // SAFETY: as above.
    let exps_per_s = rate(5, 0.02, || {
        unsafe { (k.exp_peak)(&x, &mut out) };
        checksum += out[17];
        x.len() as u64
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
