//! Learning on the robot (issue 35): a trained classifier continues training on new labelled
//! windows — new classes, for which its output head grows (class names appended in order), or
//! more data of known ones — without forgetting the classes it knew, by replaying a small
//! exemplar memory of its original training windows that `train` stored in the model folder.
//!
//! The standardiser and the front-end stay the base model's: the new windows are read exactly as
//! `predict` reads them, so every other tool reads the adapted folder as any model.

use crate::artifact::{err, Manifest, Novelty, TrainedModel};
use crate::batch::Prepared;
use crate::fast::params::FlatParams;
use crate::infer::UNKNOWN;
use crate::train::{train, KeepEpoch, RunOptions};
use crate::{ModelError, Result};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::time::Instant;
use touchstone_classic::state::{expect_finite, expect_in, expect_len, State};
use touchstone_data::split::dataset_holdout;
use touchstone_data::{Dataset, Sample, Signal, Target, TaskKind};

/// The exemplar memory's file name in a model folder.
pub const EXEMPLARS: &str = "exemplars.safetensors";
/// Windows kept per class unless the size bound asks for fewer. Raised from 128: over five seeds
/// of leave one terrain out on the wheeled-robot set at the default length (docs/results/
/// adapt-sweep), 128 forgot 2.9 ± 1.4 points of the known terrains (new terrain 0.906), 256
/// 1.7 ± 1.8 (0.878), 512 1.4 ± 1.1 (0.867, in 55 epochs). The old classes' exemplars are what
/// keeps the new class off their windows; the novelty score reads only the first
/// [`crate::novelty::SCORED_PER_CLASS`] of each class.
pub const DEFAULT_PER_CLASS: usize = 256;
/// The most bytes the memory's windows may hold (f32 values): 16 MiB.
pub const MAX_EXEMPLAR_BYTES: usize = 16 << 20;

/// `model.json`'s description of the exemplar memory: what `adapt` replays.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExemplarMemory {
    /// The file in the folder ([`EXEMPLARS`]).
    pub file: String,
    /// The most windows kept of one class.
    pub per_class: usize,
    /// Windows kept in all.
    pub windows: usize,
    /// Windows kept of each class, in `class_names` order.
    pub class_windows: Vec<usize>,
    /// The file's size.
    pub bytes: u64,
    /// SHA-256 of the file (hex), checked on load.
    pub sha256: String,
    /// How the windows were chosen.
    pub selection: String,
}

/// What [`ExemplarMemory::selection`] says.
const SELECTION: &str =
    "training-split windows, round-robin over each class's recordings (groups) in seeded order, raw (before front-end and standardiser)";

/// Raw training windows and their classes, kept to be replayed by [`adapt`].
#[derive(Debug, Clone, PartialEq)]
pub struct Exemplars {
    /// The windows as a caller sends them (raw channels).
    pub signals: Vec<Signal>,
    /// Each window's class index.
    pub labels: Vec<usize>,
    /// The recording each window was cut from ([`Sample::recording`]), where known. A memory
    /// read from a folder names them `memory/K` (the file keeps which windows share one, not
    /// the data's names); one from a folder written before the file kept them knows none
    /// (empty). The novelty calibration at `train` and `adapt` reads it to score each window as
    /// if its recording were new.
    pub recordings: Vec<Option<String>>,
}

