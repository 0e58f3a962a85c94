//! Prediction, evaluation reports and latency measurement.

use crate::artifact::TrainedModel;
use crate::batch::prepare_signal;
use crate::fast::{FastNet, Input};
use crate::folder::AnyModel;
use crate::Classifier;
use crate::{ModelError, Result};
use burn::tensor::activation::softmax;
use burn::tensor::{Bool, Device, Tensor, TensorData};
use serde::{Deserialize, Serialize};
use std::time::Instant;
use touchstone_data::metrics::{self, ClassificationMetrics, MultiLabelMetrics, RegressionMetrics};
use touchstone_data::timing::{time_calls, Latency};
use touchstone_data::transform::Standardizer;
use touchstone_data::{Dataset, Sample, Signal};

/// One sample's prediction (a JSON line of `predict`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Prediction {
    /// The predicted class's name.
    pub class: String,
    /// Its index in the class list.
    pub class_index: usize,
    /// Every class's probability, in class order.
    pub probabilities: Vec<f32>,
    /// Multi-label models: every label with probability ≥ 0.5 (`probabilities` are then the
    /// labels' independent sigmoid outputs, and `class` the most probable label).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub labels: Option<Vec<String>>,
    /// HAPTR2: per-time-step modality weights `[T][M]`; MoE fusion: `[1][M]` gate weights.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub modality_weights: Option<Vec<Vec<f32>>>,
    /// A single-label deep classifier's novelty score (higher is less like its training classes):
    /// its exemplar memory's score where the model's calibration uses it, else the energy of its
    /// logits ([`crate::artifact::Novelty`]). Above the model's calibrated threshold `class` is
    /// `unknown` (`class_index` and `probabilities` stay the known classes').
    #[serde(skip_serializing_if = "Option::is_none")]
    pub novelty: Option<f32>,
    /// The energy of the logits, `−log Σ exp(logit)` (what an exported ONNX graph's `novelty`
    /// output gives).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub energy: Option<f32>,
    /// The window's local outlier factor among the exemplar memory's windows
    /// ([`crate::novelty::MemoryIndex`]; the name is older than the factor), for a model whose
    /// folder has its memory and whose calibration uses it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub memory_distance: Option<f32>,
    /// A stream's prediction: the windows (training strides of stream) `novelty` is the smoothed
    /// score over ([`crate::novelty::StreamNovelty`]), 1 where it is the window's own.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub novelty_windows: Option<usize>,
}

/// The class a prediction above the novelty threshold is given.
pub const UNKNOWN: &str = "unknown";

/// Which implementation runs a model: the fast CPU path (every model has one), or burn's
/// forward pass (kept for comparison and as the reference the fast path is tested against).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Path {
    /// The fast CPU path.
    Fast,
    /// burn's forward pass.
    Burn,
}

/// One prepared array per input: `[T * C]` values and `[T]` padding flags per sample.
pub struct Arrays<'a> {
    /// `[T * C]` values per sample.
    pub xs: Vec<&'a [f32]>,
    /// `[T]` padding flags per sample.
    pub pads: Vec<&'a [bool]>,
    /// Steps per sample.
    pub seq_len: usize,
    /// Channels per step.
    pub channels: usize,
}

impl Arrays<'_> {
    fn tensors(&self, device: &Device) -> (Tensor<3>, Option<Tensor<2, Bool>>) {
        let b = self.xs.len();
        let flat: Vec<f32> = self.xs.iter().flat_map(|x| x.iter().copied()).collect();
        let x = Tensor::<3>::from_data(TensorData::new(flat, [b, self.seq_len, self.channels]), device);
        let any_pad = self.pads.iter().any(|p| p.iter().any(|&v| v));
        let pad = any_pad.then(|| {
            let flat: Vec<bool> = self.pads.iter().flat_map(|p| p.iter().copied()).collect();
            Tensor::<2, Bool>::from_data(TensorData::new(flat, [b, self.seq_len]), device)
        });
        (x, pad)
    }
}

/// Forward on prepared arrays (the signal, then each stream) → (raw outputs `[B][K]`, weights `[B][T][M]`).
fn forward_raw(net: &Classifier, signal: &Arrays, streams: &[Arrays], device: &Device) -> (Tensor<2>, Option<Vec<Vec<Vec<f32>>>>) {
    let (x, pad) = signal.tensors(device);
    let streams = streams.iter().map(|s| s.tensors(device)).collect();
    let (out, weights) = net.forward_batch(crate::batch::Batch { x, pad, streams });
    let weights = weights.map(|w| {
        let [_, t, m] = w.dims();
        let v: Vec<f32> = w.into_data().iter::<f32>().collect();
        v.chunks(t * m).map(|s| s.chunks(m).map(|r| r.to_vec()).collect()).collect()
    });
    (out, weights)
}

fn rows(t: Tensor<2>) -> Vec<Vec<f32>> {
    let k = t.dims()[1];
    let v: Vec<f32> = t.into_data().iter::<f32>().collect();
    v.chunks(k).map(|c| c.to_vec()).collect()
}

/// Forward on prepared single-clock arrays → (probabilities `[B][K]`, weights `[B][T][M]`).
pub fn forward_probs(
    net: &Classifier,
    xs: &[&[f32]],
    pads: &[&[bool]],
    seq_len: usize,
    channels: usize,
    device: &Device,
) -> (Vec<Vec<f32>>, Option<Vec<Vec<Vec<f32>>>>) {
    forward_probs_streams(net, &Arrays { xs: xs.to_vec(), pads: pads.to_vec(), seq_len, channels }, &[], device)
}

