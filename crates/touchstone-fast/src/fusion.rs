//! The fusion models on the CPU: one encoder per modality (series: strided convolutions and an
//! LSTM read at the last real step; static readings: an MLP; images: 2-D convolutions and an
//! MLP) to a latent, then the Late, MoE, Mid or LMF head.

use super::seq::{mlp, Conv, ConvScratch, Fc, Feat, Rnn, RnnScratch};
use super::{param, resize, Dense, Input, Kernels};
use touchstone_nn::fusion::{Fusion, FusionHead, ModalityEncoder};
use touchstone_nn::{ModelError, Result};

#[derive(Debug, Clone)]
enum Encoder {
    Series { convs: Vec<Conv>, lstm: Rnn, head: Vec<Fc> },
    Static { layers: Vec<Fc> },
    Image { convs: Vec<Conv>, head: Vec<Fc>, height: usize, width: usize },
}

#[derive(Debug, Clone)]
enum Head {
    Late(Vec<Dense>),
    Moe {
        experts: Vec<Dense>,
        gate: Vec<Fc>,
    },
    Mid(Vec<Fc>),
    /// Per modality `[R][d + 1][K]`, the rank weights `[R]` and the bias `[K]`.
    Lmf {
        factors: Vec<Vec<f32>>,
        rank_weights: Vec<f32>,
        bias: Vec<f32>,
    },
}

#[derive(Debug, Clone, Default)]
struct Scratch {
    x: Feat,
    a: Feat,
    col: ConvScratch,
    rnn: RnnScratch,
    v1: Vec<f32>,
    v2: Vec<f32>,
    /// Every modality's latent, side by side `[M · latent]`.
    latents: Vec<f32>,
    /// Per-modality outputs `[K]` (Late, MoE experts, LMF projections).
    part: Vec<f32>,
    gate: Vec<f32>,
    lmf: Vec<f32>,
    out: Vec<f32>,
}

/// A fusion model (Late, MoE, Mid or LMF), ready for single-sample inference on the CPU.
#[derive(Debug, Clone)]
pub struct FastFusion {
    encoders: Vec<Encoder>,
    /// The signal's channel groups (the first encoders); the rest read the streams in order.
    channels: Vec<Vec<usize>>,
    head: Head,
    latent: usize,
    kernels: Kernels,
    scratch: Scratch,
}

