//! The training loop: AdamW, cosine (or SGDR) schedule, early stopping on validation loss with
//! best-checkpoint keeping, optional class weights, a progress bar, and resumption from the
//! last checkpoint. Every random choice (init, shuffles, dropout) derives from the seed, and the
//! backend RNG is re-seeded at each epoch, so a resumed run equals an uninterrupted one.

use crate::batch::Prepared;
use crate::fast::train::{AdamState, StepBatch};
use crate::fast::FastTrainer;
use crate::registry::ModelConfig;
use crate::Classifier;
use crate::{training_turn, ModelError, Result};
use burn::module::Module;
use burn::nn::loss::{CrossEntropyLossConfig, HuberLossConfig, MseLoss, Reduction};
use burn::optim::{AdamWConfig, GradientsParams};
use burn::tensor::{Device, Tensor};
use indicatif::{ProgressBar, ProgressStyle};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::Instant;
use touchstone_data::io::CrashHook;

/// Which implementation runs the training steps: the fast CPU engine (`fast::train`: HAPTR and
/// HAPTR2 on class labels) or burn's autodiff (every model). `Fast` falls back to burn where the
/// fast engine does not cover the model or the task; [`TrainOutcome::engine`] says which ran.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Engine {
    /// The hand-written CPU engine (`touchstone-fast`).
    #[default]
    Fast,
    /// burn's autodiff.
    Burn,
}

impl Engine {
    /// `fast` or `burn`, or an error naming the flag.
    pub fn parse(s: &str) -> Result<Engine> {
        match s {
            "fast" => Ok(Engine::Fast),
            "burn" => Ok(Engine::Burn),
            other => Err(ModelError::Invalid(format!("--engine `{other}`: expected fast or burn"))),
        }
    }
    /// The name `parse` reads.
    pub fn as_str(&self) -> &'static str {
        match self {
            Engine::Fast => "fast",
            Engine::Burn => "burn",
        }
    }
}

/// How a model is trained (stored in the manifest).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TrainConfig {
    /// Most epochs.
    pub epochs: usize,
    /// Samples per step.
    pub batch_size: usize,
    /// Initial learning rate.
    pub lr: f64,
    /// Learning rate at the end of the cosine schedule.
    pub min_lr: f64,
    /// AdamW's decoupled weight decay.
    pub weight_decay: f64,
    /// Stop after this many epochs without a better validation loss.
    pub patience: usize,
    /// Fraction of the training side held out (grouped, stratified) for validation.
    pub val_fraction: f64,
    /// Weight the loss by inverse class frequency.
    pub class_weighted: bool,
    /// Cosine annealing with warm restarts every `sgdr_period` epochs (doubling), else one cosine.
    pub sgdr_period: Option<usize>,
    /// Clip each gradient tensor to this L2 norm.
    pub grad_clip: Option<f32>,
    /// Training-time augmentation.
    pub augment: crate::batch::Augment,
    /// Seeds initialisation, shuffles, augmentation and dropout.
    pub seed: u64,
    /// Regression loss: Huber with this delta (standardised target units), else MSE.
    pub huber_delta: Option<f64>,
    /// The engine asked for (`fast` where the model has it, else burn).
    pub engine: Engine,
    /// Which epoch's weights the run returns: the lowest validation loss (default) or the last.
    pub keep_epoch: KeepEpoch,
}

/// The epoch a training run returns (`--keep-epoch`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum KeepEpoch {
    /// The lowest validation loss (best-epoch restore).
    #[default]
    Best,
    /// The last epoch run: with a schedule that ends at its minimum rate (cosine, SGDR) a choice
    /// no noisy validation split can swing.
    Last,
}

impl KeepEpoch {
    /// `best` or `last`, or an error naming the flag.
    pub fn parse(s: &str) -> Result<KeepEpoch> {
        match s {
            "best" => Ok(KeepEpoch::Best),
            "last" => Ok(KeepEpoch::Last),
            other => Err(ModelError::Invalid(format!("--keep-epoch `{other}`: expected best or last"))),
        }
    }
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            epochs: 40,
            batch_size: 32,
            lr: 1e-3,
            min_lr: 1e-4,
            weight_decay: 1e-3,
            patience: 12,
            val_fraction: 0.15,
            class_weighted: true,
            sgdr_period: None,
            grad_clip: Some(1.0),
            augment: crate::batch::Augment::default(),
            seed: 42,
            huber_delta: None,
            engine: Engine::Fast,
            keep_epoch: KeepEpoch::Best,
        }
    }
}

impl TrainConfig {
    /// Learning rate at fractional epoch `e` (0-based).
    pub fn lr_at(&self, e: f64) -> f64 {
        let (pos, len) = match self.sgdr_period {
            Some(p) if p > 0 => {
                // Periods p, 2p, 4p, ...: find the one containing e.
                let (mut start, mut len) = (0.0, p as f64);
                while e >= start + len {
                    start += len;
                    len *= 2.0;
                }
                (e - start, len)
            }
            _ => (e, self.epochs.max(1) as f64),
        };
        let cos = 0.5 * (1.0 + (std::f64::consts::PI * (pos / len).min(1.0)).cos());
        self.min_lr + (self.lr - self.min_lr) * cos
    }
}