/// Forward on prepared arrays with streams → (probabilities `[B][K]`, weights `[B][T][M]`).
pub fn forward_probs_streams(net: &Classifier, signal: &Arrays, streams: &[Arrays], device: &Device) -> (Vec<Vec<f32>>, Option<Vec<Vec<Vec<f32>>>>) {
    let (logits, weights) = forward_raw(net, signal, streams, device);
    (rows(softmax(logits, 1)), weights)
}

fn argmax(p: &[f32]) -> usize {
    p.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).map(|(i, _)| i).unwrap_or(0)
}

/// Standardised, fixed-length arrays of one input (the signal or one stream) of a chunk.
struct Chunk {
    xs: Vec<Vec<f32>>,
    pads: Vec<Vec<bool>>,
    seq_len: usize,
    channels: usize,
}

impl Chunk {
    /// Sample `i` as a fast-path input.
    fn input(&self, i: usize) -> Input<'_> {
        Input { x: &self.xs[i], steps: self.seq_len, valid: self.pads[i].iter().filter(|&&p| !p).count() }
    }

    fn arrays(&self) -> Arrays<'_> {
        Arrays {
            xs: self.xs.iter().map(|v| v.as_slice()).collect(),
            pads: self.pads.iter().map(|v| v.as_slice()).collect(),
            seq_len: self.seq_len,
            channels: self.channels,
        }
    }
}

/// Checks `signals` (sample `first + k` is `signals[k]`) against `names` and prepares them:
/// through the front-end when there is one, then standardised and fixed to `seq_len` steps.
fn prepare_input(
    what: &str,
    signals: &[&Signal],
    names: &[String],
    front_end: Option<&touchstone_data::features::FrontEnd>,
    norm: &Standardizer,
    seq_len: usize,
    first: usize,
) -> Result<Chunk> {
    let c = names.len();
    let mut xs = Vec::with_capacity(signals.len());
    let mut pads = Vec::with_capacity(signals.len());
    for (k, s) in signals.iter().enumerate() {
        let i = first + k;
        if s.channels != c {
            return Err(ModelError::Mismatch(format!("sample {i}: {what} has {} channels, the model expects {c} ({})", s.channels, names.join(","))));
        }
        if let Some(pos) = s.data.iter().position(|v| !v.is_finite()) {
            let at = if what == "the signal" { String::new() } else { format!("{what}: ") };
            return Err(ModelError::Invalid(format!("sample {i}: {at}non-finite value at time step {}, channel `{}`", pos / c, names[pos % c])));
        }
        let (x, p) = match front_end {
            Some(f) => prepare_signal(&f.apply(s, &format!("sample {i}"))?, norm, seq_len)?,
            None => prepare_signal(s, norm, seq_len)?,
        };
        xs.push(x);
        pads.push(p);
    }
    Ok(Chunk { xs, pads, seq_len, channels: norm.mean.len() })
}

impl TrainedModel {
    /// The model predicts a real value.
    pub fn is_regression(&self) -> bool {
        self.manifest.target_scale.is_some()
    }

    /// The samples `first..first + signals.len()` standardised and fixed to the model's lengths:
    /// the signal, then each stream the model reads.
    fn prepare_chunk(&self, signals: &[&Signal], streams: &[&[Signal]], first: usize) -> Result<(Chunk, Vec<Chunk>)> {
        let m = &self.manifest;
        let signal = prepare_input("the signal", signals, &m.channel_names, self.front_end.as_ref(), &m.standardizer, self.net_input().0, first)?;
        let mut inputs = Vec::with_capacity(m.streams.len());
        for (si, st) in m.streams.iter().enumerate() {
            let own: Vec<&Signal> = (first..first + signals.len())
                .map(|i| {
                    streams.get(i).and_then(|s| s.get(si)).ok_or_else(|| {
                        ModelError::Mismatch(format!("sample {i} has no `{}` stream, which the model reads at its own rate", st.stream.name))
                    })
                })
                .collect::<Result<_>>()?;
            inputs.push(prepare_input(
                &format!("stream `{}`", st.stream.name),
                &own,
                &st.stream.channel_names,
                None,
                &st.standardizer,
                st.seq_len,
                first,
            )?);
        }
        Ok((signal, inputs))
    }

    /// Runs burn's forward pass over the samples (signal, streams) in chunks of 256: raw outputs
    /// and modality weights per chunk.
    fn forward_chunks(&self, signals: &[&Signal], streams: &[&[Signal]], mut each: impl FnMut(Tensor<2>, Option<Vec<Vec<Vec<f32>>>>)) -> Result<()> {
        for (ci, chunk) in signals.chunks(256).enumerate() {
            let (signal, inputs) = self.prepare_chunk(chunk, streams, ci * 256)?;
            let arrays: Vec<Arrays> = inputs.iter().map(|c| c.arrays()).collect();
            let (raw, weights) = forward_raw(&self.net, &signal.arrays(), &arrays, &self.device);
            each(raw, weights);
        }
        Ok(())
    }

    /// Runs the fast path over the samples one at a time: `each` gets the network and the
    /// sample's inputs (signal, then streams).
    fn fast_outputs(
        &self,
        fast: &mut FastNet,
        signals: &[&Signal],
        streams: &[&[Signal]],
        mut each: impl FnMut(&mut FastNet, &[Input]),
    ) -> Result<()> {
        for (ci, chunk) in signals.chunks(256).enumerate() {
            let (signal, streams) = self.prepare_chunk(chunk, streams, ci * 256)?;
            let mut inputs = Vec::with_capacity(1 + streams.len());
            for i in 0..chunk.len() {
                inputs.clear();
                inputs.extend(std::iter::once(&signal).chain(&streams).map(|c| c.input(i)));
                each(fast, &inputs);
            }
        }
        Ok(())
    }

