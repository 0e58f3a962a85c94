//! A single-sample CPU inference path for HAPTR and HAPTR2, built from a trained model's weights.
//!
//! burn's forward pass costs about 1.2 ms per HAPTR2-Light sample here: some hundred tensor ops,
//! each allocating and dispatching, for only ~3.3 M multiply-adds. This path runs the same
//! network as plain loops over preallocated buffers, feature-major (`[features][T]`), so that 16
//! time steps fill one AVX-512 register in every op: matrix products in 8 × 16 register tiles,
//! LayerNorm, GELU and residuals lane-wise, and attention with 16 queries per register, whose
//! scores, maximum, exponentials, sum and weighted values all run along the keys without a
//! horizontal reduction. exp and erf are branch-free polynomials (relative error below 3e-7),
//! so they vectorise too. The kernels are compiled for AVX-512, for AVX2 + FMA and for plain
//! x86-64 as separate functions, and picked at run time.
//!
//! No inference crate was used: a well-kept one that reads burn models does not exist (tract and
//! candle would need the network re-expressed in ONNX or their own graph), and their per-op
//! dispatch is the cost this path removes. Outputs match burn's within 1e-4 (tests).

use crate::haptr::{Classifier, Haptr, ModalityAttention};
use crate::{ModelError, Result};
use burn::module::Param;
use burn::nn::{BatchNorm, LayerNorm, Linear};
use burn::tensor::Tensor;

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

#[derive(Debug, Clone)]
struct Layer {
    /// Q, K and V in one `[d][3d]` product.
    qkv: Dense,
    out: Dense,
    norm1: Norm,
    ff1: Dense,
    ff2: Dense,
    norm2: Norm,
}

/// The Modality Attention Layer's weights (HAPTR2).
#[derive(Debug, Clone)]
struct Mal {
    /// Per modality: channels, 1×1 conv weights, bias, and the folded BatchNorm (scale, shift).
    squeeze: Vec<(Vec<usize>, Vec<f32>, f32, f32, f32)>,
    query: Dense,
    /// The key and value layers (`T` → `M`) transposed to `[M][Tp]`, zero past `T`, so each
    /// key is a dot product along the steps.
    key_t: Vec<f32>,
    key_b: Vec<f32>,
    value_t: Vec<f32>,
    value_b: Vec<f32>,
    output: Dense,
}

/// `[n_in][n_out]` weights → `[n_out][tp]`, zero-padded past `n_in`.
fn transposed(l: &Dense, tp: usize) -> Vec<f32> {
    let mut w = vec![0f32; l.n_out * tp];
    for i in 0..l.n_in {
        for o in 0..l.n_out {
            w[o * tp + i] = l.w[i * l.n_out + o];
        }
    }
    w
}

/// The Modality Attention Layer's buffers, feature-major `[M][Tp]` but for the `[M][M]` keys
/// and values and the `[T][M]` weights handed out.
#[derive(Debug, Clone, Default)]
struct MalBuffers {
    squeezed: Vec<f32>,
    query: Vec<f32>,
    key: Vec<f32>,
    value: Vec<f32>,
    scores: Vec<f32>,
    attended: Vec<f32>,
    weights: Vec<f32>,
}

/// `y[o][·] = b[o] + Σ_i W[i][o] x[i][·]` over 16-step blocks, for the MAL's few rows.
#[inline(always)]
fn small_matmul<const FMA: bool>(l: &Dense, x: &[f32], y: &mut [f32], tp: usize) {
    for o in 0..l.n_out {
        for t0 in (0..tp).step_by(LANES) {
            let mut acc = [l.b[o]; LANES];
            for i in 0..l.n_in {
                let xv: &[f32; LANES] = x[i * tp + t0..i * tp + t0 + LANES].try_into().expect("16 steps");
                fma16::<FMA>(&mut acc, l.w[i * l.n_out + o], xv);
            }
            y[o * tp + t0..o * tp + t0 + LANES].copy_from_slice(&acc);
        }
    }
}

