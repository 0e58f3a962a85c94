//! Model names of the CLI contract (`haptr-light` … `haptr2-large`, `tcn-*`, `cnn-rnn`) and the
//! hyper-parameter value each one builds.

use crate::fusion::{FusionConfig, FusionMethod};
use crate::haptr::HaptrConfig;
use crate::spectro::SpectrogramCnnConfig;
use crate::stiffness::{ConvRegressorConfig, RecurrentBlock};
use crate::tcn::{CnnRnnConfig, TcnConfig};
use crate::{ModelError, Result};
use burn::module::Module;
use burn::nn::BatchNorm;
use burn::tensor::{Bool, Tensor};
use serde::{Deserialize, Serialize};
use touchstone_data::features::{Features, Spectrogram};

/// A model's size: layers, heads and widths grow from light to large.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Size {
    /// The smallest (and the only size of single-size families).
    Light,
    /// Mid-sized.
    Base,
    /// The largest.
    Large,
}

/// A model's architecture.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Family {
    /// The Haptic Transformer.
    Haptr,
    /// HAPTR with the Modality Attention Layer.
    Haptr2,
    /// Temporal convolutional network.
    Tcn,
    /// Convolutions then an LSTM (the thesis's CNN-RNN baseline).
    CnnRnn,
    /// The stiffness regressors (thesis section 2.4.4): CNN, CNN-LSTM, CNN-BiLSTM.
    Cnn,
    /// Stiffness regressor: convolutions then two stacked LSTMs.
    CnnLstm,
    /// Stiffness regressor: convolutions then a bidirectional LSTM.
    CnnBiLstm,
    /// Multi-modal fusion (thesis chapter 7): `fusion-late`, `fusion-moe`, `fusion-mid`, `fusion-lmf`.
    Fusion(FusionMethod),
    /// The spectrogram CNN of Vulpi et al. (2021) / BorealTC: `cnn-spectrogram`.
    CnnSpectrogram,
}

/// A parsed model name: family and size.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ModelName {
    /// The architecture.
    pub family: Family,
    /// The size.
    pub size: Size,
}

/// One row of [`MODELS`]: a deep model's CLI name (the contract), its family and size.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ModelEntry {
    /// The name the CLI, `model.json` and the reports use.
    pub name: &'static str,
    /// The architecture.
    pub family: Family,
    /// Its size (families with one size are `Light`).
    pub size: Size,
    /// Learns class labels.
    pub classes: bool,
    /// Learns a real-valued target.
    pub values: bool,
    /// One line for `--model` help and the README's model list.
    pub help: &'static str,
}

const fn entry(name: &'static str, family: Family, size: Size, classes: bool, values: bool, help: &'static str) -> ModelEntry {
    ModelEntry { name, family, size, classes, values, help }
}

