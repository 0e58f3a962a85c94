//! A random-feature transform followed by a linear head — the cross-validated ridge, or for
//! large sets the softmax head trained by Adam: ROCKET and MiniROCKET share both.

use crate::logistic::{AdamHeadConfig, AdamRegressor, SoftmaxClassifier};
use crate::ridge::{default_alphas, RidgeClassifier, RidgeRegressor};
use crate::state::{expect_in, State};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use touchstone_data::learn::{Predict, PredictValue};
use touchstone_data::{DataError, Dataset, Result, Signal};

/// A fitted series → feature-vector map.
pub trait FeatureTransform: Sync {
    /// Features per series.
    fn n_features(&self) -> usize;
    /// Channels the transform was fitted on.
    fn n_channels(&self) -> usize;
    /// Writes the features of `s` into `out` (`n_features()` long).
    fn transform_into(&self, s: &Signal, out: &mut [f32]);
    /// Parameters of the transform itself (kernel weights and biases).
    fn n_params(&self) -> usize;

    /// Features of many series, row-major, in parallel.
    fn transform_all(&self, signals: &[Signal]) -> Vec<f32> {
        let p = self.n_features();
        let mut out = vec![0f32; signals.len() * p];
        out.par_chunks_mut(p.max(1)).zip(signals.par_iter()).for_each(|(row, s)| self.transform_into(s, row));
        out
    }
}

/// A feature transform that can be written into a [`State`] and read back exactly.
pub trait StoredTransform: FeatureTransform + Sized {
    /// Writes the fitted transform into `st`.
    fn save(&self, st: &mut State);
    /// Reads a transform `save` wrote.
    fn load(st: &State) -> Result<Self>;
}

impl StoredTransform for crate::rocket::Transform {
    fn save(&self, st: &mut State) {
        crate::rocket::Transform::save(self, st)
    }
    fn load(st: &State) -> Result<Self> {
        crate::rocket::Transform::load(st)
    }
}

impl StoredTransform for crate::minirocket::Transform {
    fn save(&self, st: &mut State) {
        crate::minirocket::Transform::save(self, st)
    }
    fn load(st: &State) -> Result<Self> {
        crate::minirocket::Transform::load(st)
    }
}

/// `head.kind` in a state: which head was fitted.
const RIDGE_HEAD: usize = 0;
const ADAM_HEAD: usize = 1;

/// Which linear head a feature classifier fits on the transformed series.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum HeadChoice {
    /// The ridge up to [`SOFTMAX_FROM`] training series, the softmax head above (the authors'
    /// recipe: the ridge's leave-one-out solve grows as n·p²).
    #[default]
    Auto,
    /// The ridge (`RidgeClassifierCV`) at any size.
    Ridge,
    /// The Adam-trained softmax head at any size.
    Softmax,
}

impl HeadChoice {
    /// Whether `n` training series get the Adam-trained head.
    fn adam(self, n: usize) -> bool {
        match self {
            HeadChoice::Auto => n > SOFTMAX_FROM,
            HeadChoice::Ridge => false,
            HeadChoice::Softmax => true,
        }
    }
}

/// Training-set size from which [`HeadChoice::Auto`] switches to the softmax head (the ROCKET
/// paper's "more than about 10,000 training examples").
pub const SOFTMAX_FROM: usize = 10_000;

/// How a linear head computes its outputs, so that code re-implementing it (the ONNX export)
/// rounds as it does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HeadArithmetic {
    /// The ridge: features standardised in f64, f64 products summed in f64.
    F64,
    /// The Adam-trained heads: features standardised in f32, f32 products summed in f64.
    F32Products,
}

