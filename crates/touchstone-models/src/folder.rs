//! A model folder of either kind — a deep network ([`TrainedModel`]) or a fitted classical
//! method ([`ClassicalModel`]) — behind one type, so every front door (`eval`, `predict`, the
//! stream, the bag replay, the ROS 2 node, Python's `load_model`) serves both.

use crate::artifact::{TrainedModel, MANIFEST};
use crate::classical::{is_classical, ClassicalModel};
use crate::infer::Prediction;
use crate::Result;
use std::path::Path;
use touchstone_data::metrics::{self, ClassificationMetrics, MultiLabelMetrics, RegressionMetrics};
use touchstone_data::timing::Latency;
use touchstone_data::{Dataset, Sample, Signal, TaskKind};

/// A loaded (or just trained) model folder.
pub enum AnyModel {
    /// A burn network.
    Deep(TrainedModel),
    /// A classical method.
    Classical(ClassicalModel),
}

impl From<TrainedModel> for AnyModel {
    fn from(m: TrainedModel) -> Self {
        AnyModel::Deep(m)
    }
}

impl From<ClassicalModel> for AnyModel {
    fn from(m: ClassicalModel) -> Self {
        AnyModel::Classical(m)
    }
}

impl AnyModel {
    /// Whether a deep classifier's prediction above its novelty threshold is called `unknown`
    /// (`false`: `--no-unknown`, the most probable known class). Classical methods have no
    /// threshold, so this changes nothing for them.
    pub fn call_unknown(&mut self, on: bool) {
        if let AnyModel::Deep(m) = self {
            m.unknown = on;
        }
    }

    /// Loads the folder `dir`, deep or classical by its manifest's `model` name.
    pub fn load(dir: &Path) -> Result<AnyModel> {
        if !dir.is_dir() {
            return Err(crate::artifact::err(dir, "not a model directory (expected model.json and model.bpk or model.safetensors)"));
        }
        let committed = touchstone_data::io::finish_pending_commit(dir)?;
        // Only the name is read here; the chosen loader reads and checks the whole manifest.
        let name = committed
            .read(MANIFEST, touchstone_data::io::MAX_TEXT_BYTES)
            .ok()
            .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
            .and_then(|v| v.get("model").and_then(|m| m.as_str()).map(str::to_string));
        match name {
            Some(n) if is_classical(&n) => Ok(AnyModel::Classical(ClassicalModel::load(dir)?)),
            _ => Ok(AnyModel::Deep(TrainedModel::load(dir)?)),
        }
    }

    /// Writes the folder.
    pub fn save(&self, dir: &Path) -> Result<()> {
        match self {
            AnyModel::Deep(m) => m.save(dir),
            AnyModel::Classical(m) => m.save(dir),
        }
    }

    /// The deep model, if it is one.
    pub fn deep(&self) -> Option<&TrainedModel> {
        match self {
            AnyModel::Deep(m) => Some(m),
            AnyModel::Classical(_) => None,
        }
    }

    /// The registry name (`haptr2-light`, `minirocket`, ...).
    pub fn name(&self) -> &str {
        match self {
            AnyModel::Deep(m) => &m.manifest.model,
            AnyModel::Classical(m) => &m.manifest.model,
        }
    }

    /// The raw channels a caller sends, in order.
    pub fn channel_names(&self) -> &[String] {
        match self {
            AnyModel::Deep(m) => &m.manifest.channel_names,
            AnyModel::Classical(m) => &m.manifest.channel_names,
        }
    }

    /// Class (or label) names in output order; empty for a classical regressor.
    pub fn class_names(&self) -> &[String] {
        match self {
            AnyModel::Deep(m) => &m.manifest.class_names,
            AnyModel::Classical(m) => &m.manifest.class_names,
        }
    }

    /// The data spec it was trained on.
    pub fn data_spec(&self) -> &str {
        match self {
            AnyModel::Deep(m) => &m.manifest.data_spec,
            AnyModel::Classical(m) => &m.manifest.data_spec,
        }
    }

    /// The hold-out it was tested on when the data had no own split: (fraction, seed).
    pub fn holdout(&self) -> Option<(f64, u64)> {
        match self {
            AnyModel::Deep(m) => m.holdout(),
            AnyModel::Classical(m) => m.manifest.holdout_fraction.map(|f| (f, m.manifest.seed)),
        }
    }