/// One epoch of training.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochRecord {
    /// The epoch, from 1.
    pub epoch: usize,
    /// Its learning rate.
    pub lr: f64,
    /// Mean training loss.
    pub train_loss: f64,
    /// Classification only (0 for a regression target).
    pub train_accuracy: f64,
    /// Validation loss.
    pub val_loss: f64,
    /// Validation accuracy (0 for a regression target).
    pub val_accuracy: f64,
    /// Wall time, s.
    pub seconds: f64,
    /// Regression: mean absolute error in the target's units.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub train_mae: Option<f64>,
    /// Regression: validation MAE in the target's units.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub val_mae: Option<f64>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct CheckpointState {
    config: ModelConfig,
    train: TrainConfig,
    history: Vec<EpochRecord>,
    best_epoch: usize,
    best_val_loss: f64,
    stale: usize,
}

/// What a training run returns.
pub struct TrainOutcome {
    /// The best model (lowest validation loss), in inference mode on the inference device.
    pub model: Classifier,
    /// Every epoch's record.
    pub history: Vec<EpochRecord>,
    /// The epoch whose weights `model` holds.
    pub best_epoch: usize,
    /// Training throughput over all epochs run in this process (forward + backward + step).
    pub samples_per_s: f64,
    /// Training wall time, s.
    pub train_s: f64,
    /// The epoch a checkpoint resumed from.
    pub resumed_from_epoch: Option<usize>,
    /// The engine that ran the steps.
    pub engine: Engine,
}

/// How one invocation of [`train`] runs (as opposed to what it trains).
#[derive(Debug, Clone, Default)]
pub struct RunOptions<'a> {
    /// Keep the state after every epoch here; a run finding a matching state resumes from it.
    pub checkpoint_dir: Option<&'a Path>,
    /// Progress bars on stderr.
    pub show_progress: bool,
    /// Stop (as if interrupted) once this many epochs in total are done.
    pub stop_after_epochs: Option<usize>,
    /// Start from these weights instead of the seed's initialisation (`adapt`: a trained model,
    /// its head grown); they must be `cfg`'s architecture.
    pub initial: Option<&'a crate::fast::params::FlatParams>,
    /// Pull the weights toward these values with strength λ (the gradient of λ/2 ‖θ − θ₀‖²;
    /// NaN entries are free): `adapt`'s guard against drifting away from the base model
    /// (L2-SP, Li et al. 2018). The fast engine applies it; burn's runs are refused with one.
    pub anchor: Option<(&'a [f32], f32)>,
    /// Keep the first classes' logits close to a teacher's (knowledge distillation): `adapt`'s
    /// guard against the known classes drifting apart. The fast engine applies it; burn's runs
    /// are refused with one.
    pub distill: Option<DistillTargets<'a>>,
}

/// A teacher's soft targets for every training sample (`targets` `[N][classes]`, rows in the
/// training set's order), the temperature they were taken at and the term's weight.
#[derive(Debug, Clone, Copy)]
pub struct DistillTargets<'a> {
    /// `[N][classes]` probabilities at `temperature`.
    pub targets: &'a [f32],
    /// Classes each row covers (the first of the model's).
    pub classes: usize,
    /// Temperature τ.
    pub temperature: f32,
    /// Weight beside the cross-entropy.
    pub strength: f32,
}

