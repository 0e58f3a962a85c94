//! Samples turned into fixed-length, standardised arrays once, and batches of them into tensors.

use burn::tensor::{Bool, Device, Int, Tensor, TensorData};
use touchstone_data::transform::{fix_length, Standardizer, TargetScale};
use touchstone_data::{Dataset, Signal, TaskKind};

/// One model input: the signal `[B, T, C]`, its padding mask, and the streams (modalities at
/// their own rates) with theirs.
pub struct Batch {
    /// Signals `[B, T, C]`.
    pub x: Tensor<3>,
    /// `[B, T]`, `true` on padded steps; `None` when nothing is padded.
    pub pad: Option<Tensor<2, Bool>>,
    /// One entry per stream.
    pub streams: Vec<crate::fusion::StreamBatch>,
}

/// One stream of a prepared dataset: `[T_s * C_s]` per sample, fixed to `seq_len` steps.
pub struct PreparedStream {
    /// An image (pixels, not time steps).
    pub image: bool,
    /// Steps (or pixels) every sample is fixed to.
    pub seq_len: usize,
    /// Channels per step.
    pub channels: usize,
    /// `[seq_len * channels]` per sample, standardised.
    pub x: Vec<Vec<f32>>,
    /// `[seq_len]` per sample, `true` on padding.
    pub pad: Vec<Vec<bool>>,
    /// True when some sample needed padding.
    pub any_padding: bool,
}

/// A dataset ready for a fixed-length model: `[T * C]` per sample, a padding mask, labels.
pub struct Prepared {
    /// Steps every sample is fixed to.
    pub seq_len: usize,
    /// Channels per step.
    pub channels: usize,
    /// `[seq_len * channels]` per sample, standardised.
    pub x: Vec<Vec<f32>>,
    /// `[seq_len]` per sample, `true` on padding.
    pub pad: Vec<Vec<bool>>,
    /// Class index per sample (all 0 for regression and multi-label).
    pub labels: Vec<usize>,
    /// Regression: the standardised targets (then `labels` are all 0); empty for classification.
    pub values: Vec<f32>,
    /// Regression: the target's SD, to report errors in its units.
    pub value_sd: f64,
    /// True when some sample needed padding (so the mask matters).
    pub any_padding: bool,
    /// Modalities at their own rates, each standardised with its own statistics.
    pub streams: Vec<PreparedStream>,
    /// Multi-label: `[N * L]` 0/1 indicators (then `labels` are all 0); empty otherwise.
    pub multi_hot: Vec<f32>,
    /// Multi-label: labels per sample (0 otherwise).
    pub n_labels: usize,
}

impl Prepared {
    /// A classification set, or a regression set when `target` (the training split's target
    /// scale) is given.
    pub fn new(ds: &Dataset, norm: &Standardizer, seq_len: usize, target: Option<&TargetScale>) -> touchstone_data::Result<Prepared> {
        let (labels, values, value_sd) = match (ds.task, target) {
            (TaskKind::Regression, Some(scale)) => {
                let values = ds.real_targets()?.into_iter().map(|v| scale.standardise(v) as f32).collect();
                (vec![0; ds.len()], values, scale.sd)
            }
            (TaskKind::Regression, None) => {
                return Err(touchstone_data::DataError::invalid(format!("{}: a regression set needs its target scale", ds.name)))
            }
            (TaskKind::MultiLabel, _) => (vec![0; ds.len()], Vec::new(), 1.0),
            _ => (ds.labels()?, Vec::new(), 1.0),
        };
        let (multi_hot, n_labels) = if ds.task == TaskKind::MultiLabel { (ds.multi_hot()?, ds.n_classes()) } else { (Vec::new(), 0) };
        let mut x = Vec::with_capacity(ds.len());
        let mut pad = Vec::with_capacity(ds.len());
        for s in &ds.samples {
            let (d, p) = prepare_signal(&s.signal, norm, seq_len)?;
            x.push(d);
            pad.push(p);
        }
        let any_padding = pad.iter().any(|p| p.iter().any(|&b| b));
        Ok(Prepared { seq_len, channels: ds.n_channels(), x, pad, labels, values, value_sd, any_padding, streams: Vec::new(), multi_hot, n_labels })
    }

