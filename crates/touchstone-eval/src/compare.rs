//! `touchstone compare`: every method on the same split(s) with the same seed, one table
//! (thesis tables 6.1, 6.2, 6.4) and the accuracy-vs-latency / accuracy-vs-parameters plots.

use crate::methods::{self, Method};
use crate::plot;
use crate::protocol::{kfold, train_test};
use anyhow::{bail, Result};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::time::Instant;
use touchstone_data::learn::Predict;
use touchstone_data::metrics;
use touchstone_data::timing::{time_within, Latency};
use touchstone_data::{io, Dataset, Signal, TaskKind};

/// What `compare` runs (`touchstone compare`'s flags).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, clap::Args)]
pub struct CompareOptions {
    /// Data spec FORMAT:PATH[?key=value&...]
    #[arg(long)]
    pub data: String,
    /// Registered method names (see [`crate::methods`]), comma-separated on the command line.
    #[arg(long, value_delimiter = ',', required = true, help = crate::methods::methods_help())]
    pub methods: Vec<String>,
    /// Grouped stratified K-fold CV instead of one train/test split.
    #[arg(long)]
    pub folds: Option<usize>,
    /// The seed of the splits and of every method.
    #[arg(long, default_value_t = CompareOptions::default().seed)]
    pub seed: u64,
    /// Feed the classical methods the raw recordings (as aeon and the published UCR/UEA
    /// figures) instead of per-channel standardised ones.
    #[arg(long)]
    pub raw: bool,
    /// Epochs of the deep methods (default: chosen from the data, as `train`).
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
}

impl Default for CompareOptions {
    fn default() -> Self {
        CompareOptions { data: String::new(), methods: Vec::new(), folds: None, seed: 42, raw: false, epochs: None, out: PathBuf::new() }
    }
}

type LatencyUs = Latency;

/// One split's scores of a classifier.
#[derive(Debug, Serialize)]
pub struct FoldResult {
    accuracy: f64,
    acc_min: f64,
    acc_min_class: String,
    train_s: f64,
}

/// One classifier's row: means over the splits, and each split.
#[derive(Debug, Serialize)]
pub struct MethodResult {
    name: String,
    accuracy: f64,
    accuracy_sd: f64,
    acc_min: f64,
    acc_min_class: String,
    macro_f1: f64,
    params: usize,
    latency_us: LatencyUs,
    train_s: f64,
    folds: Vec<FoldResult>,
}

/// `report.json` of `compare` on class labels.
#[derive(Debug, Serialize)]
pub struct ClassesComparison {
    data: String,
    split: String,
    seed: u64,
    /// `standardised` (per channel, training-split statistics) or `raw` for the classical methods.
    classical_inputs: &'static str,
    methods: Vec<MethodResult>,
}

/// Single-sample latency: as many calls as fit in about 2 s (at least 20, at most 1000).
fn latency(model: &dyn Predict, sample: &Signal) -> Result<LatencyUs> {
    let one = std::slice::from_ref(sample);
    Ok(time_within(2.0, 20, 1000, || model.predict(one).map(drop))?)
}

/// The train/test splits of a comparison: K folds, or the data's own split / a 20 % hold-out.
fn splits(ds: &Dataset, folds: Option<usize>, seed: u64) -> Result<(Vec<(Dataset, Dataset)>, String)> {
    Ok(match folds {
        Some(k) => (
            kfold(ds, k, seed)?.into_iter().map(|f| (ds.subset(&f.train), ds.subset(&f.test))).collect(),
            if ds.samples.iter().any(|s| s.group.is_some()) { format!("grouped-{k}-fold") } else { format!("{k}-fold") },
        ),
        None => {
            let (tr, te, s) = train_test(ds, 0.2, seed)?;
            (vec![(tr, te)], s)
        }
    })
}

/// One split's scores of a regressor.
#[derive(Debug, Serialize)]
pub struct RegressionFold {
    mae: f64,
    mape: f64,
    rmse: f64,
    train_s: f64,
}

/// One regressor's row: means over the splits, and each split.
#[derive(Debug, Serialize)]
pub struct RegressionMethod {
    name: String,
    mae: f64,
    mape: f64,
    rmse: f64,
    rmse_sd: f64,
    params: usize,
    latency_us: LatencyUs,
    train_s: f64,
    folds: Vec<RegressionFold>,
}

/// `report.json` of `compare` on a real-valued target.
#[derive(Debug, Serialize)]
pub struct RegressionComparison {
    data: String,
    split: String,
    seed: u64,
    /// Always `regression`.
    task: &'static str,
    classical_inputs: &'static str,
    methods: Vec<RegressionMethod>,
}

/// `report.json` of `compare`: one row per method, of the kind the data's target is.
#[derive(Debug, Serialize)]
#[serde(untagged)]
pub enum CompareReport {
    /// Class labels: accuracy, Acc_min, macro-F1.
    Classes(ClassesComparison),
    /// A real target: MAE, MAPE, RMSE.
    Values(RegressionComparison),
}