/// Trains `cfg` on `train`, selecting the epoch by loss on `val`.
pub fn train(cfg: &ModelConfig, tc: &TrainConfig, train: &Prepared, val: &Prepared, run: &RunOptions) -> Result<TrainOutcome> {
    let (checkpoint_dir, show_progress) = (run.checkpoint_dir, run.show_progress);
    let _turn = training_turn();
    if train.is_empty() || val.is_empty() {
        return Err(ModelError::Invalid("training and validation sets must both have samples".into()));
    }
    if tc.batch_size == 0 || tc.epochs == 0 {
        return Err(ModelError::Invalid("epochs and batch size must be at least 1".into()));
    }
    let device = crate::device::training_device();
    device.seed(tc.seed);
    let mut model = cfg.init(&device);
    if let Some(p) = run.initial {
        let shapes = |f: &crate::fast::params::FlatParams| f.slots.iter().map(|s| s.shape.clone()).collect::<Vec<_>>();
        if shapes(p) != shapes(&crate::fast::params::FlatParams::of(&model)) {
            return Err(ModelError::Invalid("the initial weights are not this configuration's network".into()));
        }
        model = p.write_into(model);
    }
    let mut optim = optimizer(tc).init();
    let mut state =
        CheckpointState { config: cfg.clone(), train: tc.clone(), history: Vec::new(), best_epoch: 0, best_val_loss: f64::INFINITY, stale: 0 };
    let mut resumed_from_epoch = None;
    let mut resumed_generation = None;
    if let Some(dir) = checkpoint_dir {
        if let Some((s, m, generation)) = load_checkpoint(dir, cfg, tc, &device)? {
            resumed_from_epoch = Some(s.history.len());
            state = s;
            model = m;
            // The optimiser state of the engine that wrote the checkpoint; resumed on the other
            // engine, the weights and history carry over and the Adam moments start afresh.
            let burn_optim = generation.join("last-optim.bpk");
            if burn_optim.exists() {
                optim = optim.load(&burn_optim).map_err(|e| artifact_err(&generation, e))?;
            }
            resumed_generation = Some(generation);
        }
    }
    let weights = class_weights(&train.labels, cfg.n_classes(), tc.class_weighted && !train.is_regression() && !train.is_multilabel());
    // A class with no training samples never weighs a term of the loss, but burn requires every
    // weight to be positive (its 0 panicked inside burn): give it 1, which changes nothing.
    let weights = weights.map(|w| w.into_iter().map(|v| if v > 0.0 { v } else { 1.0 }).collect::<Vec<_>>());
    if (run.anchor.is_some() || run.distill.is_some()) && !fast_engine_covers(cfg, tc, train) {
        return Err(ModelError::Invalid(
            "a pull toward anchor weights and distillation run on the fast engine only (HAPTR and HAPTR2 on class labels)".into(),
        ));
    }
    if let Some(d) = run.distill {
        if d.targets.len() != train.len() * d.classes || d.classes == 0 || d.temperature.is_nan() || d.temperature <= 0.0 {
            return Err(ModelError::Invalid(format!(
                "distillation targets: {} values for {} samples of {} classes at temperature {}, expected one row per sample and τ > 0",
                d.targets.len(),
                train.len(),
                d.classes,
                d.temperature
            )));
        }
    }
    if fast_engine_covers(cfg, tc, train) {
        let resumed = resumed_from_epoch.zip(resumed_generation);
        return train_fast(cfg, tc, train, val, run, model, state, resumed, weights, &device);
    }
    let loss_fn = Loss {
        classes: CrossEntropyLossConfig::new().with_weights(weights).init(&device),
        huber: tc.huber_delta.map(|d| HuberLossConfig::new(d as f32).init()),
    };
    let steps_per_epoch = train.len().div_ceil(tc.batch_size);
    let bar = progress_bar(show_progress, tc.epochs as u64 * steps_per_epoch as u64);
    bar.set_position((state.history.len() * steps_per_epoch) as u64);
    let t_all = Instant::now();
    let mut seen = 0usize;
    // The best epoch's weights as a record: a snapshot. (A `clone()` of the module would not
    // do: BatchNorm's running statistics live behind an `Arc` shared by clones, so later steps
    // would keep updating the "best" model's statistics under its old weights.)
    let mut best_record = match &resumed_generation {
        Some(g) if g.join("best.bpk").exists() => Some(burn::store::ModuleRecord::load(g.join("best.bpk")).map_err(|e| artifact_err(g, e))?),
        _ => None,
    };
    for epoch in state.history.len()..tc.epochs {
        if (state.stale >= tc.patience && epoch > 0) || run.stop_after_epochs.is_some_and(|n| epoch >= n) {
            break;
        }
        let t0 = Instant::now();
        device.seed(tc.seed.wrapping_mul(1_000_003).wrapping_add(epoch as u64 + 1));
        let mut order: Vec<usize> = (0..train.len()).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(tc.seed ^ (epoch as u64 + 1).wrapping_mul(0x9E37_79B9));
        order.shuffle(&mut rng);
        let (mut loss_sum, mut correct, mut abs_err) = (0.0f64, 0.0f64, 0.0f64);
        let mut lr = tc.lr;
        for (step, idx) in order.chunks(tc.batch_size).enumerate() {
            // BatchNorm needs at least two samples in training mode.
            if idx.len() < 2 {
                continue;
            }
            lr = tc.lr_at(epoch as f64 + step as f64 / steps_per_epoch as f64);
            let (input, y) = train.batch_augmented(idx, &device, &tc.augment, &mut rng);
            let (out, _) = model.forward_batch(input);
            let loss = if train.is_regression() {
                let target = train.values_batch(idx, &device);
                abs_err += sum_abs(out.clone(), target.clone());
                loss_fn.regression(out, target)
            } else if train.is_multilabel() {
                let target = train.multi_batch(idx, &device);
                correct += label_hits(out.clone(), target.clone());
                bce_with_logits(out, target)
            } else {
                correct += count_correct(out.clone(), &train.labels, idx) as f64;
                loss_fn.classes.forward(out, y)
            };
            let l = scalar(loss.clone());
            if !l.is_finite() {
                return Err(ModelError::Invalid(format!("training diverged at epoch {} (loss {l}); try a lower --lr", epoch + 1)));
            }
            loss_sum += l * idx.len() as f64;
            let grads = GradientsParams::from_grads(loss.backward(), &model);
            model = optim.step(lr, model, grads);
            seen += idx.len();
            bar.inc(1);
        }
        let (val_loss, val_acc, val_mae) = evaluate_loss(&model.valid(), val, &loss_fn, tc.batch_size.max(64), &device);
        let epoch_sums = EpochSums { lr, loss_sum, correct, abs_err, val_loss, val_acc, val_mae, t0 };
        let improved = end_epoch(&mut state, epoch, tc, train, &epoch_sums, &bar, show_progress);
        if improved {
            best_record = Some(model.clone().into_record());
        }
        if let Some(dir) = checkpoint_dir {
            save_checkpoint(dir, &state, &model, OptimState::Burn(&optim), improved)?;
        }
    }
    bar.finish_and_clear();
    let train_s = t_all.elapsed().as_secs_f64();
    let best = match best_record {
        Some(r) if tc.keep_epoch == KeepEpoch::Best => {
            cfg.init(&device).try_load_record(r).map_err(|e| ModelError::Invalid(format!("restoring the best epoch: {e}")))?
        }
        _ => model,
    };
    let inference = crate::device::inference_device();
    Ok(TrainOutcome {
        model: best.valid().to_device(&inference),
        best_epoch: kept_epoch(tc, &state),
        history: state.history,
        samples_per_s: if train_s > 0.0 { seen as f64 / train_s } else { 0.0 },
        train_s,
        resumed_from_epoch,
        engine: Engine::Burn,
    })
}