/// A fitted linear head's numbers: `output_o = bias_o + Σ_j ((f_j - mean_j) / scale_j) ·
/// weights[j][o]`, and for a regression head `value = y_mean + y_scale · output_0`.
#[derive(Debug, Clone)]
pub struct LinearParts {
    /// Outputs (classes, at least 2; 1 for a value).
    pub outputs: usize,
    /// `[features][outputs]` row-major.
    pub weights: Vec<f64>,
    /// One per output.
    pub bias: Vec<f64>,
    /// The features' means.
    pub mean: Vec<f64>,
    /// The features' scales.
    pub scale: Vec<f64>,
    /// How the sum is rounded.
    pub arithmetic: HeadArithmetic,
    /// A regression head's target mean (0 for the ridge, which fits the target as given).
    pub y_mean: f64,
    /// A regression head's target scale (1 for the ridge).
    pub y_scale: f64,
}

/// A fitted linear head.
#[derive(Debug, Clone)]
pub enum Head {
    /// Ridge regression of ±1 one-vs-all targets.
    Ridge(RidgeClassifier),
    /// Softmax regression trained by Adam.
    Softmax(SoftmaxClassifier),
}

impl Head {
    fn decision(&self, f: &[f32]) -> Vec<f64> {
        match self {
            Head::Ridge(r) => r.decision(f),
            Head::Softmax(s) => s.decision(f),
        }
    }

    /// Its numbers and arithmetic.
    pub fn parts(&self) -> LinearParts {
        match self {
            Head::Ridge(r) => r.parts(),
            Head::Softmax(s) => s.parts(),
        }
    }

    fn n_params(&self) -> usize {
        match self {
            Head::Ridge(r) => r.n_params(),
            Head::Softmax(s) => s.n_params(),
        }
    }
}

/// A fitted feature transform (ROCKET, MiniRocket) followed by a linear classification head.
pub struct FeatureClassifier<T: FeatureTransform> {
    /// The fitted transform.
    pub transform: T,
    /// The fitted head.
    pub head: Head,
    /// Classes of the training set.
    pub n_classes: usize,
}

impl<T: FeatureTransform> FeatureClassifier<T> {
    /// Transforms `train` and fits the head `choice` names (`seed` drives the softmax head's
    /// validation split and minibatch order).
    pub fn fit(transform: T, train: &Dataset, choice: HeadChoice, seed: u64) -> Result<Self> {
        let labels = train.labels()?;
        let x = transform.transform_all(&train.samples.iter().map(|s| s.signal.clone()).collect::<Vec<_>>());
        let (n, p, k) = (train.len(), transform.n_features(), train.n_classes());
        let head = if choice.adam(n) {
            Head::Softmax(SoftmaxClassifier::fit(x, n, p, &labels, k, &AdamHeadConfig { seed, ..AdamHeadConfig::default() })?)
        } else {
            Head::Ridge(RidgeClassifier::fit(&x, n, p, &labels, k, &default_alphas())?)
        };
        Ok(FeatureClassifier { transform, head, n_classes: k })
    }

    /// The class of the largest decision value (the first of equals).
    fn class_of(&self, f: &[f32]) -> usize {
        let d = self.head.decision(f);
        (0..self.n_classes).max_by(|&a, &b| d[a].total_cmp(&d[b]).then(b.cmp(&a))).unwrap_or(0)
    }
}

impl<T: FeatureTransform> FeatureClassifier<T> {
    /// Each signal's class and probabilities: the softmax head's softmax, or for the ridge a
    /// one-hot row of its class (a ridge's decision values are not probabilities; aeon's ROCKET
    /// classifiers answer `predict_proba` the same way).
    pub fn predict_proba(&self, signals: &[Signal]) -> Result<Vec<(usize, Vec<f32>)>> {
        let k = self.n_classes;
        map_features(&self.transform, signals, |f| {
            let d = self.head.decision(f);
            let class = (0..k).max_by(|&a, &b| d[a].total_cmp(&d[b]).then(b.cmp(&a))).unwrap_or(0);
            let p = match &self.head {
                Head::Ridge(_) => (0..k).map(|c| (c == class) as u8 as f32).collect(),
                Head::Softmax(_) => {
                    let max = d[..k].iter().fold(f64::NEG_INFINITY, |m, &v| m.max(v));
                    let e: Vec<f64> = d[..k].iter().map(|&v| (v - max).exp()).collect();
                    let sum: f64 = e.iter().sum();
                    e.into_iter().map(|v| (v / sum) as f32).collect()
                }
            };
            (class, p)
        })
    }
}

