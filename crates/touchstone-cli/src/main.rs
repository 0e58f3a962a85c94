//! `touchstone`: a thin command line over the experiments crate (`touchstone-eval`): clap's
//! arguments become the experiment's options, one library call does the work, and the result
//! is printed.
// Every dependency is used (checked here for normal dependencies; dev-dependencies by the tests).
#![cfg_attr(not(test), deny(unused_crate_dependencies))]
// Doc comments here are clap's --help text (`CODE[:LEVEL]` is a syntax, not a link).
#![allow(rustdoc::broken_intra_doc_links)]

/// A line on stdout that never panics: a reader that went away (`| head`) ends the output, not
/// the process.
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($arg)*);
    }};
}

mod cluster;
mod commands;

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use touchstone_eval::methods::{self, Kind};
use touchstone_eval::simulate;

#[derive(Parser)]
#[command(name = "touchstone", version, about = "Learn what a robot touches: haptic datasets, HAPTR/HAPTR2 models, reports")]
struct Cli {
    /// Worker threads for the CPU backend (1 is fastest for single samples on small models).
    #[arg(long, global = true, default_value_t = 1)]
    threads: usize,
    #[command(subcommand)]
    command: Command,
}

#[derive(clap::Args, Clone)]
pub struct TrainArgs {
    /// Data spec FORMAT:PATH[?key=value&...]
    #[arg(long)]
    pub data: String,
    #[arg(long, help = deep_help())]
    pub model: String,
    /// Output folder (`cv --merge DIR` may name it instead).
    #[arg(long, required = true)]
    pub out: Option<PathBuf>,
    #[arg(long)]
    pub epochs: Option<usize>,
    #[arg(long, default_value_t = 42)]
    pub seed: u64,
    #[arg(long)]
    pub batch_size: Option<usize>,
    #[arg(long)]
    pub lr: Option<f64>,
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
    #[arg(long, value_parser = ["fast", "burn"], default_value = "fast")]
    pub engine: String,
    /// A feature front-end between the raw rows and the network, recorded in model.json and
    /// applied by `predict` and `predict --stream`: `spectrogram[:window=STEPS,hop=STEPS,
    /// taper=rect|hamming|hann,log=true|false,channels=A;B,group=modality|band|channel]`
    /// (defaults 20, 10, hamming, false, all, modality: 0.4 s / 0.2 s frames at 50 Hz).
    #[arg(long, value_name = "SPEC")]
    pub features: Option<String>,
    /// The epoch whose weights the run keeps: `best` (lowest validation loss) or `last` (the end
    /// of the learning-rate schedule, which no noisy validation split can swing).
    #[arg(long, value_parser = ["best", "last"], default_value = "best")]
    pub keep_epoch: String,
    /// The modality `--augment degrade=F` degrades (see `touchstone ablation`).
    #[arg(long)]
    pub leading_modality: Option<String>,
    /// Timed single-sample calls for the report's latency.
    #[arg(long, default_value_t = 1000)]
    pub latency_calls: usize,
    /// Refuse, before training, data whose shape needs more memory than this (GiB), e.g. HAPTR's
    /// attention over very long samples.
    #[arg(long, default_value_t = touchstone_models::fit::DEFAULT_MAX_MEMORY_GIB)]
    pub max_memory_gib: f64,
}

