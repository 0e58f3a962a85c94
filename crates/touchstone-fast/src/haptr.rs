//! HAPTR and HAPTR2 on the CPU: the transformer body with fused attention, and HAPTR2's
//! Modality Attention Layer, all feature-major (one time step per lane).

use super::{
    dense_row, exp, exp2_lanes, exp2_near, fma16, folded_batch_norm, gelu, madd, param, resize, AttnShape, Dense, Kernels, Norm, Packed, LANES,
};
use touchstone_nn::haptr::{Haptr, ModalityAttention};
use touchstone_nn::Classifier;
use touchstone_nn::{ModelError, Result};

#[derive(Debug, Clone)]
struct Layer {
    /// Q, K and V in one `[d][3d]` product.
    qkv: Packed,
    out: Packed,
    norm1: Norm,
    ff1: Packed,
    ff2: Packed,
    norm2: Norm,
}

/// The Modality Attention Layer's weights (HAPTR2).
#[derive(Debug, Clone)]
pub(super) struct Mal {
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
pub(super) struct MalBuffers {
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
pub(super) fn modality_attention<const FMA: bool>(mal: &Mal, input: &mut [f32], t: usize, tp: usize, c: usize, b: &mut MalBuffers) {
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
    projection: Packed,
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
            _ => Err(ModelError::Invalid("not a HAPTR or HAPTR2 network".into())),
        }
    }

