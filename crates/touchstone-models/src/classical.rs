//! A fitted classical method (ROCKET, MiniROCKET, KNN-DTW) as a model folder: `model.json`
//! (the method and its hyper-parameters, channel and class names, the standardiser, the data
//! spec, the training windows' length, the state's size and checksum) and `model.safetensors`
//! (its fitted arrays: `touchstone_classic::state`). Written and read like a deep model's
//! folder (each file atomically, inside the experiments' folder commit; a pending commit
//! finished on load), so predict, streaming, bag replay, the ROS 2 node and Python serve it.

use crate::artifact::{check_channel_names, check_standardizer, distinct_names, err, sha256_hex, MANIFEST};
use crate::infer::Prediction;
use crate::{ModelError, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;
use touchstone_classic::method::{ClassicalMethod, Fitted, Target, CLASSICAL};
use touchstone_classic::state::{State, MAX_STATE_BYTES};
use touchstone_data::io::{with_temp_then_rename, write_json_atomic};
use touchstone_data::learn::{Predict, PredictValue};
use touchstone_data::timing::{time_calls, Latency};
use touchstone_data::transform::Standardizer;
use touchstone_data::{Dataset, Signal, TaskKind};

/// The fitted state's file name in a classical model folder.
pub const STATE: &str = "model.safetensors";
/// The classical manifest format this build writes.
pub const CLASSICAL_FORMAT_VERSION: u32 = 1;

/// `model.json` of a classical model. Every field is required and no other is accepted: the
/// manifest is checked whole on load, and against the state it describes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClassicalManifest {
    /// The manifest format ([`CLASSICAL_FORMAT_VERSION`]).
    pub format_version: u32,
    /// The registry's method name, e.g. `minirocket`.
    pub model: String,
    /// The method's hyper-parameters (seed included).
    pub method: ClassicalMethod,
    /// What it learned: `classes` or `values`.
    pub target: Target,
    /// Names of the raw channels a caller sends, in order.
    pub channel_names: Vec<String>,
    /// Class names in output order (empty for a real target).
    pub class_names: Vec<String>,
    /// The training split's per-channel standardisation (applied before the method).
    pub standardizer: Standardizer,
    /// Time steps of a training window (what `predict --stream` buffers).
    pub seq_len: usize,
    /// Its size: random kernels (ROCKET), (dilation, kernel) combinations (MiniROCKET) or
    /// training series kept (KNN-DTW).
    pub n_kernels: usize,
    /// Features per series (0 for KNN-DTW).
    pub n_features: usize,
    /// Learned (or stored) values.
    pub params: usize,
    /// Training series it was fitted on.
    pub n_train: usize,
    /// The data spec it was fitted on.
    pub data_spec: String,
    /// Fraction held out as the test set when the data had no own split (so `eval` can
    /// reproduce it), with the seed that drew it.
    pub holdout_fraction: Option<f64>,
    /// The seed of the split and of the method.
    pub seed: u64,
    /// SHA-256 of `model.safetensors` (hex).
    pub state_sha256: String,
}

/// A fitted classical model: its manifest and its fitted state.
pub struct ClassicalModel {
    /// `model.json`.
    pub manifest: ClassicalManifest,
    /// The method fitted on standardised inputs.
    pub fitted: Fitted,
}

/// Whether `name` is a classical method of the registry.
pub fn is_classical(name: &str) -> bool {
    CLASSICAL.iter().any(|r| r.name == name)
}

/// Whether the registry's method `name` draws anything at random: every deep model does; of the
/// classical methods, the registry row says (the DTW methods draw nothing).
pub fn is_seeded(name: &str) -> bool {
    CLASSICAL.iter().find(|r| r.name == name).is_none_or(|r| r.seeded)
}

impl ClassicalModel {
    /// Fits the registry's method `name` on `train` (standardised per channel with its own
    /// statistics, as `compare` fits it), recording `data_spec`.
    pub fn fit(train: &Dataset, name: &str, seed: u64, data_spec: &str) -> Result<ClassicalModel> {
        Self::fit_scaled(train, name, seed, data_spec, false)
    }