    /// Single-clock inputs: an error for a model that also reads streams.
    fn signals_only<'a>(&self, signals: &'a [Signal]) -> Result<Vec<&'a Signal>> {
        if let Some(st) = self.manifest.streams.first() {
            return Err(ModelError::Mismatch(format!(
                "{} also reads the `{}` modality at its own rate: predict whole samples (a data spec), not bare signals",
                self.manifest.model, st.stream.name
            )));
        }
        Ok(signals.iter().collect())
    }

    fn predictions(&self, signals: &[&Signal], streams: &[&[Signal]], path: Path) -> Result<Vec<Prediction>> {
        if self.is_regression() {
            return Err(ModelError::Invalid(format!("{} predicts a real value, not a class", self.manifest.model)));
        }
        let mut out = Vec::with_capacity(signals.len());
        let mut weights = Vec::new();
        match self.on_path(path, |fast| {
            self.fast_outputs(fast, signals, streams, |fast, inputs| {
                let raw = signals[out.len()];
                out.push(self.fast_prediction(fast, inputs, &mut weights, Some(raw)))
            })
        }) {
            Some(done) => done?,
            None => self.forward_chunks(signals, streams, |logits, weights| {
                let raw = rows(logits);
                for (i, logits) in raw.into_iter().enumerate() {
                    let signal = signals[out.len()];
                    out.push(self.prediction(&logits, weights.as_ref().map(|w| w[i].clone()), Some(signal)));
                }
            })?,
        }
        if let Some(i) = out.iter().position(|p| !p.is_finite()) {
            return Err(non_finite(&self.manifest.model, i));
        }
        Ok(out)
    }

    /// The exemplar memory's index (built on first use), when the folder has its memory.
    pub fn memory_index(&self) -> Option<&crate::novelty::MemoryIndex> {
        self.memory_index
            .get_or_init(|| {
                // A calibration on the factor keeps its neighbours; anything else (none yet, the
                // energy, a folder from before the factor) is calibrated with the default.
                let calibrated = self.manifest.novelty.as_ref().filter(|n| n.uses_memory()).and_then(|n| n.memory.as_ref());
                let k = calibrated.map_or(crate::novelty::NEIGHBOURS, |m| m.neighbours);
                self.exemplars.as_ref().and_then(|e| crate::novelty::MemoryIndex::new(e, k))
            })
            .as_ref()
    }

    /// The calibration of the novelty threshold on `samples` (validation windows of known
    /// classes) at false-alarm `rate`: on the memory's score whenever the folder has its memory,
    /// whatever the current calibration (adapt recalibrates a model that may have been
    /// calibrated on the energy alone), with the memory index's neighbours.
    pub fn calibrate_novelty(&self, samples: &[Sample], rate: f64) -> Result<Option<crate::artifact::Novelty>> {
        self.calibrate_novelty_beside_memory(samples, 0..0, rate)
    }

    /// [`calibrate_novelty`](Self::calibrate_novelty), the memory's score also calibrated on the
    /// exemplar windows `memory_windows` (indices into the memory), each scored against the
    /// memory without its recording's windows; those that cannot be (a recording not known, a
    /// class the rest of the memory holds too few windows of) are left out. `adapt` calibrates
    /// so: its validation windows are the new data's alone, and the threshold is asked to let
    /// through the rate of every class's. The energy-only threshold reads `samples` alone (the
    /// network was trained on the memory).
    pub fn calibrate_novelty_beside_memory(
        &self,
        samples: &[Sample],
        memory_windows: std::ops::Range<usize>,
        rate: f64,
    ) -> Result<Option<crate::artifact::Novelty>> {
        let memory = self.memory_index();
        let predictions = self.predict_samples(samples)?;
        let mut factors: Vec<Option<f32>> =
            predictions.iter().zip(samples).map(|(p, s)| p.memory_distance.or_else(|| memory.and_then(|m| m.score(&s.signal)))).collect();
        let neighbours = memory.map_or(crate::novelty::NEIGHBOURS, |m| m.neighbours());
        // Each validation window, and each memory window asked for, scored as a recording the
        // memory never saw would be (one pass: the memory's signatures are computed once).
        let (held_out, exemplar_factors) = match (&self.exemplars, memory) {
            (Some(exemplars), Some(_)) => {
                let own: Vec<Sample> = memory_windows
                    .filter(|&i| i < exemplars.labels.len())
                    .map(|i| Sample {
                        signal: exemplars.signals[i].clone(),
                        target: touchstone_data::Target::Class(exemplars.labels[i]),
                        group: exemplars.recording(i).map(String::from),
                        partition: None,
                        streams: Vec::new(),
                    })
                    .collect();
                let queries: Vec<&Sample> = samples.iter().chain(&own).collect();
                // The memory's own windows have no factor but the one without their recording.
                factors.resize(queries.len(), None);
                let held_out = crate::novelty::score_as_new_recordings(exemplars, neighbours, &queries, &mut factors);
                let own_factors: Vec<f32> = factors.split_off(samples.len()).into_iter().flatten().collect();
                (held_out - own_factors.len(), own_factors)
            }
            _ => (0, Vec::new()),
        };
        let windows: Vec<(f32, Option<f32>)> = predictions.iter().zip(&factors).filter_map(|(p, &f)| p.energy.map(|e| (e, f))).collect();
        let mut novelty = crate::artifact::Novelty::calibrate_windows(&windows, &exemplar_factors, rate, neighbours);
        if let Some(n) = novelty.as_mut().filter(|n| n.uses_memory()) {
            n.held_out_recording_samples = held_out + n.exemplar_samples;
        }
        // The stream's smoothed score, where every window has the memory's factor (all the
        // samples scored, so the runs are the samples' own).
        if let Some(n) = novelty.as_mut().filter(|n| n.uses_memory() && windows.len() == samples.len()) {
            let factors: Option<Vec<f32>> = windows.iter().map(|w| w.1).collect();
            let signals: Vec<&Signal> = samples.iter().map(|s| &s.signal).collect();
            n.stream = factors.and_then(|f| crate::novelty::StreamNovelty::calibrate(&signals, &f, n.threshold));
        }
        Ok(novelty)
    }

    /// Whether predictions measure the memory's score: when the calibration uses it, and while
    /// there is no calibration yet (`train` calibrates on it); an energy-only calibration skips
    /// the scan.
    fn scores_memory(&self) -> bool {
        self.manifest.novelty.as_ref().is_none_or(|n| n.uses_memory())
    }

    /// Probabilities (softmax, or per-label sigmoid) and the class or label set of raw outputs;
    /// `raw`, the window as a caller sent it, gives the memory's novelty score.
    fn prediction(&self, logits: &[f32], modality_weights: Option<Vec<Vec<f32>>>, raw: Option<&Signal>) -> Prediction {
        let multi = self.manifest.multi_label;
        let names = &self.manifest.class_names;
        let p: Vec<f32> = if multi {
            logits.iter().map(|&v| 1.0 / (1.0 + (-v).exp())).collect()
        } else {
            let max = logits.iter().fold(f32::NEG_INFINITY, |m, &v| m.max(v));
            let e: Vec<f32> = logits.iter().map(|&v| (v - max).exp()).collect();
            let sum: f32 = e.iter().sum();
            e.into_iter().map(|v| v / sum).collect()
        };
        let k = argmax(&p);
        let energy = (!multi).then(|| crate::artifact::Novelty::energy(logits));
        let memory_distance = match (energy, raw) {
            (Some(_), Some(raw)) if self.scores_memory() => self.memory_index().and_then(|m| m.score(raw)),
            _ => None,
        };
        let (novelty, unknown) = match (energy, &self.manifest.novelty) {
            (Some(e), Some(n)) => {
                let (score, threshold) = n.judge(e, memory_distance);
                (Some(score), self.unknown && score > threshold)
            }
            (e, None) => (e, false),
            (None, Some(_)) => (None, false),
        };
        Prediction {
            class: if unknown { UNKNOWN.to_string() } else { names[k].clone() },
            class_index: k,
            labels: multi.then(|| p.iter().zip(names).filter(|(&v, _)| v >= 0.5).map(|(_, n)| n.clone()).collect()),
            probabilities: p,
            modality_weights,
            novelty,
            energy,
            memory_distance,
            novelty_windows: None,
        }
    }

    /// A copy of this model's fast CPU path.
    pub fn fast(&self) -> Result<FastNet> {
        self.with_fast(|f| f.clone())
    }

    /// `f` on the fast network when `path` asks for it; `None`: take burn's path (also the
    /// stand-in should a network ever have no fast path).
    fn on_path<R>(&self, path: Path, f: impl FnOnce(&mut FastNet) -> R) -> Option<R> {
        match path {
            Path::Fast => self.with_fast(f).ok(),
            Path::Burn => None,
        }
    }

    /// Runs `f` on this model's fast network: the one kept on the model (built on first use)
    /// when no other thread holds it, else a fresh one.
    fn with_fast<R>(&self, f: impl FnOnce(&mut FastNet) -> R) -> Result<R> {
        match self.fast.try_lock() {
            Ok(mut kept) => match kept.get_or_insert_with(|| FastNet::from_classifier(&self.net).map_err(|e| e.to_string())) {
                Ok(net) => Ok(f(net)),
                Err(e) => Err(ModelError::Invalid(e.clone())),
            },
            Err(_) => Ok(f(&mut FastNet::from_classifier(&self.net)?)),
        }
    }

    /// One sample's inputs through the fast path: probabilities, class and the modality weights
    /// (HAPTR2 per step, the MoE gate), `weights` being the reusable buffer they land in.
    fn fast_prediction(&self, fast: &mut FastNet, inputs: &[Input], weights: &mut Vec<f32>, raw: Option<&Signal>) -> Prediction {
        let n_mod = fast.weight_width();
        let logits = fast.forward(inputs[0], &inputs[1..], (n_mod > 0).then_some(&mut *weights)).to_vec();
        let w = (n_mod > 0).then(|| weights.chunks(n_mod).map(|r| r.to_vec()).collect());
        self.prediction(&logits, w, raw)
    }

    /// Predicts raw (unstandardised) signals with this model's channels.
    pub fn predict(&self, signals: &[Signal]) -> Result<Vec<Prediction>> {
        self.predictions(&self.signals_only(signals)?, &[], Path::Fast)
    }

    /// Class probabilities only, `n × classes` row-major, on the fast path: no class names, no
    /// modality weights (HAPTR2 would compute and copy T × M of them per sample) — the Python
    /// package's `predict_proba`, whose per-call cost is all overhead but the forward pass.
    pub fn predict_proba(&self, signals: &[Signal]) -> Result<Vec<f32>> {
        if self.is_regression() || self.manifest.multi_label {
            return Ok(self.predict(signals)?.into_iter().flat_map(|p| p.probabilities).collect());
        }
        let signals = self.signals_only(signals)?;
        let mut out = Vec::with_capacity(signals.len() * self.manifest.class_names.len());
        let on_fast = self.with_fast(|fast| {
            self.fast_outputs(fast, &signals, &[], |fast, inputs| {
                let logits = fast.forward(inputs[0], &inputs[1..], None);
                let max = logits.iter().fold(f32::NEG_INFINITY, |m, &v| m.max(v));
                let start = out.len();
                out.extend(logits.iter().map(|&v| (v - max).exp()));
                let sum: f32 = out[start..].iter().sum();
                out[start..].iter_mut().for_each(|v| *v /= sum);
            })
        });
        match on_fast {
            Ok(done) => done?,
            // A network without a fast path: burn's forward pass.
            Err(_) => return Ok(self.predictions(&signals, &[], Path::Burn)?.into_iter().flat_map(|p| p.probabilities).collect()),
        }
        if let Some(i) = out.iter().position(|v| !v.is_finite()) {
            return Err(non_finite(&self.manifest.model, i / self.manifest.class_names.len().max(1)));
        }
        Ok(out)
    }

    /// As [`predict`](Self::predict) on the chosen path (`Path::Burn` for burn's forward pass).
    pub fn predict_on(&self, signals: &[Signal], path: Path) -> Result<Vec<Prediction>> {
        self.predictions(&self.signals_only(signals)?, &[], path)
    }

    /// Predicts whole samples: the signal and, for a model that reads them, the streams.
    pub fn predict_samples(&self, samples: &[Sample]) -> Result<Vec<Prediction>> {
        let signals: Vec<&Signal> = samples.iter().map(|s| &s.signal).collect();
        let streams: Vec<&[Signal]> = samples.iter().map(|s| s.streams.as_slice()).collect();
        self.predictions(&signals, &streams, Path::Fast)
    }

    /// A regression model's predictions, in the target's units.
    pub fn predict_values(&self, signals: &[Signal]) -> Result<Vec<f64>> {
        self.predict_values_on(signals, Path::Fast)
    }

    /// As [`predict_values`](Self::predict_values) on the chosen path.
    pub fn predict_values_on(&self, signals: &[Signal], path: Path) -> Result<Vec<f64>> {
        let scale = self
            .manifest
            .target_scale
            .ok_or_else(|| ModelError::Invalid(format!("{} is a classifier: it predicts classes, not values", self.manifest.model)))?;
        let mut out = Vec::with_capacity(signals.len());
        let signals = self.signals_only(signals)?;
        match self.on_path(path, |fast| {
            self.fast_outputs(fast, &signals, &[], |fast, inputs| out.push(scale.restore(fast.forward(inputs[0], &inputs[1..], None)[0] as f64)))
        }) {
            Some(done) => done?,
            None => self.forward_chunks(&signals, &[], |raw, _| out.extend(rows(raw).into_iter().map(|r| scale.restore(r[0] as f64))))?,
        }
        if let Some(i) = out.iter().position(|v| !v.is_finite()) {
            return Err(non_finite(&self.manifest.model, i));
        }
        Ok(out)
    }

    /// MAE, MAPE, RMSE on a dataset with real targets, and the (truth, prediction) pairs.
    pub fn evaluate_regression(&self, ds: &Dataset) -> Result<(RegressionMetrics, Vec<(f64, f64)>)> {
        self.check_compatible(ds)?;
        let truth = ds.real_targets()?;
        let signals: Vec<Signal> = ds.samples.iter().map(|s| s.signal.clone()).collect();
        let pairs: Vec<(f64, f64)> = truth.into_iter().zip(self.predict_values(&signals)?).collect();
        Ok((metrics::regression(&pairs), pairs))
    }

    /// AUC-ROC etc. on a multi-label dataset (its label names must be the model's).
    pub fn evaluate_multilabel(&self, ds: &Dataset) -> Result<MultiLabelMetrics> {
        self.check_compatible(ds)?;
        if !self.manifest.multi_label {
            return Err(ModelError::Mismatch(format!("{} predicts one class per sample, not label sets", self.manifest.model)));
        }
        if ds.class_names != self.manifest.class_names {
            return Err(ModelError::Mismatch(format!(
                "the data's labels ({}) are not the model's ({})",
                ds.class_names.join(", "),
                self.manifest.class_names.join(", ")
            )));
        }
        let truth = ds.label_sets()?;
        let probs: Vec<Vec<f32>> = self.predict_samples(&ds.samples)?.into_iter().map(|p| p.probabilities).collect();
        Ok(metrics::multilabel(&truth, &probs, &self.manifest.class_names))
    }

    /// Accuracy etc. on a labelled dataset (its class names must be the model's).
    pub fn evaluate(&self, ds: &Dataset) -> Result<ClassificationMetrics> {
        self.check_compatible(ds)?;
        let truth = align_labels(ds, &self.manifest.class_names)?;
        let pred: Vec<usize> = self.predict_samples(&ds.samples)?.into_iter().map(|p| p.class_index).collect();
        Ok(metrics::classification(&truth, &pred, &self.manifest.class_names))
    }

    /// Single-sample latency (µs) over `calls` timed calls after `warmup`, on this input shape,
    /// of the path predictions take (the fast one).
    pub fn latency(&self, calls: usize, warmup: usize) -> Latency {
        match self.on_path(Path::Fast, |fast| crate::fast::latency(fast, &self.input_shapes(), calls, warmup)) {
            Some(lat) => lat,
            None => latency_with_streams(&self.net, self.net_input(), &self.stream_shapes(), &self.device, calls, warmup),
        }
    }

    /// `(steps, channels)` of the signal, then of each stream.
    pub fn input_shapes(&self) -> Vec<(usize, usize)> {
        std::iter::once(self.net_input()).chain(self.stream_shapes()).collect()
    }
}

