//! A trained model is one directory: `model.bpk` (burn's native burnpack weights) and
//! `model.json` (architecture, channel/modality/class names, normalisation statistics,
//! training configuration and history). `save` writes each file atomically; the experiments
//! write a model and its report as one commit (`touchstone_data::io::commit_folder`), which
//! `load` completes first if a crash interrupted it.

use crate::registry::ModelConfig;
use crate::train::{EpochRecord, TrainConfig};
use crate::Classifier;
use crate::{ModelError, Result};
use burn::module::Module;
use burn::tensor::Device;
use serde::{Deserialize, Serialize};
use std::path::Path;
use touchstone_data::features::Features;
use touchstone_data::io::{with_temp_then_rename, write_json_atomic};
use touchstone_data::transform::{Standardizer, TargetScale};
use touchstone_data::{Dataset, Modality, Stream};

/// The manifest's file name in a model folder.
pub const MANIFEST: &str = "model.json";
/// The weights' file name in a model folder.
pub const WEIGHTS: &str = "model.bpk";
/// The manifest format this build writes.
pub const FORMAT_VERSION: u32 = 1;

/// `model.json`: everything needed to rebuild, feed and trust a trained model.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Manifest {
    /// The manifest format ([`FORMAT_VERSION`]).
    pub format_version: u32,
    /// Contract model name, e.g. `haptr2-light`.
    pub model: String,
    /// The network's hyper-parameters.
    pub config: ModelConfig,
    /// Names of the raw channels a caller sends, in order.
    pub channel_names: Vec<String>,
    /// The modalities over the channels.
    pub modalities: Vec<Modality>,
    /// Class (or label) names, in output order.
    pub class_names: Vec<String>,
    /// The training split's per-channel standardisation.
    pub standardizer: Standardizer,
    /// How it was trained.
    pub train: TrainConfig,
    /// Every epoch's losses and accuracies.
    pub history: Vec<EpochRecord>,
    /// The epoch whose weights were kept.
    pub best_epoch: usize,
    /// The data spec it was trained on.
    pub data_spec: String,
    /// Training throughput (forward + backward + step).
    pub train_samples_per_s: f64,
    /// Training wall time, s.
    pub train_s: f64,
    /// The engine that ran the training steps (`fast` or `burn`; manifests written before the
    /// fast engine existed were all trained on burn).
    #[serde(default = "burn_engine")]
    pub engine: String,
    /// Trainable parameters.
    pub params: usize,
    /// Fraction held out as the test set when the data had no own split (so `eval` can
    /// reproduce it).
    #[serde(default)]
    pub holdout_fraction: Option<f64>,
    /// SHA-256 of `model.bpk` (hex), written by `save` and checked by `load`: a corrupted or
    /// swapped weights file is refused instead of silently predicting something else. Manifests
    /// written before it existed load without the check.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weights_sha256: Option<String>,
    /// Regression models: the training split's target scale (outputs are mapped back with it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_scale: Option<TargetScale>,
    /// A multi-label model: sigmoid outputs, one per label (`class_names` are the labels).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub multi_label: bool,
    /// Modalities read at their own rates (fusion models), in the data's stream order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub streams: Vec<StreamInput>,
    /// A feature front-end between the raw rows and the network (`--features`): `channel_names`
    /// are then the raw channels a caller sends, while `standardizer`, `modalities` and the
    /// config are over the front-end's output.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub features: Option<FeatureInput>,
    /// A single-label classifier's novelty calibration: predictions whose novelty score is above
    /// its threshold are called `unknown` (manifests written before it existed: no threshold,
    /// every prediction a known class).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub novelty: Option<Novelty>,
    /// A single-label classifier's exemplar memory (`exemplars.safetensors`): raw training windows
    /// `touchstone adapt` replays so the classes it knew are not forgotten (manifests written
    /// before it existed: none, and adapt refuses the folder).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub exemplars: Option<crate::adapt::ExemplarMemory>,
    /// The adaptations the model went through, oldest first (`touchstone adapt`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub adaptations: Vec<crate::adapt::Adaptation>,
}