    /// Adds `ds`'s streams, standardised by `norms` and fixed to `lens` steps.
    pub fn with_streams(mut self, ds: &Dataset, norms: &[Standardizer], lens: &[usize]) -> touchstone_data::Result<Prepared> {
        let images: Vec<bool> = ds.streams.iter().map(|s| s.image.is_some()).collect();
        self.streams = norms
            .iter()
            .zip(lens)
            .enumerate()
            .map(|(i, (norm, &seq_len))| {
                let (mut x, mut pad) = (Vec::with_capacity(ds.len()), Vec::with_capacity(ds.len()));
                for s in &ds.samples {
                    let signal =
                        s.streams.get(i).ok_or_else(|| touchstone_data::DataError::invalid(format!("{}: a sample lacks stream {i}", ds.name)))?;
                    let (d, p) = prepare_signal(signal, norm, seq_len)?;
                    x.push(d);
                    pad.push(p);
                }
                let any_padding = pad.iter().any(|p: &Vec<bool>| p.iter().any(|&b| b));
                Ok(PreparedStream { image: images.get(i).copied().unwrap_or(false), seq_len, channels: norm.mean.len(), x, pad, any_padding })
            })
            .collect::<touchstone_data::Result<_>>()?;
        Ok(self)
    }

    /// Samples.
    pub fn len(&self) -> usize {
        self.x.len()
    }
    /// No samples.
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }
    /// The targets are real values.
    pub fn is_regression(&self) -> bool {
        !self.values.is_empty()
    }
    /// The targets are label sets.
    pub fn is_multilabel(&self) -> bool {
        self.n_labels > 0
    }

    /// Multi-label targets `[B, L]` (0/1) of the samples at `idx`.
    pub fn multi_batch(&self, idx: &[usize], device: &Device) -> Tensor<2> {
        let l = self.n_labels;
        let v: Vec<f32> = idx.iter().flat_map(|&i| self.multi_hot[i * l..(i + 1) * l].iter().copied()).collect();
        Tensor::from_data(TensorData::new(v, [idx.len(), l]), device)
    }

    /// Regression targets `[B, 1]` (standardised) of the samples at `idx`.
    pub fn values_batch(&self, idx: &[usize], device: &Device) -> Tensor<2> {
        let v: Vec<f32> = idx.iter().map(|&i| self.values[i]).collect();
        Tensor::from_data(TensorData::new(v, [idx.len(), 1]), device)
    }

    /// Input `[B, T, C]`, padding mask `[B, T]` (if any sample is padded), streams, labels `[B]`.
    pub fn batch(&self, idx: &[usize], device: &Device) -> (Batch, Tensor<1, Int>) {
        self.batch_with(idx, device, |_, _, _| {})
    }

    /// As [`batch`](Self::batch), with each sample's `[T * C]` copy (and each stream's)
    /// augmented in place.
    pub fn batch_augmented(&self, idx: &[usize], device: &Device, aug: &Augment, rng: &mut impl rand::Rng) -> (Batch, Tensor<1, Int>) {
        let c = self.channels;
        let per_stream = self.stream_augments(aug);
        self.batch_with(idx, device, |x, valid, stream| match stream {
            None => aug.apply(x, valid, c, rng),
            Some(s) => per_stream[s].apply(x, valid, self.streams[s].channels, rng),
        })
    }

    /// A stream is degraded whole when it is the leading modality, else only jittered; an
    /// image is never shifted (its steps are pixels, a shift would wrap rows).
    fn stream_augments(&self, aug: &Augment) -> Vec<Augment> {
        (0..self.streams.len())
            .map(|s| {
                let whole = if aug.degrade_streams.contains(&s) { (0..self.streams[s].channels).collect() } else { vec![] };
                let shift = if self.streams[s].image { 0.0 } else { aug.shift };
                Augment { degrade_channels: whole, degrade_streams: vec![], shift, ..aug.clone() }
            })
            .collect()
    }

    /// The signal of the samples at `idx`, augmented, as flat `[B * T * C]` values and each
    /// sample's number of real steps (the fast training engine's batch). Draws from `rng`
    /// exactly as [`batch_augmented`](Self::batch_augmented) does, so both engines see the
    /// same augmented data. Samples with streams are not covered (the fusion models train on
    /// burn).
    pub fn signal_augmented(&self, idx: &[usize], aug: &Augment, rng: &mut impl rand::Rng) -> (Vec<f32>, Vec<usize>) {
        let c = self.channels;
        let mut valid = Vec::with_capacity(idx.len());
        let flat = stack_flat(idx, &self.x, &self.pad, self.seq_len, c, |x, v| {
            valid.push(v);
            aug.apply(x, v, c, rng)
        });
        (flat, valid)
    }

    /// The unaugmented signal of the samples at `idx` (as [`signal_augmented`](Self::signal_augmented)).
    pub fn signal(&self, idx: &[usize]) -> (Vec<f32>, Vec<usize>) {
        let mut valid = Vec::with_capacity(idx.len());
        let flat = stack_flat(idx, &self.x, &self.pad, self.seq_len, self.channels, |_, v| valid.push(v));
        (flat, valid)
    }

    fn batch_with(&self, idx: &[usize], device: &Device, mut edit: impl FnMut(&mut [f32], usize, Option<usize>)) -> (Batch, Tensor<1, Int>) {
        let b = idx.len();
        let (x, pad) = stack(idx, &self.x, &self.pad, self.seq_len, self.channels, self.any_padding, device, |x, v| edit(x, v, None));
        let streams = self
            .streams
            .iter()
            .enumerate()
            .map(|(si, s)| stack(idx, &s.x, &s.pad, s.seq_len, s.channels, s.any_padding, device, |x, v| edit(x, v, Some(si))))
            .collect();
        let ys: Vec<i64> = idx.iter().map(|&i| self.labels[i] as i64).collect();
        let y = Tensor::<1, Int>::from_data(TensorData::new(ys, [b]), device);
        (Batch { x, pad, streams }, y)
    }
}