impl FastFusion {
    /// The fast path of fusion model `f` (its weights copied out).
    pub fn new(f: &Fusion) -> Result<FastFusion> {
        let fc = |l: &burn::nn::Linear, relu| Fc::new(l, relu);
        let encoders = f
            .encoders
            .iter()
            .map(|e| {
                Ok(match e {
                    ModalityEncoder::Series(s) => Encoder::Series {
                        convs: s.convs.iter().map(|c| Conv::conv1d(c, None, true)).collect::<Result<_>>()?,
                        lstm: Rnn::lstm(&s.lstm)?,
                        head: vec![fc(&s.fc, true), fc(&s.out, false)],
                    },
                    ModalityEncoder::Static(s) => {
                        Encoder::Static { layers: s.layers.iter().map(|l| fc(l, true)).chain([fc(&s.out, false)]).collect() }
                    }
                    ModalityEncoder::Image(i) => Encoder::Image {
                        convs: i.convs.iter().map(|c| Conv::conv2d(c, None, true)).collect::<Result<_>>()?,
                        head: vec![fc(&i.fc, true), fc(&i.out, false)],
                        height: i.height,
                        width: i.width,
                    },
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let head = match &f.head {
            FusionHead::Late(h) => Head::Late(h.heads.iter().map(Dense::from).collect()),
            FusionHead::Moe(h) => {
                let n = h.gate.len();
                Head::Moe {
                    experts: h.experts.iter().map(Dense::from).collect(),
                    gate: h.gate.iter().enumerate().map(|(i, l)| fc(l, i + 1 < n)).collect(),
                }
            }
            FusionHead::Mid(h) => Head::Mid(vec![fc(&h.fc, true), fc(&h.out, false)]),
            FusionHead::Lmf(l) => {
                Head::Lmf { factors: l.factors.iter().map(param).collect(), rank_weights: param(&l.rank_weights), bias: param(&l.bias) }
            }
        };
        // Every encoder ends in the latent: the width of its last layer.
        let latent = match encoders.first() {
            Some(Encoder::Series { head, .. } | Encoder::Image { head, .. }) | Some(Encoder::Static { layers: head }) => {
                head.last().map(|l| l.l.n_out)
            }
            None => None,
        }
        .ok_or_else(|| ModelError::Invalid("a fusion model without modalities".into()))?;
        Ok(FastFusion { encoders, channels: f.channels.clone(), head, latent, kernels: Kernels::for_this_cpu(), scratch: Scratch::default() })
    }

    /// Modalities (encoders).
    pub fn n_modalities(&self) -> usize {
        self.encoders.len()
    }

    /// The instruction set its kernels use (`avx512`, `avx2` or `portable`).
    pub fn instruction_set(&self) -> &'static str {
        self.kernels.name
    }

    /// Whether the gate's weights come out (MoE).
    pub fn has_gate(&self) -> bool {
        matches!(self.head, Head::Moe { .. })
    }

    /// Logits `[K]` of one sample: the signal, then each stream; the MoE gate's `[M]` weights
    /// into `weights` when given.
    pub fn forward(&mut self, signal: Input, streams: &[Input], weights: Option<&mut Vec<f32>>) -> &[f32] {
        let k = self.kernels;
        let (d, n_sig) = (self.latent, self.channels.len());
        assert_eq!(streams.len() + n_sig, self.encoders.len(), "one input per modality");
        let s = &mut self.scratch;
        resize(&mut s.latents, d * self.encoders.len());
        for (m, enc) in self.encoders.iter().enumerate() {
            // The signal's channel groups, then the streams (all their channels).
            let (input, channels) = if m < n_sig { (signal, Some(self.channels[m].as_slice())) } else { (streams[m - n_sig], None) };
            let c = input.x.len() / input.steps.max(1);
            match enc {
                Encoder::Series { convs, lstm, head } => {
                    // Only the real steps: burn zeroes the padding after every (stride-2, zero-
                    // padded) convolution and reads the LSTM at the last real step, which is
                    // exactly this shorter sequence with its own zero padding.
                    s.x.load(input.x, c, channels, input.valid.clamp(1, input.steps));
                    for conv in convs {
                        conv.forward_1d(k, &s.x, &mut s.col, &mut s.a);
                        std::mem::swap(&mut s.x, &mut s.a);
                    }
                    lstm.run(k, &s.x, false, &mut s.rnn, None);
                    s.v1.clear();
                    s.v1.extend_from_slice(&s.rnn.h);
                    mlp(k, head, &mut s.v1, &mut s.v2);
                }
                Encoder::Static { layers } => {
                    s.v1.clear();
                    match channels {
                        Some(ch) => s.v1.extend(ch.iter().map(|&i| input.x[i])),
                        None => s.v1.extend_from_slice(input.x),
                    }
                    mlp(k, layers, &mut s.v1, &mut s.v2);
                }
                Encoder::Image { convs, head, height, width } => {
                    s.x.load(input.x, c, None, height * width);
                    let mut hw = (*height, *width);
                    for conv in convs {
                        hw = conv.forward(k, &s.x, hw, &mut s.col, &mut s.a);
                        std::mem::swap(&mut s.x, &mut s.a);
                    }
                    // Flattened as burn's [F, H, W].
                    s.v1.clear();
                    for r in 0..s.x.rows {
                        s.v1.extend_from_slice(s.x.row(r));
                    }
                    mlp(k, head, &mut s.v1, &mut s.v2);
                }
            }
            s.latents[m * d..(m + 1) * d].copy_from_slice(&s.v1[..d]);
        }
        match &self.head {
            Head::Late(heads) => {
                s.out.clear();
                for (m, h) in heads.iter().enumerate() {
                    resize(&mut s.part, h.n_out);
                    // SAFETY (every kernel call): `kernels` was chosen for this CPU's features.
                    unsafe { (k.dense)(h, &s.latents[m * d..(m + 1) * d], &mut s.part) };
                    add_into(&mut s.out, &s.part, 1.0);
                }
            }
            Head::Moe { experts, gate } => {
                s.v1.clear();
                s.v1.extend_from_slice(&s.latents);
                mlp(k, gate, &mut s.v1, &mut s.v2);
                softmax(&mut s.v1);
                s.gate.clear();
                s.gate.extend_from_slice(&s.v1);
                s.out.clear();
                for (m, e) in experts.iter().enumerate() {
                    resize(&mut s.part, e.n_out);
                    unsafe { (k.dense)(e, &s.latents[m * d..(m + 1) * d], &mut s.part) };
                    add_into(&mut s.out, &s.part, s.gate[m]);
                }
            }
            Head::Mid(layers) => {
                s.v1.clear();
                s.v1.extend_from_slice(&s.latents);
                mlp(k, layers, &mut s.v1, &mut s.v2);
                s.out.clear();
                s.out.extend_from_slice(&s.v1);
            }
            Head::Lmf { factors, rank_weights, bias } => {
                // fused[r][o] = Π_m Σ_i (z_m, 1)[i] W_m[r][i][o]; out = Σ_r λ_r fused[r] + b.
                let (rank, kk) = (rank_weights.len(), bias.len());
                s.lmf.clear();
                s.lmf.resize(rank * kk, 1.0);
                for (m, w) in factors.iter().enumerate() {
                    let z = &s.latents[m * d..(m + 1) * d];
                    for r in 0..rank {
                        let wr = &w[r * (d + 1) * kk..(r + 1) * (d + 1) * kk];
                        // The appended 1 picks the last row.
                        s.part.clear();
                        s.part.extend_from_slice(&wr[d * kk..(d + 1) * kk]);
                        for (i, &zi) in z.iter().enumerate() {
                            for (p, &wv) in s.part.iter_mut().zip(&wr[i * kk..(i + 1) * kk]) {
                                *p += zi * wv;
                            }
                        }
                        for (f, &p) in s.lmf[r * kk..(r + 1) * kk].iter_mut().zip(&s.part) {
                            *f *= p;
                        }
                    }
                }
                s.out.clear();
                s.out.extend_from_slice(bias);
                for (r, &lam) in rank_weights.iter().enumerate() {
                    for (o, &f) in s.out.iter_mut().zip(&s.lmf[r * kk..(r + 1) * kk]) {
                        *o += lam * f;
                    }
                }
            }
        }
        if let Some(w) = weights {
            w.clear();
            w.extend_from_slice(&s.gate);
        }
        &self.scratch.out
    }
}

/// `acc += s · v` (`acc` starts empty: then it becomes `s · v`).
fn add_into(acc: &mut Vec<f32>, v: &[f32], s: f32) {
    if acc.is_empty() {
        acc.resize(v.len(), 0.0);
    }
    for (a, &x) in acc.iter_mut().zip(v) {
        *a += s * x;
    }
}

fn softmax(v: &mut [f32]) {
    let max = v.iter().fold(f32::NEG_INFINITY, |m, &x| m.max(x));
    let mut sum = 0.0;
    for x in v.iter_mut() {
        *x = (*x - max).exp();
        sum += *x;
    }
    v.iter_mut().for_each(|x| *x /= sum);
}
