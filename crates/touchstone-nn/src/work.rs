//! The arithmetic a network does per sample, counted from its config: multiply-adds of its
//! matrix products and convolutions, and its transcendental evaluations (the softmax's and the
//! gates' exponentials, GELU's error function). `touchstone bench` divides them by the core's
//! measured rates for a roofline (the time the work itself needs at the core's peak), so a
//! latency reads as a fraction of what the hardware can do.
//!
//! What is counted: every multiply-add of a linear layer, convolution, attention product and
//! recurrent gate; one exponential per softmax entry and per sigmoid / tanh of a gate; one GELU
//! per activation. What is not: biases, LayerNorm / BatchNorm, ReLU, residual adds and pooling
//! (a few operations per value, against the tens to thousands of multiply-adds per value of
//! the layers around them). Training counts three times the forward multiply-adds (the
//! backward pass multiplies by the transposed weights for the input's gradient and by the
//! inputs for the weights'), the forward's exponentials (the backward reuses the softmax and
//! gate values it kept), and two GELU evaluations per activation (its value and its
//! derivative).

use crate::haptr::HaptrConfig;
use crate::registry::ModelConfig;
use crate::stiffness::{ConvRegressorConfig, RecurrentBlock};
use crate::tcn::{CnnRnnConfig, TcnConfig};
use serde::Serialize;

/// Arithmetic per sample.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Work {
    /// Multiply-adds.
    pub macs: u64,
    /// Exponentials (softmax entries, sigmoid and tanh gates).
    pub exps: u64,
    /// GELU evaluations (an error-function polynomial and a division each).
    pub gelus: u64,
}

impl std::ops::Add for Work {
    type Output = Work;
    fn add(self, o: Work) -> Work {
        Work { macs: self.macs + o.macs, exps: self.exps + o.exps, gelus: self.gelus + o.gelus }
    }
}

impl Work {
    fn macs(macs: usize) -> Work {
        Work { macs: macs as u64, ..Work::default() }
    }

    /// Forward + backward of one training sample (see the module docs for the rule).
    pub fn training(self) -> Work {
        Work { macs: 3 * self.macs, exps: self.exps, gelus: 2 * self.gelus }
    }

    /// Exponentials and GELUs together: the transcendental evaluations.
    pub fn transcendentals(&self) -> u64 {
        self.exps + self.gelus
    }
}

impl ModelConfig {
    /// The forward pass's arithmetic per sample at the config's length, or `None` for a family
    /// not counted yet (the spectrogram CNN, the fusion models).
    pub fn work(&self) -> Option<Work> {
        match self {
            ModelConfig::Haptr(c) => Some(haptr(c)),
            ModelConfig::Tcn(c) => Some(tcn(c)),
            ModelConfig::CnnRnn(c) => Some(cnn_rnn(c)),
            ModelConfig::Conv(c) => Some(conv_regressor(c)),
            ModelConfig::SpectrogramCnn(_) => None,
            ModelConfig::Fusion(_) => None,
        }
    }
}

/// One post-norm transformer encoder layer on `t` steps of `d` features: the Q, K, V and output
/// projections, the scores and the weighted sum of every head, the two feed-forward layers.
fn encoder_layer(t: usize, d: usize, heads: usize, ff: usize) -> Work {
    Work { macs: (4 * t * d * d + 2 * t * t * d + 2 * t * d * ff) as u64, exps: (heads * t * t) as u64, gelus: (t * ff) as u64 }
}

/// HAPTR: projection, encoder layers, the head over the per-step means; HAPTR2 adds the
/// Modality Attention Layer (a 1×1 squeeze and a GELU per modality, one-head attention with
/// modalities as queries and whole series as keys) and feeds the body `C + M` features.
fn haptr(c: &HaptrConfig) -> Work {
    let (t, d) = (c.seq_len, c.d_model);
    let (mal, features) = if c.modality_attention {
        let m = c.modalities.len();
        let squeeze = Work { macs: (t * c.modalities.iter().map(Vec::len).sum::<usize>()) as u64, gelus: (t * m) as u64, ..Work::default() };
        // Queries T×M·M, keys and values M×T·M each, scores T×M·M, weighted sum T×M·M, output T×M·M.
        let attention = Work { macs: (t * m * m + 2 * m * t * m + 3 * t * m * m) as u64, exps: (t * m) as u64, ..Work::default() };
        (squeeze + attention, c.n_channels + m)
    } else {
        (Work::default(), c.n_channels)
    };
    let layers = (0..c.n_layers).fold(Work::default(), |w, _| w + encoder_layer(t, d, c.n_heads, c.d_ff));
    mal + Work::macs(t * features * d) + layers + Work::macs(t * c.n_classes)
}

/// TCN: two dilated causal convolutions per block (and a 1×1 skip where the width changes),
/// then the MLP head on the mean over steps.
fn tcn(c: &TcnConfig) -> Work {
    let (t, h, k) = (c.seq_len, c.hidden, c.kernel);
    let mut w = Work::default();
    let mut c_in = c.n_channels;
    for _ in 0..c.levels {
        w = w + Work::macs(t * c_in * h * k + t * h * h * k);
        if c_in != h {
            w = w + Work::macs(t * c_in * h);
        }
        c_in = h;
    }
    w + Work::macs(h * c.mlp + c.mlp * c.n_classes)
}

