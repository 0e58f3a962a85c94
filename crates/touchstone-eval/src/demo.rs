//! `touchstone demo`, the project's main job: simulate a terrain dataset with MuJoCo, train
//! HAPTR2-Light, test it on a held-out split, sweep sensor noise on each modality, and write a
//! report folder. Needs no downloaded data.

use crate::evaluation::{Evaluation, Scores, TrainingSummary};
use crate::protocol::train_test;
use crate::robustness::{self, SweepPoint};
use crate::{plot, simulate};
use anyhow::Result;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;
use touchstone_data::io;
use touchstone_data::metrics::ClassificationMetrics;
use touchstone_models::{fit, FitOptions, ModelName, TrainConfig};
use touchstone_sim::RunStats;

type Report = Evaluation<ClassificationMetrics>;

/// Test-time Gaussian noise levels (standardised units) of the sweep.
pub const NOISE_LEVELS: [f64; 7] = [0.0, 0.1, 0.2, 0.35, 0.5, 0.7, 1.0];
const HOLDOUT: f64 = crate::protocol::DEFAULT_HOLDOUT;

/// What one run costs: the full demo fits in 15 minutes on 2 cores, `--quick` in 3.
struct Budget {
    episodes: usize,
    /// HAPTR2 trains with SGDR in cycles of 1, 2 and 4 periods: a multiple of 7 ends on a cycle.
    epochs: usize,
}

/// `touchstone demo`'s options.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, clap::Args)]
pub struct DemoOptions {
    /// Report folder (default runs/demo, or runs/demo-quick with --quick).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Under 3 minutes: a smaller dataset and training budget (still a real model).
    #[arg(long)]
    pub quick: bool,
    /// The seed of the simulation, the split and the training.
    #[arg(long, default_value_t = DemoOptions::default().seed)]
    pub seed: u64,
    /// Simulation worker threads (default: all cores).
    #[arg(long)]
    pub jobs: Option<usize>,
}

impl Default for DemoOptions {
    fn default() -> Self {
        DemoOptions { out: None, quick: false, seed: 1, jobs: None }
    }
}

impl DemoOptions {
    /// The report folder: `out`, or `runs/demo` (`runs/demo-quick` with `quick`).
    pub fn out_dir(&self) -> PathBuf {
        self.out.clone().unwrap_or_else(|| PathBuf::from(if self.quick { "runs/demo-quick" } else { "runs/demo" }))
    }
}

/// `report.json` of `demo`: the test evaluation, the noise sweep, the simulation run.
#[derive(Debug, Clone, Serialize)]
pub struct DemoReport {
    /// The held-out evaluation of the trained model.
    #[serde(flatten)]
    pub report: Report,
    /// Test accuracy under Gaussian noise on each modality (and all).
    pub noise_sweep: Vec<SweepPoint>,
    /// The simulation's run statistics.
    pub simulation: RunStats,
    /// The simulated dataset's spec.
    pub dataset: String,
    /// The trained model's folder.
    pub model_dir: String,
    /// Whether this was the `--quick` run.
    pub quick: bool,
    /// The run's seed.
    pub seed: u64,
    /// Seconds, start to end.
    pub total_s: f64,
}

impl DemoReport {
    /// The line the CLI prints, naming the report folder `out`.
    pub fn summary_line(&self, out: &Path) -> String {
        let m = &self.report.scores;
        format!(
            "demo: haptr2-light test accuracy {:.4}, Acc_min {:.4} ({}), latency median {:.0} µs, {:.0} s in all; report in {}",
            m.accuracy,
            m.acc_min,
            m.acc_min_class,
            self.report.latency_us.median,
            self.total_s,
            out.display()
        )
    }
}