/// A NaN or infinite output is an error, never a printed class or a scored value.
fn non_finite(model: &str, sample: usize) -> ModelError {
    ModelError::Invalid(format!("{model}: the output for sample {sample} is not finite (NaN or infinite): the model or its inputs are broken"))
}

impl Prediction {
    /// Every probability and modality weight is a finite number.
    pub fn is_finite(&self) -> bool {
        self.probabilities.iter().all(|p| p.is_finite()) && self.modality_weights.iter().flatten().flatten().all(|w| w.is_finite())
    }
}

/// Maps a dataset's labels onto the model's class list; unknown classes are an error.
pub fn align_labels(ds: &Dataset, classes: &[String]) -> Result<Vec<usize>> {
    let labels = ds.labels()?;
    labels
        .iter()
        .map(|&l| {
            let name = &ds.class_names[l];
            classes
                .iter()
                .position(|c| c == name)
                .ok_or_else(|| ModelError::Mismatch(format!("class `{name}` in the data is not one the model knows ({})", classes.join(", "))))
        })
        .collect()
}

/// Median and p99 single-sample latency, in µs, of a forward pass on a `(t, c)` signal and streams
/// of `(steps, channels)` (inputs prepared in advance, output read back, as a caller would use it).
pub fn latency_with_streams(
    net: &Classifier,
    (t, c): (usize, usize),
    streams: &[(usize, usize)],
    device: &Device,
    calls: usize,
    warmup: usize,
) -> Latency {
    let fill = |n: usize| -> Vec<f32> { (0..n).map(|i| ((i * 7919) % 1000) as f32 / 500.0 - 1.0).collect() };
    let x = fill(t * c);
    let pad = vec![false; t];
    let sx: Vec<Vec<f32>> = streams.iter().map(|&(st, sc)| fill(st * sc)).collect();
    let sp: Vec<Vec<bool>> = streams.iter().map(|&(st, _)| vec![false; st]).collect();
    time_calls(calls, warmup, || {
        let signal = Arrays { xs: vec![&x], pads: vec![&pad], seq_len: t, channels: c };
        let own: Vec<Arrays> =
            streams.iter().enumerate().map(|(k, &(st, sc))| Arrays { xs: vec![&sx[k]], pads: vec![&sp[k]], seq_len: st, channels: sc }).collect();
        let (p, _) = forward_probs_streams(net, &signal, &own, device);
        std::hint::black_box(p);
    })
}