    /// [`fit`](Self::fit), or with `raw` on the recordings as given (`Standardizer::identity`:
    /// aeon's setting and the published UCR / UEA figures').
    pub fn fit_scaled(train: &Dataset, name: &str, seed: u64, data_spec: &str, raw: bool) -> Result<ClassicalModel> {
        let method = ClassicalMethod::named(name, seed).ok_or_else(|| ModelError::Invalid(format!("`{name}` is not a classical method")))?;
        let row = CLASSICAL.iter().find(|r| r.name == name).expect("named() knows only the table's names");
        if !train.streams.is_empty() {
            return Err(ModelError::Invalid(format!(
                "{name} reads one clock: the data has modalities at their own rates ({}); a fusion model reads them",
                train.streams.iter().map(|s| s.name.as_str()).collect::<Vec<_>>().join(", ")
            )));
        }
        let target = match train.task {
            TaskKind::Classification if row.classes => Target::Classes,
            TaskKind::Regression if row.values => Target::Values,
            TaskKind::MultiLabel => return Err(ModelError::Invalid(format!("{name} learns one class or one value per sample, not label sets"))),
            _ => return Err(ModelError::Invalid(format!("{name} does not learn this data's target ({:?})", train.task))),
        };
        let standardizer = if raw { Standardizer::identity(train.n_channels()) } else { Standardizer::fit(train) };
        let z = standardizer.apply_dataset(train)?;
        let fitted = match target {
            Target::Classes => method.fit_classes(&z)?,
            Target::Values => method.fit_values(&z)?,
        };
        let manifest = ClassicalManifest {
            format_version: CLASSICAL_FORMAT_VERSION,
            model: name.to_string(),
            method,
            target,
            channel_names: train.channel_names.clone(),
            class_names: if target == Target::Classes { train.class_names.clone() } else { Vec::new() },
            standardizer,
            seq_len: train.max_len(),
            n_kernels: fitted.n_kernels(),
            n_features: fitted.n_features(),
            params: Predict::n_params(&fitted) + 2 * train.n_channels(),
            n_train: train.len(),
            data_spec: data_spec.to_string(),
            holdout_fraction: None,
            seed,
            state_sha256: String::new(),
        };
        Ok(ClassicalModel { manifest, fitted })
    }

    /// Writes the folder: `model.safetensors`, then `model.json` with its checksum (each
    /// replaced atomically).
    pub fn save(&self, dir: &Path) -> Result<()> {
        std::fs::create_dir_all(dir).map_err(|e| err(dir, e.to_string()))?;
        let (manifest, bytes) = self.to_parts();
        with_temp_then_rename(&dir.join(STATE), |tmp| std::fs::write(tmp, &bytes).map_err(|e| err(tmp, e.to_string())))?;
        write_json_atomic(&dir.join(MANIFEST), &manifest)?;
        Ok(())
    }

    /// Loads a classical model folder, refusing a manifest that does not validate, a state
    /// whose checksum is not the manifest's, and a state that disagrees with the manifest.
    pub fn load(dir: &Path) -> Result<ClassicalModel> {
        let (mp, sp) = (dir.join(MANIFEST), dir.join(STATE));
        let committed = touchstone_data::io::finish_pending_commit(dir)?;
        let text = String::from_utf8(committed.read(MANIFEST, touchstone_data::io::MAX_TEXT_BYTES)?).map_err(|_| err(&mp, "not UTF-8 text"))?;
        let manifest = ClassicalManifest::parse(&text).map_err(|e| err(&mp, e))?;
        if !committed.path(STATE).exists() {
            return Err(err(&sp, "missing state file (the fitted kernels, head or series)"));
        }
        let bytes = committed.read(STATE, MAX_STATE_BYTES)?;
        ClassicalModel::from_parts(manifest, &bytes, &mp, &sp)
    }

    /// The manifest (its checksum filled in) and the state file's bytes: a folder's contents, or
    /// a pickle's (the Python estimators keep their fitted state so).
    pub fn to_parts(&self) -> (ClassicalManifest, Vec<u8>) {
        let bytes = self.fitted.state().to_bytes();
        (ClassicalManifest { state_sha256: sha256_hex(&bytes), ..self.manifest.clone() }, bytes)
    }

