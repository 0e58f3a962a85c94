//! Multi-modal fusion (thesis sections 4.4.3 and 7.1, figure 4.3): one encoder per modality to a
//! small latent vector, then one of four ways to combine them.
//!
//! - [`FusionMethod::Late`]: a linear head per modality gives logits; the logits are summed.
//! - [`FusionMethod::Moe`]: as Late, with a gating MLP (128, 64, M) over all latents whose softmax
//!   weights mix the per-modality logits; the weights are an output (`modality_weights`).
//! - [`FusionMethod::Mid`]: the latents concatenated, an MLP head.
//! - [`FusionMethod::Lmf`]: Low-rank Multimodal Fusion (Liu et al., ACL 2018): each latent is
//!   extended with a constant 1, projected by `rank` modality-specific factors, the projections
//!   multiplied element-wise across modalities and summed over the rank. This equals a linear map
//!   of the outer product of the extended latents (the tensor fusion of Zadeh et al. 2017) whose
//!   weight tensor has CP rank `rank`, without ever forming that tensor.
//!
//! Encoders: a time series (more than one step) goes through 3 × Conv1d (64 filters, kernel 5,
//! stride 2, ReLU) → LSTM (32) → FC 128 → FC latent, reading the LSTM at each sequence's last
//! real step; a static reading (one step, e.g. a BioTac snapshot) through an MLP 128-128-latent;
//! an image through 2 × Conv2d (64 filters, 5×5, stride 2, ReLU) → FC 128 → FC latent.
//! Each modality is read at its own length: nothing is resampled inside the model.

use burn::config::Config;
use burn::module::{Module, Param};
use burn::nn::conv::{Conv1d, Conv1dConfig, Conv2d, Conv2dConfig};
use burn::nn::{Dropout, DropoutConfig, Initializer, Linear, LinearConfig, Lstm, LstmConfig, PaddingConfig1d, PaddingConfig2d};
use burn::tensor::activation::{relu, softmax};
use burn::tensor::{Bool, Device, Int, Tensor, TensorData};
use serde::{Deserialize, Serialize};

/// How the modality encoders' latents are combined (thesis chapter 7).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FusionMethod {
    /// Late fusion: one linear head per modality, logits summed.
    Late,
    /// Mixture of experts: per-modality heads mixed by a learned gate.
    Moe,
    /// Mid fusion: latents concatenated, then an MLP.
    Mid,
    /// Low-rank multimodal fusion (Liu et al., 2018).
    Lmf,
}

impl FusionMethod {
    /// The method's name as model names spell it (`late`, `moe`, `mid`, `lmf`).
    pub fn name(&self) -> &'static str {
        match self {
            FusionMethod::Late => "late",
            FusionMethod::Moe => "moe",
            FusionMethod::Mid => "mid",
            FusionMethod::Lmf => "lmf",
        }
    }
}

/// Hyper-parameters of a fusion model: one serialisable struct, stored in the model manifest.
#[derive(Config, Debug, PartialEq)]
pub struct FusionConfig {
    /// Input channels per time step of the signal.
    pub n_channels: usize,
    /// Time steps of the signal.
    pub seq_len: usize,
    /// Classes.
    pub n_classes: usize,
    /// How the latents are combined.
    pub method: FusionMethod,
    /// Channel indices of each modality.
    pub modalities: Vec<Vec<usize>>,
    /// Width of each modality's latent vector.
    #[config(default = 10)]
    pub latent: usize,
    /// Filters of each convolution of the encoders.
    #[config(default = 64)]
    pub conv_filters: usize,
    /// Hidden units of the series encoders' LSTM.
    #[config(default = 32)]
    pub lstm_units: usize,
    /// Width of the encoders' and Mid's hidden layer.
    #[config(default = 128)]
    pub hidden: usize,
    /// LMF's rank.
    #[config(default = 8)]
    pub rank: usize,
    /// Dropout probability.
    #[config(default = 0.1)]
    pub dropout: f64,
    /// Modalities at their own rates (after the channel groups): channels and steps of each.
    #[config(default = "Vec::new()")]
    pub streams: Vec<StreamShape>,
}

/// A modality with its own clock, as the model reads it: `seq_len` steps of `channels` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct StreamShape {
    /// Channels per step (per pixel for an image).
    pub channels: usize,
    /// Steps (pixels for an image).
    pub seq_len: usize,
    /// An image modality: `seq_len` = height × width pixels, read by the 2-D encoder.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub image: Option<(usize, usize)>,
}

