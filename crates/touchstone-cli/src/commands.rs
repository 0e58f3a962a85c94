//! One function per subcommand; all the work lives in the library crates.

use crate::input;
use crate::TrainArgs;
use anyhow::{bail, Context, Result};
use serde_json::json;
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;
use touchstone_data::{spec, Dataset, Partition, Target, TaskKind};
use touchstone_models::infer::{latency_with_streams, throughput_with_streams};
use touchstone_models::pipeline::{self, FitOptions};
use touchstone_models::batch::Augment;
use touchstone_models::{ModelName, TrainConfig, TrainedModel};

pub fn inspect(spec_str: &str) -> Result<()> {
    let ds = spec::load(spec_str)?;
    let mut lens: Vec<usize> = ds.samples.iter().map(|s| s.signal.len()).collect();
    lens.sort_unstable();
    println!("dataset     {}", ds.name);
    println!("task        {:?}", ds.task);
    println!("samples     {}", ds.len());
    if ds.has_own_split() {
        println!(
            "own split   train {} / test {}",
            ds.partition_indices(Partition::Train).len(),
            ds.partition_indices(Partition::Test).len()
        );
    }
    let groups: std::collections::BTreeSet<&String> = ds.samples.iter().filter_map(|s| s.group.as_ref()).collect();
    if !groups.is_empty() {
        println!("groups      {}", groups.len());
    }
    println!("channels    {} ({})", ds.n_channels(), abbreviate(&ds.channel_names, 12));
    if ds.modalities.is_empty() {
        println!("modalities  none declared (add ?modalities=name:first-last,...)");
    }
    for m in &ds.modalities {
        let names: Vec<String> = m.channels.iter().map(|&c| ds.channel_names[c].clone()).collect();
        println!("modality    {:<10} {} channels ({})", m.name, m.channels.len(), abbreviate(&names, 8));
    }
    for (i, st) in ds.streams.iter().enumerate() {
        let mut l: Vec<usize> = ds.samples.iter().filter_map(|s| s.streams.get(i).map(|x| x.len())).collect();
        l.sort_unstable();
        let what = match st.image {
            Some(img) => format!("image {}×{}", img.width, img.height),
            None => format!(
                "own rate{}, {}–{} steps",
                st.rate_hz.map(|r| format!(" ({r} Hz)")).unwrap_or_default(),
                l.first().copied().unwrap_or(0),
                l.last().copied().unwrap_or(0)
            ),
        };
        println!("modality    {:<10} {} channels ({}), {what}", st.name, st.channel_names.len(), abbreviate(&st.channel_names, 8));
    }
    println!(
        "length      min {} / median {} / max {}{}",
        lens[0],
        lens[lens.len() / 2],
        lens[lens.len() - 1],
        if lens[0] == lens[lens.len() - 1] { " (equal length)" } else { " (variable length)" }
    );
    match ds.task {
        TaskKind::Regression => {
            let v: Vec<f64> = ds.samples.iter().filter_map(|s| if let Target::Real(v) = s.target { Some(v as f64) } else { None }).collect();
            let (m, sd) = touchstone_data::metrics::mean_sd(&v);
            println!("target      mean {m:.4}, sd {sd:.4}, min {:.4}, max {:.4}", v.iter().cloned().fold(f64::INFINITY, f64::min), v.iter().cloned().fold(f64::NEG_INFINITY, f64::max));
        }
        _ => {
            println!("classes     {}", ds.n_classes());
            let counts = ds.class_counts();
            let n = ds.len().max(1) as f64;
            for (c, k) in ds.class_names.iter().zip(counts) {
                println!("  {c:<24} {k:>6}  {:5.1} %", 100.0 * k as f64 / n);
            }
        }
    }
    Ok(())
}

fn abbreviate(names: &[String], max: usize) -> String {
    if names.len() <= max {
        names.join(",")
    } else {
        format!("{},…,{}", names[..max - 2].join(","), names[names.len() - 1])
    }
}

