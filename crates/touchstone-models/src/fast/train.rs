//! The fast training engine of HAPTR and HAPTR2: a training-mode forward pass that keeps what
//! the backward pass needs, the backward pass of every layer, and AdamW as burn runs it, on the
//! fast path's feature-major buffers (`[features][Tp]`, one time step per lane) and its kernels.
//!
//! burn's step spends most of its time outside arithmetic (per-op dispatch and allocation, a
//! Bernoulli draw per dropout element, a materialised `[T, T]` softmax per head). Here a step is
//! loops over preallocated buffers:
//! - products (forward, and the backward's `dx = Wᵀ dy`) are the fast path's register-tiled
//!   `matmul_t` on packed (and transposed) weights, repacked once per step; weight gradients
//!   are lane-wise dot products along the steps;
//! - attention never stores its `[T, T]` weights: the forward keeps each query's log-sum-exp
//!   and the backward recomputes the weights twice, once with 16 queries per register (for the
//!   query gradients) and once with 16 keys per register (key and value gradients), as
//!   FlashAttention's backward does;
//! - dropout masks are a hash of (step seed, site, sample, element), so the backward pass
//!   recomputes them instead of storing them, and a seed gives the same masks on any machine;
//! - BatchNorm (over the time steps before the classifier, and HAPTR2's per-modality squeeze)
//!   is the only coupling between samples: the batch runs in stages around it.
//!
//! Gradients equal burn's autodiff (tests: every parameter, padded and unpadded batches,
//! running statistics included).

use super::params::FlatParams;
use super::{exp, gelu, madd, resize, Packed, LANES, LN_EPS};
use crate::haptr::Classifier;
use crate::{ModelError, Result};

const BN_EPS: f32 = 1e-5;
const BN_MOMENTUM: f32 = 0.1;

/// Terms of the backward pass the mutation tests drop one at a time: a gradient test that still
/// passes without one of them would not be testing it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Term {
    LayerNormMean,
    LayerNormProjection,
    SoftmaxJacobian,
    BatchNormMean,
    GeluDensity,
    ModalitySoftmax,
}

mod mutation {
    use super::Term;
    #[cfg(test)]
    thread_local! {
        static DROPPED: std::cell::Cell<Option<Term>> = const { std::cell::Cell::new(None) };
    }
    #[cfg(test)]
    pub(super) fn set(t: Option<Term>) {
        DROPPED.with(|d| d.set(t));
    }
    /// 0 when the tests dropped `t`, else 1 (always 1 outside tests).
    #[inline(always)]
    pub(super) fn keep(t: Term) -> f32 {
        #[cfg(test)]
        if DROPPED.with(|d| d.get()) == Some(t) {
            return 0.0;
        }
        let _ = t;
        1.0
    }
}

/// A dropout mask that is a pure function of its element's index: `factor(i)` is 0 with
/// probability p and 1 / (1 − p) otherwise.
#[derive(Debug, Clone, Copy)]
struct Mask {
    seed: u32,
    threshold: u32,
    /// p in 1/65536ths, for [`Mask::lanes`].
    threshold16: u32,
    scale: f32,
    on: bool,
}

/// A 32-bit integer mixer (lowbias32, Wellons): consecutive inputs give unrelated outputs.
#[inline(always)]
fn mix(mut x: u32) -> u32 {
    x ^= x >> 16;
    x = x.wrapping_mul(0x21f0_aaad);
    x ^= x >> 15;
    x = x.wrapping_mul(0x735a_2d97);
    x ^= x >> 15;
    x
}

impl Mask {
    fn new(p: f32, step_seed: u64, site: u32, sample: u32) -> Mask {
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
    fn pair(&self, u: u32) -> (f32, f32) {
        let h = mix(self.seed ^ (u >> 1).wrapping_mul(0x9E37_79B9));
        let keep = |bits: u32| if bits >= self.threshold16 { self.scale } else { 0.0 };
        (keep(h & 0xFFFF), keep(h >> 16))
    }

    /// The factors of elements `u .. u + W` (`u` even) and which of them are kept, as bits: the
    /// same draws as `Mask::pair`, one hash per lane (each pair's hash twice) so that the
    /// lanes vectorise. W = 8 is the AVX2 kernels' width (only they instantiate it), where the
    /// draws and the bits are explicit intrinsics: LLVM turned the portable loop's bit packing
    /// into a chain of scalar inserts.
    #[inline(always)]
    fn lanes<const W: usize>(&self, u: u32) -> ([f32; W], u16) {
        #[cfg(target_arch = "x86_64")]
        if W == 8 {
            // SAFETY: W = 8 runs only in the AVX2 kernel set (see `train_kernel_set!`).
            let (f, bits) = unsafe { self.lanes_avx2(u) };
            let mut out = [0f32; W];
            out[..8].copy_from_slice(&f);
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
    fn factors_of_bits<const W: usize>(&self, bits: u16) -> [f32; W] {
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

    #[inline(always)]
    fn factor(&self, i: u32) -> f32 {
        if mix(self.seed ^ i.wrapping_mul(0x9E37_79B9)) >= self.threshold {
            self.scale
        } else {
            0.0
        }
    }
}

/// Tensor offsets of one encoder layer inside the flat parameter vector.
#[derive(Debug, Clone)]
struct LayerAt {
    q: (usize, usize),
    k: (usize, usize),
    v: (usize, usize),
    o: (usize, usize),
    ff1: (usize, usize),
    ff2: (usize, usize),
    n1: (usize, usize),
    n2: (usize, usize),
}

/// One squeezed modality of the MAL: its channels, conv weight and bias, BatchNorm γ, β, mean, var.
#[derive(Debug, Clone)]
struct SqueezeAt {
    channels: Vec<usize>,
    w: usize,
    b: usize,
    bn: [usize; 4],
}

#[derive(Debug, Clone)]
struct MalAt {
    squeeze: Vec<SqueezeAt>,
    q: (usize, usize),
    k: (usize, usize),
    v: (usize, usize),
    o: (usize, usize),
}

/// Where every tensor lives in the flat vector (offsets of weight and bias).
#[derive(Debug, Clone)]
struct At {
    proj: (usize, usize),
    proj_norm: (usize, usize),
    layers: Vec<LayerAt>,
    final_norm: (usize, usize),
    time_bn: [usize; 4],
    head: (usize, usize),
    mal: Option<MalAt>,
}

fn locate(p: &FlatParams, haptr2: bool, n_layers: usize, n_mod: usize) -> Result<At> {
    let body = if haptr2 { "Haptr2.body" } else { "Haptr" };
    let off = |path: String| p.slot(&path).map(|s| s.offset);
    let lin = |path: String| -> Result<(usize, usize)> { Ok((off(format!("{path}.weight"))?, off(format!("{path}.bias"))?)) };
    let norm = |path: String| -> Result<(usize, usize)> { Ok((off(format!("{path}.gamma"))?, off(format!("{path}.beta"))?)) };
    let bn = |path: String| -> Result<[usize; 4]> {
        Ok([off(format!("{path}.gamma"))?, off(format!("{path}.beta"))?, off(format!("{path}.running_mean"))?, off(format!("{path}.running_var"))?])
    };
    let layers = (0..n_layers)
        .map(|l| {
            let at = format!("{body}.encoder.layers.{l}");
            Ok(LayerAt {
                q: lin(format!("{at}.mha.query"))?,
                k: lin(format!("{at}.mha.key"))?,
                v: lin(format!("{at}.mha.value"))?,
                o: lin(format!("{at}.mha.output"))?,
                ff1: lin(format!("{at}.pwff.linear_inner"))?,
                ff2: lin(format!("{at}.pwff.linear_outer"))?,
                n1: norm(format!("{at}.norm_1"))?,
                n2: norm(format!("{at}.norm_2"))?,
            })
        })
        .collect::<Result<Vec<_>>>()?;
    let mal = if haptr2 {
        Some(MalAt {
            squeeze: (0..n_mod)
                .map(|k| {
                    let at = format!("Haptr2.attention.squeeze.{k}");
                    Ok(SqueezeAt {
                        channels: Vec::new(),
                        w: off(format!("{at}.conv.weight"))?,
                        b: off(format!("{at}.conv.bias"))?,
                        bn: bn(format!("{at}.norm"))?,
                    })
                })
                .collect::<Result<Vec<_>>>()?,
            q: lin("Haptr2.attention.query".into())?,
            k: lin("Haptr2.attention.key".into())?,
            v: lin("Haptr2.attention.value".into())?,
            o: lin("Haptr2.attention.output".into())?,
        })
    } else {
        None
    };
    Ok(At {
        proj: lin(format!("{body}.projection"))?,
        proj_norm: norm(format!("{body}.projection_norm"))?,
        layers,
        final_norm: norm(format!("{body}.final_norm"))?,
        time_bn: bn(format!("{body}.time_norm"))?,
        head: lin(format!("{body}.head"))?,
        mal,
    })
}

/// The sizes of the network.
#[derive(Debug, Clone, Copy)]
struct Dims {
    t: usize,
    tp: usize,
    c: usize,
    m: usize,
    d: usize,
    heads: usize,
    ff: usize,
    k: usize,
}

/// Packed weights of one layer for the forward products (and transposed for the backward).
#[derive(Debug, Clone)]
struct LayerPacks {
    qkv: Packed,
    out: Packed,
    ff1: Packed,
    ff2: Packed,
    qkv_t: Packed,
    out_t: Packed,
    ff1_t: Packed,
    ff2_t: Packed,
}

fn empty_pack() -> Packed {
    Packed { w: Vec::new(), b: Vec::new(), n_in: 0, n_out: 0 }
}

/// What one sample's forward pass keeps for its backward pass.
#[derive(Debug, Clone, Default)]
struct LayerCache {
    /// The layer's input `[d][Tp]`.
    x: Vec<f32>,
    qkv: Vec<f32>,
    ctx: Vec<f32>,
    /// Per head and query: the log-sum-exp of the scores `[heads][Tp]` (base 2).
    lse: Vec<f32>,
    /// The attention dropout's kept weights, a bit per query of each (head, block, key).
    drop: Vec<u16>,
    xhat1: Vec<f32>,
    rstd1: Vec<f32>,
    /// Output of the first norm, the feed-forward's input.
    x1: Vec<f32>,
    /// The feed-forward's pre-activation `[ff][Tp]`.
    u: Vec<f32>,
    xhat2: Vec<f32>,
    rstd2: Vec<f32>,
}

#[derive(Debug, Clone, Default)]
struct MalCache {
    /// Conv outputs `[M][Tp]` (before BatchNorm), then their normalised values.
    z: Vec<f32>,
    zhat: Vec<f32>,
    /// Squeezed, dropped-out modalities `[M][Tp]` (zero past T).
    sq: Vec<f32>,
    query: Vec<f32>,
    key: Vec<f32>,
    value: Vec<f32>,
    /// Softmax weights `[M][Tp]` and their dropped-out copy.
    w: Vec<f32>,
    wd: Vec<f32>,
    att: Vec<f32>,
}

#[derive(Debug, Clone, Default)]
struct SampleCache {
    valid: usize,
    /// Input rows `[C + M][Tp]`.
    input: Vec<f32>,
    xhat0: Vec<f32>,
    rstd0: Vec<f32>,
    layers: Vec<LayerCache>,
    /// The last layer's output, then the final norm's statistics and output.
    h: Vec<f32>,
    xhatf: Vec<f32>,
    rstdf: Vec<f32>,
    per_step: Vec<f32>,
    mal: MalCache,
}

/// Buffers of the backward pass, shared by the samples.
#[derive(Debug, Clone, Default)]
struct Work {
    dh: Vec<f32>,
    dx1: Vec<f32>,
    dff: Vec<f32>,
    dqkv: Vec<f32>,
    dctx: Vec<f32>,
    tmp: Vec<f32>,
    kv: Vec<f32>,
    din: Vec<f32>,
    mal: Vec<Vec<f32>>,
    /// The Modality Attention Layer's per-sample buffers (reused: no allocation per step).
    mal_scratch: MalScratch,
}

/// Buffers of [`mal_forward`] (`scores`) and [`mal_backward`] (the rest).
#[derive(Debug, Clone, Default)]
struct MalScratch {
    scores: Vec<f32>,
    datt: Vec<f32>,
    dvalue: Vec<f32>,
    dw: Vec<f32>,
    dquery: Vec<f32>,
    dkey: Vec<f32>,
    dsq: Vec<f32>,
}

/// Buffers of [`FastTrainer::head_and_loss`], reused from step to step.
#[derive(Debug, Clone, Default)]
struct HeadScratch {
    xhat: Vec<f32>,
    zd: Vec<f32>,
    rstd: Vec<f32>,
    dlogits: Vec<f32>,
    dz: Vec<f32>,
    masks: Vec<Mask>,
    /// The q, k, v biases side by side (`repack`).
    qkv_bias: Vec<f32>,
}

/// `v` as `n` zeros, keeping its allocation.
fn zeroed(v: &mut Vec<f32>, n: usize) -> &mut Vec<f32> {
    v.clear();
    v.resize(n, 0.0);
    v
}

/// A training step's inputs: `[B][T * C]` standardised samples, their real steps and labels.
pub struct StepBatch<'a> {
    pub x: &'a [f32],
    pub valid: &'a [usize],
    pub labels: &'a [usize],
}

/// What a step reports: the batch's mean loss and how many predictions were right.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepResult {
    pub loss: f64,
    pub correct: usize,
}

/// AdamW exactly as burn 0.22 runs it (β 0.9 / 0.999, ε 1e-5, decoupled decay, bias-corrected
/// moments; gradients clipped by each tensor's own L2 norm first).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AdamState {
    pub time: u32,
    pub m: Vec<f32>,
    pub v: Vec<f32>,
}

/// HAPTR or HAPTR2 being trained on the CPU.
#[derive(Debug, Clone)]
pub struct FastTrainer {
    dims: Dims,
    dropout: f32,
    pub params: FlatParams,
    pub grads: Vec<f32>,
    at: At,
    positions: Vec<f32>,
    proj: Packed,
    proj_t: Packed,
    packs: Vec<LayerPacks>,
    caches: Vec<SampleCache>,
    work: Work,
    pub adam: AdamState,
    /// Per-batch buffers of the time BatchNorm and the classifier.
    batch_bn: Vec<f32>,
    /// 1/σ of each squeezed modality in this batch (HAPTR2).
    mal_rstd: Vec<f32>,
    head: HeadScratch,
    kernels: TrainKernels,
}

impl FastTrainer {
    /// The engine for a HAPTR / HAPTR2 network (its weights are read from `net`); other models
    /// have none yet (an error naming it).
    pub fn new(net: &Classifier, dropout: f64) -> Result<FastTrainer> {
        let (body, mal) = match net {
            Classifier::Haptr(h) => (h, None),
            Classifier::Haptr2(h) => (&h.body, Some(&h.attention)),
            _ => return Err(ModelError::Invalid("the fast training engine covers HAPTR and HAPTR2 only".into())),
        };
        let params = FlatParams::of(net);
        let d = body.d_model;
        let [t] = body.time_norm.gamma.val().dims();
        let n_layers = body.encoder.layers.len();
        let heads = body.encoder.layers.first().map(|l| l.mha.n_heads).ok_or_else(|| ModelError::Invalid("HAPTR without layers".into()))?;
        if !matches!(d / heads, 1 | 2 | 4 | 8 | 16) || d % heads != 0 {
            return Err(ModelError::Invalid(format!("head size {} is not 1, 2, 4, 8 or 16", d / heads)));
        }
        let ff = body.encoder.layers[0].pwff.linear_inner.weight.val().dims()[1];
        let [f_in, _] = body.projection.weight.val().dims();
        let m = mal.map_or(0, |a| a.squeeze.len());
        let k = body.head.weight.val().dims()[1];
        let mut at = locate(&params, mal.is_some(), n_layers, m)?;
        if let (Some(a), Some(mal_at)) = (mal, at.mal.as_mut()) {
            for (s, sq) in a.squeeze.iter().zip(mal_at.squeeze.iter_mut()) {
                sq.channels = s.channels.clone();
            }
        }
        let tp = t.div_ceil(LANES) * LANES;
        let mut positions = vec![0f32; d * tp];
        for step in 0..t {
            for f in 0..d {
                positions[f * tp + step] = body.positions[step * d + f];
            }
        }
        let n = params.values.len();
        let packs = (0..n_layers)
            .map(|_| LayerPacks {
                qkv: empty_pack(),
                out: empty_pack(),
                ff1: empty_pack(),
                ff2: empty_pack(),
                qkv_t: empty_pack(),
                out_t: empty_pack(),
                ff1_t: empty_pack(),
                ff2_t: empty_pack(),
            })
            .collect();
        let mut tr = FastTrainer {
            dims: Dims { t, tp, c: f_in - m, m, d, heads, ff, k },
            dropout: dropout as f32,
            params,
            grads: vec![0.0; n],
            at,
            positions,
            proj: empty_pack(),
            proj_t: empty_pack(),
            packs,
            caches: Vec::new(),
            work: Work::default(),
            adam: AdamState { time: 0, m: vec![0.0; n], v: vec![0.0; n] },
            batch_bn: Vec::new(),
            mal_rstd: Vec::new(),
            head: HeadScratch::default(),
            kernels: TrainKernels::for_this_cpu(),
        };
        tr.repack();
        Ok(tr)
    }