/// Every deep model, declared once: [`ModelName::parse`], [`ModelName::as_str`] and
/// [`MODEL_NAMES`] read this table (and through them the CLI help, the method registry and the
/// Python estimators).
pub const MODELS: &[ModelEntry] = &[
    entry("haptr-light", Family::Haptr, Size::Light, true, false, "Haptic Transformer, 2 layers × 4 heads"),
    entry("haptr-base", Family::Haptr, Size::Base, true, false, "Haptic Transformer, 4 layers × 8 heads"),
    entry("haptr-large", Family::Haptr, Size::Large, true, false, "Haptic Transformer, 8 layers × 8 heads"),
    entry("haptr2-light", Family::Haptr2, Size::Light, true, false, "HAPTR2: HAPTR with the Modality Attention Layer, light"),
    entry("haptr2-base", Family::Haptr2, Size::Base, true, false, "HAPTR2, base"),
    entry("haptr2-large", Family::Haptr2, Size::Large, true, false, "HAPTR2, large"),
    entry("tcn-light", Family::Tcn, Size::Light, true, true, "temporal convolutional network, 4 levels × 8 channels"),
    entry("tcn-base", Family::Tcn, Size::Base, true, true, "TCN, 8 levels × 16 channels"),
    entry("tcn-large", Family::Tcn, Size::Large, true, true, "TCN, 16 levels × 25 channels"),
    entry("cnn-rnn", Family::CnnRnn, Size::Light, true, false, "convolutions then an LSTM"),
    entry("cnn", Family::Cnn, Size::Light, false, true, "stiffness regressor: 1-D convolutions"),
    entry("cnn-lstm", Family::CnnLstm, Size::Light, false, true, "stiffness regressor: convolutions then an LSTM"),
    entry("cnn-bilstm", Family::CnnBiLstm, Size::Light, false, true, "stiffness regressor: convolutions then a bidirectional LSTM"),
    entry("fusion-late", Family::Fusion(FusionMethod::Late), Size::Light, true, false, "one encoder per modality, summed logits"),
    entry(
        "fusion-moe",
        Family::Fusion(FusionMethod::Moe),
        Size::Light,
        true,
        false,
        "one encoder per modality, mixed by a gate (mixture of experts)",
    ),
    entry("fusion-mid", Family::Fusion(FusionMethod::Mid), Size::Light, true, false, "one encoder per modality, concatenated latents, MLP"),
    entry("fusion-lmf", Family::Fusion(FusionMethod::Lmf), Size::Light, true, false, "one encoder per modality, low-rank multimodal fusion (rank 8)"),
    entry(
        "cnn-spectrogram",
        Family::CnnSpectrogram,
        Size::Light,
        true,
        false,
        "Vulpi et al.'s spectrogram CNN (1×1 and 3×3 convolutions on Hamming STFT magnitudes; --features sets the front-end)",
    ),
];

const NAMES: [&str; MODELS.len()] = {
    let mut names = [""; MODELS.len()];
    let mut i = 0;
    while i < MODELS.len() {
        names[i] = MODELS[i].name;
        i += 1;
    }
    names
};

/// The names of [`MODELS`], in its order.
pub const MODEL_NAMES: &[&str] = &NAMES;

/// Every network, behind one forward: the one enum a model file holds (a new model is a variant
/// here, beside its [`MODELS`] row and [`ModelConfig`] variant).
#[derive(Module, Debug)]
pub enum Classifier {
    /// HAPTR.
    Haptr(crate::haptr::Haptr),
    /// HAPTR2.
    Haptr2(crate::haptr::Haptr2),
    /// TCN.
    Tcn(crate::tcn::Tcn),
    /// CNN-RNN.
    CnnRnn(crate::tcn::CnnRnn),
    /// The stiffness regressors (CNN, CNN-LSTM, CNN-BiLSTM).
    Conv(crate::stiffness::ConvRegressor),
    /// A fusion model.
    Fusion(crate::fusion::Fusion),
    /// The spectrogram CNN.
    SpectrogramCnn(crate::spectro::SpectrogramCnn),
}

/// BatchNorm's running mean and variance are module state, not trainable weights, but burn's
/// `num_params` visits them too; the thesis and PyTorch count trainable weights only.
fn batch_norm_running_stats(bn: &BatchNorm) -> usize {
    2 * bn.gamma.val().dims()[0]
}

impl Classifier {
    /// Trainable parameters (what the thesis and PyTorch report).
    pub fn trainable_params(&self) -> usize {
        let running = match self {
            Classifier::Haptr(m) => batch_norm_running_stats(&m.time_norm),
            Classifier::Haptr2(m) => {
                batch_norm_running_stats(&m.body.time_norm) + m.attention.squeeze.iter().map(|s| batch_norm_running_stats(&s.norm)).sum::<usize>()
            }
            Classifier::Tcn(_) => 0,
            Classifier::CnnRnn(m) => m.norms().map(batch_norm_running_stats).sum(),
            Classifier::Conv(m) => m.norms().map(batch_norm_running_stats).sum(),
            Classifier::Fusion(_) => 0,
            Classifier::SpectrogramCnn(m) => batch_norm_running_stats(&m.norm),
        };
        self.num_params() - running
    }

