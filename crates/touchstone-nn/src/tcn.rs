//! The two convolutional/recurrent baselines of the thesis's comparison:
//! - [`Tcn`]: a temporal convolutional network (Bai et al. 2018): residual blocks of two dilated
//!   *causal* convolutions (dilation 2^level), ReLU and dropout, a 1x1 convolution on the skip path
//!   where the width changes; masked mean over time, then an MLP head.
//! - [`CnnRnn`]: 1-D convolution blocks (Conv + BatchNorm + ReLU) followed by an LSTM or GRU and
//!   an MLP head on the hidden state of each sequence's last real step, so variable-length
//!   (end-padded) input is handled by masking.

use burn::config::Config;
use burn::module::Module;
use burn::nn::conv::{Conv1d, Conv1dConfig};
use burn::nn::{BatchNorm, BatchNormConfig, Dropout, DropoutConfig, Gru, GruConfig, Linear, LinearConfig, Lstm, LstmConfig, PaddingConfig1d};
use burn::tensor::activation::relu;
use burn::tensor::{Bool, Device, Int, Tensor};

/// Hyper-parameters of a temporal convolutional network.
#[derive(Config, Debug, PartialEq)]
pub struct TcnConfig {
    /// Input channels per time step.
    pub n_channels: usize,
    /// Time steps.
    pub seq_len: usize,
    /// Outputs: classes (1 for a regression target).
    pub n_classes: usize,
    /// Residual blocks; block i dilates by 2^i (capped at the sequence length).
    pub levels: usize,
    /// Channels of every block.
    pub hidden: usize,
    /// Width of the MLP head's hidden layer.
    pub mlp: usize,
    /// Kernel size of every convolution.
    #[config(default = 3)]
    pub kernel: usize,
    /// Dropout probability.
    #[config(default = 0.1)]
    pub dropout: f64,
}

/// A residual block: two dilated causal convolutions, with a 1×1 skip where the width changes.
#[derive(Module, Debug)]
pub struct TcnBlock {
    /// First dilated convolution.
    pub conv1: Conv1d,
    /// Second dilated convolution.
    pub conv2: Conv1d,
    /// 1×1 convolution on the skip path (`None` when the widths agree).
    pub skip: Option<Conv1d>,
    dropout: Dropout,
}

impl TcnBlock {
    fn causal(c_in: usize, c_out: usize, k: usize, d: usize, device: &Device) -> Conv1d {
        // Pad (k-1)·d on the left only: output step t sees inputs ≤ t.
        Conv1dConfig::new(c_in, c_out, k).with_dilation(d).with_padding(PaddingConfig1d::Explicit((k - 1) * d, 0)).init(device)
    }
    fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        let h = self.dropout.forward(relu(self.conv1.forward(x.clone())));
        let h = self.dropout.forward(relu(self.conv2.forward(h)));
        let res = match &self.skip {
            Some(s) => s.forward(x),
            None => x,
        };
        relu(h + res)
    }
}

/// A temporal convolutional network: residual blocks, a masked mean over the steps, an MLP head.
#[derive(Module, Debug)]
pub struct Tcn {
    /// The residual blocks.
    pub blocks: Vec<TcnBlock>,
    /// Hidden layer of the head.
    pub fc: Linear,
    /// Output layer.
    pub out: Linear,
    dropout: Dropout,
}

impl TcnConfig {
    /// A freshly initialised network.
    pub fn init(&self, device: &Device) -> Tcn {
        let blocks = (0..self.levels)
            .map(|i| {
                let c_in = if i == 0 { self.n_channels } else { self.hidden };
                let d = (1usize << i.min(30)).min(self.seq_len.max(1));
                TcnBlock {
                    conv1: TcnBlock::causal(c_in, self.hidden, self.kernel, d, device),
                    conv2: TcnBlock::causal(self.hidden, self.hidden, self.kernel, d, device),
                    skip: (c_in != self.hidden).then(|| Conv1dConfig::new(c_in, self.hidden, 1).init(device)),
                    dropout: DropoutConfig::new(self.dropout).init(),
                }
            })
            .collect();
        Tcn {
            blocks,
            fc: LinearConfig::new(self.hidden, self.mlp).init(device),
            out: LinearConfig::new(self.mlp, self.n_classes).init(device),
            dropout: DropoutConfig::new(self.dropout).init(),
        }
    }
}

/// Mean over the real (unpadded) steps of `h` `[B, C, T]` → `[B, C]`.
fn masked_mean(h: Tensor<3>, pad: Option<Tensor<2, Bool>>) -> Tensor<2> {
    match pad {
        None => h.mean_dim(2).squeeze_dim(2),
        Some(p) => {
            let keep = p.bool_not().float().unsqueeze_dim::<3>(1); // [B, 1, T]
            let n = keep.clone().sum_dim(2).clamp_min(1.0); // [B, 1, 1]
            (h * keep).sum_dim(2).div(n).squeeze_dim(2)
        }
    }
}

impl Tcn {
    /// `x`: `[B, T, C]` → logits `[B, K]`.
    pub fn forward(&self, x: Tensor<3>, pad: Option<Tensor<2, Bool>>) -> Tensor<2> {
        let mut h = x.swap_dims(1, 2);
        let t = h.dims()[2];
        for b in &self.blocks {
            h = b.forward(h).narrow(2, 0, t);
        }
        let z = masked_mean(h, pad);
        self.out.forward(self.dropout.forward(relu(self.fc.forward(z))))
    }
}