/// One epoch's running sums, and its validation figures.
struct EpochSums {
    lr: f64,
    loss_sum: f64,
    correct: f64,
    abs_err: f64,
    val_loss: f64,
    val_acc: f64,
    val_mae: Option<f64>,
    t0: Instant,
}

/// The epoch whose weights a run returns (1-based): the best, or with `--keep-epoch last` the
/// last one run.
fn kept_epoch(tc: &TrainConfig, state: &CheckpointState) -> usize {
    match tc.keep_epoch {
        KeepEpoch::Best => state.best_epoch,
        KeepEpoch::Last => state.history.len(),
    }
}

/// The end of an epoch on either engine: its record, the progress line, the best-epoch and
/// patience bookkeeping. True when the epoch is the best so far.
fn end_epoch(
    state: &mut CheckpointState,
    epoch: usize,
    tc: &TrainConfig,
    train: &Prepared,
    e: &EpochSums,
    bar: &ProgressBar,
    show_progress: bool,
) -> bool {
    let regression = train.is_regression();
    let rec = EpochRecord {
        epoch: epoch + 1,
        lr: e.lr,
        train_loss: e.loss_sum / train.len() as f64,
        train_accuracy: if regression { 0.0 } else { e.correct / train.len() as f64 },
        val_loss: e.val_loss,
        val_accuracy: e.val_acc,
        seconds: e.t0.elapsed().as_secs_f64(),
        train_mae: regression.then(|| e.abs_err / train.len() as f64 * train.value_sd),
        val_mae: e.val_mae,
    };
    let (metric, train_m, val_m) = match (rec.train_mae, rec.val_mae) {
        (Some(t), Some(v)) => ("mae", t, v),
        _ => ("acc", rec.train_accuracy, rec.val_accuracy),
    };
    bar.set_message(format!(
        "epoch {}/{} loss {:.3} {metric} {train_m:.3} | val loss {:.3} {metric} {val_m:.3}",
        rec.epoch, tc.epochs, rec.train_loss, rec.val_loss
    ));
    if !show_progress {
        // Without a terminal bar, still say where training is (one line per epoch).
        touchstone_data::note!(
            "epoch {}/{} loss {:.4} {metric} {train_m:.4} val_loss {:.4} val_{metric} {val_m:.4} ({:.1}s)",
            rec.epoch,
            tc.epochs,
            rec.train_loss,
            rec.val_loss,
            rec.seconds
        );
    }
    let improved = e.val_loss < state.best_val_loss - 1e-6;
    if improved {
        state.best_val_loss = e.val_loss;
        state.best_epoch = epoch + 1;
        state.stale = 0;
    } else {
        state.stale += 1;
    }
    state.history.push(rec);
    improved
}

/// Whether the fast engine trains this run: asked for, a HAPTR / HAPTR2, one class per sample,
/// no streams.
pub(crate) fn fast_engine_covers(cfg: &ModelConfig, tc: &TrainConfig, train: &Prepared) -> bool {
    tc.engine == Engine::Fast && matches!(cfg, ModelConfig::Haptr(_)) && !train.is_regression() && !train.is_multilabel() && train.streams.is_empty()
}