#[derive(Subcommand)]
enum Command {
    /// Summarise a dataset: samples, channels, modalities, classes, lengths, class balance.
    Inspect { spec: String },
    /// Train a model, evaluate it on the test split (or a stratified hold-out), write DIR/report.json.
    Train {
        #[command(flatten)]
        args: TrainArgs,
        /// Hold-out fraction when the dataset has no own test split.
        #[arg(long, default_value_t = 0.2)]
        holdout: f64,
    },
    /// Evaluate a trained model on a dataset.
    Eval {
        #[arg(long)]
        model: PathBuf,
        #[arg(long)]
        data: String,
        #[arg(long, default_value = "test")]
        split: String,
        /// Output directory (default: MODEL/eval-SPLIT)
        #[arg(long)]
        out: Option<PathBuf>,
        #[arg(long, default_value_t = 1000)]
        latency_calls: usize,
        /// A sample longer than the model's window: `error` (default, as `predict`) or `crop` to
        /// its first steps (the score is then of the cropped windows).
        #[arg(long, default_value = "error", value_parser = ["error", "crop"])]
        length_mismatch: String,
    },
    /// Train on each modality alone and on all (same split): the table and the leading modality.
    Ablation {
        #[command(flatten)]
        args: TrainArgs,
        /// Hold-out fraction when the dataset has no own test split.
        #[arg(long, default_value_t = 0.2)]
        holdout: f64,
    },
    /// Sim-to-real: train on --data (simulated) plus N samples of --real, test on the rest of --real, for each N.
    Sim2real {
        #[command(flatten)]
        args: TrainArgs,
        /// The second ("real") dataset, same channels, real-valued target.
        #[arg(long)]
        real: String,
        /// Real samples added to the training set, comma-separated.
        #[arg(long, default_value = "0,50,100,150,200")]
        n: String,
    },
    /// K-fold (grouped, stratified) cross-validation: all folds, one fold (--fold), or a merge.
    // `--merge DIR` names the folder itself, so `--out` is optional here (checked in `cv`).
    #[command(mut_arg("out", |a| a.required(false)))]
    Cv {
        #[command(flatten)]
        args: TrainArgs,
        #[arg(long, default_value_t = 5)]
        folds: usize,
        /// Folds trained at once, as processes of their own, each on --threads threads (JOBS ×
        /// --threads cores in all); every fold gives the same model as when trained alone.
        #[arg(long, default_value_t = 1)]
        jobs: usize,
        /// Train only fold K (1 to --folds) into OUT/fold-K/: one task of a SLURM job array or a
        /// Ray job. Tasks of one CV may run at once; `--merge` then writes OUT/report.json.
        #[arg(long, value_name = "K", conflicts_with_all = ["merge", "jobs"])]
        fold: Option<usize>,
        /// Train nothing: aggregate the finished DIR/fold-*/ into DIR/report.json, as one cv run
        /// would (DIR: the folds' --out, which it replaces). Give the flags the folds ran with
        /// (each fold's fold.json is checked).
        #[arg(long, value_name = "DIR", num_args = 0..=1, conflicts_with = "jobs")]
        merge: Option<Option<PathBuf>>,
    },
    /// Stamp a model folder's model.bpk checksum into its model.json (for folders written before
    /// manifests carried `weights_sha256`; loading refuses a folder without it). The folder is
    /// loaded afterwards: weights that do not fit the manifest are refused, not stamped.
    Restamp {
        /// The model folder.
        model: PathBuf,
    },
    /// Classify samples from a CSV file, a data spec, or stdin (one JSON line per sample).
    Predict {
        #[arg(long)]
        model: PathBuf,
        /// CSV (rows = time steps, header = channel names), FORMAT:PATH data spec, or - for stdin.
        #[arg(long)]
        input: String,
        /// Read stdin one time step per line and classify a sliding window.
        #[arg(long)]
        stream: bool,
        /// Classify every N new time steps: a stream's (default 1), or a bag replay's (default:
        /// the training data's stride).
        #[arg(long)]
        stride: Option<usize>,
        /// Replay a `rosbag:` input and write its predictions to FILE: `.mcap` (the bag's topics
        /// plus `/touchstone/prediction`, for Foxglove / Lichtblick / PlotJuggler) or JSON lines.
        #[arg(long, value_name = "FILE")]
        out: Option<PathBuf>,
        /// A sample longer than the model's window: `error` (default) or `crop` to its first steps.
        #[arg(long, default_value = "error", value_parser = ["error", "crop"])]
        length_mismatch: String,
    },
    /// Train and test several methods on the same split(s): accuracy, Acc_min, params, latency, train time.
    Compare {
        #[arg(long)]
        data: String,
        #[arg(long, help = methods_help())]
        methods: String,
        /// Grouped stratified K-fold CV instead of one train/test split.
        #[arg(long)]
        folds: Option<usize>,
        #[arg(long, default_value_t = 42)]
        seed: u64,
        /// Feed the classical methods the raw recordings (as aeon and the published UCR/UEA
        /// figures) instead of per-channel standardised ones.
        #[arg(long)]
        raw: bool,
        /// Epochs of the deep methods (default: chosen from the data, as `train`).
        #[arg(long)]
        epochs: Option<usize>,
        #[arg(long)]
        out: PathBuf,
    },
    /// Degrade a trained model's held-out data (noise, dead sensors, payload) per modality subset.
    Robustness {
        #[arg(long)]
        model: PathBuf,
        #[arg(long)]
        data: String,
        /// Which part of DATA to degrade: test (the model's held-out set), train or all.
        #[arg(long, default_value = "test")]
        split: String,
        /// Degradations CODE[:LEVEL] (N σ 0.7, U a 0.5, 0, RN σ 0.7, RU a 0.5), each applied to every non-empty subset of modalities.
        #[arg(long, default_value = "N,U,0,RN,RU")]
        scenarios: String,
        /// Noise sweep KIND:FROM:TO:STEPS or KIND:L1,L2,... (uniform, gaussian, replace-uniform, replace-gaussian) on each modality alone and on all (repeatable).
        #[arg(long, default_value = "uniform:0:0.25:11")]
        sweep: Vec<String>,
        /// Payload sweep FROM:TO:STEPS of extra mass (0 = original, 2 = three times), e.g. 0:2:11.
        #[arg(long)]
        payload: Option<String>,
        /// Force channels x,y,z (names or indices) for --payload (default: the `force` modality).
        #[arg(long)]
        force_channels: Option<String>,
        /// Leg angle from the ground normal over the stance, FROM:TO degrees.
        #[arg(long, default_value = "60:15")]
        swing: String,
        #[arg(long, default_value_t = 42)]
        seed: u64,
        #[arg(long)]
        out: PathBuf,
    },
    /// Generate a dataset with the MuJoCo simulator, written as a directory readable as `npz:DIR`.
    Simulate {
        #[command(subcommand)]
        what: SimulateWhat,
    },
    /// The main job: simulate terrain, train HAPTR2-Light, test, sweep noise per modality, report.
    Demo {
        /// Report folder (default runs/demo, or runs/demo-quick with --quick).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Under 3 minutes: a smaller dataset and training budget (still a real model).
        #[arg(long)]
        quick: bool,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Simulation worker threads (default: all cores).
        #[arg(long)]
        jobs: Option<usize>,
    },
    /// Group samples without labels (DEC, k-means, GMM, BIRCH, agglomerative, Ward, spectral) and score against the labels.
    Cluster {
        #[command(flatten)]
        flags: cluster::ClusterFlags,
        /// dec-raw, dec-latent, kmeans, gmm, birch, agglomerative, ward, spectral (comma-separated) or all.
        #[arg(long, default_value = "all")]
        method: String,
        /// Number of clusters (default: the number of classes).
        #[arg(long)]
        clusters: Option<usize>,
        /// Report means over this many seeds (seed, seed+1, ...).
        #[arg(long, default_value_t = 1)]
        seeds: usize,
    },
    /// Silhouette score of one clustering method for each number of clusters, with per-sample plots.
    Silhouette {
        #[command(flatten)]
        flags: cluster::ClusterFlags,
        #[arg(long, default_value = "dec-latent")]
        method: String,
        /// FROM..TO (inclusive) or a comma-separated list.
        #[arg(long, default_value = "2..7")]
        clusters: String,
    },
    /// Single-sample latency and batch throughput of a trained model or an untrained architecture.
    Bench {
        #[arg(long)]
        model: String,
        /// Input shape TxC for an untrained architecture, e.g. 160x6.
        #[arg(long)]
        shape: Option<String>,
        #[arg(long, default_value_t = 8)]
        classes: usize,
        #[arg(long, default_value_t = 2000)]
        calls: usize,
        #[arg(long)]
        json: Option<PathBuf>,
        /// Also measure training throughput (samples/s) at this batch size on random data.
        #[arg(long)]
        train_batch: Option<usize>,
        /// Classical methods: random training series to fit on (the PUTany training-set size).
        #[arg(long, default_value_t = 3443)]
        train: usize,
    },
}