/// How a classifier says "not a class I know" (issue 35). With its exemplar memory, the score
/// is the window's local outlier factor among the memory's windows (`memory-lof`,
/// [`crate::novelty`]); without one, the energy of its logits, `−log Σ_k exp(logit_k)` (Liu et
/// al., NeurIPS 2020). Both are higher for inputs unlike the training classes. The threshold is
/// the score that [`Novelty::DEFAULT_FALSE_ALARM_RATE`] of the validation split (known classes,
/// never trained on) exceeds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Novelty {
    /// The score: `memory-lof` (with [`memory`](Self::memory)) or `energy`; `energy+memory` in
    /// folders written before the factor, judged on the energy alone.
    pub score: String,
    /// Scores above it are `unknown`.
    pub threshold: f32,
    /// The share of validation windows the threshold was set to let through as `unknown`.
    pub false_alarm_rate: f64,
    /// Validation windows it was calibrated on.
    pub calibration_samples: usize,
    /// Of those, the windows scored against the memory without the windows of their own
    /// recording (a run cut into partitions: [`touchstone_data::Sample::recording`]), as another
    /// day's run of known ground would be ([`crate::novelty::score_as_new_recordings`]); 0 where
    /// none shares a recording with the memory, and in folders written before.
    #[serde(default)]
    pub held_out_recording_samples: usize,
    /// Of those, windows of the exemplar memory itself (`adapt`, whose validation windows are
    /// the new data's alone, calibrates on the known classes' memory windows too, each without
    /// its recording: [`TrainedModel::calibrate_novelty_beside_memory`]); 0 for `train`.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub exemplar_samples: usize,
    /// The memory score's neighbours and the energy-only threshold (scores `memory-lof` and
    /// `energy+memory`; manifests written before the memory existed: none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub memory: Option<crate::novelty::MemoryNovelty>,
    /// A stream's smoothed memory score and its thresholds per span (folders whose validation
    /// windows came in runs; older ones: none, and a stream judges each window alone).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stream: Option<crate::novelty::StreamNovelty>,
}

impl Novelty {
    /// The false-alarm rate a threshold is calibrated to unless asked otherwise.
    pub const DEFAULT_FALSE_ALARM_RATE: f64 = 0.05;

    /// The energy score of one sample's logits (computed in f64 around the largest logit).
    pub fn energy(logits: &[f32]) -> f32 {
        let max = logits.iter().fold(f32::NEG_INFINITY, |m, &v| m.max(v)) as f64;
        let sum: f64 = logits.iter().map(|&v| (v as f64 - max).exp()).sum();
        -(max + sum.ln()) as f32
    }

    /// The calibration on validation windows (known classes) given as `(energy, memory
    /// score)`: the memory's where every window has one and there are enough of them for a
    /// quantile ([`crate::novelty::MIN_CALIBRATION_WINDOWS`]), else the energy alone. `None`
    /// without windows or with a non-finite score. `neighbours`: those of the factor that gave
    /// the memory's scores.
    /// `exemplar_scores`: memory scores of known windows without an energy (the memory's own,
    /// [`Novelty::exemplar_samples`]) that join the memory's quantile.
    pub fn calibrate_windows(windows: &[(f32, Option<f32>)], exemplar_scores: &[f32], rate: f64, neighbours: usize) -> Option<Novelty> {
        let energy_only = Self::calibrate(windows.iter().map(|w| w.0).collect(), rate)?;
        let scores = windows.iter().map(|w| w.1).collect::<Option<Vec<f32>>>();
        let Some(scores) = scores.filter(|d| d.len() >= crate::novelty::MIN_CALIBRATION_WINDOWS) else {
            return Some(energy_only);
        };
        let calibration_samples = scores.len() + exemplar_scores.len();
        // A non-finite memory score: the energy alone.
        let Some(threshold) = quantile_threshold(scores.into_iter().chain(exemplar_scores.iter().copied()).collect(), rate) else {
            return Some(energy_only);
        };
        let memory = crate::novelty::MemoryNovelty::new(neighbours, energy_only.threshold);
        Some(Novelty {
            score: MEMORY_SCORE.into(),
            threshold,
            calibration_samples,
            exemplar_samples: exemplar_scores.len(),
            memory: Some(memory),
            ..energy_only
        })
    }