/// One stream of a batch: `[B, T_s, C_s]` and its padding mask `[B, T_s]` (if any is padded).
pub type StreamBatch = (Tensor<3>, Option<Tensor<2, Bool>>);

/// 3 × (Conv1d k5 s2 + ReLU) → LSTM → FC → FC, for a modality that is a time series.
#[derive(Module, Debug)]
pub struct SeriesEncoder {
    /// The strided convolutions.
    pub convs: Vec<Conv1d>,
    /// The LSTM over the convolved steps.
    pub lstm: Lstm,
    /// Hidden layer.
    pub fc: Linear,
    /// Output layer (the latent).
    pub out: Linear,
    dropout: Dropout,
}

/// An MLP for a static modality (one reading per sample).
#[derive(Module, Debug)]
pub struct StaticEncoder {
    /// Hidden layers.
    pub layers: Vec<Linear>,
    /// Output layer (the latent).
    pub out: Linear,
    dropout: Dropout,
}

/// 2 × (Conv2d 64 filters 5×5 stride 2 + ReLU) → FC 128 → FC latent, for an image modality.
#[derive(Module, Debug)]
pub struct ImageEncoder {
    /// The strided convolutions.
    pub convs: Vec<Conv2d>,
    /// Hidden layer.
    pub fc: Linear,
    /// Output layer (the latent).
    pub out: Linear,
    dropout: Dropout,
    /// Image height, pixels.
    #[module(skip)]
    pub height: usize,
    /// Image width, pixels.
    #[module(skip)]
    pub width: usize,
}

impl ImageEncoder {
    fn new(cfg: &FusionConfig, c_in: usize, (height, width): (usize, usize), device: &Device) -> Self {
        let f = cfg.conv_filters;
        let halve = |n: usize| (n + 4 - 5) / 2 + 1;
        let (h, w) = (halve(halve(height)), halve(halve(width)));
        ImageEncoder {
            convs: (0..2)
                .map(|i| {
                    Conv2dConfig::new([if i == 0 { c_in } else { f }, f], [5, 5])
                        .with_stride([2, 2])
                        .with_padding(PaddingConfig2d::Explicit(2, 2, 2, 2))
                        .init(device)
                })
                .collect(),
            fc: LinearConfig::new(f * h * w, cfg.hidden).init(device),
            out: LinearConfig::new(cfg.hidden, cfg.latent).init(device),
            dropout: DropoutConfig::new(cfg.dropout).init(),
            height,
            width,
        }
    }

    /// `x`: `[B, H·W, C]` (row-major pixels) → `[B, latent]`.
    fn forward(&self, x: Tensor<3>) -> Tensor<2> {
        let [b, _, c] = x.dims();
        let mut h: Tensor<4> = x.reshape([b, self.height, self.width, c]).permute([0, 3, 1, 2]);
        for conv in &self.convs {
            h = relu(conv.forward(h));
        }
        let flat: Tensor<2> = h.flatten(1, 3);
        self.out.forward(self.dropout.forward(relu(self.fc.forward(flat))))
    }
}

/// The encoder of one modality, by the modality's kind.
#[derive(Module, Debug)]
pub enum ModalityEncoder {
    /// A time series.
    Series(SeriesEncoder),
    /// One reading per sample.
    Static(StaticEncoder),
    /// An image.
    Image(ImageEncoder),
}

impl SeriesEncoder {
    fn new(cfg: &FusionConfig, c_in: usize, device: &Device) -> Self {
        let f = cfg.conv_filters;
        SeriesEncoder {
            convs: (0..3)
                .map(|i| {
                    Conv1dConfig::new(if i == 0 { c_in } else { f }, f, 5).with_stride(2).with_padding(PaddingConfig1d::Explicit(2, 2)).init(device)
                })
                .collect(),
            lstm: LstmConfig::new(f, cfg.lstm_units, true).init(device),
            fc: LinearConfig::new(cfg.lstm_units, cfg.hidden).init(device),
            out: LinearConfig::new(cfg.hidden, cfg.latent).init(device),
            dropout: DropoutConfig::new(cfg.dropout).init(),
        }
    }

