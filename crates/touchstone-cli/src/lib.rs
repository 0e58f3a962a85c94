//! `touchstone`: a thin command line over the experiments crate (`touchstone-eval`): clap's
//! arguments become the experiment's options, one library call does the work, and the result
//! is printed.
//!
//! The command line is a library so that two front doors run the same one: the `touchstone`
//! binary (`src/main.rs`) and the Python package's `touchstone` console command (its extension
//! module calls [`main_with`]), one build of the stack for both.
// Every dependency is used (checked here for normal dependencies; dev-dependencies by the tests).
#![cfg_attr(not(test), deny(unused_crate_dependencies))]
#![deny(missing_docs)]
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
use std::ffi::OsString;
use std::path::PathBuf;
use touchstone_eval::ablation::AblationOptions;
use touchstone_eval::adapt::AdaptRunOptions;
use touchstone_eval::clustering::{ClusterRunOptions, SilhouetteOptions};
use touchstone_eval::compare::CompareOptions;
use touchstone_eval::demo::DemoOptions;
use touchstone_eval::protocol::{CvOptions, EvalOptions, TrainRunOptions};
use touchstone_eval::robustness::RobustnessOptions;
use touchstone_eval::sim2real::Sim2RealOptions;
use touchstone_eval::simulate::{GripperOptions, TerrainOptions};
use touchstone_eval::sweep::SweepOptions;