/// `demo`: the main job, end to end.
pub fn run(o: &DemoOptions) -> Result<DemoReport> {
    let start = Instant::now();
    let (out, quick, seed) = (o.out_dir(), o.quick, o.seed);
    let jobs = o.jobs.unwrap_or_else(simulate::default_jobs);
    let data_dir = out.join("data");
    let budget = if quick { Budget { episodes: 1000, epochs: 14 } } else { Budget { episodes: 4000, epochs: 21 } };
    let engine = touchstone_sim::mujoco_version().map(|v| format!("MuJoCo {v}")).unwrap_or_else(|| "no MuJoCo".into());

    touchstone_data::note!("[1/4] simulating {} foot steps on 8 terrains ({engine}, {jobs} threads)", budget.episodes);
    let sim =
        simulate::terrain(&simulate::TerrainOptions { episodes: budget.episodes, seed, out: data_dir.clone(), jobs: Some(jobs), spread: None })?;
    touchstone_data::note!("{}", sim.summary);
    let sim_stats = sim.simulation;
    let data_spec = format!("npz:{}", data_dir.display());
    let ds = touchstone_data::load(&data_spec)?;

    let (tr, te, split) = train_test(&ds, HOLDOUT, seed)?;
    touchstone_data::note!("[2/4] training haptr2-light on {} steps for {} epochs (testing on {} held-out steps)", tr.len(), budget.epochs, te.len());
    let opts = FitOptions {
        model: ModelName::parse("haptr2-light")?,
        train: TrainConfig { epochs: budget.epochs, seed, ..TrainConfig::default() },
        data_spec: data_spec.clone(),
        show_progress: std::io::IsTerminal::is_terminal(&std::io::stderr()),
        latency_calls: 1000,
        dropout: None,
        max_memory_gib: touchstone_models::fit::DEFAULT_MAX_MEMORY_GIB,
        exemplars: touchstone_models::adapt::DEFAULT_PER_CLASS,
        false_alarm_rate: touchstone_models::artifact::Novelty::DEFAULT_FALSE_ALARM_RATE,
        features: None,
    };
    let model_dir = out.join("model");
    let ckpt = model_dir.join("checkpoint");
    // A demo is one reproducible run, not a resumable job: start clean.
    touchstone_models::train::clear_checkpoint(&ckpt)?;
    let mut model = fit(&tr, &opts, Some(&ckpt))?;
    model.manifest.holdout_fraction = Some(HOLDOUT);
    model.save(&model_dir)?;

    touchstone_data::note!("[3/4] testing on the held-out split");
    let mut report = Report::of(&model, &te, &split, opts.latency_calls)?;
    report.training = Some(TrainingSummary::of(&model));

    touchstone_data::note!("[4/4] noise sweep: Gaussian noise on force, torque and both, SD {:?}", NOISE_LEVELS);
    let sweep = robustness::gaussian_noise_sweep(&model, &te, &NOISE_LEVELS, seed)?;

    let total_s = start.elapsed().as_secs_f64();
    let title = format!("haptr2-light on simulated terrain ({split})");
    plot::confusion_png(&out.join("confusion.png"), &report.scores.confusion, &model.manifest.class_names, &title)?;
    robustness::sweep_png(&out.join("noise.png"), &sweep, "haptr2-light: test accuracy under sensor noise")?;
    let mut md = ClassificationMetrics::markdown(&report);
    md += &format!(
        "\n## Accuracy under sensor noise\n\nGaussian noise added to the standardised test signals of one modality (or all).\n\n{}\n![accuracy vs noise](noise.png)\n\n## Run\n\n- data: {} MuJoCo episodes, simulated in {:.1} s ({:.0} episodes/s on {} threads), `{data_spec}`\n- model: `{}`\n- total time {:.0} s; `touchstone demo{}` --seed {seed}\n",
        robustness::sweep_markdown(&sweep),
        sim_stats.episodes,
        sim_stats.seconds,
        sim_stats.episodes_per_s,
        sim_stats.threads,
        model_dir.display(),
        total_s,
        if quick { " --quick" } else { "" },
    );
    io::write_atomic(&out.join("report.md"), md.as_bytes())?;
    let demo = DemoReport {
        report,
        noise_sweep: sweep,
        simulation: sim_stats,
        dataset: data_spec,
        model_dir: model_dir.display().to_string(),
        quick,
        seed,
        total_s,
    };
    io::write_json_atomic(&out.join("report.json"), &demo)?;
    Ok(demo)
}