/// HAPTR2's Modality Attention Layer for one sample, feature-major: the channels `input[..C]`
/// `[C][Tp]` → the attended modalities in `input[C..C + M]`, weights `[T][M]` in `b.weights`.
/// Every step is a lane, as in the body; the keys and values see all `T` steps (padding
/// included), as burn's layer does.
#[inline(always)]
fn modality_attention<const FMA: bool>(mal: &Mal, input: &mut [f32], t: usize, tp: usize, c: usize, b: &mut MalBuffers) {
    let m = mal.squeeze.len();
    for buf in [&mut b.squeezed, &mut b.query, &mut b.scores, &mut b.attended] {
        resize(buf, m * tp);
    }
    resize(&mut b.key, m * m);
    resize(&mut b.value, m * m);
    resize(&mut b.weights, t * m);
    for (k, (chs, w, bias, scale, shift)) in mal.squeeze.iter().enumerate() {
        for t0 in (0..tp).step_by(LANES) {
            let mut z = [*bias; LANES];
            for (wi, &ch) in w.iter().zip(chs) {
                let xv: &[f32; LANES] = input[ch * tp + t0..ch * tp + t0 + LANES].try_into().expect("16 steps");
                fma16::<FMA>(&mut z, *wi, xv);
            }
            let dst = &mut b.squeezed[k * tp + t0..k * tp + t0 + LANES];
            for l in 0..LANES {
                dst[l] = gelu::<FMA>(madd::<FMA>(z[l], *scale, *shift));
            }
        }
    }
    // Keys and values `[M][M]`: dot products of each squeezed series with the transposed
    // weights (zero past T, so the padding lanes add nothing).
    for k in 0..m {
        let s = &b.squeezed[k * tp..(k + 1) * tp];
        for o in 0..m {
            for (wt, bias, out) in [(&mal.key_t, &mal.key_b, &mut b.key), (&mal.value_t, &mal.value_b, &mut b.value)] {
                let mut acc = [0f32; LANES];
                for (sv, wv) in s.chunks_exact(LANES).zip(wt[o * tp..(o + 1) * tp].chunks_exact(LANES)) {
                    for l in 0..LANES {
                        acc[l] = madd::<FMA>(sv[l], wv[l], acc[l]);
                    }
                }
                out[k * m + o] = bias[o] + acc.iter().sum::<f32>();
            }
        }
    }
    small_matmul::<FMA>(&mal.query, &b.squeezed, &mut b.query, tp);
    // Scores over the M keys per step, softmax lane-wise, then the weighted values.
    let inv = 1.0 / (m as f32).sqrt();
    for t0 in (0..tp).step_by(LANES) {
        let mut max = [f32::NEG_INFINITY; LANES];
        for k in 0..m {
            let mut sc = [0f32; LANES];
            for j in 0..m {
                let qv: &[f32; LANES] = b.query[j * tp + t0..j * tp + t0 + LANES].try_into().expect("16 steps");
                fma16::<FMA>(&mut sc, b.key[k * m + j] * inv, qv);
            }
            for l in 0..LANES {
                max[l] = if sc[l] > max[l] { sc[l] } else { max[l] };
            }
            b.scores[k * tp + t0..k * tp + t0 + LANES].copy_from_slice(&sc);
        }
        let mut sum = [0f32; LANES];
        for k in 0..m {
            let sc = &mut b.scores[k * tp + t0..k * tp + t0 + LANES];
            for l in 0..LANES {
                sc[l] = exp::<FMA>(sc[l] - max[l]);
                sum[l] += sc[l];
            }
        }
        for k in 0..m {
            let sc = &mut b.scores[k * tp + t0..k * tp + t0 + LANES];
            for l in 0..LANES {
                sc[l] /= sum[l];
            }
        }
        for o in 0..m {
            let mut acc = [0f32; LANES];
            for k in 0..m {
                let wv: &[f32; LANES] = b.scores[k * tp + t0..k * tp + t0 + LANES].try_into().expect("16 steps");
                fma16::<FMA>(&mut acc, b.value[k * m + o], wv);
            }
            b.attended[o * tp + t0..o * tp + t0 + LANES].copy_from_slice(&acc);
        }
    }
    small_matmul::<FMA>(&mal.output, &b.attended, &mut input[c * tp..(c + m) * tp], tp);
    for step in 0..t {
        for k in 0..m {
            b.weights[step * m + k] = b.scores[k * tp + step];
        }
    }
}

/// Every buffer one forward pass needs, allocated once.
#[derive(Debug, Clone, Default)]
struct Scratch {
    input_t: Vec<f32>,
    mal: MalBuffers,
    h: Vec<f32>,
    qkv: Vec<f32>,
    scores: Vec<f32>,
    ctx: Vec<f32>,
    tmp: Vec<f32>,
    ff: Vec<f32>,
    per_step: Vec<f32>,
    logits: Vec<f32>,
}

/// HAPTR or HAPTR2, ready for single-sample inference on the CPU.
#[derive(Debug, Clone)]
pub struct FastHaptr {
    seq_len: usize,
    channels: usize,
    d: usize,
    heads: usize,
    mal: Option<Mal>,
    projection: Dense,
    projection_norm: Norm,
    positions: Vec<f32>,
    layers: Vec<Layer>,
    final_norm: Norm,
    time_scale: Vec<f32>,
    time_shift: Vec<f32>,
    head: Dense,
    kernels: Kernels,
    scratch: Scratch,
}

impl FastHaptr {
    /// The fast path of a HAPTR or HAPTR2 network; other models have none (an error naming it).
    pub fn from_classifier(net: &Classifier) -> Result<FastHaptr> {
        match net {
            Classifier::Haptr(h) => Self::build(h, None),
            Classifier::Haptr2(h) => Self::build(&h.body, Some(&h.attention)),
            _ => Err(ModelError::Invalid("the fast inference path covers HAPTR and HAPTR2 only".into())),
        }
    }