/// `compare` on a real-valued target: MAE, MAPE, RMSE per method (means over the splits).
fn run_regression(ds: &Dataset, o: &CompareOptions, methods: &[&Method]) -> Result<RegressionComparison> {
    let (data, folds, seed, raw, out) = (o.data.as_str(), o.folds, o.seed, o.raw, o.out.as_path());
    let (splits, split_name) = splits(ds, folds, seed)?;
    let mut results = Vec::new();
    for m in methods {
        let name = m.name;
        let (mut fold_results, mut params, mut lat) = (Vec::new(), 0, LatencyUs { median: f64::NAN, p99: f64::NAN });
        for (fi, (train, test)) in splits.iter().enumerate() {
            touchstone_data::note!("compare: {name}, split {}/{} ({} train, {} test)", fi + 1, splits.len(), train.len(), test.len());
            let t0 = Instant::now();
            let model = m.fit_values(train, data, seed, raw, o.epochs)?;
            let train_s = t0.elapsed().as_secs_f64();
            let signals: Vec<Signal> = test.samples.iter().map(|s| s.signal.clone()).collect();
            let pairs: Vec<(f64, f64)> = test.real_targets()?.into_iter().zip(model.predict_values(&signals)?).collect();
            let m = metrics::regression(&pairs);
            if fi == 0 {
                params = model.n_params();
                let one = std::slice::from_ref(&signals[0]);
                lat = time_within(2.0, 20, 1000, || model.predict_values(one).map(drop))?;
            }
            touchstone_data::note!("compare: {name}: RMSE {:.4}, MAE {:.4}, MAPE {:.2} %, {train_s:.1} s", m.rmse, m.mae, m.mape);
            fold_results.push(RegressionFold { mae: m.mae, mape: m.mape, rmse: m.rmse, train_s });
        }
        let mean = |f: &dyn Fn(&RegressionFold) -> f64| fold_results.iter().map(f).sum::<f64>() / fold_results.len() as f64;
        let (_, rmse_sd) = metrics::mean_sd(&fold_results.iter().map(|f| f.rmse).collect::<Vec<_>>());
        results.push(RegressionMethod {
            name: name.to_string(),
            mae: mean(&|f| f.mae),
            mape: mean(&|f| f.mape),
            rmse: mean(&|f| f.rmse),
            rmse_sd,
            params,
            latency_us: lat,
            train_s: mean(&|f| f.train_s),
            folds: fold_results,
        });
    }
    let classical_inputs = if raw { "raw" } else { "standardised" };
    let report =
        RegressionComparison { data: data.to_string(), split: split_name.clone(), seed, task: "regression", classical_inputs, methods: results };
    io::write_json_atomic(&out.join("report.json"), &report)?;
    let mut md = format!(
        "# Method comparison on `{data}` (regression, {split_name}, seed {seed}; classical methods on {classical_inputs} inputs)\n\n| method | RMSE | MAE | MAPE % | params | latency median / p99 µs | train s |\n|---|---|---|---|---|---|---|\n"
    );
    for r in &report.methods {
        md += &format!(
            "| {} | {:.4} ± {:.4} | {:.4} | {:.2} | {} | {:.0} / {:.0} | {:.1} |\n",
            r.name, r.rmse, r.rmse_sd, r.mae, r.mape, r.params, r.latency_us.median, r.latency_us.p99, r.train_s
        );
    }
    md += "\nLatency: one sample per call, one CPU thread.\n";
    io::write_atomic(&out.join("report.md"), md.as_bytes())?;
    Ok(report)
}

