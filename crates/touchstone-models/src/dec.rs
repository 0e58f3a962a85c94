//! Deep Embedded Clustering (Xie, Girshick, Farhadi 2016), thesis section 2.5.
//!
//! 1. An autoencoder (fully connected d-500-500-2000-L for static readings, or a 1-D
//!    convolutional encoder for time series) is trained on reconstruction (MSE).
//! 2. k-means on its latent vectors gives the initial centroids μ_j.
//! 3. Encoder and centroids are refined together on KL(P‖Q): q_ij ∝ (1 + ‖z_i − μ_j‖²/α)^(−(α+1)/2)
//!    (Student's t), target p_ij ∝ q_ij² / f_j with f_j = Σ_i q_ij, recomputed over the whole set
//!    every `update_interval` steps; training stops when fewer than `tol` of the assignments
//!    change between two target updates.
//!
//! `EncoderKind::None` is DEC on the raw (scaled) signals: z = x, only the centroids learn.
//!
//! Defaults (batch 16 in the refinement, as the thesis found batch 256 to collapse onto few
//! clusters) are documented on [`DecConfig`].

use crate::train::{progress_bar, scalar};
use crate::training_turn;
use crate::{ModelError, Result};
use burn::config::Config;
use burn::module::{Module, Param};
use burn::nn::conv::{Conv1d, Conv1dConfig};
use burn::nn::loss::{MseLoss, Reduction};
use burn::nn::{Linear, LinearConfig, PaddingConfig1d};
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor, TensorData};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use touchstone_classic::cluster::KMeans;
use touchstone_data::clustering::{Clustering, FitClusters, Points};

/// What DEC clusters in: the inputs, or an autoencoder's latent space.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EncoderKind {
    /// No encoder: DEC on the inputs themselves (`dec-raw`).
    None,
    /// Fully connected encoder `hidden` then `latent` (static readings).
    Dense,
    /// Three Conv1d (32, 64, 128 filters, kernel 5, stride 2) then a linear layer (time series).
    Conv,
}

/// Hyper-parameters of Deep Embedded Clustering (Xie et al., 2016).
#[derive(Config, Debug, PartialEq)]
pub struct DecConfig {
    /// The encoder.
    pub encoder: EncoderKind,
    /// Channels of the input signals (rows are time-major `steps × channels`).
    pub channels: usize,
    /// Width of the latent space.
    #[config(default = 10)]
    pub latent: usize,
    /// Hidden widths of the dense encoder (the decoder mirrors them).
    #[config(default = "vec![500, 500, 2000]")]
    pub hidden: Vec<usize>,
    /// Autoencoder pretraining epochs.
    #[config(default = 60)]
    pub pretrain_epochs: usize,
    /// Pretraining batch size.
    #[config(default = 256)]
    pub pretrain_batch: usize,
    /// Pretraining learning rate (Adam).
    #[config(default = 1e-3)]
    pub pretrain_lr: f64,
    /// Refinement batch: small (16), after the thesis.
    #[config(default = 16)]
    pub batch_size: usize,
    /// Refinement learning rate of the encoder.
    #[config(default = 1e-4)]
    pub lr: f64,
    /// Learning rate of the centroids when there is no encoder (they are all that moves).
    #[config(default = 1e-2)]
    pub raw_lr: f64,
    /// Degrees of freedom of the Student's t kernel.
    #[config(default = 1.0)]
    pub alpha: f64,
    /// Steps between target-distribution updates.
    #[config(default = 140)]
    pub update_interval: usize,
    /// Stop when fewer than this fraction of assignments changed since the last update.
    #[config(default = 0.001)]
    pub tol: f64,
    /// Upper bound on refinement steps (5000 batches of 16: about 14 passes over BiGS V2).
    #[config(default = 5000)]
    pub max_steps: usize,
    /// k-means restarts for the initial centroids.
    #[config(default = 20)]
    pub kmeans_restarts: usize,
    /// Progress bars on stderr.
    #[config(default = false)]
    pub show_progress: bool,
}

/// Linear layers with ReLU between them.
#[derive(Module, Debug)]
pub struct DenseStack {
    layers: Vec<Linear>,
}

