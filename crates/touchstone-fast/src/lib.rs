//! Single-sample CPU inference for every Touchstone model, built from a trained model's weights:
//! [`FastNet`] covers HAPTR and HAPTR2 ([`FastHaptr`]), the TCN, the CNN-RNN and the stiffness
//! regressors ([`FastSeq`]), and the four fusion models ([`FastFusion`]).
//!
//! burn's forward pass costs about 1.2 ms per HAPTR2-Light sample here: some hundred tensor ops,
//! each allocating and dispatching, for only ~3.3 M multiply-adds. These paths run the same
//! networks as plain loops over preallocated buffers, feature-major (`[features][T]`), so that 16
//! time steps fill one AVX-512 register in every op: matrix products (and convolutions, as
//! im2col products) in 8 × 32 register tiles, LayerNorm, GELU and residuals lane-wise, attention
//! with 16 queries per register, whose scores, exponentials, sum and weighted values all run
//! along the keys without a horizontal reduction, and recurrent cells as products along their
//! contiguous gate rows. exp and erf are branch-free polynomials, so they vectorise too. The
//! kernels are compiled for AVX-512, for AVX2 + FMA and for plain x86-64 as separate functions,
//! and picked at run time.
//!
//! No inference crate reaches the target: candle-core + candle-nn 0.11.1 runs the same
//! HAPTR network in 1.02 ms median per sample on this machine kind (one thread, hand-written
//! attention; measured when the crates were chosen), burn 1.2 ms, plain scalar Rust 1.1 ms; tract
//! would need the networks exported to ONNX first, and none of them reads burn's modules. Their
//! per-op dispatch and scalar exp are the costs removed here. Outputs match burn's within 1e-4
//! (tests).
// Every dependency is used (checked here for normal dependencies; dev-dependencies by the tests).
#![cfg_attr(not(test), deny(unused_crate_dependencies))]
// Every public item is documented (the docs are the API reference: docs.rs, `cargo doc`).
#![deny(missing_docs)]

mod fusion;
mod haptr;
pub mod params;
pub mod peak;
mod seq;
pub mod train;

pub use fusion::FastFusion;
pub use haptr::FastHaptr;
pub use seq::FastSeq;
pub use train::FastTrainer;

use burn::module::Param;
use burn::nn::{BatchNorm, LayerNorm, Linear};
use burn::tensor::Tensor;
use touchstone_data::timing::{time_calls, Latency};
use touchstone_nn::Classifier;
use touchstone_nn::Result;

const LANES: usize = 16;
const LN_EPS: f32 = 1e-5;

fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().iter::<f32>().collect()
}

fn param<const D: usize>(p: &Param<Tensor<D>>) -> Vec<f32> {
    values(p.val())
}

/// A linear layer as `[in][out]` weights and `[out]` bias.
#[derive(Debug, Clone)]
struct Dense {
    w: Vec<f32>,
    b: Vec<f32>,
    n_in: usize,
    n_out: usize,
}

impl Dense {
    fn from(l: &Linear) -> Dense {
        let [n_in, n_out] = l.weight.val().dims();
        Dense { w: param(&l.weight), b: l.bias.as_ref().map(param).unwrap_or_else(|| vec![0.0; n_out]), n_in, n_out }
    }
}

/// A dense layer's weights regrouped for [`matmul_t`]: blocks of eight outputs, each `[n_in][8]`
/// contiguous, then the last `n_out mod 8` outputs as one `[n_in]` column each. A tile's
/// weights then stream in order; read straight from `[n_in][n_out]` they stride a whole row
/// apart, which defeats the prefetcher once a layer outgrows the L1 (the stiffness nets'
/// 768 × 512 convolution spent half its time waiting on those loads).
#[derive(Debug, Clone)]
struct Packed {
    w: Vec<f32>,
    b: Vec<f32>,
    n_in: usize,
    n_out: usize,
}

impl Packed {
    const RO: usize = 8;

    fn new(d: &Dense) -> Packed {
        let mut p = Packed { w: Vec::new(), b: Vec::new(), n_in: 0, n_out: 0 };
        p.fill(d.n_in, d.n_out, |i, o| d.w[i * d.n_out + o], Some(&d.b));
        p
    }

    /// Repacks in place (no allocation once the buffers have the size): the weight of input
    /// `i` to output `o` is `at(i, o)`; no bias is zeros. The training engine repacks every
    /// step, and its backward products are the same products on the transposed weights.
    fn fill(&mut self, n_in: usize, n_out: usize, at: impl Fn(usize, usize) -> f32, bias: Option<&[f32]>) {
        let full = n_out / Self::RO * Self::RO;
        self.w.clear();
        for o0 in (0..full).step_by(Self::RO) {
            for i in 0..n_in {
                self.w.extend((o0..o0 + Self::RO).map(|o| at(i, o)));
            }
        }
        for o in full..n_out {
            self.w.extend((0..n_in).map(|i| at(i, o)));
        }
        self.b.clear();
        match bias {
            Some(b) => self.b.extend_from_slice(&b[..n_out]),
            None => self.b.resize(n_out, 0.0),
        }
        (self.n_in, self.n_out) = (n_in, n_out);
    }
}