    /// `x`: `[B, T, C_m]`, padded steps zero; `len`: real steps per sample → `[B, latent]`.
    fn forward(&self, x: Tensor<3>, len: Option<Tensor<1, Int>>) -> Tensor<2> {
        let device = x.device();
        let b = x.dims()[0];
        // (steps < len) as `[B, 1, T]`: padded positions are zeroed after every convolution, so
        // the real steps see exactly the zero padding an unpadded sequence would.
        let below = |len: &Tensor<1, Int>, t: usize| {
            let steps = Tensor::<1, Int>::arange(0..t as i64, &device).unsqueeze_dim::<2>(0).repeat_dim(0, b);
            steps.lower(len.clone().unsqueeze_dim::<2>(1).repeat_dim(1, t))
        };
        let mut h = x.swap_dims(1, 2);
        let mut len = len;
        for c in &self.convs {
            h = relu(c.forward(h));
            if let Some(l) = len.as_mut() {
                *l = l.clone().add_scalar(1).div_scalar(2); // ⌈l / 2⌉
                let t = h.dims()[2];
                h = h * below(l, t).float().unsqueeze_dim::<3>(1);
            }
        }
        let out = self.lstm.forward(h.swap_dims(1, 2), None).0; // [B, T', H]
        let t = out.dims()[1];
        let last = match len {
            None => out.narrow(1, t - 1, 1).squeeze_dim(1),
            Some(l) => {
                // The LSTM output at each sequence's last real (downsampled) step.
                let steps = Tensor::<1, Int>::arange(0..t as i64, &device).unsqueeze_dim::<2>(0).repeat_dim(0, b);
                let pick = steps.equal(l.sub_scalar(1).unsqueeze_dim::<2>(1).repeat_dim(1, t)).float().unsqueeze_dim::<3>(2);
                (out * pick).sum_dim(1).squeeze_dim(1)
            }
        };
        self.out.forward(self.dropout.forward(relu(self.fc.forward(last))))
    }
}

impl StaticEncoder {
    fn new(cfg: &FusionConfig, d_in: usize, device: &Device) -> Self {
        StaticEncoder {
            layers: vec![LinearConfig::new(d_in, cfg.hidden).init(device), LinearConfig::new(cfg.hidden, cfg.hidden).init(device)],
            out: LinearConfig::new(cfg.hidden, cfg.latent).init(device),
            dropout: DropoutConfig::new(cfg.dropout).init(),
        }
    }

    fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        let mut h = x;
        for l in &self.layers {
            h = self.dropout.forward(relu(l.forward(h)));
        }
        self.out.forward(h)
    }
}

/// Per-modality linear heads (Late, and MoE's experts).
#[derive(Module, Debug)]
pub struct LateHead {
    /// One linear head per modality.
    pub heads: Vec<Linear>,
}

/// Mixture of experts: per-modality linear experts mixed by a gate over all latents.
#[derive(Module, Debug)]
pub struct MoeHead {
    /// One linear head per modality.
    pub experts: Vec<Linear>,
    /// latents → 128 → 64 → M.
    pub gate: Vec<Linear>,
}

/// Mid fusion: the concatenated latents through an MLP.
#[derive(Module, Debug)]
pub struct MidHead {
    /// Hidden layer.
    pub fc: Linear,
    /// Output layer (logits).
    pub out: Linear,
    dropout: Dropout,
}

/// Low-rank Multimodal Fusion's factors: `W_m[r]` of `[latent + 1, out]` per modality.
#[derive(Module, Debug)]
pub struct LowRankFusion {
    /// `[rank, d_m + 1, out]` per modality.
    pub factors: Vec<Param<Tensor<3>>>,
    /// `[rank]`: the weight of each rank-one term.
    pub rank_weights: Param<Tensor<1>>,
    /// `[out]`.
    pub bias: Param<Tensor<1>>,
}

impl LowRankFusion {
    /// Factors for modalities of latent widths `dims`, each of rank `rank`, to `out` outputs.
    pub fn new(dims: &[usize], rank: usize, out: usize, device: &Device) -> Self {
        // Each projection starts with unit variance, so their product does too.
        LowRankFusion {
            factors: dims
                .iter()
                .map(|&d| Initializer::Normal { mean: 0.0, std: 1.0 / ((d + 1) as f64).sqrt() }.init([rank, d + 1, out], device))
                .collect(),
            rank_weights: Initializer::Normal { mean: 0.0, std: 1.0 / (rank as f64).sqrt() }.init([rank], device),
            bias: Initializer::Zeros.init([out], device),
        }
    }