#[derive(Subcommand)]
enum SimulateWhat {
    /// Soft-gripper squeezes of objects of stiffness k (regression, 200 × 12 finger-IMU channels).
    Gripper {
        /// Comma-separated object shapes: ball, box, cylinder.
        #[arg(long, default_value = "box")]
        shapes: String,
        #[arg(long, default_value_t = 5000)]
        episodes: usize,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        #[arg(long)]
        out: PathBuf,
        /// Worker threads (default: all cores).
        #[arg(long)]
        jobs: Option<usize>,
        /// `shifted`: stiffer fingers, noisier and biased IMUs, a 0.8 ms step (a stand-in "real" domain for `sim2real`).
        #[arg(long, default_value = "default")]
        domain: String,
    },
    /// Foot steps on 8 terrain classes (classification, 160 × 6 force/torque channels).
    Terrain {
        #[arg(long, default_value_t = 4000)]
        episodes: usize,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        #[arg(long)]
        out: PathBuf,
        /// Worker threads (default: all cores).
        #[arg(long)]
        jobs: Option<usize>,
        /// Per-episode spread of the class properties (default 0.3: factors in [0.7, 1.3]).
        #[arg(long)]
        spread: Option<f64>,
    },
}

/// `--model`'s help: every deep model name, from the registry.
fn deep_help() -> String {
    format!("Model name. {}", methods::help(|m| m.kind == Kind::Deep))
}

