//! The thesis's stiffness estimators (section 2.4.4): a 1-D convolutional feature extractor
//! (three Conv1d blocks, kernel 3, stride 2, each with BatchNorm and ReLU), optionally followed by
//! a recurrent block, and a fully connected regression block 512-256-128-64-out.
//! - `cnn`: filters 128, 256, 512, then global average pooling over time.
//! - `cnn-lstm`: filters 128, 256, 256, then two stacked LSTM layers of 128 units (last step).
//! - `cnn-bilstm`: filters 128, 256, 256, then one bidirectional LSTM of 128 units per
//!   direction, the two final states concatenated.
//!
//! `n_outputs` is 1 for a regression target (k, standardised); with K outputs the same network
//! classifies. Input is end-padded to the model's length; the stride-2 convolutions see the
//! zero (mean) padding, which is why the regressors are meant for fixed-length episodes.

use crate::tcn::ConvBlock;
use burn::config::Config;
use burn::module::{Module, Param};
use burn::nn::conv::Conv1dConfig;
use burn::nn::{BatchNorm, BatchNormConfig, BiLstm, BiLstmConfig, Dropout, DropoutConfig, Linear, LinearConfig, Lstm, LstmConfig, PaddingConfig1d};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor};
use serde::{Deserialize, Serialize};

/// What follows the convolutions of a stiffness regressor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RecurrentBlock {
    /// Global average pooling: the pure CNN.
    None,
    /// Two stacked LSTM layers.
    Lstm,
    /// One bidirectional LSTM layer.
    BiLstm,
}

/// Hyper-parameters of the CNN / CNN-LSTM / CNN-BiLSTM regressors (thesis section 2.4.4).
#[derive(Config, Debug, PartialEq)]
pub struct ConvRegressorConfig {
    /// Input channels per time step.
    pub n_channels: usize,
    /// Time steps.
    pub seq_len: usize,
    /// Outputs (1 for one real target; classes when used as a classifier).
    pub n_outputs: usize,
    /// What follows the convolutions.
    pub recurrent: RecurrentBlock,
    /// Hidden units of each LSTM.
    #[config(default = 128)]
    pub lstm_units: usize,
    /// Dropout probability.
    #[config(default = 0.1)]
    pub dropout: f64,
}

/// The recurrent layers of a stiffness regressor.
#[derive(Module, Debug)]
pub enum Recurrence {
    /// Two stacked LSTMs.
    Stacked(Vec<Lstm>),
    /// One bidirectional LSTM.
    Bidirectional(BiLstm),
}

/// A stiffness regressor: three convolution blocks, an optional recurrence, a fully connected head.
#[derive(Module, Debug)]
pub struct ConvRegressor {
    /// The three convolution blocks.
    pub convs: Vec<ConvBlock>,
    /// The recurrence (`None`: global average pooling).
    pub recurrence: Option<Recurrence>,
    /// Fully connected layers (512, 256, 128, 64).
    pub head: Vec<Linear>,
    /// Output layer.
    pub out: Linear,
    dropout: Dropout,
}

/// Widths of the fully connected block before the output layer.
const HEAD: [usize; 4] = [512, 256, 128, 64];

impl ConvRegressorConfig {
    /// Filters of the three convolution blocks.
    pub fn filters(&self) -> [usize; 3] {
        match self.recurrent {
            RecurrentBlock::None => [128, 256, 512],
            _ => [128, 256, 256],
        }
    }

    /// A freshly initialised network.
    pub fn init(&self, device: &Device) -> ConvRegressor {
        let filters = self.filters();
        let mut c_in = self.n_channels;
        let convs = filters
            .iter()
            .map(|&f| {
                let block = ConvBlock {
                    conv: Conv1dConfig::new(c_in, f, 3).with_stride(2).with_padding(PaddingConfig1d::Explicit(1, 1)).init(device),
                    norm: BatchNormConfig::new(f).init(device),
                };
                c_in = f;
                block
            })
            .collect();
        let u = self.lstm_units;
        let (recurrence, features) = match self.recurrent {
            RecurrentBlock::None => (None, filters[2]),
            RecurrentBlock::Lstm => {
                let layers = vec![LstmConfig::new(filters[2], u, true).init(device), LstmConfig::new(u, u, true).init(device)];
                (Some(Recurrence::Stacked(layers.into_iter().map(|l| with_forget_bias_one(l, device)).collect())), u)
            }
            RecurrentBlock::BiLstm => {
                let mut bi = BiLstmConfig::new(filters[2], u, true).init(device);
                bi.forward = with_forget_bias_one(bi.forward, device);
                bi.reverse = with_forget_bias_one(bi.reverse, device);
                (Some(Recurrence::Bidirectional(bi)), 2 * u)
            }
        };
        let mut d = features;
        let head = HEAD
            .iter()
            .map(|&w| {
                let l = LinearConfig::new(d, w).init(device);
                d = w;
                l
            })
            .collect();
        ConvRegressor {
            convs,
            recurrence,
            head,
            out: LinearConfig::new(d, self.n_outputs).init(device),
            dropout: DropoutConfig::new(self.dropout).init(),
        }
    }
}