/// Samples per second at batch size `batch`, best of `reps` batches, on a `(t, c)` signal and
/// streams of `(steps, channels)`.
pub fn throughput_with_streams(
    net: &Classifier,
    (t, c): (usize, usize),
    streams: &[(usize, usize)],
    device: &Device,
    batch: usize,
    reps: usize,
) -> f64 {
    let fill = |n: usize| -> Vec<f32> { (0..n).map(|i| ((i * 7919) % 1000) as f32 / 500.0 - 1.0).collect() };
    let x = fill(batch * t * c);
    let pad = vec![false; t];
    let sx: Vec<Vec<f32>> = streams.iter().map(|&(st, sc)| fill(batch * st * sc)).collect();
    let sp: Vec<Vec<bool>> = streams.iter().map(|&(st, _)| vec![false; st]).collect();
    fn arrays<'a>(data: &'a [f32], pad: &'a [bool], steps: usize, channels: usize, batch: usize) -> Arrays<'a> {
        let n = steps * channels;
        // A model may read streams only (no signal channels): empty rows, one per sample.
        let xs = if n == 0 { vec![&data[..0]; batch] } else { data.chunks(n).take(batch).collect() };
        Arrays { xs, pads: (0..batch).map(|_| pad).collect(), seq_len: steps, channels }
    }
    let mut best = f64::INFINITY;
    for _ in 0..reps + 1 {
        let start = Instant::now();
        let signal = arrays(&x, &pad, t, c, batch);
        let own: Vec<Arrays> = streams.iter().enumerate().map(|(k, &(st, sc))| arrays(&sx[k], &sp[k], st, sc, batch)).collect();
        std::hint::black_box(forward_probs_streams(net, &signal, &own, device));
        best = best.min(start.elapsed().as_secs_f64());
    }
    batch as f64 / best
}