    /// → (logits `[B, K]`, modality weights: `[B, T, M]` for HAPTR2, `[B, 1, M]` for the MoE gate).
    pub fn forward(&self, x: Tensor<3>, pad: Option<Tensor<2, Bool>>) -> (Tensor<2>, Option<Tensor<3>>) {
        match self {
            Classifier::Haptr(m) => (m.forward(x, pad), None),
            Classifier::Haptr2(m) => {
                let (l, w) = m.forward(x, pad);
                (l, Some(w))
            }
            Classifier::Tcn(m) => (m.forward(x, pad), None),
            Classifier::CnnRnn(m) => (m.forward(x, pad), None),
            Classifier::Conv(m) => (m.forward(x), None),
            Classifier::SpectrogramCnn(m) => (m.forward(x), None),
            Classifier::Fusion(m) => m.forward(x, pad, Vec::new()),
        }
    }

    /// As [`forward`](Self::forward) on a whole batch: the fusion models also read its streams.
    pub fn forward_batch(&self, b: crate::batch::Batch) -> (Tensor<2>, Option<Tensor<3>>) {
        match self {
            Classifier::Fusion(m) => m.forward(b.x, b.pad, b.streams),
            _ => self.forward(b.x, b.pad),
        }
    }
}

impl ModelName {
    /// The model called `name` (one of [`MODEL_NAMES`]), or an error listing them.
    pub fn parse(name: &str) -> Result<ModelName> {
        MODELS.iter().find(|m| m.name == name).map(|m| ModelName { family: m.family, size: m.size }).ok_or_else(|| unknown(name))
    }

    /// The model's name in [`MODELS`].
    pub fn as_str(&self) -> &'static str {
        // A single-size family names its one model whatever `size` says.
        let exact = MODELS.iter().find(|m| m.family == self.family && m.size == self.size);
        exact.or_else(|| MODELS.iter().find(|m| m.family == self.family)).map_or(MODELS[0].name, |m| m.name)
    }

    /// HAPTR2 weighs modalities (and trains with warm restarts).
    pub fn modality_attention(&self) -> bool {
        self.family == Family::Haptr2
    }

    /// Reads a spectrogram image (the front-end's `sensor × bin` channels): refuses raw input.
    pub fn needs_spectrogram(&self) -> bool {
        self.family == Family::CnnSpectrogram
    }

    /// The front-end the model uses when none is given: the published spectrogram for
    /// `cnn-spectrogram` (0.4 s Hamming frames every 0.2 s at 50 Hz), none for the others.
    pub fn default_features(&self) -> Option<Features> {
        self.needs_spectrogram().then(|| Features::Spectrogram(Spectrogram::vulpi()))
    }

    /// (encoder layers, attention heads) of the thesis's HAPTR variants.
    pub fn layers_heads(&self) -> (usize, usize) {
        match self.size {
            Size::Light => (2, 4),
            Size::Base => (4, 8),
            Size::Large => (8, 8),
        }
    }

    /// The architecture for an input of `seq_len` steps, `channels` channels, `classes` classes
    /// and the given modalities (channel indices), with the thesis's widths.
    pub fn config(&self, seq_len: usize, channels: usize, classes: usize, modalities: Vec<Vec<usize>>) -> ModelConfig {
        match self.family {
            Family::Haptr | Family::Haptr2 => {
                let (layers, heads) = self.layers_heads();
                ModelConfig::Haptr(
                    HaptrConfig::new(channels, seq_len, classes, heads, layers)
                        .with_modalities(modalities)
                        .with_modality_attention(self.modality_attention()),
                )
            }
            // Light (4 levels, 8 channels, MLP 128), Base (8, 16, 256), Large (16, 25, 256).
            Family::Tcn => {
                let (levels, hidden, mlp) = match self.size {
                    Size::Light => (4, 8, 128),
                    Size::Base => (8, 16, 256),
                    Size::Large => (16, 25, 256),
                };
                ModelConfig::Tcn(TcnConfig::new(channels, seq_len, classes, levels, hidden, mlp))
            }
            Family::CnnRnn => ModelConfig::CnnRnn(CnnRnnConfig::new(channels, seq_len, classes)),
            Family::Cnn => ModelConfig::Conv(ConvRegressorConfig::new(channels, seq_len, classes, RecurrentBlock::None)),
            Family::CnnLstm => ModelConfig::Conv(ConvRegressorConfig::new(channels, seq_len, classes, RecurrentBlock::Lstm)),
            Family::CnnBiLstm => ModelConfig::Conv(ConvRegressorConfig::new(channels, seq_len, classes, RecurrentBlock::BiLstm)),
            Family::Fusion(method) => ModelConfig::Fusion(FusionConfig::new(channels, seq_len, classes, method, modalities)),
            // The bins are the front-end's (`fit` sets them); the published spectrogram's 11 until then.
            Family::CnnSpectrogram => ModelConfig::SpectrogramCnn(SpectrogramCnnConfig::new(channels, seq_len, classes, Spectrogram::vulpi().bins())),
        }
    }
}

