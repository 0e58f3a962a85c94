//! load → transform → train/evaluate → report, for one dataset and one model name.

use crate::artifact::{Manifest, StreamInput, TrainedModel, FORMAT_VERSION};
use crate::fusion::StreamShape;
use crate::registry::ModelConfig;
use crate::ModelError;
use crate::batch::Prepared;
use crate::infer::Latency;
use crate::registry::ModelName;
use crate::train::{train, RunOptions, TrainConfig};
use crate::Result;
use serde::{Deserialize, Serialize};
use std::path::Path;
use touchstone_data::metrics::{mean_sd, ClassificationMetrics, MultiLabelMetrics, RegressionMetrics};
use touchstone_data::split::{groups_or_singletons, grouped_stratified_kfold, holdout, multilabel_holdout, multilabel_kfold};
use touchstone_data::transform::{Standardizer, TargetScale};
use touchstone_data::{io, plot, Dataset, Partition, TaskKind};

/// Options shared by `train` and `cv`.
#[derive(Debug, Clone)]
pub struct FitOptions {
    pub model: ModelName,
    pub train: TrainConfig,
    pub data_spec: String,
    pub show_progress: bool,
    /// Timed single-sample calls for the report's latency (≥ 1000 for the contract).
    pub latency_calls: usize,
    /// Overrides the architecture's dropout rate (0.1).
    pub dropout: Option<f64>,
}

/// Trains `model` on `ds` (all of it is the training side; a validation part is held out of it).
pub fn fit(ds: &Dataset, opts: &FitOptions, checkpoint_dir: Option<&Path>) -> Result<TrainedModel> {
    let regression = ds.task == TaskKind::Regression;
    let multi_label = ds.task == TaskKind::MultiLabel;
    if ds.task == TaskKind::Classification {
        ds.require_classification()?;
    }
    // Regression: one stratum (the holdout stays grouped where the data has groups).
    let split = split_off(ds, opts.train.val_fraction, opts.train.seed ^ 0x5EED)?;
    let (tr, va) = (ds.subset(&split.train), ds.subset(&split.test));
    let standardizer = Standardizer::fit(&tr);
    let seq_len = ds.max_len();
    let modalities = ds.effective_modalities();
    let target_scale = if regression { Some(TargetScale::fit(&tr)?) } else { None };
    let outputs = if regression { 1 } else { ds.n_classes() };
    let mut cfg = opts.model.config(seq_len, ds.n_channels(), outputs, modalities.iter().map(|m| m.channels.clone()).collect());
    // Modalities at their own rates: each with its own standardisation and fixed length.
    let stream_norms: Vec<Standardizer> = (0..ds.streams.len()).map(|i| Standardizer::fit_stream(&tr, i)).collect();
    let stream_lens = ds.stream_max_lens();
    match (&mut cfg, ds.streams.first()) {
        (ModelConfig::Fusion(c), _) => {
            c.streams = stream_lens.iter().zip(&ds.streams).map(|(&seq_len, s)| StreamShape { channels: s.channel_names.len(), seq_len, image: s.image.map(|i| (i.height, i.width)) }).collect();
        }
        (_, Some(s)) => {
            return Err(ModelError::Invalid(format!(
                "{} reads one clock, but the data's `{}` modality has its own rate: use a fusion-* model, or load the data resampled onto one clock",
                opts.model.as_str(),
                s.name
            )))
        }
        _ => {}
    }
    if let Some(p) = opts.dropout {
        cfg.set_dropout(p);
    }
    let mut tc = opts.train.clone();
    let auto_patience = tc.patience == 0;
    resolve_auto(&mut tc, tr.len());
    if opts.model.modality_attention() && tc.sgdr_period.is_none() {
        // HAPTR2 trains with cosine annealing with warm restarts (thesis section 3.3): three
        // cycles of 1, 2 and 4 periods fill the epochs. Early stopping would cut the last, longest
        // cycle short, so by default all cycles run and the best epoch is kept.
        tc.sgdr_period = Some((tc.epochs / 7).max(1));
        if auto_patience {
            tc.patience = tc.epochs;
        }
    }
    let ptr = Prepared::new(&tr, &standardizer, seq_len, target_scale.as_ref())?.with_streams(&tr, &stream_norms, &stream_lens)?;
    let pva = Prepared::new(&va, &standardizer, seq_len, target_scale.as_ref())?.with_streams(&va, &stream_norms, &stream_lens)?;
    let out = train(&cfg, &tc, &ptr, &pva, &RunOptions { checkpoint_dir, show_progress: opts.show_progress, stop_after_epochs: None })?;
    let params = out.model.trainable_params();
    Ok(TrainedModel {
        manifest: Manifest {
            format_version: FORMAT_VERSION,
            model: opts.model.as_str().to_string(),
            config: cfg,
            channel_names: ds.channel_names.clone(),
            modalities,
            class_names: ds.class_names.clone(),
            standardizer,
            train: tc,
            history: out.history,
            best_epoch: out.best_epoch,
            data_spec: opts.data_spec.clone(),
            train_samples_per_s: out.samples_per_s,
            train_s: out.train_s,
            params,
            holdout_fraction: None,
            target_scale,
            multi_label,
            streams: ds
                .streams
                .iter()
                .zip(stream_norms)
                .zip(&stream_lens)
                .map(|((stream, standardizer), &seq_len)| StreamInput { stream: stream.clone(), standardizer, seq_len })
                .collect(),
        },
        net: out.model,
        fast: Default::default(),
        device: crate::device::inference_device(),
    })
}