    /// Records the hold-out fraction it is tested on.
    pub fn set_holdout(&mut self, fraction: f64) {
        match self {
            AnyModel::Deep(m) => m.manifest.holdout_fraction = Some(fraction),
            AnyModel::Classical(m) => m.manifest.holdout_fraction = Some(fraction),
        }
    }

    /// Raw time steps of one window as a caller sends it.
    pub fn seq_len(&self) -> usize {
        match self {
            AnyModel::Deep(m) => m.seq_len(),
            AnyModel::Classical(m) => m.manifest.seq_len,
        }
    }

    /// Whether it reads modalities at their own rates (a fusion model).
    pub fn reads_streams(&self) -> bool {
        self.deep().is_some_and(|m| !m.manifest.streams.is_empty())
    }

    /// The kind of target it predicts.
    pub fn task(&self) -> TaskKind {
        match self {
            AnyModel::Deep(m) => m.target_kind(),
            AnyModel::Classical(m) if m.is_regression() => TaskKind::Regression,
            AnyModel::Classical(_) => TaskKind::Classification,
        }
    }

    /// The model predicts a real value.
    pub fn is_regression(&self) -> bool {
        self.task() == TaskKind::Regression
    }

    /// Learned parameters (for KNN-DTW: the stored training values).
    pub fn params(&self) -> usize {
        match self {
            AnyModel::Deep(m) => m.params(),
            AnyModel::Classical(m) => m.manifest.params,
        }
    }

    /// Refuses data whose channels (or streams) differ from the model's.
    pub fn check_compatible(&self, ds: &Dataset) -> Result<()> {
        match self {
            AnyModel::Deep(m) => m.check_compatible(ds),
            AnyModel::Classical(m) => m.check_compatible(ds),
        }
    }

    /// Predicts raw signals.
    pub fn predict(&self, signals: &[Signal]) -> Result<Vec<Prediction>> {
        match self {
            AnyModel::Deep(m) => m.predict(signals),
            AnyModel::Classical(m) => m.predict(signals),
        }
    }

    /// Predicts whole samples (the signal and, for a fusion model, its streams).
    pub fn predict_samples(&self, samples: &[Sample]) -> Result<Vec<Prediction>> {
        match self {
            AnyModel::Deep(m) => m.predict_samples(samples),
            AnyModel::Classical(m) => m.predict(&samples.iter().map(|s| s.signal.clone()).collect::<Vec<_>>()),
        }
    }

    /// Class probabilities only, `n × classes` row-major.
    pub fn predict_proba(&self, signals: &[Signal]) -> Result<Vec<f32>> {
        match self {
            AnyModel::Deep(m) => m.predict_proba(signals),
            AnyModel::Classical(m) => m.predict_proba(signals),
        }
    }

    /// A regression model's predictions, in the target's units.
    pub fn predict_values(&self, signals: &[Signal]) -> Result<Vec<f64>> {
        match self {
            AnyModel::Deep(m) => m.predict_values(signals),
            AnyModel::Classical(m) => m.predict_values(signals),
        }
    }

    /// Accuracy etc. on a labelled dataset (its class names must be the model's).
    pub fn evaluate(&self, ds: &Dataset) -> Result<ClassificationMetrics> {
        match self {
            AnyModel::Deep(m) => m.evaluate(ds),
            AnyModel::Classical(m) => {
                m.check_compatible(ds)?;
                let truth = crate::infer::align_labels(ds, &m.manifest.class_names)?;
                let pred: Vec<usize> = self.predict_samples(&ds.samples)?.into_iter().map(|p| p.class_index).collect();
                Ok(metrics::classification(&truth, &pred, &m.manifest.class_names))
            }
        }
    }

    /// MAE, MAPE, RMSE on a dataset with real targets, and the (truth, prediction) pairs.
    pub fn evaluate_regression(&self, ds: &Dataset) -> Result<(RegressionMetrics, Vec<(f64, f64)>)> {
        match self {
            AnyModel::Deep(m) => m.evaluate_regression(ds),
            AnyModel::Classical(m) => {
                m.check_compatible(ds)?;
                let truth = ds.real_targets()?;
                let signals: Vec<Signal> = ds.samples.iter().map(|s| s.signal.clone()).collect();
                let pairs: Vec<(f64, f64)> = truth.into_iter().zip(m.predict_values(&signals)?).collect();
                Ok((metrics::regression(&pairs), pairs))
            }
        }
    }