    /// A model from a validated manifest and its state's bytes, checked against each other as
    /// a folder is (`mp`, `sp`: the names errors give the two).
    pub fn from_parts(manifest: ClassicalManifest, bytes: &[u8], mp: &Path, sp: &Path) -> Result<ClassicalModel> {
        let got = sha256_hex(bytes);
        if got != manifest.state_sha256 {
            return Err(err(
                sp,
                format!(
                    "checksum {got} differs from model.json's state_sha256 {}: the state file is corrupted or not this model's",
                    touchstone_data::io::excerpt(&manifest.state_sha256, 64)
                ),
            ));
        }
        let state = State::from_bytes(bytes).map_err(|e| err(sp, e.to_string()))?;
        let fitted = Fitted::from_state(&manifest.method, manifest.target, &state).map_err(|e| err(sp, e.to_string()))?;
        manifest.agrees_with(&fitted).map_err(|e| err(mp, e))?;
        Ok(ClassicalModel { manifest, fitted })
    }

    /// The model predicts a real value.
    pub fn is_regression(&self) -> bool {
        self.manifest.target == Target::Values
    }

    /// Refuses data whose channels differ from the model's (or that has streams).
    pub fn check_compatible(&self, ds: &Dataset) -> Result<()> {
        if let Some(s) = ds.streams.first() {
            return Err(ModelError::Mismatch(format!(
                "{} reads one clock but the data has the `{}` modality at its own rate",
                self.manifest.model, s.name
            )));
        }
        check_channel_names(&self.manifest.channel_names, &ds.channel_names)
    }

    /// The signals standardised as the training series were.
    fn standardised(&self, signals: &[Signal]) -> Result<Vec<Signal>> {
        let c = self.manifest.channel_names.len();
        signals
            .iter()
            .enumerate()
            .map(|(i, s)| {
                if s.channels != c {
                    return Err(ModelError::Mismatch(format!(
                        "sample {i} has {} channels, the model expects {c} ({})",
                        s.channels,
                        self.manifest.channel_names.join(",")
                    )));
                }
                Ok(self.manifest.standardizer.apply(s)?)
            })
            .collect()
    }

    /// Predicts raw (unstandardised) signals with this model's channels.
    pub fn predict(&self, signals: &[Signal]) -> Result<Vec<Prediction>> {
        self.predict_standardised(&self.standardised(signals)?)
    }

    /// Predicts signals already standardised (the streaming ring holds them so).
    pub(crate) fn predict_standardised(&self, z: &[Signal]) -> Result<Vec<Prediction>> {
        if self.is_regression() {
            return Err(ModelError::Invalid(format!("{} predicts a real value, not a class", self.manifest.model)));
        }
        let names = &self.manifest.class_names;
        Ok(self
            .fitted
            .predict_proba(z)?
            .into_iter()
            .map(|(k, probabilities)| Prediction {
                class: names[k].clone(),
                class_index: k,
                probabilities,
                labels: None,
                modality_weights: None,
                novelty: None,
                energy: None,
                memory_distance: None,
                novelty_windows: None,
            })
            .collect())
    }

    /// A regression model's predictions, in the target's units.
    pub fn predict_values(&self, signals: &[Signal]) -> Result<Vec<f64>> {
        if !self.is_regression() {
            return Err(ModelError::Invalid(format!("{} is a classifier: it predicts classes, not values", self.manifest.model)));
        }
        let out = self.fitted.predict_values(&self.standardised(signals)?)?;
        if let Some(i) = out.iter().position(|v| !v.is_finite()) {
            return Err(ModelError::Invalid(format!("{}: the output for sample {i} is not finite", self.manifest.model)));
        }
        Ok(out)
    }

    /// Class probabilities only, `n × classes` row-major.
    pub fn predict_proba(&self, signals: &[Signal]) -> Result<Vec<f32>> {
        Ok(self.predict(signals)?.into_iter().flat_map(|p| p.probabilities).collect())
    }

    /// A window of the training length, for latency and throughput (the same pattern the deep
    /// path is timed on).
    fn timing_signal(&self) -> Signal {
        let (t, c) = (self.manifest.seq_len, self.manifest.channel_names.len());
        Signal::new((0..t * c).map(|i| ((i * 7919) % 1000) as f32 / 500.0 - 1.0).collect(), c)
    }

