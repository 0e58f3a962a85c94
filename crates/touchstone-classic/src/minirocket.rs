//! MiniROCKET (Dempster, Schmidt & Webb 2021): the 84 fixed length-9 kernels with weights −1
//! and three 2s, dilations spread exponentially up to the series length, biases drawn from the
//! quantiles of each kernel's response to a random training series, PPV features only (about
//! 10,000). Multivariate: each (dilation, kernel) pair sums its response over a random subset of
//! channels (as sktime/aeon). Nearly deterministic, and much faster than ROCKET.
//!
//! Written here (no maintained crate has it); follows the reference algorithm step for step.

use crate::features::{channel_major, random_channels, FeatureClassifier, FeatureRegressor, FeatureTransform, HeadChoice};
use crate::state::{expect_finite, expect_in, split_by, State};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use touchstone_data::learn::{Fit, FitRegressor};
use touchstone_data::{DataError, Dataset, Result, Signal};

/// The kernels' length.
pub const KERNEL_LEN: usize = 9;
/// Kernels per dilation.
pub const N_KERNELS: usize = 84;

/// MiniRocket (Dempster et al., 2021): 84 fixed kernels at several dilations, biases from training quantiles, PPV features.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MiniRocket {
    /// Features to make (rounded down to a multiple of 84).
    pub features: usize,
    /// Most dilations per kernel.
    pub max_dilations_per_kernel: usize,
    /// Seeds the channel combinations and the quantile draws.
    pub seed: u64,
    /// The linear head (the ridge, or above 10,000 series the Adam-trained one).
    #[serde(default)]
    pub head: HeadChoice,
}

impl Default for MiniRocket {
    fn default() -> Self {
        MiniRocket { features: 10_000, max_dilations_per_kernel: 32, seed: 0, head: HeadChoice::Auto }
    }
}

/// The positions of the three 2-weights of each of the 84 kernels (all 3-subsets of 0..9, in
/// lexicographic order as `itertools.combinations`).
pub fn kernel_indices() -> Vec<[usize; 3]> {
    let mut v = Vec::with_capacity(N_KERNELS);
    for a in 0..KERNEL_LEN {
        for b in a + 1..KERNEL_LEN {
            for c in b + 1..KERNEL_LEN {
                v.push([a, b, c]);
            }
        }
    }
    v
}

/// Dilations and how many features each gets (the reference `_fit_dilations`).
fn fit_dilations(len: usize, features: usize, max_dilations: usize) -> (Vec<usize>, Vec<usize>) {
    let per_kernel = (features / N_KERNELS).max(1);
    let true_max = per_kernel.min(max_dilations).max(1);
    let multiplier = per_kernel as f64 / true_max as f64;
    let max_exp = (((len.max(KERNEL_LEN) - 1) as f64) / (KERNEL_LEN - 1) as f64).log2();
    let mut dilations: Vec<usize> = Vec::new();
    let mut counts: Vec<usize> = Vec::new();
    for i in 0..true_max {
        let e = if true_max > 1 { max_exp * i as f64 / (true_max - 1) as f64 } else { 0.0 };
        let d = 2f64.powf(e).floor() as usize;
        match dilations.last() {
            Some(&last) if last == d => *counts.last_mut().unwrap() += 1,
            _ => {
                dilations.push(d);
                counts.push(1);
            }
        }
    }
    let mut per_dilation: Vec<usize> = counts.iter().map(|&c| (c as f64 * multiplier) as usize).collect();
    let mut remainder = per_kernel - per_dilation.iter().sum::<usize>();
    let mut i = 0;
    while remainder > 0 {
        per_dilation[i] += 1;
        remainder -= 1;
        i = (i + 1) % per_dilation.len();
    }
    (dilations, per_dilation)
}

/// Low-discrepancy quantiles: (i · golden ratio) mod 1 for i = 1..=n.
fn quantiles(n: usize) -> Vec<f64> {
    let phi = (5f64.sqrt() + 1.0) / 2.0;
    (1..=n).map(|i| (i as f64 * phi) % 1.0).collect()
}