impl DenseStack {
    fn new(widths: &[usize], device: &Device) -> DenseStack {
        DenseStack { layers: widths.windows(2).map(|w| LinearConfig::new(w[0], w[1]).init(device)).collect() }
    }
    /// ReLU between layers, none after the last (a linear latent / reconstruction).
    fn forward(&self, mut x: Tensor<2>) -> Tensor<2> {
        let last = self.layers.len().saturating_sub(1);
        for (i, l) in self.layers.iter().enumerate() {
            x = l.forward(x);
            if i < last {
                x = relu(x);
            }
        }
        x
    }
}

/// Strided 1-D convolutions then a linear layer, for time series.
#[derive(Module, Debug)]
pub struct ConvEncoder {
    convs: Vec<Conv1d>,
    out: Linear,
    channels: usize,
}

impl ConvEncoder {
    fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        let [b, d] = x.dims();
        let mut h = x.reshape([b, d / self.channels, self.channels]).swap_dims(1, 2); // [B, C, T]
        for c in &self.convs {
            h = relu(c.forward(h));
        }
        let [b, f, t] = h.dims();
        self.out.forward(h.reshape([b, f * t]))
    }
}

/// DEC's encoder.
#[derive(Module, Debug)]
pub enum Encoder {
    /// Dense layers.
    Dense(DenseStack),
    /// Convolutions.
    Conv(ConvEncoder),
}

impl Encoder {
    fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        match self {
            Encoder::Dense(m) => m.forward(x),
            Encoder::Conv(m) => m.forward(x),
        }
    }
}

/// The encoder and its dense decoder, pretrained on reconstruction.
#[derive(Module, Debug)]
pub struct Autoencoder {
    encoder: Encoder,
    decoder: DenseStack,
}

/// Encoder plus centroids: the model DEC refines.
#[derive(Module, Debug)]
pub struct Dec {
    encoder: Option<Encoder>,
    centroids: Param<Tensor<2>>,
}

fn conv_len(t: usize) -> usize {
    // kernel 5, stride 2, padding 2.
    (t + 4 - 5) / 2 + 1
}

impl DecConfig {
    fn autoencoder(&self, d: usize, device: &Device) -> Result<Autoencoder> {
        let encoder = match self.encoder {
            EncoderKind::Dense => {
                let mut w = vec![d];
                w.extend(&self.hidden);
                w.push(self.latent);
                Encoder::Dense(DenseStack::new(&w, device))
            }
            EncoderKind::Conv => {
                if self.channels == 0 || !d.is_multiple_of(self.channels) {
                    return Err(ModelError::Invalid(format!("DEC: {d} features are not steps × {} channels", self.channels)));
                }
                let mut t = d / self.channels;
                let mut c_in = self.channels;
                let convs = [32, 64, 128]
                    .iter()
                    .map(|&f| {
                        let c = Conv1dConfig::new(c_in, f, 5).with_stride(2).with_padding(PaddingConfig1d::Explicit(2, 2)).init(device);
                        c_in = f;
                        t = conv_len(t);
                        c
                    })
                    .collect();
                Encoder::Conv(ConvEncoder { convs, out: LinearConfig::new(128 * t, self.latent).init(device), channels: self.channels })
            }
            EncoderKind::None => return Err(ModelError::Invalid("DEC without an encoder has no autoencoder".into())),
        };
        let mut w = vec![self.latent];
        w.extend(self.hidden.iter().rev());
        w.push(d);
        Ok(Autoencoder { encoder, decoder: DenseStack::new(&w, device) })
    }
}

fn matrix(x: &Points, rows: &[usize], device: &Device) -> Tensor<2> {
    let mut v = Vec::with_capacity(rows.len() * x.d);
    for &i in rows {
        v.extend(x.row(i).iter().map(|&a| a as f32));
    }
    Tensor::from_data(TensorData::new(v, [rows.len(), x.d]), device)
}

