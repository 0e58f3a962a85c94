//! One function per subcommand: clap's arguments → the experiment's options → one library call
//! → print. The work lives in `touchstone-eval` and the crates below it.

use crate::input;
use crate::TrainArgs;
use anyhow::{bail, Context, Result};
use serde_json::json;
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;
use touchstone_eval::protocol::{self, TrainOptions};
use touchstone_models::TrainedModel;

impl TrainArgs {
    pub fn options(&self) -> TrainOptions {
        TrainOptions {
            data: self.data.clone(),
            model: self.model.clone(),
            out: self.out.clone(),
            epochs: self.epochs,
            seed: self.seed,
            batch_size: self.batch_size,
            lr: self.lr,
            patience: self.patience,
            no_class_weights: self.no_class_weights,
            no_resume: self.no_resume,
            dropout: self.dropout,
            weight_decay: self.weight_decay,
            augment: self.augment.clone(),
            loss: self.loss.clone(),
            leading_modality: self.leading_modality.clone(),
            latency_calls: self.latency_calls,
            show_progress: std::io::IsTerminal::is_terminal(&std::io::stderr()),
        }
    }
}

fn report_in(dir: &Path) -> String {
    format!("report in {}", dir.join("report.json").display())
}

pub fn inspect(spec: &str) -> Result<()> {
    for line in touchstone_eval::inspect::inspect(spec)? {
        println!("{line}");
    }
    Ok(())
}

pub fn train(a: &TrainArgs, holdout: f64) -> Result<()> {
    let r = protocol::train(&a.options(), holdout)?;
    println!("{}: {}; {}", a.model, r.summary_line(), report_in(&a.out));
    Ok(())
}

pub fn eval(model_dir: &Path, data: &str, split: &str, out: Option<PathBuf>, latency_calls: usize) -> Result<()> {
    let out = out.unwrap_or_else(|| model_dir.join(format!("eval-{split}")));
    let r = protocol::eval(model_dir, data, split, &out, latency_calls)?;
    println!("{} on {data} ({split}): {}; {}", model_dir.display(), r.summary_line(), report_in(&out));
    Ok(())
}

pub fn cv(a: &TrainArgs, folds: usize) -> Result<()> {
    let t0 = Instant::now();
    let cv = protocol::cross_validate(&a.options(), folds, |i, line| eprintln!("fold {}/{folds}: {line}", i + 1))?;
    println!("{} {}, {:.0} s; {}", a.model, cv.summary_line(), t0.elapsed().as_secs_f64(), report_in(&a.out));
    Ok(())
}

pub fn ablation(a: &TrainArgs, holdout: f64) -> Result<()> {
    let r = touchstone_eval::ablation::ablation(&a.options(), holdout)?;
    println!("ablation: leading modality {}; {}", r["leading_modality"].as_str().unwrap_or_default(), report_in(&a.out));
    Ok(())
}

pub fn sim2real(a: &TrainArgs, real: &str, ns: &str) -> Result<()> {
    let counts: Vec<usize> = ns
        .split(',')
        .map(|n| n.trim().parse::<usize>().with_context(|| format!("--n `{n}`: expected a count of real samples")))
        .collect::<Result<_>>()?;
    touchstone_eval::sim2real::sim2real(&a.options(), real, &counts)?;
    println!("sim2real: {}", report_in(&a.out));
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
    } else if touchstone_data::spec::FORMATS.iter().any(|f| input_arg.starts_with(&format!("{f}:"))) {
        let ds = touchstone_data::load(input_arg)?;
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
        .map(|signal| touchstone_data::Sample {
            signal,
            target: touchstone_data::Target::Class(0),
            group: None,
            partition: None,
            streams: Vec::new(),
        })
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
            bail!(
                "<stdin>:1: --stream takes rows of {c} numbers in the model's channel order ({}), without a header",
                model.manifest.channel_names.join(",")
            );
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

pub fn bench(o: &touchstone_eval::bench::BenchOptions) -> Result<()> {
    for line in touchstone_eval::bench::bench(o)? {
        println!("{line}");
    }
    Ok(())
}