    /// `latents[m]`: `[B, d_m]` → `[B, out]`.
    pub fn forward(&self, latents: &[Tensor<2>]) -> Tensor<2> {
        let mut fused: Option<Tensor<3>> = None;
        for (z, w) in latents.iter().zip(&self.factors) {
            let w = w.val();
            let [rank, _, _] = w.dims();
            let [b, _] = z.dims();
            let ones = Tensor::<2>::ones([b, 1], &z.device());
            let z1 = Tensor::cat(vec![z.clone(), ones], 1).unsqueeze_dim::<3>(0).repeat_dim(0, rank); // [R, B, d+1]
            let proj = z1.matmul(w); // [R, B, out]
            fused = Some(match fused {
                None => proj,
                Some(f) => f * proj,
            });
        }
        let fused = fused.expect("at least one modality");
        let [rank, _, _] = fused.dims();
        let w = self.rank_weights.val().reshape([rank, 1, 1]);
        (fused * w).sum_dim(0).squeeze_dim::<2>(0) + self.bias.val().unsqueeze_dim::<2>(0)
    }
}

/// How the latents become logits.
#[derive(Module, Debug)]
pub enum FusionHead {
    /// Late fusion.
    Late(LateHead),
    /// Mixture of experts.
    Moe(MoeHead),
    /// Mid fusion.
    Mid(MidHead),
    /// Low-rank multimodal fusion.
    Lmf(LowRankFusion),
}

/// A fusion model: one encoder per modality, then the fusion head.
#[derive(Module, Debug)]
pub struct Fusion {
    /// One encoder per modality (the channel groups first, then the streams).
    pub encoders: Vec<ModalityEncoder>,
    /// The fusion head.
    pub head: FusionHead,
    /// Channel indices of each channel-group modality.
    #[module(skip)]
    pub channels: Vec<Vec<usize>>,
}

impl FusionConfig {
    /// A freshly initialised model.
    pub fn init(&self, device: &Device) -> Fusion {
        let mut mods: Vec<Vec<usize>> =
            if self.modalities.is_empty() && self.n_channels > 0 { vec![(0..self.n_channels).collect()] } else { self.modalities.clone() };
        mods.retain(|m| !m.is_empty());
        let encoder = |channels: usize, steps: usize| {
            if steps > 1 {
                ModalityEncoder::Series(SeriesEncoder::new(self, channels, device))
            } else {
                ModalityEncoder::Static(StaticEncoder::new(self, channels, device))
            }
        };
        let encoders: Vec<ModalityEncoder> = mods
            .iter()
            .map(|ch| encoder(ch.len(), self.seq_len))
            .chain(self.streams.iter().map(|s| match s.image {
                Some(hw) => ModalityEncoder::Image(ImageEncoder::new(self, s.channels, hw, device)),
                None => encoder(s.channels, s.seq_len),
            }))
            .collect();
        let m = encoders.len();
        let (d, k) = (self.latent, self.n_classes);
        let linears = |n: usize| (0..n).map(|_| LinearConfig::new(d, k).init(device)).collect::<Vec<_>>();
        let head = match self.method {
            FusionMethod::Late => FusionHead::Late(LateHead { heads: linears(m) }),
            FusionMethod::Moe => FusionHead::Moe(MoeHead {
                experts: linears(m),
                gate: vec![
                    LinearConfig::new(m * d, 128).init(device),
                    LinearConfig::new(128, 64).init(device),
                    // Zero: the gate starts uniform, so no expert is starved of gradient
                    // before the others have learnt anything (else the gate locks onto
                    // whichever modality is ahead after a few steps).
                    LinearConfig::new(64, m).with_initializer(Initializer::Zeros).init(device),
                ],
            }),
            FusionMethod::Mid => FusionHead::Mid(MidHead {
                fc: LinearConfig::new(m * d, self.hidden).init(device),
                out: LinearConfig::new(self.hidden, k).init(device),
                dropout: DropoutConfig::new(self.dropout).init(),
            }),
            FusionMethod::Lmf => FusionHead::Lmf(LowRankFusion::new(&vec![d; m], self.rank.max(1), k, device)),
        };
        Fusion { encoders, head, channels: mods }
    }
}

