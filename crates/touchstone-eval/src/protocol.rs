//! The test protocol: which samples train and which test (the data's own split, a grouped
//! stratified hold-out, K folds), and the `train`, `eval` and `cv` experiments built on it.

use crate::evaluation::{evaluate, model_task, AnyCv, AnyEvaluation, CvReport, Evaluation, RegressionScores, Scores, TrainingSummary};
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use touchstone_data::metrics::{ClassificationMetrics, MultiLabelMetrics};
use touchstone_data::split::{dataset_holdout, dataset_kfold, Fold};
use touchstone_data::{io, Dataset, Partition, TaskKind};
use touchstone_models::batch::Augment;
use touchstone_models::{fit, AnyModel, ClassicalModel, FitOptions, ModelName, TrainConfig, TrainedModel};

/// What a user asks of a training run (the CLI's `train` / `cv` / `ablation` / `sim2real`
/// flags, flattened into each by clap; the Python estimators' parameters); `None` means "chosen
/// from the data" or the model's default. The doc comments are the CLI's `--help`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, clap::Args)]
pub struct TrainOptions {
    /// Data spec FORMAT:PATH[?key=value&...]
    #[arg(long)]
    pub data: String,
    /// The model: one of the registry's names (`touchstone_eval::methods`): a deep model, or
    /// for `train` a classical method.
    #[arg(long, help = crate::methods::model_help())]
    pub model: String,
    /// Output folder (`cv --merge DIR` may name it instead).
    // Parsed as any OS string, the empty one included: `cv` makes the flag optional with an
    // empty default, which `cv` then settles (clap's own path parser refuses empty values).
    #[arg(long, value_parser = clap::builder::TypedValueParser::map(clap::builder::OsStringValueParser::new(), PathBuf::from))]
    pub out: PathBuf,
    /// Training epochs (default: chosen from the training-set size).
    #[arg(long)]
    pub epochs: Option<usize>,
    /// The run's seed: split, initialisation, batches, dropout, augmentation.
    #[arg(long, default_value_t = TrainOptions::default().seed)]
    pub seed: u64,
    /// Samples per step (default: chosen from the training-set size).
    #[arg(long)]
    pub batch_size: Option<usize>,
    /// Peak learning rate (default: the model's).
    #[arg(long)]
    pub lr: Option<f64>,
    /// Epochs without a better validation loss before stopping (default: chosen from the epochs).
    #[arg(long)]
    pub patience: Option<usize>,
    /// Turn off inverse-frequency class weights in the loss.
    #[arg(long)]
    pub no_class_weights: bool,
    /// Start afresh even if OUT holds a checkpoint of the same run.
    #[arg(long)]
    pub no_resume: bool,
    /// Dropout rate of the model (default 0.1, as the thesis).
    #[arg(long)]
    pub dropout: Option<f64>,
    /// AdamW weight decay (default 1e-3).
    #[arg(long)]
    pub weight_decay: Option<f64>,
    /// Training augmentation: `none`, or `shift=F,scale=F,noise=F,degrade=F` (defaults 0.1, 0.1,
    /// 0.03, 0); `degrade` is the fraction of samples whose --leading-modality is noised (N, σ 0.7)
    /// or zeroed, half each (thesis section 7.1.3; 0.33 there).
    #[arg(long)]
    pub augment: Option<String>,
    /// Regression loss on the standardised target: `mse` (default) or `huber[:DELTA]` (delta 1.0).
    #[arg(long)]
    pub loss: Option<String>,
    /// Training engine: `fast` (the CPU engine; HAPTR and HAPTR2 on class labels, other models
    /// fall back to burn) or `burn` (burn's autodiff). The report and model.json say which ran.
    #[arg(long, value_parser = ["fast", "burn"], default_value_t = TrainOptions::default().engine)]
    #[serde(default = "default_engine")]
    pub engine: String,
    /// A feature front-end between the raw rows and the network, recorded in model.json and
    /// applied by `predict` and `predict --stream`: `spectrogram[:window=STEPS,hop=STEPS,
    /// taper=rect|hamming|hann,log=true|false,channels=A;B,group=modality|band|channel]`
    /// (defaults 20, 10, hamming, false, all, modality: 0.4 s / 0.2 s frames at 50 Hz). Default:
    /// the model's (raw rows for all but `cnn-spectrogram`).
    #[arg(long, value_name = "SPEC")]
    #[serde(default)]
    pub features: Option<String>,
    /// The epoch whose weights the run keeps: `best` (lowest validation loss) or `last` (the end
    /// of the learning-rate schedule, which no noisy validation split can swing).
    #[arg(long, value_parser = ["best", "last"], default_value_t = TrainOptions::default().keep_epoch)]
    #[serde(default = "default_keep_epoch")]
    pub keep_epoch: String,
    /// Windows per class a classifier keeps in its folder's exemplar memory
    /// (`exemplars.safetensors`), which `touchstone adapt` replays; 0 keeps none (a smaller
    /// folder, which `adapt` refuses).
    #[arg(long, value_name = "N", default_value_t = TrainOptions::default().exemplars)]
    #[serde(default = "default_exemplars")]
    pub exemplars: usize,
    /// The share of known windows (the validation split's) a classifier's novelty threshold
    /// lets through as `unknown`: higher catches more unknown ground and raises more false
    /// alarms. In (0, 1).
    #[arg(long, value_name = "R", default_value_t = TrainOptions::default().false_alarm_rate)]
    #[serde(default = "default_false_alarm_rate")]
    pub false_alarm_rate: f64,
    /// The modality `--augment degrade=F` degrades (see `touchstone ablation`).
    #[arg(long)]
    pub leading_modality: Option<String>,
    /// Timed single-sample calls for the report's latency.
    #[arg(long, default_value_t = TrainOptions::default().latency_calls)]
    pub latency_calls: usize,
    /// Refuse, before training, data whose shape needs more memory than this (GiB), e.g. HAPTR's
    /// attention over very long samples.
    #[arg(long, default_value_t = TrainOptions::default().max_memory_gib)]
    pub max_memory_gib: f64,
    /// Draw progress bars: where stderr is a terminal (the CLI), never from Python. Not an
    /// option: a fact of where the run is.
    #[arg(skip = std::io::IsTerminal::is_terminal(&std::io::stderr()))]
    #[serde(skip)]
    pub show_progress: bool,
}

