//! `touchstone predict --input rosbag:PATH --out predictions.mcap`: a bag replayed through the
//! streaming classifier, the predictions written back beside the input topics as MCAP, which
//! Foxglove, Lichtblick and PlotJuggler open with no plugin.
//!
//! Contract: the channel `/touchstone/prediction` (JSON, with a JSON Schema); each message is a
//! JSON object with at least `class`, `probabilities` and `stamp_ns` (the stamp of the window's
//! last row on the bag's clock), and also `bag`, `class_index`, `modality_weights` and
//! `latency_us` (the classifier's time for that window).

use anyhow::{bail, Context, Result};
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;
use std::time::Instant;
use touchstone_data::formats::rosbag;
use touchstone_data::spec::DataSpec;
use touchstone_models::infer::WindowClassifier;
use touchstone_models::AnyModel;

/// The prediction channel's name (contract).
pub const TOPIC: &str = "/touchstone/prediction";

/// The JSON Schema of a prediction message.
const SCHEMA: &str = r#"{
  "title": "touchstone.Prediction",
  "type": "object",
  "properties": {
    "stamp_ns": {"type": "integer", "description": "stamp of the window's last row, ns since the epoch"},
    "bag": {"type": "string"},
    "class": {"type": "string"},
    "class_index": {"type": "integer"},
    "probabilities": {"type": "array", "items": {"type": "number"}},
    "modality_weights": {"type": ["array", "null"], "items": {"type": "array", "items": {"type": "number"}}},
    "novelty": {"type": "number", "description": "the window's local outlier factor among the exemplar memory's windows where the model is calibrated on it (model.json novelty.score memory-lof), else the energy of the logits; above the model's threshold the class is `unknown`"},
    "energy": {"type": "number", "description": "the energy of the logits, −log Σ exp(logit): the score of a model without its memory, and of an exported ONNX graph"},
    "memory_distance": {"type": "number", "description": "the window's local outlier factor among the exemplar memory's windows (its spectral signature's, class-weighted): the novelty score, where the model's calibration uses it"},
    "latency_us": {"type": "number"}
  },
  "required": ["stamp_ns", "class", "probabilities"]
}"#;

/// One window's prediction, as the replay and the live ROS 2 node publish it.
#[derive(Debug, Clone, Serialize)]
pub struct WindowPrediction {
    /// The window's last row's stamp, ns since the epoch.
    pub stamp_ns: i64,
    /// The predicted class.
    pub class: String,
    /// Its index in the class list.
    pub class_index: usize,
    /// Every class's probability.
    pub probabilities: Vec<f32>,
    /// HAPTR2's modality attention per layer, as offline `predict` prints it.
    pub modality_weights: Option<Vec<Vec<f32>>>,
    /// A deep classifier's novelty score (above its threshold, `class` is `unknown`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub novelty: Option<f32>,
    /// The energy of the logits, the novelty score's first part (as offline `predict` prints it).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub energy: Option<f32>,
    /// The window's distance to the exemplar memory, the score's second part, where the model's
    /// calibration uses it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub memory_distance: Option<f32>,
    /// The windows (training strides) `novelty` is smoothed over, 1 for the window's own score.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub novelty_windows: Option<usize>,
    /// Time the classification took, µs.
    pub latency_us: f64,
}

impl WindowPrediction {
    /// Classifies `window`'s current window, whose last row is stamped `stamp_ns`, timing it.
    pub fn classify(window: &mut WindowClassifier<&AnyModel>, model: &AnyModel, stamp_ns: i64) -> Result<WindowPrediction> {
        let t = Instant::now();
        let p = window.classify().with_context(|| format!("model {}", model.name()))?;
        let latency_us = t.elapsed().as_secs_f64() * 1e6;
        Ok(WindowPrediction {
            stamp_ns,
            class: p.class,
            class_index: p.class_index,
            probabilities: p.probabilities,
            modality_weights: p.modality_weights,
            novelty: p.novelty,
            energy: p.energy,
            memory_distance: p.memory_distance,
            novelty_windows: p.novelty_windows,
            latency_us,
        })
    }
}

/// One prediction message of the replay: the window's prediction and the bag it came from.
#[derive(Debug, Clone, Serialize)]
pub struct PredictionMessage {
    /// The bag the window came from.
    pub bag: String,
    /// The window's prediction.
    #[serde(flatten)]
    pub window: WindowPrediction,
}

/// What a replay did, printed as one JSON line.
#[derive(Debug, Clone, Serialize)]
pub struct ReplaySummary {
    /// Where the predictions were written.
    pub out: String,
    /// Bags replayed.
    pub bags: usize,
    /// Windows classified.
    pub windows: usize,
    /// Steps between classified windows.
    pub stride_steps: usize,
    /// Training strides the novelty score was smoothed over at most (1: each window alone).
    pub novelty_window: usize,
    /// Windows classified per second of replay (decoding, resampling and writing included).
    pub windows_per_s: f64,
    /// The classifier's own median time per window.
    pub latency_median_us: f64,
}

/// The training data's stride in the clock's steps (`dt_s`: the clock's interval) (the `stride` option of the model's data
/// spec, 0.1 s by default as in the loaders).
pub fn training_stride(model: &AnyModel, dt_s: f32) -> usize {
    let stride_s = DataSpec::parse(model.data_spec()).ok().and_then(|s| s.option("stride").and_then(|v| v.parse::<f32>().ok())).unwrap_or(0.1);
    ((stride_s / dt_s).round() as usize).max(1)
}