/// The hyper-parameters of any model: one serialisable value in the model manifest. Untagged,
/// so a manifest written before TCN and CNN-RNN existed (a bare HAPTR config) still loads.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum ModelConfig {
    /// First: its required `method` keeps other configs from parsing as a fusion, while
    /// CNN-RNN's all-default fields would swallow a fusion config placed after it.
    Fusion(FusionConfig),
    /// HAPTR and HAPTR2.
    Haptr(HaptrConfig),
    /// TCN.
    Tcn(TcnConfig),
    /// Before CNN-RNN (whose all-default fields would swallow it); its required `bins` keeps
    /// the others from parsing as it.
    SpectrogramCnn(SpectrogramCnnConfig),
    /// CNN-RNN.
    CnnRnn(CnnRnnConfig),
    /// `n_outputs` plays the role of `n_classes` (1 for a regression target).
    Conv(ConvRegressorConfig),
}

impl ModelConfig {
    /// A freshly initialised network.
    pub fn init(&self, device: &burn::tensor::Device) -> Classifier {
        match self {
            ModelConfig::Haptr(c) => c.init(device),
            ModelConfig::Tcn(c) => Classifier::Tcn(c.init(device)),
            ModelConfig::CnnRnn(c) => Classifier::CnnRnn(c.init(device)),
            ModelConfig::Conv(c) => Classifier::Conv(c.init(device)),
            ModelConfig::Fusion(c) => Classifier::Fusion(c.init(device)),
            ModelConfig::SpectrogramCnn(c) => Classifier::SpectrogramCnn(c.init(device)),
        }
    }
    /// Time steps the network reads.
    pub fn seq_len(&self) -> usize {
        match self {
            ModelConfig::Haptr(c) => c.seq_len,
            ModelConfig::Tcn(c) => c.seq_len,
            ModelConfig::CnnRnn(c) => c.seq_len,
            ModelConfig::Conv(c) => c.seq_len,
            ModelConfig::Fusion(c) => c.seq_len,
            ModelConfig::SpectrogramCnn(c) => c.seq_len,
        }
    }
    /// Channels per step it reads.
    pub fn n_channels(&self) -> usize {
        match self {
            ModelConfig::Haptr(c) => c.n_channels,
            ModelConfig::Tcn(c) => c.n_channels,
            ModelConfig::CnnRnn(c) => c.n_channels,
            ModelConfig::Conv(c) => c.n_channels,
            ModelConfig::Fusion(c) => c.n_channels,
            ModelConfig::SpectrogramCnn(c) => c.n_channels,
        }
    }
    /// Outputs: classes (1 for a regression target).
    pub fn n_classes(&self) -> usize {
        match self {
            ModelConfig::Haptr(c) => c.n_classes,
            ModelConfig::Tcn(c) => c.n_classes,
            ModelConfig::CnnRnn(c) => c.n_classes,
            ModelConfig::Conv(c) => c.n_outputs,
            ModelConfig::Fusion(c) => c.n_classes,
            ModelConfig::SpectrogramCnn(c) => c.n_classes,
        }
    }
    /// The dropout rate.
    pub fn dropout(&self) -> f64 {
        match self {
            ModelConfig::Haptr(c) => c.dropout,
            ModelConfig::Tcn(c) => c.dropout,
            ModelConfig::CnnRnn(c) => c.dropout,
            ModelConfig::Conv(c) => c.dropout,
            ModelConfig::Fusion(c) => c.dropout,
            ModelConfig::SpectrogramCnn(c) => c.dropout,
        }
    }