impl<T: StoredTransform> FeatureClassifier<T> {
    /// Writes the transform and the head (`head.*`) into `st`.
    pub fn save(&self, st: &mut State) {
        self.transform.save(st);
        st.put_usize("head.n_classes", [self.n_classes]);
        match &self.head {
            Head::Ridge(r) => {
                st.put_usize("head.kind", [RIDGE_HEAD]);
                r.save(st, "head");
            }
            Head::Softmax(h) => {
                st.put_usize("head.kind", [ADAM_HEAD]);
                h.save(st, "head");
            }
        }
    }

    /// Reads a classifier [`save`](Self::save) wrote.
    pub fn load(st: &State) -> Result<Self> {
        let transform = T::load(st)?;
        let n_classes = st.scalar("head.n_classes")?;
        expect_in("head.n_classes", &[n_classes], 2..=1 << 20)?;
        let kind = st.scalar("head.kind")?;
        expect_in("head.kind", &[kind], RIDGE_HEAD..=ADAM_HEAD)?;
        let p = transform.n_features();
        let head = if kind == RIDGE_HEAD {
            Head::Ridge(RidgeClassifier::load(st, "head", p, n_classes)?)
        } else {
            Head::Softmax(SoftmaxClassifier::load(st, "head", p, n_classes)?)
        };
        Ok(FeatureClassifier { transform, head, n_classes })
    }
}

impl<T: StoredTransform> FeatureRegressor<T> {
    /// Writes the transform and the head (`head.*`) into `st`.
    pub fn save(&self, st: &mut State) {
        self.transform.save(st);
        match &self.head {
            ValueHead::Ridge(r) => {
                st.put_usize("head.kind", [RIDGE_HEAD]);
                r.save(st, "head");
            }
            ValueHead::Adam(h) => {
                st.put_usize("head.kind", [ADAM_HEAD]);
                h.save(st, "head");
            }
        }
    }

    /// Reads a regressor [`save`](Self::save) wrote.
    pub fn load(st: &State) -> Result<Self> {
        let transform = T::load(st)?;
        let kind = st.scalar("head.kind")?;
        expect_in("head.kind", &[kind], RIDGE_HEAD..=ADAM_HEAD)?;
        let p = transform.n_features();
        let head = if kind == RIDGE_HEAD {
            ValueHead::Ridge(RidgeRegressor::load(st, "head", p)?)
        } else {
            ValueHead::Adam(AdamRegressor::load(st, "head", p)?)
        };
        Ok(FeatureRegressor { transform, head })
    }
}

impl<T: FeatureTransform> Predict for FeatureClassifier<T> {
    fn predict(&self, signals: &[Signal]) -> Result<Vec<usize>> {
        map_features(&self.transform, signals, |f| self.class_of(f))
    }
    fn n_params(&self) -> usize {
        self.transform.n_params() + self.head.n_params()
    }
}

/// The same transform followed by ridge regression (`RidgeCV`) of a real target, or above
/// [`SOFTMAX_FROM`] series least squares trained by Adam (the ridge's solve is as slow for one
/// target as for classes).
pub struct FeatureRegressor<T: FeatureTransform> {
    /// The fitted transform.
    pub transform: T,
    /// The fitted head.
    pub head: ValueHead,
}

/// A fitted regression head.
#[derive(Debug, Clone)]
pub enum ValueHead {
    /// Ridge regression.
    Ridge(RidgeRegressor),
    /// Least squares trained by Adam.
    Adam(AdamRegressor),
}