/// numpy's default (linear) quantile of `v` (sorted in place).
fn quantile_sorted(sorted: &[f32], q: f64) -> f32 {
    let pos = q * (sorted.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = (lo + 1).min(sorted.len() - 1);
    let f = pos - lo as f64;
    (sorted[lo] as f64 * (1.0 - f) + sorted[hi] as f64 * f) as f32
}

/// A fitted MiniRocket transform: dilations, channel combinations and biases.
#[derive(Debug, Clone)]
pub struct Transform {
    dilations: Vec<usize>,
    per_dilation: Vec<usize>,
    /// Channels of each (dilation, kernel) combination, dilation-major.
    channels: Vec<Vec<usize>>,
    biases: Vec<f32>,
    n_channels: usize,
}

impl Transform {
    /// Per-channel pieces of every kernel's response at dilation `d` (zero padding, same length
    /// as the series): `alpha[c] = −Σ_j x_c(·+(j−4)d)` and the nine shifted copies `x_c(·+(j−4)d)`,
    /// so a kernel with 2-weights at S responds `Σ_c alpha[c] + 3 Σ_{j∈S} shifted[c][j]`.
    fn pieces(x: &[Vec<f32>], d: usize) -> (Vec<Vec<f32>>, Vec<[Vec<f32>; KERNEL_LEN]>) {
        let t = x[0].len();
        let mut alphas = Vec::with_capacity(x.len());
        let mut shifts = Vec::with_capacity(x.len());
        for xc in x {
            let shifted: [Vec<f32>; KERNEL_LEN] = std::array::from_fn(|j| {
                let off = (j as isize - 4) * d as isize;
                (0..t as isize).map(|i| if (0..t as isize).contains(&(i + off)) { xc[(i + off) as usize] } else { 0.0 }).collect()
            });
            let mut alpha = vec![0f32; t];
            for s in &shifted {
                for (a, &v) in alpha.iter_mut().zip(s) {
                    *a -= v;
                }
            }
            alphas.push(alpha);
            shifts.push(shifted);
        }
        (alphas, shifts)
    }

    /// One kernel's response summed over `chans`, into `out`.
    fn response(pieces: &(Vec<Vec<f32>>, Vec<[Vec<f32>; KERNEL_LEN]>), chans: &[usize], idx: &[usize; 3], out: &mut Vec<f32>) {
        let (alphas, shifts) = pieces;
        let t = alphas[0].len();
        out.clear();
        out.resize(t, 0.0);
        for &c in chans {
            let (a, s) = (&alphas[c], &shifts[c]);
            let (s0, s1, s2) = (&s[idx[0]][..t], &s[idx[1]][..t], &s[idx[2]][..t]);
            for ((((o, &a), &x0), &x1), &x2) in out.iter_mut().zip(&a[..t]).zip(s0).zip(s1).zip(s2) {
                *o += a + 3.0 * (x0 + x1 + x2);
            }
        }
    }

    /// Responses of `kernels` at dilation `d` summed over `chans` (used by the tests).
    #[cfg(test)]
    fn responses(x: &[Vec<f32>], chans: &[usize], d: usize, kernels: &[[usize; 3]], out: &mut Vec<Vec<f32>>) {
        let p = Self::pieces(x, d);
        out.resize(kernels.len(), Vec::new());
        for (k, idx) in kernels.iter().enumerate() {
            Self::response(&p, chans, idx, &mut out[k]);
        }
    }

    /// Fits the dilations, channel combinations and biases on `train` (not empty, one channel count).
    pub fn fit(cfg: &MiniRocket, train: &[Signal]) -> Result<Transform> {
        let n_channels = train[0].channels;
        let len = train.iter().map(|s| s.len()).min().unwrap_or(0);
        if len < KERNEL_LEN {
            return Err(DataError::invalid(format!("minirocket: series of {len} steps are shorter than the kernel length {KERNEL_LEN}")));
        }
        let (dilations, per_dilation) = fit_dilations(len, cfg.features, cfg.max_dilations_per_kernel);
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        let combos = dilations.len() * N_KERNELS;
        let channels: Vec<Vec<usize>> = (0..combos).map(|_| random_channels(&mut rng, n_channels, KERNEL_LEN)).collect();
        let kernels = kernel_indices();
        let total: usize = per_dilation.iter().sum::<usize>() * N_KERNELS;
        let q = quantiles(total);
        let mut biases = Vec::with_capacity(total);
        let mut resp = Vec::new();
        for (di, &d) in dilations.iter().enumerate() {
            for k in 0..N_KERNELS {
                let example = &train[rng.random_range(0..train.len())];
                let x = channel_major(example, false);
                Self::response(&Self::pieces(&x, d), &channels[di * N_KERNELS + k], &kernels[k], &mut resp);
                let mut sorted = resp.clone();
                sorted.sort_by(|a, b| a.total_cmp(b));
                for _ in 0..per_dilation[di] {
                    biases.push(quantile_sorted(&sorted, q[biases.len()]));
                }
            }
        }
        Ok(Transform { dilations, per_dilation, channels, biases, n_channels })
    }
}

/// A fitted MiniROCKET transform's numbers, for code that re-implements it (the ONNX export).
/// Feature `f` of (dilation `i`, kernel `k`, bias `b`) is the fraction of steps where the
/// kernel's response, summed over its channels in the listed order, exceeds `biases[f]`; over
/// the whole (zero-padded) response when `i + k` is even or the series is no longer than
/// `2 · 4 · d`, else over the steps `4d..T - 4d`. The response on one channel is
/// `alpha + 3 · ((s_a + s_b) + s_c)`, where `s_j` is the series shifted by `(j - 4) · d` (zeros
/// beyond its ends), `alpha = -s_0 - s_1 - … - s_8` summed in that order, and `a, b, c` the
/// kernel's [`kernel_indices`].
#[derive(Debug, Clone)]
pub struct MiniRocketParts<'a> {
    /// The dilations.
    pub dilations: &'a [usize],
    /// Biases (features) per (dilation, kernel) pair, one count per dilation.
    pub per_dilation: &'a [usize],
    /// Channels of each (dilation, kernel) pair, dilation-major.
    pub channels: &'a [Vec<usize>],
    /// Every feature's bias, in feature order (dilation, kernel, bias).
    pub biases: &'a [f32],
}