/// The training loop on the fast engine: the same schedule, shuffles, augmentation draws,
/// validation, early stopping, best-epoch restore and checkpoints as on burn.
#[allow(clippy::too_many_arguments)]
fn train_fast(
    cfg: &ModelConfig,
    tc: &TrainConfig,
    train: &Prepared,
    val: &Prepared,
    run: &RunOptions,
    model: Classifier,
    mut state: CheckpointState,
    resumed: Option<(usize, std::path::PathBuf)>,
    weights: Option<Vec<f32>>,
    device: &Device,
) -> Result<TrainOutcome> {
    let ModelConfig::Haptr(h) = cfg else { return Err(ModelError::Invalid("the fast engine trains HAPTR and HAPTR2".into())) };
    let mut tr = FastTrainer::new(&model, h.dropout)?;
    let mut best: Option<Vec<f32>> = None;
    if let Some((_, g)) = &resumed {
        if let Some(adam) = load_adam(g, tr.params.values.len())? {
            tr.adam = adam;
        }
        if g.join("best.bpk").exists() {
            let b = cfg.init(device).try_load_file(g.join("best.bpk")).map_err(|e| artifact_err(g, e))?;
            best = Some(crate::fast::params::FlatParams::of(&b).values);
        }
    }
    let steps_per_epoch = train.len().div_ceil(tc.batch_size);
    let bar = progress_bar(run.show_progress, tc.epochs as u64 * steps_per_epoch as u64);
    bar.set_position((state.history.len() * steps_per_epoch) as u64);
    let t_all = Instant::now();
    let mut seen = 0usize;
    let template = model;
    for epoch in state.history.len()..tc.epochs {
        if (state.stale >= tc.patience && epoch > 0) || run.stop_after_epochs.is_some_and(|n| epoch >= n) {
            break;
        }
        let t0 = Instant::now();
        let mut order: Vec<usize> = (0..train.len()).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(tc.seed ^ (epoch as u64 + 1).wrapping_mul(0x9E37_79B9));
        order.shuffle(&mut rng);
        let (mut loss_sum, mut correct) = (0.0f64, 0.0f64);
        let mut lr = tc.lr;
        for (step, idx) in order.chunks(tc.batch_size).enumerate() {
            // BatchNorm needs at least two samples in training mode (as on burn).
            if idx.len() < 2 {
                continue;
            }
            lr = tc.lr_at(epoch as f64 + step as f64 / steps_per_epoch as f64);
            let (x, valid) = train.signal_augmented(idx, &tc.augment, &mut rng);
            let labels: Vec<usize> = idx.iter().map(|&i| train.labels[i]).collect();
            let step_seed = tc.seed.wrapping_mul(1_000_003) ^ (((epoch as u64) << 32) | step as u64);
            let soft: Option<Vec<f32>> =
                run.distill.map(|d| idx.iter().flat_map(|&i| &d.targets[i * d.classes..(i + 1) * d.classes]).copied().collect());
            let distill = run.distill.zip(soft.as_deref()).map(|(d, targets)| crate::fast::train::Distill {
                targets,
                temperature: d.temperature,
                strength: d.strength,
            });
            let r = tr.forward_backward(&StepBatch { x: &x, valid: &valid, labels: &labels, distill }, weights.as_deref(), step_seed)?;
            if !r.loss.is_finite() {
                return Err(ModelError::Invalid(format!("training diverged at epoch {} (loss {}); try a lower --lr", epoch + 1, r.loss)));
            }
            loss_sum += r.loss * idx.len() as f64;
            correct += r.correct as f64;
            if let Some((anchor, strength)) = run.anchor {
                for ((g, &v), &a) in tr.grads.iter_mut().zip(&tr.params.values).zip(anchor) {
                    if !a.is_nan() {
                        *g += strength * (v - a);
                    }
                }
            }
            tr.adamw_step(lr, tc.weight_decay, tc.grad_clip);
            seen += idx.len();
            bar.inc(1);
        }
        let net = tr.write_into(template.clone());
        let (val_loss, val_acc) = fast_val_loss(&net.valid(), val, weights.as_deref(), tc.batch_size.max(64))?;
        let epoch_sums = EpochSums { lr, loss_sum, correct, abs_err: 0.0, val_loss, val_acc, val_mae: None, t0 };
        let improved = end_epoch(&mut state, epoch, tc, train, &epoch_sums, &bar, run.show_progress);
        if improved {
            best = Some(tr.params.values.clone());
        }
        if let Some(dir) = run.checkpoint_dir {
            save_checkpoint(dir, &state, &net, OptimState::Fast(&tr.adam), improved)?;
        }
    }
    bar.finish_and_clear();
    let train_s = t_all.elapsed().as_secs_f64();
    let mut flat = tr.params.clone();
    if let (Some(b), KeepEpoch::Best) = (best, tc.keep_epoch) {
        flat.values = b;
    }
    let model = flat.write_into(cfg.init(device));
    Ok(TrainOutcome {
        model: model.valid().to_device(&crate::device::inference_device()),
        best_epoch: kept_epoch(tc, &state),
        history: state.history,
        samples_per_s: if train_s > 0.0 { seen as f64 / train_s } else { 0.0 },
        train_s,
        resumed_from_epoch: resumed.map(|(n, _)| n),
        engine: Engine::Fast,
    })
}

/// Validation loss (class-weighted cross-entropy, averaged per chunk as burn's loss is) and
/// accuracy of a HAPTR / HAPTR2 on the fast inference path.
fn fast_val_loss(net: &Classifier, data: &Prepared, weights: Option<&[f32]>, chunk: usize) -> Result<(f64, f64)> {
    let mut fast = crate::fast::FastHaptr::from_classifier(net)?;
    let (t, c) = (data.seq_len, data.channels);
    let idx: Vec<usize> = (0..data.len()).collect();
    let (mut loss, mut correct) = (0.0f64, 0usize);
    for part in idx.chunks(chunk) {
        let (x, valid) = data.signal(part);
        let (mut num, mut den) = (0.0f64, 0.0f64);
        for (s, &i) in part.iter().enumerate() {
            let logits = fast.forward(&x[s * t * c..(s + 1) * t * c], valid[s], None);
            let y = data.labels[i];
            let max = logits.iter().fold(f32::NEG_INFINITY, |a, &v| a.max(v)) as f64;
            let lse = max + logits.iter().map(|&v| (v as f64 - max).exp()).sum::<f64>().ln();
            let w = weights.map_or(1.0, |w| w[y] as f64);
            num += w * (lse - logits[y] as f64);
            den += w;
            let arg = logits.iter().enumerate().fold(0, |b, (k, &v)| if v > logits[b] { k } else { b });
            correct += (arg == y) as usize;
        }
        loss += num / den * part.len() as f64;
    }
    let n = data.len() as f64;
    Ok((loss / n, correct as f64 / n))
}