    /// The weights back in a burn network of the same architecture.
    pub fn write_into(&self, net: Classifier) -> Classifier {
        self.params.write_into(net)
    }

    /// Which kernel set runs the step here.
    pub fn instruction_set(&self) -> &'static str {
        self.kernels.name
    }

    fn repack(&mut self) {
        let p = &self.params.values;
        let Dims { d, ff, c, m, .. } = self.dims;
        let f_in = c + m;
        let (pw, pb) = self.at.proj;
        self.proj.fill(f_in, d, |i, o| p[pw + i * d + o], Some(&p[pb..pb + d]));
        self.proj_t.fill(d, f_in, |i, o| p[pw + o * d + i], None);
        let bias = &mut self.head.qkv_bias;
        for (la, pk) in self.at.layers.iter().zip(self.packs.iter_mut()) {
            bias.clear();
            bias.extend([la.q.1, la.k.1, la.v.1].iter().flat_map(|&b| p[b..b + d].iter().copied()));
            let qkv_w = |i: usize, o: usize| {
                let (w, oo) = match o / d {
                    0 => (la.q.0, o),
                    1 => (la.k.0, o - d),
                    _ => (la.v.0, o - 2 * d),
                };
                p[w + i * d + oo]
            };
            pk.qkv.fill(d, 3 * d, qkv_w, Some(bias));
            pk.qkv_t.fill(3 * d, d, |i, o| qkv_w(o, i), None);
            pk.out.fill(d, d, |i, o| p[la.o.0 + i * d + o], Some(&p[la.o.1..la.o.1 + d]));
            pk.out_t.fill(d, d, |i, o| p[la.o.0 + o * d + i], None);
            pk.ff1.fill(d, ff, |i, o| p[la.ff1.0 + i * ff + o], Some(&p[la.ff1.1..la.ff1.1 + ff]));
            pk.ff1_t.fill(ff, d, |i, o| p[la.ff1.0 + o * ff + i], None);
            pk.ff2.fill(ff, d, |i, o| p[la.ff2.0 + i * d + o], Some(&p[la.ff2.1..la.ff2.1 + d]));
            pk.ff2_t.fill(d, ff, |i, o| p[la.ff2.0 + o * d + i], None);
        }
    }