impl Transform {
    /// Its numbers.
    pub fn parts(&self) -> MiniRocketParts<'_> {
        MiniRocketParts { dilations: &self.dilations, per_dilation: &self.per_dilation, channels: &self.channels, biases: &self.biases }
    }

    /// (dilation, kernel) combinations: 84 per dilation.
    pub fn n_kernels(&self) -> usize {
        self.channels.len()
    }

    /// Writes the fitted transform into `st` under `minirocket.*`.
    pub fn save(&self, st: &mut State) {
        st.put_usize("minirocket.dilations", self.dilations.iter().copied());
        st.put_usize("minirocket.features_per_dilation", self.per_dilation.iter().copied());
        st.put_usize("minirocket.combination_channels", self.channels.iter().map(Vec::len));
        st.put_usize("minirocket.channels", self.channels.iter().flatten().copied());
        st.put_f32("minirocket.biases", self.biases.clone());
        st.put_usize("minirocket.n_channels", [self.n_channels]);
    }

    /// Reads a transform [`save`](Self::save) wrote, checking every count and range.
    pub fn load(st: &State) -> Result<Transform> {
        let dilations = st.usizes("minirocket.dilations")?;
        let d = dilations.len();
        expect_in("minirocket.dilations", &dilations, 1..=1 << 20)?;
        let per_dilation = st.usizes_len("minirocket.features_per_dilation", d, "one per dilation")?;
        expect_in("minirocket.features_per_dilation", &per_dilation, 1..=1 << 16)?;
        let n_channels = st.scalar("minirocket.n_channels")?;
        expect_in("minirocket.n_channels", &[n_channels], 1..=1 << 16)?;
        let counts = st.usizes_len("minirocket.combination_channels", d * N_KERNELS, "84 per dilation")?;
        expect_in("minirocket.combination_channels", &counts, 1..=n_channels)?;
        let channels = st.usizes_len("minirocket.channels", counts.iter().sum(), "the sum of minirocket.combination_channels")?;
        expect_in("minirocket.channels", &channels, 0..=n_channels - 1)?;
        let biases = st.f32_len("minirocket.biases", per_dilation.iter().sum::<usize>() * N_KERNELS, "84 × the features per dilation")?;
        expect_finite("minirocket.biases", biases)?;
        Ok(Transform { dilations, per_dilation, channels: split_by(&channels, &counts), biases: biases.to_vec(), n_channels })
    }
}