fn parse_augment(s: &str) -> Result<Augment> {
    if s == "none" {
        return Ok(Augment::none());
    }
    let mut a = Augment::default();
    for kv in s.split(',').filter(|p| !p.is_empty()) {
        let (k, v) = kv.split_once('=').with_context(|| format!("--augment `{kv}`: expected key=value"))?;
        let v: f32 = v.parse().ok().filter(|v: &f32| v.is_finite() && *v >= 0.0).with_context(|| format!("--augment `{kv}`: not a non-negative number"))?;
        match k {
            "shift" => a.shift = v,
            "scale" => a.scale = v,
            "noise" => a.noise = v,
            "degrade" if v <= 1.0 => a.degrade = v,
            "degrade" => bail!("--augment degrade={v}: expected a fraction of samples in [0, 1]"),
            _ => bail!("--augment: unknown key `{k}` (shift, scale, noise, degrade)"),
        }
    }
    Ok(a)
}

fn train_config(a: &TrainArgs) -> Result<TrainConfig> {
    let d = TrainConfig::default();
    Ok(TrainConfig {
        augment: match &a.augment {
            Some(s) => parse_augment(s)?,
            None => d.augment.clone(),
        },
        // 0 = chosen from the training-set size (pipeline::resolve_auto).
        epochs: a.epochs.unwrap_or(0),
        batch_size: a.batch_size.unwrap_or(0),
        lr: a.lr.unwrap_or(d.lr),
        weight_decay: a.weight_decay.unwrap_or(d.weight_decay),
        patience: a.patience.unwrap_or(0),
        class_weighted: !a.no_class_weights,
        seed: a.seed,
        huber_delta: match a.loss.as_deref() {
            None | Some("mse") => None,
            Some("huber") => Some(1.0),
            Some(other) => match other.strip_prefix("huber:").map(str::parse::<f64>) {
                Some(Ok(delta)) if delta.is_finite() && delta > 0.0 => Some(delta),
                _ => bail!("--loss `{other}`: expected mse, huber or huber:DELTA with DELTA > 0"),
            },
        },
        ..d
    })
}

/// The channels (or the stream) of the modality `--leading-modality` names (degradation
/// augmentation).
fn leading_channels(a: &TrainArgs, ds: &Dataset) -> Result<(Vec<usize>, Vec<usize>)> {
    match &a.leading_modality {
        None => Ok((vec![], vec![])),
        Some(name) => {
            if let Some(m) = ds.modalities.iter().find(|m| &m.name == name) {
                return Ok((m.channels.clone(), vec![]));
            }
            if let Some(i) = ds.streams.iter().position(|s| &s.name == name) {
                return Ok((vec![], vec![i]));
            }
            let names = ds.modality_names();
            bail!(
                "--leading-modality `{name}`: {} declares {}",
                a.data,
                if names.is_empty() { "no modalities".to_string() } else { format!("only {}", names.join(", ")) }
            )
        }
    }
}

fn fit_options(a: &TrainArgs, ds: &Dataset) -> Result<FitOptions> {
    let mut train = train_config(a)?;
    (train.augment.degrade_channels, train.augment.degrade_streams) = leading_channels(a, ds)?;
    if train.augment.degrade > 0.0 && train.augment.degrade_channels.is_empty() && train.augment.degrade_streams.is_empty() {
        bail!("--augment degrade={}: name the modality to degrade with --leading-modality", train.augment.degrade);
    }
    Ok(FitOptions {
        model: ModelName::parse(&a.model)?,
        train,
        data_spec: a.data.clone(),
        show_progress: std::io::IsTerminal::is_terminal(&std::io::stderr()),
        latency_calls: a.latency_calls,
        dropout: match a.dropout {
            Some(p) if !(0.0..1.0).contains(&p) => bail!("--dropout {p}: expected a rate in [0, 1)"),
            p => p,
        },
    })
}

/// A dataset for `train` / `eval` / `cv`: class labels (at least two classes) or a real target.
fn load_supervised(spec_str: &str) -> Result<Dataset> {
    let ds = spec::load(spec_str)?;
    match ds.task {
        TaskKind::Regression => Ok(ds),
        TaskKind::Classification => {
            ds.require_classification()?;
            Ok(ds)
        }
        TaskKind::MultiLabel => {
            if ds.n_classes() < 2 {
                bail!("{spec_str}: a multi-label task needs at least two labels, found {}", ds.n_classes());
            }
            Ok(ds)
        }
    }
}

fn print_multilabel(name: &str, r: &pipeline::MultiLabelReport, out: &Path) {
    println!(
        "{name}: AUC-ROC {:.4}, subset accuracy {:.4}, micro-F1 {:.4}, {} params, latency median {:.1} µs; report in {}",
        r.metrics.auc,
        r.metrics.subset_accuracy,
        r.metrics.micro_f1,
        r.params,
        r.latency_us.median,
        out.join("report.json").display()
    );
}