/// γ and β of a LayerNorm.
#[derive(Debug, Clone)]
struct Norm {
    g: Vec<f32>,
    b: Vec<f32>,
}

impl Norm {
    fn from(n: &LayerNorm) -> Norm {
        let g = param(&n.gamma);
        let b = n.beta.as_ref().map(param).unwrap_or_else(|| vec![0.0; g.len()]);
        Norm { g, b }
    }
}

/// An inference-mode BatchNorm folded to `x * scale + shift`.
fn folded_batch_norm(bn: &BatchNorm) -> (Vec<f32>, Vec<f32>) {
    let (g, b) = (param(&bn.gamma), param(&bn.beta));
    let (m, v) = (values(bn.running_mean.value()), values(bn.running_var.value()));
    let scale: Vec<f32> = g.iter().zip(&v).map(|(g, v)| g / (v + bn.epsilon as f32).sqrt()).collect();
    let shift = b.iter().zip(&m).zip(&scale).map(|((b, m), s)| b - m * s).collect();
    (scale, shift)
}

/// The heavy loops, each compiled for one instruction set. They are separate functions (not
/// inlined into one big forward pass) so that every helper they use is inlined into a function
/// that has the target features: a helper the inliner left out of line would be compiled for
/// plain x86-64, its `mul_add` a library call.
#[derive(Clone, Copy)]
struct Kernels {
    name: &'static str,
    /// `y[o][·] = b[o] + Σ_i W[i][o] x[i][·]` on feature-major `[n][Tp]` buffers.
    matmul: unsafe fn(&[f32], &Packed, &mut [f32], usize),
    /// `out = b + x · W` for one input vector.
    dense: unsafe fn(&Dense, &[f32], &mut [f32]),
    #[allow(clippy::type_complexity)]
    attention: unsafe fn(&[f32], &mut [f32], &mut [f32], AttnShape),
    gelu: unsafe fn(&mut [f32]),
    residual_norm: unsafe fn(&mut [f32], Option<&[f32]>, &Norm, usize),
    mal: unsafe fn(&haptr::Mal, &mut [f32], usize, usize, usize, &mut haptr::MalBuffers),
    /// One LSTM step from the input and hidden parts `[4H]` of the gates (i, f, g, o): updates
    /// `c` and `h`.
    lstm_cell: unsafe fn(&[f32], &[f32], &mut [f32], &mut [f32]),
    /// One GRU step from the input part `[3H]` and the hidden part `[3H]` (z, r, n): updates `h`.
    gru_cell: unsafe fn(&[f32], &[f32], &mut [f32]),
    /// `rounds` rounds of independent multiply-add chains (`peak`): (a checksum, multiply-adds done).
    fma_peak: unsafe fn(usize, f32) -> (f32, u64),
    /// `rounds` rounds of the softmax's exponential on independent registers (`peak`): (a
    /// checksum, exponentials done).
    exp_peak: unsafe fn(usize) -> (f32, u64),
}

impl std::fmt::Debug for Kernels {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name)
    }
}

/// One attention call's shape, shared by the inference and training kernels: `t` steps, their
/// buffers' stride `tp` (padded to the lanes), `valid` real steps, `d` features in `heads` heads,
/// and the score scale (1/√d_k).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct AttnShape {
    pub(crate) t: usize,
    pub(crate) tp: usize,
    pub(crate) d: usize,
    pub(crate) heads: usize,
    pub(crate) valid: usize,
    pub(crate) scale: f32,
}

