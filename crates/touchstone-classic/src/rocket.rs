//! ROCKET (Dempster, Petitjean & Webb 2020): random convolutional kernels — length 7, 9 or 11,
//! weights N(0, 1) mean-centred, bias U(−1, 1), dilation 2^U(0, log2((T−1)/(L−1))), zero padding
//! on half of them — each giving two features, the proportion of positive values (PPV) and the
//! maximum. Multivariate kernels span a random subset of channels (as sktime/aeon); per-channel
//! mode applies every univariate kernel to each channel separately (the thesis's setting).
//!
//! Written here: no maintained crate provides it (`tsai_models` has a burn ROCKET inside a whole
//! model zoo). The
//! convolution runs tap by tap over contiguous slices so the compiler vectorises it.

use crate::features::{channel_major, random_channels, FeatureClassifier, FeatureRegressor, FeatureTransform, HeadChoice};
use crate::state::{expect_finite, expect_in, split_by, State};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use touchstone_data::degrade::standard_normal;
use touchstone_data::learn::{Fit, FitRegressor};
use touchstone_data::{DataError, Dataset, Result, Signal};

/// ROCKET (Dempster et al., 2020): random dilated convolution kernels, PPV and max features, a linear head.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Rocket {
    /// Random kernels (each gives two features).
    pub kernels: usize,
    /// Apply univariate kernels to every channel separately instead of multivariate kernels.
    pub per_channel: bool,
    /// z-normalise each series per channel first (aeon's default).
    pub normalise: bool,
    /// Seeds the kernels.
    pub seed: u64,
    /// The linear head (the ridge, or above 10,000 series the Adam-trained one).
    #[serde(default)]
    pub head: HeadChoice,
}

impl Default for Rocket {
    fn default() -> Self {
        Rocket { kernels: 10_000, per_channel: false, normalise: true, seed: 0, head: HeadChoice::Auto }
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

/// A fitted ROCKET transform: its random kernels.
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

    /// Widest zero padding any kernel asks for: every row is stored with this many zeros
    /// before it and this many plus [`LANES`] after it, so no tap needs a bounds clip.
    fn max_padding(&self) -> usize {
        self.kernels.iter().map(|k| k.padding).max().unwrap_or(0)
    }

    /// Convolves one kernel over the given zero-padded channel rows (`pad` zeros in front of
    /// `t` values, at least `pad + LANES` behind) and returns (PPV, max).
    ///
    /// Why this shape: a query of 30 steps used to cost half as much as one of 160, because
    /// the time went into ~270,000 short tap loops each clipped to the series and ending in a
    /// scalar remainder. Here 32 outputs are accumulated in registers over all taps and
    /// channels and stored never: the padded rows make every tap an unclipped 32-wide load, and
    /// the cost is proportional to the series length. The sum runs in the same order as the
    /// definition (bias, then channel by channel, tap by tap), the padding adding exact zeros.
    #[inline(always)]
    fn apply(k: &Kernel, rows: &[&[f32]], pad: usize, t: usize) -> (f32, f32) {
        Self::ppv_max(k, pad, t, |at, _, block| {
            let mut acc = [[k.bias; REGISTER]; LANES / REGISTER];
            for (ci, row) in rows.iter().enumerate() {
                let w = &k.weights[ci * k.length..(ci + 1) * k.length];
                for (j, &wj) in w.iter().enumerate() {
                    let from = at + j * k.dilation;
                    for (r, acc) in acc.iter_mut().enumerate() {
                        let x: &[f32; REGISTER] = row[from + r * REGISTER..from + (r + 1) * REGISTER].try_into().expect("rows are padded by LANES");
                        for l in 0..REGISTER {
                            acc[l] += wj * x[l];
                        }
                    }
                }
            }
            block.copy_from_slice(acc.as_flattened());
        })
    }

    /// The loop both kernels share: `block(at, left, out)` writes the responses of the outputs
    /// stored from `at` on (`left` of them still wanted) into `out`, block after block; returns
    /// the proportion of positive responses and the largest.
    #[inline(always)]
    fn ppv_max(k: &Kernel, pad: usize, t: usize, mut block: impl FnMut(usize, usize, &mut [f32; LANES])) -> (f32, f32) {
        let span = (k.length - 1) * k.dilation;
        let out_len = (t + 2 * k.padding).saturating_sub(span);
        if out_len == 0 {
            return (0.0, 0.0);
        }
        // Output i reads input i + j·d − padding, stored at pad + i + j·d − padding.
        let base = pad - k.padding;
        let mut positive = 0u32;
        let mut max = f32::MIN;
        let mut out = [0f32; LANES];
        let mut i = 0;
        while i < out_len {
            let left = out_len - i;
            block(base + i, left, &mut out);
            for &v in &out[..left.min(LANES)] {
                positive += (v > 0.0) as u32;
                max = if v > max { v } else { max };
            }
            i += LANES;
        }
        (positive as f32 / out_len as f32, max)
    }

    /// [`Transform::apply`] with explicit AVX2 intrinsics: up to four registers of eight
    /// outputs, independent chains of `mul` then `add` (not FMA: the same roundings as the
    /// portable code). LLVM's auto-vectoriser turned the portable loop into scalar code with
    /// spills; a short series' last block uses only the registers it fills.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn apply_avx2(k: &Kernel, rows: &[&[f32]], pad: usize, t: usize) -> (f32, f32) {
        Self::ppv_max(k, pad, t, |at, left, out| match left.div_ceil(REGISTER) {
            1 => Self::block_avx2::<1>(k, rows, at, out),
            2 => Self::block_avx2::<2>(k, rows, at, out),
            _ => Self::block_avx2::<4>(k, rows, at, out),
        })
    }