#[derive(Parser)]
#[command(name = "touchstone", version, about = "Learn what a robot touches: haptic datasets, HAPTR/HAPTR2 models, reports")]
struct Cli {
    /// Worker threads for the CPU backend (1 is fastest for single samples on small models).
    #[arg(long, global = true, default_value_t = 1)]
    threads: usize,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Summarise a dataset: samples, channels, modalities, classes, lengths, class balance.
    Inspect { spec: String },
    /// Train a model, evaluate it on the test split (or a stratified hold-out), write DIR/report.json.
    Train(TrainRunOptions),
    /// Evaluate a trained model on a dataset.
    Eval(EvalOptions),
    /// Train on each modality alone and on all (same split): the table and the leading modality.
    Ablation(AblationOptions),
    /// Sim-to-real: train on --data (simulated) plus N samples of --real, test on the rest of --real, for each N.
    Sim2real(Sim2RealOptions),
    /// K-fold (grouped, stratified) cross-validation: all folds, one fold (--fold), or a merge.
    // `--merge DIR` names the folder itself, so `--out` is optional here (empty when not given,
    // settled in `commands::cv`).
    #[command(mut_arg("out", |a| a.required(false).default_value("")))]
    Cv {
        #[command(flatten)]
        options: CvOptions,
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
    /// Export a trained model folder for another runtime: one ONNX graph (opset 17) that takes
    /// raw rows, the standardiser inside, with channel and class names in its metadata; or
    /// HAPTR / HAPTR2 weights as safetensors in the reference PyTorch layout. Prints what was
    /// written (one JSON line).
    Export {
        /// The model folder.
        #[arg(long)]
        model: PathBuf,
        /// The format: onnx or safetensors.
        #[arg(long, default_value = "onnx")]
        format: String,
        /// The file to write (atomically: a refused or interrupted export leaves none).
        #[arg(long)]
        out: PathBuf,
        /// The ONNX graph's batch dimension: 1 (one sample per call) or dynamic.
        #[arg(long, default_value = "dynamic")]
        batch: String,
    },
    /// What a model folder's ONNX graph reads and writes (inputs and their channels, outputs,
    /// shapes, class names, front-end), or why it cannot be exported; or what an `.onnx` file
    /// declares (opset, inputs, outputs, metadata). One JSON line; nothing is written.
    InspectModel {
        /// A model folder or an .onnx file.
        path: PathBuf,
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
        /// Print the most probable known class even when the novelty score is above the model's
        /// threshold (else the class is `unknown`; `novelty` is printed either way).
        #[arg(long)]
        no_unknown: bool,
        /// Judge the novelty score smoothed (geometric mean) over the last N windows of the
        /// training stride, against the model's threshold (up to 600), or 1 for each window
        /// alone. A stream or bag replay: default 10 where the model has a stream calibration.
        /// A file or data spec: off by default; smooths over consecutive overlapping windows of
        /// one recording, as a stream of it would.
        #[arg(long, value_name = "N")]
        novelty_window: Option<usize>,
    },
    /// Cross-validate every point of a grid of options (--grid "seed=1,2;window=1.5,1.7"), each
    /// point in OUT/POINT/, resumable; --list-tasks prints one `cv --fold K` line per (point,
    /// fold) for any scheduler, --merge ranks the points in OUT/report.json.
    Sweep(SweepOptions),
    /// Train and test several methods on the same split(s): accuracy, Acc_min, params, latency, train time.
    Compare(CompareOptions),
    /// Degrade a trained model's held-out data (noise, dead sensors, payload) per modality subset.
    Robustness(RobustnessOptions),
    /// Continue a trained classifier on new labelled data (new classes grow its head) without
    /// forgetting: its exemplar memory is replayed. Writes a model folder and report.json.
    Adapt(AdaptRunOptions),
    /// Generate a dataset with the MuJoCo simulator, written as a directory readable as `npz:DIR`.
    Simulate {
        #[command(subcommand)]
        what: SimulateWhat,
    },
    /// The main job: simulate terrain, train HAPTR2-Light, test, sweep noise per modality, report.
    Demo(DemoOptions),
    /// Group samples without labels (DEC, k-means, GMM, BIRCH, agglomerative, Ward, spectral) and score against the labels.
    Cluster(ClusterRunOptions),
    /// Silhouette score of one clustering method for each number of clusters, with per-sample plots.
    Silhouette(SilhouetteOptions),
    /// ROS 2 without a ROS install: a live node, a bag player and an echo (DDS from pure Rust;
    /// discovery on this host only unless --discovery subnet).
    Ros2 {
        #[command(subcommand)]
        what: Ros2What,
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
enum Ros2What {
    /// Serve a model on live ROS 2 topics: classify the model's input topics as they arrive and
    /// publish each prediction on /touchstone/prediction (std_msgs/msg/String, JSON) and a 1 Hz
    /// heartbeat on /touchstone/status.
    Node(touchstone_ros2::node::NodeOptions),
    /// Publish a bag's messages on their topics at the recorded pace, as `ros2 bag play`.
    Play(touchstone_ros2::play::PlayOptions),
    /// Print a std_msgs/msg/String topic's messages as JSON lines, with echo_received_ns added.
    Echo(touchstone_ros2::echo::EchoOptions),
}

#[derive(Subcommand)]
enum SimulateWhat {
    /// Soft-gripper squeezes of objects of stiffness k (regression, 200 × 12 finger-IMU channels).
    Gripper(GripperOptions),
    /// Foot steps on 8 terrain classes (classification, 160 × 6 force/torque channels).
    Terrain(TerrainOptions),
}

/// burn allocates a fresh buffer for nearly every tensor op. glibc serves buffers over its
/// dynamic mmap threshold with new, zero-filled pages each time, so a training step spent ~10 %
/// in page faults (perf); keeping such buffers on the heap for reuse removes most of that.
fn tune_allocator() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only adjusts allocator parameters, under glibc's arena lock (so also when
    // the Python package's command calls it in an interpreter that has threads).
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 256 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 512 << 20);
    }
}

/// Most worker threads `--threads` accepts (more than any machine this runs on has cores).
const MAX_THREADS: usize = 1024;

/// Exit status of a panic (EX_SOFTWARE), so scripts can tell a bug from a refused input (1).
pub const PANIC_EXIT: i32 = 70;

/// Runs the command line `args` (`args[0]` is the program's name, as in `std::env::args_os`)
/// and returns its exit status: 0, 1 for a refused input or a failed run (one `error:` line on
/// stderr), 2 for bad flags (clap's message), [`PANIC_EXIT`] for a bug. `relaunch` is the
/// command that starts this same command line again (`[this executable]` for the binary,
/// `[python, -m, touchstone]` for the Python package's command): `cv --jobs` starts its fold
/// processes with it. Nothing here exits the process, so a caller may run it in its own.
pub fn main_with(args: Vec<OsString>, relaunch: Vec<OsString>) -> i32 {
    // Any panic left is a bug: one line that says so (tests look for "panicked"), then exit 70.
    // The caller's hook comes back afterwards (the Python package has its own).
    let previous = std::panic::take_hook();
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
    let code = std::panic::catch_unwind(|| run(args, &relaunch)).unwrap_or(PANIC_EXIT);
    std::panic::set_hook(previous);
    use std::io::Write as _;
    let _ = std::io::stdout().flush();
    code
}