impl Exemplars {
    /// Up to `per_class` windows of each class of `train` (its single-label samples), spread over
    /// the class's recordings: the groups in seeded order, one window of each in turn, so a class
    /// recorded in twelve runs keeps windows of all twelve. Fewer per class where
    /// [`MAX_EXEMPLAR_BYTES`] asks for it (at least one).
    pub fn select(train: &Dataset, per_class: usize, seed: u64) -> Exemplars {
        let k = train.n_classes();
        let longest = train.samples.iter().map(|s| s.signal.data.len()).max().unwrap_or(0).max(1);
        let per_class = per_class.min((MAX_EXEMPLAR_BYTES / (4 * longest * k.max(1))).max(1));
        let (mut signals, mut labels, mut recordings) = (Vec::new(), Vec::new(), Vec::new());
        for class in 0..k {
            let mut groups: BTreeMap<String, Vec<usize>> = BTreeMap::new();
            for (i, s) in train.samples.iter().enumerate() {
                if s.target.class() == Some(class) {
                    // A sample without a group is a recording of its own.
                    groups.entry(s.group.clone().unwrap_or_else(|| format!("#{i}"))).or_default().push(i);
                }
            }
            let mut rng = ChaCha8Rng::seed_from_u64(seed ^ (class as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15));
            let mut queues: Vec<Vec<usize>> = groups.into_values().collect();
            queues.shuffle(&mut rng);
            for q in &mut queues {
                q.shuffle(&mut rng);
            }
            let mut taken = 0;
            'fill: for round in 0.. {
                let mut any = false;
                for q in &queues {
                    if let Some(&i) = q.get(round) {
                        any = true;
                        signals.push(train.samples[i].signal.clone());
                        labels.push(class);
                        recordings.push(train.samples[i].recording().map(String::from));
                        taken += 1;
                        if taken == per_class {
                            break 'fill;
                        }
                    }
                }
                if !any {
                    break;
                }
            }
        }
        Exemplars { signals, labels, recordings }
    }

    /// The recording of window `i`, where known.
    pub fn recording(&self, i: usize) -> Option<&str> {
        self.recordings.get(i).and_then(|r| r.as_deref())
    }

    /// The memory as a safetensors file: `signals` (f32, every window's rows concatenated),
    /// `lengths` and `labels` (u32, one per window), `channels` (u32, one value), and
    /// `recordings` (u32, one per window: K ≥ 1 for the K-th distinct recording in window order,
    /// 0 where unknown) where any is known.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut st = State::new();
        let channels = self.signals.first().map_or(1, |s| s.channels);
        st.put_f32("signals", self.signals.iter().flat_map(|s| s.data.iter().copied()).collect());
        st.put_usize("lengths", self.signals.iter().map(Signal::len));
        st.put_usize("labels", self.labels.iter().copied());
        st.put_usize("channels", [channels]);
        if self.recordings.iter().any(Option::is_some) {
            let mut ids: BTreeMap<&str, usize> = BTreeMap::new();
            let numbered: Vec<usize> = (0..self.labels.len())
                .map(|i| {
                    self.recording(i).map_or(0, |r| {
                        let next = ids.len() + 1;
                        *ids.entry(r).or_insert(next)
                    })
                })
                .collect();
            st.put_usize("recordings", numbered);
        }
        st.to_bytes()
    }

    /// Reads [`to_bytes`](Self::to_bytes)' file for a model of `channels` raw channels and
    /// `classes` classes; the error names the tensor and what was expected.
    pub fn from_bytes(bytes: &[u8], channels: usize, classes: usize) -> std::result::Result<Exemplars, String> {
        let st = State::from_bytes(bytes).map_err(|e| e.to_string())?;
        let go = || -> touchstone_data::Result<Exemplars> {
            let stored = st.scalar("channels")?;
            expect_len("channels", stored, channels, "the model's raw channels")?;
            let lengths = st.usizes("lengths")?;
            let labels = st.usizes_len("labels", lengths.len(), "one per window")?;
            expect_in("labels", &labels, 0..=classes.saturating_sub(1))?;
            expect_in("lengths", &lengths, 1..=1 << 20)?;
            let total: usize = lengths.iter().sum::<usize>() * channels;
            let values = st.f32_len("signals", total, "the windows' lengths × channels")?;
            expect_finite("signals", values)?;
            let mut at = 0;
            let signals = lengths
                .iter()
                .map(|&n| {
                    let s = Signal::new(values[at..at + n * channels].to_vec(), channels);
                    at += n * channels;
                    s
                })
                .collect();
            // A file written before the recordings were kept has none.
            let recordings = match st.names().any(|n| n == "recordings") {
                true => {
                    let ids = st.usizes_len("recordings", lengths.len(), "one per window")?;
                    expect_in("recordings", &ids, 0..=lengths.len())?;
                    ids.into_iter().map(|k| (k > 0).then(|| format!("memory/{k}"))).collect()
                }
                false => Vec::new(),
            };
            Ok(Exemplars { signals, labels, recordings })
        };
        go().map_err(|e| e.to_string())
    }

    /// The manifest's description of this memory (its bytes hashed).
    pub fn describe(&self, per_class: usize, classes: usize) -> ExemplarMemory {
        let bytes = self.to_bytes();
        let mut class_windows = vec![0; classes];
        for &l in &self.labels {
            class_windows[l] += 1;
        }
        ExemplarMemory {
            file: EXEMPLARS.into(),
            per_class,
            windows: self.labels.len(),
            class_windows,
            bytes: bytes.len() as u64,
            sha256: touchstone_data::io::sha256_hex(&bytes),
            selection: SELECTION.into(),
        }
    }
}

