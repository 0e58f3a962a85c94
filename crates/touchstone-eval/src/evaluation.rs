//! One evaluation for the three task kinds — classes, real values, label sets: score a trained
//! model on a dataset, write the report (JSON, Markdown, pictures), print one summary line, and
//! aggregate K folds into a cross-validation report.
//!
//! [`Scores`] is what differs between the kinds (the metrics, their Markdown, their pictures,
//! their CV summary); [`Evaluation`] and [`CvReport`] are the same for all. The task kind is
//! decided once, in [`evaluate`] and in the protocol's `cross_validate`, and carried by
//! [`AnyEvaluation`] / [`AnyCv`] so no caller branches on it.

use crate::plot;
use anyhow::Result;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::path::Path;
use touchstone_data::metrics::{self, mean_sd, ClassificationMetrics, MultiLabelMetrics, RegressionMetrics};
use touchstone_data::timing::Latency;
use touchstone_data::{io, Dataset, TaskKind};
use touchstone_models::folder::Scorable;
use touchstone_models::TrainedModel;

/// How the model's training went, for the report.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TrainingSummary {
    /// Epochs run.
    pub epochs_run: usize,
    /// The epoch whose weights were kept.
    pub best_epoch: usize,
    /// Training throughput.
    pub samples_per_s: f64,
    /// Training wall time, s.
    pub train_s: f64,
    /// The engine that trained the model (`fast` or `burn`; `classical` for a classical
    /// method, fitted without epochs).
    #[serde(default)]
    pub engine: String,
    /// The feature front-end the network read, in steps and (when given so) seconds at the
    /// data's rate.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub front_end: Option<touchstone_data::features::Features>,
}

impl TrainingSummary {
    /// A classical method's fit: no epochs, `train_s` the fit's wall time over `n` series.
    pub fn classical(n: usize, train_s: f64) -> TrainingSummary {
        TrainingSummary {
            epochs_run: 0,
            best_epoch: 0,
            samples_per_s: n as f64 / train_s.max(1e-9),
            train_s,
            engine: "classical".into(),
            front_end: None,
        }
    }

    /// The summary of `m`'s manifest.
    pub fn of(m: &TrainedModel) -> TrainingSummary {
        TrainingSummary {
            epochs_run: m.manifest.history.len(),
            best_epoch: m.manifest.best_epoch,
            samples_per_s: m.manifest.train_samples_per_s,
            train_s: m.manifest.train_s,
            engine: m.manifest.engine.clone(),
            front_end: m.manifest.features.as_ref().map(|f| f.front_end.clone()),
        }
    }
}

/// `report.json` of `train` / `eval` / one CV fold: stable field names are part of the CLI
/// contract (`accuracy`, `acc_min`, ... or `mae`, `mape`, `rmse`, or `auc`, ... from the scores).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(bound = "S: Scores")]
pub struct Evaluation<S: Scores> {
    /// The model's name.
    pub model: String,
    /// The data spec evaluated on.
    pub data: String,
    /// Which part of it: `test`, `train`, `all` or `holdout`.
    pub split: String,
    /// The task kind's scores (flattened into the report).
    #[serde(flatten)]
    pub scores: S,
    /// Trainable parameters.
    pub params: usize,
    /// Single-sample latency, µs.
    pub latency_us: Latency,
    /// How training went (`train`; absent for `eval`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub training: Option<TrainingSummary>,
}

/// `report.json` of `cv`: the folds, the kind's summary (`mean_accuracy`, ...), the median
/// latency over folds.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(bound = "S: Scores")]
pub struct CvReport<S: Scores> {
    /// The model's name.
    pub model: String,
    /// The data spec.
    pub data: String,
    /// Each fold's evaluation.
    pub folds: Vec<Evaluation<S>>,
    /// The kind's summary over folds (flattened into the report).
    #[serde(flatten)]
    pub summary: S::Cv,
    /// Trainable parameters.
    pub params: usize,
    /// Median of the folds' latencies, µs.
    pub latency_us: Latency,
    /// The folds kept groups together.
    pub grouped: bool,
}