    /// Forward and backward on one batch: gradients in `self.grads` (overwritten), BatchNorm
    /// running statistics updated, and the loss. `class_weights`: one weight per class (the
    /// weighted mean cross-entropy), or none. `step_seed` draws the dropout masks.
    pub fn forward_backward(&mut self, batch: &StepBatch, class_weights: Option<&[f32]>, step_seed: u64) -> Result<StepResult> {
        let Dims { t, c, .. } = self.dims;
        let b = batch.labels.len();
        if b < 2 || batch.x.len() != b * t * c || batch.valid.len() != b {
            return Err(ModelError::Invalid(format!("a training batch of {b} samples of {t} × {c} (at least 2)")));
        }
        if let Some(&bad) = batch.labels.iter().find(|&&l| l >= self.dims.k) {
            return Err(ModelError::Invalid(format!("label {bad} of {} classes", self.dims.k)));
        }
        self.grads.iter_mut().for_each(|g| *g = 0.0);
        if self.caches.len() < b {
            self.caches.resize_with(b, SampleCache::default);
        }
        let kern = self.kernels;
        let masks = Masks { p: self.dropout, seed: step_seed };
        // ---- HAPTR2: the squeeze convolutions, then their BatchNorm over batch and steps ----
        if let Some(mal) = &self.at.mal {
            for (s, cache) in self.caches[..b].iter_mut().enumerate() {
                let valid = batch.valid[s].clamp(1, t);
                cache.valid = valid;
                load_input(cache, &batch.x[s * t * c..(s + 1) * t * c], &self.dims);
                mal_squeeze(mal, &self.params.values, cache, &self.dims);
            }
            mal_batch_norm(mal, &mut self.params.values, &mut self.caches[..b], &mut self.mal_rstd, &self.dims);
        }
        // ---- Every sample's forward pass up to its per-step means ----
        for (s, cache) in self.caches[..b].iter_mut().enumerate() {
            if self.at.mal.is_none() {
                cache.valid = batch.valid[s].clamp(1, t);
                load_input(cache, &batch.x[s * t * c..(s + 1) * t * c], &self.dims);
            }
            let net =
                NetRef { dims: &self.dims, at: &self.at, p: &self.params.values, positions: &self.positions, proj: &self.proj, packs: &self.packs };
            // SAFETY: `kernels` was chosen for this CPU's features.
            unsafe { forward_sample(&kern, &net, cache, &masks, s as u32, &mut self.work) };
        }
        // ---- BatchNorm over the steps, dropout, classifier, loss; their backward ----
        let result = self.head_and_loss(b, batch.labels, class_weights, &masks);
        // ---- Every sample's backward pass ----
        for (s, cache) in self.caches[..b].iter_mut().enumerate() {
            let net =
                NetRef { dims: &self.dims, at: &self.at, p: &self.params.values, positions: &self.positions, proj: &self.proj, packs: &self.packs };
            let dper = &self.batch_bn[s * t..(s + 1) * t];
            // SAFETY: as above.
            unsafe { backward_sample(&kern, &net, cache, dper, &masks, s as u32, &mut self.work, &mut self.grads, &self.proj_t) };
        }
        if let Some(mal) = &self.at.mal {
            mal_batch_norm_backward(mal, &self.params.values, &self.caches[..b], &self.mal_rstd, &self.work, &mut self.grads, &self.dims);
        }
        Ok(result)
    }

    /// The batch part: time BatchNorm (training statistics, running ones updated), dropout,
    /// the linear classifier and the weighted cross-entropy; leaves d loss / d per-step mean
    /// `[B][T]` in `batch_bn`.
    fn head_and_loss(&mut self, b: usize, labels: &[usize], class_weights: Option<&[f32]>, masks: &Masks) -> StepResult {
        let Dims { t, k, .. } = self.dims;
        let [g, beta, rm, rv] = self.at.time_bn;
        let (hw, hb) = self.at.head;
        let p = &mut self.params.values;
        let h = &mut self.head;
        let xhat = zeroed(&mut h.xhat, b * t);
        let zd = zeroed(&mut h.zd, b * t);
        let rstd = zeroed(&mut h.rstd, t);
        for step in 0..t {
            let mean = (0..b).map(|s| self.caches[s].per_step[step]).sum::<f32>() / b as f32;
            let var = (0..b).map(|s| (self.caches[s].per_step[step] - mean).powi(2)).sum::<f32>() / b as f32;
            rstd[step] = 1.0 / (var + BN_EPS).sqrt();
            p[rm + step] = p[rm + step] * (1.0 - BN_MOMENTUM) + mean * BN_MOMENTUM;
            p[rv + step] = p[rv + step] * (1.0 - BN_MOMENTUM) + var * BN_MOMENTUM;
            for s in 0..b {
                xhat[s * t + step] = (self.caches[s].per_step[step] - mean) * rstd[step];
            }
        }
        let masks_s = &mut h.masks;
        masks_s.clear();
        for s in 0..b {
            let mask = masks.site(SITE_HEAD, s as u32);
            for step in 0..t {
                let z = xhat[s * t + step] * p[g + step] + p[beta + step];
                zd[s * t + step] = if mask.on { z * mask.factor(step as u32) } else { z };
            }
            masks_s.push(mask);
        }
        // Logits, softmax, loss and d loss / d logits.
        let total_w: f32 = labels.iter().map(|&y| class_weights.map_or(1.0, |w| w[y])).sum();
        let dlogits = zeroed(&mut h.dlogits, b * k);
        let (mut loss, mut correct) = (0f64, 0usize);
        for s in 0..b {
            let row = &mut dlogits[s * k..(s + 1) * k];
            row.copy_from_slice(&p[hb..hb + k]);
            for step in 0..t {
                let z = zd[s * t + step];
                for (o, r) in row.iter_mut().enumerate() {
                    *r += z * p[hw + step * k + o];
                }
            }
            let y = labels[s];
            let arg = row.iter().enumerate().fold(0, |best, (i, &v)| if v > row[best] { i } else { best });
            correct += (arg == y) as usize;
            let max = row.iter().fold(f32::NEG_INFINITY, |a, &v| a.max(v));
            let sum: f32 = row.iter().map(|v| (v - max).exp()).sum();
            let w = class_weights.map_or(1.0, |w| w[y]);
            loss += (w * (max + sum.ln() - row[y])) as f64;
            for (o, r) in row.iter_mut().enumerate() {
                let prob = (*r - max).exp() / sum;
                *r = w * (prob - if o == y { 1.0 } else { 0.0 }) / total_w;
            }
        }
        // Backward: classifier, dropout, BatchNorm.
        let grads = &mut self.grads;
        let dz = zeroed(&mut h.dz, b * t);
        for s in 0..b {
            let row = &dlogits[s * k..(s + 1) * k];
            for (o, &dl) in row.iter().enumerate() {
                grads[hb + o] += dl;
            }
            for step in 0..t {
                let z = zd[s * t + step];
                let mut acc = 0f32;
                for (o, &dl) in row.iter().enumerate() {
                    grads[hw + step * k + o] += z * dl;
                    acc += p[hw + step * k + o] * dl;
                }
                dz[s * t + step] = if masks_s[s].on { acc * masks_s[s].factor(step as u32) } else { acc };
            }
        }
        resize(&mut self.batch_bn, b * t);
        for step in 0..t {
            let (mut sum_dy, mut sum_dyx) = (0f32, 0f32);
            for s in 0..b {
                let dy = dz[s * t + step];
                sum_dy += dy;
                sum_dyx += dy * xhat[s * t + step];
            }
            grads[g + step] += sum_dyx;
            grads[beta + step] += sum_dy;
            let (m1, m2) = (sum_dy * p[g + step] / b as f32 * mutation::keep(Term::BatchNormMean), sum_dyx * p[g + step] / b as f32);
            for s in 0..b {
                let valid = self.caches[s].valid;
                let dxh = dz[s * t + step] * p[g + step];
                // Padded steps were filled with 0 after the mean: no gradient flows back there.
                self.batch_bn[s * t + step] = if step < valid { rstd[step] * (dxh - m1 - xhat[s * t + step] * m2) } else { 0.0 };
            }
        }
        StepResult { loss: loss / total_w as f64, correct }
    }

    /// Clips each tensor's gradient to `clip` (L2), then one AdamW step at `lr`; repacks.
    pub fn adamw_step(&mut self, lr: f64, weight_decay: f64, clip: Option<f32>) {
        const B1: f32 = 0.9;
        const B2: f32 = 0.999;
        const EPS: f32 = 1e-5;
        self.adam.time += 1;
        let time = self.adam.time as i32;
        let (c1, c2) = (1.0 - B1.powi(time), 1.0 - B2.powi(time));
        let decay = (1.0 - lr * weight_decay) as f32;
        let lr = lr as f32;
        for slot in self.params.slots.iter().filter(|s| s.trainable) {
            let r = slot.offset..slot.offset + slot.len;
            let g = &mut self.grads[r.clone()];
            if let Some(max) = clip {
                let norm = g.iter().map(|v| v * v).sum::<f32>().sqrt();
                let coef = (max / (norm + f32::MIN_POSITIVE)).min(1.0);
                g.iter_mut().for_each(|v| *v *= coef);
            }
            let (w, m, v) = (&mut self.params.values[r.clone()], &mut self.adam.m[r.clone()], &mut self.adam.v[r]);
            for i in 0..g.len() {
                m[i] = m[i] * B1 + g[i] * (1.0 - B1);
                v[i] = v[i] * B2 + g[i] * g[i] * (1.0 - B2);
                let delta = (m[i] / c1) / ((v[i] / c2).sqrt() + EPS);
                w[i] = w[i] * decay - delta * lr;
            }
        }
        self.repack();
    }
}

/// Training throughput (samples/s) of the fast engine on `cfg` at `batch`: forward, loss,
/// backward and an AdamW step with dropout on, median over `steps` steps after two warm-up
/// steps; `None` for a model the engine does not cover.
pub fn step_throughput(cfg: &crate::registry::ModelConfig, batch: usize, steps: usize, seed: u64) -> Option<f64> {
    let crate::registry::ModelConfig::Haptr(h) = cfg else { return None };
    let device = burn::tensor::Device::flex();
    let net = {
        let _turn = crate::train::training_turn();
        device.seed(seed);
        cfg.init(&device)
    };
    let mut tr = FastTrainer::new(&net, h.dropout).ok()?;
    let (t, c, k) = (cfg.seq_len(), cfg.n_channels(), cfg.n_classes());
    let x: Vec<f32> = (0..batch * t * c).map(|i| ((i as u32).wrapping_mul(2_654_435_761) >> 8) as f32 / 16_777_216.0 * 3.4 - 1.7).collect();
    let valid = vec![t; batch];
    let labels: Vec<usize> = (0..batch).map(|i| i % k).collect();
    let mut times = Vec::with_capacity(steps);
    for i in 0..steps + 2 {
        let t0 = std::time::Instant::now();
        tr.forward_backward(&StepBatch { x: &x, valid: &valid, labels: &labels }, None, i as u64).ok()?;
        tr.adamw_step(1e-3, 1e-3, Some(1.0));
        if i >= 2 {
            times.push(t0.elapsed().as_secs_f64());
        }
    }
    let (median, _) = touchstone_data::metrics::median_p99(&mut times);
    Some(batch as f64 / median)
}

/// The weights one sample's passes read.
struct NetRef<'a> {
    dims: &'a Dims,
    at: &'a At,
    p: &'a [f32],
    positions: &'a [f32],
    proj: &'a Packed,
    packs: &'a [LayerPacks],
}

/// Dropout sites: every layer that drops draws its own mask.
const SITE_HEAD: u32 = 1;
const SITE_MAL_WEIGHTS: u32 = 2;
const SITE_SQUEEZE: u32 = 100;
const SITE_LAYER: u32 = 1000;

#[derive(Debug, Clone, Copy)]
struct Masks {
    p: f32,
    seed: u64,
}

impl Masks {
    fn site(&self, site: u32, sample: u32) -> Mask {
        Mask::new(self.p, self.seed, site, sample)
    }
}