/// `--methods`' help: every method name, from the registry.
fn methods_help() -> String {
    format!("Comma-separated method names. {}", methods::help(|_| true))
}

/// burn allocates a fresh buffer for nearly every tensor op. glibc serves buffers over its
/// dynamic mmap threshold with new, zero-filled pages each time, so a training step spent ~10 %
/// in page faults (perf); keeping such buffers on the heap for reuse removes most of that.
fn tune_allocator() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only adjusts allocator parameters; called before any other thread exists.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 256 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 512 << 20);
    }
}

/// Most worker threads `--threads` accepts (more than any machine this runs on has cores).
const MAX_THREADS: usize = 1024;

/// Exit status of a panic (EX_SOFTWARE), so scripts can tell a bug from a refused input (1).
const PANIC_EXIT: i32 = 70;

fn main() {
    // Any panic left is a bug: one line that says so (tests look for "panicked"), then exit 70.
    std::panic::set_hook(Box::new(|info| {
        // A third-party parser's panic that the data layer turns into an ordinary error.
        if touchstone_data::io::in_foreign_parser() {
            return;
        }
        let payload = info.payload();
        let msg = payload.downcast_ref::<&str>().map(|s| s.to_string()).or_else(|| payload.downcast_ref::<String>().cloned()).unwrap_or_default();
        let at = info.location().map(|l| format!(" at {}:{}", l.file(), l.line())).unwrap_or_default();
        touchstone_data::note!("error: touchstone panicked{at}: {msg} (a bug: please report it with the command that caused it)");
    }));
    let code = std::panic::catch_unwind(run).unwrap_or(PANIC_EXIT);
    std::process::exit(code);
}

