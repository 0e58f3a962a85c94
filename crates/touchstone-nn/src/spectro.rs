//! The spectrogram CNN of Vulpi et al. (2021), as BorealTC re-implements it (`CNNTerrain` in
//! `utils/models.py`, LaRocque et al. 2024): the input is each sensor channel's spectrogram laid
//! out as an image `[sensor channels][frequency bins][frames]`; a 1 × 1 convolution mixes the
//! sensor channels, BatchNorm2d, one `k × k` "same" convolution of `filters` filters, ReLU,
//! flatten, one linear layer to the classes. Published values: 3 filters of 3 × 3.
//!
//! The network reads the spectrogram front-end's output (`touchstone_data::features`): steps are
//! frames, channels are `sensor × bin` (bins fastest), which this module reshapes into the image.

use burn::config::Config;
use burn::module::Module;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{BatchNorm, BatchNormConfig, Dropout, DropoutConfig, Linear, LinearConfig, PaddingConfig2d};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor};

/// Hyper-parameters of the spectrogram CNN (Vulpi et al., 2021): one serialisable struct, stored in the model manifest.
#[derive(Config, Debug, PartialEq)]
pub struct SpectrogramCnnConfig {
    /// Input features per frame: sensor channels × `bins`.
    pub n_channels: usize,
    /// Frames.
    pub seq_len: usize,
    /// Classes.
    pub n_classes: usize,
    /// Frequency bins per sensor channel (the front-end's `window / 2 + 1`).
    pub bins: usize,
    /// Filters of the 3×3 convolution.
    #[config(default = 3)]
    pub filters: usize,
    /// Kernel size of the 3×3 convolution.
    #[config(default = 3)]
    pub kernel: usize,
    /// Before the output layer (the published network has none).
    #[config(default = 0.0)]
    pub dropout: f64,
}

/// Vulpi et al.'s spectrogram CNN: a 1×1 convolution mixing the sensors, BatchNorm, a 3×3 convolution, a linear layer.
#[derive(Module, Debug)]
pub struct SpectrogramCnn {
    /// 1×1 convolution across the sensor channels.
    pub mix: Conv2d,
    /// BatchNorm after it.
    pub norm: BatchNorm,
    /// The 3×3 convolution over frames × bins.
    pub conv: Conv2d,
    /// Output layer.
    pub out: Linear,
    dropout: Dropout,
    /// Sensor channels.
    #[module(skip)]
    pub sensors: usize,
    /// Frequency bins per sensor channel.
    #[module(skip)]
    pub bins: usize,
}

impl SpectrogramCnnConfig {
    /// Sensor channels (`n_channels / bins`).
    pub fn sensors(&self) -> usize {
        self.n_channels / self.bins.max(1)
    }

    /// A freshly initialised network.
    pub fn init(&self, device: &Device) -> SpectrogramCnn {
        let s = self.sensors();
        SpectrogramCnn {
            mix: Conv2dConfig::new([s, s], [1, 1]).init(device),
            norm: BatchNormConfig::new(s).init(device),
            conv: Conv2dConfig::new([s, self.filters], [self.kernel, self.kernel]).with_padding(PaddingConfig2d::Same).init(device),
            out: LinearConfig::new(self.filters * self.bins * self.seq_len, self.n_classes).init(device),
            dropout: DropoutConfig::new(self.dropout).init(),
            sensors: s,
            bins: self.bins,
        }
    }

    /// `field: what was expected` for a configuration that cannot be built.
    pub fn validate(&self) -> std::result::Result<(), String> {
        if self.bins == 0 || !self.n_channels.is_multiple_of(self.bins) {
            return Err(format!("bins: {}, expected a divisor of n_channels {} (sensor channels × bins)", self.bins, self.n_channels));
        }
        if !(1..=1024).contains(&self.filters) || !(1..=15).contains(&self.kernel) || self.kernel.is_multiple_of(2) {
            return Err(format!("filters {} / kernel {}: expected 1 to 1024 filters and an odd kernel of 1 to 15", self.filters, self.kernel));
        }
        Ok(())
    }
}

impl SpectrogramCnn {
    /// `x`: `[B, frames, sensors · bins]` → logits `[B, K]`.
    pub fn forward(&self, x: Tensor<3>) -> Tensor<2> {
        let [b, frames, _] = x.dims();
        // [B, F, S, N] → [B, S, N, F]: sensors as image channels, bins × frames as the image.
        let img: Tensor<4> = x.reshape([b, frames, self.sensors, self.bins]).permute([0, 2, 3, 1]);
        let h = relu(self.conv.forward(self.norm.forward(self.mix.forward(img))));
        // Flattened as PyTorch's nn.Flatten does: filter, bin, frame.
        let flat: Tensor<2> = h.reshape([b as i32, -1]);
        self.out.forward(self.dropout.forward(flat))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn published_layout_and_parameter_count() {
        let _turn = crate::training_turn();
        let dev = Device::flex();
        // 10 sensor channels, 11 bins, 7 frames, 4 classes: BorealTC's Vulpi input.
        let cfg = SpectrogramCnnConfig::new(110, 7, 4, 11);
        let m = cfg.init(&dev);
        let y = m.forward(Tensor::zeros([2, 7, 110], &dev));
        assert_eq!(y.dims(), [2, 4]);
        // 1×1 conv 10·10 + 10, BN 2·10 (+ 2·10 running), 3×3 conv 10·3·9 + 3, linear 231·4 + 4.
        let trainable = 110 + 20 + 273 + 231 * 4 + 4;
        assert_eq!(m.num_params(), trainable + 20);
        assert!(SpectrogramCnnConfig::new(110, 7, 4, 12).validate().is_err());
    }
}