/// Student's t soft assignment of `z` `[B, L]` to `mu` `[K, L]`: `[B, K]`, rows summing to 1.
pub fn soft_assign(z: Tensor<2>, mu: Tensor<2>, alpha: f64) -> Tensor<2> {
    let z2 = z.clone().powf_scalar(2.0).sum_dim(1); // [B, 1]
    let m2 = mu.clone().powf_scalar(2.0).sum_dim(1).transpose(); // [1, K]
    let d2 = (z2 + m2 - z.matmul(mu.transpose()).mul_scalar(2.0)).clamp_min(0.0);
    let q = d2.div_scalar(alpha).add_scalar(1.0).powf_scalar(-(alpha + 1.0) / 2.0);
    let s = q.clone().sum_dim(1);
    q / s
}

/// DEC's target: p_ij = (q_ij² / f_j) normalised per row, f_j = Σ_i q_ij.
pub fn target_distribution(q: &[f32], k: usize) -> Vec<f32> {
    let n = q.len() / k;
    let mut f = vec![0.0f64; k];
    for row in q.chunks(k) {
        for (a, &b) in f.iter_mut().zip(row) {
            *a += b as f64;
        }
    }
    let mut p = vec![0.0f32; q.len()];
    for i in 0..n {
        let w: Vec<f64> = (0..k).map(|j| (q[i * k + j] as f64).powi(2) / f[j].max(1e-30)).collect();
        let s: f64 = w.iter().sum::<f64>().max(1e-30);
        for j in 0..k {
            p[i * k + j] = (w[j] / s) as f32;
        }
    }
    p
}

fn argmax_rows(q: &[f32], k: usize) -> Vec<usize> {
    q.chunks(k).map(|r| (0..k).max_by(|&a, &b| r[a].total_cmp(&r[b])).unwrap_or(0)).collect()
}

/// What a DEC run did, for the report.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct DecTrace {
    /// Reconstruction loss of each pretraining epoch.
    pub pretrain_losses: Vec<f64>,
    /// Refinement steps taken.
    pub steps: usize,
    /// Fraction of assignments changed at each target update.
    pub label_changes: Vec<f64>,
    /// Stopped because the assignments settled (not at `max_steps`).
    pub converged: bool,
}