    fn build(body: &Haptr, attention: Option<&ModalityAttention>) -> Result<FastHaptr> {
        let d = body.d_model;
        let time = folded_batch_norm(&body.time_norm);
        let seq_len = time.0.len();
        let tp = seq_len.div_ceil(LANES) * LANES;
        let first = body.encoder.layers.first().ok_or_else(|| ModelError::Invalid("HAPTR without encoder layers".into()))?;
        let heads = first.mha.n_heads;
        let layers = body
            .encoder
            .layers
            .iter()
            .map(|l| {
                let (q, k, v) = (Dense::from(&l.mha.query), Dense::from(&l.mha.key), Dense::from(&l.mha.value));
                // [d][3d]: each input row holds its q, k and v weights side by side.
                let mut w = Vec::with_capacity(d * 3 * d);
                for i in 0..d {
                    for m in [&q, &k, &v] {
                        w.extend_from_slice(&m.w[i * d..(i + 1) * d]);
                    }
                }
                let b = [q.b, k.b, v.b].concat();
                Layer {
                    qkv: Dense { w, b, n_in: d, n_out: 3 * d },
                    out: Dense::from(&l.mha.output),
                    norm1: Norm::from(&l.norm_1),
                    ff1: Dense::from(&l.pwff.linear_inner),
                    ff2: Dense::from(&l.pwff.linear_outer),
                    norm2: Norm::from(&l.norm_2),
                }
            })
            .collect();
        let mal = attention.map(|a| Mal {
            squeeze: a
                .squeeze
                .iter()
                .map(|s| {
                    let (scale, shift) = folded_batch_norm(&s.norm);
                    let bias = s.conv.bias.as_ref().map(|b| param(b)[0]).unwrap_or(0.0);
                    (s.channels.clone(), param(&s.conv.weight), bias, scale[0], shift[0])
                })
                .collect(),
            query: Dense::from(&a.query),
            key_t: transposed(&Dense::from(&a.key), tp),
            key_b: Dense::from(&a.key).b,
            value_t: transposed(&Dense::from(&a.value), tp),
            value_b: Dense::from(&a.value).b,
            output: Dense::from(&a.output),
        });
        let projection = Dense::from(&body.projection);
        let m = mal.as_ref().map_or(0, |m| m.squeeze.len());
        Ok(FastHaptr {
            seq_len,
            channels: projection.n_in - m,
            d,
            heads,
            mal,
            projection,
            projection_norm: Norm::from(&body.projection_norm),
            positions: {
                // Feature-major `[d][Tp]`, as the body's buffers.
                let mut p = vec![0f32; d * tp];
                for step in 0..seq_len {
                    for f in 0..d {
                        p[f * tp + step] = body.positions[step * d + f];
                    }
                }
                p
            },
            layers,
            final_norm: Norm::from(&body.final_norm),
            time_scale: time.0,
            time_shift: time.1,
            head: Dense::from(&body.head),
            kernels: Kernels::for_this_cpu(),
            scratch: Scratch::default(),
        })
    }

    pub fn seq_len(&self) -> usize {
        self.seq_len
    }
    pub fn channels(&self) -> usize {
        self.channels
    }
    pub fn n_classes(&self) -> usize {
        self.head.n_out
    }
    pub fn n_modalities(&self) -> usize {
        self.mal.as_ref().map_or(0, |m| m.squeeze.len())
    }

    /// Logits `[K]` of one standardised sample `x` (`[T * C]`, the first `valid` steps real, the
    /// rest padding), and HAPTR2's modality weights `[T * M]` in `weights` when given.
    pub fn forward(&mut self, x: &[f32], valid: usize, weights: Option<&mut Vec<f32>>) -> &[f32] {
        assert_eq!(x.len(), self.seq_len * self.channels, "input is [T * C]");
        let valid = valid.clamp(1, self.seq_len);
        self.forward_body(x, valid);
        if let Some(w) = weights {
            w.clear();
            w.extend_from_slice(&self.scratch.mal.weights);
        }
        &self.scratch.logits
    }

    fn forward_body(&mut self, x: &[f32], valid: usize) {
        const FMA: bool = false; // the small MAL loops run as plain code; the kernels below are dispatched
        let k = self.kernels;
        let (t, c, d) = (self.seq_len, self.channels, self.d);
        let s = &mut self.scratch;
        // Every buffer is feature-major, [features][Tp], Tp = T rounded up to 16, so each step
        // is one lane and every op (products, norms, attention, GELU) runs along contiguous
        // steps. Padding columns stay zero and are never read back.
        let tp = t.div_ceil(LANES) * LANES;
        let f_in = self.projection.n_in;
        resize(&mut s.input_t, f_in * tp);
        for step in 0..t {
            for f in 0..c {
                s.input_t[f * tp + step] = x[step * c + f];
            }
        }
        // ---- HAPTR2: the Modality Attention Layer appends M attended rows to the channels ----
        if let Some(mal) = &self.mal {
            // SAFETY: `kernels` was chosen for this CPU's features in `build`.
            unsafe { (k.mal)(mal, &mut s.input_t, t, tp, c, &mut s.mal) };
        }
        resize(&mut s.h, d * tp);
        let heads = self.heads;
        let dk = d / heads;
        let scale = 1.0 / (dk as f32).sqrt();
        let ff = self.layers.first().map_or(0, |l| l.ff1.n_out);
        resize(&mut s.qkv, 3 * d * tp);
        resize(&mut s.scores, t * (LANES + 2 * d));
        resize(&mut s.ctx, d * tp);
        resize(&mut s.tmp, ff.max(d) * tp);
        resize(&mut s.ff, d * tp);
        // SAFETY (every kernel call): `kernels` was chosen for this CPU's features in `build`.
        unsafe {
            (k.matmul)(&s.input_t, &self.projection, &mut s.h, tp);
            (k.residual_norm)(&mut s.h, None, &self.projection_norm, tp);
            for (a, &p) in s.h.iter_mut().zip(&self.positions) {
                *a += p;
            }
            for layer in &self.layers {
                (k.matmul)(&s.h, &layer.qkv, &mut s.qkv, tp);
                (k.attention)(&s.qkv, &mut s.ctx, &mut s.scores, t, tp, d, heads, valid, scale);
                (k.matmul)(&s.ctx, &layer.out, &mut s.ff, tp);
                (k.residual_norm)(&mut s.h, Some(&s.ff), &layer.norm1, tp);
                (k.matmul)(&s.h, &layer.ff1, &mut s.tmp[..ff * tp], tp);
                (k.gelu)(&mut s.tmp[..ff * tp]);
                (k.matmul)(&s.tmp[..ff * tp], &layer.ff2, &mut s.ff, tp);
                (k.residual_norm)(&mut s.h, Some(&s.ff), &layer.norm2, tp);
            }
            (k.residual_norm)(&mut s.h, None, &self.final_norm, tp);
        }
        // ---- Mean over features, BatchNorm over steps, classifier ----
        resize(&mut s.per_step, t);
        for step in 0..t {
            let mean = if step < valid { (0..d).map(|f| s.h[f * tp + step]).sum::<f32>() / d as f32 } else { 0.0 };
            s.per_step[step] = madd::<FMA>(mean, self.time_scale[step], self.time_shift[step]);
        }
        resize(&mut s.logits, self.head.n_out);
        dense_row::<FMA>(&self.head, &s.per_step, &mut s.logits);
    }
}