/// Checks a manifest's exemplar description against itself and the class list.
pub(crate) fn check_memory(m: &ExemplarMemory, classes: usize) -> std::result::Result<(), String> {
    if m.bytes > 4 * MAX_EXEMPLAR_BYTES as u64 {
        return Err(format!("exemplars.bytes: {}, expected at most {}", m.bytes, 4 * MAX_EXEMPLAR_BYTES));
    }
    if m.file != EXEMPLARS {
        return Err(format!("exemplars.file: `{}`, expected {EXEMPLARS}", touchstone_data::io::excerpt(&m.file, 60)));
    }
    if m.class_windows.len() != classes || m.class_windows.iter().sum::<usize>() != m.windows {
        return Err(format!(
            "exemplars.class_windows: {} counts summing to {}, expected one per class ({classes}) summing to windows ({})",
            m.class_windows.len(),
            m.class_windows.iter().sum::<usize>(),
            m.windows
        ));
    }
    Ok(())
}

/// One adaptation a model went through (`model.json`'s `adaptations`, oldest first).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Adaptation {
    /// The base folder's `weights_sha256`.
    pub base_weights_sha256: Option<String>,
    /// The classes the base model had.
    pub base_classes: usize,
    /// The adaptation data's spec.
    pub data_spec: String,
    /// Classes the head gained, in output order.
    pub classes_added: Vec<String>,
    /// New windows trained on.
    pub adapt_windows: usize,
    /// Exemplar windows replayed beside them.
    pub replayed_windows: usize,
    /// New windows held out to validate and calibrate the novelty threshold.
    pub validation_windows: usize,
    /// Epochs run.
    pub epochs: usize,
    /// Peak learning rate.
    pub lr: f64,
    /// The pull toward the base weights applied (0 on burn).
    pub anchor: f32,
    /// The distillation toward the base's outputs applied (0 on burn; absent in folders adapted
    /// before it existed: none).
    #[serde(default)]
    pub distill: f32,
    /// The seed.
    pub seed: u64,
    /// Training wall time, s.
    pub adapt_s: f64,
}

/// How [`adapt`] trains (the CLI's `adapt` flags).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct AdaptOptions {
    /// Epochs over the new windows and the replayed ones (one cosine schedule, the last epoch
    /// kept); `None`: enough for about [`AUTO_STEPS`] optimiser steps (5 to 200 epochs).
    pub epochs: Option<usize>,
    /// Seeds the head's new columns, the validation split, shuffles and dropout.
    pub seed: u64,
    /// Peak learning rate (default: twice the base model's: a new class must move the encoder).
    pub lr: Option<f64>,
    /// Strength λ of the pull toward the base model's weights (the gradient of λ/2 ‖θ − θ_base‖²,
    /// L2-SP), for keeping the known classes when few of their windows are replayed. Default 0:
    /// on the wheeled-robot set (leave one terrain out, a minute of driving, 128 replayed windows
    /// per class) λ = 0.1 gave new-class accuracy 0.810 and a 6.0-point drop on the known ones, λ = 0
    /// 0.891 and 4.9 (λ = 1: 0.814 and 15.8): the replay alone keeps them better than the pull.
    pub anchor: f32,
    /// Weight λ of the distillation term: knowledge distillation toward the base model's
    /// probabilities over its classes at temperature [`DISTILL_TEMPERATURE`], on every replayed
    /// exemplar (as iCaRL does); 0: none. Default [`DEFAULT_DISTILL`]. On the new windows too
    /// (learning without forgetting's choice) it forgot more: 7 points against 3 on seed 0 of
    /// the terrain study, the new terrain's windows held to the known one the base took them for.
    pub distill: f32,
    /// Fraction of the new data's recordings held out to validate and to recalibrate the novelty
    /// threshold (0: train on all of it and keep the base threshold).
    pub val_fraction: f64,
    /// The adaptation data's spec, recorded in the manifest.
    pub data_spec: String,
    /// Progress bars on stderr.
    pub show_progress: bool,
}

impl Default for AdaptOptions {
    fn default() -> Self {
        AdaptOptions {
            epochs: None,
            seed: 42,
            lr: None,
            anchor: 0.0,
            distill: DEFAULT_DISTILL,
            val_fraction: 0.15,
            data_spec: String::new(),
            show_progress: false,
        }
    }
}

/// [`AdaptOptions::distill`] unless asked otherwise: over five seeds of leave one terrain out
/// (120 epochs), λ = 1 forgot 2.7 points of the known terrains against 3.0 without, new terrain
/// 0.903 against 0.912; λ = 2 2.7 and 0.893. At 60 epochs λ = 0.5 / 1 / 2 / 4 gave 3.3 / 3.2 /
/// 3.2 / 3.8 points against 3.6 (128 windows per class). With 256 at the default length
/// (docs/results/adapt-sweep): 1.7 points against 2.0 without, new terrain 0.878 against 0.893.
pub const DEFAULT_DISTILL: f32 = 1.0;