fn load_input(cache: &mut SampleCache, x: &[f32], d: &Dims) {
    let Dims { t, tp, c, m, .. } = *d;
    resize(&mut cache.input, (c + m) * tp);
    cache.input.iter_mut().for_each(|v| *v = 0.0);
    for step in 0..t {
        for f in 0..c {
            cache.input[f * tp + step] = x[step * c + f];
        }
    }
}

/// HAPTR2's squeeze convolutions of one sample: `z` `[M][Tp]` (zero past T).
fn mal_squeeze(mal: &MalAt, p: &[f32], cache: &mut SampleCache, d: &Dims) {
    let Dims { t, tp, .. } = *d;
    let mm = mal.squeeze.len();
    resize(&mut cache.mal.z, mm * tp);
    for (k, sq) in mal.squeeze.iter().enumerate() {
        for step in 0..tp {
            cache.mal.z[k * tp + step] = if step < t {
                sq.channels.iter().enumerate().fold(p[sq.b], |a, (j, &ch)| a + p[sq.w + j] * cache.input[ch * tp + step])
            } else {
                0.0
            };
        }
    }
}

/// BatchNorm of each squeezed modality over the batch and all T steps (training statistics;
/// running ones updated): `zhat` per sample, each modality's 1/σ in `rstd`.
fn mal_batch_norm(mal: &MalAt, p: &mut [f32], caches: &mut [SampleCache], rstd: &mut Vec<f32>, d: &Dims) {
    let Dims { t, tp, m, .. } = *d;
    let n = (caches.len() * t) as f32;
    rstd.clear();
    for c in caches.iter_mut() {
        resize(&mut c.mal.zhat, m * tp);
    }
    for (k, sq) in mal.squeeze.iter().enumerate() {
        let mean = caches.iter().map(|c| c.mal.z[k * tp..k * tp + t].iter().sum::<f32>()).sum::<f32>() / n;
        let var = caches.iter().map(|c| c.mal.z[k * tp..k * tp + t].iter().map(|z| (z - mean).powi(2)).sum::<f32>()).sum::<f32>() / n;
        let r = 1.0 / (var + BN_EPS).sqrt();
        let [_, _, rm, rv] = sq.bn;
        p[rm] = p[rm] * (1.0 - BN_MOMENTUM) + mean * BN_MOMENTUM;
        p[rv] = p[rv] * (1.0 - BN_MOMENTUM) + var * BN_MOMENTUM;
        for c in caches.iter_mut() {
            for step in 0..tp {
                c.mal.zhat[k * tp + step] = if step < t { (c.mal.z[k * tp + step] - mean) * r } else { 0.0 };
            }
        }
        rstd.push(r);
    }
}

/// The per-modality BatchNorm's backward (from the gradient w.r.t. its output, in
/// `work.mal[s]`), then the squeeze convolutions' weight gradients.
fn mal_batch_norm_backward(mal: &MalAt, p: &[f32], caches: &[SampleCache], rstd: &[f32], work: &Work, grads: &mut [f32], d: &Dims) {
    let Dims { t, tp, .. } = *d;
    let n = (caches.len() * t) as f32;
    for (k, sq) in mal.squeeze.iter().enumerate() {
        let [g, beta, _, _] = sq.bn;
        let (mut sum_dy, mut sum_dyx) = (0f32, 0f32);
        for (s, c) in caches.iter().enumerate() {
            for step in 0..t {
                let dy = work.mal[s][k * tp + step];
                sum_dy += dy;
                sum_dyx += dy * c.mal.zhat[k * tp + step];
            }
        }
        grads[g] += sum_dyx;
        grads[beta] += sum_dy;
        let (m1, m2) = (sum_dy * p[g] / n, sum_dyx * p[g] / n);
        for (s, c) in caches.iter().enumerate() {
            for step in 0..t {
                let dz = rstd[k] * (work.mal[s][k * tp + step] * p[g] - m1 - c.mal.zhat[k * tp + step] * m2);
                grads[sq.b] += dz;
                for (j, &ch) in sq.channels.iter().enumerate() {
                    grads[sq.w + j] += dz * c.input[ch * tp + step];
                }
            }
        }
    }
}

// ---- Per-sample passes, compiled once per instruction set ----

/// The heavy loops of a training step, each compiled for one instruction set. Separate
/// functions, as the inference kernels are: inlined into one large pass they were scheduled
/// badly (spills), up to 3× slower.
#[derive(Clone, Copy)]
struct TrainKernels {
    name: &'static str,
    matmul: unsafe fn(&[f32], &Packed, &mut [f32], usize),
    #[allow(clippy::type_complexity)]
    attn_fwd: unsafe fn(&[f32], &mut [f32], &mut [f32], &mut Vec<u16>, &mut Work, usize, usize, usize, usize, usize, f32, &Mask),
    #[allow(clippy::type_complexity)]
    attn_bwd: unsafe fn(&[f32], &[f32], &[f32], &[f32], &[u16], &mut [f32], &mut Vec<f32>, usize, usize, usize, usize, usize, f32, &Mask),
    ln_fwd: unsafe fn(&mut [f32], &mut Vec<f32>, &mut Vec<f32>, &[f32], &[f32], usize, usize),
    #[allow(clippy::type_complexity)]
    ln_bwd: unsafe fn(&mut [f32], &[f32], &[f32], &[f32], &mut [f32], &mut [f32], usize, usize, usize),
    #[allow(clippy::type_complexity)]
    outer: unsafe fn(&[f32], &[f32], usize, usize, usize, usize, &mut [f32], &mut [f32]),
    /// `g = gelu(u)`, then masked.
    gelu_fwd: unsafe fn(&[f32], &mut [f32], &Mask),
    /// `g *= mask · gelu'(u)`.
    gelu_bwd: unsafe fn(&[f32], &mut [f32], &Mask),
    /// `y *= mask` (dropout, forward and backward).
    mask: unsafe fn(&mut [f32], &Mask),
}

impl std::fmt::Debug for TrainKernels {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name)
    }
}