    /// `R` registers (8·R outputs from stored position `at`) of one kernel, into `block`.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    fn block_avx2<const R: usize>(k: &Kernel, rows: &[&[f32]], at: usize, block: &mut [f32; LANES]) {
        use std::arch::x86_64::*;
        let mut acc = [_mm256_set1_ps(k.bias); R];
        for (ci, row) in rows.iter().enumerate() {
            let w = &k.weights[ci * k.length..(ci + 1) * k.length];
            for (j, &wj) in w.iter().enumerate() {
                let from = at + j * k.dilation;
                let x: &[f32; LANES] = row[from..from + LANES].try_into().expect("rows are padded by LANES");
                let wv = _mm256_set1_ps(wj);
                for (r, a) in acc.iter_mut().enumerate() {
                    // SAFETY: `x` holds LANES ≥ 8·R floats, so r·8 .. r·8 + 8 is inside it.
                    let v = unsafe { _mm256_loadu_ps(x.as_ptr().add(r * REGISTER)) };
                    *a = _mm256_add_ps(*a, _mm256_mul_ps(wv, v));
                }
            }
        }
        for (r, a) in acc.iter().enumerate() {
            // SAFETY: `block` holds LANES ≥ 8·R floats.
            unsafe { _mm256_storeu_ps(block.as_mut_ptr().add(r * REGISTER), *a) };
        }
    }
}

/// Outputs accumulated together: four AVX2 registers of f32, so four independent chains of
/// additions hide the adder's latency (one register alone left the loop latency-bound).
const LANES: usize = 32;
/// f32 lanes of one AVX2 register.
const REGISTER: usize = 8;

impl Transform {
    /// Every kernel's (PPV, max) for `s`, each computed by `apply`.
    #[inline(always)]
    fn transform_with(&self, s: &Signal, out: &mut [f32], apply: impl Fn(&Kernel, &[&[f32]], usize, usize) -> (f32, f32)) {
        let x = channel_major(s, self.normalise);
        let t = s.len();
        let pad = self.max_padding();
        let stride = pad + t + pad + LANES;
        let mut padded = vec![0f32; x.len() * stride];
        for (c, row) in x.iter().enumerate() {
            padded[c * stride + pad..c * stride + pad + t].copy_from_slice(row);
        }
        let rows: Vec<&[f32]> = padded.chunks_exact(stride).collect();
        let mut picked: Vec<&[f32]> = Vec::with_capacity(x.len());
        let mut f = 0;
        let groups: Vec<Vec<&[f32]>> = if self.per_channel { rows.iter().map(|&r| vec![r]).collect() } else { vec![rows.clone()] };
        for group in &groups {
            for k in &self.kernels {
                picked.clear();
                picked.extend(k.channels.iter().map(|&c| group[c]));
                let (ppv, max) = apply(k, &picked, pad, t);
                out[f] = ppv;
                out[f + 1] = max;
                f += 2;
            }
        }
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
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, which `apply_avx2` is compiled for (checked above).
            return self.transform_with(s, out, |k, rows, pad, t| unsafe { Self::apply_avx2(k, rows, pad, t) });
        }
        self.transform_with(s, out, Self::apply)
    }
    fn n_params(&self) -> usize {
        self.kernels.iter().map(|k| k.weights.len() + 1).sum()
    }
}

