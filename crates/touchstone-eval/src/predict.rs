//! `touchstone predict`: a trained model on samples from a CSV file, a data spec or stdin, and
//! streaming prediction of rows as they arrive.

use crate::input;
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use serde_json::json;
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;
use touchstone_models::infer::WindowClassifier;
use touchstone_models::AnyModel;

/// What `predict` reads and how.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PredictOptions {
    /// The model folder.
    pub model: PathBuf,
    /// A CSV file (rows = time steps, header = channel names), a `FORMAT:PATH` data spec, or `-`.
    pub input: String,
    /// Read one time step per line and classify a sliding window.
    pub stream: bool,
    /// Stream or bag replay: classify every `stride` new time steps (default: every step for a
    /// stream, the training data's stride for a replay).
    pub stride: Option<usize>,
    /// A bag replay's output (`rosbag:` input): `.mcap` (the input topics plus
    /// `/touchstone/prediction`) or JSON lines (any other name).
    pub out: Option<PathBuf>,
    /// Cut samples longer than the model's window to the window (noted on stderr) instead of
    /// refusing them. Shorter samples are padded, as the training batches were.
    pub crop_longer: bool,
    /// Give the most probable known class even above the model's novelty threshold (else such a
    /// prediction's class is `unknown`).
    pub no_unknown: bool,
    /// The windows (training strides) the novelty score is smoothed over, or 1 for each window
    /// alone. A stream or bag replay smooths by default
    /// ([`touchstone_models::novelty::DEFAULT_STREAM_SPAN`] for a model with a stream
    /// calibration); samples read from a file or data spec only when asked, over consecutive
    /// windows of one recording ([`WindowClassifier::judge_recorded`]).
    #[serde(default)]
    pub novelty_window: Option<usize>,
}

/// `predict`: one JSON line per sample of `o.input` (a CSV file, a data spec, or `-` for
/// `stdin`) — class, probabilities, modality weights (label sets, or a value for a regressor) —
/// or, with `o.stream`, one line per window of the rows streamed on `stdin`.
pub fn run(o: &PredictOptions, stdin: impl BufRead, out: &mut impl Write) -> Result<()> {
    let (input_arg, stream) = (o.input.as_str(), o.stream);
    if o.stride == Some(0) {
        bail!("--stride 0: expected at least 1 step between predictions");
    }
    let mut model = AnyModel::load(&o.model)?;
    model.call_unknown(!o.no_unknown);
    let channels = model.channel_names().to_vec();
    if stream {
        if input_arg != "-" {
            bail!("--stream reads stdin: use --input -");
        }
        return predict_stream(&model, o.stride.unwrap_or(1), o.novelty_window, stdin, out);
    }
    if let Some(path) = &o.out {
        if !input_arg.starts_with("rosbag:") {
            bail!("--out {}: a replay's output; the input must be a bag (rosbag:PATH), else predictions go to stdout", path.display());
        }
        let summary = crate::replay::run(&model, input_arg, o.stride, o.novelty_window, path)?;
        writeln!(out, "{}", serde_json::to_string(&summary)?)?;
        return Ok(());
    }
    // Whole samples (with any streams and images) from a data spec; bare signals otherwise.
    let samples: Vec<touchstone_data::Sample> = if input_arg == "-" {
        bare_samples(input::parse_csv(&input::read_all(stdin, input::max_line_bytes(channels.len()))?, "<stdin>", &channels)?)
    } else if touchstone_data::spec::FORMATS.iter().any(|f| input_arg.starts_with(&format!("{f}:"))) {
        let ds = touchstone_data::load(input_arg)?;
        model.check_compatible(&ds)?;
        ds.samples
    } else {
        let p = Path::new(input_arg);
        let text = touchstone_data::io::read_to_string(p)?;
        bare_samples(input::parse_csv(&text, input_arg, &channels)?)
    };
    let remedy = format!("pass --length-mismatch crop to use the first {}", model.seq_len());
    let samples = check_lengths(samples, &model, o.crop_longer, input_arg, &remedy)?;
    if model.is_regression() {
        let signals: Vec<touchstone_data::Signal> = samples.into_iter().map(|s| s.signal).collect();
        for (i, v) in model.predict_values(&signals).with_context(|| format!("model {}", o.model.display()))?.into_iter().enumerate() {
            writeln!(out, "{}", json!({"sample": i, "value": v}))?;
        }
        return Ok(());
    }
    // Recorded runs judged as a stream would judge them: a window the model cannot smooth over
    // is refused before anything is predicted.
    let mut judge = o.novelty_window.map(|n| WindowClassifier::for_recorded(&model, Some(n), "--novelty-window")).transpose()?;
    // A model that computes NaN is named, so the user knows which folder is broken.
    let mut predictions = model.predict_samples(&samples).with_context(|| format!("model {}", o.model.display()))?;
    if let Some(judge) = judge.as_mut() {
        judge.judge_recorded(&samples, &mut predictions);
    }
    for (i, p) in predictions.into_iter().enumerate() {
        let mut line = json!({
            "sample": i,
            "class": p.class,
            "class_index": p.class_index,
            "probabilities": p.probabilities,
            "modality_weights": p.modality_weights,
        });
        novelty_fields(&mut line, &p);
        if let Some(labels) = p.labels {
            line["labels"] = json!(labels);
        }
        writeln!(out, "{line}")?;
    }
    Ok(())
}