fn optimizer(tc: &TrainConfig) -> AdamWConfig {
    let mut c = AdamWConfig::new().with_weight_decay(tc.weight_decay as f32);
    if let Some(clip) = tc.grad_clip {
        c = c.with_grad_clipping(Some(burn::optim::grad_clipping::GradientClippingConfig::Norm(clip)));
    }
    c
}

fn class_weights(labels: &[usize], k: usize, on: bool) -> Option<Vec<f32>> {
    if !on {
        return None;
    }
    let mut counts = vec![0usize; k];
    for &l in labels {
        counts[l] += 1;
    }
    let n = labels.len() as f32;
    let present = counts.iter().filter(|&&c| c > 0).count().max(1) as f32;
    Some(counts.iter().map(|&c| if c > 0 { n / (present * c as f32) } else { 0.0 }).collect())
}

pub(crate) fn scalar(t: Tensor<1>) -> f64 {
    t.into_data().try_to_vec::<f32>().map(|v| v[0] as f64).unwrap_or(f64::NAN)
}

fn count_correct(logits: Tensor<2>, labels: &[usize], idx: &[usize]) -> usize {
    let pred: Vec<i64> = logits.argmax(1).into_data().iter::<i64>().collect();
    pred.iter().zip(idx).filter(|(p, &i)| **p as usize == labels[i]).count()
}

/// Multi-label loss: binary cross-entropy on the logits, averaged over samples and labels,
/// in the stable form max(x, 0) − x·y + log(1 + e^−|x|).
fn bce_with_logits(logits: Tensor<2>, target: Tensor<2>) -> Tensor<1> {
    let stable = logits.clone().clamp_min(0.0) - logits.clone() * target + logits.abs().neg().exp().log1p();
    stable.mean()
}

/// Multi-label: per sample, the fraction of labels decided right at probability 0.5 (logit 0),
/// summed over the batch.
fn label_hits(logits: Tensor<2>, target: Tensor<2>) -> f64 {
    let l = logits.dims()[1].max(1) as f64;
    let right = logits.greater_equal_elem(0.0).float().equal(target).float().sum();
    scalar(right) / l
}

/// The training loss: (weighted) cross-entropy for classes; MSE or Huber on standardised reals.
struct Loss {
    classes: burn::nn::loss::CrossEntropyLoss,
    huber: Option<burn::nn::loss::HuberLoss>,
}

impl Loss {
    fn regression(&self, pred: Tensor<2>, target: Tensor<2>) -> Tensor<1> {
        match &self.huber {
            Some(h) => h.forward(pred, target, Reduction::Mean),
            None => MseLoss::new().forward(pred, target, Reduction::Mean),
        }
    }
}

fn sum_abs(pred: Tensor<2>, target: Tensor<2>) -> f64 {
    scalar((pred - target).abs().sum())
}

/// Mean loss and accuracy (classification) or mean absolute error in target units
/// (regression) on a prepared set, in inference mode.
fn evaluate_loss(model: &Classifier, data: &Prepared, loss_fn: &Loss, batch: usize, device: &Device) -> (f64, f64, Option<f64>) {
    let idx: Vec<usize> = (0..data.len()).collect();
    let (mut loss, mut correct, mut abs_err) = (0.0, 0.0f64, 0.0);
    for chunk in idx.chunks(batch) {
        let (input, y) = data.batch(chunk, device);
        let (out, _) = model.forward_batch(input);
        if data.is_regression() {
            let target = data.values_batch(chunk, device);
            abs_err += sum_abs(out.clone(), target.clone());
            loss += scalar(loss_fn.regression(out, target)) * chunk.len() as f64;
        } else if data.is_multilabel() {
            let target = data.multi_batch(chunk, device);
            correct += label_hits(out.clone(), target.clone());
            loss += scalar(bce_with_logits(out, target)) * chunk.len() as f64;
        } else {
            correct += count_correct(out.clone(), &data.labels, chunk) as f64;
            loss += scalar(loss_fn.classes.forward(out, y)) * chunk.len() as f64;
        }
    }
    let n = data.len() as f64;
    let mae = data.is_regression().then(|| abs_err / n * data.value_sd);
    (loss / n, if mae.is_some() { 0.0 } else { correct / n }, mae)
}

pub(crate) fn progress_bar(show: bool, total: u64) -> ProgressBar {
    if !show {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(total);
    bar.set_style(ProgressStyle::with_template("{bar:30} {pos}/{len} steps [{elapsed_precise} ETA {eta_precise}] {msg}").expect("valid template"));
    bar
}

fn artifact_err(dir: &Path, e: impl std::fmt::Display) -> ModelError {
    ModelError::Artifact { path: dir.to_path_buf(), msg: format!("checkpoint: {e}") }
}

// ---- Checkpoints ----
//
// A checkpoint is one generation folder `gen-NNNNNN` (NNNNNN = epochs done) holding the model
// after that epoch (`last.bpk`), the best model so far (`best.bpk`), the optimiser
// (`last-optim.bpk`) and the loop's state (`state.json`). It is written whole under a temporary
// name and committed by one rename of the folder, so a kill at any instant leaves either the old
// generation or the new one complete — never a mix. Resume reads the newest generation; older
// ones, and temporary folders of killed runs, are removed.

const GENERATION: &str = "gen-";
const WRITING: &str = ".writing-";
/// Files of the pre-generation layout, removed with the rest of a checkpoint.
const LEGACY_FILES: [&str; 4] = ["last.bpk", "best.bpk", "last-optim.bpk", "state.json"];

/// The kill test's crash points in checkpoint writing: `TOUCHSTONE_ABORT_AT_CHECKPOINT_STEP=N`
/// aborts at the N-th step, counted from 1 over the run (see [`CrashHook`]).
static CHECKPOINT_CRASH: CrashHook = CrashHook::new("TOUCHSTONE_ABORT_AT_CHECKPOINT_STEP");

fn crash_point() {
    CHECKPOINT_CRASH.point();
}

/// Committed generations in `dir`, oldest first.
fn generations(dir: &Path) -> Result<Vec<(usize, std::path::PathBuf)>> {
    let mut gens = Vec::new();
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(gens),
        Err(e) => return Err(artifact_err(dir, e)),
    };
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        if let Some(n) = name.strip_prefix(GENERATION).and_then(|n| n.parse::<usize>().ok()) {
            gens.push((n, entry.path()));
        }
    }
    gens.sort();
    Ok(gens)
}