    /// AUC-ROC etc. on a multi-label dataset (deep models only).
    pub fn evaluate_multilabel(&self, ds: &Dataset) -> Result<MultiLabelMetrics> {
        match self {
            AnyModel::Deep(m) => m.evaluate_multilabel(ds),
            AnyModel::Classical(m) => {
                Err(crate::ModelError::Mismatch(format!("{} predicts one class or value per sample, not label sets", m.manifest.model)))
            }
        }
    }

    /// Single-sample latency (µs) on the training window's shape.
    pub fn latency(&self, calls: usize, warmup: usize) -> Latency {
        match self {
            AnyModel::Deep(m) => m.latency(calls, warmup),
            AnyModel::Classical(m) => m.latency(calls, warmup),
        }
    }

    /// Samples per second at batch size `batch`, best of `reps`.
    pub fn throughput(&self, batch: usize, reps: usize) -> f64 {
        match self {
            AnyModel::Deep(m) => m.throughput(batch, reps),
            AnyModel::Classical(m) => m.throughput(batch, reps),
        }
    }
}

/// What scoring a model needs — its name, data, size, latency and the evaluation of its task
/// kind — for a deep model and a folder of either kind alike (the experiments' reports take any).
pub trait Scorable {
    /// The registry name.
    fn model_name(&self) -> &str;
    /// The data spec it was trained on.
    fn trained_on(&self) -> &str;
    /// Learned parameters.
    fn n_params(&self) -> usize;
    /// The kind of target it predicts.
    fn target_kind(&self) -> TaskKind;
    /// Single-sample latency (µs).
    fn time_latency(&self, calls: usize, warmup: usize) -> Latency;
    /// Classification scores on `ds`.
    fn score_classes(&self, ds: &Dataset) -> Result<ClassificationMetrics>;
    /// Regression scores on `ds`, and the (truth, prediction) pairs.
    fn score_values(&self, ds: &Dataset) -> Result<(RegressionMetrics, Vec<(f64, f64)>)>;
    /// Multi-label scores on `ds`.
    fn score_labels(&self, ds: &Dataset) -> Result<MultiLabelMetrics>;
}

impl Scorable for AnyModel {
    fn model_name(&self) -> &str {
        self.name()
    }
    fn trained_on(&self) -> &str {
        self.data_spec()
    }
    fn n_params(&self) -> usize {
        self.params()
    }
    fn target_kind(&self) -> TaskKind {
        self.task()
    }
    fn time_latency(&self, calls: usize, warmup: usize) -> Latency {
        self.latency(calls, warmup)
    }
    fn score_classes(&self, ds: &Dataset) -> Result<ClassificationMetrics> {
        self.evaluate(ds)
    }
    fn score_values(&self, ds: &Dataset) -> Result<(RegressionMetrics, Vec<(f64, f64)>)> {
        self.evaluate_regression(ds)
    }
    fn score_labels(&self, ds: &Dataset) -> Result<MultiLabelMetrics> {
        self.evaluate_multilabel(ds)
    }
}

impl Scorable for TrainedModel {
    fn model_name(&self) -> &str {
        &self.manifest.model
    }
    fn trained_on(&self) -> &str {
        &self.manifest.data_spec
    }
    fn n_params(&self) -> usize {
        self.params()
    }
    fn target_kind(&self) -> TaskKind {
        if self.manifest.multi_label {
            TaskKind::MultiLabel
        } else if self.is_regression() {
            TaskKind::Regression
        } else {
            TaskKind::Classification
        }
    }
    fn time_latency(&self, calls: usize, warmup: usize) -> Latency {
        self.latency(calls, warmup)
    }
    fn score_classes(&self, ds: &Dataset) -> Result<ClassificationMetrics> {
        self.evaluate(ds)
    }
    fn score_values(&self, ds: &Dataset) -> Result<(RegressionMetrics, Vec<(f64, f64)>)> {
        self.evaluate_regression(ds)
    }
    fn score_labels(&self, ds: &Dataset) -> Result<MultiLabelMetrics> {
        self.evaluate_multilabel(ds)
    }
}