fn print_regression(name: &str, r: &pipeline::RegressionReport, out: &Path) {
    println!(
        "{name}: MAE {:.4}, MAPE {:.2} %, RMSE {:.4}, {} params, latency median {:.1} µs; report in {}",
        r.metrics.mae,
        r.metrics.mape,
        r.metrics.rmse,
        r.params,
        r.latency_us.median,
        out.join("report.json").display()
    );
}

pub fn load_classification(spec_str: &str) -> Result<Dataset> {
    let ds = spec::load(spec_str)?;
    ds.require_classification()?;
    Ok(ds)
}

fn warn_single_modality(opts: &FitOptions, ds: &Dataset) {
    if opts.model.modality_attention() && ds.modalities.len() < 2 {
        eprintln!(
            "note: {} weighs modalities, but the data declares {}; add ?modalities=name:first-last,... to the spec",
            opts.model.as_str(),
            if ds.modalities.is_empty() { "none (all channels form one)".to_string() } else { "only one".to_string() }
        );
    }
}

fn clear_checkpoint(dir: &Path, no_resume: bool) -> Result<()> {
    if no_resume && dir.exists() {
        std::fs::remove_dir_all(dir).with_context(|| format!("removing {}", dir.display()))?;
    }
    Ok(())
}

pub fn train(a: &TrainArgs, holdout: f64) -> Result<()> {
    let ds = load_supervised(&a.data)?;
    let opts = fit_options(a, &ds)?;
    warn_single_modality(&opts, &ds);
    let (tr, te, split) = pipeline::train_test(&ds, holdout, a.seed)?;
    let what = if ds.task == TaskKind::Regression { "a real target".to_string() } else { format!("{} classes", ds.n_classes()) };
    eprintln!("training {} on {} samples ({what}), testing on {} ({split})", a.model, tr.len(), te.len());
    let ckpt = a.out.join("checkpoint");
    clear_checkpoint(&ckpt, a.no_resume)?;
    let mut model = touchstone_models::pipeline::fit(&tr, &opts, Some(&ckpt))?;
    if !ds.has_own_split() {
        model.manifest.holdout_fraction = Some(holdout);
    }
    model.save(&a.out)?;
    if model.manifest.multi_label {
        let mut r = pipeline::evaluate_multilabel(&model, &te, &split, a.latency_calls)?;
        r.training = Some(pipeline::training_summary(&model));
        pipeline::write_multilabel_report(&a.out, &r)?;
        print_multilabel(&a.model, &r, &a.out);
        return Ok(());
    }
    if model.is_regression() {
        let mut r = pipeline::evaluate_regression(&model, &te, &split, a.latency_calls)?;
        r.training = Some(pipeline::training_summary(&model));
        pipeline::write_regression_report(&a.out, &r)?;
        print_regression(&a.model, &r, &a.out);
        return Ok(());
    }
    let mut r = pipeline::evaluate(&model, &te, &split, a.latency_calls)?;
    r.training = Some(pipeline::training_summary(&model));
    pipeline::write_report(&a.out, &r, &model.manifest.class_names)?;
    println!(
        "{}: accuracy {:.4}, Acc_min {:.4} ({}), {} params, latency median {:.1} µs; report in {}",
        a.model,
        r.metrics.accuracy,
        r.metrics.acc_min,
        r.metrics.acc_min_class,
        r.params,
        r.latency_us.median,
        a.out.join("report.json").display()
    );
    Ok(())
}

/// The part of `ds` named by `split`: `test` / `train` (the data's own split, or the hold-out
/// `train` made, reproduced from the model's seed and fraction) or `all`.
pub fn held_out(model: &TrainedModel, ds: &Dataset, data: &str, split: &str) -> Result<Dataset> {
    Ok(match split {
        "all" => ds.clone(),
        "train" | "test" => {
            let want_test = split == "test";
            if ds.has_own_split() {
                ds.subset(&ds.partition_indices(if want_test { Partition::Test } else { Partition::Train }))
            } else if let Some(f) = model.manifest.holdout_fraction {
                // Reproduce the hold-out `train` made (same seed, same fraction).
                let (tr, te, _) = pipeline::train_test(ds, f, model.manifest.train.seed)?;
                if want_test { te } else { tr }
            } else {
                bail!("{data} has no own train/test split and the model records no hold-out; use --split all")
            }
        }
        other => bail!("--split `{other}`: expected test, train or all"),
    })
}