fn default_engine() -> String {
    TrainOptions::default().engine
}

fn default_exemplars() -> usize {
    TrainOptions::default().exemplars
}

fn default_false_alarm_rate() -> f64 {
    TrainOptions::default().false_alarm_rate
}

fn default_keep_epoch() -> String {
    TrainOptions::default().keep_epoch
}

impl Default for TrainOptions {
    /// The CLI's defaults; `data`, `model` and `out` have none (they are required).
    fn default() -> Self {
        TrainOptions {
            data: String::new(),
            model: String::new(),
            out: PathBuf::new(),
            epochs: None,
            seed: 42,
            batch_size: None,
            lr: None,
            patience: None,
            no_class_weights: false,
            no_resume: false,
            dropout: None,
            weight_decay: None,
            augment: None,
            loss: None,
            engine: "fast".into(),
            features: None,
            keep_epoch: "best".into(),
            exemplars: touchstone_models::adapt::DEFAULT_PER_CLASS,
            false_alarm_rate: touchstone_models::artifact::Novelty::DEFAULT_FALSE_ALARM_RATE,
            leading_modality: None,
            latency_calls: 1000,
            max_memory_gib: touchstone_models::fit::DEFAULT_MAX_MEMORY_GIB,
            show_progress: false,
        }
    }
}

impl TrainOptions {
    /// The defaults of the CLI for this data, model and output folder (progress bars where stderr
    /// is a terminal, as the CLI draws them).
    pub fn new(data: &str, model: &str, out: impl Into<PathBuf>) -> TrainOptions {
        TrainOptions {
            data: data.to_string(),
            model: model.to_string(),
            out: out.into(),
            show_progress: std::io::IsTerminal::is_terminal(&std::io::stderr()),
            ..TrainOptions::default()
        }
    }
}

