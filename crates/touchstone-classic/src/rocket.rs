//! ROCKET (Dempster, Petitjean & Webb 2020): random convolutional kernels — length 7, 9 or 11,
//! weights N(0, 1) mean-centred, bias U(−1, 1), dilation 2^U(0, log2((T−1)/(L−1))), zero padding
//! on half of them — each giving two features, the proportion of positive values (PPV) and the
//! maximum. Multivariate kernels span a random subset of channels (as sktime/aeon); per-channel
//! mode applies every univariate kernel to each channel separately (the thesis's setting).
//!
//! Written here: no maintained crate provides it (`tsai_models` has a burn ROCKET inside a whole
//! model zoo). The
//! convolution runs tap by tap over contiguous slices so the compiler vectorises it.

use crate::features::{channel_major, random_channels, FeatureClassifier, FeatureRegressor, FeatureTransform};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use touchstone_data::degrade::standard_normal;
use touchstone_data::learn::{Fit, FitRegressor};
use touchstone_data::{DataError, Dataset, Result, Signal};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Rocket {
    pub kernels: usize,
    /// Apply univariate kernels to every channel separately instead of multivariate kernels.
    pub per_channel: bool,
    /// z-normalise each series per channel first (aeon's default).
    pub normalise: bool,
    pub seed: u64,
}

impl Default for Rocket {
    fn default() -> Self {
        Rocket { kernels: 10_000, per_channel: false, normalise: true, seed: 0 }
    }
}

#[derive(Debug, Clone)]
struct Kernel {
    length: usize,
    dilation: usize,
    padding: usize,
    bias: f32,
    channels: Vec<usize>,
    /// `[channels.len()][length]`.
    weights: Vec<f32>,
}

#[derive(Debug, Clone)]
pub struct Transform {
    kernels: Vec<Kernel>,
    per_channel: bool,
    normalise: bool,
    n_channels: usize,
}

impl Transform {
    /// Draws the kernels for series of `len` steps and `n_channels` channels.
    pub fn new(cfg: &Rocket, n_channels: usize, len: usize) -> Transform {
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        let kernel_channels = if cfg.per_channel { 1 } else { n_channels };
        let kernels = (0..cfg.kernels)
            .map(|_| {
                let length = [7usize, 9, 11][rng.random_range(0..3)];
                let channels = random_channels(&mut rng, kernel_channels, length);
                let n_ch = channels.len();
                let mut weights = Vec::with_capacity(n_ch * length);
                for _ in 0..n_ch {
                    let w: Vec<f64> = (0..length).map(|_| standard_normal(&mut rng)).collect();
                    let m = w.iter().sum::<f64>() / length as f64;
                    weights.extend(w.iter().map(|v| (v - m) as f32));
                }
                let bias = rng.random_range(-1.0f32..1.0);
                let max_exp = (((len.max(2) - 1) as f64) / (length - 1) as f64).log2().max(0.0);
                let dilation = (2f64.powf(rng.random_range(0.0..=max_exp)) as usize).max(1);
                let padding = if rng.random_bool(0.5) { (length - 1) * dilation / 2 } else { 0 };
                Kernel { length, dilation, padding, bias, channels, weights }
            })
            .collect();
        Transform { kernels, per_channel: cfg.per_channel, normalise: cfg.normalise, n_channels }
    }

    /// Convolves one kernel over the given channel rows; returns (PPV, max).
    #[inline(always)]
    fn apply(k: &Kernel, rows: &[&[f32]], buf: &mut Vec<f32>) -> (f32, f32) {
        let t = rows[0].len();
        let span = (k.length - 1) * k.dilation;
        let out_len = (t + 2 * k.padding).saturating_sub(span);
        if out_len == 0 {
            return (0.0, 0.0);
        }
        buf.clear();
        buf.resize(out_len, k.bias);
        for (ci, row) in rows.iter().enumerate() {
            let w = &k.weights[ci * k.length..(ci + 1) * k.length];
            for (j, &wj) in w.iter().enumerate() {
                // Output i reads input i + j·d − padding: keep the indices inside the series.
                let offset = (j * k.dilation) as isize - k.padding as isize;
                let start = (-offset).max(0) as usize;
                let end = ((t as isize - offset).max(0) as usize).min(out_len);
                if start >= end {
                    continue;
                }
                let src = &row[(start as isize + offset) as usize..(end as isize + offset) as usize];
                for (o, &x) in buf[start..end].iter_mut().zip(src) {
                    *o += wj * x;
                }
            }
        }
        let mut positive = 0u32;
        let mut max = f32::MIN;
        for &v in buf.iter() {
            positive += (v > 0.0) as u32;
            max = if v > max { v } else { max };
        }
        (positive as f32 / out_len as f32, max)
    }
}