/// One recurrent layer over `t` steps: an LSTM's four gates (three sigmoids, two tanh per unit
/// and step) or a GRU's three (two sigmoids, one tanh).
fn recurrent(t: usize, d_in: usize, h: usize, gru: bool) -> Work {
    let (gates, exps) = if gru { (3, 3) } else { (4, 5) };
    Work { macs: (t * gates * h * (d_in + h)) as u64, exps: (t * h * exps) as u64, ..Work::default() }
}

/// CNN-RNN: "same" convolutions, the recurrent layer over every step, the MLP head.
fn cnn_rnn(c: &CnnRnnConfig) -> Work {
    let t = c.seq_len;
    let mut w = Work::default();
    let mut c_in = c.n_channels;
    for _ in 0..c.conv_layers {
        w = w + Work::macs(t * c_in * c.conv_channels * c.kernel);
        c_in = c.conv_channels;
    }
    w + recurrent(t, c_in, c.hidden, c.gru) + Work::macs(c.hidden * c.mlp + c.mlp * c.n_classes)
}

/// The stiffness regressors: three stride-2 convolutions (kernel 3, padding 1), the recurrence
/// on what they leave (or a mean), the 512-256-128-64 head.
fn conv_regressor(c: &ConvRegressorConfig) -> Work {
    let mut t = c.seq_len;
    let mut w = Work::default();
    let mut c_in = c.n_channels;
    for f in c.filters() {
        t = (t + 2 - 3) / 2 + 1;
        w = w + Work::macs(t * c_in * f * 3);
        c_in = f;
    }
    let u = c.lstm_units;
    let (rnn, mut d) = match c.recurrent {
        RecurrentBlock::None => (Work::default(), c_in),
        RecurrentBlock::Lstm => (recurrent(t, c_in, u, false) + recurrent(t, u, u, false), u),
        RecurrentBlock::BiLstm => (recurrent(t, c_in, u, false) + recurrent(t, c_in, u, false), 2 * u),
    };
    let mut head = Work::default();
    for width in [512, 256, 128, 64] {
        head = head + Work::macs(d * width);
        d = width;
    }
    w + rnn + head + Work::macs(d * c.n_outputs)
}

#[cfg(test)]
mod tests {
    use crate::registry::ModelName;

    /// HAPTR-Light on 160 × 6, 8 classes, counted by hand: the projection 160·6·16 = 15,360; per
    /// layer the projections 4·160·16² = 163,840, the scores and weighted sums 2·160²·16 =
    /// 819,200 and the feed-forward 2·160·16·128 = 655,360, so 1,638,400 × 2 layers; the head
    /// 160·8 = 1,280. Exponentials: 4 heads · 160² · 2 layers = 204,800; GELUs 160·128·2 = 40,960.
    #[test]
    fn haptr_light_is_the_hand_count() {
        let w = ModelName::parse("haptr-light").unwrap().config(160, 6, 8, vec![]).work().unwrap();
        assert_eq!(w.macs, 15_360 + 2 * 1_638_400 + 1_280);
        assert_eq!((w.exps, w.gelus), (204_800, 40_960));
        let train = w.training();
        assert_eq!((train.macs, train.exps, train.gelus), (3 * w.macs, w.exps, 2 * w.gelus));
        // HAPTR2 adds the MAL (2 modalities of 3 channels) and 2 more input features.
        let w2 = ModelName::parse("haptr2-light").unwrap().config(160, 6, 8, vec![vec![0, 1, 2], vec![3, 4, 5]]).work().unwrap();
        let mal = 160 * 6 + 160 * 4 + 2 * 2 * 160 * 2 + 3 * 160 * 4;
        assert_eq!(w2.macs, w.macs + mal as u64 + 160 * 2 * 16);
        assert_eq!((w2.exps, w2.gelus), (w.exps + 320, w.gelus + 320));
    }

    /// TCN-Light and CNN-RNN, layer by layer, at the registry's sizes.
    #[test]
    fn tcn_and_cnn_rnn_follow_their_layers() {
        let cfg = ModelName::parse("tcn-light").unwrap().config(100, 6, 4, vec![]);
        let crate::registry::ModelConfig::Tcn(c) = &cfg else { panic!("tcn-light is a TCN") };
        let (h, k, m) = (c.hidden, c.kernel, c.mlp);
        let first = 100 * 6 * h * k + 100 * h * h * k + 100 * 6 * h;
        let rest = (c.levels - 1) * (2 * 100 * h * h * k);
        assert_eq!(cfg.work().unwrap().macs, (first + rest + h * m + m * 4) as u64);
        let cfg = ModelName::parse("cnn-rnn").unwrap().config(50, 3, 5, vec![]);
        let crate::registry::ModelConfig::CnnRnn(c) = &cfg else { panic!("cnn-rnn is a CNN-RNN") };
        let w = cfg.work().unwrap();
        assert_eq!(w.exps, (50 * c.hidden * 5) as u64, "3 sigmoids and 2 tanh per unit and step");
        // Two "same" convolutions (kernel 5, 3 → 64 → 64 channels), the LSTM's four gates over input and
        // hidden state at every step, the MLP head.
        assert_eq!((c.conv_layers, c.conv_channels, c.kernel, c.hidden, c.mlp), (2, 64, 5, 64, 64));
        let convs = 50 * 3 * 64 * 5 + 50 * 64 * 64 * 5;
        assert_eq!(w.macs, (convs + 50 * 4 * 64 * (64 + 64) + 64 * 64 + 64 * 5) as u64);
    }
}