fn parse_augment(s: &str) -> Result<Augment> {
    if s == "none" {
        return Ok(Augment::none());
    }
    let mut a = Augment::default();
    for kv in s.split(',').filter(|p| !p.is_empty()) {
        let (k, v) = kv.split_once('=').with_context(|| format!("--augment `{kv}`: expected key=value"))?;
        let v: f32 =
            v.parse().ok().filter(|v: &f32| v.is_finite() && *v >= 0.0).with_context(|| format!("--augment `{kv}`: not a non-negative number"))?;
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

fn train_config(a: &TrainOptions) -> Result<TrainConfig> {
    let d = TrainConfig::default();
    Ok(TrainConfig {
        augment: match &a.augment {
            Some(s) => parse_augment(s)?,
            None => d.augment.clone(),
        },
        // 0 = chosen from the training-set size (touchstone_models::fit::resolve_auto).
        epochs: a.epochs.unwrap_or(0),
        batch_size: a.batch_size.unwrap_or(0),
        lr: a.lr.unwrap_or(d.lr),
        weight_decay: a.weight_decay.unwrap_or(d.weight_decay),
        patience: a.patience.unwrap_or(0),
        class_weighted: !a.no_class_weights,
        seed: a.seed,
        engine: touchstone_models::train::Engine::parse(&a.engine)?,
        keep_epoch: touchstone_models::train::KeepEpoch::parse(&a.keep_epoch)?,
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

/// The channels (or the stream) of the modality `leading_modality` names (degradation
/// augmentation).
fn leading_channels(a: &TrainOptions, ds: &Dataset) -> Result<(Vec<usize>, Vec<usize>)> {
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

/// The models crate's options for a run on `ds`, every flag checked before any training.
pub fn fit_options(a: &TrainOptions, ds: &Dataset) -> Result<FitOptions> {
    // 0 used to mean "choose from the data" without a word; leaving the flag out does that.
    for (flag, v) in [("--epochs", a.epochs), ("--batch-size", a.batch_size), ("--patience", a.patience)] {
        if v == Some(0) {
            bail!("{flag} 0: expected at least 1 (leave the flag out to choose from the data)");
        }
    }
    check_latency_calls(a.latency_calls)?;
    let mut train = train_config(a)?;
    (train.augment.degrade_channels, train.augment.degrade_streams) = leading_channels(a, ds)?;
    if train.augment.degrade > 0.0 && train.augment.degrade_channels.is_empty() && train.augment.degrade_streams.is_empty() {
        bail!("--augment degrade={}: name the modality to degrade with --leading-modality", train.augment.degrade);
    }
    if a.false_alarm_rate != TrainOptions::default().false_alarm_rate && ds.task != TaskKind::Classification {
        bail!("--false-alarm-rate: a novelty threshold is a single-label classifier's, and {} has {:?} targets", a.data, ds.task);
    }
    let model = ModelName::parse(&a.model)?;
    let features = a.features.as_deref().map(str::parse::<touchstone_data::features::Features>).transpose()?;
    // Seconds become steps at the data's rate now, so the checks below and the fold stamps see
    // the frames that will be trained on.
    let features = features.or(model.default_features()).map(|f| f.at_rate(ds.rate_hz)).transpose()?;
    if let Some(f) = features.as_ref() {
        // Before any training: the channels it names exist and every window holds a frame.
        let layout = f.layout(&ds.channel_names, &ds.effective_modalities())?;
        if let Some((i, s)) = ds.samples.iter().enumerate().find(|(_, s)| f.out_steps(s.signal.len()) == 0) {
            f.apply(&s.signal, &layout, &format!("{}: sample {i}", a.data))?;
        }
    }
    Ok(FitOptions {
        model,
        features,
        train,
        data_spec: a.data.clone(),
        show_progress: a.show_progress,
        latency_calls: a.latency_calls,
        dropout: match a.dropout {
            Some(p) if !(0.0..1.0).contains(&p) => bail!("--dropout {p}: expected a rate in [0, 1)"),
            p => p,
        },
        max_memory_gib: match a.max_memory_gib {
            g if g.is_finite() && g > 0.0 => g,
            g => bail!("--max-memory-gib {g}: expected a positive size in GiB"),
        },
        exemplars: a.exemplars,
        false_alarm_rate: match a.false_alarm_rate {
            r if r > 0.0 && r < 1.0 => r,
            r => bail!("--false-alarm-rate {r}: expected a share of known windows in (0, 1), e.g. 0.05"),
        },
    })
}

/// A dataset for `train` / `eval` / `cv`: class labels (at least two classes), a real target,
/// or label sets (at least two labels).
pub fn load_supervised(spec: &str) -> Result<Dataset> {
    let ds = touchstone_data::load(spec)?;
    require_supervised(&ds, spec)?;
    Ok(ds)
}

fn require_supervised(ds: &Dataset, spec: &str) -> Result<()> {
    match ds.task {
        TaskKind::Regression => {}
        TaskKind::Classification => ds.require_classification()?,
        TaskKind::MultiLabel if ds.n_classes() < 2 => bail!("{spec}: a multi-label task needs at least two labels, found {}", ds.n_classes()),
        TaskKind::MultiLabel => {}
    }
    Ok(())
}

/// Trains `a.model` on all of `ds` with `train`'s checks and options, but no test split, report,
/// checkpoint or folder: the Python package's `fit`. The same data and options give the model
/// `train` fits on its training side, byte for byte.
pub fn fit_dataset(a: &TrainOptions, ds: &Dataset) -> Result<TrainedModel> {
    ds.validate()?;
    require_supervised(ds, &a.data)?;
    let opts = fit_options(a, ds)?;
    warn_single_modality(&opts, ds);
    Ok(fit(ds, &opts, None)?)
}

/// A classification dataset (at least two classes).
pub fn load_classification(spec: &str) -> Result<Dataset> {
    let ds = touchstone_data::load(spec)?;
    ds.require_classification()?;
    Ok(ds)
}

/// The dataset's own train/test split, or a stratified (grouped) hold-out of `fraction`, and
/// the split's name for the report.
pub fn train_test(ds: &Dataset, fraction: f64, seed: u64) -> Result<(Dataset, Dataset, String)> {
    if ds.has_own_split() {
        return Ok((ds.subset(&ds.partition_indices(Partition::Train)), ds.subset(&ds.partition_indices(Partition::Test)), "test".into()));
    }
    let f = dataset_holdout(ds, fraction, seed)?;
    Ok((ds.subset(&f.train), ds.subset(&f.test), format!("holdout-{fraction}")))
}

/// The K folds `cv` and `compare --folds` use (grouped and stratified: `touchstone_data::split`).
pub fn kfold(ds: &Dataset, k: usize, seed: u64) -> Result<Vec<Fold>> {
    Ok(dataset_kfold(ds, k, seed)?)
}

/// The part of `ds` named by `split`: `test` / `train` (the data's own split, or the hold-out
/// `train` made, reproduced from the model's seed and fraction) or `all`.
pub fn held_out(holdout: Option<(f64, u64)>, ds: &Dataset, data: &str, split: &str) -> Result<Dataset> {
    Ok(match split {
        "all" => ds.clone(),
        "train" | "test" => {
            let want_test = split == "test";
            if ds.has_own_split() {
                ds.subset(&ds.partition_indices(if want_test { Partition::Test } else { Partition::Train }))
            } else if let Some((f, seed)) = holdout {
                // Reproduce the hold-out `train` made (same seed, same fraction).
                let (tr, te, _) = train_test(ds, f, seed)?;
                if want_test {
                    te
                } else {
                    tr
                }
            } else {
                bail!("{data} has no own train/test split and the model records no hold-out; use --split all")
            }
        }
        other => bail!("--split `{other}`: expected test, train or all"),
    })
}

fn warn_single_modality(opts: &FitOptions, ds: &Dataset) {
    if opts.model.modality_attention() && ds.modalities.len() < 2 {
        touchstone_data::note!(
            "note: {} weighs modalities, but the data declares {}; add ?modalities=name:first-last,... to the spec",
            opts.model.as_str(),
            if ds.modalities.is_empty() { "none (all channels form one)".to_string() } else { "only one".to_string() }
        );
    }
}

/// Refuses an output (`--out` folder or file) that is, or is inside, the input `data` names (its
/// path, or a `labels=` / `manifest=` file of it): writing there would overwrite a recording, or
/// leave a model folder inside a data root that then no longer loads.
pub fn refuse_out_over_input(out: &Path, data: &str) -> Result<()> {
    if out.as_os_str().is_empty() {
        bail!("--out: expected an output folder, got an empty path");
    }
    let Ok(spec) = touchstone_data::DataSpec::parse(data) else { return Ok(()) };
    let mut inputs = vec![spec.path.clone()];
    inputs.extend(["labels", "manifest"].iter().filter_map(|k| spec.option(k)).map(PathBuf::from));
    let out_real = resolved(out);
    for input in inputs {
        let Ok(input_real) = std::fs::canonicalize(&input) else { continue };
        if out_real == input_real || (input_real.is_dir() && out_real.starts_with(&input_real)) {
            bail!(
                "--out {}: {} the input {}: an output never goes into its data; choose a place outside it",
                out.display(),
                if out_real == input_real { "is" } else { "is inside" },
                input.display()
            );
        }
    }
    Ok(())
}

/// `p` with its longest existing ancestor resolved (links followed) and the rest appended.
fn resolved(p: &Path) -> PathBuf {
    let abs = std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
    let mut rest = Vec::new();
    let mut here = abs.as_path();
    loop {
        if let Ok(real) = std::fs::canonicalize(here) {
            return rest.iter().rev().fold(real, |acc: PathBuf, part| acc.join(part));
        }
        match (here.parent(), here.file_name()) {
            (Some(parent), Some(name)) => {
                rest.push(name.to_os_string());
                here = parent;
            }
            _ => return abs,
        }
    }
}

/// Takes the exclusive lock of an output folder (created if missing) for as long as the returned
/// file lives: a second run into the same `--out` is refused at once instead of both writing
/// over each other. Also the first write into the folder, so an `--out` that cannot be written
/// (a file, a read-only filesystem) fails before any work.
pub fn lock_out(dir: &Path) -> Result<std::fs::File> {
    let (file, path) = open_lock(dir)?;
    match file.try_lock() {
        Ok(()) => {
            clean_out(dir)?;
            Ok(file)
        }
        Err(std::fs::TryLockError::WouldBlock) => {
            bail!(
                "--out {}: another touchstone run is writing here (it holds {}); wait for it or choose another folder",
                dir.display(),
                path.display()
            )
        }
        Err(std::fs::TryLockError::Error(e)) => Err(e).with_context(|| format!("--out {}: cannot lock {}", dir.display(), path.display())),
    }
}

/// The shared lock of an output folder (created if missing): the fold tasks of one `cv` hold it
/// together, so a whole run or a merge (which take it exclusively) cannot start beside them,
/// and they beside it. The folder is not cleaned: its siblings are writing.
pub fn lock_out_shared(dir: &Path) -> Result<std::fs::File> {
    let (file, path) = open_lock(dir)?;
    match file.try_lock_shared() {
        Ok(()) => Ok(file),
        Err(std::fs::TryLockError::WouldBlock) => bail!(
            "--out {}: a whole touchstone run or a merge is writing here (it holds {}); wait for it or choose another folder",
            dir.display(),
            path.display()
        ),
        Err(std::fs::TryLockError::Error(e)) => Err(e).with_context(|| format!("--out {}: cannot lock {}", dir.display(), path.display())),
    }
}

/// Creates `dir` and opens its lock file: the first write into the folder.
fn open_lock(dir: &Path) -> Result<(std::fs::File, PathBuf)> {
    let what = || format!("--out {}", dir.display());
    std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create the folder", what()))?;
    let path = dir.join(io::LOCK_FILE);
    let file = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&path)
        .with_context(|| format!("{}: cannot write into it", what()))?;
    Ok((file, path))
}

/// What a killed earlier run left in an output folder we now hold: its committed model or report
/// is moved into place (or an uncommitted stage dropped) in the folder and its `fold-K/`
/// sub-folders, and its temporary files are removed.
fn clean_out(dir: &Path) -> Result<()> {
    io::recover_folder(dir)?;
    for entry in std::fs::read_dir(dir).with_context(|| format!("{}: cannot list it", dir.display()))? {
        let sub = entry.with_context(|| format!("{}: cannot list it", dir.display()))?.path();
        if sub.is_dir() && (sub.join(io::STAGE_READY).exists() || sub.join(io::STAGE_WRITING).exists()) {
            io::recover_folder(&sub)?;
        }
    }
    let removed = io::remove_stale_temps(dir)?;
    if removed > 0 {
        touchstone_data::note!("{}: removed {removed} temporary file(s) a killed run left", dir.display());
    }
    Ok(())
}

/// Removes a checkpoint's generations when the user asked to start afresh (only what training
/// wrote: other files in the folder stay).
fn clear_checkpoint(dir: &Path, no_resume: bool) -> Result<()> {
    if no_resume {
        touchstone_models::train::clear_checkpoint(dir)?;
    }
    Ok(())
}

/// `train`: trains on the training side (resuming from `out/checkpoint`), tests on the data's own
/// test split or a hold-out of `holdout`, and writes the model and its report into `out`.
pub fn train(a: &TrainOptions, holdout: f64) -> Result<AnyEvaluation> {
    refuse_out_over_input(&a.out, &a.data)?;
    let ds = load_supervised(&a.data)?;
    let _lock = lock_out(&a.out)?;
    let opts = Recipe::of(a, &ds)?;
    if let Recipe::Deep(deep) = &opts {
        warn_single_modality(deep, &ds);
    }
    let (tr, te, split) = train_test(&ds, holdout, a.seed)?;
    check_test_classes_trained(&tr, &te, &a.data)?;
    let what = if ds.task == TaskKind::Regression { "a real target".to_string() } else { format!("{} classes", ds.n_classes()) };
    touchstone_data::note!("training {} on {} samples ({what}), testing on {} ({split})", a.model, tr.len(), te.len());
    let ckpt = a.out.join("checkpoint");
    clear_checkpoint(&ckpt, a.no_resume)?;
    let (mut model, training) = opts.fit(&tr, Some(&ckpt))?;
    if let Recipe::Classical { .. } = opts {
        touchstone_data::note!("fitted {} on {} samples in {:.2} s", a.model, tr.len(), training.train_s);
    }
    if !ds.has_own_split() {
        model.set_holdout(holdout);
    }
    let mut r = evaluate(&model, &te, &split, a.latency_calls)?;
    r.set_training(training);
    // The model and its report in one commit: never new weights beside an old report.
    io::commit_folder(&a.out, |stage| {
        model.save(stage)?;
        r.write(stage, model.class_names())
    })?;
    Ok(r)
}

/// At least one timed call for a report's latency (0 wrote NaN latencies).
fn check_latency_calls(calls: usize) -> Result<()> {
    if calls == 0 {
        bail!("--latency-calls 0: expected at least 1 timed call (0 wrote NaN latencies)");
    }
    Ok(())
}

/// A classical method has no epochs, optimiser or front-end: a flag for a deep model's training
/// is refused by name, not silently ignored.
fn refuse_deep_flags(a: &TrainOptions) -> Result<()> {
    let d = TrainOptions::default();
    let set = [
        ("--epochs", a.epochs.is_some()),
        ("--batch-size", a.batch_size.is_some()),
        ("--lr", a.lr.is_some()),
        ("--patience", a.patience.is_some()),
        ("--no-class-weights", a.no_class_weights),
        ("--dropout", a.dropout.is_some()),
        ("--weight-decay", a.weight_decay.is_some()),
        ("--augment", a.augment.is_some()),
        ("--loss", a.loss.is_some()),
        ("--engine", a.engine != d.engine),
        ("--features", a.features.is_some()),
        ("--keep-epoch", a.keep_epoch != d.keep_epoch),
        ("--exemplars", a.exemplars != d.exemplars),
        ("--false-alarm-rate", a.false_alarm_rate != d.false_alarm_rate),
        ("--leading-modality", a.leading_modality.is_some()),
    ];
    if let Some((flag, _)) = set.iter().find(|(_, on)| *on) {
        bail!("{flag}: {} is a classical method, fitted without epochs, an optimiser or a front-end; the flag is for deep models", a.model);
    }
    Ok(())
}

/// A test set whose classes the training side never shows cannot be learned: say so before
/// training (e.g. `bigs2:...?label=object` with its default `split=files`, whose test objects
/// are unseen by design).
fn check_test_classes_trained(tr: &Dataset, te: &Dataset, data: &str) -> Result<()> {
    if tr.task != TaskKind::Classification {
        return Ok(());
    }
    let (train_counts, test_counts) = (tr.class_counts(), te.class_counts());
    let unseen: Vec<&str> =
        tr.class_names.iter().zip(train_counts.iter().zip(&test_counts)).filter(|(_, (&a, &b))| a == 0 && b > 0).map(|(c, _)| c.as_str()).collect();
    if !unseen.is_empty() {
        bail!(
            "{data}: the test split has classes with no training samples ({}); a classifier cannot learn them — choose a split that shows every class in training",
            unseen.join(", ")
        );
    }
    Ok(())
}

/// `touchstone train`'s options: a training run and the hold-out it is tested on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, clap::Args)]
pub struct TrainRunOptions {
    /// The training run.
    #[command(flatten)]
    #[serde(flatten)]
    pub train: TrainOptions,
    /// Hold-out fraction when the dataset has no own test split.
    #[arg(long, default_value_t = DEFAULT_HOLDOUT)]
    pub holdout: f64,
}

/// The fraction of a dataset without its own test split that `train` (and `ablation`, `demo`)
/// holds out to test on.
pub const DEFAULT_HOLDOUT: f64 = 0.2;

impl Default for TrainRunOptions {
    fn default() -> Self {
        TrainRunOptions { train: TrainOptions::default(), holdout: DEFAULT_HOLDOUT }
    }
}

/// `touchstone eval`'s options: which model, on which part of which data, written where.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, clap::Args)]
pub struct EvalOptions {
    /// The trained model's folder.
    #[arg(long)]
    pub model: PathBuf,
    /// Data spec FORMAT:PATH[?key=value&...]
    #[arg(long)]
    pub data: String,
    /// Which part of DATA: `test` (the model's held-out set), `train` or `all`.
    #[arg(long, default_value_t = EvalOptions::default().split)]
    pub split: String,
    /// Output directory (default: MODEL/eval-SPLIT)
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Timed single-sample calls for the report's latency.
    #[arg(long, default_value_t = EvalOptions::default().latency_calls)]
    pub latency_calls: usize,
    /// A sample longer than the model's window: `error` (default, as `predict`) or `crop` to
    /// its first steps (the score is then of the cropped windows).
    #[arg(long, default_value_t = EvalOptions::default().length_mismatch, value_parser = ["error", "crop"])]
    pub length_mismatch: String,
}

impl Default for EvalOptions {
    fn default() -> Self {
        EvalOptions {
            model: PathBuf::new(),
            data: String::new(),
            split: "test".into(),
            out: None,
            latency_calls: 1000,
            length_mismatch: "error".into(),
        }
    }
}

impl EvalOptions {
    /// Where the report goes: `out`, or `MODEL/eval-SPLIT`.
    pub fn out_dir(&self) -> PathBuf {
        self.out.clone().unwrap_or_else(|| self.model.join(format!("eval-{}", self.split)))
    }
}

/// `eval`: scores a trained model on the `split` part of `data` → `out/report.json`.
///
/// A window longer than the model's is refused unless `length_mismatch` is `crop`, as `predict`
/// does; a shorter one is padded, as in training.
pub fn eval(o: &EvalOptions) -> Result<AnyEvaluation> {
    let (model_dir, data, split, out, latency_calls) = (o.model.as_path(), o.data.as_str(), o.split.as_str(), &o.out_dir(), o.latency_calls);
    let crop_longer = match o.length_mismatch.as_str() {
        "error" => false,
        "crop" => true,
        other => bail!("--length-mismatch `{other}`: expected error or crop"),
    };
    let model = AnyModel::load(model_dir)?;
    let ds = load_supervised(data)?;
    let task = model_task(&model);
    if task != ds.task {
        let predicts = match task {
            TaskKind::MultiLabel => "predicts label sets",
            TaskKind::Regression => "predicts a real value",
            TaskKind::Classification if ds.task == TaskKind::MultiLabel => "predicts one class per sample",
            TaskKind::Classification => "predicts classes",
        };
        bail!("{data}: the model {predicts} but the data has {:?} targets", ds.task);
    }
    model.check_compatible(&ds)?;
    let mut part = held_out(model.holdout(), &ds, data, split)?;
    // One rule with `predict`: a window longer than the model's is refused, a shorter one padded.
    if !model.reads_streams() {
        let remedy = format!("pass --length-mismatch crop to score their first {} steps", model.seq_len());
        part.samples = crate::predict::check_lengths(std::mem::take(&mut part.samples), &model, crop_longer, data, &remedy)?;
    }
    refuse_out_over_input(out, data)?;
    let _lock = lock_out(out)?;
    let mut r = evaluate(&model, &part, split, latency_calls)?;
    r.set_data(data);
    io::commit_folder(out, |stage| r.write(stage, model.class_names()))?;
    Ok(r)
}

/// How `cv` runs: every fold (`jobs` at a time), one fold only, or none (merging finished ones).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CvRun {
    /// All K folds, `jobs` of them at once (above 1: each a process started by the caller's
    /// [`FoldLauncher`], with the caller's thread count).
    All {
        /// Folds trained at once.
        jobs: usize,
    },
    /// Only this fold (1-based) into `out/fold-K/`; no aggregate report.
    Fold(usize),
    /// No training: aggregate the finished `out/fold-*/` into `out/report.json`.
    Merge,
}

/// What `cv` produced: the aggregate, or one fold's evaluation (`CvRun::Fold`). Serialises as
/// the report it is.
#[derive(Debug, Serialize)]
#[serde(untagged)]
pub enum CvOutcome {
    /// Every fold ran (or was merged): the aggregate report.
    Aggregate(AnyCv),
    /// One fold's evaluation.
    Fold(AnyEvaluation),
}

/// `touchstone cv`'s options: a training run, the folds, and how they run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, clap::Args)]
pub struct CvOptions {
    /// The training run of every fold.
    #[command(flatten)]
    #[serde(flatten)]
    pub train: TrainOptions,
    /// Folds (K).
    #[arg(long, default_value_t = CvOptions::default().folds)]
    pub folds: usize,
    /// Folds trained at once, as processes of their own, each on --threads threads (JOBS ×
    /// --threads cores in all); every fold gives the same model as when trained alone.
    #[arg(long, default_value_t = CvOptions::default().jobs)]
    pub jobs: usize,
    /// Train only fold K (1 to --folds) into OUT/fold-K/: one task of a SLURM job array or a
    /// Ray job. Tasks of one CV may run at once; `--merge` then writes OUT/report.json.
    #[arg(long, value_name = "K", conflicts_with_all = ["merge", "jobs"])]
    pub fold: Option<usize>,
    /// Train nothing: aggregate the finished OUT/fold-*/ into OUT/report.json, as one run would
    /// (the CLI's `--merge [DIR]`, which may name the folder).
    #[arg(skip)]
    pub merge: bool,
}

impl Default for CvOptions {
    fn default() -> Self {
        CvOptions { train: TrainOptions::default(), folds: 5, jobs: 1, fold: None, merge: false }
    }
}

impl CvOptions {
    /// How the folds run, or an error when `fold` and `merge` are both asked for.
    pub fn how(&self) -> Result<CvRun> {
        Ok(match (self.fold, self.merge) {
            (Some(_), true) => bail!("cv: --fold and --merge exclude each other"),
            (Some(k), false) => CvRun::Fold(k),
            (None, true) => CvRun::Merge,
            (None, false) => CvRun::All { jobs: self.jobs },
        })
    }
}

/// `cv` as its options say; folds run as processes (`jobs` above 1) only where the caller can
/// start them (`launch`). The outcome is the aggregate, or the one fold's evaluation.
pub fn cv(o: &CvOptions, launch: Option<&FoldLauncher<'_>>, on_fold: impl FnMut(usize, &str)) -> Result<CvOutcome> {
    cross_validate_as(&o.train, o.folds, o.how()?, launch, on_fold)
}

/// Most folds trained at once (`--jobs`).
pub const MAX_JOBS: usize = 256;

/// `cv`: K-fold cross-validation, grouped by the dataset's group ids when it has them; one model
/// and report per fold in `out/fold-K/`, the aggregate in `out/report.json`. `on_fold` hears
/// each fold's summary line as it finishes.
pub fn cross_validate(a: &TrainOptions, k: usize, on_fold: impl FnMut(usize, &str)) -> Result<AnyCv> {
    match cross_validate_as(a, k, CvRun::All { jobs: 1 }, None, on_fold)? {
        CvOutcome::Aggregate(cv) => Ok(cv),
        CvOutcome::Fold(_) => unreachable!("CvRun::All aggregates"),
    }
}

/// Runs fold K (1-based) of the same `cv` to completion in a process of its own (the front door
/// knows how: the CLI starts itself with `--fold K`, Python its interpreter).
pub type FoldLauncher<'a> = dyn Fn(usize) -> Result<()> + Sync + 'a;

/// [`cross_validate`] run as `how` says: folds concurrently, one fold (a SLURM array task, a Ray
/// task), or a merge of finished folds. Every fold is the same model and report whichever way
/// it ran; the merge's `report.json` equals the one a single run writes.
///
/// Folds run concurrently as processes (`launch`), not threads: burn's random generator (weight
/// initialisation, dropout) is one per process, so two trainings in one process take turns
/// (`touchstone_models::train`) and would gain nothing. `jobs` workers each launch the next
/// fold while the folder's lock is held shared (as fold tasks hold it), then the finished folds
/// are merged under the exclusive lock.
pub fn cross_validate_as(
    a: &TrainOptions,
    k: usize,
    how: CvRun,
    launch: Option<&FoldLauncher<'_>>,
    on_fold: impl FnMut(usize, &str),
) -> Result<CvOutcome> {
    refuse_out_over_input(&a.out, &a.data)?;
    match how {
        CvRun::All { jobs } if jobs == 0 || jobs > MAX_JOBS => bail!("--jobs {jobs}: expected 1 to {MAX_JOBS} folds at once"),
        CvRun::Fold(f) if f == 0 || f > k => bail!("--fold {f}: expected a fold from 1 to --folds {k}"),
        CvRun::All { jobs } if jobs > 1 => {
            let launch = launch.context(
                "--jobs above 1 runs each fold as a process of its own, which this caller cannot start: run the folds with --fold K, then --merge",
            )?;
            return launch_folds(a, k, jobs, launch);
        }
        _ => {}
    }
    let ds = load_supervised(&a.data)?;
    // A fold task shares the folder with its sibling tasks (and holds its own fold exclusively);
    // a whole run or a merge holds it alone.
    let _lock = match how {
        CvRun::Fold(_) => lock_out_shared(&a.out)?,
        _ => lock_out(&a.out)?,
    };
    let opts = Recipe::of(a, &ds)?;
    if let (Recipe::Deep(deep), true) = (&opts, how != CvRun::Merge) {
        warn_single_modality(deep, &ds);
    }
    // `--no-resume` clears the checkpoints of the folds this run trains (none for a merge).
    let trained = match how {
        CvRun::All { .. } => 1..k + 1,
        CvRun::Fold(f) => f..f + 1,
        CvRun::Merge => 0..0,
    };
    for i in trained {
        clear_checkpoint(&a.out.join(format!("fold-{i}/checkpoint")), a.no_resume)?;
    }
    Ok(match ds.task {
        TaskKind::Classification => run_cv(&ds, k, &opts, &a.out, how, on_fold, ClassificationMetrics::wrap_cv, ClassificationMetrics::wrap)?,
        TaskKind::Regression => run_cv(&ds, k, &opts, &a.out, how, on_fold, RegressionScores::wrap_cv, RegressionScores::wrap)?,
        TaskKind::MultiLabel => run_cv(&ds, k, &opts, &a.out, how, on_fold, MultiLabelMetrics::wrap_cv, MultiLabelMetrics::wrap)?,
    })
}

/// The stamp each fold folder carries (`fold.json`, committed with its model and report): what
/// the fold was trained on and with, so a merge refuses folds of another run.
pub const FOLD_STAMP: &str = "fold.json";

fn fold_stamp(ds: &Dataset, fold: &Fold, i: usize, k: usize, opts: &Recipe) -> serde_json::Value {
    // FNV-1a over the test indices: the same partition of the same data.
    let fingerprint = fold.test.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &x| (h ^ x as u64).wrapping_mul(0x0100_0000_01b3));
    let mut stamp = serde_json::json!({
        "data": opts.data_spec(),
        "model": opts.model(),
        "folds": k,
        "fold": i + 1,
        "samples": ds.len(),
        "test_samples": fold.test.len(),
        "test_fingerprint": format!("{fingerprint:016x}"),
    });
    match opts {
        Recipe::Deep(o) => {
            stamp["dropout"] = serde_json::json!(o.dropout);
            stamp["features"] = serde_json::json!(o.features);
            stamp["train"] = serde_json::json!(o.train);
        }
        Recipe::Classical { seed, .. } => stamp["seed"] = serde_json::json!(seed),
    }
    stamp
}

/// How each fold's model is made: a deep model's training options, or a classical method of
/// the registry with its seed.
pub enum Recipe {
    /// A deep model's training.
    Deep(FitOptions),
    /// A classical method's fit.
    Classical {
        /// The registry name.
        model: String,
        /// Its seed (and the folds').
        seed: u64,
        /// The data spec the models record.
        data_spec: String,
        /// Timed single-sample calls for each fold's latency.
        latency_calls: usize,
    },
}

impl Recipe {
    /// `train`'s checks and options for `a.model` on `ds` (deep-only flags refused for a
    /// classical method).
    pub fn of(a: &TrainOptions, ds: &Dataset) -> Result<Recipe> {
        if !crate::methods::is_classical(&a.model) {
            return Ok(Recipe::Deep(fit_options(a, ds)?));
        }
        refuse_deep_flags(a)?;
        check_latency_calls(a.latency_calls)?;
        Ok(Recipe::Classical { model: a.model.clone(), seed: a.seed, data_spec: a.data.clone(), latency_calls: a.latency_calls })
    }

    /// The model's registry name.
    pub fn model(&self) -> &str {
        match self {
            Recipe::Deep(o) => o.model.as_str(),
            Recipe::Classical { model, .. } => model,
        }
    }

    /// The data spec the models record.
    pub fn data_spec(&self) -> &str {
        match self {
            Recipe::Deep(o) => &o.data_spec,
            Recipe::Classical { data_spec, .. } => data_spec,
        }
    }

    /// The run's seed (the folds are drawn with it).
    pub fn seed(&self) -> u64 {
        match self {
            Recipe::Deep(o) => o.train.seed,
            Recipe::Classical { seed, .. } => *seed,
        }
    }

    /// Timed single-sample calls for a report's latency.
    pub fn latency_calls(&self) -> usize {
        match self {
            Recipe::Deep(o) => o.latency_calls,
            Recipe::Classical { latency_calls, .. } => *latency_calls,
        }
    }

    /// Trains (or fits) on `train`, a deep model resuming from `checkpoint`.
    pub fn fit(&self, train: &Dataset, checkpoint: Option<&Path>) -> Result<(AnyModel, TrainingSummary)> {
        match self {
            Recipe::Deep(o) => {
                let model = fit(train, o, checkpoint)?;
                let training = TrainingSummary::of(&model);
                Ok((AnyModel::from(model), training))
            }
            Recipe::Classical { model, seed, data_spec, .. } => {
                let started = std::time::Instant::now();
                let fitted = ClassicalModel::fit(train, model, *seed, data_spec)?;
                Ok((AnyModel::from(fitted), TrainingSummary::classical(train.len(), started.elapsed().as_secs_f64())))
            }
        }
    }
}

/// The first field (dotted path) where two stamps differ, with both values.
fn stamp_difference(found: &serde_json::Value, expected: &serde_json::Value, path: &str) -> Option<(String, String, String)> {
    match (found, expected) {
        (serde_json::Value::Object(f), serde_json::Value::Object(e)) => {
            let keys: std::collections::BTreeSet<&String> = f.keys().chain(e.keys()).collect();
            keys.into_iter().find_map(|key| {
                let sub = if path.is_empty() { key.clone() } else { format!("{path}.{key}") };
                let null = serde_json::Value::Null;
                stamp_difference(f.get(key).unwrap_or(&null), e.get(key).unwrap_or(&null), &sub)
            })
        }
        (f, e) if f != e => Some((path.to_string(), f.to_string(), e.to_string())),
        _ => None,
    }
}

/// Trains and tests fold `i` of `folds`, committing its model, report and stamp into
/// `out/fold-(i+1)/` (whose lock it holds meanwhile).
fn run_fold<S: Scores>(ds: &Dataset, folds: &[Fold], i: usize, opts: &Recipe, out: &Path) -> Result<Evaluation<S>> {
    let k = folds.len();
    let dir = out.join(format!("fold-{}", i + 1));
    let _lock = lock_out(&dir)?;
    let f = &folds[i];
    let (model, training) = opts.fit(&ds.subset(&f.train), Some(&dir.join("checkpoint")))?;
    let mut r = Evaluation::<S>::of(&model, &ds.subset(&f.test), &format!("fold {}/{k}", i + 1), opts.latency_calls())?;
    r.training = Some(training);
    let stamp = fold_stamp(ds, f, i, k, opts);
    io::commit_folder(&dir, |stage| {
        model.save(stage)?;
        r.write(stage, &ds.class_names)?;
        Ok::<_, anyhow::Error>(io::write_json_atomic(&stage.join(FOLD_STAMP), &stamp)?)
    })?;
    Ok(r)
}

/// A finished fold's report, refused unless its stamp matches this run's fold.
fn read_fold<S: Scores>(ds: &Dataset, folds: &[Fold], i: usize, opts: &Recipe, out: &Path) -> Result<Evaluation<S>> {
    let dir = out.join(format!("fold-{}", i + 1));
    let committed = io::finish_pending_commit(&dir)?;
    let read = |name: &str| -> Result<serde_json::Value> {
        let path = dir.join(name);
        let bytes = committed
            .read(name, io::MAX_TEXT_BYTES)
            .with_context(|| format!("--merge: {} is missing: fold {} has not finished", path.display(), i + 1))?;
        let text = String::from_utf8(bytes).with_context(|| format!("{}: not UTF-8 text", path.display()))?;
        serde_json::from_str(&text).with_context(|| format!("{}: not valid JSON", path.display()))
    };
    let stamp = read(FOLD_STAMP)?;
    // Exact: serde_json reads floats back as written (`float_roundtrip`).
    if let Some((field, found, expected)) = stamp_difference(&stamp, &fold_stamp(ds, &folds[i], i, folds.len(), opts), "") {
        bail!(
            "--merge: {} has {field} = {found}, this command's fold has {expected}; merge with the flags the folds ran with",
            dir.join(FOLD_STAMP).display()
        );
    }
    let path = dir.join("report.json");
    serde_json::from_value(read("report.json")?).with_context(|| format!("{}: not a fold report of this task", path.display()))
}

/// The folds of [`kfold`] run as `how` says; each kept with its report in `out/fold-K/`.
#[allow(clippy::too_many_arguments)]
fn run_cv<S: Scores>(
    ds: &Dataset,
    k: usize,
    opts: &Recipe,
    out: &Path,
    how: CvRun,
    on_fold: impl FnMut(usize, &str),
    wrap_cv: fn(CvReport<S>) -> AnyCv,
    wrap: fn(Evaluation<S>) -> AnyEvaluation,
) -> Result<CvOutcome> {
    let folds = kfold(ds, k, opts.seed())?;
    let reports: Vec<Evaluation<S>> = match how {
        CvRun::Fold(f) => {
            let mut on_fold = on_fold;
            let r = run_fold::<S>(ds, &folds, f - 1, opts, out)?;
            on_fold(f - 1, &r.scores.headline());
            return Ok(CvOutcome::Fold(wrap(r)));
        }
        CvRun::Merge => (0..k).map(|i| read_fold::<S>(ds, &folds, i, opts, out)).collect::<Result<_>>()?,
        CvRun::All { .. } => run_folds_in_turn(ds, &folds, opts, out, on_fold)?,
    };
    let cv = CvReport::aggregate(opts.model(), opts.data_spec(), reports, &ds.class_names, S::grouped(ds, k));
    io::commit_folder(out, |stage| cv.write(stage))?;
    Ok(CvOutcome::Aggregate(wrap_cv(cv)))
}

/// Every fold in turn, each heard by `on_fold` as it finishes.
fn run_folds_in_turn<S: Scores>(
    ds: &Dataset,
    folds: &[Fold],
    opts: &Recipe,
    out: &Path,
    mut on_fold: impl FnMut(usize, &str),
) -> Result<Vec<Evaluation<S>>> {
    let mut reports = Vec::with_capacity(folds.len());
    for i in 0..folds.len() {
        let r = run_fold::<S>(ds, folds, i, opts, out)?;
        on_fold(i, &r.scores.headline());
        reports.push(r);
    }
    Ok(reports)
}

/// What a `k`-fold `cv` of `ds` with `a` checks before its first fold trains (the recipe: model
/// name, front-end, flags against the data; the fold plan: enough samples or groups per class),
/// for callers that start folds elsewhere (`cv --jobs`, a sweep).
pub fn check_cv(a: &TrainOptions, ds: &Dataset, k: usize) -> Result<()> {
    Recipe::of(a, ds)?;
    kfold(ds, k, a.seed)?;
    Ok(())
}

/// `cv --jobs N`: the folds as N concurrent processes, then their merge. The data and flags are
/// checked first (a bad flag fails once, here, not in N children); the first failed fold stops
/// new ones from starting and is reported once the running ones end.
fn launch_folds(a: &TrainOptions, k: usize, jobs: usize, launch: &FoldLauncher<'_>) -> Result<CvOutcome> {
    let ds = load_supervised(&a.data)?;
    check_cv(a, &ds, k)?;
    drop(ds);
    // Finish what a killed run left (exclusive), then share the folder with the fold processes.
    drop(lock_out(&a.out)?);
    {
        let _shared = lock_out_shared(&a.out)?;
        let next = std::sync::atomic::AtomicUsize::new(1);
        let failure: std::sync::Mutex<Option<(usize, anyhow::Error)>> = std::sync::Mutex::new(None);
        std::thread::scope(|scope| {
            for _ in 0..jobs.min(k) {
                scope.spawn(|| loop {
                    let fold = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                    let failed = failure.lock().unwrap_or_else(|p| p.into_inner()).is_some();
                    if fold > k || failed {
                        return;
                    }
                    if let Err(e) = launch(fold) {
                        let mut f = failure.lock().unwrap_or_else(|p| p.into_inner());
                        if f.as_ref().is_none_or(|(first, _)| fold < *first) {
                            *f = Some((fold, e));
                        }
                    }
                });
            }
        });
        if let Some((fold, e)) = failure.into_inner().unwrap_or_else(|p| p.into_inner()) {
            return Err(e.context(format!("fold {fold}/{k} failed")));
        }
    }
    cross_validate_as(a, k, CvRun::Merge, None, |_, _| {})
}