/// The samples at `idx` of one prepared array as flat `[B * T * C]` values, each copy edited by
/// `edit` with its number of real steps.
fn stack_flat(idx: &[usize], xs: &[Vec<f32>], pads: &[Vec<bool>], t: usize, c: usize, mut edit: impl FnMut(&mut [f32], usize)) -> Vec<f32> {
    let n = t * c;
    let mut flat = Vec::with_capacity(idx.len() * n);
    for &i in idx {
        let start = flat.len();
        flat.extend_from_slice(&xs[i]);
        let valid = pads[i].iter().filter(|&&p| !p).count();
        edit(&mut flat[start..start + n], valid);
    }
    flat
}

/// The samples at `idx` of one prepared array as `[B, T, C]` (each copy edited by `edit` with
/// its number of real steps) and the padding mask when `any_padding`.
#[allow(clippy::too_many_arguments)]
fn stack(
    idx: &[usize],
    xs: &[Vec<f32>],
    pads: &[Vec<bool>],
    t: usize,
    c: usize,
    any_padding: bool,
    device: &Device,
    edit: impl FnMut(&mut [f32], usize),
) -> (Tensor<3>, Option<Tensor<2, Bool>>) {
    let b = idx.len();
    let flat = stack_flat(idx, xs, pads, t, c, edit);
    let x = Tensor::from_data(TensorData::new(flat, [b, t, c]), device);
    let pad = any_padding.then(|| {
        let ps: Vec<bool> = idx.iter().flat_map(|&i| pads[i].iter().copied()).collect();
        Tensor::<2, Bool>::from_data(TensorData::new(ps, [b, t]), device)
    });
    (x, pad)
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
    /// Degradation augmentation (thesis section 7.1.3): this fraction of the samples of each
    /// batch get `degrade_channels` (the leading modality) noised with N(0, 0.7) or zeroed,
    /// half each, so the model learns not to lean on one sensor alone.
    pub degrade: f32,
    /// Channels of the leading modality that `degrade` noises or zeroes.
    pub degrade_channels: Vec<usize>,
    /// Streams (modalities at their own rates) degraded as the leading modality, whole.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub degrade_streams: Vec<usize>,
}

