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
        let b = idx.len();
        let mut xs = Vec::with_capacity(b * self.seq_len * self.channels);
        let mut ps = Vec::with_capacity(b * self.seq_len);
        let mut ys = Vec::with_capacity(b);
        for &i in idx {
            xs.extend_from_slice(&self.x[i]);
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

/// Standardise, then crop/pad one signal to `seq_len`.
pub fn prepare_signal(signal: &Signal, norm: &Standardizer, seq_len: usize) -> touchstone_data::Result<(Vec<f32>, Vec<bool>)> {
    let z = norm.apply(signal)?;
    let f = fix_length(&z, seq_len);
    Ok((f.data, f.pad_mask))
}