    fn build(body: &Haptr, attention: Option<&ModalityAttention>) -> Result<FastHaptr> {
        let d = body.d_model;
        let time = folded_batch_norm(&body.time_norm);
        let seq_len = time.0.len();
        let tp = seq_len.div_ceil(LANES) * LANES;
        let first = body.encoder.layers.first().ok_or_else(|| ModelError::Invalid("HAPTR without encoder layers".into()))?;
        let heads = first.mha.n_heads;
        crate::check_head_size(d, heads)?;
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
                    qkv: Packed::new(&Dense { w, b, n_in: d, n_out: 3 * d }),
                    out: Packed::new(&Dense::from(&l.mha.output)),
                    norm1: Norm::from(&l.norm_1),
                    ff1: Packed::new(&Dense::from(&l.pwff.linear_inner)),
                    ff2: Packed::new(&Dense::from(&l.pwff.linear_outer)),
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
        let projection = Packed::new(&Dense::from(&body.projection));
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

    /// Modalities the Modality Attention Layer weighs (0 for HAPTR).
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
                (k.attention)(&s.qkv, &mut s.ctx, &mut s.scores, AttnShape { t, tp, d, heads, valid, scale });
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

/// `h += add` (if any), then LayerNorm over the features of every step, feature-major.
#[inline(always)]
pub(super) fn residual_norm_t<const FMA: bool>(h: &mut [f32], add: Option<&[f32]>, n: &Norm, tp: usize) {
    let d = n.g.len();
    if let Some(a) = add {
        for (x, &y) in h[..d * tp].iter_mut().zip(&a[..d * tp]) {
            *x += y;
        }
    }
    crate::layer_norm_t::<FMA>(h, &n.g, &n.b, d, tp, None)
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
pub(super) fn attention_t<const FMA: bool, const WIDE: bool>(qkv: &[f32], ctx: &mut [f32], scores: &mut [f32], s: AttnShape) {
    crate::with_head_size!(s.d / s.heads, attention_dk::<FMA, WIDE>(qkv, ctx, scores, s))
}

/// The widest score bound (base 2) a block may have for the one-pass softmax.
pub(super) const SCORE_BOUND: f32 = 95.0;

/// The largest key norm over packed `[keys][2 DK]` rows (each row: the key, then the value), for
/// the score bound.
#[inline(always)]
pub(super) fn key_norm_max<const DK: usize>(kv: &[f32]) -> f32 {
    kv.chunks_exact(2 * DK).map(|row| row[..DK].iter().map(|k| k * k).sum::<f32>()).fold(0f32, |m, v| if v > m { v } else { m }).sqrt()
}

/// W queries from feature-major `qkv` (feature f of the first at `at + f tp`), times `scale`;
/// each one's softmax shift −max(0, b − 64) from its score bound b = |q| · `k_max`, and the
/// block's widest bound (the one-pass softmax holds while it is at most [`SCORE_BOUND`]).
#[inline(always)]
pub(super) fn bounded_queries<const FMA: bool, const W: usize, const DK: usize>(
    qkv: &[f32],
    at: usize,
    tp: usize,
    scale: f32,
    k_max: f32,
) -> ([[f32; W]; DK], [f32; W], f32) {
    let mut q = [[0f32; W]; DK];
    let mut q2 = [0f32; W];
    for (f, qf) in q.iter_mut().enumerate() {
        let src: &[f32; W] = qkv[at + f * tp..at + f * tp + W].try_into().expect("W queries");
        for l in 0..W {
            qf[l] = src[l] * scale;
            q2[l] = madd::<FMA>(qf[l], qf[l], q2[l]);
        }
    }
    let mut shift = [0f32; W];
    let mut widest = 0f32;
    for l in 0..W {
        let b = q2[l].sqrt() * k_max;
        widest = if b > widest { b } else { widest };
        shift[l] = if b > 64.0 { 64.0 - b } else { 0.0 };
    }
    (q, shift, widest)
}

#[inline(always)]
fn attention_dk<const FMA: bool, const WIDE: bool, const DK: usize>(qkv: &[f32], ctx: &mut [f32], scores: &mut [f32], s: AttnShape) {
    let AttnShape { t, tp, d, heads, valid, scale } = s;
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
        let k_max = key_norm_max::<DK>(kv);
        for q0 in (0..t).step_by(LANES) {
            let (q, shift, widest) = bounded_queries::<FMA, LANES, DK>(qkv, qr * tp + q0, tp, scale, k_max);
            let mut sum = [0f32; LANES];
            let mut acc = [[0f32; LANES]; DK];
            if widest <= SCORE_BOUND {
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

impl FastHaptr {
    /// Which kernel set runs here (`avx512`, `avx2` or `portable`).
    pub fn instruction_set(&self) -> &'static str {
        self.kernels.name
    }
}

#[cfg(test)]
mod tests {
    use super::super::{values, Kernels};
    use super::*;
    use burn::tensor::{Bool, Device, Tensor, TensorData};
    use touchstone_nn::registry::ModelName;

    #[test]
    fn attention_equals_softmax_attention_on_both_sides_of_the_score_bound() {
        // Scale 0.5 keeps every score bound small (one pass); scale 30 pushes it past 95 (the
        // two-pass fallback with the maximum). Both against softmax attention in f64.
        let (t, d, heads, valid) = (37usize, 16usize, 4usize, 30usize);
        let (tp, dk) = (t.div_ceil(LANES) * LANES, d / heads);
        let qkv: Vec<f32> = (0..3 * d * tp).map(|i| ((i * 7919) % 1013) as f32 / 300.0 - 1.7).collect();
        for scale in [0.5f32, 30.0] {
            let (mut ctx, mut sc) = (vec![0f32; d * tp], vec![0f32; t * (LANES + 2 * d)]);
            unsafe { (Kernels::for_this_cpu().attention)(&qkv, &mut ctx, &mut sc, AttnShape { t, tp, d, heads, valid, scale }) };
            let at = |row: usize, step: usize| qkv[row * tp + step] as f64;
            for h in 0..heads {
                for i in 0..t {
                    let s: Vec<f64> =
                        (0..valid).map(|j| (0..dk).map(|f| at(h * dk + f, i) * at(d + h * dk + f, j)).sum::<f64>() * scale as f64).collect();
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

    fn burn_logits(net: &Classifier, x: &[f32], t: usize, c: usize, valid: usize) -> (Vec<f32>, Option<Vec<f32>>) {
        let device = Device::flex();
        let input = Tensor::<3>::from_data(TensorData::new(x.to_vec(), [1, t, c]), &device);
        let pad = (valid < t).then(|| Tensor::<2, Bool>::from_data(TensorData::new((0..t).map(|s| s >= valid).collect::<Vec<_>>(), [1, t]), &device));
        let (logits, w) = net.forward(input, pad);
        (values(logits), w.map(values))
    }

    #[test]
    fn fast_path_matches_burn_for_every_haptr_size() {
        let _turn = touchstone_nn::training_turn();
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
}