/// `compare`: every method on the same split(s) with the same seed → `out/report.json` (the
/// contract's `methods` rows), `report.md` and, for classes, the accuracy-vs-latency and
/// accuracy-vs-parameters plots. Returns the report; its Markdown is in `out/report.md`.
pub fn run(o: &CompareOptions) -> Result<CompareReport> {
    let (data, folds, seed, raw, out) = (o.data.as_str(), o.folds, o.seed, o.raw, o.out.as_path());
    crate::protocol::refuse_out_over_input(out, data)?;
    let ds = touchstone_data::load(data)?;
    let _lock = crate::protocol::lock_out(out)?;
    if let Some(st) = ds.streams.first() {
        bail!(
            "{data}: the `{}` modality has its own rate; compare's methods read one clock per sample: load the data resampled, or use `cv --model fusion-*`",
            st.name
        );
    }
    // `a, b` on the command line: names trimmed, empty ones dropped.
    let names: Vec<&str> = o.methods.iter().map(|n| n.trim()).filter(|n| !n.is_empty()).collect();
    if names.is_empty() {
        bail!("--methods: name at least one method: {}", methods::names(|m| m.learns(ds.task)).join(", "));
    }
    let regression = ds.task == TaskKind::Regression;
    let mut chosen = Vec::with_capacity(names.len());
    for &n in &names {
        let m = methods::lookup(n).map_err(|e| anyhow::anyhow!("--methods: {e}"))?;
        if !m.learns(ds.task) {
            bail!(
                "--methods: unknown method `{n}`{}: expected one of {}",
                if regression { " for a real-valued target" } else { "" },
                methods::names(|m| m.learns(ds.task)).join(", ")
            );
        }
        // A method behind a front-end (`cnn-spectrogram`) needs windows of at least one frame:
        // said now, not after the other methods have trained.
        if let Some(f) =
            touchstone_models::ModelName::parse(n).ok().and_then(|model| model.default_features()).map(|f| f.at_rate(ds.rate_hz)).transpose()?
        {
            if let Some((i, s)) = ds.samples.iter().enumerate().find(|(_, s)| f.out_steps(s.signal.len()) == 0) {
                bail!(
                    "--methods {n}: sample {i} of {data} has {} time steps, fewer than its spectrogram's frame of {}",
                    s.signal.len(),
                    f.spectrogram().window
                );
            }
        }
        chosen.push(m);
    }
    if regression {
        return run_regression(&ds, o, &chosen).map(CompareReport::Values);
    }
    ds.require_classification()?;
    let (splits, split_name) = splits(&ds, folds, seed)?;
    let mut results = Vec::new();
    for m in &chosen {
        let name = m.name;
        let mut fold_results = Vec::new();
        let mut params = 0;
        let mut lat = LatencyUs { median: f64::NAN, p99: f64::NAN };
        let mut f1 = Vec::new();
        for (fi, (train, test)) in splits.iter().enumerate() {
            touchstone_data::note!("compare: {name}, split {}/{} ({} train, {} test)", fi + 1, splits.len(), train.len(), test.len());
            let t0 = Instant::now();
            let model = m.fit_classes(train, data, seed, raw, o.epochs)?;
            let train_s = t0.elapsed().as_secs_f64();
            let signals: Vec<Signal> = test.samples.iter().map(|s| s.signal.clone()).collect();
            let pred = model.predict(&signals)?;
            let m = metrics::classification(&test.labels()?, &pred, &ds.class_names);
            if fi == 0 {
                params = model.n_params();
                lat = latency(model.as_ref(), &signals[0])?;
            }
            touchstone_data::note!("compare: {name}: accuracy {:.4}, Acc_min {:.4} ({}), {:.1} s", m.accuracy, m.acc_min, m.acc_min_class, train_s);
            f1.push(m.macro_f1);
            fold_results.push(FoldResult { accuracy: m.accuracy, acc_min: m.acc_min, acc_min_class: m.acc_min_class, train_s });
        }
        let accs: Vec<f64> = fold_results.iter().map(|f| f.accuracy).collect();
        let (mean, sd) = metrics::mean_sd(&accs);
        let worst = fold_results.iter().min_by(|a, b| a.acc_min.total_cmp(&b.acc_min)).unwrap();
        results.push(MethodResult {
            name: name.to_string(),
            accuracy: mean,
            accuracy_sd: sd,
            acc_min: fold_results.iter().map(|f| f.acc_min).sum::<f64>() / fold_results.len() as f64,
            acc_min_class: worst.acc_min_class.clone(),
            macro_f1: f1.iter().sum::<f64>() / f1.len() as f64,
            params,
            latency_us: lat,
            train_s: fold_results.iter().map(|f| f.train_s).sum::<f64>() / fold_results.len() as f64,
            folds: fold_results,
        });
    }
    let classical_inputs = if raw { "raw" } else { "standardised" };
    let report = ClassesComparison { data: data.to_string(), split: split_name.clone(), seed, classical_inputs, methods: results };
    io::write_json_atomic(&out.join("report.json"), &report)?;
    let mut md = format!(
        "# Method comparison on `{data}` ({split_name}, seed {seed}; classical methods on {classical_inputs} inputs)\n\n| method | accuracy | Acc_min (worst class) | macro-F1 | params | latency median / p99 µs | train s |\n|---|---|---|---|---|---|---|\n"
    );
    for r in &report.methods {
        md += &format!(
            "| {} | {:.4} ± {:.4} | {:.4} ({}) | {:.4} | {} | {:.0} / {:.0} | {:.1} |\n",
            r.name, r.accuracy, r.accuracy_sd, r.acc_min, r.acc_min_class, r.macro_f1, r.params, r.latency_us.median, r.latency_us.p99, r.train_s
        );
    }
    md += "\nLatency: one sample per call, one CPU thread; params: learned values (for KNN-DTW, the stored training series).\n\n![accuracy vs latency](accuracy_latency.png)\n![accuracy vs parameters](accuracy_params.png)\n";
    io::write_atomic(&out.join("report.md"), md.as_bytes())?;
    let pts = |x: &dyn Fn(&MethodResult) -> f64| report.methods.iter().map(|r| (r.name.clone(), x(r), r.accuracy)).collect::<Vec<_>>();
    plot::scatter_png(
        &out.join("accuracy_latency.png"),
        "accuracy vs single-sample latency",
        "latency median (µs, log)",
        "accuracy",
        &pts(&|r| r.latency_us.median),
        true,
    )?;
    plot::scatter_png(&out.join("accuracy_params.png"), "accuracy vs parameters", "parameters (log)", "accuracy", &pts(&|r| r.params as f64), true)?;
    Ok(CompareReport::Classes(report))
}