    /// The energy-only calibration: the threshold that at most `rate` of `scores` (energies of
    /// validation windows of the known classes) exceed, the ⌈(1 − rate)·n⌉-th smallest. `None`
    /// without scores or with a non-finite one.
    pub fn calibrate(scores: Vec<f32>, rate: f64) -> Option<Novelty> {
        let n = scores.len();
        let threshold = quantile_threshold(scores, rate)?;
        Some(Novelty {
            score: "energy".into(),
            threshold,
            false_alarm_rate: rate,
            calibration_samples: n,
            held_out_recording_samples: 0,
            exemplar_samples: 0,
            memory: None,
            stream: None,
        })
    }

    /// The score of a window and the threshold it is compared with: the memory's score when
    /// the calibration and the window have one, else the energy against the energy-only
    /// threshold (also for an `energy+memory` folder, written before the factor: its calibration
    /// was of another score).
    pub fn judge(&self, energy: f32, memory_score: Option<f32>) -> (f32, f32) {
        match (&self.memory, memory_score) {
            (Some(_), Some(d)) if self.score == MEMORY_SCORE => (d, self.threshold),
            (Some(m), _) => (energy, m.energy_threshold),
            (None, _) => (energy, self.threshold),
        }
    }

    /// Whether predictions need the memory's score (a `memory-lof` calibration).
    pub fn uses_memory(&self) -> bool {
        self.score == MEMORY_SCORE && self.memory.is_some()
    }
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

/// [`Novelty::score`] of a calibration on the exemplar memory's local outlier factor.
pub const MEMORY_SCORE: &str = "memory-lof";

/// The threshold that at most `rate` of `scores` exceed: the ⌈(1 − rate)·n⌉-th smallest. `None`
/// without scores or with a non-finite one.
pub(crate) fn quantile_threshold(mut scores: Vec<f32>, rate: f64) -> Option<f32> {
    if scores.is_empty() || scores.iter().any(|s| !s.is_finite()) {
        return None;
    }
    scores.sort_by(f32::total_cmp);
    let n = scores.len();
    let rank = (((1.0 - rate) * n as f64).ceil() as usize).clamp(1, n);
    Some(scores[rank - 1])
}

/// The front-end a model applies to each raw signal, and the raw window it was trained on.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FeatureInput {
    /// The front-end's parameters.
    pub front_end: Features,
    /// Raw time steps of a training window (what `predict --stream` buffers).
    pub input_len: usize,
}

/// A stream as a model reads it: its names, its own standardisation and its fixed length.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StreamInput {
    /// The stream's name and channels.
    #[serde(flatten)]
    pub stream: Stream,
    /// Its standardisation (fitted on the training split).
    pub standardizer: Standardizer,
    /// Steps the model reads.
    pub seq_len: usize,
}

/// A trained model: its manifest, its network and the device it runs on (a model folder loaded or about to be saved).
pub struct TrainedModel {
    /// `model.json`.
    pub manifest: Manifest,
    /// The network, in inference mode.
    pub net: Classifier,
    /// The device its tensors live on.
    pub device: Device,
    /// The fast CPU path of `net`, built on first use and reused by every prediction (building
    /// it copies burn's weights out; a stiffness net holds a million of them).
    pub(crate) fast: std::sync::Mutex<Option<std::result::Result<crate::fast::FastNet, String>>>,
    /// The manifest's front-end, planned once for its channels ([`Manifest::plan_front_end`]).
    pub(crate) front_end: Option<touchstone_data::features::FrontEnd>,
    /// Whether a prediction above the novelty threshold is called `unknown` (true unless a
    /// caller asks for the most probable known class: `predict --no-unknown`).
    pub unknown: bool,
    /// The exemplar memory `manifest.exemplars` describes (what `adapt` replays).
    pub exemplars: Option<crate::adapt::Exemplars>,
    /// The memory's signatures for the novelty score's distance, built on first use
    /// ([`TrainedModel::memory_index`]).
    pub(crate) memory_index: std::sync::OnceLock<Option<crate::novelty::MemoryIndex>>,
}

fn burn_engine() -> String {
    "burn".into()
}