pub fn eval(model_dir: &Path, data: &str, split: &str, out: Option<PathBuf>, latency_calls: usize) -> Result<()> {
    let model = TrainedModel::load(model_dir)?;
    let ds = load_supervised(data)?;
    if model.manifest.multi_label != (ds.task == TaskKind::MultiLabel) {
        bail!("{data}: the model {} but the data has {:?} targets", if model.manifest.multi_label { "predicts label sets" } else { "predicts one class per sample" }, ds.task);
    }
    model.check_compatible(&ds)?;
    if model.is_regression() != (ds.task == TaskKind::Regression) {
        bail!("{data}: the model {} but the data has {:?} targets", if model.is_regression() { "predicts a real value" } else { "predicts classes" }, ds.task);
    }
    let part = held_out(&model, &ds, data, split)?;
    let out = out.unwrap_or_else(|| model_dir.join(format!("eval-{split}")));
    if model.manifest.multi_label {
        let mut r = pipeline::evaluate_multilabel(&model, &part, split, latency_calls)?;
        r.data = data.to_string();
        pipeline::write_multilabel_report(&out, &r)?;
        print_multilabel(&model.manifest.model, &r, &out);
        return Ok(());
    }
    if model.is_regression() {
        let mut r = pipeline::evaluate_regression(&model, &part, split, latency_calls)?;
        r.data = data.to_string();
        pipeline::write_regression_report(&out, &r)?;
        print_regression(&model.manifest.model, &r, &out);
        return Ok(());
    }
    let mut r = pipeline::evaluate(&model, &part, split, latency_calls)?;
    r.data = data.to_string();
    pipeline::write_report(&out, &r, &model.manifest.class_names)?;
    println!(
        "{} on {data} ({split}, {} samples): accuracy {:.4}, Acc_min {:.4} ({}); report in {}",
        model.manifest.model,
        part.len(),
        r.metrics.accuracy,
        r.metrics.acc_min,
        r.metrics.acc_min_class,
        out.join("report.json").display()
    );
    Ok(())
}

/// Trains the model on each modality alone and on all of them, on the same hold-out split, and
/// names the leading modality (the best alone). Each model is kept under OUT/<modalities>/.
pub fn ablation(a: &TrainArgs, holdout: f64) -> Result<()> {
    let ds = load_classification(&a.data)?;
    let all_names = ds.modality_names();
    if all_names.len() < 2 {
        bail!("ablation: {} declares {} modalities; at least 2 are needed (add ?modalities=name:first-last,...)", a.data, all_names.len());
    }
    let names: Vec<&str> = all_names.iter().map(|m| m.as_str()).collect();
    let mut subsets: Vec<Vec<&str>> = names.iter().map(|&n| vec![n]).collect();
    subsets.push(names.clone());
    // The leading modality is what this finds: degradation augmentation does not apply here.
    let plain = TrainArgs { leading_modality: None, ..a.clone() };
    let mut rows = Vec::new();
    let mut split_name = String::new();
    for sub in &subsets {
        let part = ds.with_modalities(sub)?;
        let mut opts = fit_options(&plain, &part)?;
        opts.train.augment.degrade = 0.0;
        let (tr, te, split) = pipeline::train_test(&part, holdout, a.seed)?;
        split_name = split.clone();
        let tag = sub.join("+");
        eprintln!("ablation: {} on {tag} ({} channels), {} train / {} test", a.model, part.n_channels(), tr.len(), te.len());
        let mut model = pipeline::fit(&tr, &opts, None)?;
        if !part.has_own_split() {
            model.manifest.holdout_fraction = Some(holdout);
        }
        let dir = a.out.join(&tag);
        model.save(&dir)?;
        let mut r = pipeline::evaluate(&model, &te, &split, a.latency_calls)?;
        r.training = Some(pipeline::training_summary(&model));
        pipeline::write_report(&dir, &r, &model.manifest.class_names)?;
        eprintln!("ablation: {tag}: accuracy {:.4}, Acc_min {:.4} ({})", r.metrics.accuracy, r.metrics.acc_min, r.metrics.acc_min_class);
        rows.push(json!({
            "modalities": sub, "accuracy": r.metrics.accuracy, "acc_min": r.metrics.acc_min, "acc_min_class": r.metrics.acc_min_class,
            "macro_f1": r.metrics.macro_f1, "params": r.params, "channels": part.n_channels(), "model_dir": tag,
        }));
    }
    let singles = &rows[..names.len()];
    let best = singles.iter().max_by(|x, y| x["accuracy"].as_f64().unwrap().total_cmp(&y["accuracy"].as_f64().unwrap())).unwrap();
    let leading = best["modalities"][0].as_str().unwrap_or_default().to_string();
    let report = json!({"model": a.model, "data": a.data, "split": split_name, "seed": a.seed, "ablation": rows, "leading_modality": leading});
    touchstone_data::io::write_json_atomic(&a.out.join("report.json"), &report)?;
    let mut md = format!("# Modality ablation: {} on `{}` ({split_name}, seed {})\n\n| trained on | accuracy | Acc_min (class) | macro-F1 | params |\n|---|---|---|---|---|\n", a.model, a.data, a.seed);
    for r in &rows {
        let mods: Vec<&str> = r["modalities"].as_array().unwrap().iter().filter_map(|v| v.as_str()).collect();
        md += &format!("| {} | {:.4} | {:.4} ({}) | {:.4} | {} |\n", mods.join(" + "), r["accuracy"].as_f64().unwrap(), r["acc_min"].as_f64().unwrap(), r["acc_min_class"].as_str().unwrap_or(""), r["macro_f1"].as_f64().unwrap(), r["params"]);
    }
    md += &format!("\nLeading modality (best alone): **{leading}**.\n");
    touchstone_data::io::write_atomic(&a.out.join("report.md"), md.as_bytes())?;
    println!("ablation: leading modality {leading}; report in {}", a.out.join("report.json").display());
    Ok(())
}

