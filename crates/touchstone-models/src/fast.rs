//! A single-sample CPU inference path for HAPTR and HAPTR2, built from a trained model's weights.
//!
//! burn's forward pass costs about 1.9 ms per HAPTR2-Light sample here: some hundred tensor ops,
//! each allocating and dispatching, for only ~3.3 M multiply-adds. This path runs the same
//! network as plain loops over preallocated buffers: weights in `[in][out]` rows so every
//! matrix product is a broadcast-and-add along contiguous outputs, keys and values stored
//! transposed per head so attention scores, softmax and context run along contiguous steps,
//! and reductions kept in 16 independent lanes so the compiler vectorises them without
//! reordering a sum it must keep. exp and erf are branch-free polynomials (max relative error
//! about 2e-7 and 1.5e-7), so they vectorise too. The kernels are compiled for AVX-512, for
//! AVX2 + FMA and for plain x86-64, and picked at run time.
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
    key: Dense,
    value: Dense,
    output: Dense,
}

/// Every buffer one forward pass needs, allocated once.
#[derive(Debug, Clone, Default)]
struct Scratch {
    input: Vec<f32>,
    squeezed: Vec<f32>,
    mq: Vec<f32>,
    mk: Vec<f32>,
    mv: Vec<f32>,
    mw: Vec<f32>,
    matt: Vec<f32>,
    h: Vec<f32>,
    qkv: Vec<f32>,
    kt: Vec<f32>,
    vt: Vec<f32>,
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
            key: Dense::from(&a.key),
            value: Dense::from(&a.value),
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
            positions: body.positions[..seq_len * d].to_vec(),
            layers,
            final_norm: Norm::from(&body.final_norm),
            time_scale: time.0,
            time_shift: time.1,
            head: Dense::from(&body.head),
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
        #[cfg(target_arch = "x86_64")]
        {
            if std::is_x86_feature_detected!("avx512f") && std::is_x86_feature_detected!("fma") {
                // SAFETY: the CPU has the features the function is compiled for (checked above).
                unsafe { self.forward_avx512(x, valid) };
                return self.finish(weights);
            }
            if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
                // SAFETY: as above.
                unsafe { self.forward_avx2(x, valid) };
                return self.finish(weights);
            }
        }
        self.forward_body::<false>(x, valid);
        self.finish(weights)
    }

    fn finish(&self, weights: Option<&mut Vec<f32>>) -> &[f32] {
        if let Some(w) = weights {
            w.clear();
            w.extend_from_slice(&self.scratch.mw);
        }
        &self.scratch.logits
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx2,fma")]
    unsafe fn forward_avx512(&mut self, x: &[f32], valid: usize) {
        self.forward_body::<true>(x, valid)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn forward_avx2(&mut self, x: &[f32], valid: usize) {
        self.forward_body::<true>(x, valid)
    }

    #[inline(always)]
    fn forward_body<const FMA: bool>(&mut self, x: &[f32], valid: usize) {
        let (t, c, d) = (self.seq_len, self.channels, self.d);
        let s = &mut self.scratch;
        // ---- HAPTR2: the Modality Attention Layer → the body's input [T][C + M] ----
        let f_in = self.projection.n_in;
        resize(&mut s.input, t * f_in);
        match &self.mal {
            None => s.input.copy_from_slice(x),
            Some(mal) => {
                let m = mal.squeeze.len();
                resize(&mut s.squeezed, m * t);
                for (k, (chs, w, b, scale, shift)) in mal.squeeze.iter().enumerate() {
                    for step in 0..t {
                        let row = &x[step * c..(step + 1) * c];
                        let mut z = *b;
                        for (wi, &ch) in w.iter().zip(chs) {
                            z = madd::<FMA>(*wi, row[ch], z);
                        }
                        s.squeezed[k * t + step] = gelu::<FMA>(madd::<FMA>(z, *scale, *shift));
                    }
                }
                // Queries per step [T][M] (from the squeezed column at each step); keys and values
                // per modality [M][M] (from its whole squeezed series).
                resize(&mut s.mq, t * m);
                resize(&mut s.tmp, m);
                for step in 0..t {
                    for k in 0..m {
                        s.tmp[k] = s.squeezed[k * t + step];
                    }
                    dense_row::<FMA>(&mal.query, &s.tmp, &mut s.mq[step * m..(step + 1) * m]);
                }
                resize(&mut s.mk, m * m);
                resize(&mut s.mv, m * m);
                for k in 0..m {
                    dense_row::<FMA>(&mal.key, &s.squeezed[k * t..(k + 1) * t], &mut s.mk[k * m..(k + 1) * m]);
                    dense_row::<FMA>(&mal.value, &s.squeezed[k * t..(k + 1) * t], &mut s.mv[k * m..(k + 1) * m]);
                }
                resize(&mut s.mw, t * m);
                resize(&mut s.matt, m);
                let inv = 1.0 / (m as f32).sqrt();
                for step in 0..t {
                    let w = &mut s.mw[step * m..(step + 1) * m];
                    for k in 0..m {
                        w[k] = dot::<FMA>(&s.mq[step * m..(step + 1) * m], &s.mk[k * m..(k + 1) * m]) * inv;
                    }
                    softmax_in_place::<FMA>(w);
                    s.matt.iter_mut().for_each(|v| *v = 0.0);
                    for (k, &wk) in w.iter().enumerate() {
                        for (a, &v) in s.matt.iter_mut().zip(&s.mv[k * m..(k + 1) * m]) {
                            *a = madd::<FMA>(wk, v, *a);
                        }
                    }
                    let row = &mut s.input[step * f_in..(step + 1) * f_in];
                    row[..c].copy_from_slice(&x[step * c..(step + 1) * c]);
                    dense_row::<FMA>(&mal.output, &s.matt, &mut row[c..]);
                }
            }
        }
        // ---- The body: projection, LayerNorm, positions ----
        resize(&mut s.h, t * d);
        for step in 0..t {
            let out = &mut s.h[step * d..(step + 1) * d];
            dense_row::<FMA>(&self.projection, &s.input[step * f_in..(step + 1) * f_in], out);
            layer_norm(out, &self.projection_norm);
            for (o, p) in out.iter_mut().zip(&self.positions[step * d..(step + 1) * d]) {
                *o += p;
            }
        }
        // ---- Post-norm encoder layers ----
        let heads = self.heads;
        let dk = d / heads;
        let scale = 1.0 / (dk as f32).sqrt();
        resize(&mut s.qkv, t * 3 * d);
        resize(&mut s.kt, d * t);
        resize(&mut s.vt, d * t);
        resize(&mut s.scores, t);
        resize(&mut s.ctx, t * d);
        resize(&mut s.tmp, d.max(self.layers.first().map_or(0, |l| l.ff1.n_out)));
        resize(&mut s.ff, d);
        for layer in &self.layers {
            for step in 0..t {
                dense_row::<FMA>(&layer.qkv, &s.h[step * d..(step + 1) * d], &mut s.qkv[step * 3 * d..(step + 1) * 3 * d]);
            }
            // Keys and values transposed, `[d][T]`: feature f of head h is row h * dk + f.
            for step in 0..t {
                let row = &s.qkv[step * 3 * d..(step + 1) * 3 * d];
                for f in 0..d {
                    s.kt[f * t + step] = row[d + f];
                    s.vt[f * t + step] = row[2 * d + f];
                }
            }
            for step in 0..t {
                for h in 0..heads {
                    let q = &s.qkv[step * 3 * d + h * dk..step * 3 * d + (h + 1) * dk];
                    let sc = &mut s.scores[..t];
                    sc.iter_mut().for_each(|v| *v = 0.0);
                    for (f, &qf) in q.iter().enumerate() {
                        let k = &s.kt[(h * dk + f) * t..(h * dk + f + 1) * t];
                        for (a, &kv) in sc.iter_mut().zip(k) {
                            *a = madd::<FMA>(qf * scale, kv, *a);
                        }
                    }
                    // Padded keys: burn fills their scores with -1e4 (not -inf).
                    sc[valid..].iter_mut().for_each(|v| *v = -1.0e4);
                    softmax_in_place::<FMA>(sc);
                    for f in 0..dk {
                        s.ctx[step * d + h * dk + f] = dot::<FMA>(sc, &s.vt[(h * dk + f) * t..(h * dk + f + 1) * t]);
                    }
                }
            }
            for step in 0..t {
                let hrow = &mut s.h[step * d..(step + 1) * d];
                dense_row::<FMA>(&layer.out, &s.ctx[step * d..(step + 1) * d], &mut s.ff[..d]);
                for (a, &b) in hrow.iter_mut().zip(&s.ff[..d]) {
                    *a += b;
                }
                layer_norm(hrow, &layer.norm1);
                let inner = &mut s.tmp[..layer.ff1.n_out];
                dense_row::<FMA>(&layer.ff1, hrow, inner);
                inner.iter_mut().for_each(|v| *v = gelu::<FMA>(*v));
                dense_row::<FMA>(&layer.ff2, inner, &mut s.ff[..d]);
                for (a, &b) in hrow.iter_mut().zip(&s.ff[..d]) {
                    *a += b;
                }
                layer_norm(hrow, &layer.norm2);
            }
        }
        // ---- Final norm, mean over features, BatchNorm over steps, classifier ----
        resize(&mut s.per_step, t);
        for step in 0..t {
            let row = &mut s.h[step * d..(step + 1) * d];
            layer_norm(row, &self.final_norm);
            let mean = if step < valid { row.iter().sum::<f32>() / d as f32 } else { 0.0 };
            s.per_step[step] = madd::<FMA>(mean, self.time_scale[step], self.time_shift[step]);
        }
        resize(&mut s.logits, self.head.n_out);
        dense_row::<FMA>(&self.head, &s.per_step, &mut s.logits);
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

/// Σ a·b in 16 independent lanes (vectorisable without reassociating one running sum).
#[inline(always)]
fn dot<const FMA: bool>(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0f32; LANES];
    let (ca, cb) = (a.chunks_exact(LANES), b.chunks_exact(LANES));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for l in 0..LANES {
            acc[l] = madd::<FMA>(x[l], y[l], acc[l]);
        }
    }
    let mut sum: f32 = acc.iter().sum();
    for (x, y) in ra.iter().zip(rb) {
        sum = madd::<FMA>(*x, *y, sum);
    }
    sum
}

#[inline(always)]
fn lane_max(v: &[f32]) -> f32 {
    let mut acc = [f32::NEG_INFINITY; LANES];
    let c = v.chunks_exact(LANES);
    let r = c.remainder();
    for x in c {
        for l in 0..LANES {
            acc[l] = if x[l] > acc[l] { x[l] } else { acc[l] };
        }
    }
    acc.iter().chain(r).fold(f32::NEG_INFINITY, |m, &x| if x > m { x } else { m })
}

#[inline(always)]
fn softmax_in_place<const FMA: bool>(v: &mut [f32]) {
    let max = lane_max(v);
    let mut acc = [0f32; LANES];
    let mut chunks = v.chunks_exact_mut(LANES);
    for x in &mut chunks {
        for l in 0..LANES {
            x[l] = exp::<FMA>(x[l] - max);
            acc[l] += x[l];
        }
    }
    let mut sum: f32 = acc.iter().sum();
    for x in chunks.into_remainder() {
        *x = exp::<FMA>(*x - max);
        sum += *x;
    }
    let inv = 1.0 / sum;
    v.iter_mut().for_each(|x| *x *= inv);
}

/// e^x, branch-free: x = n ln 2 + r with |r| ≤ ln2 / 2 (Cody-Waite), e^r by a degree-6
/// polynomial, 2^n through the exponent bits. Relative error below 2e-7 on [-87, 88].
#[inline(always)]
fn exp<const FMA: bool>(x: f32) -> f32 {
    let x = x.clamp(-87.0, 88.0);
    // Round to nearest by the 1.5 × 2^23 trick (vectorises, unlike `round`).
    let n = madd::<FMA>(x, std::f32::consts::LOG2_E, 12_582_912.0) - 12_582_912.0;
    let r = madd::<FMA>(n, -0.693_145_75, x);
    let r = madd::<FMA>(n, -1.428_606_8e-6, r);
    let mut p = 1.0 / 720.0;
    p = madd::<FMA>(p, r, 1.0 / 120.0);
    p = madd::<FMA>(p, r, 1.0 / 24.0);
    p = madd::<FMA>(p, r, 1.0 / 6.0);
    p = madd::<FMA>(p, r, 0.5);
    p = madd::<FMA>(p, r, 1.0);
    p = madd::<FMA>(p, r, 1.0);
    p * f32::from_bits(((n as i32 + 127) as u32) << 23)
}

/// GELU with the exact erf form burn uses, erf by Abramowitz & Stegun 7.1.26 (|error| < 1.5e-7).
#[inline(always)]
fn gelu<const FMA: bool>(x: f32) -> f32 {
    let z = x * std::f32::consts::FRAC_1_SQRT_2;
    let a = z.abs();
    let t = 1.0 / madd::<FMA>(0.327_591_1, a, 1.0);
    let mut p = 1.061_405_4;
    p = madd::<FMA>(p, t, -1.453_152_1);
    p = madd::<FMA>(p, t, 1.421_413_8);
    p = madd::<FMA>(p, t, -0.284_496_74);
    p = madd::<FMA>(p, t, 0.254_829_6);
    let erf_abs = 1.0 - p * t * exp::<FMA>(-a * a);
    let erf = erf_abs.copysign(z);
    0.5 * x * (1.0 + erf)
}

/// LayerNorm of one row in place (biased variance, as burn).
#[inline(always)]
fn layer_norm(row: &mut [f32], n: &Norm) {
    let len = row.len() as f32;
    let mean = row.iter().sum::<f32>() / len;
    let var = row.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>() / len;
    let inv = 1.0 / (var + LN_EPS).sqrt();
    for ((v, g), b) in row.iter_mut().zip(&n.g).zip(&n.b) {
        *v = (*v - mean) * inv * g + b;
    }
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