impl Manifest {
    /// The front-end planned over the model's raw channels (None without one).
    pub(crate) fn plan_front_end(&self) -> std::result::Result<Option<touchstone_data::features::FrontEnd>, String> {
        self.features
            .as_ref()
            .map(|f| {
                let layout = f.front_end.layout(&self.channel_names, &[]).map_err(|e| format!("features.front_end: {e}"))?;
                Ok(touchstone_data::features::FrontEnd::new(&f.front_end, layout))
            })
            .transpose()
    }

    /// Checks what the rest of the manifest must agree with before a network is built: the
    /// configuration (`ModelConfig::validate`), the channel and class names against it, and
    /// standardisers that are finite with positive spreads (a `std` of 0 made every probability
    /// NaN while a class was still printed). Returns `field: what was expected`.
    pub fn validate(&self) -> std::result::Result<(), String> {
        let name = crate::registry::ModelName::parse(&self.model).map_err(|e| format!("model: {e}"))?;
        if !self.config.matches(&name) {
            return Err(format!("config: not the configuration of a `{}` network", self.model));
        }
        if !["fast", "burn"].contains(&self.engine.as_str()) {
            return Err(format!("engine: `{}`, expected fast or burn", touchstone_data::io::excerpt(&self.engine, 40)));
        }
        self.config.validate().map_err(|e| format!("config.{e}"))?;
        distinct_names("class_names", &self.class_names)?;
        distinct_names("channel_names", &self.channel_names)?;
        let channels = self.config.n_channels();
        let mut modality_names: Vec<&str> = Vec::new();
        let mut claimed = vec![None; channels];
        for (i, m) in self.modalities.iter().enumerate() {
            check_name(&format!("modalities[{i}].name"), &m.name)?;
            if modality_names.contains(&m.name.as_str()) {
                return Err(format!("modalities[{i}].name: `{}` twice, expected distinct modality names", m.name));
            }
            modality_names.push(&m.name);
            if m.channels.is_empty() {
                return Err(format!("modalities[{i}].channels: empty, expected channel indices"));
            }
            for &c in &m.channels {
                let Some(slot) = claimed.get_mut(c) else {
                    return Err(format!("modalities[{i}].channels: channel {c}, expected an index below the network's {channels} input channels"));
                };
                if let Some(j) = slot.replace(i) {
                    return Err(format!("modalities[{i}].channels: channel {c} is already modality {j}'s, expected each channel in one modality"));
                }
            }
        }
        match &self.features {
            None if self.channel_names.len() != channels => {
                return Err(format!("channel_names: {} names, expected the config's {channels} channels", self.channel_names.len()));
            }
            None => {}
            Some(f) => {
                let sp = f.front_end.spectrogram();
                if !(2..=4096).contains(&sp.window) || sp.hop == 0 {
                    return Err(format!(
                        "features.front_end: window {} and hop {}, expected a window of 2 to 4096 steps and a hop of at least 1",
                        sp.window, sp.hop
                    ));
                }
                if !(1..=1 << 20).contains(&f.input_len) {
                    return Err(format!("features.input_len: {}, expected 1 to {}", f.input_len, 1 << 20));
                }
                let layout = f.front_end.layout(&self.channel_names, &[]).map_err(|e| format!("features.front_end: {e}"))?;
                if layout.channel_names.len() != channels {
                    return Err(format!(
                        "features: {} channels through the front-end give {} features, expected the config's {channels}",
                        self.channel_names.len(),
                        layout.channel_names.len()
                    ));
                }
                let steps = f.front_end.out_steps(f.input_len);
                if steps != self.config.seq_len() {
                    return Err(format!(
                        "features.input_len: {} steps give {steps} frames, expected the config's {}",
                        f.input_len,
                        self.config.seq_len()
                    ));
                }
            }
        }
        if !self.streams.is_empty() && self.features.is_some() {
            return Err("features: a front-end over data with modalities at their own rates is not supported".into());
        }
        let regression = self.target_scale.is_some();
        if !regression && self.class_names.len() != self.config.n_classes() {
            return Err(format!("class_names: {} names, expected the config's {} classes", self.class_names.len(), self.config.n_classes()));
        }
        let standardizers = std::iter::once(("standardizer".to_string(), &self.standardizer, channels)).chain(
            self.streams.iter().enumerate().map(|(i, s)| (format!("streams[{i}].standardizer"), &s.standardizer, s.stream.channel_names.len())),
        );
        for (field, st, n) in standardizers {
            check_standardizer(&field, st, n)?;
        }
        if let Some(t) = &self.target_scale {
            if !(t.mean.is_finite() && t.sd.is_finite() && t.sd > 0.0) {
                return Err(format!("target_scale: mean {}, sd {}, expected finite with sd > 0", t.mean, t.sd));
            }
        }
        if let Some(n) = &self.novelty {
            match (n.score.as_str(), &n.memory) {
                ("energy", None) => {}
                (MEMORY_SCORE | "energy+memory", Some(m)) => m.check()?,
                (score, _) => {
                    return Err(format!(
                        "novelty.score: `{}`{}, expected energy, or memory-lof (energy+memory before it) with its `memory` calibration",
                        touchstone_data::io::excerpt(score, 40),
                        if n.memory.is_some() { " with a `memory` calibration" } else { "" }
                    ))
                }
            }
            if let Some(stream) = &n.stream {
                stream.check()?;
            }
            if !n.threshold.is_finite() || !(0.0..1.0).contains(&n.false_alarm_rate) {
                return Err(format!(
                    "novelty: threshold {}, false_alarm_rate {}, expected a finite threshold and a rate in [0, 1)",
                    n.threshold, n.false_alarm_rate
                ));
            }
            if n.held_out_recording_samples > n.calibration_samples {
                return Err(format!(
                    "novelty.held_out_recording_samples: {}, expected at most calibration_samples ({})",
                    n.held_out_recording_samples, n.calibration_samples
                ));
            }
            if n.exemplar_samples > n.held_out_recording_samples {
                return Err(format!(
                    "novelty.exemplar_samples: {}, expected at most held_out_recording_samples ({})",
                    n.exemplar_samples, n.held_out_recording_samples
                ));
            }
            if regression || self.multi_label {
                return Err("novelty: a threshold on a regressor or a multi-label model, expected one on a single-label classifier".into());
            }
        }
        if let Some(e) = &self.exemplars {
            if regression || self.multi_label {
                return Err("exemplars: a memory on a regressor or a multi-label model, expected one on a single-label classifier".into());
            }
            crate::adapt::check_memory(e, self.class_names.len())?;
        }
        Ok(())
    }
}