impl Default for Augment {
    fn default() -> Self {
        Augment { shift: 0.1, scale: 0.1, noise: 0.03, degrade: 0.0, degrade_channels: vec![], degrade_streams: vec![] }
    }
}

impl Augment {
    /// No augmentation at all.
    pub fn none() -> Self {
        Augment { shift: 0.0, scale: 0.0, noise: 0.0, degrade: 0.0, degrade_channels: vec![], degrade_streams: vec![] }
    }

    /// Every augmentation is off.
    pub fn is_none(&self) -> bool {
        self.shift == 0.0
            && self.scale == 0.0
            && self.noise == 0.0
            && (self.degrade == 0.0 || (self.degrade_channels.is_empty() && self.degrade_streams.is_empty()))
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
        if self.degrade > 0.0 && !self.degrade_channels.is_empty() && rng.random::<f32>() < self.degrade {
            let zero = rng.random::<bool>();
            for row in x[..valid * c].chunks_mut(c) {
                for &ch in &self.degrade_channels {
                    // Standardised units: zero is the training mean (a dead sensor).
                    row[ch] = if zero { 0.0 } else { row[ch] + 0.7 * standard_normal(rng) };
                }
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

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn degradation_augmentation_zeroes_or_noises_the_leading_channels_only() {
        // Draws from the device RNG: take turns with the seeded trainings in this test binary.
        let _turn = crate::training_turn();
        let aug = Augment { degrade: 0.5, degrade_channels: vec![1, 2], ..Augment::none() };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let (t, c) = (50, 4);
        let clean: Vec<f32> = (0..t * c).map(|i| (i % 7) as f32 * 0.3 - 1.0).collect();
        let (mut zeroed, mut noised, mut kept) = (0i32, 0i32, 0i32);
        let mut deltas = Vec::new();
        for _ in 0..2000 {
            let mut x = clean.clone();
            aug.apply(&mut x, t, c, &mut rng);
            for (a, b) in x.chunks(c).zip(clean.chunks(c)) {
                assert_eq!((a[0], a[3]), (b[0], b[3]), "other channels untouched");
            }
            if x == clean {
                kept += 1;
            } else if x.chunks(c).all(|r| r[1] == 0.0 && r[2] == 0.0) {
                zeroed += 1;
            } else {
                noised += 1;
                deltas.extend(x.chunks(c).zip(clean.chunks(c)).flat_map(|(a, b)| [(a[1] - b[1]) as f64, (a[2] - b[2]) as f64]));
            }
        }
        // Half the samples degraded, half of those zeroed (binomial SD ≈ 22 and 16).
        assert!((kept - 1000).abs() < 100, "kept {kept}");
        assert!((zeroed - 500).abs() < 80 && (noised - 500).abs() < 80, "zeroed {zeroed}, noised {noised}");
        let n = deltas.len() as f64;
        let mean = deltas.iter().sum::<f64>() / n;
        let var = deltas.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / n;
        assert!(mean.abs() < 0.01 && (var / 0.49 - 1.0).abs() < 0.03, "noise mean {mean}, variance {var}");
    }
}