impl TrainedModel {
    /// The `(steps, channels)` of each stream the model reads.
    pub fn stream_shapes(&self) -> Vec<(usize, usize)> {
        self.manifest.streams.iter().map(|s| (s.seq_len, s.stream.channel_names.len())).collect()
    }

    /// Samples per second at batch size `batch` (best of `reps`), streams included, on the
    /// path predictions take (the fast one).
    pub fn throughput(&self, batch: usize, reps: usize) -> f64 {
        match self.on_path(Path::Fast, |fast| crate::fast::throughput(fast, &self.input_shapes(), batch, reps)) {
            Some(thr) => thr,
            None => throughput_with_streams(&self.net, self.net_input(), &self.stream_shapes(), &self.device, batch, reps),
        }
    }
}

/// HAPTR models behind the same trait as the classical baselines (`compare` uses it).
impl touchstone_data::learn::Predict for TrainedModel {
    fn predict(&self, signals: &[Signal]) -> touchstone_data::Result<Vec<usize>> {
        TrainedModel::predict(self, signals)
            .map(|p| p.into_iter().map(|p| p.class_index).collect())
            .map_err(|e| touchstone_data::DataError::invalid(e.to_string()))
    }
    fn n_params(&self) -> usize {
        self.params()
    }
}

/// Regression models behind the same trait as the classical regressors.
impl touchstone_data::learn::PredictValue for TrainedModel {
    fn predict_values(&self, signals: &[Signal]) -> touchstone_data::Result<Vec<f64>> {
        TrainedModel::predict_values(self, signals).map_err(|e| touchstone_data::DataError::invalid(e.to_string()))
    }
    fn n_params(&self) -> usize {
        self.params()
    }
}

/// Classifies the window of the last T rows of a stream (one row per time step): rows are
/// standardised as they arrive into a ring buffer, and a window costs one copy into a
/// preallocated buffer plus the model's forward pass (a deep model's fast path, or the classical
/// method). It holds the model as `&AnyModel` or, to outlive the caller's borrow (the Python
/// package's `Stream`), as `Arc<AnyModel>`.
pub struct WindowClassifier<M: std::borrow::Borrow<AnyModel>> {
    owner: M,
    /// A deep model's fast path (None for a classical model).
    fast: Option<FastNet>,
    ring: Vec<f32>,
    /// The raw rows beside a standardised `ring`, for a model whose novelty score reads the
    /// window as sent (its memory distance); empty otherwise.
    raw_ring: Vec<f32>,
    /// Where the next row goes (and, once full, the oldest row).
    next: usize,
    filled: usize,
    window: Vec<f32>,
    weights: Vec<f32>,
    /// Rows pushed since the start (the stream's clock for the smoother).
    step: u64,
    /// The smoothed novelty score of a model with a stream calibration (None: each window
    /// judged alone).
    smoother: Option<crate::novelty::NoveltySmoother>,
}