/// A manifest's standardiser over `n` channels: finite means, finite positive SDs (a `std` of 0
/// made every probability NaN while a class was still printed).
pub(crate) fn check_standardizer(field: &str, st: &Standardizer, n: usize) -> std::result::Result<(), String> {
    if st.mean.len() != n || st.std.len() != n {
        return Err(format!("{field}: {} means and {} SDs, expected {n}", st.mean.len(), st.std.len()));
    }
    if let Some(i) = st.mean.iter().position(|m| !m.is_finite() || m.abs() > 1e30) {
        return Err(format!("{field}.mean[{i}]: {}, expected a finite value", st.mean[i]));
    }
    if let Some(i) = st.std.iter().position(|s| !(s.is_finite() && *s > 0.0)) {
        return Err(format!("{field}.std[{i}]: {}, expected a finite value > 0", st.std[i]));
    }
    Ok(())
}

/// A name from a manifest: non-empty and free of control characters (a NUL would cut it short in
/// any C tool that reads the output).
fn check_name(field: &str, name: &str) -> std::result::Result<(), String> {
    if name.is_empty() {
        return Err(format!("{field}: empty, expected a name"));
    }
    if name.chars().any(char::is_control) {
        return Err(format!("{field}: `{}` holds a control character, expected printable text", touchstone_data::io::excerpt(name, 60)));
    }
    Ok(())
}

/// Names that must all differ (two classes of one name print as one class).
pub(crate) fn distinct_names(field: &str, names: &[String]) -> std::result::Result<(), String> {
    let mut seen = std::collections::HashMap::new();
    for (i, n) in names.iter().enumerate() {
        check_name(&format!("{field}[{i}]"), n)?;
        if let Some(j) = seen.insert(n.as_str(), i) {
            return Err(format!("{field}[{i}]: `{}` is also {field}[{j}], expected distinct names", touchstone_data::io::excerpt(n, 60)));
        }
    }
    Ok(())
}