macro_rules! kernel_set {
    ($module:ident, $name:literal, $fma:literal, $wide:literal $(, $features:literal)?) => {
        mod $module {
            use super::haptr::{Mal, MalBuffers};
            use super::{AttnShape, Dense, Kernels, Norm, Packed};
            $(#[target_feature(enable = $features)])?
            /// # Safety
            /// The CPU must have this kernel set's instruction set: the dispatcher checks it at run time
            /// before it picks the set (the portable set needs nothing).
            pub unsafe fn matmul(x: &[f32], l: &Packed, y: &mut [f32], tp: usize) {
                super::matmul_t::<$fma, $wide>(x, l, y, tp)
            }
            $(#[target_feature(enable = $features)])?
            /// # Safety
            /// The CPU must have this kernel set's instruction set: the dispatcher checks it at run time
            /// before it picks the set (the portable set needs nothing).
            pub unsafe fn dense(l: &Dense, x: &[f32], out: &mut [f32]) {
                super::dense_row::<$fma>(l, x, out)
            }
            $(#[target_feature(enable = $features)])?
            /// # Safety
            /// The CPU must have this kernel set's instruction set: the dispatcher checks it at run time
            /// before it picks the set (the portable set needs nothing).
            pub unsafe fn attention(qkv: &[f32], ctx: &mut [f32], scores: &mut [f32], s: AttnShape) {
                super::haptr::attention_t::<$fma, $wide>(qkv, ctx, scores, s)
            }
            $(#[target_feature(enable = $features)])?
            /// # Safety
            /// The CPU must have this kernel set's instruction set: the dispatcher checks it at run time
            /// before it picks the set (the portable set needs nothing).
            pub unsafe fn gelu(v: &mut [f32]) {
                for x in v.iter_mut() {
                    *x = super::gelu::<$fma>(*x);
                }
            }
            $(#[target_feature(enable = $features)])?
            /// # Safety
            /// The CPU must have this kernel set's instruction set: the dispatcher checks it at run time
            /// before it picks the set (the portable set needs nothing).
            pub unsafe fn residual_norm(h: &mut [f32], add: Option<&[f32]>, n: &Norm, tp: usize) {
                super::haptr::residual_norm_t::<$fma>(h, add, n, tp)
            }
            $(#[target_feature(enable = $features)])?
            /// # Safety
            /// The CPU must have this kernel set's instruction set: the dispatcher checks it at run time
            /// before it picks the set (the portable set needs nothing).
            pub unsafe fn mal(m: &Mal, input: &mut [f32], t: usize, tp: usize, c: usize, b: &mut MalBuffers) {
                super::haptr::modality_attention::<$fma>(m, input, t, tp, c, b)
            }
            $(#[target_feature(enable = $features)])?
            /// # Safety
            /// The CPU must have this kernel set's instruction set: the dispatcher checks it at run time
            /// before it picks the set (the portable set needs nothing).
            pub unsafe fn lstm_cell(x: &[f32], hh: &[f32], c: &mut [f32], h: &mut [f32]) {
                super::seq::lstm_cell_t::<$fma>(x, hh, c, h)
            }
            $(#[target_feature(enable = $features)])?
            /// # Safety
            /// The CPU must have this kernel set's instruction set: the dispatcher checks it at run time
            /// before it picks the set (the portable set needs nothing).
            pub unsafe fn gru_cell(x: &[f32], hh: &[f32], h: &mut [f32]) {
                super::seq::gru_cell_t::<$fma>(x, hh, h)
            }
            $(#[target_feature(enable = $features)])?
            /// # Safety
            /// The CPU must have this kernel set's instruction set: the dispatcher checks it at run time
            /// before it picks the set (the portable set needs nothing).
            pub unsafe fn fma_peak(rounds: usize, seed: f32) -> (f32, u64) {
                // SAFETY: this set's instruction set is here (the dispatcher's check).
                unsafe { super::peak::fma_chains_t::<$fma, $wide>(rounds, seed) }
            }
            $(#[target_feature(enable = $features)])?
            /// # Safety
            /// The CPU must have this kernel set's instruction set: the dispatcher checks it at run time
            /// before it picks the set (the portable set needs nothing).
            pub unsafe fn exp_peak(rounds: usize) -> (f32, u64) {
                // SAFETY: as above.
                unsafe { super::peak::exp2_rounds_t::<$fma, $wide>(rounds) }
            }
            pub const SET: Kernels =
                Kernels { name: $name, matmul, dense, attention, gelu, residual_norm, mal, lstm_cell, gru_cell, fma_peak, exp_peak };
        }
    };
}

/// `y[o][·] = b[o] + Σ_i W[i][o] x[i][·]` on feature-major `[n][Tp]` buffers: tiles of 32 steps
/// × 8 outputs (16 registers) stay in registers while the inputs stream past — per input
/// feature two vector loads and eight broadcast weights feed sixteen multiply-adds, so the FMA
/// ports, not the loads, set the pace. A last odd block of 16 steps takes 16 × 8 tiles.
#[inline(always)]
fn matmul_t<const FMA: bool, const WIDE: bool>(x: &[f32], l: &Packed, y: &mut [f32], tp: usize) {
    if FMA && !WIDE {
        return matmul_t_narrow::<FMA>(x, l, y, tp);
    }
    let blocks = tp / LANES;
    let mut t0 = 0;
    for _ in 0..blocks / 2 {
        matmul_tile::<FMA, 2>(x, l, y, tp, t0);
        t0 += 2 * LANES;
    }
    if blocks % 2 == 1 {
        matmul_tile::<FMA, 1>(x, l, y, tp, t0);
    }
}

/// [`matmul_t`] for AVX2's sixteen 8-lane registers, where the 8 × 32 tile (32 registers'
/// worth of accumulators) spills: tiles of 16 steps × 4 outputs, eight accumulators, two loads
/// and four broadcast weights per input feature for eight multiply-adds. Each output sums its
/// inputs in the same order as the wide tile, so both give the same bits.
#[inline(always)]
fn matmul_t_narrow<const FMA: bool>(x: &[f32], l: &Packed, y: &mut [f32], tp: usize) {
    const RO: usize = Packed::RO;
    const HALF: usize = RO / 2;
    let (n_in, n_out) = (l.n_in, l.n_out);
    let full = n_out / RO * RO;
    for t0 in (0..tp).step_by(LANES) {
        for o0 in (0..full).step_by(RO) {
            let tile = &l.w[o0 * n_in..(o0 + RO) * n_in];
            for half in [0, HALF] {
                let mut acc = [[0f32; LANES]; HALF];
                for (r, a) in acc.iter_mut().enumerate() {
                    *a = [l.b[o0 + half + r]; LANES];
                }
                for (i, w) in tile.chunks_exact(RO).enumerate() {
                    let s = i * tp + t0;
                    let xv: &[f32; LANES] = x[s..s + LANES].try_into().expect("16 steps");
                    for (r, a) in acc.iter_mut().enumerate() {
                        fma16::<FMA>(a, w[half + r], xv);
                    }
                }
                for (r, a) in acc.iter().enumerate() {
                    let s = (o0 + half + r) * tp + t0;
                    y[s..s + LANES].copy_from_slice(a);
                }
            }
        }
        for o in full..n_out {
            let column = &l.w[full * n_in + (o - full) * n_in..full * n_in + (o - full + 1) * n_in];
            let mut acc = [l.b[o]; LANES];
            for (i, &wv) in column.iter().enumerate() {
                let s = i * tp + t0;
                let xv: &[f32; LANES] = x[s..s + LANES].try_into().expect("16 steps");
                fma16::<FMA>(&mut acc, wv, xv);
            }
            y[o * tp + t0..o * tp + t0 + LANES].copy_from_slice(&acc);
        }
    }
}

#[inline(always)]
fn matmul_tile<const FMA: bool, const B: usize>(x: &[f32], l: &Packed, y: &mut [f32], tp: usize, t0: usize) {
    const RO: usize = Packed::RO;
    let (n_in, n_out) = (l.n_in, l.n_out);
    let full = n_out / RO * RO;
    for o0 in (0..full).step_by(RO) {
        // A fixed 8 × (16 B) tile: fully unrolled, so the accumulators live in registers.
        let mut acc = [[[0f32; LANES]; B]; RO];
        for r in 0..RO {
            acc[r] = [[l.b[o0 + r]; LANES]; B];
        }
        let tile = &l.w[o0 * n_in..(o0 + RO) * n_in];
        for (i, w) in tile.chunks_exact(RO).enumerate() {
            for b in 0..B {
                let s = i * tp + t0 + b * LANES;
                let xv: &[f32; LANES] = x[s..s + LANES].try_into().expect("16 steps");
                for r in 0..RO {
                    fma16::<FMA>(&mut acc[r][b], w[r], xv);
                }
            }
        }
        for r in 0..RO {
            for b in 0..B {
                let s = (o0 + r) * tp + t0 + b * LANES;
                y[s..s + LANES].copy_from_slice(&acc[r][b]);
            }
        }
    }
    // The last n_out mod 8 outputs, one at a time.
    for o in full..n_out {
        let column = &l.w[full * n_in + (o - full) * n_in..full * n_in + (o - full + 1) * n_in];
        for b in 0..B {
            let mut acc = [l.b[o]; LANES];
            for (i, &wv) in column.iter().enumerate() {
                let s = i * tp + t0 + b * LANES;
                let xv: &[f32; LANES] = x[s..s + LANES].try_into().expect("16 steps");
                fma16::<FMA>(&mut acc, wv, xv);
            }
            y[o * tp + t0 + b * LANES..o * tp + t0 + (b + 1) * LANES].copy_from_slice(&acc);
        }
    }
}

/// LayerNorm over the `d` features of every step of a feature-major `[d][tp]` buffer, in place
/// (γ `g`, β `b`). With `keep`, also the normalised values `[d][tp]` and each step's 1/σ `[tp]`,
/// which the training engine's backward pass reads. The one LayerNorm of inference and
/// training, so both give the same bits.
#[inline(always)]
fn layer_norm_t<const FMA: bool>(h: &mut [f32], g: &[f32], b: &[f32], d: usize, tp: usize, mut keep: Option<(&mut [f32], &mut [f32])>) {
    let inv_d = 1.0 / d as f32;
    for t0 in (0..tp).step_by(LANES) {
        let mut mean = [0f32; LANES];
        for f in 0..d {
            let v = &h[f * tp + t0..f * tp + t0 + LANES];
            for l in 0..LANES {
                mean[l] += v[l];
            }
        }
        for m in mean.iter_mut() {
            *m *= inv_d;
        }
        let mut var = [0f32; LANES];
        for f in 0..d {
            let v = &h[f * tp + t0..f * tp + t0 + LANES];
            for l in 0..LANES {
                let c = v[l] - mean[l];
                var[l] = madd::<FMA>(c, c, var[l]);
            }
        }
        let mut inv = [0f32; LANES];
        for l in 0..LANES {
            inv[l] = 1.0 / (var[l] * inv_d + LN_EPS).sqrt();
        }
        if let Some((_, rstd)) = keep.as_mut() {
            rstd[t0..t0 + LANES].copy_from_slice(&inv);
        }
        for f in 0..d {
            let (gf, bf) = (g[f], b[f]);
            let v = &mut h[f * tp + t0..f * tp + t0 + LANES];
            let mut x = [0f32; LANES];
            for l in 0..LANES {
                x[l] = (v[l] - mean[l]) * inv[l];
                v[l] = madd::<FMA>(x[l], gf, bf);
            }
            if let Some((xhat, _)) = keep.as_mut() {
                xhat[f * tp + t0..f * tp + t0 + LANES].copy_from_slice(&x);
            }
        }
    }
}

/// The head sizes (`d_model / heads`) the attention kernels are compiled for: the head size is
/// a const generic, so the per-key loops unroll and the queries, sums and accumulators stay in
/// registers.
pub const HEAD_SIZES: [usize; 5] = [1, 2, 4, 8, 16];

/// An error unless `d` features split into `heads` heads of one of the [`HEAD_SIZES`].
fn check_head_size(d: usize, heads: usize) -> Result<()> {
    if heads == 0 || !d.is_multiple_of(heads) || !HEAD_SIZES.contains(&(d / heads)) {
        return Err(touchstone_nn::ModelError::Invalid(format!("{d} features in {heads} heads: the head size must be 1, 2, 4, 8 or 16")));
    }
    Ok(())
}

/// `$f::<G.., DK>(args)` with the const `DK` set to the head size `$dk`: the one head-size
/// dispatch of the inference and the training attention (sizes checked by [`check_head_size`]
/// when the network is built).
macro_rules! with_head_size {
    ($dk:expr, $f:ident::<$($g:ident),*>($($arg:expr),* $(,)?)) => {
        match $dk {
            1 => $f::<$($g,)* 1>($($arg),*),
            2 => $f::<$($g,)* 2>($($arg),*),
            4 => $f::<$($g,)* 4>($($arg),*),
            8 => $f::<$($g,)* 8>($($arg),*),
            16 => $f::<$($g,)* 16>($($arg),*),
            dk => panic!("head size {dk} is not 1, 2, 4, 8 or 16"),
        }
    };
}
use with_head_size;

/// `a += s · x` on 16 lanes (one AVX-512 register).
#[inline(always)]
fn fma16<const FMA: bool>(a: &mut [f32; LANES], s: f32, x: &[f32; LANES]) {
    for k in 0..LANES {
        a[k] = madd::<FMA>(s, x[k], a[k]);
    }
}

#[cfg(target_arch = "x86_64")]
kernel_set!(avx512, "avx512", true, true, "avx512f,avx2,fma");
#[cfg(target_arch = "x86_64")]
kernel_set!(avx2, "avx2", true, false, "avx2,fma");
kernel_set!(portable, "portable", false, false);

impl Kernels {
    /// The fastest set this CPU runs, or the set the `TOUCHSTONE_KERNELS` environment variable
    /// names (`avx512`, `avx2` or `portable`) where this CPU runs it: to compare the sets on one
    /// machine (`touchstone bench`), or to rule one out. A name this CPU cannot run is ignored
    /// with a one-line warning on stderr.
    fn for_this_cpu() -> Kernels {
        let runnable = Self::runnable();
        let Ok(wanted) = std::env::var("TOUCHSTONE_KERNELS") else { return runnable[0] };
        if let Some(k) = runnable.iter().find(|k| k.name == wanted) {
            return *k;
        }
        static WARNED: std::sync::Once = std::sync::Once::new();
        WARNED.call_once(|| {
            let names: Vec<&str> = runnable.iter().map(|k| k.name).collect();
            eprintln!("warning: TOUCHSTONE_KERNELS={wanted:?}: this CPU runs {}; using {}", names.join(", "), runnable[0].name);
        });
        runnable[0]
    }

    /// The sets this CPU runs, fastest first.
    fn runnable() -> Vec<Kernels> {
        let mut sets = Vec::with_capacity(3);
        #[cfg(target_arch = "x86_64")]
        {
            if std::is_x86_feature_detected!("avx512f") && std::is_x86_feature_detected!("fma") {
                sets.push(avx512::SET);
            }
            if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
                sets.push(avx2::SET);
            }
        }
        sets.push(portable::SET);
        sets
    }
}

fn resize(v: &mut Vec<f32>, n: usize) {
    if v.len() != n {
        v.resize(n, 0.0);
    }
}

#[inline(always)]
fn madd<const FMA: bool>(a: f32, b: f32, c: f32) -> f32 {
    if FMA {
        a.mul_add(b, c)
    } else {
        a * b + c
    }
}

/// `out = b + x · W` for one input vector: 128 outputs (eight registers) at a time stay in
/// registers while the inputs broadcast past, so each weight is loaded once and `out` is
/// written once (a recurrent step is mostly this, along its contiguous gate rows).
#[inline(always)]
fn dense_row<const FMA: bool>(l: &Dense, x: &[f32], out: &mut [f32]) {
    const R: usize = 8;
    let n = l.n_out;
    let wide = n / (R * LANES) * (R * LANES);
    for o0 in (0..wide).step_by(R * LANES) {
        let mut acc = [[0f32; LANES]; R];
        for (r, a) in acc.iter_mut().enumerate() {
            a.copy_from_slice(&l.b[o0 + r * LANES..o0 + (r + 1) * LANES]);
        }
        for (i, &xi) in x.iter().enumerate().take(l.n_in) {
            for (r, a) in acc.iter_mut().enumerate() {
                let s = i * n + o0 + r * LANES;
                fma16::<FMA>(a, xi, l.w[s..s + LANES].try_into().expect("16 weights"));
            }
        }
        for (r, a) in acc.iter().enumerate() {
            out[o0 + r * LANES..o0 + (r + 1) * LANES].copy_from_slice(a);
        }
    }
    // The last n mod 128 outputs, streamed.
    out[wide..n].copy_from_slice(&l.b[wide..n]);
    for (i, &xi) in x.iter().enumerate().take(l.n_in) {
        let w = &l.w[i * n + wide..(i + 1) * n];
        for (o, &wv) in out[wide..n].iter_mut().zip(w) {
            *o = madd::<FMA>(xi, wv, *o);
        }
    }
}

/// e^x, branch-free: x = n ln 2 + r with |r| ≤ ln2 / 2 (Cody-Waite), e^r by a degree-6
/// polynomial, 2^n through the exponent bits. Relative error below 2e-7 on [-87, 88].
#[inline(always)]
fn exp<const FMA: bool>(x: f32) -> f32 {
    // min/max rather than `clamp` (whose NaN and argument checks keep loops scalar).
    // Selects, not f32::max/min: their NaN rules cost two extra instructions each (no NaN here).
    let x = if x > -87.0 { x } else { -87.0 };
    let x = if x < 88.0 { x } else { 88.0 };
    // Round x·log2(e) to the nearest integer n by adding 1.5 × 2^23: n then sits in the low
    // mantissa bits of `y`, read out with integer ops (no float-to-int cast, which saturates
    // and stops vectorisation).
    const MAGIC: f32 = 12_582_912.0;
    let y = madd::<FMA>(x, std::f32::consts::LOG2_E, MAGIC);
    let n_bits = y.to_bits().wrapping_sub(MAGIC.to_bits());
    let n = y - MAGIC;
    let r = madd::<FMA>(n, -0.693_145_75, x);
    let r = madd::<FMA>(n, -1.428_606_8e-6, r);
    let mut p = 1.0 / 720.0;
    p = madd::<FMA>(p, r, 1.0 / 120.0);
    p = madd::<FMA>(p, r, 1.0 / 24.0);
    p = madd::<FMA>(p, r, 1.0 / 6.0);
    p = madd::<FMA>(p, r, 0.5);
    p = madd::<FMA>(p, r, 1.0);
    p = madd::<FMA>(p, r, 1.0);
    p * f32::from_bits(n_bits.wrapping_add(127) << 23)
}

/// 2^r on |r| ≤ 1/2, highest power first: the degree-4 polynomial minimising the relative
/// error (Lawson-weighted least squares on Chebyshev nodes), 2.6e-6. That is the softmax's
/// error budget: it moves the logits by ~1e-7 (tests hold them within 1e-4 of burn), and one
/// fewer multiply-add per (query, key) pair is 6 % of the attention.
pub(crate) const EXP2_POLY: [f32; 5] = [9.570_101e-3, 5.591_786e-2, 0.240_247_45, 0.693_121_8, 0.999_999_3];

/// 2^x for |x| ≤ 126, without clamps (the caller guarantees the range): x = n + r with
/// |r| ≤ 1/2, 2^r by [`EXP2_POLY`], and n added straight to the result's exponent bits. Nine
/// vector ops, against fifteen for the clamped natural [`exp`]: the attention's softmax is
/// mostly this.
#[inline(always)]
fn exp2_near<const FMA: bool>(x: f32) -> f32 {
    // Adding 1.5 × 2^23 rounds x to the nearest integer n, which lands in the low mantissa bits;
    // shifted left by 23 it is exactly n in the exponent field (MAGIC's own bits shift out).
    const MAGIC: f32 = 12_582_912.0;
    let y = x + MAGIC;
    let r = x - (y - MAGIC);
    let mut p = EXP2_POLY[0];
    for c in &EXP2_POLY[1..] {
        p = madd::<FMA>(p, r, *c);
    }
    f32::from_bits(p.to_bits().wrapping_add(y.to_bits() << 23))
}

/// [`exp2_near`] on 16 lanes; with `WIDE` (AVX-512 kernels only) as `vrndscaleps` for n and
/// `vscalefps` for the 2^n scaling: seven vector ops instead of nine.
#[inline(always)]
fn exp2_lanes<const FMA: bool, const WIDE: bool>(x: &[f32; LANES]) -> [f32; LANES] {
    #[cfg(target_arch = "x86_64")]
    if WIDE {
        use std::arch::x86_64::*;
        // SAFETY: `WIDE` is only set in the kernel set compiled for (and chosen on) AVX-512F.
        unsafe {
            let v = _mm512_loadu_ps(x.as_ptr());
            let n = _mm512_roundscale_ps::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(v);
            let r = _mm512_sub_ps(v, n);
            let mut p = _mm512_set1_ps(EXP2_POLY[0]);
            for c in &EXP2_POLY[1..] {
                p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(*c));
            }
            let mut out = [0f32; LANES];
            _mm512_storeu_ps(out.as_mut_ptr(), _mm512_scalef_ps(p, n));
            return out;
        }
    }
    let mut out = [0f32; LANES];
    for l in 0..LANES {
        out[l] = exp2_near::<FMA>(x[l]);
    }
    out
}

/// GELU with the exact erf form burn uses; erf by Abramowitz & Stegun 7.1.28,
/// erf(z) = 1 − q, q = (1 + a₁z + … + a₆z⁶)^−16 (|error| < 3e-7), with z = |x|/√2 folded into
/// the coefficients. With h = |x| q / 2, GELU(x) = x − h for x ≥ 0 and −h below: one division,
/// no exponential, no sign juggling.
#[inline(always)]
fn gelu<const FMA: bool>(x: f32) -> f32 {
    let a = x.abs();
    let h = (0.5 * a) / erfc_denominator::<FMA>(a);
    let positive = if x > 0.0 { x } else { 0.0 };
    positive - h
}

/// (1 + a₁z + … + a₆z⁶)^16 at z = a/√2 (a ≥ 0): erfc(a/√2) is its reciprocal
/// (Abramowitz & Stegun 7.1.28). Shared by [`gelu`] and the training engine's GELU derivative.
#[inline(always)]
fn erfc_denominator<const FMA: bool>(a: f32) -> f32 {
    // a_k / √2^k, highest power first.
    const A: [f32; 6] = [5.382_975e-6, 4.889_063_6e-5, 3.800_357_5e-5, 3.277_626_3e-3, 2.114_100_6e-2, 4.986_734_7e-2];
    let mut p = A[0];
    for c in &A[1..] {
        p = madd::<FMA>(p, a, *c);
    }
    p = madd::<FMA>(p, a, 1.0);
    let p2 = p * p;
    let p4 = p2 * p2;
    let p8 = p4 * p4;
    // p^16 overflows to +inf for |x| beyond ~27, and 1 / inf = 0: erf = 1 there, as it should.
    p8 * p8
}

/// One input of a sample: its standardised values `[steps * C]` (end-padded) and how many of
/// its steps are real.
#[derive(Debug, Clone, Copy)]
pub struct Input<'a> {
    /// `[steps * C]` standardised values, end-padded.
    pub x: &'a [f32],
    /// Steps in `x` (the model's fixed length).
    pub steps: usize,
    /// Real (unpadded) steps.
    pub valid: usize,
}

/// The fast CPU path of any Touchstone model.
#[derive(Debug, Clone)]
pub enum FastNet {
    /// HAPTR or HAPTR2.
    Haptr(FastHaptr),
    /// TCN, CNN-RNN, the stiffness regressors and the spectrogram CNN.
    Seq(FastSeq),
    /// A fusion model.
    Fusion(FastFusion),
}

impl FastNet {
    /// The fast path of `net` (its weights copied out), or an error for a network it cannot run.
    pub fn from_classifier(net: &Classifier) -> Result<FastNet> {
        match net {
            Classifier::Haptr(_) | Classifier::Haptr2(_) => FastHaptr::from_classifier(net).map(FastNet::Haptr),
            Classifier::Tcn(_) | Classifier::CnnRnn(_) | Classifier::Conv(_) | Classifier::SpectrogramCnn(_) => {
                FastSeq::from_classifier(net).map(FastNet::Seq)
            }
            Classifier::Fusion(f) => FastFusion::new(f).map(FastNet::Fusion),
            // A fast path is optional: a network added to `Classifier` without one runs on
            // burn's path (`TrainedModel` takes it when this fails).
            #[allow(unreachable_patterns)]
            _ => Err(touchstone_nn::ModelError::Invalid("this network has no fast path".into())),
        }
    }

    /// Raw outputs `[K]` (logits, or a regressor's standardised values) of one sample: the
    /// signal, then every stream the model reads. Modality weights land in `weights` when
    /// given: HAPTR2's `[T][M]` per step, the MoE gate's `[M]`, nothing for the others.
    pub fn forward(&mut self, signal: Input, streams: &[Input], weights: Option<&mut Vec<f32>>) -> &[f32] {
        match self {
            FastNet::Haptr(h) => h.forward(signal.x, signal.valid, weights),
            FastNet::Seq(s) => {
                if let Some(w) = weights {
                    w.clear();
                }
                s.forward(signal.x, signal.valid)
            }
            FastNet::Fusion(f) => f.forward(signal, streams, weights),
        }
    }

    /// Modalities per row of the weights `forward` hands out (0: the model has none).
    pub fn weight_width(&self) -> usize {
        match self {
            FastNet::Haptr(h) => h.n_modalities(),
            FastNet::Seq(_) => 0,
            FastNet::Fusion(f) => {
                if f.has_gate() {
                    f.n_modalities()
                } else {
                    0
                }
            }
        }
    }

    /// Which kernel set runs here (`avx512`, `avx2` or `portable`).
    pub fn instruction_set(&self) -> &'static str {
        match self {
            FastNet::Haptr(h) => h.instruction_set(),
            FastNet::Seq(s) => s.instruction_set(),
            FastNet::Fusion(f) => f.instruction_set(),
        }
    }

    /// Softmax of the outputs of one fully real sample into `probs`.
    fn probabilities(&mut self, inputs: &[Input], probs: &mut Vec<f32>) {
        let out = self.forward(inputs[0], &inputs[1..], None);
        probs.clear();
        probs.extend_from_slice(out);
        let max = probs.iter().fold(f32::NEG_INFINITY, |m, &v| m.max(v));
        let mut sum = 0.0;
        for p in probs.iter_mut() {
            *p = (*p - max).exp();
            sum += *p;
        }
        probs.iter_mut().for_each(|p| *p /= sum);
    }
}

/// A fixed pseudo-random sample for each `(steps, channels)` input shape (signal first).
fn bench_inputs(shapes: &[(usize, usize)], samples: usize) -> Vec<Vec<f32>> {
    shapes.iter().map(|&(t, c)| (0..samples * t * c).map(|i| ((i * 7919) % 1000) as f32 / 500.0 - 1.0).collect()).collect()
}

fn inputs_of<'a>(data: &'a [Vec<f32>], shapes: &[(usize, usize)], sample: usize) -> Vec<Input<'a>> {
    data.iter().zip(shapes).map(|(d, &(t, c))| Input { x: &d[sample * t * c..(sample + 1) * t * c], steps: t, valid: t }).collect()
}

/// Median and p99 single-sample latency (µs) of the fast path on a fixed input of the given
/// shapes (signal, then streams), probabilities included, after `warmup` calls.
pub fn latency(fast: &mut FastNet, shapes: &[(usize, usize)], calls: usize, warmup: usize) -> Latency {
    let data = bench_inputs(shapes, 1);
    let inputs = inputs_of(&data, shapes, 0);
    let mut probs = Vec::new();
    time_calls(calls, warmup, || {
        fast.probabilities(&inputs, &mut probs);
        std::hint::black_box(&probs);
    })
}

/// Samples per second over batches of `batch` samples (best of `reps`), split over the rayon
/// pool's threads (one copy of the network per thread).
pub fn throughput(fast: &FastNet, shapes: &[(usize, usize)], batch: usize, reps: usize) -> f64 {
    use rayon::prelude::*;
    let data = bench_inputs(shapes, batch);
    let threads = rayon::current_num_threads().max(1);
    let per = batch.div_ceil(threads).max(1);
    let parts: Vec<std::ops::Range<usize>> = (0..batch).step_by(per).map(|a| a..(a + per).min(batch)).collect();
    let mut best = f64::INFINITY;
    for _ in 0..reps + 1 {
        let start = std::time::Instant::now();
        parts.par_iter().for_each_init(
            || (fast.clone(), Vec::new()),
            |(net, probs), range| {
                for i in range.clone() {
                    net.probabilities(&inputs_of(&data, shapes, i), probs);
                    std::hint::black_box(&probs);
                }
            },
        );
        best = best.min(start.elapsed().as_secs_f64());
    }
    batch as f64 / best
}

#[cfg(test)]
mod tests;
