//! Samples turned into fixed-length, standardised arrays once, and batches of them into tensors.

use burn::tensor::{Bool, Device, Int, Tensor, TensorData};
use touchstone_data::transform::{fix_length, Standardizer};
use touchstone_data::{Dataset, Signal};

/// A dataset ready for a fixed-length model: `[T * C]` per sample, a padding mask, labels.
pub struct Prepared {
    pub seq_len: usize,
    pub channels: usize,
    pub x: Vec<Vec<f32>>,
    pub pad: Vec<Vec<bool>>,
    pub labels: Vec<usize>,
    /// True when some sample needed padding (so the mask matters).
    pub any_padding: bool,
}

impl Prepared {
    pub fn new(ds: &Dataset, norm: &Standardizer, seq_len: usize) -> touchstone_data::Result<Prepared> {
        let labels = ds.labels()?;
        let mut x = Vec::with_capacity(ds.len());
        let mut pad = Vec::with_capacity(ds.len());
        for s in &ds.samples {
            let (d, p) = prepare_signal(&s.signal, norm, seq_len)?;
            x.push(d);
            pad.push(p);
        }
        let any_padding = pad.iter().any(|p| p.iter().any(|&b| b));
        Ok(Prepared { seq_len, channels: ds.n_channels(), x, pad, labels, any_padding })
    }

    pub fn len(&self) -> usize {
        self.x.len()
    }
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// Input `[B, T, C]`, padding mask `[B, T]` (if any sample is padded), labels `[B]`.
    pub fn batch(&self, idx: &[usize], device: &Device) -> (Tensor<3>, Option<Tensor<2, Bool>>, Tensor<1, Int>) {
        self.batch_with(idx, device, |_, _| {})
    }

    /// As [`batch`](Self::batch), with each sample's `[T * C]` copy augmented in place.
    pub fn batch_augmented(
        &self,
        idx: &[usize],
        device: &Device,
        aug: &Augment,
        rng: &mut impl rand::Rng,
    ) -> (Tensor<3>, Option<Tensor<2, Bool>>, Tensor<1, Int>) {
        let c = self.channels;
        self.batch_with(idx, device, |x, valid| aug.apply(x, valid, c, rng))
    }

    fn batch_with(
        &self,
        idx: &[usize],
        device: &Device,
        mut edit: impl FnMut(&mut [f32], usize),
    ) -> (Tensor<3>, Option<Tensor<2, Bool>>, Tensor<1, Int>) {
        let b = idx.len();
        let n = self.seq_len * self.channels;
        let mut xs = Vec::with_capacity(b * n);
        let mut ps = Vec::with_capacity(b * self.seq_len);
        let mut ys = Vec::with_capacity(b);
        for &i in idx {
            let start = xs.len();
            xs.extend_from_slice(&self.x[i]);
            let valid = self.pad[i].iter().filter(|&&p| !p).count();
            edit(&mut xs[start..start + n], valid);
            ps.extend_from_slice(&self.pad[i]);
            ys.push(self.labels[i] as i64);
        }
        let x = Tensor::from_data(TensorData::new(xs, [b, self.seq_len, self.channels]), device);
        let pad = self
            .any_padding
            .then(|| Tensor::<2, Bool>::from_data(TensorData::new(ps, [b, self.seq_len]), device));
        let y = Tensor::<1, Int>::from_data(TensorData::new(ys, [b]), device);
        (x, pad, y)
    }
}

/// Training-time augmentation of standardised signals. Window-cut terrain data and activity
/// recordings have no fixed phase, so a model should not key on absolute time positions;
/// small data sets (BasicMotions: 40 training cases) overfit without it.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct Augment {
    /// Circular shift of the valid steps by up to this fraction of their length.
    pub shift: f32,
    /// Per-sample amplitude scaling by a factor in 1 ± `scale`.
    pub scale: f32,
    /// Additive Gaussian jitter (in standard deviations of the standardised channel).
    pub noise: f32,
}

impl Default for Augment {
    fn default() -> Self {
        Augment { shift: 0.1, scale: 0.1, noise: 0.03 }
    }
}

impl Augment {
    pub fn none() -> Self {
        Augment { shift: 0.0, scale: 0.0, noise: 0.0 }
    }

    pub fn is_none(&self) -> bool {
        self.shift == 0.0 && self.scale == 0.0 && self.noise == 0.0
    }

    /// `x`: `[T * C]`, of which the first `valid` steps are real (the rest padding).
    pub fn apply(&self, x: &mut [f32], valid: usize, c: usize, rng: &mut impl rand::Rng) {
        if valid > 1 && self.shift > 0.0 {
            let max = ((valid as f32 * self.shift) as usize).min(valid - 1);
            if max > 0 {
                let k = rng.random_range(0..=2 * max) as isize - max as isize;
                x[..valid * c].rotate_right((k.rem_euclid(valid as isize) as usize) * c);
            }
        }
        let s = if self.scale > 0.0 { 1.0 + rng.random_range(-self.scale..self.scale) } else { 1.0 };
        for v in &mut x[..valid * c] {
            *v *= s;
            if self.noise > 0.0 {
                *v += self.noise * standard_normal(rng);
            }
        }
    }
}

/// Standardise, then crop/pad one signal to `seq_len`.
pub fn prepare_signal(signal: &Signal, norm: &Standardizer, seq_len: usize) -> touchstone_data::Result<(Vec<f32>, Vec<bool>)> {
    let z = norm.apply(signal)?;
    let f = fix_length(&z, seq_len);
    Ok((f.data, f.pad_mask))
}

/// Box-Muller: one N(0, 1) draw (two uniforms; no extra crate for one distribution).
pub fn standard_normal(rng: &mut impl rand::Rng) -> f32 {
    let u1: f32 = rng.random_range(f32::EPSILON..1.0);
    let u2: f32 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
}