impl Transform {
    /// Random kernels drawn.
    pub fn n_kernels(&self) -> usize {
        self.kernels.len()
    }

    /// Writes the kernels into `st` under `rocket.*`: per kernel its length, dilation, padding,
    /// bias and channel count, then every kernel's channels and weights concatenated in order.
    pub fn save(&self, st: &mut State) {
        let ks = &self.kernels;
        st.put_usize("rocket.length", ks.iter().map(|k| k.length));
        st.put_usize("rocket.dilation", ks.iter().map(|k| k.dilation));
        st.put_usize("rocket.padding", ks.iter().map(|k| k.padding));
        st.put_f32("rocket.bias", ks.iter().map(|k| k.bias).collect());
        st.put_usize("rocket.kernel_channels", ks.iter().map(|k| k.channels.len()));
        st.put_usize("rocket.channels", ks.iter().flat_map(|k| k.channels.iter().copied()));
        st.put_f32("rocket.weights", ks.iter().flat_map(|k| k.weights.iter().copied()).collect());
        st.put_usize("rocket.n_channels", [self.n_channels]);
        st.put_usize("rocket.per_channel_normalise", [self.per_channel as usize, self.normalise as usize]);
    }

    /// Reads kernels [`save`](Self::save) wrote, checking every count and range (a flipped bit
    /// is an error naming the tensor, never a kernel reading past a series).
    pub fn load(st: &State) -> Result<Transform> {
        let lengths = st.usizes("rocket.length")?;
        let k = lengths.len();
        let per_kernel = "one per kernel of rocket.length";
        let dilations = st.usizes_len("rocket.dilation", k, per_kernel)?;
        let paddings = st.usizes_len("rocket.padding", k, per_kernel)?;
        let biases = st.f32_len("rocket.bias", k, per_kernel)?;
        let counts = st.usizes_len("rocket.kernel_channels", k, per_kernel)?;
        let n_channels = st.scalar("rocket.n_channels")?;
        let flags = st.usizes_len("rocket.per_channel_normalise", 2, "two flags")?;
        expect_in("rocket.per_channel_normalise", &flags, 0..=1)?;
        expect_in("rocket.n_channels", &[n_channels], 1..=1 << 16)?;
        let per_channel = flags[0] == 1;
        let kernel_inputs = if per_channel { 1 } else { n_channels };
        expect_in("rocket.length", &lengths, 1..=255)?;
        expect_in("rocket.dilation", &dilations, 1..=1 << 20)?;
        expect_in("rocket.kernel_channels", &counts, 1..=kernel_inputs)?;
        expect_finite("rocket.bias", biases)?;
        if let Some(i) = (0..k).find(|&i| paddings[i] > (lengths[i] - 1) * dilations[i]) {
            return Err(DataError::invalid(format!(
                "tensor `rocket.padding`[{i}]: {}, expected at most the kernel's span {}",
                paddings[i],
                (lengths[i] - 1) * dilations[i]
            )));
        }
        let channels = st.usizes_len("rocket.channels", counts.iter().sum(), "the sum of rocket.kernel_channels")?;
        expect_in("rocket.channels", &channels, 0..=kernel_inputs - 1)?;
        let sizes: Vec<usize> = (0..k).map(|i| counts[i] * lengths[i]).collect();
        let weights = st.f32_len("rocket.weights", sizes.iter().sum(), "channels × length per kernel")?;
        expect_finite("rocket.weights", weights)?;
        let (channels, weights) = (split_by(&channels, &counts), split_by(weights, &sizes));
        let kernels = (0..k)
            .zip(channels.into_iter().zip(weights))
            .map(|(i, (channels, weights))| Kernel {
                length: lengths[i],
                dilation: dilations[i],
                padding: paddings[i],
                bias: biases[i],
                channels,
                weights,
            })
            .collect();
        Ok(Transform { kernels, per_channel, normalise: flags[1] == 1, n_channels })
    }
}

