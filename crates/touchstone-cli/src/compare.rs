//! `touchstone compare`: every method on the same split(s) with the same seed, one table
//! (thesis tables 6.1, 6.2, 6.4) and the accuracy-vs-latency / accuracy-vs-parameters plots.

use anyhow::{bail, Result};
use serde::Serialize;
use std::path::Path;
use std::time::Instant;
use touchstone_classic::dtw::KnnDtw;
use touchstone_classic::minirocket::MiniRocket;
use touchstone_classic::rocket::Rocket;
use touchstone_data::learn::{real_targets, Fit, FitRegressor, Predict, PredictValue, StandardiseFirst};
use touchstone_data::metrics::{self, median_p99};
use touchstone_data::{io, plot, spec, Dataset, Signal, TaskKind};
use touchstone_models::pipeline::{self, FitOptions};
use touchstone_models::{ModelName, TrainConfig};

/// Every method name `compare` knows (the contract's names).
pub const METHODS: &[&str] = &[
    "haptr-light", "haptr-base", "haptr-large", "haptr2-light", "haptr2-base", "haptr2-large", "rocket", "rocket-per-channel",
    "minirocket", "knn-dtw", "1nn-dtw", "knn-dtw-band", "tcn-light", "tcn-base", "tcn-large", "cnn-rnn",
];

/// The methods `compare` runs on a real-valued target.
pub const REGRESSION_METHODS: &[&str] = &["rocket", "rocket-per-channel", "minirocket", "knn-dtw", "1nn-dtw", "knn-dtw-band", "cnn", "cnn-lstm", "cnn-bilstm", "tcn-light", "tcn-base", "tcn-large"];

/// The classical (non-burn) methods.
pub fn is_classic(name: &str) -> bool {
    matches!(name, "rocket" | "rocket-per-channel" | "minirocket" | "knn-dtw" | "1nn-dtw" | "knn-dtw-band")
}

#[derive(Serialize, Clone, Copy)]
struct LatencyUs {
    median: f64,
    p99: f64,
}

#[derive(Serialize)]
struct FoldResult {
    accuracy: f64,
    acc_min: f64,
    acc_min_class: String,
    train_s: f64,
}

#[derive(Serialize)]
struct MethodResult {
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

#[derive(Serialize)]
struct CompareReport {
    data: String,
    split: String,
    seed: u64,
    /// `standardised` (per channel, training-split statistics) or `raw` for the classical methods.
    classical_inputs: &'static str,
    methods: Vec<MethodResult>,
}

/// A classical method named in `--methods`, with its hyper-parameters.
enum Classical {
    Rocket(Rocket),
    MiniRocket(MiniRocket),
    KnnDtw(KnnDtw),
}

/// Boxes a fitted model, standardising its inputs per channel (training-split statistics, as the
/// deep models' pipeline does) unless `raw` (as aeon and the published UCR/UEA figures).
macro_rules! boxed {
    ($method:expr, $fit:ident, $train:expr, $raw:expr) => {
        if $raw {
            Box::new($method.$fit($train)?)
        } else {
            Box::new(StandardiseFirst($method).$fit($train)?)
        }
    };
}

impl Classical {
    fn parse(name: &str, seed: u64) -> Option<Classical> {
        Some(match name {
            "rocket" => Classical::Rocket(Rocket { seed, ..Rocket::default() }),
            "rocket-per-channel" => Classical::Rocket(Rocket { seed, per_channel: true, ..Rocket::default() }),
            "minirocket" => Classical::MiniRocket(MiniRocket { seed, ..MiniRocket::default() }),
            "knn-dtw" => Classical::KnnDtw(KnnDtw::thesis()),
            "1nn-dtw" => Classical::KnnDtw(KnnDtw { k: 1, band: None }),
            // k = 3 within a Sakoe-Chiba band of 10 % of the length.
            "knn-dtw-band" => Classical::KnnDtw(KnnDtw { k: 3, band: Some(0.1) }),
            _ => return None,
        })
    }