/// What one task kind scores and how it presents the scores.
pub trait Scores: Serialize + DeserializeOwned + Clone + Sized {
    /// The kind's cross-validation summary (means and SDs over folds, pooled figures).
    type Cv: Serialize + DeserializeOwned + Clone + std::fmt::Debug;
    /// The scores of `model` on `ds`.
    fn compute(model: &dyn Scorable, ds: &Dataset) -> Result<Self>;
    /// `accuracy 0.9500, Acc_min 0.8000 (X)` or `MAE ..., MAPE ..., RMSE ...` or `AUC-ROC ...`.
    fn headline(&self) -> String;
    /// The report as Markdown (`report.md`).
    fn markdown(r: &Evaluation<Self>) -> String;
    /// The report's plots, written into `dir`.
    fn draw(r: &Evaluation<Self>, dir: &Path, class_names: &[String]) -> Result<()>;
    /// Whether a K-fold CV of `ds` keeps groups together (see `touchstone_data::split`).
    fn grouped(ds: &Dataset, _k: usize) -> bool {
        ds.samples.iter().any(|s| s.group.is_some())
    }
    /// The summary of the folds' scores.
    fn summarise(folds: &[Evaluation<Self>], class_names: &[String]) -> Self::Cv;
    /// One line of the summary for the terminal.
    fn cv_headline(cv: &Self::Cv) -> String;
    /// The CV report as Markdown.
    fn cv_markdown(cv: &CvReport<Self>) -> String;
    /// The CV report's plots, written into `dir`.
    fn cv_draw(cv: &CvReport<Self>, dir: &Path) -> Result<()>;
    /// This kind's evaluation as an [`AnyEvaluation`].
    fn wrap(e: Evaluation<Self>) -> AnyEvaluation;
    /// This kind's CV report as an [`AnyCv`].
    fn wrap_cv(cv: CvReport<Self>) -> AnyCv;
}

impl<S: Scores> Evaluation<S> {
    /// Scores `model` on `ds` and times its single-sample latency (`latency_calls` calls).
    pub fn of(model: &dyn Scorable, ds: &Dataset, split: &str, latency_calls: usize) -> Result<Self> {
        Ok(Evaluation {
            model: model.model_name().to_string(),
            data: model.trained_on().to_string(),
            split: split.to_string(),
            scores: S::compute(model, ds)?,
            params: model.n_params(),
            latency_us: if latency_calls == 0 { Latency::UNMEASURED } else { model.time_latency(latency_calls, latency_calls / 5) },
            training: None,
        })
    }

    /// `report.json`, `report.md` and the kind's pictures into `dir`.
    pub fn write(&self, dir: &Path, class_names: &[String]) -> Result<()> {
        io::write_json_atomic(&dir.join("report.json"), self)?;
        io::write_atomic(&dir.join("report.md"), S::markdown(self).as_bytes())?;
        S::draw(self, dir, class_names)
    }

    /// One line for the terminal: the headline scores, parameters and latency.
    pub fn summary_line(&self) -> String {
        format!("{}, {} params, latency median {:.1} µs", self.scores.headline(), self.params, self.latency_us.median)
    }
}

impl<S: Scores> CvReport<S> {
    /// Aggregates finished folds (each with its report) into the CV report.
    pub fn aggregate(model: &str, data: &str, folds: Vec<Evaluation<S>>, class_names: &[String], grouped: bool) -> Self {
        CvReport {
            model: model.to_string(),
            data: data.to_string(),
            summary: S::summarise(&folds, class_names),
            params: folds.first().map(|r| r.params).unwrap_or(0),
            latency_us: Latency::median_of(folds.iter().map(|r| r.latency_us)),
            folds,
            grouped,
        }
    }

    /// Writes `report.json`, `report.md` and the plots into `dir` (each atomically).
    pub fn write(&self, dir: &Path) -> Result<()> {
        io::write_json_atomic(&dir.join("report.json"), self)?;
        io::write_atomic(&dir.join("report.md"), S::cv_markdown(self).as_bytes())?;
        S::cv_draw(self, dir)
    }

    /// One line for the terminal: the headline summary, parameters and latency.
    pub fn summary_line(&self) -> String {
        format!("{}-fold CV: {}, {} params", self.folds.len(), S::cv_headline(&self.summary), self.params)
    }
}

/// An evaluation of whichever kind the model predicts. Serialises as the inner report.
#[derive(Debug, Clone, Serialize)]
#[serde(untagged)]
pub enum AnyEvaluation {
    /// A classifier's.
    Classes(Evaluation<ClassificationMetrics>),
    /// A regressor's.
    Values(Evaluation<RegressionScores>),
    /// A multi-label model's.
    Labels(Evaluation<MultiLabelMetrics>),
}