impl FeatureTransform for Transform {
    fn n_features(&self) -> usize {
        self.biases.len()
    }
    fn n_channels(&self) -> usize {
        self.n_channels
    }
    fn transform_into(&self, s: &Signal, out: &mut [f32]) {
        let x = channel_major(s, false);
        let t = s.len();
        let kernels = kernel_indices();
        let mut resp = Vec::new();
        let mut f = 0;
        for (di, &d) in self.dilations.iter().enumerate() {
            let padding = (KERNEL_LEN - 1) * d / 2;
            let pieces = Self::pieces(&x, d);
            for k in 0..N_KERNELS {
                Self::response(&pieces, &self.channels[di * N_KERNELS + k], &kernels[k], &mut resp);
                let c = &resp;
                // Alternate kernels use the full (padded) response or only its valid part.
                let part: &[f32] = if (di + k) % 2 == 0 || t <= 2 * padding { c } else { &c[padding..t - padding] };
                for _ in 0..self.per_dilation[di] {
                    let b = self.biases[f];
                    // Branch-free count: vectorises.
                    let above: u32 = part.iter().map(|&v| (v > b) as u32).sum();
                    out[f] = above as f32 / part.len() as f32;
                    f += 1;
                }
            }
        }
    }
    fn n_params(&self) -> usize {
        self.biases.len()
    }
}

impl Fit for MiniRocket {
    type Model = FeatureClassifier<Transform>;
    fn fit(&self, train: &Dataset) -> Result<Self::Model> {
        train.require_classification()?;
        let signals: Vec<Signal> = train.samples.iter().map(|s| s.signal.clone()).collect();
        FeatureClassifier::fit(Transform::fit(self, &signals)?, train, self.head, self.seed)
    }
}

impl FitRegressor for MiniRocket {
    type Model = FeatureRegressor<Transform>;
    fn fit_regressor(&self, train: &Dataset) -> Result<Self::Model> {
        let signals: Vec<Signal> = train.samples.iter().map(|s| s.signal.clone()).collect();
        FeatureRegressor::fit(Transform::fit(self, &signals)?, train, self.head, self.seed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dilations_and_feature_counts_follow_the_reference() {
        // 10,000 features over 84 kernels: 119 per kernel (9996 in all), dilations from 1 up to
        // floor((150 - 1) / 8) = 18, strictly increasing.
        let (d, n) = fit_dilations(150, 10_000, 32);
        assert_eq!(n.iter().sum::<usize>(), 119);
        assert_eq!(d[0], 1);
        assert!(d.windows(2).all(|w| w[1] > w[0]));
        assert_eq!(*d.last().unwrap(), 18);
        assert_eq!(kernel_indices().len(), 84);
        assert_eq!(kernel_indices()[0], [0, 1, 2]);
        let q = quantiles(3);
        assert!((q[0] - 0.6180339887).abs() < 1e-9 && (q[1] - 0.2360679775).abs() < 1e-9);
        assert_eq!(quantile_sorted(&[0.0, 1.0, 2.0, 3.0], 0.5), 1.5);
    }

    #[test]
    fn responses_equal_the_direct_convolution() {
        let t = 30;
        let x = vec![(0..t).map(|i| ((i * 7) % 11) as f32 - 5.0).collect::<Vec<f32>>(), (0..t).map(|i| (i as f32).sin()).collect()];
        let kernels = kernel_indices();
        let mut out = Vec::new();
        Transform::responses(&x, &[0, 1], 2, &kernels, &mut out);
        for (k, idx) in kernels.iter().enumerate().step_by(7) {
            for i in 0..t {
                let mut s = 0.0f32;
                for j in 0..KERNEL_LEN {
                    let w = if idx.contains(&j) { 2.0 } else { -1.0 };
                    let p = i as isize + (j as isize - 4) * 2;
                    if (0..t as isize).contains(&p) {
                        s += w * (x[0][p as usize] + x[1][p as usize]);
                    }
                }
                assert!((out[k][i] - s).abs() < 1e-4, "kernel {k} step {i}: {} vs {s}", out[k][i]);
            }
        }
    }
}