    /// Checks a configuration read from a file before anything is built from it: sizes within
    /// bounds (so a hostile `model.json` cannot ask for terabytes), modalities inside the
    /// channels, attention heads that divide the width into a head size the fast path has.
    /// Returns the first problem as `field: what was expected`.
    pub fn validate(&self) -> std::result::Result<(), String> {
        const MAX_STEPS: usize = 1 << 20;
        const MAX_WIDTH: usize = 1 << 16;
        let bounded =
            |field: &str, v: usize, max: usize| if (1..=max).contains(&v) { Ok(()) } else { Err(format!("{field}: {v}, expected 1 to {max}")) };
        bounded("seq_len", self.seq_len(), MAX_STEPS)?;
        bounded("n_channels", self.n_channels(), MAX_WIDTH)?;
        bounded("n_classes", self.n_classes(), MAX_WIDTH)?;
        let p = self.dropout();
        if !(0.0..1.0).contains(&p) {
            return Err(format!("dropout: {p}, expected a rate in [0, 1)"));
        }
        let modalities = |mods: &[Vec<usize>], channels: usize| -> std::result::Result<(), String> {
            for (i, m) in mods.iter().enumerate() {
                if m.is_empty() {
                    return Err(format!("modalities[{i}]: empty, expected channel indices"));
                }
                if let Some(&c) = m.iter().find(|&&c| c >= channels) {
                    return Err(format!("modalities[{i}]: channel {c}, expected an index below n_channels {channels}"));
                }
            }
            Ok(())
        };
        match self {
            ModelConfig::Haptr(c) => {
                bounded("d_model", c.d_model, MAX_WIDTH)?;
                bounded("d_ff", c.d_ff, MAX_WIDTH)?;
                bounded("n_layers", c.n_layers, 64)?;
                bounded("n_heads", c.n_heads, c.d_model)?;
                let head = c.d_model / c.n_heads;
                if c.d_model % c.n_heads != 0 || ![1, 2, 4, 8, 16].contains(&head) {
                    return Err(format!(
                        "n_heads: {} splits d_model {} into heads of {}, expected 1, 2, 4, 8 or 16",
                        c.n_heads,
                        c.d_model,
                        c.d_model as f64 / c.n_heads as f64
                    ));
                }
                modalities(&c.modalities, c.n_channels)
            }
            ModelConfig::Tcn(c) => {
                bounded("levels", c.levels, 64)?;
                bounded("hidden", c.hidden, MAX_WIDTH)?;
                bounded("mlp", c.mlp, MAX_WIDTH)?;
                bounded("kernel", c.kernel, 1024)
            }
            ModelConfig::CnnRnn(c) => {
                bounded("conv_layers", c.conv_layers, 64)?;
                bounded("conv_channels", c.conv_channels, MAX_WIDTH)?;
                bounded("kernel", c.kernel, 1024)?;
                bounded("hidden", c.hidden, MAX_WIDTH)?;
                bounded("mlp", c.mlp, MAX_WIDTH)
            }
            ModelConfig::Conv(c) => bounded("lstm_units", c.lstm_units, MAX_WIDTH),
            ModelConfig::SpectrogramCnn(c) => c.validate(),
            ModelConfig::Fusion(c) => {
                bounded("latent", c.latent, MAX_WIDTH)?;
                bounded("conv_filters", c.conv_filters, MAX_WIDTH)?;
                bounded("lstm_units", c.lstm_units, MAX_WIDTH)?;
                bounded("hidden", c.hidden, MAX_WIDTH)?;
                bounded("rank", c.rank, MAX_WIDTH)?;
                modalities(&c.modalities, c.n_channels)?;
                for (i, s) in c.streams.iter().enumerate() {
                    bounded(&format!("streams[{i}].seq_len"), s.seq_len, MAX_STEPS)?;
                    bounded(&format!("streams[{i}].channels"), s.channels, MAX_WIDTH)?;
                }
                Ok(())
            }
        }
    }