/// A cross-validation of whichever kind the data has. Serialises as the inner report.
#[derive(Debug, Clone, Serialize)]
#[serde(untagged)]
pub enum AnyCv {
    /// A classifier's.
    Classes(CvReport<ClassificationMetrics>),
    /// A regressor's.
    Values(CvReport<RegressionScores>),
    /// A multi-label model's.
    Labels(CvReport<MultiLabelMetrics>),
}

/// Runs `$body` with `$e` bound to the inner report of an [`AnyEvaluation`] or [`AnyCv`].
macro_rules! each_kind {
    ($value:expr, $e:ident => $body:expr) => {
        match $value {
            Self::Classes($e) => $body,
            Self::Values($e) => $body,
            Self::Labels($e) => $body,
        }
    };
}

impl AnyEvaluation {
    /// Writes `report.json`, `report.md` and the plots into `dir` (each atomically).
    pub fn write(&self, dir: &Path, class_names: &[String]) -> Result<()> {
        each_kind!(self, e => e.write(dir, class_names))
    }
    /// One line for the terminal.
    pub fn summary_line(&self) -> String {
        each_kind!(self, e => e.summary_line())
    }
    /// Attaches the training summary.
    pub fn set_training(&mut self, t: TrainingSummary) {
        each_kind!(self, e => e.training = Some(t))
    }
    /// Replaces the data spec the report names.
    pub fn set_data(&mut self, data: &str) {
        each_kind!(self, e => e.data = data.to_string())
    }
}

impl AnyCv {
    /// Writes `report.json`, `report.md` and the plots into `dir` (each atomically).
    pub fn write(&self, dir: &Path) -> Result<()> {
        each_kind!(self, cv => cv.write(dir))
    }
    /// One line for the terminal.
    pub fn summary_line(&self) -> String {
        each_kind!(self, cv => cv.summary_line())
    }
}

/// The kind of target `model` predicts.
pub fn model_task(model: &dyn Scorable) -> TaskKind {
    model.target_kind()
}

/// Scores `model` on `ds` with the metrics of the kind it predicts.
pub fn evaluate(model: &dyn Scorable, ds: &Dataset, split: &str, latency_calls: usize) -> Result<AnyEvaluation> {
    Ok(match model_task(model) {
        TaskKind::Classification => ClassificationMetrics::wrap(Evaluation::of(model, ds, split, latency_calls)?),
        TaskKind::Regression => RegressionScores::wrap(Evaluation::of(model, ds, split, latency_calls)?),
        TaskKind::MultiLabel => MultiLabelMetrics::wrap(Evaluation::of(model, ds, split, latency_calls)?),
    })
}

fn fold_training(r: &Option<TrainingSummary>) -> (usize, usize, f64) {
    r.as_ref().map_or((0, 0, 0.0), |t| (t.epochs_run, t.best_epoch, t.train_s))
}

fn grouped_word(grouped: bool) -> &'static str {
    if grouped {
        "grouped "
    } else {
        ""
    }
}

// ---- Classes ----

/// `cv`'s summary of a classifier.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ClassesCv {
    /// Mean accuracy over the folds.
    pub mean_accuracy: f64,
    /// Its SD.
    pub sd_accuracy: f64,
    /// Mean Acc_min over the folds.
    pub mean_acc_min: f64,
    /// Its SD.
    pub sd_acc_min: f64,
    /// Mean macro F1 over the folds.
    pub mean_macro_f1: f64,
    /// Confusion summed over the folds' test sets.
    pub confusion: Vec<Vec<usize>>,
    /// Class names, in confusion order.
    pub class_names: Vec<String>,
}

impl Scores for ClassificationMetrics {
    type Cv = ClassesCv;

    fn compute(model: &dyn Scorable, ds: &Dataset) -> Result<Self> {
        Ok(model.score_classes(ds)?)
    }

    fn headline(&self) -> String {
        format!("accuracy {:.4}, Acc_min {:.4} ({})", self.accuracy, self.acc_min, self.acc_min_class)
    }