/// A sample longer than the model's window would be cut without a word: refuse it unless asked
/// to crop (then cut it: a deep model's batches cut it anyway, a classical method would read it
/// whole); say how many shorter ones are padded (deep) or read at their own length (classical).
/// `eval` applies the same rule (without the crop: a score of cropped windows is not the
/// model's score on that data).
pub(crate) fn check_lengths(
    mut samples: Vec<touchstone_data::Sample>,
    model: &AnyModel,
    crop_longer: bool,
    source: &str,
    remedy: &str,
) -> Result<Vec<touchstone_data::Sample>> {
    let window = model.seq_len();
    let longer: Vec<usize> = samples.iter().enumerate().filter(|(_, s)| s.signal.len() > window).map(|(i, _)| i).collect();
    if let Some(&first) = longer.first() {
        let rows = samples[first].signal.len();
        if !crop_longer {
            bail!("{source}: sample {first} has {rows} time steps, the model reads {window} ({} such samples): {remedy}", longer.len());
        }
        touchstone_data::note!("note: {source}: {} samples longer than the model's {window} steps were cut to their first {window}", longer.len());
        // A deep model's input preparation cuts them itself.
        if model.deep().is_none() {
            for &i in &longer {
                samples[i].signal = samples[i].signal.slice(0, window);
            }
        }
    }
    let shorter = samples.iter().filter(|s| s.signal.len() < window).count();
    if shorter > 0 {
        let how =
            if model.deep().is_some() { "were padded, as in training" } else { "are read at their own length (the classical methods take any)" };
        touchstone_data::note!("note: {source}: {shorter} samples shorter than the model's {window} steps {how}");
    }
    Ok(samples)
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
fn predict_stream(model: &AnyModel, stride: usize, novelty_window: Option<usize>, mut stdin: impl BufRead, out: &mut impl Write) -> Result<()> {
    let c = model.channel_names().len();
    let mut window = WindowClassifier::with_novelty_window(model, novelty_window, "--novelty-window")?;
    let mut since = 0usize;
    let mut step = 0usize;
    let (mut line, max_line) = (String::new(), input::max_line_bytes(c));
    for i in 0.. {
        if !input::read_line_bounded(&mut stdin, &mut line, max_line, i + 1)? {
            break;
        }
        if line.trim().is_empty() {
            continue;
        }
        if i == 0 && !line.contains('\t') && line.split(',').any(|v| v.trim().parse::<f32>().is_err()) {
            bail!(
                "<stdin>:1: --stream takes rows of {c} numbers in the model's channel order ({}), without a header",
                model.channel_names().join(",")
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
            let mut line = json!({
                "step": step,
                "class": p.class,
                "probabilities": p.probabilities,
                "modality_weights": p.modality_weights,
                "latency_us": latency,
            });
            novelty_fields(&mut line, &p);
            writeln!(out, "{line}")?;
            out.flush()?;
        }
    }
    if step < model.seq_len() {
        bail!("<stdin>: the stream ended after {step} rows, before the first whole window of {} rows", model.seq_len());
    }
    Ok(())
}

/// A classifier's novelty score on an output line, and the two it is chosen from: the energy of
/// the logits and, with the model's exemplar memory, the window's local outlier factor among it.
fn novelty_fields(line: &mut serde_json::Value, p: &touchstone_models::infer::Prediction) {
    for (key, value) in [("novelty", p.novelty), ("energy", p.energy), ("memory_distance", p.memory_distance)] {
        if let Some(v) = value {
            line[key] = json!(v);
        }
    }
    if let Some(n) = p.novelty_windows {
        line["novelty_windows"] = json!(n);
    }
}
