//! HAPTR and HAPTR2, the haptic transformers of Bednarek (2023) and its public reference code.
//!
//! HAPTR: each time step is projected (channels → 16) and layer-normalised, a sinusoidal
//! positional encoding is added, a post-norm TransformerEncoder (GELU, dropout 0.1, final
//! LayerNorm) mixes the steps, the 16 features of each step are averaged to one value, and the
//! resulting `[T]` vector goes through BatchNorm over time steps, dropout and a linear classifier.
//!
//! HAPTR2 adds the [`ModalityAttention`] layer in front: each modality is squeezed to one value
//! per step, a one-head attention across modalities yields per-step modality weights, and the
//! attended `[T, M]` signal is concatenated with the raw channels before the projection.

use burn::config::Config;
use burn::module::Module;
use burn::nn::conv::{Conv1d, Conv1dConfig};
use burn::nn::transformer::{TransformerEncoder, TransformerEncoderConfig, TransformerEncoderInput};
use burn::nn::{BatchNorm, BatchNormConfig, Dropout, DropoutConfig, LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::tensor::activation::{gelu, softmax};
use burn::tensor::{Bool, Device, Int, Tensor, TensorData};

/// Hyper-parameters of HAPTR / HAPTR2: one serialisable struct, stored in the model manifest.
#[derive(Config, Debug, PartialEq)]
pub struct HaptrConfig {
    /// Input channels per time step.
    pub n_channels: usize,
    /// Time steps (the classifier and the modality attention are sized by it).
    pub seq_len: usize,
    /// Classes.
    pub n_classes: usize,
    /// Attention heads per encoder layer.
    pub n_heads: usize,
    /// Encoder layers.
    pub n_layers: usize,
    /// Features per step inside the transformer.
    #[config(default = 16)]
    pub d_model: usize,
    /// Hidden width of the encoder's feed-forward blocks.
    #[config(default = 128)]
    pub d_ff: usize,
    /// Dropout probability.
    #[config(default = 0.1)]
    pub dropout: f64,
    /// Channel indices of each modality (HAPTR2).
    #[config(default = "Vec::new()")]
    pub modalities: Vec<Vec<usize>>,
    /// Use the Modality Attention Layer (HAPTR2).
    #[config(default = false)]
    pub modality_attention: bool,
}

impl HaptrConfig {
    /// A freshly initialised HAPTR (or HAPTR2 with `modality_attention`).
    pub fn init(&self, device: &Device) -> crate::Classifier {
        if self.modality_attention {
            crate::Classifier::Haptr2(Haptr2::new(self, device))
        } else {
            crate::Classifier::Haptr(Haptr::new(self, self.n_channels, device))
        }
    }
}

/// HAPTR: the transformer classifier (also HAPTR2's body).
#[derive(Module, Debug)]
pub struct Haptr {
    /// Channels → `d_model` per step.
    pub projection: Linear,
    /// LayerNorm after the projection.
    pub projection_norm: LayerNorm,
    /// The post-norm transformer encoder.
    pub encoder: TransformerEncoder,
    /// LayerNorm after the encoder.
    pub final_norm: LayerNorm,
    /// BatchNorm over the time steps of the averaged features.
    pub time_norm: BatchNorm,
    /// Dropout before the head.
    pub dropout: Dropout,
    /// `[T]` → logits.
    pub head: Linear,
    /// The `[T, d_model]` sinusoidal table, computed once (it is not a weight).
    #[module(skip)]
    pub positions: Vec<f32>,
    /// Features per step inside the transformer.
    #[module(skip)]
    pub d_model: usize,
}

impl Haptr {
    fn new(cfg: &HaptrConfig, in_features: usize, device: &Device) -> Self {
        Haptr {
            projection: LinearConfig::new(in_features, cfg.d_model).init(device),
            projection_norm: LayerNormConfig::new(cfg.d_model).init(device),
            encoder: TransformerEncoderConfig::new(cfg.d_model, cfg.d_ff, cfg.n_heads, cfg.n_layers).with_dropout(cfg.dropout).init(device),
            final_norm: LayerNormConfig::new(cfg.d_model).init(device),
            time_norm: BatchNormConfig::new(cfg.seq_len).init(device),
            dropout: DropoutConfig::new(cfg.dropout).init(),
            head: LinearConfig::new(cfg.seq_len, cfg.n_classes).init(device),
            positions: positional_table(cfg.seq_len, cfg.d_model),
            d_model: cfg.d_model,
        }
    }

    /// `x`: `[B, T, F]`, `pad`: `[B, T]` (true on padding) → logits `[B, K]`.
    pub fn forward(&self, x: Tensor<3>, pad: Option<Tensor<2, Bool>>) -> Tensor<2> {
        let [_, t, _] = x.dims();
        let device = x.device();
        let h = self.projection_norm.forward(self.projection.forward(x));
        let pe =
            Tensor::<2>::from_data(TensorData::new(self.positions[..t * self.d_model].to_vec(), [t, self.d_model]), &device).unsqueeze_dim::<3>(0);
        let h = h + pe;
        let mut input = TransformerEncoderInput::new(h);
        if let Some(p) = &pad {
            input = input.mask_pad(p.clone());
        }
        let h = self.final_norm.forward(self.encoder.forward(input));
        let mut per_step: Tensor<2> = h.mean_dim(2).squeeze_dim(2);
        if let Some(p) = pad {
            per_step = per_step.mask_fill(p, 0.0);
        }
        let z = self.dropout.forward(self.time_norm.forward(per_step));
        self.head.forward(z)
    }
}

/// The sinusoidal table of "Attention is all you need": sin on even, cos on odd features,
/// row-major `[len, d_model]`.
pub fn positional_table(len: usize, d_model: usize) -> Vec<f32> {
    let mut v = Vec::with_capacity(len * d_model);
    for pos in 0..len {
        for i in 0..d_model {
            let k = (i / 2) * 2;
            let angle = pos as f64 / 10000f64.powf(k as f64 / d_model as f64);
            v.push(if i % 2 == 0 { angle.sin() } else { angle.cos() } as f32);
        }
    }
    v
}

/// One modality squeezed to one value per step: 1x1 Conv1d + BatchNorm + GELU + dropout.
#[derive(Module, Debug)]
pub struct ModalitySqueeze {
    /// 1×1 convolution of the modality's channels to one.
    pub conv: Conv1d,
    /// BatchNorm of the squeezed value.
    pub norm: BatchNorm,
    /// Dropout after the GELU.
    pub dropout: Dropout,
    /// The modality's channel indices.
    #[module(skip)]
    pub channels: Vec<usize>,
}

/// The Modality Attention Layer: per-time-step weights over modalities.
///
/// Queries are the squeezed modalities at each step (`[T, M]`); keys and values are each
/// modality's whole squeezed series (`[M, T]`), so the softmax over the `M` keys gives every
/// step a weight per modality. Sized as the reference's one-head `nn.MultiheadAttention`
/// with `embed_dim = M`, `kdim = vdim = T`.
#[derive(Module, Debug)]
pub struct ModalityAttention {
    /// One squeeze per modality.
    pub squeeze: Vec<ModalitySqueeze>,
    /// Query projection (`M → M`).
    pub query: Linear,
    /// Key projection (`T → M`).
    pub key: Linear,
    /// Value projection (`T → M`).
    pub value: Linear,
    /// Output projection (`M → M`).
    pub output: Linear,
    /// Dropout on the attention weights.
    pub dropout: Dropout,
}

impl ModalityAttention {
    /// A freshly initialised layer for `cfg`'s modalities and length.
    pub fn new(cfg: &HaptrConfig, device: &Device) -> Self {
        let m = cfg.modalities.len();
        ModalityAttention {
            squeeze: cfg
                .modalities
                .iter()
                .map(|ch| ModalitySqueeze {
                    conv: Conv1dConfig::new(ch.len(), 1, 1).init(device),
                    norm: BatchNormConfig::new(1).init(device),
                    dropout: DropoutConfig::new(cfg.dropout).init(),
                    channels: ch.clone(),
                })
                .collect(),
            query: LinearConfig::new(m, m).init(device),
            key: LinearConfig::new(cfg.seq_len, m).init(device),
            value: LinearConfig::new(cfg.seq_len, m).init(device),
            output: LinearConfig::new(m, m).init(device),
            dropout: DropoutConfig::new(cfg.dropout).init(),
        }
    }

    /// `x`: `[B, T, C]` → (attended `[B, T, M]`, weights `[B, T, M]`).
    pub fn forward(&self, x: Tensor<3>) -> (Tensor<3>, Tensor<3>) {
        let device = x.device();
        let squeezed: Vec<Tensor<3>> = self
            .squeeze
            .iter()
            .map(|s| {
                let idx: Vec<i64> = s.channels.iter().map(|&c| c as i64).collect();
                let n = idx.len();
                let idx = Tensor::<1, Int>::from_data(TensorData::new(idx, [n]), &device);
                let xm = x.clone().select(2, idx).swap_dims(1, 2); // [B, c_m, T]
                let h = gelu(s.norm.forward(s.conv.forward(xm))); // [B, 1, T]
                s.dropout.forward(h)
            })
            .collect();
        let mods: Tensor<3> = Tensor::cat(squeezed, 1); // [B, M, T]
        let m = self.squeeze.len();
        let q = self.query.forward(mods.clone().swap_dims(1, 2)); // [B, T, M]
        let k = self.key.forward(mods.clone()); // [B, M, M]
        let v = self.value.forward(mods); // [B, M, M]
        let scores = q.matmul(k.swap_dims(1, 2)).div_scalar((m as f64).sqrt()); // [B, T, M]
        let weights = softmax(scores, 2);
        let attended = self.output.forward(self.dropout.forward(weights.clone()).matmul(v));
        (attended, weights)
    }
}

/// HAPTR2: [`ModalityAttention`] in front of a HAPTR body that sees `C + M` features per step.
#[derive(Module, Debug)]
pub struct Haptr2 {
    /// The Modality Attention Layer.
    pub attention: ModalityAttention,
    /// The HAPTR body.
    pub body: Haptr,
}

impl Haptr2 {
    fn new(cfg: &HaptrConfig, device: &Device) -> Self {
        Haptr2 { attention: ModalityAttention::new(cfg, device), body: Haptr::new(cfg, cfg.n_channels + cfg.modalities.len(), device) }
    }

    /// → (logits `[B, K]`, modality weights `[B, T, M]`).
    pub fn forward(&self, x: Tensor<3>, pad: Option<Tensor<2, Bool>>) -> (Tensor<2>, Tensor<3>) {
        let (attended, weights) = self.attention.forward(x.clone());
        let logits = self.body.forward(Tensor::cat(vec![x, attended], 2), pad);
        (logits, weights)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::registry::ModelName;

    fn count(name: &str, mods: Vec<Vec<usize>>) -> usize {
        let cfg = ModelName::parse(name).unwrap().config(160, 6, 8, mods);
        cfg.init(&Device::flex()).trainable_params()
    }

    #[test]
    fn parameter_counts_match_the_reference() {
        // Draws from the device RNG: take turns with the seeded trainings in this test binary.
        let _turn = crate::training_turn();
        let ft = vec![vec![0, 1, 2], vec![3, 4, 5]];
        assert_eq!(count("haptr-light", vec![]), 12_568);
        assert_eq!(count("haptr-base", vec![]), 23_352);
        assert_eq!(count("haptr-large", vec![]), 44_920);
        assert_eq!(count("haptr2-light", ft), 13_268);
    }

    #[test]
    fn positional_table_is_the_transformer_sinusoid() {
        let p = positional_table(3, 4);
        assert_eq!(&p[..4], &[0.0, 1.0, 0.0, 1.0]);
        let want = [1f64.sin(), 1f64.cos(), 0.01f64.sin(), 0.01f64.cos()];
        for (a, b) in p[4..8].iter().zip(want) {
            assert!((*a as f64 - b).abs() < 1e-6);
        }
    }

    #[test]
    fn modality_weights_are_a_distribution_per_step() {
        // Draws from the device RNG: take turns with the seeded trainings in this test binary.
        let _turn = crate::training_turn();
        let cfg = ModelName::parse("haptr2-light").unwrap().config(20, 6, 3, vec![vec![0, 1, 2], vec![3, 4, 5]]);
        let dev = Device::flex();
        let model = cfg.init(&dev);
        let x = Tensor::<3>::random([2, 20, 6], burn::tensor::Distribution::Normal(0.0, 1.0), &dev);
        let (logits, w) = model.forward(x, None);
        assert_eq!(logits.dims(), [2, 3]);
        let w = w.unwrap();
        assert_eq!(w.dims(), [2, 20, 2]);
        let sums = w.sum_dim(2).into_data().try_to_vec::<f32>().unwrap();
        assert!(sums.iter().all(|s| (s - 1.0).abs() < 1e-5), "{sums:?}");
    }
}