impl Fit for Rocket {
    type Model = FeatureClassifier<Transform>;
    fn fit(&self, train: &Dataset) -> Result<Self::Model> {
        train.require_classification()?;
        if self.kernels == 0 {
            return Err(DataError::invalid("rocket: kernels must be at least 1"));
        }
        FeatureClassifier::fit(Transform::new(self, train.n_channels(), train.max_len()), train, self.head, self.seed)
    }
}

impl FitRegressor for Rocket {
    type Model = FeatureRegressor<Transform>;
    fn fit_regressor(&self, train: &Dataset) -> Result<Self::Model> {
        if self.kernels == 0 {
            return Err(DataError::invalid("rocket: kernels must be at least 1"));
        }
        FeatureRegressor::fit(Transform::new(self, train.n_channels(), train.max_len()), train, self.head, self.seed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_kernel_equals_the_direct_definition() {
        let cfg = Rocket { kernels: 200, per_channel: false, normalise: false, seed: 3, head: HeadChoice::Auto };
        let fitted_len = 50;
        let tr = Transform::new(&cfg, 3, fitted_len);
        // The fitted length, a shorter query for which some kernels span the whole series (no
        // output at all) and others read mostly padding, and a longer one.
        for t in [fitted_len, 13, 61] {
            let sig = Signal::new((0..t * 3).map(|i| ((i * 37 % 17) as f32 - 8.0) / 5.0).collect(), 3);
            let mut out = vec![0f32; tr.n_features()];
            tr.transform_into(&sig, &mut out);
            for (ki, k) in tr.kernels.iter().enumerate() {
                let Some(out_len) = (t + 2 * k.padding).checked_sub((k.length - 1) * k.dilation).filter(|&n| n > 0) else {
                    assert_eq!((out[2 * ki], out[2 * ki + 1]), (0.0, 0.0), "kernel {ki} has no output at {t} steps");
                    continue;
                };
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
        }
        // The drawn hyper-parameters stay in their stated ranges.
        for k in &tr.kernels {
            assert!([7, 9, 11].contains(&k.length));
            assert!((k.length - 1) * k.dilation < fitted_len + k.length, "dilation {} too large", k.dilation);
            assert!(k.bias.abs() <= 1.0);
            for c in 0..k.channels.len() {
                let m: f32 = k.weights[c * k.length..(c + 1) * k.length].iter().sum::<f32>() / k.length as f32;
                assert!(m.abs() < 1e-5, "weights not mean-centred");
            }
        }
        assert_eq!(Transform::new(&Rocket { per_channel: true, ..cfg }, 3, fitted_len).n_features(), 2 * 200 * 3);
    }

    #[test]
    fn the_portable_kernels_give_the_same_features_as_the_dispatched_ones_bit_for_bit() {
        // On an AVX2 machine `transform_into` runs the intrinsics; the portable loop must agree
        // exactly (same order of the same roundings), per channel and across channels, at lengths
        // that end in every kind of partial block.
        for per_channel in [false, true] {
            let tr = Transform::new(&Rocket { kernels: 300, per_channel, normalise: true, seed: 5, head: HeadChoice::Auto }, 2, 70);
            for t in [9, 17, 33, 70, 101] {
                let sig = Signal::new((0..t * 2).map(|i| ((i * 53 % 29) as f32 - 14.0) / 7.0).collect(), 2);
                let (mut fast, mut portable) = (vec![0f32; tr.n_features()], vec![0f32; tr.n_features()]);
                tr.transform_into(&sig, &mut fast);
                tr.transform_with(&sig, &mut portable, Transform::apply);
                assert_eq!(fast, portable, "{t} steps, per_channel {per_channel}");
            }
        }
    }
}