/// The forget gate's bias starts at 1 (input transform 1, hidden transform 0; the other gates
/// keep burn's initialisation), as Keras' LSTM does (`unit_forget_bias`) and as Jozefowicz et al.
/// (2015) recommend: with burn's zero-mean bias the forget gate starts near σ(0) = ½, so a cell
/// keeps half its state per step and the gradient to the early steps vanishes over the 25 steps
/// the convolutions leave; the CNN-LSTM then sat on the mean-prediction loss for the first ten
/// epochs of every run.
fn with_forget_bias_one(mut lstm: Lstm, device: &Device) -> Lstm {
    let u = lstm.d_hidden;
    if let Some(gate) = lstm.forget_gate.as_mut() {
        gate.input_transform.bias = Some(Param::from_tensor(Tensor::<1>::ones([u], device)));
        gate.hidden_transform.bias = Some(Param::from_tensor(Tensor::<1>::zeros([u], device)));
    }
    lstm
}

impl ConvRegressor {
    /// The BatchNorms of the convolution blocks.
    pub fn norms(&self) -> impl Iterator<Item = &BatchNorm> {
        self.convs.iter().map(|c| &c.norm)
    }

    /// `x`: `[B, T, C]` → `[B, n_outputs]`.
    pub fn forward(&self, x: Tensor<3>) -> Tensor<2> {
        let mut h = x.swap_dims(1, 2); // [B, C, T]
        for c in &self.convs {
            h = relu(c.norm.forward(c.conv.forward(h)));
        }
        let features: Tensor<2> = match &self.recurrence {
            None => h.mean_dim(2).squeeze_dim(2),
            Some(Recurrence::Stacked(layers)) => {
                let mut seq = h.swap_dims(1, 2); // [B, T', F]
                for l in layers {
                    seq = l.forward(seq, None).0;
                }
                let t = seq.dims()[1];
                seq.narrow(1, t - 1, 1).squeeze_dim(1)
            }
            Some(Recurrence::Bidirectional(bi)) => {
                // Final states of both directions: [2, B, U] → [B, 2U].
                let (_, state) = bi.forward(h.swap_dims(1, 2), None);
                let hid = state.hidden;
                let [_, b, u] = hid.dims();
                Tensor::cat(vec![hid.clone().narrow(0, 0, 1).reshape([b, u]), hid.narrow(0, 1, 1).reshape([b, u])], 1)
            }
        };
        let mut z = features;
        for l in &self.head {
            z = self.dropout.forward(relu(l.forward(z)));
        }
        self.out.forward(z)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shapes_and_parameter_counts_follow_the_thesis_layout() {
        // Draws from the device RNG: take turns with the seeded trainings in this test binary.
        let _turn = crate::training_turn();
        let dev = Device::flex();
        for (kind, feat) in [(RecurrentBlock::None, 512), (RecurrentBlock::Lstm, 128), (RecurrentBlock::BiLstm, 256)] {
            let cfg = ConvRegressorConfig::new(12, 200, 1, kind);
            let m = cfg.init(&dev);
            let y = m.forward(Tensor::zeros([3, 200, 12], &dev));
            assert_eq!(y.dims(), [3, 1], "{kind:?}");
            // The head: feat→512→256→128→64→1 (weights + biases).
            let head = feat * 512 + 512 + 512 * 256 + 256 + 256 * 128 + 128 + 128 * 64 + 64 + 64 + 1;
            let f = cfg.filters();
            let conv = 12 * f[0] * 3 + f[0] + f[0] * f[1] * 3 + f[1] + f[1] * f[2] * 3 + f[2] + 2 * (f[0] + f[1] + f[2]);
            let rnn = match kind {
                RecurrentBlock::None => 0,
                // An LSTM layer: 4 gates × (input + hidden weights + input and hidden biases).
                RecurrentBlock::Lstm => 4 * (256 * 128 + 128 * 128 + 2 * 128) + 4 * (128 * 128 + 128 * 128 + 2 * 128),
                RecurrentBlock::BiLstm => 2 * 4 * (256 * 128 + 128 * 128 + 2 * 128),
            };
            let running = 2 * (f[0] + f[1] + f[2]);
            assert_eq!(m.num_params() - running, head + conv + rnn, "{kind:?}");
            // Every LSTM's forget gate starts with bias 1 (input side 1, hidden side 0).
            let lstms: Vec<&Lstm> = match &m.recurrence {
                None => vec![],
                Some(Recurrence::Stacked(layers)) => layers.iter().collect(),
                Some(Recurrence::Bidirectional(bi)) => vec![&bi.forward, &bi.reverse],
            };
            assert_eq!(lstms.len(), [0, 2, 2][kind as usize]);
            for l in lstms {
                let gate = l.forget_gate.as_ref().unwrap();
                let bias = |lin: &Linear| lin.bias.as_ref().unwrap().val().into_data().iter::<f32>().collect::<Vec<_>>();
                assert_eq!(bias(&gate.input_transform), vec![1.0; 128], "{kind:?}");
                assert_eq!(bias(&gate.hidden_transform), vec![0.0; 128], "{kind:?}");
            }
        }
    }
}