impl DecConfig {
    /// Runs DEC on `x`; also returns the trace.
    pub fn run(&self, x: &Points, k: usize, seed: u64) -> Result<(Clustering, DecTrace)> {
        if k < 2 || k > x.n {
            return Err(ModelError::Invalid(format!("DEC: {k} clusters for {} rows: expected 2 ≤ clusters ≤ rows", x.n)));
        }
        if self.batch_size == 0 || self.pretrain_batch == 0 || self.update_interval == 0 {
            return Err(ModelError::Invalid("DEC: batch sizes and the update interval must be at least 1".into()));
        }
        let _turn = training_turn();
        let device = crate::device::training_device();
        device.seed(seed);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut trace = DecTrace::default();
        let all: Vec<usize> = (0..x.n).collect();
        // 1. Pretrain the autoencoder.
        let encoder = if self.encoder == EncoderKind::None {
            None
        } else {
            let mut ae = self.autoencoder(x.d, &device)?;
            let mut optim = AdamConfig::new().init();
            let steps = x.n.div_ceil(self.pretrain_batch);
            let bar = progress_bar(self.show_progress, (self.pretrain_epochs * steps) as u64);
            bar.set_message("autoencoder");
            for _epoch in 0..self.pretrain_epochs {
                let mut order = all.clone();
                order.shuffle(&mut rng);
                let mut sum = 0.0;
                for idx in order.chunks(self.pretrain_batch) {
                    let xb = matrix(x, idx, &device);
                    let rec = ae.decoder.forward(ae.encoder.forward(xb.clone()));
                    let loss = MseLoss::new().forward(rec, xb, Reduction::Mean);
                    let l = scalar(loss.clone());
                    if !l.is_finite() {
                        return Err(ModelError::Invalid(format!("DEC: the autoencoder diverged (loss {l}); try a lower learning rate")));
                    }
                    sum += l * idx.len() as f64;
                    let grads = GradientsParams::from_grads(loss.backward(), &ae);
                    ae = optim.step(self.pretrain_lr, ae, grads);
                    bar.inc(1);
                }
                trace.pretrain_losses.push(sum / x.n as f64);
                bar.set_message(format!("autoencoder loss {:.4}", sum / x.n as f64));
            }
            bar.finish_and_clear();
            Some(ae.encoder)
        };
        // 2. k-means on the embedding.
        let embed = |enc: &Option<Encoder>| -> Result<Points> {
            match enc {
                None => Ok(x.clone()),
                Some(e) => {
                    let valid = e.valid();
                    let inference = crate::device::inference_device();
                    let mut out = Vec::with_capacity(x.n * self.latent);
                    for idx in all.chunks(1024) {
                        let z = valid.forward(matrix(x, idx, &inference));
                        out.extend(z.into_data().iter::<f32>().map(|a| a as f64));
                    }
                    Points::new(x.n, self.latent, out).map_err(|e| ModelError::Invalid(format!("DEC diverged: {e}")))
                }
            }
        };
        let z0 = embed(&encoder)?;
        let init = KMeans { restarts: self.kmeans_restarts, ..KMeans::default() }.fit_clusters(&z0, k, seed)?;
        let mu = Tensor::from_data(TensorData::new(init.centroids.data.iter().map(|&a| a as f32).collect::<Vec<f32>>(), [k, z0.d]), &device);
        let mut model = Dec { encoder, centroids: Param::from_tensor(mu) };
        // 3. Refine on KL(P‖Q).
        let lr = if model.encoder.is_none() { self.raw_lr } else { self.lr };
        let mut optim = AdamConfig::new().init();
        let mut previous = init.labels.clone();
        let mut p = Vec::new();
        let bar = progress_bar(self.show_progress, self.max_steps as u64);
        let mut order: Vec<usize> = Vec::new();
        let mut cursor = 0;
        let alpha = self.alpha;
        let q_all = |m: &Dec| -> Result<Vec<f32>> {
            let z = embed(&m.encoder)?;
            let inference = crate::device::inference_device();
            let zt = matrix(&z, &all, &inference);
            let mu = m.centroids.val().valid().to_device(&inference);
            Ok(soft_assign(zt, mu, alpha).into_data().iter::<f32>().collect())
        };
        while trace.steps < self.max_steps {
            if trace.steps % self.update_interval == 0 {
                let q = q_all(&model)?;
                let labels = argmax_rows(&q, k);
                let changed = labels.iter().zip(&previous).filter(|(a, b)| a != b).count() as f64 / x.n as f64;
                if trace.steps > 0 {
                    trace.label_changes.push(changed);
                    bar.set_message(format!("changed {:.3} %", 100.0 * changed));
                    if changed < self.tol {
                        trace.converged = true;
                        break;
                    }
                }
                previous = labels;
                p = target_distribution(&q, k);
            }
            if cursor + self.batch_size > order.len() {
                order = all.clone();
                order.shuffle(&mut rng);
                cursor = 0;
            }
            let idx = &order[cursor..(cursor + self.batch_size).min(order.len())];
            cursor += idx.len();
            let xb = matrix(x, idx, &device);
            let z = match &model.encoder {
                Some(e) => e.forward(xb),
                None => xb,
            };
            let q = soft_assign(z, model.centroids.val(), alpha).clamp_min(1e-12);
            let mut pb = Vec::with_capacity(idx.len() * k);
            for &i in idx {
                pb.extend_from_slice(&p[i * k..(i + 1) * k]);
            }
            let pt = Tensor::<2>::from_data(TensorData::new(pb, [idx.len(), k]), &device);
            let kl = (pt.clone() * (pt.clamp_min(1e-12).log() - q.log())).sum().div_scalar(idx.len() as f64);
            let l = scalar(kl.clone());
            if !l.is_finite() {
                return Err(ModelError::Invalid(format!("DEC diverged at step {} (KL {l}); try a lower learning rate", trace.steps)));
            }
            let grads = GradientsParams::from_grads(kl.backward(), &model);
            model = optim.step(lr, model, grads);
            trace.steps += 1;
            bar.inc(1);
        }
        bar.finish_and_clear();
        if self.show_progress {
            touchstone_data::note!(
                "DEC: autoencoder loss {}, {} refinement steps, {}, last label change {:.3} %",
                trace.pretrain_losses.last().map_or("-".into(), |l| format!("{l:.4}")),
                trace.steps,
                if trace.converged { "converged" } else { "step limit reached" },
                100.0 * trace.label_changes.last().copied().unwrap_or(f64::NAN)
            );
        }
        let q = q_all(&model)?;
        let labels = argmax_rows(&q, k);
        let embedding = match model.encoder {
            Some(_) => Some(embed(&model.encoder)?),
            None => None,
        };
        let mut c = Clustering::from_labels(x, labels, k);
        c.embedding = embedding;
        Ok((c, trace))
    }
}