impl<T: FeatureTransform> FeatureRegressor<T> {
    /// `choice` as for classes: `Softmax` names the Adam-trained head here.
    pub fn fit(transform: T, train: &Dataset, choice: HeadChoice, seed: u64) -> Result<Self> {
        let y = train.real_targets()?;
        let x = transform.transform_all(&train.samples.iter().map(|s| s.signal.clone()).collect::<Vec<_>>());
        let (n, p) = (train.len(), transform.n_features());
        let head = if choice.adam(n) {
            ValueHead::Adam(AdamRegressor::fit(x, n, p, &y, &AdamHeadConfig { seed, ..AdamHeadConfig::default() })?)
        } else {
            ValueHead::Ridge(RidgeRegressor::fit(&x, n, p, &y, &default_alphas())?)
        };
        Ok(FeatureRegressor { transform, head })
    }
}

impl ValueHead {
    fn predict(&self, f: &[f32]) -> f64 {
        match self {
            ValueHead::Ridge(r) => r.predict(f),
            ValueHead::Adam(a) => a.predict(f),
        }
    }

    /// Its numbers and arithmetic.
    pub fn parts(&self) -> LinearParts {
        match self {
            ValueHead::Ridge(r) => r.parts(),
            ValueHead::Adam(a) => a.parts(),
        }
    }

    fn n_params(&self) -> usize {
        match self {
            ValueHead::Ridge(r) => r.n_params(),
            ValueHead::Adam(a) => a.n_params(),
        }
    }
}

impl<T: FeatureTransform> PredictValue for FeatureRegressor<T> {
    fn predict_values(&self, signals: &[Signal]) -> Result<Vec<f64>> {
        map_features(&self.transform, signals, |f| self.head.predict(f))
    }
    fn n_params(&self) -> usize {
        self.transform.n_params() + self.head.n_params()
    }
}

/// `head` applied to the features of every signal (in parallel, one buffer per worker), after
/// checking the channel count.
fn map_features<T: FeatureTransform, R: Send>(transform: &T, signals: &[Signal], head: impl Fn(&[f32]) -> R + Sync) -> Result<Vec<R>> {
    check_channels(signals, transform.n_channels())?;
    let p = transform.n_features();
    Ok(signals
        .par_iter()
        .map_init(
            || vec![0f32; p],
            |buf, s| {
                transform.transform_into(s, buf);
                head(buf)
            },
        )
        .collect())
}

fn check_channels(signals: &[Signal], channels: usize) -> Result<()> {
    match signals.iter().enumerate().find(|(_, s)| s.channels != channels) {
        Some((i, s)) => Err(DataError::invalid(format!("sample {i} has {} channels, the model was fitted on {channels}", s.channels))),
        None => Ok(()),
    }
}

/// Channel-major copy of a signal (`[channels][len]`), optionally z-normalised per channel.
pub fn channel_major(s: &Signal, normalise: bool) -> Vec<Vec<f32>> {
    let (t, c) = (s.len(), s.channels);
    let mut out: Vec<Vec<f32>> = (0..c).map(|ch| (0..t).map(|i| s.data[i * c + ch]).collect()).collect();
    if normalise {
        for x in &mut out {
            let m = x.iter().map(|&v| v as f64).sum::<f64>() / t.max(1) as f64;
            let sd = (x.iter().map(|&v| (v as f64 - m).powi(2)).sum::<f64>() / t.max(1) as f64).sqrt();
            let sd = if sd > 1e-8 { sd } else { 1.0 };
            for v in x.iter_mut() {
                *v = ((*v as f64 - m) / sd) as f32;
            }
        }
    }
    out
}

/// A random subset of channels for one kernel, as ROCKET and MiniROCKET draw it: its size is
/// ⌊2^U(0, log2(limit + 1))⌋ (at least 1, at most `limit`), its members drawn without replacement.
pub fn random_channels(rng: &mut impl rand::Rng, n_channels: usize, limit: usize) -> Vec<usize> {
    let limit = limit.min(n_channels).max(1);
    let k = (2f64.powf(rng.random_range(0.0..((limit + 1) as f64).log2())) as usize).clamp(1, limit);
    let mut idx: Vec<usize> = (0..n_channels).collect();
    for i in 0..k {
        let j = rng.random_range(i..n_channels);
        idx.swap(i, j);
    }
    idx.truncate(k);
    idx
}