/// `epochs = 0` / `batch_size = 0` / `patience = 0` mean "choose from the data": small sets get small batches
/// and enough epochs for about 2000 optimiser steps (30 to 300 epochs), large sets batch 32.
pub fn resolve_auto(tc: &mut TrainConfig, n_train: usize) {
    if tc.batch_size == 0 {
        tc.batch_size = if n_train < 512 { 16 } else { 32 };
    }
    if tc.epochs == 0 {
        let steps = n_train.div_ceil(tc.batch_size).max(1);
        tc.epochs = 2000usize.div_ceil(steps).clamp(30, 300);
    }
    if tc.patience == 0 {
        // Small validation sets are noisy: give them a longer leash.
        tc.patience = (tc.epochs / 4).max(10);
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TrainingSummary {
    pub epochs_run: usize,
    pub best_epoch: usize,
    pub samples_per_s: f64,
    pub train_s: f64,
}

/// `report.json`: stable field names are part of the CLI contract.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Report {
    pub model: String,
    pub data: String,
    pub split: String,
    #[serde(flatten)]
    pub metrics: ClassificationMetrics,
    pub params: usize,
    pub latency_us: Latency,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub training: Option<TrainingSummary>,
}

pub fn evaluate(model: &TrainedModel, ds: &Dataset, split: &str, latency_calls: usize) -> Result<Report> {
    let metrics = model.evaluate(ds)?;
    Ok(Report {
        model: model.manifest.model.clone(),
        data: model.manifest.data_spec.clone(),
        split: split.to_string(),
        metrics,
        params: model.params(),
        latency_us: model.latency(latency_calls, latency_calls / 5),
        training: None,
    })
}

pub fn training_summary(m: &TrainedModel) -> TrainingSummary {
    TrainingSummary {
        epochs_run: m.manifest.history.len(),
        best_epoch: m.manifest.best_epoch,
        samples_per_s: m.manifest.train_samples_per_s,
        train_s: m.manifest.train_s,
    }
}

/// The dataset's own train/test split, or a stratified (grouped) hold-out of `fraction`.
pub fn train_test(ds: &Dataset, fraction: f64, seed: u64) -> Result<(Dataset, Dataset, String)> {
    if ds.has_own_split() {
        return Ok((
            ds.subset(&ds.partition_indices(Partition::Train)),
            ds.subset(&ds.partition_indices(Partition::Test)),
            "test".into(),
        ));
    }
    let f = split_off(ds, fraction, seed)?;
    Ok((ds.subset(&f.train), ds.subset(&f.test), format!("holdout-{fraction}")))
}

/// About `fraction` of `ds` (whole groups; stratified by class, or by iterative stratification
/// for label sets) as the second side.
fn split_off(ds: &Dataset, fraction: f64, seed: u64) -> Result<touchstone_data::split::Fold> {
    let groups = split_groups(ds, (1.0 / fraction).ceil() as usize);
    if ds.task == TaskKind::MultiLabel {
        return Ok(multilabel_holdout(&touchstone_data::learn::label_sets(ds)?, &groups, fraction, seed)?);
    }
    Ok(holdout(&strata(ds)?, &groups, fraction, seed)?)
}

pub fn write_report(dir: &Path, r: &Report, class_names: &[String]) -> Result<()> {
    io::write_json_atomic(&dir.join("report.json"), r)?;
    io::write_atomic(&dir.join("report.md"), report_markdown(r).as_bytes())?;
    plot::confusion_png(&dir.join("confusion.png"), &r.metrics.confusion, class_names, &format!("{} on {} ({})", r.model, r.data, r.split))?;
    Ok(())
}

pub fn report_markdown(r: &Report) -> String {
    let m = &r.metrics;
    let mut s = format!(
        "# {} on `{}` ({} split)\n\n| metric | value |\n|---|---|\n| accuracy | {:.4} |\n| Acc_min | {:.4} ({}) |\n| macro-F1 | {:.4} |\n| samples | {} |\n| parameters | {} |\n| latency (1 sample, µs) | median {:.1}, p99 {:.1} |\n",
        r.model, r.data, r.split, m.accuracy, m.acc_min, m.acc_min_class, m.macro_f1, m.n_samples, r.params, r.latency_us.median, r.latency_us.p99
    );
    if let Some(t) = &r.training {
        s += &format!(
            "| training | {} epochs (best {}), {:.1} s, {:.0} samples/s |\n",
            t.epochs_run, t.best_epoch, t.train_s, t.samples_per_s
        );
    }
    s += "\n## Per class\n\n| class | accuracy | precision | F1 | support |\n|---|---|---|---|---|\n";
    for c in &m.per_class {
        s += &format!("| {} | {:.4} | {:.4} | {:.4} | {} |\n", c.class, c.accuracy, c.precision, c.f1, c.support);
    }
    s += "\n## Confusion matrix (rows: true, columns: predicted; counts, row %)\n\n";
    s += &format!("| | {} |\n|---|{}\n", m.per_class.iter().map(|c| c.class.as_str()).collect::<Vec<_>>().join(" | "), "---|".repeat(m.per_class.len()));
    for (i, row) in m.confusion.iter().enumerate() {
        let cells: Vec<String> = row.iter().zip(&m.confusion_pct[i]).map(|(n, p)| format!("{n} ({p:.0}%)")).collect();
        s += &format!("| **{}** | {} |\n", m.per_class[i].class, cells.join(" | "));
    }
    s += "\n![confusion matrix](confusion.png)\n";
    s
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CvReport {
    pub model: String,
    pub data: String,
    pub folds: Vec<Report>,
    pub mean_accuracy: f64,
    pub sd_accuracy: f64,
    pub mean_acc_min: f64,
    pub sd_acc_min: f64,
    pub mean_macro_f1: f64,
    pub params: usize,
    pub latency_us: Latency,
    /// Confusion summed over the folds' test sets.
    pub confusion: Vec<Vec<usize>>,
    pub class_names: Vec<String>,
    pub grouped: bool,
}

/// What one fold of a cross-validation reports: classes, a real target or label sets.
trait FoldReport: Sized {
    fn evaluate(model: &TrainedModel, ds: &Dataset, split: &str, latency_calls: usize) -> Result<Self>;
    fn set_training(&mut self, t: TrainingSummary);
    fn write(&self, dir: &Path, class_names: &[String]) -> Result<()>;
}

impl FoldReport for Report {
    fn evaluate(model: &TrainedModel, ds: &Dataset, split: &str, latency_calls: usize) -> Result<Self> {
        evaluate(model, ds, split, latency_calls)
    }
    fn set_training(&mut self, t: TrainingSummary) {
        self.training = Some(t);
    }
    fn write(&self, dir: &Path, class_names: &[String]) -> Result<()> {
        write_report(dir, self, class_names)
    }
}

impl FoldReport for RegressionReport {
    fn evaluate(model: &TrainedModel, ds: &Dataset, split: &str, latency_calls: usize) -> Result<Self> {
        evaluate_regression(model, ds, split, latency_calls)
    }
    fn set_training(&mut self, t: TrainingSummary) {
        self.training = Some(t);
    }
    fn write(&self, dir: &Path, _: &[String]) -> Result<()> {
        write_regression_report(dir, self)
    }
}

impl FoldReport for MultiLabelReport {
    fn evaluate(model: &TrainedModel, ds: &Dataset, split: &str, latency_calls: usize) -> Result<Self> {
        evaluate_multilabel(model, ds, split, latency_calls)
    }
    fn set_training(&mut self, t: TrainingSummary) {
        self.training = Some(t);
    }
    fn write(&self, dir: &Path, _: &[String]) -> Result<()> {
        write_multilabel_report(dir, self)
    }
}

/// Trains and tests one model per fold of [`kfold`], each kept with its report in `out/fold-K/`.
fn run_folds<R: FoldReport>(ds: &Dataset, k: usize, opts: &FitOptions, out: &Path, on_fold: &mut impl FnMut(usize, &R)) -> Result<Vec<R>> {
    let folds = kfold(ds, k, opts.train.seed)?;
    let mut reports = Vec::with_capacity(k);
    for (i, f) in folds.iter().enumerate() {
        let dir = out.join(format!("fold-{}", i + 1));
        let model = fit(&ds.subset(&f.train), opts, Some(&dir.join("checkpoint")))?;
        model.save(&dir)?;
        let mut r = R::evaluate(&model, &ds.subset(&f.test), &format!("fold {}/{k}", i + 1), opts.latency_calls)?;
        r.set_training(training_summary(&model));
        r.write(&dir, &ds.class_names)?;
        on_fold(i, &r);
        reports.push(r);
    }
    Ok(reports)
}

/// K-fold cross-validation, grouped by the dataset's group ids when it has them.
pub fn cross_validate(ds: &Dataset, k: usize, opts: &FitOptions, out: &Path, mut on_fold: impl FnMut(usize, &Report)) -> Result<CvReport> {
    ds.require_classification()?;
    let grouped = ds.samples.iter().any(|s| s.group.is_some());
    let reports: Vec<Report> = run_folds(ds, k, opts, out, &mut on_fold)?;
    let acc: Vec<f64> = reports.iter().map(|r| r.metrics.accuracy).collect();
    let accmin: Vec<f64> = reports.iter().map(|r| r.metrics.acc_min).collect();
    let f1: Vec<f64> = reports.iter().map(|r| r.metrics.macro_f1).collect();
    let (mean_accuracy, sd_accuracy) = mean_sd(&acc);
    let (mean_acc_min, sd_acc_min) = mean_sd(&accmin);
    let n = ds.n_classes();
    let mut confusion = vec![vec![0; n]; n];
    for r in &reports {
        for (a, row) in r.metrics.confusion.iter().enumerate() {
            for (b, v) in row.iter().enumerate() {
                confusion[a][b] += v;
            }
        }
    }
    let cv = CvReport {
        model: opts.model.as_str().into(),
        data: opts.data_spec.clone(),
        params: reports.first().map(|r| r.params).unwrap_or(0),
        latency_us: median_latency(reports.iter().map(|r| r.latency_us)),
        folds: reports,
        mean_accuracy,
        sd_accuracy,
        mean_acc_min,
        sd_acc_min,
        mean_macro_f1: mean_sd(&f1).0,
        confusion,
        class_names: ds.class_names.clone(),
        grouped,
    };
    io::write_json_atomic(&out.join("report.json"), &cv)?;
    io::write_atomic(&out.join("report.md"), cv_markdown(&cv).as_bytes())?;
    plot::confusion_png(&out.join("confusion.png"), &cv.confusion, &cv.class_names, &format!("{} {}-fold CV on {}", cv.model, k, cv.data))?;
    Ok(cv)
}

pub fn cv_markdown(cv: &CvReport) -> String {
    let mut s = format!(
        "# {} {}-fold {}cross-validation on `{}`\n\n**accuracy {:.2} ± {:.2} %**, Acc_min {:.2} ± {:.2} %, macro-F1 {:.4}, {} parameters, latency median {:.1} µs (p99 {:.1} µs)\n\n| fold | accuracy | Acc_min (class) | macro-F1 | test samples | epochs (best) | train s |\n|---|---|---|---|---|---|---|\n",
        cv.model,
        cv.folds.len(),
        if cv.grouped { "grouped " } else { "" },
        cv.data,
        100.0 * cv.mean_accuracy,
        100.0 * cv.sd_accuracy,
        100.0 * cv.mean_acc_min,
        100.0 * cv.sd_acc_min,
        cv.mean_macro_f1,
        cv.params,
        cv.latency_us.median,
        cv.latency_us.p99
    );
    for (i, r) in cv.folds.iter().enumerate() {
        let t = r.training.as_ref();
        s += &format!(
            "| {} | {:.4} | {:.4} ({}) | {:.4} | {} | {} ({}) | {:.0} |\n",
            i + 1,
            r.metrics.accuracy,
            r.metrics.acc_min,
            r.metrics.acc_min_class,
            r.metrics.macro_f1,
            r.metrics.n_samples,
            t.map_or(0, |t| t.epochs_run),
            t.map_or(0, |t| t.best_epoch),
            t.map_or(0.0, |t| t.train_s)
        );
    }
    s += "\n![summed confusion matrix](confusion.png)\n";
    s
}

/// The groups a split keeps together. Classes: the data's groups (runs, trials, objects), as
/// leakage units. A real target: its groups only when there are at least `parts` of them; a
/// regression set's group is often a category (the gripper's object shape), and splitting by
/// shape is the separate shape-generalisation experiment.
fn split_groups(ds: &Dataset, parts: usize) -> Vec<String> {
    let ids: Vec<Option<String>> = ds.samples.iter().map(|s| s.group.clone()).collect();
    if ds.task == TaskKind::Regression {
        let distinct: std::collections::BTreeSet<&String> = ids.iter().flatten().collect();
        if distinct.len() < parts.max(2) {
            return groups_or_singletons(&vec![None; ds.len()]);
        }
    }
    groups_or_singletons(&ids)
}

/// The K folds `cv` and `compare --folds` use: stratified by class and grouped by the data's
/// groups; for a real target, one stratum and groups only when there are at least K.
pub fn kfold(ds: &Dataset, k: usize, seed: u64) -> Result<Vec<touchstone_data::split::Fold>> {
    if ds.task == TaskKind::MultiLabel {
        return Ok(multilabel_kfold(&touchstone_data::learn::label_sets(ds)?, &split_groups(ds, k), k, seed)?);
    }
    Ok(grouped_stratified_kfold(&strata(ds)?, &split_groups(ds, k), k, seed)?)
}

/// The median over folds of each fold's median and p99 latency.
fn median_latency(folds: impl Iterator<Item = Latency>) -> Latency {
    let (mut med, mut p99): (Vec<f64>, Vec<f64>) = folds.map(|l| (l.median, l.p99)).unzip();
    Latency { median: touchstone_data::metrics::median_p99(&mut med).0, p99: touchstone_data::metrics::median_p99(&mut p99).0 }
}

/// The labels splits stratify on: the classes, or one stratum for a real-valued target.
fn strata(ds: &Dataset) -> Result<Vec<usize>> {
    Ok(if ds.task == TaskKind::Regression { vec![0; ds.len()] } else { ds.labels()? })
}

// ---- Real-valued targets (stiffness k, Covid3Month) ----

/// `report.json` of a regression model: `mae`, `mape` (%), `rmse` are part of the CLI contract.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RegressionReport {
    pub model: String,
    pub data: String,
    pub split: String,
    #[serde(flatten)]
    pub metrics: RegressionMetrics,
    pub params: usize,
    pub latency_us: Latency,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub training: Option<TrainingSummary>,
    /// Per group of the test data (the gripper's object shape: thesis table 5.2), when it has
    /// more than one.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub per_group: Vec<GroupScore>,
    /// (true, predicted) per test sample, in the target's units.
    pub predictions: Vec<(f64, f64)>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct GroupScore {
    pub group: String,
    #[serde(flatten)]
    pub metrics: RegressionMetrics,
}

pub fn evaluate_regression(model: &TrainedModel, ds: &Dataset, split: &str, latency_calls: usize) -> Result<RegressionReport> {
    let (metrics, predictions) = model.evaluate_regression(ds)?;
    let mut names: Vec<&String> = ds.samples.iter().filter_map(|s| s.group.as_ref()).collect();
    names.sort();
    names.dedup();
    let per_group = if names.len() > 1 {
        names
            .iter()
            .map(|&g| {
                let pairs: Vec<(f64, f64)> =
                    ds.samples.iter().zip(&predictions).filter(|(s, _)| s.group.as_ref() == Some(g)).map(|(_, &tp)| tp).collect();
                GroupScore { group: g.clone(), metrics: touchstone_data::metrics::regression(&pairs) }
            })
            .collect()
    } else {
        Vec::new()
    };
    Ok(RegressionReport {
        per_group,
        model: model.manifest.model.clone(),
        data: model.manifest.data_spec.clone(),
        split: split.to_string(),
        metrics,
        params: model.params(),
        latency_us: model.latency(latency_calls, latency_calls / 5),
        training: None,
        predictions,
    })
}

pub fn write_regression_report(dir: &Path, r: &RegressionReport) -> Result<()> {
    io::write_json_atomic(&dir.join("report.json"), r)?;
    let m = &r.metrics;
    let mut md = format!(
        "# {} on `{}` ({})\n\n**MAE {:.4}, MAPE {:.2} %, RMSE {:.4}** over {} samples; {} parameters, latency median {:.1} µs (p99 {:.1} µs)\n\n",
        r.model, r.data, r.split, m.mae, m.mape, m.rmse, m.n_samples, r.params, r.latency_us.median, r.latency_us.p99
    );
    if let Some(t) = &r.training {
        md += &format!("Trained {} epochs (best {}), {:.0} samples/s, {:.1} s.\n\n", t.epochs_run, t.best_epoch, t.samples_per_s, t.train_s);
    }
    if !r.per_group.is_empty() {
        md += "| group | MAE | MAPE % | RMSE | samples |\n|---|---|---|---|---|\n";
        for g in &r.per_group {
            md += &format!("| {} | {:.4} | {:.2} | {:.4} | {} |\n", g.group, g.metrics.mae, g.metrics.mape, g.metrics.rmse, g.metrics.n_samples);
        }
        md += "\n";
    }
    md += "![predicted vs true](predicted.png)\n";
    io::write_atomic(&dir.join("report.md"), md.as_bytes())?;
    plot::predicted_vs_true_png(&dir.join("predicted.png"), &format!("{} on {} ({})", r.model, r.data, r.split), "", &r.predictions)?;
    Ok(())
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RegressionCvReport {
    pub model: String,
    pub data: String,
    pub folds: Vec<RegressionReport>,
    pub mean_mae: f64,
    pub sd_mae: f64,
    pub mean_mape: f64,
    pub sd_mape: f64,
    pub mean_rmse: f64,
    pub sd_rmse: f64,
    /// Pooled over the folds' test sets (each sample is tested once).
    pub mae: f64,
    pub mape: f64,
    pub rmse: f64,
    pub params: usize,
    pub latency_us: Latency,
    pub grouped: bool,
}

/// K-fold cross-validation for a real-valued target: grouped when the data has at least K
/// groups, otherwise over samples (e.g. gripper episodes, whose group is the object shape:
/// shape generalisation is its own experiment).
pub fn cross_validate_regression(ds: &Dataset, k: usize, opts: &FitOptions, out: &Path, mut on_fold: impl FnMut(usize, &RegressionReport)) -> Result<RegressionCvReport> {
    let distinct: std::collections::BTreeSet<&String> = ds.samples.iter().filter_map(|s| s.group.as_ref()).collect();
    let grouped = distinct.len() >= k;
    let reports: Vec<RegressionReport> = run_folds(ds, k, opts, out, &mut on_fold)?;
    let col = |f: fn(&RegressionMetrics) -> f64| mean_sd(&reports.iter().map(|r| f(&r.metrics)).collect::<Vec<_>>());
    let ((mean_mae, sd_mae), (mean_mape, sd_mape), (mean_rmse, sd_rmse)) = (col(|m| m.mae), col(|m| m.mape), col(|m| m.rmse));
    let pooled: Vec<(f64, f64)> = reports.iter().flat_map(|r| r.predictions.iter().copied()).collect();
    let all = touchstone_data::metrics::regression(&pooled);
    let cv = RegressionCvReport {
        model: opts.model.as_str().into(),
        data: opts.data_spec.clone(),
        params: reports.first().map(|r| r.params).unwrap_or(0),
        latency_us: median_latency(reports.iter().map(|r| r.latency_us)),
        folds: reports,
        mean_mae,
        sd_mae,
        mean_mape,
        sd_mape,
        mean_rmse,
        sd_rmse,
        mae: all.mae,
        mape: all.mape,
        rmse: all.rmse,
        grouped,
    };
    io::write_json_atomic(&out.join("report.json"), &cv)?;
    let mut md = format!(
        "# {} {k}-fold {}cross-validation on `{}`\n\n**MAE {:.4} ± {:.4}, MAPE {:.2} ± {:.2} %, RMSE {:.4} ± {:.4}** (mean ± SD over folds); {} parameters\n\n| fold | MAE | MAPE % | RMSE | test samples | epochs (best) | train s |\n|---|---|---|---|---|---|---|\n",
        cv.model, if grouped { "grouped " } else { "" }, cv.data, mean_mae, sd_mae, mean_mape, sd_mape, mean_rmse, sd_rmse, cv.params
    );
    for (i, r) in cv.folds.iter().enumerate() {
        let t = r.training.as_ref();
        md += &format!(
            "| {} | {:.4} | {:.2} | {:.4} | {} | {} ({}) | {:.0} |\n",
            i + 1, r.metrics.mae, r.metrics.mape, r.metrics.rmse, r.metrics.n_samples,
            t.map_or(0, |t| t.epochs_run), t.map_or(0, |t| t.best_epoch), t.map_or(0.0, |t| t.train_s)
        );
    }
    md += "\n![predicted vs true, all folds](predicted.png)\n";
    io::write_atomic(&out.join("report.md"), md.as_bytes())?;
    plot::predicted_vs_true_png(&out.join("predicted.png"), &format!("{} {k}-fold CV on {}", cv.model, cv.data), "", &pooled)?;
    Ok(cv)
}

// ---- Label sets (multi-label tasks) ----

/// `report.json` of a multi-label model: `auc` (AUC-ROC averaged over labels) first.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct MultiLabelReport {
    pub model: String,
    pub data: String,
    pub split: String,
    #[serde(flatten)]
    pub metrics: MultiLabelMetrics,
    pub params: usize,
    pub latency_us: Latency,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub training: Option<TrainingSummary>,
}

pub fn evaluate_multilabel(model: &TrainedModel, ds: &Dataset, split: &str, latency_calls: usize) -> Result<MultiLabelReport> {
    Ok(MultiLabelReport {
        model: model.manifest.model.clone(),
        data: model.manifest.data_spec.clone(),
        split: split.to_string(),
        metrics: model.evaluate_multilabel(ds)?,
        params: model.params(),
        latency_us: model.latency(latency_calls, latency_calls / 5),
        training: None,
    })
}

pub fn multilabel_markdown(r: &MultiLabelReport) -> String {
    let m = &r.metrics;
    let mut s = format!(
        "# {} on `{}` ({})\n\n**AUC-ROC {:.4}** (mean over labels), subset accuracy {:.4}, label accuracy {:.4}, micro-F1 {:.4} over {} samples; {} parameters, latency median {:.1} µs (p99 {:.1} µs)\n\n| label | AUC-ROC | F1 (p ≥ 0.5) | support |\n|---|---|---|---|\n",
        r.model, r.data, r.split, m.auc, m.subset_accuracy, m.label_accuracy, m.micro_f1, m.n_samples, r.params, r.latency_us.median, r.latency_us.p99
    );
    for l in &m.per_label {
        s += &format!("| {} | {} | {:.4} | {} |\n", l.label, l.auc.map_or("—".into(), |a| format!("{a:.4}")), l.f1, l.support);
    }
    if let Some(t) = &r.training {
        s += &format!("\nTrained {} epochs (best {}), {:.1} s.\n", t.epochs_run, t.best_epoch, t.train_s);
    }
    s
}

pub fn write_multilabel_report(dir: &Path, r: &MultiLabelReport) -> Result<()> {
    io::write_json_atomic(&dir.join("report.json"), r)?;
    io::write_atomic(&dir.join("report.md"), multilabel_markdown(r).as_bytes())?;
    Ok(())
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct MultiLabelCvReport {
    pub model: String,
    pub data: String,
    pub folds: Vec<MultiLabelReport>,
    pub mean_auc: f64,
    pub sd_auc: f64,
    pub mean_subset_accuracy: f64,
    pub sd_subset_accuracy: f64,
    pub mean_micro_f1: f64,
    pub params: usize,
    pub latency_us: Latency,
    pub grouped: bool,
}

/// K-fold cross-validation of a multi-label task, folds by iterative stratification.
pub fn cross_validate_multilabel(ds: &Dataset, k: usize, opts: &FitOptions, out: &Path, mut on_fold: impl FnMut(usize, &MultiLabelReport)) -> Result<MultiLabelCvReport> {
    let grouped = ds.samples.iter().any(|s| s.group.is_some());
    let reports: Vec<MultiLabelReport> = run_folds(ds, k, opts, out, &mut on_fold)?;
    let col = |f: fn(&MultiLabelMetrics) -> f64| mean_sd(&reports.iter().map(|r| f(&r.metrics)).collect::<Vec<_>>());
    let ((mean_auc, sd_auc), (mean_subset_accuracy, sd_subset_accuracy)) = (col(|m| m.auc), col(|m| m.subset_accuracy));
    let cv = MultiLabelCvReport {
        model: opts.model.as_str().into(),
        data: opts.data_spec.clone(),
        params: reports.first().map(|r| r.params).unwrap_or(0),
        latency_us: median_latency(reports.iter().map(|r| r.latency_us)),
        mean_micro_f1: col(|m| m.micro_f1).0,
        folds: reports,
        mean_auc,
        sd_auc,
        mean_subset_accuracy,
        sd_subset_accuracy,
        grouped,
    };
    io::write_json_atomic(&out.join("report.json"), &cv)?;
    let mut md = format!(
        "# {} {k}-fold {}cross-validation on `{}` (multi-label, iterative stratification)\n\n**AUC-ROC {:.4} ± {:.4}**, subset accuracy {:.4} ± {:.4}, micro-F1 {:.4}; {} parameters\n\n| fold | AUC-ROC | subset accuracy | micro-F1 | test samples |\n|---|---|---|---|---|\n",
        cv.model, if grouped { "grouped " } else { "" }, cv.data, mean_auc, sd_auc, mean_subset_accuracy, sd_subset_accuracy, cv.mean_micro_f1, cv.params
    );
    for (i, r) in cv.folds.iter().enumerate() {
        md += &format!("| {} | {:.4} | {:.4} | {:.4} | {} |\n", i + 1, r.metrics.auc, r.metrics.subset_accuracy, r.metrics.micro_f1, r.metrics.n_samples);
    }
    io::write_atomic(&out.join("report.md"), md.as_bytes())?;
    Ok(cv)
}