impl FastHaptr {
    /// Class probabilities of one standardised sample into `probs` (softmax of the logits).
    pub fn probabilities(&mut self, x: &[f32], valid: usize, probs: &mut Vec<f32>, weights: Option<&mut Vec<f32>>) {
        let logits = self.forward(x, valid, weights);
        probs.clear();
        probs.extend_from_slice(logits);
        let max = probs.iter().fold(f32::NEG_INFINITY, |m, &v| m.max(v));
        let mut sum = 0.0;
        for p in probs.iter_mut() {
            *p = (*p - max).exp();
            sum += *p;
        }
        probs.iter_mut().for_each(|p| *p /= sum);
    }
}

/// Median and p99 single-sample latency (µs) of the fast path on a fixed input, probabilities
/// included, after `warmup` calls.
pub fn latency(fast: &mut FastHaptr, calls: usize, warmup: usize) -> crate::infer::Latency {
    let n = fast.seq_len() * fast.channels();
    let x: Vec<f32> = (0..n).map(|i| ((i * 7919) % 1000) as f32 / 500.0 - 1.0).collect();
    let valid = fast.seq_len();
    let mut probs = Vec::new();
    let mut times = Vec::with_capacity(calls);
    for i in 0..warmup + calls {
        let start = std::time::Instant::now();
        fast.probabilities(&x, valid, &mut probs, None);
        std::hint::black_box(&probs);
        if i >= warmup {
            times.push(start.elapsed().as_secs_f64() * 1e6);
        }
    }
    let (median, p99) = touchstone_data::metrics::median_p99(&mut times);
    crate::infer::Latency { median, p99 }
}

/// Samples per second over batches of `batch` samples (best of `reps`), split over the rayon
/// pool's threads (one copy of the network per thread).
pub fn throughput(fast: &FastHaptr, batch: usize, reps: usize) -> f64 {
    use rayon::prelude::*;
    let n = fast.seq_len() * fast.channels();
    let x: Vec<f32> = (0..batch * n).map(|i| ((i * 7919) % 1000) as f32 / 500.0 - 1.0).collect();
    let threads = rayon::current_num_threads().max(1);
    let per = batch.div_ceil(threads).max(1);
    let mut best = f64::INFINITY;
    for _ in 0..reps + 1 {
        let start = std::time::Instant::now();
        x.par_chunks(per * n).for_each_init(
            || (fast.clone(), Vec::new()),
            |(net, probs), part| {
                for sample in part.chunks(n) {
                    net.probabilities(sample, net.seq_len(), probs, None);
                    std::hint::black_box(&probs);
                }
            },
        );
        best = best.min(start.elapsed().as_secs_f64());
    }
    batch as f64 / best
}

/// The heavy loops, each compiled for one instruction set. They are separate functions (not
/// inlined into one big forward pass) so that every helper they use is inlined into a function
/// that has the target features: a helper the inliner left out of line would be compiled for
/// plain x86-64, its `mul_add` a library call.
#[derive(Clone, Copy)]
struct Kernels {
    name: &'static str,
    matmul: unsafe fn(&[f32], &Dense, &mut [f32], usize),
    #[allow(clippy::type_complexity)]
    attention: unsafe fn(&[f32], &mut [f32], &mut [f32], usize, usize, usize, usize, usize, f32),
    gelu: unsafe fn(&mut [f32]),
    residual_norm: unsafe fn(&mut [f32], Option<&[f32]>, &Norm, usize),
    mal: unsafe fn(&Mal, &mut [f32], usize, usize, usize, &mut MalBuffers),
}

impl std::fmt::Debug for Kernels {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name)
    }
}