    fn markdown(r: &Evaluation<Self>) -> String {
        let m = &r.scores;
        let mut s = format!(
            "# {} on `{}` ({} split)\n\n| metric | value |\n|---|---|\n| accuracy | {:.4} |\n| Acc_min | {:.4} ({}) |\n| macro-F1 | {:.4} |\n| samples | {} |\n| parameters | {} |\n| latency (1 sample, µs) | median {:.1}, p99 {:.1} |\n",
            r.model, r.data, r.split, m.accuracy, m.acc_min, m.acc_min_class, m.macro_f1, m.n_samples, r.params, r.latency_us.median, r.latency_us.p99
        );
        if let Some(t) = &r.training {
            s += &format!(
                "| training | {} epochs (best {}), {:.1} s, {:.0} samples/s, {} engine |\n",
                t.epochs_run, t.best_epoch, t.train_s, t.samples_per_s, t.engine
            );
            if let Some(f) = &t.front_end {
                s += &format!("| front-end | {} |\n", f.describe());
            }
        }
        s += "\n## Per class\n\n| class | accuracy | precision | F1 | support |\n|---|---|---|---|---|\n";
        for c in &m.per_class {
            s += &format!("| {} | {:.4} | {:.4} | {:.4} | {} |\n", c.class, c.accuracy, c.precision, c.f1, c.support);
        }
        if m.confusion.len() > plot::MAX_CONFUSION_CLASSES {
            s += &format!(
                "\n## Confusion matrix\n\n{} classes: the matrix is in report.json (`confusion`); it is tabled and drawn up to {} classes.\n",
                m.confusion.len(),
                plot::MAX_CONFUSION_CLASSES
            );
            return s;
        }
        s += "\n## Confusion matrix (rows: true, columns: predicted; counts, row %)\n\n";
        s += &format!(
            "| | {} |\n|---|{}\n",
            m.per_class.iter().map(|c| c.class.as_str()).collect::<Vec<_>>().join(" | "),
            "---|".repeat(m.per_class.len())
        );
        for (i, row) in m.confusion.iter().enumerate() {
            let cells: Vec<String> = row.iter().zip(&m.confusion_pct[i]).map(|(n, p)| format!("{n} ({p:.0}%)")).collect();
            s += &format!("| **{}** | {} |\n", m.per_class[i].class, cells.join(" | "));
        }
        s += "\n![confusion matrix](confusion.png)\n";
        s
    }

    fn draw(r: &Evaluation<Self>, dir: &Path, class_names: &[String]) -> Result<()> {
        let title = format!("{} on {} ({})", r.model, r.data, r.split);
        Ok(plot::confusion_png(&dir.join("confusion.png"), &r.scores.confusion, class_names, &title)?)
    }

    fn summarise(folds: &[Evaluation<Self>], class_names: &[String]) -> ClassesCv {
        let col = |f: fn(&ClassificationMetrics) -> f64| mean_sd(&folds.iter().map(|r| f(&r.scores)).collect::<Vec<_>>());
        let ((mean_accuracy, sd_accuracy), (mean_acc_min, sd_acc_min)) = (col(|m| m.accuracy), col(|m| m.acc_min));
        let n = class_names.len();
        let mut confusion = vec![vec![0; n]; n];
        for r in folds {
            for (a, row) in r.scores.confusion.iter().enumerate() {
                for (b, v) in row.iter().enumerate() {
                    confusion[a][b] += v;
                }
            }
        }
        ClassesCv {
            mean_accuracy,
            sd_accuracy,
            mean_acc_min,
            sd_acc_min,
            mean_macro_f1: col(|m| m.macro_f1).0,
            confusion,
            class_names: class_names.to_vec(),
        }
    }

    fn cv_headline(cv: &ClassesCv) -> String {
        format!("accuracy {:.2} ± {:.2} %, Acc_min {:.2} %", 100.0 * cv.mean_accuracy, 100.0 * cv.sd_accuracy, 100.0 * cv.mean_acc_min)
    }