/// The burnpack bytes of `net` with its tensors' parameter ids renumbered 1, 2, … in file order.
/// burn draws each parameter's id (and each BatchNorm running statistic's) at random and the file
/// stores it, so without this the same weights — the same data and seed — gave different
/// `model.bpk` bytes in every process. Ids only pair parameters with optimiser state, which a
/// saved model does not carry. (A `ModuleMapper` cannot do it: running statistics keep their id.)
fn canonical_weights(net: &Classifier) -> std::result::Result<Vec<u8>, String> {
    let bytes = net.clone().into_record().into_bytes().map_err(|e| e.to_string())?;
    let tensors = burn_pack::Reader::from_bytes(bytes).and_then(|r| r.into_tensors()).map_err(|e| e.to_string())?;
    let renumbered = tensors
        .into_iter()
        .enumerate()
        .map(|(i, t)| {
            let (path, dtype, shape, _, data) = t.into_parts()?;
            Ok(burn_pack::Tensor::new(path, dtype, shape, Some(i as u64 + 1), data))
        })
        .collect::<std::result::Result<Vec<_>, burn_pack::Error>>()
        .map_err(|e| e.to_string())?;
    let out = burn_pack::Writer::new(renumbered).into_bytes().map_err(|e| e.to_string())?;
    Ok(out.to_vec())
}

/// The most bytes a configuration's `model.bpk` may hold: its parameters as f32 with room for
/// the file's names and alignment (a weights file linked to `/dev/zero`, or 10 GB of anything,
/// is refused before it is read).
fn max_weights_bytes(net: &Classifier) -> u64 {
    let params = net.num_params() as u64;
    params.saturating_mul(8).saturating_add(16 << 20)
}

/// Every key of the manifest's `config` object must be a field of the configuration it parsed
/// as: `config` is read untagged, so a misspelt or foreign field (`n_layers` in a TCN) was
/// silently dropped, or made the whole object parse as another family's defaults.
fn check_config_fields(text: &str, config: &ModelConfig) -> std::result::Result<(), String> {
    let raw: serde_json::Value = serde_json::from_str(text).map_err(|e| format!("corrupt manifest: {e}"))?;
    let known = serde_json::to_value(config).map_err(|e| e.to_string())?;
    if let (Some(raw), Some(known)) = (raw.get("config").and_then(|c| c.as_object()), known.as_object()) {
        if let Some(k) = raw.keys().find(|k| !known.contains_key(k.as_str())) {
            return Err(format!("config.{}: not a field of this model's configuration", touchstone_data::io::excerpt(k, 40)));
        }
    }
    Ok(())
}

/// The SHA-256 of bytes, as lowercase hex (`weights_sha256`; the data layer's, which commit
/// stages use too).
pub use touchstone_data::io::sha256_hex;

pub(crate) fn err(path: &Path, msg: impl Into<String>) -> ModelError {
    ModelError::Artifact { path: path.to_path_buf(), msg: msg.into() }
}

impl TrainedModel {
    /// Writes the folder: `model.bpk`, then `model.json` with its checksum (each replaced atomically).
    pub fn save(&self, dir: &Path) -> Result<()> {
        std::fs::create_dir_all(dir).map_err(|e| err(dir, e.to_string()))?;
        let weights = canonical_weights(&self.net).map_err(|e| err(&dir.join(WEIGHTS), e))?;
        let digest = sha256_hex(&weights);
        with_temp_then_rename(&dir.join(WEIGHTS), |tmp| std::fs::write(tmp, &weights).map_err(|e| err(tmp, e.to_string())))?;
        let memory = dir.join(crate::adapt::EXEMPLARS);
        match &self.exemplars {
            Some(ex) => {
                let bytes = ex.to_bytes();
                with_temp_then_rename(&memory, |tmp| std::fs::write(tmp, &bytes).map_err(|e| err(tmp, e.to_string())))?;
            }
            // A memory left from an earlier model in this folder is not this one's.
            None if memory.exists() => std::fs::remove_file(&memory).map_err(|e| err(&memory, e.to_string()))?,
            None => {}
        }
        let manifest = Manifest { weights_sha256: Some(digest), ..self.manifest.clone() };
        write_json_atomic(&dir.join(MANIFEST), &manifest)?;
        Ok(())
    }