fn run(args: Vec<OsString>, relaunch: &[OsString]) -> i32 {
    tune_allocator();
    let cli = match Cli::try_parse_from(args.iter()) {
        Ok(cli) => cli,
        // --help and --version are "errors" that print to stdout and exit 0; bad flags print to
        // stderr and exit 2.
        Err(e) => {
            let _ = e.print();
            return e.exit_code();
        }
    };
    if !(1..=MAX_THREADS).contains(&cli.threads) {
        touchstone_data::note!("error: --threads {}: expected 1 to {MAX_THREADS}", cli.threads);
        return 2;
    }
    // One global pool: both burn CPU backends run on rayon's global pool.
    let _ = rayon::ThreadPoolBuilder::new().num_threads(cli.threads).build_global();
    let invocation = commands::Invocation { args: args.into_iter().skip(1).collect(), relaunch: relaunch.to_vec(), threads: cli.threads };
    let result = match cli.command {
        Command::Inspect { spec } => commands::inspect(&spec),
        Command::Train(o) => commands::train(&o),
        Command::Eval(o) => commands::eval(&o),
        Command::Cv { options, merge } => commands::cv(options, merge, &invocation),
        Command::Ablation(o) => commands::ablation(&o),
        Command::Sim2real(o) => commands::sim2real(&o),
        Command::Restamp { model } => touchstone_models::artifact::TrainedModel::restamp(&model)
            .map(|digest| say!("{}: weights_sha256 {digest}", model.join("model.json").display()))
            .map_err(anyhow::Error::from),
        Command::Export { model, format, out, batch } => commands::export(&model, &format, &out, &batch),
        Command::InspectModel { path } => commands::inspect_model(&path),
        Command::Predict { model, input, stream, stride, out, length_mismatch, no_unknown, novelty_window } => touchstone_eval::predict::run(
            &touchstone_eval::predict::PredictOptions {
                model,
                input,
                stream,
                stride,
                out,
                crop_longer: length_mismatch == "crop",
                no_unknown,
                novelty_window,
            },
            std::io::stdin().lock(),
            &mut std::io::stdout().lock(),
        ),
        Command::Sweep(o) => commands::sweep(&o, &invocation),
        Command::Compare(o) => commands::compare(&o),
        Command::Simulate { what } => match what {
            SimulateWhat::Gripper(o) => commands::simulated(touchstone_eval::simulate::gripper(&o)),
            SimulateWhat::Terrain(o) => commands::simulated(touchstone_eval::simulate::terrain(&o)),
        },
        Command::Robustness(o) => commands::robustness(&o),
        Command::Adapt(o) => commands::adapt(&o),
        Command::Demo(o) => touchstone_eval::demo::run(&o).map(|r| say!("{}", r.summary_line(&o.out_dir()))),
        Command::Cluster(o) => cluster::cluster(&o),
        Command::Silhouette(o) => cluster::silhouette(&o),
        Command::Ros2 { what } => match what {
            Ros2What::Node(o) => touchstone_ros2::node::run(&o).and_then(|s| commands::json_line(&s)),
            Ros2What::Play(o) => touchstone_ros2::play::run(&o).and_then(|s| commands::json_line(&s)),
            Ros2What::Echo(o) => touchstone_ros2::echo::run(&o).and_then(|s| if o.out.is_some() { commands::json_line(&s) } else { Ok(()) }),
        },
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

#[cfg(test)]
mod tests {
    use super::*;
    use touchstone_eval::clustering::ClusterDataOptions;
    use touchstone_eval::protocol::TrainOptions;

    fn parse(args: &[&str]) -> Command {
        match Cli::try_parse_from(std::iter::once("touchstone").chain(args.iter().copied())) {
            Ok(cli) => cli.command,
            Err(e) => panic!("{args:?}: {e}"),
        }
    }

    /// The training run's required flags, and the options they give over the defaults.
    const TRAIN: [&str; 6] = ["--data", "ts:d", "--model", "tcn-light", "--out", "o"];

    fn train_options(parsed: &TrainOptions) -> TrainOptions {
        // Progress bars follow the terminal, not a flag.
        TrainOptions {
            data: "ts:d".into(),
            model: "tcn-light".into(),
            out: "o".into(),
            show_progress: parsed.show_progress,
            ..TrainOptions::default()
        }
    }

    /// Every subcommand left at its defaults parses to its options' `Default` (the required flags
    /// aside), field by field: the CLI and the library (and so Python) agree on every default.
    #[test]
    fn every_experiment_flag_defaults_to_its_options_default() {
        let with = |cmd: &'static str, extra: &[&'static str]| [&[cmd][..], &TRAIN[..], extra].concat();
        match parse(&with("train", &[])) {
            Command::Train(o) => assert_eq!(o, TrainRunOptions { train: train_options(&o.train), ..Default::default() }),
            _ => unreachable!(),
        }
        match parse(&with("ablation", &[])) {
            Command::Ablation(o) => assert_eq!(o, AblationOptions { train: train_options(&o.train), ..Default::default() }),
            _ => unreachable!(),
        }
        match parse(&with("sim2real", &["--real", "ts:r"])) {
            Command::Sim2real(o) => assert_eq!(o, Sim2RealOptions { train: train_options(&o.train), real: "ts:r".into(), ..Default::default() }),
            _ => unreachable!(),
        }
        match parse(&with("cv", &[])) {
            Command::Cv { options, merge: None } => assert_eq!(options, CvOptions { train: train_options(&options.train), ..Default::default() }),
            _ => unreachable!(),
        }
        // `cv --merge DIR` needs no --out: it is left empty for `commands::cv` to settle.
        match parse(&["cv", "--data", "ts:d", "--model", "tcn-light", "--merge", "m"]) {
            Command::Cv { options, merge: Some(Some(dir)) } => assert_eq!((options.train.out, dir), (PathBuf::new(), PathBuf::from("m"))),
            _ => unreachable!(),
        }
        match parse(&with("sweep", &["--grid", "seed=1,2"])) {
            Command::Sweep(o) => assert_eq!(o, SweepOptions { train: train_options(&o.train), grid: "seed=1,2".into(), ..Default::default() }),
            _ => unreachable!(),
        }
        match parse(&["eval", "--model", "m", "--data", "ts:d"]) {
            Command::Eval(o) => assert_eq!(o, EvalOptions { model: "m".into(), data: "ts:d".into(), ..Default::default() }),
            _ => unreachable!(),
        }
        match parse(&["compare", "--data", "ts:d", "--methods", "rocket,knn-dtw", "--out", "o"]) {
            Command::Compare(o) => assert_eq!(
                o,
                CompareOptions { data: "ts:d".into(), methods: vec!["rocket".into(), "knn-dtw".into()], out: "o".into(), ..Default::default() }
            ),
            _ => unreachable!(),
        }
        match parse(&["robustness", "--model", "m", "--data", "ts:d", "--out", "o"]) {
            Command::Robustness(o) => {
                assert_eq!(o, RobustnessOptions { model: "m".into(), data: "ts:d".into(), out: "o".into(), ..Default::default() })
            }
            _ => unreachable!(),
        }
        let common = ClusterDataOptions { data: "ts:d".into(), out: "o".into(), ..Default::default() };
        match parse(&["cluster", "--data", "ts:d", "--out", "o"]) {
            Command::Cluster(o) => assert_eq!(o, ClusterRunOptions { common: common.clone(), ..Default::default() }),
            _ => unreachable!(),
        }
        match parse(&["silhouette", "--data", "ts:d", "--out", "o"]) {
            Command::Silhouette(o) => assert_eq!(o, SilhouetteOptions { common, ..Default::default() }),
            _ => unreachable!(),
        }
        match parse(&["simulate", "gripper", "--out", "o"]) {
            Command::Simulate { what: SimulateWhat::Gripper(o) } => assert_eq!(o, GripperOptions { out: "o".into(), ..Default::default() }),
            _ => unreachable!(),
        }
        match parse(&["simulate", "terrain", "--out", "o"]) {
            Command::Simulate { what: SimulateWhat::Terrain(o) } => assert_eq!(o, TerrainOptions { out: "o".into(), ..Default::default() }),
            _ => unreachable!(),
        }
        match parse(&["demo"]) {
            Command::Demo(o) => assert_eq!(o, DemoOptions::default()),
            _ => unreachable!(),
        }
    }

    /// clap's own consistency checks (ids, conflicts, defaults that parse) over every subcommand.
    #[test]
    fn the_command_line_is_consistent() {
        use clap::CommandFactory;
        Cli::command().debug_assert();
    }
}