/// The temperature of the distillation's softmaxes: soft enough that the base's second choices
/// (which terrain a window resembles besides its own) carry weight (Hinton et al. use 2–20).
pub const DISTILL_TEMPERATURE: f32 = 2.0;

/// The optimiser steps an adaptation takes unless its epochs are given: on the wheeled-robot
/// terrain set (a new terrain's minute of driving and a memory of 256 windows per class,
/// batches of 32: about 34 steps an epoch) about 90 epochs, 6 s. With 128 windows per class
/// (22 steps an epoch), raised from 900 (about 40 epochs) to 2600: over five seeds of leave one
/// terrain out, 120 epochs forgot 3.0 points of the known terrains against 3.6, new terrain
/// 0.912 against 0.904; 200 epochs 3.3. With 256 windows (docs/results/adapt-sweep), 80 and 120
/// epochs forgot 1.8 and 1.4 points (new terrain 0.881 and 0.890), this length 1.7 (0.878):
/// it sits between them, in 4.8–7.6 s on a quiet Zen 5 core, inside the ten seconds a robot
/// can wait with room for a slower core.
pub const AUTO_STEPS: usize = 3000;

/// Validation windows below which [`adapt`] moves the base's novelty threshold instead of
/// calibrating a new one (a rate of 5 % needs a few tens of windows to mean anything).
pub const MIN_CALIBRATION_WINDOWS: usize = 20;

fn median(mut v: Vec<f32>) -> Option<f32> {
    if v.is_empty() || v.iter().any(|x| !x.is_finite()) {
        return None;
    }
    v.sort_by(f32::total_cmp);
    Some(v[v.len() / 2])
}

/// What [`adapt`] returns.
pub struct Adapted {
    /// The adapted model (a normal model, its manifest's `adaptations` extended).
    pub model: TrainedModel,
    /// This adaptation's record (also the last of `model.manifest.adaptations`).
    pub record: Adaptation,
}

/// The base model's flat weights with the head grown from `from` to `to` classes: every tensor
/// whose last axis is the class axis keeps its old columns, and the new columns come from
/// `fresh` (a network of `to` classes initialised by the seed). Any other difference is refused.
fn grow_head(old: &FlatParams, fresh: &FlatParams, from: usize, to: usize) -> Result<FlatParams> {
    let mut out = fresh.clone();
    if old.slots.len() != fresh.slots.len() {
        return Err(ModelError::Invalid(format!(
            "growing the head: {} tensors in the base network, {} in the grown one",
            old.slots.len(),
            fresh.slots.len()
        )));
    }
    for (o, f) in old.slots.iter().zip(&fresh.slots) {
        let (src, dst) = (&old.values[o.offset..o.offset + o.len], &mut out.values[f.offset..f.offset + f.len]);
        if o.shape == f.shape {
            dst.copy_from_slice(src);
            continue;
        }
        let (Some((&lo, lead_o)), Some((&lf, lead_f))) = (o.shape.split_last(), f.shape.split_last()) else {
            unreachable!("shapes differ, so neither is empty")
        };
        if lead_o != lead_f || lo != from || lf != to {
            return Err(ModelError::Invalid(format!(
                "growing the head: tensor {} is {:?} in the base network and {:?} grown",
                o.path, o.shape, f.shape
            )));
        }
        for (row_o, row_f) in src.chunks(from).zip(dst.chunks_mut(to)) {
            row_f[..from].copy_from_slice(row_o);
        }
    }
    Ok(out)
}

/// The grown network's values that came from the base (the rest NaN: free).
fn anchored(old: &FlatParams, grown: &FlatParams, from: usize) -> Vec<f32> {
    let mut out = vec![f32::NAN; grown.values.len()];
    for (o, g) in old.slots.iter().zip(&grown.slots) {
        if !g.trainable {
            continue;
        }
        let dst = &mut out[g.offset..g.offset + g.len];
        if o.shape == g.shape {
            dst.copy_from_slice(&grown.values[g.offset..g.offset + g.len]);
        } else {
            let to = g.shape.last().copied().unwrap_or(1);
            for (row, src) in dst.chunks_mut(to).zip(grown.values[g.offset..g.offset + g.len].chunks(to)) {
                row[..from].copy_from_slice(&src[..from]);
            }
        }
    }
    out
}