/// Hyper-parameters of the CNN-RNN baseline.
#[derive(Config, Debug, PartialEq)]
pub struct CnnRnnConfig {
    /// Input channels per time step.
    pub n_channels: usize,
    /// Time steps.
    pub seq_len: usize,
    /// Classes.
    pub n_classes: usize,
    /// Convolution blocks.
    #[config(default = 2)]
    pub conv_layers: usize,
    /// Filters of each convolution.
    #[config(default = 64)]
    pub conv_channels: usize,
    /// Kernel size of each convolution.
    #[config(default = 5)]
    pub kernel: usize,
    /// `true`: GRU, `false`: LSTM.
    #[config(default = false)]
    pub gru: bool,
    /// Hidden units of the recurrent layer.
    #[config(default = 64)]
    pub hidden: usize,
    /// Width of the MLP head's hidden layer.
    #[config(default = 64)]
    pub mlp: usize,
    /// Dropout probability.
    #[config(default = 0.1)]
    pub dropout: f64,
}

/// Conv1d followed by BatchNorm (ReLU applied by the caller); shared with the stiffness nets.
#[derive(Module, Debug)]
pub struct ConvBlock {
    /// The convolution.
    pub conv: Conv1d,
    /// Its BatchNorm.
    pub norm: BatchNorm,
}

/// CNN-RNN's recurrent layer.
#[derive(Module, Debug)]
pub enum Recurrent {
    /// An LSTM.
    Lstm(Lstm),
    /// A GRU.
    Gru(Gru),
}

/// The CNN-RNN baseline: convolution blocks, a recurrent layer, an MLP head.
#[derive(Module, Debug)]
pub struct CnnRnn {
    /// The convolution blocks.
    pub convs: Vec<ConvBlock>,
    /// The recurrent layer.
    pub rnn: Recurrent,
    /// Hidden layer of the head.
    pub fc: Linear,
    /// Output layer.
    pub out: Linear,
    dropout: Dropout,
}

impl CnnRnnConfig {
    /// A freshly initialised network.
    pub fn init(&self, device: &Device) -> CnnRnn {
        let convs = (0..self.conv_layers)
            .map(|i| ConvBlock {
                conv: Conv1dConfig::new(if i == 0 { self.n_channels } else { self.conv_channels }, self.conv_channels, self.kernel)
                    .with_padding(PaddingConfig1d::Same)
                    .init(device),
                norm: BatchNormConfig::new(self.conv_channels).init(device),
            })
            .collect();
        let d_in = if self.conv_layers == 0 { self.n_channels } else { self.conv_channels };
        let rnn = if self.gru {
            Recurrent::Gru(GruConfig::new(d_in, self.hidden, true).init(device))
        } else {
            Recurrent::Lstm(LstmConfig::new(d_in, self.hidden, true).init(device))
        };
        CnnRnn {
            convs,
            rnn,
            fc: LinearConfig::new(self.hidden, self.mlp).init(device),
            out: LinearConfig::new(self.mlp, self.n_classes).init(device),
            dropout: DropoutConfig::new(self.dropout).init(),
        }
    }
}

impl CnnRnn {
    /// The BatchNorms of the convolution blocks.
    pub fn norms(&self) -> impl Iterator<Item = &BatchNorm> {
        self.convs.iter().map(|c| &c.norm)
    }

    /// `x`: `[B, T, C]` → logits `[B, K]`, from the hidden state at each sequence's last real step.
    pub fn forward(&self, x: Tensor<3>, pad: Option<Tensor<2, Bool>>) -> Tensor<2> {
        let [b, t, _] = x.dims();
        let device = x.device();
        // Zero the padded steps before every convolution: the "same" zero padding of an unpadded
        // sequence then matches exactly, so the real steps never see what follows the end.
        let keep = pad.clone().map(|p| p.bool_not().float().unsqueeze_dim::<3>(1)); // [B, 1, T]
        let zero_pad = |h: Tensor<3>| match &keep {
            Some(k) => h * k.clone(),
            None => h,
        };
        let mut h = zero_pad(x.swap_dims(1, 2));
        for c in &self.convs {
            h = zero_pad(relu(c.norm.forward(c.conv.forward(h))));
        }
        let seq = h.swap_dims(1, 2); // [B, T, F]
        let out = match &self.rnn {
            Recurrent::Lstm(l) => l.forward(seq, None).0,
            Recurrent::Gru(g) => g.forward(seq, None),
        }; // [B, T, H]
        let last = match pad {
            None => out.narrow(1, t - 1, 1).squeeze_dim(1),
            Some(p) => {
                // One-hot weight on step (length - 1) of each sequence.
                let len: Tensor<1, Int> = p.bool_not().int().sum_dim(1).squeeze_dim(1);
                let steps = Tensor::<1, Int>::arange(0..t as i64, &device).unsqueeze_dim::<2>(0).repeat_dim(0, b);
                let pick = steps.equal(len.sub_scalar(1).unsqueeze_dim::<2>(1).repeat_dim(1, t)).float().unsqueeze_dim::<3>(2);
                (out * pick).sum_dim(1).squeeze_dim(1)
            }
        };
        self.out.forward(self.dropout.forward(relu(self.fc.forward(last))))
    }
}