/// Removes what a checkpoint folder holds of ours — generations, temporary folders of killed
/// runs, the pre-generation files — and nothing else (`--no-resume` keeps a user's own files).
pub fn clear_checkpoint(dir: &Path) -> Result<()> {
    remove_stale(dir)?;
    for (_, g) in generations(dir)? {
        std::fs::remove_dir_all(&g).map_err(|e| artifact_err(&g, e))?;
    }
    for f in LEGACY_FILES {
        let p = dir.join(f);
        if p.exists() {
            std::fs::remove_file(&p).map_err(|e| artifact_err(&p, e))?;
        }
    }
    Ok(())
}

/// Removes temporary generation folders a killed run left behind.
fn remove_stale(dir: &Path) -> Result<()> {
    let Ok(entries) = std::fs::read_dir(dir) else { return Ok(()) };
    for entry in entries.flatten() {
        if entry.file_name().to_string_lossy().starts_with(WRITING) {
            std::fs::remove_dir_all(entry.path()).map_err(|e| artifact_err(&entry.path(), e))?;
        }
    }
    Ok(())
}

/// The optimiser state a checkpoint keeps: burn's record, or the fast engine's Adam moments.
enum OptimState<'a> {
    Burn(&'a burn::optim::ModuleOptimizer),
    Fast(&'a AdamState),
}

const ADAM_FILE: &str = "last-adam.bin";
const ADAM_MAGIC: &[u8; 8] = b"TSADAM01";

/// The fast engine's Adam state: magic, step count (u32), length (u64), then the first and
/// second moments as little-endian f32.
fn adam_bytes(a: &AdamState) -> Vec<u8> {
    let mut out = Vec::with_capacity(20 + 8 * a.m.len());
    out.extend_from_slice(ADAM_MAGIC);
    out.extend_from_slice(&a.time.to_le_bytes());
    out.extend_from_slice(&(a.m.len() as u64).to_le_bytes());
    for v in a.m.iter().chain(&a.v) {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out
}

/// The Adam state a fast-engine checkpoint holds (None when the checkpoint came from burn).
fn load_adam(generation: &Path, n: usize) -> Result<Option<AdamState>> {
    let p = generation.join(ADAM_FILE);
    if !p.exists() {
        return Ok(None);
    }
    let bytes = std::fs::read(&p).map_err(|e| artifact_err(&p, e))?;
    let bad = |what: &str| ModelError::Artifact { path: p.clone(), msg: format!("checkpoint: {what}") };
    if bytes.len() < 20 || &bytes[..8] != ADAM_MAGIC {
        return Err(bad("not a Touchstone Adam state"));
    }
    let time = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
    let len = u64::from_le_bytes(bytes[12..20].try_into().expect("8 bytes")) as usize;
    if len != n || bytes.len() != 20 + 8 * len {
        return Err(bad(&format!("Adam state for {len} values, the network has {n}")));
    }
    let vals: Vec<f32> = bytes[20..].chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes"))).collect();
    if vals.iter().any(|v| !v.is_finite()) {
        return Err(bad("Adam state holds a non-finite value"));
    }
    let (m, v) = vals.split_at(len);
    Ok(Some(AdamState { time, m: m.to_vec(), v: v.to_vec() }))
}

fn save_checkpoint(dir: &Path, state: &CheckpointState, model: &Classifier, optim: OptimState, improved: bool) -> Result<()> {
    let epochs = state.history.len();
    let tmp = dir.join(format!("{WRITING}{epochs:06}-{}", std::process::id()));
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(|e| artifact_err(&tmp, e))?;
    }
    std::fs::create_dir_all(&tmp).map_err(|e| artifact_err(&tmp, e))?;
    crash_point();
    let save = |name: &str, m: &Classifier| m.clone().save_file(tmp.join(name)).map_err(|e| artifact_err(&tmp.join(name), e));
    save("last.bpk", model)?;
    crash_point();
    let previous = generations(dir)?.pop();
    match (&previous, improved) {
        (Some((_, prev)), false) if prev.join("best.bpk").exists() => {
            let (from, to) = (prev.join("best.bpk"), tmp.join("best.bpk"));
            std::fs::hard_link(&from, &to).or_else(|_| std::fs::copy(&from, &to).map(drop)).map_err(|e| artifact_err(&to, e))?;
        }
        _ => save("best.bpk", model)?,
    }
    crash_point();
    match optim {
        OptimState::Burn(o) => o.save(tmp.join("last-optim.bpk")).map_err(|e| artifact_err(&tmp.join("last-optim.bpk"), e))?,
        OptimState::Fast(a) => std::fs::write(tmp.join(ADAM_FILE), adam_bytes(a)).map_err(|e| artifact_err(&tmp.join(ADAM_FILE), e))?,
    }
    crash_point();
    let text = serde_json::to_string_pretty(state).map_err(|e| artifact_err(&tmp, e))?;
    std::fs::write(tmp.join("state.json"), text).map_err(|e| artifact_err(&tmp.join("state.json"), e))?;
    crash_point();
    // The commit: one rename makes the whole generation visible.
    let target = dir.join(format!("{GENERATION}{epochs:06}"));
    if target.exists() {
        std::fs::remove_dir_all(&target).map_err(|e| artifact_err(&target, e))?;
    }
    std::fs::rename(&tmp, &target).map_err(|e| artifact_err(&target, e))?;
    crash_point();
    for (n, g) in generations(dir)? {
        if n < epochs {
            std::fs::remove_dir_all(&g).map_err(|e| artifact_err(&g, e))?;
        }
    }
    crash_point();
    Ok(())
}

type Resumed = (CheckpointState, Classifier, std::path::PathBuf);

/// The newest committed generation of the same run (same architecture and schedule, on either
/// engine), if any.
fn load_checkpoint(dir: &Path, cfg: &ModelConfig, tc: &TrainConfig, device: &Device) -> Result<Option<Resumed>> {
    remove_stale(dir)?;
    let mut gens = generations(dir)?;
    let Some((_, generation)) = gens.pop() else { return Ok(None) };
    // Older generations a kill left beside a committed newer one.
    for (_, g) in gens {
        std::fs::remove_dir_all(&g).map_err(|e| artifact_err(&g, e))?;
    }
    let state_p = generation.join("state.json");
    let state: CheckpointState = serde_json::from_str(&touchstone_data::io::read_to_string(&state_p)?).map_err(|e| artifact_err(&state_p, e))?;
    // Only resume the same run: a changed architecture or schedule starts afresh.
    if state.config != *cfg || (TrainConfig { epochs: tc.epochs, engine: tc.engine, ..state.train.clone() }) != *tc {
        return Ok(None);
    }
    let model = cfg.init(device).try_load_file(generation.join("last.bpk")).map_err(|e| artifact_err(&generation, e))?;
    Ok(Some((state, model, generation)))
}

/// Training throughput (samples/s) of `cfg` at `batch` on random data: forward, loss,
/// backward and an AdamW step, median over `steps` steps after two warm-up steps.
pub fn step_throughput(cfg: &ModelConfig, batch: usize, steps: usize, seed: u64) -> f64 {
    let device = crate::device::training_device();
    device.seed(seed);
    let mut model = cfg.init(&device);
    let mut optim = optimizer(&TrainConfig::default()).init();
    let loss_fn = CrossEntropyLossConfig::new().init(&device);
    let x = Tensor::<3>::random([batch, cfg.seq_len(), cfg.n_channels()], burn::tensor::Distribution::Normal(0.0, 1.0), &device);
    let y_data: Vec<i64> = (0..batch).map(|i| (i % cfg.n_classes()) as i64).collect();
    let y = Tensor::<1, burn::tensor::Int>::from_data(burn::tensor::TensorData::new(y_data, [batch]), &device);
    let mut times = Vec::with_capacity(steps);
    for i in 0..steps + 2 {
        let t0 = Instant::now();
        let (logits, _) = model.forward(x.clone(), None);
        let loss = loss_fn.forward(logits, y.clone());
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        model = optim.step(1e-3, model, grads);
        // Reading a value back makes the step complete before the clock stops.
        std::hint::black_box(scalar(Tensor::<1>::from_data(burn::tensor::TensorData::new(vec![0f32], [1]), &device)));
        if i >= 2 {
            times.push(t0.elapsed().as_secs_f64());
        }
    }
    let (median, _) = touchstone_data::metrics::median_p99(&mut times);
    batch as f64 / median
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cosine_schedule_runs_from_lr_to_min_lr() {
        let tc = TrainConfig { epochs: 10, ..Default::default() };
        assert!((tc.lr_at(0.0) - 1e-3).abs() < 1e-12);
        assert!((tc.lr_at(10.0) - 1e-4).abs() < 1e-12);
        assert!(tc.lr_at(5.0) < tc.lr_at(4.0));
    }

    #[test]
    fn sgdr_restarts_and_doubles() {
        let tc = TrainConfig { epochs: 30, sgdr_period: Some(5), ..Default::default() };
        assert!((tc.lr_at(5.0) - 1e-3).abs() < 1e-12, "restart at 5");
        assert!(tc.lr_at(4.9) < 2e-4);
        assert!((tc.lr_at(15.0) - 1e-3).abs() < 1e-12, "second period is 10 long");
        assert!(tc.lr_at(14.9) < 2e-4);
    }

    #[test]
    fn class_weights_balance_classes() {
        let w = class_weights(&[0, 0, 0, 1], 3, true).unwrap();
        assert!((w[0] * 3.0 - w[1]).abs() < 1e-6);
        assert_eq!(w[2], 0.0);
    }
}