impl<M: std::borrow::Borrow<AnyModel>> WindowClassifier<M> {
    /// A sliding-window classifier over the model `owner` (a raw model, no front-end state yet).
    pub fn new(owner: M) -> Result<WindowClassifier<M>> {
        Self::build(owner, true)
    }

    /// A classifier that only judges recorded windows ([`judge_recorded`](Self::judge_recorded)):
    /// it takes no rows, so it builds no fast path and asks for no single clock of rows. `novelty_window` and `option` as in
    /// [`with_novelty_window`](Self::with_novelty_window).
    pub fn for_recorded(owner: M, novelty_window: Option<usize>, option: &str) -> Result<WindowClassifier<M>> {
        Self::build(owner, false)?.smoothing_over(novelty_window, option)
    }

    /// `live`: rows will be pushed and classified (one clock and the fast path needed).
    fn build(owner: M, live: bool) -> Result<WindowClassifier<M>> {
        let any = owner.borrow();
        if any.is_regression() {
            return Err(ModelError::Invalid(format!("{} predicts a real value: streaming classifies", any.name())));
        }
        let fast = match any {
            AnyModel::Deep(_) if !live => None,
            AnyModel::Deep(model) => {
                if let Some(st) = model.manifest.streams.first() {
                    return Err(ModelError::Mismatch(format!(
                        "{} also reads `{}` at its own rate; a stream of rows has one clock",
                        model.manifest.model, st.stream.name
                    )));
                }
                Some(model.fast().map_err(|e| ModelError::Invalid(format!("{}: {e} (streaming needs one)", model.manifest.model)))?)
            }
            AnyModel::Classical(_) => None,
        };
        let n = any.seq_len() * any.channel_names().len();
        // With a front-end, the ring holds raw rows: the window goes through the same front-end
        // and standardiser calls as an offline sample.
        let raw_ring = match any {
            AnyModel::Deep(m) if m.manifest.features.is_none() && m.scores_memory() && m.memory_index().is_some() => vec![0.0; n],
            _ => Vec::new(),
        };
        let mut classifier = WindowClassifier {
            owner,
            fast,
            ring: vec![0.0; n],
            raw_ring,
            next: 0,
            filled: 0,
            window: vec![0.0; n],
            weights: Vec::new(),
            step: 0,
            smoother: None,
        };
        if classifier.stream_calibration().is_some() {
            classifier.set_novelty_window(crate::novelty::DEFAULT_STREAM_SPAN)?;
        }
        Ok(classifier)
    }

    /// The model's calibration of the smoothed stream score, where it has one and its
    /// predictions measure the memory's factor.
    fn stream_calibration(&self) -> Option<&crate::novelty::StreamNovelty> {
        match self.owner.borrow() {
            AnyModel::Deep(m) if !self.raw_ring.is_empty() || m.manifest.features.is_some() => {
                m.manifest.novelty.as_ref().filter(|n| n.uses_memory() && m.memory_index().is_some()).and_then(|n| n.stream.as_ref())
            }
            _ => None,
        }
    }

    /// [`new`](Self::new), its novelty score smoothed over `novelty_window` training strides
    /// where one is asked for ([`set_novelty_window`](Self::set_novelty_window); `None`: the
    /// model's default span); `option` names what asked in the error (`--novelty-window`, a
    /// Python argument).
    pub fn with_novelty_window(owner: M, novelty_window: Option<usize>, option: &str) -> Result<WindowClassifier<M>> {
        Self::new(owner)?.smoothing_over(novelty_window, option)
    }

    /// This classifier with the novelty window asked for, where one is; `option` names the asker.
    fn smoothing_over(mut self, novelty_window: Option<usize>, option: &str) -> Result<WindowClassifier<M>> {
        if let Some(n) = novelty_window {
            self.set_novelty_window(n).map_err(|e| ModelError::Invalid(format!("{option}: {e}")))?;
        }
        Ok(self)
    }

    /// Smooths the novelty score over `windows` training strides of stream
    /// ([`crate::novelty::StreamNovelty`]), or judges each window alone (1).
    pub fn set_novelty_window(&mut self, windows: usize) -> Result<()> {
        self.smoother = match (windows, self.stream_calibration()) {
            (1, _) => None,
            (n, Some(c)) => Some(crate::novelty::NoveltySmoother::new(c.stride_steps, n).map_err(ModelError::Invalid)?),
            (0, None) => return Err(ModelError::Invalid("a novelty window of 0: expected 1 (each window alone) or more".into())),
            (n, None) => {
                return Err(ModelError::Invalid(format!(
                    "a novelty window of {n}: {} has no stream calibration of its memory score (its validation windows were not runs of one stride, or the folder predates it): only 1",
                    self.owner.borrow().name()
                )))
            }
        };
        Ok(())
    }

    /// The span the novelty score is smoothed over at most (1: each window alone).
    pub fn novelty_window(&self) -> usize {
        self.smoother.as_ref().map_or(1, |s| s.span())
    }

    /// Forgets every row held (a gap in the stream: no window spans it), and the scores the
    /// novelty was smoothed over.
    pub fn reset(&mut self) {
        self.next = 0;
        self.filled = 0;
        if let Some(s) = self.smoother.as_mut() {
            s.reset();
        }
    }