    /// Loads a model folder, refusing weights that do not match the manifest's checksum or architecture.
    pub fn load(dir: &Path) -> Result<TrainedModel> {
        let mp = dir.join(MANIFEST);
        if !dir.is_dir() {
            return Err(err(dir, "not a model directory (expected model.json and model.bpk)"));
        }
        let committed = touchstone_data::io::finish_pending_commit(dir)?;
        let text = String::from_utf8(committed.read(MANIFEST, touchstone_data::io::MAX_TEXT_BYTES)?).map_err(|_| err(&mp, "not UTF-8 text"))?;
        // A number beyond f32 (e.g. 1e39) is "out of range" to serde_json's exact float parser,
        // an error without the field's name; read through a JSON value it becomes infinite and
        // the checks below name the field. Every other fault keeps the parser's line and column.
        let manifest: Manifest = serde_json::from_str(&text)
            .or_else(|e| serde_json::from_str::<serde_json::Value>(&text).and_then(serde_json::from_value).map_err(|_| e))
            .map_err(|e| err(&mp, format!("corrupt manifest: {}", touchstone_data::io::excerpt(&e.to_string(), 200))))?;
        check_config_fields(&text, &manifest.config).map_err(|e| err(&mp, e))?;
        if manifest.format_version != FORMAT_VERSION {
            return Err(err(&mp, format!("format_version {} (this build reads {FORMAT_VERSION})", manifest.format_version)));
        }
        manifest.validate().map_err(|e| err(&mp, e))?;
        let wp = dir.join(WEIGHTS);
        if !committed.path(WEIGHTS).exists() {
            return Err(err(&wp, "missing weights file"));
        }
        // Read once into memory: the checksum is of the bytes that are loaded, and burn's file
        // loader reads tensors lazily by path, so a model loaded from a folder that a later
        // commit replaced (or a temporary folder since removed) read the new file's weights or
        // panicked at its first prediction.
        let Some(want) = &manifest.weights_sha256 else {
            return Err(err(
                &mp,
                format!(
                    "weights_sha256: missing, so the weights cannot be checked (a folder written before checksums, or the field was removed); if model.bpk is the one you trained, stamp it with `touchstone restamp {}`",
                    dir.display()
                ),
            ));
        };
        let device = crate::device::inference_device();
        let fresh = manifest.config.init(&device);
        let bytes = committed.read(WEIGHTS, max_weights_bytes(&fresh))?;
        let got = sha256_hex(&bytes);
        if &got != want {
            return Err(err(
                &wp,
                format!(
                    "checksum {got} differs from model.json's weights_sha256 {}: the weights file is corrupted or not this model's",
                    touchstone_data::io::excerpt(want, 64)
                ),
            ));
        }
        let record = burn::store::ModuleRecord::from_bytes(burn::tensor::Bytes::from_bytes_vec(bytes))
            .map_err(|e| err(&wp, format!("corrupt or mismatched weights: {e}")))?;
        let net = fresh.try_load_record(record).map_err(|e| err(&wp, format!("corrupt or mismatched weights: {e}")))?.valid();
        let front_end = manifest.plan_front_end().map_err(|e| err(&mp, e))?;
        // The memory only serves `adapt`: a folder copied without it (model.json and model.bpk,
        // what a robot needs) predicts as before; a memory that is there must be this model's.
        let exemplars = match &manifest.exemplars {
            Some(memory) if committed.path(crate::adapt::EXEMPLARS).exists() => {
                let path = dir.join(crate::adapt::EXEMPLARS);
                let bytes = committed.read(crate::adapt::EXEMPLARS, memory.bytes)?;
                Some(crate::adapt::load_memory(&bytes, memory, &manifest, &path)?)
            }
            _ => None,
        };
        Ok(TrainedModel { manifest, net, device, fast: Default::default(), front_end, unknown: true, exemplars, memory_index: Default::default() })
    }