/// Continues training `base` on `new` (labelled windows of its raw channels): classes the base
/// does not know are appended to its head; a validation part of `new` (whole recordings) is held
/// out to recalibrate the novelty threshold; the exemplar memory is replayed beside the new
/// windows, class-weighted so every class counts alike; the new classes' windows join the
/// memory of the adapted model.
pub fn adapt(base: &TrainedModel, new: &Dataset, o: &AdaptOptions) -> Result<Adapted> {
    let m = &base.manifest;
    if m.target_scale.is_some() || m.multi_label || !m.streams.is_empty() {
        return Err(ModelError::Invalid(format!(
            "adapt continues single-label classifiers of one clock; {} is a {}",
            m.model,
            if m.target_scale.is_some() {
                "regressor"
            } else if m.multi_label {
                "multi-label model"
            } else {
                "model of modalities at their own rates"
            }
        )));
    }
    let (Some(memory), Some(exemplars)) = (&m.exemplars, &base.exemplars) else {
        let why =
            if m.exemplars.is_some() { "its folder lacks the file" } else { "trained without one: before the memory existed, or with --exemplars 0" };
        return Err(ModelError::Invalid(format!(
            "{} has no exemplar memory ({EXEMPLARS}: {why}) to replay, so adapting it would forget its classes: retrain it with this version's `touchstone train`, or copy the file back",
            m.model
        )));
    };
    if new.task != TaskKind::Classification {
        return Err(ModelError::Invalid(format!("{}: adapt needs one class per window, the data is {:?}", new.name, new.task)));
    }
    base.check_compatible(new)?;
    if !(0.0..1.0).contains(&o.val_fraction) || o.epochs == Some(0) {
        return Err(ModelError::Invalid(format!(
            "adapt: epochs {:?} and a validation fraction of {}, expected at least 1 and [0, 1)",
            o.epochs, o.val_fraction
        )));
    }
    // Classes: the base's, then the new data's unknown ones (those with windows) in its order.
    let mut present = vec![false; new.n_classes()];
    for s in &new.samples {
        if let Some(c) = s.target.class() {
            present[c] = true;
        }
    }
    let mut class_names = m.class_names.clone();
    let mut added = Vec::new();
    for (c, name) in new.class_names.iter().enumerate() {
        if present[c] && !class_names.contains(name) {
            if name == UNKNOWN {
                return Err(ModelError::Invalid(format!(
                    "{}: class `{UNKNOWN}` is what predict calls windows above the novelty threshold: rename the class",
                    new.name
                )));
            }
            class_names.push(name.clone());
            added.push(name.clone());
        }
    }
    // A class of the data's list with no window (and so not appended) indexes nothing.
    let index: Vec<usize> = new.class_names.iter().map(|n| class_names.iter().position(|c| c == n).unwrap_or(0)).collect();
    let relabelled = Dataset {
        samples: new
            .samples
            .iter()
            .map(|s| Sample {
                target: Target::Class(index[s.target.class().expect("checked: classification")]),
                group: s.group.as_ref().map(|g| format!("new/{g}")),
                ..s.clone()
            })
            .collect(),
        class_names: class_names.clone(),
        ..new.empty_like()
    };
    if relabelled.is_empty() {
        return Err(ModelError::Invalid(format!("{}: no windows to adapt on", new.name)));
    }
    // The validation part: whole recordings of the new data (none when it cannot be split).
    let (fit_idx, val_idx) = match o.val_fraction {
        f if f > 0.0 => match dataset_holdout(&relabelled, f, o.seed ^ 0x5EED) {
            Ok(s) if !s.train.is_empty() && !s.test.is_empty() => (s.train, s.test),
            _ => ((0..relabelled.len()).collect(), Vec::new()),
        },
        _ => ((0..relabelled.len()).collect(), Vec::new()),
    };
    let fit_part = relabelled.subset(&fit_idx);
    let val_part = relabelled.subset(&val_idx);
    let replay: Vec<Sample> = exemplars
        .signals
        .iter()
        .zip(&exemplars.labels)
        .enumerate()
        .map(|(i, (s, &l))| Sample {
            signal: s.clone(),
            target: Target::Class(l),
            group: Some(format!("exemplar/{i}")),
            partition: None,
            streams: Vec::new(),
        })
        .collect();
    let training = Dataset { samples: replay.into_iter().chain(fit_part.samples.iter().cloned()).collect(), ..fit_part.empty_like() };
    // Through the base's front-end and standardiser, as predict reads a window.
    let net_view = |ds: &Dataset| -> Result<Prepared> {
        let samples = ds
            .samples
            .iter()
            .enumerate()
            .map(|(i, s)| {
                let signal = match &base.front_end {
                    Some(f) => f.apply(&s.signal, &format!("adaptation window {i}"))?,
                    None => s.signal.clone(),
                };
                Ok(Sample { signal, ..s.clone() })
            })
            .collect::<touchstone_data::Result<Vec<_>>>()?;
        let featured = Dataset {
            samples,
            channel_names: base.front_end.as_ref().map_or_else(|| m.channel_names.clone(), |f| f.layout().channel_names.clone()),
            modalities: m.modalities.clone(),
            ..ds.empty_like()
        };
        Ok(Prepared::new(&featured, &m.standardizer, m.config.seq_len(), None)?)
    };
    let ptr = net_view(&training)?;
    let pva = if val_part.is_empty() { net_view(&fit_part)? } else { net_view(&val_part)? };
    let mut cfg = m.config.clone();
    cfg.set_n_classes(class_names.len());
    let device = crate::device::training_device();
    device.seed(o.seed);
    let old = FlatParams::of(&base.net);
    let initial = grow_head(&old, &FlatParams::of(&cfg.init(&device)), m.class_names.len(), class_names.len())?;
    let batch_size = m.train.batch_size.max(1);
    let epochs = o.epochs.unwrap_or_else(|| AUTO_STEPS.div_ceil(ptr.len().div_ceil(batch_size)).clamp(5, 200));
    let tc = crate::TrainConfig {
        epochs,
        batch_size,
        lr: o.lr.unwrap_or(m.train.lr * 2.0),
        min_lr: m.train.min_lr.min(o.lr.unwrap_or(m.train.lr * 2.0)),
        sgdr_period: None,
        patience: epochs,
        keep_epoch: KeepEpoch::Last,
        class_weighted: true,
        seed: o.seed,
        ..m.train.clone()
    };
    let t0 = Instant::now();
    // The base's weights anchor every value they gave; the head's new columns are free. Only
    // the fast engine applies the pull, so on burn (every family but HAPTR / HAPTR2) it is 0.
    let strength = if crate::train::fast_engine_covers(&cfg, &tc, &ptr) { o.anchor } else { 0.0 };
    if strength != o.anchor {
        touchstone_data::note!("note: {} trains on burn, which has no pull toward the base weights: --anchor {} not applied", m.model, o.anchor);
    }
    let anchor = anchored(&old, &initial, m.class_names.len());
    let distill = if crate::train::fast_engine_covers(&cfg, &tc, &ptr) { o.distill } else { 0.0 };
    if distill != o.distill {
        touchstone_data::note!(
            "note: {} trains on burn, which has no distillation (--distill {}): the replay alone keeps its classes",
            m.model,
            o.distill
        );
    }
    // The base's predictions on the replayed exemplars (raw, as predict reads them): the
    // distillation's targets, and what the novelty threshold's fallback below compares with.
    let replayed = &training.samples[..exemplars.labels.len()];
    let base_on_replay = base.predict_samples(replayed)?;
    // Its probabilities over its classes at the distillation's temperature: p^(1/τ)
    // renormalised is softmax(z / τ); the new windows get NaN rows (no term).
    let targets: Vec<f32> = if distill > 0.0 {
        let k_old = m.class_names.len();
        base_on_replay
            .iter()
            .flat_map(|p| {
                let tempered: Vec<f64> = p.probabilities.iter().map(|&v| (v as f64).powf(1.0 / DISTILL_TEMPERATURE as f64)).collect();
                let sum: f64 = tempered.iter().sum();
                tempered.into_iter().map(move |v| (v / sum) as f32)
            })
            .chain(std::iter::repeat_n(f32::NAN, (training.len() - replayed.len()) * k_old))
            .collect()
    } else {
        Vec::new()
    };
    let run = RunOptions {
        show_progress: o.show_progress,
        initial: Some(&initial),
        anchor: (strength > 0.0).then_some((&anchor[..], strength)),
        distill: (distill > 0.0).then_some(crate::train::DistillTargets {
            targets: &targets,
            classes: m.class_names.len(),
            temperature: DISTILL_TEMPERATURE,
            strength: distill,
        }),
        ..Default::default()
    };
    let out = train(&cfg, &tc, &ptr, &pva, &run)?;
    let adapt_s = t0.elapsed().as_secs_f64();
    // The memory: the base's windows, then those of the classes it did not have.
    let mut memory_after = exemplars.clone();
    let fresh = Exemplars::select(&fit_part, memory.per_class, o.seed);
    // A folder from before the file kept the recordings knows none of its windows'.
    memory_after.recordings.resize(memory_after.labels.len(), None);
    for ((s, l), r) in fresh.signals.into_iter().zip(fresh.labels).zip(fresh.recordings) {
        if l >= m.class_names.len() {
            memory_after.signals.push(s);
            memory_after.labels.push(l);
            memory_after.recordings.push(r);
        }
    }
    let record = Adaptation {
        base_weights_sha256: m.weights_sha256.clone(),
        base_classes: m.class_names.len(),
        data_spec: o.data_spec.clone(),
        classes_added: added,
        adapt_windows: fit_part.len(),
        replayed_windows: exemplars.labels.len(),
        validation_windows: val_part.len(),
        epochs: out.history.len(),
        lr: tc.lr,
        anchor: strength,
        distill,
        seed: o.seed,
        adapt_s,
    };
    let manifest = Manifest {
        config: cfg,
        class_names: class_names.clone(),
        history: out.history,
        best_epoch: out.best_epoch,
        train_samples_per_s: out.samples_per_s,
        train_s: out.train_s,
        engine: out.engine.as_str().into(),
        params: out.model.trainable_params(),
        weights_sha256: None,
        exemplars: Some(memory_after.describe(memory.per_class, class_names.len())),
        adaptations: m.adaptations.iter().cloned().chain([record.clone()]).collect(),
        ..m.clone()
    };
    let mut model = TrainedModel {
        manifest,
        net: out.model,
        device: crate::device::inference_device(),
        fast: Default::default(),
        front_end: base.front_end.clone(),
        unknown: true,
        exemplars: Some(memory_after),
        memory_index: Default::default(),
    };
    // The novelty threshold: calibrated afresh on the validation windows where there are enough
    // of them, with the base's memory windows beside them (each scored as a new recording), so
    // the rate holds over the classes the model knew, not the new ones' alone; else the base's,
    // moved by how much the adaptation moved the median score of the memory's windows (the
    // scale of the logits changes as the head trains on).
    let rate = m.novelty.as_ref().map_or(Novelty::DEFAULT_FALSE_ALARM_RATE, |n| n.false_alarm_rate);
    if val_part.len() >= MIN_CALIBRATION_WINDOWS {
        model.manifest.novelty =
            model.calibrate_novelty_beside_memory(&val_part.samples, 0..exemplars.labels.len(), rate)?.or(model.manifest.novelty);
    } else if let Some(n) = &m.novelty {
        let (before, after) = (base_on_replay.as_slice(), model.predict_samples(replayed)?);
        let shift = |score: fn(&crate::infer::Prediction) -> Option<f32>| {
            let med = |ps: &[crate::infer::Prediction]| median(ps.iter().filter_map(score).collect());
            Some(med(&after)? - med(before)?)
        };
        if let Some(moved) = shift(|p| p.novelty) {
            let mut novelty = Novelty { threshold: n.threshold + moved, ..n.clone() };
            // The energy-only threshold (a folder without its memory, an ONNX graph) moves with
            // the energy.
            if let (Some(memory), Some(energy_moved)) = (novelty.memory.as_mut(), shift(|p| p.energy)) {
                memory.energy_threshold += energy_moved;
            }
            model.manifest.novelty = Some(novelty);
        }
    }
    Ok(Adapted { model, record })
}

