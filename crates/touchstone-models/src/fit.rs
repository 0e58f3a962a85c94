//! A model trained on a dataset: the architecture sized from the data, standardisers fitted on
//! the training side, a validation part held out of it, then [`crate::train`]'s loop.

use crate::artifact::{FeatureInput, Manifest, Novelty, StreamInput, TrainedModel, FORMAT_VERSION};
use crate::batch::Prepared;
use crate::fusion::StreamShape;
use crate::registry::{ModelConfig, ModelName};
use crate::train::{train, RunOptions, TrainConfig};
use crate::{ModelError, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;
use touchstone_data::features::Features;
use touchstone_data::split::dataset_holdout;
use touchstone_data::transform::{Standardizer, TargetScale};
use touchstone_data::{Dataset, TaskKind};

/// Options shared by `train` and `cv`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FitOptions {
    /// The model to train.
    pub model: ModelName,
    /// How to train it.
    pub train: TrainConfig,
    /// The data spec, recorded in the manifest.
    pub data_spec: String,
    /// Progress bars on stderr.
    pub show_progress: bool,
    /// Timed single-sample calls for the report's latency (≥ 1000 for the contract).
    pub latency_calls: usize,
    /// Overrides the architecture's dropout rate (0.1).
    pub dropout: Option<f64>,
    /// Refuse, before training, data whose shape needs more memory than this (GiB): a `.ts`
    /// case of 200,000 steps once made HAPTR try 10 TB of attention.
    pub max_memory_gib: f64,
    /// A feature front-end applied to every raw signal before the standardiser (`--features`, at
    /// the data's rate: `Features::at_rate`; `None`: the model's own default, e.g.
    /// `cnn-spectrogram`'s published spectrogram).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub features: Option<Features>,
    /// Windows per class kept in the exemplar memory `adapt` replays (0: none, a smaller
    /// folder that `adapt` refuses).
    #[serde(default = "default_exemplars")]
    pub exemplars: usize,
    /// The share of the validation split's known windows a classifier's novelty threshold lets
    /// through as `unknown` (in (0, 1); [`Novelty::DEFAULT_FALSE_ALARM_RATE`]).
    #[serde(default = "default_false_alarm_rate")]
    pub false_alarm_rate: f64,
}

fn default_exemplars() -> usize {
    crate::adapt::DEFAULT_PER_CLASS
}

fn default_false_alarm_rate() -> f64 {
    Novelty::DEFAULT_FALSE_ALARM_RATE
}

/// The default of [`FitOptions::max_memory_gib`] (`--max-memory-gib`).
pub const DEFAULT_MAX_MEMORY_GIB: f64 = 16.0;

/// What training will hold that the data's shape decides: the standardised samples, and for the
/// attention models the T × T scores of every head and layer of a batch, kept for the backward
/// pass (about three copies: scores, softmax, gradient). An estimate, made to refuse the
/// impossible before the first epoch, not to budget the possible.
///
/// The number of classes counts too: the evaluation holds every sample's probabilities and the
/// report a K × K confusion matrix (counts and row shares, in JSON and Markdown), about 40 bytes
/// a cell in all.
fn check_memory(cfg: &ModelConfig, batch: usize, samples: usize, seq_len: usize, channels: usize, limit_gib: f64) -> Result<()> {
    const GIB: f64 = (1u64 << 30) as f64;
    let classes = cfg.n_classes() as f64;
    let per_class = (classes * classes * 40.0 + samples as f64 * classes * 8.0) / GIB;
    if per_class > limit_gib {
        return Err(ModelError::Invalid(format!(
            "{} classes need about {per_class:.1} GiB for their probabilities and confusion matrix, above --max-memory-gib {limit_gib}: is the label column a class (not an id or a measurement)?",
            cfg.n_classes()
        )));
    }
    let data = per_class + samples as f64 * seq_len as f64 * channels as f64 * 4.0 / GIB;
    let attention = match cfg {
        ModelConfig::Haptr(c) => batch as f64 * c.n_heads as f64 * (seq_len as f64).powi(2) * 4.0 * 3.0 * c.n_layers as f64 / GIB,
        _ => 0.0,
    };
    if data + attention > limit_gib {
        let why = if attention > data {
            format!("attention over {seq_len} × {seq_len} steps for a batch of {batch} needs about {attention:.1} GiB")
        } else {
            format!("{samples} samples of {seq_len} steps × {channels} channels need about {data:.1} GiB")
        };
        return Err(ModelError::Invalid(format!(
            "{why}, above --max-memory-gib {limit_gib}: cut the recordings into shorter windows, lower --batch-size, or raise --max-memory-gib"
        )));
    }
    Ok(())
}