    /// The model's channels: what each row holds, in order.
    pub fn channels(&self) -> &[String] {
        self.owner.borrow().channel_names()
    }

    /// Adds one raw row (the model's channels, in order); true once a whole window is held.
    pub fn push(&mut self, row: &[f32]) -> Result<bool> {
        let any = self.owner.borrow();
        let names = any.channel_names();
        let c = names.len();
        if row.len() != c {
            return Err(ModelError::Mismatch(format!("a row has {} values, the model expects {c} ({})", row.len(), names.join(","))));
        }
        if let Some(k) = row.iter().position(|v| !v.is_finite()) {
            return Err(ModelError::Invalid(format!("non-finite value in channel `{}`", names[k])));
        }
        // The ring holds standardised rows, or raw ones for a deep model's front-end.
        let standardizer = match any {
            AnyModel::Deep(m) => m.manifest.features.is_none().then_some(&m.manifest.standardizer),
            AnyModel::Classical(m) => Some(&m.manifest.standardizer),
        };
        if !self.raw_ring.is_empty() {
            self.raw_ring[self.next * c..(self.next + 1) * c].copy_from_slice(row);
        }
        let dst = &mut self.ring[self.next * c..(self.next + 1) * c];
        match standardizer {
            None => dst.copy_from_slice(row),
            Some(st) => {
                for (k, (d, &v)) in dst.iter_mut().zip(row).enumerate() {
                    // The same expression as `Standardizer::apply`, so a window equals its offline copy.
                    *d = (v - st.mean[k]) / st.std[k];
                }
            }
        }
        let t = any.seq_len();
        self.next = (self.next + 1) % t;
        self.filled = (self.filled + 1).min(t);
        self.step += 1;
        Ok(self.filled == t)
    }

    /// The class of the current window (the last T rows, oldest first).
    pub fn classify(&mut self) -> Result<Prediction> {
        let any = self.owner.borrow();
        let (t, c) = (any.seq_len(), any.channel_names().len());
        if self.filled < t {
            return Err(ModelError::Invalid(format!("{} of {t} rows so far: no whole window yet", self.filled)));
        }
        let split = self.next * c;
        self.window[..t * c - split].copy_from_slice(&self.ring[split..]);
        self.window[t * c - split..].copy_from_slice(&self.ring[..split]);
        let p = match (any, self.fast.as_mut()) {
            (AnyModel::Deep(model), Some(fast)) if model.manifest.features.is_some() => {
                let raw = Signal::new(self.window.clone(), c);
                let chunk = model.prepare_chunk(&[&raw], &[], 0)?;
                model.fast_prediction(fast, &[chunk.0.input(0)], &mut self.weights, Some(&raw))
            }
            (AnyModel::Deep(model), Some(fast)) => {
                let input = Input { x: &self.window, steps: t, valid: t };
                // The memory distance reads the window as the caller sent it (the raw ring, in
                // order), only for a model with its memory.
                let raw = (!self.raw_ring.is_empty()).then(|| {
                    let mut raw = self.raw_ring[split..].to_vec();
                    raw.extend_from_slice(&self.raw_ring[..split]);
                    Signal::new(raw, c)
                });
                model.fast_prediction(fast, &[input], &mut self.weights, raw.as_ref())
            }
            (AnyModel::Classical(model), _) => model.predict_standardised(&[Signal::new(self.window.clone(), c)])?.remove(0),
            (AnyModel::Deep(model), None) => {
                return Err(ModelError::Invalid(format!("{}: a classifier made to judge recorded windows takes no rows", model.manifest.model)))
            }
        };
        if !p.is_finite() {
            return Err(non_finite(any.name(), 0));
        }
        let mut p = p;
        self.smooth(&mut p);
        Ok(p)
    }

    /// Judges `p`, the window ending at the stream's current step, on the novelty score smoothed
    /// over the windows before it (where the model smooths).
    fn smooth(&mut self, p: &mut Prediction) {
        p.novelty_windows = p.novelty.map(|_| 1);
        if let (Some(smoother), Some(factor), AnyModel::Deep(model)) = (self.smoother.as_mut(), p.memory_distance, self.owner.borrow()) {
            // The per-window threshold (the stream calibration's reason says why).
            if let Some(threshold) = model.manifest.novelty.as_ref().map(|n| n.threshold) {
                let (score, windows) = smoother.observe(self.step, factor);
                p.novelty = Some(score);
                p.novelty_windows = Some(windows);
                // The name changes only where the smoothed score decides otherwise than the window's.
                let unknown = model.unknown && score > threshold;
                if unknown != (p.class == UNKNOWN) {
                    p.class = if unknown { UNKNOWN.to_string() } else { model.manifest.class_names[p.class_index].clone() };
                }
            }
        }
    }

    /// Judges the predictions of recorded windows (`samples`, in recording order, as a data
    /// spec loads a run) as this stream would have judged them: consecutive samples whose
    /// windows overlap, one a whole number of steps after the other, are one run and their
    /// novelty scores are smoothed over it; anything else (another recording, a gap, a sample
    /// of its own) starts afresh, so separate samples are judged alone. Forgets any rows pushed.
    pub fn judge_recorded(&mut self, samples: &[touchstone_data::Sample], predictions: &mut [Prediction]) {
        self.reset();
        let mut previous: Option<&touchstone_data::Sample> = None;
        for (s, p) in samples.iter().zip(predictions) {
            let shift = previous.filter(|q| q.group == s.group).and_then(|q| crate::novelty::stride_between(&q.signal, &s.signal));
            match shift {
                Some(steps) => self.step += steps as u64,
                None => {
                    if let Some(smoother) = self.smoother.as_mut() {
                        smoother.reset();
                    }
                    self.step += 1;
                }
            }
            self.smooth(p);
            previous = Some(s);
        }
    }
}