/// How the model's training data read its bags, where the replay's input does not say: the
/// topics, their modality names, the joint fields, the clock and the resampling, so a replayed
/// window is read as the model's training windows were (a model trained with `resample=hold`
/// replays with it).
pub fn inherit_topic_options(input: &mut DataSpec, model: &AnyModel) {
    let Ok(trained) = DataSpec::parse(model.data_spec()) else { return };
    if trained.format != "rosbag" || input.format != "rosbag" {
        return;
    }
    for key in ["topics", "names", "joint", "clock", "resample"] {
        if let (None, Some(v)) = (input.option(key), trained.option(key)) {
            input.options.insert(key.to_string(), v.to_string());
        }
    }
}

/// Replays every bag `input` names through `model` every `stride` steps and writes `out`.
pub fn run(model: &AnyModel, input: &str, stride: Option<usize>, novelty_window: Option<usize>, out: &Path) -> Result<ReplaySummary> {
    crate::protocol::refuse_out_over_input(out, input)?;
    let mut spec = DataSpec::parse(input)?;
    inherit_topic_options(&mut spec, model);
    let started = Instant::now();
    let bags = rosbag::replay(&spec)?;
    let want = model.channel_names();
    let got = &bags[0].channel_names;
    if want != got {
        bail!(
            "{input}: the bag's channels [{}] are not the model's [{}] (choose the model's topics with ?topics= and ?names=)",
            got.join(", "),
            want.join(", ")
        );
    }
    let stride = stride.unwrap_or_else(|| training_stride(model, bags[0].dt_s));
    let c = want.len();
    let mut predictions = Vec::new();
    let mut latencies = Vec::new();
    let mut smoothed_over = 1;
    for bag in &bags {
        let mut window = WindowClassifier::with_novelty_window(model, novelty_window, "--novelty-window")?;
        smoothed_over = window.novelty_window();
        let mut since = 0usize;
        for (r, row) in bag.rows.chunks(c).enumerate() {
            let full = window.push(row).with_context(|| format!("{}: row {r}", bag.bag.display()))?;
            since += 1;
            if full && since >= stride {
                since = 0;
                let p = WindowPrediction::classify(&mut window, model, bag.stamps_ns[r])?;
                latencies.push(p.latency_us);
                predictions.push(PredictionMessage { bag: bag.bag.display().to_string(), window: p });
            }
        }
    }
    if predictions.is_empty() {
        bail!("{input}: no bag is as long as the model's window of {} steps", model.seq_len());
    }
    let is_mcap = out.extension().is_some_and(|e| e == "mcap");
    touchstone_data::io::with_temp_then_rename(out, |tmp| -> Result<()> {
        let file = std::fs::File::create(tmp).with_context(|| format!("{}", tmp.display()))?;
        if is_mcap {
            write_mcap(std::io::BufWriter::new(file), &bags, &predictions).with_context(|| format!("writing {}", out.display()))
        } else {
            let mut w = std::io::BufWriter::new(file);
            for p in &predictions {
                writeln!(w, "{}", serde_json::to_string(p)?)?;
            }
            w.flush()?;
            Ok(())
        }
    })?;
    latencies.sort_by(f64::total_cmp);
    Ok(ReplaySummary {
        out: out.display().to_string(),
        bags: bags.len(),
        windows: predictions.len(),
        stride_steps: stride,
        novelty_window: smoothed_over,
        windows_per_s: predictions.len() as f64 / started.elapsed().as_secs_f64(),
        latency_median_us: latencies[latencies.len() / 2],
    })
}

/// The bags' own topics (schemas and messages copied as they were) and the prediction channel,
/// every message in log-time order.
fn write_mcap<W: Write + std::io::Seek>(w: W, bags: &[rosbag::Replay], predictions: &[PredictionMessage]) -> Result<()> {
    let mut writer = mcap::Writer::new(w)?;
    let mut channels: BTreeMap<String, u16> = BTreeMap::new();
    let mut records: Vec<(u64, u16, &[u8])> = Vec::new();
    for bag in bags {
        let mut ids = Vec::with_capacity(bag.topics.len());
        for t in &bag.topics {
            let id = match channels.get(&t.name) {
                Some(&id) => id,
                None => {
                    let schema = writer.add_schema(&t.type_name, &t.schema_encoding, &t.schema)?;
                    let id = writer.add_channel(schema, &t.name, &t.encoding, &BTreeMap::new())?;
                    channels.insert(t.name.clone(), id);
                    id
                }
            };
            ids.push(id);
        }
        records.extend(bag.messages.iter().map(|m| (m.receive_ns.max(0) as u64, ids[m.topic], m.data.as_slice())));
    }
    let schema = writer.add_schema("touchstone.Prediction", "jsonschema", SCHEMA.as_bytes())?;
    let channel = writer.add_channel(schema, TOPIC, "json", &BTreeMap::new())?;
    let encoded: Vec<(u64, Vec<u8>)> =
        predictions.iter().map(|p| Ok((p.window.stamp_ns.max(0) as u64, serde_json::to_vec(p)?))).collect::<Result<_>>()?;
    records.extend(encoded.iter().map(|(t, d)| (*t, channel, d.as_slice())));
    records.sort_by_key(|r| r.0);
    let mut sequence: BTreeMap<u16, u32> = BTreeMap::new();
    for (t, ch, data) in records {
        let seq = sequence.entry(ch).or_insert(0);
        *seq += 1;
        writer.write_to_known_channel(&mcap::records::MessageHeader { channel_id: ch, sequence: *seq, log_time: t, publish_time: t }, data)?;
    }
    writer.finish()?;
    Ok(())
}