/// Trains `model` on `ds` (all of it is the training side; a validation part is held out of it).
/// With a front-end (`opts.features`, or the model's default) the network learns the front-end's
/// output, and the model keeps the raw channel names and window length for its callers.
pub fn fit(raw: &Dataset, opts: &FitOptions, checkpoint_dir: Option<&Path>) -> Result<TrainedModel> {
    // The model's default front-end is in seconds: steps at the data's rate, recorded in
    // model.json (given features come at the data's rate from the caller's options).
    let front_end = match &opts.features {
        Some(f) => Some(f.clone()),
        None => opts.model.default_features().map(|f| f.at_rate(raw.rate_hz)).transpose()?,
    };
    if opts.model.needs_spectrogram() && front_end.is_none() {
        return Err(ModelError::Invalid(format!("{} reads a spectrogram: pass --features spectrogram[:...]", opts.model.as_str())));
    }
    let featured;
    let ds = match &front_end {
        Some(f) => {
            featured = f.apply_dataset(raw)?;
            &featured
        }
        None => raw,
    };
    let regression = ds.task == TaskKind::Regression;
    let multi_label = ds.task == TaskKind::MultiLabel;
    if ds.task == TaskKind::Classification {
        ds.require_classification()?;
        if ds.class_names.iter().any(|c| c == crate::infer::UNKNOWN) {
            return Err(ModelError::Invalid(format!(
                "{}: class `{}` is what predict calls windows above the novelty threshold: rename the class",
                ds.name,
                crate::infer::UNKNOWN
            )));
        }
    }
    // Regression: one stratum (the holdout stays grouped where the data has groups).
    let split = dataset_holdout(ds, opts.train.val_fraction, opts.train.seed ^ 0x5EED)?;
    let (tr, va) = (ds.subset(&split.train), ds.subset(&split.test));
    let standardizer = Standardizer::fit(&tr);
    let seq_len = ds.max_len();
    let modalities = ds.effective_modalities();
    let target_scale = if regression { Some(TargetScale::fit(&tr)?) } else { None };
    let outputs = if regression { 1 } else { ds.n_classes() };
    let mut cfg = opts.model.config(seq_len, ds.n_channels(), outputs, modalities.iter().map(|m| m.channels.clone()).collect());
    // Modalities at their own rates: each with its own standardisation and fixed length.
    let stream_norms: Vec<Standardizer> = (0..ds.streams.len()).map(|i| Standardizer::fit_stream(&tr, i)).collect();
    let stream_lens = ds.stream_max_lens();
    match (&mut cfg, ds.streams.first()) {
        (ModelConfig::Fusion(c), _) => {
            c.streams = stream_lens
                .iter()
                .zip(&ds.streams)
                .map(|(&seq_len, s)| StreamShape { channels: s.channel_names.len(), seq_len, image: s.image.map(|i| (i.height, i.width)) })
                .collect();
        }
        (_, Some(s)) => {
            return Err(ModelError::Invalid(format!(
                "{} reads one clock, but the data's `{}` modality has its own rate: use a fusion-* model, or load the data resampled onto one clock",
                opts.model.as_str(),
                s.name
            )))
        }
        _ => {}
    }
    if let (ModelConfig::SpectrogramCnn(c), Some(f)) = (&mut cfg, &front_end) {
        c.bins = f.spectrogram().bins();
    }
    if let Some(p) = opts.dropout {
        cfg.set_dropout(p);
    }
    let mut tc = opts.train.clone();
    let auto_patience = tc.patience == 0;
    resolve_auto(&mut tc, tr.len());
    check_memory(&cfg, tc.batch_size, ds.len(), seq_len, ds.n_channels(), opts.max_memory_gib)?;
    if opts.model.modality_attention() && tc.sgdr_period.is_none() {
        // HAPTR2 trains with cosine annealing with warm restarts (thesis section 3.3): three
        // cycles of 1, 2 and 4 periods fill the epochs. Early stopping would cut the last, longest
        // cycle short, so by default all cycles run and the best epoch is kept.
        tc.sgdr_period = Some((tc.epochs / 7).max(1));
        if auto_patience {
            tc.patience = tc.epochs;
        }
    }
    let ptr = Prepared::new(&tr, &standardizer, seq_len, target_scale.as_ref())?.with_streams(&tr, &stream_norms, &stream_lens)?;
    let pva = Prepared::new(&va, &standardizer, seq_len, target_scale.as_ref())?.with_streams(&va, &stream_norms, &stream_lens)?;
    let out = train(&cfg, &tc, &ptr, &pva, &RunOptions { checkpoint_dir, show_progress: opts.show_progress, ..Default::default() })?;
    let params = out.model.trainable_params();
    // The exemplar memory `adapt` replays: raw training windows of each class.
    let exemplars = (ds.task == TaskKind::Classification && ds.streams.is_empty() && opts.exemplars > 0)
        .then(|| crate::adapt::Exemplars::select(&raw.subset(&split.train), opts.exemplars, opts.train.seed));
    let manifest = Manifest {
        format_version: FORMAT_VERSION,
        model: opts.model.as_str().to_string(),
        config: cfg,
        channel_names: raw.channel_names.clone(),
        modalities,
        class_names: ds.class_names.clone(),
        standardizer,
        train: tc,
        history: out.history,
        best_epoch: out.best_epoch,
        data_spec: opts.data_spec.clone(),
        train_samples_per_s: out.samples_per_s,
        train_s: out.train_s,
        engine: out.engine.as_str().into(),
        params,
        holdout_fraction: None,
        weights_sha256: None,
        target_scale,
        multi_label,
        streams: ds
            .streams
            .iter()
            .zip(stream_norms)
            .zip(&stream_lens)
            .map(|((stream, standardizer), &seq_len)| StreamInput { stream: stream.clone(), standardizer, seq_len })
            .collect(),
        features: front_end.map(|front_end| FeatureInput { front_end, input_len: raw.max_len() }),
        novelty: None,
        exemplars: exemplars.as_ref().map(|e| e.describe(opts.exemplars, ds.n_classes())),
        adaptations: Vec::new(),
    };
    let front_end = manifest.plan_front_end().map_err(ModelError::Invalid)?;
    let mut model = TrainedModel {
        manifest,
        net: out.model,
        fast: Default::default(),
        device: crate::device::inference_device(),
        front_end,
        unknown: true,
        exemplars,
        memory_index: Default::default(),
    };
    // The novelty threshold, on the validation windows: known classes the weights never saw (as
    // raw samples, through the same path predict takes).
    if ds.task == TaskKind::Classification && !split.test.is_empty() {
        let held_out = raw.subset(&split.test);
        model.manifest.novelty = model.calibrate_novelty(&held_out.samples, opts.false_alarm_rate)?;
    }
    Ok(model)
}

/// `epochs = 0` / `batch_size = 0` / `patience = 0` mean "choose from the data": small sets get small batches
/// and enough epochs for about 2000 optimiser steps (30 to 300 epochs), large sets batch 32.
pub fn resolve_auto(tc: &mut TrainConfig, n_train: usize) {
    if tc.batch_size == 0 {
        tc.batch_size = if n_train < 512 { 16 } else { 32 };
    }
    if tc.epochs == 0 {
        let steps = n_train.div_ceil(tc.batch_size).max(1);
        tc.epochs = 2000usize.div_ceil(steps).clamp(30, 300);
    }
    if tc.patience == 0 {
        // Small validation sets are noisy: give them a longer leash.
        tc.patience = (tc.epochs / 4).max(10);
    }
}