    fn fit_classes(self, train: &Dataset, raw: bool) -> Result<Box<dyn Predict + Sync>> {
        Ok(match self {
            Classical::Rocket(m) => boxed!(m, fit, train, raw),
            Classical::MiniRocket(m) => boxed!(m, fit, train, raw),
            Classical::KnnDtw(m) => boxed!(m, fit, train, raw),
        })
    }

    fn fit_values(self, train: &Dataset, raw: bool) -> Result<Box<dyn PredictValue + Sync>> {
        Ok(match self {
            Classical::Rocket(m) => boxed!(m, fit_regressor, train, raw),
            Classical::MiniRocket(m) => boxed!(m, fit_regressor, train, raw),
            Classical::KnnDtw(m) => boxed!(m, fit_regressor, train, raw),
        })
    }
}

/// Fits `name` on `train`; returns the fitted model behind the shared trait.
fn fit(name: &str, train: &Dataset, data_spec: &str, seed: u64, raw: bool) -> Result<Box<dyn Predict + Sync>> {
    match Classical::parse(name, seed) {
        Some(m) => m.fit_classes(train, raw),
        None if ModelName::parse(name).is_ok() => Ok(Box::new(pipeline::fit(train, &deep_options(name, data_spec, seed)?, None)?)),
        None => bail!("unknown method `{name}`: expected one of {}", METHODS.join(", ")),
    }
}

/// Single-sample latency: as many calls as fit in about 2 s (at least 20, at most 1000).
fn latency(model: &dyn Predict, sample: &Signal) -> Result<LatencyUs> {
    let one = std::slice::from_ref(sample);
    time_calls(|| model.predict(one).map(drop))
}

/// Median and p99 of as many calls as fit in about 2 s (at least 20, at most 1000).
fn time_calls(mut call: impl FnMut() -> touchstone_data::Result<()>) -> Result<LatencyUs> {
    let t0 = Instant::now();
    call()?;
    let first = t0.elapsed().as_secs_f64();
    let calls = ((2.0 / first.max(1e-6)) as usize).clamp(20, 1000);
    let mut us = Vec::with_capacity(calls);
    for _ in 0..calls {
        let t = Instant::now();
        call()?;
        us.push(t.elapsed().as_secs_f64() * 1e6);
    }
    let (median, p99) = median_p99(&mut us);
    Ok(LatencyUs { median, p99 })
}

/// The train/test splits of a comparison: K folds, or the data's own split / a 20 % hold-out.
fn splits(ds: &Dataset, folds: Option<usize>, seed: u64) -> Result<(Vec<(Dataset, Dataset)>, String)> {
    Ok(match folds {
        Some(k) => (
            pipeline::kfold(ds, k, seed)?.into_iter().map(|f| (ds.subset(&f.train), ds.subset(&f.test))).collect(),
            if ds.samples.iter().any(|s| s.group.is_some()) { format!("grouped-{k}-fold") } else { format!("{k}-fold") },
        ),
        None => {
            let (tr, te, s) = pipeline::train_test(ds, 0.2, seed)?;
            (vec![(tr, te)], s)
        }
    })
}

/// A regression method behind [`PredictValue`]: the classical ones with ridge regression (ROCKET,
/// MiniROCKET) or the neighbours' mean (KNN-DTW), any burn model with one output.
fn fit_regressor(name: &str, train: &Dataset, data_spec: &str, seed: u64, raw: bool) -> Result<Box<dyn PredictValue + Sync>> {
    match Classical::parse(name, seed) {
        Some(m) => m.fit_values(train, raw),
        None => Ok(Box::new(pipeline::fit(train, &deep_options(name, data_spec, seed)?, None)?)),
    }
}

/// `train`'s defaults (epochs, batch and patience chosen from the data) for a burn model.
fn deep_options(name: &str, data_spec: &str, seed: u64) -> Result<FitOptions> {
    Ok(FitOptions {
        model: ModelName::parse(name)?,
        train: TrainConfig { seed, epochs: 0, batch_size: 0, patience: 0, ..TrainConfig::default() },
        data_spec: data_spec.to_string(),
        show_progress: std::io::IsTerminal::is_terminal(&std::io::stderr()),
        latency_calls: 0,
        dropout: None,
    })
}

#[derive(Serialize)]
struct RegressionFold {
    mae: f64,
    mape: f64,
    rmse: f64,
    train_s: f64,
}

#[derive(Serialize)]
struct RegressionMethod {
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

/// `compare` on a real-valued target: MAE, MAPE, RMSE per method (means over the splits).
fn run_regression(ds: &Dataset, data: &str, names: &[&str], folds: Option<usize>, seed: u64, raw: bool, out: &Path) -> Result<()> {
    let (splits, split_name) = splits(ds, folds, seed)?;
    let mut results = Vec::new();
    for &name in names {
        let (mut fold_results, mut params, mut lat) = (Vec::new(), 0, LatencyUs { median: f64::NAN, p99: f64::NAN });
        for (fi, (train, test)) in splits.iter().enumerate() {
            eprintln!("compare: {name}, split {}/{} ({} train, {} test)", fi + 1, splits.len(), train.len(), test.len());
            let t0 = Instant::now();
            let model = fit_regressor(name, train, data, seed, raw)?;
            let train_s = t0.elapsed().as_secs_f64();
            let signals: Vec<Signal> = test.samples.iter().map(|s| s.signal.clone()).collect();
            let pairs: Vec<(f64, f64)> = real_targets(test)?.into_iter().zip(model.predict_values(&signals)?).collect();
            let m = metrics::regression(&pairs);
            if fi == 0 {
                params = model.n_params();
                let one = std::slice::from_ref(&signals[0]);
                lat = time_calls(|| model.predict_values(one).map(drop))?;
            }
            eprintln!("compare: {name}: RMSE {:.4}, MAE {:.4}, MAPE {:.2} %, {train_s:.1} s", m.rmse, m.mae, m.mape);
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
    let report = serde_json::json!({"data": data, "split": split_name, "seed": seed, "task": "regression", "classical_inputs": classical_inputs, "methods": results});
    io::write_json_atomic(&out.join("report.json"), &report)?;
    let mut md = format!(
        "# Method comparison on `{data}` (regression, {split_name}, seed {seed}; classical methods on {classical_inputs} inputs)\n\n| method | RMSE | MAE | MAPE % | params | latency median / p99 µs | train s |\n|---|---|---|---|---|---|---|\n"
    );
    for r in &results {
        md += &format!(
            "| {} | {:.4} ± {:.4} | {:.4} | {:.2} | {} | {:.0} / {:.0} | {:.1} |\n",
            r.name, r.rmse, r.rmse_sd, r.mae, r.mape, r.params, r.latency_us.median, r.latency_us.p99, r.train_s
        );
    }
    md += "\nLatency: one sample per call, one CPU thread.\n";
    io::write_atomic(&out.join("report.md"), md.as_bytes())?;
    println!("{md}");
    println!("report in {}", out.join("report.json").display());
    Ok(())
}

pub fn run(data: &str, methods: &str, folds: Option<usize>, seed: u64, raw: bool, out: &Path) -> Result<()> {
    let ds = spec::load(data)?;
    if let Some(st) = ds.streams.first() {
        bail!(
            "{data}: the `{}` modality has its own rate; compare's methods read one clock per sample: load the data resampled, or use `cv --model fusion-*`",
            st.name
        );
    }
    let names: Vec<&str> = methods.split(',').map(str::trim).filter(|s| !s.is_empty()).collect();
    let regression = ds.task == TaskKind::Regression;
    for n in &names {
        let known = if regression { REGRESSION_METHODS.contains(n) } else { METHODS.contains(n) };
        if !known {
            let list = if regression { REGRESSION_METHODS } else { METHODS };
            bail!("--methods: unknown method `{n}`{}: expected one of {}", if regression { " for a real-valued target" } else { "" }, list.join(", "));
        }
    }
    if regression {
        return run_regression(&ds, data, &names, folds, seed, raw, out);
    }
    ds.require_classification()?;
    let (splits, split_name) = splits(&ds, folds, seed)?;
    let mut results = Vec::new();
    for name in &names {
        let mut fold_results = Vec::new();
        let mut params = 0;
        let mut lat = LatencyUs { median: f64::NAN, p99: f64::NAN };
        let mut f1 = Vec::new();
        for (fi, (train, test)) in splits.iter().enumerate() {
            eprintln!("compare: {name}, split {}/{} ({} train, {} test)", fi + 1, splits.len(), train.len(), test.len());
            let t0 = Instant::now();
            let model = fit(name, train, data, seed, raw)?;
            let train_s = t0.elapsed().as_secs_f64();
            let signals: Vec<Signal> = test.samples.iter().map(|s| s.signal.clone()).collect();
            let pred = model.predict(&signals)?;
            let m = metrics::classification(&test.labels()?, &pred, &ds.class_names);
            if fi == 0 {
                params = model.n_params();
                lat = latency(model.as_ref(), &signals[0])?;
            }
            eprintln!("compare: {name}: accuracy {:.4}, Acc_min {:.4} ({}), {:.1} s", m.accuracy, m.acc_min, m.acc_min_class, train_s);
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
    let report = CompareReport { data: data.to_string(), split: split_name.clone(), seed, classical_inputs, methods: results };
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
    plot::scatter_png(&out.join("accuracy_latency.png"), "accuracy vs single-sample latency", "latency median (µs, log)", "accuracy", &pts(&|r| r.latency_us.median), true)?;
    plot::scatter_png(&out.join("accuracy_params.png"), "accuracy vs parameters", "parameters (log)", "accuracy", &pts(&|r| r.params as f64), true)?;
    println!("{md}");
    println!("report in {}", out.join("report.json").display());
    Ok(())
}

/// Classical methods in `touchstone bench`: fitted on `train_n` random series of the given shape
/// (the PUTany setting: 3443 × 160 × 6, 8 classes), then timed one query at a time.
pub fn bench_classic(name: &str, t: usize, c: usize, classes: usize, train_n: usize, seed: u64, json_out: Option<&Path>) -> Result<()> {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut normal = || touchstone_data::degrade::standard_normal(&mut rng) as f32;
    let samples: Vec<touchstone_data::Sample> = (0..train_n)
        .map(|i| touchstone_data::Sample {
            signal: Signal::new((0..t * c).map(|_| normal()).collect(), c),
            target: touchstone_data::Target::Class(i % classes),
            group: None,
            partition: None,
            streams: Vec::new(),
        })
        .collect();
    let ds = Dataset {
        name: "random".into(),
        samples,
        channel_names: (0..c).map(|i| format!("ch_{i}")).collect(),
        modalities: vec![],
        class_names: (0..classes).map(|k| k.to_string()).collect(),
        task: touchstone_data::TaskKind::Classification,
        streams: Vec::new(),
    };
    let t0 = Instant::now();
    let model = fit(name, &ds, "random", seed, false)?;
    let fit_s = t0.elapsed().as_secs_f64();
    let mut qrng = rand_chacha::ChaCha8Rng::seed_from_u64(seed + 1);
    let query = Signal::new((0..t * c).map(|_| qrng.random_range(-2.0f32..2.0)).collect(), c);
    let lat = latency(model.as_ref(), &query)?;
    println!(
        "{name} ({train_n} training series of {t}x{c}): fit {fit_s:.2} s, single-query latency median {:.2} ms, p99 {:.2} ms, {} params",
        lat.median / 1e3,
        lat.p99 / 1e3,
        model.n_params()
    );
    if let Some(p) = json_out {
        io::write_json_atomic(p, &serde_json::json!({
            "model": name, "shape": [t, c], "train_series": train_n, "fit_s": fit_s,
            "latency_us": {"median": lat.median, "p99": lat.p99}, "params": model.n_params(),
        }))?;
    }
    Ok(())
}