impl FitClusters for DecConfig {
    fn fit_clusters(&self, x: &Points, k: usize, seed: u64) -> touchstone_data::Result<Clustering> {
        self.run(x, k, seed).map(|(c, _)| c).map_err(|e| touchstone_data::DataError::invalid(e.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn soft_assignment_and_target_follow_the_formulas() {
        let dev = Device::flex();
        let z = Tensor::<2>::from_data(TensorData::new(vec![0.0f32, 0.0, 3.0, 4.0], [2, 2]), &dev);
        let mu = Tensor::<2>::from_data(TensorData::new(vec![0.0f32, 0.0, 3.0, 0.0], [2, 2]), &dev);
        let q: Vec<f32> = soft_assign(z, mu, 1.0).into_data().iter::<f32>().collect();
        // Row 0: distances² 0 and 9 → kernels 1 and 1/10. Row 1: 25 and 16 → 1/26 and 1/17.
        let (a, b) = (1.0 / (1.0 + 0.1), 0.1 / 1.1);
        let (c, d) = ((1.0 / 26.0) / (1.0 / 26.0 + 1.0 / 17.0), (1.0 / 17.0) / (1.0 / 26.0 + 1.0 / 17.0));
        for (g, w) in q.iter().zip([a, b, c, d]) {
            assert!((*g as f64 - w).abs() < 1e-6, "{q:?}");
        }
        let p = target_distribution(&q, 2);
        // Rows sum to 1 and sharpen: the larger entry of each row grows.
        assert!((p[0] + p[1] - 1.0).abs() < 1e-6 && p[0] > q[0] && p[3] > q[3]);
        let f = [q[0] + q[2], q[1] + q[3]];
        let w0 = (q[0] * q[0] / f[0], q[1] * q[1] / f[1]);
        assert!((p[0] - w0.0 / (w0.0 + w0.1)).abs() < 1e-6);
    }

    #[test]
    fn dec_separates_blobs_and_is_deterministic() {
        // Four blobs in 20 dimensions; a small autoencoder.
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        use rand::Rng;
        let (k, per, d) = (4, 50, 20);
        let centres: Vec<Vec<f64>> = (0..k).map(|_| (0..d).map(|_| rng.random_range(-4.0..4.0)).collect()).collect();
        let mut data = Vec::new();
        let mut truth = Vec::new();
        for i in 0..k * per {
            truth.push(i % k);
            data.extend(centres[i % k].iter().map(|c| c + rng.random_range(-1.0..1.0)));
        }
        let x = Points::new(k * per, d, data).unwrap();
        let cfg = DecConfig::new(EncoderKind::Dense, 1)
            .with_hidden(vec![32])
            .with_latent(4)
            .with_pretrain_epochs(30)
            .with_pretrain_batch(32)
            .with_max_steps(300)
            .with_update_interval(50);
        let (c, trace) = cfg.run(&x, k, 3).unwrap();
        let s = touchstone_data::clustering::cluster_scores(&truth, &c.labels).unwrap();
        assert_eq!(s.accuracy, 1.0, "{s:?}");
        // The autoencoder learned (reconstruction loss fell) and the embedding is the latent.
        assert!(trace.pretrain_losses.last().unwrap() < &(0.5 * trace.pretrain_losses[0]), "{:?}", trace.pretrain_losses);
        assert_eq!(c.embedding.as_ref().unwrap().d, 4);
        let (again, _) = cfg.run(&x, k, 3).unwrap();
        assert_eq!(c.labels, again.labels);
        // DEC on the raw inputs, too.
        let raw = DecConfig::new(EncoderKind::None, 1).with_max_steps(200);
        let (c, _) = raw.run(&x, k, 3).unwrap();
        assert_eq!(touchstone_data::clustering::cluster_scores(&truth, &c.labels).unwrap().accuracy, 1.0);
        assert!(c.embedding.is_none());
    }
}