    fn cv_markdown(cv: &CvReport<Self>) -> String {
        let c = &cv.summary;
        let mut s = format!(
            "# {} {}-fold {}cross-validation on `{}`\n\n**accuracy {:.2} ± {:.2} %**, Acc_min {:.2} ± {:.2} %, macro-F1 {:.4}, {} parameters, latency median {:.1} µs (p99 {:.1} µs)\n\n| fold | accuracy | Acc_min (class) | macro-F1 | test samples | epochs (best) | train s |\n|---|---|---|---|---|---|---|\n",
            cv.model,
            cv.folds.len(),
            grouped_word(cv.grouped),
            cv.data,
            100.0 * c.mean_accuracy,
            100.0 * c.sd_accuracy,
            100.0 * c.mean_acc_min,
            100.0 * c.sd_acc_min,
            c.mean_macro_f1,
            cv.params,
            cv.latency_us.median,
            cv.latency_us.p99
        );
        for (i, r) in cv.folds.iter().enumerate() {
            let (epochs, best, train_s) = fold_training(&r.training);
            let m = &r.scores;
            s += &format!(
                "| {} | {:.4} | {:.4} ({}) | {:.4} | {} | {epochs} ({best}) | {train_s:.0} |\n",
                i + 1,
                m.accuracy,
                m.acc_min,
                m.acc_min_class,
                m.macro_f1,
                m.n_samples
            );
        }
        if c.confusion.len() <= plot::MAX_CONFUSION_CLASSES {
            s += "\n![summed confusion matrix](confusion.png)\n";
        }
        s
    }

    fn cv_draw(cv: &CvReport<Self>, dir: &Path) -> Result<()> {
        let title = format!("{} {}-fold CV on {}", cv.model, cv.folds.len(), cv.data);
        Ok(plot::confusion_png(&dir.join("confusion.png"), &cv.summary.confusion, &cv.summary.class_names, &title)?)
    }

    fn wrap(e: Evaluation<Self>) -> AnyEvaluation {
        AnyEvaluation::Classes(e)
    }
    fn wrap_cv(cv: CvReport<Self>) -> AnyCv {
        AnyCv::Classes(cv)
    }
}

// ---- Real-valued targets (stiffness k, Covid3Month) ----

/// A regressor's scores: `mae`, `mape` (%), `rmse` are part of the CLI contract.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RegressionScores {
    /// MAE, MAPE, RMSE over the test set.
    #[serde(flatten)]
    pub metrics: RegressionMetrics,
    /// Per group of the test data (the gripper's object shape: thesis table 5.2), when it has
    /// more than one.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub per_group: Vec<GroupScore>,
    /// (true, predicted) per test sample, in the target's units.
    pub predictions: Vec<(f64, f64)>,
}

/// One group's regression scores.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct GroupScore {
    /// The group's name.
    pub group: String,
    /// Its scores.
    #[serde(flatten)]
    pub metrics: RegressionMetrics,
}

/// `cv`'s summary of a regressor: means and SDs over folds, and the figures pooled over the
/// folds' test sets (each sample is tested once).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ValuesCv {
    /// Mean MAE over the folds.
    pub mean_mae: f64,
    /// Its SD.
    pub sd_mae: f64,
    /// Mean MAPE over the folds, %.
    pub mean_mape: f64,
    /// Its SD.
    pub sd_mape: f64,
    /// Mean RMSE over the folds.
    pub mean_rmse: f64,
    /// Its SD.
    pub sd_rmse: f64,
    /// MAE pooled over the folds' test sets.
    pub mae: f64,
    /// MAPE pooled over the folds' test sets, %.
    pub mape: f64,
    /// RMSE pooled over the folds' test sets.
    pub rmse: f64,
}

impl Scores for RegressionScores {
    type Cv = ValuesCv;

    fn compute(model: &dyn Scorable, ds: &Dataset) -> Result<Self> {
        let (metrics, predictions) = model.score_values(ds)?;
        let mut names: Vec<&String> = ds.samples.iter().filter_map(|s| s.group.as_ref()).collect();
        names.sort();
        names.dedup();
        let per_group = if names.len() > 1 {
            names
                .iter()
                .map(|&g| {
                    let pairs: Vec<(f64, f64)> =
                        ds.samples.iter().zip(&predictions).filter(|(s, _)| s.group.as_ref() == Some(g)).map(|(_, &tp)| tp).collect();
                    GroupScore { group: g.clone(), metrics: metrics::regression(&pairs) }
                })
                .collect()
        } else {
            Vec::new()
        };
        Ok(RegressionScores { metrics, per_group, predictions })
    }

    fn headline(&self) -> String {
        let m = &self.metrics;
        format!("MAE {:.4}, MAPE {:.2} %, RMSE {:.4}", m.mae, m.mape, m.rmse)
    }