macro_rules! kernel_set {
    ($module:ident, $name:literal, $fma:literal, $wide:literal $(, $features:literal)?) => {
        mod $module {
            use super::{Dense, Kernels, Mal, MalBuffers, Norm};
            $(#[target_feature(enable = $features)])?
            pub unsafe fn matmul(x: &[f32], l: &Dense, y: &mut [f32], tp: usize) {
                super::matmul_t::<$fma>(x, l, y, tp)
            }
            #[allow(clippy::too_many_arguments)]
            $(#[target_feature(enable = $features)])?
            pub unsafe fn attention(qkv: &[f32], ctx: &mut [f32], scores: &mut [f32], t: usize, tp: usize, d: usize, heads: usize, valid: usize, scale: f32) {
                super::attention_t::<$fma, $wide>(qkv, ctx, scores, t, tp, d, heads, valid, scale)
            }
            $(#[target_feature(enable = $features)])?
            pub unsafe fn gelu(v: &mut [f32]) {
                for x in v.iter_mut() {
                    *x = super::gelu::<$fma>(*x);
                }
            }
            $(#[target_feature(enable = $features)])?
            pub unsafe fn residual_norm(h: &mut [f32], add: Option<&[f32]>, n: &Norm, tp: usize) {
                super::residual_norm_t::<$fma>(h, add, n, tp)
            }
            $(#[target_feature(enable = $features)])?
            pub unsafe fn mal(m: &Mal, input: &mut [f32], t: usize, tp: usize, c: usize, b: &mut MalBuffers) {
                super::modality_attention::<$fma>(m, input, t, tp, c, b)
            }
            pub const SET: Kernels = Kernels { name: $name, matmul, attention, gelu, residual_norm, mal };
        }
    };
}

/// `y[o][·] = b[o] + Σ_i W[i][o] x[i][·]` on feature-major `[n][Tp]` buffers: tiles of 32 steps
/// × 8 outputs (16 registers) stay in registers while the inputs stream past — per input
/// feature two vector loads and eight broadcast weights feed sixteen multiply-adds, so the FMA
/// ports, not the loads, set the pace. A last odd block of 16 steps takes 16 × 8 tiles.
#[inline(always)]
fn matmul_t<const FMA: bool>(x: &[f32], l: &Dense, y: &mut [f32], tp: usize) {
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

#[inline(always)]
fn matmul_tile<const FMA: bool, const B: usize>(x: &[f32], l: &Dense, y: &mut [f32], tp: usize, t0: usize) {
    const RO: usize = 8;
    let (n_in, n_out) = (l.n_in, l.n_out);
    let full = n_out / RO * RO;
    for o0 in (0..full).step_by(RO) {
        // A fixed 8 × (16 B) tile: fully unrolled, so the accumulators live in registers.
        let mut acc = [[[0f32; LANES]; B]; RO];
        for r in 0..RO {
            acc[r] = [[l.b[o0 + r]; LANES]; B];
        }
        for i in 0..n_in {
            let w: &[f32; RO] = l.w[i * n_out + o0..i * n_out + o0 + RO].try_into().expect("8 weights");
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
        for b in 0..B {
            let mut acc = [l.b[o]; LANES];
            for i in 0..n_in {
                let s = i * tp + t0 + b * LANES;
                let xv: &[f32; LANES] = x[s..s + LANES].try_into().expect("16 steps");
                fma16::<FMA>(&mut acc, l.w[i * n_out + o], xv);
            }
            y[o * tp + t0 + b * LANES..o * tp + t0 + (b + 1) * LANES].copy_from_slice(&acc);
        }
    }
}

/// `a += s · x` on 16 lanes (one AVX-512 register).
#[inline(always)]
fn fma16<const FMA: bool>(a: &mut [f32; LANES], s: f32, x: &[f32; LANES]) {
    for k in 0..LANES {
        a[k] = madd::<FMA>(s, x[k], a[k]);
    }
}

/// `h += add` (if any), then LayerNorm over the features of every step, feature-major.
#[inline(always)]
fn residual_norm_t<const FMA: bool>(h: &mut [f32], add: Option<&[f32]>, n: &Norm, tp: usize) {
    let d = n.g.len();
    if let Some(a) = add {
        for (x, &y) in h[..d * tp].iter_mut().zip(&a[..d * tp]) {
            *x += y;
        }
    }
    let inv_d = 1.0 / d as f32;
    for t0 in (0..tp).step_by(LANES) {
        let mut mean = [0f32; LANES];
        for f in 0..d {
            let v = &h[f * tp + t0..f * tp + t0 + LANES];
            for k in 0..LANES {
                mean[k] += v[k];
            }
        }
        for m in mean.iter_mut() {
            *m *= inv_d;
        }
        let mut var = [0f32; LANES];
        for f in 0..d {
            let v = &h[f * tp + t0..f * tp + t0 + LANES];
            for k in 0..LANES {
                let c = v[k] - mean[k];
                var[k] = madd::<FMA>(c, c, var[k]);
            }
        }
        let mut inv = [0f32; LANES];
        for k in 0..LANES {
            inv[k] = 1.0 / (var[k] * inv_d + LN_EPS).sqrt();
        }
        for f in 0..d {
            let (g, b) = (n.g[f], n.b[f]);
            let v = &mut h[f * tp + t0..f * tp + t0 + LANES];
            for k in 0..LANES {
                v[k] = madd::<FMA>((v[k] - mean[k]) * inv[k], g, b);
            }
        }
    }
}

/// Multi-head self-attention on feature-major `qkv` `[3d][Tp]` → `ctx` `[d][Tp]`: sixteen
/// queries at once, one per lane, so the scores, the exponentials, their sum and the weighted
/// values are all lane-wise along the keys — no horizontal reduction. Padded keys (from `valid`
/// on) are skipped: burn's -1e4 fill gives them a weight of exactly 0 too.
///
/// The scores are taken in base 2 (the queries carry log2 e) and softmax needs no pass for the
/// maximum: by Cauchy-Schwarz every score of query i lies within ±b_i = |q_i| max_j |k_j|, so
/// 2^(s - max(0, b_i - 64)) stays inside [2^-126, 2^64] whenever b_i ≤ 95, where the
/// clamp-free [`exp2_near`] is exact to 1e-7 and the sum of ≤ 2^20 terms cannot overflow. Blocks
/// whose bound is larger take the classic two passes (scores and their maximum, then the
/// exponentials). Softmax is shift-invariant, so both give burn's weights.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn attention_t<const FMA: bool, const WIDE: bool>(qkv: &[f32], ctx: &mut [f32], scores: &mut [f32], t: usize, tp: usize, d: usize, heads: usize, valid: usize, scale: f32) {
    // The head size as a constant, so the per-key loops unroll and the queries, sums and
    // accumulators stay in registers.
    match d / heads {
        1 => attention_dk::<FMA, WIDE, 1>(qkv, ctx, scores, t, tp, d, heads, valid, scale),
        2 => attention_dk::<FMA, WIDE, 2>(qkv, ctx, scores, t, tp, d, heads, valid, scale),
        4 => attention_dk::<FMA, WIDE, 4>(qkv, ctx, scores, t, tp, d, heads, valid, scale),
        8 => attention_dk::<FMA, WIDE, 8>(qkv, ctx, scores, t, tp, d, heads, valid, scale),
        16 => attention_dk::<FMA, WIDE, 16>(qkv, ctx, scores, t, tp, d, heads, valid, scale),
        dk => panic!("head size {dk} is not 1, 2, 4, 8 or 16"),
    }
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn attention_dk<const FMA: bool, const WIDE: bool, const DK: usize>(qkv: &[f32], ctx: &mut [f32], scores: &mut [f32], t: usize, tp: usize, d: usize, heads: usize, valid: usize, scale: f32) {
    const BOUND: f32 = 95.0;
    let scale = scale * std::f32::consts::LOG2_E;
    // `scores` holds the head's keys and values packed key-major, `[valid][2 DK]`, so the
    // per-key loops read one contiguous run (broadcast straight from memory), then the scores
    // of the two-pass fallback, `[valid][16]`.
    let (kv, rest) = scores.split_at_mut(valid * 2 * DK);
    let kv: &mut [f32] = kv;
    for h in 0..heads {
        let (qr, kr, vr) = (h * DK, d + h * DK, 2 * d + h * DK);
        for f in 0..DK {
            let (ks, vs) = (&qkv[(kr + f) * tp..(kr + f) * tp + valid], &qkv[(vr + f) * tp..(vr + f) * tp + valid]);
            for ((row, &k), &v) in kv.chunks_exact_mut(2 * DK).zip(ks).zip(vs) {
                row[f] = k;
                row[DK + f] = v;
            }
        }
        // The largest key norm over the real keys, for the score bound.
        let k_max = kv.chunks_exact(2 * DK).map(|row| row[..DK].iter().map(|k| k * k).sum::<f32>()).fold(0f32, |m, v| if v > m { v } else { m }).sqrt();
        for q0 in (0..t).step_by(LANES) {
            let mut q = [[0f32; LANES]; DK];
            let mut q2 = [0f32; LANES];
            for (f, qf) in q.iter_mut().enumerate() {
                let src = &qkv[(qr + f) * tp + q0..(qr + f) * tp + q0 + LANES];
                for l in 0..LANES {
                    qf[l] = src[l] * scale;
                    q2[l] = madd::<FMA>(qf[l], qf[l], q2[l]);
                }
            }
            let mut shift = [0f32; LANES];
            let mut widest = 0f32;
            for l in 0..LANES {
                let b = q2[l].sqrt() * k_max;
                widest = if b > widest { b } else { widest };
                shift[l] = if b > 64.0 { 64.0 - b } else { 0.0 };
            }
            let mut sum = [0f32; LANES];
            let mut acc = [[0f32; LANES]; DK];
            if widest <= BOUND {
                // One pass: score, exponential, sum and weighted values per key.
                for row in kv.chunks_exact(2 * DK) {
                    let mut sc = shift;
                    for f in 0..DK {
                        fma16::<FMA>(&mut sc, row[f], &q[f]);
                    }
                    let p = exp2_lanes::<FMA, WIDE>(&sc);
                    for l in 0..LANES {
                        sum[l] += p[l];
                    }
                    for f in 0..DK {
                        fma16::<FMA>(&mut acc[f], row[DK + f], &p);
                    }
                }
            } else {
                let mut max = [f32::NEG_INFINITY; LANES];
                for (row, sc) in kv.chunks_exact(2 * DK).zip(rest.chunks_exact_mut(LANES)) {
                    let sc: &mut [f32; LANES] = sc.try_into().expect("16 scores");
                    *sc = [0f32; LANES];
                    for f in 0..DK {
                        fma16::<FMA>(sc, row[f], &q[f]);
                    }
                    for l in 0..LANES {
                        max[l] = if sc[l] > max[l] { sc[l] } else { max[l] };
                    }
                }
                for (row, sc) in kv.chunks_exact(2 * DK).zip(rest.chunks_exact(LANES)) {
                    let mut p = [0f32; LANES];
                    for l in 0..LANES {
                        let x = sc[l] - max[l];
                        p[l] = exp2_near::<FMA>(if x > -126.0 { x } else { -126.0 });
                        sum[l] += p[l];
                    }
                    for f in 0..DK {
                        fma16::<FMA>(&mut acc[f], row[DK + f], &p);
                    }
                }
            }
            for (f, af) in acc.iter().enumerate() {
                let dst = &mut ctx[(qr + f) * tp + q0..(qr + f) * tp + q0 + LANES];
                for l in 0..LANES {
                    dst[l] = af[l] / sum[l];
                }
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
kernel_set!(avx512, "avx512", true, true, "avx512f,avx2,fma");
#[cfg(target_arch = "x86_64")]
kernel_set!(avx2, "avx2", true, false, "avx2,fma");
kernel_set!(portable, "portable", false, false);

impl Kernels {
    fn for_this_cpu() -> Kernels {
        #[cfg(target_arch = "x86_64")]
        {
            if std::is_x86_feature_detected!("avx512f") && std::is_x86_feature_detected!("fma") {
                return avx512::SET;
            }
            if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
                return avx2::SET;
            }
        }
        portable::SET
    }
}

impl FastHaptr {
    /// Which kernel set runs here (`avx512`, `avx2` or `portable`).
    pub fn instruction_set(&self) -> &'static str {
        self.kernels.name
    }
}

fn resize(v: &mut Vec<f32>, n: usize) {
    if v.len() != n {
        v.resize(n, 0.0);
    }
}

#[inline(always)]
fn madd<const FMA: bool>(a: f32, b: f32, c: f32) -> f32 {
    if FMA { a.mul_add(b, c) } else { a * b + c }
}

/// `out = b + x · W` for one row: the weights' rows broadcast-added along contiguous outputs.
#[inline(always)]
fn dense_row<const FMA: bool>(l: &Dense, x: &[f32], out: &mut [f32]) {
    out.copy_from_slice(&l.b);
    for (i, &xi) in x.iter().enumerate().take(l.n_in) {
        let w = &l.w[i * l.n_out..(i + 1) * l.n_out];
        for (o, &wv) in out.iter_mut().zip(w) {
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
const EXP2_POLY: [f32; 5] = [9.570_101_7e-3, 5.591_786e-2, 0.240_247_45, 0.693_121_8, 0.999_999_26];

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
    // a_k / √2^k, highest power first.
    const A: [f32; 6] = [5.382_975e-6, 4.889_063_6e-5, 3.800_357_5e-5, 3.277_626_3e-3, 2.114_100_6e-2, 4.986_734_7e-2];
    let a = x.abs();
    let mut p = A[0];
    for c in &A[1..] {
        p = madd::<FMA>(p, a, *c);
    }
    p = madd::<FMA>(p, a, 1.0);
    let p2 = p * p;
    let p4 = p2 * p2;
    let p8 = p4 * p4;
    // p^16 overflows to +inf for |x| beyond ~27, and 1 / inf = 0: erf = 1 there, as it should.
    let h = (0.5 * a) / (p8 * p8);
    let positive = if x > 0.0 { x } else { 0.0 };
    positive - h
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::registry::ModelName;
    use burn::tensor::{Bool, Device, TensorData};

    #[test]
    fn exp_and_gelu_match_the_library_functions() {
        for i in -2000..2000 {
            let x = i as f32 * 0.02;
            let (want, got) = (x.exp(), exp::<false>(x));
            assert!(((got - want) / want).abs() < 3e-7, "exp({x}) = {got}, want {want}");
        }
        assert!(exp::<false>(-200.0) >= 0.0 && exp::<false>(-200.0) < 1e-37);
        for i in -600..600 {
            let x = i as f64 * 0.01;
            let want = 0.5 * x * (1.0 + libm_erf(x / std::f64::consts::SQRT_2));
            let got = gelu::<false>(x as f32) as f64;
            assert!((got - want).abs() < 5e-7 * x.abs().max(1.0), "gelu({x}) = {got}, want {want}");
        }
    }

    #[test]
    fn exp2_near_matches_powf_over_its_range() {
        for i in -12600..=12600 {
            let x = i as f32 * 0.01;
            let (want, got) = (2f64.powf(x as f64), exp2_near::<false>(x) as f64);
            assert!(((got - want) / want).abs() < 3e-6, "2^{x} = {got}, want {want}");
        }
    }

    #[test]
    fn every_kernel_set_this_cpu_runs_gives_the_same_gelu_and_softmax_weights() {
        // The kernels compiled for this CPU (AVX-512 here) against the portable ones.
        let xs: Vec<f32> = (0..4099).map(|i| (i as f32 - 2049.0) * 0.013).chain([40.0, -40.0, 0.0]).collect();
        let mut want = xs.clone();
        unsafe { (portable::SET.gelu)(&mut want) };
        let mut got = xs.clone();
        unsafe { (Kernels::for_this_cpu().gelu)(&mut got) };
        for ((x, a), b) in xs.iter().zip(&got).zip(&want) {
            assert!((a - b).abs() <= 2e-6 * x.abs().max(1.0), "gelu({x}): {a} vs {b}");
        }
        let (t, d, heads) = (37usize, 16usize, 4usize);
        let tp = t.div_ceil(LANES) * LANES;
        let qkv: Vec<f32> = (0..3 * d * tp).map(|i| ((i * 7919) % 1013) as f32 / 300.0 - 1.7).collect();
        let (mut c1, mut c2, mut sc) = (vec![0f32; d * tp], vec![0f32; d * tp], vec![0f32; t * (LANES + 2 * d)]);
        unsafe { (portable::SET.attention)(&qkv, &mut c1, &mut sc, t, tp, d, heads, 30, 0.5) };
        unsafe { (Kernels::for_this_cpu().attention)(&qkv, &mut c2, &mut sc, t, tp, d, heads, 30, 0.5) };
        for (a, b) in c1.iter().zip(&c2) {
            assert!((a - b).abs() < 1e-5, "{a} vs {b}");
        }
    }

    #[test]
    fn attention_equals_softmax_attention_on_both_sides_of_the_score_bound() {
        // Scale 0.5 keeps every score bound small (one pass); scale 30 pushes it past 95 (the
        // two-pass fallback with the maximum). Both against softmax attention in f64.
        let (t, d, heads, valid) = (37usize, 16usize, 4usize, 30usize);
        let (tp, dk) = (t.div_ceil(LANES) * LANES, d / heads);
        let qkv: Vec<f32> = (0..3 * d * tp).map(|i| ((i * 7919) % 1013) as f32 / 300.0 - 1.7).collect();
        for scale in [0.5f32, 30.0] {
            let (mut ctx, mut sc) = (vec![0f32; d * tp], vec![0f32; t * (LANES + 2 * d)]);
            unsafe { (Kernels::for_this_cpu().attention)(&qkv, &mut ctx, &mut sc, t, tp, d, heads, valid, scale) };
            let at = |row: usize, step: usize| qkv[row * tp + step] as f64;
            for h in 0..heads {
                for i in 0..t {
                    let s: Vec<f64> = (0..valid).map(|j| (0..dk).map(|f| at(h * dk + f, i) * at(d + h * dk + f, j)).sum::<f64>() * scale as f64).collect();
                    let max = s.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
                    let w: Vec<f64> = s.iter().map(|v| (v - max).exp()).collect();
                    let total: f64 = w.iter().sum();
                    for f in 0..dk {
                        let want = (0..valid).map(|j| w[j] * at(2 * d + h * dk + f, j)).sum::<f64>() / total;
                        let got = ctx[(h * dk + f) * tp + i] as f64;
                        assert!((got - want).abs() < 2e-5, "scale {scale}, head {h}, query {i}: {got} vs {want}");
                    }
                }
            }
        }
    }

    /// erf by its Taylor series (exact enough for |x| ≤ 4.3 in f64), for the test only.
    fn libm_erf(x: f64) -> f64 {
        if x.abs() > 4.0 {
            return x.signum();
        }
        let (mut term, mut sum) = (x, x);
        for n in 1..200 {
            term *= -x * x / n as f64;
            sum += term / (2 * n + 1) as f64;
        }
        2.0 / std::f64::consts::PI.sqrt() * sum
    }

    fn burn_logits(net: &Classifier, x: &[f32], t: usize, c: usize, valid: usize) -> (Vec<f32>, Option<Vec<f32>>) {
        let device = Device::flex();
        let input = Tensor::<3>::from_data(TensorData::new(x.to_vec(), [1, t, c]), &device);
        let pad = (valid < t).then(|| Tensor::<2, Bool>::from_data(TensorData::new((0..t).map(|s| s >= valid).collect::<Vec<_>>(), [1, t]), &device));
        let (logits, w) = net.forward(input, pad);
        (values(logits), w.map(values))
    }

    #[test]
    fn fast_path_matches_burn_for_every_haptr_size() {
        let _turn = crate::train::training_turn();
        let device = Device::flex();
        device.seed(17);
        for name in ["haptr-light", "haptr2-light", "haptr-base", "haptr2-base", "haptr2-large"] {
            let (t, c) = (48, 6);
            let cfg = ModelName::parse(name).unwrap().config(t, c, 5, vec![vec![0, 1, 2], vec![3, 4, 5]]);
            let net = {
                use burn::module::Module;
                cfg.init(&device).valid()
            };
            let mut fast = FastHaptr::from_classifier(&net).unwrap();
            for (sample, valid) in [(0usize, t), (1, 31)] {
                let x: Vec<f32> = (0..t * c).map(|i| (((i + sample * 977) * 7919) % 1000) as f32 / 400.0 - 1.25).collect();
                let (want, want_w) = burn_logits(&net, &x, t, c, valid);
                let mut w = Vec::new();
                let got = fast.forward(&x, valid, Some(&mut w)).to_vec();
                let diff = got.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
                assert!(diff <= 1e-4, "{name}, {valid} real steps: max |Δ logit| {diff} ({got:?} vs {want:?})");
                if let Some(ww) = want_w {
                    let dw = w.iter().zip(&ww).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
                    assert!(dw <= 1e-5, "{name}: modality weights differ by {dw}");
                }
            }
        }
    }

    #[test]
    fn other_models_have_no_fast_path() {
        let _turn = crate::train::training_turn();
        let net = ModelName::parse("tcn-light").unwrap().config(32, 3, 2, vec![]).init(&Device::flex());
        assert!(FastHaptr::from_classifier(&net).unwrap_err().to_string().contains("HAPTR"));
    }
}
