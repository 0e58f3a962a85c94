//! `touchstone compare`: every method on the same split(s) with the same seed, one table
//! (thesis tables 6.1, 6.2, 6.4) and the accuracy-vs-latency / accuracy-vs-parameters plots.

use anyhow::{bail, Result};
use serde::Serialize;
use std::path::Path;
use std::time::Instant;
use touchstone_classic::dtw::KnnDtw;
use touchstone_classic::minirocket::MiniRocket;
use touchstone_classic::rocket::Rocket;
use touchstone_data::learn::{Fit, Predict, StandardiseFirst};
use touchstone_data::metrics::{self, median_p99};
use touchstone_data::split::{groups_or_singletons, grouped_stratified_kfold};
use touchstone_data::{io, plot, spec, Dataset, Signal};
use touchstone_models::pipeline::{self, FitOptions};
use touchstone_models::{ModelName, TrainConfig};

/// Every method name `compare` knows (the contract's names).
pub const METHODS: &[&str] = &[
    "haptr-light", "haptr-base", "haptr-large", "haptr2-light", "haptr2-base", "haptr2-large", "rocket", "rocket-per-channel",
    "minirocket", "knn-dtw", "1nn-dtw", "knn-dtw-band", "tcn-light", "tcn-base", "tcn-large", "cnn-rnn",
];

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

/// A classical method behind the shared trait, fitted on per-channel standardised inputs (the
/// deep models' pipeline standardises the same way) unless `raw` (as aeon and the published
/// UCR/UEA figures, which see the recordings as they are).
fn classic<F: Fit>(method: F, train: &Dataset, raw: bool) -> Result<Box<dyn Predict + Sync>>
where
    F::Model: Sync + 'static,
{
    Ok(if raw { Box::new(method.fit(train)?) } else { Box::new(StandardiseFirst(method).fit(train)?) })
}

/// Fits `name` on `train`; returns the fitted model behind the shared trait.
fn fit(name: &str, train: &Dataset, data_spec: &str, seed: u64, raw: bool) -> Result<Box<dyn Predict + Sync>> {
    Ok(match name {
        "rocket" => classic(Rocket { seed, ..Rocket::default() }, train, raw)?,
        "rocket-per-channel" => classic(Rocket { seed, per_channel: true, ..Rocket::default() }, train, raw)?,
        "minirocket" => classic(MiniRocket { seed, ..MiniRocket::default() }, train, raw)?,
        "knn-dtw" => classic(KnnDtw::thesis(), train, raw)?,
        "1nn-dtw" => classic(KnnDtw { k: 1, band: None }, train, raw)?,
        // k = 3 within a Sakoe-Chiba band of 10 % of the length.
        "knn-dtw-band" => classic(KnnDtw { k: 3, band: Some(0.1) }, train, raw)?,
        n if ModelName::parse(n).is_ok() => {
            let opts = FitOptions {
                model: ModelName::parse(n)?,
                // 0 = chosen from the data, exactly as `train` without flags does.
                train: TrainConfig { seed, epochs: 0, batch_size: 0, patience: 0, ..TrainConfig::default() },
                data_spec: data_spec.to_string(),
                show_progress: std::io::IsTerminal::is_terminal(&std::io::stderr()),
                latency_calls: 0,
                dropout: None,
            };
            Box::new(pipeline::fit(train, &opts, None)?)
        }
        n => bail!("unknown method `{n}`: expected one of {}", METHODS.join(", ")),
    })
}

/// Single-sample latency: as many calls as fit in about 2 s (at least 20, at most 1000).
fn latency(model: &dyn Predict, sample: &Signal) -> Result<LatencyUs> {
    let one = std::slice::from_ref(sample);
    let t0 = Instant::now();
    model.predict(one)?;
    let first = t0.elapsed().as_secs_f64();
    let calls = ((2.0 / first.max(1e-6)) as usize).clamp(20, 1000);
    let mut us = Vec::with_capacity(calls);
    for _ in 0..calls {
        let t = Instant::now();
        model.predict(one)?;
        us.push(t.elapsed().as_secs_f64() * 1e6);
    }
    let (median, p99) = median_p99(&mut us);
    Ok(LatencyUs { median, p99 })
}

pub fn run(data: &str, methods: &str, folds: Option<usize>, seed: u64, raw: bool, out: &Path) -> Result<()> {
    let ds = spec::load(data)?;
    ds.require_classification()?;
    let names: Vec<&str> = methods.split(',').map(str::trim).filter(|s| !s.is_empty()).collect();
    for n in &names {
        if !METHODS.contains(n) {
            bail!("--methods: unknown method `{n}`: expected one of {}", METHODS.join(", "));
        }
    }
    let splits: Vec<(Dataset, Dataset)>;
    let split_name;
    match folds {
        Some(k) => {
            let labels = ds.labels()?;
            let groups = groups_or_singletons(&ds.samples.iter().map(|s| s.group.clone()).collect::<Vec<_>>());
            splits = grouped_stratified_kfold(&labels, &groups, k, seed)?.into_iter().map(|f| (ds.subset(&f.train), ds.subset(&f.test))).collect();
            split_name = format!("grouped-{k}-fold");
        }
        None => {
            let (tr, te, s) = pipeline::train_test(&ds, 0.2, seed)?;
            splits = vec![(tr, te)];
            split_name = s;
        }
    }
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
        })
        .collect();
    let ds = Dataset {
        name: "random".into(),
        samples,
        channel_names: (0..c).map(|i| format!("ch_{i}")).collect(),
        modalities: vec![],
        class_names: (0..classes).map(|k| k.to_string()).collect(),
        task: touchstone_data::TaskKind::Classification,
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
