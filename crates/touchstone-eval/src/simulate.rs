//! `touchstone simulate`: MuJoCo datasets written as `npz:DIR` directories.

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use serde::{Deserialize, Serialize};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use touchstone_sim::gripper::{self, GripperConfig, Shape};
use touchstone_sim::terrain::{self, TerrainConfig};
use touchstone_sim::{write_dataset, GeneratedDataset, RunStats};

/// Worker threads when none are asked for: every core.
pub fn default_jobs() -> usize {
    std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)
}

/// A bar on a terminal; otherwise a line every 10 %.
pub fn episode_progress(total: usize, what: &str) -> (ProgressBar, impl Fn(usize) + Sync) {
    let tty = std::io::stderr().is_terminal();
    let bar = if tty { ProgressBar::new(total as u64) } else { ProgressBar::hidden() };
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} episodes [{elapsed_precise} ETA {eta_precise}] {per_sec}").expect("valid template"),
    );
    let b = bar.clone();
    let what = what.to_string();
    let start = std::time::Instant::now();
    let step = (total / 10).max(1);
    let tick = move |done: usize| {
        b.set_position(done as u64);
        if !tty && (done.is_multiple_of(step) || done == total) {
            let el = start.elapsed().as_secs_f64();
            let eta = el / done as f64 * (total - done) as f64;
            touchstone_data::note!("{what}: {done}/{total} episodes, {:.0} s elapsed, ETA {:.0} s", el, eta);
        }
    };
    (bar, tick)
}

/// `touchstone simulate gripper`'s options.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, clap::Args)]
pub struct GripperOptions {
    /// Comma-separated object shapes: ball, box, cylinder.
    #[arg(long, default_value_t = GripperOptions::default().shapes)]
    pub shapes: String,
    /// Squeezes to simulate.
    #[arg(long, default_value_t = GripperOptions::default().episodes)]
    pub episodes: usize,
    /// The seed of every episode's draws.
    #[arg(long, default_value_t = GripperOptions::default().seed)]
    pub seed: u64,
    /// The dataset's folder (`npz:OUT`).
    #[arg(long)]
    pub out: PathBuf,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// `shifted`: stiffer fingers, noisier and biased IMUs, a 0.8 ms step (a stand-in "real" domain for `sim2real`).
    #[arg(long, default_value_t = GripperOptions::default().domain)]
    pub domain: String,
}

impl Default for GripperOptions {
    fn default() -> Self {
        GripperOptions { shapes: "box".into(), episodes: 5000, seed: 1, out: PathBuf::new(), jobs: None, domain: "default".into() }
    }
}

/// `touchstone simulate terrain`'s options.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, clap::Args)]
pub struct TerrainOptions {
    /// Foot steps to simulate.
    #[arg(long, default_value_t = TerrainOptions::default().episodes)]
    pub episodes: usize,
    /// The seed of every episode's draws.
    #[arg(long, default_value_t = TerrainOptions::default().seed)]
    pub seed: u64,
    /// The dataset's folder (`npz:OUT`).
    #[arg(long)]
    pub out: PathBuf,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Per-episode spread of the class properties (default 0.3: factors in [0.7, 1.3]).
    #[arg(long)]
    pub spread: Option<f64>,
}

impl Default for TerrainOptions {
    fn default() -> Self {
        TerrainOptions { episodes: 4000, seed: 1, out: PathBuf::new(), jobs: None, spread: None }
    }
}

/// What a simulation wrote: its run statistics, the dataset, and (gripper) the hold-phase
/// profile per stiffness bin.
#[derive(Debug, Clone, Serialize)]
pub struct SimulationReport {
    /// Episodes, seconds, threads, re-drawn diverged draws.
    pub simulation: RunStats,
    /// The written dataset's spec (`npz:OUT`).
    pub dataset: String,
    /// Gripper: mean |a| and |ω| over the hold phase per k-bin (empty for terrain).
    pub k_bins: Vec<gripper::KBin>,
    /// The hold phase's samples the profile averages over (gripper).
    pub hold_phase: Option<std::ops::Range<usize>>,
    /// The line that describes the run.
    pub summary: String,
}