    /// Whether this configuration is the kind of network `name` builds (a manifest's `model` and
    /// `config` must agree: `config` is read untagged, so a hand-edited one can parse as another
    /// family's).
    pub fn matches(&self, name: &ModelName) -> bool {
        match (self, name.family) {
            (ModelConfig::Haptr(c), Family::Haptr) => !c.modality_attention,
            (ModelConfig::Haptr(c), Family::Haptr2) => c.modality_attention,
            (ModelConfig::Tcn(_), Family::Tcn) | (ModelConfig::CnnRnn(_), Family::CnnRnn) => true,
            (ModelConfig::Conv(c), Family::Cnn) => c.recurrent == RecurrentBlock::None,
            (ModelConfig::Conv(c), Family::CnnLstm) => c.recurrent == RecurrentBlock::Lstm,
            (ModelConfig::Conv(c), Family::CnnBiLstm) => c.recurrent == RecurrentBlock::BiLstm,
            (ModelConfig::Fusion(c), Family::Fusion(m)) => c.method == m,
            (ModelConfig::SpectrogramCnn(_), Family::CnnSpectrogram) => true,
            _ => false,
        }
    }

    /// Sets the number of classes (a classifier's head grown by `touchstone adapt`; for a
    /// regressor, its outputs).
    pub fn set_n_classes(&mut self, k: usize) {
        match self {
            ModelConfig::Haptr(c) => c.n_classes = k,
            ModelConfig::Tcn(c) => c.n_classes = k,
            ModelConfig::CnnRnn(c) => c.n_classes = k,
            ModelConfig::Conv(c) => c.n_outputs = k,
            ModelConfig::Fusion(c) => c.n_classes = k,
            ModelConfig::SpectrogramCnn(c) => c.n_classes = k,
        }
    }

    /// Sets the dropout probability.
    pub fn set_dropout(&mut self, p: f64) {
        match self {
            ModelConfig::Haptr(c) => c.dropout = p,
            ModelConfig::Tcn(c) => c.dropout = p,
            ModelConfig::CnnRnn(c) => c.dropout = p,
            ModelConfig::Conv(c) => c.dropout = p,
            ModelConfig::Fusion(c) => c.dropout = p,
            ModelConfig::SpectrogramCnn(c) => c.dropout = p,
        }
    }
}

fn unknown(name: &str) -> ModelError {
    ModelError::Invalid(format!("unknown model `{name}`; expected one of {}", MODEL_NAMES.join(", ")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for n in MODEL_NAMES {
            assert_eq!(ModelName::parse(n).unwrap().as_str(), *n);
        }
        assert!(ModelName::parse("haptr3-light").is_err());
        assert!(ModelName::parse("tcn").is_err());
    }
}