impl Transform {
    #[inline(always)]
    fn transform_body(&self, s: &Signal, out: &mut [f32]) {
        let x = channel_major(s, self.normalise);
        let mut buf = Vec::new();
        let mut f = 0;
        let groups: Vec<Vec<&[f32]>> =
            if self.per_channel { x.iter().map(|row| vec![row.as_slice()]).collect() } else { vec![x.iter().map(|r| r.as_slice()).collect()] };
        for rows in &groups {
            for k in &self.kernels {
                let picked: Vec<&[f32]> = k.channels.iter().map(|&c| rows[c]).collect();
                let (ppv, max) = Self::apply(k, &picked, &mut buf);
                out[f] = ppv;
                out[f + 1] = max;
                f += 2;
            }
        }
    }

    /// The same code compiled for AVX2 (8 f32 lanes per tap instead of SSE2's 4); runtime
    /// dispatch keeps the binary portable.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn transform_avx2(&self, s: &Signal, out: &mut [f32]) {
        self.transform_body(s, out)
    }
}

impl FeatureTransform for Transform {
    fn n_features(&self) -> usize {
        2 * self.kernels.len() * if self.per_channel { self.n_channels } else { 1 }
    }
    fn n_channels(&self) -> usize {
        self.n_channels
    }
    fn transform_into(&self, s: &Signal, out: &mut [f32]) {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
            // SAFETY: the CPU has the features the function is compiled for (checked above).
            return unsafe { self.transform_avx2(s, out) };
        }
        self.transform_body(s, out)
    }
    fn n_params(&self) -> usize {
        self.kernels.iter().map(|k| k.weights.len() + 1).sum()
    }
}

impl Fit for Rocket {
    type Model = FeatureClassifier<Transform>;
    fn fit(&self, train: &Dataset) -> Result<Self::Model> {
        train.require_classification()?;
        if self.kernels == 0 {
            return Err(DataError::invalid("rocket: kernels must be at least 1"));
        }
        FeatureClassifier::fit(Transform::new(self, train.n_channels(), train.max_len()), train)
    }
}

impl FitRegressor for Rocket {
    type Model = FeatureRegressor<Transform>;
    fn fit_regressor(&self, train: &Dataset) -> Result<Self::Model> {
        if self.kernels == 0 {
            return Err(DataError::invalid("rocket: kernels must be at least 1"));
        }
        FeatureRegressor::fit(Transform::new(self, train.n_channels(), train.max_len()), train)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_kernel_equals_the_direct_definition() {
        let cfg = Rocket { kernels: 200, per_channel: false, normalise: false, seed: 3 };
        let t = 50;
        let sig = Signal::new((0..t * 3).map(|i| ((i * 37 % 17) as f32 - 8.0) / 5.0).collect(), 3);
        let tr = Transform::new(&cfg, 3, t);
        let mut out = vec![0f32; tr.n_features()];
        tr.transform_into(&sig, &mut out);
        for (ki, k) in tr.kernels.iter().enumerate() {
            let out_len = t + 2 * k.padding - (k.length - 1) * k.dilation;
            let mut vals = Vec::new();
            for i in 0..out_len {
                let mut s = k.bias as f64;
                for (ci, &c) in k.channels.iter().enumerate() {
                    for j in 0..k.length {
                        let idx = i as isize + (j * k.dilation) as isize - k.padding as isize;
                        if idx >= 0 && (idx as usize) < t {
                            s += k.weights[ci * k.length + j] as f64 * sig.at(idx as usize, c) as f64;
                        }
                    }
                }
                vals.push(s);
            }
            let ppv = vals.iter().filter(|&&v| v > 0.0).count() as f32 / out_len as f32;
            let max = vals.iter().cloned().fold(f64::MIN, f64::max) as f32;
            assert!((out[2 * ki] - ppv).abs() < 1e-6, "kernel {ki}: ppv {} vs {ppv}", out[2 * ki]);
            assert!((out[2 * ki + 1] - max).abs() < 1e-4, "kernel {ki}: max {} vs {max}", out[2 * ki + 1]);
        }
        // The drawn hyper-parameters stay in their stated ranges.
        for k in &tr.kernels {
            assert!([7, 9, 11].contains(&k.length));
            assert!((k.length - 1) * k.dilation < t + k.length, "dilation {} too large", k.dilation);
            assert!(k.bias.abs() <= 1.0);
            for c in 0..k.channels.len() {
                let m: f32 = k.weights[c * k.length..(c + 1) * k.length].iter().sum::<f32>() / k.length as f32;
                assert!(m.abs() < 1e-5, "weights not mean-centred");
            }
        }
        assert_eq!(Transform::new(&Rocket { per_channel: true, ..cfg }, 3, t).n_features(), 2 * 200 * 3);
    }
}
