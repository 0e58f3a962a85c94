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
//! - the forward attention never stores its `[T, T]` weights, only each query's log-sum-exp;
//!   the backward recomputes them once per head (queries along the lanes), accumulating the
//!   query gradients in registers and keeping dS and the dropped weights of that head for the
//!   key and value gradients (dot products along the queries);
//! - dropout masks are a hash of (step seed, site, sample, element), so the backward pass
//!   recomputes them instead of storing them, and a seed gives the same masks on any machine;
//! - BatchNorm (over the time steps before the classifier, and HAPTR2's per-modality squeeze)
//!   is the only coupling between samples: the batch runs in stages around it.
//!
//! Gradients equal burn's autodiff (tests: every parameter, padded and unpadded batches,
//! running statistics included).

use crate::params::FlatParams;
use crate::{exp, gelu, madd, resize, AttnShape, Packed, LANES};
use touchstone_nn::Classifier;
use touchstone_nn::{ModelError, Result};

mod attention;
mod kernels;
mod mal;
mod masks;
mod sample;

use attention::*;
use kernels::*;
use mal::*;
use masks::*;
use sample::*;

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
    /// The feed-forward's dropped-out activations, mask · gelu(u) `[ff][Tp]` (u its
    /// pre-activation), and their derivative w.r.t. u, mask · gelu'(u).
    g: Vec<f32>,
    gd: Vec<f32>,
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
    /// One sample's tempered old-class exponentials (the distillation term).
    soft: Vec<f32>,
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
    /// `[B][T * C]` standardised samples, end-padded.
    pub x: &'a [f32],
    /// Real steps of each sample.
    pub valid: &'a [usize],
    /// Class of each sample.
    pub labels: &'a [usize],
    /// Soft targets on the first classes to keep the logits close to (knowledge distillation,
    /// Hinton et al. 2015, as learning without forgetting uses it, Li & Hoiem 2016).
    pub distill: Option<Distill<'a>>,
}

/// A teacher's soft targets for a batch: `targets` `[B][K_old]`, each row the teacher's
/// probabilities over the first `K_old` classes at `temperature` (a row of NaN: no term for
/// that sample). The loss adds
/// `strength · τ² · KL(target ‖ softmax(logits[..K_old] / τ))`, averaged over the batch.
#[derive(Debug, Clone, Copy)]
pub struct Distill<'a> {
    /// `[B][K_old]` probabilities, rows summing to 1.
    pub targets: &'a [f32],
    /// Temperature τ of both softmaxes.
    pub temperature: f32,
    /// Weight of the term beside the cross-entropy.
    pub strength: f32,
}

/// What a step reports: the batch's mean loss and how many predictions were right.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepResult {
    /// The batch's mean loss.
    pub loss: f64,
    /// Correct predictions in the batch.
    pub correct: usize,
}

/// AdamW exactly as burn 0.22 runs it (β 0.9 / 0.999, ε 1e-5, decoupled decay, bias-corrected
/// moments; gradients clipped by each tensor's own L2 norm first).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AdamState {
    /// Steps taken (for the bias correction).
    pub time: u32,
    /// First moments, one per parameter.
    pub m: Vec<f32>,
    /// Second moments, one per parameter.
    pub v: Vec<f32>,
}

/// HAPTR or HAPTR2 being trained on the CPU.
#[derive(Debug, Clone)]
pub struct FastTrainer {
    dims: Dims,
    dropout: f32,
    /// The network's parameters, flat.
    pub params: FlatParams,
    /// The last step's gradients, one per parameter.
    pub grads: Vec<f32>,
    at: At,
    positions: Vec<f32>,
    proj: Packed,
    proj_t: Packed,
    packs: Vec<LayerPacks>,
    caches: Vec<SampleCache>,
    work: Work,
    /// The optimiser's state.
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
        crate::check_head_size(d, heads)?;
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
        let result = self.head_and_loss(b, batch.labels, class_weights, batch.distill, &masks);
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
    fn head_and_loss(&mut self, b: usize, labels: &[usize], class_weights: Option<&[f32]>, distill: Option<Distill>, masks: &Masks) -> StepResult {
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
        let soft = &mut h.soft;
        // The cross-entropy is a class-weighted mean (divided by the weights' sum at the end),
        // the distillation a plain mean over the batch.
        let (mut loss, mut distill_loss, mut correct) = (0f64, 0f64, 0usize);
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
            // The distillation term reads the logits before they become gradients (into `soft`,
            // reused: no allocation per sample).
            let target = distill.and_then(|d| {
                let k_old = d.targets.len() / b;
                let (q, tau) = (&d.targets[s * k_old..(s + 1) * k_old], d.temperature);
                // A row of NaN: no target for this sample.
                if q.first().is_none_or(|v| v.is_nan()) {
                    return None;
                }
                let scaled_max = row[..k_old].iter().fold(f32::NEG_INFINITY, |a, &v| a.max(v / tau));
                soft.clear();
                soft.extend(row[..k_old].iter().map(|&v| (v / tau - scaled_max).exp()));
                let z: f32 = soft.iter().sum();
                let kl: f32 = q.iter().zip(soft.iter()).filter(|(&qi, _)| qi > 0.0).map(|(&qi, &pi)| qi * (qi.ln() - (pi / z).ln())).sum();
                distill_loss += (d.strength * tau * tau * kl / b as f32) as f64;
                Some((d, q, z))
            });
            for (o, r) in row.iter_mut().enumerate() {
                let prob = (*r - max).exp() / sum;
                *r = w * (prob - if o == y { 1.0 } else { 0.0 }) / total_w;
            }
            // d/dlogit of strength · τ² · KL / B: strength · τ · (p − q) / B.
            if let Some((d, q, z)) = target {
                let tau = d.temperature;
                row.iter_mut().zip(soft.iter()).zip(q).for_each(|((r, &pi), &qi)| *r += d.strength * tau * (pi / z - qi) / b as f32);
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
        StepResult { loss: loss / total_w as f64 + distill_loss, correct }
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
pub fn step_throughput(cfg: &touchstone_nn::registry::ModelConfig, batch: usize, steps: usize, seed: u64) -> Option<f64> {
    let touchstone_nn::registry::ModelConfig::Haptr(h) = cfg else { return None };
    let device = burn::tensor::Device::flex();
    let net = {
        let _turn = touchstone_nn::training_turn();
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
        tr.forward_backward(&StepBatch { x: &x, valid: &valid, labels: &labels, distill: None }, None, i as u64).ok()?;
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

#[cfg(test)]
mod tests;