    fn markdown(r: &Evaluation<Self>) -> String {
        let m = &r.scores.metrics;
        let mut md = format!(
            "# {} on `{}` ({})\n\n**MAE {:.4}, MAPE {:.2} %, RMSE {:.4}** over {} samples; {} parameters, latency median {:.1} µs (p99 {:.1} µs)\n\n",
            r.model, r.data, r.split, m.mae, m.mape, m.rmse, m.n_samples, r.params, r.latency_us.median, r.latency_us.p99
        );
        if let Some(t) = &r.training {
            md += &format!(
                "Trained {} epochs (best {}), {:.0} samples/s, {:.1} s, {} engine.\n\n",
                t.epochs_run, t.best_epoch, t.samples_per_s, t.train_s, t.engine
            );
        }
        if !r.scores.per_group.is_empty() {
            md += "| group | MAE | MAPE % | RMSE | samples |\n|---|---|---|---|---|\n";
            for g in &r.scores.per_group {
                md += &format!("| {} | {:.4} | {:.2} | {:.4} | {} |\n", g.group, g.metrics.mae, g.metrics.mape, g.metrics.rmse, g.metrics.n_samples);
            }
            md += "\n";
        }
        md += "![predicted vs true](predicted.png)\n";
        md
    }

    fn draw(r: &Evaluation<Self>, dir: &Path, _: &[String]) -> Result<()> {
        let title = format!("{} on {} ({})", r.model, r.data, r.split);
        Ok(plot::predicted_vs_true_png(&dir.join("predicted.png"), &title, "", &r.scores.predictions)?)
    }

    /// Grouped when the data has at least K groups; otherwise over samples (e.g. gripper
    /// episodes, whose group is the object shape: shape generalisation is its own experiment).
    fn grouped(ds: &Dataset, k: usize) -> bool {
        let distinct: std::collections::BTreeSet<&String> = ds.samples.iter().filter_map(|s| s.group.as_ref()).collect();
        distinct.len() >= k
    }

    fn summarise(folds: &[Evaluation<Self>], _: &[String]) -> ValuesCv {
        let col = |f: fn(&RegressionMetrics) -> f64| mean_sd(&folds.iter().map(|r| f(&r.scores.metrics)).collect::<Vec<_>>());
        let ((mean_mae, sd_mae), (mean_mape, sd_mape), (mean_rmse, sd_rmse)) = (col(|m| m.mae), col(|m| m.mape), col(|m| m.rmse));
        let all = metrics::regression(&pooled(folds));
        ValuesCv { mean_mae, sd_mae, mean_mape, sd_mape, mean_rmse, sd_rmse, mae: all.mae, mape: all.mape, rmse: all.rmse }
    }

    fn cv_headline(cv: &ValuesCv) -> String {
        format!("MAE {:.4} ± {:.4}, MAPE {:.2} ± {:.2} %, RMSE {:.4}", cv.mean_mae, cv.sd_mae, cv.mean_mape, cv.sd_mape, cv.mean_rmse)
    }

    fn cv_markdown(cv: &CvReport<Self>) -> String {
        let c = &cv.summary;
        let mut md = format!(
            "# {} {}-fold {}cross-validation on `{}`\n\n**MAE {:.4} ± {:.4}, MAPE {:.2} ± {:.2} %, RMSE {:.4} ± {:.4}** (mean ± SD over folds); {} parameters\n\n| fold | MAE | MAPE % | RMSE | test samples | epochs (best) | train s |\n|---|---|---|---|---|---|---|\n",
            cv.model,
            cv.folds.len(),
            grouped_word(cv.grouped),
            cv.data,
            c.mean_mae,
            c.sd_mae,
            c.mean_mape,
            c.sd_mape,
            c.mean_rmse,
            c.sd_rmse,
            cv.params
        );
        for (i, r) in cv.folds.iter().enumerate() {
            let (epochs, best, train_s) = fold_training(&r.training);
            let m = &r.scores.metrics;
            md += &format!("| {} | {:.4} | {:.2} | {:.4} | {} | {epochs} ({best}) | {train_s:.0} |\n", i + 1, m.mae, m.mape, m.rmse, m.n_samples);
        }
        md += "\n![predicted vs true, all folds](predicted.png)\n";
        md
    }