impl SimulationReport {
    /// The lines the CLI prints: the k-bin table (gripper), then the run.
    pub fn lines(&self) -> Vec<String> {
        let mut lines = Vec::new();
        if let Some(hold) = &self.hold_phase {
            lines.push(format!("hold phase (samples {}..{}): mean |a| and |w| per k-bin", hold.start, hold.end));
            lines.push("| k (N/m) | episodes | mean abs acc (m/s^2) | mean abs gyro (rad/s) |\n|---|---|---|---|".to_string());
            for b in &self.k_bins {
                lines.push(format!("| {:.0}-{:.0} | {} | {:.4} | {:.5} |", b.k_low, b.k_high, b.episodes, b.mean_abs_acc, b.mean_abs_gyro));
            }
        }
        lines.push(self.summary.clone());
        lines
    }
}

/// Writes the dataset; returns its run statistics and the line that describes the run.
fn finish(ds: &GeneratedDataset, out: &Path, what: &str) -> Result<(RunStats, String)> {
    write_dataset(out, ds).with_context(|| format!("writing {}", out.display()))?;
    let s = &ds.stats;
    let line = format!(
        "{what}: {} episodes in {:.1} s on {} threads ({:.1} episodes/s), {} diverged draws re-drawn; dataset npz:{}",
        s.episodes,
        s.seconds,
        s.threads,
        s.episodes_per_s,
        s.redrawn,
        out.display()
    );
    Ok((s.clone(), line))
}

/// `simulate gripper`: soft-gripper squeezes → `npz:out`, with the hold-phase k-bin profile.
pub fn gripper(o: &GripperOptions) -> Result<SimulationReport> {
    let shapes = o.shapes.split(',').map(|s| Shape::parse(s.trim())).collect::<Result<Vec<_>, _>>()?;
    let cfg = GripperConfig { shapes, episodes: o.episodes, seed: o.seed, threads: o.jobs.unwrap_or_else(default_jobs), ..Default::default() };
    let cfg = match o.domain.as_str() {
        "default" => cfg,
        "shifted" => cfg.shifted_domain(),
        other => anyhow::bail!("--domain `{other}`: expected default or shifted"),
    };
    let (bar, tick) = episode_progress(o.episodes, "simulate gripper");
    let ds = gripper::generate(&cfg, &tick)?;
    bar.finish_and_clear();
    let (k_bins, hold_phase) = match &ds.y {
        touchstone_sim::dataset::Labels::Reals(k) => (gripper::k_bin_profile(&ds.x, k, &cfg.ranges, 10), Some(gripper::hold_phase(&cfg.ranges))),
        _ => (Vec::new(), None),
    };
    let (simulation, summary) = finish(&ds, &o.out, "simulate gripper")?;
    Ok(SimulationReport { simulation, dataset: format!("npz:{}", o.out.display()), k_bins, hold_phase, summary })
}

/// The simulator's terrain configuration for these options.
pub fn terrain_config(o: &TerrainOptions) -> TerrainConfig {
    let mut cfg = TerrainConfig { episodes: o.episodes, seed: o.seed, threads: o.jobs.unwrap_or_else(default_jobs), ..Default::default() };
    if let Some(s) = o.spread {
        cfg.ranges.spread = s;
    }
    cfg
}

/// `simulate terrain`: foot steps on 8 terrains → `npz:out`.
pub fn terrain(o: &TerrainOptions) -> Result<SimulationReport> {
    let cfg = terrain_config(o);
    let (bar, tick) = episode_progress(cfg.episodes, "simulate terrain");
    let ds = terrain::generate(&cfg, &tick)?;
    bar.finish_and_clear();
    let (simulation, summary) = finish(&ds, &o.out, "simulate terrain")?;
    Ok(SimulationReport { simulation, dataset: format!("npz:{}", o.out.display()), k_bins: Vec::new(), hold_phase: None, summary })
}