/// Sim-to-real (thesis table 5.3): train on the simulated set (`--data`) plus N samples of a
/// second, "real" set, test on the rest of the real set, for each N. The real samples are
/// shuffled once (seed); the first max(N) form the pool the training draws from, the others are
/// the fixed test set, so every N is scored on the same samples.
pub fn sim2real(a: &TrainArgs, real_spec: &str, ns: &str) -> Result<()> {
    use rand::seq::SliceRandom;
    use rand::SeedableRng;
    let sim = load_supervised(&a.data)?;
    let real = load_supervised(real_spec)?;
    if sim.task != TaskKind::Regression || real.task != TaskKind::Regression {
        bail!("sim2real: both sets need a real-valued target ({} is {:?}, {real_spec} is {:?})", a.data, sim.task, real.task);
    }
    if sim.channel_names != real.channel_names {
        bail!("sim2real: the channels differ: {} has {} but {real_spec} has {}", a.data, sim.channel_names.join(","), real.channel_names.join(","));
    }
    let counts: Vec<usize> = ns
        .split(',')
        .map(|n| n.trim().parse::<usize>().with_context(|| format!("--n `{n}`: expected a count of real samples")))
        .collect::<Result<_>>()?;
    let max_n = counts.iter().copied().max().unwrap_or(0);
    if counts.is_empty() || real.len() < max_n + 10 {
        bail!("sim2real: {real_spec} has {} samples; --n up to {max_n} leaves fewer than 10 to test on", real.len());
    }
    let mut order: Vec<usize> = (0..real.len()).collect();
    order.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(a.seed ^ 0x51_2EA1));
    let test = real.subset(&order[max_n..]);
    let opts = fit_options(a, &sim)?;
    let mut rows = Vec::new();
    let mut curve = Vec::new();
    for &n in &counts {
        let mut train = sim.clone();
        train.samples.extend(real.subset(&order[..n]).samples);
        eprintln!("sim2real: {} on {} simulated + {n} real samples, testing on {} real", a.model, sim.len(), test.len());
        let model = pipeline::fit(&train, &opts, None)?;
        let dir = a.out.join(format!("n-{n}"));
        model.save(&dir)?;
        let mut r = pipeline::evaluate_regression(&model, &test, &format!("real, {n} in training"), a.latency_calls)?;
        r.training = Some(pipeline::training_summary(&model));
        pipeline::write_regression_report(&dir, &r)?;
        eprintln!("sim2real: N = {n}: MAE {:.4}, MAPE {:.2} %", r.metrics.mae, r.metrics.mape);
        curve.push((n as f64, r.metrics.mae));
        rows.push(json!({"n": n, "mae": r.metrics.mae, "mape": r.metrics.mape, "rmse": r.metrics.rmse}));
    }
    let report = json!({"model": a.model, "sim": a.data, "real": real_spec, "seed": a.seed, "sim_samples": sim.len(), "real_test_samples": test.len(), "curve": rows});
    touchstone_data::io::write_json_atomic(&a.out.join("report.json"), &report)?;
    let mut md = format!("# Sim-to-real: {} trained on `{}` + N samples of `{real_spec}`\n\nTested on the same {} real samples for every N.\n\n| N | MAE | MAPE % | RMSE |\n|---|---|---|---|\n", a.model, a.data, test.len());
    for r in &rows {
        md += &format!("| {} | {:.4} | {:.2} | {:.4} |\n", r["n"], r["mae"].as_f64().unwrap_or(f64::NAN), r["mape"].as_f64().unwrap_or(f64::NAN), r["rmse"].as_f64().unwrap_or(f64::NAN));
    }
    md += "\n![MAE against N](curve.png)\n";
    touchstone_data::io::write_atomic(&a.out.join("report.md"), md.as_bytes())?;
    touchstone_data::plot::line_chart_png(&a.out.join("curve.png"), &format!("{}: sim-to-real", a.model), "real samples in training (N)", "MAE on the real test set", &[touchstone_data::plot::Series { name: a.model.clone(), points: curve }], None)?;
    println!("sim2real: report in {}", a.out.join("report.json").display());
    Ok(())
}