macro_rules! train_kernel_set {
    ($module:ident, $name:literal, $fma:literal, $width:literal, $inference:path $(, $features:literal)?) => {
        mod $module {
            #![allow(clippy::too_many_arguments)]
            use super::{Mask, TrainKernels, Work};
            $(#[target_feature(enable = $features)])?
            unsafe fn attn_fwd(qkv: &[f32], ctx: &mut [f32], lse: &mut [f32], drop: &mut Vec<u16>, work: &mut Work, t: usize, tp: usize, d: usize, heads: usize, valid: usize, scale: f32, mask: &Mask) {
                super::attention_forward::<$fma, $width>(qkv, ctx, lse, drop, work, t, tp, d, heads, valid, scale, mask)
            }
            $(#[target_feature(enable = $features)])?
            unsafe fn attn_bwd(qkv: &[f32], ctx: &[f32], dctx: &[f32], lse: &[f32], drop: &[u16], dqkv: &mut [f32], kv: &mut Vec<f32>, t: usize, tp: usize, d: usize, heads: usize, valid: usize, scale: f32, mask: &Mask) {
                super::attention_backward::<$fma, $width>(qkv, ctx, dctx, lse, drop, dqkv, kv, t, tp, d, heads, valid, scale, mask)
            }
            $(#[target_feature(enable = $features)])?
            unsafe fn ln_fwd(h: &mut [f32], xhat: &mut Vec<f32>, rstd: &mut Vec<f32>, g: &[f32], b: &[f32], d: usize, tp: usize) {
                super::ln_forward::<$fma>(h, xhat, rstd, g, b, d, tp)
            }
            $(#[target_feature(enable = $features)])?
            unsafe fn ln_bwd(dy: &mut [f32], xhat: &[f32], rstd: &[f32], g: &[f32], dg: &mut [f32], db: &mut [f32], d: usize, tp: usize, tv: usize) {
                super::ln_backward::<$fma>(dy, xhat, rstd, g, dg, db, d, tp, tv)
            }
            $(#[target_feature(enable = $features)])?
            unsafe fn outer(x: &[f32], dy: &[f32], n_in: usize, n_out: usize, tp: usize, tv: usize, gw: &mut [f32], gb: &mut [f32]) {
                super::outer_acc::<$fma, $width>(x, dy, n_in, n_out, tp, tv, gw, gb)
            }
            $(#[target_feature(enable = $features)])?
            unsafe fn gelu_fwd(u: &[f32], g: &mut [f32], mask: &Mask) {
                for (g, &u) in g.iter_mut().zip(u) {
                    *g = crate::fast::gelu::<$fma>(u);
                }
                super::apply_mask(g, mask);
            }
            $(#[target_feature(enable = $features)])?
            unsafe fn gelu_bwd(u: &[f32], g: &mut [f32], mask: &Mask) {
                if mask.on {
                    for (i, (g, &u)) in g.iter_mut().zip(u).enumerate() {
                        *g *= mask.factor(i as u32) * super::gelu_grad::<$fma>(u);
                    }
                } else {
                    for (g, &u) in g.iter_mut().zip(u) {
                        *g *= super::gelu_grad::<$fma>(u);
                    }
                }
            }
            $(#[target_feature(enable = $features)])?
            unsafe fn mask(y: &mut [f32], m: &Mask) {
                super::apply_mask(y, m)
            }
            pub const SET: TrainKernels =
                TrainKernels { name: $name, matmul: $inference.matmul, attn_fwd, attn_bwd, ln_fwd, ln_bwd, outer, gelu_fwd, gelu_bwd, mask };
        }
    };
}

#[cfg(target_arch = "x86_64")]
train_kernel_set!(avx512, "avx512", true, 16, crate::fast::avx512::SET, "avx512f,avx2,fma");
#[cfg(target_arch = "x86_64")]
train_kernel_set!(avx2, "avx2", true, 8, crate::fast::avx2::SET, "avx2,fma");
train_kernel_set!(portable, "portable", false, 16, crate::fast::portable::SET);

impl TrainKernels {
    fn for_this_cpu() -> TrainKernels {
        match super::Kernels::for_this_cpu().name {
            #[cfg(target_arch = "x86_64")]
            "avx512" => avx512::SET,
            #[cfg(target_arch = "x86_64")]
            "avx2" => avx2::SET,
            _ => portable::SET,
        }
    }
}

/// The 16 lanes of `s` from `at` (one bounds check for the lot, so the loops vectorise).
#[inline(always)]
fn lanes(s: &[f32], at: usize) -> &[f32; LANES] {
    s[at..at + LANES].try_into().expect("16 lanes")
}

#[inline(always)]
fn lanes_mut(s: &mut [f32], at: usize) -> &mut [f32; LANES] {
    lanes_w_mut::<LANES>(s, at)
}

/// `W` lanes of `s` from `at`: the attention kernels run 8 steps to a block on AVX2 (one
/// register; 16 would need twice the 16 registers it has) and 16 elsewhere.
#[inline(always)]
fn lanes_w<const W: usize>(s: &[f32], at: usize) -> &[f32; W] {
    s[at..at + W].try_into().expect("W lanes")
}

#[inline(always)]
fn lanes_w_mut<const W: usize>(s: &mut [f32], at: usize) -> &mut [f32; W] {
    (&mut s[at..at + W]).try_into().expect("W lanes")
}

/// d/dx GELU(x) = Φ(x) + x φ(x), with Φ from the same erf approximation as [`gelu`].
#[inline(always)]
fn gelu_grad<const FMA: bool>(x: f32) -> f32 {
    let half_q = 0.5 / super::erfc_denominator::<FMA>(x.abs());
    let cdf = if x > 0.0 { 1.0 - half_q } else { half_q };
    madd::<FMA>(x * 0.398_942_3 * mutation::keep(Term::GeluDensity), exp::<FMA>(-0.5 * x * x), cdf)
}

/// LayerNorm over the features of every step, in place: `h` ← γ x̂ + β, keeping x̂ and 1/σ.
#[inline(always)]
fn ln_forward<const FMA: bool>(h: &mut [f32], xhat: &mut Vec<f32>, rstd: &mut Vec<f32>, g: &[f32], b: &[f32], d: usize, tp: usize) {
    resize(xhat, d * tp);
    resize(rstd, tp);
    let inv_d = 1.0 / d as f32;
    for t0 in (0..tp).step_by(LANES) {
        let mut mean = [0f32; LANES];
        for f in 0..d {
            let v = lanes(h, f * tp + t0);
            for l in 0..LANES {
                mean[l] += v[l];
            }
        }
        for v in mean.iter_mut() {
            *v *= inv_d;
        }
        let mut var = [0f32; LANES];
        for f in 0..d {
            let v = lanes(h, f * tp + t0);
            for l in 0..LANES {
                let c = v[l] - mean[l];
                var[l] = madd::<FMA>(c, c, var[l]);
            }
        }
        let mut inv = [0f32; LANES];
        for l in 0..LANES {
            inv[l] = 1.0 / (var[l] * inv_d + LN_EPS).sqrt();
        }
        lanes_mut(rstd, t0).copy_from_slice(&inv);
        for f in 0..d {
            let (gf, bf) = (g[f], b[f]);
            let xh = lanes_mut(xhat, f * tp + t0);
            let v = lanes_mut(h, f * tp + t0);
            for l in 0..LANES {
                let x = (v[l] - mean[l]) * inv[l];
                xh[l] = x;
                v[l] = madd::<FMA>(x, gf, bf);
            }
        }
    }
}

/// LayerNorm's backward in place: `dy` ← dx = (1/σ)(ĝ − mean(ĝ) − x̂ mean(ĝ x̂)), ĝ = γ dy;
/// dγ += Σ dy x̂ and dβ += Σ dy over the first `tv` steps.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn ln_backward<const FMA: bool>(
    dy: &mut [f32],
    xhat: &[f32],
    rstd: &[f32],
    g: &[f32],
    dg: &mut [f32],
    db: &mut [f32],
    d: usize,
    tp: usize,
    tv: usize,
) {
    let (k1, k2) = (mutation::keep(Term::LayerNormMean), mutation::keep(Term::LayerNormProjection));
    let inv_d = 1.0 / d as f32;
    for t0 in (0..tv).step_by(LANES) {
        let (mut m1, mut m2) = ([0f32; LANES], [0f32; LANES]);
        for f in 0..d {
            let (y, xh, gf) = (lanes(dy, f * tp + t0), lanes(xhat, f * tp + t0), g[f]);
            let (mut sg, mut sb) = ([0f32; LANES], [0f32; LANES]);
            for l in 0..LANES {
                let gy = y[l] * gf;
                m1[l] += gy;
                m2[l] = madd::<FMA>(gy, xh[l], m2[l]);
                sg[l] = y[l] * xh[l];
                sb[l] = y[l];
            }
            dg[f] += sg.iter().sum::<f32>();
            db[f] += sb.iter().sum::<f32>();
        }
        for l in 0..LANES {
            m1[l] *= inv_d * k1;
            m2[l] *= inv_d * k2;
        }
        let r = *lanes(rstd, t0);
        for f in 0..d {
            let (xh, gf) = (*lanes(xhat, f * tp + t0), g[f]);
            let y = lanes_mut(dy, f * tp + t0);
            for l in 0..LANES {
                y[l] = r[l] * (y[l] * gf - m1[l] - xh[l] * m2[l]);
            }
        }
    }
}

/// Weight and bias gradients of a dense layer on feature-major buffers: `gw[i][o] += Σ_t
/// x[i][t] dy[o][t]`, `gb[o] += Σ_t dy[o][t]`, over the first `tv` steps (`dy` is zero past
/// the real steps).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn outer_acc<const FMA: bool, const W: usize>(
    x: &[f32],
    dy: &[f32],
    n_in: usize,
    n_out: usize,
    tp: usize,
    tv: usize,
    gw: &mut [f32],
    gb: &mut [f32],
) {
    for o in 0..n_out {
        let mut acc = [0f32; LANES];
        for t0 in (0..tv).step_by(LANES) {
            for l in 0..LANES {
                acc[l] += dy[o * tp + t0 + l];
            }
        }
        gb[o] += acc.iter().sum::<f32>();
    }
    #[cfg(target_arch = "x86_64")]
    if W == 8 {
        // SAFETY: W = 8 runs only in the AVX2 kernel set (see `train_kernel_set!`).
        unsafe { outer_avx2(x, dy, n_in, n_out, tp, tv, gw) };
        return;
    }
    let mut i = 0;
    while i < n_in {
        let two_i = i + 1 < n_in;
        let mut o = 0;
        while o < n_out {
            let two_o = o + 1 < n_out;
            let mut acc = [[0f32; LANES]; 4];
            for t0 in (0..tv).step_by(LANES) {
                let x0 = lanes(x, i * tp + t0);
                let x1 = if two_i { lanes(x, (i + 1) * tp + t0) } else { x0 };
                let d0 = lanes(dy, o * tp + t0);
                let d1 = if two_o { lanes(dy, (o + 1) * tp + t0) } else { d0 };
                fma_lanes::<FMA, LANES>(&mut acc[0], x0, d0);
                fma_lanes::<FMA, LANES>(&mut acc[1], x0, d1);
                fma_lanes::<FMA, LANES>(&mut acc[2], x1, d0);
                fma_lanes::<FMA, LANES>(&mut acc[3], x1, d1);
            }
            gw[i * n_out + o] += acc[0].iter().sum::<f32>();
            if two_o {
                gw[i * n_out + o + 1] += acc[1].iter().sum::<f32>();
            }
            if two_i {
                gw[(i + 1) * n_out + o] += acc[2].iter().sum::<f32>();
                if two_o {
                    gw[(i + 1) * n_out + o + 1] += acc[3].iter().sum::<f32>();
                }
            }
            o += 2;
        }
        i += 2;
    }
}

/// [`outer_acc`]'s weight gradients on AVX2: tiles of 2 inputs × 4 outputs, 8 steps per
/// register, so eight accumulators and six loads feed eight multiply-adds (the FMA ports set
/// the pace). Written with intrinsics: LLVM vectorised the portable form of this tile across
/// the accumulators, with shuffles in the inner loop. Rows past the end repeat the last one
/// and are not written back.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn outer_avx2(x: &[f32], dy: &[f32], n_in: usize, n_out: usize, tp: usize, tv: usize, gw: &mut [f32]) {
    use std::arch::x86_64::*;
    assert!(tv.is_multiple_of(8) && n_in > 0 && n_out > 0 && x.len() >= (n_in - 1) * tp + tv && dy.len() >= (n_out - 1) * tp + tv);
    let hsum = |v: __m256| {
        let s = _mm_add_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps::<1>(v));
        let s = _mm_add_ps(s, _mm_movehl_ps(s, s));
        _mm_cvtss_f32(_mm_add_ss(s, _mm_movehdup_ps(s)))
    };
    for i in (0..n_in).step_by(2) {
        let xr = [x.as_ptr().add(i * tp), x.as_ptr().add((i + 1).min(n_in - 1) * tp)];
        for o in (0..n_out).step_by(4) {
            let dr: [*const f32; 4] = std::array::from_fn(|r| dy.as_ptr().add((o + r).min(n_out - 1) * tp));
            let mut acc = [[_mm256_setzero_ps(); 4]; 2];
            for t0 in (0..tv).step_by(8) {
                let xa = _mm256_loadu_ps(xr[0].add(t0));
                let xb = _mm256_loadu_ps(xr[1].add(t0));
                for b in 0..4 {
                    let d = _mm256_loadu_ps(dr[b].add(t0));
                    acc[0][b] = _mm256_fmadd_ps(xa, d, acc[0][b]);
                    acc[1][b] = _mm256_fmadd_ps(xb, d, acc[1][b]);
                }
            }
            for (a, row) in acc.iter().enumerate().take(n_in - i) {
                for (b, &v) in row.iter().enumerate().take(n_out - o) {
                    gw[(i + a) * n_out + o + b] += hsum(v);
                }
            }
        }
    }
}

/// `a += x · y` lane-wise.
#[inline(always)]
fn fma_lanes<const FMA: bool, const W: usize>(a: &mut [f32; W], x: &[f32; W], y: &[f32; W]) {
    for l in 0..W {
        a[l] = madd::<FMA>(x[l], y[l], a[l]);
    }
}

/// `y[i] *= mask(i)` over a feature-major buffer (index f · Tp + step).
#[inline(always)]
fn apply_mask(y: &mut [f32], mask: &Mask) {
    if mask.on {
        for (i, v) in y.iter_mut().enumerate() {
            *v *= mask.factor(i as u32);
        }
    }
}

/// One sample's training forward pass.
///
/// # Safety
/// `k` must be a kernel set this CPU runs.
#[allow(unsafe_op_in_unsafe_fn)]
unsafe fn forward_sample(k: &TrainKernels, net: &NetRef, cache: &mut SampleCache, masks: &Masks, sample: u32, work: &mut Work) {
    let Dims { t, tp, d, heads, ff, .. } = *net.dims;
    let p = net.p;
    let valid = cache.valid;
    let n_layers = net.at.layers.len();
    if let Some(mal) = &net.at.mal {
        mal_forward::<false>(mal, p, cache, masks, sample, net.dims, &mut work.mal_scratch.scores);
    }
    cache.layers.resize_with(n_layers, LayerCache::default);
    // Projection, its norm, the positions: the first layer's input.
    {
        let x = &mut cache.layers[0].x;
        resize(x, d * tp);
        (k.matmul)(&cache.input, net.proj, x, tp);
        let (g, b) = net.at.proj_norm;
        (k.ln_fwd)(x, &mut cache.xhat0, &mut cache.rstd0, &p[g..g + d], &p[b..b + d], d, tp);
        for (a, &pe) in x.iter_mut().zip(net.positions) {
            *a += pe;
        }
    }
    let scale = 1.0 / ((d / heads) as f32).sqrt();
    resize(&mut work.tmp, ff.max(3 * d) * tp);
    resize(&mut work.dff, ff * tp);
    resize(&mut cache.h, d * tp);
    for l in 0..n_layers {
        let (la, pk) = (&net.at.layers[l], &net.packs[l]);
        let site = SITE_LAYER + 4 * l as u32;
        let (head, tail) = cache.layers.split_at_mut(l + 1);
        let lc = &mut head[l];
        resize(&mut lc.qkv, 3 * d * tp);
        resize(&mut lc.ctx, d * tp);
        resize(&mut lc.lse, heads * tp);
        resize(&mut lc.x1, d * tp);
        resize(&mut lc.u, ff * tp);
        (k.matmul)(&lc.x, &pk.qkv, &mut lc.qkv, tp);
        (k.attn_fwd)(&lc.qkv, &mut lc.ctx, &mut lc.lse, &mut lc.drop, work, t, tp, d, heads, valid, scale, &masks.site(site, sample));
        // x1 = LN1(x + dropout(out(ctx)))
        (k.matmul)(&lc.ctx, &pk.out, &mut work.tmp[..d * tp], tp);
        (k.mask)(&mut work.tmp[..d * tp], &masks.site(site + 1, sample));
        for ((o, &a), &b) in lc.x1.iter_mut().zip(&lc.x).zip(&work.tmp[..d * tp]) {
            *o = a + b;
        }
        (k.ln_fwd)(&mut lc.x1, &mut lc.xhat1, &mut lc.rstd1, &p[la.n1.0..la.n1.0 + d], &p[la.n1.1..la.n1.1 + d], d, tp);
        // out = LN2(x1 + dropout(ff2(dropout(gelu(ff1(x1))))))
        (k.matmul)(&lc.x1, &pk.ff1, &mut lc.u, tp);
        (k.gelu_fwd)(&lc.u, &mut work.dff, &masks.site(site + 2, sample));
        (k.matmul)(&work.dff, &pk.ff2, &mut work.tmp[..d * tp], tp);
        (k.mask)(&mut work.tmp[..d * tp], &masks.site(site + 3, sample));
        let out = if l + 1 < n_layers { &mut tail[0].x } else { &mut cache.h };
        resize(out, d * tp);
        for ((o, &a), &b) in out.iter_mut().zip(&lc.x1).zip(&work.tmp[..d * tp]) {
            *o = a + b;
        }
        (k.ln_fwd)(out, &mut lc.xhat2, &mut lc.rstd2, &p[la.n2.0..la.n2.0 + d], &p[la.n2.1..la.n2.1 + d], d, tp);
    }
    let (g, b) = net.at.final_norm;
    (k.ln_fwd)(&mut cache.h, &mut cache.xhatf, &mut cache.rstdf, &p[g..g + d], &p[b..b + d], d, tp);
    resize(&mut cache.per_step, t);
    for step in 0..t {
        cache.per_step[step] = if step < valid { (0..d).map(|f| cache.h[f * tp + step]).sum::<f32>() / d as f32 } else { 0.0 };
    }
}

/// One sample's backward pass, from d loss / d per-step mean.
///
/// # Safety
/// `k` must be a kernel set this CPU runs.
#[allow(clippy::too_many_arguments)]
#[allow(unsafe_op_in_unsafe_fn)]
unsafe fn backward_sample(
    k: &TrainKernels,
    net: &NetRef,
    cache: &mut SampleCache,
    dper: &[f32],
    masks: &Masks,
    sample: u32,
    work: &mut Work,
    grads: &mut [f32],
    proj_t: &Packed,
) {
    let Dims { t, tp, c, m, d, heads, ff, .. } = *net.dims;
    let p = net.p;
    let valid = cache.valid;
    let tv = valid.div_ceil(LANES) * LANES;
    let scale = 1.0 / ((d / heads) as f32).sqrt();
    resize(&mut work.dh, d * tp);
    resize(&mut work.dx1, d * tp);
    resize(&mut work.dqkv, 3 * d * tp);
    resize(&mut work.dctx, d * tp);
    resize(&mut work.tmp, ff.max(3 * d) * tp);
    resize(&mut work.dff, ff * tp);
    let dh = &mut work.dh;
    dh.iter_mut().for_each(|v| *v = 0.0);
    for step in 0..valid.min(t) {
        for f in 0..d {
            dh[f * tp + step] = dper[step] / d as f32;
        }
    }
    {
        let (g, b) = net.at.final_norm;
        let (dg, db) = two_mut(grads, g, b, d);
        (k.ln_bwd)(dh, &cache.xhatf, &cache.rstdf, &p[g..g + d], dg, db, d, tp, tv);
    }
    for l in (0..net.at.layers.len()).rev() {
        let (la, pk, lc) = (&net.at.layers[l], &net.packs[l], &cache.layers[l]);
        let site = SITE_LAYER + 4 * l as u32;
        // LN2: dh → d(x1 + r2).
        {
            let (dg, db) = two_mut(grads, la.n2.0, la.n2.1, d);
            (k.ln_bwd)(&mut work.dh, &lc.xhat2, &lc.rstd2, &p[la.n2.0..la.n2.0 + d], dg, db, d, tp, tv);
        }
        work.dx1.copy_from_slice(&work.dh);
        let df = &mut work.tmp[..d * tp];
        df.copy_from_slice(&work.dh);
        (k.mask)(df, &masks.site(site + 3, sample));
        // ff2: the dropped activations again, then their weight gradient.
        let mask_ff = masks.site(site + 2, sample);
        (k.gelu_fwd)(&lc.u, &mut work.dff, &mask_ff);
        {
            let (gw, gb) = two_mut(grads, la.ff2.0, la.ff2.1, ff * d);
            (k.outer)(&work.dff, &work.tmp[..d * tp], ff, d, tp, tv, gw, &mut gb[..d]);
        }
        // d gelu input = (W2ᵀ df) · mask · gelu'(u)
        (k.matmul)(&work.tmp[..d * tp], &pk.ff2_t, &mut work.dff, tp);
        (k.gelu_bwd)(&lc.u, &mut work.dff, &mask_ff);
        {
            let (gw, gb) = two_mut(grads, la.ff1.0, la.ff1.1, d * ff);
            (k.outer)(&lc.x1, &work.dff, d, ff, tp, tv, gw, &mut gb[..ff]);
        }
        (k.matmul)(&work.dff, &pk.ff1_t, &mut work.tmp[..d * tp], tp);
        for (a, &b) in work.dx1.iter_mut().zip(&work.tmp[..d * tp]) {
            *a += b;
        }
        // LN1: dx1 → d(x + r1).
        {
            let (dg, db) = two_mut(grads, la.n1.0, la.n1.1, d);
            (k.ln_bwd)(&mut work.dx1, &lc.xhat1, &lc.rstd1, &p[la.n1.0..la.n1.0 + d], dg, db, d, tp, tv);
        }
        work.dh.copy_from_slice(&work.dx1);
        let dmha = &mut work.tmp[..d * tp];
        dmha.copy_from_slice(&work.dx1);
        (k.mask)(dmha, &masks.site(site + 1, sample));
        {
            let (gw, gb) = two_mut(grads, la.o.0, la.o.1, d * d);
            (k.outer)(&lc.ctx, &work.tmp[..d * tp], d, d, tp, tv, gw, &mut gb[..d]);
        }
        (k.matmul)(&work.tmp[..d * tp], &pk.out_t, &mut work.dctx, tp);
        (k.attn_bwd)(
            &lc.qkv,
            &lc.ctx,
            &work.dctx,
            &lc.lse,
            &lc.drop,
            &mut work.dqkv,
            &mut work.kv,
            t,
            tp,
            d,
            heads,
            valid,
            scale,
            &masks.site(site, sample),
        );
        for (j, (w, b)) in [la.q, la.k, la.v].into_iter().enumerate() {
            let (gw, gb) = two_mut(grads, w, b, d * d);
            (k.outer)(&lc.x, &work.dqkv[j * d * tp..(j + 1) * d * tp], d, d, tp, tv, gw, &mut gb[..d]);
        }
        (k.matmul)(&work.dqkv, &pk.qkv_t, &mut work.tmp[..d * tp], tp);
        for (a, &b) in work.dh.iter_mut().zip(&work.tmp[..d * tp]) {
            *a += b;
        }
    }
    // The projection's norm and the projection.
    {
        let (g, b) = net.at.proj_norm;
        let (dg, db) = two_mut(grads, g, b, d);
        (k.ln_bwd)(&mut work.dh, &cache.xhat0, &cache.rstd0, &p[g..g + d], dg, db, d, tp, tv);
    }
    let f_in = c + m;
    {
        let (pw, pb) = net.at.proj;
        let (gw, gb) = two_mut(grads, pw, pb, f_in * d);
        (k.outer)(&cache.input, &work.dh, f_in, d, tp, tv, gw, &mut gb[..d]);
    }
    if let Some(mal) = &net.at.mal {
        resize(&mut work.din, f_in * tp);
        (k.matmul)(&work.dh, proj_t, &mut work.din, tp);
        mal_backward(mal, p, cache, masks, sample, work, grads, net.dims);
    }
}

/// Two disjoint mutable ranges of the gradient vector: `[a, a + n)` and the rest from `b` on
/// (a bias always follows its weight in burn's order; `b > a`).
#[inline(always)]
fn two_mut(g: &mut [f32], a: usize, b: usize, n: usize) -> (&mut [f32], &mut [f32]) {
    debug_assert!(b >= a + n);
    let (lo, hi) = g.split_at_mut(b);
    (&mut lo[a..a + n], hi)
}

/// Training attention forward: `ctx` `[d][Tp]` and each query's log-sum-exp `lse` `[heads][Tp]`
/// from feature-major `qkv`; the weights are dropped out by `mask` (index (h·T + i)·T + j).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn attention_forward<const FMA: bool, const W: usize>(
    qkv: &[f32],
    ctx: &mut [f32],
    lse: &mut [f32],
    drop: &mut Vec<u16>,
    work: &mut Work,
    t: usize,
    tp: usize,
    d: usize,
    heads: usize,
    valid: usize,
    scale: f32,
    mask: &Mask,
) {
    match d / heads {
        1 => attn_fwd::<FMA, W, 1>(qkv, ctx, lse, drop, work, t, tp, d, heads, valid, scale, mask),
        2 => attn_fwd::<FMA, W, 2>(qkv, ctx, lse, drop, work, t, tp, d, heads, valid, scale, mask),
        4 => attn_fwd::<FMA, W, 4>(qkv, ctx, lse, drop, work, t, tp, d, heads, valid, scale, mask),
        8 => attn_fwd::<FMA, W, 8>(qkv, ctx, lse, drop, work, t, tp, d, heads, valid, scale, mask),
        _ => attn_fwd::<FMA, W, 16>(qkv, ctx, lse, drop, work, t, tp, d, heads, valid, scale, mask),
    }
}

/// The head's keys and values key-major, `[valid][2 DK]`, so a key's features are contiguous.
#[inline(always)]
fn pack_kv<const DK: usize>(qkv: &[f32], kv: &mut Vec<f32>, h: usize, d: usize, tp: usize, valid: usize) {
    resize(kv, valid * 2 * DK);
    for f in 0..DK {
        let (kr, vr) = ((d + h * DK + f) * tp, (2 * d + h * DK + f) * tp);
        for (j, row) in kv.chunks_exact_mut(2 * DK).enumerate() {
            row[f] = qkv[kr + j];
            row[DK + f] = qkv[vr + j];
        }
    }
}

/// 2^x for x ≤ 0, flushed to 0 below 2^-126 ([`exp2_near`] needs |x| ≤ 126).
#[inline(always)]
fn exp2_neg<const FMA: bool>(x: f32) -> f32 {
    let x = if x > -126.0 { x } else { -126.0 };
    super::exp2_near::<FMA>(x)
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn attn_fwd<const FMA: bool, const W: usize, const DK: usize>(
    qkv: &[f32],
    ctx: &mut [f32],
    lse: &mut [f32],
    drop: &mut Vec<u16>,
    work: &mut Work,
    t: usize,
    tp: usize,
    d: usize,
    heads: usize,
    valid: usize,
    scale: f32,
    mask: &Mask,
) {
    // Scores in base 2 (the queries carry log2 e); `lse` is kept in base 2 as well.
    let scale = scale * std::f32::consts::LOG2_E;
    // The kept weights as bits, one word per (head, query block, key), for the backward pass.
    let blocks = tp / W;
    if mask.on {
        drop.resize(heads * blocks * valid, 0);
    }
    for h in 0..heads {
        pack_kv::<DK>(qkv, &mut work.kv, h, d, tp, valid);
        let kv = &work.kv;
        // The inference kernel's score bound: every score of query i lies within ±|q_i| max_j |k_j|.
        let k_max = super::haptr::key_norm_max::<DK>(kv);
        for q0 in (0..tp).step_by(W) {
            // The exponentials' shift: −max(0, b_i − 64) from the bound b_i when every bound
            // of the block allows one pass (2^(s + shift) stays in [2^-126, 2^64]), else
            // minus the scores' maximum (a first pass finds it).
            let (q, mut shift, widest) = super::haptr::bounded_queries::<FMA, W, DK>(qkv, h * DK * tp + q0, tp, scale, k_max);
            let one_pass = widest <= super::haptr::SCORE_BOUND;
            if !one_pass {
                let mut max = [f32::NEG_INFINITY; W];
                for row in kv.chunks_exact(2 * DK) {
                    let mut s = [0f32; W];
                    for f in 0..DK {
                        for l in 0..W {
                            s[l] = madd::<FMA>(q[f][l], row[f], s[l]);
                        }
                    }
                    for l in 0..W {
                        max[l] = if s[l] > max[l] { s[l] } else { max[l] };
                    }
                }
                for l in 0..W {
                    shift[l] = -max[l];
                }
            }
            let mut sum = [0f32; W];
            let mut acc = [[0f32; W]; DK];
            for (j, row) in kv.chunks_exact(2 * DK).enumerate() {
                let mut s = shift;
                for f in 0..DK {
                    for l in 0..W {
                        s[l] = madd::<FMA>(q[f][l], row[f], s[l]);
                    }
                }
                let mut e = [0f32; W];
                for l in 0..W {
                    e[l] = exp2_neg::<FMA>(s[l]);
                    sum[l] += e[l];
                }
                if mask.on {
                    // Queries along the lanes are consecutive elements (index (h T + j) Tp + i).
                    let (factor, bits) = mask.lanes::<W>(((h * t + j) * tp + q0) as u32);
                    for l in 0..W {
                        e[l] *= factor[l];
                    }
                    drop[(h * blocks + q0 / W) * valid + j] = bits;
                }
                for f in 0..DK {
                    for l in 0..W {
                        acc[f][l] = madd::<FMA>(e[l], row[DK + f], acc[f][l]);
                    }
                }
            }
            for (f, af) in acc.iter().enumerate() {
                let dst = lanes_w_mut::<W>(ctx, (h * DK + f) * tp + q0);
                for l in 0..W {
                    dst[l] = af[l] / sum[l];
                }
            }
            let dst = lanes_w_mut::<W>(lse, h * tp + q0);
            for l in 0..W {
                dst[l] = sum[l].log2() - shift[l];
            }
        }
    }
}

/// Training attention backward: from `dctx` to `dqkv` (overwritten). The weights are
/// recomputed from the scores and the stored log-sum-exp; with D_i = dO_i · O_i (which the
/// dropout leaves as it is), dS_ij = P_ij (m_ij dO_i · v_j − D_i). One pass with the queries
/// along the lanes gives dQ and keeps dS and the dropped weights; dK and dV are then dot
/// products along the queries.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn attention_backward<const FMA: bool, const W: usize>(
    qkv: &[f32],
    ctx: &[f32],
    dctx: &[f32],
    lse: &[f32],
    drop: &[u16],
    dqkv: &mut [f32],
    kv: &mut Vec<f32>,
    t: usize,
    tp: usize,
    d: usize,
    heads: usize,
    valid: usize,
    scale: f32,
    mask: &Mask,
) {
    match d / heads {
        1 => attn_bwd::<FMA, W, 1>(qkv, ctx, dctx, lse, drop, dqkv, kv, t, tp, d, heads, valid, scale, mask),
        2 => attn_bwd::<FMA, W, 2>(qkv, ctx, dctx, lse, drop, dqkv, kv, t, tp, d, heads, valid, scale, mask),
        4 => attn_bwd::<FMA, W, 4>(qkv, ctx, dctx, lse, drop, dqkv, kv, t, tp, d, heads, valid, scale, mask),
        8 => attn_bwd::<FMA, W, 8>(qkv, ctx, dctx, lse, drop, dqkv, kv, t, tp, d, heads, valid, scale, mask),
        _ => attn_bwd::<FMA, W, 16>(qkv, ctx, dctx, lse, drop, dqkv, kv, t, tp, d, heads, valid, scale, mask),
    }
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn attn_bwd<const FMA: bool, const W: usize, const DK: usize>(
    qkv: &[f32],
    ctx: &[f32],
    dctx: &[f32],
    lse: &[f32],
    drop: &[u16],
    dqkv: &mut [f32],
    scratch: &mut Vec<f32>,
    t: usize,
    tp: usize,
    d: usize,
    heads: usize,
    valid: usize,
    scale: f32,
    mask: &Mask,
) {
    let _ = t; // the dropout bits came from the forward pass
    dqkv.iter_mut().for_each(|v| *v = 0.0);
    let tv = valid.div_ceil(W) * W;
    // Scores in base 2 as in the forward pass; the gradients are w.r.t. the natural scores.
    let scale2 = scale * std::f32::consts::LOG2_E;
    let jacobian = mutation::keep(Term::SoftmaxJacobian);
    // scratch: the head's keys and values `[valid][2 DK]`, then dS and the dropped weights
    // `[tv / W][valid][W]` each (block-major: query blocks, keys, W queries along the lanes),
    // then D `[tp]`.
    resize(scratch, valid * 2 * DK + 2 * valid * tv + tp);
    let (kv, rest) = scratch.split_at_mut(valid * 2 * DK);
    let (dss, rest) = rest.split_at_mut(valid * tv);
    let (pms, dsum) = rest.split_at_mut(valid * tv);
    for h in 0..heads {
        for q0 in (0..tp).step_by(W) {
            let ds = lanes_w_mut::<W>(dsum, q0);
            *ds = [0f32; W];
            for f in 0..DK {
                let (a, b) = (lanes_w::<W>(dctx, (h * DK + f) * tp + q0), lanes_w::<W>(ctx, (h * DK + f) * tp + q0));
                for l in 0..W {
                    ds[l] = madd::<FMA>(a[l], b[l], ds[l]);
                }
            }
            for v in ds.iter_mut() {
                *v *= jacobian;
            }
        }
        for f in 0..DK {
            let (kr, vr) = ((d + h * DK + f) * tp, (2 * d + h * DK + f) * tp);
            for (j, row) in kv.chunks_exact_mut(2 * DK).enumerate() {
                row[f] = qkv[kr + j];
                row[DK + f] = qkv[vr + j];
            }
        }
        // One pass over (query block, key): the weights again from the scores and the stored
        // log-sum-exp, dQ accumulated in registers, dS and the dropped weights kept for dK, dV.
        for q0 in (0..tv).step_by(W) {
            let (mut q, mut dout) = ([[0f32; W]; DK], [[0f32; W]; DK]);
            for f in 0..DK {
                let (src, dsrc) = (lanes_w::<W>(qkv, (h * DK + f) * tp + q0), lanes_w::<W>(dctx, (h * DK + f) * tp + q0));
                for l in 0..W {
                    q[f][l] = src[l] * scale2;
                    dout[f][l] = dsrc[l];
                }
            }
            let (lq, dq_sum) = (*lanes_w::<W>(lse, h * tp + q0), *lanes_w::<W>(dsum, q0));
            let mut dq = [[0f32; W]; DK];
            for (j, row) in kv.chunks_exact(2 * DK).enumerate() {
                let (mut s, mut dp) = ([0f32; W], [0f32; W]);
                for f in 0..DK {
                    for l in 0..W {
                        s[l] = madd::<FMA>(q[f][l], row[f], s[l]);
                        dp[l] = madd::<FMA>(dout[f][l], row[DK + f], dp[l]);
                    }
                }
                let mf = if mask.on { mask.factors_of_bits::<W>(drop[(h * (tp / W) + q0 / W) * valid + j]) } else { [1f32; W] };
                let (mut ds, mut pm) = ([0f32; W], [0f32; W]);
                for l in 0..W {
                    let pr = exp2_neg::<FMA>(s[l] - lq[l]);
                    pm[l] = pr * mf[l];
                    ds[l] = pr * (mf[l] * dp[l] - dq_sum[l]);
                }
                // Block-major (`[query block][key][W]`): this pass writes them in sequence.
                *lanes_w_mut::<W>(dss, q0 * valid + j * W) = ds;
                *lanes_w_mut::<W>(pms, q0 * valid + j * W) = pm;
                for f in 0..DK {
                    for l in 0..W {
                        dq[f][l] = madd::<FMA>(ds[l], row[f], dq[f][l]);
                    }
                }
            }
            for (f, dqf) in dq.iter().enumerate() {
                let dst = lanes_w_mut::<W>(dqkv, (h * DK + f) * tp + q0);
                for l in 0..W {
                    dst[l] = dqf[l] * scale;
                }
            }
        }
        // dK_j = scale Σ_i dS_ij q_i and dV_j = Σ_i m_ij P_ij dO_i: dot products along the
        // queries (padded queries have dO = 0, so dS = 0 and they add nothing).
        // Two keys at a time, dK and dV in loops of their own: each query block's q (or dO) is
        // loaded once for both keys, and the accumulators fit the registers.
        let (k_rows, v_rows) = ((d + h * DK) * tp, (2 * d + h * DK) * tp);
        for j in (0..valid).step_by(2) {
            let j1 = if j + 1 < valid { j + 1 } else { j };
            let dk = two_key_dots::<FMA, W, DK>(qkv, h * DK * tp, tp, dss, j * W, j1 * W, valid, tv);
            let dv = two_key_dots::<FMA, W, DK>(dctx, h * DK * tp, tp, pms, j * W, j1 * W, valid, tv);
            for f in 0..DK {
                dqkv[k_rows + f * tp + j] = dk[0][f] * scale;
                dqkv[v_rows + f * tp + j] = dv[0][f];
                dqkv[k_rows + f * tp + j1] = dk[1][f] * scale;
                dqkv[v_rows + f * tp + j1] = dv[1][f];
            }
        }
    }
}

/// Σ_i w_a[i] x_f[i] and Σ_i w_b[i] x_f[i] for the DK rows x_f = `x[x0 + f tp ..]` over `n`
/// queries (a multiple of W), the weights block-major as the backward pass stores them: query
/// block i0 / W of key row `a` (or `b`) at `w[i0 keys + a ..][..W]`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn two_key_dots<const FMA: bool, const W: usize, const DK: usize>(
    x: &[f32],
    x0: usize,
    tp: usize,
    w: &[f32],
    a: usize,
    b: usize,
    keys: usize,
    n: usize,
) -> [[f32; DK]; 2] {
    let (mut acc_a, mut acc_b) = ([[0f32; W]; DK], [[0f32; W]; DK]);
    for i0 in (0..n).step_by(W) {
        let (wa, wb) = (lanes_w::<W>(w, i0 * keys + a), lanes_w::<W>(w, i0 * keys + b));
        for f in 0..DK {
            let xf = lanes_w::<W>(x, x0 + f * tp + i0);
            for l in 0..W {
                acc_a[f][l] = madd::<FMA>(wa[l], xf[l], acc_a[f][l]);
                acc_b[f][l] = madd::<FMA>(wb[l], xf[l], acc_b[f][l]);
            }
        }
    }
    let mut out = [[0f32; DK]; 2];
    for f in 0..DK {
        out[0][f] = acc_a[f].iter().sum::<f32>();
        out[1][f] = acc_b[f].iter().sum::<f32>();
    }
    out
}

/// HAPTR2's Modality Attention Layer after the squeeze BatchNorm, for one sample: GELU and
/// dropout of each modality, queries per step, keys and values per modality over all T steps,
/// softmax over the modalities, the attended rows into `input[C..C + M]`.
#[allow(clippy::too_many_arguments)]
fn mal_forward<const FMA: bool>(mal: &MalAt, p: &[f32], cache: &mut SampleCache, masks: &Masks, sample: u32, dims: &Dims, scores: &mut Vec<f32>) {
    let Dims { t, tp, c, m, .. } = *dims;
    let mc = &mut cache.mal;
    for buf in [&mut mc.sq, &mut mc.query, &mut mc.w, &mut mc.wd, &mut mc.att] {
        resize(buf, m * tp);
        buf.iter_mut().for_each(|v| *v = 0.0);
    }
    resize(&mut mc.key, m * m);
    resize(&mut mc.value, m * m);
    for (k, sq) in mal.squeeze.iter().enumerate() {
        let [g, b, _, _] = sq.bn;
        let mask = masks.site(SITE_SQUEEZE + k as u32, sample);
        for step in 0..t {
            let y = gelu::<FMA>(mc.zhat[k * tp + step] * p[g] + p[b]);
            mc.sq[k * tp + step] = if mask.on { y * mask.factor(step as u32) } else { y };
        }
    }
    let (qw, qb) = mal.q;
    for j in 0..m {
        for step in 0..t {
            mc.query[j * tp + step] = (0..m).fold(p[qb + j], |a, i| a + p[qw + i * m + j] * mc.sq[i * tp + step]);
        }
    }
    for (lin, out) in [(mal.k, &mut mc.key), (mal.v, &mut mc.value)] {
        for k in 0..m {
            for o in 0..m {
                out[k * m + o] = (0..t).fold(p[lin.1 + o], |a, step| a + p[lin.0 + step * m + o] * mc.sq[k * tp + step]);
            }
        }
    }
    let inv = 1.0 / (m as f32).sqrt();
    let mask = masks.site(SITE_MAL_WEIGHTS, sample);
    let s = zeroed(scores, m);
    for step in 0..t {
        for (k, sk) in s.iter_mut().enumerate() {
            *sk = (0..m).map(|j| mc.query[j * tp + step] * mc.key[k * m + j]).sum::<f32>() * inv;
        }
        let max = s.iter().fold(f32::NEG_INFINITY, |a, &v| a.max(v));
        let sum: f32 = s.iter().map(|v| (v - max).exp()).sum();
        for k in 0..m {
            let w = (s[k] - max).exp() / sum;
            mc.w[k * tp + step] = w;
            mc.wd[k * tp + step] = if mask.on { w * mask.factor((k * tp + step) as u32) } else { w };
        }
        for o in 0..m {
            mc.att[o * tp + step] = (0..m).map(|k| mc.wd[k * tp + step] * mc.value[k * m + o]).sum();
        }
    }
    let (ow, ob) = mal.o;
    for o in 0..m {
        for step in 0..tp {
            cache.input[(c + o) * tp + step] =
                if step < t { (0..m).fold(p[ob + o], |a, i| a + p[ow + i * m + o] * mc.att[i * tp + step]) } else { 0.0 };
        }
    }
}

/// The MAL's backward for one sample, from the gradient of its rows of the body's input
/// (`work.din[C..C + M]`) to the gradient of the squeeze BatchNorm's output (`work.mal[sample]`).
#[allow(clippy::too_many_arguments)]
fn mal_backward(mal: &MalAt, p: &[f32], cache: &SampleCache, masks: &Masks, sample: u32, work: &mut Work, grads: &mut [f32], dims: &Dims) {
    let Dims { t, tp, c, m, .. } = *dims;
    let mc = &cache.mal;
    let dout = &work.din[c * tp..(c + m) * tp];
    let (ow, ob) = mal.o;
    let mut sc = std::mem::take(&mut work.mal_scratch);
    let datt = zeroed(&mut sc.datt, m * tp);
    for o2 in 0..m {
        for step in 0..t {
            let g = dout[o2 * tp + step];
            grads[ob + o2] += g;
            for o in 0..m {
                grads[ow + o * m + o2] += mc.att[o * tp + step] * g;
                datt[o * tp + step] += p[ow + o * m + o2] * g;
            }
        }
    }
    let dvalue = zeroed(&mut sc.dvalue, m * m);
    let dw = zeroed(&mut sc.dw, m * tp);
    let mask = masks.site(SITE_MAL_WEIGHTS, sample);
    for step in 0..t {
        for k in 0..m {
            let mut g = 0f32;
            for o in 0..m {
                g += datt[o * tp + step] * mc.value[k * m + o];
                dvalue[k * m + o] += mc.wd[k * tp + step] * datt[o * tp + step];
            }
            dw[k * tp + step] = if mask.on { g * mask.factor((k * tp + step) as u32) } else { g };
        }
    }
    let inv = 1.0 / (m as f32).sqrt();
    let dquery = zeroed(&mut sc.dquery, m * tp);
    let dkey = zeroed(&mut sc.dkey, m * m);
    for step in 0..t {
        let dot: f32 = (0..m).map(|k| mc.w[k * tp + step] * dw[k * tp + step]).sum::<f32>() * mutation::keep(Term::ModalitySoftmax);
        for k in 0..m {
            let ds = mc.w[k * tp + step] * (dw[k * tp + step] - dot) * inv;
            for j in 0..m {
                dquery[j * tp + step] += ds * mc.key[k * m + j];
                dkey[k * m + j] += ds * mc.query[j * tp + step];
            }
        }
    }
    let dsq = zeroed(&mut sc.dsq, m * tp);
    let (qw, qb) = mal.q;
    for j in 0..m {
        for step in 0..t {
            let g = dquery[j * tp + step];
            grads[qb + j] += g;
            for i in 0..m {
                grads[qw + i * m + j] += mc.sq[i * tp + step] * g;
                dsq[i * tp + step] += p[qw + i * m + j] * g;
            }
        }
    }
    for (lin, dlin) in [(mal.k, &*dkey), (mal.v, &*dvalue)] {
        for k in 0..m {
            for o in 0..m {
                let g = dlin[k * m + o];
                grads[lin.1 + o] += g;
                for step in 0..t {
                    grads[lin.0 + step * m + o] += mc.sq[k * tp + step] * g;
                    dsq[k * tp + step] += p[lin.0 + step * m + o] * g;
                }
            }
        }
    }
    if work.mal.len() <= sample as usize {
        work.mal.resize_with(sample as usize + 1, Vec::new);
    }
    let out = &mut work.mal[sample as usize];
    resize(out, m * tp);
    out.iter_mut().for_each(|v| *v = 0.0);
    for (k, sq) in mal.squeeze.iter().enumerate() {
        let [g, b, _, _] = sq.bn;
        let mask = masks.site(SITE_SQUEEZE + k as u32, sample);
        for step in 0..t {
            let y = mc.zhat[k * tp + step] * p[g] + p[b];
            let mf = if mask.on { mask.factor(step as u32) } else { 1.0 };
            out[k * tp + step] = dsq[k * tp + step] * mf * gelu_grad::<false>(y);
        }
    }
    work.mal_scratch = sc;
}

#[cfg(test)]
#[path = "train_tests.rs"]
mod tests;