/// Reads a folder's exemplar memory (`dir` names the file in errors).
pub(crate) fn load_memory(bytes: &[u8], m: &ExemplarMemory, manifest: &Manifest, path: &std::path::Path) -> Result<Exemplars> {
    let got = touchstone_data::io::sha256_hex(bytes);
    if got != m.sha256 {
        return Err(err(
            path,
            format!(
                "checksum {got} differs from model.json's exemplars.sha256 {}: the file is corrupted or not this model's",
                touchstone_data::io::excerpt(&m.sha256, 64)
            ),
        ));
    }
    let ex = Exemplars::from_bytes(bytes, manifest.channel_names.len(), manifest.class_names.len()).map_err(|e| err(path, e))?;
    if ex.labels.len() != m.windows {
        return Err(err(path, format!("{} windows, expected model.json's exemplars.windows {}", ex.labels.len(), m.windows)));
    }
    Ok(ex)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fast::params::Slot;

    fn flat(slots: &[(&str, Vec<usize>)], fill: impl Fn(usize) -> f32) -> FlatParams {
        let (mut out, mut values) = (Vec::new(), Vec::new());
        for (path, shape) in slots {
            let len = shape.iter().product();
            out.push(Slot { path: path.to_string(), shape: shape.clone(), offset: values.len(), len, trainable: true });
            let start = values.len();
            values.extend((0..len).map(|i| fill(start + i)));
        }
        FlatParams { slots: out, values }
    }

    #[test]
    fn a_grown_head_keeps_every_old_weight_and_takes_the_new_columns_from_the_fresh_network() {
        let old = flat(&[("body.weight", vec![2, 3]), ("head.weight", vec![4, 2]), ("head.bias", vec![2])], |i| i as f32);
        let fresh = flat(&[("body.weight", vec![2, 3]), ("head.weight", vec![4, 3]), ("head.bias", vec![3])], |i| -(i as f32) - 1.0);
        let grown = grow_head(&old, &fresh, 2, 3).unwrap();
        assert_eq!(grown.get("body.weight").unwrap(), old.get("body.weight").unwrap());
        let (w, w_old, w_new) = (grown.get("head.weight").unwrap(), old.get("head.weight").unwrap(), fresh.get("head.weight").unwrap());
        for r in 0..4 {
            assert_eq!(&w[r * 3..r * 3 + 2], &w_old[r * 2..r * 2 + 2], "row {r}: the known classes' columns");
            assert_eq!(w[r * 3 + 2], w_new[r * 3 + 2], "row {r}: the new class's column");
        }
        assert_eq!(grown.get("head.bias").unwrap()[..2], old.get("head.bias").unwrap()[..]);
        assert_eq!(grown.get("head.bias").unwrap()[2], fresh.get("head.bias").unwrap()[2]);
        // A tensor that changed otherwise is refused, by name.
        let odd = flat(&[("body.weight", vec![3, 3]), ("head.weight", vec![4, 3]), ("head.bias", vec![3])], |_| 0.0);
        let e = grow_head(&old, &odd, 2, 3).unwrap_err().to_string();
        assert!(e.contains("body.weight"), "{e}");
    }

    #[test]
    fn the_memory_spreads_over_recordings_and_round_trips_exactly() {
        let sample = |class: usize, group: &str, v: f32| Sample {
            signal: Signal::new(vec![v; 8], 2),
            target: Target::Class(class),
            group: Some(group.into()),
            partition: None,
            streams: Vec::new(),
        };
        // Class 0: five windows of run a, one of run b; class 1: two windows.
        let mut samples: Vec<Sample> = (0..5).map(|i| sample(0, "a", i as f32)).collect();
        samples.push(sample(0, "b", 9.0));
        samples.extend([sample(1, "c", 20.0), sample(1, "c", 21.0)]);
        let ds = Dataset {
            name: "t".into(),
            samples,
            channel_names: vec!["x".into(), "y".into()],
            modalities: Vec::new(),
            class_names: vec!["p".into(), "q".into()],
            task: TaskKind::Classification,
            streams: Vec::new(),
            rate_hz: None,
        };
        let ex = Exemplars::select(&ds, 2, 7);
        assert_eq!(ex.labels, vec![0, 0, 1, 1]);
        assert!(ex.signals[..2].iter().any(|s| s.data[0] == 9.0), "run b's only window is kept beside one of run a's");
        assert_eq!(Exemplars::select(&ds, 2, 7), ex, "one seed, one memory");
        let bytes = ex.to_bytes();
        for (i, s) in ex.signals.iter().enumerate() {
            let run = ["a", "b", "c"][if ex.labels[i] == 1 { 2 } else { usize::from(s.data[0] == 9.0) }];
            assert_eq!(ex.recording(i), Some(run), "window {i}");
        }
        // The file keeps the windows, their classes and which share a recording (numbered in
        // window order), not the data's names; one from before it kept them knows none.
        let read = Exemplars::from_bytes(&bytes, 2, 2).unwrap();
        assert_eq!((&read.signals, &read.labels), (&ex.signals, &ex.labels));
        for i in 0..4 {
            for j in 0..4 {
                assert_eq!(read.recording(i) == read.recording(j), ex.recording(i) == ex.recording(j), "windows {i}, {j}");
            }
        }
        assert_eq!(read.recording(0), Some("memory/1"));
        assert_eq!(read.to_bytes(), bytes, "written again, the same file");
        let older = Exemplars { recordings: Vec::new(), ..ex.clone() };
        assert!(!State::from_bytes(&older.to_bytes()).unwrap().names().any(|n| n == "recordings"));
        assert_eq!(Exemplars::from_bytes(&older.to_bytes(), 2, 2).unwrap(), older);
        let e = Exemplars::from_bytes(&bytes, 3, 2).unwrap_err();
        assert!(e.contains("channels"), "{e}");
        let e = Exemplars::from_bytes(&bytes, 2, 1).unwrap_err();
        assert!(e.contains("labels"), "{e}");
        let memory = ex.describe(2, 2);
        assert_eq!((memory.windows, memory.class_windows.clone(), memory.bytes), (4, vec![2, 2], bytes.len() as u64));
    }
}