    /// Single-sample latency (µs) of a raw window through the standardiser and the method.
    pub fn latency(&self, calls: usize, warmup: usize) -> Latency {
        let x = [self.timing_signal()];
        time_calls(calls, warmup, || {
            let out = if self.is_regression() { self.predict_values(&x).map(|v| v.len()) } else { self.predict(&x).map(|p| p.len()) };
            std::hint::black_box(out.ok());
        })
    }

    /// Samples per second at batch size `batch`, best of `reps` batches (rayon's threads).
    pub fn throughput(&self, batch: usize, reps: usize) -> f64 {
        let x = vec![self.timing_signal(); batch];
        let mut best = f64::INFINITY;
        for _ in 0..reps + 1 {
            let start = std::time::Instant::now();
            let out = if self.is_regression() { self.predict_values(&x).map(|v| v.len()) } else { self.predict(&x).map(|p| p.len()) };
            std::hint::black_box(out.ok());
            best = best.min(start.elapsed().as_secs_f64());
        }
        batch as f64 / best
    }
}

impl ClassicalManifest {
    /// Parses and validates `model.json`'s text (`field: what was expected` on a fault).
    pub fn parse(text: &str) -> std::result::Result<ClassicalManifest, String> {
        let m: ClassicalManifest =
            serde_json::from_str(text).map_err(|e| format!("corrupt manifest: {}", touchstone_data::io::excerpt(&e.to_string(), 200)))?;
        m.validate()?;
        Ok(m)
    }

    /// Checks the manifest on its own: the version, a method of the registry with the
    /// hyper-parameters of that name, names, the standardiser and sizes.
    pub fn validate(&self) -> std::result::Result<(), String> {
        if self.format_version != CLASSICAL_FORMAT_VERSION {
            return Err(format!("format_version: {} (this build reads {CLASSICAL_FORMAT_VERSION})", self.format_version));
        }
        let Some(want) = ClassicalMethod::named(&self.model, self.seed) else {
            let names: Vec<&str> = CLASSICAL.iter().map(|r| r.name).collect();
            return Err(format!("model: `{}`, expected a classical method ({})", touchstone_data::io::excerpt(&self.model, 40), names.join(", ")));
        };
        if want != self.method {
            return Err(format!("method: not the hyper-parameters of `{}` with seed {}", self.model, self.seed));
        }
        distinct_names("channel_names", &self.channel_names)?;
        distinct_names("class_names", &self.class_names)?;
        let c = self.channel_names.len();
        if c == 0 {
            return Err("channel_names: empty, expected the channels the model reads".into());
        }
        check_standardizer("standardizer", &self.standardizer, c)?;
        match self.target {
            Target::Classes if self.class_names.len() < 2 => {
                return Err(format!("class_names: {} names, expected at least 2", self.class_names.len()))
            }
            Target::Values if !self.class_names.is_empty() => return Err("class_names: a model of a real target has none".into()),
            _ => {}
        }
        if !(1..=1 << 24).contains(&self.seq_len) {
            return Err(format!("seq_len: {}, expected 1 to {}", self.seq_len, 1 << 24));
        }
        if let Some(f) = self.holdout_fraction {
            if !(f > 0.0 && f < 1.0) {
                return Err(format!("holdout_fraction: {f}, expected a fraction in (0, 1)"));
            }
        }
        if self.state_sha256.len() != 64 || !self.state_sha256.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Err(format!("state_sha256: `{}`, expected 64 hex digits", touchstone_data::io::excerpt(&self.state_sha256, 70)));
        }
        Ok(())
    }

    /// Checks the manifest against the state it describes: channels, classes, kernels, features.
    fn agrees_with(&self, fitted: &Fitted) -> std::result::Result<(), String> {
        let pairs = [
            ("channel_names", self.channel_names.len(), fitted.n_channels(), "channels"),
            ("class_names", self.class_names.len(), fitted.n_classes(), "classes"),
            ("n_kernels", self.n_kernels, fitted.n_kernels(), "kernels (or series)"),
            ("n_features", self.n_features, fitted.n_features(), "features"),
        ];
        for (field, manifest, state, what) in pairs {
            if manifest != state {
                return Err(format!("{field}: {manifest}, but {STATE} holds a model of {state} {what}"));
            }
        }
        Ok(())
    }
}