    /// Writes the SHA-256 of the folder's `model.bpk` into its `model.json` (`touchstone restamp`):
    /// for a folder written before manifests carried the checksum. The manifest must parse and
    /// validate; the weights are then checked by loading the folder, so a file that is not this
    /// model's is refused, not stamped.
    pub fn restamp(dir: &Path) -> Result<String> {
        let mp = dir.join(MANIFEST);
        let wp = dir.join(WEIGHTS);
        let text = touchstone_data::io::read_text(&mp, touchstone_data::io::MAX_TEXT_BYTES)?;
        let mut manifest: Manifest =
            serde_json::from_str(&text).map_err(|e| err(&mp, format!("corrupt manifest: {}", touchstone_data::io::excerpt(&e.to_string(), 200))))?;
        manifest.validate().map_err(|e| err(&mp, e))?;
        let bytes = touchstone_data::io::read_bounded(&wp, max_weights_bytes(&manifest.config.init(&crate::device::inference_device())))?;
        let digest = sha256_hex(&bytes);
        let previous = manifest.weights_sha256.replace(digest.clone());
        touchstone_data::io::commit_folder(dir, |stage| write_json_atomic(&stage.join(MANIFEST), &manifest).map_err(ModelError::from))?;
        if let Err(e) = TrainedModel::load(dir) {
            // Put the manifest back as it was: the weights do not fit this model.
            manifest.weights_sha256 = previous;
            touchstone_data::io::commit_folder(dir, |stage| write_json_atomic(&stage.join(MANIFEST), &manifest).map_err(ModelError::from))?;
            return Err(e);
        }
        Ok(digest)
    }

    /// Refuses data whose channels differ from the model's, saying what differs.
    pub fn check_compatible(&self, ds: &Dataset) -> Result<()> {
        let want: Vec<&str> = self.manifest.streams.iter().map(|s| s.stream.name.as_str()).collect();
        let got: Vec<&str> = ds.streams.iter().map(|s| s.name.as_str()).collect();
        if want != got {
            return Err(ModelError::Mismatch(format!(
                "the model reads modalities at their own rates [{}] but the data has [{}]",
                want.join(", "),
                got.join(", ")
            )));
        }
        for (w, g) in self.manifest.streams.iter().zip(&ds.streams) {
            if w.stream.channel_names != g.channel_names {
                return Err(ModelError::Mismatch(format!(
                    "stream `{}`: the model expects channels {} but the data has {}",
                    g.name,
                    w.stream.channel_names.join(","),
                    g.channel_names.join(",")
                )));
            }
        }
        check_channel_names(&self.manifest.channel_names, &ds.channel_names)
    }

    /// The hold-out it was tested on when the data had no own split: (fraction, seed).
    pub fn holdout(&self) -> Option<(f64, u64)> {
        self.manifest.holdout_fraction.map(|f| (f, self.manifest.train.seed))
    }

    /// Trainable parameters.
    pub fn params(&self) -> usize {
        self.net.trainable_params()
    }

    /// Raw time steps of one window as a caller sends it (with a front-end: the training
    /// windows' length, which the front-end turns into the network's steps).
    pub fn seq_len(&self) -> usize {
        self.manifest.features.as_ref().map_or(self.manifest.config.seq_len(), |f| f.input_len)
    }

    /// `(steps, channels)` the network reads after the front-end (the raw shape without one).
    pub fn net_input(&self) -> (usize, usize) {
        (self.manifest.config.seq_len(), self.manifest.config.n_channels())
    }
}

/// Refuses data whose channels are not the model's `want`, saying what differs (a count, an
/// order, a name).
pub(crate) fn check_channel_names(want: &[String], got: &[String]) -> Result<()> {
    if want == got {
        return Ok(());
    }
    let msg = if want.len() != got.len() {
        format!("the model expects {} channels ({}) but the data has {} ({})", want.len(), want.join(","), got.len(), got.join(","))
    } else {
        let mut sorted_w = want.to_vec();
        let mut sorted_g = got.to_vec();
        sorted_w.sort();
        sorted_g.sort();
        let first = want.iter().zip(got).position(|(a, b)| a != b).unwrap_or(0);
        if sorted_w == sorted_g {
            format!("same channels in another order: position {first} is `{}` in the model but `{}` in the data", want[first], got[first])
        } else {
            format!("channel {first} is `{}` in the model but `{}` in the data", want[first], got[first])
        }
    };
    Err(ModelError::Mismatch(msg))
}