pub fn cv(a: &TrainArgs, folds: usize) -> Result<()> {
    let ds = load_supervised(&a.data)?;
    let opts = fit_options(a, &ds)?;
    warn_single_modality(&opts, &ds);
    if a.no_resume {
        for i in 1..=folds {
            clear_checkpoint(&a.out.join(format!("fold-{i}/checkpoint")), true)?;
        }
    }
    let t0 = Instant::now();
    if ds.task == TaskKind::MultiLabel {
        let cv = pipeline::cross_validate_multilabel(&ds, folds, &opts, &a.out, |i, r| {
            eprintln!("fold {}/{folds}: AUC-ROC {:.4}, subset accuracy {:.4}", i + 1, r.metrics.auc, r.metrics.subset_accuracy);
        })?;
        println!(
            "{} {folds}-fold CV: AUC-ROC {:.4} ± {:.4}, subset accuracy {:.4} ± {:.4}, {} params, {:.0} s; report in {}",
            a.model,
            cv.mean_auc,
            cv.sd_auc,
            cv.mean_subset_accuracy,
            cv.sd_subset_accuracy,
            cv.params,
            t0.elapsed().as_secs_f64(),
            a.out.join("report.json").display()
        );
        return Ok(());
    }
    if ds.task == TaskKind::Regression {
        let cv = pipeline::cross_validate_regression(&ds, folds, &opts, &a.out, |i, r| {
            eprintln!("fold {}/{folds}: MAE {:.4}, MAPE {:.2} %, RMSE {:.4}", i + 1, r.metrics.mae, r.metrics.mape, r.metrics.rmse);
        })?;
        println!(
            "{} {folds}-fold CV: MAE {:.4} ± {:.4}, MAPE {:.2} ± {:.2} %, RMSE {:.4}, {} params, {:.0} s; report in {}",
            a.model,
            cv.mean_mae,
            cv.sd_mae,
            cv.mean_mape,
            cv.sd_mape,
            cv.mean_rmse,
            cv.params,
            t0.elapsed().as_secs_f64(),
            a.out.join("report.json").display()
        );
        return Ok(());
    }
    let cv = pipeline::cross_validate(&ds, folds, &opts, &a.out, |i, r| {
        eprintln!("fold {}/{folds}: accuracy {:.4}, Acc_min {:.4} ({})", i + 1, r.metrics.accuracy, r.metrics.acc_min, r.metrics.acc_min_class);
    })?;
    println!(
        "{} {folds}-fold CV: accuracy {:.2} ± {:.2} %, Acc_min {:.2} %, {} params, {:.0} s; report in {}",
        a.model,
        100.0 * cv.mean_accuracy,
        100.0 * cv.sd_accuracy,
        100.0 * cv.mean_acc_min,
        cv.params,
        t0.elapsed().as_secs_f64(),
        a.out.join("report.json").display()
    );
    Ok(())
}