fn run() -> i32 {
    tune_allocator();
    let cli = Cli::parse();
    if !(1..=MAX_THREADS).contains(&cli.threads) {
        touchstone_data::note!("error: --threads {}: expected 1 to {MAX_THREADS}", cli.threads);
        return 2;
    }
    // One global pool: both burn CPU backends run on rayon's global pool.
    let _ = rayon::ThreadPoolBuilder::new().num_threads(cli.threads).build_global();
    let result = match cli.command {
        Command::Inspect { spec } => commands::inspect(&spec),
        Command::Train { args, holdout } => commands::train(&args, holdout),
        Command::Eval { model, data, split, out, latency_calls, length_mismatch } => {
            commands::eval(&model, &data, &split, out, latency_calls, length_mismatch == "crop")
        }
        Command::Cv { args, folds, jobs, fold, merge } => commands::cv(&args, folds, jobs, fold, merge),
        Command::Ablation { args, holdout } => commands::ablation(&args, holdout),
        Command::Sim2real { args, real, n } => commands::sim2real(&args, &real, &n),
        Command::Restamp { model } => touchstone_models::artifact::TrainedModel::restamp(&model)
            .map(|digest| say!("{}: weights_sha256 {digest}", model.join("model.json").display()))
            .map_err(anyhow::Error::from),
        Command::Predict { model, input, stream, stride, out, length_mismatch } => touchstone_eval::predict::run(
            &touchstone_eval::predict::PredictOptions { model, input, stream, stride, out, crop_longer: length_mismatch == "crop" },
            std::io::stdin().lock(),
            &mut std::io::stdout().lock(),
        ),
        Command::Compare { data, methods, folds, seed, raw, epochs, out } => {
            let methods = methods.split(',').map(str::trim).filter(|s| !s.is_empty()).map(String::from).collect();
            touchstone_eval::compare::run(&touchstone_eval::compare::CompareOptions { data, methods, folds, seed, raw, epochs, out: out.clone() })
                .map(|_| {
                    say!("{}", std::fs::read_to_string(out.join("report.md")).unwrap_or_default());
                    say!("report in {}", out.join("report.json").display());
                })
        }
        Command::Simulate { what } => match what {
            SimulateWhat::Gripper { shapes, episodes, seed, out, jobs, domain } => {
                simulate::gripper(&shapes, episodes, seed, jobs.unwrap_or_else(simulate::default_jobs), &domain, &out)
                    .map(|lines| lines.iter().for_each(|l| say!("{l}")))
            }
            SimulateWhat::Terrain { episodes, seed, out, jobs, spread } => {
                simulate::terrain(&simulate::terrain_config(episodes, seed, jobs.unwrap_or_else(simulate::default_jobs), spread), &out)
                    .map(|(_, line)| say!("{line}"))
            }
        },
        Command::Robustness { model, data, split, scenarios, sweep, payload, force_channels, swing, seed, out } => {
            let o = touchstone_eval::robustness::RobustnessOptions {
                model,
                data,
                split,
                scenarios,
                sweeps: sweep,
                payload,
                force_channels,
                swing,
                seed,
                out,
            };
            touchstone_eval::robustness::run(&o).map(|r| {
                say!(
                    "{}: clean accuracy {:.4}; {} scenario results, {} sweep curves{}; report in {}",
                    r.model,
                    r.clean_accuracy,
                    r.scenarios.len(),
                    r.sweeps.len(),
                    if r.payload.is_some() { ", payload curve" } else { "" },
                    o.out.join("report.json").display()
                )
            })
        }
        Command::Demo { out, quick, seed, jobs } => {
            touchstone_eval::demo::run(out, quick, seed, jobs.unwrap_or_else(simulate::default_jobs)).map(|line| say!("{line}"))
        }
        Command::Cluster { flags, method, clusters, seeds } => cluster::cluster(&flags, &method, clusters, seeds),
        Command::Silhouette { flags, method, clusters } => cluster::silhouette(&flags, &method, &clusters),
        Command::Bench { model, shape, classes, calls, json, train_batch, train } => {
            commands::bench(&touchstone_eval::bench::BenchOptions { model, shape, classes, calls, json, train_batch, train })
        }
    };
    match result {
        Ok(()) => 0,
        Err(e) => {
            touchstone_data::note!("error: {e:#}");
            1
        }
    }
}