    fn cv_draw(cv: &CvReport<Self>, dir: &Path) -> Result<()> {
        let title = format!("{} {}-fold CV on {}", cv.model, cv.folds.len(), cv.data);
        Ok(plot::predicted_vs_true_png(&dir.join("predicted.png"), &title, "", &pooled(&cv.folds))?)
    }

    fn wrap(e: Evaluation<Self>) -> AnyEvaluation {
        AnyEvaluation::Values(e)
    }
    fn wrap_cv(cv: CvReport<Self>) -> AnyCv {
        AnyCv::Values(cv)
    }
}

/// Every fold's (true, predicted) pairs.
fn pooled(folds: &[Evaluation<RegressionScores>]) -> Vec<(f64, f64)> {
    folds.iter().flat_map(|r| r.scores.predictions.iter().copied()).collect()
}

// ---- Label sets (multi-label tasks) ----

/// `cv`'s summary of a multi-label model.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LabelsCv {
    /// Mean AUC-ROC over the folds.
    pub mean_auc: f64,
    /// Its SD.
    pub sd_auc: f64,
    /// Mean subset accuracy over the folds.
    pub mean_subset_accuracy: f64,
    /// Its SD.
    pub sd_subset_accuracy: f64,
    /// Mean micro F1 over the folds.
    pub mean_micro_f1: f64,
}

impl Scores for MultiLabelMetrics {
    type Cv = LabelsCv;

    fn compute(model: &dyn Scorable, ds: &Dataset) -> Result<Self> {
        Ok(model.score_labels(ds)?)
    }

    fn headline(&self) -> String {
        format!("AUC-ROC {:.4}, subset accuracy {:.4}, micro-F1 {:.4}", self.auc, self.subset_accuracy, self.micro_f1)
    }

    fn markdown(r: &Evaluation<Self>) -> String {
        let m = &r.scores;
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

    fn draw(_: &Evaluation<Self>, _: &Path, _: &[String]) -> Result<()> {
        Ok(())
    }

    fn summarise(folds: &[Evaluation<Self>], _: &[String]) -> LabelsCv {
        let col = |f: fn(&MultiLabelMetrics) -> f64| mean_sd(&folds.iter().map(|r| f(&r.scores)).collect::<Vec<_>>());
        let ((mean_auc, sd_auc), (mean_subset_accuracy, sd_subset_accuracy)) = (col(|m| m.auc), col(|m| m.subset_accuracy));
        LabelsCv { mean_auc, sd_auc, mean_subset_accuracy, sd_subset_accuracy, mean_micro_f1: col(|m| m.micro_f1).0 }
    }

    fn cv_headline(cv: &LabelsCv) -> String {
        format!("AUC-ROC {:.4} ± {:.4}, subset accuracy {:.4} ± {:.4}", cv.mean_auc, cv.sd_auc, cv.mean_subset_accuracy, cv.sd_subset_accuracy)
    }

    fn cv_markdown(cv: &CvReport<Self>) -> String {
        let c = &cv.summary;
        let mut md = format!(
            "# {} {}-fold {}cross-validation on `{}` (multi-label, iterative stratification)\n\n**AUC-ROC {:.4} ± {:.4}**, subset accuracy {:.4} ± {:.4}, micro-F1 {:.4}; {} parameters\n\n| fold | AUC-ROC | subset accuracy | micro-F1 | test samples |\n|---|---|---|---|---|\n",
            cv.model,
            cv.folds.len(),
            grouped_word(cv.grouped),
            cv.data,
            c.mean_auc,
            c.sd_auc,
            c.mean_subset_accuracy,
            c.sd_subset_accuracy,
            c.mean_micro_f1,
            cv.params
        );
        for (i, r) in cv.folds.iter().enumerate() {
            let m = &r.scores;
            md += &format!("| {} | {:.4} | {:.4} | {:.4} | {} |\n", i + 1, m.auc, m.subset_accuracy, m.micro_f1, m.n_samples);
        }
        md
    }

    fn cv_draw(_: &CvReport<Self>, _: &Path) -> Result<()> {
        Ok(())
    }

    fn wrap(e: Evaluation<Self>) -> AnyEvaluation {
        AnyEvaluation::Labels(e)
    }
    fn wrap_cv(cv: CvReport<Self>) -> AnyCv {
        AnyCv::Labels(cv)
    }
}