pub fn predict(model_dir: &Path, input_arg: &str, stream: bool, stride: usize) -> Result<()> {
    let model = TrainedModel::load(model_dir)?;
    let channels = model.manifest.channel_names.clone();
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    if stream {
        if input_arg != "-" {
            bail!("--stream reads stdin: use --input -");
        }
        return predict_stream(&model, stride.max(1), &mut out);
    }
    // Whole samples (with any streams and images) from a data spec; bare signals otherwise.
    let samples: Vec<touchstone_data::Sample> = if input_arg == "-" {
        bare_samples(input::parse_csv(&input::read_stdin()?, "<stdin>", &channels)?)
    } else if spec::FORMATS.iter().any(|f| input_arg.starts_with(&format!("{f}:"))) {
        let ds = spec::load(input_arg)?;
        model.check_compatible(&ds)?;
        ds.samples
    } else {
        let p = Path::new(input_arg);
        let text = std::fs::read_to_string(p).with_context(|| format!("{}", p.display()))?;
        bare_samples(input::parse_csv(&text, input_arg, &channels)?)
    };
    if model.is_regression() {
        let signals: Vec<touchstone_data::Signal> = samples.into_iter().map(|s| s.signal).collect();
        for (i, v) in model.predict_values(&signals)?.into_iter().enumerate() {
            writeln!(out, "{}", json!({"sample": i, "value": v}))?;
        }
        return Ok(());
    }
    for (i, p) in model.predict_samples(&samples)?.into_iter().enumerate() {
        let mut line = json!({
            "sample": i,
            "class": p.class,
            "class_index": p.class_index,
            "probabilities": p.probabilities,
            "modality_weights": p.modality_weights,
        });
        if let Some(labels) = p.labels {
            line["labels"] = json!(labels);
        }
        writeln!(out, "{line}")?;
    }
    Ok(())
}

/// Signals with no target or streams, for prediction.
fn bare_samples(signals: Vec<touchstone_data::Signal>) -> Vec<touchstone_data::Sample> {
    signals
        .into_iter()
        .map(|signal| touchstone_data::Sample { signal, target: touchstone_data::Target::Class(0), group: None, partition: None, streams: Vec::new() })
        .collect()
}

/// A ring buffer of the last T time steps from stdin, classified every `stride` new steps.
fn predict_stream(model: &TrainedModel, stride: usize, out: &mut impl Write) -> Result<()> {
    let c = model.manifest.channel_names.len();
    let mut window = touchstone_models::infer::WindowClassifier::new(model)?;
    let mut since = 0usize;
    let mut step = 0usize;
    for (i, line) in std::io::stdin().lock().lines().enumerate() {
        let line = line.context("reading stdin")?;
        if line.trim().is_empty() {
            continue;
        }
        if i == 0 && line.split(',').any(|v| v.trim().parse::<f32>().is_err()) {
            bail!("<stdin>:1: --stream takes rows of {c} numbers in the model's channel order ({}), without a header", model.manifest.channel_names.join(","));
        }
        let row = input::parse_row(&line, &format!("<stdin>:{}", i + 1), c, None)?;
        let full = window.push(&row).with_context(|| format!("<stdin>:{}", i + 1))?;
        step += 1;
        since += 1;
        if full && since >= stride {
            since = 0;
            let start = Instant::now();
            let p = window.classify()?;
            let latency = start.elapsed().as_secs_f64() * 1e6;
            let line = json!({
                "step": step,
                "class": p.class,
                "probabilities": p.probabilities,
                "modality_weights": p.modality_weights,
                "latency_us": latency,
            });
            writeln!(out, "{line}")?;
            out.flush()?;
        }
    }
    Ok(())
}

fn parse_shape(shape: &str) -> Result<(usize, usize)> {
    shape
        .split_once('x')
        .and_then(|(a, b)| Some((a.parse::<usize>().ok()?, b.parse::<usize>().ok()?)))
        .filter(|(t, c)| *t > 0 && *c > 0)
        .with_context(|| format!("--shape `{shape}`: expected TxC, e.g. 160x6"))
}