/// `x * (1 - pad)` and the real length of each sample, or `x` as is.
fn zero_padding(x: Tensor<3>, pad: Option<Tensor<2, Bool>>) -> (Tensor<3>, Option<Tensor<1, Int>>) {
    match pad {
        Some(p) => {
            let keep = p.bool_not();
            let len = keep.clone().int().sum_dim(1).squeeze_dim::<1>(1);
            (x * keep.float().unsqueeze_dim::<3>(2), Some(len))
        }
        None => (x, None),
    }
}

impl ModalityEncoder {
    fn encode(&self, x: Tensor<3>, len: Option<Tensor<1, Int>>) -> Tensor<2> {
        match self {
            ModalityEncoder::Series(e) => e.forward(x, len),
            ModalityEncoder::Static(e) => {
                let [b, t, c] = x.dims();
                e.forward(x.reshape([b, t * c]))
            }
            ModalityEncoder::Image(e) => e.forward(x),
        }
    }
}

impl Fusion {
    /// Modalities: the channel groups of the signal, then the streams.
    pub fn n_modalities(&self) -> usize {
        self.encoders.len()
    }

    /// Each modality's latent `[B, latent]`: the channel groups of `x`, then `streams`.
    pub fn latents(&self, x: Tensor<3>, pad: Option<Tensor<2, Bool>>, streams: Vec<StreamBatch>) -> Vec<Tensor<2>> {
        let device = x.device();
        // Padded steps are zero (the training mean) and the series encoders read each sequence
        // at its last real step.
        let (x, len) = zero_padding(x, pad);
        let mut out: Vec<Tensor<2>> = self
            .encoders
            .iter()
            .zip(&self.channels)
            .map(|(enc, ch)| {
                let idx: Vec<i64> = ch.iter().map(|&c| c as i64).collect();
                let xm = x.clone().select(2, Tensor::<1, Int>::from_data(TensorData::new(idx, [ch.len()]), &device));
                enc.encode(xm, len.clone())
            })
            .collect();
        for (enc, (xs, pad)) in self.encoders[self.channels.len()..].iter().zip(streams) {
            let (xs, len) = zero_padding(xs, pad);
            out.push(enc.encode(xs, len));
        }
        out
    }

    /// Late fusion: each modality's logits `[B, K]` (their sum is the output); `None` for the
    /// other methods, whose modalities do not contribute separately.
    pub fn contributions(&self, x: Tensor<3>, pad: Option<Tensor<2, Bool>>, streams: Vec<StreamBatch>) -> Option<Vec<Tensor<2>>> {
        match &self.head {
            FusionHead::Late(h) => Some(h.heads.iter().zip(self.latents(x, pad, streams)).map(|(l, z)| l.forward(z)).collect()),
            _ => None,
        }
    }