pub fn bench(model: &str, shape: Option<&str>, classes: usize, calls: usize, json_out: Option<PathBuf>, train_batch: Option<usize>, train_n: usize) -> Result<()> {
    let dir = Path::new(model);
    if !dir.is_dir() && crate::compare::is_classic(model) {
        let (t, c) = parse_shape(shape.context("a classical method needs --shape TxC (e.g. 160x6)")?)?;
        return crate::compare::bench_classic(model, t, c, classes, train_n, 7, json_out.as_deref());
    }
    let (name, cfg, net, t, c, device, streams) = if dir.is_dir() {
        let m = TrainedModel::load(dir)?;
        let (t, c) = (m.seq_len(), m.manifest.channel_names.len());
        let streams = m.stream_shapes();
        (m.manifest.model.clone(), m.manifest.config.clone(), m.net, t, c, m.device, streams)
    } else {
        let name = ModelName::parse(model)?;
        let (t, c) = parse_shape(shape.context("an untrained architecture needs --shape TxC (e.g. 160x6)")?)?;
        // Two equal modalities (e.g. force | torque) when the channels split evenly.
        let mods = if c % 2 == 0 && c >= 2 { vec![(0..c / 2).collect(), (c / 2..c).collect()] } else { vec![(0..c).collect()] };
        let device = touchstone_models::device::inference_device();
        let cfg = name.config(t, c, classes, mods);
        let net = cfg.init(&device);
        (name.as_str().to_string(), cfg, net, t, c, device, Vec::new())
    };
    let params = net.trainable_params();
    let warmup = (calls / 10).max(10);
    // The fast CPU path, beside burn's in the same run.
    let shapes: Vec<(usize, usize)> = std::iter::once((t, c)).chain(streams.iter().copied()).collect();
    let fast = touchstone_models::fast::FastNet::from_classifier(&net).ok();
    let instruction_set = fast.as_ref().map(|f| f.instruction_set());
    let fast_figures = fast.map(|mut f| {
        let lat = touchstone_models::fast::latency(&mut f, &shapes, calls, warmup);
        let thr = touchstone_models::fast::throughput(&f, &shapes, 256, 3);
        (lat, thr)
    });
    // burn: fewer calls when the fast path leads (each takes a millisecond or more).
    let burn_calls = if fast_figures.is_some() { calls.min(1000) } else { calls };
    let burn_lat = latency_with_streams(&net, (t, c), &streams, &device, burn_calls, (burn_calls / 10).max(10));
    let burn_thr = throughput_with_streams(&net, (t, c), &streams, &device, 256, 3);
    let (lat, thr, path) = match fast_figures {
        Some((l, th)) => (l, th, "fast"),
        None => (burn_lat, burn_thr, "burn"),
    };
    println!("model        {name} ({t}x{c}, {params} params, {} thread(s))", rayon::current_num_threads());
    println!(
        "latency      median {:.1} µs, p99 {:.1} µs (1 sample, {calls} calls, {path} path{})",
        lat.median,
        lat.p99,
        instruction_set.map(|k| format!(", {k} kernels")).unwrap_or_default()
    );
    println!("throughput   {thr:.0} samples/s (batch 256, {path} path)");
    if path == "fast" {
        println!("burn         median {:.1} µs, p99 {:.1} µs ({burn_calls} calls), {burn_thr:.0} samples/s (batch 256)", burn_lat.median, burn_lat.p99);
        println!("ratio        {:.1}x lower median latency, {:.1}x throughput", burn_lat.median / lat.median, thr / burn_thr);
    }
    let train_thr = train_batch.map(|b| {
        let v = touchstone_models::train::step_throughput(&cfg, b, 10, 42);
        println!("training     {v:.0} samples/s (batch {b}: forward + backward + AdamW step, dropout on)");
        v
    });
    if let Some(p) = json_out {
        let v = json!({
            "model": name,
            "shape": [t, c],
            "params": params,
            "threads": rayon::current_num_threads(),
            "latency_us": { "median": lat.median, "p99": lat.p99 },
            "throughput_per_s": thr,
            "path": path,
            "instruction_set": instruction_set,
            "burn": { "latency_us": { "median": burn_lat.median, "p99": burn_lat.p99 }, "throughput_per_s": burn_thr, "calls": burn_calls },
            "latency_ratio": burn_lat.median / lat.median,
            "throughput_ratio": thr / burn_thr,
            "calls": calls,
            "train_samples_per_s": train_thr,
            "train_batch": train_batch,
        });
        touchstone_data::io::write_json_atomic(&p, &v)?;
    }
    Ok(())
}