    /// → (logits `[B, K]`, MoE gate weights `[B, 1, M]`).
    pub fn forward(&self, x: Tensor<3>, pad: Option<Tensor<2, Bool>>, streams: Vec<StreamBatch>) -> (Tensor<2>, Option<Tensor<3>>) {
        let latents = self.latents(x, pad, streams);
        match &self.head {
            FusionHead::Late(h) => {
                let sum = h.heads.iter().zip(latents).map(|(l, z)| l.forward(z)).reduce(|a, b| a + b).expect("at least one modality");
                (sum, None)
            }
            FusionHead::Moe(h) => {
                let mut g = Tensor::cat(latents.clone(), 1);
                let n = h.gate.len();
                for (i, l) in h.gate.iter().enumerate() {
                    g = l.forward(g);
                    if i + 1 < n {
                        g = relu(g);
                    }
                }
                let w = softmax(g, 1); // [B, M]
                let expert: Vec<Tensor<3>> = h.experts.iter().zip(latents).map(|(l, z)| l.forward(z).unsqueeze_dim::<3>(1)).collect();
                let expert = Tensor::cat(expert, 1); // [B, M, K]
                let logits = (expert * w.clone().unsqueeze_dim::<3>(2)).sum_dim(1).squeeze_dim::<2>(1);
                (logits, Some(w.unsqueeze_dim::<3>(1)))
            }
            FusionHead::Mid(h) => {
                let z = Tensor::cat(latents, 1);
                (h.out.forward(h.dropout.forward(relu(h.fc.forward(z)))), None)
            }
            FusionHead::Lmf(f) => (f.forward(&latents), None),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::Distribution;

    fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
        t.into_data().iter::<f32>().collect()
    }

    fn config(method: FusionMethod, seq_len: usize) -> FusionConfig {
        FusionConfig::new(5, seq_len, 3, method, vec![vec![0, 1], vec![2], vec![3, 4]])
    }

    #[test]
    fn lmf_equals_explicit_tensor_fusion_of_a_full_weight_tensor() {
        // Any weight tensor W[i, j, o] over the extended latents z1 = (a, 1), z2 = (b, 1) is a
        // rank-(d1+1)(d2+1) CP sum: term r = (i', j') has W1[r][i, o] = δ(i, i') W[i', j', o] and
        // W2[r][j, o] = δ(j, j'). With those factors LMF must equal Σ_ij W[i, j, :] z1_i z2_j.
        let _turn = crate::training_turn();
        let device = Device::flex();
        let (d1, d2, out) = (2usize, 3usize, 4usize);
        let (e1, e2) = (d1 + 1, d2 + 1);
        let rank = e1 * e2;
        let w: Vec<f32> = (0..e1 * e2 * out).map(|i| ((i * 37 % 23) as f32 - 11.0) / 7.0).collect();
        let at = |i: usize, j: usize, o: usize| w[(i * e2 + j) * out + o];
        let mut f1 = vec![0f32; rank * e1 * out];
        let mut f2 = vec![0f32; rank * e2 * out];
        for i in 0..e1 {
            for j in 0..e2 {
                let r = i * e2 + j;
                for o in 0..out {
                    f1[(r * e1 + i) * out + o] = at(i, j, o);
                    f2[(r * e2 + j) * out + o] = 1.0;
                }
            }
        }
        let mut lmf = LowRankFusion::new(&[d1, d2], rank, out, &device);
        lmf.factors = vec![
            Param::from_tensor(Tensor::from_data(TensorData::new(f1, [rank, e1, out]), &device)),
            Param::from_tensor(Tensor::from_data(TensorData::new(f2, [rank, e2, out]), &device)),
        ];
        lmf.rank_weights = Param::from_tensor(Tensor::ones([rank], &device));
        lmf.bias = Param::from_tensor(Tensor::from_data(TensorData::new(vec![0.5f32, -0.25, 0.0, 1.0], [out]), &device));
        let a = [[0.3f32, -1.2], [2.0, 0.7]];
        let b = [[1.5f32, 0.2, -0.4], [-0.9, 0.0, 0.6]];
        let za = Tensor::<2>::from_data(TensorData::new(a.concat(), [2, d1]), &device);
        let zb = Tensor::<2>::from_data(TensorData::new(b.concat(), [2, d2]), &device);
        let got = values(lmf.forward(&[za, zb]));
        let bias = [0.5f32, -0.25, 0.0, 1.0];
        for s in 0..2 {
            let z1: Vec<f32> = a[s].iter().copied().chain([1.0]).collect();
            let z2: Vec<f32> = b[s].iter().copied().chain([1.0]).collect();
            for o in 0..out {
                let mut want = bias[o];
                for i in 0..e1 {
                    for j in 0..e2 {
                        want += at(i, j, o) * z1[i] * z2[j];
                    }
                }
                assert!((got[s * out + o] - want).abs() < 1e-4, "sample {s} output {o}: {} vs {want}", got[s * out + o]);
            }
        }
    }

    #[test]
    fn lmf_with_trained_factors_is_a_linear_map_of_the_outer_product() {
        // The converse: whatever the factors, the output is Σ_ijk W z1_i z2_j z3_k + bias with
        // W = Σ_r λ_r W1[r] ⊗ W2[r] ⊗ W3[r] (three modalities, random factors).
        let _turn = crate::training_turn();
        let device = Device::flex();
        device.seed(7);
        let dims = [2usize, 1, 2];
        let (rank, out) = (3usize, 2usize);
        let lmf = LowRankFusion::new(&dims, rank, out, &device);
        let f: Vec<Vec<f32>> = lmf.factors.iter().map(|p| values(p.val())).collect();
        let lam = values(lmf.rank_weights.val());
        let zs: Vec<Tensor<2>> = dims.iter().map(|&d| Tensor::<2>::random([1, d], Distribution::Normal(0.0, 1.0), &device)).collect();
        let zv: Vec<Vec<f32>> = zs.iter().map(|z| values(z.clone()).into_iter().chain([1.0]).collect()).collect();
        let got = values(lmf.forward(&zs));
        for o in 0..out {
            let mut want = 0.0f32;
            for r in 0..rank {
                let mut term = lam[r];
                for (m, &d) in dims.iter().enumerate() {
                    let e = d + 1;
                    term *= (0..e).map(|i| f[m][(r * e + i) * out + o] * zv[m][i]).sum::<f32>();
                }
                want += term;
            }
            assert!((got[o] - want).abs() < 1e-4, "output {o}: {} vs {want}", got[o]);
        }
    }

    #[test]
    fn moe_gate_weights_are_a_distribution_over_modalities() {
        let _turn = crate::training_turn();
        let device = Device::flex();
        device.seed(3);
        for seq_len in [1, 12] {
            let net = config(FusionMethod::Moe, seq_len).init(&device);
            let x = Tensor::<3>::random([4, seq_len, 5], Distribution::Normal(0.0, 2.0), &device);
            let (logits, w) = net.forward(x, None, vec![]);
            assert_eq!(logits.dims(), [4, 3]);
            let w = w.expect("MoE reports its gate");
            assert_eq!(w.dims(), [4, 1, 3]);
            for row in values(w).chunks(3) {
                assert!(row.iter().all(|&v| (0.0..=1.0).contains(&v)));
                assert!((row.iter().sum::<f32>() - 1.0).abs() < 1e-5, "{row:?}");
            }
        }
    }

    #[test]
    fn zeroing_a_modality_in_late_fusion_changes_only_its_contribution() {
        let _turn = crate::training_turn();
        let device = Device::flex();
        device.seed(5);
        for seq_len in [1, 16] {
            let net = config(FusionMethod::Late, seq_len).init(&device);
            let raw: Vec<f32> = (0..2 * seq_len * 5).map(|i| ((i * 7919) % 997) as f32 / 300.0 - 1.5).collect();
            let mut zeroed = raw.clone();
            for (i, v) in zeroed.iter_mut().enumerate() {
                if i % 5 == 2 {
                    *v = 0.0; // modality 1 is channel 2
                }
            }
            let x = |v: Vec<f32>| Tensor::<3>::from_data(TensorData::new(v, [2, seq_len, 5]), &device);
            let before: Vec<Vec<f32>> = net.contributions(x(raw.clone()), None, vec![]).unwrap().into_iter().map(values).collect();
            let after: Vec<Vec<f32>> = net.contributions(x(zeroed), None, vec![]).unwrap().into_iter().map(values).collect();
            assert_eq!(before[0], after[0], "modality 0 untouched");
            assert_eq!(before[2], after[2], "modality 2 untouched");
            assert!(before[1].iter().zip(&after[1]).any(|(a, b)| (a - b).abs() > 1e-4), "modality 1 changed");
            // The output is the sum of the contributions.
            let logits = values(net.forward(x(raw), None, vec![]).0);
            for (i, l) in logits.iter().enumerate() {
                let s: f32 = before.iter().map(|c| c[i]).sum();
                assert!((l - s).abs() < 1e-5);
            }
        }
    }

    #[test]
    fn padded_steps_do_not_change_a_series_latent() {
        // A sequence of 9 real steps gives the same latents alone and end-padded to 16.
        let _turn = crate::training_turn();
        let device = Device::flex();
        device.seed(11);
        let net = config(FusionMethod::Mid, 16).init(&device);
        let real: Vec<f32> = (0..9 * 5).map(|i| ((i * 31) % 17) as f32 / 8.0 - 1.0).collect();
        let mut padded = real.clone();
        padded.extend((0..7 * 5).map(|i| 100.0 + i as f32));
        let mask: Vec<bool> = (0..16).map(|t| t >= 9).collect();
        let short = net.latents(Tensor::from_data(TensorData::new(real, [1, 9, 5]), &device), None, vec![]);
        let long = net.latents(
            Tensor::from_data(TensorData::new(padded, [1, 16, 5]), &device),
            Some(Tensor::<2, Bool>::from_data(TensorData::new(mask, [1, 16]), &device)),
            vec![],
        );
        for (a, b) in short.into_iter().zip(long) {
            for (x, y) in values(a).iter().zip(values(b)) {
                assert!((x - y).abs() < 1e-4, "{x} vs {y}");
            }
        }
    }
}
